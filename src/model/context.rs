//! The context feature network (paper figure, red): a ResNet encoder, four residual
//! up-projection blocks (ResUpProj) with three skip connections from the encoder, and a 3x3
//! conv to the context features, brought to the input resolution.

use super::efficientnet::EfficientNetLite;
use super::layers::{Conv, ConvBn, cat_channels, in_nhwc};
use super::resnet::{EncoderFeatures, ResNet};
use super::{ContextConfig, Encoder};
use std::sync::atomic::{AtomicBool, Ordering};
use tch::Tensor;
use tch::nn;

/// Unpooling as in Ma et al. (2x2, the value in the top-left corner, zeros elsewhere), then
/// cropped to `size` (H, W) so odd encoder sizes line up with the skip features.
pub fn unpool2x2(x: &Tensor, size: (i64, i64)) -> Tensor {
    let (n, c, h, w) = x.size4().expect("4-d features");
    // Built channels-last, the layout of the convolutions around it.
    in_nhwc(x, |t| {
        t.reshape([n, h, 1, w, 1, c])
            .constant_pad_nd([0, 0, 0, 1, 0, 0, 0, 1])
            .reshape([n, 2 * h, 2 * w, c])
            .narrow(1, 0, size.0)
            .narrow(2, 0, size.1)
    })
}

/// Residual up-projection block as drawn: UnPool(2x2) -> Conv5x5 -> ReLU -> Conv3x3 -> ReLU ->
/// Conv3x3 -> Sum with the Conv5x5 output, then a ReLU when `relu` (Ma et al.'s UpProj has one
/// there; without it one block's last 3x3 conv composes linearly with the next block's 5x5).
/// BatchNorm after each conv when enabled.
#[derive(Debug)]
pub struct ResUpProj {
    conv5: ConvBn,
    conv3a: ConvBn,
    conv3b: ConvBn,
    relu: bool,
}

impl ResUpProj {
    /// A block from `c_in` to `c_out` channels, with a ReLU after the sum when `relu`.
    pub fn new(p: &nn::Path, c_in: i64, c_out: i64, batch_norm: bool, relu: bool) -> Self {
        ResUpProj {
            conv5: ConvBn::new(p, ("conv5", "bn5"), c_in, c_out, 5, 1, batch_norm),
            conv3a: ConvBn::new(p, ("conv3a", "bn3a"), c_out, c_out, 3, 1, batch_norm),
            conv3b: ConvBn::new(p, ("conv3b", "bn3b"), c_out, c_out, 3, 1, batch_norm),
            relu,
        }
    }

    fn fold_batch_norm(&mut self) {
        for c in [&mut self.conv5, &mut self.conv3a, &mut self.conv3b] {
            c.fold_batch_norm();
        }
    }

    /// Unpools `x` to `size`, concatenates `skip` (if any) and applies the block.
    pub fn forward_t(
        &self,
        x: &Tensor,
        skip: Option<&Tensor>,
        size: (i64, i64),
        train: bool,
    ) -> Tensor {
        let mut h = unpool2x2(x, size);
        if let Some(s) = skip {
            h = cat_channels(&[h, s.shallow_clone()]);
        }
        let r = self.conv5.forward_t(&h, train);
        let y = self.conv3a.forward_t(&r.relu(), train).relu();
        let sum = self.conv3b.forward_t(&y, train) + r;
        if self.relu { sum.relu() } else { sum }
    }
}

/// The context network's encoder, either kind.
#[derive(Debug)]
enum ContextEncoder {
    ResNet(ResNet),
    EfficientNet(EfficientNetLite),
}

impl ContextEncoder {
    fn forward_t(&self, x: &Tensor, train: bool) -> EncoderFeatures {
        match self {
            ContextEncoder::ResNet(e) => e.forward_t(x, train),
            ContextEncoder::EfficientNet(e) => e.forward_t(x, train),
        }
    }

    fn fold_batch_norm(&mut self) {
        match self {
            ContextEncoder::ResNet(e) => e.fold_batch_norm(),
            ContextEncoder::EfficientNet(e) => e.fold_batch_norm(),
        }
    }

    fn stage_channels(&self) -> [i64; 4] {
        match self {
            ContextEncoder::ResNet(e) => e.stage_channels,
            ContextEncoder::EfficientNet(e) => e.stage_channels,
        }
    }
}

/// Encoder + 4 ResUpProj + 3 skips -> context features (N, out_channels, H, W).
#[derive(Debug)]
pub struct ContextNet {
    encoder: ContextEncoder,
    /// Run the encoder in eval mode without gradients, as training with a frozen encoder asks
    /// (its BatchNorm statistics then stay the pretrained ones).
    frozen_encoder: AtomicBool,
    reduce: ConvBn,
    blocks: Vec<ResUpProj>,
    out: Conv,
    /// Number of output channels.
    pub out_channels: i64,
}

impl ContextNet {
    /// Builds it under `p` (`p / "encoder"` holds the torchvision-named ResNet or the
    /// `efficientnet_pytorch`-named EfficientNet-Lite).
    pub fn new(p: &nn::Path, cfg: &ContextConfig, c_in: i64) -> Self {
        let encoder = match cfg.encoder {
            Encoder::Resnet => {
                ContextEncoder::ResNet(ResNet::new(&(p / "encoder"), cfg.resnet, c_in))
            }
            Encoder::EfficientnetLite0 => {
                ContextEncoder::EfficientNet(EfficientNetLite::lite0(&(p / "encoder"), c_in, false))
            }
        };
        let [c1, c2, c3, c4] = encoder.stage_channels();
        let d0 = cfg.decoder_channels;
        // 1x1 conv + BN to the decoder width (Ma et al. use half the encoder's channels).
        let reduce = ConvBn::new(
            &(p / "reduce"),
            ("conv", "bn"),
            c4,
            d0,
            1,
            1,
            cfg.batch_norm,
        );
        let widths = [d0 / 2, d0 / 4, d0 / 8, d0 / 16];
        // Skips from layer3, layer2, layer1 into blocks 0, 1, 2; block 3 has none.
        let skips = [c3, c2, c1, 0];
        let mut c = d0;
        let blocks = (0..4)
            .map(|i| {
                let b = ResUpProj::new(
                    &(p / "decoder" / i),
                    c + skips[i],
                    widths[i],
                    cfg.batch_norm,
                    cfg.upproj_relu,
                );
                c = widths[i];
                b
            })
            .collect();
        let out = Conv::new(p / "out", c, cfg.out_channels, 3, 1, true);
        ContextNet {
            encoder,
            frozen_encoder: AtomicBool::new(false),
            reduce,
            blocks,
            out,
            out_channels: cfg.out_channels,
        }
    }

    /// Folds every BatchNorm into its convolution for eval-mode forwards.
    pub fn fold_batch_norm(&mut self) {
        self.encoder.fold_batch_norm();
        self.reduce.fold_batch_norm();
        self.blocks.iter_mut().for_each(ResUpProj::fold_batch_norm);
    }

    /// Freezes the encoder (see `frozen_encoder`) or lets it train again.
    pub fn set_encoder_frozen(&self, frozen: bool) {
        self.frozen_encoder.store(frozen, Ordering::Relaxed);
    }

    /// Context features at the resolution of `x` (N, c_in, H, W).
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let (_, _, h, w) = x.size4().expect("4-d input");
        let f = if self.frozen_encoder.load(Ordering::Relaxed) {
            tch::no_grad(|| self.encoder.forward_t(x, false))
        } else {
            self.encoder.forward_t(x, train)
        };
        let [s1, s2, s3, _] = &f.stages;
        let mut y = self.reduce.forward_t(&f.stages[3], train);
        let targets = [spatial(s3), spatial(s2), spatial(s1), spatial(&f.stem)];
        let skips = [Some(s3), Some(s2), Some(s1), None];
        for (i, block) in self.blocks.iter().enumerate() {
            y = block.forward_t(&y, skips[i], targets[i], train);
        }
        // Stride 2 -> input size; bilinear copes with odd sizes.
        // (Autocast upsamples in fp32: back to the activations' kind.)
        let y = y
            .relu()
            .upsample_bilinear2d([h, w], false, None, None)
            .to_kind(super::layers::activation_kind(y.device()));
        self.out.forward(&y)
    }
}

/// The deepest stride of the encoders: five stride-2 stages.
pub const ENCODER_STRIDE: i64 = 32;

/// The size a context network whose encoder pads as TensorFlow's "same" (EfficientNet-Lite)
/// should see a frame of `size` (H, W) at, when it was trained on frames of `trained` (H, W):
/// each side grown to the nearest length at or above it with the training side's remainder
/// modulo [`ENCODER_STRIDE`]. "Same" padding centres a stride-2 output on another input pixel
/// for an odd input than for an even one, so at other remainders than training's some stage's
/// features sit shifted against the image by up to half its stride, a shift the decoder never
/// saw; padded, every stage has training's parities.
pub fn aligned_size(size: (i64, i64), trained: (i64, i64)) -> (i64, i64) {
    let side = |n: i64, t: i64| n + (t - n).rem_euclid(ENCODER_STRIDE);
    (side(size.0, trained.0), side(size.1, trained.1))
}

impl ContextNet {
    /// Whether the encoder pads as TensorFlow's "same", so that where its features sit on the
    /// image depends on the input's parities ([`aligned_size`]). ResNet pads symmetrically.
    pub fn pads_same(&self) -> bool {
        matches!(self.encoder, ContextEncoder::EfficientNet(_))
    }

    /// As [`ContextNet::forward_t`], with `x` first padded at the bottom and right, its edge
    /// pixels repeated, to `padded` (H, W), and the features cropped back to `x`'s size.
    pub fn forward_padded_t(&self, x: &Tensor, train: bool, padded: (i64, i64)) -> Tensor {
        let (h, w) = spatial(x);
        if padded == (h, w) {
            return self.forward_t(x, train);
        }
        assert!(padded.0 >= h && padded.1 >= w, "pad {h}x{w} to {padded:?}");
        let x =
            super::layers::channels_last(&x.replication_pad2d([0, padded.1 - w, 0, padded.0 - h]));
        self.forward_t(&x, train).narrow(2, 0, h).narrow(3, 0, w)
    }
}

/// (H, W) of a 4-d feature map.
pub(crate) fn spatial(t: &Tensor) -> (i64, i64) {
    let (_, _, h, w) = t.size4().expect("4-d features");
    (h, w)
}
