//! The scene's `discretisation`: the sizes of patches and zones and each stage's settings
//! (form factors, solve, render, bake). Every struct refuses unknown fields.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Discretisation, estimator, solver and render settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Discretisation {
    /// Largest patch edge (m).
    #[serde(default = "default_patch_size")]
    pub patch_size: f64,
    /// Zone edge (m): media are resampled onto a grid of cells this size, cubes for one number,
    /// `[dx, dy, dz]` per axis (e.g. thin across an optically thick layer, coarse along it).
    #[serde(default = "default_zone_size")]
    pub zone_size: ZoneSize,
    /// Zones whose Kt is below this in every band are vacuum (1/m).
    #[serde(default = "default_vacuum_kt")]
    pub vacuum_kt: f64,
    /// Form-factor estimator settings.
    #[serde(default)]
    pub formfactors: FormFactorSettings,
    /// Solver settings.
    #[serde(default)]
    pub solve: SolveSettings,
    /// Render settings.
    #[serde(default)]
    pub render: RenderSettings,
    /// Bake settings (zonal-bake; the `baked` render mode reads the bake).
    #[serde(default)]
    pub bake: BakeSettings,
    /// Light-driven patch refinement (zonal-voxelize, `docs/model.md` section 11).
    #[serde(default)]
    pub patch_refinement: PatchRefinement,
}

/// How zonal-voxelize splits patches across which the direct light from emitting patches changes
/// much (under a light panel's edge, penumbrae, a light close to a wall): a patch is one radiosity,
/// so light that varies across it is carried to the rest of the scene as if it were spread evenly.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PatchRefinement {
    /// A patch is split in four while `A (max - min)` of its direct irradiance over nine points,
    /// times how much its view of the scene changes across it (0 to 1), exceeds this fraction of
    /// all the direct light the scene's reflecting patches receive (0: off). Reflectance is left
    /// out, so that a colour change does not re-split patches and recompute the factors.
    #[serde(default = "default_patch_refinement_tolerance")]
    pub tolerance: f64,
    /// Most times a patch is split (its edge halves each time).
    #[serde(default = "default_patch_refinement_levels")]
    pub levels: u32,
    /// Shadow rays per point (they estimate only the visible part of the closed-form light).
    #[serde(default = "default_patch_refinement_samples")]
    pub samples: u32,
    /// Most patches refinement may add, as a multiple of the patches before it.
    #[serde(default = "default_patch_refinement_growth")]
    pub max_growth: f64,
}

fn default_patch_refinement_tolerance() -> f64 {
    1e-4
}
fn default_patch_refinement_levels() -> u32 {
    4
}
fn default_patch_refinement_samples() -> u32 {
    16
}
fn default_patch_refinement_growth() -> f64 {
    1.0
}

impl Default for PatchRefinement {
    fn default() -> Self {
        PatchRefinement {
            tolerance: default_patch_refinement_tolerance(),
            levels: default_patch_refinement_levels(),
            samples: default_patch_refinement_samples(),
            max_growth: default_patch_refinement_growth(),
        }
    }
}

/// How finely and with how many shadow rays zonal-bake computes the direct light from emitting
/// patches (`docs/model.md` section 10).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BakeSettings {
    /// Node cells per patch edge (an `n x n` grid of nodes on each patch).
    #[serde(default = "default_surface_subdivisions")]
    pub surface_subdivisions: u32,
    /// Shadow rays per surface node (they estimate only the visible, transmitted fraction of the
    /// closed-form unoccluded light).
    #[serde(default = "default_surface_samples")]
    pub surface_samples: u32,
    /// Bake cells per zone edge (never finer than the media's own voxels).
    #[serde(default = "default_medium_subdivisions")]
    pub medium_subdivisions: u32,
    /// Shadow rays per medium node.
    #[serde(default = "default_medium_bake_samples")]
    pub medium_samples: u32,
    /// Sub-cells per edge of a bake cell whose centre its corners miss (1: no refinement).
    #[serde(default = "default_refine")]
    pub refine: u32,
    /// A bake cell is refined when the light at its centre differs from the mean of its corners by
    /// more than this fraction.
    #[serde(default = "default_refine_tolerance")]
    pub refine_tolerance: f64,
    /// The seed of the node samples.
    #[serde(default)]
    pub seed: u64,
}

fn default_surface_subdivisions() -> u32 {
    4
}
fn default_surface_samples() -> u32 {
    64
}
fn default_medium_subdivisions() -> u32 {
    2
}
fn default_medium_bake_samples() -> u32 {
    32
}
fn default_refine() -> u32 {
    8
}
fn default_refine_tolerance() -> f64 {
    0.05
}

impl Default for BakeSettings {
    fn default() -> Self {
        BakeSettings {
            surface_subdivisions: default_surface_subdivisions(),
            surface_samples: default_surface_samples(),
            medium_subdivisions: default_medium_subdivisions(),
            medium_samples: default_medium_bake_samples(),
            refine: default_refine(),
            refine_tolerance: default_refine_tolerance(),
            seed: 0,
        }
    }
}

fn default_patch_size() -> f64 {
    0.1
}
fn default_zone_size() -> ZoneSize {
    ZoneSize::Cube(0.1)
}

/// `discretisation.zone_size`: one edge for cubic zones, or one edge per axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum ZoneSize {
    /// Cubes of this edge (m).
    Cube(f64),
    /// Cells of `[dx, dy, dz]` (m).
    Axes([f64; 3]),
}

impl<'de> Deserialize<'de> for ZoneSize {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use crate::tagged::{fail, Nested};
        match crate::tagged::value(d)? {
            serde_json::Value::Number(n) => n.as_f64().map(ZoneSize::Cube).ok_or_else(|| serde::de::Error::custom("number out of range")),
            serde_json::Value::Array(xs) if xs.len() == 3 => {
                let mut v = [0.0; 3];
                for (i, x) in xs.iter().enumerate() {
                    v[i] = x.as_f64().ok_or_else(|| fail(Nested::new(format!("[{i}]"), format!("expected a number (m), got {x}"))))?;
                }
                Ok(ZoneSize::Axes(v))
            }
            serde_json::Value::Array(xs) => Err(serde::de::Error::custom(format!("expected [dx, dy, dz], three numbers (m), got {} entries", xs.len()))),
            other => Err(serde::de::Error::custom(format!("invalid type: {}, expected a number (m, cubic zones) or [dx, dy, dz] (m per axis)", json_kind(&other)))),
        }
    }
}

/// "string \"0.1\"", "boolean true", ... for an error message.
fn json_kind(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => format!("string {s:?}"),
        serde_json::Value::Bool(b) => format!("boolean {b}"),
        serde_json::Value::Null => "null".into(),
        serde_json::Value::Object(_) => "an object".into(),
        other => other.to_string(),
    }
}

impl ZoneSize {
    /// The cell edge along x, y and z (m).
    pub fn axes(&self) -> [f64; 3] {
        match *self {
            ZoneSize::Cube(h) => [h; 3],
            ZoneSize::Axes(v) => v,
        }
    }
    /// Every edge mapped by `f`, in the same form (for a suggestion).
    pub fn map(&self, f: impl Fn(f64) -> f64) -> ZoneSize {
        match *self {
            ZoneSize::Cube(h) => ZoneSize::Cube(f(h)),
            ZoneSize::Axes(v) => ZoneSize::Axes(v.map(f)),
        }
    }
}

impl std::fmt::Display for ZoneSize {
    /// `0.1` or `[0.1, 0.2, 0.4]`, as the scene writes it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ZoneSize::Cube(h) => write!(f, "{h}"),
            ZoneSize::Axes([x, y, z]) => write!(f, "[{x}, {y}, {z}]"),
        }
    }
}
fn default_vacuum_kt() -> f64 {
    1e-6
}

impl Default for Discretisation {
    fn default() -> Self {
        Discretisation {
            patch_size: default_patch_size(),
            zone_size: default_zone_size(),
            vacuum_kt: default_vacuum_kt(),
            formfactors: Default::default(),
            solve: Default::default(),
            render: Default::default(),
            bake: Default::default(),
            patch_refinement: Default::default(),
        }
    }
}

// One type for the scene's `discretisation.formfactors.method`, zonal-formfactors' `--method` (its
// command line parses the same names) and the estimator library's choice (`zonal_formfactor::Method`).
/// The form-factor estimator.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FormFactorMethod {
    /// Stratified ray shooting through a BVH and the zone grid (default).
    #[default]
    Rays,
    /// The seed's hemi-cube with depth and attenuation buffers.
    Hemicube,
}

impl FormFactorMethod {
    /// Every method.
    pub const ALL: &'static [FormFactorMethod] = &[FormFactorMethod::Rays, FormFactorMethod::Hemicube];
    /// The name used on the command line, in scenes and in files.
    pub fn name(self) -> &'static str {
        match self {
            FormFactorMethod::Rays => "rays",
            FormFactorMethod::Hemicube => "hemicube",
        }
    }
    /// The method called `name`.
    pub fn from_name(name: &str) -> Option<FormFactorMethod> {
        Self::ALL.iter().copied().find(|m| m.name() == name)
    }
}

impl FormFactorSettings {
    /// The one check of these settings (the scene's validation and the estimators both call it):
    /// `Err((field under discretisation.formfactors, what is wrong))`.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if self.rays_per_element == 0 {
            return Err(("rays_per_element", "must be at least 1 (default 4096)".into()));
        }
        if self.hemicube_resolution < MIN_HEMICUBE_RESOLUTION {
            return Err(("hemicube_resolution", format!("must be at least {MIN_HEMICUBE_RESOLUTION} (default 128)")));
        }
        if !(self.link_ratio > 0.0 && self.link_ratio <= 10.0) {
            return Err(("link_ratio", format!("= {} must be in (0, 10] (default 1)", self.link_ratio)));
        }
        if !(self.link_tolerance > 0.0 && self.link_tolerance <= 1.0) {
            return Err(("link_tolerance", format!("= {} must be in (0, 1] (default 0.003)", self.link_tolerance)));
        }
        if !(self.cluster_cone_deg >= 0.0 && self.cluster_cone_deg < 90.0) {
            return Err(("cluster_cone_deg", format!("= {} must be in [0, 90) (default 15)", self.cluster_cone_deg)));
        }
        if self.exchange == ExchangeStorage::Hierarchical && self.method != FormFactorMethod::Rays {
            return Err(("exchange", "= \"hierarchical\" needs method \"rays\" (the hemi-cube estimator fills dense rows)".into()));
        }
        Ok(())
    }
}

/// The smallest hemi-cube face resolution (cells along an edge; the side faces are half as tall,
/// at least one cell).
pub const MIN_HEMICUBE_RESOLUTION: u32 = 2;

// Also the settings the estimators take (`zonal_formfactor::Settings` is this type).
/// Form-factor estimator settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FormFactorSettings {
    /// Estimator (the command line's `--method` overrides it).
    #[serde(default)]
    pub method: FormFactorMethod,
    /// Rays shot from each element (`rays`).
    #[serde(default = "default_rays")]
    pub rays_per_element: u32,
    /// Random seed (`rays`); results are deterministic for a given seed.
    #[serde(default)]
    pub seed: u64,
    /// Hemi-cube face resolution in cells (`hemicube`).
    #[serde(default = "default_hemicube")]
    pub hemicube_resolution: u32,
    /// How the exchange areas are stored: every pair (`dense`), blocks of clusters
    /// (`hierarchical`, docs/model.md section 9), or `auto` (dense where it fits, default).
    #[serde(default)]
    pub exchange: ExchangeStorage,
    /// `hierarchical`: two clusters share one block when the larger one's diameter is at most
    /// this fraction of the gap between them (smaller: more blocks, closer to dense).
    #[serde(default = "default_link_ratio")]
    pub link_ratio: f64,
    /// `hierarchical`: the largest estimated error of one block, as a fraction of the smaller
    /// side's weight (docs/model.md section 9; smaller: more blocks, closer to dense).
    #[serde(default = "default_link_tolerance")]
    pub link_tolerance: f64,
    /// `hierarchical`: patches whose normals spread by more than this angle (degrees) are not
    /// clustered together.
    #[serde(default = "default_cluster_cone")]
    pub cluster_cone_deg: f64,
}

/// `discretisation.formfactors.exchange`: how the exchange areas are stored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ExchangeStorage {
    /// Dense where the N x N matrices take at most `AUTO_DENSE_BYTES` and fit the memory
    /// budget, else hierarchical (default).
    #[default]
    Auto,
    /// Every pair of elements (f32 [M, N, N]).
    Dense,
    /// Blocks of clusters, O(N log N) (docs/model.md section 9).
    Hierarchical,
}

impl ExchangeStorage {
    /// The name used on the command line, in scenes and in files.
    pub fn name(self) -> &'static str {
        match self {
            ExchangeStorage::Auto => "auto",
            ExchangeStorage::Dense => "dense",
            ExchangeStorage::Hierarchical => "hierarchical",
        }
    }
}

fn default_link_ratio() -> f64 {
    1.0
}
fn default_link_tolerance() -> f64 {
    3e-3
}
fn default_cluster_cone() -> f64 {
    15.0
}

fn default_rays() -> u32 {
    4096
}
fn default_hemicube() -> u32 {
    128
}

impl Default for FormFactorSettings {
    fn default() -> Self {
        FormFactorSettings {
            method: Default::default(),
            rays_per_element: default_rays(),
            seed: 0,
            hemicube_resolution: default_hemicube(),
            exchange: Default::default(),
            link_ratio: default_link_ratio(),
            link_tolerance: default_link_tolerance(),
            cluster_cone_deg: default_cluster_cone(),
        }
    }
}

// One type for the scene's `discretisation.solve.method`, zonal-solve's `--method` (its command
// line parses the same names) and the solver library's choice (`zonal_solver::Method`).
/// The linear solver.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SolveMethod {
    /// Conjugate gradients where they apply, else Gauss-Seidel (default).
    #[default]
    Auto,
    /// Gauss-Seidel (the seed's choice).
    GaussSeidel,
    /// Jacobi.
    Jacobi,
    /// Conjugate gradients on the symmetric form.
    Cg,
}

impl SolveMethod {
    /// Every method, for `--help` and parsing.
    pub const ALL: &'static [SolveMethod] = &[SolveMethod::Auto, SolveMethod::GaussSeidel, SolveMethod::Jacobi, SolveMethod::Cg];
    /// The command-line, scene and report name.
    pub fn name(self) -> &'static str {
        match self {
            SolveMethod::Auto => "auto",
            SolveMethod::GaussSeidel => "gauss-seidel",
            SolveMethod::Jacobi => "jacobi",
            SolveMethod::Cg => "cg",
        }
    }
    /// The method called `name`.
    pub fn from_name(s: &str) -> Option<SolveMethod> {
        Self::ALL.iter().copied().find(|m| m.name() == s)
    }
}

/// Solver settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SolveSettings {
    /// Solver (the command line's `--method` overrides it).
    #[serde(default)]
    pub method: SolveMethod,
    /// Stop when the relative residual is below this.
    #[serde(default = "default_tol")]
    pub tolerance: f64,
    /// Give up (and fail) after this many iterations.
    #[serde(default = "default_iters")]
    pub max_iterations: u32,
}

fn default_tol() -> f64 {
    1e-8
}
fn default_iters() -> u32 {
    100_000
}

impl Default for SolveSettings {
    fn default() -> Self {
        SolveSettings { method: Default::default(), tolerance: default_tol(), max_iterations: default_iters() }
    }
}

/// How the renderer shows the solution.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RenderMode {
    /// Constant radiosity per patch and per zone.
    Flat,
    /// Interpolated from patch vertices and zone corners (the seed's eq. 33).
    Smooth,
    /// Direct light from emitting patches computed per pixel sample (shadow rays, equiangular
    /// sampling in media), the medium drawn at its own resolution, and the solve's remainder (light
    /// that reflected or scattered at least once) interpolated as in `smooth`.
    Hybrid,
    /// The hybrid split with the direct light read from the bake (`zonal-bake`): no shadow rays
    /// and no random numbers per pixel, so a frame is the same on every run (default).
    #[default]
    Baked,
}

/// Render settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RenderSettings {
    /// Flat, smooth, hybrid or baked (the default).
    #[serde(default)]
    pub mode: RenderMode,
    /// Stratified sub-pixel samples per pixel along each axis (n x n samples); by default 1 in
    /// baked mode (its contrast finds the detail) and 2 in the others: see
    /// [`RenderSettings::samples`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples_per_axis: Option<u32>,
    /// Pixels whose n x n samples see different surfaces (or a surface and nothing) are sampled
    /// again with this many per axis (edge-aware sampling); 0 or at most `samples_per_axis` turns
    /// it off.
    #[serde(default = "default_edge_spp")]
    pub edge_samples_per_axis: u32,
    /// Baked mode: pixels whose value differs from a neighbour's by more than this fraction (of
    /// the two's mean, in any band) are sampled again like edges (detail inside a medium, such
    /// as a flame's); infinite turns it off.
    #[serde(default = "default_contrast")]
    pub contrast_threshold: f64,
    /// Hybrid mode: light samples per camera sample for the direct light at the surface hit.
    #[serde(default = "default_light_samples")]
    pub light_samples: u32,
    /// Hybrid mode: light samples per camera sample for single scattering along the camera ray
    /// through a medium (one equiangular distance each).
    #[serde(default = "default_medium_samples")]
    pub medium_samples: u32,
    /// Hybrid mode: the seed of the light samples (a frame is deterministic for a seed).
    #[serde(default)]
    pub seed: u64,
    /// Exposure multiplier for the PNG preview only (the EXR is linear radiance).
    #[serde(default = "default_exposure")]
    pub png_exposure: f64,
}

fn default_contrast() -> f64 {
    0.2
}
fn default_edge_spp() -> u32 {
    6
}
fn default_light_samples() -> u32 {
    2
}
fn default_medium_samples() -> u32 {
    4
}
fn default_exposure() -> f64 {
    1.0
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings { mode: Default::default(), samples_per_axis: None, edge_samples_per_axis: default_edge_spp(), contrast_threshold: default_contrast(), light_samples: default_light_samples(), medium_samples: default_medium_samples(), seed: 0, png_exposure: default_exposure() }
    }
}

impl RenderSettings {
    /// `samples_per_axis` as given, or the mode's default: 1 in baked mode, 2 in the others.
    pub fn samples(&self) -> u32 {
        self.samples_per_axis.unwrap_or(if self.mode == RenderMode::Baked { 1 } else { 2 })
    }
}
