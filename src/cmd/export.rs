//! `depthfuse export`: a checkpoint as a shipped model (fp16 weights, config and recipe; how
//! `models/` is made), or the weighted mean of several checkpoints of one network.

use clap::Args;
use std::path::PathBuf;

/// Flags of `depthfuse export`.
#[derive(Args)]
pub struct ExportArgs {
    /// Run folder, checkpoint folder or shipped model name. Given more than once, the model
    /// written is the weighted mean of their weights (a weight-space ensemble of one network:
    /// a model and its fine-tuned successor, or a run's epochs); refit its calibration then.
    #[arg(long, required = true)]
    checkpoint: Vec<PathBuf>,
    /// Weights of the averaged checkpoints, comma-separated, one per --checkpoint (normalised
    /// to sum 1; equal when left out).
    #[arg(long, value_delimiter = ',')]
    weights: Vec<f64>,
    /// Output folder, e.g. models/indoor.
    #[arg(long)]
    out: PathBuf,
}

impl ExportArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        let from: Vec<PathBuf> = self
            .checkpoint
            .iter()
            .map(|c| depthfuse::infer::registry::resolve_checkpoint(c))
            .collect::<Result<_, _>>()?;
        if let [one] = from.as_slice()
            && self.weights.is_empty()
        {
            let bytes = depthfuse::infer::registry::export_half(one, &self.out)?;
            println!(
                "{} -> {} (fp16 weights, {:.1} MB)",
                one.display(),
                self.out.display(),
                bytes as f64 / 1e6
            );
            return Ok(());
        }
        let bytes = depthfuse::infer::registry::export_average(&from, &self.weights, &self.out)?;
        let names: Vec<String> = from.iter().map(|p| p.display().to_string()).collect();
        println!(
            "mean of {} -> {} (fp16 weights, {:.1} MB; sources in {}; no calibration: run `depthfuse calibrate --checkpoint {}`)",
            names.join(" + "),
            self.out.display(),
            bytes as f64 / 1e6,
            depthfuse::infer::registry::AVERAGE_FILE,
            self.out.display()
        );
        Ok(())
    }
}
