//! A line chart as inline SVG, for the HTML report: crisp at any zoom, and its ticks, lines and
//! legend are elements a browser test can measure. The legend sits right of the plot area, so it
//! never covers a line. [`LineChart::write_png`] draws the same chart as a PNG.

use super::axes::{Axes, SERIES_COLOURS, Series, axes, clean_series, tick_label};
use super::svg::{escape, rgb};
use crate::error::{Error, Result};
use std::fmt::Write as _;
use std::path::Path;

/// Width of [`LineChart::to_svg`] in pixels.
pub const CHART_WIDTH: f64 = 860.0;
/// Height of [`LineChart::to_svg`] in pixels.
pub const CHART_HEIGHT: f64 = 440.0;
/// Plot-area margins: left (y ticks and label), top (title), bottom (x ticks and label).
const LEFT: f64 = 78.0;
const TOP: f64 = 42.0;
const BOTTOM: f64 = 62.0;
/// Legend entry height, and the gap between the plot area and the legend.
const LEGEND_ROW: f64 = 22.0;
const LEGEND_GAP: f64 = 20.0;
/// Approximate advance of a 13 px DejaVu Sans character, to size the legend box.
const CHAR_WIDTH: f64 = 7.8;

/// Points joined by lines, one colour per series, with a title, axis labels and a legend.
#[derive(Clone, Debug, PartialEq)]
pub struct LineChart {
    /// Heading over the plot.
    pub title: String,
    /// Name and unit of the x axis, e.g. "LIDAR points per frame".
    pub x_label: String,
    /// Name and unit of the y axis, e.g. "RMSE (m)".
    pub y_label: String,
    /// Name and points of each line; unplottable points (non-finite, x <= 0 on a log axis) are
    /// skipped, and a series left without points is left out.
    pub series: Vec<(String, Vec<(f64, f64)>)>,
    /// A logarithmic x axis.
    pub log_x: bool,
}

/// The pixel frame of the plot area, and the mapping from data to it.
struct Frame<'a> {
    axes: &'a Axes,
    left: f64,
    right: f64,
    top: f64,
    bottom: f64,
}

impl Frame<'_> {
    fn x(&self, v: f64) -> f64 {
        let a = &self.axes.x;
        let t = if self.axes.log_x {
            (v.ln() - a.start.ln()) / (a.end.ln() - a.start.ln())
        } else {
            (v - a.start) / (a.end - a.start)
        };
        self.left + t * (self.right - self.left)
    }

    fn y(&self, v: f64) -> f64 {
        let a = &self.axes.y;
        self.bottom - (v - a.start) / (a.end - a.start) * (self.bottom - self.top)
    }
}

impl LineChart {
    /// The chart as an `<svg class="chart">` element: plot area `rect.plot-area`, one
    /// `polyline.series` per line, ticks `.x-ticks text` and `.y-ticks text` (at least
    /// four each), axis labels `text.x-label` / `text.y-label`, and `g.legend` right of the plot.
    ///
    /// # Errors
    /// [`Error::Invalid`] when no series has a plottable point.
    pub fn to_svg(&self) -> Result<String> {
        let series = clean_series(&self.series, self.log_x);
        let axes = axes(&series, self.log_x).ok_or_else(|| self.no_points())?;
        let legend_w = legend_width(&series);
        let frame = Frame {
            axes: &axes,
            left: LEFT,
            right: CHART_WIDTH - legend_w - LEGEND_GAP - 8.0,
            top: TOP,
            bottom: CHART_HEIGHT - BOTTOM,
        };
        let mut o = format!(
            "<svg class=\"chart\" xmlns=\"http://www.w3.org/2000/svg\" width=\"{CHART_WIDTH}\" height=\"{CHART_HEIGHT}\" \
             viewBox=\"0 0 {CHART_WIDTH} {CHART_HEIGHT}\" role=\"img\" aria-label=\"{}\" \
             font-family=\"DejaVu Sans,Helvetica,Arial,sans-serif\" font-size=\"13\">\
             <rect width=\"100%\" height=\"100%\" fill=\"white\"/>",
            escape(&self.title)
        );
        self.labels(&mut o, &frame);
        grid_and_ticks(&mut o, &frame);
        lines(&mut o, &frame, &series);
        legend(&mut o, frame.right + LEGEND_GAP, TOP, legend_w, &series);
        o.push_str("</svg>");
        Ok(o)
    }

    /// Writes the chart as a PNG (see [`super::plot_lines`]) to `path`, atomically.
    ///
    /// # Errors
    /// As [`super::plot_lines`].
    pub fn write_png(&self, path: &Path) -> Result<()> {
        super::plot_lines(
            path,
            &self.title,
            &self.x_label,
            &self.y_label,
            &self.series,
            self.log_x,
        )
    }

    fn no_points(&self) -> Error {
        Error::Invalid(format!(
            "chart `{}`: no finite points{} in {} series",
            self.title,
            if self.log_x { " with x > 0" } else { "" },
            self.series.len()
        ))
    }

    /// Title over the plot area, axis labels under and left of it.
    fn labels(&self, o: &mut String, f: &Frame) {
        let mid_x = (f.left + f.right) / 2.0;
        let mid_y = (f.top + f.bottom) / 2.0;
        let _ = write!(
            o,
            "<text class=\"title\" x=\"{mid_x:.1}\" y=\"24\" text-anchor=\"middle\" font-size=\"17\">{}</text>\
             <text class=\"x-label\" x=\"{mid_x:.1}\" y=\"{:.1}\" text-anchor=\"middle\" font-size=\"14\">{}</text>\
             <text class=\"y-label\" transform=\"translate(20 {mid_y:.1}) rotate(-90)\" text-anchor=\"middle\" font-size=\"14\">{}</text>",
            escape(&self.title),
            CHART_HEIGHT - 16.0,
            escape(&self.x_label),
            escape(&self.y_label)
        );
    }
}

/// The plot-area frame, light grid lines at the ticks, tick marks and tick labels.
fn grid_and_ticks(o: &mut String, f: &Frame) {
    let (w, h) = (f.right - f.left, f.bottom - f.top);
    o.push_str("<g class=\"x-ticks\" text-anchor=\"middle\">");
    for &v in &f.axes.x_ticks {
        let x = f.x(v);
        let _ = write!(
            o,
            "<line x1=\"{x:.1}\" x2=\"{x:.1}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"#e6e6e6\"/>\
             <line x1=\"{x:.1}\" x2=\"{x:.1}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"#333\"/>\
             <text x=\"{x:.1}\" y=\"{:.1}\">{}</text>",
            f.top,
            f.bottom,
            f.bottom,
            f.bottom + 5.0,
            f.bottom + 20.0,
            tick_label(v)
        );
    }
    o.push_str("</g><g class=\"y-ticks\" text-anchor=\"end\">");
    for &v in &f.axes.y_ticks {
        let y = f.y(v);
        let _ = write!(
            o,
            "<line x1=\"{:.1}\" x2=\"{:.1}\" y1=\"{y:.1}\" y2=\"{y:.1}\" stroke=\"#e6e6e6\"/>\
             <line x1=\"{:.1}\" x2=\"{:.1}\" y1=\"{y:.1}\" y2=\"{y:.1}\" stroke=\"#333\"/>\
             <text x=\"{:.1}\" y=\"{y:.1}\" dominant-baseline=\"middle\">{}</text>",
            f.left,
            f.right,
            f.left - 5.0,
            f.left,
            f.left - 8.0,
            tick_label(v)
        );
    }
    let _ = write!(
        o,
        "</g><rect class=\"plot-area\" x=\"{:.1}\" y=\"{:.1}\" width=\"{w:.1}\" height=\"{h:.1}\" fill=\"none\" stroke=\"#333\"/>",
        f.left, f.top
    );
}

/// One polyline and its point markers per series; each marker's tooltip gives its values.
fn lines(o: &mut String, f: &Frame, series: &[Series]) {
    for (i, (name, pts)) in series.iter().enumerate() {
        let colour = rgb(SERIES_COLOURS[i % SERIES_COLOURS.len()]);
        let coords: Vec<String> = pts
            .iter()
            .map(|&(x, y)| format!("{:.1},{:.1}", f.x(x), f.y(y)))
            .collect();
        let _ = write!(
            o,
            "<g class=\"line\"><polyline class=\"series\" data-name=\"{}\" points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"2.2\"/>",
            escape(name),
            coords.join(" ")
        );
        for &(x, y) in pts {
            let _ = write!(
                o,
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3.5\" fill=\"{colour}\"><title>{}: x = {}, y = {}</title></circle>",
                f.x(x),
                f.y(y),
                escape(name),
                tick_label(x),
                tick_label(y)
            );
        }
        o.push_str("</g>");
    }
}

/// Width of the legend box for `series`' names.
fn legend_width(series: &[Series]) -> f64 {
    let chars = series
        .iter()
        .map(|(n, _)| n.chars().count())
        .max()
        .unwrap_or(0);
    (44.0 + CHAR_WIDTH * chars as f64).clamp(90.0, 260.0)
}

/// The legend box at (`x`, `y`): a line sample and the name of each series.
fn legend(o: &mut String, x: f64, y: f64, w: f64, series: &[Series]) {
    let h = 10.0 + LEGEND_ROW * series.len() as f64;
    let _ = write!(
        o,
        "<g class=\"legend\"><rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{w:.1}\" height=\"{h:.1}\" fill=\"white\" stroke=\"#999\"/>"
    );
    for (i, (name, _)) in series.iter().enumerate() {
        let colour = rgb(SERIES_COLOURS[i % SERIES_COLOURS.len()]);
        let ry = y + 16.0 + LEGEND_ROW * i as f64;
        let _ = write!(
            o,
            "<line x1=\"{:.1}\" x2=\"{:.1}\" y1=\"{ry:.1}\" y2=\"{ry:.1}\" stroke=\"{colour}\" stroke-width=\"2.2\"/>\
             <circle cx=\"{:.1}\" cy=\"{ry:.1}\" r=\"3.5\" fill=\"{colour}\"/>\
             <text x=\"{:.1}\" y=\"{ry:.1}\" dominant-baseline=\"middle\">{}</text>",
            x + 8.0,
            x + 32.0,
            x + 20.0,
            x + 38.0,
            escape(name)
        );
    }
    o.push_str("</g>");
}

#[cfg(test)]
mod tests {
    use super::super::axes::MIN_TICKS;
    use super::*;

    fn chart(log_x: bool) -> LineChart {
        LineChart {
            title: "RMSE <vs> points".into(),
            x_label: "LIDAR points per frame".into(),
            y_label: "RMSE (m)".into(),
            series: vec![
                ("nearest".into(), vec![(60.0, 0.59), (240.0, 0.59)]),
                ("ipbasic".into(), vec![(60.0, 0.69), (240.0, 0.71)]),
                (
                    "inductive".into(),
                    vec![(60.0, 0.5), (240.0, 0.46), (f64::NAN, 1.0)],
                ),
                ("empty".into(), vec![]),
            ],
            log_x,
        }
    }

    fn count_in(svg: &str, group: &str, tag: &str) -> usize {
        let start = svg.find(&format!("<g class=\"{group}\"")).unwrap();
        let end = start + svg[start..].find("</g>").unwrap();
        svg[start..end].matches(tag).count()
    }

    #[test]
    fn the_svg_has_enough_ticks_lines_and_an_outside_legend() {
        for log_x in [true, false] {
            let svg = chart(log_x).to_svg().unwrap();
            assert!(svg.starts_with("<svg class=\"chart\"") && svg.ends_with("</svg>"));
            assert!(count_in(&svg, "x-ticks", "<text") >= MIN_TICKS, "{svg}");
            assert!(count_in(&svg, "y-ticks", "<text") >= MIN_TICKS, "{svg}");
            assert_eq!(svg.matches("<polyline class=\"series\"").count(), 3);
            assert_eq!(count_in(&svg, "legend", "<text"), 3);
            assert!(
                svg.contains(">RMSE (m)</text>") && svg.contains(">LIDAR points per frame</text>")
            );
            assert!(svg.contains("RMSE &lt;vs&gt; points") && !svg.contains("<vs>"));
            // The legend box starts right of the plot area's right edge.
            let num = |key: &str, from: &str| -> f64 {
                let s = &svg[svg.find(from).unwrap()..];
                let s = &s[s.find(key).unwrap() + key.len()..];
                s[..s.find('"').unwrap()].parse().unwrap()
            };
            let plot_right =
                num("x=\"", "class=\"plot-area\"") + num("width=\"", "class=\"plot-area\"");
            assert!(num("x=\"", "<g class=\"legend\"") > plot_right);
        }
    }

    #[test]
    fn points_map_inside_the_plot_area_and_empty_charts_are_errors() {
        let svg = chart(true).to_svg().unwrap();
        let pts = svg
            .split("points=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        for p in pts.split(' ') {
            let (x, y) = p.split_once(',').unwrap();
            let (x, y): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
            assert!(
                x > LEFT && x < CHART_WIDTH && y > TOP && y < CHART_HEIGHT - BOTTOM,
                "{p}"
            );
        }
        let mut c = chart(true);
        c.series = vec![("a".into(), vec![(0.0, 1.0)])];
        assert!(
            c.to_svg()
                .unwrap_err()
                .to_string()
                .contains("no finite points with x > 0")
        );
    }
}
