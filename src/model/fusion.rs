//! The inductive late-fusion block (paper figure, yellow), after Conditional Neural Processes:
//! a demonstration net h encodes each observed pixel (context x mask, depth feature) into r_i;
//! the r_i are averaged per image patch (the CNP aggregation, permutation-invariant in the
//! observations) and brought back to feature resolution; a prediction net g, conditioned on the
//! context features and the aggregate, predicts depth everywhere. Also the plain late-fusion
//! ablation (the same inputs through 9 residual blocks).

use super::layers::{Conv, ResidualStack, cat_channels, in_nhwc};
use super::{Aggregation, FusionConfig};
use tch::nn;
use tch::{Kind, Tensor};

/// Averages `r` (N, C, H, W) over non-overlapping `patch` x `patch` windows and repeats the means
/// back to H x W. Returns C + 1 channels: the means, then the fraction of observed pixels in the
/// patch (so the prediction net can tell an empty patch from a zero representation).
///
/// `Masked` is the CNP mean over observed pixels (`m` = 1); `Mean` is the figure's AvgPool over
/// all pixels. Windows at the right and bottom edges of odd sizes cover only in-bounds pixels.
pub fn aggregate(r: &Tensor, m: &Tensor, patch: i64, mode: Aggregation) -> Tensor {
    let (_, _, h, w) = r.size4().expect("4-d representation");
    let pool = |t: &Tensor| {
        t.avg_pool2d(
            [patch, patch],
            [patch, patch],
            [0, 0],
            true,
            false,
            None::<i64>,
        )
    };
    let density = pool(m);
    let mean = match mode {
        Aggregation::Mean => pool(r),
        // Where no pixel is observed the numerator is 0 too, so the clamp gives 0, not NaN.
        Aggregation::Masked => pool(&(r * m)) / density.clamp_min(1e-6),
    };
    // Each patch's values repeated over its patch x patch pixels.
    // Built channels-last, the layout of the convolutions that read it.
    let low = Tensor::cat(&[mean, density], 1);
    let (n, c, ph, pw) = low.size4().expect("4-d");
    in_nhwc(&low, |t| {
        t.reshape([n, ph, 1, pw, 1, c])
            .expand([n, ph, patch, pw, patch, c], false)
            .reshape([n, ph * patch, pw * patch, c])
            .narrow(1, 0, h)
            .narrow(2, 0, w)
    })
}

/// The CNP's original aggregation: the mean of `r` over every observed pixel of the image,
/// broadcast to every pixel (N, C, H, W). Patches far from a planar LIDAR's scan line see no
/// observation; this gives them the scene's representation all the same.
pub fn global_mean(r: &Tensor, m: &Tensor) -> Tensor {
    let num = (r * m).sum_dim_intlist([2i64, 3].as_slice(), true, Kind::Float);
    let den = m
        .sum_dim_intlist([2i64, 3].as_slice(), true, Kind::Float)
        .clamp_min(1.0);
    (num / den).to_kind(r.kind()).expand_as(r)
}

/// Demonstration net + aggregation + prediction net + 1x1 head.
#[derive(Debug)]
pub struct InductiveFusion {
    demonstration: ResidualStack,
    prediction: ResidualStack,
    head: Conv,
    patch: i64,
    aggregation: Aggregation,
    global: bool,
}

impl InductiveFusion {
    /// Builds it for `c_ctx` context and `c_depth` depth feature channels. `c_prior` channels of
    /// dense input with a prior (sparse depth, mask, prior; 0 without) join the prediction net's
    /// input. The head starts at 0 (see [`super::DepthModel::new`]).
    pub fn new(p: &nn::Path, cfg: &FusionConfig, c_ctx: i64, c_depth: i64, c_prior: i64) -> Self {
        let c = cfg.channels;
        InductiveFusion {
            demonstration: ResidualStack::new(
                &(p / "demonstration"),
                c_ctx + c_depth,
                c,
                &cfg.demonstration_kernels,
            ),
            prediction: ResidualStack::new(
                &(p / "prediction"),
                c_ctx + c + 1 + (if cfg.global { c } else { 0 }) + c_prior,
                c,
                &cfg.prediction_kernels,
            ),
            head: Conv::zeros(p / "head", c, 1, 1),
            patch: cfg.patch,
            aggregation: cfg.aggregation,
            global: cfg.global,
        }
    }

    /// One-channel pre-activation depth from context features, depth features, the observation
    /// mask (N, 1, H, W) and the dense input with the prior when the block was built for one;
    /// with the prediction net's features under the head (for the uncertainty head).
    pub fn forward(
        &self,
        ctx: &Tensor,
        depth: &Tensor,
        mask: &Tensor,
        prior: Option<&Tensor>,
    ) -> (Tensor, Option<Tensor>) {
        let x = cat_channels(&[ctx * mask, depth.shallow_clone()]);
        let r = self.demonstration.forward(&x);
        let mut parts = vec![
            ctx.shallow_clone(),
            aggregate(&r, mask, self.patch, self.aggregation),
        ];
        if self.global {
            parts.push(global_mean(&r, mask));
        }
        if let Some(p) = prior {
            parts.push(p.shallow_clone());
        }
        let y = self.prediction.forward(&cat_channels(&parts));
        (self.head.forward(&y), Some(y))
    }
}

/// The plain late-fusion ablation: concatenated context and depth features through as many
/// residual blocks as the inductive block has (demonstration + prediction), then a 1x1 head.
#[derive(Debug)]
pub struct LateFusion {
    blocks: ResidualStack,
    head: Conv,
}

impl LateFusion {
    /// Builds it with the same widths and kernels as [`InductiveFusion`]; `c_prior` channels of
    /// dense input with a prior join the input.
    pub fn new(p: &nn::Path, cfg: &FusionConfig, c_ctx: i64, c_depth: i64, c_prior: i64) -> Self {
        let kernels: Vec<i64> = cfg
            .demonstration_kernels
            .iter()
            .chain(&cfg.prediction_kernels)
            .copied()
            .collect();
        LateFusion {
            blocks: ResidualStack::new(
                &(p / "blocks"),
                c_ctx + c_depth + c_prior,
                cfg.channels,
                &kernels,
            ),
            head: Conv::zeros(p / "head", cfg.channels, 1, 1),
        }
    }

    /// One-channel pre-activation depth (with the dense input with a prior when built for one),
    /// with the features under the head.
    pub fn forward(
        &self,
        ctx: &Tensor,
        depth: &Tensor,
        prior: Option<&Tensor>,
    ) -> (Tensor, Option<Tensor>) {
        let mut parts = vec![ctx.shallow_clone(), depth.shallow_clone()];
        if let Some(p) = prior {
            parts.push(p.shallow_clone());
        }
        let y = self.blocks.forward(&cat_channels(&parts));
        (self.head.forward(&y), Some(y))
    }
}
