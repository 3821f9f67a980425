//! The geometry of a transform as one affine map (resize, rotation, crop, flip), the warps of rgb
//! and dense depth through it, the forward splat of sparse depth, and the colour jitter.

use super::{ColorOp, CropAnchor, TransformConfig, TransformParams};
use crate::image::{DepthMap, Rgb};

/// The combined geometry: target pixel (u, v) <-> source pixel coordinates (x, y), pixel centres
/// at integers.
#[derive(Debug)]
pub(super) struct Affine {
    /// Total resize factor (base x random scale).
    pub(super) s: f64,
    /// Crop offset in the resized image.
    pub(super) x0: f64,
    pub(super) y0: f64,
    /// Rotation centre in the resized image, cos and sin of the angle.
    pub(super) c: (f64, f64),
    pub(super) cos: f64,
    pub(super) sin: f64,
    pub(super) flip: bool,
    pub(super) width: usize,
    /// Inverse map: x = o.0 + du.0 u + dv.0 v, likewise y.
    pub(super) o: (f64, f64),
    pub(super) du: (f64, f64),
    pub(super) dv: (f64, f64),
}

impl Affine {
    pub(super) fn new(cfg: &TransformConfig, w0: usize, h0: usize, p: &TransformParams) -> Self {
        let (w, h) = (cfg.width as f64, cfg.height as f64);
        let (w0, h0) = (w0 as f64, h0 as f64);
        let base = cfg
            .base_scale
            .map(f64::from)
            .unwrap_or_else(|| (h / h0).max(w / w0));
        let s = base * p.scale as f64;
        let (ws, hs) = (w0 * s, h0 * s);
        let x0 = ((ws - w) / 2.0).round();
        let y0 = match cfg.anchor {
            CropAnchor::Center => ((hs - h) / 2.0).round(),
            CropAnchor::Bottom => (hs - h).round(),
        };
        let (sin, cos) = (p.angle_deg as f64).to_radians().sin_cos();
        let mut a = Affine {
            s,
            x0,
            y0,
            c: (ws / 2.0 - 0.5, hs / 2.0 - 0.5),
            cos,
            sin,
            flip: p.flip,
            width: cfg.width,
            o: (0.0, 0.0),
            du: (0.0, 0.0),
            dv: (0.0, 0.0),
        };
        let o = a.inverse(0.0, 0.0);
        let (pu, pv) = (a.inverse(1.0, 0.0), a.inverse(0.0, 1.0));
        a.o = o;
        a.du = (pu.0 - o.0, pu.1 - o.1);
        a.dv = (pv.0 - o.0, pv.1 - o.1);
        a
    }

    /// Target (u, v) -> source (x, y): unflip, uncrop, unrotate, unscale.
    pub(super) fn inverse(&self, u: f64, v: f64) -> (f64, f64) {
        let u = if self.flip {
            self.width as f64 - 1.0 - u
        } else {
            u
        };
        let (dx, dy) = (u + self.x0 - self.c.0, v + self.y0 - self.c.1);
        let xs = self.c.0 + self.cos * dx + self.sin * dy;
        let ys = self.c.1 - self.sin * dx + self.cos * dy;
        ((xs + 0.5) / self.s - 0.5, (ys + 0.5) / self.s - 0.5)
    }

    /// Source (x, y) -> target (u, v): scale, rotate, crop, flip.
    pub(super) fn forward(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (
            (x + 0.5) * self.s - 0.5 - self.c.0,
            (y + 0.5) * self.s - 0.5 - self.c.1,
        );
        let u = self.c.0 + self.cos * dx - self.sin * dy - self.x0;
        let v = self.c.1 + self.sin * dx + self.cos * dy - self.y0;
        (
            if self.flip {
                self.width as f64 - 1.0 - u
            } else {
                u
            },
            v,
        )
    }
}

pub(super) fn warp_rgb(src: &Rgb, m: &Affine, w: usize, h: usize) -> Rgb {
    let (w0, h0) = (src.width(), src.height());
    let n0 = w0 * h0;
    let (wf, hf) = (w0 as f32, h0 as f32);
    let mut out = Rgb::zeros(w, h);
    let n = w * h;
    let (r, rest) = out.data_mut().split_at_mut(n);
    let (g, b) = rest.split_at_mut(n);
    let (sr, sg, sb) = (
        &src.data()[..n0],
        &src.data()[n0..2 * n0],
        &src.data()[2 * n0..],
    );
    for v in 0..h {
        let rx = m.o.0 + m.dv.0 * v as f64;
        let ry = m.o.1 + m.dv.1 * v as f64;
        for u in 0..w {
            let x = (rx + m.du.0 * u as f64) as f32;
            let y = (ry + m.du.1 * u as f64) as f32;
            // Inside iff the nearest source pixel exists (same rule as the depth).
            if !(x >= -0.5 && x < wf - 0.5 && y >= -0.5 && y < hf - 0.5) {
                continue;
            }
            let xc = x.clamp(0.0, wf - 1.0);
            let yc = y.clamp(0.0, hf - 1.0);
            let (xi, yi) = (xc as usize, yc as usize);
            let (fx, fy) = (xc - xi as f32, yc - yi as f32);
            let x1 = (xi + 1).min(w0 - 1);
            let y1 = (yi + 1).min(h0 - 1);
            let (i00, i01, i10, i11) = (yi * w0 + xi, yi * w0 + x1, y1 * w0 + xi, y1 * w0 + x1);
            let (w00, w01, w10, w11) = (
                (1.0 - fx) * (1.0 - fy),
                fx * (1.0 - fy),
                (1.0 - fx) * fy,
                fx * fy,
            );
            let o = v * w + u;
            r[o] = sr[i00] * w00 + sr[i01] * w01 + sr[i10] * w10 + sr[i11] * w11;
            g[o] = sg[i00] * w00 + sg[i01] * w01 + sg[i10] * w10 + sg[i11] * w11;
            b[o] = sb[i00] * w00 + sb[i01] * w01 + sb[i10] * w10 + sb[i11] * w11;
        }
    }
    out
}

pub(super) fn warp_depth(src: &DepthMap, m: &Affine, w: usize, h: usize, inv_s: f32) -> DepthMap {
    let (w0, h0) = (src.width() as f64, src.height() as f64);
    let mut out = DepthMap::zeros(w, h);
    for v in 0..h {
        let rx = m.o.0 + m.dv.0 * v as f64 + 0.5;
        let ry = m.o.1 + m.dv.1 * v as f64 + 0.5;
        let row = &mut out.data_mut()[v * w..(v + 1) * w];
        for (u, d) in row.iter_mut().enumerate() {
            let x = (rx + m.du.0 * u as f64).floor();
            let y = (ry + m.du.1 * u as f64).floor();
            if x >= 0.0 && x < w0 && y >= 0.0 && y < h0 {
                *d = src.data()[y as usize * src.width() + x as usize] * inv_s;
            }
        }
    }
    out
}

pub(super) fn splat_sparse(src: &DepthMap, m: &Affine, w: usize, h: usize, inv_s: f32) -> DepthMap {
    // The forward map is affine too: u = fo.0 + fx.0 x + fy.0 y, likewise v.
    let fo = m.forward(0.0, 0.0);
    let (px, py) = (m.forward(1.0, 0.0), m.forward(0.0, 1.0));
    let (fx, fy) = ((px.0 - fo.0, px.1 - fo.1), (py.0 - fo.0, py.1 - fo.1));
    let mut out = DepthMap::zeros(w, h);
    for (y, row) in src.data().chunks_exact(src.width()).enumerate() {
        let (ru, rv) = (fo.0 + fy.0 * y as f64 + 0.5, fo.1 + fy.1 * y as f64 + 0.5);
        for (x, &d) in row.iter().enumerate() {
            if d <= 0.0 {
                continue;
            }
            let u = (ru + fx.0 * x as f64).floor();
            let v = (rv + fx.1 * x as f64).floor();
            if u >= 0.0 && u < w as f64 && v >= 0.0 && v < h as f64 {
                let t = &mut out.data_mut()[v as usize * w + u as usize];
                let d = d * inv_s;
                if *t == 0.0 || d < *t {
                    *t = d;
                }
            }
        }
    }
    out
}

/// Rec. 601 luma, as torchvision's grayscale.
fn grey(r: f32, g: f32, b: f32) -> f32 {
    0.299 * r + 0.587 * g + 0.114 * b
}

pub(super) fn jitter(img: &mut Rgb, op: ColorOp, f: f32) {
    let n = img.width() * img.height();
    let (r, rest) = img.data_mut().split_at_mut(n);
    let (g, b) = rest.split_at_mut(n);
    match op {
        ColorOp::Brightness => img
            .data_mut()
            .iter_mut()
            .for_each(|v| *v = (*v * f).clamp(0.0, 1.0)),
        ColorOp::Contrast => {
            let mean =
                (0..n).map(|i| grey(r[i], g[i], b[i]) as f64).sum::<f64>() as f32 / n.max(1) as f32;
            img.data_mut()
                .iter_mut()
                .for_each(|v| *v = ((*v - mean) * f + mean).clamp(0.0, 1.0));
        }
        ColorOp::Saturation => {
            for i in 0..n {
                let y = grey(r[i], g[i], b[i]);
                r[i] = ((r[i] - y) * f + y).clamp(0.0, 1.0);
                g[i] = ((g[i] - y) * f + y).clamp(0.0, 1.0);
                b[i] = ((b[i] - y) * f + y).clamp(0.0, 1.0);
            }
        }
    }
}
