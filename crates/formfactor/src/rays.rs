//! The `rays` estimator: stratified ray shooting (docs/model.md section 5).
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

use zonal_core::sampling::{cosine_direction, sphere_direction};
use zonal_core::sobol::{PatchSampler, RowSampler};
use crate::transport::{drive_rows, row_weights, NoShortcut, RowCounts, Scratch, Shortcut, Transport};
use crate::{assemble, RawRows, Settings, Stats};
use std::ops::Range;
use zonal_core::{DVec3, Elements, Ray};

/// Shoots row `i`'s rays into `s` (fractions of the ray count), the spans of uniform medium
/// `cut` gives crossed in one step ([`Transport::carry_with`]).
pub(crate) fn shoot_row(t: &Transport, st: &Settings, i: usize, s: &mut Scratch, cut: &mut impl Shortcut) {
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
            t.carry_with(&Ray::new(o, d), i as u32, w, true, s, cut);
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
            t.carry_with(&Ray::new(o, d), u32::MAX, w, true, s, cut);
        }
    }
}

/// Estimates rows `rows` (see the module documentation).
pub(crate) fn estimate(e: &Elements, st: &Settings, rows: Range<usize>, progress: &(dyn Fn(u64) + Sync)) -> (RawRows, Stats) {
    let (t, band_matrix) = Transport::new(e);
    let (m, n) = (t.m, t.n);
    let r = rows.len();
    let d = drive_rows(
        m,
        n,
        rows.clone(),
        || Scratch::new(m, n),
        |s, i, grow, wrow, erow| {
            s.clear();
            s.rays = 0;
            s.steps = 0;
            shoot_row(&t, st, i, s, &mut NoShortcut);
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
            RowCounts { rays: s.rays, steps: s.steps, var: var / st.rays_per_element as f64 }
        },
        progress,
    );
    let se = if r > 0 { Some((d.var / r as f64).sqrt()) } else { None };
    let stats = Stats { rays: d.rays, grid_steps: d.steps, standard_error: se, seconds: 0.0 };
    (assemble(e, band_matrix, rows, m, d.g, d.weight, d.escape), stats)
}
