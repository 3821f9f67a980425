//! Tests of the primitives' intersections, pitched boxes, clearance, camera roll and the checks on
//! shapes.

use super::*;

#[test]
fn primitives_hit_where_geometry_says() {
    let b = Prim {
        shape: Shape::Box {
            centre: [0.0, 0.0, 5.0],
            half: [1.0, 1.0, 1.0],
            yaw_deg: 0.0,
            pitch_deg: 0.0,
        },
        material: 0,
        axes: IDENTITY,
    };
    assert_eq!(b.hit([0.0; 3], [0.0, 0.0, 1.0]), Some((4.0, 2)));
    // Yawed 45 degrees, the box's edge faces the ray: sqrt(2) nearer than its centre.
    let y = Prim {
        shape: Shape::Box {
            centre: [0.0, 0.0, 5.0],
            half: [1.0, 1.0, 1.0],
            yaw_deg: 45.0,
            pitch_deg: 0.0,
        },
        material: 0,
        axes: box_axes(45.0, 0.0),
    };
    let (t, _) = y.hit([0.0; 3], [0.0, 0.0, 1.0]).unwrap();
    assert!((t - (5.0 - 2f32.sqrt())).abs() < 1e-5, "{t}");
    let sp = Prim {
        shape: Shape::Sphere {
            centre: [0.0, 0.0, 5.0],
            radius: 2.0,
        },
        material: 0,
        axes: IDENTITY,
    };
    assert_eq!(sp.hit([0.0; 3], [0.0, 0.0, 2.0]).unwrap().0, 1.5);
    let cy = Prim {
        shape: Shape::Cylinder {
            base: [0.0, -1.0, 5.0],
            radius: 0.5,
            height: 2.0,
        },
        material: 0,
        axes: IDENTITY,
    };
    assert_eq!(cy.hit([0.0; 3], [0.0, 0.0, 1.0]).unwrap(), (4.5, 0));
    // From above, the top cap at y = 1.
    assert_eq!(cy.hit([0.0, 3.0, 5.0], [0.0, -1.0, 0.0]).unwrap(), (2.0, 1));
    let pl = Prim {
        shape: Shape::Plane {
            normal: [0.0, 1.0, 0.0],
            offset: 0.0,
        },
        material: 0,
        axes: IDENTITY,
    };
    assert_eq!(pl.hit([0.0, 2.0, 0.0], [0.0, -1.0, 1.0]).unwrap().0, 2.0);
    assert!(pl.hit([0.0, 2.0, 0.0], [0.0, 1.0, 1.0]).is_none());
}

#[test]
fn pitched_box_is_a_ramp() {
    // A 10 m long slab pitched 30 degrees, centred at the origin: a vertical ray down at
    // z = 2 meets its top face (half thickness 0.1) at y = 2 tan 30 + 0.1 / cos 30.
    let shape = Shape::Box {
        centre: [0.0; 3],
        half: [1.0, 0.1, 5.0],
        yaw_deg: 0.0,
        pitch_deg: 30.0,
    };
    let p = Prim {
        shape,
        material: 0,
        axes: box_axes(0.0, 30.0),
    };
    let (t, face) = p.hit([0.0, 10.0, 2.0], [0.0, -1.0, 0.0]).unwrap();
    let want = 10.0 - (2.0 * 30f32.to_radians().tan() + 0.1 / 30f32.to_radians().cos());
    assert!((t - want).abs() < 1e-4, "{t} vs {want}");
    assert_eq!(face, 1);
    let (n, ..) = p.surface([0.0, 10.0 - t, 2.0], face);
    assert!(
        (n[1] - 30f32.to_radians().cos()).abs() < 1e-5 && n[2] < 0.0,
        "{n:?}"
    );
    // Its bounding box holds the raised end: z = 5 cos 30, y = 5 sin 30 (+ thickness).
    let b = Aabb::of(&shape).unwrap();
    assert!(
        (b.hi[1] - (2.5 + 0.1 * 30f32.to_radians().cos())).abs() < 1e-4,
        "{b:?}"
    );
    assert!(
        (b.hi[2] - (5.0 * 30f32.to_radians().cos() + 0.05)).abs() < 1e-4,
        "{b:?}"
    );
}

#[test]
fn clearance_is_the_distance_to_the_nearest_surface() {
    let mut s = Scene::new(
        Light::Sun {
            direction: [0.0, 1.0, 0.0],
            intensity: 1.0,
        },
        0.3,
    );
    let m = Material::solid([0.5; 3]);
    s.add(&[(
        Shape::Plane {
            normal: [0.0, 2.0, 0.0],
            offset: 0.0,
        },
        m,
    )])
    .unwrap();
    s.add(&[(
        Shape::Box {
            centre: [0.0, 1.0, 5.0],
            half: [1.0, 1.0, 1.0],
            yaw_deg: 0.0,
            pitch_deg: 0.0,
        },
        m,
    )])
    .unwrap();
    s.add(&[(
        Shape::Cylinder {
            base: [10.0, 0.0, 0.0],
            radius: 0.5,
            height: 2.0,
        },
        m,
    )])
    .unwrap();
    // 1.5 m above the floor, 2 m in front of the box: the floor is nearer.
    assert!((s.clearance([0.0, 1.5, 2.0]) - 1.5).abs() < 1e-6);
    // 0.4 m in front of the box face at z = 4, 1 m up.
    assert!((s.clearance([0.0, 1.0, 3.6]) - 0.4).abs() < 1e-6);
    // Off the box's corner edge (x = 1, z = 4): sqrt(0.3^2 + 0.4^2) = 0.5.
    assert!((s.clearance([1.3, 1.0, 3.6]) - 0.5).abs() < 1e-6);
    // Inside the box: negative, minus the distance to its nearest face (0.5).
    assert!((s.clearance([0.0, 1.0, 4.5]) + 0.5).abs() < 1e-6);
    // Beside the cylinder, 1 m up: 0.25 from its side; above its top cap: 0.5.
    assert!((s.clearance([10.75, 1.0, 0.0]) - 0.25).abs() < 1e-6);
    assert!((s.clearance([10.0, 2.5, 0.0]) - 0.5).abs() < 1e-6);
}

#[test]
fn roll_turns_the_image_axes_about_the_optical_axis() {
    let level = Camera::level([0.0, 1.0, 0.0], 30.0, 10.0);
    let rolled = Camera {
        roll_deg: 90.0,
        ..level
    };
    let [r0, d0, f0] = level.axes();
    let [r1, d1, f1] = rolled.axes();
    // Rolled 90 degrees, the image's right is the level camera's down, and its down the
    // level camera's left; forward stays.
    for k in 0..3 {
        assert!((r1[k] - d0[k]).abs() < 1e-6);
        assert!((d1[k] + r0[k]).abs() < 1e-6);
        assert!((f1[k] - f0[k]).abs() < 1e-6);
    }
    // to_world maps the camera frame's axes onto them.
    let p = rolled.to_world([0.0, 0.0, 2.0]);
    assert!((p[1] - (1.0 - 2.0 * 10f32.to_radians().sin())).abs() < 1e-5);
}

#[test]
fn bad_shapes_are_rejected() {
    let mut s = Scene::new(
        Light::Sun {
            direction: [0.0, 1.0, 0.0],
            intensity: 1.0,
        },
        0.3,
    );
    let m = Material::solid([0.5; 3]);
    assert!(
        s.add(&[(
            Shape::Sphere {
                centre: [0.0; 3],
                radius: 0.0
            },
            m
        )])
        .is_err()
    );
    assert!(
        s.add(&[(
            Shape::Plane {
                normal: [0.0; 3],
                offset: 1.0
            },
            m
        )])
        .is_err()
    );
    assert!(
        s.add(&[(
            Shape::Box {
                centre: [f32::NAN, 0.0, 0.0],
                half: [1.0; 3],
                yaw_deg: 0.0,
                pitch_deg: 0.0,
            },
            m
        )])
        .is_err()
    );
    assert_eq!(s.shape_count(), 0);
}
