//! Tests of the spec syntax, the beams' geometry, the scans against planes and boxes, and the
//! projection's occlusion check.

use super::*;
use crate::error::Error;
use crate::image::{DepthMap, Intrinsics};
use crate::rng::Rng;

const K: Intrinsics = Intrinsics {
    fx: 50.0,
    fy: 50.0,
    cx: 40.0,
    cy: 30.0,
};
const W: usize = 80;
const H: usize = 60;

fn plane_at(z: f32) -> DepthMap {
    DepthMap::new(W, H, vec![z; W * H]).unwrap()
}

fn centred(extra: &str) -> LidarSpec {
    LidarSpec::parse(&format!("y=0,{extra}")).unwrap()
}

fn spec_field(err: Error) -> String {
    match err {
        Error::Spec { field, .. } => field,
        other => panic!("expected a spec error, got {other}"),
    }
}

#[test]
fn default_spec_and_presets_round_trip() {
    let d = LidarSpec::parse("").unwrap();
    assert_eq!(d, LidarSpec::indoor());
    assert_eq!(d.to_string(), "");
    assert_eq!(d.planes[0].offset, [0.0, 0.1, 0.0]);
    assert_eq!(d.planes[0].beam_count(), 720);
    for s in [LidarSpec::indoor(), LidarSpec::outdoor()] {
        assert_eq!(LidarSpec::parse(&s.to_spec()).unwrap(), s);
    }
    assert_eq!(
        LidarSpec::outdoor().to_string(),
        "y=0.15,pitch=3,res=0.25,range=80,noise=0.03,dropout=0.05"
    );
}

#[test]
fn spec_parses_every_key_and_prints_back() {
    let s = LidarSpec::parse(" x=0.05, y=-0.2 ,z=0.1,pitch=1.5,roll=-2,yaw=10,fov=90,res=0.3,range=30,noise=0.01,dropout=0.25").unwrap();
    let p = &s.planes[0];
    assert_eq!(p.offset, [0.05, -0.2, 0.1]);
    assert_eq!((p.pitch_deg, p.roll_deg, p.yaw_deg), (1.5, -2.0, 10.0));
    assert_eq!(
        (p.fov_deg, p.resolution_deg, p.max_range),
        (90.0, 0.3, 30.0)
    );
    assert_eq!((p.noise_sigma, p.dropout), (0.01, 0.25));
    // fov 90 at 0.3 degrees: 300 steps, 301 beams from -45 to +45.
    assert_eq!(p.beam_count(), 301);
    assert_eq!(LidarSpec::parse(&s.to_string()).unwrap(), s);

    let m = LidarSpec::parse("pitch=2,planes=5,spread=8,range=20").unwrap();
    let pitches: Vec<f32> = m.planes.iter().map(|p| p.pitch_deg).collect();
    assert_eq!(pitches, vec![-2.0, 0.0, 2.0, 4.0, 6.0]);
    assert!(m.planes.iter().all(|p| p.max_range == 20.0));
    assert_eq!(m.to_string(), "pitch=2,range=20,planes=5,spread=8");
    assert_eq!(LidarSpec::parse(&m.to_string()).unwrap(), m);

    // Planes that are not an even spread print as `;` groups and still round-trip.
    let mixed = LidarSpec::parse("pitch=1;y=0.3,fov=120").unwrap();
    assert_eq!(mixed.planes.len(), 2);
    assert_eq!(mixed.to_string(), "pitch=1;y=0.3,fov=120");
    assert_eq!(LidarSpec::parse(&mixed.to_string()).unwrap(), mixed);
}

#[test]
fn spec_errors_name_the_field() {
    for (spec, field) in [
        ("foo=1", "foo"),
        ("fov=abc", "fov"),
        ("fov=0", "fov"),
        ("fov=-10", "fov"),
        ("fov=400", "fov"),
        ("res=0", "res"),
        ("res=-1", "res"),
        ("res=1e-9", "res"),
        ("dropout=1.5", "dropout"),
        ("dropout=-0.1", "dropout"),
        ("range=0", "range"),
        ("noise=-1", "noise"),
        ("x=nan", "x"),
        ("planes=0", "planes"),
        ("planes=two", "planes"),
        ("spread=5", "spread"),
        ("pitch=1,pitch=2", "pitch"),
        ("pitch", "pitch"),
    ] {
        let err = LidarSpec::parse(spec).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains(spec), "{msg}");
        assert_eq!(spec_field(err), field, "{spec}");
    }
    let bad = LidarSpec {
        planes: vec![ScanPlane {
            dropout: 2.0,
            ..ScanPlane::indoor()
        }],
    };
    assert_eq!(spec_field(bad.validate().unwrap_err()), "dropout");
    assert_eq!(
        spec_field(LidarSpec { planes: vec![] }.validate().unwrap_err()),
        "planes"
    );
}

#[test]
fn beam_directions_follow_the_frame_convention() {
    let p = ScanPlane {
        fov_deg: 180.0,
        resolution_deg: 90.0,
        ..ScanPlane::indoor()
    };
    assert_eq!(p.beam_count(), 3);
    let close = |a: [f32; 3], b: [f32; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
    assert!(close(p.beam_direction(0), [-1.0, 0.0, 0.0]));
    assert!(close(p.beam_direction(1), [0.0, 0.0, 1.0]));
    assert!(close(p.beam_direction(2), [1.0, 0.0, 0.0]));
    // Positive pitch tilts the forward beam down (+y), positive yaw turns it right (+x).
    let pitched = ScanPlane {
        pitch_deg: 30.0,
        ..p.clone()
    };
    assert!(close(pitched.beam_direction(1), [0.0, 0.5, 0.75f32.sqrt()]));
    let yawed = ScanPlane {
        yaw_deg: 90.0,
        ..p.clone()
    };
    assert!(close(yawed.beam_direction(1), [1.0, 0.0, 0.0]));
    // Positive roll lowers the right-hand beam.
    let rolled = ScanPlane {
        roll_deg: 30.0,
        ..p
    };
    assert!(close(rolled.beam_direction(2), [0.75f32.sqrt(), 0.5, 0.0]));
}

#[test]
fn plane_at_three_metres_gives_three_metres_on_one_row() {
    let depth = plane_at(3.0);
    let spec = centred("");
    let sparse = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(1)).unwrap();
    // The camera's horizontal FOV is 2 atan(40.5 / 50) = 78 degrees: about 156 beams at 0.5
    // degrees, spread over the 80 columns of one row.
    let valid: Vec<(usize, usize, f32)> = (0..H)
        .flat_map(|y| (0..W).map(move |x| (x, y)))
        .filter_map(|(x, y)| (sparse.get(x, y) > 0.0).then(|| (x, y, sparse.get(x, y))))
        .collect();
    assert!(valid.len() >= 70, "{} points", valid.len());
    for &(_, y, d) in &valid {
        // A level plane through the camera centre projects onto the row of cy.
        assert_eq!(y, 30);
        assert!((d - 3.0).abs() < 1e-5, "{d}");
    }
}

#[test]
fn offset_below_the_camera_still_lands_on_the_plane() {
    let depth = plane_at(3.0);
    let spec = LidarSpec::parse("y=0.3,x=-0.2").unwrap();
    let points = scan(
        &spec,
        &DepthMapCaster::new(&depth, &K).unwrap(),
        &mut Rng::new(1),
    );
    assert!(!points.is_empty());
    // Beams that hit are the forward ones; every hit is on the plane z = 3 at the mount height.
    for p in &points {
        assert!((p[2] - 3.0).abs() < 1e-5, "{p:?}");
        assert!((p[1] - 0.3).abs() < 1e-6, "{p:?}");
    }
    let sparse = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(1)).unwrap();
    // y = 0.3 at z = 3 projects to v = 30 + 50 * 0.1 = 35.
    for y in 0..H {
        for x in 0..W {
            let d = sparse.get(x, y);
            if d > 0.0 {
                assert_eq!(y, 35);
                assert!((d - 3.0).abs() < 1e-5);
            }
        }
    }
    assert!(sparse.count_valid() >= 70);
}

#[test]
fn tilted_plane_depth_matches_analytic_surface() {
    // A slanted wall, stepped per pixel column: depth 4 + 0.02 * column.
    let mut depth = DepthMap::zeros(W, H);
    for y in 0..H {
        for x in 0..W {
            depth.set(x, y, 4.0 + 0.02 * x as f32);
        }
    }
    let spec = centred("");
    let sparse = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(3)).unwrap();
    assert!(sparse.count_valid() > 50);
    for x in 0..W {
        let d = sparse.get(x, 30);
        if d > 0.0 {
            // A stepped surface: the return is on the visible surface of its own pixel.
            assert!(
                (d - depth.get(x, 30)).abs() <= 0.021,
                "x {x}: {d} vs {}",
                depth.get(x, 30)
            );
        }
    }
}

#[test]
fn dropout_one_gives_nothing_and_seeds_are_deterministic() {
    let depth = plane_at(3.0);
    let none = simulate_from_depth(&centred("dropout=1"), &depth, &K, &mut Rng::new(1)).unwrap();
    assert_eq!(none.count_valid(), 0);
    let spec = centred("noise=0.05,dropout=0.3");
    let a = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(9)).unwrap();
    let b = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(9)).unwrap();
    let c = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(10)).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    // About 70% of some 156 beams survive the dropout; the noise stays within 5 sigma.
    let n = a.count_valid();
    assert!((60..=130).contains(&n), "{n}");
    assert!(
        a.data()
            .iter()
            .filter(|&&d| d > 0.0)
            .all(|&d| (d - 3.0).abs() < 0.25)
    );
}

#[test]
fn nothing_beyond_max_range() {
    let depth = plane_at(3.0);
    let sparse = simulate_from_depth(&centred("range=2.9"), &depth, &K, &mut Rng::new(1)).unwrap();
    // Only the oblique beams reach 3 m of depth: at range <= 2.9 none can.
    assert_eq!(sparse.count_valid(), 0);
    // Invalid pixels are free space: a map of zeros gives no returns.
    let empty =
        simulate_from_depth(&centred(""), &DepthMap::zeros(W, H), &K, &mut Rng::new(1)).unwrap();
    assert_eq!(empty.count_valid(), 0);
}

/// A near box (x in [-0.5, 0.5], z in [2, 2.4]) in front of a wall at z = 5, cast analytically
/// in the beam plane; only what a level scan plane needs.
struct BoxAndWall;
impl RayCaster for BoxAndWall {
    fn cast(&self, o: [f32; 3], d: [f32; 3], max_range: f32) -> Option<f32> {
        let mut best = f32::INFINITY;
        if d[2] > 0.0 {
            best = (5.0 - o[2]) / d[2];
        }
        // Slab test of the box in x and z (infinite in y).
        let (mut lo, mut hi) = (0.0f32, f32::INFINITY);
        for (oi, di, a, b) in [(o[0], d[0], -0.5f32, 0.5f32), (o[2], d[2], 2.0, 2.4)] {
            if di.abs() < 1e-12 {
                if oi < a || oi > b {
                    lo = f32::INFINITY;
                }
            } else {
                let (t0, t1) = ((a - oi) / di, (b - oi) / di);
                lo = lo.max(t0.min(t1));
                hi = hi.min(t0.max(t1));
            }
        }
        if lo <= hi && lo < best {
            best = lo;
        }
        (best <= max_range).then_some(best)
    }
}

fn box_and_wall_depth() -> DepthMap {
    let mut depth = DepthMap::zeros(W, H);
    for y in 0..H {
        for x in 0..W {
            // The camera sees the box face (z = 2) where |x_world| <= 0.5 at z = 2.
            let xn = (x as f32 - K.cx) / K.fx;
            depth.set(x, y, if (xn * 2.0).abs() <= 0.5 { 2.0 } else { 5.0 });
        }
    }
    depth
}

#[test]
fn parallax_returns_hidden_from_the_camera_are_dropped() {
    let depth = box_and_wall_depth();
    // The LIDAR 0.6 m right of and 0.3 m below the camera sees the wall just right of the box
    // and the box's right side, which the camera's view of the box front hides. Being below
    // the camera, its plane projects onto different rows at the box (z = 2) and at the wall
    // (z = 5), so the hidden wall points are not simply overwritten by nearer box points.
    let spec = LidarSpec::parse("x=0.6,y=0.3").unwrap();
    let points = scan(&spec, &BoxAndWall, &mut Rng::new(1));
    let tol = Tolerance::for_spec(&spec);
    let without = project(&points, &K, W, H, None, tol).unwrap();
    let with = project(&points, &K, W, H, Some(&depth), tol).unwrap();
    let pixels = || (0..H).flat_map(|y| (0..W).map(move |x| (x, y)));
    let wall_behind_box = pixels()
        .filter(|&(x, y)| depth.get(x, y) == 2.0 && (without.get(x, y) - 5.0).abs() < 1e-4)
        .count();
    assert!(wall_behind_box >= 3, "{wall_behind_box}");
    let hidden = pixels()
        .filter(|&(x, y)| without.get(x, y) > depth.get(x, y) * 1.02)
        .count();
    // With the check, every return agrees with what the camera sees, and only the hidden ones
    // went.
    for (x, y) in pixels() {
        let d = with.get(x, y);
        if d > 0.0 {
            assert!(
                (d - depth.get(x, y)).abs() < 1e-3,
                "({x}, {y}): {d} vs {}",
                depth.get(x, y)
            );
        }
    }
    assert_eq!(without.count_valid() - with.count_valid(), hidden);
    assert!(with.count_valid() > 30);

    // The depth-map caster gives the same verdict: no kept return disagrees with the map.
    let sim = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(1)).unwrap();
    assert!(sim.count_valid() > 30, "{}", sim.count_valid());
    for (x, y) in pixels() {
        let d = sim.get(x, y);
        if d > 0.0 {
            assert!(
                (d - depth.get(x, y)).abs() <= 0.02 * depth.get(x, y) + 1e-4,
                "({x}, {y}): {d}"
            );
        }
    }
}

#[test]
fn project_keeps_the_nearest_and_checks_sizes() {
    let pts = [
        [0.0, 0.0, 4.0],
        [0.0, 0.0, 2.0],
        [0.0, 0.0, 3.0],
        [0.0, 0.0, -1.0],
        [100.0, 0.0, 1.0],
    ];
    let tol = Tolerance {
        relative: 0.0,
        absolute: 0.0,
    };
    let d = project(&pts, &K, W, H, None, tol).unwrap();
    assert_eq!(d.count_valid(), 1);
    assert_eq!(d.get(40, 30), 2.0);
    assert!(project(&pts, &K, W, H, Some(&DepthMap::zeros(3, 3)), tol).is_err());
    let bad_k = Intrinsics { fx: 0.0, ..K };
    assert!(matches!(
        project(&pts, &bad_k, W, H, None, tol),
        Err(Error::Invalid(_))
    ));
    assert!(matches!(
        simulate_from_depth(
            &LidarSpec::indoor(),
            &plane_at(1.0),
            &bad_k,
            &mut Rng::new(0)
        ),
        Err(Error::Invalid(_))
    ));
}
