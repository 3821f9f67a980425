//! Colour statistics of training data against real frames and ImageNet's: the per-channel mean
//! and standard deviation of the RGB values (in [0, 1], as the networks read them) over frames
//! of each dataset given, next to the ImageNet normalisation the encoders were trained with. It
//! answers whether the synthetic frames' colour randomisation covers what real cameras and the
//! pretrained encoders expect.
//!
//!     cargo run --release --example colour_stats -- [FRAMES] SPEC...
//!
//! SPEC is a dataset spec (a folder, `DIR:FORMAT` or `synth:KIND,...`; its train split for
//! `synth:`, else its val split). FRAMES (default 64) frames are read from each, evenly spaced.

use depthfuse::core::data::Split;
use depthfuse::core::open::open;

/// Mean and standard deviation per channel over every pixel of the frames read.
fn stats(
    spec: &str,
    frames: usize,
) -> Result<([f64; 3], [f64; 3], usize), Box<dyn std::error::Error>> {
    let split = if spec.starts_with("synth:") {
        Split::Train
    } else {
        Split::Val
    };
    let ds = open(spec, split)?;
    let n = ds.len().min(frames);
    let (mut sum, mut sq, mut count) = ([0.0f64; 3], [0.0f64; 3], 0usize);
    for k in 0..n {
        let i = k * ds.len() / n;
        let s = ds.get_in_epoch(0, i)?;
        // Planar: the red plane, then green, then blue.
        let plane = s.rgb.width() * s.rgb.height();
        for (c, values) in s.rgb.data().chunks_exact(plane).enumerate() {
            for &v in values {
                sum[c] += v as f64;
                sq[c] += (v as f64) * (v as f64);
            }
        }
        count += plane;
    }
    let mean = sum.map(|s| s / count.max(1) as f64);
    let std = std::array::from_fn(|c| {
        (sq[c] / count.max(1) as f64 - mean[c] * mean[c])
            .max(0.0)
            .sqrt()
    });
    Ok((mean, std, n))
}

fn row(name: &str, mean: [f64; 3], std: [f64; 3]) -> String {
    let f = |v: [f64; 3]| format!("{:.3} / {:.3} / {:.3}", v[0], v[1], v[2]);
    format!("| {name} | {} | {} |", f(mean), f(std))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let frames = match args.first().and_then(|a| a.parse::<usize>().ok()) {
        Some(n) => {
            args.remove(0);
            n
        }
        None => 64,
    };
    if args.is_empty() {
        return Err("usage: colour_stats [FRAMES] SPEC...".into());
    }
    println!("| data | mean R / G / B | std R / G / B |");
    println!("|---|---|---|");
    println!(
        "{}",
        row(
            "ImageNet (torchvision's normalisation, ResNet)",
            [0.485, 0.456, 0.406],
            [0.229, 0.224, 0.225]
        )
    );
    println!(
        "{}",
        row(
            "EfficientNet-Lite's input scaling ((x - 127) / 128)",
            [127.0 / 255.0; 3],
            [128.0 / 255.0; 3]
        )
    );
    for spec in &args {
        let (mean, std, n) = stats(spec, frames)?;
        println!("{}", row(&format!("`{spec}` ({n} frames)"), mean, std));
    }
    Ok(())
}
