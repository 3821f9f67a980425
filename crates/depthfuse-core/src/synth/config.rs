//! What to generate: the scene kinds with their cameras and LIDARs, the configuration of a set,
//! and the range indoor camera poses are drawn from.

use super::textures::TextureMode;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::data::Split;
use crate::error::{Error, Result};
use crate::image::Intrinsics;
use crate::lidar::LidarSpec;
use crate::rng::Rng;

/// Views rendered per scene (the camera moves, the layout stays).
pub const FRAMES_PER_SCENE: usize = 4;

/// Which kind of scene to generate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneKind {
    /// Rooms with furniture; Kinect-like camera; depth 0.5-10 m.
    Indoor,
    /// Streets with cars, poles and trees; KITTI-like camera; depth 0.5-80 m, sky invalid.
    Outdoor,
}

impl SceneKind {
    /// Every kind, for CLI choices.
    pub const ALL: [SceneKind; 2] = [SceneKind::Indoor, SceneKind::Outdoor];

    /// The lowercase name (`indoor`, `outdoor`).
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Indoor => "indoor",
            SceneKind::Outdoor => "outdoor",
        }
    }

    /// The preset LIDAR of this kind ([`LidarSpec::indoor`] or [`LidarSpec::outdoor`]).
    pub fn lidar(self) -> LidarSpec {
        match self {
            SceneKind::Indoor => LidarSpec::indoor(),
            SceneKind::Outdoor => LidarSpec::outdoor(),
        }
    }

    /// Valid ground-truth depth range, metres; depth outside is 0 (invalid).
    pub fn depth_range(self) -> (f32, f32) {
        match self {
            SceneKind::Indoor => (0.5, 10.0),
            SceneKind::Outdoor => (0.5, 80.0),
        }
    }

    /// Intrinsics for a `width` x `height` image: the reference camera (NYU's Kinect, fx = fy =
    /// 518.86 at 640x480; KITTI, fx = fy = 721.54 at 1242x375) scaled uniformly so that the image
    /// is covered, then centre-cropped: square pixels, principal point at the centre.
    pub fn intrinsics(self, width: usize, height: usize) -> Intrinsics {
        let (f, w0, h0) = match self {
            SceneKind::Indoor => (518.86, 640.0, 480.0),
            SceneKind::Outdoor => (721.54, 1242.0, 375.0),
        };
        let s = (width as f32 / w0).max(height as f32 / h0);
        Intrinsics {
            fx: f * s,
            fy: f * s,
            cx: (width as f32 - 1.0) / 2.0,
            cy: (height as f32 - 1.0) / 2.0,
        }
    }
}

impl std::fmt::Display for SceneKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SceneKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        SceneKind::ALL
            .into_iter()
            .find(|k| k.name() == s.trim().to_ascii_lowercase())
            .ok_or_else(|| Error::spec(s, "kind", "expected indoor or outdoor"))
    }
}

/// What to generate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthConfig {
    /// Indoor or outdoor.
    pub kind: SceneKind,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Seed of the whole set.
    pub seed: u64,
    /// The planar LIDAR.
    pub lidar: LidarSpec,
    /// Add Gaussian pixel noise to the images.
    pub sensor_noise: bool,
    /// Probability that a scene (all its frames) goes to val.
    pub val_fraction: f32,
    /// Focal length relative to the kind's reference camera at this size (1 = [`SceneKind::intrinsics`]).
    #[serde(default = "unit_focal_scale")]
    pub focal_scale: f32,
    /// The range indoor camera poses are drawn from (the preset [`CameraRange::INDOOR`] unless
    /// set; streets keep their own rule).
    #[serde(default, skip_serializing_if = "CameraRange::is_preset")]
    pub camera: CameraRange,
    /// The rooms' size and how full they are (the preset [`RoomRange::INDOOR`] unless set;
    /// streets keep their own rule).
    #[serde(default, skip_serializing_if = "RoomRange::is_preset")]
    pub room: RoomRange,
    /// The surfaces' textures: procedural (the default), photographs from the bank, or both
    /// ([`TextureMode`]). Geometry, light and cameras are the same in every mode.
    #[serde(default, skip_serializing_if = "TextureMode::is_procedural")]
    pub textures: TextureMode,
    /// The rooms' light: one white lamp (the preset) or tinted lamps, 1-3 of them, and a wider
    /// ambient range ([`Lighting::Varied`]). Geometry and cameras are the same either way.
    #[serde(default, skip_serializing_if = "Lighting::is_preset")]
    pub lighting: Lighting,
    /// Colour rays a pixel side: 1 (the default) shades the pixel centre alone; `n` averages
    /// n x n rays over the pixel, as a frame rendered n times larger and area-averaged down
    /// (what inference does to a camera's frame). Depth and LIDAR stay the centre ray's.
    #[serde(default = "one_sample", skip_serializing_if = "is_one_sample")]
    pub supersample: usize,
}

fn one_sample() -> usize {
    1
}

fn is_one_sample(n: &usize) -> bool {
    *n == 1
}

/// How a room is lit (`lighting=preset|varied`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Lighting {
    /// One white lamp under the ceiling, ambient 0.25-0.4.
    #[default]
    Preset,
    /// The preset lamp in a colour between warm (2,700 K-like) and cool daylight, 0-2 more
    /// tinted lamps under the ceiling of the main room, ambient 0.1-0.45.
    Varied,
}

impl Lighting {
    /// The spec name (`lighting=...`).
    pub fn name(self) -> &'static str {
        match self {
            Lighting::Preset => "preset",
            Lighting::Varied => "varied",
        }
    }

    /// Parses a spec name.
    ///
    /// # Errors
    /// Another name.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "preset" => Ok(Lighting::Preset),
            "varied" => Ok(Lighting::Varied),
            _ => Err(Error::Invalid(format!(
                "lighting `{s}`: expected preset or varied"
            ))),
        }
    }

    /// True for the preset (configs leave it out).
    pub fn is_preset(&self) -> bool {
        *self == Lighting::Preset
    }
}

fn unit_focal_scale() -> f32 {
    1.0
}

/// The range an indoor camera's pose is drawn from: height above the floor and pitch. Each
/// candidate pose looks at a piece of furniture or across the room, its pitch clamped to this
/// range (and drawn from it when the target is too near to aim at).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraRange {
    /// Height above the floor, metres (lowest, highest); capped 0.35 m under the ceiling (a
    /// range above that cap draws at the cap).
    pub height: (f32, f32),
    /// Pitch, degrees, looking down positive (lowest, highest).
    pub pitch: (f32, f32),
}

impl CameraRange {
    /// The preset: a hand-held or robot camera 0.6-1.8 m high, from 10 degrees up to 25 down.
    pub const INDOOR: CameraRange = CameraRange {
        height: (0.6, 1.8),
        pitch: (-10.0, 25.0),
    };

    /// True for the preset.
    pub fn is_preset(&self) -> bool {
        *self == Self::INDOOR
    }

    /// Checks each range: finite, lowest <= highest, height within 0.1-3 m, pitch within
    /// -60..80 degrees.
    ///
    /// # Errors
    /// [`Error::Invalid`] naming the range.
    pub fn validate(&self) -> Result<()> {
        check_range("camera height", self.height, (0.1, 3.0))?;
        check_range("camera pitch", self.pitch, (-60.0, 80.0))
    }

    /// [`CameraRange::validate`] for scenes of `kind`: any range but the preset is for rooms.
    ///
    /// # Errors
    /// [`Error::Invalid`] for a range of a street, or as [`CameraRange::validate`].
    pub fn validate_for(&self, kind: SceneKind) -> Result<()> {
        rooms_only(kind, self.is_preset(), "camera height and pitch ranges")?;
        self.validate()
    }
}

impl Default for CameraRange {
    fn default() -> Self {
        Self::INDOOR
    }
}

/// The range a room's layout is drawn from: the main room's sides and the pieces of furniture
/// and clutter tried in it (each kept only where its footprint fits, so a small room holds
/// fewer than it was offered).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoomRange {
    /// Each side of the main room, metres (shortest, longest), drawn independently.
    pub side: (f32, f32),
    /// Pieces of furniture tried (fewest, most).
    pub furniture: (usize, usize),
}

impl RoomRange {
    /// The preset: a main room 3-7.5 m on a side with 5-24 pieces.
    pub const INDOOR: RoomRange = RoomRange {
        side: (3.0, 7.5),
        furniture: (5, 24),
    };

    /// True for the preset.
    pub fn is_preset(&self) -> bool {
        *self == Self::INDOOR
    }

    /// Checks each range: lowest <= highest, sides finite within 2-12 m, at most 60 pieces.
    ///
    /// # Errors
    /// [`Error::Invalid`] naming the range.
    pub fn validate(&self) -> Result<()> {
        check_range("room side", self.side, (2.0, 12.0))?;
        let (fewest, most) = self.furniture;
        check_range("furniture", (fewest as f32, most as f32), (0.0, 60.0))
    }

    /// [`RoomRange::validate`] for scenes of `kind`: any range but the preset is for rooms.
    ///
    /// # Errors
    /// [`Error::Invalid`] for a range of a street, or as [`RoomRange::validate`].
    pub fn validate_for(&self, kind: SceneKind) -> Result<()> {
        rooms_only(kind, self.is_preset(), "room side and furniture ranges")?;
        self.validate()
    }
}

impl Default for RoomRange {
    fn default() -> Self {
        Self::INDOOR
    }
}

/// Checks a range `name` of `LOW..HIGH`: finite, `min <= LOW <= HIGH <= max`.
fn check_range(name: &str, (lo, hi): (f32, f32), (min, max): (f32, f32)) -> Result<()> {
    if lo.is_finite() && hi.is_finite() && min <= lo && lo <= hi && hi <= max {
        return Ok(());
    }
    Err(Error::Invalid(format!(
        "{name} {lo}..{hi}: expected LOW..HIGH with {min} <= LOW <= HIGH <= {max}"
    )))
}

/// Refuses `what` (a range the rooms' generator draws from) away from its preset on streets.
fn rooms_only(kind: SceneKind, preset: bool, what: &str) -> Result<()> {
    if preset || kind == SceneKind::Indoor {
        return Ok(());
    }
    Err(Error::Invalid(format!(
        "{what} apply to indoor scenes only"
    )))
}

/// Parses a range `LOW..HIGH` (e.g. `1.2..1.8`, `-10..35`) for `field`.
///
/// # Errors
/// [`Error::Spec`] naming `field` when it is not two numbers around `..`.
pub fn parse_range(value: &str, field: &str) -> Result<(f32, f32)> {
    let bad = || Error::spec(value, field, "expected LOW..HIGH, e.g. 1.2..1.8");
    let (lo, hi) = value.split_once("..").ok_or_else(bad)?;
    let lo: f32 = lo.trim().parse().map_err(|_| bad())?;
    let hi: f32 = hi.trim().parse().map_err(|_| bad())?;
    Ok((lo, hi))
}

/// Parses a range of whole numbers `LOW..HIGH` (e.g. `10..30`) for `field`.
///
/// # Errors
/// [`Error::Spec`] naming `field` when it is not two whole numbers around `..`.
pub fn parse_count_range(value: &str, field: &str) -> Result<(usize, usize)> {
    let bad = || {
        Error::spec(
            value,
            field,
            "expected LOW..HIGH whole numbers, e.g. 10..30",
        )
    };
    let (lo, hi) = value.split_once("..").ok_or_else(bad)?;
    let lo: usize = lo.trim().parse().map_err(|_| bad())?;
    let hi: usize = hi.trim().parse().map_err(|_| bad())?;
    Ok((lo, hi))
}

impl SynthConfig {
    /// A config with the kind's preset LIDAR, sensor noise on and 20% of the scenes in val.
    pub fn new(kind: SceneKind, width: usize, height: usize, seed: u64) -> Self {
        SynthConfig {
            kind,
            width,
            height,
            seed,
            lidar: kind.lidar(),
            sensor_noise: true,
            val_fraction: 0.2,
            focal_scale: 1.0,
            camera: CameraRange::INDOOR,
            room: RoomRange::INDOOR,
            textures: TextureMode::Procedural,
            lighting: Lighting::Preset,
            supersample: 1,
        }
    }

    /// Checks sizes, the val fraction and the LIDAR.
    ///
    /// # Errors
    /// [`Error::Invalid`] for a zero or huge size or a val fraction outside [0, 1];
    /// [`Error::Spec`] for a bad LIDAR.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(Error::Invalid(format!(
                "synth size {}x{} (HxW) must be 1..=16384 each",
                self.height, self.width
            )));
        }
        if !(0.0..=1.0).contains(&self.val_fraction) {
            return Err(Error::Invalid(format!(
                "synth val_fraction {} must be in [0, 1]",
                self.val_fraction
            )));
        }
        if !(self.focal_scale.is_finite() && (0.1..=10.0).contains(&self.focal_scale)) {
            return Err(Error::Invalid(format!(
                "synth focal_scale {} must be in [0.1, 10]",
                self.focal_scale
            )));
        }
        if !(1..=super::scene::MAX_SAMPLES).contains(&self.supersample) {
            return Err(Error::Invalid(format!(
                "synth supersample {} must be 1..={}",
                self.supersample,
                super::scene::MAX_SAMPLES
            )));
        }
        self.camera.validate_for(self.kind)?;
        self.room.validate_for(self.kind)?;
        if !self.textures.is_procedural() {
            super::textures::bank()?;
        }
        if !self.lighting.is_preset() && self.kind != SceneKind::Indoor {
            return Err(Error::Invalid(
                "lighting=varied applies to indoor scenes only (streets are lit by the sun)".into(),
            ));
        }
        self.lidar.validate()
    }

    /// The camera of every frame: the kind's reference intrinsics at this size, focal length
    /// times [`SynthConfig::focal_scale`].
    pub fn intrinsics(&self) -> Intrinsics {
        let k = self.kind.intrinsics(self.width, self.height);
        Intrinsics {
            fx: k.fx * self.focal_scale,
            fy: k.fy * self.focal_scale,
            ..k
        }
    }

    /// The split of frame `index`: that of its scene.
    pub fn split(&self, index: usize) -> Split {
        let scene = (index / FRAMES_PER_SCENE) as u64;
        // A stream of its own, so the split does not move when the scene generator changes.
        let u = Rng::fork(self.seed ^ 0x5350_4c49_5400_0000, scene).uniform();
        if u < self.val_fraction as f64 {
            Split::Val
        } else {
            Split::Train
        }
    }

    /// The id of frame `index`: `s<scene>_v<view>`, e.g. `s000123_v01`.
    pub fn id(index: usize) -> String {
        format!(
            "s{:06}_v{:02}",
            index / FRAMES_PER_SCENE,
            index % FRAMES_PER_SCENE
        )
    }
}
