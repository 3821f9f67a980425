//! The learning curves of a run trained with `keep_epochs = true`: validation RMSE on its own
//! (synthetic) val split, from `RUN/log.jsonl`, and on a folder of real frames, each epoch's
//! snapshot (`RUN/epochs/NNN`) evaluated at the frames' native size (--scale auto) at the
//! dataset's planar LIDAR and at 200 uniform points, beside nearest fill and IP-Basic.
//!
//!     cargo run --release --example learning_curve -- RUN[,RUN2...] REAL_DIR OUT_DIR [EARLIER_CSV]
//!
//! A model trained on across runs (`train --init` of the previous run's last checkpoint) gives
//! its runs in order, comma-separated; their steps add up. EARLIER_CSV, a curve this example
//! wrote before (e.g. the shipped model's, whose run folder is gone), goes first. Each run scores
//! on its own synthetic val split (its data seed), so that column jumps where a run begins; the
//! real frames are the same throughout. Writes OUT_DIR/learning_curve.csv and .png.

use depthfuse::core::baselines::Baseline;
use depthfuse::core::data::Sparsifier;
use depthfuse::core::image::write_atomic;
use depthfuse::core::viz::plot_lines;
use depthfuse::eval::{EvalJob, PredictorSource};
use depthfuse::precision::Precision;
use depthfuse::tch::Device;
use std::path::{Path, PathBuf};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    let (runs, real, out, earlier) = match &args[..] {
        [runs, real, out] => (runs, real, out, None),
        [runs, real, out, earlier] => (runs, real, out, Some(earlier)),
        _ => {
            return Err(
                "usage: learning_curve RUN[,RUN2...] REAL_DIR OUT_DIR [EARLIER_CSV]".into(),
            );
        }
    };
    let runs: Vec<PathBuf> = runs
        .to_string_lossy()
        .split(',')
        .map(PathBuf::from)
        .collect();
    std::fs::create_dir_all(out)?;
    let scratch = tempfile_dir(out)?;
    let device = Device::Cpu;
    let precision = Precision::auto(device);
    let inputs = [Sparsifier::Dataset, Sparsifier::Uniform(200)];
    let real_spec = real.to_string_lossy().into_owned();
    let score = |source: &PredictorSource| -> Result<Vec<f64>, Box<dyn std::error::Error>> {
        let job = EvalJob {
            progress: false,
            ..EvalJob::new(source.clone(), &real_spec, &inputs).on(device, precision)
        };
        let r = job.run(&scratch)?;
        Ok(r.iter().map(|e| e.metrics.rmse).collect())
    };
    let mut csv =
        String::from("run,epoch,step,synthetic_val_rmse,real_planar_rmse,real_uniform200_rmse\n");
    let (mut synth, mut planar, mut uniform) = (Vec::new(), Vec::new(), Vec::new());
    let mut offset = 0.0;
    if let Some(earlier) = earlier {
        for row in read_curve(earlier)? {
            csv.push_str(&format!(
                "{},{},{},{},{},{}\n",
                row.run, row.epoch, row.step, row.synth, row.planar, row.uniform
            ));
            synth.push((row.step, row.synth));
            planar.push((row.step, row.planar));
            uniform.push((row.step, row.uniform));
            offset = row.step;
        }
    }
    for run in &runs {
        let name = run
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let mut last_step = 0.0;
        for (epoch, step, v) in epoch_vals(run)? {
            last_step = step;
            let snapshot = run.join("epochs").join(format!("{epoch:03}"));
            if !snapshot.join("model.safetensors").is_file() {
                continue;
            }
            let r = score(&PredictorSource::Checkpoint(snapshot))?;
            let step = offset + step;
            eprintln!(
                "{name} epoch {epoch} (step {step}): synthetic val {v:.4}, real planar {:.4}, real uniform:200 {:.4}",
                r[0], r[1]
            );
            csv.push_str(&format!("{name},{epoch},{step},{v},{},{}\n", r[0], r[1]));
            synth.push((step, v));
            planar.push((step, r[0]));
            uniform.push((step, r[1]));
        }
        offset += last_step;
    }
    let last = synth.last().map_or(1.0, |p| p.0);
    let flat = |y: f64| vec![(0.0, y), (last, y)];
    let mut series = vec![
        ("synthetic val (mix)".to_string(), synth),
        ("real, planar line".to_string(), planar),
        ("real, 200 points".to_string(), uniform),
    ];
    for b in [Baseline::Nearest, Baseline::IpBasic] {
        let r = score(&PredictorSource::Classical(b))?;
        csv.push_str(&format!("{},,,,{},{}\n", b.name(), r[0], r[1]));
        series.push((format!("{}, planar", b.name()), flat(r[0])));
        series.push((format!("{}, 200 points", b.name()), flat(r[1])));
    }
    write_atomic(&out.join("learning_curve.csv"), csv.as_bytes())?;
    plot_lines(
        &out.join("learning_curve.png"),
        "validation RMSE over training",
        "step",
        "RMSE (m)",
        &series,
        false,
    )?;
    let _ = std::fs::remove_dir_all(&scratch);
    println!("wrote {}", out.join("learning_curve.png").display());
    Ok(())
}

/// Epoch, step at its end and synthetic val RMSE of each epoch of a run, from its log.
fn epoch_vals(run: &Path) -> Result<Vec<(u64, f64, f64)>, Box<dyn std::error::Error>> {
    let log = run.join("log.jsonl");
    let text = std::fs::read_to_string(&log).map_err(|e| format!("{}: {e}", log.display()))?;
    let (mut val, mut step) = (Vec::new(), 0.0);
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line)?;
        match v["event"].as_str() {
            Some("step") => step = v["step"].as_f64().unwrap_or(step),
            Some("epoch") => val.push((
                v["epoch"].as_u64().unwrap_or(0),
                step,
                v["val"]["rmse"].as_f64().unwrap_or(f64::NAN),
            )),
            _ => {}
        }
    }
    Ok(val)
}

/// One epoch's row of a curve written before.
struct CurveRow {
    run: String,
    epoch: String,
    step: f64,
    synth: f64,
    planar: f64,
    uniform: f64,
}

/// The epoch rows (not the baselines') of a learning_curve.csv, in this example's format or the
/// earlier one without the `run` column (its rows are then named after the csv's folder).
fn read_curve(path: &Path) -> Result<Vec<CurveRow>, Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines();
    let has_run = lines.next().is_some_and(|h| h.starts_with("run,"));
    let folder = path
        .parent()
        .and_then(|p| p.file_name())
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let mut rows = Vec::new();
    for line in lines {
        let mut f: Vec<&str> = line.split(',').collect();
        if !has_run {
            f.insert(0, &folder);
        }
        let [run, epoch, step, synth, planar, uniform] = f[..] else {
            return Err(format!("{}: bad row {line:?}", path.display()).into());
        };
        if step.is_empty() {
            continue; // a baseline's row
        }
        rows.push(CurveRow {
            run: run.to_string(),
            epoch: epoch.to_string(),
            step: step.parse()?,
            synth: synth.parse()?,
            planar: planar.parse()?,
            uniform: uniform.parse()?,
        });
    }
    Ok(rows)
}

/// A scratch folder for the evaluations' files, inside `out`.
fn tempfile_dir(out: &Path) -> std::io::Result<PathBuf> {
    let d = out.join(format!(".curve-{}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}
