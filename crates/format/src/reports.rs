//! The typed fields of every stage's report (`<artifact>.report.json`): one struct per stage,
//! written through [`crate::report::Report::fields`] and read back as [`StageReport<T>`].
//!
//! The checked-in JSON Schemas `schemas/reports/<stage>.schema.json` are generated from these
//! types ([`schemas`]) and compared with them by a test (`UPDATE_EXPECT=1` regenerates them).
//! Field meanings are documented on the types and on the `schemas/*-report.md` pages.
//!
//! Numbers that can be non-finite (a NaN residual, an infinite minimum of an empty frame) are
//! written as `null` by JSON; the readers take `null` back as NaN ([`nan_if_null`]).

use crate::report::LeftOut;
use schemars::JsonSchema;
use serde::{Deserialize, Deserializer, Serialize};
use std::collections::BTreeMap;

/// A whole report as read back: the fields every report has, and the stage's own `T`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct StageReport<T> {
    /// The tool that wrote it, e.g. `zonal-voxelize`.
    pub stage: String,
    /// Wall time of the stage's work (s).
    pub seconds: f64,
    /// The process's peak resident set size (bytes, `VmHWM` of `/proc/self/status`) when the
    /// report was written; null where it cannot be read.
    #[serde(default)]
    pub max_rss_bytes: Option<u64>,
    /// What the scene did not need and the stage skipped, with the reason.
    #[serde(default)]
    pub left_out: Vec<LeftOut>,
    /// The stage's own fields.
    #[serde(flatten)]
    pub fields: T,
}

/// Reads a `f64` that JSON may hold as `null` (a non-finite value when written) as NaN.
pub fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

// ---------------------------------------------------------------------------------------------
// zonal-voxelize

/// `elements.zel.report.json` (zonal-voxelize; `schemas/voxelize-report.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct VoxelizeReport {
    /// Band names.
    pub bands: Vec<String>,
    /// Patches P (elements `0..P`).
    pub patches: u64,
    /// Shared patch vertices.
    pub vertices: u64,
    /// Zones Z (elements `P..P+Z`).
    pub zones: u64,
    /// Grid cells that are vacuum (no zone).
    pub empty_zones_left_out: u64,
    /// OBJ triangles dropped as degenerate.
    pub dropped_triangles: u64,
    /// Area of the surfaces as given, each side counted (m^2).
    pub surface_area: f64,
    /// Sum of the patch areas (m^2).
    pub patch_area: f64,
    /// Largest longest/shortest edge ratio of any quad patch.
    pub max_quad_aspect: f64,
    /// Per band, the integral of Kt dV over all media as given (m^2).
    pub kt_integral_input: Vec<f64>,
    /// Per band, `sum_k Kt_k V_k` over the zones made (m^2).
    pub kt_integral_zones: Vec<f64>,
    /// Per band, the integral of Kt dV in cells left out as vacuum (m^2).
    pub kt_integral_left_out: Vec<f64>,
    /// Per band, `|zones + left_out - input| / input` (0 without media).
    pub kt_integral_defect: Vec<f64>,
    /// The zone grid; null when there are no zones.
    pub grid: Option<GridReport>,
    /// Per scene surface.
    pub surfaces: Vec<SurfaceReport>,
    /// Per medium.
    pub media: Vec<MediumReport>,
    /// What the light-driven patch refinement did (`discretisation.patch_refinement`).
    pub patch_refinement: PatchRefinementReport,
}

/// The light-driven patch refinement of a [`VoxelizeReport`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PatchRefinementReport {
    /// Patches before refinement.
    pub patches_before: u64,
    /// Emitting patches whose direct light it estimated.
    pub emitting_patches: u64,
    /// Patches it added (each split turns one patch into four).
    pub patches_added: u64,
    /// Patches split.
    pub splits: u64,
    /// Most times one patch of the mesh was split.
    pub deepest_level: u32,
    /// Points at which the direct light was estimated.
    pub points: u64,
    /// The largest measure left unsplit (`A (max - min)` of the direct irradiance times the
    /// change of the patch's view), as a fraction of the direct light all reflecting patches receive (compare
    /// with the tolerance).
    pub largest_left: f64,
    /// Why it stopped: `tolerance` (every patch within it), `levels` (patches still above it are
    /// at the deepest level), `max_growth` (the patch budget was spent, largest first), `off`
    /// (tolerance 0), `no emitting patches`, `no reflecting patches`, or `work` (too many points
    /// times emitting patches; left out, see the report's `left_out`).
    pub stopped_by: String,
    /// Seconds spent.
    pub seconds: f64,
}

/// The zone grid of a [`VoxelizeReport`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct GridReport {
    /// Minimum corner (m).
    pub origin: [f64; 3],
    /// Cell edges (m).
    pub cell: [f64; 3],
    /// Cells per axis.
    pub dims: [u32; 3],
    /// Cells in all.
    pub cells: u64,
}

/// One scene surface of a [`VoxelizeReport`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SurfaceReport {
    /// The surface's name, or `surfaces[i]`.
    pub name: String,
    /// Patches made from it.
    pub patches: u64,
    /// Its area as given, each side counted (m^2).
    pub area: f64,
    /// Triangles dropped as degenerate.
    pub dropped_triangles: u64,
}

/// One medium of a [`VoxelizeReport`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MediumReport {
    /// The medium's name, or `media[i]`.
    pub name: String,
    /// `homogeneous` or `vdb`.
    pub kind: String,
    /// The VDB file, or null.
    pub file: Option<String>,
    /// Grid name to active voxels read (tiles counted as the voxels they cover).
    pub voxels_read: BTreeMap<String, u64>,
    /// Kt-grid voxels kept.
    pub voxels_kept: u64,
    /// Kt-grid voxels below `vacuum_below` or 0.
    pub voxels_vacuum: u64,
    /// Per band, the integral of Kt dV over the medium (m^2).
    pub kt_integral: Vec<f64>,
    /// `[min, max]` world box of what was kept, or null.
    pub bounds: Option<[[f64; 3]; 2]>,
    /// A VDB medium's placed voxel edge (m), or null.
    pub voxel_size: Option<f64>,
    /// Voxels that emit (`radiance`, `blackbody`) below `vacuum_below`, kept at `vacuum_below`.
    #[serde(default)]
    pub emitting_voxels_raised: u64,
    /// Emitting voxels left out (outside the Kt grid's active voxels, or Kt 0 with
    /// `vacuum_below` 0).
    #[serde(default)]
    pub emitting_voxels_left_out: u64,
    /// Blocks of 8^3 voxels in the medium's `cycles_bounds` (0 without it).
    #[serde(default)]
    pub cycles_bounds_blocks: u64,
}

// ---------------------------------------------------------------------------------------------
// zonal-formfactors

/// `factors.zff.report.json` of an estimate (zonal-formfactors, whole file or `--rows` shard;
/// `schemas/formfactors-report.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FormFactorsReport {
    /// `rays` or `hemicube`.
    pub method: String,
    /// (rays only) rays per element.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rays_per_element: Option<u64>,
    /// (rays only) the seed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// (hemicube only) cells along a cube face's edge.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hemicube_resolution: Option<u64>,
    /// (hemicube only) cells of a patch's hemi-cube, one ray each.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hemicube_cells_per_patch: Option<u64>,
    /// (hemicube only) cells of a zone's full cube (0 without zones), one ray each.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cube_cells_per_zone: Option<u64>,
    /// Closest-hit queries traced.
    pub rays: u64,
    /// 3D-DDA steps through non-vacuum zone cells.
    pub grid_steps: u64,
    /// `rays / estimate_seconds` (0 when no time was measured).
    pub rays_per_second: f64,
    /// Time of the estimation alone (s).
    pub estimate_seconds: f64,
    /// Rms binomial error of a row of F (rays); null for hemicube (deterministic).
    pub standard_error_estimate: Option<f64>,
    /// First row held.
    pub row_start: u64,
    /// One past the last row held.
    pub row_end: u64,
    /// Made with `--rows` (raw, unsmoothed rows).
    pub shard: bool,
    /// The smoothing (absent in a shard).
    #[serde(flatten)]
    pub smoothing: Option<SmoothingReport>,
    /// The rows written.
    #[serde(flatten)]
    pub factors: FactorsSummary,
    /// Hierarchical factors only (docs/model.md section 9).
    #[serde(flatten)]
    pub hierarchy: Option<HierarchyReport>,
}

/// The hierarchy of a hierarchical factors file (`exchange` = `hierarchical`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct HierarchyReport {
    /// Always `hierarchical` (dense reports have no such key).
    pub exchange: String,
    /// The `link_ratio` setting.
    pub link_ratio: f64,
    /// The `link_tolerance` setting.
    pub link_tolerance: f64,
    /// The `cluster_cone_deg` setting.
    pub cluster_cone_deg: f64,
    /// Tree nodes (2 N - 1).
    pub nodes: u64,
    /// Deepest leaf (0 in a merge, which reads the tree but does not build it).
    pub depth: u64,
    /// Blocks stored.
    pub blocks: u64,
    /// Blocks built (before the empty ones were dropped).
    pub blocks_built: u64,
    /// Blocks between two leaves (the near field; 0 in a merge).
    pub near_blocks: u64,
    /// `blocks / N`.
    pub blocks_per_element: f64,
    /// Far-block share entries (one per part of each side: its nodes `SHARE_DEPTH` levels down).
    pub member_entries: u64,
    /// `member_entries / N`.
    pub member_entries_per_element: f64,
    /// Bytes of the factors file's arrays.
    pub factors_bytes: u64,
    /// Bytes dense factors of these elements would take.
    pub dense_bytes: u64,
    /// Time to build the tree and the blocks (s; 0 in a merge).
    pub hierarchy_build_seconds: f64,
    /// Over rows with weight > 0 (complete files): the rms of `(sum_j G_ij + escape_i) /
    /// weight_i - 1`, the estimated error of sharing the blocks (the solve restores the rule).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub row_sum_defect_rms: Option<f64>,
    /// Shards joined (a merge only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub merged_shards: Option<u64>,
}

/// `factors.zff.report.json` of `zonal-formfactors merge`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MergeReport {
    /// `rays` or `hemicube`: the shards' method.
    pub method: String,
    /// Number of shards joined.
    pub merged_shards: u64,
    /// The smoothing of the joined rows.
    #[serde(flatten)]
    pub smoothing: SmoothingReport,
    /// The rows written.
    #[serde(flatten)]
    pub factors: FactorsSummary,
}

/// The least-squares smoothing of a factors report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SmoothingReport {
    /// Before smoothing: max over pairs of `|G_ij - G_ji| / min(w_i, w_j)`.
    pub reciprocity_defect_max_before: f64,
    /// The same after smoothing: 0.
    pub reciprocity_defect_max_after: f64,
    /// Largest relative change of a factor by the least-squares step.
    pub smoothing_adjustment_max: f64,
    /// CG iterations.
    pub smoothing_iterations: u64,
    /// Factors the step would have made negative (set to 0).
    pub smoothing_clamped: u64,
}

/// The rows a factors report describes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FactorsSummary {
    /// Over rows with weight > 0: max of `|1 - (sum_j G_ij + escape_i) / weight_i|`.
    pub row_sum_defect_max: f64,
    /// Its mean.
    pub row_sum_defect_mean: f64,
    /// M: matrices (one per distinct Kt across bands).
    pub matrices: u64,
    /// P.
    pub patches: u64,
    /// Z.
    pub zones: u64,
}

// ---------------------------------------------------------------------------------------------
// zonal-solve

/// `solution-<BAND>.zsol.report.json` (zonal-solve; `schemas/solve-report.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SolveReport {
    /// The band solved.
    pub band: String,
    /// Its index.
    pub band_index: u64,
    /// The method that ran: `gauss-seidel`, `jacobi` or `cg`.
    pub method: String,
    /// `--method`, else the scene's `discretisation.solve.method`.
    pub method_requested: String,
    /// Relative residual below `tolerance`.
    pub converged: bool,
    /// Gauss-Seidel sweeps, Jacobi steps, or CG matrix products.
    pub iterations: u64,
    /// The true relative residual reached (null: not a number).
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub relative_residual: f64,
    /// From the scene's `discretisation.solve`.
    pub tolerance: f64,
    /// From the scene's `discretisation.solve`.
    pub max_iterations: u64,
    /// The solve alone (s).
    pub solve_seconds: f64,
    /// N = P + Z.
    pub elements: u64,
    /// P.
    pub patches: u64,
    /// Z.
    pub zones: u64,
    /// Rows solved (N - eliminated).
    pub solved: u64,
    /// Elements that needed no solve.
    pub eliminated: u64,
    /// Reflectance 0.
    pub eliminated_black_patches: u64,
    /// Albedo 0.
    pub eliminated_absorbing_zones: u64,
    /// Weight 0.
    pub eliminated_zero_weight: u64,
    /// `sum W_i e_i` (W).
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub emitted_power: f64,
    /// `sum (1 - R_i)(G B)_i` (W).
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub absorbed_power: f64,
    /// Its part on surfaces (W).
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub absorbed_by_surfaces: f64,
    /// Its part in zones (W).
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub absorbed_by_zones: f64,
    /// `sum escape_i B_i` (W).
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub escaped_power: f64,
    /// `|emitted - absorbed - escaped| / emitted`.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub energy_balance_error: f64,
    /// Largest `|sum_j G_ij + escape_i - W_i| / W_i` of the stored rows.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub summation_defect: f64,
    /// The self terms were replaced by the values implied by conservation.
    pub summation_restored: bool,
    /// 1e-3.
    pub restore_tolerance: f64,
    /// Largest `|G_ij - G_ji| / min(W_i, W_j)`.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub reciprocity_defect: f64,
    /// Off-diagonal entries below zero.
    pub negative_entries: u64,
    /// The matrix of the FACTORS file this band used.
    pub factors_matrix: u64,
    /// File name of the residual history beside it.
    pub residuals: Option<String>,
}

// ---------------------------------------------------------------------------------------------
// zonal-render

/// The `--report` file of zonal-render, a `--frames` part report, or a `--combine` report
/// (`schemas/render-report.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RenderReport {
    /// SHA-256 over the run hash and every view (64 hex).
    pub input_hash: String,
    /// The ELEMENTS file.
    pub elements: String,
    /// The SOLUTION files, in band order.
    pub solutions: Vec<String>,
    /// The image root.
    pub images: String,
    /// Band names, in band order.
    pub bands: Vec<String>,
    /// `flat`, `smooth`, `hybrid` or `baked`.
    pub mode: String,
    /// `n`: `n^2` stratified rays per pixel.
    pub samples_per_axis: u32,
    /// `m`: edge pixels get `m^2` rays instead.
    pub edge_samples_per_axis: u32,
    /// Hybrid mode: light samples per camera ray (null in the other modes).
    pub light_samples: Option<u32>,
    /// Hybrid mode: medium samples per camera ray (null in the other modes).
    pub medium_samples: Option<u32>,
    /// Pixels rendered again as edge pixels (or, in baked mode, for their contrast), in this run.
    pub edge_pixels: u64,
    /// Of those, the ones given `edge_samples_per_axis^2` rays (all of them outside baked mode).
    pub edge_pixels_full: u64,
    /// Baked mode: the rays per axis of the other edge pixels, whose contrast is low (null in
    /// the other modes).
    pub low_contrast_edge_samples_per_axis: Option<u32>,
    /// `scene (own resolution)` (hybrid) or `zones`.
    pub medium: String,
    /// Hybrid mode, per rendered frame `VIEW/NNNN`.
    pub noise: BTreeMap<String, FrameNoise>,
    /// The PNG exposure multiplier.
    pub png_exposure: f64,
    /// The band shown in PNG red, green, blue (`"0"`: black).
    pub png_channels: [String; 3],
    /// Every view of the run.
    pub views: Vec<ViewReport>,
    /// Frames in all views.
    pub frames: u64,
    /// Frames rendered in this run.
    pub frames_rendered: u64,
    /// Frames whose images were current and were kept.
    pub frames_skipped: u64,
    /// Pixels rendered in this run.
    pub pixels: u64,
    /// Camera rays cast in this run.
    pub rays: u64,
    /// Building everything frame-independent (s).
    pub setup_seconds: f64,
    /// Time inside frame rendering (s).
    pub render_seconds: f64,
    /// `pixels / render_seconds / 1e6`; null when nothing was rendered.
    pub mpix_per_second: Option<f64>,
    /// Per rendered frame `VIEW/NNNN`.
    pub frame_stats: BTreeMap<String, FrameStats>,
    /// Every frame's hash `VIEW/NNNN` -> 64 hex.
    pub frame_hashes: BTreeMap<String, String>,
    /// Only in a part report: the frames `[A, B)` it covers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames_range: Option<[u64; 2]>,
    /// Only in a report written by `--combine`: how many parts it joined.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub combined_parts: Option<u64>,
}

/// The noise of one hybrid frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameNoise {
    /// Sum of per-pixel standard errors over sum of pixel values.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub pixel_rel_stderr: f64,
    /// The 8x8-block relMAE that noise alone is expected to cause.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub expected_block_rel_mae: f64,
}

/// Per band (band order) the smallest, largest and mean pixel value of a frame
/// (W m^-2 sr^-1; null: not finite, e.g. the minimum of an empty frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameStats {
    /// Smallest pixel value per band.
    pub min: Vec<Option<f64>>,
    /// Largest pixel value per band.
    pub max: Vec<Option<f64>>,
    /// Mean pixel value per band.
    pub mean: Vec<Option<f64>>,
    /// The frame's rendering time (s): ray casting and integration, without encoding and
    /// writing.
    pub render_seconds: f64,
}

/// One view of a [`RenderReport`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ViewReport {
    /// The view's name.
    pub name: String,
    /// Its frame count.
    pub frames: u64,
    /// Its image folder.
    pub folder: String,
}

// ---------------------------------------------------------------------------------------------
// zonal-reference

/// `reference.report.json` of zonal-reference (`schemas/reference-report.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ReferenceReport {
    /// The scene file.
    pub scene: String,
    /// The ELEMENTS file.
    pub elements: String,
    /// The seed.
    pub seed: u64,
    /// Band names.
    pub bands: Vec<String>,
    /// `scene (own resolution)`.
    pub medium: String,
    /// The media traced at their own resolution.
    pub medium_stats: ReferenceMedium,
    /// One line naming the estimators.
    pub estimator: String,
    /// Band indices traced together.
    pub band_groups: Vec<Vec<u64>>,
    /// `--spp`.
    pub samples_per_pixel: u64,
    /// Every frame rendered.
    pub frames: Vec<ReferenceFrame>,
    /// Pixels rendered.
    pub pixels: u64,
    /// Time spent on images (s).
    pub render_seconds: f64,
    /// Per band, mean over all pixels of all frames.
    pub mean_radiance: Vec<f64>,
    /// Per band, mean over all pixels of the per-pixel standard error.
    pub mean_standard_error: Vec<f64>,
    /// Its mean over bands.
    pub mean_standard_error_all: f64,
    /// When `--radiosity` was given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radiosity: Option<ReferenceRadiosity>,
}

/// The fine medium of a [`ReferenceReport`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ReferenceMedium {
    /// Voxels kept.
    pub voxels: u64,
    /// Cells of the dense grids.
    pub cells: u64,
    /// `[min, max]` world box, or null.
    pub bounds: Option<[[f64; 3]; 2]>,
    /// Per band, the integral of Kt dV (m^2).
    pub kt_integral: Vec<f64>,
    /// Time to build it (s).
    pub seconds: f64,
}

/// One frame of a [`ReferenceReport`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ReferenceFrame {
    /// The view.
    pub view: String,
    /// The frame index.
    pub frame: u64,
    /// The mean-radiance EXR.
    pub image: String,
    /// The standard-error EXR.
    pub stderr_image: String,
    /// Time of the frame (s).
    pub seconds: f64,
    /// Per band, mean over the frame's pixels.
    pub mean_radiance: Vec<f64>,
    /// Per band, mean per-pixel standard error.
    pub mean_standard_error: Vec<f64>,
}

/// The radiosity file of a [`ReferenceReport`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ReferenceRadiosity {
    /// The file written.
    pub file: String,
    /// Samples per element.
    pub samples: u64,
    /// Elements estimated.
    pub elements: u64,
    /// Time (s).
    pub seconds: f64,
}

// ---------------------------------------------------------------------------------------------
// zonal-bake

/// `bake.zbk.report.json` (zonal-bake; `schemas/bake.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct BakeReport {
    /// The ELEMENTS file baked for.
    pub elements: String,
    /// Emitting patches (the lights baked).
    pub lights: u64,
    /// Patches with nodes (those that reflect in some band).
    pub patches_baked: u64,
    /// Surface nodes.
    pub surface_nodes: u64,
    /// Node cells per patch edge.
    pub surface_subdivisions: u32,
    /// Shadow rays per surface node.
    pub surface_samples: u32,
    /// Bake cells per zone edge (after the media's own voxel limit), when the scene has zones.
    pub medium_subdivisions: Option<u32>,
    /// Bake cells, when the scene has zones.
    pub bake_cells: Option<u64>,
    /// Medium nodes computed (grid corners in a zone, refinement tests, refined cells' nodes).
    pub medium_nodes: u64,
    /// Shadow rays per medium node.
    pub medium_samples: u32,
    /// Refined bake cells, and sub-cells per edge of each.
    pub refined_cells: u64,
    /// Sub-cells per edge of a refined cell.
    pub refine: u32,
    /// The refinement test's tolerance.
    pub refine_tolerance: f64,
    /// Time spent on the nodes (s).
    pub bake_seconds: f64,
    /// Size of the artifact's arrays (bytes).
    pub bytes: u64,
}

// ---------------------------------------------------------------------------------------------
// Schemas

/// The JSON Schema of `StageReport<T>` with `title`, pretty-printed with a final newline.
fn schema_of<T: JsonSchema>(title: &str) -> String {
    let mut s = schemars::schema_for!(StageReport<T>);
    let own = schemars::schema_for!(T).get("description").and_then(|d| d.as_str()).unwrap_or_default().to_string();
    s.insert("title".into(), title.into());
    s.insert("description".into(), format!("{own}\n\n`stage`, `seconds`, `max_rss_bytes` and `left_out` are every report's (`schemas/report.schema.json`).").into());
    let mut t = serde_json::to_string_pretty(&s).expect("a schema is plain JSON");
    t.push('\n');
    t
}

/// Every report's JSON Schema: `(file under schemas/reports/, schema text)`, as checked in.
pub fn schemas() -> Vec<(&'static str, String)> {
    vec![
        ("voxelize.schema.json", schema_of::<VoxelizeReport>("zonal-voxelize report (elements.zel.report.json)")),
        ("formfactors.schema.json", schema_of::<FormFactorsReport>("zonal-formfactors report (factors.zff.report.json)")),
        ("formfactors-merge.schema.json", schema_of::<MergeReport>("zonal-formfactors merge report (factors.zff.report.json)")),
        ("solve.schema.json", schema_of::<SolveReport>("zonal-solve report (solution-<BAND>.zsol.report.json)")),
        ("bake.schema.json", schema_of::<BakeReport>("zonal-bake report (bake.zbk.report.json)")),
        ("render.schema.json", schema_of::<RenderReport>("zonal-render report (--report, --part)")),
        ("reference.schema.json", schema_of::<ReferenceReport>("zonal-reference report (reference.report.json)")),
    ]
}
