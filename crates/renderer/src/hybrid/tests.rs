//! The hybrid and baked modes against closed forms and quadrature.

#[cfg(test)]
mod tests {
    use crate::hybrid::*;
    use crate::render::Sampling;
    use crate::synthetic::add_quad;
    use crate::Renderer;
    use zonal_formfactor::analytic::{gauss_legendre, point_to_parallel_rectangle};

    const E_L: f64 = 5.0;
    const RHO: f64 = 0.6;
    const H: f64 = 0.7;

    /// A receiver plane (the unit square in z = 0, facing +z) under a square light
    /// [0.3, 0.7]^2 at z = H facing down, one band. Radiosities and the remainder are zero except
    /// the light's emission: the image is the direct light alone.
    fn light_over_plane() -> (Elements, Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let mut e = Elements { bands: vec!["L".into()], ..Default::default() };
        add_quad(&mut e, DVec3::ZERO, DVec3::X, DVec3::Y, 4, 4, 0, &[RHO], &[0.0]);
        // Facing -z: edges y then x.
        add_quad(&mut e, DVec3::new(0.3, 0.3, H), DVec3::new(0.0, 0.4, 0.0), DVec3::new(0.4, 0.0, 0.0), 2, 2, 1, &[0.0], &[E_L]);
        let n = e.patch_count();
        let b: Vec<f64> = (0..n).map(|i| e.patch_emission[i]).collect();
        (e, vec![b], vec![vec![0.0; n]])
    }

    /// [`light_over_plane`] with the receiver raised to 5 mm under the light.
    fn e_near() -> Elements {
        let mut e = Elements { bands: vec!["L".into()], ..Default::default() };
        add_quad(&mut e, DVec3::new(0.0, 0.0, H - 0.005), DVec3::X, DVec3::Y, 4, 4, 0, &[RHO], &[0.0]);
        add_quad(&mut e, DVec3::new(0.3, 0.3, H), DVec3::new(0.0, 0.4, 0.0), DVec3::new(0.4, 0.0, 0.0), 2, 2, 1, &[0.0], &[E_L]);
        e
    }

    /// The radiance the hybrid renderer gives along one ray with `k` light samples.
    fn radiance(r: &Renderer, ray: &Ray) -> f64 {
        let mut out = [0.0];
        r.radiance(ray, &mut out);
        out[0]
    }

    /// Direct light from a square emitter onto a plane in vacuum: L = rho E F(x) / pi with F the
    /// closed-form point-to-parallel-rectangle view factor. 1024 Owen-scrambled Sobol' light
    /// samples on a smooth integrand: 2e-4 relative (measured: below 2e-5).
    #[test]
    fn direct_light_on_a_plane_matches_the_closed_form() {
        let (e, b, rest) = light_over_plane();
        let r = Renderer::hybrid(&e, &b, &rest, FineMedium::empty(1), Sampling { samples_per_axis: 1, edge_samples_per_axis: 0, light_samples: 1024, medium_samples: 1024, seed: 0, contrast: f64::INFINITY }).unwrap();
        for &(x, y) in &[(0.5, 0.5), (0.1, 0.2), (0.9, 0.45), (0.35, 0.75)] {
            let ray = Ray::new(DVec3::new(x, y, 0.3), -DVec3::Z);
            let f = point_to_parallel_rectangle(0.3 - x, 0.7 - x, 0.3 - y, 0.7 - y, H);
            let want = RHO * E_L * f / PI;
            let got = radiance(&r, &ray);
            eprintln!("({x}, {y}): relative error {:.2e}", got / want - 1.0);
            assert!((got / want - 1.0).abs() < 2e-4, "({x}, {y}): {got} vs {want}");
        }
        // Close under the light (5 mm, where uniform area samples would spread over a nearly
        // singular 1/r^2; 4096 samples, measured below 1.7e-4) and beside it, nearly grazing: still
        // the closed form to 5e-4.
        let en = e_near();
        let (bn, rn) = (vec![en.patch_emission.clone()], vec![vec![0.0; en.patch_count()]]);
        let rl = Renderer::hybrid(&en, &bn, &rn, FineMedium::empty(1), Sampling { samples_per_axis: 1, edge_samples_per_axis: 0, light_samples: 4096, medium_samples: 1, seed: 0, contrast: f64::INFINITY }).unwrap();
        for &(x, y, hh) in &[(0.5, 0.5, 0.005), (0.31, 0.62, 0.005), (0.05, 0.1, 0.005)] {
            let ray = Ray::new(DVec3::new(x, y, H - 0.5 * hh), -DVec3::Z);
            let f = point_to_parallel_rectangle(0.3 - x, 0.7 - x, 0.3 - y, 0.7 - y, hh);
            let want = RHO * E_L * f / PI;
            let got = radiance(&rl, &ray);
            eprintln!("near ({x}, {y}, {hh}): relative error {:.2e}", got / want - 1.0);
            assert!((got / want - 1.0).abs() < 5e-4, "near ({x}, {y}): {got} vs {want}");
        }
        // The light seen from below shows its own radiance E / pi; from above it is black.
        let got = radiance(&r, &Ray::new(DVec3::new(0.5, 0.5, 0.3), DVec3::Z));
        assert!((got - E_L / PI).abs() < 1e-12);
        assert_eq!(radiance(&r, &Ray::new(DVec3::new(0.5, 0.5, 2.0), -DVec3::Z)), 0.0);
    }

    /// The same through a homogeneous purely absorbing medium filling the slab between them
    /// (Kt = 1.7, albedo 0): every light path and the camera ray are attenuated,
    /// `L = tau_cam rho / pi int E cos cos exp(-Kt r) / (pi r^2) dA`, integrated by 48 x 48
    /// Gauss-Legendre points (converged to 1e-10). 5e-4 relative (measured: below 1.8e-4; the
    /// transmittance varies across the light's solid angle, so this estimate is noisier than in
    /// vacuum).
    #[test]
    fn direct_light_through_an_absorbing_medium_matches_quadrature() {
        let (e, b, rest) = light_over_plane();
        let kt = 1.7;
        let medium = FineMedium::from_boxes(1, vec![([-1.0, -1.0, 0.0], [2.0, 2.0, H], vec![kt], vec![0.0], vec![0.0])]);
        let r = Renderer::hybrid(&e, &b, &rest, medium, Sampling { samples_per_axis: 1, edge_samples_per_axis: 0, light_samples: 1024, medium_samples: 1024, seed: 0, contrast: f64::INFINITY }).unwrap();
        let rule = gauss_legendre(48);
        for &(x, y, z0) in &[(0.5, 0.5, 0.3), (0.15, 0.8, 0.5), (0.85, 0.3, 0.2)] {
            let ray = Ray::new(DVec3::new(x, y, z0), -DVec3::Z);
            let mut irr = 0.0;
            for (&u, &wu) in rule.0.iter().zip(&rule.1) {
                for (&v, &wv) in rule.0.iter().zip(&rule.1) {
                    // Nodes on [-1, 1] to the light square.
                    let (ly, lx) = (0.5 + 0.2 * u, 0.5 + 0.2 * v);
                    let d = DVec3::new(lx - x, ly - y, H);
                    let r2 = d.length_squared();
                    let cos = H / r2.sqrt();
                    irr += wu * wv * 0.04 * E_L * cos * cos * (-kt * r2.sqrt()).exp() / (PI * r2);
                }
            }
            let want = (-kt * z0).exp() * RHO * irr / PI;
            let got = radiance(&r, &ray);
            eprintln!("({x}, {y}): relative error {:.2e}", got / want - 1.0);
            assert!((got / want - 1.0).abs() < 5e-4, "({x}, {y}): {got} vs {want}");
        }
    }

    /// Single scattering of the light in an optically thin medium (Kt = 0.2, albedo 1) seen along
    /// a camera ray that passes beside the light and ends in the open: against a quadrature of
    /// `int_0^T exp(-Kt t) Ks / (4 pi) int_A E/pi cos_l exp(-Kt r) / r^2 dA dt` (48 x 48 points on
    /// the light, 400-point composite Gauss-Legendre along the ray). Equiangular sampling, 4096
    /// light samples: 1e-3 relative (measured: 2.5e-5).
    #[test]
    fn single_scattering_in_a_thin_medium_matches_quadrature() {
        let mut e = Elements { bands: vec!["L".into()], ..Default::default() };
        add_quad(&mut e, DVec3::new(0.3, 0.3, H), DVec3::new(0.0, 0.4, 0.0), DVec3::new(0.4, 0.0, 0.0), 2, 2, 0, &[0.0], &[E_L]);
        let n = e.patch_count();
        let b = vec![e.patch_emission.clone()];
        let rest = vec![vec![0.0; n]];
        let kt = 0.2;
        let medium = FineMedium::from_boxes(1, vec![([-1.0, -1.0, -1.0], [2.0, 2.0, 2.0], vec![kt], vec![1.0], vec![0.0])]);
        let r = Renderer::hybrid(&e, &b, &rest, medium, Sampling { samples_per_axis: 1, edge_samples_per_axis: 0, light_samples: 4096, medium_samples: 4096, seed: 0, contrast: f64::INFINITY }).unwrap();
        // Under the light, horizontal, from x = -1 to x = 2 at y = 0.5, z = 0.4.
        let ray = Ray::new(DVec3::new(-1.0, 0.5, 0.4), DVec3::X);
        let rule = gauss_legendre(48);
        let line = gauss_legendre(8);
        let h_d = |p: DVec3| {
            let mut s = 0.0;
            for (&u, &wu) in rule.0.iter().zip(&rule.1) {
                for (&v, &wv) in rule.0.iter().zip(&rule.1) {
                    let y = DVec3::new(0.5 + 0.2 * v, 0.5 + 0.2 * u, H);
                    let d = p - y;
                    let r2 = d.length_squared();
                    let cos_l = -d.z / r2.sqrt();
                    if cos_l > 0.0 {
                        s += wu * wv * 0.04 * E_L * cos_l * (-kt * r2.sqrt()).exp() / (4.0 * PI * r2);
                    }
                }
            }
            s
        };
        let pieces = 50;
        let mut want = 0.0;
        for piece in 0..pieces {
            let (a, bb) = (3.0 * piece as f64 / pieces as f64, 3.0 * (piece + 1) as f64 / pieces as f64);
            for (&u, &w) in line.0.iter().zip(&line.1) {
                let t = 0.5 * (a + bb) + 0.5 * (bb - a) * u;
                want += 0.5 * (bb - a) * w * (-kt * t).exp() * kt * h_d(ray.at(t)) / PI;
            }
        }
        let got = radiance(&r, &ray);
        eprintln!("single scattering: relative error {:.2e}", got / want - 1.0);
        assert!((got / want - 1.0).abs() < 1e-3, "{got} vs {want}");
    }
}

#[cfg(test)]
mod constant_field_tests {
    use crate::hybrid::*;
    use crate::render::Sampling;
    use crate::synthetic::{cornell, radiosity_from};
    use crate::Renderer;
    use zonal_scene::Camera;

    /// docs/model.md section 7's check: with no emitting patch, a room of uniform radiosity B
    /// (walls of reflectance 0.5 and zones of albedo 0.5, each with H^rest = 2 B) shows B / pi in
    /// every pixel, through a thin or an opaque medium at the zones' own resolution.
    #[test]
    fn uniform_remainder_renders_b_over_pi() {
        for medium in [None, Some((5, 1.5)), Some((4, 40.0))] {
            let mut e = cornell(4, 0, medium);
            e.patch_reflectance.iter_mut().for_each(|r| *r = 0.5);
            e.zone_albedo.iter_mut().for_each(|a| *a = 0.5);
            assert!(e.patch_emission.iter().chain(&e.zone_emission).all(|&v| v == 0.0));
            let b = |band: usize| [2.0, 3.0, 5.0][band];
            let rad = radiosity_from(&e, |_, band, _| b(band), |_, band, _| b(band));
            let rest = radiosity_from(&e, |_, band, _| 2.0 * b(band), |_, band, _| 2.0 * b(band));
            let r = Renderer::hybrid(&e, &rad, &rest, FineMedium::from_zones(&e), Sampling { samples_per_axis: 2, edge_samples_per_axis: 4, light_samples: 2, medium_samples: 2, seed: 0, contrast: f64::INFINITY }).unwrap();
            assert!(r.hybrid_parts().unwrap().lights.is_empty());
            let cam = Camera { name: "c".into(), eye: [0.5, 0.5, 2.2], look_at: [0.5, 0.5, 0.5], up: [0.0, 1.0, 0.0], vfov_deg: 40.0, width: 40, height: 40 };
            let f = r.render(&cam).unwrap();
            for (k, &v) in f.pixels.iter().enumerate() {
                let want = b(k % 3) / PI;
                assert!((v as f64 - want).abs() < 1e-6 * want, "{medium:?} pixel {}: {v} vs {want}", k / 3);
            }
        }
    }
}

#[cfg(test)]
mod openness_tests {
    use crate::hybrid::*;
    use crate::render::Sampling;
    use crate::synthetic::{cornell, radiosity_from};
    use crate::Renderer;

    /// The ceiling above the light: the patches it covers see only its black back (openness 0),
    /// their neighbours partly. A remainder that reaches only the open part of each patch
    /// (`H^rest = o H`, the element average of a field H on the open part) renders as `rho H /
    /// pi` at every visible ceiling point next to the light: hidden parts no longer darken their
    /// neighbours. The seed's area means (weights A, values o H) would be darker there.
    #[test]
    fn hidden_patches_do_not_darken_their_neighbours() {
        // 12 x 12 ceiling patches: the light's edges (x, z = 0.4, 0.6) cut through patches.
        let e = cornell(12, 2, None);
        let tracer = Tracer::new(&e);
        let open = openness(&e, &tracer);
        let ceiling: Vec<usize> = (0..e.patch_count()).filter(|&i| e.patch_surface[i] == 1).collect();
        let hidden = ceiling.iter().filter(|&&i| open[i] < HIDDEN_BELOW).count();
        let partial = ceiling.iter().filter(|&&i| open[i] >= HIDDEN_BELOW && open[i] < 0.999).count();
        assert_eq!(hidden, 4, "the 2 x 2 ceiling patches wholly above the 0.2 m light");
        assert!(partial >= 12, "{partial} partly hidden neighbours");
        let h = 3.0;
        let rest = radiosity_from(&e, |i, _, _| open[i] * h, |_, _, _| 0.0);
        let rad = radiosity_from(&e, |i, b, _| e.patch_emission[i * 3 + b], |_, _, _| 0.0);
        let r = Renderer::hybrid(&e, &rad, &rest, FineMedium::empty(3), Sampling { samples_per_axis: 1, edge_samples_per_axis: 0, light_samples: 1, medium_samples: 1, seed: 0, contrast: f64::INFINITY }).unwrap();
        let smooth = crate::Field::new(&e, &rest, zonal_scene::RenderMode::Smooth).unwrap();
        let (mut worst, mut darker) = (0.0f64, 0.0f64);
        // Rays straight up onto the ceiling just beside the light (x or z in 0.35..0.4 and 0.6..0.65).
        for &(x, z) in &[(0.37, 0.5), (0.63, 0.45), (0.5, 0.36), (0.45, 0.64), (0.38, 0.38)] {
            let mut out = [0.0; 3];
            r.radiance(&Ray::new(DVec3::new(x, 0.5, z), DVec3::Y), &mut out);
            for (b, o) in out.iter().enumerate() {
                let want = [0.725, 0.71, 0.68][b] * h / PI;
                worst = worst.max((o / want - 1.0).abs());
            }
            let hit = tracer.closest_hit(&Ray::new(DVec3::new(x, 0.5, z), DVec3::Y), 0.0, f64::INFINITY).unwrap();
            let mut s = [0.0; 3];
            smooth.surface_b(hit.patch, &hit.weights, &mut s);
            darker = darker.max(1.0 - s[0] / h);
        }
        eprintln!("beside the light: hybrid off by {worst:.3}, the seed's means darker by {darker:.3}");
        // The field was made with the same openness estimate, so the correction undoes it exactly.
        assert!(worst < 1e-9, "hybrid beside the light: {worst}");
        assert!(darker > 0.08, "the seed's means beside the light: {darker}");
    }
}
