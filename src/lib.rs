//! depthfuse: dense depth from a planar LIDAR and one camera, after Fu, Dong, Mertz and Dolan,
//! "Depth Completion via Inductive Fusion of Planar LIDAR and Monocular Camera" (IROS 2020).
//!
//! This crate holds what runs on libtorch (through tch): the networks ([`model`]), checkpoints
//! and the [`Completer`] ([`checkpoint`]), the shipped models ([`models`]), training
//! ([`train`]), evaluation ([`eval`]), completion of frames and batches ([`complete`]), numeric
//! precision ([`precision`]) and the commands ([`cmd`], over [`demo`], [`reproduce`] and
//! [`bench`](mod@bench)). Everything else (datasets, sparsifiers, the planar LIDAR,
//! the scene generator, metrics, classical baselines, pictures) is in [`depthfuse_core`],
//! re-exported as [`core`].
//!
//! Completing one frame with the shipped indoor model (`examples/complete.rs` does the same
//! with files):
//!
//! ```
//! use depthfuse::core::synth::{SceneKind, SynthConfig, try_render};
//! use depthfuse::{Completer, tch::Device};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // A synthetic room with its planar LIDAR: an RGB image and a sparse depth map in metres.
//! let frame = try_render(&SynthConfig::new(SceneKind::Indoor, 128, 96, 1), 0)?;
//! let lidar = frame.sparse.as_ref().expect("synthetic frames carry their LIDAR");
//!
//! // A shipped model by name (or a run / checkpoint folder), on the CPU or a GPU.
//! let completer = Completer::open("indoor", Device::cuda_if_available())?;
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

pub mod bench;
pub mod checkpoint;
pub mod cmd;
pub mod complete;
pub mod convert;
pub mod demo;
pub mod device;
pub mod error;
pub mod eval;
#[cfg(feature = "fuzz")]
pub mod fuzz;
pub mod loader;
pub mod model;
pub mod models;
pub mod optim;
pub mod precision;
pub mod predictor;
pub mod profile;
pub mod reproduce;
pub mod scale;
pub mod train;
pub mod ui;

pub use checkpoint::Completer;
pub use depthfuse_core as core;
pub use error::{Error, Result};
pub use tch;
