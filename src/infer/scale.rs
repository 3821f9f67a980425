//! Scale-aware inference: a network runs frames at the pixel scale it was trained at.
//!
//! A convolutional network learns features of a certain size in pixels. A 640x480 camera sees a
//! chair five times as many pixels wide as the 128x96 frames the shipped indoor model trained
//! on, so run at native size the network no longer recognises it. The rule ([`ScaleRule::Auto`]):
//!
//! - the network's training frames had focal length `f_t` pixels ([`TrainingCamera`]);
//! - the frame has focal length `f` (its intrinsics; without them the training field of view is
//!   assumed: `f = f_t * max(W / W_t, H / H_t)`, the frame covering the training frame's view);
//! - the frame is resampled by `s = f_t / f` (area averaging down, bilinear up), its sparse points
//!   moved to their pixel at that scale (the nearest depth where several meet), the network run
//!   there, and its depth brought back to the frame's size by a guided filter steered by the
//!   full-resolution image ([`guided_upsample`]: edges follow the image, not plain bilinear);
//! - what the low resolution lost around each measured point comes back at full resolution:
//!   the residuals there (measured minus completed) are spread a few network pixels around
//!   each point and added ([`refine_residuals`]); measured depths are kept where they were
//!   measured.
//!
//! Within [`NATIVE_TOLERANCE`] of 1 the frame runs at its own size.

use crate::error::{Error, Result};
use crate::model::TrainingCamera;
use depthfuse_core::image::Intrinsics;
use depthfuse_core::{DepthMap, Rgb, Size};
use std::str::FromStr;
use tch::{Kind, Tensor};

/// Scale factors this close to 1 run the frame at its own size (resampling would cost more than
/// the mismatch).
pub const NATIVE_TOLERANCE: f64 = 0.1;

/// Box radius of the guided filter, in low-resolution pixels. Radius and [`GUIDE_EPS`] were
/// chosen on synthetic tuning frames (seed 7; `cargo run --release --example upsampling`): at
/// radius 4 and eps 1e-3 the mean RMSE over 12 indoor frames at 480x640 was 0.511 m at the
/// planar LIDAR and 0.214 m at 200 points, against 0.530 and 0.279 for bilinear; outdoor
/// (8 frames, 352x1216) 6.94 and 3.98 m against 7.60 and 4.87. Radius 8 smooths more: better at
/// the planar line, worse at 200 points.
pub const GUIDE_RADIUS: i64 = 4;
/// Regularisation of the guided filter (intensity variance, image values in [0, 1]): below it a
/// patch's texture is taken for noise, above it for an edge the depth may follow.
pub const GUIDE_EPS: f64 = 1e-3;

/// Width of the residual refinement's Gaussian, in network pixels (x the frame's resampling
/// factor gives full-resolution pixels), and its prior weight: [`refine_residuals`]. Both were
/// chosen on synthetic tuning frames (seed 7; `cargo run --release --example refine`) from
/// widths 0.5, 1, 2, 4 and weights 0.05, 0.3, 1, by the rule: lower mean RMSE than the guided
/// filter alone on all six rows (indoor 480x640 and outdoor 352x1216; planar LIDAR, 200 and 500
/// points), then the largest mean relative gain. Width 2 and weight 1, against the filter alone:
/// indoor (24 frames, network at a fifth) 0.3911 / 0.1764 / 0.1407 m against 0.3914 / 0.1792 /
/// 0.1493; outdoor (12 frames, at 1/4.6) 5.136 / 3.360 / 3.016 m against 5.149 / 3.394 / 3.116.
/// Those figures are of the exact full-resolution Gaussian (the example computed it then); the
/// library runs it on a coarse grid ([`refine_residuals`]), measured on the held-out checks.
pub const REFINE_SIGMA: f64 = 2.0;
/// See [`REFINE_SIGMA`]: the weight, against a point's own (1 at its centre), that keeps a
/// lone point's residual from being copied in full around it (it gets half).
pub const REFINE_PRIOR: f64 = 1.0;

/// How a frame's size relates to the network's.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum ScaleRule {
    /// Run at the training scale (module docs); native for a network without a recorded
    /// training camera.
    #[default]
    Auto,
    /// Run at the frame's own size.
    Native,
    /// Resample the frame by this factor (0.5 = half the size each way).
    Factor(f64),
}

impl FromStr for ScaleRule {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim() {
            "auto" => Ok(ScaleRule::Auto),
            "native" => Ok(ScaleRule::Native),
            f => match f.parse::<f64>() {
                Ok(v) if v.is_finite() && (0.01..=10.0).contains(&v) => Ok(ScaleRule::Factor(v)),
                _ => Err(Error::Invalid(format!(
                    "--scale `{s}`: expected auto, native or a factor in [0.01, 10]"
                ))),
            },
        }
    }
}

impl std::fmt::Display for ScaleRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ScaleRule::Auto => f.write_str("auto"),
            ScaleRule::Native => f.write_str("native"),
            ScaleRule::Factor(v) => write!(f, "{v}"),
        }
    }
}

/// The size a frame of size `frame` runs at under `rule`, for a network trained on `camera`,
/// given the frame's intrinsics if known.
pub fn network_size(
    rule: ScaleRule,
    camera: Option<&TrainingCamera>,
    frame: Size,
    intrinsics: Option<&Intrinsics>,
) -> Size {
    let Size { height, width } = frame;
    let factor = match (rule, camera) {
        (ScaleRule::Native, _) | (ScaleRule::Auto, None) => 1.0,
        (ScaleRule::Factor(s), _) => s,
        (ScaleRule::Auto, Some(c)) => {
            let focal = match intrinsics {
                Some(k) if k.fx.is_finite() && k.fx > 0.0 => f64::from(k.fx),
                _ => {
                    c.focal_px
                        * (width as f64 / c.width as f64).max(height as f64 / c.height as f64)
                }
            };
            c.focal_px / focal
        }
    };
    if (factor - 1.0).abs() <= NATIVE_TOLERANCE {
        return frame;
    }
    let side = |n: usize| ((n as f64 * factor).round() as usize).max(1);
    Size::new(side(height), side(width))
}

/// Resamples images (N, C, H, W) to `height` x `width`: area averaging when shrinking (as
/// PyTorch's `mode="area"`), bilinear when growing.
pub fn resample_images(images: &Tensor, height: usize, width: usize) -> Tensor {
    let (_, _, h, w) = images.size4().expect("(N, C, H, W)");
    let (th, tw) = (height as i64, width as i64);
    if (th, tw) == (h, w) {
        return images.shallow_clone();
    }
    if th <= h && tw <= w {
        images.adaptive_avg_pool2d([th, tw])
    } else {
        images.upsample_bilinear2d([th, tw], false, None, None)
    }
}

/// The sparse depth of `sparse` at `height` x `width`: each measured pixel moves to the pixel
/// that covers its centre at the new size; where several meet, the nearest depth is kept (the
/// surface in front, as a LIDAR sees it).
pub fn resample_sparse(sparse: &DepthMap, height: usize, width: usize) -> DepthMap {
    if (sparse.height(), sparse.width()) == (height, width) {
        return sparse.clone();
    }
    let (sx, sy) = (
        width as f64 / sparse.width() as f64,
        height as f64 / sparse.height() as f64,
    );
    let mut out = DepthMap::zeros(width, height);
    for y in 0..sparse.height() {
        let ty = (((y as f64 + 0.5) * sy) as usize).min(height - 1);
        for x in 0..sparse.width() {
            let d = sparse.get(x, y);
            if !(d.is_finite() && d > 0.0) {
                continue;
            }
            let tx = (((x as f64 + 0.5) * sx) as usize).min(width - 1);
            let cur = out.get(tx, ty);
            if cur == 0.0 || d < cur {
                out.set(tx, ty, d);
            }
        }
    }
    out
}

/// Luma (N, 1, H, W) of images (N, 3, H, W) in [0, 1].
fn luma(rgb: &Tensor) -> Tensor {
    let w = Tensor::from_slice(&[0.299f32, 0.587, 0.114])
        .to_device(rgb.device())
        .view([1, 3, 1, 1]);
    (rgb.to_kind(Kind::Float) * w).sum_dim_intlist([1i64].as_slice(), true, Kind::Float)
}

/// Mean over the (2r + 1)^2 box around each pixel, borders averaging what is inside.
fn box_mean(x: &Tensor, r: i64) -> Tensor {
    let k = 2 * r + 1;
    x.avg_pool2d([k, k], [1, 1], [r, r], false, false, None)
}

/// Brings low-resolution depth (N, 1, h, w) up to `rgb_full`'s size (N, 3, H, W) with the fast
/// guided filter (He and Sun, 2015): per low-resolution pixel, depth is fitted as a linear
/// function `a * luma + b` of the image over a box of radius `radius`; the coefficients are
/// averaged, upsampled bilinearly and applied to the full-resolution luma, so depth edges land
/// on the image's edges. `rgb_low` is the image at the depth's size. The result is clamped to
/// the low-resolution depth's range.
pub fn guided_upsample(
    depth_low: &Tensor,
    rgb_low: &Tensor,
    rgb_full: &Tensor,
    radius: i64,
    eps: f64,
) -> Tensor {
    let (_, _, h, w) = rgb_full.size4().expect("(N, 3, H, W)");
    let p = depth_low.to_kind(Kind::Float);
    let up = |t: &Tensor| t.upsample_bilinear2d([h, w], false, None, None);
    let (a, b) = guided_coefficients(&p, rgb_low, radius, eps);
    let q = up(&a) * luma(rgb_full) + up(&b);
    let dims: &[i64] = &[1, 2, 3];
    let lo = p.amin(dims, true);
    let hi = p.amax(dims, true);
    q.clamp_tensor(Some(&lo), Some(&hi))
}

/// The guided filter's coefficients at low resolution, box-averaged: depth ~ `a * luma + b`
/// around each pixel of `depth_low` (N, 1, h, w) given the image `rgb_low` (N, 3, h, w), as
/// [`guided_upsample`] brings them up.
pub(crate) fn guided_coefficients(
    depth_low: &Tensor,
    rgb_low: &Tensor,
    radius: i64,
    eps: f64,
) -> (Tensor, Tensor) {
    let p = depth_low.to_kind(Kind::Float);
    let guide = luma(rgb_low);
    let mean_i = box_mean(&guide, radius);
    let mean_p = box_mean(&p, radius);
    let cov = box_mean(&(&guide * &p), radius) - &mean_i * &mean_p;
    let var = box_mean(&(&guide * &guide), radius) - &mean_i * &mean_i;
    let a = cov / (var + eps);
    let b = &mean_p - &a * &mean_i;
    (box_mean(&a, radius), box_mean(&b, radius))
}

/// (n, n) band of Gaussian taps: entry (i, j) is `exp(-(i - j)^2 / (2 sigma^2))` where
/// `|i - j| <= r`, else 0.
fn gaussian_band(n: i64, sigma: f64, r: i64, device: tch::Device) -> Tensor {
    let mut band = vec![0f32; (n * n) as usize];
    for i in 0..n {
        for j in (i - r).max(0)..=(i + r).min(n - 1) {
            let d = (i - j) as f64;
            band[(i * n + j) as usize] = (-d * d / (2.0 * sigma * sigma)).exp() as f32;
        }
    }
    Tensor::from_slice(&band).view([n, n]).to_device(device)
}

/// Separable Gaussian of standard deviation `sigma` pixels over (N, C, H, W), each channel on
/// its own, its centre tap 1 (not normalised), zero outside the frame, cut at 3 sigma. As two
/// products with banded matrices (`Gy X Gx`): libtorch runs one-channel convolutions with long
/// kernels slowly on a CPU (in a PyTorch replica at 640x480, 3.4 ms of the refinement's
/// 11.4 went to its two convolution passes).
pub(crate) fn gaussian_sum(x: &Tensor, sigma: f64) -> Tensor {
    let r = (3.0 * sigma).ceil() as i64;
    let (_, _, h, w) = x.size4().expect("(N, C, H, W)");
    let x = x.to_kind(Kind::Float);
    let (gy, gx) = (
        gaussian_band(h, sigma, r, x.device()),
        gaussian_band(w, sigma, r, x.device()),
    );
    // Both bands are symmetric, so `X Gx` is the sum along rows.
    gy.matmul(&x).matmul(&gx)
}

/// Sums over `step` x `step` cells of (N, C, H, W), the last row and column of cells cut by
/// the frame's edge: (N, C, ceil(H / step), ceil(W / step)).
fn cell_sums(x: &Tensor, step: i64) -> Tensor {
    x.avg_pool2d([step, step], [step, step], [0, 0], true, false, Some(1))
}

/// [`gaussian_sum`] of one-channel maps (N, 1, H, W), as channels of one (N, C, H, W), on a
/// grid `step` times coarser: each cell's sum, the Gaussian at `sigma / step` there, back
/// bilinearly. A point moves at most half a cell, which a Gaussian of `2 step` pixels or more
/// barely feels; the coarse grid is `step^2` times smaller. The maps are joined as cells, as
/// a full-resolution concatenation costs about as much as the rest.
fn gaussian_sum_coarse(maps: &[&Tensor], sigma: f64, step: i64) -> Tensor {
    if step <= 1 {
        return gaussian_sum(&Tensor::cat(maps, 1), sigma);
    }
    let (_, _, h, w) = maps[0].size4().expect("(N, 1, H, W)");
    let cells: Vec<Tensor> = maps.iter().map(|x| cell_sums(x, step)).collect();
    let blurred = gaussian_sum(&Tensor::cat(&cells, 1), sigma / step as f64);
    let (_, _, ch, cw) = blurred.size4().expect("(N, C, h, w)");
    blurred
        .upsample_bilinear2d([ch * step, cw * step], false, None, None)
        .narrow(2, 0, h)
        .narrow(3, 0, w)
}

/// Full-resolution correction of upsampled depth `dense` (N, 1, H, W) by the measured points of
/// `sparse` (same shape, 0 = none): with `m` the points' mask, `r = m (sparse - dense)` their
/// residuals and `G` a Gaussian of `sigma` pixels with centre 1, the result is
/// `dense + G*r / (G*m + prior)`, a kernel-weighted mean of the nearby residuals shrunk towards 0
/// where few points are near (a lone point's own pixel gets `r / (1 + prior)`; beyond 3 sigma of
/// every point nothing changes). The network ran at a few times fewer pixels; this puts back the
/// detail it could not place between the points. The Gaussians run on a grid `sigma / 3` pixels
/// coarse (exact below sigma 6): at 640x480 the full-resolution convolution took longer than
/// the network.
pub fn refine_residuals(dense: &Tensor, sparse: &Tensor, sigma: f64, prior: f64) -> Tensor {
    let dense = dense.to_kind(Kind::Float);
    // A NaN or infinite point would spread over its whole neighbourhood: it counts as none.
    let sparse = sparse.to_kind(Kind::Float).nan_to_num(0.0, 0.0, 0.0);
    let m = sparse.gt(0.0).to_kind(Kind::Float);
    let r = (&sparse - &dense) * &m;
    // Residuals and mask in one two-channel pass, on a grid a third of sigma coarse.
    let sums = gaussian_sum_coarse(&[&r, &m], sigma, (sigma / 3.0).floor() as i64);
    let (num, den) = (sums.narrow(1, 0, 1), sums.narrow(1, 1, 1));
    // |correction| <= the largest nearby residual; the floor at 0 is only a guard.
    (&dense + num / (den + prior)).clamp_min(0.0)
}

/// `dense` with the measured depths of `sparse` (same size) written back where they were measured.
pub fn keep_measured(dense: &mut DepthMap, sparse: &DepthMap) {
    for (d, s) in dense.data_mut().iter_mut().zip(sparse.data()) {
        if s.is_finite() && *s > 0.0 {
            *d = *s;
        }
    }
}

/// Checks a frame before it is resampled.
pub(crate) fn check_frame(rgb: &Rgb, sparse: &DepthMap) -> Result<()> {
    sparse
        .check_size(rgb.width(), rgb.height(), "sparse depth")
        .map_err(Error::Core)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> TrainingCamera {
        TrainingCamera {
            focal_px: 103.772,
            height: 96,
            width: 128,
        }
    }

    #[test]
    fn rules_parse_and_sizes_follow_the_focal_length() {
        assert_eq!("auto".parse::<ScaleRule>().unwrap(), ScaleRule::Auto);
        assert_eq!("native".parse::<ScaleRule>().unwrap(), ScaleRule::Native);
        assert_eq!(
            "0.25".parse::<ScaleRule>().unwrap(),
            ScaleRule::Factor(0.25)
        );
        for bad in ["", "big", "0", "-1", "NaN", "11"] {
            assert!(bad.parse::<ScaleRule>().is_err(), "{bad}");
        }
        let c = camera();
        // NYU's Kinect at 640x480: f = 518.86 -> s = 0.2 -> the training size.
        let nyu = Intrinsics {
            fx: 518.86,
            fy: 518.86,
            cx: 319.5,
            cy: 239.5,
        };
        assert_eq!(
            network_size(ScaleRule::Auto, Some(&c), Size::new(480, 640), Some(&nyu)),
            Size::new(96, 128)
        );
        // Without intrinsics the training field of view: the same here.
        assert_eq!(
            network_size(ScaleRule::Auto, Some(&c), Size::new(480, 640), None),
            Size::new(96, 128)
        );
        // A longer lens (twice the focal length) shows things twice as large: half the pixels.
        let tele = Intrinsics { fx: 1037.72, ..nyu };
        assert_eq!(
            network_size(ScaleRule::Auto, Some(&c), Size::new(480, 640), Some(&tele)),
            Size::new(48, 64)
        );
        // The training size itself, or within 10%, runs natively.
        assert_eq!(
            network_size(ScaleRule::Auto, Some(&c), Size::new(96, 128), None),
            Size::new(96, 128)
        );
        assert_eq!(
            network_size(ScaleRule::Auto, Some(&c), Size::new(100, 136), None),
            Size::new(100, 136)
        );
        assert_eq!(
            network_size(ScaleRule::Native, Some(&c), Size::new(480, 640), None),
            Size::new(480, 640)
        );
        assert_eq!(
            network_size(ScaleRule::Auto, None, Size::new(480, 640), None),
            Size::new(480, 640)
        );
        assert_eq!(
            network_size(ScaleRule::Factor(0.5), None, Size::new(375, 1242), None),
            Size::new(188, 621)
        );
    }

    #[test]
    fn sparse_points_move_to_their_pixel_and_the_nearest_wins() {
        let mut s = DepthMap::zeros(8, 4);
        s.set(0, 0, 3.0);
        s.set(1, 1, 2.0); // the same 2x2 block as (0, 0): nearer, kept
        s.set(7, 3, 5.0);
        s.set(5, 0, f32::NAN);
        let low = resample_sparse(&s, 2, 4);
        assert_eq!((low.width(), low.height()), (4, 2));
        assert_eq!(low.get(0, 0), 2.0);
        assert_eq!(low.get(3, 1), 5.0);
        assert_eq!(low.count_valid(), 2);
        // Growing: a point lands on the pixel covering its centre.
        let up = resample_sparse(&low, 4, 8);
        assert_eq!(
            (up.get(1, 1), up.get(7, 3), up.count_valid()),
            (2.0, 5.0, 2)
        );
    }

    #[test]
    fn area_resampling_averages_blocks() {
        let t = Tensor::from_slice(&[1.0f32, 3.0, 5.0, 7.0, 1.0, 3.0, 5.0, 7.0]).view([1, 1, 2, 4]);
        let low = resample_images(&t, 1, 2);
        assert_eq!(
            Vec::<f32>::try_from(low.view([-1])).unwrap(),
            vec![2.0, 6.0]
        );
    }

    #[test]
    fn the_guided_filter_puts_a_depth_step_on_the_image_edge() {
        // Full resolution 16 wide: the image steps from dark to bright between columns 6 and 7,
        // which is not on the 4-pixel grid of the low-resolution depth (4 wide).
        let (h, w) = (8i64, 16i64);
        let cols: Vec<f32> = (0..w).map(|x| if x < 7 { 0.1 } else { 0.9 }).collect();
        let plane: Vec<f32> = (0..h).flat_map(|_| cols.clone()).collect();
        let full = Tensor::from_slice(&plane)
            .view([1, 1, h, w])
            .repeat([1, 3, 1, 1]);
        let low_rgb = resample_images(&full, 2, 4);
        // The depth a network would give at low resolution: near (2 m) left of the edge, far
        // (4 m) right, the block that straddles it in between.
        let low_depth =
            Tensor::from_slice(&[2.0f32, 2.0, 2.5, 4.0, 2.0, 2.0, 2.5, 4.0]).view([1, 1, 2, 4]);
        let guided = guided_upsample(&low_depth, &low_rgb, &full, 1, 1e-4);
        let bilinear = low_depth.upsample_bilinear2d([h, w], false, None, None);
        let row = |t: &Tensor| Vec::<f32>::try_from(t.get(0).get(0).get(4)).unwrap();
        let (g, b) = (row(&guided), row(&bilinear));
        // The guided result keeps the near side at 2 m up to the image edge and jumps there;
        // bilinear bleeds the far depth into the near side and ramps across the edge (by
        // hand: columns 6 and 7 sample the low-resolution row at 1.125 and 1.375, 2.0625 and
        // 2.1875 m).
        assert!(
            g[..7].iter().all(|v| (v - 2.0).abs() < 0.01),
            "guided {g:?}"
        );
        let jump = g[7] - g[6];
        assert!(jump > 0.5, "guided {g:?}");
        assert!(
            (b[6] - 2.0625).abs() < 1e-5 && (b[7] - 2.1875).abs() < 1e-5,
            "bilinear {b:?}"
        );
        assert!(jump > 4.0 * (b[7] - b[6]), "guided {g:?} bilinear {b:?}");
        assert!(g.iter().all(|v| (2.0..=4.0).contains(v)), "{g:?}");
    }

    #[test]
    fn refinement_spreads_each_residual_by_the_kernel_and_prior() {
        // A flat 2 m map, 9x21, one point of 3 m at (row 4, column 10): the correction at
        // distance d along the row is g / (g + prior) with g = exp(-d^2 / (2 sigma^2)).
        let (h, w, sigma, prior) = (9i64, 21i64, 2.0, 0.3);
        let dense = Tensor::full([1, 1, h, w], 2.0, (Kind::Float, tch::Device::Cpu));
        let sparse = Tensor::zeros([1, 1, h, w], (Kind::Float, tch::Device::Cpu));
        let _ = sparse.get(0).get(0).get(4).get(10).fill_(3.0);
        let out = refine_residuals(&dense, &sparse, sigma, prior);
        for d in [0i64, 1, 3, 6] {
            let g = (-((d * d) as f64) / (2.0 * sigma * sigma)).exp();
            let want = 2.0 + g / (g + prior);
            let got = out.double_value(&[0, 0, 4, 10 + d]);
            assert!((got - want).abs() < 1e-5, "d {d}: {got} vs {want}");
            let mirror = out.double_value(&[0, 0, 4, 10 - d]);
            assert!((mirror - got).abs() < 1e-6, "d {d}: {mirror} vs {got}");
        }
        // Past 3 sigma (the kernel's cut) nothing changes.
        assert_eq!(out.double_value(&[0, 0, 4, 17]), 2.0);
        // Residuals of zero (points that agree with the map) change nothing anywhere.
        let agree = sparse.gt(0.0).to_kind(Kind::Float) * 2.0;
        let same = refine_residuals(&dense, &agree, sigma, prior);
        assert_eq!((same - &dense).abs().max().double_value(&[]), 0.0);
        // Two points of opposite residuals: the mean halfway between them is 0 by symmetry, and
        // near each its own residual wins.
        // A NaN or infinite point is no point.
        let bad = sparse.copy();
        let _ = bad.get(0).get(0).get(2).get(3).fill_(f64::NAN);
        let _ = bad.get(0).get(0).get(6).get(3).fill_(f64::INFINITY);
        let refined = refine_residuals(&dense, &bad, sigma, prior);
        assert!(refined.equal(&out), "non-finite points changed the map");
        let _ = sparse.get(0).get(0).get(4).get(14).fill_(1.0);
        let two = refine_residuals(&dense, &sparse, sigma, prior);
        assert!((two.double_value(&[0, 0, 4, 12]) - 2.0).abs() < 1e-6);
        assert!(two.double_value(&[0, 0, 4, 10]) > 2.5 && two.double_value(&[0, 0, 4, 14]) < 1.5);
    }

    #[test]
    fn the_coarse_gaussian_follows_the_exact_one() {
        // 150 points with residuals in [-1, 1] on a 120x160 frame, sigma 9 (a 4.5x resampling):
        // the correction num / (den + 1) from the coarse grid (step 3) against the one from the
        // full-resolution convolution, everywhere. Neighbouring residuals here are unrelated,
        // the hardest case for a grid that moves each point up to 1.5 pixels.
        let (h, w) = (120usize, 160usize);
        let mut rng = depthfuse_core::rng::Rng::new(5);
        let (mut r, mut m) = (vec![0f32; h * w], vec![0f32; h * w]);
        for _ in 0..150 {
            let i = rng.below(h * w);
            (r[i], m[i]) = (rng.range(-1.0, 1.0) as f32, 1.0);
        }
        let shape = [1, 1, h as i64, w as i64];
        let (r, m) = (
            Tensor::from_slice(&r).view(shape),
            Tensor::from_slice(&m).view(shape),
        );
        let x = Tensor::cat(&[&r, &m], 1);
        let correction = |sums: Tensor| sums.narrow(1, 0, 1) / (sums.narrow(1, 1, 1) + 1.0);
        let exact = correction(gaussian_sum(&x, 9.0));
        let coarse = correction(gaussian_sum_coarse(&[&r, &m], 9.0, 3));
        assert_eq!(coarse.size(), exact.size());
        let diff = (&coarse - &exact).abs();
        let (worst, mean) = (
            diff.max().double_value(&[]),
            diff.mean(Kind::Float).double_value(&[]),
        );
        let scale = exact.abs().mean(Kind::Float).double_value(&[]);
        assert!(
            worst < 0.1 && mean < 0.12 * scale,
            "worst {worst}, mean {mean} of {scale}"
        );
        // A grid of step 1 is the exact Gaussian; sizes that are not a multiple of the step
        // keep their size.
        assert!(gaussian_sum_coarse(&[&r, &m], 9.0, 1).equal(&gaussian_sum(&x, 9.0)));
        let odd = Tensor::ones([1, 1, 7, 10], (Kind::Float, tch::Device::Cpu));
        assert_eq!(
            gaussian_sum_coarse(&[&odd, &odd], 6.0, 2).size(),
            vec![1, 2, 7, 10]
        );
        // The cells at the cut edge hold the sums of what is inside the frame.
        let sums = cell_sums(&odd, 3);
        assert_eq!(sums.size(), vec![1, 1, 3, 4]);
        assert_eq!(
            Vec::<f32>::try_from(sums.flatten(0, -1)).unwrap(),
            vec![9.0, 9.0, 9.0, 3.0, 9.0, 9.0, 9.0, 3.0, 3.0, 3.0, 3.0, 1.0]
        );
    }

    #[test]
    fn the_gaussian_is_the_direct_sum_over_its_window() {
        // Two channels of a 9x13 map against the sum over every pixel within 3 sigma on each
        // axis, computed pixel by pixel: zero outside the frame, the centre tap 1.
        let (c, h, w, sigma) = (2usize, 9usize, 13usize, 1.3f64);
        let mut rng = depthfuse_core::rng::Rng::new(11);
        let x: Vec<f32> = (0..c * h * w)
            .map(|_| rng.range(-1.0, 1.0) as f32)
            .collect();
        let got = gaussian_sum(
            &Tensor::from_slice(&x).view([1, c as i64, h as i64, w as i64]),
            sigma,
        );
        let got = Vec::<f32>::try_from(got.flatten(0, -1)).unwrap();
        let r = (3.0 * sigma).ceil() as i64;
        let g = |d: i64| (-((d * d) as f64) / (2.0 * sigma * sigma)).exp();
        for k in 0..c {
            for i in 0..h as i64 {
                for j in 0..w as i64 {
                    let mut want = 0.0;
                    for y in (i - r).max(0)..=(i + r).min(h as i64 - 1) {
                        for z in (j - r).max(0)..=(j + r).min(w as i64 - 1) {
                            let v = x[k * h * w + y as usize * w + z as usize] as f64;
                            want += g(i - y) * g(j - z) * v;
                        }
                    }
                    let at = k * h * w + i as usize * w + j as usize;
                    assert!(
                        (got[at] as f64 - want).abs() < 1e-5,
                        "channel {k} ({i}, {j}): {} against {want}",
                        got[at]
                    );
                }
            }
        }
    }

    #[test]
    fn measured_depths_are_kept() {
        let mut dense = DepthMap::new(2, 1, vec![1.0, 1.0]).unwrap();
        let sparse = DepthMap::new(2, 1, vec![0.0, 3.5]).unwrap();
        keep_measured(&mut dense, &sparse);
        assert_eq!(dense.data(), vec![1.0, 3.5]);
    }
}
