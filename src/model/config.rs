//! The configurations of the networks ([`ModelConfig`] and its parts), the variants of the
//! paper's comparisons ([`Variant`]) and the size presets ([`Preset`]) with their validation.
//! A preset's training recipe is [`crate::train::TrainConfig::preset`].

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// The most channels of any layer a config may ask for.
pub const MAX_CHANNELS: i64 = 4096;
/// The largest convolution kernel a config may ask for.
pub const MAX_KERNEL: i64 = 31;
/// The most layers in one kernel list.
pub const MAX_LAYERS: usize = 32;
/// The largest aggregation patch, pixels.
pub const MAX_PATCH: i64 = 1024;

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
    /// The nearest-neighbour fill ([`super::prior::nearest_fill`], the `nearest` baseline) joins the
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

/// The context network's encoder.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Encoder {
    /// A torchvision ResNet of depth `resnet` (the paper).
    #[default]
    Resnet,
    /// EfficientNet-Lite0, whose ImageNet weights `make setup` installs (`resnet` is then
    /// unused; see the `efficientnet` module).
    EfficientnetLite0,
}

impl Encoder {
    /// The config / command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Encoder::Resnet => "resnet",
            Encoder::EfficientnetLite0 => "efficientnet-lite0",
        }
    }
}

/// Context network settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContextConfig {
    /// The encoder (older configs, which have no such field, are ResNets).
    pub encoder: Encoder,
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
    /// The pixel scale the network was trained at (written by training; None for a network that
    /// was never trained, or trained before this was recorded). Scale-aware inference
    /// ([`crate::infer::scale`]) runs frames at this scale.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera: Option<TrainingCamera>,
    /// An uncertainty head beside the depth ([`super::uncertainty`]): a per-pixel Laplace scale
    /// read from the network's last features, which never changes the depth. Off by default,
    /// so older configs keep their network; early-ma has none.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub uncertainty: bool,
    /// Its calibration, fitted after training (`depthfuse calibrate`); without one the raw
    /// Laplace scale is reported.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<depthfuse_core::uncertainty::CalibrationSet>,
}

/// The camera of a network's training frames, as the network saw them (after the val transform).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingCamera {
    /// Focal length, pixels (the median fx of the val frames).
    pub focal_px: f64,
    /// Frame height, pixels.
    pub height: usize,
    /// Frame width, pixels.
    pub width: usize,
}

impl Default for ContextConfig {
    fn default() -> Self {
        ContextConfig {
            encoder: Encoder::Resnet,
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
            camera: None,
            uncertainty: false,
            calibration: None,
        }
    }

    /// A preset for `variant`.
    pub fn preset(preset: Preset, variant: Variant) -> Self {
        let mut c = ModelConfig::paper(variant);
        match preset {
            Preset::Paper => {}
            Preset::Small => {
                c.context = ContextConfig {
                    encoder: Encoder::Resnet,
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
                    encoder: Encoder::Resnet,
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
        if self.uncertainty && self.variant == Variant::EarlyMa {
            return bad(
                "uncertainty",
                "early-ma has no uncertainty head (inductive, late, early-fu, rgb and sparse do)"
                    .into(),
            );
        }
        if let Some(c) = &self.calibration {
            if !self.uncertainty {
                return bad(
                    "calibration",
                    "a calibration without an uncertainty head".into(),
                );
            }
            c.validate().map_err(|e| Error::Config(e.to_string()))?;
        }
        if let Some(c) = &self.camera {
            if !(c.focal_px.is_finite() && c.focal_px > 0.0 && c.focal_px <= 1e5) {
                return bad(
                    "camera.focal_px",
                    format!("{} must be in (0, 1e5]", c.focal_px),
                );
            }
            if !(1..=16384).contains(&c.height) || !(1..=16384).contains(&c.width) {
                return bad(
                    "camera",
                    format!("size {}x{} (HxW) must be 1..=16384 each", c.height, c.width),
                );
            }
        }
        if self.variant == Variant::EarlyMa && self.context.encoder != Encoder::Resnet {
            return bad(
                "context.encoder",
                format!(
                    "{}: the early-ma network has a ResNet encoder only",
                    self.context.encoder.name()
                ),
            );
        }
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
        // Upper bounds far above any sensible network keep a corrupt config from allocating
        // without bound.
        for (field, c) in [
            ("context.decoder_channels", self.context.decoder_channels),
            ("context.out_channels", self.context.out_channels),
            ("depth.channels", self.depth.channels),
            ("fusion.channels", self.fusion.channels),
        ] {
            if !(0..=MAX_CHANNELS).contains(&c) || (c == 0 && field != "context.decoder_channels") {
                return bad(field, format!("{c} channels: need 1..={MAX_CHANNELS}"));
            }
        }
        for (field, ks) in [
            ("depth.kernels", &self.depth.kernels),
            (
                "fusion.demonstration_kernels",
                &self.fusion.demonstration_kernels,
            ),
            ("fusion.prediction_kernels", &self.fusion.prediction_kernels),
        ] {
            if ks.is_empty()
                || ks.len() > MAX_LAYERS
                || ks
                    .iter()
                    .any(|&k| !(1..=MAX_KERNEL).contains(&k) || k % 2 == 0)
            {
                return bad(
                    field,
                    format!("{ks:?} must be 1..={MAX_LAYERS} odd sizes of at most {MAX_KERNEL}"),
                );
            }
        }
        if !(1..=MAX_PATCH).contains(&self.fusion.patch) {
            return bad(
                "fusion.patch",
                format!("{} must be in 1..={MAX_PATCH}", self.fusion.patch),
            );
        }
        if !(self.depth_scale > 0.0 && self.depth_scale <= 1e4) {
            return bad(
                "depth_scale",
                format!("{} must be in (0, 10000] metres", self.depth_scale),
            );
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

    pub(crate) fn context_with_decoder(&self) -> ContextConfig {
        let mut c = self.context.clone();
        if c.decoder_channels == 0 {
            // Half the encoder's last-stage channels, as Ma et al.
            c.decoder_channels = match (c.encoder, c.resnet) {
                (Encoder::Resnet, 50) => 1024,
                (Encoder::Resnet, _) => 256,
                // 320 channels at stride 32.
                (Encoder::EfficientnetLite0, _) => 160,
            };
        }
        c
    }
}
