//! `depthfuse export --format torchscript` end to end: the shipped `indoor` model traced at its
//! training size and at a real frame's size, run in libtorch, in PyTorch (torch.jit.load) and,
//! converted by scripts/to_onnx.py, in onnxruntime, and replayed op by op in eager PyTorch (the
//! port scripts/torch_compare.py times against torch.compile), each compared with the Rust
//! network's own forward pass on a synthetic frame and its LIDAR points. Also every variant's traced depth
//! path against its network, the tensor-operation nearest fill against the CPU one, the
//! default (shipped, fp16) export unchanged, and a missing checkpoint's error.
//!
//! The Python side needs the venv `make setup` builds (torch, onnx, onnxruntime).

use depthfuse::convert::{depth_tensor, rgb_tensor};
use depthfuse::core::Size;
use depthfuse::core::synth::{SceneKind, SynthConfig, try_render};
use depthfuse::infer::export::export_torchscript;
use depthfuse::infer::registry::resolve_checkpoint;
use depthfuse::model::checkpoint::Network;
use depthfuse::model::{DepthNorm, ModelConfig, Preset, Prior, Variant, prior};
use depthfuse::tch::{CModule, Device, IValue, Kind, Tensor};
use std::path::Path;
use std::process::{Command, Output};

/// The largest |difference| allowed between an exported module's depth and the network's, metres.
const TOLERANCE: f32 = 1e-3;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A scratch folder removed when dropped, also when the test fails.
fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("depthfuse-export-{name}-"))
        .tempdir()
        .unwrap()
}

fn show(what: &str, out: &Output) {
    eprintln!(
        "$ {what}\n--- stdout\n{}--- stderr\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn depthfuse(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_depthfuse"))
        .args(args)
        .output()
        .expect("binary runs");
    show(&format!("depthfuse {}", args.join(" ")), &out);
    assert!(
        !String::from_utf8_lossy(&out.stderr).contains("panicked"),
        "a panic instead of an error"
    );
    out
}

/// scripts/to_onnx.py with the venv's Python.
fn to_onnx(args: &[&str]) {
    let python = root().join(".venv/bin/python");
    let out = Command::new(&python)
        .arg(root().join("scripts/to_onnx.py"))
        .args(args)
        .env("PYTHONWARNINGS", "ignore")
        .output()
        .unwrap_or_else(|e| panic!("{}: {e} (run `make setup`)", python.display()));
    show(&format!("to_onnx.py {}", args.join(" ")), &out);
    assert!(
        out.status.success(),
        "to_onnx.py failed (run `make setup` for torch, onnx and onnxruntime)"
    );
}

fn write_f32(path: &Path, values: &[f32]) {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

fn read_f32(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

fn values(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.to_kind(Kind::Float).contiguous().view([-1])).unwrap()
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "outputs of different sizes");
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(
            0.0,
            |m, d| if d.is_nan() { f32::INFINITY } else { m.max(d) },
        )
}

/// A synthetic room at `size` with its planar LIDAR's points: rgb (1, 3, H, W), sparse
/// (1, 1, H, W).
fn frame(size: Size, index: usize) -> (Tensor, Tensor) {
    let f = try_render(
        &SynthConfig::new(SceneKind::Indoor, size.width, size.height, 11),
        index,
    )
    .unwrap();
    let sparse = f
        .sparse
        .as_ref()
        .expect("synthetic frames carry their LIDAR");
    assert!(sparse.count_valid() > 20, "a frame with LIDAR points");
    (
        rgb_tensor(&f.rgb).unsqueeze(0),
        depth_tensor(sparse).unsqueeze(0),
    )
}

fn module_forward(module: &CModule, rgb: &Tensor, sparse: &Tensor) -> Tensor {
    let out = module
        .forward_is(&[
            IValue::Tensor(rgb.shallow_clone()),
            IValue::Tensor(sparse.shallow_clone()),
        ])
        .unwrap();
    match out {
        IValue::Tensor(t) => t,
        other => panic!("the module returned {other:?}, not a tensor"),
    }
}

#[test]
fn the_shipped_indoor_model_runs_the_same_in_libtorch_pytorch_and_onnxruntime() {
    let tmp = temp_dir("indoor");
    let dir = tmp.path();
    let net = Network::load(
        &resolve_checkpoint(Path::new("indoor")).unwrap(),
        Device::Cpu,
    )
    .unwrap();
    let camera = net.model.config.camera.as_ref().unwrap();
    assert_eq!((camera.height, camera.width), (96, 128));
    let mut report = Vec::new();
    // The training size (the default) and a real frame's.
    for (size, flag) in [
        (Size::new(96, 128), None),
        (Size::new(240, 320), Some("240x320")),
    ] {
        let tag = format!("{}x{}", size.height, size.width);
        let pt = dir.join(format!("indoor_{tag}.pt"));
        let pt_s = pt.to_str().unwrap();
        let mut args = vec![
            "export",
            "--checkpoint",
            "indoor",
            "--format",
            "torchscript",
        ];
        if let Some(s) = flag {
            args.extend(["--size", s]);
        }
        args.extend(["--out", pt_s]);
        let out = depthfuse(&args);
        assert!(out.status.success(), "export failed");
        let stdout = String::from_utf8_lossy(&out.stdout);
        let (h, w) = (size.height, size.width);
        for want in [
            format!("at {tag} HxW"),
            format!("rgb (1, 3, {h}, {w})"),
            format!("sparse (1, 1, {h}, {w})"),
            format!("depth (1, 1, {h}, {w})"),
            "uncertainty head".to_string(),
        ] {
            assert!(
                stdout.contains(&want),
                "the report lacks `{want}`: {stdout}"
            );
        }
        assert!(pt.is_file());
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().starts_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");

        let (rgb, sparse) = frame(size, 2);
        let reference = values(&depthfuse::tch::no_grad(|| {
            net.forward(&rgb, &sparse, false)
        }));
        assert!(reference.iter().all(|d| d.is_finite() && *d > 0.0));
        let module = CModule::load(&pt).unwrap();
        let libtorch = values(&depthfuse::tch::no_grad(|| {
            module_forward(&module, &rgb, &sparse)
        }));

        let onnx = dir.join(format!("indoor_{tag}.onnx"));
        let onnx_s = onnx.to_str().unwrap();
        to_onnx(&[pt_s, onnx_s]);
        let (rgb_f, sparse_f) = (
            dir.join(format!("rgb_{tag}.f32")),
            dir.join(format!("sparse_{tag}.f32")),
        );
        write_f32(&rgb_f, &values(&rgb));
        write_f32(&sparse_f, &values(&sparse));
        let outs = dir.join(format!("out_{tag}"));
        to_onnx(&[
            "check",
            pt_s,
            onnx_s,
            "--rgb",
            rgb_f.to_str().unwrap(),
            "--sparse",
            sparse_f.to_str().unwrap(),
            "--out",
            outs.to_str().unwrap(),
        ]);
        let pytorch = read_f32(&outs.join("torchscript.f32"));
        let onnxruntime = read_f32(&outs.join("onnx.f32"));
        // The benchmarks' PyTorch port: the graph replayed op by op in eager PyTorch.
        let replayed = dir.join(format!("replay_{tag}.f32"));
        let out = Command::new(root().join(".venv/bin/python"))
            .arg(root().join("scripts/torch_compare.py"))
            .args([pt_s, "--inputs"])
            .args([&rgb_f, &sparse_f])
            .arg("--out")
            .arg(&replayed)
            .output()
            .unwrap();
        show("torch_compare.py --inputs", &out);
        assert!(out.status.success(), "torch_compare.py --inputs failed");
        let replay = read_f32(&replayed);
        let diffs = [
            ("libtorch", max_diff(&libtorch, &reference)),
            ("pytorch", max_diff(&pytorch, &reference)),
            ("onnxruntime", max_diff(&onnxruntime, &reference)),
            ("pytorch replay", max_diff(&replay, &reference)),
        ];
        let (lo, hi) = reference
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &d| (a.min(d), b.max(d)));
        eprintln!(
            "{tag}: depth {lo:.3}..{hi:.3} m; max |difference| from Network::forward: {diffs:?}"
        );
        report.push(format!("{tag}: {diffs:?}"));
        for (engine, d) in diffs {
            assert!(
                d <= TOLERANCE,
                "{engine} at {tag}: max |difference| {d} m from the network's depth (over {TOLERANCE})"
            );
        }
    }
    eprintln!("max |difference| (metres): {}", report.join("; "));
}

/// `ModelConfig` of `variant` (Tiny preset) with the given prior and normalisation.
fn tiny(variant: Variant, prior: Prior, norm: DepthNorm, uncertainty: bool) -> ModelConfig {
    let mut c = ModelConfig::preset(Preset::Tiny, variant);
    c.prior = prior;
    c.depth_norm = norm;
    c.uncertainty = uncertainty;
    c
}

/// A network of `config` with every weight moved off its initialisation (the heads start at 0,
/// which would make every variant's output its prior), saved to and loaded from `dir` as a
/// checkpoint.
fn perturbed(config: &ModelConfig, dir: &Path) -> Network {
    depthfuse::tch::manual_seed(3);
    let net = Network::new(config, Device::Cpu).unwrap();
    depthfuse::tch::no_grad(|| {
        for (name, mut v) in net.vs.variables() {
            if name.ends_with("running_var") {
                let _ = v.copy_(&(v.rand_like() + 0.5));
            } else {
                let _ = v.g_add_(&(v.randn_like() * 0.05));
            }
        }
    });
    net.save(dir).unwrap();
    Network::load(dir, Device::Cpu).unwrap()
}

#[test]
fn every_variant_traces_to_its_networks_depth() {
    let tmp = temp_dir("variants");
    let dir = tmp.path();
    let size = Size::new(48, 64);
    let inputs = [frame(size, 0), frame(size, 5)];
    let mut configs = Vec::new();
    for variant in Variant::ALL {
        configs.push(tiny(variant, Prior::None, DepthNorm::Fixed, false));
        if variant != Variant::Rgb {
            let head = variant != Variant::EarlyMa;
            configs.push(tiny(variant, Prior::Nearest, DepthNorm::Observed, head));
        }
    }
    // The ImageNet-trained encoder's network too (its input normalisation differs).
    let mut lite0 = tiny(
        Variant::Inductive,
        Prior::Nearest,
        DepthNorm::Observed,
        true,
    );
    lite0.context.encoder = depthfuse::model::Encoder::EfficientnetLite0;
    configs.push(lite0);
    for (i, config) in configs.iter().enumerate() {
        let what = format!(
            "{} prior={:?} norm={:?}",
            config.variant, config.prior, config.depth_norm
        );
        let ckpt = dir.join(format!("net{i}"));
        let net = perturbed(config, &ckpt);
        let pt = dir.join(format!("net{i}.pt"));
        let e = export_torchscript(&ckpt, Some(size), &pt).unwrap();
        assert_eq!(e.dropped_uncertainty, config.uncertainty);
        let module = CModule::load(&pt).unwrap();
        for (rgb, sparse) in &inputs {
            let reference = values(&depthfuse::tch::no_grad(|| net.forward(rgb, sparse, false)));
            let traced = values(&depthfuse::tch::no_grad(|| {
                module_forward(&module, rgb, sparse)
            }));
            let scale = reference.iter().fold(1f32, |m, d| m.max(d.abs()));
            let d_traced = max_diff(&traced, &reference);
            eprintln!("{what}: max |difference| {d_traced:.2e} (traced)");
            assert!(
                d_traced <= 1e-5 * scale,
                "{what}: {d_traced} from the network's depth (up to {scale})"
            );
        }
    }
}

#[test]
fn the_tensor_nearest_fill_is_the_cpu_fill() {
    depthfuse::tch::manual_seed(1);
    for (h, w, density) in [
        (1, 1, 1.0),
        (7, 5, 0.1),
        (11, 13, 0.02),
        (24, 32, 0.3),
        (9, 40, 0.9),
    ] {
        // Quantised depths and a sparse grid make ties in distance and in value likely; one
        // image without any point, and non-finite values that do not count.
        let keep = Tensor::rand([3, 1, h, w], (Kind::Float, Device::Cpu)).lt(density);
        let depth = (Tensor::randint(20, [3, 1, h, w], (Kind::Float, Device::Cpu)) + 1.0) * 0.5;
        let sparse = depth * keep.to_kind(Kind::Float);
        let _ = sparse.get(1).fill_(0.0);
        if h * w > 4 {
            let flat = sparse.view([-1]);
            let _ = flat.get(0).fill_(f64::NAN);
            let _ = flat.get(1).fill_(f64::INFINITY);
            let _ = flat.get(2).fill_(-3.0);
        }
        let cpu = values(&prior::nearest_fill(&sparse));
        let tensor = values(&prior::nearest_fill_traceable(&sparse));
        assert_eq!(
            cpu.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            tensor.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "{h}x{w} at density {density}"
        );
    }
}

#[test]
fn the_default_export_still_writes_a_shipped_model() {
    let tmp = temp_dir("shipped");
    let dir = tmp.path();
    let out = dir.join("indoor");
    let out_s = out.to_str().unwrap();
    let o = depthfuse(&["export", "--checkpoint", "indoor", "--out", out_s]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("fp16 weights"));
    let net = Network::load(&out, Device::Cpu).unwrap();
    assert_eq!(net.model.config.variant, Variant::Inductive);
    // --size belongs to the TorchScript export.
    let o = depthfuse(&[
        "export",
        "--checkpoint",
        "indoor",
        "--size",
        "96x128",
        "--out",
        out_s,
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--size"));
}

#[test]
fn exporting_a_missing_checkpoint_names_it() {
    let tmp = temp_dir("missing");
    let dir = tmp.path();
    let missing = dir.join("no-such-run");
    let pt = dir.join("model.pt");
    let err = export_torchscript(&missing, None, &pt)
        .unwrap_err()
        .to_string();
    assert!(err.contains(&missing.display().to_string()), "{err}");
    let o = depthfuse(&[
        "export",
        "--checkpoint",
        missing.to_str().unwrap(),
        "--format",
        "torchscript",
        "--out",
        pt.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains(&missing.display().to_string()), "{stderr}");
    assert!(!pt.exists(), "nothing written");
    // A bad size is an error too, before anything is written.
    let o = depthfuse(&[
        "export",
        "--checkpoint",
        "indoor",
        "--format",
        "torchscript",
        "--size",
        "0x128",
        "--out",
        pt.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(!pt.exists());
}
