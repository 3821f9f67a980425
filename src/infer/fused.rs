//! The full-resolution steps of scale-aware inference on the CPU in one pass per frame.
//!
//! [`scale::guided_upsample`], [`scale::refine_residuals`] and [`scale::keep_measured`] as
//! tensor operations make about a dozen passes over the full-resolution frame (luma, two
//! bilinear upsamplings, products, the residuals' cell sums, their upsampling, clamps, the copy
//! back to a depth map). Here the guided filter's coefficients are box means by summed-area
//! tables at the network's size, the residuals' Gaussian stays a tensor product on a coarse
//! grid, and the rest is one loop over the frame's pixels that writes the depth map directly;
//! the residuals, which exist only at the measured points, are summed into their cells point
//! by point. The result is the tensor path's to float rounding (tests hold them together); the
//! GPU keeps the tensor path.

use crate::error::Result;
use crate::infer::scale;
use depthfuse_core::{DepthMap, Rgb};
use tch::{Kind, Tensor};

/// Where each output index samples a bilinear grid (PyTorch's `align_corners=False`): the two
/// source indices and the weight of the second.
#[derive(Clone, Copy)]
struct Tap {
    i0: usize,
    i1: usize,
    w1: f32,
}

/// The taps of a bilinear resampling from `n_in` to `n_out` samples, as
/// `upsample_bilinear2d(align_corners=False)` computes them (scale `n_in / n_out` in f32,
/// source coordinates below 0 clamped to 0).
fn taps(n_in: usize, n_out: usize) -> Vec<Tap> {
    let scale = n_in as f32 / n_out as f32;
    (0..n_out)
        .map(|o| {
            let src = (scale * (o as f32 + 0.5) - 0.5).max(0.0);
            let i0 = (src as usize).min(n_in - 1);
            let i1 = (i0 + 1).min(n_in - 1);
            Tap {
                i0,
                i1,
                w1: src - i0 as f32,
            }
        })
        .collect()
}

/// Bilinear value of `grid` (row-major, `width` wide) at row taps `ty` and column taps `tx`.
#[inline]
fn sample(grid: &[f32], width: usize, ty: Tap, tx: Tap) -> f32 {
    let row = |y: usize| {
        let r = &grid[y * width..];
        r[tx.i0] * (1.0 - tx.w1) + r[tx.i1] * tx.w1
    };
    row(ty.i0) * (1.0 - ty.w1) + row(ty.i1) * ty.w1
}

/// `grid`'s rows `ty.i0` and `ty.i1` (each `width` long) blended by `ty.w1` into `row`.
fn between_rows(grid: &[f32], width: usize, ty: Tap, row: &mut [f32]) {
    let (r0, r1) = (
        &grid[ty.i0 * width..(ty.i0 + 1) * width],
        &grid[ty.i1 * width..(ty.i1 + 1) * width],
    );
    for ((v, p), q) in row.iter_mut().zip(r0).zip(r1) {
        *v = p * (1.0 - ty.w1) + q * ty.w1;
    }
}

/// `row` at tap `t`.
#[inline]
fn along(row: &[f32], t: Tap) -> f32 {
    row[t.i0] * (1.0 - t.w1) + row[t.i1] * t.w1
}

/// A (1, H, W) or (H, W) float tensor as a row-major vector.
fn to_vec(t: &Tensor) -> Result<Vec<f32>> {
    Ok(Vec::<f32>::try_from(
        t.to_kind(Kind::Float).contiguous().view([-1]),
    )?)
}

/// The image's luma at pixel `i` (as `scale::luma`: 0.299 R + 0.587 G + 0.114 B).
#[inline]
fn luma(rgb: &[f32], plane: usize, i: usize) -> f32 {
    rgb[i] * 0.299 + rgb[plane + i] * 0.587 + rgb[2 * plane + i] * 0.114
}

/// Mean over the (2r + 1)^2 box around each pixel of `x` (`h` x `w`, row-major), borders
/// averaging what is inside: `scale::box_mean` (an average pool that does not count its
/// padding) by a summed-area table, four reads a pixel at any radius. libtorch's pool reads the
/// whole box: its six calls took a twentieth of a batch `complete`'s time at 128x96.
fn box_mean(x: &[f64], h: usize, w: usize, r: usize) -> Vec<f64> {
    let stride = w + 1;
    let mut sat = vec![0f64; (h + 1) * stride];
    for y in 0..h {
        let mut row = 0.0;
        for i in 0..w {
            row += x[y * w + i];
            sat[(y + 1) * stride + i + 1] = sat[y * stride + i + 1] + row;
        }
    }
    let mut out = vec![0f64; h * w];
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
        for i in 0..w {
            let (x0, x1) = (i.saturating_sub(r), (i + r + 1).min(w));
            let sum = sat[y1 * stride + x1] - sat[y0 * stride + x1] - sat[y1 * stride + x0]
                + sat[y0 * stride + x0];
            out[y * w + i] = sum / ((y1 - y0) * (x1 - x0)) as f64;
        }
    }
    out
}

/// [`scale::guided_coefficients`] on row-major maps: the depth `low` (`h` x `w`) and the image
/// `rgb_low` (3 planes of `h` x `w`) at the network's size, in f64 (the tensor path's f32
/// differs by its rounding).
fn guided_coefficients(
    low: &[f32],
    rgb_low: &[f32],
    h: usize,
    w: usize,
    radius: usize,
    eps: f64,
) -> (Vec<f32>, Vec<f32>) {
    let plane = h * w;
    let guide: Vec<f64> = (0..plane)
        .map(|i| f64::from(luma(rgb_low, plane, i)))
        .collect();
    let p: Vec<f64> = low.iter().map(|&v| f64::from(v)).collect();
    let ip: Vec<f64> = guide.iter().zip(&p).map(|(i, p)| i * p).collect();
    let ii: Vec<f64> = guide.iter().map(|i| i * i).collect();
    let mean = |x: &[f64]| box_mean(x, h, w, radius);
    let (mean_i, mean_p, mean_ip, mean_ii) = (mean(&guide), mean(&p), mean(&ip), mean(&ii));
    let mut a = vec![0f64; plane];
    let mut b = vec![0f64; plane];
    for i in 0..plane {
        let cov = mean_ip[i] - mean_i[i] * mean_p[i];
        let var = mean_ii[i] - mean_i[i] * mean_i[i];
        a[i] = cov / (var + eps);
        b[i] = mean_p[i] - a[i] * mean_i[i];
    }
    let to_f32 = |v: Vec<f64>| v.into_iter().map(|x| x as f32).collect::<Vec<f32>>();
    (
        to_f32(box_mean(&a, h, w, radius)),
        to_f32(box_mean(&b, h, w, radius)),
    )
}

/// One frame's depth at full resolution from the network's `depth_low` (1, h, w) and the image
/// at that size `rgb_low` (3, h, w): the guided filter ([`scale::guided_upsample`], radius
/// `radius`, `eps`), then the refinement around the points of `sparse` ([`scale::refine_residuals`],
/// `sigma` pixels, `prior`), then the measured depths kept ([`scale::keep_measured`]).
///
/// # Errors
/// A tensor that cannot be read back.
#[allow(clippy::too_many_arguments)]
pub fn upsample_refine(
    depth_low: &Tensor,
    rgb_low: &Tensor,
    rgb: &Rgb,
    sparse: &DepthMap,
    radius: i64,
    eps: f64,
    sigma: f64,
    prior: f64,
) -> Result<DepthMap> {
    let (h, w) = (rgb.height(), rgb.width());
    let (_, lh, lw) = depth_low.size3().expect("(1, h, w)");
    let (lh, lw) = (lh as usize, lw as usize);
    // The guided filter's coefficients at low resolution, as the tensor path has them.
    let low = to_vec(depth_low)?;
    let (a, b) = guided_coefficients(&low, &to_vec(rgb_low)?, lh, lw, radius as usize, eps);
    let lo = low.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = low.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let (ay, ax) = (taps(lh, h), taps(lw, w));
    let image = rgb.data();
    let plane = h * w;
    let clamp = |q: f32| {
        // NaN-propagating like `clamp_tensor`.
        if q < lo {
            lo
        } else if q > hi {
            hi
        } else {
            q
        }
    };
    let guided_at = |y: usize, x: usize| {
        let i = y * w + x;
        clamp(sample(&a, lw, ay[y], ax[x]) * luma(image, plane, i) + sample(&b, lw, ay[y], ax[x]))
    };
    // Residuals and the points' mask summed over `step` x `step` cells (the cells at the
    // right and bottom edges cut by the frame), from the points alone.
    let step = ((sigma / 3.0).floor() as usize).max(1);
    let (ch, cw) = (h.div_ceil(step), w.div_ceil(step));
    let mut cells = vec![0f32; 2 * ch * cw];
    let points = sparse.data();
    for (i, &s) in points.iter().enumerate() {
        if s.is_finite() && s > 0.0 {
            let (y, x) = (i / w, i % w);
            let c = (y / step) * cw + x / step;
            cells[c] += s - guided_at(y, x);
            cells[ch * cw + c] += 1.0;
        }
    }
    let blurred_sigma = if step > 1 { sigma / step as f64 } else { sigma };
    let blurred = scale::gaussian_sum(
        &Tensor::from_slice(&cells).view([1, 2, ch as i64, cw as i64]),
        blurred_sigma,
    );
    let blurred = to_vec(&blurred)?;
    let (num, den) = blurred.split_at(ch * cw);
    // The coarse grid comes back bilinearly from (ch, cw) to (ch step, cw step), cut to the frame.
    let (gy, gx) = (taps(ch, ch * step), taps(cw, cw * step));
    let prior = prior as f32;
    let mut out = vec![0f32; plane];
    // Row by row: the grids interpolated between their rows once, then along the row per pixel.
    // On one thread: split over two, the pass took longer (libtorch's threads still spin after
    // the network and take the second core).
    let (mut row_a, mut row_b) = (vec![0f32; lw], vec![0f32; lw]);
    let (mut row_n, mut row_d) = (vec![0f32; cw], vec![0f32; cw]);
    for (y, out_row) in out.chunks_exact_mut(w).enumerate() {
        between_rows(&a, lw, ay[y], &mut row_a);
        between_rows(&b, lw, ay[y], &mut row_b);
        between_rows(num, cw, gy[y], &mut row_n);
        between_rows(den, cw, gy[y], &mut row_d);
        for (x, d) in out_row.iter_mut().enumerate() {
            let i = y * w + x;
            let s = points[i];
            *d = if s.is_finite() && s > 0.0 {
                s
            } else {
                let (t, g) = (ax[x], gx[x]);
                let q = clamp(along(&row_a, t) * luma(image, plane, i) + along(&row_b, t));
                (q + along(&row_n, g) / (along(&row_d, g) + prior)).max(0.0)
            };
        }
    }
    Ok(DepthMap::new(w, h, out)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::{depth_tensor, rgb_tensor, tensor_to_depth};
    use depthfuse_core::synth::{SceneKind, SynthConfig, try_render};

    /// The tensor path of `Completer::complete` for one frame.
    fn tensor_path(
        low: &Tensor,
        rgb_low: &Tensor,
        rgb: &Rgb,
        sparse: &DepthMap,
        sigma: f64,
    ) -> DepthMap {
        let up = scale::guided_upsample(
            &low.unsqueeze(0),
            &rgb_low.unsqueeze(0),
            &rgb_tensor(rgb).unsqueeze(0),
            scale::GUIDE_RADIUS,
            scale::GUIDE_EPS,
        );
        let refined = scale::refine_residuals(
            &up,
            &depth_tensor(sparse).unsqueeze(0),
            sigma,
            scale::REFINE_PRIOR,
        );
        let mut d = tensor_to_depth(&refined.get(0)).unwrap();
        scale::keep_measured(&mut d, sparse);
        d
    }

    #[test]
    fn one_pass_equals_the_tensor_path_at_every_pixel() {
        // Odd sizes (cells cut by the frame's edges), a coarse grid of 1 (sigma 2) and of 3 and
        // 5, and points that are NaN, infinite or negative among the good ones.
        for (width, height, sigma) in [(320, 240, 10.0), (319, 241, 2.0), (203, 117, 16.0)] {
            let frame =
                try_render(&SynthConfig::new(SceneKind::Indoor, width, height, 3), 0).unwrap();
            let mut sparse = frame.sparse.clone().unwrap();
            let n = sparse.count_valid();
            assert!(n > 50, "{n} points");
            sparse.set(5, 7, f32::NAN);
            sparse.set(6, 7, f32::INFINITY);
            sparse.set(7, 7, -1.0);
            let (lh, lw) = (height / 4, width / 4);
            // The network's depth: the true depth at low resolution, off by a smooth factor.
            let truth =
                scale::resample_images(&depth_tensor(&frame.depth).unsqueeze(0), lh, lw).get(0);
            let ramp = Tensor::linspace(0.8, 1.2, lw as i64, (Kind::Float, tch::Device::Cpu))
                .view([1, 1, lw as i64]);
            let low = truth * ramp;
            let rgb_low =
                scale::resample_images(&rgb_tensor(&frame.rgb).unsqueeze(0), lh, lw).get(0);
            let want = tensor_path(&low, &rgb_low, &frame.rgb, &sparse, sigma);
            let got = upsample_refine(
                &low,
                &rgb_low,
                &frame.rgb,
                &sparse,
                scale::GUIDE_RADIUS,
                scale::GUIDE_EPS,
                sigma,
                scale::REFINE_PRIOR,
            )
            .unwrap();
            assert_eq!((got.width(), got.height()), (width, height));
            let mut worst = 0f32;
            let mut changed = 0;
            for (i, (g, w)) in got.data().iter().zip(want.data()).enumerate() {
                assert!(g.is_finite() && *g >= 0.0, "pixel {i}: {g}");
                worst = worst.max((g - w).abs());
                changed += usize::from((g - frame.depth.data()[i]).abs() > 1e-3);
            }
            assert!(
                worst < 1e-4,
                "{width}x{height} sigma {sigma}: {worst} m apart"
            );
            // Not a trivial frame: the depth differs from the truth at most pixels.
            assert!(changed > width * height / 2, "{changed}");
            // The measured points are kept exactly (the NaN, infinite and negative ones are
            // not points: the comparison above covers them).
            for (g, s) in got.data().iter().zip(sparse.data()) {
                if s.is_finite() && *s > 0.0 {
                    assert_eq!(g, s);
                }
            }
        }
    }

    #[test]
    fn box_means_and_guided_coefficients_match_libtorch() {
        // Radius 4 on maps smaller than the box in one axis, and on a 96x128 map; the tensor
        // path's avg_pool2d (padding not counted) and coefficients are the reference.
        for (h, w) in [(3usize, 11usize), (9, 9), (96, 128)] {
            let t = |c: i64, seed: i64| {
                tch::manual_seed(seed);
                Tensor::rand([1, c, h as i64, w as i64], (Kind::Float, tch::Device::Cpu))
            };
            let (low, rgb_low) = (t(1, 1) * 8.0 + 0.5, t(3, 2));
            let low_v = to_vec(&low).unwrap();
            let rgb_v = to_vec(&rgb_low).unwrap();
            let k = 2 * scale::GUIDE_RADIUS + 1;
            let pooled = to_vec(&low.avg_pool2d(
                [k, k],
                [1, 1],
                [scale::GUIDE_RADIUS, scale::GUIDE_RADIUS],
                false,
                false,
                None::<i64>,
            ))
            .unwrap();
            let as_f64: Vec<f64> = low_v.iter().map(|&v| f64::from(v)).collect();
            let mean = box_mean(&as_f64, h, w, scale::GUIDE_RADIUS as usize);
            for (i, (m, want)) in mean.iter().zip(&pooled).enumerate() {
                assert!(
                    (*m as f32 - want).abs() < 1e-5,
                    "{h}x{w} at {i}: {m} vs {want}"
                );
            }
            let (a, b) = guided_coefficients(
                &low_v,
                &rgb_v,
                h,
                w,
                scale::GUIDE_RADIUS as usize,
                scale::GUIDE_EPS,
            );
            let (ta, tb) =
                scale::guided_coefficients(&low, &rgb_low, scale::GUIDE_RADIUS, scale::GUIDE_EPS);
            // a multiplies luma in [0, 1], b is in metres.
            for (got, want) in [(a, to_vec(&ta).unwrap()), (b, to_vec(&tb).unwrap())] {
                for (i, (g, w_)) in got.iter().zip(&want).enumerate() {
                    assert!(
                        (g - w_).abs() < 1e-4 * w_.abs().max(1.0),
                        "{h}x{w} at {i}: {g} vs {w_}"
                    );
                }
            }
        }
    }

    #[test]
    fn bilinear_taps_match_libtorch() {
        // Upsampling a ramp with the taps equals upsample_bilinear2d(align_corners=False).
        for (n_in, n_out) in [(4, 10), (96, 480), (160, 480), (7, 7)] {
            let ramp: Vec<f32> = (0..n_in).map(|i| (i * i) as f32).collect();
            let want = Vec::<f32>::try_from(
                Tensor::from_slice(&ramp)
                    .view([1, 1, 1, n_in as i64])
                    .upsample_bilinear2d([1, n_out as i64], false, None, None)
                    .view([-1]),
            )
            .unwrap();
            for (o, t) in taps(n_in, n_out).into_iter().enumerate() {
                let got = ramp[t.i0] * (1.0 - t.w1) + ramp[t.i1] * t.w1;
                assert!(
                    (got - want[o]).abs() <= 1e-5 * want[o].abs().max(1.0),
                    "{n_in}->{n_out} at {o}: {got} vs {}",
                    want[o]
                );
            }
        }
    }
}
