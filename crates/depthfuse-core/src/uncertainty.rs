//! Per-pixel predictive uncertainty: its calibration and its scores.
//!
//! A network with an uncertainty head predicts, beside each depth, the scale `b` of a Laplace
//! distribution of the error (the partner of the L1 loss: its negative log-likelihood is
//! `ln 2b + |e| / b`). This module holds what needs no network:
//! - [`Calibration`]: a scale factor fitted on a calibration split (the Laplace maximum
//!   likelihood) and the empirical quantiles of the normalised error there, so that intervals
//!   cover what they claim even where the error is not Laplace-shaped;
//! - [`DistanceHeuristic`]: the obvious baseline, an uncertainty that grows with the distance to
//!   the nearest measurement, fitted on the same split;
//! - [`score`]: NLL, AUSE against RMSE (pNCNN's sparsification curves), interval coverage and
//!   the share and RMSE of the pixels kept under a standard-deviation threshold.
//!
//! Everything works on the standard deviation `std` in metres, what users see; the calibrated
//! Laplace scale is `std / std_factor`.

use crate::error::{Error, Result};
use crate::image::DepthMap;
use serde::{Deserialize, Serialize};

/// The central intervals whose coverage is reported (50, 68, 90 and 95%).
pub const COVERAGE_LEVELS: [f64; 4] = [0.5, 0.68, 0.9, 0.95];

/// The nominal levels of the reliability diagram: 5%, 10%, ..., 95%, and 99%.
pub fn reliability_levels() -> Vec<f64> {
    (1..=19).map(|k| k as f64 * 0.05).chain([0.99]).collect()
}

/// Names of the uncertainty metrics, in the order of [`UncertaintyMetrics::values`].
pub const UNCERTAINTY_METRIC_NAMES: [&str; 8] = [
    "nll",
    "ause_rmse",
    "cov50",
    "cov68",
    "cov90",
    "cov95",
    "kept_share",
    "kept_rmse",
];

/// Fractions removed in a sparsification curve: 0, 0.01, ..., 0.99.
pub const SPARSIFICATION_STEPS: usize = 100;

/// Levels of [`Calibration::quantiles`]: 0.01, 0.02, ..., 0.99.
const QUANTILE_STEPS: usize = 99;

/// At most this many pixels are kept for a fit (every k-th of a split's pixels).
pub const MAX_FIT_SAMPLES: usize = 2_000_000;

/// The smallest Laplace scale scored (metres): a zero scale would make the NLL infinite.
const MIN_SCALE: f64 = 1e-6;

/// How a raw uncertainty becomes calibrated intervals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// The factor on the raw Laplace scale: the maximum-likelihood fit on the calibration split,
    /// the mean of |error| / raw scale.
    pub scale: f64,
    /// Standard deviation over calibrated scale: sqrt(2) for a Laplace error; the calibration
    /// split's root mean square of |error| / calibrated scale after fitting.
    pub std_factor: f64,
    /// Quantiles of |error| / calibrated scale at 1%, 2%, ..., 99% on the calibration split
    /// (non-decreasing): the half-width of the central p interval is the p quantile times the
    /// calibrated scale.
    pub quantiles: Vec<f64>,
}

impl Calibration {
    /// The uncalibrated Laplace: scale 1, std sqrt(2) b, quantiles of |e| / b = -ln(1 - p).
    pub fn laplace() -> Calibration {
        Calibration {
            scale: 1.0,
            std_factor: std::f64::consts::SQRT_2,
            quantiles: (1..=QUANTILE_STEPS)
                .map(|k| -(1.0 - k as f64 / 100.0).ln())
                .collect(),
        }
    }

    /// Fits a calibration to pixels with absolute errors `abs_err` and raw Laplace scales `raw`
    /// (metres; the same length).
    ///
    /// # Errors
    /// No pixel, lengths that differ, or a negative, zero or non-finite value.
    pub fn fit(abs_err: &[f32], raw: &[f32]) -> Result<Calibration> {
        if abs_err.len() != raw.len() {
            return Err(Error::Invalid(format!(
                "calibration: {} errors but {} scales",
                abs_err.len(),
                raw.len()
            )));
        }
        if abs_err.is_empty() {
            return Err(Error::Invalid(
                "calibration: no pixel with ground truth to fit on".into(),
            ));
        }
        if let Some(i) = (0..raw.len())
            .find(|&i| !(raw[i].is_finite() && raw[i] > 0.0 && abs_err[i].is_finite()))
        {
            return Err(Error::Invalid(format!(
                "calibration: pixel {i} has scale {} and error {} (scales must be finite and > 0)",
                raw[i], abs_err[i]
            )));
        }
        let n = raw.len() as f64;
        let ratios: Vec<f64> = abs_err
            .iter()
            .zip(raw)
            .map(|(&e, &b)| e as f64 / b as f64)
            .collect();
        let scale = (ratios.iter().sum::<f64>() / n).max(MIN_SCALE);
        let mut z: Vec<f64> = ratios.iter().map(|r| r / scale).collect();
        let std_factor = (z.iter().map(|v| v * v).sum::<f64>() / n)
            .sqrt()
            .max(MIN_SCALE);
        z.sort_by(f64::total_cmp);
        let quantiles = (1..=QUANTILE_STEPS)
            .map(|k| quantile_sorted(&z, k as f64 / 100.0))
            .collect();
        Ok(Calibration {
            scale,
            std_factor,
            quantiles,
        })
    }

    /// Checks what a config file may hold: finite positive factors, 99 finite non-decreasing
    /// quantiles.
    ///
    /// # Errors
    /// The first field that is not.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(Error::Invalid(format!("calibration: {what}")));
        for (name, v) in [("scale", self.scale), ("std_factor", self.std_factor)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} = {v} must be finite and > 0"));
            }
        }
        if self.quantiles.len() != QUANTILE_STEPS {
            return bad(format!(
                "{} quantiles, expected {QUANTILE_STEPS} (1% to 99%)",
                self.quantiles.len()
            ));
        }
        if self.quantiles.iter().any(|q| !(q.is_finite() && *q >= 0.0))
            || self.quantiles.windows(2).any(|w| w[1] < w[0])
        {
            return bad("quantiles must be finite, >= 0 and non-decreasing".into());
        }
        Ok(())
    }

    /// The standard deviation (metres) for a raw Laplace scale.
    pub fn std(&self, raw: f64) -> f64 {
        self.std_factor * self.scale * raw
    }

    /// The half-width of the central interval of level `p` (in (0, 1)) for standard deviation
    /// `std`; levels between the 1% steps are interpolated linearly, and outside 1-99% held at
    /// the end quantiles.
    pub fn half_width(&self, std: f64, p: f64) -> f64 {
        let x = (p * 100.0).clamp(1.0, QUANTILE_STEPS as f64) - 1.0;
        let (i, t) = (x.floor() as usize, x - x.floor());
        let q = if i + 1 < self.quantiles.len() {
            self.quantiles[i] * (1.0 - t) + self.quantiles[i + 1] * t
        } else {
            self.quantiles[i]
        };
        std / self.std_factor * q
    }

    /// The Laplace negative log-likelihood of an absolute error `abs_err` under standard
    /// deviation `std`.
    pub fn nll(&self, abs_err: f64, std: f64) -> f64 {
        let b = (std / self.std_factor).max(MIN_SCALE);
        (2.0 * b).ln() + abs_err / b
    }
}

/// The `p` quantile of sorted values (linear between order statistics).
fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    let x = p * (sorted.len() - 1) as f64;
    let (i, t) = (x.floor() as usize, x - x.floor());
    match sorted.get(i + 1) {
        Some(next) => sorted[i] * (1.0 - t) + next * t,
        None => sorted[i],
    }
}

/// The baseline uncertainty: a Laplace scale `(a + c theta)`, times the predicted depth when
/// `relative`, with `theta` the angle (radians, pixels over the focal length) to the nearest
/// measurement. Fitted by maximum likelihood on the calibration split, both forms tried and the
/// likelier kept, so that the network is compared with the best of the obvious heuristic.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistanceHeuristic {
    /// Scale at a measurement (metres, or a fraction of the depth when `relative`).
    pub a: f64,
    /// Growth per radian from the nearest measurement.
    pub c: f64,
    /// Whether the scale is relative to the predicted depth.
    pub relative: bool,
    /// Its intervals, fitted on the same split.
    pub calibration: Calibration,
}

impl DistanceHeuristic {
    /// Fits the heuristic to pixels with absolute errors `abs_err`, angles `theta` to the nearest
    /// measurement and predicted depths `pred` (the same length).
    ///
    /// For a fixed ratio r = c / a the likeliest `a` is the mean of |e| / g with g = 1 + r theta
    /// (times the depth when relative), so the search is over r alone: a log grid from 0.01 to
    /// 10^5 per radian, and r = 0.
    ///
    /// # Errors
    /// As [`Calibration::fit`], or lengths that differ.
    pub fn fit(abs_err: &[f32], theta: &[f32], pred: &[f32]) -> Result<DistanceHeuristic> {
        if theta.len() != abs_err.len() || pred.len() != abs_err.len() {
            return Err(Error::Invalid(format!(
                "distance heuristic: {} errors, {} distances, {} depths",
                abs_err.len(),
                theta.len(),
                pred.len()
            )));
        }
        if abs_err.is_empty() {
            return Err(Error::Invalid(
                "distance heuristic: no pixel with ground truth to fit on".into(),
            ));
        }
        let n = abs_err.len() as f64;
        let ratios =
            std::iter::once(0.0).chain((0..=70).map(|k| 10f64.powf(-2.0 + k as f64 / 10.0)));
        let mut best: Option<(f64, f64, f64, bool)> = None;
        for relative in [false, true] {
            for r in ratios.clone() {
                let g = |i: usize| {
                    let base = 1.0 + r * theta[i] as f64;
                    if relative {
                        base * (pred[i] as f64).max(1e-3)
                    } else {
                        base
                    }
                };
                let (mut sum_ratio, mut sum_log) = (0.0, 0.0);
                for (i, &e) in abs_err.iter().enumerate() {
                    let gi = g(i);
                    sum_ratio += e as f64 / gi;
                    sum_log += gi.ln();
                }
                let a = (sum_ratio / n).max(MIN_SCALE);
                // The mean NLL at the likeliest a: ln 2a + mean ln g + 1.
                let nll = (2.0 * a).ln() + sum_log / n + 1.0;
                if best.is_none_or(|b| nll < b.0) {
                    best = Some((nll, a, r, relative));
                }
            }
        }
        let (_, a, r, relative) = best.expect("at least one candidate");
        let mut h = DistanceHeuristic {
            a,
            c: a * r,
            relative,
            calibration: Calibration::laplace(),
        };
        let raw: Vec<f32> = (0..abs_err.len())
            .map(|i| h.raw_scale(theta[i] as f64, pred[i] as f64) as f32)
            .collect();
        h.calibration = Calibration::fit(abs_err, &raw)?;
        Ok(h)
    }

    /// The raw Laplace scale at angle `theta` from the nearest measurement, for depth `pred`.
    pub fn raw_scale(&self, theta: f64, pred: f64) -> f64 {
        let base = (self.a + self.c * theta).max(MIN_SCALE);
        if self.relative {
            base * pred.max(1e-3)
        } else {
            base
        }
    }

    /// The heuristic's standard deviation map for prediction `pred`, from the sparse input it
    /// was made from and the focal length `focal_px`. `None` when the input has no point.
    pub fn std_map(&self, pred: &DepthMap, sparse: &DepthMap, focal_px: f64) -> Option<DepthMap> {
        let dist = crate::baselines::nearest::distances(sparse)?;
        let data = dist
            .iter()
            .zip(pred.data())
            .map(|(&d, &p)| {
                self.calibration
                    .std(self.raw_scale(d as f64 / focal_px, p as f64)) as f32
            })
            .collect();
        DepthMap::new(pred.width(), pred.height(), data).ok()
    }
}

/// Everything fitted on a calibration split and stored with a model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSet {
    /// The network's own uncertainty.
    pub network: Calibration,
    /// The baseline it is compared with.
    pub heuristic: DistanceHeuristic,
    /// The standard deviation (metres) above which a pixel counts as untrustworthy in the
    /// scores (`kept_share`, `kept_rmse`); `complete --max-std` takes its own.
    pub max_std: f64,
    /// What it was fitted on (data spec, sparsifier, frames).
    pub fitted_on: String,
}

impl CalibrationSet {
    /// Checks both calibrations and the threshold.
    ///
    /// # Errors
    /// The first invalid field.
    pub fn validate(&self) -> Result<()> {
        self.network.validate()?;
        self.heuristic.calibration.validate()?;
        if !(self.max_std.is_finite() && self.max_std > 0.0) {
            return Err(Error::Invalid(format!(
                "calibration: max_std = {} must be finite and > 0",
                self.max_std
            )));
        }
        if !(self.heuristic.a.is_finite()
            && self.heuristic.a > 0.0
            && self.heuristic.c.is_finite()
            && self.heuristic.c >= 0.0)
        {
            return Err(Error::Invalid(
                "calibration: the heuristic's a must be > 0 and c >= 0".into(),
            ));
        }
        Ok(())
    }
}

/// The uncertainty scores of one image (or a mean over images).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UncertaintyMetrics {
    /// Mean Laplace negative log-likelihood of the ground truth (nats per pixel; depth in m).
    pub nll: f64,
    /// Area between the RMSE sparsification curve and its oracle, both normalised by the full
    /// map's RMSE (pNCNN): 0 is a perfect ranking of the pixels by their error.
    pub ause_rmse: f64,
    /// Share of pixels inside the central 50% interval.
    pub cov50: f64,
    /// ... the central 68% interval.
    pub cov68: f64,
    /// ... the central 90% interval.
    pub cov90: f64,
    /// ... the central 95% interval.
    pub cov95: f64,
    /// Share of pixels whose standard deviation is at most the threshold.
    pub kept_share: f64,
    /// RMSE over those pixels (m); NaN when none is kept, and left out of means.
    pub kept_rmse: f64,
}

impl UncertaintyMetrics {
    /// The values in the order of [`UNCERTAINTY_METRIC_NAMES`].
    pub fn values(&self) -> [f64; 8] {
        [
            self.nll,
            self.ause_rmse,
            self.cov50,
            self.cov68,
            self.cov90,
            self.cov95,
            self.kept_share,
            self.kept_rmse,
        ]
    }

    fn from_values(v: [f64; 8]) -> Self {
        UncertaintyMetrics {
            nll: v[0],
            ause_rmse: v[1],
            cov50: v[2],
            cov68: v[3],
            cov90: v[4],
            cov95: v[5],
            kept_share: v[6],
            kept_rmse: v[7],
        }
    }

    /// The value of metric `name`, one of [`UNCERTAINTY_METRIC_NAMES`].
    pub fn get(&self, name: &str) -> Option<f64> {
        UNCERTAINTY_METRIC_NAMES
            .iter()
            .position(|&n| n == name)
            .map(|i| self.values()[i])
    }

    /// The mean over images, each weighing the same; a NaN (`kept_rmse` of an image that keeps
    /// no pixel) is left out of its metric's mean. Empty: all NaN.
    pub fn mean(per_image: &[UncertaintyMetrics]) -> UncertaintyMetrics {
        let mut out = [f64::NAN; 8];
        for (k, o) in out.iter_mut().enumerate() {
            let v: Vec<f64> = per_image
                .iter()
                .map(|m| m.values()[k])
                .filter(|v| !v.is_nan())
                .collect();
            if !v.is_empty() {
                *o = v.iter().sum::<f64>() / v.len() as f64;
            }
        }
        UncertaintyMetrics::from_values(out)
    }
}

/// One image's scores with the curves behind them.
#[derive(Clone, Debug, PartialEq)]
pub struct UncertaintyScore {
    /// The scores.
    pub metrics: UncertaintyMetrics,
    /// RMSE of the pixels left after removing the fraction k / 100 with the highest predicted
    /// uncertainty, over the full map's RMSE, k = 0..100.
    pub sparsification: Vec<f64>,
    /// The same, removing the pixels with the largest true error (the oracle).
    pub oracle: Vec<f64>,
    /// Observed coverage at each of [`reliability_levels`].
    pub reliability: Vec<f64>,
}

/// Scores a standard-deviation map `std` of prediction `pred` against ground truth `gt` over the
/// pixels where `gt` is finite and > 0, with intervals from `cal` and the `max_std` threshold.
/// `Ok(None)` when `gt` has no valid pixel.
///
/// # Errors
/// Maps of different sizes, or a non-finite or negative standard deviation at a scored pixel.
pub fn score(
    pred: &DepthMap,
    std: &DepthMap,
    gt: &DepthMap,
    cal: &Calibration,
    max_std: f64,
) -> Result<Option<UncertaintyScore>> {
    for (m, name) in [(pred, "prediction"), (std, "standard deviation")] {
        if (m.width(), m.height()) != (gt.width(), gt.height()) {
            return Err(Error::Invalid(format!(
                "uncertainty: {name} is {}x{} but ground truth is {}x{} (WxH)",
                m.width(),
                m.height(),
                gt.width(),
                gt.height()
            )));
        }
    }
    let mut err = Vec::new();
    let mut sd = Vec::new();
    for i in 0..gt.data().len() {
        let t = gt.data()[i];
        if !(t.is_finite() && t > 0.0) {
            continue;
        }
        let s = std.data()[i];
        if !(s.is_finite() && s >= 0.0) {
            return Err(Error::Invalid(format!(
                "uncertainty: standard deviation {s} at (x={}, y={})",
                i % gt.width(),
                i / gt.width()
            )));
        }
        err.push((pred.data()[i] as f64 - t as f64).abs());
        sd.push(s as f64);
    }
    if err.is_empty() {
        return Ok(None);
    }
    let n = err.len() as f64;
    let nll = err
        .iter()
        .zip(&sd)
        .map(|(&e, &s)| cal.nll(e, s))
        .sum::<f64>()
        / n;
    let coverage = |p: f64| {
        err.iter()
            .zip(&sd)
            .filter(|&(&e, &s)| e <= cal.half_width(s, p))
            .count() as f64
            / n
    };
    let cov = COVERAGE_LEVELS.map(coverage);
    let reliability = reliability_levels().into_iter().map(coverage).collect();
    let kept: Vec<f64> = err
        .iter()
        .zip(&sd)
        .filter(|&(_, &s)| s <= max_std)
        .map(|(&e, _)| e)
        .collect();
    let kept_share = kept.len() as f64 / n;
    let kept_rmse = if kept.is_empty() {
        f64::NAN
    } else {
        (kept.iter().map(|e| e * e).sum::<f64>() / kept.len() as f64).sqrt()
    };
    let sparsification = sparsification_curve(&err, &sd);
    let oracle = sparsification_curve(&err, &err);
    let ause_rmse = sparsification
        .iter()
        .zip(&oracle)
        .map(|(s, o)| s - o)
        .sum::<f64>()
        / SPARSIFICATION_STEPS as f64;
    Ok(Some(UncertaintyScore {
        metrics: UncertaintyMetrics {
            nll,
            ause_rmse,
            cov50: cov[0],
            cov68: cov[1],
            cov90: cov[2],
            cov95: cov[3],
            kept_share,
            kept_rmse,
        },
        sparsification,
        oracle,
        reliability,
    }))
}

/// The RMSE of the pixels left after removing the fraction k / 100 (k = 0..100) of the pixels
/// with the largest `order` values, over the RMSE of all (1 at k = 0; all 0 when every error
/// is 0). Ties in `order` are broken by the pixel index, so the curve is deterministic.
pub fn sparsification_curve(abs_err: &[f64], order: &[f64]) -> Vec<f64> {
    let n = abs_err.len();
    let mut idx: Vec<usize> = (0..n).collect();
    // Ascending: the pixels removed first are at the end.
    idx.sort_by(|&a, &b| order[a].total_cmp(&order[b]).then(a.cmp(&b)));
    // prefix[m] = sum of squared errors of the m most certain pixels.
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(0.0);
    for &i in &idx {
        prefix.push(prefix.last().unwrap() + abs_err[i] * abs_err[i]);
    }
    let full = (prefix[n] / n.max(1) as f64).sqrt();
    (0..SPARSIFICATION_STEPS)
        .map(|k| {
            let removed = k * n / SPARSIFICATION_STEPS;
            let left = n - removed;
            if full == 0.0 || left == 0 {
                0.0
            } else {
                (prefix[left] / left as f64).sqrt() / full
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn laplace_sample(rng: &mut Rng, b: f64) -> f64 {
        // |e| of a Laplace(0, b) is Exponential with mean b.
        -b * (1.0 - rng.uniform()).ln()
    }

    #[test]
    fn the_uncalibrated_laplace_has_its_textbook_intervals() {
        let c = Calibration::laplace();
        c.validate().unwrap();
        // Central 90% of Laplace(b): |e| <= b ln 10; std = sqrt 2 b.
        let b = 0.3;
        let std = c.std(b);
        assert!((std - b * 2f64.sqrt()).abs() < 1e-12);
        assert!((c.half_width(std, 0.9) - b * 10f64.ln()).abs() < 1e-9);
        assert!((c.half_width(std, 0.5) - b * 2f64.ln()).abs() < 1e-9);
        // Between grid levels: interpolated, monotone.
        assert!(c.half_width(std, 0.905) > c.half_width(std, 0.9));
        assert!(c.half_width(std, 0.905) < c.half_width(std, 0.91));
        // NLL of e = b at scale b: ln 2b + 1.
        assert!((c.nll(b, std) - ((2.0 * b).ln() + 1.0)).abs() < 1e-12);
    }

    #[test]
    fn a_fit_recovers_the_factor_of_a_miscalibrated_scale_and_covers_what_it_claims() {
        let mut rng = Rng::new(3);
        let (mut err, mut raw) = (Vec::new(), Vec::new());
        for _ in 0..200_000 {
            // True scale b, the network reporting b / 2.5.
            let b = 0.05 + rng.uniform() * 2.0;
            err.push(laplace_sample(&mut rng, b) as f32);
            raw.push((b / 2.5) as f32);
        }
        let c = Calibration::fit(&err, &raw).unwrap();
        c.validate().unwrap();
        assert!((c.scale - 2.5).abs() < 0.03, "{}", c.scale);
        assert!(
            (c.std_factor - 2f64.sqrt()).abs() < 0.02,
            "{}",
            c.std_factor
        );
        // The quantile table of a Laplace is -ln(1 - p).
        for (k, q) in c.quantiles.iter().enumerate() {
            let p = (k + 1) as f64 / 100.0;
            assert!((q - -(1.0 - p).ln()).abs() < 0.05 * (1.0 + q), "p {p}: {q}");
        }
        // Fresh pixels from the same law: every interval covers its level.
        let mut hits = [0usize; 4];
        let m = 100_000;
        for _ in 0..m {
            let b = 0.05 + rng.uniform() * 2.0;
            let e = laplace_sample(&mut rng, b);
            let std = c.std(b / 2.5);
            for (h, p) in hits.iter_mut().zip(COVERAGE_LEVELS) {
                *h += (e <= c.half_width(std, p)) as usize;
            }
        }
        for (h, p) in hits.iter().zip(COVERAGE_LEVELS) {
            let observed = *h as f64 / m as f64;
            assert!((observed - p).abs() < 0.01, "level {p}: {observed}");
        }
    }

    #[test]
    fn quantiles_correct_a_distribution_that_is_not_laplace() {
        // Uniform |e| on [0, 1] with raw scale 1: the 90% half-width is 0.9, not ln 10 x 0.5.
        let err: Vec<f32> = (0..10_001).map(|i| i as f32 / 10_000.0).collect();
        let raw = vec![1.0f32; err.len()];
        let c = Calibration::fit(&err, &raw).unwrap();
        assert!((c.scale - 0.5).abs() < 1e-4);
        let std = c.std(1.0);
        assert!(
            (c.half_width(std, 0.9) - 0.9).abs() < 1e-3,
            "{}",
            c.half_width(std, 0.9)
        );
        // RMS of U(0, 1) is 1/sqrt 3, the std reported for it.
        assert!((std - 1.0 / 3f64.sqrt()).abs() < 1e-3, "{std}");
    }

    #[test]
    fn bad_fits_are_errors_that_say_why() {
        assert!(
            Calibration::fit(&[], &[])
                .unwrap_err()
                .to_string()
                .contains("no pixel")
        );
        assert!(
            Calibration::fit(&[0.1, 0.2], &[0.1])
                .unwrap_err()
                .to_string()
                .contains("2 errors but 1 scales")
        );
        let e = Calibration::fit(&[0.1, 0.2], &[0.1, 0.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("pixel 1") && e.contains("> 0"), "{e}");
        let mut c = Calibration::laplace();
        c.quantiles[5] = 100.0;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("non-decreasing")
        );
        c.quantiles.pop();
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("98 quantiles")
        );
    }

    #[test]
    fn sparsification_curves_by_hand() {
        // Errors 1, 2, 3, 4 (RMSE sqrt 7.5); removing by the error itself is the oracle.
        let err = [3.0, 1.0, 4.0, 2.0];
        let curve = sparsification_curve(&err, &err);
        assert_eq!(curve.len(), 100);
        assert!((curve[0] - 1.0).abs() < 1e-12);
        let full = 7.5f64.sqrt();
        // k = 25: one pixel (the 4) removed -> sqrt(14 / 3).
        assert!((curve[25] - (14.0f64 / 3.0).sqrt() / full).abs() < 1e-12);
        // k = 50: 4 and 3 removed -> sqrt(5 / 2); k = 75: only the 1 is left.
        assert!((curve[50] - 2.5f64.sqrt() / full).abs() < 1e-12);
        assert!((curve[99] - 1.0 / full).abs() < 1e-12);
        // The reversed ranking removes the smallest errors first: its curve rises.
        let reversed: Vec<f64> = err.iter().map(|e| -e).collect();
        let worst = sparsification_curve(&err, &reversed);
        assert!((worst[25] - (29.0f64 / 3.0).sqrt() / full).abs() < 1e-12);
    }

    fn map(w: usize, h: usize, v: Vec<f32>) -> DepthMap {
        DepthMap::new(w, h, v).unwrap()
    }

    #[test]
    fn a_perfect_ranking_has_zero_ause_and_a_random_one_does_not() {
        let mut rng = Rng::new(11);
        let n = 4096;
        let gt = map(64, 64, vec![5.0; n]);
        let errs: Vec<f32> = (0..n)
            .map(|_| laplace_sample(&mut rng, 0.5) as f32)
            .collect();
        let pred = map(64, 64, errs.iter().map(|e| 5.0 + e).collect());
        let cal = Calibration::laplace();
        // The std proportional to the error ranks the pixels as the oracle does.
        let perfect = map(64, 64, errs.iter().map(|e| e * 2.0 + 0.01).collect());
        let s = score(&pred, &perfect, &gt, &cal, 1.0).unwrap().unwrap();
        assert!(s.metrics.ause_rmse.abs() < 1e-9, "{}", s.metrics.ause_rmse);
        let random = map(64, 64, (0..n).map(|_| rng.uniform() as f32).collect());
        let r = score(&pred, &random, &gt, &cal, 1.0).unwrap().unwrap();
        assert!(r.metrics.ause_rmse > 0.2, "{}", r.metrics.ause_rmse);
        // A constant std equal to the true one (b = 0.5): NLL of Laplace(0.5) = ln 1 + 1.
        let truth = map(64, 64, vec![0.5 * 2f32.sqrt(); n]);
        let t = score(&pred, &truth, &gt, &cal, 1.0).unwrap().unwrap();
        assert!((t.metrics.nll - 1.0).abs() < 0.05, "{}", t.metrics.nll);
        assert!((t.metrics.cov90 - 0.9).abs() < 0.02, "{}", t.metrics.cov90);
        // Threshold 1 keeps every pixel (std 0.71); 0.5 keeps none, and kept_rmse is NaN.
        assert_eq!(t.metrics.kept_share, 1.0);
        let none = score(&pred, &truth, &gt, &cal, 0.5).unwrap().unwrap();
        assert_eq!(none.metrics.kept_share, 0.0);
        assert!(none.metrics.kept_rmse.is_nan());
        let mean = UncertaintyMetrics::mean(&[t.metrics, none.metrics]);
        assert_eq!(mean.kept_rmse, t.metrics.kept_rmse);
        assert_eq!(mean.kept_share, 0.5);
    }

    #[test]
    fn score_checks_sizes_and_values() {
        let gt = map(2, 1, vec![1.0, 0.0]);
        let cal = Calibration::laplace();
        let e = score(
            &map(2, 1, vec![1.0; 2]),
            &map(1, 2, vec![1.0; 2]),
            &gt,
            &cal,
            1.0,
        );
        assert!(
            e.unwrap_err()
                .to_string()
                .contains("standard deviation is 1x2")
        );
        let nan = score(
            &map(2, 1, vec![1.0; 2]),
            &map(2, 1, vec![f32::NAN, 1.0]),
            &gt,
            &cal,
            1.0,
        );
        assert!(nan.unwrap_err().to_string().contains("x=0, y=0"));
        // A NaN where there is no ground truth is not scored.
        let ok = score(
            &map(2, 1, vec![1.0; 2]),
            &map(2, 1, vec![1.0, f32::NAN]),
            &gt,
            &cal,
            1.0,
        );
        assert!(ok.unwrap().is_some());
        let empty = map(2, 1, vec![0.0; 2]);
        assert!(score(&empty, &empty, &empty, &cal, 1.0).unwrap().is_none());
    }

    #[test]
    fn the_heuristic_finds_the_law_that_made_the_errors() {
        let mut rng = Rng::new(5);
        let (mut err, mut theta, mut pred) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..100_000 {
            let t = rng.uniform() * 0.5;
            let d = 1.0 + rng.uniform() * 9.0;
            // True scale (0.02 + 0.4 theta) x depth.
            err.push(laplace_sample(&mut rng, (0.02 + 0.4 * t) * d) as f32);
            theta.push(t as f32);
            pred.push(d as f32);
        }
        let h = DistanceHeuristic::fit(&err, &theta, &pred).unwrap();
        assert!(h.relative);
        assert!((h.c / h.a - 20.0).abs() < 20.0 * 0.3, "a {} c {}", h.a, h.c);
        assert!((h.calibration.scale - 1.0).abs() < 0.01);
        // std_map: the distance transform over the focal length.
        let mut sparse = DepthMap::zeros(3, 1);
        sparse.data_mut()[0] = 2.0;
        let p = map(3, 1, vec![2.0; 3]);
        let s = h.std_map(&p, &sparse, 10.0).unwrap();
        let expect = h.calibration.std(h.raw_scale(0.2, 2.0));
        assert!((s.data()[2] as f64 - expect).abs() < 1e-6);
        assert!(s.data()[0] < s.data()[1] && s.data()[1] < s.data()[2]);
        assert!(h.std_map(&p, &DepthMap::zeros(3, 1), 10.0).is_none());
    }
}
