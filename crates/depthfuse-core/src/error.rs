//! The one error type of depthfuse-core. Every message names the file or spec and the values.

use std::path::PathBuf;

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Errors of depthfuse-core.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {os_error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error (in the message, so not also a `source`: printed once).
        os_error: std::io::Error,
    },
    /// A file exists but its content is not what it must be (corrupt PNG, wrong dtype, sizes...).
    #[error("{path}: {problem}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the values found.
        problem: String,
    },
    /// A dataset as a whole is unusable (empty split, unknown layout...).
    #[error("dataset {root}: {problem}")]
    Dataset {
        /// The dataset root.
        root: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A spec string (sparsifier, LIDAR, size...) does not parse.
    #[error("bad spec `{spec}`: {field}: {problem}")]
    Spec {
        /// The whole spec as given.
        spec: String,
        /// The field that is wrong.
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// Arguments that do not fit together (size mismatch, zero points, no valid depth...).
    #[error("{0}")]
    Invalid(String),
}

impl Error {
    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, os_error: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            os_error,
        }
    }
    /// An [`Error::Format`] for `path`.
    pub fn format(path: impl Into<PathBuf>, problem: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            problem: problem.into(),
        }
    }
    /// An [`Error::Spec`].
    pub fn spec(spec: &str, field: &str, problem: impl Into<String>) -> Self {
        Error::Spec {
            spec: spec.to_string(),
            field: field.to_string(),
            problem: problem.into(),
        }
    }
}
