//! Small fixtures for tests of this crate and of its users.

use zonal_core::{Elements, ZoneGrid, VACUUM};

/// One quad patch and one zone in a 2-cell grid, two bands.
pub fn tiny_elements() -> Elements {
    Elements {
        bands: vec!["R".into(), "G".into()],
        vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 1.0], [0.0, 0.0, 1.0]],
        patch_vertices: vec![[0, 3, 2, 1]],
        patch_area: vec![1.0],
        patch_normal: vec![[0.0, 1.0, 0.0]],
        patch_centroid: vec![[0.5, 0.0, 0.5]],
        patch_surface: vec![0],
        patch_reflectance: vec![0.5, 0.6],
        patch_emission: vec![0.0, 1.0],
        grid: Some(ZoneGrid { origin: [0.0; 3], cell: [0.5, 1.0, 1.0], dims: [2, 1, 1] }),
        zone_cell: vec![1],
        zone_kt: vec![1.5, 1.5],
        zone_albedo: vec![0.8, 0.8],
        zone_emission: vec![0.0, 0.0],
        zone_volume: vec![0.5],
        cell_zone: vec![VACUUM, 0],
    }
}
