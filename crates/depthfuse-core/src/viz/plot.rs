//! Line plots (points joined by lines, with a legend) for the density sweep (RMSE against the
//! number of depth points) and training curves (loss against epoch).

use super::font;
use crate::error::{Error, Result};
use crate::image::write_png_rgb8;
use plotters::backend::RGBPixel;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::prelude::*;
use std::ops::Range;
use std::path::Path;

/// Width of a [`plot_lines`] picture in pixels.
pub const PLOT_WIDTH: usize = 800;
/// Height of a [`plot_lines`] picture in pixels.
pub const PLOT_HEIGHT: usize = 500;

/// Series colours (matplotlib's tab10), cycled.
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Writes a [`PLOT_WIDTH`] x [`PLOT_HEIGHT`] PNG line plot of `series` (name, points) to `path`,
/// atomically, with a title, axis labels and a legend. With `log_x` the x axis is logarithmic.
///
/// Points with a non-finite coordinate (and, with `log_x`, x <= 0) are skipped, and a series left
/// without points is left out of the plot and legend; a single point gets a padded axis range.
///
/// # Errors
/// [`Error::Invalid`] when no series has a plottable point; [`Error::Format`] when drawing fails;
/// [`Error::Io`] when writing fails.
pub fn plot_lines(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
    log_x: bool,
) -> Result<()> {
    let usable = |&(x, y): &(f64, f64)| x.is_finite() && y.is_finite() && (!log_x || x > 0.0);
    let clean: Vec<(&str, Vec<(f64, f64)>)> = series
        .iter()
        .map(|(name, pts)| {
            (
                name.as_str(),
                pts.iter().copied().filter(usable).collect::<Vec<_>>(),
            )
        })
        .filter(|(_, pts)| !pts.is_empty())
        .collect();
    let all = clean.iter().flat_map(|(_, p)| p.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in all {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if clean.is_empty() {
        return Err(Error::Invalid(format!(
            "plot {}: no finite points{} in {} series",
            path.display(),
            if log_x { " with x > 0" } else { "" },
            series.len()
        )));
    }
    // Pad so a single point or a flat line still has an axis, and points are not on the frame.
    let (x_range, y_range) = if log_x {
        let (a, b) = if x1 > x0 {
            (x0, x1)
        } else {
            (x0 / 2.0, x0 * 2.0)
        };
        let f = (b / a).powf(0.03);
        ((a / f)..(b * f), pad(y0, y1))
    } else {
        (pad(x0, x1), pad(y0, y1))
    };

    font::ensure()?;
    let mut buf = vec![255u8; 3 * PLOT_WIDTH * PLOT_HEIGHT];
    {
        let backend = BitMapBackend::<RGBPixel>::with_buffer_and_format(
            &mut buf,
            (PLOT_WIDTH as u32, PLOT_HEIGHT as u32),
        )
        .map_err(|e| Error::format(path, format!("plotting failed: {e}")))?;
        let root = backend.into_drawing_area();
        let drawn = if log_x {
            draw(
                &root,
                x_range.log_scale(),
                y_range,
                title,
                x_label,
                y_label,
                &clean,
            )
        } else {
            draw(&root, x_range, y_range, title, x_label, y_label, &clean)
        };
        drawn.map_err(|e| Error::format(path, format!("plotting failed: {e}")))?;
    }
    write_png_rgb8(path, PLOT_WIDTH, PLOT_HEIGHT, &buf)
}

/// `lo..hi` widened by 5% of the span on each side (by 5% of |lo|, at least 1, when flat).
fn pad(lo: f64, hi: f64) -> Range<f64> {
    let span = if hi > lo {
        hi - lo
    } else {
        (lo.abs() * 2.0).max(20.0)
    };
    (lo - 0.05 * span)..(hi + 0.05 * span)
}

/// A tick label with about three significant digits and no trailing zeros.
fn tick(v: f64) -> String {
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

fn draw<X>(
    root: &DrawingArea<BitMapBackend<'_, RGBPixel>, Shift>,
    x_spec: X,
    y_range: Range<f64>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(&str, Vec<(f64, f64)>)],
) -> std::result::Result<(), String>
where
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let s = |e: &dyn std::fmt::Display| e.to_string();
    root.fill(&WHITE).map_err(|e| s(&e))?;
    let mut chart = ChartBuilder::on(root)
        .caption(title, (font::FAMILY, 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x_spec, y_range)
        .map_err(|e| s(&e))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style((font::FAMILY, 13))
        .axis_desc_style((font::FAMILY, 15))
        .light_line_style(RGBColor(235, 235, 235))
        // Few, short tick labels: plotters' log axis would otherwise label every 100 as "100.0".
        .x_labels(8)
        .y_labels(8)
        .max_light_lines(2)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .draw()
        .map_err(|e| s(&e))?;
    for (i, (name, pts)) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))
            .map_err(|e| s(&e))?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))
            .map_err(|e| s(&e))?;
    }
    chart
        .configure_series_labels()
        .label_font((font::FAMILY, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| s(&e))?;
    root.present().map_err(|e| s(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(p: &Path) -> ::image::RgbImage {
        ::image::open(p).unwrap().to_rgb8()
    }

    #[test]
    fn writes_a_decodable_png_that_is_not_blank() {
        let dir = tempfile::tempdir().unwrap();
        let series = vec![
            (
                "ours".to_string(),
                vec![(50.0, 0.9), (200.0, 0.5), (1000.0, 0.3), (f64::NAN, 1.0)],
            ),
            (
                "nearest".to_string(),
                vec![(50.0, 1.4), (200.0, 0.9), (1000.0, 0.6)],
            ),
        ];
        for log_x in [false, true] {
            let p = dir.path().join(format!("sweep_{log_x}.png"));
            plot_lines(
                &p,
                "RMSE vs points",
                "depth points",
                "RMSE (m)",
                &series,
                log_x,
            )
            .unwrap();
            let img = decode(&p);
            assert_eq!(
                (img.width() as usize, img.height() as usize),
                (PLOT_WIDTH, PLOT_HEIGHT)
            );
            let first = img.get_pixel(0, 0);
            assert!(img.pixels().any(|px| px != first), "single colour");
            // The first series colour is drawn somewhere.
            assert!(img.pixels().any(|px| px.0 == [31, 119, 180]));
        }
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick(1000.0), "1000");
        assert_eq!(tick(0.35), "0.35");
        assert_eq!(tick(1.4), "1.4");
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(2.5e7), "2.5e7");
    }

    #[test]
    fn single_point_flat_lines_and_empty_input() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("one.png");
        plot_lines(
            &p,
            "loss",
            "epoch",
            "loss",
            &[("train".into(), vec![(1.0, 0.5)])],
            false,
        )
        .unwrap();
        plot_lines(
            &p,
            "loss",
            "epoch",
            "loss",
            &[("flat".into(), vec![(1.0, 0.0), (2.0, 0.0)])],
            true,
        )
        .unwrap();
        assert_eq!(decode(&p).width() as usize, PLOT_WIDTH);
        let err = plot_lines(&p, "t", "x", "y", &[], false)
            .unwrap_err()
            .to_string();
        assert!(err.contains("no finite points"), "{err}");
        let only_bad = [("a".to_string(), vec![(f64::NAN, 1.0), (0.0, 1.0)])];
        assert!(plot_lines(&p, "t", "x", "y", &only_bad, true).is_err());
        // Non-positive x is fine on a linear axis.
        plot_lines(&p, "t", "x", "y", &only_bad, false).unwrap();
    }
}
