//! The network of Fu et al. (IROS 2020), "Depth Completion via Inductive Fusion of Planar LIDAR
//! and Monocular Camera", and the variants of its comparisons.
//!
//! [`DepthModel`] maps an RGB image (N, 3, H, W) in [0, 1] and a sparse depth (N, 1, H, W) in
//! metres (0 = no observation) to dense positive depth (N, 1, H, W), for any H x W. Parameter
//! paths mirror the figure: `context.*` (with `context.encoder.*` in torchvision names),
//! `depth.*`, `fusion.*`, so that staged training can move parts between checkpoints.

pub mod checkpoint;
pub mod config;
pub mod context;
pub mod depth;
pub mod efficientnet;
pub mod fusion;
pub mod layers;
pub mod ma;
pub mod prior;
pub mod resnet;
pub mod uncertainty;

use crate::error::Result;
pub use config::*;
use context::ContextNet;
use depth::DepthNet;
use fusion::{InductiveFusion, LateFusion};
use layers::Conv;
use ma::MaNet;
use tch::{Device, Kind, Tensor, nn};
use uncertainty::UncertaintyHead;

/// The late-fusion block of a two-branch network: the paper's, or the plain ablation.
enum Fusion {
    Inductive(InductiveFusion),
    Late(LateFusion),
}

enum Net {
    /// Context and depth branches joined by a fusion block (`inductive`, `late`).
    TwoBranch {
        context: ContextNet,
        depth: DepthNet,
        fusion: Fusion,
    },
    EarlyMa {
        net: MaNet,
    },
    EarlyFu {
        context: ContextNet,
        head: Conv,
    },
    Rgb {
        context: ContextNet,
        head: Conv,
    },
    Sparse {
        depth: DepthNet,
        head: Conv,
    },
}

/// The parameter-path prefixes of the network's parts, the one place that spells them: staged
/// training copies `context.*` and `depth.*` between checkpoints, `--pretrained` loads
/// torchvision names under an encoder prefix.
pub mod prefix {
    use super::Variant;

    /// The context network (RGB branch).
    pub const CONTEXT: &str = "context";
    /// The depth network (sparse convolutions).
    pub const DEPTH: &str = "depth";
    /// The fusion block.
    pub const FUSION: &str = "fusion";
    /// Ma et al.'s early-fusion network.
    pub const MA: &str = "ma";
    /// The uncertainty head.
    pub const UNCERTAINTY: &str = "uncertainty";

    /// The names of the context network's variables start with this.
    pub const CONTEXT_VARS: &str = "context.";
    /// The names of the depth network's variables start with this.
    pub const DEPTH_VARS: &str = "depth.";

    /// Where the ResNet encoder of `variant` lives (`None` for a network without one).
    pub fn encoder(variant: Variant) -> Option<String> {
        match variant {
            Variant::Sparse => None,
            Variant::EarlyMa => Some(format!("{MA}.encoder")),
            _ => Some(format!("{CONTEXT}.encoder")),
        }
    }
}

/// A built network (its variables live in the `nn::Path`'s VarStore).
pub struct DepthModel {
    /// The configuration it was built from.
    pub config: ModelConfig,
    net: Net,
    uncertainty: Option<UncertaintyHead>,
    /// The encoder's input normalisation (mean, std), (1, 3, 1, 1) each, made once: a tensor
    /// made from host memory inside a trace would be recorded as a constant of zeros.
    rgb_stats: (Tensor, Tensor),
    /// Compute the prior in tensor operations, so that a trace records it ([`set_traceable`]).
    ///
    /// [`set_traceable`]: DepthModel::set_traceable
    traceable: bool,
}

/// Channels of the dense input with a prior: sparse depth, mask, prior.
const PRIOR_CHANNELS: i64 = 3;

/// Bound of the predicted log-ratio on a prior (a factor e^4, about 55).
const RESIDUAL_LOG_LIMIT: f64 = 4.0;

const IMAGENET_MEAN: [f64; 3] = [0.485, 0.456, 0.406];
const IMAGENET_STD: [f64; 3] = [0.229, 0.224, 0.225];

impl DepthModel {
    /// Folds every BatchNorm into the convolution before it, for eval-mode forwards (a snapshot
    /// of the current weights; training forwards are unaffected). The sparse-conv depth network
    /// and the fusion blocks have none.
    pub fn fold_batch_norm(&mut self) {
        match &mut self.net {
            Net::TwoBranch { context, .. }
            | Net::EarlyFu { context, .. }
            | Net::Rgb { context, .. } => context.fold_batch_norm(),
            Net::EarlyMa { net } => net.fold_batch_norm(),
            Net::Sparse { .. } => {}
        }
    }

    /// Freezes the context network's encoder (eval mode, no gradients) or lets it train again.
    /// Returns false for a network without a context network (`sparse`, `early-ma`).
    pub fn set_encoder_frozen(&self, frozen: bool) -> bool {
        match &self.net {
            Net::TwoBranch { context, .. }
            | Net::EarlyFu { context, .. }
            | Net::Rgb { context, .. } => {
                context.set_encoder_frozen(frozen);
                true
            }
            Net::EarlyMa { .. } | Net::Sparse { .. } => false,
        }
    }

    /// Builds the network of `config` under `p`.
    ///
    /// # Errors
    /// An invalid configuration.
    pub fn new(p: &nn::Path, config: &ModelConfig) -> Result<Self> {
        config.validate()?;
        let ctx_cfg = config.context_with_decoder();
        let context = |c_in| ContextNet::new(&(p / prefix::CONTEXT), &ctx_cfg, c_in);
        let depth = || DepthNet::new(&(p / prefix::DEPTH), &config.depth);
        // With a prior, the dense inputs are the sparse depth, its mask (which pixels were
        // measured, which filled) and the prior. Early fusion reads them next to RGB, the other
        // variants next to the features that reach the prediction.
        let residual = config.prior != Prior::None;
        let c_prior = if residual { PRIOR_CHANNELS } else { 0 };
        let c_early = if residual { 3 + PRIOR_CHANNELS } else { 4 };
        // Every output head starts at 0: the prediction starts at the prior, or without one at
        // softplus(0) = 0.69 units everywhere. (A Kaiming head reads features that are all >= 0
        // with a mean of several units, so it started with a random offset of several units:
        // softplus saturated at 0 or at tens of metres.)
        let head = |name: &str, c_in, k| Conv::zeros(p / name, c_in, 1, k);
        let net = match config.variant {
            Variant::Inductive | Variant::Late => {
                let (context, depth) = (context(3), depth());
                let (p, c_ctx, c_depth) =
                    (p / prefix::FUSION, context.out_channels, depth.out_channels);
                let fusion = if config.variant == Variant::Inductive {
                    Fusion::Inductive(InductiveFusion::new(
                        &p,
                        &config.fusion,
                        c_ctx,
                        c_depth,
                        c_prior,
                    ))
                } else {
                    Fusion::Late(LateFusion::new(&p, &config.fusion, c_ctx, c_depth, c_prior))
                };
                Net::TwoBranch {
                    context,
                    depth,
                    fusion,
                }
            }
            Variant::EarlyMa => Net::EarlyMa {
                net: MaNet::new(
                    &(p / prefix::MA),
                    ctx_cfg.resnet,
                    c_early,
                    ctx_cfg.batch_norm,
                ),
            },
            Variant::EarlyFu => {
                let context = context(c_early);
                let head = head("early_head", context.out_channels, 3);
                Net::EarlyFu { context, head }
            }
            Variant::Rgb => {
                let context = context(3);
                let head = head("rgb_head", context.out_channels, 3);
                Net::Rgb { context, head }
            }
            Variant::Sparse => {
                let depth = depth();
                let head = head("sparse_head", depth.out_channels + c_prior, 1);
                Net::Sparse { depth, head }
            }
        };
        // The head reads the features under each variant's output head and the dense inputs.
        let c_features = match &net {
            Net::TwoBranch { context, .. } => config.fusion.channels + context.out_channels,
            Net::EarlyFu { context, .. } | Net::Rgb { context, .. } => context.out_channels,
            Net::Sparse { depth, .. } => depth.out_channels,
            Net::EarlyMa { .. } => 0,
        };
        let uncertainty = config.uncertainty.then(|| {
            UncertaintyHead::new(
                &(p / prefix::UNCERTAINTY),
                c_features + c_prior + uncertainty::EXTRA_CHANNELS,
            )
        });
        Ok(DepthModel {
            config: config.clone(),
            net,
            uncertainty,
            rgb_stats: rgb_stats(config.context.encoder, p.device()),
            traceable: false,
        })
    }

    /// Makes the forward pass traceable (TorchScript, ONNX): the nearest-neighbour prior in
    /// tensor operations ([`prior::nearest_fill_traceable`], the same values, more memory)
    /// instead of on the CPU outside libtorch.
    pub fn set_traceable(&mut self, traceable: bool) {
        self.traceable = traceable;
    }

    /// Dense depth in metres (N, 1, H, W), > 0 everywhere, from `rgb` (N, 3, H, W) in [0, 1] and
    /// `sparse` (N, 1, H, W) in metres with 0 where nothing was observed. `train` selects
    /// BatchNorm's training behaviour.
    pub fn forward_t(&self, rgb: &Tensor, sparse: &Tensor, train: bool) -> Tensor {
        // The uncertainty head, when there is one, is not run: the depth is the same without it.
        self.forward_parts(rgb, sparse, train, false).0
    }

    /// Whether the network has an uncertainty head ([`ModelConfig::uncertainty`]).
    pub fn has_uncertainty(&self) -> bool {
        self.uncertainty.is_some()
    }

    /// As [`DepthModel::forward_t`], with the Laplace scale of each pixel's depth error in metres
    /// (N, 1, H, W) when the network has an uncertainty head ([`uncertainty`]).
    pub fn forward_dist_t(
        &self,
        rgb: &Tensor,
        sparse: &Tensor,
        train: bool,
    ) -> (Tensor, Option<Tensor>) {
        self.forward_parts(rgb, sparse, train, true)
    }

    /// The forward pass, running the uncertainty head only when `with_spread`.
    fn forward_parts(
        &self,
        rgb: &Tensor,
        sparse: &Tensor,
        train: bool,
        with_spread: bool,
    ) -> (Tensor, Option<Tensor>) {
        let head = self.uncertainty.as_ref().filter(|_| with_spread);
        let mask = sparse.gt(0.0).to_kind(Kind::Float);
        let scale = match self.config.depth_norm {
            DepthNorm::Fixed => Tensor::full(
                [1, 1, 1, 1],
                self.config.depth_scale,
                (Kind::Float, sparse.device()),
            ),
            DepthNorm::Observed => {
                let dims = [1i64, 2, 3];
                let n = mask.sum_dim_intlist(dims.as_slice(), true, Kind::Float);
                let mean =
                    sparse.sum_dim_intlist(dims.as_slice(), true, Kind::Float) / n.clamp_min(1.0);
                mean.where_self(&n.gt(0.0), &mean.full_like(self.config.depth_scale))
            }
        };
        let d = sparse / &scale;
        // The prior in network units, like `d`; 1 (the unit depth) in an image without any
        // observation, where there is nothing to fill from.
        let prior = match self.config.prior {
            Prior::None => None,
            Prior::Nearest => {
                let fill = if self.traceable {
                    prior::nearest_fill_traceable(sparse)
                } else {
                    prior::nearest_fill(sparse)
                };
                let p = fill / &scale;
                Some(p.where_self(&p.gt(0.0), &p.ones_like()))
            }
        };
        // The networks' inputs in their activations' kind (bf16 under autocast, see
        // layers::activation_kind) and layout (channels-last, see layers::channels_last); the
        // prior and scale stay fp32 for the output.
        let act = layers::activation_kind(d.device());
        let (d, mask) = (d.to_kind(act), mask.to_kind(act));
        // (N, PRIOR_CHANNELS, H, W): the raw points and their mask beside the prior.
        let dense = prior.as_ref().map(|p| {
            Tensor::cat(
                &[d.shallow_clone(), mask.shallow_clone(), p.to_kind(act)],
                1,
            )
        });
        let image =
            layers::channels_last(&((rgb - &self.rgb_stats.0) / &self.rgb_stats.1).to_kind(act));
        let rgbd = || match &dense {
            Some(x) => layers::cat_channels(&[image.shallow_clone(), x.shallow_clone()]),
            None => layers::cat_channels(&[image.shallow_clone(), d.shallow_clone()]),
        };
        // The pre-activation output and the features under the output head.
        let (raw, features) = match &self.net {
            Net::TwoBranch {
                context,
                depth,
                fusion,
            } => {
                let ctx = self.context_forward(context, &image, train);
                let (feat, _) = depth.forward(&d, &mask);
                let (raw, y) = match fusion {
                    Fusion::Inductive(f) => f.forward(&ctx, &feat, &mask, dense.as_ref()),
                    Fusion::Late(f) => f.forward(&ctx, &feat, dense.as_ref()),
                };
                // The uncertainty head reads the context features beside the fusion's.
                let features = match (head, y) {
                    (Some(_), Some(y)) => Some(layers::cat_channels(&[y, ctx])),
                    _ => None,
                };
                (raw, features)
            }
            Net::EarlyMa { net } => (net.forward_t(&rgbd(), train), None),
            Net::EarlyFu { context, head } => {
                let f = self.context_forward(context, &rgbd(), train).relu();
                (head.forward(&f), Some(f))
            }
            Net::Rgb { context, head } => {
                let f = self.context_forward(context, &image, train).relu();
                (head.forward(&f), Some(f))
            }
            Net::Sparse { depth, head } => {
                let feat = depth.forward(&d, &mask).0;
                let out = head.forward(&match &dense {
                    Some(x) => layers::cat_channels(&[feat.shallow_clone(), x.shallow_clone()]),
                    None => feat.shallow_clone(),
                });
                (out, Some(feat))
            }
        };
        // fp32 from here whatever the precision of the layers: the output and the log-ratio on the
        // prior need more than bf16's 8 significant bits (0.4%, 2 cm at 5 m).
        let raw = raw.to_kind(Kind::Float);
        let depth = match prior {
            // softplus keeps depth positive with a useful gradient everywhere.
            None => raw.softplus() * &scale,
            // A log-ratio on the prior rather than an additive correction: positive by
            // construction, scale-free (an error of 10% costs the same at 1 m and at 50 m, and
            // DepthNorm::Observed's invariance holds), and exactly the prior for raw = 0, which
            // the zero-initialised heads give at init. tanh bounds the ratio to e^+-4 so an early
            // large step cannot overflow, with a gradient everywhere (a clamp would have none).
            Some(p) => p * &scale * ((raw / RESIDUAL_LOG_LIMIT).tanh() * RESIDUAL_LOG_LIMIT).exp(),
        };
        let spread = match (head, features) {
            (Some(head), Some(f)) => {
                let mut inputs = vec![f];
                if let Some(x) = &dense {
                    inputs.push(x.shallow_clone());
                }
                let distance = prior::nearest_distance(sparse);
                Some(head.forward(&inputs, &depth, &distance, &scale))
            }
            _ => None,
        };
        (depth, spread)
    }

    /// The context network on `x`; an encoder with "same" padding sees it padded first to the
    /// remainders of the training frames' size ([`context::aligned_size`]; nothing to pad at
    /// the training size, or without a recorded training camera).
    fn context_forward(&self, context: &ContextNet, x: &Tensor, train: bool) -> Tensor {
        match &self.config.camera {
            Some(c) if context.pads_same() => {
                let trained = (c.height as i64, c.width as i64);
                let padded = context::aligned_size(context::spatial(x), trained);
                context.forward_padded_t(x, train, padded)
            }
            _ => context.forward_t(x, train),
        }
    }

    /// Multiply-accumulates of one forward pass at `height` x `width` (batch 1; FLOPs = 2 x MACs).
    pub fn forward_macs(&self, height: i64, width: i64, device: Device) -> u64 {
        let rgb = Tensor::zeros([1, 3, height, width], (Kind::Float, device));
        let sparse = Tensor::zeros([1, 1, height, width], (Kind::Float, device));
        tch::no_grad(|| layers::count_macs(|| self.forward_t(&rgb, &sparse, false))).1
    }
}

/// The input normalisation of `encoder`'s ImageNet training as (mean, std), (1, 3, 1, 1) on
/// `device`: torchvision's per-channel mean and std for the ResNet, (x - 127) / 128 for
/// EfficientNet-Lite.
fn rgb_stats(encoder: Encoder, device: Device) -> (Tensor, Tensor) {
    let (mean, std) = match encoder {
        Encoder::Resnet => (IMAGENET_MEAN, IMAGENET_STD),
        Encoder::EfficientnetLite0 => ([efficientnet::INPUT_MEAN; 3], [efficientnet::INPUT_STD; 3]),
    };
    let stat = |v: [f64; 3]| {
        Tensor::from_slice(&v)
            .to_kind(Kind::Float)
            .to_device(device)
            .view([1, 3, 1, 1])
    };
    (stat(mean), stat(std))
}

/// Number of trainable scalars in `vs`.
pub fn parameter_count(vs: &nn::VarStore) -> i64 {
    vs.trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum()
}

pub use resnet::{load_encoder, load_torchvision_encoder};

#[cfg(test)]
mod tests;
