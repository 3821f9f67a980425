//! A network as a TorchScript module for other engines (`depthfuse export --format
//! torchscript`): the network's forward pass in eval mode, BatchNorm folded as
//! [`Network::load`] does, fp32, traced by libtorch's tracer at one fixed input size
//! ([`export_torchscript`]). `scripts/to_onnx.py` turns the `.pt` into ONNX; on a Jetson,
//! `trtexec --onnx=MODEL.onnx --saveEngine=MODEL.engine` (add `--fp16` for half precision)
//! builds a TensorRT engine from that.
//!
//! The module maps `rgb` (1, 3, H, W) in [0, 1] and `sparse` (1, 1, H, W) in metres (0 = no
//! measurement) to `depth` (1, 1, H, W) in metres, at the H x W it was traced at, and nothing
//! else. These steps of [`crate::infer::Completer`] stay in depthfuse and are **not** in the
//! engine; a caller of the engine does them itself or goes without:
//!
//! - the projection of laser scans into the sparse image (`depthfuse project`,
//!   [`depthfuse_core::robot::project`]);
//! - the scale rule ([`crate::infer::scale::network_size`]): a frame of another size or field of
//!   view is resampled to the size the network was trained at (area-averaged image,
//!   [`crate::infer::scale::resample_sparse`] for the points) before the engine, so export at
//!   the size the frames will be fed at, by default the training size;
//! - the guided upsampling of the network's depth back to the frame's size
//!   ([`crate::infer::scale::guided_upsample`]), the refinement around the measured points at
//!   full resolution ([`crate::infer::scale::refine_residuals`]) and keeping the measured depths
//!   where they were measured ([`crate::infer::scale::keep_measured`]);
//! - the uncertainty head: the module gives the depth only, without the standard deviation
//!   (and so without the calibration that turns the head's Laplace scale into one).
//!
//! The nearest-neighbour prior (`prior = "nearest"`) is part of the network and so of the
//! module: the traced network computes it in tensor operations
//! ([`crate::model::DepthModel::set_traceable`], [`crate::model::prior::nearest_fill_traceable`]:
//! the same values as the CPU fill, with intermediate values that grow as H W (H + W): 11 MB at
//! 96 x 128, 170 MB at 240 x 320). `tests/export.rs` compares the module of every variant, and
//! the exported shipped model in libtorch, PyTorch and onnxruntime, with [`Network::forward`].
//!
//! Not exported: dynamic input sizes (trace again for another size) and batches of more than one
//! frame.

use crate::error::{Error, Result};
use crate::model::checkpoint::Network;
use crate::model::{ModelConfig, Variant};
use depthfuse_core::Size;
use std::path::{Path, PathBuf};
use tch::{CModule, Device, Kind, Tensor};

/// The input names of the exported module, in order.
pub const INPUTS: [&str; 2] = ["rgb", "sparse"];
/// The output name of the exported module.
pub const OUTPUT: &str = "depth";

/// `net` traced by libtorch at `size` (batch 1), in fp32 and eval mode with its prior made
/// traceable: a TorchScript module whose `forward(rgb, sparse)` returns the depth. `net` is
/// left traceable and frozen (its depth is the same).
///
/// # Errors
/// A zero size, or a failed trace.
pub fn trace(net: &mut Network, size: Size) -> Result<CModule> {
    if size.height == 0 || size.width == 0 {
        return Err(Error::Invalid(format!(
            "export size {}x{} (HxW) must be non-zero",
            size.height, size.width
        )));
    }
    net.model.set_traceable(true);
    // The weights become the module's constants, which a trace takes only without gradients.
    net.vs.freeze();
    let (rgb, sparse) = example_inputs(size);
    let model = &net.model;
    let mut forward = |inputs: &[Tensor]| vec![model.forward_t(&inputs[0], &inputs[1], false)];
    // fp32 whatever the thread's autocast state, without autograd's bookkeeping.
    let module = crate::precision::Precision::Fp32.run(Device::Cpu, || {
        tch::no_grad(|| {
            CModule::create_by_tracing(&module_name(size), "forward", &[rgb, sparse], &mut forward)
        })
    })?;
    Ok(module)
}

/// The class name of the module traced at `size`, `depthfuse_HxW` (e.g. `depthfuse_96x128`):
/// the module says its input size (`original_name` in PyTorch), which `scripts/to_onnx.py`
/// reads.
pub fn module_name(size: Size) -> String {
    format!("depthfuse_{}x{}", size.height, size.width)
}

/// Inputs to trace with: a grey image and a row of points (their values do not matter to the
/// graph, which has no data-dependent branch).
fn example_inputs(size: Size) -> (Tensor, Tensor) {
    let (h, w) = (size.height as i64, size.width as i64);
    let rgb = Tensor::full([1, 3, h, w], 0.5, (Kind::Float, Device::Cpu));
    let sparse = Tensor::zeros([1, 1, h, w], (Kind::Float, Device::Cpu));
    let _ = sparse.narrow(2, h / 2, 1).fill_(3.0);
    (rgb, sparse)
}

/// What [`export_torchscript`] wrote.
#[derive(Clone, Debug)]
pub struct TorchScriptExport {
    /// The checkpoint folder exported.
    pub checkpoint: PathBuf,
    /// The module file.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
    /// The input size it was traced at.
    pub size: Size,
    /// The network's variant.
    pub variant: Variant,
    /// Whether the network has an uncertainty head (left out of the module).
    pub dropped_uncertainty: bool,
}

impl TorchScriptExport {
    /// The module's inputs and output, e.g. `rgb (1, 3, 96, 128) [0, 1], sparse (1, 1, 96, 128)
    /// metres (0 = none) -> depth (1, 1, 96, 128) metres`.
    pub fn signature(&self) -> String {
        let (h, w) = (self.size.height, self.size.width);
        format!(
            "{} (1, 3, {h}, {w}) float32 in [0, 1], {} (1, 1, {h}, {w}) float32 metres (0 = none) -> {OUTPUT} (1, 1, {h}, {w}) float32 metres",
            INPUTS[0], INPUTS[1]
        )
    }
}

/// Traces the network of `model` (a shipped model's name or a run or checkpoint folder,
/// [`crate::infer::registry::resolve_checkpoint`]) at `size` (default: its training camera's
/// size, else 240 x 320) and writes the TorchScript module to `out` (a temporary file, then
/// renamed). See the module's documentation for what the module does and does not do.
///
/// # Errors
/// No model there (naming the path), an unreadable checkpoint, a size of 0, the tracer failing or
/// a failed write (naming the file).
pub fn export_torchscript(
    model: &Path,
    size: Option<Size>,
    out: &Path,
) -> Result<TorchScriptExport> {
    let dir = crate::infer::registry::resolve_checkpoint(model)?;
    let mut net = Network::load(&dir, Device::Cpu)?;
    let size = size.unwrap_or_else(|| training_size(&net.model.config));
    let module = trace(&mut net, size)?;
    let bytes = save_atomic(&module, out)?;
    Ok(TorchScriptExport {
        checkpoint: dir,
        path: out.to_path_buf(),
        bytes,
        size,
        variant: net.model.config.variant,
        dropped_uncertainty: net.model.has_uncertainty(),
    })
}

/// The size a network was trained at (its config's camera), or 240 x 320 without one.
pub fn training_size(config: &ModelConfig) -> Size {
    config
        .camera
        .as_ref()
        .map_or(Size::new(240, 320), |c| Size::new(c.height, c.width))
}

/// Saves `module` to `path` through a temporary file beside it (in a temporary folder, under
/// the final name: the archive inside a TorchScript file is named after the file's stem);
/// returns the file's size.
fn save_atomic(module: &CModule, path: &Path) -> Result<u64> {
    let io = |p: &Path, e| Error::Core(depthfuse_core::Error::io(p, e));
    let name = path
        .file_name()
        .ok_or_else(|| Error::Invalid(format!("{}: not a file name", path.display())))?;
    let tmp_dir = path.with_file_name(format!(
        ".tmp-{}-{}",
        std::process::id(),
        name.to_string_lossy()
    ));
    std::fs::create_dir_all(&tmp_dir).map_err(|e| io(&tmp_dir, e))?;
    let tmp = tmp_dir.join(name);
    let saved = match module.save(&tmp) {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|e| io(path, e)),
        Err(e) => Err(Error::Model(format!("{}: {e}", path.display()))),
    };
    let _ = std::fs::remove_dir_all(&tmp_dir);
    saved?;
    Ok(std::fs::metadata(path).map_err(|e| io(path, e))?.len())
}
