//! Fitting a model's uncertainty calibration on a calibration split, stored in the model's
//! `config.json` ([`depthfuse_core::uncertainty`]); `depthfuse calibrate` runs it.
//!
//! The network runs over the split as `eval` does (its scale rule, fixed sparse samples). For
//! every pixel with ground truth it records the error, the raw Laplace scale, the depth and the
//! angle to the nearest measurement; from them it fits the network's [`Calibration`] and the
//! [`DistanceHeuristic`] baseline, both by maximum likelihood on the same pixels.

use super::Predictor;
use crate::error::{Error, Result};
use crate::infer::Completer;
use crate::infer::registry::resolve_checkpoint;
use crate::loader::Pipeline;
use crate::model::checkpoint::{CONFIG_FILE, Network, WEIGHTS_FILE};
use crate::precision::Precision;
use crate::ui::progress_bar;
use depthfuse_core::baselines::nearest;
use depthfuse_core::data::Split;
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::data::transform::TransformConfig;
use depthfuse_core::image::write_atomic;
use depthfuse_core::open::open_with_format;
use depthfuse_core::uncertainty::{
    Calibration, CalibrationSet, DistanceHeuristic, MAX_FIT_SAMPLES,
};
use std::path::{Path, PathBuf};
use tch::Device;

/// What to calibrate on.
pub struct CalibrateJob {
    /// The model: a run or checkpoint folder, or a shipped model's name.
    pub model: PathBuf,
    /// The calibration data spec (never the data you report on).
    pub data: String,
    /// Its split.
    pub split: Split,
    /// The sparse inputs, each over the whole split.
    pub sparsifiers: Vec<Sparsifier>,
    /// Use at most this many frames per sparsifier.
    pub limit: Option<usize>,
    /// The threshold of the `kept_*` scores that the model's evaluations use, metres.
    pub max_std: f64,
    /// Where to write the calibrated model (None: the model's own folder, in place).
    pub out: Option<PathBuf>,
    /// Device.
    pub device: Device,
    /// Arithmetic of the network.
    pub precision: Precision,
    /// Show progress.
    pub progress: bool,
}

/// The pixels a calibration is fitted on.
#[derive(Default)]
struct Samples {
    abs_err: Vec<f32>,
    raw_scale: Vec<f32>,
    theta: Vec<f32>,
    depth: Vec<f32>,
}

/// Runs the calibration; returns the fitted set and the folder it was written to.
///
/// # Errors
/// A model without an uncertainty head, unreadable data, no frame with ground truth, or a failed
/// write.
pub fn calibrate(job: &CalibrateJob) -> Result<(CalibrationSet, PathBuf)> {
    let dir = resolve_checkpoint(&job.model)?;
    let mut network = Network::load_at(&dir, job.device, job.precision)?;
    if !network.model.has_uncertainty() {
        return Err(Error::Invalid(format!(
            "{}: this model has no uncertainty head (train one with `train --stage uncertainty --init {}`)",
            dir.display(),
            job.model.display()
        )));
    }
    if !(job.max_std.is_finite() && job.max_std > 0.0) {
        return Err(Error::Invalid(format!(
            "--max-std {}: must be a finite number of metres > 0",
            job.max_std
        )));
    }
    // The raw Laplace scale: std = sqrt(2) b without a calibration.
    network.model.config.calibration = None;
    let completer = Completer::from_network(network);
    let raw = Calibration::laplace();
    let (ds, format, native) = open_with_format(&job.data, job.split)?;
    let (_, transform) = TransformConfig::for_format(format, None, native);
    let n = job.limit.map_or(ds.len(), |l| l.min(ds.len()));
    let mut all = Samples::default();
    let predictor = Predictor::Network(&completer);
    for s in &job.sparsifiers {
        s.check_for(ds.as_ref())?;
        let pipeline = Pipeline::new(ds.clone(), transform.clone(), s.clone(), 0, 2)?;
        let bar = progress_bar(job.progress, n as u64, &format!("calibrate {s}"));
        let indices: Vec<usize> = (0..n).collect();
        for chunk in indices.chunks(4) {
            let items = pipeline.prepare_many(0, chunk)?;
            for (item, c) in items.iter().zip(predictor.predict_many(&items)?) {
                let std = c.std.as_ref().expect("a network with an uncertainty head");
                let Some(dist) = nearest::distances(&item.sparse) else {
                    continue;
                };
                let fx = item.sample.intrinsics.fx as f64;
                for (i, &t) in item.sample.depth.data().iter().enumerate() {
                    if !(t.is_finite() && t > 0.0) {
                        continue;
                    }
                    let p = c.depth.data()[i];
                    all.abs_err.push((p - t).abs());
                    all.raw_scale
                        .push((std.data()[i] as f64 / raw.std_factor) as f32);
                    all.theta.push((dist[i] as f64 / fx) as f32);
                    all.depth.push(p);
                }
            }
            bar.inc(chunk.len() as u64);
        }
        bar.finish_and_clear();
    }
    if all.abs_err.is_empty() {
        return Err(Error::Invalid(format!(
            "{}: no pixel with ground truth to calibrate on",
            ds.describe()
        )));
    }
    // Every k-th pixel, at most MAX_FIT_SAMPLES.
    let stride = all.abs_err.len().div_ceil(MAX_FIT_SAMPLES);
    let pick = |v: &[f32]| -> Vec<f32> { v.iter().step_by(stride).copied().collect() };
    let (err, scale) = (pick(&all.abs_err), pick(&all.raw_scale));
    let network = Calibration::fit(&err, &scale)?;
    let heuristic = DistanceHeuristic::fit(&err, &pick(&all.theta), &pick(&all.depth))?;
    let sparsifiers: Vec<String> = job.sparsifiers.iter().map(|s| s.to_string()).collect();
    let set = CalibrationSet {
        network,
        heuristic,
        max_std: job.max_std,
        fitted_on: format!(
            "{} ({} split, {} frames, {}; {} pixels)",
            job.data,
            match job.split {
                Split::Train => "train",
                Split::Val => "val",
            },
            n,
            sparsifiers.join(" + "),
            err.len()
        ),
    };
    let out = job.out.clone().unwrap_or_else(|| dir.clone());
    write_calibrated(&dir, &out, &completer, &set)?;
    Ok((set, out))
}

/// Writes the model of `dir` with `set` into `out`: config.json with the calibration
/// (atomically), and the weights copied when `out` is another folder.
fn write_calibrated(
    dir: &Path,
    out: &Path,
    completer: &Completer,
    set: &CalibrationSet,
) -> Result<()> {
    let mut config = completer.config().clone();
    config.calibration = Some(set.clone());
    std::fs::create_dir_all(out).map_err(|e| depthfuse_core::Error::io(out, e))?;
    if out != dir {
        let weights = WEIGHTS_FILE;
        let bytes = std::fs::read(dir.join(weights))
            .map_err(|e| depthfuse_core::Error::io(dir.join(weights), e))?;
        write_atomic(&out.join(weights), &bytes)?;
    }
    let json = serde_json::to_vec_pretty(&config).expect("config serialises");
    write_atomic(&out.join(CONFIG_FILE), &json)?;
    Ok(())
}
