//! The commands: one module each, holding its flags (a clap `Args` struct) and `run`, which turns
//! them into a library call and prints the outcome. `main.rs` only parses and dispatches, so a
//! new subcommand is one file here and one arm of `Command`.
//!
//! Flags are typed once, by clap, into the library's own types: a fixed set of names through
//! `ValueEnum` (variants, presets, stages, precision), anything with structure through the
//! type's `FromStr` (sizes, sparsifiers, scale rules, baselines, scene kinds, splits, LIDAR
//! specs), and the
//! device through [`parse_device`](depthfuse::device::parse_device). Flag groups that several
//! commands share are flattened from here ([`DeviceArgs`]).

pub mod bench;
pub mod calibrate;
pub mod complete;
pub mod demo;
pub mod eval;
pub mod export;
pub mod info;
pub mod project;
pub mod reproduce;
pub mod ros;
pub mod synth;
pub mod train;

use clap::Args;
use depthfuse::device::parse_device;
use depthfuse::precision::{Precision, PrecisionSpec};
use tch::Device;

/// `--device`: cpu, cuda or cuda:N.
#[derive(Args, Clone, Debug)]
pub struct DeviceArg {
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu", value_parser = parse_device)]
    pub device: Device,
}

/// Where and in what arithmetic a network runs: the flags every network command shares.
#[derive(Args, Clone, Debug)]
pub struct DeviceArgs {
    /// Arithmetic: auto (bf16 where the device computes it natively: a CUDA GPU or a CPU with
    /// AVX512-BF16/AMX; else fp32), fp32, or bf16 (autocast: convolutions in bf16, weights,
    /// BatchNorm, loss and optimizer state in fp32).
    #[arg(long, value_enum, default_value_t = PrecisionSpec::Auto)]
    pub precision: PrecisionSpec,
    #[command(flatten)]
    pub device: DeviceArg,
}

impl DeviceArgs {
    /// The device, and the precision resolved for it.
    pub fn resolve(&self) -> (Device, Precision) {
        let device = self.device.device;
        (device, self.precision.resolve(device))
    }
}

/// The help of a `--sparsifier` flag: the specs [`Sparsifier`](depthfuse_core::data::Sparsifier)
/// knows, from its one list.
pub fn sparsifier_help(what: &str) -> String {
    format!("{what}: {}", depthfuse_core::data::Sparsifier::spec_list())
}
