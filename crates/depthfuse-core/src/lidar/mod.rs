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
//!
//! The subjects, one file each: the LIDAR's description and its spec syntax (`spec`), firing
//! the beams and projecting the returns into the camera (`scan`), and ray casting against a
//! dense depth map for the `lidar:` sparsifier (`depth_caster`).

mod depth_caster;
mod scan;
mod spec;

pub use depth_caster::{DepthMapCaster, simulate_from_depth};
pub use scan::{RayCaster, Tolerance, beams_in_view, count_visible, project, scan};
pub use spec::{LidarSpec, ScanPlane};

#[cfg(test)]
mod tests;
