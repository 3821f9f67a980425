//! Streets: the road and its slope, sidewalks, facades, street furniture, parked and moving
//! cars, pedestrians, the sun, and the camera poses along the lane.

use super::materials::{colour, fabric, leaves, material};
use super::{Part, Place, ball, cube, cylinder, r};
use crate::rng::Rng;
use crate::synth::scene::{Camera, Light, Material, Pattern, Scene, Shape};

/// The street's ground: flat up to `z_break`, then rising (or falling) at `grade` (dy/dz).
#[derive(Clone, Copy, Debug)]
pub(in crate::synth) struct Ground {
    pub z_break: f32,
    pub grade: f32,
}

impl Ground {
    /// Height of the road surface at `z`.
    pub fn y(&self, z: f32) -> f32 {
        (z - self.z_break).max(0.0) * self.grade
    }
    /// Pitch of the road at `z`, degrees (positive: rising along +z).
    pub fn pitch_deg(&self, z: f32) -> f32 {
        if z > self.z_break {
            self.grade.atan().to_degrees()
        } else {
            0.0
        }
    }
    /// Boxes whose top surface follows the ground `top` metres above it, over x in [x0, x1]
    /// and z in [z0, z1]: one flat box before the break, one tilted box after it.
    fn strip(&self, x0: f32, x1: f32, top: f32, z0: f32, z1: f32, m: Material) -> Vec<Part> {
        let (xc, hx) = ((x0 + x1) / 2.0, (x1 - x0) / 2.0);
        let t = 0.4;
        let mut v = Vec::new();
        let flat_end = z1.min(self.z_break);
        if flat_end > z0 {
            v.push(cube(
                [xc, top - t / 2.0, (z0 + flat_end) / 2.0],
                [hx, t / 2.0, (flat_end - z0) / 2.0],
                m,
            ));
        }
        let za = z0.max(self.z_break);
        if z1 > za {
            let theta = self.grade.atan();
            let (sp, cp) = theta.sin_cos();
            let len = (z1 - za) / cp;
            let edge_y = top + self.y(za);
            // The box's top-near edge sits on (za, edge_y): centre = edge - y_axis t/2 + z_axis len/2.
            let centre = [
                xc,
                edge_y - cp * t / 2.0 + sp * len / 2.0,
                za + sp * t / 2.0 + cp * len / 2.0,
            ];
            v.push((
                Shape::Box {
                    centre,
                    half: [hx, t / 2.0, len / 2.0],
                    yaw_deg: 0.0,
                    pitch_deg: theta.to_degrees(),
                },
                m,
            ));
        }
        v
    }
}

/// What the camera search needs to know about a street.
#[derive(Clone, Copy, Debug)]
pub(in crate::synth) struct Street {
    /// Half width of the road, metres.
    pub road_half: f32,
    /// The road surface.
    pub ground: Ground,
}

/// Height of a curb, metres.
const CURB: f32 = 0.15;

/// An outdoor street along +Z: a road 7-12 m wide with a dashed centre line that is flat near
/// the cameras and may rise or fall (up to 7%) further on; raised sidewalks (15 cm curbs);
/// facades of varying length, height and setback, some with set-back upper floors, with gaps and
/// fences; parked cars and vans along both curbs and traffic in both lanes; pedestrians; poles,
/// street lamps, signs, bollards and trees; the sun. Depth beyond 80 m is invalid; the sky has
/// no depth.
pub(in crate::synth) fn outdoor(rng: &mut Rng) -> (Scene, Street) {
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
    scene.sky = [
        [0.8, 0.85, 0.9],
        [r(rng, 0.3, 0.5), r(rng, 0.45, 0.6), r(rng, 0.75, 0.9)],
    ];
    let ground = Ground {
        z_break: r(rng, 35.0, 60.0),
        grade: if rng.chance(0.5) {
            0.0
        } else {
            r(rng, -0.05, 0.07)
        },
    };
    let road_half = r(rng, 3.5, 6.0);
    let walk = r(rng, 2.0, 4.0);
    let g = r(rng, 0.25, 0.4);
    let asphalt = Material {
        pattern: Pattern::Road(road_half),
        a: [g, g, g * 1.05],
        b: [0.9, 0.9, 0.85],
        seed: rng.next_u64() as u32,
    };
    let (z0, z1) = (-30.0f32, 170.0f32);
    let add = |scene: &mut Scene, parts: Vec<Part>| {
        for p in parts {
            scene.add(&[p]).expect("valid ground");
        }
    };
    add(
        &mut scene,
        ground.strip(-road_half, road_half, 0.0, z0, z1, asphalt),
    );
    let paving = Material {
        pattern: Pattern::Tiles(r(rng, 0.3, 0.6)),
        a: colour(rng),
        b: [0.3, 0.3, 0.3],
        seed: rng.next_u64() as u32,
    };
    let lot = Material {
        pattern: Pattern::Noise(r(rng, 0.2, 0.6)),
        a: if rng.chance(0.5) {
            [0.3, 0.42, 0.22]
        } else {
            [0.45, 0.43, 0.4]
        },
        b: [0.25, 0.3, 0.2],
        seed: rng.next_u64() as u32,
    };
    let street = Street { road_half, ground };
    for side in [-1.0f32, 1.0] {
        let (a, b) = (road_half, road_half + walk);
        let span = |p: f32, q: f32| (p.min(q), p.max(q));
        let (lo, hi) = span(side * a, side * b);
        add(&mut scene, ground.strip(lo, hi, CURB, z0, z1, paving));
        let (lo, hi) = span(side * b, side * (b + 80.0));
        add(&mut scene, ground.strip(lo, hi, CURB - 0.02, z0, z1, lot));
        facades(&mut scene, &street, side, b, rng);
        // Parked cars and vans along the curb.
        let mut z = r(rng, -5.0, 8.0);
        while z < 75.0 {
            if rng.chance(0.8) {
                car(
                    &mut scene,
                    &ground,
                    side * (road_half - 1.1),
                    z,
                    r(rng, -4.0, 4.0),
                    rng,
                );
            }
            z += r(rng, 5.5, 14.0);
        }
        street_furniture(&mut scene, &street, side, walk, rng);
        // Pedestrians on the sidewalk.
        for _ in 0..rng.below(6) {
            let z = r(rng, 3.0, 60.0);
            let x = side * (road_half + r(rng, 0.6, walk - 0.4));
            pedestrian(&mut scene, x, ground.y(z) + CURB, z, rng);
        }
    }
    // Traffic: oncoming cars in the left lane, cars ahead in the right lane (the camera search
    // moves the camera out of any that end up on it), now and then someone crossing.
    for _ in 0..rng.below(5) {
        let (x, z) = (-road_half / 2.0 + r(rng, -0.4, 0.4), r(rng, 4.0, 75.0));
        car(&mut scene, &ground, x, z, 180.0 + r(rng, -3.0, 3.0), rng);
    }
    for _ in 0..rng.below(4) {
        let (x, z) = (road_half / 2.0 + r(rng, -0.4, 0.4), r(rng, 12.0, 75.0));
        car(&mut scene, &ground, x, z, r(rng, -3.0, 3.0), rng);
    }
    if rng.chance(0.3) {
        let z = r(rng, 12.0, 45.0);
        pedestrian(
            &mut scene,
            r(rng, -road_half, road_half),
            ground.y(z),
            z,
            rng,
        );
    }
    (scene, street)
}

/// Facades on one side from `front` metres off the street's axis: blocks of 8-25 m with
/// setbacks, some with a set-back upper part, gaps with or without a fence.
fn facades(scene: &mut Scene, street: &Street, side: f32, front: f32, rng: &mut Rng) {
    let ground = street.ground;
    let mut z = -25.0;
    while z < 150.0 {
        let len = r(rng, 8.0, 25.0);
        if rng.chance(0.2) {
            let gap = r(rng, 3.0, 12.0);
            if rng.chance(0.5) {
                let h = r(rng, 0.8, 2.0);
                let base = ground.y(z).min(ground.y(z + gap)) - 0.3;
                let top = ground.y(z + gap / 2.0) + CURB + h;
                let x = side * (front + r(rng, 0.2, 2.0));
                scene
                    .add(&[cube(
                        [x, (base + top) / 2.0, z + gap / 2.0],
                        [0.05, (top - base) / 2.0, gap / 2.0],
                        material(rng),
                    )])
                    .expect("valid fence");
            }
            z += gap;
            continue;
        }
        let setback = if rng.chance(0.6) {
            r(rng, 0.0, 1.0)
        } else {
            r(rng, 1.0, 6.0)
        };
        let (height, deep) = (r(rng, 4.0, 24.0), r(rng, 8.0, 15.0));
        let base = ground.y(z).min(ground.y(z + len)) - 0.3;
        let top = ground.y(z + len / 2.0) + CURB + height;
        let x = side * (front + setback + deep / 2.0);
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
        let mut parts = vec![cube(
            [x, (base + top) / 2.0, z + len / 2.0],
            [deep / 2.0, (top - base) / 2.0, len / 2.0],
            m,
        )];
        if height > 8.0 && rng.chance(0.35) {
            // A set-back upper part.
            let (back, up) = (r(rng, 1.5, 4.0), r(rng, 3.0, 10.0));
            parts.push(cube(
                [x + side * back / 2.0, top + up / 2.0, z + len / 2.0],
                [deep / 2.0 - back / 2.0, up / 2.0, len / 2.0 - 0.5],
                if rng.chance(0.5) { m } else { material(rng) },
            ));
        }
        scene.add(&parts).expect("valid building");
        z += len;
    }
}

/// Poles, street lamps, signs, bollards and trees along the curb of one side.
fn street_furniture(scene: &mut Scene, street: &Street, side: f32, walk: f32, rng: &mut Rng) {
    let ground = street.ground;
    let mut z = r(rng, -5.0, 10.0);
    while z < 90.0 {
        let x = side * (street.road_half + r(rng, 0.4, 0.8));
        let y = ground.y(z) + CURB;
        let grey = Material::solid([r(rng, 0.3, 0.6); 3]);
        let parts: Vec<Part> = match rng.below(5) {
            0 => vec![cylinder(
                [x, y, z],
                r(rng, 0.06, 0.15),
                r(rng, 4.0, 8.0),
                grey,
            )],
            1 => {
                // A street lamp with an arm over the road.
                let h = r(rng, 6.0, 9.0);
                let arm = r(rng, 1.0, 2.0);
                vec![
                    cylinder([x, y, z], 0.1, h, grey),
                    cube(
                        [x - side * arm / 2.0, y + h - 0.05, z],
                        [arm / 2.0, 0.05, 0.06],
                        grey,
                    ),
                    cube([x - side * arm, y + h - 0.12, z], [0.25, 0.07, 0.12], grey),
                ]
            }
            2 => {
                // A sign: post and plate facing the traffic.
                let h = r(rng, 2.2, 2.8);
                let plate = Material::solid(
                    [[0.8, 0.15, 0.1], [0.1, 0.3, 0.7], [0.9, 0.8, 0.1]][rng.below(3)],
                );
                vec![
                    cylinder([x, y, z], 0.04, h, grey),
                    cube([x, y + h + 0.25, z - 0.05], [0.3, 0.3, 0.02], plate),
                ]
            }
            3 => {
                let n = 2 + rng.below(4);
                (0..n)
                    .map(|i| cylinder([x, y, z + 1.5 * i as f32], 0.08, r(rng, 0.7, 1.0), grey))
                    .collect()
            }
            _ => {
                let (tr, th, cr) = (r(rng, 0.12, 0.3), r(rng, 2.0, 3.5), r(rng, 1.2, 2.5));
                let x = side * (street.road_half + r(rng, 0.8, walk.max(1.0)));
                let bark = Material {
                    pattern: Pattern::Noise(0.05),
                    a: [0.3, 0.22, 0.15],
                    b: [0.2, 0.15, 0.1],
                    seed: rng.next_u64() as u32,
                };
                vec![
                    cylinder([x, y, z], tr, th, bark),
                    ball([x, y + th + cr * 0.7, z], cr, leaves(rng)),
                ]
            }
        };
        scene.add(&parts).expect("valid street furniture");
        z += r(rng, 6.0, 20.0);
    }
}

/// A person standing at (x, z) on a surface at height `y`: legs, torso, arms, head.
fn pedestrian(scene: &mut Scene, x: f32, y: f32, z: f32, rng: &mut Rng) {
    let s = r(rng, 0.85, 1.08);
    let (shirt, trousers) = (fabric(rng), Material::solid(colour(rng)));
    let skin = Material::solid([r(rng, 0.35, 0.85), r(rng, 0.25, 0.65), r(rng, 0.2, 0.5)]);
    let p = Place {
        y,
        ..Place::new(x, z, r(rng, 0.0, 360.0))
    };
    let parts = vec![
        cylinder([-0.1 * s, 0.0, 0.0], 0.075 * s, 0.85 * s, trousers),
        cylinder([0.1 * s, 0.0, 0.0], 0.075 * s, 0.85 * s, trousers),
        cube([0.0, 1.15 * s, 0.0], [0.2 * s, 0.3 * s, 0.12 * s], shirt),
        cube(
            [-0.26 * s, 1.1 * s, 0.0],
            [0.05 * s, 0.3 * s, 0.05 * s],
            shirt,
        ),
        cube(
            [0.26 * s, 1.1 * s, 0.0],
            [0.05 * s, 0.3 * s, 0.05 * s],
            shirt,
        ),
        ball([0.0, 1.6 * s, 0.0], 0.11 * s, skin),
    ];
    scene.add(&p.parts(parts)).expect("valid pedestrian");
}

/// A car or van as a compound of boxes on the road at (x, z): body, cabin, two dark wheel
/// blocks; `yaw` 0 points along +Z; it follows the road's slope.
fn car(scene: &mut Scene, ground: &Ground, x: f32, z: f32, yaw: f32, rng: &mut Rng) {
    let van = rng.chance(0.15);
    let (len, wid) = if van {
        (r(rng, 4.8, 5.8), r(rng, 1.9, 2.1))
    } else {
        (r(rng, 3.8, 4.8), r(rng, 1.65, 1.9))
    };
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
    let pitch = ground.pitch_deg(z) * yaw.to_radians().cos();
    let (sp, cp) = pitch.to_radians().sin_cos();
    let (sy, cy) = yaw.to_radians().sin_cos();
    let base_y = ground.y(z);
    // Car frame (pitch, then yaw) to the world: local (0, ly, lz).
    let at = |ly: f32, lz: f32| {
        let (y, zz) = (ly * cp + lz * sp, -ly * sp + lz * cp);
        [x + sy * zz, base_y + y, z + cy * zz]
    };
    let tilted = |centre: [f32; 3], half: [f32; 3], m: Material| {
        (
            Shape::Box {
                centre,
                half,
                yaw_deg: yaw,
                pitch_deg: pitch,
            },
            m,
        )
    };
    let mut parts = Vec::new();
    if van {
        parts.push(tilted(at(1.1, 0.0), [wid / 2.0, 0.85, len / 2.0], paint));
        parts.push(tilted(
            at(1.45, 0.5 * len - 0.02),
            [wid / 2.0 - 0.1, 0.3, 0.03],
            glass,
        ));
    } else {
        let cabin = r(rng, 0.45, 0.6) * len;
        parts.push(tilted(at(0.7, 0.0), [wid / 2.0, 0.35, len / 2.0], paint));
        parts.push(tilted(
            at(1.3, -0.1 * len),
            [wid / 2.0 - 0.08, 0.25, cabin / 2.0],
            glass,
        ));
    }
    for lz in [0.33 * len, -0.33 * len] {
        parts.push(tilted(at(0.2, lz), [wid / 2.0 - 0.05, 0.19, 0.3], tyre));
    }
    scene.add(&parts).expect("valid car");
}

/// One candidate camera pose on a street: in the right lane at view `view`'s stretch (8 m steps;
/// later tries anywhere from -10 to 40 m), 1.55-1.75 m above the road, yaw within 8 degrees of
/// the street, pitch within 3 degrees of the road's, roll within 1.5 degrees.
pub(in crate::synth) fn outdoor_camera(
    street: &Street,
    view: usize,
    attempt: usize,
    rng: &mut Rng,
) -> Camera {
    let z = if attempt < 8 {
        (view % 4) as f32 * 8.0 + r(rng, 0.0, 4.0)
    } else {
        r(rng, -10.0, 40.0)
    };
    Camera {
        position: [
            street.road_half / 2.0 + r(rng, -0.5, 0.5),
            street.ground.y(z) + r(rng, 1.55, 1.75),
            z,
        ],
        yaw_deg: r(rng, -8.0, 8.0),
        pitch_deg: -street.ground.pitch_deg(z) + r(rng, -3.0, 3.0),
        roll_deg: r(rng, -1.5, 1.5),
    }
}
