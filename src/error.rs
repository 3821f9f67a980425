//! Errors of the depthfuse library (the CLI wraps them in anyhow with context).

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Errors of the network, checkpoints, training and evaluation.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// From data, simulation, metrics or pictures.
    #[error(transparent)]
    Core(#[from] depthfuse_core::Error),
    /// A configuration value that cannot be used; the message names the field.
    #[error("config: {0}")]
    Config(String),
    /// A checkpoint or weight file problem; the message names the file.
    #[error("{0}")]
    Model(String),
    /// libtorch refused an operation. (Not a `source`: its message is already in this one.)
    #[error("libtorch: {0}")]
    Torch(tch::TchError),
    /// Inputs that do not fit together.
    #[error("{0}")]
    Invalid(String),
    /// A training step's loss or gradient was not finite; the checkpoints on disk are the
    /// last good ones.
    #[error(
        "training diverged at step {step} (epoch {epoch}): {what}; the last good checkpoint is kept \
         (lower the learning rate, then --resume or start afresh)"
    )]
    Diverged {
        /// The optimizer step (1-based) that diverged.
        step: usize,
        /// Its epoch (1-based).
        epoch: usize,
        /// The loss value, or which gradient.
        what: String,
    },
    /// Training stopped after the steps it was asked for (`max_steps`), leaving `RUN/last` to
    /// resume from.
    #[error("stopped after {steps} steps as asked (resume with --resume)")]
    Stopped {
        /// Steps done in this invocation.
        steps: usize,
    },
    /// Frames that cannot run as one batch (other sizes or cameras, or one frame's own
    /// problem): callers complete them one by one instead, which reports each frame's error.
    #[error("{0}")]
    Unbatchable(String),
}

impl From<tch::TchError> for Error {
    fn from(e: tch::TchError) -> Self {
        Error::Torch(e)
    }
}
