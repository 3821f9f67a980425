//! The planar LIDAR model shared by the `lidar:` sparsifier and the scene generator.
//!
//! A LIDAR is one or more [`ScanPlane`]s posed in the camera frame (x right, y down, z forward,
//! metres). Each plane fires beams at angles from -fov/2 to +fov/2 (step `resolution`) in its own
//! frame, where angle 0 points along +z and positive angles turn towards +x; the plane is then
//! rotated by roll (about z), pitch (about x) and yaw (about y), in that order, and placed at its
//! mount offset. Every beam returns the nearest surface along it ([`RayCaster::cast`]), with
//! Gaussian range noise, random dropout and nothing beyond the maximum range ([`scan`]). The 3D
//! returns are re-projected into the camera ([`project`]); since the LIDAR is not at the camera
//! centre it sees surfaces that the camera cannot (behind an object's edge), and those returns are
//! dropped by an occlusion check against the camera's dense depth.
//!
//! The spec syntax of [`LidarSpec::parse`] is documented in `docs/lidar.md`.

use std::fmt;

use crate::error::{Error, Result};
use crate::image::{DepthMap, Intrinsics};
use crate::rng::Rng;

/// One scan plane of a planar LIDAR, posed relative to the camera
/// (camera frame: x right, y down, z forward, metres and degrees).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScanPlane {
    /// Mount position of the LIDAR in the camera frame (x, y, z), metres.
    pub offset: [f32; 3],
    /// Rotation about the camera x axis (positive tilts the plane's front down), degrees.
    pub pitch_deg: f32,
    /// Rotation about the camera z axis, degrees.
    pub roll_deg: f32,
    /// Rotation about the camera y axis (direction of the FOV centre), degrees.
    pub yaw_deg: f32,
    /// Horizontal field of view, degrees.
    pub fov_deg: f32,
    /// Angle between beams, degrees.
    pub resolution_deg: f32,
    /// Maximum range, metres.
    pub max_range: f32,
    /// Gaussian range noise sigma, metres.
    pub noise_sigma: f32,
    /// Probability that a beam returns nothing.
    pub dropout: f32,
}

/// A LIDAR made of one or more scan planes.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LidarSpec {
    /// The planes.
    pub planes: Vec<ScanPlane>,
}

/// Something a beam can be cast against.
pub trait RayCaster {
    /// Distance along the unit direction `dir` from `origin` (camera frame) to the first surface,
    /// if one lies within `max_range`.
    fn cast(&self, origin: [f32; 3], dir: [f32; 3], max_range: f32) -> Option<f32>;
}

/// The default plane (`lidar:` with an empty spec): an RPLIDAR-like indoor 2D scanner 10 cm below
/// the camera, level, 360 degrees at 0.5 degree steps, 12 m range, no noise or dropout. Only the
/// beams that project into the camera survive [`project`].
const DEFAULT_PLANE: ScanPlane = ScanPlane {
    offset: [0.0, 0.1, 0.0],
    pitch_deg: 0.0,
    roll_deg: 0.0,
    yaw_deg: 0.0,
    fov_deg: 360.0,
    resolution_deg: 0.5,
    max_range: 12.0,
    noise_sigma: 0.0,
    dropout: 0.0,
};

/// More beams than this per plane is a typo (e.g. `res=0.00001`), not a LIDAR.
const MAX_BEAMS_PER_PLANE: usize = 1_000_000;
/// More planes than this is not a planar LIDAR.
const MAX_PLANES: usize = 256;
/// Points closer to the camera plane than this (metres) are not projected.
const NEAR: f32 = 1e-2;

const KEYS: &str = "x, y, z, pitch, roll, yaw, fov, res, range, noise, dropout, planes, spread";

impl ScanPlane {
    /// The default plane (see `docs/lidar.md`): 10 cm below the camera, level, 360 degrees,
    /// 0.5 degree steps, 12 m, noiseless.
    pub fn indoor() -> Self {
        DEFAULT_PLANE
    }

    /// Number of beams: fov / res + 1, except for a full turn (fov >= 360) where the beams at
    /// -180 and +180 degrees would coincide and 360 / res are fired. 0 for an invalid plane.
    pub fn beam_count(&self) -> usize {
        let (fov, res) = (self.fov_deg as f64, self.resolution_deg as f64);
        if !(fov > 0.0 && res > 0.0 && fov.is_finite()) {
            return 0;
        }
        let n = if fov >= 360.0 - 1e-9 {
            (360.0 / res).round().max(1.0)
        } else {
            // The relative epsilon keeps e.g. fov 90, res 0.3 at 301 beams although 0.3 as an f32
            // is slightly more than 0.3.
            (fov / res * (1.0 + 1e-6)).floor() + 1.0
        };
        (n.min(MAX_BEAMS_PER_PLANE as f64)) as usize
    }

    /// Beam angle `i` in the plane's own frame, degrees (0 = the plane's forward axis).
    pub fn beam_angle_deg(&self, i: usize) -> f64 {
        let half = if self.fov_deg >= 360.0 {
            180.0
        } else {
            self.fov_deg as f64 / 2.0
        };
        -half + i as f64 * self.resolution_deg as f64
    }

    /// Unit direction of beam `i` in the camera frame.
    pub fn beam_direction(&self, i: usize) -> [f32; 3] {
        let a = self.beam_angle_deg(i).to_radians();
        self.rotate([a.sin(), 0.0, a.cos()])
    }

    /// Rotates a vector of the plane's frame into the camera frame: R = R_yaw * R_pitch * R_roll.
    fn rotate(&self, v: [f64; 3]) -> [f32; 3] {
        let (sr, cr) = (self.roll_deg as f64).to_radians().sin_cos();
        let (sp, cp) = (self.pitch_deg as f64).to_radians().sin_cos();
        let (sy, cy) = (self.yaw_deg as f64).to_radians().sin_cos();
        // Roll about z: +x turns towards +y (the right side goes down).
        let v = [v[0] * cr - v[1] * sr, v[0] * sr + v[1] * cr, v[2]];
        // Pitch about x: +z turns towards +y (the front goes down, y is down).
        let v = [v[0], v[1] * cp + v[2] * sp, -v[1] * sp + v[2] * cp];
        // Yaw about y: +z turns towards +x (positive yaw looks right).
        let v = [v[0] * cy + v[2] * sy, v[1], -v[0] * sy + v[2] * cy];
        [v[0] as f32, v[1] as f32, v[2] as f32]
    }

    /// Checks every field; `spec` is the whole spec string for the error message.
    fn validate(&self, spec: &str) -> Result<()> {
        let finite = |field: &str, v: f32| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(Error::spec(
                    spec,
                    field,
                    format!("{v} is not a finite number"),
                ))
            }
        };
        for (field, v) in [
            ("x", self.offset[0]),
            ("y", self.offset[1]),
            ("z", self.offset[2]),
        ] {
            finite(field, v)?;
        }
        finite("pitch", self.pitch_deg)?;
        finite("roll", self.roll_deg)?;
        finite("yaw", self.yaw_deg)?;
        if !(self.fov_deg > 0.0 && self.fov_deg <= 360.0) {
            return Err(Error::spec(
                spec,
                "fov",
                format!("{} must be in (0, 360] degrees", self.fov_deg),
            ));
        }
        if !(self.resolution_deg > 0.0 && self.resolution_deg.is_finite()) {
            return Err(Error::spec(
                spec,
                "res",
                format!("{} must be > 0 degrees", self.resolution_deg),
            ));
        }
        if (self.fov_deg as f64 / self.resolution_deg as f64) > MAX_BEAMS_PER_PLANE as f64 {
            return Err(Error::spec(
                spec,
                "res",
                format!(
                    "{} degrees over a {} degree fov is more than {MAX_BEAMS_PER_PLANE} beams",
                    self.resolution_deg, self.fov_deg
                ),
            ));
        }
        if !(self.max_range > 0.0 && self.max_range.is_finite()) {
            return Err(Error::spec(
                spec,
                "range",
                format!("{} must be > 0 metres", self.max_range),
            ));
        }
        if !(self.noise_sigma >= 0.0 && self.noise_sigma.is_finite()) {
            return Err(Error::spec(
                spec,
                "noise",
                format!("{} must be >= 0 metres", self.noise_sigma),
            ));
        }
        if !(0.0..=1.0).contains(&self.dropout) {
            return Err(Error::spec(
                spec,
                "dropout",
                format!("{} must be in [0, 1]", self.dropout),
            ));
        }
        Ok(())
    }

    /// The `key=value` items where this plane differs from the default, in a fixed order.
    fn spec_items(&self) -> Vec<String> {
        let d = DEFAULT_PLANE;
        let mut out = Vec::new();
        let mut item = |key: &str, v: f32, dv: f32| {
            if v != dv {
                // `{}` prints the shortest decimal that parses back to the same f32.
                out.push(format!("{key}={v}"));
            }
        };
        item("x", self.offset[0], d.offset[0]);
        item("y", self.offset[1], d.offset[1]);
        item("z", self.offset[2], d.offset[2]);
        item("pitch", self.pitch_deg, d.pitch_deg);
        item("roll", self.roll_deg, d.roll_deg);
        item("yaw", self.yaw_deg, d.yaw_deg);
        item("fov", self.fov_deg, d.fov_deg);
        item("res", self.resolution_deg, d.resolution_deg);
        item("range", self.max_range, d.max_range);
        item("noise", self.noise_sigma, d.noise_sigma);
        item("dropout", self.dropout, d.dropout);
        out
    }
}

/// Pitches of `count` planes spread evenly over `spread` degrees around `centre`. Shared by the
/// parser and the printer so that a printed spec parses back to bit-identical pitches.
fn spread_pitches(centre: f32, spread: f32, count: usize) -> Vec<f32> {
    if count <= 1 {
        return vec![centre; count];
    }
    (0..count)
        .map(|i| centre - spread / 2.0 + spread * i as f32 / (count - 1) as f32)
        .collect()
}

impl Default for LidarSpec {
    fn default() -> Self {
        LidarSpec::indoor()
    }
}

impl LidarSpec {
    /// Parses the part of a `lidar:...` spec after `lidar:` (may be empty for the default).
    ///
    /// Comma-separated `key=value` items over the default plane (keys: x, y, z in metres; pitch,
    /// roll, yaw, fov, res in degrees; range, noise in metres; dropout in [0, 1]; planes=K with
    /// spread=D for K planes evenly spread over D degrees of pitch around `pitch`). Groups
    /// separated by `;` add further planes, each starting again from the default.
    ///
    /// # Errors
    /// [`Error::Spec`] naming the field: unknown key, a key given twice, a bad number, fov outside
    /// (0, 360], res <= 0, range <= 0, noise < 0, dropout outside [0, 1], planes = 0.
    pub fn parse(spec: &str) -> Result<Self> {
        let mut planes = Vec::new();
        for group in spec.split(';') {
            planes.extend(parse_group(spec, group)?);
        }
        if planes.len() > MAX_PLANES {
            return Err(Error::spec(
                spec,
                "planes",
                format!("{} planes in all, at most {MAX_PLANES}", planes.len()),
            ));
        }
        Ok(LidarSpec { planes })
    }

    /// The default indoor LIDAR: one [`ScanPlane::indoor`] plane (the empty spec).
    pub fn indoor() -> Self {
        LidarSpec {
            planes: vec![DEFAULT_PLANE],
        }
    }

    /// An outdoor preset for a car: a planar LIDAR 15 cm below the camera (1.5 m above the road
    /// for a camera at 1.65 m) pitched 3 degrees down, so that its plane meets the road about
    /// 29 m ahead; 360 degrees at 0.25 degree steps, 80 m range, 3 cm noise, 5% dropout.
    /// Spec: `y=0.15,pitch=3,res=0.25,range=80,noise=0.03,dropout=0.05`.
    pub fn outdoor() -> Self {
        LidarSpec {
            planes: vec![ScanPlane {
                offset: [0.0, 0.15, 0.0],
                pitch_deg: 3.0,
                resolution_deg: 0.25,
                max_range: 80.0,
                noise_sigma: 0.03,
                dropout: 0.05,
                ..DEFAULT_PLANE
            }],
        }
    }

    /// Checks every plane as [`LidarSpec::parse`] does (for specs built in code).
    ///
    /// # Errors
    /// [`Error::Spec`] naming the bad field, or `planes` when there are none or too many.
    pub fn validate(&self) -> Result<()> {
        let spec = self.to_string();
        if self.planes.is_empty() || self.planes.len() > MAX_PLANES {
            return Err(Error::spec(
                &spec,
                "planes",
                format!("{} planes, need 1..={MAX_PLANES}", self.planes.len()),
            ));
        }
        self.planes.iter().try_for_each(|p| p.validate(&spec))
    }

    /// The largest range noise sigma of the planes, metres.
    pub fn max_noise_sigma(&self) -> f32 {
        self.planes
            .iter()
            .map(|p| p.noise_sigma)
            .fold(0.0, f32::max)
    }

    /// The spec string (same as `Display`); it parses back to an equal value.
    pub fn to_spec(&self) -> String {
        self.to_string()
    }

    /// If all planes equal the first except for pitches that `spread_pitches` reproduces exactly,
    /// the (centre pitch, spread) of the compact `planes=K,spread=D` form.
    fn as_spread(&self) -> Option<(f32, f32)> {
        let (first, last) = (self.planes.first()?, self.planes.last()?);
        if self.planes.len() < 2 {
            return None;
        }
        let same = self.planes.iter().all(|p| {
            ScanPlane {
                pitch_deg: first.pitch_deg,
                ..p.clone()
            } == *first
        });
        let spread = last.pitch_deg - first.pitch_deg;
        let centre = (first.pitch_deg + last.pitch_deg) / 2.0;
        let regenerated = spread_pitches(centre, spread, self.planes.len());
        let exact = regenerated
            .iter()
            .zip(&self.planes)
            .all(|(a, p)| a.to_bits() == p.pitch_deg.to_bits());
        (same && spread >= 0.0 && exact).then_some((centre, spread))
    }
}

fn parse_group(spec: &str, group: &str) -> Result<Vec<ScanPlane>> {
    let mut plane = DEFAULT_PLANE;
    let mut count: usize = 1;
    let mut spread: Option<f32> = None;
    let mut seen: Vec<&str> = Vec::new();
    for item in group.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (key, value) = item
            .split_once('=')
            .map(|(k, v)| (k.trim(), v.trim()))
            .ok_or_else(|| Error::spec(spec, item, "expected key=value"))?;
        if seen.contains(&key) {
            return Err(Error::spec(spec, key, "given twice"));
        }
        seen.push(key);
        let num = || -> Result<f32> {
            value
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| Error::spec(spec, key, format!("`{value}` is not a finite number")))
        };
        match key {
            "x" => plane.offset[0] = num()?,
            "y" => plane.offset[1] = num()?,
            "z" => plane.offset[2] = num()?,
            "pitch" => plane.pitch_deg = num()?,
            "roll" => plane.roll_deg = num()?,
            "yaw" => plane.yaw_deg = num()?,
            "fov" => plane.fov_deg = num()?,
            "res" => plane.resolution_deg = num()?,
            "range" => plane.max_range = num()?,
            "noise" => plane.noise_sigma = num()?,
            "dropout" => plane.dropout = num()?,
            "planes" => {
                count = value
                    .parse::<usize>()
                    .ok()
                    .filter(|&k| (1..=MAX_PLANES).contains(&k))
                    .ok_or_else(|| {
                        Error::spec(
                            spec,
                            key,
                            format!("`{value}` is not a plane count in 1..={MAX_PLANES}"),
                        )
                    })?
            }
            "spread" => {
                let s = num()?;
                if !(0.0..=180.0).contains(&s) {
                    return Err(Error::spec(
                        spec,
                        key,
                        format!("{s} must be in [0, 180] degrees"),
                    ));
                }
                spread = Some(s);
            }
            _ => {
                return Err(Error::spec(
                    spec,
                    key,
                    format!("unknown key; expected one of {KEYS}"),
                ));
            }
        }
    }
    if spread.is_some() && count == 1 {
        return Err(Error::spec(spec, "spread", "needs planes=K with K > 1"));
    }
    plane.validate(spec)?;
    Ok(
        spread_pitches(plane.pitch_deg, spread.unwrap_or(0.0), count)
            .into_iter()
            .map(|pitch_deg| ScanPlane {
                pitch_deg,
                ..plane.clone()
            })
            .collect(),
    )
}

impl fmt::Display for LidarSpec {
    /// The spec string: only the fields that differ from the default plane; `planes=K,spread=D`
    /// for evenly spread planes, otherwise one `;`-separated group per plane.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some((centre, spread)) = self.as_spread() {
            let mut items = ScanPlane {
                pitch_deg: centre,
                ..self.planes[0].clone()
            }
            .spec_items();
            items.push(format!("planes={}", self.planes.len()));
            items.push(format!("spread={spread}"));
            return write!(f, "{}", items.join(","));
        }
        let groups: Vec<String> = self
            .planes
            .iter()
            .map(|p| p.spec_items().join(","))
            .collect();
        write!(f, "{}", groups.join(";"))
    }
}

impl std::str::FromStr for LidarSpec {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        LidarSpec::parse(s)
    }
}

/// Fires every beam of every plane of `spec` at `caster` and returns the 3D points (camera
/// frame) of the returns: nearest surface along the beam, plus N(0, sigma) range noise, dropped
/// with probability `dropout`, nothing beyond the maximum range (before or after noise).
///
/// The random draws per beam do not depend on whether it hits, so two LIDARs with the same spec
/// and seed drop the same beams. An invalid plane (see [`LidarSpec::validate`]) fires no beams.
pub fn scan<C: RayCaster + ?Sized>(spec: &LidarSpec, caster: &C, rng: &mut Rng) -> Vec<[f32; 3]> {
    let mut points = Vec::new();
    for plane in &spec.planes {
        if plane.validate("").is_err() {
            continue;
        }
        let o = plane.offset;
        for i in 0..plane.beam_count() {
            let dropped = plane.dropout > 0.0 && rng.chance(plane.dropout as f64);
            let noise = if plane.noise_sigma > 0.0 {
                rng.normal() as f32 * plane.noise_sigma
            } else {
                0.0
            };
            if dropped {
                continue;
            }
            let d = plane.beam_direction(i);
            let Some(t) = caster.cast(o, d, plane.max_range) else {
                continue;
            };
            let r = t + noise;
            if t <= plane.max_range && r > 0.0 && r <= plane.max_range {
                points.push([o[0] + r * d[0], o[1] + r * d[1], o[2] + r * d[2]]);
            }
        }
    }
    points
}

/// How far behind the camera's visible surface a LIDAR point may lie and still count as seen:
/// `relative * depth + absolute` metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// Fraction of the visible depth (covers the slope of a surface within a pixel).
    pub relative: f32,
    /// Metres (covers the range noise).
    pub absolute: f32,
}

impl Tolerance {
    /// 2% of the depth plus 3 sigma of the LIDAR's largest range noise.
    pub fn for_spec(spec: &LidarSpec) -> Self {
        Tolerance {
            relative: 0.02,
            absolute: 3.0 * spec.max_noise_sigma(),
        }
    }
}

/// Pixel containing the camera-frame point `p` (pixel x covers u in [x - 0.5, x + 0.5)), if it
/// lies in front of the camera and inside the image. Shared by the ray marcher and [`project`] so
/// that both agree on every point's pixel.
#[inline]
fn pixel_of(k: &Intrinsics, width: usize, height: usize, p: [f32; 3]) -> Option<(usize, usize)> {
    if !(p[2] > NEAR) {
        return None;
    }
    let u = (k.fx * p[0] / p[2] + k.cx + 0.5).floor();
    let v = (k.fy * p[1] / p[2] + k.cy + 0.5).floor();
    (u >= 0.0 && v >= 0.0 && u < width as f32 && v < height as f32)
        .then_some((u as usize, v as usize))
}

fn check_intrinsics(k: &Intrinsics) -> Result<()> {
    let ok = k.fx > 0.0
        && k.fy > 0.0
        && k.fx.is_finite()
        && k.fy.is_finite()
        && k.cx.is_finite()
        && k.cy.is_finite();
    if ok {
        Ok(())
    } else {
        Err(Error::Invalid(format!(
            "intrinsics {k:?}: need finite fx, fy > 0 and finite cx, cy"
        )))
    }
}

/// Projects LIDAR points (camera frame) into a `width` x `height` depth image (depth = z). When
/// several points fall into one pixel the nearest is kept. With `occlusion` (the camera's dense
/// depth), a point lying behind the visible surface at its pixel by more than `tolerance` is
/// dropped: the camera cannot see it (parallax between LIDAR and camera). Pixels where the dense
/// depth is invalid (0) do not occlude.
///
/// # Errors
/// [`Error::Invalid`] for bad intrinsics or an occlusion map of another size.
pub fn project(
    points: &[[f32; 3]],
    intrinsics: &Intrinsics,
    width: usize,
    height: usize,
    occlusion: Option<&DepthMap>,
    tolerance: Tolerance,
) -> Result<DepthMap> {
    check_intrinsics(intrinsics)?;
    if let Some(o) = occlusion {
        o.check_size(width, height, "occlusion depth")?;
    }
    let mut out = DepthMap::zeros(width, height);
    for &p in points {
        if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
            continue;
        }
        let Some((x, y)) = pixel_of(intrinsics, width, height, p) else {
            continue;
        };
        let z = p[2];
        if let Some(o) = occlusion {
            let visible = o.get(x, y);
            if visible > 0.0 && z > visible * (1.0 + tolerance.relative) + tolerance.absolute {
                continue;
            }
        }
        let cur = out.get(x, y);
        if cur == 0.0 || z < cur {
            out.set(x, y, z);
        }
    }
    Ok(out)
}

/// The number of beams of `spec` whose direction points into a `width` x `height` image seen
/// through `intrinsics`: a return of such a beam shows in the image unless something nearer hides
/// it. Decided by where the beam would be 100 m out (the mount's offset is then negligible).
pub fn beams_in_view(
    spec: &LidarSpec,
    intrinsics: &Intrinsics,
    width: usize,
    height: usize,
) -> usize {
    spec.planes
        .iter()
        .filter(|p| p.validate("").is_ok())
        .map(|p| {
            (0..p.beam_count())
                .filter(|&i| {
                    let d = p.beam_direction(i);
                    let far = [
                        p.offset[0] + 100.0 * d[0],
                        p.offset[1] + 100.0 * d[1],
                        p.offset[2] + 100.0 * d[2],
                    ];
                    pixel_of(intrinsics, width, height, far).is_some()
                })
                .count()
        })
        .sum()
}

/// The number of `points` (camera frame) that show in the image: they fall inside it and agree
/// with the visible depth of their pixel within `tolerance` (neither hidden behind it nor a beam
/// grazing an edge in front of it). Counts points, not pixels, so it does not fall when several
/// returns share a pixel.
pub fn count_visible(
    points: &[[f32; 3]],
    intrinsics: &Intrinsics,
    depth: &DepthMap,
    tolerance: Tolerance,
) -> usize {
    points
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .filter_map(|&p| {
            pixel_of(intrinsics, depth.width(), depth.height(), p)
                .map(|(x, y)| (p[2], depth.get(x, y)))
        })
        .filter(|&(z, visible)| {
            visible > 0.0
                && (z - visible).abs() <= tolerance.relative * visible + tolerance.absolute
        })
        .count()
}

/// A [`RayCaster`] against the surface of a dense depth map seen through `intrinsics`: the depth
/// map is read as a height field, everything at or behind the visible depth of a pixel being
/// solid and invalid (0) pixels being free space; outside the camera frustum is free space.
#[derive(Clone, Copy, Debug)]
pub struct DepthMapCaster<'a> {
    depth: &'a DepthMap,
    intrinsics: Intrinsics,
}

impl<'a> DepthMapCaster<'a> {
    /// A caster over `depth`.
    ///
    /// # Errors
    /// [`Error::Invalid`] for intrinsics without finite positive focal lengths.
    pub fn new(depth: &'a DepthMap, intrinsics: &Intrinsics) -> Result<Self> {
        check_intrinsics(intrinsics)?;
        Ok(DepthMapCaster {
            depth,
            intrinsics: *intrinsics,
        })
    }

    /// True when the point at `t` along the ray is at or behind the visible surface.
    #[inline]
    fn behind(&self, o: [f32; 3], d: [f32; 3], t: f32) -> bool {
        let p = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
        match pixel_of(&self.intrinsics, self.depth.width(), self.depth.height(), p) {
            Some((x, y)) => {
                let v = self.depth.get(x, y);
                v > 0.0 && p[2] >= v
            }
            None => false,
        }
    }

    /// [`Self::behind`] for the point where the ray enters the frustum: it lies on the frustum's
    /// boundary, so its pixel is clamped into the image rather than rounded out of it.
    fn behind_at_entry(&self, o: [f32; 3], d: [f32; 3], t: f32) -> bool {
        let p = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
        if !(p[2] > 0.0) {
            return false;
        }
        let k = &self.intrinsics;
        let u = (k.fx * p[0] / p[2] + k.cx + 0.5)
            .floor()
            .clamp(0.0, (self.depth.width() - 1) as f32);
        let v = (k.fy * p[1] / p[2] + k.cy + 0.5)
            .floor()
            .clamp(0.0, (self.depth.height() - 1) as f32);
        let visible = self.depth.get(u as usize, v as usize);
        visible > 0.0 && p[2] >= visible
    }

    /// The part [t0, t1] of [0, max_range] where the ray lies inside the camera frustum.
    fn frustum_interval(&self, o: [f32; 3], d: [f32; 3], max_range: f32) -> Option<(f32, f32)> {
        let k = &self.intrinsics;
        let (w, h) = (self.depth.width() as f32, self.depth.height() as f32);
        // Each side of the frustum as a half-space a . p + b >= 0, linear along the ray.
        let sides: [([f32; 3], f32); 5] = [
            ([0.0, 0.0, 1.0], -NEAR),
            ([k.fx, 0.0, k.cx + 0.5], 0.0),
            ([-k.fx, 0.0, w - 0.5 - k.cx], 0.0),
            ([0.0, k.fy, k.cy + 0.5], 0.0),
            ([0.0, -k.fy, h - 0.5 - k.cy], 0.0),
        ];
        let (mut lo, mut hi) = (0.0f32, max_range);
        for (a, b) in sides {
            let c0 = a[0] * o[0] + a[1] * o[1] + a[2] * o[2] + b;
            let c1 = a[0] * d[0] + a[1] * d[1] + a[2] * d[2];
            if c1 == 0.0 {
                if c0 < 0.0 {
                    return None;
                }
            } else if c1 > 0.0 {
                lo = lo.max(-c0 / c1);
            } else {
                hi = hi.min(-c0 / c1);
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

impl RayCaster for DepthMapCaster<'_> {
    /// Marches the ray through the frustum with steps of at most 0.7 pixel of image motion (so no
    /// pixel is skipped) and 5% of the depth, then bisects the step where the ray passes behind
    /// the surface.
    fn cast(&self, o: [f32; 3], d: [f32; 3], max_range: f32) -> Option<f32> {
        if !(max_range > 0.0) || self.depth.width() == 0 || self.depth.height() == 0 {
            return None;
        }
        let (t0, t1) = self.frustum_interval(o, d, max_range)?;
        if self.behind_at_entry(o, d, t0) {
            // The ray enters the frustum already behind a visible surface (e.g. from a LIDAR
            // beside the camera): it hit something where the map knows nothing, so no return.
            return None;
        }
        let k = &self.intrinsics;
        let mut t = t0;
        // A hard cap so that a degenerate ray can never loop for long.
        for _ in 0..1_000_000 {
            let p = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
            let z = p[2].max(NEAR);
            // Image motion per metre along the ray (derivative of the projection).
            let du = k.fx * (d[0] * z - p[0] * d[2]) / (z * z);
            let dv = k.fy * (d[1] * z - p[1] * d[2]) / (z * z);
            let speed = (du * du + dv * dv).sqrt();
            let mut dt = 0.05 * z;
            if speed * dt > 0.7 {
                dt = 0.7 / speed;
            }
            let tn = (t + dt.max(1e-6)).min(t1);
            if self.behind(o, d, tn) {
                let (mut lo, mut hi) = (t, tn);
                for _ in 0..40 {
                    let mid = 0.5 * (lo + hi);
                    if mid <= lo || mid >= hi {
                        break;
                    }
                    if self.behind(o, d, mid) {
                        hi = mid
                    } else {
                        lo = mid
                    }
                }
                return Some(hi);
            }
            if tn >= t1 {
                return None;
            }
            t = tn;
        }
        None
    }
}

/// Simulates the LIDAR against the surface of a dense depth map and projects the returns into the
/// camera with the occlusion check: the sparse depth image of the `lidar:` sparsifier.
///
/// # Errors
/// [`Error::Spec`] for an invalid spec, [`Error::Invalid`] for bad intrinsics.
pub fn simulate_from_depth(
    spec: &LidarSpec,
    depth: &DepthMap,
    intrinsics: &Intrinsics,
    rng: &mut Rng,
) -> Result<DepthMap> {
    spec.validate()?;
    let caster = DepthMapCaster::new(depth, intrinsics)?;
    let points = scan(spec, &caster, rng);
    project(
        &points,
        intrinsics,
        depth.width(),
        depth.height(),
        Some(depth),
        Tolerance::for_spec(spec),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: Intrinsics = Intrinsics {
        fx: 50.0,
        fy: 50.0,
        cx: 40.0,
        cy: 30.0,
    };
    const W: usize = 80;
    const H: usize = 60;

    fn plane_at(z: f32) -> DepthMap {
        DepthMap::new(W, H, vec![z; W * H]).unwrap()
    }

    fn centred(extra: &str) -> LidarSpec {
        LidarSpec::parse(&format!("y=0,{extra}")).unwrap()
    }

    fn spec_field(err: Error) -> String {
        match err {
            Error::Spec { field, .. } => field,
            other => panic!("expected a spec error, got {other}"),
        }
    }

    #[test]
    fn default_spec_and_presets_round_trip() {
        let d = LidarSpec::parse("").unwrap();
        assert_eq!(d, LidarSpec::indoor());
        assert_eq!(d.to_string(), "");
        assert_eq!(d.planes[0].offset, [0.0, 0.1, 0.0]);
        assert_eq!(d.planes[0].beam_count(), 720);
        for s in [LidarSpec::indoor(), LidarSpec::outdoor()] {
            assert_eq!(LidarSpec::parse(&s.to_spec()).unwrap(), s);
        }
        assert_eq!(
            LidarSpec::outdoor().to_string(),
            "y=0.15,pitch=3,res=0.25,range=80,noise=0.03,dropout=0.05"
        );
    }

    #[test]
    fn spec_parses_every_key_and_prints_back() {
        let s = LidarSpec::parse(" x=0.05, y=-0.2 ,z=0.1,pitch=1.5,roll=-2,yaw=10,fov=90,res=0.3,range=30,noise=0.01,dropout=0.25").unwrap();
        let p = &s.planes[0];
        assert_eq!(p.offset, [0.05, -0.2, 0.1]);
        assert_eq!((p.pitch_deg, p.roll_deg, p.yaw_deg), (1.5, -2.0, 10.0));
        assert_eq!(
            (p.fov_deg, p.resolution_deg, p.max_range),
            (90.0, 0.3, 30.0)
        );
        assert_eq!((p.noise_sigma, p.dropout), (0.01, 0.25));
        // fov 90 at 0.3 degrees: 300 steps, 301 beams from -45 to +45.
        assert_eq!(p.beam_count(), 301);
        assert_eq!(LidarSpec::parse(&s.to_string()).unwrap(), s);

        let m = LidarSpec::parse("pitch=2,planes=5,spread=8,range=20").unwrap();
        let pitches: Vec<f32> = m.planes.iter().map(|p| p.pitch_deg).collect();
        assert_eq!(pitches, vec![-2.0, 0.0, 2.0, 4.0, 6.0]);
        assert!(m.planes.iter().all(|p| p.max_range == 20.0));
        assert_eq!(m.to_string(), "pitch=2,range=20,planes=5,spread=8");
        assert_eq!(LidarSpec::parse(&m.to_string()).unwrap(), m);

        // Planes that are not an even spread print as `;` groups and still round-trip.
        let mixed = LidarSpec::parse("pitch=1;y=0.3,fov=120").unwrap();
        assert_eq!(mixed.planes.len(), 2);
        assert_eq!(mixed.to_string(), "pitch=1;y=0.3,fov=120");
        assert_eq!(LidarSpec::parse(&mixed.to_string()).unwrap(), mixed);
    }

    #[test]
    fn spec_errors_name_the_field() {
        for (spec, field) in [
            ("foo=1", "foo"),
            ("fov=abc", "fov"),
            ("fov=0", "fov"),
            ("fov=-10", "fov"),
            ("fov=400", "fov"),
            ("res=0", "res"),
            ("res=-1", "res"),
            ("res=1e-9", "res"),
            ("dropout=1.5", "dropout"),
            ("dropout=-0.1", "dropout"),
            ("range=0", "range"),
            ("noise=-1", "noise"),
            ("x=nan", "x"),
            ("planes=0", "planes"),
            ("planes=two", "planes"),
            ("spread=5", "spread"),
            ("pitch=1,pitch=2", "pitch"),
            ("pitch", "pitch"),
        ] {
            let err = LidarSpec::parse(spec).unwrap_err();
            let msg = err.to_string();
            assert!(msg.contains(spec), "{msg}");
            assert_eq!(spec_field(err), field, "{spec}");
        }
        let bad = LidarSpec {
            planes: vec![ScanPlane {
                dropout: 2.0,
                ..ScanPlane::indoor()
            }],
        };
        assert_eq!(spec_field(bad.validate().unwrap_err()), "dropout");
        assert_eq!(
            spec_field(LidarSpec { planes: vec![] }.validate().unwrap_err()),
            "planes"
        );
    }

    #[test]
    fn beam_directions_follow_the_frame_convention() {
        let p = ScanPlane {
            fov_deg: 180.0,
            resolution_deg: 90.0,
            ..ScanPlane::indoor()
        };
        assert_eq!(p.beam_count(), 3);
        let close = |a: [f32; 3], b: [f32; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
        assert!(close(p.beam_direction(0), [-1.0, 0.0, 0.0]));
        assert!(close(p.beam_direction(1), [0.0, 0.0, 1.0]));
        assert!(close(p.beam_direction(2), [1.0, 0.0, 0.0]));
        // Positive pitch tilts the forward beam down (+y), positive yaw turns it right (+x).
        let pitched = ScanPlane {
            pitch_deg: 30.0,
            ..p.clone()
        };
        assert!(close(pitched.beam_direction(1), [0.0, 0.5, 0.75f32.sqrt()]));
        let yawed = ScanPlane {
            yaw_deg: 90.0,
            ..p.clone()
        };
        assert!(close(yawed.beam_direction(1), [1.0, 0.0, 0.0]));
        // Positive roll lowers the right-hand beam.
        let rolled = ScanPlane {
            roll_deg: 30.0,
            ..p
        };
        assert!(close(rolled.beam_direction(2), [0.75f32.sqrt(), 0.5, 0.0]));
    }

    #[test]
    fn plane_at_three_metres_gives_three_metres_on_one_row() {
        let depth = plane_at(3.0);
        let spec = centred("");
        let sparse = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(1)).unwrap();
        // The camera's horizontal FOV is 2 atan(40.5 / 50) = 78 degrees: about 156 beams at 0.5
        // degrees, spread over the 80 columns of one row.
        let valid: Vec<(usize, usize, f32)> = (0..H)
            .flat_map(|y| (0..W).map(move |x| (x, y)))
            .filter_map(|(x, y)| (sparse.get(x, y) > 0.0).then(|| (x, y, sparse.get(x, y))))
            .collect();
        assert!(valid.len() >= 70, "{} points", valid.len());
        for &(_, y, d) in &valid {
            // A level plane through the camera centre projects onto the row of cy.
            assert_eq!(y, 30);
            assert!((d - 3.0).abs() < 1e-5, "{d}");
        }
    }

    #[test]
    fn offset_below_the_camera_still_lands_on_the_plane() {
        let depth = plane_at(3.0);
        let spec = LidarSpec::parse("y=0.3,x=-0.2").unwrap();
        let points = scan(
            &spec,
            &DepthMapCaster::new(&depth, &K).unwrap(),
            &mut Rng::new(1),
        );
        assert!(!points.is_empty());
        // Beams that hit are the forward ones; every hit is on the plane z = 3 at the mount height.
        for p in &points {
            assert!((p[2] - 3.0).abs() < 1e-5, "{p:?}");
            assert!((p[1] - 0.3).abs() < 1e-6, "{p:?}");
        }
        let sparse = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(1)).unwrap();
        // y = 0.3 at z = 3 projects to v = 30 + 50 * 0.1 = 35.
        for y in 0..H {
            for x in 0..W {
                let d = sparse.get(x, y);
                if d > 0.0 {
                    assert_eq!(y, 35);
                    assert!((d - 3.0).abs() < 1e-5);
                }
            }
        }
        assert!(sparse.count_valid() >= 70);
    }

    #[test]
    fn tilted_plane_depth_matches_analytic_surface() {
        // A slanted wall, stepped per pixel column: depth 4 + 0.02 * column.
        let mut depth = DepthMap::zeros(W, H);
        for y in 0..H {
            for x in 0..W {
                depth.set(x, y, 4.0 + 0.02 * x as f32);
            }
        }
        let spec = centred("");
        let sparse = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(3)).unwrap();
        assert!(sparse.count_valid() > 50);
        for x in 0..W {
            let d = sparse.get(x, 30);
            if d > 0.0 {
                // A stepped surface: the return is on the visible surface of its own pixel.
                assert!(
                    (d - depth.get(x, 30)).abs() <= 0.021,
                    "x {x}: {d} vs {}",
                    depth.get(x, 30)
                );
            }
        }
    }

    #[test]
    fn dropout_one_gives_nothing_and_seeds_are_deterministic() {
        let depth = plane_at(3.0);
        let none =
            simulate_from_depth(&centred("dropout=1"), &depth, &K, &mut Rng::new(1)).unwrap();
        assert_eq!(none.count_valid(), 0);
        let spec = centred("noise=0.05,dropout=0.3");
        let a = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(9)).unwrap();
        let b = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(9)).unwrap();
        let c = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(10)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        // About 70% of some 156 beams survive the dropout; the noise stays within 5 sigma.
        let n = a.count_valid();
        assert!((60..=130).contains(&n), "{n}");
        assert!(
            a.data()
                .iter()
                .filter(|&&d| d > 0.0)
                .all(|&d| (d - 3.0).abs() < 0.25)
        );
    }

    #[test]
    fn nothing_beyond_max_range() {
        let depth = plane_at(3.0);
        let sparse =
            simulate_from_depth(&centred("range=2.9"), &depth, &K, &mut Rng::new(1)).unwrap();
        // Only the oblique beams reach 3 m of depth: at range <= 2.9 none can.
        assert_eq!(sparse.count_valid(), 0);
        // Invalid pixels are free space: a map of zeros gives no returns.
        let empty = simulate_from_depth(&centred(""), &DepthMap::zeros(W, H), &K, &mut Rng::new(1))
            .unwrap();
        assert_eq!(empty.count_valid(), 0);
    }

    /// A near box (x in [-0.5, 0.5], z in [2, 2.4]) in front of a wall at z = 5, cast analytically
    /// in the beam plane; only what a level scan plane needs.
    struct BoxAndWall;
    impl RayCaster for BoxAndWall {
        fn cast(&self, o: [f32; 3], d: [f32; 3], max_range: f32) -> Option<f32> {
            let mut best = f32::INFINITY;
            if d[2] > 0.0 {
                best = (5.0 - o[2]) / d[2];
            }
            // Slab test of the box in x and z (infinite in y).
            let (mut lo, mut hi) = (0.0f32, f32::INFINITY);
            for (oi, di, a, b) in [(o[0], d[0], -0.5f32, 0.5f32), (o[2], d[2], 2.0, 2.4)] {
                if di.abs() < 1e-12 {
                    if oi < a || oi > b {
                        lo = f32::INFINITY;
                    }
                } else {
                    let (t0, t1) = ((a - oi) / di, (b - oi) / di);
                    lo = lo.max(t0.min(t1));
                    hi = hi.min(t0.max(t1));
                }
            }
            if lo <= hi && lo < best {
                best = lo;
            }
            (best <= max_range).then_some(best)
        }
    }

    fn box_and_wall_depth() -> DepthMap {
        let mut depth = DepthMap::zeros(W, H);
        for y in 0..H {
            for x in 0..W {
                // The camera sees the box face (z = 2) where |x_world| <= 0.5 at z = 2.
                let xn = (x as f32 - K.cx) / K.fx;
                depth.set(x, y, if (xn * 2.0).abs() <= 0.5 { 2.0 } else { 5.0 });
            }
        }
        depth
    }

    #[test]
    fn parallax_returns_hidden_from_the_camera_are_dropped() {
        let depth = box_and_wall_depth();
        // The LIDAR 0.6 m right of and 0.3 m below the camera sees the wall just right of the box
        // and the box's right side, which the camera's view of the box front hides. Being below
        // the camera, its plane projects onto different rows at the box (z = 2) and at the wall
        // (z = 5), so the hidden wall points are not simply overwritten by nearer box points.
        let spec = LidarSpec::parse("x=0.6,y=0.3").unwrap();
        let points = scan(&spec, &BoxAndWall, &mut Rng::new(1));
        let tol = Tolerance::for_spec(&spec);
        let without = project(&points, &K, W, H, None, tol).unwrap();
        let with = project(&points, &K, W, H, Some(&depth), tol).unwrap();
        let pixels = || (0..H).flat_map(|y| (0..W).map(move |x| (x, y)));
        let wall_behind_box = pixels()
            .filter(|&(x, y)| depth.get(x, y) == 2.0 && (without.get(x, y) - 5.0).abs() < 1e-4)
            .count();
        assert!(wall_behind_box >= 3, "{wall_behind_box}");
        let hidden = pixels()
            .filter(|&(x, y)| without.get(x, y) > depth.get(x, y) * 1.02)
            .count();
        // With the check, every return agrees with what the camera sees, and only the hidden ones
        // went.
        for (x, y) in pixels() {
            let d = with.get(x, y);
            if d > 0.0 {
                assert!(
                    (d - depth.get(x, y)).abs() < 1e-3,
                    "({x}, {y}): {d} vs {}",
                    depth.get(x, y)
                );
            }
        }
        assert_eq!(without.count_valid() - with.count_valid(), hidden);
        assert!(with.count_valid() > 30);

        // The depth-map caster gives the same verdict: no kept return disagrees with the map.
        let sim = simulate_from_depth(&spec, &depth, &K, &mut Rng::new(1)).unwrap();
        assert!(sim.count_valid() > 30, "{}", sim.count_valid());
        for (x, y) in pixels() {
            let d = sim.get(x, y);
            if d > 0.0 {
                assert!(
                    (d - depth.get(x, y)).abs() <= 0.02 * depth.get(x, y) + 1e-4,
                    "({x}, {y}): {d}"
                );
            }
        }
    }

    #[test]
    fn project_keeps_the_nearest_and_checks_sizes() {
        let pts = [
            [0.0, 0.0, 4.0],
            [0.0, 0.0, 2.0],
            [0.0, 0.0, 3.0],
            [0.0, 0.0, -1.0],
            [100.0, 0.0, 1.0],
        ];
        let tol = Tolerance {
            relative: 0.0,
            absolute: 0.0,
        };
        let d = project(&pts, &K, W, H, None, tol).unwrap();
        assert_eq!(d.count_valid(), 1);
        assert_eq!(d.get(40, 30), 2.0);
        assert!(project(&pts, &K, W, H, Some(&DepthMap::zeros(3, 3)), tol).is_err());
        let bad_k = Intrinsics { fx: 0.0, ..K };
        assert!(matches!(
            project(&pts, &bad_k, W, H, None, tol),
            Err(Error::Invalid(_))
        ));
        assert!(matches!(
            simulate_from_depth(
                &LidarSpec::indoor(),
                &plane_at(1.0),
                &bad_k,
                &mut Rng::new(0)
            ),
            Err(Error::Invalid(_))
        ));
    }
}
