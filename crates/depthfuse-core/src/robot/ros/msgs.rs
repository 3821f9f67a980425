//! The ROS 2 message types depthfuse reads and writes, their names and their `ros2msg`
//! definitions (the schema text a bag carries).

use crate::error::Result;
use crate::robot::{CameraModel, LaserScan, Transform};

/// A serialised message (CDR, with its encapsulation header) as a bag or DDS carries it.
#[derive(Clone, Debug, PartialEq)]
pub struct RawMessage {
    /// Topic.
    pub topic: String,
    /// Type.
    pub kind: MsgType,
    /// Log (or arrival) time, nanoseconds.
    pub log_time: u64,
    /// The CDR bytes.
    pub data: Vec<u8>,
}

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

/// `sensor_msgs/msg/Image` (any encoding; [`Image::to_rgb`] converts the colour ones).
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
