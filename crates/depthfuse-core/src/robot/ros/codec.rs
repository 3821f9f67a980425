//! Each message type in CDR (decode and encode), and images' pixels to and from depthfuse's
//! [`crate::Rgb`] and [`crate::DepthMap`].

use super::cdr::{CdrReader, CdrWriter};
use super::msgs::{CameraInfo, CompressedImage, Header, Image, LaserScanMsg, TransformStamped};
use crate::error::{Error, Result};
use crate::robot::{LaserScan, Transform};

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
