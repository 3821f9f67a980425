//! A classical dense prior for the network to correct ("classical prior + learned residual", as
//! DenseLiDAR, Gu et al. 2021): the nearest-neighbour fill of the sparse input, computed exactly by
//! [`depthfuse_core::baselines::nearest::fill`] (the same function as the `nearest` baseline, so
//! the network starts from exactly what that baseline scores).
//!
//! The fill runs on the CPU whatever the input's device (an exact distance transform is O(H W)
//! sequential scans, microseconds to milliseconds per frame next to a forward pass of tens of
//! milliseconds or more); the result goes back to the input's device.

use depthfuse_core::DepthMap;
use depthfuse_core::baselines::nearest;
use tch::{Device, Kind, Tensor};

/// The nearest-neighbour fill of every image of `sparse` (N, 1, H, W) in metres, 0 = none
/// observed: each pixel takes the depth of the nearest pixel with a finite depth > 0 (observed
/// pixels keep theirs). An image without any observation fills with 0. Returns (N, 1, H, W) float
/// on `sparse`'s device, without gradient.
///
/// # Panics
/// When `sparse` is not 4-d with one channel (a programming error: the model builds it).
pub fn nearest_fill(sparse: &Tensor) -> Tensor {
    per_image(sparse, |map| nearest::fill(map).ok().map(|d| d.into_data()))
}

/// The distance in pixels from every pixel of `sparse` (N, 1, H, W) to its nearest observed
/// pixel (0 at observed pixels; 0 everywhere in an image without any observation), as
/// [`nearest_fill`]: (N, 1, H, W) float on `sparse`'s device, without gradient.
///
/// # Panics
/// As [`nearest_fill`].
pub fn nearest_distance(sparse: &Tensor) -> Tensor {
    per_image(sparse, nearest::distances)
}

/// `f` of every image of `sparse` on the CPU, 0 for an image where it gives `None`.
fn per_image(sparse: &Tensor, f: impl Fn(&DepthMap) -> Option<Vec<f32>>) -> Tensor {
    let (n, c, h, w) = sparse.size4().expect("(N, 1, H, W) sparse depth");
    assert_eq!(c, 1, "sparse depth has one channel, got {c}");
    let cpu = sparse
        .detach()
        .to_device(Device::Cpu)
        .to_kind(Kind::Float)
        .contiguous();
    let values = Vec::<f32>::try_from(cpu.view([-1])).expect("float tensor to Vec<f32>");
    let (hu, wu) = (h as usize, w as usize);
    let mut out = Vec::with_capacity(values.len());
    for image in values.chunks(hu * wu) {
        let map = DepthMap::new(wu, hu, image.to_vec()).expect("size matches the chunk");
        match f(&map) {
            Some(v) => out.extend_from_slice(&v),
            // No observed pixel (or an empty image): nothing to fill from.
            None => out.extend(std::iter::repeat_n(0.0f32, hu * wu)),
        }
    }
    Tensor::from_slice(&out)
        .view([n, 1, h, w])
        .to_device(sparse.device())
}
