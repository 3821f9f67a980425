//! The trained models shipped in the repository: `models/NAME/` holds `model.safetensors`
//! (fp16), `config.json` and the recipe that made it (`train.json`, `summary.json`,
//! `RECIPE.md`). `--checkpoint NAME` (train, eval, complete) accepts these names wherever it
//! accepts a folder, and `complete` without `--checkpoint` picks the one that suits its input.
//!
//! The folder is found at run time, first match wins: `$DEPTHFUSE_MODELS`, `models/` beside the
//! repository that holds the binary (`target/release/depthfuse` -> `models/`), then the
//! `models/` of the source tree the binary was built from.

use crate::error::{Error, Result};
use crate::model::ModelConfig;
use crate::model::checkpoint::{CONFIG_FILE, Network, WEIGHTS_FILE};
use depthfuse_core::DepthMap;
use depthfuse_core::image::write_atomic;
use std::path::{Path, PathBuf};
use tch::{Device, Kind, Tensor};

/// The shipped models' names, in [`SHIPPED`]'s order, as one literal: clap's help texts are
/// fixed at compile time, so the commands that take `--checkpoint` spell the list with this
/// macro, and a test holds it to [`SHIPPED`].
#[macro_export]
macro_rules! shipped_names {
    () => {
        "indoor, outdoor, indoor-resnet, indoor-40k"
    };
}
/// The shipped models: name and what they were trained for.
pub const SHIPPED: [(&str, &str); 4] = [
    (
        "indoor",
        "rooms (NYU-like camera, 0.5-10 m), planar LIDAR or sparse points; ImageNet EfficientNet-Lite0 encoder",
    ),
    (
        "outdoor",
        "streets (KITTI-like camera, up to 80 m), planar LIDAR or sparse points",
    ),
    (
        "indoor-resnet",
        "rooms as `indoor`, with a ResNet-18 encoder trained from scratch (the paper's): 1.5x the FLOPs",
    ),
    (
        "indoor-40k",
        "rooms as `indoor`, trained 40,000 steps with varied light: better at the planar LIDAR line",
    ),
];

/// Above this median observed depth (metres) an input is taken for a street, below for a room.
pub const OUTDOOR_MEDIAN_DEPTH: f32 = 12.0;

/// The folders searched for shipped models, in order.
pub fn search_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(d) = std::env::var_os("DEPTHFUSE_MODELS") {
        dirs.push(PathBuf::from(d));
    }
    if let Ok(exe) = std::env::current_exe()
        && let Some(repo) = exe.parent().and_then(Path::parent).and_then(Path::parent)
    {
        dirs.push(repo.join("models"));
    }
    dirs.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("models"));
    dirs
}

/// The folder of shipped model `name`, if it is a shipped name and present.
pub fn find(name: &str) -> Option<PathBuf> {
    if !SHIPPED.iter().any(|(n, _)| *n == name) {
        return None;
    }
    search_dirs()
        .into_iter()
        .map(|d| d.join(name))
        .find(|d| d.join(WEIGHTS_FILE).is_file())
}

/// The shipped model that suits a sparse input: `outdoor` when its median observed depth is
/// above [`OUTDOOR_MEDIAN_DEPTH`], else `indoor`.
///
/// # Errors
/// [`Error::Invalid`] when the input has no observed depth.
pub fn name_for_input(sparse: &DepthMap) -> Result<&'static str> {
    let mut d: Vec<f32> = sparse
        .data()
        .iter()
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    if d.is_empty() {
        return Err(Error::Invalid("sparse input has no observed depth".into()));
    }
    let mid = d.len() / 2;
    let median = *d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
    Ok(if median > OUTDOOR_MEDIAN_DEPTH {
        "outdoor"
    } else {
        "indoor"
    })
}

/// The folder of shipped model `name`, or an error that lists the names and where they were
/// looked for.
///
/// # Errors
/// [`Error::Model`] when `name` is not shipped or its folder is missing.
pub fn require(name: &str) -> Result<PathBuf> {
    find(name).ok_or_else(|| {
        let names: Vec<&str> = SHIPPED.iter().map(|(n, _)| *n).collect();
        let dirs: Vec<String> = search_dirs()
            .iter()
            .map(|d| d.display().to_string())
            .collect();
        Error::Model(format!(
            "no shipped model `{name}` (shipped names: {}; looked in {})",
            names.join(", "),
            dirs.join(", ")
        ))
    })
}

/// Writes the checkpoint in `from` to `to` as a shipped model: weights in fp16 (half the size;
/// they load back into fp32 networks), `config.json`, and the run's `train.json` and
/// `summary.json` when the checkpoint sits in a run folder. Returns the weights' size in bytes.
///
/// # Errors
/// An unreadable checkpoint or a failed write.
pub fn export_half(from: &Path, to: &Path) -> Result<u64> {
    let c = Network::load(from, Device::Cpu)?;
    let bytes = write_half(c.vs.variables(), to)?;
    let config = std::fs::read(from.join(CONFIG_FILE))
        .map_err(|e| depthfuse_core::Error::io(from.join(CONFIG_FILE), e))?;
    write_atomic(&to.join(CONFIG_FILE), &config)?;
    if let Some(run) = from.parent() {
        for f in ["train.json", "summary.json"] {
            if let Ok(bytes) = std::fs::read(run.join(f)) {
                write_atomic(&to.join(f), &bytes)?;
            }
        }
    }
    Ok(bytes)
}

/// The file beside an averaged model that says what it averages.
pub const AVERAGE_FILE: &str = "average.json";

/// Writes the weighted mean of several checkpoints of one network to `to` as a shipped model
/// (fp16): a weight-space ensemble, as a model and its fine-tuned successor (WiSE-FT, Wortsman
/// et al. 2022, which keeps more of the first's robustness to new domains) or the epochs of one
/// run (SWA). `weights` (one per checkpoint, positive) are normalised to sum 1; empty means
/// equal. Every variable is averaged, BatchNorm's running statistics too (as model soups do;
/// sound for networks of one lineage, whose statistics are close). The config is the first's
/// without its uncertainty calibration, which does not hold for the new network (refit it:
/// `depthfuse calibrate`); `average.json` lists the sources and weights. Every source is read
/// before anything is written, so `to` may be one of them. Returns the weights' size in bytes.
///
/// # Errors
/// No checkpoint, a weight count that does not match, a weight that is not positive and finite,
/// an unreadable checkpoint, networks of different configs, or a failed write.
pub fn export_average(from: &[PathBuf], weights: &[f64], to: &Path) -> Result<u64> {
    if from.is_empty() {
        return Err(Error::Invalid("nothing to average: no checkpoint".into()));
    }
    let weights = if weights.is_empty() {
        vec![1.0; from.len()]
    } else {
        weights.to_vec()
    };
    if weights.len() != from.len() {
        return Err(Error::Invalid(format!(
            "{} weights for {} checkpoints",
            weights.len(),
            from.len()
        )));
    }
    if let Some(w) = weights.iter().find(|w| !(w.is_finite() && **w > 0.0)) {
        return Err(Error::Invalid(format!(
            "weight {w}: weights must be positive and finite"
        )));
    }
    let total: f64 = weights.iter().sum();
    let uncalibrated = |c: &ModelConfig| ModelConfig {
        calibration: None,
        ..c.clone()
    };
    let first = Network::load(&from[0], Device::Cpu)?;
    let config = uncalibrated(&first.model.config);
    let mut sum: Vec<(String, Tensor)> = first
        .vs
        .variables()
        .into_iter()
        .map(|(k, v)| (k, v.to_kind(Kind::Double) * (weights[0] / total)))
        .collect();
    for (dir, w) in from.iter().zip(&weights).skip(1) {
        let c = Network::load(dir, Device::Cpu)?;
        if uncalibrated(&c.model.config) != config {
            return Err(Error::Model(format!(
                "{}: another network than {} (configs differ): only checkpoints of one network average",
                dir.display(),
                from[0].display()
            )));
        }
        let vars = c.vs.variables();
        for (name, acc) in &mut sum {
            *acc += vars[name.as_str()].to_kind(Kind::Double) * (w / total);
        }
    }
    let bytes = write_half(sum.into_iter().collect(), to)?;
    let json = serde_json::to_vec_pretty(&config).expect("config serialises");
    write_atomic(&to.join(CONFIG_FILE), &json)?;
    let sources: Vec<serde_json::Value> = from
        .iter()
        .zip(&weights)
        .map(|(d, w)| serde_json::json!({"checkpoint": d.display().to_string(), "weight": w / total}))
        .collect();
    let note = serde_json::json!({
        "average": "weighted mean of every variable of the networks (BatchNorm statistics too), fp16",
        "sources": sources,
    });
    write_atomic(
        &to.join(AVERAGE_FILE),
        &serde_json::to_vec_pretty(&note).expect("json serialises"),
    )?;
    Ok(bytes)
}

/// Writes `vars` as fp16 `to/model.safetensors` (temp file + rename), creating `to`. Returns
/// the file's size in bytes.
fn write_half(vars: std::collections::HashMap<String, Tensor>, to: &Path) -> Result<u64> {
    std::fs::create_dir_all(to).map_err(|e| depthfuse_core::Error::io(to, e))?;
    let mut named: Vec<(String, Tensor)> = vars
        .into_iter()
        .map(|(k, v)| (k, v.to_kind(Kind::Half)))
        .collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    // The temp name keeps the .safetensors suffix; rename makes the write atomic.
    let tmp = to.join(format!(".tmp-{}-{WEIGHTS_FILE}", std::process::id()));
    Tensor::write_safetensors(&named, &tmp)?;
    let weights = to.join(WEIGHTS_FILE);
    std::fs::rename(&tmp, &weights).map_err(|e| depthfuse_core::Error::io(&weights, e))?;
    Ok(std::fs::metadata(&weights)
        .map_err(|e| depthfuse_core::Error::io(&weights, e))?
        .len())
}

/// The checkpoint folder inside a run: `RUN/best`, `RUN/last`, `RUN/fusion/best` (staged), or
/// `RUN` itself when it holds `model.safetensors`.
pub fn resolve_checkpoint(path: &Path) -> Result<PathBuf> {
    let candidates = [
        path.join("best"),
        path.join("last"),
        path.join("fusion").join("best"),
        path.to_path_buf(),
    ];
    if let Some(dir) = candidates
        .into_iter()
        .find(|d| d.join(WEIGHTS_FILE).is_file())
    {
        return Ok(dir);
    }
    // A shipped model's name (`indoor`, `outdoor`), unless a checkpoint folder of that name is
    // here (a data folder called `indoor` does not hide the model).
    if let Some(name) = path.to_str()
        && SHIPPED.iter().any(|(n, _)| *n == name)
    {
        return require(name);
    }
    Err(Error::Model(format!(
        "{}: no checkpoint (expected best/, last/ or model.safetensors)",
        path.display()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::infer::Completer;
    use crate::model::{ModelConfig, Preset, Variant};

    #[test]
    fn input_depth_picks_the_model() {
        let mut d = DepthMap::zeros(8, 2);
        for (i, v) in [2.0, 3.0, 30.0].into_iter().enumerate() {
            d.set(i, 0, v);
        }
        assert_eq!(name_for_input(&d).unwrap(), "indoor");
        for (i, v) in [20.0, 25.0, 3.0].into_iter().enumerate() {
            d.set(i, 1, v);
        }
        // 2, 3, 3, 20, 25, 30: median (upper) 20 m.
        assert_eq!(name_for_input(&d).unwrap(), "outdoor");
        assert!(name_for_input(&DepthMap::zeros(3, 3)).is_err());
    }

    #[test]
    fn the_help_texts_list_exactly_the_shipped_models() {
        let names: Vec<&str> = SHIPPED.iter().map(|(name, _)| *name).collect();
        assert_eq!(shipped_names!(), names.join(", "));
    }

    #[test]
    fn unknown_names_are_errors_that_list_the_shipped_ones() {
        assert!(find("nyu-resnet152").is_none());
        let e = require("nyu-resnet152").unwrap_err().to_string();
        assert!(
            e.contains("indoor, outdoor") && e.contains("nyu-resnet152"),
            "{e}"
        );
    }

    #[test]
    fn every_shipped_model_completes_a_frame_with_a_calibrated_std() {
        use depthfuse_core::synth::{SceneKind, SynthConfig, try_render};
        for (name, _) in SHIPPED {
            let c = Completer::open(name, Device::Cpu).unwrap();
            assert!(
                c.network().model.config.calibration.is_some(),
                "{name}: no calibration"
            );
            let kind = if name == "outdoor" {
                SceneKind::Outdoor
            } else {
                SceneKind::Indoor
            };
            let s = try_render(&SynthConfig::new(kind, 96, 64, 3), 0).unwrap();
            let out = c.predict(&s.rgb, s.sparse.as_ref().unwrap()).unwrap();
            let std = out.std.expect("a shipped model has an uncertainty head");
            assert!(
                out.depth.data().iter().all(|d| d.is_finite() && *d > 0.0),
                "{name}"
            );
            assert!(
                std.data().iter().all(|v| v.is_finite() && *v > 0.0),
                "{name}"
            );
        }
    }

    #[test]
    fn bf16_inference_of_the_shipped_model_scores_within_one_percent_of_fp32() {
        use crate::precision::Precision;
        use depthfuse_core::metrics::Metrics;
        use depthfuse_core::synth::{SceneKind, SynthConfig, try_render};
        let dir = require("indoor").unwrap();
        let fp32 = Completer::builder(&dir).build().unwrap();
        let bf16 = Completer::builder(&dir)
            .precision(Precision::Bf16)
            .build()
            .unwrap();
        // Fresh rooms (the model never saw seed 99) with their planar LIDAR.
        let cfg = SynthConfig::new(SceneKind::Indoor, 128, 96, 99);
        let (mut a, mut b) = (0.0, 0.0);
        for i in 0..6 {
            let s = try_render(&cfg, i).unwrap();
            let sparse = s.sparse.as_ref().unwrap();
            let rmse = |c: &Completer| {
                let pred = c.predict(&s.rgb, sparse).unwrap().depth;
                Metrics::compute(&pred, &s.depth).unwrap().unwrap().rmse
            };
            a += rmse(&fp32);
            b += rmse(&bf16);
        }
        assert!(a > 0.0 && ((b - a) / a).abs() < 0.01, "fp32 {a} bf16 {b}");
    }

    #[test]
    fn a_batch_completes_as_its_frames_do_one_by_one_and_refuses_mixed_sizes() {
        use depthfuse_core::synth::{SceneKind, SynthConfig, try_render};
        let c = Completer::open("indoor", Device::Cpu).unwrap();
        let cfg = SynthConfig::new(SceneKind::Indoor, 64, 48, 5);
        let frames: Vec<_> = (0..3).map(|i| try_render(&cfg, i).unwrap()).collect();
        let pairs: Vec<_> = frames
            .iter()
            .map(|f| (&f.rgb, f.sparse.as_ref().unwrap()))
            .collect();
        let batch = c.predict_batch(&pairs).unwrap();
        assert_eq!(batch.len(), 3);
        for ((rgb, sparse), b) in pairs.iter().zip(&batch) {
            let one = c.predict(rgb, sparse).unwrap().depth;
            let diff = one
                .data()
                .iter()
                .zip(b.depth.data())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(diff < 1e-3, "{diff}");
        }
        assert!(c.predict_batch(&[]).unwrap().is_empty());
        let other = try_render(&SynthConfig::new(SceneKind::Indoor, 32, 24, 5), 0).unwrap();
        let e = c
            .predict_batch(&[pairs[0], (&other.rgb, other.sparse.as_ref().unwrap())])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("one size") && e.contains("64x48") && e.contains("32x24"),
            "{e}"
        );
    }

    #[test]
    fn at_a_camera_five_times_the_training_size_the_training_scale_beats_native() {
        use crate::infer::FrameRef;
        use crate::infer::scale::ScaleRule;
        use depthfuse_core::metrics::Metrics;
        use depthfuse_core::synth::{SceneKind, SynthConfig, try_render};
        let auto = Completer::open("indoor", Device::Cpu).unwrap();
        let native = Completer::open("indoor", Device::Cpu)
            .unwrap()
            .with_scale(ScaleRule::Native);
        // Fresh rooms at NYU's own 640x480, with the planar LIDAR.
        let cfg = SynthConfig::new(SceneKind::Indoor, 640, 480, 99);
        let (mut a, mut n) = (0.0, 0.0);
        for i in 0..3 {
            let s = try_render(&cfg, i).unwrap();
            let sparse = s.sparse.as_ref().unwrap();
            let frame = FrameRef {
                rgb: &s.rgb,
                sparse,
                intrinsics: Some(&s.intrinsics),
            };
            let pa = auto.complete(&[frame]).unwrap().remove(0).depth;
            let pn = native.complete(&[frame]).unwrap().remove(0).depth;
            assert_eq!((pa.width(), pa.height()), (640, 480));
            for (p, m) in pa.data().iter().zip(sparse.data()) {
                assert!(*m == 0.0 || p == m, "measured depth kept");
                assert!(*p > 0.0);
            }
            a += Metrics::compute(&pa, &s.depth).unwrap().unwrap().rmse;
            n += Metrics::compute(&pn, &s.depth).unwrap().unwrap().rmse;
        }
        assert!(a < 0.9 * n, "training scale {a} vs native {n}");
        // At the training size itself the rule changes nothing.
        let s = try_render(&SynthConfig::new(SceneKind::Indoor, 128, 96, 99), 0).unwrap();
        let sparse = s.sparse.as_ref().unwrap();
        assert_eq!(
            auto.predict(&s.rgb, sparse).unwrap().depth,
            native.predict(&s.rgb, sparse).unwrap().depth
        );
    }

    #[test]
    fn an_average_is_the_weighted_mean_of_every_variable_and_refuses_other_networks() {
        let cfg = ModelConfig::preset(Preset::Tiny, Variant::Inductive);
        let dir = tempfile::tempdir().unwrap();
        let mut nets = Vec::new();
        for (seed, name) in [(1, "a"), (2, "b")] {
            tch::manual_seed(seed);
            let c = Network::new(&cfg, Device::Cpu).unwrap();
            c.save(&dir.path().join(name)).unwrap();
            nets.push(c);
        }
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        let out = dir.path().join("mean");
        // Weights 1 and 3 are 0.25 and 0.75.
        export_average(&[a.clone(), b.clone()], &[1.0, 3.0], &out).unwrap();
        let mean = Network::load(&out, Device::Cpu).unwrap();
        let (va, vb) = (nets[0].vs.variables(), nets[1].vs.variables());
        let mut differ = 0;
        for (k, v) in mean.vs.variables() {
            let want = &va[&k] * 0.25 + &vb[&k] * 0.75;
            let err = (&v - &want).abs().max().double_value(&[]);
            let scale = want.abs().max().double_value(&[]).max(1e-3);
            assert!(err <= 1e-3 * scale, "{k}: {err} of {scale}");
            if (&va[&k] - &vb[&k]).abs().max().double_value(&[]) > 1e-3 * scale {
                differ += 1;
            }
        }
        assert!(
            differ > 10,
            "the two networks must differ for the test to mean anything"
        );
        let note: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join(AVERAGE_FILE)).unwrap()).unwrap();
        assert_eq!(note["sources"][1]["weight"], 0.75);
        assert_eq!(mean.model.config, cfg);
        // Into one of its own sources (equal weights): every source is read first.
        export_average(&[a.clone(), b.clone()], &[], &a).unwrap();
        for (k, v) in Network::load(&a, Device::Cpu).unwrap().vs.variables() {
            let want = (&va[&k] + &vb[&k]) * 0.5;
            let err = (&v - &want).abs().max().double_value(&[]);
            assert!(
                err <= 1e-3 * want.abs().max().double_value(&[]).max(1e-3),
                "{k}"
            );
        }

        let check = |r: Result<u64>, want: &str| {
            let e = r.unwrap_err().to_string();
            assert!(e.contains(want), "{e}");
        };
        let other_dir = dir.path().join("other");
        let mut other = cfg.clone();
        other.uncertainty = true;
        Network::new(&other, Device::Cpu)
            .unwrap()
            .save(&other_dir)
            .unwrap();
        check(
            export_average(&[a.clone(), other_dir], &[], &out),
            "configs differ",
        );
        check(
            export_average(&[a.clone(), b.clone()], &[1.0], &out),
            "1 weights for 2",
        );
        check(export_average(&[a, b], &[1.0, 0.0], &out), "positive");
        check(export_average(&[], &[], &out), "no checkpoint");
    }

    #[test]
    fn half_export_round_trips_within_fp16_precision() {
        tch::manual_seed(3);
        let cfg = ModelConfig::preset(Preset::Tiny, Variant::Inductive);
        let c = Network::new(&cfg, Device::Cpu).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let (full, half) = (dir.path().join("full"), dir.path().join("half"));
        c.save(&full).unwrap();
        let bytes = export_half(&full, &half).unwrap();
        let full_bytes = std::fs::metadata(full.join(WEIGHTS_FILE)).unwrap().len();
        assert!(bytes * 10 < full_bytes * 6, "{bytes} vs {full_bytes}");
        let back = Network::load(&half, Device::Cpu).unwrap();
        let a = c.vs.variables();
        for (k, v) in back.vs.variables() {
            assert_eq!(v.kind(), Kind::Float, "{k} loads into fp32");
            let want = &a[&k];
            let err = (&v - want).abs().max().double_value(&[]);
            let scale = want.abs().max().double_value(&[]).max(1e-3);
            assert!(err <= 1e-3 * scale, "{k}: {err} of {scale}");
        }
    }
}
