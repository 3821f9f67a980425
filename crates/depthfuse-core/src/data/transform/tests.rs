//! Tests of the presets, the warps against analytic images, the sparse splat, the intrinsics
//! through every step, and the colour jitter.

use super::*;
use crate::data::nyu::{NYU_INTRINSICS, nyu_intrinsics};
use crate::image::{DepthMap, Intrinsics, Rgb};

/// rgb channel c at (x, y) = (c + 1) * (0.001 x + 0.0007 y) (linear, so bilinear is exact),
/// depth = 1 + x / 100 + y, no sparse.
fn ramp(w: usize, h: usize) -> Sample {
    let mut rgb = Rgb::zeros(w, h);
    let mut depth = DepthMap::zeros(w, h);
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                rgb.set(
                    c,
                    x,
                    y,
                    (c + 1) as f32 * (0.001 * x as f32 + 0.0007 * y as f32),
                );
            }
            depth.set(x, y, 1.0 + x as f32 / 100.0 + y as f32);
        }
    }
    Sample {
        rgb,
        depth,
        sparse: None,
        intrinsics: nyu_intrinsics(w, h),
        id: "ramp".into(),
    }
}

#[test]
fn nyu_val_is_half_size_and_centre_crop() {
    let out = TransformConfig::nyu(false)
        .apply(ramp(640, 480), &mut Rng::new(0))
        .unwrap();
    assert_eq!(
        (
            out.rgb.width(),
            out.rgb.height(),
            out.depth.width(),
            out.depth.height()
        ),
        (304, 228, 304, 228)
    );
    // Scale 0.5 and crop offset (8, 6): target (u, v) samples source (2u + 16.5, 2v + 12.5).
    for (u, v) in [(0, 0), (303, 227), (100, 57)] {
        let (x, y) = (2.0 * u as f32 + 16.5, 2.0 * v as f32 + 12.5);
        for c in 0..3 {
            let want = (c + 1) as f32 * (0.001 * x + 0.0007 * y);
            assert!(
                (out.rgb.get(c, u, v) - want).abs() < 1e-5,
                "rgb {c} at {u},{v}"
            );
        }
        // Nearest rounds the half pixel up: source (2u + 17, 2v + 13).
        let want = 1.0 + (2 * u + 17) as f32 / 100.0 + (2 * v + 13) as f32;
        assert!(
            (out.depth.get(u, v) - want).abs() < 1e-5,
            "depth at {u},{v}"
        );
    }
    let k = out.intrinsics;
    let want = Intrinsics {
        fx: NYU_INTRINSICS.fx / 2.0,
        fy: NYU_INTRINSICS.fy / 2.0,
        cx: (NYU_INTRINSICS.cx + 0.5) / 2.0 - 0.5 - 8.0,
        cy: (NYU_INTRINSICS.cy + 0.5) / 2.0 - 0.5 - 6.0,
    };
    assert!(
        (k.fx - want.fx).abs() < 1e-4
            && (k.cx - want.cx).abs() < 1e-4
            && (k.cy - want.cy).abs() < 1e-4,
        "{k:?}"
    );
    assert!((k.cx - 154.541).abs() < 1e-3, "{k:?}");
}

#[test]
fn kitti_bottom_crop_is_a_pixel_copy() {
    let s = ramp(40, 30);
    let cfg = TransformConfig::kitti(false, 20, 30);
    let out = cfg.apply(s.clone(), &mut Rng::new(0)).unwrap();
    // Offsets (5, 10): bottom 20 rows, centred columns.
    for (u, v) in [(0, 0), (29, 19), (7, 3)] {
        assert_eq!(out.depth.get(u, v), s.depth.get(u + 5, v + 10));
        assert_eq!(out.rgb.get(1, u, v), s.rgb.get(1, u + 5, v + 10));
    }
    assert_eq!(out.intrinsics, s.intrinsics.cropped(5.0, 10.0));
    // A larger crop than the image pads with invalid depth instead of failing.
    let big = TransformConfig::kitti(false, 34, 40)
        .apply(s, &mut Rng::new(0))
        .unwrap();
    assert_eq!(big.depth.count_valid(), 40 * 30);
    assert!((0..40).all(|u| big.depth.get(u, 0) == 0.0 && big.depth.get(u, 4) > 0.0));
}

/// 64x48 frame: background depth 2 and grey rgb; a 5x5 marker at (40..45, 12..17) with depth
/// 5 and pure red; the sparse map holds the marker centre (42, 14) at depth 5 and a grid of
/// background points at depth 2.
fn marked() -> Sample {
    let (w, h) = (64, 48);
    let mut rgb = Rgb::new(w, h, vec![0.3; 3 * w * h]).unwrap();
    let mut depth = DepthMap::new(w, h, vec![2.0; w * h]).unwrap();
    let mut sparse = DepthMap::zeros(w, h);
    for y in (3..h).step_by(9) {
        for x in (2..w).step_by(7) {
            sparse.set(x, y, 2.0);
        }
    }
    for y in 12..17 {
        for x in 40..45 {
            depth.set(x, y, 5.0);
            rgb.set(0, x, y, 1.0);
            rgb.set(1, x, y, 0.0);
            rgb.set(2, x, y, 0.0);
        }
    }
    sparse.set(42, 14, 5.0);
    Sample {
        rgb,
        depth,
        sparse: Some(sparse),
        intrinsics: Intrinsics {
            fx: 60.0,
            fy: 60.0,
            cx: 31.5,
            cy: 23.5,
        },
        id: "m".into(),
    }
}

fn centroid(pts: impl Iterator<Item = (usize, usize)>) -> (f64, f64) {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for (x, y) in pts {
        sx += x as f64;
        sy += y as f64;
        n += 1.0;
    }
    assert!(n > 0.0, "marker lost");
    (sx / n, sy / n)
}

#[test]
fn rgb_depth_and_sparse_stay_aligned_under_train_augmentation() {
    let cfg = TransformConfig {
        rotate_deg: 10.0,
        jitter: 0.0,
        ..TransformConfig::fit(40, 56, true, CropAnchor::Center)
    };
    let (mut flipped, mut rotated) = (0, 0);
    for seed in 0..12 {
        let mut rng = Rng::new(seed);
        let p = cfg.draw(&mut rng);
        flipped += p.flip as usize;
        rotated += (p.angle_deg.abs() > 3.0) as usize;
        let out = cfg.apply_params(marked(), &p).unwrap();
        let (w, h) = (56, 40);
        let pix = (0..h).flat_map(|v| (0..w).map(move |u| (u, v)));
        let d = centroid(
            pix.clone()
                .filter(|&(u, v)| out.depth.get(u, v) * p.scale > 4.0),
        );
        let c = centroid(
            pix.clone()
                .filter(|&(u, v)| out.rgb.get(0, u, v) > 0.6 && out.rgb.get(1, u, v) < 0.15),
        );
        let sp = out.sparse.as_ref().unwrap();
        let s: Vec<_> = pix.filter(|&(u, v)| sp.get(u, v) * p.scale > 4.0).collect();
        assert_eq!(s.len(), 1, "seed {seed}: {s:?}");
        let s = (s[0].0 as f64, s[0].1 as f64);
        // The marker lands where the geometry sends its centre (42, 14) in all three maps.
        let m = Affine::new(&cfg, 64, 48, &p);
        let want = m.forward(42.0, 14.0);
        for (what, got) in [("depth", d), ("rgb", c), ("sparse", s)] {
            assert!(
                (got.0 - want.0).abs() <= 0.75 && (got.1 - want.1).abs() <= 0.75,
                "seed {seed} {what}: {got:?} vs {want:?} ({p:?})"
            );
        }
        // Depth divided by the scale.
        assert!(
            (out.depth.get(0, h - 1) * p.scale - 2.0).abs() < 1e-5
                || out.depth.get(0, h - 1) == 0.0
        );
    }
    assert!(
        flipped > 2 && flipped < 10 && rotated > 4,
        "{flipped} flips, {rotated} rotations"
    );
}

#[test]
fn intrinsics_follow_resize_crop_and_flip() {
    let cfg = TransformConfig::fit(40, 56, true, CropAnchor::Bottom);
    let p = TransformParams {
        scale: 1.3,
        angle_deg: 0.0,
        flip: true,
        jitter: vec![],
    };
    let mut s = marked();
    let k = s.intrinsics;
    // A 3D point projecting exactly onto source pixel (42, 14).
    let z = 3.0;
    let (x3, y3) = ((42.0 - k.cx) * z / k.fx, (14.0 - k.cy) * z / k.fy);
    let mut sp = DepthMap::zeros(64, 48);
    sp.set(42, 14, z);
    s.sparse = Some(sp);
    let out = cfg.apply_params(s, &p).unwrap();
    let k2 = out.intrinsics;
    // The flipped image shows the mirrored scene (camera x -> -x), which the new K describes.
    let (u, v) = (k2.fx * -x3 / z + k2.cx, k2.fy * y3 / z + k2.cy);
    let sp = out.sparse.unwrap();
    let kept: Vec<_> = (0..40)
        .flat_map(|v| (0..56).map(move |u| (u, v)))
        .filter(|&(a, b)| sp.get(a, b) > 0.0)
        .collect();
    assert_eq!(kept.len(), 1);
    assert!(
        (kept[0].0 as f32 - u).abs() <= 0.5 && (kept[0].1 as f32 - v).abs() <= 0.5,
        "{kept:?} vs ({u}, {v})"
    );
    // By hand: covering scale max(40/48, 56/64) = 0.875, times 1.3 = 1.1375; the resized image
    // is 72.8 x 54.6, so the crop starts at x0 = round(8.4) = 8, y0 = round(14.6) = 15.
    let s_tot = 0.875f32 * 1.3;
    assert!((k2.fx - 60.0 * s_tot).abs() < 1e-3);
    let cx = 55.0 - ((31.5 + 0.5) * s_tot - 0.5 - 8.0);
    let cy = (23.5 + 0.5) * s_tot - 0.5 - 15.0;
    assert!(
        (k2.cx - cx).abs() < 1e-3 && (k2.cy - cy).abs() < 1e-3,
        "{k2:?}"
    );
    assert!((sp.get(kept[0].0, kept[0].1) - z / 1.3).abs() < 1e-6);
}

#[test]
fn shrinking_keeps_every_lidar_point() {
    let mut s = ramp(640, 480);
    let mut sp = DepthMap::zeros(640, 480);
    for j in 0..50 {
        for i in 0..70 {
            sp.set(40 + 8 * i, 40 + 8 * j, 1.0 + i as f32);
        }
    }
    s.sparse = Some(sp);
    let out = TransformConfig::nyu(false)
        .apply(s, &mut Rng::new(0))
        .unwrap();
    // All 3500 points lie inside the crop and 4 target pixels apart: none is lost.
    let sp = out.sparse.unwrap();
    assert_eq!(sp.count_valid(), 3500);
    // Source (40, 40) -> ((40.5 * 0.5 - 0.5) - 8, (40.5 * 0.5 - 0.5) - 6) = (11.75, 13.75) -> (12, 14).
    assert_eq!(sp.get(12, 14), 1.0);
}

#[test]
fn train_draws_are_deterministic_and_jitter_stays_in_range() {
    let cfg = TransformConfig::nyu(true);
    let a = cfg.apply(ramp(640, 480), &mut Rng::new(9)).unwrap();
    let b = cfg.apply(ramp(640, 480), &mut Rng::new(9)).unwrap();
    let c = cfg.apply(ramp(640, 480), &mut Rng::new(10)).unwrap();
    assert_eq!((a.rgb.clone(), a.depth.clone()), (b.rgb, b.depth));
    assert_ne!(a.rgb, c.rgb);
    assert!(a.rgb.data().iter().all(|v| (0.0..=1.0).contains(v)));
    let p = cfg.draw(&mut Rng::new(9));
    assert_eq!(p.jitter.len(), 3);
    assert!((1.0..1.5).contains(&p.scale) && p.angle_deg.abs() < 5.0);
    assert!(p.jitter.iter().all(|&(_, f)| (0.6..1.4).contains(&f)));
    assert_eq!(
        TransformConfig::nyu(false).draw(&mut Rng::new(9)),
        TransformParams::identity()
    );
    // Brightness 0.5 halves, saturation 0 turns grey, contrast 0 gives the mean grey.
    let mut img = Rgb::new(2, 1, vec![0.2, 0.8, 0.4, 0.4, 0.6, 0.0]).unwrap();
    jitter(&mut img, ColorOp::Brightness, 0.5);
    assert_eq!(img.data(), vec![0.1, 0.4, 0.2, 0.2, 0.3, 0.0]);
    jitter(&mut img, ColorOp::Saturation, 0.0);
    let g0 = 0.299 * 0.1 + 0.587 * 0.2 + 0.114 * 0.3;
    assert!(
        (img.data()[0] - g0).abs() < 1e-6
            && (img.data()[2] - g0).abs() < 1e-6
            && (img.data()[4] - g0).abs() < 1e-6
    );
    jitter(&mut img, ColorOp::Contrast, 0.0);
    let g1 = 0.299 * 0.4 + 0.587 * 0.2;
    let mean = (g0 + g1) / 2.0;
    assert!(
        img.data().iter().all(|v| (v - mean).abs() < 1e-6),
        "{:?}",
        img.data()
    );
}

#[test]
fn bad_inputs_are_errors() {
    let mut s = ramp(8, 6);
    s.depth = DepthMap::zeros(8, 5);
    let e = TransformConfig::fit(4, 4, false, CropAnchor::Center)
        .apply(s, &mut Rng::new(0))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("sample ramp: depth is 8x5 but must be 8x6"),
        "{e}"
    );
    let mut s = ramp(8, 6);
    s.sparse = Some(DepthMap::zeros(7, 6));
    let e = TransformConfig::fit(4, 4, false, CropAnchor::Center)
        .apply(s, &mut Rng::new(0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("sparse depth is 7x6"), "{e}");
    let cfg = TransformConfig {
        scale_range: (1.5, 1.0),
        ..TransformConfig::fit(4, 4, true, CropAnchor::Center)
    };
    let e = cfg
        .apply(ramp(8, 6), &mut Rng::new(0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("scale_range (1.5, 1)"), "{e}");
    let e = TransformConfig::fit(0, 4, false, CropAnchor::Center)
        .apply(ramp(8, 6), &mut Rng::new(0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("0x4"), "{e}");
}

/// Throughput of the NYU train transform from 480x640 (with a 2% sparse map) to 228x304.
/// `cargo test -p depthfuse-core --release --lib transform_speed -- --ignored --nocapture`
#[test]
#[ignore]
fn transform_speed() {
    let mut s = ramp(640, 480);
    let mut sp = DepthMap::zeros(640, 480);
    for i in (0..640 * 480).step_by(50) {
        sp.data_mut()[i] = 3.0;
    }
    s.sparse = Some(sp);
    let cfg = TransformConfig::nyu(true);
    let mut rng = Rng::new(1);
    let n = 300;
    // Only the transform is timed: the clone stands in for reading a frame.
    let mut busy = std::time::Duration::ZERO;
    for _ in 0..n {
        let input = s.clone();
        let t = std::time::Instant::now();
        let out = cfg.apply(input, &mut rng).unwrap();
        busy += t.elapsed();
        assert_eq!(out.depth.width(), 304);
    }
    let rate = n as f64 / busy.as_secs_f64();
    println!(
        "transform: {rate:.0} samples/s (480x640 -> 228x304 with 6144 sparse points, one core)"
    );
    assert!(rate > 100.0, "{rate}");
}
