//! `depthfuse ros`: the live ROS 2 node ([`depthfuse::node`]).

use super::DeviceArgs;
use clap::Args;
use depthfuse::infer::predictor::PredictorSource;
use depthfuse::infer::scale::ScaleRule;
use depthfuse::node::{NodeOptions, run};
use depthfuse::shipped_names;
use depthfuse_core::baselines::Baseline;
use depthfuse_core::robot::Transform;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Flags of `depthfuse ros`.
#[derive(Args)]
pub struct RosArgs {
    // The help names every shipped model (`depthfuse::shipped_names`).
    #[arg(long, conflicts_with = "model", help = concat!(
        "Run folder, checkpoint folder or shipped model (", shipped_names!(), "); default: the ",
        "shipped model that suits the first frame (outdoor when its median scan depth is over ",
        "12 m, else indoor)"
    ))]
    checkpoint: Option<PathBuf>,
    /// A classical baseline instead of a network.
    #[arg(long)]
    model: Option<Baseline>,
    /// The camera: sensor_msgs/msg/Image, or CompressedImage for a topic ending in /compressed.
    #[arg(long, default_value = "/camera/image_raw")]
    image_topic: String,
    /// The camera's sensor_msgs/msg/CameraInfo [default: beside the image topic, NS/camera_info].
    #[arg(long)]
    camera_info_topic: Option<String>,
    /// The planar LIDAR's sensor_msgs/msg/LaserScan.
    #[arg(long, default_value = "/scan")]
    scan_topic: String,
    /// The laser's pose in the camera's optical frame (laser_to_camera.yaml, as `project`
    /// reads it), for a robot without tf; default: /tf_static and /tf.
    #[arg(long, value_name = "FILE")]
    transform: Option<PathBuf>,
    /// The outputs' namespace: NS/depth, NS/depth_std, NS/sparse, NS/camera_info.
    #[arg(long, default_value = "/depthfuse")]
    namespace: String,
    /// The node's name in the ROS 2 graph (`ros2 node list`).
    #[arg(long, default_value = "depthfuse")]
    node_name: String,
    /// The largest image-to-scan time difference, seconds.
    #[arg(long, default_value_t = 0.05)]
    max_dt: f64,
    /// Publish 0 (no depth) wherever the standard deviation exceeds M metres (a model with
    /// uncertainty).
    #[arg(long, value_name = "M")]
    max_std: Option<f64>,
    /// The scale the network runs frames at: auto, native or a factor (as `complete`).
    #[arg(long, default_value = "auto")]
    scale: ScaleRule,
    /// Seconds between log lines (messages in, completed, dropped, skipped, latency).
    #[arg(long, default_value_t = 1.0)]
    log_every: f64,
    /// Stop after this many seconds [default: run until SIGINT or SIGTERM].
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Stop after this many completed frames.
    #[arg(long)]
    max_frames: Option<u64>,
    /// Write what the run did (counts, skips by reason, latency) as JSON here at the end.
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
    /// The network's threads on a CPU [default: one less than the cores, at least one].
    #[arg(long)]
    threads: Option<usize>,
    #[command(flatten)]
    run: DeviceArgs,
}

/// Set by SIGINT or SIGTERM.
static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(signal: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
    // A second Ctrl-C ends the process at once, should the first not be heard.
    // SAFETY: signal(2) is async-signal-safe.
    unsafe {
        libc::signal(signal, libc::SIG_DFL);
    }
}

fn seconds(flag: &str, v: f64) -> anyhow::Result<Duration> {
    match Duration::try_from_secs_f64(v) {
        Ok(d) if v > 0.0 => Ok(d),
        _ => anyhow::bail!("{flag} {v}: must be a number of seconds > 0"),
    }
}

impl RosArgs {
    /// Runs the node until SIGINT or SIGTERM (or --duration, --max-frames).
    pub fn run(&self) -> anyhow::Result<()> {
        let (device, precision) = self.run.resolve();
        let source = PredictorSource::from_flags(self.checkpoint.as_ref(), self.model)
            .unwrap_or(PredictorSource::Shipped);
        if !(self.max_dt.is_finite() && self.max_dt > 0.0) {
            anyhow::bail!("--max-dt {}: must be a number of seconds > 0", self.max_dt);
        }
        let options = NodeOptions {
            image_topic: self.image_topic.clone(),
            camera_info_topic: self.camera_info_topic.clone(),
            scan_topic: self.scan_topic.clone(),
            transform: self
                .transform
                .as_deref()
                .map(Transform::read_yaml)
                .transpose()?,
            namespace: self.namespace.clone(),
            node_name: self.node_name.clone(),
            max_dt: self.max_dt,
            max_std: self.max_std,
            log_every: seconds("--log-every", self.log_every)?,
            duration: self
                .duration
                .map(|d| seconds("--duration", d))
                .transpose()?,
            max_frames: self.max_frames,
            summary: self.summary.clone(),
            threads: self.threads,
            domain: None,
            range: None,
        };
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe {
            libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
            libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
        }
        let summary = run(&source, &options, device, precision, self.scale, &STOP)?;
        println!("{}", summary.line());
        for (kind, why) in &summary.first_skip {
            println!("  first {kind} skip: {why}");
        }
        Ok(())
    }
}
