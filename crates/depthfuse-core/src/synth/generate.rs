//! Random indoor rooms and outdoor streets built from [`super::scene`] shapes.

use super::scene::{Camera, Light, Material, Pattern, Scene, Shape};
use crate::rng::Rng;

fn r(rng: &mut Rng, lo: f32, hi: f32) -> f32 {
    rng.range(lo as f64, hi as f64) as f32
}

/// A random colour from a few palettes of real-world materials, jittered.
fn colour(rng: &mut Rng) -> [f32; 3] {
    const PALETTE: [[f32; 3]; 12] = [
        [0.85, 0.82, 0.75], // off-white
        [0.6, 0.45, 0.3],   // wood
        [0.35, 0.25, 0.18], // dark wood
        [0.55, 0.6, 0.65],  // grey-blue
        [0.7, 0.3, 0.25],   // red
        [0.3, 0.45, 0.3],   // green
        [0.25, 0.3, 0.5],   // blue
        [0.8, 0.7, 0.4],    // ochre
        [0.4, 0.4, 0.42],   // grey
        [0.15, 0.15, 0.17], // black
        [0.9, 0.9, 0.92],   // white
        [0.6, 0.5, 0.55],   // mauve
    ];
    let c = PALETTE[rng.below(PALETTE.len())];
    let j = r(rng, 0.85, 1.15);
    [
        (c[0] * j).min(1.0),
        (c[1] * j).min(1.0),
        (c[2] * j).min(1.0),
    ]
}

/// A random material; patterns with strong edges are common on purpose, so that colour edges
/// are often not depth edges.
fn material(rng: &mut Rng) -> Material {
    let a = colour(rng);
    let b = colour(rng);
    let pattern = match rng.below(8) {
        0 | 1 => Pattern::Solid,
        2 => Pattern::Noise(r(rng, 0.1, 1.0)),
        3 => Pattern::Wood(r(rng, 0.02, 0.08)),
        4 => Pattern::Tiles(r(rng, 0.2, 0.6)),
        5 => Pattern::Bricks(r(rng, 0.06, 0.12)),
        6 => Pattern::Stripes(r(rng, 0.05, 0.4)),
        _ => Pattern::Checker(r(rng, 0.1, 0.5)),
    };
    Material {
        pattern,
        a,
        b,
        seed: rng.next_u64() as u32,
    }
}

fn boxed(centre: [f32; 3], half: [f32; 3], yaw_deg: f32) -> Shape {
    Shape::Box {
        centre,
        half,
        yaw_deg,
    }
}

/// An indoor room: 3-7 m wide and deep, 2.4-3.2 m high, with boxes, tables, shelves, cylinders
/// and spheres, and a lamp under the ceiling. Returns the scene and the room's size (x, y, z).
pub(super) fn indoor(rng: &mut Rng) -> (Scene, [f32; 3]) {
    let size = [r(rng, 3.0, 7.0), r(rng, 2.4, 3.2), r(rng, 3.0, 7.0)];
    let light = Light::Point {
        position: [
            r(rng, 0.3, 0.7) * size[0],
            size[1] - 0.25,
            r(rng, 0.3, 0.7) * size[2],
        ],
        intensity: r(rng, 1.0, 1.5),
    };
    let mut scene = Scene::new(light, r(rng, 0.25, 0.4));
    scene.depth_range = (0.5, 10.0);
    let floor = Material {
        pattern: [
            Pattern::Wood(0.05),
            Pattern::Tiles(0.4),
            Pattern::Checker(0.3),
            Pattern::Noise(0.3),
        ][rng.below(4)],
        ..material(rng)
    };
    let wall = material(rng);
    let wall2 = if rng.chance(0.5) { wall } else { material(rng) };
    let ceiling = Material::solid([0.9, 0.9, 0.88]);
    let planes = [
        ([0.0, 1.0, 0.0], 0.0, floor),
        ([0.0, 1.0, 0.0], size[1], ceiling),
        ([1.0, 0.0, 0.0], 0.0, wall),
        ([1.0, 0.0, 0.0], size[0], wall2),
        ([0.0, 0.0, 1.0], 0.0, wall2),
        ([0.0, 0.0, 1.0], size[2], wall),
    ];
    for (normal, offset, m) in planes {
        scene
            .add(&[(Shape::Plane { normal, offset }, m)])
            .expect("valid plane");
    }
    let walls = [wall, wall2];
    let count = 4 + rng.below(7);
    for _ in 0..count {
        // A quarter of the objects wear the wall's material: depth edges without colour edges.
        let m = if rng.chance(0.25) {
            walls[rng.below(2)]
        } else {
            material(rng)
        };
        let yaw = if rng.chance(0.5) {
            0.0
        } else {
            r(rng, 0.0, 90.0)
        };
        // Near a wall or free in the room.
        let (x, z) = if rng.chance(0.5) {
            let along = r(rng, 0.6, 0.9);
            match rng.below(4) {
                0 => (0.45, along * size[2]),
                1 => (size[0] - 0.45, along * size[2]),
                2 => (along * size[0], 0.45),
                _ => (along * size[0], size[2] - 0.45),
            }
        } else {
            (r(rng, 0.2, 0.8) * size[0], r(rng, 0.2, 0.8) * size[2])
        };
        let parts: Vec<(Shape, Material)> = match rng.below(5) {
            0 => {
                let half = [r(rng, 0.2, 0.6), r(rng, 0.2, 0.6), r(rng, 0.2, 0.45)];
                vec![(boxed([x, half[1], z], half, yaw), m)]
            }
            1 => {
                // A table: top and four legs.
                let (hx, hz, top) = (r(rng, 0.35, 0.8), r(rng, 0.3, 0.5), r(rng, 0.65, 0.8));
                let (c, s) = (yaw.to_radians().cos(), yaw.to_radians().sin());
                let mut v = vec![(boxed([x, top, z], [hx, 0.025, hz], yaw), m)];
                let leg = if rng.chance(0.5) { m } else { material(rng) };
                for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                    let (lx, lz) = (sx * (hx - 0.05), sz * (hz - 0.05));
                    let (wx, wz) = (x + c * lx + s * lz, z - s * lx + c * lz);
                    v.push((
                        boxed([wx, top / 2.0, wz], [0.025, top / 2.0 - 0.01, 0.025], yaw),
                        leg,
                    ));
                }
                if rng.chance(0.4) {
                    // Something on the table.
                    let rad = r(rng, 0.06, 0.15);
                    v.push((
                        Shape::Sphere {
                            centre: [x, top + 0.025 + rad, z],
                            radius: rad,
                        },
                        material(rng),
                    ));
                }
                v
            }
            2 => {
                // A shelf: two sides and boards, open at the front.
                let (hx, hz, hh) = (r(rng, 0.3, 0.6), 0.17, r(rng, 0.5, 1.0));
                let (c, s) = (yaw.to_radians().cos(), yaw.to_radians().sin());
                let at = |lx: f32, ly: f32| [x + c * lx, ly, z - s * lx];
                let mut v = vec![
                    (boxed(at(-hx, hh), [0.015, hh, hz], yaw), m),
                    (boxed(at(hx, hh), [0.015, hh, hz], yaw), m),
                ];
                let boards = 3 + rng.below(3);
                for i in 0..boards {
                    let y = 0.02 + i as f32 * (2.0 * hh - 0.04) / (boards - 1) as f32;
                    v.push((boxed(at(0.0, y), [hx, 0.015, hz], yaw), m));
                }
                v
            }
            3 => {
                let (rad, hgt) = (r(rng, 0.1, 0.35), r(rng, 0.3, 1.2));
                vec![(
                    Shape::Cylinder {
                        base: [x, 0.0, z],
                        radius: rad,
                        height: hgt,
                    },
                    m,
                )]
            }
            _ => {
                let rad = r(rng, 0.15, 0.4);
                vec![(
                    Shape::Sphere {
                        centre: [x, rad, z],
                        radius: rad,
                    },
                    m,
                )]
            }
        };
        scene.add(&parts).expect("valid shapes");
    }
    (scene, size)
}

/// A camera in the room at 1-1.6 m, at least 0.8 m from the walls and outside every object's
/// bounding box (with a margin), random yaw, pitch -5..15 degrees (mostly down).
pub(super) fn indoor_camera(scene: &Scene, size: [f32; 3], rng: &mut Rng) -> Camera {
    let mut cam = Camera {
        position: [size[0] / 2.0, 1.3, size[2] / 2.0],
        yaw_deg: 0.0,
        pitch_deg: 5.0,
    };
    for _ in 0..64 {
        let p = [
            r(rng, 0.8, size[0] - 0.8),
            r(rng, 1.0, 1.6),
            r(rng, 0.8, size[2] - 0.8),
        ];
        cam = Camera {
            position: p,
            yaw_deg: r(rng, 0.0, 360.0),
            pitch_deg: r(rng, -5.0, 15.0),
        };
        if !scene.near_object(p, 0.4) {
            break;
        }
    }
    cam
}

/// Where the views of one street stand: the camera drives along the right lane.
pub(super) struct Street {
    /// Half width of the road, metres.
    pub road_half: f32,
}

/// An outdoor street along +Z: road with a dashed centre line, raised sidewalks, facades with
/// gaps, parked and driving cars, poles and trees, the sun. Depth beyond 80 m is invalid; the
/// sky has no depth.
pub(super) fn outdoor(rng: &mut Rng) -> (Scene, Street) {
    let elevation = r(rng, 20.0, 65.0).to_radians();
    let azimuth = r(rng, 0.0, 360.0).to_radians();
    let sun = [
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
        elevation.cos() * azimuth.cos(),
    ];
    let mut scene = Scene::new(
        Light::Sun {
            direction: sun,
            intensity: r(rng, 0.9, 1.1),
        },
        r(rng, 0.3, 0.45),
    );
    scene.depth_range = (0.5, 80.0);
    let g = r(rng, 0.25, 0.4);
    scene.sky = [
        [0.8, 0.85, 0.9],
        [r(rng, 0.3, 0.5), r(rng, 0.45, 0.6), r(rng, 0.75, 0.9)],
    ];
    let road_half = r(rng, 3.5, 6.0);
    let walk = r(rng, 2.0, 4.0);
    let asphalt = Material {
        pattern: Pattern::Road,
        a: [g, g, g * 1.05],
        b: [0.9, 0.9, 0.85],
        seed: rng.next_u64() as u32,
    };
    scene
        .add(&[(
            Shape::Plane {
                normal: [0.0, 1.0, 0.0],
                offset: 0.0,
            },
            asphalt,
        )])
        .expect("valid plane");
    let (z0, z1) = (-20.0f32, 160.0f32);
    let paving = Material {
        pattern: Pattern::Tiles(r(rng, 0.3, 0.6)),
        a: colour(rng),
        b: [0.3, 0.3, 0.3],
        seed: rng.next_u64() as u32,
    };
    for side in [-1.0f32, 1.0] {
        let cx = side * (road_half + walk / 2.0);
        scene
            .add(&[(
                boxed(
                    [cx, 0.075, (z0 + z1) / 2.0],
                    [walk / 2.0, 0.075, (z1 - z0) / 2.0],
                    0.0,
                ),
                paving,
            )])
            .expect("valid box");
        // Facades: blocks of varying length, height and setback, sometimes with a gap.
        let mut z = z0;
        while z < 140.0 {
            let len = r(rng, 8.0, 25.0);
            if rng.chance(0.2) {
                z += r(rng, 3.0, 10.0);
                continue;
            }
            let setback = r(rng, 0.0, 3.0);
            let (height, deep) = (r(rng, 5.0, 22.0), r(rng, 8.0, 15.0));
            let x = side * (road_half + walk + setback + deep / 2.0);
            let m = match rng.below(4) {
                0 => Material {
                    pattern: Pattern::Bricks(r(rng, 0.07, 0.12)),
                    ..material(rng)
                },
                1 => Material {
                    pattern: Pattern::Tiles(r(rng, 1.2, 2.5)),
                    ..material(rng)
                },
                _ => material(rng),
            };
            scene
                .add(&[(
                    boxed(
                        [x, height / 2.0, z + len / 2.0],
                        [deep / 2.0, height / 2.0, len / 2.0],
                        0.0,
                    ),
                    m,
                )])
                .expect("valid box");
            z += len;
        }
        // Parked cars along the curb, poles and trees on the sidewalk.
        let mut z = r(rng, -5.0, 10.0);
        while z < 70.0 {
            let yaw = r(rng, -4.0, 4.0);
            car(&mut scene, side * (road_half - 1.1), z, yaw, rng);
            z += r(rng, 6.0, 18.0);
        }
        let mut z = r(rng, 0.0, 15.0);
        while z < 90.0 {
            let x = side * (road_half + r(rng, 0.4, 0.8));
            if rng.chance(0.5) {
                let h = r(rng, 4.0, 8.0);
                let m = Material::solid(colour(rng));
                scene
                    .add(&[(
                        Shape::Cylinder {
                            base: [x, 0.15, z],
                            radius: r(rng, 0.06, 0.15),
                            height: h,
                        },
                        m,
                    )])
                    .expect("valid pole");
            } else {
                let (tr, th, cr) = (r(rng, 0.12, 0.3), r(rng, 2.0, 3.5), r(rng, 1.2, 2.5));
                let bark = Material {
                    pattern: Pattern::Noise(0.05),
                    a: [0.3, 0.22, 0.15],
                    b: [0.2, 0.15, 0.1],
                    seed: rng.next_u64() as u32,
                };
                let leaves = Material {
                    pattern: Pattern::Noise(0.15),
                    a: [0.2, r(rng, 0.35, 0.5), 0.15],
                    b: [0.1, 0.25, 0.08],
                    seed: rng.next_u64() as u32,
                };
                scene
                    .add(&[
                        (
                            Shape::Cylinder {
                                base: [x, 0.15, z],
                                radius: tr,
                                height: th,
                            },
                            bark,
                        ),
                        (
                            Shape::Sphere {
                                centre: [x, 0.15 + th + cr * 0.7, z],
                                radius: cr,
                            },
                            leaves,
                        ),
                    ])
                    .expect("valid tree");
            }
            z += r(rng, 8.0, 25.0);
        }
    }
    // Traffic: oncoming cars in the left lane anywhere, cars ahead in the right lane from 35 m
    // on (the views stand in the right lane between z = 0 and 30 m).
    for _ in 0..rng.below(4) {
        let (x, z, yaw) = (
            -road_half / 2.0 + r(rng, -0.4, 0.4),
            r(rng, 5.0, 75.0),
            180.0 + r(rng, -3.0, 3.0),
        );
        car(&mut scene, x, z, yaw, rng);
    }
    for _ in 0..rng.below(3) {
        let (x, z, yaw) = (
            road_half / 2.0 + r(rng, -0.4, 0.4),
            r(rng, 35.0, 75.0),
            r(rng, -3.0, 3.0),
        );
        car(&mut scene, x, z, yaw, rng);
    }
    (scene, Street { road_half })
}

/// A car as a compound of boxes: body, cabin, two dark wheel blocks; `yaw` 0 points along +Z.
fn car(scene: &mut Scene, x: f32, z: f32, yaw: f32, rng: &mut Rng) {
    let (len, wid) = (r(rng, 3.8, 4.8), r(rng, 1.65, 1.9));
    // One car in six has the road's grey: a depth edge with little colour contrast.
    let paint = if rng.chance(1.0 / 6.0) {
        Material::solid([0.33, 0.33, 0.35])
    } else {
        Material {
            pattern: Pattern::Solid,
            ..material(rng)
        }
    };
    let glass = Material::solid([0.12, 0.14, 0.18]);
    let tyre = Material::solid([0.05, 0.05, 0.05]);
    let (s, c) = yaw.to_radians().sin_cos();
    let at = |lz: f32, y: f32| [x + s * lz, y, z + c * lz];
    let cabin = r(rng, 0.45, 0.6) * len;
    scene
        .add(&[
            (
                boxed(at(0.0, 0.7), [wid / 2.0, 0.35, len / 2.0], yaw),
                paint,
            ),
            (
                boxed(
                    at(-0.1 * len, 1.3),
                    [wid / 2.0 - 0.08, 0.25, cabin / 2.0],
                    yaw,
                ),
                glass,
            ),
            (
                boxed(at(0.33 * len, 0.2), [wid / 2.0 - 0.05, 0.19, 0.3], yaw),
                tyre,
            ),
            (
                boxed(at(-0.33 * len, 0.2), [wid / 2.0 - 0.05, 0.19, 0.3], yaw),
                tyre,
            ),
        ])
        .expect("valid car");
}

/// A view of the street: right lane, 1.65 m high, `view` steps of 8 m along the street, yaw
/// within 8 degrees of the street, pitch within 1.5 degrees.
pub(super) fn outdoor_camera(street: &Street, view: usize, rng: &mut Rng) -> Camera {
    Camera {
        position: [
            street.road_half / 2.0 + r(rng, -0.5, 0.5),
            1.65,
            (view % 4) as f32 * 8.0 + r(rng, 0.0, 4.0),
        ],
        yaw_deg: r(rng, -8.0, 8.0),
        pitch_deg: r(rng, -1.5, 1.5),
    }
}
