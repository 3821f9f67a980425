//! Tests of the CDR layout, every message's round trip, malformed messages, the schemas and the
//! transform tree.

use super::*;
use crate::robot::{LaserScan, Transform};

fn header(sec: i32, frame: &str) -> Header {
    Header {
        stamp: Stamp { sec, nanosec: 5 },
        frame_id: frame.into(),
    }
}

#[test]
fn cdr_aligns_each_field_to_its_size_from_after_the_header() {
    let mut w = CdrWriter::new();
    w.u8(7);
    w.f64(1.5);
    w.string("ab");
    w.u32(9);
    let b = w.finish();
    // header 4 | u8 at 4 | pad to 8 from the body start (offset 12) | f64 at 12..20 |
    // string len at 20, "ab\0" at 24..27 | pad | u32 at 28.
    assert_eq!(b.len(), 32);
    assert_eq!(&b[..5], &[0, 1, 0, 0, 7]);
    assert_eq!(&b[12..20], &1.5f64.to_le_bytes());
    assert_eq!(&b[20..27], &[3, 0, 0, 0, b'a', b'b', 0]);
    assert_eq!(&b[28..32], &9u32.to_le_bytes());
    let mut r = CdrReader::new(&b).unwrap();
    assert_eq!(
        (
            r.u8().unwrap(),
            r.f64().unwrap(),
            r.string().unwrap(),
            r.u32().unwrap()
        ),
        (7, 1.5, "ab".to_string(), 9)
    );
    assert!(r.u32().is_err(), "past the end");
}

#[test]
fn every_message_round_trips() {
    let scan = LaserScanMsg {
        header: header(10, "laser"),
        scan: LaserScan {
            stamp: Stamp {
                sec: 10,
                nanosec: 5,
            }
            .secs(),
            angle_min: -1.5,
            angle_increment: 0.25,
            range_min: 0.1,
            range_max: 30.0,
            ranges: vec![1.0, f32::INFINITY, 2.5],
            intensities: vec![],
        },
    };
    let back = decode_laser_scan(&encode_laser_scan(&scan)).unwrap();
    assert_eq!(back.header, scan.header);
    assert_eq!(back.scan.ranges[..1], [1.0]);
    assert!(back.scan.ranges[1].is_infinite());
    assert_eq!(back.scan.angle_increment, 0.25);

    let rgb = crate::Rgb::new(2, 1, vec![1.0, 0.0, 0.0, 0.0, 0.0, 1.0]).unwrap();
    let img = Image::from_rgb(header(3, "cam"), &rgb);
    let back = decode_image(&encode_image(&img)).unwrap();
    assert_eq!(back, img);
    assert_eq!(back.to_rgb().unwrap().data(), rgb.data());
    let mut bgr = img.clone();
    bgr.encoding = "bgr8".into();
    bgr.data = vec![0, 0, 255, 255, 0, 0];
    assert_eq!(bgr.to_rgb().unwrap().data(), rgb.data());
    // rgba8 and bgra8 drop alpha; mono8 is grey in all three; rows may be padded (step).
    let mut rgba = img.clone();
    rgba.encoding = "bgra8".into();
    rgba.step = 12;
    rgba.data = vec![0, 0, 255, 9, 255, 0, 0, 9, 7, 7, 7, 7];
    assert_eq!(rgba.to_rgb().unwrap().data(), rgb.data());
    let mut mono = img.clone();
    mono.encoding = "mono8".into();
    mono.step = 4;
    mono.data = vec![255, 51, 0, 0];
    let grey = mono.to_rgb().unwrap();
    assert_eq!(grey.data(), vec![1.0, 0.2, 1.0, 0.2, 1.0, 0.2]);
    let mut odd = img.clone();
    odd.encoding = "yuv422".into();
    assert!(odd.to_rgb().unwrap_err().to_string().contains("yuv422"));

    let d = crate::DepthMap::new(2, 1, vec![1.25, 0.0]).unwrap();
    let back = decode_image(&encode_image(&Image::from_depth(header(1, "cam"), &d))).unwrap();
    assert_eq!(back.to_depth().unwrap().data(), d.data());

    let k = crate::Intrinsics {
        fx: 500.0,
        fy: 510.0,
        cx: 320.0,
        cy: 240.0,
    };
    let info = CameraInfo::pinhole(header(2, "cam"), 640, 480, &k);
    let back = decode_camera_info(&encode_camera_info(&info)).unwrap();
    assert_eq!(back, info);
    assert_eq!(back.camera().unwrap().intrinsics, k);

    let tf = vec![TransformStamped {
        header: header(0, "base_link"),
        child_frame_id: "laser".into(),
        transform: Transform::new([0.1, 0.0, 0.2], [0.0, 0.0, 0.0, 1.0]).unwrap(),
    }];
    assert_eq!(decode_tf_message(&encode_tf_message(&tf)).unwrap(), tf);

    let c = CompressedImage {
        header: header(4, "cam"),
        format: "png".into(),
        data: vec![1, 2, 3],
    };
    assert_eq!(
        decode_compressed_image(&encode_compressed_image(&c)).unwrap(),
        c
    );
    assert!(c.to_rgb().unwrap_err().to_string().contains("png"));
    // A JPEG, as image_transport's `compressed` writes it: a flat colour survives.
    let mut jpeg = std::io::Cursor::new(Vec::new());
    image::RgbImage::from_pixel(16, 8, image::Rgb([200, 40, 90]))
        .write_to(&mut jpeg, image::ImageFormat::Jpeg)
        .unwrap();
    let j = CompressedImage {
        header: header(4, "cam"),
        format: "rgb8; jpeg compressed bgr8".into(),
        data: jpeg.into_inner(),
    };
    let back = decode_compressed_image(&encode_compressed_image(&j))
        .unwrap()
        .to_rgb()
        .unwrap();
    assert_eq!((back.width(), back.height()), (16, 8));
    for (c, want) in [200.0f32, 40.0, 90.0].iter().enumerate() {
        let got = back.get(c, 5, 3) * 255.0;
        assert!((got - want).abs() < 4.0, "channel {c}: {got} vs {want}");
    }
}

#[test]
fn malformed_messages_are_refused_not_panicked_on() {
    let img = encode_image(&Image::from_rgb(header(3, "cam"), &crate::Rgb::zeros(4, 4)));
    for n in 0..img.len() {
        assert!(decode_image(&img[..n]).is_err(), "truncated at {n}");
    }
    let mut huge = CdrWriter::new();
    huge.u32(u32::MAX);
    assert!(decode_tf_message(&huge.finish()).is_err());
    assert!(CdrReader::new(&[0, 0, 0, 0]).is_err(), "big-endian");
    assert!(decode_laser_scan(b"\x00\x01\x00\x00").is_err());
}

#[test]
fn schema_names_and_definitions() {
    assert_eq!(
        MsgType::from_name("sensor_msgs/LaserScan"),
        Some(MsgType::LaserScan)
    );
    assert_eq!(
        MsgType::from_name("tf2_msgs/msg/TFMessage"),
        Some(MsgType::TfMessage)
    );
    assert_eq!(MsgType::from_name("std_msgs/msg/String"), None);
    let d = MsgType::TfMessage.definition();
    assert!(d.starts_with("geometry_msgs/TransformStamped[] transforms\n"));
    assert!(d.contains("\nMSG: geometry_msgs/Quaternion\n"), "{d}");
}

#[test]
fn the_tf_tree_chains_and_inverts_transforms() {
    let mut tree = TfTree::default();
    // The optical frame's pose in a REP 103 body frame (z forward = x, x right = -y).
    let q_optical = [-0.5, 0.5, -0.5, 0.5];
    let edge = |p: &str, c: &str, t: [f64; 3], q: [f64; 4]| TransformStamped {
        header: header(0, p),
        child_frame_id: c.into(),
        transform: Transform::new(t, q).unwrap(),
    };
    tree.add(&edge(
        "base_link",
        "laser",
        [0.2, 0.0, 0.1],
        [0.0, 0.0, 0.0, 1.0],
    ));
    tree.add(&edge(
        "base_link",
        "camera_link",
        [0.2, 0.0, 0.3],
        [0.0, 0.0, 0.0, 1.0],
    ));
    tree.add(&edge("camera_link", "/camera_optical", [0.0; 3], q_optical));
    let t = tree.lookup("camera_optical", "laser").unwrap();
    // The laser is 20 cm below the camera: +y (down) in the optical frame; its x axis
    // (forward) is the optical z.
    let o = t.apply([0.0; 3]);
    assert!(
        (o[0]).abs() < 1e-12 && (o[1] - 0.2).abs() < 1e-12 && o[2].abs() < 1e-12,
        "{o:?}"
    );
    let f = t.apply([1.0, 0.0, 0.0]);
    assert!(
        (f[2] - 1.0).abs() < 1e-12 && (f[1] - 0.2).abs() < 1e-12,
        "{f:?}"
    );
    // And back.
    let back = tree.lookup("laser", "camera_optical").unwrap().apply(o);
    assert!(back.iter().all(|v| v.abs() < 1e-12), "{back:?}");
    assert!(tree.lookup("camera_optical", "map").is_none());
    assert_eq!(tree.frames().len(), 4);
}
