//! The elements of the zonal method: surface patches and volume zones.
//!
//! Element numbering, used by every matrix and solution vector: patches first (`0..P`), then zones
//! (`P..P+Z`). Per-band arrays are flattened element-major, band-fastest: value of element `e` in
//! band `b` is at `e * bands + b`.

use crate::grid::ZoneGrid;
use glam::DVec3;

/// Marks the unused fourth vertex of a triangular patch.
pub const NO_VERTEX: u32 = u32::MAX;
/// Marks a grid cell that holds no zone (vacuum).
pub const VACUUM: u32 = u32::MAX;

/// All patches and zones of a scene (struct of arrays, the layout of the `ELEMENTS` artifact).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Elements {
    /// Band names, in band order.
    pub bands: Vec<String>,
    /// Shared patch vertices (m).
    pub vertices: Vec<[f64; 3]>,
    /// Per patch: indices into `vertices`, counter-clockwise seen from the front (the side the
    /// normal points to); the fourth is [`NO_VERTEX`] for a triangle.
    pub patch_vertices: Vec<[u32; 4]>,
    /// Per patch: area (m^2).
    pub patch_area: Vec<f64>,
    /// Per patch: unit normal of the emitting/reflecting (front) side.
    pub patch_normal: Vec<[f64; 3]>,
    /// Per patch: centroid (m).
    pub patch_centroid: Vec<[f64; 3]>,
    /// Per patch: index of the scene surface it came from.
    pub patch_surface: Vec<u32>,
    /// Per patch and band: diffuse reflectance in [0, 1].
    pub patch_reflectance: Vec<f64>,
    /// Per patch and band: emitted flux density E (W/m^2).
    pub patch_emission: Vec<f64>,
    /// The zone grid, `None` when the scene has no medium.
    pub grid: Option<ZoneGrid>,
    /// Per zone: linear index of its grid cell.
    pub zone_cell: Vec<u32>,
    /// Per zone and band: extinction coefficient Kt (1/m).
    pub zone_kt: Vec<f64>,
    /// Per zone and band: scattering albedo Om = Ks / Kt.
    pub zone_albedo: Vec<f64>,
    /// Per zone and band: emission E (W/m^2); the zone emits `4 Ka E V`.
    pub zone_emission: Vec<f64>,
    /// Per zone: volume (m^3).
    pub zone_volume: Vec<f64>,
    /// Per grid cell: the zone index, or [`VACUUM`]. Empty when there is no grid.
    pub cell_zone: Vec<u32>,
}

/// A reference to one element in the global numbering.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ElementRef {
    /// Patch `i`.
    Patch(u32),
    /// Zone `k`.
    Zone(u32),
}

impl Elements {
    /// Number of bands.
    pub fn band_count(&self) -> usize {
        self.bands.len()
    }
    /// Number of patches P.
    pub fn patch_count(&self) -> usize {
        self.patch_area.len()
    }
    /// Number of zones Z.
    pub fn zone_count(&self) -> usize {
        self.zone_volume.len()
    }
    /// Number of elements P + Z.
    pub fn element_count(&self) -> usize {
        self.patch_count() + self.zone_count()
    }
    /// Global element index to a patch or zone.
    pub fn element(&self, e: usize) -> ElementRef {
        let p = self.patch_count();
        if e < p {
            ElementRef::Patch(e as u32)
        } else {
            ElementRef::Zone((e - p) as u32)
        }
    }
    /// True when patch `i` emits in some band.
    pub fn patch_emits(&self, i: usize) -> bool {
        let nb = self.band_count();
        self.patch_emission[i * nb..(i + 1) * nb].iter().any(|&v| v > 0.0)
    }
    /// True when zone `k` emits in some band (`Ka E = (1 - Om) Kt E > 0`).
    pub fn zone_emits(&self, k: usize) -> bool {
        let nb = self.band_count();
        (k * nb..(k + 1) * nb).any(|i| (1.0 - self.zone_albedo[i]) * self.zone_kt[i] * self.zone_emission[i] > 0.0)
    }
    /// Kt of zone `k` in band `b`.
    pub fn kt(&self, k: usize, b: usize) -> f64 {
        self.zone_kt[k * self.band_count() + b]
    }
    /// True when every zone has the same Kt in every band (grey media): one factor set serves
    /// all bands.
    pub fn is_grey(&self) -> bool {
        let nb = self.band_count();
        self.zone_kt.chunks(nb.max(1)).all(|c| c.iter().all(|&v| v == c[0]))
    }
    /// Vertex `v` as a vector.
    pub fn vertex(&self, v: u32) -> DVec3 {
        DVec3::from(self.vertices[v as usize])
    }
    /// The corners of patch `i` (3 or 4).
    pub fn patch_corners(&self, i: usize) -> impl Iterator<Item = DVec3> + '_ {
        self.patch_vertices[i].iter().filter(|&&v| v != NO_VERTEX).map(|&v| self.vertex(v))
    }
    /// The weight of element `e` in band `b`: `A_i` for a patch, `4 Kt V` for a zone (m^2).
    pub fn weight(&self, e: usize, b: usize) -> f64 {
        match self.element(e) {
            ElementRef::Patch(i) => self.patch_area[i as usize],
            ElementRef::Zone(k) => 4.0 * self.kt(k as usize, b) * self.zone_volume[k as usize],
        }
    }
    /// The box holding every patch vertex and the zone grid, or `None` for an empty set.
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for v in &self.vertices {
            lo = lo.min(DVec3::from(*v));
            hi = hi.max(DVec3::from(*v));
        }
        if let Some(g) = &self.grid {
            lo = lo.min(g.min());
            hi = hi.max(g.max());
        }
        (lo.x <= hi.x).then_some((lo, hi))
    }
    /// Checks that every array has the length its counts imply; returns a description of the
    /// first mismatch.
    pub fn check_shapes(&self) -> Result<(), String> {
        let nb = self.band_count();
        let p = self.patch_count();
        let z = self.zone_count();
        let checks: [(&str, usize, usize); 13] = [
            ("patch_vertices", self.patch_vertices.len(), p),
            ("patch_normal", self.patch_normal.len(), p),
            ("patch_centroid", self.patch_centroid.len(), p),
            ("patch_surface", self.patch_surface.len(), p),
            ("patch_reflectance", self.patch_reflectance.len(), p * nb),
            ("patch_emission", self.patch_emission.len(), p * nb),
            ("zone_cell", self.zone_cell.len(), z),
            ("zone_kt", self.zone_kt.len(), z * nb),
            ("zone_albedo", self.zone_albedo.len(), z * nb),
            ("zone_emission", self.zone_emission.len(), z * nb),
            ("cell_zone", self.cell_zone.len(), self.grid.map_or(0, |g| g.cell_count())),
            ("zone_volume", self.zone_volume.len(), z),
            ("grid", usize::from(z > 0 && self.grid.is_none()), 0),
        ];
        for (name, got, want) in checks {
            if got != want {
                return Err(format!("{name} has {got} entries, expected {want}"));
            }
        }
        if let Some(v) = self.patch_vertices.iter().flatten().find(|&&v| v != NO_VERTEX && v as usize >= self.vertices.len()) {
            return Err(format!("patch_vertices refers to vertex {v}, but there are {}", self.vertices.len()));
        }
        Ok(())
    }
}

/// Groups the bands `0..nb` in order: band `b` joins the first group whose first band `a` has
/// `same(a, b)` and fewer than `max` members, else starts a group. Bands whose extinction is the
/// same everywhere share one factor matrix (`zonal_formfactor::band_matrices`, `same` over the
/// zones' Kt) and one traced path (`zonal_mc`, `same` over the medium at its own resolution).
pub fn group_bands(nb: usize, max: usize, same: impl Fn(usize, usize) -> bool) -> Vec<Vec<usize>> {
    let mut groups: Vec<Vec<usize>> = vec![];
    for b in 0..nb {
        match groups.iter_mut().find(|g| g.len() < max && same(g[0], b)) {
            Some(g) => g.push(b),
            None => groups.push(vec![b]),
        }
    }
    groups
}

#[cfg(test)]
mod group_tests {
    #[test]
    fn bands_group_by_their_first_member_up_to_a_size() {
        let kt = [1.0, 2.0, 1.0, 1.0, 2.0];
        let same = |a: usize, b: usize| kt[a] == kt[b];
        assert_eq!(super::group_bands(5, usize::MAX, same), vec![vec![0, 2, 3], vec![1, 4]]);
        assert_eq!(super::group_bands(5, 2, same), vec![vec![0, 2], vec![1, 4], vec![3]]);
        assert!(super::group_bands(0, 4, same).is_empty());
    }
}
