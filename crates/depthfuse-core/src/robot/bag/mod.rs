//! ROS 2 bags in MCAP (rosbag2's default storage since Iron): camera frames and laser scans in,
//! each image paired with the scan nearest in time and projected ([`BagFrames`]); completed
//! depth out ([`BagWriter`]); and synthetic recordings for tests and the demo
//! ([`write_synthetic`]).
//!
//! Topics are found from the bag's schemas unless named: the one `sensor_msgs/msg/Image` topic
//! (else the one `CompressedImage`), the one `LaserScan`, the `CameraInfo` beside the image
//! (`/ns/camera_info` for `/ns/image_raw`), and every `tf2_msgs/msg/TFMessage` topic for the
//! transforms between the laser's and the camera's frames.
//!
//! The subjects, one file each: reading a bag's channels and messages (`read`), pairing images
//! with scans into frames (`pair`), writing bags (`write`) and synthetic recordings
//! (`synthetic`).

mod pair;
mod read;
mod synthetic;
mod write;

pub use crate::robot::ros::RawMessage;
pub use pair::{BagContents, BagFrame, BagFrames, BagItem, BagOptions, DEFAULT_MAX_DT, read_all};
pub use read::{
    ChannelInfo, RECORD_LIMIT, TopicRequest, Topics, camera_info_beside, channels, read_topic,
};
pub use synthetic::{SyntheticBag, synthetic_topics, write_synthetic};
pub use write::BagWriter;

#[cfg(test)]
mod tests;
