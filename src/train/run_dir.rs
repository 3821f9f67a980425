//! A run folder: `train.json`, `log.jsonl`, the `last` / `best` / `epochs/NNN` checkpoints,
//! `summary.json`, and the lock that keeps a second process out. What a resume reads back
//! ([`TrainState`]) and how the log is cut back to it.

use crate::error::{Error, Result};
use crate::model::checkpoint;
use depthfuse_core::image::write_atomic;
use depthfuse_core::metrics::Metrics;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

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
    /// Validation NLL of `best` in a run that chooses it by NLL ([`TrainConfig::train_only`](super::TrainConfig::train_only)).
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

impl TrainState {
    /// Moves on to the next epoch: its batches and loss sums start at zero.
    pub fn next_epoch(&mut self) {
        self.epoch += 1;
        self.batch_in_epoch = 0;
        self.epoch_loss_sum = 0.0;
        self.epoch_loss_count = 0;
    }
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
    /// Val NLL of the best epoch when chosen by it ([`TrainConfig::train_only`](super::TrainConfig::train_only)).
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

/// Where a run keeps its files.
pub struct RunDir(pub PathBuf);

impl RunDir {
    /// `RUN/epochs/NNN`: the weights at the end of (0-based) epoch `epoch`
    /// ([`TrainConfig::keep_epochs`](super::TrainConfig::keep_epochs)).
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
    /// `RUN/train.json`: the run's whole config.
    pub fn config(&self) -> PathBuf {
        self.0.join("train.json")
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
pub(super) fn resumable(run: &RunDir) -> Option<PathBuf> {
    checkpoint::resumable(&run.last())
}

/// Cuts `RUN/log.jsonl` back to what the checkpoint being resumed had done (steps up to
/// `state.step`, epochs before `state.epoch`), so the steps a kill made the run repeat are logged
/// once. A line torn by the kill is dropped.
pub(super) fn truncate_log(path: &Path, state: &TrainState) -> Result<()> {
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

pub(super) fn append_log(path: &Path, value: serde_json::Value) -> Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| depthfuse_core::Error::io(path, e))?;
    writeln!(f, "{value}").map_err(|e| Error::Core(depthfuse_core::Error::io(path, e)))
}

/// Reads a JSON file of the run (`train.json`, `state.json`).
pub(super) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| depthfuse_core::Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::Model(format!("{}: {e}", path.display())))
}
