//! The `baked` render mode's camera ray: the hybrid split with `E_d` and `H_d` read from the
//! bake (`docs/model.md`, section 10).

use super::{Hybrid, HybridScratch};
use crate::bake::{NO_SOURCE, REFINED_FLAG};
use crate::integrate::linear_segment;
use std::f64::consts::PI;
use zonal_core::{DVec3, Ray};
use zonal_trace::Tracer;

/// The state of a baked camera ray's march: transmittance and radiance so far per band, the
/// source at the current piece's entry (`ha`) and exit (`hb`), where the last piece ended and
/// the zone whose exit value `hb` holds ([`NO_SOURCE`]: none).
struct March<'a> {
    tau: &'a mut [f64],
    out: &'a mut [f64],
    ha: &'a mut Vec<f64>,
    hb: &'a mut Vec<f64>,
    last: f64,
    carried: u32,
}

impl March<'_> {
    /// Adds a piece of length `d` of medium piece `m` with the source linear from `ha` to `hb`
    /// (`hb` at both ends with `flat`); a grey piece (one Kt in every band) takes one
    /// exponential.
    #[inline(always)]
    fn piece(&mut self, m: &zonal_media::fine::MediumSegment, grey: bool, d: f64, flat: bool) {
        let first = linear_segment(m.kt[0] * d);
        let ha: &[f64] = if flat { self.hb } else { self.ha };
        for b in 0..self.out.len() {
            let (kt, om) = (m.kt[b], m.albedo[b]);
            let (wa, wb, t) = if grey { first } else { linear_segment(kt * d) };
            let em = (1.0 - om) * m.emission[b];
            self.out[b] += self.tau[b] * ((wa + wb) * em + om * (wa * ha[b] + wb * self.hb[b]));
            self.tau[b] *= t;
        }
    }

    /// A piece without source from where the last one ended to `t` (outside the bake grid).
    #[inline]
    fn gap_to(&mut self, m: &zonal_media::fine::MediumSegment, grey: bool, t: f64) {
        if t > self.last {
            self.hb.fill(0.0);
            self.piece(m, grey, t - self.last, true);
            self.last = t;
            self.carried = NO_SOURCE;
        }
    }

    /// Whether any band still sees through.
    #[inline]
    fn alive(&self) -> bool {
        self.tau.iter().any(|&t| t > 1e-12)
    }
}

impl Hybrid {
    /// Radiance along a camera ray into `out` (one per band, divided by pi) in `baked` mode: the
    /// hybrid split with `E_d` and `H_d` read from the bake (bilinear on surfaces, trilinear in
    /// the bake grid, linear along the ray inside a bake cell with eq. 33), no light samples.
    /// Returns the camera ray's first surface hit.
    pub fn radiance_baked(&self, tracer: &Tracer, ray: &Ray, out: &mut [f64], s: &mut HybridScratch) -> Option<zonal_trace::Hit> {
        let (bake, source) = self.baked.as_ref().expect("baked mode has a bake");
        let nb = out.len();
        out.fill(0.0);
        s.tau.fill(1.0);
        let hit = tracer.closest_hit(ray, 0.0, f64::INFINITY);
        let t_s = hit.map_or(f64::INFINITY, |h| h.t);
        let rest = &self.rest;
        if !self.medium.is_empty() {
            let mut acc = March { tau: &mut s.tau, out, ha: &mut s.ha, hb: &mut s.hb, last: 0.0, carried: NO_SOURCE };
            let g = bake.grid.as_ref();
            self.medium.walk(ray, 0.0, t_s, |m| {
                let grey = m.kt.iter().all(|&k| k == m.kt[0]);
                let Some(g) = g else {
                    acc.hb.fill(0.0);
                    acc.piece(m, grey, m.t1 - m.t0, true);
                    return acc.alive();
                };
                acc.last = m.t0;
                acc.carried = NO_SOURCE;
                let (inv, cell, gmin) = (DVec3::ONE / DVec3::from(g.cell), DVec3::from(g.cell), g.min());
                // One bake cell; false once the ray is opaque.
                let fine = |z: zonal_core::grid::GridSegment, a: &mut March| {
                    a.gap_to(m, grey, z.t0);
                    a.last = z.t1;
                    match source.slot[z.cell as usize] {
                        NO_SOURCE => {
                            a.hb.fill(0.0);
                            a.piece(m, grey, z.t1 - z.t0, true);
                            a.carried = NO_SOURCE;
                        }
                        slot if slot & REFINED_FLAG != 0 => {
                            // Piecewise linear over the refined cell's own nodes.
                            let r = (slot & !REFINED_FLAG) as usize;
                            let k = 2 * source.refined_level[r];
                            let lo = gmin + cell * DVec3::new(z.idx[0] as f64, z.idx[1] as f64, z.idx[2] as f64);
                            let f = |t: f64| ((ray.at(t) - lo) * inv).clamp(DVec3::ZERO, DVec3::ONE);
                            let dt = (z.t1 - z.t0) / k as f64;
                            source.refined_at(r, f(z.t0), a.ha);
                            for q in 0..k {
                                let t1 = if q + 1 == k { z.t1 } else { z.t0 + dt * (q + 1) as f64 };
                                source.refined_at(r, f(t1), a.hb);
                                a.piece(m, grey, t1 - (z.t0 + dt * q as f64), false);
                                std::mem::swap(&mut a.ha, &mut a.hb);
                            }
                            a.carried = NO_SOURCE;
                        }
                        slot => {
                            let lo = gmin + cell * DVec3::new(z.idx[0] as f64, z.idx[1] as f64, z.idx[2] as f64);
                            let f = |t: f64| ((ray.at(t) - lo) * inv).clamp(DVec3::ZERO, DVec3::ONE);
                            // The next cell of the same zone starts with this one's exit value
                            // (the source is continuous inside a zone).
                            let zone = source.zone[slot as usize];
                            if a.carried == zone {
                                std::mem::swap(&mut a.ha, &mut a.hb);
                            } else {
                                source.at(slot, f(z.t0), a.ha);
                            }
                            source.at(slot, f(z.t1), a.hb);
                            a.piece(m, grey, z.t1 - z.t0, false);
                            a.carried = zone;
                        }
                    }
                    a.alive()
                };
                if let Some(mut w) = g.walker(ray, m.t0, m.t1) {
                    while let Some(z) = w.next_segment() {
                        // The largest smooth block holding this cell is crossed in one linear
                        // piece, from where the ray enters it to where it leaves.
                        let block = source.coarse.as_ref().and_then(|cc| {
                            let k = cc.factor;
                            let bi = z.idx.map(|i| i / k);
                            let slot = cc.slot[cc.grid.linear(bi[0], bi[1], bi[2]) as usize];
                            (slot != NO_SOURCE).then_some((cc, k, bi, slot))
                        });
                        let go = match block {
                            None => fine(z, &mut acc),
                            Some((cc, k, bi, slot)) => {
                                let t1 = w.leave_box(bi.map(|i| k * i), bi.map(|i| k * i + k - 1));
                                acc.gap_to(m, grey, z.t0);
                                acc.last = t1;
                                let lo = cc.grid.min() + DVec3::from(cc.grid.cell) * DVec3::new(bi[0] as f64, bi[1] as f64, bi[2] as f64);
                                let inv = DVec3::ONE / DVec3::from(cc.grid.cell);
                                let f = |t: f64| ((ray.at(t) - lo) * inv).clamp(DVec3::ZERO, DVec3::ONE);
                                cc.at(slot, f(z.t0), acc.ha);
                                cc.at(slot, f(t1), acc.hb);
                                acc.piece(m, grey, t1 - z.t0, false);
                                acc.carried = NO_SOURCE;
                                acc.alive()
                            }
                        };
                        if !go {
                            break;
                        }
                    }
                }
                acc.gap_to(m, grey, m.t1);
                acc.alive()
            });
        }
        if let Some(h) = hit.filter(|h| h.front) {
            let p = h.patch as usize;
            rest.surface_b(h.patch, &h.weights, &mut s.hs);
            bake.surface_at(h.patch, &h.weights, &mut s.od);
            for b in 0..nb {
                let rho = self.reflectance[p * nb + b];
                out[b] += s.tau[b] * (self.emission[p * nb + b] + rho * (s.hs[b] + s.od[b]));
            }
        }
        for o in out.iter_mut() {
            *o /= PI;
        }
        hit
    }
}
