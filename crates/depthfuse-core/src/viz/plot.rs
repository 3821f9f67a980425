//! Line plots as PNG (points joined by lines, with a legend right of the plot area, never over a
//! line) for the density sweep (RMSE against the number of depth points), training curves and
//! the uncertainty plots. Ranges and ticks are [`super::axes`]'s, as in the SVG chart.

use super::axes::{Axes, SERIES_COLOURS, Series, axes, clean_series, tick_label};
use super::font;
use crate::error::{Error, Result};
use crate::image::write_png_rgb8;
use plotters::backend::RGBPixel;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::ops::Range;
use std::path::Path;

/// Width of a [`plot_lines`] picture in pixels.
pub const PLOT_WIDTH: usize = 800;
/// Height of a [`plot_lines`] picture in pixels.
pub const PLOT_HEIGHT: usize = 500;
/// Font size of the legend entries.
const LEGEND_FONT: f64 = 14.0;

type Area<'a> = DrawingArea<BitMapBackend<'a, RGBPixel>, Shift>;

/// Writes a [`PLOT_WIDTH`] x [`PLOT_HEIGHT`] PNG line plot of `series` (name, points) to `path`,
/// atomically, with a title, axis labels, at least four ticks per axis and a legend right of the
/// plot area. With `log_x` the x axis is logarithmic.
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
    let clean = clean_series(series, log_x);
    let Some(axes) = axes(&clean, log_x) else {
        return Err(Error::Invalid(format!(
            "plot {}: no finite points{} in {} series",
            path.display(),
            if log_x { " with x > 0" } else { "" },
            series.len()
        )));
    };
    font::ensure()?;
    let text = Texts {
        title,
        x_label,
        y_label,
    };
    let mut buf = vec![255u8; 3 * PLOT_WIDTH * PLOT_HEIGHT];
    render(&mut buf, &axes, &text, &clean)
        .map_err(|e| Error::format(path, format!("plotting failed: {e}")))?;
    write_png_rgb8(path, PLOT_WIDTH, PLOT_HEIGHT, &buf)
}

/// The words on a plot.
struct Texts<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
}

/// Draws the whole picture into `buf`: the title, then the chart left and the legend right.
fn render(
    buf: &mut [u8],
    axes: &Axes,
    text: &Texts,
    series: &[Series],
) -> std::result::Result<(), String> {
    let s = |e: &dyn std::fmt::Display| e.to_string();
    let backend = BitMapBackend::<RGBPixel>::with_buffer_and_format(
        buf,
        (PLOT_WIDTH as u32, PLOT_HEIGHT as u32),
    )
    .map_err(|e| s(&e))?;
    let root = backend.into_drawing_area();
    root.fill(&WHITE).map_err(|e| s(&e))?;
    let body = root
        .titled(text.title, (font::FAMILY, 22))
        .map_err(|e| s(&e))?;
    let legend_w = legend_width(&body, series);
    let (chart_area, legend_area) = body.split_horizontally(PLOT_WIDTH as u32 - legend_w);
    let ticked = |inner, ticks: &[f64]| Ticked {
        inner,
        ticks: ticks.to_vec(),
    };
    let y_spec = ticked(RangedCoordf64::from(axes.y.clone()), &axes.y_ticks);
    if axes.log_x {
        let x_spec = Ticked {
            inner: LogCoord::from(axes.x.clone().log_scale()),
            ticks: axes.x_ticks.clone(),
        };
        draw(&chart_area, x_spec, y_spec, text, series)?;
    } else {
        let x_spec = ticked(RangedCoordf64::from(axes.x.clone()), &axes.x_ticks);
        draw(&chart_area, x_spec, y_spec, text, series)?;
    }
    draw_legend(&legend_area, series)?;
    root.present().map_err(|e| s(&e))?;
    Ok(())
}

/// Pixels the legend column needs: its longest name, the line sample and margins.
fn legend_width(area: &Area, series: &[Series]) -> u32 {
    let style = TextStyle::from((font::FAMILY, LEGEND_FONT).into_font());
    let widest = series
        .iter()
        .filter_map(|(n, _)| area.estimate_text_size(n, &style).ok())
        .map(|(w, _)| w)
        .max()
        .unwrap_or(0);
    (widest + 60).clamp(100, PLOT_WIDTH as u32 / 3)
}

/// The axes, mesh and lines; the tick positions are the key points bound to the specs.
fn draw<X, Y>(
    area: &Area,
    x_spec: X,
    y_spec: Y,
    text: &Texts,
    series: &[Series],
) -> std::result::Result<(), String>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let s = |e: &dyn std::fmt::Display| e.to_string();
    let mut chart = ChartBuilder::on(area)
        .margin(15)
        .margin_right(5)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x_spec, y_spec)
        .map_err(|e| s(&e))?;
    chart
        .configure_mesh()
        .x_desc(text.x_label)
        .y_desc(text.y_label)
        .label_style((font::FAMILY, 13))
        .axis_desc_style((font::FAMILY, 15))
        .bold_line_style(RGBColor(225, 225, 225))
        .draw()
        .map_err(|e| s(&e))?;
    for (i, (_, pts)) in series.iter().enumerate() {
        let colour = colour(i);
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))
            .map_err(|e| s(&e))?;
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))
            .map_err(|e| s(&e))?;
    }
    Ok(())
}

/// An axis `R` ticked exactly at `ticks`: plotters' own choice gives a narrow log axis a single
/// label, and this way the PNG and the SVG chart tick alike.
struct Ticked<R> {
    inner: R,
    ticks: Vec<f64>,
}

impl<R: Ranged<ValueType = f64>> Ranged for Ticked<R> {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    /// The ticks as bold lines and labels; no light lines between them.
    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.inner.range()
    }

    fn axis_pixel_range(&self, limit: (i32, i32)) -> Range<i32> {
        self.inner.axis_pixel_range(limit)
    }
}

impl<R> ValueFormatter<f64> for Ticked<R> {
    fn format(value: &f64) -> String {
        tick_label(*value)
    }
}

fn colour(i: usize) -> RGBColor {
    let [r, g, b] = SERIES_COLOURS[i % SERIES_COLOURS.len()];
    RGBColor(r, g, b)
}

/// A framed legend at the top of `area`: a line sample and the name of each series.
fn draw_legend(area: &Area, series: &[Series]) -> std::result::Result<(), String> {
    let s = |e: &dyn std::fmt::Display| e.to_string();
    let (w, _) = area.dim_in_pixel();
    let row = 22;
    let (x0, y0) = (4, 15);
    let h = 10 + row * series.len() as i32;
    area.draw(&Rectangle::new(
        [(x0, y0), (w as i32 - 10, y0 + h)],
        BLACK.stroke_width(1),
    ))
    .map_err(|e| s(&e))?;
    let style = TextStyle::from((font::FAMILY, LEGEND_FONT).into_font()).pos(
        plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Left,
            plotters::style::text_anchor::VPos::Center,
        ),
    );
    for (i, (name, _)) in series.iter().enumerate() {
        let y = y0 + 16 + row * i as i32;
        let c = colour(i);
        let sample = PathElement::new(vec![(x0 + 8, y), (x0 + 32, y)], c.stroke_width(2));
        area.draw(&sample).map_err(|e| s(&e))?;
        area.draw(&Circle::new((x0 + 20, y), 3, c.filled()))
            .map_err(|e| s(&e))?;
        area.draw(&Text::new(name.to_string(), (x0 + 40, y), style.clone()))
            .map_err(|e| s(&e))?;
    }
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
