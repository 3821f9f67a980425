//! Nearest-neighbour fill: every pixel takes the depth of the nearest observed pixel (Euclidean
//! distance in pixels), computed exactly in O(H W) by the separable distance transform of
//! Felzenszwalb & Huttenlocher ("Distance Transforms of Sampled Functions", 2012), tracking the
//! argmin instead of only the distance.

use crate::error::{Error, Result};
use crate::image::DepthMap;
use rayon::prelude::*;

/// Fills every pixel of `sparse` with the depth of its nearest observed (finite, > 0) pixel.
/// Observed pixels keep their value.
///
/// Ties (two observed pixels at the same distance) are broken deterministically: the column pass
/// prefers the upper point, the row pass the point further left; the result does not depend on
/// the number of threads.
///
/// # Errors
/// [`Error::Invalid`] "no valid depth points" when no pixel is observed.
pub fn fill(sparse: &DepthMap) -> Result<DepthMap> {
    let observed: Vec<bool> = sparse
        .data()
        .iter()
        .map(|&d| d.is_finite() && d > 0.0)
        .collect();
    let src = nearest_sources(sparse.width(), sparse.height(), &observed)
        .ok_or_else(|| no_points(sparse))?;
    let data = src.iter().map(|&i| sparse.data()[i as usize]).collect();
    DepthMap::new(sparse.width(), sparse.height(), data)
}

/// The Euclidean distance in pixels from every pixel of `sparse` to the nearest observed (finite,
/// > 0) pixel, row-major (0 at observed pixels); `None` when no pixel is observed. The same
/// distance transform as [`fill`], so the distance is that of the depth [`fill`] copies.
pub fn distances(sparse: &DepthMap) -> Option<Vec<f32>> {
    let observed: Vec<bool> = sparse
        .data()
        .iter()
        .map(|&d| d.is_finite() && d > 0.0)
        .collect();
    let w = sparse.width();
    let src = nearest_sources(w, sparse.height(), &observed)?;
    Some(
        src.iter()
            .enumerate()
            .map(|(i, &s)| {
                let (dx, dy) = (
                    (i % w) as f64 - (s as usize % w) as f64,
                    (i / w) as f64 - (s as usize / w) as f64,
                );
                dx.hypot(dy) as f32
            })
            .collect(),
    )
}

pub(crate) fn no_points(sparse: &DepthMap) -> Error {
    Error::Invalid(format!(
        "no valid depth points in the {}x{} sparse map",
        sparse.width(),
        sparse.height()
    ))
}

/// For each pixel (row-major) the index of the nearest pixel with `observed[i]`, or `None` when no
/// pixel is observed (or the image is empty).
pub(crate) fn nearest_sources(width: usize, height: usize, observed: &[bool]) -> Option<Vec<u32>> {
    debug_assert_eq!(observed.len(), width * height);
    if width == 0 || height == 0 || !observed.iter().any(|&o| o) {
        return None;
    }
    // Column pass: the nearest observed row in the same column, by a downward and an upward scan
    // over whole rows (cache-friendly). NONE marks a column without any observed pixel.
    const NONE: u32 = u32::MAX;
    let mut row = vec![NONE; width * height];
    let mut last = vec![NONE; width];
    for y in 0..height {
        for x in 0..width {
            if observed[y * width + x] {
                last[x] = y as u32;
            }
            row[y * width + x] = last[x];
        }
    }
    let mut next = vec![NONE; width];
    for y in (0..height).rev() {
        for x in 0..width {
            if observed[y * width + x] {
                next[x] = y as u32;
            }
            let up = row[y * width + x];
            let down = next[x];
            // Take the lower point only when strictly closer, so ties go to the upper one.
            if down != NONE && (up == NONE || down as usize - y < y - up as usize) {
                row[y * width + x] = down;
            }
        }
    }
    // Row pass: in row y, site x has the parabola (q - x)^2 + g(x) with g(x) the squared column
    // distance; the lower envelope gives the exact 2D nearest point.
    let mut out = vec![0u32; width * height];
    out.par_chunks_mut(width).enumerate().for_each_init(
        || (Vec::with_capacity(width), Vec::with_capacity(width + 1)),
        |(v, z), (y, out_row)| {
            let rows = &row[y * width..(y + 1) * width];
            let g = |x: usize| {
                let dy = y as i64 - rows[x] as i64;
                dy * dy
            };
            lower_envelope(width, |x| rows[x] != NONE, g, v, z);
            let mut k = 0;
            for (q, o) in out_row.iter_mut().enumerate() {
                // Strict comparison: at an exact boundary the left site wins.
                while k + 1 < v.len() && z[k + 1] < q as f64 {
                    k += 1;
                }
                let x = v[k];
                *o = rows[x] * width as u32 + x as u32;
            }
        },
    );
    Some(out)
}

/// Fills `v` with the sites of the lower envelope of the parabolas (q - x)^2 + g(x) over the
/// sites `x` with `is_site(x)`, and `z[k]` with the left end of site `v[k]`'s interval.
///
/// Intersections are computed in f64 from integers below 2^40; two distinct intersections are
/// rationals with denominators < 2 * width, so they differ by far more than f64 rounding and the
/// comparisons are exact for any image that fits in memory.
fn lower_envelope(
    width: usize,
    is_site: impl Fn(usize) -> bool,
    g: impl Fn(usize) -> i64,
    v: &mut Vec<usize>,
    z: &mut Vec<f64>,
) {
    v.clear();
    z.clear();
    for q in (0..width).filter(|&x| is_site(x)) {
        let fq = g(q) + (q * q) as i64;
        let mut s = f64::NEG_INFINITY;
        while let Some(&p) = v.last() {
            let fp = g(p) + (p * p) as i64;
            s = (fq - fp) as f64 / (2 * (q - p)) as f64;
            if s <= *z.last().unwrap() {
                v.pop();
                z.pop();
                s = f64::NEG_INFINITY;
            } else {
                break;
            }
        }
        v.push(q);
        z.push(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn brute_min_d2(w: usize, obs: &[bool], i: usize) -> i64 {
        let (x, y) = ((i % w) as i64, (i / w) as i64);
        (0..obs.len())
            .filter(|&j| obs[j])
            .map(|j| {
                let (dx, dy) = ((j % w) as i64 - x, (j / w) as i64 - y);
                dx * dx + dy * dy
            })
            .min()
            .unwrap()
    }

    #[test]
    fn matches_brute_force_on_random_maps() {
        let mut rng = Rng::new(7);
        for trial in 0..200 {
            let w = 1 + (rng.next_u64() % 13) as usize;
            let h = 1 + (rng.next_u64() % 11) as usize;
            let density = [0.02, 0.1, 0.3, 0.9][trial % 4];
            let mut sparse = DepthMap::zeros(w, h);
            for d in sparse.data_mut() {
                if rng.uniform() < density {
                    // Quantised depths make ties in value as well as in distance likely.
                    *d = 1.0 + (rng.next_u64() % 50) as f32;
                }
            }
            if sparse.count_valid() == 0 {
                assert!(
                    fill(&sparse)
                        .unwrap_err()
                        .to_string()
                        .contains("no valid depth points")
                );
                assert!(distances(&sparse).is_none());
                continue;
            }
            let obs: Vec<bool> = sparse.data().iter().map(|&d| d > 0.0).collect();
            let src = nearest_sources(w, h, &obs).unwrap();
            let dense = fill(&sparse).unwrap();
            let dist = distances(&sparse).unwrap();
            for i in 0..w * h {
                let j = src[i] as usize;
                assert!(
                    obs[j],
                    "trial {trial}: source {j} of pixel {i} not observed"
                );
                let (dx, dy) = (
                    (j % w) as i64 - (i % w) as i64,
                    (j / w) as i64 - (i / w) as i64,
                );
                assert_eq!(
                    dx * dx + dy * dy,
                    brute_min_d2(w, &obs, i),
                    "trial {trial} {w}x{h} pixel {i}"
                );
                assert_eq!(dense.data()[i], sparse.data()[j]);
                let brute = (brute_min_d2(w, &obs, i) as f64).sqrt();
                assert!(
                    (dist[i] as f64 - brute).abs() < 1e-5,
                    "trial {trial} pixel {i}"
                );
                if obs[i] {
                    assert_eq!(j, i);
                }
            }
        }
    }

    #[test]
    fn hand_case_and_tie_breaking() {
        // Points at (0, 0) = 1 and (4, 0) = 5 in a 5x3 map: column 2 is equidistant -> left point.
        let mut s = DepthMap::zeros(5, 3);
        s.set(0, 0, 1.0);
        s.set(4, 0, 5.0);
        let d = fill(&s).unwrap();
        assert_eq!(d.data(), [1.0, 1.0, 1.0, 5.0, 5.0].repeat(3));
        // Vertical tie: (0, 0) = 1 and (0, 2) = 3; pixel (0, 1) takes the upper one.
        let mut s = DepthMap::zeros(1, 3);
        s.set(0, 0, 1.0);
        s.set(0, 2, 3.0);
        assert_eq!(fill(&s).unwrap().data(), vec![1.0, 1.0, 3.0]);
    }

    #[test]
    fn nan_and_negative_are_not_observed() {
        let s = DepthMap::new(3, 1, vec![f32::NAN, -2.0, 4.0]).unwrap();
        assert_eq!(fill(&s).unwrap().data(), vec![4.0; 3]);
        assert!(fill(&DepthMap::zeros(0, 0)).is_err());
    }
}
