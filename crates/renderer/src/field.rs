//! The radiosity field the renderer shows: per element (`flat`) or interpolated (`smooth`).
//!
//! Everything here is built once per run from the elements and the solution, then shared by every
//! frame: per-patch-corner radiosities for the surfaces and per-grid-corner radiosities for the
//! zones.
//!
//! **Surfaces (smooth).** The radiosity at a patch corner is the area-weighted mean of the
//! radiosities of the patches that share that vertex, come from the same scene surface, and face
//! the same way to within [`CREASE_COS`] (so that the two sides of a two-sided surface, or two
//! faces of a box that share an edge, are never blended). Inside the patch it is interpolated with
//! the hit's corner weights (bilinear on quads, barycentric on triangles). On a plane meshed into
//! patches of a regular grid, a linear radiosity sampled at the patch centroids is reproduced exactly
//! at interior vertices.
//!
//! **Zones (smooth, seed eq. 33).** The radiosity at a grid corner is the mean of the non-empty
//! zones among the (up to) eight cells around it. Inside a zone it is trilinear in those corners;
//! along a ray segment through the zone it is taken linear between the segment's entry and exit
//! values, which eq. 33 integrates in closed form ([`crate::integrate`]). A field that is linear
//! in the zone centres is reproduced exactly wherever all eight cells around each corner of the
//! cell are zones (the grid interior).
//!
//! **Zones (hybrid).** The corner means flatten a peak: a zone brighter than its neighbours (the
//! core of a flame, the fog right around a light) gets a trilinear field whose mean over the cell
//! is the mean of its eight corners, below its own value, and its neighbours are raised. The
//! hybrid mode adds to each zone's field the constant [`Field::zone_offset`] (its value minus the
//! mean of its corners), so that the field's mean over every zone is the solve's value again
//! (clamped at 0; a linear field has offset 0 and stays exact). The field is then continuous
//! inside a zone but may step at its faces. Measured (main cameras, block relMAE against the
//! references): blender-fire 1.93 -> 1.36 %, cornell-fog 0.55 -> 0.51 %, cornell-thick-block
//! 0.31 -> 0.26 %. The same constant per patch was tried on the surfaces and not kept: it brings
//! back every patch's own Monte Carlo noise as steps between patches (cornell-clear 0.23 ->
//! 0.30 %).

use crate::RenderError;
use zonal_core::{DVec3, Elements, ZoneGrid, NO_VERTEX, VACUUM};
use zonal_scene::RenderMode;

/// Patches sharing a vertex are averaged only when their normals' dot product is at least this
/// (cos 45°): a crease angle that keeps opposite sides and box edges apart.
pub const CREASE_COS: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// The radiosity field of one solve, ready for rendering.
#[derive(Clone, Debug)]
pub struct Field {
    /// Number of bands.
    pub bands: usize,
    /// Flat or smooth.
    pub mode: RenderMode,
    /// Per patch and band: B (W/m^2).
    pub patch_b: Vec<f64>,
    /// Per patch, corner (4) and band: interpolated B at the corner (smooth mode).
    pub patch_corner_b: Vec<f64>,
    /// The zone grid, if any.
    pub grid: Option<ZoneGrid>,
    /// Per grid cell: zone index or [`VACUUM`].
    pub cell_zone: Vec<u32>,
    /// Per zone and band: Kt (1/m).
    pub zone_kt: Vec<f64>,
    /// Per zone and band: B (W/m^2).
    pub zone_b: Vec<f64>,
    /// Per grid corner (`(nx+1) (ny+1) (nz+1)`, x fastest) and band: mean B of the zones around it.
    pub grid_corner_b: Vec<f64>,
    /// Hybrid mode only (else empty), per zone and band: the zone's value minus the mean of its
    /// trilinear field over the cell (the mean of its eight corner values), added inside it.
    pub zone_offset: Vec<f64>,
}

impl Field {
    /// Builds the field from `e` and one radiosity vector `[P + Z]` per band.
    pub fn new(e: &Elements, radiosity: &[Vec<f64>], mode: RenderMode) -> Result<Field, RenderError> {
        Self::new_weighted(e, radiosity, mode, None)
    }

    /// [`Field::new`] with per-patch weights in the vertex means (`None`: the areas). Any mode
    /// other than `flat` builds the smooth corner values.
    pub fn new_weighted(e: &Elements, radiosity: &[Vec<f64>], mode: RenderMode, patch_weight: Option<&[f64]>) -> Result<Field, RenderError> {
        let nb = e.band_count();
        let (np, nz) = (e.patch_count(), e.zone_count());
        if radiosity.len() != nb {
            return Err(RenderError::Input(format!("{} radiosity vectors for {nb} bands", radiosity.len())));
        }
        if let Some((b, v)) = radiosity.iter().enumerate().find(|(_, v)| v.len() != np + nz) {
            return Err(RenderError::Input(format!("band {b}: {} radiosities for {} elements (P {np} + Z {nz})", v.len(), np + nz)));
        }
        e.check_shapes().map_err(RenderError::Input)?;
        // Element-major, band-fastest copies.
        let mut patch_b = vec![0.0; np * nb];
        let mut zone_b = vec![0.0; nz * nb];
        for (b, v) in radiosity.iter().enumerate() {
            for i in 0..np {
                patch_b[i * nb + b] = v[i];
            }
            for k in 0..nz {
                zone_b[k * nb + b] = v[np + k];
            }
        }
        let (patch_corner_b, grid_corner_b) = match mode {
            RenderMode::Flat => (vec![], vec![]),
            RenderMode::Smooth | RenderMode::Hybrid | RenderMode::Baked => {
                let hybrid = matches!(mode, RenderMode::Hybrid | RenderMode::Baked);
                (patch_corners(e, &patch_b, patch_weight.unwrap_or(&e.patch_area), hybrid), grid_corners(e, &zone_b, hybrid))
            }
        };
        let zone_offset = if matches!(mode, RenderMode::Hybrid | RenderMode::Baked) { zone_offsets(e, &zone_b, &grid_corner_b) } else { vec![] };
        Ok(Field { bands: nb, mode, patch_b, patch_corner_b, grid: e.grid, cell_zone: e.cell_zone.clone(), zone_kt: e.zone_kt.clone(), zone_b, grid_corner_b, zone_offset })
    }

    /// Writes B at a surface point of `patch` with corner `weights` into `out` (one per band).
    #[inline]
    pub fn surface_b(&self, patch: u32, weights: &[f64; 4], out: &mut [f64]) {
        let nb = self.bands;
        let p = patch as usize;
        match self.mode {
            RenderMode::Flat => out.copy_from_slice(&self.patch_b[p * nb..(p + 1) * nb]),
            RenderMode::Smooth | RenderMode::Hybrid | RenderMode::Baked => {
                out.fill(0.0);
                for (c, &w) in weights.iter().enumerate() {
                    if w != 0.0 {
                        let base = (p * 4 + c) * nb;
                        for (o, &v) in out.iter_mut().zip(&self.patch_corner_b[base..base + nb]) {
                            *o += w * v;
                        }
                    }
                }
            }
        }
    }

    /// Writes the trilinear B at point `p` of grid cell `cell` into `out` (smooth mode; in hybrid
    /// mode plus the zone's offset, at least 0).
    #[inline]
    pub fn zone_b_at(&self, grid: &ZoneGrid, cell: u32, p: DVec3, out: &mut [f64]) {
        let nb = self.bands;
        trilinear(grid, &self.grid_corner_b, cell, p, out);
        if !self.zone_offset.is_empty() {
            let z = self.cell_zone[cell as usize];
            if z != VACUUM {
                let z = z as usize;
                for (o, &d) in out.iter_mut().zip(&self.zone_offset[z * nb..(z + 1) * nb]) {
                    *o = (*o + d).max(0.0);
                }
            }
        }
    }
}

/// The trilinear interpolation of the per-corner values `corner_b` (band-fastest) at point `p` of
/// grid cell `cell` into `out` (one value per band).
#[inline]
fn trilinear(grid: &ZoneGrid, corner_b: &[f64], cell: u32, p: DVec3, out: &mut [f64]) {
    let c = grid.coords(cell);
    let f = ((p - grid.cell_min(cell)) / DVec3::from(grid.cell)).clamp(DVec3::ZERO, DVec3::ONE);
    let (cx, cy) = (grid.dims[0] as usize + 1, grid.dims[1] as usize + 1);
    trilinear_in(corner_b, cx, cy, c[0] as usize + cx * (c[1] as usize + cy * c[2] as usize), f, out);
}

/// Trilinear interpolation at fraction `f` of the cell whose first corner is node `base` of a node
/// grid `cx` by `cy` by any (x fastest; values band-fastest) into `out`.
#[inline]
pub(crate) fn trilinear_in<T: Copy + Into<f64>>(values: &[T], cx: usize, cy: usize, base: usize, f: DVec3, out: &mut [f64]) {
    let nb = out.len();
    out.fill(0.0);
    for dz in 0..2 {
        let wz = if dz == 1 { f.z } else { 1.0 - f.z };
        for dy in 0..2 {
            let wy = if dy == 1 { f.y } else { 1.0 - f.y };
            for dx in 0..2 {
                let w = wz * wy * if dx == 1 { f.x } else { 1.0 - f.x };
                let i = (base + dx + cx * (dy + cy * dz)) * nb;
                for (o, &v) in out.iter_mut().zip(&values[i..i + nb]) {
                    *o += w * v.into();
                }
            }
        }
    }
}

/// Per zone and band (hybrid mode): `B_z` minus the mean of the trilinear field over its cell,
/// which is the field's value at the cell centre (the mean of the eight corners). Added inside the
/// zone it makes the field's mean over the zone the solve's value again; the corner means alone
/// flatten peaks (the core of a flame) and fill dips.
fn zone_offsets(e: &Elements, zone_b: &[f64], corner_b: &[f64]) -> Vec<f64> {
    let nb = e.band_count();
    let Some(g) = e.grid else { return vec![] };
    let mut out = vec![0.0; e.zone_count() * nb];
    for (k, &cell) in e.zone_cell.iter().enumerate() {
        let o = &mut out[k * nb..(k + 1) * nb];
        trilinear(&g, corner_b, cell, g.cell_center(cell), o);
        for (v, &z) in o.iter_mut().zip(&zone_b[k * nb..(k + 1) * nb]) {
            *v = z - *v;
        }
    }
    out
}

/// Per patch corner and band: the area-weighted mean B over the patches that share the corner's
/// vertex, the surface and (within the crease angle) the facing.
///
/// With `extrapolate` (the hybrid mode), a vertex on the boundary of its surface (where the
/// patches around it do not close a full turn: a room's edges and corners) takes instead the value
/// at the vertex of the weighted least-squares plane through the centroids of the patches within
/// two rings of it: a linear field is then reproduced at boundary vertices too, where the mean
/// would hold the value of half a patch inside. It is clamped to [0, 2 max] of the patches around it.
fn patch_corners(e: &Elements, patch_b: &[f64], weight: &[f64], extrapolate: bool) -> Vec<f64> {
    let nb = e.band_count();
    let np = e.patch_count();
    // Incidence lists vertex -> patches (CSR).
    let mut start = vec![0usize; e.vertices.len() + 1];
    for pv in &e.patch_vertices {
        for &v in pv.iter().filter(|&&v| v != NO_VERTEX) {
            start[v as usize + 1] += 1;
        }
    }
    for v in 0..e.vertices.len() {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut incident = vec![0u32; start[e.vertices.len()]];
    for (p, pv) in e.patch_vertices.iter().enumerate() {
        for &v in pv.iter().filter(|&&v| v != NO_VERTEX) {
            incident[fill[v as usize]] = p as u32;
            fill[v as usize] += 1;
        }
    }
    let mut out = vec![0.0; np * 4 * nb];
    let mut sum = vec![0.0; nb];
    for p in 0..np {
        let n = DVec3::from(e.patch_normal[p]);
        for (c, &v) in e.patch_vertices[p].iter().enumerate() {
            if v == NO_VERTEX {
                continue;
            }
            sum.fill(0.0);
            let mut area = 0.0;
            for &q in &incident[start[v as usize]..start[v as usize + 1]] {
                let q = q as usize;
                if e.patch_surface[q] != e.patch_surface[p] || DVec3::from(e.patch_normal[q]).dot(n) < CREASE_COS {
                    continue;
                }
                let a = weight[q];
                area += a;
                for (s, &b) in sum.iter_mut().zip(&patch_b[q * nb..(q + 1) * nb]) {
                    *s += a * b;
                }
            }
            let dst = &mut out[(p * 4 + c) * nb..(p * 4 + c + 1) * nb];
            if extrapolate && area > 0.0 && is_boundary(e, v, p, &incident[start[v as usize]..start[v as usize + 1]]) {
                let ring1 = &incident[start[v as usize]..start[v as usize + 1]];
                let mut ring: Vec<usize> = vec![];
                for &q in ring1 {
                    for &w in e.patch_vertices[q as usize].iter().filter(|&&w| w != NO_VERTEX) {
                        for &r in &incident[start[w as usize]..start[w as usize + 1]] {
                            let r = r as usize;
                            if e.patch_surface[r] == e.patch_surface[p] && DVec3::from(e.patch_normal[r]).dot(n) >= CREASE_COS && weight[r] > 0.0 && !ring.contains(&r) {
                                ring.push(r);
                            }
                        }
                    }
                }
                if fit_plane(e, v, n, &ring, weight, patch_b, dst) {
                    for (b, d) in dst.iter_mut().enumerate() {
                        let hi = ring1.iter().map(|&q| patch_b[q as usize * nb + b]).fold(0.0f64, f64::max);
                        *d = d.clamp(0.0, 2.0 * hi);
                    }
                    continue;
                }
            }
            if area > 0.0 {
                for (d, s) in dst.iter_mut().zip(&sum) {
                    *d = s / area;
                }
            } else {
                // A degenerate (zero-area) patch: show its own value.
                dst.copy_from_slice(&patch_b[p * nb..(p + 1) * nb]);
            }
        }
    }
    out
}

/// True when the patches of `p`'s surface and facing around vertex `v` do not close a full turn.
fn is_boundary(e: &Elements, v: u32, p: usize, ring: &[u32]) -> bool {
    let n = DVec3::from(e.patch_normal[p]);
    let x = e.vertex(v);
    let mut angle = 0.0;
    for &q in ring {
        let q = q as usize;
        if e.patch_surface[q] != e.patch_surface[p] || DVec3::from(e.patch_normal[q]).dot(n) < CREASE_COS {
            continue;
        }
        let pv: Vec<u32> = e.patch_vertices[q].iter().copied().filter(|&w| w != NO_VERTEX).collect();
        let Some(k) = pv.iter().position(|&w| w == v) else { continue };
        let a = e.vertex(pv[(k + 1) % pv.len()]) - x;
        let b = e.vertex(pv[(k + pv.len() - 1) % pv.len()]) - x;
        angle += a.angle_between(b);
    }
    angle < std::f64::consts::TAU * 0.99
}

/// The weighted least-squares plane `a + g . (x - x_v)` in the tangent plane of `n` through the
/// centroids of `ring`, evaluated at vertex `v` into `out` (per band). False when the centroids do
/// not span the plane.
fn fit_plane(e: &Elements, v: u32, n: DVec3, ring: &[usize], weight: &[f64], values: &[f64], out: &mut [f64]) -> bool {
    let nb = out.len();
    let x0 = e.vertex(v);
    let (t, b) = zonal_core::geom::basis(n);
    // Normal equations M [a, gu, gw] = r per band.
    let mut m = [[0.0f64; 3]; 3];
    let mut scale = 0.0f64;
    for &q in ring {
        let d = DVec3::from(e.patch_centroid[q]) - x0;
        scale = scale.max(d.length());
    }
    if !(scale > 0.0) {
        return false;
    }
    let basis_of = |q: usize| {
        let d = (DVec3::from(e.patch_centroid[q]) - x0) / scale;
        [1.0, d.dot(t), d.dot(b)]
    };
    for &q in ring {
        let f = basis_of(q);
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += weight[q] * f[i] * f[j];
            }
        }
    }
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if !(det.abs() > 1e-6 * m[0][0].powi(3)) {
        return false;
    }
    for (band, o) in out.iter_mut().enumerate().take(nb) {
        let mut r = [0.0f64; 3];
        for &q in ring {
            let f = basis_of(q);
            let y = values[q * nb + band];
            for i in 0..3 {
                r[i] += weight[q] * f[i] * y;
            }
        }
        // Cramer's rule for the constant term.
        let num = r[0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (r[1] * m[2][2] - m[1][2] * r[2]) + m[0][2] * (r[1] * m[2][1] - m[1][1] * r[2]);
        *o = num / det;
    }
    true
}

/// Per grid corner and band: the mean B of the zones among the up to eight cells around it
/// (0 where all of them are vacuum; such corners are never interpolated from).
///
/// With `extrapolate` (hybrid mode), a corner that not all eight cells around it share as zones
/// (the medium's boundary) takes the value at the corner of the weighted least-squares linear
/// function through the centres of the zones within two cells of it, clamped to [0, 2 max] of the
/// zones around it: a linear field is then reproduced up to the medium's boundary.
fn grid_corners(e: &Elements, zone_b: &[f64], extrapolate: bool) -> Vec<f64> {
    let nb = e.band_count();
    let Some(g) = e.grid else { return vec![] };
    let [nx, ny, nz] = g.dims.map(|d| d as usize);
    let (cx, cy, cz) = (nx + 1, ny + 1, nz + 1);
    let mut out = vec![0.0; cx * cy * cz * nb];
    let mut count = vec![0u32; cx * cy * cz];
    // Scatter every zone's B to its cell's eight corners, then divide by the counts.
    for k in 0..e.zone_count() {
        let cell = e.zone_cell[k];
        let [i, j, l] = g.coords(cell).map(|c| c as usize);
        for dz in 0..2 {
            for dy in 0..2 {
                for dx in 0..2 {
                    let corner = (i + dx) + cx * ((j + dy) + cy * (l + dz));
                    count[corner] += 1;
                    for b in 0..nb {
                        out[corner * nb + b] += zone_b[k * nb + b];
                    }
                }
            }
        }
    }
    for (corner, &n) in count.iter().enumerate() {
        if n > 0 {
            for b in 0..nb {
                out[corner * nb + b] /= n as f64;
            }
        }
    }
    debug_assert!(e.zone_cell.iter().all(|&c| e.cell_zone[c as usize] != VACUUM));
    if extrapolate {
        let mut fitted = vec![0.0; nb];
        for l in 0..cz {
            for j in 0..cy {
                for i in 0..cx {
                    let corner = i + cx * (j + cy * l);
                    if count[corner] == 0 || count[corner] == 8 {
                        continue;
                    }
                    if fit_corner(e, &g, [i, j, l], zone_b, &mut fitted) {
                        for (b, f) in fitted.iter().enumerate() {
                            let hi = around_max(e, &g, [i, j, l], zone_b, b);
                            out[corner * nb + b] = f.clamp(0.0, 2.0 * hi);
                        }
                    }
                }
            }
        }
    }
    out
}

/// The zones among the cells with coordinates `c - 2 ..= c + 1` per axis around grid corner `c`
/// (two cells on each side).
fn zones_near<'a>(e: &'a Elements, g: &ZoneGrid, c: [usize; 3], reach: usize) -> impl Iterator<Item = (usize, DVec3)> + 'a {
    let g = *g;
    let lo = c.map(|v| v.saturating_sub(reach));
    let hi = [0, 1, 2].map(|a| (c[a] + reach).min(g.dims[a] as usize));
    (lo[2]..hi[2]).flat_map(move |z| (lo[1]..hi[1]).flat_map(move |y| (lo[0]..hi[0]).map(move |x| (x, y, z)))).filter_map(move |(x, y, z)| {
        let cell = g.linear(x as u32, y as u32, z as u32);
        let k = e.cell_zone[cell as usize];
        (k != VACUUM).then(|| (k as usize, g.cell_center(cell)))
    })
}

/// The largest value in band `b` of the zones around corner `c`.
fn around_max(e: &Elements, g: &ZoneGrid, c: [usize; 3], zone_b: &[f64], b: usize) -> f64 {
    let nb = e.band_count();
    zones_near(e, g, c, 1).map(|(k, _)| zone_b[k * nb + b]).fold(0.0, f64::max)
}

/// The least-squares linear function `a + g . (x - corner)` through the zone centres near corner
/// `c`, evaluated at the corner into `out`; false when they do not span 3D.
fn fit_corner(e: &Elements, g: &ZoneGrid, c: [usize; 3], zone_b: &[f64], out: &mut [f64]) -> bool {
    let nb = e.band_count();
    let x0 = DVec3::from(g.origin) + DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * DVec3::from(g.cell);
    let scale = DVec3::from(g.cell);
    let basis = |p: DVec3| {
        let d = (p - x0) / scale;
        [1.0, d.x, d.y, d.z]
    };
    let mut m = [[0.0f64; 4]; 4];
    let mut n = 0;
    for (_, p) in zones_near(e, g, c, 2) {
        let f = basis(p);
        for i in 0..4 {
            for j in 0..4 {
                m[i][j] += f[i] * f[j];
            }
        }
        n += 1;
    }
    if n < 4 {
        return false;
    }
    // Solve M x = r by Gaussian elimination with partial pivoting, once per band.
    for (b, o) in out.iter_mut().enumerate() {
        let mut a = m;
        let mut r = [0.0f64; 4];
        for (k, p) in zones_near(e, g, c, 2) {
            let f = basis(p);
            for i in 0..4 {
                r[i] += f[i] * zone_b[k * nb + b];
            }
        }
        for col in 0..4 {
            let piv = (col..4).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs())).unwrap_or(col);
            if a[piv][col].abs() < 1e-9 * m[0][0] {
                return false;
            }
            a.swap(col, piv);
            r.swap(col, piv);
            for row in col + 1..4 {
                let f = a[row][col] / a[col][col];
                for k in col..4 {
                    a[row][k] -= f * a[col][k];
                }
                r[row] -= f * r[col];
            }
        }
        let mut x = [0.0f64; 4];
        for row in (0..4).rev() {
            let mut v = r[row];
            for k in row + 1..4 {
                v -= a[row][k] * x[k];
            }
            x[row] = v / a[row][row];
        }
        *o = x[0];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{box_medium, plane, with_vacuum};

    #[test]
    fn constant_fields_stay_constant() {
        let mut e = box_medium([4, 3, 5], [0.0; 3], [0.25; 3], 1.0, 2);
        // Knock out a few zones: the corner means must still be the constant.
        e = with_vacuum(e, &[0, 7, 13]);
        let np = e.patch_count();
        let nz = e.zone_count();
        let rad = vec![vec![3.5; np + nz], vec![0.25; np + nz]];
        let f = Field::new(&e, &rad, RenderMode::Smooth).unwrap();
        let g = e.grid.unwrap();
        let mut out = [0.0; 2];
        for &cell in &e.zone_cell {
            for p in [g.cell_min(cell), g.cell_center(cell), g.cell_min(cell) + DVec3::new(0.25, 0.1, 0.2)] {
                f.zone_b_at(&g, cell, p, &mut out);
                assert!((out[0] - 3.5).abs() < 1e-14 && (out[1] - 0.25).abs() < 1e-15, "{out:?}");
            }
        }
        let pl = plane(5, 4, 2);
        let rad = vec![vec![7.0; pl.patch_count()], vec![0.5; pl.patch_count()]];
        let f = Field::new(&pl, &rad, RenderMode::Smooth).unwrap();
        for p in 0..pl.patch_count() as u32 {
            f.surface_b(p, &[0.1, 0.2, 0.3, 0.4], &mut out);
            assert!((out[0] - 7.0).abs() < 1e-14 && (out[1] - 0.5).abs() < 1e-15);
        }
    }

    /// A linear function of position, and a 5 x 4 x 6 grid medium whose zone radiosities are it
    /// at the zone centres.
    pub(super) fn lin(p: DVec3) -> f64 {
        2.0 + 3.0 * p.x - 1.5 * p.y + 0.5 * p.z
    }

    pub(super) fn linear_zone_box() -> (Elements, ZoneGrid, Vec<f64>) {
        let e = box_medium([5, 4, 6], [0.1, -0.2, 0.3], [0.2, 0.25, 0.15], 1.0, 1);
        let g = e.grid.unwrap();
        let np = e.patch_count();
        let mut rad = vec![0.0; np + e.zone_count()];
        for (k, &c) in e.zone_cell.iter().enumerate() {
            rad[np + k] = lin(g.cell_center(c));
        }
        (e, g, rad)
    }

    #[test]
    fn linear_zone_field_is_exact_in_the_grid_interior() {
        let (e, g, rad) = linear_zone_box();
        let f = Field::new(&e, &[rad], RenderMode::Smooth).unwrap();
        let mut out = [0.0];
        let mut checked = 0;
        for &cell in &e.zone_cell {
            let c = g.coords(cell);
            // Interior cells: every corner has all eight cells around it.
            if (0..3).all(|a| c[a] >= 1 && c[a] + 2 <= g.dims[a]) {
                for r in [DVec3::new(0.1, 0.7, 0.3), DVec3::new(0.9, 0.0, 1.0), DVec3::splat(0.5)] {
                    let p = g.cell_min(cell) + r * DVec3::from(g.cell);
                    f.zone_b_at(&g, cell, p, &mut out);
                    assert!((out[0] - lin(p)).abs() < 1e-13, "{out:?} vs {}", lin(p));
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 3 * 3 * 2 * 4);
    }

    #[test]
    fn linear_surface_field_is_exact_at_interior_vertices_and_sides_stay_apart() {
        let e = plane(6, 5, 1);
        let lin = |p: DVec3| 1.0 + 2.0 * p.x + 0.5 * p.y;
        let rad: Vec<f64> = e.patch_centroid.iter().map(|&c| lin(DVec3::from(c))).collect();
        let f = Field::new(&e, &[rad.clone()], RenderMode::Smooth).unwrap();
        let mut out = [0.0];
        for p in 0..e.patch_count() {
            for (c, &v) in e.patch_vertices[p].iter().enumerate() {
                let x = e.vertex(v);
                if x.x > 1e-9 && x.x < 1.0 - 1e-9 && x.y > 1e-9 && x.y < 1.0 - 1e-9 {
                    let mut w = [0.0; 4];
                    w[c] = 1.0;
                    f.surface_b(p as u32, &w, &mut out);
                    assert!((out[0] - lin(x)).abs() < 1e-13);
                }
            }
        }
        // The same plane made two-sided: a second patch per cell with the reversed normal sharing
        // the vertices, radiosity 100. Neither side leaks into the other.
        let mut two = e.clone();
        let n = e.patch_count();
        for p in 0..n {
            let [a, b, c, d] = e.patch_vertices[p];
            two.patch_vertices.push([a, d, c, b]);
            two.patch_normal.push([0.0, 0.0, -1.0]);
            two.patch_area.push(e.patch_area[p]);
            two.patch_centroid.push(e.patch_centroid[p]);
            two.patch_surface.push(e.patch_surface[p]);
            two.patch_reflectance.push(0.5);
            two.patch_emission.push(0.0);
        }
        let mut rad2 = rad.clone();
        rad2.extend(std::iter::repeat_n(100.0, n));
        let f = Field::new(&two, &[rad2], RenderMode::Smooth).unwrap();
        for p in 0..n {
            f.surface_b(p as u32, &[0.25; 4], &mut out);
            assert!(out[0] < 10.0);
            f.surface_b((p + n) as u32, &[0.25; 4], &mut out);
            assert!((out[0] - 100.0).abs() < 1e-12);
        }
    }

    #[test]
    fn mismatched_solutions_are_refused() {
        let e = plane(2, 2, 1);
        let err = Field::new(&e, &[vec![1.0; 3]], RenderMode::Flat).unwrap_err();
        assert!(err.to_string().contains("3 radiosities for 4 elements"), "{err}");
        let err = Field::new(&e, &[vec![1.0; 4], vec![1.0; 4]], RenderMode::Flat).unwrap_err();
        assert!(err.to_string().contains("2 radiosity vectors for 1 bands"), "{err}");
    }
}

#[cfg(test)]
mod extrapolation_tests {
    use super::*;
    use crate::synthetic::plane;

    /// Hybrid mode: a linear field in the zone centres is reproduced at every grid corner,
    /// boundary corners included; the seed's mean is off there.
    #[test]
    fn linear_zone_field_is_exact_at_boundary_corners_in_hybrid_mode() {
        use super::tests::{lin, linear_zone_box};
        let (e, g, rad) = linear_zone_box();
        let f = Field::new(&e, &[rad.clone()], RenderMode::Hybrid).unwrap();
        let smooth = Field::new(&e, &[rad], RenderMode::Smooth).unwrap();
        let mut out = [0.0];
        let mut worst_smooth = 0.0f64;
        for &cell in &e.zone_cell {
            for r in [DVec3::ZERO, DVec3::ONE, DVec3::new(1.0, 0.0, 0.5), DVec3::splat(0.5)] {
                let p = g.cell_min(cell) + r * DVec3::from(g.cell);
                f.zone_b_at(&g, cell, p, &mut out);
                assert!((out[0] - lin(p)).abs() < 1e-10, "{p:?}: {} vs {}", out[0], lin(p));
                smooth.zone_b_at(&g, cell, p, &mut out);
                worst_smooth = worst_smooth.max((out[0] - lin(p)).abs());
            }
        }
        assert!(worst_smooth > 0.1, "{worst_smooth}");
    }

    /// Hybrid mode: the field's mean over every zone is the solve's value, also at a peak (one
    /// zone of 10 among zones of 1, as the core of a flame), where the corner means alone flatten
    /// it to 2.125 and raise its neighbours to 1.5625. The mean over a cell is taken with 2 x 2 x 2
    /// Gauss-Legendre points (exact for a trilinear field plus a constant).
    #[test]
    fn zone_means_are_the_solved_values_in_hybrid_mode() {
        let e = crate::synthetic::box_medium([5, 4, 6], [0.1, -0.2, 0.3], [0.2, 0.25, 0.15], 1.0, 1);
        let g = e.grid.unwrap();
        let np = e.patch_count();
        let peak = e.zone_cell.iter().position(|&c| g.coords(c) == [2, 2, 3]).unwrap();
        let mut rad = vec![1.0; np + e.zone_count()];
        rad[np + peak] = 10.0;
        let f = Field::new(&e, &[rad.clone()], RenderMode::Hybrid).unwrap();
        let smooth = Field::new(&e, &[rad.clone()], RenderMode::Smooth).unwrap();
        let q = [0.5 - 0.5 / 3f64.sqrt(), 0.5 + 0.5 / 3f64.sqrt()];
        let mean = |f: &Field, cell: u32| {
            let (mut sum, mut out) = (0.0, [0.0]);
            for &x in &q {
                for &y in &q {
                    for &z in &q {
                        f.zone_b_at(&g, cell, g.cell_min(cell) + DVec3::new(x, y, z) * DVec3::from(g.cell), &mut out);
                        assert!(out[0] > 0.0);
                        sum += out[0] / 8.0;
                    }
                }
            }
            sum
        };
        for (k, &cell) in e.zone_cell.iter().enumerate() {
            let (want, got) = (rad[np + k], mean(&f, cell));
            assert!((got - want).abs() < 1e-12 * want, "zone {k}: mean {got} vs {want}");
        }
        let c = e.zone_cell[peak];
        assert!((mean(&smooth, c) - 2.125).abs() < 1e-12, "{}", mean(&smooth, c));
        let beside = e.zone_cell.iter().position(|&c| g.coords(c) == [3, 2, 3]).unwrap();
        assert!((mean(&smooth, e.zone_cell[beside]) - 1.5625).abs() < 1e-12);
    }

    /// Hybrid mode: a linear field sampled at the patch centroids is reproduced at every vertex,
    /// the plane's boundary and corners included (the mean holds half a patch inside there).
    #[test]
    fn linear_surface_field_is_exact_at_boundary_vertices_in_hybrid_mode() {
        let e = plane(6, 5, 1);
        let lin = |p: DVec3| 1.0 + 2.0 * p.x + 0.5 * p.y;
        let rad: Vec<f64> = e.patch_centroid.iter().map(|&c| lin(DVec3::from(c))).collect();
        let f = Field::new(&e, &[rad.clone()], RenderMode::Hybrid).unwrap();
        let smooth = Field::new(&e, &[rad], RenderMode::Smooth).unwrap();
        let mut out = [0.0];
        let (mut boundary, mut worst_smooth) = (0, 0.0f64);
        for p in 0..e.patch_count() {
            for (c, &v) in e.patch_vertices[p].iter().enumerate() {
                let x = e.vertex(v);
                let mut w = [0.0; 4];
                w[c] = 1.0;
                f.surface_b(p as u32, &w, &mut out);
                assert!((out[0] - lin(x)).abs() < 1e-12, "vertex {x:?}: {} vs {}", out[0], lin(x));
                let inner = x.x > 1e-9 && x.x < 1.0 - 1e-9 && x.y > 1e-9 && x.y < 1.0 - 1e-9;
                if !inner {
                    boundary += 1;
                    smooth.surface_b(p as u32, &w, &mut out);
                    worst_smooth = worst_smooth.max((out[0] - lin(x)).abs());
                }
            }
        }
        assert!(boundary > 20);
        // The seed's mean is off there by half a patch's change.
        assert!(worst_smooth > 0.05, "{worst_smooth}");
    }
}
