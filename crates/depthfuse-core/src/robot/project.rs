//! One laser scan of a scans file projected into a sparse depth PNG for one camera
//! (`depthfuse project`): the scan picked by index or time, the camera's calibration and the
//! laser-to-camera transform read from their YAML files.

use super::sequence::nearest;
use super::{CameraModel, Occlusion, ProjectionStats, Transform, project_scan, read_scans};
use crate::error::{Error, Result};
use std::path::Path;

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
pub fn project_file(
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
