//! The learning curves of a run trained with `keep_epochs = true`: validation RMSE on its own
//! (synthetic) val split, from `RUN/log.jsonl`, and on a folder of real frames, each epoch's
//! snapshot (`RUN/epochs/NNN`) evaluated at the frames' native size (--scale auto) at the
//! dataset's planar LIDAR and at 200 uniform points, beside nearest fill and IP-Basic.
//!
//!     cargo run --release --example learning_curve -- RUN REAL_DIR OUT_DIR
//!
//! Writes OUT_DIR/learning_curve.csv and OUT_DIR/learning_curve.png.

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
    let [run, real, out] = &args[..] else {
        return Err("usage: learning_curve RUN REAL_DIR OUT_DIR".into());
    };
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
    // Steps and synthetic val RMSE per epoch, from the log.
    let mut val = Vec::new();
    let mut step = 0.0;
    for line in std::fs::read_to_string(run.join("log.jsonl"))?.lines() {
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
    let mut csv =
        String::from("epoch,step,synthetic_val_rmse,real_planar_rmse,real_uniform200_rmse\n");
    let (mut synth, mut planar, mut uniform) = (Vec::new(), Vec::new(), Vec::new());
    for (epoch, step, v) in &val {
        let snapshot = run.join("epochs").join(format!("{epoch:03}"));
        if !snapshot.join("model.safetensors").is_file() {
            continue;
        }
        let r = score(&PredictorSource::Checkpoint(snapshot))?;
        eprintln!(
            "epoch {epoch} (step {step}): synthetic val {v:.4}, real planar {:.4}, real uniform:200 {:.4}",
            r[0], r[1]
        );
        csv.push_str(&format!("{epoch},{step},{v},{},{}\n", r[0], r[1]));
        synth.push((*step, *v));
        planar.push((*step, r[0]));
        uniform.push((*step, r[1]));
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
        csv.push_str(&format!("{},,,{},{}\n", b.name(), r[0], r[1]));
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

/// A scratch folder for the evaluations' files, inside `out`.
fn tempfile_dir(out: &Path) -> std::io::Result<PathBuf> {
    let d = out.join(format!(".curve-{}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}
