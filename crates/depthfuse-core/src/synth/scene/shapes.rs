//! The geometric primitives (planes, yawed and pitched boxes, spheres, vertical cylinders), their
//! intersection with rays, surface coordinates, bounding boxes and the objects they form.

use super::{EPS, V3, add, dot, mul, normalize, sub};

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

/// A shape with precomputed values for fast intersection.
#[derive(Clone, Copy, Debug)]
pub(super) struct Prim {
    pub(super) shape: Shape,
    pub(super) material: u16,
    /// A box's own x, y, z axes in the world frame (identity for other shapes).
    pub(super) axes: [V3; 3],
}

/// The world directions of a box's own axes: pitch about its x axis, then yaw about world Y.
pub(super) fn box_axes(yaw_deg: f32, pitch_deg: f32) -> [V3; 3] {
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

pub(super) const IDENTITY: [V3; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

impl Prim {
    /// Nearest t > EPS along o + t d (d need not be unit) and the face hit.
    #[inline]
    pub(super) fn hit(&self, o: V3, d: V3) -> Option<(f32, u8)> {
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
    pub(super) fn distance(&self, p: V3) -> f32 {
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
    pub(super) fn surface(&self, p: V3, face: u8) -> (V3, f32, f32) {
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
pub(super) struct Aabb {
    pub(super) lo: V3,
    pub(super) hi: V3,
}

impl Aabb {
    pub(super) fn of(shape: &Shape) -> Option<Aabb> {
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

    pub(super) fn union(self, o: Aabb) -> Aabb {
        let f = |i: usize| (self.lo[i].min(o.lo[i]), self.hi[i].max(o.hi[i]));
        let (x, y, z) = (f(0), f(1), f(2));
        Aabb {
            lo: [x.0, y.0, z.0],
            hi: [x.1, y.1, z.1],
        }
    }

    /// True when o + t d meets the box for some t in (0, tmax); `inv` is 1 / d per axis.
    #[inline]
    pub(super) fn hit(&self, o: V3, inv: V3, tmax: f32) -> bool {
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

    pub(super) fn contains(&self, p: V3, margin: f32) -> bool {
        (0..3).all(|k| p[k] >= self.lo[k] - margin && p[k] <= self.hi[k] + margin)
    }
}

/// A group of shapes sharing one bounding box (a table, a car, a tree); unbounded planes are
/// objects of their own.
#[derive(Clone, Debug)]
pub(super) struct Object {
    pub(super) bound: Option<Aabb>,
    pub(super) prims: Vec<Prim>,
}
