//! The `BAKE` artifact (zonal-bake): the direct light from emitting patches at nodes finer than
//! the elements, for the `baked` render. Byte table: `schemas/bake.md`.

use crate::container::{Artifact, ArtifactWriter, Data, Kind};
use crate::error::{FormatError, FormatErrorKind};
use crate::hash::InputHash;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The bake grid: the zone grid with `subdivisions` cells per zone edge.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct BakeGrid {
    /// Minimum corner (m).
    pub origin: [f64; 3],
    /// Cell edges (m).
    pub cell: [f64; 3],
    /// Cells per axis.
    pub dims: [u32; 3],
    /// Bake cells per zone edge.
    pub subdivisions: u32,
}

/// The kind-specific metadata of a `BAKE` file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct BakeInfo {
    /// Number of patches P.
    pub patches: u64,
    /// Surface nodes over all patches.
    pub surface_nodes: u64,
    /// The bake grid, when the scene has zones.
    pub grid: Option<BakeGrid>,
    /// The largest number of sub-cells per edge of a refined bake cell.
    pub refine: u32,
    /// Refined bake cells.
    pub refined_cells: u64,
    /// Medium nodes computed (grid corners in a zone, refinement tests, refined cells' nodes).
    pub medium_nodes: u64,
}

/// The arrays of a bake; values are per node and band, band-fastest.
#[derive(Clone, Copy, Debug)]
pub struct BakeData<'a> {
    /// Per patch: node cells per edge (0: no nodes).
    pub patch_subdivisions: &'a [u32],
    /// Per patch: its number of nodes.
    pub patch_nodes: &'a [u32],
    /// Per surface node and band: the direct irradiance `E_d` (W/m^2).
    pub surface: &'a [f32],
    /// Per bake-grid corner and band: the direct `H_d` (W/m^2).
    pub medium: &'a [f32],
    /// Per bake cell: its refined block, or `u32::MAX`.
    pub cell_refined: &'a [u32],
    /// Per refined cell: its sub-cells per edge `r` (2 to `refine`).
    pub refined_levels: &'a [u32],
    /// Per refined cell, its `(r + 1)^3` nodes (x fastest) and band: `H_d` (W/m^2).
    pub refined: &'a [f32],
}

fn corrupt(path: &Path, detail: String) -> FormatError {
    FormatError::new(path, FormatErrorKind::Corrupt { kind: Kind::Bake, detail })
}

/// The number of corners and cells of `grid`.
fn grid_counts(grid: &Option<BakeGrid>) -> (u64, u64) {
    grid.map_or((0, 0), |g| {
        let c = |i: usize| g.dims[i] as u64;
        ((c(0) + 1) * (c(1) + 1) * (c(2) + 1), c(0) * c(1) * c(2))
    })
}

/// Checks that the arrays fit the metadata (the writer's and the reader's one rule).
fn check(path: &Path, info: &BakeInfo, nb: u64, d: &BakeData) -> Result<(), FormatError> {
    let (corners, cells) = grid_counts(&info.grid);
    if let Some(&bad) = d.refined_levels.iter().find(|&&r| r < 2 || r > info.refine) {
        return Err(corrupt(path, format!("section refined_levels: level {bad} outside 2..={}", info.refine)));
    }
    let refined_nodes: u64 = d.refined_levels.iter().map(|&r| (r as u64 + 1).pow(3)).sum();
    let nodes: u64 = d.patch_nodes.iter().map(|&n| n as u64).sum();
    let want = [
        ("patch_subdivisions", d.patch_subdivisions.len() as u64, info.patches),
        ("patch_nodes", d.patch_nodes.len() as u64, info.patches),
        ("surface", d.surface.len() as u64, info.surface_nodes * nb),
        ("medium", d.medium.len() as u64, if info.grid.is_some() { corners * nb } else { 0 }),
        ("refined_levels", d.refined_levels.len() as u64, info.refined_cells),
        ("refined", d.refined.len() as u64, refined_nodes * nb),
    ];
    for (name, got, want) in want {
        if got != want {
            return Err(corrupt(path, format!("section {name}: {got} values, the metadata implies {want}")));
        }
    }
    if nodes != info.surface_nodes {
        return Err(corrupt(path, format!("section patch_nodes sums to {nodes}, the metadata says {} surface nodes", info.surface_nodes)));
    }
    if !(d.cell_refined.is_empty() || d.cell_refined.len() as u64 == cells) {
        return Err(corrupt(path, format!("section cell_refined: {} values for {cells} bake cells", d.cell_refined.len())));
    }
    if let Some(&bad) = d.cell_refined.iter().find(|&&r| r != u32::MAX && r as u64 >= info.refined_cells) {
        return Err(corrupt(path, format!("section cell_refined: block {bad} of {}", info.refined_cells)));
    }
    Ok(())
}

/// Writes a bake.
pub fn write(path: &Path, writer: &str, input_hash: InputHash, bands: &[String], info: &BakeInfo, data: BakeData) -> Result<(), FormatError> {
    let nb = bands.len() as u64;
    check(path, info, nb, &data)?;
    let mut w = ArtifactWriter::new(Kind::Bake, writer, input_hash, bands);
    w.info(serde_json::to_value(info).expect("plain data"));
    w.section("patch_subdivisions", &[info.patches], Data::U32(data.patch_subdivisions));
    w.section("patch_nodes", &[info.patches], Data::U32(data.patch_nodes));
    w.section("surface", &[info.surface_nodes, nb], Data::F32(data.surface));
    w.section("medium", &[data.medium.len() as u64 / nb.max(1), nb], Data::F32(data.medium));
    w.section("cell_refined", &[data.cell_refined.len() as u64], Data::U32(data.cell_refined));
    w.section("refined_levels", &[info.refined_cells], Data::U32(data.refined_levels));
    w.section("refined", &[data.refined.len() as u64 / nb.max(1), nb], Data::F32(data.refined));
    w.write(path)
}

/// An opened `BAKE` file (arrays copied out of the map).
pub struct Bake {
    /// The container.
    pub artifact: Artifact,
    /// Its metadata.
    pub info: BakeInfo,
    /// See [`BakeData::patch_subdivisions`].
    pub patch_subdivisions: Vec<u32>,
    /// See [`BakeData::patch_nodes`].
    pub patch_nodes: Vec<u32>,
    /// See [`BakeData::surface`].
    pub surface: Vec<f32>,
    /// See [`BakeData::medium`].
    pub medium: Vec<f32>,
    /// See [`BakeData::cell_refined`].
    pub cell_refined: Vec<u32>,
    /// See [`BakeData::refined_levels`].
    pub refined_levels: Vec<u32>,
    /// See [`BakeData::refined`].
    pub refined: Vec<f32>,
}

/// Opens `path`; when `expected` is given, refuses a file made from other inputs.
pub fn read(path: &Path, expected: Option<&InputHash>) -> Result<Bake, FormatError> {
    let a = Artifact::open_verified(path, Some(Kind::Bake))?;
    if let Some(h) = expected {
        a.check_hash(h)?;
    }
    let info: BakeInfo = a.info_field_all()?;
    let nb = a.meta().bands.len() as u64;
    let (corners, _) = grid_counts(&info.grid);
    let patch_subdivisions = a.u32s("patch_subdivisions", Some(&[info.patches]))?.to_vec();
    let patch_nodes = a.u32s("patch_nodes", Some(&[info.patches]))?.to_vec();
    let surface = a.f32s("surface", Some(&[info.surface_nodes, nb]))?.to_vec();
    let medium = a.f32s("medium", Some(&[if info.grid.is_some() { corners } else { 0 }, nb]))?.to_vec();
    let cell_refined = a.u32s("cell_refined", None)?.to_vec();
    let refined_levels = a.u32s("refined_levels", Some(&[info.refined_cells]))?.to_vec();
    let refined = a.f32s("refined", None)?.to_vec();
    check(path, &info, nb, &BakeData { patch_subdivisions: &patch_subdivisions, patch_nodes: &patch_nodes, surface: &surface, medium: &medium, cell_refined: &cell_refined, refined_levels: &refined_levels, refined: &refined })?;
    Ok(Bake { artifact: a, info, patch_subdivisions, patch_nodes, surface, medium, cell_refined, refined_levels, refined })
}
