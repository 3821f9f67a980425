//! Robot data as ROS defines it: planar laser scans (`sensor_msgs/msg/LaserScan`), camera
//! calibration (`sensor_msgs/msg/CameraInfo`, or a camera_info YAML as ROS's camera_calibration
//! writes it) and the laser-to-camera transform, and the projection of a scan into a sparse
//! depth image for the camera.
//!
//! Frames follow REP 103: a laser frame is x forward, y left, z up, its angles turning
//! counter-clockwise about z; a camera's optical frame is x right, y down, z forward. The
//! transform maps laser points into the optical frame: `p_camera = R p_laser + t` (what ROS's
//! tf gives for parent = the camera's optical frame, child = the laser).

pub mod bag;
pub mod pair;
pub mod project;
pub mod ros;
pub mod sequence;
pub mod yaml;

use crate::error::{Error, Result};
use crate::image::{DepthMap, Intrinsics};
use serde::{Deserialize, Serialize};
use std::path::Path;
use yaml::Doc;

/// One planar scan: the fields of `sensor_msgs/msg/LaserScan` depthfuse uses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LaserScan {
    /// Acquisition time, seconds (ROS `header.stamp`).
    pub stamp: f64,
    /// Angle of the first beam, radians.
    pub angle_min: f64,
    /// Angle between beams, radians (negative for a clockwise scan).
    pub angle_increment: f64,
    /// Returns nearer than this are invalid, metres.
    pub range_min: f64,
    /// Returns farther than this are invalid, metres.
    pub range_max: f64,
    /// Range of each beam, metres; NaN or infinite for no return.
    pub ranges: Vec<f32>,
    /// Intensities, if the sensor gives them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub intensities: Vec<f32>,
}

impl LaserScan {
    /// The valid returns as points in the laser frame (z = 0).
    pub fn points(&self) -> Vec<[f64; 3]> {
        self.ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| {
                let r = f64::from(**r);
                r.is_finite() && r >= self.range_min && r <= self.range_max && r > 0.0
            })
            .map(|(i, r)| {
                let a = self.angle_min + i as f64 * self.angle_increment;
                let r = f64::from(*r);
                [r * a.cos(), r * a.sin(), 0.0]
            })
            .collect()
    }

    /// Checks the fields: finite angles and ranges, `0 <= range_min <= range_max`, some beams.
    ///
    /// # Errors
    /// [`Error::Invalid`] naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |why: String| {
            Err(Error::Invalid(format!(
                "laser scan at {}: {why}",
                self.stamp
            )))
        };
        if !self.stamp.is_finite() {
            return Err(Error::Invalid(
                "laser scan: stamp is not a finite number".into(),
            ));
        }
        if !(self.angle_min.is_finite() && self.angle_increment.is_finite()) {
            return bad("angle_min and angle_increment must be finite".into());
        }
        if !(self.range_min.is_finite() && self.range_max.is_finite())
            || self.range_min < 0.0
            || self.range_min > self.range_max
        {
            return bad(format!(
                "range_min {} and range_max {} must be finite with 0 <= min <= max",
                self.range_min, self.range_max
            ));
        }
        if self.ranges.is_empty() {
            return bad("no ranges".into());
        }
        Ok(())
    }
}

/// The scans of a file with one JSON object per line (the [`LaserScan`] fields; `null`, `"inf"`
/// or `"nan"` in `ranges` for no return, as JSON has no infinity), in file order.
///
/// # Errors
/// An unreadable file, or a line that is not a valid scan, naming the file and the line.
pub fn read_scans(path: &Path) -> Result<Vec<LaserScan>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut scans = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let bad = |why: String| Error::format(path, format!("line {}: {why}", n + 1));
        let mut v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| bad(e.to_string()))?;
        // No return: null or a string; the network of a scan never uses the value.
        if let Some(ranges) = v.get_mut("ranges").and_then(|r| r.as_array_mut()) {
            for r in ranges.iter_mut().filter(|r| !r.is_number()) {
                *r = serde_json::Value::from(-1.0);
            }
        }
        let mut scan: LaserScan = serde_json::from_value(v).map_err(|e| bad(e.to_string()))?;
        for r in &mut scan.ranges {
            if *r < 0.0 {
                *r = f32::INFINITY;
            }
        }
        scan.validate().map_err(|e| bad(e.to_string()))?;
        scans.push(scan);
    }
    if scans.is_empty() {
        return Err(Error::format(path, "no scans"));
    }
    Ok(scans)
}

/// Lens distortion, as `sensor_msgs/msg/CameraInfo` names it.
#[derive(Clone, Debug, PartialEq)]
pub enum Distortion {
    /// No distortion (a rectified image).
    None,
    /// `plumb_bob` (Brown-Conrady): k1, k2, p1, p2, k3.
    PlumbBob([f64; 5]),
    /// `equidistant` (Kannala-Brandt fisheye): k1, k2, k3, k4.
    Equidistant([f64; 4]),
}

/// A calibrated camera: image size, intrinsics and distortion.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraModel {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// fx, fy, cx, cy of K.
    pub intrinsics: Intrinsics,
    /// The lens.
    pub distortion: Distortion,
}

impl CameraModel {
    /// Reads a camera_info YAML as ROS's camera_calibration writes it (`image_width`,
    /// `image_height`, `camera_matrix.data`, `distortion_model`, `distortion_coefficients.data`;
    /// rectification and projection matrices are not needed: depth goes on the raw image).
    ///
    /// # Errors
    /// An unreadable file, a missing field, a K without positive focal lengths, or an unknown
    /// distortion model, naming the file.
    pub fn read_yaml(path: &Path) -> Result<CameraModel> {
        let d = Doc::read(path)?;
        let size = |key: &str| -> Result<usize> {
            let v = d.number(key)?;
            if (1.0..=crate::image::MAX_SIDE as f64).contains(&v) && v.fract() == 0.0 {
                Ok(v as usize)
            } else {
                Err(Error::format(
                    path,
                    format!("`{key}` {v} is not an image size"),
                ))
            }
        };
        let (width, height) = (size("image_width")?, size("image_height")?);
        // Refused before a projection allocates an image of that size.
        crate::image::check_declared_size(width, height, path)?;
        let k = d.numbers("camera_matrix.data", Some(9))?;
        let model = if d.has("distortion_model") {
            d.scalar("distortion_model")?.to_string()
        } else {
            String::new()
        };
        let coeffs = if d.has("distortion_coefficients.data") {
            d.numbers("distortion_coefficients.data", None)?
        } else {
            Vec::new()
        };
        CameraModel::new(width, height, &k, &model, &coeffs)
            .map_err(|e| Error::format(path, e.to_string()))
    }

    /// A camera from CameraInfo's fields: the row-major K, the distortion model's name and its
    /// coefficients (`plumb_bob` takes 5, missing ones 0; `equidistant` 4; an empty name or
    /// all-zero coefficients mean none).
    ///
    /// # Errors
    /// [`Error::Invalid`] for a K without finite positive focal lengths, or an unknown model.
    pub fn new(width: usize, height: usize, k: &[f64], model: &str, d: &[f64]) -> Result<Self> {
        crate::image::check_declared_size(width, height, Path::new("camera"))?;
        let intrinsics = Intrinsics::from_matrix(&k.iter().map(|v| *v as f32).collect::<Vec<_>>())
            .ok_or_else(|| {
                Error::Invalid(format!(
                    "camera matrix {k:?}: fx, fy must be > 0 and all finite"
                ))
            })?;
        if d.iter().any(|v| !v.is_finite()) {
            return Err(Error::Invalid(format!(
                "distortion coefficients {d:?} must be finite"
            )));
        }
        let coeff = |i: usize| d.get(i).copied().unwrap_or(0.0);
        let distortion = if d.iter().all(|v| *v == 0.0) {
            Distortion::None
        } else {
            // rational_polynomial with its k4-k6 at 0 is plumb_bob.
            let beyond_zero = |n: usize| d.iter().skip(n).all(|v| *v == 0.0);
            match model {
                "plumb_bob" | "rational_polynomial" if beyond_zero(5) => {
                    Distortion::PlumbBob(std::array::from_fn(coeff))
                }
                "equidistant" | "fisheye" if beyond_zero(4) => {
                    Distortion::Equidistant(std::array::from_fn(coeff))
                }
                other => {
                    return Err(Error::Invalid(format!(
                        "distortion model `{other}` (with {} coefficients) is not supported: plumb_bob or equidistant",
                        d.len()
                    )));
                }
            }
        };
        Ok(CameraModel {
            width,
            height,
            intrinsics,
            distortion,
        })
    }

    /// The pixel (column, row) that shows the camera-frame point `p`, or None when it is behind
    /// the camera or outside the image. Pixel centres sit at whole coordinates.
    pub fn pixel(&self, p: [f64; 3]) -> Option<(usize, usize)> {
        if !(p[2] > 1e-6) {
            return None;
        }
        let (x, y) = (p[0] / p[2], p[1] / p[2]);
        let (xd, yd) = match &self.distortion {
            Distortion::None => (x, y),
            Distortion::PlumbBob([k1, k2, p1, p2, k3]) => {
                let r2 = x * x + y * y;
                let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
                (
                    x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                    y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
                )
            }
            Distortion::Equidistant([k1, k2, k3, k4]) => {
                let r = (x * x + y * y).sqrt();
                if r < 1e-12 {
                    (x, y)
                } else {
                    let t = r.atan();
                    let t2 = t * t;
                    let td = t * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))));
                    (x * td / r, y * td / r)
                }
            }
        };
        let k = &self.intrinsics;
        let u = (f64::from(k.fx) * xd + f64::from(k.cx) + 0.5).floor();
        let v = (f64::from(k.fy) * yd + f64::from(k.cy) + 0.5).floor();
        (u >= 0.0 && v >= 0.0 && u < self.width as f64 && v < self.height as f64)
            .then_some((u as usize, v as usize))
    }
}

/// A rigid transform `p_parent = R(q) p_child + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Translation, metres.
    pub translation: [f64; 3],
    /// Rotation as a unit quaternion (x, y, z, w).
    pub rotation: [f64; 4],
}

impl Transform {
    /// The identity.
    pub const IDENTITY: Transform = Transform {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };

    /// A transform from a translation and a quaternion (x, y, z, w), normalised.
    ///
    /// # Errors
    /// [`Error::Invalid`] for non-finite values or a zero quaternion.
    pub fn new(translation: [f64; 3], rotation: [f64; 4]) -> Result<Self> {
        // Scaled by its largest component first: the squares of 1e200 overflow (found by the
        // fuzzer: such a quaternion normalised to all zeros).
        let largest = rotation.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let scaled = rotation.map(|v| v / largest);
        let norm = scaled.iter().map(|v| v * v).sum::<f64>().sqrt();
        if translation.iter().chain(&rotation).any(|v| !v.is_finite()) || !(largest > 1e-12) {
            return Err(Error::Invalid(format!(
                "transform: translation {translation:?} and quaternion {rotation:?} must be finite, the quaternion non-zero"
            )));
        }
        Ok(Transform {
            translation,
            rotation: scaled.map(|v| v / norm),
        })
    }

    /// Reads the laser-to-camera transform from a small YAML: `translation: [x, y, z]` and
    /// `rotation: [x, y, z, w]` (or each as a block mapping with keys x, y, z(, w), as ROS
    /// prints a `geometry_msgs/Transform`), mapping laser points into the camera's optical frame.
    ///
    /// # Errors
    /// An unreadable file, missing or non-finite fields, naming the file.
    pub fn read_yaml(path: &Path) -> Result<Transform> {
        let d = Doc::read(path)?;
        let vector = |key: &str, names: &[&str]| -> Result<Vec<f64>> {
            if d.has(key) {
                d.numbers(key, Some(names.len()))
            } else {
                names
                    .iter()
                    .map(|n| d.number(&format!("{key}.{n}")))
                    .collect()
            }
        };
        let t = vector("translation", &["x", "y", "z"])?;
        let q = vector("rotation", &["x", "y", "z", "w"])?;
        Transform::new([t[0], t[1], t[2]], [q[0], q[1], q[2], q[3]])
            .map_err(|e| Error::format(path, e.to_string()))
    }

    /// `self` after `other`: the transform `p -> self.apply(other.apply(p))` (for poses,
    /// `A_in_B.compose(C_in_A)` is `C_in_B`).
    pub fn compose(&self, other: &Transform) -> Transform {
        let [x1, y1, z1, w1] = self.rotation;
        let [x2, y2, z2, w2] = other.rotation;
        let q = [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ];
        Transform {
            translation: self.apply(other.translation),
            rotation: q,
        }
    }

    /// The inverse: `p_child = R^T (p_parent - t)`.
    pub fn inverse(&self) -> Transform {
        let [x, y, z, w] = self.rotation;
        let r = Transform {
            translation: [0.0; 3],
            rotation: [-x, -y, -z, w],
        };
        let t = r.apply(self.translation);
        Transform {
            translation: [-t[0], -t[1], -t[2]],
            rotation: r.rotation,
        }
    }

    /// `R p + t`.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let [x, y, z, w] = self.rotation;
        // v' = v + 2w (u x v) + 2 u x (u x v), u = (x, y, z).
        let u = [x, y, z];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let c1 = cross(u, p);
        let c2 = cross(u, c1);
        std::array::from_fn(|i| p[i] + 2.0 * w * c1[i] + 2.0 * c2[i] + self.translation[i])
    }
}

/// How a projection drops returns the camera cannot see.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Occlusion {
    /// Window radius, pixels, in which a nearer return hides a farther one (0 = off).
    pub radius: usize,
    /// A return is hidden when it lies this fraction behind the nearest return in its window...
    pub relative: f64,
    /// ...plus this many metres.
    pub absolute: f64,
}

impl Default for Occlusion {
    /// Radius 1 px (a 3x3 window), 5% + 10 cm. A wider window also drops returns the camera does
    /// see, beside slanted surfaces: at radius 2, 4.4% of the simulator's visible returns on
    /// 160x120 rooms were dropped, at radius 1 under 1% (the test below).
    fn default() -> Self {
        Occlusion {
            radius: 1,
            relative: 0.05,
            absolute: 0.1,
        }
    }
}

/// What a projection did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProjectionStats {
    /// Valid returns in the scan.
    pub returns: usize,
    /// Returns behind the camera or outside the image.
    pub outside: usize,
    /// Returns hidden from the camera by a nearer one (parallax between the two sensors).
    pub occluded: usize,
    /// Pixels with depth in the output.
    pub pixels: usize,
}

/// Projects `scan` into a sparse depth image (metres along the optical axis, 0 = none) for
/// `camera`, the laser sitting at `laser_to_camera`. Returns behind the camera or outside the
/// image are dropped; where two land on one pixel the nearer is kept; a return with a nearer one
/// within `occlusion.radius` pixels, by more than the tolerance, is dropped: the LIDAR, mounted
/// apart from the camera, sees past an edge the camera cannot.
///
/// # Errors
/// An invalid scan, or a scan none of whose returns lands in the image (the error says why:
/// no valid range at all, or every return outside).
pub fn project_scan(
    scan: &LaserScan,
    camera: &CameraModel,
    laser_to_camera: &Transform,
    occlusion: Occlusion,
) -> Result<(DepthMap, ProjectionStats)> {
    scan.validate()?;
    let points = scan.points();
    let mut stats = ProjectionStats {
        returns: points.len(),
        ..Default::default()
    };
    if points.is_empty() {
        return Err(Error::Invalid(format!(
            "laser scan at {}: no valid return (all {} ranges are inf, NaN or outside [{}, {}] m)",
            scan.stamp,
            scan.ranges.len(),
            scan.range_min,
            scan.range_max
        )));
    }
    let (w, h) = (camera.width, camera.height);
    let mut hits: Vec<(usize, usize, f64)> = Vec::with_capacity(points.len());
    for p in points {
        let c = laser_to_camera.apply(p);
        match camera.pixel(c) {
            Some((x, y)) => hits.push((x, y, c[2])),
            None => stats.outside += 1,
        }
    }
    let mut nearest = vec![f64::INFINITY; w * h];
    for &(x, y, z) in &hits {
        let n = &mut nearest[y * w + x];
        *n = n.min(z);
    }
    let mut out = DepthMap::zeros(w, h);
    let r = occlusion.radius;
    for &(x, y, z) in &hits {
        if r > 0 {
            let mut front = f64::INFINITY;
            for yy in y.saturating_sub(r)..=(y + r).min(h - 1) {
                for xx in x.saturating_sub(r)..=(x + r).min(w - 1) {
                    front = front.min(nearest[yy * w + xx]);
                }
            }
            if z > front * (1.0 + occlusion.relative) + occlusion.absolute {
                stats.occluded += 1;
                continue;
            }
        }
        let cur = out.get(x, y);
        if cur == 0.0 || (z as f32) < cur {
            out.set(x, y, z as f32);
        }
    }
    stats.pixels = out.count_valid();
    if stats.pixels == 0 {
        return Err(Error::Invalid(format!(
            "laser scan at {}: none of its {} returns lands in the {w}x{h} image ({} behind the camera or outside it); check the laser-to-camera transform",
            scan.stamp, stats.returns, stats.outside
        )));
    }
    Ok((out, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> CameraModel {
        CameraModel::new(
            64,
            48,
            &[50.0, 0.0, 31.5, 0.0, 50.0, 23.5, 0.0, 0.0, 1.0],
            "",
            &[],
        )
        .unwrap()
    }

    /// A level laser 10 cm below the camera, looking forward: laser (x fwd, y left, z up) to
    /// optical (x right, y down, z fwd) is x_c = -y_l, y_c = -z_l + 0.1, z_c = x_l.
    fn below() -> Transform {
        // R = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]: quaternion (0.5, -0.5, 0.5, 0.5), the inverse of
        // the well-known camera_link -> camera_optical_frame rotation (-0.5, 0.5, -0.5, 0.5).
        Transform::new([0.0, 0.1, 0.0], [0.5, -0.5, 0.5, 0.5]).unwrap()
    }

    fn scan(ranges: Vec<f32>, angle_min: f64, inc: f64) -> LaserScan {
        LaserScan {
            stamp: 1.0,
            angle_min,
            angle_increment: inc,
            range_min: 0.1,
            range_max: 30.0,
            ranges,
            intensities: vec![],
        }
    }

    #[test]
    fn the_rep103_rotation_maps_laser_axes_to_optical_axes() {
        let t = below();
        let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        // Forward -> +z, left -> -x, up -> -y, each plus the 10 cm drop in y.
        assert!(close(t.apply([1.0, 0.0, 0.0]), [0.0, 0.1, 1.0]));
        assert!(close(t.apply([0.0, 1.0, 0.0]), [-1.0, 0.1, 0.0]));
        assert!(close(t.apply([0.0, 0.0, 1.0]), [0.0, -0.9, 0.0]));
        assert!(Transform::new([0.0; 3], [0.0; 4]).is_err());
        // A quaternion whose squares overflow still normalises (a fuzz finding).
        let big = Transform::new([0.0; 3], [0.0, 0.0, 0.0, 1e200]).unwrap();
        assert_eq!(big.rotation, [0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn a_beam_lands_where_the_pinhole_puts_it_and_the_nearer_return_wins() {
        // Beam 0 straight ahead at 2 m: camera point (0, 0.1, 2) -> column 31.5 + 0.5 -> 32,
        // row 23.5 + 50 * 0.05 + 0.5 = 26.5 -> 26. Beam 1 at +10 deg (left) at 4 m.
        let s = scan(
            vec![2.0, 4.0, f32::INFINITY, f32::NAN, 0.05],
            0.0,
            10f64.to_radians(),
        );
        let (d, stats) = project_scan(&s, &camera(), &below(), Occlusion::default()).unwrap();
        assert_eq!(d.get(32, 26), 2.0);
        let a = 10f64.to_radians();
        let (xc, zc) = (-4.0 * a.sin(), 4.0 * a.cos());
        let u = (50.0 * xc / zc + 31.5 + 0.5).floor() as usize;
        let v = (50.0 * 0.1 / zc + 23.5 + 0.5).floor() as usize;
        assert!((d.get(u, v) as f64 - zc).abs() < 1e-5);
        assert_eq!(
            stats,
            ProjectionStats {
                returns: 2,
                outside: 0,
                occluded: 0,
                pixels: 2
            }
        );
        // Two returns on one pixel: the nearer is kept (no occlusion window, so both count).
        // Rows: 23.5 + 50 * 0.1 / z + 0.5 is 25.67 and 25.72: row 25 both.
        let two = scan(vec![3.0, 2.9], 0.0, -1e-5);
        let off = Occlusion {
            radius: 0,
            ..Occlusion::default()
        };
        let (d, _) = project_scan(&two, &camera(), &below(), off).unwrap();
        assert_eq!((d.get(32, 25), d.count_valid()), (2.9, 1));
    }

    #[test]
    fn returns_behind_or_outside_are_dropped_and_an_all_inf_scan_is_an_error() {
        // 180 deg: behind the camera; 40 deg: outside a 64 px image at f = 50 (half-fov 32.6).
        let s = scan(vec![2.0, 2.0], 40f64.to_radians(), 140f64.to_radians());
        let e = project_scan(&s, &camera(), &below(), Occlusion::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("none of its 2 returns") && e.contains("transform"),
            "{e}"
        );
        let inf = scan(vec![f32::INFINITY; 5], 0.0, 0.01);
        let e = project_scan(&inf, &camera(), &below(), Occlusion::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("no valid return") && e.contains("all 5"), "{e}");
    }

    #[test]
    fn a_far_return_beside_a_near_one_is_occluded() {
        // Two beams 1 pixel apart: 2 m at (32, 26) and 2.6 m at (31, 25). The camera cannot see
        // the far surface right beside the near edge (the LIDAR, 10 cm lower, does).
        let step = (1.0f64 / 50.0).atan();
        let s = scan(vec![2.0, 2.6], 0.0, step);
        let (d, stats) = project_scan(&s, &camera(), &below(), Occlusion::default()).unwrap();
        assert_eq!((stats.occluded, d.count_valid()), (1, 1));
        let off = Occlusion {
            radius: 0,
            ..Occlusion::default()
        };
        assert_eq!(
            project_scan(&s, &camera(), &below(), off)
                .unwrap()
                .0
                .count_valid(),
            2
        );
    }

    #[test]
    fn distortion_moves_points_as_the_models_say() {
        let k = [100.0, 0.0, 50.0, 0.0, 100.0, 50.0, 0.0, 0.0, 1.0];
        let pin = CameraModel::new(101, 101, &k, "plumb_bob", &[0.0; 5]).unwrap();
        assert_eq!(pin.distortion, Distortion::None);
        // x = 0.3 on the axis row: plumb_bob k1 = 0.1 gives 0.3 (1 + 0.1 * 0.09) = 0.3027.
        let bob = CameraModel::new(101, 101, &k, "plumb_bob", &[0.1, 0.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(pin.pixel([0.3, 0.0, 1.0]), Some((80, 50)));
        assert_eq!(bob.pixel([0.3, 0.0, 1.0]), Some((80, 50)));
        assert_eq!(bob.pixel([0.4, 0.0, 1.0]), Some((91, 50))); // 0.4064 -> 90.64 + 0.5
        // equidistant: theta = atan(0.4) = 0.38051; k1 = 0.1: 0.38051 (1 + 0.1 * 0.14479) = 0.38602.
        let fish = CameraModel::new(101, 101, &k, "equidistant", &[0.1, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(fish.pixel([0.4, 0.0, 1.0]), Some((89, 50))); // 88.60 + 0.5
        assert!(CameraModel::new(10, 10, &k, "kannala", &[0.1]).is_err());
        assert!(CameraModel::new(10, 10, &[0.0; 9], "", &[]).is_err());
        // A declared size a projection could not allocate is refused.
        assert!(CameraModel::new(30000, 30000, &k, "", &[]).is_err());
    }

    #[test]
    fn scan_files_and_calibration_yaml_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let scans = dir.path().join("scans.jsonl");
        std::fs::write(
            &scans,
            "{\"stamp\": 1.5, \"angle_min\": -1.0, \"angle_increment\": 0.5, \"range_min\": 0.1, \"range_max\": 10, \"ranges\": [1.0, null, \"inf\", 2.0]}\n\n",
        )
        .unwrap();
        let s = read_scans(&scans).unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].points().len(), 2);
        std::fs::write(&scans, "{\"stamp\": 1.5}\n").unwrap();
        let e = read_scans(&scans).unwrap_err().to_string();
        assert!(e.contains("scans.jsonl") && e.contains("line 1"), "{e}");
        let cam = dir.path().join("cam.yaml");
        std::fs::write(
            &cam,
            "image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [525, 0, 319.5, 0, 525, 239.5, 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.1, 0, 0, 0, 0]\n",
        )
        .unwrap();
        let c = CameraModel::read_yaml(&cam).unwrap();
        assert_eq!((c.width, c.height, c.intrinsics.fx), (640, 480, 525.0));
        assert_eq!(
            c.distortion,
            Distortion::PlumbBob([0.1, 0.0, 0.0, 0.0, 0.0])
        );
        let tf = dir.path().join("tf.yaml");
        std::fs::write(
            &tf,
            "translation:\n  x: 0\n  y: 0.1\n  z: 0\nrotation: [0.5, -0.5, 0.5, 0.5]\n",
        )
        .unwrap();
        assert_eq!(Transform::read_yaml(&tf).unwrap(), below());
        std::fs::write(&tf, "translation: [0, 0.1]\nrotation: [0, 0, 0, 1]\n").unwrap();
        let e = Transform::read_yaml(&tf).unwrap_err().to_string();
        assert!(e.contains("tf.yaml") && e.contains("translation"), "{e}");
    }

    #[test]
    fn a_simulated_scan_projects_where_the_simulator_puts_its_points() {
        use crate::lidar::{self, DepthMapCaster, LidarSpec, Tolerance};
        use crate::synth::{SceneKind, SynthConfig, try_render};
        // The simulator's LIDAR cast on synthetic rooms (against their dense depth), projected
        // by the simulator with its dense-depth occlusion test, against the same returns
        // written as a LaserScan and projected by the robot path.
        let spec = LidarSpec::indoor(); // 360 deg, 0.5 deg steps, 10 cm below the camera
        let plane = spec.planes[0].clone();
        let (mut found, mut total) = (0, 0);
        for i in 0..4 {
            let s = try_render(&SynthConfig::new(SceneKind::Indoor, 160, 120, 4), i).unwrap();
            let (w, h, k) = (s.depth.width(), s.depth.height(), s.intrinsics);
            let points = lidar::scan(
                &spec,
                &DepthMapCaster::new(&s.depth, &k).unwrap(),
                &mut crate::Rng::new(1),
            );
            let sim = lidar::project(
                &points,
                &k,
                w,
                h,
                Some(&s.depth),
                Tolerance::for_spec(&spec),
            )
            .unwrap();
            // Beam a (deg, + = right in the camera) is laser angle -a: angle_min 180 deg,
            // increment -0.5 deg.
            let n = plane.beam_count();
            let mut ranges = vec![f32::INFINITY; n];
            for p in &points {
                let d = [
                    p[0] - plane.offset[0],
                    p[1] - plane.offset[1],
                    p[2] - plane.offset[2],
                ];
                let a = f64::from(d[0]).atan2(f64::from(d[2])).to_degrees();
                let beam = (((a + 180.0) / 0.5).round() as usize) % n;
                ranges[beam] = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            }
            let scan = LaserScan {
                stamp: 0.0,
                angle_min: std::f64::consts::PI,
                angle_increment: -0.5f64.to_radians(),
                range_min: 0.0,
                range_max: 12.0,
                ranges,
                intensities: vec![],
            };
            let camera = CameraModel {
                width: w,
                height: h,
                intrinsics: k,
                distortion: Distortion::None,
            };
            let (ours, _) = project_scan(&scan, &camera, &below(), Occlusion::default()).unwrap();
            for y in 0..h {
                for x in 0..w {
                    let z = sim.get(x, y);
                    if z == 0.0 {
                        continue;
                    }
                    total += 1;
                    let near = (y.saturating_sub(1)..=(y + 1).min(h - 1)).any(|yy| {
                        (x.saturating_sub(1)..=(x + 1).min(w - 1))
                            .any(|xx| (ours.get(xx, yy) - z).abs() <= 0.01)
                    });
                    found += usize::from(near);
                }
            }
        }
        assert!(total > 100, "{total}");
        assert!(found as f64 >= 0.99 * total as f64, "{found} of {total}");
    }
}
