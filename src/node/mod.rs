//! `depthfuse ros`: a live ROS 2 node. It subscribes to a camera, its CameraInfo, a planar
//! LIDAR and `/tf_static` over DDS (no ROS installation needed), pairs each image with its scan
//! exactly as `complete --bag` does ([`depthfuse_core::robot::pair`]), completes the depth and
//! publishes it, with its standard deviation, the projected scan and the CameraInfo, stamped
//! like the camera's image.
//!
//! Two threads: one takes messages off DDS and pairs them; the other runs the network and
//! publishes. Between them sits one slot that holds the newest paired frame, so the node never
//! queues behind the camera: a frame that a newer one replaces before the network is free is
//! dropped and counted.

pub mod dds;
pub mod stats;

use crate::error::{Error, Result};
use crate::infer::FrameRef;
use crate::infer::batch::UncertaintyOutputs;
use crate::infer::predictor::{Loaded, PredictorSource};
use crate::infer::scale::ScaleRule;
use crate::precision::Precision;
use dds::{Cdr, Reader, Writer};
use depthfuse_core::robot::Transform;
use depthfuse_core::robot::pair::{BagFrame, PairOptions, Paired, Pairer};
use depthfuse_core::robot::ros::{self, Image, MsgType, RawMessage};
use rustdds::{RTPSEntity, StatusEvented};
use stats::{Counts, Latency, NodeSummary, log_line};
use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
use tch::Device;

/// What the node subscribes to and publishes, and how it runs.
#[derive(Clone, Debug)]
pub struct NodeOptions {
    /// The camera: `sensor_msgs/msg/Image`, or `CompressedImage` for a topic ending in
    /// `/compressed`.
    pub image_topic: String,
    /// Its calibration (default: beside the image, `/ns/camera_info`).
    pub camera_info_topic: Option<String>,
    /// The planar LIDAR (`sensor_msgs/msg/LaserScan`).
    pub scan_topic: String,
    /// The laser's pose in the camera's optical frame, instead of `/tf_static` and `/tf`.
    pub transform: Option<Transform>,
    /// The outputs' namespace: `NS/depth`, `NS/depth_std`, `NS/sparse`, `NS/camera_info`.
    pub namespace: String,
    /// The node's name in the ROS 2 graph (`ros2 node list` shows `/NAME`).
    pub node_name: String,
    /// The largest image-to-scan time difference, seconds.
    pub max_dt: f64,
    /// Depth 0 wherever the standard deviation exceeds this (a model with uncertainty).
    pub max_std: Option<f64>,
    /// How often a log line is printed.
    pub log_every: Duration,
    /// Stop after this long (None: until SIGINT or SIGTERM).
    pub duration: Option<Duration>,
    /// Stop after this many completed frames.
    pub max_frames: Option<u64>,
    /// Where the summary JSON goes at the end.
    pub summary: Option<PathBuf>,
    /// The DDS domain, instead of `ROS_DOMAIN_ID`'s (a benchmark's own).
    pub domain: Option<u16>,
    /// The discovery range, instead of the one `ROS_AUTOMATIC_DISCOVERY_RANGE` names.
    pub range: Option<dds::DiscoveryRange>,
    /// The network's threads (None: one less than the CPU's cores, at least one, so that DDS
    /// and decoding have a core of their own).
    pub threads: Option<usize>,
}

impl Default for NodeOptions {
    fn default() -> Self {
        NodeOptions {
            image_topic: "/camera/image_raw".into(),
            camera_info_topic: None,
            scan_topic: "/scan".into(),
            transform: None,
            namespace: "/depthfuse".into(),
            node_name: "depthfuse".into(),
            max_dt: depthfuse_core::robot::pair::DEFAULT_MAX_DT,
            max_std: None,
            log_every: Duration::from_secs(1),
            duration: None,
            max_frames: None,
            summary: None,
            threads: None,
            domain: None,
            range: None,
        }
    }
}

/// The network's threads by default: one less than the cores, at least one. On 2 cores one
/// thread completes a frame faster than two that share their cores with DDS (measured in
/// docs/robot.md).
pub fn default_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .saturating_sub(1)
        .max(1)
}

/// The topics the node publishes under a namespace.
#[derive(Clone, Debug, PartialEq)]
pub struct OutputTopics {
    /// Completed depth, `32FC1` metres.
    pub depth: String,
    /// Its standard deviation, `32FC1` metres (a model with uncertainty).
    pub std: String,
    /// The projected scan, `32FC1` metres.
    pub sparse: String,
    /// The camera's calibration, stamped like the depth.
    pub camera_info: String,
}

impl OutputTopics {
    /// The names under `namespace` (`/depthfuse` gives the topics `complete --bag` writes).
    pub fn under(namespace: &str) -> OutputTopics {
        let ns = namespace.trim_end_matches('/');
        let ns = if ns.starts_with('/') {
            ns.to_string()
        } else {
            format!("/{ns}")
        };
        OutputTopics {
            depth: format!("{ns}/depth"),
            std: format!("{ns}/depth_std"),
            sparse: format!("{ns}/sparse"),
            camera_info: format!("{ns}/camera_info"),
        }
    }
}

/// A paired frame waiting for the network.
struct Job {
    frame: Box<BagFrame>,
    arrived: Instant,
}

/// What the two threads share.
struct Shared {
    slot: Mutex<Option<Job>>,
    ready: Condvar,
    counts: Mutex<Counts>,
    first_skip: Mutex<BTreeMap<String, String>>,
    /// Skip lines printed in the current second, to keep a flood of bad messages readable.
    logged: Mutex<(Instant, u32)>,
}

impl Shared {
    fn skip(&self, kind: &str, id: &str, why: &str) {
        self.counts.lock().expect("counts").skip(kind);
        self.first_skip
            .lock()
            .expect("first skips")
            .entry(kind.to_string())
            .or_insert_with(|| why.to_string());
        let mut logged = self.logged.lock().expect("log limit");
        if logged.0.elapsed() > Duration::from_secs(1) {
            *logged = (Instant::now(), 0);
        }
        logged.1 += 1;
        if logged.1 <= 5 {
            eprintln!("ros: skipped {id} ({kind}): {why}");
        }
    }
}

/// The readers of the node's inputs.
struct Inputs {
    image: (String, MsgType, Reader),
    camera_info: (String, Reader),
    scan: (String, Reader),
    tf: Vec<(String, Reader)>,
}

/// A writer and how many subscribers it has matched.
struct Output {
    writer: Writer,
    matched: std::cell::Cell<i32>,
}

impl Output {
    fn new(writer: Writer) -> Output {
        Output {
            writer,
            matched: std::cell::Cell::new(0),
        }
    }

    /// Whether anyone subscribes (from the writer's match events): an output nobody reads is
    /// neither computed nor sent; the depth and CameraInfo always are.
    fn subscribed(&self) -> bool {
        while let Some(status) = self.writer.try_recv_status() {
            if let rustdds::DataWriterStatus::PublicationMatched { current, .. } = status {
                self.matched.set(current.count());
            }
        }
        self.matched.get() > 0
    }

    fn send(&self, bytes: Vec<u8>, what: &str) -> Result<()> {
        self.writer
            .write(Cdr(bytes), None)
            .map_err(|e| Error::Invalid(format!("publishing the {what}: {e}")))
    }
}

/// The writers of its outputs.
struct Outputs {
    depth: Output,
    std: Output,
    sparse: Output,
    camera_info: Output,
}

/// The image message type a topic carries, by image_transport's naming.
pub fn image_kind(topic: &str) -> MsgType {
    if topic.ends_with("/compressed") {
        MsgType::CompressedImage
    } else {
        MsgType::Image
    }
}

/// Runs the node until `stop` is set (or `options.duration` / `max_frames` is reached) and
/// returns what it did.
///
/// # Errors
/// Bad topic names, DDS that cannot start, a model that cannot load, or a failed summary
/// write. Bad messages are never errors: they are skipped, logged and counted.
#[allow(clippy::too_many_arguments)]
pub fn run(
    source: &PredictorSource,
    options: &NodeOptions,
    device: Device,
    precision: Precision,
    scale: ScaleRule,
    stop: &AtomicBool,
) -> Result<NodeSummary> {
    let started = Instant::now();
    let (env_domain, env_range) = dds::ros_environment(|k| std::env::var(k).ok())?;
    let (domain, range) = (
        options.domain.unwrap_or(env_domain),
        options.range.unwrap_or(env_range),
    );
    if device == Device::Cpu {
        tch::set_num_threads(options.threads.unwrap_or_else(default_threads).max(1) as i32);
    }
    // A named checkpoint or a classical method loads now, so a wrong one fails at once; the
    // shipped model is chosen from the first frame, as `complete` does.
    let mut loaded: Option<Loaded> = match source {
        PredictorSource::Shipped => None,
        other => Some(other.load(device, precision, scale, None)?),
    };
    if let Some(l) = &loaded {
        UncertaintyOutputs {
            std: None,
            max_std: options.max_std,
        }
        .check(&l.predictor())?;
    }
    let dp = dds::participant(domain, range)?;
    let camera_info_topic = options
        .camera_info_topic
        .clone()
        .unwrap_or_else(|| depthfuse_core::robot::bag::camera_info_beside(&options.image_topic));
    let sensor = dds::sensor_qos();
    let image_kind = image_kind(&options.image_topic);
    let mut tf = Vec::new();
    if options.transform.is_none() {
        for topic in ["/tf_static", "/tf"] {
            let qos = if topic == "/tf_static" {
                dds::tf_static_qos()
            } else {
                sensor.clone()
            };
            tf.push((
                topic.to_string(),
                dds::reader(&dp, topic, MsgType::TfMessage, &qos)?,
            ));
        }
    }
    let inputs = Inputs {
        image: (
            options.image_topic.clone(),
            image_kind,
            dds::reader(&dp, &options.image_topic, image_kind, &sensor)?,
        ),
        camera_info: (
            camera_info_topic.clone(),
            dds::reader(&dp, &camera_info_topic, MsgType::CameraInfo, &sensor)?,
        ),
        scan: (
            options.scan_topic.clone(),
            dds::reader(&dp, &options.scan_topic, MsgType::LaserScan, &sensor)?,
        ),
        tf,
    };
    let names = OutputTopics::under(&options.namespace);
    let out_qos = dds::output_qos();
    let outputs = Outputs {
        depth: Output::new(dds::writer(&dp, &names.depth, MsgType::Image, &out_qos)?),
        std: Output::new(dds::writer(&dp, &names.std, MsgType::Image, &out_qos)?),
        sparse: Output::new(dds::writer(&dp, &names.sparse, MsgType::Image, &out_qos)?),
        camera_info: Output::new(dds::writer(
            &dp,
            &names.camera_info,
            MsgType::CameraInfo,
            &out_qos,
        )?),
    };
    // In the ROS 2 graph as a node, with its readers and writers.
    let readers: Vec<rustdds::GUID> = [
        inputs.image.2.guid(),
        inputs.camera_info.1.guid(),
        inputs.scan.1.guid(),
    ]
    .into_iter()
    .chain(inputs.tf.iter().map(|(_, r)| r.guid()))
    .collect();
    let writers: Vec<rustdds::GUID> = [
        &outputs.depth,
        &outputs.std,
        &outputs.sparse,
        &outputs.camera_info,
    ]
    .iter()
    .map(|o| o.writer.guid())
    .collect();
    let _announcement = dds::announce(&dp, "/", &options.node_name, &readers, &writers)?;
    let mut pairer = Pairer::new(PairOptions {
        max_dt: options.max_dt,
        wait: 0.0,
        laser_to_camera: options.transform,
        max_pending: 8,
        anticipate: true,
        ..Default::default()
    });
    pairer.topics.image = options.image_topic.clone();
    pairer.topics.scan = options.scan_topic.clone();
    pairer.topics.camera_info = camera_info_topic.clone();
    pairer.topics.tf = "/tf_static and /tf".into();
    eprintln!(
        "ros: node /{} in domain {domain}{}: {} + {} + {}{} -> {}, {}, {}, {}",
        options.node_name,
        if range == dds::DiscoveryRange::Localhost {
            " (this host only)"
        } else {
            ""
        },
        options.image_topic,
        camera_info_topic,
        options.scan_topic,
        if options.transform.is_some() {
            " (fixed transform)"
        } else {
            " + /tf_static"
        },
        names.depth,
        names.std,
        names.sparse,
        names.camera_info
    );

    let shared = Arc::new(Shared {
        slot: Mutex::new(None),
        ready: Condvar::new(),
        counts: Mutex::new(Counts::default()),
        first_skip: Mutex::new(BTreeMap::new()),
        logged: Mutex::new((Instant::now(), 0)),
    });
    let receiving = AtomicBool::new(true);
    // The summary's latencies are the last RECENT frames' (a node runs for days); the log
    // line's, those since the last line.
    let (mut latencies, mut computes, mut window) = (VecDeque::new(), VecDeque::new(), Vec::new());
    let mut model_name = None;
    let result = std::thread::scope(|scope| -> Result<()> {
        // However this thread leaves the loop (a panic too), the receiver stops, so the scope
        // can end.
        let _stop_receiver = ClearOnDrop(&receiving);
        let receiver = scope.spawn(|| receive(inputs, pairer, &shared, &receiving, started));
        let mut last_log = (Instant::now(), Counts::default());
        let outcome = loop {
            let done = stop.load(Ordering::Relaxed)
                || options.duration.is_some_and(|d| started.elapsed() >= d)
                || options
                    .max_frames
                    .is_some_and(|n| shared.counts.lock().expect("counts").completed >= n);
            if done || receiver.is_finished() {
                break Ok(());
            }
            if last_log.0.elapsed() >= options.log_every {
                let now = shared.counts.lock().expect("counts").clone();
                let secs = last_log.0.elapsed().as_secs_f64();
                eprintln!("{}", log_line(&now.since(&last_log.1), secs, &window));
                last_log = (Instant::now(), now);
                window.clear();
            }
            let job = {
                let slot = shared.slot.lock().expect("slot");
                let (mut slot, _) = shared
                    .ready
                    .wait_timeout_while(slot, Duration::from_millis(50), |s| s.is_none())
                    .expect("slot");
                slot.take()
            };
            let Some(job) = job else { continue };
            if loaded.is_none() {
                // The shipped model is chosen by the scan's depths: a scan with none in the
                // image cannot choose, the next may.
                if job.frame.sparse.count_valid() == 0 {
                    let why = "no scan point in the image to choose the shipped model by";
                    shared.skip("scan", &job.frame.id, why);
                    continue;
                }
                match source.load(device, precision, scale, Some(&job.frame.sparse)) {
                    Ok(l) => {
                        let check = UncertaintyOutputs {
                            std: None,
                            max_std: options.max_std,
                        }
                        .check(&l.predictor());
                        if let Err(e) = check {
                            break Err(e);
                        }
                        loaded = Some(l);
                    }
                    Err(e) => break Err(e),
                }
            }
            // The standard deviation costs a head and an upsampling: only when it is used.
            let wants_std = options.max_std.is_some() || outputs.std.subscribed();
            if let Some(Loaded::Network(c)) = loaded.as_mut() {
                let on = wants_std && c.has_uncertainty();
                c.set_std(on);
            }
            let predictor = loaded.as_ref().expect("loaded above").predictor();
            if model_name.is_none() {
                let frame = &job.frame;
                let at = match loaded.as_ref().and_then(|l| l.network()) {
                    Some(c) => {
                        let k = frame.camera_info.camera().ok().map(|c| c.intrinsics);
                        let size = depthfuse_core::Size::new(frame.rgb.height(), frame.rgb.width());
                        let n = c.network_size(size, k.as_ref());
                        format!(", the network at {}x{}", n.width, n.height)
                    }
                    None => String::new(),
                };
                eprintln!(
                    "ros: {} on {}x{} frames{at}",
                    predictor.name(),
                    frame.rgb.width(),
                    frame.rgb.height()
                );
                model_name = Some(predictor.name());
            }
            let t0 = Instant::now();
            let frame = &job.frame;
            let intrinsics = frame.camera_info.camera().ok().map(|c| c.intrinsics);
            let completion = match predictor.predict_frame(&FrameRef {
                rgb: &frame.rgb,
                sparse: &frame.sparse,
                intrinsics: intrinsics.as_ref(),
            }) {
                Ok(c) => c,
                Err(e) => {
                    shared.skip("network", &frame.id, &e.to_string());
                    continue;
                }
            };
            push_recent(&mut computes, t0.elapsed().as_secs_f64() * 1e3);
            let depth = UncertaintyOutputs {
                std: None,
                max_std: options.max_std,
            }
            .depth(&completion);
            if let Err(e) = publish(&outputs, frame, &depth, completion.std.as_ref()) {
                shared.skip("publish", &frame.id, &e.to_string());
                continue;
            }
            let latency = job.arrived.elapsed().as_secs_f64() * 1e3;
            push_recent(&mut latencies, latency);
            window.push(latency);
            shared.counts.lock().expect("counts").completed += 1;
        };
        receiving.store(false, Ordering::Relaxed);
        match receiver.join() {
            Ok(r) => r?,
            Err(_) => return Err(Error::Invalid("the DDS receiver thread panicked".into())),
        }
        outcome
    });
    let seconds = started.elapsed().as_secs_f64();
    let counts = shared.counts.lock().expect("counts").clone();
    let summary = NodeSummary {
        domain,
        model: model_name,
        seconds,
        completed_per_s: counts.completed as f64 / seconds.max(1e-9),
        counts,
        latency: Latency::of(latencies.make_contiguous()),
        compute: Latency::of(computes.make_contiguous()),
        first_skip: shared.first_skip.lock().expect("first skips").clone(),
    };
    if let Some(path) = &options.summary {
        let json = serde_json::to_string_pretty(&summary).expect("a summary serialises");
        depthfuse_core::image::write_atomic(path, json.as_bytes())?;
    }
    result.map(|()| summary)
}

/// Frames the summary's latencies cover: the last ones.
const RECENT: usize = 10_000;

fn push_recent(v: &mut VecDeque<f64>, x: f64) {
    if v.len() == RECENT {
        v.pop_front();
    }
    v.push_back(x);
}

/// Clears a flag when dropped.
struct ClearOnDrop<'a>(&'a AtomicBool);

impl Drop for ClearOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(false, Ordering::Relaxed);
    }
}

/// Takes every message off DDS as it comes and pairs images with scans, until `running`
/// clears. An image's arrival time rides in its `log_time` (nanoseconds since `started`).
fn receive(
    mut inputs: Inputs,
    mut pairer: Pairer,
    shared: &Shared,
    running: &AtomicBool,
    started: Instant,
) -> Result<()> {
    let since_start = || started.elapsed().as_nanos() as u64;
    while running.load(Ordering::Relaxed) {
        let mut got = false;
        let (topic, reader) = &mut inputs.camera_info;
        while let Some(data) = take(reader, topic, shared) {
            got = true;
            shared.counts.lock().expect("counts").camera_infos += 1;
            match ros::decode_camera_info(&data) {
                Ok(info) => pairer.camera_info(info),
                Err(e) => shared.skip("camera_info", "a CameraInfo", &format!("{topic}: {e}")),
            }
        }
        for (topic, reader) in &mut inputs.tf {
            while let Some(data) = take(reader, topic, shared) {
                got = true;
                match ros::decode_tf_message(&data) {
                    Ok(t) => pairer.transforms(&t),
                    Err(e) => shared.skip("transform", "a tf message", &format!("{topic}: {e}")),
                }
            }
        }
        let (topic, reader) = &mut inputs.scan;
        while let Some(data) = take(reader, topic, shared) {
            got = true;
            shared.counts.lock().expect("counts").scans += 1;
            match ros::decode_laser_scan(&data) {
                Ok(scan) => pairer.scan(scan),
                Err(e) => shared.skip("scan", "a scan", &format!("{topic}: {e}")),
            }
        }
        // Images last: an image and its CameraInfo or scan taken in the same look pair as one.
        let (topic, kind, reader) = &mut inputs.image;
        while let Some(data) = take(reader, topic, shared) {
            got = true;
            shared.counts.lock().expect("counts").images += 1;
            pairer.image(RawMessage {
                topic: topic.clone(),
                kind: *kind,
                log_time: since_start(),
                data,
            });
        }
        while let Some(p) = pairer.next() {
            match p {
                Paired::Frame(frame) => {
                    let arrived = started + Duration::from_nanos(frame.image.log_time);
                    let replaced = shared
                        .slot
                        .lock()
                        .expect("slot")
                        .replace(Job { frame, arrived });
                    if replaced.is_some() {
                        shared.counts.lock().expect("counts").dropped += 1;
                    }
                    shared.ready.notify_one();
                }
                Paired::Skipped { id, kind, why } => shared.skip(kind.name(), &id, &why),
            }
        }
        if !got {
            // DDS delivers into the readers' caches on its own thread; a short nap between
            // looks costs at most a millisecond of latency.
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    Ok(())
}

/// The next message of a reader, if any; read errors are counted, not fatal.
fn take(reader: &mut Reader, topic: &str, shared: &Shared) -> Option<Vec<u8>> {
    loop {
        match reader.take_next_sample() {
            Ok(Some(sample)) => return Some(sample.into_value().0),
            Ok(None) => return None,
            Err(e) => shared.skip("dds", topic, &format!("{topic}: DDS read failed: {e}")),
        }
    }
}

/// Publishes one completed frame, stamped and framed like its camera image.
fn publish(
    out: &Outputs,
    frame: &BagFrame,
    depth: &depthfuse_core::DepthMap,
    std: Option<&depthfuse_core::DepthMap>,
) -> Result<()> {
    let header = &frame.header;
    let image =
        |m: &depthfuse_core::DepthMap| ros::encode_image(&Image::from_depth(header.clone(), m));
    let mut info = frame.camera_info.clone();
    info.header = header.clone();
    out.camera_info
        .send(ros::encode_camera_info(&info), "camera info")?;
    if out.sparse.subscribed() {
        out.sparse.send(image(&frame.sparse), "projected scan")?;
    }
    if let Some(std) = std.filter(|_| out.std.subscribed()) {
        out.std.send(image(std), "standard deviation")?;
    }
    out.depth.send(image(depth), "depth")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_topics_sit_under_the_namespace() {
        let t = OutputTopics::under("/depthfuse");
        assert_eq!(t.depth, "/depthfuse/depth");
        assert_eq!(t.std, "/depthfuse/depth_std");
        assert_eq!(t.sparse, "/depthfuse/sparse");
        assert_eq!(t.camera_info, "/depthfuse/camera_info");
        assert_eq!(
            OutputTopics::under("robot1/depth/").depth,
            "/robot1/depth/depth"
        );
        assert_eq!(
            image_kind("/cam/image_raw/compressed"),
            MsgType::CompressedImage
        );
        assert_eq!(image_kind("/cam/image_raw"), MsgType::Image);
    }
}
