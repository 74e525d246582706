//! The scene format's types. Every struct refuses unknown fields.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A 3-vector (m, or a direction).
pub type V3 = [f64; 3];

/// One scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Optional free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Frequency bands, solved independently (e.g. R, G, B). At least one.
    pub bands: Vec<Band>,
    /// Named surface materials.
    pub materials: BTreeMap<String, Material>,
    /// Opaque, ideally diffuse surfaces.
    pub surfaces: Vec<Surface>,
    /// Participating media (none: the scene is in vacuum).
    #[serde(default)]
    pub media: Vec<Medium>,
    /// How finely to discretise, and estimator and solver settings.
    #[serde(default)]
    pub discretisation: Discretisation,
    /// Single cameras.
    #[serde(default)]
    pub cameras: Vec<Camera>,
    /// Camera paths (sequences of frames), inline or in their own files.
    #[serde(default)]
    pub camera_paths: Vec<CameraPath>,
}

/// A frequency band.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Band {
    /// Name, unique; used in file names and EXR channel names (R, G, B, ...).
    pub name: String,
    /// Optional wavelength range [from, to] in nm (documentation only; bands are independent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wavelength_nm: Option<[f64; 2]>,
}

/// A value per band: one number for every band, or one entry per band.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum PerBand {
    /// The same value in every band.
    Uniform(f64),
    /// One value per band, in band order.
    Bands(Vec<f64>),
}

impl<'de> Deserialize<'de> for PerBand {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use crate::tagged::{fail, Nested};
        match crate::tagged::value(d)? {
            serde_json::Value::Number(n) => n.as_f64().map(PerBand::Uniform).ok_or_else(|| serde::de::Error::custom("number out of range")),
            serde_json::Value::Array(xs) => xs
                .iter()
                .enumerate()
                .map(|(i, x)| x.as_f64().ok_or_else(|| fail(Nested::new(format!("[{i}]"), format!("expected a number, got {x}")))))
                .collect::<Result<Vec<_>, _>>()
                .map(PerBand::Bands),
            other => Err(serde::de::Error::custom(format!("expected a number (every band) or an array of numbers (one per band), got {other}"))),
        }
    }
}

impl Default for PerBand {
    fn default() -> Self {
        PerBand::Uniform(0.0)
    }
}

impl PerBand {
    /// The value in band `b` (validation guarantees the length).
    pub fn get(&self, b: usize) -> f64 {
        match self {
            PerBand::Uniform(v) => *v,
            PerBand::Bands(v) => v[b],
        }
    }
    /// The values for `n` bands.
    pub fn resolve(&self, n: usize) -> Vec<f64> {
        (0..n).map(|b| self.get(b)).collect()
    }
    /// True when every band has the same value.
    pub fn is_uniform(&self) -> bool {
        match self {
            PerBand::Uniform(_) => true,
            PerBand::Bands(v) => v.iter().all(|&x| x == v[0]),
        }
    }
}

/// A diffuse surface material.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Diffuse reflectance rho in [0, 1] per band.
    pub reflectance: PerBand,
    /// Emitted flux density E >= 0 per band (W/m^2); a Lambertian emitter of radiance L has E = pi L.
    #[serde(default)]
    pub emission: PerBand,
}

/// Which faces of a surface take part: the front (the side its normal points to) or both.
///
/// A one-sided surface is black and dark on its back; a two-sided one is split into two patches,
/// one per side, with independent radiosities.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Sides {
    /// Front face only (default).
    #[default]
    One,
    /// Both faces.
    Two,
}

/// Which way a box's faces point.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Facing {
    /// Normals point out of the box (an object).
    #[default]
    Outward,
    /// Normals point into the box (a room).
    Inward,
}

/// A face of an axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, JsonSchema)]
pub enum BoxFace {
    /// The face at min x.
    #[serde(rename = "-x")]
    NegX,
    /// The face at max x.
    #[serde(rename = "+x")]
    PosX,
    /// The face at min y.
    #[serde(rename = "-y")]
    NegY,
    /// The face at max y.
    #[serde(rename = "+y")]
    PosY,
    /// The face at min z.
    #[serde(rename = "-z")]
    NegZ,
    /// The face at max z.
    #[serde(rename = "+z")]
    PosZ,
}

/// An affine placement of local coordinates: `world = origin + x * x_axis + y * y_axis + z * z_axis`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    /// World position of local (0, 0, 0).
    #[serde(default)]
    pub origin: V3,
    /// World image of local +x.
    #[serde(default = "x_axis")]
    pub x_axis: V3,
    /// World image of local +y.
    #[serde(default = "y_axis")]
    pub y_axis: V3,
    /// World image of local +z.
    #[serde(default = "z_axis")]
    pub z_axis: V3,
}

fn x_axis() -> V3 {
    [1.0, 0.0, 0.0]
}
fn y_axis() -> V3 {
    [0.0, 1.0, 0.0]
}
fn z_axis() -> V3 {
    [0.0, 0.0, 1.0]
}

impl Default for Placement {
    fn default() -> Self {
        Placement { origin: [0.0; 3], x_axis: x_axis(), y_axis: y_axis(), z_axis: z_axis() }
    }
}

impl Placement {
    /// Maps a local point to world space.
    pub fn apply(&self, p: V3) -> V3 {
        let mut out = self.origin;
        for (a, o) in out.iter_mut().enumerate() {
            *o += p[0] * self.x_axis[a] + p[1] * self.y_axis[a] + p[2] * self.z_axis[a];
        }
        out
    }
    /// The determinant of the linear part.
    pub fn determinant(&self) -> f64 {
        let (a, b, c) = (self.x_axis, self.y_axis, self.z_axis);
        a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) + a[2] * (b[0] * c[1] - b[1] * c[0])
    }
}

// Deserialized by hand (`crate::tagged`) rather than by serde's internally tagged derive, which
// buffers the content and loses the JSON path of an error inside it.
/// An opaque surface (`"type": "quad" | "box" | "obj"`).
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Surface {
    /// A parallelogram `origin + s * edge_u + t * edge_v`, s, t in [0, 1]; its front normal is
    /// `edge_u x edge_v`.
    Quad(QuadSurface),
    /// An axis-aligned box's faces.
    Box(BoxSurface),
    /// A triangle mesh from a Wavefront OBJ file (read with tobj; polygons are triangulated).
    Obj(ObjSurface),
}

impl Surface {
    /// The material name.
    pub fn material(&self) -> &str {
        match self {
            Surface::Quad(q) => &q.material,
            Surface::Box(b) => &b.material,
            Surface::Obj(o) => &o.material,
        }
    }
    /// Its own `patch_size`, if it has one.
    pub fn patch_size(&self) -> Option<f64> {
        match self {
            Surface::Quad(q) => q.patch_size,
            Surface::Box(b) => b.patch_size,
            Surface::Obj(o) => o.patch_size,
        }
    }
    /// The sides flag.
    pub fn sides(&self) -> Sides {
        match self {
            Surface::Quad(q) => q.sides,
            Surface::Box(b) => b.sides,
            Surface::Obj(o) => o.sides,
        }
    }
}

impl<'de> Deserialize<'de> for Surface {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        crate::tagged::deserialize(d, &["quad", "box", "obj"], |kind, v| match kind {
            "quad" => crate::tagged::variant(v).map(Surface::Quad),
            "box" => crate::tagged::variant(v).map(Surface::Box),
            _ => crate::tagged::variant(v).map(Surface::Obj),
        })
    }
}

// Deserialized by hand, like `Surface`.
/// A participating medium (`"type": "homogeneous" | "vdb"`).
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Medium {
    /// A homogeneous axis-aligned box. Give either `kt` and `albedo`, or `ka` and `ks`.
    Homogeneous(HomogeneousMedium),
    /// An OpenVDB fog volume (e.g. a Blender smoke/fire cache), mapped to Kt, albedo and emission.
    Vdb(VdbMedium),
}

impl<'de> Deserialize<'de> for Medium {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        crate::tagged::deserialize(d, &["homogeneous", "vdb"], |kind, v| match kind {
            "homogeneous" => crate::tagged::variant(v).map(Medium::Homogeneous),
            _ => crate::tagged::variant(v).map(Medium::Vdb),
        })
    }
}

/// A parallelogram `origin + s * edge_u + t * edge_v`, s, t in [0, 1]; its front normal is
/// `edge_u x edge_v`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct QuadSurface {
    /// Optional name, for reports.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// One corner.
    pub origin: V3,
    /// First edge from `origin`.
    pub edge_u: V3,
    /// Second edge from `origin`.
    pub edge_v: V3,
    /// Material name.
    pub material: String,
    /// One- or two-sided.
    #[serde(default)]
    pub sides: Sides,
    /// This surface's own largest patch edge (m), in place of `discretisation.patch_size`: finer
    /// where the light varies fast (a floor under a flame), coarser where it does not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patch_size: Option<f64>,
}

/// An axis-aligned box's faces.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BoxSurface {
    /// Optional name, for reports.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Minimum corner.
    pub min: V3,
    /// Maximum corner.
    pub max: V3,
    /// Material name.
    pub material: String,
    /// Whether the normals point out (an object) or in (a room).
    #[serde(default)]
    pub facing: Facing,
    /// Faces to leave out (e.g. `["+z"]` for a room open at the front).
    #[serde(default)]
    pub omit: Vec<BoxFace>,
    /// One- or two-sided.
    #[serde(default)]
    pub sides: Sides,
    /// This surface's own largest patch edge (m), in place of `discretisation.patch_size`: finer
    /// where the light varies fast (a floor under a flame), coarser where it does not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patch_size: Option<f64>,
}

/// A triangle mesh from a Wavefront OBJ file (read with tobj; polygons are triangulated).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjSurface {
    /// Optional name, for reports.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// The OBJ file, relative to the scene file.
    pub file: String,
    /// Placement of the mesh's coordinates in the scene.
    #[serde(default)]
    pub placement: Placement,
    /// Material name (for every face).
    pub material: String,
    /// One- or two-sided.
    #[serde(default)]
    pub sides: Sides,
    /// This surface's own largest patch edge (m), in place of `discretisation.patch_size`: finer
    /// where the light varies fast (a floor under a flame), coarser where it does not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patch_size: Option<f64>,
}

/// A homogeneous axis-aligned box. Give either `kt` and `albedo`, or `ka` and `ks`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HomogeneousMedium {
    /// Optional name, for reports.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Minimum corner.
    pub min: V3,
    /// Maximum corner.
    pub max: V3,
    /// Extinction Kt (1/m), with `albedo`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kt: Option<PerBand>,
    /// Scattering albedo Ks / Kt in [0, 1], with `kt`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub albedo: Option<PerBand>,
    /// Absorption Ka (1/m), with `ks`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ka: Option<PerBand>,
    /// Scattering Ks (1/m), with `ka`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ks: Option<PerBand>,
    /// Emission E (W/m^2); the medium emits 4 Ka E per unit volume.
    #[serde(default)]
    pub emission: PerBand,
}

impl HomogeneousMedium {
    /// `(Kt, albedo, emission)` per band for `nb` bands, from `kt`+`albedo` or from `ka`+`ks`
    /// (albedo `Ks / Kt`, 0 where Kt is 0). `None` only for a medium validation would refuse
    /// (neither pair given).
    pub fn coefficients(&self, nb: usize) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        let (kt, albedo) = match (&self.kt, &self.albedo, &self.ka, &self.ks) {
            (Some(kt), Some(al), _, _) => (kt.resolve(nb), al.resolve(nb)),
            (_, _, Some(ka), Some(ks)) => {
                let (ka, ks) = (ka.resolve(nb), ks.resolve(nb));
                let t: Vec<f64> = (0..nb).map(|b| ka[b] + ks[b]).collect();
                let al = (0..nb).map(|b| if t[b] > 0.0 { ks[b] / t[b] } else { 0.0 }).collect();
                (t, al)
            }
            _ => return None,
        };
        Some((kt, albedo, self.emission.resolve(nb)))
    }
}

/// An OpenVDB fog volume (e.g. a Blender smoke/fire cache), mapped to Kt, albedo and emission.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct VdbMedium {
    /// Optional name, for reports.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// The .vdb file, relative to the scene file.
    pub file: String,
    /// Placement of the grid's (domain-local) coordinates in the scene.
    #[serde(default)]
    pub placement: Placement,
    /// Kt per band = scale * value of this grid.
    pub kt: GridScale,
    /// Albedo per band: a constant, or a scaled grid.
    pub albedo: GridValue,
    /// Emission E per band: a constant, a scaled grid, or one grid per band.
    #[serde(default)]
    pub emission: GridValue,
    /// Voxels whose `kt` grid value is below this are vacuum.
    #[serde(default)]
    pub vacuum_below: f64,
}

/// A grid scaled per band: value in band b = `scale[b] * grid(x)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GridScale {
    /// Grid name in the VDB file (e.g. `density`).
    pub grid: String,
    /// Scale per band.
    pub scale: PerBand,
}

/// A per-band quantity of a VDB medium.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum GridValue {
    /// The same constant(s) everywhere.
    Constant(PerBand),
    /// One grid scaled per band.
    Grid(GridScale),
    /// One grid per band (e.g. `color_r`, `color_g`, `color_b`), each times `scale[b]`.
    Grids(GridsScale),
}

impl<'de> Deserialize<'de> for GridValue {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use crate::tagged::{fail, variant};
        match crate::tagged::value(d)? {
            v @ (serde_json::Value::Number(_) | serde_json::Value::Array(_)) => variant(v).map(GridValue::Constant).map_err(fail),
            serde_json::Value::Object(m) if m.contains_key("grids") => variant(serde_json::Value::Object(m)).map(GridValue::Grids).map_err(fail),
            serde_json::Value::Object(m) if m.contains_key("grid") => variant(serde_json::Value::Object(m)).map(GridValue::Grid).map_err(fail),
            other => Err(serde::de::Error::custom(format!(
                "expected a constant (a number, or one per band), {{\"grid\": NAME, \"scale\": ...}} or {{\"grids\": [NAME per band], \"scale\": ...}}, got {other}"
            ))),
        }
    }
}

impl Default for GridValue {
    fn default() -> Self {
        GridValue::Constant(PerBand::Uniform(0.0))
    }
}

/// One grid per band, each scaled.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GridsScale {
    /// Grid names, one per band.
    pub grids: Vec<String>,
    /// Scale per band.
    #[serde(default = "one")]
    pub scale: PerBand,
}

fn one() -> PerBand {
    PerBand::Uniform(1.0)
}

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
    /// Stratified sub-pixel samples per pixel along each axis (n x n samples).
    #[serde(default = "default_spp")]
    pub samples_per_axis: u32,
    /// Pixels whose n x n samples see different surfaces (or a surface and nothing) are sampled
    /// again with this many per axis (edge-aware sampling); 0 or at most `samples_per_axis` turns
    /// it off.
    #[serde(default = "default_edge_spp")]
    pub edge_samples_per_axis: u32,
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

fn default_spp() -> u32 {
    2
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
        RenderSettings { mode: Default::default(), samples_per_axis: default_spp(), edge_samples_per_axis: default_edge_spp(), light_samples: default_light_samples(), medium_samples: default_medium_samples(), seed: 0, png_exposure: default_exposure() }
    }
}

/// A pinhole camera. Film (u, v) in [0,1]^2, u to the right and v down, maps to the direction
/// `normalize(((2u-1) tan(vfov/2) aspect, (1-2v) tan(vfov/2), -1))` in the camera frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Name (used as the image folder name); unique.
    #[serde(default)]
    pub name: String,
    /// Eye position.
    pub eye: V3,
    /// A point looked at.
    pub look_at: V3,
    /// Up vector.
    #[serde(default = "y_axis")]
    pub up: V3,
    /// Vertical field of view, full angle, degrees.
    pub vfov_deg: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

/// A named sequence of frames, inline (`frames`) or in a camera path file (`file`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraPath {
    /// Name (the image folder name).
    pub name: String,
    /// Frames, inline.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<Vec<Camera>>,
    /// A camera path file, relative to the scene file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
}

/// A camera path file: `{"name": ..., "frames": [camera, ...]}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraPathFile {
    /// Name (the image folder name when rendered on its own).
    pub name: String,
    /// The frames.
    pub frames: Vec<Camera>,
}
