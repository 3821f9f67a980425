//! The demo's report opened in a real browser: `depthfuse demo --quick` writes it, headless
//! Chromium loads a copy with a probe script injected first in its `<head>`, and the probe's
//! findings (console errors, image sizes, colour bars, the density chart's ticks and legend) come
//! back in the dumped DOM. `scripts/setup.sh` installs Debian's `chromium`; without it the test
//! fails and says so, rather than passing unchecked.

use serde_json::Value;
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The smallest on-screen width of an example picture, in CSS pixels.
const MIN_EXAMPLE_WIDTH: f64 = 320.0;
/// The fewest tick labels on each axis of the density chart.
const MIN_TICKS: usize = 4;
/// Longest a Chromium run may take before the test gives up on it.
const BROWSER_TIMEOUT: Duration = Duration::from_secs(180);

/// Runs first in the page: records console errors, uncaught exceptions and resources that fail to
/// load, then on `load` measures the page and writes the facts as JSON into `data-check` on
/// `<html>`, which `--dump-dom` prints.
const PROBE: &str = r#"<script>
(function () {
  var errors = [];
  var consoleError = console.error;
  console.error = function () {
    errors.push('console.error: ' + Array.prototype.join.call(arguments, ' '));
    consoleError.apply(console, arguments);
  };
  window.addEventListener('error', function (e) {
    var t = e.target;
    if (t && t !== window && (t.src || t.href)) { errors.push('failed to load ' + (t.src || t.href)); }
    else { errors.push('uncaught: ' + e.message); }
  }, true);
  window.addEventListener('unhandledrejection', function (e) { errors.push('unhandled rejection: ' + e.reason); });
  function box(el) {
    if (!el) { return null; }
    var b = el.getBoundingClientRect();
    return { left: b.left, right: b.right, top: b.top, bottom: b.bottom, width: b.width, height: b.height };
  }
  function all(root, sel) { return Array.prototype.slice.call(root.querySelectorAll(sel)); }
  function text(el) { return el ? el.textContent : null; }
  window.addEventListener('load', function () {
    var r = { errors: errors };
    r.images = all(document, 'img').map(function (i) {
      var a = i.parentElement;
      return { src: i.getAttribute('src'), natural: i.naturalWidth, shown: box(i).width, example: i.classList.contains('example'),
               link: a && a.tagName === 'A' ? a.getAttribute('href') : null };
    });
    r.tiles = all(document, 'figure.tile').map(function (f) {
      var bar = f.querySelector('svg.colorbar');
      return { label: text(f.querySelector('figcaption')), img: box(f.querySelector('img')), bar: box(bar),
               ticks: bar ? all(bar, 'text.tick').map(text) : [], title: bar ? text(bar.querySelector('text.title')) : null };
    });
    r.charts = all(document, 'svg.chart').map(function (c) {
      return { x_ticks: all(c, '.x-ticks text').map(text), y_ticks: all(c, '.y-ticks text').map(text),
               x_label: text(c.querySelector('text.x-label')), y_label: text(c.querySelector('text.y-label')),
               plot: box(c.querySelector('rect.plot-area')), legend: box(c.querySelector('g.legend')),
               legend_names: all(c, 'g.legend text').map(text), lines: all(c, 'polyline.series').map(box) };
    });
    var first = document.querySelector('section');
    r.first_heading = text(first && first.querySelector('h2'));
    r.first_header = first ? all(first, 'tr:first-child th').map(text) : [];
    document.documentElement.setAttribute('data-check', JSON.stringify(r));
  });
})();
</script>"#;

/// Chromium, from `DEPTHFUSE_CHROMIUM` or the usual names on `PATH`; a clear failure without it.
fn chromium() -> PathBuf {
    if let Some(p) = std::env::var_os("DEPTHFUSE_CHROMIUM") {
        return PathBuf::from(p);
    }
    let names = ["chromium", "chromium-browser", "google-chrome"];
    let path = std::env::var_os("PATH").unwrap_or_default();
    for dir in std::env::split_paths(&path) {
        for name in names {
            if dir.join(name).is_file() {
                return dir.join(name);
            }
        }
    }
    panic!(
        "this test needs headless Chromium and found none of {names:?} on PATH (nor DEPTHFUSE_CHROMIUM): \
         run scripts/setup.sh, which installs Debian's `chromium`"
    );
}

/// Runs `depthfuse demo --quick` into `dir/demo` and returns the report's path.
fn demo_report(dir: &Path) -> PathBuf {
    let out = dir.join("demo");
    let run = Command::new(env!("CARGO_BIN_EXE_depthfuse"))
        .args(["demo", "--quick", "--out"])
        .arg(&out)
        .output()
        .expect("run depthfuse");
    assert!(
        run.status.success(),
        "depthfuse demo --quick failed:\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    out.join("report.html")
}

/// A copy of `report` beside it (so relative image paths still resolve) with [`PROBE`] first in
/// its `<head>`.
fn probed_copy(report: &Path) -> PathBuf {
    let html = std::fs::read_to_string(report).expect("read report.html");
    assert!(html.contains("<head>"), "report.html has no <head>");
    let probed = html.replacen("<head>", &format!("<head>\n{PROBE}"), 1);
    let path = report.with_file_name("report_probed.html");
    std::fs::write(&path, probed).expect("write the probed copy");
    path
}

/// Loads `page` in headless Chromium; returns (dumped DOM, Chromium's log).
fn load_in_chromium(page: &Path, profile: &Path) -> (String, String) {
    let mut child = Command::new(chromium())
        .args([
            "--headless",
            "--disable-gpu",
            "--no-sandbox",
            "--no-first-run",
            "--disable-dev-shm-usage",
            "--window-size=1400,2400",
            "--virtual-time-budget=10000",
            "--enable-logging=stderr",
            "--v=0",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("file://{}", page.canonicalize().unwrap().display()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start chromium");
    let (mut stdout, mut stderr) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let out = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });
    let err = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let started = Instant::now();
    while child.try_wait().expect("wait for chromium").is_none() {
        if started.elapsed() > BROWSER_TIMEOUT {
            let _ = child.kill();
            panic!("chromium did not finish in {BROWSER_TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    (out.join().unwrap(), err.join().unwrap())
}

/// The probe's JSON from the dumped DOM.
fn probe_result(dom: &str, log: &str) -> Value {
    let Some(start) = dom.find("data-check=\"") else {
        panic!(
            "the probe wrote no result: the page did not load or a script failed.\nDOM head: {}\nChromium log:\n{log}",
            &dom[..dom.len().min(500)]
        );
    };
    let rest = &dom[start + "data-check=\"".len()..];
    let raw = &rest[..rest.find('"').expect("end of data-check")];
    let json = raw
        .replace("&quot;", "\"")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&#39;", "'")
        .replace("&nbsp;", "\u{a0}")
        .replace("&amp;", "&");
    serde_json::from_str(&json).unwrap_or_else(|e| panic!("probe JSON: {e}\n{json}"))
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("no number {key} in {v}"))
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|s| s.as_str().unwrap_or("").to_string())
        .collect()
}

/// Whether two boxes share any point (touching counts: a flat line has zero height).
fn overlaps(a: &Value, b: &Value) -> bool {
    num(a, "left") <= num(b, "right")
        && num(b, "left") <= num(a, "right")
        && num(a, "top") <= num(b, "bottom")
        && num(b, "top") <= num(a, "bottom")
}

fn check_no_errors(r: &Value, log: &str) {
    let errors = strings(&r["errors"]);
    assert!(errors.is_empty(), "the page reported errors: {errors:#?}");
    let bad: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("Uncaught") || l.contains("Failed to load resource"))
        .collect();
    assert!(bad.is_empty(), "Chromium logged page errors: {bad:#?}");
}

fn check_images(r: &Value) {
    let images = r["images"].as_array().expect("images");
    let examples: Vec<&Value> = images.iter().filter(|i| i["example"] == true).collect();
    assert!(
        examples.len() >= 8,
        "expected the example gallery (two frames of rooms and of streets), found {} pictures",
        examples.len()
    );
    for img in images {
        assert!(num(img, "natural") > 0.0, "image did not load: {img}");
    }
    for img in examples {
        assert!(
            num(img, "shown") >= MIN_EXAMPLE_WIDTH,
            "example shown narrower than {MIN_EXAMPLE_WIDTH} px: {img}"
        );
        assert_eq!(
            img["link"], img["src"],
            "example not linked to its own file: {img}"
        );
    }
}

fn check_colour_bars(r: &Value) {
    let tiles = r["tiles"].as_array().expect("tiles");
    assert!(!tiles.is_empty(), "no gallery tiles");
    for t in tiles {
        let (img, bar) = (&t["img"], &t["bar"]);
        assert!(!bar.is_null(), "no colour bar beside {t}");
        assert!(
            num(bar, "left") >= num(img, "right") - 0.5,
            "colour bar not beside the picture: {t}"
        );
        assert!(
            (num(bar, "height") - num(img, "height")).abs() <= 4.0,
            "colour bar not as tall as the picture: {t}"
        );
        let ticks = strings(&t["ticks"]);
        assert!(ticks.len() >= 3, "colour bar with too few labels: {t}");
        assert!(
            ticks.iter().all(|v| v.parse::<f64>().is_ok()),
            "non-numeric labels: {t}"
        );
        let title = t["title"].as_str().unwrap_or("");
        assert!(
            title.ends_with("(m)"),
            "colour bar without a unit in metres: {t}"
        );
    }
}

fn check_density_chart(r: &Value) {
    let charts = r["charts"].as_array().expect("charts");
    assert_eq!(charts.len(), 1, "expected the density chart as inline SVG");
    let c = &charts[0];
    for axis in ["x_ticks", "y_ticks"] {
        let ticks = strings(&c[axis]);
        assert!(
            ticks.len() >= MIN_TICKS,
            "{axis}: {} tick labels, want {MIN_TICKS}: {ticks:?}",
            ticks.len()
        );
    }
    assert_eq!(c["y_label"], "RMSE (m)");
    assert!(
        c["x_label"].as_str().unwrap_or("").contains("points"),
        "{c}"
    );
    let (plot, legend) = (&c["plot"], &c["legend"]);
    assert!(
        !overlaps(legend, plot),
        "the legend {legend} overlaps the plot area {plot}"
    );
    let lines = c["lines"].as_array().expect("lines");
    assert!(lines.len() >= 3, "expected several methods' lines: {c}");
    for line in lines {
        assert!(
            !overlaps(legend, line),
            "the legend {legend} overlaps a line {line}"
        );
    }
    assert_eq!(strings(&c["legend_names"]).len(), lines.len());
}

fn check_glance_table(r: &Value) {
    let heading = r["first_heading"].as_str().unwrap_or("");
    assert!(
        heading.starts_with("At a glance"),
        "first section: {heading}"
    );
    let header = strings(&r["first_header"]).join(" | ");
    for needle in ["nearest", "ipbasic", "inductive", "/ best classical"] {
        assert!(header.contains(needle), "glance table header: {header}");
    }
}

#[test]
fn the_demo_report_renders_cleanly_in_chromium() {
    let browser = chromium();
    assert!(browser.exists(), "{} does not exist", browser.display());
    let dir = tempfile::tempdir().unwrap();
    let report = demo_report(dir.path());
    let page = probed_copy(&report);
    let (dom, log) = load_in_chromium(&page, &dir.path().join("chromium-profile"));
    let r = probe_result(&dom, &log);
    check_no_errors(&r, &log);
    check_images(&r);
    check_colour_bars(&r);
    check_density_chart(&r);
    check_glance_table(&r);
}
