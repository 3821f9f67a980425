//! A classical dense prior for the network to correct ("classical prior + learned residual", as
//! DenseLiDAR, Gu et al. 2021): the nearest-neighbour fill of the sparse input, computed exactly by
//! [`depthfuse_core::baselines::nearest::fill`] (the same function as the `nearest` baseline, so
//! the network starts from exactly what that baseline scores).
//!
//! The fill runs on the CPU whatever the input's device (an exact distance transform is O(H W)
//! sequential scans, microseconds to milliseconds per frame next to a forward pass of tens of
//! milliseconds or more); the result goes back to the input's device. A trace of the network
//! (TorchScript, ONNX) cannot see that code, so a traceable network computes the same fill in
//! tensor operations instead ([`nearest_fill_traceable`]).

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

/// Squared distances that no real pair of pixels reaches: the cost of an unobserved pixel.
const FAR: f64 = 1e12;

/// The nearest-neighbour fill of every image of `sparse` (N, 1, H, W) in metres, 0 = none, in
/// tensor operations (traceable, and exportable to ONNX as ArgMin and GatherElements): each
/// pixel takes the depth of the nearest pixel with a finite depth > 0 (Euclidean distance);
/// an image without any takes 0. The same values as [`nearest_fill`]
/// (Felzenszwalb and Huttenlocher's separable transform, whose ties go to the upper point in a
/// column and then to the point further left): a column pass finds, for each pixel, the nearest
/// observed row of its column (first minimum: the upper on a tie), then a row pass the column
/// minimising the squared distance through it (first minimum: the left). Squared distances are
/// whole numbers, exact in fp32 up to 2^24 (images up to about 2,900 pixels across).
///
/// Memory: N H W (H + W) intermediate values (1.2 M + 1.6 M, 11 MB, at 96 x 128; 18 M + 25 M,
/// 170 MB, at 240 x 320).
///
/// # Panics
/// When `sparse` is not 4-d with one channel.
pub fn nearest_fill_traceable(sparse: &Tensor) -> Tensor {
    let (n, c, h, w) = sparse.size4().expect("(N, 1, H, W) sparse depth");
    assert_eq!(c, 1, "sparse depth has one channel, got {c}");
    let s = sparse.to_kind(Kind::Float).reshape([n, h, w]);
    let observed = s.gt(0.0).logical_and(&s.lt(f64::INFINITY));
    let clean = s.where_self(&observed, &s.zeros_like());
    let opts = (Kind::Float, sparse.device());
    let squared = |len: i64| {
        let i = Tensor::arange(len, opts);
        (i.view([len, 1]) - i.view([1, len])).square()
    };
    // (N, H, H', W): from pixel (y, x) to (y', x) in its column.
    let penalty = observed.logical_not().to_kind(Kind::Float) * FAR;
    let column = squared(h).view([1, h, h, 1]) + penalty.view([n, 1, h, w]);
    let (g, rows) = column.min_dim(2, false);
    let column_value = clean.gather(1, &rows, false);
    // (N, H, Q, X): from pixel (y, q) through the nearest point of column x.
    let row = squared(w).view([1, 1, w, w]) + g.view([n, h, 1, w]);
    let cols = row.argmin(3, false);
    column_value.gather(2, &cols, false).view([n, 1, h, w])
}
