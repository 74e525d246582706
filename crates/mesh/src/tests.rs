use super::*;
use std::path::Path;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
}

fn corners(b: &PatchBuilder, i: usize) -> Vec<DVec3> {
    b.patch_vertices[i].iter().filter(|&&v| v != NO_VERTEX).map(|&v| DVec3::from(b.vertices[v as usize])).collect()
}

/// The normal implied by the vertex order (Newell's method): counter-clockwise seen from the
/// front means it agrees with the stored front normal.
fn winding_normal(c: &[DVec3]) -> DVec3 {
    let mut n = DVec3::ZERO;
    for k in 0..c.len() {
        n += c[k].cross(c[(k + 1) % c.len()]);
    }
    n.normalize()
}

fn edges(c: &[DVec3]) -> Vec<f64> {
    (0..c.len()).map(|k| (c[(k + 1) % c.len()] - c[k]).length()).collect()
}

#[test]
fn quad_divisions_bound_edge_and_aspect() {
    // The shape bound this crate promises: every quad patch edge <= patch_size and edge ratio <= 2.
    const MAX_ASPECT: f64 = 2.0;
    let sizes = [1e-3, 0.0099, 0.01, 0.05, 0.099, 0.1, 0.1001, 0.15, 0.2, 0.25, 0.3, 0.37, 0.5, 1.0, 1.49, 3.0, 7.3, 1000.0];
    for &p in &[0.01, 0.1, 0.25, 1.0] {
        for &a in &sizes {
            for &b in &sizes {
                let (na, nb) = quad_divisions(a, b, p);
                let (ha, hb) = (a / na as f64, b / nb as f64);
                assert!(ha <= p * (1.0 + 1e-9) && hb <= p * (1.0 + 1e-9), "a {a} b {b} p {p}: {ha} {hb}");
                let aspect = ha.max(hb) / ha.min(hb);
                // Even a strip thinner than patch_size: its long direction is cut as finely.
                assert!(aspect <= MAX_ASPECT + 1e-12, "a {a} b {b} p {p}: aspect {aspect} ({na} x {nb})");
            }
        }
    }
    // Whole multiples of the patch size get no sliver row.
    assert_eq!(quad_divisions(1.0, 1.0, 0.1), (10, 10));
    assert_eq!(quad_divisions(0.2, 0.2, 0.25), (1, 1));
}

#[test]
fn parallelogram_areas_sum_exactly_and_winding_is_ccw() {
    for (o, u, v, p) in [
        (DVec3::ZERO, DVec3::new(0.0, 0.0, 1.0), DVec3::new(1.0, 0.0, 0.0), 0.1),
        (DVec3::new(-2.0, 0.0, -2.0), DVec3::new(4.0, 0.0, 0.0), DVec3::new(0.0, 3.0, 0.0), 0.25),
        (DVec3::new(0.3, 0.1, 0.2), DVec3::new(0.7, 0.2, 0.0), DVec3::new(0.1, 0.0, 0.33), 0.07),
        (DVec3::ZERO, DVec3::new(1e-3, 0.0, 0.0), DVec3::new(0.0, 0.0, 2.5e-3), 1e-4),
    ] {
        for back in [false, true] {
            let mut b = PatchBuilder::default();
            let area = b.parallelogram(o, u, v, p, 0, back);
            assert!(rel(area, u.cross(v).length()) < 1e-15);
            let sum: f64 = b.patch_area.iter().sum();
            assert!(rel(sum, area) < 1e-12, "{sum} vs {area}");
            let front = if back { -u.cross(v).normalize() } else { u.cross(v).normalize() };
            for i in 0..b.patch_count() {
                let c = corners(&b, i);
                assert_eq!(c.len(), 4);
                let n = DVec3::from(b.patch_normal[i]);
                assert!((n - front).length() < 1e-12);
                assert!((winding_normal(&c) - n).length() < 1e-9, "patch {i} is not counter-clockwise from the front");
                assert!(edges(&c).iter().all(|&e| e <= p * (1.0 + 1e-9)));
                // The stored area is the patch's own area.
                assert!(rel((c[1] - c[0]).cross(c[3] - c[0]).length(), b.patch_area[i]) < 1e-9);
                let centroid = c.iter().copied().sum::<DVec3>() / 4.0;
                assert!((centroid - DVec3::from(b.patch_centroid[i])).length() < 1e-15);
            }
        }
    }
}

#[test]
fn parallelogram_shares_vertices() {
    let mut b = PatchBuilder::default();
    b.parallelogram(DVec3::ZERO, DVec3::X, DVec3::Y, 0.25, 0, false);
    assert_eq!(b.patch_count(), 16);
    assert_eq!(b.vertices.len(), 25);
    let adj = vertex_patches(&b.patch_vertices, b.vertices.len());
    let count: Vec<usize> = (0..25).map(|v| adj.of(v).len()).collect();
    // Corners touch 1 patch, edge vertices 2, interior vertices 4.
    assert_eq!(count.iter().filter(|&&c| c == 1).count(), 4);
    assert_eq!(count.iter().filter(|&&c| c == 2).count(), 12);
    assert_eq!(count.iter().filter(|&&c| c == 4).count(), 9);
    for v in 0..25u32 {
        for &p in adj.of(v) {
            assert!(b.patch_vertices[p as usize].contains(&v));
        }
    }
}

#[test]
fn box_faces_point_the_way_asked() {
    let (min, max) = ([-2.0, 0.0, -2.0], [2.0, 3.0, 2.0]);
    let centre = DVec3::new(0.0, 1.5, 0.0);
    for facing in [Facing::Outward, Facing::Inward] {
        let faces = box_faces(min, max, facing, &[BoxFace::PosZ]);
        assert_eq!(faces.len(), 5);
        let mut area = 0.0;
        for (f, o, u, v) in faces {
            assert_ne!(f, BoxFace::PosZ);
            let n = u.cross(v).normalize();
            let out = (o + 0.5 * (u + v) - centre).dot(n) > 0.0;
            assert_eq!(out, facing == Facing::Outward, "{f:?} {facing:?}");
            area += u.cross(v).length();
        }
        assert!(rel(area, 2.0 * 4.0 * 3.0 * 2.0 + 4.0 * 4.0 * 2.0 - 4.0 * 3.0) < 1e-15);
    }
}

fn scene(text: &str, dir: &Path) -> LoadedScene {
    LoadedScene::from_str(&dir.join("scene.json"), text).unwrap()
}

fn scene_text(surfaces: &str, patch: f64) -> String {
    format!(
        r#"{{"bands": [{{"name": "R"}}, {{"name": "G"}}],
            "materials": {{"w": {{"reflectance": [0.5, 0.25], "emission": [0, 2]}}, "k": {{"reflectance": 0}}}},
            "surfaces": [{surfaces}], "discretisation": {{"patch_size": {patch}}}}}"#
    )
}

#[test]
fn build_fills_materials_and_two_sided_surfaces_get_two_patches() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene(
        &scene_text(
            r#"{"type": "quad", "origin": [0,0,0], "edge_u": [1,0,0], "edge_v": [0,1,0], "material": "w", "sides": "two"},
               {"type": "box", "name": "room", "min": [0,0,0], "max": [1,1,1], "material": "k", "facing": "inward", "omit": ["+z"]}"#,
            0.25,
        ),
        dir.path(),
    );
    let mut e = Elements { bands: s.band_names(), ..Default::default() };
    let st = build(&s, &mut e, &Budget::unlimited()).unwrap();
    assert_eq!(st.surfaces[0].patches, 32);
    assert_eq!(st.surfaces[1].patches, 80);
    assert_eq!(st.surfaces[1].name, "room");
    assert!(rel(st.surface_area, 2.0 + 5.0) < 1e-15);
    assert!(rel(e.patch_area.iter().sum::<f64>(), 7.0) < 1e-12);
    assert_eq!(st.max_quad_aspect, 1.0);
    assert_eq!(st.dropped_triangles, 0);
    e.grid = None;
    e.check_shapes().unwrap();
    // The two sides: opposite normals, no shared vertices, front first.
    let (front, back): (Vec<usize>, Vec<usize>) = (0..32).partition(|&i| e.patch_normal[i][2] > 0.0);
    assert_eq!((front.len(), back.len()), (16, 16));
    assert!(front.iter().all(|&i| i < 16));
    let fv: std::collections::BTreeSet<u32> = front.iter().flat_map(|&i| e.patch_vertices[i]).collect();
    assert!(back.iter().flat_map(|&i| e.patch_vertices[i]).all(|v| !fv.contains(&v)));
    for i in 0..e.patch_count() {
        let m = if i < 32 { ([0.5, 0.25], [0.0, 2.0]) } else { ([0.0, 0.0], [0.0, 0.0]) };
        assert_eq!(&e.patch_reflectance[2 * i..2 * i + 2], &m.0);
        assert_eq!(&e.patch_emission[2 * i..2 * i + 2], &m.1);
        assert_eq!(e.patch_surface[i], u32::from(i >= 32));
        let c: Vec<DVec3> = e.patch_corners(i).collect();
        assert!((winding_normal(&c) - DVec3::from(e.patch_normal[i])).length() < 1e-9);
        // Room patches face the inside.
        if i >= 32 {
            assert!((DVec3::splat(0.5) - DVec3::from(e.patch_centroid[i])).dot(DVec3::from(e.patch_normal[i])) > 0.0);
        }
    }
}

#[test]
fn a_surface_patch_size_overrides_the_scene_one() {
    let dir = tempfile::tempdir().unwrap();
    // The scene's 0.25 m for the room; the floor quad at 0.1 m, an OBJ triangle at 0.5 m.
    std::fs::write(dir.path().join("t.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let s = scene(
        &scene_text(
            r#"{"type": "box", "min": [0,0,0], "max": [1,1,1], "material": "k", "facing": "inward", "omit": ["-y"]},
               {"type": "quad", "origin": [0,0,0], "edge_u": [0,0,1], "edge_v": [1,0,0], "material": "w", "patch_size": 0.1},
               {"type": "obj", "file": "t.obj", "material": "w", "patch_size": 0.5}"#,
            0.25,
        ),
        dir.path(),
    );
    let mut e = Elements { bands: s.band_names(), ..Default::default() };
    let st = build(&s, &mut e, &Budget::unlimited()).unwrap();
    assert_eq!(st.surfaces[0].patches, 5 * 16);
    assert_eq!(st.surfaces[1].patches, 100);
    assert_eq!(st.surfaces[2].patches, 9, "the longest edge sqrt(2) in 3 at 0.5 m (6, 36 triangles, at the scene's 0.25 m)");
    let floor: Vec<usize> = (0..e.patch_count()).filter(|&i| e.patch_surface[i] == 1).collect();
    assert!(floor.iter().all(|&i| edges(&corners_of(&e, i)).iter().all(|&l| l <= 0.1 * (1.0 + 1e-9))));
    assert!(rel(floor.iter().map(|&i| e.patch_area[i]).sum::<f64>(), 1.0) < 1e-12);
    // A refusal names the field whose size made the patches.
    let s = scene(&scene_text(r#"{"type": "quad", "origin": [0,0,0], "edge_u": [1,0,0], "edge_v": [0,1,0], "material": "w", "patch_size": 1e-6}"#, 0.25), dir.path());
    let err = build(&s, &mut Elements::default(), &Budget::unlimited()).unwrap_err().to_string();
    assert!(err.contains("surfaces[0].patch_size") && err.contains("more than the element numbering holds"), "{err}");
}

fn corners_of(e: &Elements, i: usize) -> Vec<DVec3> {
    e.patch_corners(i).collect()
}

const OBJ: &str = "# two triangles sharing an edge, a degenerate one, a parallelogram, a repeated-vertex one, a trapezoid
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
v 3 0 0
v 0 0 1
v 0.5 0 1
v 0.5 0.3 1
v 0 0.3 1
f 1 2 3
f 1 3 4
f 1 5 6
f 7 8 9 10
f 2 2 3
v 0 0 2
v 1 0 2
v 0.8 0.5 2
v 0.2 0.5 2
f 11 12 13 14
";

#[test]
fn obj_triangles_subdivide_into_similar_triangles_and_share_edges() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("m.obj"), OBJ).unwrap();
    let s = scene(&scene_text(r#"{"type": "obj", "file": "m.obj", "material": "w"}"#, 0.3), dir.path());
    let mut e = Elements { bands: s.band_names(), ..Default::default() };
    let st = build(&s, &mut e, &Budget::unlimited()).unwrap();
    assert_eq!(st.dropped_triangles, 2);
    let area = 0.5 + 0.5 + 0.5 * 0.3 + 0.4;
    assert!(rel(st.surface_area, area) < 1e-15);
    assert!(rel(e.patch_area.iter().sum::<f64>(), area) < 1e-12);
    // The two unit right triangles: longest edge sqrt 2 -> n = 5, 25 patches each. The 0.5 x 0.3
    // parallelogram stays a quad: 2 x 1 quad patches of 0.25 x 0.3. The trapezoid is fanned into
    // two triangles whose longest edge is the diagonal sqrt(0.89) -> n = 4, 16 patches each.
    assert_eq!(e.patch_count(), 25 + 25 + 2 + 16 + 16);
    let mut quads = 0;
    for i in 0..e.patch_count() {
        let c: Vec<DVec3> = e.patch_corners(i).collect();
        assert!((winding_normal(&c) - DVec3::from(e.patch_normal[i])).length() < 1e-9);
        let mut l = edges(&c);
        l.sort_by(f64::total_cmp);
        assert!(l[l.len() - 1] <= 0.3 * (1.0 + 1e-9));
        if c.len() == 4 {
            quads += 1;
            assert!((c[0] + c[2] - c[1] - c[3]).length() < 1e-12, "a parallelogram");
            assert!(rel((c[1] - c[0]).cross(c[3] - c[0]).length(), e.patch_area[i]) < 1e-12);
            assert!(rel(l[0], 0.25) < 1e-12 && rel(l[3], 0.3) < 1e-12, "{l:?}");
            continue;
        }
        assert!(rel(0.5 * (c[1] - c[0]).cross(c[2] - c[0]).length(), e.patch_area[i]) < 1e-9);
        // Similar to its parent triangle: a right isosceles (1 : 1 : sqrt 2) for the unit ones.
        if e.patch_centroid[i][2] < 0.5 {
            let parent = [1.0, 1.0, 2f64.sqrt()];
            assert!(((l[0] / l[2]) - parent[0] / parent[2]).abs() < 1e-9 && ((l[1] / l[2]) - parent[1] / parent[2]).abs() < 1e-9);
        }
    }
    assert_eq!(quads, 2);
    // No two vertices at the same place: the shared diagonals are shared.
    let mut pts: Vec<[u64; 3]> = e.vertices.iter().map(|p| p.map(|x| (x * 1e9).round() as i64 as u64)).collect();
    let n = pts.len();
    pts.sort();
    pts.dedup();
    assert_eq!(pts.len(), n, "duplicate vertices: an edge was not shared");
    // Every vertex is used.
    let adj = vertex_patches(&e.patch_vertices, e.vertices.len());
    assert!((0..e.vertices.len() as u32).all(|v| !adj.of(v).is_empty()));
}

#[test]
fn obj_placement_and_mirroring_keep_the_front() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("t.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    for (x, det) in [("[2,0,0]", 8.0), ("[-2,0,0]", -8.0)] {
        let text = scene_text(
            &format!(r#"{{"type": "obj", "file": "t.obj", "material": "w", "placement": {{"origin": [1,2,3], "x_axis": {x}, "y_axis": [0,2,0], "z_axis": [0,0,2]}}}}"#),
            10.0,
        );
        let s = scene(&text, dir.path());
        let mut e = Elements { bands: s.band_names(), ..Default::default() };
        build(&s, &mut e, &Budget::unlimited()).unwrap();
        assert_eq!(e.patch_count(), 1);
        assert!(rel(e.patch_area[0], 2.0) < 1e-15);
        // The local front is +z; the placement keeps z, so the world front is +z either way.
        assert_eq!(e.patch_normal[0], [0.0, 0.0, 1.0], "det {det}");
        let c: Vec<DVec3> = e.patch_corners(0).collect();
        assert!((winding_normal(&c) - DVec3::Z).length() < 1e-12);
        assert!(c.contains(&DVec3::new(1.0, 2.0, 3.0)));
    }
    // A parallelogram face under a mirroring placement: still one quad patch facing the front.
    std::fs::write(dir.path().join("q.obj"), "v 0 0 0\nv 1 0 0\nv 1.5 1 0\nv 0.5 1 0\nf 1 2 3 4\n").unwrap();
    for x in ["[1,0,0]", "[-1,0,0]"] {
        let text = scene_text(&format!(r#"{{"type": "obj", "file": "q.obj", "material": "w", "placement": {{"origin": [0,0,0], "x_axis": {x}, "y_axis": [0,1,0], "z_axis": [0,0,1]}}}}"#), 10.0);
        let s = scene(&text, dir.path());
        let mut e = Elements { bands: s.band_names(), ..Default::default() };
        build(&s, &mut e, &Budget::unlimited()).unwrap();
        assert_eq!(e.patch_count(), 1, "{x}");
        let c: Vec<DVec3> = e.patch_corners(0).collect();
        assert_eq!(c.len(), 4);
        assert_eq!(e.patch_normal[0], [0.0, 0.0, 1.0], "{x}");
        assert!((winding_normal(&c) - DVec3::Z).length() < 1e-12 && rel(e.patch_area[0], 1.0) < 1e-15);
    }
}

#[test]
fn obj_errors_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("bad.obj"), "v 0 0 0\nv 1 0 0\nf 1 2 9\n").unwrap();
    std::fs::write(dir.path().join("flat.obj"), "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n").unwrap();
    for (file, want) in [("missing.obj", "cannot read the OBJ file"), ("bad.obj", "not a readable Wavefront OBJ file"), ("flat.obj", "no usable faces (1 degenerate dropped)")] {
        let s = scene(&scene_text(&format!(r#"{{"type": "obj", "file": "{file}", "material": "w"}}"#), 0.1), dir.path());
        let err = build(&s, &mut Elements::default(), &Budget::unlimited()).unwrap_err().to_string();
        assert!(err.contains(file) && err.contains(want), "{err}");
    }
}

#[test]
fn too_many_patches_are_refused_before_they_are_made() {
    let dir = tempfile::tempdir().unwrap();
    // A 1 m square at 1 um patches is 10^12 patches: made, it would abort on the allocation.
    let quad = r#"{"type": "quad", "origin": [0,0,0], "edge_u": [1,0,0], "edge_v": [0,1,0], "material": "w"}"#;
    let s = scene(&scene_text(quad, 1e-6), dir.path());
    let err = build(&s, &mut Elements::default(), &Budget::unlimited()).unwrap_err().to_string();
    assert!(err.contains("discretisation.patch_size") && err.contains("more than the element numbering holds"), "{err}");
    // Within the numbering but over the budget: 10^6 patches of 1 cm against 10 MB.
    let s = scene(&scene_text(quad, 1e-3), dir.path());
    let budget = Budget { bytes: 10_000_000, source: "test".into() };
    let err = build(&s, &mut Elements::default(), &budget).unwrap_err().to_string();
    assert!(err.contains("discretisation.patch_size") && err.contains("1000000 patches") && err.contains("memory budget is 10.0 MB (test)"), "{err}");
    // The same scene fits a budget of its own predicted size.
    let mut e = Elements::default();
    let fits = Budget { bytes: 1_000_000 * bytes_per_patch(2), source: "test".into() };
    build(&s, &mut e, &fits).unwrap();
    assert_eq!(e.patch_count(), 1_000_000);
}

/// Two unit squares sharing an edge, as Blender writes a plane subdivided once: quad patches that
/// share the edge's vertices (3 x 5 grid points, no duplicates), the same as one 2 x 1 quad surface.
#[test]
fn obj_quads_share_their_edges() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("two.obj"), "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nv 1 1 0\nv 2 1 0\nf 1 2 5 4\nf 2 3 6 5\n").unwrap();
    let s = scene(&scene_text(r#"{"type": "obj", "file": "two.obj", "material": "w"}"#, 0.5), dir.path());
    let mut e = Elements { bands: s.band_names(), ..Default::default() };
    build(&s, &mut e, &Budget::unlimited()).unwrap();
    assert_eq!(e.patch_count(), 8);
    assert_eq!(e.vertices.len(), 15, "the shared edge's three points are made once");
    assert!(e.patch_vertices.iter().all(|v| v[3] != NO_VERTEX));
    assert!(rel(e.patch_area.iter().sum::<f64>(), 2.0) < 1e-15);
}
