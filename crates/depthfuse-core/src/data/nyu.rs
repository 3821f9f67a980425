//! NYU Depth v2 as prepared by sparse-to-dense (Ma & Karaman, ICRA 2018):
//! `<root>/{train,val}/<scene>/<frame>.h5`, each file with datasets `rgb` (uint8, 3 x H x W, CHW)
//! and `depth` (float32 metres, H x W; float64 is accepted too). The originals are 480x640; any
//! size is read as long as rgb and depth agree, with the Kinect intrinsics scaled to it.

use super::{Dataset, InvalidDepth, Split, dataset_err, has_ext, sorted_entries, stem};
use crate::error::{Error, Result};
use crate::image::{DepthMap, Intrinsics, Rgb, Sample, Size};
use hdf5::types::{FloatSize, IntSize, TypeDescriptor};
use std::path::{Path, PathBuf};

/// Size of the original NYU frames (480 rows of 640).
pub const NYU_SIZE: Size = Size::new(480, 640);

/// The NYU Kinect colour camera at 640x480 (the values sparse-to-dense uses).
pub const NYU_INTRINSICS: Intrinsics = Intrinsics {
    fx: 518.857_9,
    fy: 519.469_6,
    cx: 325.582_45,
    cy: 253.736_17,
};

/// The NYU intrinsics for frames of `width` x `height` (scaled from 640x480 like any resize).
pub fn nyu_intrinsics(width: usize, height: usize) -> Intrinsics {
    if Size::new(height, width) == NYU_SIZE {
        return NYU_INTRINSICS;
    }
    NYU_INTRINSICS.scaled(
        width as f32 / NYU_SIZE.width as f32,
        height as f32 / NYU_SIZE.height as f32,
    )
}

/// Reads one sparse-to-dense `.h5` frame; depth is returned as stored (not sanitized).
///
/// # Errors
/// [`Error::Format`] naming the file when it is not HDF5, lacks `rgb` or `depth`, has the wrong
/// dtype (rgb must be uint8, depth float) or rank, or when the sizes of rgb and depth differ.
pub fn read_h5(path: &Path) -> Result<(Rgb, DepthMap)> {
    if !path.is_file() {
        return Err(Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        ));
    }
    let file = hdf5::File::open(path)
        .map_err(|e| Error::format(path, format!("not an HDF5 file: {e}")))?;
    let dataset = |name: &str| {
        file.dataset(name).map_err(|_| {
            Error::format(
                path,
                format!("no dataset `{name}` (a sparse-to-dense frame has `rgb` and `depth`)"),
            )
        })
    };
    let dtype = |ds: &hdf5::Dataset, name: &str| {
        ds.dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| Error::format(path, format!("`{name}`: unreadable dtype: {e}")))
    };
    let h5err = |name: &str, e: hdf5::Error| Error::format(path, format!("`{name}`: {e}"));

    let rgb_ds = dataset("rgb")?;
    match dtype(&rgb_ds, "rgb")? {
        TypeDescriptor::Unsigned(IntSize::U1) => {}
        other => {
            return Err(Error::format(
                path,
                format!("`rgb` must be uint8, found {other}"),
            ));
        }
    }
    let shape = rgb_ds.shape();
    let (h, w) = match shape[..] {
        [3, h, w] => (h, w),
        _ => {
            return Err(Error::format(
                path,
                format!("`rgb` must have shape 3xHxW (CHW), found {shape:?}"),
            ));
        }
    };
    crate::image::check_declared_size(w, h, path)?;
    let depth_ds = dataset("depth")?;
    let dshape = depth_ds.shape();
    if dshape.len() != 2 {
        return Err(Error::format(
            path,
            format!("`depth` must have shape HxW, found {dshape:?}"),
        ));
    }
    if dshape[..] != [h, w] {
        return Err(Error::format(
            path,
            format!(
                "`depth` is {}x{} but `rgb` is {h}x{w} (HxW)",
                dshape[0], dshape[1]
            ),
        ));
    }
    let depth: Vec<f32> = match dtype(&depth_ds, "depth")? {
        TypeDescriptor::Float(FloatSize::U4) => {
            depth_ds.read_raw::<f32>().map_err(|e| h5err("depth", e))?
        }
        TypeDescriptor::Float(FloatSize::U8) => depth_ds
            .read_raw::<f64>()
            .map_err(|e| h5err("depth", e))?
            .into_iter()
            .map(|v| v as f32)
            .collect(),
        other => {
            return Err(Error::format(
                path,
                format!("`depth` must be float32 metres, found {other}"),
            ));
        }
    };
    let bytes = rgb_ds.read_raw::<u8>().map_err(|e| h5err("rgb", e))?;
    // CHW uint8 is exactly Rgb's planar layout.
    let rgb = Rgb::new(w, h, bytes.iter().map(|&b| b as f32 / 255.0).collect())?;
    Ok((rgb, DepthMap::new(w, h, depth)?))
}

/// Writes a frame in the sparse-to-dense layout: `rgb` uint8 3xHxW (rounded from [0, 1]) and
/// `depth` float32 HxW, atomically (through a temporary file and a rename).
///
/// # Errors
/// [`Error::Invalid`] when the sizes differ, [`Error::Io`]/[`Error::Format`] when writing fails.
pub fn write_h5(path: &Path, rgb: &Rgb, depth: &DepthMap) -> Result<()> {
    depth.check_size(rgb.width(), rgb.height(), "depth")?;
    let tmp = crate::image::temp_sibling(path)?;
    let (h, w) = (rgb.height(), rgb.width());
    let bytes: Vec<u8> = rgb
        .data()
        .iter()
        .map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect();
    let written = (|| -> hdf5::Result<()> {
        let file = hdf5::File::create(&tmp)?;
        file.new_dataset::<u8>()
            .shape([3, h, w])
            .create("rgb")?
            .write_raw(&bytes[..])?;
        file.new_dataset::<f32>()
            .shape([h, w])
            .create("depth")?
            .write_raw(depth.data())?;
        file.close()
    })();
    let result = written
        .map_err(|e| Error::format(path, format!("writing HDF5 failed: {e}")))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e)));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// A split of NYU-v2 in the sparse-to-dense layout; ids are `<scene>/<frame>`, sorted.
#[derive(Debug)]
pub struct NyuDataset {
    root: PathBuf,
    split: Split,
    frames: Vec<(String, PathBuf)>,
    invalid: InvalidDepth,
}

impl NyuDataset {
    /// Lists `<root>/<split>/<scene>/*.h5`.
    ///
    /// # Errors
    /// [`Error::Dataset`] when the split folder is missing or holds no `.h5` file.
    pub fn open(root: &Path, split: Split) -> Result<Self> {
        let dir = root.join(split.dir_name());
        if !dir.is_dir() {
            return Err(dataset_err(
                root,
                format!(
                    "no {} frames: {} does not exist",
                    split.dir_name(),
                    dir.display()
                ),
            ));
        }
        let mut frames = Vec::new();
        for scene in sorted_entries(&dir)?.into_iter().filter(|p| p.is_dir()) {
            let scene_name = scene
                .file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            for f in sorted_entries(&scene)?
                .into_iter()
                .filter(|p| has_ext(p, "h5"))
            {
                frames.push((format!("{scene_name}/{}", stem(&f)), f));
            }
        }
        if frames.is_empty() {
            return Err(dataset_err(
                root,
                format!(
                    "no {} frames: no <scene>/*.h5 under {}",
                    split.dir_name(),
                    dir.display()
                ),
            ));
        }
        frames.sort();
        Ok(NyuDataset {
            root: root.to_path_buf(),
            split,
            frames,
            invalid: InvalidDepth::default(),
        })
    }

    /// How many NaN/infinite/negative depth values reads have set to 0 so far.
    pub fn invalid_depth_count(&self) -> u64 {
        self.invalid.get()
    }

    /// The frame ids, in index order.
    pub fn ids(&self) -> impl Iterator<Item = &str> {
        self.frames.iter().map(|f| f.0.as_str())
    }
}

impl Dataset for NyuDataset {
    fn len(&self) -> usize {
        self.frames.len()
    }

    fn get(&self, index: usize) -> Result<Sample> {
        let (id, path) = super::frame_at(&self.frames, index, self)?;
        let (rgb, mut depth) = read_h5(path)?;
        self.invalid.sanitize(&mut depth);
        let intrinsics = nyu_intrinsics(rgb.width(), rgb.height());
        Ok(Sample {
            rgb,
            depth,
            sparse: None,
            intrinsics,
            id: id.clone(),
        })
    }

    fn has_sparse(&self) -> bool {
        false
    }

    fn describe(&self) -> String {
        format!(
            "nyu {} [{}]: {} frames{}",
            self.root.display(),
            self.split.dir_name(),
            self.frames.len(),
            self.invalid.note()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::open::open;

    fn frame(w: usize, h: usize, seed: usize) -> (Rgb, DepthMap) {
        let bytes: Vec<u8> = (0..3 * w * h)
            .map(|i| ((i * 31 + seed) % 256) as u8)
            .collect();
        let rgb = Rgb::from_rgb8(w, h, &bytes).unwrap();
        let depth = DepthMap::new(
            w,
            h,
            (0..w * h)
                .map(|i| 0.5 + i as f32 * 0.125 + seed as f32)
                .collect(),
        )
        .unwrap();
        (rgb, depth)
    }

    #[test]
    fn h5_round_trip_and_dataset_listing() {
        let dir = tempfile::tempdir().unwrap();
        let (rgb, depth) = frame(5, 4, 0);
        for (scene, f) in [
            ("office_0001", "00002"),
            ("bedroom_0002", "00001"),
            ("office_0001", "00001"),
        ] {
            write_h5(
                &dir.path().join("train").join(scene).join(format!("{f}.h5")),
                &rgb,
                &depth,
            )
            .unwrap();
        }
        let (r2, d2) = read_h5(&dir.path().join("train/office_0001/00001.h5")).unwrap();
        assert_eq!(r2, rgb);
        assert_eq!(d2, depth);

        let ds = NyuDataset::open(dir.path(), Split::Train).unwrap();
        assert_eq!(
            ds.ids().collect::<Vec<_>>(),
            [
                "bedroom_0002/00001",
                "office_0001/00001",
                "office_0001/00002"
            ]
        );
        let s = ds.get(2).unwrap();
        assert_eq!(s.id, "office_0001/00002");
        assert!(s.sparse.is_none() && !ds.has_sparse());
        // 5x4 is 1/128 of 640 by 1/120 of 480.
        let k = s.intrinsics;
        assert!(
            (k.fx - 518.857_9 / 128.0).abs() < 1e-4 && (k.fy - 519.469_6 / 120.0).abs() < 1e-4,
            "{k:?}"
        );
        assert!(
            (k.cx - ((325.582_45 + 0.5) / 128.0 - 0.5)).abs() < 1e-4,
            "{k:?}"
        );
        assert_eq!(nyu_intrinsics(640, 480), NYU_INTRINSICS);
        // Detected by `open`.
        let any = open(dir.path().to_str().unwrap(), Split::Train).unwrap();
        assert!(
            any.describe().starts_with("nyu") && any.len() == 3,
            "{}",
            any.describe()
        );
        let e = open(&format!("{}:nyu", dir.path().display()), Split::Val)
            .err()
            .unwrap();
        assert!(
            matches!(e, Error::Dataset { .. }) && e.to_string().contains("no val frames"),
            "{e}"
        );
    }

    #[test]
    fn nan_and_negative_depth_become_zero_and_are_counted() {
        let dir = tempfile::tempdir().unwrap();
        let (rgb, mut depth) = frame(3, 2, 1);
        depth.data_mut()[0] = f32::NAN;
        depth.data_mut()[4] = -2.0;
        write_h5(&dir.path().join("val/s/0.h5"), &rgb, &depth).unwrap();
        let ds = NyuDataset::open(dir.path(), Split::Val).unwrap();
        let s = ds.get(0).unwrap();
        assert_eq!(s.depth.data(), vec![0.0, 1.625, 1.75, 1.875, 0.0, 2.125]);
        assert_eq!(ds.invalid_depth_count(), 2);
        ds.get(0).unwrap();
        assert_eq!(ds.invalid_depth_count(), 4);
        assert!(
            ds.describe().contains("4 NaN/negative depth values"),
            "{}",
            ds.describe()
        );
    }

    /// Writes an h5 file with arbitrary datasets.
    fn raw_h5(path: &Path, build: impl FnOnce(&hdf5::File) -> hdf5::Result<()>) {
        let f = hdf5::File::create(path).unwrap();
        build(&f).unwrap();
        f.close().unwrap();
    }

    #[test]
    fn malformed_files_are_named_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.h5");
        let err = |p: &Path| read_h5(p).unwrap_err().to_string();

        let e = read_h5(&dir.path().join("missing.h5")).unwrap_err();
        assert!(
            matches!(e, Error::Io { .. }) && e.to_string().contains("missing.h5"),
            "{e}"
        );
        std::fs::write(&p, b"this is not hdf5").unwrap();
        let e = err(&p);
        assert!(e.contains("x.h5") && e.contains("not an HDF5 file"), "{e}");

        let rgb8 = [7u8; 3 * 4 * 2];
        let depth = [1.0f32; 4 * 2];
        raw_h5(&p, |f| {
            f.new_dataset::<u8>()
                .shape([3, 2, 4])
                .create("rgb")?
                .write_raw(&rgb8[..])
        });
        let e = err(&p);
        assert!(e.contains("no dataset `depth`"), "{e}");

        raw_h5(&p, |f| {
            f.new_dataset::<f32>()
                .shape([3, 2, 4])
                .create("rgb")?
                .write_raw(&[0.5f32; 24][..])?;
            f.new_dataset::<f32>()
                .shape([2, 4])
                .create("depth")?
                .write_raw(&depth[..])
        });
        let e = err(&p);
        assert!(
            e.contains("`rgb` must be uint8") && e.contains("float"),
            "{e}"
        );

        raw_h5(&p, |f| {
            f.new_dataset::<u8>()
                .shape([2, 4, 3])
                .create("rgb")?
                .write_raw(&rgb8[..])?;
            f.new_dataset::<f32>()
                .shape([2, 4])
                .create("depth")?
                .write_raw(&depth[..])
        });
        let e = err(&p);
        assert!(e.contains("3xHxW") && e.contains("[2, 4, 3]"), "{e}");

        raw_h5(&p, |f| {
            f.new_dataset::<u8>()
                .shape([3, 2, 4])
                .create("rgb")?
                .write_raw(&rgb8[..])?;
            f.new_dataset::<f32>()
                .shape([8])
                .create("depth")?
                .write_raw(&depth[..])
        });
        let e = err(&p);
        assert!(
            e.contains("`depth` must have shape HxW") && e.contains("[8]"),
            "{e}"
        );

        raw_h5(&p, |f| {
            f.new_dataset::<u8>()
                .shape([3, 2, 4])
                .create("rgb")?
                .write_raw(&rgb8[..])?;
            f.new_dataset::<f32>()
                .shape([4, 2])
                .create("depth")?
                .write_raw(&depth[..])
        });
        let e = err(&p);
        assert!(e.contains("`depth` is 4x2 but `rgb` is 2x4"), "{e}");

        raw_h5(&p, |f| {
            f.new_dataset::<u8>()
                .shape([3, 2, 4])
                .create("rgb")?
                .write_raw(&rgb8[..])?;
            f.new_dataset::<u16>()
                .shape([2, 4])
                .create("depth")?
                .write_raw(&[1u16; 8][..])
        });
        let e = err(&p);
        assert!(e.contains("`depth` must be float32"), "{e}");

        // float64 depth is accepted.
        raw_h5(&p, |f| {
            f.new_dataset::<u8>()
                .shape([3, 2, 4])
                .create("rgb")?
                .write_raw(&rgb8[..])?;
            f.new_dataset::<f64>()
                .shape([2, 4])
                .create("depth")?
                .write_raw(&[2.5f64; 8][..])
        });
        assert_eq!(read_h5(&p).unwrap().1.data(), vec![2.5; 8]);

        let e = write_h5(&p, &Rgb::zeros(4, 2), &DepthMap::zeros(4, 3))
            .unwrap_err()
            .to_string();
        assert!(e.contains("depth is 4x3 but must be 4x2"), "{e}");
    }
}
