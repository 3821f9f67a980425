//! The depth feature network (paper figure, blue): a stack of sparsity-invariant convolutions
//! (default 5 layers, kernels 7, 5, 3, 3, 3) on the sparse depth, without SCNN's final 1x1 layer,
//! so it outputs a depth feature per pixel and the propagated observation mask.

use super::DepthConfig;
use super::layers::SparseConv;
use tch::Tensor;
use tch::nn;

/// Sparse conv stack.
#[derive(Debug)]
pub struct DepthNet {
    layers: Vec<SparseConv>,
    /// Feature channels of the output.
    pub out_channels: i64,
}

impl DepthNet {
    /// Builds `cfg.kernels.len()` layers under `p / "layers" / i`.
    pub fn new(p: &nn::Path, cfg: &DepthConfig) -> Self {
        let c = cfg.channels;
        // The first layer reads raw (normalised) depth; the others ReLU'd features.
        let gain = |i: usize| {
            if i == 0 {
                1.0
            } else {
                std::f64::consts::SQRT_2
            }
        };
        let layers = cfg
            .kernels
            .iter()
            .enumerate()
            .map(|(i, &k)| {
                SparseConv::new(
                    &(p / "layers" / i),
                    if i == 0 { 1 } else { c },
                    c,
                    k,
                    gain(i),
                )
            })
            .collect();
        DepthNet {
            layers,
            out_channels: c,
        }
    }

    /// The sparse convolutions, in order (for tests of their statistics).
    #[cfg(test)]
    pub(crate) fn layers(&self) -> &[SparseConv] {
        &self.layers
    }

    /// Features (N, C, H, W) and propagated mask (N, 1, H, W) from normalised sparse depth `d`
    /// and its observation mask `m`.
    pub fn forward(&self, d: &Tensor, m: &Tensor) -> (Tensor, Tensor) {
        // Each layer's output is 0 where no observation reached it, so only the input needs
        // masking.
        let (mut x, mut mask) = (d * m.to_kind(d.kind()), m.shallow_clone());
        for layer in &self.layers {
            let (y, m2) = layer.forward_masked(&x, &mask);
            x = y.relu();
            mask = m2;
        }
        (x, mask)
    }
}
