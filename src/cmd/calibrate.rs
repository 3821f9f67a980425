//! `depthfuse calibrate`: the flags of [`depthfuse::eval::calibrate`] and its summary.

use super::DeviceArgs;
use clap::Args;
use depthfuse::eval::calibrate::{CalibrateJob, calibrate};
use depthfuse_core::data::Split;
use depthfuse_core::data::sparsify::SparsifierList;
use depthfuse_core::uncertainty::CalibrationSet;
use std::path::PathBuf;

/// Flags of `depthfuse calibrate`.
#[derive(Args)]
pub struct CalibrateArgs {
    /// The model (run or checkpoint folder, or shipped name), with an uncertainty head.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Calibration data (a dataset spec, e.g. synth:indoor,seed=5): never the data you report.
    #[arg(long)]
    data: String,
    /// Its split (train or val).
    #[arg(long, default_value = "val")]
    split: Split,
    #[arg(long, default_value = "dataset", help = super::sparsifier_help(
        "Sparse inputs, comma-separated; the calibration is fitted on all of them together"
    ))]
    sparsifier: SparsifierList,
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

impl CalibrateArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        let (device, precision) = self.run.resolve();
        let job = CalibrateJob {
            model: self.checkpoint.clone(),
            data: self.data.clone(),
            split: self.split,
            sparsifiers: self.sparsifier.0.clone(),
            limit: self.limit,
            max_std: self.max_std,
            out: self.out.clone(),
            device,
            precision,
            progress: true,
        };
        let (set, out) = calibrate(&job)?;
        println!("{}", describe(&set));
        println!("calibrated model -> {}", out.display());
        Ok(())
    }
}

/// A summary of a calibration for the console.
pub fn describe(set: &CalibrationSet) -> String {
    let n = &set.network;
    let h = &set.heuristic;
    format!(
        "network: scale x{:.3}, std = {:.3} b, 90% interval +-{:.3} b\n\
         distance heuristic: b = ({:.4} + {:.4} theta){} , 90% interval +-{:.3} b\n\
         fitted on {}",
        n.scale,
        n.std_factor,
        n.half_width(n.std_factor, 0.9),
        h.a,
        h.c,
        if h.relative { " x depth" } else { " m" },
        h.calibration.half_width(h.calibration.std_factor, 0.9),
        set.fitted_on
    )
}
