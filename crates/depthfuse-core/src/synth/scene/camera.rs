//! The camera in the world frame (position, yaw, pitch, roll) and the view the renderer sees
//! from it (pose, intrinsics, image size).

use super::{V3, add, mul, sub};
use crate::image::Intrinsics;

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
