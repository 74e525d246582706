//! The exact-solution suite through the real tools: zonal-voxelize makes the elements,
//! zonal-reference traces them, and the answers are closed forms. Tolerances are 4 standard
//! errors as the reference itself reports them, plus a stated bias bound of the set-up.

use crate::util::{read_json, run_ok, tempdir};
use serde_json::json;
use std::f64::consts::PI;

fn write(dir: &std::path::Path, name: &str, v: &serde_json::Value) -> String {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_string_pretty(v).unwrap()).unwrap();
    p.to_string_lossy().into_owned()
}

#[test]
fn reference_emitting_box_seen_head_on() {
    // A non-scattering box [0,1]^3, Kt = 1.5, E = 2, seen along -z by a one-pixel camera of
    // 0.5 degrees: L = (E/pi)(1 - exp(-Kt)). The off-axis rays of the pixel's footprint travel
    // at most 1/cos(0.36 deg) - 1 = 2e-5 further: bias below (E/pi) Kt exp(-Kt) 2e-5 = 1e-5.
    // A black quad far behind is the one surface a scene needs.
    let d = tempdir("study-box");
    let scene = json!({
        "bands": [{"name": "R"}, {"name": "G"}],
        "materials": {"black": {"reflectance": 0.0}},
        "surfaces": [{"type": "quad", "origin": [-5, -5, -10], "edge_u": [10, 0, 0], "edge_v": [0, 10, 0], "material": "black"}],
        "media": [{"type": "homogeneous", "min": [0, 0, 0], "max": [1, 1, 1], "kt": 1.5, "albedo": 0.0, "emission": 2.0}],
        "discretisation": {"patch_size": 10.0, "zone_size": 0.25},
        "cameras": [{"name": "main", "eye": [0.5, 0.5, 3.0], "look_at": [0.5, 0.5, 0.0], "vfov_deg": 0.5, "width": 1, "height": 1}]
    });
    let s = write(d.path(), "box.json", &scene);
    run_ok(d.path(), "zonal-voxelize", &["--scene", &s, "-o", "elements.zel", "--quiet"]);
    run_ok(d.path(), "zonal-reference", &["--scene", &s, "--elements", "elements.zel", "--images", "ref", "--spp", "20000", "--quiet"]);
    assert!(d.path().join("ref/main/0000.exr").exists() && d.path().join("ref/main/0000.stderr.exr").exists());
    let r = read_json(&d.path().join("ref/reference.report.json"));
    let want = 2.0 / PI * (1.0 - (-1.5f64).exp());
    for b in 0..2 {
        let l = r["mean_radiance"][b].as_f64().unwrap();
        let se = r["mean_standard_error"][b].as_f64().unwrap();
        assert!(se > 0.0 && se < 0.01 * want, "{se}");
        assert!((l - want).abs() < 4.0 * se + 1e-5, "band {b}: L = {l} +- {se}, want {want}");
    }
    assert_eq!(r["samples_per_pixel"], json!(20000));
}

#[test]
fn reference_isothermal_enclosure_radiosities_are_eb() {
    // A closed room (a box facing inward, reflectance 0.6 emitting (1 - 0.6) Eb) filled with a
    // medium of Kt 2, albedo 0.7 emitting Eb: B = Eb for every patch and zone, exactly.
    let d = tempdir("study-iso");
    let eb = 3.0;
    let scene = json!({
        "bands": [{"name": "R"}],
        "materials": {"wall": {"reflectance": 0.6, "emission": 0.4 * eb}},
        "surfaces": [{"type": "box", "min": [0, 0, 0], "max": [1, 1, 1], "material": "wall", "facing": "inward"}],
        "media": [{"type": "homogeneous", "min": [0, 0, 0], "max": [1, 1, 1], "kt": 2.0, "albedo": 0.7, "emission": eb}],
        "discretisation": {"patch_size": 0.5, "zone_size": 0.5},
        "cameras": [{"name": "in", "eye": [0.5, 0.5, 0.8], "look_at": [0.5, 0.5, 0.0], "vfov_deg": 60, "width": 4, "height": 4}]
    });
    let s = write(d.path(), "iso.json", &scene);
    run_ok(d.path(), "zonal-voxelize", &["--scene", &s, "-o", "elements.zel", "--quiet"]);
    run_ok(d.path(), "zonal-reference", &["--scene", &s, "--elements", "elements.zel", "--images", "ref", "--spp", "2", "--radiosity", "rad.json", "--radiosity-samples", "2000", "--quiet"]);
    let rad = read_json(&d.path().join("rad.json"));
    let els = rad["elements"].as_array().unwrap();
    assert_eq!(els.len(), 24 + 8, "6 faces of 2 x 2 patches and 2 x 2 x 2 zones");
    for e in els {
        let b = e["radiosity"][0].as_f64().unwrap();
        let se = e["stderr"][0].as_f64().unwrap();
        assert!((b - eb).abs() < 4.0 * se, "{e}");
    }
}
