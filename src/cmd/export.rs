//! `depthfuse export`: a checkpoint as a shipped model (fp16 weights, config and recipe; how
//! `models/` is made).

use clap::Args;
use std::path::PathBuf;

/// Flags of `depthfuse export`.
#[derive(Args)]
pub struct ExportArgs {
    /// Run folder or checkpoint folder.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Output folder, e.g. models/indoor.
    #[arg(long)]
    out: PathBuf,
}

impl ExportArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        let from = crate::models::resolve_checkpoint(&self.checkpoint)?;
        let bytes = crate::models::export_half(&from, &self.out)?;
        println!(
            "{} -> {} (fp16 weights, {:.1} MB)",
            from.display(),
            self.out.display(),
            bytes as f64 / 1e6
        );
        Ok(())
    }
}
