//! The depthfuse folder format, for synthetic scenes and users' own logs:
//!
//! ```text
//! <root>/manifest.json
//! <root>/{train,val}/image/<id>.png              8-bit RGB
//! <root>/{train,val}/groundtruth_depth/<id>.png  16-bit grey, metres = value / 256, 0 = invalid
//! <root>/{train,val}/velodyne_raw/<id>.png       optional sparse depth, same encoding
//! <root>/{train,val}/intrinsics/<id>.txt         optional, the 9 floats of K row-major
//! ```
//!
//! A split has sparse depth iff its `velodyne_raw/` folder exists, and then every frame must have
//! one. A frame without an intrinsics file uses the manifest's intrinsics. The file listing, not
//! the manifest's counts, decides which frames exist.

use super::{
    Dataset, InvalidDepth, Split, check_same_size, dataset_err, has_ext, read_intrinsics_txt,
    sorted_entries, stem, write_intrinsics_txt,
};
use crate::error::{Error, Result};
use crate::image::{DepthMap, Intrinsics, Rgb, Sample, write_atomic};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Folder names inside a split.
const IMAGE: &str = "image";
const DEPTH: &str = "groundtruth_depth";
const SPARSE: &str = "velodyne_raw";
const INTRINSICS: &str = "intrinsics";
const MANIFEST: &str = "manifest.json";

/// `manifest.json`: what a folder dataset holds and how it was made.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Manifest {
    /// What the data is, e.g. `synthetic-indoor` or `user`.
    pub kind: String,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Intrinsics of frames that have no intrinsics file.
    pub intrinsics: Option<Intrinsics>,
    /// The LIDAR spec string that made `velodyne_raw/`, if any.
    pub lidar: Option<String>,
    /// The generator (program and version) that wrote the data, if any.
    pub generator: Option<String>,
    /// The seed the data was generated with, if any.
    pub seed: Option<u64>,
    /// Number of training frames.
    pub train: usize,
    /// Number of validation frames.
    pub val: usize,
}

impl Manifest {
    /// Reads `<root>/manifest.json`.
    ///
    /// # Errors
    /// [`Error::Io`] when missing, [`Error::Format`] when it is not a valid manifest.
    pub fn read(root: &Path) -> Result<Manifest> {
        let path = root.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| Error::format(&path, format!("not a valid manifest: {e}")))
    }
}

/// Writes a folder dataset. [`write`](FolderWriter::write) takes `&self` and may be called from
/// many threads at once; [`finish`](FolderWriter::finish) writes `manifest.json` last, so a
/// folder with a manifest is complete.
#[derive(Debug)]
pub struct FolderWriter {
    root: PathBuf,
    manifest: Manifest,
    /// Ids written per split, and how many of them had sparse depth.
    written: Mutex<[(HashSet<String>, usize); 2]>,
}

impl FolderWriter {
    /// Starts writing a dataset at `root` (created if needed). An existing `manifest.json` is
    /// replaced at [`finish`](FolderWriter::finish); other files are left alone (frames with the
    /// same id are overwritten).
    ///
    /// # Errors
    /// [`Error::Io`] when the folder cannot be created; [`Error::Invalid`] for a zero size.
    pub fn create(root: &Path, manifest: Manifest) -> Result<Self> {
        if manifest.width == 0 || manifest.height == 0 {
            return Err(Error::Invalid(format!(
                "manifest size {}x{} (WxH) must be non-zero",
                manifest.width, manifest.height
            )));
        }
        std::fs::create_dir_all(root).map_err(|e| Error::io(root, e))?;
        Ok(FolderWriter {
            root: root.to_path_buf(),
            manifest,
            written: Mutex::new(Default::default()),
        })
    }

    /// Writes one frame to `split`, under the file stem `sample.id`: rgb, depth, sparse (if any)
    /// and intrinsics.
    ///
    /// # Errors
    /// [`Error::Invalid`] for an id that is not a plain file name or was already written to this
    /// split, or a size other than the manifest's; [`Error::Io`] when a file cannot be written.
    pub fn write(&self, split: Split, sample: &Sample) -> Result<()> {
        let id = &sample.id;
        if id.is_empty() || id.starts_with('.') || id.contains(['/', '\\']) {
            return Err(Error::Invalid(format!(
                "sample id `{id}` is not usable as a file name"
            )));
        }
        let (w, h) = (self.manifest.width, self.manifest.height);
        if sample.rgb.width() != w || sample.rgb.height() != h {
            return Err(Error::Invalid(format!(
                "sample {id}: rgb is {}x{} but the manifest says {w}x{h} (WxH)",
                sample.rgb.width(),
                sample.rgb.height()
            )));
        }
        sample
            .depth
            .check_size(w, h, &format!("sample {id}: depth"))?;
        if let Some(s) = &sample.sparse {
            s.check_size(w, h, &format!("sample {id}: sparse depth"))?;
        }
        {
            let mut written = self.written.lock().expect("writer lock");
            let slot = &mut written[split as usize];
            if !slot.0.insert(id.clone()) {
                return Err(Error::Invalid(format!(
                    "sample id `{id}` written twice to the {} split",
                    split.dir_name()
                )));
            }
            slot.1 += sample.sparse.is_some() as usize;
        }
        let dir = self.root.join(split.dir_name());
        sample
            .rgb
            .write_png(&dir.join(IMAGE).join(format!("{id}.png")))?;
        sample
            .depth
            .write_png16(&dir.join(DEPTH).join(format!("{id}.png")))?;
        if let Some(s) = &sample.sparse {
            s.write_png16(&dir.join(SPARSE).join(format!("{id}.png")))?;
        }
        write_intrinsics_txt(
            &dir.join(INTRINSICS).join(format!("{id}.txt")),
            &sample.intrinsics,
        )
    }

    /// Writes `manifest.json` atomically with the number of frames written to each split, and
    /// returns it.
    ///
    /// # Errors
    /// [`Error::Invalid`] when some but not all frames of a split had sparse depth (the reader
    /// could not tell which is meant); [`Error::Io`] when the manifest cannot be written.
    pub fn finish(self) -> Result<Manifest> {
        let written = self.written.into_inner().expect("writer lock");
        for split in [Split::Train, Split::Val] {
            let (ids, sparse) = &written[split as usize];
            if *sparse != 0 && *sparse != ids.len() {
                return Err(Error::Invalid(format!(
                    "{}: {sparse} of {} {} frames have sparse depth; either all or none must",
                    self.root.display(),
                    ids.len(),
                    split.dir_name()
                )));
            }
        }
        let manifest = Manifest {
            train: written[0].0.len(),
            val: written[1].0.len(),
            ..self.manifest
        };
        let json =
            serde_json::to_string_pretty(&manifest).expect("a manifest always serialises") + "\n";
        write_atomic(&self.root.join(MANIFEST), json.as_bytes())?;
        Ok(manifest)
    }
}

/// One frame's files.
#[derive(Debug)]
struct FolderFrame {
    id: String,
    rgb: PathBuf,
    depth: PathBuf,
    sparse: Option<PathBuf>,
    intrinsics: Option<PathBuf>,
}

/// A split of a folder dataset, frames sorted by id.
#[derive(Debug)]
pub struct FolderDataset {
    root: PathBuf,
    split: Split,
    manifest: Manifest,
    frames: Vec<FolderFrame>,
    has_sparse: bool,
    invalid: InvalidDepth,
}

impl FolderDataset {
    /// Lists the frames of `split` and checks that every image has its depth (and sparse depth,
    /// when `velodyne_raw/` exists) and intrinsics (its own file or the manifest's).
    ///
    /// # Errors
    /// [`Error::Io`]/[`Error::Format`] for a missing or invalid manifest, [`Error::Dataset`] for an
    /// empty split or a frame missing a file (named).
    pub fn open(root: &Path, split: Split) -> Result<Self> {
        let manifest = Manifest::read(root)?;
        let dir = root.join(split.dir_name());
        let image_dir = dir.join(IMAGE);
        if !image_dir.is_dir() {
            return Err(dataset_err(
                root,
                format!(
                    "no {} frames: {} does not exist",
                    split.dir_name(),
                    image_dir.display()
                ),
            ));
        }
        let has_sparse = dir.join(SPARSE).is_dir();
        let mut frames = Vec::new();
        for rgb in sorted_entries(&image_dir)?
            .into_iter()
            .filter(|p| has_ext(p, "png"))
        {
            let id = stem(&rgb);
            let need = |sub: &str, ext: &str| -> Result<PathBuf> {
                let p = dir.join(sub).join(format!("{id}.{ext}"));
                if p.is_file() {
                    Ok(p)
                } else {
                    Err(dataset_err(
                        root,
                        format!("frame {id}: {} is missing", p.display()),
                    ))
                }
            };
            let depth = need(DEPTH, "png")?;
            let sparse = if has_sparse {
                Some(need(SPARSE, "png")?)
            } else {
                None
            };
            let intrinsics = match (need(INTRINSICS, "txt"), manifest.intrinsics) {
                (Ok(p), _) => Some(p),
                (Err(_), Some(_)) => None,
                (Err(e), None) => {
                    return Err(dataset_err(
                        root,
                        format!("{e}; and the manifest has no intrinsics to fall back on"),
                    ));
                }
            };
            frames.push(FolderFrame {
                id,
                rgb,
                depth,
                sparse,
                intrinsics,
            });
        }
        if frames.is_empty() {
            return Err(dataset_err(
                root,
                format!(
                    "no {} frames: {} has no .png files",
                    split.dir_name(),
                    image_dir.display()
                ),
            ));
        }
        Ok(FolderDataset {
            root: root.to_path_buf(),
            split,
            manifest,
            frames,
            has_sparse,
            invalid: InvalidDepth::default(),
        })
    }

    /// The dataset's manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The frame ids, in index order.
    pub fn ids(&self) -> impl Iterator<Item = &str> {
        self.frames.iter().map(|f| f.id.as_str())
    }

    /// How many NaN/infinite/negative depth values reads have set to 0 so far (PNG16 cannot hold
    /// them, so this stays 0 for this format; kept for symmetry with the other readers).
    pub fn invalid_depth_count(&self) -> u64 {
        self.invalid.get()
    }
}

impl Dataset for FolderDataset {
    fn len(&self) -> usize {
        self.frames.len()
    }

    fn get(&self, index: usize) -> Result<Sample> {
        let f = super::frame_at(&self.frames, index, self)?;
        let rgb = Rgb::read_png(&f.rgb)?;
        let (w, h) = (rgb.width(), rgb.height());
        let mut depth = DepthMap::read_png16(&f.depth)?;
        check_same_size(&f.depth, "depth", &depth, w, h)?;
        self.invalid.sanitize(&mut depth);
        let sparse = match &f.sparse {
            Some(p) => {
                let mut s = DepthMap::read_png16(p)?;
                check_same_size(p, "sparse depth", &s, w, h)?;
                self.invalid.sanitize(&mut s);
                Some(s)
            }
            None => None,
        };
        let intrinsics = match &f.intrinsics {
            Some(p) => read_intrinsics_txt(p)?,
            None => self.manifest.intrinsics.expect("checked at open"),
        };
        Ok(Sample {
            rgb,
            depth,
            sparse,
            intrinsics,
            id: f.id.clone(),
        })
    }

    fn has_sparse(&self) -> bool {
        self.has_sparse
    }

    fn describe(&self) -> String {
        format!(
            "folder ({}) {} [{}]: {} frames{}{}",
            self.manifest.kind,
            self.root.display(),
            self.split.dir_name(),
            self.frames.len(),
            if self.has_sparse {
                ", with sparse depth"
            } else {
                ""
            },
            self.invalid.note()
        )
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::open::open;

    /// A small frame with distinct values everywhere: rgb8 codes, depth on the /256 grid, a few
    /// sparse points.
    pub(crate) fn sample(id: &str, w: usize, h: usize, with_sparse: bool) -> Sample {
        let bytes: Vec<u8> = (0..3 * w * h)
            .map(|i| ((i * 37 + id.len() * 11) % 256) as u8)
            .collect();
        let rgb = Rgb::from_rgb8(w, h, &bytes).unwrap();
        let depth = DepthMap::new(
            w,
            h,
            (0..w * h)
                .map(|i| {
                    if i % 5 == 0 {
                        0.0
                    } else {
                        (i as f32 * 13.0 + 256.0) / 256.0
                    }
                })
                .collect(),
        )
        .unwrap();
        let sparse = with_sparse.then(|| {
            let mut s = DepthMap::zeros(w, h);
            s.set(1, 1, depth.get(1, 1));
            s.set(w - 1, h - 1, depth.get(w - 1, h - 1));
            s
        });
        let intrinsics = Intrinsics {
            fx: 50.25,
            fy: 51.5,
            cx: w as f32 / 2.0 - 0.5,
            cy: h as f32 / 2.0 - 0.5,
        };
        Sample {
            rgb,
            depth,
            sparse,
            intrinsics,
            id: id.to_string(),
        }
    }

    pub(crate) fn manifest(w: usize, h: usize) -> Manifest {
        Manifest {
            kind: "user".into(),
            width: w,
            height: h,
            intrinsics: Some(Intrinsics {
                fx: 10.0,
                fy: 10.0,
                cx: 3.0,
                cy: 2.0,
            }),
            lidar: Some("planes=1".into()),
            generator: None,
            seed: Some(7),
            train: 0,
            val: 0,
        }
    }

    #[test]
    fn an_index_past_the_end_is_an_error_naming_the_dataset() {
        let dir = tempfile::tempdir().unwrap();
        let writer = FolderWriter::create(dir.path(), manifest(6, 4)).unwrap();
        writer
            .write(Split::Train, &sample("a", 6, 4, false))
            .unwrap();
        writer.finish().unwrap();
        let ds = FolderDataset::open(dir.path(), Split::Train).unwrap();
        assert!(ds.get(0).is_ok());
        let err = ds.get(1).unwrap_err().to_string();
        assert!(
            err.contains("frame index 1 out of range") && err.contains("1 frames"),
            "{err}"
        );
    }

    #[test]
    fn writer_reader_round_trip_is_bit_exact() {
        let dir = tempfile::tempdir().unwrap();
        let writer = FolderWriter::create(dir.path(), manifest(6, 4)).unwrap();
        let train: Vec<Sample> = ["b", "a", "c"]
            .iter()
            .map(|id| sample(id, 6, 4, true))
            .collect();
        // Parallel writes through &self.
        use rayon::prelude::*;
        train
            .par_iter()
            .try_for_each(|s| writer.write(Split::Train, s))
            .unwrap();
        writer
            .write(Split::Val, &sample("v0", 6, 4, false))
            .unwrap();
        let m = writer.finish().unwrap();
        assert_eq!((m.train, m.val), (3, 1));
        assert_eq!(Manifest::read(dir.path()).unwrap(), m);

        let ds = FolderDataset::open(dir.path(), Split::Train).unwrap();
        assert_eq!(ds.ids().collect::<Vec<_>>(), ["a", "b", "c"]);
        assert!(ds.has_sparse());
        for (i, want) in ["a", "b", "c"].iter().enumerate() {
            let got = ds.get(i).unwrap();
            let orig = train.iter().find(|s| s.id == *want).unwrap();
            assert_eq!(got.id, *want);
            assert_eq!(got.rgb.to_rgb8(), orig.rgb.to_rgb8());
            assert_eq!(got.rgb, orig.rgb);
            assert_eq!(got.depth, orig.depth);
            assert_eq!(got.sparse, orig.sparse);
            assert_eq!(got.intrinsics, orig.intrinsics);
        }
        let val = open(dir.path().to_str().unwrap(), Split::Val).unwrap();
        assert_eq!(val.len(), 1);
        assert!(!val.has_sparse());
        assert!(
            val.describe().starts_with("folder (user)") && val.describe().contains("1 frames"),
            "{}",
            val.describe()
        );
        assert!(val.get(0).unwrap().sparse.is_none());
        assert!(val.get(1).is_err());
    }

    #[test]
    fn intrinsics_fall_back_to_the_manifest() {
        let dir = tempfile::tempdir().unwrap();
        let w = FolderWriter::create(dir.path(), manifest(6, 4)).unwrap();
        w.write(Split::Val, &sample("x", 6, 4, false)).unwrap();
        w.finish().unwrap();
        std::fs::remove_file(dir.path().join("val/intrinsics/x.txt")).unwrap();
        let ds = FolderDataset::open(dir.path(), Split::Val).unwrap();
        assert_eq!(
            ds.get(0).unwrap().intrinsics,
            Intrinsics {
                fx: 10.0,
                fy: 10.0,
                cx: 3.0,
                cy: 2.0
            }
        );
        // Without the manifest's, the missing file is an error naming it.
        let mut m = Manifest::read(dir.path()).unwrap();
        m.intrinsics = None;
        std::fs::write(
            dir.path().join("manifest.json"),
            serde_json::to_string(&m).unwrap(),
        )
        .unwrap();
        let e = FolderDataset::open(dir.path(), Split::Val)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.txt is missing") && e.contains("no intrinsics"),
            "{e}"
        );
    }

    #[test]
    fn writer_rejects_bad_ids_sizes_duplicates_and_mixed_sparse() {
        let dir = tempfile::tempdir().unwrap();
        let w = FolderWriter::create(dir.path(), manifest(6, 4)).unwrap();
        let e = w
            .write(Split::Train, &sample("a/b", 6, 4, false))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`a/b`"), "{e}");
        let e = w
            .write(Split::Train, &sample("big", 7, 4, false))
            .unwrap_err()
            .to_string();
        assert!(e.contains("7x4") && e.contains("6x4"), "{e}");
        w.write(Split::Train, &sample("a", 6, 4, true)).unwrap();
        let e = w
            .write(Split::Train, &sample("a", 6, 4, true))
            .unwrap_err()
            .to_string();
        assert!(e.contains("written twice"), "{e}");
        w.write(Split::Train, &sample("b", 6, 4, false)).unwrap();
        let e = w.finish().unwrap_err().to_string();
        assert!(e.contains("1 of 2 train frames have sparse depth"), "{e}");
        assert!(!dir.path().join("manifest.json").exists());
    }

    #[test]
    fn reader_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        // No manifest.
        let e = FolderDataset::open(dir.path(), Split::Train).unwrap_err();
        assert!(
            matches!(e, Error::Io { .. }) && e.to_string().contains("manifest.json"),
            "{e}"
        );
        std::fs::write(dir.path().join("manifest.json"), "{\"kind\": 3}").unwrap();
        let e = FolderDataset::open(dir.path(), Split::Train)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a valid manifest"), "{e}");

        let w = FolderWriter::create(dir.path(), manifest(6, 4)).unwrap();
        for id in ["a", "b"] {
            w.write(Split::Train, &sample(id, 6, 4, true)).unwrap();
        }
        w.finish().unwrap();
        // Empty split.
        let e = FolderDataset::open(dir.path(), Split::Val).unwrap_err();
        assert!(
            matches!(e, Error::Dataset { .. }) && e.to_string().contains("no val frames"),
            "{e}"
        );
        std::fs::create_dir_all(dir.path().join("val/image")).unwrap();
        let e = open(dir.path().to_str().unwrap(), Split::Val)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("has no .png files"), "{e}");

        let t = dir.path().join("train");
        // Corrupt PNG.
        std::fs::write(t.join("groundtruth_depth/b.png"), b"not a png").unwrap();
        let ds = FolderDataset::open(dir.path(), Split::Train).unwrap();
        let e = ds.get(1).unwrap_err().to_string();
        assert!(
            e.contains("groundtruth_depth/b.png") && e.contains("not a readable PNG"),
            "{e}"
        );
        // Depth of another size.
        DepthMap::zeros(5, 4)
            .write_png16(&t.join("groundtruth_depth/b.png"))
            .unwrap();
        let e = ds.get(1).unwrap_err().to_string();
        assert!(
            e.contains("b.png") && e.contains("5x4") && e.contains("6x4"),
            "{e}"
        );
        // Sparse of another size.
        sample("b", 6, 4, false)
            .depth
            .write_png16(&t.join("groundtruth_depth/b.png"))
            .unwrap();
        DepthMap::zeros(6, 3)
            .write_png16(&t.join("velodyne_raw/b.png"))
            .unwrap();
        let e = ds.get(1).unwrap_err().to_string();
        assert!(
            e.contains("velodyne_raw/b.png") && e.contains("sparse depth is 6x3"),
            "{e}"
        );
        // Missing files are found at open.
        std::fs::remove_file(t.join("velodyne_raw/a.png")).unwrap();
        let e = FolderDataset::open(dir.path(), Split::Train)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("frame a") && e.contains("velodyne_raw/a.png is missing"),
            "{e}"
        );
        std::fs::remove_file(t.join("groundtruth_depth/a.png")).unwrap();
        let e = FolderDataset::open(dir.path(), Split::Train)
            .unwrap_err()
            .to_string();
        assert!(e.contains("groundtruth_depth/a.png is missing"), "{e}");
    }
}
