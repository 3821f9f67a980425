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
    /// libtorch refused an operation.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// Inputs that do not fit together.
    #[error("{0}")]
    Invalid(String),
}
