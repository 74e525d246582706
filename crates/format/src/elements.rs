//! The `ELEMENTS` artifact (zonal-voxelize): patches and zones. Byte table: `schemas/elements.md`.

use crate::container::{Artifact, ArtifactWriter, Data, Kind};
use crate::error::FormatError;
use crate::hash::InputHash;
use serde::{Deserialize, Serialize};
use std::path::Path;
use zonal_core::{Elements, ZoneGrid};

/// The kind-specific metadata of an `ELEMENTS` file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ElementsInfo {
    /// Number of patches P.
    pub patches: u64,
    /// Number of zones Z.
    pub zones: u64,
    /// Number of vertices V.
    pub vertices: u64,
    /// The zone grid, or null without media.
    pub grid: Option<ZoneGrid>,
    /// SHA-256 (hex) of exactly what the exchange factors depend on: patch geometry, zone geometry
    /// and Kt. zonal-formfactors keys its output on this, so that a change of reflectance, albedo
    /// or emission does not recompute factors.
    pub geometry_hash: String,
    /// The files the elements were made from (OBJ, VDB), with the length, modification time and
    /// hash each had: later stages re-hash a file only when its length or time changed.
    pub files: Vec<FileStamp>,
}

/// A referenced input file as the voxelizer read it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Eq)]
pub struct FileStamp {
    /// The scene field that names it, e.g. `media[0].file`.
    pub at: String,
    /// The path as resolved against the scene's folder.
    pub path: String,
    /// Length in bytes.
    pub len: u64,
    /// Modification time, nanoseconds since the Unix epoch.
    pub mtime_ns: u64,
    /// Hash (hex) of its bytes, as [`crate::Hasher::file`] under the tag `zonal input file v1`.
    pub hash: String,
}

/// The hash of what the exchange factors of `e` depend on (geometry and Kt, not reflectance,
/// albedo or emission).
pub fn geometry_hash(e: &Elements) -> InputHash {
    let mut h = crate::hash::Hasher::new("zonal elements geometry v1");
    h.u64(e.bands.len() as u64);
    h.f64s(&e.vertices.iter().flatten().copied().collect::<Vec<_>>());
    h.bytes(&e.patch_vertices.iter().flatten().flat_map(|v| v.to_le_bytes()).collect::<Vec<_>>());
    h.f64s(&e.patch_area).f64s(&e.patch_normal.iter().flatten().copied().collect::<Vec<_>>());
    h.json(&e.grid).bytes(&e.zone_cell.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<_>>());
    h.f64s(&e.zone_kt).f64s(&e.zone_volume);
    h.finish()
}

/// Writes `e` to `path`, recording the input `files` it was made from.
pub fn write(path: &Path, writer: &str, input_hash: InputHash, e: &Elements, files: &[FileStamp]) -> Result<(), FormatError> {
    e.check_shapes().map_err(|d| FormatError::new(path, crate::FormatErrorKind::Corrupt { kind: Kind::Elements, detail: d }))?;
    let nb = e.band_count() as u64;
    let p = e.patch_count() as u64;
    let z = e.zone_count() as u64;
    let verts: Vec<f64> = e.vertices.iter().flatten().copied().collect();
    let pv: Vec<u32> = e.patch_vertices.iter().flatten().copied().collect();
    let normals: Vec<f64> = e.patch_normal.iter().flatten().copied().collect();
    let centroids: Vec<f64> = e.patch_centroid.iter().flatten().copied().collect();
    let info = ElementsInfo { patches: p, zones: z, vertices: e.vertices.len() as u64, grid: e.grid, geometry_hash: geometry_hash(e).hex(), files: files.to_vec() };
    let mut w = ArtifactWriter::new(Kind::Elements, writer, input_hash, &e.bands);
    w.info(serde_json::to_value(&info).expect("plain data"));
    w.section("vertices", &[e.vertices.len() as u64, 3], Data::F64(&verts))
        .section("patch_vertices", &[p, 4], Data::U32(&pv))
        .section("patch_area", &[p], Data::F64(&e.patch_area))
        .section("patch_normal", &[p, 3], Data::F64(&normals))
        .section("patch_centroid", &[p, 3], Data::F64(&centroids))
        .section("patch_surface", &[p], Data::U32(&e.patch_surface))
        .section("patch_reflectance", &[p, nb], Data::F64(&e.patch_reflectance))
        .section("patch_emission", &[p, nb], Data::F64(&e.patch_emission))
        .section("zone_cell", &[z], Data::U32(&e.zone_cell))
        .section("zone_kt", &[z, nb], Data::F64(&e.zone_kt))
        .section("zone_albedo", &[z, nb], Data::F64(&e.zone_albedo))
        .section("zone_emission", &[z, nb], Data::F64(&e.zone_emission))
        .section("zone_volume", &[z], Data::F64(&e.zone_volume))
        .section("cell_zone", &[e.cell_zone.len() as u64], Data::U32(&e.cell_zone));
    w.write(path)
}

/// An opened `ELEMENTS` file.
pub struct ElementsFile {
    /// The container.
    pub artifact: Artifact,
    /// Its metadata.
    pub info: ElementsInfo,
    /// The elements, copied out of the mapping (they are small next to the factors).
    pub elements: Elements,
}

fn triples(v: &[f64]) -> Vec<[f64; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// The `info` key listing the input files ([`ElementsInfo::files`]); development builds wrote
/// files without it, which the readers refuse.
const FILES_KEY: &str = "files";

/// What marks `info` (an elements file's) as written in a layout before the settled one, if it
/// is: no [`FILES_KEY`]. The readers refuse it and [`crate::current::is_current`] does not take
/// it as current, so rerunning the stage remakes it.
pub(crate) fn old_layout(info: &serde_json::Value) -> Option<String> {
    let o = info.as_object()?;
    (!o.contains_key(FILES_KEY)).then(|| format!("info has no {FILES_KEY}: the input files are not recorded"))
}

/// The metadata of `a`, the ELEMENTS file at `path`.
fn info_of(a: &Artifact, path: &Path) -> Result<ElementsInfo, FormatError> {
    if let Some(detail) = old_layout(&a.meta().info) {
        return Err(FormatError::new(path, crate::FormatErrorKind::OldLayout { kind: Kind::Elements, detail }));
    }
    serde_json::from_value(a.meta().info.clone()).map_err(|err| FormatError::new(path, crate::FormatErrorKind::Corrupt { kind: Kind::Elements, detail: format!("metadata info: {err}") }))
}

/// The metadata of the ELEMENTS file at `path`, without reading (or checking) its data.
pub fn read_info(path: &Path) -> Result<ElementsInfo, FormatError> {
    info_of(&Artifact::open(path, Some(Kind::Elements))?, path)
}

/// Opens `path`; when `expected` is given, refuses a file made from other inputs.
pub fn read(path: &Path, expected: Option<&InputHash>) -> Result<ElementsFile, FormatError> {
    let a = Artifact::open_verified(path, Some(Kind::Elements))?;
    if let Some(h) = expected {
        a.check_hash(h)?;
    }
    let info = info_of(&a, path)?;
    let nb = a.meta().bands.len() as u64;
    let (p, z, v) = (info.patches, info.zones, info.vertices);
    let cells = info.grid.map_or(0, |g| g.cell_count() as u64);
    let e = Elements {
        bands: a.meta().bands.clone(),
        vertices: triples(a.f64s("vertices", Some(&[v, 3]))?),
        patch_vertices: a.u32s("patch_vertices", Some(&[p, 4]))?.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect(),
        patch_area: a.f64s("patch_area", Some(&[p]))?.to_vec(),
        patch_normal: triples(a.f64s("patch_normal", Some(&[p, 3]))?),
        patch_centroid: triples(a.f64s("patch_centroid", Some(&[p, 3]))?),
        patch_surface: a.u32s("patch_surface", Some(&[p]))?.to_vec(),
        patch_reflectance: a.f64s("patch_reflectance", Some(&[p, nb]))?.to_vec(),
        patch_emission: a.f64s("patch_emission", Some(&[p, nb]))?.to_vec(),
        grid: info.grid,
        zone_cell: a.u32s("zone_cell", Some(&[z]))?.to_vec(),
        zone_kt: a.f64s("zone_kt", Some(&[z, nb]))?.to_vec(),
        zone_albedo: a.f64s("zone_albedo", Some(&[z, nb]))?.to_vec(),
        zone_emission: a.f64s("zone_emission", Some(&[z, nb]))?.to_vec(),
        zone_volume: a.f64s("zone_volume", Some(&[z]))?.to_vec(),
        cell_zone: a.u32s("cell_zone", Some(&[cells]))?.to_vec(),
    };
    e.check_shapes().map_err(|d| FormatError::new(path, crate::FormatErrorKind::Corrupt { kind: Kind::Elements, detail: d }))?;
    Ok(ElementsFile { artifact: a, info, elements: e })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::testing::tiny_elements as tiny;
    use zonal_core::NO_VERTEX;

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("e.zel");
        let e = tiny();
        assert_ne!(e.patch_vertices[0][3], NO_VERTEX);
        let h = crate::Hasher::new("t").finish();
        write(&p, "test", h, &e, &[]).unwrap();
        let f = read(&p, Some(&h)).unwrap();
        assert_eq!(f.elements, e);
        assert_eq!(f.info.geometry_hash, geometry_hash(&e).hex());
    }

    #[test]
    fn geometry_hash_ignores_materials_but_not_kt() {
        let e = tiny();
        let mut m = e.clone();
        m.patch_reflectance[0] = 0.9;
        m.zone_albedo[0] = 0.1;
        assert_eq!(geometry_hash(&e), geometry_hash(&m));
        m.zone_kt[1] = 2.0;
        assert_ne!(geometry_hash(&e), geometry_hash(&m));
    }
}
