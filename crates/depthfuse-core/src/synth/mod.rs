//! The synthetic scene generator: random indoor rooms and outdoor streets rendered by an analytic
//! ray caster into RGB, dense depth and the planar LIDAR's sparse depth, written in the depthfuse
//! folder format. See `docs/synth.md`.
//!
//! Every frame is a pure function of (seed, index): frame `index` belongs to scene
//! `index / FRAMES_PER_SCENE`, whose layout comes from the scene's own random stream and whose
//! split (train or val) comes from a hash of (seed, scene), so no val scene appears in train; the
//! camera pose, sensor noise and LIDAR noise come from the frame's own stream.

pub mod dataset;
mod generate;
pub mod scene;
pub mod stats;

use std::path::Path;
use std::str::FromStr;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::Split;
use crate::data::folder::{FolderWriter, Manifest};
use crate::error::{Error, Result};
use crate::image::{Intrinsics, Sample};
use crate::lidar::LidarSpec;
use crate::rng::Rng;
pub use scene::{Camera, Frame, Light, Material, Pattern, Scene, SceneCaster, Shape, View};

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
        for (name, (lo, hi), (min, max)) in [
            ("camera height", self.height, (0.1, 3.0)),
            ("camera pitch", self.pitch, (-60.0, 80.0)),
        ] {
            if !(lo.is_finite() && hi.is_finite() && min <= lo && lo <= hi && hi <= max) {
                return Err(Error::Invalid(format!(
                    "{name} {lo}..{hi}: expected LOW..HIGH with {min} <= LOW <= HIGH <= {max}"
                )));
            }
        }
        Ok(())
    }

    /// [`CameraRange::validate`] for scenes of `kind`: any range but the preset is for rooms.
    ///
    /// # Errors
    /// [`Error::Invalid`] for a range of a street, or as [`CameraRange::validate`].
    pub fn validate_for(&self, kind: SceneKind) -> Result<()> {
        if self.is_preset() {
            return Ok(());
        }
        if kind != SceneKind::Indoor {
            return Err(Error::Invalid(
                "camera height and pitch ranges apply to indoor scenes only".into(),
            ));
        }
        self.validate()
    }
}

impl Default for CameraRange {
    fn default() -> Self {
        Self::INDOOR
    }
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
        self.camera.validate_for(self.kind)?;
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

    /// The scene of frame `index` (shared by the views of its scene).
    /// The scene frame `index` is seen in (a synthetic recording moves through it).
    pub(crate) fn scene_of(&self, index: usize) -> Scene {
        self.scene(index).0
    }

    fn scene(&self, index: usize) -> (Scene, Layout) {
        let scene_no = (index / FRAMES_PER_SCENE) as u64;
        let mut rng = Rng::fork(self.seed, 2 * scene_no);
        match self.kind {
            SceneKind::Indoor => {
                let (s, room) = generate::indoor(&mut rng);
                (s, Layout::Indoor(room))
            }
            SceneKind::Outdoor => {
                let (s, street) = generate::outdoor(&mut rng);
                (s, Layout::Outdoor(street))
            }
        }
    }

    /// True when the camera and every LIDAR mount lie in free space, [`SceneKind::clearance`]
    /// or more from any surface.
    fn in_free_space(&self, scene: &Scene, camera: &Camera) -> bool {
        let need = self.kind.clearance();
        scene.clearance(camera.position) >= need
            && self
                .lidar
                .planes
                .iter()
                .all(|p| scene.clearance(camera.to_world(p.offset)) >= need)
    }
}

/// The scene-level facts the camera search draws poses from.
enum Layout {
    Indoor(generate::Indoor),
    Outdoor(generate::Street),
}

/// Candidate poses tried per frame (a cheap free-space test each).
const POSE_TRIES: usize = 96;
/// Full renders per frame at most; the best one is kept when none passes every test.
const RENDER_TRIES: usize = 6;
/// A frame must show at least this share of its in-view LIDAR beams.
pub const MIN_RETURN_SHARE: f32 = 0.2;
/// A frame may not have one surface covering more than this share of the image.
pub const MAX_SURFACE_SHARE: f32 = 0.7;

impl SceneKind {
    /// The free space the camera and LIDAR mounts keep from every surface, metres.
    pub fn clearance(self) -> f32 {
        match self {
            SceneKind::Indoor => 0.3,
            SceneKind::Outdoor => 1.0,
        }
    }

    /// The camera search skips poses whose mean view depth is below this, metres: a room's far
    /// side is 3-8 m away, so a view mostly nearer than 1.2 m faces a wall or a wardrobe; a
    /// street view nearer than 5 m faces a van.
    pub fn min_mean_view_depth(self) -> f32 {
        match self {
            SceneKind::Indoor => 1.2,
            SceneKind::Outdoor => 5.0,
        }
    }
}

/// A coarse render (1/8 of the size, no shading cost to speak of) to skip poses that face a
/// wall, are dominated by one surface or see too little valid depth, before the full render.
fn promising(scene: &Scene, view: &View, kind: SceneKind) -> Result<bool> {
    let (w, h) = ((view.width / 8).max(8), (view.height / 8).max(6));
    let (sx, sy) = (w as f32 / view.width as f32, h as f32 / view.height as f32);
    let k = view.intrinsics;
    let small = View {
        intrinsics: Intrinsics {
            fx: k.fx * sx,
            fy: k.fy * sy,
            cx: (k.cx + 0.5) * sx - 0.5,
            cy: (k.cy + 0.5) * sy - 0.5,
        },
        width: w,
        height: h,
        ..*view
    };
    let f = scene.render(&small, None, false, &mut Rng::new(0))?;
    let valid = f.depth.count_valid();
    let mean = f.depth.data().iter().sum::<f32>() / valid.max(1) as f32;
    Ok(f.largest_surface_share() <= MAX_SURFACE_SHARE - 0.1
        && valid as f32 >= 0.5 * (w * h) as f32
        && mean >= kind.min_mean_view_depth())
}

/// Renders frame `index` with everything the renderer knows (surface ids, beam counts) and the
/// view it was seen from. The pose is searched: candidates come from the frame's own random
/// stream; a pose is kept when the camera and the LIDAR mounts are in free space
/// ([`SceneKind::clearance`]), the LIDAR shows at least [`MIN_RETURN_SHARE`] of its in-view
/// beams and no surface covers more than [`MAX_SURFACE_SHARE`] of the image. Deterministic.
///
/// # Errors
/// As [`SynthConfig::validate`].
pub fn render_frame(cfg: &SynthConfig, index: usize) -> Result<(Frame, View)> {
    cfg.validate()?;
    let (scene, layout) = cfg.scene(index);
    let mut view_rng = Rng::fork(cfg.seed ^ 0x7669_6577, index as u64);
    let intrinsics = cfg.intrinsics();
    let mut best: Option<(f32, Frame, View)> = None;
    let mut renders = 0;
    let mut fallback = None;
    for attempt in 0..POSE_TRIES {
        let camera = match &layout {
            Layout::Indoor(room) => {
                generate::indoor_camera(room, &cfg.camera, attempt, &mut view_rng)
            }
            Layout::Outdoor(street) => {
                generate::outdoor_camera(street, index % FRAMES_PER_SCENE, attempt, &mut view_rng)
            }
        };
        let free = cfg.in_free_space(&scene, &camera);
        let view = View {
            camera,
            intrinsics,
            width: cfg.width,
            height: cfg.height,
        };
        if !free {
            if fallback.is_none() {
                fallback = Some(view);
            }
            continue;
        }
        // The last render tries are spent without the coarse pre-check, so a frame is found.
        let last_tries = attempt + (RENDER_TRIES - renders) >= POSE_TRIES;
        if !last_tries && renders + 1 < RENDER_TRIES && !promising(&scene, &view, cfg.kind)? {
            continue;
        }
        let mut rng = Rng::fork(
            cfg.seed ^ 0x6e6f_6973_6500,
            (index * POSE_TRIES + attempt) as u64,
        );
        let frame = scene.render(&view, Some(&cfg.lidar), cfg.sensor_noise, &mut rng)?;
        renders += 1;
        let returns_ok = frame.return_share() >= MIN_RETURN_SHARE;
        let surface_ok = frame.largest_surface_share() <= MAX_SURFACE_SHARE;
        if returns_ok && surface_ok {
            return Ok((frame, view));
        }
        // Prefer enough LIDAR returns over a less dominant surface.
        let score = f32::from(returns_ok) * 2.0 + frame.return_share().min(1.0)
            - frame.largest_surface_share();
        if best.as_ref().is_none_or(|(b, ..)| score > *b) {
            best = Some((score, frame, view));
        }
        if renders >= RENDER_TRIES {
            break;
        }
    }
    if let Some((_, frame, view)) = best {
        return Ok((frame, view));
    }
    // No pose in free space at all (a LIDAR mounted far from the camera, say): the first pose.
    let view = fallback.expect("POSE_TRIES > 0");
    let mut rng = Rng::fork(cfg.seed ^ 0x6e6f_6973_6500, (index * POSE_TRIES) as u64);
    let frame = scene.render(&view, Some(&cfg.lidar), cfg.sensor_noise, &mut rng)?;
    Ok((frame, view))
}

/// Renders frame `index` of the set (deterministic: a pure function of the config and index).
///
/// Never panics. For a config that fails [`SynthConfig::validate`] it returns an all-zero frame
/// whose id carries the error; call [`try_render`] to get the error itself.
pub fn render(cfg: &SynthConfig, index: usize) -> Sample {
    match try_render(cfg, index) {
        Ok(s) => s,
        Err(e) => {
            // The fixed signature has no Result; an invalid config yields an empty frame with the
            // error in its id rather than a panic in a worker thread.
            let (w, h) = (cfg.width, cfg.height);
            Sample {
                rgb: crate::image::Rgb::zeros(w, h),
                depth: crate::image::DepthMap::zeros(w, h),
                sparse: None,
                intrinsics: cfg.kind.intrinsics(w.max(1), h.max(1)),
                id: format!("{}_error: {e}", SynthConfig::id(index)),
            }
        }
    }
}

/// [`render`] that reports an invalid config.
///
/// # Errors
/// As [`SynthConfig::validate`].
pub fn try_render(cfg: &SynthConfig, index: usize) -> Result<Sample> {
    let (frame, view) = render_frame(cfg, index)?;
    Ok(Sample {
        rgb: frame.rgb,
        depth: frame.depth,
        sparse: frame.sparse,
        intrinsics: view.intrinsics,
        id: SynthConfig::id(index),
    })
}

/// Renders frames `0..count` in parallel and writes them (rgb, depth, sparse) in the depthfuse
/// folder format under `out`, each frame to its scene's split; `progress` is called with the
/// index of every frame written. Memory stays bounded: each worker renders and writes one frame
/// at a time. The files are byte-identical for the same config.
///
/// # Errors
/// An invalid config; any write error (the first one met).
pub fn write_dataset(
    cfg: &SynthConfig,
    count: usize,
    out: &Path,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Manifest> {
    cfg.validate()?;
    let val = (0..count).filter(|&i| cfg.split(i) == Split::Val).count();
    let manifest = Manifest {
        kind: format!("synthetic-{}", cfg.kind),
        width: cfg.width,
        height: cfg.height,
        intrinsics: Some(cfg.intrinsics()),
        lidar: Some(cfg.lidar.to_spec()),
        generator: Some(format!(
            "depthfuse synth {} v{}",
            cfg.kind,
            env!("CARGO_PKG_VERSION")
        )),
        seed: Some(cfg.seed),
        train: count - val,
        val,
    };
    let writer = FolderWriter::create(out, manifest)?;
    (0..count).into_par_iter().try_for_each(|i| {
        let sample = try_render(cfg, i)?;
        writer.write(cfg.split(i), &sample)?;
        progress(i);
        Ok::<(), Error>(())
    })?;
    writer.finish()
}

/// Renders `frames` frames (with the LIDAR, without writing) in parallel on all cores and returns
/// frames per second.
///
/// # Errors
/// [`Error::Invalid`] for a zero size or frame count.
pub fn bench(kind: SceneKind, width: usize, height: usize, frames: usize) -> Result<f64> {
    if frames == 0 {
        return Err(Error::Invalid("bench needs at least one frame".into()));
    }
    let cfg = SynthConfig::new(kind, width, height, 1);
    cfg.validate()?;
    let start = std::time::Instant::now();
    (0..frames)
        .into_par_iter()
        .try_for_each(|i| try_render(&cfg, i).map(|_| ()))?;
    Ok(frames as f64 / start.elapsed().as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(kind: SceneKind) -> SynthConfig {
        SynthConfig::new(kind, 80, 60, 42)
    }

    #[test]
    fn kind_parses_and_prints() {
        assert_eq!("indoor".parse::<SceneKind>().unwrap(), SceneKind::Indoor);
        assert_eq!("Outdoor".parse::<SceneKind>().unwrap(), SceneKind::Outdoor);
        assert!(matches!(
            "street".parse::<SceneKind>(),
            Err(Error::Spec { .. })
        ));
        assert_eq!(
            serde_json::to_string(&SceneKind::Outdoor).unwrap(),
            "\"outdoor\""
        );
        assert_eq!(SceneKind::Indoor.to_string(), "indoor");
        // Kinect at half size: fx = 518.86 / 2.
        let k = SceneKind::Indoor.intrinsics(320, 240);
        assert!((k.fx - 259.43).abs() < 1e-3 && k.cx == 159.5 && k.cy == 119.5);
        // KITTI scaled to 240 rows (0.64) and centre-cropped to 320 columns.
        let k = SceneKind::Outdoor.intrinsics(320, 240);
        assert!((k.fx - 461.79).abs() < 1e-2, "{k:?}");
        assert_eq!(SynthConfig::id(4 * 123 + 1), "s000123_v01");
    }

    #[test]
    fn render_is_deterministic_and_in_range() {
        for kind in SceneKind::ALL {
            let cfg = small(kind);
            for i in [0, 1, 5] {
                let a = render(&cfg, i);
                let b = render(&cfg, i);
                assert_eq!(a.rgb, b.rgb);
                assert_eq!(a.depth, b.depth);
                assert_eq!(a.sparse, b.sparse);
                assert!(a.rgb.data().iter().all(|v| (0.0..=1.0).contains(v)));
                let (lo, hi) = kind.depth_range();
                assert!(
                    a.depth
                        .data()
                        .iter()
                        .all(|&d| d == 0.0 || (lo..=hi).contains(&d)),
                    "{kind}"
                );
                assert!(
                    a.depth.count_valid() > a.depth.data().len() / 3,
                    "{kind} frame {i}: {}",
                    a.depth.count_valid()
                );
                assert!(
                    a.sparse
                        .as_ref()
                        .unwrap()
                        .data()
                        .iter()
                        .all(|d| d.is_finite())
                );
            }
            assert_ne!(render(&cfg, 0).rgb, render(&cfg, 1).rgb);
        }
    }

    /// The rules over 1000 seeds of each kind (frame `seed % 8` of each, small images):
    /// camera and LIDAR mount in free space, at least 20% of the in-view beams shown, and at most
    /// 5% of the frames dominated (> 70%) by one surface.
    #[test]
    fn a_thousand_seeds_keep_free_space_and_see_their_lidar() {
        for kind in SceneKind::ALL {
            let (w, h) = match kind {
                SceneKind::Indoor => (64, 48),
                SceneKind::Outdoor => (128, 40),
            };
            let results: Vec<(f32, f32, f32)> = (0..1000u64)
                .into_par_iter()
                .map(|seed| {
                    let cfg = SynthConfig::new(kind, w, h, seed);
                    let index = (seed % 8) as usize;
                    let (frame, view) = render_frame(&cfg, index).unwrap();
                    let (scene, _) = cfg.scene(index);
                    let mount = view.camera.to_world(cfg.lidar.planes[0].offset);
                    let free = scene
                        .clearance(view.camera.position)
                        .min(scene.clearance(mount));
                    (free, frame.return_share(), frame.largest_surface_share())
                })
                .collect();
            for (seed, (free, returns, _)) in results.iter().enumerate() {
                assert!(
                    *free >= kind.clearance(),
                    "{kind} seed {seed}: clearance {free}"
                );
                assert!(
                    *returns >= MIN_RETURN_SHARE,
                    "{kind} seed {seed}: returns {returns}"
                );
            }
            let dominated = results.iter().filter(|r| r.2 > MAX_SURFACE_SHARE).count();
            assert!(
                dominated <= 50,
                "{kind}: {dominated} of 1000 frames dominated by one surface"
            );
        }
    }

    #[test]
    fn camera_search_keeps_an_offset_lidar_mount_in_free_space() {
        // A mount 0.5 m to the side: the search must still find a pose with both points free.
        let mut cfg = SynthConfig::new(SceneKind::Indoor, 48, 36, 9);
        cfg.lidar = LidarSpec::parse("x=0.5").unwrap();
        for index in 0..8 {
            let (_, view) = render_frame(&cfg, index).unwrap();
            let (scene, _) = cfg.scene(index);
            let mount = view.camera.to_world([0.5, 0.1, 0.0]);
            assert!(scene.clearance(mount) >= 0.3, "frame {index}");
        }
    }

    #[test]
    fn outdoor_sky_has_no_depth_and_other_colour() {
        let cfg = SynthConfig::new(SceneKind::Outdoor, 160, 48, 3);
        // Over a few frames the top row is mostly sky or far facade; some pixel must be sky.
        let skies: usize = (0..4)
            .map(|i| render(&cfg, i))
            .map(|s| (0..160).filter(|&x| s.depth.get(x, 0) == 0.0).count())
            .sum();
        assert!(skies > 0);
    }

    #[test]
    fn one_known_plane_renders_its_analytic_depth() {
        // A floor (y = 0) seen from 1.5 m, level: depth at row v is h * fy / (v - cy) below the
        // horizon and the sky above it; a fronto-parallel wall at z = 4 gives 4 everywhere.
        let k = Intrinsics {
            fx: 60.0,
            fy: 60.0,
            cx: 39.5,
            cy: 29.5,
        };
        let cam = Camera {
            position: [0.0, 1.5, 0.0],
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            roll_deg: 0.0,
        };
        let view = View {
            camera: cam,
            intrinsics: k,
            width: 80,
            height: 60,
        };
        let mut scene = Scene::new(
            Light::Sun {
                direction: [0.3, 1.0, -0.2],
                intensity: 1.0,
            },
            0.3,
        );
        scene
            .add(&[(
                Shape::Plane {
                    normal: [0.0, 1.0, 0.0],
                    offset: 0.0,
                },
                Material::solid([0.5; 3]),
            )])
            .unwrap();
        let f = scene.render(&view, None, false, &mut Rng::new(0)).unwrap();
        for y in 0..60 {
            for x in 0..80 {
                let d = f.depth.get(x, y);
                if (y as f32) > k.cy {
                    let want = 1.5 * k.fy / (y as f32 - k.cy);
                    assert!((d - want).abs() <= 1e-5 * want, "({x}, {y}): {d} vs {want}");
                } else {
                    assert_eq!(d, 0.0);
                }
            }
        }
        // Lit floor in [0, 1]; sky above with its own colour.
        assert!((f.rgb.get(0, 40, 50) - 0.5 * (0.3 + 0.7 * (1.0 / 1.0770330f32))).abs() < 0.06);

        let mut wall = Scene::new(
            Light::Point {
                position: [0.0, 1.5, 1.0],
                intensity: 1.0,
            },
            0.3,
        );
        wall.add(&[(
            Shape::Plane {
                normal: [0.0, 0.0, 1.0],
                offset: 4.0,
            },
            Material::solid([0.5; 3]),
        )])
        .unwrap();
        let cam = Camera {
            position: [0.0, 1.5, 0.0],
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            roll_deg: 0.0,
        };
        let f = wall
            .render(
                &View {
                    camera: cam,
                    ..view
                },
                Some(&LidarSpec::parse("y=0.2").unwrap()),
                false,
                &mut Rng::new(0),
            )
            .unwrap();
        assert!(f.depth.data().iter().all(|&d| (d - 4.0).abs() < 1e-5));
        // The LIDAR 0.2 m below the camera: its plane meets the wall on row cy + fy * 0.2 / 4 = 32.5,
        // i.e. pixel rows 32 or 33, every return at 4 m.
        let sparse = f.sparse.unwrap();
        assert!(sparse.count_valid() > 40);
        for y in 0..60 {
            for x in 0..80 {
                let d = sparse.get(x, y);
                if d > 0.0 {
                    assert!(y == 32 || y == 33, "row {y}");
                    assert!((d - 4.0).abs() < 1e-4);
                }
            }
        }
    }

    #[test]
    fn yawed_and_pitched_camera_sees_the_plane_it_should() {
        // Looking down 90 degrees at a floor 2 m below: depth 2 everywhere.
        let k = Intrinsics {
            fx: 40.0,
            fy: 40.0,
            cx: 19.5,
            cy: 14.5,
        };
        let cam = Camera {
            position: [1.0, 2.0, 3.0],
            yaw_deg: 37.0,
            pitch_deg: 90.0,
            roll_deg: 0.0,
        };
        let mut scene = Scene::new(
            Light::Sun {
                direction: [0.0, 1.0, 0.0],
                intensity: 1.0,
            },
            0.3,
        );
        scene
            .add(&[(
                Shape::Plane {
                    normal: [0.0, 1.0, 0.0],
                    offset: 0.0,
                },
                Material::solid([0.5; 3]),
            )])
            .unwrap();
        let f = scene
            .render(
                &View {
                    camera: cam,
                    intrinsics: k,
                    width: 40,
                    height: 30,
                },
                None,
                false,
                &mut Rng::new(0),
            )
            .unwrap();
        assert!(
            f.depth.data().iter().all(|&d| (d - 2.0).abs() < 1e-4),
            "{:?}",
            &f.depth.data()[..4]
        );
    }

    #[test]
    fn lidar_points_lie_on_the_rendered_surfaces() {
        for kind in SceneKind::ALL {
            let mut cfg = SynthConfig::new(kind, 160, 120, 7);
            cfg.lidar = LidarSpec::parse(&format!(
                "{},noise=0",
                kind.lidar().to_spec().replace("noise=0.03,", "")
            ))
            .unwrap();
            let mut total = 0;
            for i in 0..8 {
                let s = render(&cfg, i);
                let sparse = s.sparse.unwrap();
                for (sv, dv) in sparse.data().iter().zip(s.depth.data()) {
                    if *sv > 0.0 {
                        total += 1;
                        assert!(
                            *dv > 0.0 && (sv - dv).abs() <= 0.02 * dv + 1e-4,
                            "{kind} frame {i}: {sv} vs {dv}"
                        );
                    }
                }
            }
            assert!(total > 100, "{kind}: {total} points in 8 frames");
        }
    }

    #[test]
    fn parallax_drops_hidden_returns_in_a_scene() {
        // A box in front of a wall, LIDAR 0.5 m right of and 0.3 m below the camera: without the
        // occlusion check some returns would be wall points behind the box.
        let k = Intrinsics {
            fx: 60.0,
            fy: 60.0,
            cx: 39.5,
            cy: 29.5,
        };
        let mut scene = Scene::new(
            Light::Sun {
                direction: [0.0, 1.0, -1.0],
                intensity: 1.0,
            },
            0.3,
        );
        let m = Material::solid([0.5; 3]);
        scene
            .add(&[(
                Shape::Plane {
                    normal: [0.0, 0.0, 1.0],
                    offset: 6.0,
                },
                m,
            )])
            .unwrap();
        scene
            .add(&[(
                Shape::Box {
                    centre: [0.0, 1.0, 2.5],
                    half: [0.5, 1.0, 0.3],
                    yaw_deg: 0.0,
                    pitch_deg: 0.0,
                },
                m,
            )])
            .unwrap();
        let cam = Camera {
            position: [0.0, 1.0, 0.0],
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            roll_deg: 0.0,
        };
        let view = View {
            camera: cam,
            intrinsics: k,
            width: 80,
            height: 60,
        };
        let spec = LidarSpec::parse("x=0.5,y=0.3").unwrap();
        let f = scene
            .render(&view, Some(&spec), false, &mut Rng::new(0))
            .unwrap();
        let points = crate::lidar::scan(&spec, &scene.caster(&cam), &mut Rng::new(0));
        let raw = crate::lidar::project(
            &points,
            &k,
            80,
            60,
            None,
            crate::lidar::Tolerance::for_spec(&spec),
        )
        .unwrap();
        let hidden = raw
            .data()
            .iter()
            .zip(f.depth.data())
            .filter(|(r, d)| **r > **d * 1.02)
            .count();
        assert!(hidden >= 2, "{hidden}");
        let sparse = f.sparse.unwrap();
        assert!(sparse.count_valid() > 20);
        assert!(
            sparse
                .data()
                .iter()
                .zip(f.depth.data())
                .all(|(s, d)| *s == 0.0 || (s - d).abs() <= 0.02 * d)
        );
    }

    #[test]
    fn splits_are_by_scene_and_disjoint() {
        let cfg = SynthConfig::new(SceneKind::Indoor, 32, 24, 5);
        let n = 400;
        let mut val_scenes = std::collections::BTreeSet::new();
        let mut train_scenes = std::collections::BTreeSet::new();
        for i in 0..n {
            match cfg.split(i) {
                Split::Val => val_scenes.insert(i / FRAMES_PER_SCENE),
                Split::Train => train_scenes.insert(i / FRAMES_PER_SCENE),
            };
        }
        assert!(val_scenes.is_disjoint(&train_scenes));
        // 100 scenes at 20%: between 8 and 35 in val.
        assert!((8..=35).contains(&val_scenes.len()), "{}", val_scenes.len());
        let none = SynthConfig {
            val_fraction: 0.0,
            ..cfg.clone()
        };
        assert!((0..n).all(|i| none.split(i) == Split::Train));
        assert!(
            SynthConfig {
                val_fraction: 1.5,
                ..cfg
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn write_dataset_counts_and_is_byte_identical() {
        let cfg = SynthConfig {
            val_fraction: 0.5,
            ..SynthConfig::new(SceneKind::Outdoor, 64, 32, 11)
        };
        let count = 12;
        let a = tempfile::tempdir().unwrap();
        let b = tempfile::tempdir().unwrap();
        let seen = std::sync::atomic::AtomicUsize::new(0);
        let progress = |_i: usize| {
            seen.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        };
        let ma = write_dataset(&cfg, count, a.path(), &progress).unwrap();
        let mb = write_dataset(&cfg, count, b.path(), &|_| {}).unwrap();
        assert_eq!(seen.into_inner(), count);
        assert_eq!(ma.train + ma.val, count);
        let val = (0..count).filter(|&i| cfg.split(i) == Split::Val).count();
        assert_eq!(ma.val, val);
        assert_eq!((ma.width, ma.height, ma.seed), (64, 32, Some(11)));
        assert_eq!(ma.kind, "synthetic-outdoor");
        // The folder reads back through the data engineer's reader with the same frame count.
        let back = crate::data::folder::Manifest::read(a.path()).unwrap();
        assert_eq!(back, ma);
        assert_eq!(
            ma.lidar.as_deref(),
            Some(LidarSpec::outdoor().to_spec().as_str())
        );
        assert_eq!(ma, mb);
        // Every file of the first set exists with the same bytes in the second.
        let mut files = 0;
        let mut stack = vec![a.path().to_path_buf()];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    let rel = p.strip_prefix(a.path()).unwrap();
                    assert_eq!(
                        std::fs::read(&p).unwrap(),
                        std::fs::read(b.path().join(rel)).unwrap(),
                        "{}",
                        rel.display()
                    );
                    files += 1;
                }
            }
        }
        assert!(files >= 3 * count, "{files} files");
    }

    #[test]
    #[ignore = "measurement: cargo test --release --lib synth:: -- --ignored --nocapture"]
    fn measure_frames_per_second() {
        for kind in SceneKind::ALL {
            let _ = bench(kind, 320, 240, 8).unwrap();
            let fps = bench(kind, 320, 240, 200).unwrap();
            println!(
                "synth {kind} 240x320: {fps:.1} frames/s on {} threads",
                rayon::current_num_threads()
            );
        }
    }
}
