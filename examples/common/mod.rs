//! What the upsampling experiments (`upsampling.rs`, `refine.rs`) share: their arguments, the
//! shipped model, and one synthetic frame run at the model's training scale.

use depthfuse::convert::{depth_tensor, rgb_tensor};
use depthfuse::core::synth::{SceneKind, SynthConfig, try_render};
use depthfuse::core::{DepthMap, Sample, Size};
use depthfuse::core::{data::Sparsifier, rng::Rng};
use depthfuse::infer::Completer;
use depthfuse::infer::scale::{self, ScaleRule};
use depthfuse::precision::{Precision, inference_mode};
use depthfuse::tch::{Device, Tensor};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// `[indoor|outdoor] [SEED] [FRAMES] [HxW]`: defaults indoor, seed 7 (the tuning seed), 24
/// frames, 480x640 (outdoor 352x1216).
pub struct Tuning {
    pub kind: SceneKind,
    pub seed: u64,
    pub frames: usize,
    pub size: Size,
    pub completer: Completer,
}

/// A frame at full size and at the network's scale, with the network's depth there.
pub struct Run {
    pub sample: Sample,
    pub sparse: DepthMap,
    pub rgb: Tensor,
    pub rgb_low: Tensor,
    pub low: Tensor,
    /// Frame width over network width.
    pub factor: f64,
}

impl Tuning {
    pub fn from_args() -> Result<Self> {
        let args: Vec<String> = std::env::args().skip(1).collect();
        let kind: SceneKind = args.first().map_or("indoor", String::as_str).parse()?;
        let seed: u64 = args.get(1).map_or(Ok(7), |s| s.parse())?;
        let frames: usize = args.get(2).map_or(Ok(24), |s| s.parse())?;
        let size = match args.get(3) {
            Some(s) => s.parse()?,
            None if kind == SceneKind::Indoor => Size::new(480, 640),
            None => Size::new(352, 1216),
        };
        let device = Device::Cpu;
        let completer =
            Completer::open(kind.name(), device)?.with_precision(Precision::auto(device));
        if completer.config().camera.is_none() {
            return Err("the model records no training camera".into());
        }
        Ok(Tuning {
            kind,
            seed,
            frames,
            size,
            completer,
        })
    }

    /// Frame `i` of the tuning seed with `sparsifier`'s points, run at the training scale.
    pub fn run(&self, i: usize, sparsifier: &Sparsifier) -> Result<Run> {
        let Size { height, width } = self.size;
        let sample = try_render(&SynthConfig::new(self.kind, width, height, self.seed), i)?;
        let sparse = sparsifier.apply(&sample, &mut Rng::fork(0, i as u64))?;
        let low_size = scale::network_size(
            ScaleRule::Auto,
            self.completer.config().camera.as_ref(),
            self.size,
            Some(&sample.intrinsics),
        );
        let rgb = rgb_tensor(&sample.rgb).unsqueeze(0);
        let rgb_low = scale::resample_images(&rgb, low_size.height, low_size.width);
        let sparse_low = depth_tensor(&scale::resample_sparse(
            &sparse,
            low_size.height,
            low_size.width,
        ))
        .unsqueeze(0);
        let low = inference_mode(|| {
            self.completer
                .network()
                .forward(&rgb_low, &sparse_low, false)
        });
        Ok(Run {
            factor: width as f64 / low_size.width as f64,
            sample,
            sparse,
            rgb,
            rgb_low,
            low,
        })
    }
}
