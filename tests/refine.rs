//! Light-driven patch refinement (`crates/renderer/src/refine.rs`): a light panel emitting on both
//! sides (as a Blender emission plane does) 2 cm under the ceiling of an open 2 m box. The ceiling
//! above the panel is lit far brighter than beside it; without refinement the 10 cm patches that
//! straddle the panel's edge show that light to the room, and every wall reads several per cent
//! bright against the path tracer (`zonal-reference --radiosity`, which does not use patches'
//! radiosities). Refinement must bring each surface's reflected power to the reference.

use crate::util::{read_json, run_ok, tempdir};
use std::path::Path;

fn scene(tolerance: f64) -> serde_json::Value {
    let quad = |name: &str, o: [f64; 3], u: [f64; 3], v: [f64; 3], m: &str, sides: &str| serde_json::json!({"type": "quad", "name": name, "origin": o, "edge_u": u, "edge_v": v, "material": m, "sides": sides});
    serde_json::json!({
        "bands": [{"name": "Y"}],
        "materials": {"white": {"reflectance": 0.7}, "panel": {"reflectance": 0.0, "emission": 785.398163397}},
        "surfaces": [
            quad("floor", [-1.0, 0.0, 1.0], [2.0, 0.0, 0.0], [0.0, 0.0, -2.0], "white", "one"),
            quad("ceiling", [-1.0, 2.0, -1.0], [2.0, 0.0, 0.0], [0.0, 0.0, 2.0], "white", "one"),
            quad("back", [-1.0, 0.0, -1.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0], "white", "one"),
            quad("left", [-1.0, 0.0, 1.0], [0.0, 0.0, -2.0], [0.0, 2.0, 0.0], "white", "one"),
            quad("right", [1.0, 0.0, -1.0], [0.0, 0.0, 2.0], [0.0, 2.0, 0.0], "white", "one"),
            quad("panel", [-0.25, 1.98, -0.25], [0.5, 0.0, 0.0], [0.0, 0.0, 0.5], "panel", "two")
        ],
        "discretisation": {
            "patch_size": 0.1,
            "patch_refinement": {"tolerance": tolerance},
            "formfactors": {"exchange": "dense", "rays_per_element": 512}
        }
    })
}

/// Per surface: (name, zonal's reflected power, the reference's, the reference's standard error).
fn powers(dir: &Path, tolerance: f64) -> (Vec<(String, f64, f64, f64)>, serde_json::Value) {
    std::fs::write(dir.join("scene.json"), scene(tolerance).to_string()).unwrap();
    run_ok(dir, "zonal-voxelize", &["--scene", "scene.json", "-o", "e.zel", "--quiet"]);
    run_ok(dir, "zonal-formfactors", &["--scene", "scene.json", "--elements", "e.zel", "-o", "f.zff", "--quiet"]);
    run_ok(dir, "zonal-solve", &["--scene", "scene.json", "--elements", "e.zel", "--factors", "f.zff", "--band", "Y", "-o", "s.zsol", "--quiet"]);
    run_ok(dir, "zonal-reference", &["--scene", "scene.json", "--elements", "e.zel", "--images", "ref", "--no-images", "--radiosity", "rad.json", "--radiosity-elements", "patches", "--radiosity-samples", "512", "--quiet"]);
    let e = zonal_format::elements::read(&dir.join("e.zel"), None).unwrap().elements;
    let s = zonal_format::solution::read(&dir.join("s.zsol"), None).unwrap();
    let rad = read_json(&dir.join("rad.json"));
    let names = ["floor", "ceiling", "back", "left", "right"];
    let mut out: Vec<(String, f64, f64, f64)> = names.iter().map(|n| (n.to_string(), 0.0, 0.0, 0.0)).collect();
    for el in rad["elements"].as_array().unwrap() {
        let i = el["index"].as_u64().unwrap() as usize;
        let sidx = e.patch_surface[i] as usize;
        if sidx >= names.len() {
            continue;
        }
        let a = e.patch_area[i];
        out[sidx].1 += a * s.radiosity[i];
        out[sidx].2 += a * el["radiosity"][0].as_f64().unwrap();
        out[sidx].3 += (a * el["stderr"][0].as_f64().unwrap()).powi(2);
    }
    for o in &mut out {
        o.3 = o.3.sqrt();
    }
    (out, read_json(&dir.join("e.zel.report.json")))
}

#[test]
fn a_panel_under_the_ceiling_lights_the_room_as_the_path_tracer_does() {
    let d = tempdir("refine-cavity");
    let (refined, report) = powers(d.path(), 1e-4);
    let r = &report["patch_refinement"];
    eprintln!("refinement: {r}");
    assert_eq!(r["stopped_by"], "tolerance", "{r}");
    // The ceiling's patches around the panel's outline are split; the floor, far from the light, is not.
    let ceiling = report["surfaces"][1]["patches"].as_u64().unwrap();
    assert!(ceiling > 400 && report["surfaces"][0]["patches"] == 400, "{report}");
    // Measured: floor +0.4 %, walls +0.3-0.4 %, ceiling +0.1 % (300 patches added); the
    // reference's standard error is 0.3 %. Without refinement (below): floor +7.1 %.
    for (name, z, want, se) in &refined {
        let rel = z / want - 1.0;
        eprintln!("refined {name}: zonal {z:.4} W, reference {want:.4} +- {se:.4} W ({:+.2} %)", 100.0 * rel);
        assert!(rel.abs() < 0.01 + 3.0 * se / want, "{name}: {:+.2} % off the path tracer", 100.0 * rel);
    }
    let d0 = tempdir("refine-cavity-off");
    let (whole, report0) = powers(d0.path(), 0.0);
    assert_eq!(report0["patch_refinement"]["stopped_by"], "off");
    let (_, z, want, _) = &whole[0];
    eprintln!("unrefined floor: {:+.2} %", 100.0 * (z / want - 1.0));
    assert!(z / want - 1.0 > 0.03, "without refinement the floor should read bright (the case this test guards): {:+.2} %", 100.0 * (z / want - 1.0));
}
