//! Element builders shared by the measurement examples.
#![allow(dead_code)]

use zonal_core::{DVec3, Elements};

/// Appends one patch (3 or 4 corners, counter-clockwise about `normal`), reflectance 0.5, one band.
pub fn patch(e: &mut Elements, c: &[DVec3], normal: DVec3) {
    let base = e.vertices.len() as u32;
    let mut pv = [zonal_core::NO_VERTEX; 4];
    for (k, v) in c.iter().enumerate() { e.vertices.push(v.to_array()); pv[k] = base + k as u32; }
    let area = if c.len() == 4 { 0.5 * ((c[2] - c[0]).cross(c[3] - c[1])).length() } else { 0.5 * (c[1] - c[0]).cross(c[2] - c[0]).length() };
    e.patch_vertices.push(pv);
    e.patch_area.push(area);
    e.patch_normal.push(normal.to_array());
    e.patch_centroid.push((c.iter().copied().sum::<DVec3>() / c.len() as f64).to_array());
    e.patch_surface.push(0);
    e.patch_reflectance.push(0.5);
    e.patch_emission.push(0.0);
}
/// Appends the parallelogram `o + s eu + t ev` as `nu x nv` patches; returns their index range.
pub fn quads(e: &mut Elements, o: DVec3, eu: DVec3, ev: DVec3, nu: usize, nv: usize) -> std::ops::Range<usize> {
    let start = e.patch_count();
    let normal = eu.cross(ev).normalize();
    for j in 0..nv { for i in 0..nu {
        let p = |a: usize, b: usize| o + eu * ((i + a) as f64 / nu as f64) + ev * ((j + b) as f64 / nv as f64);
        patch(e, &[p(0, 0), p(1, 0), p(1, 1), p(0, 1)], normal);
    }}
    start..e.patch_count()
}
