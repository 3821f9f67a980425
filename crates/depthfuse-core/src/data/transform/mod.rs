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
//!
//! Here: the configurations, presets and random draws; the warps, the sparse splat and the
//! colour jitter they drive are in `warp`.

mod warp;

use super::Format;
use crate::error::{Error, Result};
use crate::image::{Sample, Size};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};
use warp::{Affine, jitter, splat_sparse, warp_depth, warp_rgb};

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

#[cfg(test)]
mod tests;
