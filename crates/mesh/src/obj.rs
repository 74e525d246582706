//! Wavefront OBJ meshes, read with tobj, placed into the scene.
//!
//! | what | rule |
//! |---|---|
//! | faces | every face of every object; a four-cornered face that is a parallelogram (`|a + c - b - d| <= 1e-6` of its longest edge, as zonal_export.py tests it) stays a quad, meshed as one grid of quad patches; every other face is fan-triangulated |
//! | vertices | tobj `single_index`: a position with two normals or texture coordinates is two vertices |
//! | materials | the scene's material for the whole mesh; `mtllib` files are not read |
//! | placement | `world = origin + x x_axis + y y_axis + z z_axis`; a mirroring placement (negative determinant) reverses the winding so the front stays the mirrored front |
//! | degenerate | area <= 1e-12 * longest edge^2: dropped and counted |

use crate::MeshError;
use std::path::Path;
use zonal_core::DVec3;
use zonal_scene::Placement;

/// One kept triangle: world corners, counter-clockwise seen from the front, and mesh vertex ids
/// (unique across the objects of the file).
pub(crate) struct Triangle {
    pub p: [DVec3; 3],
    pub ids: [u32; 3],
}

/// One kept parallelogram face: world corners, counter-clockwise seen from the front
/// (`p[0] + p[2] = p[1] + p[3]` to rounding), and mesh vertex ids.
pub(crate) struct Quad {
    pub p: [DVec3; 4],
    pub ids: [u32; 4],
}

/// The kept faces of a mesh and how many were dropped as degenerate.
pub(crate) struct Mesh {
    pub triangles: Vec<Triangle>,
    pub quads: Vec<Quad>,
    pub dropped: u64,
}

pub(crate) fn load(path: &Path, placement: &Placement) -> Result<Mesh, MeshError> {
    let err = |message: String| MeshError::Obj { file: path.to_path_buf(), message };
    let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read the OBJ file: {e}")))?;
    // `..Default::default()`: features other crates enable on tobj may add fields.
    #[allow(clippy::needless_update)]
    let opts = tobj::LoadOptions { single_index: true, triangulate: false, ignore_points: true, ignore_lines: true, ..Default::default() };
    // Materials come from the scene; never open the mtllib the file names.
    let (models, _) = tobj::load_obj_buf(&mut std::io::Cursor::new(bytes), &opts, |_| Err(tobj::LoadError::OpenFileFailed))
        .map_err(|e| err(format!("not a readable Wavefront OBJ file: {e}")))?;
    let mirror = placement.determinant() < 0.0;
    let mut triangles = Vec::new();
    let mut quads = Vec::new();
    let mut dropped = 0;
    let mut base = 0u64;
    for m in &models {
        let pos = &m.mesh.positions;
        let nv = pos.len() / 3;
        // tobj's float is f32 or f64 depending on the features the workspace enables.
        #[allow(clippy::unnecessary_cast)]
        let world: Vec<DVec3> = (0..nv).map(|i| DVec3::from(placement.apply([pos[3 * i] as f64, pos[3 * i + 1] as f64, pos[3 * i + 2] as f64]))).collect();
        if let Some(i) = world.iter().position(|p| !p.is_finite()) {
            return Err(err(format!("object {:?}: vertex {} is not finite: fix the file", m.name, i + 1)));
        }
        let id = |i: u32| -> Result<u32, MeshError> {
            u32::try_from(base + i as u64).ok().filter(|&v| v != u32::MAX).ok_or_else(|| err("more than 2^32 - 2 vertices".into()))
        };
        // Faces: tobj leaves `face_arities` empty when every face is a triangle.
        let arities: Vec<u32> = if m.mesh.face_arities.is_empty() { vec![3; m.mesh.indices.len() / 3] } else { m.mesh.face_arities.clone() };
        let mut start = 0usize;
        for &n in &arities {
            let n = n as usize;
            let mut f: Vec<u32> = m.mesh.indices[start..start + n].to_vec();
            start += n;
            if f.len() < 3 {
                dropped += 1;
                continue;
            }
            if mirror {
                f[1..].reverse();
            }
            if f.len() == 4 {
                let p = [world[f[0] as usize], world[f[1] as usize], world[f[2] as usize], world[f[3] as usize]];
                let longest = (0..4).map(|k| (p[(k + 1) % 4] - p[k]).length()).fold(0.0, f64::max);
                let area = (p[1] - p[0]).cross(p[3] - p[0]).length();
                if (p[0] + p[2] - p[1] - p[3]).length() <= 1e-6 * longest && area > 1e-12 * longest * longest {
                    quads.push(Quad { p, ids: [id(f[0])?, id(f[1])?, id(f[2])?, id(f[3])?] });
                    continue;
                }
            }
            // Fan from the first corner.
            for k in 1..f.len() - 1 {
                let (ia, ib, ic) = (f[0], f[k], f[k + 1]);
                let p = [world[ia as usize], world[ib as usize], world[ic as usize]];
                let longest = (p[1] - p[0]).length_squared().max((p[2] - p[1]).length_squared()).max((p[0] - p[2]).length_squared());
                let area2 = (p[1] - p[0]).cross(p[2] - p[0]).length();
                // Written so that a NaN area also counts as degenerate.
                if area2.partial_cmp(&(1e-12 * longest)) != Some(std::cmp::Ordering::Greater) {
                    dropped += 1;
                    continue;
                }
                triangles.push(Triangle { p, ids: [id(ia)?, id(ib)?, id(ic)?] });
            }
        }
        base += nv as u64;
    }
    if triangles.is_empty() && quads.is_empty() {
        return Err(err(format!("no usable faces ({dropped} degenerate dropped): the file has no faces with area")));
    }
    Ok(Mesh { triangles, quads, dropped })
}
