//! The `rays` estimator: stratified ray shooting (SPEC section 5).
//!
//! | setting            | type | default | units | meaning                                  |
//! |--------------------|------|---------|-------|------------------------------------------|
//! | `rays_per_element` | u32  | 4096    | -     | rays shot from every patch and zone      |
//! | `seed`             | u64  | 0       | -     | with the row index, fixes every ray      |
//!
//! From every element, rays leave from stratified points (uniform in area on a patch, uniform in
//! volume in a zone's cell) in stratified directions (cosine-distributed about a patch's normal,
//! uniform over the sphere from a zone); each ray's start point and direction are one joint
//! Owen-scrambled Sobol' point ([`crate::sampling`] says why joint, with measurements). Each ray is traced to its first surface hit through the
//! BVH; the zone grid is walked up to that hit with the 3D-DDA, accumulating optical depth per
//! band matrix, and the ray deposits `w (tau_in - tau_out)` in every zone it crosses (its own zone
//! included: that is the self term `VkVk`) and `w tau_hit` on the patch it hits, on its front; on a
//! back face (black) or out of the scene the rest goes to the row's escape. So every row conserves
//! its weight exactly: `sum_j G_ij + escape_i = weight_i` up to f64 rounding.
//!
//! Optical depth: `tau_out = tau_in - tau_in * (1 - exp(-Kt l))` with `1 - exp(-x)` formed by
//! `exp_m1`, so that `Kt l` from 1e-6 and below (no cancellation) to 1e4 and above (`tau` goes to
//! zero, the walk stops) keeps full relative precision in every deposit.

use crate::sampling::{cosine_direction, sphere_direction, PatchSampler, RowSampler};
use crate::{assemble, band_matrices, RawRows, Settings, Stats};
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use zonal_core::{DVec3, Elements, Ray, ZoneGrid, VACUUM};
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
}

impl Scratch {
    pub fn new(m: usize, n: usize) -> Self {
        Scratch { tau: vec![1.0; m], acc: vec![0.0; m * n], esc: vec![0.0; m], steps: 0, rays: 0 }
    }
    pub fn clear(&mut self) {
        self.acc.fill(0.0);
        self.esc.fill(0.0);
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
        let (m, n, p) = (self.m, self.n, self.p);
        s.tau.fill(1.0);
        s.rays += 1;
        let hit = self.hit(ray, skip);
        let t_end = hit.map_or(f64::INFINITY, |h| h.t);
        if let Some(grid) = &self.grid {
            let cell_zone = &self.e.cell_zone;
            let (tau, acc, steps) = (&mut s.tau, &mut s.acc, &mut s.steps);
            grid.walk(ray, 0.0, t_end, |seg| {
                let z = cell_zone[seg.cell as usize];
                if z == VACUUM {
                    return true;
                }
                *steps += 1;
                let len = seg.t1 - seg.t0;
                let z = z as usize;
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
                        acc[mi * n + p + z] += w * dep;
                    }
                    tau[mi] = rest;
                    alive |= rest > 0.0;
                }
                alive
            });
        }
        match hit {
            Some(h) if h.front => {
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

/// Row weights `[matrix]` of element `i`.
pub(crate) fn row_weights(t: &Transport, i: usize) -> Vec<f64> {
    if i < t.p {
        vec![t.e.patch_area[i]; t.m]
    } else {
        let k = i - t.p;
        (0..t.m).map(|mi| 4.0 * t.kt[k * t.m + mi] * t.e.zone_volume[k]).collect()
    }
}

/// Shoots row `i`'s rays into `s` (fractions of the ray count).
fn shoot_row(t: &Transport, st: &Settings, i: usize, s: &mut Scratch) {
    let nr = st.rays_per_element;
    let smp = RowSampler::new(st.seed, i as u64);
    let w = 1.0 / nr as f64;
    if i < t.p {
        let corners: Vec<DVec3> = t.e.patch_corners(i).collect();
        let ps = PatchSampler::new(&corners);
        let nrm = DVec3::from(t.e.patch_normal[i]);
        for r in 0..nr {
            let o = ps.point(smp.position(r, 0), smp.position(r, 1));
            let d = cosine_direction(nrm, smp.direction(r, 0), smp.direction(r, 1));
            t.carry(&Ray::new(o, d), i as u32, w, true, s);
        }
    } else {
        let k = i - t.p;
        let grid = t.grid.expect("zones imply a grid (checked by check_shapes)");
        let cell = t.e.zone_cell[k];
        let lo = grid.cell_min(cell);
        let size = DVec3::from(grid.cell);
        for r in 0..nr {
            let o = lo + size * DVec3::new(smp.position(r, 0), smp.position(r, 1), smp.position(r, 2));
            let d = sphere_direction(smp.direction(r, 0), smp.direction(r, 1));
            t.carry(&Ray::new(o, d), u32::MAX, w, true, s);
        }
    }
}

/// Estimates rows `rows` (see the module documentation).
pub(crate) fn estimate(e: &Elements, st: &Settings, rows: Range<usize>, progress: &(dyn Fn(u64) + Sync)) -> (RawRows, Stats) {
    let (t, band_matrix) = Transport::new(e);
    let (m, n) = (t.m, t.n);
    let r = rows.len();
    let mut g = vec![0f32; r * m * n];
    let mut wts = vec![0f64; r * m];
    let mut esc = vec![0f64; r * m];
    let rays = AtomicU64::new(0);
    let steps = AtomicU64::new(0);
    let se2 = std::sync::Mutex::new(0.0f64);
    if n > 0 {
        g.par_chunks_mut(m * n).zip(wts.par_chunks_mut(m)).zip(esc.par_chunks_mut(m)).enumerate().for_each_init(
            || Scratch::new(m, n),
            |s, (k, ((grow, wrow), erow))| {
                let i = rows.start + k;
                s.clear();
                s.rays = 0;
                s.steps = 0;
                shoot_row(&t, st, i, s);
                let w = row_weights(&t, i);
                let mut var = 0.0;
                for mi in 0..m {
                    for j in 0..n {
                        let f = s.acc[mi * n + j];
                        grow[mi * n + j] = (w[mi] * f) as f32;
                        if mi == 0 {
                            var += f * (1.0 - f);
                        }
                    }
                    wrow[mi] = w[mi];
                    erow[mi] = w[mi] * s.esc[mi];
                }
                *se2.lock().expect("no panics while held") += var / st.rays_per_element as f64;
                rays.fetch_add(s.rays, Ordering::Relaxed);
                steps.fetch_add(s.steps, Ordering::Relaxed);
                progress(1);
            },
        );
    }
    let se = if r > 0 { Some((se2.into_inner().unwrap_or(0.0) / r as f64).sqrt()) } else { None };
    let stats = Stats { rays: rays.into_inner(), grid_steps: steps.into_inner(), standard_error: se, seconds: 0.0 };
    (assemble(e, band_matrix, rows, m, g, wts, esc), stats)
}
