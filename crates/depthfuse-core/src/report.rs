//! A self-contained HTML report of a run: text, metric tables (best value per column in bold),
//! generic tables and figures. One page, inline CSS, every text HTML-escaped; images are linked by
//! relative path so the report folder can be moved or zipped as a whole.

use crate::error::Result;
use crate::image::write_atomic;
use crate::metrics::{METRIC_NAMES, Metrics, higher_is_better};
use std::fmt::Write as _;
use std::path::Path;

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
}

const CSS: &str = "body{font-family:DejaVu Sans,Helvetica,Arial,sans-serif;max-width:1200px;margin:2em auto;\
padding:0 1em;color:#222;line-height:1.45}h1{border-bottom:2px solid #ccc}h2{margin-top:1.8em}\
table{border-collapse:collapse;margin:0.8em 0}th,td{border:1px solid #ccc;padding:0.3em 0.7em}\
th{background:#f2f2f2}td.num{text-align:right;font-variant-numeric:tabular-nums}\
figure{margin:0.8em 0}img{max-width:100%;border:1px solid #ddd}figcaption{color:#555;font-size:0.92em}";

/// `s` with `& < > " '` escaped, safe in element text and in quoted attributes.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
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
            match s {
                Section::Text { heading, body } => {
                    let _ = writeln!(o, "<section>\n<h2>{}</h2>", escape(heading));
                    paragraphs(&mut o, body);
                }
                Section::MetricsTable { heading, rows } => {
                    let _ = writeln!(
                        o,
                        "<section>\n<h2>{}</h2>\n<table>\n<tr><th>model</th>",
                        escape(heading)
                    );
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
                Section::Table {
                    heading,
                    header,
                    rows,
                } => {
                    let _ = writeln!(o, "<section>\n<h2>{}</h2>\n<table>", escape(heading));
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
                Section::Image {
                    heading,
                    path,
                    caption,
                } => {
                    let _ = writeln!(
                        o,
                        "<section>\n<h2>{}</h2>\n<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
                        escape(heading),
                        escape(path),
                        escape(caption),
                        escape(caption)
                    );
                }
            }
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
            ],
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
        for h in ["Setup", "NYU 200 points", "Timing", "Examples"] {
            assert!(html.contains(&format!("<h2>{h}</h2>")), "{h}");
        }
        assert!(html.contains("<img src=\"fig/rows.png\""));
        assert!(html.contains("<td>ipbasic</td><td>12</td>"));
        assert_eq!(html.matches("<section>").count(), 4);
        assert_eq!(html.matches("</section>").count(), 4);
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
}
