//! The renderer: one primary ray per pixel for depth (and for colour, unless supersampled), a
//! shadow ray per lit point, the LIDAR cast in the scene, and the rendered frame with its
//! statistics.

use super::shadow::ShadowGrid;
use super::shapes::Prim;
use super::{Camera, Light, Scene, V3, View, add, dot, finite, mul, normalize, sub};
use crate::error::{Error, Result};
use crate::image::{DepthMap, Rgb};
use crate::lidar::{self, LidarSpec, RayCaster, Tolerance};
use crate::rng::Rng;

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

/// The most rays a pixel side that [`Scene::render_supersampled`] takes (16 a pixel).
pub const MAX_SAMPLES: usize = 4;

/// Offset from the pixel centre of sub-sample `i` of `n` along one axis: the centres of `n`
/// equal cells, as the pixels of a frame `n` times larger.
fn sub_pixel(i: usize, n: usize) -> f32 {
    (i as f32 + 0.5) / n as f32 - 0.5
}

impl Scene {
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
        let main = self.direct(self.light, p, n, shadows);
        if self.lamps.is_empty() && self.light_colour == [1.0; 3] {
            // One white light, every preset scene: a scalar, as the renderer's hot path wants.
            return mul(albedo, self.ambient + main);
        }
        let mut light = [self.ambient; 3];
        for (direct, colour) in std::iter::once((main, self.light_colour)).chain(
            self.lamps
                .iter()
                .map(|&(lamp, colour)| (self.direct(lamp, p, n, shadows), colour)),
        ) {
            for (c, v) in light.iter_mut().enumerate() {
                *v += direct * colour[c];
            }
        }
        [
            albedo[0] * light[0],
            albedo[1] * light[1],
            albedo[2] * light[2],
        ]
    }

    /// The direct light `source` brings to the point `p` of normal `n` (0 in its shadow or
    /// behind the surface), as a fraction of the full light.
    #[inline]
    fn direct(&self, source: Light, p: V3, n: V3, shadows: &ShadowGrid) -> f32 {
        let (l, dist, intensity) = match source {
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
        if !(lambert > 0.0) {
            return 0.0;
        }
        // Start the shadow ray a little off the surface so it does not hit its own surface.
        let origin = add(p, mul(n, 1e-3));
        let lit = match source {
            // The shadow grid is the scene's sun's (lamps are point lights).
            Light::Sun { .. } => !shadows.occluded(self, origin, l),
            Light::Point { .. } => !self.occluded(origin, l, dist),
        };
        if lit {
            (1.0 - self.ambient) * lambert * intensity
        } else {
            0.0
        }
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
        self.render_supersampled(view, 1, lidar, sensor_noise, rng)
    }

    /// As [`Scene::render`], with each pixel's colour the mean of `samples` x `samples` rays
    /// spread evenly over the pixel: what a camera's pixel integrates, and what a frame
    /// rendered `samples` times larger and area-averaged down gives. Depth, surfaces and the
    /// LIDAR still come from the pixel-centre ray, so they are those of [`Scene::render`].
    ///
    /// # Errors
    /// As [`Scene::render`]; [`Error::Invalid`] for `samples` outside 1..=[`MAX_SAMPLES`].
    pub fn render_supersampled(
        &self,
        view: &View,
        samples: usize,
        lidar: Option<&LidarSpec>,
        sensor_noise: bool,
        rng: &mut Rng,
    ) -> Result<Frame> {
        if !(1..=MAX_SAMPLES).contains(&samples) {
            return Err(Error::Invalid(format!(
                "render with {samples} x {samples} rays a pixel: need 1..={MAX_SAMPLES}"
            )));
        }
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
                // The ray through image point (u, v), with camera z = 1 so that the hit
                // parameter t is the depth z, and its nearest hit.
                let trace = |u: f32, v: f32| {
                    let d = add(
                        add(mul(right, (u - k.cx) / k.fx), mul(down, (v - k.cy) / k.fy)),
                        forward,
                    );
                    (
                        d,
                        self.nearest(candidates.iter().copied(), origin, d, f32::INFINITY),
                    )
                };
                let colour_of = |d: V3, hit: Option<(f32, u32, u16, u8)>| match hit {
                    Some((t, oi, pi, face)) => {
                        let prim = &self.objects[oi as usize].prims[pi as usize];
                        self.shade(prim, add(origin, mul(d, t)), face, d, &shadows)
                    }
                    None => self.sky_colour(d),
                };
                for y in ty..y1 {
                    for x in tx..x1 {
                        let (d, hit) = trace(x as f32, y as f32);
                        if let Some((t, oi, pi, face)) = hit {
                            if (dmin..=dmax).contains(&t) {
                                depth.set(x, y, t);
                            }
                            surface[y * w + x] = (oi << 12) | ((pi as u32) << 3) | face as u32;
                        }
                        let colour = if samples == 1 {
                            colour_of(d, hit)
                        } else {
                            let mut sum = [0.0; 3];
                            for j in 0..samples {
                                for i in 0..samples {
                                    let (d, hit) = trace(
                                        x as f32 + sub_pixel(i, samples),
                                        y as f32 + sub_pixel(j, samples),
                                    );
                                    sum = add(sum, colour_of(d, hit));
                                }
                            }
                            mul(sum, 1.0 / (samples * samples) as f32)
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
