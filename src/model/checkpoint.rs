//! A network with its variables, saved as `model.safetensors` + `config.json` in a folder, both
//! written atomically, and conversions between depthfuse-core images and tensors.

use crate::convert::{depth_tensor, rgb_tensor, tensor_to_depth};
use crate::error::{Error, Result};
use crate::model::{DepthModel, ModelConfig};
use crate::optim::Optimizer;
use crate::precision::Precision;
use crate::scale::{self, ScaleRule};
use depthfuse_core::image::{Intrinsics, write_atomic};
use depthfuse_core::uncertainty::Calibration;
use depthfuse_core::{DepthMap, Rgb, Size};
use std::path::{Path, PathBuf};
use tch::{Device, Tensor, nn};

/// Weights file inside a checkpoint folder.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// Config file inside a checkpoint folder.
pub const CONFIG_FILE: &str = "config.json";
/// Optimizer state inside a training checkpoint folder (`RUN/last`).
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
/// Training state (epoch, step, best score) inside a training checkpoint folder.
pub const STATE_FILE: &str = "state.json";

/// A built network and the VarStore holding its variables.
pub struct Completer {
    /// The variables.
    pub vs: nn::VarStore,
    /// The network.
    pub model: DepthModel,
    /// The arithmetic of [`Completer::forward`] (not saved: a property of the run, not of the
    /// weights). fp32 unless set.
    pub precision: Precision,
    /// The scale frames run at ([`crate::scale`]); [`ScaleRule::Auto`] unless set.
    pub scale: ScaleRule,
    /// Whether [`Completer::complete`] runs the uncertainty head (when the network has one);
    /// true unless set. Without it the depth is the same, sooner, and [`Completion::std`] None.
    pub computes_std: bool,
}

/// One frame to complete: image, sparse depth of the same size, and the camera's intrinsics
/// when known (scale-aware inference uses them; without, the training field of view is assumed).
#[derive(Clone, Copy, Debug)]
pub struct FrameRef<'a> {
    /// The camera image.
    pub rgb: &'a Rgb,
    /// The sparse depth (0 = none), metres.
    pub sparse: &'a DepthMap,
    /// The camera's intrinsics at this size.
    pub intrinsics: Option<&'a Intrinsics>,
}

/// A completed frame: dense depth in metres and, from a network with an uncertainty head, the
/// standard deviation of each pixel's depth (metres, calibrated when the model carries a
/// calibration, [`ModelConfig::calibration`]).
#[derive(Clone, Debug)]
pub struct Completion {
    /// Dense depth, metres.
    pub depth: DepthMap,
    /// Standard deviation of the depth, metres (None: the network has no uncertainty head).
    pub std: Option<DepthMap>,
}

impl Completion {
    /// The depth with 0 (no depth) wherever the standard deviation exceeds `max_std` metres;
    /// `None` without a standard deviation.
    pub fn trusted(&self, max_std: f64) -> Option<DepthMap> {
        let std = self.std.as_ref()?;
        let mut d = self.depth.clone();
        for (v, s) in d.data_mut().iter_mut().zip(std.data()) {
            let s = f64::from(*s);
            // Above the threshold, or NaN: not trusted.
            if s.is_nan() || s > max_std {
                *v = 0.0;
            }
        }
        Some(d)
    }

    /// Writes the standard deviation as a PNG16 at value/256 m, and with `color` a colourised
    /// copy (viridis, 0 to the map's 99th percentile).
    ///
    /// # Errors
    /// No standard deviation, or a failed write.
    pub fn write_std(&self, path: &Path, color: Option<&Path>) -> Result<()> {
        let Some(std) = &self.std else {
            return Err(Error::Invalid(
                "this model has no uncertainty head: no standard deviation to write".into(),
            ));
        };
        std.write_png16(path)?;
        if let Some(c) = color {
            let (_, hi) = depthfuse_core::viz::depth_range(&[std]);
            depthfuse_core::image::write_png_rgb8(
                c,
                std.width(),
                std.height(),
                &depthfuse_core::viz::colorize(
                    std,
                    0.0,
                    hi,
                    depthfuse_core::viz::Colormap::Viridis,
                ),
            )?;
        }
        Ok(())
    }
}

impl Completer {
    /// A freshly initialised network on `device`. Initialisation is deterministic after
    /// `tch::manual_seed`.
    pub fn new(config: &ModelConfig, device: Device) -> Result<Self> {
        let vs = nn::VarStore::new(device);
        let model = DepthModel::new(&vs.root(), config)?;
        Ok(Completer {
            vs,
            model,
            precision: Precision::Fp32,
            scale: ScaleRule::Auto,
            computes_std: true,
        })
    }

    /// This network at `precision`.
    pub fn with_precision(mut self, precision: Precision) -> Self {
        self.precision = precision;
        self
    }

    /// This network with ([`Completer::computes_std`]) or without the standard deviation.
    pub fn with_std(mut self, with_std: bool) -> Self {
        self.computes_std = with_std;
        self
    }

    /// This network with frames run under `scale`.
    pub fn with_scale(mut self, scale: ScaleRule) -> Self {
        self.scale = scale;
        self
    }

    /// The network's forward pass ([`DepthModel::forward_t`]) at [`Completer::precision`]:
    /// dense depth (N, 1, H, W) in fp32 metres whatever the precision.
    pub fn forward(&self, rgb: &Tensor, sparse: &Tensor, train: bool) -> Tensor {
        self.precision.run(self.vs.device(), || {
            self.model.forward_t(rgb, sparse, train)
        })
    }

    /// As [`Completer::forward`], with the Laplace scale of the depth's error (metres) when the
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

    /// Loads a checkpoint folder written by [`Completer::save`], for inference: BatchNorm is
    /// folded into the convolutions ([`DepthModel::fold_batch_norm`]).
    pub fn load(dir: &Path, device: Device) -> Result<Self> {
        let config = Self::read_config(dir)?;
        let mut c = Completer::new(&config, device)?;
        let weights = dir.join(WEIGHTS_FILE);
        if !weights.exists() {
            return Err(Error::Model(format!(
                "{}: missing (not a checkpoint folder?)",
                weights.display()
            )));
        }
        c.load_weights(&weights)?;
        // A loaded checkpoint is for inference (training resumes through `load_weights`).
        c.model.fold_batch_norm();
        Ok(c)
    }

    /// Copies every variable of this network from the safetensors file `path`, converted to the
    /// variable's kind (shipped models hold fp16 weights, crate::models; the network computes in
    /// fp32). Each must be there with its exact shape, as floats, and finite; otherwise the error
    /// names the first that is not and the network is left unchanged.
    ///
    /// # Errors
    /// An unreadable file, or a variable that is missing, of another shape or kind, or not finite.
    pub fn load_weights(&mut self, path: &Path) -> Result<()> {
        let bad = |why: String| Error::Model(format!("{}: {why}", path.display()));
        let src: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(path)
            .map_err(|e| bad(e.to_string()))?
            .into_iter()
            .collect();
        let mut vars: Vec<(String, Tensor)> = self.vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        for (name, dst) in &vars {
            let Some(t) = src.get(name) else {
                return Err(bad(format!(
                    "no variable `{name}` (a checkpoint of another network?)"
                )));
            };
            if t.size() != dst.size() {
                return Err(bad(format!(
                    "`{name}` has shape {:?}, the network {:?}",
                    t.size(),
                    dst.size()
                )));
            }
            if !t.is_floating_point() {
                return Err(bad(format!("`{name}` holds {:?}, not floats", t.kind())));
            }
            if !bool::try_from(t.isfinite().all()).unwrap_or(false) {
                return Err(bad(format!("`{name}` holds NaN or infinite values")));
            }
        }
        tch::no_grad(|| {
            for (name, dst) in &vars {
                dst.shallow_clone().copy_(&src[name].to_kind(dst.kind()));
            }
        });
        Ok(())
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
                Some(_)
                    if !t.is_floating_point()
                        || !bool::try_from(t.isfinite().all()).unwrap_or(false) =>
                {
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

    /// Completes frames of one size as one batch, in order, under [`Completer::scale`] with
    /// the training field of view assumed ([`Completer::complete`] takes intrinsics).
    ///
    /// # Errors
    /// Frames of different sizes, or an rgb and sparse pair of different sizes.
    pub fn predict_batch(&self, frames: &[(&Rgb, &DepthMap)]) -> Result<Vec<Completion>> {
        let frames: Vec<FrameRef> = frames
            .iter()
            .map(|(rgb, sparse)| FrameRef {
                rgb,
                sparse,
                intrinsics: None,
            })
            .collect();
        self.complete(&frames)
    }

    /// Completes one frame: dense depth of the input's size and, with an uncertainty head, its
    /// standard deviation, under [`Completer::scale`] with the training field of view assumed.
    /// Runs in eval mode without gradients.
    ///
    /// # Errors
    /// rgb and sparse of different sizes.
    pub fn predict(&self, rgb: &Rgb, sparse: &DepthMap) -> Result<Completion> {
        let frame = FrameRef {
            rgb,
            sparse,
            intrinsics: None,
        };
        Ok(self.complete(&[frame])?.remove(0))
    }

    /// Completes frames of one size and camera as one batch, in order: dense depth of the
    /// input's size. The network runs them at the size [`crate::scale::network_size`] gives for
    /// [`Completer::scale`]; at another size than the frames', its depth comes back through the
    /// guided filter, is refined around the measured points at full resolution
    /// ([`crate::scale::refine_residuals`]) and keeps the measured depths where they were
    /// measured; the standard
    /// deviation, smooth, comes back bilinearly.
    ///
    /// # Errors
    /// Frames of different sizes or cameras, or an rgb and sparse pair of different sizes.
    pub fn complete(&self, frames: &[FrameRef]) -> Result<Vec<Completion>> {
        let Some(first) = frames.first() else {
            return Ok(Vec::new());
        };
        let (h, w) = (first.rgb.height(), first.rgb.width());
        let camera = self.model.config.camera.as_ref();
        let size = scale::network_size(self.scale, camera, Size::new(h, w), first.intrinsics);
        for (i, f) in frames.iter().enumerate() {
            if (f.rgb.width(), f.rgb.height()) != (w, h) {
                return Err(Error::Unbatchable(format!(
                    "a batch holds frames of one size: {w}x{h} and {}x{} (WxH)",
                    f.rgb.width(),
                    f.rgb.height()
                )));
            }
            match scale::check_frame(f.rgb, f.sparse) {
                Err(e) if frames.len() > 1 => {
                    return Err(Error::Unbatchable(format!("frame {i} of the batch: {e}")));
                }
                result => result?,
            }
            if scale::network_size(self.scale, camera, Size::new(h, w), f.intrinsics) != size {
                return Err(Error::Unbatchable(
                    "a batch holds frames of one camera: their intrinsics give different scales"
                        .into(),
                ));
            }
        }
        let device = self.vs.device();
        let stack = |t: Vec<Tensor>| Tensor::stack(&t, 0).to_device(device);
        let rgb = stack(frames.iter().map(|f| rgb_tensor(f.rgb)).collect());
        let native = size == Size::new(h, w);
        let sparse = stack(
            frames
                .iter()
                .map(|f| depth_tensor(&scale::resample_sparse(f.sparse, size.height, size.width)))
                .collect(),
        );
        let run = |rgb: &Tensor| {
            if self.computes_std {
                self.forward_dist(rgb, &sparse, false)
            } else {
                (self.forward(rgb, &sparse, false), None)
            }
        };
        let (out, spread) = crate::precision::inference_mode(|| {
            if native {
                return run(&rgb);
            }
            let rgb_low = scale::resample_images(&rgb, size.height, size.width);
            let (low, spread) = run(&rgb_low);
            let depth = if size.height < h || size.width < w {
                let up = scale::guided_upsample(
                    &low,
                    &rgb_low,
                    &rgb,
                    scale::GUIDE_RADIUS,
                    scale::GUIDE_EPS,
                );
                // The refinement's width is in network pixels: the mean factor of the two axes.
                let factor = 0.5 * (w as f64 / size.width as f64 + h as f64 / size.height as f64);
                let sparse_full = stack(frames.iter().map(|f| depth_tensor(f.sparse)).collect());
                scale::refine_residuals(
                    &up,
                    &sparse_full,
                    scale::REFINE_SIGMA * factor,
                    scale::REFINE_PRIOR,
                )
            } else {
                scale::resample_images(&low, h, w)
            };
            (depth, spread.map(|b| scale::resample_images(&b, h, w)))
        });
        let calibration = self.calibration();
        frames
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let mut depth = tensor_to_depth(&out.get(i as i64))?;
                if !native {
                    scale::keep_measured(&mut depth, f.sparse);
                }
                let std = match &spread {
                    Some(b) => {
                        let mut m = tensor_to_depth(&b.get(i as i64))?;
                        for v in m.data_mut() {
                            *v = calibration.std(*v as f64) as f32;
                        }
                        Some(m)
                    }
                    None => None,
                };
                Ok(Completion { depth, std })
            })
            .collect()
    }
}

/// What [`Completer::load_parts`] copied.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PartsLoaded {
    /// Variables copied.
    pub copied: usize,
    /// The mismatches left out by a partial load, one description each (name and shapes).
    pub skipped: Vec<String>,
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
    completer: &Completer,
    opt: Option<&Optimizer>,
    state: &impl serde::Serialize,
) -> Result<()> {
    let tmp = dir.with_extension("tmp");
    let old = dir.with_extension("old");
    let _ = std::fs::remove_dir_all(&tmp);
    let written = (|| {
        completer.save(&tmp)?;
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
