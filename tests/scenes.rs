//! The scene format: the reference scenes parse and validate, the checked-in schemas match the
//! types, and bad scenes get errors that name the file and the JSON path of the field.

use crate::util::{root, run, run_ok};
use std::path::Path;
use zonal_scene::LoadedScene;

const SCENES: [&str; 4] = ["cornell-clear", "cornell-fog", "cornell-thick-block", "blender-fire"];

#[test]
fn reference_scenes_parse_and_validate() {
    for name in SCENES {
        let p = root().join(format!("scenes/{name}.json"));
        let s = LoadedScene::load(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.band_names(), ["R", "G", "B"], "{name}");
        let views = s.views().unwrap();
        assert_eq!(views[0].0, "main");
        if name.starts_with("cornell") {
            let dolly = views.iter().find(|(n, _)| n == "dolly-60").expect("dolly-60 path");
            assert_eq!(dolly.1.len(), 60);
            // docs/scenes.md: eye (0.5, 0.5, 2.2 - 0.01 f).
            for (f, c) in dolly.1.iter().enumerate() {
                assert!((c.eye[2] - (2.2 - 0.01 * f as f64)).abs() < 1e-12);
                assert_eq!((c.width, c.height, c.vfov_deg), (256, 256, 40.0));
            }
        }
    }
    let fire = LoadedScene::load(&root().join("scenes/blender-fire.json")).unwrap();
    let zonal_scene::Medium::Vdb(zonal_scene::VdbMedium { file, placement, .. }) = &fire.scene.media[0] else { panic!("vdb medium") };
    assert!(fire.resolve(file).exists(), "the VDB file is in the repository");
    // docs/scenes.md: the cache centres voxel i at local i h (h = 0.05), so the domain is local
    // [-h/2, 2 - h/2]^3; its corners land at world (-1, 0, 1) and (1, 2, -1).
    for (local, world) in [(-0.025, [-1.0, 0.0, 1.0]), (1.975, [1.0, 2.0, -1.0])] {
        let w = placement.apply([local; 3]);
        assert!((0..3).all(|i| (w[i] - world[i]).abs() < 1e-12), "{w:?} vs {world:?}");
    }
}

#[test]
fn checked_in_schemas_match_the_types() {
    for (file, now) in [("schemas/scene.schema.json", zonal_scene::scene_schema()), ("schemas/camera-path.schema.json", zonal_scene::camera_path_schema())] {
        let p = root().join(file);
        if std::env::var_os("UPDATE_EXPECT").is_some() {
            std::fs::write(&p, &now).unwrap();
        }
        let checked_in = std::fs::read_to_string(&p).unwrap_or_default();
        assert!(checked_in == now, "{file} drifted from the Rust types: run `UPDATE_EXPECT=1 make test` (or `zonal-inspect --scene-schema > {file}`) and commit it");
    }
}

/// Applies `edit` to cornell-fog's JSON and returns the validation error text.
fn bad(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v = crate::fixtures::shipped("cornell-fog");
    edit(&mut v);
    let text = serde_json::to_string(&v).unwrap();
    match LoadedScene::from_str(Path::new("bad/scene.json"), &text) {
        Ok(_) => panic!("accepted a bad scene"),
        Err(e) => e.to_string(),
    }
}

/// Applies `edit` to blender-fire's JSON (a VDB medium) and returns the validation error text.
fn bad_fire(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v = crate::fixtures::shipped("blender-fire");
    edit(&mut v);
    bad_text(&serde_json::to_string(&v).unwrap())
}

fn bad_text(text: &str) -> String {
    match LoadedScene::from_str(Path::new("bad/scene.json"), text) {
        Ok(_) => panic!("accepted a bad scene"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_scenes_name_the_file_and_the_field() {
    use serde_json::json;
    let cases: Vec<(&str, String, &str)> = vec![
        ("unknown top-level field", bad(|v| v["lights"] = json!([])), "unknown field `lights`"),
        ("unknown field in a surface", bad(|v| v["surfaces"][2]["colour"] = json!(1)), "at surfaces[2].colour: unknown field `colour`"),
        ("negative extinction", bad(|v| v["media"][0]["kt"] = json!(-1.5)), "at media[0].kt: extinction Kt must be at least 0, got -1.5"),
        ("reflectance above 1", bad(|v| v["materials"]["white"]["reflectance"] = json!([0.7, 1.2, 0.7])), "at materials.white.reflectance[1]: reflectance must be in [0, 1], got 1.2"),
        ("albedo above 1", bad(|v| v["media"][0]["albedo"] = json!(1.01)), "at media[0].albedo: albedo must be in [0, 1]"),
        ("negative emission", bad(|v| v["materials"]["light"]["emission"] = json!(-3)), "at materials.light.emission: emission must be at least 0"),
        ("zero-size box", bad(|v| v["media"][0]["max"] = json!([1, 0, 1])), "at media[0].max[1]: box has zero or negative size along y"),
        ("unknown material", bad(|v| v["surfaces"][0]["material"] = json!("chalk")), "at surfaces[0].material: unknown material \"chalk\""),
        ("wrong band count", bad(|v| v["materials"]["red"]["reflectance"] = json!([0.5, 0.5])), "at materials.red.reflectance: has 2 values but the scene has 3 bands"),
        ("both coefficient pairs", bad(|v| v["media"][0]["ka"] = json!(0.3)), "at media[0]: give either `kt` and `albedo`, or `ka` and `ks`"),
        ("zero-area quad", bad(|v| v["surfaces"][0]["edge_v"] = json!([0, 0, 2])), "at surfaces[0].edge_v: edges are zero or parallel"),
        ("negative patch size", bad(|v| v["discretisation"]["patch_size"] = json!(-0.1)), "at discretisation.patch_size: must be positive"),
        ("a surface's zero patch size", bad(|v| v["surfaces"][1]["patch_size"] = json!(0.0)), "at surfaces[1].patch_size: must be positive, got 0 (leave it out for discretisation.patch_size)"),
        ("unknown surface type", bad(|v| v["surfaces"][1]["type"] = json!("sphere")), "at surfaces[1].type: unknown variant `sphere`"),
        ("string for a number", bad(|v| v["discretisation"]["zone_size"] = json!("0.1")), "at discretisation.zone_size: invalid type: string"),
        ("negative refinement tolerance", bad(|v| v["discretisation"]["patch_refinement"] = json!({"tolerance": -1e-4})), "at discretisation.patch_refinement.tolerance: must be at least 0 (0 turns refinement off), got -0.0001"),
        ("too many refinement levels", bad(|v| v["discretisation"]["patch_refinement"] = json!({"levels": 11})), "at discretisation.patch_refinement.levels: must be at most 10"),
        ("unknown refinement field", bad(|v| v["discretisation"]["patch_refinement"] = json!({"tolerence": 1e-4})), "at discretisation.patch_refinement.tolerence: unknown field `tolerence`"),
        ("field of view out of range", bad(|v| v["cameras"][0]["vfov_deg"] = json!(190)), "at cameras[0].vfov_deg: field of view must be in (0, 180)"),
        ("camera path with frames and file", bad(|v| v["camera_paths"][0]["frames"] = json!([])), "at camera_paths[0]: give exactly one of `frames` and `file`"),
        ("duplicate band", bad(|v| v["bands"][2]["name"] = json!("R")), "at bands[2].name: band name \"R\" is used twice"),
        ("missing required field", bad(|v| { v["surfaces"][0].as_object_mut().unwrap().remove("origin"); }), "at surfaces[0]: missing field `origin`"),
        ("unknown field inside a medium's placement", bad_fire(|v| v["media"][0]["placement"]["x_axiz"] = json!([1, 0, 0])), "at media[0].placement.x_axiz: unknown field `x_axiz`"),
        ("missing grid in a VDB Kt mapping", bad_fire(|v| { v["media"][0]["kt"].as_object_mut().unwrap().remove("grid"); }), "at media[0].kt: missing field `grid`"),
        ("typo in a VDB emission mapping", bad_fire(|v| v["media"][0]["emission"] = json!({"grid": "flame", "scal": 60})), "at media[0].emission.scal: unknown field `scal`"),
        ("neither number nor list", bad(|v| v["materials"]["white"]["reflectance"] = json!("red")), "at materials.white.reflectance: expected a number (every band) or an array of numbers (one per band), got \"red\""),
        ("string inside a per-band list", bad(|v| v["media"][0]["kt"] = json!([1.5, "x", 1.5])), "at media[0].kt[1]: expected a number, got \"x\""),
        ("bad box face", bad(|v| v["surfaces"][0] = json!({"type": "box", "min": [0, 0, 0], "max": [1, 1, 1], "material": "white", "omit": ["+w"]})), "at surfaces[0].omit[0]: unknown variant `+w`"),
        ("missing type", bad(|v| { v["surfaces"][3].as_object_mut().unwrap().remove("type"); }), "at surfaces[3]: missing field `type`"),
        ("NaN literal", bad_text(r#"{"bands":[{"name":"R"}],"materials":{"m":{"reflectance":NaN}},"surfaces":[]}"#), "bad/scene.json: at materials.m.reflectance"),
    ];
    assert!(cases.len() >= 10);
    for (what, got, want) in cases {
        assert!(got.starts_with("bad/scene.json: "), "{what}: the error must name the file: {got}");
        assert!(got.contains(want), "{what}:\n  got  {got}\n  want {want}");
    }
}

#[test]
fn inspect_validates_scenes_and_refuses_bad_ones() {
    let dir = crate::util::tempdir("inspect");
    let o = run_ok(dir.path(), "zonal-inspect", &[root().join("scenes/cornell-fog.json").to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("valid scene: 3 bands"));
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"bands":[{"name":"R"}],"materials":{},"surfaces":[],"extra":1}"#).unwrap();
    let o = run(dir.path(), "zonal-inspect", &[bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.starts_with("zonal-inspect: error: ") && err.contains("unknown field `extra`"), "{err}");
}
