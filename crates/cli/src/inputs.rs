//! What the ELEMENTS artifact is made from, so that every stage can tell whether the elements it
//! is given still belong to the scene it is given (a user who edits the scene and reruns a later
//! stage by hand, without zonal-voxelize, is refused instead of silently using old materials).

use anyhow::Context;
use std::path::PathBuf;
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

/// The input hash of the elements of `scene`: the JSON of its bands, materials, surfaces and
/// media, the patch, zone and vacuum settings, and the bytes of every referenced OBJ and VDB file.
pub fn elements_input_hash(scene: &LoadedScene) -> anyhow::Result<InputHash> {
    let s = &scene.scene;
    let d = &s.discretisation;
    let mut h = Hasher::new("zonal-voxelize elements v1");
    h.json(&s.bands).json(&s.materials).json(&s.surfaces).json(&s.media);
    h.f64s(&[d.patch_size, d.zone_size, d.vacuum_kt]);
    for (at, path) in referenced_files(scene) {
        h.str(&at);
        h.file(&path).with_context(|| format!("{}: at {at}: cannot read {}", scene.path.display(), path.display()))?;
    }
    Ok(h.finish())
}

/// Refuses elements that were not made from `scene` as it is now (the message names the stage
/// to rerun: zonal-voxelize).
pub fn check_elements(scene: &LoadedScene, elements: &zonal_format::elements::ElementsFile) -> anyhow::Result<()> {
    let want = elements_input_hash(scene)?;
    elements.artifact.check_hash(&want).with_context(|| format!("the elements do not belong to {} as it is now", scene.path.display()))?;
    Ok(())
}
