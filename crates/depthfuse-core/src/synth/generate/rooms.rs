//! Rooms: walls with doors and openings, furniture placed against them or free, a lamp, and the
//! camera poses that look at them.

use super::furniture::Furniture;
use super::materials::{furniture_material, material};
use super::{Place, Rect, cube, r};
use crate::rng::Rng;
use crate::synth::scene::{Camera, Light, Material, Pattern, Scene, Shape};
use crate::synth::{CameraRange, RoomRange};

/// Wall thickness, metres.
const WALL: f32 = 0.1;

/// A wall along the x axis (at `z`, from `x0` to `x1`) or along z (at `x`), `h` high, with
/// openings `(from, to, top)` along it (a door: top < h; a full-height gap: top >= h).
fn wall(
    scene: &mut Scene,
    along_x: bool,
    at: f32,
    from: f32,
    to: f32,
    h: f32,
    m: Material,
    openings: &[(f32, f32, f32)],
) {
    let seg = |a: f32, b: f32, y0: f32, y1: f32| {
        let (c, half) = ((a + b) / 2.0, (b - a) / 2.0);
        let (yc, yh) = ((y0 + y1) / 2.0, (y1 - y0) / 2.0);
        if along_x {
            cube([c, yc, at], [half, yh, WALL / 2.0], m)
        } else {
            cube([at, yc, c], [WALL / 2.0, yh, half], m)
        }
    };
    // Overlap at the ends closes the corners.
    let mut start = from - WALL / 2.0;
    let mut parts = Vec::new();
    let mut ops = openings.to_vec();
    ops.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (a, b, top) in ops {
        if a > start {
            parts.push(seg(start, a, 0.0, h));
        }
        if top < h {
            parts.push(seg(a, b, top, h));
        }
        start = b;
    }
    let end = to + WALL / 2.0;
    if end > start {
        parts.push(seg(start, end, 0.0, h));
    }
    for p in parts {
        scene.add(&[p]).expect("valid wall");
    }
}

/// What the camera search needs to know about a room.
#[derive(Clone, Debug)]
pub(in crate::synth) struct Indoor {
    /// Free floor areas (the main room first).
    pub rooms: Vec<Rect>,
    /// Ceiling height, metres.
    pub height: f32,
    /// Standing spots kept clear of furniture (0.5 m around), in the main room.
    pub spots: Vec<[f32; 2]>,
    /// Centres of the furniture placed (x, height, z): what a camera looks at half the time.
    pub targets: Vec<[f32; 3]>,
}

/// The colour of a lamp: `t` in [0, 1] runs from warm incandescent (t = 0) through white
/// (0.5) to cool daylight (1); the brightest channel is 1.
pub(in crate::synth) fn lamp_colour(t: f32) -> [f32; 3] {
    const WARM: [f32; 3] = [1.0, 0.8, 0.6];
    const COOL: [f32; 3] = [0.85, 0.93, 1.0];
    let (from, to, u) = if t < 0.5 {
        (WARM, [1.0; 3], 2.0 * t)
    } else {
        ([1.0; 3], COOL, 2.0 * t - 1.0)
    };
    std::array::from_fn(|c| from[c] + (to[c] - from[c]) * u)
}

/// `lighting=varied`: the room's lamp gets a colour, 0-2 more lamps hang under the ceiling of
/// the main room (each its own colour and intensity 0.4-1.2), and the ambient term is redrawn
/// in 0.1-0.45 (the preset's is 0.25-0.4). The geometry is untouched.
pub(in crate::synth) fn vary_lighting(scene: &mut Scene, room: &Indoor, rng: &mut Rng) {
    scene.light_colour = lamp_colour(rng.uniform() as f32);
    let main = room.rooms[0];
    for _ in 0..rng.below(3) {
        let position = [
            main.x0 + r(rng, 0.15, 0.85) * (main.x1 - main.x0),
            room.height - 0.25,
            main.z0 + r(rng, 0.15, 0.85) * (main.z1 - main.z0),
        ];
        let lamp = Light::Point {
            position,
            intensity: r(rng, 0.4, 1.2),
        };
        scene.lamps.push((lamp, lamp_colour(rng.uniform() as f32)));
    }
    scene.ambient = r(rng, 0.1, 0.45);
}

/// An indoor scene: a main room `range.side` on a side (preset 3-7.5 m), 2.4-3.1 m high, shaped
/// as a box, an L (a solid corner), with an alcove, or with an open door into a second room;
/// `range.furniture` pieces of furniture and clutter of real proportions tried (preset 5-24),
/// against the walls or free; a lamp under the ceiling. The preset draws as it always has.
pub(in crate::synth) fn indoor(rng: &mut Rng, range: &RoomRange) -> (Scene, Indoor) {
    let (lo, hi) = range.side;
    let (w, d, h) = (r(rng, lo, hi), r(rng, lo, hi), r(rng, 2.4, 3.1));
    let light = Light::Point {
        position: [r(rng, 0.3, 0.7) * w, h - 0.25, r(rng, 0.3, 0.7) * d],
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
    let wall_m = material(rng);
    let wall2 = if rng.chance(0.5) {
        wall_m
    } else {
        material(rng)
    };
    let ceiling = Material::solid([0.9, 0.9, 0.88]);
    for (offset, m) in [(0.0, floor), (h, ceiling)] {
        scene
            .add(&[(
                Shape::Plane {
                    normal: [0.0, 1.0, 0.0],
                    offset,
                },
                m,
            )])
            .expect("valid plane");
    }
    let main = Rect::new(0.0, 0.0, w, d);
    let mut rooms = vec![main];
    // Floor areas nothing may be placed on (a solid corner, a door leaf's swing).
    let mut blocked: Vec<Rect> = Vec::new();
    let style = rng.below(5);
    // Wall x = 0, possibly with an alcove.
    if style == 2 {
        let (z0, e) = (r(rng, 0.2, 0.5) * d, r(rng, 0.5, 1.2));
        let z1 = (z0 + r(rng, 1.0, 2.0)).min(d - 0.3);
        wall(&mut scene, false, 0.0, 0.0, d, h, wall_m, &[(z0, z1, h)]);
        wall(&mut scene, false, -e, z0, z1, h, wall2, &[]);
        wall(&mut scene, true, z0, -e, 0.0, h, wall_m, &[]);
        wall(&mut scene, true, z1, -e, 0.0, h, wall_m, &[]);
        rooms.push(Rect::new(-e, z0, 0.0, z1));
    } else {
        wall(&mut scene, false, 0.0, 0.0, d, h, wall_m, &[]);
    }
    wall(&mut scene, false, w, 0.0, d, h, wall2, &[]);
    wall(&mut scene, true, 0.0, 0.0, w, h, wall2, &[]);
    // Wall z = d, possibly with a door into a second room.
    if style >= 3 {
        let dw = r(rng, 0.8, 1.4);
        let xd = r(rng, 0.3, (w - dw - 0.3).max(0.31));
        let top = r(rng, 2.0, 2.15).min(h - 0.1);
        let (x2a, x2b) = (xd - r(rng, 0.5, 3.0), xd + dw + r(rng, 0.5, 3.0));
        let d2 = r(rng, 2.5, 5.0);
        wall(
            &mut scene,
            true,
            d,
            x2a.min(0.0),
            x2b.max(w),
            h,
            wall_m,
            &[(xd, xd + dw, top)],
        );
        let other = material(rng);
        wall(&mut scene, false, x2a, d, d + d2, h, other, &[]);
        wall(&mut scene, false, x2b, d, d + d2, h, other, &[]);
        wall(&mut scene, true, d + d2, x2a, x2b, h, other, &[]);
        // The door leaf, open into the second room.
        let phi = r(rng, 50.0, 110.0);
        let (s, c) = phi.to_radians().sin_cos();
        let centre = [xd + c * dw / 2.0, top / 2.0, d + s * dw / 2.0];
        let leaf = Shape::Box {
            centre,
            half: [dw / 2.0 - 0.01, top / 2.0 - 0.01, 0.02],
            yaw_deg: -phi,
            pitch_deg: 0.0,
        };
        scene
            .add(&[(leaf, furniture_material(rng))])
            .expect("valid door");
        blocked.push(Rect::new(xd - dw, d, xd + dw, d + dw));
        rooms.push(Rect::new(x2a, d, x2b, d + d2));
    } else {
        wall(&mut scene, true, d, 0.0, w, h, wall_m, &[]);
    }
    // An L-shaped room: a solid corner block.
    if style == 1 || (style >= 3 && rng.chance(0.3)) {
        let (a, b) = (r(rng, 0.3, 0.5) * w, r(rng, 0.3, 0.5) * d);
        let block = Rect::new(w - a, 0.0, w, b);
        scene
            .add(&[cube(
                [w - a / 2.0, h / 2.0, b / 2.0],
                [a / 2.0, h / 2.0, b / 2.0],
                wall_m,
            )])
            .expect("valid block");
        blocked.push(block);
    }
    // Standing spots for the camera, kept clear.
    let mut spots = Vec::new();
    for _ in 0..20 {
        if spots.len() == 2 {
            break;
        }
        let p = main.sample(0.7, rng);
        let disc = Rect::new(p[0] - 0.7, p[1] - 0.7, p[0] + 0.7, p[1] + 0.7);
        if !blocked.iter().any(|b| b.overlaps(&disc, 0.0)) {
            spots.push(p);
        }
    }
    for s in &spots {
        blocked.push(Rect::new(s[0] - 0.5, s[1] - 0.5, s[0] + 0.5, s[1] + 0.5));
    }
    // Furniture: wall items back to a wall, the rest free; footprints never overlap.
    let mut targets = Vec::new();
    let (fewest, most) = range.furniture;
    let items = fewest + rng.below(most - fewest + 1);
    for _ in 0..items {
        let kind = Furniture::random(rng);
        let item = kind.build(rng);
        let room = if rooms.len() > 1 && rng.chance(0.25) {
            rooms[1 + rng.below(rooms.len() - 1)]
        } else {
            main
        };
        for _ in 0..12 {
            let place = if kind.against_wall() {
                let gap = item.hz + WALL / 2.0 + 0.02;
                match rng.below(4) {
                    0 => Place::new(room.x0 + gap, r(rng, room.z0, room.z1), 90.0),
                    1 => Place::new(room.x1 - gap, r(rng, room.z0, room.z1), -90.0),
                    2 => Place::new(r(rng, room.x0, room.x1), room.z0 + gap, 0.0),
                    _ => Place::new(r(rng, room.x0, room.x1), room.z1 - gap, 180.0),
                }
            } else {
                let p = room.sample(0.3, rng);
                let yaw = if rng.chance(0.5) {
                    90.0 * rng.below(4) as f32
                } else {
                    r(rng, 0.0, 360.0)
                };
                Place::new(p[0], p[1], yaw)
            };
            let fp = place.footprint(item.hx, item.hz);
            if fp.inside(&room, WALL / 2.0) && !blocked.iter().any(|b| b.overlaps(&fp, 0.05)) {
                scene
                    .add(&place.parts(item.parts))
                    .expect("valid furniture");
                blocked.push(fp);
                targets.push([place.x, 0.5, place.z]);
                break;
            }
        }
    }
    (
        scene,
        Indoor {
            rooms,
            height: h,
            spots,
            targets,
        },
    )
}

/// One candidate camera pose in a room: anywhere on the floor of a room (by area; a standing
/// spot every fourth try), at a height in `range` (preset 0.6-1.8 m), looking at a piece of
/// furniture (half the time) or towards another point of the main room, pitch clamped to
/// `range` (preset -10 (up) to 25 (down) degrees), roll within 5 degrees, like a hand-held or
/// robot camera.
pub(in crate::synth) fn indoor_camera(
    room: &Indoor,
    range: &CameraRange,
    attempt: usize,
    rng: &mut Rng,
) -> Camera {
    let p = if attempt % 4 == 3 && !room.spots.is_empty() {
        let s = room.spots[rng.below(room.spots.len())];
        [s[0] + r(rng, -0.2, 0.2), s[1] + r(rng, -0.2, 0.2)]
    } else {
        let total: f32 = room.rooms.iter().map(Rect::area).sum();
        let mut u = r(rng, 0.0, total);
        let mut pick = room.rooms[0];
        for rect in &room.rooms {
            if u < rect.area() {
                pick = *rect;
                break;
            }
            u -= rect.area();
        }
        pick.sample(0.3, rng)
    };
    // At least 0.35 m under the ceiling, even where the range reaches higher.
    let top = range.height.1.min(room.height - 0.35);
    let height = r(rng, range.height.0.min(top), top);
    let target = if !room.targets.is_empty() && rng.chance(0.5) {
        room.targets[rng.below(room.targets.len())]
    } else {
        let t = room.rooms[0].sample(0.3, rng);
        [t[0], height - r(rng, -0.2, 0.6), t[1]]
    };
    let (dx, dz) = (target[0] - p[0], target[2] - p[1]);
    let dist = (dx * dx + dz * dz).sqrt();
    let (yaw, pitch) = if dist > 1.0 {
        (
            dx.atan2(dz).to_degrees() + r(rng, -20.0, 20.0),
            ((height - target[1]) / dist).atan().to_degrees() + r(rng, -8.0, 8.0),
        )
    } else {
        (r(rng, 0.0, 360.0), r(rng, range.pitch.0, range.pitch.1))
    };
    Camera {
        position: [p[0], height, p[1]],
        yaw_deg: yaw,
        pitch_deg: pitch.clamp(range.pitch.0, range.pitch.1),
        roll_deg: r(rng, -5.0, 5.0),
    }
}
