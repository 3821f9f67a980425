//! ResNet-18/34/50 encoder with torchvision parameter names (`conv1`, `bn1`,
//! `layer1.0.conv1`, `layer2.0.downsample.0`, ...), so a torchvision state_dict converted to
//! safetensors loads by name. Returns the feature maps of every stage for skip connections.

use super::layers::{Conv, KAIMING_FAN_OUT, batch_norm};
use crate::error::{Error, Result};
use std::path::Path;
use tch::Tensor;
use tch::nn::{self, ModuleT};

/// Feature maps of the encoder stages.
pub struct EncoderFeatures {
    /// After conv1/bn1/relu: stride 2, 64 channels.
    pub stem: Tensor,
    /// layer1..layer4: strides 4, 8, 16, 32.
    pub stages: [Tensor; 4],
}

#[derive(Debug)]
struct Block {
    conv1: Conv,
    bn1: nn::BatchNorm,
    conv2: Conv,
    bn2: nn::BatchNorm,
    /// Bottleneck only.
    conv3: Option<(Conv, nn::BatchNorm)>,
    downsample: Option<(Conv, nn::BatchNorm)>,
}

impl Block {
    fn new(p: &nn::Path, c_in: i64, width: i64, stride: i64, bottleneck: bool) -> Self {
        let bn = |name: &str, c| batch_norm(p / name, c);
        // torchvision's init for every encoder conv.
        let conv = |q: nn::Path, c_in, c_out, k, stride| {
            Conv::with_init(q, c_in, c_out, k, stride, false, KAIMING_FAN_OUT)
        };
        let c_out = if bottleneck { width * 4 } else { width };
        let downsample = (stride != 1 || c_in != c_out).then(|| {
            let d = p / "downsample";
            (
                conv(&d / "0", c_in, c_out, 1, stride),
                batch_norm(&d / "1", c_out),
            )
        });
        if bottleneck {
            // torchvision v1.5: the stride sits on the 3x3 conv.
            Block {
                conv1: conv(p / "conv1", c_in, width, 1, 1),
                bn1: bn("bn1", width),
                conv2: conv(p / "conv2", width, width, 3, stride),
                bn2: bn("bn2", width),
                conv3: Some((conv(p / "conv3", width, c_out, 1, 1), bn("bn3", c_out))),
                downsample,
            }
        } else {
            Block {
                conv1: conv(p / "conv1", c_in, width, 3, stride),
                bn1: bn("bn1", width),
                conv2: conv(p / "conv2", width, width, 3, 1),
                bn2: bn("bn2", width),
                conv3: None,
                downsample,
            }
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let mut y = self.bn1.forward_t(&self.conv1.forward(x), train).relu();
        y = self.bn2.forward_t(&self.conv2.forward(&y), train);
        if let Some((c3, b3)) = &self.conv3 {
            y = b3.forward_t(&c3.forward(&y.relu()), train);
        }
        let identity = match &self.downsample {
            Some((c, b)) => b.forward_t(&c.forward(x), train),
            None => x.shallow_clone(),
        };
        (y + identity).relu()
    }
}

/// A torchvision-compatible ResNet without its classifier.
#[derive(Debug)]
pub struct ResNet {
    conv1: Conv,
    bn1: nn::BatchNorm,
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
            conv1: Conv::with_init(p / "conv1", c_in, 64, 7, 2, false, KAIMING_FAN_OUT),
            bn1: batch_norm(p / "bn1", 64),
            layers,
            stage_channels: widths.map(|w| w * expansion),
        }
    }

    /// The stem and the four stage outputs.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> EncoderFeatures {
        let stem = self.bn1.forward_t(&self.conv1.forward(x), train).relu();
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
/// `fc.*` and `num_batches_tracked` are skipped; a 3-channel `conv1` fills the RGB part of a
/// conv1 with more input channels (RGB-D, or RGB + depth + mask + prior), leaving the others as
/// initialised. Returns the number of tensors set.
///
/// # Errors
/// An unreadable file, a shape mismatch, or a file that sets nothing (wrong names).
pub fn load_torchvision_encoder(vs: &nn::VarStore, path: &Path, prefix: &str) -> Result<usize> {
    let tensors = Tensor::read_safetensors(path)
        .map_err(|e| Error::Model(format!("{}: {e}", path.display())))?;
    let vars = vs.variables();
    let mut set = 0;
    for (name, src) in tensors {
        if name.starts_with("fc.") || name.ends_with("num_batches_tracked") {
            continue;
        }
        let key = format!("{prefix}.{name}");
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
            } else if name == "conv1.weight"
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
            "{}: no ResNet tensors found",
            path.display()
        )));
    }
    Ok(set)
}
