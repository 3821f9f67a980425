//! Fuzz targets of the image and dataset readers: PNG, NYU h5, KITTI, the folder format.

use super::*;

// ---- PNG ----

/// 8- and 16-bit PNGs of every colour type at a few sizes, and headers declaring huge sizes.
pub(super) fn png_seeds(first: ::image::ColorType) -> Vec<Input> {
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
        super::super::fix_png_crcs(&mut b);
        seeds.push(one("image.png", b));
    }
    seeds
}

pub(super) fn check_png8(dir: &Path) -> Check {
    match Rgb::read_png(&dir.join("image.png")) {
        Ok(rgb) => check_rgb(&rgb).map(|()| Verdict::Accepted),
        Err(e) => rejected(e, dir),
    }
}

pub(super) fn check_png16(dir: &Path) -> Check {
    match DepthMap::read_png16(&dir.join("image.png")) {
        Ok(d) => check_depth(&d).map(|()| Verdict::Accepted),
        Err(e) => rejected(e, dir),
    }
}

// ---- NYU h5 ----

/// Sparse-to-dense frames: a valid one, then wrong dataset names, dtypes and shapes, NaN and
/// Inf depth, and a chunked frame that declares 3 x 100000 x 100000 pixels without storing them.
pub(super) fn h5_seeds(dir: &Path) -> Result<Vec<Input>> {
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

pub(super) fn check_nyu(dir: &Path) -> Check {
    read_dataset(dir, NyuDataset::open, &[Split::Train])
}

// ---- KITTI ----

pub(super) fn write_frame_files(rgb: &Path, sparse: &Path, depth: &Path, seed: u64) -> Result<()> {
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

pub(super) const CALIB: &str = "calib_time: 09-Jan-2012 13:57:47\n\
P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03\n\
P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03\n";

/// A train tree: one drive, two frames of camera 02, its calibration file.
pub(super) fn kitti_tree(root: &Path) -> Result<Input> {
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

pub(super) fn check_kitti(dir: &Path) -> Check {
    read_dataset(dir, KittiDataset::open, &[Split::Train])
}

/// `val_selection_cropped` with one frame and its intrinsics file.
pub(super) fn kitti_selection(root: &Path) -> Result<Input> {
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

pub(super) fn check_kitti_selection(dir: &Path) -> Check {
    read_dataset(dir, KittiDataset::open, &[Split::Val])
}

// ---- folder ----

/// A folder dataset of two synthetic 16x12 frames, one per split (manifest, PNGs, intrinsics).
pub(super) fn folder_seed(root: &Path) -> Result<Input> {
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

pub(super) fn check_folder(dir: &Path) -> Check {
    read_dataset(dir, FolderDataset::open, &[Split::Train, Split::Val])
}
