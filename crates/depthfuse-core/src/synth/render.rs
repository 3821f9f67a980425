//! Rendering frames: the scene of a frame, the camera search that keeps the camera and LIDAR in
//! free space and the view informative, and whole data sets written in the folder format.

use std::path::Path;

use rayon::prelude::*;

use super::generate;
use super::textures;
use super::{Camera, FRAMES_PER_SCENE, Frame, Lighting, Scene, SceneKind, SynthConfig, View};
use crate::data::Split;
use crate::data::folder::{FolderWriter, Manifest};
use crate::error::{Error, Result};
use crate::image::{Intrinsics, Sample};
use crate::rng::Rng;

impl SynthConfig {
    /// The scene of frame `index` (shared by the views of its scene).
    /// The scene frame `index` is seen in (a synthetic recording moves through it).
    pub(crate) fn scene_of(&self, index: usize) -> Scene {
        self.scene(index).0
    }

    pub(super) fn scene(&self, index: usize) -> (Scene, Layout) {
        let scene_no = (index / FRAMES_PER_SCENE) as u64;
        let mut rng = Rng::fork(self.seed, 2 * scene_no);
        let (mut scene, layout) = match self.kind {
            SceneKind::Indoor => {
                let (s, room) = generate::indoor(&mut rng, &self.room);
                (s, Layout::Indoor(room))
            }
            SceneKind::Outdoor => {
                let (s, street) = generate::outdoor(&mut rng);
                (s, Layout::Outdoor(street))
            }
        };
        // A stream of its own, so the procedural scene's streams stay as they were. Without a
        // bank (`validate` refuses such a config) the surfaces stay procedural.
        if let (false, Ok(bank)) = (self.textures.is_procedural(), textures::bank()) {
            let mut tex_rng = Rng::fork(self.seed ^ TEXTURE_STREAM, scene_no);
            textures::retexture(&mut scene, self.textures, bank, &mut tex_rng);
        }
        if let (Lighting::Varied, Layout::Indoor(room)) = (self.lighting, &layout) {
            let mut light_rng = Rng::fork(self.seed ^ LIGHTING_STREAM, scene_no);
            generate::vary_lighting(&mut scene, room, &mut light_rng);
        }
        (scene, layout)
    }

    /// True when the camera and every LIDAR mount lie in free space, [`SceneKind::clearance`]
    /// or more from any surface.
    pub(super) fn in_free_space(&self, scene: &Scene, camera: &Camera) -> bool {
        let need = self.kind.clearance();
        scene.clearance(camera.position) >= need
            && self
                .lidar
                .planes
                .iter()
                .all(|p| scene.clearance(camera.to_world(p.offset)) >= need)
    }
}

/// Salt of the texture stream's seed (a stream apart from the scene's, see `scene`).
const TEXTURE_STREAM: u64 = 0x7e87_0e5a_11ce_d00d;
/// Salt of the lighting stream's seed (`lighting=varied`), apart as the textures'.
const LIGHTING_STREAM: u64 = 0x11a7_5eed_0f1a_3b5d;

/// The scene-level facts the camera search draws poses from.
pub(super) enum Layout {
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
        let frame = render_pose(cfg, &scene, &view, index * POSE_TRIES + attempt)?;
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
    let frame = render_pose(cfg, &scene, &view, index * POSE_TRIES)?;
    Ok((frame, view))
}

/// The full render of one candidate pose, its noise and LIDAR drawn from stream `stream`.
fn render_pose(cfg: &SynthConfig, scene: &Scene, view: &View, stream: usize) -> Result<Frame> {
    let mut rng = Rng::fork(cfg.seed ^ 0x6e6f_6973_6500, stream as u64);
    scene.render_supersampled(
        view,
        cfg.supersample,
        Some(&cfg.lidar),
        cfg.sensor_noise,
        &mut rng,
    )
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
