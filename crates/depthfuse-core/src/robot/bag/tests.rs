//! Tests of reading, pairing and writing bags, on synthetic recordings and hand-written bags.

use super::*;
use crate::image::Rgb;
use crate::robot::ros::{self, CameraInfo, Header, LaserScanMsg, MsgType, Stamp, TransformStamped};
use crate::synth::{SceneKind, SynthConfig};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

fn synthetic(dir: &Path, kind: SceneKind, hz: f64) -> (PathBuf, SynthConfig) {
    let cfg = SynthConfig::new(kind, 128, 96, 4);
    let path = dir.join(format!("{}.mcap", kind.name()));
    write_synthetic(&cfg, 0.5, hz, &path).unwrap();
    (path, cfg)
}

#[test]
fn a_synthetic_bag_pairs_every_image_within_the_tolerance_and_lands_on_the_true_depth() {
    let dir = tempfile::tempdir().unwrap();
    for (kind, hz) in [(SceneKind::Indoor, 15.0), (SceneKind::Outdoor, 40.0)] {
        let (path, _) = synthetic(dir.path(), kind, hz);
        let chans = channels(&path).unwrap().unwrap();
        let image = chans
            .iter()
            .find(|c| c.topic == synthetic_topics::IMAGE)
            .unwrap();
        assert_eq!(image.messages, Some(15));
        // Two Image topics, the camera and the ground-truth depth: the camera is chosen.
        let topics = Topics::choose(&path, &chans, &TopicRequest::default()).unwrap();
        assert_eq!(topics.image, synthetic_topics::IMAGE);
        assert_eq!(topics.camera_info, synthetic_topics::CAMERA_INFO);
        assert_eq!(topics.scan, synthetic_topics::SCAN);
        let (frames, skipped, error) = read_all(&path, BagOptions::default()).unwrap();
        assert!(error.is_none(), "{error:?}");
        // At 15 Hz every camera frame has a scan within 1/30 s; at 40 Hz within 12.5 ms.
        assert_eq!(frames.len() + skipped.len(), 15, "{skipped:?}");
        assert!(skipped.is_empty(), "{kind}: {skipped:?}");
        let bound = 0.5 / hz + 1e-6;
        for f in &frames {
            assert!(f.scan_dt <= bound, "{kind}: {} > {bound}", f.scan_dt);
            assert!(f.stats.pixels > 5, "{kind}: {:?}", f.stats);
        }
    }
}

#[test]
fn the_projected_scan_agrees_with_the_true_depth_when_camera_and_scan_coincide() {
    // At 30 Hz + 11 ms, scans and frames differ by 11 ms of a slow pan; the check is against
    // the simulator's dense depth written beside each frame.
    let dir = tempfile::tempdir().unwrap();
    let cfg = SynthConfig::new(SceneKind::Indoor, 160, 120, 9);
    let path = dir.path().join("b.mcap");
    write_synthetic(&cfg, 0.3, 30.0, &path).unwrap();
    let options = BagOptions {
        topics: TopicRequest {
            image: Some(synthetic_topics::IMAGE.into()),
            ..Default::default()
        },
        ..Default::default()
    };
    let (frames, _, error) = read_all(&path, options).unwrap();
    assert!(error.is_none());
    // Ground truth from the bag itself.
    let mut truth = HashMap::new();
    for m in read_topic(&path, synthetic_topics::GROUND_TRUTH).unwrap() {
        let img = ros::decode_image(&m.data).unwrap();
        truth.insert(img.header.stamp, img.to_depth().unwrap());
    }
    let (mut agree, mut total) = (0, 0);
    for f in &frames {
        let gt = &truth[&f.header.stamp];
        for (p, g) in f.sparse.data().iter().zip(gt.data()) {
            if *p > 0.0 && *g > 0.0 {
                total += 1;
                agree += usize::from((p - g).abs() <= 0.03 * g + 0.05);
            }
        }
    }
    assert!(total > 100, "{total}");
    assert!(agree as f64 >= 0.95 * total as f64, "{agree} of {total}");
}

#[test]
fn bad_bags_give_errors_naming_the_file_and_topic() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = synthetic(dir.path(), SceneKind::Indoor, 20.0);
    let bytes = std::fs::read(&path).unwrap();
    // Not MCAP.
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"SQLite format 3\0 and more").unwrap();
    let e = BagFrames::open(&junk, BagOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("junk.mcap") && e.contains("not an MCAP"), "{e}");
    // Wrong types for named topics.
    let scan_as_image = BagOptions {
        topics: TopicRequest {
            image: Some(synthetic_topics::SCAN.into()),
            ..Default::default()
        },
        ..Default::default()
    };
    let e = BagFrames::open(&path, scan_as_image)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("/scan") && e.contains("LaserScan") && e.contains("not image"),
        "{e}"
    );
    let missing = BagOptions {
        topics: TopicRequest {
            image: Some("/nope".into()),
            ..Default::default()
        },
        ..Default::default()
    };
    let e = BagFrames::open(&path, missing).err().unwrap().to_string();
    assert!(
        e.contains("no topic /nope") && e.contains("/camera/image_raw"),
        "{e}"
    );
    // Truncated: no summary, so the first image topic is taken; the frames before the cut
    // come out, then one error.
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    assert!(channels(&cut).unwrap().is_none());
    let options = BagOptions {
        topics: TopicRequest {
            image: Some(synthetic_topics::IMAGE.into()),
            ..Default::default()
        },
        ..Default::default()
    };
    let (frames, _, error) = read_all(&cut, options.clone()).unwrap();
    let e = error.expect("truncation reported").to_string();
    assert!(e.contains("cut.mcap") && e.contains("ends early"), "{e}");
    assert!(frames.len() < 15, "{}", frames.len());
    // Corrupt bytes in the middle: an error naming the file, never a panic.
    let mut bad = bytes.clone();
    for b in &mut bad[bytes.len() / 3..bytes.len() / 3 + 64] {
        *b ^= 0x5a;
    }
    let corrupt = dir.path().join("corrupt.mcap");
    std::fs::write(&corrupt, &bad).unwrap();
    if let Ok(frames) = BagFrames::open(&corrupt, options.clone()) {
        let errors: Vec<String> = frames
            .filter_map(|i| i.err())
            .map(|e| e.to_string())
            .collect();
        assert!(
            errors.iter().all(|e| e.contains("corrupt.mcap")),
            "{errors:?}"
        );
    }
}

#[test]
fn a_missing_transform_or_all_inf_scans_or_a_wrong_camera_info_skip_frames_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hand.mcap");
    let mut bag = BagWriter::create(&path).unwrap();
    let k = crate::Intrinsics {
        fx: 50.0,
        fy: 50.0,
        cx: 16.0,
        cy: 12.0,
    };
    let header = |t: f64, f: &str| Header {
        stamp: Stamp::from_secs(t),
        frame_id: f.into(),
    };
    let scan = |t: f64, r: f32| LaserScanMsg {
        header: header(t, "laser"),
        scan: crate::robot::LaserScan {
            stamp: t,
            angle_min: -0.5,
            angle_increment: 0.01,
            range_min: 0.1,
            range_max: 10.0,
            ranges: vec![r; 100],
            intensities: vec![],
        },
    };
    let ns = |t: f64| Stamp::from_secs(t).nanos();
    let rgb = Rgb::zeros(32, 24);
    // Frame 1 at t=1: no transform yet. Then the transform. Frame 2 at t=2: a scan of all
    // inf. Frame 3 at t=3: a CameraInfo of another size. Frame 4 at t=4: fine.
    let write_frame = |bag: &mut BagWriter, t: f64, w: usize, r: f32| {
        let info = CameraInfo::pinhole(header(t, "cam"), w, 24, &k);
        bag.write(
            "/cam/camera_info",
            MsgType::CameraInfo,
            ns(t),
            &ros::encode_camera_info(&info),
        )
        .unwrap();
        let img = ros::Image::from_rgb(header(t, "cam"), &rgb);
        bag.write(
            "/cam/image_raw",
            MsgType::Image,
            ns(t),
            &ros::encode_image(&img),
        )
        .unwrap();
        bag.write(
            "/scan",
            MsgType::LaserScan,
            ns(t + 0.01),
            &ros::encode_laser_scan(&scan(t + 0.01, r)),
        )
        .unwrap();
    };
    // Frame 1 at t=1 (before the transform, which tf_static latches: it applies); frame 2
    // a scan of all inf; frame 3 a CameraInfo of another size; frame 4 fine.
    write_frame(&mut bag, 1.0, 32, 2.0);
    let tf = TransformStamped {
        header: header(0.0, "cam"),
        child_frame_id: "laser".into(),
        transform: crate::robot::Transform::new([0.0, 0.1, 0.0], [0.5, -0.5, 0.5, 0.5]).unwrap(),
    };
    bag.write(
        "/tf_static",
        MsgType::TfMessage,
        ns(1.5),
        &ros::encode_tf_message(&[tf]),
    )
    .unwrap();
    write_frame(&mut bag, 2.0, 32, f32::INFINITY);
    write_frame(&mut bag, 3.0, 40, 2.0);
    write_frame(&mut bag, 4.0, 32, 2.0);
    bag.finish().unwrap();
    let (frames, skipped, error) = read_all(&path, BagOptions::default()).unwrap();
    assert!(error.is_none(), "{error:?}");
    let ids: Vec<&str> = frames.iter().map(|f| f.id.as_str()).collect();
    assert_eq!(ids, ["1.000000000", "4.000000000"], "{skipped:?}");
    assert!((frames[1].scan_dt - 0.01).abs() < 1e-6);
    let why: Vec<&str> = skipped.iter().map(|(_, w)| w.as_str()).collect();
    assert_eq!(why.len(), 2, "{why:?}");
    assert!(
        why[0].contains("/scan") && why[0].contains("no valid return"),
        "{}",
        why[0]
    );
    assert!(
        why[1].contains("32x24") && why[1].contains("40x24") && why[1].contains("/cam/camera_info"),
        "{}",
        why[1]
    );
    // Without the transform every frame is skipped, naming both frames.
    let no_tf = dir.path().join("no_tf.mcap");
    let mut bag = BagWriter::create(&no_tf).unwrap();
    write_frame(&mut bag, 1.0, 32, 2.0);
    write_frame(&mut bag, 2.0, 32, 2.0);
    bag.finish().unwrap();
    let (frames, skipped, _) = read_all(&no_tf, BagOptions::default()).unwrap();
    assert!(frames.is_empty());
    assert_eq!(skipped.len(), 2);
    let w = &skipped[0].1;
    assert!(
        w.contains("no transform")
            && w.contains("`laser`")
            && w.contains("`cam`")
            && w.contains("none seen"),
        "{w}"
    );
    // The lidar stopped: an image 100 ms from any scan is reported unpaired.
    let options = BagOptions {
        max_dt: 0.005,
        ..Default::default()
    };
    let (frames, skipped, _) = read_all(&path, options).unwrap();
    assert!(frames.is_empty());
    assert!(
        skipped
            .iter()
            .all(|(_, w)| w.contains("no scan on /scan within 5 ms")),
        "{skipped:?}"
    );
}
