//! `depthfuse demo`, the embedded default: synthesise fresh indoor scenes with a planar LIDAR
//! (from a seed no shipped model was trained on), evaluate the shipped `indoor` model
//! (`models/indoor`, see [`depthfuse::infer::registry`]) with the classical baselines (nearest fill,
//! IP-Basic) at the LIDAR, at 200 uniform points and across LIDAR densities, and write
//! `report.html`, `summary.json` and pictures; then the same for fresh streets with the shipped
//! `outdoor` model when it is there. With `--train` it instead trains a small
//! inductive model and Ma et al.'s early fusion from scratch on the synthesised frames first.
//! No download; minutes on a 2-core CPU.

use depthfuse::error::Result;
use depthfuse::eval::{EvalJob, PredictorSource, results_table};
use depthfuse::eval::{EvalResult, Predictor};
use depthfuse::infer::Completer;
use depthfuse::loader::Pipeline;
use depthfuse::model::{Preset, Variant};
use depthfuse::precision::Precision;
use depthfuse::train::{TrainConfig, TrainJob};
use depthfuse_core::baselines::Baseline;
use depthfuse_core::data::Split;
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::image::{write_atomic, write_png_rgb8};
use depthfuse_core::lidar::LidarSpec;
use depthfuse_core::metrics::{Metrics, TABLE_METRICS, metric_label};
use depthfuse_core::report::{GALLERY_MIN_WIDTH, GalleryItem, GalleryRow, Report, Section};
use depthfuse_core::synth::{SceneKind, SynthConfig};
use depthfuse_core::viz::{
    Colormap, ColourScale, LineChart, Tile, colorize, depth_range, error_map, overlay_points,
    write_panel,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;
use tch::Device;

/// Which networks the demo evaluates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Networks {
    /// The shipped models (`models/`), on frames they never saw.
    Shipped,
    /// Train the small inductive network and early-ma from scratch first (`--train`).
    Train,
}

/// How big a demo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    /// The README's demo (a few minutes on 2 cores).
    Full,
    /// Every step on tiny data (about a minute), for tests and smoke checks.
    Quick,
}

struct Plan {
    frames: usize,
    height: usize,
    width: usize,
    epochs: usize,
    preset: Preset,
    /// LIDAR angular resolutions (deg) of the density sweep.
    sweep: &'static [f32],
    picture_rows: usize,
}

impl Scale {
    fn plan(self) -> Plan {
        match self {
            Scale::Full => Plan {
                frames: 200,
                height: 96,
                width: 128,
                epochs: 8,
                preset: Preset::Small,
                sweep: &[4.0, 1.0, 0.5],
                picture_rows: 4,
            },
            Scale::Quick => Plan {
                frames: 24,
                height: 48,
                width: 64,
                epochs: 1,
                preset: Preset::Tiny,
                sweep: &[2.0, 0.5],
                picture_rows: 2,
            },
        }
    }
}

/// Seed of the demo's scenes; the shipped models were trained on other seeds
/// ([`crate::reproduce::data_seed`]), so every frame is new to them.
pub const DEMO_SEED: u64 = 7;

/// Runs the demo into `out`; returns the path of `report.html`.
pub fn run(
    out: &Path,
    scale: Scale,
    networks: Networks,
    device: Device,
    precision: Precision,
) -> Result<PathBuf> {
    let started = Instant::now();
    let plan = scale.plan();
    // The flag that reruns this demo at its size.
    let quick_flag = if matches!(scale, Scale::Quick) {
        " --quick"
    } else {
        ""
    };
    std::fs::create_dir_all(out).map_err(|e| depthfuse_core::Error::io(out, e))?;
    // Fail before any work when the shipped model is missing.
    let shipped = match networks {
        Networks::Shipped => Some(depthfuse::infer::registry::require("indoor").map_err(|e| {
            depthfuse::error::Error::Model(format!(
                "{e}; `depthfuse demo --train` trains the networks from scratch instead"
            ))
        })?),
        Networks::Train => None,
    };

    // 1. Data: indoor rooms seen by a camera with a planar LIDAR 10 cm below it; with the
    //    shipped model every frame is a val frame (nothing is trained here).
    let data_dir = out.join("data");
    let mut synth = SynthConfig::new(SceneKind::Indoor, plan.width, plan.height, DEMO_SEED);
    if shipped.is_some() {
        synth.val_fraction = 1.0;
    }
    eprintln!(
        "[1/4] synthesising {} indoor frames at {}x{} -> {}",
        plan.frames,
        plan.height,
        plan.width,
        data_dir.display()
    );
    let _ = std::fs::remove_dir_all(&data_dir);
    let manifest = depthfuse::ui::synthesise(&synth, plan.frames, &data_dir, true)?;
    let data_spec = format!("{}:folder", data_dir.display());

    // 2. The networks: the shipped model, or the paper's network and the early-fusion
    //    baseline trained here on the LIDAR channel.
    let runs: Vec<(String, PathBuf)> = match &shipped {
        Some(dir) => {
            eprintln!("[2/4] shipped model: {}", dir.display());
            vec![("inductive".to_string(), dir.clone())]
        }
        None => train_networks(out, &plan, &data_spec, device, precision)?,
    };

    // 3. Evaluate everything on the val split: the dataset's LIDAR, then a density sweep.
    eprintln!("[3/4] evaluating");
    let mut sources: Vec<(String, PredictorSource)> = vec![
        (
            "nearest".into(),
            PredictorSource::Classical(Baseline::Nearest),
        ),
        (
            "ipbasic".into(),
            PredictorSource::Classical(Baseline::IpBasic),
        ),
    ];
    for (name, run) in &runs {
        sources.push((name.clone(), PredictorSource::Checkpoint(run.clone())));
    }
    // The dataset's LIDAR, 200 uniform points, then the LIDAR density sweep.
    let mut sweep_specs = vec![Sparsifier::Dataset, Sparsifier::Uniform(200)];
    for &res in plan.sweep {
        let mut lidar = LidarSpec::indoor();
        for p in &mut lidar.planes {
            p.resolution_deg = res;
        }
        sweep_specs.push(Sparsifier::Lidar(lidar));
    }
    let mut summary: BTreeMap<String, Metrics> = BTreeMap::new();
    let mut summary_uniform: BTreeMap<String, Metrics> = BTreeMap::new();
    let mut all_results: Vec<(String, Vec<EvalResult>)> = Vec::new();
    for (name, src) in &sources {
        let eval_dir = out.join("eval").join(name);
        let job = EvalJob::new(src.clone(), &data_spec, &sweep_specs).on(device, precision);
        let results = job.run(&eval_dir)?;
        summary.insert(name.clone(), results[0].metrics);
        summary_uniform.insert(name.clone(), results[1].metrics);
        all_results.push((name.clone(), results));
    }
    println!(
        "{}",
        results_table(
            &all_results
                .iter()
                .map(|(_, r)| r[0].clone())
                .collect::<Vec<_>>(),
        )
    );

    // 4. Pictures, plot and report.
    eprintln!("[4/4] writing the report");
    let series: Vec<(String, Vec<(f64, f64)>)> = all_results
        .iter()
        .map(|(n, rs)| {
            (
                n.clone(),
                rs[2..]
                    .iter()
                    .map(|r| (r.mean_points, r.metrics.rmse))
                    .collect(),
            )
        })
        .collect();
    let density = LineChart {
        title: "RMSE against LIDAR density (angular resolution)".into(),
        x_label: "LIDAR points per frame".into(),
        y_label: "RMSE (m)".into(),
        series,
        log_x: true,
    };
    depthfuse::eval::plot_density(
        &out.join("density.png"),
        &density.title,
        &density.x_label,
        &density.series,
    )?;
    let example_rows = example_rows(
        &data_spec,
        &runs,
        Baseline::IpBasic,
        plan.picture_rows,
        device,
        precision,
    )?;
    write_examples_panel(&out.join("examples.png"), &example_rows)?;
    let gallery = write_gallery(out, "examples", &example_rows)?;
    write_atomic(
        &out.join("summary.json"),
        &serde_json::to_vec_pretty(&summary).expect("json"),
    )?;
    write_atomic(
        &out.join("summary_uniform200.json"),
        &serde_json::to_vec_pretty(&summary_uniform).expect("json"),
    )?;

    // 5. Streets with the shipped outdoor model, when it is there.
    let outdoor = match (&shipped, depthfuse::infer::registry::find("outdoor")) {
        (Some(_), Some(dir)) => Some(outdoor_part(out, &plan, &dir, device, precision)?),
        _ => None,
    };

    let mut sweep_rows = Vec::new();
    for (name, rs) in &all_results {
        for r in &rs[2..] {
            let mut row = vec![
                name.clone(),
                r.sparsifier.clone(),
                format!("{:.0}", r.mean_points),
            ];
            for m in TABLE_METRICS {
                row.push(format!("{:.3}", r.metrics.get(m).expect("a metric name")));
            }
            sweep_rows.push(row);
        }
    }
    let mut inputs = vec![
        ("rooms, planar LIDAR".to_string(), summary.clone()),
        (
            "rooms, 200 uniform points".to_string(),
            summary_uniform.clone(),
        ),
    ];
    inputs.extend(sweep_inputs(&all_results, plan.sweep));
    if let Some(streets) = &outdoor {
        inputs.push(("streets, planar LIDAR".into(), streets.planar.clone()));
        inputs.push((
            "streets, 200 uniform points".into(),
            streets.uniform.clone(),
        ));
    }
    let resolutions: Vec<String> = plan.sweep.iter().map(|r| r.to_string()).collect();
    let report = Report {
        title: "depthfuse demo: planar LIDAR + camera depth completion".into(),
        intro: match &shipped {
            Some(dir) => format!(
                "{} synthetic indoor scenes at {}x{} (seed {DEMO_SEED}, which no shipped model was trained on), sparse input from a simulated planar LIDAR \
                 mounted 10 cm below the camera. The network is the shipped model {} (the small inductive preset; its recipe is in that folder); \
                 classical baselines need no training. Total time {:.0} s. Reproduce with `depthfuse demo{quick_flag} --out {}`.",
                manifest.val,
                plan.height,
                plan.width,
                dir.display(),
                started.elapsed().as_secs_f64(),
                out.display()
            ),
            None => format!(
                "Synthetic indoor scenes ({} train / {} val frames at {}x{}), sparse input from a simulated planar LIDAR mounted 10 cm below the camera. \
                 Networks trained {} epochs with Adam on the CPU ({} preset); classical baselines need no training. Total time {:.0} s. \
                 Reproduce with `depthfuse demo{quick_flag} --train --out {}`.",
                manifest.train,
                manifest.val,
                plan.height,
                plan.width,
                plan.epochs,
                format!("{:?}", plan.preset).to_lowercase(),
                started.elapsed().as_secs_f64(),
                out.display()
            ),
        },
        sections: vec![
            glance_table(&inputs),
            Section::Text {
                heading: "Reading the numbers".into(),
                body: reading(&summary),
            },
            Section::MetricsTable {
                heading: "Metrics at the planar LIDAR (metres)".into(),
                rows: summary.iter().map(|(k, v)| (k.clone(), *v)).collect(),
            },
            Section::MetricsTable {
                heading: "Metrics at 200 uniform points (metres)".into(),
                rows: summary_uniform
                    .iter()
                    .map(|(k, v)| (k.clone(), *v))
                    .collect(),
            },
            gallery_section("Examples", "examples.png", gallery),
            Section::Chart {
                heading: "Density sweep".into(),
                chart: density,
                caption: format!(
                    "Mean RMSE over the val frames against the mean number of LIDAR points per frame, as the LIDAR's angular resolution goes through {} deg (log x axis). The same plot as a picture: density.png.",
                    resolutions.join(", ")
                ),
            },
            Section::Table {
                heading: "Density sweep".into(),
                header: ["model", "sparsifier", "points"]
                    .map(String::from)
                    .into_iter()
                    .chain(TABLE_METRICS.map(metric_label))
                    .collect(),
                rows: sweep_rows,
            },
        ],
    };
    let mut report = report;
    // A model's uncertainty at the planar LIDAR and at 200 points: its scores beside the
    // distance heuristic's, and the two plots of each.
    for (name, rs) in &all_results {
        report.sections.extend(uncertainty_sections(name, rs));
    }
    if let Some(streets) = outdoor {
        let Streets {
            frames,
            planar,
            uniform,
            gallery,
        } = streets;
        report.sections.extend([
            Section::Text { heading: "Streets".into(), body: format!("{frames} synthetic street scenes at {OUTDOOR_HEIGHT}x{OUTDOOR_WIDTH} (seed {DEMO_SEED}, new to every shipped model) with the shipped outdoor model: {}", reading(&planar)) },
            Section::MetricsTable { heading: "Streets: metrics at the planar LIDAR (metres)".into(), rows: planar.iter().map(|(k, v)| (k.clone(), *v)).collect() },
            Section::MetricsTable { heading: "Streets: metrics at 200 uniform points (metres)".into(), rows: uniform.iter().map(|(k, v)| (k.clone(), *v)).collect() },
            gallery_section("Streets: examples", "examples_outdoor.png", gallery),
        ]);
    }
    let path = out.join("report.html");
    report.write(&path)?;
    Ok(path)
}

/// The density sweep's inputs for [`glance_table`]: per LIDAR resolution of `sweep` (the
/// results after the first two of each method), its label and every method's metrics.
fn sweep_inputs(
    all_results: &[(String, Vec<EvalResult>)],
    sweep: &[f32],
) -> Vec<(String, BTreeMap<String, Metrics>)> {
    sweep
        .iter()
        .enumerate()
        .map(|(i, res)| {
            let at = |rs: &[EvalResult]| rs.get(2 + i).cloned();
            let points = all_results
                .first()
                .and_then(|(_, rs)| at(rs))
                .map_or(f64::NAN, |r| r.mean_points);
            let metrics = all_results
                .iter()
                .filter_map(|(n, rs)| at(rs).map(|r| (n.clone(), r.metrics)))
                .collect();
            (
                format!("rooms, LIDAR at {res} deg ({points:.0} points)"),
                metrics,
            )
        })
        .collect()
}

/// The classical fills, in the order of the report's tables.
const CLASSICAL: [&str; 2] = ["nearest", "ipbasic"];

/// The report's first table: the RMSE of every method for each input (label, method -> metrics),
/// and each network's over the best classical method's (below 1: the network is better).
fn glance_table(inputs: &[(String, BTreeMap<String, Metrics>)]) -> Section {
    let mut networks: Vec<&String> = inputs
        .iter()
        .flat_map(|(_, m)| m.keys())
        .filter(|n| !CLASSICAL.contains(&n.as_str()))
        .collect();
    networks.sort();
    networks.dedup();
    let mut header = vec!["input".to_string()];
    header.extend(CLASSICAL.iter().map(|c| format!("{c} RMSE (m)")));
    header.extend(networks.iter().map(|n| format!("{n} RMSE (m)")));
    header.extend(networks.iter().map(|n| format!("{n} / best classical")));
    let rows = inputs
        .iter()
        .map(|(label, m)| glance_row(label, m, &networks))
        .collect();
    Section::Table {
        heading: "At a glance: the model against classical fill (RMSE, metres; ratio below 1: the model is better)".into(),
        header,
        rows,
    }
}

fn glance_row(label: &str, m: &BTreeMap<String, Metrics>, networks: &[&String]) -> Vec<String> {
    let rmse = |n: &str| m.get(n).map(|x| x.rmse);
    let cell = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    let best_classical = CLASSICAL
        .iter()
        .filter_map(|c| rmse(c).map(|v| (*c, v)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    let mut row = vec![label.to_string()];
    row.extend(CLASSICAL.iter().map(|c| cell(rmse(c))));
    row.extend(networks.iter().map(|n| cell(rmse(n))));
    row.extend(networks.iter().map(|n| match (rmse(n), best_classical) {
        (Some(v), Some((c, b))) => format!("{:.2} (vs {c})", v / b),
        _ => "-".to_string(),
    }));
    row
}

/// The street frames' size: the outdoor reproduction's (KITTI-like aspect).
const OUTDOOR_HEIGHT: usize = 80;
const OUTDOOR_WIDTH: usize = 256;

/// The report's uncertainty table and plots for the first two results (planar LIDAR, 200
/// points) of model `name`, in `eval/NAME/`; none without an uncertainty head.
fn uncertainty_sections(name: &str, results: &[EvalResult]) -> Vec<Section> {
    use depthfuse_core::uncertainty::UNCERTAINTY_METRIC_NAMES;
    let scored: Vec<&EvalResult> = results
        .iter()
        .take(2)
        .filter(|r| r.uncertainty.is_some())
        .collect();
    if scored.is_empty() {
        return Vec::new();
    }
    let mut header = vec!["input".to_string(), "of".to_string()];
    header.extend(UNCERTAINTY_METRIC_NAMES.iter().map(|n| n.to_string()));
    let mut rows = Vec::new();
    for r in &scored {
        let u = r.uncertainty.as_ref().expect("filtered");
        for (who, m) in [
            ("network", Some(&u.network)),
            ("distance heuristic", u.heuristic.as_ref()),
        ] {
            if let Some(m) = m {
                let mut row = vec![r.sparsifier.clone(), who.to_string()];
                row.extend(m.values().iter().map(|v| format!("{v:.3}")));
                rows.push(row);
            }
        }
    }
    let mut sections = vec![Section::Table {
        heading: format!(
            "Uncertainty of {name} (kept_*: pixels with standard deviation <= {} m)",
            scored[0].uncertainty.as_ref().map_or(0.0, |u| u.max_std)
        ),
        header,
        rows,
    }];
    for r in &scored {
        let (sparsification, reliability) =
            depthfuse::eval::uncertainty_plot_names(&r.sparsifier, results.len() > 1);
        sections.push(Section::Image {
            heading: format!("{name}: sparsification curve, {}", r.sparsifier),
            path: format!("eval/{name}/{sparsification}"),
            caption: "RMSE of the pixels left after removing the most uncertain, over the full map's; the oracle removes the largest errors first".into(),
        });
        sections.push(Section::Image {
            heading: format!("{name}: reliability diagram, {}", r.sparsifier),
            path: format!("eval/{name}/{reliability}"),
            caption: "observed against nominal coverage of the central intervals".into(),
        });
    }
    sections
}

/// The demo's street part: fresh outdoor frames, the shipped outdoor model `model` and the
/// classical baselines at the planar LIDAR and at 200 uniform points. Writes `data_outdoor/`,
/// `eval_outdoor/`, `summary_outdoor.json`, `examples_outdoor.png` and the pictures of
/// `examples_outdoor/`.
fn outdoor_part(
    out: &Path,
    plan: &Plan,
    model: &Path,
    device: Device,
    precision: Precision,
) -> Result<Streets> {
    let frames = plan.frames / 2;
    let data_dir = out.join("data_outdoor");
    let mut synth = SynthConfig::new(SceneKind::Outdoor, OUTDOOR_WIDTH, OUTDOOR_HEIGHT, DEMO_SEED);
    synth.val_fraction = 1.0;
    eprintln!(
        "[streets] {frames} outdoor frames, shipped model {}",
        model.display()
    );
    let _ = std::fs::remove_dir_all(&data_dir);
    let manifest = depthfuse::ui::synthesise(&synth, frames, &data_dir, true)?;
    let data_spec = format!("{}:folder", data_dir.display());
    let mut planar = BTreeMap::new();
    let mut uniform = BTreeMap::new();
    for (name, src) in [
        ("nearest", PredictorSource::Classical(Baseline::Nearest)),
        ("ipbasic", PredictorSource::Classical(Baseline::IpBasic)),
        (
            "inductive",
            PredictorSource::Checkpoint(model.to_path_buf()),
        ),
    ] {
        let inputs = [Sparsifier::Dataset, Sparsifier::Uniform(200)];
        let job = EvalJob::new(src, &data_spec, &inputs).on(device, precision);
        let results = job.run(&out.join("eval_outdoor").join(name))?;
        planar.insert(name.to_string(), results[0].metrics);
        uniform.insert(name.to_string(), results[1].metrics);
    }
    let rows = example_rows(
        &data_spec,
        &[("inductive".to_string(), model.to_path_buf())],
        Baseline::IpBasic,
        plan.picture_rows,
        device,
        precision,
    )?;
    write_examples_panel(&out.join("examples_outdoor.png"), &rows)?;
    let gallery = write_gallery(out, "examples_outdoor", &rows)?;
    write_atomic(
        &out.join("summary_outdoor.json"),
        &serde_json::to_vec_pretty(&serde_json::json!({"planar": planar, "uniform:200": uniform}))
            .expect("json"),
    )?;
    Ok(Streets {
        frames: manifest.val,
        planar,
        uniform,
        gallery,
    })
}

/// What the street part gives the report.
struct Streets {
    /// Val frames evaluated.
    frames: usize,
    /// Method -> metrics at the planar LIDAR.
    planar: BTreeMap<String, Metrics>,
    /// Method -> metrics at 200 uniform points.
    uniform: BTreeMap<String, Metrics>,
    /// The example pictures.
    gallery: Vec<GalleryRow>,
}

/// Trains the small inductive network and early-ma from scratch on the demo's train split.
fn train_networks(
    out: &Path,
    plan: &Plan,
    data_spec: &str,
    device: Device,
    precision: Precision,
) -> Result<Vec<(String, PathBuf)>> {
    let mut runs = Vec::new();
    for (i, variant) in [Variant::Inductive, Variant::EarlyMa]
        .into_iter()
        .enumerate()
    {
        // The preset's own recipe for the variant (Adam for the CPU presets, see
        // TrainConfig::preset), as `train --preset` gives it.
        let cfg = TrainConfig {
            batch: 8,
            seed: 1,
            checkpoint_every: 0,
            precision,
            ..TrainConfig::preset(plan.preset, variant, Some(plan.epochs))
        };
        let run = out.join("runs").join(variant.name());
        let _ = std::fs::remove_dir_all(&run);
        eprintln!(
            "[2/4] training {variant} ({} of 2), {} epochs",
            i + 1,
            plan.epochs
        );
        let summary = TrainJob::new(data_spec, Sparsifier::Dataset, &run, device).run(&cfg)?;
        eprintln!(
            "      {variant}: best val RMSE {:.3} m after {} steps in {:.0} s",
            summary.best_rmse, summary.steps, summary.seconds
        );
        runs.push((variant.name().to_string(), run));
    }

    Ok(runs)
}

/// A plain-words comparison of the best learned and the best classical method.
fn reading(summary: &BTreeMap<String, Metrics>) -> String {
    fn best(summary: &BTreeMap<String, Metrics>, names: &[&'static str]) -> (&'static str, f64) {
        names
            .iter()
            .filter_map(|n| summary.get(*n).map(|m| (*n, m.rmse)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or(("none", f64::NAN))
    }
    let (net, net_rmse) = best(summary, &["inductive", "early-ma"]);
    let (classic, classic_rmse) = best(summary, &["nearest", "ipbasic"]);
    let verdict = if net_rmse < classic_rmse {
        format!(
            "The best network ({net}, RMSE {net_rmse:.3} m) beats the best classical method ({classic}, {classic_rmse:.3} m)."
        )
    } else {
        format!(
            "The best classical method ({classic}, RMSE {classic_rmse:.3} m) beats the best network ({net}, {net_rmse:.3} m): \
             a few minutes of CPU training from scratch teach the networks the scene's scale from the LIDAR, not yet its structure."
        )
    };
    format!(
        "{verdict} The small preset predicts depth relative to the mean observed depth and adds the image-wide CNP aggregation \
         (both options of ModelConfig, off in the paper preset). For the paper's setting train the paper preset with ImageNet \
         weights (--pretrained) on a GPU: depthfuse train --preset paper --device cuda ..."
    )
}

/// One picture of an example row: the tile and, for depth pictures and error maps, the colour
/// scale that coloured it (for the report's colour bar).
struct ExamplePicture {
    tile: Tile,
    scale: Option<ColourScale>,
}

/// The pictures of one val frame, left to right.
struct ExampleRow {
    frame: usize,
    pictures: Vec<ExamplePicture>,
}

/// An examples picture for `rows` val frames of `data_spec` at its own LIDAR: RGB + LIDAR |
/// ground truth | the classical `baseline` | each network of `nets` (name, run or checkpoint) |
/// |error| of the one named `inductive`. Written to `path` (the demo's and the reproduction's
/// `examples.png`).
pub fn examples_panel(
    path: &Path,
    data_spec: &str,
    nets: &[(String, PathBuf)],
    baseline: Baseline,
    rows: usize,
    device: Device,
    precision: Precision,
) -> Result<()> {
    let rows = example_rows(data_spec, nets, baseline, rows, device, precision)?;
    write_examples_panel(path, &rows)
}

/// Writes `rows` as one labelled panel PNG (`examples.png`).
fn write_examples_panel(path: &Path, rows: &[ExampleRow]) -> Result<()> {
    let grid: Vec<Vec<Tile>> = rows
        .iter()
        .map(|r| r.pictures.iter().map(|p| p.tile.clone()).collect())
        .collect();
    write_panel(path, &grid, 4)?;
    Ok(())
}

/// The pictures of [`examples_panel`], row by row, with their colour scales.
fn example_rows(
    data_spec: &str,
    nets: &[(String, PathBuf)],
    baseline: Baseline,
    rows: usize,
    device: Device,
    precision: Precision,
) -> Result<Vec<ExampleRow>> {
    let (ds, _, _) = depthfuse_core::open::open_with_format(data_spec, Split::Val)?;
    let pipeline = Pipeline::new(Arc::clone(&ds), None, Sparsifier::Dataset, 0, 1)?;
    let nets: Vec<(&str, Completer)> = nets
        .iter()
        .map(|(n, r)| {
            Ok((
                n.as_str(),
                Completer::open(r, device)?.with_precision(precision),
            ))
        })
        .collect::<Result<_>>()?;
    let step = (ds.len() / rows.max(1)).max(1);
    let grid = (0..rows.min(ds.len()))
        .map(|k| example_row(&pipeline, k * step, &nets, baseline))
        .collect::<Result<Vec<_>>>()?;
    if grid.is_empty() {
        return Err(depthfuse::error::Error::Invalid(format!(
            "{data_spec}: the val split is empty"
        )));
    }
    Ok(grid)
}

/// The pictures of val frame `frame`: every depth picture of the row on the ground truth's
/// robust range, so colours compare across methods; the error map on a fifth of that range.
fn example_row(
    pipeline: &Pipeline,
    frame: usize,
    nets: &[(&str, Completer)],
    baseline: Baseline,
) -> Result<ExampleRow> {
    let p = pipeline.prepare(0, frame)?;
    let (w, h) = (p.sample.rgb.width(), p.sample.rgb.height());
    let gt = &p.sample.depth;
    let (lo, hi) = depth_range(&[gt]);
    let cmap = Colormap::Turbo;
    let depth_scale = ColourScale::depth(cmap, lo, hi);
    let picture = |rgb8: Vec<u8>, label: &str, scale: &ColourScale| ExamplePicture {
        tile: Tile {
            width: w,
            height: h,
            rgb8,
            label: label.to_string(),
        },
        scale: Some(scale.clone()),
    };
    let depth = |d: &depthfuse_core::DepthMap, label: &str| {
        picture(colorize(d, lo, hi, cmap), label, &depth_scale)
    };
    let classical = Predictor::Classical(baseline)
        .predict(&p.sample.rgb, &p.sparse)?
        .depth;
    let overlay = overlay_points(&p.sample.rgb, &p.sparse, lo, hi, cmap)?;
    let mut pictures = vec![
        picture(overlay, "RGB + LIDAR", &depth_scale),
        depth(gt, "ground truth"),
        depth(&classical, baseline.name()),
    ];
    let mut inductive = None;
    for (name, c) in nets {
        let pred = c.predict(&p.sample.rgb, &p.sparse)?.depth;
        pictures.push(depth(&pred, name));
        if *name == "inductive" {
            inductive = Some(pred);
        }
    }
    if let Some(pred) = &inductive {
        let max_err = (hi - lo) * 0.2;
        let error = error_map(pred, gt, max_err)?;
        pictures.push(picture(
            error,
            "|error| inductive",
            &ColourScale::error(max_err),
        ));
    }
    Ok(ExampleRow { frame, pictures })
}

/// Writes every picture of `rows` to `out/dir/`, enlarged by nearest neighbour to at least
/// [`GALLERY_MIN_WIDTH`] so that the linked file is as big as the report shows it, and returns
/// the report's gallery rows (paths relative to `out`).
fn write_gallery(out: &Path, dir: &str, rows: &[ExampleRow]) -> Result<Vec<GalleryRow>> {
    let mut gallery = Vec::new();
    for row in rows {
        let mut items = Vec::new();
        for pic in &row.pictures {
            let big = pic.tile.upscaled_to(GALLERY_MIN_WIDTH);
            let path = format!("{dir}/frame{:03}_{}.png", row.frame, slug(&pic.tile.label));
            write_png_rgb8(&out.join(&path), big.width, big.height, &big.rgb8)?;
            items.push(GalleryItem {
                path,
                label: pic.tile.label.clone(),
                width: big.width,
                height: big.height,
                scale: pic.scale.clone(),
            });
        }
        gallery.push(GalleryRow {
            title: format!("val frame {}", row.frame),
            items,
        });
    }
    Ok(gallery)
}

/// `label` as a file-name part: lower-case letters and digits, runs of anything else as one `_`.
fn slug(label: &str) -> String {
    let lower = label.to_lowercase();
    let words: Vec<&str> = lower
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect();
    words.join("_")
}

/// The report's gallery of `rows` (written by [`write_gallery`]), with how to read it.
fn gallery_section(heading: &str, all_in_one: &str, rows: Vec<GalleryRow>) -> Section {
    Section::Gallery {
        heading: heading.into(),
        caption: format!(
            "Each picture links to its file; every row is also in one picture, {all_in_one}. Depth pictures of a row share \
             one colour scale (the ground truth's 1st to 99th percentile; values outside it take the end colours), so colours \
             compare across methods; the LIDAR points over the camera image use it too. The error map's scale runs from 0 to \
             a fifth of that range. Black: no ground truth."
        ),
        rows,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs_are_file_name_safe() {
        assert_eq!(slug("RGB + LIDAR"), "rgb_lidar");
        assert_eq!(slug("|error| inductive"), "error_inductive");
        assert_eq!(slug("early-ma"), "early_ma");
    }
}
