//! What the command line does, as library functions (so tests and the demo call the same code):
//! synthesising, staged training, evaluation, completing one frame, model info.

use crate::checkpoint::{Completer, FrameRef};
use crate::error::{Error, Result};
use crate::eval::{EvalResult, Predictor, evaluate, write_results};
use crate::loader::Pipeline;
use crate::model::{ModelConfig, Preset, Variant, parameter_count, prefix};
use crate::models::resolve_checkpoint;
use crate::precision::Precision;
use crate::scale::ScaleRule;
use crate::train::{RunDir, RunOptions, TrainConfig, TrainData, TrainSummary, train};
use crate::ui::progress_bar;
use depthfuse_core::baselines::Baseline;
use depthfuse_core::data::folder::Manifest;
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::data::transform::{CropAnchor, TransformConfig};
use depthfuse_core::data::{self, Dataset, Format, Split};
use depthfuse_core::synth::dataset::SynthSpec;
use depthfuse_core::synth::{SceneKind, SynthConfig};
use depthfuse_core::viz::{Colormap, Tile, colorize, depth_range, overlay_points, write_panel};
use depthfuse_core::{DepthMap, Rgb};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tch::Device;

/// Parses `HxW`.
pub fn parse_size(s: &str) -> Result<(usize, usize)> {
    Ok(data::parse_size(s)?)
}

/// Parses `cpu`, `cuda` or `cuda:N`, checking that CUDA is there.
pub fn parse_device(s: &str) -> Result<Device> {
    let device = match s {
        "cpu" => Device::Cpu,
        "cuda" => Device::Cuda(0),
        other => match other.strip_prefix("cuda:").and_then(|n| n.parse().ok()) {
            Some(n) => Device::Cuda(n),
            None => {
                return Err(Error::Invalid(format!(
                    "--device `{s}`: expected cpu, cuda or cuda:N"
                )));
            }
        },
    };
    if let Device::Cuda(n) = device
        && (!tch::Cuda::is_available() || n as i64 >= tch::Cuda::device_count())
    {
        return Err(Error::Invalid(format!(
            "--device {s}: CUDA device not available ({} found)",
            tch::Cuda::device_count()
        )));
    }
    Ok(device)
}

/// Default synthetic image size (HxW) per scene kind: NYU-like 4:3, KITTI-like ~3.3:1.
pub fn default_synth_size(kind: SceneKind) -> (usize, usize) {
    match kind {
        SceneKind::Indoor => (240, 320),
        SceneKind::Outdoor => (192, 640),
    }
}

/// Writes `count` synthetic frames to `out` with a progress bar.
pub fn synthesise(cfg: &SynthConfig, count: usize, out: &Path, progress: bool) -> Result<Manifest> {
    if count == 0 {
        return Err(Error::Invalid("--count must be at least 1".into()));
    }
    let bar = progress_bar(progress, count as u64, "synth");
    let manifest = depthfuse_core::synth::write_dataset(cfg, count, out, &|n| bar.inc(n as u64))?;
    bar.finish_and_clear();
    Ok(manifest)
}

/// Measures `count` frames of `cfg` ([`depthfuse_core::synth::stats`]) with a progress bar, writes
/// `out/stats.json` and `out/stats.md`, and returns the Markdown table.
pub fn synth_stats(cfg: &SynthConfig, count: usize, out: &Path) -> Result<String> {
    let bar = progress_bar(true, count as u64, "stats");
    let stats = depthfuse_core::synth::stats::compute(cfg, count, &|| bar.inc(1))?;
    bar.finish_and_clear();
    std::fs::create_dir_all(out).map_err(|e| depthfuse_core::Error::io(out, e))?;
    let table = stats.to_markdown();
    let json = serde_json::to_vec_pretty(&stats).expect("stats serialise");
    depthfuse_core::image::write_atomic(&out.join("stats.json"), &json)?;
    depthfuse_core::image::write_atomic(&out.join("stats.md"), table.as_bytes())?;
    Ok(table)
}

/// Writes a picture of the first `rows` frames of a synthetic set: rgb | colourised depth |
/// LIDAR points over the image (what the README shows).
pub fn synth_preview(cfg: &SynthConfig, rows: usize, path: &Path) -> Result<()> {
    let mut grid = Vec::new();
    // Frames of different scenes (each scene has FRAMES_PER_SCENE views).
    for k in 0..rows {
        let s =
            depthfuse_core::synth::try_render(cfg, k * depthfuse_core::synth::FRAMES_PER_SCENE)?;
        let (lo, hi) = depth_range(&[&s.depth]);
        let sparse = s
            .sparse
            .clone()
            .unwrap_or_else(|| DepthMap::zeros(s.depth.width, s.depth.height));
        let points = sparse.count_valid();
        grid.push(vec![
            Tile::from_rgb(&s.rgb, format!("rgb {}", s.id)),
            Tile::from_depth(
                &s.depth,
                lo,
                hi,
                Colormap::Turbo,
                format!("depth {lo:.1}-{hi:.1} m"),
            ),
            Tile::new(
                s.rgb.width,
                s.rgb.height,
                overlay_points(&s.rgb, &sparse, lo, hi, Colormap::Turbo)?,
                format!("LIDAR {points} points"),
            )?,
        ]);
    }
    Ok(write_panel(path, &grid, 4)?)
}

/// Splits a comma-separated list of sparsifier specs. Commas also separate the fields of one
/// spec (`band:200,16`, `lidar:pitch=1,fov=90`), so a piece that does not start with a
/// sparsifier name continues the previous spec.
pub fn split_sparsifiers(list: &str) -> Result<Vec<Sparsifier>> {
    let is_name = |n: &str| {
        Sparsifier::SPECS
            .iter()
            .any(|(spec, _)| spec.split([':', '[']).next() == Some(n))
    };
    let mut specs: Vec<String> = Vec::new();
    for piece in list.split(',') {
        let name = piece.split(':').next().unwrap_or("").trim();
        match specs.last_mut() {
            Some(prev) if !is_name(name) => {
                prev.push(',');
                prev.push_str(piece);
            }
            _ => specs.push(piece.trim().to_string()),
        }
    }
    specs.iter().map(|s| Ok(Sparsifier::parse(s)?)).collect()
}

/// The transforms of the field for a dataset format: (train, val). An explicit `size` uses a
/// covering resize + crop (bottom-anchored for KITTI, whose top rows have no LIDAR).
pub fn transforms(
    format: Format,
    size: Option<(usize, usize)>,
    native: (usize, usize),
) -> (TransformConfig, Option<TransformConfig>) {
    match (format, size) {
        (Format::Nyu, None) => (
            TransformConfig::nyu(true),
            Some(TransformConfig::nyu(false)),
        ),
        (Format::Kitti, None) => (
            TransformConfig::kitti(true, 352, 1216),
            Some(TransformConfig::kitti(false, 352, 1216)),
        ),
        (Format::Kitti, Some((h, w))) => (
            TransformConfig::fit(h, w, true, CropAnchor::Bottom),
            Some(TransformConfig::fit(h, w, false, CropAnchor::Bottom)),
        ),
        (_, Some((h, w))) => (
            TransformConfig::fit(h, w, true, CropAnchor::Center),
            Some(TransformConfig::fit(h, w, false, CropAnchor::Center)),
        ),
        // Folder data at its own size: augment in training, evaluate frames untouched.
        (Format::Folder, None) => (
            TransformConfig::fit(native.0, native.1, true, CropAnchor::Center),
            None,
        ),
    }
}

/// The dataset of `spec`, its format and its native frame size.
pub fn open_dataset(
    spec: &str,
    split: Split,
) -> Result<(Arc<dyn Dataset>, Format, (usize, usize))> {
    // Rendered frames come at their own size, as folder data does: the same transforms.
    let format = if SynthSpec::is_synth(spec) {
        Format::Folder
    } else {
        data::resolve(spec)?.1
    };
    let ds: Arc<dyn Dataset> = Arc::from(data::open(spec, split)?);
    let first = ds.get(0)?;
    Ok((ds, format, (first.rgb.height, first.rgb.width)))
}

/// Checks that a sparsifier can run on a dataset (e.g. `dataset` needs a sparse channel).
pub fn check_sparsifier(s: &Sparsifier, ds: &dyn Dataset) -> Result<()> {
    if matches!(s, Sparsifier::Dataset) && !ds.has_sparse() {
        return Err(Error::Invalid(format!(
            "sparsifier `dataset`: {} has no sparse channel; choose e.g. uniform:200 or lidar",
            ds.describe()
        )));
    }
    Ok(())
}

/// A network checkpoint or a classical method.
pub enum PredictorSource {
    /// A run or checkpoint folder, or a shipped model's name.
    Checkpoint(PathBuf),
    /// Nearest-neighbour fill or IP-Basic.
    Classical(Baseline),
    /// The shipped model that suits the input ([`crate::models::name_for_input`]; `complete`).
    Shipped,
}

impl PredictorSource {
    /// Loads the network, if any; `sparse` is the input a [`PredictorSource::Shipped`] model
    /// is chosen for.
    pub(crate) fn load(
        &self,
        device: Device,
        precision: Precision,
        scale: ScaleRule,
        sparse: Option<&DepthMap>,
    ) -> Result<Loaded> {
        Ok(match self {
            PredictorSource::Checkpoint(p) => Loaded::Network(Box::new(
                Completer::load(&resolve_checkpoint(p)?, device)?
                    .with_precision(precision)
                    .with_scale(scale),
            )),
            PredictorSource::Classical(b) => Loaded::Classical(*b),
            PredictorSource::Shipped => {
                let sparse = sparse.ok_or_else(|| {
                    Error::Invalid(
                        "a shipped model is chosen per input: give --checkpoint NAME".into(),
                    )
                })?;
                let dir = crate::models::require(crate::models::name_for_input(sparse)?)?;
                Loaded::Network(Box::new(
                    Completer::load(&dir, device)?
                        .with_precision(precision)
                        .with_scale(scale),
                ))
            }
        })
    }
}

/// A loaded [`PredictorSource`].
pub(crate) enum Loaded {
    Network(Box<Completer>),
    Classical(Baseline),
}

impl Loaded {
    pub(crate) fn predictor(&self) -> Predictor<'_> {
        match self {
            Loaded::Network(c) => Predictor::Network(c),
            Loaded::Classical(b) => Predictor::Classical(*b),
        }
    }

    pub(crate) fn network(&self) -> Option<&Completer> {
        match self {
            Loaded::Network(c) => Some(c),
            Loaded::Classical(_) => None,
        }
    }
}

/// `depthfuse eval`: every sparsifier over the val split; writes the result files into `out`.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_command(
    source: &PredictorSource,
    data_spec: &str,
    sparsifiers: &[Sparsifier],
    limit: Option<usize>,
    size: Option<(usize, usize)>,
    seed: u64,
    device: Device,
    precision: Precision,
    scale: ScaleRule,
    out: &Path,
    progress: bool,
) -> Result<Vec<EvalResult>> {
    let (ds, format, native) = open_dataset(data_spec, Split::Val)?;
    let loaded = source.load(device, precision, scale, None)?;
    let predictor = loaded.predictor();
    let (_, val_transform) = transforms(format, size, native);
    let n = limit.map_or(ds.len(), |l| l.min(ds.len()));
    let mut results = Vec::new();
    for s in sparsifiers {
        check_sparsifier(s, ds.as_ref())?;
        let pipeline = Pipeline::new(ds.clone(), val_transform.clone(), s.clone(), seed, 2)?;
        let bar = progress_bar(
            progress,
            n as u64,
            &format!("eval {} {s}", predictor.name()),
        );
        let r = evaluate(&predictor, &pipeline, limit, 4, &|k| bar.inc(k as u64))?;
        bar.finish_and_clear();
        if r.images == 0 {
            return Err(Error::Invalid(format!(
                "{}: no frame has valid ground truth",
                ds.describe()
            )));
        }
        results.push(r);
    }
    write_results(out, &results)?;
    Ok(results)
}

/// Prints a results table to stdout.
pub fn print_results(results: &[EvalResult]) {
    println!(
        "{:<10} {:<22} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "model", "sparsifier", "points", "RMSE", "MAE", "REL", "delta1", "images"
    );
    for r in results {
        println!(
            "{:<10} {:<22} {:>7.0} {:>8.4} {:>8.4} {:>8.4} {:>8.4} {:>8}",
            r.model,
            r.sparsifier,
            r.mean_points,
            r.metrics.rmse,
            r.metrics.mae,
            r.metrics.rel,
            r.metrics.delta1,
            r.images
        );
    }
    // The uncertainty scores, when the model has them: the network's, then the heuristic's.
    use depthfuse_core::uncertainty::UNCERTAINTY_METRIC_NAMES;
    if results.iter().any(|r| r.uncertainty.is_some()) {
        let mut header = format!("{:<22} {:<10}", "uncertainty", "of");
        for n in UNCERTAINTY_METRIC_NAMES {
            header.push_str(&format!(" {n:>10}"));
        }
        println!("{header}");
        for r in results {
            let Some(u) = &r.uncertainty else { continue };
            let rows = std::iter::once(("network", Some(&u.network)))
                .chain(std::iter::once(("heuristic", u.heuristic.as_ref())));
            for (who, m) in rows {
                let Some(m) = m else { continue };
                let mut line = format!("{:<22} {:<10}", r.sparsifier, who);
                for v in m.values() {
                    line.push_str(&format!(" {v:>10.4}"));
                }
                println!("{line}");
            }
        }
    }
}

/// What `complete` writes besides the depth: the standard deviation, and a threshold on it.
#[derive(Clone, Debug, Default)]
pub struct UncertaintyOutputs {
    /// `--uncertainty OUT.png`: the standard deviation (PNG16, value/256 m).
    pub std: Option<PathBuf>,
    /// `--max-std M`: depth 0 wherever the standard deviation exceeds M metres.
    pub max_std: Option<f64>,
}

impl UncertaintyOutputs {
    /// Checks the threshold and that the model can give a standard deviation.
    ///
    /// # Errors
    /// A threshold that is not finite and > 0, or outputs asked of a model without uncertainty.
    pub fn check(&self, predictor: &Predictor) -> Result<()> {
        if let Some(m) = self.max_std {
            if !(m.is_finite() && m > 0.0) {
                return Err(Error::Invalid(format!(
                    "--max-std {m}: must be a finite number of metres > 0"
                )));
            }
        }
        let has = matches!(predictor, Predictor::Network(c) if c.model.has_uncertainty());
        if (self.std.is_some() || self.max_std.is_some()) && !has {
            return Err(Error::Invalid(format!(
                "--uncertainty / --max-std: {} has no uncertainty head",
                predictor.name()
            )));
        }
        Ok(())
    }

    /// The depth to write: thresholded under `--max-std`.
    pub fn depth(&self, c: &crate::checkpoint::Completion) -> DepthMap {
        match self.max_std.and_then(|m| c.trusted(m)) {
            Some(d) => d,
            None => c.depth.clone(),
        }
    }
}

/// The colourised copy of a PNG output: `NAME_color.png` beside `NAME.png`.
pub fn color_path(png: &Path) -> PathBuf {
    let stem = png
        .file_stem()
        .map_or_else(|| "out".into(), |s| s.to_string_lossy().into_owned());
    png.with_file_name(format!("{stem}_color.png"))
}

/// `depthfuse complete`: one frame of any size. Returns a one-line description.
#[allow(clippy::too_many_arguments)]
pub fn complete_command(
    source: &PredictorSource,
    rgb_path: &Path,
    sparse_path: &Path,
    intrinsics: Option<&Path>,
    out: &Path,
    color: Option<&Path>,
    device: Device,
    precision: Precision,
    scale: ScaleRule,
    extra: &UncertaintyOutputs,
) -> Result<String> {
    let rgb = Rgb::read_png(rgb_path)?;
    let sparse = DepthMap::read_png16(sparse_path)?;
    if (sparse.width, sparse.height) != (rgb.width, rgb.height) {
        return Err(Error::Invalid(format!(
            "{} is {}x{} but {} is {}x{} (WxH): they must match",
            sparse_path.display(),
            sparse.width,
            sparse.height,
            rgb_path.display(),
            rgb.width,
            rgb.height
        )));
    }
    let points = sparse.count_valid();
    if points == 0 {
        return Err(Error::Invalid(format!(
            "{}: no valid depth point (all zero)",
            sparse_path.display()
        )));
    }
    let intrinsics = intrinsics.map(data::read_intrinsics_txt).transpose()?;
    let mut loaded = source.load(device, precision, scale, Some(&sparse))?;
    if let Loaded::Network(c) = &mut loaded {
        // The uncertainty head runs only when its output is asked for.
        c.computes_std = extra.std.is_some() || extra.max_std.is_some();
    }
    let predictor = loaded.predictor();
    extra.check(&predictor)?;
    let completion = predictor.predict_frame(&FrameRef {
        rgb: &rgb,
        sparse: &sparse,
        intrinsics: intrinsics.as_ref(),
    })?;
    let dense = extra.depth(&completion);
    dense.write_png16(out)?;
    if let Some(path) = &extra.std {
        completion.write_std(path, color.is_some().then(|| color_path(path)).as_deref())?;
    }
    if let Some(c) = color {
        let (lo, hi) = depth_range(&[&dense]);
        depthfuse_core::image::write_png_rgb8(
            c,
            dense.width,
            dense.height,
            &colorize(&dense, lo, hi, Colormap::Turbo),
        )?;
    }
    Ok(format!(
        "{}: {}x{} from {points} points -> {}",
        predictor.name(),
        rgb.width,
        rgb.height,
        out.display()
    ))
}

/// Which part of the paper's staged training (`train --stage`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum StageKind {
    /// The context network alone (variant `rgb`).
    Context,
    /// The depth network alone (variant `sparse`).
    Depth,
    /// The whole network from --init-context and --init-depth.
    Fusion,
    /// context, depth, then fusion, in RUN/context, RUN/depth, RUN/fusion.
    All,
    /// The uncertainty head of the trained network --init, which stays fixed (Laplace NLL).
    Uncertainty,
}

/// The data side of a training invocation.
pub struct TrainJob {
    /// Dataset spec.
    pub data: String,
    /// Sparse input.
    pub sparsifier: Sparsifier,
    /// Crop size.
    pub size: Option<(usize, usize)>,
    /// Device.
    pub device: Device,
    /// Continue RUN.
    pub resume: bool,
    /// Torchvision encoder weights.
    pub pretrained: Option<PathBuf>,
    /// Staged init may copy only the tensors that fit (`--allow-partial-init`).
    pub allow_partial_init: bool,
    /// Stop after N steps (resume tests).
    pub max_steps: Option<usize>,
    /// Show progress.
    pub progress: bool,
    /// The data-parallel group, when launched as one of several processes.
    pub group: Option<std::sync::Arc<crate::distributed::ProcessGroup>>,
}

/// `depthfuse train`, with or without `--stage`.
pub fn train_command(
    cfg: &TrainConfig,
    job: &TrainJob,
    stage: Option<StageKind>,
    init_context: Option<&Path>,
    init_depth: Option<&Path>,
    init_model: Option<&Path>,
    out: &Path,
) -> Result<TrainSummary> {
    let (train_ds, format, native) = open_dataset(&job.data, Split::Train)?;
    let (val_ds, _, _) = open_dataset(&job.data, Split::Val)?;
    check_sparsifier(&job.sparsifier, train_ds.as_ref())?;
    let data = TrainData::new(
        train_ds,
        val_ds,
        transforms(format, job.size, native),
        job.sparsifier.clone(),
        cfg,
    )?;
    let run_with = |c: &TrainConfig,
                    run: &Path,
                    init: Vec<(PathBuf, Vec<&str>)>,
                    allow_partial_init: bool|
     -> Result<TrainSummary> {
        let opts = RunOptions {
            device: job.device,
            resume: job.resume,
            init,
            allow_partial_init,
            pretrained: None,
            progress: job.progress,
            max_steps: job.max_steps,
            group: job.group.as_deref(),
        };
        train(c, &data, &RunDir(run.to_path_buf()), &opts)
    };
    let run_one =
        |variant: Variant, run: &Path, init: Vec<(PathBuf, Vec<&str>)>| -> Result<TrainSummary> {
            let mut c = cfg.clone();
            c.model.variant = variant;
            if variant == Variant::Rgb {
                // The context stage trains the RGB-only context network; a dense prior enters the
                // fusion network, which the context weights then initialise unchanged.
                c.model.prior = crate::model::Prior::None;
            }
            if job.progress {
                eprintln!(
                    "training {variant} on {} -> {}",
                    data.train.dataset.describe(),
                    run.display()
                );
            }
            // ImageNet-style encoder weights go to the stage that trains the encoder from scratch.
            let pretrained = if variant == Variant::Sparse || !init.is_empty() {
                None
            } else {
                job.pretrained.clone()
            };
            let opts = RunOptions {
                device: job.device,
                resume: job.resume,
                init,
                allow_partial_init: job.allow_partial_init,
                pretrained,
                progress: job.progress,
                max_steps: job.max_steps,
                group: job.group.as_deref(),
            };
            train(&c, &data, &RunDir(run.to_path_buf()), &opts)
        };
    if let (None, Some(model)) = (stage, init_model) {
        // Longer training of a trained network: every tensor from it, a fresh optimizer.
        let dir = resolve_checkpoint(model)?;
        let mut c = cfg.clone();
        let head = c.model.uncertainty;
        c.model = Completer::read_config(&dir)?;
        // Its head and calibration fitted the weights it had: the head is left out (train one
        // afterwards with --stage uncertainty) unless the config asks for it.
        c.model.calibration = None;
        c.model.uncertainty = head;
        if job.progress {
            eprintln!(
                "training on from {} on {} -> {}",
                dir.display(),
                data.train.dataset.describe(),
                out.display()
            );
        }
        // Every tensor of the network; a head in the file is left behind when this has none.
        let trunk =
            [prefix::CONTEXT, prefix::DEPTH, prefix::FUSION, prefix::MA].map(|p| format!("{p}."));
        let prefixes: Vec<&str> = if c.model.uncertainty {
            vec![""]
        } else {
            trunk.iter().map(String::as_str).collect()
        };
        return run_with(&c, out, vec![(dir, prefixes)], job.allow_partial_init);
    }
    match stage {
        None => run_one(cfg.model.variant, out, vec![]),
        Some(StageKind::Context) => run_one(Variant::Rgb, out, vec![]),
        Some(StageKind::Depth) => run_one(Variant::Sparse, out, vec![]),
        Some(StageKind::Uncertainty) => {
            let Some(model) = init_model else {
                return Err(Error::Invalid(
                    "--stage uncertainty needs --init MODEL (a shipped name, run or checkpoint)"
                        .into(),
                ));
            };
            let dir = resolve_checkpoint(model)?;
            let mut c = cfg.clone();
            // The trained network as it is, with a head; its calibration is fitted afresh after.
            c.model = Completer::read_config(&dir)?;
            c.model.uncertainty = true;
            c.model.calibration = None;
            c.train_only = Some(format!("{}.", prefix::UNCERTAINTY));
            if job.progress {
                eprintln!(
                    "training the uncertainty head of {} on {} -> {}",
                    dir.display(),
                    data.train.dataset.describe(),
                    out.display()
                );
            }
            // Every variable but the new head's comes from the model (the partial load lists
            // the head as left initialised).
            run_with(&c, out, vec![(dir, vec![""])], true)
        }
        Some(StageKind::Fusion) => {
            let (Some(c), Some(d)) = (init_context, init_depth) else {
                return Err(Error::Invalid(
                    "--stage fusion needs --init-context RUN1 and --init-depth RUN2".into(),
                ));
            };
            let init = vec![
                (resolve_checkpoint(c)?, vec![prefix::CONTEXT_VARS]),
                (resolve_checkpoint(d)?, vec![prefix::DEPTH_VARS]),
            ];
            run_one(fusion_variant(cfg.model.variant)?, out, init)
        }
        Some(StageKind::All) => {
            let (ctx, dep, fus) = (out.join("context"), out.join("depth"), out.join("fusion"));
            for (variant, run) in [(Variant::Rgb, &ctx), (Variant::Sparse, &dep)] {
                // A finished stage (summary.json written) is kept when resuming.
                if !(job.resume && run.join("summary.json").exists()) {
                    run_one(variant, run, vec![])?;
                }
            }
            let init = vec![
                (resolve_checkpoint(&ctx)?, vec![prefix::CONTEXT_VARS]),
                (resolve_checkpoint(&dep)?, vec![prefix::DEPTH_VARS]),
            ];
            run_one(fusion_variant(cfg.model.variant)?, &fus, init)
        }
    }
}

/// The fusion stage trains `inductive` or the `late` ablation, both built from the two parts.
fn fusion_variant(v: Variant) -> Result<Variant> {
    match v {
        Variant::Inductive | Variant::Late => Ok(v),
        other => Err(Error::Invalid(format!(
            "--stage fusion trains inductive or late, not {other}"
        ))),
    }
}

/// Parameter count and forward FLOPs of a network at `h` x `w`.
pub fn model_info(variant: Variant, preset: Preset, h: usize, w: usize) -> Result<String> {
    let cfg = ModelConfig::preset(preset, variant);
    let c = Completer::new(&cfg, Device::Cpu)?;
    let macs = c.model.forward_macs(h as i64, w as i64, Device::Cpu);
    Ok(format!(
        "{variant} ({preset:?}): {:.2} M parameters, {:.2} GFLOPs forward at {h}x{w} (conv multiply-adds x 2)",
        parameter_count(&c.vs) as f64 / 1e6,
        2.0 * macs as f64 / 1e9
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sparsifier_lists_keep_commas_inside_specs() {
        let v = split_sparsifiers("uniform:50,uniform:100,band:200,16,lines:4").unwrap();
        let names: Vec<String> = v.iter().map(|s| s.to_string()).collect();
        assert_eq!(names.len(), 4, "{names:?}");
        assert_eq!(names[0], "uniform:50");
        assert!(names[2].starts_with("band:200"), "{names:?}");
        assert!(
            split_sparsifiers("uniform:abc")
                .unwrap_err()
                .to_string()
                .contains("uniform:abc")
        );
    }

    #[test]
    fn device_parsing() {
        assert_eq!(parse_device("cpu").unwrap(), Device::Cpu);
        assert!(parse_device("tpu").is_err());
        if !tch::Cuda::is_available() {
            assert!(
                parse_device("cuda")
                    .unwrap_err()
                    .to_string()
                    .contains("not available")
            );
        }
    }
}
