//! Ma et al. (ICRA 2018), "Sparse-to-Dense": the `early-ma` baseline, an RGB-D ResNet with
//! their UpProj decoder.

use super::context::unpool2x2;
use super::layers::{Conv, ConvBn};
use super::resnet::ResNet;
use tch::Tensor;
use tch::nn;

/// Ma et al.'s UpProj: unpool -> [5x5 conv, BN, ReLU, 3x3 conv, BN] + [5x5 conv, BN], sum, ReLU.
#[derive(Debug)]
struct UpProj {
    a5: ConvBn,
    a3: ConvBn,
    b5: ConvBn,
}

/// Ma et al. (ICRA 2018): RGB-D ResNet, 1x1 conv + BN to half the channels, 4 UpProj halving
/// channels, 3x3 conv to one channel (starting at 0, see [`super::DepthModel::new`]), bilinear
/// upsample to the input size. With a dense prior the input has more channels.
#[derive(Debug)]
pub struct MaNet {
    encoder: ResNet,
    reduce: ConvBn,
    blocks: Vec<UpProj>,
    head: Conv,
}

impl MaNet {
    /// Builds it under `p` with a `resnet`-deep encoder on `c_in` channels.
    pub fn new(p: &nn::Path, resnet: usize, c_in: i64, batch_norm: bool) -> Self {
        let encoder = ResNet::new(&(p / "encoder"), resnet, c_in);
        let c4 = encoder.stage_channels[3];
        let mut c = c4 / 2;
        let reduce = ConvBn::new(&(p / "reduce"), ("conv", "bn"), c4, c, 1, 1, batch_norm);
        let blocks = (0..4)
            .map(|i| {
                let q = p / "decoder" / i;
                let b = UpProj {
                    a5: ConvBn::new(&q, ("a_conv5", "a_bn5"), c, c / 2, 5, 1, batch_norm),
                    a3: ConvBn::new(&q, ("a_conv3", "a_bn3"), c / 2, c / 2, 3, 1, batch_norm),
                    b5: ConvBn::new(&q, ("b_conv5", "b_bn5"), c, c / 2, 5, 1, batch_norm),
                };
                c /= 2;
                b
            })
            .collect();
        MaNet {
            encoder,
            reduce,
            blocks,
            head: Conv::zeros(p / "head", c, 1, 3),
        }
    }

    /// Folds every BatchNorm into its convolution for eval-mode forwards.
    pub fn fold_batch_norm(&mut self) {
        self.encoder.fold_batch_norm();
        self.reduce.fold_batch_norm();
        for b in &mut self.blocks {
            for c in [&mut b.a5, &mut b.a3, &mut b.b5] {
                c.fold_batch_norm();
            }
        }
    }

    /// One-channel pre-activation output at the resolution of `x`.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let (_, _, h, w) = x.size4().expect("4-d input");
        let f = self.encoder.forward_t(x, train);
        let mut y = self.reduce.forward_t(&f.stages[3], train);
        for b in &self.blocks {
            let (_, _, yh, yw) = y.size4().expect("4-d");
            let u = unpool2x2(&y, (2 * yh, 2 * yw));
            let a = b.a3.forward_t(&b.a5.forward_t(&u, train).relu(), train);
            y = (a + b.b5.forward_t(&u, train)).relu();
        }
        self.head
            .forward(&y)
            .upsample_bilinear2d([h, w], false, None, None)
    }
}
