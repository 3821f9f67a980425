//! The depthfuse command line: a thin layer over the library. Flags are parsed here, turned into
//! the library's typed configs, and every error reaches the user as one clear message.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};
use depthfuse::core::baselines::Baseline;
use depthfuse::core::data::sparsify::Sparsifier;
use depthfuse::core::synth::{SceneKind, SynthConfig};
use depthfuse::model::{Preset, Prior, Variant};
use depthfuse::optim::OptimizerKind;
use depthfuse::precision::Precision;
use depthfuse::scale::ScaleRule;
use depthfuse::{app, bench, demo, reproduce};
use std::path::PathBuf;

/// `--precision` when not given: bf16 where the hardware has it. A bf16-trained model scored
/// within 2% of the fp32 one on the reproduction benchmark, and bf16 inference within 1% of fp32
/// on the shipped model (docs/speed.md).
const DEFAULT_PRECISION: &str = "auto";

#[derive(Parser)]
#[command(
    name = "depthfuse",
    version,
    about = "Dense depth from a planar LIDAR and one camera (inductive late fusion, Fu et al. IROS 2020)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Synthesise a dataset (RGB, dense depth, planar LIDAR) in the depthfuse folder format.
    Synth(SynthArgs),
    /// Train a network (or one stage of the paper's staged training).
    Train(TrainArgs),
    /// Evaluate a checkpoint or a classical baseline: metrics.json, per_image.csv, density sweep.
    Eval(EvalArgs),
    /// Complete one frame: RGB + sparse PNG16 -> dense PNG16 (+ a colour picture).
    Complete(CompleteArgs),
    /// The embedded default: synthesise, train, evaluate and write report.html (minutes, no download).
    Demo(DemoArgs),
    /// The paper's tables on synthetic data: every method, one budget, results.md + plots.
    Reproduce(ReproduceArgs),
    /// Write a checkpoint as a shipped model: fp16 weights, config and recipe (how models/ is made).
    Export(ExportArgs),
    /// Print speed tables: network forward/train step, loader, scene generator.
    Bench(BenchArgs),
    /// Print a network's parameter count and forward FLOPs at a size.
    Info(InfoArgs),
    /// Project one laser scan (LaserScan fields, a JSONL file) into a sparse depth PNG for a
    /// camera (camera_info YAML) with the laser-to-camera transform (YAML).
    Project(ProjectArgs),
    /// Fit a model's uncertainty calibration (and the distance-heuristic baseline) on a
    /// calibration split; stored in its config.json.
    Calibrate(CalibrateArgs),
}

#[derive(Args)]
struct CalibrateArgs {
    /// The model (run or checkpoint folder, or shipped name), with an uncertainty head.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Calibration data (a dataset spec, e.g. synth:indoor,seed=5): never the data you report.
    #[arg(long)]
    data: String,
    /// Its split.
    #[arg(long, value_enum, default_value_t = SplitChoice::Val)]
    split: SplitChoice,
    /// Sparse inputs, comma-separated; the calibration is fitted on all of them together.
    #[arg(long, default_value = "dataset")]
    sparsifier: String,
    /// Use at most N frames per sparsifier.
    #[arg(long)]
    limit: Option<usize>,
    /// The standard deviation (m) above which `eval` counts a pixel as untrustworthy
    /// (kept_share, kept_rmse): 0.5 suits rooms, 2 streets.
    #[arg(long, default_value_t = depthfuse::eval::DEFAULT_MAX_STD)]
    max_std: f64,
    /// Write the calibrated model here (weights copied) instead of into the model's folder.
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    run: DeviceArgs,
}

/// Where and in what arithmetic a network runs: the flags every network command shares.
#[derive(Args)]
struct DeviceArgs {
    /// Arithmetic: auto (bf16 where the device computes it natively: a CUDA GPU or a CPU with
    /// AVX512-BF16/AMX; else fp32), fp32, or bf16 (autocast: convolutions in bf16, weights,
    /// BatchNorm, loss and optimizer state in fp32).
    #[arg(long, default_value = DEFAULT_PRECISION)]
    precision: String,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
}

impl DeviceArgs {
    /// The device, and the precision resolved for it.
    fn resolve(&self) -> Result<(depthfuse::tch::Device, Precision)> {
        let device = app::parse_device(&self.device)?;
        Ok((device, parse_precision(&self.precision, device)?))
    }
}

#[derive(Args)]
struct SynthArgs {
    /// Scene family.
    #[arg(long, value_parser = parse_scene_kind)]
    kind: SceneKind,
    /// Number of frames (train + val).
    #[arg(long)]
    count: usize,
    /// Seed: the same seed gives byte-identical files.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Image size HxW (default 240x320 indoor, 256x832 outdoor).
    #[arg(long)]
    size: Option<String>,
    /// Planar LIDAR spec, the part after `lidar:` (default: the scene kind's preset); see docs/lidar.md.
    #[arg(long)]
    lidar: Option<String>,
    /// Fraction of scenes held out for val.
    #[arg(long, default_value_t = 0.2)]
    val_fraction: f32,
    /// Also write a picture of a few frames (rgb | depth | LIDAR points) to this PNG.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// Measure the --count frames instead of writing them: depth histogram, edges, LIDAR returns,
    /// classical baselines; prints a table and writes OUT/stats.json and OUT/stats.md.
    #[arg(long)]
    stats: bool,
    /// Write a robot's recording instead of a dataset: OUT/images/STAMP.png at 30 Hz, each with
    /// its planar scan 13 ms later in OUT/scans.jsonl, OUT/camera_info.yaml and
    /// OUT/laser_to_camera.yaml (the input of `complete --sequence` and `project`).
    #[arg(long, conflicts_with = "stats")]
    sequence: bool,
    /// Write a ROS 2 bag (MCAP) to OUT instead: a camera panning in one scene, --count frames
    /// at 30 Hz on /camera/image_raw with /camera/camera_info, the planar LIDAR on /scan at
    /// --lidar-hz on its own clock, the mounts on /tf_static, the true depth on /synth/depth.
    #[arg(long, conflicts_with_all = ["stats", "sequence"])]
    bag: bool,
    /// With --bag: the LIDAR's rate, Hz.
    #[arg(long, default_value_t = 15.0, requires = "bag")]
    lidar_hz: f64,
}

#[derive(Args)]
struct TrainArgs {
    /// Dataset: DIR (format detected), DIR:nyu|kitti|folder, or frames rendered on the fly,
    /// fresh every epoch: synth:indoor|outdoor[,size=HxW,seed=S,frames=N,val=N,randomize=0|1].
    #[arg(long)]
    data: String,
    /// Network variant [default: the config's, else inductive].
    #[arg(long, value_enum)]
    model: Option<Variant>,
    /// Sparse input: dataset, uniform:N, bernoulli:N, lidar[:...], band:N[,rows], lines:K.
    #[arg(long, default_value = "dataset")]
    sparsifier: String,
    /// Run folder (checkpoints, log, config).
    #[arg(long)]
    out: PathBuf,
    /// TOML training config (see `TrainConfig`); flags below override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Preset: network size and its training recipe (paper: SGD 0.01 x0.1/5 epochs, 30 epochs;
    /// small, tiny: Adam 1e-3 x0.3 halfway, 8 epochs); the config file and flags override it.
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// Dense classical prior the network corrects (default: the config's, else none).
    #[arg(long, value_enum)]
    prior: Option<Prior>,
    /// Epochs.
    #[arg(long)]
    epochs: Option<usize>,
    /// Batch size.
    #[arg(long)]
    batch: Option<usize>,
    /// Training crop HxW (default: the dataset's convention).
    #[arg(long)]
    size: Option<String>,
    #[command(flatten)]
    run: DeviceArgs,
    /// Seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Continue RUN from its last checkpoint.
    #[arg(long)]
    resume: bool,
    /// Staged training as in the paper.
    #[arg(long, value_enum)]
    stage: Option<app::StageKind>,
    /// Run (or checkpoint) whose context network initialises --stage fusion.
    #[arg(long)]
    init_context: Option<PathBuf>,
    /// Run (or checkpoint) whose depth network initialises --stage fusion.
    #[arg(long)]
    init_depth: Option<PathBuf>,
    /// A trained model (shipped name, run or checkpoint): without --stage, training goes on
    /// from all its weights (its network config; a fresh optimizer); with --stage uncertainty,
    /// its head trains alone.
    #[arg(long)]
    init: Option<PathBuf>,
    /// Let --init-context / --init-depth copy only the tensors that fit this network (names and
    /// shapes); without it any mismatch is an error naming the tensors.
    #[arg(long)]
    allow_partial_init: bool,
    /// Torchvision ResNet weights (safetensors) for the encoder.
    #[arg(long)]
    pretrained: Option<PathBuf>,
    /// Optimizer.
    #[arg(long, value_enum)]
    optimizer: Option<OptimizerKind>,
    /// Initial learning rate.
    #[arg(long)]
    lr: Option<f64>,
    /// Threads preparing samples.
    #[arg(long)]
    workers: Option<usize>,
    /// Use at most N training frames.
    #[arg(long)]
    train_limit: Option<usize>,
    /// Validate on at most N frames.
    #[arg(long)]
    val_limit: Option<usize>,
    /// Stop after N steps, leaving a resumable checkpoint (for testing --resume).
    #[arg(long, hide = true)]
    max_steps: Option<usize>,
    /// Data-parallel training in N local processes (Gloo on the CPU; NCCL, one GPU each, with
    /// --device cuda). --batch is per process. Under torchrun or srun (RANK, WORLD_SIZE,
    /// MASTER_ADDR, MASTER_PORT set) leave it out: see docs/distributed.md.
    #[arg(long)]
    nproc: Option<usize>,
    /// Multi-node launches: the address rank 0's rendezvous store listens on (default:
    /// MASTER_ADDR; also DEPTHFUSE_RDZV_BIND). 0.0.0.0 listens on every interface, only if you
    /// ask for it. A --nproc launch listens on loopback.
    #[arg(long, conflicts_with = "nproc")]
    rdzv_bind: Option<String>,
}

#[derive(Args)]
struct EvalArgs {
    /// Run folder, checkpoint folder or shipped model (indoor, outdoor).
    #[arg(long, conflicts_with = "model", required_unless_present = "model")]
    checkpoint: Option<PathBuf>,
    /// A classical baseline instead of a network.
    #[arg(long, value_parser = parse_baseline)]
    model: Option<Baseline>,
    /// Dataset: DIR or DIR:nyu|kitti|folder (its val split).
    #[arg(long)]
    data: String,
    /// One sparsifier or a comma-separated list for a density sweep (default: the dataset's own).
    #[arg(long)]
    sparsifier: Option<String>,
    /// Evaluate at most N frames.
    #[arg(long)]
    limit: Option<usize>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Evaluation crop HxW (default: the dataset's convention).
    #[arg(long)]
    size: Option<String>,
    #[command(flatten)]
    run: DeviceArgs,
    /// Seed of the sparse sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The scale a network runs frames at: auto (its training scale: the frame resampled by
    /// the training focal length over the frame's, from the intrinsics or else assuming the
    /// training field of view; depth back at full size through a guided filter), native (the
    /// frame's own size) or a factor (0.25 = a quarter each way).
    #[arg(long, default_value = "auto")]
    scale: ScaleRule,
}

#[derive(Args)]
struct CompleteArgs {
    /// Run folder, checkpoint folder or shipped model (indoor, outdoor); default: the shipped
    /// model that suits the input (outdoor when the median sparse depth is over 12 m).
    #[arg(long, conflicts_with = "model")]
    checkpoint: Option<PathBuf>,
    /// A classical baseline instead of a network.
    #[arg(long, value_parser = parse_baseline)]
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
    /// With --input: the split.
    #[arg(long, value_enum, default_value_t = SplitChoice::Val)]
    split: SplitChoice,
    /// With --input: the sparse input (default: the frames' own LIDAR channel).
    #[arg(long, default_value = "dataset")]
    sparsifier: String,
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
    /// One frame: also write the per-pixel standard deviation of the depth here (PNG16,
    /// value/256 m; with --color also NAME_color.png). Batch mode writes ID_std.png for a model
    /// with uncertainty anyway.
    #[arg(long, conflicts_with_all = ["input", "list", "sequence", "bag"])]
    uncertainty: Option<PathBuf>,
    /// Write 0 (no depth) wherever the standard deviation exceeds M metres: only depth you can
    /// trust (a model with uncertainty).
    #[arg(long, value_name = "M")]
    max_std: Option<f64>,
    #[command(flatten)]
    run: DeviceArgs,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum SplitChoice {
    Train,
    Val,
}

#[derive(Args)]
struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// A much smaller run (a minute) that exercises every step.
    #[arg(long)]
    quick: bool,
    /// Train the networks from scratch on the demo's scenes instead of using the shipped models.
    #[arg(long)]
    train: bool,
    #[command(flatten)]
    run: DeviceArgs,
}

#[derive(Args)]
struct ProjectArgs {
    /// Scans file: one JSON object per line with the LaserScan fields (stamp in seconds,
    /// angle_min, angle_increment, range_min, range_max, ranges; null or "inf" for no return).
    #[arg(long)]
    scans: PathBuf,
    /// The scan at this line (0-based).
    #[arg(long, conflicts_with = "stamp")]
    index: Option<usize>,
    /// The scan nearest this time (seconds).
    #[arg(long)]
    stamp: Option<f64>,
    /// With --stamp: the largest time difference accepted, seconds.
    #[arg(long, default_value_t = 0.05)]
    max_dt: f64,
    /// Camera calibration: a camera_info YAML as ROS's camera_calibration writes it.
    #[arg(long)]
    camera_info: PathBuf,
    /// The laser's pose in the camera's optical frame (translation: [x, y, z], rotation:
    /// [x, y, z, w]): p_camera = R p_laser + t.
    #[arg(long)]
    transform: PathBuf,
    /// Radius in pixels within which a nearer return hides a farther one (parallax; 0 = off).
    #[arg(long, default_value_t = 1)]
    occlusion_radius: usize,
    /// The sparse depth PNG16 (value/256 m, 0 = none), at the camera's size.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
struct ExportArgs {
    /// Run folder or checkpoint folder.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Output folder, e.g. models/indoor.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum KindChoice {
    Indoor,
    Outdoor,
    All,
}

#[derive(Args)]
struct ReproduceArgs {
    /// Which tables: indoor (Table I), outdoor (Table II) or both.
    #[arg(long, value_enum, default_value_t = KindChoice::All)]
    kind: KindChoice,
    /// Output folder (KIND/data, KIND/runs, KIND/eval, KIND/results.md).
    #[arg(long)]
    out: PathBuf,
    /// cpu: under 2 hours per kind on 2 cores; paper: the paper's schedule (GPU); smoke: a quick check.
    #[arg(long, value_enum, default_value_t = reproduce::Budget::Cpu)]
    budget: reproduce::Budget,
    /// Continue a reproduction in --out (finished steps are kept, a started training resumes).
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    run: DeviceArgs,
}

#[derive(Args)]
struct BenchArgs {
    /// What to measure.
    #[arg(value_enum, default_value_t = bench::Target::All)]
    target: bench::Target,
    /// Precisions to time side by side (comma-separated: fp32, bf16; auto = the device's own).
    #[arg(long, default_value = "fp32,bf16")]
    precision: String,
    /// Only this network variant.
    #[arg(long, value_enum)]
    variant: Option<Variant>,
    /// Only this preset.
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// Only this input size HxW (network rows).
    #[arg(long)]
    size: Option<String>,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Also profile each network row (3 more calls under libtorch's operator profiler): print
    /// the operators that take the time, and write a Chrome trace and a CSV of self time per
    /// operator and input shapes per row into this folder.
    #[arg(long)]
    profile: Option<PathBuf>,
}

#[derive(Args)]
struct InfoArgs {
    /// Network variant.
    #[arg(long, value_enum, default_value_t = Variant::Inductive)]
    model: Variant,
    /// Size preset.
    #[arg(long, value_enum, default_value_t = Preset::Paper)]
    preset: Preset,
    /// Input size HxW for the FLOP count.
    #[arg(long, default_value = "228x304")]
    size: String,
}

fn parse_scene_kind(s: &str) -> Result<SceneKind, String> {
    s.parse().map_err(|e| format!("{e}"))
}

fn parse_baseline(s: &str) -> Result<Baseline, String> {
    s.parse().map_err(|e| format!("{e}"))
}

/// libtorch allocates and frees tensors of tens of MB every step. glibc serves those with fresh
/// mmaps that the kernel must zero on first touch, which made a CPU training step 2x slower
/// (most of it system time); keeping them on the heap lets freed blocks be reused.
fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; called before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}

fn main() {
    tune_allocator();
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Synth(a) => {
            let mut cfg = SynthConfig::new(a.kind, 0, 0, a.seed);
            let (h, w) = match &a.size {
                Some(s) => app::parse_size(s)?,
                None => app::default_synth_size(a.kind),
            };
            cfg = SynthConfig {
                width: w,
                height: h,
                val_fraction: a.val_fraction,
                ..cfg
            };
            if let Some(spec) = &a.lidar {
                cfg.lidar = depthfuse::core::lidar::LidarSpec::parse(spec).context("--lidar")?;
            }
            if a.bag {
                let b = depthfuse::core::robot::bag::write_synthetic(
                    &cfg,
                    a.count as f64 / 30.0,
                    a.lidar_hz,
                    &a.out,
                )?;
                println!(
                    "wrote a ROS 2 bag of {} frames ({h}x{w}, 30 Hz) and {} scans ({} Hz) to {}",
                    b.images,
                    b.scans,
                    a.lidar_hz,
                    a.out.display()
                );
                return Ok(());
            }
            if a.sequence {
                let n = depthfuse::core::robot::sequence::write_synthetic(&cfg, a.count, &a.out)?;
                println!(
                    "wrote a sequence of {n} frames ({h}x{w}) to {}",
                    a.out.display()
                );
                return Ok(());
            }
            if a.stats {
                let table = app::synth_stats(&cfg, a.count, &a.out)?;
                println!("{table}");
                return Ok(());
            }
            let manifest = app::synthesise(&cfg, a.count, &a.out, true)?;
            if let Some(p) = &a.preview {
                app::synth_preview(&cfg, 3, p)?;
                println!("preview: {}", p.display());
            }
            println!(
                "wrote {} train + {} val frames ({h}x{w}) to {}",
                manifest.train,
                manifest.val,
                a.out.display()
            );
            if manifest.val == 0 || manifest.train == 0 {
                eprintln!(
                    "warning: a split is empty (scenes are assigned whole, {} frames each): raise --count or adjust --val-fraction",
                    depthfuse::core::synth::FRAMES_PER_SCENE
                );
            }
            Ok(())
        }
        Command::Train(a) => train(a),
        Command::Eval(a) => {
            let (device, precision) = a.run.resolve()?;
            let predictor_source = match (&a.checkpoint, a.model) {
                (Some(c), _) => app::PredictorSource::Checkpoint(c.clone()),
                (None, Some(b)) => app::PredictorSource::Classical(b),
                (None, None) => bail!("give --checkpoint RUN or --model nearest|ipbasic"),
            };
            let size = a.size.as_deref().map(app::parse_size).transpose()?;
            let sparsifiers = match &a.sparsifier {
                Some(s) => app::split_sparsifiers(s)?,
                None => vec![Sparsifier::Dataset],
            };
            let results = app::evaluate_command(
                &predictor_source,
                &a.data,
                &sparsifiers,
                a.limit,
                size,
                a.seed,
                device,
                precision,
                a.scale,
                &a.out,
                true,
            )?;
            app::print_results(&results);
            println!("wrote {}", a.out.join("metrics.json").display());
            Ok(())
        }
        Command::Complete(a) => {
            let (device, precision) = a.run.resolve()?;
            let source = match (&a.checkpoint, a.model) {
                (Some(c), _) => app::PredictorSource::Checkpoint(c.clone()),
                (None, Some(b)) => app::PredictorSource::Classical(b),
                (None, None) => app::PredictorSource::Shipped,
            };
            let frames = match (&a.input, &a.list) {
                _ if a.bag.is_some() => Some(depthfuse::complete::Frames::Bag {
                    path: a.bag.clone().expect("checked"),
                    options: depthfuse::core::robot::bag::BagOptions {
                        topics: depthfuse::core::robot::bag::TopicRequest {
                            image: a.image_topic.clone(),
                            scan: a.scan_topic.clone(),
                            camera_info: a.camera_info_topic.clone(),
                        },
                        max_dt: a.max_dt,
                        ..Default::default()
                    },
                }),
                _ if a.sequence.is_some() => Some(depthfuse::complete::Frames::Sequence {
                    dir: a.sequence.clone().expect("checked"),
                    max_dt: a.max_dt,
                }),
                (Some(spec), _) => Some(depthfuse::complete::Frames::Dataset {
                    spec: spec.clone(),
                    split: match a.split {
                        SplitChoice::Train => depthfuse::core::data::Split::Train,
                        SplitChoice::Val => depthfuse::core::data::Split::Val,
                    },
                    sparsifier: Sparsifier::parse(&a.sparsifier).context("--sparsifier")?,
                }),
                (None, Some(list)) => Some(depthfuse::complete::Frames::List(list.clone())),
                (None, None) => None,
            };
            if let Some(frames) = frames {
                if matches!(a.color, Some(Some(_))) {
                    bail!("in batch mode --color takes no value (pictures go beside each output)");
                }
                let s = depthfuse::complete::complete_many(
                    &source,
                    &frames,
                    &a.out,
                    a.color.is_some(),
                    a.batch,
                    device,
                    precision,
                    a.scale,
                    a.max_std,
                    true,
                )?;
                println!(
                    "{}: {} frames completed in {:.1} s ({:.1} frames/s) -> {}",
                    s.model,
                    s.completed,
                    s.seconds,
                    s.frames_per_s,
                    a.out.display()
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
                        depthfuse::complete::summary_path(&a.out).display()
                    );
                }
                return Ok(());
            }
            let (Some(rgb), Some(sparse)) = (&a.rgb, &a.sparse) else {
                bail!("give --rgb and --sparse for one frame, or --input / --list for a batch");
            };
            let color = match &a.color {
                Some(Some(p)) => Some(p.as_path()),
                Some(None) => bail!("--color needs a path for one frame"),
                None => None,
            };
            let stats = app::complete_command(
                &source,
                rgb,
                sparse,
                a.intrinsics.as_deref(),
                &a.out,
                color,
                device,
                precision,
                a.scale,
                &app::UncertaintyOutputs {
                    std: a.uncertainty.clone(),
                    max_std: a.max_std,
                },
            )?;
            println!("{stats}");
            Ok(())
        }
        Command::Export(a) => {
            let from = depthfuse::models::resolve_checkpoint(&a.checkpoint)?;
            let bytes = depthfuse::models::export_half(&from, &a.out)?;
            println!(
                "{} -> {} (fp16 weights, {:.1} MB)",
                from.display(),
                a.out.display(),
                bytes as f64 / 1e6
            );
            Ok(())
        }
        Command::Reproduce(a) => {
            let (device, precision) = a.run.resolve()?;
            let kinds = match a.kind {
                KindChoice::Indoor => vec![SceneKind::Indoor],
                KindChoice::Outdoor => vec![SceneKind::Outdoor],
                KindChoice::All => SceneKind::ALL.to_vec(),
            };
            let started = kinds.iter().any(|k| a.out.join(k.name()).exists());
            if started && !a.resume {
                bail!(
                    "{} already holds a reproduction: pass --resume to continue it, or choose another --out",
                    a.out.display()
                );
            }
            for md in reproduce::run(&kinds, &a.out, a.budget, device, precision)? {
                println!("results: {}", md.display());
            }
            Ok(())
        }
        Command::Demo(a) => {
            let (device, precision) = a.run.resolve()?;
            let report = demo::run(
                &a.out,
                if a.quick {
                    demo::Scale::Quick
                } else {
                    demo::Scale::Full
                },
                if a.train {
                    demo::Networks::Train
                } else {
                    demo::Networks::Shipped
                },
                device,
                precision,
            )?;
            println!("report: {}", report.display());
            Ok(())
        }
        Command::Bench(a) => {
            let device = app::parse_device(&a.device)?;
            let precisions = a
                .precision
                .split(',')
                .map(|p| parse_precision(p.trim(), device))
                .collect::<anyhow::Result<Vec<_>>>()?;
            let size = match &a.size {
                Some(s) => {
                    let (h, w) = app::parse_size(s)?;
                    Some((h as i64, w as i64))
                }
                None => None,
            };
            let filter = bench::Filter {
                variant: a.variant,
                preset: a.preset,
                size,
            };
            if let Some(dir) = &a.profile {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("cannot create {}", dir.display()))?;
            }
            bench::run(a.target, device, &precisions, &filter, a.profile.as_deref())
        }
        Command::Calibrate(a) => {
            let (device, precision) = a.run.resolve()?;
            let job = depthfuse::cmd::calibrate::CalibrateJob {
                model: a.checkpoint.clone(),
                data: a.data.clone(),
                split: match a.split {
                    SplitChoice::Train => depthfuse::core::data::Split::Train,
                    SplitChoice::Val => depthfuse::core::data::Split::Val,
                },
                sparsifiers: app::split_sparsifiers(&a.sparsifier)?,
                limit: a.limit,
                max_std: a.max_std,
                out: a.out.clone(),
                device,
                precision,
                progress: true,
            };
            let (set, out) = depthfuse::cmd::calibrate::calibrate(&job)?;
            println!("{}", depthfuse::cmd::calibrate::describe(&set));
            println!("calibrated model -> {}", out.display());
            Ok(())
        }
        Command::Project(a) => {
            let pick = match (a.index, a.stamp) {
                (Some(i), _) => depthfuse::cmd::project::Pick::Index(i),
                (None, Some(t)) => depthfuse::cmd::project::Pick::Stamp {
                    at: t,
                    max_dt: a.max_dt,
                },
                (None, None) => depthfuse::cmd::project::Pick::Index(0),
            };
            let occlusion = depthfuse::core::robot::Occlusion {
                radius: a.occlusion_radius,
                ..Default::default()
            };
            let st = depthfuse::cmd::project::project_command(
                &a.scans,
                pick,
                &a.camera_info,
                &a.transform,
                occlusion,
                &a.out,
            )?;
            println!(
                "{} returns: {} outside the image, {} occluded; {} pixels -> {}",
                st.returns,
                st.outside,
                st.occluded,
                st.pixels,
                a.out.display()
            );
            Ok(())
        }
        Command::Info(a) => {
            let (h, w) = app::parse_size(&a.size)?;
            println!("{}", app::model_info(a.model, a.preset, h, w)?);
            Ok(())
        }
    }
}

/// Set by `--nproc` in its ranks' environment: the launcher's pid.
const NPROC_PARENT: &str = "DEPTHFUSE_NPROC_PARENT";

/// `train --nproc N`: runs this same command as N worker processes on this machine (ranks 0..N,
/// a free local port for the rendezvous), as torchrun would, and waits for them. When one fails,
/// the others are stopped, and the error names the rank.
fn launch_local(n: usize) -> Result<()> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let exe = std::env::current_exe()?;
    // The same arguments without --nproc N / --nproc=N.
    let mut args: Vec<std::ffi::OsString> = Vec::new();
    let mut skip = false;
    for arg in std::env::args_os().skip(1) {
        if skip {
            skip = false;
            continue;
        }
        match arg.to_str() {
            Some("--nproc") => skip = true,
            Some(a) if a.starts_with("--nproc=") => {}
            _ => args.push(arg),
        }
    }
    // The ranks share this machine's cores: give each its share of libtorch's threads (as
    // torchrun does), unless the caller chose.
    let threads = std::env::var("OMP_NUM_THREADS").unwrap_or_else(|_| {
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        (cores / n).max(1).to_string()
    });
    eprintln!("starting {n} ranks (gloo rendezvous at 127.0.0.1:{port}, {threads} threads each)");
    let mut children = Vec::new();
    for rank in 0..n {
        let child = std::process::Command::new(&exe)
            .args(&args)
            .env("OMP_NUM_THREADS", &threads)
            .env(NPROC_PARENT, std::process::id().to_string())
            .env("RANK", rank.to_string())
            .env("LOCAL_RANK", rank.to_string())
            .env("WORLD_SIZE", n.to_string())
            .env("MASTER_ADDR", "127.0.0.1")
            .env("MASTER_PORT", port.to_string())
            .spawn()
            .with_context(|| format!("starting rank {rank}"))?;
        children.push(Some(child));
    }
    let mut failed: Option<String> = None;
    let mut stop_at: Option<std::time::Instant> = None;
    while children.iter().any(Option::is_some) {
        for (rank, slot) in children.iter_mut().enumerate() {
            let Some(child) = slot else { continue };
            if let Some(status) = child.try_wait()? {
                *slot = None;
                if !status.success() && failed.is_none() {
                    use std::os::unix::process::ExitStatusExt;
                    let how = match status.signal() {
                        Some(sig) => format!("was killed by signal {sig}"),
                        None => format!("exited with {status}"),
                    };
                    failed = Some(format!("rank {rank} of {n} {how}"));
                    // The others see the broken group at their next collective; give them
                    // that long to stop cleanly before they are killed.
                    stop_at = Some(std::time::Instant::now() + std::time::Duration::from_secs(30));
                }
            }
        }
        if let Some(t) = stop_at
            && std::time::Instant::now() > t
        {
            for child in children.iter_mut().flatten() {
                let _ = child.kill();
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    match failed {
        Some(why) => bail!("{why}; the group stopped (resume with --resume --nproc {n})"),
        None => Ok(()),
    }
}

fn parse_precision(text: &str, device: depthfuse::tch::Device) -> Result<Precision> {
    Precision::parse(text, device).map_err(|e| anyhow::anyhow!("--precision: {e}"))
}

fn train(a: TrainArgs) -> Result<()> {
    if let Some(n) = a.nproc {
        if std::env::var_os("WORLD_SIZE").is_some() {
            bail!(
                "--nproc starts its own group: leave it out under torchrun or srun (WORLD_SIZE is set)"
            );
        }
        if n == 0 {
            bail!("--nproc must be at least 1");
        }
        if n > 1 {
            return launch_local(n);
        }
    }
    if let Some(parent) = std::env::var(NPROC_PARENT)
        .ok()
        .and_then(|p| p.parse::<i32>().ok())
    {
        // A rank started by --nproc dies with its launcher (a killed launcher leaves no
        // orphaned group training on).
        // SAFETY: prctl(PR_SET_PDEATHSIG) only sets this process's parent-death signal.
        unsafe {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            if libc::getppid() != parent {
                std::process::exit(1);
            }
        }
    }
    let launch = depthfuse::distributed::Launch::from_env()?
        .filter(|l| l.world_size > 1)
        .map(|mut l| {
            if let Some(addr) = &a.rdzv_bind {
                l.bind_addr = addr.clone();
            }
            l
        });
    let mut device = app::parse_device(&a.run.device)?;
    if let (Some(l), true) = (&launch, device.is_cuda()) {
        // One GPU per local rank, as torchrun's LOCAL_RANK means.
        device = app::parse_device(&format!("cuda:{}", l.local_rank))?;
    }
    let lead = launch.as_ref().is_none_or(|l| l.rank == 0);
    let group = launch
        .map(|l| {
            depthfuse::distributed::ProcessGroup::join(l, device, depthfuse::distributed::timeout())
                .map(std::sync::Arc::new)
        })
        .transpose()?;
    let overrides = depthfuse::train::TrainOverrides {
        preset: a.preset,
        variant: a.model,
        prior: a.prior,
        epochs: a.epochs,
        batch: a.batch,
        seed: a.seed,
        workers: a.workers,
        optimizer: a.optimizer,
        lr: a.lr,
        train_limit: a.train_limit,
        val_limit: a.val_limit,
        precision: Some(parse_precision(&a.run.precision, device)?),
    };
    let cfg = depthfuse::train::resolve_config(a.config.as_deref(), &overrides)?;
    let size = a.size.as_deref().map(app::parse_size).transpose()?;
    let sparsifier = Sparsifier::parse(&a.sparsifier).context("--sparsifier")?;
    let job = app::TrainJob {
        data: a.data.clone(),
        sparsifier,
        size,
        device,
        resume: a.resume,
        pretrained: a.pretrained.clone(),
        allow_partial_init: a.allow_partial_init,
        max_steps: a.max_steps,
        progress: lead,
        group,
    };
    let stage = a.stage;
    if stage.is_none() && (a.init_context.is_some() || a.init_depth.is_some()) {
        bail!("--init-context / --init-depth only apply to --stage fusion");
    }
    if stage.is_some() && stage != Some(app::StageKind::Uncertainty) && a.init.is_some() {
        bail!("--init applies to a plain run (training on from a model) or --stage uncertainty");
    }
    let summary = app::train_command(
        &cfg,
        &job,
        stage,
        a.init_context.as_deref(),
        a.init_depth.as_deref(),
        a.init.as_deref(),
        &a.out,
    )?;
    if !lead {
        return Ok(());
    }
    println!(
        "done: {} steps, best val RMSE {:.4} m (epoch {}), checkpoints in {}",
        summary.steps,
        summary.best_rmse,
        summary.best_epoch + 1,
        a.out.display()
    );
    Ok(())
}
