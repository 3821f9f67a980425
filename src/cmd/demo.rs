//! `depthfuse demo`: the embedded default ([`crate::demo`]).

use super::DeviceArgs;
use crate::demo::{self, Networks, Scale};
use clap::Args;
use std::path::PathBuf;

/// Flags of `depthfuse demo`.
#[derive(Args)]
pub struct DemoArgs {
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

impl DemoArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        let (device, precision) = self.run.resolve();
        let scale = if self.quick {
            Scale::Quick
        } else {
            Scale::Full
        };
        let networks = if self.train {
            Networks::Train
        } else {
            Networks::Shipped
        };
        let report = demo::run(&self.out, scale, networks, device, precision)?;
        println!("report: {}", report.display());
        Ok(())
    }
}
