//! One `train` invocation, from flags to the loop ([`TrainJob`]): which data, where, resumed or
//! not, and what the weights start from: nothing, a trained model (training on), the paper's
//! stages (`context`, `depth`, `fusion` from the two, or `all` in turn), or a fixed network
//! whose uncertainty head trains alone.

use super::distributed::ProcessGroup;
use super::fit::{Init, TrainData, fit};
use super::{RunDir, TrainConfig, TrainSummary};
use crate::error::{Error, Result};
use crate::infer::registry::resolve_checkpoint;
use crate::model::checkpoint::Network;
use crate::model::{Prior, Variant, prefix};
use depthfuse_core::Size;
use depthfuse_core::data::transform::TransformConfig;
use depthfuse_core::data::{Sparsifier, Split};
use depthfuse_core::open::open_with_format;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tch::Device;

/// Which part of the paper's staged training (`train --stage`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum StageKind {
    /// The context network alone (variant `rgb`).
    Context,
    /// The depth network alone (variant `sparse`).
    Depth,
    /// The whole network from --init-context and --init-depth.
    Fusion,
    /// context, depth, then fusion, in RUN/context, RUN/depth, RUN/fusion.
    All,
    /// The uncertainty head of the trained network --init, which stays fixed (Laplace NLL).
    Uncertainty,
}

/// Everything a `train` invocation asks beyond the config ([`TrainConfig`]).
pub struct TrainJob {
    /// Dataset spec (`DIR`, `DIR:nyu|kitti|folder`, `synth:...`).
    pub data: String,
    /// Sparse input.
    pub sparsifier: Sparsifier,
    /// Training crop (None: the dataset's convention).
    pub size: Option<Size>,
    /// The run folder (with `--stage all`, the folder of the three stages' runs).
    pub out: PathBuf,
    /// Where the network trains.
    pub device: Device,
    /// Continue the run in `out` from its last checkpoint.
    pub resume: bool,
    /// One stage of the paper's staged training, or None: the config's network as one run.
    pub stage: Option<StageKind>,
    /// The run (or checkpoint) whose context network initialises `--stage fusion`.
    pub init_context: Option<PathBuf>,
    /// The run (or checkpoint) whose depth network initialises `--stage fusion`.
    pub init_depth: Option<PathBuf>,
    /// A trained model: without a stage, training goes on from all its weights; with
    /// `--stage uncertainty`, its head trains alone.
    pub init: Option<PathBuf>,
    /// Let a staged init copy only the tensors that fit (names and shapes).
    pub allow_partial_init: bool,
    /// Torchvision ResNet weights (safetensors) for the encoder of a fresh run.
    pub pretrained: Option<PathBuf>,
    /// Stop after this many optimizer steps in this invocation (tests of resume; None = run).
    pub max_steps: Option<usize>,
    /// Show progress bars and epoch lines.
    pub progress: bool,
    /// The data-parallel group this process trains in (None: a single process).
    pub group: Option<Arc<ProcessGroup>>,
}

impl TrainJob {
    /// A fresh single-process run of the config's network on `data` into `out`, with progress.
    pub fn new(data: &str, sparsifier: Sparsifier, out: &Path, device: Device) -> TrainJob {
        TrainJob {
            data: data.to_string(),
            sparsifier,
            size: None,
            out: out.to_path_buf(),
            device,
            resume: false,
            stage: None,
            init_context: None,
            init_depth: None,
            init: None,
            allow_partial_init: false,
            pretrained: None,
            max_steps: None,
            progress: true,
            group: None,
        }
    }

    /// Checks that the inits fit the stage.
    ///
    /// # Errors
    /// `--init-context` / `--init-depth` without `--stage fusion`, or `--init` with a stage
    /// other than `uncertainty`.
    fn check(&self) -> Result<()> {
        if self.stage.is_none() && (self.init_context.is_some() || self.init_depth.is_some()) {
            return Err(Error::Invalid(
                "--init-context / --init-depth only apply to --stage fusion".into(),
            ));
        }
        if !matches!(self.stage, None | Some(StageKind::Uncertainty)) && self.init.is_some() {
            return Err(Error::Invalid(
                "--init applies to a plain run (training on from a model) or --stage uncertainty"
                    .into(),
            ));
        }
        Ok(())
    }

    /// Trains under `cfg`: one run, or the stages in turn. Returns the (last) run's summary.
    ///
    /// # Errors
    /// A bad combination of stage and inits, unreadable data or models, and the loop's errors.
    pub fn run(&self, cfg: &TrainConfig) -> Result<TrainSummary> {
        self.check()?;
        let (train_ds, format, native) = open_with_format(&self.data, Split::Train)?;
        let (val_ds, _, _) = open_with_format(&self.data, Split::Val)?;
        self.sparsifier.check_for(train_ds.as_ref())?;
        let data = TrainData::new(
            train_ds,
            val_ds,
            TransformConfig::for_format(format, self.size, native),
            self.sparsifier.clone(),
            cfg,
        )?;
        let out = &self.out;
        match (self.stage, &self.init) {
            (None, Some(model)) => self.train_on(cfg, &data, model),
            (None, None) => self.run_one(cfg, &data, cfg.model.variant, out, vec![]),
            (Some(StageKind::Context), _) => self.run_one(cfg, &data, Variant::Rgb, out, vec![]),
            (Some(StageKind::Depth), _) => self.run_one(cfg, &data, Variant::Sparse, out, vec![]),
            (Some(StageKind::Uncertainty), model) => {
                let Some(model) = model else {
                    return Err(Error::Invalid(
                        "--stage uncertainty needs --init MODEL (a shipped name, run or checkpoint)"
                            .into(),
                    ));
                };
                self.train_head(cfg, &data, model)
            }
            (Some(StageKind::Fusion), _) => {
                let (Some(c), Some(d)) = (&self.init_context, &self.init_depth) else {
                    return Err(Error::Invalid(
                        "--stage fusion needs --init-context RUN1 and --init-depth RUN2".into(),
                    ));
                };
                let parts = fusion_parts(c, d)?;
                self.run_one(cfg, &data, fusion_variant(cfg.model.variant)?, out, parts)
            }
            (Some(StageKind::All), _) => {
                let (ctx, dep, fus) = (out.join("context"), out.join("depth"), out.join("fusion"));
                for (variant, run) in [(Variant::Rgb, &ctx), (Variant::Sparse, &dep)] {
                    // A finished stage (summary.json written) is kept when resuming.
                    if !(self.resume && run.join("summary.json").exists()) {
                        self.run_one(cfg, &data, variant, run, vec![])?;
                    }
                }
                let parts = fusion_parts(&ctx, &dep)?;
                self.run_one(cfg, &data, fusion_variant(cfg.model.variant)?, &fus, parts)
            }
        }
    }

    /// One run of `variant` (a stage, or the whole network) into `run`, its weights from
    /// `parts` (none: fresh, with the encoder from `--pretrained` if given).
    fn run_one(
        &self,
        cfg: &TrainConfig,
        data: &TrainData,
        variant: Variant,
        run: &Path,
        parts: Vec<(PathBuf, Vec<String>)>,
    ) -> Result<TrainSummary> {
        let mut c = cfg.clone();
        c.model.variant = variant;
        if variant == Variant::Rgb {
            // The context stage trains the RGB-only context network; a dense prior enters the
            // fusion network, which the context weights then initialise unchanged.
            c.model.prior = Prior::None;
        }
        if self.progress {
            eprintln!(
                "training {variant} on {} -> {}",
                data.train.dataset.describe(),
                run.display()
            );
        }
        // ImageNet-style encoder weights go to the stage that trains the encoder from scratch.
        let pretrained = if variant == Variant::Sparse || !parts.is_empty() {
            None
        } else {
            self.pretrained.clone()
        };
        let init = Init {
            parts,
            allow_partial: self.allow_partial_init,
            pretrained,
        };
        fit(&c, data, &RunDir(run.to_path_buf()), self, &init)
    }

    /// Longer training of a trained network: every tensor from it, a fresh optimizer.
    fn train_on(&self, cfg: &TrainConfig, data: &TrainData, model: &Path) -> Result<TrainSummary> {
        let dir = resolve_checkpoint(model)?;
        let mut c = cfg.clone();
        let head = c.model.uncertainty;
        c.model = Network::read_config(&dir)?;
        // Its head and calibration fitted the weights it had: the head is left out (train one
        // afterwards with --stage uncertainty) unless the config asks for it.
        c.model.calibration = None;
        c.model.uncertainty = head;
        if self.progress {
            eprintln!(
                "training on from {} on {} -> {}",
                dir.display(),
                data.train.dataset.describe(),
                self.out.display()
            );
        }
        // Every tensor of the network; a head in the file is left behind when this has none.
        let prefixes: Vec<String> = if c.model.uncertainty {
            vec![String::new()]
        } else {
            [prefix::CONTEXT, prefix::DEPTH, prefix::FUSION, prefix::MA]
                .map(|p| format!("{p}."))
                .to_vec()
        };
        let init = Init {
            parts: vec![(dir, prefixes)],
            allow_partial: self.allow_partial_init,
            pretrained: None,
        };
        fit(&c, data, &RunDir(self.out.clone()), self, &init)
    }

    /// The uncertainty head of a trained network, which stays as it is.
    fn train_head(
        &self,
        cfg: &TrainConfig,
        data: &TrainData,
        model: &Path,
    ) -> Result<TrainSummary> {
        let dir = resolve_checkpoint(model)?;
        let mut c = cfg.clone();
        // The trained network as it is, with a head; its calibration is fitted afresh after.
        c.model = Network::read_config(&dir)?;
        c.model.uncertainty = true;
        c.model.calibration = None;
        c.train_only = Some(format!("{}.", prefix::UNCERTAINTY));
        if self.progress {
            eprintln!(
                "training the uncertainty head of {} on {} -> {}",
                dir.display(),
                data.train.dataset.describe(),
                self.out.display()
            );
        }
        // Every variable but the new head's comes from the model (the partial load lists the
        // head as left initialised).
        let init = Init {
            parts: vec![(dir, vec![String::new()])],
            allow_partial: true,
            pretrained: None,
        };
        fit(&c, data, &RunDir(self.out.clone()), self, &init)
    }
}

/// The fusion stage's weights: the context network of one run, the depth network of another.
fn fusion_parts(context: &Path, depth: &Path) -> Result<Vec<(PathBuf, Vec<String>)>> {
    Ok(vec![
        (
            resolve_checkpoint(context)?,
            vec![prefix::CONTEXT_VARS.to_string()],
        ),
        (
            resolve_checkpoint(depth)?,
            vec![prefix::DEPTH_VARS.to_string()],
        ),
    ])
}

/// The fusion stage trains `inductive` or the `late` ablation, both built from the two parts.
fn fusion_variant(v: Variant) -> Result<Variant> {
    match v {
        Variant::Inductive | Variant::Late => Ok(v),
        other => Err(Error::Invalid(format!(
            "--stage fusion trains inductive or late, not {other}"
        ))),
    }
}
