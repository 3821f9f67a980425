//! The uncertainty head (not in the paper): a per-pixel Laplace scale `b` beside the depth, the
//! predictive distribution a conditional neural process is built to give.
//!
//! It reads the network's last features (for the two-branch networks also the context
//! features), the predicted depth, the dense prior inputs and the distance to the nearest
//! measurement, all detached: its gradient never reaches the depth, so
//! training it (with the Laplace negative log-likelihood, [`laplace_nll`]) leaves the mean
//! exactly as good as without it. The scale is relative to the predicted depth, as depth
//! errors are: `b = depth x exp(s)`, with `s` bounded by tanh around ln 0.1 (a 10% error), where
//! the zero-initialised last layer starts it.

use super::layers::{Conv, cat_channels};
use tch::{Kind, Tensor, nn};

/// Hidden channels of the head.
const WIDTH: i64 = 32;

/// The relative scale at initialisation, ln 0.1.
const LOG_SCALE_AT_INIT: f64 = -std::f64::consts::LN_10;

/// Bound of the head's log-scale around [`LOG_SCALE_AT_INIT`] (a factor e^5 either way).
const LOG_SCALE_LIMIT: f64 = 5.0;

/// Laplace scales are at least this (metres): the NLL divides by them.
pub const MIN_SCALE: f64 = 1e-4;

/// Four convolutions (3x3 at dilations 1, 2 and 4: a 15-pixel view; then 1x1) from the head's
/// inputs to one log-scale channel.
#[derive(Debug)]
pub struct UncertaintyHead {
    hidden: [Conv; 3],
    out: Conv,
}

/// Input channels besides the network's features: log depth, distance to the nearest
/// measurement.
pub const EXTRA_CHANNELS: i64 = 2;

impl UncertaintyHead {
    /// The head for `c_in` input channels (features, dense prior inputs and
    /// [`EXTRA_CHANNELS`]).
    pub fn new(p: &nn::Path, c_in: i64) -> Self {
        UncertaintyHead {
            hidden: [
                Conv::dilated(p / "conv1", c_in, WIDTH, 3, 1),
                Conv::dilated(p / "conv2", WIDTH, WIDTH, 3, 2),
                Conv::dilated(p / "conv3", WIDTH, WIDTH, 3, 4),
            ],
            out: Conv::zeros(p / "out", WIDTH, 1, 1),
        }
    }

    /// The Laplace scale in metres (N, 1, H, W), fp32, from `inputs` (the detached features and
    /// dense inputs, in the activations' kind), the predicted depth `depth` in metres (fp32) and
    /// the distance `distance` in pixels to the nearest measurement.
    pub fn forward(
        &self,
        inputs: &[Tensor],
        depth: &Tensor,
        distance: &Tensor,
        unit: &Tensor,
    ) -> Tensor {
        let kind = inputs[0].kind();
        let depth = depth.detach();
        // Depth in the network's unit and distance on log scales: both span decades.
        let log_depth = (&depth / unit).clamp_min(1e-3).log().to_kind(kind);
        let log_distance = (distance + 1.0).log().to_kind(kind);
        let mut parts: Vec<Tensor> = inputs.iter().map(|t| t.detach()).collect();
        parts.push(log_depth);
        parts.push(log_distance);
        let mut x = cat_channels(&parts);
        for conv in &self.hidden {
            x = conv.forward(&x).relu();
        }
        let s = self.out.forward(&x).to_kind(Kind::Float);
        let log_scale = LOG_SCALE_AT_INIT + (s / LOG_SCALE_LIMIT).tanh() * LOG_SCALE_LIMIT;
        (depth * log_scale.exp()).clamp_min(MIN_SCALE)
    }
}

/// The Laplace negative log-likelihood of `gt` under location `pred` and scale `scale`, averaged
/// over the pixels with `gt` > 0 (the sum and the pixel count, to be normalised as the caller's
/// loss is). The location is detached: this loss trains the scale alone.
pub fn laplace_nll(pred: &Tensor, scale: &Tensor, gt: &Tensor) -> (Tensor, Tensor) {
    let valid = gt.gt(0.0).to_kind(Kind::Float);
    let b = scale.clamp_min(MIN_SCALE);
    let nll = (&b * 2.0).log() + (pred.detach() - gt).abs() / &b;
    (
        (nll * &valid).sum(Kind::Float),
        valid.sum(Kind::Float).detach(),
    )
}
