//! Training: masked L1 on valid ground truth, SGD with momentum (or Adam) under a step schedule,
//! validation each epoch, a JSONL log, and `last` / `best` checkpoints written atomically so a
//! killed run resumes where it stopped (same data order, optimizer state, step).
//!
//! The paper's staged training: `context` trains the context network alone (the `rgb` variant),
//! `depth` the depth network alone (`sparse`), `fusion` the whole inductive network initialised
//! from the two; `all` runs the three in order.

use crate::app::progress_bar;
use crate::checkpoint::Completer;
use crate::error::{Error, Result};
use crate::eval::{Predictor, evaluate};
use crate::loader::{Pipeline, batches_per_epoch, epoch_batches};
use crate::model::ModelConfig;
use crate::optim::{Optimizer, OptimizerConfig};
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
        }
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
    /// Best validation RMSE so far.
    pub best_rmse: Option<f64>,
    /// The epoch (0-based) that gave `best`.
    pub best_epoch: Option<usize>,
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
    /// Epoch of the best checkpoint (0-based).
    pub best_epoch: usize,
    /// Validation metrics of the last epoch.
    pub last_val: Metrics,
    /// Wall time of this invocation, seconds.
    pub seconds: f64,
}

/// Masked L1: mean |pred - gt| over pixels with gt > 0.
pub fn masked_l1(pred: &Tensor, gt: &Tensor) -> Tensor {
    let valid = gt.gt(0.0).to_kind(Kind::Float);
    let n = valid.sum(Kind::Float).clamp_min(1.0);
    ((pred - gt).abs() * valid).sum(Kind::Float) / n
}

/// Where a run keeps its files.
pub struct RunDir(pub PathBuf);

impl RunDir {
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

/// Writes a checkpoint folder atomically as a whole: everything goes to `DIR.tmp`, then the
/// old folder is moved aside and the new one renamed into place.
fn save_checkpoint(
    dir: &Path,
    completer: &Completer,
    opt: Option<&Optimizer>,
    state: &TrainState,
) -> Result<()> {
    let tmp = dir.with_extension("tmp");
    let old = dir.with_extension("old");
    let _ = std::fs::remove_dir_all(&tmp);
    completer.save(&tmp)?;
    if let Some(o) = opt {
        o.save(&tmp.join("optimizer.safetensors"))?;
    }
    write_atomic(
        &tmp.join("state.json"),
        &serde_json::to_vec_pretty(state).expect("json"),
    )?;
    let io = |p: &Path, e| Error::Core(depthfuse_core::Error::io(p, e));
    let _ = std::fs::remove_dir_all(&old);
    if dir.exists() {
        std::fs::rename(dir, &old).map_err(|e| io(dir, e))?;
    }
    std::fs::rename(&tmp, dir).map_err(|e| io(dir, e))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// The checkpoint folder to resume from: `last`, or `last.old` if a kill hit between renames.
fn resumable(run: &RunDir) -> Option<PathBuf> {
    [run.last(), run.last().with_extension("old")]
        .into_iter()
        .find(|d| d.join("state.json").exists())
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
    /// Torchvision ResNet weights (safetensors) for the encoder of a fresh run.
    pub pretrained: Option<PathBuf>,
    /// Show progress bars.
    pub progress: bool,
    /// Stop after this many optimizer steps in this invocation (tests of resume; None = run).
    pub max_steps: Option<usize>,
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
    std::fs::create_dir_all(&run.0).map_err(|e| depthfuse_core::Error::io(&run.0, e))?;
    let config_path = run.0.join("train.json");
    let mut state = TrainState::default();
    tch::manual_seed(cfg.seed as i64);
    let mut completer = Completer::new(&cfg.model, opts.device)?;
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
            completer
                .vs
                .load(dir.join(crate::checkpoint::WEIGHTS_FILE))
                .map_err(|e| Error::Model(format!("{}: {e}", dir.display())))?;
            opt.load(&dir.join("optimizer.safetensors"))?;
            state = read_json(&dir.join("state.json"))?;
            eprintln!(
                "resuming {} at epoch {} batch {} (step {})",
                run.0.display(),
                state.epoch + 1,
                state.batch_in_epoch,
                state.step
            );
        }
        (true, None) => eprintln!("nothing to resume in {}: starting afresh", run.0.display()),
        (false, _) => {
            if resumable(run).is_some() {
                return Err(Error::Invalid(format!(
                    "{} already holds a run: pass --resume to continue it or choose another --out",
                    run.0.display()
                )));
            }
            if let Some(path) = &opts.pretrained {
                let prefix = if cfg.model.variant == crate::model::Variant::EarlyMa {
                    "ma.encoder"
                } else {
                    "context.encoder"
                };
                if cfg.model.variant == crate::model::Variant::Sparse {
                    return Err(Error::Invalid(
                        "--pretrained: the sparse variant has no ResNet encoder".into(),
                    ));
                }
                let n = crate::model::load_torchvision_encoder(&completer.vs, path, prefix)?;
                eprintln!("loaded {n} encoder tensors from {}", path.display());
            }
            for (dir, prefixes) in &opts.init {
                let n = completer.load_parts(dir, prefixes)?;
                eprintln!(
                    "initialised {n} tensors under {prefixes:?} from {}",
                    dir.display()
                );
            }
            let _ = std::fs::remove_file(run.log());
        }
    }
    write_atomic(&config_path, &serde_json::to_vec_pretty(cfg).expect("json"))?;

    let n_train = cfg.train_limit.map_or(data.train.dataset.len(), |l| {
        l.min(data.train.dataset.len())
    });
    let per_epoch = batches_per_epoch(n_train, cfg.batch, true);
    if per_epoch == 0 {
        return Err(Error::Invalid(format!(
            "{} training frames are fewer than one batch of {}",
            n_train, cfg.batch
        )));
    }
    let mut last_val = Metrics::default();
    let mut epoch_loss = f64::NAN;
    let mut steps_here = 0;
    while state.epoch < cfg.epochs {
        let epoch = state.epoch;
        let lr = cfg.optimizer.learning_rate(epoch);
        let bar = progress_bar(
            opts.progress,
            per_epoch as u64,
            &format!("epoch {}/{}", epoch + 1, cfg.epochs),
        );
        bar.set_position(state.batch_in_epoch as u64);
        let (mut loss_sum, mut loss_n) = (0.0, 0usize);
        let t0 = Instant::now();
        for batch in epoch_batches(
            data.train.clone(),
            epoch,
            cfg.batch,
            true,
            state.batch_in_epoch,
            n_train,
        ) {
            let b = batch?.to_device(opts.device);
            let pred = completer.model.forward_t(&b.rgb, &b.sparse, true);
            let loss = masked_l1(&pred, &b.depth);
            opt.backward_step(&loss, lr);
            let l = loss.double_value(&[]);
            if !l.is_finite() {
                return Err(Error::Invalid(format!(
                    "training diverged at step {}: loss {l} (lower the learning rate)",
                    state.step
                )));
            }
            loss_sum += l;
            loss_n += 1;
            state.step += 1;
            state.batch_in_epoch += 1;
            steps_here += 1;
            let rate = (loss_n * cfg.batch) as f64 / t0.elapsed().as_secs_f64();
            bar.set_message(format!("loss {l:.4} lr {lr:.2e} {rate:.1} samples/s"));
            bar.inc(1);
            if cfg.checkpoint_every > 0 && state.step % cfg.checkpoint_every == 0 {
                save_checkpoint(&run.last(), &completer, Some(&opt), &state)?;
            }
            append_log(
                &run.log(),
                serde_json::json!({"event": "step", "epoch": epoch, "step": state.step, "loss": l, "lr": lr, "samples_per_s": rate}),
            )?;
            if opts.max_steps.is_some_and(|m| steps_here >= m) {
                save_checkpoint(&run.last(), &completer, Some(&opt), &state)?;
                bar.abandon();
                return Err(Error::Invalid(format!(
                    "stopped after {steps_here} steps as asked (resume with --resume)"
                )));
            }
        }
        bar.finish_and_clear();
        epoch_loss = if loss_n > 0 {
            loss_sum / loss_n as f64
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
        last_val = val.metrics;
        let improved = state.best_rmse.is_none_or(|b| val.metrics.rmse < b);
        state.epoch += 1;
        state.batch_in_epoch = 0;
        if improved {
            state.best_rmse = Some(val.metrics.rmse);
            state.best_epoch = Some(epoch);
        }
        // `best` first: a kill between the two saves leaves `last` one epoch behind, never `best`
        // missing the epoch that `last` claims.
        if improved {
            save_checkpoint(&run.best(), &completer, None, &state)?;
        }
        save_checkpoint(&run.last(), &completer, Some(&opt), &state)?;
        append_log(
            &run.log(),
            serde_json::json!({"event": "epoch", "epoch": epoch, "train_loss": epoch_loss, "lr": lr, "val": val.metrics, "seconds": t0.elapsed().as_secs_f64(), "best": improved}),
        )?;
        if opts.progress {
            eprintln!(
                "epoch {}/{}: train L1 {:.4}  val RMSE {:.4} MAE {:.4} delta1 {:.3}{}",
                epoch + 1,
                cfg.epochs,
                epoch_loss,
                val.metrics.rmse,
                val.metrics.mae,
                val.metrics.delta1,
                if improved { "  (best)" } else { "" }
            );
        }
    }
    let summary = TrainSummary {
        steps: state.step,
        final_train_loss: epoch_loss,
        best_rmse: state.best_rmse.unwrap_or(f64::NAN),
        best_epoch: state.best_epoch.unwrap_or(0),
        last_val,
        seconds: started.elapsed().as_secs_f64(),
    };
    write_atomic(
        &run.0.join("summary.json"),
        &serde_json::to_vec_pretty(&summary).expect("json"),
    )?;
    plot_losses(run)?;
    Ok(summary)
}

/// The training curve `RUN/loss.png` from the JSONL log.
fn plot_losses(run: &RunDir) -> Result<()> {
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
    let series = vec![
        ("train L1".to_string(), train),
        ("val MAE".to_string(), val),
    ];
    depthfuse_core::viz::plot_lines(
        &run.0.join("loss.png"),
        "training",
        "epoch",
        "metres",
        &series,
        false,
    )?;
    Ok(())
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| depthfuse_core::Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::Model(format!("{}: {e}", path.display())))
}
