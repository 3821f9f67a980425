//! A recorded sequence as plain files, for robots without ROS:
//!
//! ```text
//! DIR/images/STAMP.png        camera frames, named by their time in seconds (1702650000.033.png)
//! DIR/scans.jsonl             the laser scans, one JSON object per line (robot::LaserScan)
//! DIR/camera_info.yaml        the camera's calibration (camera_calibration's YAML)
//! DIR/laser_to_camera.yaml    the laser's pose in the camera's optical frame
//! ```
//!
//! Each image is paired with the scan nearest to it in time, within a tolerance.

use super::{CameraModel, LaserScan, Transform, read_scans};
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// The files of a sequence folder.
pub const IMAGES: &str = "images";
/// The scans file.
pub const SCANS: &str = "scans.jsonl";
/// The camera calibration.
pub const CAMERA_INFO: &str = "camera_info.yaml";
/// The laser-to-camera transform.
pub const LASER_TO_CAMERA: &str = "laser_to_camera.yaml";

/// A sequence folder, read.
pub struct Sequence {
    /// The folder.
    pub root: PathBuf,
    /// Camera frames (stamp in seconds, file), in time order.
    pub images: Vec<(f64, PathBuf)>,
    /// Scans in time order.
    pub scans: Vec<LaserScan>,
    /// The camera.
    pub camera: CameraModel,
    /// Where the laser sits.
    pub laser_to_camera: Transform,
}

impl Sequence {
    /// Reads the folder's calibration, scans and image list (not the images).
    ///
    /// # Errors
    /// A missing or unreadable part, an image whose name is not a time, or no images, naming
    /// the file.
    pub fn open(root: &Path) -> Result<Sequence> {
        let camera = CameraModel::read_yaml(&root.join(CAMERA_INFO))?;
        let laser_to_camera = Transform::read_yaml(&root.join(LASER_TO_CAMERA))?;
        let mut scans = read_scans(&root.join(SCANS))?;
        scans.sort_by(|a, b| a.stamp.total_cmp(&b.stamp));
        let dir = root.join(IMAGES);
        let entries = std::fs::read_dir(&dir).map_err(|e| Error::io(&dir, e))?;
        let mut images = Vec::new();
        for entry in entries {
            let path = entry.map_err(|e| Error::io(&dir, e))?.path();
            if path.extension().and_then(|e| e.to_str()) != Some("png") {
                continue;
            }
            let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
            let stamp = stem
                .parse::<f64>()
                .ok()
                .filter(|t| t.is_finite())
                .ok_or_else(|| {
                    Error::format(
                        &path,
                        "the name is not a time in seconds (e.g. 1702650000.033.png)",
                    )
                })?;
            images.push((stamp, path));
        }
        if images.is_empty() {
            return Err(Error::format(&dir, "no .png images"));
        }
        images.sort_by(|a, b| a.0.total_cmp(&b.0));
        Ok(Sequence {
            root: root.to_path_buf(),
            images,
            scans,
            camera,
            laser_to_camera,
        })
    }

    /// The index of the scan nearest in time to `stamp` and the time between them, seconds.
    pub fn nearest_scan(&self, stamp: f64) -> (usize, f64) {
        nearest(
            &self.scans.iter().map(|s| s.stamp).collect::<Vec<_>>(),
            stamp,
        )
    }
}

/// The index of the value of sorted, non-empty `stamps` nearest to `t`, and the distance.
pub fn nearest(stamps: &[f64], t: f64) -> (usize, f64) {
    let i = stamps.partition_point(|s| *s < t);
    [i.checked_sub(1), (i < stamps.len()).then_some(i)]
        .into_iter()
        .flatten()
        .map(|j| (j, (stamps[j] - t).abs()))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((0, f64::INFINITY))
}

/// Writes `count` synthetic frames of `cfg` as a sequence folder at `out`: camera frames at
/// 30 Hz (stamps from 1000 s), each with the scan of its planar LIDAR (cast against the frame's
/// dense depth) 13 ms later, the camera's calibration and the laser's mount. The LIDAR must be
/// one full-turn plane (as both presets are). Returns the number of frames written.
///
/// # Errors
/// An invalid config, a LIDAR that is not one full-turn plane, or a failed write.
pub fn write_synthetic(cfg: &crate::synth::SynthConfig, count: usize, out: &Path) -> Result<usize> {
    use crate::lidar::{self, DepthMapCaster};
    let mount = LaserMount::of(cfg)?;
    let images = out.join(IMAGES);
    std::fs::create_dir_all(&images).map_err(|e| Error::io(&images, e))?;
    let mut scans = String::new();
    let mut intrinsics = None;
    for i in 0..count {
        let s = crate::synth::try_render(cfg, i)?;
        let stamp = 1000.0 + i as f64 / 30.0;
        s.rgb.write_png(&images.join(format!("{stamp:.3}.png")))?;
        let caster = DepthMapCaster::new(&s.depth, &s.intrinsics)?;
        let points = lidar::scan(
            &cfg.lidar,
            &caster,
            &mut crate::Rng::fork(cfg.seed, i as u64),
        );
        let scan = mount.scan(&points, ((stamp + 0.013) * 1e3).round() / 1e3);
        let mut line = serde_json::to_value(&scan).expect("a scan serialises");
        // JSON has no infinity: no return is null.
        if let Some(r) = line.get_mut("ranges").and_then(|r| r.as_array_mut()) {
            for v in r
                .iter_mut()
                .filter(|v| v.as_f64().is_none_or(|x| !x.is_finite()))
            {
                *v = serde_json::Value::Null;
            }
        }
        scans.push_str(&line.to_string());
        scans.push('\n');
        intrinsics = Some(s.intrinsics);
    }
    let k =
        intrinsics.ok_or_else(|| Error::Invalid("a sequence needs at least one frame".into()))?;
    crate::image::write_atomic(&out.join(SCANS), scans.as_bytes())?;
    let camera_info = format!(
        "image_width: {}\nimage_height: {}\ncamera_name: depthfuse_synthetic\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}, 0, {}, 0, {}, {}, 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n",
        cfg.width, cfg.height, k.fx, k.cx, k.fy, k.cy
    );
    crate::image::write_atomic(&out.join(CAMERA_INFO), camera_info.as_bytes())?;
    write_laser_to_camera(cfg, &out.join(LASER_TO_CAMERA))?;
    Ok(count)
}

/// Writes where the simulated LIDAR of `cfg` sits in the camera's optical frame, as the
/// `laser_to_camera.yaml` that `project`, `--sequence` and `ros --transform` read.
///
/// # Errors
/// A LIDAR that is not one full-turn plane, or a failed write.
pub fn write_laser_to_camera(cfg: &crate::synth::SynthConfig, path: &Path) -> Result<()> {
    let mount = LaserMount::of(cfg)?;
    let (o, rotation) = (mount.pose.translation, mount.pose.rotation);
    let tf = format!(
        "# p_camera = R p_laser + t: the laser's pose in the camera's optical frame\ntranslation: [{}, {}, {}]\nrotation: [{}, {}, {}, {}]\n",
        o[0], o[1], o[2], rotation[0], rotation[1], rotation[2], rotation[3]
    );
    crate::image::write_atomic(path, tf.as_bytes())
}

/// A simulated planar LIDAR as a ROS laser: its pose in the camera's optical frame and its
/// beams, so the simulator's points become `LaserScan` ranges.
pub(crate) struct LaserMount {
    /// The laser's pose in the optical frame (`p_camera = R p_laser + t`).
    pub pose: Transform,
    plane: crate::lidar::ScanPlane,
    beams: Vec<[f64; 3]>,
}

impl LaserMount {
    /// The mount of `cfg`'s LIDAR, which must be one full-turn plane (as both presets are).
    pub fn of(cfg: &crate::synth::SynthConfig) -> Result<LaserMount> {
        cfg.validate()?;
        let [plane] = &cfg.lidar.planes[..] else {
            return Err(Error::Invalid(
                "a synthetic recording needs a LIDAR of one plane".into(),
            ));
        };
        let n = plane.beam_count();
        let res = f64::from(plane.resolution_deg);
        if plane.fov_deg < 360.0 || (90.0 / res).fract() != 0.0 {
            return Err(Error::Invalid(format!(
                "a synthetic recording needs a full-turn plane with a step dividing 90 deg (fov {}, res {res})",
                plane.fov_deg
            )));
        }
        // Simulator beam j points at -180 + j res degrees (+ = right); as a LaserScan (+ = left)
        // that is angle 180 - j res: angle_min = pi, increment = -res.
        let dir = |j: usize| plane.beam_direction(j % n).map(f64::from);
        let (fwd, left) = (dir((180.0 / res) as usize), dir((90.0 / res) as usize));
        let up = [
            fwd[1] * left[2] - fwd[2] * left[1],
            fwd[2] * left[0] - fwd[0] * left[2],
            fwd[0] * left[1] - fwd[1] * left[0],
        ];
        let pose = Transform::new(plane.offset.map(f64::from), quaternion_of([fwd, left, up]))?;
        Ok(LaserMount {
            pose,
            plane: plane.clone(),
            beams: (0..n).map(dir).collect(),
        })
    }

    /// The scan at `stamp` of the simulator's points (camera frame): each point's range on the
    /// beam it lies on, infinity where no point came back.
    pub fn scan(&self, points: &[[f32; 3]], stamp: f64) -> LaserScan {
        let mut ranges = vec![f32::INFINITY; self.beams.len()];
        for p in points {
            let d: [f64; 3] = std::array::from_fn(|k| f64::from(p[k] - self.plane.offset[k]));
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let dot = |b: &[f64; 3]| b[0] * d[0] + b[1] * d[1] + b[2] * d[2];
            let j = (0..self.beams.len())
                .max_by(|a, b| dot(&self.beams[*a]).total_cmp(&dot(&self.beams[*b])))
                .unwrap_or(0);
            ranges[j] = r as f32;
        }
        LaserScan {
            stamp,
            angle_min: std::f64::consts::PI,
            angle_increment: -f64::from(self.plane.resolution_deg).to_radians(),
            range_min: 0.05,
            range_max: f64::from(self.plane.max_range),
            ranges,
            intensities: Vec::new(),
        }
    }
}

/// The unit quaternion (x, y, z, w) of the rotation whose matrix has `columns`.
fn quaternion_of(columns: [[f64; 3]; 3]) -> [f64; 4] {
    let m = |r: usize, c: usize| columns[c][r];
    let trace = m(0, 0) + m(1, 1) + m(2, 2);
    if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        [
            (m(2, 1) - m(1, 2)) / s,
            (m(0, 2) - m(2, 0)) / s,
            (m(1, 0) - m(0, 1)) / s,
            0.25 * s,
        ]
    } else if m(0, 0) > m(1, 1) && m(0, 0) > m(2, 2) {
        let s = (1.0 + m(0, 0) - m(1, 1) - m(2, 2)).sqrt() * 2.0;
        [
            0.25 * s,
            (m(0, 1) + m(1, 0)) / s,
            (m(0, 2) + m(2, 0)) / s,
            (m(2, 1) - m(1, 2)) / s,
        ]
    } else if m(1, 1) > m(2, 2) {
        let s = (1.0 + m(1, 1) - m(0, 0) - m(2, 2)).sqrt() * 2.0;
        [
            (m(0, 1) + m(1, 0)) / s,
            0.25 * s,
            (m(1, 2) + m(2, 1)) / s,
            (m(0, 2) - m(2, 0)) / s,
        ]
    } else {
        let s = (1.0 + m(2, 2) - m(0, 0) - m(1, 1)).sqrt() * 2.0;
        [
            (m(0, 2) + m(2, 0)) / s,
            (m(1, 2) + m(2, 1)) / s,
            0.25 * s,
            (m(1, 0) - m(0, 1)) / s,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nearest_stamp_is_found_on_either_side() {
        let s = [1.0, 1.1, 1.5];
        assert_eq!(nearest(&s, 0.5), (0, 0.5));
        assert_eq!(nearest(&s, 1.26).0, 1);
        assert_eq!(nearest(&s, 1.34).0, 2);
        assert_eq!(nearest(&s, 9.0), (2, 7.5));
        assert_eq!(nearest(&[], 1.0).1, f64::INFINITY);
    }

    #[test]
    fn a_folder_without_calibration_or_with_a_bad_name_is_refused_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let e = Sequence::open(dir.path()).err().unwrap().to_string();
        assert!(e.contains(CAMERA_INFO), "{e}");
        std::fs::write(
            dir.path().join(CAMERA_INFO),
            "image_width: 4\nimage_height: 3\ncamera_matrix:\n  data: [2, 0, 1.5, 0, 2, 1, 0, 0, 1]\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join(LASER_TO_CAMERA),
            "translation: [0, 0, 0]\nrotation: [0.5, -0.5, 0.5, 0.5]\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join(SCANS),
            "{\"stamp\": 2.0, \"angle_min\": 0, \"angle_increment\": 0.1, \"range_min\": 0, \"range_max\": 5, \"ranges\": [1]}\n{\"stamp\": 1.0, \"angle_min\": 0, \"angle_increment\": 0.1, \"range_min\": 0, \"range_max\": 5, \"ranges\": [1]}\n",
        )
        .unwrap();
        std::fs::create_dir(dir.path().join(IMAGES)).unwrap();
        std::fs::write(dir.path().join(IMAGES).join("frame.png"), b"").unwrap();
        let e = Sequence::open(dir.path()).err().unwrap().to_string();
        assert!(e.contains("frame.png") && e.contains("time"), "{e}");
        std::fs::rename(
            dir.path().join(IMAGES).join("frame.png"),
            dir.path().join(IMAGES).join("1.9.png"),
        )
        .unwrap();
        let s = Sequence::open(dir.path()).unwrap();
        assert_eq!(s.scans[0].stamp, 1.0, "scans sorted by time");
        let (i, dt) = s.nearest_scan(1.9);
        assert_eq!(i, 1);
        assert!((dt - 0.1).abs() < 1e-12);
    }

    #[test]
    fn a_synthetic_sequence_reads_back_and_its_scans_land_on_the_simulators_points() {
        use crate::synth::{SceneKind, SynthConfig, try_render};
        let dir = tempfile::tempdir().unwrap();
        for kind in [SceneKind::Indoor, SceneKind::Outdoor] {
            let out = dir.path().join(kind.name());
            let cfg = SynthConfig::new(kind, 96, 64, 3);
            assert_eq!(write_synthetic(&cfg, 2, &out).unwrap(), 2);
            let seq = Sequence::open(&out).unwrap();
            assert_eq!((seq.images.len(), seq.scans.len()), (2, 2));
            let (j, dt) = seq.nearest_scan(seq.images[1].0);
            assert!(j == 1 && (dt - 0.013).abs() < 1e-6, "{j} {dt}");
            // Every projected return lies on the frame's dense depth (within 2% + 5 cm).
            let s = try_render(&cfg, 1).unwrap();
            let (d, stats) = super::super::project_scan(
                &seq.scans[1],
                &seq.camera,
                &seq.laser_to_camera,
                super::super::Occlusion::default(),
            )
            .unwrap();
            assert!(stats.pixels > 10, "{kind}: {stats:?}");
            for (p, g) in d.data().iter().zip(s.depth.data()) {
                if *p > 0.0 && *g > 0.0 {
                    assert!((p - g).abs() <= 0.02 * g + 0.05, "{kind}: {p} vs {g}");
                }
            }
        }
    }

    #[test]
    fn quaternions_of_known_rotations() {
        let q = quaternion_of([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]);
        for (a, b) in q.iter().zip([0.5, -0.5, 0.5, 0.5]) {
            assert!((a - b).abs() < 1e-12, "{q:?}");
        }
        let id = quaternion_of([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        assert_eq!(id, [0.0, 0.0, 0.0, 1.0]);
    }
}
