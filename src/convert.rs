//! Conversions between depthfuse-core's images and libtorch tensors (the loader, the
//! checkpoints' `predict` and evaluation share them).

use crate::error::{Error, Result};
use depthfuse_core::{DepthMap, Rgb};
use tch::{Device, Kind, Tensor};

/// (3, H, W) float tensor of an image.
pub fn rgb_tensor(rgb: &Rgb) -> Tensor {
    Tensor::from_slice(rgb.data()).view([3, rgb.height() as i64, rgb.width() as i64])
}

/// (1, H, W) float tensor of a depth map.
pub fn depth_tensor(d: &DepthMap) -> Tensor {
    Tensor::from_slice(d.data()).view([1, d.height() as i64, d.width() as i64])
}

/// A depth map from a (1, H, W) or (H, W) tensor.
pub fn tensor_to_depth(t: &Tensor) -> Result<DepthMap> {
    let t = t.to_device(Device::Cpu).to_kind(Kind::Float).contiguous();
    let size = t.size();
    let (h, w) = match size.as_slice() {
        [1, h, w] | [h, w] => (*h as usize, *w as usize),
        other => {
            return Err(Error::Invalid(format!(
                "expected a (1, H, W) depth tensor, got {other:?}"
            )));
        }
    };
    let data = Vec::<f32>::try_from(t.view([-1]))?;
    Ok(DepthMap::new(w, h, data)?)
}
