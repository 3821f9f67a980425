//! Ray casting against the surface of a dense depth map (a height field seen by the camera), and
//! the `lidar:` sparsifier's simulation built on it.

use super::scan::{NEAR, RayCaster, Tolerance, check_intrinsics, pixel_of, project, scan};
use super::spec::LidarSpec;
use crate::error::Result;
use crate::image::{DepthMap, Intrinsics};
use crate::rng::Rng;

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
    /// [`Error::Invalid`](crate::error::Error::Invalid) for intrinsics without finite positive
    /// focal lengths.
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
/// [`Error::Spec`](crate::error::Error::Spec) for an invalid spec,
/// [`Error::Invalid`](crate::error::Error::Invalid) for bad intrinsics.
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
