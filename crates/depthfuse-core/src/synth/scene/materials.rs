//! Surfaces' appearance: procedural patterns (value noise, stripes, checks, wood), materials
//! of two colours, and the scene's light.

use super::V3;

/// A procedural pattern: the mix between a material's two colours at a surface coordinate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pattern {
    /// The first colour only.
    Solid,
    /// Fractal value noise with the given feature size (m).
    Noise(f32),
    /// Wood rings of the given spacing (m), distorted by noise.
    Wood(f32),
    /// Square tiles of the given size (m) with thin grout lines in the second colour.
    Tiles(f32),
    /// Bricks of the given height (m; twice as long), offset every other row, mortar in the
    /// second colour.
    Bricks(f32),
    /// Parallel stripes of the given width (m).
    Stripes(f32),
    /// A checkerboard of the given square size (m).
    Checker(f32),
    /// Asphalt (noise) with a dashed centre line along the second coordinate, where the first
    /// coordinate equals the given value.
    Road(f32),
    /// Texture `texture` of the bank ([`crate::synth::textures::bank`]), tiled every `size`
    /// metres, in the material's first colour ([`crate::synth::textures::Texture::in_colour`]).
    Photo {
        /// Index into the bank.
        texture: u32,
        /// Metres per repeat.
        size: f32,
    },
}

/// A surface's appearance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// The pattern.
    pub pattern: Pattern,
    /// First colour (linear RGB in [0, 1]).
    pub a: [f32; 3],
    /// Second colour.
    pub b: [f32; 3],
    /// Seed of the noise, so equal materials look equal and different ones differ.
    pub seed: u32,
}

impl Material {
    /// A plain colour.
    pub fn solid(rgb: [f32; 3]) -> Self {
        Material {
            pattern: Pattern::Solid,
            a: rgb,
            b: rgb,
            seed: 0,
        }
    }

    /// Albedo at surface coordinate (s, t), metres.
    pub(super) fn albedo(&self, s: f32, t: f32) -> V3 {
        let m = match self.pattern {
            Pattern::Photo { texture, size } => {
                return self.photo_albedo(texture, s / size, t / size);
            }
            Pattern::Solid => 0.0,
            Pattern::Noise(f) => fbm(s / f, t / f, self.seed),
            Pattern::Wood(f) => {
                let r = (s * s + (t * 0.15) * (t * 0.15)).sqrt() / f
                    + 1.5 * fbm(s * 2.0, t * 0.5, self.seed);
                let x = r.fract();
                if x < 0.3 {
                    1.0
                } else {
                    0.15 * fbm(s * 8.0, t * 8.0, self.seed ^ 7)
                }
            }
            Pattern::Tiles(f) => {
                let (u, v) = ((s / f).rem_euclid(1.0), (t / f).rem_euclid(1.0));
                let g = 0.04;
                if u < g || v < g {
                    1.0
                } else {
                    0.1 * value_noise((s / f).floor() * 3.1, (t / f).floor() * 1.7, self.seed)
                }
            }
            Pattern::Bricks(h) => {
                let row = (t / h).floor();
                let shift = if (row as i64).rem_euclid(2) == 0 {
                    0.0
                } else {
                    0.5
                };
                let u = (s / (2.0 * h) + shift).rem_euclid(1.0);
                let v = (t / h).rem_euclid(1.0);
                if u < 0.05 || v < 0.1 {
                    1.0
                } else {
                    0.2 * value_noise((s / (2.0 * h) + shift).floor(), row, self.seed)
                }
            }
            Pattern::Stripes(w) => {
                if (s / w).floor() as i64 % 2 == 0 {
                    0.0
                } else {
                    1.0
                }
            }
            Pattern::Checker(f) => {
                if ((s / f).floor() as i64 + (t / f).floor() as i64).rem_euclid(2) == 0 {
                    0.0
                } else {
                    1.0
                }
            }
            Pattern::Road(centre) => {
                let line = (s - centre).abs() < 0.08 && t.rem_euclid(9.0) < 3.0;
                if line {
                    1.0
                } else {
                    0.25 * fbm(s * 3.0, t * 3.0, self.seed)
                }
            }
        };
        // A faint large-scale variation on every surface, as real paint and light are never flat.
        let grain = 0.92 + 0.08 * value_noise(s * 1.3, t * 1.3, self.seed ^ 0x5bd1);
        let mix = |i: usize| (self.a[i] * (1.0 - m) + self.b[i] * m) * grain;
        [mix(0), mix(1), mix(2)]
    }

    /// A bank texture's texel in the material's colour. A scene only gets photo patterns from a
    /// loaded bank (checked by [`crate::synth::SynthConfig::validate`]); without one the surface
    /// keeps its plain colour.
    fn photo_albedo(&self, texture: u32, u: f32, v: f32) -> V3 {
        match crate::synth::textures::bank() {
            Ok(bank) => {
                bank.textures[texture as usize % bank.textures.len()].in_colour(u, v, self.a)
            }
            Err(_) => self.a,
        }
    }
}

fn hash2(x: i32, y: i32, seed: u32) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^= h >> 15;
    (h >> 8) as f32 / (1u32 << 24) as f32
}

/// Value noise in [0, 1): smooth interpolation of random values on the integer lattice.
fn value_noise(x: f32, y: f32, seed: u32) -> f32 {
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i32, fy as i32);
    let (tx, ty) = (x - fx, y - fy);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let a = hash2(ix, iy, seed) + (hash2(ix + 1, iy, seed) - hash2(ix, iy, seed)) * sx;
    let b = hash2(ix, iy + 1, seed) + (hash2(ix + 1, iy + 1, seed) - hash2(ix, iy + 1, seed)) * sx;
    a + (b - a) * sy
}

/// Three octaves of value noise, in [0, 1).
fn fbm(x: f32, y: f32, seed: u32) -> f32 {
    (4.0 * value_noise(x, y, seed)
        + 2.0 * value_noise(2.0 * x, 2.0 * y, seed ^ 1)
        + value_noise(4.0 * x, 4.0 * y, seed ^ 2))
        / 7.0
}

/// The scene's light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// A point light (indoor lamp); intensity falls off as 1 / (1 + (d / 3 m)^2).
    Point {
        /// Position, metres.
        position: [f32; 3],
        /// Intensity at close range.
        intensity: f32,
    },
    /// A directional light (the sun).
    Sun {
        /// Direction towards the light.
        direction: [f32; 3],
        /// Intensity.
        intensity: f32,
    },
}
