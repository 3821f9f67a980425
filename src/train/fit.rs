//! The training loop: steps under the schedule, a checkpoint every `checkpoint_every` steps and
//! at each epoch end, validation each epoch, and a resume that continues bit-identically.

use super::distributed::BUCKET_BYTES;
use super::loss::{step_loss, step_nll};
use super::plot::plot_losses;
use super::run_dir::{
    RunDir, RunLock, TrainState, TrainSummary, append_log, read_json, resumable, truncate_log,
};
use super::{TrainConfig, TrainJob};
use crate::error::{Error, Result};
use crate::eval::{Predictor, evaluate};
use crate::infer::Completer;
use crate::loader::{Pipeline, Shard, batches_per_epoch, epoch_batches};
use crate::model::checkpoint::{self, Network};
use crate::model::{Encoder, TrainingCamera, Variant};
use crate::optim::Optimizer;
use crate::ui::progress_bar;
use depthfuse_core::data::Dataset;
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::data::transform::TransformConfig;
use depthfuse_core::image::write_atomic;
use depthfuse_core::metrics::{TABLE_METRICS, metric_label};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use tch::Tensor;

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

/// What a run's weights start from (a fresh run; a resume reads `RUN/last` instead).
#[derive(Clone, Debug, Default)]
pub struct Init {
    /// Checkpoints whose variables under the given name prefixes initialise the network
    /// (`""`: every variable).
    pub parts: Vec<(PathBuf, Vec<String>)>,
    /// Let `parts` copy only the variables that fit (see [`Network::load_parts`](crate::model::checkpoint::Network::load_parts)).
    pub allow_partial: bool,
    /// Torchvision ResNet weights (safetensors) for the encoder.
    pub pretrained: Option<PathBuf>,
}

/// Trains `cfg.model` on `data` into `run`. Returns the summary; writes `RUN/train.json`,
/// `RUN/log.jsonl`, `RUN/last/`, `RUN/best/` and `RUN/summary.json`.
pub fn fit(
    cfg: &TrainConfig,
    data: &TrainData,
    run: &RunDir,
    job: &TrainJob,
    init: &Init,
) -> Result<TrainSummary> {
    let started = Instant::now();
    let group = job.group.as_deref();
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
    let config_path = run.config();
    tch::manual_seed(cfg.seed as i64);
    let mut network = Network::new(&cfg.model, job.device)?.with_precision(cfg.precision);
    network.model.config.camera = Some(training_camera(&data.val)?);
    if let Some(prefix) = &cfg.train_only {
        train_only(&network, prefix)?;
    }
    if cfg.freeze_encoder {
        freeze_encoder(&network)?;
    }
    // Frozen parts run in eval mode: their BatchNorm statistics must not move either.
    let train_mode = cfg.train_only.is_none();
    let select_by_nll = cfg.train_only.is_some() && network.model.has_uncertainty();
    let mut opt = Optimizer::new(&network.vs, cfg.optimizer.clone());
    let mut state = start(cfg, run, job, init, lead, &mut network, &mut opt)?;
    // Validation completes frames as inference does.
    let completer = Completer::from_network(network);
    let network = completer.network();
    if lead {
        write_atomic(&config_path, &serde_json::to_vec_pretty(cfg).expect("json"))?;
    }
    // As DDP: every replica starts from rank 0's variables (trainable and BatchNorm statistics).
    let mut variables: Vec<(String, Tensor)> = network.vs.variables().into_iter().collect();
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
            job.progress && lead,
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
            let b = batch?.to_device(job.device);
            let (pred, spread) = network.forward_dist(&b.rgb, &b.sparse, train_mode);
            let (loss, l) = batch_loss(cfg, &pred, spread.as_ref(), &b, train_mode, group)?;
            // A non-finite loss or gradient stops the run before it reaches a checkpoint: the
            // ones on disk stay the last good ones. The loss is checked every step; a NaN
            // gradient that slips into the weights makes the next loss NaN, so the gradients
            // (a full pass over them) are checked only before a step that is saved right after.
            let diverged = |what: &str| Error::Diverged {
                step: state.step + 1,
                epoch: epoch + 1,
                what: what.to_string(),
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
                || job.max_steps.is_some_and(|m| steps_here + 1 >= m);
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
                || job.max_steps.is_some_and(|m| steps_here >= m);
            if let (Some(g), true) = (group, saving) {
                g.check_replicas(&params)?;
                replica_checks += 1;
            }
            if lead && cfg.checkpoint_every > 0 && state.step % cfg.checkpoint_every == 0 {
                checkpoint::save_training(&run.last(), network, Some(&opt), &state)?;
            }
            if job.max_steps.is_some_and(|m| steps_here >= m) {
                if lead {
                    checkpoint::save_training(&run.last(), network, Some(&opt), &state)?;
                }
                bar.abandon();
                return Err(Error::Stopped { steps: steps_here });
            }
        }
        bar.finish_and_clear();
        if let Some(g) = group {
            g.check_replicas(&params)?;
            replica_checks += 1;
        }
        if !lead {
            state.next_epoch();
            // Rank 0 validates and saves meanwhile.
            if let Some(g) = group {
                g.barrier()?;
            }
            continue;
        }
        let line = end_epoch(
            cfg,
            data,
            run,
            &completer,
            &opt,
            &mut state,
            (lr, t0),
            select_by_nll,
        )?;
        if let Some(g) = group {
            g.barrier()?;
        }
        if job.progress {
            eprintln!("{line}");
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

/// The end of (0-based) epoch `state.epoch` on the lead: validation, the log line, `best`,
/// the epoch's weights and `last`, in that order. Returns the line for the console.
#[allow(clippy::too_many_arguments)]
fn end_epoch(
    cfg: &TrainConfig,
    data: &TrainData,
    run: &RunDir,
    completer: &Completer,
    opt: &Optimizer,
    state: &mut TrainState,
    (lr, t0): (f64, Instant),
    select_by_nll: bool,
) -> Result<String> {
    let epoch = state.epoch;
    let epoch_loss = if state.epoch_loss_count > 0 {
        state.epoch_loss_sum / state.epoch_loss_count as f64
    } else {
        f64::NAN
    };
    let val = evaluate(
        &Predictor::Network(completer),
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
    state.next_epoch();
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
        checkpoint::save_training(&run.best(), completer.network(), None, state)?;
    }
    if cfg.keep_epochs {
        checkpoint::save_training(&run.epoch(epoch), completer.network(), None, state)?;
    }
    checkpoint::save_training(&run.last(), completer.network(), Some(opt), state)?;
    let mut val_line = String::from("val");
    for name in TABLE_METRICS {
        let v = val
            .metrics
            .get(name)
            .expect("TABLE_METRICS are metric names");
        val_line.push_str(&format!(" {} {v:.4}", metric_label(name)));
    }
    Ok(format!(
        "epoch {}/{}: train loss {epoch_loss:.4}  {val_line}{}{}",
        epoch + 1,
        cfg.epochs,
        val.uncertainty.as_ref().map_or(String::new(), |u| format!(
            "  NLL {:.4} AUSE {:.4} cov90 {:.3}",
            u.network.nll, u.network.ause_rmse, u.network.cov90
        )),
        if improved { "  (best)" } else { "" }
    ))
}

/// Freezes the context network's encoder ([`TrainConfig::freeze_encoder`]).
fn freeze_encoder(network: &Network) -> Result<()> {
    let variant = network.model.config.variant;
    let frozen_prefix = format!("{}.encoder.", crate::model::prefix::CONTEXT);
    if !network.model.set_encoder_frozen(true) {
        return Err(Error::Config(format!(
            "freeze_encoder: the {variant} network has no context encoder"
        )));
    }
    for (name, t) in network.vs.variables() {
        if name.starts_with(&frozen_prefix) {
            let _ = t.shallow_clone().set_requires_grad(false);
        }
    }
    Ok(())
}

/// Freezes every variable of `network` whose name does not start with `prefix`
/// ([`TrainConfig::train_only`]).
fn train_only(network: &Network, prefix: &str) -> Result<()> {
    if prefix.starts_with(crate::model::prefix::UNCERTAINTY) && !network.model.has_uncertainty() {
        return Err(Error::Config(format!(
            "train_only = \"{prefix}\": the network has no uncertainty head (model.uncertainty = true)"
        )));
    }
    let mut trained = 0;
    for (name, t) in network.vs.variables() {
        let keep = name.starts_with(prefix);
        trained += keep as usize;
        let _ = t.shallow_clone().set_requires_grad(keep);
    }
    if trained == 0 {
        return Err(Error::Config(format!(
            "train_only = \"{prefix}\": no variable of the network starts with it"
        )));
    }
    Ok(())
}

/// The weights and state a run starts from: `RUN/last` when resuming, else `init` (on the lead;
/// the other ranks take the lead's weights after).
fn start(
    cfg: &TrainConfig,
    run: &RunDir,
    job: &TrainJob,
    init: &Init,
    lead: bool,
    network: &mut Network,
    opt: &mut Optimizer,
) -> Result<TrainState> {
    let mut state = TrainState::default();
    match (job.resume, resumable(run)) {
        (true, Some(dir)) => {
            let saved: TrainConfig = read_json(&run.config())?;
            if saved.model != cfg.model {
                return Err(Error::Config(format!(
                    "{}: --resume with a different model config than the run's",
                    run.config().display()
                )));
            }
            network.load_weights(&dir.join(checkpoint::WEIGHTS_FILE))?;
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
        (true, None) => {
            // A run killed before its first checkpoint left steps in the log that this start
            // repeats.
            if lead {
                truncate_log(&run.log(), &state)?;
            }
            eprintln!("nothing to resume in {}: starting afresh", run.0.display());
        }
        // The other ranks take rank 0's weights below.
        (false, _) if !lead => {}
        (false, _) => {
            if resumable(run).is_some() {
                return Err(Error::Invalid(format!(
                    "{} already holds a run: pass --resume to continue it or choose another --out",
                    run.0.display()
                )));
            }
            // As above: no checkpoint, so any steps in the log are from a killed start.
            truncate_log(&run.log(), &state)?;
            if let Some(path) = &init.pretrained {
                let Some(prefix) = crate::model::prefix::encoder(cfg.model.variant) else {
                    return Err(Error::Invalid(
                        "--pretrained: the sparse variant has no ResNet encoder".into(),
                    ));
                };
                let kind = match cfg.model.variant {
                    Variant::EarlyMa => Encoder::Resnet,
                    _ => cfg.model.context.encoder,
                };
                let n = crate::model::load_encoder(&network.vs, path, &prefix, kind)?;
                eprintln!("loaded {n} encoder tensors from {}", path.display());
            }
            for (dir, prefixes) in &init.parts {
                let prefixes: Vec<&str> = prefixes.iter().map(String::as_str).collect();
                let loaded = network.load_parts(dir, &prefixes, init.allow_partial)?;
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
    Ok(state)
}

/// The loss of one batch and its value for the log: the objective, plus the uncertainty head's
/// NLL when there is one (alone when only the head trains).
fn batch_loss(
    cfg: &TrainConfig,
    pred: &Tensor,
    spread: Option<&Tensor>,
    b: &crate::loader::Batch,
    train_mode: bool,
    group: Option<&super::distributed::ProcessGroup>,
) -> Result<(Tensor, f64)> {
    Ok(match (spread, train_mode) {
        // Only a part trains, with the depth fixed: the uncertainty head's NLL alone.
        (Some(scale), false) => step_nll(pred, scale, &b.depth, group)?,
        (Some(scale), true) => {
            let (mean, l) = step_loss(cfg.loss, pred, &b.depth, &b.sparse, group)?;
            // The head's inputs are detached: the NLL's gradient reaches it alone.
            let (nll, n) = step_nll(pred, scale, &b.depth, group)?;
            (mean + nll, l + n)
        }
        (None, _) => step_loss(cfg.loss, pred, &b.depth, &b.sparse, group)?,
    })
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
            size = (s.rgb.height(), s.rgb.width());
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
