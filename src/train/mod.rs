//! Training: a job from the flags ([`TrainJob`]: one run, the paper's stages, training on, or
//! the uncertainty head alone), its config ([`config`]), the run folder with its lock, log,
//! checkpoints and resume ([`run_dir`]), the loop ([`fit`](mod@fit)), the objective ([`loss`]), the
//! loss plot, and data-parallel training ([`distributed`], started by [`launch`]).
//!
//! The loop minimises masked L1 on valid ground truth (or the prior-relative L1), with SGD with
//! momentum or Adam under a step schedule, validates each epoch, logs JSONL, and writes `last`
//! and `best` checkpoints atomically, so a killed run resumes where it stopped (same data
//! order, optimizer state, step).
//!
//! The paper's staged training: `context` trains the context network alone (the `rgb` variant),
//! `depth` the depth network alone (`sparse`), `fusion` the whole inductive network initialised
//! from the two; `all` runs the three in order.

pub mod config;
pub mod distributed;
pub mod fit;
pub mod job;
pub mod launch;
pub mod loss;
mod plot;
pub mod run_dir;

pub use config::{Loss, TrainConfig, TrainOverrides, resolve_config};
pub use fit::{Init, TrainData, fit};
pub use job::{StageKind, TrainJob};
pub use loss::{masked_l1, step_loss, step_nll};
pub use run_dir::{RunDir, RunLock, TrainState, TrainSummary};
