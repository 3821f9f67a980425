//! `depthfuse info`: a network's parameter count and forward FLOPs at a size.

use clap::Args;
use depthfuse::error::Result;
use depthfuse::model::checkpoint::Network;
use depthfuse::model::{ModelConfig, Preset, Variant, parameter_count};
use depthfuse_core::Size;
use tch::Device;

/// Flags of `depthfuse info`.
#[derive(Args)]
pub struct InfoArgs {
    /// Network variant.
    #[arg(long, value_enum, default_value_t = Variant::Inductive)]
    model: Variant,
    /// Size preset.
    #[arg(long, value_enum, default_value_t = Preset::Paper)]
    preset: Preset,
    /// Input size HxW for the FLOP count.
    #[arg(long, default_value = "228x304")]
    size: Size,
}

impl InfoArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        println!("{}", model_info(self.model, self.preset, self.size)?);
        Ok(())
    }
}

/// Parameter count and forward FLOPs of a network at `size`.
pub fn model_info(variant: Variant, preset: Preset, size: Size) -> Result<String> {
    let cfg = ModelConfig::preset(preset, variant);
    let c = Network::new(&cfg, Device::Cpu)?;
    let (h, w) = (size.height, size.width);
    let macs = c.model.forward_macs(h as i64, w as i64, Device::Cpu);
    Ok(format!(
        "{variant} ({preset:?}): {:.2} M parameters, {:.2} GFLOPs forward at {h}x{w} (conv multiply-adds x 2)",
        parameter_count(&c.vs) as f64 / 1e6,
        2.0 * macs as f64 / 1e9
    ))
}
