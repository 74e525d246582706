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

/// One band's solved values, each f64 [P + Z] (W/m^2), patches first.
#[derive(Clone, Copy, Debug)]
pub struct SolutionData<'a> {
    /// Radiosity B.
    pub radiosity: &'a [f64],
    /// Incident flux density H (`B = e + R H` on every solved element).
    pub incident: &'a [f64],
    /// The part of H that arrives in one transfer from emitting patches, H^(1).
    pub incident_direct: &'a [f64],
}

/// Writes one band's solution.
pub fn write(path: &Path, writer: &str, input_hash: InputHash, bands: &[String], info: &SolutionInfo, data: SolutionData) -> Result<(), FormatError> {
    let n = info.patches + info.zones;
    for (name, v) in [("radiosity", data.radiosity), ("incident", data.incident), ("incident_direct", data.incident_direct)] {
        if v.len() as u64 != n {
            return Err(FormatError::new(path, crate::error::FormatErrorKind::Corrupt { kind: Kind::Solution, detail: format!("section {name}: {} values for {n} elements", v.len()) }));
        }
    }
    let mut w = ArtifactWriter::new(Kind::Solution, writer, input_hash, bands);
    w.info(serde_json::to_value(info).expect("plain data"));
    w.section("radiosity", &[n], Data::F64(data.radiosity));
    w.section("incident", &[n], Data::F64(data.incident));
    w.section("incident_direct", &[n], Data::F64(data.incident_direct));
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
    /// Incident flux density per element, W/m^2.
    pub incident: Vec<f64>,
    /// The part of `incident` that arrived in one transfer from emitting patches, W/m^2.
    pub incident_direct: Vec<f64>,
}

/// Opens `path`; when `expected` is given, refuses a file made from other inputs.
pub fn read(path: &Path, expected: Option<&InputHash>) -> Result<Solution, FormatError> {
    let a = Artifact::open_verified(path, Some(Kind::Solution))?;
    if let Some(h) = expected {
        a.check_hash(h)?;
    }
    let info: SolutionInfo = a.info_field_all()?;
    let n = info.patches + info.zones;
    let radiosity = a.f64s("radiosity", Some(&[n]))?.to_vec();
    let incident = a.f64s("incident", Some(&[n]))?.to_vec();
    let incident_direct = a.f64s("incident_direct", Some(&[n]))?.to_vec();
    Ok(Solution { artifact: a, info, radiosity, incident, incident_direct })
}
