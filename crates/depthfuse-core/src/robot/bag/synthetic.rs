//! Synthetic recordings: a camera panning in a rendered scene with its planar LIDAR, written as
//! a ROS 2 bag for tests and the demo.

use super::write::BagWriter;
use crate::error::{Error, Result};
use crate::robot::ros::{self, CameraInfo, Header, LaserScanMsg, MsgType, Stamp, TransformStamped};
use std::path::Path;

/// The topics of a synthetic bag.
pub mod synthetic_topics {
    /// Camera frames, `rgb8`.
    pub const IMAGE: &str = "/camera/image_raw";
    /// The camera's calibration, one per frame.
    pub const CAMERA_INFO: &str = "/camera/camera_info";
    /// The laser.
    pub const SCAN: &str = "/scan";
    /// The mounts.
    pub const TF_STATIC: &str = "/tf_static";
    /// The simulator's dense depth (`32FC1`, metres), for scoring.
    pub const GROUND_TRUTH: &str = "/synth/depth";
    /// The camera's optical frame.
    pub const OPTICAL_FRAME: &str = "camera_optical";
    /// The camera's body frame (REP 103 axes).
    pub const CAMERA_FRAME: &str = "camera_link";
    /// The laser's frame.
    pub const LASER_FRAME: &str = "laser";
}

/// What [`write_synthetic`] wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyntheticBag {
    /// Camera frames.
    pub images: usize,
    /// Laser scans.
    pub scans: usize,
}

/// Writes a synthetic recording as a ROS 2 bag: a camera panning in one scene of `cfg` at 30 Hz
/// for `seconds`, with its planar LIDAR at `lidar_hz` (its own clock, 11 ms out of phase with
/// the camera's), each scan cast in 360 degrees from the pose at its own time. The camera
/// sits in `camera_link` (REP 103 axes), its optical frame below it, the laser on its mount
/// offset, all in `/tf_static`; each frame has its CameraInfo and the simulator's dense depth
/// (`/synth/depth`, for scoring). Stamps start at 1000 s.
///
/// # Errors
/// An invalid config, a LIDAR that is not one full-turn plane, a rate outside 1-100 Hz, or a
/// failed write.
pub fn write_synthetic(
    cfg: &crate::synth::SynthConfig,
    seconds: f64,
    lidar_hz: f64,
    out: &Path,
) -> Result<SyntheticBag> {
    use crate::robot::sequence::LaserMount;
    use synthetic_topics as t;
    if !((1.0..=100.0).contains(&lidar_hz) && seconds > 0.0 && seconds <= 3600.0) {
        return Err(Error::Invalid(format!(
            "a synthetic bag needs a LIDAR rate of 1-100 Hz and 0-3600 s (got {lidar_hz} Hz, {seconds} s)"
        )));
    }
    let mount = LaserMount::of(cfg)?;
    let scene = cfg.scene_of(0);
    let (_, view0) = crate::synth::render_frame(cfg, 0)?;
    let pose_at = |time: f64| {
        // A slow pan, +-8 degrees over 4 s: motion between a frame and its scan, as on a robot.
        let mut camera = view0.camera;
        camera.yaw_deg += 8.0 * (std::f64::consts::TAU * time / 4.0).sin() as f32;
        camera
    };
    let start = 1000.0;
    let mut bag = BagWriter::create(out)?;
    // The optical frame in camera_link: z forward = x, x right = -y, y down = -z.
    let optical = crate::robot::Transform::new([0.0; 3], [-0.5, 0.5, -0.5, 0.5])?;
    let static_header = |frame: &str| Header {
        stamp: Stamp::from_secs(start),
        frame_id: frame.into(),
    };
    let tf = vec![
        TransformStamped {
            header: static_header(t::CAMERA_FRAME),
            child_frame_id: t::OPTICAL_FRAME.into(),
            transform: optical,
        },
        TransformStamped {
            header: static_header(t::CAMERA_FRAME),
            child_frame_id: t::LASER_FRAME.into(),
            transform: optical.compose(&mount.pose),
        },
    ];
    let start_ns = Stamp::from_secs(start).nanos();
    bag.write(
        t::TF_STATIC,
        MsgType::TfMessage,
        start_ns,
        &ros::encode_tf_message(&tf),
    )?;
    let frames = (seconds * 30.0).round().max(1.0) as usize;
    let scans = ((seconds - 0.011) * lidar_hz).floor().max(0.0) as usize + 1;
    // Both streams in time order, merged.
    let mut events: Vec<(f64, bool, usize)> = (0..frames)
        .map(|i| (i as f64 / 30.0, true, i))
        .chain((0..scans).map(|k| (0.011 + k as f64 / lidar_hz, false, k)))
        .collect();
    events.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (time, is_image, n) in events {
        let stamp = Stamp::from_secs(start + time);
        let camera = pose_at(time);
        let mut rng = crate::Rng::fork(
            cfg.seed ^ 0x0062_6167,
            (2 * n + usize::from(is_image)) as u64,
        );
        if is_image {
            let view = crate::synth::scene::View { camera, ..view0 };
            let f = scene.render(&view, None, cfg.sensor_noise, &mut rng)?;
            let header = Header {
                stamp,
                frame_id: t::OPTICAL_FRAME.into(),
            };
            let ns = stamp.nanos();
            let image = ros::Image::from_rgb(header.clone(), &f.rgb);
            bag.write(t::IMAGE, MsgType::Image, ns, &ros::encode_image(&image))?;
            let info = CameraInfo::pinhole(header.clone(), cfg.width, cfg.height, &view.intrinsics);
            bag.write(
                t::CAMERA_INFO,
                MsgType::CameraInfo,
                ns,
                &ros::encode_camera_info(&info),
            )?;
            let gt = ros::Image::from_depth(header, &f.depth);
            bag.write(t::GROUND_TRUTH, MsgType::Image, ns, &ros::encode_image(&gt))?;
        } else {
            let points = crate::lidar::scan(&cfg.lidar, &scene.caster(&camera), &mut rng);
            let scan = mount.scan(&points, stamp.secs());
            let msg = LaserScanMsg {
                header: Header {
                    stamp,
                    frame_id: t::LASER_FRAME.into(),
                },
                scan,
            };
            bag.write(
                t::SCAN,
                MsgType::LaserScan,
                stamp.nanos(),
                &ros::encode_laser_scan(&msg),
            )?;
        }
    }
    bag.finish()?;
    Ok(SyntheticBag {
        images: frames,
        scans,
    })
}
