//! Axis ranges and tick positions shared by the PNG plots ([`super::plot_lines`]), the SVG chart
//! ([`super::LineChart`]) and the colour bars ([`super::ColourScale`]), so every figure gets
//! round, readable ticks and at least a few of them.

use std::ops::Range;

/// Series colours (matplotlib's tab10), cycled.
pub(crate) const SERIES_COLOURS: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

/// The fewest ticks a plot axis gets (a reader needs several to interpolate).
pub(crate) const MIN_TICKS: usize = 4;

/// A named series of points.
pub(crate) type Series<'a> = (&'a str, Vec<(f64, f64)>);

/// The plot's ranges and ticks: everything a renderer needs besides the data.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Axes {
    pub x: Range<f64>,
    pub y: Range<f64>,
    pub x_ticks: Vec<f64>,
    pub y_ticks: Vec<f64>,
    pub log_x: bool,
}

/// `series` without unplottable points (non-finite, or x <= 0 on a log axis), and without the
/// series left empty.
pub(crate) fn clean_series(series: &[(String, Vec<(f64, f64)>)], log_x: bool) -> Vec<Series<'_>> {
    let usable = |&(x, y): &(f64, f64)| x.is_finite() && y.is_finite() && (!log_x || x > 0.0);
    series
        .iter()
        .map(|(name, pts)| (name.as_str(), pts.iter().copied().filter(usable).collect()))
        .filter(|(_, pts): &Series| !pts.is_empty())
        .collect()
}

/// Padded ranges and ticks for `series` (already cleaned); `None` when there is no point.
pub(crate) fn axes(series: &[Series], log_x: bool) -> Option<Axes> {
    let pts = || series.iter().flat_map(|(_, p)| p.iter());
    let fold = |f: fn(&(f64, f64)) -> f64| {
        pts()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    let (x0, x1) = fold(|p| p.0);
    let (y0, y1) = fold(|p| p.1);
    if !(x0.is_finite() && y0.is_finite()) {
        return None;
    }
    let x = if log_x { pad_log(x0, x1) } else { pad(x0, x1) };
    let y = pad(y0, y1);
    let x_ticks = if log_x {
        log_ticks(x.start, x.end, MIN_TICKS)
    } else {
        linear_ticks(x.start, x.end, MIN_TICKS)
    };
    let y_ticks = linear_ticks(y.start, y.end, MIN_TICKS);
    Some(Axes {
        x,
        y,
        x_ticks,
        y_ticks,
        log_x,
    })
}

/// `lo..hi` widened by 5% of the span on each side (by 5% of 2|lo|, at least 1, when flat), so
/// points are not on the frame and a single point still has an axis.
fn pad(lo: f64, hi: f64) -> Range<f64> {
    let span = if hi > lo {
        hi - lo
    } else {
        (lo.abs() * 2.0).max(20.0)
    };
    (lo - 0.05 * span)..(hi + 0.05 * span)
}

/// The log-axis version of [`pad`]: 3% of the decades on each side (a factor 2 when flat).
fn pad_log(lo: f64, hi: f64) -> Range<f64> {
    let (a, b) = if hi > lo {
        (lo, hi)
    } else {
        (lo / 2.0, lo * 2.0)
    };
    let f = (b / a).powf(0.03);
    (a / f)..(b * f)
}

/// Round ticks in `lo..=hi`: multiples of the largest step of 1, 2 or 5 times a power of ten that
/// gives at least `min_count` of them (so `min_count` to about 2.5 `min_count`).
pub(crate) fn linear_ticks(lo: f64, hi: f64, min_count: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Vec::new();
    }
    let top = (hi - lo).log10().floor() as i32 + 1;
    for e in (top - 12..=top).rev() {
        for m in [5.0, 2.0, 1.0] {
            let step = m * 10f64.powi(e);
            let ticks = multiples(lo, hi, step);
            if ticks.len() >= min_count {
                return ticks;
            }
        }
    }
    vec![lo, hi]
}

/// The multiples of `step` in `lo..=hi`, each computed as k * step (no accumulated error); the
/// 1e-9 slack keeps an end that is a multiple but for rounding (0.45 / 0.05 = 8.999...).
fn multiples(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let (k0, k1) = (
        (lo / step - 1e-9).ceil() as i64,
        (hi / step + 1e-9).floor() as i64,
    );
    (k0..=k1).map(|k| k as f64 * step).collect()
}

/// Ticks for a log axis over `lo..=hi` (`lo > 0`): powers of ten, then 1-2-5, then every digit
/// times a power of ten, whichever first gives `min_count`; a range too narrow for that gets
/// [`linear_ticks`] (still placed on the log scale by the renderer).
pub(crate) fn log_ticks(lo: f64, hi: f64, min_count: usize) -> Vec<f64> {
    if !(lo > 0.0 && hi.is_finite() && hi > lo) {
        return Vec::new();
    }
    let digits: [&[f64]; 3] = [
        &[1.0],
        &[1.0, 2.0, 5.0],
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
    ];
    for mantissas in digits {
        let ticks: Vec<f64> = (lo.log10().floor() as i32..=hi.log10().ceil() as i32)
            .flat_map(|e| mantissas.iter().map(move |m| m * 10f64.powi(e)))
            .filter(|v| (lo..=hi).contains(v))
            .collect();
        if ticks.len() >= min_count {
            return ticks;
        }
    }
    linear_ticks(lo, hi, min_count)
}

/// A tick label with about three significant digits and no trailing zeros.
pub(crate) fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || !a.is_finite() {
        return format!("{v}").replace("-0", "0");
    }
    if !(1e-3..1e6).contains(&a) {
        return format!("{v:.1e}");
    }
    let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(ticks: Vec<f64>) -> Vec<String> {
        ticks.into_iter().map(tick_label).collect()
    }

    #[test]
    fn linear_ticks_are_round_and_enough() {
        let t = labels(linear_ticks(0.45, 0.72, 4));
        assert_eq!(t, ["0.45", "0.5", "0.55", "0.6", "0.65", "0.7"]);
        assert_eq!(
            labels(linear_ticks(0.0, 10.0, 4)),
            ["0", "2", "4", "6", "8", "10"]
        );
        let t = labels(linear_ticks(0.0, 1.0, 4));
        assert_eq!(t, ["0", "0.2", "0.4", "0.6", "0.8", "1"]);
        assert_eq!(labels(linear_ticks(1.2, 4.8, 3)), ["2", "3", "4"]);
        for (lo, hi) in [(0.001, 0.0013), (-3.0, 1e5), (42.0, 42.5)] {
            let t = linear_ticks(lo, hi, 4);
            assert!(t.len() >= 4 && t.len() <= 10, "{lo}..{hi}: {t:?}");
            let slack = 1e-9 * (hi - lo);
            assert!(t.iter().all(|v| (lo - slack..=hi + slack).contains(v)));
        }
        assert!(linear_ticks(1.0, 1.0, 4).is_empty());
        assert!(linear_ticks(f64::NAN, 1.0, 4).is_empty());
    }

    #[test]
    fn log_ticks_widen_their_digits_until_there_are_enough() {
        let t = labels(log_ticks(0.9, 11000.0, 4));
        assert_eq!(t, ["1", "10", "100", "1000", "10000"]);
        assert_eq!(
            labels(log_ticks(15.0, 600.0, 4)),
            ["20", "50", "100", "200", "500"]
        );
        let t = labels(log_ticks(57.0, 252.0, 4));
        assert_eq!(t, ["60", "70", "80", "90", "100", "200"]);
        // Narrower than a digit step: round linear ticks.
        let t = log_ticks(101.0, 140.0, 4);
        assert!(
            t.len() >= 4 && t.iter().all(|v| (101.0..=140.0).contains(v)),
            "{t:?}"
        );
        assert!(log_ticks(0.0, 10.0, 4).is_empty());
    }

    #[test]
    fn axes_pad_the_data_and_tick_both_axes() {
        let s = vec![(
            "a".to_string(),
            vec![(60.0, 0.5), (240.0, 0.46), (f64::NAN, 1.0)],
        )];
        let clean = clean_series(&s, true);
        assert_eq!(clean[0].1.len(), 2);
        let a = axes(&clean, true).unwrap();
        assert!(a.x.start < 60.0 && a.x.end > 240.0 && a.y.start < 0.46 && a.y.end > 0.5);
        assert!(
            a.x_ticks.len() >= MIN_TICKS && a.y_ticks.len() >= MIN_TICKS,
            "{a:?}"
        );
        assert!(axes(&[], false).is_none());
        assert!(clean_series(&[("b".into(), vec![(0.0, 1.0)])], true).is_empty());
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(1000.0), "1000");
        assert_eq!(tick_label(0.35), "0.35");
        assert_eq!(tick_label(0.1 + 0.2), "0.3");
        assert_eq!(tick_label(1.4), "1.4");
        assert_eq!(tick_label(0.0), "0");
        assert_eq!(tick_label(2.5e7), "2.5e7");
    }
}
