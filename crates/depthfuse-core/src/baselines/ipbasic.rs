//! IP-Basic (Ku, Harakeh & Waslander, "In Defense of Classical Image Processing: Fast Depth
//! Completion on the CPU", CRV 2018): the "fast" pipeline of their `depth_map_utils.fill_in_fast`
//! with Gaussian blur.
//!
//! Steps, on the inverted map (`C - d` for observed pixels, 0 elsewhere, so a max filter keeps the
//! nearer point and empty pixels never win):
//! 1. dilate with a 5x5 diamond;
//! 2. close (dilate then erode) with a 5x5 square;
//! 3. fill empty pixels from a 7x7 dilation;
//! 4. optionally extend the highest value of each column to the top ([`IpBasicConfig::extrapolate`]);
//! 5. fill remaining empty pixels from a 31x31 dilation;
//! 6. **deviation**: fill whatever is still empty with the nearest filled pixel, so the output is
//!    dense even for a few hundred points (the original leaves holes there);
//! 7. 5x5 median blur (edges replicated, as OpenCV);
//! 8. 5x5 Gaussian blur (OpenCV's sigma-0 kernel 1 4 6 4 1 / 16, edges reflected as OpenCV's
//!    default), written only to valid pixels (all of them, after step 6);
//! 9. invert back.
//!
//! Morphology ignores pixels outside the image (OpenCV's default border for dilate and erode).

use super::nearest::{nearest_sources, no_points};
use crate::error::{Error, Result};
use crate::image::DepthMap;
use rayon::prelude::*;

/// Depths at or below this are empty, in the input and in the inverted map (the original's 0.1).
const EPS: f32 = 0.1;

/// Settings of [`complete`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IpBasicConfig {
    /// The inversion constant C in metres (100 for KITTI in the original). Only the validity
    /// threshold depends on it, so it is raised to 1 m above the largest observed depth when the
    /// data go beyond it, instead of dropping far points.
    pub max_depth: f32,
    /// Extend the highest filled pixel of each column to the top row (the original's
    /// `extrapolate`, off by default as there).
    pub extrapolate: bool,
}

impl Default for IpBasicConfig {
    /// KITTI settings: `max_depth` 100 m, no extrapolation.
    fn default() -> Self {
        IpBasicConfig {
            max_depth: 100.0,
            extrapolate: false,
        }
    }
}

/// The inversion depth IP-Basic needs for one frame when the data set's largest depth is not
/// known: a little above the frame's deepest observation (it inverts depth around a value above
/// every observation).
pub fn inversion_depth(sparse: &DepthMap) -> f32 {
    sparse
        .data()
        .iter()
        .copied()
        .filter(|d| d.is_finite())
        .fold(0.0f32, f32::max)
        * 1.05
        + 0.1
}

impl IpBasicConfig {
    /// Settings for a data set whose depths reach `max_depth` metres (e.g. 10 for NYU, 80-100 for
    /// KITTI); other fields as [`Default`].
    pub fn for_max_depth(max_depth: f32) -> Self {
        IpBasicConfig {
            max_depth,
            ..Default::default()
        }
    }
}

/// Completes `sparse` with IP-Basic (see the module docs). Observed pixels are those with a finite
/// depth > 0.1 m. The output is dense: every pixel is > 0.
///
/// # Errors
/// [`Error::Invalid`] when `max_depth` is not positive and finite, or when no pixel is observed
/// ("no valid depth points").
pub fn complete(sparse: &DepthMap, cfg: &IpBasicConfig) -> Result<DepthMap> {
    if !(cfg.max_depth.is_finite() && cfg.max_depth > 0.0) {
        return Err(Error::Invalid(format!(
            "ipbasic: max_depth must be positive and finite, got {}",
            cfg.max_depth
        )));
    }
    let (w, h) = (sparse.width(), sparse.height());
    let observed = |d: f32| d.is_finite() && d > EPS;
    let max_obs = sparse
        .data()
        .iter()
        .copied()
        .filter(|&d| observed(d))
        .fold(f32::NAN, f32::max);
    if max_obs.is_nan() {
        return Err(no_points(sparse));
    }
    // Inverted values are then in [1, C - EPS), never mistaken for empty.
    let c = cfg.max_depth.max(max_obs + 1.0);
    let inv: Vec<f32> = sparse
        .data()
        .iter()
        .map(|&d| if observed(d) { c - d } else { 0.0 })
        .collect();

    let mut m = dilate_diamond5(&inv, w, h);
    m = erode_square(&dilate_square(&m, w, h, 2), w, h, 2);
    let d7 = dilate_square(&m, w, h, 3);
    fill_empty_from(&mut m, &d7);
    if cfg.extrapolate {
        extend_to_top(&mut m, w, h);
    }
    let d31 = dilate_square(&m, w, h, 15);
    fill_empty_from(&mut m, &d31);
    if m.iter().any(|&v| v <= EPS) {
        let filled: Vec<bool> = m.iter().map(|&v| v > EPS).collect();
        let src =
            nearest_sources(w, h, &filled).expect("at least one observed pixel survives dilation");
        m = src.iter().map(|&i| m[i as usize]).collect();
    }
    m = median5(&m, w, h);
    let blurred = gaussian5(&m, w, h);
    for (v, b) in m.iter_mut().zip(blurred) {
        if *v > EPS {
            *v = b;
        }
    }
    let out = m
        .into_iter()
        .map(|v| if v > EPS { c - v } else { 0.0 })
        .collect();
    DepthMap::new(w, h, out)
}

/// Offsets of IP-Basic's 5x5 diamond kernel (|dx| + |dy| <= 2); the reference that
/// [`dilate_diamond5`] is tested against.
#[cfg(test)]
const DIAMOND5: [(i32, i32); 13] = [
    (0, -2),
    (-1, -1),
    (0, -1),
    (1, -1),
    (-2, 0),
    (-1, 0),
    (0, 0),
    (1, 0),
    (2, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
    (0, 2),
];

/// Max over the 5x5 diamond (|dx| + |dy| <= 2), ignoring pixels outside the image. The diamond is
/// split into horizontal runs: width 5 on the centre row, 3 on rows y +- 1, 1 on rows y +- 2, so
/// every step is an elementwise max over whole rows.
fn dilate_diamond5(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let run = |len: usize| {
        let r = len / 2;
        let mut out = Vec::with_capacity(w * h);
        let mut scratch = Vec::new();
        let mut padded = vec![f32::NEG_INFINITY; w + 2 * r];
        for y in 0..h {
            padded[r..r + w].copy_from_slice(&src[y * w..(y + 1) * w]);
            window_1d(&padded, 1, len, f32::max, &mut scratch);
            out.extend_from_slice(&scratch[..w]);
        }
        out
    };
    let (h5, h3) = (run(5), run(3));
    let mut out = h5;
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let mut take = |yy: usize, layer: &[f32]| {
            for (o, &v) in row.iter_mut().zip(&layer[yy * w..(yy + 1) * w]) {
                *o = o.max(v);
            }
        };
        if y >= 1 {
            take(y - 1, &h3);
        }
        if y + 1 < h {
            take(y + 1, &h3);
        }
        if y >= 2 {
            take(y - 2, src);
        }
        if y + 2 < h {
            take(y + 2, src);
        }
    });
    out
}

/// Max over a (2r+1)^2 square, separably (rows then columns).
fn dilate_square(src: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    separable(src, w, h, r, f32::NEG_INFINITY, f32::max)
}

/// Min over a (2r+1)^2 square, separably.
fn erode_square(src: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    separable(src, w, h, r, f32::INFINITY, f32::min)
}

/// A separable (2r+1)^2 window reduction by the idempotent `op` (max or min) with identity `init`
/// (pixels outside are ignored).
///
/// Each 1D pass pads with `init` and doubles window widths (2, 4, 8, ...): a window of width L is
/// `op` of two overlapping power-of-two windows, which is exact for idempotent ops. Every step is
/// an elementwise op over whole rows, so it vectorises, and the cost is O(log r) per pixel.
fn separable(
    src: &[f32],
    w: usize,
    h: usize,
    r: usize,
    init: f32,
    op: impl Fn(f32, f32) -> f32 + Sync + Copy,
) -> Vec<f32> {
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let mut tmp = vec![0.0f32; w * h];
    tmp.par_chunks_mut(w)
        .enumerate()
        .for_each_init(Vec::new, |scratch, (y, row)| {
            let mut padded = vec![init; w + 2 * r];
            padded[r..r + w].copy_from_slice(&src[y * w..(y + 1) * w]);
            window_1d(&padded, 1, 2 * r + 1, op, scratch);
            row.copy_from_slice(&scratch[..w]);
        });
    // Columns: the same doubling with "elements" that are whole rows (stride w).
    let mut padded = vec![init; w * (h + 2 * r)];
    padded[r * w..(r + h) * w].copy_from_slice(&tmp);
    let mut out = Vec::new();
    window_1d(&padded, w, 2 * r + 1, op, &mut out);
    out.truncate(w * h);
    out
}

/// `out[i] = op(x[i], x[i + s], ..., x[i + (len - 1) s])` for all i with the window inside `x`
/// (`s` = `stride`), by doubling; `out` has `x.len() - (len - 1) s` values.
fn window_1d(
    x: &[f32],
    stride: usize,
    len: usize,
    op: impl Fn(f32, f32) -> f32 + Copy,
    out: &mut Vec<f32>,
) {
    let n_out = x.len() - (len - 1) * stride;
    let mut cur = x.to_vec();
    let mut width = 1;
    while 2 * width <= len {
        let shift = width * stride;
        let next: Vec<f32> = cur
            .iter()
            .zip(&cur[shift..])
            .map(|(&a, &b)| op(a, b))
            .collect();
        cur = next;
        width *= 2;
    }
    let shift = (len - width) * stride;
    out.clear();
    out.extend(
        cur[..n_out]
            .iter()
            .zip(&cur[shift..shift + n_out])
            .map(|(&a, &b)| op(a, b)),
    );
}

/// Empty pixels of `m` take the value of `from`.
fn fill_empty_from(m: &mut [f32], from: &[f32]) {
    for (v, &f) in m.iter_mut().zip(from) {
        if *v <= EPS {
            *v = f;
        }
    }
}

/// Above the highest filled pixel of each column, every pixel takes that pixel's value.
fn extend_to_top(m: &mut [f32], w: usize, h: usize) {
    for x in 0..w {
        if let Some(top) = (0..h).find(|&y| m[y * w + x] > EPS) {
            let v = m[top * w + x];
            for y in 0..top {
                m[y * w + x] = v;
            }
        }
    }
}

/// 5x5 median with replicated edges (OpenCV `medianBlur`), exact.
///
/// The 25 window values of a whole row are laid out as 25 arrays (one per offset) and pushed
/// through a sorting network (Batcher's odd-even merge sort for 32 inputs, cut to 25 and pruned to
/// the comparators the middle output depends on). Each comparator is an elementwise min/max over
/// the row, so it vectorises; a per-pixel selection was ~3x slower.
fn median5(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    static NETWORK: std::sync::OnceLock<Vec<(usize, usize)>> = std::sync::OnceLock::new();
    let net = NETWORK.get_or_init(|| median_network(25));
    let mut out = vec![0.0f32; w * h];
    // Blocks of BLOCK pixels keep the 25 lanes in L1 cache (25 * 64 * 4 bytes).
    const BLOCK: usize = 64;
    out.par_chunks_mut(w.max(1)).enumerate().for_each_init(
        || vec![[0.0f32; BLOCK]; 25],
        |lanes, (y, row)| {
            for x0 in (0..w).step_by(BLOCK) {
                let bw = BLOCK.min(w - x0);
                for (k, lane) in lanes.iter_mut().enumerate() {
                    let (dx, dy) = ((k % 5) as i64 - 2, (k / 5) as i64 - 2);
                    let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                    let s = &src[yy * w..(yy + 1) * w];
                    for (i, v) in lane[..bw].iter_mut().enumerate() {
                        *v = s[((x0 + i) as i64 + dx).clamp(0, w as i64 - 1) as usize];
                    }
                }
                for &(a, b) in net {
                    // a < b always; split the borrow to get both lanes mutably.
                    let (lo, hi) = lanes.split_at_mut(b);
                    compare_swap(&mut lo[a], &mut hi[0]);
                }
                row[x0..x0 + bw].copy_from_slice(&lanes[12][..bw]);
            }
        },
    );
    out
}

/// One comparator over a block: min to `p`, max to `q`. Fixed-size arrays and `f32::min`/`max`
/// are what lets LLVM vectorise this (a hand-written `if u < v` select did not, and was 4x slower).
#[inline(always)]
fn compare_swap<const B: usize>(p: &mut [f32; B], q: &mut [f32; B]) {
    for i in 0..B {
        let (u, v) = (p[i], q[i]);
        p[i] = u.min(v);
        q[i] = u.max(v);
    }
}

/// Comparators (a < b: min to a, max to b) of a network that puts the median of `n` inputs at
/// index n / 2: Batcher's odd-even merge sort for the next power of two, without comparators
/// touching the padding (those inputs would be +inf and never move) and without comparators the
/// middle output does not depend on.
fn median_network(n: usize) -> Vec<(usize, usize)> {
    let size = n.next_power_of_two();
    let mut net = Vec::new();
    let mut p = 1;
    while p < size {
        let mut k = p;
        while k >= 1 {
            let mut j = k % p;
            while j + k < size {
                for i in 0..k.min(size - j - k) {
                    if (i + j) / (2 * p) == (i + j + k) / (2 * p) {
                        net.push((i + j, i + j + k));
                    }
                }
                j += 2 * k;
            }
            k /= 2;
        }
        p *= 2;
    }
    net.retain(|&(_, b)| b < n);
    // Backward pass: keep a comparator only if a wire it writes is still needed.
    let mut needed = vec![false; n];
    needed[n / 2] = true;
    let mut kept: Vec<(usize, usize)> = Vec::new();
    for &(a, b) in net.iter().rev() {
        if needed[a] || needed[b] {
            needed[a] = true;
            needed[b] = true;
            kept.push((a, b));
        }
    }
    kept.reverse();
    kept
}

/// Index `i` reflected into 0..n without repeating the edge (OpenCV BORDER_REFLECT_101).
fn reflect101(i: i64, n: usize) -> usize {
    if n == 1 {
        return 0;
    }
    let period = 2 * (n as i64 - 1);
    let m = i.rem_euclid(period);
    (if m < n as i64 { m } else { period - m }) as usize
}

/// 5x5 Gaussian with OpenCV's sigma-0 kernel (1 4 6 4 1) / 16, separably, reflected edges.
fn gaussian5(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    const K: [f32; 5] = [0.0625, 0.25, 0.375, 0.25, 0.0625];
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let mut tmp = vec![0.0f32; w * h];
    tmp.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let s = &src[y * w..(y + 1) * w];
        for (x, o) in row.iter_mut().enumerate() {
            *o = (0..5)
                .map(|k| K[k] * s[reflect101(x as i64 + k as i64 - 2, w)])
                .sum();
        }
    });
    let mut out = vec![0.0f32; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (k, &kv) in K.iter().enumerate() {
            let yy = reflect101(y as i64 + k as i64 - 2, h);
            for (o, &t) in row.iter_mut().zip(&tmp[yy * w..(yy + 1) * w]) {
                *o += kv * t;
            }
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn constant_map_stays_constant_and_dense() {
        let mut s = DepthMap::zeros(40, 30);
        for y in (0..30).step_by(6) {
            for x in (0..40).step_by(7) {
                s.set(x, y, 12.5);
            }
        }
        let d = complete(&s, &IpBasicConfig::default()).unwrap();
        assert!(
            d.data().iter().all(|&v| (v - 12.5).abs() < 1e-4),
            "{:?}",
            &d.data()[..8]
        );
    }

    #[test]
    fn fills_holes_and_keeps_a_sparse_plane_within_a_few_percent() {
        let (w, h) = (120, 60);
        let plane = |x: usize, y: usize| 8.0 + 0.02 * x as f32 + 0.05 * y as f32;
        let mut rng = Rng::new(3);
        let mut s = DepthMap::zeros(w, h);
        for _ in 0..300 {
            let (x, y) = (rng.below(w), rng.below(h));
            s.set(x, y, plane(x, y));
        }
        for extrapolate in [false, true] {
            let d = complete(
                &s,
                &IpBasicConfig {
                    max_depth: 20.0,
                    extrapolate,
                },
            )
            .unwrap();
            assert_eq!(d.count_valid(), w * h, "no holes left");
            for y in 0..h {
                for x in 0..w {
                    let v = s.get(x, y);
                    if v > 0.0 {
                        let rel = (d.get(x, y) - v).abs() / v;
                        assert!(rel < 0.05, "({x}, {y}): {} vs {v}", d.get(x, y));
                    }
                }
            }
        }
    }

    #[test]
    fn very_sparse_input_is_still_dense_between_the_observed_depths() {
        // Two points far apart: the 31x31 fill cannot reach everything, the nearest fill does.
        let mut s = DepthMap::zeros(200, 50);
        s.set(5, 5, 3.0);
        s.set(190, 45, 30.0);
        let d = complete(&s, &IpBasicConfig::for_max_depth(10.0)).unwrap();
        assert!(
            d.data()
                .iter()
                .all(|&v| (3.0 - 1e-3..=30.0 + 1e-3).contains(&v))
        );
        // max_depth 10 is below the 30 m point: it is kept, not dropped.
        assert!((d.get(199, 49) - 30.0).abs() < 1e-3);
    }

    #[test]
    fn nearer_point_wins_the_dilation() {
        // Adjacent points at 5 m and 50 m: the diamond dilation keeps the nearer one around them.
        let mut s = DepthMap::zeros(9, 9);
        s.set(4, 4, 5.0);
        s.set(5, 4, 50.0);
        let d = complete(&s, &IpBasicConfig::default()).unwrap();
        assert!((d.get(4, 4) - 5.0).abs() < 1e-3, "{}", d.get(4, 4));
    }

    #[test]
    fn errors_name_the_problem() {
        let err = complete(&DepthMap::zeros(5, 5), &IpBasicConfig::default())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("no valid depth points") && err.contains("5x5"),
            "{err}"
        );
        let s = DepthMap::new(2, 1, vec![0.05, f32::INFINITY]).unwrap();
        assert!(complete(&s, &IpBasicConfig::default()).is_err());
        let s = DepthMap::new(1, 1, vec![2.0]).unwrap();
        let err = complete(&s, &IpBasicConfig::for_max_depth(f32::NAN))
            .unwrap_err()
            .to_string();
        assert!(err.contains("NaN"), "{err}");
        // A one-pixel map works (edge handling with n = 1).
        assert_eq!(
            complete(&s, &IpBasicConfig::default()).unwrap().data(),
            vec![2.0]
        );
    }

    /// Timing at KITTI's cropped size; run with
    /// `cargo test -p depthfuse-core --lib -- --ignored ipbasic_speed --nocapture`.
    #[test]
    #[ignore]
    fn ipbasic_speed_at_kitti_size() {
        let (w, h) = (1216, 352);
        let mut rng = Rng::new(1);
        for n in [200, 18_000] {
            let mut s = DepthMap::zeros(w, h);
            for _ in 0..n {
                s.set(rng.below(w), rng.below(h), rng.range(2.0, 80.0) as f32);
            }
            let cfg = IpBasicConfig::default();
            complete(&s, &cfg).unwrap();
            let reps = 10;
            let t = std::time::Instant::now();
            for _ in 0..reps {
                std::hint::black_box(complete(&s, &cfg).unwrap());
            }
            let ipb = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
            let t = std::time::Instant::now();
            for _ in 0..reps {
                std::hint::black_box(super::super::nearest::fill(&s).unwrap());
            }
            let nn = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
            let m = vec![1.0f32; w * h];
            let t = std::time::Instant::now();
            std::hint::black_box(median5(&m, w, h));
            let t1 = t.elapsed().as_secs_f64() * 1e3;
            let t = std::time::Instant::now();
            std::hint::black_box(dilate_square(&m, w, h, 15));
            let t2 = t.elapsed().as_secs_f64() * 1e3;
            let t = std::time::Instant::now();
            std::hint::black_box(dilate_diamond5(&m, w, h));
            let t3 = t.elapsed().as_secs_f64() * 1e3;
            let t = std::time::Instant::now();
            std::hint::black_box(gaussian5(&m, w, h));
            let t4 = t.elapsed().as_secs_f64() * 1e3;
            println!("median {t1:.1} d31 {t2:.1} diamond {t3:.1} gauss {t4:.1}");
            println!(
                "{w}x{h}, {n} points, {} threads: ipbasic {ipb:.1} ms, nearest {nn:.1} ms",
                rayon::current_num_threads()
            );
        }
    }

    #[test]
    fn median_and_morphology_match_brute_force() {
        let (w, h) = (13, 9);
        let mut rng = Rng::new(11);
        let src: Vec<f32> = (0..w * h).map(|_| (rng.below(20) as f32) * 0.5).collect();
        let at = |x: i64, y: i64| {
            src[y.clamp(0, h as i64 - 1) as usize * w + x.clamp(0, w as i64 - 1) as usize]
        };
        let med = median5(&src, w, h);
        let d7 = dilate_square(&src, w, h, 3);
        let e5 = erode_square(&src, w, h, 2);
        let dd = dilate_diamond5(&src, w, h);
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let mut win: Vec<f32> = (-2..=2)
                    .flat_map(|dy| (-2..=2).map(move |dx| (dx, dy)))
                    .map(|(dx, dy)| at(x + dx, y + dy))
                    .collect();
                win.sort_by(f32::total_cmp);
                let i = y as usize * w + x as usize;
                assert_eq!(med[i], win[12], "median at ({x}, {y})");
                let inside = |r: i64| {
                    (-r..=r)
                        .flat_map(move |dy| (-r..=r).map(move |dx| (x + dx, y + dy)))
                        .filter(|&(a, b)| a >= 0 && b >= 0 && a < w as i64 && b < h as i64)
                        .map(|(a, b)| src[b as usize * w + a as usize])
                };
                assert_eq!(
                    d7[i],
                    inside(3).fold(f32::NEG_INFINITY, f32::max),
                    "dilate at ({x}, {y})"
                );
                assert_eq!(
                    e5[i],
                    inside(2).fold(f32::INFINITY, f32::min),
                    "erode at ({x}, {y})"
                );
                let diamond = DIAMOND5
                    .iter()
                    .map(|&(dx, dy)| (x + dx as i64, y + dy as i64))
                    .filter(|&(a, b)| a >= 0 && b >= 0 && a < w as i64 && b < h as i64)
                    .map(|(a, b)| src[b as usize * w + a as usize]);
                assert_eq!(
                    dd[i],
                    diamond.fold(f32::NEG_INFINITY, f32::max),
                    "diamond at ({x}, {y})"
                );
            }
        }
        // A full sort network for 25 inputs sorts; the pruned one still finds every median.
        for _ in 0..2000 {
            let mut v: Vec<f32> = (0..25).map(|_| rng.below(8) as f32).collect();
            let mut sorted = v.clone();
            sorted.sort_by(f32::total_cmp);
            for &(a, b) in median_network(25).iter() {
                if v[a] > v[b] {
                    v.swap(a, b);
                }
            }
            assert_eq!(v[12], sorted[12]);
        }
    }

    #[test]
    fn reflect101_matches_opencv() {
        let got: Vec<usize> = (-3..8).map(|i| reflect101(i, 5)).collect();
        assert_eq!(got, vec![3, 2, 1, 0, 1, 2, 3, 4, 3, 2, 1]);
        assert_eq!(reflect101(-2, 2), 0);
        assert_eq!(reflect101(2, 2), 0);
    }
}
