//! `depthfuse complete`: one frame (RGB + sparse PNG16 -> dense PNG16), or a batch: a dataset,
//! a list of pairs, a recorded sequence or a ROS 2 bag ([`depthfuse::infer::batch`]).

use super::DeviceArgs;
use anyhow::bail;
use clap::Args;
use depthfuse::infer::batch::{
    BatchOptions, Frames, UncertaintyOutputs, complete_many, complete_one, summary_path,
};
use depthfuse::infer::predictor::PredictorSource;
use depthfuse::infer::scale::ScaleRule;
use depthfuse::precision::Precision;
use depthfuse::shipped_names;
use depthfuse_core::baselines::Baseline;
use depthfuse_core::data::{Sparsifier, Split};
use depthfuse_core::robot::bag::{BagOptions, TopicRequest};
use std::path::PathBuf;
use tch::Device;

/// Flags of `depthfuse complete`.
#[derive(Args)]
pub struct CompleteArgs {
    // The help names every shipped model (`depthfuse::shipped_names`).
    #[arg(long, conflicts_with = "model", help = concat!(
        "Run folder, checkpoint folder or shipped model (", shipped_names!(), "); default: the ",
        "shipped model that suits the input (outdoor when the median sparse depth is over 12 m, ",
        "else indoor)"
    ))]
    checkpoint: Option<PathBuf>,
    /// A classical baseline instead of a network.
    #[arg(long)]
    model: Option<Baseline>,
    /// Camera image (PNG) of the one frame to complete.
    #[arg(long, required_unless_present_any = ["input", "list", "sequence", "bag"], conflicts_with_all = ["input", "list", "sequence", "bag"], requires = "sparse")]
    rgb: Option<PathBuf>,
    /// Sparse depth of that frame, 16-bit PNG at value/256 m, 0 = none.
    #[arg(long, requires = "rgb")]
    sparse: Option<PathBuf>,
    /// Batch mode: every frame of a dataset (DIR or DIR:nyu|kitti|folder; see --split,
    /// --sparsifier) into the folder --out.
    #[arg(long, conflicts_with = "list")]
    input: Option<String>,
    /// Batch mode: every pair of a text file of `RGB.png SPARSE.png` lines (paths relative to
    /// the file) into the folder --out, named after the RGB files.
    #[arg(long)]
    list: Option<PathBuf>,
    /// Batch mode: a sequence folder (images/STAMP.png, scans.jsonl, camera_info.yaml,
    /// laser_to_camera.yaml): each image with the scan nearest in time (--max-dt), projected.
    #[arg(long, conflicts_with_all = ["input", "list"])]
    sequence: Option<PathBuf>,
    /// Batch mode: a ROS 2 bag (MCAP): each image with the scan nearest in time (--max-dt),
    /// projected through the bag's CameraInfo and /tf_static; into a bag (--out OUT.mcap: the
    /// depth as sensor_msgs/Image 32FC1 on /depthfuse/depth, with /depthfuse/sparse,
    /// /depthfuse/depth_std and /depthfuse/camera_info) or a folder of PNGs.
    #[arg(long, conflicts_with_all = ["input", "list", "sequence"])]
    bag: Option<PathBuf>,
    /// With --bag: the camera topic (sensor_msgs/Image or CompressedImage) [default: the bag's
    /// one colour image topic].
    #[arg(long, requires = "bag")]
    image_topic: Option<String>,
    /// With --bag: the sensor_msgs/LaserScan topic [default: the bag's one].
    #[arg(long, requires = "bag")]
    scan_topic: Option<String>,
    /// With --bag: the sensor_msgs/CameraInfo topic [default: the one beside the image topic].
    #[arg(long, requires = "bag")]
    camera_info_topic: Option<String>,
    /// With --sequence or --bag: the largest image-to-scan time difference, seconds.
    #[arg(long, default_value_t = 0.05)]
    max_dt: f64,
    /// With --input: the split (train or val).
    #[arg(long, default_value = "val")]
    split: Split,
    #[arg(long, default_value = "dataset", help = super::sparsifier_help(
        "With --input: the sparse input (default: the frames' own LIDAR channel)"
    ))]
    sparsifier: Sparsifier,
    /// Batch mode: frames of one size per network call.
    #[arg(long, default_value_t = 4)]
    batch: usize,
    /// Intrinsics file of the one frame (9 floats, K row-major): its focal length sets the scale
    /// the network runs at (--scale auto). Batch mode takes the dataset's own.
    #[arg(long)]
    intrinsics: Option<PathBuf>,
    /// The scale a network runs frames at: auto (its training scale: the frame resampled by
    /// the training focal length over the frame's, from the intrinsics or else assuming the
    /// training field of view; depth back at full size through a guided filter), native (the
    /// frame's own size) or a factor (0.25 = a quarter each way).
    #[arg(long, default_value = "auto")]
    scale: ScaleRule,
    /// Output: the dense depth PNG (16-bit, value/256 m) of one frame, or the folder of a batch
    /// (ID.png each, and complete.json: what was completed and what was skipped, and why).
    #[arg(long)]
    out: PathBuf,
    /// Also write a colourised picture: at this path for one frame; in batch mode, as
    /// ID_color.png beside each output (no value).
    #[arg(long, num_args = 0..=1)]
    color: Option<Option<PathBuf>>,
    /// Also write the per-pixel standard deviation of the depth (a model with uncertainty;
    /// PNG16, value/256 m): at this path for one frame (with --color also NAME_color.png); in
    /// batch mode as ID_std.png beside each output, or a bag's depth_std topic (no value).
    /// Without it the uncertainty head does not run.
    #[arg(long, num_args = 0..=1)]
    uncertainty: Option<Option<PathBuf>>,
    /// Write 0 (no depth) wherever the standard deviation exceeds M metres: only depth you can
    /// trust (a model with uncertainty).
    #[arg(long, value_name = "M")]
    max_std: Option<f64>,
    #[command(flatten)]
    run: DeviceArgs,
}

impl CompleteArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        let (device, precision) = self.run.resolve();
        // Without either flag, the shipped model that suits the input.
        let source = PredictorSource::from_flags(self.checkpoint.as_ref(), self.model)
            .unwrap_or(PredictorSource::Shipped);
        match self.batch_frames() {
            Some(frames) => self.run_batch(&source, &frames, device, precision),
            None => self.run_one(&source, device, precision),
        }
    }

    /// The frames of batch mode, or None for one frame.
    fn batch_frames(&self) -> Option<Frames> {
        if let Some(path) = &self.bag {
            return Some(Frames::Bag {
                path: path.clone(),
                options: BagOptions {
                    topics: TopicRequest {
                        image: self.image_topic.clone(),
                        scan: self.scan_topic.clone(),
                        camera_info: self.camera_info_topic.clone(),
                    },
                    max_dt: self.max_dt,
                    ..Default::default()
                },
            });
        }
        if let Some(dir) = &self.sequence {
            return Some(Frames::Sequence {
                dir: dir.clone(),
                max_dt: self.max_dt,
            });
        }
        match (&self.input, &self.list) {
            (Some(spec), _) => Some(Frames::Dataset {
                spec: spec.clone(),
                split: self.split,
                sparsifier: self.sparsifier.clone(),
            }),
            (None, Some(list)) => Some(Frames::List(list.clone())),
            (None, None) => None,
        }
    }

    fn run_batch(
        &self,
        source: &PredictorSource,
        frames: &Frames,
        device: Device,
        precision: Precision,
    ) -> anyhow::Result<()> {
        if matches!(self.color, Some(Some(_))) {
            bail!("in batch mode --color takes no value (pictures go beside each output)");
        }
        if matches!(self.uncertainty, Some(Some(_))) {
            bail!(
                "in batch mode --uncertainty takes no value (ID_std.png goes beside each output)"
            );
        }
        let options = BatchOptions {
            color: self.color.is_some(),
            std: self.uncertainty.is_some(),
            max_std: self.max_std,
            batch: self.batch,
            device,
            precision,
            scale: self.scale,
            progress: true,
        };
        let s = complete_many(source, frames, &self.out, &options)?;
        println!(
            "{}: {} frames completed in {:.1} s ({:.1} frames/s) -> {}",
            s.model,
            s.completed,
            s.seconds,
            s.frames_per_s,
            self.out.display()
        );
        for (id, why) in &s.skipped {
            eprintln!("skipped {id}: {why}");
        }
        if let Some(e) = &s.input_error {
            bail!("{e} ({} frames read before it were completed)", s.completed);
        }
        if !s.skipped.is_empty() {
            bail!(
                "{} of {} frames skipped (listed in {})",
                s.skipped.len(),
                s.skipped.len() + s.completed,
                summary_path(&self.out).display()
            );
        }
        Ok(())
    }

    fn run_one(
        &self,
        source: &PredictorSource,
        device: Device,
        precision: Precision,
    ) -> anyhow::Result<()> {
        let (Some(rgb), Some(sparse)) = (&self.rgb, &self.sparse) else {
            bail!("give --rgb and --sparse for one frame, or --input / --list for a batch");
        };
        let color = match &self.color {
            Some(Some(p)) => Some(p.as_path()),
            Some(None) => bail!("--color needs a path for one frame"),
            None => None,
        };
        let std = match &self.uncertainty {
            Some(Some(p)) => Some(p.clone()),
            Some(None) => bail!("--uncertainty needs a path for one frame"),
            None => None,
        };
        let stats = complete_one(
            source,
            rgb,
            sparse,
            self.intrinsics.as_deref(),
            &self.out,
            color,
            device,
            precision,
            self.scale,
            &UncertaintyOutputs {
                std,
                max_std: self.max_std,
            },
        )?;
        println!("{stats}");
        Ok(())
    }
}
