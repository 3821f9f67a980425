//! `depthfuse reproduce`: the paper's tables on synthetic data ([`crate::reproduce`]).

use super::DeviceArgs;
use crate::reproduce::{self, Budget};
use anyhow::bail;
use clap::{Args, ValueEnum};
use depthfuse_core::synth::SceneKind;
use std::path::PathBuf;

/// Which tables.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Tables {
    /// Table I (rooms).
    Indoor,
    /// Table II (streets).
    Outdoor,
    /// Both.
    All,
}

/// Flags of `depthfuse reproduce`.
#[derive(Args)]
pub struct ReproduceArgs {
    /// Which tables: indoor (Table I), outdoor (Table II) or both.
    #[arg(long, value_enum, default_value_t = Tables::All)]
    kind: Tables,
    /// Output folder (KIND/data, KIND/runs, KIND/eval, KIND/results.md).
    #[arg(long)]
    out: PathBuf,
    /// cpu: under 2 hours per kind on 2 cores; paper: the paper's schedule (GPU); smoke: a quick check.
    #[arg(long, value_enum, default_value_t = Budget::Cpu)]
    budget: Budget,
    /// Continue a reproduction in --out (finished steps are kept, a started training resumes).
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    run: DeviceArgs,
}

impl ReproduceArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        let (device, precision) = self.run.resolve();
        let kinds = match self.kind {
            Tables::Indoor => vec![SceneKind::Indoor],
            Tables::Outdoor => vec![SceneKind::Outdoor],
            Tables::All => SceneKind::ALL.to_vec(),
        };
        let started = kinds.iter().any(|k| self.out.join(k.name()).exists());
        if started && !self.resume {
            bail!(
                "{} already holds a reproduction: pass --resume to continue it, or choose another --out",
                self.out.display()
            );
        }
        for md in reproduce::run(&kinds, &self.out, self.budget, device, precision)? {
            println!("results: {}", md.display());
        }
        Ok(())
    }
}
