//! The bake: the direct light from emitting patches, computed once per solve on a grid finer than
//! the elements and shared by every frame (`docs/model.md` section 7, "The baked render").
//!
//! Surfaces and scattering are diffuse and isotropic, so the direct flux densities of the hybrid
//! render, `E_d(x)` on surfaces and `H_d(x)` in the medium, do not depend on the view. The bake
//! stores them at nodes:
//!
//! - **surfaces**: per patch an `n x n` grid of nodes over the parallelogram (`(n + 1)^2` nodes)
//!   or the triangle (`(n + 1)(n + 2) / 2` nodes), bilinear or linear between them; nodes on an
//!   edge two patches share are the same points with the same samples, so the field is
//!   continuous across them;
//! - **media**: the zone grid with each cell cut into `s^3` cells (never finer than the media's
//!   own voxels), trilinear between the corners of cells that hold a zone.
//!
//! **The estimate at a node.** Per emitting patch `j` the unoccluded integral is closed form:
//! `C_j = int cos_x d omega` (Lambert's polygon formula over the light clipped to the node's
//! hemisphere) on surfaces, `C_j = Omega_j` (the solid angle) in the medium. The unoccluded flux
//! density `U_b = sum_j E_jb C_j / pi` (surfaces; `/ (4 pi)` in the medium) is exact; the samples
//! (lights chosen by `E_j C_j`, directions uniform in their solid angle, one shadow ray each with
//! the medium's transmittance at its own resolution) estimate only the visible, transmitted
//! fraction, as a ratio of two sums over the same samples:
//!
//! ```text
//!   E_d,b = U_b sum_k f_kb tau_kb V_k / sum_k f_kb
//! ```
//!
//! with `f_kb` the sample's unoccluded estimate. Where the light is fully visible through vacuum
//! the bake is the closed form, whatever the sample count; shadow rays only spend their noise where
//! something hides or dims the light.

use crate::field::trilinear_in;
use crate::hybrid::{solid_angle, Lights};
use rayon::prelude::*;
use std::f64::consts::PI;
use zonal_core::sampling::mix64;
use zonal_core::{DVec3, Elements, ZoneGrid, VACUUM};
use zonal_core::sobol::RowSampler;
use zonal_media::fine::FineMedium;
use zonal_trace::Tracer;

pub use zonal_scene::BakeSettings;

/// The input hash of a bake: the elements' (geometry, emitters, media) and the bake settings.
pub fn bake_hash(elements: &zonal_format::InputHash, settings: &BakeSettings) -> zonal_format::InputHash {
    zonal_format::Hasher::new("zonal-bake v1").hash(elements).json(settings).finish()
}

/// A bake read back from its `BAKE` artifact.
impl From<zonal_format::bake::Bake> for Bake {
    fn from(f: zonal_format::bake::Bake) -> Bake {
        let mut patch_offset = Vec::with_capacity(f.patch_nodes.len() + 1);
        let mut acc = 0u64;
        for &n in &f.patch_nodes {
            patch_offset.push(acc);
            acc += n as u64;
        }
        patch_offset.push(acc);
        let grid = f.info.grid.map(|g| ZoneGrid { origin: g.origin, cell: g.cell, dims: g.dims });
        Bake {
            bands: f.artifact.meta().bands.len(),
            patch_subdivisions: f.patch_subdivisions,
            patch_offset,
            surface: f.surface,
            grid,
            medium_subdivisions: f.info.grid.map_or(1, |g| g.subdivisions),
            medium: f.medium,
            medium_nodes: f.info.medium_nodes,
            cell_refined: f.cell_refined,
            refine: f.info.refine.max(1),
            refined_start: refined_starts(&f.refined_levels),
            refined_level: f.refined_levels,
            refined: f.refined,
        }
    }
}

/// The baked direct light.
#[derive(Clone, Debug, PartialEq)]
pub struct Bake {
    /// Bands.
    pub bands: usize,
    /// Per patch: node cells per edge (0: no nodes, the patch reflects nothing).
    pub patch_subdivisions: Vec<u32>,
    /// Per patch: its first node; `patch_offset[P]` is the number of surface nodes.
    pub patch_offset: Vec<u64>,
    /// Per surface node and band: `E_d` (W/m^2).
    pub surface: Vec<f32>,
    /// The bake grid (the zone grid subdivided), if the scene has zones.
    pub grid: Option<ZoneGrid>,
    /// Bake cells per zone edge.
    pub medium_subdivisions: u32,
    /// Per bake-grid corner and band: `H_d` (W/m^2); 0 at corners of no zone's cell.
    pub medium: Vec<f32>,
    /// Medium nodes computed (corners of a cell that holds a zone, cell centres for the test,
    /// and the nodes of refined cells).
    pub medium_nodes: u64,
    /// Per bake cell: its refined node block in `refined`, or [`NOT_REFINED`].
    pub cell_refined: Vec<u32>,
    /// The largest number of sub-cells per edge of a refined cell (`discretisation.bake.refine`).
    pub refine: u32,
    /// Per refined cell: its sub-cells per edge `r` (2 to `refine`).
    pub refined_level: Vec<u32>,
    /// Per refined cell: its first node in `refined`; one more entry, the total.
    pub refined_start: Vec<u64>,
    /// Per refined cell: `(r + 1)^3` nodes (x fastest) and band: `H_d` (W/m^2).
    pub refined: Vec<f32>,
}

/// A bake cell that is not refined.
pub const NOT_REFINED: u32 = u32::MAX;


/// A bake cell is refined when `H_d` at its centre differs from the mean of its corners by more
/// than this fraction of their mean (plus [`REFINE_FLOOR`] of the mean over the medium's nodes).
pub const REFINE_TOLERANCE: f64 = 0.05;

/// Refined nodes allowed: this many times the grid's corners in zones, plus 64 cells at the
/// finest level; beyond that the smallest misses stay unrefined.
pub const REFINE_NODES_PER_CORNER: usize = 8;

/// Per refined cell's level `r`, its first node (`(r + 1)^3` each) and, last, the total.
pub fn refined_starts(levels: &[u32]) -> Vec<u64> {
    let mut out = Vec::with_capacity(levels.len() + 1);
    let mut acc = 0u64;
    for &r in levels {
        out.push(acc);
        acc += (r as u64 + 1).pow(3);
    }
    out.push(acc);
    out
}

/// The absolute part of the refinement test, as a fraction of the mean `H_d` of the medium nodes.
pub const REFINE_FLOOR: f64 = 1e-2;

/// Nodes of a patch with `corners` corners at `n` cells per edge.
pub fn node_count(corners: usize, n: u32) -> u64 {
    let n = n as u64;
    if n == 0 {
        0
    } else if corners == 4 {
        (n + 1) * (n + 1)
    } else {
        (n + 1) * (n + 2) / 2
    }
}

/// Index of triangle node `(a, b)` (`a + b <= n`) in row-major order of `b`.
#[inline]
fn tri_index(n: u32, a: u32, b: u32) -> usize {
    let (n, a, b) = (n as usize, a as usize, b as usize);
    b * (n + 1) - b * (b.saturating_sub(1)) / 2 + a
}

/// The sampler key of a node: its position to `1e-9` of the scene's size and its normal, so that
/// the nodes two patches share draw the same samples.
fn node_key(p: DVec3, n: DVec3, scale: f64) -> u64 {
    let q = |x: f64| (x / scale).round() as i64 as u64;
    let qn = |x: f64| (x * 1e6).round() as i64 as u64;
    let mut h = mix64(q(p.x) ^ 0x6261_6b65);
    h = mix64(h ^ q(p.y));
    h = mix64(h ^ q(p.z));
    h = mix64(h ^ qn(n.x));
    h = mix64(h ^ qn(n.y));
    mix64(h ^ qn(n.z))
}

/// The polygon of light `j` (3 or 4 corners, counter-clockwise seen from its front).
fn light_polygon(lights: &Lights, j: usize) -> ([DVec3; 4], usize) {
    let (tris, count) = &lights.tris[j];
    if *count == 2 {
        ([tris[0][0], tris[0][1], tris[0][2], tris[1][2]], 4)
    } else {
        ([tris[0][0], tris[0][1], tris[0][2], tris[0][2]], 3)
    }
}

/// `int cos_x d omega` over the polygon `poly` seen from `x` with normal `n`, clipped to the
/// hemisphere `n . (y - x) > 0` (Lambert's formula: `1/2 |sum_k theta_k n . u_k|` over the edges,
/// `u_k` the unit normal of the plane through `x` and edge `k`).
pub fn projected_solid_angle(x: DVec3, n: DVec3, poly: &[DVec3]) -> f64 {
    // Sutherland-Hodgman against the tangent plane (at most 5 corners after one cut of a quad).
    let mut clipped = [DVec3::ZERO; 8];
    let mut m = 0;
    let k = poly.len();
    for i in 0..k {
        let (a, b) = (poly[i] - x, poly[(i + 1) % k] - x);
        let (da, db) = (n.dot(a), n.dot(b));
        if da > 0.0 {
            clipped[m] = a;
            m += 1;
        }
        if (da > 0.0) != (db > 0.0) {
            let t = da / (da - db);
            clipped[m] = a + (b - a) * t;
            m += 1;
        }
    }
    if m < 3 {
        return 0.0;
    }
    let mut sum = 0.0;
    for i in 0..m {
        let (a, b) = (clipped[i].normalize(), clipped[(i + 1) % m].normalize());
        let c = a.cross(b);
        let s = c.length();
        if s > 0.0 {
            let theta = s.atan2(a.dot(b));
            sum += theta * n.dot(c / s);
        }
    }
    0.5 * sum.abs()
}

/// What a node sees of each light before occlusion: `(light, C_j, importance)`.
struct NodeLights {
    list: Vec<(usize, f64)>,
    cdf: Vec<f64>,
}

impl NodeLights {
    fn new() -> Self {
        NodeLights { list: vec![], cdf: vec![] }
    }

    /// Fills the list for a node at `x`; `n` is `Some(normal)` on a surface. Returns the
    /// unoccluded flux density per band into `u`.
    fn gather(&mut self, lights: &Lights, x: DVec3, n: Option<DVec3>, skip_patch: u32, u: &mut [f64]) {
        let nb = u.len();
        self.list.clear();
        self.cdf.clear();
        u.fill(0.0);
        let mut acc = 0.0;
        for j in 0..lights.len() {
            if lights.patch[j] == skip_patch {
                continue;
            }
            let (poly, k) = light_polygon(lights, j);
            let ln = lights.normal[j];
            if !(ln.dot(x - poly[0]) > 0.0) {
                continue;
            }
            let c = match n {
                Some(n) => projected_solid_angle(x, n, &poly[..k]) / PI,
                None => {
                    let d: Vec<DVec3> = poly[..k].iter().map(|&p| (p - x).normalize()).collect();
                    let mut om = solid_angle(d[0], d[1], d[2]);
                    if k == 4 {
                        om += solid_angle(d[0], d[2], d[3]);
                    }
                    om / (4.0 * PI)
                }
            };
            if !(c > 0.0) {
                continue;
            }
            let e = &lights.emission[j * nb..(j + 1) * nb];
            let mut w = 0.0;
            for b in 0..nb {
                u[b] += e[b] * c;
                w += e[b] * c;
            }
            if w > 0.0 {
                acc += w;
                self.list.push((j, w));
                self.cdf.push(acc);
            }
        }
        if acc > 0.0 {
            for c in self.cdf.iter_mut() {
                *c /= acc;
            }
            if let Some(l) = self.cdf.last_mut() {
                *l = 1.0;
            }
        }
    }

    /// Picks a light by importance from `u1`: `(light, probability, rescaled u1)`.
    fn choose(&self, u1: f64) -> (usize, f64, f64) {
        let i = self.cdf.partition_point(|&c| c <= u1).min(self.list.len() - 1);
        let lo = if i == 0 { 0.0 } else { self.cdf[i - 1] };
        let p = self.cdf[i] - lo;
        (self.list[i].0, p, ((u1 - lo) / p).clamp(0.0, 1.0 - f64::EPSILON))
    }
}

/// Times a patch's node cells per edge may double where the bake's own test finds them too coarse.
pub const SURFACE_REFINE_STEPS: u32 = 2;

/// The surface test's tolerance as a fraction of `refine_tolerance`: a surface shows its
/// interpolation error directly, the medium only integrated along the ray.
pub const SURFACE_TOLERANCE: f64 = 0.4;

/// The node values (band-fastest) of a patch with corners `c` at `n` cells per edge, `at(x)`
/// giving the value at a point (the node order of [`Bake`]'s documentation).
fn patch_nodes(c: &[DVec3], n: u32, nb: usize, mut at: impl FnMut(DVec3) -> Vec<f64>) -> Vec<f32> {
    let mut out = vec![0f32; node_count(c.len(), n) as usize * nb];
    let nf = n as f64;
    let mut put = |idx: usize, x: DVec3| {
        for (o, v) in out[idx * nb..(idx + 1) * nb].iter_mut().zip(at(x)) {
            *o = v as f32;
        }
    };
    if c.len() == 4 {
        for b in 0..=n {
            for a in 0..=n {
                let (u, v) = (a as f64 / nf, b as f64 / nf);
                put((a + (n + 1) * b) as usize, c[0] * ((1.0 - u) * (1.0 - v)) + c[1] * (u * (1.0 - v)) + c[2] * (u * v) + c[3] * ((1.0 - u) * v));
            }
        }
    } else {
        for b in 0..=n {
            for a in 0..=(n - b) {
                let (u, v) = (a as f64 / nf, b as f64 / nf);
                put(tri_index(n, a, b), c[0] * (1.0 - u - v) + c[1] * u + c[2] * v);
            }
        }
    }
    out
}

/// True when the value at the centre of some node cell of the patch differs from the mean of the
/// cell's nodes by more than `tolerance` of their mean (plus 1e-3 of the patch's largest node).
fn patch_misses(c: &[DVec3], n: u32, nb: usize, values: &[f32], tolerance: f64, mut at: impl FnMut(DVec3) -> Vec<f64>) -> bool {
    let sum = |idx: usize| -> f64 { values[idx * nb..(idx + 1) * nb].iter().map(|&v| v as f64).sum() };
    let largest = (0..values.len() / nb.max(1)).map(sum).fold(0.0, f64::max);
    if !(largest > 0.0) {
        return false;
    }
    let nf = n as f64;
    let miss = |centre: DVec3, mean: f64, at: &mut dyn FnMut(DVec3) -> Vec<f64>| {
        let v: f64 = at(centre).iter().sum();
        (v - mean).abs() > tolerance * 0.5 * (v + mean) + 1e-3 * largest
    };
    if c.len() == 4 {
        for b in 0..n {
            for a in 0..n {
                let (u, v) = ((a as f64 + 0.5) / nf, (b as f64 + 0.5) / nf);
                let x = c[0] * ((1.0 - u) * (1.0 - v)) + c[1] * (u * (1.0 - v)) + c[2] * (u * v) + c[3] * ((1.0 - u) * v);
                let i0 = (a + (n + 1) * b) as usize;
                let mean = 0.25 * (sum(i0) + sum(i0 + 1) + sum(i0 + n as usize + 1) + sum(i0 + n as usize + 2));
                if miss(x, mean, &mut at) {
                    return true;
                }
            }
        }
    } else {
        for b in 0..n {
            for a in 0..(n - b) {
                let (u, v) = ((a as f64 + 1.0 / 3.0) / nf, (b as f64 + 1.0 / 3.0) / nf);
                let x = c[0] * (1.0 - u - v) + c[1] * u + c[2] * v;
                let mean = (sum(tri_index(n, a, b)) + sum(tri_index(n, a + 1, b)) + sum(tri_index(n, a, b + 1))) / 3.0;
                if miss(x, mean, &mut at) {
                    return true;
                }
            }
        }
    }
    false
}

/// Everything a node estimate needs.
struct Baker<'a> {
    lights: &'a Lights,
    tracer: &'a Tracer,
    medium: &'a FineMedium,
    eps: f64,
    scale: f64,
    seed: u64,
}

impl Baker<'_> {
    /// The direct flux density at a node into `out`: `E_d` at a surface point `x` of patch `skip`
    /// with normal `n`, or `H_d` at a medium point (`n = None`, `skip = u32::MAX`).
    fn node(&self, x: DVec3, n: Option<DVec3>, skip: u32, samples: u32, nl: &mut NodeLights, s: &mut NodeScratch, out: &mut [f64]) {
        let nb = out.len();
        nl.gather(self.lights, x, n, skip, &mut s.u);
        out.fill(0.0);
        if nl.list.is_empty() {
            return;
        }
        let xo = n.map_or(x, |n| x + n * self.eps);
        let smp = RowSampler::new(self.seed ^ 0x6261_6b65_0000, node_key(x, n.unwrap_or(DVec3::ZERO), self.scale));
        s.num.fill(0.0);
        s.den.fill(0.0);
        for k in 0..samples {
            let (j, p, u1) = nl.choose(smp.get(k, 0));
            let Some((y, w)) = self.lights.sample_from(j, xo, u1, smp.get(k, 1)) else { continue };
            let g = match n {
                Some(n) => {
                    let c = n.dot((y - xo).normalize());
                    if !(c > 0.0) {
                        continue;
                    }
                    c * w / (PI * p)
                }
                None => w / (4.0 * PI * p),
            };
            let visible = crate::hybrid::shadow(self.tracer, self.medium, self.eps, xo, y, skip, &mut s.tau);
            let e = &self.lights.emission[j * nb..(j + 1) * nb];
            for b in 0..nb {
                let f = e[b] * g;
                s.den[b] += f;
                if visible {
                    s.num[b] += f * s.tau[b];
                }
            }
        }
        for b in 0..nb {
            out[b] = if s.den[b] > 0.0 { s.u[b] * s.num[b] / s.den[b] } else { 0.0 };
        }
    }
}

struct NodeScratch {
    u: Vec<f64>,
    num: Vec<f64>,
    den: Vec<f64>,
    tau: Vec<f64>,
}

impl NodeScratch {
    fn new(nb: usize) -> Self {
        NodeScratch { u: vec![0.0; nb], num: vec![0.0; nb], den: vec![0.0; nb], tau: vec![0.0; nb] }
    }
}

/// The bake grid: the zone grid with `s` cells per zone edge, `s` at most the zone edge over the
/// media's finest own voxel (at least 1).
pub fn bake_grid(e: &Elements, medium: &FineMedium, subdivisions: u32) -> Option<(ZoneGrid, u32)> {
    let g = e.grid?;
    let finest = medium.grids().iter().flat_map(|v| v.cell).fold(f64::INFINITY, f64::min);
    let zone = g.cell.iter().copied().fold(f64::INFINITY, f64::min);
    let limit = if finest.is_finite() { (zone / finest * 1.001).floor().max(1.0) as u32 } else { u32::MAX };
    let s = subdivisions.clamp(1, limit.max(1));
    let grid = ZoneGrid { origin: g.origin, cell: [g.cell[0] / s as f64, g.cell[1] / s as f64, g.cell[2] / s as f64], dims: [g.dims[0] * s, g.dims[1] * s, g.dims[2] * s] };
    Some((grid, s))
}

impl Bake {
    /// Bakes the direct light of `e`'s emitting patches through `medium`.
    pub fn compute(e: &Elements, tracer: &Tracer, medium: &FineMedium, settings: &BakeSettings, progress: &(dyn Fn(u64) + Sync)) -> Bake {
        let nb = e.band_count();
        let lights = Lights::new(e);
        let size = e.bounds().map_or(1.0, |(lo, hi)| (hi - lo).length()).max(f64::MIN_POSITIVE);
        let baker = Baker { lights: &lights, tracer, medium, eps: 1e-7 * size, scale: 1e-9 * size, seed: settings.seed };
        let np = e.patch_count();
        // Surfaces: patches that reflect in some band get nodes; a patch whose node cells'
        // centres the corners miss (a penumbra, the falloff under a near light) is baked again at
        // twice the cells per edge, up to SURFACE_REFINE_STEPS times.
        let reflects = |i: usize| e.patch_reflectance[i * nb..(i + 1) * nb].iter().any(|&r| r > 0.0);
        let lit = !lights.is_empty();
        let baked: Vec<(u32, Vec<f32>)> = (0..np)
            .into_par_iter()
            .map_init(
                || (NodeLights::new(), NodeScratch::new(nb)),
                |(nl, sc), i| {
                    if !reflects(i) {
                        progress(1);
                        return (0, vec![]);
                    }
                    let mut n = settings.surface_subdivisions.max(1);
                    let c: Vec<DVec3> = e.patch_corners(i).collect();
                    if !lit {
                        progress(1);
                        return (n, vec![0f32; node_count(c.len(), n) as usize * nb]);
                    }
                    let normal = DVec3::from(e.patch_normal[i]);
                    let mut at = |x: DVec3, sc: &mut NodeScratch| -> Vec<f64> {
                        let mut o = vec![0.0; nb];
                        baker.node(x, Some(normal), i as u32, settings.surface_samples, nl, sc, &mut o);
                        o
                    };
                    let mut steps = 0;
                    loop {
                        let values = patch_nodes(&c, n, nb, |x| at(x, sc));
                        let refine = steps < SURFACE_REFINE_STEPS && patch_misses(&c, n, nb, &values, settings.refine_tolerance * SURFACE_TOLERANCE, |x| at(x, sc));
                        if !refine {
                            progress(1);
                            return (n, values);
                        }
                        n *= 2;
                        steps += 1;
                    }
                },
            )
            .collect();
        let patch_subdivisions: Vec<u32> = baked.iter().map(|b| b.0).collect();
        let mut patch_offset = Vec::with_capacity(np + 1);
        let mut acc = 0u64;
        for b in &baked {
            patch_offset.push(acc);
            acc += (b.1.len() / nb.max(1)) as u64;
        }
        patch_offset.push(acc);
        let mut surface = Vec::with_capacity(acc as usize * nb);
        for b in baked {
            surface.extend_from_slice(&b.1);
        }
        // The medium: corners of bake cells inside a zone.
        let (grid, s) = match bake_grid(e, medium, settings.medium_subdivisions) {
            Some((g, s)) => (Some(g), s),
            None => (None, 1),
        };
        let mut medium_values = vec![];
        let mut medium_nodes = 0u64;
        if let (Some(g), Some(zg)) = (grid, e.grid) {
            let (cx, cy, cz) = (g.dims[0] as usize + 1, g.dims[1] as usize + 1, g.dims[2] as usize + 1);
            medium_values = vec![0f32; cx * cy * cz * nb];
            // A corner is needed when one of its up to eight bake cells lies in a zone.
            let in_zone = |i: i64, j: i64, k: i64| {
                if i < 0 || j < 0 || k < 0 || i >= g.dims[0] as i64 || j >= g.dims[1] as i64 || k >= g.dims[2] as i64 {
                    return false;
                }
                let (zi, zj, zk) = (i as u32 / s, j as u32 / s, k as u32 / s);
                e.cell_zone[zg.linear(zi, zj, zk) as usize] != VACUUM
            };
            let needed = |i: usize, j: usize, k: usize| {
                let (i, j, k) = (i as i64, j as i64, k as i64);
                (0..8).any(|c| in_zone(i - (c & 1), j - ((c >> 1) & 1), k - ((c >> 2) & 1)))
            };
            let origin = DVec3::from(g.origin);
            let cell = DVec3::from(g.cell);
            if lit {
                medium_nodes = medium_values
                    .par_chunks_mut(cx * cy * nb)
                    .enumerate()
                    .map_init(
                        || (NodeLights::new(), NodeScratch::new(nb)),
                        |(nl, sc), (k, slab)| {
                            let mut count = 0u64;
                            let mut o = vec![0.0; nb];
                            for j in 0..cy {
                                for i in 0..cx {
                                    if !needed(i, j, k) {
                                        continue;
                                    }
                                    let x = origin + cell * DVec3::new(i as f64, j as f64, k as f64);
                                    baker.node(x, None, u32::MAX, settings.medium_samples, nl, sc, &mut o);
                                    let base = (i + cx * j) * nb;
                                    for b in 0..nb {
                                        slab[base + b] = o[b] as f32;
                                    }
                                    count += 1;
                                }
                            }
                            progress(1);
                            count
                        },
                    )
                    .sum();
            }
        }
        // Refinement: cells whose centre the corners miss (the light's own plane, the glow next
        // to it) get (REFINE + 1)^3 nodes of their own.
        let mut cell_refined = vec![];
        let mut refined = vec![];
        let mut refined_level = vec![];
        let mut refined_start = vec![0];
        if let (Some(g), Some(zg)) = (grid, e.grid) {
            if medium_nodes > 0 && settings.refine > 1 {
                let (cx, cy) = (g.dims[0] as usize + 1, g.dims[1] as usize + 1);
                let band_sum = |i: usize| -> f64 { medium_values[i * nb..(i + 1) * nb].iter().map(|&v| v as f64).sum() };
                let total: f64 = (0..medium_values.len() / nb).map(band_sum).sum();
                let floor = REFINE_FLOOR * total / medium_nodes as f64;
                let cells = g.cell_count();
                let flagged: Vec<(u32, f64, u32)> = (0..cells as u32)
                    .into_par_iter()
                    .map_init(
                        || (NodeLights::new(), NodeScratch::new(nb), vec![0.0; nb]),
                        |(nl, sc, o), c| {
                            let [i, j, k] = g.coords(c);
                            if e.cell_zone[zg.linear(i / s, j / s, k / s) as usize] == VACUUM {
                                return None;
                            }
                            let mut mean = 0.0;
                            for d in 0..8u32 {
                                let (a, b, cc) = ((i + (d & 1)) as usize, (j + ((d >> 1) & 1)) as usize, (k + ((d >> 2) & 1)) as usize);
                                mean += band_sum(a + cx * (b + cy * cc)) / 8.0;
                            }
                            baker.node(g.cell_center(c), None, u32::MAX, settings.medium_samples, nl, sc, o);
                            let centre: f64 = o.iter().sum();
                            let (miss, allowed) = ((centre - mean).abs(), settings.refine_tolerance * 0.5 * (centre + mean) + floor);
                            // The level that brings the miss within the tolerance where the
                            // field has a kink or a jump (the light's plane, a thick voxel's
                            // shadow), where the error falls only as the cell.
                            let level = ((miss / allowed).ceil().min(1e6) as u32).clamp(2, settings.refine);
                            (miss > allowed).then_some((c, miss, level))
                        },
                    )
                    .flatten()
                    .collect();
                // The worst misses first, within the node budget (ties broken by cell, so the
                // choice is fixed).
                let mut flagged = flagged;
                flagged.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
                let budget = REFINE_NODES_PER_CORNER * medium_nodes as usize + 64 * ((settings.refine + 1) as usize).pow(3);
                let mut used = 0usize;
                flagged.retain(|f| {
                    used += ((f.2 + 1) as usize).pow(3);
                    used <= budget
                });
                flagged.sort_by_key(|f| f.0);
                refined_level = flagged.iter().map(|f| f.2).collect();
                refined_start = refined_starts(&refined_level);
                let flagged: Vec<u32> = flagged.into_iter().map(|f| f.0).collect();
                medium_nodes += (0..cells).filter(|&c| {
                    let [i, j, k] = g.coords(c as u32);
                    e.cell_zone[zg.linear(i / s, j / s, k / s) as usize] != VACUUM
                }).count() as u64;
                cell_refined = vec![NOT_REFINED; cells];
                for (r, &c) in flagged.iter().enumerate() {
                    cell_refined[c as usize] = r as u32;
                }
                refined = vec![0f32; *refined_start.last().unwrap_or(&0) as usize * nb];
                let mut blocks: Vec<(&mut [f32], u32, u32)> = Vec::with_capacity(flagged.len());
                let mut rest = refined.as_mut_slice();
                for (k, &c) in flagged.iter().enumerate() {
                    let (a, b) = rest.split_at_mut((refined_start[k + 1] - refined_start[k]) as usize * nb);
                    blocks.push((a, c, refined_level[k]));
                    rest = b;
                }
                blocks.into_par_iter().for_each_init(
                    || (NodeLights::new(), NodeScratch::new(nb), vec![0.0; nb]),
                    |(nl, sc, o), (block, c, level)| {
                        let lo = g.cell_min(c);
                        let h = DVec3::from(g.cell) / level as f64;
                        let m = level as usize + 1;
                        for kk in 0..m {
                            for jj in 0..m {
                                for ii in 0..m {
                                    let x = lo + h * DVec3::new(ii as f64, jj as f64, kk as f64);
                                    baker.node(x, None, u32::MAX, settings.medium_samples, nl, sc, o);
                                    let base = (ii + m * (jj + m * kk)) * nb;
                                    for b in 0..nb {
                                        block[base + b] = o[b] as f32;
                                    }
                                }
                            }
                        }
                    },
                );
                medium_nodes += *refined_start.last().unwrap_or(&0);
            }
        }
        Bake { bands: nb, patch_subdivisions, patch_offset, surface, grid, medium_subdivisions: s, medium: medium_values, medium_nodes, cell_refined, refine: settings.refine.max(1), refined_level, refined_start, refined }
    }

    /// Sub-cells per edge of bake cell `cell` (1 when it is not refined).
    #[inline]
    pub fn level(&self, cell: u32) -> u32 {
        match self.cell_refined.get(cell as usize) {
            Some(&r) if r != NOT_REFINED => self.refined_level[r as usize],
            _ => 1,
        }
    }

    /// True when bake cell `cell` has nodes of its own.
    #[inline]
    pub fn is_refined(&self, cell: u32) -> bool {
        self.cell_refined.get(cell as usize).is_some_and(|&r| r != NOT_REFINED)
    }

    /// How many progress steps [`Bake::compute`] reports: one per patch and one per grid layer.
    pub fn progress_steps(e: &Elements, medium: &FineMedium, settings: &BakeSettings) -> u64 {
        e.patch_count() as u64 + bake_grid(e, medium, settings.medium_subdivisions).map_or(0, |(g, _)| g.dims[2] as u64 + 1)
    }

    /// `E_d` at the point of `patch` with corner `weights` (as [`zonal_trace::Hit`] gives them)
    /// into `out`.
    #[inline]
    pub fn surface_at(&self, patch: u32, weights: &[f64; 4], out: &mut [f64]) {
        let nb = self.bands;
        let p = patch as usize;
        let n = self.patch_subdivisions[p];
        out.fill(0.0);
        if n == 0 {
            return;
        }
        let base = self.patch_offset[p] as usize;
        let nf = n as f64;
        let mut add = |idx: usize, w: f64| {
            if w != 0.0 {
                for (o, &v) in out.iter_mut().zip(&self.surface[(base + idx) * nb..(base + idx + 1) * nb]) {
                    *o += w * v as f64;
                }
            }
        };
        let quad = self.patch_offset[p + 1] - self.patch_offset[p] == node_count(4, n);
        if quad {
            // Bilinear weights [(1-s)(1-q), s(1-q), s q, (1-s) q].
            let (su, qv) = ((weights[1] + weights[2]).clamp(0.0, 1.0) * nf, (weights[2] + weights[3]).clamp(0.0, 1.0) * nf);
            let (a, b) = ((su.floor() as u32).min(n - 1), (qv.floor() as u32).min(n - 1));
            let (fu, fv) = (su - a as f64, qv - b as f64);
            let row = (n + 1) as usize;
            let i0 = a as usize + row * b as usize;
            add(i0, (1.0 - fu) * (1.0 - fv));
            add(i0 + 1, fu * (1.0 - fv));
            add(i0 + row, (1.0 - fu) * fv);
            add(i0 + row + 1, fu * fv);
        } else {
            let (uu, vv) = (weights[1].clamp(0.0, 1.0) * nf, weights[2].clamp(0.0, 1.0) * nf);
            let a = (uu.floor() as u32).min(n - 1);
            let b = (vv.floor() as u32).min(n - 1 - a.min(n - 1));
            let (fu, fv) = ((uu - a as f64).max(0.0), (vv - b as f64).max(0.0));
            if fu + fv <= 1.0 || a + b + 1 >= n {
                let (fu, fv) = if fu + fv > 1.0 { let s = fu + fv; (fu / s, fv / s) } else { (fu, fv) };
                add(tri_index(n, a, b), 1.0 - fu - fv);
                add(tri_index(n, a + 1, b), fu);
                add(tri_index(n, a, b + 1), fv);
            } else {
                // The upper sub-triangle (a+1, b+1), (a, b+1), (a+1, b).
                let (gu, gv) = (1.0 - fu, 1.0 - fv);
                add(tri_index(n, a + 1, b + 1), 1.0 - gu - gv);
                add(tri_index(n, a, b + 1), gu);
                add(tri_index(n, a + 1, b), gv);
            }
        }
    }

    /// `H_d` at point `p` of bake cell `cell`, trilinear (in its own nodes where it is
    /// refined), into `out`.
    #[inline]
    pub fn medium_at(&self, cell: u32, p: DVec3, out: &mut [f64]) {
        let g = self.grid.as_ref().expect("the bake has a grid");
        let nb = self.bands;
        let f = ((p - g.cell_min(cell)) / DVec3::from(g.cell)).clamp(DVec3::ZERO, DVec3::ONE);
        if self.is_refined(cell) {
            let r = self.cell_refined[cell as usize] as usize;
            let level = self.refined_level[r];
            let m = level as usize + 1;
            let q = f * level as f64;
            let a = [(q.x.floor() as usize).min(m - 2), (q.y.floor() as usize).min(m - 2), (q.z.floor() as usize).min(m - 2)];
            let fr = DVec3::new(q.x - a[0] as f64, q.y - a[1] as f64, q.z - a[2] as f64);
            let block = &self.refined[self.refined_start[r] as usize * nb..self.refined_start[r + 1] as usize * nb];
            trilinear_in(block, m, m, a[0] + m * (a[1] + m * a[2]), fr, out);
            return;
        }
        let c = g.coords(cell);
        let (cx, cy) = (g.dims[0] as usize + 1, g.dims[1] as usize + 1);
        let base = c[0] as usize + cx * (c[1] as usize + cy * c[2] as usize);
        trilinear_in(&self.medium, cx, cy, base, f, out);
    }


    /// The zone cell of bake cell `cell`.
    #[inline]
    pub fn zone_cell(&self, zones: &ZoneGrid, cell: u32) -> u32 {
        let g = self.grid.as_ref().expect("the bake has a grid");
        let c = g.coords(cell);
        let s = self.medium_subdivisions;
        zones.linear(c[0] / s, c[1] / s, c[2] / s)
    }
}

/// A bake cell with no zone in [`SourceCells::slot`].
pub const NO_SOURCE: u32 = u32::MAX;
/// Marks a refined bake cell in [`SourceCells::slot`]; the low bits are its index among the
/// refined cells (the bake's order), whose source is tabulated on its own node lattice.
pub const REFINED_FLAG: u32 = 1 << 31;

/// The scattering source `H^rest + H_d` at the eight corners of every bake cell that holds a zone
/// and is not refined, so that the baked render's march evaluates one trilinear interpolation per
/// point. `H^rest` is trilinear in its zone cell (plus the zone's offset), so its values at the
/// corners of a bake cell inside that zone reproduce it there exactly.
pub struct SourceCells {
    /// Per bake cell: its slot in `corners`, [`NO_SOURCE`], or [`REFINED_FLAG`] with its index
    /// among the refined cells.
    pub slot: Vec<u32>,
    /// Per slot and band: 8 corners (x fastest).
    pub corners: Vec<f32>,
    /// Per slot: its zone's grid cell (the source is continuous between two cells of one zone).
    pub zone: Vec<u32>,
    /// Per refined cell: its level and H^rest + H_d at its nodes, laid out as the bake's
    /// refined nodes (`Bake::refined_start`).
    pub refined_level: Vec<u32>,
    /// See `refined_level`.
    pub refined_start: Vec<u64>,
    /// See `refined_level` (band fastest).
    pub refined: Vec<f32>,
    /// Blocks of 2 x 2 x 2 ordinary cells whose own 8 corners give the source at every node of
    /// their cells to [`COARSE_TOLERANCE`]: a camera ray crosses such a block as one piece.
    pub coarse: Option<CoarseCells>,
}

/// [`SourceCells::coarse`]: the grid of 2 x 2 x 2 bake-cell blocks, per block its slot in
/// `corners` or [`NO_SOURCE`] (cross its cells one by one), per slot and band 8 corners.
#[derive(Clone, Debug)]
pub struct CoarseCells {
    /// The block grid (the bake grid's origin, `factor` times its cell).
    pub grid: ZoneGrid,
    /// Bake cells per block edge.
    pub factor: u32,
    /// Per block: its slot in `corners`, or [`NO_SOURCE`].
    pub slot: Vec<u32>,
    /// Per slot and band: 8 corners (x fastest).
    pub corners: Vec<f32>,
}

/// A block is crossed as one piece where its corners' trilinear interpolation misses no node of
/// its cells by more than this fraction of the block's largest source (per band).
pub const COARSE_TOLERANCE: f64 = 0.005;

/// Trilinear interpolation of 8 corners per band (`c[b * 8 + d]`, x fastest) at fraction `f`.
#[inline]
fn trilinear8(c: &[f32], f: DVec3, out: &mut [f64]) {
    // In f32 like the corners (8 lanes): the image is f32 too.
    let (fx, fy, fz) = (f.x as f32, f.y as f32, f.z as f32);
    let (gx, gy, gz) = (1.0 - fx, 1.0 - fy, 1.0 - fz);
    let w: [f32; 8] = [gx * gy * gz, fx * gy * gz, gx * fy * gz, fx * fy * gz, gx * gy * fz, fx * gy * fz, gx * fy * fz, fx * fy * fz];
    for (o, c) in out.iter_mut().zip(c.chunks_exact(8)) {
        let mut v = [0f32; 8];
        for d in 0..8 {
            v[d] = w[d] * c[d];
        }
        *o = ((v[0] + v[4]) + (v[1] + v[5]) + ((v[2] + v[6]) + (v[3] + v[7]))) as f64;
    }
}

impl CoarseCells {
    /// The blocks of `fine` (slots and corners of the bake grid `g`) that pass the tolerance.
    fn new(g: &ZoneGrid, slot: &[u32], corners: &[f32], nb: usize, factor: u32) -> CoarseCells {
        let grid = ZoneGrid { origin: g.origin, cell: g.cell.map(|c| factor as f64 * c), dims: g.dims.map(|d| d.div_ceil(factor)) };
        let blocks = grid.cell_count();
        let fu = factor as usize;
        let smooth: Vec<Option<Vec<f32>>> = (0..blocks as u32)
            .into_par_iter()
            .map(|b| {
                let [bi, bj, bk] = grid.coords(b);
                let mut fine = vec![0u32; fu * fu * fu];
                for (q, f) in fine.iter_mut().enumerate() {
                    let (i, j, k) = (factor * bi + (q % fu) as u32, factor * bj + ((q / fu) % fu) as u32, factor * bk + (q / (fu * fu)) as u32);
                    if i >= g.dims[0] || j >= g.dims[1] || k >= g.dims[2] {
                        return None;
                    }
                    *f = slot[g.linear(i, j, k) as usize];
                    if *f == NO_SOURCE || *f & REFINED_FLAG != 0 {
                        return None;
                    }
                }
                // Corner d of the block is corner d of the fine cell in that corner.
                let mut own = vec![0f32; 8 * nb];
                for d in 0..8 {
                    let q = (d & 1) * (fu - 1) + fu * (((d >> 1) & 1) * (fu - 1)) + fu * fu * (((d >> 2) & 1) * (fu - 1));
                    for b in 0..nb {
                        own[b * 8 + d] = corners[fine[q] as usize * 8 * nb + b * 8 + d];
                    }
                }
                let (mut want, mut got) = (vec![0.0; nb], vec![0.0; nb]);
                let mut scale = vec![0f64; nb];
                let mut miss = vec![0f64; nb];
                for (q, &f) in fine.iter().enumerate() {
                    let base = DVec3::new((q % fu) as f64, ((q / fu) % fu) as f64, (q / (fu * fu)) as f64);
                    for e in 0..8 {
                        let at = (base + DVec3::new((e & 1) as f64, ((e >> 1) & 1) as f64, ((e >> 2) & 1) as f64)) / factor as f64;
                        for b in 0..nb {
                            want[b] = corners[f as usize * 8 * nb + b * 8 + e] as f64;
                        }
                        trilinear8(&own, at, &mut got);
                        for b in 0..nb {
                            scale[b] = scale[b].max(want[b].abs());
                            miss[b] = miss[b].max((want[b] - got[b]).abs());
                        }
                    }
                }
                miss.iter().zip(&scale).all(|(m, s)| *m <= COARSE_TOLERANCE * s).then_some(own)
            })
            .collect();
        let mut slot = vec![NO_SOURCE; blocks];
        let mut corners = vec![];
        for (b, own) in smooth.into_iter().enumerate() {
            if let Some(own) = own {
                slot[b] = (corners.len() / (8 * nb)) as u32;
                corners.extend(own);
            }
        }
        CoarseCells { grid, factor, slot, corners }
    }

    /// The source at fraction `f` of the block in slot `slot` into `out`.
    #[inline]
    pub fn at(&self, slot: u32, f: DVec3, out: &mut [f64]) {
        let nb = out.len();
        trilinear8(&self.corners[slot as usize * 8 * nb..(slot as usize + 1) * 8 * nb], f, out);
    }
}

impl SourceCells {
    /// The table for `bake` and the remainder field `rest` (its zone grid the bake's base).
    pub fn new(bake: &Bake, rest: &crate::field::Field) -> SourceCells {
        let (Some(g), Some(zg)) = (bake.grid.as_ref(), rest.grid.as_ref()) else {
            return SourceCells { slot: vec![], corners: vec![], zone: vec![], refined_level: vec![], refined_start: vec![], refined: vec![], coarse: None };
        };
        let nb = bake.bands;
        let cells = g.cell_count();
        let mut slot = vec![NO_SOURCE; cells];
        let mut live = vec![];
        for c in 0..cells as u32 {
            let zc = bake.zone_cell(zg, c);
            if rest.cell_zone[zc as usize] == VACUUM {
                continue;
            }
            if bake.is_refined(c) {
                slot[c as usize] = REFINED_FLAG | bake.cell_refined[c as usize];
            } else {
                slot[c as usize] = live.len() as u32;
                live.push(c);
            }
        }
        let mut corners = vec![0f32; live.len() * 8 * nb];
        corners.par_chunks_mut(8 * nb).zip(live.par_iter()).for_each(|(out, &c)| {
            let zc = bake.zone_cell(zg, c);
            let lo = g.cell_min(c);
            let (mut a, mut b) = (vec![0.0; nb], vec![0.0; nb]);
            for d in 0..8usize {
                let p = lo + DVec3::from(g.cell) * DVec3::new((d & 1) as f64, ((d >> 1) & 1) as f64, ((d >> 2) & 1) as f64);
                rest.zone_b_at(zg, zc, p, &mut a);
                // The corner of this cell, exactly: the bake's own node value.
                let f = DVec3::new((d & 1) as f64, ((d >> 1) & 1) as f64, ((d >> 2) & 1) as f64);
                let [i, j, k] = g.coords(c);
                let (cx, cy) = (g.dims[0] as usize + 1, g.dims[1] as usize + 1);
                trilinear_in(&bake.medium, cx, cy, i as usize + cx * (j as usize + cy * k as usize), f, &mut b);
                for q in 0..nb {
                    out[q * 8 + d] = (a[q] + b[q]) as f32;
                }
            }
        });
        let zone = live.iter().map(|&c| bake.zone_cell(zg, c)).collect();
        // (Blocks of 4 x 4 x 4 pass nowhere on cornell-fog at this tolerance: not kept.)
        let coarse = Some(CoarseCells::new(g, &slot, &corners, nb, 2));
        // The refined cells' nodes: the remainder's zone field there plus the bake's H_d.
        let mut refined = vec![0f32; bake.refined.len()];
        let mut owner = vec![0u32; bake.refined_level.len()];
        for (c, &r) in bake.cell_refined.iter().enumerate() {
            if r != NOT_REFINED {
                owner[r as usize] = c as u32;
            }
        }
        let chunks: Vec<&mut [f32]> = {
            let mut rest_of = refined.as_mut_slice();
            let mut v = vec![];
            for r in 0..bake.refined_level.len() {
                let n = (bake.refined_start[r + 1] - bake.refined_start[r]) as usize * nb;
                let (a, b) = rest_of.split_at_mut(n);
                v.push(a);
                rest_of = b;
            }
            v
        };
        chunks.into_par_iter().enumerate().for_each(|(r, out)| {
            let c = owner[r];
            let (level, lo) = (bake.refined_level[r], g.cell_min(c));
            let m = level as usize + 1;
            let zc = bake.zone_cell(zg, c);
            let nodes = &bake.refined[bake.refined_start[r] as usize * nb..bake.refined_start[r + 1] as usize * nb];
            let mut a = vec![0.0; nb];
            for q in 0..m * m * m {
                let (i, j, k) = (q % m, (q / m) % m, q / (m * m));
                let p = lo + DVec3::from(g.cell) * DVec3::new(i as f64, j as f64, k as f64) / level as f64;
                rest.zone_b_at(zg, zc, p, &mut a);
                for b in 0..nb {
                    out[q * nb + b] = (a[b] + nodes[q * nb + b] as f64) as f32;
                }
            }
        });
        SourceCells { slot, corners, zone, refined_level: bake.refined_level.clone(), refined_start: bake.refined_start.clone(), refined, coarse }
    }

    /// The source at fraction `f` of refined cell `r` (the low bits of its slot) into `out`.
    #[inline]
    pub fn refined_at(&self, r: usize, f: DVec3, out: &mut [f64]) {
        let nb = out.len();
        let level = self.refined_level[r];
        let m = level as usize + 1;
        let q = f * level as f64;
        let a = [(q.x as usize).min(m - 2), (q.y as usize).min(m - 2), (q.z as usize).min(m - 2)];
        let fr = DVec3::new(q.x - a[0] as f64, q.y - a[1] as f64, q.z - a[2] as f64);
        let block = &self.refined[self.refined_start[r] as usize * nb..self.refined_start[r + 1] as usize * nb];
        trilinear_in(block, m, m, a[0] + m * (a[1] + m * a[2]), fr, out);
    }

    /// The source at fraction `f` of the cell in slot `slot` into `out`.
    #[inline]
    pub fn at(&self, slot: u32, f: DVec3, out: &mut [f64]) {
        let nb = out.len();
        trilinear8(&self.corners[slot as usize * 8 * nb..(slot as usize + 1) * 8 * nb], f, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::add_quad;
    use zonal_formfactor::analytic::{gauss_legendre, point_to_parallel_rectangle};

    const E_L: f64 = 5.0;
    const H: f64 = 0.7;

    /// A receiver plane (the unit square in z = 0, 4 x 4 patches, facing +z) under a square light
    /// [0.3, 0.7]^2 at z = H facing down, one band.
    fn light_over_plane() -> Elements {
        let mut e = Elements { bands: vec!["L".into()], ..Default::default() };
        add_quad(&mut e, DVec3::ZERO, DVec3::X, DVec3::Y, 4, 4, 0, &[0.6], &[0.0]);
        add_quad(&mut e, DVec3::new(0.3, 0.3, H), DVec3::new(0.0, 0.4, 0.0), DVec3::new(0.4, 0.0, 0.0), 2, 2, 1, &[0.0], &[E_L]);
        e
    }

    /// The hit weights of point `(x, y)` on patch `p` of the 4 x 4 receiver.
    fn weights_at(x: f64, y: f64) -> (u32, [f64; 4]) {
        let (i, j) = (((x * 4.0).floor() as u32).min(3), ((y * 4.0).floor() as u32).min(3));
        let (s, q) = (x * 4.0 - i as f64, y * 4.0 - j as f64);
        (i + 4 * j, [(1.0 - s) * (1.0 - q), s * (1.0 - q), s * q, (1.0 - s) * q])
    }

    /// In vacuum with nothing in the way the bake is the closed form at every node, whatever the
    /// sample count (the ratio estimator's samples cancel): at the nodes to the f32 the bake
    /// stores (1.2e-7 relative); between nodes the bilinear interpolation of the smooth field, 1e-2
    /// (measured 6.4e-3 at 4 cells per 0.25 m edge; no patch misses enough to be refined).
    #[test]
    fn unoccluded_light_in_vacuum_is_the_closed_form() {
        let e = light_over_plane();
        let tracer = Tracer::new(&e);
        let settings = BakeSettings { surface_samples: 3, ..Default::default() };
        let bake = Bake::compute(&e, &tracer, &FineMedium::empty(1), &settings, &|_| {});
        assert_eq!(bake.patch_subdivisions[16..], [0, 0, 0, 0], "the light reflects nothing: no nodes");
        let want = |x: f64, y: f64| E_L * point_to_parallel_rectangle(0.3 - x, 0.7 - x, 0.3 - y, 0.7 - y, H);
        let (mut at_nodes, mut between) = (0.0f64, 0.0f64);
        for k in 0..=16 {
            for l in 0..=16 {
                let (x, y) = (k as f64 / 16.0, l as f64 / 16.0);
                let (p, w) = weights_at(x, y);
                let mut out = [0.0];
                bake.surface_at(p, &w, &mut out);
                at_nodes = at_nodes.max((out[0] / want(x, y) - 1.0).abs());
                let (x, y) = (x.min(0.99) + 1.0 / 32.0, y.min(0.99) + 1.0 / 32.0);
                let (p, w) = weights_at(x.min(0.999), y.min(0.999));
                bake.surface_at(p, &w, &mut out);
                between = between.max((out[0] / want(x.min(0.999), y.min(0.999)) - 1.0).abs());
            }
        }
        eprintln!("at nodes {at_nodes:.1e}, between nodes {between:.1e}");
        assert!(at_nodes < 1.2e-7, "{at_nodes}");
        assert!(between < 1e-2, "{between}");
    }

    /// One 1 m patch under the light: 4 cells per edge miss the falloff (8.2e-2 at worst between
    /// the nodes), so the patch is baked again at 8 and 16 cells: within 1e-2 everywhere on it
    /// (measured 6.1e-3, at the far corners where the light is weakest).
    #[test]
    fn a_coarse_patch_is_refined_where_its_nodes_miss() {
        let mut e = Elements { bands: vec!["L".into()], ..Default::default() };
        add_quad(&mut e, DVec3::ZERO, DVec3::X, DVec3::Y, 1, 1, 0, &[0.6], &[0.0]);
        add_quad(&mut e, DVec3::new(0.3, 0.3, H), DVec3::new(0.0, 0.4, 0.0), DVec3::new(0.4, 0.0, 0.0), 2, 2, 1, &[0.0], &[E_L]);
        let tracer = Tracer::new(&e);
        let want = |x: f64, y: f64| E_L * point_to_parallel_rectangle(0.3 - x, 0.7 - x, 0.3 - y, 0.7 - y, H);
        let worst = |settings: &BakeSettings| {
            let bake = Bake::compute(&e, &tracer, &FineMedium::empty(1), settings, &|_| {});
            let mut worst = 0.0f64;
            for k in 0..40 {
                for l in 0..40 {
                    let (x, y) = ((k as f64 + 0.5) / 40.0, (l as f64 + 0.5) / 40.0);
                    let mut out = [0.0];
                    bake.surface_at(0, &[(1.0 - x) * (1.0 - y), x * (1.0 - y), x * y, (1.0 - x) * y], &mut out);
                    worst = worst.max((out[0] / want(x, y) - 1.0).abs());
                }
            }
            (worst, bake.patch_subdivisions[0])
        };
        let (coarse, _) = worst(&BakeSettings { surface_samples: 4, refine_tolerance: 1e9, ..Default::default() });
        let (fine, n) = worst(&BakeSettings { surface_samples: 4, ..Default::default() });
        eprintln!("4 cells: {coarse:.1e}; refined to {n}: {fine:.1e}");
        assert!(coarse > 1e-2, "{coarse}");
        assert_eq!(n, 16);
        assert!(fine < 1e-2, "{fine}");
    }

    /// Through an absorbing slab (Kt = 1.7) between the light and the plane, against 48 x 48
    /// Gauss-Legendre points: the transmittance varies across the light, so the samples matter
    /// (the error falls with their number: 2.1e-3 at 256, 3.7e-5 at 4096): 1024 per node, 5e-4
    /// relative; and a medium node's `H_d` against its own quadrature, 5e-4.
    #[test]
    fn light_through_an_absorbing_medium_matches_quadrature() {
        let mut e = light_over_plane();
        let kt = 1.7;
        crate::synthetic::add_medium(&mut e, [4, 4, 4], [0.0, 0.0, 0.0], [0.25, 0.25, H / 4.0], kt);
        let medium = FineMedium::from_boxes(1, vec![([0.0, 0.0, 0.0], [1.0, 1.0, H], vec![kt], vec![0.0], vec![0.0])]);
        let tracer = Tracer::new(&e);
        let settings = BakeSettings { surface_samples: 1024, medium_samples: 1024, refine: 1, ..Default::default() };
        let bake = Bake::compute(&e, &tracer, &medium, &settings, &|_| {});
        let rule = gauss_legendre(48);
        let quad = |p: DVec3, surface: bool| {
            let mut s = 0.0;
            for (&u, &wu) in rule.0.iter().zip(&rule.1) {
                for (&v, &wv) in rule.0.iter().zip(&rule.1) {
                    let y = DVec3::new(0.5 + 0.2 * v, 0.5 + 0.2 * u, H);
                    let d = y - p;
                    let r2 = d.length_squared();
                    let r = r2.sqrt();
                    let cos_l = d.z / r;
                    let f = if surface { cos_l * cos_l / (PI * r2) } else { cos_l / (4.0 * PI * r2) };
                    s += wu * wv * 0.04 * E_L * f * (-kt * r).exp();
                }
            }
            s
        };
        let mut worst = 0.0f64;
        for &(x, y) in &[(0.5f64, 0.5f64), (0.25, 0.75), (1.0, 0.0), (0.75, 0.5)] {
            let (p, w) = weights_at(x.min(0.999999), y);
            let mut out = [0.0];
            bake.surface_at(p, &w, &mut out);
            let err = (out[0] / quad(DVec3::new(x, y, 0.0), true) - 1.0).abs();
            eprintln!("({x}, {y}): {err:.1e}");
            worst = worst.max(err);
        }
        eprintln!("surface nodes through the slab: {worst:.1e}");
        assert!(worst < 5e-4, "{worst}");
        // A medium node: the corner (2, 2, 2) of the bake grid (s = 2: cells of 0.125 x 0.125 x H/8).
        let g = bake.grid.unwrap();
        let cell = g.linear(2, 2, 2);
        let p = g.cell_min(cell);
        let mut out = [0.0];
        bake.medium_at(cell, p, &mut out);
        let m = (out[0] / quad(p, false) - 1.0).abs();
        eprintln!("medium node: {m:.1e}");
        assert!(m < 5e-4, "{m}");
    }

    /// A node shared by two patches has one value (the same point draws the same samples), so the
    /// baked field is continuous across patch edges, and a bake is the same on every run.
    #[test]
    fn shared_nodes_agree_and_the_bake_is_deterministic() {
        let mut e = light_over_plane();
        // A blocker between the light and the plane: a penumbra crosses the patch edges.
        add_quad(&mut e, DVec3::new(0.2, 0.45, 0.35), DVec3::new(0.5, 0.0, 0.0), DVec3::new(0.0, 0.1, 0.0), 1, 1, 2, &[0.5], &[0.0]);
        let tracer = Tracer::new(&e);
        // One level everywhere (no refinement: a refined patch meets its neighbours within the
        // tolerance, not exactly).
        let settings = BakeSettings { surface_samples: 16, refine_tolerance: 1e9, ..Default::default() };
        let a = Bake::compute(&e, &tracer, &FineMedium::empty(1), &settings, &|_| {});
        let b = Bake::compute(&e, &tracer, &FineMedium::empty(1), &settings, &|_| {});
        assert_eq!(a, b);
        // Along the edge x = 0.5 between patches 1 (left) and 2 (right) of each row.
        let mut checked = 0;
        for l in 0..=40 {
            let y = (l as f64 / 40.0).min(0.999);
            let j = ((y * 4.0).floor() as u32).min(3);
            let q = y * 4.0 - j as f64;
            let (mut left, mut right) = ([0.0], [0.0]);
            a.surface_at(1 + 4 * j, &[0.0, 1.0 - q, q, 0.0], &mut left);
            a.surface_at(2 + 4 * j, &[1.0 - q, 0.0, 0.0, q], &mut right);
            assert!((left[0] - right[0]).abs() <= 1e-6 * left[0].abs().max(1e-12), "y = {y}: {} vs {}", left[0], right[0]);
            checked += (left[0] > 0.0) as u32;
        }
        assert!(checked > 30);
    }
}
