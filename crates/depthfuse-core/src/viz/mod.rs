//! Pictures and plots: colour-mapped depth ([`colorize`]), error maps ([`error_map`]), LIDAR points
//! over the camera image ([`overlay_points`]), labelled grids of tiles ([`panel`]), line plots as
//! PNG ([`plot_lines`]) or inline SVG ([`LineChart`]), and colour bars that key a picture's colours
//! to metres ([`ColourScale`]). The raster functions return interleaved 8-bit RGB (or write a PNG
//! atomically); their text uses the DejaVu Sans font embedded in the binary, so no system font is
//! needed. The SVG ones return markup for the HTML report, every text escaped.
//!
//! Depth pictures of one figure row should share one scale ([`depth_range`]) so that colours are
//! comparable between prediction, ground truth and baselines.

mod axes;
mod chart;
mod colorbar;
mod font;
mod panel;
mod plot;
mod svg;

pub use chart::{CHART_HEIGHT, CHART_WIDTH, LineChart};
pub use colorbar::{COLORBAR_WIDTH, ColourScale};
pub use panel::{LABEL_BAND, Tile, panel, write_panel};
pub use plot::{PLOT_HEIGHT, PLOT_WIDTH, plot_lines};
pub use svg::escape;

use crate::error::{Error, Result};
use crate::image::{DepthMap, Rgb};

/// A colour map from [0, 1] to RGB.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Colormap {
    /// Google's Turbo (Mikhailov 2019), by the published polynomial approximation (Ruofei Du).
    #[default]
    Turbo,
    /// Matplotlib's viridis (perceptually uniform, luminance increasing), by a degree-6
    /// polynomial fit (Matt Zucker's).
    Viridis,
}

/// The colour map of [`error_map`]: zero error is its colour at 0.
pub const ERROR_COLORMAP: Colormap = Colormap::Turbo;

impl Colormap {
    /// Every colour map, in the order the CLI lists them.
    pub const ALL: [Colormap; 2] = [Colormap::Turbo, Colormap::Viridis];

    /// The name used on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Colormap::Turbo => "turbo",
            Colormap::Viridis => "viridis",
        }
    }

    /// The colour at `t` (clamped to [0, 1]; NaN gives the colour at 0) as RGB in [0, 1].
    pub fn rgb_f32(&self, t: f32) -> [f32; 3] {
        let x = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) } as f64;
        let c = match self {
            Colormap::Turbo => {
                // Coefficients of the Apache-2.0 GLSL approximation by Ruofei Du (Google, 2019).
                const R: [f64; 6] = [
                    0.13572138,
                    4.61539260,
                    -42.66032258,
                    132.13108234,
                    -152.94239396,
                    59.28637943,
                ];
                const G: [f64; 6] = [
                    0.09140261,
                    2.19418839,
                    4.84296658,
                    -14.18503333,
                    4.27729857,
                    2.82956604,
                ];
                const B: [f64; 6] = [
                    0.10667330,
                    12.64194608,
                    -60.58204836,
                    110.36276771,
                    -89.90310912,
                    27.34824973,
                ];
                [horner(&R, x), horner(&G, x), horner(&B, x)]
            }
            Colormap::Viridis => {
                const R: [f64; 7] = [
                    0.2777273272234177,
                    0.1050930431085774,
                    -0.3308618287255563,
                    -4.634230498983486,
                    6.228269936347081,
                    4.776384997670288,
                    -5.435455855934631,
                ];
                const G: [f64; 7] = [
                    0.005407344544966578,
                    1.404613529898575,
                    0.214847559468213,
                    -5.799100973351585,
                    14.17993336680509,
                    -13.74514537774601,
                    4.645852612178535,
                ];
                const B: [f64; 7] = [
                    0.3340998053353061,
                    1.384590162594685,
                    0.09509516302823659,
                    -19.33244095627987,
                    56.69055260068105,
                    -65.35303263337234,
                    26.3124352495832,
                ];
                [horner(&R, x), horner(&G, x), horner(&B, x)]
            }
        };
        c.map(|v| v.clamp(0.0, 1.0) as f32)
    }

    /// The colour at `t` (clamped to [0, 1]) as 8-bit RGB.
    pub fn rgb8(&self, t: f32) -> [u8; 3] {
        self.rgb_f32(t).map(|v| (v * 255.0).round() as u8)
    }
}

/// Polynomial with coefficients from degree 0 up, at x.
fn horner(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &k| acc * x + k)
}

impl std::fmt::Display for Colormap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Colormap {
    type Err = Error;

    /// Parses a [`Colormap::name`]; the error lists the valid names.
    fn from_str(s: &str) -> Result<Self> {
        Colormap::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Colormap::ALL.iter().map(|c| c.name()).collect();
                Error::spec(
                    s,
                    "colormap",
                    format!("unknown colormap, expected one of {}", names.join(", ")),
                )
            })
    }
}

fn is_valid(d: f32) -> bool {
    d.is_finite() && d > 0.0
}

/// Position of `d` on the fixed scale [min, max], in [0, 1]. A degenerate or non-finite scale
/// puts everything in the middle rather than failing: a picture is never worth an error.
fn scale(d: f32, min: f32, max: f32) -> f32 {
    if !(min.is_finite() && max.is_finite() && max > min) {
        return 0.5;
    }
    ((d - min) / (max - min)).clamp(0.0, 1.0)
}

/// Interleaved RGB8 of `depth` on the fixed scale `min`..`max` metres (`min` maps to the start of
/// `cmap`, values outside are clamped); invalid pixels (0, negative, non-finite) are black.
pub fn colorize(depth: &DepthMap, min: f32, max: f32, cmap: Colormap) -> Vec<u8> {
    let mut out = vec![0u8; 3 * depth.data().len()];
    for (px, &d) in out.chunks_exact_mut(3).zip(depth.data()) {
        if is_valid(d) {
            px.copy_from_slice(&cmap.rgb8(scale(d, min, max)));
        }
    }
    out
}

/// A robust common scale for `maps`: the 1st and 99th percentiles of all their valid pixels, so a
/// few outliers do not wash out the picture. Always `lo < hi`; `(0, 1)` when no pixel is valid.
pub fn depth_range(maps: &[&DepthMap]) -> (f32, f32) {
    let mut v: Vec<f32> = maps
        .iter()
        .flat_map(|m| m.data().iter().copied())
        .filter(|&d| is_valid(d))
        .collect();
    if v.is_empty() {
        return (0.0, 1.0);
    }
    let n = v.len();
    let (i_lo, i_hi) = (
        (0.01 * (n - 1) as f64).floor() as usize,
        (0.99 * (n - 1) as f64).ceil() as usize,
    );
    let lo = *v.select_nth_unstable_by(i_lo, f32::total_cmp).1;
    let hi = *v.select_nth_unstable_by(i_hi, f32::total_cmp).1;
    if hi > lo {
        (lo, hi)
    } else {
        // One depth everywhere: widen by 1% (at least 1 mm) so the scale is usable.
        (lo, lo + (0.01 * lo).max(1e-3))
    }
}

/// Interleaved RGB8 of |pred - gt| on the scale 0..`max_err` metres in [`ERROR_COLORMAP`];
/// pixels without valid ground truth are black, and a non-finite prediction shows as the largest
/// error.
///
/// # Errors
/// [`Error::Invalid`] when the sizes differ or `max_err` is not positive and finite.
pub fn error_map(pred: &DepthMap, gt: &DepthMap, max_err: f32) -> Result<Vec<u8>> {
    pred.check_size(gt.width(), gt.height(), "error map: prediction")?;
    if !(max_err.is_finite() && max_err > 0.0) {
        return Err(Error::Invalid(format!(
            "error map: max_err must be positive and finite, got {max_err}"
        )));
    }
    let mut out = vec![0u8; 3 * gt.data().len()];
    for ((px, &p), &t) in out.chunks_exact_mut(3).zip(pred.data()).zip(gt.data()) {
        if is_valid(t) {
            let e = if p.is_finite() {
                (p - t).abs() / max_err
            } else {
                1.0
            };
            px.copy_from_slice(&ERROR_COLORMAP.rgb8(e));
        }
    }
    Ok(out)
}

/// Brightness of the camera image under [`overlay_points`] dots, so the dots stand out.
const OVERLAY_DIM: f32 = 0.4;

/// Interleaved RGB8: `rgb` dimmed, with every valid pixel of `sparse` drawn as a 3x3 dot coloured
/// on the scale `min`..`max`. Far points are drawn first, so nearer points stay on top.
///
/// # Errors
/// [`Error::Invalid`] when `sparse` and `rgb` differ in size.
pub fn overlay_points(
    rgb: &Rgb,
    sparse: &DepthMap,
    min: f32,
    max: f32,
    cmap: Colormap,
) -> Result<Vec<u8>> {
    sparse.check_size(rgb.width(), rgb.height(), "overlay: sparse depth")?;
    let (w, h) = (rgb.width(), rgb.height());
    let mut out: Vec<u8> = rgb
        .to_rgb8()
        .iter()
        .map(|&v| (v as f32 * OVERLAY_DIM).round() as u8)
        .collect();
    let mut points: Vec<(usize, f32)> = sparse
        .data()
        .iter()
        .copied()
        .enumerate()
        .filter(|&(_, d)| is_valid(d))
        .collect();
    points.sort_by(|a, b| b.1.total_cmp(&a.1));
    for (i, d) in points {
        let (x, y) = (i % w, i / w);
        let c = cmap.rgb8(scale(d, min, max));
        for yy in y.saturating_sub(1)..(y + 2).min(h) {
            for xx in x.saturating_sub(1)..(x + 2).min(w) {
                out[3 * (yy * w + xx)..3 * (yy * w + xx) + 3].copy_from_slice(&c);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn luminance(c: [f32; 3]) -> f32 {
        0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
    }

    #[test]
    fn colormap_endpoints_and_viridis_luminance_increases() {
        // Published endpoints: viridis #440154 -> #fde725, turbo LUT (0.48, 0.02, 0.01) at 1.
        let near = |a: [u8; 3], b: [u8; 3], tol: i32| {
            a.iter()
                .zip(b)
                .all(|(&x, y)| (x as i32 - y as i32).abs() <= tol)
        };
        assert!(
            near(Colormap::Viridis.rgb8(0.0), [0x44, 0x01, 0x54], 8),
            "{:?}",
            Colormap::Viridis.rgb8(0.0)
        );
        assert!(
            near(Colormap::Viridis.rgb8(1.0), [0xfd, 0xe7, 0x25], 8),
            "{:?}",
            Colormap::Viridis.rgb8(1.0)
        );
        // The turbo polynomial is a fit: dark at 0 (its constant terms), dark red at 1.
        assert_eq!(Colormap::Turbo.rgb8(0.0), [35, 23, 27]);
        let [r, g, b] = Colormap::Turbo.rgb8(1.0);
        assert!(
            near([r, g, b], [122, 4, 3], 25) && r > 100 && g < 20 && b < 20,
            "{:?}",
            [r, g, b]
        );
        let lum: Vec<f32> = (0..=255)
            .map(|i| luminance(Colormap::Viridis.rgb_f32(i as f32 / 255.0)))
            .collect();
        assert!(
            lum.windows(2).all(|p| p[1] > p[0]),
            "viridis luminance not increasing"
        );
        // Clamped outside [0, 1].
        assert_eq!(Colormap::Turbo.rgb8(-3.0), Colormap::Turbo.rgb8(0.0));
        assert_eq!(Colormap::Turbo.rgb8(7.0), Colormap::Turbo.rgb8(1.0));
        assert_eq!("viridis".parse::<Colormap>().unwrap(), Colormap::Viridis);
        assert!(
            "jet"
                .parse::<Colormap>()
                .unwrap_err()
                .to_string()
                .contains("turbo, viridis")
        );
    }

    #[test]
    fn colorize_blacks_out_invalid_pixels_on_a_fixed_scale() {
        let d = DepthMap::new(4, 1, vec![0.0, 1.0, f32::NAN, 3.0]).unwrap();
        let c = colorize(&d, 1.0, 3.0, Colormap::Viridis);
        assert_eq!(&c[0..3], &[0, 0, 0]);
        assert_eq!(&c[6..9], &[0, 0, 0]);
        assert_eq!(&c[3..6], &Colormap::Viridis.rgb8(0.0));
        assert_eq!(&c[9..12], &Colormap::Viridis.rgb8(1.0));
        // A degenerate scale does not panic.
        assert_eq!(colorize(&d, 2.0, 2.0, Colormap::Turbo).len(), 12);
    }

    #[test]
    fn depth_range_is_robust_and_never_empty() {
        let mut v: Vec<f32> = (1..=1000).map(|i| i as f32).collect();
        v[0] = 1e6; // one outlier
        let a = DepthMap::new(1000, 1, v).unwrap();
        let b = DepthMap::zeros(3, 3);
        let (lo, hi) = depth_range(&[&a, &b]);
        assert!(
            (10.0..=12.0).contains(&lo) && (989.0..=992.0).contains(&hi),
            "{lo} {hi}"
        );
        assert_eq!(depth_range(&[&b]), (0.0, 1.0));
        let c = DepthMap::new(2, 1, vec![5.0, 5.0]).unwrap();
        let (lo, hi) = depth_range(&[&c]);
        assert!(lo == 5.0 && hi > lo);
    }

    #[test]
    fn error_map_zero_error_is_the_zero_colour_and_invalid_gt_black() {
        let gt = DepthMap::new(3, 1, vec![2.0, 0.0, 4.0]).unwrap();
        let pred = DepthMap::new(3, 1, vec![2.0, 9.0, 9.0]).unwrap();
        let e = error_map(&pred, &gt, 1.0).unwrap();
        assert_eq!(&e[0..3], &ERROR_COLORMAP.rgb8(0.0));
        assert_eq!(&e[3..6], &[0, 0, 0]);
        assert_eq!(&e[6..9], &ERROR_COLORMAP.rgb8(1.0));
        assert!(
            error_map(&pred, &DepthMap::zeros(1, 3), 1.0)
                .unwrap_err()
                .to_string()
                .contains("1x3")
        );
        assert!(error_map(&pred, &gt, 0.0).is_err());
    }

    #[test]
    fn overlay_draws_dots_over_a_dimmed_image() {
        let rgb = Rgb::new(5, 5, vec![1.0; 75]).unwrap();
        let mut s = DepthMap::zeros(5, 5);
        s.set(2, 2, 10.0);
        let o = overlay_points(&rgb, &s, 0.0, 10.0, Colormap::Turbo).unwrap();
        let px = |x: usize, y: usize| {
            [
                o[3 * (y * 5 + x)],
                o[3 * (y * 5 + x) + 1],
                o[3 * (y * 5 + x) + 2],
            ]
        };
        assert_eq!(px(0, 0), [102, 102, 102]);
        for (x, y) in [(1, 1), (2, 2), (3, 3), (3, 1)] {
            assert_eq!(px(x, y), Colormap::Turbo.rgb8(1.0));
        }
        assert_eq!(px(4, 2), [102, 102, 102]);
        assert!(overlay_points(&rgb, &DepthMap::zeros(4, 5), 0.0, 1.0, Colormap::Turbo).is_err());
    }
}
