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

/// The bake's direct-light estimate at surface points, for use outside the bake (the light-driven
/// patch refinement of [`crate::refine`]): the same closed form and shadow-ray ratio as a node.
pub struct DirectProbe<'a> {
    lights: Lights,
    tracer: &'a Tracer,
    medium: &'a FineMedium,
    eps: f64,
    scale: f64,
}

/// Per-thread scratch of a [`DirectProbe`].
pub struct ProbeScratch {
    nl: NodeLights,
    s: NodeScratch,
}

impl<'a> DirectProbe<'a> {
    /// The emitting patches of `e`, seen through `tracer` (built over `e`'s patches) and `medium`.
    pub fn new(e: &Elements, tracer: &'a Tracer, medium: &'a FineMedium) -> DirectProbe<'a> {
        let size = e.bounds().map_or(1.0, |(lo, hi)| (hi - lo).length()).max(f64::MIN_POSITIVE);
        DirectProbe { lights: Lights::new(e), tracer, medium, eps: 1e-7 * size, scale: 1e-9 * size }
    }

    /// Number of emitting patches.
    pub fn light_count(&self) -> usize {
        self.lights.len()
    }

    /// A scratch for one thread and `nb` bands.
    pub fn scratch(nb: usize) -> ProbeScratch {
        ProbeScratch { nl: NodeLights::new(), s: NodeScratch::new(nb) }
    }

    /// The direct flux density `E_d` per band into `out` at `x` on patch `skip` (of the elements
    /// the tracer was built over) with normal `n`, from `samples` shadow rays (deterministic for
    /// a point).
    pub fn surface(&self, x: DVec3, n: DVec3, skip: u32, samples: u32, sc: &mut ProbeScratch, out: &mut [f64]) {
        let baker = Baker { lights: &self.lights, tracer: self.tracer, medium: self.medium, eps: self.eps, scale: self.scale, seed: 0x7265_6669 };
        baker.node(x, Some(n), skip, samples, &mut sc.nl, &mut sc.s, out);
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

mod source;
pub use source::*;
#[cfg(test)]
mod tests;
