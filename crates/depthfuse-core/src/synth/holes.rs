//! Holes in the ground truth like a structured-light depth camera's (Kinect, Asus Xtion), whose
//! maps the real room datasets are: no depth where the projector's pattern cannot reach (the
//! shadow beside every near edge), at grazing angles and depth edges, and on dark surfaces that
//! swallow the infrared. The synthetic rooms' ground truth is otherwise complete, so a network
//! trained on it never sees uniform points that avoid edges and dark things, nor a loss with
//! gaps there (`synth:indoor,holes=P`).
//!
//! The LIDAR's sparse depth is left as it is: on a robot the planar LIDAR is its own sensor.

use crate::image::{DepthMap, Rgb};
use crate::rng::Rng;

/// The baseline between the infrared projector and camera, metres (Kinect v1 and Xtion: 7.5 cm).
pub const PROJECTOR_BASELINE: f32 = 0.075;
/// Surfaces seen at a steeper angle than this from the view ray return nothing, degrees.
pub const GRAZING_DEG: f32 = 80.0;

/// What one frame's holes are made of (drawn per frame by [`HoleModel::draw`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoleModel {
    /// The projector sits to the camera's right (+x) when true, to its left otherwise.
    pub projector_right: bool,
    /// Pixels darker than this (mean of R, G, B in [0, 1]) lose their depth.
    pub dark_below: f32,
}

impl HoleModel {
    /// A frame's model: the projector on either side at even odds, the dark threshold in
    /// U(0.02, 0.08).
    pub fn draw(rng: &mut Rng) -> HoleModel {
        HoleModel {
            projector_right: rng.chance(0.5),
            dark_below: rng.range(0.02, 0.08) as f32,
        }
    }
}

/// Cuts `model`'s holes into `depth` (0 = no depth), whose image is `rgb` and focal length `fx`
/// pixels; returns how many valid pixels it removed.
///
/// - **Projector shadow**: a pixel is lost when a nearer surface stands between it and the
///   projector. With disparity d(x) = fx b / z(x), pixel x of a row lies in the projector's
///   column c(x) = x - d(x) (projector on the right) or x + d(x) (on the left); it is hidden
///   when a pixel x' on the projector's side reaches past it, c(x') < c(x) (right) or
///   c(x') > c(x) (left): the band beside a near edge, about fx b (1/z_near - 1/z_far) pixels
///   wide, on the side away from the projector.
/// - **Grazing angles and edges**: a pixel whose depth changes across a neighbour by more than
///   tan(80 deg) z / fx, a surface turned more than 80 degrees from the ray (or a depth jump).
/// - **Dark surfaces**: pixels darker than `dark_below`.
///
/// `depth` and `rgb` must have the same size.
pub fn cut_holes(depth: &mut DepthMap, rgb: &Rgb, fx: f32, model: &HoleModel) -> usize {
    let (w, h) = (depth.width(), depth.height());
    debug_assert_eq!((rgb.width(), rgb.height()), (w, h));
    let before = depth.count_valid();
    let mut lost = vec![false; w * h];
    let grazing = GRAZING_DEG.to_radians().tan() / fx;
    for y in 0..h {
        let row = &depth.data()[y * w..(y + 1) * w];
        // Projector shadow: scan from the projector's side, carrying the farthest projector
        // column reached so far, on an axis that grows away from the projector.
        let mut reach = f32::NEG_INFINITY;
        for i in 0..w {
            let x = if model.projector_right { w - 1 - i } else { i };
            let z = row[x];
            if !(z > 0.0) {
                continue;
            }
            let d = fx * PROJECTOR_BASELINE / z;
            let column = if model.projector_right {
                d - x as f32
            } else {
                x as f32 + d
            };
            if column < reach {
                lost[y * w + x] = true;
            } else {
                reach = reach.max(column);
            }
        }
        for x in 0..w {
            let z = row[x];
            if !(z > 0.0) {
                continue;
            }
            let steep = |n: f32| n > 0.0 && (n - z).abs() > grazing * z.min(n);
            let right = if x + 1 < w { row[x + 1] } else { 0.0 };
            let down = if y + 1 < h { depth.get(x, y + 1) } else { 0.0 };
            let left = if x > 0 { row[x - 1] } else { 0.0 };
            let up = if y > 0 { depth.get(x, y - 1) } else { 0.0 };
            let luma = (rgb.get(0, x, y) + rgb.get(1, x, y) + rgb.get(2, x, y)) / 3.0;
            if steep(right) || steep(down) || steep(left) || steep(up) || luma < model.dark_below {
                lost[y * w + x] = true;
            }
        }
    }
    for (d, &l) in depth.data_mut().iter_mut().zip(&lost) {
        if l {
            *d = 0.0;
        }
    }
    before - depth.count_valid()
}

#[cfg(test)]
mod tests {
    use super::*;

    const FX: f32 = 100.0;
    const BRIGHT: HoleModel = HoleModel {
        projector_right: true,
        dark_below: 0.0,
    };

    fn grey(w: usize, h: usize, v: f32) -> Rgb {
        let mut rgb = Rgb::zeros(w, h);
        rgb.data_mut().fill(v);
        rgb
    }

    /// A wall at `far` with a box at `near` over columns `box_cols`.
    fn step(w: usize, near: f32, far: f32, box_cols: std::ops::Range<usize>) -> DepthMap {
        let mut depth = DepthMap::new(w, 3, vec![far; w * 3]).unwrap();
        for y in 0..3 {
            for x in box_cols.clone() {
                depth.set(x, y, near);
            }
        }
        depth
    }

    fn lost_columns(before: &DepthMap, after: &DepthMap) -> Vec<usize> {
        (0..before.width())
            .filter(|&x| before.get(x, 1) > 0.0 && after.get(x, 1) == 0.0)
            .collect()
    }

    #[test]
    fn a_flat_wall_keeps_all_its_depth() {
        let mut depth = DepthMap::new(40, 10, vec![3.0; 400]).unwrap();
        assert_eq!(cut_holes(&mut depth, &grey(40, 10, 0.5), FX, &BRIGHT), 0);
        assert_eq!(depth.count_valid(), 400);
    }

    #[test]
    fn the_projector_shadow_falls_beside_the_near_edge_on_the_far_side() {
        // Box at 1 m over columns 20..30 before a wall at 3 m: d = 7.5 px on the box, 2.5 on the
        // wall. Projector on the right: the box's left pixel reaches column 20 - 7.5 = 12.5, so
        // the wall pixels left of it whose column x - 2.5 exceeds that, 16..19, are in shadow
        // (fx b (1/1 - 1/3) = 5 px less the box pixel's half); the pixels on both sides of each
        // depth jump go too (19, 20, 29, 30).
        let before = step(60, 1.0, 3.0, 20..30);
        let rgb = grey(60, 3, 0.5);
        let mut right = before.clone();
        cut_holes(&mut right, &rgb, FX, &BRIGHT);
        assert_eq!(
            lost_columns(&before, &right),
            vec![16, 17, 18, 19, 20, 29, 30]
        );
        let mut left = before.clone();
        let model = HoleModel {
            projector_right: false,
            ..BRIGHT
        };
        cut_holes(&mut left, &rgb, FX, &model);
        // On the left, the mirror image: the wall at the box's right, 30..33 (column x + 2.5
        // below the box's right pixel's 29 + 7.5 = 36.5).
        assert_eq!(
            lost_columns(&before, &left),
            vec![19, 20, 29, 30, 31, 32, 33]
        );
    }

    #[test]
    fn a_gentle_slope_stays_and_a_grazing_one_goes() {
        // A floor receding 1% per pixel at 2 m (tan = 0.02 * 100 / 2 = 1: 45 degrees) stays; one
        // receding 20% per pixel (tan = 10: 84 degrees) goes.
        for (rate, kept) in [(0.01f32, true), (0.2, false)] {
            let data: Vec<f32> = (0..3)
                .flat_map(|_| (0..20).map(move |x| 2.0 * (1.0 + rate).powi(x)))
                .collect();
            let mut depth = DepthMap::new(20, 3, data).unwrap();
            let removed = cut_holes(&mut depth, &grey(20, 3, 0.5), FX, &BRIGHT);
            assert_eq!(removed == 0, kept, "rate {rate}: removed {removed}");
        }
    }

    #[test]
    fn dark_pixels_lose_their_depth_and_nothing_else_changes() {
        let mut rgb = grey(8, 4, 0.5);
        for c in 0..3 {
            rgb.set(c, 2, 1, 0.03);
        }
        rgb.set(0, 5, 3, 0.0); // dark in one channel only: mean 0.33, kept
        let mut depth = DepthMap::new(8, 4, vec![2.0; 32]).unwrap();
        let model = HoleModel {
            dark_below: 0.05,
            ..BRIGHT
        };
        assert_eq!(cut_holes(&mut depth, &rgb, FX, &model), 1);
        assert_eq!(depth.get(2, 1), 0.0);
        assert_eq!(depth.count_valid(), 31);
    }

    #[test]
    fn invalid_pixels_stay_invalid_and_cast_no_shadow() {
        let mut depth = DepthMap::new(10, 1, vec![2.0; 10]).unwrap();
        depth.set(4, 0, 0.0);
        let removed = cut_holes(&mut depth, &grey(10, 1, 0.5), FX, &BRIGHT);
        assert_eq!(removed, 0);
        assert_eq!(depth.count_valid(), 9);
    }

    #[test]
    fn the_model_is_drawn_in_its_ranges_and_both_sides_occur() {
        let mut rng = Rng::new(3);
        let models: Vec<HoleModel> = (0..200).map(|_| HoleModel::draw(&mut rng)).collect();
        assert!(models.iter().all(|m| (0.02..0.08).contains(&m.dark_below)));
        let right = models.iter().filter(|m| m.projector_right).count();
        assert!((60..140).contains(&right), "{right} of 200 on the right");
    }
}
