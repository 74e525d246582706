//! The `FACTORS` artifact (zonal-formfactors): exchange areas. Byte table: `schemas/factors.md`.
//!
//! N = P + Z elements (patches first). For each of M matrices (one when the media are grey, else
//! one per distinct set of Kt across bands):
//! - `g`: f32 [M, N, N], the symmetric matrix G of direct exchange areas (m^2), full rows;
//! - `weight`: f64 [M, N], `A_i` or `4 Kt V` (m^2);
//! - `escape`: f64 [M, N], the part of each row's weight that reaches no element (openings, black
//!   back faces), in m^2, so that `sum_j G_ij + escape_i = weight_i` up to the estimator's
//!   conservation; the solver uses it to restore the summation rule in f64.
//!
//! `band_matrix` in the metadata maps each band to its matrix.

use crate::container::{Artifact, ArtifactWriter, Data, Kind};
use crate::error::{FormatError, FormatErrorKind};
use crate::hash::InputHash;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The kind-specific metadata of a `FACTORS` file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FactorsInfo {
    /// Estimator: `rays` or `hemicube`.
    pub method: String,
    /// Number of patches P.
    pub patches: u64,
    /// Number of zones Z.
    pub zones: u64,
    /// Number of matrices M.
    pub matrices: u64,
    /// For each band, the index of its matrix.
    pub band_matrix: Vec<u32>,
    /// Rows `row_start..row_end` are present (a shard holds a sub-range; a full file 0..N).
    pub row_start: u64,
    /// End of the row range (exclusive).
    pub row_end: u64,
    /// The `geometry_hash` of the ELEMENTS file these factors were computed from.
    pub elements_geometry_hash: String,
}

impl FactorsInfo {
    /// N = P + Z.
    pub fn n(&self) -> u64 {
        self.patches + self.zones
    }
    /// Rows held.
    pub fn rows(&self) -> u64 {
        self.row_end - self.row_start
    }
}

/// Writes a factors file: `g` is [M, rows, N], `weight` and `escape` are [M, rows], for rows
/// `info.row_start..info.row_end`. `settings` (a JSON object, the writer's own keys) is recorded
/// as `info.settings`, so that a later step (merging shards) can rebuild the input hash of the
/// run the file stands for; [`Factors::settings`] reads it back (`None` where it was not given).
#[allow(clippy::too_many_arguments)] // one argument per section and header field, all different
pub fn write(path: &Path, writer: &str, input_hash: InputHash, bands: &[String], info: &FactorsInfo, settings: Option<&serde_json::Value>, g: &[f32], weight: &[f64], escape: &[f64]) -> Result<(), FormatError> {
    let (m, r, n) = (info.matrices, info.rows(), info.n());
    let mut w = ArtifactWriter::new(Kind::Factors, writer, input_hash, bands);
    let mut v = serde_json::to_value(info).expect("plain data");
    if let (Some(s), Some(obj)) = (settings, v.as_object_mut()) {
        obj.insert(SETTINGS_KEY.to_string(), s.clone());
    }
    w.info(v);
    w.section("weight", &[m, r], Data::F64(weight)).section("escape", &[m, r], Data::F64(escape)).section("g", &[m, r, n], Data::F32(g));
    w.write(path)
}

/// The optional `info` key holding the estimator settings (see [`write`]).
pub const SETTINGS_KEY: &str = "settings";

/// The `info` key of a hierarchical file ([`HierInfo`]); dense files do not have it.
pub const HIERARCHY_KEY: &str = "hierarchy";

/// The largest `share_depth` read.
pub const MAX_SHARE_DEPTH: u32 = zonal_core::hierarchy::MAX_SHARE_DEPTH;

/// The `info.hierarchy` key of [`HierInfo::share_depth`]; development builds before parts wrote
/// files without it, which [`Factors::open`] refuses.
const SHARE_DEPTH_KEY: &str = "share_depth";

/// What marks `info` (a factors file's) as written in a layout before the settled one, if it is:
/// a hierarchy without [`SHARE_DEPTH_KEY`]. [`Factors::open`] refuses it and
/// [`crate::current::is_current`] does not take it as current, so rerunning the stage remakes it.
pub(crate) fn old_layout(info: &serde_json::Value) -> Option<String> {
    let h = info.get(HIERARCHY_KEY)?.as_object()?;
    (!h.contains_key(SHARE_DEPTH_KEY)).then(|| format!("info.hierarchy has no {SHARE_DEPTH_KEY}: one share per element"))
}

/// The hierarchy of a hierarchical factors file (`info.hierarchy`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HierInfo {
    /// Tree nodes K (`2 N - 1`).
    pub nodes: u64,
    /// Blocks L.
    pub blocks: u64,
    /// Far-block share entries E (`zonal_core::hierarchy::Members`): one per part of each far
    /// block's sides.
    pub members: u64,
    /// Levels below a far block's side at which its shares are kept (its parts).
    pub share_depth: u32,
    /// Per matrix, the unit of `block_sums` (m^2).
    pub unit: Vec<f64>,
    /// The `link_ratio` the blocks were built with.
    pub link_ratio: f64,
    /// The `link_tolerance` the blocks were built with.
    pub link_tolerance: f64,
    /// The `cluster_cone_deg` the tree was built with.
    pub cluster_cone_deg: f64,
}

/// The arrays of a hierarchical file.
#[derive(Clone, Copy, Debug)]
pub struct HierData<'a> {
    /// u32 [K, 2]: children of each node (`u32::MAX` for a leaf), nodes in preorder.
    pub tree_child: &'a [u32],
    /// u32 [K]: the element of a leaf (`u32::MAX` for an inner node).
    pub tree_element: &'a [u32],
    /// u32 [L, 2]: the blocks `(a, b)`, `a <= b`, sorted.
    pub blocks: &'a [u32],
    /// A complete file (rows `0..N`): `block_g` f64 [M, L], the exchange area of every block
    /// (m^2). A shard: `block_sums` f64 [M, L, 2], the deposits per block from the rows under its
    /// first and its second node, integers of `unit` (added exactly by `merge`).
    pub values: &'a [f64],
    /// Whether `values` is `block_g` (a complete file) rather than `block_sums` (a shard).
    pub complete: bool,
    /// A complete file: `member_share` f64 [M, E], each far-block member's share of its side's
    /// exchange. A shard: `member_sums` f64 [M, E, 2], per member its own rays' deposits in the
    /// other side and the other side's rays' deposits on it, integers of `unit`.
    pub members: &'a [f64],
}

/// The cluster tree and the blocks of a hierarchical file, decoded ([`Factors::hier_tree`]).
#[derive(Clone, Debug)]
pub struct HierTree {
    /// The cluster tree, checked by [`zonal_core::hierarchy::Tree::new`].
    pub tree: zonal_core::hierarchy::Tree,
    /// The blocks `(a, b)` as stored (not checked against the tree: see
    /// `zonal_core::hierarchy::check_blocks`).
    pub blocks: Vec<[u32; 2]>,
    /// `info.hierarchy.share_depth`.
    pub share_depth: u32,
}

/// Writes a hierarchical factors file: `info.hierarchy` and the sections `weight`, `escape`
/// ([M, rows]), `tree_child`, `tree_element`, `blocks`, `block_sums` (`schemas/factors.md`).
#[allow(clippy::too_many_arguments)] // one argument per section group and header field
pub fn write_hierarchical(path: &Path, writer: &str, input_hash: InputHash, bands: &[String], info: &FactorsInfo, settings: Option<&serde_json::Value>, hier: &HierInfo, data: HierData, weight: &[f64], escape: &[f64]) -> Result<(), FormatError> {
    let (m, r) = (info.matrices, info.rows());
    let mut w = ArtifactWriter::new(Kind::Factors, writer, input_hash, bands);
    let mut v = serde_json::to_value(info).expect("plain data");
    if let Some(obj) = v.as_object_mut() {
        if let Some(s) = settings {
            obj.insert(SETTINGS_KEY.to_string(), s.clone());
        }
        obj.insert(HIERARCHY_KEY.to_string(), serde_json::to_value(hier).expect("plain data"));
    }
    w.info(v);
    w.section("weight", &[m, r], Data::F64(weight)).section("escape", &[m, r], Data::F64(escape));
    w.section("tree_child", &[hier.nodes, 2], Data::U32(data.tree_child)).section("tree_element", &[hier.nodes], Data::U32(data.tree_element));
    w.section("blocks", &[hier.blocks, 2], Data::U32(data.blocks));
    if data.complete {
        w.section("block_g", &[m, hier.blocks], Data::F64(data.values));
    } else {
        w.section("block_sums", &[m, hier.blocks, 2], Data::F64(data.values));
    }
    if data.complete {
        w.section("member_share", &[m, hier.members], Data::F64(data.members));
    } else {
        w.section("member_sums", &[m, hier.members, 2], Data::F64(data.members));
    }
    w.write(path)
}

/// An opened `FACTORS` file; the matrices stay memory-mapped.
pub struct Factors {
    /// The container.
    pub artifact: Artifact,
    /// Its metadata.
    pub info: FactorsInfo,
    /// The hierarchy of a hierarchical file (`None`: dense rows in `g`).
    pub hierarchy: Option<HierInfo>,
}

impl Factors {
    /// Opens `path`; when `expected` is given, refuses a file made from other inputs.
    pub fn open(path: &Path, expected: Option<&InputHash>) -> Result<Factors, FormatError> {
        let a = Artifact::open_verified(path, Some(Kind::Factors))?;
        if let Some(h) = expected {
            a.check_hash(h)?;
        }
        let info: FactorsInfo = a.info_field_all()?;
        let corrupt = |d: String| FormatError::new(path, FormatErrorKind::Corrupt { kind: Kind::Factors, detail: d });
        if info.band_matrix.len() != a.meta().bands.len() || info.band_matrix.iter().any(|&m| m as u64 >= info.matrices) || info.row_start > info.row_end || info.row_end > info.n() {
            return Err(corrupt("band_matrix or row range inconsistent with the counts".into()));
        }
        if let Some(detail) = old_layout(&a.meta().info) {
            return Err(FormatError::new(path, FormatErrorKind::OldLayout { kind: Kind::Factors, detail }));
        }
        let hierarchy = match a.meta().info.get(HIERARCHY_KEY) {
            None => None,
            Some(v) => Some(serde_json::from_value::<HierInfo>(v.clone()).map_err(|e| corrupt(format!("info.hierarchy: {e}")))?),
        };
        let f = Factors { artifact: a, info, hierarchy };
        let (m, r, n) = (f.info.matrices, f.info.rows(), f.info.n());
        match &f.hierarchy {
            None => {
                f.artifact.f32s("g", Some(&[m, r, n]))?;
            }
            Some(h) => {
                if h.unit.len() as u64 != m || h.nodes != n.saturating_mul(2).saturating_sub(1) {
                    return Err(corrupt(format!("info.hierarchy: {} units for {m} matrices, {} nodes for {n} elements", h.unit.len(), h.nodes)));
                }
                if h.share_depth > MAX_SHARE_DEPTH {
                    return Err(corrupt(format!("info.hierarchy.share_depth {} is above {MAX_SHARE_DEPTH}", h.share_depth)));
                }
                f.artifact.u32s("tree_child", Some(&[h.nodes, 2]))?;
                f.artifact.u32s("tree_element", Some(&[h.nodes]))?;
                f.artifact.u32s("blocks", Some(&[h.blocks, 2]))?;
                if f.info.row_start == 0 && f.info.row_end == n {
                    f.artifact.f64s("block_g", Some(&[m, h.blocks]))?;
                    f.artifact.f64s("member_share", Some(&[m, h.members]))?;
                } else {
                    f.artifact.f64s("block_sums", Some(&[m, h.blocks, 2]))?;
                    f.artifact.f64s("member_sums", Some(&[m, h.members, 2]))?;
                }
            }
        }
        f.artifact.f64s("weight", Some(&[m, r]))?;
        f.artifact.f64s("escape", Some(&[m, r]))?;
        Ok(f)
    }
    /// The estimator settings recorded by [`write`], if any (zonal-formfactors always records
    /// them; files written with `None`, as tests do, lack them).
    pub fn settings(&self) -> Option<&serde_json::Value> {
        self.artifact.meta().info.get(SETTINGS_KEY)
    }
    /// N.
    pub fn n(&self) -> usize {
        self.info.n() as usize
    }
    /// Matrix index used by band `b`.
    pub fn matrix_of_band(&self, b: usize) -> usize {
        self.info.band_matrix[b] as usize
    }
    /// Whether the file is hierarchical (blocks, no dense rows).
    pub fn is_hierarchical(&self) -> bool {
        self.hierarchy.is_some()
    }
    /// The hierarchical arrays of matrix `m` (`None` for a dense file).
    pub fn hier_data(&self, m: usize) -> Option<HierData<'_>> {
        let h = self.hierarchy.as_ref()?;
        let complete = self.info.row_start == 0 && self.info.row_end == self.info.n();
        let per = if complete { h.blocks as usize } else { 2 * h.blocks as usize };
        let all = self.artifact.f64s(if complete { "block_g" } else { "block_sums" }, None).ok()?;
        Some(HierData {
            tree_child: self.artifact.u32s("tree_child", None).ok()?,
            tree_element: self.artifact.u32s("tree_element", None).ok()?,
            blocks: self.artifact.u32s("blocks", None).ok()?,
            values: all.get(m * per..(m + 1) * per)?,
            complete,
            members: {
                let per = if complete { h.members as usize } else { 2 * h.members as usize };
                let all = self.artifact.f64s(if complete { "member_share" } else { "member_sums" }, None).ok()?;
                all.get(m * per..(m + 1) * per)?
            },
        })
    }
    /// The tree and blocks of a hierarchical file (`None` for a dense one): the one decoder of
    /// `tree_child`, `tree_element` and `blocks`; `Err` says why the tree is not one.
    pub fn hier_tree(&self) -> Option<Result<HierTree, String>> {
        let h = self.hierarchy.as_ref()?;
        let d = self.hier_data(0)?;
        let child: Vec<[u32; 2]> = d.tree_child.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
        let blocks: Vec<[u32; 2]> = d.blocks.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
        Some(zonal_core::hierarchy::Tree::new(self.n(), child, d.tree_element.to_vec()).map(|tree| HierTree { tree, blocks, share_depth: h.share_depth }))
    }
    /// Matrix `m` as [rows, N] f32, row-major (empty for a hierarchical file).
    pub fn g(&self, m: usize) -> &[f32] {
        if self.is_hierarchical() {
            return &[];
        }
        let all = self.artifact.f32s("g", None).expect("checked in open");
        let len = self.info.rows() as usize * self.n();
        &all[m * len..(m + 1) * len]
    }
    /// Weights of matrix `m`'s rows.
    pub fn weight(&self, m: usize) -> &[f64] {
        let all = self.artifact.f64s("weight", None).expect("checked in open");
        let r = self.info.rows() as usize;
        &all[m * r..(m + 1) * r]
    }
    /// Escape exchange areas of matrix `m`'s rows.
    pub fn escape(&self, m: usize) -> &[f64] {
        let all = self.artifact.f64s("escape", None).expect("checked in open");
        let r = self.info.rows() as usize;
        &all[m * r..(m + 1) * r]
    }
}

impl Artifact {
    /// The whole kind-specific metadata, deserialised.
    pub fn info_field_all<T: serde::de::DeserializeOwned>(&self) -> Result<T, FormatError> {
        serde_json::from_value(self.meta().info.clone()).map_err(|e| FormatError::new(self.path(), FormatErrorKind::Corrupt { kind: self.meta().kind, detail: format!("metadata info: {e}") }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.zff");
        let info = FactorsInfo { method: "rays".into(), patches: 2, zones: 1, matrices: 1, band_matrix: vec![0, 0], row_start: 0, row_end: 3, elements_geometry_hash: "x".into() };
        let g: Vec<f32> = (0..9).map(|i| i as f32).collect();
        let h = crate::Hasher::new("t").finish();
        write(&p, "t", h, &["R".into(), "G".into()], &info, None, &g, &[1.0, 2.0, 3.0], &[0.1, 0.2, 0.3]).unwrap();
        let f = Factors::open(&p, Some(&h)).unwrap();
        assert_eq!(f.info, info);
        assert_eq!(f.g(0), &g[..]);
        assert_eq!(f.weight(0), &[1.0, 2.0, 3.0]);
        assert_eq!(f.escape(0), &[0.1, 0.2, 0.3]);
        assert_eq!(f.matrix_of_band(1), 0);
        assert_eq!(f.settings(), None);
        // Optional settings: kept beside the fields, which read as before.
        let s = serde_json::json!({"method": "rays", "seed": 3});
        write(&p, "t", h, &["R".into(), "G".into()], &info, Some(&s), &g, &[1.0, 2.0, 3.0], &[0.1, 0.2, 0.3]).unwrap();
        let f = Factors::open(&p, Some(&h)).unwrap();
        assert_eq!(f.info, info);
        assert_eq!(f.settings(), Some(&s));
    }
}
