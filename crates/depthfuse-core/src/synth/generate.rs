//! Random indoor rooms and outdoor streets built from [`super::scene`] shapes, and the camera
//! poses that look at them. Furniture and street objects have real proportions (metres); the
//! camera search that enforces free space lives in `mod.rs`.

use super::CameraRange;
use super::scene::{Camera, Light, Material, Pattern, Scene, Shape};
use crate::rng::Rng;

type Part = (Shape, Material);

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

/// Wood: rings in light and dark brown.
fn wood(rng: &mut Rng) -> Material {
    let base = [
        [0.62, 0.45, 0.28],
        [0.45, 0.3, 0.18],
        [0.75, 0.6, 0.42],
        [0.3, 0.2, 0.13],
    ][rng.below(4)];
    let j = r(rng, 0.85, 1.1);
    Material {
        pattern: Pattern::Wood(r(rng, 0.02, 0.07)),
        a: base.map(|v| (v * j).min(1.0)),
        b: base.map(|v| v * 0.7 * j),
        seed: rng.next_u64() as u32,
    }
}

/// Fabric: a plain colour with fine noise.
fn fabric(rng: &mut Rng) -> Material {
    let a = colour(rng);
    Material {
        pattern: Pattern::Noise(r(rng, 0.02, 0.08)),
        a,
        b: a.map(|v| v * 0.75),
        seed: rng.next_u64() as u32,
    }
}

/// Furniture: wood, a painted colour or a random pattern.
fn furniture_material(rng: &mut Rng) -> Material {
    match rng.below(3) {
        0 => wood(rng),
        1 => Material::solid(colour(rng)),
        _ => material(rng),
    }
}

fn cube(centre: [f32; 3], half: [f32; 3], m: Material) -> Part {
    (
        Shape::Box {
            centre,
            half,
            yaw_deg: 0.0,
            pitch_deg: 0.0,
        },
        m,
    )
}

fn cylinder(base: [f32; 3], radius: f32, height: f32, m: Material) -> Part {
    (
        Shape::Cylinder {
            base,
            radius,
            height,
        },
        m,
    )
}

fn ball(centre: [f32; 3], radius: f32, m: Material) -> Part {
    (Shape::Sphere { centre, radius }, m)
}

/// An axis-aligned rectangle of the floor plan, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Rect {
    pub x0: f32,
    pub z0: f32,
    pub x1: f32,
    pub z1: f32,
}

impl Rect {
    fn new(x0: f32, z0: f32, x1: f32, z1: f32) -> Self {
        Rect { x0, z0, x1, z1 }
    }
    fn overlaps(&self, o: &Rect, margin: f32) -> bool {
        self.x0 < o.x1 + margin
            && o.x0 < self.x1 + margin
            && self.z0 < o.z1 + margin
            && o.z0 < self.z1 + margin
    }
    fn inside(&self, o: &Rect, margin: f32) -> bool {
        self.x0 >= o.x0 + margin
            && self.x1 <= o.x1 - margin
            && self.z0 >= o.z0 + margin
            && self.z1 <= o.z1 - margin
    }
    fn area(&self) -> f32 {
        (self.x1 - self.x0) * (self.z1 - self.z0)
    }
    /// A uniform random point at least `margin` inside (the centre if too small).
    fn sample(&self, margin: f32, rng: &mut Rng) -> [f32; 2] {
        let pick = |lo: f32, hi: f32, rng: &mut Rng| {
            if hi - lo > 2.0 * margin {
                r(rng, lo + margin, hi - margin)
            } else {
                (lo + hi) / 2.0
            }
        };
        [pick(self.x0, self.x1, rng), pick(self.z0, self.z1, rng)]
    }
}

/// A local frame on the floor: furniture is built around the origin, front towards +z, and
/// placed here (turned by `yaw` about the vertical, moved to (x, z), raised by `y`).
#[derive(Clone, Copy, Debug)]
struct Place {
    x: f32,
    y: f32,
    z: f32,
    yaw: f32,
    c: f32,
    s: f32,
}

impl Place {
    fn new(x: f32, z: f32, yaw: f32) -> Self {
        let (s, c) = yaw.to_radians().sin_cos();
        Place {
            x,
            y: 0.0,
            z,
            yaw,
            c,
            s,
        }
    }

    /// World point of a local point (the same turn as a box's yaw).
    fn at(&self, l: [f32; 3]) -> [f32; 3] {
        [
            self.x + self.c * l[0] + self.s * l[2],
            self.y + l[1],
            self.z - self.s * l[0] + self.c * l[2],
        ]
    }

    fn shape(&self, shape: Shape) -> Shape {
        match shape {
            Shape::Box {
                centre,
                half,
                yaw_deg,
                pitch_deg,
            } => Shape::Box {
                centre: self.at(centre),
                half,
                yaw_deg: yaw_deg + self.yaw,
                pitch_deg,
            },
            Shape::Sphere { centre, radius } => Shape::Sphere {
                centre: self.at(centre),
                radius,
            },
            Shape::Cylinder {
                base,
                radius,
                height,
            } => Shape::Cylinder {
                base: self.at(base),
                radius,
                height,
            },
            plane @ Shape::Plane { .. } => plane,
        }
    }

    fn parts(&self, parts: Vec<Part>) -> Vec<Part> {
        parts.into_iter().map(|(s, m)| (self.shape(s), m)).collect()
    }

    /// The floor-plan bounding rectangle of the local rectangle |x| <= hx, |z| <= hz.
    fn footprint(&self, hx: f32, hz: f32) -> Rect {
        let ex = self.c.abs() * hx + self.s.abs() * hz;
        let ez = self.s.abs() * hx + self.c.abs() * hz;
        Rect::new(self.x - ex, self.z - ez, self.x + ex, self.z + ez)
    }
}

/// A piece of furniture built around the origin: half extents on the floor and its parts.
struct Item {
    hx: f32,
    hz: f32,
    parts: Vec<Part>,
}

/// Small things on a surface at height `top` within |x| <= hx, |z| <= hz: cups, books, bowls,
/// vases, plants, a laptop.
fn tabletop(rng: &mut Rng, hx: f32, hz: f32, top: f32, count: usize) -> Vec<Part> {
    let mut v = Vec::new();
    for _ in 0..count {
        let (x, z) = (r(rng, -hx + 0.1, hx - 0.1), r(rng, -hz + 0.08, hz - 0.08));
        match rng.below(6) {
            0 => {
                let rad = r(rng, 0.035, 0.05);
                v.push(cylinder(
                    [x, top, z],
                    rad,
                    r(rng, 0.08, 0.12),
                    material(rng),
                ));
            }
            1 => {
                // A stack of books.
                let mut y = top;
                for _ in 0..1 + rng.below(4) {
                    let t = r(rng, 0.02, 0.05);
                    v.push(cube(
                        [x, y + t / 2.0, z],
                        [r(rng, 0.08, 0.14), t / 2.0, r(rng, 0.1, 0.16)],
                        Material::solid(colour(rng)),
                    ));
                    y += t;
                }
            }
            2 => {
                let rad = r(rng, 0.05, 0.12);
                v.push(ball([x, top + rad, z], rad, material(rng)));
            }
            3 => {
                v.push(cylinder(
                    [x, top, z],
                    r(rng, 0.04, 0.08),
                    r(rng, 0.15, 0.35),
                    material(rng),
                ));
            }
            4 => {
                // A plant: pot and foliage.
                let pot = r(rng, 0.05, 0.09);
                v.push(cylinder([x, top, z], pot, pot * 1.6, material(rng)));
                v.push(ball(
                    [x, top + pot * 1.6 + pot * 1.2, z],
                    pot * 1.5,
                    leaves(rng),
                ));
            }
            _ => {
                // A laptop: base and an upright screen.
                let black = Material::solid([0.12, 0.12, 0.14]);
                v.push(cube([x, top + 0.01, z], [0.17, 0.01, 0.12], black));
                v.push(cube([x, top + 0.13, z - 0.12], [0.17, 0.11, 0.008], black));
            }
        }
    }
    v
}

fn leaves(rng: &mut Rng) -> Material {
    Material {
        pattern: Pattern::Noise(0.04),
        a: [0.2, r(rng, 0.35, 0.5), 0.15],
        b: [0.1, 0.25, 0.08],
        seed: rng.next_u64() as u32,
    }
}

/// A table: top and four legs, things on top.
fn table(rng: &mut Rng, hx: f32, hz: f32, top: f32, things: usize) -> Vec<Part> {
    let m = furniture_material(rng);
    let leg = if rng.chance(0.6) {
        m
    } else {
        furniture_material(rng)
    };
    let mut v = vec![cube([0.0, top - 0.015, 0.0], [hx, 0.015, hz], m)];
    for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
        let (lx, lz) = (sx * (hx - 0.05), sz * (hz - 0.05));
        v.push(cube(
            [lx, (top - 0.03) / 2.0, lz],
            [0.025, (top - 0.03) / 2.0, 0.025],
            leg,
        ));
    }
    v.extend(tabletop(rng, hx, hz, top, things));
    v
}

/// A chair facing +z: seat, four legs, backrest.
fn chair(rng: &mut Rng, m: Material) -> Vec<Part> {
    let (s, seat) = (r(rng, 0.21, 0.25), r(rng, 0.43, 0.47));
    let mut v = vec![cube([0.0, seat - 0.02, 0.0], [s, 0.02, s], m)];
    for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
        v.push(cube(
            [sx * (s - 0.025), (seat - 0.04) / 2.0, sz * (s - 0.025)],
            [0.018, (seat - 0.04) / 2.0, 0.018],
            m,
        ));
    }
    let back = r(rng, 0.35, 0.5);
    v.push(cube(
        [0.0, seat + back / 2.0, -s + 0.015],
        [s, back / 2.0, 0.015],
        m,
    ));
    v
}

/// What to put in a room. Wall items stand with their back (-z) against a wall.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Furniture {
    Bookshelf,
    Bed,
    Sofa,
    Cabinet,
    Desk,
    TvUnit,
    DiningSet,
    Chair,
    CoffeeTable,
    Clutter,
}

impl Furniture {
    fn random(rng: &mut Rng) -> Self {
        use Furniture::*;
        const WEIGHTED: [Furniture; 20] = [
            Bookshelf,
            Bookshelf,
            Bookshelf,
            Bed,
            Sofa,
            Sofa,
            Cabinet,
            Cabinet,
            Cabinet,
            Desk,
            Desk,
            TvUnit,
            DiningSet,
            DiningSet,
            Chair,
            Chair,
            CoffeeTable,
            Clutter,
            Clutter,
            Clutter,
        ];
        WEIGHTED[rng.below(WEIGHTED.len())]
    }

    fn against_wall(self) -> bool {
        use Furniture::*;
        matches!(self, Bookshelf | Bed | Sofa | Cabinet | Desk | TvUnit)
    }

    fn build(self, rng: &mut Rng) -> Item {
        match self {
            Furniture::Bookshelf => {
                let (hx, hz, hh) = (r(rng, 0.3, 0.6), r(rng, 0.14, 0.2), r(rng, 0.5, 1.05));
                let m = furniture_material(rng);
                let t = 0.018;
                let mut v = vec![
                    cube([-hx + t, hh, 0.0], [t, hh, hz], m),
                    cube([hx - t, hh, 0.0], [t, hh, hz], m),
                    cube([0.0, hh, -hz + 0.005], [hx, hh, 0.005], m),
                ];
                let boards = 2 + rng.below(4);
                let gap = 2.0 * hh / boards as f32;
                for i in 0..=boards {
                    let y = (i as f32 * gap).clamp(t, 2.0 * hh - t);
                    v.push(cube([0.0, y, 0.0], [hx - t, t, hz], m));
                    if i == boards {
                        break;
                    }
                    // Books on the board, in runs with gaps; some boards hold a box or nothing.
                    if rng.chance(0.15) {
                        continue;
                    }
                    let mut x = -hx + 2.0 * t + r(rng, 0.0, 0.1);
                    for _ in 0..8 {
                        let w = r(rng, 0.03, 0.09);
                        let h = r(rng, 0.5, 0.9) * (gap - 2.0 * t);
                        if x + w > hx - 2.0 * t {
                            break;
                        }
                        let d = r(rng, 0.6, 0.95) * hz;
                        v.push(cube(
                            [x + w / 2.0, y + t + h / 2.0, -hz + d],
                            [w / 2.0, h / 2.0, d],
                            Material::solid(colour(rng)),
                        ));
                        x += w + if rng.chance(0.2) {
                            r(rng, 0.05, 0.2)
                        } else {
                            0.0
                        };
                    }
                }
                Item { hx, hz, parts: v }
            }
            Furniture::Bed => {
                let (hx, hz) = (r(rng, 0.45, 0.9), r(rng, 0.95, 1.05));
                let frame = furniture_material(rng);
                let base = r(rng, 0.25, 0.35);
                let mut v = vec![
                    cube([0.0, base / 2.0, 0.0], [hx, base / 2.0, hz], frame),
                    cube(
                        [0.0, base + 0.1, 0.02],
                        [hx - 0.03, 0.1, hz - 0.05],
                        Material::solid([0.9, 0.9, 0.88]),
                    ),
                    // A blanket over the lower two thirds.
                    cube(
                        [0.0, base + 0.21, 0.3 * hz],
                        [hx - 0.01, 0.02, 0.68 * hz],
                        fabric(rng),
                    ),
                ];
                let head = r(rng, 0.9, 1.2);
                v.push(cube(
                    [0.0, head / 2.0, -hz + 0.03],
                    [hx, head / 2.0, 0.03],
                    frame,
                ));
                let pillows = if hx > 0.6 { 2 } else { 1 };
                for i in 0..pillows {
                    let x = if pillows == 1 {
                        0.0
                    } else {
                        (i as f32 - 0.5) * hx
                    };
                    v.push(cube(
                        [x, base + 0.26, -hz + 0.25],
                        [0.3 * hx.min(0.7) / 0.7 * 0.9, 0.06, 0.16],
                        fabric(rng),
                    ));
                }
                Item { hx, hz, parts: v }
            }
            Furniture::Sofa => {
                let (hx, hz) = (r(rng, 0.7, 1.2), r(rng, 0.4, 0.48));
                let m = fabric(rng);
                let seat = r(rng, 0.4, 0.45);
                let mut v = vec![
                    cube([0.0, seat / 2.0, 0.05], [hx, seat / 2.0, hz - 0.05], m),
                    cube([0.0, 0.43, -hz + 0.1], [hx, 0.43, 0.1], m),
                    cube([-hx + 0.1, 0.31, 0.0], [0.1, 0.31, hz], m),
                    cube([hx - 0.1, 0.31, 0.0], [0.1, 0.31, hz], m),
                ];
                let cushions = 2 + rng.below(2);
                let cw = (2.0 * hx - 0.4) / cushions as f32;
                let cm = if rng.chance(0.5) { m } else { fabric(rng) };
                for i in 0..cushions {
                    let x = -hx + 0.2 + cw * (i as f32 + 0.5);
                    v.push(cube(
                        [x, seat + 0.06, 0.08],
                        [cw / 2.0 - 0.01, 0.06, hz - 0.2],
                        cm,
                    ));
                }
                Item { hx, hz, parts: v }
            }
            Furniture::Cabinet => {
                let (hx, hz, h) = (r(rng, 0.2, 0.6), r(rng, 0.18, 0.3), r(rng, 0.7, 2.0));
                let m = furniture_material(rng);
                let handle = Material::solid([0.7, 0.7, 0.72]);
                let mut v = vec![cube([0.0, h / 2.0, 0.0], [hx, h / 2.0, hz], m)];
                let doors = if hx > 0.35 { 2 } else { 1 };
                for i in 0..doors {
                    let x = if doors == 1 {
                        hx * 0.7
                    } else {
                        (i as f32 - 0.5) * 0.2
                    };
                    v.push(cube([x, h * 0.55, hz + 0.01], [0.01, 0.06, 0.01], handle));
                }
                if h < 1.1 {
                    let n = rng.below(3);
                    v.extend(tabletop(rng, hx, hz, h, n));
                }
                Item { hx, hz, parts: v }
            }
            Furniture::Desk => {
                let (hx, hz) = (r(rng, 0.5, 0.8), r(rng, 0.3, 0.4));
                let top = r(rng, 0.72, 0.76);
                let n = rng.below(3);
                let mut v = table(rng, hx, hz, top, n);
                let black = Material::solid([0.1, 0.1, 0.12]);
                // Monitor on a stand, keyboard in front of it.
                let (mw, mh) = (r(rng, 0.22, 0.35), r(rng, 0.15, 0.22));
                v.push(cylinder([0.0, top, -hz + 0.12], 0.02, 0.12, black));
                v.push(cube(
                    [0.0, top + 0.12 + mh, -hz + 0.12],
                    [mw, mh, 0.015],
                    black,
                ));
                v.push(cube(
                    [0.0, top + 0.01, 0.05],
                    [0.2, 0.01, 0.07],
                    Material::solid([0.2, 0.2, 0.22]),
                ));
                // A desk chair pulled up in front; the group is centred on its footprint.
                let cm = furniture_material(rng);
                let pulled = r(rng, 0.25, 0.55);
                let p = Place::new(r(rng, -0.2, 0.2), hz + pulled, 180.0 + r(rng, -25.0, 25.0));
                v.extend(p.parts(chair(rng, cm)));
                let shift = (pulled + 0.27) / 2.0;
                Item {
                    hx,
                    hz: hz + shift,
                    parts: Place::new(0.0, -shift, 0.0).parts(v),
                }
            }
            Furniture::TvUnit => {
                let (hx, hz, h) = (r(rng, 0.5, 0.9), r(rng, 0.18, 0.25), r(rng, 0.4, 0.55));
                let m = furniture_material(rng);
                let (tw, th) = (r(rng, 0.4, 0.7), r(rng, 0.25, 0.4));
                let black = Material::solid([0.05, 0.05, 0.06]);
                Item {
                    hx,
                    hz,
                    parts: vec![
                        cube([0.0, h / 2.0, 0.0], [hx, h / 2.0, hz], m),
                        cube([0.0, h + 0.05, -0.05], [0.12, 0.05, 0.06], black),
                        cube([0.0, h + 0.1 + th, -0.05], [tw, th, 0.025], black),
                    ],
                }
            }
            Furniture::DiningSet => {
                let (hx, hz) = (r(rng, 0.4, 0.9), r(rng, 0.35, 0.5));
                let (top, n) = (r(rng, 0.72, 0.78), rng.below(5));
                let mut v = table(rng, hx, hz, top, n);
                let cm = furniture_material(rng);
                let per_side = if hx > 0.6 { 2 } else { 1 };
                for side in [-1.0f32, 1.0] {
                    for i in 0..per_side {
                        if rng.chance(0.25) {
                            continue;
                        }
                        let x = if per_side == 1 {
                            0.0
                        } else {
                            (i as f32 - 0.5) * hx
                        };
                        let out = r(rng, 0.15, 0.45);
                        let yaw = if side > 0.0 { 180.0 } else { 0.0 } + r(rng, -20.0, 20.0);
                        let p = Place::new(x, side * (hz + out), yaw);
                        v.extend(p.parts(chair(rng, cm)));
                    }
                }
                Item {
                    hx: hx + 0.1,
                    hz: hz + 0.75,
                    parts: v,
                }
            }
            Furniture::Chair => {
                let m = furniture_material(rng);
                Item {
                    hx: 0.27,
                    hz: 0.27,
                    parts: chair(rng, m),
                }
            }
            Furniture::CoffeeTable => {
                let (hx, hz) = (r(rng, 0.35, 0.6), r(rng, 0.25, 0.4));
                let top = r(rng, 0.38, 0.48);
                Item {
                    hx,
                    hz,
                    parts: {
                        let n = rng.below(4);
                        table(rng, hx, hz, top, n)
                    },
                }
            }
            Furniture::Clutter => clutter(rng),
        }
    }
}

/// Loose things on the floor: stacked boxes, bins, balls, floor lamps, plants, stools.
fn clutter(rng: &mut Rng) -> Item {
    match rng.below(6) {
        0 => {
            let (mut y, mut v) = (0.0, Vec::new());
            let (hx, hz) = (r(rng, 0.15, 0.35), r(rng, 0.15, 0.3));
            for k in 0..1 + rng.below(3) {
                let s = 1.0 - 0.15 * k as f32;
                let h = r(rng, 0.12, 0.3);
                let m = if rng.chance(0.5) {
                    Material::solid([0.6, 0.48, 0.32])
                } else {
                    material(rng)
                };
                v.push(cube(
                    [r(rng, -0.03, 0.03), y + h, 0.0],
                    [hx * s, h, hz * s],
                    m,
                ));
                y += 2.0 * h;
            }
            Item { hx, hz, parts: v }
        }
        1 => {
            let rad = r(rng, 0.12, 0.3);
            Item {
                hx: rad,
                hz: rad,
                parts: vec![cylinder([0.0; 3], rad, r(rng, 0.3, 0.9), material(rng))],
            }
        }
        2 => {
            let rad = r(rng, 0.1, 0.35);
            Item {
                hx: rad,
                hz: rad,
                parts: vec![ball([0.0, rad, 0.0], rad, material(rng))],
            }
        }
        3 => {
            // A floor lamp: base, pole, shade.
            let h = r(rng, 1.4, 1.75);
            let m = Material::solid(colour(rng));
            Item {
                hx: 0.2,
                hz: 0.2,
                parts: vec![
                    cylinder([0.0; 3], 0.14, 0.03, m),
                    cylinder([0.0, 0.03, 0.0], 0.015, h, m),
                    cylinder([0.0, h, 0.0], r(rng, 0.14, 0.22), 0.25, fabric(rng)),
                ],
            }
        }
        4 => {
            let pot = r(rng, 0.12, 0.2);
            let crown = r(rng, 0.25, 0.45);
            let ph = pot * 2.0;
            Item {
                hx: crown,
                hz: crown,
                parts: vec![
                    cylinder([0.0; 3], pot, ph, material(rng)),
                    ball([0.0, ph + crown * 0.9, 0.0], crown, leaves(rng)),
                ],
            }
        }
        _ => {
            let rad = r(rng, 0.15, 0.25);
            Item {
                hx: rad,
                hz: rad,
                parts: vec![cylinder(
                    [0.0; 3],
                    rad,
                    r(rng, 0.4, 0.7),
                    furniture_material(rng),
                )],
            }
        }
    }
}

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
pub(super) struct Indoor {
    /// Free floor areas (the main room first).
    pub rooms: Vec<Rect>,
    /// Ceiling height, metres.
    pub height: f32,
    /// Standing spots kept clear of furniture (0.5 m around), in the main room.
    pub spots: Vec<[f32; 2]>,
    /// Centres of the furniture placed (x, height, z): what a camera looks at half the time.
    pub targets: Vec<[f32; 3]>,
}

/// An indoor scene: a main room 3-7.5 m on a side, 2.4-3.1 m high, shaped as a box, an L (a
/// solid corner), with an alcove, or with an open door into a second room; 5-24 pieces of
/// furniture and clutter of real proportions, against the walls or free; a lamp under the ceiling.
pub(super) fn indoor(rng: &mut Rng) -> (Scene, Indoor) {
    let (w, d, h) = (r(rng, 3.0, 7.5), r(rng, 3.0, 7.5), r(rng, 2.4, 3.1));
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
    let items = 5 + rng.below(20);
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
pub(super) fn indoor_camera(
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

/// The street's ground: flat up to `z_break`, then rising (or falling) at `grade` (dy/dz).
#[derive(Clone, Copy, Debug)]
pub(super) struct Ground {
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
pub(super) struct Street {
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
pub(super) fn outdoor_camera(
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
