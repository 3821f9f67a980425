//! The standard depth-completion metrics (paper eq. 6-7; sparse-to-dense `metrics.py`), computed
//! once on one valid mask. [`METRIC_NAMES`] is the one list of names: CSV, console, JSON and the
//! HTML report all read it, so they cannot drift apart.
//!
//! Conventions:
//! - A pixel counts when its ground truth is finite and > 0.
//! - Depths are in metres; RMSE and MAE are in m, iRMSE and iMAE in 1/m (sparse-to-dense). The
//!   KITTI benchmark reports RMSE/MAE in mm and iRMSE/iMAE in 1/km, i.e. x1000 for each.
//! - Predictions are clamped to >= [`MIN_PRED`] (1 mm) before log10, ratios and inverses, so a
//!   zero or negative prediction gives a large but finite error instead of NaN or infinity. RMSE,
//!   MAE and REL use the prediction as it is.
//! - A data set's score is the mean of per-image scores ([`Metrics::mean`]), as the field does,
//!   not a pooling of all pixels.

use crate::error::{Error, Result};
use crate::image::DepthMap;
use serde::{Deserialize, Serialize};

/// Names of the metrics, in the order of the fields of [`Metrics`] and of [`Metrics::values`].
pub const METRIC_NAMES: [&str; 9] = [
    "rmse", "mae", "rel", "lg10", "delta1", "delta2", "delta3", "irmse", "imae",
];

/// The columns of a console table of results: a subset of [`METRIC_NAMES`], in its order.
pub const TABLE_METRICS: [&str; 4] = ["rmse", "mae", "rel", "delta1"];

/// The columns of the paper's Tables I and II.
pub const PAPER_METRICS: [&str; 5] = ["rmse", "rel", "delta1", "delta2", "delta3"];

/// The label of metric `name` in a table header: `RMSE`, `MAE`, `REL`, `log10`, `delta1`, ...
pub fn metric_label(name: &str) -> String {
    match name {
        "lg10" => "log10".to_string(),
        n if n.starts_with("delta") => n.to_string(),
        n => n.to_uppercase(),
    }
}

/// Predictions below this (metres) are raised to it before log10, ratios and inverses.
pub const MIN_PRED: f64 = 1e-3;

/// Whether a larger value of metric `name` is better (the deltas) rather than worse (the errors).
/// `None` for an unknown name.
pub fn higher_is_better(name: &str) -> Option<bool> {
    METRIC_NAMES
        .contains(&name)
        .then(|| name.starts_with("delta"))
}

/// The metrics of one image (or a mean over images). Field order is [`METRIC_NAMES`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Root mean squared error, m.
    pub rmse: f64,
    /// Mean absolute error, m.
    pub mae: f64,
    /// Mean absolute relative error |p - t| / t.
    pub rel: f64,
    /// Mean |log10 p - log10 t|.
    pub lg10: f64,
    /// Fraction of pixels with max(p/t, t/p) < 1.25.
    pub delta1: f64,
    /// Fraction of pixels with max(p/t, t/p) < 1.25^2.
    pub delta2: f64,
    /// Fraction of pixels with max(p/t, t/p) < 1.25^3.
    pub delta3: f64,
    /// RMSE of inverse depth, 1/m (x1000 for KITTI's 1/km).
    pub irmse: f64,
    /// MAE of inverse depth, 1/m (x1000 for KITTI's 1/km).
    pub imae: f64,
}

impl Metrics {
    /// Metrics of `pred` against `gt` over the pixels where `gt` is finite and > 0.
    ///
    /// Returns `Ok(None)` when `gt` has no valid pixel (the image cannot be scored; callers skip
    /// it rather than average in zeros).
    ///
    /// # Errors
    /// [`Error::Invalid`] when the sizes differ (both are named) or when `pred` holds a NaN or an
    /// infinity anywhere (the first such pixel and the count are named): a non-finite prediction
    /// is a bug upstream and must not be averaged away.
    pub fn compute(pred: &DepthMap, gt: &DepthMap) -> Result<Option<Metrics>> {
        if pred.width() != gt.width() || pred.height() != gt.height() {
            return Err(Error::Invalid(format!(
                "metrics: prediction is {}x{} but ground truth is {}x{} (WxH)",
                pred.width(),
                pred.height(),
                gt.width(),
                gt.height()
            )));
        }
        let bad: Vec<usize> = (0..pred.data().len())
            .filter(|&i| !pred.data()[i].is_finite())
            .collect();
        if let Some(&first) = bad.first() {
            return Err(Error::Invalid(format!(
                "metrics: prediction has {} non-finite values, first {} at (x={}, y={})",
                bad.len(),
                pred.data()[first],
                first % pred.width(),
                first / pred.width()
            )));
        }
        let mut acc = [0.0f64; 9];
        let mut n = 0usize;
        let thresholds = [1.25f64, 1.25 * 1.25, 1.25 * 1.25 * 1.25];
        for (&p, &t) in pred.data().iter().zip(gt.data()) {
            if !(t.is_finite() && t > 0.0) {
                continue;
            }
            let (p, t) = (p as f64, t as f64);
            let pc = p.max(MIN_PRED);
            let err = (p - t).abs();
            let ratio = (pc / t).max(t / pc);
            let inv_err = (1.0 / pc - 1.0 / t).abs();
            acc[0] += err * err;
            acc[1] += err;
            acc[2] += err / t;
            acc[3] += (pc.log10() - t.log10()).abs();
            for (k, th) in thresholds.iter().enumerate() {
                acc[4 + k] += (ratio < *th) as u8 as f64;
            }
            acc[7] += inv_err * inv_err;
            acc[8] += inv_err;
            n += 1;
        }
        if n == 0 {
            return Ok(None);
        }
        let mut v = acc.map(|a| a / n as f64);
        v[0] = v[0].sqrt();
        v[7] = v[7].sqrt();
        Ok(Some(Metrics::from_values(v)))
    }

    /// The values in the order of [`METRIC_NAMES`].
    pub fn values(&self) -> [f64; 9] {
        [
            self.rmse,
            self.mae,
            self.rel,
            self.lg10,
            self.delta1,
            self.delta2,
            self.delta3,
            self.irmse,
            self.imae,
        ]
    }

    /// Metrics from values in the order of [`METRIC_NAMES`].
    pub fn from_values(v: [f64; 9]) -> Metrics {
        Metrics {
            rmse: v[0],
            mae: v[1],
            rel: v[2],
            lg10: v[3],
            delta1: v[4],
            delta2: v[5],
            delta3: v[6],
            irmse: v[7],
            imae: v[8],
        }
    }

    /// The value of metric `name` (one of [`METRIC_NAMES`]); `None` for an unknown name.
    pub fn get(&self, name: &str) -> Option<f64> {
        METRIC_NAMES
            .iter()
            .position(|&n| n == name)
            .map(|i| self.values()[i])
    }

    /// The mean of per-image metrics, each image weighing the same (the field's convention; RMSE
    /// is the mean of per-image RMSEs, not the RMSE of all pixels pooled). An empty slice gives
    /// all-NaN metrics, which no caller can mistake for a perfect score.
    pub fn mean(per_image: &[Metrics]) -> Metrics {
        if per_image.is_empty() {
            return Metrics::from_values([f64::NAN; 9]);
        }
        let mut sum = [0.0f64; 9];
        for m in per_image {
            for (s, v) in sum.iter_mut().zip(m.values()) {
                *s += v;
            }
        }
        Metrics::from_values(sum.map(|s| s / per_image.len() as f64))
    }

    /// The CSV header: the metric names joined by commas.
    pub fn csv_header() -> String {
        METRIC_NAMES.join(",")
    }

    /// The values as one CSV row in the order of [`Metrics::csv_header`] (shortest form that
    /// reads back to the same f64).
    pub fn csv_row(&self) -> String {
        self.values()
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(",")
    }
}

impl std::fmt::Display for Metrics {
    /// `rmse=0.1234 mae=... ` with four decimals, for logs and consoles.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, (name, v)) in METRIC_NAMES.iter().zip(self.values()).enumerate() {
            if i > 0 {
                write!(f, " ")?;
            }
            write!(f, "{name}={v:.4}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(w: usize, h: usize, v: &[f32]) -> DepthMap {
        DepthMap::new(w, h, v.to_vec()).unwrap()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9 * (1.0 + b.abs())
    }

    #[test]
    fn hand_computed_2x2_with_an_invalid_pixel() {
        // gt (1, 2, 0, 4): the third pixel is invalid, so its wild prediction must not count.
        let gt = map(2, 2, &[1.0, 2.0, 0.0, 4.0]);
        let pred = map(2, 2, &[1.0, 3.0, 100.0, 2.0]);
        let m = Metrics::compute(&pred, &gt).unwrap().unwrap();
        // errors 0, 1, 2 -> mse 5/3
        assert!(close(m.rmse, (5.0f64 / 3.0).sqrt()));
        assert!(close(m.mae, 1.0));
        // rel 0, 1/2, 1/2
        assert!(close(m.rel, 1.0 / 3.0));
        // |log10| 0, log10 1.5, log10 2
        assert!(close(m.lg10, (1.5f64.log10() + 2f64.log10()) / 3.0));
        // ratios 1, 1.5, 2: < 1.25 once; < 1.5625 twice; < 1.953125 twice
        assert!(close(m.delta1, 1.0 / 3.0));
        assert!(close(m.delta2, 2.0 / 3.0));
        assert!(close(m.delta3, 2.0 / 3.0));
        // inverse errors 0, |1/3 - 1/2| = 1/6, |1/2 - 1/4| = 1/4
        let (a, b) = (1.0 / 6.0, 1.0 / 4.0);
        assert!(close(m.irmse, ((a * a + b * b) / 3.0f64).sqrt()));
        assert!(close(m.imae, (a + b) / 3.0));
    }

    #[test]
    fn perfect_prediction_gives_zero_errors_and_unit_deltas() {
        let gt = map(3, 1, &[0.5, 7.0, 80.0]);
        let m = Metrics::compute(&gt, &gt).unwrap().unwrap();
        assert_eq!(
            m,
            Metrics {
                delta1: 1.0,
                delta2: 1.0,
                delta3: 1.0,
                ..Metrics::default()
            }
        );
    }

    #[test]
    fn per_image_mean_differs_from_pixel_pooling() {
        // Image A: one pixel, error 2. Image B: three pixels, error 0.
        let a = Metrics::compute(&map(1, 1, &[3.0]), &map(1, 1, &[1.0]))
            .unwrap()
            .unwrap();
        let b = Metrics::compute(&map(3, 1, &[1.0; 3]), &map(3, 1, &[1.0; 3]))
            .unwrap()
            .unwrap();
        let mean = Metrics::mean(&[a, b]);
        // Per image: (2 + 0) / 2 = 1. Pooled would be sqrt(4 / 4) = 1 for RMSE and 2/4 for MAE.
        assert!(close(mean.rmse, 1.0));
        assert!(close(mean.mae, 1.0));
        assert!(close(mean.delta1, 0.5));
        let pooled = Metrics::compute(&map(4, 1, &[3.0, 1.0, 1.0, 1.0]), &map(4, 1, &[1.0; 4]))
            .unwrap()
            .unwrap();
        assert!(close(pooled.mae, 0.5));
        assert!(close(pooled.delta1, 0.75));
        assert!(Metrics::mean(&[]).rmse.is_nan());
    }

    #[test]
    fn no_valid_gt_size_mismatch_and_nan_prediction() {
        let gt = map(2, 1, &[0.0, f32::NAN]);
        assert_eq!(
            Metrics::compute(&map(2, 1, &[1.0, 1.0]), &gt).unwrap(),
            None
        );
        let err = Metrics::compute(&map(1, 2, &[1.0, 1.0]), &gt)
            .unwrap_err()
            .to_string();
        assert!(err.contains("1x2") && err.contains("2x1"), "{err}");
        let err = Metrics::compute(&map(2, 1, &[1.0, f32::INFINITY]), &map(2, 1, &[1.0, 1.0]))
            .unwrap_err()
            .to_string();
        assert!(err.contains("non-finite") && err.contains("x=1"), "{err}");
    }

    #[test]
    fn zero_prediction_is_clamped_not_infinite() {
        let m = Metrics::compute(&map(1, 1, &[0.0]), &map(1, 1, &[1.0]))
            .unwrap()
            .unwrap();
        assert!(close(m.lg10, 3.0));
        assert!(close(m.imae, 999.0));
        assert!(close(m.rel, 1.0));
        assert_eq!(m.delta3, 0.0);
    }

    #[test]
    fn names_values_get_and_csv_agree() {
        let m = Metrics::from_values([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.5]);
        for (i, name) in METRIC_NAMES.iter().enumerate() {
            assert_eq!(m.get(name), Some(m.values()[i]));
        }
        assert_eq!(m.get("nope"), None);
        assert_eq!(
            Metrics::csv_header(),
            "rmse,mae,rel,lg10,delta1,delta2,delta3,irmse,imae"
        );
        assert_eq!(m.csv_row(), "1,2,3,4,5,6,7,8,9.5");
        // JSON keys are the same names.
        let json = serde_json::to_value(m).unwrap();
        let keys: Vec<&String> = json.as_object().unwrap().keys().collect();
        assert_eq!(keys.len(), 9);
        for name in METRIC_NAMES {
            assert!(json.get(name).is_some(), "{name}");
        }
        assert_eq!(higher_is_better("delta2"), Some(true));
        assert_eq!(higher_is_better("rmse"), Some(false));
        assert_eq!(higher_is_better("x"), None);
        assert!(m.to_string().starts_with("rmse=1.0000 mae=2.0000"));
    }
}
