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
}

impl From<tch::TchError> for Error {
    fn from(e: tch::TchError) -> Self {
        Error::Torch(e)
    }
}
