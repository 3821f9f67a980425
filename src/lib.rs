//! depthfuse: dense depth from a planar LIDAR and one camera, after Fu, Dong, Mertz and Dolan,
//! "Depth Completion via Inductive Fusion of Planar LIDAR and Monocular Camera" (IROS 2020).
//!
//! This crate holds what runs on libtorch (through tch): the networks ([`model`]), checkpoints
//! ([`checkpoint`]), training ([`train`]), evaluation ([`eval`]), the commands ([`app`], [`demo`], [`bench`]). Everything else (datasets, sparsifiers,
//! the planar LIDAR, the scene generator, metrics, classical baselines, pictures) is in
//! [`depthfuse_core`], re-exported as [`core`].

pub mod app;
pub mod bench;
pub mod checkpoint;
pub mod demo;
pub mod error;
pub mod eval;
pub mod loader;
pub mod model;
pub mod models;
pub mod optim;
pub mod precision;
pub mod reproduce;
pub mod train;

pub use depthfuse_core as core;
pub use error::{Error, Result};
pub use tch;
