//! The analytic ray caster behind the synthetic scenes: shapes (planes, yawed boxes, spheres,
//! vertical cylinders) grouped into objects with a bounding box, procedural materials, a light,
//! and a renderer that casts one primary ray per pixel (colour and depth from the same ray) and
//! one shadow ray per lit point.
//!
//! World frame: X right, Y up, Z forward at yaw 0 (metres). The camera frame is the usual
//! x right, y down, z forward; [`Camera`] maps between the two.

use crate::error::{Error, Result};
use crate::image::{DepthMap, Intrinsics, Rgb};
use crate::lidar::{self, LidarSpec, RayCaster, Tolerance};
use crate::rng::Rng;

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

/// A camera in the world frame: position, yaw (about world Y, positive looks right) and pitch
/// (positive looks down), degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Optical centre in the world frame, metres.
    pub position: [f32; 3],
    /// Heading, degrees; 0 looks along world +Z, 90 along +X.
    pub yaw_deg: f32,
    /// Tilt, degrees; positive looks down.
    pub pitch_deg: f32,
    /// Rotation about the optical axis, degrees; positive turns the image's right side down.
    pub roll_deg: f32,
}

impl Camera {
    /// A camera at `position` with the given yaw and pitch and no roll.
    pub fn level(position: [f32; 3], yaw_deg: f32, pitch_deg: f32) -> Self {
        Camera {
            position,
            yaw_deg,
            pitch_deg,
            roll_deg: 0.0,
        }
    }

    /// World directions of the camera axes (right, down, forward).
    pub fn axes(&self) -> [V3; 3] {
        let (sy, cy) = self.yaw_deg.to_radians().sin_cos();
        let (sp, cp) = self.pitch_deg.to_radians().sin_cos();
        let right0 = [cy, 0.0, -sy];
        let forward = [sy * cp, -sp, cy * cp];
        // right x forward: the image's down direction in the world frame.
        let down0 = [-sy * sp, -cp, -cy * sp];
        // Roll turns right towards down about the forward axis.
        let (sr, cr) = self.roll_deg.to_radians().sin_cos();
        let right = add(mul(right0, cr), mul(down0, sr));
        let down = sub(mul(down0, cr), mul(right0, sr));
        [right, down, forward]
    }

    /// World position of a point given in this camera's frame (x right, y down, z forward).
    pub fn to_world(&self, p: [f32; 3]) -> [f32; 3] {
        let [r, d, f] = self.axes();
        add(
            self.position,
            add(add(mul(r, p[0]), mul(d, p[1])), mul(f, p[2])),
        )
    }
}

/// One geometric primitive, in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// The infinite plane of points p with `normal . p = offset` (normal need not be unit).
    Plane {
        /// Plane normal.
        normal: [f32; 3],
        /// Signed offset along the normal, metres (for a unit normal).
        offset: f32,
    },
    /// A box with the given half extents, tilted by `pitch_deg` about its own x axis (positive
    /// raises its +z end: a ramp going up), then turned by `yaw_deg` about the vertical axis.
    Box {
        /// Centre, metres.
        centre: [f32; 3],
        /// Half sizes along its own x, y, z, metres (> 0).
        half: [f32; 3],
        /// Rotation about world Y, degrees.
        yaw_deg: f32,
        /// Tilt about the box's own x axis, degrees.
        pitch_deg: f32,
    },
    /// A sphere.
    Sphere {
        /// Centre, metres.
        centre: [f32; 3],
        /// Radius, metres (> 0).
        radius: f32,
    },
    /// A vertical cylinder with flat caps, standing on `base`.
    Cylinder {
        /// Centre of the bottom cap, metres.
        base: [f32; 3],
        /// Radius, metres (> 0).
        radius: f32,
        /// Height, metres (> 0).
        height: f32,
    },
}

/// A procedural pattern: the mix between a material's two colours at a surface coordinate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pattern {
    /// The first colour only.
    Solid,
    /// Fractal value noise with the given feature size (m).
    Noise(f32),
    /// Wood rings of the given spacing (m), distorted by noise.
    Wood(f32),
    /// Square tiles of the given size (m) with thin grout lines in the second colour.
    Tiles(f32),
    /// Bricks of the given height (m; twice as long), offset every other row, mortar in the
    /// second colour.
    Bricks(f32),
    /// Parallel stripes of the given width (m).
    Stripes(f32),
    /// A checkerboard of the given square size (m).
    Checker(f32),
    /// Asphalt (noise) with a dashed centre line along the second coordinate, where the first
    /// coordinate equals the given value.
    Road(f32),
}

/// A surface's appearance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// The pattern.
    pub pattern: Pattern,
    /// First colour (linear RGB in [0, 1]).
    pub a: [f32; 3],
    /// Second colour.
    pub b: [f32; 3],
    /// Seed of the noise, so equal materials look equal and different ones differ.
    pub seed: u32,
}

impl Material {
    /// A plain colour.
    pub fn solid(rgb: [f32; 3]) -> Self {
        Material {
            pattern: Pattern::Solid,
            a: rgb,
            b: rgb,
            seed: 0,
        }
    }

    /// Albedo at surface coordinate (s, t), metres.
    fn albedo(&self, s: f32, t: f32) -> V3 {
        let m = match self.pattern {
            Pattern::Solid => 0.0,
            Pattern::Noise(f) => fbm(s / f, t / f, self.seed),
            Pattern::Wood(f) => {
                let r = (s * s + (t * 0.15) * (t * 0.15)).sqrt() / f
                    + 1.5 * fbm(s * 2.0, t * 0.5, self.seed);
                let x = r.fract();
                if x < 0.3 {
                    1.0
                } else {
                    0.15 * fbm(s * 8.0, t * 8.0, self.seed ^ 7)
                }
            }
            Pattern::Tiles(f) => {
                let (u, v) = ((s / f).rem_euclid(1.0), (t / f).rem_euclid(1.0));
                let g = 0.04;
                if u < g || v < g {
                    1.0
                } else {
                    0.1 * value_noise((s / f).floor() * 3.1, (t / f).floor() * 1.7, self.seed)
                }
            }
            Pattern::Bricks(h) => {
                let row = (t / h).floor();
                let shift = if (row as i64).rem_euclid(2) == 0 {
                    0.0
                } else {
                    0.5
                };
                let u = (s / (2.0 * h) + shift).rem_euclid(1.0);
                let v = (t / h).rem_euclid(1.0);
                if u < 0.05 || v < 0.1 {
                    1.0
                } else {
                    0.2 * value_noise((s / (2.0 * h) + shift).floor(), row, self.seed)
                }
            }
            Pattern::Stripes(w) => {
                if (s / w).floor() as i64 % 2 == 0 {
                    0.0
                } else {
                    1.0
                }
            }
            Pattern::Checker(f) => {
                if ((s / f).floor() as i64 + (t / f).floor() as i64).rem_euclid(2) == 0 {
                    0.0
                } else {
                    1.0
                }
            }
            Pattern::Road(centre) => {
                let line = (s - centre).abs() < 0.08 && t.rem_euclid(9.0) < 3.0;
                if line {
                    1.0
                } else {
                    0.25 * fbm(s * 3.0, t * 3.0, self.seed)
                }
            }
        };
        // A faint large-scale variation on every surface, as real paint and light are never flat.
        let grain = 0.92 + 0.08 * value_noise(s * 1.3, t * 1.3, self.seed ^ 0x5bd1);
        let mix = |i: usize| (self.a[i] * (1.0 - m) + self.b[i] * m) * grain;
        [mix(0), mix(1), mix(2)]
    }
}

fn hash2(x: i32, y: i32, seed: u32) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^= h >> 15;
    (h >> 8) as f32 / (1u32 << 24) as f32
}

/// Value noise in [0, 1): smooth interpolation of random values on the integer lattice.
fn value_noise(x: f32, y: f32, seed: u32) -> f32 {
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i32, fy as i32);
    let (tx, ty) = (x - fx, y - fy);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let a = hash2(ix, iy, seed) + (hash2(ix + 1, iy, seed) - hash2(ix, iy, seed)) * sx;
    let b = hash2(ix, iy + 1, seed) + (hash2(ix + 1, iy + 1, seed) - hash2(ix, iy + 1, seed)) * sx;
    a + (b - a) * sy
}

/// Three octaves of value noise, in [0, 1).
fn fbm(x: f32, y: f32, seed: u32) -> f32 {
    (4.0 * value_noise(x, y, seed)
        + 2.0 * value_noise(2.0 * x, 2.0 * y, seed ^ 1)
        + value_noise(4.0 * x, 4.0 * y, seed ^ 2))
        / 7.0
}

/// The scene's light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// A point light (indoor lamp); intensity falls off as 1 / (1 + (d / 3 m)^2).
    Point {
        /// Position, metres.
        position: [f32; 3],
        /// Intensity at close range.
        intensity: f32,
    },
    /// A directional light (the sun).
    Sun {
        /// Direction towards the light.
        direction: [f32; 3],
        /// Intensity.
        intensity: f32,
    },
}

/// A shape with precomputed values for fast intersection.
#[derive(Clone, Copy, Debug)]
struct Prim {
    shape: Shape,
    material: u16,
    /// A box's own x, y, z axes in the world frame (identity for other shapes).
    axes: [V3; 3],
}

/// The world directions of a box's own axes: pitch about its x axis, then yaw about world Y.
fn box_axes(yaw_deg: f32, pitch_deg: f32) -> [V3; 3] {
    let (sy, cy) = yaw_deg.to_radians().sin_cos();
    let (sp, cp) = pitch_deg.to_radians().sin_cos();
    // Pitch: local z (0, sp, cp), local y (0, cp, -sp); yaw turns x and z about Y.
    let yaw = |v: V3| [cy * v[0] + sy * v[2], v[1], -sy * v[0] + cy * v[2]];
    [
        yaw([1.0, 0.0, 0.0]),
        yaw([0.0, cp, -sp]),
        yaw([0.0, sp, cp]),
    ]
}

const IDENTITY: [V3; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

impl Prim {
    /// Nearest t > EPS along o + t d (d need not be unit) and the face hit.
    #[inline]
    fn hit(&self, o: V3, d: V3) -> Option<(f32, u8)> {
        match self.shape {
            Shape::Plane { normal, offset } => {
                let nd = dot(normal, d);
                if nd.abs() < 1e-12 {
                    return None;
                }
                let t = (offset - dot(normal, o)) / nd;
                (t > EPS).then_some((t, 0))
            }
            Shape::Box { centre, half, .. } => {
                let a = &self.axes;
                let p = sub(o, centre);
                // Into the box's frame.
                let lo = [dot(a[0], p), dot(a[1], p), dot(a[2], p)];
                let ld = [dot(a[0], d), dot(a[1], d), dot(a[2], d)];
                let (mut tn, mut tf) = (f32::NEG_INFINITY, f32::INFINITY);
                let (mut fn_, mut ff) = (0u8, 0u8);
                for k in 0..3 {
                    if ld[k].abs() < 1e-12 {
                        if lo[k].abs() > half[k] {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / ld[k];
                    let (mut t0, mut t1) = ((-half[k] - lo[k]) * inv, (half[k] - lo[k]) * inv);
                    if t0 > t1 {
                        std::mem::swap(&mut t0, &mut t1);
                    }
                    if t0 > tn {
                        tn = t0;
                        fn_ = k as u8;
                    }
                    if t1 < tf {
                        tf = t1;
                        ff = k as u8;
                    }
                    if tn > tf {
                        return None;
                    }
                }
                if tn > EPS {
                    Some((tn, fn_))
                } else if tf > EPS {
                    Some((tf, ff))
                } else {
                    None
                }
            }
            Shape::Sphere { centre, radius } => {
                let oc = sub(o, centre);
                let a = dot(d, d);
                let b = dot(oc, d);
                let cc = dot(oc, oc) - radius * radius;
                let disc = b * b - a * cc;
                if disc < 0.0 {
                    return None;
                }
                let sq = disc.sqrt();
                let t0 = (-b - sq) / a;
                let t1 = (-b + sq) / a;
                if t0 > EPS {
                    Some((t0, 0))
                } else if t1 > EPS {
                    Some((t1, 0))
                } else {
                    None
                }
            }
            Shape::Cylinder {
                base,
                radius,
                height,
            } => {
                let mut best: Option<(f32, u8)> = None;
                let mut take = |t: f32, f: u8| {
                    if t > EPS && best.is_none_or(|(b, _)| t < b) {
                        best = Some((t, f));
                    }
                };
                let (px, pz) = (o[0] - base[0], o[2] - base[2]);
                let a = d[0] * d[0] + d[2] * d[2];
                if a > 1e-12 {
                    let b = px * d[0] + pz * d[2];
                    let c = px * px + pz * pz - radius * radius;
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        let sq = disc.sqrt();
                        for t in [(-b - sq) / a, (-b + sq) / a] {
                            let y = o[1] + t * d[1] - base[1];
                            if (0.0..=height).contains(&y) {
                                take(t, 0);
                            }
                        }
                    }
                }
                if d[1].abs() > 1e-12 {
                    for (yc, f) in [(base[1] + height, 1u8), (base[1], 2u8)] {
                        let t = (yc - o[1]) / d[1];
                        let (x, z) = (px + t * d[0], pz + t * d[2]);
                        if x * x + z * z <= radius * radius {
                            take(t, f);
                        }
                    }
                }
                best
            }
        }
    }

    /// Signed distance from `p` to the shape's surface: negative inside a solid (box, sphere,
    /// cylinder), the unsigned distance for a plane (a plane has no inside).
    fn distance(&self, p: V3) -> f32 {
        match self.shape {
            Shape::Plane { normal, offset } => {
                (dot(normal, p) - offset).abs() / dot(normal, normal).sqrt()
            }
            Shape::Box { centre, half, .. } => {
                let a = &self.axes;
                let q = sub(p, centre);
                let e: V3 = std::array::from_fn(|k| dot(a[k], q).abs() - half[k]);
                let out: V3 = std::array::from_fn(|k| e[k].max(0.0));
                dot(out, out).sqrt() + e[0].max(e[1]).max(e[2]).min(0.0)
            }
            Shape::Sphere { centre, radius } => {
                let q = sub(p, centre);
                dot(q, q).sqrt() - radius
            }
            Shape::Cylinder {
                base,
                radius,
                height,
            } => {
                let radial = ((p[0] - base[0]).powi(2) + (p[2] - base[2]).powi(2)).sqrt() - radius;
                let half = height / 2.0;
                let axial = (p[1] - base[1] - half).abs() - half;
                let (a, b) = (radial.max(0.0), axial.max(0.0));
                (a * a + b * b).sqrt() + radial.max(axial).min(0.0)
            }
        }
    }

    /// Unit normal (not yet facing the ray) and texture coordinates at world point `p` on `face`.
    fn surface(&self, p: V3, face: u8) -> (V3, f32, f32) {
        match self.shape {
            Shape::Plane { normal, .. } => {
                let n = normalize(normal);
                let (s, t) = planar_uv(n, p);
                (n, s, t)
            }
            Shape::Box { centre, half, .. } => {
                let a = &self.axes;
                let q = sub(p, centre);
                let l = [dot(a[0], q), dot(a[1], q), dot(a[2], q)];
                let k = face as usize;
                let sign = if l[k] >= 0.0 { 1.0 } else { -1.0 };
                let n = mul(a[k], sign);
                // Coordinates from the box corner, so patterns start at an edge.
                let u = [l[0] + half[0], l[1] + half[1], l[2] + half[2]];
                let (a, b) = match k {
                    0 => (u[2], u[1]),
                    1 => (u[0], u[2]),
                    _ => (u[0], u[1]),
                };
                (n, a, b)
            }
            Shape::Sphere { centre, radius } => {
                let q = sub(p, centre);
                let n = mul(q, 1.0 / radius);
                (n, q[2].atan2(q[0]) * radius, q[1])
            }
            Shape::Cylinder { base, radius, .. } => {
                let (x, z) = (p[0] - base[0], p[2] - base[2]);
                match face {
                    0 => (
                        [x / radius, 0.0, z / radius],
                        z.atan2(x) * radius,
                        p[1] - base[1],
                    ),
                    1 => ([0.0, 1.0, 0.0], x, z),
                    _ => ([0.0, -1.0, 0.0], x, z),
                }
            }
        }
    }
}

/// Texture coordinates on a plane: the two world axes other than the normal's dominant one.
fn planar_uv(n: V3, p: V3) -> (f32, f32) {
    let a = [n[0].abs(), n[1].abs(), n[2].abs()];
    if a[1] >= a[0] && a[1] >= a[2] {
        (p[0], p[2])
    } else if a[0] >= a[2] {
        (p[2], p[1])
    } else {
        (p[0], p[1])
    }
}

/// An axis-aligned bounding box in the world frame.
#[derive(Clone, Copy, Debug)]
struct Aabb {
    lo: V3,
    hi: V3,
}

impl Aabb {
    fn of(shape: &Shape) -> Option<Aabb> {
        match *shape {
            Shape::Plane { .. } => None,
            Shape::Box {
                centre,
                half,
                yaw_deg,
                pitch_deg,
            } => {
                let a = box_axes(yaw_deg, pitch_deg);
                let e: V3 = std::array::from_fn(|i| (0..3).map(|k| a[k][i].abs() * half[k]).sum());
                Some(Aabb {
                    lo: sub(centre, e),
                    hi: add(centre, e),
                })
            }
            Shape::Sphere { centre, radius } => Some(Aabb {
                lo: sub(centre, [radius; 3]),
                hi: add(centre, [radius; 3]),
            }),
            Shape::Cylinder {
                base,
                radius,
                height,
            } => Some(Aabb {
                lo: [base[0] - radius, base[1], base[2] - radius],
                hi: [base[0] + radius, base[1] + height, base[2] + radius],
            }),
        }
    }

    fn union(self, o: Aabb) -> Aabb {
        let f = |i: usize| (self.lo[i].min(o.lo[i]), self.hi[i].max(o.hi[i]));
        let (x, y, z) = (f(0), f(1), f(2));
        Aabb {
            lo: [x.0, y.0, z.0],
            hi: [x.1, y.1, z.1],
        }
    }

    /// True when o + t d meets the box for some t in (0, tmax); `inv` is 1 / d per axis.
    #[inline]
    fn hit(&self, o: V3, inv: V3, tmax: f32) -> bool {
        let (mut tn, mut tf) = (0.0f32, tmax);
        for k in 0..3 {
            let t0 = (self.lo[k] - o[k]) * inv[k];
            let t1 = (self.hi[k] - o[k]) * inv[k];
            // NaN (0 * inf on a slab boundary) compares false and leaves the interval unchanged.
            tn = tn.max(t0.min(t1));
            tf = tf.min(t0.max(t1));
        }
        tn <= tf
    }

    fn contains(&self, p: V3, margin: f32) -> bool {
        (0..3).all(|k| p[k] >= self.lo[k] - margin && p[k] <= self.hi[k] + margin)
    }
}

/// A group of shapes sharing one bounding box (a table, a car, a tree); unbounded planes are
/// objects of their own.
#[derive(Clone, Debug)]
struct Object {
    bound: Option<Aabb>,
    prims: Vec<Prim>,
}

/// A scene: objects made of shapes, their materials, a light, an ambient term and the sky.
#[derive(Clone, Debug)]
pub struct Scene {
    objects: Vec<Object>,
    materials: Vec<Material>,
    /// The light.
    pub light: Light,
    /// Ambient fraction of the light, in [0, 1].
    pub ambient: f32,
    /// Sky colour at the horizon and at the zenith, for rays that hit nothing (depth invalid).
    pub sky: [[f32; 3]; 2],
    /// Depths outside [min, max] metres are invalid (0) in the ground truth, as for a real sensor.
    pub depth_range: (f32, f32),
}

/// What the renderer needs about the camera: its pose, intrinsics and the image size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Pose.
    pub camera: Camera,
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
}

/// A rendered frame: colour, dense depth and the LIDAR's sparse depth.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Image, [0, 1].
    pub rgb: Rgb,
    /// Depth (z in the camera frame), 0 where invalid.
    pub depth: DepthMap,
    /// LIDAR returns projected into the image, 0 elsewhere.
    pub sparse: Option<DepthMap>,
    /// Per pixel, the flat face (or curved surface) its ray hit, [`Frame::SKY`] for none: a
    /// box face, a plane, a cylinder's side. For statistics (how much of the image one face covers).
    pub surface: Vec<u32>,
    /// LIDAR beams whose direction points into the image (they would show if they hit).
    pub beams_in_view: usize,
    /// LIDAR returns that show in the image (pass the occlusion check), before pixel merging.
    pub returns_in_view: usize,
}

impl Frame {
    /// The surface id of a pixel whose ray hit nothing.
    pub const SKY: u32 = u32::MAX;

    /// The share of the image covered by its largest single surface (0 for an all-sky frame).
    pub fn largest_surface_share(&self) -> f32 {
        let mut ids: Vec<u32> = self
            .surface
            .iter()
            .copied()
            .filter(|&s| s != Frame::SKY)
            .collect();
        if ids.is_empty() {
            return 0.0;
        }
        ids.sort_unstable();
        let longest = ids
            .chunk_by(|a, b| a == b)
            .map(|run| run.len())
            .max()
            .unwrap_or(0);
        longest as f32 / self.surface.len() as f32
    }

    /// The share of the in-view LIDAR beams that returned and show in the image (1 without a LIDAR
    /// or with no beam in view).
    pub fn return_share(&self) -> f32 {
        if self.beams_in_view == 0 {
            1.0
        } else {
            self.returns_in_view as f32 / self.beams_in_view as f32
        }
    }
}

/// Tile size of the primary-ray culling.
const TILE: usize = 16;

impl Scene {
    /// An empty scene with the given light and ambient term, a blue sky, and depth valid from
    /// 0.01 to 1000 m.
    pub fn new(light: Light, ambient: f32) -> Self {
        Scene {
            objects: Vec::new(),
            materials: Vec::new(),
            light,
            ambient,
            sky: [[0.75, 0.82, 0.9], [0.35, 0.5, 0.8]],
            depth_range: (0.01, 1000.0),
        }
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

    /// Nearest hit of o + t d, t in (EPS, tmax), among `objects` (indices).
    #[inline]
    fn nearest(
        &self,
        objects: impl IntoIterator<Item = u32>,
        o: V3,
        d: V3,
        tmax: f32,
    ) -> Option<(f32, u32, u16, u8)> {
        let inv = [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]];
        let mut best = tmax;
        let mut found = None;
        for oi in objects {
            let obj = &self.objects[oi as usize];
            if let Some(b) = &obj.bound
                && !b.hit(o, inv, best)
            {
                continue;
            }
            for (pi, prim) in obj.prims.iter().enumerate() {
                if let Some((t, face)) = prim.hit(o, d)
                    && t < best
                {
                    best = t;
                    found = Some((t, oi, pi as u16, face));
                }
            }
        }
        found
    }

    /// Nearest hit of a ray against every object.
    fn nearest_all(&self, o: V3, d: V3, tmax: f32) -> Option<(f32, u32, u16, u8)> {
        self.nearest(0..self.objects.len() as u32, o, d, tmax)
    }

    /// True when something lies on o + t d for t in (EPS, tmax).
    fn occluded(&self, o: V3, d: V3, tmax: f32) -> bool {
        let inv = [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]];
        self.objects.iter().any(|obj| {
            obj.bound.is_none_or(|b| b.hit(o, inv, tmax))
                && obj
                    .prims
                    .iter()
                    .any(|p| p.hit(o, d).is_some_and(|(t, _)| t < tmax))
        })
    }

    /// Shaded colour of the surface hit at `p` on `prim`, seen along `d`.
    fn shade(&self, prim: &Prim, p: V3, face: u8, d: V3, shadows: &ShadowGrid) -> V3 {
        let (mut n, s, t) = prim.surface(p, face);
        if dot(n, d) > 0.0 {
            // Seen from the back (inside the room): the surface faces the viewer.
            n = mul(n, -1.0);
        }
        let albedo = self.materials[prim.material as usize].albedo(s, t);
        let (l, dist, intensity) = match self.light {
            Light::Point {
                position,
                intensity,
            } => {
                let v = sub(position, p);
                let dist = dot(v, v).sqrt();
                (
                    mul(v, 1.0 / dist.max(1e-6)),
                    dist,
                    intensity / (1.0 + (dist / 3.0).powi(2)),
                )
            }
            Light::Sun {
                direction,
                intensity,
            } => (normalize(direction), 1e4, intensity),
        };
        let lambert = dot(n, l);
        let mut light = self.ambient;
        if lambert > 0.0 {
            // Start the shadow ray a little off the surface so it does not hit its own surface.
            let origin = add(p, mul(n, 1e-3));
            let lit = match self.light {
                Light::Sun { .. } => !shadows.occluded(self, origin, l),
                Light::Point { .. } => !self.occluded(origin, l, dist),
            };
            if lit {
                light += (1.0 - self.ambient) * lambert * intensity;
            }
        }
        mul(albedo, light)
    }

    fn sky_colour(&self, d: V3) -> V3 {
        let up = (d[1] / dot(d, d).sqrt()).clamp(0.0, 1.0).sqrt();
        let [h, z] = self.sky;
        [
            h[0] + (z[0] - h[0]) * up,
            h[1] + (z[1] - h[1]) * up,
            h[2] + (z[2] - h[2]) * up,
        ]
    }

    /// Renders colour and depth from one primary ray per pixel (through the pixel centre), so
    /// depth edges and colour edges coincide exactly; depth is z in the camera frame. When `lidar`
    /// is given, scans it against the scene (true 3D ray casting from its mount) and projects the
    /// returns with the occlusion check against the rendered depth; returns more than the
    /// tolerance in front of the rendered surface of their pixel (a beam grazing an edge that the
    /// pixel centre misses) are dropped too, so every sparse value agrees with the ground truth.
    /// With `sensor_noise`, adds Gaussian pixel noise (sigma 0.015) drawn from `rng`.
    ///
    /// # Errors
    /// [`Error::Invalid`] for bad intrinsics or a zero size; [`Error::Spec`] for a bad LIDAR.
    pub fn render(
        &self,
        view: &View,
        lidar: Option<&LidarSpec>,
        sensor_noise: bool,
        rng: &mut Rng,
    ) -> Result<Frame> {
        let (w, h) = (view.width, view.height);
        let k = view.intrinsics;
        if w == 0 || h == 0 || !(k.fx > 0.0 && k.fy > 0.0 && finite(&[k.fx, k.fy, k.cx, k.cy])) {
            return Err(Error::Invalid(format!(
                "render {w}x{h} with {k:?}: need a non-empty image and fx, fy > 0"
            )));
        }
        let [right, down, forward] = view.camera.axes();
        let origin = view.camera.position;
        let mut rgb = Rgb::zeros(w, h);
        let mut depth = DepthMap::zeros(w, h);
        let mut surface = vec![Frame::SKY; w * h];
        let (dmin, dmax) = self.depth_range;
        let bounded: Vec<(u32, V3, f32)> = self
            .objects
            .iter()
            .enumerate()
            .filter_map(|(i, o)| {
                o.bound.map(|b| {
                    let c = mul(add(b.lo, b.hi), 0.5);
                    let r = dot(sub(b.hi, c), sub(b.hi, c)).sqrt();
                    let q = sub(c, origin);
                    (i as u32, [dot(q, right), dot(q, down), dot(q, forward)], r)
                })
            })
            .collect();
        let unbounded: Vec<u32> = self
            .objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.bound.is_none())
            .map(|(i, _)| i as u32)
            .collect();
        let mut candidates: Vec<u32> = Vec::with_capacity(self.objects.len());
        let shadows = ShadowGrid::new(self);
        for ty in (0..h).step_by(TILE) {
            for tx in (0..w).step_by(TILE) {
                let (x1, y1) = ((tx + TILE).min(w), (ty + TILE).min(h));
                // The tile's frustum: four planes through the optical centre; keep the objects
                // whose bounding sphere reaches inside all of them.
                let a0 = (tx as f32 - 0.5 - k.cx) / k.fx;
                let a1 = (x1 as f32 - 0.5 - k.cx) / k.fx;
                let b0 = (ty as f32 - 0.5 - k.cy) / k.fy;
                let b1 = (y1 as f32 - 0.5 - k.cy) / k.fy;
                let planes = [
                    normalize([1.0, 0.0, -a0]),
                    normalize([-1.0, 0.0, a1]),
                    normalize([0.0, 1.0, -b0]),
                    normalize([0.0, -1.0, b1]),
                ];
                candidates.clear();
                candidates.extend_from_slice(&unbounded);
                candidates.extend(
                    bounded
                        .iter()
                        .filter(|(_, c, r)| c[2] > -r && planes.iter().all(|n| dot(*n, *c) >= -r))
                        .map(|(i, _, _)| *i),
                );
                for y in ty..y1 {
                    for x in tx..x1 {
                        let cam = [(x as f32 - k.cx) / k.fx, (y as f32 - k.cy) / k.fy, 1.0];
                        // World ray with camera z = 1, so the hit parameter t is the depth z.
                        let d = add(add(mul(right, cam[0]), mul(down, cam[1])), forward);
                        let colour = match self.nearest(
                            candidates.iter().copied(),
                            origin,
                            d,
                            f32::INFINITY,
                        ) {
                            Some((t, oi, pi, face)) => {
                                if (dmin..=dmax).contains(&t) {
                                    depth.set(x, y, t);
                                }
                                surface[y * w + x] = (oi << 12) | ((pi as u32) << 3) | face as u32;
                                let prim = &self.objects[oi as usize].prims[pi as usize];
                                self.shade(prim, add(origin, mul(d, t)), face, d, &shadows)
                            }
                            None => self.sky_colour(d),
                        };
                        for (c, v) in colour.iter().enumerate() {
                            rgb.set(c, x, y, *v);
                        }
                    }
                }
            }
        }
        auto_expose(&mut rgb);
        if sensor_noise {
            for v in rgb.data_mut() {
                // Approximately normal (sum of four uniforms from one draw, scaled to unit
                // variance): Box-Muller per value was a tenth of the frame time.
                let bits = rng.next_u64();
                let sum: f32 = (0..4)
                    .map(|i| ((bits >> (16 * i)) & 0xffff) as f32 / 65536.0)
                    .sum();
                *v += 0.015 * (sum - 2.0) * 3f32.sqrt();
            }
        }
        for v in rgb.data_mut() {
            *v = v.clamp(0.0, 1.0);
        }
        let (mut beams_in_view, mut returns_in_view) = (0, 0);
        let sparse = match lidar {
            Some(spec) => {
                spec.validate()?;
                let caster = SceneCaster {
                    scene: self,
                    camera: view.camera,
                    axes: [right, down, forward],
                };
                let points = lidar::scan(spec, &caster, rng);
                let tol = Tolerance::for_spec(spec);
                beams_in_view = lidar::beams_in_view(spec, &k, w, h);
                returns_in_view = lidar::count_visible(&points, &k, &depth, tol);
                let mut s = lidar::project(&points, &k, w, h, Some(&depth), tol)?;
                for (sv, &dv) in s.data_mut().iter_mut().zip(depth.data()) {
                    if *sv > 0.0
                        && (dv == 0.0 || (*sv - dv).abs() > tol.relative * dv + tol.absolute)
                    {
                        *sv = 0.0;
                    }
                }
                Some(s)
            }
            None => None,
        };
        Ok(Frame {
            rgb,
            depth,
            sparse,
            surface,
            beams_in_view,
            returns_in_view,
        })
    }

    /// A [`RayCaster`] over this scene in the frame of `camera` (for the LIDAR).
    pub fn caster(&self, camera: &Camera) -> SceneCaster<'_> {
        SceneCaster {
            scene: self,
            camera: *camera,
            axes: camera.axes(),
        }
    }
}

/// Shadow rays towards the sun are all parallel: projected along the sun direction, an object can
/// only shadow the points whose projection falls inside its projected bounding box. This grid over
/// the projection plane lists per cell the objects that can, so a shadow ray tests a few objects
/// instead of all of them.
#[derive(Debug, Default)]
struct ShadowGrid {
    /// Unit direction to the sun and two axes perpendicular to it.
    axes: [V3; 3],
    lo: [f32; 2],
    cell: [f32; 2],
    n: usize,
    cells: Vec<Vec<u32>>,
    unbounded: Vec<u32>,
}

impl ShadowGrid {
    const N: usize = 48;

    fn new(scene: &Scene) -> Self {
        let Light::Sun { direction, .. } = scene.light else {
            return ShadowGrid::default();
        };
        let l = normalize(direction);
        // Any vector not parallel to l gives the plane's axes by Gram-Schmidt.
        let seed = if l[1].abs() < 0.9 {
            [0.0, 1.0, 0.0]
        } else {
            [1.0, 0.0, 0.0]
        };
        let e1 = normalize(sub(seed, mul(l, dot(seed, l))));
        let e2 = [
            l[1] * e1[2] - l[2] * e1[1],
            l[2] * e1[0] - l[0] * e1[2],
            l[0] * e1[1] - l[1] * e1[0],
        ];
        let mut rects = Vec::new();
        let mut unbounded = Vec::new();
        for (i, o) in scene.objects.iter().enumerate() {
            let Some(b) = o.bound else {
                unbounded.push(i as u32);
                continue;
            };
            let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
            for c in 0..8 {
                let p = [
                    if c & 1 == 0 { b.lo[0] } else { b.hi[0] },
                    if c & 2 == 0 { b.lo[1] } else { b.hi[1] },
                    if c & 4 == 0 { b.lo[2] } else { b.hi[2] },
                ];
                let q = [dot(p, e1), dot(p, e2)];
                for k in 0..2 {
                    lo[k] = lo[k].min(q[k]);
                    hi[k] = hi[k].max(q[k]);
                }
            }
            rects.push((i as u32, lo, hi));
        }
        let mut glo = [f32::INFINITY; 2];
        let mut ghi = [f32::NEG_INFINITY; 2];
        for (_, lo, hi) in &rects {
            for k in 0..2 {
                glo[k] = glo[k].min(lo[k]);
                ghi[k] = ghi[k].max(hi[k]);
            }
        }
        let n = Self::N;
        let cell = [
            ((ghi[0] - glo[0]) / n as f32).max(1e-3),
            ((ghi[1] - glo[1]) / n as f32).max(1e-3),
        ];
        let mut cells = vec![Vec::new(); n * n];
        for (i, lo, hi) in rects {
            let c0 = |k: usize| (((lo[k] - glo[k]) / cell[k]).floor().max(0.0) as usize).min(n - 1);
            let c1 = |k: usize| (((hi[k] - glo[k]) / cell[k]).floor().max(0.0) as usize).min(n - 1);
            for gy in c0(1)..=c1(1) {
                for gx in c0(0)..=c1(0) {
                    cells[gy * n + gx].push(i);
                }
            }
        }
        ShadowGrid {
            axes: [l, e1, e2],
            lo: glo,
            cell,
            n,
            cells,
            unbounded,
        }
    }

    /// True when the ray from `o` along the sun direction `l` hits something.
    fn occluded(&self, scene: &Scene, o: V3, l: V3) -> bool {
        let hits = |i: &u32| {
            let obj = &scene.objects[*i as usize];
            let inv = [1.0 / l[0], 1.0 / l[1], 1.0 / l[2]];
            obj.bound.is_none_or(|b| b.hit(o, inv, f32::INFINITY))
                && obj.prims.iter().any(|p| p.hit(o, l).is_some())
        };
        if self.unbounded.iter().any(hits) {
            return true;
        }
        if self.n == 0 {
            return false;
        }
        let q = [
            dot(o, self.axes[1]) - self.lo[0],
            dot(o, self.axes[2]) - self.lo[1],
        ];
        if q[0] < 0.0 || q[1] < 0.0 {
            return false;
        }
        let (gx, gy) = (
            (q[0] / self.cell[0]) as usize,
            (q[1] / self.cell[1]) as usize,
        );
        if gx >= self.n || gy >= self.n {
            return false;
        }
        self.cells[gy * self.n + gx].iter().any(hits)
    }
}

/// The scene seen from a camera: casts camera-frame rays in the world, so a LIDAR posed
/// relative to the camera is real 3D ray casting with parallax.
#[derive(Clone, Copy, Debug)]
pub struct SceneCaster<'a> {
    scene: &'a Scene,
    camera: Camera,
    axes: [V3; 3],
}

impl RayCaster for SceneCaster<'_> {
    fn cast(&self, origin: [f32; 3], dir: [f32; 3], max_range: f32) -> Option<f32> {
        let [r, dn, f] = self.axes;
        let to_world = |v: V3| add(add(mul(r, v[0]), mul(dn, v[1])), mul(f, v[2]));
        let o = add(self.camera.position, to_world(origin));
        let d = to_world(dir);
        self.scene.nearest_all(o, d, max_range).map(|(t, ..)| t)
    }
}

#[cfg(test)]
mod tests {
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
}

/// A camera's auto exposure: scales the linear image so that its 95th-percentile value maps to
/// 0.9 (gain limited to 0.5..4), since a room lit by one lamp renders too dark to learn from.
fn auto_expose(rgb: &mut Rgb) {
    let mut values: Vec<f32> = rgb
        .data()
        .iter()
        .step_by(7)
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    if values.is_empty() {
        return;
    }
    let k = ((values.len() * 95) / 100).min(values.len() - 1);
    let p95 = *values.select_nth_unstable_by(k, |a, b| a.total_cmp(b)).1;
    let gain = if p95 > 1e-6 {
        (0.9 / p95).clamp(0.5, 4.0)
    } else {
        1.0
    };
    for v in rgb.data_mut() {
        *v *= gain;
    }
}
