//! Random indoor rooms and outdoor streets built from [`super::scene`] shapes, and the camera
//! poses that look at them. Furniture and street objects have real proportions (metres); the
//! camera search that enforces free space lives in `super::render`.
//!
//! One file per subject: materials and textures (`materials`), furniture and clutter
//! (`furniture`), rooms (`rooms`) and streets (`streets`); the building blocks they share (parts,
//! the floor plan's rectangles, local frames) are here.

mod furniture;
mod materials;
mod rooms;
mod streets;

#[cfg(test)]
pub(super) use rooms::lamp_colour;
pub(super) use rooms::{Indoor, indoor, indoor_camera, vary_lighting};
pub(super) use streets::{Street, outdoor, outdoor_camera};

use super::scene::{Material, Shape};
use crate::rng::Rng;

type Part = (Shape, Material);

fn r(rng: &mut Rng, lo: f32, hi: f32) -> f32 {
    rng.range(lo as f64, hi as f64) as f32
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
