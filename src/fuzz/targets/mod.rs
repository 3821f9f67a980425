//! The fuzz targets: every reader of outside input, each with seeds written by the project's own
//! writers (and by hand where the writers cannot make the odd case) and a check of what it read.

mod configs;
mod images;
mod robot;

use super::{Input, Target, Verdict};
use crate::error::Result;
use crate::model::checkpoint::Network;
use crate::model::{ModelConfig, Preset, Variant};
use crate::optim::{Optimizer, OptimizerConfig, OptimizerKind};
use crate::train::{TrainConfig, TrainOverrides, TrainState};
use configs::*;
use depthfuse_core::Rng;
use depthfuse_core::data::kitti::{KittiDataset, VAL_SELECTION};
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::data::{Dataset, FolderDataset, FolderWriter, Manifest, NyuDataset, Split};
use depthfuse_core::image::{DepthMap, Intrinsics, Rgb, Sample};
use depthfuse_core::lidar::LidarSpec;
use depthfuse_core::synth::{SceneKind, SynthConfig};
use images::*;
use robot::*;
use std::path::Path;
use tch::Device;

pub(super) type Check = std::result::Result<Verdict, String>;

/// Every target, its seeds written under `seeds` (a scratch folder).
///
/// # Errors
/// A seed that cannot be written.
pub fn all(seeds: &Path) -> Result<Vec<Target>> {
    Ok(vec![
        Target {
            name: "png8",
            seeds: png_seeds(::image::ColorType::Rgb8),
            check: check_png8,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "png16",
            seeds: png_seeds(::image::ColorType::L16),
            check: check_png16,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "nyu-h5",
            seeds: h5_seeds(&seeds.join("h5"))?,
            check: check_nyu,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "kitti-tree",
            seeds: vec![kitti_tree(&seeds.join("kitti"))?],
            check: check_kitti,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "kitti-selection",
            seeds: vec![kitti_selection(&seeds.join("selection"))?],
            check: check_kitti_selection,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "folder",
            seeds: vec![folder_seed(&seeds.join("folder"))?],
            check: check_folder,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "intrinsics-txt",
            seeds: text_seeds(INTRINSICS_SEEDS),
            check: check_intrinsics,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "scans-jsonl",
            seeds: text_seeds(SCAN_SEEDS),
            check: check_scans,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "camera-info-yaml",
            seeds: text_seeds(CAMERA_INFO_SEEDS),
            check: check_camera_info,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "transform-yaml",
            seeds: text_seeds(TRANSFORM_SEEDS),
            check: check_transform,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "mcap-bag",
            seeds: vec![bag_seed(&seeds.join("bag"))?],
            check: check_bag,
            alloc_limit: BAG_ALLOC_LIMIT,
        },
        Target {
            name: "ros2-cdr",
            seeds: cdr_seeds(),
            check: check_cdr,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "kitti-calib",
            seeds: text_seeds(&[CALIB]),
            check: check_calib,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "sparsifier-spec",
            seeds: text_seeds(SPARSIFIER_SEEDS),
            check: check_sparsifier,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "lidar-spec",
            seeds: text_seeds(LIDAR_SEEDS),
            check: check_lidar,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "train-toml",
            seeds: toml_seeds(),
            check: check_train_toml,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "model-config-json",
            seeds: config_seeds(),
            check: check_model_config,
            alloc_limit: super::ALLOC_LIMIT,
        },
        Target {
            name: "checkpoint",
            seeds: vec![checkpoint_seed(&seeds.join("checkpoint"))?],
            check: check_checkpoint,
            alloc_limit: super::ALLOC_LIMIT,
        },
    ])
}

/// Every file under `root` with its path relative to it.
pub(super) fn read_tree(root: &Path) -> Result<Input> {
    fn walk(root: &Path, dir: &Path, out: &mut Input) -> std::io::Result<()> {
        let mut entries: Vec<_> = std::fs::read_dir(dir)?.collect::<std::io::Result<_>>()?;
        entries.sort_by_key(|e| e.path());
        for e in entries {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out)?;
            } else {
                let rel = p
                    .strip_prefix(root)
                    .expect("under root")
                    .to_string_lossy()
                    .into_owned();
                out.push((rel, std::fs::read(&p)?));
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(root, root, &mut out).map_err(|e| depthfuse_core::Error::io(root, e))?;
    Ok(out)
}

pub(super) fn one(name: &str, bytes: Vec<u8>) -> Input {
    vec![(name.to_string(), bytes)]
}

pub(super) fn text_seeds(texts: &[&str]) -> Vec<Input> {
    texts
        .iter()
        .map(|t| one("input.txt", t.as_bytes().to_vec()))
        .collect()
}

/// The error must name the input: its folder (every file of it lies under that folder).
pub(super) fn rejected(e: impl std::fmt::Display, dir: &Path) -> Check {
    let msg = e.to_string();
    if msg.contains(&*dir.to_string_lossy()) {
        Ok(Verdict::Rejected(msg))
    } else {
        Err(format!("the error does not name the input: {msg}"))
    }
}

/// Values a reader may hand on: sizes that agree, colours in [0, 1], depths finite and >= 0,
/// a camera with finite parameters and positive focal lengths.
pub(super) fn check_sample(s: &Sample) -> std::result::Result<(), String> {
    let (w, h) = (s.rgb.width(), s.rgb.height());
    check_rgb(&s.rgb)?;
    for (what, d) in [("depth", Some(&s.depth)), ("sparse", s.sparse.as_ref())] {
        let Some(d) = d else { continue };
        check_depth(d)?;
        if (d.width(), d.height()) != (w, h) {
            return Err(format!(
                "{what} is {}x{}, rgb {w}x{h}",
                d.width(),
                d.height()
            ));
        }
    }
    check_intrinsics_value(&s.intrinsics)
}

pub(super) fn check_rgb(rgb: &Rgb) -> std::result::Result<(), String> {
    if rgb.data().len() != 3 * rgb.width() * rgb.height() || rgb.width() == 0 || rgb.height() == 0 {
        return Err(format!(
            "rgb {}x{} with {} values",
            rgb.width(),
            rgb.height(),
            rgb.data().len()
        ));
    }
    if rgb.data().iter().any(|v| !(0.0..=1.0).contains(v)) {
        return Err("rgb value outside [0, 1]".into());
    }
    Ok(())
}

pub(super) fn check_depth(d: &DepthMap) -> std::result::Result<(), String> {
    if d.data().len() != d.width() * d.height() || d.width() == 0 || d.height() == 0 {
        return Err(format!(
            "depth {}x{} with {} values",
            d.width(),
            d.height(),
            d.data().len()
        ));
    }
    if d.data().iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return Err("depth value NaN, infinite or negative".into());
    }
    Ok(())
}

pub(super) fn check_intrinsics_value(k: &Intrinsics) -> std::result::Result<(), String> {
    let finite = [k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite());
    if !finite || k.fx <= 0.0 || k.fy <= 0.0 {
        return Err(format!("intrinsics {k:?}"));
    }
    Ok(())
}

/// Opens a split and reads every frame; any frame error is the verdict.
pub(super) fn read_dataset<D: Dataset>(
    dir: &Path,
    open: impl Fn(&Path, Split) -> depthfuse_core::Result<D>,
    splits: &[Split],
) -> Check {
    for &split in splits {
        let ds = match open(dir, split) {
            Ok(ds) => ds,
            Err(e) => return rejected(e, dir),
        };
        for i in 0..ds.len() {
            match ds.get(i) {
                Ok(s) => check_sample(&s)?,
                Err(e) => return rejected(e, dir),
            }
        }
    }
    Ok(Verdict::Accepted)
}
