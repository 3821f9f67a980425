//! depthfuse-core: everything in depthfuse that needs no libtorch.
//!
//! The layout follows the pipeline of Fu et al. (IROS 2020): images and camera geometry
//! ([`image`]), datasets and their augmentation ([`data`]), the planar LIDAR model ([`lidar`]),
//! the synthetic scene generator ([`synth`]), a dataset opened from its spec, on disk or
//! `synth:` ([`open`]), the standard metrics ([`metrics`]), the classical baselines
//! ([`baselines`]), pictures and plots ([`viz`]), and robots' scans and calibration
//! ([`robot`]).
//!
//! The modules form a stack, each importing only those below it: error, rng, image, lidar,
//! data, baselines, metrics, synth, open, robot, uncertainty, viz, report
//! (`tests/layout_core.rs` checks it, and that no source file is over 1,000 lines).
#![warn(missing_docs)]

pub mod baselines;
pub mod data;
pub mod error;
pub mod image;
pub mod lidar;
pub mod metrics;
pub mod open;
pub mod report;
pub mod rng;
pub mod robot;
pub mod synth;
pub mod uncertainty;
pub mod viz;

pub use error::{Error, Result};
pub use image::{DepthMap, Intrinsics, Rgb, Sample, Size};
pub use rng::Rng;
