//! Reading a bag's frames: its messages handed, by topic, to the pairer that a live node uses
//! too ([`crate::robot::pair`]).

use super::read::{
    TopicRequest, Topics, channel_infos, kind_of, message_reader, next_message, read_summary,
};
use crate::error::{Error, Result};
use crate::robot::Occlusion;
use crate::robot::pair::{PairOptions, Paired, Pairer};
use crate::robot::ros::{self, MsgType, RawMessage, TransformStamped};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};

pub use crate::robot::pair::{BagFrame, DEFAULT_MAX_DT};

/// What reading a bag yields, in order.
#[derive(Clone, Debug)]
pub enum BagItem {
    /// A frame to complete.
    Frame(Box<BagFrame>),
    /// An image that was not paired or could not be read, and why.
    Skipped {
        /// The image's stamp (`SEC.NANOSEC`) or message number.
        id: String,
        /// Why, naming the topic.
        why: String,
    },
    /// A `/tf_static` message, to copy into an output bag.
    Static(RawMessage),
}

/// How a bag is read.
#[derive(Clone, Debug)]
pub struct BagOptions {
    /// The topics.
    pub topics: TopicRequest,
    /// The largest time between an image and its scan, seconds.
    pub max_dt: f64,
    /// The projection's occlusion test.
    pub occlusion: Occlusion,
    /// The laser's pose in the camera's optical frame, instead of the bag's tf topics.
    pub laser_to_camera: Option<crate::robot::Transform>,
}

impl Default for BagOptions {
    fn default() -> Self {
        BagOptions {
            topics: TopicRequest::default(),
            max_dt: DEFAULT_MAX_DT,
            occlusion: Occlusion::default(),
            laser_to_camera: None,
        }
    }
}

/// What a channel is used for.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Role {
    Image(MsgType),
    Scan,
    CameraInfo,
    Tf { copy: bool },
    Ignored,
}

/// The frames of a bag, streamed: each image paired with the scan nearest in time (once every
/// scan that could be nearer has been read), decoded and projected. A damaged bag yields the
/// frames read before the damage, then one error, then ends.
pub struct BagFrames {
    path: PathBuf,
    messages: mcap::io::MessageReader<BufReader<std::fs::File>>,
    /// The topics read: all three chosen from the summary when the bag has one, else those
    /// named (the others are the first of their type met).
    wanted: TopicRequest,
    /// Whether `wanted` came from the summary.
    from_summary: bool,
    roles: HashMap<u16, Role>,
    /// Topics seen with their schema names, for messages.
    seen: BTreeMap<String, String>,
    pairer: Pairer,
    out: VecDeque<Result<BagItem>>,
    done: bool,
    /// Images in the bag (from the summary), for a progress bar.
    pub image_count: Option<u64>,
}

impl BagFrames {
    /// Opens a bag. With a summary, the topics are chosen (or the named ones checked) now.
    ///
    /// # Errors
    /// An unreadable file, a file that is not MCAP, or (with a summary) topics as
    /// [`Topics::choose`] refuses them.
    pub fn open(path: &Path, options: BagOptions) -> Result<BagFrames> {
        let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let mut magic = [0u8; 8];
        let n = file.read(&mut magic).map_err(|e| Error::io(path, e))?;
        if n < 8 || &magic[..] != b"\x89MCAP0\r\n" {
            return Err(Error::format(
                path,
                "not an MCAP file (ROS 2 bags in the sqlite3 format: convert with `ros2 bag convert` to mcap)",
            ));
        }
        file.rewind().map_err(|e| Error::io(path, e))?;
        let (wanted, from_summary, image_count) =
            match read_summary(&mut file).map(|s| channel_infos(&s)) {
                Some(chans) => {
                    let t = Topics::choose(path, &chans, &options.topics)?;
                    let count = chans
                        .iter()
                        .find(|c| c.topic == t.image)
                        .and_then(|c| c.messages);
                    let wanted = TopicRequest {
                        image: Some(t.image),
                        scan: Some(t.scan),
                        camera_info: Some(t.camera_info),
                    };
                    (wanted, true, count)
                }
                None => (options.topics.clone(), false, None),
            };
        file.rewind().map_err(|e| Error::io(path, e))?;
        let mut pairer = Pairer::new(PairOptions {
            max_dt: options.max_dt,
            occlusion: options.occlusion,
            wait: options.max_dt,
            laser_to_camera: options.laser_to_camera,
            max_pending: usize::MAX,
            anticipate: false,
        });
        pairer.topics.image = wanted.image.clone().unwrap_or_else(|| "(none)".into());
        pairer.topics.scan = wanted.scan.clone().unwrap_or_else(|| "(none)".into());
        pairer.topics.camera_info = wanted
            .camera_info
            .clone()
            .unwrap_or_else(|| "(none)".into());
        pairer.topics.tf = "the bag's tf topics".into();
        Ok(BagFrames {
            path: path.to_path_buf(),
            messages: message_reader(file),
            wanted,
            from_summary,
            roles: HashMap::new(),
            seen: BTreeMap::new(),
            pairer,
            out: VecDeque::new(),
            done: false,
            image_count,
        })
    }

    fn bad(&self, why: impl std::fmt::Display) -> Error {
        Error::format(&self.path, why.to_string())
    }

    /// The role of a channel met for the first time.
    fn role(&mut self, c: &mcap::Channel) -> Result<Role> {
        let kind = kind_of(c);
        let schema = c.schema.as_ref().map_or(String::new(), |s| s.name.clone());
        self.seen.insert(c.topic.clone(), schema.clone());
        let wrong = |role: &str| {
            self.bad(format!(
                "topic {} carries {}, not {role}",
                c.topic,
                if schema.is_empty() {
                    "no schema"
                } else {
                    &schema
                }
            ))
        };
        let req = &self.wanted;
        let is = |wanted: &Option<String>| wanted.as_deref() == Some(c.topic.as_str());
        if is(&req.image) {
            return match kind {
                Some(k @ (MsgType::Image | MsgType::CompressedImage)) => Ok(Role::Image(k)),
                _ => Err(wrong("an image")),
            };
        }
        if is(&req.scan) {
            return match kind {
                Some(MsgType::LaserScan) => Ok(Role::Scan),
                _ => Err(wrong("a laser scan")),
            };
        }
        if is(&req.camera_info) {
            return match kind {
                Some(MsgType::CameraInfo) => Ok(Role::CameraInfo),
                _ => Err(wrong("a camera info")),
            };
        }
        if kind == Some(MsgType::TfMessage) {
            return Ok(Role::Tf {
                copy: c.topic == "/tf_static",
            });
        }
        // Without a summary: the first topic of each type that was not named.
        if !self.from_summary {
            let taken = |r: Role| self.roles.values().any(|v| *v == r);
            match kind {
                Some(k @ (MsgType::Image | MsgType::CompressedImage))
                    if req.image.is_none()
                        && !taken(Role::Image(MsgType::Image))
                        && !taken(Role::Image(MsgType::CompressedImage)) =>
                {
                    return Ok(Role::Image(k));
                }
                Some(MsgType::LaserScan) if req.scan.is_none() && !taken(Role::Scan) => {
                    return Ok(Role::Scan);
                }
                Some(MsgType::CameraInfo)
                    if req.camera_info.is_none() && !taken(Role::CameraInfo) =>
                {
                    return Ok(Role::CameraInfo);
                }
                _ => {}
            }
        }
        Ok(Role::Ignored)
    }

    /// Handles one message.
    fn take(&mut self, message: mcap::Message<'static>) -> Result<()> {
        let id = message.channel.id;
        let role = match self.roles.get(&id) {
            Some(r) => *r,
            None => {
                let r = self.role(&message.channel)?;
                self.roles.insert(id, r);
                let name = message.channel.topic.clone();
                match r {
                    Role::Image(_) => self.pairer.topics.image = name,
                    Role::Scan => self.pairer.topics.scan = name,
                    Role::CameraInfo => self.pairer.topics.camera_info = name,
                    Role::Tf { .. } | Role::Ignored => {}
                }
                r
            }
        };
        let topic = &message.channel.topic;
        let data = message.data.into_owned();
        match role {
            Role::Ignored => {}
            Role::Scan => match ros::decode_laser_scan(&data) {
                Ok(scan) => self.pairer.scan(scan),
                Err(e) => self.out.push_back(Ok(BagItem::Skipped {
                    id: format!("scan at {:.3} s", message.log_time as f64 * 1e-9),
                    why: format!("{topic}: {e}"),
                })),
            },
            Role::CameraInfo => match ros::decode_camera_info(&data) {
                Ok(info) => self.pairer.camera_info(info),
                Err(e) => return Err(self.bad(format!("{topic}: {e}"))),
            },
            Role::Tf { copy } => {
                let transforms: Vec<TransformStamped> =
                    ros::decode_tf_message(&data).map_err(|e| self.bad(format!("{topic}: {e}")))?;
                self.pairer.transforms(&transforms);
                if copy {
                    self.out.push_back(Ok(BagItem::Static(RawMessage {
                        topic: topic.clone(),
                        kind: MsgType::TfMessage,
                        log_time: message.log_time,
                        data,
                    })));
                }
            }
            Role::Image(kind) => self.pairer.image(RawMessage {
                topic: topic.clone(),
                kind,
                log_time: message.log_time,
                data,
            }),
        }
        self.drain();
        Ok(())
    }

    /// Moves what the pairer has done to the output.
    fn drain(&mut self) {
        while let Some(p) = self.pairer.next() {
            self.out.push_back(Ok(match p {
                Paired::Frame(f) => BagItem::Frame(f),
                Paired::Skipped { id, why, .. } => BagItem::Skipped { id, why },
            }));
        }
    }

    /// At the end: the images left, and an error for a role nothing was found for.
    fn finish(&mut self) {
        self.pairer.flush();
        self.drain();
        let listing = || {
            self.seen
                .iter()
                .map(|(t, s)| format!("{t} ({s})"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let has = |r: fn(&Role) -> bool| self.roles.values().any(r);
        if self.pairer.images_seen() == 0 {
            let why = match &self.wanted.image {
                Some(t) => format!("no messages on {t} (the bag has: {})", listing()),
                None if !has(|r| matches!(r, Role::Image(_))) => format!(
                    "no image topic (sensor_msgs/msg/Image or CompressedImage) in the bag (it has: {})",
                    listing()
                ),
                None => "no image messages".to_string(),
            };
            self.out.push_back(Err(self.bad(why)));
        }
    }
}

impl Iterator for BagFrames {
    type Item = Result<BagItem>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(item) = self.out.pop_front() {
                return Some(item);
            }
            if self.done {
                return None;
            }
            match next_message(&mut self.messages) {
                Some(Ok(m)) => {
                    if let Err(e) = self.take(m) {
                        // A wrong or broken topic: what is paired so far, then the error.
                        self.pairer.flush();
                        self.drain();
                        self.out.push_back(Err(e));
                        self.done = true;
                    }
                }
                Some(Err(e)) => {
                    self.finish();
                    let read = self.pairer.images_seen();
                    self.out.push_back(Err(self.bad(format!(
                        "the bag is damaged or ends early (after {read} images): {e}"
                    ))));
                    self.done = true;
                }
                None => {
                    self.finish();
                    self.done = true;
                }
            }
        }
    }
}

/// A bag read whole: its frames, the skipped images (id, why) and the first error.
pub type BagContents = (Vec<BagFrame>, Vec<(String, String)>, Option<Error>);

/// Reads a whole bag's frames into memory (tests and small bags): the frames, the skipped
/// images, and the first error.
pub fn read_all(path: &Path, options: BagOptions) -> Result<BagContents> {
    let mut frames = Vec::new();
    let mut skipped = Vec::new();
    let mut error = None;
    for item in BagFrames::open(path, options)? {
        match item {
            Ok(BagItem::Frame(f)) => frames.push(*f),
            Ok(BagItem::Skipped { id, why }) => skipped.push((id, why)),
            Ok(BagItem::Static(_)) => {}
            Err(e) => {
                error.get_or_insert(e);
            }
        }
    }
    Ok((frames, skipped, error))
}
