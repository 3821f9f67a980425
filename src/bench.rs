//! `depthfuse bench`: speed tables (not tests). Network forward and training step per variant,
//! the data loader with the NYU train transform, and the scene generator.

use crate::checkpoint::Completer;
use crate::error::Result;
use crate::loader::Pipeline;
use crate::model::{ModelConfig, Preset, Variant, parameter_count};
use crate::optim::{Optimizer, OptimizerConfig};
use crate::train::masked_l1;
use depthfuse_core::data::Split;
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::data::transform::TransformConfig;
use depthfuse_core::synth::{SceneKind, SynthConfig};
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
    /// Synthetic frames/s.
    Synth,
    /// Everything.
    All,
}

fn time_it(warmup: usize, reps: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..warmup {
        f();
    }
    let t = Instant::now();
    for _ in 0..reps {
        f();
    }
    t.elapsed().as_secs_f64() / reps as f64
}

/// Seconds per training step of `variant` (`preset`) at batch `batch`, `h` x `w`.
pub fn train_step_seconds(
    variant: Variant,
    preset: Preset,
    batch: i64,
    h: i64,
    w: i64,
    device: Device,
) -> Result<f64> {
    let c = Completer::new(&ModelConfig::preset(preset, variant), device)?;
    let mut opt = Optimizer::new(&c.vs, OptimizerConfig::default());
    let rgb = Tensor::rand([batch, 3, h, w], (Kind::Float, device));
    let gt = Tensor::rand([batch, 1, h, w], (Kind::Float, device)) * 5.0 + 0.5;
    let sparse = &gt
        * Tensor::rand([batch, 1, h, w], (Kind::Float, device))
            .lt(0.01)
            .to_kind(Kind::Float);
    Ok(time_it(1, 3, || {
        let loss = masked_l1(&c.model.forward_t(&rgb, &sparse, true), &gt);
        opt.backward_step(&loss, 1e-4);
    }))
}

/// Prints the tables for `target`.
pub fn run(target: Target, device: Device) -> anyhow::Result<()> {
    let all = target == Target::All;
    println!(
        "device: {device:?}, libtorch threads: {}",
        tch::get_num_threads()
    );
    if all || target == Target::Model {
        println!("\n## forward, batch 1, eval mode");
        println!("| variant | preset | size | parameters (M) | GFLOPs | ms |");
        println!("|---|---|---|---|---|---|");
        for (preset, sizes) in [
            (Preset::Paper, &[(228i64, 304i64)][..]),
            (Preset::Small, &[(228, 304), (352, 1216)][..]),
        ] {
            for variant in Variant::ALL {
                let c = Completer::new(&ModelConfig::preset(preset, variant), device)?;
                for &(h, w) in sizes {
                    let rgb = Tensor::rand([1, 3, h, w], (Kind::Float, device));
                    let sparse = Tensor::rand([1, 1, h, w], (Kind::Float, device)) * 5.0;
                    let macs = c.model.forward_macs(h, w, device);
                    let s = time_it(1, 3, || {
                        let _ = tch::no_grad(|| c.model.forward_t(&rgb, &sparse, false));
                    });
                    println!(
                        "| {variant} | {preset:?} | {h}x{w} | {:.2} | {:.2} | {:.1} |",
                        parameter_count(&c.vs) as f64 / 1e6,
                        2.0 * macs as f64 / 1e9,
                        s * 1e3
                    );
                }
            }
        }
    }
    let mut step_rate = None;
    if all || target == Target::Train || target == Target::Loader {
        println!("\n## training step (forward + backward + SGD), 228x304");
        println!("| variant | preset | batch | s/step | samples/s |");
        println!("|---|---|---|---|---|");
        for (variant, preset, batch) in [
            (Variant::Inductive, Preset::Small, 8),
            (Variant::EarlyMa, Preset::Small, 8),
            (Variant::Inductive, Preset::Paper, 4),
        ] {
            if target == Target::Loader && preset == Preset::Paper {
                continue;
            }
            let s = train_step_seconds(variant, preset, batch, 228, 304, device)?;
            println!(
                "| {variant} | {preset:?} | {batch} | {s:.3} | {:.1} |",
                batch as f64 / s
            );
            if variant == Variant::Inductive && preset == Preset::Small {
                step_rate = Some(batch as f64 / s);
            }
        }
    }
    if all || target == Target::Loader {
        let dir = tempfile_dir()?;
        let n = 48;
        crate::app::synthesise(
            &SynthConfig::new(SceneKind::Indoor, 640, 480, 3),
            n,
            &dir,
            false,
        )?;
        let ds: Arc<dyn depthfuse_core::data::Dataset> = Arc::from(depthfuse_core::data::open(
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
    }
    Ok(())
}

fn tempfile_dir() -> std::io::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("depthfuse-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}
