//! The experiment behind the full-resolution residual refinement of scale-aware inference
//! (`depthfuse::infer::scale::refine_residuals`): a shipped model runs synthetic frames at its training
//! scale, its depth comes back through the guided filter, and then the residuals at the
//! measured points (measured minus completed) are spread around each point with a Gaussian of
//! width `k` network pixels and added, shrunk towards 0 by a prior weight `g0` where few points
//! are near: `d + G*(m r) / (G*m + g0)`. Mean RMSE and MAE over the frames, at the planar LIDAR
//! and at 200 and 500 uniform points.
//!
//!     cargo run --release --example refine -- [indoor|outdoor] [SEED] [FRAMES] [HxW]
//!
//! The defaults (indoor, seed 7, 24 frames, 480x640) are a tuning set: seeds other than the
//! ones results are reported on.

mod common;

use depthfuse::convert::{depth_tensor, tensor_to_depth};
use depthfuse::core::data::Sparsifier;
use depthfuse::core::metrics::Metrics;
use depthfuse::infer::scale;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let t = common::Tuning::from_args()?;
    let (kind, seed, h, w) = (t.kind, t.seed, t.size.height, t.size.width);
    let methods: Vec<(String, Option<(f64, f64)>)> = std::iter::once(("guided".to_string(), None))
        .chain([0.5, 1.0, 2.0, 4.0].into_iter().flat_map(|k| {
            [0.05, 0.3, 1.0]
                .into_iter()
                .map(move |g0| (format!("refine k{k} g0 {g0}"), Some((k, g0))))
        }))
        .collect();
    for (input, sparsifier) in [
        ("planar", Sparsifier::Dataset),
        ("uniform:200", Sparsifier::Uniform(200)),
        ("uniform:500", Sparsifier::Uniform(500)),
    ] {
        let mut sums = vec![(0.0, 0.0); methods.len()];
        let mut n = 0;
        let mut factor = 1.0;
        for i in 0..t.frames {
            let run = t.run(i, &sparsifier)?;
            factor = run.factor;
            let sparse_full = depth_tensor(&run.sparse).unsqueeze(0);
            let up = scale::guided_upsample(
                &run.low,
                &run.rgb_low,
                &run.rgb,
                scale::GUIDE_RADIUS,
                scale::GUIDE_EPS,
            );
            for (k, (_, m)) in methods.iter().enumerate() {
                let out = match m {
                    None => up.shallow_clone(),
                    Some((kk, g0)) => scale::refine_residuals(&up, &sparse_full, kk * factor, *g0),
                };
                let mut d = tensor_to_depth(&out.get(0))?;
                scale::keep_measured(&mut d, &run.sparse);
                if let Some(metrics) = Metrics::compute(&d, &run.sample.depth)? {
                    sums[k].0 += metrics.rmse;
                    sums[k].1 += metrics.mae;
                }
            }
            n += 1;
        }
        println!(
            "\n{kind} {h}x{w}, seed {seed}, {n} frames, {input}: network at 1/{factor:.2} scale"
        );
        println!("| method | mean RMSE (m) | mean MAE (m) |\n|---|---|---|");
        for ((name, _), s) in methods.iter().zip(&sums) {
            println!("| {name} | {:.4} | {:.4} |", s.0 / n as f64, s.1 / n as f64);
        }
    }
    Ok(())
}
