//! Pairing a bag's images with its scans: each image with the scan nearest in time, decoded and
//! projected with the transforms of the bag's tf topics ([`BagFrames`]).

use super::read::{
    RawMessage, TopicRequest, Topics, channel_infos, kind_of, message_reader, next_message,
    read_summary,
};
use crate::error::{Error, Result};
use crate::image::{DepthMap, Rgb};
use crate::robot::ros::{
    self, CameraInfo, Header, LaserScanMsg, MsgType, TfTree, TransformStamped,
};
use crate::robot::{Occlusion, ProjectionStats, project_scan};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};

/// The default largest time between an image and its scan, seconds.
pub const DEFAULT_MAX_DT: f64 = 0.05;

/// One camera frame of a bag with its projected scan.
#[derive(Clone, Debug)]
pub struct BagFrame {
    /// The image's stamp as `SEC.NANOSEC`, a name for its outputs.
    pub id: String,
    /// The image's header (stamp and optical frame).
    pub header: Header,
    /// The image.
    pub rgb: Rgb,
    /// The scan projected into it.
    pub sparse: DepthMap,
    /// What the projection did.
    pub stats: ProjectionStats,
    /// Seconds between the image and its scan.
    pub scan_dt: f64,
    /// The camera's calibration.
    pub camera_info: CameraInfo,
    /// The image message itself.
    pub image: RawMessage,
}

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
}

impl Default for BagOptions {
    fn default() -> Self {
        BagOptions {
            topics: TopicRequest::default(),
            max_dt: DEFAULT_MAX_DT,
            occlusion: Occlusion::default(),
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

/// An image waiting for the scans around it.
struct PendingImage {
    stamp: f64,
    raw: RawMessage,
}

/// The frames of a bag, streamed: each image paired with the scan nearest in time (once every
/// scan that could be nearer has been read), decoded and projected. A damaged bag yields the
/// frames read before the damage, then one error, then ends.
pub struct BagFrames {
    path: PathBuf,
    messages: mcap::io::MessageReader<BufReader<std::fs::File>>,
    options: BagOptions,
    /// The topics read: all three chosen from the summary when the bag has one, else those
    /// named (the others are the first of their type met).
    wanted: TopicRequest,
    /// Whether `wanted` came from the summary.
    from_summary: bool,
    roles: HashMap<u16, Role>,
    /// Topics seen with their schema names, for messages.
    seen: BTreeMap<String, String>,
    scans: VecDeque<LaserScanMsg>,
    latest_scan: f64,
    pending: VecDeque<PendingImage>,
    /// Recent calibrations, in arrival order: an image takes the last one stamped at or before
    /// it (or the first after).
    camera_infos: VecDeque<CameraInfo>,
    tf: TfTree,
    images_seen: usize,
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
        Ok(BagFrames {
            path: path.to_path_buf(),
            messages: message_reader(file),
            options,
            wanted,
            from_summary,
            roles: HashMap::new(),
            seen: BTreeMap::new(),
            scans: VecDeque::new(),
            latest_scan: f64::NEG_INFINITY,
            pending: VecDeque::new(),
            camera_infos: VecDeque::new(),
            tf: TfTree::default(),
            images_seen: 0,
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

    fn topic_of(&self, role: Role) -> String {
        let wanted = match role {
            Role::Image(_) => &self.wanted.image,
            Role::Scan => &self.wanted.scan,
            Role::CameraInfo => &self.wanted.camera_info,
            _ => &None,
        };
        wanted
            .clone()
            .or_else(|| {
                self.roles
                    .iter()
                    .find(|(_, r)| **r == role)
                    .and_then(|(id, _)| self.messages.get_channel(*id).map(|c| c.topic.clone()))
            })
            .unwrap_or_else(|| "(none)".into())
    }

    /// Handles one message.
    fn take(&mut self, message: mcap::Message<'static>) -> Result<()> {
        let id = message.channel.id;
        let role = match self.roles.get(&id) {
            Some(r) => *r,
            None => {
                let r = self.role(&message.channel)?;
                self.roles.insert(id, r);
                r
            }
        };
        let topic = &message.channel.topic;
        let data = message.data.into_owned();
        match role {
            Role::Ignored => {}
            Role::Scan => match ros::decode_laser_scan(&data) {
                Ok(scan) => {
                    self.latest_scan = self.latest_scan.max(scan.scan.stamp);
                    self.scans.push_back(scan);
                    self.release(false);
                }
                Err(e) => self.out.push_back(Ok(BagItem::Skipped {
                    id: format!("scan at {:.3} s", message.log_time as f64 * 1e-9),
                    why: format!("{topic}: {e}"),
                })),
            },
            Role::CameraInfo => match ros::decode_camera_info(&data) {
                Ok(info) => self.camera_infos.push_back(info),
                Err(e) => return Err(self.bad(format!("{topic}: {e}"))),
            },
            Role::Tf { copy } => {
                let transforms: Vec<TransformStamped> =
                    ros::decode_tf_message(&data).map_err(|e| self.bad(format!("{topic}: {e}")))?;
                transforms.iter().for_each(|t| self.tf.add(t));
                if copy {
                    self.out.push_back(Ok(BagItem::Static(RawMessage {
                        topic: topic.clone(),
                        kind: MsgType::TfMessage,
                        log_time: message.log_time,
                        data,
                    })));
                }
            }
            Role::Image(kind) => {
                self.images_seen += 1;
                // The stamp without decoding the pixels: the header leads both image types.
                let stamp = ros::CdrReader::new(&data)
                    .and_then(|mut r| r.header())
                    .map(|h| h.stamp.secs());
                match stamp {
                    Ok(stamp) => {
                        self.pending.push_back(PendingImage {
                            stamp,
                            raw: RawMessage {
                                topic: topic.clone(),
                                kind,
                                log_time: message.log_time,
                                data,
                            },
                        });
                        self.release(false);
                    }
                    Err(e) => self.out.push_back(Ok(BagItem::Skipped {
                        id: format!("image {}", self.images_seen),
                        why: format!("{topic}: {e}"),
                    })),
                }
            }
        }
        Ok(())
    }

    /// Pairs the images whose scans are all in (or all of them, at the end).
    fn release(&mut self, all: bool) {
        while let Some(p) = self.pending.front() {
            if !all && self.latest_scan < p.stamp + self.options.max_dt {
                break;
            }
            let p = self.pending.pop_front().expect("front exists");
            let item = self.pair(p);
            self.out.push_back(Ok(item));
        }
        // Scans older than any later image could use.
        let horizon =
            self.pending.front().map_or(self.latest_scan, |p| p.stamp) - self.options.max_dt;
        while self.scans.len() > 1 && self.scans[1].scan.stamp < horizon {
            self.scans.pop_front();
        }
        while self.camera_infos.len() > 1 && self.camera_infos[1].header.stamp.secs() <= horizon {
            self.camera_infos.pop_front();
        }
    }

    fn pair(&self, p: PendingImage) -> BagItem {
        let topic = p.raw.topic.clone();
        let skipped = |why: String| BagItem::Skipped {
            id: format!("{:.9}", p.stamp),
            why,
        };
        let nearest = self
            .scans
            .iter()
            .map(|s| (s, (s.scan.stamp - p.stamp).abs()))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let (scan, dt) = match nearest {
            Some((s, dt)) if dt <= self.options.max_dt => (s, dt),
            Some((_, dt)) => {
                return skipped(format!(
                    "{topic}: no scan on {} within {:.0} ms (the nearest is {:.0} ms away)",
                    self.topic_of(Role::Scan),
                    self.options.max_dt * 1e3,
                    dt * 1e3
                ));
            }
            None => {
                return skipped(format!(
                    "{topic}: no scan on {} near it",
                    self.topic_of(Role::Scan)
                ));
            }
        };
        let info = self
            .camera_infos
            .iter()
            .rev()
            .find(|c| c.header.stamp.secs() <= p.stamp)
            .or(self.camera_infos.front());
        let Some(info) = info else {
            return skipped(format!(
                "{topic}: no CameraInfo on {}",
                self.topic_of(Role::CameraInfo)
            ));
        };
        let decoded = match p.raw.kind {
            MsgType::CompressedImage => ros::decode_compressed_image(&p.raw.data)
                .and_then(|m| Ok((m.header.clone(), m.to_rgb()?))),
            _ => ros::decode_image(&p.raw.data).and_then(|m| Ok((m.header.clone(), m.to_rgb()?))),
        };
        let (header, rgb) = match decoded {
            Ok(d) => d,
            Err(e) => return skipped(format!("{topic}: {e}")),
        };
        if (rgb.width(), rgb.height()) != (info.width as usize, info.height as usize) {
            return skipped(format!(
                "{topic}: the image is {}x{} but its CameraInfo on {} says {}x{}",
                rgb.width(),
                rgb.height(),
                self.topic_of(Role::CameraInfo),
                info.width,
                info.height
            ));
        }
        let camera = match info.camera() {
            Ok(c) => c,
            Err(e) => {
                return skipped(format!("{}: {e}", self.topic_of(Role::CameraInfo)));
            }
        };
        let (cam_frame, laser_frame) = (&header.frame_id, &scan.header.frame_id);
        let Some(laser_to_camera) = self.tf.lookup(cam_frame, laser_frame) else {
            let known = self.tf.frames();
            return skipped(format!(
                "no transform from the laser's frame `{laser_frame}` to the camera's `{cam_frame}` on the bag's tf topics ({})",
                if known.is_empty() {
                    "none seen".to_string()
                } else {
                    format!("frames known: {}", known.join(", "))
                }
            ));
        };
        match project_scan(
            &scan.scan,
            &camera,
            &laser_to_camera,
            self.options.occlusion,
        ) {
            Ok((sparse, stats)) => BagItem::Frame(Box::new(BagFrame {
                id: format!("{}.{:09}", header.stamp.sec, header.stamp.nanosec),
                header,
                rgb,
                sparse,
                stats,
                scan_dt: dt,
                camera_info: info.clone(),
                image: p.raw,
            })),
            Err(e) => skipped(format!("{}: {e}", self.topic_of(Role::Scan))),
        }
    }

    /// At the end: the images left, and an error for a role nothing was found for.
    fn finish(&mut self) {
        self.release(true);
        let listing = || {
            self.seen
                .iter()
                .map(|(t, s)| format!("{t} ({s})"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let has = |r: fn(&Role) -> bool| self.roles.values().any(r);
        if self.images_seen == 0 {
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
                        self.release(true);
                        self.out.push_back(Err(e));
                        self.done = true;
                    }
                }
                Some(Err(e)) => {
                    self.finish();
                    let read = self.images_seen;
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
