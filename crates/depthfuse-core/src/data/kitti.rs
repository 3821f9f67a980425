//! KITTI depth completion (Uhrig et al., 3DV 2017). Depth PNGs are uint16, metres = value / 256,
//! 0 = invalid. Two layouts are read:
//!
//! * the train/val tree: `<root>/{train,val}/<drive>/proj_depth/{velodyne_raw,groundtruth}/image_0{2,3}/<frame>.png`,
//!   with the camera images merged into the drive folder (`<root>/<split>/<drive>/image_0X/data/<frame>.png`)
//!   or beside it (`<root>/data_rgb/<split>/<drive>/image_0X/data/<frame>.png`). Intrinsics come
//!   from `P_rect_0X` of a `calib_cam_to_cam.txt` found at `<root>/<split>/<drive>/` or
//!   `<root>/<date>/` (date = the first 10 characters of the drive name), else the KITTI default
//!   [`KITTI_INTRINSICS`] (calibrated for 2011_09_26, 1242x375; used unscaled for the other
//!   dates' slightly different rectified sizes). Ids are `<drive>/image_0X/<frame>`.
//! * `val_selection_cropped/{image,velodyne_raw,groundtruth_depth,intrinsics}` (1000 frames,
//!   1216x352): `<drive>_image_<frame>_image_0X.png`, the other folders' names with `image`
//!   replaced by `velodyne_raw` / `groundtruth_depth`, and `intrinsics/<image stem>.txt` holding
//!   K's 9 floats. `root` may be the folder itself or its parent; it has only a val split.
//!   Ids are the image file stems.
//!
//! Every frame has `sparse` = its `velodyne_raw` depth.

use super::{
    Dataset, InvalidDepth, Split, check_same_size, dataset_err, has_ext, read_intrinsics_txt,
    sorted_entries, stem,
};
use crate::error::{Error, Result};
use crate::image::{DepthMap, Intrinsics, Rgb, Sample};
use std::path::{Path, PathBuf};

/// Name of the selected validation set's folder.
pub const VAL_SELECTION: &str = "val_selection_cropped";

/// The KITTI default camera (2011_09_26 calibration, `P_rect_02`, 1242x375).
pub const KITTI_INTRINSICS: Intrinsics = Intrinsics {
    fx: 721.5377,
    fy: 721.5377,
    cx: 609.5593,
    cy: 172.854,
};

const CAMERAS: [&str; 2] = ["image_02", "image_03"];
const SELECTION_DIRS: [&str; 4] = ["image", "velodyne_raw", "groundtruth_depth", "intrinsics"];

/// True when `dir` looks like `val_selection_cropped` itself.
pub fn is_val_selection(dir: &Path) -> bool {
    SELECTION_DIRS.iter().all(|d| dir.join(d).is_dir())
        && (dir.file_name().is_some_and(|n| n == VAL_SELECTION)
            || sorted_entries(&dir.join("image"))
                .unwrap_or_default()
                .iter()
                .any(|p| stem(p).contains("_image_")))
}

/// Reads the `P_rect_<camera>` line (camera `"02"` or `"03"`) of a KITTI `calib_cam_to_cam.txt`.
///
/// # Errors
/// [`Error::Io`] when unreadable, [`Error::Format`] when the line is missing or not 12 numbers.
pub fn read_calib_cam_to_cam(path: &Path, camera: &str) -> Result<Intrinsics> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let key = format!("P_rect_{camera}:");
    let line = text
        .lines()
        .find_map(|l| l.trim().strip_prefix(key.as_str()))
        .ok_or_else(|| Error::format(path, format!("no `{key}` line")))?;
    let p: Vec<f32> = line
        .split_whitespace()
        .map(|t| {
            t.parse::<f32>()
                .map_err(|_| Error::format(path, format!("`{key}`: `{t}` is not a number")))
        })
        .collect::<Result<_>>()?;
    let usable = p.len() == 12
        && [p[0], p[2], p[5], p[6]].iter().all(|v| v.is_finite())
        && p[0] > 0.0
        && p[5] > 0.0;
    if !usable {
        return Err(Error::format(
            path,
            format!(
                "`{key}` must be a 3x4 matrix (12 numbers) with finite fx, fy > 0 and cx, cy, found {p:?}"
            ),
        ));
    }
    Ok(Intrinsics {
        fx: p[0],
        fy: p[5],
        cx: p[2],
        cy: p[6],
    })
}

#[derive(Debug)]
enum KSource {
    Fixed(Intrinsics),
    File(PathBuf),
}

#[derive(Debug)]
struct KittiFrame {
    id: String,
    rgb: PathBuf,
    sparse: PathBuf,
    depth: PathBuf,
    intrinsics: KSource,
}

/// A split of KITTI depth completion (either layout).
#[derive(Debug)]
pub struct KittiDataset {
    root: PathBuf,
    split: Split,
    layout: &'static str,
    frames: Vec<KittiFrame>,
    invalid: InvalidDepth,
}

impl KittiDataset {
    /// Lists the frames of `split` at `root` (see the module docs for the layouts) and checks that
    /// each ground truth has its velodyne_raw, camera image and intrinsics.
    ///
    /// # Errors
    /// [`Error::Dataset`] when no layout is found, a file is missing (named), the split is empty,
    /// or a train split is asked of `val_selection_cropped`.
    pub fn open(root: &Path, split: Split) -> Result<Self> {
        let (layout, frames) = if is_val_selection(root) {
            if split == Split::Train {
                return Err(dataset_err(
                    root,
                    "val_selection_cropped holds only validation frames; there is no train split",
                ));
            }
            ("kitti val_selection_cropped", list_selection(root)?)
        } else if root.join(split.dir_name()).is_dir() {
            ("kitti", list_tree(root, split)?)
        } else if split == Split::Val && root.join(VAL_SELECTION).is_dir() {
            (
                "kitti val_selection_cropped",
                list_selection(&root.join(VAL_SELECTION))?,
            )
        } else {
            return Err(dataset_err(
                root,
                format!(
                    "no KITTI {} split: neither {}/<drive>/proj_depth nor {VAL_SELECTION}",
                    split.dir_name(),
                    split.dir_name()
                ),
            ));
        };
        if frames.is_empty() {
            return Err(dataset_err(
                root,
                format!("no {} frames found ({layout} layout)", split.dir_name()),
            ));
        }
        Ok(KittiDataset {
            root: root.to_path_buf(),
            split,
            layout,
            frames,
            invalid: InvalidDepth::default(),
        })
    }

    /// How many NaN/infinite/negative depth values reads have set to 0 so far (PNG16 cannot hold
    /// them, so this stays 0; kept for symmetry with the other readers).
    pub fn invalid_depth_count(&self) -> u64 {
        self.invalid.get()
    }

    /// The frame ids, in index order.
    pub fn ids(&self) -> impl Iterator<Item = &str> {
        self.frames.iter().map(|f| f.id.as_str())
    }
}

fn require(root: &Path, p: PathBuf, what: &str) -> Result<PathBuf> {
    if p.is_file() {
        Ok(p)
    } else {
        Err(dataset_err(
            root,
            format!("{what} {} is missing", p.display()),
        ))
    }
}

fn list_tree(root: &Path, split: Split) -> Result<Vec<KittiFrame>> {
    let split_dir = root.join(split.dir_name());
    let mut frames = Vec::new();
    for drive_dir in sorted_entries(&split_dir)?
        .into_iter()
        .filter(|p| p.join("proj_depth").is_dir())
    {
        let drive = drive_dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        for cam in CAMERAS {
            let gt_dir = drive_dir.join("proj_depth/groundtruth").join(cam);
            if !gt_dir.is_dir() {
                continue;
            }
            let intrinsics = tree_intrinsics(root, &drive_dir, &drive, &cam[6..])?;
            for gt in sorted_entries(&gt_dir)?
                .into_iter()
                .filter(|p| has_ext(p, "png"))
            {
                let name = gt.file_name().expect("listed file").to_owned();
                let id = format!("{drive}/{cam}/{}", stem(&gt));
                let sparse = require(
                    root,
                    drive_dir
                        .join("proj_depth/velodyne_raw")
                        .join(cam)
                        .join(&name),
                    "velodyne_raw",
                )?;
                let merged = drive_dir.join(cam).join("data").join(&name);
                let beside = root
                    .join("data_rgb")
                    .join(split.dir_name())
                    .join(&drive)
                    .join(cam)
                    .join("data")
                    .join(&name);
                let rgb = if merged.is_file() {
                    merged
                } else if beside.is_file() {
                    beside
                } else {
                    return Err(dataset_err(
                        root,
                        format!(
                            "frame {id}: no camera image at {} nor {}",
                            merged.display(),
                            beside.display()
                        ),
                    ));
                };
                frames.push(KittiFrame {
                    id,
                    rgb,
                    sparse,
                    depth: gt,
                    intrinsics: KSource::Fixed(intrinsics),
                });
            }
        }
    }
    Ok(frames)
}

fn tree_intrinsics(root: &Path, drive_dir: &Path, drive: &str, camera: &str) -> Result<Intrinsics> {
    let mut candidates = vec![drive_dir.join("calib_cam_to_cam.txt")];
    if let Some(date) = drive.get(..10) {
        candidates.push(root.join(date).join("calib_cam_to_cam.txt"));
    }
    match candidates.into_iter().find(|p| p.is_file()) {
        Some(p) => read_calib_cam_to_cam(&p, camera),
        None => Ok(KITTI_INTRINSICS),
    }
}

fn list_selection(dir: &Path) -> Result<Vec<KittiFrame>> {
    let mut frames = Vec::new();
    for rgb in sorted_entries(&dir.join("image"))?
        .into_iter()
        .filter(|p| has_ext(p, "png"))
    {
        let id = stem(&rgb);
        if !id.contains("_image_") {
            return Err(dataset_err(
                dir,
                format!(
                    "{}: expected a name like <drive>_image_<frame>_image_0X.png",
                    rgb.display()
                ),
            ));
        }
        let other = |sub: &str| {
            dir.join(sub).join(format!(
                "{}.png",
                id.replacen("_image_", &format!("_{sub}_"), 1)
            ))
        };
        let sparse = require(dir, other("velodyne_raw"), "velodyne_raw")?;
        let depth = require(dir, other("groundtruth_depth"), "groundtruth_depth")?;
        let k = require(
            dir,
            dir.join("intrinsics").join(format!("{id}.txt")),
            "intrinsics",
        )?;
        frames.push(KittiFrame {
            id,
            rgb,
            sparse,
            depth,
            intrinsics: KSource::File(k),
        });
    }
    Ok(frames)
}

impl Dataset for KittiDataset {
    fn len(&self) -> usize {
        self.frames.len()
    }

    fn get(&self, index: usize) -> Result<Sample> {
        let f = super::frame_at(&self.frames, index, self)?;
        let rgb = Rgb::read_png(&f.rgb)?;
        let (w, h) = (rgb.width(), rgb.height());
        let mut depth = DepthMap::read_png16(&f.depth)?;
        check_same_size(&f.depth, "groundtruth depth", &depth, w, h)?;
        self.invalid.sanitize(&mut depth);
        let mut sparse = DepthMap::read_png16(&f.sparse)?;
        check_same_size(&f.sparse, "velodyne_raw depth", &sparse, w, h)?;
        self.invalid.sanitize(&mut sparse);
        let intrinsics = match &f.intrinsics {
            KSource::Fixed(k) => *k,
            KSource::File(p) => read_intrinsics_txt(p)?,
        };
        Ok(Sample {
            rgb,
            depth,
            sparse: Some(sparse),
            intrinsics,
            id: f.id.clone(),
        })
    }

    fn has_sparse(&self) -> bool {
        true
    }

    fn describe(&self) -> String {
        format!(
            "{} {} [{}]: {} frames{}",
            self.layout,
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
    use crate::data::write_intrinsics_txt;
    use crate::open::open;

    fn depth(w: usize, h: usize, k: f32) -> DepthMap {
        DepthMap::new(
            w,
            h,
            (0..w * h)
                .map(|i| {
                    if i % 3 == 0 {
                        0.0
                    } else {
                        (i as f32 + k) / 256.0
                    }
                })
                .collect(),
        )
        .unwrap()
    }

    fn rgb(w: usize, h: usize) -> Rgb {
        Rgb::from_rgb8(
            w,
            h,
            &(0..3 * w * h).map(|i| (i % 251) as u8).collect::<Vec<_>>(),
        )
        .unwrap()
    }

    /// A tree with one drive, camera 02 frames 5 and 6 (rgb merged) and camera 03 frame 5 (rgb in data_rgb).
    fn tree(root: &Path) {
        let drive = root.join("train/2011_09_26_drive_0001_sync");
        for (cam, frame) in [
            ("image_02", "0000000005"),
            ("image_02", "0000000006"),
            ("image_03", "0000000005"),
        ] {
            let pd = drive.join("proj_depth");
            depth(4, 3, 1.0)
                .write_png16(
                    &pd.join("groundtruth")
                        .join(cam)
                        .join(format!("{frame}.png")),
                )
                .unwrap();
            depth(4, 3, 2.0)
                .write_png16(
                    &pd.join("velodyne_raw")
                        .join(cam)
                        .join(format!("{frame}.png")),
                )
                .unwrap();
            let rgb_dir = if cam == "image_02" {
                drive.join(cam).join("data")
            } else {
                root.join("data_rgb/train/2011_09_26_drive_0001_sync")
                    .join(cam)
                    .join("data")
            };
            rgb(4, 3)
                .write_png(&rgb_dir.join(format!("{frame}.png")))
                .unwrap();
        }
    }

    #[test]
    fn reads_the_train_tree_with_both_rgb_locations() {
        let dir = tempfile::tempdir().unwrap();
        tree(dir.path());
        let ds = open(dir.path().to_str().unwrap(), Split::Train).unwrap();
        assert_eq!(ds.len(), 3);
        assert!(ds.has_sparse());
        let s = ds.get(2).unwrap();
        assert_eq!(s.id, "2011_09_26_drive_0001_sync/image_03/0000000005");
        assert_eq!(s.depth, depth(4, 3, 1.0));
        assert_eq!(s.sparse, Some(depth(4, 3, 2.0)));
        assert_eq!(s.rgb, rgb(4, 3));
        assert_eq!(s.intrinsics, KITTI_INTRINSICS);
        assert_eq!(s.depth.get(1, 0), 2.0 / 256.0);
        // No val split in this tree.
        let e = KittiDataset::open(dir.path(), Split::Val).unwrap_err();
        assert!(
            matches!(e, Error::Dataset { .. }) && e.to_string().contains("no KITTI val split"),
            "{e}"
        );
    }

    #[test]
    fn calib_file_overrides_the_default_intrinsics() {
        let dir = tempfile::tempdir().unwrap();
        tree(dir.path());
        let calib = "calib_time: 09-Jan-2012 13:57:47\n\
            P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03\n\
            P_rect_03: 7.0e+02 0.0 6.0e+02 -3.395242e+02 0.0 7.1e+02 1.7e+02 2.199936e+00 0.0 0.0 1.0 2.729905e-03\n";
        std::fs::create_dir_all(dir.path().join("2011_09_26")).unwrap();
        std::fs::write(dir.path().join("2011_09_26/calib_cam_to_cam.txt"), calib).unwrap();
        let ds = KittiDataset::open(dir.path(), Split::Train).unwrap();
        assert_eq!(ds.get(0).unwrap().intrinsics, KITTI_INTRINSICS);
        assert_eq!(
            ds.get(2).unwrap().intrinsics,
            Intrinsics {
                fx: 700.0,
                fy: 710.0,
                cx: 600.0,
                cy: 170.0
            }
        );
        std::fs::write(
            dir.path().join("2011_09_26/calib_cam_to_cam.txt"),
            "P_rect_02: 1 2 3\n",
        )
        .unwrap();
        let e = KittiDataset::open(dir.path(), Split::Train)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("calib_cam_to_cam.txt") && e.contains("12 numbers"),
            "{e}"
        );
    }

    #[test]
    fn tree_errors_name_the_missing_or_bad_file() {
        let dir = tempfile::tempdir().unwrap();
        tree(dir.path());
        let drive = dir.path().join("train/2011_09_26_drive_0001_sync");
        // Corrupt and mis-sized PNGs are found when read.
        std::fs::write(
            drive.join("proj_depth/groundtruth/image_02/0000000006.png"),
            b"\x89PNG broken",
        )
        .unwrap();
        DepthMap::zeros(4, 2)
            .write_png16(&drive.join("proj_depth/velodyne_raw/image_02/0000000005.png"))
            .unwrap();
        let ds = KittiDataset::open(dir.path(), Split::Train).unwrap();
        let e = ds.get(1).unwrap_err().to_string();
        assert!(
            e.contains("groundtruth/image_02/0000000006.png") && e.contains("not a readable PNG"),
            "{e}"
        );
        let e = ds.get(0).unwrap_err().to_string();
        assert!(
            e.contains("velodyne_raw/image_02/0000000005.png")
                && e.contains("4x2")
                && e.contains("4x3"),
            "{e}"
        );
        // Missing files are found at open.
        std::fs::remove_file(drive.join("image_02/data/0000000005.png")).unwrap();
        let e = KittiDataset::open(dir.path(), Split::Train)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no camera image") && e.contains("data_rgb/train"),
            "{e}"
        );
        std::fs::remove_file(drive.join("proj_depth/velodyne_raw/image_02/0000000005.png"))
            .unwrap();
        let e = KittiDataset::open(dir.path(), Split::Train)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("velodyne_raw") && e.contains("0000000005.png is missing"),
            "{e}"
        );
        // An empty split.
        let empty = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(empty.path().join("val/drive_x/proj_depth")).unwrap();
        let e = open(&format!("{}:kitti", empty.path().display()), Split::Val)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("no val frames"), "{e}");
    }

    fn selection(dir: &Path) {
        let k = Intrinsics {
            fx: 721.5377,
            fy: 721.5377,
            cx: 596.5593,
            cy: 149.854,
        };
        for frame in ["0000000005", "0000000010"] {
            let stem = format!("2011_09_26_drive_0002_sync_image_{frame}_image_02");
            rgb(4, 3)
                .write_png(&dir.join("image").join(format!("{stem}.png")))
                .unwrap();
            let v = format!("2011_09_26_drive_0002_sync_velodyne_raw_{frame}_image_02.png");
            depth(4, 3, 3.0)
                .write_png16(&dir.join("velodyne_raw").join(v))
                .unwrap();
            let g = format!("2011_09_26_drive_0002_sync_groundtruth_depth_{frame}_image_02.png");
            depth(4, 3, 4.0)
                .write_png16(&dir.join("groundtruth_depth").join(g))
                .unwrap();
            write_intrinsics_txt(&dir.join("intrinsics").join(format!("{stem}.txt")), &k).unwrap();
        }
    }

    #[test]
    fn reads_val_selection_from_itself_or_its_parent() {
        let dir = tempfile::tempdir().unwrap();
        let sel = dir.path().join(VAL_SELECTION);
        selection(&sel);
        for root in [&sel, dir.path()] {
            let ds = open(root.to_str().unwrap(), Split::Val).unwrap();
            assert_eq!(ds.len(), 2);
            assert!(
                ds.describe().starts_with("kitti val_selection_cropped"),
                "{}",
                ds.describe()
            );
            let s = ds.get(1).unwrap();
            assert_eq!(s.id, "2011_09_26_drive_0002_sync_image_0000000010_image_02");
            assert_eq!(s.sparse, Some(depth(4, 3, 3.0)));
            assert_eq!(s.depth, depth(4, 3, 4.0));
            assert_eq!(s.intrinsics.cx, 596.5593);
        }
        let e = KittiDataset::open(&sel, Split::Train)
            .unwrap_err()
            .to_string();
        assert!(e.contains("only validation frames"), "{e}");
        std::fs::remove_file(
            sel.join("intrinsics/2011_09_26_drive_0002_sync_image_0000000010_image_02.txt"),
        )
        .unwrap();
        let e = KittiDataset::open(&sel, Split::Val)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("intrinsics") && e.contains("_0000000010_image_02.txt is missing"),
            "{e}"
        );
        std::fs::remove_file(sel.join("groundtruth_depth/2011_09_26_drive_0002_sync_groundtruth_depth_0000000005_image_02.png")).unwrap();
        let e = KittiDataset::open(&sel, Split::Val)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("groundtruth_depth_0000000005_image_02.png is missing"),
            "{e}"
        );
    }
}
