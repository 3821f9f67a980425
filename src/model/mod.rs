//! The network of Fu et al. (IROS 2020), "Depth Completion via Inductive Fusion of Planar LIDAR
//! and Monocular Camera", and the variants of its comparisons.
//!
//! [`DepthModel`] maps an RGB image (N, 3, H, W) in [0, 1] and a sparse depth (N, 1, H, W) in
//! metres (0 = no observation) to dense positive depth (N, 1, H, W), for any H x W. Parameter
//! paths mirror the figure: `context.*` (with `context.encoder.*` in torchvision names),
//! `depth.*`, `fusion.*`, so that staged training can move parts between checkpoints.

pub mod context;
pub mod depth;
pub mod fusion;
pub mod layers;
pub mod prior;
pub mod resnet;

use crate::error::{Error, Result};
use context::{ContextNet, MaNet};
use depth::DepthNet;
use fusion::{InductiveFusion, LateFusion};
use layers::Conv;
use serde::{Deserialize, Serialize};
use std::path::Path;
use tch::{Device, Kind, Tensor, nn};

/// The networks this crate can build, named as on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// The paper: context net + sparse-conv depth net + inductive late fusion.
    Inductive,
    /// Ablation: the same features through 9 plain residual blocks.
    Late,
    /// Ma et al. (ICRA 2018): RGB-D ResNet + UpProj decoder, early fusion.
    EarlyMa,
    /// The context network (ResUpProj + skips) on RGB-D input (Fu et al., ITSC 2019).
    EarlyFu,
    /// The context network alone on RGB (stage `context` of training).
    Rgb,
    /// The depth network alone with a 1x1 head (stage `depth` of training).
    Sparse,
}

impl Variant {
    /// Every variant, in a fixed order.
    pub const ALL: [Variant; 6] = [
        Variant::Inductive,
        Variant::Late,
        Variant::EarlyMa,
        Variant::EarlyFu,
        Variant::Rgb,
        Variant::Sparse,
    ];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Inductive => "inductive",
            Variant::Late => "late",
            Variant::EarlyMa => "early-ma",
            Variant::EarlyFu => "early-fu",
            Variant::Rgb => "rgb",
            Variant::Sparse => "sparse",
        }
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Aggregation of the demonstration representations per patch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Aggregation {
    /// Mean over the observed pixels of the patch (the CNP form; permutation-invariant).
    Masked,
    /// Average pooling over all pixels of the patch, as drawn in the paper's figure.
    Mean,
}

/// The unit of depth inside the network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DepthNorm {
    /// `depth_scale` metres for every image.
    Fixed,
    /// The mean observed depth of each image (`depth_scale` when it has none): the network then
    /// predicts depth relative to what the LIDAR measured, and the scale comes from the LIDAR.
    /// Not in the paper; it makes short CPU trainings converge much faster.
    Observed,
}

/// A classical densification of the sparse input that the network corrects (not in the paper;
/// "classical prior + learned residual", as DenseLiDAR).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Prior {
    /// None: the network predicts depth itself (the paper).
    None,
    /// The nearest-neighbour fill ([`prior::nearest_fill`], the `nearest` baseline) joins the
    /// network's dense inputs, normalised like the sparse depth, beside the raw points and their
    /// mask; the network predicts a log-ratio on it, and starts at exactly the fill.
    Nearest,
}

impl Prior {
    /// The config / command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Prior::None => "none",
            Prior::Nearest => "nearest",
        }
    }
}

/// Context network settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContextConfig {
    /// ResNet depth: 18, 34 or 50 (the figure: 50).
    pub resnet: usize,
    /// Channels after the 1x1 reduction; the 4 ResUpProj halve it each. 0 = half the encoder's.
    pub decoder_channels: i64,
    /// Context feature channels.
    pub out_channels: i64,
    /// BatchNorm after each decoder conv (Ma et al.'s choice; not drawn).
    pub batch_norm: bool,
    /// A ReLU after each ResUpProj's residual sum, as Ma et al.'s UpProj (not drawn in the
    /// paper's figure; off by default, so older configs keep their network).
    pub upproj_relu: bool,
}

/// Depth network settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthConfig {
    /// One sparse conv per kernel size (paper: 7, 5, 3, 3, 3; ablation: 3 layers).
    pub kernels: Vec<i64>,
    /// Feature channels (SCNN: 16).
    pub channels: i64,
}

/// Inductive fusion block settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionConfig {
    /// Width of the residual blocks.
    pub channels: i64,
    /// Aggregation patch size in pixels.
    pub patch: i64,
    /// Mean over observed pixels or over all.
    pub aggregation: Aggregation,
    /// Demonstration net kernels (paper: RB3x3 x3, RB1x1).
    pub demonstration_kernels: Vec<i64>,
    /// Prediction net kernels (paper: RB3x3 x3, RB1x1 x2).
    pub prediction_kernels: Vec<i64>,
    /// Also give the prediction net the image-wide mean of the observations' representations
    /// (the original CNP aggregation). Not in the paper; off in the `paper` preset.
    pub global: bool,
}

/// The whole network's configuration, stored as `config.json` beside the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// Which network.
    pub variant: Variant,
    /// Metres per network unit: sparse input is divided by it, the output multiplied.
    pub depth_scale: f64,
    /// How the unit is chosen per image.
    pub depth_norm: DepthNorm,
    /// Context network.
    pub context: ContextConfig,
    /// Depth network.
    pub depth: DepthConfig,
    /// Fusion block.
    pub fusion: FusionConfig,
    /// Dense classical prior the network corrects (`none` = the paper's network).
    pub prior: Prior,
}

impl Default for ContextConfig {
    fn default() -> Self {
        ContextConfig {
            resnet: 50,
            decoder_channels: 0,
            out_channels: 32,
            batch_norm: true,
            upproj_relu: false,
        }
    }
}

impl Default for DepthConfig {
    fn default() -> Self {
        DepthConfig {
            kernels: vec![7, 5, 3, 3, 3],
            channels: 16,
        }
    }
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            channels: 32,
            patch: 8,
            aggregation: Aggregation::Masked,
            demonstration_kernels: vec![3, 3, 3, 1],
            prediction_kernels: vec![3, 3, 3, 1, 1],
            global: false,
        }
    }
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig::paper(Variant::Inductive)
    }
}

/// Named presets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The paper's sizes (ResNet-50).
    Paper,
    /// ResNet-18, narrow heads, depth relative to the observations, global aggregation and the
    /// nearest-fill prior: trains on a CPU in minutes.
    Small,
    /// The narrowest network that still has every part; for tests.
    Tiny,
}

impl ModelConfig {
    /// The paper's network for `variant` (ResNet-50, 5 sparse convs).
    pub fn paper(variant: Variant) -> Self {
        ModelConfig {
            variant,
            depth_scale: 10.0,
            depth_norm: DepthNorm::Fixed,
            context: ContextConfig::default(),
            depth: DepthConfig::default(),
            fusion: FusionConfig::default(),
            prior: Prior::None,
        }
    }

    /// A preset for `variant`.
    pub fn preset(preset: Preset, variant: Variant) -> Self {
        let mut c = ModelConfig::paper(variant);
        match preset {
            Preset::Paper => {}
            Preset::Small => {
                c.context = ContextConfig {
                    resnet: 18,
                    decoder_channels: 128,
                    out_channels: 16,
                    batch_norm: true,
                    upproj_relu: false,
                };
                c.depth.channels = 16;
                c.fusion.channels = 16;
                // Extensions that make minutes of CPU training useful (see DepthNorm,
                // FusionConfig::global and Prior); the paper preset keeps the paper's design.
                // With the nearest prior, 195 steps on 316 synthetic indoor frames reached val
                // RMSE 0.335 m against 0.447 m without it and 0.356 m for the nearest fill itself
                // (same seed and schedule; README, "The network").
                c.depth_norm = DepthNorm::Observed;
                c.fusion.global = true;
                // The rgb variant sees no sparse input, so it has nothing to fill.
                if variant != Variant::Rgb {
                    c.prior = Prior::Nearest;
                }
            }
            Preset::Tiny => {
                c.context = ContextConfig {
                    resnet: 18,
                    decoder_channels: 32,
                    out_channels: 4,
                    batch_norm: true,
                    upproj_relu: false,
                };
                c.depth.channels = 4;
                c.fusion.channels = 4;
                c.fusion.patch = 4;
            }
        }
        c
    }

    /// Checks the values a network can be built from.
    ///
    /// # Errors
    /// [`Error::Config`] naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, why: String| Err(Error::Config(format!("{field}: {why}")));
        if ![18, 34, 50].contains(&self.context.resnet) {
            return bad(
                "context.resnet",
                format!("{} is not one of 18, 34, 50", self.context.resnet),
            );
        }
        if self.context.decoder_channels != 0
            && (self.context.decoder_channels < 16 || self.context.decoder_channels % 16 != 0)
        {
            return bad(
                "context.decoder_channels",
                format!(
                    "{} must be 0 or a multiple of 16",
                    self.context.decoder_channels
                ),
            );
        }
        if self.context.out_channels < 1 || self.depth.channels < 1 || self.fusion.channels < 1 {
            return bad("channels", "every channel count must be >= 1".into());
        }
        if self.depth.kernels.is_empty() || self.depth.kernels.iter().any(|&k| k < 1 || k % 2 == 0)
        {
            return bad(
                "depth.kernels",
                format!("{:?} must be odd sizes, at least one", self.depth.kernels),
            );
        }
        for (field, ks) in [
            (
                "fusion.demonstration_kernels",
                &self.fusion.demonstration_kernels,
            ),
            ("fusion.prediction_kernels", &self.fusion.prediction_kernels),
        ] {
            if ks.is_empty() || ks.iter().any(|&k| k < 1 || k % 2 == 0) {
                return bad(field, format!("{ks:?} must be odd sizes, at least one"));
            }
        }
        if self.fusion.patch < 1 {
            return bad(
                "fusion.patch",
                format!("{} must be >= 1", self.fusion.patch),
            );
        }
        if !(self.depth_scale > 0.0 && self.depth_scale.is_finite()) {
            return bad("depth_scale", format!("{} must be > 0", self.depth_scale));
        }
        if self.prior != Prior::None && self.variant == Variant::Rgb {
            return bad(
                "prior",
                format!(
                    "`{}` needs the sparse input, which the rgb variant does not see",
                    self.prior.name()
                ),
            );
        }
        Ok(())
    }

    fn context_with_decoder(&self) -> ContextConfig {
        let mut c = self.context.clone();
        if c.decoder_channels == 0 {
            // Half the encoder's last-stage channels, as Ma et al.
            c.decoder_channels = if c.resnet == 50 { 1024 } else { 256 };
        }
        c
    }
}

enum Net {
    Inductive {
        context: ContextNet,
        depth: DepthNet,
        fusion: InductiveFusion,
    },
    Late {
        context: ContextNet,
        depth: DepthNet,
        fusion: LateFusion,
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

/// A built network (its variables live in the `nn::Path`'s VarStore).
pub struct DepthModel {
    /// The configuration it was built from.
    pub config: ModelConfig,
    net: Net,
}

/// Channels of the dense input with a prior: sparse depth, mask, prior.
const PRIOR_CHANNELS: i64 = 3;

/// Bound of the predicted log-ratio on a prior (a factor e^4, about 55).
const RESIDUAL_LOG_LIMIT: f64 = 4.0;

const IMAGENET_MEAN: [f64; 3] = [0.485, 0.456, 0.406];
const IMAGENET_STD: [f64; 3] = [0.229, 0.224, 0.225];

impl DepthModel {
    /// Builds the network of `config` under `p`.
    ///
    /// # Errors
    /// An invalid configuration.
    pub fn new(p: &nn::Path, config: &ModelConfig) -> Result<Self> {
        config.validate()?;
        let ctx_cfg = config.context_with_decoder();
        let context = |c_in| ContextNet::new(&(p / "context"), &ctx_cfg, c_in);
        let depth = || DepthNet::new(&(p / "depth"), &config.depth);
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
            Variant::Inductive => {
                let (context, depth) = (context(3), depth());
                let fusion = InductiveFusion::new(
                    &(p / "fusion"),
                    &config.fusion,
                    context.out_channels,
                    depth.out_channels,
                    c_prior,
                );
                Net::Inductive {
                    context,
                    depth,
                    fusion,
                }
            }
            Variant::Late => {
                let (context, depth) = (context(3), depth());
                let fusion = LateFusion::new(
                    &(p / "fusion"),
                    &config.fusion,
                    context.out_channels,
                    depth.out_channels,
                    c_prior,
                );
                Net::Late {
                    context,
                    depth,
                    fusion,
                }
            }
            Variant::EarlyMa => Net::EarlyMa {
                net: MaNet::new(&(p / "ma"), ctx_cfg.resnet, c_early, ctx_cfg.batch_norm),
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
        Ok(DepthModel {
            config: config.clone(),
            net,
        })
    }

    /// Dense depth in metres (N, 1, H, W), > 0 everywhere, from `rgb` (N, 3, H, W) in [0, 1] and
    /// `sparse` (N, 1, H, W) in metres with 0 where nothing was observed. `train` selects
    /// BatchNorm's training behaviour.
    pub fn forward_t(&self, rgb: &Tensor, sparse: &Tensor, train: bool) -> Tensor {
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
                let p = prior::nearest_fill(sparse) / &scale;
                Some(p.where_self(&p.gt(0.0), &p.ones_like()))
            }
        };
        // (N, PRIOR_CHANNELS, H, W): the raw points and their mask beside the prior.
        let dense = prior.as_ref().map(|p| {
            Tensor::cat(
                &[d.shallow_clone(), mask.shallow_clone(), p.shallow_clone()],
                1,
            )
        });
        let image = normalize_rgb(rgb);
        let rgbd = || match &dense {
            Some(x) => Tensor::cat(&[image.shallow_clone(), x.shallow_clone()], 1),
            None => Tensor::cat(&[image.shallow_clone(), d.shallow_clone()], 1),
        };
        let raw = match &self.net {
            Net::Inductive {
                context,
                depth,
                fusion,
            } => {
                let ctx = context.forward_t(&image, train);
                let (feat, _) = depth.forward(&d, &mask);
                fusion.forward(&ctx, &feat, &mask, dense.as_ref())
            }
            Net::Late {
                context,
                depth,
                fusion,
            } => {
                let ctx = context.forward_t(&image, train);
                let (feat, _) = depth.forward(&d, &mask);
                fusion.forward(&ctx, &feat, dense.as_ref())
            }
            Net::EarlyMa { net } => net.forward_t(&rgbd(), train),
            Net::EarlyFu { context, head } => {
                head.forward(&context.forward_t(&rgbd(), train).relu())
            }
            Net::Rgb { context, head } => head.forward(&context.forward_t(&image, train).relu()),
            Net::Sparse { depth, head } => {
                let feat = depth.forward(&d, &mask).0;
                head.forward(&match &dense {
                    Some(x) => Tensor::cat(&[feat, x.shallow_clone()], 1),
                    None => feat,
                })
            }
        };
        // fp32 from here whatever the precision of the layers: the output and the log-ratio on the
        // prior need more than bf16's 8 significant bits (0.4%, 2 cm at 5 m).
        let raw = raw.to_kind(Kind::Float);
        match prior {
            // softplus keeps depth positive with a useful gradient everywhere.
            None => raw.softplus() * scale,
            // A log-ratio on the prior rather than an additive correction: positive by
            // construction, scale-free (an error of 10% costs the same at 1 m and at 50 m, and
            // DepthNorm::Observed's invariance holds), and exactly the prior for raw = 0, which
            // the zero-initialised heads give at init. tanh bounds the ratio to e^+-4 so an early
            // large step cannot overflow, with a gradient everywhere (a clamp would have none).
            Some(p) => p * scale * ((raw / RESIDUAL_LOG_LIMIT).tanh() * RESIDUAL_LOG_LIMIT).exp(),
        }
    }

    /// Multiply-accumulates of one forward pass at `height` x `width` (batch 1; FLOPs = 2 x MACs).
    pub fn forward_macs(&self, height: i64, width: i64, device: Device) -> u64 {
        let rgb = Tensor::zeros([1, 3, height, width], (Kind::Float, device));
        let sparse = Tensor::zeros([1, 1, height, width], (Kind::Float, device));
        tch::no_grad(|| layers::count_macs(|| self.forward_t(&rgb, &sparse, false))).1
    }
}

fn normalize_rgb(rgb: &Tensor) -> Tensor {
    let dev = rgb.device();
    let mean = Tensor::from_slice(&IMAGENET_MEAN)
        .to_kind(Kind::Float)
        .to_device(dev)
        .view([1, 3, 1, 1]);
    let std = Tensor::from_slice(&IMAGENET_STD)
        .to_kind(Kind::Float)
        .to_device(dev)
        .view([1, 3, 1, 1]);
    (rgb - mean) / std
}

/// Number of trainable scalars in `vs`.
pub fn parameter_count(vs: &nn::VarStore) -> i64 {
    vs.trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum()
}

/// Loads a torchvision ResNet state_dict (converted to safetensors, names like `conv1.weight`,
/// `layer1.0.bn1.running_mean`) into the encoder under `prefix` (e.g. `context.encoder`).
/// `fc.*` and `num_batches_tracked` are skipped; a 3-channel `conv1` fills the RGB part of a
/// conv1 with more input channels (RGB-D, or RGB + depth + mask + prior), leaving the others as
/// initialised. Returns the number of tensors set.
///
/// # Errors
/// An unreadable file, a shape mismatch, or a file that sets nothing (wrong names).
pub fn load_torchvision_encoder(vs: &nn::VarStore, path: &Path, prefix: &str) -> Result<usize> {
    let tensors = Tensor::read_safetensors(path)
        .map_err(|e| Error::Model(format!("{}: {e}", path.display())))?;
    let vars = vs.variables();
    let mut set = 0;
    for (name, src) in tensors {
        if name.starts_with("fc.") || name.ends_with("num_batches_tracked") {
            continue;
        }
        let key = format!("{prefix}.{name}");
        let Some(dst) = vars.get(&key) else {
            return Err(Error::Model(format!(
                "{}: `{name}` has no counterpart `{key}` in the model",
                path.display()
            )));
        };
        let (ds, ss) = (dst.size(), src.size());
        let mut dst = dst.shallow_clone();
        tch::no_grad(|| -> Result<()> {
            if ds == ss {
                dst.copy_(&src.to_kind(dst.kind()));
            } else if name == "conv1.weight"
                && ds.len() == 4
                && ss.len() == 4
                && ds[1] > 3
                && ss[1] == 3
                && ds[0] == ss[0]
            {
                dst.narrow(1, 0, 3).copy_(&src.to_kind(dst.kind()));
            } else {
                return Err(Error::Model(format!(
                    "{}: `{name}` has shape {ss:?}, the model's `{key}` {ds:?}",
                    path.display()
                )));
            }
            Ok(())
        })?;
        set += 1;
    }
    if set == 0 {
        return Err(Error::Model(format!(
            "{}: no ResNet tensors found",
            path.display()
        )));
    }
    Ok(set)
}

#[cfg(test)]
mod tests;
