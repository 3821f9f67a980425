//! ROS 2 bags in MCAP (rosbag2's default storage since Iron): camera frames and laser scans in,
//! each image paired with the scan nearest in time and projected ([`BagFrames`]); completed
//! depth out ([`BagWriter`]); and synthetic recordings for tests and the demo
//! ([`write_synthetic`]).
//!
//! Topics are found from the bag's schemas unless named: the one `sensor_msgs/msg/Image` topic
//! (else the one `CompressedImage`), the one `LaserScan`, the `CameraInfo` beside the image
//! (`/ns/camera_info` for `/ns/image_raw`), and every `tf2_msgs/msg/TFMessage` topic for the
//! transforms between the laser's and the camera's frames.

use super::ros::{
    self, CameraInfo, Header, LaserScanMsg, MsgType, Stamp, TfTree, TransformStamped,
};
use super::{Occlusion, ProjectionStats, project_scan};
use crate::error::{Error, Result};
use crate::image::{DepthMap, Rgb};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::io::{BufReader, BufWriter, Read, Seek};
use std::path::{Path, PathBuf};

/// The default largest time between an image and its scan, seconds.
pub const DEFAULT_MAX_DT: f64 = 0.05;

/// The largest record read (a chunk, or one message: an 8K rgb8 image is 100 MB): a corrupt
/// length beyond it is an error, not an allocation of that size (found by the fuzzer).
pub const RECORD_LIMIT: usize = 256 << 20;

/// A channel of a bag.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelInfo {
    /// Topic.
    pub topic: String,
    /// Schema name (`sensor_msgs/msg/Image`), empty without one.
    pub schema: String,
    /// The type, when depthfuse knows it and the encoding is CDR.
    pub kind: Option<MsgType>,
    /// Messages on it, from the summary's statistics.
    pub messages: Option<u64>,
}

/// The channels listed in a bag's summary section, or None when it has none (a bag cut short
/// while recording, or written without one).
///
/// # Errors
/// An unreadable file.
pub fn channels(path: &Path) -> Result<Option<Vec<ChannelInfo>>> {
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    Ok(read_summary(&mut file).map(|s| channel_infos(&s)))
}

/// The channels of a summary, sorted by topic.
fn channel_infos(summary: &mcap::Summary) -> Vec<ChannelInfo> {
    let counts = summary.stats.as_ref().map(|s| &s.channel_message_counts);
    let mut out: Vec<ChannelInfo> = summary
        .channels
        .values()
        .map(|c| ChannelInfo {
            topic: c.topic.clone(),
            schema: c.schema.as_ref().map_or(String::new(), |s| s.name.clone()),
            kind: kind_of(c),
            messages: counts.map(|n| n.get(&c.id).copied().unwrap_or(0)),
        })
        .collect();
    out.sort_by(|a, b| a.topic.cmp(&b.topic));
    out
}

/// The summary, or None for a bag without one or whose end is damaged (the file is left
/// anywhere: rewind it after).
fn read_summary<R: Read + Seek>(file: &mut R) -> Option<mcap::Summary> {
    use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    let size = file.seek(std::io::SeekFrom::End(0)).ok()?;
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(size)
            .with_record_length_limit(RECORD_LIMIT),
    );
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).ok()?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).ok()?;
                reader.notify_seeked(pos);
            }
        }
    }
    reader.finish()
}

/// A streaming reader of a bag's messages, its records capped at [`RECORD_LIMIT`].
fn message_reader(file: std::fs::File) -> mcap::io::MessageReader<BufReader<std::fs::File>> {
    mcap::io::MessageReader::new_with_options(
        BufReader::with_capacity(1 << 20, file),
        mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(RECORD_LIMIT),
    )
}

fn kind_of(c: &mcap::Channel) -> Option<MsgType> {
    if c.message_encoding != "cdr" {
        return None;
    }
    c.schema.as_ref().and_then(|s| MsgType::from_name(&s.name))
}

/// Topics asked for by name (None: found from the schemas).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TopicRequest {
    /// The camera (`sensor_msgs/msg/Image` or `CompressedImage`).
    pub image: Option<String>,
    /// The laser (`sensor_msgs/msg/LaserScan`).
    pub scan: Option<String>,
    /// The camera's calibration (`sensor_msgs/msg/CameraInfo`).
    pub camera_info: Option<String>,
}

/// The topics a bag is read from.
#[derive(Clone, Debug, PartialEq)]
pub struct Topics {
    /// The camera.
    pub image: String,
    /// The laser.
    pub scan: String,
    /// The camera's calibration.
    pub camera_info: String,
}

impl Topics {
    /// Chooses the topics among `channels` (a bag's, from [`channels`]).
    ///
    /// # Errors
    /// A named topic missing or of the wrong type, or no (or several) candidates for one role,
    /// each naming the bag, the topics and their types.
    pub fn choose(path: &Path, channels: &[ChannelInfo], request: &TopicRequest) -> Result<Topics> {
        let listing = || {
            channels
                .iter()
                .map(|c| format!("{} ({})", c.topic, c.schema))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let pick = |role: &str, asked: &Option<String>, kinds: &[MsgType], prefer: Option<&str>| {
            if let Some(topic) = asked {
                let Some(c) = channels.iter().find(|c| &c.topic == topic) else {
                    return Err(Error::format(
                        path,
                        format!("no topic {topic} (the bag has: {})", listing()),
                    ));
                };
                return match c.kind {
                    Some(k) if kinds.contains(&k) => Ok(c.topic.clone()),
                    _ => Err(Error::format(
                        path,
                        format!(
                            "topic {topic} carries {}, not {role} ({})",
                            if c.schema.is_empty() {
                                "no schema"
                            } else {
                                &c.schema
                            },
                            kinds
                                .iter()
                                .map(|k| k.name())
                                .collect::<Vec<_>>()
                                .join(" or ")
                        ),
                    )),
                };
            }
            for kind in kinds {
                let mut found: Vec<&ChannelInfo> =
                    channels.iter().filter(|c| c.kind == Some(*kind)).collect();
                // Beside a camera, a bag often holds depth images (an RGB-D camera's, or
                // depthfuse's own output): one colour topic among them is the camera.
                let colour: Vec<&ChannelInfo> = found
                    .iter()
                    .copied()
                    .filter(|c| !c.topic.contains("depth"))
                    .collect();
                if *kind == MsgType::Image && found.len() > 1 && colour.len() == 1 {
                    found = colour;
                }
                if let Some(p) = prefer
                    && let Some(c) = found.iter().find(|c| c.topic == p)
                {
                    return Ok(c.topic.clone());
                }
                match found[..] {
                    [] => continue,
                    [one] => return Ok(one.topic.clone()),
                    _ => {
                        return Err(Error::format(
                            path,
                            format!(
                                "several {} topics ({}): choose one with --{}-topic",
                                kind.name(),
                                found
                                    .iter()
                                    .map(|c| c.topic.as_str())
                                    .collect::<Vec<_>>()
                                    .join(", "),
                                role.replace(' ', "-")
                            ),
                        ));
                    }
                }
            }
            Err(Error::format(
                path,
                format!(
                    "no {role} topic ({}) in the bag (it has: {})",
                    kinds
                        .iter()
                        .map(|k| k.name())
                        .collect::<Vec<_>>()
                        .join(" or "),
                    listing()
                ),
            ))
        };
        let image = pick(
            "image",
            &request.image,
            &[MsgType::Image, MsgType::CompressedImage],
            None,
        )?;
        let scan = pick("scan", &request.scan, &[MsgType::LaserScan], None)?;
        let beside = camera_info_beside(&image);
        let camera_info = pick(
            "camera info",
            &request.camera_info,
            &[MsgType::CameraInfo],
            Some(&beside),
        )?;
        Ok(Topics {
            image,
            scan,
            camera_info,
        })
    }
}

/// `/ns/camera_info` for `/ns/image_raw` or `/ns/image_raw/compressed` (image_transport's
/// convention).
fn camera_info_beside(image: &str) -> String {
    let base = image.strip_suffix("/compressed").unwrap_or(image);
    match base.rsplit_once('/') {
        Some((ns, _)) => format!("{ns}/camera_info"),
        None => "camera_info".into(),
    }
}

/// A message as it was in the bag, to be copied into another.
#[derive(Clone, Debug, PartialEq)]
pub struct RawMessage {
    /// Topic.
    pub topic: String,
    /// Type.
    pub kind: MsgType,
    /// Log time, nanoseconds.
    pub log_time: u64,
    /// The CDR bytes.
    pub data: Vec<u8>,
}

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

/// The next message of a bag, or why there is none. mcap 0.26 can panic on some corrupt
/// chunks (an integer underflow on a record longer than its uncompressed chunk, found by the
/// fuzzer): that is caught and reported as damage, never a crash.
fn next_message<R: Read>(
    reader: &mut mcap::io::MessageReader<R>,
) -> Option<std::result::Result<mcap::Message<'static>, String>> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| reader.next())) {
        Ok(m) => m.map(|r| r.map_err(|e| e.to_string())),
        Err(_) => Some(Err("the MCAP reader failed on a malformed record".into())),
    }
}

/// Writes a bag: ROS 2 messages in CDR with their `ros2msg` schemas, into a temporary file
/// renamed into place by [`BagWriter::finish`] (an interrupted run leaves no half bag).
pub struct BagWriter {
    path: PathBuf,
    tmp: PathBuf,
    /// Some until [`BagWriter::finish`].
    writer: Option<mcap::Writer<BufWriter<std::fs::File>>>,
    schemas: HashMap<&'static str, u16>,
    channels: HashMap<String, u16>,
    finished: bool,
}

impl BagWriter {
    /// Starts a bag at `path` (zstd-compressed chunks, the `ros2` profile).
    ///
    /// # Errors
    /// A file that cannot be created.
    pub fn create(path: &Path) -> Result<BagWriter> {
        BagWriter::with_compression(path, true)
    }

    /// [`BagWriter::create`], with zstd chunks or uncompressed ones.
    ///
    /// # Errors
    /// A file that cannot be created.
    pub fn with_compression(path: &Path, zstd: bool) -> Result<BagWriter> {
        let tmp = crate::image::temp_sibling(path)?;
        let file = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        let writer = mcap::WriteOptions::new()
            .compression(zstd.then_some(mcap::Compression::Zstd))
            .profile("ros2")
            .library(concat!("depthfuse ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| Error::format(path, e.to_string()))?;
        Ok(BagWriter {
            path: path.to_path_buf(),
            tmp,
            writer: Some(writer),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            finished: false,
        })
    }

    /// Writes one message on `topic` (its channel created at first use).
    ///
    /// # Errors
    /// A failed write.
    pub fn write(&mut self, topic: &str, kind: MsgType, log_time: u64, data: &[u8]) -> Result<()> {
        let writer = self.writer.as_mut().expect("open until finished");
        let channel = match self.channels.get(topic) {
            Some(c) => *c,
            None => {
                let schema = match self.schemas.get(kind.name()) {
                    Some(s) => *s,
                    None => {
                        let s = writer
                            .add_schema(kind.name(), "ros2msg", kind.definition().as_bytes())
                            .map_err(|e| Error::format(&self.path, e.to_string()))?;
                        self.schemas.insert(kind.name(), s);
                        s
                    }
                };
                let c = writer
                    .add_channel(schema, topic, "cdr", &BTreeMap::new())
                    .map_err(|e| Error::format(&self.path, e.to_string()))?;
                self.channels.insert(topic.to_string(), c);
                c
            }
        };
        writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: 0,
                    log_time,
                    publish_time: log_time,
                },
                data,
            )
            .map_err(|e| Error::format(&self.path, e.to_string()))
    }

    /// A message copied from another bag.
    ///
    /// # Errors
    /// A failed write.
    pub fn copy(&mut self, m: &RawMessage) -> Result<()> {
        self.write(&m.topic, m.kind, m.log_time, &m.data)
    }

    /// Ends the bag (summary and footer) and moves it into place.
    ///
    /// # Errors
    /// A failed write or rename.
    pub fn finish(mut self) -> Result<()> {
        let mut writer = self.writer.take().expect("open until finished");
        writer
            .finish()
            .map_err(|e| Error::format(&self.path, e.to_string()))?;
        writer
            .into_inner()
            .into_inner()
            .map_err(|e| Error::format(&self.path, e.to_string()))?
            .sync_all()
            .map_err(|e| Error::io(&self.tmp, e))?;
        std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))?;
        self.finished = true;
        Ok(())
    }
}

impl Drop for BagWriter {
    /// A bag never finished (an error, or nothing to write) leaves no temporary file behind.
    fn drop(&mut self) {
        if !self.finished {
            drop(self.writer.take());
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// The topics of a synthetic bag.
pub mod synthetic_topics {
    /// Camera frames, `rgb8`.
    pub const IMAGE: &str = "/camera/image_raw";
    /// The camera's calibration, one per frame.
    pub const CAMERA_INFO: &str = "/camera/camera_info";
    /// The laser.
    pub const SCAN: &str = "/scan";
    /// The mounts.
    pub const TF_STATIC: &str = "/tf_static";
    /// The simulator's dense depth (`32FC1`, metres), for scoring.
    pub const GROUND_TRUTH: &str = "/synth/depth";
    /// The camera's optical frame.
    pub const OPTICAL_FRAME: &str = "camera_optical";
    /// The camera's body frame (REP 103 axes).
    pub const CAMERA_FRAME: &str = "camera_link";
    /// The laser's frame.
    pub const LASER_FRAME: &str = "laser";
}

/// What [`write_synthetic`] wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyntheticBag {
    /// Camera frames.
    pub images: usize,
    /// Laser scans.
    pub scans: usize,
}

/// Writes a synthetic recording as a ROS 2 bag: a camera panning in one scene of `cfg` at 30 Hz
/// for `seconds`, with its planar LIDAR at `lidar_hz` (its own clock, 11 ms out of phase with
/// the camera's), each scan cast in 360 degrees from the pose at its own time. The camera
/// sits in `camera_link` (REP 103 axes), its optical frame below it, the laser on its mount
/// offset, all in `/tf_static`; each frame has its CameraInfo and the simulator's dense depth
/// (`/synth/depth`, for scoring). Stamps start at 1000 s.
///
/// # Errors
/// An invalid config, a LIDAR that is not one full-turn plane, a rate outside 1-100 Hz, or a
/// failed write.
pub fn write_synthetic(
    cfg: &crate::synth::SynthConfig,
    seconds: f64,
    lidar_hz: f64,
    out: &Path,
) -> Result<SyntheticBag> {
    use super::sequence::LaserMount;
    use synthetic_topics as t;
    if !((1.0..=100.0).contains(&lidar_hz) && seconds > 0.0 && seconds <= 3600.0) {
        return Err(Error::Invalid(format!(
            "a synthetic bag needs a LIDAR rate of 1-100 Hz and 0-3600 s (got {lidar_hz} Hz, {seconds} s)"
        )));
    }
    let mount = LaserMount::of(cfg)?;
    let scene = cfg.scene_of(0);
    let (_, view0) = crate::synth::render_frame(cfg, 0)?;
    let pose_at = |time: f64| {
        // A slow pan, +-8 degrees over 4 s: motion between a frame and its scan, as on a robot.
        let mut camera = view0.camera;
        camera.yaw_deg += 8.0 * (std::f64::consts::TAU * time / 4.0).sin() as f32;
        camera
    };
    let start = 1000.0;
    let mut bag = BagWriter::create(out)?;
    // The optical frame in camera_link: z forward = x, x right = -y, y down = -z.
    let optical = super::Transform::new([0.0; 3], [-0.5, 0.5, -0.5, 0.5])?;
    let static_header = |frame: &str| Header {
        stamp: Stamp::from_secs(start),
        frame_id: frame.into(),
    };
    let tf = vec![
        TransformStamped {
            header: static_header(t::CAMERA_FRAME),
            child_frame_id: t::OPTICAL_FRAME.into(),
            transform: optical,
        },
        TransformStamped {
            header: static_header(t::CAMERA_FRAME),
            child_frame_id: t::LASER_FRAME.into(),
            transform: optical.compose(&mount.pose),
        },
    ];
    let start_ns = Stamp::from_secs(start).nanos();
    bag.write(
        t::TF_STATIC,
        MsgType::TfMessage,
        start_ns,
        &ros::encode_tf_message(&tf),
    )?;
    let frames = (seconds * 30.0).round().max(1.0) as usize;
    let scans = ((seconds - 0.011) * lidar_hz).floor().max(0.0) as usize + 1;
    // Both streams in time order, merged.
    let mut events: Vec<(f64, bool, usize)> = (0..frames)
        .map(|i| (i as f64 / 30.0, true, i))
        .chain((0..scans).map(|k| (0.011 + k as f64 / lidar_hz, false, k)))
        .collect();
    events.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (time, is_image, n) in events {
        let stamp = Stamp::from_secs(start + time);
        let camera = pose_at(time);
        let mut rng = crate::Rng::fork(
            cfg.seed ^ 0x0062_6167,
            (2 * n + usize::from(is_image)) as u64,
        );
        if is_image {
            let view = crate::synth::scene::View { camera, ..view0 };
            let f = scene.render(&view, None, cfg.sensor_noise, &mut rng)?;
            let header = Header {
                stamp,
                frame_id: t::OPTICAL_FRAME.into(),
            };
            let ns = stamp.nanos();
            let image = ros::Image::from_rgb(header.clone(), &f.rgb);
            bag.write(t::IMAGE, MsgType::Image, ns, &ros::encode_image(&image))?;
            let info = CameraInfo::pinhole(header.clone(), cfg.width, cfg.height, &view.intrinsics);
            bag.write(
                t::CAMERA_INFO,
                MsgType::CameraInfo,
                ns,
                &ros::encode_camera_info(&info),
            )?;
            let gt = ros::Image::from_depth(header, &f.depth);
            bag.write(t::GROUND_TRUTH, MsgType::Image, ns, &ros::encode_image(&gt))?;
        } else {
            let points = crate::lidar::scan(&cfg.lidar, &scene.caster(&camera), &mut rng);
            let scan = mount.scan(&points, stamp.secs());
            let msg = LaserScanMsg {
                header: Header {
                    stamp,
                    frame_id: t::LASER_FRAME.into(),
                },
                scan,
            };
            bag.write(
                t::SCAN,
                MsgType::LaserScan,
                stamp.nanos(),
                &ros::encode_laser_scan(&msg),
            )?;
        }
    }
    bag.finish()?;
    Ok(SyntheticBag {
        images: frames,
        scans,
    })
}

/// Every message on `topic` of a bag (of a type depthfuse knows), in file order: for checks
/// and pictures of a bag `complete --bag` wrote.
///
/// # Errors
/// An unreadable or damaged bag, or a topic of a type depthfuse does not know.
pub fn read_topic(path: &Path, topic: &str) -> Result<Vec<RawMessage>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut reader = message_reader(file);
    let mut out = Vec::new();
    while let Some(m) = next_message(&mut reader) {
        let m = m.map_err(|e| Error::format(path, e))?;
        if m.channel.topic != topic {
            continue;
        }
        let kind = kind_of(&m.channel).ok_or_else(|| {
            Error::format(
                path,
                format!("topic {topic}: a message type depthfuse does not read"),
            )
        })?;
        out.push(RawMessage {
            topic: topic.to_string(),
            kind,
            log_time: m.log_time,
            data: m.data.into_owned(),
        });
    }
    Ok(out)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{SceneKind, SynthConfig};

    fn synthetic(dir: &Path, kind: SceneKind, hz: f64) -> (PathBuf, SynthConfig) {
        let cfg = SynthConfig::new(kind, 128, 96, 4);
        let path = dir.join(format!("{}.mcap", kind.name()));
        write_synthetic(&cfg, 0.5, hz, &path).unwrap();
        (path, cfg)
    }

    #[test]
    fn a_synthetic_bag_pairs_every_image_within_the_tolerance_and_lands_on_the_true_depth() {
        let dir = tempfile::tempdir().unwrap();
        for (kind, hz) in [(SceneKind::Indoor, 15.0), (SceneKind::Outdoor, 40.0)] {
            let (path, _) = synthetic(dir.path(), kind, hz);
            let chans = channels(&path).unwrap().unwrap();
            let image = chans
                .iter()
                .find(|c| c.topic == synthetic_topics::IMAGE)
                .unwrap();
            assert_eq!(image.messages, Some(15));
            // Two Image topics, the camera and the ground-truth depth: the camera is chosen.
            let topics = Topics::choose(&path, &chans, &TopicRequest::default()).unwrap();
            assert_eq!(topics.image, synthetic_topics::IMAGE);
            assert_eq!(topics.camera_info, synthetic_topics::CAMERA_INFO);
            assert_eq!(topics.scan, synthetic_topics::SCAN);
            let (frames, skipped, error) = read_all(&path, BagOptions::default()).unwrap();
            assert!(error.is_none(), "{error:?}");
            // At 15 Hz every camera frame has a scan within 1/30 s; at 40 Hz within 12.5 ms.
            assert_eq!(frames.len() + skipped.len(), 15, "{skipped:?}");
            assert!(skipped.is_empty(), "{kind}: {skipped:?}");
            let bound = 0.5 / hz + 1e-6;
            for f in &frames {
                assert!(f.scan_dt <= bound, "{kind}: {} > {bound}", f.scan_dt);
                assert!(f.stats.pixels > 5, "{kind}: {:?}", f.stats);
            }
        }
    }

    #[test]
    fn the_projected_scan_agrees_with_the_true_depth_when_camera_and_scan_coincide() {
        // At 30 Hz + 11 ms, scans and frames differ by 11 ms of a slow pan; the check is against
        // the simulator's dense depth written beside each frame.
        let dir = tempfile::tempdir().unwrap();
        let cfg = SynthConfig::new(SceneKind::Indoor, 160, 120, 9);
        let path = dir.path().join("b.mcap");
        write_synthetic(&cfg, 0.3, 30.0, &path).unwrap();
        let options = BagOptions {
            topics: TopicRequest {
                image: Some(synthetic_topics::IMAGE.into()),
                ..Default::default()
            },
            ..Default::default()
        };
        let (frames, _, error) = read_all(&path, options).unwrap();
        assert!(error.is_none());
        // Ground truth from the bag itself.
        let mut truth = HashMap::new();
        for m in read_topic(&path, synthetic_topics::GROUND_TRUTH).unwrap() {
            let img = ros::decode_image(&m.data).unwrap();
            truth.insert(img.header.stamp, img.to_depth().unwrap());
        }
        let (mut agree, mut total) = (0, 0);
        for f in &frames {
            let gt = &truth[&f.header.stamp];
            for (p, g) in f.sparse.data().iter().zip(gt.data()) {
                if *p > 0.0 && *g > 0.0 {
                    total += 1;
                    agree += usize::from((p - g).abs() <= 0.03 * g + 0.05);
                }
            }
        }
        assert!(total > 100, "{total}");
        assert!(agree as f64 >= 0.95 * total as f64, "{agree} of {total}");
    }

    #[test]
    fn bad_bags_give_errors_naming_the_file_and_topic() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = synthetic(dir.path(), SceneKind::Indoor, 20.0);
        let bytes = std::fs::read(&path).unwrap();
        // Not MCAP.
        let junk = dir.path().join("junk.mcap");
        std::fs::write(&junk, b"SQLite format 3\0 and more").unwrap();
        let e = BagFrames::open(&junk, BagOptions::default())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("junk.mcap") && e.contains("not an MCAP"), "{e}");
        // Wrong types for named topics.
        let scan_as_image = BagOptions {
            topics: TopicRequest {
                image: Some(synthetic_topics::SCAN.into()),
                ..Default::default()
            },
            ..Default::default()
        };
        let e = BagFrames::open(&path, scan_as_image)
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("/scan") && e.contains("LaserScan") && e.contains("not image"),
            "{e}"
        );
        let missing = BagOptions {
            topics: TopicRequest {
                image: Some("/nope".into()),
                ..Default::default()
            },
            ..Default::default()
        };
        let e = BagFrames::open(&path, missing).err().unwrap().to_string();
        assert!(
            e.contains("no topic /nope") && e.contains("/camera/image_raw"),
            "{e}"
        );
        // Truncated: no summary, so the first image topic is taken; the frames before the cut
        // come out, then one error.
        let cut = dir.path().join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
        assert!(channels(&cut).unwrap().is_none());
        let options = BagOptions {
            topics: TopicRequest {
                image: Some(synthetic_topics::IMAGE.into()),
                ..Default::default()
            },
            ..Default::default()
        };
        let (frames, _, error) = read_all(&cut, options.clone()).unwrap();
        let e = error.expect("truncation reported").to_string();
        assert!(e.contains("cut.mcap") && e.contains("ends early"), "{e}");
        assert!(frames.len() < 15, "{}", frames.len());
        // Corrupt bytes in the middle: an error naming the file, never a panic.
        let mut bad = bytes.clone();
        for b in &mut bad[bytes.len() / 3..bytes.len() / 3 + 64] {
            *b ^= 0x5a;
        }
        let corrupt = dir.path().join("corrupt.mcap");
        std::fs::write(&corrupt, &bad).unwrap();
        if let Ok(frames) = BagFrames::open(&corrupt, options.clone()) {
            let errors: Vec<String> = frames
                .filter_map(|i| i.err())
                .map(|e| e.to_string())
                .collect();
            assert!(
                errors.iter().all(|e| e.contains("corrupt.mcap")),
                "{errors:?}"
            );
        }
    }

    #[test]
    fn a_missing_transform_or_all_inf_scans_or_a_wrong_camera_info_skip_frames_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hand.mcap");
        let mut bag = BagWriter::create(&path).unwrap();
        let k = crate::Intrinsics {
            fx: 50.0,
            fy: 50.0,
            cx: 16.0,
            cy: 12.0,
        };
        let header = |t: f64, f: &str| Header {
            stamp: Stamp::from_secs(t),
            frame_id: f.into(),
        };
        let scan = |t: f64, r: f32| LaserScanMsg {
            header: header(t, "laser"),
            scan: crate::robot::LaserScan {
                stamp: t,
                angle_min: -0.5,
                angle_increment: 0.01,
                range_min: 0.1,
                range_max: 10.0,
                ranges: vec![r; 100],
                intensities: vec![],
            },
        };
        let ns = |t: f64| Stamp::from_secs(t).nanos();
        let rgb = Rgb::zeros(32, 24);
        // Frame 1 at t=1: no transform yet. Then the transform. Frame 2 at t=2: a scan of all
        // inf. Frame 3 at t=3: a CameraInfo of another size. Frame 4 at t=4: fine.
        let write_frame = |bag: &mut BagWriter, t: f64, w: usize, r: f32| {
            let info = CameraInfo::pinhole(header(t, "cam"), w, 24, &k);
            bag.write(
                "/cam/camera_info",
                MsgType::CameraInfo,
                ns(t),
                &ros::encode_camera_info(&info),
            )
            .unwrap();
            let img = ros::Image::from_rgb(header(t, "cam"), &rgb);
            bag.write(
                "/cam/image_raw",
                MsgType::Image,
                ns(t),
                &ros::encode_image(&img),
            )
            .unwrap();
            bag.write(
                "/scan",
                MsgType::LaserScan,
                ns(t + 0.01),
                &ros::encode_laser_scan(&scan(t + 0.01, r)),
            )
            .unwrap();
        };
        // Frame 1 at t=1 (before the transform, which tf_static latches: it applies); frame 2
        // a scan of all inf; frame 3 a CameraInfo of another size; frame 4 fine.
        write_frame(&mut bag, 1.0, 32, 2.0);
        let tf = TransformStamped {
            header: header(0.0, "cam"),
            child_frame_id: "laser".into(),
            transform: crate::robot::Transform::new([0.0, 0.1, 0.0], [0.5, -0.5, 0.5, 0.5])
                .unwrap(),
        };
        bag.write(
            "/tf_static",
            MsgType::TfMessage,
            ns(1.5),
            &ros::encode_tf_message(&[tf]),
        )
        .unwrap();
        write_frame(&mut bag, 2.0, 32, f32::INFINITY);
        write_frame(&mut bag, 3.0, 40, 2.0);
        write_frame(&mut bag, 4.0, 32, 2.0);
        bag.finish().unwrap();
        let (frames, skipped, error) = read_all(&path, BagOptions::default()).unwrap();
        assert!(error.is_none(), "{error:?}");
        let ids: Vec<&str> = frames.iter().map(|f| f.id.as_str()).collect();
        assert_eq!(ids, ["1.000000000", "4.000000000"], "{skipped:?}");
        assert!((frames[1].scan_dt - 0.01).abs() < 1e-6);
        let why: Vec<&str> = skipped.iter().map(|(_, w)| w.as_str()).collect();
        assert_eq!(why.len(), 2, "{why:?}");
        assert!(
            why[0].contains("/scan") && why[0].contains("no valid return"),
            "{}",
            why[0]
        );
        assert!(
            why[1].contains("32x24")
                && why[1].contains("40x24")
                && why[1].contains("/cam/camera_info"),
            "{}",
            why[1]
        );
        // Without the transform every frame is skipped, naming both frames.
        let no_tf = dir.path().join("no_tf.mcap");
        let mut bag = BagWriter::create(&no_tf).unwrap();
        write_frame(&mut bag, 1.0, 32, 2.0);
        write_frame(&mut bag, 2.0, 32, 2.0);
        bag.finish().unwrap();
        let (frames, skipped, _) = read_all(&no_tf, BagOptions::default()).unwrap();
        assert!(frames.is_empty());
        assert_eq!(skipped.len(), 2);
        let w = &skipped[0].1;
        assert!(
            w.contains("no transform")
                && w.contains("`laser`")
                && w.contains("`cam`")
                && w.contains("none seen"),
            "{w}"
        );
        // The lidar stopped: an image 100 ms from any scan is reported unpaired.
        let options = BagOptions {
            max_dt: 0.005,
            ..Default::default()
        };
        let (frames, skipped, _) = read_all(&path, options).unwrap();
        assert!(frames.is_empty());
        assert!(
            skipped
                .iter()
                .all(|(_, w)| w.contains("no scan on /scan within 5 ms")),
            "{skipped:?}"
        );
    }

    #[test]
    fn the_camera_info_beside_an_image_topic() {
        assert_eq!(camera_info_beside("/cam/image_raw"), "/cam/camera_info");
        assert_eq!(
            camera_info_beside("/cam/image_raw/compressed"),
            "/cam/camera_info"
        );
        assert_eq!(camera_info_beside("image"), "camera_info");
    }
}
