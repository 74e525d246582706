//! Radiance along camera rays (`docs/model.md` section 4) and whole frames.
//!
//! For a ray from the eye with first opaque hit at `t_s` (infinity when it escapes):
//!
//! ```text
//!   L = tau(0, t_s) B_s / pi  +  sum over zone segments [t_a, t_b] of tau(0, t_a) I_k / pi
//! ```
//!
//! with `I_k` the closed-form segment integral of [`crate::integrate`] (constant B in flat mode,
//! linear B in smooth mode, seed eq. 33). A ray that escapes sees black (no environment); the
//! back face of a one-sided patch is black (`B_s = 0`), though the medium in front of it still
//! shows. A two-sided surface is two coincident patches with opposite normals: when the first
//! hit is a back face, a coincident front face found at the same distance is taken instead.

use crate::camera::PinholeCamera;
use crate::bake::Bake;
use crate::field::Field;
use crate::integrate::{flat_segment, linear_segment};
use crate::hybrid::{Hybrid, HybridScratch};
use crate::RenderError;
use rayon::prelude::*;
use std::f64::consts::{FRAC_1_PI, PI};
use zonal_core::sobol::RowSampler;
use zonal_media::fine::FineMedium;
use zonal_core::{Elements, Ray, VACUUM};
use zonal_scene::{Camera, RenderMode};
use zonal_trace::{Hit, Tracer};

pub use zonal_image::Frame;

/// Per-ray working storage (one per band), reused across the rays of a row.
struct Scratch {
    tau: Vec<f64>,
    ba: Vec<f64>,
    bb: Vec<f64>,
    bs: Vec<f64>,
}

impl Scratch {
    fn new(nb: usize) -> Scratch {
        Scratch { tau: vec![0.0; nb], ba: vec![0.0; nb], bb: vec![0.0; nb], bs: vec![0.0; nb] }
    }
}

/// How many samples a pixel gets: the sampling half of the scene's
/// [`zonal_scene::RenderSettings`] (`From` takes them from there; `mode` and `png_exposure` are
/// given separately), or set by hand in tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sampling {
    /// n x n stratified camera samples per pixel.
    pub samples_per_axis: u32,
    /// Pixels whose samples see different surfaces are sampled again with m x m (0: off).
    pub edge_samples_per_axis: u32,
    /// Hybrid mode: light samples per camera sample at the surface hit.
    pub light_samples: u32,
    /// Hybrid mode: light samples (with equiangular distances) per camera sample in a medium.
    pub medium_samples: u32,
    /// Hybrid mode: the seed of the light samples.
    pub seed: u64,
    /// Baked mode: pixels that differ from a neighbour by more than this fraction are sampled
    /// again like edges (infinite: off).
    pub contrast: f64,
}

impl From<&zonal_scene::RenderSettings> for Sampling {
    fn from(s: &zonal_scene::RenderSettings) -> Self {
        Sampling { samples_per_axis: s.samples(), edge_samples_per_axis: s.edge_samples_per_axis, light_samples: s.light_samples, medium_samples: s.medium_samples, seed: s.seed, contrast: s.contrast_threshold }
    }
}

impl Sampling {
    /// `n x n` samples, no edge refinement, one light sample.
    pub fn uniform(samples_per_axis: u32) -> Self {
        Sampling { samples_per_axis, edge_samples_per_axis: 0, light_samples: 1, medium_samples: 1, seed: 0, contrast: f64::INFINITY }
    }
}

/// A rendered frame with what it cost and how noisy it is.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// The image.
    pub frame: Frame,
    /// Hybrid mode: the standard error of each pixel's stochastic part (same layout).
    pub stderr: Option<Frame>,
    /// Camera rays cast.
    pub camera_rays: u64,
    /// Pixels sampled again for an edge.
    pub edge_pixels: u64,
    /// Of those, the ones sampled with all `edge_samples_per_axis^2` (the rest got
    /// [`low_contrast_samples`]).
    pub full_edge_pixels: u64,
}

/// The id of what a camera sample saw: the scene surface hit, or [`MISS`].
const MISS: u32 = u32::MAX;
/// The id of a pixel whose samples saw different things.
const MIXED: u32 = u32::MAX - 2;

/// Everything that does not depend on the camera: the BVH and the radiosity field. Build it once
/// per run and render any number of frames with it.
pub struct Renderer {
    tracer: Tracer,
    field: Field,
    hybrid: Option<Hybrid>,
    sampling: Sampling,
    patch_surface: Vec<u32>,
}

impl Renderer {
    /// Prepares rendering of `e` with one radiosity vector `[P + Z]` per band, in `flat` or
    /// `smooth` mode (the hybrid mode needs more: [`Renderer::hybrid`]).
    pub fn new(e: &Elements, radiosity: &[Vec<f64>], mode: RenderMode, samples_per_axis: u32) -> Result<Renderer, RenderError> {
        Self::with_sampling(e, radiosity, mode, Sampling::uniform(samples_per_axis))
    }

    /// [`Renderer::new`] with edge refinement.
    pub fn with_sampling(e: &Elements, radiosity: &[Vec<f64>], mode: RenderMode, sampling: Sampling) -> Result<Renderer, RenderError> {
        if sampling.samples_per_axis == 0 || sampling.light_samples == 0 || sampling.medium_samples == 0 {
            return Err(RenderError::Input("samples_per_axis, light_samples and medium_samples must be at least 1".into()));
        }
        if matches!(mode, RenderMode::Hybrid | RenderMode::Baked) {
            return Err(RenderError::Input("the hybrid mode needs the incident flux densities: use Renderer::hybrid".into()));
        }
        let field = Field::new(e, radiosity, mode)?;
        Ok(Renderer { tracer: Tracer::new(e), field, hybrid: None, sampling, patch_surface: e.patch_surface.clone() })
    }

    /// Prepares the hybrid mode: `radiosity` and `rest` (`H - H^(1)`, see [`crate::hybrid`]) one
    /// vector `[P + Z]` per band, the media at their own resolution.
    pub fn hybrid(e: &Elements, radiosity: &[Vec<f64>], rest: &[Vec<f64>], medium: FineMedium, sampling: Sampling) -> Result<Renderer, RenderError> {
        if sampling.samples_per_axis == 0 || sampling.light_samples == 0 || sampling.medium_samples == 0 {
            return Err(RenderError::Input("samples_per_axis, light_samples and medium_samples must be at least 1".into()));
        }
        let field = Field::new(e, radiosity, RenderMode::Flat)?;
        let tracer = Tracer::new(e);
        let hybrid = Hybrid::new(e, &tracer, rest, medium, sampling.light_samples, sampling.medium_samples)?;
        Ok(Renderer { tracer, field, hybrid: Some(hybrid), sampling, patch_surface: e.patch_surface.clone() })
    }

    /// Prepares the `baked` mode: [`Renderer::hybrid`]'s inputs and the bake of the same elements.
    pub fn baked(e: &Elements, radiosity: &[Vec<f64>], rest: &[Vec<f64>], medium: FineMedium, sampling: Sampling, bake: Bake) -> Result<Renderer, RenderError> {
        let nb = e.band_count();
        if bake.bands != nb || bake.patch_subdivisions.len() != e.patch_count() || bake.grid.is_some() != e.grid.is_some() {
            return Err(RenderError::Input(format!("the bake has {} bands and {} patches, the elements {nb} and {}: rerun zonal-bake", bake.bands, bake.patch_subdivisions.len(), e.patch_count())));
        }
        let mut r = Self::hybrid(e, radiosity, rest, medium, Sampling { light_samples: 1, medium_samples: 1, ..sampling })?;
        let h = r.hybrid.as_mut().expect("hybrid");
        let source = crate::bake::SourceCells::new(&bake, &h.rest);
        h.baked = Some((bake, source));
        Ok(r)
    }

    /// Number of bands.
    pub fn bands(&self) -> usize {
        self.field.bands
    }

    /// The hybrid parts, to change in a test.
    #[cfg(test)]
    pub(crate) fn hybrid_parts_mut(&mut self) -> Option<&mut Hybrid> {
        self.hybrid.as_mut()
    }

    /// The hybrid mode's parts, if in that mode.

    pub fn hybrid_parts(&self) -> Option<&Hybrid> {
        self.hybrid.as_ref()
    }

    /// The first surface hit, preferring a coincident front face over a back face.
    fn surface_hit(&self, ray: &Ray) -> Option<Hit> {
        self.tracer.closest_hit(ray, 0.0, f64::INFINITY)
    }

    /// Radiance along `ray` (unit direction) into `out`, one value per band (flat, smooth and
    /// baked modes; in hybrid mode with the first light samples of pixel 0).
    pub fn radiance(&self, ray: &Ray, out: &mut [f64]) {
        let mut s = Scratch::new(self.bands());
        match &self.hybrid {
            Some(h) => {
                let mut hs = HybridScratch::new(self.bands(), h.light_samples as usize, h.medium_samples as usize);
                if h.baked.is_some() {
                    let _ = h.radiance_baked(&self.tracer, ray, out, &mut hs);
                } else {
                    let _ = h.radiance(&self.tracer, ray, &RowSampler::new(0, 0), 0, out, &mut hs);
                }
            }
            None => {
                self.radiance_with(ray, out, &mut s);
            }
        }
    }

    /// The id of what a camera sample saw (for edge detection): the scene surface of a front
    /// face, one id for every back face, one for nothing.
    fn seen_id(&self, hit: Option<Hit>) -> u32 {
        match hit {
            Some(h) if h.front => self.patch_surface[h.patch as usize],
            Some(_) => MISS - 1,
            None => MISS,
        }
    }

    fn radiance_with(&self, ray: &Ray, out: &mut [f64], s: &mut Scratch) -> u32 {
        let f = &self.field;
        let nb = f.bands;
        out.fill(0.0);
        s.tau.fill(1.0);
        let hit = self.surface_hit(ray);
        let seen = self.seen_id(hit);
        let t_s = hit.map_or(f64::INFINITY, |h| h.t);
        // March the zone grid from the eye to the surface: each zone segment adds its own emitted
        // and in-scattered radiance, attenuated by everything in front of it.
        if let Some(grid) = &f.grid {
            // End of the previous zone segment whose exit B is in `s.bb` (smooth mode): the
            // trilinear field is continuous across the face two zones share, so it is the next
            // segment's entry B.
            let mut carried = f64::NAN;
            grid.walk(ray, 0.0, t_s, |seg| {
                let z = f.cell_zone[seg.cell as usize];
                if z == VACUUM {
                    carried = f64::NAN;
                    return true;
                }
                let z = z as usize;
                let d = seg.t1 - seg.t0;
                match f.mode {
                    RenderMode::Flat => {
                        for b in 0..nb {
                            // Constant B_k: tau(0, t_a) B_k (1 - exp(-Kt d)).
                            let (w, t) = flat_segment(f.zone_kt[z * nb + b] * d);
                            out[b] += s.tau[b] * w * f.zone_b[z * nb + b];
                            s.tau[b] *= t;
                        }
                    }
                    RenderMode::Smooth | RenderMode::Hybrid | RenderMode::Baked => {
                        // B at the segment's entry and exit (trilinear in the cell), linear
                        // between them: eq. 33 in closed form.
                        if carried == seg.t0 {
                            std::mem::swap(&mut s.ba, &mut s.bb);
                        } else {
                            f.zone_b_at(grid, seg.cell, ray.at(seg.t0), &mut s.ba);
                        }
                        f.zone_b_at(grid, seg.cell, ray.at(seg.t1), &mut s.bb);
                        carried = seg.t1;
                        for b in 0..nb {
                            let (wa, wb, t) = linear_segment(f.zone_kt[z * nb + b] * d);
                            out[b] += s.tau[b] * (wa * s.ba[b] + wb * s.bb[b]);
                            s.tau[b] *= t;
                        }
                    }
                }
                // Stop once nothing behind can be seen in any band.
                s.tau.iter().any(|&t| t > 0.0)
            });
        }
        // The surface, seen through the medium; back faces of one-sided patches are black.
        if let Some(h) = hit.filter(|h| h.front) {
            f.surface_b(h.patch, &h.weights, &mut s.bs);
            for b in 0..nb {
                out[b] += s.tau[b] * s.bs[b];
            }
        }
        for o in out.iter_mut() {
            *o *= FRAC_1_PI;
        }
        seen
    }

    /// Renders one frame (see [`Renderer::render_full`]).
    pub fn render(&self, camera: &Camera) -> Result<Frame, RenderError> {
        Ok(self.render_full(camera)?.frame)
    }

    /// Renders one frame: `samples_per_axis^2` stratified samples per pixel, box filter, rows in
    /// parallel; pixels whose samples see different surfaces again with
    /// `edge_samples_per_axis^2`. In hybrid mode each camera sample takes `light_samples` light
    /// samples from the pixel's own scrambled Sobol' sequence, and the standard error of the
    /// stochastic part is returned per pixel.
    pub fn render_full(&self, camera: &Camera) -> Result<Rendered, RenderError> {
        let cam = PinholeCamera::new(camera).ok_or_else(|| {
            RenderError::Input(format!("camera {:?}: degenerate frame (eye on look_at, up parallel to the view, empty image or field of view outside (0, 180) degrees)", camera.name))
        })?;
        let nb = self.bands();
        let (w, h) = (cam.width as usize, cam.height as usize);
        let n = self.sampling.samples_per_axis;
        let m = self.sampling.edge_samples_per_axis;
        let mut pixels = vec![0f32; w * h * nb];
        let mut errs = vec![0f32; w * h * nb];
        let mut ids = vec![0u32; w * h];
        // Pass 1: n x n samples at the strata centres; what each pixel saw.
        pixels.par_chunks_mut(w * nb).zip(errs.par_chunks_mut(w * nb)).zip(ids.par_chunks_mut(w)).enumerate().for_each(|(j, ((row, erow), irow))| {
            let mut ps = PixelScratch::new(self, nb);
            for i in 0..w {
                let (id, mixed) = self.shade_pixel(&cam, i, j, n, false, &mut ps);
                irow[i] = if mixed { MIXED } else { id };
                ps.store(i, nb, row, erow);
            }
        });
        // Pass 2: pixels whose samples saw different things, or that saw something else than a
        // neighbour (an edge that passes between the samples), again with m x m jittered
        // samples. In baked mode (no noise) instead the pixels that differ from a neighbour by
        // more than the contrast threshold: m x m where the contrast is above HIGH_CONTRAST, half
        // as many per axis (at least 2) where it is lower.
        let (mut edge_pixels, mut full_edge_pixels) = (0u64, 0u64);
        let mut camera_rays = (w * h) as u64 * (n * n) as u64;
        if m > n {
            let baked = self.hybrid.as_ref().is_some_and(|h| h.baked.is_some());
            let (t_contrast, m_lo) = (self.sampling.contrast, low_contrast_samples(m));
            let (ids, px) = (&ids, &pixels);
            let contrast = |i: usize, j: usize| {
                let a = &px[(j * w + i) * nb..(j * w + i + 1) * nb];
                let mut c = 0f64;
                let mut with = |q: usize| {
                    for (x, y) in a.iter().zip(&px[q * nb..(q + 1) * nb]) {
                        let (x, y) = (*x as f64, *y as f64);
                        c = c.max((x - y).abs() / (0.5 * (x + y)).max(1e-6));
                    }
                };
                if i > 0 { with(j * w + i - 1) }
                if i + 1 < w { with(j * w + i + 1) }
                if j > 0 { with((j - 1) * w + i) }
                if j + 1 < h { with((j + 1) * w + i) }
                c
            };
            // Baked: the contrast alone decides (an edge between two surfaces about as bright,
            // as walls behind fog, needs no more rays); elsewhere the edges do.
            let per = |i: usize, j: usize| {
                if baked {
                    match contrast(i, j) {
                        c if c <= t_contrast => 0,
                        c if c > HIGH_CONTRAST => m,
                        _ => m_lo,
                    }
                } else {
                    let id = ids[j * w + i];
                    let edge = id == MIXED || (i > 0 && ids[j * w + i - 1] != id) || (i + 1 < w && ids[j * w + i + 1] != id) || (j > 0 && ids[(j - 1) * w + i] != id) || (j + 1 < h && ids[(j + 1) * w + i] != id);
                    if edge { m } else { 0 }
                }
            };
            let plan: Vec<u32> = (0..w * h).into_par_iter().map(|q| per(q % w, q / w)).collect();
            let (count, full, rays) = pixels
                .par_chunks_mut(w * nb)
                .zip(errs.par_chunks_mut(w * nb))
                .enumerate()
                .map(|(j, (row, erow))| {
                    let mut ps = PixelScratch::new(self, nb);
                    let (mut count, mut full, mut rays) = (0u64, 0u64, 0u64);
                    for i in 0..w {
                        let k = plan[j * w + i];
                        if k > n {
                            self.shade_pixel(&cam, i, j, k, true, &mut ps);
                            ps.store(i, nb, row, erow);
                            count += 1;
                            full += (k == m) as u64;
                            rays += (k * k) as u64;
                        }
                    }
                    (count, full, rays)
                })
                .reduce(|| (0, 0, 0), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2));
            (edge_pixels, full_edge_pixels) = (count, full);
            camera_rays += rays;
        }
        let frame = Frame { width: cam.width, height: cam.height, bands: nb, pixels };
        let stderr = self.hybrid.as_ref().filter(|h| h.baked.is_none()).map(|_| Frame { width: cam.width, height: cam.height, bands: nb, pixels: errs });
        Ok(Rendered { frame, stderr, camera_rays, edge_pixels, full_edge_pixels })
    }

    /// Shades pixel `(i, j)` with `per x per` samples (strata centres, or with `jitter` the
    /// pixel's own Owen-scrambled Sobol' positions, an unbiased coverage estimate where the
    /// centres would give every pixel along a straight edge the same fractional coverage) into
    /// `ps.pixel` and `ps.var`. Returns the id the first sample saw and whether the samples
    /// disagreed.
    fn shade_pixel(&self, cam: &PinholeCamera, i: usize, j: usize, per: u32, jitter: bool, ps: &mut PixelScratch) -> (u32, bool) {
        let nb = self.bands();
        let k = self.sampling.light_samples as usize;
        let km = self.sampling.medium_samples as usize;
        let stride = k.max(km) as u32;
        let pix = (j * cam.width as usize + i) as u64;
        let smp = RowSampler::new(0x7a6f_6e61_6c00 ^ self.sampling.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15), pix);
        // The baked mode has no seed: its edge pixels' positions are fixed.
        let baked = self.hybrid.as_ref().is_some_and(|h| h.baked.is_some());
        let edge_smp = jitter.then(|| RowSampler::new(0x6564_6765 ^ if baked { 0 } else { self.sampling.seed }, pix));
        ps.pixel.fill(0.0);
        ps.var.fill(0.0);
        let (mut first, mut mixed) = (None, false);
        for b in 0..per {
            for a in 0..per {
                let q = b * per + a;
                let (u, v) = match &edge_smp {
                    Some(es) => ((i as f64 + es.get(q, 0)) / cam.width as f64, (j as f64 + es.get(q, 1)) / cam.height as f64),
                    None => cam.sample_uv(i as u32, j as u32, a, b, per),
                };
                let ray = cam.ray(u, v);
                let id = match (&self.hybrid, ps.hybrid.as_mut()) {
                    (Some(hy), Some(hs)) if hy.baked.is_some() => self.seen_id(hy.radiance_baked(&self.tracer, &ray, &mut ps.sample, hs)),
                    (Some(hy), Some(hs)) => {
                        let hit = hy.radiance(&self.tracer, &ray, &smp, q * stride, &mut ps.sample, hs);
                        add_variance(&hs.contrib, k, nb, &mut ps.var);
                        add_variance(&hs.contrib_medium, km, nb, &mut ps.var);
                        self.seen_id(hit)
                    }
                    _ => self.radiance_with(&ray, &mut ps.sample, &mut ps.scratch),
                };
                mixed |= first.is_some_and(|f| f != id);
                first.get_or_insert(id);
                for (p, x) in ps.pixel.iter_mut().zip(&ps.sample) {
                    *p += x;
                }
            }
        }
        let inv = 1.0 / (per * per) as f64;
        ps.pixel.iter_mut().for_each(|p| *p *= inv);
        ps.var.iter_mut().for_each(|v| *v *= inv * inv);
        (first.unwrap_or(MISS), mixed)
    }
}

/// In baked mode a contrast pixel gets all `edge_samples_per_axis` only where it differs from a
/// neighbour by more than this fraction of their mean (one of them 3x the other), half as many
/// per axis below it (docs/notes/2026-12-25-render-speed.md).
const HIGH_CONTRAST: f64 = 1.0;

/// The samples per axis of a baked edge pixel below [`HIGH_CONTRAST`]: half of `m`, at least 2.
pub fn low_contrast_samples(m: u32) -> u32 {
    m.div_ceil(2).max(2)
}

/// A pixel's working storage, one per row task.
struct PixelScratch {
    scratch: Scratch,
    hybrid: Option<HybridScratch>,
    sample: Vec<f64>,
    pixel: Vec<f64>,
    var: Vec<f64>,
}

impl PixelScratch {
    fn new(r: &Renderer, nb: usize) -> Self {
        let s = &r.sampling;
        PixelScratch {
            scratch: Scratch::new(nb),
            hybrid: r.hybrid.as_ref().map(|_| HybridScratch::new(nb, s.light_samples as usize, s.medium_samples as usize)),
            sample: vec![0.0; nb],
            pixel: vec![0.0; nb],
            var: vec![0.0; nb],
        }
    }

    /// Writes the shaded pixel `i` of a row (value and standard error).
    fn store(&self, i: usize, nb: usize, row: &mut [f32], erow: &mut [f32]) {
        for (o, p) in row[i * nb..(i + 1) * nb].iter_mut().zip(&self.pixel) {
            *o = *p as f32;
        }
        for (o, v) in erow[i * nb..(i + 1) * nb].iter_mut().zip(&self.var) {
            *o = v.sqrt() as f32;
        }
    }
}

/// Adds the variance of the mean of `k` light samples' contributions (`contrib[l * nb + b]`,
/// already in the units of the radiance times pi) to `var`, per band.
fn add_variance(contrib: &[f64], k: usize, nb: usize, var: &mut [f64]) {
    if k < 2 {
        return;
    }
    for (b, v) in var.iter_mut().enumerate() {
        let mean = (0..k).map(|l| contrib[l * nb + b]).sum::<f64>() / k as f64;
        let ss: f64 = (0..k).map(|l| (contrib[l * nb + b] - mean).powi(2)).sum();
        *v += ss / (k * (k - 1)) as f64 / (PI * PI);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{box_medium, cornell, radiosity_from};
    use zonal_core::{geom::ray_box, DVec3};

    fn head_on_camera(w: u32, h: u32) -> Camera {
        Camera { name: "c".into(), eye: [0.5, 0.5, 3.0], look_at: [0.5, 0.5, 0.5], up: [0.0, 1.0, 0.0], vfov_deg: 20.0, width: w, height: h }
    }

    /// An emitting, non-scattering homogeneous box in vacuum, seen head on: each ray sees
    /// L = (E / pi) (1 - exp(-Kt d)) for its path length d through the box (B_k = E_k when
    /// Om = 0).
    #[test]
    fn emitting_box_matches_beer_lambert() {
        let kt = 2.5;
        let e_k = 4.0;
        let e = box_medium([4, 4, 4], [0.0; 3], [0.25; 3], kt, 1);
        let rad = vec![vec![e_k; e.zone_count()]];
        for mode in [RenderMode::Flat, RenderMode::Smooth] {
            let r = Renderer::new(&e, &rad, mode, 1).unwrap();
            let cam = head_on_camera(48, 32);
            let frame = r.render(&cam).unwrap();
            let pc = PinholeCamera::new(&cam).unwrap();
            let g = e.grid.unwrap();
            let mut seen = 0;
            for j in 0..32 {
                for i in 0..48 {
                    let (u, v) = pc.sample_uv(i, j, 0, 0, 1);
                    let ray = pc.ray(u, v);
                    let d = ray_box(&ray, g.min(), g.max(), 0.0, f64::INFINITY).map_or(0.0, |(a, b)| (b - a).max(0.0));
                    let want = e_k / std::f64::consts::PI * (1.0 - (-kt * d).exp());
                    let got = frame.get(i, j, 0) as f64;
                    // f32 storage: 1e-6 relative.
                    assert!((got - want).abs() <= 1e-6 * want + 1e-9, "{mode:?} ({i},{j}) d {d}: {got} vs {want}");
                    seen += usize::from(d > 0.0);
                }
            }
            assert!(seen > 400 && seen < 48 * 32, "the box fills part of the image: {seen}");
            // The centre ray crosses exactly d = 1 head on, in f64.
            let mut l = [0.0];
            r.radiance(&Ray::new(DVec3::new(0.5, 0.5, 3.0), DVec3::new(0.0, 0.0, -1.0)), &mut l);
            let want = e_k / std::f64::consts::PI * -(-kt).exp_m1();
            assert!((l[0] - want).abs() < 1e-14, "{l:?} vs {want}");
        }
    }

    /// A room of uniform radiosity (walls, light and medium all at B) shows B / pi everywhere,
    /// whatever the medium's transmittance: tau B/pi + (1 - tau) B/pi.
    #[test]
    fn uniform_radiosity_renders_b_over_pi_in_both_modes() {
        for medium in [None, Some((5, 1.5)), Some((4, 40.0))] {
            let e = cornell(4, 2, medium);
            let rad = radiosity_from(&e, |_, b, _| [2.0, 3.0, 5.0][b], |_, b, _| [2.0, 3.0, 5.0][b]);
            for mode in [RenderMode::Flat, RenderMode::Smooth] {
                let r = Renderer::new(&e, &rad, mode, 2).unwrap();
                let cam = Camera { width: 40, height: 40, ..crate::camera::tests::cornell() };
                let f = r.render(&cam).unwrap();
                for (k, &v) in f.pixels.iter().enumerate() {
                    let want = [2.0, 3.0, 5.0][k % 3] / std::f64::consts::PI;
                    assert!((v as f64 - want).abs() < 1e-6 * want, "{medium:?} {mode:?} pixel {}: {v} vs {want}", k / 3);
                }
            }
        }
    }

    /// The light seen directly shows its emission: L = B / pi = E / pi = 10.
    #[test]
    fn emitter_seen_directly_shows_its_radiance() {
        let e = cornell(4, 2, None);
        let rad = radiosity_from(&e, |i, b, _| e.patch_emission[i * 3 + b] + 0.3, |_, _, _| 0.0);
        let r = Renderer::new(&e, &rad, RenderMode::Smooth, 1).unwrap();
        let mut l = [0.0; 3];
        r.radiance(&Ray::new(DVec3::new(0.5, 0.5, 0.5), DVec3::Y), &mut l);
        for v in l {
            assert!((v - (10.0 + 0.3 / std::f64::consts::PI)).abs() < 1e-12, "{l:?}");
        }
        // Its upper (back) face is black; an escaping ray is black.
        r.radiance(&Ray::new(DVec3::new(0.5, 0.9995, 0.5), -DVec3::Y), &mut l);
        assert_eq!(l, [0.0; 3]);
        r.radiance(&Ray::new(DVec3::new(0.5, 0.5, 0.5), DVec3::Z), &mut l);
        assert_eq!(l, [0.0; 3]);
    }

    /// cornell with a mirror-symmetric radiosity field (same colour on both side walls) renders
    /// mirror-symmetric images; the left wall lands on image left.
    #[test]
    fn cornell_renders_mirror_symmetric() {
        let e = cornell(6, 2, Some((5, 1.5)));
        let sym = |p: DVec3| 1.0 + (p.x - 0.5).abs() * 2.0 + p.y * 0.5 + p.z * p.z;
        let rad = radiosity_from(&e, |_, b, p| sym(p) * (b + 1) as f64, |_, b, p| 0.5 * sym(p) * (b + 1) as f64);
        // The image diagonals of the Cornell camera run exactly along the room's edges, where
        // two surfaces meet and either may win the tie. With 3 x 3 samples and width - height
        // odd no sample ray lies exactly on such an edge (the centre column, which mirrors onto
        // itself, is left out).
        for mode in [RenderMode::Smooth, RenderMode::Flat] {
            let r = Renderer::new(&e, &rad, mode, 3).unwrap();
            let cam = Camera { width: 63, height: 48, ..crate::camera::tests::cornell() };
            let f = r.render(&cam).unwrap();
            let (mut worst, mut off) = (0.0f64, 0);
            for j in 0..48 {
                for i in 0..31 {
                    let rel = (0..3).map(|b| {
                        let (a, m) = (f.get(i, j, b) as f64, f.get(62 - i, j, b) as f64);
                        (a - m).abs() / a.max(m)
                    });
                    let rel = rel.fold(0.0, f64::max);
                    if rel > 1e-6 {
                        off += 1;
                    } else {
                        worst = worst.max(rel);
                    }
                }
            }
            match mode {
                // Smooth shading is continuous inside each surface: only rounding (f64 rays,
                // f32 pixels) separates mirror pixels.
                RenderMode::Smooth => assert_eq!(off, 0, "asymmetric pixels"),
                // Flat shading jumps at patch edges, and the rational geometry puts a few sample
                // rays exactly on one (e.g. x = 1/6 on the ceiling), where either patch may win.
                RenderMode::Flat | RenderMode::Hybrid | RenderMode::Baked => assert!(off <= 31 * 48 / 50, "{off} asymmetric pixels"),
            }
            assert!(worst <= 1e-6);
        }
        // Left and right: mark the red (left) wall bright and check image left.
        let e = cornell(6, 2, None);
        let rad = radiosity_from(&e, |i, _, _| if e.patch_surface[i] == 3 { 50.0 } else { 1.0 }, |_, _, _| 0.0);
        let r = Renderer::new(&e, &rad, RenderMode::Flat, 1).unwrap();
        let f = r.render(&Camera { width: 64, height: 64, ..crate::camera::tests::cornell() }).unwrap();
        let pi = std::f64::consts::PI as f32;
        assert_eq!((f.get(2, 32, 0), f.get(61, 32, 0)), (50.0 / pi, 1.0 / pi));
    }

    #[test]
    fn linear_zone_field_integrates_exactly_along_interior_rays() {
        // A ray inside the interior of a grid with B linear in the zone centres: the renderer's
        // segment-by-segment eq. 33 equals the exact integral of the linear field.
        let (kt, dims) = (1.3, [6, 6, 6]);
        let e = box_medium(dims, [0.0; 3], [1.0 / 6.0; 3], kt, 1);
        let lin = |p: DVec3| 2.0 + p.x - 0.7 * p.y + 0.4 * p.z;
        let rad = radiosity_from(&e, |_, _, _| 0.0, |_, _, p| lin(p));
        let f = Field::new(&e, &rad, RenderMode::Smooth).unwrap();
        let g = e.grid.unwrap();
        // From (0.2, 0.25, 0.3) to (0.8, 0.7, 0.75): inside the cells whose corners are interior.
        let (p0, p1) = (DVec3::new(0.2, 0.25, 0.3), DVec3::new(0.8, 0.7, 0.78));
        let ray = Ray::new(p0, (p1 - p0).normalize());
        let len = (p1 - p0).length();
        let mut got = 0.0;
        let mut tau = 1.0;
        let (mut ba, mut bb) = ([0.0], [0.0]);
        g.walk(&ray, 0.0, len, |s| {
            f.zone_b_at(&g, s.cell, ray.at(s.t0), &mut ba);
            f.zone_b_at(&g, s.cell, ray.at(s.t1), &mut bb);
            let (wa, wb, t) = linear_segment(kt * (s.t1 - s.t0));
            got += tau * (wa * ba[0] + wb * bb[0]);
            tau *= t;
            true
        });
        // Exact: int_0^len kt (B0 + c t) exp(-kt t) dt.
        let (b0, c) = (lin(p0), (lin(p1) - lin(p0)) / len);
        let x = kt * len;
        let want = b0 * (1.0 - (-x).exp()) + c * (1.0 - (-x).exp() * (1.0 + x)) / kt;
        assert!((got - want).abs() < 1e-13, "{got} vs {want}");
    }
}
