//! Datasets: readers for NYU-v2 (sparse-to-dense h5), KITTI depth completion and the depthfuse
//! folder format (with its writer), the sparsifiers, and the field's augmentation.

pub mod folder;
pub mod kitti;
pub mod nyu;
pub mod sparsify;
pub mod transform;

use crate::error::Result;
use crate::image::Sample;
use serde::{Deserialize, Serialize};

/// Which part of a dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training frames.
    Train,
    /// Validation frames.
    Val,
}

impl Split {
    /// The folder name of this split (`train` or `val`).
    pub fn dir_name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
        }
    }
}

/// A random-access, thread-safe collection of frames read lazily from disk.
pub trait Dataset: Send + Sync {
    /// Number of frames.
    fn len(&self) -> usize;
    /// True when there are no frames.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Reads frame `index` (0-based). NaN or negative depth is set to 0 (invalid).
    ///
    /// # Errors
    /// A missing or corrupt file, named in the message.
    fn get(&self, index: usize) -> Result<Sample>;
    /// True when frames carry their own sparse depth (LIDAR), so the `dataset` sparsifier applies.
    fn has_sparse(&self) -> bool;
    /// One line for logs: format, root, split, frame count.
    fn describe(&self) -> String;
}
