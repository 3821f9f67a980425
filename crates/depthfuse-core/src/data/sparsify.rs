//! Sparsifiers: the sparse depth a model sees, made from a sample. Each one is a spec string
//! ([`Sparsifier::parse`], [`Display`](std::fmt::Display) writes it back) and a pure function of
//! the sample and an explicit [`Rng`], so the same seed gives the same points on any machine.
//!
//! | spec | points |
//! |---|---|
//! | `dataset` | the sample's own sparse depth (KITTI's velodyne_raw, a folder's velodyne_raw/) |
//! | `uniform:N` | exactly N valid ground-truth pixels, drawn without replacement (fewer only if fewer are valid) |
//! | `bernoulli:N` | each valid ground-truth pixel kept with probability N / n_valid (sparse-to-dense's `UniformSampling`: N on average) |
//! | `lidar[:SPEC]` | a planar LIDAR simulated against the ground truth ([`crate::lidar`], `docs/lidar.md`) |
//! | `band:N[,ROWS]` | N random valid points of a horizontal band of ROWS rows (default height / 8) |
//! | `lines:K` | every valid pixel of K evenly spaced rows |
//! | `mix[:LO-HI]` | per frame, half the time the dataset's own sparse depth (when it has one), else `uniform:N` with N log-uniform in [LO, HI] (default 50-500): one model for a planar LIDAR and for scattered points |
//!
//! `band` and `lines` read the sample's sparse depth when it has one (the paper's
//! "reduced-resolution KITTI" is a band of the LIDAR image), else the ground truth. The band is
//! centred on the middle of the rows that hold valid source depth (first to last such row), and
//! shifted to stay inside the image; the K lines are spread evenly from the first to the last such
//! row (both included; one line sits in the middle). `lines` draws nothing from the RNG.

use crate::error::{Error, Result};
use crate::image::{DepthMap, Sample};
use crate::lidar::{self, LidarSpec};
use crate::rng::Rng;
use std::fmt;

/// How to make the sparse input from a sample. See the module docs for each variant's points.
#[derive(Clone, Debug, PartialEq)]
pub enum Sparsifier {
    /// The sample's own sparse depth.
    Dataset,
    /// Exactly N valid ground-truth pixels.
    Uniform(usize),
    /// Each valid pixel kept with probability N / n_valid.
    Bernoulli(usize),
    /// A simulated planar LIDAR (the spec after `lidar:`; see `docs/lidar.md`).
    Lidar(LidarSpec),
    /// N random points in a horizontal band.
    Band {
        /// Points to keep.
        points: usize,
        /// Band height in rows; `None` = image height / 8 (at least 1).
        rows: Option<usize>,
    },
    /// Every valid pixel of K evenly spaced rows.
    Lines(usize),
    /// Per frame: the dataset's sparse depth or `uniform:N`, N log-uniform in [lo, hi].
    Mix {
        /// Fewest uniform points.
        lo: usize,
        /// Most uniform points.
        hi: usize,
    },
}

impl Sparsifier {
    /// The spec forms, with a one-line description each (for CLI help).
    pub const SPECS: [(&'static str, &'static str); 7] = [
        (
            "dataset",
            "the dataset's own sparse depth (e.g. KITTI velodyne_raw)",
        ),
        ("uniform:N", "exactly N random valid ground-truth pixels"),
        (
            "bernoulli:N",
            "each valid pixel with probability N / n_valid (sparse-to-dense)",
        ),
        (
            "lidar[:SPEC]",
            "a simulated planar LIDAR (see docs/lidar.md)",
        ),
        (
            "band:N[,ROWS]",
            "N random points of a horizontal band (default height / 8 rows)",
        ),
        ("lines:K", "all valid pixels of K evenly spaced rows"),
        (
            "mix[:LO-HI]",
            "per frame the dataset's sparse depth or uniform:N, N log-uniform in LO-HI (50-500)",
        ),
    ];

    /// Parses a spec (see the module docs).
    ///
    /// # Errors
    /// [`Error::Spec`] naming the field: `kind` for an unknown name, `points`, `rows` or `lines`
    /// for a missing, non-numeric or zero count; the LIDAR parser's errors for `lidar:`.
    pub fn parse(spec: &str) -> Result<Self> {
        let s = spec.trim();
        let (kind, arg) = match s.split_once(':') {
            Some((k, a)) => (k, Some(a)),
            None => (s, None),
        };
        let count = |text: Option<&str>, field: &str| -> Result<usize> {
            let t = text.map(str::trim).unwrap_or("");
            if t.is_empty() {
                return Err(Error::spec(
                    spec,
                    field,
                    format!("missing; write e.g. `{kind}:200`"),
                ));
            }
            match t.parse::<usize>() {
                Ok(0) => Err(Error::spec(spec, field, "must be > 0")),
                Ok(n) => Ok(n),
                Err(_) => Err(Error::spec(
                    spec,
                    field,
                    format!("`{t}` is not a whole number"),
                )),
            }
        };
        Ok(match kind {
            "dataset" => match arg {
                None => Sparsifier::Dataset,
                Some(a) => {
                    return Err(Error::spec(
                        spec,
                        "dataset",
                        format!("takes no argument, got `{a}`"),
                    ));
                }
            },
            "uniform" => Sparsifier::Uniform(count(arg, "points")?),
            "bernoulli" => Sparsifier::Bernoulli(count(arg, "points")?),
            "lidar" => Sparsifier::Lidar(LidarSpec::parse(arg.unwrap_or("").trim())?),
            "band" => {
                let (points, rows) = match arg.and_then(|a| a.split_once(',')) {
                    Some((p, r)) => (count(Some(p), "points")?, Some(count(Some(r), "rows")?)),
                    None => (count(arg, "points")?, None),
                };
                Sparsifier::Band { points, rows }
            }
            "lines" => Sparsifier::Lines(count(arg, "lines")?),
            "mix" => {
                let (lo, hi) = match arg {
                    None => (50, 500),
                    Some(a) => {
                        let (l, h) = a.split_once('-').ok_or_else(|| {
                            Error::spec(spec, "points", format!("expected LO-HI, got `{a}`"))
                        })?;
                        (count(Some(l), "points")?, count(Some(h), "points")?)
                    }
                };
                if lo > hi {
                    return Err(Error::spec(
                        spec,
                        "points",
                        format!("LO {lo} is above HI {hi}"),
                    ));
                }
                Sparsifier::Mix { lo, hi }
            }
            other => {
                let known: Vec<&str> = Self::SPECS.iter().map(|(s, _)| *s).collect();
                return Err(Error::spec(
                    spec,
                    "kind",
                    format!(
                        "unknown sparsifier `{other}` (expected one of {})",
                        known.join(", ")
                    ),
                ));
            }
        })
    }

    /// True when the sparsifier needs the dataset's own sparse depth (`dataset`).
    pub fn needs_dataset_sparse(&self) -> bool {
        matches!(self, Sparsifier::Dataset)
    }

    /// The sparse depth for `sample`, the same size as its depth map.
    ///
    /// # Errors
    /// [`Error::Invalid`] naming the sample when `dataset` meets a sample without sparse depth,
    /// or when there is no valid depth to sample from; the LIDAR simulator's errors.
    pub fn apply(&self, sample: &Sample, rng: &mut Rng) -> Result<DepthMap> {
        let gt = &sample.depth;
        match self {
            Sparsifier::Dataset => {
                let s = sample.sparse.as_ref().ok_or_else(|| {
                    Error::Invalid(format!("sample {}: the `dataset` sparsifier needs the dataset's own sparse depth, and this frame has none", sample.id))
                })?;
                s.check_size(
                    gt.width(),
                    gt.height(),
                    &format!("sample {}: sparse depth", sample.id),
                )?;
                Ok(s.clone())
            }
            Sparsifier::Uniform(n) => {
                let valid = valid_indices(gt, 0, gt.height());
                no_valid(&valid, sample, "ground truth")?;
                Ok(keep(gt, &choose(valid, *n, rng)))
            }
            Sparsifier::Bernoulli(n) => {
                let valid = valid_indices(gt, 0, gt.height());
                no_valid(&valid, sample, "ground truth")?;
                let p = *n as f64 / valid.len() as f64;
                let kept: Vec<usize> = valid.into_iter().filter(|_| rng.chance(p)).collect();
                Ok(keep(gt, &kept))
            }
            Sparsifier::Lidar(spec) => {
                lidar::simulate_from_depth(spec, gt, &sample.intrinsics, rng)
            }
            Sparsifier::Band { points, rows } => {
                let (src, what) = source(sample)?;
                let (lo, hi) = row_extent(src).ok_or_else(|| no_valid_err(sample, what))?;
                let r = rows.unwrap_or(src.height() / 8).clamp(1, src.height());
                let centre = ((lo + hi) / 2).saturating_sub(r / 2).min(src.height() - r);
                let y0 = band_start(src, r, centre);
                let valid = valid_indices(src, y0, y0 + r);
                Ok(keep(src, &choose(valid, *points, rng)))
            }
            Sparsifier::Mix { lo, hi } => {
                // Both draws happen on every frame, so the stream does not depend on the branch.
                let own = rng.chance(0.5);
                let u = rng.uniform();
                let n = ((*lo as f64).ln() + u * ((*hi as f64).ln() - (*lo as f64).ln()))
                    .exp()
                    .round() as usize;
                if own && sample.sparse.is_some() {
                    Sparsifier::Dataset.apply(sample, rng)
                } else {
                    Sparsifier::Uniform(n.clamp(*lo, *hi)).apply(sample, rng)
                }
            }
            Sparsifier::Lines(k) => {
                let (src, what) = source(sample)?;
                let (lo, hi) = row_extent(src).ok_or_else(|| no_valid_err(sample, what))?;
                let mut out = DepthMap::zeros(src.width(), src.height());
                for y in line_rows(lo, hi, *k) {
                    let row = y * src.width()..(y + 1) * src.width();
                    out.data_mut()[row.clone()].copy_from_slice(&src.data()[row]);
                }
                Ok(out)
            }
        }
    }
}

impl fmt::Display for Sparsifier {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Sparsifier::Dataset => write!(f, "dataset"),
            Sparsifier::Uniform(n) => write!(f, "uniform:{n}"),
            Sparsifier::Bernoulli(n) => write!(f, "bernoulli:{n}"),
            // The LIDAR writes only what differs from its default: empty for the default itself.
            Sparsifier::Lidar(spec) => match spec.to_string() {
                s if s.is_empty() => write!(f, "lidar"),
                s => write!(f, "lidar:{s}"),
            },
            Sparsifier::Band { points, rows: None } => write!(f, "band:{points}"),
            Sparsifier::Band {
                points,
                rows: Some(r),
            } => write!(f, "band:{points},{r}"),
            Sparsifier::Lines(k) => write!(f, "lines:{k}"),
            Sparsifier::Mix { lo: 50, hi: 500 } => write!(f, "mix"),
            Sparsifier::Mix { lo, hi } => write!(f, "mix:{lo}-{hi}"),
        }
    }
}

impl std::str::FromStr for Sparsifier {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Sparsifier::parse(s)
    }
}

impl Sparsifier {
    /// Parses a comma-separated list of specs. Commas also separate the fields of one spec
    /// (`band:200,16`, `lidar:pitch=1,fov=90`), so a piece that does not start with a
    /// sparsifier name continues the previous spec.
    ///
    /// # Errors
    /// The first spec that does not parse ([`Sparsifier::parse`]).
    pub fn parse_list(list: &str) -> Result<Vec<Sparsifier>> {
        let is_name = |n: &str| {
            Sparsifier::SPECS
                .iter()
                .any(|(spec, _)| spec.split([':', '[']).next() == Some(n))
        };
        let mut specs: Vec<String> = Vec::new();
        for piece in list.split(',') {
            let name = piece.split(':').next().unwrap_or("").trim();
            match specs.last_mut() {
                Some(prev) if !is_name(name) => {
                    prev.push(',');
                    prev.push_str(piece);
                }
                _ => specs.push(piece.trim().to_string()),
            }
        }
        specs.iter().map(|s| Sparsifier::parse(s)).collect()
    }

    /// The spec names, as a flag's help lists them: `dataset, uniform:N, ...`.
    pub fn spec_list() -> String {
        Sparsifier::SPECS
            .iter()
            .map(|(spec, _)| *spec)
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Checks that this sparsifier can run on `ds` (`dataset` needs a sparse channel).
    ///
    /// # Errors
    /// [`Error::Invalid`] naming the dataset.
    pub fn check_for(&self, ds: &dyn crate::data::Dataset) -> Result<()> {
        if matches!(self, Sparsifier::Dataset) && !ds.has_sparse() {
            return Err(Error::Invalid(format!(
                "sparsifier `dataset`: {} has no sparse channel; choose e.g. uniform:200 or lidar",
                ds.describe()
            )));
        }
        Ok(())
    }
}

/// A comma-separated list of sparsifiers as one flag value ([`Sparsifier::parse_list`]).
#[derive(Clone, Debug, PartialEq)]
pub struct SparsifierList(pub Vec<Sparsifier>);

impl std::str::FromStr for SparsifierList {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Sparsifier::parse_list(s).map(SparsifierList)
    }
}

/// The map `band` and `lines` sample from: the sample's sparse depth if any, else the ground truth.
fn source(sample: &Sample) -> Result<(&DepthMap, &'static str)> {
    match &sample.sparse {
        Some(s) => {
            s.check_size(
                sample.depth.width(),
                sample.depth.height(),
                &format!("sample {}: sparse depth", sample.id),
            )?;
            Ok((s, "sparse"))
        }
        None => Ok((&sample.depth, "ground truth")),
    }
}

fn no_valid_err(sample: &Sample, what: &str) -> Error {
    Error::Invalid(format!(
        "sample {}: no valid {what} depth to sample from",
        sample.id
    ))
}

fn no_valid(valid: &[usize], sample: &Sample, what: &str) -> Result<()> {
    if valid.is_empty() {
        Err(no_valid_err(sample, what))
    } else {
        Ok(())
    }
}

/// Indices of valid pixels in rows `y0..y1`.
fn valid_indices(map: &DepthMap, y0: usize, y1: usize) -> Vec<usize> {
    let (a, b) = (y0 * map.width(), y1 * map.width());
    (a..b).filter(|&i| map.data()[i] > 0.0).collect()
}

/// The first row of the `r`-row band: `centre` when that band holds valid depth, else the band
/// with the most valid pixels, the one nearest `centre` among equals. (A planar LIDAR's curve can
/// leave the middle of its row extent empty, e.g. a street seen through a gap; a frame with any
/// valid depth always gets points.) `map` must hold a valid pixel.
fn band_start(map: &DepthMap, r: usize, centre: usize) -> usize {
    let per_row: Vec<usize> = map
        .data()
        .chunks(map.width().max(1))
        .map(|row| row.iter().filter(|&&d| d > 0.0).count())
        .collect();
    let count = |y: usize| per_row[y..y + r].iter().sum::<usize>();
    if count(centre) > 0 {
        return centre;
    }
    (0..=map.height() - r)
        .max_by_key(|&y| {
            (
                count(y),
                std::cmp::Reverse(y.abs_diff(centre)),
                std::cmp::Reverse(y),
            )
        })
        .expect("at least one band")
}

/// First and last row holding a valid pixel.
fn row_extent(map: &DepthMap) -> Option<(usize, usize)> {
    let has = |y: &usize| {
        map.data()[y * map.width()..(y + 1) * map.width()]
            .iter()
            .any(|&d| d > 0.0)
    };
    let lo = (0..map.height()).find(has)?;
    let hi = (0..map.height()).rev().find(has)?;
    Some((lo, hi))
}

/// `k` rows spread evenly over `lo..=hi` (both ends included; one row sits in the middle).
fn line_rows(lo: usize, hi: usize, k: usize) -> Vec<usize> {
    // More lines than rows take every row (and a huge count allocates nothing).
    let k = k.min(hi - lo + 1);
    if k == 1 {
        return vec![(lo + hi) / 2];
    }
    let span = (hi - lo) as f64;
    let mut rows: Vec<usize> = (0..k)
        .map(|i| lo + (i as f64 * span / (k - 1) as f64).round() as usize)
        .collect();
    rows.dedup();
    rows
}

/// `n` of `pool` drawn without replacement (all of them when there are fewer), by a partial
/// Fisher-Yates shuffle.
fn choose(mut pool: Vec<usize>, n: usize, rng: &mut Rng) -> Vec<usize> {
    let n = n.min(pool.len());
    for i in 0..n {
        let j = i + rng.below(pool.len() - i);
        pool.swap(i, j);
    }
    pool.truncate(n);
    pool
}

/// A map holding `src` at `indices` and 0 elsewhere.
fn keep(src: &DepthMap, indices: &[usize]) -> DepthMap {
    let mut out = DepthMap::zeros(src.width(), src.height());
    for &i in indices {
        out.data_mut()[i] = src.data()[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sparsifier_lists_keep_commas_inside_specs() {
        let v = Sparsifier::parse_list("uniform:50,uniform:100,band:200,16,lines:4").unwrap();
        let names: Vec<String> = v.iter().map(|s| s.to_string()).collect();
        assert_eq!(names.len(), 4, "{names:?}");
        assert_eq!(names[0], "uniform:50");
        assert!(names[2].starts_with("band:200"), "{names:?}");
        assert!(
            Sparsifier::parse_list("uniform:abc")
                .unwrap_err()
                .to_string()
                .contains("uniform:abc")
        );
    }
    use crate::image::{Intrinsics, Rgb};

    /// 20x10 ground truth, valid (value 1 + index / 1000) except pixels with index % 4 == 0, and
    /// rows 0-1 and 9 all invalid: rows 2..=8 hold 15 valid pixels each, 105 in all.
    fn sample(sparse: Option<DepthMap>) -> Sample {
        let (w, h) = (20, 10);
        let data = (0..w * h)
            .map(|i| {
                if i % 4 == 0 || i / w < 2 || i / w == 9 {
                    0.0
                } else {
                    1.0 + i as f32 / 1000.0
                }
            })
            .collect();
        Sample {
            rgb: Rgb::zeros(w, h),
            depth: DepthMap::new(w, h, data).unwrap(),
            sparse,
            intrinsics: Intrinsics {
                fx: 10.0,
                fy: 10.0,
                cx: 9.5,
                cy: 4.5,
            },
            id: "frame7".into(),
        }
    }

    fn assert_subset_of(out: &DepthMap, src: &DepthMap) {
        for (o, s) in out.data().iter().zip(src.data()) {
            assert!(*o == 0.0 || o == s, "kept {o} where the source has {s}");
        }
    }

    fn run(spec: &str, s: &Sample, seed: u64) -> DepthMap {
        Sparsifier::parse(spec)
            .unwrap()
            .apply(s, &mut Rng::new(seed))
            .unwrap()
    }

    #[test]
    fn uniform_keeps_exactly_n_valid_points_deterministically() {
        let s = sample(None);
        assert_eq!(s.depth.count_valid(), 105);
        let a = run("uniform:30", &s, 1);
        assert_eq!(a.count_valid(), 30);
        assert_subset_of(&a, &s.depth);
        assert_eq!(a, run("uniform:30", &s, 1));
        assert_ne!(a, run("uniform:30", &s, 2));
        // More than available: all of them.
        assert_eq!(run("uniform:500", &s, 1), s.depth);
        let empty = Sample {
            depth: DepthMap::zeros(20, 10),
            ..s
        };
        let e = Sparsifier::Uniform(5)
            .apply(&empty, &mut Rng::new(1))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("frame7") && e.contains("no valid ground truth"),
            "{e}"
        );
    }

    #[test]
    fn bernoulli_keeps_n_on_average() {
        let s = sample(None);
        let mut total = 0;
        for seed in 0..200 {
            let m = run("bernoulli:21", &s, seed);
            assert_subset_of(&m, &s.depth);
            total += m.count_valid();
        }
        // 21 of 105 each time on average: 4200 in 200 draws, binomial sd ~ 58.
        assert!((3900..4500).contains(&total), "{total}");
        assert_eq!(run("bernoulli:21", &s, 3), run("bernoulli:21", &s, 3));
        assert_ne!(run("bernoulli:21", &s, 3), run("bernoulli:21", &s, 4));
        assert_eq!(run("bernoulli:1000", &s, 3), s.depth);
    }

    #[test]
    fn band_stays_in_its_rows_and_prefers_the_sparse_channel() {
        let s = sample(None);
        // Valid rows 2..=8: middle 5, 3 rows -> rows 4..=6 hold 45 valid pixels.
        let m = run("band:10,3", &s, 5);
        assert_eq!(m.count_valid(), 10);
        assert_subset_of(&m, &s.depth);
        for (i, &d) in m.data().iter().enumerate() {
            assert!(
                d == 0.0 || (4..=6).contains(&(i / 20)),
                "point in row {}",
                i / 20
            );
        }
        assert_eq!(run("band:100,3", &s, 5).count_valid(), 45);
        assert_ne!(m, run("band:10,3", &s, 6));
        // Default rows = 10 / 8 = 1: row 5 only (15 valid pixels).
        let one = run("band:100", &s, 5);
        assert_eq!(one.count_valid(), 15);
        assert!(
            one.data()
                .iter()
                .enumerate()
                .all(|(i, &d)| d == 0.0 || i / 20 == 5)
        );
        // With a sparse channel, points come from it: here points in rows 0 (two), 8 and 9 (one
        // each), so the band of 3 rows centred on row 4 (rows 3..=5) holds none of them. The band
        // then moves to the fullest window nearest the centre: rows 0..3 and 7..10 hold two each,
        // and 0..3 (start 3 rows from the centre's start, 3) wins over 7..10 (4 rows away).
        let mut sp = DepthMap::zeros(20, 10);
        for (x, y) in [(1, 0), (3, 0), (5, 8), (7, 9)] {
            sp.set(x, y, 9.0);
        }
        let moved = Sparsifier::parse("band:2,3")
            .unwrap()
            .apply(&sample(Some(sp.clone())), &mut Rng::new(0))
            .unwrap();
        assert_eq!(moved.count_valid(), 2);
        assert_eq!((moved.get(1, 0), moved.get(3, 0)), (9.0, 9.0));
        // One more point in row 9 makes rows 7..10 the fullest band.
        sp.set(9, 9, 9.0);
        let moved = Sparsifier::parse("band:5,3")
            .unwrap()
            .apply(&sample(Some(sp.clone())), &mut Rng::new(0))
            .unwrap();
        assert_eq!(moved.count_valid(), 3);
        assert_eq!(moved.get(1, 0), 0.0);
        sp.set(9, 9, 0.0);
        // Nothing valid at all is an error naming the frame.
        let e = Sparsifier::parse("band:2,3")
            .unwrap()
            .apply(&sample(Some(DepthMap::zeros(20, 10))), &mut Rng::new(0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("frame7"), "{e}");
        let all = run("band:9,10", &sample(Some(sp.clone())), 0);
        assert_eq!(all, sp);
    }

    #[test]
    fn lines_keep_whole_rows_evenly_spaced() {
        let s = sample(None);
        // Valid rows 2..=8, 4 lines -> rows 2, 4, 6, 8.
        let m = run("lines:4", &s, 0);
        assert_eq!(m.count_valid(), 60);
        for y in 0..10 {
            let row = &m.data()[y * 20..(y + 1) * 20];
            let want = &s.depth.data()[y * 20..(y + 1) * 20];
            if [2, 4, 6, 8].contains(&y) {
                assert_eq!(row, want, "row {y}");
            } else {
                assert!(row.iter().all(|&d| d == 0.0), "row {y}");
            }
        }
        assert_eq!(line_rows(2, 8, 1), vec![5]);
        assert_eq!(line_rows(0, 2, 5), vec![0, 1, 2]);
        // More lines than rows: every valid row.
        assert_eq!(run("lines:50", &s, 0), s.depth);
    }

    #[test]
    fn dataset_returns_the_sparse_channel_or_names_the_sample() {
        let mut sp = DepthMap::zeros(20, 10);
        sp.set(3, 3, 4.25);
        assert_eq!(run("dataset", &sample(Some(sp.clone())), 0), sp);
        let e = Sparsifier::Dataset
            .apply(&sample(None), &mut Rng::new(0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("sample frame7") && e.contains("has none"), "{e}");
        assert!(
            Sparsifier::Dataset.needs_dataset_sparse()
                && !Sparsifier::Lines(2).needs_dataset_sparse()
        );
    }

    #[test]
    fn lidar_delegates_to_the_simulator() {
        for spec in ["lidar", "lidar:planes=3,spread=2"] {
            let s = Sparsifier::parse(spec).unwrap();
            assert_eq!(s.to_string(), spec);
            assert_eq!(Sparsifier::parse(&s.to_string()).unwrap(), s);
        }
        assert_eq!(
            Sparsifier::parse("lidar:").unwrap(),
            Sparsifier::Lidar(LidarSpec::default())
        );
        let e = Sparsifier::parse("lidar:bogus=1").unwrap_err();
        assert!(
            matches!(&e, Error::Spec { field, .. } if field == "bogus"),
            "{e}"
        );
        // A wall 3 m away: the level plane 10 cm below the camera lands just below the centre row.
        let (w, h) = (64, 48);
        let s = Sample {
            rgb: Rgb::zeros(w, h),
            depth: DepthMap::new(w, h, vec![3.0; w * h]).unwrap(),
            sparse: None,
            intrinsics: Intrinsics {
                fx: 50.0,
                fy: 50.0,
                cx: 31.5,
                cy: 23.5,
            },
            id: "wall".into(),
        };
        let sp = Sparsifier::parse("lidar").unwrap();
        let a = sp.apply(&s, &mut Rng::new(1)).unwrap();
        assert_eq!((a.width(), a.height()), (w, h));
        assert!(a.count_valid() > 10, "{}", a.count_valid());
        assert_eq!(a, sp.apply(&s, &mut Rng::new(1)).unwrap());
    }

    #[test]
    fn specs_round_trip_and_errors_name_the_field() {
        for spec in [
            "dataset",
            "uniform:200",
            "bernoulli:500",
            "band:200",
            "band:200,16",
            "lines:3",
        ] {
            let s = Sparsifier::parse(spec).unwrap();
            assert_eq!(s.to_string(), spec);
            assert_eq!(Sparsifier::parse(&s.to_string()).unwrap(), s);
        }
        assert_eq!(
            Sparsifier::parse(" uniform: 7 ").unwrap(),
            Sparsifier::Uniform(7)
        );
        assert_eq!(
            Sparsifier::parse("band:5,2").unwrap(),
            Sparsifier::Band {
                points: 5,
                rows: Some(2)
            }
        );
        for (spec, field, problem) in [
            ("uniform:abc", "points", "`abc` is not a whole number"),
            ("uniform:0", "points", "must be > 0"),
            ("uniform", "points", "missing"),
            ("bernoulli:-3", "points", "not a whole number"),
            ("foo:3", "kind", "unknown sparsifier `foo`"),
            ("band:", "points", "missing"),
            ("band:20,", "rows", "missing"),
            ("band:20,0", "rows", "must be > 0"),
            ("lines:x", "lines", "not a whole number"),
            ("dataset:1", "dataset", "takes no argument"),
        ] {
            match Sparsifier::parse(spec) {
                Err(Error::Spec {
                    spec: s,
                    field: f,
                    problem: p,
                }) => {
                    assert_eq!((s.as_str(), f.as_str()), (spec, field));
                    assert!(p.contains(problem), "{spec}: {p}");
                }
                other => panic!("{spec}: {other:?}"),
            }
        }
        let e = Sparsifier::parse("foo:3").unwrap_err().to_string();
        assert!(
            e.starts_with("bad spec `foo:3`: kind:") && e.contains("uniform:N"),
            "{e}"
        );
    }

    #[test]
    fn mix_draws_the_dataset_channel_or_a_uniform_count_in_range() {
        let mut gt = DepthMap::zeros(40, 30);
        for v in gt.data_mut() {
            *v = 3.0;
        }
        let mut own = DepthMap::zeros(40, 30);
        for x in 0..40 {
            own.set(x, 15, 2.0);
        }
        let sample = Sample {
            rgb: crate::image::Rgb::zeros(40, 30),
            depth: gt,
            sparse: Some(own.clone()),
            intrinsics: crate::image::Intrinsics {
                fx: 30.0,
                fy: 30.0,
                cx: 19.5,
                cy: 14.5,
            },
            id: "mix".into(),
        };
        let mix = Sparsifier::parse("mix:20-100").unwrap();
        assert_eq!(mix, Sparsifier::Mix { lo: 20, hi: 100 });
        assert_eq!(mix.to_string(), "mix:20-100");
        assert_eq!(Sparsifier::parse("mix").unwrap().to_string(), "mix");
        let mut rng = Rng::new(4);
        let (mut dataset, mut counts) = (0, Vec::new());
        for _ in 0..200 {
            let s = mix.apply(&sample, &mut rng).unwrap();
            if s == own {
                dataset += 1;
            } else {
                counts.push(s.count_valid());
            }
        }
        assert!(
            (70..=130).contains(&dataset),
            "{dataset} of 200 from the dataset"
        );
        assert!(counts.iter().all(|n| (20..=100).contains(n)), "{counts:?}");
        // Log-uniform: about half the counts below the geometric mean, sqrt(20 * 100) = 44.7.
        let below = counts.iter().filter(|&&n| n < 45).count() as f64 / counts.len() as f64;
        assert!((0.35..=0.65).contains(&below), "{below}");
        // Without a sparse channel every frame is uniform.
        let bare = Sample {
            sparse: None,
            ..sample
        };
        assert!(
            (0..20)
                .all(|_| (20..=100).contains(&mix.apply(&bare, &mut rng).unwrap().count_valid()))
        );
        assert!(Sparsifier::parse("mix:100-20").is_err());
        assert!(Sparsifier::parse("mix:abc").is_err());
    }
}
