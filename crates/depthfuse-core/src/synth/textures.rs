//! Real photographs and patterns as surface textures (the texture randomisation of
//! FlyingThings3D): a bank of images that `make setup` installs with a manifest of each file's
//! package and licence (`scripts/textures.py`), read once per process, and the mode that says
//! whether a scene's surfaces keep their procedural patterns, take photographs, or mix both.
//!
//! The bank is the folder `$DEPTHFUSE_TEXTURES`, else `.venv/textures` of the source tree the
//! binary was built from. It holds `textures.json` (`{"textures": [{"file", "package",
//! "licence", "kind"}]}`) and the files it names: PNG or JPEG, or GIMP patterns (`.pat`).

use super::scene::{Material, Pattern, Scene};
use crate::error::{Error, Result};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The manifest's file name inside the bank.
pub const MANIFEST: &str = "textures.json";
/// Longest side a texture is kept at (larger photographs are downsampled once on load).
const MAX_SIDE: usize = 256;

/// Which textures a scene's surfaces get.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TextureMode {
    /// The procedural patterns only (noise, wood, tiles, bricks, stripes, checks).
    #[default]
    Procedural,
    /// Every surface a photograph or pattern from the bank.
    Photo,
    /// Each surface one or the other, even odds.
    Mixed,
}

impl TextureMode {
    /// The spec name (`textures=...`).
    pub fn name(self) -> &'static str {
        match self {
            TextureMode::Procedural => "procedural",
            TextureMode::Photo => "photo",
            TextureMode::Mixed => "mixed",
        }
    }

    /// Parses a spec name.
    ///
    /// # Errors
    /// Another name.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "procedural" => Ok(TextureMode::Procedural),
            "photo" => Ok(TextureMode::Photo),
            "mixed" => Ok(TextureMode::Mixed),
            _ => Err(Error::Invalid(format!(
                "textures `{s}`: expected procedural, photo or mixed"
            ))),
        }
    }

    /// True for the procedural default (configs leave it out).
    pub fn is_procedural(&self) -> bool {
        *self == TextureMode::Procedural
    }
}

/// One entry of the manifest.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestEntry {
    /// File name inside the bank.
    pub file: String,
    /// Where it comes from (a Debian or PyPI package).
    pub package: String,
    /// Its licence.
    pub licence: String,
    /// `pattern` (a tileable texture) or `photo`.
    pub kind: String,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    textures: Vec<ManifestEntry>,
}

/// A texture, RGB values in [0, 1], row-major.
#[derive(Clone, Debug)]
pub struct Texture {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    texels: Vec<[f32; 3]>,
    /// The mean colour.
    mean: [f32; 3],
}

impl Texture {
    /// The texel under texture coordinate (u, v) (in texture repeats; the texture tiles).
    pub fn at(&self, u: f32, v: f32) -> [f32; 3] {
        let x = (u.rem_euclid(1.0) * self.width as f32) as usize;
        let y = (v.rem_euclid(1.0) * self.height as f32) as usize;
        self.texels[y.min(self.height - 1) * self.width + x.min(self.width - 1)]
    }

    /// The mean colour.
    pub fn mean(&self) -> [f32; 3] {
        self.mean
    }

    /// The texel's brightness under (u, v) over the texture's mean brightness, times `colour`,
    /// each channel at most 1: the photograph's structure and contrast in the colour of a
    /// material (the palette's), so photographed surfaces have the colour statistics of the
    /// procedural ones instead of the bank's (mostly dark, warm wood and stone). Brightness, not
    /// each channel: a channel a texture hardly has (the blue of wood) would only add noise.
    pub fn in_colour(&self, u: f32, v: f32, colour: [f32; 3]) -> [f32; 3] {
        let ratio = luma(self.at(u, v)) / luma(self.mean).max(1e-3);
        colour.map(|c| (c * ratio).min(1.0))
    }

    /// From 8-bit pixels (`channels` 1 to 4, alpha ignored) as values in [0, 1], downsampled by
    /// whole factors (box filter) until the longest side is at most [`MAX_SIDE`]. The values stay
    /// as encoded: the scene renderer's colours are display values (it applies no gamma).
    fn from_rgb8(width: usize, height: usize, channels: usize, data: &[u8]) -> Self {
        let lin = |b: u8| b as f32 / 255.0;
        let f = width.max(height).div_ceil(MAX_SIDE).max(1);
        let (w, h) = ((width / f).max(1), (height / f).max(1));
        let mut texels = vec![[0.0f32; 3]; w * h];
        for (y, row) in texels.chunks_mut(w).enumerate() {
            for (x, t) in row.iter_mut().enumerate() {
                let mut n = 0.0;
                for yy in (y * f)..((y + 1) * f).min(height) {
                    for xx in (x * f)..((x + 1) * f).min(width) {
                        let p = &data[(yy * width + xx) * channels..][..channels];
                        for (c, v) in t.iter_mut().enumerate() {
                            // Grey images give all three channels.
                            *v += lin(p[if channels >= 3 { c } else { 0 }]);
                        }
                        n += 1.0;
                    }
                }
                t.iter_mut().for_each(|v| *v /= n);
            }
        }
        let n = texels.len() as f32;
        let mut mean = [0.0f32; 3];
        for t in &texels {
            for c in 0..3 {
                mean[c] += t[c] / n;
            }
        }
        Texture {
            width: w,
            height: h,
            texels,
            mean,
        }
    }
}

/// Rec. 601 brightness.
fn luma(c: [f32; 3]) -> f32 {
    0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]
}

/// Reads a GIMP pattern (`.pat`): a big-endian header (header size, version 1, width, height,
/// bytes per pixel 1-4, magic `GPAT`, name), then the pixels.
///
/// # Errors
/// A truncated file or a header that is not a pattern's.
pub fn read_gimp_pattern(bytes: &[u8], path: &Path) -> Result<Texture> {
    let bad = |why: &str| Error::Invalid(format!("{}: not a GIMP pattern: {why}", path.display()));
    let word = |i: usize| -> Result<usize> {
        let b = bytes
            .get(4 * i..4 * i + 4)
            .ok_or_else(|| bad("truncated header"))?;
        Ok(u32::from_be_bytes(b.try_into().expect("4 bytes")) as usize)
    };
    let (header, version, width, height, channels) =
        (word(0)?, word(1)?, word(2)?, word(3)?, word(4)?);
    if bytes.get(20..24) != Some(b"GPAT") || version != 1 {
        return Err(bad("no GPAT magic or version 1"));
    }
    if !(1..=4).contains(&channels) || width == 0 || height == 0 || width > 8192 || height > 8192 {
        return Err(bad("implausible size or depth"));
    }
    let pixels = bytes
        .get(header..header + width * height * channels)
        .ok_or_else(|| bad("truncated pixels"))?;
    Ok(Texture::from_rgb8(width, height, channels, pixels))
}

/// The bank: every texture of the manifest, in its order.
#[derive(Debug)]
pub struct TextureBank {
    /// The textures.
    pub textures: Vec<Texture>,
    /// Their manifest entries.
    pub entries: Vec<ManifestEntry>,
}

impl TextureBank {
    /// Reads the bank in `dir`.
    ///
    /// # Errors
    /// No or an invalid manifest, an empty one, or a file that cannot be read or decoded,
    /// naming it.
    pub fn load(dir: &Path) -> Result<Self> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            Error::Invalid(format!(
                "{}: no texture bank ({e}); `make setup` installs it",
                path.display()
            ))
        })?;
        let manifest: Manifest = serde_json::from_str(&text)
            .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
        if manifest.textures.is_empty() {
            return Err(Error::Invalid(format!(
                "{}: lists no texture",
                path.display()
            )));
        }
        let textures = manifest
            .textures
            .iter()
            .map(|e| read_texture(&dir.join(&e.file)))
            .collect::<Result<Vec<_>>>()?;
        Ok(TextureBank {
            textures,
            entries: manifest.textures,
        })
    }
}

fn read_texture(path: &Path) -> Result<Texture> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if path.extension().is_some_and(|e| e == "pat") {
        return read_gimp_pattern(&bytes, path);
    }
    let img = ::image::load_from_memory(&bytes)
        .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?
        .to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok(Texture::from_rgb8(w, h, 3, img.as_raw()))
}

/// The bank's folder: `$DEPTHFUSE_TEXTURES`, else `.venv/textures` of the source tree.
pub fn bank_dir() -> PathBuf {
    match std::env::var_os("DEPTHFUSE_TEXTURES") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/textures"),
    }
}

static BANK: OnceLock<std::result::Result<TextureBank, String>> = OnceLock::new();

/// The bank of [`bank_dir`], read on first use and kept for the process.
///
/// # Errors
/// As [`TextureBank::load`] (the same error on every call).
pub fn bank() -> Result<&'static TextureBank> {
    BANK.get_or_init(|| TextureBank::load(&bank_dir()).map_err(|e| e.to_string()))
        .as_ref()
        .map_err(|e| Error::Invalid(e.clone()))
}

/// Gives the surfaces of `scene` bank textures under `mode`, drawing from `rng` only (the scene's
/// own streams are untouched, so the geometry is that of the procedural scene). Each retextured
/// material keeps its seed and its first colour (the palette's, [`Texture::in_colour`]) and gets
/// a random bank texture and a repeat of 0.3 to 2 m.
pub fn retexture(scene: &mut Scene, mode: TextureMode, bank: &TextureBank, rng: &mut Rng) {
    if mode.is_procedural() || bank.textures.is_empty() {
        return;
    }
    for m in scene.materials_mut() {
        if mode == TextureMode::Mixed && rng.below(2) == 0 {
            continue;
        }
        *m = photo_material(m, bank, rng);
    }
}

fn photo_material(m: &Material, bank: &TextureBank, rng: &mut Rng) -> Material {
    let texture = rng.below(bank.textures.len()) as u32;
    let size = rng.range(0.3, 2.0) as f32;
    Material {
        pattern: Pattern::Photo { texture, size },
        a: m.a,
        b: m.a,
        seed: m.seed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pattern_bytes(w: u32, h: u32, channels: u32, pixels: &[u8]) -> Vec<u8> {
        let name = b"test\0";
        let header = 24 + name.len() as u32;
        let mut b = Vec::new();
        for v in [header, 1, w, h, channels] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        b.extend_from_slice(b"GPAT");
        b.extend_from_slice(name);
        b.extend_from_slice(pixels);
        b
    }

    #[test]
    fn a_gimp_pattern_reads_as_rgb_and_tiles() {
        // 2x1: white, then grey 51 (0.2).
        let bytes = pattern_bytes(2, 1, 3, &[255, 255, 255, 51, 51, 51]);
        let t = read_gimp_pattern(&bytes, Path::new("t.pat")).unwrap();
        assert_eq!((t.width, t.height), (2, 1));
        assert_eq!(t.at(0.1, 0.0), [1.0; 3]);
        assert_eq!(t.at(0.6, 0.0), [0.2; 3]);
        // Coordinates wrap: u = 1.1 is u = 0.1, and negative ones wrap too.
        assert_eq!(t.at(1.1, 3.0), t.at(0.1, 0.0));
        assert_eq!(t.at(-0.4, 0.0), t.at(0.6, 0.0));
        // A grey pattern gives equal channels.
        let grey = read_gimp_pattern(&pattern_bytes(1, 1, 1, &[255]), Path::new("g.pat")).unwrap();
        assert_eq!(grey.at(0.0, 0.0), [1.0; 3]);
    }

    #[test]
    fn a_texture_in_a_colour_keeps_its_contrast_around_that_colour() {
        // 0.2 and 0.6 (mean 0.4): in grey 0.5 they become 0.25 and 0.75.
        let t = Texture::from_rgb8(2, 1, 1, &[51, 153]);
        let (a, b) = (t.at(0.1, 0.0)[0], t.at(0.6, 0.0)[0]);
        let (ca, cb) = (
            t.in_colour(0.1, 0.0, [0.5; 3])[0],
            t.in_colour(0.6, 0.0, [0.5; 3])[0],
        );
        assert!((ca / cb - a / b).abs() < 1e-6, "the ratio is kept");
        assert!(
            ((ca + cb) / 2.0 - 0.5).abs() < 1e-6,
            "the mean is the colour"
        );
        // Never above 1: white stays white.
        assert_eq!(t.in_colour(0.6, 0.0, [1.0; 3]), [1.0; 3]);
    }

    #[test]
    fn a_broken_pattern_is_an_error_naming_the_file() {
        let good = pattern_bytes(2, 2, 3, &[0; 12]);
        for (bytes, why) in [
            (good[..10].to_vec(), "truncated header"),
            (good[..good.len() - 1].to_vec(), "truncated pixels"),
            ([&good[..20], b"XXXX", &good[24..]].concat(), "GPAT"),
        ] {
            let e = read_gimp_pattern(&bytes, Path::new("bad.pat"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("bad.pat") && e.contains(why), "{e}");
        }
    }

    #[test]
    fn large_images_are_box_filtered_to_the_longest_side() {
        // 600 x 2 grey ramp: a factor of 3 gives 200 x 1 (the height floors at 1 row).
        let data: Vec<u8> = (0..1200).map(|i| (i % 600 / 3) as u8).collect();
        let t = Texture::from_rgb8(600, 2, 1, &data);
        assert_eq!((t.width, t.height), (200, 1));
        let m = t.mean();
        assert!(m[0] > 0.0 && m[0] == m[2]);
    }

    #[test]
    fn a_bank_without_a_manifest_says_how_to_install_it() {
        let dir = tempfile::tempdir().unwrap();
        let e = TextureBank::load(dir.path()).unwrap_err().to_string();
        assert!(
            e.contains("textures.json") && e.contains("make setup"),
            "{e}"
        );
        std::fs::write(dir.path().join(MANIFEST), "{\"textures\": []}").unwrap();
        let e = TextureBank::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("no texture"), "{e}");
    }

    #[test]
    fn modes_parse_by_name() {
        for m in [
            TextureMode::Procedural,
            TextureMode::Photo,
            TextureMode::Mixed,
        ] {
            assert_eq!(TextureMode::parse(m.name()).unwrap(), m);
        }
        assert!(TextureMode::parse("flickr").is_err());
    }
}
