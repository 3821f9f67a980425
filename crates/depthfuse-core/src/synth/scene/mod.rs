//! The analytic ray caster behind the synthetic scenes: shapes (planes, yawed boxes, spheres,
//! vertical cylinders) grouped into objects with a bounding box, procedural materials, a light,
//! and a renderer that casts one primary ray per pixel (colour and depth from the same ray) and
//! one shadow ray per lit point.
//!
//! World frame: X right, Y up, Z forward at yaw 0 (metres). The camera frame is the usual
//! x right, y down, z forward; [`Camera`] maps between the two.
//!
//! One file per subject: the camera and the view it renders (`camera`), shapes and their
//! intersection (`shapes`), materials, procedural textures and the light (`materials`), the
//! renderer (`render`) and its shadow-ray grid (`shadow`). A scene and how it is built are here.

mod camera;
mod materials;
mod render;
mod shadow;
mod shapes;

pub use camera::{Camera, View};
pub use materials::{Light, Material, Pattern};
pub use render::{Frame, MAX_SAMPLES, SceneCaster};
pub use shapes::Shape;

use crate::error::{Error, Result};
use shapes::{Aabb, IDENTITY, Object, Prim, box_axes};

type V3 = [f32; 3];

#[inline]
fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
fn mul(a: V3, s: f32) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
fn normalize(a: V3) -> V3 {
    let n = dot(a, a).sqrt();
    if n > 0.0 { mul(a, 1.0 / n) } else { a }
}
fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Below this distance a hit is the surface the ray starts from (shadow rays, LIDAR at a wall).
const EPS: f32 = 1e-4;

/// A scene: objects made of shapes, their materials, a light, an ambient term and the sky.
#[derive(Clone, Debug)]
pub struct Scene {
    objects: Vec<Object>,
    materials: Vec<Material>,
    /// The light.
    pub light: Light,
    /// The colour of `light` (white unless `lighting=varied` draws a tint).
    pub light_colour: [f32; 3],
    /// More point lights beside `light`, each with its colour (none unless `lighting=varied`).
    pub lamps: Vec<(Light, [f32; 3])>,
    /// Ambient fraction of the light, in [0, 1].
    pub ambient: f32,
    /// Sky colour at the horizon and at the zenith, for rays that hit nothing (depth invalid).
    pub sky: [[f32; 3]; 2],
    /// Depths outside [min, max] metres are invalid (0) in the ground truth, as for a real sensor.
    pub depth_range: (f32, f32),
}

impl Scene {
    /// An empty scene with the given light and ambient term, a blue sky, and depth valid from
    /// 0.01 to 1000 m.
    pub fn new(light: Light, ambient: f32) -> Self {
        Scene {
            objects: Vec::new(),
            materials: Vec::new(),
            light,
            light_colour: [1.0; 3],
            lamps: Vec::new(),
            ambient,
            sky: [[0.75, 0.82, 0.9], [0.35, 0.5, 0.8]],
            depth_range: (0.01, 1000.0),
        }
    }

    /// The materials of every shape, to change their appearance after the layout is made
    /// (texture randomisation) without touching the geometry.
    pub fn materials_mut(&mut self) -> &mut [Material] {
        &mut self.materials
    }

    /// Adds an object made of `parts` (shapes with their materials) sharing one bounding box.
    ///
    /// # Errors
    /// [`Error::Invalid`] for non-finite values, non-positive sizes or a zero plane normal.
    pub fn add(&mut self, parts: &[(Shape, Material)]) -> Result<()> {
        let mut prims = Vec::with_capacity(parts.len());
        let mut bound: Option<Aabb> = None;
        let mut unbounded = false;
        for (shape, material) in parts {
            let ok = match *shape {
                Shape::Plane { normal, offset } => {
                    finite(&normal) && offset.is_finite() && dot(normal, normal) > 0.0
                }
                Shape::Box {
                    centre,
                    half,
                    yaw_deg,
                    pitch_deg,
                } => {
                    finite(&centre)
                        && finite(&half)
                        && yaw_deg.is_finite()
                        && pitch_deg.is_finite()
                        && half.iter().all(|&h| h > 0.0)
                }
                Shape::Sphere { centre, radius } => {
                    finite(&centre) && radius.is_finite() && radius > 0.0
                }
                Shape::Cylinder {
                    base,
                    radius,
                    height,
                } => {
                    finite(&base)
                        && radius > 0.0
                        && height > 0.0
                        && radius.is_finite()
                        && height.is_finite()
                }
            };
            if !ok || !finite(&material.a) || !finite(&material.b) {
                return Err(Error::Invalid(format!(
                    "scene shape {shape:?} with {material:?}: non-finite or non-positive value"
                )));
            }
            if self.materials.len() >= u16::MAX as usize {
                return Err(Error::Invalid("scene: too many materials".into()));
            }
            self.materials.push(*material);
            let axes = match *shape {
                Shape::Box {
                    yaw_deg, pitch_deg, ..
                } => box_axes(yaw_deg, pitch_deg),
                _ => IDENTITY,
            };
            prims.push(Prim {
                shape: *shape,
                material: (self.materials.len() - 1) as u16,
                axes,
            });
            match Aabb::of(shape) {
                Some(b) => bound = Some(bound.map_or(b, |a| a.union(b))),
                None => unbounded = true,
            }
        }
        self.objects.push(Object {
            bound: if unbounded { None } else { bound },
            prims,
        });
        Ok(())
    }

    /// Number of shapes.
    pub fn shape_count(&self) -> usize {
        self.objects.iter().map(|o| o.prims.len()).sum()
    }

    /// True when `p` is inside (or within `margin` of) the bounding box of some bounded object.
    pub fn near_object(&self, p: [f32; 3], margin: f32) -> bool {
        self.objects
            .iter()
            .any(|o| o.bound.is_some_and(|b| b.contains(p, margin)))
    }

    /// Signed distance from `p` to the nearest surface of the scene: negative inside a solid.
    /// The free-space rule of the generator keeps cameras and LIDAR mounts where this is large.
    pub fn clearance(&self, p: [f32; 3]) -> f32 {
        let mut best = f32::INFINITY;
        for obj in &self.objects {
            if let Some(b) = &obj.bound {
                // Distance to the bounding box bounds the distance to anything inside it.
                let out: V3 =
                    std::array::from_fn(|k| (b.lo[k] - p[k]).max(p[k] - b.hi[k]).max(0.0));
                if dot(out, out).sqrt() >= best {
                    continue;
                }
            }
            for prim in &obj.prims {
                best = best.min(prim.distance(p));
            }
        }
        best
    }
}

#[cfg(test)]
mod tests;
