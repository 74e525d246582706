//! What the ELEMENTS artifact is made from, so that every stage can tell whether the elements it
//! is given still belong to the scene it is given (a user who edits the scene and reruns a later
//! stage by hand, without zonal-voxelize, is refused instead of silently using old materials).

use anyhow::Context;
use std::path::PathBuf;
use zonal_format::elements::FileStamp;
use zonal_format::{Hasher, InputHash};
use zonal_scene::{LoadedScene, Medium, ObjSurface, Surface, VdbMedium};

/// The files a scene refers to that the elements depend on, with the JSON path naming each.
pub fn referenced_files(scene: &LoadedScene) -> Vec<(String, PathBuf)> {
    let mut out = vec![];
    for (i, s) in scene.scene.surfaces.iter().enumerate() {
        if let Surface::Obj(ObjSurface { file, .. }) = s {
            out.push((format!("surfaces[{i}].file"), scene.resolve(file)));
        }
    }
    for (i, m) in scene.scene.media.iter().enumerate() {
        if let Medium::Vdb(VdbMedium { file, .. }) = m {
            out.push((format!("media[{i}].file"), scene.resolve(file)));
        }
    }
    out
}

/// What the elements of a scene are made from: their input hash and the stamps of the files read.
#[derive(Clone, Debug)]
pub struct ElementsInputs {
    /// The input hash the ELEMENTS artifact carries.
    pub hash: InputHash,
    /// Every referenced file as read now.
    pub files: Vec<FileStamp>,
}

/// The input hash of the elements of `scene`: the JSON of its bands, materials, surfaces and
/// media, the patch, zone and vacuum settings, and the hash of every referenced OBJ and VDB file.
/// A file whose path, length and modification time match one of `known` (the stamps an existing
/// ELEMENTS file recorded) is not read again: its recorded hash is used.
pub fn elements_inputs(scene: &LoadedScene, known: &[FileStamp]) -> anyhow::Result<ElementsInputs> {
    let s = &scene.scene;
    let d = &s.discretisation;
    let mut h = Hasher::new("zonal-voxelize elements v2");
    h.json(&s.bands).json(&s.materials).json(&s.surfaces).json(&s.media);
    match d.zone_size {
        // A scalar hashes exactly as before per-axis sizes existed.
        zonal_scene::ZoneSize::Cube(z) => h.f64s(&[d.patch_size, z, d.vacuum_kt]),
        zonal_scene::ZoneSize::Axes([x, y, z]) => h.str("zone_size per axis").f64s(&[d.patch_size, x, y, z, d.vacuum_kt]),
    };
    h.str("patch_refinement").json(&d.patch_refinement);
    let mut files = vec![];
    for (at, path) in referenced_files(scene) {
        let cannot = || format!("{}: at {at}: cannot read {}", scene.path.display(), path.display());
        let meta = std::fs::metadata(&path).with_context(cannot)?;
        let len = meta.len();
        let mtime_ns = meta.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos() as u64);
        let shown = path.display().to_string();
        let hash = match known.iter().find(|k| k.at == at && k.path == shown && k.len == len && k.mtime_ns == mtime_ns && mtime_ns != 0) {
            Some(k) => k.hash.clone(),
            None => Hasher::new("zonal input file v1").file(&path).with_context(cannot)?.finish().hex(),
        };
        h.str(&at).str(&hash);
        files.push(FileStamp { at, path: shown, len, mtime_ns, hash });
    }
    Ok(ElementsInputs { hash: h.finish(), files })
}

/// The input hash of the elements of `scene`, reading every referenced file.
pub fn elements_input_hash(scene: &LoadedScene) -> anyhow::Result<InputHash> {
    Ok(elements_inputs(scene, &[])?.hash)
}

/// Refuses elements that were not made from `scene` as it is now (the message names the stage
/// to rerun: zonal-voxelize). Referenced files are re-hashed only where their length or time
/// differs from what the elements recorded.
pub fn check_elements(scene: &LoadedScene, elements: &zonal_format::elements::ElementsFile) -> anyhow::Result<()> {
    let want = elements_inputs(scene, &elements.info.files)?.hash;
    elements.artifact.check_hash(&want).with_context(|| format!("the elements do not belong to {} as it is now", scene.path.display()))?;
    Ok(())
}
