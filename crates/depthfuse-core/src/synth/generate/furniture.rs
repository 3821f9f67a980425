//! Furniture and clutter of real proportions: tables, chairs, shelves, beds, sofas, desks, the
//! things on them and loose things on the floor.

use super::materials::{colour, fabric, furniture_material, leaves, material};
use super::{Item, Part, Place, ball, cube, cylinder, r};
use crate::rng::Rng;
use crate::synth::scene::Material;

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
pub(super) enum Furniture {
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
    pub(super) fn random(rng: &mut Rng) -> Self {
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

    pub(super) fn against_wall(self) -> bool {
        use Furniture::*;
        matches!(self, Bookshelf | Bed | Sofa | Cabinet | Desk | TvUnit)
    }

    pub(super) fn build(self, rng: &mut Rng) -> Item {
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
