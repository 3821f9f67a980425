//! Evaluation: a predictor (a trained network or a classical baseline) over a dataset with one
//! or more sparsifiers; per-image metrics averaged over images (as sparse-to-dense), written as
//! `metrics.json`, `per_image.csv` and, for several sparsifiers, the density sweep
//! (`density.csv`, `density.json`, `density.png`).

use crate::checkpoint::{Completer, FrameRef};
use crate::error::Result;
use crate::loader::{Pipeline, Prepared};
use depthfuse_core::baselines::Baseline;
use depthfuse_core::image::write_atomic;
use depthfuse_core::metrics::Metrics;
use depthfuse_core::{DepthMap, Rgb};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Something that completes depth.
pub enum Predictor<'a> {
    /// A trained network.
    Network(&'a Completer),
    /// A learning-free method.
    Classical(Baseline),
}

impl Predictor<'_> {
    /// Name for tables: the variant or the baseline.
    pub fn name(&self) -> String {
        match self {
            Predictor::Network(c) => c.model.config.variant.to_string(),
            Predictor::Classical(b) => b.name().to_string(),
        }
    }

    /// Dense depth for one frame.
    ///
    /// # Errors
    /// Size mismatch, or no valid sparse point for a classical method.
    pub fn predict(&self, rgb: &Rgb, sparse: &DepthMap) -> Result<DepthMap> {
        match self {
            Predictor::Network(c) => c.predict(rgb, sparse),
            Predictor::Classical(b) => {
                sparse.check_size(rgb.width, rgb.height, "sparse depth")?;
                Ok(b.complete_frame(sparse)?)
            }
        }
    }

    /// Dense depth for one frame with its camera's intrinsics if known (a network uses them for
    /// its scale, [`crate::scale`]; a classical method does not need them).
    ///
    /// # Errors
    /// Size mismatch, or no valid sparse point for a classical method.
    pub fn predict_frame(&self, frame: &FrameRef) -> Result<DepthMap> {
        match self {
            Predictor::Network(c) => Ok(c.complete(&[*frame])?.remove(0)),
            Predictor::Classical(_) => self.predict(frame.rgb, frame.sparse),
        }
    }

    /// Dense depth for prepared frames, in order, each with its own intrinsics (a network runs
    /// them at its training scale, [`crate::scale`]); a network runs them as one batch when their
    /// sizes and cameras agree.
    pub fn predict_many(&self, items: &[Prepared]) -> Result<Vec<DepthMap>> {
        let frames: Vec<FrameRef> = items
            .iter()
            .map(|p| FrameRef {
                rgb: &p.sample.rgb,
                sparse: &p.sparse,
                intrinsics: Some(&p.sample.intrinsics),
            })
            .collect();
        match self {
            Predictor::Network(c) => c
                .complete(&frames)
                .or_else(|_| frames.iter().map(|f| self.predict_frame(f)).collect()),
            Predictor::Classical(_) => items
                .iter()
                .map(|p| self.predict(&p.sample.rgb, &p.sparse))
                .collect(),
        }
    }
}

/// Metrics of one frame.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ImageResult {
    /// Frame id.
    pub id: String,
    /// Number of sparse input points.
    pub points: usize,
    /// Its metrics.
    pub metrics: Metrics,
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
    for chunk in indices.chunks(batch.max(1)) {
        let items = pipeline.prepare_many(0, chunk)?;
        let preds = predictor.predict_many(&items)?;
        for (item, pred) in items.iter().zip(&preds) {
            // Frames without valid ground truth have no metrics; they are skipped, as in the field.
            if let Some(metrics) = Metrics::compute(pred, &item.sample.depth)? {
                per_image.push(ImageResult {
                    id: item.sample.id.clone(),
                    points: item.sparse.count_valid(),
                    metrics,
                });
            }
        }
        on_batch(chunk.len());
    }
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
    }
    let sweep: Vec<Sweep> = results
        .iter()
        .map(|r| Sweep {
            sparsifier: &r.sparsifier,
            images: r.images,
            mean_points: r.mean_points,
            metrics: r.metrics,
        })
        .collect();
    let mut top = serde_json::to_value(first.metrics).expect("metrics serialise");
    let obj = top.as_object_mut().expect("an object");
    obj.insert("model".into(), first.model.clone().into());
    obj.insert("sparsifier".into(), first.sparsifier.clone().into());
    obj.insert("images".into(), first.images.into());
    obj.insert(
        "sweep".into(),
        serde_json::to_value(&sweep).expect("sweep serialises"),
    );
    write_atomic(
        &out.join("metrics.json"),
        &serde_json::to_vec_pretty(&top).expect("json"),
    )?;

    let mut csv = format!("model,sparsifier,id,points,{}\n", Metrics::csv_header());
    for r in results {
        for i in &r.per_image {
            csv.push_str(&format!(
                "{},{},{},{},{}\n",
                r.model,
                r.sparsifier,
                i.id,
                i.points,
                i.metrics.csv_row()
            ));
        }
    }
    write_atomic(&out.join("per_image.csv"), csv.as_bytes())?;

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
