//! Statistics of a synthetic set, to show how hard it is and how it compares with real data
//! (`depthfuse synth --stats`, the table in `docs/synth.md`): depth distribution, share of
//! pixels near depth discontinuities, LIDAR returns, how much of a frame one surface covers, and
//! what the classical baselines and a constant score on it.

use rayon::prelude::*;
use serde::Serialize;

use super::{SceneKind, SynthConfig, render_frame};
use crate::baselines::Baseline;
use crate::data::sparsify::Sparsifier;
use crate::error::{Error, Result};
use crate::image::{DepthMap, Sample};
use crate::metrics::Metrics;
use crate::rng::Rng;

/// A depth discontinuity: neighbouring depths differing by more than this fraction of the nearer.
pub const EDGE_JUMP: f32 = 0.10;
/// Pixels within this many pixels (Chebyshev) of a discontinuity are "near an edge".
pub const EDGE_RADIUS: usize = 2;
/// A frame "is one plane" when one surface covers more than this share of it.
pub const ONE_SURFACE_SHARE: f32 = 0.70;

/// What [`compute`] measures over a set of frames.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SynthStats {
    /// Indoor or outdoor.
    pub kind: SceneKind,
    /// Frames measured.
    pub frames: usize,
    /// Image size.
    pub size: crate::image::Size,
    /// Mean valid depth over all valid pixels, metres.
    pub mean_depth: f64,
    /// Share of pixels with valid ground truth.
    pub valid_share: f64,
    /// Histogram of valid depths: (lower edge, upper edge, share of valid pixels).
    pub depth_histogram: Vec<(f32, f32, f64)>,
    /// Share of valid pixels within [`EDGE_RADIUS`] px of a discontinuity above [`EDGE_JUMP`].
    pub edge_share: f64,
    /// LIDAR pixels per frame: mean, minimum, 5th percentile.
    pub lidar_points: (f64, usize, usize),
    /// Smallest share of in-view beams returned and shown, over the frames.
    pub min_return_share: f64,
    /// Share of frames in which one surface covers more than [`ONE_SURFACE_SHARE`].
    pub one_surface_frames: f64,
    /// Mean per-frame RMSE, metres, of: (nearest, IP-Basic) at `uniform:200`, (nearest,
    /// IP-Basic) at the dataset's LIDAR, and the frame's mean LIDAR depth everywhere.
    pub rmse: BaselineRmse,
}

/// Mean per-frame RMSE (m) of the classical fills and of a constant.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct BaselineRmse {
    /// Nearest fill at 200 uniform points.
    pub nearest_uniform200: f64,
    /// IP-Basic at 200 uniform points.
    pub ipbasic_uniform200: f64,
    /// Nearest fill of the planar LIDAR.
    pub nearest_lidar: f64,
    /// IP-Basic on the planar LIDAR.
    pub ipbasic_lidar: f64,
    /// The mean LIDAR depth of the frame, everywhere.
    pub mean_lidar: f64,
}

/// Per-frame measurements, summed by [`compute`].
#[derive(Clone, Debug, Default)]
struct FrameStats {
    depth_sum: f64,
    valid: usize,
    pixels: usize,
    hist: Vec<usize>,
    near_edge: usize,
    lidar_points: Vec<usize>,
    min_return_share: f64,
    one_surface: usize,
    rmse: [f64; 5],
    scored: [usize; 5],
}

impl FrameStats {
    fn merge(mut self, o: FrameStats) -> FrameStats {
        self.depth_sum += o.depth_sum;
        self.valid += o.valid;
        self.pixels += o.pixels;
        if self.hist.is_empty() {
            self.hist = o.hist;
        } else {
            for (a, b) in self.hist.iter_mut().zip(&o.hist) {
                *a += b;
            }
        }
        self.near_edge += o.near_edge;
        self.lidar_points.extend(o.lidar_points);
        self.min_return_share = self.min_return_share.min(o.min_return_share);
        self.one_surface += o.one_surface;
        for k in 0..5 {
            self.rmse[k] += o.rmse[k];
            self.scored[k] += o.scored[k];
        }
        self
    }
}

/// Histogram bin edges (metres) for a kind.
pub fn histogram_edges(kind: SceneKind) -> Vec<f32> {
    match kind {
        SceneKind::Indoor => vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0],
        SceneKind::Outdoor => vec![0.0, 5.0, 10.0, 20.0, 30.0, 40.0, 60.0, 80.0],
    }
}

/// The number of valid pixels of `depth` within [`EDGE_RADIUS`] px of a depth discontinuity: a
/// pair of 4-neighbours, both valid, differing by more than [`EDGE_JUMP`] of the nearer.
pub fn near_edge_count(depth: &DepthMap) -> usize {
    let (w, h) = (depth.width(), depth.height());
    let mut edge = vec![false; w * h];
    let jump = |a: f32, b: f32| a > 0.0 && b > 0.0 && (a - b).abs() > EDGE_JUMP * a.min(b);
    for y in 0..h {
        for x in 0..w {
            let d = depth.get(x, y);
            if x + 1 < w && jump(d, depth.get(x + 1, y)) {
                edge[y * w + x] = true;
                edge[y * w + x + 1] = true;
            }
            if y + 1 < h && jump(d, depth.get(x, y + 1)) {
                edge[y * w + x] = true;
                edge[(y + 1) * w + x] = true;
            }
        }
    }
    // Chebyshev dilation by EDGE_RADIUS, separably: rows, then columns.
    let r = EDGE_RADIUS;
    let mut rows = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            rows[y * w + x] = (x.saturating_sub(r)..(x + r + 1).min(w)).any(|i| edge[y * w + i]);
        }
    }
    let mut count = 0;
    for y in 0..h {
        for x in 0..w {
            let near = (y.saturating_sub(r)..(y + r + 1).min(h)).any(|j| rows[j * w + x]);
            if near && depth.get(x, y) > 0.0 {
                count += 1;
            }
        }
    }
    count
}

fn rmse_of(pred: &DepthMap, gt: &DepthMap) -> Option<f64> {
    Metrics::compute(pred, gt).ok().flatten().map(|m| m.rmse)
}

fn measure(cfg: &SynthConfig, index: usize, edges: &[f32]) -> Result<FrameStats> {
    let (frame, view) = render_frame(cfg, index)?;
    let gt = &frame.depth;
    let mut s = FrameStats {
        hist: vec![0; edges.len() - 1],
        pixels: gt.data().len(),
        min_return_share: frame.return_share() as f64,
        ..FrameStats::default()
    };
    for &d in gt.data().iter().filter(|&&d| d > 0.0) {
        s.depth_sum += d as f64;
        s.valid += 1;
        let bin = edges.partition_point(|&e| e <= d).clamp(1, edges.len() - 1) - 1;
        s.hist[bin] += 1;
    }
    s.near_edge = near_edge_count(gt);
    s.one_surface = usize::from(frame.largest_surface_share() > ONE_SURFACE_SHARE);
    let lidar = frame
        .sparse
        .clone()
        .unwrap_or_else(|| DepthMap::zeros(gt.width(), gt.height()));
    s.lidar_points.push(lidar.count_valid());
    let max_depth = cfg.kind.depth_range().1;
    let sample = Sample {
        rgb: frame.rgb,
        depth: frame.depth.clone(),
        sparse: Some(lidar.clone()),
        intrinsics: view.intrinsics,
        id: SynthConfig::id(index),
    };
    let uniform =
        Sparsifier::Uniform(200).apply(&sample, &mut Rng::fork(cfg.seed ^ 0x5354, index as u64));
    let mut score = |k: usize, pred: Option<DepthMap>| {
        if let Some(r) = pred.and_then(|p| rmse_of(&p, gt)) {
            s.rmse[k] += r;
            s.scored[k] += 1;
        }
    };
    if let Ok(u) = &uniform {
        score(0, Baseline::Nearest.complete(u, max_depth).ok());
        score(1, Baseline::IpBasic.complete(u, max_depth).ok());
    }
    score(2, Baseline::Nearest.complete(&lidar, max_depth).ok());
    score(3, Baseline::IpBasic.complete(&lidar, max_depth).ok());
    let observed: Vec<f32> = lidar.data().iter().copied().filter(|&d| d > 0.0).collect();
    if !observed.is_empty() {
        let mean = observed.iter().sum::<f32>() / observed.len() as f32;
        score(
            4,
            Some(DepthMap::new(
                gt.width(),
                gt.height(),
                vec![mean; gt.data().len()],
            )?),
        );
    }
    Ok(s)
}

/// Measures frames `0..frames` of `cfg` (in parallel; deterministic). `progress` is called once
/// per frame.
///
/// # Errors
/// An invalid config or zero frames.
pub fn compute(
    cfg: &SynthConfig,
    frames: usize,
    progress: &(dyn Fn() + Sync),
) -> Result<SynthStats> {
    cfg.validate()?;
    if frames == 0 {
        return Err(Error::Invalid("synth stats need at least one frame".into()));
    }
    let edges = histogram_edges(cfg.kind);
    let total = (0..frames)
        .into_par_iter()
        .map(|i| {
            let s = measure(cfg, i, &edges);
            progress();
            s
        })
        .try_reduce(
            || FrameStats {
                min_return_share: f64::INFINITY,
                ..FrameStats::default()
            },
            |a, b| Ok(a.merge(b)),
        )?;
    let valid = total.valid.max(1) as f64;
    let mut points = total.lidar_points.clone();
    points.sort_unstable();
    let mean_points = points.iter().sum::<usize>() as f64 / frames as f64;
    let mean = |k: usize| total.rmse[k] / total.scored[k].max(1) as f64;
    Ok(SynthStats {
        kind: cfg.kind,
        frames,
        size: crate::image::Size::new(cfg.height, cfg.width),
        mean_depth: total.depth_sum / valid,
        valid_share: total.valid as f64 / total.pixels.max(1) as f64,
        depth_histogram: edges
            .windows(2)
            .zip(&total.hist)
            .map(|(e, &n)| (e[0], e[1], n as f64 / valid))
            .collect(),
        edge_share: total.near_edge as f64 / valid,
        lidar_points: (
            mean_points,
            points[0],
            points[(frames * 5 / 100).min(frames - 1)],
        ),
        min_return_share: total.min_return_share,
        one_surface_frames: total.one_surface as f64 / frames as f64,
        rmse: BaselineRmse {
            nearest_uniform200: mean(0),
            ipbasic_uniform200: mean(1),
            nearest_lidar: mean(2),
            ipbasic_lidar: mean(3),
            mean_lidar: mean(4),
        },
    })
}

impl SynthStats {
    /// The statistics as a Markdown table of two columns (what, value).
    pub fn to_markdown(&self) -> String {
        let mut rows: Vec<(String, String)> = vec![
            (
                "frames (HxW)".into(),
                format!("{} ({})", self.frames, self.size),
            ),
            ("mean depth".into(), format!("{:.2} m", self.mean_depth)),
            (
                "valid ground truth".into(),
                format!("{:.1}%", 100.0 * self.valid_share),
            ),
            (
                format!(
                    "near a depth edge (<= {EDGE_RADIUS} px of a > {:.0}% jump)",
                    EDGE_JUMP * 100.0
                ),
                format!("{:.1}%", 100.0 * self.edge_share),
            ),
            (
                "LIDAR points per frame: mean / min / 5th pct".into(),
                format!(
                    "{:.0} / {} / {}",
                    self.lidar_points.0, self.lidar_points.1, self.lidar_points.2
                ),
            ),
            (
                "smallest share of in-view beams returned".into(),
                format!("{:.0}%", 100.0 * self.min_return_share),
            ),
            (
                format!(
                    "frames where one surface covers > {:.0}%",
                    ONE_SURFACE_SHARE * 100.0
                ),
                format!("{:.1}%", 100.0 * self.one_surface_frames),
            ),
            (
                "RMSE nearest, uniform:200".into(),
                format!("{:.3} m", self.rmse.nearest_uniform200),
            ),
            (
                "RMSE IP-Basic, uniform:200".into(),
                format!("{:.3} m", self.rmse.ipbasic_uniform200),
            ),
            (
                "RMSE nearest, planar LIDAR".into(),
                format!("{:.3} m", self.rmse.nearest_lidar),
            ),
            (
                "RMSE IP-Basic, planar LIDAR".into(),
                format!("{:.3} m", self.rmse.ipbasic_lidar),
            ),
            (
                "RMSE mean LIDAR depth everywhere".into(),
                format!("{:.3} m", self.rmse.mean_lidar),
            ),
        ];
        let hist: Vec<String> = self
            .depth_histogram
            .iter()
            .map(|(lo, hi, share)| format!("{lo:.0}-{hi:.0}: {:.0}%", 100.0 * share))
            .collect();
        rows.push(("depth histogram (m: share)".into(), hist.join(", ")));
        let mut out = format!("| {} | value |\n|---|---|\n", self.kind);
        for (k, v) in rows {
            out.push_str(&format!("| {k} | {v} |\n"));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_edge_count_matches_a_hand_count() {
        // A 10x5 map: 2 m on the left 5 columns, 4 m on the right: the jump lies between columns
        // 4 and 5, so columns 2..=7 (within 2 px of 4 or 5) are near it: 6 columns x 5 rows.
        let mut d = DepthMap::zeros(10, 5);
        for y in 0..5 {
            for x in 0..10 {
                d.set(x, y, if x < 5 { 2.0 } else { 4.0 });
            }
        }
        assert_eq!(near_edge_count(&d), 30);
        // A 5% step is no discontinuity; invalid pixels are never counted.
        for y in 0..5 {
            for x in 5..10 {
                d.set(x, y, 2.1);
            }
        }
        assert_eq!(near_edge_count(&d), 0);
        d.set(0, 0, 0.0);
        d.set(9, 4, 8.0);
        // (9, 4) jumps against (8, 4) and (9, 3), so those three are edge pixels; within 2 px of
        // them: columns 7..=9 of rows 1..=4 (12) and column 6 of rows 2..=4 (3).
        assert_eq!(near_edge_count(&d), 15);
    }

    #[test]
    fn stats_are_deterministic_and_consistent() {
        let cfg = SynthConfig::new(SceneKind::Indoor, 64, 48, 3);
        let a = compute(&cfg, 8, &|| {}).unwrap();
        let b = compute(&cfg, 8, &|| {}).unwrap();
        assert_eq!(a, b);
        let shares: f64 = a.depth_histogram.iter().map(|h| h.2).sum();
        assert!((shares - 1.0).abs() < 1e-9, "{shares}");
        assert!(a.mean_depth > 0.5 && a.mean_depth < 10.0);
        assert!((0.0..=1.0).contains(&a.edge_share));
        // Nearest fill at 200 points beats a constant on a room.
        assert!(
            a.rmse.nearest_uniform200 < a.rmse.mean_lidar,
            "{:?}",
            a.rmse
        );
        assert!(a.to_markdown().contains("RMSE nearest, planar LIDAR"));
        assert!(compute(&cfg, 0, &|| {}).is_err());
    }
}
