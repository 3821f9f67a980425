//! `depthfuse project`: one laser scan into a sparse depth PNG for one camera image, with the
//! camera's calibration and the laser-to-camera transform ([`depthfuse_core::robot`]).

use crate::error::{Error, Result};
use clap::Args;
use depthfuse_core::robot::sequence::nearest;
use depthfuse_core::robot::{
    CameraModel, Occlusion, ProjectionStats, Transform, project_scan, read_scans,
};
use std::path::{Path, PathBuf};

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
        let st = project_command(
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

/// Which scan of a scans file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pick {
    /// The scan at this line (0-based, blank lines skipped).
    Index(usize),
    /// The scan nearest this time (seconds), within `max_dt`.
    Stamp {
        /// The time.
        at: f64,
        /// The largest time difference accepted, seconds.
        max_dt: f64,
    },
}

/// Projects the picked scan of `scans` for the camera of `camera_info` (YAML) with the laser at
/// `transform` (YAML) and writes the sparse depth PNG16 (value/256 m) to `out`. Returns what the
/// projection did.
///
/// # Errors
/// Unreadable or invalid inputs, no scan within `max_dt`, or a scan that lands nowhere in the
/// image, naming the file.
pub fn project_command(
    scans: &Path,
    pick: Pick,
    camera_info: &Path,
    transform: &Path,
    occlusion: Occlusion,
    out: &Path,
) -> Result<ProjectionStats> {
    let camera = CameraModel::read_yaml(camera_info)?;
    let tf = Transform::read_yaml(transform)?;
    let all = read_scans(scans)?;
    let scan = match pick {
        Pick::Index(i) => all.get(i).ok_or_else(|| {
            Error::Invalid(format!(
                "{}: no scan {i} (it holds {})",
                scans.display(),
                all.len()
            ))
        })?,
        Pick::Stamp { at, max_dt } => {
            let stamps: Vec<f64> = all.iter().map(|s| s.stamp).collect();
            let mut order: Vec<usize> = (0..all.len()).collect();
            order.sort_by(|a, b| stamps[*a].total_cmp(&stamps[*b]));
            let sorted: Vec<f64> = order.iter().map(|&i| stamps[i]).collect();
            let (j, dt) = nearest(&sorted, at);
            if dt > max_dt {
                return Err(Error::Invalid(format!(
                    "{}: no scan within {:.0} ms of {at} (the nearest is {:.0} ms away)",
                    scans.display(),
                    max_dt * 1e3,
                    dt * 1e3
                )));
            }
            &all[order[j]]
        }
    };
    let (depth, stats) = project_scan(scan, &camera, &tf, occlusion)
        .map_err(|e| Error::Invalid(format!("{}: {e}", scans.display())))?;
    depth.write_png16(out)?;
    Ok(stats)
}
