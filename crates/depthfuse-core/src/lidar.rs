//! The planar LIDAR model shared by the `lidar:` sparsifier and the scene generator.
//! (Interface fixed; bodies being written.)

use crate::error::Result;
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

impl LidarSpec {
    /// Parses the part of a `lidar:...` spec after `lidar:` (may be empty for the default).
    pub fn parse(spec: &str) -> Result<Self> {
        let _ = spec;
        unimplemented!("being written")
    }
}

/// Simulates the LIDAR against the surface of a dense depth map and projects the returns into the
/// camera with the occlusion check: the sparse depth image of the `lidar:` sparsifier.
pub fn simulate_from_depth(spec: &LidarSpec, depth: &DepthMap, intrinsics: &Intrinsics, rng: &mut Rng) -> Result<DepthMap> {
    let _ = (spec, depth, intrinsics, rng);
    unimplemented!("being written")
}
