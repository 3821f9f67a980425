//! Typed images and camera geometry: [`Rgb`] (planar, values in [0, 1]), [`DepthMap`] (metres,
//! 0 = invalid), pinhole [`Intrinsics`], and a dataset [`Sample`]. Sizes are checked when built;
//! PNG reading and writing (8-bit RGB, 16-bit depth at value/256 m as in KITTI) lives here so
//! every reader, writer and tool agrees on the encoding.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Metres per unit of a 16-bit depth PNG (KITTI convention).
pub const PNG16_SCALE: f32 = 256.0;

/// An image size in pixels, height first (as `HxW` on the command line: `228x304`). In JSON
/// it is `[height, width]`, as the files written before it existed have it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(from = "(usize, usize)", into = "(usize, usize)")]
pub struct Size {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
}

impl Size {
    /// `height` rows of `width` pixels.
    pub const fn new(height: usize, width: usize) -> Size {
        Size { height, width }
    }
}

impl From<(usize, usize)> for Size {
    /// From `(height, width)`.
    fn from((height, width): (usize, usize)) -> Size {
        Size { height, width }
    }
}

impl From<Size> for (usize, usize) {
    /// `(height, width)`.
    fn from(s: Size) -> (usize, usize) {
        (s.height, s.width)
    }
}

impl std::fmt::Display for Size {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.height, self.width)
    }
}

impl std::str::FromStr for Size {
    type Err = Error;

    /// Parses `HxW` (height first).
    ///
    /// # Errors
    /// [`Error::Spec`] naming `height` or `width` when a part is missing, not a number or zero.
    fn from_str(spec: &str) -> Result<Size> {
        let (h, w) = spec
            .split_once(['x', 'X'])
            .ok_or_else(|| Error::spec(spec, "size", "expected HEIGHTxWIDTH, e.g. 228x304"))?;
        let part = |s: &str, field: &str| -> Result<usize> {
            match s.trim().parse::<usize>() {
                Ok(0) => Err(Error::spec(spec, field, "must be > 0")),
                Ok(v) => Ok(v),
                Err(_) => Err(Error::spec(
                    spec,
                    field,
                    format!("`{s}` is not a whole number"),
                )),
            }
        };
        Ok(Size::new(part(h, "height")?, part(w, "width")?))
    }
}

/// An RGB image, planar (C x H x W), values in [0, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct Rgb {
    /// Width in pixels.
    width: usize,
    /// Height in pixels.
    height: usize,
    /// 3 * height * width values, channel-major.
    data: Vec<f32>,
}

/// A depth map in metres; 0 marks a pixel without depth.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthMap {
    /// Width in pixels.
    width: usize,
    /// Height in pixels.
    height: usize,
    /// height * width values, row-major.
    data: Vec<f32>,
}

/// Pinhole intrinsics in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x.
    pub fx: f32,
    /// Focal length along y.
    pub fy: f32,
    /// Principal point x.
    pub cx: f32,
    /// Principal point y.
    pub cy: f32,
}

/// One dataset frame.
#[derive(Clone, Debug)]
pub struct Sample {
    /// Camera image.
    pub rgb: Rgb,
    /// Ground-truth depth (0 = invalid).
    pub depth: DepthMap,
    /// The dataset's own sparse depth (e.g. LIDAR), if it has one.
    pub sparse: Option<DepthMap>,
    /// Camera intrinsics of this frame at its current size.
    pub intrinsics: Intrinsics,
    /// A name for reports (file stem or scene/frame).
    pub id: String,
}

/// The read side of an image type with `width`, `height` and `data` fields: the fields stay
/// private so that every image is built through its size check.
macro_rules! image_accessors {
    ($ty:ty, $data_doc:literal) => {
        impl $ty {
            /// Width in pixels.
            pub fn width(&self) -> usize {
                self.width
            }

            /// Height in pixels.
            pub fn height(&self) -> usize {
                self.height
            }

            #[doc = $data_doc]
            pub fn data(&self) -> &[f32] {
                &self.data
            }

            /// The values, to change in place (the size stays).
            pub fn data_mut(&mut self) -> &mut [f32] {
                &mut self.data
            }

            /// The values, taken out.
            pub fn into_data(self) -> Vec<f32> {
                self.data
            }

            /// Its size.
            pub fn size(&self) -> Size {
                Size::new(self.height, self.width)
            }
        }
    };
}

image_accessors!(
    Rgb,
    "The values: three planes (R, G, B) of height x width values, each row-major."
);
image_accessors!(DepthMap, "The values, height x width, row-major.");

impl Rgb {
    /// An image from planar data; fails when the length is not 3 * height * width.
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        if data.len() != 3 * width * height {
            return Err(Error::Invalid(format!(
                "rgb {width}x{height} needs {} values, got {}",
                3 * width * height,
                data.len()
            )));
        }
        Ok(Rgb {
            width,
            height,
            data,
        })
    }

    /// A black image.
    pub fn zeros(width: usize, height: usize) -> Self {
        Rgb {
            width,
            height,
            data: vec![0.0; 3 * width * height],
        }
    }

    /// Value of channel `c` at (x, y).
    #[inline]
    pub fn get(&self, c: usize, x: usize, y: usize) -> f32 {
        self.data[(c * self.height + y) * self.width + x]
    }

    /// Sets channel `c` at (x, y).
    #[inline]
    pub fn set(&mut self, c: usize, x: usize, y: usize, v: f32) {
        self.data[(c * self.height + y) * self.width + x] = v;
    }

    /// From interleaved 8-bit RGB.
    pub fn from_rgb8(width: usize, height: usize, bytes: &[u8]) -> Result<Self> {
        if bytes.len() != 3 * width * height {
            return Err(Error::Invalid(format!(
                "rgb8 {width}x{height}: got {} bytes",
                bytes.len()
            )));
        }
        let mut img = Rgb::zeros(width, height);
        for (i, px) in bytes.chunks_exact(3).enumerate() {
            for c in 0..3 {
                img.data[c * width * height + i] = px[c] as f32 / 255.0;
            }
        }
        Ok(img)
    }

    /// To interleaved 8-bit RGB (rounded, clamped).
    pub fn to_rgb8(&self) -> Vec<u8> {
        let n = self.width * self.height;
        let mut out = vec![0u8; 3 * n];
        for i in 0..n {
            for c in 0..3 {
                out[3 * i + c] = (self.data[c * n + i].clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
        out
    }

    /// Reads an 8-bit PNG (RGB, RGBA or grey are converted to RGB).
    pub fn read_png(path: &Path) -> Result<Self> {
        let img = open_image(path)?.to_rgb8();
        Rgb::from_rgb8(img.width() as usize, img.height() as usize, img.as_raw())
    }

    /// Writes an 8-bit RGB PNG atomically.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        write_png_rgb8(path, self.width, self.height, &self.to_rgb8())
    }
}

impl DepthMap {
    /// A depth map from row-major data; fails when the length is not height * width.
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        if data.len() != width * height {
            return Err(Error::Invalid(format!(
                "depth {width}x{height} needs {} values, got {}",
                width * height,
                data.len()
            )));
        }
        Ok(DepthMap {
            width,
            height,
            data,
        })
    }

    /// An all-invalid map.
    pub fn zeros(width: usize, height: usize) -> Self {
        DepthMap {
            width,
            height,
            data: vec![0.0; width * height],
        }
    }

    /// Depth at (x, y).
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Sets depth at (x, y).
    #[inline]
    pub fn set(&mut self, x: usize, y: usize, v: f32) {
        self.data[y * self.width + x] = v;
    }

    /// Number of valid (> 0) pixels.
    pub fn count_valid(&self) -> usize {
        self.data.iter().filter(|&&d| d > 0.0).count()
    }

    /// Replaces NaN, infinite and negative values by 0 (invalid); returns how many were replaced.
    pub fn sanitize(&mut self) -> usize {
        let mut bad = 0;
        for d in &mut self.data {
            if !d.is_finite() || *d < 0.0 {
                *d = 0.0;
                bad += 1;
            }
        }
        bad
    }

    /// Fails unless the map is `width` x `height`; `what` names the map in the message.
    pub fn check_size(&self, width: usize, height: usize, what: &str) -> Result<()> {
        if self.width != width || self.height != height {
            return Err(Error::Invalid(format!(
                "{what} is {}x{} but must be {width}x{height} (WxH)",
                self.width, self.height
            )));
        }
        Ok(())
    }

    /// Reads a 16-bit grey PNG at value / 256 metres (0 = invalid).
    pub fn read_png16(path: &Path) -> Result<Self> {
        let img = open_image(path)?;
        let luma = match img {
            ::image::DynamicImage::ImageLuma16(l) => l,
            other => {
                return Err(Error::format(
                    path,
                    format!("depth PNG must be 16-bit grey, found {:?}", other.color()),
                ));
            }
        };
        let (w, h) = (luma.width() as usize, luma.height() as usize);
        let data = luma
            .as_raw()
            .iter()
            .map(|&v| v as f32 / PNG16_SCALE)
            .collect();
        DepthMap::new(w, h, data)
    }

    /// Writes a 16-bit grey PNG at value / 256 metres atomically. Depths beyond the format's range
    /// (255.99 m) are clamped; invalid pixels are written as 0.
    pub fn write_png16(&self, path: &Path) -> Result<()> {
        let raw: Vec<u16> = self
            .data
            .iter()
            .map(|&d| {
                if d.is_finite() && d > 0.0 {
                    (d * PNG16_SCALE).round().clamp(0.0, 65535.0) as u16
                } else {
                    0
                }
            })
            .collect();
        let buf = ::image::ImageBuffer::<::image::Luma<u16>, Vec<u16>>::from_raw(
            self.width as u32,
            self.height as u32,
            raw,
        )
        .expect("length checked at construction");
        let mut bytes = Vec::new();
        buf.write_with_encoder(fast_png(&mut bytes))
            .map_err(|e| Error::format(path, format!("PNG encoding failed: {e}")))?;
        write_atomic(path, &bytes)
    }
}

impl Intrinsics {
    /// Intrinsics after resizing the image by (sx, sy).
    pub fn scaled(self, sx: f32, sy: f32) -> Self {
        // Pixel centres: x' + 0.5 = (x + 0.5) * s.
        Intrinsics {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
        }
    }

    /// Intrinsics after cropping with the top-left corner at (x0, y0).
    pub fn cropped(self, x0: f32, y0: f32) -> Self {
        Intrinsics {
            cx: self.cx - x0,
            cy: self.cy - y0,
            ..self
        }
    }

    /// Intrinsics after a horizontal flip of an image `width` pixels wide.
    pub fn flipped(self, width: usize) -> Self {
        Intrinsics {
            cx: width as f32 - 1.0 - self.cx,
            ..self
        }
    }

    /// As the 9 floats of a row-major 3x3 K matrix (KITTI's `intrinsics/*.txt`).
    pub fn to_matrix(self) -> [f32; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    /// From the 9 floats of a row-major 3x3 K matrix.
    pub fn from_matrix(k: &[f32]) -> Option<Self> {
        let finite = k.len() == 9 && [k[0], k[2], k[4], k[5]].iter().all(|v| v.is_finite());
        (finite && k[0] > 0.0 && k[4] > 0.0).then(|| Intrinsics {
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
        })
    }
}

/// The largest image any reader accepts, in pixels (8192 x 4096; KITTI frames are 1242 x 375):
/// a corrupt or hostile header that declares more is refused before anything is allocated.
pub const MAX_PIXELS: usize = 1 << 25;
/// The longest side any reader accepts, in pixels.
pub const MAX_SIDE: usize = 1 << 15;

/// Fails unless `width` x `height` has pixels and is within [`MAX_SIDE`] and [`MAX_PIXELS`];
/// `what` names the input in the message.
pub fn check_declared_size(width: usize, height: usize, what: &Path) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(Error::format(
            what,
            format!("declares {width}x{height}: no pixels"),
        ));
    }
    if width > MAX_SIDE || height > MAX_SIDE || width.saturating_mul(height) > MAX_PIXELS {
        return Err(Error::format(
            what,
            format!(
                "declares {width}x{height} pixels, more than the {MAX_PIXELS} (sides up to {MAX_SIDE}) \
                 this reader accepts"
            ),
        ));
    }
    Ok(())
}

fn open_image(path: &Path) -> Result<::image::DynamicImage> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let bad = |e: ::image::ImageError| Error::format(path, format!("not a readable PNG: {e}"));
    let mut reader =
        ::image::ImageReader::with_format(std::io::Cursor::new(&bytes), ::image::ImageFormat::Png);
    let mut limits = ::image::Limits::default();
    limits.max_image_width = Some(MAX_SIDE as u32);
    limits.max_image_height = Some(MAX_SIDE as u32);
    // RGBA at 16 bits is the widest PNG pixel.
    limits.max_alloc = Some(8 * MAX_PIXELS as u64);
    reader.limits(limits);
    let img = reader.decode().map_err(bad)?;
    check_declared_size(img.width() as usize, img.height() as usize, path)?;
    Ok(img)
}

/// Writes interleaved 8-bit RGB as PNG atomically.
pub fn write_png_rgb8(path: &Path, width: usize, height: usize, rgb8: &[u8]) -> Result<()> {
    let buf = ::image::RgbImage::from_raw(width as u32, height as u32, rgb8.to_vec()).ok_or_else(
        || {
            Error::Invalid(format!(
                "{width}x{height} RGB needs {} bytes, got {}",
                3 * width * height,
                rgb8.len()
            ))
        },
    )?;
    let mut bytes = Vec::new();
    buf.write_with_encoder(fast_png(&mut bytes))
        .map_err(|e| Error::format(path, format!("PNG encoding failed: {e}")))?;
    write_atomic(path, &bytes)
}

/// The PNG encoder of every writer here: fast deflate with adaptive filters, as outputs are
/// written frame by frame, often at a robot's rate.
fn fast_png(bytes: &mut Vec<u8>) -> ::image::codecs::png::PngEncoder<&mut Vec<u8>> {
    ::image::codecs::png::PngEncoder::new_with_quality(
        bytes,
        ::image::codecs::png::CompressionType::Fast,
        ::image::codecs::png::FilterType::Adaptive,
    )
}

/// The temporary sibling of `path` that atomic writers write first and rename into place
/// (`.<name>.<pid>.tmp` in the same folder, so the rename cannot cross file systems). Creates the
/// parent folder.
pub fn temp_sibling(path: &Path) -> Result<PathBuf> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let name = path
        .file_name()
        .ok_or_else(|| Error::Invalid(format!("{}: not a file path", path.display())))?;
    Ok(path.with_file_name(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename, so a crash
/// never leaves a half-written file in place of a good one. Creates the parent folder.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = temp_sibling(path)?;
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_size_reads_height_first_prints_as_it_reads_and_is_a_pair_in_json() {
        let s: Size = "228x304".parse().unwrap();
        assert_eq!((s.height, s.width), (228, 304));
        assert_eq!(s.to_string(), "228x304");
        assert_eq!(serde_json::to_string(&s).unwrap(), "[228,304]");
        assert_eq!(serde_json::from_str::<Size>("[228,304]").unwrap(), s);
        assert_eq!(DepthMap::zeros(5, 3).size(), Size::new(3, 5));
        for bad in ["228", "0x304", "228xabc"] {
            assert!(bad.parse::<Size>().is_err(), "{bad}");
        }
    }

    #[test]
    fn png16_round_trip_is_exact_on_the_256_grid() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.png");
        let d = DepthMap::new(3, 2, vec![0.0, 1.0 / 256.0, 2.5, 10.0, 255.0, 0.0]).unwrap();
        d.write_png16(&p).unwrap();
        assert_eq!(DepthMap::read_png16(&p).unwrap(), d);
    }

    #[test]
    fn rgb_png_round_trip_and_wrong_kind_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.png");
        let bytes: Vec<u8> = (0..3 * 4 * 3).map(|i| (i * 7) as u8).collect();
        let img = Rgb::from_rgb8(4, 3, &bytes).unwrap();
        img.write_png(&p).unwrap();
        let back = Rgb::read_png(&p).unwrap();
        assert_eq!(back.to_rgb8(), bytes);
        // An 8-bit RGB PNG is not a depth map.
        let err = DepthMap::read_png16(&p).unwrap_err().to_string();
        assert!(err.contains("c.png") && err.contains("16-bit"), "{err}");
        std::fs::write(&p, b"garbage").unwrap();
        let err = Rgb::read_png(&p).unwrap_err().to_string();
        assert!(err.contains("not a readable PNG"), "{err}");
    }

    #[test]
    fn intrinsics_follow_resize_crop_flip() {
        let k = Intrinsics {
            fx: 100.0,
            fy: 100.0,
            cx: 49.5,
            cy: 29.5,
        };
        // Doubling the size keeps the principal point at the image centre.
        let s = k.scaled(2.0, 2.0);
        assert_eq!((s.fx, s.cx, s.cy), (200.0, 99.5, 59.5));
        assert_eq!(k.cropped(10.0, 5.0).cx, 39.5);
        assert_eq!(k.flipped(100).cx, 49.5);
        assert_eq!(Intrinsics::from_matrix(&k.to_matrix()), Some(k));
    }

    #[test]
    fn sanitize_counts_nan_and_negative() {
        let mut d = DepthMap::new(4, 1, vec![f32::NAN, -1.0, 2.0, f32::INFINITY]).unwrap();
        assert_eq!(d.sanitize(), 3);
        assert_eq!(d.data, vec![0.0, 0.0, 2.0, 0.0]);
        assert!(DepthMap::new(2, 2, vec![0.0; 3]).is_err());
    }
}
