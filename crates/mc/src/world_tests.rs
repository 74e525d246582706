//! The tracer against closed forms. Every tolerance is the estimator's own standard error
//! times 4 plus a stated bias bound (0 where the estimator is unbiased for the exact scene).

use super::*;
use zonal_core::VACUUM;
use crate::closed;
use zonal_core::ZoneGrid;
use zonal_media::FineMedium;

/// Appends the six inward faces of the box `[lo, hi]`, each split into `n x n` patches; `mat(p)`
/// gives (reflectance, emission) of the p-th patch added (same in every band).
pub(crate) fn add_room(e: &mut Elements, lo: DVec3, hi: DVec3, n: u32, omit_front: bool, mut mat: impl FnMut(usize) -> (f64, f64)) {
    let s = hi - lo;
    let faces = [
        (lo, DVec3::new(0.0, 0.0, s.z), DVec3::new(s.x, 0.0, 0.0)),                  // floor, +y
        (DVec3::new(lo.x, hi.y, lo.z), DVec3::new(s.x, 0.0, 0.0), DVec3::new(0.0, 0.0, s.z)), // ceiling, -y
        (lo, DVec3::new(s.x, 0.0, 0.0), DVec3::new(0.0, s.y, 0.0)),                  // back, +z
        (lo, DVec3::new(0.0, s.y, 0.0), DVec3::new(0.0, 0.0, s.z)),                  // left, +x
        (DVec3::new(hi.x, lo.y, lo.z), DVec3::new(0.0, 0.0, s.z), DVec3::new(0.0, s.y, 0.0)), // right, -x
        (DVec3::new(lo.x, lo.y, hi.z), DVec3::new(0.0, s.y, 0.0), DVec3::new(s.x, 0.0, 0.0)), // front, -z
    ];
    let nb = e.band_count();
    for (f, (o, u, v)) in faces.into_iter().enumerate() {
        if omit_front && f == 5 {
            continue;
        }
        let nrm = u.cross(v).normalize();
        for j in 0..n {
            for i in 0..n {
                let p = |a: u32, b: u32| o + u * ((i + a) as f64 / n as f64) + v * ((j + b) as f64 / n as f64);
                let base = e.vertices.len() as u32;
                let c = [p(0, 0), p(1, 0), p(1, 1), p(0, 1)];
                e.vertices.extend(c.iter().map(|x| x.to_array()));
                e.patch_vertices.push([base, base + 1, base + 2, base + 3]);
                e.patch_area.push((u / n as f64).cross(v / n as f64).length());
                e.patch_normal.push(nrm.to_array());
                e.patch_centroid.push((0.25 * (c[0] + c[1] + c[2] + c[3])).to_array());
                e.patch_surface.push(f as u32);
                let (rho, em) = mat(e.patch_area.len() - 1);
                e.patch_reflectance.extend(std::iter::repeat_n(rho, nb));
                e.patch_emission.extend(std::iter::repeat_n(em, nb));
            }
        }
    }
}

/// Sets the zone grid; `zone(cell)` gives (Kt, albedo, emission) or `None` for vacuum.
pub(crate) fn set_grid(e: &mut Elements, grid: ZoneGrid, mut zone: impl FnMut(u32) -> Option<(f64, f64, f64)>) {
    let nb = e.band_count();
    e.grid = Some(grid);
    for c in 0..grid.cell_count() as u32 {
        match zone(c) {
            Some((kt, om, em)) => {
                e.cell_zone.push(e.zone_cell.len() as u32);
                e.zone_cell.push(c);
                e.zone_kt.extend(std::iter::repeat_n(kt, nb));
                e.zone_albedo.extend(std::iter::repeat_n(om, nb));
                e.zone_emission.extend(std::iter::repeat_n(em, nb));
                e.zone_volume.push(grid.cell_volume());
            }
            None => e.cell_zone.push(VACUUM),
        }
    }
}

pub(crate) fn bands(n: usize) -> Elements {
    Elements { bands: (0..n).map(|b| format!("b{b}")).collect(), ..Default::default() }
}

/// Mean and standard error of the mean.
fn stats(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, (v / n).sqrt())
}

#[test]
fn van_de_hulst_slab_with_the_tracers_own_walk() {
    // A laterally unbounded slab z in [0, 1], optical thickness 1 in four cells of Kt = 1, albedo
    // 1. A collimated beam enters along -z; each particle follows the tracer's free-flight sampler
    // and isotropic scattering until it leaves. No surfaces.
    let mut e = bands(1);
    let grid = ZoneGrid { origin: [-1e4, -1e4, 0.0], cell: [2e4, 2e4, 0.25], dims: [1, 1, 4] };
    set_grid(&mut e, grid, |_| Some((1.0, 1.0, 0.0)));
    e.check_shapes().unwrap();
    let w = World::new(e);
    assert_eq!(w.groups.len(), 1);
    let g = &w.groups[0];
    let mut rng = Rng::new(11);
    let n = 200_000;
    let (mut refl, mut trans) = (0u32, 0u32);
    for _ in 0..n {
        let mut ray = Ray::new(DVec3::new(0.0, 0.0, 2.0), DVec3::new(0.0, 0.0, -1.0));
        loop {
            match w.free_flight(g, &ray, f64::INFINITY, &mut rng) {
                Some((t, _)) => ray = Ray::new(ray.at(t), uniform_sphere(&mut rng)),
                None => {
                    if ray.dir.z > 0.0 {
                        refl += 1;
                    } else {
                        trans += 1;
                    }
                    break;
                }
            }
        }
    }
    let r = refl as f64 / n as f64;
    let t = trans as f64 / n as f64;
    let sd = (closed::VAN_DE_HULST_R * closed::VAN_DE_HULST_T / n as f64).sqrt();
    // van de Hulst's tables give 5 digits: 5e-6 of rounding on top of 4 sigma (sigma = 1.1e-3).
    assert!((r - closed::VAN_DE_HULST_R).abs() < 4.0 * sd + 5e-6, "R = {r}, want {} +- {}", closed::VAN_DE_HULST_R, 4.0 * sd);
    assert!((t - closed::VAN_DE_HULST_T).abs() < 4.0 * sd + 5e-6, "T = {t}, want {}", closed::VAN_DE_HULST_T);
}

#[test]
fn emitting_box_seen_head_on() {
    // A non-scattering emitting box [0,1]^3 of four z-layers with Kt 0.5, 1, 2, 4 (optical depth
    // 1.875 along z), E = 3 in every zone, seen along -z: L = (E / pi) (1 - exp(-tau)).
    let mut e = bands(2);
    let grid = ZoneGrid { origin: [0.0; 3], cell: [0.25; 3], dims: [4, 4, 4] };
    set_grid(&mut e, grid, |c| Some(([0.5, 1.0, 2.0, 4.0][grid.coords(c)[2] as usize], 0.0, 3.0)));
    let w = World::new(e);
    let g = &w.groups[0];
    assert_eq!(g.bands, vec![0, 1], "grey media: one group");
    let mut rng = Rng::new(5);
    let xs: Vec<f64> = (0..100_000)
        .map(|_| w.radiance(g, Ray::new(DVec3::new(0.37, 0.61, 3.0), DVec3::new(0.0, 0.0, -1.0)), Start::CAMERA, &mut rng)[1])
        .collect();
    let (m, se) = stats(&xs);
    let want = closed::emitting_path_radiance(3.0, 1.875);
    assert!((m - want).abs() < 4.0 * se, "L = {m} +- {se}, want {want}");
}

/// The isothermal enclosure: a closed box with patches of reflectance 0.1..0.9 emitting
/// (1 - rho) Eb, and a 3 x 3 x 3 zone grid (one cell vacuum) with Kt 0.3..6, albedo 0.2..0.9,
/// emitting Eb. The exact answer is L = Eb / pi along every ray and B = Eb for every element.
fn isothermal() -> World {
    let eb = 2.5;
    let mut e = bands(3);
    add_room(&mut e, DVec3::ZERO, DVec3::ONE, 2, false, |p| {
        let rho = 0.1 + 0.8 * ((p * 7) % 11) as f64 / 10.0;
        (rho, (1.0 - rho) * eb)
    });
    let grid = ZoneGrid { origin: [0.0; 3], cell: [1.0 / 3.0; 3], dims: [3, 3, 3] };
    set_grid(&mut e, grid, |c| if c == 13 { None } else { Some((0.3 + 0.2 * c as f64, 0.2 + 0.7 * ((c * 5) % 7) as f64 / 6.0, eb)) });
    // Per band the same Kt, different albedo is allowed: make band 2's albedo differ.
    for k in 0..e.zone_count() {
        e.zone_albedo[k * 3 + 2] = 0.5;
    }
    e.check_shapes().unwrap();
    World::new(e)
}

#[test]
fn isothermal_enclosure_radiance_is_eb_over_pi() {
    let w = isothermal();
    let g = &w.groups[0];
    let eb = 2.5;
    let mut rng = Rng::new(3);
    for band in 0..3 {
        let mut xs = vec![];
        for _ in 0..20_000 {
            let o = DVec3::new(0.1 + 0.8 * rng.f64(), 0.1 + 0.8 * rng.f64(), 0.1 + 0.8 * rng.f64());
            let l = w.radiance(g, Ray::new(o, uniform_sphere(&mut rng)), Start::CAMERA, &mut rng);
            xs.push(l[band]);
        }
        let (m, se) = stats(&xs);
        assert!((m - eb / PI).abs() < 4.0 * se, "band {band}: L = {m} +- {se}, want {}", eb / PI);
        assert!(se < 0.02 * eb / PI, "the estimate is too noisy to test: {se}");
    }
}

#[test]
fn isothermal_enclosure_radiosities_are_eb() {
    let w = isothermal();
    let g = &w.groups[0];
    let eb = 2.5;
    let e = &w.elements;
    let mut rng = Rng::new(4);
    for i in 0..e.element_count() {
        let xs: Vec<Spec> = (0..3000)
            .map(|_| if i < e.patch_count() { w.patch_radiosity(g, i, &mut rng) } else { w.zone_radiosity(g, i - e.patch_count(), &mut rng) })
            .collect();
        for band in 0..3 {
            let v: Vec<f64> = xs.iter().map(|s| s[band]).collect();
            let (m, se) = stats(&v);
            assert!((m - eb).abs() < 4.0 * se, "element {i} band {band}: B = {m} +- {se}, want {eb}");
        }
    }
}

#[test]
fn isothermal_slab_emissivity_is_one_minus_two_e3() {
    // A non-scattering slab z in [0, d], width W = 200 d, Kt = tau / d in two layers, E = Eb.
    // The flux arriving at the centre of its top face from below, over Eb, is 1 - 2 E3(tau) for
    // the infinite slab; the finite width loses at most the cosine-weighted share of directions
    // leaving through the sides, 1 / (1 + (W / 2d)^2) = 1e-4 (bias bound).
    let d = 0.01;
    let wdt = 200.0 * d;
    let eb = 1.0;
    for tau in [0.1, 1.0, 3.0] {
        let mut e = bands(1);
        let grid = ZoneGrid { origin: [-wdt / 2.0, -wdt / 2.0, 0.0], cell: [wdt, wdt, d / 2.0], dims: [1, 1, 2] };
        set_grid(&mut e, grid, |_| Some((tau / d, 0.0, eb)));
        let w = World::new(e);
        let g = &w.groups[0];
        let mut rng = Rng::new(9);
        let xs: Vec<f64> = (0..40_000).map(|_| w.irradiance(g, DVec3::new(0.0, 0.0, d), DVec3::new(0.0, 0.0, -1.0), u32::MAX, &mut rng)[0] / eb).collect();
        let (m, se) = stats(&xs);
        let want = closed::slab_emissivity(tau);
        let bias = 1.0 / (1.0 + (wdt / (2.0 * d)).powi(2));
        assert!((m - want).abs() < 4.0 * se + bias, "tau {tau}: {m} +- {se}, want {want}");
    }
}

#[test]
fn next_event_estimation_matches_the_point_to_square_view_factor() {
    // A Lambertian square emitter (side a, E = pi, black) facing down at height h over a point
    // on its axis, in vacuum. The view factor from the point is F = (4/pi) s atan(s) with
    // s = X / sqrt(1 + X^2), X = a / (2h) (four corner rectangles, Howell's catalogue B-3), so
    // H = E F. The NEE estimate and a pure hit-counting estimate must both agree with it.
    let mut e = bands(1);
    let (a, h) = (0.4, 0.3);
    let base = 0u32;
    e.vertices = vec![[-a / 2.0, h, -a / 2.0], [a / 2.0, h, -a / 2.0], [a / 2.0, h, a / 2.0], [-a / 2.0, h, a / 2.0]];
    e.patch_vertices = vec![[base, base + 1, base + 2, base + 3]];
    e.patch_area = vec![a * a];
    e.patch_normal = vec![[0.0, -1.0, 0.0]];
    e.patch_centroid = vec![[0.0, h, 0.0]];
    e.patch_surface = vec![0];
    e.patch_reflectance = vec![0.0];
    e.patch_emission = vec![PI];
    let w = World::new(e);
    let g = &w.groups[0];
    let x = a / (2.0 * h);
    let s = x / (1.0 + x * x).sqrt();
    let f = (2.0 / PI) * 2.0 * s * s.atan();
    let want = PI * f;
    let mut rng = Rng::new(8);
    let p = DVec3::ZERO;
    let nee: Vec<f64> = (0..20_000).map(|_| w.irradiance(g, p, DVec3::Y, u32::MAX, &mut rng)[0]).collect();
    let (m, se) = stats(&nee);
    assert!((m - want).abs() < 4.0 * se, "NEE: {m} +- {se}, want {want}");
    // A camera-style estimate (emission counted on hit, no NEE): pi * L over cosine directions.
    let hits: Vec<f64> = (0..100_000).map(|_| PI * w.radiance(g, Ray::new(p, cosine_hemisphere(DVec3::Y, &mut rng)), Start::CAMERA, &mut rng)[0]).collect();
    let (m2, se2) = stats(&hits);
    assert!((m2 - want).abs() < 4.0 * se2, "hits: {m2} +- {se2}, want {want}");
}

#[test]
fn bands_with_different_kt_are_traced_apart() {
    let mut e = bands(3);
    let grid = ZoneGrid { origin: [0.0; 3], cell: [1.0; 3], dims: [1, 1, 1] };
    set_grid(&mut e, grid, |_| Some((1.0, 0.0, 1.0)));
    e.zone_kt[1] = 2.0;
    let w = World::new(e);
    let groups: Vec<Vec<usize>> = w.groups.iter().map(|g| g.bands.clone()).collect();
    assert_eq!(groups, vec![vec![0, 2], vec![1]]);
}

#[test]
fn an_emitting_box_off_the_zone_grid_is_traced_exactly() {
    // A non-scattering emitting box [0.23, 0.71]^3 (Kt 2, E 3) inside a grid of 0.1 m zones
    // ([0.2, 0.8]^3): the zones cut it, but the reference traces the box itself. Seen head on
    // along -z: L = (E / pi) (1 - exp(-Kt d)), d = 0.48.
    let (lo, hi, kt, em) = (0.23, 0.71, 2.0, 3.0);
    let mut e = bands(2);
    let grid = ZoneGrid { origin: [0.2; 3], cell: [0.1; 3], dims: [6, 6, 6] };
    // The zones of the resampled box: Kt times the covered fraction of each cell.
    let cover = |i: u32| ((0.2 + 0.1 * (i + 1) as f64).min(hi) - (0.2 + 0.1 * i as f64).max(lo)).max(0.0) / 0.1;
    set_grid(&mut e, grid, |c| {
        let [i, j, k] = grid.coords(c);
        let f = cover(i) * cover(j) * cover(k);
        (f > 0.0).then_some((kt * f, 0.0, em))
    });
    e.check_shapes().unwrap();
    let medium = FineMedium::from_boxes(2, vec![([lo; 3], [hi; 3], vec![kt; 2], vec![0.0; 2], vec![em; 2])]);
    let w = World::with_medium(e, medium);
    assert_eq!(w.groups.len(), 1);
    let g = &w.groups[0];
    // Transmittance: the optical depth along any ray through the box is Kt times the chord.
    let ray = Ray::new(DVec3::new(0.3, 0.6, 2.0), DVec3::new(0.0, 0.0, -1.0));
    assert!((w.optical_depth(g, &ray, 0.0, 10.0) - kt * (hi - lo)).abs() < 1e-12);
    let mut rng = Rng::new(21);
    for (x, y) in [(0.3, 0.6), (0.25, 0.7), (0.5, 0.5)] {
        let ray = Ray::new(DVec3::new(x, y, 2.0), DVec3::new(0.0, 0.0, -1.0));
        let xs: Vec<f64> = (0..100_000).map(|_| w.radiance(g, ray, Start::CAMERA, &mut rng)[0]).collect();
        let (m, se) = stats(&xs);
        let want = closed::emitting_path_radiance(em, kt * (hi - lo));
        assert!((m - want).abs() < 3.0 * se, "at ({x}, {y}): L = {m} +- {se}, want {want}");
    }
    // The zones themselves would give another answer there: the ray at x = 0.25 crosses cells
    // that are only 70 % covered along x.
    let zones = World::new(w.elements.clone());
    let zray = Ray::new(DVec3::new(0.25, 0.6, 2.0), DVec3::new(0.0, 0.0, -1.0));
    let tz = zones.optical_depth(&zones.groups[0], &zray, 0.0, 10.0);
    assert!((tz - 0.7 * kt * (hi - lo)).abs() < 1e-9, "{tz}");
}

#[test]
fn isothermal_enclosure_with_a_box_off_the_zone_grid_has_zone_radiosities_eb() {
    // A closed isothermal room with a scattering box [0.23, 0.71]^3 emitting Eb, zones of 0.1 m
    // holding its volume average: every zone's radiosity (the Kt-weighted mean over its cell) is
    // Eb, partly covered cells included.
    let eb = 1.5;
    let (lo, hi, kt) = (0.23, 0.71, 3.0);
    let mut e = bands(1);
    add_room(&mut e, DVec3::ZERO, DVec3::ONE, 1, false, |p| {
        let rho = 0.3 + 0.1 * p as f64;
        (rho, (1.0 - rho) * eb)
    });
    let grid = ZoneGrid { origin: [0.0; 3], cell: [0.1; 3], dims: [10, 10, 10] };
    let cover = |i: u32| ((0.1 * (i + 1) as f64).min(hi) - (0.1 * i as f64).max(lo)).max(0.0) / 0.1;
    set_grid(&mut e, grid, |c| {
        let [i, j, k] = grid.coords(c);
        let f = cover(i) * cover(j) * cover(k);
        (f > 0.0).then_some((kt * f, 0.6, eb))
    });
    let medium = FineMedium::from_boxes(1, vec![([lo; 3], [hi; 3], vec![kt], vec![0.6], vec![eb])]);
    let w = World::with_medium(e, medium);
    let g = &w.groups[0];
    let mut rng = Rng::new(22);
    let e = &w.elements;
    // A fully covered zone, and zones covered 70 %, 10 % (corner) along their axes.
    let cells = [grid.linear(4, 4, 4), grid.linear(2, 4, 4), grid.linear(7, 7, 7), grid.linear(2, 2, 2)];
    for c in cells {
        let k = e.cell_zone[c as usize] as usize;
        let xs: Vec<f64> = (0..4000).map(|_| w.zone_radiosity(g, k, &mut rng)[0]).collect();
        let (m, se) = stats(&xs);
        assert!((m - eb).abs() < 4.0 * se, "cell {:?}: B = {m} +- {se}, want {eb}", grid.coords(c));
    }
}
