//! The zone grid and its 3D-DDA walk (Amanatides & Woo 1987).
//!
//! The grid is axis-aligned in world space: cell `(i, j, k)` spans
//! `origin + (i, j, k) * cell .. origin + (i + 1, j + 1, k + 1) * cell`, and its linear index is
//! `i + nx * (j + ny * k)` (x fastest).

use crate::geom::Ray;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// A regular axis-aligned grid of box-shaped cells.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ZoneGrid {
    /// World position of the grid's minimum corner (m).
    pub origin: [f64; 3],
    /// Cell size along x, y, z (m).
    pub cell: [f64; 3],
    /// Number of cells along x, y, z.
    pub dims: [u32; 3],
}

/// One piece of a ray inside one grid cell: the ray parameter runs from `t0` to `t1` in `cell`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridSegment {
    /// Linear cell index (x fastest).
    pub cell: u32,
    /// Ray parameter where the ray enters the cell.
    pub t0: f64,
    /// Ray parameter where the ray leaves the cell (or stops).
    pub t1: f64,
}

impl ZoneGrid {
    /// Total number of cells.
    pub fn cell_count(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    /// Volume of one cell (m^3).
    pub fn cell_volume(&self) -> f64 {
        self.cell[0] * self.cell[1] * self.cell[2]
    }

    /// Minimum corner.
    pub fn min(&self) -> DVec3 {
        DVec3::from(self.origin)
    }

    /// Maximum corner.
    pub fn max(&self) -> DVec3 {
        self.min() + DVec3::from(self.cell) * DVec3::new(self.dims[0] as f64, self.dims[1] as f64, self.dims[2] as f64)
    }

    /// Linear index of cell `(i, j, k)`.
    pub fn linear(&self, i: u32, j: u32, k: u32) -> u32 {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// `(i, j, k)` of a linear cell index.
    pub fn coords(&self, cell: u32) -> [u32; 3] {
        let nx = self.dims[0];
        let ny = self.dims[1];
        [cell % nx, (cell / nx) % ny, cell / (nx * ny)]
    }

    /// Minimum corner of a cell.
    pub fn cell_min(&self, cell: u32) -> DVec3 {
        let c = self.coords(cell);
        self.min() + DVec3::from(self.cell) * DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64)
    }

    /// Centre of a cell.
    pub fn cell_center(&self, cell: u32) -> DVec3 {
        self.cell_min(cell) + 0.5 * DVec3::from(self.cell)
    }

    /// The cell holding point `p`, if inside the grid.
    pub fn cell_of(&self, p: DVec3) -> Option<u32> {
        let q = (p - self.min()) / DVec3::from(self.cell);
        let mut c = [0u32; 3];
        for a in 0..3 {
            let f = q[a].floor();
            if !(f >= 0.0 && f < self.dims[a] as f64) {
                return None;
            }
            c[a] = f as u32;
        }
        Some(self.linear(c[0], c[1], c[2]))
    }

    /// Walks `ray` through the grid over `t in [t_min, t_max]`, calling `visit` for every cell
    /// crossed, in order, with a segment of positive length. Stops early when `visit` returns false.
    ///
    /// The walk is the 3D-DDA: one step per cell boundary crossed, no `exp`, no allocation.
    pub fn walk(&self, ray: &Ray, t_min: f64, t_max: f64, mut visit: impl FnMut(GridSegment) -> bool) {
        let lo = self.min();
        let hi = self.max();
        // Clip the ray against the grid's box (slab test).
        let Some((mut t0, t1)) = crate::geom::ray_box(ray, lo, hi, t_min, t_max) else { return };
        if t1 <= t0 {
            return;
        }
        let cell = DVec3::from(self.cell);
        let p = ray.at(t0);
        let mut idx = [0i64; 3];
        let mut step = [0i64; 3];
        let mut t_next = [f64::INFINITY; 3];
        let mut t_delta = [f64::INFINITY; 3];
        for a in 0..3 {
            let n = self.dims[a] as i64;
            // Truncation is the floor for every value the clamp keeps (negatives clamp to 0 either
            // way), without a call to `floor` on targets without SSE4.1.
            let f = ((p[a] - lo[a]) / cell[a]) as i64;
            idx[a] = f.clamp(0, n - 1);
            let d = ray.dir[a];
            if d > 0.0 {
                step[a] = 1;
                let boundary = lo[a] + (idx[a] + 1) as f64 * cell[a];
                t_next[a] = t0 + (boundary - p[a]) / d;
                t_delta[a] = cell[a] / d;
            } else if d < 0.0 {
                step[a] = -1;
                let boundary = lo[a] + idx[a] as f64 * cell[a];
                t_next[a] = t0 + (boundary - p[a]) / d;
                t_delta[a] = -cell[a] / d;
            }
        }
        loop {
            // Axis of the nearest boundary.
            let a = if t_next[0] <= t_next[1] && t_next[0] <= t_next[2] {
                0
            } else if t_next[1] <= t_next[2] {
                1
            } else {
                2
            };
            let t_exit = t_next[a].min(t1);
            if t_exit > t0 {
                let c = self.linear(idx[0] as u32, idx[1] as u32, idx[2] as u32);
                if !visit(GridSegment { cell: c, t0, t1: t_exit }) {
                    return;
                }
                t0 = t_exit;
            }
            if t_next[a] >= t1 {
                return;
            }
            idx[a] += step[a];
            if idx[a] < 0 || idx[a] >= self.dims[a] as i64 {
                return;
            }
            t_next[a] += t_delta[a];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> ZoneGrid {
        ZoneGrid { origin: [0.0; 3], cell: [0.25; 3], dims: [4, 4, 4] }
    }

    #[test]
    fn walk_axis_aligned_visits_every_cell_once_and_covers_length() {
        let g = grid();
        let r = Ray::new(DVec3::new(-1.0, 0.3, 0.6), DVec3::X);
        let mut segs = vec![];
        g.walk(&r, 0.0, f64::INFINITY, |s| {
            segs.push(s);
            true
        });
        assert_eq!(segs.len(), 4);
        let total: f64 = segs.iter().map(|s| s.t1 - s.t0).sum();
        assert!((total - 1.0).abs() < 1e-12);
        assert_eq!(g.coords(segs[0].cell), [0, 1, 2]);
        assert_eq!(g.coords(segs[3].cell), [3, 1, 2]);
    }

    #[test]
    fn walk_diagonal_length_matches_chord() {
        let g = grid();
        let d = DVec3::new(1.0, 0.7, -0.4).normalize();
        let o = DVec3::new(0.01, 0.02, 0.99);
        let r = Ray::new(o, d);
        let mut total = 0.0;
        let mut last_t = 0.0;
        let mut n = 0;
        g.walk(&r, 0.0, f64::INFINITY, |s| {
            assert!(s.t0 >= last_t - 1e-12);
            // The midpoint of every segment lies in the reported cell.
            assert_eq!(g.cell_of(r.at(0.5 * (s.t0 + s.t1))), Some(s.cell));
            last_t = s.t1;
            total += s.t1 - s.t0;
            n += 1;
            true
        });
        let (a, b) = crate::geom::ray_box(&r, g.min(), g.max(), 0.0, f64::INFINITY).unwrap();
        assert!((total - (b - a)).abs() < 1e-12, "{total} vs {}", b - a);
        assert!(n >= 4);
    }

    #[test]
    fn walk_respects_t_max_and_misses() {
        let g = grid();
        let r = Ray::new(DVec3::new(0.1, 0.1, 0.1), DVec3::Y);
        let mut total = 0.0;
        g.walk(&r, 0.0, 0.3, |s| {
            total += s.t1 - s.t0;
            true
        });
        assert!((total - 0.3).abs() < 1e-12);
        let miss = Ray::new(DVec3::new(2.0, 2.0, 2.0), DVec3::X);
        g.walk(&miss, 0.0, f64::INFINITY, |_| panic!("no cell expected"));
    }
}
