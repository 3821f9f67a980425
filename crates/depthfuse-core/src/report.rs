//! A self-contained HTML report of a run: text, metric tables (best value per column in bold),
//! generic tables, figures, galleries of example pictures (each linked to its file, with a colour
//! bar in metres beside it) and line charts as inline SVG. One page, inline CSS, every text
//! HTML-escaped; images are linked by relative path so the report folder can be moved or zipped
//! as a whole.

use crate::error::Result;
use crate::image::write_atomic;
use crate::metrics::{METRIC_NAMES, Metrics, higher_is_better};
use crate::viz::{ColourScale, LineChart};
use std::fmt::Write as _;
use std::path::Path;

/// The narrowest a gallery picture is shown, in CSS pixels: the frames are small (64 to 256
/// pixels wide), and a reader needs them big enough to see structure.
pub const GALLERY_MIN_WIDTH: usize = 320;

/// A report page.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// Page title and top heading.
    pub title: String,
    /// Text under the title; blank lines separate paragraphs.
    pub intro: String,
    /// The sections, in order.
    pub sections: Vec<Section>,
}

/// One section of a [`Report`].
#[derive(Clone, Debug, PartialEq)]
pub enum Section {
    /// Prose; blank lines separate paragraphs.
    Text {
        /// Section heading.
        heading: String,
        /// The text.
        body: String,
    },
    /// One row per model, one column per metric ([`METRIC_NAMES`]); the best value of each column
    /// is bold (lowest for errors, highest for the deltas; ties all bold, NaN never).
    MetricsTable {
        /// Section heading.
        heading: String,
        /// Model name and its metrics.
        rows: Vec<(String, Metrics)>,
    },
    /// A table of strings.
    Table {
        /// Section heading.
        heading: String,
        /// Column names.
        header: Vec<String>,
        /// Cells, row by row.
        rows: Vec<Vec<String>>,
    },
    /// A figure.
    Image {
        /// Section heading.
        heading: String,
        /// Path of the picture relative to the report file.
        path: String,
        /// Caption under the picture (also its alt text).
        caption: String,
    },
    /// Example pictures in rows (one per example), each shown at least [`GALLERY_MIN_WIDTH`]
    /// pixels wide, linked to its file, with its colour bar beside it.
    Gallery {
        /// Section heading.
        heading: String,
        /// Text under the heading; blank lines separate paragraphs.
        caption: String,
        /// The examples.
        rows: Vec<GalleryRow>,
    },
    /// A line chart drawn as inline SVG (see [`LineChart::to_svg`]).
    Chart {
        /// Section heading.
        heading: String,
        /// The chart.
        chart: LineChart,
        /// Caption under the chart; blank lines separate paragraphs.
        caption: String,
    },
}

/// One example of a [`Section::Gallery`]: a title and its pictures, left to right.
#[derive(Clone, Debug, PartialEq)]
pub struct GalleryRow {
    /// Heading of the example, e.g. "frame 3".
    pub title: String,
    /// The pictures.
    pub items: Vec<GalleryItem>,
}

/// One picture of a [`GalleryRow`].
#[derive(Clone, Debug, PartialEq)]
pub struct GalleryItem {
    /// Path of the picture relative to the report file; the picture links to it.
    pub path: String,
    /// Label over the picture (and, with the row's title, its alt text).
    pub label: String,
    /// The picture's size in pixels; it is shown at this size, or scaled up (pixelated) to
    /// [`GALLERY_MIN_WIDTH`] when narrower.
    pub width: usize,
    /// See `width`.
    pub height: usize,
    /// The colour scale of a depth picture or error map, drawn as a bar beside it.
    pub scale: Option<ColourScale>,
}

const CSS: &str = "body{font-family:DejaVu Sans,Helvetica,Arial,sans-serif;max-width:1200px;margin:2em auto;\
padding:0 1em;color:#222;line-height:1.45}h1{border-bottom:2px solid #ccc}h2{margin-top:1.8em}\
table{border-collapse:collapse;margin:0.8em 0}th,td{border:1px solid #ccc;padding:0.3em 0.7em}\
th{background:#f2f2f2}td.num{text-align:right;font-variant-numeric:tabular-nums}\
figure{margin:0.8em 0}img{max-width:100%;border:1px solid #ddd}figcaption{color:#555;font-size:0.92em}\
h3{font-size:1em;margin:1.2em 0 0.3em}.gallery-row{display:flex;flex-wrap:wrap;gap:14px}\
figure.tile{margin:0}figure.tile figcaption{color:#222}.pic{display:flex;align-items:flex-start;gap:4px}\
img.example{max-width:none;image-rendering:pixelated}svg.chart{max-width:100%;height:auto}";

/// `s` with `& < > " '` escaped, safe in element text and in quoted attributes.
pub fn escape(s: &str) -> String {
    crate::viz::escape(s)
}

/// Escaped paragraphs: blank lines split `text`, single newlines become `<br>`.
fn paragraphs(out: &mut String, text: &str) {
    for p in text.split("\n\n").map(str::trim).filter(|p| !p.is_empty()) {
        let _ = writeln!(out, "<p>{}</p>", escape(p).replace('\n', "<br>\n"));
    }
}

/// For each metric column, whether each row holds the best value.
fn best_cells(rows: &[(String, Metrics)]) -> Vec<[bool; 9]> {
    let mut best = vec![[false; 9]; rows.len()];
    for (j, name) in METRIC_NAMES.iter().enumerate() {
        let higher = higher_is_better(name).unwrap_or(false);
        let vals = rows
            .iter()
            .map(|(_, m)| m.values()[j])
            .filter(|v| !v.is_nan());
        let target = if higher {
            vals.fold(f64::NEG_INFINITY, f64::max)
        } else {
            vals.fold(f64::INFINITY, f64::min)
        };
        for (i, (_, m)) in rows.iter().enumerate() {
            best[i][j] = m.values()[j] == target;
        }
    }
    best
}

fn metrics_table(o: &mut String, rows: &[(String, Metrics)]) {
    o.push_str("<table>\n<tr><th>model</th>");
    for name in METRIC_NAMES {
        let arrow = if higher_is_better(name) == Some(true) {
            "&uarr;"
        } else {
            "&darr;"
        };
        let _ = write!(o, "<th>{name} {arrow}</th>");
    }
    o.push_str("</tr>\n");
    for ((model, m), best) in rows.iter().zip(best_cells(rows)) {
        let _ = write!(o, "<tr><td>{}</td>", escape(model));
        for (v, b) in m.values().iter().zip(best) {
            let cell = format!("{v:.4}");
            if b {
                let _ = write!(o, "<td class=\"num\"><b>{cell}</b></td>");
            } else {
                let _ = write!(o, "<td class=\"num\">{cell}</td>");
            }
        }
        o.push_str("</tr>\n");
    }
    o.push_str("</table>\n");
}

fn string_table(o: &mut String, header: &[String], rows: &[Vec<String>]) {
    o.push_str("<table>\n");
    if !header.is_empty() {
        o.push_str("<tr>");
        for h in header {
            let _ = write!(o, "<th>{}</th>", escape(h));
        }
        o.push_str("</tr>\n");
    }
    for r in rows {
        o.push_str("<tr>");
        for c in r {
            let _ = write!(o, "<td>{}</td>", escape(c));
        }
        o.push_str("</tr>\n");
    }
    o.push_str("</table>\n");
}

fn image(o: &mut String, path: &str, caption: &str) {
    let _ = writeln!(
        o,
        "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
        escape(path),
        escape(caption),
        escape(caption)
    );
}

fn gallery(o: &mut String, caption: &str, rows: &[GalleryRow]) {
    paragraphs(o, caption);
    for row in rows {
        let _ = writeln!(
            o,
            "<h3>{}</h3>\n<div class=\"gallery-row\">",
            escape(&row.title)
        );
        for item in &row.items {
            gallery_item(o, &row.title, item);
        }
        o.push_str("</div>\n");
    }
}

/// One picture: its label, the picture (linked to its file, scaled up to the minimum width
/// keeping its aspect) and its colour bar, as tall as the picture.
fn gallery_item(o: &mut String, row_title: &str, item: &GalleryItem) {
    let (w, h) = shown_size(item.width, item.height);
    let path = escape(&item.path);
    let _ = write!(
        o,
        "<figure class=\"tile\"><figcaption>{}</figcaption><div class=\"pic\">\
         <a href=\"{path}\"><img class=\"example\" src=\"{path}\" width=\"{w}\" height=\"{h}\" alt=\"{}, {}\"></a>",
        escape(&item.label),
        escape(&item.label),
        escape(row_title)
    );
    if let Some(scale) = &item.scale {
        o.push_str(&scale.to_svg(h));
    }
    o.push_str("</div></figure>\n");
}

/// The on-screen size of a `width` x `height` gallery picture: at least [`GALLERY_MIN_WIDTH`]
/// wide, same aspect.
fn shown_size(width: usize, height: usize) -> (usize, usize) {
    let width = width.max(1);
    if width >= GALLERY_MIN_WIDTH {
        return (width, height);
    }
    let h = (height * GALLERY_MIN_WIDTH).div_ceil(width);
    (GALLERY_MIN_WIDTH, h)
}

fn chart(o: &mut String, chart: &LineChart, caption: &str) {
    match chart.to_svg() {
        Ok(svg) => {
            let _ = writeln!(o, "<figure>{svg}</figure>");
        }
        // A report is still worth writing without one plot; say why it is missing.
        Err(e) => paragraphs(o, &format!("(no chart: {e})")),
    }
    paragraphs(o, caption);
}

impl Section {
    fn heading(&self) -> &str {
        match self {
            Section::Text { heading, .. }
            | Section::MetricsTable { heading, .. }
            | Section::Table { heading, .. }
            | Section::Image { heading, .. }
            | Section::Gallery { heading, .. }
            | Section::Chart { heading, .. } => heading,
        }
    }

    /// The section's HTML after its heading.
    fn body(&self, o: &mut String) {
        match self {
            Section::Text { body, .. } => paragraphs(o, body),
            Section::MetricsTable { rows, .. } => metrics_table(o, rows),
            Section::Table { header, rows, .. } => string_table(o, header, rows),
            Section::Image { path, caption, .. } => image(o, path, caption),
            Section::Gallery { caption, rows, .. } => gallery(o, caption, rows),
            Section::Chart {
                chart: c, caption, ..
            } => chart(o, c, caption),
        }
    }
}

impl Report {
    /// A report with a title and no sections.
    pub fn new(title: impl Into<String>, intro: impl Into<String>) -> Report {
        Report {
            title: title.into(),
            intro: intro.into(),
            sections: Vec::new(),
        }
    }

    /// The whole page as HTML5.
    pub fn to_html(&self) -> String {
        let mut o = String::new();
        let _ = writeln!(
            o,
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>{CSS}</style>\n</head>\n<body>",
            escape(&self.title)
        );
        let _ = writeln!(o, "<h1>{}</h1>", escape(&self.title));
        paragraphs(&mut o, &self.intro);
        for s in &self.sections {
            let _ = writeln!(o, "<section>\n<h2>{}</h2>", escape(s.heading()));
            s.body(&mut o);
            o.push_str("</section>\n");
        }
        o.push_str("</body>\n</html>\n");
        o
    }

    /// Writes [`Report::to_html`] to `path` atomically (creating the folder).
    ///
    /// # Errors
    /// [`crate::Error::Io`] when the file cannot be written.
    pub fn write(&self, path: &Path) -> Result<()> {
        write_atomic(path, self.to_html().as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::viz::Colormap;

    fn m(rmse: f64, delta1: f64) -> Metrics {
        Metrics {
            rmse,
            delta1,
            ..Metrics::default()
        }
    }

    fn sample() -> Report {
        Report {
            title: "Run <1> & co".into(),
            intro: "First para.\n\nSecond \"quoted\" para.".into(),
            sections: vec![
                Section::Text {
                    heading: "Setup".into(),
                    body: "a < b".into(),
                },
                Section::MetricsTable {
                    heading: "NYU 200 points".into(),
                    rows: vec![
                        ("ours".into(), m(0.2, 0.97)),
                        ("nearest".into(), m(0.5, 0.99)),
                        ("nan".into(), m(f64::NAN, f64::NAN)),
                    ],
                },
                Section::Table {
                    heading: "Timing".into(),
                    header: vec!["model".into(), "ms".into()],
                    rows: vec![vec!["ipbasic".into(), "12".into()]],
                },
                Section::Image {
                    heading: "Examples".into(),
                    path: "fig/rows.png".into(),
                    caption: "rgb, gt, 'ours'".into(),
                },
                Section::Gallery {
                    heading: "Pictures".into(),
                    caption: "Click a picture for its file.".into(),
                    rows: vec![GalleryRow {
                        title: "frame <0>".into(),
                        items: vec![
                            item("ex/0_rgb.png", "RGB", None),
                            item(
                                "ex/0_gt.png",
                                "ground truth",
                                Some(ColourScale::depth(Colormap::Turbo, 1.0, 4.0)),
                            ),
                            item("ex/0_err.png", "|error|", Some(ColourScale::error(0.6))),
                        ],
                    }],
                },
                Section::Chart {
                    heading: "Density".into(),
                    chart: LineChart {
                        title: "RMSE".into(),
                        x_label: "points".into(),
                        y_label: "RMSE (m)".into(),
                        series: vec![("ours".into(), vec![(10.0, 1.0), (100.0, 0.5)])],
                        log_x: true,
                    },
                    caption: "lower is better".into(),
                },
            ],
        }
    }

    fn item(path: &str, label: &str, scale: Option<ColourScale>) -> GalleryItem {
        GalleryItem {
            path: path.into(),
            label: label.into(),
            width: 64,
            height: 48,
            scale,
        }
    }

    #[test]
    fn escapes_text_everywhere() {
        let html = sample().to_html();
        assert!(html.contains("<title>Run &lt;1&gt; &amp; co</title>"));
        assert!(html.contains("<p>Second &quot;quoted&quot; para.</p>"));
        assert!(html.contains("<p>a &lt; b</p>"));
        assert!(html.contains("alt=\"rgb, gt, &#39;ours&#39;\""));
        assert!(!html.contains("Run <1>"));
        assert_eq!(escape("<&>\"'"), "&lt;&amp;&gt;&quot;&#39;");
    }

    #[test]
    fn best_value_is_bold_in_the_right_direction() {
        let html = sample().to_html();
        // rmse: lowest (ours 0.2) bold; delta1: highest (nearest 0.99) bold; NaN never bold.
        let row = |name: &str| {
            html.lines()
                .find(|l| l.starts_with(&format!("<tr><td>{name}</td>")))
                .unwrap()
                .to_string()
        };
        let cells = |r: String| {
            r.split("<td class=\"num\">")
                .skip(1)
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
        };
        let ours = cells(row("ours"));
        let nearest = cells(row("nearest"));
        let nan = cells(row("nan"));
        assert!(ours[0].starts_with("<b>0.2000</b>") && !nearest[0].starts_with("<b>"));
        assert!(nearest[4].starts_with("<b>0.9900</b>") && !ours[4].starts_with("<b>"));
        // mae ties at 0 for ours and nearest: both bold.
        assert!(ours[1].starts_with("<b>") && nearest[1].starts_with("<b>"));
        assert!(!nan[0].starts_with("<b>") && !nan[4].starts_with("<b>"));
        assert!(html.contains("<th>rmse &darr;</th>") && html.contains("<th>delta1 &uarr;</th>"));
    }

    #[test]
    fn every_section_appears_and_write_is_atomic() {
        let r = sample();
        let html = r.to_html();
        for h in [
            "Setup",
            "NYU 200 points",
            "Timing",
            "Examples",
            "Pictures",
            "Density",
        ] {
            assert!(html.contains(&format!("<h2>{h}</h2>")), "{h}");
        }
        assert!(html.contains("<img src=\"fig/rows.png\""));
        assert!(html.contains("<td>ipbasic</td><td>12</td>"));
        assert_eq!(html.matches("<section>").count(), 6);
        assert_eq!(html.matches("</section>").count(), 6);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out/report.html");
        r.write(&p).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), html);
        assert_eq!(
            std::fs::read_dir(p.parent().unwrap()).unwrap().count(),
            1,
            "temporary file left behind"
        );
    }

    #[test]
    fn gallery_pictures_are_big_linked_and_keyed() {
        let html = sample().to_html();
        // 64x48 shown at 320x240, inside a link to its own file.
        assert!(html.contains(
            "<a href=\"ex/0_gt.png\"><img class=\"example\" src=\"ex/0_gt.png\" width=\"320\" height=\"240\" alt=\"ground truth, frame &lt;0&gt;\"></a>"
        ));
        assert_eq!(html.matches("<img class=\"example\"").count(), 3);
        // A bar beside each scaled picture, as tall as it; none beside the camera image.
        assert_eq!(html.matches("<svg class=\"colorbar\"").count(), 2);
        assert!(html.contains(">depth (m)</text>") && html.contains(">|error| (m)</text>"));
        let rgb = html.split("ex/0_rgb.png").nth(2).unwrap();
        assert!(
            rgb.split("</figure>")
                .next()
                .unwrap()
                .find("<svg")
                .is_none()
        );
        assert!(html.contains("<h3>frame &lt;0&gt;</h3>"));
        assert_eq!(shown_size(400, 100), (400, 100));
        assert_eq!(shown_size(256, 80), (320, 100));
    }

    #[test]
    fn charts_are_inline_svg_and_a_bad_chart_is_a_note() {
        let mut r = sample();
        let html = r.to_html();
        assert!(html.contains("<figure><svg class=\"chart\""));
        assert!(html.contains("<p>lower is better</p>"));
        if let Some(Section::Chart { chart, .. }) = r.sections.last_mut() {
            chart.series.clear();
        }
        let html = r.to_html();
        assert!(!html.contains("<svg class=\"chart\"") && html.contains("(no chart: chart `RMSE`"));
    }
}
