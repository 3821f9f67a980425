//! End-to-end tests of the `depthfuse` binary in temporary folders: what a user runs.
//! On failure each prints the command, its folder and its output.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_depthfuse")
}

fn joined(args: &[impl AsRef<str>]) -> String {
    args.iter().map(AsRef::as_ref).collect::<Vec<_>>().join(" ")
}

fn run(dir: &Path, args: &[impl AsRef<str>]) -> Output {
    let out = Command::new(bin())
        .args(args.iter().map(AsRef::as_ref))
        .current_dir(dir)
        .output()
        .expect("binary runs");
    eprintln!(
        "$ (cd {}) depthfuse {}\n--- stdout\n{}--- stderr\n{}",
        dir.display(),
        joined(args),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn ok(dir: &Path, args: &[impl AsRef<str>]) -> String {
    let out = run(dir, args);
    assert!(out.status.success(), "depthfuse {} failed", joined(args));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn fails(dir: &Path, args: &[impl AsRef<str>]) -> String {
    let out = run(dir, args);
    assert!(
        !out.status.success(),
        "depthfuse {} should fail",
        joined(args)
    );
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        !err.contains("panicked"),
        "a panic instead of an error: {err}"
    );
    err
}

/// A small synthetic indoor set shared by the tests (written once).
fn dataset() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("depthfuse-cli-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        ok(
            &dir,
            &[
                "synth", "--kind", "indoor", "--count", "24", "--seed", "5", "--size", "48x64",
                "--out", "data",
            ],
        );
        dir.join("data")
    })
}

/// `train --data DATASET RECIPE... --out OUT EXTRA...` on the shared dataset.
fn train_args(recipe: &[&str], out: &str, extra: &[&str]) -> Vec<String> {
    let data = dataset().to_string_lossy().into_owned();
    ["train", "--data", &data]
        .iter()
        .chain(recipe)
        .chain(&["--out", out])
        .chain(extra)
        .map(|s| s.to_string())
        .collect()
}

/// The tiny network's recipe of most training tests (without its length).
const TINY: [&str; 8] = [
    "--preset",
    "tiny",
    "--batch",
    "4",
    "--optimizer",
    "adam",
    "--lr",
    "0.002",
];

fn tiny_train(dir: &Path, out: &str, extra: &[&str]) -> Output {
    let mut recipe = TINY.to_vec();
    recipe.extend(["--epochs", "2"]);
    run(dir, &train_args(&recipe, out, extra))
}

fn log_steps(run: &Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(run.join("log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["event"] == "step")
        .map(|v| (v["step"].as_u64().unwrap(), v["loss"].as_f64().unwrap()))
        .collect()
}

#[test]
fn synth_writes_the_folder_format_with_a_manifest() {
    let data = dataset();
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("manifest.json")).unwrap())
            .unwrap();
    let (train, val) = (
        manifest["train"].as_u64().unwrap(),
        manifest["val"].as_u64().unwrap(),
    );
    assert_eq!(train + val, 24);
    assert!(val > 0 && train > 0);
    let images = std::fs::read_dir(data.join("train/image")).unwrap().count() as u64;
    assert_eq!(images, train);
    assert!(data.join("val/velodyne_raw").is_dir());
}

#[test]
fn training_lowers_the_loss_writes_loadable_checkpoints_and_resumes_at_the_right_step() {
    let dir = tempfile::tempdir().unwrap();
    // Uninterrupted reference run.
    assert!(tiny_train(dir.path(), "full", &[]).status.success());
    let full = log_steps(&dir.path().join("full"));
    assert!(full.len() >= 6, "{full:?}");
    let k = 3.min(full.len() / 2);
    let early: f64 = full[..k].iter().map(|s| s.1).sum::<f64>() / k as f64;
    let late: f64 = full[full.len() - k..].iter().map(|s| s.1).sum::<f64>() / k as f64;
    assert!(late < early, "loss did not fall: {early} -> {late}");
    for sub in ["best", "last"] {
        assert!(
            dir.path()
                .join("full")
                .join(sub)
                .join("model.safetensors")
                .is_file()
        );
    }
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("full/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["steps"].as_u64().unwrap(), full.last().unwrap().0);
    // The checkpoint records the pixel scale it trained at: the 48x64 synthetic frames, whose
    // camera is the Kinect's scaled by 0.1 (fx 51.886).
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("full/last/config.json")).unwrap())
            .unwrap();
    let camera = &config["camera"];
    assert_eq!(
        (camera["height"].as_u64(), camera["width"].as_u64()),
        (Some(48), Some(64))
    );
    assert!(
        (camera["focal_px"].as_f64().unwrap() - 51.886).abs() < 1e-3,
        "{camera}"
    );

    // Killed after 3 steps, then resumed: the same steps, the same losses.
    let stopped = tiny_train(dir.path(), "resumed", &["--max-steps", "3"]);
    assert!(!stopped.status.success());
    assert!(
        tiny_train(dir.path(), "resumed", &["--resume"])
            .status
            .success()
    );
    let resumed = log_steps(&dir.path().join("resumed"));
    assert_eq!(
        resumed.iter().map(|s| s.0).collect::<Vec<_>>(),
        full.iter().map(|s| s.0).collect::<Vec<_>>()
    );
    for (a, b) in full.iter().zip(&resumed) {
        assert!(
            (a.1 - b.1).abs() <= 1e-4 * a.1.abs().max(1.0),
            "step {}: {} vs {}",
            a.0,
            a.1,
            b.1
        );
    }
    // A second fresh run into the same folder refuses to overwrite it.
    let again = tiny_train(dir.path(), "full", &[]);
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));

    // The checkpoint evaluates and completes an odd-sized frame.
    let data = dataset().to_string_lossy().into_owned();
    let run_dir = dir.path().join("full").to_string_lossy().into_owned();
    ok(
        dir.path(),
        &[
            "eval",
            "--checkpoint",
            &run_dir,
            "--data",
            &data,
            "--out",
            "eval_net",
        ],
    );
    let m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("eval_net/metrics.json")).unwrap(),
    )
    .unwrap();
    assert!(m["rmse"].as_f64().unwrap() > 0.0);
    let (rgb, sparse) = odd_frame(dir.path(), 53, 37);
    ok(
        dir.path(),
        &[
            "complete",
            "--checkpoint",
            &run_dir,
            "--rgb",
            &rgb,
            "--sparse",
            &sparse,
            "--out",
            "dense.png",
            "--color",
            "dense_color.png",
        ],
    );
    let dense = image::open(dir.path().join("dense.png")).unwrap();
    assert_eq!((dense.width(), dense.height()), (53, 37));
    assert!(matches!(dense, image::DynamicImage::ImageLuma16(_)));
    assert!(dir.path().join("dense_color.png").is_file());

    // A checkpoint of another variant cannot initialise the fusion stage's context network.
    assert!(
        tiny_train(dir.path(), "depth_only", &["--stage", "depth"])
            .status
            .success()
    );
    let depth_run = dir.path().join("depth_only").to_string_lossy().into_owned();
    let out = tiny_train(
        dir.path(),
        "fusion",
        &[
            "--stage",
            "fusion",
            "--init-context",
            &depth_run,
            "--init-depth",
            &depth_run,
        ],
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("context."));
}

/// Writes an RGB PNG and a sparse PNG16 of `w` x `h` with a few points.
fn odd_frame(dir: &Path, w: u32, h: u32) -> (String, String) {
    let rgb = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([(x * 4) as u8, (y * 6) as u8, 90]));
    rgb.save(dir.join("odd_rgb.png")).unwrap();
    let sparse = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(w, h, |x, y| {
        image::Luma([if (x * 7 + y * 3) % 23 == 0 {
            512 + x as u16 * 10
        } else {
            0
        }])
    });
    sparse.save(dir.join("odd_sparse.png")).unwrap();
    (
        dir.join("odd_rgb.png").to_string_lossy().into_owned(),
        dir.join("odd_sparse.png").to_string_lossy().into_owned(),
    )
}

#[test]
fn classical_baselines_evaluate_with_a_density_sweep_and_complete_odd_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset().to_string_lossy().into_owned();
    let stdout = ok(
        dir.path(),
        &[
            "eval",
            "--model",
            "ipbasic",
            "--data",
            &data,
            "--sparsifier",
            "uniform:50,uniform:200,band:100,8",
            "--out",
            "ev",
        ],
    );
    assert!(stdout.contains("ipbasic"));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("ev/metrics.json")).unwrap())
            .unwrap();
    for key in [
        "rmse", "mae", "rel", "lg10", "delta1", "delta2", "delta3", "irmse", "imae",
    ] {
        assert!(m[key].is_number(), "metrics.json lacks {key}");
    }
    assert_eq!(m["sweep"].as_array().unwrap().len(), 3);
    for f in ["per_image.csv", "density.csv", "density.png"] {
        assert!(dir.path().join("ev").join(f).is_file(), "{f} missing");
    }
    // More points, lower error.
    let sweep = m["sweep"].as_array().unwrap();
    assert!(sweep[1]["rmse"].as_f64().unwrap() < sweep[0]["rmse"].as_f64().unwrap());

    ok(
        dir.path(),
        &[
            "eval", "--model", "nearest", "--data", &data, "--limit", "3", "--out", "ev_nn",
        ],
    );
    let (rgb, sparse) = odd_frame(dir.path(), 41, 29);
    ok(
        dir.path(),
        &[
            "complete", "--model", "nearest", "--rgb", &rgb, "--sparse", &sparse, "--out", "nn.png",
        ],
    );
    let img = image::open(dir.path().join("nn.png")).unwrap();
    assert_eq!((img.width(), img.height()), (41, 29));
}

#[test]
fn bad_input_gives_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset().to_string_lossy().into_owned();
    let err = fails(
        dir.path(),
        &["train", "--data", "no/such/dir", "--out", "r"],
    );
    assert!(err.contains("no/such/dir"), "{err}");
    let err = fails(
        dir.path(),
        &[
            "train",
            "--data",
            &data,
            "--sparsifier",
            "uniform:abc",
            "--out",
            "r",
        ],
    );
    assert!(err.contains("uniform:abc"), "{err}");
    let err = fails(
        dir.path(),
        &[
            "eval",
            "--model",
            "nearest",
            "--data",
            &data,
            "--sparsifier",
            "bogus:3",
            "--out",
            "e",
        ],
    );
    assert!(err.contains("bogus"), "{err}");
    // rgb and sparse of different sizes.
    let (rgb, _) = odd_frame(dir.path(), 40, 30);
    let small =
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(20, 10, image::Luma([300]));
    small.save(dir.path().join("small.png")).unwrap();
    let err = fails(
        dir.path(),
        &[
            "complete",
            "--model",
            "ipbasic",
            "--rgb",
            &rgb,
            "--sparse",
            "small.png",
            "--out",
            "o.png",
        ],
    );
    assert!(
        err.contains("small.png") && err.contains("must match"),
        "{err}"
    );
    // No valid point.
    let empty =
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(40, 30, image::Luma([0]));
    empty.save(dir.path().join("empty.png")).unwrap();
    let err = fails(
        dir.path(),
        &[
            "complete",
            "--model",
            "ipbasic",
            "--rgb",
            &rgb,
            "--sparse",
            "empty.png",
            "--out",
            "o.png",
        ],
    );
    assert!(err.contains("no valid depth"), "{err}");
    // A corrupt PNG.
    std::fs::write(dir.path().join("corrupt.png"), b"not a png").unwrap();
    let err = fails(
        dir.path(),
        &[
            "complete",
            "--model",
            "ipbasic",
            "--rgb",
            "corrupt.png",
            "--sparse",
            "empty.png",
            "--out",
            "o.png",
        ],
    );
    assert!(err.contains("corrupt.png"), "{err}");
    assert!(!dir.path().join("o.png").exists(), "no output on failure");
    // A checkpoint folder that is not one.
    let err = fails(
        dir.path(),
        &["eval", "--checkpoint", ".", "--data", &data, "--out", "e"],
    );
    assert!(err.contains("no checkpoint"), "{err}");
}

#[test]
fn quick_demo_writes_the_report_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let stdout = ok(dir.path(), &["demo", "--quick", "--train", "--out", "demo"]);
    assert!(stdout.contains("report.html"));
    let html = std::fs::read_to_string(dir.path().join("demo/report.html")).unwrap();
    for needle in [
        "inductive",
        "early-ma",
        "ipbasic",
        "nearest",
        "examples.png",
        "density.png",
    ] {
        assert!(html.contains(needle), "report lacks {needle}");
    }
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("demo/summary.json")).unwrap(),
    )
    .unwrap();
    for model in ["inductive", "early-ma", "ipbasic", "nearest"] {
        assert!(summary[model]["rmse"].as_f64().unwrap() > 0.0, "{model}");
    }
    for f in ["examples.png", "density.png"] {
        assert!(dir.path().join("demo").join(f).is_file(), "{f}");
    }
}

#[test]
fn a_network_with_the_nearest_prior_trains_evaluates_and_completes() {
    let dir = tempfile::tempdir().unwrap();
    let extra = [
        "--prior",
        "nearest",
        "--train-limit",
        "8",
        "--val-limit",
        "4",
    ];
    assert!(tiny_train(dir.path(), "prior", &extra).status.success());
    let saved: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("prior/best/config.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(saved["prior"], "nearest");
    let data = dataset().to_string_lossy().into_owned();
    let run_dir = dir.path().join("prior").to_string_lossy().into_owned();
    ok(
        dir.path(),
        &[
            "eval",
            "--checkpoint",
            &run_dir,
            "--data",
            &data,
            "--limit",
            "4",
            "--out",
            "ev",
        ],
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("ev/metrics.json")).unwrap())
            .unwrap();
    assert!(m["rmse"].as_f64().unwrap() > 0.0);
    let (rgb, sparse) = odd_frame(dir.path(), 53, 37);
    ok(
        dir.path(),
        &[
            "complete",
            "--checkpoint",
            &run_dir,
            "--rgb",
            &rgb,
            "--sparse",
            &sparse,
            "--out",
            "dense.png",
        ],
    );
    let dense = image::open(dir.path().join("dense.png")).unwrap();
    assert_eq!((dense.width(), dense.height()), (53, 37));
}

#[test]
fn a_config_file_sets_the_run_and_flags_override_it() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset().to_string_lossy().into_owned();
    let cfg = "epochs = 1\nbatch = 4\ntrain_limit = 8\nval_limit = 2\n[optimizer]\nkind = \"adam\"\nlr = 0.001\n\
               [model]\nvariant = \"early-ma\"\n[model.context]\nresnet = 18\ndecoder_channels = 32\nout_channels = 4\n";
    std::fs::write(dir.path().join("cfg.toml"), cfg).unwrap();
    // Regression: the --model flag's default used to override the config's variant.
    ok(
        dir.path(),
        &[
            "train", "--data", &data, "--config", "cfg.toml", "--seed", "3", "--out", "run",
        ],
    );
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("run/train.json")).unwrap())
            .unwrap();
    assert_eq!(saved["model"]["variant"], "early-ma");
    assert_eq!(saved["epochs"], 1);
    assert_eq!(saved["seed"], 3, "a flag overrides the file");
    std::fs::write(dir.path().join("bad.toml"), "epochs = 1\nbogus = 2\n").unwrap();
    let err = fails(
        dir.path(),
        &[
            "train", "--data", &data, "--config", "bad.toml", "--out", "run2",
        ],
    );
    assert!(err.contains("bad.toml") && err.contains("bogus"), "{err}");
}

#[test]
fn reproduce_writes_the_tables_refuses_to_overwrite_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = [
        "reproduce",
        "--kind",
        "indoor",
        "--budget",
        "smoke",
        "--out",
        "rep",
    ];
    let out = ok(d, &args);
    assert!(out.contains("results: rep/indoor/results.md"), "{out}");
    let md = std::fs::read_to_string(d.join("rep/indoor/results.md")).unwrap();
    // Table I has every method at 200 points and at the planar LIDAR, the ablation every
    // density, the training table every learned method.
    for method in [
        "| rgb |",
        "| nearest |",
        "| ipbasic |",
        "| early-ma |",
        "| early-fu |",
        "| late |",
        "| inductive |",
        "| inductive-noprior |",
        "| early-ma-prior |",
        "| sparse |",
    ] {
        assert!(md.contains(method), "{method} missing:\n{md}");
    }
    for column in ["planar", "uniform:50", "uniform:200", "uniform:500"] {
        assert!(md.contains(column), "{column} missing");
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("rep/indoor/results.json")).unwrap()).unwrap();
    assert_eq!(json["methods"].as_array().unwrap().len(), 10);
    for f in [
        "density.png",
        "examples.png",
        "runs/inductive/last/model.safetensors",
    ] {
        assert!(d.join("rep/indoor").join(f).is_file(), "{f}");
    }
    // Without --resume an existing reproduction is never overwritten.
    let err = fails(d, &args);
    assert!(err.contains("--resume"), "{err}");
    // With it, every finished step is kept: same numbers, no new training.
    let before = std::fs::read(d.join("rep/indoor/runs/late/summary.json")).unwrap();
    let mut resume = args.to_vec();
    resume.push("--resume");
    ok(d, &resume);
    assert_eq!(
        std::fs::read(d.join("rep/indoor/runs/late/summary.json")).unwrap(),
        before
    );
    assert_eq!(
        std::fs::read_to_string(d.join("rep/indoor/results.md")).unwrap(),
        md
    );
}

#[test]
fn the_shipped_model_completes_by_default_and_evaluates_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Depths of 2-3.3 m: a room, so `complete` without --checkpoint takes the indoor model.
    let (rgb, sparse) = odd_frame(d, 57, 43);
    let out = ok(
        d,
        &[
            "complete",
            "--rgb",
            &rgb,
            "--sparse",
            &sparse,
            "--out",
            "dense.png",
        ],
    );
    assert!(out.contains("inductive") && out.contains("57x43"), "{out}");
    let dense = image::open(d.join("dense.png")).unwrap().into_luma16();
    assert_eq!(dense.dimensions(), (57, 43));
    // Dense and within the room's range around the input's 2-3.3 m.
    let metres: Vec<f32> = dense.pixels().map(|p| p.0[0] as f32 / 256.0).collect();
    assert!(
        metres.iter().all(|&m| m > 0.5 && m < 10.0),
        "{:?}",
        &metres[..8]
    );
    // A street's depths (median over 12 m) take the outdoor model: 30 m points give depths
    // around 30 m, not a room's.
    let far = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(57, 43, |x, y| {
        image::Luma([if (x + y) % 9 == 0 { 256 * 30 } else { 0 }])
    });
    far.save(d.join("far.png")).unwrap();
    let out = ok(
        d,
        &[
            "complete",
            "--rgb",
            &rgb,
            "--sparse",
            "far.png",
            "--out",
            "far_dense.png",
        ],
    );
    assert!(out.contains("inductive"), "{out}");
    let dense = image::open(d.join("far_dense.png")).unwrap().into_luma16();
    let metres: Vec<f32> = dense.pixels().map(|p| p.0[0] as f32 / 256.0).collect();
    let mean = metres.iter().sum::<f32>() / metres.len() as f32;
    assert!(mean > 15.0 && mean < 60.0, "mean {mean} m");
    // A folder named like a shipped model but holding no checkpoint does not hide the model.
    std::fs::create_dir_all(d.join("outdoor/not_a_checkpoint")).unwrap();
    ok(
        d,
        &[
            "complete",
            "--checkpoint",
            "outdoor",
            "--rgb",
            &rgb,
            "--sparse",
            "far.png",
            "--out",
            "far2.png",
        ],
    );
    // The name works as --checkpoint for eval.
    let data = dataset().to_string_lossy().into_owned();
    let err = fails(
        d,
        &[
            "eval",
            "--checkpoint",
            "indoor",
            "--data",
            &data,
            "--out",
            "e16",
            "--precision",
            "fp16",
        ],
    );
    assert!(err.contains("--precision") && err.contains("fp16"), "{err}");
    ok(
        d,
        &[
            "eval",
            "--checkpoint",
            "indoor",
            "--data",
            &data,
            "--sparsifier",
            "dataset",
            "--out",
            "eval",
        ],
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("eval/metrics.json")).unwrap()).unwrap();
    assert!(
        m["rmse"].as_f64().unwrap() > 0.0 && m["rmse"].as_f64().unwrap() < 3.0,
        "{m}"
    );
    assert!(!d.join("x.png").exists());
    // The demo's default evaluates it (no training) next to the classical fills.
    ok(d, &["demo", "--quick", "--out", "demo"]);
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("demo/summary.json")).unwrap()).unwrap();
    for model in ["inductive", "nearest", "ipbasic"] {
        assert!(summary[model]["rmse"].as_f64().unwrap() > 0.0, "{model}");
    }
    assert!(
        summary.get("early-ma").is_none(),
        "the shipped demo trains nothing"
    );
    assert!(!d.join("demo/runs").exists());
}

#[test]
fn batch_completion_writes_every_good_frame_and_reports_the_bad_ones() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (rgb, sparse) = odd_frame(d, 40, 30);
    std::fs::create_dir_all(d.join("frames")).unwrap();
    for name in ["a", "b", "c"] {
        std::fs::copy(&rgb, d.join("frames").join(format!("{name}.png"))).unwrap();
    }
    std::fs::copy(&sparse, d.join("frames/lidar.png")).unwrap();
    // `b` has a truncated sparse file, `d` a missing image; `a` and `c` are good, `e` is a
    // frame of another size (a batch holds one size: it goes alone).
    std::fs::write(d.join("frames/broken.png"), b"\x89PNG\r\n\x1a\n trunc").unwrap();
    let (rgb2, sparse2) = odd_frame(&d.join("frames"), 24, 20);
    std::fs::rename(&rgb2, d.join("frames/e.png")).unwrap();
    std::fs::write(
        d.join("frames/pairs.txt"),
        format!(
            "# rgb sparse\na.png lidar.png\nb.png broken.png\n\nd.png lidar.png\nc.png lidar.png\ne.png {}\n",
            Path::new(&sparse2).file_name().unwrap().to_string_lossy()
        ),
    )
    .unwrap();
    let err = fails(
        d,
        &[
            "complete",
            "--model",
            "nearest",
            "--list",
            "frames/pairs.txt",
            "--out",
            "dense",
            "--color",
        ],
    );
    assert!(err.contains("2 of 5 frames skipped"), "{err}");
    assert!(
        err.contains("skipped b:") && err.contains("broken.png"),
        "{err}"
    );
    assert!(err.contains("skipped d:") && err.contains("d.png"), "{err}");
    for (name, w, h) in [("a", 40, 30), ("c", 40, 30), ("e", 24, 20)] {
        let img = image::open(d.join("dense").join(format!("{name}.png"))).unwrap();
        assert_eq!((img.width(), img.height()), (w, h), "{name}");
        assert!(d.join("dense").join(format!("{name}_color.png")).is_file());
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("dense/complete.json")).unwrap()).unwrap();
    assert_eq!(summary["completed"], 3);
    assert_eq!(summary["skipped"].as_array().unwrap().len(), 2);
    // The nearest fill of one frame equals what single-frame `complete` writes.
    ok(
        d,
        &[
            "complete", "--model", "nearest", "--rgb", &rgb, "--sparse", &sparse, "--out",
            "one.png",
        ],
    );
    assert_eq!(
        image::open(d.join("one.png")).unwrap().into_luma16(),
        image::open(d.join("dense/a.png")).unwrap().into_luma16()
    );

    // A dataset, through the shipped network in batches: every val frame, all good; the
    // depth alone, then with --uncertainty each depth with its ID_std.png.
    let data = dataset().to_string_lossy().into_owned();
    let pngs = |dir: &str| -> Vec<String> {
        std::fs::read_dir(d.join(dir))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|name| name.ends_with(".png"))
            .collect()
    };
    let out = ok(
        d,
        &["complete", "--input", &data, "--out", "net", "--batch", "3"],
    );
    assert!(
        out.contains("inductive") && out.contains("frames/s"),
        "{out}"
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("net/complete.json")).unwrap()).unwrap();
    let n = summary["completed"].as_u64().unwrap();
    let names = pngs("net");
    assert!(n > 0 && names.len() as u64 == n, "{n} frames: {names:?}");
    assert!(!names.iter().any(|n| n.ends_with("_std.png")), "{names:?}");
    ok(
        d,
        &[
            "complete",
            "--input",
            &data,
            "--out",
            "net_std",
            "--batch",
            "3",
            "--uncertainty",
        ],
    );
    let names = pngs("net_std");
    let stds = names.iter().filter(|n| n.ends_with("_std.png")).count();
    assert!(names.len() as u64 == 2 * n, "{n} frames: {names:?}");
    assert_eq!(stds as u64, n, "{names:?}");
    // The depth does not depend on whether the standard deviation was asked for.
    for name in names.iter().filter(|n| !n.ends_with("_std.png")) {
        assert_eq!(
            image::open(d.join("net").join(name)).unwrap().into_luma16(),
            image::open(d.join("net_std").join(name))
                .unwrap()
                .into_luma16(),
            "{name}"
        );
    }
    let err = fails(
        d,
        &[
            "complete",
            "--input",
            &data,
            "--out",
            "x",
            "--uncertainty",
            "std.png",
        ],
    );
    assert!(err.contains("--uncertainty takes no value"), "{err}");
    // One frame needs the path to write it to.
    let err = fails(
        d,
        &[
            "complete",
            "--rgb",
            &rgb,
            "--sparse",
            &sparse,
            "--out",
            "one_std.png",
            "--uncertainty",
        ],
    );
    assert!(err.contains("--uncertainty needs a path"), "{err}");
    // A malformed list is an error naming the file and line, before any work.
    std::fs::write(d.join("bad_list.txt"), "a.png\n").unwrap();
    let err = fails(
        d,
        &[
            "complete",
            "--model",
            "nearest",
            "--list",
            "bad_list.txt",
            "--out",
            "y",
        ],
    );
    assert!(
        err.contains("bad_list.txt line 1") && err.contains("RGB.png SPARSE.png"),
        "{err}"
    );
    // Two frames that would write one output name.
    std::fs::write(
        d.join("frames/dup.txt"),
        "a.png lidar.png\na.png lidar.png\n",
    )
    .unwrap();
    let err = fails(
        d,
        &[
            "complete",
            "--model",
            "nearest",
            "--list",
            "frames/dup.txt",
            "--out",
            "z",
        ],
    );
    assert!(err.contains("two RGB files named `a`"), "{err}");
    // Batch mode names its pictures itself: a --color path is an error.
    let err = fails(
        d,
        &[
            "complete", "--input", &data, "--out", "x", "--color", "c.png",
        ],
    );
    assert!(err.contains("--color"), "{err}");
}

/// The project's venv python (torch), as `make setup` installs it.
fn venv_python() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python")
}

#[test]
fn a_torchvision_state_dict_converts_and_initialises_the_encoder() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A torchvision ResNet-18 state_dict with random weights and the real names, as torch.save
    // writes it (wrapped the way training scripts often save it).
    let make = r#"
import sys, torch
torch.manual_seed(0)
sd = {}
def conv(n, o, i, k): sd[n + ".weight"] = torch.randn(o, i, k, k) * 0.05
def bn(n, c):
    sd[n + ".weight"] = torch.rand(c) + 0.5; sd[n + ".bias"] = torch.randn(c) * 0.1
    sd[n + ".running_mean"] = torch.randn(c) * 0.1; sd[n + ".running_var"] = torch.rand(c) + 0.5
    sd[n + ".num_batches_tracked"] = torch.tensor(100)
conv("conv1", 64, 3, 7); bn("bn1", 64)
cin = 64
for li, (w, s) in enumerate([(64, 1), (128, 2), (256, 2), (512, 2)], 1):
    for b in range(2):
        p = f"layer{li}.{b}"
        conv(p + ".conv1", w, cin, 3); bn(p + ".bn1", w); conv(p + ".conv2", w, w, 3); bn(p + ".bn2", w)
        if b == 0 and (s != 1 or cin != w):
            conv(p + ".downsample.0", w, cin, 1); bn(p + ".downsample.1", w)
        cin = w
sd["fc.weight"] = torch.randn(1000, 512); sd["fc.bias"] = torch.randn(1000)
torch.save({"state_dict": {"module." + k: v for k, v in sd.items()}}, sys.argv[1])
torch.save([1, 2, 3], sys.argv[2])
"#;
    std::fs::write(d.join("make.py"), make).unwrap();
    let status = Command::new(venv_python())
        .args(["make.py", "resnet18.pth", "not_a_state_dict.pth"])
        .current_dir(d)
        .status()
        .unwrap();
    assert!(status.success());
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/torchvision_to_safetensors.py");
    let convert = |from: &str, to: &str| {
        Command::new(venv_python())
            .arg(&script)
            .args([from, to])
            .current_dir(d)
            .output()
            .unwrap()
    };
    let out = convert("resnet18.pth", "resnet18.safetensors");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("122 tensors"));
    // Bad inputs are one-line errors naming the file, and write nothing.
    for bad in ["not_a_state_dict.pth", "missing.pth", "make.py"] {
        let out = convert(bad, "bad.safetensors");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(bad), "{bad}: {err}");
        assert!(!err.contains("Traceback"), "{bad}: {err}");
        assert!(!d.join("bad.safetensors").exists());
    }
    // Every encoder tensor loads by name (fc and num_batches_tracked are skipped) ...
    let out = tiny_train(
        d,
        "run",
        &[
            "--model",
            "rgb",
            "--pretrained",
            "resnet18.safetensors",
            "--max-steps",
            "1",
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("loaded 100 encoder tensors"), "{err}");
    // ... and holds the file's values: one Adam step at lr 2e-3 moves each weight by about
    // 2e-3, while a fresh init differs from these by about 0.05.
    let saved =
        depthfuse::tch::Tensor::read_safetensors(d.join("run/last/model.safetensors")).unwrap();
    let src = depthfuse::tch::Tensor::read_safetensors(d.join("resnet18.safetensors")).unwrap();
    let get = |v: &[(String, depthfuse::tch::Tensor)], n: &str| {
        v.iter().find(|(k, _)| k == n).unwrap().1.shallow_clone()
    };
    for (ours, theirs) in [
        ("context.encoder.conv1.weight", "conv1.weight"),
        (
            "context.encoder.layer3.0.downsample.0.weight",
            "layer3.0.downsample.0.weight",
        ),
    ] {
        let diff = (get(&saved, ours) - get(&src, theirs))
            .abs()
            .max()
            .double_value(&[]);
        assert!(diff < 5e-3, "{ours}: {diff}");
    }
}

#[test]
fn a_run_folder_in_use_is_refused_and_a_dead_owners_lock_is_taken_over() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lock = d.join("run/lock");
    std::fs::create_dir_all(d.join("run")).unwrap();
    // A live owner: this test process.
    std::fs::write(&lock, format!("{}\n", std::process::id())).unwrap();
    let out = tiny_train(d, "run", &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains(&format!("in use by process {}", std::process::id())) && err.contains("lock"),
        "{err}"
    );
    assert!(!d.join("run/train.json").exists(), "nothing written");
    assert!(lock.exists(), "the owner's lock stays");
    // An owner that is gone (a child that has exited): its lock is taken over, and released.
    let mut child = Command::new("true").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    std::fs::write(&lock, format!("{dead}\n")).unwrap();
    let out = tiny_train(d, "run", &["--max-steps", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("taking over the lock"), "{err}");
    assert!(err.contains("stopped after 1 steps"), "{err}");
    assert!(d.join("run/last/state.json").is_file());
    assert!(!lock.exists(), "released at exit");
}

#[test]
fn a_diverging_run_stops_naming_the_step_and_keeps_the_last_good_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Two good steps, saved as `last`.
    let out = tiny_train(d, "run", &["--max-steps", "2"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("stopped after 2 steps"));
    let good = std::fs::read(d.join("run/last/model.safetensors")).unwrap();
    // Resumed with an absurd learning rate: the weights overflow within a few steps.
    let data = dataset().to_string_lossy().into_owned();
    let out = run(
        d,
        &[
            "train",
            "--data",
            &data,
            "--preset",
            "tiny",
            "--epochs",
            "2",
            "--batch",
            "4",
            "--optimizer",
            "adam",
            "--lr",
            "1e30",
            "--out",
            "run",
            "--resume",
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("training diverged at step"), "{err}");
    assert!(err.contains("last good checkpoint is kept"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(
        std::fs::read(d.join("run/last/model.safetensors")).unwrap(),
        good,
        "the checkpoint on disk is the good one"
    );
    assert!(!d.join("run/lock").exists());
}

#[test]
fn a_start_without_a_checkpoint_drops_the_steps_a_killed_start_logged() {
    // A run killed after logging step 1 but before its first checkpoint: the next start, with or
    // without --resume, begins at step 1 again and must log it once, with its own loss.
    for extra in [&["--resume"][..], &[]] {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::create_dir_all(d.join("run")).unwrap();
        let stale = r#"{"epoch":0,"event":"step","loss":99.0,"lr":0.002,"step":1}"#;
        std::fs::write(d.join("run/log.jsonl"), format!("{stale}\n")).unwrap();
        let mut recipe = TINY.to_vec();
        recipe.extend(["--epochs", "1"]);
        ok(d, &train_args(&recipe, "run", extra));
        let steps = log_steps(&d.join("run"));
        assert!(!steps.is_empty());
        assert_eq!(steps[0].0, 1, "{steps:?}");
        assert!(
            steps.iter().all(|&(_, loss)| loss != 99.0),
            "{extra:?}: {steps:?}"
        );
        assert!(
            steps.windows(2).all(|w| w[0].0 < w[1].0),
            "{extra:?}: {steps:?}"
        );
    }
}

/// The files of a checkpoint folder that must match between two runs.
const CHECKPOINT_FILES: [&str; 3] = ["model.safetensors", "optimizer.safetensors", "state.json"];

#[test]
fn training_killed_at_20_random_moments_resumes_to_bit_identical_weights() {
    use depthfuse::core::Rng;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A checkpoint after every step, so many kills land inside a checkpoint write.
    std::fs::write(d.join("every.toml"), "checkpoint_every = 1\n").unwrap();
    let mut recipe = TINY.to_vec();
    recipe.extend(["--epochs", "10", "--config", "every.toml"]);
    let args = |out: &str| train_args(&recipe, out, &["--resume"]);
    let reference = Command::new(bin())
        .args(args("full"))
        .current_dir(d)
        .output()
        .unwrap();
    assert!(
        reference.status.success(),
        "{}",
        String::from_utf8_lossy(&reference.stderr)
    );

    let killed = d.join("killed");
    let mut rng = Rng::new(2026);
    let (mut in_write, mut resumed_steps) = (0, Vec::new());
    for kill in 0..20 {
        let mut child = Command::new(bin())
            .args(args("killed"))
            .current_dir(d)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        if kill % 3 == 2 {
            // Aimed at a checkpoint write: as soon as `last.tmp` appears.
            let t0 = std::time::Instant::now();
            while !killed.join("last.tmp").exists() && t0.elapsed().as_secs() < 10 {
                std::thread::sleep(std::time::Duration::from_micros(200));
            }
        } else {
            // Anywhere: start-up (libtorch, data) takes about a second here, the run ~15 s.
            std::thread::sleep(std::time::Duration::from_millis(
                500 + rng.below(2000) as u64,
            ));
        }
        let _ = child.kill(); // SIGKILL
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !err.contains("panicked") && !err.contains("Error"),
            "kill {kill}: {err}"
        );
        if let Some(step) = err.split("(step ").nth(1).and_then(|s| s.split(')').next()) {
            resumed_steps.push(step.parse::<usize>().unwrap());
        }
        if killed.join("last.tmp").exists() || killed.join("last.old").exists() {
            in_write += 1;
        }
        // What a resume would take is a whole checkpoint: never the folder being written.
        if let Some(ck) = depthfuse::model::checkpoint::resumable(&killed.join("last")) {
            assert!(
                !ck.ends_with("last.tmp"),
                "kill {kill}: took {}",
                ck.display()
            );
            let c = depthfuse::model::checkpoint::Network::load(&ck, depthfuse::tch::Device::Cpu)
                .unwrap_or_else(|e| panic!("kill {kill}: {} does not load: {e}", ck.display()));
            let cfg: depthfuse::train::TrainConfig =
                serde_json::from_str(&std::fs::read_to_string(killed.join("train.json")).unwrap())
                    .unwrap();
            depthfuse::optim::Optimizer::new(&c.vs, cfg.optimizer)
                .load(&ck.join("optimizer.safetensors"))
                .unwrap();
            let _: depthfuse::train::TrainState =
                serde_json::from_str(&std::fs::read_to_string(ck.join("state.json")).unwrap())
                    .unwrap();
        }
    }
    let last = Command::new(bin())
        .args(args("killed"))
        .current_dir(d)
        .output()
        .unwrap();
    assert!(
        last.status.success(),
        "{}",
        String::from_utf8_lossy(&last.stderr)
    );
    eprintln!("20 kills, {in_write} inside a checkpoint write; resumed at steps {resumed_steps:?}");
    assert!(
        resumed_steps.windows(2).all(|w| w[0] <= w[1]),
        "a resume went back: {resumed_steps:?}"
    );
    assert!(
        resumed_steps.len() >= 5,
        "too few kills after the first checkpoint: {resumed_steps:?}"
    );
    for sub in ["last", "best"] {
        for file in CHECKPOINT_FILES {
            let a = d.join("full").join(sub).join(file);
            if !a.exists() {
                continue;
            }
            assert!(
                std::fs::read(&a).unwrap() == std::fs::read(killed.join(sub).join(file)).unwrap(),
                "{sub}/{file} differs from the uninterrupted run's"
            );
        }
    }
    // The log holds every step once, with the same losses.
    assert_eq!(log_steps(&d.join("full")), log_steps(&killed));
    let summary = |run: &str| -> serde_json::Value {
        let mut v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.join(run).join("summary.json")).unwrap(),
        )
        .unwrap();
        v.as_object_mut().unwrap().remove("seconds");
        v
    };
    assert_eq!(summary("full"), summary("killed"));
    assert!(!killed.join("lock").exists());
}

/// A small tmpfs mounted for one test (root only); unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// None (the test then says it is skipped) where mounting is not allowed.
    fn mount(at: &Path, kib: u64) -> Option<Tmpfs> {
        std::fs::create_dir_all(at).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"])
            .arg(at)
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Tmpfs(at.to_path_buf()))
    }

    fn remount(&self, options: &str) {
        let s = Command::new("mount")
            .args(["-o", &format!("remount,{options}")])
            .arg(&self.0)
            .status()
            .unwrap();
        assert!(s.success(), "remount {options}");
    }

    /// KiB in use.
    fn used_kib(&self) -> u64 {
        let out = Command::new("df")
            .args(["-k", "--output=used"])
            .arg(&self.0)
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .nth(1)
            .unwrap()
            .trim()
            .parse()
            .unwrap()
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

fn tree_bytes(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
        .collect();
    out.sort();
    out
}

#[test]
fn a_full_or_read_only_disk_fails_naming_the_path_and_keeps_the_previous_files() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let Some(disk) = Tmpfs::mount(&d.join("disk"), 1 << 20) else {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    };
    std::fs::write(d.join("every.toml"), "checkpoint_every = 1\n").unwrap();
    let resume = |steps: &str| {
        tiny_train(
            d,
            "disk/run",
            &["--config", "every.toml", "--resume", "--max-steps", steps],
        )
    };
    let out = resume("2");
    assert!(String::from_utf8_lossy(&out.stderr).contains("stopped after 2 steps"));
    let last = d.join("disk/run/last");
    let good = tree_bytes(&last);
    let checkpoint_kib: u64 = good.iter().map(|(_, b)| b.len() as u64).sum::<u64>() / 1024;

    // Disk full: room for less than the next checkpoint.
    disk.remount(&format!("size={}k", disk.used_kib() + checkpoint_kib / 2));
    let out = resume("2");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && !err.contains("panicked"), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(err.contains("disk/run/last.tmp/"), "names the path: {err}");
    assert_eq!(tree_bytes(&last), good, "the previous checkpoint is intact");
    assert!(
        !d.join("disk/run/last.tmp").exists(),
        "the partial write is removed"
    );
    // With room again the run resumes from that checkpoint.
    disk.remount("size=1048576k");
    let out = resume("1");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("(step 2)") && err.contains("stopped after 1 steps"),
        "{err}"
    );
    let good = tree_bytes(&last);

    // Read-only: training, a completed frame and metrics fail, and what was there stays.
    let data = dataset().to_string_lossy().into_owned();
    let (rgb, sparse) = odd_frame(d, 20, 14);
    let complete = [
        "complete",
        "--model",
        "nearest",
        "--rgb",
        &rgb,
        "--sparse",
        &sparse,
        "--out",
        "disk/out.png",
    ];
    ok(d, &complete);
    let eval = [
        "eval",
        "--model",
        "nearest",
        "--data",
        &data,
        "--limit",
        "2",
        "--out",
        "disk/eval",
    ];
    ok(d, &eval);
    let png = std::fs::read(d.join("disk/out.png")).unwrap();
    let metrics = tree_bytes(&d.join("disk/eval"));
    disk.remount("ro");
    for args in [&complete[..], &eval[..]] {
        let err = fails(d, args);
        assert!(err.contains("Read-only file system"), "{err}");
        assert!(err.contains("disk/"), "names the path: {err}");
    }
    let err = String::from_utf8_lossy(&resume("1").stderr).into_owned();
    assert!(
        err.contains("Read-only file system") && err.contains("disk/run"),
        "{err}"
    );
    assert_eq!(std::fs::read(d.join("disk/out.png")).unwrap(), png);
    assert_eq!(tree_bytes(&d.join("disk/eval")), metrics);
    assert_eq!(tree_bytes(&last), good);
}

/// `train --stage depth` (the sparse-conv network: no BatchNorm, so a step on two replicas is the
/// same arithmetic as one step on both batches) on 16 frames with plain SGD.
fn depth_run(d: &Path, out: &str, extra: &[&str]) -> Output {
    run(d, &train_args(&DEPTH, out, extra))
}

const DEPTH: [&str; 12] = [
    "--preset",
    "tiny",
    "--stage",
    "depth",
    "--optimizer",
    "sgd",
    "--lr",
    "0.01",
    "--train-limit",
    "16",
    "--val-limit",
    "4",
];

fn weights(path: &Path) -> Vec<(String, depthfuse::tch::Tensor)> {
    let mut w = depthfuse::tch::Tensor::read_safetensors(path).unwrap();
    w.sort_by(|a, b| a.0.cmp(&b.0));
    w
}

#[test]
fn two_gloo_ranks_stay_identical_and_equal_one_process_on_both_batches() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let one = depth_run(d, "one", &["--epochs", "2", "--batch", "4"]);
    assert!(one.status.success());
    let two = depth_run(d, "two", &["--epochs", "2", "--batch", "2", "--nproc", "2"]);
    assert!(two.status.success());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("two/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["world_size"], 2);
    assert_eq!(summary["steps"], 8, "16 frames / (2 ranks x 2) x 2 epochs");
    // The replicas were compared bit for bit with rank 0's at both epoch ends (a mismatch
    // stops the run).
    assert_eq!(summary["replica_checks"], 2);
    // Equal to one process with both ranks' frames per step, up to float summation order.
    let (a, b) = (
        weights(&d.join("one/last/model.safetensors")),
        weights(&d.join("two/last/model.safetensors")),
    );
    assert_eq!(a.len(), b.len());
    let (mut diff, mut scale) = (0f64, 0f64);
    for ((na, ta), (nb, tb)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        diff = diff.max((ta - tb).abs().max().double_value(&[]));
        scale = scale.max(ta.abs().max().double_value(&[]));
    }
    eprintln!("max |w1 - w2| = {diff:e}, max |w| = {scale}");
    assert!(
        diff <= 1e-5 * scale,
        "max |w1 - w2| = {diff:e} > 1e-5 x {scale}"
    );
    assert_eq!(
        log_steps(&d.join("one")).len(),
        log_steps(&d.join("two")).len()
    );
    for ((s1, l1), (s2, l2)) in log_steps(&d.join("one"))
        .iter()
        .zip(log_steps(&d.join("two")))
    {
        assert_eq!(*s1, s2);
        // fp32 sums in another order (two batches of 2 against one of 4) drift apart a little
        // over the steps; how much depends on the CPU's kernels (1.4e-5 at step 5 on an AMD
        // EPYC, under 1e-5 elsewhere).
        assert!(
            (l1 - l2).abs() <= 5e-5 * l1.abs(),
            "step {s1}: loss {l1} vs {l2}"
        );
    }
}

/// The pid of the child of `parent` whose environment holds `RANK=rank`.
fn rank_pid(parent: u32, rank: usize) -> Option<u32> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: u32 = e.file_name().to_str()?.parse().ok()?;
        let stat = std::fs::read_to_string(e.path().join("stat")).ok()?;
        let ppid: u32 = stat
            .rsplit(')')
            .next()?
            .split_whitespace()
            .nth(1)?
            .parse()
            .ok()?;
        let env = std::fs::read(e.path().join("environ")).ok()?;
        let want = format!("RANK={rank}");
        (ppid == parent && env.split(|&b| b == 0).any(|v| v == want.as_bytes())).then_some(pid)
    })
}

#[test]
fn a_killed_rank_stops_the_group_naming_it_and_the_run_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("every.toml"), "checkpoint_every = 1\n").unwrap();
    let group = ["--batch", "2", "--nproc", "2", "--config", "every.toml"];
    let args = train_args(&DEPTH, "run", &[&["--epochs", "40"], &group[..]].concat());
    let launcher = Command::new(bin())
        .args(args)
        .current_dir(d)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Once a few steps are checkpointed, kill rank 1.
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(d.join("run/log.jsonl")).map_or(0, |l| l.lines().count()) < 3 {
        assert!(t0.elapsed().as_secs() < 120, "the group did not start");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let victim = rank_pid(launcher.id(), 1).expect("rank 1 runs");
    // SAFETY: sends SIGKILL to a child of the launcher this test started.
    assert_eq!(unsafe { libc::kill(victim as i32, libc::SIGKILL) }, 0);
    let out = launcher.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{err}");
    assert!(!out.status.success());
    assert!(err.contains("rank 1 of 2 was killed by signal 9"), "{err}");
    assert!(
        err.contains("rank 0 of 2:") && err.contains("failed"),
        "rank 0 stops with an error: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        t0.elapsed().as_secs() < 60,
        "the group took {:?} to stop",
        t0.elapsed()
    );
    // The checkpoint is whole, and the group resumes from it.
    let ck = depthfuse::model::checkpoint::resumable(&d.join("run/last")).expect("a checkpoint");
    depthfuse::model::checkpoint::Network::load(&ck, depthfuse::tch::Device::Cpu).unwrap();
    let resume = train_args(
        &DEPTH,
        "run",
        &[&["--epochs", "2"], &group[..], &["--resume"]].concat(),
    );
    let out = run(d, &resume);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("resuming run at"), "{err}");
}

#[test]
fn nproc_refuses_zero_and_a_launch_it_did_not_start() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let err = fails(d, &train_args(&DEPTH, "run", &["--nproc", "0"]));
    assert!(err.contains("--nproc must be at least 1"), "{err}");
    let out = Command::new(bin())
        .args(train_args(&DEPTH, "run", &["--nproc", "2"]))
        .env("WORLD_SIZE", "2")
        .env("RANK", "0")
        .current_dir(d)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("leave it out under torchrun"),
        "{err}"
    );
    assert!(!d.join("run").exists(), "nothing written");
}

/// `bench --profile` prints the operators that take the time and writes a Chrome trace and a
/// CSV of self time per operator and input shapes; a profile folder that cannot be made fails.
#[test]
fn bench_profiles_a_network_row_into_a_trace_and_a_table() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "bench",
        "model",
        "--variant",
        "sparse",
        "--preset",
        "small",
        "--size",
        "228x304",
        "--precision",
        "fp32",
        "--profile",
        "prof",
    ];
    let out = ok(dir.path(), &args);
    assert!(
        out.contains("### profile: forward-sparse-Small-228x304-fp32"),
        "{out}"
    );
    assert!(out.contains("| aten::"), "{out}");
    let label = dir.path().join("prof/forward-sparse-Small-228x304-fp32");
    let trace = std::fs::read_to_string(label.with_extension("trace.json")).unwrap();
    let trace: serde_json::Value = serde_json::from_str(&trace).unwrap();
    let names: Vec<&str> = trace["traceEvents"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|e| e["name"].as_str())
        .collect();
    assert!(names.contains(&"aten::conv2d"), "{names:?}");
    let csv = std::fs::read_to_string(label.with_extension("ops.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("operator,input_shapes,calls_per_step,self_ms_per_step")
    );
    // The sparse network's five sparse convolutions and its head, once per forward.
    let convs: f64 = lines
        .filter(|l| l.starts_with("aten::conv2d,\"[1,"))
        .map(|l| l.rsplit(',').nth(1).unwrap().parse::<f64>().unwrap())
        .sum();
    assert_eq!(convs, 6.0, "{csv}");
    let mut files: Vec<String> = std::fs::read_dir(dir.path().join("prof"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "forward-sparse-Small-228x304-fp32.ops.csv",
            "forward-sparse-Small-228x304-fp32.trace.json"
        ]
    );
    std::fs::write(dir.path().join("file"), "").unwrap();
    let mut bad = args.to_vec();
    *bad.last_mut().unwrap() = "file/prof";
    let err = fails(dir.path(), &bad);
    assert!(err.contains("file/prof"), "{err}");
}

#[test]
fn a_large_frame_runs_at_the_training_scale_with_its_intrinsics() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // One 640x480 room (NYU's camera) with its planar LIDAR, in the folder format.
    ok(
        d,
        &[
            "synth",
            "--kind",
            "indoor",
            "--count",
            "1",
            "--seed",
            "9",
            "--size",
            "480x640",
            "--val-fraction",
            "1",
            "--out",
            "vga",
        ],
    );
    let find = |sub: &str| {
        let dir = d.join("vga/val").join(sub);
        let f = std::fs::read_dir(&dir)
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path();
        f.to_string_lossy().into_owned()
    };
    let (rgb, sparse, k) = (find("image"), find("velodyne_raw"), find("intrinsics"));
    let complete = |out: &str, extra: &[&str]| {
        let mut args = vec![
            "complete",
            "--checkpoint",
            "indoor",
            "--rgb",
            &rgb,
            "--sparse",
            &sparse,
            "--out",
            out,
            "--precision",
            "fp32",
        ];
        args.extend(extra);
        ok(d, &args);
        let img = image::open(d.join(out)).unwrap().into_luma16();
        assert_eq!(img.dimensions(), (640, 480));
        img.into_raw()
    };
    let auto = complete("auto.png", &["--intrinsics", &k]);
    // NYU's focal length at 640x480 over the model's 96x128 training frames: a factor of 0.2.
    let fifth = complete("fifth.png", &["--scale", "0.2"]);
    let native = complete("native.png", &["--scale", "native"]);
    let no_intrinsics = complete("assumed.png", &[]);
    assert_eq!(auto, fifth, "auto with NYU intrinsics runs at 0.2");
    assert_eq!(
        auto, no_intrinsics,
        "the assumed field of view is the training one here"
    );
    assert_ne!(auto, native);
    // Measured depths come back exactly where they were measured (at full resolution).
    let measured = image::open(&sparse).unwrap().into_luma16().into_raw();
    let kept = measured
        .iter()
        .zip(&auto)
        .filter(|(m, _)| **m > 0)
        .all(|(m, a)| m == a);
    assert!(kept && measured.iter().any(|m| *m > 0));
    let err = fails(
        d,
        &[
            "complete", "--rgb", &rgb, "--sparse", &sparse, "--out", "x.png", "--scale", "huge",
        ],
    );
    assert!(err.contains("--scale") && err.contains("huge"), "{err}");
}

/// The local addresses (`/proc/net/tcp{,6}` hex, e.g. `0100007F:1F90`) of the TCP sockets that
/// process `pid` listens on.
fn listening_addresses(pid: u32) -> Vec<String> {
    let inodes: std::collections::HashSet<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|d| {
            d.flatten()
                .filter_map(|fd| {
                    let link = std::fs::read_link(fd.path()).ok()?;
                    let link = link.to_str()?;
                    Some(
                        link.strip_prefix("socket:[")?
                            .strip_suffix(']')?
                            .to_string(),
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let mut found = Vec::new();
    for table in ["/proc/net/tcp", "/proc/net/tcp6"] {
        let text = std::fs::read_to_string(table).unwrap_or_default();
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            // local_address, state (0A = LISTEN), inode.
            if f.len() > 9 && f[3] == "0A" && inodes.contains(f[9]) {
                found.push(f[1].to_string());
            }
        }
    }
    found
}

/// True for 0.0.0.0 or :: (every interface).
fn is_wildcard(address: &str) -> bool {
    address
        .split(':')
        .next()
        .is_some_and(|ip| ip.chars().all(|c| c == '0'))
}

/// Polls the listening sockets of the processes `pids()` gives until one listens on `port`
/// (or any, for None) or 120 s pass; returns every address seen.
fn group_listeners(pids: impl Fn() -> Vec<u32>, port: Option<u16>) -> Vec<String> {
    let t0 = std::time::Instant::now();
    loop {
        let seen: Vec<String> = pids().into_iter().flat_map(listening_addresses).collect();
        let hit = match port {
            Some(p) => seen.iter().any(|a| a.ends_with(&format!(":{p:04X}"))),
            None => !seen.is_empty(),
        };
        if hit || t0.elapsed().as_secs() > 120 {
            return seen;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

#[test]
fn a_local_group_listens_on_loopback_only() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = train_args(
        &DEPTH,
        "run",
        &["--epochs", "40", "--batch", "2", "--nproc", "2"],
    );
    let mut launcher = Command::new(bin())
        .args(args)
        .current_dir(d)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let parent = launcher.id();
    // Wait until the group trains: the store and Gloo's pairs are listening by then.
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(d.join("run/log.jsonl")).map_or(0, |l| l.lines().count()) < 1 {
        assert!(t0.elapsed().as_secs() < 120, "the group did not start");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let seen = group_listeners(
        || (0..2).filter_map(|r| rank_pid(parent, r)).collect(),
        None,
    );
    launcher.kill().unwrap();
    launcher.wait().unwrap();
    assert!(!seen.is_empty(), "no listening socket found for the ranks");
    assert!(
        !seen.iter().any(|a| is_wildcard(a)),
        "listening on every interface: {seen:?}"
    );
}

#[test]
fn an_env_launched_pair_listens_where_master_addr_says() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut ranks: Vec<std::process::Child> = (0..2)
        .map(|rank| {
            Command::new(bin())
                .args(train_args(
                    &DEPTH,
                    &format!("run{rank}"),
                    &["--epochs", "40", "--batch", "2"],
                ))
                .env("WORLD_SIZE", "2")
                .env("RANK", rank.to_string())
                .env("MASTER_ADDR", "127.0.0.1")
                .env("MASTER_PORT", port.to_string())
                .current_dir(d)
                .stderr(std::process::Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    let pids: Vec<u32> = ranks.iter().map(|c| c.id()).collect();
    let seen = group_listeners(|| pids.clone(), Some(port));
    for r in &mut ranks {
        r.kill().unwrap();
        r.wait().unwrap();
    }
    let store = format!("0100007F:{port:04X}");
    assert!(
        seen.contains(&store),
        "the store is not on 127.0.0.1:{port}: {seen:?}"
    );
    assert!(
        !seen.iter().any(|a| is_wildcard(a)),
        "listening on every interface: {seen:?}"
    );
}

#[test]
fn a_recorded_sequence_projects_and_completes_and_unpaired_frames_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(
        d,
        &[
            "synth",
            "--kind",
            "indoor",
            "--count",
            "3",
            "--seed",
            "4",
            "--size",
            "120x160",
            "--sequence",
            "--out",
            "seq",
        ],
    );
    for f in ["scans.jsonl", "camera_info.yaml", "laser_to_camera.yaml"] {
        assert!(d.join("seq").join(f).is_file(), "{f}");
    }
    let project = |stamp: &str, out: &str| -> Vec<String> {
        [
            "project",
            "--scans",
            "seq/scans.jsonl",
            "--stamp",
            stamp,
            "--camera-info",
            "seq/camera_info.yaml",
            "--transform",
            "seq/laser_to_camera.yaml",
            "--out",
            out,
        ]
        .map(String::from)
        .to_vec()
    };
    let out = ok(d, &project("1000.04", "sparse.png"));
    assert!(out.contains("returns") && out.contains("pixels"), "{out}");
    let sparse = image::open(d.join("sparse.png")).unwrap().into_luma16();
    assert_eq!(sparse.dimensions(), (160, 120));
    assert!(sparse.pixels().filter(|p| p.0[0] > 0).count() > 20);
    // A scan too far in time is refused, naming the gap.
    let err = fails(d, &project("1005", "x.png"));
    assert!(err.contains("no scan within 50 ms"), "{err}");
    // One more image with no scan near it: completed frames are kept, it is reported.
    std::fs::copy(
        d.join("seq/images/1000.000.png"),
        d.join("seq/images/1009.000.png"),
    )
    .unwrap();
    let out = run(
        d,
        &[
            "complete",
            "--sequence",
            "seq",
            "--out",
            "dense",
            "--checkpoint",
            "indoor",
        ],
    );
    assert!(!out.status.success());
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("dense/complete.json")).unwrap()).unwrap();
    assert_eq!(summary["completed"].as_u64(), Some(3), "{summary}");
    let skipped = summary["skipped"].to_string();
    assert!(
        skipped.contains("1009.000") && skipped.contains("no scan within 50 ms"),
        "{skipped}"
    );
    let dense = image::open(d.join("dense/1000.033.png"))
        .unwrap()
        .into_luma16();
    assert_eq!(dense.dimensions(), (160, 120));
    assert!(dense.pixels().all(|p| p.0[0] > 0));
}

#[test]
fn the_uncertainty_stage_trains_the_head_alone_then_calibrates_evaluates_and_completes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = dataset().to_string_lossy().into_owned();
    assert!(
        tiny_train(d, "base", &["--prior", "nearest"])
            .status
            .success()
    );
    let e = fails(d, &["calibrate", "--checkpoint", "base", "--data", &data]);
    assert!(e.contains("no uncertainty head"), "{e}");
    let e = fails(d, &train_args(&["--stage", "uncertainty"], "x", &[]));
    assert!(e.contains("--init MODEL"), "{e}");

    // A head can also train beside the depth in a normal run, from a config.
    std::fs::write(
        d.join("joint.toml"),
        "[model]\nuncertainty = true\nprior = \"nearest\"\n",
    )
    .unwrap();
    assert!(
        tiny_train(d, "joint", &["--config", "joint.toml"])
            .status
            .success()
    );
    let joint = weights(&d.join("joint/last/model.safetensors"));
    assert!(joint.iter().any(|(n, _)| n == "uncertainty.out.weight"));
    let log = std::fs::read_to_string(d.join("joint/log.jsonl")).unwrap();
    assert!(log.contains("\"val_uncertainty\":{"), "{log}");

    let mut recipe = TINY.to_vec();
    recipe.extend(["--epochs", "2", "--stage", "uncertainty", "--init", "base"]);
    ok(d, &train_args(&recipe, "unc", &[]));
    // The trunk is the base model's, bit for bit; the head is new and has learned.
    let before = weights(&d.join("base/best/model.safetensors"));
    let after: std::collections::HashMap<String, depthfuse::tch::Tensor> =
        weights(&d.join("unc/best/model.safetensors"))
            .into_iter()
            .collect();
    for (name, t) in &before {
        assert!(after[name].equal(t), "{name} changed");
    }
    assert_eq!(after.len(), before.len() + 8, "the head's 4 convolutions");
    let out_weight = &after["uncertainty.out.weight"];
    assert!(
        out_weight
            .abs()
            .sum(depthfuse::tch::Kind::Float)
            .double_value(&[])
            > 0.0
    );
    let log = std::fs::read_to_string(d.join("unc/log.jsonl")).unwrap();
    let epoch: serde_json::Value = log
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .find(|v| v["event"] == "epoch")
        .unwrap();
    assert!(
        epoch["val_uncertainty"]["nll"]
            .as_f64()
            .unwrap()
            .is_finite()
    );

    ok(
        d,
        &[
            "calibrate",
            "--checkpoint",
            "unc",
            "--data",
            &data,
            "--sparsifier",
            "dataset,uniform:50",
            "--max-std",
            "0.7",
            "--out",
            "cal",
        ],
    );
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("cal/config.json")).unwrap()).unwrap();
    let cal = &config["calibration"];
    assert_eq!(cal["network"]["quantiles"].as_array().unwrap().len(), 99);
    assert_eq!(cal["max_std"], 0.7);
    assert!(cal["heuristic"]["a"].as_f64().unwrap() > 0.0);

    let printed = ok(
        d,
        &[
            "eval",
            "--checkpoint",
            "cal",
            "--data",
            &data,
            "--sparsifier",
            "dataset",
            "--out",
            "ev",
        ],
    );
    assert!(
        printed.contains("ause_rmse") && printed.contains("heuristic"),
        "{printed}"
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("ev/metrics.json")).unwrap()).unwrap();
    for key in ["uncertainty", "uncertainty_heuristic"] {
        for name in depthfuse::core::uncertainty::UNCERTAINTY_METRIC_NAMES {
            assert!(m[key].get(name).is_some(), "{key}.{name} in metrics.json");
        }
        let cov90 = m[key]["cov90"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&cov90));
        assert_eq!(m[key]["max_std"], 0.7);
    }
    assert!(d.join("ev/sparsification.png").is_file() && d.join("ev/reliability.png").is_file());
    let csv = std::fs::read_to_string(d.join("ev/per_image.csv")).unwrap();
    assert!(
        csv.lines().next().unwrap().ends_with("heuristic_kept_rmse"),
        "{csv}"
    );

    // One frame: the depth, its standard deviation, and the depth kept under a threshold.
    let (rgb, sparse) = odd_frame(d, 70, 45);
    let complete = |out: &str, extra: &[&str]| {
        let mut args = vec![
            "complete",
            "--checkpoint",
            "cal",
            "--rgb",
            &rgb,
            "--sparse",
            &sparse,
        ];
        args.extend(["--out", out]);
        args.extend(extra);
        ok(d, &args)
    };
    complete(
        "depth.png",
        &["--uncertainty", "std.png", "--color", "depth_color.png"],
    );
    let read = |name: &str| depthfuse::core::DepthMap::read_png16(&d.join(name)).unwrap();
    let (depth, std) = (read("depth.png"), read("std.png"));
    assert_eq!((std.width(), std.height()), (70, 45));
    assert!(std.data().iter().all(|&s| s > 0.0));
    assert!(d.join("std_color.png").is_file());
    complete("all.png", &["--max-std", "1000"]);
    assert_eq!(read("all.png"), depth);
    // Halfway up the map's standard deviations: the pixels above are 0, the others kept.
    let mut sorted = std.data().to_vec();
    sorted.sort_by(f32::total_cmp);
    let mid = sorted[sorted.len() / 2];
    complete("half.png", &["--max-std", &mid.to_string()]);
    let half = read("half.png");
    for ((h, d), s) in half.data().iter().zip(depth.data()).zip(std.data()) {
        // PNG16 rounds to 1/256 m: compare with a margin of one step at the threshold.
        if *s < mid - 1.0 / 256.0 {
            assert_eq!(h, d);
        } else if *s > mid + 1.0 / 256.0 {
            assert_eq!(*h, 0.0);
        }
    }
    let e = fails(
        d,
        &[
            "complete",
            "--checkpoint",
            "base",
            "--rgb",
            &rgb,
            "--sparse",
            &sparse,
            "--out",
            "x.png",
            "--uncertainty",
            "s.png",
        ],
    );
    assert!(e.contains("no uncertainty head"), "{e}");
    let e = fails(
        d,
        &[
            "complete",
            "--checkpoint",
            "cal",
            "--rgb",
            &rgb,
            "--sparse",
            &sparse,
            "--out",
            "x.png",
            "--max-std=-1",
        ],
    );
    assert!(e.contains("--max-std -1"), "{e}");
}

#[test]
fn train_init_trains_on_from_every_tensor_of_a_model_with_its_network() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert!(
        tiny_train(d, "base", &["--prior", "nearest"])
            .status
            .success()
    );
    // No --prior here: the network (prior included) is the model's.
    let out = run(
        d,
        &train_args(&TINY, "more", &["--epochs", "1", "--init", "base"]),
    );
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("training on from") && err.contains("base"),
        "{err}"
    );
    let copied: usize = err
        .lines()
        .find_map(|l| {
            l.strip_prefix("initialised ")?
                .split(' ')
                .next()?
                .parse()
                .ok()
        })
        .unwrap_or(0);
    assert!(copied > 10, "{err}");
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("more/last/config.json")).unwrap()).unwrap();
    assert_eq!(config["prior"], "nearest", "{config}");
    let e = fails(
        d,
        &train_args(&TINY, "x", &["--init", "base", "--stage", "fusion"]),
    );
    assert!(e.contains("--init applies to"), "{e}");
}

#[test]
fn the_binary_does_not_load_cuda_until_a_cuda_device_is_asked_for() {
    // libtorch's CUDA part (and CUDA's libraries behind it) is opened on request only: it is no
    // dependency of the binary, and `--device cuda` reaches the CUDA check, not a missing backend.
    let ldd = Command::new("ldd").arg(bin()).output().expect("ldd runs");
    let libs = String::from_utf8_lossy(&ldd.stdout);
    assert!(libs.contains("libtorch_cpu.so"), "{libs}");
    assert!(
        !libs.contains("libtorch_cuda.so") && !libs.contains("libcublas"),
        "{libs}"
    );
    let dir = tempfile::tempdir().unwrap();
    // Without a GPU the device check refuses it; with one, the missing file does.
    let args = [
        "complete", "--device", "cuda", "--rgb", "none.png", "--sparse", "none.png", "--out",
        "x.png",
    ];
    let err = fails(dir.path(), &args);
    assert!(
        err.contains("CUDA device not available") || err.contains("none.png"),
        "{err}"
    );
}
