//! The grid that lets a sun's shadow ray test only the few objects whose shadow can reach it.

use super::{Light, Scene, V3, dot, mul, normalize, sub};

/// Shadow rays towards the sun are all parallel: projected along the sun direction, an object can
/// only shadow the points whose projection falls inside its projected bounding box. This grid over
/// the projection plane lists per cell the objects that can, so a shadow ray tests a few objects
/// instead of all of them.
#[derive(Debug, Default)]
pub(super) struct ShadowGrid {
    /// Unit direction to the sun and two axes perpendicular to it.
    axes: [V3; 3],
    lo: [f32; 2],
    cell: [f32; 2],
    n: usize,
    cells: Vec<Vec<u32>>,
    unbounded: Vec<u32>,
}

impl ShadowGrid {
    const N: usize = 48;

    pub(super) fn new(scene: &Scene) -> Self {
        let Light::Sun { direction, .. } = scene.light else {
            return ShadowGrid::default();
        };
        let l = normalize(direction);
        // Any vector not parallel to l gives the plane's axes by Gram-Schmidt.
        let seed = if l[1].abs() < 0.9 {
            [0.0, 1.0, 0.0]
        } else {
            [1.0, 0.0, 0.0]
        };
        let e1 = normalize(sub(seed, mul(l, dot(seed, l))));
        let e2 = [
            l[1] * e1[2] - l[2] * e1[1],
            l[2] * e1[0] - l[0] * e1[2],
            l[0] * e1[1] - l[1] * e1[0],
        ];
        let mut rects = Vec::new();
        let mut unbounded = Vec::new();
        for (i, o) in scene.objects.iter().enumerate() {
            let Some(b) = o.bound else {
                unbounded.push(i as u32);
                continue;
            };
            let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
            for c in 0..8 {
                let p = [
                    if c & 1 == 0 { b.lo[0] } else { b.hi[0] },
                    if c & 2 == 0 { b.lo[1] } else { b.hi[1] },
                    if c & 4 == 0 { b.lo[2] } else { b.hi[2] },
                ];
                let q = [dot(p, e1), dot(p, e2)];
                for k in 0..2 {
                    lo[k] = lo[k].min(q[k]);
                    hi[k] = hi[k].max(q[k]);
                }
            }
            rects.push((i as u32, lo, hi));
        }
        let mut glo = [f32::INFINITY; 2];
        let mut ghi = [f32::NEG_INFINITY; 2];
        for (_, lo, hi) in &rects {
            for k in 0..2 {
                glo[k] = glo[k].min(lo[k]);
                ghi[k] = ghi[k].max(hi[k]);
            }
        }
        let n = Self::N;
        let cell = [
            ((ghi[0] - glo[0]) / n as f32).max(1e-3),
            ((ghi[1] - glo[1]) / n as f32).max(1e-3),
        ];
        let mut cells = vec![Vec::new(); n * n];
        for (i, lo, hi) in rects {
            let c0 = |k: usize| (((lo[k] - glo[k]) / cell[k]).floor().max(0.0) as usize).min(n - 1);
            let c1 = |k: usize| (((hi[k] - glo[k]) / cell[k]).floor().max(0.0) as usize).min(n - 1);
            for gy in c0(1)..=c1(1) {
                for gx in c0(0)..=c1(0) {
                    cells[gy * n + gx].push(i);
                }
            }
        }
        ShadowGrid {
            axes: [l, e1, e2],
            lo: glo,
            cell,
            n,
            cells,
            unbounded,
        }
    }

    /// True when the ray from `o` along the sun direction `l` hits something.
    pub(super) fn occluded(&self, scene: &Scene, o: V3, l: V3) -> bool {
        let hits = |i: &u32| {
            let obj = &scene.objects[*i as usize];
            let inv = [1.0 / l[0], 1.0 / l[1], 1.0 / l[2]];
            obj.bound.is_none_or(|b| b.hit(o, inv, f32::INFINITY))
                && obj.prims.iter().any(|p| p.hit(o, l).is_some())
        };
        if self.unbounded.iter().any(hits) {
            return true;
        }
        if self.n == 0 {
            return false;
        }
        let q = [
            dot(o, self.axes[1]) - self.lo[0],
            dot(o, self.axes[2]) - self.lo[1],
        ];
        if q[0] < 0.0 || q[1] < 0.0 {
            return false;
        }
        let (gx, gy) = (
            (q[0] / self.cell[0]) as usize,
            (q[1] / self.cell[1]) as usize,
        );
        if gx >= self.n || gy >= self.n {
            return false;
        }
        self.cells[gy * self.n + gx].iter().any(hits)
    }
}
