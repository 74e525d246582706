//! The scene format's types: what is in a scene (bands, materials, surfaces, media, cameras);
//! the stages' settings (`discretisation`) are in `settings.rs`. Every struct refuses unknown
//! fields.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use crate::settings::Discretisation;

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
    /// True when every band is 0.
    pub fn is_zero(&self) -> bool {
        match self {
            PerBand::Uniform(v) => *v == 0.0,
            PerBand::Bands(v) => v.iter().all(|&x| x == 0.0),
        }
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
    /// Volume emission as radiance per unit length (W m^-3 sr^-1), not tied to the absorption
    /// (Cycles' Emission Strength x Emission Color); adds to `emission`. Needs Ka > 0 wherever it
    /// is not 0 (a zone emits in proportion to what it absorbs: E = pi radiance / Ka).
    #[serde(default, skip_serializing_if = "PerBand::is_zero")]
    pub radiance: PerBand,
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
        let (e, l) = (self.emission.resolve(nb), self.radiance.resolve(nb));
        let emission = (0..nb).map(|b| e[b] + emission_of_radiance(l[b], (1.0 - albedo[b]) * kt[b])).collect();
        Some((kt, albedo, emission))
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
    /// Volume emission as radiance per unit length (W m^-3 sr^-1) per band, not multiplied by
    /// the density (Cycles' Emission Strength x Emission Color); adds to `emission`.
    #[serde(default, skip_serializing_if = "GridValue::is_zero")]
    pub radiance: GridValue,
    /// Blackbody emission from a temperature field, as Cycles' Principled Volume computes it;
    /// adds to `emission` (three bands, linear Rec.709 R, G, B).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blackbody: Option<Blackbody>,
    /// A constant radiance over the medium's volume bounds as Cycles builds them for a fluid
    /// domain (whole 8^3-voxel blocks around the seed grids' voxels, the empty voxels in them
    /// too), for a Principled Volume's constant Emission Strength.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycles_bounds: Option<CyclesBounds>,
    /// Voxels whose `kt` grid value is below this are vacuum.
    #[serde(default)]
    pub vacuum_below: f64,
    /// How the grids are read between voxel centres: `box` (each voxel a constant box, the
    /// default) or `trilinear` (as Cycles samples a fluid domain: every grid interpolated between
    /// voxel centres, blackbody emission from the interpolated temperature), drawn as boxes of half
    /// a voxel, on which the interpolated Kt, albedo and radiance are exact means.
    #[serde(default, skip_serializing_if = "Interpolation::is_box")]
    pub interpolation: Interpolation,
}

/// `media[i].cycles_bounds`: Cycles' volume bounds of a fluid domain, filled with a constant
/// radiance. The bounds are the blocks of 8 x 8 x 8 voxels (OpenVDB leaf nodes, aligned at voxel
/// index 0 of the grids' index space) that hold a voxel within `padding` face steps of a seed
/// voxel, a voxel whose value in one of `grids` is above its `above`; each block is whole (index
/// `8 k - 1/2 .. 8 k + 8 - 1/2` per axis). Inside them the medium emits `radiance` per unit
/// length, constant (not interpolated, not times the density), on top of `radiance`, and voxels
/// whose Kt is below `vacuum_below` are kept at `vacuum_below` there (which must be above 0).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CyclesBounds {
    /// The grids whose voxels seed the bounds (Cycles: every voxel attribute the shader reads).
    pub grids: Vec<BoundsGrid>,
    /// Face-neighbour dilations of the seed voxels (Cycles: 1 for Linear interpolation, 2 for
    /// Cubic, 0 for Closest).
    pub padding: u32,
    /// Radiance per unit length (W m^-3 sr^-1) per band inside the bounds (a constant Emission
    /// Strength x Emission Color).
    #[serde(default, skip_serializing_if = "PerBand::is_zero")]
    pub radiance: PerBand,
    /// Blackbody emission at one temperature inside the bounds (a Principled Volume whose
    /// Temperature Attribute is empty), added to `radiance`; three bands (linear Rec.709).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blackbody: Option<BoundsBlackbody>,
}

/// `cycles_bounds.blackbody`: Cycles' Principled Volume blackbody at a constant temperature,
/// radiance `sigma 1e-6 / pi * mix(1, T^4, intensity) * colour(T) * tint` (as [`Blackbody`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BoundsBlackbody {
    /// The temperature T (K): Cycles' Temperature input.
    pub temperature: f64,
    /// Cycles' Blackbody Intensity.
    #[serde(default = "unit")]
    pub intensity: f64,
    /// Cycles' Blackbody Tint per band.
    #[serde(default = "one")]
    pub tint: PerBand,
}

/// The most `cycles_bounds.padding` (voxels) a scene may ask for.
pub const MAX_BOUNDS_PADDING: u32 = 64;

/// A grid that seeds [`CyclesBounds`]: its voxels with value above `above` (Cycles: the fluid
/// domain's Empty Space, `clipping`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BoundsGrid {
    /// Grid name in the VDB file (e.g. `density`).
    pub grid: String,
    /// Voxels with a value above this seed the bounds.
    pub above: f64,
}

/// `media[i].interpolation` of a VDB medium.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// Each voxel a box of constant coefficients.
    #[default]
    Box,
    /// Trilinear between voxel centres (Cycles' default for volumes), as boxes of half a voxel.
    Trilinear,
}

impl Interpolation {
    /// True for the default, `box`.
    pub fn is_box(&self) -> bool {
        *self == Interpolation::Box
    }
}

/// Blackbody emission, as Cycles' Principled Volume: radiance per unit length
/// `sigma 1e-6 / pi * mix(1, T^4, intensity) * colour(T) * tint` per band, `sigma` the
/// Stefan-Boltzmann constant, `colour(T)` the blackbody's linear Rec.709 colour of luminance 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Blackbody {
    /// The temperature field (K).
    pub temperature: Temperature,
    /// Cycles' Blackbody Intensity: 0 gives `sigma 1e-6 / pi` whatever T, 1 the physical `T^4` law.
    #[serde(default = "unit")]
    pub intensity: f64,
    /// Cycles' Blackbody Tint per band.
    #[serde(default = "one")]
    pub tint: PerBand,
}

/// A temperature field from a grid: `T = offset + scale * v` where the grid value `v > above`,
/// else 0 K. Blender's fluid domain gives Cycles `flame_ignition + flame (flame_max_temp -
/// flame_ignition)` (x the Temperature socket) where `flame > 0.01`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Temperature {
    /// Grid name in the VDB file (e.g. `flame`).
    pub grid: String,
    /// Kelvin added where the grid is above `above`.
    #[serde(default)]
    pub offset: f64,
    /// Kelvin per unit of the grid.
    pub scale: f64,
    /// Grid values at or below this give 0 K.
    #[serde(default)]
    pub above: f64,
}

impl Temperature {
    /// T (K) for the grid value `v`.
    pub fn kelvin(&self, v: f64) -> f64 {
        if v > self.above {
            (self.offset + self.scale * v).max(0.0)
        } else {
            0.0
        }
    }
}

fn unit() -> f64 {
    1.0
}

/// E (W/m^2, emitted as `4 Ka E` per unit volume) that gives radiance `l` per unit length in a
/// medium of absorption `ka`: `pi l / ka`; 0 where `l` is 0 (validation refuses `l > 0` where
/// `ka` is 0).
pub fn emission_of_radiance(l: f64, ka: f64) -> f64 {
    if l > 0.0 && ka > 0.0 {
        std::f64::consts::PI * l / ka
    } else {
        0.0
    }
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

impl GridValue {
    /// True for the constant 0 (the default).
    pub fn is_zero(&self) -> bool {
        matches!(self, GridValue::Constant(p) if p.is_zero())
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
