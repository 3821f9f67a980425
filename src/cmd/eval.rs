//! `depthfuse eval`: a network or a classical baseline over a dataset's val split at one or
//! more sparsifiers ([`EvalJob`]); prints the table and writes the result files.

use super::DeviceArgs;
use clap::Args;
use depthfuse::eval::{EvalJob, PredictorSource, results_table};
use depthfuse::infer::scale::ScaleRule;
use depthfuse::shipped_names;
use depthfuse_core::Size;
use depthfuse_core::baselines::Baseline;
use depthfuse_core::data::{Sparsifier, SparsifierList};
use std::path::PathBuf;

/// Flags of `depthfuse eval`.
#[derive(Args)]
pub struct EvalArgs {
    // The help names every shipped model (`depthfuse::shipped_names`).
    #[arg(long, conflicts_with = "model", required_unless_present = "model", help = concat!(
        "Run folder, checkpoint folder or shipped model (", shipped_names!(), ")"
    ))]
    checkpoint: Option<PathBuf>,
    /// A classical baseline instead of a network.
    #[arg(long)]
    model: Option<Baseline>,
    /// Dataset: DIR or DIR:nyu|kitti|folder (its val split).
    #[arg(long)]
    data: String,
    #[arg(long, help = super::sparsifier_help(
        "One sparsifier or a comma-separated list for a density sweep (default: the dataset's own)"
    ))]
    sparsifier: Option<SparsifierList>,
    /// Evaluate at most N frames.
    #[arg(long)]
    limit: Option<usize>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Evaluation crop HxW (default: the dataset's convention).
    #[arg(long)]
    size: Option<Size>,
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

impl EvalArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        let (device, precision) = self.run.resolve();
        let Some(source) = PredictorSource::from_flags(self.checkpoint.as_ref(), self.model) else {
            anyhow::bail!("give --checkpoint RUN or --model nearest|ipbasic");
        };
        let sparsifiers = match &self.sparsifier {
            Some(list) => list.0.clone(),
            None => vec![Sparsifier::Dataset],
        };
        let job = EvalJob {
            limit: self.limit,
            size: self.size,
            seed: self.seed,
            scale: self.scale,
            ..EvalJob::new(source, &self.data, &sparsifiers).on(device, precision)
        };
        let results = job.run(&self.out)?;
        println!("{}", results_table(&results));
        println!("wrote {}", self.out.join("metrics.json").display());
        Ok(())
    }
}
