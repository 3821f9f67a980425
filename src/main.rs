//! The depthfuse command line: parsing and dispatch. Each command's flags and what it does with
//! them live in its module under `cmd`; every error reaches the user as one message. The
//! commands are the binary's, over the library (`depthfuse`); `demo`, `bench` and `reproduce`
//! are the work behind the commands of those names.

mod bench;
mod cmd;
mod demo;
mod reproduce;

use clap::{Parser, Subcommand};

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
    Synth(cmd::synth::SynthArgs),
    /// Train a network (or one stage of the paper's staged training).
    Train(cmd::train::TrainArgs),
    /// Evaluate a checkpoint or a classical baseline: metrics.json, per_image.csv, density sweep.
    Eval(cmd::eval::EvalArgs),
    /// Complete one frame: RGB + sparse PNG16 -> dense PNG16 (+ a colour picture).
    Complete(cmd::complete::CompleteArgs),
    /// The embedded default: synthesise, train, evaluate and write report.html (minutes, no download).
    Demo(cmd::demo::DemoArgs),
    /// The paper's tables on synthetic data: every method, one budget, results.md + plots.
    Reproduce(cmd::reproduce::ReproduceArgs),
    /// Write a checkpoint as a shipped model: fp16 weights, config and recipe (how models/ is made).
    Export(cmd::export::ExportArgs),
    /// Print speed tables: network forward/train step, loader, scene generator.
    Bench(cmd::bench::BenchArgs),
    /// Print a network's parameter count and forward FLOPs at a size.
    Info(cmd::info::InfoArgs),
    /// Project one laser scan (LaserScan fields, a JSONL file) into a sparse depth PNG for a
    /// camera (camera_info YAML) with the laser-to-camera transform (YAML).
    Project(cmd::project::ProjectArgs),
    /// Fit a model's uncertainty calibration (and the distance-heuristic baseline) on a
    /// calibration split; stored in its config.json.
    Calibrate(cmd::calibrate::CalibrateArgs),
    /// A live ROS 2 node (no ROS install needed): camera + CameraInfo + LaserScan in over DDS,
    /// completed depth, its standard deviation and the projected scan out, at the camera's rate.
    Ros(cmd::ros::RosArgs),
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
    let result = match Cli::parse().command {
        Command::Synth(a) => a.run(),
        Command::Train(a) => a.run(),
        Command::Eval(a) => a.run(),
        Command::Complete(a) => a.run(),
        Command::Demo(a) => a.run(),
        Command::Reproduce(a) => a.run(),
        Command::Export(a) => a.run(),
        Command::Bench(a) => a.run(),
        Command::Info(a) => a.run(),
        Command::Project(a) => a.run(),
        Command::Calibrate(a) => a.run(),
        Command::Ros(a) => a.run(),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
