//! `depthfuse export`: a checkpoint as a shipped model (fp16 weights, config and recipe; how
//! `models/` is made), the weighted mean of several checkpoints of one network, or the network
//! as a TorchScript module for other engines ([`depthfuse::infer::export`], whose documentation
//! lists the steps of `depthfuse complete` that stay out of the module).

use anyhow::bail;
use clap::{Args, ValueEnum};
use depthfuse_core::Size;
use std::path::PathBuf;

/// What `depthfuse export` writes.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Format {
    /// A shipped model folder: fp16 weights, config.json and the run's recipe.
    Shipped,
    /// A TorchScript module file (.pt) of the network's forward pass at one input size.
    Torchscript,
}

/// Flags of `depthfuse export`.
#[derive(Args)]
#[command(after_long_help = TORCHSCRIPT_HELP)]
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
    /// shipped: a model folder (fp16 weights). torchscript: the network traced by libtorch
    /// (eval mode, BatchNorm folded, fp32) as a .pt file: inputs rgb (1, 3, H, W) in [0, 1] and
    /// sparse (1, 1, H, W) in metres (0 = none), output depth (1, 1, H, W) in metres; only the
    /// network (see below). scripts/to_onnx.py turns it into ONNX.
    #[arg(long, value_enum, default_value_t = Format::Shipped)]
    format: Format,
    /// Input size HxW of the TorchScript module (fixed; default the model's training size:
    /// 96x128 indoor, 80x256 outdoor).
    #[arg(long)]
    size: Option<Size>,
    /// Output: a folder (shipped, e.g. models/indoor) or a file (torchscript, e.g. indoor.pt).
    #[arg(long)]
    out: PathBuf,
}

/// The long help's last part: what a TorchScript module does not do.
const TORCHSCRIPT_HELP: &str = "\
--format torchscript exports the network alone. These steps of `depthfuse complete` stay in \
depthfuse and are not in the module: the projection of laser scans into the sparse image \
(`depthfuse project`); the scale rule (resampling a frame of another size or field of view to \
the size the network runs at: export at the size you will feed, by default the training size); \
the guided upsampling back to the frame's size, the refinement around the measured points and \
keeping the measured depths where they were measured; and the uncertainty head (the module \
outputs depth only, no standard deviation). The nearest-neighbour prior is in the module. \
One size per module (no dynamic shapes), batch 1.

ONNX: .venv/bin/python scripts/to_onnx.py MODEL.pt MODEL.onnx (opset 17; inputs rgb, sparse; \
output depth). TensorRT on a Jetson: trtexec --onnx=MODEL.onnx --saveEngine=MODEL.engine \
(--fp16 for half precision).";

impl ExportArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        match self.format {
            Format::Shipped => self.shipped(),
            Format::Torchscript => self.torchscript(),
        }
    }

    fn torchscript(&self) -> anyhow::Result<()> {
        let [model] = self.checkpoint.as_slice() else {
            bail!(
                "--format torchscript exports one --checkpoint (average them first with --format shipped)"
            );
        };
        if !self.weights.is_empty() {
            bail!("--weights averages checkpoints: --format shipped only");
        }
        let e = depthfuse::infer::export::export_torchscript(model, self.size, &self.out)?;
        println!(
            "{} -> {} (TorchScript, {} at {}x{} HxW, fp32, {:.1} MB)",
            e.checkpoint.display(),
            e.path.display(),
            e.variant,
            e.size.height,
            e.size.width,
            e.bytes as f64 / 1e6
        );
        println!("  forward: {}", e.signature());
        let left_out = if e.dropped_uncertainty {
            "the uncertainty head (no standard deviation), "
        } else {
            ""
        };
        println!(
            "  not in the module: {left_out}scan projection, resampling frames to {}x{}, guided \
             upsampling, refinement around the points, keeping measured depths",
            e.size.height, e.size.width
        );
        println!(
            "  ONNX: .venv/bin/python scripts/to_onnx.py {} MODEL.onnx",
            e.path.display()
        );
        Ok(())
    }

    fn shipped(&self) -> anyhow::Result<()> {
        if self.size.is_some() {
            bail!("--size is the input size of --format torchscript");
        }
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
