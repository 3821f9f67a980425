//! Datasets: readers for NYU-v2 (sparse-to-dense h5), KITTI depth completion and the depthfuse
//! folder format (with its writer), the sparsifiers, and the field's augmentation.
//!
//! Every reader sets NaN, infinite and negative depth to 0 (invalid) with
//! [`DepthMap::sanitize`](crate::image::DepthMap::sanitize) and counts the values it replaced:
//! each reader type has an `invalid_depth_count()` method, and [`Dataset::describe`] reports the
//! count so far, so a dataset that is silently full of NaN shows up in the logs.

pub mod folder;
pub mod kitti;
pub mod nyu;
pub mod sparsify;
pub mod transform;

use crate::error::{Error, Result};
use crate::image::{DepthMap, Intrinsics, Sample, Size};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

pub use folder::{FolderDataset, FolderWriter, Manifest};
pub use kitti::KittiDataset;
pub use nyu::NyuDataset;
pub use sparsify::{Sparsifier, SparsifierList};
pub use transform::{CropAnchor, TransformConfig};

/// Which part of a dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training frames.
    Train,
    /// Validation frames.
    Val,
}

impl std::str::FromStr for Split {
    type Err = Error;

    /// `train` or `val`.
    fn from_str(s: &str) -> Result<Split> {
        match s {
            "train" => Ok(Split::Train),
            "val" => Ok(Split::Val),
            other => Err(Error::spec(other, "split", "expected train or val")),
        }
    }
}

impl Split {
    /// The folder name of this split (`train` or `val`).
    pub fn dir_name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
        }
    }
}

/// A random-access, thread-safe collection of frames read lazily from disk.
pub trait Dataset: Send + Sync {
    /// Number of frames.
    fn len(&self) -> usize;
    /// True when there are no frames.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Reads frame `index` (0-based). NaN or negative depth is set to 0 (invalid).
    ///
    /// # Errors
    /// A missing or corrupt file, named in the message.
    fn get(&self, index: usize) -> Result<Sample>;
    /// Frame `index` as seen in (0-based) `epoch`: [`Dataset::get`] for data on disk; data
    /// generated on demand gives fresh frames every epoch.
    ///
    /// # Errors
    /// As [`Dataset::get`].
    fn get_in_epoch(&self, epoch: usize, index: usize) -> Result<Sample> {
        let _ = epoch;
        self.get(index)
    }
    /// True when frames carry their own sparse depth (LIDAR), so the `dataset` sparsifier applies.
    fn has_sparse(&self) -> bool;
    /// One line for logs: format, root, split, frame count.
    fn describe(&self) -> String;
}

/// The on-disk dataset formats [`crate::open::open`] understands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// The depthfuse folder format ([`folder`]): a `manifest.json` at the root.
    Folder,
    /// NYU Depth v2 as prepared by sparse-to-dense ([`nyu`]): `{train,val}/<scene>/<frame>.h5`.
    Nyu,
    /// KITTI depth completion ([`kitti`]): `proj_depth` trees or `val_selection_cropped`.
    Kitti,
}

impl Format {
    /// Every format with its name in `DIR:name` specs.
    pub const ALL: [(Format, &'static str); 3] = [
        (Format::Folder, "folder"),
        (Format::Nyu, "nyu"),
        (Format::Kitti, "kitti"),
    ];

    /// The name used in `DIR:name` specs.
    pub fn name(self) -> &'static str {
        Format::ALL
            .iter()
            .find(|(f, _)| *f == self)
            .map(|(_, n)| *n)
            .expect("every format is listed")
    }

    /// The format called `name`, if any.
    pub fn from_name(name: &str) -> Option<Format> {
        Format::ALL
            .iter()
            .find(|(_, n)| *n == name)
            .map(|(f, _)| *f)
    }

    /// Guesses the format of the dataset at `root`: `manifest.json` -> folder; an `.h5` file in a
    /// scene folder under `train/` or `val/` -> nyu; a `proj_depth` folder under
    /// `{train,val}/<drive>/`, or `val_selection_cropped` (the root itself or a child) -> kitti.
    ///
    /// # Errors
    /// [`Error::Dataset`] when `root` is not a folder or looks like none of them.
    pub fn detect(root: &Path) -> Result<Format> {
        if !root.is_dir() {
            return Err(dataset_err(root, "not a folder (or does not exist)"));
        }
        if root.join("manifest.json").is_file() {
            return Ok(Format::Folder);
        }
        if kitti::is_val_selection(root) || root.join(kitti::VAL_SELECTION).is_dir() {
            return Ok(Format::Kitti);
        }
        for split in ["train", "val"] {
            for child in sorted_entries(&root.join(split)).unwrap_or_default() {
                if child.join("proj_depth").is_dir() {
                    return Ok(Format::Kitti);
                }
                if child.is_dir()
                    && sorted_entries(&child)
                        .unwrap_or_default()
                        .iter()
                        .any(|f| has_ext(f, "h5"))
                {
                    return Ok(Format::Nyu);
                }
            }
        }
        Err(dataset_err(
            root,
            "unknown dataset format: no manifest.json (folder), no {train,val}/<scene>/*.h5 (nyu), no \
             {train,val}/<drive>/proj_depth or val_selection_cropped (kitti); name it with DIR:folder|nyu|kitti",
        ))
    }
}

/// Splits a dataset spec `DIR` or `DIR:FMT` (`FMT` one of `folder`, `nyu`, `kitti`) into the
/// folder and its format, detecting the format when it is not named (see [`Format::detect`]).
/// A colon that belongs to an existing folder's name is kept in the folder.
///
/// # Errors
/// [`Error::Dataset`] for an unknown format name, a missing folder or an undetectable layout.
pub fn resolve(spec: &str) -> Result<(PathBuf, Format)> {
    let (root, format) = match spec.rsplit_once(':') {
        Some((dir, fmt)) if !dir.is_empty() && !fmt.contains(['/', '\\']) => {
            match Format::from_name(fmt) {
                Some(f) => (PathBuf::from(dir), Some(f)),
                None if Path::new(spec).exists() => (PathBuf::from(spec), None),
                None => {
                    return Err(dataset_err(
                        Path::new(dir),
                        format!(
                            "unknown dataset format `{fmt}` (expected one of: folder, nyu, kitti)"
                        ),
                    ));
                }
            }
        }
        _ => (PathBuf::from(spec), None),
    };
    if !root.is_dir() {
        return Err(dataset_err(&root, "not a folder (or does not exist)"));
    }
    let format = match format {
        Some(f) => f,
        None => Format::detect(&root)?,
    };
    Ok((root, format))
}

/// Parses an image size `HxW` (height first, as in `228x304`): [`Size`]'s `FromStr`.
///
/// # Errors
/// [`Error::Spec`] naming `height` or `width` when a part is missing, not a number or zero.
pub fn parse_size(spec: &str) -> Result<Size> {
    spec.parse()
}

/// Reads a camera matrix file: the 9 floats of K row-major (whitespace separated, any lines), as in
/// KITTI's `intrinsics/*.txt` and the folder format.
///
/// # Errors
/// [`Error::Io`] when unreadable, [`Error::Format`] when it does not hold 9 numbers with fx, fy > 0.
pub fn read_intrinsics_txt(path: &Path) -> Result<Intrinsics> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let k = text
        .split_whitespace()
        .map(|t| {
            t.parse::<f32>()
                .map_err(|_| Error::format(path, format!("`{t}` is not a number")))
        })
        .collect::<Result<Vec<f32>>>()?;
    if k.len() != 9 {
        return Err(Error::format(
            path,
            format!("expected the 9 numbers of K (row-major), found {}", k.len()),
        ));
    }
    Intrinsics::from_matrix(&k).ok_or_else(|| {
        Error::format(
            path,
            format!(
                "fx and fy must be > 0 and fx, fy, cx, cy finite, found fx {} fy {} cx {} cy {}",
                k[0], k[4], k[2], k[5]
            ),
        )
    })
}

/// Writes K row-major as 9 floats on one line (the inverse of [`read_intrinsics_txt`]), atomically.
/// Uses Rust's shortest round-trip float formatting, so reading back is exact.
pub fn write_intrinsics_txt(path: &Path, k: &Intrinsics) -> Result<()> {
    let line = k
        .to_matrix()
        .iter()
        .map(|v| format!("{v:?}"))
        .collect::<Vec<_>>()
        .join(" ")
        + "\n";
    crate::image::write_atomic(path, line.as_bytes())
}

/// Counter of depth values a reader replaced by 0 (NaN, infinite, negative); shared by all readers.
#[derive(Debug, Default)]
pub(crate) struct InvalidDepth(AtomicU64);

impl InvalidDepth {
    /// Sanitizes `map` and adds the number of replaced values.
    pub(crate) fn sanitize(&self, map: &mut DepthMap) {
        let n = map.sanitize();
        if n > 0 {
            self.0.fetch_add(n as u64, Ordering::Relaxed);
        }
    }

    /// Values replaced so far.
    pub(crate) fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }

    /// A suffix for `describe()`: empty when nothing was replaced.
    pub(crate) fn note(&self) -> String {
        match self.get() {
            0 => String::new(),
            n => format!(", {n} NaN/negative depth values set to 0 so far"),
        }
    }
}

/// Frame `index` of a reader's frame list, or an error naming the dataset and its size.
pub(crate) fn frame_at<'a, T>(
    frames: &'a [T],
    index: usize,
    dataset: &dyn Dataset,
) -> Result<&'a T> {
    frames.get(index).ok_or_else(|| {
        Error::Invalid(format!(
            "frame index {index} out of range: {} has {} frames",
            dataset.describe(),
            frames.len()
        ))
    })
}

pub(crate) fn dataset_err(root: &Path, problem: impl Into<String>) -> Error {
    Error::Dataset {
        root: root.to_path_buf(),
        problem: problem.into(),
    }
}

/// The entries of a folder sorted by name; an I/O error names the folder.
pub(crate) fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut out = Vec::new();
    for entry in rd {
        out.push(entry.map_err(|e| Error::io(dir, e))?.path());
    }
    out.sort();
    Ok(out)
}

/// True when `path` ends in `.ext` and is not hidden (so a writer's temporary files are skipped).
pub(crate) fn has_ext(path: &Path, ext: &str) -> bool {
    path.extension().is_some_and(|e| e == ext)
        && !path
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with('.'))
}

/// The file stem as a String (lossy).
pub(crate) fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Checks that a frame's depth (and sparse) maps match its rgb size; the error names `path`.
pub(crate) fn check_same_size(
    path: &Path,
    what: &str,
    map: &DepthMap,
    width: usize,
    height: usize,
) -> Result<()> {
    if map.width() != width || map.height() != height {
        return Err(Error::format(
            path,
            format!(
                "{what} is {}x{} but the rgb image is {width}x{height} (WxH)",
                map.width(),
                map.height()
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_size_reads_height_first_and_names_bad_fields() {
        assert_eq!(parse_size("228x304").unwrap(), Size::new(228, 304));
        assert_eq!(parse_size("352X1216").unwrap(), Size::new(352, 1216));
        let e = parse_size("228").unwrap_err().to_string();
        assert!(e.contains("`228`") && e.contains("size"), "{e}");
        let e = parse_size("0x304").unwrap_err().to_string();
        assert!(e.contains("height") && e.contains("> 0"), "{e}");
        let e = parse_size("228xabc").unwrap_err().to_string();
        assert!(e.contains("width") && e.contains("abc"), "{e}");
    }

    #[test]
    fn intrinsics_txt_round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("k.txt");
        let k = Intrinsics {
            fx: 721.5377,
            fy: 721.5377,
            cx: 596.5593,
            cy: 149.854,
        };
        write_intrinsics_txt(&p, &k).unwrap();
        assert_eq!(read_intrinsics_txt(&p).unwrap(), k);
        std::fs::write(&p, "1 0 2\n0 3 4\n0 0 1\n").unwrap();
        assert_eq!(
            read_intrinsics_txt(&p).unwrap(),
            Intrinsics {
                fx: 1.0,
                fy: 3.0,
                cx: 2.0,
                cy: 4.0
            }
        );
        std::fs::write(&p, "1 0 2 0 3").unwrap();
        let e = read_intrinsics_txt(&p).unwrap_err().to_string();
        assert!(e.contains("k.txt") && e.contains("found 5"), "{e}");
        std::fs::write(&p, "1 0 2 0 x 4 0 0 1").unwrap();
        let e = read_intrinsics_txt(&p).unwrap_err().to_string();
        assert!(e.contains("`x` is not a number"), "{e}");
        let e = read_intrinsics_txt(&dir.path().join("none.txt")).unwrap_err();
        assert!(
            matches!(e, Error::Io { .. }) && e.to_string().contains("none.txt"),
            "{e}"
        );
    }
}
