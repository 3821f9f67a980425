//! Materials and textures: palettes of real-world colours, wood, fabric, leaves and random
//! patterns with strong edges.

use super::r;
use crate::rng::Rng;
use crate::synth::scene::{Material, Pattern};

/// A random colour from a few palettes of real-world materials, jittered.
pub(super) fn colour(rng: &mut Rng) -> [f32; 3] {
    const PALETTE: [[f32; 3]; 12] = [
        [0.85, 0.82, 0.75], // off-white
        [0.6, 0.45, 0.3],   // wood
        [0.35, 0.25, 0.18], // dark wood
        [0.55, 0.6, 0.65],  // grey-blue
        [0.7, 0.3, 0.25],   // red
        [0.3, 0.45, 0.3],   // green
        [0.25, 0.3, 0.5],   // blue
        [0.8, 0.7, 0.4],    // ochre
        [0.4, 0.4, 0.42],   // grey
        [0.15, 0.15, 0.17], // black
        [0.9, 0.9, 0.92],   // white
        [0.6, 0.5, 0.55],   // mauve
    ];
    let c = PALETTE[rng.below(PALETTE.len())];
    let j = r(rng, 0.85, 1.15);
    [
        (c[0] * j).min(1.0),
        (c[1] * j).min(1.0),
        (c[2] * j).min(1.0),
    ]
}

/// A random material; patterns with strong edges are common on purpose, so that colour edges
/// are often not depth edges.
pub(super) fn material(rng: &mut Rng) -> Material {
    let a = colour(rng);
    let b = colour(rng);
    let pattern = match rng.below(8) {
        0 | 1 => Pattern::Solid,
        2 => Pattern::Noise(r(rng, 0.1, 1.0)),
        3 => Pattern::Wood(r(rng, 0.02, 0.08)),
        4 => Pattern::Tiles(r(rng, 0.2, 0.6)),
        5 => Pattern::Bricks(r(rng, 0.06, 0.12)),
        6 => Pattern::Stripes(r(rng, 0.05, 0.4)),
        _ => Pattern::Checker(r(rng, 0.1, 0.5)),
    };
    Material {
        pattern,
        a,
        b,
        seed: rng.next_u64() as u32,
    }
}

/// Wood: rings in light and dark brown.
fn wood(rng: &mut Rng) -> Material {
    let base = [
        [0.62, 0.45, 0.28],
        [0.45, 0.3, 0.18],
        [0.75, 0.6, 0.42],
        [0.3, 0.2, 0.13],
    ][rng.below(4)];
    let j = r(rng, 0.85, 1.1);
    Material {
        pattern: Pattern::Wood(r(rng, 0.02, 0.07)),
        a: base.map(|v| (v * j).min(1.0)),
        b: base.map(|v| v * 0.7 * j),
        seed: rng.next_u64() as u32,
    }
}

/// Fabric: a plain colour with fine noise.
pub(super) fn fabric(rng: &mut Rng) -> Material {
    let a = colour(rng);
    Material {
        pattern: Pattern::Noise(r(rng, 0.02, 0.08)),
        a,
        b: a.map(|v| v * 0.75),
        seed: rng.next_u64() as u32,
    }
}

/// Furniture: wood, a painted colour or a random pattern.
pub(super) fn furniture_material(rng: &mut Rng) -> Material {
    match rng.below(3) {
        0 => wood(rng),
        1 => Material::solid(colour(rng)),
        _ => material(rng),
    }
}

pub(super) fn leaves(rng: &mut Rng) -> Material {
    Material {
        pattern: Pattern::Noise(0.04),
        a: [0.2, r(rng, 0.35, 0.5), 0.15],
        b: [0.1, 0.25, 0.08],
        seed: rng.next_u64() as u32,
    }
}
