//! Endless synthetic training data: `synth:KIND[,key=value...]` as a dataset spec renders fresh
//! frames in the loader's workers instead of reading files, so a long run never sees the same
//! frame twice.
//!
//! Training frame `i` of epoch `e` is frame `e * frames + i` of the train stream; val frames are
//! the first `val` frames of a stream of their own (other scenes, fixed across epochs). Every
//! frame is a pure function of (seed, split, frame number), so a killed run resumes on exactly
//! the frames it would have seen.
//!
//! With `randomize=1` (the default) each frame also gets its own camera and sensor, drawn around
//! the kind's preset (domain randomisation, for transfer to real cameras): focal length (train
//! only: val frames keep the nominal camera), LIDAR mount height, pitch and roll, and the image's
//! exposure, gamma, white balance, vignetting, blur and noise. `jpeg=P` (off unless asked, so
//! the streams of earlier recipes stay as they were) saves that share of the frames as JPEG and
//! decodes them again, at a quality drawn per frame. The scene generator's realism rules are
//! untouched.

use super::holes::{HoleModel, cut_holes};
use super::textures::TextureMode;
use crate::data::{Dataset, Split};
use crate::error::{Error, Result};
use crate::image::{Rgb, Sample, Size};
use crate::rng::Rng;
use crate::synth::{
    CameraRange, Lighting, RoomRange, SceneKind, SynthConfig, parse_count_range, parse_range,
    try_render,
};

/// The spec prefix of synthetic datasets.
pub const PREFIX: &str = "synth:";

/// Frames per training epoch unless `frames=N` says otherwise.
pub const DEFAULT_EPOCH_FRAMES: usize = 8000;
/// Val frames unless `val=N` says otherwise.
pub const DEFAULT_VAL_FRAMES: usize = 240;

/// Streams of the splits: val scenes never appear in train.
const VAL_STREAM: u64 = 0x5641_4c5f_5354_524d;
/// The stream of each frame's randomised camera and sensor.
const RANDOMIZE_STREAM: u64 = 0x4452_5f43_414d_4552;
/// The stream of the JPEG draws: its own, so `jpeg=0` leaves every other draw as it was.
const JPEG_STREAM: u64 = 0x4a50_4547_5f51_5541;
/// The stream of the ground-truth holes (`holes=P`): its own, as the JPEG draws'.
const HOLES_STREAM: u64 = 0x484f_4c45_535f_4b4e;
/// JPEG quality drawn uniformly in this range (the `image` crate's libjpeg-style scale):
/// webcams' MJPEG and ROS image_transport (default 80) sit inside it.
pub const JPEG_QUALITY: (u8, u8) = (40, 95);

/// A parsed `synth:` spec.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthSpec {
    /// Scene kind.
    pub kind: SceneKind,
    /// Frame height, pixels.
    pub height: usize,
    /// Frame width, pixels.
    pub width: usize,
    /// Seed of the streams.
    pub seed: u64,
    /// Training frames per epoch.
    pub frames: usize,
    /// Val frames.
    pub val: usize,
    /// Domain randomisation on.
    pub randomize: bool,
    /// The range camera poses are drawn from (indoor; `height=LOW..HIGH`, `pitch=LOW..HIGH`).
    pub camera: CameraRange,
    /// The rooms' sides and furniture (indoor; `room=LOW..HIGH` metres, `furniture=LOW..HIGH`
    /// pieces; [`RoomRange`]).
    pub room: RoomRange,
    /// Share of the frames saved as JPEG and decoded again (`jpeg=P`, 0 to 1; default 0).
    pub jpeg: f64,
    /// The surfaces' textures (`textures=procedural|photo|mixed`; default procedural).
    pub textures: TextureMode,
    /// The rooms' light (`lighting=preset|varied`; default preset; [`Lighting`]).
    pub lighting: Lighting,
    /// Share of the frames whose ground truth has a structured-light camera's holes (`holes=P`,
    /// 0 to 1, rooms only; default 0; [`super::holes`]).
    pub holes: f64,
    /// Colour rays a pixel side (`supersample=N`, 1 to 4; default 1; [`SynthConfig::supersample`]).
    pub supersample: usize,
}

impl SynthSpec {
    /// True when `spec` names synthetic data (starts with `synth:`).
    pub fn is_synth(spec: &str) -> bool {
        spec.trim().starts_with(PREFIX)
    }

    /// Parses `synth:KIND[,size=HxW][,seed=S][,frames=N][,val=N][,randomize=0|1][,jpeg=P]
    /// [,textures=MODE][,supersample=N]` and, for rooms, `[,height=LOW..HIGH][,pitch=LOW..HIGH]
    /// [,room=LOW..HIGH][,furniture=LOW..HIGH][,lighting=MODE][,holes=P]` (the camera's height
    /// in metres and pitch in degrees down, [`CameraRange`]; the main room's sides in metres and
    /// the pieces of furniture tried, [`RoomRange`]; [`Lighting`]; the share of frames with
    /// sensor holes in the ground truth). The size defaults to the kind's training size (indoor
    /// 96x128, outdoor 80x256).
    ///
    /// # Errors
    /// [`Error::Spec`] naming the field for an unknown kind or key, or a bad value.
    pub fn parse(spec: &str) -> Result<SynthSpec> {
        let body = spec
            .trim()
            .strip_prefix(PREFIX)
            .ok_or_else(|| Error::spec(spec, "synth", "expected synth:KIND[,key=value...]"))?;
        let mut parts = body.split(',');
        let kind: SceneKind = parts.next().unwrap_or("").parse()?;
        let Size { height, width } = default_size(kind);
        let mut s = SynthSpec {
            kind,
            height,
            width,
            seed: 1,
            frames: DEFAULT_EPOCH_FRAMES,
            val: DEFAULT_VAL_FRAMES,
            randomize: true,
            camera: CameraRange::INDOOR,
            room: RoomRange::INDOOR,
            jpeg: 0.0,
            textures: TextureMode::Procedural,
            lighting: Lighting::Preset,
            holes: 0.0,
            supersample: 1,
        };
        for part in parts {
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| Error::spec(spec, part, "expected key=value"))?;
            let (key, value) = (key.trim(), value.trim());
            let count = |field: &str| -> Result<usize> {
                match value.parse::<usize>() {
                    Ok(n) if (1..=100_000_000).contains(&n) => Ok(n),
                    _ => Err(Error::spec(
                        spec,
                        field,
                        "expected a count in 1..=100000000",
                    )),
                }
            };
            match key {
                "size" => {
                    let Size {
                        height: h,
                        width: w,
                    } = crate::data::parse_size(value)?;
                    if h > 4096 || w > 4096 {
                        return Err(Error::spec(spec, "size", "at most 4096 per side"));
                    }
                    (s.height, s.width) = (h, w);
                }
                "seed" => {
                    s.seed = value
                        .parse()
                        .map_err(|_| Error::spec(spec, "seed", "expected a whole number"))?
                }
                "frames" => s.frames = count("frames")?,
                "val" => s.val = count("val")?,
                "randomize" => {
                    s.randomize = match value {
                        "1" | "true" | "on" => true,
                        "0" | "false" | "off" => false,
                        _ => return Err(Error::spec(spec, "randomize", "expected 0 or 1")),
                    }
                }
                "jpeg" => {
                    s.jpeg = match value.parse::<f64>() {
                        Ok(p) if (0.0..=1.0).contains(&p) => p,
                        _ => return Err(Error::spec(spec, "jpeg", "expected a share in 0..=1")),
                    }
                }
                "lighting" => {
                    s.lighting = Lighting::parse(value)
                        .map_err(|e| Error::spec(spec, "lighting", e.to_string()))?
                }
                "holes" => {
                    s.holes = match value.parse::<f64>() {
                        Ok(p) if (0.0..=1.0).contains(&p) => p,
                        _ => return Err(Error::spec(spec, "holes", "expected a share in 0..=1")),
                    }
                }
                "textures" => {
                    s.textures = TextureMode::parse(value)
                        .map_err(|e| Error::spec(spec, "textures", e.to_string()))?
                }
                "supersample" => {
                    s.supersample = match value.parse::<usize>() {
                        Ok(n) if (1..=crate::synth::scene::MAX_SAMPLES).contains(&n) => n,
                        _ => {
                            return Err(Error::spec(
                                spec,
                                "supersample",
                                "expected rays a pixel side, 1 to 4",
                            ));
                        }
                    }
                }
                "height" => s.camera.height = parse_range(value, "height")?,
                "pitch" => s.camera.pitch = parse_range(value, "pitch")?,
                "room" => s.room.side = parse_range(value, "room")?,
                "furniture" => s.room.furniture = parse_count_range(value, "furniture")?,
                _ => {
                    return Err(Error::spec(
                        spec,
                        key,
                        "unknown key (expected size, seed, frames, val, randomize, jpeg, textures, supersample, height, pitch, room, furniture, lighting, holes)",
                    ));
                }
            }
        }
        s.camera
            .validate_for(kind)
            .map_err(|e| Error::spec(spec, "camera", e.to_string()))?;
        s.room
            .validate_for(kind)
            .map_err(|e| Error::spec(spec, "room", e.to_string()))?;
        if !s.lighting.is_preset() && kind != SceneKind::Indoor {
            return Err(Error::spec(
                spec,
                "lighting",
                "rooms only (streets are lit by the sun)",
            ));
        }
        if s.holes > 0.0 && kind != SceneKind::Indoor {
            return Err(Error::spec(
                spec,
                "holes",
                "rooms only (the holes of a structured-light camera; streets' ground truth is a LIDAR's)",
            ));
        }
        Ok(s)
    }
}

/// The training size of each kind: the shipped models' frames.
pub fn default_size(kind: SceneKind) -> Size {
    match kind {
        SceneKind::Indoor => Size::new(96, 128),
        SceneKind::Outdoor => Size::new(80, 256),
    }
}

/// Synthetic frames rendered on demand ([`Dataset::get_in_epoch`] gives fresh training frames
/// every epoch).
pub struct SynthDataset {
    spec: SynthSpec,
    split: Split,
    base: SynthConfig,
}

impl SynthDataset {
    /// The `split` of the synthetic data of `spec`.
    ///
    /// # Errors
    /// As [`SynthSpec::parse`].
    pub fn open(spec: &str, split: Split) -> Result<Self> {
        let spec = SynthSpec::parse(spec)?;
        let seed = match split {
            Split::Train => spec.seed,
            Split::Val => spec.seed ^ VAL_STREAM,
        };
        let mut base = SynthConfig::new(spec.kind, spec.width, spec.height, seed);
        // Splits come from separate streams here, not from the scene hash.
        base.val_fraction = 0.0;
        base.camera = spec.camera;
        base.room = spec.room;
        base.textures = spec.textures;
        base.lighting = spec.lighting;
        base.supersample = spec.supersample;
        base.validate()?;
        Ok(SynthDataset { spec, split, base })
    }

    /// The parsed spec.
    pub fn spec(&self) -> &SynthSpec {
        &self.spec
    }

    /// Frame number `n` of this split's stream.
    pub fn frame(&self, n: usize) -> Result<Sample> {
        let mut cfg = self.base.clone();
        let mut rng = Rng::fork(self.base.seed ^ RANDOMIZE_STREAM, n as u64);
        if self.spec.randomize {
            randomize_camera(&mut cfg, &mut rng);
            // Val frames keep the nominal focal length: they define the pixel scale a network
            // trained here records (and scale-aware inference runs at).
            if self.split == Split::Val {
                cfg.focal_scale = 1.0;
            }
        }
        let mut sample = try_render(&cfg, n)?;
        if self.spec.holes > 0.0 {
            // On the rendered colours, before the camera's exposure: what the infrared sees.
            let mut rng = Rng::fork(self.base.seed ^ HOLES_STREAM, n as u64);
            if rng.uniform() < self.spec.holes {
                let model = HoleModel::draw(&mut rng);
                cut_holes(&mut sample.depth, &sample.rgb, sample.intrinsics.fx, &model);
            }
        }
        if self.spec.randomize {
            randomize_image(&mut sample.rgb, &mut rng);
        }
        if self.spec.jpeg > 0.0 {
            let mut rng = Rng::fork(self.base.seed ^ JPEG_STREAM, n as u64);
            if rng.uniform() < self.spec.jpeg {
                let (lo, hi) = JPEG_QUALITY;
                let quality = lo + rng.below(usize::from(hi - lo) + 1) as u8;
                jpeg_round_trip(&mut sample.rgb, quality)?;
            }
        }
        sample.id = format!("{}_{}", self.split.dir_name(), sample.id);
        Ok(sample)
    }
}

impl Dataset for SynthDataset {
    fn len(&self) -> usize {
        match self.split {
            Split::Train => self.spec.frames,
            Split::Val => self.spec.val,
        }
    }

    fn get(&self, index: usize) -> Result<Sample> {
        self.frame(index)
    }

    fn get_in_epoch(&self, epoch: usize, index: usize) -> Result<Sample> {
        match self.split {
            Split::Train => {
                self.frame(epoch.saturating_mul(self.spec.frames).saturating_add(index))
            }
            Split::Val => self.frame(index),
        }
    }

    fn has_sparse(&self) -> bool {
        true
    }

    fn describe(&self) -> String {
        let s = &self.spec;
        format!(
            "synth:{} {} ({} frames{} at {}x{}, seed {}, randomize {})",
            s.kind,
            self.split.dir_name(),
            self.len(),
            if self.split == Split::Train {
                " per epoch, fresh every epoch"
            } else {
                ""
            },
            s.height,
            s.width,
            s.seed,
            u8::from(s.randomize)
        ) + &if s.textures.is_procedural() {
            String::new()
        } else {
            format!(", textures {}", s.textures.name())
        } + &if s.lighting.is_preset() {
            String::new()
        } else {
            format!(", lighting {}", s.lighting.name())
        } + &if s.supersample > 1 {
            format!(", supersampled {0}x{0}", s.supersample)
        } else {
            String::new()
        } + &if s.holes > 0.0 {
            format!(", holes {}", s.holes)
        } else {
            String::new()
        } + &if s.jpeg > 0.0 {
            format!(", jpeg {}", s.jpeg)
        } else {
            String::new()
        } + &if s.camera.is_preset() {
            String::new()
        } else {
            format!(
                ", camera {}-{} m high, pitch {}..{} deg",
                s.camera.height.0, s.camera.height.1, s.camera.pitch.0, s.camera.pitch.1
            )
        } + &if s.room.is_preset() {
            String::new()
        } else {
            format!(
                ", rooms {}-{} m a side with {}-{} pieces",
                s.room.side.0, s.room.side.1, s.room.furniture.0, s.room.furniture.1
            )
        }
    }
}

/// Draws the frame's camera and LIDAR mount around the preset: focal length x e^U(-0.15, 0.15)
/// (0.86-1.16, geometric mean 1: a horizontal field of view of 54-73 degrees for the indoor
/// camera's 63), each plane's mount height
/// +U(-0.08, 0.12) m (below the camera is positive), pitch +U(-2, 2) deg, roll +U(-1, 1) deg.
pub fn randomize_camera(cfg: &mut SynthConfig, rng: &mut Rng) {
    cfg.focal_scale = rng.range(-0.15, 0.15).exp() as f32;
    for p in &mut cfg.lidar.planes {
        p.offset[1] += rng.range(-0.08, 0.12) as f32;
        p.pitch_deg += rng.range(-2.0, 2.0) as f32;
        p.roll_deg += rng.range(-1.0, 1.0) as f32;
    }
}

/// Photometric domain randomisation, in the order a camera applies it: white balance (each
/// channel x e^U(-0.15, 0.15)), exposure (x e^U(-0.5, 0.4)), gamma (e^U(-0.2, 0.2)), vignetting
/// (half the frames, 1 - k r^2 with k in U(0, 0.4), r = 1 at the corners), optics blur (a third of
/// the frames, 3x3 binomial), then sensor noise (Gaussian sigma U(0, 0.02) plus shot noise up to
/// 0.03 sqrt(v)); values clamped to [0, 1].
pub fn randomize_image(rgb: &mut Rgb, rng: &mut Rng) {
    let (w, h) = (rgb.width(), rgb.height());
    let plane = w * h;
    let gains: [f32; 3] = std::array::from_fn(|_| rng.range(-0.15, 0.15).exp() as f32);
    let exposure = rng.range(-0.5, 0.4).exp() as f32;
    let gamma = rng.range(-0.2, 0.2).exp() as f32;
    let vignette = if rng.uniform() < 0.5 {
        rng.range(0.0, 0.4) as f32
    } else {
        0.0
    };
    let blur = rng.uniform() < 1.0 / 3.0;
    let read_noise = rng.range(0.0, 0.02) as f32;
    let shot_noise = rng.range(0.0, 0.03) as f32;
    let (cx, cy) = ((w as f32 - 1.0) / 2.0, (h as f32 - 1.0) / 2.0);
    let r2_corner = (cx * cx + cy * cy).max(1e-6);
    for c in 0..3 {
        let channel = &mut rgb.data_mut()[c * plane..(c + 1) * plane];
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f32 - cx, y as f32 - cy);
                let v = &mut channel[y * w + x];
                let lit = (*v * gains[c] * exposure).clamp(0.0, 1.0).powf(gamma);
                *v = lit * (1.0 - vignette * (dx * dx + dy * dy) / r2_corner);
            }
        }
        if blur {
            binomial_blur(channel, w, h);
        }
        for v in channel.iter_mut() {
            let sigma = read_noise + shot_noise * v.max(0.0).sqrt();
            *v = (*v + sigma * rng.normal() as f32).clamp(0.0, 1.0);
        }
    }
}

/// Saves the image as a JPEG of `quality` (1-100) and decodes it again: the blocks, ringing and
/// chroma loss of a compressed camera stream, last in the chain as in a camera. The image comes
/// back quantised to 8 bits, as every real frame is.
pub fn jpeg_round_trip(rgb: &mut Rgb, quality: u8) -> Result<()> {
    let (w, h) = (rgb.width(), rgb.height());
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality.clamp(1, 100))
        .encode(
            &rgb.to_rgb8(),
            w as u32,
            h as u32,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| Error::Invalid(format!("jpeg encode of a {w}x{h} frame: {e}")))?;
    let decoded = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
        .map_err(|e| Error::Invalid(format!("jpeg decode of a {w}x{h} frame: {e}")))?;
    *rgb = Rgb::from_rgb8(w, h, decoded.to_rgb8().as_raw())?;
    Ok(())
}

/// A 3x3 binomial blur ([1 2 1] / 4 each way), edges clamped.
fn binomial_blur(channel: &mut [f32], w: usize, h: usize) {
    let src = channel.to_vec();
    let at = |x: usize, y: usize| src[y * w + x];
    let mut rows = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let (l, r) = (x.saturating_sub(1), (x + 1).min(w - 1));
            rows[y * w + x] = 0.25 * at(l, y) + 0.5 * at(x, y) + 0.25 * at(r, y);
        }
    }
    for y in 0..h {
        let (u, d) = (y.saturating_sub(1), (y + 1).min(h - 1));
        for x in 0..w {
            channel[y * w + x] =
                0.25 * rows[u * w + x] + 0.5 * rows[y * w + x] + 0.25 * rows[d * w + x];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_with_defaults_and_name_bad_fields() {
        let s = SynthSpec::parse("synth:indoor").unwrap();
        assert_eq!(
            (s.kind, s.height, s.width, s.seed),
            (SceneKind::Indoor, 96, 128, 1)
        );
        assert_eq!(
            (s.frames, s.val, s.randomize),
            (DEFAULT_EPOCH_FRAMES, DEFAULT_VAL_FRAMES, true)
        );
        let s = SynthSpec::parse("synth:outdoor,size=40x120,seed=7,frames=16,val=4,randomize=0")
            .unwrap();
        assert_eq!(
            (
                s.kind,
                s.height,
                s.width,
                s.seed,
                s.frames,
                s.val,
                s.randomize
            ),
            (SceneKind::Outdoor, 40, 120, 7, 16, 4, false)
        );
        for (bad, field) in [
            ("synth:garden", "kind"),
            ("synth:indoor,size=0x5", "height"),
            ("synth:indoor,frames=0", "frames"),
            ("synth:indoor,colour=1", "colour"),
            ("synth:indoor,randomize=2", "randomize"),
            ("synth:indoor,seed", "seed"),
            ("synth:indoor,height=2..1", "camera"),
            ("synth:indoor,height=1.2", "height"),
            ("synth:indoor,pitch=a..b", "pitch"),
            ("synth:indoor,pitch=-90..10", "camera"),
            ("synth:outdoor,height=1..2", "height"),
            ("synth:indoor,jpeg=1.5", "jpeg"),
            ("synth:indoor,jpeg=-0.1", "jpeg"),
            ("synth:indoor,jpeg=often", "jpeg"),
            ("synth:indoor,holes=1.5", "holes"),
            ("synth:outdoor,holes=0.5", "holes"),
            ("synth:indoor,lighting=dim", "lighting"),
            ("synth:outdoor,lighting=varied", "lighting"),
            ("synth:indoor,supersample=0", "supersample"),
            ("synth:outdoor,supersample=5", "supersample"),
            ("synth:outdoor,supersample=two", "supersample"),
        ] {
            let e = SynthSpec::parse(bad).unwrap_err().to_string();
            assert!(e.contains(field), "{bad}: {e}");
        }
        assert!(SynthSpec::is_synth("synth:indoor") && !SynthSpec::is_synth("data/synth"));
        assert_eq!(SynthSpec::parse("synth:indoor").unwrap().jpeg, 0.0);
        assert_eq!(
            SynthSpec::parse("synth:indoor,jpeg=0.25").unwrap().jpeg,
            0.25
        );
    }

    /// Mean absolute difference of two images of one size.
    fn mean_abs_diff(a: &Rgb, b: &Rgb) -> f32 {
        let n = a.data().len() as f32;
        a.data()
            .iter()
            .zip(b.data())
            .map(|(x, y)| (x - y).abs())
            .sum::<f32>()
            / n
    }

    #[test]
    fn jpeg_round_trip_loses_more_at_lower_quality_and_keeps_the_frame() {
        // A smooth gradient with a sharp square: JPEG keeps the one, rings around the other.
        let (w, h) = (48, 32);
        let mut img = Rgb::zeros(w, h);
        for y in 0..h {
            for x in 0..w {
                let edge = if (16..32).contains(&x) && (8..24).contains(&y) {
                    0.5
                } else {
                    0.0
                };
                img.set(0, x, y, 0.2 + 0.3 * x as f32 / w as f32 + edge);
                img.set(1, x, y, 0.6 - 0.4 * y as f32 / h as f32);
                img.set(2, x, y, 0.4 + edge * 0.8);
            }
        }
        let errors: Vec<f32> = [95u8, 60, 10]
            .iter()
            .map(|&q| {
                let mut out = img.clone();
                jpeg_round_trip(&mut out, q).unwrap();
                assert_eq!((out.width(), out.height()), (w, h));
                assert!(out.data().iter().all(|v| (0.0..=1.0).contains(v)));
                mean_abs_diff(&out, &img)
            })
            .collect();
        // 8-bit rounding alone is at most 0.002; quality 95 adds little, 10 a lot.
        assert!(errors[0] > 0.0 && errors[0] < 0.02, "{errors:?}");
        assert!(errors[0] < errors[1] && errors[1] < errors[2], "{errors:?}");
        assert!(errors[2] > 2.0 * errors[0], "{errors:?}");
    }

    #[test]
    fn jpeg_share_touches_only_the_image_of_about_that_share_of_frames() {
        let plain = SynthDataset::open("synth:indoor,size=24x32,seed=4", Split::Train).unwrap();
        let all =
            SynthDataset::open("synth:indoor,size=24x32,seed=4,jpeg=1", Split::Train).unwrap();
        let half =
            SynthDataset::open("synth:indoor,size=24x32,seed=4,jpeg=0.5", Split::Train).unwrap();
        let mut compressed = 0;
        for n in 0..24 {
            let (p, a, h) = (
                plain.frame(n).unwrap(),
                all.frame(n).unwrap(),
                half.frame(n).unwrap(),
            );
            // Depth, sparse points and every other draw stay as they were without JPEG.
            assert_eq!((&a.depth, &a.sparse), (&p.depth, &p.sparse));
            assert_eq!((&h.depth, &h.sparse), (&p.depth, &p.sparse));
            assert_ne!(a.rgb, p.rgb);
            assert!(mean_abs_diff(&a.rgb, &p.rgb) < 0.08, "frame {n}");
            // A frame of the half share is either untouched or the same JPEG as with jpeg=1.
            if h.rgb == p.rgb {
                continue;
            }
            assert_eq!(h.rgb, a.rgb, "frame {n}");
            compressed += 1;
        }
        assert!((6..=18).contains(&compressed), "{compressed} of 24");
    }

    #[test]
    fn holes_cut_only_the_ground_truth_of_about_that_share_of_frames() {
        let plain = SynthDataset::open("synth:indoor,size=48x64,seed=4", Split::Train).unwrap();
        let all =
            SynthDataset::open("synth:indoor,size=48x64,seed=4,holes=1", Split::Train).unwrap();
        let half =
            SynthDataset::open("synth:indoor,size=48x64,seed=4,holes=0.5", Split::Train).unwrap();
        assert!(all.describe().contains("holes 1"), "{}", all.describe());
        let mut cut = 0;
        for n in 0..24 {
            let (p, a, h) = (
                plain.frame(n).unwrap(),
                all.frame(n).unwrap(),
                half.frame(n).unwrap(),
            );
            // The image and the LIDAR stay as they were; the holes only remove depth.
            assert_eq!((&a.rgb, &a.sparse), (&p.rgb, &p.sparse));
            for (&with, &without) in a.depth.data().iter().zip(p.depth.data()) {
                assert!(
                    with == without || with == 0.0,
                    "frame {n}: {with} vs {without}"
                );
            }
            // Every frame of a room has edges, so some depth goes; most stays.
            let (before, after) = (p.depth.count_valid(), a.depth.count_valid());
            assert!(
                after < before && after > before / 2,
                "frame {n}: {after} of {before}"
            );
            if h.depth == p.depth {
                continue;
            }
            assert_eq!(h.depth, a.depth, "frame {n}");
            cut += 1;
        }
        assert!((6..=18).contains(&cut), "{cut} of 24");
    }

    #[test]
    fn camera_ranges_bound_every_rooms_pose_and_streets_refuse_them() {
        use crate::synth::render_frame;
        let s = SynthSpec::parse("synth:indoor,size=24x32,height=1.4..1.6,pitch=15..35").unwrap();
        assert_eq!(s.camera.height, (1.4, 1.6));
        assert_eq!(s.camera.pitch, (15.0, 35.0));
        let mut cfg = SynthConfig::new(SceneKind::Indoor, 32, 24, 3);
        cfg.camera = s.camera;
        let preset = SynthConfig::new(SceneKind::Indoor, 32, 24, 3);
        let mut outside = 0;
        for i in 0..12 {
            // The height is above the floor (y = 0), the pitch within the range.
            let pose = render_frame(&cfg, i).unwrap().1.camera;
            assert!((1.4..=1.6).contains(&pose.position[1]), "{i}: {pose:?}");
            assert!((15.0..=35.0).contains(&pose.pitch_deg), "{i}: {pose:?}");
            let free = render_frame(&preset, i).unwrap().1.camera;
            outside += usize::from(
                !(1.4..=1.6).contains(&free.position[1])
                    || !(15.0..=35.0).contains(&free.pitch_deg),
            );
        }
        assert!(
            outside >= 6,
            "the preset's poses spread wider: {outside} of 12 outside"
        );
        let spelled = SynthSpec::parse("synth:indoor,height=0.6..1.8,pitch=-10..25").unwrap();
        assert!(spelled.camera.is_preset());
        let mut street = SynthConfig::new(SceneKind::Outdoor, 32, 24, 3);
        street.camera.height = (1.0, 2.0);
        assert!(
            street
                .validate()
                .unwrap_err()
                .to_string()
                .contains("indoor")
        );
    }

    #[test]
    fn training_frames_are_fresh_each_epoch_deterministic_and_apart_from_val() {
        let spec = "synth:indoor,size=24x32,frames=3,val=2";
        let train = SynthDataset::open(spec, Split::Train).unwrap();
        let val = SynthDataset::open(spec, Split::Val).unwrap();
        assert_eq!((train.len(), val.len()), (3, 2));
        let a = train.get_in_epoch(0, 1).unwrap();
        assert_eq!(a.rgb, train.get(1).unwrap().rgb, "epoch 0 is frames 0..3");
        let again = SynthDataset::open(spec, Split::Train)
            .unwrap()
            .get_in_epoch(0, 1)
            .unwrap();
        assert_eq!(
            (a.rgb.clone(), a.depth.clone()),
            (again.rgb, again.depth),
            "deterministic"
        );
        // Epoch 1, index 1 is stream frame 4: another scene (frames 0-3 share one).
        let b = train.get_in_epoch(1, 1).unwrap();
        assert_ne!(a.depth, b.depth);
        assert_eq!(b.rgb, train.frame(4).unwrap().rgb);
        // Val is fixed across epochs and holds other scenes than train.
        assert_eq!(val.get_in_epoch(5, 0).unwrap().rgb, val.get(0).unwrap().rgb);
        assert_ne!(val.get(0).unwrap().depth, train.get(0).unwrap().depth);
        assert!(a.sparse.is_some() && a.id.starts_with("train_"));
    }

    #[test]
    fn randomisation_varies_the_camera_and_keeps_images_in_range() {
        let mut rng = Rng::new(3);
        let base = SynthConfig::new(SceneKind::Indoor, 32, 24, 1);
        let mut focals = Vec::new();
        for _ in 0..50 {
            let mut cfg = base.clone();
            randomize_camera(&mut cfg, &mut rng);
            assert!((0.86..=1.162).contains(&cfg.focal_scale));
            let p = &cfg.lidar.planes[0];
            assert!((0.02..=0.22).contains(&p.offset[1]) && p.pitch_deg.abs() <= 2.0);
            focals.push(cfg.focal_scale);
            cfg.validate().unwrap();
        }
        let spread = focals.iter().cloned().fold(f32::MIN, f32::max)
            - focals.iter().cloned().fold(f32::MAX, f32::min);
        assert!(spread > 0.2, "{spread}");
        let mut img = Rgb::new(8, 6, (0..144).map(|i| i as f32 / 143.0).collect()).unwrap();
        let before = img.clone();
        randomize_image(&mut img, &mut rng);
        assert!(img.data().iter().all(|v| (0.0..=1.0).contains(v)));
        assert_ne!(img, before);
    }

    #[test]
    fn binomial_blur_keeps_constants_and_spreads_an_impulse() {
        let mut c = vec![0.5f32; 12];
        binomial_blur(&mut c, 4, 3);
        assert!(c.iter().all(|v| (v - 0.5).abs() < 1e-6));
        let mut c = vec![0.0f32; 9];
        c[4] = 1.0;
        binomial_blur(&mut c, 3, 3);
        // Centre 0.5 * 0.5, edge neighbours 0.25 * 0.5, corners 0.25 * 0.25.
        assert!(
            (c[4] - 0.25).abs() < 1e-6
                && (c[1] - 0.125).abs() < 1e-6
                && (c[0] - 0.0625).abs() < 1e-6
        );
    }
}
