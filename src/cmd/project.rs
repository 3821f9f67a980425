//! `depthfuse project`: one laser scan into a sparse depth PNG for one camera image, with the
//! camera's calibration and the laser-to-camera transform
//! ([`depthfuse_core::robot::project`]).

use clap::Args;
use depthfuse_core::robot::Occlusion;
use depthfuse_core::robot::project::{Pick, project_file};
use std::path::PathBuf;

/// Flags of `depthfuse project`.
#[derive(Args)]
pub struct ProjectArgs {
    /// Scans file: one JSON object per line with the LaserScan fields (stamp in seconds,
    /// angle_min, angle_increment, range_min, range_max, ranges; null or "inf" for no return).
    #[arg(long)]
    scans: PathBuf,
    /// The scan at this line (0-based).
    #[arg(long, conflicts_with = "stamp")]
    index: Option<usize>,
    /// The scan nearest this time (seconds).
    #[arg(long)]
    stamp: Option<f64>,
    /// With --stamp: the largest time difference accepted, seconds.
    #[arg(long, default_value_t = 0.05)]
    max_dt: f64,
    /// Camera calibration: a camera_info YAML as ROS's camera_calibration writes it.
    #[arg(long)]
    camera_info: PathBuf,
    /// The laser's pose in the camera's optical frame (translation: [x, y, z], rotation:
    /// [x, y, z, w]): p_camera = R p_laser + t.
    #[arg(long)]
    transform: PathBuf,
    /// Radius in pixels within which a nearer return hides a farther one (parallax; 0 = off).
    #[arg(long, default_value_t = 1)]
    occlusion_radius: usize,
    /// The sparse depth PNG16 (value/256 m, 0 = none), at the camera's size.
    #[arg(long)]
    out: PathBuf,
}

impl ProjectArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        let pick = match (self.index, self.stamp) {
            (Some(i), _) => Pick::Index(i),
            (None, Some(t)) => Pick::Stamp {
                at: t,
                max_dt: self.max_dt,
            },
            (None, None) => Pick::Index(0),
        };
        let occlusion = Occlusion {
            radius: self.occlusion_radius,
            ..Default::default()
        };
        let st = project_file(
            &self.scans,
            pick,
            &self.camera_info,
            &self.transform,
            occlusion,
            &self.out,
        )?;
        println!(
            "{} returns: {} outside the image, {} occluded; {} pixels -> {}",
            st.returns,
            st.outside,
            st.occluded,
            st.pixels,
            self.out.display()
        );
        Ok(())
    }
}
