//! Batch completion (`depthfuse complete --input` / `--list` / `--sequence`): every frame of a
//! dataset, of a list of RGB + sparse PNG pairs, or of a recorded sequence of camera frames and
//! laser scans, completed into a folder. A frame that cannot be read or
//! completed is skipped and reported; the others go on.

use crate::app::PredictorSource;
use crate::app::UncertaintyOutputs;
use crate::checkpoint::{Completion, FrameRef};
use crate::error::{Error, Result};
use crate::precision::Precision;
use crate::scale::ScaleRule;
use crate::ui::progress_bar;
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::data::{self, Split};
use depthfuse_core::image::Intrinsics;
use depthfuse_core::image::write_atomic;
use depthfuse_core::rng::Rng;
use depthfuse_core::robot::sequence::{self, Sequence};
use depthfuse_core::robot::{Occlusion, project_scan};
use depthfuse_core::viz::{Colormap, colorize, depth_range};
use depthfuse_core::{DepthMap, Rgb};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;
use tch::Device;

/// Where the frames come from.
pub enum Frames {
    /// A dataset spec (`DIR` or `DIR:nyu|kitti|folder`), one split, sparse input by a sparsifier.
    Dataset {
        /// The spec.
        spec: String,
        /// Which split.
        split: Split,
        /// The sparse input (`dataset` = the frames' own LIDAR channel).
        sparsifier: Sparsifier,
    },
    /// A text file of `RGB.png SPARSE.png` lines (paths relative to the file's folder; blank
    /// lines and lines starting with `#` are ignored). Output names are the RGB files' stems.
    List(PathBuf),
    /// A sequence folder ([`depthfuse_core::robot::sequence`]): each image with the scan
    /// nearest in time, within `max_dt` seconds, projected; images without one are skipped.
    Sequence {
        /// The folder.
        dir: PathBuf,
        /// The largest image-to-scan time difference, seconds.
        max_dt: f64,
    },
}

/// One frame to complete, or why it could not be read.
struct Input {
    id: String,
    frame: std::result::Result<Frame, String>,
}

/// A frame read for completion: image, sparse depth, the camera's intrinsics when known.
type Frame = (Rgb, DepthMap, Option<Intrinsics>);

/// What a batch completion did; written as `OUT/complete.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BatchSummary {
    /// The predictor.
    pub model: String,
    /// Frames written.
    pub completed: usize,
    /// Frames skipped, with the reason.
    pub skipped: Vec<(String, String)>,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Completed frames per second.
    pub frames_per_s: f64,
}

impl Frames {
    /// The frame ids and a reader for frame `i`.
    fn open(&self) -> Result<(Vec<String>, Box<dyn Fn(usize) -> Input + '_>)> {
        match self {
            Frames::Dataset {
                spec,
                split,
                sparsifier,
            } => {
                let ds = data::open(spec, *split)?;
                if matches!(sparsifier, Sparsifier::Dataset) && !ds.has_sparse() {
                    return Err(Error::Invalid(format!(
                        "sparsifier `dataset`: {} has no sparse channel; give --sparsifier, e.g. uniform:200",
                        ds.describe()
                    )));
                }
                let ids = (0..ds.len()).map(|i| format!("{i:06}")).collect();
                let sparsifier = sparsifier.clone();
                Ok((
                    ids,
                    Box::new(move |i| {
                        let frame = ds.get(i).and_then(|s| {
                            // Fixed sampling per frame (seed 0), as `eval`.
                            let sparse = sparsifier.apply(&s, &mut Rng::fork(0, i as u64))?;
                            // Ids like `scene/frame` name one flat output file.
                            Ok((s.id.replace(['/', '\\'], "_"), s.rgb, sparse, s.intrinsics))
                        });
                        match frame {
                            Ok((id, rgb, sparse, k)) => Input {
                                id,
                                frame: Ok((rgb, sparse, Some(k))),
                            },
                            Err(e) => Input {
                                id: format!("{i:06}"),
                                frame: Err(e.to_string()),
                            },
                        }
                    }),
                ))
            }
            Frames::Sequence { dir, max_dt } => {
                let seq = Sequence::open(dir)?;
                let ids: Vec<String> = seq
                    .images
                    .iter()
                    .map(|(_, p)| {
                        p.file_stem()
                            .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
                    })
                    .collect();
                let max_dt = *max_dt;
                Ok((
                    ids.clone(),
                    Box::new(move |i| {
                        let (stamp, path) = &seq.images[i];
                        let frame = (|| {
                            let (j, dt) = seq.nearest_scan(*stamp);
                            if dt > max_dt {
                                return Err(format!(
                                    "no scan within {:.0} ms (the nearest is {:.0} ms away)",
                                    max_dt * 1e3,
                                    dt * 1e3
                                ));
                            }
                            let rgb = Rgb::read_png(path).map_err(|e| e.to_string())?;
                            let cam = &seq.camera;
                            if (rgb.width, rgb.height) != (cam.width, cam.height) {
                                return Err(format!(
                                    "{}: the image is {}x{} but {} says {}x{}",
                                    path.display(),
                                    rgb.width,
                                    rgb.height,
                                    sequence::CAMERA_INFO,
                                    cam.width,
                                    cam.height
                                ));
                            }
                            let (sparse, _) = project_scan(
                                &seq.scans[j],
                                cam,
                                &seq.laser_to_camera,
                                Occlusion::default(),
                            )
                            .map_err(|e| e.to_string())?;
                            Ok((rgb, sparse, Some(cam.intrinsics)))
                        })();
                        Input {
                            id: ids[i].clone(),
                            frame,
                        }
                    }),
                ))
            }
            Frames::List(path) => {
                let text = std::fs::read_to_string(path)
                    .map_err(|e| depthfuse_core::Error::io(path, e))?;
                let base = path.parent().unwrap_or(Path::new("")).to_path_buf();
                let mut pairs = Vec::new();
                for (n, line) in text.lines().enumerate() {
                    let line = line.trim();
                    if line.is_empty() || line.starts_with('#') {
                        continue;
                    }
                    match line.split_whitespace().collect::<Vec<_>>()[..] {
                        [rgb, sparse] => pairs.push((base.join(rgb), base.join(sparse))),
                        _ => {
                            return Err(Error::Invalid(format!(
                                "{} line {}: expected `RGB.png SPARSE.png`, got `{line}`",
                                path.display(),
                                n + 1
                            )));
                        }
                    }
                }
                let ids = pairs
                    .iter()
                    .map(|(rgb, _)| {
                        rgb.file_stem()
                            .map_or_else(|| "frame".into(), |s| s.to_string_lossy().into_owned())
                    })
                    .collect::<Vec<String>>();
                if let Some(dup) = first_duplicate(&ids) {
                    return Err(Error::Invalid(format!(
                        "{}: two RGB files named `{dup}`: outputs are named after them",
                        path.display()
                    )));
                }
                let ids2 = ids.clone();
                Ok((
                    ids,
                    Box::new(move |i| {
                        let (rgb, sparse) = &pairs[i];
                        let frame = Rgb::read_png(rgb)
                            .and_then(|r| Ok((r, DepthMap::read_png16(sparse)?, None)))
                            .map_err(|e| e.to_string());
                        Input {
                            id: ids2[i].clone(),
                            frame,
                        }
                    }),
                ))
            }
        }
    }
}

fn first_duplicate(ids: &[String]) -> Option<&str> {
    let mut seen = std::collections::HashSet::new();
    ids.iter()
        .find(|id| !seen.insert(id.as_str()))
        .map(String::as_str)
}

/// Checks one input frame as `complete` does for a single one.
fn check(rgb: &Rgb, sparse: &DepthMap) -> std::result::Result<(), String> {
    if (sparse.width, sparse.height) != (rgb.width, rgb.height) {
        return Err(format!(
            "sparse depth is {}x{} but the image is {}x{} (WxH)",
            sparse.width, sparse.height, rgb.width, rgb.height
        ));
    }
    if sparse.count_valid() == 0 {
        return Err("no valid depth point (all zero)".into());
    }
    Ok(())
}

/// Completes every frame of `frames` with `source` into `out` (`ID.png`, 16-bit at value/256
/// m, and `ID_color.png` with `color`), `batch` frames of one size at a time for a network.
/// Writes `out/complete.json` and returns it. A shipped model is chosen from the first
/// readable frame.
///
/// # Errors
/// No frames, an unreadable list or dataset, no readable frame, or a failed write (which stops
/// the run: a full disk would fail every frame). Frames that fail to read or complete are
/// skipped and listed in the summary.
#[allow(clippy::too_many_arguments)]
pub fn complete_many(
    source: &PredictorSource,
    frames: &Frames,
    out: &Path,
    color: bool,
    batch: usize,
    device: Device,
    precision: Precision,
    scale: ScaleRule,
    max_std: Option<f64>,
    progress: bool,
) -> Result<BatchSummary> {
    let started = Instant::now();
    let (ids, read) = frames.open()?;
    let projected = matches!(frames, Frames::Sequence { .. });
    if ids.is_empty() {
        return Err(Error::Invalid("no frames to complete".into()));
    }
    std::fs::create_dir_all(out).map_err(|e| depthfuse_core::Error::io(out, e))?;
    let bar = progress_bar(progress, ids.len() as u64, "complete");
    let mut skipped = Vec::new();
    let mut loaded = None;
    let mut completed = 0;
    let mut pending: Vec<(String, Frame)> = Vec::new();
    let batch = batch.max(1);
    let flush = |pending: &mut Vec<(String, Frame)>,
                 loaded: &crate::app::Loaded,
                 skipped: &mut Vec<(String, String)>|
     -> Result<usize> {
        let frames: Vec<FrameRef> = pending
            .iter()
            .map(|(_, (rgb, sparse, k))| FrameRef {
                rgb,
                sparse,
                intrinsics: k.as_ref(),
            })
            .collect();
        let one_by_one = |f: &FrameRef| {
            loaded
                .predictor()
                .predict_frame(f)
                .map_err(|e| e.to_string())
        };
        let results: Vec<std::result::Result<Completion, String>> = match loaded.network() {
            Some(c) if frames.len() > 1 => match c.complete(&frames) {
                Ok(v) => v.into_iter().map(Ok).collect(),
                // Frames of one size but other cameras: one at a time.
                Err(_) => frames.iter().map(one_by_one).collect(),
            },
            _ => frames.iter().map(one_by_one).collect(),
        };
        let mut done = 0;
        for ((id, (_, sparse, _)), result) in pending.iter().zip(results) {
            match result {
                Ok(completion) => {
                    write_outputs(out, id, &completion, color, max_std)?;
                    if projected {
                        // A sequence's sparse input was projected here: keep it for checking.
                        sparse.write_png16(&out.join(format!("{id}_sparse.png")))?;
                    }
                    done += 1;
                }
                Err(e) => skipped.push((id.clone(), e)),
            }
        }
        bar.inc(pending.len() as u64);
        pending.clear();
        Ok(done)
    };
    for i in 0..ids.len() {
        let input = read(i);
        let (rgb, sparse, k) = match input
            .frame
            .and_then(|(r, s, k)| check(&r, &s).map(|()| (r, s, k)))
        {
            Ok(f) => f,
            Err(e) => {
                skipped.push((input.id, e));
                bar.inc(1);
                continue;
            }
        };
        if loaded.is_none() {
            let l = source.load(device, precision, scale, Some(&sparse))?;
            UncertaintyOutputs { std: None, max_std }.check(&l.predictor())?;
            bar.println(format!("model: {}", l.predictor().name()));
            loaded = Some(l);
        }
        let l = loaded.as_ref().expect("loaded above");
        if pending
            .first()
            .is_some_and(|(_, (r, _, _))| (r.width, r.height) != (rgb.width, rgb.height))
        {
            completed += flush(&mut pending, l, &mut skipped)?;
        }
        pending.push((input.id, (rgb, sparse, k)));
        if pending.len() == batch {
            completed += flush(&mut pending, l, &mut skipped)?;
        }
    }
    if let Some(l) = &loaded {
        completed += flush(&mut pending, l, &mut skipped)?;
    }
    bar.finish_and_clear();
    let Some(loaded) = loaded else {
        return Err(Error::Invalid(format!(
            "none of the {} frames could be read: {}",
            ids.len(),
            skipped
                .first()
                .map_or(String::new(), |(id, e)| format!("{id}: {e}"))
        )));
    };
    let seconds = started.elapsed().as_secs_f64();
    let summary = BatchSummary {
        model: loaded.predictor().name(),
        completed,
        skipped,
        seconds,
        frames_per_s: completed as f64 / seconds.max(1e-9),
    };
    write_atomic(
        &out.join("complete.json"),
        &serde_json::to_vec_pretty(&summary).expect("summary serialises"),
    )?;
    Ok(summary)
}

/// `ID.png` (thresholded under `max_std`), `ID_std.png` from a model with uncertainty, and
/// with `color` a `_color.png` of each.
fn write_outputs(
    out: &Path,
    id: &str,
    completion: &Completion,
    color: bool,
    max_std: Option<f64>,
) -> Result<()> {
    let dense = UncertaintyOutputs { std: None, max_std }.depth(completion);
    dense.write_png16(&out.join(format!("{id}.png")))?;
    if color {
        let (lo, hi) = depth_range(&[&dense]);
        depthfuse_core::image::write_png_rgb8(
            &out.join(format!("{id}_color.png")),
            dense.width,
            dense.height,
            &colorize(&dense, lo, hi, Colormap::Turbo),
        )?;
    }
    if completion.std.is_some() {
        let path = out.join(format!("{id}_std.png"));
        let color_path = color.then(|| crate::app::color_path(&path));
        completion.write_std(&path, color_path.as_deref())?;
    }
    Ok(())
}
