//! Colour bars: the key from colour to metres of a picture made by [`super::colorize`],
//! [`super::overlay_points`] or [`super::error_map`], as a small inline SVG.

use super::Colormap;
use super::axes::{linear_ticks, tick_label};
use super::svg::{escape, rgb};
use std::fmt::Write as _;

/// Width of a [`ColourScale::to_svg`] bar in pixels (bar, ticks, labels and title).
pub const COLORBAR_WIDTH: usize = 60;
/// Colour bands drawn in a bar: enough that the steps are invisible at picture sizes.
const BANDS: usize = 64;
/// Pixels above and below the bar, so the end labels are not cut.
const INSET: f64 = 7.0;
/// The closest (pixels) an interior tick label comes to an end label.
const MIN_LABEL_GAP: f64 = 16.0;
/// The fewest interior ticks asked of [`linear_ticks`]; the two ends are always labelled too.
const INTERIOR_TICKS: usize = 3;

/// The scale that coloured a picture: `cmap` over `min`..`max` metres, values outside clamped.
#[derive(Clone, Debug, PartialEq)]
pub struct ColourScale {
    /// The colour map.
    pub cmap: Colormap,
    /// The value (metres) at the start of the map.
    pub min: f32,
    /// The value (metres) at the end of the map.
    pub max: f32,
    /// What is measured, with its unit, e.g. "depth (m)".
    pub title: String,
}

impl ColourScale {
    /// The scale of depth pictures: `cmap` over `min`..`max` m, titled "depth (m)".
    pub fn depth(cmap: Colormap, min: f32, max: f32) -> ColourScale {
        ColourScale {
            cmap,
            min,
            max,
            title: "depth (m)".into(),
        }
    }

    /// The scale of [`super::error_map`] with `max_err`: [`super::ERROR_COLORMAP`] over
    /// 0..`max_err` m, titled "|error| (m)".
    pub fn error(max_err: f32) -> ColourScale {
        ColourScale {
            cmap: super::ERROR_COLORMAP,
            min: 0.0,
            max: max_err,
            title: "|error| (m)".into(),
        }
    }

    /// A vertical bar [`COLORBAR_WIDTH`] x `height` pixels, `max` at the top, as an `<svg>`
    /// element (class `colorbar`, tick labels class `tick`) to place beside the picture.
    pub fn to_svg(&self, height: usize) -> String {
        let h = height.max(40) as f64;
        let mut o = format!(
            "<svg class=\"colorbar\" xmlns=\"http://www.w3.org/2000/svg\" width=\"{COLORBAR_WIDTH}\" height=\"{h}\" \
             viewBox=\"0 0 {COLORBAR_WIDTH} {h}\" font-family=\"DejaVu Sans,Helvetica,Arial,sans-serif\" font-size=\"11\">"
        );
        self.bands(&mut o, h);
        self.ticks(&mut o, h);
        let _ = write!(
            o,
            "<text class=\"title\" transform=\"translate({} {}) rotate(90)\" text-anchor=\"middle\">{}</text></svg>",
            COLORBAR_WIDTH - 14,
            h / 2.0,
            escape(&self.title)
        );
        o
    }

    /// Whether the scale is usable; [`super::colorize`] paints everything mid-map otherwise.
    fn is_proper(&self) -> bool {
        self.min.is_finite() && self.max.is_finite() && self.max > self.min
    }

    /// The colour bands, top (t = 1) to bottom, with a thin frame.
    fn bands(&self, o: &mut String, h: f64) {
        let band = (h - 2.0 * INSET) / BANDS as f64;
        for i in 0..BANDS {
            let t = if self.is_proper() {
                1.0 - (i as f32 + 0.5) / BANDS as f32
            } else {
                0.5
            };
            // A little overlap so no hairline gaps show between bands.
            let _ = write!(
                o,
                "<rect x=\"1\" y=\"{:.2}\" width=\"14\" height=\"{:.2}\" fill=\"{}\"/>",
                INSET + i as f64 * band,
                band + 0.5,
                rgb(self.cmap.rgb8(t))
            );
        }
        let _ = write!(
            o,
            "<rect x=\"1\" y=\"{INSET}\" width=\"14\" height=\"{:.2}\" fill=\"none\" stroke=\"#555\" stroke-width=\"0.8\"/>",
            h - 2.0 * INSET
        );
    }

    /// Tick marks and labels: both ends, and round values between them not crowding the ends.
    fn ticks(&self, o: &mut String, h: f64) {
        let (lo, hi) = (self.min as f64, self.max as f64);
        let mut values = vec![lo, hi];
        if self.is_proper() {
            // Keep interior labels clear of the end labels: a tenth of the bar, and at least
            // MIN_LABEL_GAP pixels on short bars.
            let room = (hi - lo) * (MIN_LABEL_GAP / (h - 2.0 * INSET)).max(0.1);
            values.extend(
                linear_ticks(lo, hi, INTERIOR_TICKS)
                    .into_iter()
                    .filter(|v| v - lo > room && hi - v > room),
            );
        } else {
            values.truncate(1);
        }
        for v in values {
            let t = if self.is_proper() {
                (v - lo) / (hi - lo)
            } else {
                0.5
            };
            let y = INSET + (1.0 - t) * (h - 2.0 * INSET);
            let _ = write!(
                o,
                "<line x1=\"15\" x2=\"19\" y1=\"{y:.2}\" y2=\"{y:.2}\" stroke=\"#333\"/>\
                 <text class=\"tick\" x=\"21\" y=\"{y:.2}\" dominant-baseline=\"middle\">{}</text>",
                tick_label(v)
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tick_texts(svg: &str) -> Vec<String> {
        svg.split("<text class=\"tick\"")
            .skip(1)
            .map(|s| {
                s.split('>')
                    .nth(1)
                    .unwrap()
                    .split('<')
                    .next()
                    .unwrap()
                    .to_string()
            })
            .collect()
    }

    #[test]
    fn a_depth_bar_labels_its_ends_and_round_values_between() {
        let svg = ColourScale::depth(Colormap::Turbo, 1.23, 4.8).to_svg(240);
        assert!(svg.starts_with("<svg class=\"colorbar\"") && svg.ends_with("</svg>"));
        assert!(svg.contains("height=\"240\"") && svg.contains(">depth (m)</text>"));
        let ticks = tick_texts(&svg);
        assert_eq!(ticks, ["1.23", "4.8", "2", "3", "4"]);
        // The top band is the map's end, the bottom its start.
        let top = rgb(Colormap::Turbo.rgb8(1.0 - 0.5 / BANDS as f32));
        let first_fill = svg
            .split("fill=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        assert_eq!(first_fill, top);
        assert_eq!(svg.matches("<rect").count(), BANDS + 1);
    }

    #[test]
    fn error_bars_start_at_zero_and_bad_scales_do_not_panic() {
        let svg = ColourScale::error(0.6).to_svg(100);
        assert!(svg.contains(">|error| (m)</text>"));
        assert_eq!(tick_texts(&svg)[0], "0");
        let flat = ColourScale::depth(Colormap::Viridis, 2.0, 2.0).to_svg(10);
        assert_eq!(tick_texts(&flat), ["2"]);
        assert!(flat.contains("height=\"40\""));
        let t = ColourScale::depth(Colormap::Viridis, f32::NAN, 1.0).to_svg(50);
        assert_eq!(tick_texts(&t).len(), 1);
    }
}
