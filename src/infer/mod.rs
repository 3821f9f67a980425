//! Running a trained model: [`Completer`], the one entry point. It loads a shipped model by name
//! or a checkpoint folder ([`registry`]), runs frames at the network's training scale
//! ([`scale`]) and completes one frame or a batch, with or without each pixel's standard
//! deviation; [`batch`] completes folders, lists, recorded sequences and ROS 2 bags through it.
//! [`predictor`] puts a network and a classical method behind one interface for evaluation.
//!
//! ```
//! use depthfuse::core::synth::{SceneKind, SynthConfig, try_render};
//! use depthfuse::infer::{Completer, FrameRef};
//! use depthfuse::tch::Device;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let frame = try_render(&SynthConfig::new(SceneKind::Indoor, 160, 120, 3), 0)?;
//! let lidar = frame.sparse.as_ref().expect("synthetic frames carry their LIDAR");
//! let completer = Completer::builder("indoor").device(Device::Cpu).build()?;
//! let out = completer.complete_frame(FrameRef {
//!     rgb: &frame.rgb,
//!     sparse: lidar,
//!     intrinsics: Some(&frame.intrinsics),
//! })?;
//! assert_eq!((out.depth.width(), out.depth.height()), (160, 120));
//! assert!(out.depth.data().iter().all(|&d| d > 0.0));
//! # Ok(())
//! # }
//! ```

pub mod batch;
pub mod export;
pub mod fused;
pub mod predictor;
pub mod registry;
pub mod scale;
mod stages;

use crate::convert::{depth_tensor, rgb_tensor, tensor_to_depth};
use crate::error::{Error, Result};
use crate::model::ModelConfig;
use crate::model::checkpoint::Network;
use crate::precision::Precision;
use depthfuse_core::image::Intrinsics;
use depthfuse_core::uncertainty::Calibration;
use depthfuse_core::{DepthMap, Rgb, Size};
use std::path::{Path, PathBuf};
use tch::{Device, Tensor};

pub use scale::ScaleRule;
use stages::StageClock;
pub use stages::StageTimes;

/// A trained network ready to complete frames: its weights on a device, the arithmetic it runs
/// in, the scale it runs frames at and whether it computes each pixel's standard deviation.
/// Built with [`Completer::builder`] (or [`Completer::open`]).
///
/// ```
/// use depthfuse::core::synth::{SceneKind, SynthConfig, try_render};
/// use depthfuse::infer::{Completer, ScaleRule};
/// use depthfuse::precision::Precision;
///
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let frame = try_render(&SynthConfig::new(SceneKind::Indoor, 128, 96, 1), 0)?;
/// let completer = Completer::builder("indoor")
///     .precision(Precision::Fp32)
///     .scale(ScaleRule::Auto)
///     .with_std(true)
///     .build()?;
/// let out = completer.predict(&frame.rgb, frame.sparse.as_ref().unwrap())?;
/// // The shipped indoor model has an uncertainty head: each pixel's standard deviation, metres.
/// let std = out.std.expect("an uncertainty head");
/// assert!(std.data().iter().all(|&s| s > 0.0));
/// # Ok(())
/// # }
/// ```
pub struct Completer {
    net: Network,
    scale: ScaleRule,
    computes_std: bool,
}

/// How to build a [`Completer`]: the model, then optional settings, then
/// [`CompleterBuilder::build`].
#[derive(Clone, Debug)]
pub struct CompleterBuilder {
    model: PathBuf,
    device: Device,
    precision: Precision,
    scale: ScaleRule,
    with_std: bool,
}

impl CompleterBuilder {
    /// The device the network runs on (default: the CPU).
    pub fn device(mut self, device: Device) -> Self {
        self.device = device;
        self
    }

    /// The arithmetic (default fp32; [`crate::precision::PrecisionSpec::resolve`] turns `auto`
    /// into the device's best).
    pub fn precision(mut self, precision: Precision) -> Self {
        self.precision = precision;
        self
    }

    /// The scale frames run at (default [`ScaleRule::Auto`], the training scale).
    pub fn scale(mut self, scale: ScaleRule) -> Self {
        self.scale = scale;
        self
    }

    /// Whether to compute each pixel's standard deviation when the network has an uncertainty
    /// head (default true). Without it the depth is the same, sooner.
    pub fn with_std(mut self, with_std: bool) -> Self {
        self.with_std = with_std;
        self
    }

    /// Loads the model.
    ///
    /// # Errors
    /// No model of that name or no checkpoint in that folder, or an unreadable checkpoint,
    /// naming the path.
    pub fn build(self) -> Result<Completer> {
        let dir = registry::resolve_checkpoint(&self.model)?;
        let net = Network::load_at(&dir, self.device, self.precision)?;
        Ok(Completer {
            net,
            scale: self.scale,
            computes_std: self.with_std,
        })
    }
}

impl Completer {
    /// A builder for `model`: a shipped model's name (`indoor`, `outdoor`) or a run or
    /// checkpoint folder ([`registry::resolve_checkpoint`]).
    pub fn builder(model: impl AsRef<Path>) -> CompleterBuilder {
        CompleterBuilder {
            model: model.as_ref().to_path_buf(),
            device: Device::Cpu,
            precision: Precision::Fp32,
            scale: ScaleRule::Auto,
            with_std: true,
        }
    }

    /// `Completer::builder(model).device(device).build()`.
    ///
    /// # Errors
    /// As [`CompleterBuilder::build`].
    pub fn open(model: impl AsRef<Path>, device: Device) -> Result<Self> {
        Self::builder(model).device(device).build()
    }

    /// A network built or trained in this process, at the training scale, with the standard
    /// deviation (training validates through it).
    pub fn from_network(net: Network) -> Self {
        Completer {
            net,
            scale: ScaleRule::Auto,
            computes_std: true,
        }
    }

    /// This completer at another precision.
    pub fn with_precision(mut self, precision: Precision) -> Self {
        self.net.set_precision(precision);
        self
    }

    /// This completer with frames run under `scale`.
    pub fn with_scale(mut self, scale: ScaleRule) -> Self {
        self.scale = scale;
        self
    }

    /// This completer with or without the standard deviation.
    pub fn with_std(mut self, with_std: bool) -> Self {
        self.computes_std = with_std;
        self
    }

    /// Turns the standard deviation on or off in place (a live node computes it only while
    /// someone reads it).
    pub fn set_std(&mut self, with_std: bool) {
        self.computes_std = with_std;
    }

    /// The network's configuration (variant, training camera, calibration).
    pub fn config(&self) -> &ModelConfig {
        &self.net.model.config
    }

    /// Whether the network has an uncertainty head.
    pub fn has_uncertainty(&self) -> bool {
        self.net.model.has_uncertainty()
    }

    /// How the network's raw Laplace scale becomes a standard deviation.
    pub fn calibration(&self) -> Calibration {
        self.net.calibration()
    }

    /// The device the network runs on.
    pub fn device(&self) -> Device {
        self.net.vs.device()
    }

    /// The arithmetic it runs in.
    pub fn precision(&self) -> Precision {
        self.net.precision()
    }

    /// The scale rule frames run under.
    pub fn scale(&self) -> ScaleRule {
        self.scale
    }

    /// The size the network runs a frame of size `frame` at ([`scale::network_size`]).
    pub fn network_size(&self, frame: Size, intrinsics: Option<&Intrinsics>) -> Size {
        scale::network_size(
            self.scale,
            self.net.model.config.camera.as_ref(),
            frame,
            intrinsics,
        )
    }

    /// The network underneath (its variables and forward pass).
    pub fn network(&self) -> &Network {
        &self.net
    }

    /// The network underneath, to change (e.g. its calibration).
    pub fn network_mut(&mut self) -> &mut Network {
        &mut self.net
    }

    /// The network, given back.
    pub fn into_network(self) -> Network {
        self.net
    }

    /// Completes one frame (see [`Completer::complete`]).
    ///
    /// # Errors
    /// rgb and sparse of different sizes.
    pub fn complete_frame(&self, frame: FrameRef) -> Result<Completion> {
        Ok(self.complete(&[frame])?.remove(0))
    }

    /// Completes frames of one size as one batch, in order, under the completer's scale rule with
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
    /// standard deviation, under the completer's scale rule with the training field of view assumed.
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
    /// input's size. The network runs them at the size [`scale::network_size`] gives for
    /// [`Completer::scale`]; at another size than the frames', its depth comes back through the
    /// guided filter, is refined around the measured points at full resolution
    /// ([`scale::refine_residuals`]) and keeps the measured depths where they were
    /// measured; the standard
    /// deviation, smooth, comes back bilinearly.
    ///
    /// # Errors
    /// Frames of different sizes or cameras, or an rgb and sparse pair of different sizes.
    pub fn complete(&self, frames: &[FrameRef]) -> Result<Vec<Completion>> {
        self.complete_with(frames, &mut StageClock::off())
    }

    /// As [`Completer::complete`], adding each step's wall time to `times` (`bench complete
    /// --profile`). On a GPU each step waits for the device before its time is read, which
    /// slows the whole.
    ///
    /// # Errors
    /// As [`Completer::complete`].
    pub fn complete_timed(
        &self,
        frames: &[FrameRef],
        times: &mut StageTimes,
    ) -> Result<Vec<Completion>> {
        self.complete_with(frames, &mut StageClock::on(times, self.device()))
    }

    fn complete_with(
        &self,
        frames: &[FrameRef],
        clock: &mut StageClock,
    ) -> Result<Vec<Completion>> {
        let Some(first) = frames.first() else {
            return Ok(Vec::new());
        };
        let (h, w) = (first.rgb.height(), first.rgb.width());
        let camera = self.net.model.config.camera.as_ref();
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
        let device = self.net.vs.device();
        let stack = |t: Vec<Tensor>| Tensor::stack(&t, 0).to_device(device);
        let rgb = stack(frames.iter().map(|f| rgb_tensor(f.rgb)).collect());
        let native = size == Size::new(h, w);
        let sparse = stack(
            frames
                .iter()
                .map(|f| depth_tensor(&scale::resample_sparse(f.sparse, size.height, size.width)))
                .collect(),
        );
        clock.lap("inputs to tensors, points to the network's size");
        let run = |rgb: &Tensor| {
            if self.computes_std {
                self.net.forward_dist(rgb, &sparse, false)
            } else {
                (self.net.forward(rgb, &sparse, false), None)
            }
        };
        // On the CPU the full-resolution steps run as one pass per frame ([`fused`]).
        let fuse = device == Device::Cpu;
        let (out, spread) = crate::precision::inference_mode(|| -> Result<_> {
            if native {
                let out = run(&rgb);
                clock.lap("network");
                return Ok((Dense::Tensor(out.0), out.1));
            }
            let rgb_low = scale::resample_images(&rgb, size.height, size.width);
            clock.lap("image to the network's size");
            let (low, spread) = run(&rgb_low);
            clock.lap("network");
            // The refinement's width is in network pixels: the mean factor of the two axes.
            let factor = 0.5 * (w as f64 / size.width as f64 + h as f64 / size.height as f64);
            let sigma = scale::REFINE_SIGMA * factor;
            let depth = if (size.height < h || size.width < w) && fuse {
                let maps = frames
                    .iter()
                    .enumerate()
                    .map(|(i, f)| {
                        let i = i as i64;
                        fused::upsample_refine(
                            &low.get(i),
                            &rgb_low.get(i),
                            f.rgb,
                            f.sparse,
                            scale::GUIDE_RADIUS,
                            scale::GUIDE_EPS,
                            sigma,
                            scale::REFINE_PRIOR,
                        )
                    })
                    .collect::<Result<Vec<_>>>()?;
                clock.lap("guided upsampling + refinement, one pass (CPU)");
                Dense::Maps(maps)
            } else if size.height < h || size.width < w {
                let up = scale::guided_upsample(
                    &low,
                    &rgb_low,
                    &rgb,
                    scale::GUIDE_RADIUS,
                    scale::GUIDE_EPS,
                );
                clock.lap("guided upsampling");
                let sparse_full = stack(frames.iter().map(|f| depth_tensor(f.sparse)).collect());
                let refined =
                    scale::refine_residuals(&up, &sparse_full, sigma, scale::REFINE_PRIOR);
                clock.lap("refinement around the points");
                Dense::Tensor(refined)
            } else {
                let up = scale::resample_images(&low, h, w);
                clock.lap("bilinear upsampling");
                Dense::Tensor(up)
            };
            let spread = spread.map(|b| {
                let up = scale::resample_images(&b, h, w);
                clock.lap("standard deviation upsampling");
                up
            });
            Ok((depth, spread))
        })?;
        let calibration = self.net.calibration();
        let depths: Vec<DepthMap> = match out {
            Dense::Maps(maps) => maps,
            Dense::Tensor(t) => frames
                .iter()
                .enumerate()
                .map(|(i, f)| {
                    let mut depth = tensor_to_depth(&t.get(i as i64))?;
                    if !native {
                        scale::keep_measured(&mut depth, f.sparse);
                    }
                    Ok(depth)
                })
                .collect::<Result<_>>()?,
        };
        let completions = depths
            .into_iter()
            .enumerate()
            .map(|(i, depth)| {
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
            .collect();
        clock.lap("tensors to depth maps, measured depths kept");
        completions
    }
}

/// The completed depth of a batch: still a tensor (N, 1, H, W), or already depth maps.
enum Dense {
    Tensor(Tensor),
    Maps(Vec<DepthMap>),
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
