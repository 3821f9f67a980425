//! The experiment behind scale-aware inference's upsampling (`depthfuse::scale`): a shipped
//! model runs synthetic frames at its training scale, and its depth comes back to full size by
//! bilinear interpolation or by the guided filter at several radii and regularisations; mean
//! RMSE over the frames, at the planar LIDAR and at 200 uniform points.
//!
//!     cargo run --release --example upsampling -- [indoor|outdoor] [SEED] [FRAMES] [HxW]
//!
//! The defaults (indoor, seed 7, 24 frames, 480x640) are a tuning set: seeds other than the
//! ones results are reported on.

use depthfuse::checkpoint::Completer;
use depthfuse::convert::{depth_tensor, rgb_tensor, tensor_to_depth};
use depthfuse::core::Size;
use depthfuse::core::data::Sparsifier;
use depthfuse::core::metrics::Metrics;
use depthfuse::core::rng::Rng;
use depthfuse::core::synth::{SceneKind, SynthConfig, try_render};
use depthfuse::precision::{Precision, inference_mode};
use depthfuse::scale::{self, ScaleRule};
use depthfuse::tch::{Device, Tensor};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let kind: SceneKind = args.first().map_or("indoor", String::as_str).parse()?;
    let seed: u64 = args.get(1).map_or(Ok(7), |s| s.parse())?;
    let frames: usize = args.get(2).map_or(Ok(24), |s| s.parse())?;
    let Size {
        height: h,
        width: w,
    } = match args.get(3) {
        Some(s) => s.parse()?,
        None if kind == SceneKind::Indoor => Size::new(480, 640),
        None => Size::new(352, 1216),
    };
    let device = Device::Cpu;
    let c = Completer::open(kind.name(), device)?.with_precision(Precision::auto(device));
    let camera = c
        .model
        .config
        .camera
        .ok_or("the model records no training camera")?;
    let methods: Vec<(String, Option<(i64, f64)>)> =
        std::iter::once(("bilinear".to_string(), None))
            .chain([2i64, 4, 8].into_iter().flat_map(|r| {
                [1e-3, 1e-2]
                    .into_iter()
                    .map(move |eps| (format!("guided r{r} eps{eps:.0e}"), Some((r, eps))))
            }))
            .collect();
    let cfg = SynthConfig::new(kind, w, h, seed);
    for (input, sparsifier) in [
        ("planar", Sparsifier::Dataset),
        ("uniform:200", Sparsifier::Uniform(200)),
    ] {
        let mut sums = vec![0.0; methods.len()];
        let mut n = 0;
        for i in 0..frames {
            let s = try_render(&cfg, i)?;
            let sparse = sparsifier.apply(&s, &mut Rng::fork(0, i as u64))?;
            let Size {
                height: lh,
                width: lw,
            } = scale::network_size(
                ScaleRule::Auto,
                Some(&camera),
                Size::new(h, w),
                Some(&s.intrinsics),
            );
            let rgb = rgb_tensor(&s.rgb).unsqueeze(0);
            let rgb_low = scale::resample_images(&rgb, lh, lw);
            let sparse_low = depth_tensor(&scale::resample_sparse(&sparse, lh, lw)).unsqueeze(0);
            let low = inference_mode(|| c.forward(&rgb_low, &sparse_low, false));
            for (k, (_, m)) in methods.iter().enumerate() {
                let up: Tensor = match m {
                    None => low.upsample_bilinear2d([h as i64, w as i64], false, None, None),
                    Some((r, eps)) => scale::guided_upsample(&low, &rgb_low, &rgb, *r, *eps),
                };
                let mut d = tensor_to_depth(&up.get(0))?;
                scale::keep_measured(&mut d, &sparse);
                if let Some(metrics) = Metrics::compute(&d, &s.depth)? {
                    sums[k] += metrics.rmse;
                }
            }
            n += 1;
        }
        println!(
            "\n{kind} {h}x{w}, seed {seed}, {n} frames, {input}: network at {}x{}",
            camera.height, camera.width
        );
        println!("| upsampling | mean RMSE (m) |\n|---|---|");
        for ((name, _), s) in methods.iter().zip(&sums) {
            println!("| {name} | {:.4} |", s / n as f64);
        }
    }
    Ok(())
}
