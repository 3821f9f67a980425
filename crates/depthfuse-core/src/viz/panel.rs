//! Labelled grids of pictures: one row per example, one column per method, each tile with its
//! label drawn above it.

use super::font;
use crate::error::{Error, Result};
use crate::image::{DepthMap, Rgb, write_png_rgb8};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Height in pixels of the band above each tile that holds its label.
pub const LABEL_BAND: usize = 20;
/// Font size of the labels, in pixels.
const LABEL_SIZE: f64 = 14.0;
/// Largest panel accepted (pixels), far above any figure, to refuse absurd sizes cleanly.
const MAX_PIXELS: usize = 1 << 28;

/// One picture of a [`panel`], interleaved 8-bit RGB.
#[derive(Clone, Debug, PartialEq)]
pub struct Tile {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// 3 * width * height bytes, row-major, interleaved RGB.
    pub rgb8: Vec<u8>,
    /// Text drawn above the tile (cut with "..." when wider than the tile).
    pub label: String,
}

impl Tile {
    /// A tile; fails when `rgb8` is not 3 * width * height bytes.
    pub fn new(
        width: usize,
        height: usize,
        rgb8: Vec<u8>,
        label: impl Into<String>,
    ) -> Result<Tile> {
        let tile = Tile {
            width,
            height,
            rgb8,
            label: label.into(),
        };
        tile.check()?;
        Ok(tile)
    }

    /// A camera image as a tile.
    pub fn from_rgb(rgb: &Rgb, label: impl Into<String>) -> Tile {
        Tile {
            width: rgb.width(),
            height: rgb.height(),
            rgb8: rgb.to_rgb8(),
            label: label.into(),
        }
    }

    /// A depth map coloured on the fixed scale `min`..`max` (see [`super::colorize`]).
    pub fn from_depth(
        depth: &DepthMap,
        min: f32,
        max: f32,
        cmap: super::Colormap,
        label: impl Into<String>,
    ) -> Tile {
        Tile {
            width: depth.width(),
            height: depth.height(),
            rgb8: super::colorize(depth, min, max, cmap),
            label: label.into(),
        }
    }

    /// The tile enlarged by the smallest whole factor that makes it at least `min_width` pixels
    /// wide, by repeating pixels (nearest neighbour): small depth maps stay sharp, and every
    /// source pixel stays a square block. A tile already that wide is returned as it is.
    pub fn upscaled_to(&self, min_width: usize) -> Tile {
        let k = min_width.div_ceil(self.width.max(1)).max(1);
        if k == 1 {
            return self.clone();
        }
        let mut rgb8 = Vec::with_capacity(self.rgb8.len() * k * k);
        for row in self.rgb8.chunks_exact(3 * self.width.max(1)) {
            let wide: Vec<u8> = row
                .chunks_exact(3)
                .flat_map(|px| std::iter::repeat_n(px, k).flatten().copied())
                .collect();
            for _ in 0..k {
                rgb8.extend_from_slice(&wide);
            }
        }
        Tile {
            width: self.width * k,
            height: self.height * k,
            rgb8,
            label: self.label.clone(),
        }
    }

    fn check(&self) -> Result<()> {
        if self.rgb8.len() != 3 * self.width * self.height {
            return Err(Error::Invalid(format!(
                "tile `{}` is {}x{} and needs {} bytes, got {}",
                self.label,
                self.width,
                self.height,
                3 * self.width * self.height,
                self.rgb8.len()
            )));
        }
        Ok(())
    }
}

/// Composes `rows` of tiles into one white picture and returns `(width, height, rgb8)`.
///
/// Column `j` is as wide as the widest tile in column `j`, row `i` as high as its highest tile plus
/// [`LABEL_BAND`]; `gap` pixels separate tiles and surround the whole grid, so
/// `width = sum(column widths) + gap * (columns + 1)` and
/// `height = sum(row heights + LABEL_BAND) + gap * (rows + 1)`. Rows may have different lengths.
/// Tiles sit at the top-left of their cell, labels left-aligned above them.
///
/// # Errors
/// [`Error::Invalid`] when there is no tile, a tile's byte count does not match its size, or the
/// panel would be absurdly large.
pub fn panel(rows: &[Vec<Tile>], gap: usize) -> Result<(usize, usize, Vec<u8>)> {
    let ncols = rows.iter().map(Vec::len).max().unwrap_or(0);
    if ncols == 0 {
        return Err(Error::Invalid("panel: no tiles".into()));
    }
    for t in rows.iter().flatten() {
        t.check()?;
    }
    let col_w: Vec<usize> = (0..ncols)
        .map(|j| {
            rows.iter()
                .filter_map(|r| r.get(j))
                .map(|t| t.width)
                .max()
                .unwrap_or(0)
        })
        .collect();
    let row_h: Vec<usize> = rows
        .iter()
        .map(|r| r.iter().map(|t| t.height).max().unwrap_or(0) + LABEL_BAND)
        .collect();
    let width = col_w.iter().sum::<usize>() + gap * (ncols + 1);
    let height = row_h.iter().sum::<usize>() + gap * (rows.len() + 1);
    if width.checked_mul(height).map_or(true, |n| n > MAX_PIXELS) {
        return Err(Error::Invalid(format!(
            "panel: {width}x{height} is too large"
        )));
    }
    let mut buf = vec![255u8; 3 * width * height];
    // Tile origins (label band top-left) in the same order as rows.iter().flatten().
    let mut origins = Vec::new();
    let mut y = gap;
    for (r, &rh) in rows.iter().zip(&row_h) {
        let mut x = gap;
        for (t, &cw) in r.iter().zip(&col_w) {
            origins.push((x, y));
            for ty in 0..t.height {
                let dst = 3 * ((y + LABEL_BAND + ty) * width + x);
                buf[dst..dst + 3 * t.width]
                    .copy_from_slice(&t.rgb8[3 * ty * t.width..3 * (ty + 1) * t.width]);
            }
            x += cw + gap;
        }
        y += rh + gap;
    }
    draw_labels(&mut buf, width, height, rows, &origins)?;
    Ok((width, height, buf))
}

/// Draws each tile's label into its band with the embedded font.
fn draw_labels(
    buf: &mut [u8],
    width: usize,
    height: usize,
    rows: &[Vec<Tile>],
    origins: &[(usize, usize)],
) -> Result<()> {
    if rows.iter().flatten().all(|t| t.label.is_empty()) {
        return Ok(());
    }
    font::ensure()?;
    let fail = |e: String| Error::Invalid(format!("panel: drawing labels failed: {e}"));
    let backend = BitMapBackend::<plotters::backend::RGBPixel>::with_buffer_and_format(
        buf,
        (width as u32, height as u32),
    )
    .map_err(|e| fail(e.to_string()))?;
    let root = backend.into_drawing_area();
    let style = TextStyle::from((font::FAMILY, LABEL_SIZE).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for (t, &(x, y)) in rows.iter().flatten().zip(origins) {
        if t.label.is_empty() {
            continue;
        }
        let text = fit(&root, &t.label, &style, t.width.max(1) as u32);
        root.draw(&Text::new(
            text,
            (x as i32 + 2, (y + LABEL_BAND / 2) as i32),
            style.clone(),
        ))
        .map_err(|e| fail(e.to_string()))?;
    }
    root.present().map_err(|e| fail(e.to_string()))?;
    Ok(())
}

/// `label`, cut and ended with "..." until it fits in `max_w` pixels.
fn fit<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    label: &str,
    style: &TextStyle,
    max_w: u32,
) -> String {
    let fits = |s: &str| {
        root.estimate_text_size(s, style)
            .map_or(true, |(w, _)| w + 4 <= max_w)
    };
    if fits(label) {
        return label.to_string();
    }
    let chars: Vec<char> = label.chars().collect();
    for n in (0..chars.len()).rev() {
        let s: String = chars[..n].iter().collect::<String>() + "...";
        if fits(&s) {
            return s;
        }
    }
    String::new()
}

/// Writes [`panel`]`(rows, gap)` as a PNG, atomically.
///
/// # Errors
/// As [`panel`], and [`Error::Io`] / [`Error::Format`] when writing fails.
pub fn write_panel(path: &Path, rows: &[Vec<Tile>], gap: usize) -> Result<()> {
    let (w, h, rgb8) = panel(rows, gap)?;
    write_png_rgb8(path, w, h, &rgb8)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(w: usize, h: usize, c: u8, label: &str) -> Tile {
        Tile::new(w, h, vec![c; 3 * w * h], label).unwrap()
    }

    #[test]
    fn dimensions_are_tiles_plus_gaps_plus_label_bands() {
        let rows = vec![
            vec![
                solid(30, 10, 0, "rgb"),
                solid(20, 12, 0, "a long label that cannot fit"),
            ],
            vec![solid(25, 8, 0, "")],
        ];
        let (w, h, buf) = panel(&rows, 4).unwrap();
        // Columns 30 and 20 wide, rows 12 and 8 high.
        assert_eq!(w, 30 + 20 + 4 * 3);
        assert_eq!(h, (12 + LABEL_BAND) + (8 + LABEL_BAND) + 4 * 3);
        assert_eq!(buf.len(), 3 * w * h);
        // The first tile's top-left pixel is at (gap, gap + band) and black; the gap is white.
        let px = |x: usize, y: usize| &buf[3 * (y * w + x)..3 * (y * w + x) + 3];
        assert_eq!(px(4, 4 + LABEL_BAND), &[0, 0, 0]);
        assert_eq!(px(0, 0), &[255, 255, 255]);
        // The label "rgb" left dark pixels in the first band.
        let band_dark = (4..4 + LABEL_BAND).any(|y| (4..34).any(|x| px(x, y)[0] < 128));
        assert!(band_dark, "label not drawn");
    }

    #[test]
    fn bad_tiles_and_empty_panels_are_errors() {
        assert!(panel(&[], 2).is_err());
        assert!(panel(&[vec![]], 2).is_err());
        let bad = Tile {
            width: 2,
            height: 2,
            rgb8: vec![0; 5],
            label: "x".into(),
        };
        let err = panel(&[vec![bad]], 0).unwrap_err().to_string();
        assert!(
            err.contains("2x2") && err.contains("12") && err.contains('5'),
            "{err}"
        );
        assert!(Tile::new(1, 1, vec![0; 2], "y").is_err());
    }

    #[test]
    fn upscaling_repeats_pixels_by_a_whole_factor() {
        let t = Tile::new(2, 1, vec![1, 2, 3, 4, 5, 6], "x").unwrap();
        let big = t.upscaled_to(5);
        assert_eq!((big.width, big.height, big.label.as_str()), (6, 3, "x"));
        big.check().unwrap();
        let row = [1, 2, 3, 1, 2, 3, 1, 2, 3, 4, 5, 6, 4, 5, 6, 4, 5, 6];
        assert_eq!(&big.rgb8[..18], &row);
        assert_eq!(&big.rgb8[36..], &row);
        assert_eq!(t.upscaled_to(2), t);
        assert_eq!(solid(400, 3, 9, "").upscaled_to(320).width, 400);
    }

    #[test]
    fn write_panel_round_trips_through_png() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/panel.png");
        write_panel(&p, &[vec![solid(8, 6, 50, "a")]], 1).unwrap();
        let img = ::image::open(&p).unwrap();
        assert_eq!(
            (img.width(), img.height()),
            (8 + 2, 6 + LABEL_BAND as u32 + 2)
        );
    }
}
