//! `depthfuse bench`: speed tables ([`crate::bench`]).

use super::DeviceArg;
use crate::bench::{self, Filter, Target};
use anyhow::Context;
use clap::Args;
use depthfuse::model::{Preset, Variant};
use depthfuse::precision::PrecisionSpec;
use depthfuse_core::Size;
use std::path::PathBuf;

/// Flags of `depthfuse bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// What to measure.
    #[arg(value_enum, default_value_t = Target::All)]
    target: Target,
    /// Precisions to time side by side (comma-separated: fp32, bf16; auto = the device's own).
    #[arg(long, value_delimiter = ',', default_value = "fp32,bf16", value_parser = precision_spec)]
    precision: Vec<PrecisionSpec>,
    /// Only this network variant.
    #[arg(long, value_enum)]
    variant: Option<Variant>,
    /// Only this preset.
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// Only this input size HxW (network rows).
    #[arg(long)]
    size: Option<Size>,
    /// `model` and `complete` with this model alone: a shipped model's name or a checkpoint
    /// folder. `model` times its network at --size (default 228x304); `complete` runs it on a
    /// street frame (1242x375) when it trained on frames wider than 2:1, else on a room
    /// (640x480).
    #[arg(long)]
    model: Option<PathBuf>,
    #[command(flatten)]
    device: DeviceArg,
    /// Also profile each network row (3 more calls under libtorch's operator profiler): print
    /// the operators that take the time, and write a Chrome trace and a CSV of self time per
    /// operator and input shapes per row into this folder.
    #[arg(long)]
    profile: Option<PathBuf>,
}

/// One precision of the list, spaces around it allowed (`fp32, bf16`).
fn precision_spec(s: &str) -> Result<PrecisionSpec, String> {
    <PrecisionSpec as clap::ValueEnum>::from_str(s.trim(), false)
        .map_err(|_| format!("`{}`: expected auto, fp32 or bf16", s.trim()))
}

impl BenchArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        let device = self.device.device;
        let precisions: Vec<_> = self.precision.iter().map(|p| p.resolve(device)).collect();
        let filter = Filter {
            variant: self.variant,
            preset: self.preset,
            size: self.size,
            model: self.model.clone(),
        };
        if let Some(dir) = &self.profile {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        bench::run(
            self.target,
            device,
            &precisions,
            &filter,
            self.profile.as_deref(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precision_list_items_may_carry_spaces_and_unknown_ones_are_named() {
        assert_eq!(precision_spec(" bf16"), Ok(PrecisionSpec::Bf16));
        assert_eq!(precision_spec("fp32 "), Ok(PrecisionSpec::Fp32));
        assert_eq!(precision_spec("auto"), Ok(PrecisionSpec::Auto));
        let err = precision_spec(" fp16").unwrap_err();
        assert!(err.contains("`fp16`") && err.contains("bf16"), "{err}");
    }
}
