//! What both estimators share: [`Transport`] carries one ray through the BVH and the zone grid,
//! depositing its weight in the zones it crosses, on the patch it hits or into the escape;
//! [`Scratch`] holds a row's accumulators; [`drive_rows`] runs rows in parallel into the
//! `[row][matrix][element]` layout and sums their counts.

use crate::band_matrices;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use zonal_core::{Elements, Ray, ZoneGrid, VACUUM};
use zonal_trace::{Hit, Tracer};

/// Below this transmittance a ray is taken as fully absorbed in the zone it is in (relative
/// error 1e-20 of the ray's weight).
const TAU_CUT: f64 = 1e-20;


/// What both estimators need to carry a ray through the scene.
pub(crate) struct Transport<'a> {
    pub e: &'a Elements,
    pub tracer: Tracer,
    pub grid: Option<ZoneGrid>,
    /// Kt per zone and matrix, `[zone * m + matrix]`.
    pub kt: Vec<f64>,
    /// Number of matrices.
    pub m: usize,
    pub n: usize,
    pub p: usize,
    /// Smallest hit distance, relative to the scene's size.
    pub t_min: f64,
}

/// Per-thread accumulators for one row.
pub(crate) struct Scratch {
    pub tau: Vec<f64>,
    /// `[matrix * n + element]`, in units of ray weight.
    pub acc: Vec<f64>,
    /// Per matrix.
    pub esc: Vec<f64>,
    pub steps: u64,
    pub rays: u64,
    /// Per element, whether it is in `touched` (empty unless tracking).
    pub seen: Vec<bool>,
    /// The elements deposited on since the last [`Scratch::clear_tracked`], when tracking.
    pub touched: Vec<u32>,
}

impl Scratch {
    pub fn new(m: usize, n: usize) -> Self {
        Scratch { tau: vec![1.0; m], acc: vec![0.0; m * n], esc: vec![0.0; m], steps: 0, rays: 0, seen: vec![], touched: vec![] }
    }
    /// A scratch that lists the elements it deposits on (for sparse rows: the hierarchy).
    pub fn tracking(m: usize, n: usize) -> Self {
        Scratch { seen: vec![false; n], ..Scratch::new(m, n) }
    }
    pub fn clear(&mut self) {
        self.acc.fill(0.0);
        self.esc.fill(0.0);
    }
    /// Clears only what was touched (O(touched), not O(n)).
    pub fn clear_tracked(&mut self) {
        let n = self.seen.len();
        for &j in &self.touched {
            for mi in 0..self.esc.len() {
                self.acc[mi * n + j as usize] = 0.0;
            }
            self.seen[j as usize] = false;
        }
        self.touched.clear();
        self.esc.fill(0.0);
    }
    #[inline]
    fn mark(seen: &mut [bool], touched: &mut Vec<u32>, j: usize) {
        if let Some(s) = seen.get_mut(j) {
            if !*s {
                *s = true;
                touched.push(j as u32);
            }
        }
    }
}

impl<'a> Transport<'a> {
    pub fn new(e: &'a Elements) -> (Self, Vec<u32>) {
        let (band_matrix, kts) = band_matrices(e);
        let m = kts.len();
        let z = e.zone_count();
        let mut kt = vec![0.0; z * m];
        for (mi, col) in kts.iter().enumerate() {
            for k in 0..z {
                kt[k * m + mi] = col[k];
            }
        }
        let scale = e.bounds().map_or(1.0, |(lo, hi)| (hi - lo).length().max(f64::MIN_POSITIVE));
        let t = Transport { e, tracer: Tracer::new(e), grid: e.grid, kt, m, n: e.element_count(), p: e.patch_count(), t_min: 1e-9 * scale };
        (t, band_matrix)
    }

    /// The first surface hit (zonal-trace prefers the front of a two-sided surface's coincident
    /// patches and finds hits at any distance from the origin).
    fn hit(&self, ray: &Ray, skip: u32) -> Option<Hit> {
        self.tracer.closest_hit_skip(ray, self.t_min, f64::INFINITY, skip)
    }

    /// Carries one ray of weight `w`: deposits in the zones crossed (when `deposit_zones`), on
    /// the front of the patch hit, else into the escape. Returns the hit.
    pub fn carry(&self, ray: &Ray, skip: u32, w: f64, deposit_zones: bool, s: &mut Scratch) -> Option<Hit> {
        self.carry_with(ray, skip, w, deposit_zones, s, &mut NoShortcut)
    }

    /// [`Transport::carry`] that lets `cut` take the ray across a span of uniform medium in one
    /// step: where [`Shortcut::span`] gives one, the ray's absorption over it (the same
    /// telescoped sum `tau (1 - exp(-Kt l))` the cells would give one by one) goes to
    /// [`Shortcut::deposit`] instead of the zones, and the walk goes on after the span.
    pub fn carry_with(&self, ray: &Ray, skip: u32, w: f64, deposit_zones: bool, s: &mut Scratch, cut: &mut impl Shortcut) -> Option<Hit> {
        let (m, n, p) = (self.m, self.n, self.p);
        s.tau.fill(1.0);
        s.rays += 1;
        let hit = self.hit(ray, skip);
        let t_end = hit.map_or(f64::INFINITY, |h| h.t);
        if let Some(grid) = &self.grid {
            let cell_zone = &self.e.cell_zone;
            let (tau, acc, steps, seen, touched) = (&mut s.tau, &mut s.acc, &mut s.steps, &mut s.seen, &mut s.touched);
            if let Some(mut walk) = grid.walker(ray, 0.0, t_end) {
                while let Some(seg) = walk.next_segment() {
                    let z = cell_zone[seg.cell as usize];
                    if z == VACUUM {
                        continue;
                    }
                    *steps += 1;
                    let z = z as usize;
                    // A span: the walk leaves its box in one step (its cells are not met again).
                    let span = cut.span(p + z);
                    let len = match span {
                        Some((below, above)) => walk.leave_reach(below, above) - seg.t0,
                        None => seg.t1 - seg.t0,
                    };
                    if deposit_zones && span.is_none() {
                        Scratch::mark(seen, touched, p + z);
                    }
                    let mut alive = false;
                    for mi in 0..m {
                        let t = tau[mi];
                        if t == 0.0 {
                            continue;
                        }
                        // Absorbed fraction t (1 - exp(-Kt l)), without cancellation for small Kt l.
                        let mut dep = -t * (-self.kt[z * m + mi] * len).exp_m1();
                        let mut rest = t - dep;
                        if rest < TAU_CUT {
                            dep = t;
                            rest = 0.0;
                        }
                        if deposit_zones {
                            if span.is_some() {
                                cut.deposit(mi, w * dep);
                            } else {
                                acc[mi * n + p + z] += w * dep;
                            }
                        }
                        tau[mi] = rest;
                        alive |= rest > 0.0;
                    }
                    if !alive {
                        break;
                    }
                }
            }
        }
        match hit {
            Some(h) if h.front => {
                Scratch::mark(&mut s.seen, &mut s.touched, h.patch as usize);
                for mi in 0..m {
                    s.acc[mi * n + h.patch as usize] += w * s.tau[mi];
                }
            }
            _ => {
                for mi in 0..m {
                    s.esc[mi] += w * s.tau[mi];
                }
            }
        }
        hit
    }
}

/// Where [`Transport::carry_with`] may cross uniform medium in one step, and where the
/// absorption over such a span goes.
pub(crate) trait Shortcut {
    /// For a ray in the cell of element `zone` (a zone's element index): a box of cells around
    /// that cell, all of that zone's Kt in every matrix, to cross in one step, given by its reach
    /// (cells below and above the zone's cell along x, y, z); `None` to go cell by cell.
    fn span(&mut self, zone: usize) -> Option<([u32; 3], [u32; 3])>;
    /// Weight absorbed in matrix `mi` over the span last given.
    fn deposit(&mut self, mi: usize, amount: f64);
}

/// No shortcuts: every cell on its own (the dense estimators).
pub(crate) struct NoShortcut;

impl Shortcut for NoShortcut {
    #[inline]
    fn span(&mut self, _: usize) -> Option<([u32; 3], [u32; 3])> {
        None
    }
    #[inline]
    fn deposit(&mut self, _: usize, _: f64) {}
}

/// Row weights `[matrix]` of element `i`.
pub(crate) fn row_weights(t: &Transport, i: usize) -> Vec<f64> {
    if i < t.p {
        vec![t.e.patch_area[i]; t.m]
    } else {
        let k = i - t.p;
        (0..t.m).map(|mi| 4.0 * t.kt[k * t.m + mi] * t.e.zone_volume[k]).collect()
    }
}

/// What one row reports to [`drive_rows`].
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct RowCounts {
    pub rays: u64,
    pub steps: u64,
    /// The row's contribution to the estimate's variance sum (0 where there is none).
    pub var: f64,
}

/// The rows of [`drive_rows`], laid out `[row][matrix][element]`, `[row][matrix]`, and their
/// summed counts.
pub(crate) struct Driven {
    pub g: Vec<f32>,
    pub weight: Vec<f64>,
    pub escape: Vec<f64>,
    pub rays: u64,
    pub steps: u64,
    pub var: f64,
}

/// Runs `row(scratch, i, g_row, weight_row, escape_row)` for every row `i` of `rows` in
/// parallel (one `init()` scratch per worker), each writing its `m * n` exchange areas and `m`
/// weights and escapes, and calls `progress(1)` after each row.
pub(crate) fn drive_rows<S>(
    m: usize,
    n: usize,
    rows: Range<usize>,
    init: impl Fn() -> S + Sync + Send,
    row: impl Fn(&mut S, usize, &mut [f32], &mut [f64], &mut [f64]) -> RowCounts + Sync + Send,
    progress: &(dyn Fn(u64) + Sync),
) -> Driven {
    let r = rows.len();
    let mut g = vec![0f32; r * m * n];
    let mut weight = vec![0f64; r * m];
    let mut escape = vec![0f64; r * m];
    let rays = AtomicU64::new(0);
    let steps = AtomicU64::new(0);
    let var = std::sync::Mutex::new(0.0f64);
    if n > 0 {
        g.par_chunks_mut(m * n).zip(weight.par_chunks_mut(m)).zip(escape.par_chunks_mut(m)).enumerate().for_each_init(init, |s, (k, ((grow, wrow), erow))| {
            let c = row(s, rows.start + k, grow, wrow, erow);
            rays.fetch_add(c.rays, Ordering::Relaxed);
            steps.fetch_add(c.steps, Ordering::Relaxed);
            if c.var != 0.0 {
                *var.lock().unwrap_or_else(|e| e.into_inner()) += c.var;
            }
            progress(1);
        });
    }
    Driven { g, weight, escape, rays: rays.into_inner(), steps: steps.into_inner(), var: var.into_inner().unwrap_or_else(|e| e.into_inner()) }
}
