//! `depthfuse bench`: speed tables (not tests). Network forward and training step per variant,
//! the data loader with the NYU train transform, the scene generator and the endless synthetic
//! loader, one camera frame completed end to end, and the live ROS 2 node (`ros`).

mod ros;

use depthfuse::error::Result;
use depthfuse::infer::Completer;
use depthfuse::loader::Pipeline;
use depthfuse::model::checkpoint::Network;
use depthfuse::model::{ModelConfig, Preset, Variant, parameter_count};
use depthfuse::optim::{Optimizer, OptimizerConfig};
use depthfuse::precision::Precision;
use depthfuse::train::masked_l1;
use depthfuse_core::data::Split;
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::data::transform::{CropAnchor, TransformConfig};
use depthfuse_core::synth::{SceneKind, SynthConfig};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

/// What to measure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// Forward pass of every variant.
    Model,
    /// One training step (forward, backward, update).
    Train,
    /// Loader samples/s with the NYU train transform, against the training step's consumption.
    Loader,
    /// Synthetic frames/s, and the endless training loader (`synth:KIND` data).
    Synth,
    /// One camera frame completed end to end with a shipped model (read PNGs, the network at its
    /// training scale, guided upsampling, write the PNG): rooms at 640x480, streets at 1242x375.
    Complete,
    /// The live ROS 2 node (`depthfuse ros`) fed over DDS by a 640x480 camera at 30 Hz and a
    /// LIDAR at 15 Hz in real time: frames completed per second, dropped, latency.
    Ros,
    /// Everything.
    All,
}

/// Median seconds of `reps` calls of `f`, after `warmup` calls (the median shrugs off a stray
/// slow call, which a mean of so few does not).
fn time_it(warmup: usize, reps: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..warmup {
        f();
    }
    let mut times: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

/// Profiles 3 more calls of `f` (after the timing's warm-up) when `dir` is set: prints the
/// operators with the most self time and writes `dir/<label>.trace.json` (Chrome trace) and
/// `dir/<label>.ops.csv` (self time per operator and input shapes, per call).
fn profile_row(dir: Option<&Path>, label: &str, mut f: impl FnMut()) -> Result<()> {
    let Some(dir) = dir else { return Ok(()) };
    const REPS: usize = 3;
    let trace = dir.join(format!("{label}.trace.json"));
    // Written beside its final name, then renamed: a stopped run leaves no half trace.
    let partial = dir.join(format!("{label}.trace.json.tmp"));
    let t = Instant::now();
    let ((), events) = depthfuse::profile::profile(Some(&partial), || {
        for _ in 0..REPS {
            f();
        }
    })?;
    let total = t.elapsed().as_nanos() as u64;
    std::fs::rename(&partial, &trace).map_err(|e| {
        depthfuse::Error::Invalid(format!("the profiler's trace {}: {e}", partial.display()))
    })?;
    let by_shape = depthfuse::profile::self_times(&events, true);
    let mut csv = String::from("operator,input_shapes,calls_per_step,self_ms_per_step\n");
    for r in &by_shape {
        csv.push_str(&format!(
            "{},\"{}\",{},{:.4}\n",
            r.name,
            r.shapes,
            r.calls as f64 / REPS as f64,
            r.self_ns as f64 / 1e6 / REPS as f64
        ));
    }
    let csv_path = dir.join(format!("{label}.ops.csv"));
    depthfuse_core::image::write_atomic(&csv_path, csv.as_bytes())?;
    println!(
        "\n### profile: {label} ({:.1} ms per call under the profiler; {} and {})\n{}",
        total as f64 / 1e6 / REPS as f64,
        trace.display(),
        csv_path.display(),
        depthfuse::profile::table(
            &depthfuse::profile::self_times(&events, false),
            total,
            REPS,
            12
        )
    );
    Ok(())
}

/// Which rows to run: every filter that is set must match.
#[derive(Clone, Debug, Default)]
pub struct Filter {
    /// Only this variant.
    pub variant: Option<Variant>,
    /// Only this preset.
    pub preset: Option<Preset>,
    /// Only this input size.
    pub size: Option<depthfuse_core::Size>,
    /// `complete` with this model alone (a shipped model's name or a checkpoint folder).
    pub model: Option<std::path::PathBuf>,
}

impl Filter {
    fn keeps(&self, variant: Variant, preset: Preset, size: (i64, i64)) -> bool {
        self.variant.is_none_or(|v| v == variant)
            && self.preset.is_none_or(|p| p == preset)
            && self
                .size
                .is_none_or(|s| (s.height as i64, s.width as i64) == size)
    }
}

/// Seconds per training step of `variant` (`preset`) at batch `batch`, `h` x `w`, `precision`
/// (profiled into `profile` when set, see [`profile_row`]).
#[allow(clippy::too_many_arguments)]
pub fn train_step_seconds(
    variant: Variant,
    preset: Preset,
    batch: i64,
    h: i64,
    w: i64,
    device: Device,
    precision: Precision,
    profile: Option<&Path>,
) -> Result<f64> {
    tch::manual_seed(0);
    let c = Network::new(&ModelConfig::preset(preset, variant), device)?.with_precision(precision);
    let mut opt = Optimizer::new(&c.vs, OptimizerConfig::default());
    let rgb = Tensor::rand([batch, 3, h, w], (Kind::Float, device));
    let gt = Tensor::rand([batch, 1, h, w], (Kind::Float, device)) * 5.0 + 0.5;
    let sparse = &gt
        * Tensor::rand([batch, 1, h, w], (Kind::Float, device))
            .lt(0.01)
            .to_kind(Kind::Float);
    let mut step = || {
        let loss = masked_l1(&c.forward(&rgb, &sparse, true), &gt);
        opt.backward_step(&loss, 1e-4);
    };
    let seconds = time_it(2, 5, &mut step);
    let label = format!("train-{variant}-{preset:?}-b{batch}-{h}x{w}-{precision}");
    profile_row(profile, &label, step)?;
    Ok(seconds)
}

/// Milliseconds per batch-1 forward pass in eval mode (profiled into `profile` under `label`
/// when set).
fn forward_ms(
    c: &mut Network,
    h: i64,
    w: i64,
    device: Device,
    profile: Option<&Path>,
    label: &str,
) -> Result<f64> {
    // As eval and complete run a loaded checkpoint.
    c.fold_for_inference();
    let rgb = Tensor::rand([1, 3, h, w], (Kind::Float, device));
    let sparse = Tensor::rand([1, 1, h, w], (Kind::Float, device)) * 5.0;
    let forward = || {
        let _ = depthfuse::precision::inference_mode(|| c.forward(&rgb, &sparse, false));
    };
    let ms = 1e3 * time_it(2, 7, forward);
    profile_row(profile, label, forward)?;
    Ok(ms)
}

/// One timing per precision, `| a | b | b/a |` (the ratio only for two).
fn columns(values: &[f64], digits: usize) -> String {
    let mut s: String = values.iter().map(|v| format!(" {v:.digits$} |")).collect();
    if let [a, b] = values {
        s.push_str(&format!(" {:.2} |", b / a));
    }
    s
}

fn header(unit: &str, precisions: &[Precision]) -> (String, String) {
    let mut h: String = precisions
        .iter()
        .map(|p| format!(" {p} {unit} |"))
        .collect();
    let mut rule = "---|".repeat(precisions.len());
    if precisions.len() == 2 {
        h.push_str(&format!(" {}/{} |", precisions[1], precisions[0]));
        rule.push_str("---|");
    }
    (h, rule)
}

/// Times `c`'s forward at `h` x `w` in each precision and prints its row: `row` names the
/// variant and preset cells, `stem` the profiles' files.
#[allow(clippy::too_many_arguments)]
fn forward_row(
    c: &mut Network,
    row: (&str, &str),
    stem: &str,
    (h, w): (i64, i64),
    device: Device,
    precisions: &[Precision],
    profile: Option<&Path>,
) -> Result<()> {
    let macs = c.model.forward_macs(h, w, device);
    let mut times = Vec::new();
    for &p in precisions {
        c.set_precision(p);
        let label = format!("forward-{stem}-{h}x{w}-{p}");
        times.push(forward_ms(c, h, w, device, profile, &label)?);
    }
    println!(
        "| {} | {} | {h}x{w} | {:.2} | {:.2} |{}",
        row.0,
        row.1,
        parameter_count(&c.vs) as f64 / 1e6,
        2.0 * macs as f64 / 1e9,
        columns(&times, 1)
    );
    Ok(())
}

/// The forward row of a trained model (a shipped model's name or a checkpoint folder) at
/// `size` (default 228x304), its own weights and configuration.
fn model_row(
    model: &Path,
    size: Option<depthfuse_core::Size>,
    device: Device,
    precisions: &[Precision],
    profile: Option<&Path>,
) -> anyhow::Result<()> {
    let dir = depthfuse::infer::registry::resolve_checkpoint(model)?;
    let mut c = Network::load(&dir, device)?;
    let size = size.map_or((228, 304), |s| (s.height as i64, s.width as i64));
    let name = format!("{} ({})", c.model.config.variant, model.display());
    forward_row(
        &mut c,
        (&name, "-"),
        "model",
        size,
        device,
        precisions,
        profile,
    )?;
    Ok(())
}

/// Prints the tables for `target`, each timing at every precision of `precisions` side by side,
/// for the rows `filter` keeps; profiles the network rows into `profile` when set.
pub fn run(
    target: Target,
    device: Device,
    precisions: &[Precision],
    filter: &Filter,
    profile: Option<&Path>,
) -> anyhow::Result<()> {
    let all = target == Target::All;
    println!(
        "device: {device:?}, libtorch threads: {}, CPU bf16 units: {}",
        tch::get_num_threads(),
        if depthfuse::precision::cpu_has_bf16() {
            "yes"
        } else {
            "no"
        }
    );
    if all || target == Target::Model {
        let (h, rule) = header("ms", precisions);
        println!("\n## forward, batch 1, eval mode");
        println!("| variant | preset | size | parameters (M) | GFLOPs |{h}");
        println!("|---|---|---|---|---|{rule}");
        if let Some(model) = &filter.model {
            model_row(model, filter.size, device, precisions, profile)?;
        }
        for (preset, sizes) in [
            (Preset::Paper, &[(228i64, 304i64)][..]),
            (Preset::Small, &[(228, 304), (352, 1216)][..]),
        ] {
            for variant in Variant::ALL {
                if filter.model.is_some()
                    || !sizes.iter().any(|&s| filter.keeps(variant, preset, s))
                {
                    continue;
                }
                let mut c = Network::new(&ModelConfig::preset(preset, variant), device)?;
                for &(h, w) in sizes {
                    if !filter.keeps(variant, preset, (h, w)) {
                        continue;
                    }
                    let (v, p) = (variant.to_string(), format!("{preset:?}"));
                    let stem = format!("{v}-{p}");
                    forward_row(&mut c, (&v, &p), &stem, (h, w), device, precisions, profile)?;
                }
            }
        }
    }
    let mut step_rate = None;
    if all || target == Target::Train || target == Target::Loader {
        let (h, rule) = header("s/step", precisions);
        let depthfuse_core::Size {
            height: th,
            width: tw,
        } = filter
            .size
            .unwrap_or(depthfuse_core::data::transform::NYU_CROP);
        let (th, tw) = (th as i64, tw as i64);
        println!("\n## training step (forward + backward + SGD), {th}x{tw}");
        println!("| variant | preset | batch |{h} samples/s (last) |");
        println!("|---|---|---|{rule}---|");
        for (variant, preset, batch) in [
            (Variant::Inductive, Preset::Small, 8),
            (Variant::EarlyMa, Preset::Small, 8),
            (Variant::Inductive, Preset::Paper, 4),
        ] {
            if (target == Target::Loader && preset == Preset::Paper)
                || !filter.keeps(variant, preset, (th, tw))
            {
                continue;
            }
            let times = precisions
                .iter()
                .map(|&p| train_step_seconds(variant, preset, batch, th, tw, device, p, profile))
                .collect::<Result<Vec<f64>>>()?;
            let last = *times.last().expect("at least one precision");
            println!(
                "| {variant} | {preset:?} | {batch} |{} {:.1} |",
                columns(&times, 3),
                batch as f64 / last
            );
            if variant == Variant::Inductive && preset == Preset::Small {
                step_rate = Some(batch as f64 / last);
            }
        }
    }
    if all || target == Target::Loader {
        let dir = tempfile_dir()?;
        let n = 48;
        depthfuse::ui::synthesise(
            &SynthConfig::new(SceneKind::Indoor, 640, 480, 3),
            n,
            &dir,
            false,
        )?;
        let ds: Arc<dyn depthfuse_core::data::Dataset> = Arc::from(depthfuse_core::open::open(
            &dir.to_string_lossy(),
            Split::Train,
        )?);
        println!("\n## loader: 480x640 PNG frames -> NYU train transform (228x304) + uniform:200");
        println!("| workers | samples/s | x training consumption (inductive small, batch 8) |");
        println!("|---|---|---|");
        for workers in [1, 2] {
            let p = Pipeline::new(
                Arc::clone(&ds),
                Some(TransformConfig::nyu(true)),
                Sparsifier::Uniform(200),
                0,
                workers,
            )?;
            let idx: Vec<usize> = (0..ds.len()).collect();
            let t = Instant::now();
            let reps = 2;
            for e in 0..reps {
                p.prepare_many(e, &idx)?;
            }
            let rate = (reps * idx.len()) as f64 / t.elapsed().as_secs_f64();
            let ratio = step_rate.map_or("-".to_string(), |s| format!("{:.1}x", rate / s));
            println!("| {workers} | {rate:.1} | {ratio} |");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    if all || target == Target::Synth {
        println!("\n## scene generator (render + planar LIDAR), 240x320");
        println!("| kind | frames/s |");
        println!("|---|---|");
        for kind in [SceneKind::Indoor, SceneKind::Outdoor] {
            println!(
                "| {kind:?} | {:.1} |",
                depthfuse_core::synth::bench(kind, 320, 240, 40)?
            );
        }
        println!(
            "\n## endless training frames (`synth:KIND`: rendered, randomised, augmented, `mix` input), 2 workers"
        );
        println!("| data | size | frames/s |");
        println!("|---|---|---|");
        // `jpeg=1`: every frame through the JPEG round trip, the most it can cost.
        for spec in ["synth:indoor", "synth:indoor,jpeg=1", "synth:outdoor"] {
            let ds: Arc<dyn depthfuse_core::data::Dataset> =
                Arc::from(depthfuse_core::open::open(spec, Split::Train)?);
            let first = ds.get(0)?;
            let (h, w) = (first.rgb.height(), first.rgb.width());
            let transform = TransformConfig::fit(h, w, true, CropAnchor::Center);
            let p = Pipeline::new(
                ds,
                Some(transform),
                Sparsifier::Mix { lo: 50, hi: 500 },
                1,
                2,
            )?;
            let idx: Vec<usize> = (0..64).collect();
            let t = Instant::now();
            p.prepare_many(1, &idx)?;
            let rate = idx.len() as f64 / t.elapsed().as_secs_f64();
            println!("| {spec} | {h}x{w} | {rate:.1} |");
        }
    }
    if all || target == Target::Complete {
        complete_table(device, precisions, filter.model.as_deref(), profile)?;
    }
    if all || target == Target::Ros {
        let dir = tempfile_dir()?;
        let result = ros::table(device, precisions, &dir);
        let _ = std::fs::remove_dir_all(&dir);
        result?;
    }
    Ok(())
}

/// `bench complete`: the shipped models on one synthetic camera frame each, from PNG files to a
/// PNG file, and the completion alone (network at the training scale + guided upsampling).
/// With `profile`, also each step's time ([`stage_table`]) and the network's operators.
fn complete_table(
    device: Device,
    precisions: &[Precision],
    model: Option<&Path>,
    profile: Option<&Path>,
) -> anyhow::Result<()> {
    let dir = tempfile_dir()?;
    let (h, rule) = header("ms", precisions);
    println!("\n## complete one frame with a shipped model, end to end (--scale auto)");
    println!("| model | frame | network at | stage |{h}");
    println!("|---|---|---|---|{rule}");
    let mut stages = Vec::new();
    let rows: Vec<(String, SceneKind)> = match model {
        None => vec![
            ("indoor".into(), SceneKind::Indoor),
            ("outdoor".into(), SceneKind::Outdoor),
        ],
        Some(m) => {
            let c = Completer::open(m, device)?;
            let street = c
                .config()
                .camera
                .as_ref()
                .is_some_and(|cam| cam.width > 2 * cam.height);
            let kind = if street {
                SceneKind::Outdoor
            } else {
                SceneKind::Indoor
            };
            vec![(m.display().to_string(), kind)]
        }
    };
    for (name, kind) in rows {
        let (width, height) = match kind {
            SceneKind::Outdoor => (1242, 375),
            _ => (640, 480),
        };
        let frame =
            depthfuse_core::synth::try_render(&SynthConfig::new(kind, width, height, 3), 0)?;
        let sparse = frame
            .sparse
            .clone()
            .expect("synthetic frames carry their LIDAR");
        let (rgb_path, sparse_path, out) = (
            dir.join(format!("{kind:?}_rgb.png")),
            dir.join(format!("{kind:?}_sparse.png")),
            dir.join(format!("{kind:?}_dense.png")),
        );
        frame.rgb.write_png(&rgb_path)?;
        sparse.write_png16(&sparse_path)?;
        // As `complete` without --uncertainty: the depth alone.
        let mut c = Completer::open(&name, device)?.with_std(false);
        let at = c.network_size(
            depthfuse_core::Size::new(height, width),
            Some(&frame.intrinsics),
        );
        let (mut whole, mut inner) = (Vec::new(), Vec::new());
        for &p in precisions {
            c = c.with_precision(p);
            let mut failed = None;
            whole.push(
                time_it(2, 7, || {
                    let run = || -> Result<()> {
                        let rgb = depthfuse_core::Rgb::read_png(&rgb_path)?;
                        let sparse = depthfuse_core::DepthMap::read_png16(&sparse_path)?;
                        let f = depthfuse::infer::FrameRef {
                            rgb: &rgb,
                            sparse: &sparse,
                            intrinsics: Some(&frame.intrinsics),
                        };
                        c.complete(&[f])?.remove(0).depth.write_png16(&out)?;
                        Ok(())
                    };
                    if let Err(e) = run() {
                        failed = Some(e);
                    }
                }) * 1e3,
            );
            if let Some(e) = failed {
                return Err(e.into());
            }
            let f = depthfuse::infer::FrameRef {
                rgb: &frame.rgb,
                sparse: &sparse,
                intrinsics: Some(&frame.intrinsics),
            };
            inner.push(
                time_it(2, 7, || {
                    let _ = c.complete(&[f]);
                }) * 1e3,
            );
        }
        let size = format!("{}x{}", at.width, at.height);
        println!(
            "| {name} | {width}x{height} | {size} | PNGs in, PNG out |{}",
            columns(&whole, 1)
        );
        println!(
            "| {name} | {width}x{height} | {size} | completion only |{}",
            columns(&inner, 1)
        );
        if let Some(dir) = profile {
            stages.push(stage_table(
                &name,
                &mut c,
                precisions,
                (&rgb_path, &sparse_path, &out),
                &frame.intrinsics,
            )?);
            for &p in precisions {
                c = c.with_precision(p);
                let label = format!("complete-{kind:?}-{width}x{height}-{p}");
                let mut failed = None;
                profile_row(Some(dir), &label, || {
                    let f = depthfuse::infer::FrameRef {
                        rgb: &frame.rgb,
                        sparse: &sparse,
                        intrinsics: Some(&frame.intrinsics),
                    };
                    if let Err(e) = c.complete(&[f]) {
                        failed = Some(e);
                    }
                })?;
                if let Some(e) = failed {
                    return Err(e.into());
                }
            }
        }
    }
    for (name, table) in stages {
        println!("\n### {name}: each step's time, median of {STAGE_REPS} (ms)\n{table}");
    }
    bag_table(&dir, device, precisions)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

const STAGE_REPS: usize = 9;

/// Each step of one frame from PNG files to a PNG file, median over [`STAGE_REPS`] calls after
/// two warm-up calls per precision: the PNGs' decoding, the steps of
/// [`depthfuse::infer::Completer::complete_timed`] and the PNG's encoding. Returns `name` and a
/// markdown table (a row per step, a column per precision).
fn stage_table(
    name: &str,
    c: &mut Completer,
    precisions: &[Precision],
    (rgb_path, sparse_path, out): (&Path, &Path, &Path),
    intrinsics: &depthfuse_core::image::Intrinsics,
) -> Result<(String, String)> {
    use std::time::Duration;
    let mut names: Vec<&'static str> = Vec::new();
    // Per precision: each step's times over the calls.
    let mut columns_ms: Vec<Vec<Vec<f64>>> = Vec::new();
    for &p in precisions {
        c.network_mut().set_precision(p);
        let mut calls: Vec<Vec<(&'static str, Duration)>> = Vec::new();
        let result = (|| -> Result<()> {
            for call in 0..STAGE_REPS + 2 {
                let mut times = depthfuse::infer::StageTimes::default();
                let t = Instant::now();
                let rgb = depthfuse_core::Rgb::read_png(rgb_path)?;
                times.add("decode the image PNG", t.elapsed());
                let t = Instant::now();
                let sparse = depthfuse_core::DepthMap::read_png16(sparse_path)?;
                times.add("decode the depth PNG", t.elapsed());
                let f = depthfuse::infer::FrameRef {
                    rgb: &rgb,
                    sparse: &sparse,
                    intrinsics: Some(intrinsics),
                };
                let done = c.complete_timed(&[f], &mut times)?.remove(0);
                let t = Instant::now();
                done.depth.write_png16(out)?;
                times.add("encode + write the depth PNG", t.elapsed());
                if call >= 2 {
                    calls.push(times.stages);
                }
            }
            Ok(())
        })();
        result?;
        for (stage, _) in &calls[0] {
            if !names.contains(stage) {
                names.push(stage);
            }
        }
        columns_ms.push(
            names
                .iter()
                .map(|n| {
                    calls
                        .iter()
                        .map(|call| {
                            call.iter()
                                .find(|(s, _)| s == n)
                                .map_or(0.0, |(_, t)| t.as_secs_f64() * 1e3)
                        })
                        .collect()
                })
                .collect(),
        );
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (h, rule) = header("ms", precisions);
    let mut table = format!("| step |{h}\n|---|{rule}\n");
    for (i, n) in names.iter().enumerate() {
        let row: Vec<f64> = columns_ms
            .iter()
            .map(|col| col.get(i).map_or(0.0, |v| median(v)))
            .collect();
        table.push_str(&format!("| {n} |{}\n", columns(&row, 2)));
    }
    let sums: Vec<f64> = columns_ms
        .iter()
        .map(|col| col.iter().map(|v| median(v)).sum())
        .collect();
    table.push_str(&format!("| sum of the medians |{}\n", columns(&sums, 2)));
    Ok((name.to_string(), table))
}

/// A ROS 2 bag completed into a bag, as `complete --bag IN.mcap --out OUT.mcap` runs it: the
/// pipeline of reading (decode, pair, project), the network (with its standard deviation) and
/// writing, at 640x480 with the shipped indoor model.
fn bag_table(dir: &Path, device: Device, precisions: &[Precision]) -> anyhow::Result<()> {
    use depthfuse::infer::batch::{BatchOptions, Frames, complete_many};
    const FRAMES: usize = 60;
    let input = dir.join("room.mcap");
    let cfg = SynthConfig::new(SceneKind::Indoor, 640, 480, 3);
    depthfuse_core::robot::bag::write_synthetic(&cfg, FRAMES as f64 / 30.0, 15.0, &input)?;
    let (h, rule) = header("frames/s", precisions);
    println!("
## ROS 2 bag to bag, 640x480, {FRAMES} frames at 30 Hz with a 15 Hz LIDAR (`complete --bag`, shipped indoor, one run)");
    println!("| stage |{h}");
    println!("|---|{rule}");
    let mut fps = Vec::new();
    for &p in precisions {
        let summary = complete_many(
            &depthfuse::infer::predictor::PredictorSource::Checkpoint("indoor".into()),
            &Frames::Bag {
                path: input.clone(),
                options: Default::default(),
            },
            &dir.join("out.mcap"),
            &BatchOptions {
                std: true,
                device,
                precision: p,
                ..Default::default()
            },
        )?;
        fps.push(summary.frames_per_s);
    }
    println!(
        "| read, project, complete (depth + std), write |{}",
        columns(&fps, 1)
    );
    Ok(())
}

fn tempfile_dir() -> std::io::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("depthfuse-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}
