//! The bake against closed forms, quadrature and itself.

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

/// The baked march crosses a smooth 2 x 2 x 2 block of bake cells as one piece. Against the same
/// march cell by cell, a scattering slab (Kt = 1.7, albedo 0.8) under the light seen along camera
/// rays agrees to 2e-3 relative (the blocks' tolerance is 0.5 % of their largest source, on the
/// scattered part only; measured 1.6e-4 with 667 smooth blocks), and some blocks are smooth here.
#[test]
fn coarse_blocks_match_the_cell_by_cell_march() {
    let mut e = light_over_plane();
    let kt = 1.7;
    crate::synthetic::add_medium(&mut e, [16, 16, 16], [0.0, 0.0, 0.0], [0.0625, 0.0625, H / 16.0], kt);
    e.zone_albedo.iter_mut().for_each(|a| *a = 0.8);
    let medium = FineMedium::from_boxes(1, vec![([0.0, 0.0, 0.0], [1.0, 1.0, H], vec![kt], vec![0.8], vec![0.0])]);
    let tracer = Tracer::new(&e);
    let settings = BakeSettings { surface_samples: 4, medium_samples: 128, ..Default::default() };
    let bake = Bake::compute(&e, &tracer, &medium, &settings, &|_| {});
    let n = e.element_count();
    let b: Vec<f64> = (0..n).map(|i| if i < e.patch_count() { e.patch_emission[i] } else { 0.0 }).collect();
    let sampling = crate::Sampling { samples_per_axis: 1, edge_samples_per_axis: 0, light_samples: 1, medium_samples: 1, seed: 0, contrast: f64::INFINITY };
    let mut r = crate::Renderer::baked(&e, &[b], &[vec![0.0; n]], medium, sampling, bake).unwrap();
    let smooth = r.hybrid_parts().and_then(|h| h.baked.as_ref()).and_then(|(_, s)| s.coarse.as_ref()).map_or(0, |c| c.slot.iter().filter(|&&s| s != NO_SOURCE).count());
    let rays: Vec<zonal_core::Ray> = [(0.5, 0.5), (0.1, 0.2), (0.8, 0.35), (0.3, 0.9)]
        .iter()
        .flat_map(|&(x, y)| [zonal_core::Ray::new(DVec3::new(x, y, H - 0.01), -DVec3::Z), zonal_core::Ray::new(DVec3::new(x, y, 0.01), DVec3::new(0.3, 0.2, 1.0).normalize())])
        .collect();
    let march = |r: &crate::Renderer| -> Vec<f64> {
        rays.iter().map(|ray| {
            let mut out = [0.0];
            r.radiance(ray, &mut out);
            out[0]
        }).collect()
    };
    let blocks = march(&r);
    r.hybrid_parts_mut().and_then(|h| h.baked.as_mut()).expect("baked").1.coarse = None;
    let cells = march(&r);
    let worst = blocks.iter().zip(&cells).map(|(a, c)| (a / c - 1.0).abs()).fold(0.0, f64::max);
    eprintln!("{smooth} smooth blocks; blocks against cells: {worst:.1e}");
    assert!(smooth > 0, "no smooth block: the test checks nothing");
    assert!(cells.iter().all(|&c| c > 0.0));
    assert!(worst < 2e-3, "{worst}");
}
