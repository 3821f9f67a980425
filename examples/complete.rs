//! Dense depth for one frame with the shipped indoor model, from the library:
//!
//!     cargo run --release --example complete -- RGB.png SPARSE.png OUT.png
//!
//! SPARSE.png is 16-bit, value/256 metres, 0 where the LIDAR saw nothing (the KITTI convention).
//! Without arguments it completes a synthetic room and prints the error against its ground truth.

use depthfuse::core::metrics::Metrics;
use depthfuse::core::synth::{SceneKind, SynthConfig, try_render};
use depthfuse::core::{DepthMap, Rgb};
use depthfuse::infer::Completer;
use depthfuse::precision::Precision;
use depthfuse::tch::Device;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // libtorch's CUDA part is opened on request: this opens it and picks a GPU if there is one.
    let device: Device = depthfuse::device::cuda_if_available();
    // A shipped model's name or a run / checkpoint folder; bf16 where the hardware has it.
    let completer = Completer::open("indoor", device)?.with_precision(Precision::auto(device));
    let args: Vec<String> = std::env::args().skip(1).collect();
    match &args[..] {
        [rgb, sparse, out] => {
            let rgb = Rgb::read_png(Path::new(rgb))?;
            let sparse = DepthMap::read_png16(Path::new(sparse))?;
            let dense = completer.predict(&rgb, &sparse)?.depth;
            dense.write_png16(Path::new(out))?;
            println!("{}x{} -> {out}", dense.width(), dense.height());
        }
        [] => {
            let frame = try_render(&SynthConfig::new(SceneKind::Indoor, 128, 96, 2026), 0)?;
            let lidar = frame
                .sparse
                .as_ref()
                .expect("synthetic frames carry their LIDAR");
            let dense = completer.predict(&frame.rgb, lidar)?.depth;
            let m = Metrics::compute(&dense, &frame.depth)?.expect("ground truth is valid");
            println!(
                "{} LIDAR points -> {}x{} dense depth, RMSE {:.3} m",
                lidar.count_valid(),
                dense.width(),
                dense.height(),
                m.rmse
            );
        }
        _ => return Err("usage: complete [RGB.png SPARSE.png OUT.png]".into()),
    }
    Ok(())
}
