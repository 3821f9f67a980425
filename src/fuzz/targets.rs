//! The fuzz targets: every reader of outside input, each with seeds written by the project's own
//! writers (and by hand where the writers cannot make the odd case) and a check of what it read.

use super::{Input, Target, Verdict};
use crate::error::Result;
use crate::model::checkpoint::Network;
use crate::model::{ModelConfig, Preset, Variant};
use crate::optim::{Optimizer, OptimizerConfig, OptimizerKind};
use crate::train::{TrainConfig, TrainOverrides, TrainState};
use depthfuse_core::Rng;
use depthfuse_core::data::kitti::{KittiDataset, VAL_SELECTION};
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::data::{Dataset, FolderDataset, FolderWriter, Manifest, NyuDataset, Split};
use depthfuse_core::image::{DepthMap, Intrinsics, Rgb, Sample};
use depthfuse_core::lidar::LidarSpec;
use depthfuse_core::synth::{SceneKind, SynthConfig};
use std::path::Path;
use tch::Device;

type Check = std::result::Result<Verdict, String>;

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
fn read_tree(root: &Path) -> Result<Input> {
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

fn one(name: &str, bytes: Vec<u8>) -> Input {
    vec![(name.to_string(), bytes)]
}

fn text_seeds(texts: &[&str]) -> Vec<Input> {
    texts
        .iter()
        .map(|t| one("input.txt", t.as_bytes().to_vec()))
        .collect()
}

/// The error must name the input: its folder (every file of it lies under that folder).
fn rejected(e: impl std::fmt::Display, dir: &Path) -> Check {
    let msg = e.to_string();
    if msg.contains(&*dir.to_string_lossy()) {
        Ok(Verdict::Rejected(msg))
    } else {
        Err(format!("the error does not name the input: {msg}"))
    }
}

/// Values a reader may hand on: sizes that agree, colours in [0, 1], depths finite and >= 0,
/// a camera with finite parameters and positive focal lengths.
fn check_sample(s: &Sample) -> std::result::Result<(), String> {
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

fn check_rgb(rgb: &Rgb) -> std::result::Result<(), String> {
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

fn check_depth(d: &DepthMap) -> std::result::Result<(), String> {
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

fn check_intrinsics_value(k: &Intrinsics) -> std::result::Result<(), String> {
    let finite = [k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite());
    if !finite || k.fx <= 0.0 || k.fy <= 0.0 {
        return Err(format!("intrinsics {k:?}"));
    }
    Ok(())
}

/// Opens a split and reads every frame; any frame error is the verdict.
fn read_dataset<D: Dataset>(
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

// ---- PNG ----

/// 8- and 16-bit PNGs of every colour type at a few sizes, and headers declaring huge sizes.
fn png_seeds(first: ::image::ColorType) -> Vec<Input> {
    use ::image::{ColorType, DynamicImage};
    let mut seeds = Vec::new();
    let colours = [
        first,
        ColorType::L8,
        ColorType::La8,
        ColorType::Rgb8,
        ColorType::Rgba8,
        ColorType::L16,
        ColorType::La16,
        ColorType::Rgb16,
        ColorType::Rgba16,
    ];
    for (i, &colour) in colours.iter().enumerate() {
        for (w, h) in [(1, 1), (7, 3), (24, 16)] {
            let mut img = DynamicImage::new(w, h, colour);
            if let Some(buf) = img.as_mut_rgb8() {
                buf.pixels_mut()
                    .enumerate()
                    .for_each(|(j, p)| p.0 = [j as u8, (j as u8).wrapping_mul(3), 200]);
            }
            if let Some(buf) = img.as_mut_luma16() {
                buf.pixels_mut()
                    .enumerate()
                    .for_each(|(j, p)| p.0 = [(j * 997 + i) as u16]);
            }
            let mut bytes = Vec::new();
            img.write_to(
                &mut std::io::Cursor::new(&mut bytes),
                ::image::ImageFormat::Png,
            )
            .expect("PNG encodes");
            seeds.push(one("image.png", bytes));
        }
    }
    // A 1x1 grey 16-bit PNG whose header claims huge sizes (checksums fixed).
    let small = seeds[3 * 5][0].1.clone();
    for (w, h) in [
        (0x7fff_ffffu32, 1u32),
        (100_000, 100_000),
        (16_385, 16_385),
        (1, 0),
    ] {
        let mut b = small.clone();
        b[16..20].copy_from_slice(&w.to_be_bytes());
        b[20..24].copy_from_slice(&h.to_be_bytes());
        super::fix_png_crcs(&mut b);
        seeds.push(one("image.png", b));
    }
    seeds
}

fn check_png8(dir: &Path) -> Check {
    match Rgb::read_png(&dir.join("image.png")) {
        Ok(rgb) => check_rgb(&rgb).map(|()| Verdict::Accepted),
        Err(e) => rejected(e, dir),
    }
}

fn check_png16(dir: &Path) -> Check {
    match DepthMap::read_png16(&dir.join("image.png")) {
        Ok(d) => check_depth(&d).map(|()| Verdict::Accepted),
        Err(e) => rejected(e, dir),
    }
}

// ---- NYU h5 ----

/// Sparse-to-dense frames: a valid one, then wrong dataset names, dtypes and shapes, NaN and
/// Inf depth, and a chunked frame that declares 3 x 100000 x 100000 pixels without storing them.
fn h5_seeds(dir: &Path) -> Result<Vec<Input>> {
    let (h, w) = (6usize, 8usize);
    let rgb: Vec<u8> = (0..3 * h * w).map(|i| (i * 5) as u8).collect();
    let depth: Vec<f32> = (0..h * w).map(|i| 1.0 + i as f32 / 10.0).collect();
    let mut odd_depth = depth.clone();
    odd_depth[..4].copy_from_slice(&[f32::NAN, f32::INFINITY, -1.0, f32::NEG_INFINITY]);
    type Build = Box<dyn Fn(&hdf5::File) -> hdf5::Result<()>>;
    let rgb_ok = {
        let rgb = rgb.clone();
        move |f: &hdf5::File, name: &str| -> hdf5::Result<()> {
            f.new_dataset::<u8>()
                .shape([3, h, w])
                .create(name)?
                .write_raw(&rgb)
        }
    };
    let depth_ok = move |f: &hdf5::File, name: &str, d: &[f32]| -> hdf5::Result<()> {
        f.new_dataset::<f32>()
            .shape([h, w])
            .create(name)?
            .write_raw(d)
    };
    let variants: Vec<Build> = vec![
        Box::new({
            let (r, d) = (rgb_ok.clone(), depth.clone());
            move |f| r(f, "rgb").and_then(|()| depth_ok(f, "depth", &d))
        }),
        Box::new({
            let (r, d) = (rgb_ok.clone(), odd_depth.clone());
            move |f| r(f, "rgb").and_then(|()| depth_ok(f, "depth", &d))
        }),
        Box::new({
            let (r, d) = (rgb_ok.clone(), depth.clone());
            move |f| r(f, "RGB").and_then(|()| depth_ok(f, "depths", &d))
        }),
        Box::new({
            let d = depth.clone();
            move |f| {
                f.new_dataset::<u16>()
                    .shape([3, h, w])
                    .create("rgb")?
                    .write_raw(&vec![7u16; 3 * h * w])?;
                depth_ok(f, "depth", &d)
            }
        }),
        Box::new({
            let (rgb, d) = (rgb.clone(), depth.clone());
            move |f| {
                // HWC instead of CHW.
                f.new_dataset::<u8>()
                    .shape([h, w, 3])
                    .create("rgb")?
                    .write_raw(&rgb)?;
                depth_ok(f, "depth", &d)
            }
        }),
        Box::new({
            let r = rgb_ok.clone();
            move |f| {
                r(f, "rgb")?;
                f.new_dataset::<i32>()
                    .shape([h, w])
                    .create("depth")?
                    .write_raw(&vec![3i32; h * w])
            }
        }),
        Box::new({
            let r = rgb_ok.clone();
            move |f| {
                r(f, "rgb")?;
                f.new_dataset::<f64>()
                    .shape([1, h, w])
                    .create("depth")?
                    .write_raw(&vec![2.0f64; h * w])
            }
        }),
        Box::new({
            let r = rgb_ok.clone();
            move |f| {
                r(f, "rgb")?;
                f.new_dataset::<f64>()
                    .shape([h, w])
                    .create("depth")?
                    .write_raw(&vec![f64::MAX; h * w])
            }
        }),
        Box::new(move |f| {
            f.new_dataset::<u8>().shape([3, 0, 0]).create("rgb")?;
            f.new_dataset::<f32>().shape([0, 0]).create("depth")?;
            Ok(())
        }),
        Box::new(move |f| {
            let big = 100_000usize;
            f.new_dataset::<u8>()
                .chunk([1, 16, 16])
                .shape([3, big, big])
                .create("rgb")?;
            f.new_dataset::<f32>()
                .chunk([16, 16])
                .shape([big, big])
                .create("depth")?;
            Ok(())
        }),
    ];
    let mut seeds = Vec::new();
    for (i, build) in variants.iter().enumerate() {
        let path = dir.join(format!("{i}.h5"));
        std::fs::create_dir_all(dir).map_err(|e| depthfuse_core::Error::io(dir, e))?;
        let file = hdf5::File::create(&path)
            .map_err(|e| depthfuse_core::Error::format(&path, e.to_string()))?;
        build(&file)
            .and_then(|()| file.close())
            .map_err(|e| depthfuse_core::Error::format(&path, e.to_string()))?;
        let bytes = std::fs::read(&path).map_err(|e| depthfuse_core::Error::io(&path, e))?;
        seeds.push(one("train/scene/00001.h5", bytes));
    }
    Ok(seeds)
}

fn check_nyu(dir: &Path) -> Check {
    read_dataset(dir, NyuDataset::open, &[Split::Train])
}

// ---- KITTI ----

fn write_frame_files(rgb: &Path, sparse: &Path, depth: &Path, seed: u64) -> Result<()> {
    let (w, h) = (12, 5);
    let mut rng = Rng::new(seed);
    let bytes: Vec<u8> = (0..3 * w * h).map(|_| rng.below(256) as u8).collect();
    Rgb::from_rgb8(w, h, &bytes)?.write_png(rgb)?;
    let d: Vec<f32> = (0..w * h)
        .map(|i| {
            if i % 3 == 0 {
                0.0
            } else {
                2.0 + (i as f32) / 8.0
            }
        })
        .collect();
    DepthMap::new(w, h, d.clone())?.write_png16(depth)?;
    let s: Vec<f32> = d
        .iter()
        .enumerate()
        .map(|(i, &v)| if i % 5 == 0 { v } else { 0.0 })
        .collect();
    DepthMap::new(w, h, s)?.write_png16(sparse)?;
    Ok(())
}

const CALIB: &str = "calib_time: 09-Jan-2012 13:57:47\n\
P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03\n\
P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03\n";

/// A train tree: one drive, two frames of camera 02, its calibration file.
fn kitti_tree(root: &Path) -> Result<Input> {
    let drive = root.join("train/2011_09_26_drive_0001_sync");
    for (i, frame) in ["0000000005", "0000000006"].iter().enumerate() {
        let name = format!("{frame}.png");
        write_frame_files(
            &drive.join("image_02/data").join(&name),
            &drive.join("proj_depth/velodyne_raw/image_02").join(&name),
            &drive.join("proj_depth/groundtruth/image_02").join(&name),
            i as u64,
        )?;
    }
    depthfuse_core::image::write_atomic(&drive.join("calib_cam_to_cam.txt"), CALIB.as_bytes())?;
    read_tree(root)
}

fn check_kitti(dir: &Path) -> Check {
    read_dataset(dir, KittiDataset::open, &[Split::Train])
}

/// `val_selection_cropped` with one frame and its intrinsics file.
fn kitti_selection(root: &Path) -> Result<Input> {
    let sel = root.join(VAL_SELECTION);
    let stem = "2011_09_26_drive_0002_sync_image_0000000005_image_02";
    write_frame_files(
        &sel.join("image").join(format!("{stem}.png")),
        &sel.join("velodyne_raw/2011_09_26_drive_0002_sync_velodyne_raw_0000000005_image_02.png"),
        &sel.join("groundtruth_depth/2011_09_26_drive_0002_sync_groundtruth_depth_0000000005_image_02.png"),
        7,
    )?;
    depthfuse_core::image::write_atomic(
        &sel.join("intrinsics").join(format!("{stem}.txt")),
        INTRINSICS_SEEDS[0].as_bytes(),
    )?;
    read_tree(root)
}

fn check_kitti_selection(dir: &Path) -> Check {
    read_dataset(dir, KittiDataset::open, &[Split::Val])
}

// ---- folder ----

/// A folder dataset of two synthetic 16x12 frames, one per split (manifest, PNGs, intrinsics).
fn folder_seed(root: &Path) -> Result<Input> {
    let cfg = SynthConfig::new(SceneKind::Indoor, 16, 12, 3);
    let manifest = Manifest {
        kind: "fuzz".into(),
        width: 16,
        height: 12,
        intrinsics: None,
        lidar: None,
        generator: None,
        seed: None,
        train: 1,
        val: 1,
    };
    let writer = FolderWriter::create(root, manifest)?;
    writer.write(Split::Train, &depthfuse_core::synth::render(&cfg, 0))?;
    writer.write(Split::Val, &depthfuse_core::synth::render(&cfg, 1))?;
    writer.finish()?;
    read_tree(root)
}

fn check_folder(dir: &Path) -> Check {
    read_dataset(dir, FolderDataset::open, &[Split::Train, Split::Val])
}

// ---- text files and specs ----

const INTRINSICS_SEEDS: &[&str] = &[
    "721.5377 0 596.5593\n0 721.5377 149.854\n0 0 1\n",
    "5.1885790117450188e+02 0 3.2558244941119034e+02 0 5.1946961112127485e+02 2.5373616633400465e+02 0 0 1",
];

fn check_intrinsics(dir: &Path) -> Check {
    match depthfuse_core::data::read_intrinsics_txt(&dir.join("input.txt")) {
        Ok(k) => check_intrinsics_value(&k).map(|()| Verdict::Accepted),
        Err(e) => rejected(e, dir),
    }
}

// ---- robots: scans, camera_info, the laser-to-camera transform ----

const SCAN_SEEDS: &[&str] = &[
    "{\"stamp\": 1.5, \"angle_min\": -1.0, \"angle_increment\": 0.01, \"range_min\": 0.1, \"range_max\": 12, \"ranges\": [1.0, null, \"inf\", 2.5, 3.0]}\n{\"stamp\": 1.6, \"angle_min\": 3.14159, \"angle_increment\": -0.0087, \"range_min\": 0.0, \"range_max\": 80, \"ranges\": [5, 6], \"intensities\": [10, 20]}\n",
    "{\"stamp\": 0, \"angle_min\": 0, \"angle_increment\": 0, \"range_min\": 0, \"range_max\": 0, \"ranges\": [0]}\n",
];

const CAMERA_INFO_SEEDS: &[&str] = &[
    "image_width: 640\nimage_height: 480\ncamera_name: head_camera\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [525, 0, 319.5, 0, 525, 239.5, 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.1, -0.2, 0.001, 0.002, 0.0]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n",
    "image_width: 64\nimage_height: 48\ncamera_matrix:\n  data: [50, 0, 31.5,\n    0, 50, 23.5, 0, 0, 1]\ndistortion_model: equidistant\ndistortion_coefficients:\n  data: [0.1, 0.01, 0, 0]\n",
];

const TRANSFORM_SEEDS: &[&str] = &[
    "translation: [0, 0.1, 0]\nrotation: [0.5, -0.5, 0.5, 0.5]\n",
    "translation:\n  x: 0.05\n  y: 0.1\n  z: -0.02\nrotation:\n  x: 0.5\n  y: -0.5\n  z: 0.5\n  w: 0.5\n",
];

/// Scans that read must project without panicking (onto a small camera looking along them).
fn check_scans(dir: &Path) -> Check {
    use depthfuse_core::robot::{CameraModel, Occlusion, Transform, project_scan, read_scans};
    let scans = match read_scans(&dir.join("input.txt")) {
        Ok(s) => s,
        Err(e) => return rejected(e, dir),
    };
    let camera = CameraModel::new(
        32,
        24,
        &[20.0, 0.0, 15.5, 0.0, 20.0, 11.5, 0.0, 0.0, 1.0],
        "",
        &[],
    )
    .map_err(|e| e.to_string())?;
    let tf = Transform::new([0.0, 0.1, 0.0], [0.5, -0.5, 0.5, 0.5]).map_err(|e| e.to_string())?;
    for scan in &scans {
        if let Ok((d, _)) = project_scan(scan, &camera, &tf, Occlusion::default())
            && d.data().iter().any(|v| !v.is_finite() || *v < 0.0)
        {
            return Err("a projected depth is negative or not finite".into());
        }
    }
    Ok(Verdict::Accepted)
}

fn check_camera_info(dir: &Path) -> Check {
    match depthfuse_core::robot::CameraModel::read_yaml(&dir.join("input.txt")) {
        Ok(c) => {
            check_intrinsics_value(&c.intrinsics)?;
            // A camera read is one a scan can be projected for (its image allocated).
            let scan = depthfuse_core::robot::LaserScan {
                stamp: 0.0,
                angle_min: -0.5,
                angle_increment: 0.01,
                range_min: 0.0,
                range_max: 10.0,
                ranges: vec![2.0; 100],
                intensities: vec![],
            };
            let tf = depthfuse_core::robot::Transform::new([0.0; 3], [0.5, -0.5, 0.5, 0.5])
                .map_err(|e| e.to_string())?;
            let _ = depthfuse_core::robot::project_scan(&scan, &c, &tf, Default::default());
            // Any point must project to a pixel inside the image or to none.
            for p in [[0.0, 0.0, 1.0], [1e6, -1e6, 1e-3], [0.3, 0.2, 2.0]] {
                if let Some((x, y)) = c.pixel(p)
                    && (x >= c.width || y >= c.height)
                {
                    return Err(format!("pixel ({x}, {y}) outside {}x{}", c.width, c.height));
                }
            }
            Ok(Verdict::Accepted)
        }
        Err(e) => rejected(e, dir),
    }
}

fn check_transform(dir: &Path) -> Check {
    match depthfuse_core::robot::Transform::read_yaml(&dir.join("input.txt")) {
        Ok(t) => {
            let norm: f64 = t.rotation.iter().map(|v| v * v).sum::<f64>().sqrt();
            if (norm - 1.0).abs() > 1e-9 || t.apply([1.0, 2.0, 3.0]).iter().any(|v| !v.is_finite())
            {
                return Err(format!("transform {t:?} is not a rigid motion"));
            }
            Ok(Verdict::Accepted)
        }
        Err(e) => rejected(e, dir),
    }
}

// ---- ROS 2 bags ----

/// The `mcap` crate (0.26) reserves a string's declared length (up to 4 GiB, a u32) before
/// reading it, even when its record is far shorter: virtual memory, never written (the read
/// stops at the record's end), so harmless under Linux's overcommit, and not ours to change.
/// Everything larger than that is still a finding.
const BAG_ALLOC_LIMIT: usize = (4 << 30) + (64 << 20);

/// A small bag as a camera and a laser record it: tf, two frames with CameraInfo and scans, one
/// image raw and one compressed (PNG), uncompressed chunks so mutations reach the records.
fn bag_seed(dir: &Path) -> Result<Input> {
    use depthfuse_core::robot::bag::BagWriter;
    use depthfuse_core::robot::ros::{self, CameraInfo, Header, LaserScanMsg, MsgType, Stamp};
    use depthfuse_core::robot::{LaserScan, Transform};
    std::fs::create_dir_all(dir).map_err(|e| depthfuse_core::Error::io(dir, e))?;
    let path = dir.join("input.mcap");
    let mut bag = BagWriter::with_compression(&path, false)?;
    let header = |t: f64, f: &str| Header {
        stamp: Stamp::from_secs(t),
        frame_id: f.into(),
    };
    let tf = ros::TransformStamped {
        header: header(0.0, "cam"),
        child_frame_id: "laser".into(),
        transform: Transform::new([0.0, 0.1, 0.0], [0.5, -0.5, 0.5, 0.5])?,
    };
    bag.write(
        "/tf_static",
        MsgType::TfMessage,
        0,
        &ros::encode_tf_message(&[tf]),
    )?;
    let k = Intrinsics {
        fx: 10.0,
        fy: 10.0,
        cx: 3.5,
        cy: 2.5,
    };
    let rgb = Rgb::zeros(8, 6);
    for (i, t) in [1.0, 1.1].into_iter().enumerate() {
        let ns = (t * 1e9) as u64;
        let info = CameraInfo::pinhole(header(t, "cam"), 8, 6, &k);
        bag.write(
            "/cam/camera_info",
            MsgType::CameraInfo,
            ns,
            &ros::encode_camera_info(&info),
        )?;
        if i == 0 {
            let img = ros::Image::from_rgb(header(t, "cam"), &rgb);
            bag.write(
                "/cam/image_raw",
                MsgType::Image,
                ns,
                &ros::encode_image(&img),
            )?;
        } else {
            let mut png = std::io::Cursor::new(Vec::new());
            ::image::RgbImage::new(8, 6)
                .write_to(&mut png, ::image::ImageFormat::Png)
                .map_err(|e| depthfuse_core::Error::Invalid(e.to_string()))?;
            let c = ros::CompressedImage {
                header: header(t, "cam"),
                format: "png".into(),
                data: png.into_inner(),
            };
            bag.write(
                "/cam/image_raw/compressed",
                MsgType::CompressedImage,
                ns,
                &ros::encode_compressed_image(&c),
            )?;
        }
        let scan = LaserScanMsg {
            header: header(t + 0.01, "laser"),
            scan: LaserScan {
                stamp: t + 0.01,
                angle_min: -0.5,
                angle_increment: 0.05,
                range_min: 0.1,
                range_max: 10.0,
                ranges: vec![2.0; 20],
                intensities: vec![],
            },
        };
        bag.write(
            "/scan",
            MsgType::LaserScan,
            ns + 10_000_000,
            &ros::encode_laser_scan(&scan),
        )?;
    }
    bag.finish()?;
    read_tree(dir)
}

/// A bag read to the end: errors name the file, frames hold sizes that agree and finite depths.
fn check_bag(dir: &Path) -> Check {
    use depthfuse_core::robot::bag::{BagFrames, BagItem, BagOptions, TopicRequest};
    let path = dir.join("input.mcap");
    let options = BagOptions {
        topics: TopicRequest {
            image: Some("/cam/image_raw".into()),
            ..Default::default()
        },
        ..Default::default()
    };
    let frames = match BagFrames::open(&path, options) {
        Ok(f) => f,
        Err(e) => return rejected(e, dir),
    };
    let mut verdict = Verdict::Accepted;
    for item in frames {
        match item {
            Ok(BagItem::Frame(f)) => {
                check_rgb(&f.rgb)?;
                check_depth(&f.sparse)?;
                if (f.sparse.width(), f.sparse.height()) != (f.rgb.width(), f.rgb.height()) {
                    return Err("a frame's scan and image differ in size".into());
                }
            }
            Ok(_) => {}
            Err(e) => verdict = rejected(e, dir)?,
        }
    }
    Ok(verdict)
}

fn cdr_seeds() -> Vec<Input> {
    use depthfuse_core::robot::ros::{self, Header};
    let h = Header {
        stamp: ros::Stamp { sec: 5, nanosec: 7 },
        frame_id: "cam".into(),
    };
    let k = Intrinsics {
        fx: 10.0,
        fy: 10.0,
        cx: 3.5,
        cy: 2.5,
    };
    [
        ros::encode_image(&ros::Image::from_rgb(h.clone(), &Rgb::zeros(4, 3))),
        ros::encode_camera_info(&ros::CameraInfo::pinhole(h.clone(), 4, 3, &k)),
        ros::encode_tf_message(&[ros::TransformStamped {
            header: h.clone(),
            child_frame_id: "laser".into(),
            transform: depthfuse_core::robot::Transform::IDENTITY,
        }]),
    ]
    .into_iter()
    .map(|b| one("input.bin", b))
    .collect()
}

/// The bytes as each message type: any may refuse them, none may panic or hand on bad values.
fn check_cdr(dir: &Path) -> Check {
    use depthfuse_core::robot::ros;
    let b = std::fs::read(dir.join("input.bin")).map_err(|e| e.to_string())?;
    let mut accepted = false;
    if let Ok(img) = ros::decode_image(&b) {
        accepted = true;
        if let Ok(rgb) = img.to_rgb() {
            check_rgb(&rgb)?;
        }
        if let Ok(d) = img.to_depth() {
            check_depth(&d)?;
        }
    }
    if let Ok(info) = ros::decode_camera_info(&b) {
        accepted = true;
        if let Ok(c) = info.camera() {
            check_intrinsics_value(&c.intrinsics)?;
        }
    }
    if let Ok(tf) = ros::decode_tf_message(&b) {
        accepted = true;
        for t in tf {
            if t.transform
                .apply([1.0, 2.0, 3.0])
                .iter()
                .any(|v| !v.is_finite())
            {
                return Err(format!("transform {t:?} is not finite"));
            }
        }
    }
    accepted |= ros::decode_laser_scan(&b).is_ok();
    accepted |= ros::decode_compressed_image(&b).is_ok_and(|c| c.to_rgb().is_ok());
    Ok(if accepted {
        Verdict::Accepted
    } else {
        Verdict::Rejected("no message type reads it".into())
    })
}

fn check_calib(dir: &Path) -> Check {
    match depthfuse_core::data::kitti::read_calib_cam_to_cam(&dir.join("input.txt"), "02") {
        Ok(k) => check_intrinsics_value(&k).map(|()| Verdict::Accepted),
        Err(e) => rejected(e, dir),
    }
}

/// A spec read from the input file (as the command line would pass it: lossy UTF-8).
fn spec_text(dir: &Path) -> String {
    String::from_utf8_lossy(&std::fs::read(dir.join("input.txt")).unwrap_or_default()).into_owned()
}

/// A 16x12 synthetic frame with its own LIDAR points, to apply sparsifiers to.
fn spec_sample() -> Sample {
    let cfg = SynthConfig::new(SceneKind::Indoor, 16, 12, 1);
    depthfuse_core::synth::render(&cfg, 0)
}

/// A sparse map must be the frame's size and hold only depths of the frame (or, for a LIDAR,
/// finite non-negative ranges).
fn check_sparse(sample: &Sample, sparse: &DepthMap) -> std::result::Result<(), String> {
    check_depth(sparse)?;
    if (sparse.width(), sparse.height()) != (sample.depth.width(), sample.depth.height()) {
        return Err(format!(
            "sparse map is {}x{}",
            sparse.width(),
            sparse.height()
        ));
    }
    Ok(())
}

const SPARSIFIER_SEEDS: &[&str] = &[
    "uniform:200",
    "bernoulli:50",
    "dataset",
    "band:64",
    "band:64,4",
    "lines:3",
    "mix",
    "mix:50-500",
    "lidar",
    "lidar:pitch=3,res=0.5",
    "uniform:18446744073709551615",
];

fn check_sparsifier(dir: &Path) -> Check {
    let spec = spec_text(dir);
    match Sparsifier::parse(&spec) {
        Ok(s) => {
            let sample = spec_sample();
            match s.apply(&sample, &mut Rng::new(1)) {
                Ok(sparse) => check_sparse(&sample, &sparse).map(|()| Verdict::Accepted),
                Err(e) => Ok(Verdict::Rejected(e.to_string())),
            }
        }
        Err(e) => Ok(Verdict::Rejected(e.to_string())),
    }
}

const LIDAR_SEEDS: &[&str] = &[
    "",
    "y=0.15,pitch=3,res=0.25,range=80,noise=0.03,dropout=0.05",
    "planes=4,spread=6;pitch=-10,fov=90",
    "x=0.1,z=-0.2,roll=5,yaw=-30,res=0.05",
];

fn check_lidar(dir: &Path) -> Check {
    let spec = spec_text(dir);
    match LidarSpec::parse(&spec) {
        Ok(lidar) => {
            if let Err(e) = lidar.validate() {
                return Err(format!("parsed, then invalid: {e}"));
            }
            let back = LidarSpec::parse(&lidar.to_spec())
                .map_err(|e| format!("its own spec does not parse: {e}"))?;
            if back != lidar {
                return Err(format!("`{}` does not round-trip", lidar.to_spec()));
            }
            let sample = spec_sample();
            match Sparsifier::Lidar(lidar).apply(&sample, &mut Rng::new(1)) {
                Ok(sparse) => check_sparse(&sample, &sparse).map(|()| Verdict::Accepted),
                Err(e) => Ok(Verdict::Rejected(e.to_string())),
            }
        }
        Err(e) => Ok(Verdict::Rejected(e.to_string())),
    }
}

// ---- configs ----

fn toml_seeds() -> Vec<Input> {
    let tiny = TrainConfig::preset(Preset::Tiny, Variant::Inductive, Some(2));
    let text = toml::to_string(&tiny).expect("config serialises");
    vec![
        one("train.toml", text.into_bytes()),
        one(
            "train.toml",
            b"epochs = 3\ncheckpoint_every = 1\n[optimizer]\nlr = 0.002\nkind = \"adam\"\n"
                .to_vec(),
        ),
        one(
            "train.toml",
            b"[model]\nvariant = \"early-ma\"\nprior = \"nearest\"\n".to_vec(),
        ),
    ]
}

fn check_train_toml(dir: &Path) -> Check {
    match crate::train::resolve_config(Some(&dir.join("train.toml")), &TrainOverrides::default()) {
        Ok(cfg) => cfg
            .validate()
            .map(|()| Verdict::Accepted)
            .map_err(|e| format!("accepted an invalid config: {e}")),
        Err(e) => rejected(e, dir),
    }
}

fn config_seeds() -> Vec<Input> {
    [Variant::Inductive, Variant::EarlyMa, Variant::Late]
        .into_iter()
        .map(|v| {
            let cfg = ModelConfig::preset(Preset::Tiny, v);
            one(
                "config.json",
                serde_json::to_vec_pretty(&cfg).expect("config serialises"),
            )
        })
        .collect()
}

/// Reads `config.json` as a checkpoint's config and builds the network it describes.
fn check_model_config(dir: &Path) -> Check {
    match Network::read_config(dir) {
        Ok(cfg) => {
            cfg.validate()
                .map_err(|e| format!("accepted an invalid config: {e}"))?;
            // Building allocates every weight: accepted configs must stay within bounds.
            match Network::new(&cfg, Device::Cpu) {
                Ok(_) => Ok(Verdict::Accepted),
                Err(e) => Err(format!("a validated config does not build: {e}")),
            }
        }
        Err(e) => rejected(e, dir),
    }
}

/// A training checkpoint folder of the tiny network: weights, config, Adam state, state.json.
fn checkpoint_seed(dir: &Path) -> Result<Input> {
    tch::manual_seed(0);
    let cfg = ModelConfig::preset(Preset::Tiny, Variant::Inductive);
    let c = Network::new(&cfg, Device::Cpu)?;
    let mut opt = Optimizer::new(&c.vs, adam());
    // Two frames: BatchNorm over the 1x1 deepest features of one frame has no variance.
    let cfg_frames = SynthConfig::new(SceneKind::Indoor, 16, 12, 1);
    let frames: Vec<Sample> = (0..2)
        .map(|i| depthfuse_core::synth::render(&cfg_frames, i))
        .collect();
    let stack = |f: &dyn Fn(&Sample) -> tch::Tensor| {
        tch::Tensor::stack(&frames.iter().map(f).collect::<Vec<_>>(), 0)
    };
    let rgb = stack(&|s| crate::convert::rgb_tensor(&s.rgb));
    let sparse = stack(&|s| crate::convert::depth_tensor(s.sparse.as_ref().expect("lidar")));
    let gt = stack(&|s| crate::convert::depth_tensor(&s.depth));
    let loss = crate::train::masked_l1(&c.forward(&rgb, &sparse, true), &gt);
    opt.backward_step(&loss, 1e-3);
    let state = TrainState {
        step: 1,
        batch_in_epoch: 1,
        ..TrainState::default()
    };
    crate::model::checkpoint::save_training(dir, &c, Some(&opt), &state)?;
    read_tree(dir)
}

fn adam() -> OptimizerConfig {
    OptimizerConfig {
        kind: OptimizerKind::Adam,
        ..OptimizerConfig::default()
    }
}

/// Loads the checkpoint as `--resume` does and completes a frame with it.
fn check_checkpoint(dir: &Path) -> Check {
    let c = match Network::load(dir, Device::Cpu) {
        Ok(c) => c,
        Err(e) => return rejected(e, dir),
    };
    let mut opt = Optimizer::new(&c.vs, adam());
    if let Err(e) = opt.load(&dir.join(crate::model::checkpoint::OPTIMIZER_FILE)) {
        return rejected(e, dir);
    }
    let state_path = dir.join(crate::model::checkpoint::STATE_FILE);
    let text = std::fs::read(&state_path).unwrap_or_default();
    if let Err(e) = serde_json::from_slice::<TrainState>(&text) {
        return Ok(Verdict::Rejected(format!("{}: {e}", state_path.display())));
    }
    let sample = spec_sample();
    let out = c
        .predict(&sample.rgb, sample.sparse.as_ref().expect("lidar"))
        .map_err(|e| format!("a loaded checkpoint does not complete a frame: {e}"))?
        .depth;
    if (out.width(), out.height()) != (sample.rgb.width(), sample.rgb.height()) {
        return Err(format!("prediction is {}x{}", out.width(), out.height()));
    }
    Ok(Verdict::Accepted)
}
