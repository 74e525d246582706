//! Hand-built element sets for tests and benchmarks (no mesher, no voxelizer needed).
//!
//! Useful for: exact checks of the renderer (known geometry, radiosities set by hand) and
//! benchmarks at the sizes of the reference scenes.
//! Not useful for: anything a scene file should describe; `zonal-voxelize` builds real elements.

use zonal_core::{DVec3, Elements, ZoneGrid, VACUUM};

/// Appends a quad surface meshed into `nu x nv` patches: corner `o`, edges `eu`, `ev`, front
/// normal `eu × ev` (so the corners are counter-clockwise seen from the front), surface index
/// `surface`, reflectance `rho` and emission `emit` per band. Vertices are shared within the
/// surface only.
pub fn add_quad(e: &mut Elements, o: DVec3, eu: DVec3, ev: DVec3, nu: u32, nv: u32, surface: u32, rho: &[f64], emit: &[f64]) {
    let base = e.vertices.len() as u32;
    for j in 0..=nv {
        for i in 0..=nu {
            let p = o + eu * (i as f64 / nu as f64) + ev * (j as f64 / nv as f64);
            e.vertices.push(p.to_array());
        }
    }
    let n = eu.cross(ev);
    let area = n.length() / (nu * nv) as f64;
    let n = n.normalize();
    for j in 0..nv {
        for i in 0..nu {
            let v = |a: u32, b: u32| base + (i + a) + (nu + 1) * (j + b);
            let q = [v(0, 0), v(1, 0), v(1, 1), v(0, 1)];
            let c = q.iter().fold(DVec3::ZERO, |s, &k| s + DVec3::from(e.vertices[k as usize])) * 0.25;
            e.patch_vertices.push(q);
            e.patch_area.push(area);
            e.patch_normal.push(n.to_array());
            e.patch_centroid.push(c.to_array());
            e.patch_surface.push(surface);
            e.patch_reflectance.extend_from_slice(rho);
            e.patch_emission.extend_from_slice(emit);
        }
    }
}

fn bands(nb: usize) -> Vec<String> {
    match nb {
        3 => vec!["R".into(), "G".into(), "B".into()],
        _ => (0..nb).map(|b| format!("b{b}")).collect(),
    }
}

/// The unit square in `z = 0`, front `+z`, meshed into `nx x ny` patches, with `nb` bands.
pub fn plane(nx: u32, ny: u32, nb: usize) -> Elements {
    let mut e = Elements { bands: bands(nb), ..Default::default() };
    add_quad(&mut e, DVec3::ZERO, DVec3::X, DVec3::Y, nx, ny, 0, &vec![0.5; nb], &vec![0.0; nb]);
    e
}

/// Fills every cell of a grid with a zone of extinction `kt` (every band), albedo 0, emission 0.
pub fn add_medium(e: &mut Elements, dims: [u32; 3], origin: [f64; 3], cell: [f64; 3], kt: f64) {
    let nb = e.band_count();
    let g = ZoneGrid { origin, cell, dims };
    e.grid = Some(g);
    e.cell_zone = (0..g.cell_count() as u32).collect();
    e.zone_cell = (0..g.cell_count() as u32).collect();
    e.zone_kt = vec![kt; g.cell_count() * nb];
    e.zone_albedo = vec![0.0; g.cell_count() * nb];
    e.zone_emission = vec![0.0; g.cell_count() * nb];
    e.zone_volume = vec![g.cell_volume(); g.cell_count()];
}

/// A grid medium with no patches: every cell a zone of extinction `kt`, `nb` bands.
pub fn box_medium(dims: [u32; 3], origin: [f64; 3], cell: [f64; 3], kt: f64, nb: usize) -> Elements {
    let mut e = Elements { bands: bands(nb), ..Default::default() };
    add_medium(&mut e, dims, origin, cell, kt);
    e
}

/// Makes the given grid cells vacuum, renumbering the remaining zones in cell order.
pub fn with_vacuum(mut e: Elements, cells: &[u32]) -> Elements {
    let nb = e.band_count();
    let keep: Vec<usize> = (0..e.zone_count()).filter(|&k| !cells.contains(&e.zone_cell[k])).collect();
    let pick = |v: &Vec<f64>, w: usize| keep.iter().flat_map(|&k| v[k * w..(k + 1) * w].to_vec()).collect::<Vec<_>>();
    e.zone_kt = pick(&e.zone_kt, nb);
    e.zone_albedo = pick(&e.zone_albedo, nb);
    e.zone_emission = pick(&e.zone_emission, nb);
    e.zone_volume = pick(&e.zone_volume, 1);
    e.zone_cell = keep.iter().map(|&k| e.zone_cell[k]).collect();
    e.cell_zone.fill(VACUUM);
    for (k, &c) in e.zone_cell.iter().enumerate() {
        e.cell_zone[c as usize] = k as u32;
    }
    e
}

/// The Cornell room of `docs/scenes.md` (three bands R, G, B): five one-sided walls of the unit cube,
/// open at z = 1, each meshed into `n x n` patches, and the light (x, z in [0.4, 0.6] at
/// y = 0.999, facing down, E = 10 pi) as `nl x nl` patches. Surfaces: floor 0, ceiling 1, back 2,
/// left 3 (red), right 4 (green), light 5. With `medium = Some((m, kt))` the cube is also filled
/// with `m^3` zones of extinction `kt`.
pub fn cornell(n: u32, nl: u32, medium: Option<(u32, f64)>) -> Elements {
    let mut e = Elements { bands: bands(3), ..Default::default() };
    let white = [0.725, 0.71, 0.68];
    let red = [0.63, 0.065, 0.05];
    let green = [0.14, 0.45, 0.091];
    let black = [0.0; 3];
    let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
    // floor y = 0, normal +y: eu × ev = z × x = +y.
    add_quad(&mut e, DVec3::ZERO, z, x, n, n, 0, &white, &black);
    // ceiling y = 1, normal -y: x × z = -y.
    add_quad(&mut e, y, x, z, n, n, 1, &white, &black);
    // back z = 0, normal +z: x × y.
    add_quad(&mut e, DVec3::ZERO, x, y, n, n, 2, &white, &black);
    // left x = 0, normal +x: y × z.
    add_quad(&mut e, DVec3::ZERO, y, z, n, n, 3, &red, &black);
    // right x = 1, normal -x: z × y. Corner at (1,0,0) so that its mesh mirrors the left wall's.
    add_quad(&mut e, x, z, y, n, n, 4, &green, &black);
    // light, facing down: x × z = -y.
    let e_light = std::f64::consts::PI * 10.0;
    add_quad(&mut e, DVec3::new(0.4, 0.999, 0.4), 0.2 * x, 0.2 * z, nl, nl, 5, &black, &[e_light; 3]);
    if let Some((m, kt)) = medium {
        let c = 1.0 / m as f64;
        add_medium(&mut e, [m; 3], [0.0; 3], [c; 3], kt);
    }
    e
}

/// Radiosity vectors (one per band, `[P + Z]`) from functions of the element position: patch
/// centroids and zone centres.
pub fn radiosity_from(e: &Elements, patch: impl Fn(usize, usize, DVec3) -> f64, zone: impl Fn(usize, usize, DVec3) -> f64) -> Vec<Vec<f64>> {
    let np = e.patch_count();
    (0..e.band_count())
        .map(|b| {
            let mut v: Vec<f64> = (0..np).map(|i| patch(i, b, DVec3::from(e.patch_centroid[i]))).collect();
            if let Some(g) = e.grid {
                v.extend(e.zone_cell.iter().enumerate().map(|(k, &c)| zone(k, b, g.cell_center(c))));
            }
            v
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builders_are_well_formed() {
        let e = cornell(4, 2, Some((3, 1.5)));
        e.check_shapes().unwrap();
        assert_eq!(e.patch_count(), 5 * 16 + 4);
        assert_eq!(e.zone_count(), 27);
        // Normals point into the room.
        for (i, n) in e.patch_normal.iter().enumerate() {
            let c = DVec3::from(e.patch_centroid[i]);
            let inward = DVec3::splat(0.5) - c;
            assert!(DVec3::from(*n).dot(inward) > 0.0, "patch {i}");
        }
        let total: f64 = e.patch_area.iter().sum();
        assert!((total - 5.04).abs() < 1e-12);
        let v = with_vacuum(box_medium([2, 2, 1], [0.0; 3], [1.0; 3], 2.0, 1), &[1, 2]);
        v.check_shapes().unwrap();
        assert_eq!(v.zone_cell, [0, 3]);
        assert_eq!(v.cell_zone, [0, VACUUM, VACUUM, 1]);
    }
}
