//! Pairing camera images with laser scans, for a bag read from disk and for a live node alike:
//! each image with the scan nearest in time (within a tolerance), decoded and projected through
//! its CameraInfo and the laser-to-camera transform (from tf, or fixed).
//!
//! Messages go in as they arrive ([`Pairer::scan`], [`Pairer::image`], ...); an image is paired
//! once no later scan can be nearer to it, and the results come out, in image order, from
//! [`Pairer::next`]. Time that jumps backwards (a recording played in a loop) empties what was
//! waiting, so old scans are never paired with new images.

use crate::image::{DepthMap, Rgb};
use crate::robot::ros::{
    self, CameraInfo, Header, LaserScanMsg, MsgType, RawMessage, TfTree, TransformStamped,
};
use crate::robot::{Occlusion, ProjectionStats, Transform, project_scan};
use std::collections::VecDeque;

/// The default largest time between an image and its scan, seconds.
pub const DEFAULT_MAX_DT: f64 = 0.05;

/// How far back (seconds) a stamp must go to count as time jumping backwards rather than
/// messages of two sensors arriving out of step.
pub const TIME_JUMP: f64 = 1.0;

/// One camera frame with its projected scan.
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

/// Why an image was not paired: the kinds a live node counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SkipKind {
    /// The image did not decode (malformed, or an encoding depthfuse does not read).
    Image,
    /// No scan near it in time.
    NoScan,
    /// No CameraInfo, one of another size, or one that does not describe a camera.
    CameraInfo,
    /// No transform from the laser's frame to the camera's.
    Transform,
    /// The scan could not be projected (no returns in the image, a malformed scan).
    Scan,
    /// Dropped when time jumped backwards.
    TimeJump,
}

impl SkipKind {
    /// A short name, for counts in logs and summaries.
    pub fn name(self) -> &'static str {
        match self {
            SkipKind::Image => "image",
            SkipKind::NoScan => "no_scan",
            SkipKind::CameraInfo => "camera_info",
            SkipKind::Transform => "transform",
            SkipKind::Scan => "scan",
            SkipKind::TimeJump => "time_jump",
        }
    }
}

/// What pairing yields, in image order.
#[derive(Clone, Debug)]
pub enum Paired {
    /// A frame to complete.
    Frame(Box<BagFrame>),
    /// An image that was not paired, and why.
    Skipped {
        /// The image's stamp (`SEC.NANOSEC`) or message number.
        id: String,
        /// What kind of failure.
        kind: SkipKind,
        /// Why, naming the topic.
        why: String,
    },
}

/// How images are paired with scans.
#[derive(Clone, Debug)]
pub struct PairOptions {
    /// The largest time between an image and its scan, seconds.
    pub max_dt: f64,
    /// The projection's occlusion test.
    pub occlusion: Occlusion,
    /// How long past an image's stamp the scans must reach before it is paired, seconds: a
    /// bag's messages are in log order, which may differ a little from stamp order, so it waits
    /// the whole `max_dt`; a live node, whose scans arrive in stamp order, pairs as soon as one
    /// scan stamped at or after the image is in (0).
    pub wait: f64,
    /// The laser's pose in the camera's optical frame, when it is fixed (a robot without tf):
    /// then tf messages are not needed.
    pub laser_to_camera: Option<Transform>,
    /// The most images waiting for scans: beyond it the oldest is paired with what is there
    /// (a live laser that stopped must not hold images forever).
    pub max_pending: usize,
    /// Live: pair an image at once when the laser's own rhythm says that no later scan can be
    /// nearer (the image lies in the first 40% of a scan period after the newest scan, and the
    /// next scan cannot come sooner than 80% of the shortest recent period). The pairs are the
    /// same as waiting gives, unless the laser's period shrinks by a fifth from one scan to
    /// the next.
    pub anticipate: bool,
}

impl Default for PairOptions {
    fn default() -> Self {
        PairOptions {
            max_dt: DEFAULT_MAX_DT,
            occlusion: Occlusion::default(),
            wait: DEFAULT_MAX_DT,
            laser_to_camera: None,
            max_pending: usize::MAX,
            anticipate: false,
        }
    }
}

/// The most scans kept (a camera that stopped while the laser runs must not grow them).
const MAX_SCANS: usize = 256;

/// Scan intervals remembered for the laser's period.
const INTERVALS: usize = 8;

/// The topic names used in messages about a role.
#[derive(Clone, Debug)]
pub struct PairTopics {
    /// The camera's topic.
    pub image: String,
    /// The laser's topic.
    pub scan: String,
    /// The calibration's topic.
    pub camera_info: String,
    /// Where transforms come from (tf topics, or a file).
    pub tf: String,
}

impl Default for PairTopics {
    fn default() -> Self {
        PairTopics {
            image: "(none)".into(),
            scan: "(none)".into(),
            camera_info: "(none)".into(),
            tf: "the tf topics".into(),
        }
    }
}

/// An image waiting for the scans around it.
struct PendingImage {
    stamp: f64,
    raw: RawMessage,
}

/// Images and scans in, frames out: see the module's text.
pub struct Pairer {
    options: PairOptions,
    /// Topic names, for messages.
    pub topics: PairTopics,
    scans: VecDeque<LaserScanMsg>,
    latest_scan: f64,
    /// The last intervals between consecutive scans, seconds.
    intervals: VecDeque<f64>,
    latest_image: f64,
    pending: VecDeque<PendingImage>,
    /// Recent calibrations, in arrival order: an image takes the last one stamped at or before
    /// it (or the first after).
    camera_infos: VecDeque<CameraInfo>,
    tf: TfTree,
    images_seen: usize,
    out: VecDeque<Paired>,
}

impl Pairer {
    /// A pairer with nothing in it.
    pub fn new(options: PairOptions) -> Pairer {
        Pairer {
            options,
            topics: PairTopics::default(),
            scans: VecDeque::new(),
            latest_scan: f64::NEG_INFINITY,
            intervals: VecDeque::new(),
            latest_image: f64::NEG_INFINITY,
            pending: VecDeque::new(),
            camera_infos: VecDeque::new(),
            tf: TfTree::default(),
            images_seen: 0,
            out: VecDeque::new(),
        }
    }

    /// Images handed in so far (paired, skipped or waiting).
    pub fn images_seen(&self) -> usize {
        self.images_seen
    }

    /// A laser scan.
    pub fn scan(&mut self, scan: LaserScanMsg) {
        let stamp = scan.scan.stamp;
        if stamp < self.latest_scan - TIME_JUMP {
            self.time_jumped(&format!(
                "{}: time went back {:.3} s",
                self.topics.scan,
                self.latest_scan - stamp
            ));
        }
        if stamp > self.latest_scan && self.latest_scan.is_finite() {
            self.intervals.push_back(stamp - self.latest_scan);
            if self.intervals.len() > INTERVALS {
                self.intervals.pop_front();
            }
        }
        self.latest_scan = self.latest_scan.max(stamp);
        self.scans.push_back(scan);
        self.release(false);
    }

    /// A camera calibration.
    pub fn camera_info(&mut self, info: CameraInfo) {
        self.camera_infos.push_back(info);
        // A live camera sends one per image: keep what images could still ask for.
        while self.camera_infos.len() > 64 {
            self.camera_infos.pop_front();
        }
    }

    /// Transforms (a `/tf` or `/tf_static` message).
    pub fn transforms(&mut self, transforms: &[TransformStamped]) {
        transforms.iter().for_each(|t| self.tf.add(t));
    }

    /// An image message (`sensor_msgs/msg/Image` or `CompressedImage`, CDR): only its header
    /// is read now; the pixels are decoded when it is paired.
    pub fn image(&mut self, raw: RawMessage) {
        self.images_seen += 1;
        // The stamp without decoding the pixels: the header leads both image types.
        let stamp = ros::CdrReader::new(&raw.data)
            .and_then(|mut r| r.header())
            .map(|h| h.stamp.secs());
        let stamp = match stamp {
            Ok(s) => s,
            Err(e) => {
                self.out.push_back(Paired::Skipped {
                    id: format!("image {}", self.images_seen),
                    kind: SkipKind::Image,
                    why: format!("{}: {e}", raw.topic),
                });
                return;
            }
        };
        if stamp < self.latest_image - TIME_JUMP {
            self.time_jumped(&format!(
                "{}: time went back {:.3} s",
                raw.topic,
                self.latest_image - stamp
            ));
        }
        self.latest_image = self.latest_image.max(stamp);
        self.pending.push_back(PendingImage { stamp, raw });
        while self.pending.len() > self.options.max_pending {
            let p = self
                .pending
                .pop_front()
                .expect("over the limit, so not empty");
            let item = self.pair(p);
            self.out.push_back(item);
        }
        self.release(false);
    }

    /// Pairs every image still waiting (the input ended).
    pub fn flush(&mut self) {
        self.release(true);
    }

    /// The next result, if one is ready.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Option<Paired> {
        self.out.pop_front()
    }

    /// Time went backwards: the images waiting are dropped and the scans and calibrations
    /// forgotten (all but the newest calibration, which a camera that sends it once still
    /// needs); transforms stay.
    fn time_jumped(&mut self, why: &str) {
        for p in std::mem::take(&mut self.pending) {
            self.out.push_back(Paired::Skipped {
                id: format!("{:.9}", p.stamp),
                kind: SkipKind::TimeJump,
                why: format!("{why}; images waiting for scans were dropped"),
            });
        }
        self.scans.clear();
        self.intervals.clear();
        self.latest_scan = f64::NEG_INFINITY;
        self.latest_image = f64::NEG_INFINITY;
        while self.camera_infos.len() > 1 {
            self.camera_infos.pop_front();
        }
    }

    /// Pairs the images whose scans are all in (or all of them, at the end).
    fn release(&mut self, all: bool) {
        // The shortest recent period, when the laser has shown one.
        let period = (self.options.anticipate && self.intervals.len() >= 2)
            .then(|| self.intervals.iter().copied().fold(f64::INFINITY, f64::min));
        while let Some(p) = self.pending.front() {
            let scans_in = self.latest_scan >= p.stamp + self.options.wait;
            // The next scan comes at latest + 0.8 period or later, at least 0.4 period from
            // an image within 0.4 period of the latest: no nearer than the latest is.
            let none_nearer = period.is_some_and(|t| p.stamp - self.latest_scan <= 0.4 * t);
            if !all && !scans_in && !none_nearer {
                break;
            }
            let p = self.pending.pop_front().expect("front exists");
            let item = self.pair(p);
            self.out.push_back(item);
        }
        // Scans older than any later image could use. Images come in stamp order, so none is
        // older than the newest seen; the scans of an image's time may come well before it
        // (a large image travels slower than a scan), so the newest scan does not bound them.
        // Before the first image, a second of scans is kept.
        let newest_image = if self.latest_image.is_finite() {
            self.latest_image
        } else {
            self.latest_scan - TIME_JUMP
        };
        let horizon = self.pending.front().map_or(newest_image, |p| p.stamp) - self.options.max_dt;
        while self.scans.len() > 1
            && (self.scans[1].scan.stamp < horizon || self.scans.len() > MAX_SCANS)
        {
            self.scans.pop_front();
        }
        while self.camera_infos.len() > 1 && self.camera_infos[1].header.stamp.secs() <= horizon {
            self.camera_infos.pop_front();
        }
    }

    fn pair(&self, p: PendingImage) -> Paired {
        let topic = p.raw.topic.clone();
        let skipped = |kind: SkipKind, why: String| Paired::Skipped {
            id: format!("{:.9}", p.stamp),
            kind,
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
                return skipped(
                    SkipKind::NoScan,
                    format!(
                        "{topic}: no scan on {} within {:.0} ms (the nearest is {:.0} ms away)",
                        self.topics.scan,
                        self.options.max_dt * 1e3,
                        dt * 1e3
                    ),
                );
            }
            None => {
                return skipped(
                    SkipKind::NoScan,
                    format!("{topic}: no scan on {} near it", self.topics.scan),
                );
            }
        };
        let info = self
            .camera_infos
            .iter()
            .rev()
            .find(|c| c.header.stamp.secs() <= p.stamp)
            .or(self.camera_infos.front());
        let Some(info) = info else {
            return skipped(
                SkipKind::CameraInfo,
                format!("{topic}: no CameraInfo on {}", self.topics.camera_info),
            );
        };
        let decoded = match p.raw.kind {
            MsgType::CompressedImage => ros::decode_compressed_image(&p.raw.data)
                .and_then(|m| Ok((m.header.clone(), m.to_rgb()?))),
            _ => ros::decode_image(&p.raw.data).and_then(|m| Ok((m.header.clone(), m.to_rgb()?))),
        };
        let (header, rgb) = match decoded {
            Ok(d) => d,
            Err(e) => return skipped(SkipKind::Image, format!("{topic}: {e}")),
        };
        if (rgb.width(), rgb.height()) != (info.width as usize, info.height as usize) {
            return skipped(
                SkipKind::CameraInfo,
                format!(
                    "{topic}: the image is {}x{} but its CameraInfo on {} says {}x{}",
                    rgb.width(),
                    rgb.height(),
                    self.topics.camera_info,
                    info.width,
                    info.height
                ),
            );
        }
        let camera = match info.camera() {
            Ok(c) => c,
            Err(e) => {
                return skipped(
                    SkipKind::CameraInfo,
                    format!("{}: {e}", self.topics.camera_info),
                );
            }
        };
        let laser_to_camera = match &self.options.laser_to_camera {
            Some(t) => *t,
            None => {
                let (cam_frame, laser_frame) = (&header.frame_id, &scan.header.frame_id);
                let Some(t) = self.tf.lookup(cam_frame, laser_frame) else {
                    let known = self.tf.frames();
                    return skipped(
                        SkipKind::Transform,
                        format!(
                            "no transform from the laser's frame `{laser_frame}` to the camera's `{cam_frame}` on {} ({})",
                            self.topics.tf,
                            if known.is_empty() {
                                "none seen".to_string()
                            } else {
                                format!("frames known: {}", known.join(", "))
                            }
                        ),
                    );
                };
                t
            }
        };
        match project_scan(
            &scan.scan,
            &camera,
            &laser_to_camera,
            self.options.occlusion,
        ) {
            Ok((sparse, stats)) => Paired::Frame(Box::new(BagFrame {
                id: format!("{}.{:09}", header.stamp.sec, header.stamp.nanosec),
                header,
                rgb,
                sparse,
                stats,
                scan_dt: dt,
                camera_info: info.clone(),
                image: p.raw,
            })),
            Err(e) => skipped(SkipKind::Scan, format!("{}: {e}", self.topics.scan)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::{Intrinsics, Rgb};
    use crate::robot::LaserScan;
    use crate::robot::ros::{Image, Stamp};

    const W: usize = 32;
    const H: usize = 24;

    fn header(t: f64, frame: &str) -> Header {
        Header {
            stamp: Stamp::from_secs(t),
            frame_id: frame.into(),
        }
    }

    fn image(t: f64) -> RawMessage {
        let rgb = Rgb::new(W, H, vec![0.5; W * H * 3]).unwrap();
        RawMessage {
            topic: "/cam".into(),
            kind: MsgType::Image,
            log_time: 0,
            data: ros::encode_image(&Image::from_rgb(header(t, "optical"), &rgb)),
        }
    }

    /// A level scan straight ahead, every beam returning at 3 m.
    fn scan(t: f64) -> LaserScanMsg {
        LaserScanMsg {
            header: header(t, "laser"),
            scan: LaserScan {
                stamp: t,
                angle_min: -0.5,
                angle_increment: 0.01,
                range_min: 0.1,
                range_max: 30.0,
                ranges: vec![3.0; 101],
                intensities: vec![],
            },
        }
    }

    fn info(t: f64, w: usize, h: usize) -> CameraInfo {
        let k = Intrinsics {
            fx: 20.0,
            fy: 20.0,
            cx: 15.5,
            cy: 11.5,
        };
        CameraInfo::pinhole(header(t, "optical"), w, h, &k)
    }

    /// Laser axes (x forward, y left, z up) into optical axes (x right, y down, z forward).
    fn laser_to_camera() -> Transform {
        Transform::new([0.0, 0.0, 0.0], [0.5, -0.5, 0.5, 0.5]).unwrap()
    }

    fn live() -> Pairer {
        Pairer::new(PairOptions {
            wait: 0.0,
            laser_to_camera: Some(laser_to_camera()),
            max_pending: 3,
            ..Default::default()
        })
    }

    fn anticipating() -> Pairer {
        Pairer::new(PairOptions {
            wait: 0.0,
            laser_to_camera: Some(laser_to_camera()),
            anticipate: true,
            ..Default::default()
        })
    }

    fn drain(p: &mut Pairer) -> Vec<Paired> {
        std::iter::from_fn(|| p.next()).collect()
    }

    fn frame_stamps(items: &[Paired]) -> Vec<(String, f64)> {
        items
            .iter()
            .filter_map(|i| match i {
                Paired::Frame(f) => Some((f.id.clone(), f.scan_dt)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_live_pairer_releases_an_image_once_a_later_scan_is_in_and_takes_the_nearer_scan() {
        let mut p = live();
        p.camera_info(info(9.0, W, H));
        p.scan(scan(10.00));
        p.image(image(10.02));
        // The scan at 10.00 is 20 ms away, but one at 10.03 could still be nearer: wait.
        assert!(drain(&mut p).is_empty());
        p.scan(scan(10.03));
        let out = frame_stamps(&drain(&mut p));
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].0, "10.020000000");
        assert!((out[0].1 - 0.01).abs() < 1e-9, "{out:?}");
        // The projected scan lands in the image: every beam at 3 m depth.
        p.image(image(10.04));
        p.scan(scan(10.06));
        match drain(&mut p).pop() {
            Some(Paired::Frame(f)) => {
                // A beam at angle a returning at 3 m lies 3 cos(a) ahead of the camera.
                let beams: Vec<f64> = (0..101)
                    .map(|i| 3.0 * (-0.5 + 0.01 * i as f64).cos())
                    .collect();
                let valid: Vec<f32> = f
                    .sparse
                    .data()
                    .iter()
                    .copied()
                    .filter(|d| *d > 0.0)
                    .collect();
                assert!(valid.len() > 10, "{valid:?}");
                for d in valid {
                    let nearest = beams
                        .iter()
                        .map(|b| (b - f64::from(d)).abs())
                        .fold(f64::MAX, f64::min);
                    assert!(nearest < 1e-4, "{d} is no beam's depth");
                }
            }
            other => panic!("expected a frame, got {other:?}"),
        }
    }

    #[test]
    fn anticipating_pairs_an_image_early_only_when_no_later_scan_can_be_nearer() {
        let mut p = anticipating();
        p.camera_info(info(9.0, W, H));
        for t in [10.0, 10.1, 10.2] {
            p.scan(scan(t));
        }
        // 15 ms after the latest scan of a 100 ms laser: the next (>= 10.28) is farther.
        p.image(image(10.215));
        let out = frame_stamps(&drain(&mut p));
        assert_eq!(out.len(), 1, "paired at once");
        assert!((out[0].1 - 0.015).abs() < 1e-9);
        // 70 ms after it: the next scan may be nearer, so it waits, and takes that one.
        p.image(image(10.27));
        assert!(drain(&mut p).is_empty());
        p.scan(scan(10.3));
        let out = frame_stamps(&drain(&mut p));
        assert_eq!(out.len(), 1);
        assert!((out[0].1 - 0.03).abs() < 1e-9, "{out:?}");
        // Without a rhythm yet (one scan), nothing is anticipated.
        let mut p = anticipating();
        p.camera_info(info(9.0, W, H));
        p.scan(scan(10.0));
        p.image(image(10.001));
        assert!(drain(&mut p).is_empty());
    }

    #[test]
    fn an_image_that_arrives_after_later_scans_still_gets_its_nearest_scan() {
        // The scans of 10.0 to 10.3 come in before the image of 10.01 (a camera that lags).
        let mut p = live();
        p.camera_info(info(9.0, W, H));
        p.image(image(9.9));
        p.scan(scan(9.9));
        drain(&mut p);
        for t in [10.0, 10.1, 10.2, 10.3] {
            p.scan(scan(t));
        }
        p.image(image(10.01));
        let out = frame_stamps(&drain(&mut p));
        assert_eq!(out.len(), 1);
        assert!(
            (out[0].1 - 0.01).abs() < 1e-9,
            "paired with the scan 10 ms away: {out:?}"
        );
    }

    #[test]
    fn a_bag_pairer_waits_the_whole_tolerance() {
        let mut p = Pairer::new(PairOptions {
            laser_to_camera: Some(laser_to_camera()),
            ..Default::default()
        });
        p.camera_info(info(9.0, W, H));
        p.image(image(10.0));
        p.scan(scan(10.01));
        assert!(drain(&mut p).is_empty(), "a bag waits until 10.05");
        p.scan(scan(10.06));
        assert_eq!(frame_stamps(&drain(&mut p)).len(), 1);
    }

    #[test]
    fn time_going_back_drops_what_waits_and_pairs_the_new_images_with_new_scans() {
        let mut p = live();
        p.camera_info(info(9.0, W, H));
        p.scan(scan(20.0));
        p.image(image(20.01));
        // A recording restarts at 10 s: the image waiting at 20.01 is dropped, the scan at 20 s
        // forgotten, and the new images pair with the new scans.
        p.image(image(10.0));
        p.scan(scan(10.01));
        let out = drain(&mut p);
        let jumped: Vec<&Paired> = out
            .iter()
            .filter(|i| {
                matches!(
                    i,
                    Paired::Skipped {
                        kind: SkipKind::TimeJump,
                        ..
                    }
                )
            })
            .collect();
        assert_eq!(jumped.len(), 1, "{out:?}");
        let frames = frame_stamps(&out);
        assert_eq!(frames.len(), 1, "{out:?}");
        assert_eq!(frames[0].0, "10.000000000");
        assert!((frames[0].1 - 0.01).abs() < 1e-9);
    }

    #[test]
    fn a_laser_that_stops_holds_at_most_max_pending_images() {
        let mut p = live();
        p.camera_info(info(9.0, W, H));
        p.scan(scan(10.0));
        for i in 0..5 {
            p.image(image(10.01 + 0.05 * i as f64));
        }
        let out = drain(&mut p);
        // 5 images, 3 may wait: the two oldest are paired now, with what is there.
        assert_eq!(out.len(), 2, "{out:?}");
        assert_eq!(frame_stamps(&out)[0].0, "10.010000000");
        assert!(matches!(
            out[1],
            Paired::Skipped {
                kind: SkipKind::NoScan,
                ..
            }
        ));
    }

    #[test]
    fn each_failure_is_skipped_with_its_kind() {
        let kind_of = |p: &mut Pairer| match drain(p).pop() {
            Some(Paired::Skipped { kind, why, .. }) => (kind, why),
            other => panic!("expected a skip, got {other:?}"),
        };
        // A CameraInfo of another size.
        let mut p = live();
        p.camera_info(info(9.0, W / 2, H / 2));
        p.scan(scan(10.0));
        p.image(image(10.0));
        let (kind, why) = kind_of(&mut p);
        assert_eq!(kind, SkipKind::CameraInfo);
        assert!(why.contains("32x24") && why.contains("16x12"), "{why}");
        // An image whose pixels are cut short.
        let mut p = live();
        p.camera_info(info(9.0, W, H));
        p.scan(scan(10.0));
        let mut short = image(10.0);
        short.data.truncate(short.data.len() / 2);
        p.image(short);
        assert_eq!(kind_of(&mut p).0, SkipKind::Image);
        // A scan with no returns.
        let mut p = live();
        p.camera_info(info(9.0, W, H));
        let mut empty = scan(10.0);
        empty.scan.ranges.fill(f32::INFINITY);
        p.scan(empty);
        p.image(image(10.0));
        assert_eq!(kind_of(&mut p).0, SkipKind::Scan);
        // No transform: without a fixed one, tf must name the frames.
        let mut p = Pairer::new(PairOptions {
            wait: 0.0,
            ..Default::default()
        });
        p.camera_info(info(9.0, W, H));
        p.scan(scan(10.0));
        p.image(image(10.0));
        let (kind, why) = kind_of(&mut p);
        assert_eq!(kind, SkipKind::Transform);
        assert!(
            why.contains("`laser`") && why.contains("`optical`"),
            "{why}"
        );
    }
}
