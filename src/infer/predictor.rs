//! What completes depth: a trained network or a classical method ([`Predictor`]), and the
//! choice a command makes between them before anything is loaded ([`PredictorSource`]).

use super::registry;
use crate::error::{Error, Result};
use crate::infer::scale::ScaleRule;
use crate::infer::{Completer, Completion, FrameRef};
use crate::loader::Prepared;
use crate::precision::Precision;
use depthfuse_core::baselines::Baseline;
use depthfuse_core::{DepthMap, Rgb};
use std::path::PathBuf;
use tch::Device;

/// Something that completes depth.
pub enum Predictor<'a> {
    /// A trained network.
    Network(&'a Completer),
    /// A learning-free method.
    Classical(Baseline),
}

impl Predictor<'_> {
    /// Name for tables: the variant or the baseline.
    pub fn name(&self) -> String {
        match self {
            Predictor::Network(c) => c.config().variant.to_string(),
            Predictor::Classical(b) => b.name().to_string(),
        }
    }

    /// Dense depth for one frame.
    ///
    /// # Errors
    /// Size mismatch, or no valid sparse point for a classical method.
    pub fn predict(&self, rgb: &Rgb, sparse: &DepthMap) -> Result<Completion> {
        match self {
            Predictor::Network(c) => c.predict(rgb, sparse),
            Predictor::Classical(b) => {
                sparse.check_size(rgb.width(), rgb.height(), "sparse depth")?;
                Ok(Completion {
                    depth: b.complete_frame(sparse)?,
                    std: None,
                })
            }
        }
    }

    /// Dense depth for one frame with its camera's intrinsics if known (a network uses them for
    /// its scale, [`crate::infer::scale`]; a classical method does not need them).
    ///
    /// # Errors
    /// Size mismatch, or no valid sparse point for a classical method.
    pub fn predict_frame(&self, frame: &FrameRef) -> Result<Completion> {
        match self {
            Predictor::Network(c) => Ok(c.complete(&[*frame])?.remove(0)),
            Predictor::Classical(_) => self.predict(frame.rgb, frame.sparse),
        }
    }

    /// Dense depth for prepared frames, in order, each with its own intrinsics (a network runs
    /// them at its training scale, [`crate::infer::scale`]); a network runs them as one batch when their
    /// sizes and cameras agree.
    pub fn predict_many(&self, items: &[Prepared]) -> Result<Vec<Completion>> {
        let frames: Vec<FrameRef> = items
            .iter()
            .map(|p| FrameRef {
                rgb: &p.sample.rgb,
                sparse: &p.sparse,
                intrinsics: Some(&p.sample.intrinsics),
            })
            .collect();
        match self {
            Predictor::Network(c) => match c.complete(&frames) {
                Err(Error::Unbatchable(_)) => {
                    frames.iter().map(|f| self.predict_frame(f)).collect()
                }
                other => other,
            },
            Predictor::Classical(_) => items
                .iter()
                .map(|p| self.predict(&p.sample.rgb, &p.sparse))
                .collect(),
        }
    }
}

/// A network checkpoint or a classical method.
#[derive(Clone, Debug)]
pub enum PredictorSource {
    /// A run or checkpoint folder, or a shipped model's name.
    Checkpoint(PathBuf),
    /// Nearest-neighbour fill or IP-Basic.
    Classical(Baseline),
    /// The shipped model that suits the input ([`crate::infer::registry::name_for_input`]; `complete`).
    Shipped,
}

impl PredictorSource {
    /// The choice of a command's `--checkpoint` / `--model` flags: the checkpoint, else the
    /// baseline; None when neither is given.
    pub fn from_flags(
        checkpoint: Option<&PathBuf>,
        baseline: Option<Baseline>,
    ) -> Option<PredictorSource> {
        match (checkpoint, baseline) {
            (Some(c), _) => Some(PredictorSource::Checkpoint(c.clone())),
            (None, b) => b.map(PredictorSource::Classical),
        }
    }

    /// Loads the network, if any; `sparse` is the input a [`PredictorSource::Shipped`] model
    /// is chosen for.
    pub(crate) fn load(
        &self,
        device: Device,
        precision: Precision,
        scale: ScaleRule,
        sparse: Option<&DepthMap>,
    ) -> Result<Loaded> {
        Ok(match self {
            PredictorSource::Checkpoint(p) => Loaded::Network(Box::new(
                Completer::builder(p)
                    .device(device)
                    .precision(precision)
                    .scale(scale)
                    .build()?,
            )),
            PredictorSource::Classical(b) => Loaded::Classical(*b),
            PredictorSource::Shipped => {
                let sparse = sparse.ok_or_else(|| {
                    Error::Invalid(
                        "a shipped model is chosen per input: give --checkpoint NAME".into(),
                    )
                })?;
                let dir = registry::require(registry::name_for_input(sparse)?)?;
                Loaded::Network(Box::new(
                    Completer::builder(dir)
                        .device(device)
                        .precision(precision)
                        .scale(scale)
                        .build()?,
                ))
            }
        })
    }
}

/// A loaded [`PredictorSource`].
pub(crate) enum Loaded {
    Network(Box<Completer>),
    Classical(Baseline),
}

impl Loaded {
    pub(crate) fn predictor(&self) -> Predictor<'_> {
        match self {
            Loaded::Network(c) => Predictor::Network(c),
            Loaded::Classical(b) => Predictor::Classical(*b),
        }
    }

    pub(crate) fn network(&self) -> Option<&Completer> {
        match self {
            Loaded::Network(c) => Some(c),
            Loaded::Classical(_) => None,
        }
    }
}
