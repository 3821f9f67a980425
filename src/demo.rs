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
use depthfuse_core::image::write_atomic;
use depthfuse_core::lidar::LidarSpec;
use depthfuse_core::metrics::{Metrics, TABLE_METRICS, metric_label};
use depthfuse_core::report::{Report, Section};
use depthfuse_core::synth::{SceneKind, SynthConfig};
use depthfuse_core::viz::{
    Colormap, Tile, colorize, depth_range, error_map, overlay_points, write_panel,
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
    depthfuse::eval::plot_density(
        &out.join("density.png"),
        "RMSE against LIDAR density (angular resolution)",
        "LIDAR points per image",
        &series,
    )?;
    examples_panel(
        &out.join("examples.png"),
        &data_spec,
        &runs,
        Baseline::IpBasic,
        plan.picture_rows,
        device,
        precision,
    )?;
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
    let report = Report {
        title: "depthfuse demo: planar LIDAR + camera depth completion".into(),
        intro: match &shipped {
            Some(dir) => format!(
                "{} synthetic indoor scenes at {}x{} (seed {DEMO_SEED}, which no shipped model was trained on), sparse input from a simulated planar LIDAR \
                 mounted 10 cm below the camera. The network is the shipped model {} (the small inductive preset; its recipe is in that folder); \
                 classical baselines need no training. Total time {:.0} s. Reproduce with `depthfuse demo --out {}`.",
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
                 Reproduce with `depthfuse demo --train --out {}`.",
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
            Section::Text { heading: "Reading the numbers".into(), body: reading(&summary) },
            Section::MetricsTable { heading: "Metrics at the planar LIDAR (metres)".into(), rows: summary.iter().map(|(k, v)| (k.clone(), *v)).collect() },
            Section::MetricsTable { heading: "Metrics at 200 uniform points (metres)".into(), rows: summary_uniform.iter().map(|(k, v)| (k.clone(), *v)).collect() },
            Section::Image { heading: "Examples".into(), path: "examples.png".into(), caption: "RGB with LIDAR points | ground truth | IP-Basic | the networks | |error| of inductive".into() },
            Section::Image { heading: "Density sweep".into(), path: "density.png".into(), caption: "RMSE against the number of LIDAR points (angular resolution 4, 2, 1, 0.5 deg)".into() },
            Section::Table { heading: "Density sweep".into(), header: ["model", "sparsifier", "points"].map(String::from).into_iter().chain(TABLE_METRICS.map(metric_label)).collect(), rows: sweep_rows },
        ],
    };
    let mut report = report;
    // A model's uncertainty at the planar LIDAR and at 200 points: its scores beside the
    // distance heuristic's, and the two plots of each.
    for (name, rs) in &all_results {
        report.sections.extend(uncertainty_sections(name, rs));
    }
    if let Some((frames, planar, uniform)) = outdoor {
        report.sections.extend([
            Section::Text { heading: "Streets".into(), body: format!("{frames} synthetic street scenes at {OUTDOOR_HEIGHT}x{OUTDOOR_WIDTH} (seed {DEMO_SEED}, new to every shipped model) with the shipped outdoor model: {}", reading(&planar)) },
            Section::MetricsTable { heading: "Streets: metrics at the planar LIDAR (metres)".into(), rows: planar.iter().map(|(k, v)| (k.clone(), *v)).collect() },
            Section::MetricsTable { heading: "Streets: metrics at 200 uniform points (metres)".into(), rows: uniform.iter().map(|(k, v)| (k.clone(), *v)).collect() },
            Section::Image { heading: "Streets: examples".into(), path: "examples_outdoor.png".into(), caption: "RGB with LIDAR points | ground truth | IP-Basic | the outdoor model | |error|".into() },
        ]);
    }
    let path = out.join("report.html");
    report.write(&path)?;
    Ok(path)
}

/// The street frames' size: the outdoor reproduction's (KITTI-like aspect).
const OUTDOOR_HEIGHT: usize = 80;
const OUTDOOR_WIDTH: usize = 256;

/// The demo's street part: fresh outdoor frames, the shipped outdoor model `model` and the
/// classical baselines at the planar LIDAR and at 200 uniform points. Writes `data_outdoor/`,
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

/// `eval_outdoor/`, `summary_outdoor.json` and `examples_outdoor.png`; returns the frame count
/// and the two summaries.
#[allow(clippy::type_complexity)]
fn outdoor_part(
    out: &Path,
    plan: &Plan,
    model: &Path,
    device: Device,
    precision: Precision,
) -> Result<(usize, BTreeMap<String, Metrics>, BTreeMap<String, Metrics>)> {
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
    examples_panel(
        &out.join("examples_outdoor.png"),
        &data_spec,
        &[("inductive".to_string(), model.to_path_buf())],
        Baseline::IpBasic,
        plan.picture_rows,
        device,
        precision,
    )?;
    write_atomic(
        &out.join("summary_outdoor.json"),
        &serde_json::to_vec_pretty(&serde_json::json!({"planar": planar, "uniform:200": uniform}))
            .expect("json"),
    )?;
    Ok((manifest.val, planar, uniform))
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
    let mut grid = Vec::new();
    for k in 0..rows.min(ds.len()) {
        let p = pipeline.prepare(0, k * step)?;
        let (w, h) = (p.sample.rgb.width(), p.sample.rgb.height());
        let gt = &p.sample.depth;
        let (lo, hi) = depth_range(&[gt]);
        let tile = |rgb8: Vec<u8>, label: &str| Tile {
            width: w,
            height: h,
            rgb8,
            label: label.to_string(),
        };
        let classical = Predictor::Classical(baseline)
            .predict(&p.sample.rgb, &p.sparse)?
            .depth;
        let mut row = vec![
            tile(
                overlay_points(&p.sample.rgb, &p.sparse, lo, hi, Colormap::Turbo)?,
                "RGB + LIDAR",
            ),
            tile(colorize(gt, lo, hi, Colormap::Turbo), "ground truth"),
            tile(
                colorize(&classical, lo, hi, Colormap::Turbo),
                baseline.name(),
            ),
        ];
        let mut inductive = None;
        for (name, c) in &nets {
            let pred = c.predict(&p.sample.rgb, &p.sparse)?.depth;
            row.push(tile(colorize(&pred, lo, hi, Colormap::Turbo), name));
            if *name == "inductive" {
                inductive = Some(pred);
            }
        }
        if let Some(pred) = &inductive {
            row.push(tile(
                error_map(pred, gt, (hi - lo) * 0.2)?,
                "|error| inductive",
            ));
        }
        grid.push(row);
    }
    if grid.is_empty() {
        return Err(depthfuse::error::Error::Invalid(format!(
            "{data_spec}: the val split is empty"
        )));
    }
    write_panel(path, &grid, 4)?;
    Ok(())
}
