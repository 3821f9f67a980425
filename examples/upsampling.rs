//! The experiment behind scale-aware inference's upsampling (`depthfuse::infer::scale`): a shipped
//! model runs synthetic frames at its training scale, and its depth comes back to full size by
//! bilinear interpolation or by the guided filter at several radii and regularisations; mean
//! RMSE over the frames, at the planar LIDAR and at 200 uniform points.
//!
//!     cargo run --release --example upsampling -- [indoor|outdoor] [SEED] [FRAMES] [HxW]
//!
//! The defaults (indoor, seed 7, 24 frames, 480x640) are a tuning set: seeds other than the
//! ones results are reported on.

mod common;

use depthfuse::convert::tensor_to_depth;
use depthfuse::core::data::Sparsifier;
use depthfuse::core::metrics::Metrics;
use depthfuse::infer::scale;
use depthfuse::tch::Tensor;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let t = common::Tuning::from_args()?;
    let (kind, seed, h, w) = (t.kind, t.seed, t.size.height, t.size.width);
    let camera = t.completer.config().camera.expect("checked by from_args");
    let methods: Vec<(String, Option<(i64, f64)>)> =
        std::iter::once(("bilinear".to_string(), None))
            .chain([2i64, 4, 8].into_iter().flat_map(|r| {
                [1e-3, 1e-2]
                    .into_iter()
                    .map(move |eps| (format!("guided r{r} eps{eps:.0e}"), Some((r, eps))))
            }))
            .collect();
    for (input, sparsifier) in [
        ("planar", Sparsifier::Dataset),
        ("uniform:200", Sparsifier::Uniform(200)),
    ] {
        let mut sums = vec![0.0; methods.len()];
        let (mut n, mut factor) = (0, 1.0);
        for i in 0..t.frames {
            let run = t.run(i, &sparsifier)?;
            factor = run.factor;
            for (k, (_, m)) in methods.iter().enumerate() {
                let up: Tensor = match m {
                    None => run
                        .low
                        .upsample_bilinear2d([h as i64, w as i64], false, None, None),
                    Some((r, eps)) => {
                        scale::guided_upsample(&run.low, &run.rgb_low, &run.rgb, *r, *eps)
                    }
                };
                let mut d = tensor_to_depth(&up.get(0))?;
                scale::keep_measured(&mut d, &run.sparse);
                if let Some(metrics) = Metrics::compute(&d, &run.sample.depth)? {
                    sums[k] += metrics.rmse;
                }
            }
            n += 1;
        }
        println!(
            "\n{kind} {h}x{w}, seed {seed}, {n} frames, {input}: network at {}x{} (1/{factor:.2})",
            camera.height, camera.width
        );
        println!("| upsampling | mean RMSE (m) |\n|---|---|");
        for ((name, _), s) in methods.iter().zip(&sums) {
            println!("| {name} | {:.4} |", s / n as f64);
        }
    }
    Ok(())
}
