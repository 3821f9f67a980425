//! A network with its variables ([`Network`]), saved as `model.safetensors` + `config.json` in a
//! folder, both written atomically, and training checkpoints (the network, the optimizer state
//! and the training state, [`save_training`], [`resumable`]). Training works on a [`Network`];
//! inference wraps one in a [`crate::infer::Completer`].

use super::{DepthModel, ModelConfig};
use crate::error::{Error, Result};
use crate::optim::Optimizer;
use crate::precision::Precision;
use depthfuse_core::image::write_atomic;
use depthfuse_core::uncertainty::Calibration;
use std::path::{Path, PathBuf};
use tch::{Device, Kind, Tensor, nn};

/// Weights file inside a checkpoint folder.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// Config file inside a checkpoint folder.
pub const CONFIG_FILE: &str = "config.json";
/// Optimizer state inside a training checkpoint folder (`RUN/last`).
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
/// Training state (epoch, step, best score) inside a training checkpoint folder.
pub const STATE_FILE: &str = "state.json";

/// A built network and the VarStore holding its variables.
pub struct Network {
    /// The variables.
    pub vs: nn::VarStore,
    /// The network.
    pub model: DepthModel,
    /// The arithmetic of [`Network::forward`] (not saved: a property of the run, not of the
    /// weights). fp32 unless set ([`Network::set_precision`]).
    precision: Precision,
    /// The kind the BatchNorm-folded weights are stored in, once folded for inference.
    folded: Option<Kind>,
}

impl Network {
    /// A freshly initialised network on `device`. Initialisation is deterministic after
    /// `tch::manual_seed`.
    pub fn new(config: &ModelConfig, device: Device) -> Result<Self> {
        let vs = nn::VarStore::new(device);
        let model = DepthModel::new(&vs.root(), config)?;
        Ok(Network {
            vs,
            model,
            precision: Precision::Fp32,
            folded: None,
        })
    }

    /// This network at `precision` ([`Network::set_precision`]).
    pub fn with_precision(mut self, precision: Precision) -> Self {
        self.set_precision(precision);
        self
    }

    /// The arithmetic of [`Network::forward`].
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// Sets the arithmetic of [`Network::forward`] (not saved: a property of the run, not of the
    /// weights). A network folded for inference folds again,
    /// its folded weights stored in that arithmetic.
    pub fn set_precision(&mut self, precision: Precision) {
        self.precision = precision;
        if self.folded.is_some_and(|k| k != folded_kind(precision)) {
            self.fold_for_inference();
        }
    }

    /// Folds every BatchNorm into its convolution for eval-mode forwards
    /// ([`DepthModel::fold_batch_norm`]), the folded weights in the network's precision: bf16
    /// under bf16, as autocast would cast them at every call, else fp32. Fold again after the
    /// weights change.
    pub fn fold_for_inference(&mut self) {
        let kind = folded_kind(self.precision);
        super::layers::fold_as(kind, || self.model.fold_batch_norm());
        self.folded = Some(kind);
    }

    /// The network's forward pass ([`DepthModel::forward_t`]) at [`Network::precision`]:
    /// dense depth (N, 1, H, W) in fp32 metres whatever the precision.
    pub fn forward(&self, rgb: &Tensor, sparse: &Tensor, train: bool) -> Tensor {
        self.precision.run(self.vs.device(), || {
            self.model.forward_t(rgb, sparse, train)
        })
    }

    /// As [`Network::forward`], with the Laplace scale of the depth's error (metres) when the
    /// network has an uncertainty head ([`DepthModel::forward_dist_t`]).
    pub fn forward_dist(
        &self,
        rgb: &Tensor,
        sparse: &Tensor,
        train: bool,
    ) -> (Tensor, Option<Tensor>) {
        self.precision.run(self.vs.device(), || {
            self.model.forward_dist_t(rgb, sparse, train)
        })
    }

    /// How the network's raw Laplace scale becomes a standard deviation and intervals: the
    /// model's calibration, or the plain Laplace without one.
    pub fn calibration(&self) -> Calibration {
        self.model
            .config
            .calibration
            .as_ref()
            .map_or_else(Calibration::laplace, |c| c.network.clone())
    }

    /// Writes `dir/model.safetensors` and `dir/config.json` (temp file + rename each).
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| depthfuse_core::Error::io(dir, e))?;
        // The temp name must keep the .safetensors suffix: tch picks the format from it.
        let tmp = dir.join(format!(".tmp-{}-{WEIGHTS_FILE}", std::process::id()));
        self.vs.save(&tmp)?;
        std::fs::rename(&tmp, dir.join(WEIGHTS_FILE))
            .map_err(|e| depthfuse_core::Error::io(dir.join(WEIGHTS_FILE), e))?;
        let json = serde_json::to_vec_pretty(&self.model.config).expect("config serialises");
        write_atomic(&dir.join(CONFIG_FILE), &json)?;
        Ok(())
    }

    /// Reads and validates the config of a checkpoint folder.
    pub fn read_config(dir: &Path) -> Result<ModelConfig> {
        let path = dir.join(CONFIG_FILE);
        let text =
            std::fs::read_to_string(&path).map_err(|e| depthfuse_core::Error::io(&path, e))?;
        let config: ModelConfig = serde_json::from_str(&text).map_err(|e| {
            Error::Model(format!(
                "{}: not a depthfuse model config: {e}",
                path.display()
            ))
        })?;
        config
            .validate()
            .map_err(|e| Error::Model(format!("{}: {e}", path.display())))?;
        Ok(config)
    }

    /// Loads a checkpoint folder written by [`Network::save`], for inference: BatchNorm is
    /// folded into the convolutions ([`DepthModel::fold_batch_norm`]).
    pub fn load(dir: &Path, device: Device) -> Result<Self> {
        Self::load_at(dir, device, Precision::Fp32)
    }

    /// As [`Network::load`], to run at `precision` (its folded weights stored in it).
    ///
    /// # Errors
    /// As [`Network::load`].
    pub fn load_at(dir: &Path, device: Device, precision: Precision) -> Result<Self> {
        let config = Self::read_config(dir)?;
        // Every variable is overwritten below: no random draws.
        let mut c = super::layers::for_weights(|| Network::new(&config, device))?;
        let weights = dir.join(WEIGHTS_FILE);
        if !weights.exists() {
            return Err(Error::Model(format!(
                "{}: missing (not a checkpoint folder?)",
                weights.display()
            )));
        }
        c.load_weights(&weights)?;
        // A loaded checkpoint is for inference (training resumes through `load_weights`).
        c.precision = precision;
        c.fold_for_inference();
        Ok(c)
    }

    /// Copies every variable of this network from the safetensors file `path`, converted to the
    /// variable's kind (shipped models hold fp16 weights, crate::infer::registry; the network computes in
    /// fp32). Each must be there with its exact shape, as floats, and finite; otherwise the error
    /// names the first that is not and the network is left unchanged.
    ///
    /// # Errors
    /// An unreadable file, or a variable that is missing, of another shape or kind, or not finite.
    pub fn load_weights(&mut self, path: &Path) -> Result<()> {
        use safetensors::tensor::{Dtype, SafeTensors};
        let bad = |why: String| Error::Model(format!("{}: {why}", path.display()));
        // The file's bytes, one tensor at a time out of them: the whole file as tensors at once
        // would double its size in memory while it loads.
        let bytes = std::fs::read(path).map_err(|e| depthfuse_core::Error::io(path, e))?;
        let file = SafeTensors::deserialize(&bytes).map_err(|e| bad(e.to_string()))?;
        let mut vars: Vec<(String, Tensor)> = self.vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let mut views = Vec::with_capacity(vars.len());
        for (name, dst) in &vars {
            let Ok(view) = file.tensor(name) else {
                return Err(bad(format!(
                    "no variable `{name}` (a checkpoint of another network?)"
                )));
            };
            let shape: Vec<i64> = view.shape().iter().map(|&d| d as i64).collect();
            if shape != dst.size() {
                return Err(bad(format!(
                    "`{name}` has shape {shape:?}, the network {:?}",
                    dst.size()
                )));
            }
            let finite = match view.dtype() {
                Dtype::F16 => all_finite_bits::<2>(view.data(), 0x7c00),
                Dtype::BF16 => all_finite_bits::<2>(view.data(), 0x7f80),
                Dtype::F32 => all_finite_bits::<4>(view.data(), 0x7f80_0000),
                Dtype::F64 => all_finite_bits::<8>(view.data(), 0x7ff0_0000_0000_0000),
                other => {
                    let kind =
                        Kind::try_from(other).map_or(format!("{other:?}"), |k| format!("{k:?}"));
                    return Err(bad(format!("`{name}` holds {kind}, not floats")));
                }
            };
            if !finite {
                return Err(bad(format!("`{name}` holds NaN or infinite values")));
            }
            views.push(view);
        }
        tch::no_grad(|| -> Result<()> {
            for ((name, dst), view) in vars.iter().zip(views) {
                let t = Tensor::try_from(view).map_err(|e| bad(format!("`{name}`: {e}")))?;
                // copy_ converts the kind (fp16 -> fp32) as it copies.
                dst.shallow_clone().copy_(&t);
            }
            Ok(())
        })
    }

    /// Copies from the checkpoint in `dir` every variable whose name starts with one of
    /// `prefixes` (e.g. `context.`). Used by staged training to assemble the whole network from
    /// pre-trained parts.
    ///
    /// Every variable under the prefixes must match: same names, same shapes, in the file and in
    /// this network. Otherwise nothing is copied and the error names each mismatch, unless
    /// `allow_partial`: then the variables that fit are copied and the others listed in
    /// [`PartsLoaded::skipped`] (they keep their initialisation).
    ///
    /// # Errors
    /// An unreadable checkpoint, a mismatch without `allow_partial`, or a checkpoint that provides
    /// none of the requested variables.
    pub fn load_parts(
        &mut self,
        dir: &Path,
        prefixes: &[&str],
        allow_partial: bool,
    ) -> Result<PartsLoaded> {
        let weights = dir.join(WEIGHTS_FILE);
        let src = Tensor::read_safetensors(&weights)
            .map_err(|e| Error::Model(format!("{}: {e}", weights.display())))?;
        let wanted = |name: &str| prefixes.iter().any(|p| name.starts_with(p));
        let vars = self.vs.variables();
        let mut fits = Vec::new();
        let mut skipped = Vec::new();
        for (name, t) in src.iter().filter(|(n, _)| wanted(n)) {
            match vars.get(name) {
                Some(_) if !t.is_floating_point() || !all_finite(t) => {
                    skipped.push(format!("`{name}`: not finite floats in the file"))
                }
                Some(dst) if dst.size() == t.size() => fits.push((dst.shallow_clone(), t)),
                Some(dst) => skipped.push(format!(
                    "`{name}`: shape {:?} in the file, {:?} in the network",
                    t.size(),
                    dst.size()
                )),
                None => skipped.push(format!("`{name}`: in the file, not in the network")),
            }
        }
        let mut missing: Vec<&String> = vars
            .keys()
            .filter(|n| wanted(n) && !src.iter().any(|(s, _)| s == *n))
            .collect();
        missing.sort();
        skipped.extend(
            missing
                .into_iter()
                .map(|n| format!("`{n}`: in the network, not in the file")),
        );
        if fits.is_empty() {
            return Err(Error::Model(format!(
                "{}: holds no variables under {prefixes:?} that fit this network{}",
                weights.display(),
                list_mismatches(&skipped)
            )));
        }
        if !skipped.is_empty() && !allow_partial {
            return Err(Error::Model(format!(
                "{}: {} variable(s) under {prefixes:?} do not match this network (ask for a \
                 partial load, e.g. `train --allow-partial-init`, to copy only those that fit){}",
                weights.display(),
                skipped.len(),
                list_mismatches(&skipped)
            )));
        }
        tch::no_grad(|| {
            for (dst, t) in &fits {
                dst.shallow_clone().copy_(&t.to_kind(dst.kind()));
            }
        });
        Ok(PartsLoaded {
            copied: fits.len(),
            skipped,
        })
    }
}

/// What [`Network::load_parts`] copied.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PartsLoaded {
    /// Variables copied.
    pub copied: usize,
    /// The mismatches left out by a partial load, one description each (name and shapes).
    pub skipped: Vec<String>,
}

/// The kind a network at `precision` keeps its folded weights in.
fn folded_kind(precision: Precision) -> Kind {
    match precision {
        Precision::Bf16 => Kind::BFloat16,
        Precision::Fp32 => Kind::Float,
    }
}

/// True when every value in `data`, little-endian floats of `N` bytes whose exponent bits are
/// `exponent`, is finite (an all-ones exponent is an infinity or a NaN).
fn all_finite_bits<const N: usize>(data: &[u8], exponent: u64) -> bool {
    data.chunks_exact(N).all(|b| {
        let mut word = [0u8; 8];
        word[..N].copy_from_slice(b);
        u64::from_le_bytes(word) & exponent != exponent
    })
}

/// True when every value of the float tensor `t` is finite. Half and bf16 are widened to fp32
/// first: libtorch's comparisons on them are not vectorised (4% of a one-frame `complete`'s
/// profile).
fn all_finite(t: &Tensor) -> bool {
    let wide = match t.kind() {
        Kind::Half | Kind::BFloat16 => t.to_kind(Kind::Float),
        _ => t.shallow_clone(),
    };
    bool::try_from(wide.isfinite().all()).unwrap_or(false)
}

/// `: a; b; ...` for an error message, at most 12 items then a count.
fn list_mismatches(items: &[String]) -> String {
    const SHOWN: usize = 12;
    if items.is_empty() {
        return String::new();
    }
    let mut s = format!(": {}", items[..items.len().min(SHOWN)].join("; "));
    if items.len() > SHOWN {
        s.push_str(&format!("; and {} more", items.len() - SHOWN));
    }
    s
}

/// Writes a training checkpoint folder (the network, the optimizer state when given, and the
/// training `state` as `state.json`) atomically as a whole: everything goes to `DIR.tmp`, then the
/// old folder is moved aside and the new one renamed into place, so a kill at any moment leaves
/// `DIR` or `DIR.old` complete (see [`resumable`]).
pub fn save_training(
    dir: &Path,
    network: &Network,
    opt: Option<&Optimizer>,
    state: &impl serde::Serialize,
) -> Result<()> {
    let tmp = dir.with_extension("tmp");
    let old = dir.with_extension("old");
    let _ = std::fs::remove_dir_all(&tmp);
    let written = (|| {
        network.save(&tmp)?;
        if let Some(o) = opt {
            o.save(&tmp.join(OPTIMIZER_FILE))?;
        }
        write_atomic(
            &tmp.join(STATE_FILE),
            &serde_json::to_vec_pretty(state).expect("state serialises"),
        )
        .map_err(Error::Core)
    })();
    if let Err(e) = written {
        // A failed write (disk full, read-only) leaves the previous checkpoint as it was and
        // frees what it wrote.
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    let io = |p: &Path, e| Error::Core(depthfuse_core::Error::io(p, e));
    // `DIR.old` is removed only while `DIR` is complete: after a kill between the two renames
    // below, `DIR.old` is the one complete checkpoint until `DIR.tmp` takes its place.
    if dir.exists() {
        let _ = std::fs::remove_dir_all(&old);
        std::fs::rename(dir, &old).map_err(|e| io(dir, e))?;
    }
    std::fs::rename(&tmp, dir).map_err(|e| io(dir, e))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// The training checkpoint to resume from: `last`, or `last.old` when a kill hit between the
/// two renames of [`save_training`]. A folder counts only once its `state.json` (written last)
/// is there; `last.tmp`, the one being written, never counts.
pub fn resumable(last: &Path) -> Option<PathBuf> {
    [last.to_path_buf(), last.with_extension("old")]
        .into_iter()
        .find(|d| d.join(STATE_FILE).exists())
}
