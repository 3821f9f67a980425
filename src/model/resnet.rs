//! ResNet-18/34/50 encoder with torchvision parameter names (`conv1`, `bn1`,
//! `layer1.0.conv1`, `layer2.0.downsample.0`, ...), so a torchvision state_dict converted to
//! safetensors loads by name. Returns the feature maps of every stage for skip connections.

use super::layers::{Conv, ConvBn, KAIMING_FAN_OUT, batch_norm};
use crate::error::{Error, Result};
use std::path::Path;
use tch::Tensor;
use tch::nn;

/// Feature maps of the encoder stages.
pub struct EncoderFeatures {
    /// After conv1/bn1/relu: stride 2, 64 channels.
    pub stem: Tensor,
    /// layer1..layer4: strides 4, 8, 16, 32.
    pub stages: [Tensor; 4],
}

#[derive(Debug)]
struct Block {
    conv1: ConvBn,
    conv2: ConvBn,
    /// Bottleneck only.
    conv3: Option<ConvBn>,
    downsample: Option<ConvBn>,
}

impl Block {
    fn new(p: &nn::Path, c_in: i64, width: i64, stride: i64, bottleneck: bool) -> Self {
        // torchvision's init and names for every encoder conv and its BatchNorm (the
        // variables are created conv first, as before, so a seed gives the same weights).
        let conv_bn = |conv: nn::Path, bn: nn::Path, c_in, c_out, k, stride| {
            let c = Conv::with_init(conv, c_in, c_out, k, stride, false, KAIMING_FAN_OUT);
            ConvBn::from_parts(c, Some(batch_norm(bn, c_out)))
        };
        let c_out = if bottleneck { width * 4 } else { width };
        let downsample = (stride != 1 || c_in != c_out).then(|| {
            let d = p / "downsample";
            conv_bn(&d / "0", &d / "1", c_in, c_out, 1, stride)
        });
        if bottleneck {
            // torchvision v1.5: the stride sits on the 3x3 conv.
            Block {
                conv1: conv_bn(p / "conv1", p / "bn1", c_in, width, 1, 1),
                conv2: conv_bn(p / "conv2", p / "bn2", width, width, 3, stride),
                conv3: Some(conv_bn(p / "conv3", p / "bn3", width, c_out, 1, 1)),
                downsample,
            }
        } else {
            Block {
                conv1: conv_bn(p / "conv1", p / "bn1", c_in, width, 3, stride),
                conv2: conv_bn(p / "conv2", p / "bn2", width, width, 3, 1),
                conv3: None,
                downsample,
            }
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let mut y = self.conv1.forward_t(x, train).relu();
        y = self.conv2.forward_t(&y, train);
        if let Some(c3) = &self.conv3 {
            y = c3.forward_t(&y.relu(), train);
        }
        let identity = match &self.downsample {
            Some(d) => d.forward_t(x, train),
            None => x.shallow_clone(),
        };
        (y + identity).relu()
    }

    fn fold_batch_norm(&mut self) {
        self.conv1.fold_batch_norm();
        self.conv2.fold_batch_norm();
        self.conv3.iter_mut().for_each(ConvBn::fold_batch_norm);
        self.downsample.iter_mut().for_each(ConvBn::fold_batch_norm);
    }
}

/// A torchvision-compatible ResNet without its classifier.
#[derive(Debug)]
pub struct ResNet {
    stem: ConvBn,
    layers: [Vec<Block>; 4],
    /// Output channels of layer1..layer4.
    pub stage_channels: [i64; 4],
}

impl ResNet {
    /// ResNet of `depth` 18, 34 or 50 taking `c_in` input channels (3 = RGB, 4 = RGB-D).
    ///
    /// # Panics
    /// On another depth; [`super::ModelConfig::validate`] rejects it earlier with a message.
    pub fn new(p: &nn::Path, depth: usize, c_in: i64) -> Self {
        let (counts, bottleneck) = match depth {
            18 => ([2, 2, 2, 2], false),
            34 => ([3, 4, 6, 3], false),
            50 => ([3, 4, 6, 3], true),
            _ => panic!("unsupported ResNet depth {depth}"),
        };
        let expansion = if bottleneck { 4 } else { 1 };
        let mut c = 64;
        let widths = [64, 128, 256, 512];
        let layers = std::array::from_fn(|i| {
            let lp = p / format!("layer{}", i + 1);
            (0..counts[i])
                .map(|j| {
                    let stride = if i > 0 && j == 0 { 2 } else { 1 };
                    let b = Block::new(&(&lp / j), c, widths[i], stride, bottleneck);
                    c = widths[i] * expansion;
                    b
                })
                .collect()
        });
        ResNet {
            stem: ConvBn::from_parts(
                Conv::with_init(p / "conv1", c_in, 64, 7, 2, false, KAIMING_FAN_OUT),
                Some(batch_norm(p / "bn1", 64)),
            ),
            layers,
            stage_channels: widths.map(|w| w * expansion),
        }
    }

    /// Folds every BatchNorm into its convolution for eval-mode forwards
    /// ([`ConvBn::fold_batch_norm`]).
    pub fn fold_batch_norm(&mut self) {
        self.stem.fold_batch_norm();
        self.layers
            .iter_mut()
            .flatten()
            .for_each(Block::fold_batch_norm);
    }

    /// The stem and the four stage outputs.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> EncoderFeatures {
        let stem = self.stem.forward_t(x, train).relu();
        let mut h = stem.max_pool2d([3, 3], [2, 2], [1, 1], [1, 1], false);
        let stages = std::array::from_fn(|i| {
            h = self.layers[i]
                .iter()
                .fold(h.shallow_clone(), |a, b| b.forward_t(&a, train));
            h.shallow_clone()
        });
        EncoderFeatures { stem, stages }
    }
}

/// Loads a torchvision ResNet state_dict (converted to safetensors, names like `conv1.weight`,
/// `layer1.0.bn1.running_mean`) into the encoder under `prefix` (e.g. `context.encoder`).
/// See [`load_encoder`].
///
/// # Errors
/// As [`load_encoder`].
pub fn load_torchvision_encoder(vs: &nn::VarStore, path: &Path, prefix: &str) -> Result<usize> {
    load_encoder(vs, path, prefix, super::Encoder::Resnet)
}

/// Loads an ImageNet state_dict of `encoder`'s kind (converted to safetensors: torchvision names
/// for the ResNet, `efficientnet_pytorch` names for EfficientNet-Lite) into the encoder under
/// `prefix` ("": at the root). The classifier (`fc.*`; `_conv_head`, `_bn1`, `_fc` at the top level) and
/// `num_batches_tracked` are skipped; a 3-channel stem fills the RGB part of a stem with more
/// input channels (RGB-D, or RGB + depth + mask + prior), leaving the others as initialised.
/// Returns the number of tensors set.
///
/// # Errors
/// An unreadable file, a shape mismatch, a name the encoder does not have, or a file that sets
/// nothing (wrong names).
pub fn load_encoder(
    vs: &nn::VarStore,
    path: &Path,
    prefix: &str,
    encoder: super::Encoder,
) -> Result<usize> {
    let (classifier, stem): (&[&str], &str) = match encoder {
        super::Encoder::Resnet => (&["fc."], "conv1.weight"),
        super::Encoder::EfficientnetLite0 => {
            (&["_fc.", "_conv_head.", "_bn1."], "_conv_stem.weight")
        }
    };
    let tensors = Tensor::read_safetensors(path)
        .map_err(|e| Error::Model(format!("{}: {e}", path.display())))?;
    let vars = vs.variables();
    let mut set = 0;
    for (name, src) in tensors {
        if classifier.iter().any(|c| name.starts_with(c)) || name.ends_with("num_batches_tracked") {
            continue;
        }
        let key = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}.{name}")
        };
        let Some(dst) = vars.get(&key) else {
            return Err(Error::Model(format!(
                "{}: `{name}` has no counterpart `{key}` in the model",
                path.display()
            )));
        };
        let (ds, ss) = (dst.size(), src.size());
        let mut dst = dst.shallow_clone();
        tch::no_grad(|| -> Result<()> {
            if ds == ss {
                dst.copy_(&src.to_kind(dst.kind()));
            } else if name == stem
                && ds.len() == 4
                && ss.len() == 4
                && ds[1] > 3
                && ss[1] == 3
                && ds[0] == ss[0]
            {
                dst.narrow(1, 0, 3).copy_(&src.to_kind(dst.kind()));
            } else {
                return Err(Error::Model(format!(
                    "{}: `{name}` has shape {ss:?}, the model's `{key}` {ds:?}",
                    path.display()
                )));
            }
            Ok(())
        })?;
        set += 1;
    }
    if set == 0 {
        return Err(Error::Model(format!(
            "{}: no {} tensors found",
            path.display(),
            encoder.name()
        )));
    }
    Ok(set)
}
