//! Evaluation: a predictor (a trained network or a classical baseline) over a dataset with one
//! or more sparsifiers; per-image metrics averaged over images (as sparse-to-dense), written as
//! `metrics.json`, `per_image.csv` and, for several sparsifiers, the density sweep
//! (`density.csv`, `density.json`, `density.png`).

pub mod calibrate;

use crate::error::{Error, Result};
pub use crate::infer::predictor::{Predictor, PredictorSource};
use crate::infer::scale::ScaleRule;
use crate::loader::Pipeline;
use crate::precision::Precision;
use crate::ui::progress_bar;
use depthfuse_core::Size;
use depthfuse_core::data::transform::TransformConfig;
use depthfuse_core::data::{Sparsifier, Split};
use depthfuse_core::image::write_atomic;
use depthfuse_core::metrics::Metrics;
use depthfuse_core::metrics::{TABLE_METRICS, metric_label};
use depthfuse_core::open::open_with_format;
use depthfuse_core::uncertainty::{
    self, Calibration, CalibrationSet, UNCERTAINTY_METRIC_NAMES, UncertaintyMetrics,
    UncertaintyScore,
};
use serde::{Deserialize, Serialize};
use std::path::Path;
use tch::Device;

/// Metrics of one frame.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ImageResult {
    /// Frame id.
    pub id: String,
    /// Number of sparse input points.
    pub points: usize,
    /// Its metrics.
    pub metrics: Metrics,
    /// Its uncertainty scores (a network with an uncertainty head).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintyMetrics>,
    /// The distance heuristic's on the same depth (a calibrated model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heuristic: Option<UncertaintyMetrics>,
}

/// The uncertainty scores of one predictor with one sparsifier, means over images.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct UncertaintyResult {
    /// The standard deviation threshold of `kept_share` and `kept_rmse`, metres.
    pub max_std: f64,
    /// The network's.
    pub network: UncertaintyMetrics,
    /// The distance heuristic's (a calibrated model).
    pub heuristic: Option<UncertaintyMetrics>,
    /// Mean sparsification curve by the network's uncertainty (100 fractions).
    pub sparsification: Vec<f64>,
    /// Mean oracle curve (by the true error).
    pub oracle: Vec<f64>,
    /// Mean sparsification curve by the heuristic.
    pub heuristic_sparsification: Option<Vec<f64>>,
    /// Observed coverage at [`uncertainty::reliability_levels`], the network's.
    pub reliability: Vec<f64>,
    /// The same, the heuristic's.
    pub heuristic_reliability: Option<Vec<f64>>,
}

/// The standard deviation threshold of the scores without a calibration that names one
/// (metres; the value for rooms).
pub const DEFAULT_MAX_STD: f64 = 0.5;

/// Accumulates per-image uncertainty scores.
#[derive(Default)]
struct UncertaintySum {
    network: Vec<UncertaintyScore>,
    heuristic: Vec<UncertaintyScore>,
}

fn mean_curves(
    scores: &[UncertaintyScore],
    curve: impl Fn(&UncertaintyScore) -> &Vec<f64>,
) -> Vec<f64> {
    let Some(first) = scores.first() else {
        return Vec::new();
    };
    let mut sum = vec![0.0; curve(first).len()];
    for s in scores {
        for (a, v) in sum.iter_mut().zip(curve(s)) {
            *a += v;
        }
    }
    sum.iter().map(|v| v / scores.len() as f64).collect()
}

/// The evaluation of one predictor with one sparsifier.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalResult {
    /// Predictor name.
    pub model: String,
    /// Sparsifier spec.
    pub sparsifier: String,
    /// Frames with valid ground truth that were scored.
    pub images: usize,
    /// Mean number of sparse input points per frame.
    pub mean_points: f64,
    /// Per-image metrics averaged over images.
    pub metrics: Metrics,
    /// Per frame.
    pub per_image: Vec<ImageResult>,
    /// Uncertainty scores (a network with an uncertainty head).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintyResult>,
}

/// One evaluation (`depthfuse eval`): a predictor over a dataset's val split at each sparsifier.
pub struct EvalJob {
    /// The network or classical method.
    pub source: PredictorSource,
    /// Dataset spec (`DIR`, `DIR:nyu|kitti|folder`, `synth:...`).
    pub data: String,
    /// One result per sparsifier (several: a density sweep).
    pub sparsifiers: Vec<Sparsifier>,
    /// At most this many frames.
    pub limit: Option<usize>,
    /// Evaluation crop (None: the dataset's convention).
    pub size: Option<Size>,
    /// Seed of the sparse sampling.
    pub seed: u64,
    /// Where the network runs.
    pub device: Device,
    /// Its arithmetic.
    pub precision: Precision,
    /// The scale frames run at ([`crate::infer::scale`]).
    pub scale: ScaleRule,
    /// Show progress bars.
    pub progress: bool,
}

impl EvalJob {
    /// `source` on the val split of `data` at `sparsifiers`: every frame, crop by the
    /// dataset's convention, seed 0, on the CPU in fp32 at the automatic scale, with progress.
    pub fn new(source: PredictorSource, data: &str, sparsifiers: &[Sparsifier]) -> EvalJob {
        EvalJob {
            source,
            data: data.to_string(),
            sparsifiers: sparsifiers.to_vec(),
            limit: None,
            size: None,
            seed: 0,
            device: Device::Cpu,
            precision: Precision::Fp32,
            scale: ScaleRule::Auto,
            progress: true,
        }
    }

    /// The same job on `device` in `precision`.
    pub fn on(self, device: Device, precision: Precision) -> EvalJob {
        EvalJob {
            device,
            precision,
            ..self
        }
    }

    /// Runs it and writes the result files into `out` ([`write_results`]).
    ///
    /// # Errors
    /// An unreadable dataset or model, a sparsifier the data cannot give, a dataset without
    /// valid ground truth.
    pub fn run(&self, out: &Path) -> Result<Vec<EvalResult>> {
        let (ds, format, native) = open_with_format(&self.data, Split::Val)?;
        let loaded = self
            .source
            .load(self.device, self.precision, self.scale, None)?;
        let predictor = loaded.predictor();
        let (_, val_transform) = TransformConfig::for_format(format, self.size, native);
        let n = self.limit.map_or(ds.len(), |l| l.min(ds.len()));
        let mut results = Vec::new();
        for s in &self.sparsifiers {
            s.check_for(ds.as_ref())?;
            let pipeline =
                Pipeline::new(ds.clone(), val_transform.clone(), s.clone(), self.seed, 2)?;
            let bar = progress_bar(
                self.progress,
                n as u64,
                &format!("eval {} {s}", predictor.name()),
            );
            let r = evaluate(&predictor, &pipeline, self.limit, 4, &|k| bar.inc(k as u64))?;
            bar.finish_and_clear();
            if r.images == 0 {
                return Err(Error::Invalid(format!(
                    "{}: no frame has valid ground truth",
                    ds.describe()
                )));
            }
            results.push(r);
        }
        write_results(out, &results)?;
        Ok(results)
    }
}

/// The console table of results: one row per result with the columns of [`TABLE_METRICS`],
/// then, when a model has them, its uncertainty scores (the network's, then the heuristic's).
pub fn results_table(results: &[EvalResult]) -> String {
    let mut lines = Vec::new();
    let mut header = format!("{:<10} {:<22} {:>7}", "model", "sparsifier", "points");
    for name in TABLE_METRICS {
        header.push_str(&format!(" {:>8}", metric_label(name)));
    }
    header.push_str(&format!(" {:>8}", "images"));
    lines.push(header);
    for r in results {
        let mut line = format!(
            "{:<10} {:<22} {:>7.0}",
            r.model, r.sparsifier, r.mean_points
        );
        for name in TABLE_METRICS {
            let v = r.metrics.get(name).expect("TABLE_METRICS are metric names");
            line.push_str(&format!(" {v:>8.4}"));
        }
        line.push_str(&format!(" {:>8}", r.images));
        lines.push(line);
    }
    if results.iter().any(|r| r.uncertainty.is_some()) {
        let mut header = format!("{:<22} {:<10}", "uncertainty", "of");
        for n in UNCERTAINTY_METRIC_NAMES {
            header.push_str(&format!(" {n:>10}"));
        }
        lines.push(header);
        for r in results {
            let Some(u) = &r.uncertainty else { continue };
            let rows = std::iter::once(("network", Some(&u.network)))
                .chain(std::iter::once(("heuristic", u.heuristic.as_ref())));
            for (who, m) in rows {
                let Some(m) = m else { continue };
                let mut line = format!("{:<22} {:<10}", r.sparsifier, who);
                for v in m.values() {
                    line.push_str(&format!(" {v:>10.4}"));
                }
                lines.push(line);
            }
        }
    }
    lines.join("\n")
}

/// Runs `predictor` over the first `limit` frames of `pipeline` (epoch 0: fixed sparse samples),
/// `batch` frames at a time; `on_batch` is told how many frames were done (for progress bars).
pub fn evaluate(
    predictor: &Predictor,
    pipeline: &Pipeline,
    limit: Option<usize>,
    batch: usize,
    on_batch: &dyn Fn(usize),
) -> Result<EvalResult> {
    let n = limit.map_or(pipeline.dataset.len(), |l| l.min(pipeline.dataset.len()));
    let indices: Vec<usize> = (0..n).collect();
    let mut per_image = Vec::with_capacity(n);
    let calibration: Option<&CalibrationSet> = match predictor {
        Predictor::Network(c) => c.config().calibration.as_ref(),
        Predictor::Classical(_) => None,
    };
    let network_cal = match predictor {
        Predictor::Network(c) => c.calibration(),
        Predictor::Classical(_) => Calibration::laplace(),
    };
    let max_std = calibration.map_or(DEFAULT_MAX_STD, |c| c.max_std);
    let mut sums = UncertaintySum::default();
    for chunk in indices.chunks(batch.max(1)) {
        let items = pipeline.prepare_many(0, chunk)?;
        let preds = predictor.predict_many(&items)?;
        for (item, pred) in items.iter().zip(&preds) {
            let gt = &item.sample.depth;
            // Frames without valid ground truth have no metrics; they are skipped, as in the field.
            let Some(metrics) = Metrics::compute(&pred.depth, gt)? else {
                continue;
            };
            let mut result = ImageResult {
                id: item.sample.id.clone(),
                points: item.sparse.count_valid(),
                metrics,
                uncertainty: None,
                heuristic: None,
            };
            if let Some(std) = &pred.std {
                if let Some(s) = uncertainty::score(&pred.depth, std, gt, &network_cal, max_std)? {
                    result.uncertainty = Some(s.metrics);
                    sums.network.push(s);
                }
                let heuristic_std = calibration.and_then(|c| {
                    c.heuristic
                        .std_map(&pred.depth, &item.sparse, item.sample.intrinsics.fx as f64)
                });
                if let (Some(c), Some(h)) = (calibration, heuristic_std) {
                    let cal = &c.heuristic.calibration;
                    if let Some(s) = uncertainty::score(&pred.depth, &h, gt, cal, max_std)? {
                        result.heuristic = Some(s.metrics);
                        sums.heuristic.push(s);
                    }
                }
            }
            per_image.push(result);
        }
        on_batch(chunk.len());
    }
    let uncertainty = (!sums.network.is_empty()).then(|| {
        let metrics = |v: &[UncertaintyScore]| {
            UncertaintyMetrics::mean(&v.iter().map(|s| s.metrics).collect::<Vec<_>>())
        };
        let has_heuristic = !sums.heuristic.is_empty();
        UncertaintyResult {
            max_std,
            network: metrics(&sums.network),
            heuristic: has_heuristic.then(|| metrics(&sums.heuristic)),
            sparsification: mean_curves(&sums.network, |s| &s.sparsification),
            oracle: mean_curves(&sums.network, |s| &s.oracle),
            heuristic_sparsification: has_heuristic
                .then(|| mean_curves(&sums.heuristic, |s| &s.sparsification)),
            reliability: mean_curves(&sums.network, |s| &s.reliability),
            heuristic_reliability: has_heuristic
                .then(|| mean_curves(&sums.heuristic, |s| &s.reliability)),
        }
    });
    let all: Vec<Metrics> = per_image.iter().map(|r| r.metrics).collect();
    let mean_points =
        per_image.iter().map(|r| r.points as f64).sum::<f64>() / per_image.len().max(1) as f64;
    Ok(EvalResult {
        model: predictor.name(),
        sparsifier: pipeline.sparsifier.to_string(),
        images: per_image.len(),
        mean_points,
        metrics: Metrics::mean(&all),
        per_image,
        uncertainty,
    })
}

/// Writes `metrics.json` (the first sparsifier's metrics at the top level, every sparsifier under
/// `sweep`), `per_image.csv` (every sparsifier) and, with two or more sparsifiers, `density.csv`,
/// `density.json` and `density.png` (RMSE against input points).
pub fn write_results(out: &Path, results: &[EvalResult]) -> Result<()> {
    let Some(first) = results.first() else {
        return Ok(());
    };
    #[derive(Serialize)]
    struct Sweep<'a> {
        sparsifier: &'a str,
        images: usize,
        mean_points: f64,
        #[serde(flatten)]
        metrics: Metrics,
        #[serde(skip_serializing_if = "Option::is_none")]
        uncertainty: Option<serde_json::Value>,
        #[serde(skip_serializing_if = "Option::is_none")]
        uncertainty_heuristic: Option<serde_json::Value>,
    }
    let sweep: Vec<Sweep> = results
        .iter()
        .map(|r| Sweep {
            sparsifier: &r.sparsifier,
            images: r.images,
            mean_points: r.mean_points,
            metrics: r.metrics,
            uncertainty: r
                .uncertainty
                .as_ref()
                .map(|u| uncertainty_json(&u.network, u.max_std)),
            uncertainty_heuristic: r
                .uncertainty
                .as_ref()
                .and_then(|u| u.heuristic.as_ref().map(|h| uncertainty_json(h, u.max_std))),
        })
        .collect();
    let mut top = serde_json::to_value(first.metrics).expect("metrics serialise");
    let obj = top.as_object_mut().expect("an object");
    obj.insert("model".into(), first.model.clone().into());
    obj.insert("sparsifier".into(), first.sparsifier.clone().into());
    obj.insert("images".into(), first.images.into());
    if let Some(u) = &sweep[0].uncertainty {
        obj.insert("uncertainty".into(), u.clone());
    }
    if let Some(u) = &sweep[0].uncertainty_heuristic {
        obj.insert("uncertainty_heuristic".into(), u.clone());
    }
    obj.insert(
        "sweep".into(),
        serde_json::to_value(&sweep).expect("sweep serialises"),
    );
    write_atomic(
        &out.join("metrics.json"),
        &serde_json::to_vec_pretty(&top).expect("json"),
    )?;

    // Uncertainty columns (the network's, then the heuristic's) when any result has them.
    let with_uncertainty = results.iter().any(|r| r.uncertainty.is_some());
    let mut header = format!("model,sparsifier,id,points,{}", Metrics::csv_header());
    if with_uncertainty {
        for prefix in ["", "heuristic_"] {
            for n in UNCERTAINTY_METRIC_NAMES {
                header.push_str(&format!(",{prefix}{n}"));
            }
        }
    }
    let mut csv = header + "\n";
    let cells = |m: &Option<UncertaintyMetrics>| match m {
        Some(m) => m
            .values()
            .iter()
            .map(|v| format!(",{v}"))
            .collect::<String>(),
        None => ",".repeat(UNCERTAINTY_METRIC_NAMES.len()),
    };
    for r in results {
        for i in &r.per_image {
            csv.push_str(&format!(
                "{},{},{},{},{}",
                r.model,
                r.sparsifier,
                i.id,
                i.points,
                i.metrics.csv_row()
            ));
            if with_uncertainty {
                csv.push_str(&cells(&i.uncertainty));
                csv.push_str(&cells(&i.heuristic));
            }
            csv.push('\n');
        }
    }
    write_atomic(&out.join("per_image.csv"), csv.as_bytes())?;
    for r in results {
        if let Some(u) = &r.uncertainty {
            plot_uncertainty(out, r, u, results.len() > 1)?;
        }
    }

    if results.len() > 1 {
        let mut dcsv = format!(
            "model,sparsifier,mean_points,images,{}\n",
            Metrics::csv_header()
        );
        for r in results {
            dcsv.push_str(&format!(
                "{},{},{:.1},{},{}\n",
                r.model,
                r.sparsifier,
                r.mean_points,
                r.images,
                r.metrics.csv_row()
            ));
        }
        write_atomic(&out.join("density.csv"), dcsv.as_bytes())?;
        write_atomic(
            &out.join("density.json"),
            &serde_json::to_vec_pretty(&sweep).expect("json"),
        )?;
        let series = vec![(
            first.model.clone(),
            results
                .iter()
                .map(|r| (r.mean_points, r.metrics.rmse))
                .collect(),
        )];
        plot_density(
            &out.join("density.png"),
            "RMSE against input density",
            "sparse depth points per image",
            &series,
        )?;
    }
    Ok(())
}

/// The file names of the sparsification and reliability plots of `sparsifier`'s result in an
/// eval folder: suffixed with the sparsifier when the folder holds several.
pub fn uncertainty_plot_names(sparsifier: &str, suffixed: bool) -> (String, String) {
    let suffix = if suffixed {
        let clean: String = sparsifier
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect();
        format!("_{clean}")
    } else {
        String::new()
    };
    (
        format!("sparsification{suffix}.png"),
        format!("reliability{suffix}.png"),
    )
}

/// An uncertainty result as JSON, under [`UNCERTAINTY_METRIC_NAMES`] with the threshold.
fn uncertainty_json(m: &UncertaintyMetrics, max_std: f64) -> serde_json::Value {
    let mut obj = serde_json::Map::new();
    for (name, v) in UNCERTAINTY_METRIC_NAMES.iter().zip(m.values()) {
        // NaN (no pixel kept) is not JSON: null.
        obj.insert(
            (*name).into(),
            serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, Into::into),
        );
    }
    obj.insert("max_std".into(), max_std.into());
    serde_json::Value::Object(obj)
}

/// `sparsification.png` (the network's curve, the heuristic's and the oracle) and
/// `reliability.png` (observed against nominal coverage, with the diagonal) for one result;
/// with several sparsifiers the names end in the sparsifier's.
fn plot_uncertainty(
    out: &Path,
    r: &EvalResult,
    u: &UncertaintyResult,
    suffixed: bool,
) -> Result<()> {
    let (sparsification, reliability) = uncertainty_plot_names(&r.sparsifier, suffixed);
    let fractions = |curve: &[f64]| -> Vec<(f64, f64)> {
        curve
            .iter()
            .enumerate()
            .map(|(k, &v)| (k as f64 / uncertainty::SPARSIFICATION_STEPS as f64, v))
            .collect()
    };
    let mut series = vec![(r.model.clone(), fractions(&u.sparsification))];
    if let Some(h) = &u.heuristic_sparsification {
        series.push(("distance heuristic".into(), fractions(h)));
    }
    series.push(("oracle (by true error)".into(), fractions(&u.oracle)));
    depthfuse_core::viz::plot_lines(
        &out.join(sparsification),
        &format!("Sparsification by predicted uncertainty ({})", r.sparsifier),
        "fraction of pixels removed (most uncertain first)",
        "RMSE of the rest / full RMSE",
        &series,
        false,
    )?;
    let levels = uncertainty::reliability_levels();
    let pairs = |observed: &[f64]| -> Vec<(f64, f64)> {
        levels
            .iter()
            .copied()
            .zip(observed.iter().copied())
            .collect()
    };
    let mut series = vec![(r.model.clone(), pairs(&u.reliability))];
    if let Some(h) = &u.heuristic_reliability {
        series.push(("distance heuristic".into(), pairs(h)));
    }
    series.push(("ideal".into(), levels.iter().map(|&p| (p, p)).collect()));
    depthfuse_core::viz::plot_lines(
        &out.join(reliability),
        &format!("Interval coverage ({})", r.sparsifier),
        "nominal coverage of the central interval",
        "observed coverage",
        &series,
        false,
    )?;
    Ok(())
}

/// The density-sweep plot: RMSE against mean input points, log x axis, one line per method.
pub fn plot_density(
    path: &Path,
    title: &str,
    x_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<()> {
    Ok(depthfuse_core::viz::plot_lines(
        path, title, x_label, "RMSE (m)", series, true,
    )?)
}
