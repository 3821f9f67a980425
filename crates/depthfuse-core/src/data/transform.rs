//! Augmentation and resizing of samples, as in sparse-to-dense (Ma & Karaman) and the paper's
//! training: resize, random scale s ~ U(scale_range) with depth divided by s, rotation
//! ~ U(-rotate_deg, rotate_deg), crop to the network size (centre or bottom), horizontal flip
//! (p = 0.5) and colour jitter, applied identically to rgb, depth and sparse depth.
//!
//! Geometry is one inverse-mapped pass per image (resize, rotation about the centre of the
//! resized image, crop and flip combined into one affine map): bilinear for rgb, nearest for the
//! dense depth. The sparse depth is forward-mapped point by point (each valid point to its nearest
//! target pixel, keeping the nearest depth when two land on one pixel), so shrinking an image does
//! not drop LIDAR points. Target pixels that fall outside the source (rotated corners, a crop larger
//! than the image) get rgb 0 and depth 0 (invalid).
//!
//! Intrinsics follow every resize, crop and flip exactly (after a flip, K describes the mirrored
//! scene, camera x -> -x, which is what the flipped image shows). Rotation is not a pinhole operation
//! for a fixed K; the intrinsics are kept as they are through it (an approximation, as in
//! sparse-to-dense, good for the small angles used).
//!
//! Everything is a pure function of an explicit [`Rng`]: [`TransformConfig::draw`] makes the
//! random choices ([`TransformParams`]), [`TransformConfig::apply_params`] applies them.

use super::Format;
use crate::error::{Error, Result};
use crate::image::{DepthMap, Rgb, Sample, Size};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// Where the crop window sits in the resized image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CropAnchor {
    /// Centred (NYU).
    Center,
    /// Centred horizontally, at the bottom (KITTI: the top rows have no LIDAR).
    Bottom,
}

/// A resize + augmentation pipeline producing samples of exactly `height` x `width`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransformConfig {
    /// Output height.
    pub height: usize,
    /// Output width.
    pub width: usize,
    /// Resize factor applied before the random scale; `None` = the smallest factor whose result
    /// covers height x width.
    pub base_scale: Option<f32>,
    /// Crop position.
    pub anchor: CropAnchor,
    /// Random augmentation on (training) or off (evaluation: resize and crop only).
    pub train: bool,
    /// Range of the random scale s (train only); depth is divided by s.
    pub scale_range: (f32, f32),
    /// Maximum rotation in degrees, drawn in [-rotate_deg, rotate_deg) (train only).
    pub rotate_deg: f32,
    /// Horizontal flip with probability 0.5 (train only).
    pub flip: bool,
    /// Colour jitter: brightness, contrast and saturation factors each in [1 - j, 1 + j], applied
    /// in random order (train only; 0 = off).
    pub jitter: f32,
}

/// The random choices of one application of a [`TransformConfig`].
#[derive(Clone, Debug, PartialEq)]
pub struct TransformParams {
    /// Random scale s (depth is divided by it).
    pub scale: f32,
    /// Rotation in degrees (positive turns the content clockwise on screen, y pointing down).
    pub angle_deg: f32,
    /// Horizontal flip.
    pub flip: bool,
    /// Colour operations in the order applied, each with its factor.
    pub jitter: Vec<(ColorOp, f32)>,
}

/// A colour jitter operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorOp {
    /// Multiply by the factor.
    Brightness,
    /// Blend with the image's mean grey.
    Contrast,
    /// Blend with each pixel's grey.
    Saturation,
}

impl TransformParams {
    /// No augmentation: scale 1, no rotation, flip or jitter.
    pub fn identity() -> Self {
        TransformParams {
            scale: 1.0,
            angle_deg: 0.0,
            flip: false,
            jitter: Vec::new(),
        }
    }
}

/// Output size of the NYU presets.
pub const NYU_CROP: Size = Size::new(228, 304);
/// The usual KITTI crop, as in `val_selection_cropped`.
pub const KITTI_CROP: Size = Size::new(352, 1216);

impl TransformConfig {
    /// sparse-to-dense's NYU pipeline on 480x640 frames. Train: resize to 250/480, rotate
    /// U(-5, 5) deg, scale s ~ U(1, 1.5) (depth / s), centre crop 228x304, flip p = 0.5, colour
    /// jitter 0.4. Val: resize to 240/480, centre crop 228x304.
    pub fn nyu(train: bool) -> Self {
        let Size { height, width } = NYU_CROP;
        let base = if train { 250.0 / 480.0 } else { 240.0 / 480.0 };
        TransformConfig {
            height,
            width,
            base_scale: Some(base),
            anchor: CropAnchor::Center,
            ..Self::augment(train)
        }
    }

    /// KITTI: no resize, bottom crop to `height` x `width` (usually [`KITTI_CROP`]); train adds
    /// the flip and colour jitter (no scale or rotation, as is usual for KITTI).
    pub fn kitti(train: bool, height: usize, width: usize) -> Self {
        TransformConfig {
            height,
            width,
            base_scale: Some(1.0),
            anchor: CropAnchor::Bottom,
            train,
            scale_range: (1.0, 1.0),
            rotate_deg: 0.0,
            flip: train,
            jitter: if train { 0.4 } else { 0.0 },
        }
    }

    /// Any size (folder data): resize by the smallest factor that covers `height` x `width`, crop
    /// at `anchor`; train adds the NYU-style scale U(1, 1.5), rotation U(-5, 5) deg, flip and jitter.
    pub fn fit(height: usize, width: usize, train: bool, anchor: CropAnchor) -> Self {
        TransformConfig {
            height,
            width,
            base_scale: None,
            anchor,
            ..Self::augment(train)
        }
    }

    /// The field's transforms for a dataset format: (train, val; None = frames untouched).
    /// NYU: [`TransformConfig::nyu`]; KITTI: [`TransformConfig::kitti`] at [`KITTI_CROP`]. An
    /// explicit `size` uses a covering resize + crop (bottom-anchored for KITTI, whose top rows
    /// have no LIDAR). Folder data at its own `native` size is augmented in training and
    /// evaluated untouched.
    pub fn for_format(format: Format, size: Option<Size>, native: Size) -> (Self, Option<Self>) {
        match (format, size) {
            (Format::Nyu, None) => (Self::nyu(true), Some(Self::nyu(false))),
            (Format::Kitti, None) => {
                let Size { height, width } = KITTI_CROP;
                (
                    Self::kitti(true, height, width),
                    Some(Self::kitti(false, height, width)),
                )
            }
            (Format::Kitti, Some(s)) => (
                Self::fit(s.height, s.width, true, CropAnchor::Bottom),
                Some(Self::fit(s.height, s.width, false, CropAnchor::Bottom)),
            ),
            (_, Some(s)) => (
                Self::fit(s.height, s.width, true, CropAnchor::Center),
                Some(Self::fit(s.height, s.width, false, CropAnchor::Center)),
            ),
            (Format::Folder, None) => (
                Self::fit(native.height, native.width, true, CropAnchor::Center),
                None,
            ),
        }
    }

    fn augment(train: bool) -> Self {
        TransformConfig {
            height: 0,
            width: 0,
            base_scale: None,
            anchor: CropAnchor::Center,
            train,
            scale_range: if train { (1.0, 1.5) } else { (1.0, 1.0) },
            rotate_deg: if train { 5.0 } else { 0.0 },
            flip: train,
            jitter: if train { 0.4 } else { 0.0 },
        }
    }

    /// Checks the configuration.
    ///
    /// # Errors
    /// [`Error::Invalid`] for a zero size, a non-positive base scale, a scale range that is not
    /// `0 < lo <= hi`, or a negative rotation or jitter.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(Error::Invalid(format!("transform config: {what}")));
        let (lo, hi) = self.scale_range;
        if self.height == 0 || self.width == 0 {
            return bad(format!(
                "output size {}x{} (HxW) must be non-zero",
                self.height, self.width
            ));
        }
        if let Some(b) = self.base_scale.filter(|b| !(b.is_finite() && *b > 0.0)) {
            return bad(format!("base_scale {b} must be > 0"));
        }
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return bad(format!(
                "scale_range ({lo}, {hi}) must satisfy 0 < lo <= hi"
            ));
        }
        if !(self.rotate_deg >= 0.0 && self.jitter >= 0.0) {
            return bad(format!(
                "rotate_deg {} and jitter {} must be >= 0",
                self.rotate_deg, self.jitter
            ));
        }
        Ok(())
    }

    /// Draws the random choices: scale, angle, flip, then the jitter factors (brightness,
    /// contrast, saturation) and their order. Evaluation configs (`train == false`) draw nothing
    /// and return [`TransformParams::identity`].
    pub fn draw(&self, rng: &mut Rng) -> TransformParams {
        if !self.train {
            return TransformParams::identity();
        }
        let (lo, hi) = self.scale_range;
        let scale = if hi > lo {
            rng.range(lo as f64, hi as f64) as f32
        } else {
            lo
        };
        let angle_deg = if self.rotate_deg > 0.0 {
            rng.range(-self.rotate_deg as f64, self.rotate_deg as f64) as f32
        } else {
            0.0
        };
        let flip = self.flip && rng.chance(0.5);
        let mut jitter = Vec::new();
        if self.jitter > 0.0 {
            let j = self.jitter as f64;
            for op in [ColorOp::Brightness, ColorOp::Contrast, ColorOp::Saturation] {
                jitter.push((op, rng.range((1.0 - j).max(0.0), 1.0 + j) as f32));
            }
            rng.shuffle(&mut jitter);
        }
        TransformParams {
            scale,
            angle_deg,
            flip,
            jitter,
        }
    }

    /// Draws the random choices from `rng` and applies them: a sample of exactly
    /// `height` x `width` with updated intrinsics.
    ///
    /// # Errors
    /// See [`TransformConfig::apply_params`].
    pub fn apply(&self, sample: Sample, rng: &mut Rng) -> Result<Sample> {
        let params = self.draw(rng);
        self.apply_params(sample, &params)
    }

    /// Applies given choices (see [`TransformConfig::draw`]).
    ///
    /// # Errors
    /// [`Error::Invalid`] for an invalid config (see [`TransformConfig::validate`]), an empty
    /// sample, or depth / sparse maps whose size differs from the rgb image's (naming the sample).
    pub fn apply_params(&self, sample: Sample, params: &TransformParams) -> Result<Sample> {
        self.validate()?;
        let (w0, h0) = (sample.rgb.width(), sample.rgb.height());
        if w0 == 0 || h0 == 0 {
            return Err(Error::Invalid(format!("sample {}: empty image", sample.id)));
        }
        sample
            .depth
            .check_size(w0, h0, &format!("sample {}: depth", sample.id))?;
        if let Some(s) = &sample.sparse {
            s.check_size(w0, h0, &format!("sample {}: sparse depth", sample.id))?;
        }
        if !(params.scale.is_finite() && params.scale > 0.0) {
            return Err(Error::Invalid(format!(
                "transform scale {} must be > 0",
                params.scale
            )));
        }
        let map = Affine::new(self, w0, h0, params);
        let mut rgb = warp_rgb(&sample.rgb, &map, self.width, self.height);
        for &(op, f) in &params.jitter {
            jitter(&mut rgb, op, f);
        }
        let inv_s = 1.0 / params.scale;
        let depth = warp_depth(&sample.depth, &map, self.width, self.height, inv_s);
        let sparse = sample
            .sparse
            .as_ref()
            .map(|s| splat_sparse(s, &map, self.width, self.height, inv_s));
        let mut k = sample
            .intrinsics
            .scaled(map.s as f32, map.s as f32)
            .cropped(map.x0 as f32, map.y0 as f32);
        if params.flip {
            k = k.flipped(self.width);
        }
        Ok(Sample {
            rgb,
            depth,
            sparse,
            intrinsics: k,
            id: sample.id,
        })
    }
}

/// The combined geometry: target pixel (u, v) <-> source pixel coordinates (x, y), pixel centres
/// at integers.
#[derive(Debug)]
struct Affine {
    /// Total resize factor (base x random scale).
    s: f64,
    /// Crop offset in the resized image.
    x0: f64,
    y0: f64,
    /// Rotation centre in the resized image, cos and sin of the angle.
    c: (f64, f64),
    cos: f64,
    sin: f64,
    flip: bool,
    width: usize,
    /// Inverse map: x = o.0 + du.0 u + dv.0 v, likewise y.
    o: (f64, f64),
    du: (f64, f64),
    dv: (f64, f64),
}

impl Affine {
    fn new(cfg: &TransformConfig, w0: usize, h0: usize, p: &TransformParams) -> Self {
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
    fn inverse(&self, u: f64, v: f64) -> (f64, f64) {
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
    fn forward(&self, x: f64, y: f64) -> (f64, f64) {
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

fn warp_rgb(src: &Rgb, m: &Affine, w: usize, h: usize) -> Rgb {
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

fn warp_depth(src: &DepthMap, m: &Affine, w: usize, h: usize, inv_s: f32) -> DepthMap {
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

fn splat_sparse(src: &DepthMap, m: &Affine, w: usize, h: usize, inv_s: f32) -> DepthMap {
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

fn jitter(img: &mut Rgb, op: ColorOp, f: f32) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::nyu::{NYU_INTRINSICS, nyu_intrinsics};
    use crate::image::Intrinsics;

    /// rgb channel c at (x, y) = (c + 1) * (0.001 x + 0.0007 y) (linear, so bilinear is exact),
    /// depth = 1 + x / 100 + y, no sparse.
    fn ramp(w: usize, h: usize) -> Sample {
        let mut rgb = Rgb::zeros(w, h);
        let mut depth = DepthMap::zeros(w, h);
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    rgb.set(
                        c,
                        x,
                        y,
                        (c + 1) as f32 * (0.001 * x as f32 + 0.0007 * y as f32),
                    );
                }
                depth.set(x, y, 1.0 + x as f32 / 100.0 + y as f32);
            }
        }
        Sample {
            rgb,
            depth,
            sparse: None,
            intrinsics: nyu_intrinsics(w, h),
            id: "ramp".into(),
        }
    }

    #[test]
    fn nyu_val_is_half_size_and_centre_crop() {
        let out = TransformConfig::nyu(false)
            .apply(ramp(640, 480), &mut Rng::new(0))
            .unwrap();
        assert_eq!(
            (
                out.rgb.width(),
                out.rgb.height(),
                out.depth.width(),
                out.depth.height()
            ),
            (304, 228, 304, 228)
        );
        // Scale 0.5 and crop offset (8, 6): target (u, v) samples source (2u + 16.5, 2v + 12.5).
        for (u, v) in [(0, 0), (303, 227), (100, 57)] {
            let (x, y) = (2.0 * u as f32 + 16.5, 2.0 * v as f32 + 12.5);
            for c in 0..3 {
                let want = (c + 1) as f32 * (0.001 * x + 0.0007 * y);
                assert!(
                    (out.rgb.get(c, u, v) - want).abs() < 1e-5,
                    "rgb {c} at {u},{v}"
                );
            }
            // Nearest rounds the half pixel up: source (2u + 17, 2v + 13).
            let want = 1.0 + (2 * u + 17) as f32 / 100.0 + (2 * v + 13) as f32;
            assert!(
                (out.depth.get(u, v) - want).abs() < 1e-5,
                "depth at {u},{v}"
            );
        }
        let k = out.intrinsics;
        let want = Intrinsics {
            fx: NYU_INTRINSICS.fx / 2.0,
            fy: NYU_INTRINSICS.fy / 2.0,
            cx: (NYU_INTRINSICS.cx + 0.5) / 2.0 - 0.5 - 8.0,
            cy: (NYU_INTRINSICS.cy + 0.5) / 2.0 - 0.5 - 6.0,
        };
        assert!(
            (k.fx - want.fx).abs() < 1e-4
                && (k.cx - want.cx).abs() < 1e-4
                && (k.cy - want.cy).abs() < 1e-4,
            "{k:?}"
        );
        assert!((k.cx - 154.541).abs() < 1e-3, "{k:?}");
    }

    #[test]
    fn kitti_bottom_crop_is_a_pixel_copy() {
        let s = ramp(40, 30);
        let cfg = TransformConfig::kitti(false, 20, 30);
        let out = cfg.apply(s.clone(), &mut Rng::new(0)).unwrap();
        // Offsets (5, 10): bottom 20 rows, centred columns.
        for (u, v) in [(0, 0), (29, 19), (7, 3)] {
            assert_eq!(out.depth.get(u, v), s.depth.get(u + 5, v + 10));
            assert_eq!(out.rgb.get(1, u, v), s.rgb.get(1, u + 5, v + 10));
        }
        assert_eq!(out.intrinsics, s.intrinsics.cropped(5.0, 10.0));
        // A larger crop than the image pads with invalid depth instead of failing.
        let big = TransformConfig::kitti(false, 34, 40)
            .apply(s, &mut Rng::new(0))
            .unwrap();
        assert_eq!(big.depth.count_valid(), 40 * 30);
        assert!((0..40).all(|u| big.depth.get(u, 0) == 0.0 && big.depth.get(u, 4) > 0.0));
    }

    /// 64x48 frame: background depth 2 and grey rgb; a 5x5 marker at (40..45, 12..17) with depth
    /// 5 and pure red; the sparse map holds the marker centre (42, 14) at depth 5 and a grid of
    /// background points at depth 2.
    fn marked() -> Sample {
        let (w, h) = (64, 48);
        let mut rgb = Rgb::new(w, h, vec![0.3; 3 * w * h]).unwrap();
        let mut depth = DepthMap::new(w, h, vec![2.0; w * h]).unwrap();
        let mut sparse = DepthMap::zeros(w, h);
        for y in (3..h).step_by(9) {
            for x in (2..w).step_by(7) {
                sparse.set(x, y, 2.0);
            }
        }
        for y in 12..17 {
            for x in 40..45 {
                depth.set(x, y, 5.0);
                rgb.set(0, x, y, 1.0);
                rgb.set(1, x, y, 0.0);
                rgb.set(2, x, y, 0.0);
            }
        }
        sparse.set(42, 14, 5.0);
        Sample {
            rgb,
            depth,
            sparse: Some(sparse),
            intrinsics: Intrinsics {
                fx: 60.0,
                fy: 60.0,
                cx: 31.5,
                cy: 23.5,
            },
            id: "m".into(),
        }
    }

    fn centroid(pts: impl Iterator<Item = (usize, usize)>) -> (f64, f64) {
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for (x, y) in pts {
            sx += x as f64;
            sy += y as f64;
            n += 1.0;
        }
        assert!(n > 0.0, "marker lost");
        (sx / n, sy / n)
    }

    #[test]
    fn rgb_depth_and_sparse_stay_aligned_under_train_augmentation() {
        let cfg = TransformConfig {
            rotate_deg: 10.0,
            jitter: 0.0,
            ..TransformConfig::fit(40, 56, true, CropAnchor::Center)
        };
        let (mut flipped, mut rotated) = (0, 0);
        for seed in 0..12 {
            let mut rng = Rng::new(seed);
            let p = cfg.draw(&mut rng);
            flipped += p.flip as usize;
            rotated += (p.angle_deg.abs() > 3.0) as usize;
            let out = cfg.apply_params(marked(), &p).unwrap();
            let (w, h) = (56, 40);
            let pix = (0..h).flat_map(|v| (0..w).map(move |u| (u, v)));
            let d = centroid(
                pix.clone()
                    .filter(|&(u, v)| out.depth.get(u, v) * p.scale > 4.0),
            );
            let c = centroid(
                pix.clone()
                    .filter(|&(u, v)| out.rgb.get(0, u, v) > 0.6 && out.rgb.get(1, u, v) < 0.15),
            );
            let sp = out.sparse.as_ref().unwrap();
            let s: Vec<_> = pix.filter(|&(u, v)| sp.get(u, v) * p.scale > 4.0).collect();
            assert_eq!(s.len(), 1, "seed {seed}: {s:?}");
            let s = (s[0].0 as f64, s[0].1 as f64);
            // The marker lands where the geometry sends its centre (42, 14) in all three maps.
            let m = Affine::new(&cfg, 64, 48, &p);
            let want = m.forward(42.0, 14.0);
            for (what, got) in [("depth", d), ("rgb", c), ("sparse", s)] {
                assert!(
                    (got.0 - want.0).abs() <= 0.75 && (got.1 - want.1).abs() <= 0.75,
                    "seed {seed} {what}: {got:?} vs {want:?} ({p:?})"
                );
            }
            // Depth divided by the scale.
            assert!(
                (out.depth.get(0, h - 1) * p.scale - 2.0).abs() < 1e-5
                    || out.depth.get(0, h - 1) == 0.0
            );
        }
        assert!(
            flipped > 2 && flipped < 10 && rotated > 4,
            "{flipped} flips, {rotated} rotations"
        );
    }

    #[test]
    fn intrinsics_follow_resize_crop_and_flip() {
        let cfg = TransformConfig::fit(40, 56, true, CropAnchor::Bottom);
        let p = TransformParams {
            scale: 1.3,
            angle_deg: 0.0,
            flip: true,
            jitter: vec![],
        };
        let mut s = marked();
        let k = s.intrinsics;
        // A 3D point projecting exactly onto source pixel (42, 14).
        let z = 3.0;
        let (x3, y3) = ((42.0 - k.cx) * z / k.fx, (14.0 - k.cy) * z / k.fy);
        let mut sp = DepthMap::zeros(64, 48);
        sp.set(42, 14, z);
        s.sparse = Some(sp);
        let out = cfg.apply_params(s, &p).unwrap();
        let k2 = out.intrinsics;
        // The flipped image shows the mirrored scene (camera x -> -x), which the new K describes.
        let (u, v) = (k2.fx * -x3 / z + k2.cx, k2.fy * y3 / z + k2.cy);
        let sp = out.sparse.unwrap();
        let kept: Vec<_> = (0..40)
            .flat_map(|v| (0..56).map(move |u| (u, v)))
            .filter(|&(a, b)| sp.get(a, b) > 0.0)
            .collect();
        assert_eq!(kept.len(), 1);
        assert!(
            (kept[0].0 as f32 - u).abs() <= 0.5 && (kept[0].1 as f32 - v).abs() <= 0.5,
            "{kept:?} vs ({u}, {v})"
        );
        // By hand: covering scale max(40/48, 56/64) = 0.875, times 1.3 = 1.1375; the resized image
        // is 72.8 x 54.6, so the crop starts at x0 = round(8.4) = 8, y0 = round(14.6) = 15.
        let s_tot = 0.875f32 * 1.3;
        assert!((k2.fx - 60.0 * s_tot).abs() < 1e-3);
        let cx = 55.0 - ((31.5 + 0.5) * s_tot - 0.5 - 8.0);
        let cy = (23.5 + 0.5) * s_tot - 0.5 - 15.0;
        assert!(
            (k2.cx - cx).abs() < 1e-3 && (k2.cy - cy).abs() < 1e-3,
            "{k2:?}"
        );
        assert!((sp.get(kept[0].0, kept[0].1) - z / 1.3).abs() < 1e-6);
    }

    #[test]
    fn shrinking_keeps_every_lidar_point() {
        let mut s = ramp(640, 480);
        let mut sp = DepthMap::zeros(640, 480);
        for j in 0..50 {
            for i in 0..70 {
                sp.set(40 + 8 * i, 40 + 8 * j, 1.0 + i as f32);
            }
        }
        s.sparse = Some(sp);
        let out = TransformConfig::nyu(false)
            .apply(s, &mut Rng::new(0))
            .unwrap();
        // All 3500 points lie inside the crop and 4 target pixels apart: none is lost.
        let sp = out.sparse.unwrap();
        assert_eq!(sp.count_valid(), 3500);
        // Source (40, 40) -> ((40.5 * 0.5 - 0.5) - 8, (40.5 * 0.5 - 0.5) - 6) = (11.75, 13.75) -> (12, 14).
        assert_eq!(sp.get(12, 14), 1.0);
    }

    #[test]
    fn train_draws_are_deterministic_and_jitter_stays_in_range() {
        let cfg = TransformConfig::nyu(true);
        let a = cfg.apply(ramp(640, 480), &mut Rng::new(9)).unwrap();
        let b = cfg.apply(ramp(640, 480), &mut Rng::new(9)).unwrap();
        let c = cfg.apply(ramp(640, 480), &mut Rng::new(10)).unwrap();
        assert_eq!((a.rgb.clone(), a.depth.clone()), (b.rgb, b.depth));
        assert_ne!(a.rgb, c.rgb);
        assert!(a.rgb.data().iter().all(|v| (0.0..=1.0).contains(v)));
        let p = cfg.draw(&mut Rng::new(9));
        assert_eq!(p.jitter.len(), 3);
        assert!((1.0..1.5).contains(&p.scale) && p.angle_deg.abs() < 5.0);
        assert!(p.jitter.iter().all(|&(_, f)| (0.6..1.4).contains(&f)));
        assert_eq!(
            TransformConfig::nyu(false).draw(&mut Rng::new(9)),
            TransformParams::identity()
        );
        // Brightness 0.5 halves, saturation 0 turns grey, contrast 0 gives the mean grey.
        let mut img = Rgb::new(2, 1, vec![0.2, 0.8, 0.4, 0.4, 0.6, 0.0]).unwrap();
        jitter(&mut img, ColorOp::Brightness, 0.5);
        assert_eq!(img.data(), vec![0.1, 0.4, 0.2, 0.2, 0.3, 0.0]);
        jitter(&mut img, ColorOp::Saturation, 0.0);
        let g0 = 0.299 * 0.1 + 0.587 * 0.2 + 0.114 * 0.3;
        assert!(
            (img.data()[0] - g0).abs() < 1e-6
                && (img.data()[2] - g0).abs() < 1e-6
                && (img.data()[4] - g0).abs() < 1e-6
        );
        jitter(&mut img, ColorOp::Contrast, 0.0);
        let g1 = 0.299 * 0.4 + 0.587 * 0.2;
        let mean = (g0 + g1) / 2.0;
        assert!(
            img.data().iter().all(|v| (v - mean).abs() < 1e-6),
            "{:?}",
            img.data()
        );
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut s = ramp(8, 6);
        s.depth = DepthMap::zeros(8, 5);
        let e = TransformConfig::fit(4, 4, false, CropAnchor::Center)
            .apply(s, &mut Rng::new(0))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("sample ramp: depth is 8x5 but must be 8x6"),
            "{e}"
        );
        let mut s = ramp(8, 6);
        s.sparse = Some(DepthMap::zeros(7, 6));
        let e = TransformConfig::fit(4, 4, false, CropAnchor::Center)
            .apply(s, &mut Rng::new(0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("sparse depth is 7x6"), "{e}");
        let cfg = TransformConfig {
            scale_range: (1.5, 1.0),
            ..TransformConfig::fit(4, 4, true, CropAnchor::Center)
        };
        let e = cfg
            .apply(ramp(8, 6), &mut Rng::new(0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("scale_range (1.5, 1)"), "{e}");
        let e = TransformConfig::fit(0, 4, false, CropAnchor::Center)
            .apply(ramp(8, 6), &mut Rng::new(0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("0x4"), "{e}");
    }

    /// Throughput of the NYU train transform from 480x640 (with a 2% sparse map) to 228x304.
    /// `cargo test -p depthfuse-core --release --lib transform_speed -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn transform_speed() {
        let mut s = ramp(640, 480);
        let mut sp = DepthMap::zeros(640, 480);
        for i in (0..640 * 480).step_by(50) {
            sp.data_mut()[i] = 3.0;
        }
        s.sparse = Some(sp);
        let cfg = TransformConfig::nyu(true);
        let mut rng = Rng::new(1);
        let n = 300;
        // Only the transform is timed: the clone stands in for reading a frame.
        let mut busy = std::time::Duration::ZERO;
        for _ in 0..n {
            let input = s.clone();
            let t = std::time::Instant::now();
            let out = cfg.apply(input, &mut rng).unwrap();
            busy += t.elapsed();
            assert_eq!(out.depth.width(), 304);
        }
        let rate = n as f64 / busy.as_secs_f64();
        println!(
            "transform: {rate:.0} samples/s (480x640 -> 228x304 with 6144 sparse points, one core)"
        );
        assert!(rate > 100.0, "{rate}");
    }
}
