//! Images and element radiosities, in parallel (rayon), each with its standard error.
//!
//! Every pixel (and every element) draws its samples from its own random stream keyed by the
//! seed and its coordinates, so results do not depend on the number of threads.

use zonal_image::camera::PinholeCamera;
use zonal_image::Frame as Image;
use crate::rng::Rng;
use crate::world::{Spec, Start, World, MAX_GROUP};
use rayon::prelude::*;
use serde::Serialize;
use zonal_core::ElementRef;

/// Running sums for a mean and its standard error, per band.
#[derive(Clone, Debug)]
struct Moments {
    n: u64,
    s: Vec<f64>,
    s2: Vec<f64>,
}

impl Moments {
    fn new(nb: usize) -> Self {
        Moments { n: 0, s: vec![0.0; nb], s2: vec![0.0; nb] }
    }
    /// The mean and the standard error of the mean (sample variance over n - 1) of band b.
    fn mean_se(&self, b: usize) -> (f64, f64) {
        let n = self.n as f64;
        let m = self.s[b] / n;
        if self.n < 2 {
            return (m, f64::NAN);
        }
        let var = ((self.s2[b] - n * m * m) / (n - 1.0)).max(0.0);
        (m, (var / n).sqrt())
    }
}

/// One rendered frame: the pixel means and their standard errors (same layout).
#[derive(Clone, Debug)]
pub struct Frame {
    /// Mean radiance per pixel and band (W m^-2 sr^-1).
    pub mean: Image,
    /// Standard error of each pixel's mean.
    pub stderr: Image,
}

impl Frame {
    /// Mean of the per-pixel standard errors, per band.
    pub fn mean_stderr(&self) -> Vec<f64> {
        let nb = self.stderr.bands;
        let px = (self.stderr.width * self.stderr.height) as f64;
        (0..nb).map(|b| self.stderr.pixels.iter().skip(b).step_by(nb).map(|&v| v as f64).sum::<f64>() / px).collect()
    }
}

/// Renders one frame with `spp` samples per pixel (box filter: uniform points of the pixel's
/// footprint) for every band group. `ids` (view, frame) select the random streams; `tick(n)` is
/// called after each finished row with the number of pixels done.
pub fn render_frame(w: &World, cam: &PinholeCamera, spp: u32, seed: u64, ids: [u64; 2], tick: &(dyn Fn(u64) + Sync)) -> Frame {
    let nb = w.elements.band_count();
    let (wd, ht) = (cam.width as usize, cam.height as usize);
    let rows: Vec<(Vec<f32>, Vec<f32>)> = (0..ht)
        .into_par_iter()
        .map(|j| {
            let mut mean = vec![0f32; wd * nb];
            let mut se = vec![0f32; wd * nb];
            for i in 0..wd {
                let mut mo = Moments::new(nb);
                mo.n = spp as u64;
                for (gi, g) in w.groups.iter().enumerate() {
                    let mut rng = Rng::stream(&[seed, ids[0], ids[1], (j * wd + i) as u64, gi as u64]);
                    for _ in 0..spp {
                        let ray = cam.ray((i as f64 + rng.f64()) / wd as f64, (j as f64 + rng.f64()) / ht as f64);
                        let l = w.radiance(g, ray, Start::CAMERA, &mut rng);
                        for (s, &b) in g.bands.iter().enumerate() {
                            mo.s[b] += l[s];
                            mo.s2[b] += l[s] * l[s];
                        }
                    }
                }
                for b in 0..nb {
                    let (m, e) = mo.mean_se(b);
                    mean[i * nb + b] = m as f32;
                    se[i * nb + b] = e as f32;
                }
            }
            tick(wd as u64);
            (mean, se)
        })
        .collect();
    let mut mean = Vec::with_capacity(wd * ht * nb);
    let mut se = Vec::with_capacity(wd * ht * nb);
    for (m, e) in rows {
        mean.extend(m);
        se.extend(e);
    }
    let (width, height) = (cam.width, cam.height);
    Frame { mean: Image { width, height, bands: nb, pixels: mean }, stderr: Image { width, height, bands: nb, pixels: se } }
}

/// The estimated mean radiosity of one element.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ElementEstimate {
    /// Global element index (patches first, then zones).
    pub element: usize,
    /// `"patch"` or `"zone"`.
    pub kind: &'static str,
    /// Index among the patches resp. the zones.
    pub index: usize,
    /// Mean radiosity per band (W/m^2).
    pub radiosity: Vec<f64>,
    /// Standard error per band.
    pub stderr: Vec<f64>,
}

/// Estimates the mean radiosity of each of `elements` (global indices) from `samples` samples
/// each: for a patch `B = E + rho H` at uniform points of the patch, for a zone
/// `B = (1 - Om) E + Om H` at uniform points of its cell. `tick(1)` after each element.
pub fn element_radiosities(w: &World, elements: &[usize], samples: u32, seed: u64, tick: &(dyn Fn(u64) + Sync)) -> Vec<ElementEstimate> {
    let e = &w.elements;
    let nb = e.band_count();
    elements
        .par_iter()
        .map(|&el| {
            let mut mo = Moments::new(nb);
            mo.n = samples as u64;
            let r = e.element(el);
            for (gi, g) in w.groups.iter().enumerate() {
                let mut rng = Rng::stream(&[seed, u64::MAX, el as u64, gi as u64]);
                for _ in 0..samples {
                    let b: Spec = match r {
                        ElementRef::Patch(i) => w.patch_radiosity(g, i as usize, &mut rng),
                        ElementRef::Zone(k) => w.zone_radiosity(g, k as usize, &mut rng),
                    };
                    for (s, &band) in g.bands.iter().enumerate().take(MAX_GROUP) {
                        mo.s[band] += b[s];
                        mo.s2[band] += b[s] * b[s];
                    }
                }
            }
            tick(1);
            let (kind, index) = match r {
                ElementRef::Patch(i) => ("patch", i as usize),
                ElementRef::Zone(k) => ("zone", k as usize),
            };
            let (radiosity, stderr) = (0..nb).map(|b| mo.mean_se(b)).unzip();
            ElementEstimate { element: el, kind, index, radiosity, stderr }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::tests::{add_room, bands, set_grid};
    use zonal_core::{DVec3, ZoneGrid};

    /// A closed isothermal box seen by the camera from inside: every pixel is Eb / pi.
    fn furnace() -> World {
        let eb = 1.5;
        let mut e = bands(2);
        add_room(&mut e, DVec3::ZERO, DVec3::ONE, 1, false, |p| {
            let rho = 0.2 + 0.1 * p as f64;
            (rho, (1.0 - rho) * eb)
        });
        let grid = ZoneGrid { origin: [0.0; 3], cell: [0.5; 3], dims: [2, 2, 2] };
        set_grid(&mut e, grid, |c| Some((1.0 + c as f64, 0.6, eb)));
        World::new(e)
    }

    fn cam() -> PinholeCamera {
        PinholeCamera::new(&zonal_scene::Camera { name: "in".into(), eye: [0.5, 0.5, 0.9], look_at: [0.5, 0.5, 0.0], up: [0.0, 1.0, 0.0], vfov_deg: 60.0, width: 8, height: 6 }).unwrap()
    }

    #[test]
    fn furnace_frame_is_flat_within_its_own_error_and_deterministic() {
        let w = furnace();
        let f = render_frame(&w, &cam(), 64, 1, [0, 0], &|_| {});
        let want = 1.5 / std::f64::consts::PI;
        // The image mean over 48 independent pixels, with the standard error of that mean.
        for b in 0..2 {
            let vals: Vec<f64> = f.mean.pixels.iter().skip(b).step_by(2).map(|&v| v as f64).collect();
            let ses: Vec<f64> = f.stderr.pixels.iter().skip(b).step_by(2).map(|&v| v as f64).collect();
            let n = vals.len() as f64;
            let m = vals.iter().sum::<f64>() / n;
            let se = (ses.iter().map(|s| s * s).sum::<f64>()).sqrt() / n;
            assert!((m - want).abs() < 4.0 * se, "band {b}: {m} +- {se}, want {want}");
            // The per-pixel errors are honest: the pixels scatter about the truth as they claim.
            let chi2: f64 = vals.iter().zip(&ses).map(|(v, s)| ((v - want) / s).powi(2)).sum::<f64>() / n;
            assert!(chi2 > 0.4 && chi2 < 2.0, "reduced chi^2 {chi2}");
        }
        let again = render_frame(&w, &cam(), 64, 1, [0, 0], &|_| {});
        assert_eq!(again.mean, f.mean);
        let other = render_frame(&w, &cam(), 64, 2, [0, 0], &|_| {});
        assert_ne!(other.mean, f.mean);
    }

    #[test]
    fn furnace_element_radiosities_are_eb() {
        let w = furnace();
        let all: Vec<usize> = (0..w.elements.element_count()).collect();
        let est = element_radiosities(&w, &all, 2000, 7, &|_| {});
        assert_eq!(est.len(), 14);
        assert_eq!((est[6].kind, est[6].index), ("zone", 0));
        for x in &est {
            for b in 0..2 {
                assert!((x.radiosity[b] - 1.5).abs() < 4.0 * x.stderr[b], "{x:?}");
            }
        }
    }
}
