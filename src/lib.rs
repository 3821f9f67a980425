//! depthfuse: dense depth from a planar LIDAR and one camera, after Fu, Dong, Mertz and Dolan,
//! "Depth Completion via Inductive Fusion of Planar LIDAR and Monocular Camera" (IROS 2020).
//!
//! This crate holds what runs on libtorch (through tch), in layers, each using only those above
//! it in this list:
//! - utilities: [`error`], [`precision`], [`device`], [`convert`] (images to tensors), [`ui`]
//!   (progress), [`profile`], [`optim`], [`loader`] (batches from datasets);
//! - [`model`]: the networks, their configurations and checkpoint folders
//!   ([`model::checkpoint::Network`]);
//! - [`infer`]: running a trained model, [`Completer`] (the shipped models, scale-aware
//!   inference, frames, batches, sequences and bags);
//! - [`eval`]: metrics over datasets, calibration of the uncertainty;
//! - [`train`]: training (which validates through [`eval`]).
//!
//! The `depthfuse` binary's commands sit on top. Everything that needs no libtorch (datasets,
//! sparsifiers, the planar LIDAR, the scene generator, metrics, classical baselines, ROS 2 bags,
//! pictures) is in [`depthfuse_core`], re-exported as [`core`].
//!
//! Completing one frame with the shipped indoor model (`examples/complete.rs` does the same
//! with files):
//!
//! ```
//! use depthfuse::core::synth::{SceneKind, SynthConfig, try_render};
//! use depthfuse::Completer;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // A synthetic room with its planar LIDAR: an RGB image and a sparse depth map in metres.
//! let frame = try_render(&SynthConfig::new(SceneKind::Indoor, 128, 96, 1), 0)?;
//! let lidar = frame.sparse.as_ref().expect("synthetic frames carry their LIDAR");
//!
//! // A shipped model by name (or a run / checkpoint folder), on the CPU or a GPU.
//! // (`depthfuse::device::cuda_if_available` first opens libtorch's CUDA part, which is
//! // loaded on request only.)
//! let completer = Completer::open("indoor", depthfuse::device::cuda_if_available())?;
//! let completion = completer.predict(&frame.rgb, lidar)?;
//! let dense = &completion.depth;
//! assert_eq!((dense.width(), dense.height()), (128, 96));
//! assert!(dense.data().iter().all(|&d| d > 0.0));
//! // A model with an uncertainty head also gives each pixel's standard deviation (metres).
//! if let Some(std) = &completion.std {
//!     assert!(std.data().iter().all(|&s| s > 0.0));
//! }
//! # Ok(())
//! # }
//! ```

pub mod convert;
pub mod device;
pub mod error;
pub mod eval;
#[cfg(feature = "fuzz")]
pub mod fuzz;
pub mod infer;
pub mod loader;
pub mod model;
pub mod node;
pub mod optim;
pub mod precision;
pub mod profile;
pub mod train;
pub mod ui;

pub use depthfuse_core as core;
pub use error::{Error, Result};
pub use infer::{Completer, Completion, FrameRef};
pub use tch;
