//! `depthfuse reproduce`: the paper's comparisons (Table I on NYU, Table II on KITTI, the
//! ablation over densities) on synthetic data the command renders itself, every learned method
//! under one budget and evaluated with the classical baselines on the val split.
//!
//! Protocol, per scene kind:
//! 1. Synthesise (or reuse) a fixed dataset (seed 2020 indoor, 2021 outdoor; settings were
//!    chosen on other seeds, never on these frames).
//! 2. Train every method on the same sparse input, `mix` (half the frames the planar LIDAR, half
//!    50-500 uniform points, so one model serves every density), following the paper's stages:
//!    the context network on RGB (`rgb`, also Table I's RGB-only row), the depth network on
//!    sparse depth (`sparse`), then `inductive` and the plain `late` fusion ablation initialised
//!    from both, with the preset's dense prior, and `inductive-noprior` without it (the paper's
//!    design). The early-fusion baselines train from scratch for as many steps as the context and
//!    fusion stages together, so no baseline gets less RGB training than the paper's network:
//!    `early-ma` as Ma et al. published it (no prior), `early-ma-prior` with the prior, and
//!    `early-fu` with the preset's prior.
//! 3. Evaluate the final (`last`) checkpoint of each, never the `best` one (that was picked on
//!    the val split reported here), with nearest fill and IP-Basic, at the dataset's planar LIDAR,
//!    `uniform:50`, `uniform:200`, `uniform:500`, and outdoors the paper's KITTI band.
//! 4. Write `results.md` (tables laid out like the paper's), `results.json`, `density.png` and
//!    `examples.png`.
//!
//! Every step is skipped when its output exists, and an interrupted training resumes from its
//! `last` checkpoint, so running the same command again continues where it stopped.

use depthfuse::error::Result;
use depthfuse::eval::EvalResult;
use depthfuse::eval::{EvalJob, PredictorSource};
use depthfuse::model::{Preset, Prior, Variant};
use depthfuse::precision::Precision;
use depthfuse::train::{StageKind, TrainConfig, TrainJob, TrainSummary};
use depthfuse_core::Size;
use depthfuse_core::baselines::Baseline;
use depthfuse_core::data::folder::Manifest;
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::image::write_atomic;
use depthfuse_core::metrics::{Metrics, PAPER_METRICS, metric_label};
use depthfuse_core::synth::{SceneKind, SynthConfig};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;
use tch::Device;

/// How much compute a reproduction may use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Budget {
    /// Fits a 2-core CPU: under 2 hours per kind (the `small` preset at 96x128).
    Cpu,
    /// The paper's schedule (the `paper` preset at 228x304, 30 epochs of SGD), for GPUs.
    Paper,
    /// Every step on 24 tiny frames: for tests and smoke checks, not for numbers.
    Smoke,
}

/// The fixed settings of a budget.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Frames synthesised (train + val).
    pub frames: usize,
    /// Indoor frame size.
    pub indoor_size: Size,
    /// Outdoor frame size: wider, as KITTI's camera is.
    pub outdoor_size: Size,
    /// Network preset.
    pub preset: Preset,
    /// Epochs of each stage (context, depth, fusion).
    pub stage_epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// Frames of val used to monitor training (the report uses the whole val split).
    pub monitor_frames: usize,
    /// Seed of the training runs.
    pub seed: u64,
    /// Arithmetic of training and evaluation (fp32 in plans read from before it existed).
    #[serde(default)]
    pub precision: Precision,
}

impl Plan {
    /// The frame size (height, width) of a kind.
    pub fn size(&self, kind: SceneKind) -> Size {
        match kind {
            SceneKind::Indoor => self.indoor_size,
            SceneKind::Outdoor => self.outdoor_size,
        }
    }
}

impl Budget {
    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Budget::Cpu => "cpu",
            Budget::Paper => "paper",
            Budget::Smoke => "smoke",
        }
    }

    /// The plan of this budget, training and evaluating at `precision`.
    pub fn plan(self, precision: Precision) -> Plan {
        match self {
            Budget::Cpu => Plan {
                frames: 1200,
                indoor_size: Size::new(96, 128),
                outdoor_size: Size::new(80, 256),
                preset: Preset::Small,
                stage_epochs: 5,
                batch: 8,
                monitor_frames: 48,
                seed: 1,
                precision,
            },
            Budget::Paper => Plan {
                frames: 20000,
                indoor_size: Size::new(228, 304),
                outdoor_size: Size::new(256, 1216),
                preset: Preset::Paper,
                stage_epochs: 30,
                batch: 8,
                monitor_frames: 400,
                seed: 1,
                precision,
            },
            Budget::Smoke => Plan {
                frames: 24,
                indoor_size: Size::new(32, 48),
                outdoor_size: Size::new(32, 96),
                preset: Preset::Tiny,
                stage_epochs: 1,
                batch: 4,
                monitor_frames: 4,
                seed: 1,
                precision,
            },
        }
    }
}

/// The seed of a kind's reproduction data.
pub fn data_seed(kind: SceneKind) -> u64 {
    match kind {
        SceneKind::Indoor => 2020,
        SceneKind::Outdoor => 2021,
    }
}

/// How a method is trained.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Training {
    /// From scratch for `stage_epochs * factor` epochs.
    Scratch(usize),
    /// The paper's fusion stage from the `rgb` and `sparse` runs.
    Fusion,
}

/// One learned row of the tables.
#[derive(Clone, Copy, Debug)]
struct Method {
    name: &'static str,
    variant: Variant,
    training: Training,
    /// Overrides the preset's dense prior (None: the preset's).
    prior: Option<Prior>,
}

/// The learned methods, in training order (the stages first).
fn methods() -> Vec<Method> {
    let m = |name, variant, training| Method {
        name,
        variant,
        training,
        prior: None,
    };
    vec![
        m("rgb", Variant::Rgb, Training::Scratch(1)),
        m("sparse", Variant::Sparse, Training::Scratch(1)),
        m("inductive", Variant::Inductive, Training::Fusion),
        Method {
            prior: Some(Prior::None),
            ..m("inductive-noprior", Variant::Inductive, Training::Fusion)
        },
        m("late", Variant::Late, Training::Fusion),
        // Ma et al. as published: no prior, whatever the preset turns on.
        Method {
            prior: Some(Prior::None),
            ..m("early-ma", Variant::EarlyMa, Training::Scratch(2))
        },
        Method {
            prior: Some(Prior::Nearest),
            ..m("early-ma-prior", Variant::EarlyMa, Training::Scratch(2))
        },
        m("early-fu", Variant::EarlyFu, Training::Scratch(2)),
    ]
}

/// The evaluation sparsifiers of a kind: (column name, sparsifier).
fn sparsifiers(kind: SceneKind) -> Vec<(&'static str, Sparsifier)> {
    let mut v = vec![
        ("planar", Sparsifier::Dataset),
        ("uniform:50", Sparsifier::Uniform(50)),
        ("uniform:200", Sparsifier::Uniform(200)),
        ("uniform:500", Sparsifier::Uniform(500)),
    ];
    if kind == SceneKind::Outdoor {
        v.push((
            "band:200",
            Sparsifier::parse("band:200").expect("valid spec"),
        ));
    }
    v
}

/// One method's scores at every sparsifier of its kind.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MethodResult {
    /// Method name (a learned method or `nearest` / `ipbasic`).
    pub method: String,
    /// Training summary (learned methods).
    pub training: Option<TrainSummary>,
    /// (sparsifier, mean points per frame, metrics) per sparsifier.
    pub scores: Vec<(String, f64, Metrics)>,
}

/// Everything a kind's reproduction measured (`KIND/results.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct KindResults {
    /// Scene kind.
    pub kind: SceneKind,
    /// The budget's plan.
    pub plan: Plan,
    /// The data (counts, seed).
    pub manifest: Manifest,
    /// Every method.
    pub methods: Vec<MethodResult>,
    /// The command that reproduces it.
    pub command: String,
}

/// Runs (or continues) the reproduction of `kinds` into `out`; returns the `results.md` paths.
pub fn run(
    kinds: &[SceneKind],
    out: &Path,
    budget: Budget,
    device: Device,
    precision: Precision,
) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    for &kind in kinds {
        let started = Instant::now();
        let dir = out.join(kind.name());
        let command = format!(
            "depthfuse reproduce --kind {kind} --budget {} --precision {precision} --out {}",
            budget.name(),
            out.display()
        );
        let results = run_kind(kind, &dir, budget, device, precision, &command)?;
        let md = dir.join("results.md");
        write_atomic(&md, results_markdown(&results).as_bytes())?;
        write_atomic(
            &dir.join("results.json"),
            &serde_json::to_vec_pretty(&results).expect("results serialise"),
        )?;
        density_plot(&dir, &results)?;
        eprintln!(
            "reproduce {kind}: done in {:.0} s -> {}",
            started.elapsed().as_secs_f64(),
            md.display()
        );
        written.push(md);
    }
    Ok(written)
}

fn run_kind(
    kind: SceneKind,
    dir: &Path,
    budget: Budget,
    device: Device,
    precision: Precision,
    command: &str,
) -> Result<KindResults> {
    let plan = budget.plan(precision);
    std::fs::create_dir_all(dir).map_err(|e| depthfuse_core::Error::io(dir, e))?;
    let data_dir = dir.join("data");
    let Size { height, width } = plan.size(kind);
    let synth = SynthConfig::new(kind, width, height, data_seed(kind));
    let manifest = match Manifest::read(&data_dir) {
        Ok(m)
            if m.width == width
                && m.height == height
                && m.seed == Some(synth.seed)
                && m.train + m.val == plan.frames =>
        {
            eprintln!("reproduce {kind}: reusing {}", data_dir.display());
            m
        }
        _ => {
            eprintln!(
                "reproduce {kind}: synthesising {} frames at {height}x{width}",
                plan.frames
            );
            let _ = std::fs::remove_dir_all(&data_dir);
            depthfuse::ui::synthesise(&synth, plan.frames, &data_dir, true)?
        }
    };
    let data_spec = format!("{}:folder", data_dir.display());
    let runs = dir.join("runs");
    let mut results = Vec::new();
    let all = methods();
    for (i, m) in all.iter().enumerate() {
        let run = runs.join(m.name);
        eprintln!("reproduce {kind}: [{}/{}] {}", i + 1, all.len(), m.name);
        let summary = train_method(m, &plan, &data_spec, &runs, &run, device)?;
        let scores = evaluate(
            &PredictorSource::Checkpoint(run.join("last")),
            kind,
            &data_spec,
            &dir.join("eval").join(m.name),
            device,
            precision,
        )?;
        results.push(MethodResult {
            method: m.name.into(),
            training: Some(summary),
            scores,
        });
    }
    for b in Baseline::ALL {
        let scores = evaluate(
            &PredictorSource::Classical(b),
            kind,
            &data_spec,
            &dir.join("eval").join(b.name()),
            device,
            precision,
        )?;
        results.push(MethodResult {
            method: b.name().into(),
            training: None,
            scores,
        });
    }
    let nets: Vec<(String, PathBuf)> = ["inductive", "early-ma", "late"]
        .iter()
        .map(|n| (n.to_string(), runs.join(n).join("last")))
        .collect();
    crate::demo::examples_panel(
        &dir.join("examples.png"),
        &data_spec,
        &nets,
        Baseline::Nearest,
        4,
        device,
        precision,
    )?;
    Ok(KindResults {
        kind,
        plan,
        manifest,
        methods: results,
        command: command.into(),
    })
}

/// Trains one method unless its run finished (summary.json); resumes a started one.
fn train_method(
    m: &Method,
    plan: &Plan,
    data_spec: &str,
    runs: &Path,
    run: &Path,
    device: Device,
) -> Result<TrainSummary> {
    let summary_path = run.join("summary.json");
    if let Ok(text) = std::fs::read_to_string(&summary_path)
        && let Ok(s) = serde_json::from_str::<TrainSummary>(&text)
    {
        return Ok(s);
    }
    let epochs = match m.training {
        Training::Scratch(f) => plan.stage_epochs * f,
        Training::Fusion => plan.stage_epochs,
    };
    let mut cfg = TrainConfig {
        batch: plan.batch,
        seed: plan.seed,
        val_limit: Some(plan.monitor_frames),
        precision: plan.precision,
        ..TrainConfig::preset(plan.preset, m.variant, Some(epochs))
    };
    if let Some(p) = m.prior {
        cfg.model.prior = p;
    }
    // One model per method for every density: half the frames the planar LIDAR, half 50-500
    // uniform points.
    let mut job = TrainJob::new(data_spec, Sparsifier::Mix { lo: 50, hi: 500 }, run, device);
    job.resume = run
        .join("last")
        .join(depthfuse::model::checkpoint::WEIGHTS_FILE)
        .is_file();
    if let Training::Fusion = m.training {
        job.stage = Some(StageKind::Fusion);
        job.init_context = Some(runs.join("rgb").join("last"));
        job.init_depth = Some(runs.join("sparse").join("last"));
    }
    job.run(&cfg)
}

/// Scores a method at every sparsifier of `kind` (reusing `out/metrics.json` when present).
fn evaluate(
    source: &PredictorSource,
    kind: SceneKind,
    data_spec: &str,
    out: &Path,
    device: Device,
    precision: Precision,
) -> Result<Vec<(String, f64, Metrics)>> {
    let specs = sparsifiers(kind);
    let cached = out.join("reproduce.json");
    if let Ok(text) = std::fs::read_to_string(&cached)
        && let Ok(scores) = serde_json::from_str::<Vec<(String, f64, Metrics)>>(&text)
        && scores.len() == specs.len()
    {
        return Ok(scores);
    }
    let list: Vec<Sparsifier> = specs.iter().map(|(_, s)| s.clone()).collect();
    let job = EvalJob::new(source.clone(), data_spec, &list).on(device, precision);
    let results: Vec<EvalResult> = job.run(out)?;
    let scores: Vec<(String, f64, Metrics)> = specs
        .iter()
        .zip(&results)
        .map(|((name, _), r)| (name.to_string(), r.mean_points, r.metrics))
        .collect();
    write_atomic(
        &cached,
        &serde_json::to_vec_pretty(&scores).expect("scores serialise"),
    )?;
    Ok(scores)
}

fn score<'a>(r: &'a KindResults, method: &str, sparsifier: &str) -> Option<&'a Metrics> {
    r.methods
        .iter()
        .find(|m| m.method == method)?
        .scores
        .iter()
        .find(|s| s.0 == sparsifier)
        .map(|s| &s.2)
}

/// A paper-style table: one row per method at one sparsifier.
fn table(r: &KindResults, rows: &[(&str, &str, &str)]) -> String {
    let mut s = String::from(&paper_header());
    for (input, sparsifier, method) in rows {
        let Some(m) = score(r, method, sparsifier) else {
            continue;
        };
        let points = r
            .methods
            .iter()
            .find(|x| x.method == *method)
            .and_then(|x| x.scores.iter().find(|s| s.0 == *sparsifier))
            .map(|s| s.1)
            .unwrap_or(0.0);
        let shown = if *input == "RGB" {
            "0".to_string()
        } else {
            format!("{points:.0}")
        };
        s.push_str(&format!("| {input} | {shown} | {method} |"));
        for name in PAPER_METRICS {
            s.push_str(&paper_cell(name, m));
        }
        s.push('\n');
    }
    s
}

/// The header of a paper-style table: input, points, method, then [`PAPER_METRICS`] (the
/// deltas in %, as the paper prints them; RMSE in metres).
fn paper_header() -> String {
    let mut h = "| input | #points | method |".to_string();
    let mut rule = "|---|---|---|".to_string();
    for name in PAPER_METRICS {
        let unit = match name {
            "rmse" => " (m)",
            n if n.starts_with("delta") => " (%)",
            _ => "",
        };
        h.push_str(&format!(" {}{unit} |", metric_label(name)));
        rule.push_str("---|");
    }
    format!("{h}\n{rule}\n")
}

/// One cell of that table.
fn paper_cell(name: &str, m: &Metrics) -> String {
    let v = m.get(name).expect("PAPER_METRICS are metric names");
    if name.starts_with("delta") {
        format!(" {:.1} |", 100.0 * v)
    } else {
        format!(" {v:.3} |")
    }
}

const LEARNED_ROWS: [&str; 7] = [
    "early-ma",
    "early-ma-prior",
    "early-fu",
    "late",
    "inductive-noprior",
    "inductive",
    "sparse",
];

/// `results.md` of one kind.
pub fn results_markdown(r: &KindResults) -> String {
    let dataset = match r.kind {
        SceneKind::Indoor => "synthetic indoor (NYU-like)",
        SceneKind::Outdoor => "synthetic outdoor (KITTI-like)",
    };
    let mut s = format!(
        "# depthfuse reproduce: {dataset}\n\nCommand: `{}`. Data: {} train / {} val frames at {}x{}, seed {}. \
         Budget: preset `{}`, {} epochs per stage at batch {}, training seed {}, {}. Rows are the final checkpoints \
         (`last`), evaluated on the whole val split; nearest and IP-Basic need no training.\n\n",
        r.command,
        r.manifest.train,
        r.manifest.val,
        r.manifest.height,
        r.manifest.width,
        r.manifest.seed.unwrap_or(0),
        format!("{:?}", r.plan.preset).to_lowercase(),
        r.plan.stage_epochs,
        r.plan.batch,
        r.plan.seed,
        r.plan.precision
    );
    // The input column: what a method reads (the classical fills and `sparse` only depth).
    let input = |m: &str| {
        if ["nearest", "ipbasic", "sparse"].contains(&m) {
            "D"
        } else {
            "RGB+D"
        }
    };
    let mut main_rows: Vec<(&str, &str, &str)> = vec![("RGB", "uniform:200", "rgb")];
    for sp in ["uniform:200", "planar"] {
        for m in ["nearest", "ipbasic"].into_iter().chain(LEARNED_ROWS) {
            main_rows.push((input(m), sp, m));
        }
    }
    let title = match r.kind {
        SceneKind::Indoor => {
            "Table I (as the paper's on NYU-v2): 200 uniform points, and the planar LIDAR"
        }
        SceneKind::Outdoor => {
            "Table II (as the paper's on KITTI): 200 uniform points, and the planar LIDAR"
        }
    };
    s.push_str(&format!("## {title}\n\n{}\n", table(r, &main_rows)));
    if r.kind == SceneKind::Outdoor {
        let mut rows: Vec<(&str, &str, &str)> = Vec::new();
        for sp in ["uniform:500", "band:200"] {
            for m in ["nearest", "ipbasic"].into_iter().chain(LEARNED_ROWS) {
                rows.push((input(m), sp, m));
            }
        }
        s.push_str(&format!("## Table II, continued: 500 uniform points, and the reduced-resolution band (200 points)\n\n{}\n", table(r, &rows)));
    }
    // The ablation over densities (the paper's Fig. 5): RMSE per method and sparsifier.
    let columns: Vec<String> = r.methods[0].scores.iter().map(|s| s.0.clone()).collect();
    s.push_str("## Ablation over input densities (RMSE, m; the paper's Fig. 5)\n\n| method |");
    for c in &columns {
        s.push_str(&format!(" {c} |"));
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(columns.len()));
    s.push('\n');
    for m in &r.methods {
        s.push_str(&format!("| {} |", m.method));
        for c in &columns {
            match m.scores.iter().find(|x| &x.0 == c) {
                Some((_, pts, mm)) => s.push_str(&format!(" {:.3} ({pts:.0} pts) |", mm.rmse)),
                None => s.push_str(" - |"),
            }
        }
        s.push('\n');
    }
    s.push_str("\n## Training\n\n| method | steps | seconds | final train loss | val RMSE of the last epoch (monitor frames) |\n|---|---|---|---|---|\n");
    for m in &r.methods {
        if let Some(t) = &m.training {
            s.push_str(&format!(
                "| {} | {} | {:.0} | {:.4} | {:.3} |\n",
                m.method, t.steps, t.seconds, t.final_train_loss, t.last_val.rmse
            ));
        }
    }
    s.push_str("\n![density](density.png)\n\n![examples](examples.png)\n");
    s
}

fn density_plot(dir: &Path, r: &KindResults) -> Result<()> {
    let series: Vec<(String, Vec<(f64, f64)>)> = r
        .methods
        .iter()
        .filter(|m| m.method != "rgb")
        .map(|m| {
            let mut pts: Vec<(f64, f64)> = m
                .scores
                .iter()
                .filter(|s| s.0.starts_with("uniform:"))
                .map(|s| (s.1, s.2.rmse))
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            (m.method.clone(), pts)
        })
        .collect();
    depthfuse::eval::plot_density(
        &dir.join("density.png"),
        &format!("{}: RMSE against uniform sample density", r.kind),
        "depth points per image",
        &series,
    )
}
