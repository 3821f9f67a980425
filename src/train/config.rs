//! The config of a run (`RUN/train.json`): the network, the optimizer and schedule, the length
//! and the objective; presets' recipes, and the merge of preset, TOML file and flags.

use crate::error::{Error, Result};
use crate::model::{Encoder, ModelConfig, Preset, Prior, Variant};
use crate::optim::{OptimizerConfig, OptimizerKind};
use crate::precision::Precision;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Everything a training run depends on; saved as `RUN/train.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// The network.
    pub model: ModelConfig,
    /// Optimizer and schedule.
    pub optimizer: OptimizerConfig,
    /// Epochs.
    pub epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// Base seed (weights init, data order, augmentation, sparse sampling).
    pub seed: u64,
    /// Threads preparing samples.
    pub workers: usize,
    /// Save `last` every this many steps as well as at each epoch end (0 = epoch ends only).
    pub checkpoint_every: usize,
    /// Use at most this many training frames (None = all).
    pub train_limit: Option<usize>,
    /// Validate on at most this many frames (None = all).
    pub val_limit: Option<usize>,
    /// Arithmetic of the forward and backward passes (weights and optimizer state stay fp32).
    pub precision: Precision,
    /// What a step minimises ([`Loss`]).
    pub loss: Loss,
    /// Also keep the weights of every epoch end in `RUN/epochs/NNN/` (learning curves on other
    /// data, after the run).
    pub keep_epochs: bool,
    /// Train only the variables whose names start with this (e.g. `uncertainty.` for the
    /// uncertainty stage); the rest is frozen and runs in eval mode (BatchNorm statistics
    /// fixed), so the depth cannot change. The step then minimises the uncertainty head's
    /// Laplace NLL alone, and `best` is the epoch of the lowest val NLL. None: all train.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub train_only: Option<String>,
    /// Keep the context network's encoder as it starts (from `--pretrained`, say): its
    /// variables get no gradient and it runs in eval mode, so its BatchNorm statistics stay too.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub freeze_encoder: bool,
}

/// The training objective.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Loss {
    /// Masked L1 over every valid pixel of the batch (the paper's).
    #[default]
    L1,
    /// Each frame's masked L1 divided by that of the nearest-fill prior on the same frame, then
    /// averaged over frames: every frame weighs by how much there is to gain on it, so sparse
    /// frames with large errors (a planar scan line) do not own the gradient of a mixed batch.
    /// 1.0 = as good as nearest fill.
    PriorRelative,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            model: ModelConfig::default(),
            optimizer: OptimizerConfig::default(),
            epochs: 30,
            batch: 8,
            seed: 0,
            workers: 2,
            checkpoint_every: 200,
            train_limit: None,
            val_limit: None,
            precision: Precision::Fp32,
            loss: Loss::L1,
            keep_epochs: false,
            train_only: None,
            freeze_encoder: false,
        }
    }
}

impl TrainConfig {
    /// A preset's whole recipe: its network for `variant` and the optimizer, schedule and length
    /// it was validated with, for a run of `epochs` (None: the preset's own length).
    ///
    /// - `paper`: the paper's SGD, lr 0.01, momentum 0.9, weight decay 1e-4, lr x0.1 every 5
    ///   epochs, 30 epochs of batch 8 (= [`TrainConfig::default`]).
    /// - `small` and `tiny` (CPU budgets of a few hundred steps, where Adam converges far faster
    ///   than SGD): Adam, lr 1e-3, weight decay 1e-4, lr x0.3 once halfway, 8 epochs of batch 8
    ///   (what the demo validated).
    pub fn preset(preset: Preset, variant: Variant, epochs: Option<usize>) -> TrainConfig {
        let mut c = TrainConfig {
            model: ModelConfig::preset(preset, variant),
            ..TrainConfig::default()
        };
        match preset {
            Preset::Paper => {}
            Preset::Small | Preset::Tiny => {
                c.epochs = 8;
                c.optimizer.kind = OptimizerKind::Adam;
                c.optimizer.lr = 1e-3;
                c.optimizer.lr_gamma = 0.3;
            }
        }
        if let Some(e) = epochs {
            c.epochs = e;
        }
        if preset != Preset::Paper {
            c.optimizer.lr_step_epochs = c.epochs.div_ceil(2).max(1);
        }
        c
    }
}

impl TrainConfig {
    /// Checks every field a run depends on: the network ([`ModelConfig::validate`]), batch and
    /// workers within 1..=1024, a finite positive learning rate and decay, betas and momentum in
    /// [0, 1).
    ///
    /// # Errors
    /// [`Error::Config`] naming the field.
    pub fn validate(&self) -> Result<()> {
        self.model.validate()?;
        let bad = |field: &str, why: String| Err(Error::Config(format!("{field}: {why}")));
        let o = &self.optimizer;
        for (field, v) in [("batch", self.batch), ("workers", self.workers)] {
            if !(1..=1024).contains(&v) {
                return bad(field, format!("{v} is outside 1..=1024"));
            }
        }
        for (field, v) in [("optimizer.lr", o.lr), ("optimizer.lr_gamma", o.lr_gamma)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("{v} must be a finite number > 0"));
            }
        }
        if !(o.weight_decay.is_finite() && o.weight_decay >= 0.0) {
            return bad(
                "optimizer.weight_decay",
                format!("{} must be finite and >= 0", o.weight_decay),
            );
        }
        for (field, v) in [
            ("optimizer.momentum", o.momentum),
            ("optimizer.betas[0]", o.betas.0),
            ("optimizer.betas[1]", o.betas.1),
        ] {
            if !(0.0..1.0).contains(&v) {
                return bad(field, format!("{v} must be in [0, 1)"));
            }
        }
        Ok(())
    }
}

/// Command-line values that override a config (None: not given).
#[derive(Clone, Debug, Default)]
pub struct TrainOverrides {
    /// Start from this preset's recipe ([`TrainConfig::preset`]).
    pub preset: Option<Preset>,
    /// Network variant.
    pub variant: Option<Variant>,
    /// Dense prior.
    pub prior: Option<Prior>,
    /// Epochs.
    pub epochs: Option<usize>,
    /// Batch size.
    pub batch: Option<usize>,
    /// Seed.
    pub seed: Option<u64>,
    /// Loader threads.
    pub workers: Option<usize>,
    /// Optimizer.
    pub optimizer: Option<OptimizerKind>,
    /// Initial learning rate.
    pub lr: Option<f64>,
    /// Training frames.
    pub train_limit: Option<usize>,
    /// Validation frames.
    pub val_limit: Option<usize>,
    /// Precision.
    pub precision: Option<Precision>,
    /// The context network's encoder.
    pub encoder: Option<Encoder>,
    /// Keep the encoder frozen ([`TrainConfig::freeze_encoder`]); `false` leaves the file's.
    pub freeze_encoder: bool,
}

/// The config of a `train` invocation. Later sources override earlier ones, field by field:
/// the paper's defaults, or the `--preset` recipe ([`TrainConfig::preset`], its schedule fitted
/// to the run's epochs); then the TOML file `file` (a [`TrainConfig`], any subset of fields);
/// then the flags in `o`.
///
/// # Errors
/// An unreadable or invalid file (unknown field, wrong type), naming the file.
pub fn resolve_config(file: Option<&Path>, o: &TrainOverrides) -> Result<TrainConfig> {
    let table = match file {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).map_err(|e| depthfuse_core::Error::io(path, e))?;
            let bad = |e: &dyn std::fmt::Display| Error::Config(format!("{}: {e}", path.display()));
            // Parsed as a whole config first for toml's messages (line, unknown field).
            toml::from_str::<TrainConfig>(&text).map_err(|e| bad(&e))?;
            let table: toml::Table = toml::from_str(&text).map_err(|e| bad(&e))?;
            // JSON, which the merge goes through, has no NaN or infinity: name them here.
            if let Some(key) = non_finite_key(&toml::Value::Table(table.clone()), "") {
                return Err(bad(&format!("{key}: not a finite number")));
            }
            Some((path, serde_json::to_value(table).map_err(|e| bad(&e))?))
        }
        None => None,
    };
    let file_epochs = table
        .as_ref()
        .and_then(|(_, t)| t.get("epochs"))
        .and_then(|e| e.as_u64())
        .map(|e| e as usize);
    // The preset is built for the run's variant (presets differ by variant: rgb has no prior).
    let file_variant = table
        .as_ref()
        .and_then(|(_, t)| t.get("model")?.get("variant").cloned())
        .and_then(|v| serde_json::from_value::<Variant>(v).ok());
    let variant = o.variant.or(file_variant).unwrap_or(Variant::Inductive);
    let base = match o.preset {
        Some(p) => TrainConfig::preset(p, variant, o.epochs.or(file_epochs)),
        None => TrainConfig::default(),
    };
    let mut cfg = match table {
        Some((path, t)) => {
            let mut merged = serde_json::to_value(&base).expect("config serialises");
            merge_json(&mut merged, t);
            serde_json::from_value(merged)
                .map_err(|e| Error::Config(format!("{}: {e}", path.display())))?
        }
        None => base,
    };
    macro_rules! set {
        ($field:expr, $value:expr) => {
            if let Some(v) = $value {
                $field = v;
            }
        };
    }
    set!(cfg.model.variant, o.variant);
    set!(cfg.model.prior, o.prior);
    set!(cfg.epochs, o.epochs);
    set!(cfg.batch, o.batch);
    set!(cfg.seed, o.seed);
    set!(cfg.workers, o.workers);
    set!(cfg.optimizer.kind, o.optimizer);
    set!(cfg.optimizer.lr, o.lr);
    set!(cfg.precision, o.precision);
    set!(cfg.model.context.encoder, o.encoder);
    cfg.freeze_encoder |= o.freeze_encoder;
    if o.train_limit.is_some() {
        cfg.train_limit = o.train_limit;
    }
    if o.val_limit.is_some() {
        cfg.val_limit = o.val_limit;
    }
    match (cfg.validate(), file) {
        (Err(e), Some(path)) => Err(Error::Config(format!("{}: {e}", path.display()))),
        (result, _) => result.map(|()| cfg),
    }
}

/// The dotted key of the first NaN or infinite float in a TOML value, if any.
fn non_finite_key(v: &toml::Value, key: &str) -> Option<String> {
    let join = |k: &str| {
        if key.is_empty() {
            k.to_string()
        } else {
            format!("{key}.{k}")
        }
    };
    match v {
        toml::Value::Float(f) if !f.is_finite() => Some(key.to_string()),
        toml::Value::Table(t) => t.iter().find_map(|(k, v)| non_finite_key(v, &join(k))),
        toml::Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, v)| non_finite_key(v, &format!("{key}[{i}]"))),
        _ => None,
    }
}

/// Writes `over` into `base`: objects key by key (recursively), anything else replaced.
fn merge_json(base: &mut serde_json::Value, over: serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge_json(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_carry_their_training_recipe() {
        let small = TrainConfig::preset(Preset::Small, Variant::Inductive, None);
        assert_eq!(
            small.model,
            ModelConfig::preset(Preset::Small, Variant::Inductive)
        );
        assert_eq!(small.optimizer.kind, OptimizerKind::Adam);
        assert_eq!(small.optimizer.lr, 1e-3);
        assert_eq!(small.epochs, 8);
        assert_eq!(
            (small.optimizer.lr_step_epochs, small.optimizer.lr_gamma),
            (4, 0.3)
        );
        // The schedule follows the run's length: one decay halfway.
        let long = TrainConfig::preset(Preset::Small, Variant::Late, Some(20));
        assert_eq!((long.epochs, long.optimizer.lr_step_epochs), (20, 10));
        assert_eq!(long.model.variant, Variant::Late);
        assert_eq!(
            TrainConfig::preset(Preset::Tiny, Variant::Sparse, Some(1))
                .optimizer
                .lr_step_epochs,
            1
        );
        // The paper: SGD 0.01, momentum 0.9, weight decay 1e-4, x0.1 every 5 epochs, 30 epochs.
        let paper = TrainConfig::preset(Preset::Paper, Variant::Inductive, Some(12));
        let o = &paper.optimizer;
        assert_eq!(o.kind, OptimizerKind::Sgd);
        assert_eq!((o.lr, o.momentum, o.weight_decay), (0.01, 0.9, 1e-4));
        assert_eq!((o.lr_step_epochs, o.lr_gamma), (5, 0.1));
        assert_eq!(paper.epochs, 12);
        assert_eq!(
            TrainConfig::preset(Preset::Paper, Variant::Inductive, None),
            TrainConfig::default()
        );
    }

    #[test]
    fn a_config_file_overrides_the_preset_and_flags_override_both() {
        let dir = tempfile::tempdir().unwrap();
        let small = TrainOverrides {
            preset: Some(Preset::Small),
            ..Default::default()
        };
        // `train --preset small` gets the preset's optimizer.
        let cfg = resolve_config(None, &small).unwrap();
        assert_eq!(
            (cfg.optimizer.kind, cfg.optimizer.lr),
            (OptimizerKind::Adam, 1e-3)
        );
        assert_eq!(cfg.model.context.resnet, 18);
        // No preset: the paper's recipe, as before.
        let cfg = resolve_config(None, &TrainOverrides::default()).unwrap();
        assert_eq!(
            (cfg.optimizer.kind, cfg.optimizer.lr),
            (OptimizerKind::Sgd, 0.01)
        );
        // A file sets some fields; the preset keeps the others.
        let file = dir.path().join("cfg.toml");
        std::fs::write(
            &file,
            "epochs = 10\n[optimizer]\nlr = 0.005\n[model]\nprior = \"nearest\"\n[model.fusion]\nchannels = 24\n",
        )
        .unwrap();
        let cfg = resolve_config(Some(&file), &small).unwrap();
        assert_eq!(cfg.optimizer.kind, OptimizerKind::Adam);
        assert_eq!(cfg.optimizer.lr, 0.005);
        assert_eq!((cfg.epochs, cfg.optimizer.lr_step_epochs), (10, 5));
        assert_eq!(cfg.model.prior, Prior::Nearest);
        assert_eq!(cfg.model.fusion.channels, 24);
        assert!(
            cfg.model.fusion.global,
            "the preset's other fusion fields stay"
        );
        assert_eq!(cfg.model.context.resnet, 18);
        // Flags win over the file and the preset.
        let flags = TrainOverrides {
            lr: Some(0.02),
            epochs: Some(6),
            optimizer: Some(OptimizerKind::Sgd),
            variant: Some(Variant::EarlyMa),
            prior: Some(Prior::None),
            ..small.clone()
        };
        let cfg = resolve_config(Some(&file), &flags).unwrap();
        assert_eq!(
            (cfg.optimizer.kind, cfg.optimizer.lr),
            (OptimizerKind::Sgd, 0.02)
        );
        assert_eq!((cfg.epochs, cfg.optimizer.lr_step_epochs), (6, 3));
        assert_eq!(
            (cfg.model.variant, cfg.model.prior),
            (Variant::EarlyMa, Prior::None)
        );
        // The preset follows the variant: `--preset small --model rgb` has no prior to fill.
        let rgb = TrainOverrides {
            variant: Some(Variant::Rgb),
            ..small.clone()
        };
        let cfg = resolve_config(None, &rgb).unwrap();
        assert_eq!(
            (cfg.model.variant, cfg.model.prior),
            (Variant::Rgb, Prior::None)
        );
        cfg.model.validate().unwrap();
        let cfg = resolve_config(None, &small).unwrap();
        assert_eq!(cfg.model.prior, Prior::Nearest, "the small preset's prior");
        // An explicit schedule in the file is kept.
        std::fs::write(&file, "[optimizer]\nlr_step_epochs = 2\n").unwrap();
        assert_eq!(
            resolve_config(Some(&file), &small)
                .unwrap()
                .optimizer
                .lr_step_epochs,
            2
        );
        // A bad file names itself and the field.
        std::fs::write(&file, "epochs = 1\nbogus = 2\n").unwrap();
        let err = resolve_config(Some(&file), &small).unwrap_err().to_string();
        assert!(err.contains("cfg.toml") && err.contains("bogus"), "{err}");
    }
}
