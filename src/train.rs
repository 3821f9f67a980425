//! Training: masked L1 on valid ground truth, SGD with momentum (or Adam) under a step schedule,
//! validation each epoch, a JSONL log, and `last` / `best` checkpoints written atomically so a
//! killed run resumes where it stopped (same data order, optimizer state, step).
//!
//! The paper's staged training: `context` trains the context network alone (the `rgb` variant),
//! `depth` the depth network alone (`sparse`), `fusion` the whole inductive network initialised
//! from the two; `all` runs the three in order.

use crate::checkpoint::{self, Completer};
use crate::distributed::{BUCKET_BYTES, ProcessGroup};
use crate::error::{Error, Result};
use crate::eval::{Predictor, evaluate};
use crate::loader::{Pipeline, Shard, batches_per_epoch, epoch_batches};
use crate::model::{ModelConfig, Preset, Prior, TrainingCamera, Variant};
use crate::optim::{Optimizer, OptimizerConfig, OptimizerKind};
use crate::precision::Precision;
use crate::ui::progress_bar;
use depthfuse_core::data::Dataset;
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::data::transform::TransformConfig;
use depthfuse_core::image::write_atomic;
use depthfuse_core::metrics::Metrics;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

/// Everything a training run depends on; saved as `RUN/train.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// The network.
    pub model: ModelConfig,
    /// Optimizer and schedule.
    pub optimizer: OptimizerConfig,
    /// Epochs.
    pub epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// Base seed (weights init, data order, augmentation, sparse sampling).
    pub seed: u64,
    /// Threads preparing samples.
    pub workers: usize,
    /// Save `last` every this many steps as well as at each epoch end (0 = epoch ends only).
    pub checkpoint_every: usize,
    /// Use at most this many training frames (None = all).
    pub train_limit: Option<usize>,
    /// Validate on at most this many frames (None = all).
    pub val_limit: Option<usize>,
    /// Arithmetic of the forward and backward passes (weights and optimizer state stay fp32).
    pub precision: Precision,
    /// What a step minimises ([`Loss`]).
    pub loss: Loss,
    /// Also keep the weights of every epoch end in `RUN/epochs/NNN/` (learning curves on other
    /// data, after the run).
    pub keep_epochs: bool,
    /// Train only the variables whose names start with this (e.g. `uncertainty.` for the
    /// uncertainty stage); the rest is frozen and runs in eval mode (BatchNorm statistics
    /// fixed), so the depth cannot change. The step then minimises the uncertainty head's
    /// Laplace NLL alone, and `best` is the epoch of the lowest val NLL. None: all train.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub train_only: Option<String>,
}

/// The training objective.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Loss {
    /// Masked L1 over every valid pixel of the batch (the paper's).
    #[default]
    L1,
    /// Each frame's masked L1 divided by that of the nearest-fill prior on the same frame, then
    /// averaged over frames: every frame weighs by how much there is to gain on it, so sparse
    /// frames with large errors (a planar scan line) do not own the gradient of a mixed batch.
    /// 1.0 = as good as nearest fill.
    PriorRelative,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            model: ModelConfig::default(),
            optimizer: OptimizerConfig::default(),
            epochs: 30,
            batch: 8,
            seed: 0,
            workers: 2,
            checkpoint_every: 200,
            train_limit: None,
            val_limit: None,
            precision: Precision::Fp32,
            loss: Loss::L1,
            keep_epochs: false,
            train_only: None,
        }
    }
}

impl TrainConfig {
    /// A preset's whole recipe: its network for `variant` and the optimizer, schedule and length
    /// it was validated with, for a run of `epochs` (None: the preset's own length).
    ///
    /// - `paper`: the paper's SGD, lr 0.01, momentum 0.9, weight decay 1e-4, lr x0.1 every 5
    ///   epochs, 30 epochs of batch 8 (= [`TrainConfig::default`]).
    /// - `small` and `tiny` (CPU budgets of a few hundred steps, where Adam converges far faster
    ///   than SGD): Adam, lr 1e-3, weight decay 1e-4, lr x0.3 once halfway, 8 epochs of batch 8
    ///   (what the demo validated).
    pub fn preset(preset: Preset, variant: Variant, epochs: Option<usize>) -> TrainConfig {
        let mut c = TrainConfig {
            model: ModelConfig::preset(preset, variant),
            ..TrainConfig::default()
        };
        match preset {
            Preset::Paper => {}
            Preset::Small | Preset::Tiny => {
                c.epochs = 8;
                c.optimizer.kind = OptimizerKind::Adam;
                c.optimizer.lr = 1e-3;
                c.optimizer.lr_gamma = 0.3;
            }
        }
        if let Some(e) = epochs {
            c.epochs = e;
        }
        if preset != Preset::Paper {
            c.optimizer.lr_step_epochs = c.epochs.div_ceil(2).max(1);
        }
        c
    }
}

impl TrainConfig {
    /// Checks every field a run depends on: the network ([`ModelConfig::validate`]), batch and
    /// workers within 1..=1024, a finite positive learning rate and decay, betas and momentum in
    /// [0, 1).
    ///
    /// # Errors
    /// [`Error::Config`] naming the field.
    pub fn validate(&self) -> Result<()> {
        self.model.validate()?;
        let bad = |field: &str, why: String| Err(Error::Config(format!("{field}: {why}")));
        let o = &self.optimizer;
        for (field, v) in [("batch", self.batch), ("workers", self.workers)] {
            if !(1..=1024).contains(&v) {
                return bad(field, format!("{v} is outside 1..=1024"));
            }
        }
        for (field, v) in [("optimizer.lr", o.lr), ("optimizer.lr_gamma", o.lr_gamma)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("{v} must be a finite number > 0"));
            }
        }
        if !(o.weight_decay.is_finite() && o.weight_decay >= 0.0) {
            return bad(
                "optimizer.weight_decay",
                format!("{} must be finite and >= 0", o.weight_decay),
            );
        }
        for (field, v) in [
            ("optimizer.momentum", o.momentum),
            ("optimizer.betas[0]", o.betas.0),
            ("optimizer.betas[1]", o.betas.1),
        ] {
            if !(0.0..1.0).contains(&v) {
                return bad(field, format!("{v} must be in [0, 1)"));
            }
        }
        Ok(())
    }
}

/// Command-line values that override a config (None: not given).
#[derive(Clone, Debug, Default)]
pub struct TrainOverrides {
    /// Start from this preset's recipe ([`TrainConfig::preset`]).
    pub preset: Option<Preset>,
    /// Network variant.
    pub variant: Option<Variant>,
    /// Dense prior.
    pub prior: Option<Prior>,
    /// Epochs.
    pub epochs: Option<usize>,
    /// Batch size.
    pub batch: Option<usize>,
    /// Seed.
    pub seed: Option<u64>,
    /// Loader threads.
    pub workers: Option<usize>,
    /// Optimizer.
    pub optimizer: Option<OptimizerKind>,
    /// Initial learning rate.
    pub lr: Option<f64>,
    /// Training frames.
    pub train_limit: Option<usize>,
    /// Validation frames.
    pub val_limit: Option<usize>,
    /// Precision.
    pub precision: Option<Precision>,
}

/// The config of a `train` invocation. Later sources override earlier ones, field by field:
/// the paper's defaults, or the `--preset` recipe ([`TrainConfig::preset`], its schedule fitted
/// to the run's epochs); then the TOML file `file` (a [`TrainConfig`], any subset of fields);
/// then the flags in `o`.
///
/// # Errors
/// An unreadable or invalid file (unknown field, wrong type), naming the file.
pub fn resolve_config(file: Option<&Path>, o: &TrainOverrides) -> Result<TrainConfig> {
    let table = match file {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).map_err(|e| depthfuse_core::Error::io(path, e))?;
            let bad = |e: &dyn std::fmt::Display| Error::Config(format!("{}: {e}", path.display()));
            // Parsed as a whole config first for toml's messages (line, unknown field).
            toml::from_str::<TrainConfig>(&text).map_err(|e| bad(&e))?;
            let table: toml::Table = toml::from_str(&text).map_err(|e| bad(&e))?;
            // JSON, which the merge goes through, has no NaN or infinity: name them here.
            if let Some(key) = non_finite_key(&toml::Value::Table(table.clone()), "") {
                return Err(bad(&format!("{key}: not a finite number")));
            }
            Some((path, serde_json::to_value(table).map_err(|e| bad(&e))?))
        }
        None => None,
    };
    let file_epochs = table
        .as_ref()
        .and_then(|(_, t)| t.get("epochs"))
        .and_then(|e| e.as_u64())
        .map(|e| e as usize);
    // The preset is built for the run's variant (presets differ by variant: rgb has no prior).
    let file_variant = table
        .as_ref()
        .and_then(|(_, t)| t.get("model")?.get("variant").cloned())
        .and_then(|v| serde_json::from_value::<Variant>(v).ok());
    let variant = o.variant.or(file_variant).unwrap_or(Variant::Inductive);
    let base = match o.preset {
        Some(p) => TrainConfig::preset(p, variant, o.epochs.or(file_epochs)),
        None => TrainConfig::default(),
    };
    let mut cfg = match table {
        Some((path, t)) => {
            let mut merged = serde_json::to_value(&base).expect("config serialises");
            merge_json(&mut merged, t);
            serde_json::from_value(merged)
                .map_err(|e| Error::Config(format!("{}: {e}", path.display())))?
        }
        None => base,
    };
    macro_rules! set {
        ($field:expr, $value:expr) => {
            if let Some(v) = $value {
                $field = v;
            }
        };
    }
    set!(cfg.model.variant, o.variant);
    set!(cfg.model.prior, o.prior);
    set!(cfg.epochs, o.epochs);
    set!(cfg.batch, o.batch);
    set!(cfg.seed, o.seed);
    set!(cfg.workers, o.workers);
    set!(cfg.optimizer.kind, o.optimizer);
    set!(cfg.optimizer.lr, o.lr);
    set!(cfg.precision, o.precision);
    if o.train_limit.is_some() {
        cfg.train_limit = o.train_limit;
    }
    if o.val_limit.is_some() {
        cfg.val_limit = o.val_limit;
    }
    match (cfg.validate(), file) {
        (Err(e), Some(path)) => Err(Error::Config(format!("{}: {e}", path.display()))),
        (result, _) => result.map(|()| cfg),
    }
}

/// The dotted key of the first NaN or infinite float in a TOML value, if any.
fn non_finite_key(v: &toml::Value, key: &str) -> Option<String> {
    let join = |k: &str| {
        if key.is_empty() {
            k.to_string()
        } else {
            format!("{key}.{k}")
        }
    };
    match v {
        toml::Value::Float(f) if !f.is_finite() => Some(key.to_string()),
        toml::Value::Table(t) => t.iter().find_map(|(k, v)| non_finite_key(v, &join(k))),
        toml::Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, v)| non_finite_key(v, &format!("{key}[{i}]"))),
        _ => None,
    }
}

/// Writes `over` into `base`: objects key by key (recursively), anything else replaced.
fn merge_json(base: &mut serde_json::Value, over: serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge_json(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

/// The data of a run: train and val pipelines.
pub struct TrainData {
    /// Training frames with augmentation.
    pub train: Arc<Pipeline>,
    /// Validation frames with the val transform.
    pub val: Arc<Pipeline>,
}

impl TrainData {
    /// Pipelines over `train` and `val` with their transforms and one sparsifier.
    pub fn new(
        train: Arc<dyn Dataset>,
        val: Arc<dyn Dataset>,
        transforms: (TransformConfig, Option<TransformConfig>),
        sparsifier: Sparsifier,
        cfg: &TrainConfig,
    ) -> Result<Self> {
        Ok(TrainData {
            train: Arc::new(Pipeline::new(
                train,
                Some(transforms.0),
                sparsifier.clone(),
                cfg.seed,
                cfg.workers,
            )?),
            val: Arc::new(Pipeline::new(
                val,
                transforms.1,
                sparsifier,
                cfg.seed ^ 0x0A11,
                cfg.workers,
            )?),
        })
    }
}

/// Progress saved with `last`, read back by `--resume`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct TrainState {
    /// Epoch in progress (0-based).
    pub epoch: usize,
    /// Batches of that epoch already done.
    pub batch_in_epoch: usize,
    /// Optimizer steps done in all.
    pub step: usize,
    /// Validation RMSE of `best`.
    pub best_rmse: Option<f64>,
    /// Validation NLL of `best` in a run that chooses it by NLL ([`TrainConfig::train_only`]).
    #[serde(default)]
    pub best_nll: Option<f64>,
    /// The epoch (0-based) that gave `best`.
    pub best_epoch: Option<usize>,
    /// Sum of this epoch's training losses so far (a resumed epoch reports the whole epoch's mean).
    #[serde(default)]
    pub epoch_loss_sum: f64,
    /// Number of losses in `epoch_loss_sum`.
    #[serde(default)]
    pub epoch_loss_count: usize,
    /// Mean training loss of the last finished epoch.
    #[serde(default)]
    pub last_train_loss: Option<f64>,
    /// Validation metrics of the last finished epoch.
    #[serde(default)]
    pub last_val: Option<Metrics>,
}

/// What a finished run reports (also `RUN/summary.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainSummary {
    /// Optimizer steps.
    pub steps: usize,
    /// Mean training loss of the last epoch.
    pub final_train_loss: f64,
    /// Best validation RMSE and its epoch.
    pub best_rmse: f64,
    /// Val NLL of the best epoch when chosen by it ([`TrainConfig::train_only`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best_nll: Option<f64>,
    /// Epoch of the best checkpoint (0-based).
    pub best_epoch: usize,
    /// Validation metrics of the last epoch.
    pub last_val: Metrics,
    /// Wall time of this invocation, seconds.
    pub seconds: f64,
    /// Data-parallel processes that trained it (1: a single process).
    #[serde(default = "one")]
    pub world_size: usize,
    /// How many times the replicas were checked bit-identical to rank 0's (at every checkpoint
    /// and epoch end of a data-parallel run; 0 for a single process).
    #[serde(default)]
    pub replica_checks: usize,
}

fn one() -> usize {
    1
}

/// Masked L1: mean |pred - gt| over pixels with gt > 0.
pub fn masked_l1(pred: &Tensor, gt: &Tensor) -> Tensor {
    let valid = gt.gt(0.0).to_kind(Kind::Float);
    let n = valid.sum(Kind::Float).clamp_min(1.0);
    ((pred - gt).abs() * valid).sum(Kind::Float) / n
}

/// A frame's prior error below this (metres) counts as this much in [`Loss::PriorRelative`]: a
/// frame the prior already gets right to a centimetre is not worth an unbounded weight.
const PRIOR_ERROR_FLOOR: f64 = 0.01;

/// The loss of one step and its value for the log: `kind` on this process's frames, normalised
/// over the frames (or valid pixels) of every rank of `group`, so that the summed gradients of
/// the ranks are exactly those of one process on all their frames.
///
/// # Errors
/// A failed all-reduce.
pub fn step_loss(
    kind: Loss,
    pred: &Tensor,
    gt: &Tensor,
    sparse: &Tensor,
    group: Option<&ProcessGroup>,
) -> Result<(Tensor, f64)> {
    let valid = gt.gt(0.0).to_kind(Kind::Float);
    let abs = (pred - gt).abs() * &valid;
    let (numerator, count) = match kind {
        Loss::L1 => (abs.sum(Kind::Float), valid.sum(Kind::Float).detach()),
        Loss::PriorRelative => {
            let dims: &[i64] = &[1, 2, 3];
            let pixels = valid.sum_dim_intlist(dims, false, Kind::Float);
            let prior = crate::model::prior::nearest_fill(sparse);
            let prior_err =
                ((&prior - gt).abs() * &valid).sum_dim_intlist(dims, false, Kind::Float)
                    / pixels.clamp_min(1.0);
            let err = abs.sum_dim_intlist(dims, false, Kind::Float) / pixels.clamp_min(1.0);
            let ratio = err / prior_err.clamp_min(PRIOR_ERROR_FLOOR).detach();
            // Frames without valid ground truth count for nothing.
            (
                ratio.sum(Kind::Float),
                pixels.gt(0.0).to_kind(Kind::Float).sum(Kind::Float),
            )
        }
    };
    normalise_over_group(numerator, count, group)
}

/// `numerator / count` with `count` summed over every rank of `group`, so that the summed
/// gradients of the ranks are those of one process on all their frames; with the value summed
/// over the ranks for the log.
fn normalise_over_group(
    numerator: Tensor,
    count: Tensor,
    group: Option<&ProcessGroup>,
) -> Result<(Tensor, f64)> {
    if let Some(g) = group {
        g.all_reduce_sum(std::slice::from_ref(&count))?;
    }
    let loss = numerator / count.clamp_min(1.0);
    let total = loss.detach().copy();
    if let Some(g) = group {
        g.all_reduce_sum(std::slice::from_ref(&total))?;
    }
    Ok((loss, total.double_value(&[])))
}

/// The uncertainty head's Laplace NLL for one step ([`crate::model::uncertainty::laplace_nll`]),
/// normalised over the valid pixels of every rank of `group` as [`step_loss`]; its value for
/// the log.
///
/// # Errors
/// A failed all-reduce.
pub fn step_nll(
    pred: &Tensor,
    scale: &Tensor,
    gt: &Tensor,
    group: Option<&ProcessGroup>,
) -> Result<(Tensor, f64)> {
    let (sum, count) = crate::model::uncertainty::laplace_nll(pred, scale, gt);
    normalise_over_group(sum, count, group)
}

/// Where a run keeps its files.
pub struct RunDir(pub PathBuf);

impl RunDir {
    /// `RUN/epochs/NNN`: the weights at the end of (0-based) epoch `epoch`
    /// ([`TrainConfig::keep_epochs`]).
    pub fn epoch(&self, epoch: usize) -> PathBuf {
        self.0.join("epochs").join(format!("{epoch:03}"))
    }

    /// `RUN/last`.
    pub fn last(&self) -> PathBuf {
        self.0.join("last")
    }
    /// `RUN/best`.
    pub fn best(&self) -> PathBuf {
        self.0.join("best")
    }
    /// `RUN/log.jsonl`.
    pub fn log(&self) -> PathBuf {
        self.0.join("log.jsonl")
    }
}

/// `RUN/lock`, held while a process trains into RUN: a second `train` on the same folder fails
/// at once instead of interleaving checkpoints. The file holds the owner's pid; a lock left by a
/// process that died (a kill -9) is taken over. Removed when dropped.
pub struct RunLock {
    path: PathBuf,
}

impl RunLock {
    /// Takes the lock of run folder `run` (which must exist).
    ///
    /// # Errors
    /// The folder is in use by a live process (named with its pid and the lock file), or the
    /// lock file cannot be written.
    pub fn acquire(run: &Path) -> Result<RunLock> {
        let path = run.join("lock");
        let io = |e| Error::Core(depthfuse_core::Error::io(&path, e));
        // Twice: once more after removing a stale lock (another process may win that race).
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    writeln!(f, "{}", std::process::id()).map_err(io)?;
                    return Ok(RunLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let owner = std::fs::read_to_string(&path).unwrap_or_default();
                    match owner.trim().parse::<u32>() {
                        Ok(pid) if process_alive(pid) => {
                            return Err(Error::Invalid(format!(
                                "{} is in use by process {pid} (lock file {}): wait for it to finish or stop it; \
                                 remove the file only if no such training runs",
                                run.display(),
                                path.display()
                            )));
                        }
                        _ => {
                            eprintln!(
                                "{}: taking over the lock of a process that is gone ({})",
                                run.display(),
                                owner.trim()
                            );
                            let _ = std::fs::remove_file(&path);
                        }
                    }
                }
                Err(e) => return Err(io(e)),
            }
        }
        Err(Error::Invalid(format!(
            "{}: another process keeps taking the lock {}",
            run.display(),
            path.display()
        )))
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Whether a process with this pid exists (signal 0 probes without sending anything; EPERM
/// means it exists under another user).
fn process_alive(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    if pid <= 0 {
        return false;
    }
    // SAFETY: kill with signal 0 performs only the existence and permission check.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// The checkpoint folder to resume from (see [`checkpoint::resumable`]).
fn resumable(run: &RunDir) -> Option<PathBuf> {
    checkpoint::resumable(&run.last())
}

/// Cuts `RUN/log.jsonl` back to what the checkpoint being resumed had done (steps up to
/// `state.step`, epochs before `state.epoch`), so the steps a kill made the run repeat are logged
/// once. A line torn by the kill is dropped.
fn truncate_log(path: &Path, state: &TrainState) -> Result<()> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(());
    };
    let kept: String = text
        .lines()
        .filter(|line| {
            let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
                return false;
            };
            match v["event"].as_str() {
                Some("step") => v["step"].as_u64().is_some_and(|s| s <= state.step as u64),
                Some("epoch") => v["epoch"].as_u64().is_some_and(|e| e < state.epoch as u64),
                _ => true,
            }
        })
        .flat_map(|line| [line, "\n"])
        .collect();
    if kept.len() != text.len() {
        write_atomic(path, kept.as_bytes())?;
    }
    Ok(())
}

fn append_log(path: &Path, value: serde_json::Value) -> Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| depthfuse_core::Error::io(path, e))?;
    writeln!(f, "{value}").map_err(|e| Error::Core(depthfuse_core::Error::io(path, e)))
}

/// Options of one training invocation beyond the config.
pub struct RunOptions<'a> {
    /// Device to train on.
    pub device: Device,
    /// Continue from `RUN/last`.
    pub resume: bool,
    /// Checkpoints whose variables under the given prefixes initialise the network.
    pub init: Vec<(PathBuf, Vec<&'a str>)>,
    /// Let `init` copy only the variables that fit (see [`Completer::load_parts`]).
    pub allow_partial_init: bool,
    /// Torchvision ResNet weights (safetensors) for the encoder of a fresh run.
    pub pretrained: Option<PathBuf>,
    /// Show progress bars.
    pub progress: bool,
    /// Stop after this many optimizer steps in this invocation (tests of resume; None = run).
    pub max_steps: Option<usize>,
    /// The data-parallel group this process trains in (None: a single process).
    pub group: Option<&'a ProcessGroup>,
}

/// Trains `cfg.model` on `data` into `run`. Returns the summary; writes `RUN/train.json`,
/// `RUN/log.jsonl`, `RUN/last/`, `RUN/best/` and `RUN/summary.json`.
pub fn train(
    cfg: &TrainConfig,
    data: &TrainData,
    run: &RunDir,
    opts: &RunOptions,
) -> Result<TrainSummary> {
    let started = Instant::now();
    let group = opts.group;
    // Rank 0 (the lead) alone writes the run folder; every rank computes.
    let shard = group.map_or(Shard::WHOLE, |g| Shard {
        rank: g.launch.rank,
        world: g.launch.world_size,
    });
    let lead = shard.rank == 0;
    std::fs::create_dir_all(&run.0).map_err(|e| depthfuse_core::Error::io(&run.0, e))?;
    let _lock = if lead {
        Some(RunLock::acquire(&run.0)?)
    } else {
        None
    };
    let config_path = run.0.join("train.json");
    let mut state = TrainState::default();
    tch::manual_seed(cfg.seed as i64);
    let mut completer = Completer::new(&cfg.model, opts.device)?.with_precision(cfg.precision);
    completer.model.config.camera = Some(training_camera(&data.val)?);
    if let Some(prefix) = &cfg.train_only {
        if prefix.starts_with(crate::model::prefix::UNCERTAINTY)
            && !completer.model.has_uncertainty()
        {
            return Err(Error::Config(format!(
                "train_only = \"{prefix}\": the network has no uncertainty head (model.uncertainty = true)"
            )));
        }
        let mut trained = 0;
        for (name, t) in completer.vs.variables() {
            let keep = name.starts_with(prefix.as_str());
            trained += keep as usize;
            let _ = t.shallow_clone().set_requires_grad(keep);
        }
        if trained == 0 {
            return Err(Error::Config(format!(
                "train_only = \"{prefix}\": no variable of the network starts with it"
            )));
        }
    }
    // Frozen parts run in eval mode: their BatchNorm statistics must not move either.
    let train_mode = cfg.train_only.is_none();
    let select_by_nll = cfg.train_only.is_some() && completer.model.has_uncertainty();
    let mut opt = Optimizer::new(&completer.vs, cfg.optimizer.clone());
    match (opts.resume, resumable(run)) {
        (true, Some(dir)) => {
            let saved: TrainConfig = read_json(&config_path)?;
            if saved.model != cfg.model {
                return Err(Error::Config(format!(
                    "{}: --resume with a different model config than the run's",
                    config_path.display()
                )));
            }
            completer.load_weights(&dir.join(checkpoint::WEIGHTS_FILE))?;
            opt.load(&dir.join(checkpoint::OPTIMIZER_FILE))?;
            state = read_json(&dir.join(checkpoint::STATE_FILE))?;
            if lead {
                truncate_log(&run.log(), &state)?;
            }
            eprintln!(
                "resuming {} at epoch {} batch {} (step {})",
                run.0.display(),
                state.epoch + 1,
                state.batch_in_epoch,
                state.step
            );
        }
        (true, None) => eprintln!("nothing to resume in {}: starting afresh", run.0.display()),
        // The other ranks take rank 0's weights below.
        (false, _) if !lead => {}
        (false, _) => {
            if resumable(run).is_some() {
                return Err(Error::Invalid(format!(
                    "{} already holds a run: pass --resume to continue it or choose another --out",
                    run.0.display()
                )));
            }
            if let Some(path) = &opts.pretrained {
                let Some(prefix) = crate::model::prefix::encoder(cfg.model.variant) else {
                    return Err(Error::Invalid(
                        "--pretrained: the sparse variant has no ResNet encoder".into(),
                    ));
                };
                let n = crate::model::load_torchvision_encoder(&completer.vs, path, &prefix)?;
                eprintln!("loaded {n} encoder tensors from {}", path.display());
            }
            for (dir, prefixes) in &opts.init {
                let loaded = completer.load_parts(dir, prefixes, opts.allow_partial_init)?;
                eprintln!(
                    "initialised {} tensors under {prefixes:?} from {}",
                    loaded.copied,
                    dir.display()
                );
                // A new uncertainty head is expected to be missing from the file.
                let head = format!("`{}.", crate::model::prefix::UNCERTAINTY);
                let (fresh, other): (Vec<&String>, Vec<&String>) =
                    loaded.skipped.iter().partition(|s| s.starts_with(&head));
                if !fresh.is_empty() {
                    eprintln!(
                        "the uncertainty head starts afresh ({} tensors)",
                        fresh.len()
                    );
                }
                for s in other {
                    eprintln!("warning: partial init, left as initialised: {s}");
                }
            }
            let _ = std::fs::remove_file(run.log());
        }
    }
    if lead {
        write_atomic(&config_path, &serde_json::to_vec_pretty(cfg).expect("json"))?;
    }
    // As DDP: every replica starts from rank 0's variables (trainable and BatchNorm statistics).
    let mut variables: Vec<(String, Tensor)> = completer.vs.variables().into_iter().collect();
    variables.sort_by(|a, b| a.0.cmp(&b.0));
    let (params, buffers): (Vec<Tensor>, Vec<Tensor>) = {
        let (p, b): (Vec<_>, Vec<_>) = variables.iter().partition(|(_, t)| t.requires_grad());
        (
            p.into_iter().map(|(_, t)| t.shallow_clone()).collect(),
            b.into_iter().map(|(_, t)| t.shallow_clone()).collect(),
        )
    };
    let mut replica_checks = 0;
    if let Some(g) = group {
        g.broadcast_from_lead(&params)?;
        g.broadcast_from_lead(&buffers)?;
    }

    let n_train = cfg.train_limit.map_or(data.train.dataset.len(), |l| {
        l.min(data.train.dataset.len())
    });
    let per_epoch = batches_per_epoch(n_train, cfg.batch * shard.world, true);
    if per_epoch == 0 {
        return Err(Error::Invalid(format!(
            "{} training frames are fewer than one batch of {} (x {} ranks)",
            n_train, cfg.batch, shard.world
        )));
    }
    let mut steps_here = 0;
    while state.epoch < cfg.epochs {
        let epoch = state.epoch;
        let lr = cfg.optimizer.learning_rate(epoch);
        let bar = progress_bar(
            opts.progress && lead,
            per_epoch as u64,
            &format!("epoch {}/{}", epoch + 1, cfg.epochs),
        );
        bar.set_position(state.batch_in_epoch as u64);
        let t0 = Instant::now();
        let resumed_losses = state.epoch_loss_count;
        for batch in epoch_batches(
            data.train.clone(),
            epoch,
            cfg.batch,
            true,
            state.batch_in_epoch,
            n_train,
            shard,
        ) {
            let b = batch?.to_device(opts.device);
            let (pred, spread) = completer.forward_dist(&b.rgb, &b.sparse, train_mode);
            let (loss, l) = match (&spread, train_mode) {
                // Only a part trains, with the depth fixed: the uncertainty head's NLL alone.
                (Some(scale), false) => step_nll(&pred, scale, &b.depth, group)?,
                (Some(scale), true) => {
                    let (mean, l) = step_loss(cfg.loss, &pred, &b.depth, &b.sparse, group)?;
                    // The head's inputs are detached: the NLL's gradient reaches it alone.
                    let (nll, n) = step_nll(&pred, scale, &b.depth, group)?;
                    (mean + nll, l + n)
                }
                (None, _) => step_loss(cfg.loss, &pred, &b.depth, &b.sparse, group)?,
            };
            // A non-finite loss or gradient stops the run before it reaches a checkpoint: the
            // ones on disk stay the last good ones. The loss is checked every step; a NaN
            // gradient that slips into the weights makes the next loss NaN, so the gradients
            // (a full pass over them) are checked only before a step that is saved right after.
            let diverged = |what: &str| {
                Error::Invalid(format!(
                    "training diverged at step {} (epoch {}): {what}; the last good checkpoint is kept \
                     (lower the learning rate, then --resume or start afresh)",
                    state.step + 1,
                    epoch + 1
                ))
            };
            if !l.is_finite() {
                return Err(diverged(&format!("loss {l}")));
            }
            opt.backward(&loss);
            if let Some(g) = group {
                // Summed: each rank's loss is already divided by the valid pixels of all ranks.
                g.all_reduce_sum_bucketed(&opt.gradients(), BUCKET_BYTES)?;
            }
            let saved_next = (cfg.checkpoint_every > 0
                && (state.step + 1) % cfg.checkpoint_every == 0)
                || state.batch_in_epoch + 1 == per_epoch
                || opts.max_steps.is_some_and(|m| steps_here + 1 >= m);
            if saved_next && !opt.gradients_finite() {
                return Err(diverged("a gradient is NaN or infinite"));
            }
            opt.step(lr);
            if let Some(g) = group {
                g.broadcast_from_lead(&buffers)?;
            }
            state.epoch_loss_sum += l;
            state.epoch_loss_count += 1;
            state.step += 1;
            state.batch_in_epoch += 1;
            steps_here += 1;
            let rate = ((state.epoch_loss_count - resumed_losses) * cfg.batch) as f64
                / t0.elapsed().as_secs_f64();
            bar.set_message(format!("loss {l:.4} lr {lr:.2e} {rate:.1} samples/s"));
            bar.inc(1);
            // Logged before the checkpoint: a kill between the two replays the step from the
            // previous checkpoint, and resuming cuts the log back to that checkpoint.
            if lead {
                append_log(
                    &run.log(),
                    serde_json::json!({"event": "step", "epoch": epoch, "step": state.step, "loss": l, "lr": lr, "samples_per_s": rate * shard.world as f64}),
                )?;
            }
            let saving = (cfg.checkpoint_every > 0 && state.step % cfg.checkpoint_every == 0)
                || opts.max_steps.is_some_and(|m| steps_here >= m);
            if let (Some(g), true) = (group, saving) {
                g.check_replicas(&params)?;
                replica_checks += 1;
            }
            if lead && cfg.checkpoint_every > 0 && state.step % cfg.checkpoint_every == 0 {
                checkpoint::save_training(&run.last(), &completer, Some(&opt), &state)?;
            }
            if opts.max_steps.is_some_and(|m| steps_here >= m) {
                if lead {
                    checkpoint::save_training(&run.last(), &completer, Some(&opt), &state)?;
                }
                bar.abandon();
                return Err(Error::Invalid(format!(
                    "stopped after {steps_here} steps as asked (resume with --resume)"
                )));
            }
        }
        bar.finish_and_clear();
        if let Some(g) = group {
            g.check_replicas(&params)?;
            replica_checks += 1;
        }
        if !lead {
            state.epoch += 1;
            state.batch_in_epoch = 0;
            state.epoch_loss_sum = 0.0;
            state.epoch_loss_count = 0;
            // Rank 0 validates and saves meanwhile.
            if let Some(g) = group {
                g.barrier()?;
            }
            continue;
        }
        let epoch_loss = if state.epoch_loss_count > 0 {
            state.epoch_loss_sum / state.epoch_loss_count as f64
        } else {
            f64::NAN
        };
        let val = evaluate(
            &Predictor::Network(&completer),
            &data.val,
            cfg.val_limit,
            cfg.batch,
            &|_| {},
        )?;
        state.last_val = Some(val.metrics);
        state.last_train_loss = Some(epoch_loss);
        let val_nll = val.uncertainty.as_ref().map(|u| u.network.nll);
        let improved = match (select_by_nll, val_nll) {
            (true, Some(nll)) => state.best_nll.is_none_or(|b| nll < b),
            _ => state.best_rmse.is_none_or(|b| val.metrics.rmse < b),
        };
        state.epoch += 1;
        state.batch_in_epoch = 0;
        state.epoch_loss_sum = 0.0;
        state.epoch_loss_count = 0;
        if improved {
            state.best_rmse = Some(val.metrics.rmse);
            state.best_nll = val_nll.filter(|_| select_by_nll);
            state.best_epoch = Some(epoch);
        }
        // The log first, then `best`, then `last`: a kill anywhere in between resumes from the
        // previous `last`, which drops the epoch's log line again and replays the epoch
        // (`best` is only ever ahead of `last`, never missing the epoch that `last` claims).
        append_log(
            &run.log(),
            serde_json::json!({"event": "epoch", "epoch": epoch, "train_loss": epoch_loss, "lr": lr, "val": val.metrics, "val_uncertainty": val.uncertainty.as_ref().map(|u| u.network), "seconds": t0.elapsed().as_secs_f64(), "best": improved}),
        )?;
        if improved {
            checkpoint::save_training(&run.best(), &completer, None, &state)?;
        }
        if cfg.keep_epochs {
            checkpoint::save_training(&run.epoch(epoch), &completer, None, &state)?;
        }
        checkpoint::save_training(&run.last(), &completer, Some(&opt), &state)?;
        if let Some(g) = group {
            g.barrier()?;
        }
        if opts.progress {
            eprintln!(
                "epoch {}/{}: train loss {:.4}  val RMSE {:.4} MAE {:.4} delta1 {:.3}{}{}",
                epoch + 1,
                cfg.epochs,
                epoch_loss,
                val.metrics.rmse,
                val.metrics.mae,
                val.metrics.delta1,
                val.uncertainty.as_ref().map_or(String::new(), |u| format!(
                    "  NLL {:.4} AUSE {:.4} cov90 {:.3}",
                    u.network.nll, u.network.ause_rmse, u.network.cov90
                )),
                if improved { "  (best)" } else { "" }
            );
        }
    }
    let summary = TrainSummary {
        steps: state.step,
        final_train_loss: state.last_train_loss.unwrap_or(f64::NAN),
        best_rmse: state.best_rmse.unwrap_or(f64::NAN),
        best_nll: state.best_nll,
        best_epoch: state.best_epoch.unwrap_or(0),
        last_val: state.last_val.unwrap_or_default(),
        seconds: started.elapsed().as_secs_f64(),
        world_size: shard.world,
        replica_checks,
    };
    if lead {
        write_atomic(
            &run.0.join("summary.json"),
            &serde_json::to_vec_pretty(&summary).expect("json"),
        )?;
        plot_losses(run, cfg.loss)?;
    }
    Ok(summary)
}

/// The camera of the frames a network trains on, as it sees them: the median focal length of
/// the first (up to) 16 val frames after the val transform, and the first one's size. Saved in
/// every checkpoint's config for scale-aware inference.
fn training_camera(val: &Pipeline) -> Result<TrainingCamera> {
    let mut focals = Vec::new();
    let mut size = (0, 0);
    for i in 0..val.dataset.len().min(16) {
        let s = val.prepare(0, i)?.sample;
        if i == 0 {
            size = (s.rgb.height, s.rgb.width);
        }
        focals.push(f64::from(s.intrinsics.fx));
    }
    focals.sort_by(f64::total_cmp);
    Ok(TrainingCamera {
        focal_px: focals[focals.len() / 2],
        height: size.0,
        width: size.1,
    })
}

/// The training curve `RUN/loss.png` from the JSONL log.
fn plot_losses(run: &RunDir, loss: Loss) -> Result<()> {
    let text = std::fs::read_to_string(run.log()).unwrap_or_default();
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        if v["event"] == "epoch" {
            let e = v["epoch"].as_f64().unwrap_or(0.0) + 1.0;
            if let Some(l) = v["train_loss"].as_f64() {
                train.push((e, l));
            }
            if let Some(r) = v["val"]["mae"].as_f64() {
                val.push((e, r));
            }
        }
    }
    if train.len() < 2 {
        return Ok(());
    }
    let train_name = match loss {
        Loss::L1 => "train L1 (m)",
        Loss::PriorRelative => "train loss (x the prior's L1)",
    };
    let series = vec![
        (train_name.to_string(), train),
        ("val MAE (m)".to_string(), val),
    ];
    depthfuse_core::viz::plot_lines(
        &run.0.join("loss.png"),
        "training",
        "epoch",
        "loss",
        &series,
        false,
    )?;
    Ok(())
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| depthfuse_core::Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::Model(format!("{}: {e}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_prior_relative_loss_weighs_frames_by_the_prior_error_on_them() {
        let t = |v: &[f32]| Tensor::from_slice(v).view([2, 1, 1, 2]);
        // Frame A: the prior (nearest fill of [2, -]) is exact, so its error counts against the
        // 1 cm floor. Frame B: the prior fills 3 m where the truth is 4 m (its second pixel has
        // no ground truth).
        let gt = t(&[2.0, 2.0, 4.0, 0.0]);
        let sparse = t(&[2.0, 0.0, 0.0, 3.0]);
        let pred = t(&[2.0, 2.1, 4.5, 9.0]).set_requires_grad(true);
        let (loss, value) = step_loss(Loss::PriorRelative, &pred, &gt, &sparse, None).unwrap();
        // A: mean error 0.05 / 0.01 = 5; B: 0.5 / 1.0 = 0.5; mean over frames 2.75.
        assert!((value - 2.75).abs() < 1e-5, "{value}");
        loss.backward();
        let g = Vec::<f32>::try_from(pred.grad().view([-1])).unwrap();
        // d/dpred: A's pixels 1/(2 * 0.01 * 2 frames) each (sign of the error, 0 where exact);
        // B's valid pixel 1/(1 * 1.0 * 2); its invalid one 0.
        let want = [0.0, 25.0, 0.5, 0.0];
        for (a, b) in g.iter().zip(want) {
            assert!((a - b).abs() < 1e-4, "{g:?}");
        }
        // Plain L1: 0.6 m over 3 valid pixels.
        let (_, l1) = step_loss(Loss::L1, &pred, &gt, &sparse, None).unwrap();
        assert!((l1 - 0.2).abs() < 1e-6, "{l1}");
    }

    #[test]
    fn presets_carry_their_training_recipe() {
        let small = TrainConfig::preset(Preset::Small, Variant::Inductive, None);
        assert_eq!(
            small.model,
            ModelConfig::preset(Preset::Small, Variant::Inductive)
        );
        assert_eq!(small.optimizer.kind, OptimizerKind::Adam);
        assert_eq!(small.optimizer.lr, 1e-3);
        assert_eq!(small.epochs, 8);
        assert_eq!(
            (small.optimizer.lr_step_epochs, small.optimizer.lr_gamma),
            (4, 0.3)
        );
        // The schedule follows the run's length: one decay halfway.
        let long = TrainConfig::preset(Preset::Small, Variant::Late, Some(20));
        assert_eq!((long.epochs, long.optimizer.lr_step_epochs), (20, 10));
        assert_eq!(long.model.variant, Variant::Late);
        assert_eq!(
            TrainConfig::preset(Preset::Tiny, Variant::Sparse, Some(1))
                .optimizer
                .lr_step_epochs,
            1
        );
        // The paper: SGD 0.01, momentum 0.9, weight decay 1e-4, x0.1 every 5 epochs, 30 epochs.
        let paper = TrainConfig::preset(Preset::Paper, Variant::Inductive, Some(12));
        let o = &paper.optimizer;
        assert_eq!(o.kind, OptimizerKind::Sgd);
        assert_eq!((o.lr, o.momentum, o.weight_decay), (0.01, 0.9, 1e-4));
        assert_eq!((o.lr_step_epochs, o.lr_gamma), (5, 0.1));
        assert_eq!(paper.epochs, 12);
        assert_eq!(
            TrainConfig::preset(Preset::Paper, Variant::Inductive, None),
            TrainConfig::default()
        );
    }

    #[test]
    fn a_config_file_overrides_the_preset_and_flags_override_both() {
        let dir = tempfile::tempdir().unwrap();
        let small = TrainOverrides {
            preset: Some(Preset::Small),
            ..Default::default()
        };
        // `train --preset small` gets the preset's optimizer.
        let cfg = resolve_config(None, &small).unwrap();
        assert_eq!(
            (cfg.optimizer.kind, cfg.optimizer.lr),
            (OptimizerKind::Adam, 1e-3)
        );
        assert_eq!(cfg.model.context.resnet, 18);
        // No preset: the paper's recipe, as before.
        let cfg = resolve_config(None, &TrainOverrides::default()).unwrap();
        assert_eq!(
            (cfg.optimizer.kind, cfg.optimizer.lr),
            (OptimizerKind::Sgd, 0.01)
        );
        // A file sets some fields; the preset keeps the others.
        let file = dir.path().join("cfg.toml");
        std::fs::write(
            &file,
            "epochs = 10\n[optimizer]\nlr = 0.005\n[model]\nprior = \"nearest\"\n[model.fusion]\nchannels = 24\n",
        )
        .unwrap();
        let cfg = resolve_config(Some(&file), &small).unwrap();
        assert_eq!(cfg.optimizer.kind, OptimizerKind::Adam);
        assert_eq!(cfg.optimizer.lr, 0.005);
        assert_eq!((cfg.epochs, cfg.optimizer.lr_step_epochs), (10, 5));
        assert_eq!(cfg.model.prior, Prior::Nearest);
        assert_eq!(cfg.model.fusion.channels, 24);
        assert!(
            cfg.model.fusion.global,
            "the preset's other fusion fields stay"
        );
        assert_eq!(cfg.model.context.resnet, 18);
        // Flags win over the file and the preset.
        let flags = TrainOverrides {
            lr: Some(0.02),
            epochs: Some(6),
            optimizer: Some(OptimizerKind::Sgd),
            variant: Some(Variant::EarlyMa),
            prior: Some(Prior::None),
            ..small.clone()
        };
        let cfg = resolve_config(Some(&file), &flags).unwrap();
        assert_eq!(
            (cfg.optimizer.kind, cfg.optimizer.lr),
            (OptimizerKind::Sgd, 0.02)
        );
        assert_eq!((cfg.epochs, cfg.optimizer.lr_step_epochs), (6, 3));
        assert_eq!(
            (cfg.model.variant, cfg.model.prior),
            (Variant::EarlyMa, Prior::None)
        );
        // The preset follows the variant: `--preset small --model rgb` has no prior to fill.
        let rgb = TrainOverrides {
            variant: Some(Variant::Rgb),
            ..small.clone()
        };
        let cfg = resolve_config(None, &rgb).unwrap();
        assert_eq!(
            (cfg.model.variant, cfg.model.prior),
            (Variant::Rgb, Prior::None)
        );
        cfg.model.validate().unwrap();
        let cfg = resolve_config(None, &small).unwrap();
        assert_eq!(cfg.model.prior, Prior::Nearest, "the small preset's prior");
        // An explicit schedule in the file is kept.
        std::fs::write(&file, "[optimizer]\nlr_step_epochs = 2\n").unwrap();
        assert_eq!(
            resolve_config(Some(&file), &small)
                .unwrap()
                .optimizer
                .lr_step_epochs,
            2
        );
        // A bad file names itself and the field.
        std::fs::write(&file, "epochs = 1\nbogus = 2\n").unwrap();
        let err = resolve_config(Some(&file), &small).unwrap_err().to_string();
        assert!(err.contains("cfg.toml") && err.contains("bogus"), "{err}");
    }
}
