//! A short round of the reader fuzzer (`depthfuse::fuzz`; the long run is
//! `cargo run --release --example fuzz`), and one regression test per defect it found.

use depthfuse::core::data::Dataset;
use depthfuse::core::data::sparsify::Sparsifier;
use depthfuse::core::{DepthMap, Rng};
use depthfuse::fuzz::{Options, PeakAlloc, fix_png_crcs, run};
use depthfuse::model::checkpoint::Network;
use depthfuse::model::{ModelConfig, Preset, Variant};
use depthfuse::tch::{Device, Kind, Tensor};
use std::path::Path;

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

#[test]
fn every_reader_survives_a_short_fuzz_round() {
    let opts = Options {
        iters: 60,
        seed: 11,
        only: None,
        crash_dir: None,
    };
    let report = run(&opts, &|_| {}).unwrap();
    eprintln!("{}", report.table());
    assert_eq!(report.targets.len(), 18);
    for t in &report.targets {
        assert_eq!(
            t.first_seed_rejected, None,
            "{}: its valid seed was refused",
            t.name
        );
        assert!(t.findings.is_empty(), "{}: {:?}", t.name, t.findings);
        // The mutants reach both outcomes: the harness is neither refusing nor accepting all.
        assert!(
            t.accepted > 0 && t.rejected > 0,
            "{}: {} accepted, {} rejected",
            t.name,
            t.accepted,
            t.rejected
        );
        assert!(t.largest_alloc > 0, "the allocator records");
    }
}

#[test]
fn unknown_fuzz_targets_are_named() {
    let opts = Options {
        iters: 0,
        seed: 0,
        only: Some(vec!["gif".into()]),
        crash_dir: None,
    };
    let err = run(&opts, &|_| {}).unwrap_err().to_string();
    assert!(err.contains("`gif`") && err.contains("png16"), "{err}");
}

fn assert_names(err: &str, path: &Path, what: &str) {
    assert!(
        err.contains(&*path.to_string_lossy()),
        "does not name {}: {err}",
        path.display()
    );
    assert!(err.contains(what), "does not say `{what}`: {err}");
}

/// Found: a PNG header can declare sizes the decoder would allocate for before reading data.
#[test]
fn png_headers_declaring_huge_sizes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.png");
    DepthMap::new(1, 1, vec![2.0])
        .unwrap()
        .write_png16(&path)
        .unwrap();
    let mut b = std::fs::read(&path).unwrap();
    b[16..20].copy_from_slice(&100_000u32.to_be_bytes());
    b[20..24].copy_from_slice(&100_000u32.to_be_bytes());
    fix_png_crcs(&mut b);
    std::fs::write(&path, &b).unwrap();
    let err = DepthMap::read_png16(&path).unwrap_err().to_string();
    assert_names(&err, &path, "limit");
}

/// Found: an h5 frame could declare 3 x 100000 x 100000 pixels (read_raw tried to allocate
/// 40 GB) or 0 x 0.
#[test]
fn h5_frames_declaring_huge_or_empty_sizes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    for (i, side) in [100_000usize, 0].into_iter().enumerate() {
        let path = dir.path().join(format!("{i}.h5"));
        let f = hdf5::File::create(&path).unwrap();
        let chunk = [1, 16.min(side.max(1)), 16.min(side.max(1))];
        let rgb = f.new_dataset::<u8>().shape([3, side, side]);
        if side > 0 { rgb.chunk(chunk) } else { rgb }
            .create("rgb")
            .unwrap();
        let depth = f.new_dataset::<f32>().shape([side, side]);
        if side > 0 {
            depth.chunk([chunk[1], chunk[2]])
        } else {
            depth
        }
        .create("depth")
        .unwrap();
        f.close().unwrap();
        let err = depthfuse::core::data::nyu::read_h5(&path)
            .unwrap_err()
            .to_string();
        assert_names(&err, &path, "declares");
    }
}

/// Found: `inf` (and, in calibration files, NaN) passed as a camera parameter.
#[test]
fn intrinsics_with_inf_or_nan_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let k = dir.path().join("k.txt");
    std::fs::write(&k, "518.8 0 inf 0 519.4 253.7 0 0 1").unwrap();
    let err = depthfuse::core::data::read_intrinsics_txt(&k)
        .unwrap_err()
        .to_string();
    assert_names(&err, &k, "finite");
    let calib = dir.path().join("calib_cam_to_cam.txt");
    std::fs::write(
        &calib,
        "P_rect_02: NaN 0 609.5 44.8 0 721.5 172.8 0.2 0 0 1 0.003\n",
    )
    .unwrap();
    let err = depthfuse::core::data::kitti::read_calib_cam_to_cam(&calib, "02")
        .unwrap_err()
        .to_string();
    assert_names(&err, &calib, "finite");
}

/// Found: a config file's invalid value (batch 0, a kernel of 0, a patch of 10^11, resnet
/// 2^32) was accepted by the reader, or refused without naming the file; the patch then
/// overflowed libtorch's int in the forward pass (a panic).
#[test]
fn invalid_configs_are_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let toml = dir.path().join("train.toml");
    std::fs::write(&toml, "batch = 0\n").unwrap();
    let err = depthfuse::train::resolve_config(Some(&toml), &Default::default())
        .unwrap_err()
        .to_string();
    assert_names(&err, &toml, "batch");
    std::fs::write(&toml, "[optimizer]\nlr = nan\n").unwrap();
    let err = depthfuse::train::resolve_config(Some(&toml), &Default::default())
        .unwrap_err()
        .to_string();
    assert_names(&err, &toml, "optimizer.lr");
    for (field, value) in [("patch", "99999999999"), ("channels", "0")] {
        let mut cfg =
            serde_json::to_value(ModelConfig::preset(Preset::Tiny, Variant::Inductive)).unwrap();
        cfg["fusion"][field] = serde_json::from_str(value).unwrap();
        std::fs::write(dir.path().join("config.json"), cfg.to_string()).unwrap();
        let err = Network::read_config(dir.path()).unwrap_err().to_string();
        assert_names(
            &err,
            &dir.path().join("config.json"),
            &format!("fusion.{field}"),
        );
    }
}

/// Found: `lines:N` built a list of N rows before using at most the image's height.
#[test]
fn a_huge_line_count_takes_every_row_without_allocating_them() {
    let cfg = depthfuse::core::synth::SynthConfig::new(
        depthfuse::core::synth::SceneKind::Indoor,
        16,
        12,
        1,
    );
    let sample = depthfuse::core::synth::render(&cfg, 0);
    let apply = |spec: &str| {
        Sparsifier::parse(spec)
            .unwrap()
            .apply(&sample, &mut Rng::new(1))
            .unwrap()
    };
    assert_eq!(apply("lines:18446744073709551615"), apply("lines:12"));
}

/// A tiny network saved as a training checkpoint (two frames of one step, so BatchNorm's
/// running statistics are finite).
fn tiny_checkpoint(dir: &Path) -> Network {
    depthfuse::tch::manual_seed(0);
    let c = Network::new(
        &ModelConfig::preset(Preset::Tiny, Variant::Inductive),
        Device::Cpu,
    )
    .unwrap();
    let mut opt = depthfuse::optim::Optimizer::new(&c.vs, adam());
    let rgb = Tensor::rand([2, 3, 12, 16], (Kind::Float, Device::Cpu));
    let sparse = (Tensor::rand([2, 1, 12, 16], (Kind::Float, Device::Cpu)) * 4.0).relu();
    let loss = depthfuse::train::masked_l1(&c.forward(&rgb, &sparse, true), &(&sparse + 1.0));
    opt.backward_step(&loss, 1e-3);
    depthfuse::model::checkpoint::save_training(
        dir,
        &c,
        Some(&opt),
        &depthfuse::train::TrainState::default(),
    )
    .unwrap();
    c
}

fn adam() -> depthfuse::optim::OptimizerConfig {
    depthfuse::optim::OptimizerConfig {
        kind: depthfuse::optim::OptimizerKind::Adam,
        ..Default::default()
    }
}

/// Found by review of what the fuzzer accepted: a checkpoint with NaN weights, weights of
/// another kind, or an optimizer state of another shape loaded silently (tch's loader converts
/// kinds and broadcasts shapes); the network then computed NaN or panicked at the next step.
#[test]
fn checkpoints_with_nan_weights_or_mismatched_state_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("last");
    let c = tiny_checkpoint(&ck);
    let weights = ck.join("model.safetensors");
    let original = Tensor::read_safetensors(&weights).unwrap();
    let rewrite = |path: &Path, edit: &dyn Fn(&str, &Tensor) -> Tensor| {
        let edited: Vec<(String, Tensor)> = Tensor::read_safetensors(path)
            .unwrap()
            .into_iter()
            .map(|(n, t)| {
                let e = edit(&n, &t);
                (n, e)
            })
            .collect();
        Tensor::write_safetensors(&edited, path).unwrap();
    };
    let victim = "fusion.demonstration.0.conv1.weight";
    assert!(original.iter().any(|(n, _)| n == victim));
    for (why, edit) in [
        (
            "NaN",
            Box::new(|t: &Tensor| t.fill(f64::NAN)) as Box<dyn Fn(&Tensor) -> Tensor>,
        ),
        // fp16, as shipped models hold their weights.
        (
            "NaN",
            Box::new(|t: &Tensor| t.to_kind(Kind::Half).fill(f64::INFINITY)),
        ),
        ("Int", Box::new(|t: &Tensor| t.to_kind(Kind::Int))),
        ("shape", Box::new(|t: &Tensor| t.flatten(0, -1))),
    ] {
        rewrite(&weights, &|n, t| {
            if n == victim {
                edit(t)
            } else {
                t.shallow_clone()
            }
        });
        let err = Network::load(&ck, Device::Cpu)
            .err()
            .expect("refused")
            .to_string();
        assert_names(&err, &weights, victim);
        assert!(err.contains(why), "{err}");
        Tensor::write_safetensors(&original, &weights).unwrap();
    }
    assert!(Network::load(&ck, Device::Cpu).is_ok());

    let opt_path = ck.join("optimizer.safetensors");
    let mut opt = depthfuse::optim::Optimizer::new(&c.vs, adam());
    opt.load(&opt_path).unwrap();
    rewrite(&opt_path, &|n, t| {
        if n.ends_with(".m") {
            t.flatten(0, -1).narrow(0, 0, 1)
        } else {
            t.shallow_clone()
        }
    });
    let err = opt.load(&opt_path).unwrap_err().to_string();
    assert_names(&err, &opt_path, "variable");
    rewrite(&opt_path, &|n, t| {
        if n == "__steps" {
            t.reshape([1, 1]).repeat([2, 1])
        } else {
            t.shallow_clone()
        }
    });
    assert!(opt.load(&opt_path).is_err());
}

/// Numeric faults, as training meets them: a NaN in the gradients with a finite loss is seen
/// by the check that guards a saved step; NaN and infinite depths in an input frame are masked
/// (set to 0, counted) by the readers.
#[test]
fn nan_gradients_are_detected_and_nan_input_depth_is_masked() {
    let vs = depthfuse::tch::nn::VarStore::new(Device::Cpu);
    let w = vs
        .root()
        .var("w", &[2], depthfuse::tch::nn::Init::Const(0.0));
    let mut opt = depthfuse::optim::Optimizer::new(&vs, adam());
    // d/dw sqrt(w) at 0 is infinite; the loss itself is 0.
    let loss = w.sqrt().sum(Kind::Float);
    assert_eq!(loss.double_value(&[]), 0.0);
    opt.backward(&loss);
    assert!(!opt.gradients_finite());
    opt.backward(&(&w * 2.0).sum(Kind::Float));
    assert!(opt.gradients_finite());

    let dir = tempfile::tempdir().unwrap();
    let rgb = depthfuse::core::Rgb::zeros(4, 2);
    let depth = DepthMap::new(
        4,
        2,
        vec![1.0, f32::NAN, f32::INFINITY, -2.0, 3.0, 0.0, 4.0, 5.0],
    )
    .unwrap();
    let frame = dir.path().join("train/scene/00001.h5");
    std::fs::create_dir_all(frame.parent().unwrap()).unwrap();
    depthfuse::core::data::nyu::write_h5(&frame, &rgb, &depth).unwrap();
    let ds =
        depthfuse::core::data::NyuDataset::open(dir.path(), depthfuse::core::data::Split::Train)
            .unwrap();
    let s = ds.get(0).unwrap();
    assert_eq!(s.depth.data(), vec![1.0, 0.0, 0.0, 0.0, 3.0, 0.0, 4.0, 5.0]);
    assert_eq!(ds.invalid_depth_count(), 3);
    assert!(
        ds.describe()
            .contains("3 NaN/negative depth values set to 0"),
        "{}",
        ds.describe()
    );
}

/// Found by the fuzzer (mcap-bag): in an uncompressed chunk, a record longer than what is left
/// of its chunk made the mcap crate's reader subtract with overflow (a panic in debug builds).
/// It is reported as damage naming the file.
#[test]
fn a_record_longer_than_its_uncompressed_chunk_is_damage_not_a_panic() {
    use depthfuse::core::robot::bag::{BagWriter, read_topic};
    use depthfuse::core::robot::ros::{self, Header, MsgType, Stamp};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("chunk.mcap");
    let mut bag = BagWriter::with_compression(&path, false).unwrap();
    let header = Header {
        stamp: Stamp { sec: 1, nanosec: 0 },
        frame_id: "cam".into(),
    };
    let img = ros::Image::from_rgb(header, &depthfuse::core::Rgb::zeros(4, 3));
    bag.write(
        "/cam/image_raw",
        MsgType::Image,
        1,
        &ros::encode_image(&img),
    )
    .unwrap();
    bag.finish().unwrap();
    let mut bytes = std::fs::read(&path).unwrap();
    // The message record inside the chunk (opcode 0x05, u64 length, u16 channel, u32 sequence,
    // u64 log time = 1): its length made far longer than the chunk.
    let u64_at = |b: &[u8], i: usize| u64::from_le_bytes(b[i..i + 8].try_into().unwrap());
    let at = (8..bytes.len() - 40)
        .find(|&i| {
            bytes[i] == 0x05
                && (50..4096).contains(&u64_at(&bytes, i + 1))
                && u64_at(&bytes, i + 15) == 1
        })
        .expect("a message record");
    // Past the chunk's end but inside the file.
    let len = (bytes.len() - at - 9 - 16) as u64;
    bytes[at + 1..at + 9].copy_from_slice(&len.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let e = read_topic(&path, "/cam/image_raw").unwrap_err().to_string();
    assert!(e.contains("chunk.mcap"), "{e}");
}
