//! Tests of the kinds, determinism, free space, the rendered geometry against analytic depth,
//! the LIDAR's returns, the splits and the written data sets.

use super::*;
use crate::data::Split;
use crate::error::Error;
use crate::image::Intrinsics;
use crate::lidar::LidarSpec;
use crate::rng::Rng;
use rayon::prelude::*;

fn small(kind: SceneKind) -> SynthConfig {
    SynthConfig::new(kind, 80, 60, 42)
}

#[test]
fn kind_parses_and_prints() {
    assert_eq!("indoor".parse::<SceneKind>().unwrap(), SceneKind::Indoor);
    assert_eq!("Outdoor".parse::<SceneKind>().unwrap(), SceneKind::Outdoor);
    assert!(matches!(
        "street".parse::<SceneKind>(),
        Err(Error::Spec { .. })
    ));
    assert_eq!(
        serde_json::to_string(&SceneKind::Outdoor).unwrap(),
        "\"outdoor\""
    );
    assert_eq!(SceneKind::Indoor.to_string(), "indoor");
    // Kinect at half size: fx = 518.86 / 2.
    let k = SceneKind::Indoor.intrinsics(320, 240);
    assert!((k.fx - 259.43).abs() < 1e-3 && k.cx == 159.5 && k.cy == 119.5);
    // KITTI scaled to 240 rows (0.64) and centre-cropped to 320 columns.
    let k = SceneKind::Outdoor.intrinsics(320, 240);
    assert!((k.fx - 461.79).abs() < 1e-2, "{k:?}");
    assert_eq!(SynthConfig::id(4 * 123 + 1), "s000123_v01");
}

#[test]
fn render_is_deterministic_and_in_range() {
    for kind in SceneKind::ALL {
        let cfg = small(kind);
        for i in [0, 1, 5] {
            let a = render(&cfg, i);
            let b = render(&cfg, i);
            assert_eq!(a.rgb, b.rgb);
            assert_eq!(a.depth, b.depth);
            assert_eq!(a.sparse, b.sparse);
            assert!(a.rgb.data().iter().all(|v| (0.0..=1.0).contains(v)));
            let (lo, hi) = kind.depth_range();
            assert!(
                a.depth
                    .data()
                    .iter()
                    .all(|&d| d == 0.0 || (lo..=hi).contains(&d)),
                "{kind}"
            );
            assert!(
                a.depth.count_valid() > a.depth.data().len() / 3,
                "{kind} frame {i}: {}",
                a.depth.count_valid()
            );
            assert!(
                a.sparse
                    .as_ref()
                    .unwrap()
                    .data()
                    .iter()
                    .all(|d| d.is_finite())
            );
        }
        assert_ne!(render(&cfg, 0).rgb, render(&cfg, 1).rgb);
    }
}

/// The issue's rules over 1000 seeds of each kind (frame `seed % 8` of each, small images):
/// camera and LIDAR mount in free space, at least 20% of the in-view beams shown, and at most
/// 5% of the frames dominated (> 70%) by one surface.
#[test]
fn a_thousand_seeds_keep_free_space_and_see_their_lidar() {
    for kind in SceneKind::ALL {
        let (w, h) = match kind {
            SceneKind::Indoor => (64, 48),
            SceneKind::Outdoor => (128, 40),
        };
        let results: Vec<(f32, f32, f32)> = (0..1000u64)
            .into_par_iter()
            .map(|seed| {
                let cfg = SynthConfig::new(kind, w, h, seed);
                let index = (seed % 8) as usize;
                let (frame, view) = render_frame(&cfg, index).unwrap();
                let (scene, _) = cfg.scene(index);
                let mount = view.camera.to_world(cfg.lidar.planes[0].offset);
                let free = scene
                    .clearance(view.camera.position)
                    .min(scene.clearance(mount));
                (free, frame.return_share(), frame.largest_surface_share())
            })
            .collect();
        for (seed, (free, returns, _)) in results.iter().enumerate() {
            assert!(
                *free >= kind.clearance(),
                "{kind} seed {seed}: clearance {free}"
            );
            assert!(
                *returns >= MIN_RETURN_SHARE,
                "{kind} seed {seed}: returns {returns}"
            );
        }
        let dominated = results.iter().filter(|r| r.2 > MAX_SURFACE_SHARE).count();
        assert!(
            dominated <= 50,
            "{kind}: {dominated} of 1000 frames dominated by one surface"
        );
    }
}

#[test]
fn camera_search_keeps_an_offset_lidar_mount_in_free_space() {
    // A mount 0.5 m to the side: the search must still find a pose with both points free.
    let mut cfg = SynthConfig::new(SceneKind::Indoor, 48, 36, 9);
    cfg.lidar = LidarSpec::parse("x=0.5").unwrap();
    for index in 0..8 {
        let (_, view) = render_frame(&cfg, index).unwrap();
        let (scene, _) = cfg.scene(index);
        let mount = view.camera.to_world([0.5, 0.1, 0.0]);
        assert!(scene.clearance(mount) >= 0.3, "frame {index}");
    }
}

#[test]
fn outdoor_sky_has_no_depth_and_other_colour() {
    let cfg = SynthConfig::new(SceneKind::Outdoor, 160, 48, 3);
    // Over a few frames the top row is mostly sky or far facade; some pixel must be sky.
    let skies: usize = (0..4)
        .map(|i| render(&cfg, i))
        .map(|s| (0..160).filter(|&x| s.depth.get(x, 0) == 0.0).count())
        .sum();
    assert!(skies > 0);
}

#[test]
fn one_known_plane_renders_its_analytic_depth() {
    // A floor (y = 0) seen from 1.5 m, level: depth at row v is h * fy / (v - cy) below the
    // horizon and the sky above it; a fronto-parallel wall at z = 4 gives 4 everywhere.
    let k = Intrinsics {
        fx: 60.0,
        fy: 60.0,
        cx: 39.5,
        cy: 29.5,
    };
    let cam = Camera {
        position: [0.0, 1.5, 0.0],
        yaw_deg: 0.0,
        pitch_deg: 0.0,
        roll_deg: 0.0,
    };
    let view = View {
        camera: cam,
        intrinsics: k,
        width: 80,
        height: 60,
    };
    let mut scene = Scene::new(
        Light::Sun {
            direction: [0.3, 1.0, -0.2],
            intensity: 1.0,
        },
        0.3,
    );
    scene
        .add(&[(
            Shape::Plane {
                normal: [0.0, 1.0, 0.0],
                offset: 0.0,
            },
            Material::solid([0.5; 3]),
        )])
        .unwrap();
    let f = scene.render(&view, None, false, &mut Rng::new(0)).unwrap();
    for y in 0..60 {
        for x in 0..80 {
            let d = f.depth.get(x, y);
            if (y as f32) > k.cy {
                let want = 1.5 * k.fy / (y as f32 - k.cy);
                assert!((d - want).abs() <= 1e-5 * want, "({x}, {y}): {d} vs {want}");
            } else {
                assert_eq!(d, 0.0);
            }
        }
    }
    // Lit floor in [0, 1]; sky above with its own colour.
    assert!((f.rgb.get(0, 40, 50) - 0.5 * (0.3 + 0.7 * (1.0 / 1.0770330f32))).abs() < 0.06);

    let mut wall = Scene::new(
        Light::Point {
            position: [0.0, 1.5, 1.0],
            intensity: 1.0,
        },
        0.3,
    );
    wall.add(&[(
        Shape::Plane {
            normal: [0.0, 0.0, 1.0],
            offset: 4.0,
        },
        Material::solid([0.5; 3]),
    )])
    .unwrap();
    let cam = Camera {
        position: [0.0, 1.5, 0.0],
        yaw_deg: 0.0,
        pitch_deg: 0.0,
        roll_deg: 0.0,
    };
    let f = wall
        .render(
            &View {
                camera: cam,
                ..view
            },
            Some(&LidarSpec::parse("y=0.2").unwrap()),
            false,
            &mut Rng::new(0),
        )
        .unwrap();
    assert!(f.depth.data().iter().all(|&d| (d - 4.0).abs() < 1e-5));
    // The LIDAR 0.2 m below the camera: its plane meets the wall on row cy + fy * 0.2 / 4 = 32.5,
    // i.e. pixel rows 32 or 33, every return at 4 m.
    let sparse = f.sparse.unwrap();
    assert!(sparse.count_valid() > 40);
    for y in 0..60 {
        for x in 0..80 {
            let d = sparse.get(x, y);
            if d > 0.0 {
                assert!(y == 32 || y == 33, "row {y}");
                assert!((d - 4.0).abs() < 1e-4);
            }
        }
    }
}

#[test]
fn yawed_and_pitched_camera_sees_the_plane_it_should() {
    // Looking down 90 degrees at a floor 2 m below: depth 2 everywhere.
    let k = Intrinsics {
        fx: 40.0,
        fy: 40.0,
        cx: 19.5,
        cy: 14.5,
    };
    let cam = Camera {
        position: [1.0, 2.0, 3.0],
        yaw_deg: 37.0,
        pitch_deg: 90.0,
        roll_deg: 0.0,
    };
    let mut scene = Scene::new(
        Light::Sun {
            direction: [0.0, 1.0, 0.0],
            intensity: 1.0,
        },
        0.3,
    );
    scene
        .add(&[(
            Shape::Plane {
                normal: [0.0, 1.0, 0.0],
                offset: 0.0,
            },
            Material::solid([0.5; 3]),
        )])
        .unwrap();
    let f = scene
        .render(
            &View {
                camera: cam,
                intrinsics: k,
                width: 40,
                height: 30,
            },
            None,
            false,
            &mut Rng::new(0),
        )
        .unwrap();
    assert!(
        f.depth.data().iter().all(|&d| (d - 2.0).abs() < 1e-4),
        "{:?}",
        &f.depth.data()[..4]
    );
}

#[test]
fn lidar_points_lie_on_the_rendered_surfaces() {
    for kind in SceneKind::ALL {
        let mut cfg = SynthConfig::new(kind, 160, 120, 7);
        cfg.lidar = LidarSpec::parse(&format!(
            "{},noise=0",
            kind.lidar().to_spec().replace("noise=0.03,", "")
        ))
        .unwrap();
        let mut total = 0;
        for i in 0..8 {
            let s = render(&cfg, i);
            let sparse = s.sparse.unwrap();
            for (sv, dv) in sparse.data().iter().zip(s.depth.data()) {
                if *sv > 0.0 {
                    total += 1;
                    assert!(
                        *dv > 0.0 && (sv - dv).abs() <= 0.02 * dv + 1e-4,
                        "{kind} frame {i}: {sv} vs {dv}"
                    );
                }
            }
        }
        assert!(total > 100, "{kind}: {total} points in 8 frames");
    }
}

#[test]
fn parallax_drops_hidden_returns_in_a_scene() {
    // A box in front of a wall, LIDAR 0.5 m right of and 0.3 m below the camera: without the
    // occlusion check some returns would be wall points behind the box.
    let k = Intrinsics {
        fx: 60.0,
        fy: 60.0,
        cx: 39.5,
        cy: 29.5,
    };
    let mut scene = Scene::new(
        Light::Sun {
            direction: [0.0, 1.0, -1.0],
            intensity: 1.0,
        },
        0.3,
    );
    let m = Material::solid([0.5; 3]);
    scene
        .add(&[(
            Shape::Plane {
                normal: [0.0, 0.0, 1.0],
                offset: 6.0,
            },
            m,
        )])
        .unwrap();
    scene
        .add(&[(
            Shape::Box {
                centre: [0.0, 1.0, 2.5],
                half: [0.5, 1.0, 0.3],
                yaw_deg: 0.0,
                pitch_deg: 0.0,
            },
            m,
        )])
        .unwrap();
    let cam = Camera {
        position: [0.0, 1.0, 0.0],
        yaw_deg: 0.0,
        pitch_deg: 0.0,
        roll_deg: 0.0,
    };
    let view = View {
        camera: cam,
        intrinsics: k,
        width: 80,
        height: 60,
    };
    let spec = LidarSpec::parse("x=0.5,y=0.3").unwrap();
    let f = scene
        .render(&view, Some(&spec), false, &mut Rng::new(0))
        .unwrap();
    let points = crate::lidar::scan(&spec, &scene.caster(&cam), &mut Rng::new(0));
    let raw = crate::lidar::project(
        &points,
        &k,
        80,
        60,
        None,
        crate::lidar::Tolerance::for_spec(&spec),
    )
    .unwrap();
    let hidden = raw
        .data()
        .iter()
        .zip(f.depth.data())
        .filter(|(r, d)| **r > **d * 1.02)
        .count();
    assert!(hidden >= 2, "{hidden}");
    let sparse = f.sparse.unwrap();
    assert!(sparse.count_valid() > 20);
    assert!(
        sparse
            .data()
            .iter()
            .zip(f.depth.data())
            .all(|(s, d)| *s == 0.0 || (s - d).abs() <= 0.02 * d)
    );
}

#[test]
fn splits_are_by_scene_and_disjoint() {
    let cfg = SynthConfig::new(SceneKind::Indoor, 32, 24, 5);
    let n = 400;
    let mut val_scenes = std::collections::BTreeSet::new();
    let mut train_scenes = std::collections::BTreeSet::new();
    for i in 0..n {
        match cfg.split(i) {
            Split::Val => val_scenes.insert(i / FRAMES_PER_SCENE),
            Split::Train => train_scenes.insert(i / FRAMES_PER_SCENE),
        };
    }
    assert!(val_scenes.is_disjoint(&train_scenes));
    // 100 scenes at 20%: between 8 and 35 in val.
    assert!((8..=35).contains(&val_scenes.len()), "{}", val_scenes.len());
    let none = SynthConfig {
        val_fraction: 0.0,
        ..cfg.clone()
    };
    assert!((0..n).all(|i| none.split(i) == Split::Train));
    assert!(
        SynthConfig {
            val_fraction: 1.5,
            ..cfg
        }
        .validate()
        .is_err()
    );
}

#[test]
fn write_dataset_counts_and_is_byte_identical() {
    let cfg = SynthConfig {
        val_fraction: 0.5,
        ..SynthConfig::new(SceneKind::Outdoor, 64, 32, 11)
    };
    let count = 12;
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let seen = std::sync::atomic::AtomicUsize::new(0);
    let progress = |_i: usize| {
        seen.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    };
    let ma = write_dataset(&cfg, count, a.path(), &progress).unwrap();
    let mb = write_dataset(&cfg, count, b.path(), &|_| {}).unwrap();
    assert_eq!(seen.into_inner(), count);
    assert_eq!(ma.train + ma.val, count);
    let val = (0..count).filter(|&i| cfg.split(i) == Split::Val).count();
    assert_eq!(ma.val, val);
    assert_eq!((ma.width, ma.height, ma.seed), (64, 32, Some(11)));
    assert_eq!(ma.kind, "synthetic-outdoor");
    // The folder reads back through the data engineer's reader with the same frame count.
    let back = crate::data::folder::Manifest::read(a.path()).unwrap();
    assert_eq!(back, ma);
    assert_eq!(
        ma.lidar.as_deref(),
        Some(LidarSpec::outdoor().to_spec().as_str())
    );
    assert_eq!(ma, mb);
    // Every file of the first set exists with the same bytes in the second.
    let mut files = 0;
    let mut stack = vec![a.path().to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(a.path()).unwrap();
                assert_eq!(
                    std::fs::read(&p).unwrap(),
                    std::fs::read(b.path().join(rel)).unwrap(),
                    "{}",
                    rel.display()
                );
                files += 1;
            }
        }
    }
    assert!(files >= 3 * count, "{files} files");
}

#[test]
#[ignore = "measurement: cargo test --release --lib synth:: -- --ignored --nocapture"]
fn measure_frames_per_second() {
    for kind in SceneKind::ALL {
        let _ = bench(kind, 320, 240, 8).unwrap();
        let fps = bench(kind, 320, 240, 200).unwrap();
        println!(
            "synth {kind} 240x320: {fps:.1} frames/s on {} threads",
            rayon::current_num_threads()
        );
    }
}

#[test]
fn retexturing_changes_the_surfaces_only_and_mixed_keeps_about_half() {
    use super::textures::{TextureBank, TextureMode, retexture};
    // A bank of one 2x2 pattern, written as GIMP writes them.
    let dir = tempfile::tempdir().unwrap();
    let mut pat = Vec::new();
    for v in [29u32, 1, 2, 2, 3] {
        pat.extend_from_slice(&v.to_be_bytes());
    }
    pat.extend_from_slice(b"GPATtest\0");
    pat.extend_from_slice(&[200; 12]);
    std::fs::write(dir.path().join("t.pat"), pat).unwrap();
    std::fs::write(
        dir.path().join("textures.json"),
        r#"{"textures": [{"file": "t.pat", "package": "test", "licence": "CC0", "kind": "pattern"}]}"#,
    )
    .unwrap();
    let bank = TextureBank::load(dir.path()).unwrap();
    let cfg = small(SceneKind::Indoor);
    let (procedural, _) = cfg.scene(0);
    let is_photo = |m: &Material| matches!(m.pattern, Pattern::Photo { .. });
    let mut counts = Vec::new();
    for mode in [
        TextureMode::Procedural,
        TextureMode::Photo,
        TextureMode::Mixed,
    ] {
        let mut s = procedural.clone();
        retexture(&mut s, mode, &bank, &mut Rng::fork(1, 0));
        assert_eq!(s.shape_count(), procedural.shape_count(), "geometry kept");
        let n = s.materials_mut().len();
        counts.push((s.materials_mut().iter().filter(|m| is_photo(m)).count(), n));
    }
    let (none, n) = counts[0];
    assert_eq!(none, 0);
    assert_eq!(counts[1], (n, n), "photo: every surface");
    let mixed = counts[2].0 as f64 / n as f64;
    assert!(
        n >= 10 && (0.2..=0.8).contains(&mixed),
        "mixed: {mixed} of {n}"
    );
}

#[test]
fn photo_textures_change_the_image_not_the_depth() {
    // The bank `make setup` installs (.venv/textures).
    if let Err(e) = super::textures::bank() {
        panic!("{e}");
    }
    let procedural = small(SceneKind::Indoor);
    let photo = SynthConfig {
        textures: super::textures::TextureMode::Photo,
        ..procedural.clone()
    };
    for i in 0..3 {
        let (a, b) = (render(&procedural, i), render(&photo, i));
        assert_eq!(a.depth, b.depth, "frame {i}: the geometry is the same");
        assert_eq!(a.sparse, b.sparse, "frame {i}: so is the LIDAR");
        let differ = a
            .rgb
            .data()
            .iter()
            .zip(b.rgb.data())
            .filter(|(x, y)| x != y)
            .count();
        assert!(
            differ > a.rgb.data().len() / 2,
            "frame {i}: {differ} values differ"
        );
    }
    // A spec asks for it by name.
    let spec = dataset::SynthSpec::parse("synth:indoor,textures=mixed").unwrap();
    assert_eq!(spec.textures, super::textures::TextureMode::Mixed);
    assert!(dataset::SynthSpec::parse("synth:indoor,textures=flickr").is_err());
}

#[test]
fn a_tinted_lamp_tints_the_image_and_leaves_the_depth() {
    // A grey floor and a wall 4 m ahead, lit by a lamp above: with white light every pixel is
    // grey (R = B); a warm lamp (R 1, B 0.6) makes the lit surfaces redder, by at most 1 / 0.6
    // (the white ambient term dilutes it); a cool second lamp pulls it back towards blue.
    let view = View {
        camera: Camera::level([0.0, 1.2, 0.0], 0.0, 0.0),
        intrinsics: Intrinsics {
            fx: 40.0,
            fy: 40.0,
            cx: 19.5,
            cy: 14.5,
        },
        width: 40,
        height: 30,
    };
    let lamp = |x: f32| Light::Point {
        position: [x, 2.5, 2.0],
        intensity: 1.2,
    };
    let mut scene = Scene::new(lamp(0.0), 0.3);
    let grey = Material::solid([0.5; 3]);
    for (normal, offset) in [([0.0, 1.0, 0.0], 0.0), ([0.0, 0.0, -1.0], -4.0)] {
        scene
            .add(&[(Shape::Plane { normal, offset }, grey)])
            .unwrap();
    }
    let red_over_blue = |scene: &Scene| {
        let f = scene.render(&view, None, false, &mut Rng::new(0)).unwrap();
        let sum = |c: usize| -> f32 {
            (0..30)
                .flat_map(|y| (0..40).map(move |x| (x, y)))
                .map(|(x, y)| f.rgb.get(c, x, y))
                .sum()
        };
        (sum(0) / sum(2), f.depth)
    };
    let (white, depth) = red_over_blue(&scene);
    assert!((white - 1.0).abs() < 1e-5, "{white}");
    scene.light_colour = generate::lamp_colour(0.0);
    assert_eq!(scene.light_colour, [1.0, 0.8, 0.6]);
    let (warm, warm_depth) = red_over_blue(&scene);
    assert_eq!(warm_depth, depth);
    assert!(warm > 1.15 && warm < 1.0 / 0.6, "{warm}");
    scene.lamps.push((lamp(1.0), generate::lamp_colour(1.0)));
    let (mixed, _) = red_over_blue(&scene);
    assert!(mixed > 1.0 && mixed < warm, "{mixed} vs {warm}");
    assert_eq!(generate::lamp_colour(0.5), [1.0; 3]);
}

#[test]
fn varied_lighting_changes_the_image_not_the_depth_and_is_for_rooms() {
    let preset = small(SceneKind::Indoor);
    let varied = SynthConfig {
        lighting: Lighting::Varied,
        ..preset.clone()
    };
    varied.validate().unwrap();
    for i in 0..3 {
        let (a, b) = (render(&preset, i), render(&varied, i));
        assert_eq!(a.depth, b.depth, "frame {i}: the geometry is the same");
        assert_eq!(a.sparse, b.sparse, "frame {i}: so is the LIDAR");
        assert_ne!(a.rgb, b.rgb, "frame {i}");
    }
    let streets = SynthConfig {
        lighting: Lighting::Varied,
        ..small(SceneKind::Outdoor)
    };
    assert!(
        streets
            .validate()
            .unwrap_err()
            .to_string()
            .contains("indoor")
    );
    let spec = dataset::SynthSpec::parse("synth:indoor,lighting=varied").unwrap();
    assert_eq!(spec.lighting, Lighting::Varied);
}

#[test]
fn supersampling_is_the_area_mean_of_a_larger_render_and_keeps_depth() {
    let mut base = small(SceneKind::Outdoor);
    base.sensor_noise = false;
    let k = 2;
    let ss = SynthConfig {
        supersample: k,
        ..base.clone()
    };
    for index in [0, 5] {
        let (one, view) = render_frame(&base, index).unwrap();
        let (aa, view_aa) = render_frame(&ss, index).unwrap();
        // Same pose, depth, surfaces and LIDAR: only the colour changes.
        assert_eq!(view.camera.position, view_aa.camera.position);
        assert_eq!(one.depth, aa.depth);
        assert_eq!(one.sparse, aa.sparse);
        assert_eq!(one.surface, aa.surface);
        assert_ne!(one.rgb, aa.rgb);
        // The same view rendered k times larger (pixel centres at the sub-samples), then
        // averaged over k x k blocks.
        let i = view.intrinsics;
        let big_view = View {
            intrinsics: Intrinsics {
                fx: i.fx * k as f32,
                fy: i.fy * k as f32,
                cx: (i.cx + 0.5) * k as f32 - 0.5,
                cy: (i.cy + 0.5) * k as f32 - 0.5,
            },
            width: view.width * k,
            height: view.height * k,
            ..view
        };
        let scene = base.scene_of(index);
        let big = scene
            .render(&big_view, None, false, &mut Rng::new(0))
            .unwrap();
        let (mut pairs, mut kept) = (Vec::new(), 0);
        for c in 0..3 {
            for y in 0..view.height {
                for x in 0..view.width {
                    let block: Vec<f32> = (0..k * k)
                        .map(|s| big.rgb.get(c, k * x + s % k, k * y + s / k))
                        .collect();
                    // Each image is exposed (a gain) and clipped at 1 on its own: compare
                    // where neither clipped.
                    let a = aa.rgb.get(c, x, y);
                    if a < 0.95 && block.iter().all(|&v| v < 0.95) {
                        pairs.push((a, block.iter().sum::<f32>() / (k * k) as f32));
                    }
                    kept += 1;
                }
            }
        }
        assert!(
            pairs.len() > kept / 2,
            "{} of {kept} unclipped",
            pairs.len()
        );
        let gain = pairs.iter().map(|(a, b)| a * b).sum::<f32>()
            / pairs.iter().map(|(_, b)| b * b).sum::<f32>();
        let close = pairs
            .iter()
            .filter(|(a, b)| (a - gain * b).abs() <= 1e-3)
            .count();
        assert!(
            close as f64 >= 0.99 * pairs.len() as f64,
            "frame {index}: {close} of {} within 1e-3 (gain {gain})",
            pairs.len()
        );
    }
    let bad = SynthConfig {
        supersample: 0,
        ..base.clone()
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("supersample")
    );
}

/// The main room and the furniture placed in scene `index` of `cfg`.
fn room_of(cfg: &SynthConfig, index: usize) -> (f32, f32, usize) {
    match cfg.scene(index * FRAMES_PER_SCENE).1 {
        render::Layout::Indoor(room) => {
            let main = room.rooms[0];
            (main.x1 - main.x0, main.z1 - main.z0, room.targets.len())
        }
        render::Layout::Outdoor(_) => panic!("a street"),
    }
}

#[test]
fn room_ranges_bound_the_main_room_and_its_furniture() {
    use super::dataset::SynthSpec;
    let spec = SynthSpec::parse("synth:indoor,room=2.5..3,furniture=30..40").unwrap();
    assert_eq!(spec.room.side, (2.5, 3.0));
    assert_eq!(spec.room.furniture, (30, 40));
    let preset = small(SceneKind::Indoor);
    let mut tight = preset.clone();
    tight.room.side = (2.5, 3.0);
    let mut empty = preset.clone();
    empty.room.furniture = (0, 0);
    let mut full = preset.clone();
    full.room = RoomRange {
        side: (7.0, 7.5),
        furniture: (40, 40),
    };
    let mut big = preset.clone();
    big.room.side = (7.0, 7.5);
    let (mut placed_full, mut placed_big) = (0, 0);
    for i in 0..8 {
        let (w, d, _) = room_of(&tight, i);
        assert!(
            (2.5..=3.0).contains(&w) && (2.5..=3.0).contains(&d),
            "{i}: {w} x {d}"
        );
        assert_eq!(room_of(&empty, i).2, 0, "{i}: no piece was asked for");
        let n = room_of(&full, i).2;
        assert!(n <= 40, "{i}: {n} pieces placed of 40 tried");
        placed_full += n;
        placed_big += room_of(&big, i).2;
        let (pw, pd, pn) = room_of(&preset, i);
        assert!((3.0..=7.5).contains(&pw) && (3.0..=7.5).contains(&pd));
        assert!(pn <= 24);
    }
    assert!(
        placed_full > placed_big,
        "40 pieces a room fill more than 5-24: {placed_full} against {placed_big}"
    );
    let spelled = SynthSpec::parse("synth:indoor,room=3..7.5,furniture=5..24").unwrap();
    assert!(spelled.room.is_preset());
    for (bad, field) in [
        ("synth:indoor,room=1..3", "room"),
        ("synth:indoor,room=5..4", "room"),
        ("synth:indoor,furniture=2.5..4", "furniture"),
        ("synth:indoor,furniture=10..80", "room"),
        ("synth:outdoor,room=3..5", "room"),
    ] {
        let e = SynthSpec::parse(bad).unwrap_err().to_string();
        assert!(e.contains(field), "{bad}: {e}");
    }
}
