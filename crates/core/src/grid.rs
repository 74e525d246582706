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
    /// The cell's indices along x, y, z.
    pub idx: [u32; 3],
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
        if let Some(mut w) = self.walker(ray, t_min, t_max) {
            while let Some(seg) = w.next_segment() {
                if !visit(seg) {
                    return;
                }
            }
        }
    }

    /// The 3D-DDA of [`ZoneGrid::walk`] as a cursor: [`GridWalk::next_segment`] gives the same
    /// segments, and [`GridWalk::leave_box`] crosses an index box of cells in one step. `None`
    /// where the ray misses the grid over `[t_min, t_max]`.
    pub fn walker(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<GridWalk> {
        let lo = self.min();
        let hi = self.max();
        // Clip the ray against the grid's box (slab test).
        let (t0, t1) = crate::geom::ray_box(ray, lo, hi, t_min, t_max)?;
        if t1 <= t0 {
            return None;
        }
        let cell = DVec3::from(self.cell);
        let p = ray.at(t0);
        let mut idx = [0i64; 3];
        let mut step = [0i64; 3];
        let mut t_next = [f64::INFINITY; 3];
        let mut t_delta = [f64::INFINITY; 3];
        let dims = self.dims.map(i64::from);
        for a in 0..3 {
            // Truncation is the floor for every value the clamp keeps (negatives clamp to 0 either
            // way), without a call to `floor` on targets without SSE4.1.
            let f = ((p[a] - lo[a]) / cell[a]) as i64;
            idx[a] = f.clamp(0, dims[a] - 1);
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
        Some(GridWalk { idx, step, t_next, t_delta, dims, t0, t1, pending: NO_AXIS })
    }
}

/// `GridWalk::pending` when no step is owed.
const NO_AXIS: usize = 3;
/// `GridWalk::pending` once the walk has ended.
const ENDED: usize = 4;

/// One ray's 3D-DDA through a [`ZoneGrid`] (from [`ZoneGrid::walker`]).
#[derive(Clone, Debug)]
pub struct GridWalk {
    /// The current cell's indices, the step along each axis (-1, 0, 1), the ray parameter of
    /// the cell's next boundary along each axis and the parameter between boundaries.
    idx: [i64; 3],
    step: [i64; 3],
    t_next: [f64; 3],
    t_delta: [f64; 3],
    dims: [i64; 3],
    /// Where the next segment starts; where the walk ends.
    t0: f64,
    t1: f64,
    /// The axis whose boundary the last segment ended on, stepped over when the next segment is
    /// asked for (so that [`GridWalk::leave_box`] still sees the last segment's cell);
    /// [`NO_AXIS`], or [`ENDED`].
    pending: usize,
}

impl GridWalk {
    /// The next cell crossed, with a segment of positive length; `None` at the end.
    #[inline]
    pub fn next_segment(&mut self) -> Option<GridSegment> {
        loop {
            let a = self.pending;
            if a == ENDED {
                return None;
            }
            if a < 3 {
                if self.t_next[a] >= self.t1 {
                    self.pending = ENDED;
                    return None;
                }
                self.idx[a] += self.step[a];
                if self.idx[a] < 0 || self.idx[a] >= self.dims[a] {
                    self.pending = ENDED;
                    return None;
                }
                self.t_next[a] += self.t_delta[a];
            }
            // Axis of the nearest boundary.
            let t = &self.t_next;
            let a = if t[0] <= t[1] && t[0] <= t[2] {
                0
            } else if t[1] <= t[2] {
                1
            } else {
                2
            };
            self.pending = a;
            let t_exit = t[a].min(self.t1);
            if t_exit > self.t0 {
                let [i, j, k] = self.idx;
                let cell = (i + self.dims[0] * (j + self.dims[1] * k)) as u32;
                let seg = GridSegment { cell, t0: self.t0, t1: t_exit, idx: [i as u32, j as u32, k as u32] };
                self.t0 = t_exit;
                return Some(seg);
            }
        }
    }

    /// Crosses the cells `lo..=hi` (indices along x, y, z; a box holding the last segment's
    /// cell) in one step and returns where the ray leaves them (the walk's end where that comes
    /// first). The next segment starts there, in the first cell past the box: the exit is the
    /// DDA's own boundary `t_next + k t_delta`, so no cell of the box is met again by rounding.
    pub fn leave_box(&mut self, lo: [u32; 3], hi: [u32; 3]) -> f64 {
        let below = [0, 1, 2].map(|a| (self.idx[a] - lo[a] as i64) as u32);
        let above = [0, 1, 2].map(|a| (hi[a] as i64 - self.idx[a]) as u32);
        self.leave_reach(below, above)
    }

    /// [`GridWalk::leave_box`] for the box given by its reach from the last segment's cell:
    /// `below[a]` cells below it and `above[a]` above it along each axis.
    #[allow(clippy::needless_range_loop)] // an axis indexes five arrays
    #[inline]
    pub fn leave_reach(&mut self, below: [u32; 3], above: [u32; 3]) -> f64 {
        debug_assert!(self.pending < 3, "leave_box follows a segment");
        // Written without branches on the ray's data (the exit axis is a coin toss from one span
        // to the next): an axis the ray does not move along has `t_next` and `t_delta` infinite,
        // so it is never the exit and crosses no boundary.
        // Cells left to cross inside the box along each axis, and the first exit.
        let mut left = [0i64; 3];
        let mut t = [f64::INFINITY; 3];
        for a in 0..3 {
            left[a] = if self.step[a] > 0 { above[a] } else { below[a] } as i64;
            t[a] = if self.step[a] != 0 { self.t_next[a] + left[a] as f64 * self.t_delta[a] } else { f64::INFINITY };
        }
        let (mut t_out, mut axis) = (self.t1, NO_AXIS);
        for a in 0..3 {
            let nearer = t[a] < t_out;
            t_out = if nearer { t[a] } else { t_out };
            axis = if nearer { a } else { axis };
        }
        self.t0 = t_out;
        if axis == NO_AXIS {
            self.pending = ENDED;
            return t_out;
        }
        for a in 0..3 {
            // Boundaries crossed before the exit: past the box along the exit axis, inside it
            // along the others (none along an axis the ray does not move along: its `t_next` is
            // infinite, and the quotient's NaN truncates to 0).
            let crossed = (((t_out - self.t_next[a]) / self.t_delta[a]) as i64 + 1).min(left[a]);
            let inside = if self.t_next[a] < t_out { crossed } else { 0 };
            let j = if a == axis { left[a] + 1 } else { inside };
            self.idx[a] += self.step[a] * j;
            let moved = self.t_next[a] + j as f64 * self.t_delta[a];
            self.t_next[a] = if j != 0 { moved } else { self.t_next[a] };
        }
        self.pending = if self.idx[axis] < 0 || self.idx[axis] >= self.dims[axis] { ENDED } else { NO_AXIS };
        t_out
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

    /// `leave_box` against the cells one by one: over random rays (axis-parallel and diagonal
    /// among them, starting inside and outside the grid, some stopping inside it) and random
    /// boxes around a cell met, the walk with the jump gives the box's cells as one piece ending
    /// where the last of them ends (to 1e-12), then the very segments the plain walk gives after
    /// them.
    #[test]
    fn leave_box_crosses_the_cells_of_the_box_in_one_step() {
        let g = ZoneGrid { origin: [-0.5, 0.25, 1.0], cell: [0.125, 0.25, 0.2], dims: [8, 5, 7] };
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (lo, hi) = (g.min(), g.max());
        let mut jumps = 0;
        for case in 0..3000 {
            let o = DVec3::new(lo.x - 0.3 + (hi.x - lo.x + 0.6) * next(), lo.y - 0.3 + (hi.y - lo.y + 0.6) * next(), lo.z - 0.3 + (hi.z - lo.z + 0.6) * next());
            let mut d = DVec3::new(next() - 0.5, next() - 0.5, next() - 0.5);
            // Every fourth ray parallel to one or two axes.
            if case % 4 == 0 {
                d[case / 4 % 3] = 0.0;
                if case % 8 == 0 {
                    d[(case / 4 + 1) % 3] = 0.0;
                }
            }
            if d.length() < 1e-3 {
                continue;
            }
            let r = Ray::new(o, d.normalize());
            let t_max = if case % 3 == 0 { 0.5 + 2.0 * next() } else { f64::INFINITY };
            let mut plain = vec![];
            g.walk(&r, 0.0, t_max, |s| {
                plain.push(s);
                true
            });
            if plain.is_empty() {
                continue;
            }
            // A box around the cell of a random segment, reaching 0 to 3 cells further each way.
            let at = (next() * plain.len() as f64) as usize;
            let c = g.coords(plain[at].cell);
            let mut reach = || (next() * 4.0) as u32;
            let bl = [0, 1, 2].map(|a| c[a].saturating_sub(reach()));
            let bh = [0, 1, 2].map(|a| (c[a] + reach()).min(g.dims[a] - 1));
            let inside = |s: &GridSegment| (0..3).all(|a| bl[a] <= g.coords(s.cell)[a] && g.coords(s.cell)[a] <= bh[a]);
            let mut w = g.walker(&r, 0.0, t_max).expect("the plain walk met cells");
            for s in &plain[..=at] {
                assert_eq!(w.next_segment().as_ref(), Some(s), "case {case}: the same walk up to the box");
            }
            let t_out = w.leave_box(bl, bh);
            jumps += 1;
            // The plain walk stays in the box (a box is convex) up to some segment, then leaves.
            let last_in = at + plain[at..].iter().take_while(|s| inside(s)).count() - 1;
            assert!((t_out - plain[last_in].t1).abs() < 1e-12, "case {case}: leaves at {t_out}, the cells end at {}", plain[last_in].t1);
            let rest: Vec<GridSegment> = std::iter::from_fn(|| w.next_segment()).collect();
            let after = &plain[last_in + 1..];
            // Rounding may leave a sliver of a cell at the box's face: zero-length in the plain walk
            // is dropped, so compare the cells and the ends.
            assert_eq!(rest.len(), after.len(), "case {case}: {rest:?} against {after:?}");
            for (a, b) in rest.iter().zip(after) {
                assert_eq!(a.cell, b.cell, "case {case}");
                assert!((a.t0 - b.t0).abs() < 1e-12 && (a.t1 - b.t1).abs() < 1e-12, "case {case}: {a:?} against {b:?}");
            }
            if let Some(first) = rest.first() {
                assert_eq!(first.t0, t_out, "case {case}: the walk goes on where the box ends");
                assert!(!inside(first), "case {case}: no cell of the box again");
            }
        }
        assert!(jumps > 1000, "{jumps} jumps");
    }
}
