//! ROS 2 messages as they travel in a bag: CDR (little-endian XCDR1, as every ROS 2 middleware
//! writes them) for the types depthfuse reads and writes, and their `ros2msg` definitions (the
//! schema text a bag carries, which Foxglove, RViz and `mcap-ros2-support` decode with).
//!
//! CDR in short: a 4-byte encapsulation header (`00 01 00 00` for little-endian), then the
//! fields in order, each aligned to its own size (8 for float64) counted from after the header;
//! a string is a u32 length including the closing NUL, its bytes and the NUL; a sequence is a u32
//! count and its elements; a fixed array is just its elements.

use super::{CameraModel, LaserScan, Transform};
use crate::error::{Error, Result};

/// A ROS time: seconds and nanoseconds (`builtin_interfaces/msg/Time`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Stamp {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, below 1e9.
    pub nanosec: u32,
}

impl Stamp {
    /// The stamp nearest to `t` seconds.
    pub fn from_secs(t: f64) -> Stamp {
        let ns = (t * 1e9).round() as i64;
        Stamp {
            sec: ns.div_euclid(1_000_000_000) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }

    /// Seconds.
    pub fn secs(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// Nanoseconds since the epoch (0 before it), an MCAP log time.
    pub fn nanos(self) -> u64 {
        (i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)).max(0) as u64
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Stamp,
    /// The sensor's frame.
    pub frame_id: String,
}

/// `sensor_msgs/msg/Image` (any encoding; [`Image::to_rgb8`] converts the colour ones).
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Stamp and the camera's optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// `rgb8`, `bgr8`, `mono8`, `32FC1`, ...
    pub encoding: String,
    /// Multi-byte values big-endian (rare).
    pub is_bigendian: bool,
    /// Bytes per row.
    pub step: u32,
    /// The pixels.
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Clone, Debug, PartialEq)]
pub struct CompressedImage {
    /// Stamp and frame.
    pub header: Header,
    /// `jpeg`, `png`, or image_transport's longer forms (`rgb8; jpeg compressed bgr8`).
    pub format: String,
    /// The file's bytes.
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/CameraInfo` (the fields depthfuse uses, and the rest written as zeros).
#[derive(Clone, Debug, PartialEq)]
pub struct CameraInfo {
    /// Stamp and frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// `plumb_bob`, `equidistant`, `rational_polynomial`, or empty.
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsics, row-major 3x3.
    pub k: [f64; 9],
    /// Rectification rotation.
    pub r: [f64; 9],
    /// Projection, row-major 3x4.
    pub p: [f64; 12],
}

impl CameraInfo {
    /// The camera it describes.
    ///
    /// # Errors
    /// As [`CameraModel::new`].
    pub fn camera(&self) -> Result<CameraModel> {
        CameraModel::new(
            self.width as usize,
            self.height as usize,
            &self.k,
            &self.distortion_model,
            &self.d,
        )
    }

    /// The CameraInfo of a distortion-free pinhole camera.
    pub fn pinhole(header: Header, width: usize, height: usize, k: &crate::Intrinsics) -> Self {
        let (fx, fy, cx, cy) = (
            f64::from(k.fx),
            f64::from(k.fy),
            f64::from(k.cx),
            f64::from(k.cy),
        );
        CameraInfo {
            header,
            height: height as u32,
            width: width as u32,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }
    }
}

/// One `geometry_msgs/msg/TransformStamped`: the child frame's pose in the parent's,
/// `p_parent = R p_child + t`.
#[derive(Clone, Debug, PartialEq)]
pub struct TransformStamped {
    /// Stamp and the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The pose.
    pub transform: Transform,
}

/// `sensor_msgs/msg/LaserScan` with its header.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserScanMsg {
    /// Stamp and the laser's frame.
    pub header: Header,
    /// The scan (its `stamp` is the header's).
    pub scan: LaserScan,
}

/// Reads CDR fields in order, tracking alignment.
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    /// A reader over one serialised message.
    ///
    /// # Errors
    /// Fewer than 4 bytes, or an encapsulation other than little-endian CDR.
    pub fn new(buf: &'a [u8]) -> Result<Self> {
        match buf {
            [0, 1, _, _, ..] => Ok(CdrReader { buf, pos: 4 }),
            [0, 0, _, _, ..] => Err(Error::Invalid(
                "big-endian CDR is not supported (ROS 2 writes little-endian)".into(),
            )),
            [a, b, _, _, ..] => Err(Error::Invalid(format!(
                "not CDR: encapsulation {a:#04x} {b:#04x} (expected 0x00 0x01)"
            ))),
            _ => Err(Error::Invalid(format!(
                "a CDR message of {} bytes is too short",
                buf.len()
            ))),
        }
    }

    fn take(&mut self, n: usize, align: usize) -> Result<&'a [u8]> {
        // Alignment counts from after the 4-byte header.
        let body = self.pos - 4;
        let start = self.pos + (align - body % align) % align;
        let end = start
            .checked_add(n)
            .filter(|e| *e <= self.buf.len())
            .ok_or_else(|| {
                Error::Invalid(format!(
                    "the message ends early: {n} more bytes needed at offset {start} of {}",
                    self.buf.len()
                ))
            })?;
        self.pos = end;
        Ok(&self.buf[start..end])
    }

    fn array<const N: usize>(&mut self, align: usize) -> Result<[u8; N]> {
        Ok(self.take(N, align)?.try_into().expect("N bytes"))
    }

    /// A u8.
    pub fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1, 1)?[0])
    }
    /// A u32.
    pub fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array(4)?))
    }
    /// An i32.
    pub fn i32(&mut self) -> Result<i32> {
        Ok(i32::from_le_bytes(self.array(4)?))
    }
    /// An f32.
    pub fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(self.array(4)?))
    }
    /// An f64.
    pub fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.array(8)?))
    }

    /// A sequence length, refused when the rest of the message cannot hold that many elements.
    fn len(&mut self, element: usize) -> Result<usize> {
        let n = self.u32()? as usize;
        let left = self.buf.len() - self.pos;
        if n.saturating_mul(element) > left {
            return Err(Error::Invalid(format!(
                "a sequence of {n} elements does not fit the {left} bytes left"
            )));
        }
        Ok(n)
    }

    /// A string.
    pub fn string(&mut self) -> Result<String> {
        let n = self.len(1)?;
        let bytes = self.take(n, 1)?;
        let text = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        String::from_utf8(text.to_vec()).map_err(|_| Error::Invalid("a string is not UTF-8".into()))
    }
    /// A `uint8[]`.
    pub fn bytes(&mut self) -> Result<Vec<u8>> {
        let n = self.len(1)?;
        Ok(self.take(n, 1)?.to_vec())
    }
    /// A `float32[]`.
    pub fn f32s(&mut self) -> Result<Vec<f32>> {
        let n = self.len(4)?;
        (0..n).map(|_| self.f32()).collect()
    }
    /// A `float64[]`.
    pub fn f64s(&mut self) -> Result<Vec<f64>> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    /// A `float64[N]`.
    pub fn f64_array<const N: usize>(&mut self) -> Result<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    /// A `std_msgs/msg/Header`.
    pub fn header(&mut self) -> Result<Header> {
        Ok(Header {
            stamp: Stamp {
                sec: self.i32()?,
                nanosec: self.u32()?,
            },
            frame_id: self.string()?,
        })
    }
}

/// Writes CDR fields in order (little-endian, with the encapsulation header).
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        CdrWriter::new()
    }
}

impl CdrWriter {
    /// An empty message.
    pub fn new() -> Self {
        CdrWriter {
            buf: vec![0, 1, 0, 0],
        }
    }
    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    /// A u8.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    /// A u32.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// An i32.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// An f32.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// An f64.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A string.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    /// A `uint8[]`.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }
    /// A `float32[]`.
    pub fn f32s(&mut self, v: &[f32]) {
        self.u32(v.len() as u32);
        v.iter().for_each(|x| self.f32(*x));
    }
    /// A `float64[]`.
    pub fn f64s(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        v.iter().for_each(|x| self.f64(*x));
    }
    /// A `std_msgs/msg/Header`.
    pub fn header(&mut self, h: &Header) {
        self.i32(h.stamp.sec);
        self.u32(h.stamp.nanosec);
        self.string(&h.frame_id);
    }
    /// The message.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// A message type depthfuse knows, by its schema name (`sensor_msgs/msg/LaserScan`; ROS 1's
/// and some tools' `sensor_msgs/LaserScan` too).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MsgType {
    /// `sensor_msgs/msg/LaserScan`.
    LaserScan,
    /// `sensor_msgs/msg/Image`.
    Image,
    /// `sensor_msgs/msg/CompressedImage`.
    CompressedImage,
    /// `sensor_msgs/msg/CameraInfo`.
    CameraInfo,
    /// `tf2_msgs/msg/TFMessage`.
    TfMessage,
}

impl MsgType {
    /// Every type.
    pub const ALL: [MsgType; 5] = [
        MsgType::LaserScan,
        MsgType::Image,
        MsgType::CompressedImage,
        MsgType::CameraInfo,
        MsgType::TfMessage,
    ];

    /// The ROS 2 name.
    pub fn name(self) -> &'static str {
        match self {
            MsgType::LaserScan => "sensor_msgs/msg/LaserScan",
            MsgType::Image => "sensor_msgs/msg/Image",
            MsgType::CompressedImage => "sensor_msgs/msg/CompressedImage",
            MsgType::CameraInfo => "sensor_msgs/msg/CameraInfo",
            MsgType::TfMessage => "tf2_msgs/msg/TFMessage",
        }
    }

    /// The type a schema name means, if depthfuse knows it.
    pub fn from_name(name: &str) -> Option<MsgType> {
        let short = name.replace("/msg/", "/");
        MsgType::ALL
            .into_iter()
            .find(|t| t.name().replace("/msg/", "/") == short)
    }

    /// The `ros2msg` definition: the type's fields, then each type it uses after a line of `=`
    /// and `MSG: pkg/Type`, as `ros2 bag record` writes it.
    pub fn definition(self) -> String {
        let deps: &[(&str, &str)] = match self {
            MsgType::LaserScan | MsgType::Image | MsgType::CompressedImage => &[
                ("std_msgs/Header", HEADER_MSG),
                ("builtin_interfaces/Time", TIME_MSG),
            ],
            MsgType::CameraInfo => &[
                ("std_msgs/Header", HEADER_MSG),
                ("builtin_interfaces/Time", TIME_MSG),
                ("sensor_msgs/RegionOfInterest", ROI_MSG),
            ],
            MsgType::TfMessage => &[
                ("geometry_msgs/TransformStamped", TRANSFORM_STAMPED_MSG),
                ("std_msgs/Header", HEADER_MSG),
                ("builtin_interfaces/Time", TIME_MSG),
                ("geometry_msgs/Transform", TRANSFORM_MSG),
                ("geometry_msgs/Vector3", VECTOR3_MSG),
                ("geometry_msgs/Quaternion", QUATERNION_MSG),
            ],
        };
        let own = match self {
            MsgType::LaserScan => LASER_SCAN_MSG,
            MsgType::Image => IMAGE_MSG,
            MsgType::CompressedImage => COMPRESSED_IMAGE_MSG,
            MsgType::CameraInfo => CAMERA_INFO_MSG,
            MsgType::TfMessage => TF_MESSAGE_MSG,
        };
        let mut text = own.to_string();
        for (name, def) in deps {
            text.push_str(&format!("{}\nMSG: {name}\n{def}", "=".repeat(80)));
        }
        text
    }
}

const TIME_MSG: &str = "int32 sec\nuint32 nanosec\n";
const HEADER_MSG: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const LASER_SCAN_MSG: &str = "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n";
const IMAGE_MSG: &str = "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n";
const COMPRESSED_IMAGE_MSG: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
const CAMERA_INFO_MSG: &str = "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n";
const ROI_MSG: &str =
    "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n";
const TF_MESSAGE_MSG: &str = "geometry_msgs/TransformStamped[] transforms\n";
const TRANSFORM_STAMPED_MSG: &str =
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n";
const TRANSFORM_MSG: &str =
    "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n";
const VECTOR3_MSG: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION_MSG: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";

/// Decodes a `sensor_msgs/msg/LaserScan` (validated).
///
/// # Errors
/// Malformed CDR, or a scan [`LaserScan::validate`] refuses.
pub fn decode_laser_scan(buf: &[u8]) -> Result<LaserScanMsg> {
    let mut r = CdrReader::new(buf)?;
    let header = r.header()?;
    let angle_min = r.f32()?;
    let _angle_max = r.f32()?;
    let angle_increment = r.f32()?;
    let _time_increment = r.f32()?;
    let _scan_time = r.f32()?;
    let range_min = r.f32()?;
    let range_max = r.f32()?;
    let ranges = r.f32s()?;
    let intensities = r.f32s()?;
    let scan = LaserScan {
        stamp: header.stamp.secs(),
        angle_min: f64::from(angle_min),
        angle_increment: f64::from(angle_increment),
        range_min: f64::from(range_min),
        range_max: f64::from(range_max),
        ranges,
        intensities,
    };
    scan.validate()?;
    Ok(LaserScanMsg { header, scan })
}

/// Encodes a `sensor_msgs/msg/LaserScan`.
pub fn encode_laser_scan(m: &LaserScanMsg) -> Vec<u8> {
    let s = &m.scan;
    let mut w = CdrWriter::new();
    w.header(&m.header);
    let n = s.ranges.len().max(1) as f64;
    w.f32(s.angle_min as f32);
    w.f32((s.angle_min + (n - 1.0) * s.angle_increment) as f32);
    w.f32(s.angle_increment as f32);
    w.f32(0.0);
    w.f32(0.0);
    w.f32(s.range_min as f32);
    w.f32(s.range_max as f32);
    w.f32s(&s.ranges);
    w.f32s(&s.intensities);
    w.finish()
}

/// Decodes a `sensor_msgs/msg/Image`.
///
/// # Errors
/// Malformed CDR, or a `step` and `data` too short for `height` rows.
pub fn decode_image(buf: &[u8]) -> Result<Image> {
    let mut r = CdrReader::new(buf)?;
    let m = Image {
        header: r.header()?,
        height: r.u32()?,
        width: r.u32()?,
        encoding: r.string()?,
        is_bigendian: r.u8()? != 0,
        step: r.u32()?,
        data: r.bytes()?,
    };
    if (m.step as u64) * u64::from(m.height) > m.data.len() as u64 {
        return Err(Error::Invalid(format!(
            "image {}x{}: {} bytes of data for {} rows of {} bytes",
            m.width,
            m.height,
            m.data.len(),
            m.height,
            m.step
        )));
    }
    Ok(m)
}

/// Encodes a `sensor_msgs/msg/Image`.
pub fn encode_image(m: &Image) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.header(&m.header);
    w.u32(m.height);
    w.u32(m.width);
    w.string(&m.encoding);
    w.u8(u8::from(m.is_bigendian));
    w.u32(m.step);
    w.bytes(&m.data);
    w.finish()
}

impl Image {
    /// A `32FC1` image of depth in metres (0 = none, as the field writes it), or any other
    /// one-channel float map.
    pub fn from_depth(header: Header, depth: &crate::DepthMap) -> Image {
        Image {
            header,
            height: depth.height() as u32,
            width: depth.width() as u32,
            encoding: "32FC1".into(),
            is_bigendian: false,
            step: depth.width() as u32 * 4,
            data: depth.data().iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    /// An `rgb8` image.
    pub fn from_rgb(header: Header, rgb: &crate::Rgb) -> Image {
        Image {
            header,
            height: rgb.height() as u32,
            width: rgb.width() as u32,
            encoding: "rgb8".into(),
            is_bigendian: false,
            step: rgb.width() as u32 * 3,
            data: rgb.to_rgb8(),
        }
    }

    /// The image as depthfuse's [`crate::Rgb`]: `rgb8`, `bgr8`, `rgba8`, `bgra8` and `mono8`
    /// (grey into all three channels), rows `step` bytes apart.
    ///
    /// # Errors
    /// Another encoding, a zero or too large size, or rows shorter than the width.
    pub fn to_rgb(&self) -> Result<crate::Rgb> {
        let (w, h) = (self.width as usize, self.height as usize);
        crate::image::check_declared_size(w, h, std::path::Path::new("image message"))?;
        let (channels, order): (usize, [usize; 3]) = match self.encoding.as_str() {
            "rgb8" => (3, [0, 1, 2]),
            "bgr8" => (3, [2, 1, 0]),
            "rgba8" => (4, [0, 1, 2]),
            "bgra8" => (4, [2, 1, 0]),
            "mono8" | "8UC1" => (1, [0, 0, 0]),
            other => {
                return Err(Error::Invalid(format!(
                    "image encoding `{other}` is not a colour image depthfuse reads (rgb8, bgr8, rgba8, bgra8, mono8)"
                )));
            }
        };
        let step = self.step as usize;
        if step < w * channels {
            return Err(Error::Invalid(format!(
                "image {w}x{h} {}: step {step} is shorter than a row of {} bytes",
                self.encoding,
                w * channels
            )));
        }
        let mut planes = vec![0f32; 3 * w * h];
        for y in 0..h {
            let row = &self.data[y * step..y * step + w * channels];
            for x in 0..w {
                for (c, o) in order.iter().enumerate() {
                    planes[c * w * h + y * w + x] = f32::from(row[x * channels + o]) / 255.0;
                }
            }
        }
        crate::Rgb::new(w, h, planes)
    }

    /// A `32FC1` image as a map (NaN, inf and negative values become 0 = none).
    ///
    /// # Errors
    /// Another encoding, or big-endian data.
    pub fn to_depth(&self) -> Result<crate::DepthMap> {
        if self.encoding != "32FC1" || self.is_bigendian {
            return Err(Error::Invalid(format!(
                "a depth image must be little-endian 32FC1, not {}{}",
                self.encoding,
                if self.is_bigendian { " big-endian" } else { "" }
            )));
        }
        let (w, h) = (self.width as usize, self.height as usize);
        crate::image::check_declared_size(w, h, std::path::Path::new("depth message"))?;
        let step = self.step as usize;
        if step < w * 4 {
            return Err(Error::Invalid(format!("32FC1 step {step} < 4 x width {w}")));
        }
        let mut data = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let o = y * step + 4 * x;
                let v = f32::from_le_bytes(self.data[o..o + 4].try_into().expect("4 bytes"));
                data.push(if v.is_finite() && v > 0.0 { v } else { 0.0 });
            }
        }
        crate::DepthMap::new(w, h, data)
    }
}

/// Decodes a `sensor_msgs/msg/CompressedImage`.
///
/// # Errors
/// Malformed CDR.
pub fn decode_compressed_image(buf: &[u8]) -> Result<CompressedImage> {
    let mut r = CdrReader::new(buf)?;
    Ok(CompressedImage {
        header: r.header()?,
        format: r.string()?,
        data: r.bytes()?,
    })
}

/// Encodes a `sensor_msgs/msg/CompressedImage`.
pub fn encode_compressed_image(m: &CompressedImage) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.header(&m.header);
    w.string(&m.format);
    w.bytes(&m.data);
    w.finish()
}

impl CompressedImage {
    /// Decodes the JPEG or PNG it holds.
    ///
    /// # Errors
    /// A format other than jpeg or png, or data that does not decode.
    pub fn to_rgb(&self) -> Result<crate::Rgb> {
        let format = self.format.to_ascii_lowercase();
        let kind = if format.contains("jpeg") || format.contains("jpg") {
            image::ImageFormat::Jpeg
        } else if format.contains("png") {
            image::ImageFormat::Png
        } else {
            return Err(Error::Invalid(format!(
                "compressed image format `{}`: jpeg or png expected",
                self.format
            )));
        };
        let decoded = image::load_from_memory_with_format(&self.data, kind)
            .map_err(|e| Error::Invalid(format!("compressed image ({}): {e}", self.format)))?;
        let rgb = decoded.to_rgb8();
        crate::Rgb::from_rgb8(rgb.width() as usize, rgb.height() as usize, rgb.as_raw())
    }
}

/// Decodes a `sensor_msgs/msg/CameraInfo`.
///
/// # Errors
/// Malformed CDR.
pub fn decode_camera_info(buf: &[u8]) -> Result<CameraInfo> {
    let mut r = CdrReader::new(buf)?;
    let header = r.header()?;
    let height = r.u32()?;
    let width = r.u32()?;
    let distortion_model = r.string()?;
    let d = r.f64s()?;
    Ok(CameraInfo {
        header,
        height,
        width,
        distortion_model,
        d,
        k: r.f64_array()?,
        r: r.f64_array()?,
        p: r.f64_array()?,
    })
}

/// Encodes a `sensor_msgs/msg/CameraInfo` (binning 0, an empty region of interest).
pub fn encode_camera_info(m: &CameraInfo) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.header(&m.header);
    w.u32(m.height);
    w.u32(m.width);
    w.string(&m.distortion_model);
    w.f64s(&m.d);
    m.k.iter().chain(&m.r).chain(&m.p).for_each(|v| w.f64(*v));
    w.u32(0);
    w.u32(0);
    for _ in 0..4 {
        w.u32(0);
    }
    w.u8(0);
    w.finish()
}

/// Decodes a `tf2_msgs/msg/TFMessage`.
///
/// # Errors
/// Malformed CDR, or a transform with non-finite values or a zero quaternion.
pub fn decode_tf_message(buf: &[u8]) -> Result<Vec<TransformStamped>> {
    let mut r = CdrReader::new(buf)?;
    // Each transform takes at least 64 bytes of doubles.
    let n = r.len(64)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let header = r.header()?;
        let child_frame_id = r.string()?;
        let t = [r.f64()?, r.f64()?, r.f64()?];
        let q = [r.f64()?, r.f64()?, r.f64()?, r.f64()?];
        let transform = Transform::new(t, q)
            .map_err(|e| Error::Invalid(format!("{} -> {child_frame_id}: {e}", header.frame_id)))?;
        out.push(TransformStamped {
            header,
            child_frame_id,
            transform,
        });
    }
    Ok(out)
}

/// Encodes a `tf2_msgs/msg/TFMessage`.
pub fn encode_tf_message(transforms: &[TransformStamped]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.u32(transforms.len() as u32);
    for t in transforms {
        w.header(&t.header);
        w.string(&t.child_frame_id);
        t.transform.translation.iter().for_each(|v| w.f64(*v));
        t.transform.rotation.iter().for_each(|v| w.f64(*v));
    }
    w.finish()
}

/// The static transforms of a robot, as a tree of frames, and the transform between any two.
#[derive(Clone, Debug, Default)]
pub struct TfTree {
    /// (parent, child, the child's pose in the parent).
    edges: Vec<(String, String, Transform)>,
}

impl TfTree {
    /// Adds (or replaces) the edge of a transform.
    pub fn add(&mut self, t: &TransformStamped) {
        let (p, c) = (
            strip_slash(&t.header.frame_id),
            strip_slash(&t.child_frame_id),
        );
        self.edges.retain(|(ep, ec, _)| !(ep == p && ec == c));
        self.edges.push((p.to_string(), c.to_string(), t.transform));
    }

    /// The frames it knows.
    pub fn frames(&self) -> Vec<String> {
        let mut f: Vec<String> = self
            .edges
            .iter()
            .flat_map(|(p, c, _)| [p.clone(), c.clone()])
            .collect();
        f.sort();
        f.dedup();
        f
    }

    /// The pose of `source` in `target` (`p_target = T p_source`), through any chain of
    /// transforms, each used forwards or inverted; None when they are not connected.
    pub fn lookup(&self, target: &str, source: &str) -> Option<Transform> {
        let (target, source) = (strip_slash(target), strip_slash(source));
        // Breadth-first from the target; each visited frame carries its pose in the target.
        let mut seen: Vec<(String, Transform)> = vec![(target.to_string(), Transform::IDENTITY)];
        let mut i = 0;
        while i < seen.len() {
            let (frame, pose) = seen[i].clone();
            if frame == source {
                return Some(pose);
            }
            for (p, c, t) in &self.edges {
                let next = if *p == frame {
                    Some((c, pose.compose(t)))
                } else if *c == frame {
                    Some((p, pose.compose(&t.inverse())))
                } else {
                    None
                };
                if let Some((f, pose)) = next
                    && !seen.iter().any(|(s, _)| s == f)
                {
                    seen.push((f.clone(), pose));
                }
            }
            i += 1;
        }
        None
    }
}

fn strip_slash(frame: &str) -> &str {
    frame.trim_start_matches('/')
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(sec: i32, frame: &str) -> Header {
        Header {
            stamp: Stamp { sec, nanosec: 5 },
            frame_id: frame.into(),
        }
    }

    #[test]
    fn cdr_aligns_each_field_to_its_size_from_after_the_header() {
        let mut w = CdrWriter::new();
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.u32(9);
        let b = w.finish();
        // header 4 | u8 at 4 | pad to 8 from the body start (offset 12) | f64 at 12..20 |
        // string len at 20, "ab\0" at 24..27 | pad | u32 at 28.
        assert_eq!(b.len(), 32);
        assert_eq!(&b[..5], &[0, 1, 0, 0, 7]);
        assert_eq!(&b[12..20], &1.5f64.to_le_bytes());
        assert_eq!(&b[20..27], &[3, 0, 0, 0, b'a', b'b', 0]);
        assert_eq!(&b[28..32], &9u32.to_le_bytes());
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(
            (
                r.u8().unwrap(),
                r.f64().unwrap(),
                r.string().unwrap(),
                r.u32().unwrap()
            ),
            (7, 1.5, "ab".to_string(), 9)
        );
        assert!(r.u32().is_err(), "past the end");
    }

    #[test]
    fn every_message_round_trips() {
        let scan = LaserScanMsg {
            header: header(10, "laser"),
            scan: LaserScan {
                stamp: Stamp {
                    sec: 10,
                    nanosec: 5,
                }
                .secs(),
                angle_min: -1.5,
                angle_increment: 0.25,
                range_min: 0.1,
                range_max: 30.0,
                ranges: vec![1.0, f32::INFINITY, 2.5],
                intensities: vec![],
            },
        };
        let back = decode_laser_scan(&encode_laser_scan(&scan)).unwrap();
        assert_eq!(back.header, scan.header);
        assert_eq!(back.scan.ranges[..1], [1.0]);
        assert!(back.scan.ranges[1].is_infinite());
        assert_eq!(back.scan.angle_increment, 0.25);

        let rgb = crate::Rgb::new(2, 1, vec![1.0, 0.0, 0.0, 0.0, 0.0, 1.0]).unwrap();
        let img = Image::from_rgb(header(3, "cam"), &rgb);
        let back = decode_image(&encode_image(&img)).unwrap();
        assert_eq!(back, img);
        assert_eq!(back.to_rgb().unwrap().data(), rgb.data());
        let mut bgr = img.clone();
        bgr.encoding = "bgr8".into();
        bgr.data = vec![0, 0, 255, 255, 0, 0];
        assert_eq!(bgr.to_rgb().unwrap().data(), rgb.data());
        // rgba8 and bgra8 drop alpha; mono8 is grey in all three; rows may be padded (step).
        let mut rgba = img.clone();
        rgba.encoding = "bgra8".into();
        rgba.step = 12;
        rgba.data = vec![0, 0, 255, 9, 255, 0, 0, 9, 7, 7, 7, 7];
        assert_eq!(rgba.to_rgb().unwrap().data(), rgb.data());
        let mut mono = img.clone();
        mono.encoding = "mono8".into();
        mono.step = 4;
        mono.data = vec![255, 51, 0, 0];
        let grey = mono.to_rgb().unwrap();
        assert_eq!(grey.data(), vec![1.0, 0.2, 1.0, 0.2, 1.0, 0.2]);
        let mut odd = img.clone();
        odd.encoding = "yuv422".into();
        assert!(odd.to_rgb().unwrap_err().to_string().contains("yuv422"));

        let d = crate::DepthMap::new(2, 1, vec![1.25, 0.0]).unwrap();
        let back = decode_image(&encode_image(&Image::from_depth(header(1, "cam"), &d))).unwrap();
        assert_eq!(back.to_depth().unwrap().data(), d.data());

        let k = crate::Intrinsics {
            fx: 500.0,
            fy: 510.0,
            cx: 320.0,
            cy: 240.0,
        };
        let info = CameraInfo::pinhole(header(2, "cam"), 640, 480, &k);
        let back = decode_camera_info(&encode_camera_info(&info)).unwrap();
        assert_eq!(back, info);
        assert_eq!(back.camera().unwrap().intrinsics, k);

        let tf = vec![TransformStamped {
            header: header(0, "base_link"),
            child_frame_id: "laser".into(),
            transform: Transform::new([0.1, 0.0, 0.2], [0.0, 0.0, 0.0, 1.0]).unwrap(),
        }];
        assert_eq!(decode_tf_message(&encode_tf_message(&tf)).unwrap(), tf);

        let c = CompressedImage {
            header: header(4, "cam"),
            format: "png".into(),
            data: vec![1, 2, 3],
        };
        assert_eq!(
            decode_compressed_image(&encode_compressed_image(&c)).unwrap(),
            c
        );
        assert!(c.to_rgb().unwrap_err().to_string().contains("png"));
        // A JPEG, as image_transport's `compressed` writes it: a flat colour survives.
        let mut jpeg = std::io::Cursor::new(Vec::new());
        image::RgbImage::from_pixel(16, 8, image::Rgb([200, 40, 90]))
            .write_to(&mut jpeg, image::ImageFormat::Jpeg)
            .unwrap();
        let j = CompressedImage {
            header: header(4, "cam"),
            format: "rgb8; jpeg compressed bgr8".into(),
            data: jpeg.into_inner(),
        };
        let back = decode_compressed_image(&encode_compressed_image(&j))
            .unwrap()
            .to_rgb()
            .unwrap();
        assert_eq!((back.width(), back.height()), (16, 8));
        for (c, want) in [200.0f32, 40.0, 90.0].iter().enumerate() {
            let got = back.get(c, 5, 3) * 255.0;
            assert!((got - want).abs() < 4.0, "channel {c}: {got} vs {want}");
        }
    }

    #[test]
    fn malformed_messages_are_refused_not_panicked_on() {
        let img = encode_image(&Image::from_rgb(header(3, "cam"), &crate::Rgb::zeros(4, 4)));
        for n in 0..img.len() {
            assert!(decode_image(&img[..n]).is_err(), "truncated at {n}");
        }
        let mut huge = CdrWriter::new();
        huge.u32(u32::MAX);
        assert!(decode_tf_message(&huge.finish()).is_err());
        assert!(CdrReader::new(&[0, 0, 0, 0]).is_err(), "big-endian");
        assert!(decode_laser_scan(b"\x00\x01\x00\x00").is_err());
    }

    #[test]
    fn schema_names_and_definitions() {
        assert_eq!(
            MsgType::from_name("sensor_msgs/LaserScan"),
            Some(MsgType::LaserScan)
        );
        assert_eq!(
            MsgType::from_name("tf2_msgs/msg/TFMessage"),
            Some(MsgType::TfMessage)
        );
        assert_eq!(MsgType::from_name("std_msgs/msg/String"), None);
        let d = MsgType::TfMessage.definition();
        assert!(d.starts_with("geometry_msgs/TransformStamped[] transforms\n"));
        assert!(d.contains("\nMSG: geometry_msgs/Quaternion\n"), "{d}");
    }

    #[test]
    fn the_tf_tree_chains_and_inverts_transforms() {
        let mut tree = TfTree::default();
        // The optical frame's pose in a REP 103 body frame (z forward = x, x right = -y).
        let q_optical = [-0.5, 0.5, -0.5, 0.5];
        let edge = |p: &str, c: &str, t: [f64; 3], q: [f64; 4]| TransformStamped {
            header: header(0, p),
            child_frame_id: c.into(),
            transform: Transform::new(t, q).unwrap(),
        };
        tree.add(&edge(
            "base_link",
            "laser",
            [0.2, 0.0, 0.1],
            [0.0, 0.0, 0.0, 1.0],
        ));
        tree.add(&edge(
            "base_link",
            "camera_link",
            [0.2, 0.0, 0.3],
            [0.0, 0.0, 0.0, 1.0],
        ));
        tree.add(&edge("camera_link", "/camera_optical", [0.0; 3], q_optical));
        let t = tree.lookup("camera_optical", "laser").unwrap();
        // The laser is 20 cm below the camera: +y (down) in the optical frame; its x axis
        // (forward) is the optical z.
        let o = t.apply([0.0; 3]);
        assert!(
            (o[0]).abs() < 1e-12 && (o[1] - 0.2).abs() < 1e-12 && o[2].abs() < 1e-12,
            "{o:?}"
        );
        let f = t.apply([1.0, 0.0, 0.0]);
        assert!(
            (f[2] - 1.0).abs() < 1e-12 && (f[1] - 0.2).abs() < 1e-12,
            "{f:?}"
        );
        // And back.
        let back = tree.lookup("laser", "camera_optical").unwrap().apply(o);
        assert!(back.iter().all(|v| v.abs() < 1e-12), "{back:?}");
        assert!(tree.lookup("camera_optical", "map").is_none());
        assert_eq!(tree.frames().len(), 4);
    }
}
