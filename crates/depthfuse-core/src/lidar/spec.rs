//! The LIDAR's description: scan planes posed in the camera frame, the presets, and the spec
//! syntax of `lidar:` (parsed and printed back; see `docs/lidar.md`).

use std::fmt;

use crate::error::{Error, Result};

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
    pub(super) fn validate(&self, spec: &str) -> Result<()> {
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
