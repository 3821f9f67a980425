//! Fuzz targets of the robot readers: text specs, scans, camera_info, transforms, ROS 2
//! bags and CDR messages, KITTI calibration, sparsifier and LIDAR specs.

use super::*;

// ---- text files and specs ----

pub(super) const INTRINSICS_SEEDS: &[&str] = &[
    "721.5377 0 596.5593\n0 721.5377 149.854\n0 0 1\n",
    "5.1885790117450188e+02 0 3.2558244941119034e+02 0 5.1946961112127485e+02 2.5373616633400465e+02 0 0 1",
];

pub(super) fn check_intrinsics(dir: &Path) -> Check {
    match depthfuse_core::data::read_intrinsics_txt(&dir.join("input.txt")) {
        Ok(k) => check_intrinsics_value(&k).map(|()| Verdict::Accepted),
        Err(e) => rejected(e, dir),
    }
}

// ---- robots: scans, camera_info, the laser-to-camera transform ----

pub(super) const SCAN_SEEDS: &[&str] = &[
    "{\"stamp\": 1.5, \"angle_min\": -1.0, \"angle_increment\": 0.01, \"range_min\": 0.1, \"range_max\": 12, \"ranges\": [1.0, null, \"inf\", 2.5, 3.0]}\n{\"stamp\": 1.6, \"angle_min\": 3.14159, \"angle_increment\": -0.0087, \"range_min\": 0.0, \"range_max\": 80, \"ranges\": [5, 6], \"intensities\": [10, 20]}\n",
    "{\"stamp\": 0, \"angle_min\": 0, \"angle_increment\": 0, \"range_min\": 0, \"range_max\": 0, \"ranges\": [0]}\n",
];

pub(super) const CAMERA_INFO_SEEDS: &[&str] = &[
    "image_width: 640\nimage_height: 480\ncamera_name: head_camera\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [525, 0, 319.5, 0, 525, 239.5, 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.1, -0.2, 0.001, 0.002, 0.0]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n",
    "image_width: 64\nimage_height: 48\ncamera_matrix:\n  data: [50, 0, 31.5,\n    0, 50, 23.5, 0, 0, 1]\ndistortion_model: equidistant\ndistortion_coefficients:\n  data: [0.1, 0.01, 0, 0]\n",
];

pub(super) const TRANSFORM_SEEDS: &[&str] = &[
    "translation: [0, 0.1, 0]\nrotation: [0.5, -0.5, 0.5, 0.5]\n",
    "translation:\n  x: 0.05\n  y: 0.1\n  z: -0.02\nrotation:\n  x: 0.5\n  y: -0.5\n  z: 0.5\n  w: 0.5\n",
];

/// Scans that read must project without panicking (onto a small camera looking along them).
pub(super) fn check_scans(dir: &Path) -> Check {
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

pub(super) fn check_camera_info(dir: &Path) -> Check {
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

pub(super) fn check_transform(dir: &Path) -> Check {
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
pub(super) const BAG_ALLOC_LIMIT: usize = (4 << 30) + (64 << 20);

/// A small bag as a camera and a laser record it: tf, two frames with CameraInfo and scans, one
/// image raw and one compressed (PNG), uncompressed chunks so mutations reach the records.
pub(super) fn bag_seed(dir: &Path) -> Result<Input> {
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
pub(super) fn check_bag(dir: &Path) -> Check {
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

pub(super) fn cdr_seeds() -> Vec<Input> {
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
pub(super) fn check_cdr(dir: &Path) -> Check {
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

pub(super) fn check_calib(dir: &Path) -> Check {
    match depthfuse_core::data::kitti::read_calib_cam_to_cam(&dir.join("input.txt"), "02") {
        Ok(k) => check_intrinsics_value(&k).map(|()| Verdict::Accepted),
        Err(e) => rejected(e, dir),
    }
}

/// A spec read from the input file (as the command line would pass it: lossy UTF-8).
pub(super) fn spec_text(dir: &Path) -> String {
    String::from_utf8_lossy(&std::fs::read(dir.join("input.txt")).unwrap_or_default()).into_owned()
}

/// A 16x12 synthetic frame with its own LIDAR points, to apply sparsifiers to.
pub(super) fn spec_sample() -> Sample {
    let cfg = SynthConfig::new(SceneKind::Indoor, 16, 12, 1);
    depthfuse_core::synth::render(&cfg, 0)
}

/// A sparse map must be the frame's size and hold only depths of the frame (or, for a LIDAR,
/// finite non-negative ranges).
pub(super) fn check_sparse(sample: &Sample, sparse: &DepthMap) -> std::result::Result<(), String> {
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

pub(super) const SPARSIFIER_SEEDS: &[&str] = &[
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

pub(super) fn check_sparsifier(dir: &Path) -> Check {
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

pub(super) const LIDAR_SEEDS: &[&str] = &[
    "",
    "y=0.15,pitch=3,res=0.25,range=80,noise=0.03,dropout=0.05",
    "planes=4,spread=6;pitch=-10,fov=90",
    "x=0.1,z=-0.2,roll=5,yaw=-30,res=0.05",
];

pub(super) fn check_lidar(dir: &Path) -> Check {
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
