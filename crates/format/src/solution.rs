//! The `SOLUTION` artifact (zonal-solve): radiosities of one band. Byte table: `schemas/solution.md`.

use crate::container::{Artifact, ArtifactWriter, Data, Kind};
use crate::error::FormatError;
use crate::hash::InputHash;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The kind-specific metadata of a `SOLUTION` file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SolutionInfo {
    /// Band name.
    pub band: String,
    /// Band index in the scene.
    pub band_index: u64,
    /// Number of patches P.
    pub patches: u64,
    /// Number of zones Z.
    pub zones: u64,
    /// Solver used.
    pub method: String,
}

/// Writes `radiosity` (f64 [P + Z], W/m^2) of one band.
pub fn write(path: &Path, writer: &str, input_hash: InputHash, bands: &[String], info: &SolutionInfo, radiosity: &[f64]) -> Result<(), FormatError> {
    let mut w = ArtifactWriter::new(Kind::Solution, writer, input_hash, bands);
    w.info(serde_json::to_value(info).expect("plain data"));
    w.section("radiosity", &[info.patches + info.zones], Data::F64(radiosity));
    w.write(path)
}

/// An opened `SOLUTION` file.
pub struct Solution {
    /// The container.
    pub artifact: Artifact,
    /// Its metadata.
    pub info: SolutionInfo,
    /// Radiosity per element (patches first), W/m^2.
    pub radiosity: Vec<f64>,
}

/// Opens `path`; when `expected` is given, refuses a file made from other inputs.
pub fn read(path: &Path, expected: Option<&InputHash>) -> Result<Solution, FormatError> {
    let a = Artifact::open(path, Some(Kind::Solution))?;
    if let Some(h) = expected {
        a.check_hash(h)?;
    }
    let info: SolutionInfo = a.info_field_all()?;
    let radiosity = a.f64s("radiosity", Some(&[info.patches + info.zones]))?.to_vec();
    Ok(Solution { artifact: a, info, radiosity })
}
