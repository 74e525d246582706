//! The `hybrid` render mode: exact direct light per pixel sample, the medium at its own
//! resolution, and the zonal solve for the light that reflected or scattered at least once
//! (`docs/model.md`, section 7).
//!
//! **The split.** The solve gives per element its radiosity `B`, its incident flux density
//! `H = W^-1 G B` and the part of it that arrived in one transfer from emitting patches,
//! `H^(1) = W^-1 G e_P` (`schemas/solution.md`). `B = e + R (H^(1) + H^rest)` with
//! `H^rest = H - H^(1)` holds exactly. The render replaces the element average `H^(1)` by the
//! exact direct flux density at each point, `H_d(x)`, and interpolates only the smooth `H^rest`:
//!
//! ```text
//!   surface point x of patch i:  L = (E_i + rho_i (E_d(x) + H^rest(x))) / pi
//!   E_d(x) = int_lights E_l cos_x cos_l tau(x, y) / (pi r^2) dA_y
//!   along the ray, per unit length:  (Ka(x) E(x) + Ks(x) (H_d(x) + H^rest(x))) / pi
//!   H_d(x) = int_lights E_l cos_l tau(x, y) / (4 pi r^2) dA_y
//! ```
//!
//! with `Kt`, `Ks = Om Kt`, `Ka E = (1 - Om) Kt E` from the scene's media at their own resolution
//! ([`zonal_media::fine::FineMedium`]) and `H^rest` trilinear in the zone grid (zone-corner means,
//! as `smooth`, plus a constant per zone that keeps the zone's mean: [`Field::zone_offset`]) and
//! interpolated from patch vertices on surfaces. A constant `H^rest` with no
//! emitters renders as `(e + R H^rest) / pi = B / pi`.
//!
//! **Sampling.** `E_d` at a surface hit: `light_samples` points per camera sample, chosen by
//! emitted power over the emitting patches and uniform in area, from one Owen-scrambled Sobol'
//! sequence per pixel (so a pixel's camera samples and light samples stratify jointly). `H_d`
//! along the ray: `medium_samples` light points, each with a distance drawn by equiangular
//! sampling (Kulla & Fajardo 2012) about it over the ray's stretch in the medium, each with its
//! shadow ray. The
//! standard error of this stochastic part is estimated per camera sample from its light
//! samples and reported per pixel.
//!
//! **Hidden patches.** A patch partly covered (a ceiling patch above the light) has an element
//! average `H^rest` that mixes the covered part (which sees only the black back of the light) with
//! the visible part. Its *openness* `o` (the fraction of cosine-distributed rays from stratified
//! points of the patch that do not meet a back face) corrects that: patch values enter the vertex
//! means as `H^rest / o` with weight `A o`, so hidden patches no longer darken their neighbours.

use crate::bake::{Bake, SourceCells};
use crate::field::Field;
use crate::integrate::linear_segment;
use crate::RenderError;
use std::f64::consts::PI;
use zonal_core::{DVec3, Elements, Ray, VACUUM};
use zonal_core::sampling::cosine_direction;
use zonal_core::sobol::{PatchSampler, RowSampler};
use zonal_media::fine::FineMedium;
use zonal_scene::RenderMode;
use zonal_trace::Tracer;

/// Rays per patch for the openness estimate.
pub const OPENNESS_RAYS: u32 = 64;

/// Patches with openness below this are treated as hidden (weight 0 in the vertex means).
pub const HIDDEN_BELOW: f64 = 0.02;

/// The emitting patches, for light sampling.
pub struct Lights {
    /// Patch index per light.
    pub patch: Vec<u32>,
    /// Cumulative power fraction (band sum), ending at 1.
    pub cdf: Vec<f64>,
    /// Area density of the choice: `P_j / (P A_j)` per light.
    pub pdf_area: Vec<f64>,
    /// Area samplers.
    pub sampler: Vec<PatchSampler>,
    /// Front normals.
    pub normal: Vec<DVec3>,
    /// Emission per light and band (W/m^2).
    pub emission: Vec<f64>,
    /// The light's one or two triangles (corners 0,1,2 and 0,2,3 of a quad), and how many.
    pub tris: Vec<([[DVec3; 3]; 2], u8)>,
    /// Area (m^2).
    pub area: Vec<f64>,
    /// A point in the middle of each light (the anchor of equiangular sampling).
    pub centre: Vec<DVec3>,
}

/// Below this solid angle (sr) a light is sampled by area (the spherical triangle map loses
/// precision for tiny triangles, and area sampling is then as good).
pub const SOLID_ANGLE_BELOW: f64 = 1e-3;

/// The solid angle of the spherical triangle of unit vectors `a`, `b`, `c` (Van Oosterom &
/// Strackee 1983: no cancellation for small triangles).
#[inline]
pub fn solid_angle(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let num = a.dot(b.cross(c)).abs();
    let den = 1.0 + a.dot(b) + b.dot(c) + c.dot(a);
    2.0 * num.atan2(den)
}

/// A uniformly distributed direction in the spherical triangle `(a, b, c)` of area `omega` for
/// `(u1, u2)` in the unit square (Arvo 1995, "Stratified sampling of spherical triangles").
pub fn spherical_triangle_point(a: DVec3, b: DVec3, c: DVec3, omega: f64, u1: f64, u2: f64) -> DVec3 {
    let n_ab = a.cross(b).normalize_or_zero();
    let n_ac = a.cross(c).normalize_or_zero();
    let alpha = n_ab.dot(n_ac).clamp(-1.0, 1.0).acos();
    let (sa, ca) = alpha.sin_cos();
    let cos_c = a.dot(b);
    let (s, t) = (u1 * omega - alpha).sin_cos();
    let u = t - ca;
    let v = s + sa * cos_c;
    let q = (((v * t - u * s) * ca - v) / ((v * s + u * t) * sa)).clamp(-1.0, 1.0);
    let c_perp = (c - c.dot(a) * a).normalize_or_zero();
    let c_hat = q * a + (1.0 - q * q).max(0.0).sqrt() * c_perp;
    let z = 1.0 - u2 * (1.0 - c_hat.dot(b));
    let b_perp = (c_hat - c_hat.dot(b) * b).normalize_or_zero();
    (z * b + (1.0 - z * z).max(0.0).sqrt() * b_perp).normalize()
}

impl Lights {
    /// The emitting patches of `e` (any band with `E > 0`).
    pub fn new(e: &Elements) -> Lights {
        let nb = e.band_count();
        let mut l = Lights { patch: vec![], cdf: vec![], pdf_area: vec![], sampler: vec![], normal: vec![], emission: vec![], tris: vec![], area: vec![], centre: vec![] };
        let mut power = vec![];
        for i in 0..e.patch_count() {
            let p: f64 = e.patch_emission[i * nb..(i + 1) * nb].iter().sum::<f64>() * e.patch_area[i];
            if p > 0.0 && e.patch_area[i] > 0.0 {
                l.patch.push(i as u32);
                power.push(p);
                let c: Vec<DVec3> = e.patch_corners(i).collect();
                let sampler = PatchSampler::new(&c);
                l.centre.push(sampler.point(0.5, 0.5));
                l.sampler.push(sampler);
                l.tris.push(if c.len() == 4 { ([[c[0], c[1], c[2]], [c[0], c[2], c[3]]], 2) } else { ([[c[0], c[1], c[2]]; 2], 1) });
                l.area.push(e.patch_area[i]);
                l.normal.push(DVec3::from(e.patch_normal[i]));
                l.emission.extend_from_slice(&e.patch_emission[i * nb..(i + 1) * nb]);
            }
        }
        let total: f64 = power.iter().sum();
        let mut acc = 0.0;
        for (j, &p) in power.iter().enumerate() {
            acc += p;
            l.cdf.push(acc / total);
            l.pdf_area.push(p / total / e.patch_area[l.patch[j] as usize]);
        }
        if let Some(last) = l.cdf.last_mut() {
            *last = 1.0;
        }
        l
    }

    /// Number of emitting patches.
    pub fn len(&self) -> usize {
        self.patch.len()
    }

    /// True when nothing emits.
    pub fn is_empty(&self) -> bool {
        self.patch.is_empty()
    }


    /// Picks a light by power from `u1` and returns it with the rest of `u1` rescaled to [0, 1).
    #[inline]
    pub fn choose(&self, u1: f64) -> (usize, f64) {
        let j = self.cdf.partition_point(|&c| c <= u1).min(self.len() - 1);
        let lo = if j == 0 { 0.0 } else { self.cdf[j - 1] };
        (j, ((u1 - lo) / (self.cdf[j] - lo)).clamp(0.0, 1.0 - f64::EPSILON))
    }

    /// A point `y` of light `j` seen from `x` with the weight `w` of the estimate
    /// `int_(light j) g(omega) d omega ~ g(y) w`: directions uniform in the light's solid angle
    /// (its triangles chosen by their solid angles, Arvo's map inside each), `w` the solid angle;
    /// for a light smaller than [`SOLID_ANGLE_BELOW`] seen from `x`, uniform in area with
    /// `w = A cos_l / r^2`. `None` when `x` is not in front of the light.
    #[inline]
    pub fn sample_from(&self, j: usize, x: DVec3, u1: f64, u2: f64) -> Option<(DVec3, f64)> {
        let n = self.normal[j];
        let (tris, count) = &self.tris[j];
        let v0 = tris[0][0];
        let h = n.dot(x - v0);
        if !(h > 0.0) {
            return None;
        }
        let mut om = [0.0; 2];
        let mut dirs = [[DVec3::ZERO; 3]; 2];
        for k in 0..*count as usize {
            for m in 0..3 {
                dirs[k][m] = (tris[k][m] - x).normalize();
            }
            om[k] = solid_angle(dirs[k][0], dirs[k][1], dirs[k][2]);
        }
        let total = om[0] + om[1];
        if total >= SOLID_ANGLE_BELOW {
            let (k, u) = if *count == 2 && u1 * total >= om[0] { (1, ((u1 * total - om[0]) / om[1]).clamp(0.0, 1.0)) } else { (0, (u1 * total / om[0]).clamp(0.0, 1.0)) };
            let d = spherical_triangle_point(dirs[k][0], dirs[k][1], dirs[k][2], om[k], u, u2);
            let denom = -n.dot(d);
            if denom > 0.0 {
                return Some((x + d * (h / denom), total));
            }
        }
        let y = self.sampler[j].point(u1, u2);
        let w = y - x;
        let r2 = w.length_squared();
        let cos_l = n.dot(x - y) / r2.sqrt();
        (cos_l > 0.0).then(|| (y, self.area[j] * cos_l / r2))
    }
}

/// Per patch: the openness `o` (see the module documentation).
pub fn openness(e: &Elements, tracer: &Tracer) -> Vec<f64> {
    use rayon::prelude::*;
    let size = e.bounds().map_or(1.0, |(lo, hi)| (hi - lo).length());
    let eps = 1e-7 * size.max(f64::MIN_POSITIVE);
    (0..e.patch_count())
        .into_par_iter()
        .map(|i| {
            let c: Vec<DVec3> = e.patch_corners(i).collect();
            let ps = PatchSampler::new(&c);
            let n = DVec3::from(e.patch_normal[i]);
            let smp = RowSampler::new(0x6f70_656e, i as u64);
            let mut open = 0u32;
            for k in 0..OPENNESS_RAYS {
                let x = ps.point(smp.position(k, 0), smp.position(k, 1));
                let d = cosine_direction(n, smp.direction(k, 0), smp.direction(k, 1));
                let ray = Ray::new(x + n * eps, d);
                match tracer.closest_hit_skip(&ray, 0.0, f64::INFINITY, i as u32) {
                    Some(h) if !h.front => {}
                    _ => open += 1,
                }
            }
            open as f64 / OPENNESS_RAYS as f64
        })
        .collect()
}

/// Transmittance per band from `x` to the light point `y` through `medium` into `out`; false when
/// an opaque patch other than `skip` blocks the segment (the light itself ends it, `eps` short).
#[inline]
pub(crate) fn shadow(tracer: &Tracer, medium: &FineMedium, eps: f64, x: DVec3, y: DVec3, skip: u32, out: &mut [f64]) -> bool {
    let d = y - x;
    let r = d.length();
    if !(r > 0.0) {
        return false;
    }
    let ray = Ray::new(x, d / r);
    let t_max = r * (1.0 - 1e-7) - eps;
    if tracer.occluded_skip(&ray, eps, t_max, skip) {
        return false;
    }
    if medium.is_empty() {
        out.fill(1.0);
    } else {
        medium.optical_depth(&ray, 0.0, r, out);
        for v in out.iter_mut() {
            *v = (-*v).exp();
        }
    }
    true
}

/// Everything the hybrid mode needs besides the BVH.
pub struct Hybrid {
    /// The emitters.
    pub lights: Lights,
    /// The media at their own resolution.
    pub medium: FineMedium,
    /// `H^rest` as a smooth field (patch corner means with openness, zone corner means and offsets).
    pub rest: Field,
    /// Per patch: reflectance per band.
    pub reflectance: Vec<f64>,
    /// Per patch: emission per band.
    pub emission: Vec<f64>,
    /// Per patch: front normal.
    pub normal: Vec<DVec3>,
    /// Per patch: openness.
    pub openness: Vec<f64>,
    /// Light samples per camera sample at the surface hit.
    pub light_samples: u32,
    /// Light samples (each with an equiangular distance) per camera ray in the medium.
    pub medium_samples: u32,
    /// Self-intersection offset (m).
    pub eps: f64,
    /// The baked direct light and the scattering source per bake cell (`baked` mode): read
    /// instead of sampled.
    pub baked: Option<(Bake, SourceCells)>,
}

impl Hybrid {
    /// Prepares the hybrid mode from `e`, the remainder `rest[band][element]` (`H - H^(1)`, W/m^2)
    /// and the medium.
    pub fn new(e: &Elements, tracer: &Tracer, rest: &[Vec<f64>], medium: FineMedium, light_samples: u32, medium_samples: u32) -> Result<Hybrid, RenderError> {
        let nb = e.band_count();
        if medium.bands() != nb {
            return Err(RenderError::Input(format!("the medium has {} bands, the elements {nb}", medium.bands())));
        }
        let open = openness(e, tracer);
        let np = e.patch_count();
        // Patch values corrected for their hidden part; the weights in the vertex means.
        let mut values = rest.to_vec();
        let mut weight = vec![0.0; np];
        for i in 0..np {
            let o = open[i];
            weight[i] = if o >= HIDDEN_BELOW { e.patch_area[i] * o } else { 0.0 };
            for v in values.iter_mut() {
                v[i] = if o >= HIDDEN_BELOW { v[i] / o } else { v[i] };
            }
        }
        let field = Field::new_weighted(e, &values, RenderMode::Hybrid, Some(&weight))?;
        let size = e.bounds().map_or(1.0, |(lo, hi)| (hi - lo).length());
        Ok(Hybrid {
            lights: Lights::new(e),
            medium,
            rest: field,
            reflectance: e.patch_reflectance.clone(),
            emission: e.patch_emission.clone(),
            normal: e.patch_normal.iter().map(|&n| DVec3::from(n)).collect(),
            openness: open,
            light_samples,
            medium_samples,
            eps: 1e-7 * size.max(f64::MIN_POSITIVE),
            baked: None,
        })
    }
}

/// Per-ray working storage of the hybrid mode.
pub struct HybridScratch {
    /// Recorded medium segments along the camera ray: t0, t1.
    seg_t: Vec<[f64; 2]>,
    /// Per segment and band: optical depth at t0, Kt, albedo.
    seg_od: Vec<f64>,
    seg_kt: Vec<f64>,
    seg_alb: Vec<f64>,
    tau: Vec<f64>,
    ha: Vec<f64>,
    hb: Vec<f64>,
    hs: Vec<f64>,
    od: Vec<f64>,
    /// Per surface light sample and band: its contribution (for the variance).
    pub contrib: Vec<f64>,
    /// Per medium light sample and band: its contribution.
    pub contrib_medium: Vec<f64>,
}

impl HybridScratch {
    /// Storage for `nb` bands, `k` surface and `km` medium light samples.
    pub fn new(nb: usize, k: usize, km: usize) -> Self {
        HybridScratch {
            seg_t: vec![],
            seg_od: vec![],
            seg_kt: vec![],
            seg_alb: vec![],
            tau: vec![0.0; nb],
            ha: vec![0.0; nb],
            hb: vec![0.0; nb],
            hs: vec![0.0; nb],
            od: vec![0.0; nb],
            contrib: vec![0.0; k * nb],
            contrib_medium: vec![0.0; km * nb],
        }
    }
}

impl Hybrid {
    /// Transmittance per band from `x` to the light point `y` into `out`; false when an opaque
    /// patch (other than the light, and other than `skip`) blocks the segment.
    #[inline]
    fn shadow(&self, tracer: &Tracer, x: DVec3, y: DVec3, skip: u32, out: &mut [f64]) -> bool {
        shadow(tracer, &self.medium, self.eps, x, y, skip, out)
    }

    /// Radiance along a camera ray into `out` (one per band, divided by pi), using sample indices
    /// `base .. base + max(light_samples, medium_samples)` of `smp` (dimensions 0, 1 at the
    /// surface, 2, 3, 4 in the medium). `s.contrib` and `s.contrib_medium` receive each light
    /// sample's share (their means are the stochastic part).
    /// Returns the camera ray's first surface hit.
    pub fn radiance(&self, tracer: &Tracer, ray: &Ray, smp: &RowSampler, base: u32, out: &mut [f64], s: &mut HybridScratch) -> Option<zonal_trace::Hit> {
        let nb = out.len();
        let k = self.light_samples as usize;
        let km = self.medium_samples as usize;
        out.fill(0.0);
        s.contrib.fill(0.0);
        s.contrib_medium.fill(0.0);
        s.tau.fill(1.0);
        let hit = tracer.closest_hit(ray, 0.0, f64::INFINITY);
        let t_s = hit.map_or(f64::INFINITY, |h| h.t);
        s.seg_t.clear();
        s.seg_od.clear();
        s.seg_kt.clear();
        s.seg_alb.clear();
        // The medium along the ray: emission and H^rest scattering in closed form per piece.
        let rest = &self.rest;
        if !self.medium.is_empty() {
            let (tau, ha, hb, od) = (&mut s.tau, &mut s.ha, &mut s.hb, &mut s.od);
            let (seg_t, seg_od, seg_kt, seg_alb) = (&mut s.seg_t, &mut s.seg_od, &mut s.seg_kt, &mut s.seg_alb);
            od.fill(0.0);
            let mut carried_at = (f64::NAN, u32::MAX);
            let carried = &mut carried_at;
            self.medium.walk(ray, 0.0, t_s, |m| {
                seg_t.push([m.t0, m.t1]);
                seg_od.extend_from_slice(od);
                seg_kt.extend_from_slice(m.kt);
                seg_alb.extend_from_slice(m.albedo);
                // Sub-segments in the zone cells, where H^rest is trilinear plus the zone's offset
                // (`Field::zone_offset`). That field is continuous inside a cell, so the exit value
                // of one piece is the entry value of the next one that starts there in the same
                // cell (`carried`: where, and in which cell).
                let mut piece = |t0: f64, t1: f64, cell: Option<u32>| {
                    match cell {
                        Some(c) => {
                            let g = rest.grid.as_ref().expect("cells come from the grid");
                            if *carried == (t0, c) {
                                std::mem::swap(ha, hb);
                            } else {
                                rest.zone_b_at(g, c, ray.at(t0), ha);
                            }
                            rest.zone_b_at(g, c, ray.at(t1), hb);
                            *carried = (t1, c);
                        }
                        None => {
                            ha.fill(0.0);
                            hb.fill(0.0);
                            *carried = (f64::NAN, u32::MAX);
                        }
                    }
                    let d = t1 - t0;
                    for b in 0..nb {
                        let (kt, om) = (m.kt[b], m.albedo[b]);
                        let (wa, wb, t) = linear_segment(kt * d);
                        let em = (1.0 - om) * m.emission[b];
                        out[b] += tau[b] * ((wa + wb) * em + om * (wa * ha[b] + wb * hb[b]));
                        tau[b] *= t;
                        od[b] += kt * d;
                    }
                };
                match rest.grid.as_ref() {
                    Some(g) => {
                        let mut last = m.t0;
                        g.walk(ray, m.t0, m.t1, |z| {
                            if z.t0 > last {
                                piece(last, z.t0, None);
                            }
                            let c = (rest.cell_zone[z.cell as usize] != VACUUM).then_some(z.cell);
                            piece(z.t0, z.t1, c);
                            last = z.t1;
                            true
                        });
                        if m.t1 > last {
                            piece(last, m.t1, None);
                        }
                    }
                    None => piece(m.t0, m.t1, None),
                }
                tau.iter().any(|&t| t > 1e-12)
            });
        }
        let lights = !self.lights.is_empty();
        // Single scattering of the direct light along the ray: equiangular distances.
        if lights && !s.seg_t.is_empty() && s.seg_alb.iter().any(|&a| a > 0.0) {
            let (ta, tb) = (s.seg_t[0][0], s.seg_t[s.seg_t.len() - 1][1]);
            if tb > ta {
                for l in 0..km {
                    let idx = base + l as u32;
                    let (j, u1) = self.lights.choose(smp.get(idx, 2));
                    // Equiangular about the light's centre; the light point from x_t.
                    let c = self.lights.centre[j];
                    let delta = (c - ray.origin).dot(ray.dir);
                    let dd = (ray.origin + ray.dir * delta - c).length().max(1e-9 * self.eps.max(1e-300));
                    let (th_a, th_b) = (((ta - delta) / dd).atan(), ((tb - delta) / dd).atan());
                    if !(th_b > th_a) {
                        continue;
                    }
                    let t = delta + dd * (th_a + smp.get(idx, 4) * (th_b - th_a)).tan();
                    if !(t > ta && t < tb) {
                        continue;
                    }
                    // The segment holding t.
                    let si = s.seg_t.partition_point(|st| st[1] <= t);
                    if si >= s.seg_t.len() || s.seg_t[si][0] > t {
                        continue;
                    }
                    let x = ray.at(t);
                    let Some((y, w)) = self.lights.sample_from(j, x, u1, smp.get(idx, 3)) else { continue };
                    if !self.shadow(tracer, x, y, u32::MAX, &mut s.hs) {
                        continue;
                    }
                    // H_d = E / (4 pi) int tau d omega; 1 / pdf(t) = (th_b - th_a)(D^2 + s^2) / D;
                    // the light was chosen with probability P_j / P = pdf_area A.
                    let st = t - delta;
                    let geo = w * (th_b - th_a) * (dd * dd + st * st) / dd / (4.0 * PI * self.lights.pdf_area[j] * self.lights.area[j]);
                    let t0 = s.seg_t[si][0];
                    for b in 0..nb {
                        let kt = s.seg_kt[si * nb + b];
                        let ks = kt * s.seg_alb[si * nb + b];
                        if ks <= 0.0 {
                            continue;
                        }
                        let tau_cam = (-(s.seg_od[si * nb + b] + kt * (t - t0))).exp();
                        let v = tau_cam * ks * self.lights.emission[j * nb + b] * s.hs[b] * geo;
                        s.contrib_medium[l * nb + b] += v;
                    }
                }
            }
        }
        // The surface, seen through the medium; back faces of one-sided patches are black.
        if let Some(h) = hit.filter(|h| h.front) {
            let p = h.patch as usize;
            let x = ray.at(h.t);
            let n = self.normal[p];
            rest.surface_b(h.patch, &h.weights, &mut s.hs);
            for b in 0..nb {
                let rho = self.reflectance[p * nb + b];
                out[b] += s.tau[b] * (self.emission[p * nb + b] + rho * s.hs[b]);
            }
            if lights && self.reflectance[p * nb..(p + 1) * nb].iter().any(|&r| r > 0.0) {
                let xo = x + n * self.eps;
                for l in 0..k {
                    let idx = base + l as u32;
                    let (j, u1) = self.lights.choose(smp.get(idx, 0));
                    if self.lights.patch[j] == h.patch {
                        continue;
                    }
                    let Some((y, w)) = self.lights.sample_from(j, xo, u1, smp.get(idx, 1)) else { continue };
                    let cos_x = n.dot((y - xo).normalize());
                    if !(cos_x > 0.0) || !self.shadow(tracer, xo, y, h.patch, &mut s.od) {
                        continue;
                    }
                    // E_d = E / pi int cos_x tau d omega.
                    let geo = cos_x * w / (PI * self.lights.pdf_area[j] * self.lights.area[j]);
                    for b in 0..nb {
                        let rho = self.reflectance[p * nb + b];
                        s.contrib[l * nb + b] += s.tau[b] * rho * self.lights.emission[j * nb + b] * s.od[b] * geo;
                    }
                }
            }
        }
        for (b, o) in out.iter_mut().enumerate() {
            let surf: f64 = (0..k).map(|l| s.contrib[l * nb + b]).sum::<f64>() / k as f64;
            let med: f64 = (0..km).map(|l| s.contrib_medium[l * nb + b]).sum::<f64>() / km as f64;
            *o = (*o + surf + med) / PI;
        }
        hit
    }
}

mod baked;
#[cfg(test)]
mod tests;
