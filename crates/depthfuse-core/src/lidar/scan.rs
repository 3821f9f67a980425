//! Firing a LIDAR's beams at anything a ray can be cast against, and projecting the returns
//! into the camera with the occlusion check against its dense depth.

use super::spec::LidarSpec;
use crate::error::{Error, Result};
use crate::image::{DepthMap, Intrinsics};
use crate::rng::Rng;

/// Something a beam can be cast against.
pub trait RayCaster {
    /// Distance along the unit direction `dir` from `origin` (camera frame) to the first surface,
    /// if one lies within `max_range`.
    fn cast(&self, origin: [f32; 3], dir: [f32; 3], max_range: f32) -> Option<f32>;
}

/// Points closer to the camera plane than this (metres) are not projected.
pub(super) const NEAR: f32 = 1e-2;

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
pub(super) fn pixel_of(
    k: &Intrinsics,
    width: usize,
    height: usize,
    p: [f32; 3],
) -> Option<(usize, usize)> {
    if !(p[2] > NEAR) {
        return None;
    }
    let u = (k.fx * p[0] / p[2] + k.cx + 0.5).floor();
    let v = (k.fy * p[1] / p[2] + k.cy + 0.5).floor();
    (u >= 0.0 && v >= 0.0 && u < width as f32 && v < height as f32)
        .then_some((u as usize, v as usize))
}

pub(super) fn check_intrinsics(k: &Intrinsics) -> Result<()> {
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
