//! ROS 2 messages as they travel in a bag: CDR (little-endian XCDR1, as every ROS 2 middleware
//! writes them) for the types depthfuse reads and writes, and their `ros2msg` definitions (the
//! schema text a bag carries, which Foxglove, RViz and `mcap-ros2-support` decode with).
//!
//! CDR in short: a 4-byte encapsulation header (`00 01 00 00` for little-endian), then the
//! fields in order, each aligned to its own size (8 for float64) counted from after the header;
//! a string is a u32 length including the closing NUL, its bytes and the NUL; a sequence is a u32
//! count and its elements; a fixed array is just its elements.
//!
//! The subjects, one file each: the message types and their schemas (`msgs`), the CDR reader and
//! writer (`cdr`), each message's encoding and its pixels as depthfuse's images (`codec`), and
//! the tree of transforms (`tf`).

mod cdr;
mod codec;
mod msgs;
mod tf;

pub use cdr::{CdrReader, CdrWriter};
pub use codec::{
    decode_camera_info, decode_compressed_image, decode_image, decode_laser_scan,
    decode_tf_message, encode_camera_info, encode_compressed_image, encode_image,
    encode_laser_scan, encode_tf_message,
};
pub use msgs::{
    CameraInfo, CompressedImage, Header, Image, LaserScanMsg, MsgType, RawMessage, Stamp,
    TransformStamped,
};
pub use tf::TfTree;

#[cfg(test)]
mod tests;
