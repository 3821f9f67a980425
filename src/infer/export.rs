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
//! module: [`crate::model::prior::nearest_fill`] computes it on the CPU outside libtorch, which a
//! trace would freeze into a constant (the prior of the example input), so the traced network is
//! [`Traceable`]: the same layers (the model's own modules) and weights, put together as
//! [`crate::model::DepthModel::forward_t`] puts them, with the prior computed in tensor
//! operations by [`nearest_fill`] (exact, ties broken as the CPU's; its intermediate values grow
//! as H W (H + W): 11 MB at 96 x 128, 170 MB at 240 x 320). A change to the model's forward pass
//! is to be made in [`Traceable::forward`] too: `tests/export.rs` compares the two for every
//! variant, and the exported shipped model, in libtorch, PyTorch and onnxruntime, with
//! [`Network::forward`].
//!
//! Not exported: dynamic input sizes (trace again for another size) and batches of more than one
//! frame.

use crate::error::{Error, Result};
use crate::model::checkpoint::Network;
use crate::model::context::ContextNet;
use crate::model::depth::DepthNet;
use crate::model::fusion::{InductiveFusion, LateFusion};
use crate::model::layers::{self, Conv};
use crate::model::ma::MaNet;
use crate::model::{DepthNorm, Encoder, ModelConfig, Prior, Variant, efficientnet, prefix};
use depthfuse_core::Size;
use std::path::{Path, PathBuf};
use tch::{CModule, Device, Kind, Tensor, nn};

/// The input names of the exported module, in order.
pub const INPUTS: [&str; 2] = ["rgb", "sparse"];
/// The output name of the exported module.
pub const OUTPUT: &str = "depth";

/// The parts of a network, as [`crate::model::DepthModel`] builds them (same variable names).
enum Parts {
    Inductive(ContextNet, DepthNet, InductiveFusion),
    Late(ContextNet, DepthNet, LateFusion),
    EarlyMa(MaNet),
    EarlyFu(ContextNet, Conv),
    Rgb(ContextNet, Conv),
    Sparse(DepthNet, Conv),
}

/// A network's depth path in tensor operations only, so that libtorch's tracer records all of
/// it: the layers of [`crate::model::DepthModel`] with a copy of a [`Network`]'s weights
/// (BatchNorm folded, frozen, fp32), the prior computed by [`nearest_fill`]. Its
/// [`Traceable::forward`] gives what [`crate::model::DepthModel::forward_t`] gives in eval mode
/// in fp32 (without the uncertainty head).
pub struct Traceable {
    vs: nn::VarStore,
    config: ModelConfig,
    parts: Parts,
    /// The ImageNet mean and std ([`imagenet_stats`]).
    stats: (Tensor, Tensor),
}

/// Channels of the dense input with a prior: sparse depth, mask, prior (as the model's).
const PRIOR_CHANNELS: i64 = 3;
/// Bound of the predicted log-ratio on a prior (as the model's).
const RESIDUAL_LOG_LIMIT: f64 = 4.0;
const IMAGENET_MEAN: [f64; 3] = [0.485, 0.456, 0.406];
const IMAGENET_STD: [f64; 3] = [0.229, 0.224, 0.225];

impl Traceable {
    /// The depth path of `net` on the CPU, its weights copied.
    ///
    /// # Errors
    /// A network whose variables do not match its config (not one [`Network::new`] built).
    pub fn from_network(net: &Network) -> Result<Self> {
        let config = net.model.config.clone();
        let mut vs = nn::VarStore::new(Device::Cpu);
        let p = vs.root();
        let ctx_cfg = config.context_with_decoder();
        let context = |c_in| ContextNet::new(&(&p / prefix::CONTEXT), &ctx_cfg, c_in);
        let depth = || DepthNet::new(&(&p / prefix::DEPTH), &config.depth);
        let residual = config.prior != Prior::None;
        let c_prior = if residual { PRIOR_CHANNELS } else { 0 };
        let c_early = if residual { 3 + PRIOR_CHANNELS } else { 4 };
        let head = |name: &str, c_in, k| Conv::zeros(&p / name, c_in, 1, k);
        let mut parts = match config.variant {
            Variant::Inductive | Variant::Late => {
                let (ctx, dep) = (context(3), depth());
                let q = &p / prefix::FUSION;
                let (c_ctx, c_dep) = (ctx.out_channels, dep.out_channels);
                if config.variant == Variant::Inductive {
                    let f = InductiveFusion::new(&q, &config.fusion, c_ctx, c_dep, c_prior);
                    Parts::Inductive(ctx, dep, f)
                } else {
                    let f = LateFusion::new(&q, &config.fusion, c_ctx, c_dep, c_prior);
                    Parts::Late(ctx, dep, f)
                }
            }
            Variant::EarlyMa => Parts::EarlyMa(MaNet::new(
                &(&p / prefix::MA),
                ctx_cfg.resnet,
                c_early,
                ctx_cfg.batch_norm,
            )),
            Variant::EarlyFu => {
                let ctx = context(c_early);
                let h = head("early_head", ctx.out_channels, 3);
                Parts::EarlyFu(ctx, h)
            }
            Variant::Rgb => {
                let ctx = context(3);
                let h = head("rgb_head", ctx.out_channels, 3);
                Parts::Rgb(ctx, h)
            }
            Variant::Sparse => {
                let dep = depth();
                let h = head("sparse_head", dep.out_channels + c_prior, 1);
                Parts::Sparse(dep, h)
            }
        };
        // Every variable of these parts is one of the network's (the uncertainty head's are
        // left out), of the same shape.
        let theirs = net.vs.variables();
        for (name, t) in vs.variables() {
            match theirs.get(&name) {
                Some(src) if src.size() == t.size() => {}
                _ => {
                    return Err(Error::Model(format!(
                        "the network has no variable `{name}` of shape {:?} (its config and weights disagree)",
                        t.size()
                    )));
                }
            }
        }
        tch::no_grad(|| {
            for (name, dst) in vs.variables() {
                let src = theirs[&name].to_device(Device::Cpu).to_kind(Kind::Float);
                dst.shallow_clone().copy_(&src);
            }
        });
        // Constants of the trace: no gradient (the tracer refuses tensors that require one).
        vs.freeze();
        match &mut parts {
            Parts::Inductive(c, ..)
            | Parts::Late(c, ..)
            | Parts::EarlyFu(c, _)
            | Parts::Rgb(c, _) => c.fold_batch_norm(),
            Parts::EarlyMa(m) => m.fold_batch_norm(),
            Parts::Sparse(..) => {}
        }
        Ok(Traceable {
            vs,
            config,
            parts,
            stats: imagenet_stats(),
        })
    }

    /// The network's configuration.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The variables (frozen copies of the network's).
    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    /// Dense depth (N, 1, H, W) in metres from `rgb` (N, 3, H, W) in [0, 1] and `sparse`
    /// (N, 1, H, W) in metres (0 = none), on the CPU in fp32: the steps of
    /// `DepthModel::forward_t` in eval mode, in the same order, with [`nearest_fill`] for the
    /// prior.
    pub fn forward(&self, rgb: &Tensor, sparse: &Tensor) -> Tensor {
        let cfg = &self.config;
        let mask = sparse.gt(0.0).to_kind(Kind::Float);
        let scale = match cfg.depth_norm {
            DepthNorm::Fixed => Tensor::full(
                [1, 1, 1, 1],
                cfg.depth_scale,
                (Kind::Float, sparse.device()),
            ),
            DepthNorm::Observed => {
                let dims = [1i64, 2, 3];
                let n = mask.sum_dim_intlist(dims.as_slice(), true, Kind::Float);
                let mean =
                    sparse.sum_dim_intlist(dims.as_slice(), true, Kind::Float) / n.clamp_min(1.0);
                mean.where_self(&n.gt(0.0), &mean.full_like(cfg.depth_scale))
            }
        };
        let d = sparse / &scale;
        let prior = match cfg.prior {
            Prior::None => None,
            Prior::Nearest => {
                let p = nearest_fill(sparse) / &scale;
                Some(p.where_self(&p.gt(0.0), &p.ones_like()))
            }
        };
        let dense = prior.as_ref().map(|p| {
            Tensor::cat(
                &[d.shallow_clone(), mask.shallow_clone(), p.shallow_clone()],
                1,
            )
        });
        let image = layers::channels_last(&normalize_rgb(rgb, cfg.context.encoder, &self.stats));
        let rgbd = || match &dense {
            Some(x) => layers::cat_channels(&[image.shallow_clone(), x.shallow_clone()]),
            None => layers::cat_channels(&[image.shallow_clone(), d.shallow_clone()]),
        };
        let raw = match &self.parts {
            Parts::Inductive(context, depth, fusion) => {
                let ctx = context.forward_t(&image, false);
                let (feat, _) = depth.forward(&d, &mask);
                fusion.forward(&ctx, &feat, &mask, dense.as_ref()).0
            }
            Parts::Late(context, depth, fusion) => {
                let ctx = context.forward_t(&image, false);
                let (feat, _) = depth.forward(&d, &mask);
                fusion.forward(&ctx, &feat, dense.as_ref()).0
            }
            Parts::EarlyMa(net) => net.forward_t(&rgbd(), false),
            Parts::EarlyFu(context, head) => {
                head.forward(&context.forward_t(&rgbd(), false).relu())
            }
            Parts::Rgb(context, head) => head.forward(&context.forward_t(&image, false).relu()),
            Parts::Sparse(depth, head) => {
                let feat = depth.forward(&d, &mask).0;
                head.forward(&match &dense {
                    Some(x) => layers::cat_channels(&[feat, x.shallow_clone()]),
                    None => feat,
                })
            }
        };
        let raw = raw.to_kind(Kind::Float);
        match prior {
            None => raw.softplus() * &scale,
            Some(p) => p * &scale * ((raw / RESIDUAL_LOG_LIMIT).tanh() * RESIDUAL_LOG_LIMIT).exp(),
        }
    }

    /// [`Traceable::forward`] traced by libtorch at `size` (batch 1): a TorchScript module whose
    /// `forward(rgb, sparse)` returns the depth.
    ///
    /// # Errors
    /// A size of 0, or libtorch's tracer failing.
    pub fn trace(&self, size: Size) -> Result<CModule> {
        if size.height == 0 || size.width == 0 {
            return Err(Error::Invalid(format!(
                "export size {}x{} (HxW) must be non-zero",
                size.height, size.width
            )));
        }
        let (rgb, sparse) = example_inputs(size);
        let mut forward = |inputs: &[Tensor]| vec![self.forward(&inputs[0], &inputs[1])];
        // fp32 whatever the thread's autocast state, without autograd's bookkeeping.
        let module = crate::precision::Precision::Fp32.run(Device::Cpu, || {
            tch::no_grad(|| {
                CModule::create_by_tracing(
                    &module_name(size),
                    "forward",
                    &[rgb, sparse],
                    &mut forward,
                )
            })
        })?;
        Ok(module)
    }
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

/// The input normalisation of the encoder's ImageNet training (as the model's): torchvision's
/// per-channel mean and std for the ResNet, (x - 127) / 128 for EfficientNet-Lite.
fn normalize_rgb(rgb: &Tensor, encoder: Encoder, stats: &(Tensor, Tensor)) -> Tensor {
    if encoder == Encoder::EfficientnetLite0 {
        return (rgb - efficientnet::INPUT_MEAN) / efficientnet::INPUT_STD;
    }
    (rgb - &stats.0) / &stats.1
}

/// The ImageNet mean and std, (1, 3, 1, 1). Made before tracing: the tracer records a tensor made
/// from a slice during the trace as the zeros it starts as (the copy of the values is not an
/// operation it sees), one made before as a constant with its values.
fn imagenet_stats() -> (Tensor, Tensor) {
    let stat = |v: &[f64; 3]| {
        Tensor::from_slice(v)
            .to_kind(Kind::Float)
            .view([1, 3, 1, 1])
    };
    (stat(&IMAGENET_MEAN), stat(&IMAGENET_STD))
}

/// Squared distances that no real pair of pixels reaches: the cost of an unobserved pixel.
const FAR: f64 = 1e12;

/// The nearest-neighbour fill of every image of `sparse` (N, 1, H, W) in metres, 0 = none, in
/// tensor operations (traceable, and exportable to ONNX as ArgMin and GatherElements): each
/// pixel takes the depth of the nearest pixel with a finite depth > 0 (Euclidean distance);
/// an image without any takes 0. The same values as [`crate::model::prior::nearest_fill`]
/// (Felzenszwalb and Huttenlocher's separable transform, whose ties go to the upper point in a
/// column and then to the point further left): a column pass finds, for each pixel, the nearest
/// observed row of its column (first minimum: the upper on a tie), then a row pass the column
/// minimising the squared distance through it (first minimum: the left). Squared distances are
/// whole numbers, exact in fp32 up to 2^24 (images up to about 2,900 pixels across).
///
/// Memory: N H W (H + W) intermediate values (1.2 M + 1.6 M, 11 MB, at 96 x 128; 18 M + 25 M,
/// 170 MB, at 240 x 320).
///
/// # Panics
/// When `sparse` is not 4-d with one channel.
pub fn nearest_fill(sparse: &Tensor) -> Tensor {
    let (n, c, h, w) = sparse.size4().expect("(N, 1, H, W) sparse depth");
    assert_eq!(c, 1, "sparse depth has one channel, got {c}");
    let s = sparse.to_kind(Kind::Float).reshape([n, h, w]);
    let observed = s.gt(0.0).logical_and(&s.lt(f64::INFINITY));
    let clean = s.where_self(&observed, &s.zeros_like());
    let opts = (Kind::Float, sparse.device());
    let squared = |len: i64| {
        let i = Tensor::arange(len, opts);
        (i.view([len, 1]) - i.view([1, len])).square()
    };
    // (N, H, H', W): from pixel (y, x) to (y', x) in its column.
    let penalty = observed.logical_not().to_kind(Kind::Float) * FAR;
    let column = squared(h).view([1, h, h, 1]) + penalty.view([n, 1, h, w]);
    let (g, rows) = column.min_dim(2, false);
    let column_value = clean.gather(1, &rows, false);
    // (N, H, Q, X): from pixel (y, q) through the nearest point of column x.
    let row = squared(w).view([1, 1, w, w]) + g.view([n, h, 1, w]);
    let cols = row.argmin(3, false);
    column_value.gather(2, &cols, false).view([n, 1, h, w])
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
    let net = Network::load(&dir, Device::Cpu)?;
    let size = size.unwrap_or_else(|| training_size(&net.model.config));
    let module = Traceable::from_network(&net)?.trace(size)?;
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
