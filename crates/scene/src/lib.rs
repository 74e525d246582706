//! `zonal-scene`: the scene file (one JSON document per scene), its validation and its schema.
//!
//! Overview of types:
//! - [`Scene`] and its parts: [`Band`], [`Material`], [`Surface`], [`Medium`],
//!   [`Discretisation`], [`Camera`], [`CameraPath`]. They derive `serde` and `schemars`;
//!   `schemas/scene.schema.json` is generated from them (`zonal-inspect schema`) and a test fails
//!   when the checked-in schema drifts.
//! - [`LoadedScene`]: a parsed, validated scene with its file's directory, so that relative paths
//!   (OBJ meshes, VDB files, camera path files) resolve against the scene file.
//! - [`SceneError`]: names the file, the JSON path of the offending field and the fix.
//!
//! Per-band values ([`PerBand`]) are a single number (every band) or an array with one entry per band.
#![deny(missing_docs)]

mod error;
mod settings;
mod tagged;
mod types;
mod validate;

pub mod ineffective;
pub use error::SceneError;
pub use settings::*;
pub use types::*;

use std::path::{Path, PathBuf};

/// A parsed and validated scene, with the directory its relative paths resolve against.
#[derive(Clone, Debug)]
pub struct LoadedScene {
    /// The scene.
    pub scene: Scene,
    /// The scene file.
    pub path: PathBuf,
    /// The directory of the scene file.
    pub dir: PathBuf,
}

impl LoadedScene {
    /// Reads, parses and validates a scene file.
    pub fn load(path: &Path) -> Result<LoadedScene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::new(path, "", format!("cannot read the scene file: {e}")))?;
        Self::from_str(path, &text)
    }

    /// Parses and validates scene text as if read from `path`.
    pub fn from_str(path: &Path, text: &str) -> Result<LoadedScene, SceneError> {
        let scene: Scene = parse_json(path, text)?;
        validate::validate(path, &scene)?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(LoadedScene { scene, path: path.to_path_buf(), dir })
    }

    /// A path given in the scene, resolved against the scene file's directory.
    pub fn resolve(&self, rel: &str) -> PathBuf {
        let p = Path::new(rel);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.dir.join(p)
        }
    }

    /// Number of bands.
    pub fn band_count(&self) -> usize {
        self.scene.bands.len()
    }

    /// Band names.
    pub fn band_names(&self) -> Vec<String> {
        self.scene.bands.iter().map(|b| b.name.clone()).collect()
    }

    /// Every view to render: each camera as a one-frame sequence, then each camera path (inline or
    /// from its file), as `(name, frames)`.
    pub fn views(&self) -> Result<Vec<(String, Vec<Camera>)>, SceneError> {
        let mut out: Vec<(String, Vec<Camera>)> = self.scene.cameras.iter().map(|c| (c.name.clone(), vec![c.clone()])).collect();
        for (i, p) in self.scene.camera_paths.iter().enumerate() {
            let frames = match (&p.frames, &p.file) {
                (Some(f), None) => f.clone(),
                (None, Some(file)) => load_camera_path(&self.resolve(file))?.frames,
                _ => return Err(SceneError::new(&self.path, format!("camera_paths[{i}]"), "give exactly one of `frames` and `file`")),
            };
            out.push((p.name.clone(), frames));
        }
        Ok(out)
    }
}

/// Parses JSON into `T`, turning serde's error into a [`SceneError`] that names the JSON path.
pub fn parse_json<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T, SceneError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let at = e.path().to_string();
        let msg = e.into_inner().to_string();
        // Errors inside tagged and untagged values carry their own inner path (`tagged`).
        let (at, msg) = tagged::join(if at == "." { String::new() } else { at }, msg);
        // serde's message ends with "at line L column C": keep it, it helps find the spot.
        SceneError::new(path, at, msg)
    })
}

/// Reads a camera path file (`schemas/camera-path.schema.json`).
pub fn load_camera_path(path: &Path) -> Result<CameraPathFile, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|e| SceneError::new(path, "", format!("cannot read the camera path file: {e}")))?;
    let f: CameraPathFile = parse_json(path, &text)?;
    for (i, c) in f.frames.iter().enumerate() {
        validate::validate_camera(path, &format!("frames[{i}]"), c)?;
    }
    if f.frames.is_empty() {
        return Err(SceneError::new(path, "frames", "a camera path needs at least one frame"));
    }
    Ok(f)
}

/// The JSON Schema of the scene format, as checked in at `schemas/scene.schema.json`.
pub fn scene_schema() -> String {
    let s = schemars::schema_for!(Scene);
    let mut t = serde_json::to_string_pretty(&s).expect("schema serialises");
    t.push('\n');
    t
}

/// The JSON Schema of a camera path file, as checked in at `schemas/camera-path.schema.json`.
pub fn camera_path_schema() -> String {
    let s = schemars::schema_for!(CameraPathFile);
    let mut t = serde_json::to_string_pretty(&s).expect("schema serialises");
    t.push('\n');
    t
}
