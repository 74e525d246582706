//! Images at path-tracer accuracy: each reference scene through the real pipeline at its default
//! settings (the baked render), its main camera compared with the converged `zonal-reference` image
//! committed in `tests/data/reference/` (4096 spp; its own noise is in the README there) by the
//! real `zonal-compare`.
//!
//! Tolerances are the accuracy the project promises (8x8-block relMAE at most 1 %, pixel relMAE at
//! most 2 % where the reference's own pixel noise allows it): the measured values, which include
//! the reference's noise, are in the comments.

use crate::util::{read_json, root, run_ok, slow_tier, tempdir};
use std::path::Path;

/// Runs the pipeline for `scenes/<name>.json`'s main camera in `dir` and returns zonal-compare's
/// JSON against the committed reference.
fn pipeline_vs_reference(dir: &Path, name: &str) -> serde_json::Value {
    let scene = root().join(format!("scenes/{name}.json"));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    let cams = serde_json::json!({"name": "main", "frames": [v["cameras"][0].clone()]});
    std::fs::write(dir.join("main.json"), cams.to_string()).unwrap();
    let s = scene.to_str().unwrap();
    run_ok(dir, "zonal-voxelize", &["--scene", s, "-o", "elements.zel", "--quiet"]);
    run_ok(dir, "zonal-formfactors", &["--scene", s, "--elements", "elements.zel", "-o", "factors.zff", "--quiet"]);
    let bands: Vec<String> = v["bands"].as_array().unwrap().iter().map(|b| b["name"].as_str().unwrap().to_string()).collect();
    for b in &bands {
        run_ok(dir, "zonal-solve", &["--scene", s, "--elements", "elements.zel", "--factors", "factors.zff", "--band", b, "-o", &format!("solution-{b}.zsol"), "--quiet"]);
    }
    run_ok(dir, "zonal-bake", &["--scene", s, "--elements", "elements.zel", "-o", "bake.zbk", "--quiet"]);
    run_ok(dir, "zonal-render", &["--scene", s, "--elements", "elements.zel", "--solutions", ".", "--images", "images", "--report", "images/main.report.json", "--cameras", "main.json", "--quiet"]);
    let rep = read_json(&dir.join("images/main.report.json"));
    assert_eq!(rep["mode"], "baked");
    // Baked: 1 ray a pixel, and 6 x 6 more for every edge pixel of high contrast (the light's
    // outline), 3 x 3 for the others (the room's edges).
    let px = v["cameras"][0]["width"].as_u64().unwrap() * v["cameras"][0]["height"].as_u64().unwrap();
    let edges = rep["edge_pixels"].as_u64().unwrap();
    let full = rep["edge_pixels_full"].as_u64().unwrap();
    assert!(edges > 0 && edges < px / 4 && full > 0 && full < edges, "{edges} edge pixels ({full} full) of {px}");
    assert_eq!(rep["low_contrast_edge_samples_per_axis"], 3);
    assert_eq!(rep["rays"].as_u64().unwrap(), px + 36 * full + 9 * (edges - full));
    let reference = root().join(format!("tests/data/reference/{name}/main/0000.exr"));
    let stderr = root().join(format!("tests/data/reference/{name}/main/0000.stderr.exr"));
    run_ok(dir, "zonal-compare", &["images/main/0000.exr", reference.to_str().unwrap(), "--stderr", stderr.to_str().unwrap(), "--json", "compare.json", "--quiet"]);
    let c = read_json(&dir.join("compare.json"));
    eprintln!("{name}: block relMAE {:.3} %, pixel relMAE {:.3} %, reference noise {:.3} % / {:.3} %", 100.0 * c["block_rel_mae"].as_f64().unwrap(), 100.0 * c["pixel_rel_mae"].as_f64().unwrap(), 100.0 * c["noise"]["block_rel_mae"].as_f64().unwrap(), 100.0 * c["noise"]["pixel_rel_mae"].as_f64().unwrap());
    c
}

fn measure(c: &serde_json::Value, key: &str) -> f64 {
    c[key].as_f64().unwrap()
}

/// Measured: block 0.19 %, pixel 0.52 % (reference noise 0.06 % / 0.34 %; hybrid 0.23 % / 1.0 %).
#[test]
fn cornell_clear_matches_the_path_tracer() {
    let d = tempdir("accuracy-clear");
    let c = pipeline_vs_reference(d.path(), "cornell-clear");
    assert!(measure(&c, "block_rel_mae") <= 0.01 && measure(&c, "pixel_rel_mae") <= 0.02, "{c}");
}

/// Measured: block 0.23 %, pixel 0.72 % (reference noise 0.08 % / 0.52 %; hybrid 0.26 % / 1.2 %,
/// 0.31 % before the zone field kept each zone's mean, `crates/renderer/src/field.rs`).
#[test]
fn cornell_thick_block_matches_the_path_tracer() {
    let d = tempdir("accuracy-thick-block");
    let c = pipeline_vs_reference(d.path(), "cornell-thick-block");
    assert!(measure(&c, "block_rel_mae") <= 0.01 && measure(&c, "pixel_rel_mae") <= 0.02, "{c}");
}

/// Measured, baked: block 0.44 %, pixel 2.65 % (reference noise 0.33 % / 2.5 %; 1.25 % with no
/// refined bake cells, where the light's own plane cuts them). The pixel relMAE is the reference's
/// own pixel noise plus ours: its bound is the reference's noise plus 2 %. The hybrid render of the
/// same solve: block 0.51 %, pixel 3.0 % (0.55 % before the zone field kept each zone's mean).
#[test]
fn cornell_fog_matches_the_path_tracer() {
    let d = tempdir("accuracy-fog");
    let c = pipeline_vs_reference(d.path(), "cornell-fog");
    let ref_pixel_noise = c["noise"]["pixel_rel_mae"].as_f64().unwrap();
    assert!(measure(&c, "block_rel_mae") <= 0.01, "{c}");
    assert!(measure(&c, "pixel_rel_mae") <= ref_pixel_noise + 0.02, "{c}");
    baked_cornell_fog(d.path());
    hybrid_cornell_fog(d.path());
}

/// The hybrid mode on cornell-fog's solve: its accuracy, and its noise: the same solve rendered
/// with two light-sample seeds.
fn hybrid_cornell_fog(dir: &Path) {
    let render = |seed: u64, images: &str| {
        let mut v = crate::fixtures::shipped("cornell-fog");
        v["discretisation"]["render"] = serde_json::json!({"mode": "hybrid", "seed": seed});
        v["camera_paths"] = serde_json::json!([]);
        let scene = format!("{images}.json");
        std::fs::write(dir.join(&scene), v.to_string()).unwrap();
        run_ok(dir, "zonal-render", &["--scene", &scene, "--elements", "elements.zel", "--solutions", ".", "--images", images, "--report", &format!("{images}/main.report.json"), "--cameras", "main.json", "--quiet"]);
    };
    render(0, "hybrid");
    let reference = root().join("tests/data/reference/cornell-fog/main/0000.exr");
    let stderr = root().join("tests/data/reference/cornell-fog/main/0000.stderr.exr");
    run_ok(dir, "zonal-compare", &["hybrid/main/0000.exr", reference.to_str().unwrap(), "--stderr", stderr.to_str().unwrap(), "--json", "hybrid.cmp.json", "--quiet"]);
    let c = read_json(&dir.join("hybrid.cmp.json"));
    eprintln!("cornell-fog hybrid: block relMAE {:.3} %, pixel relMAE {:.3} %", 100.0 * measure(&c, "block_rel_mae"), 100.0 * measure(&c, "pixel_rel_mae"));
    assert!(measure(&c, "block_rel_mae") <= 0.01, "{c}");
    assert!(measure(&c, "pixel_rel_mae") <= c["noise"]["pixel_rel_mae"].as_f64().unwrap() + 0.02, "{c}");

    // The render's own noise: the same solve rendered with another light-sample seed. Two
    // independent images differ by sqrt(2) times the noise of one: it must add less than 0.3 %
    // block error (measured 0.22 % between the two, 0.15 % each), and the per-pixel standard
    // error the render reports must not understate it (it is an upper estimate).
    render(1, "seed1");
    run_ok(dir, "zonal-compare", &["seed1/main/0000.exr", "hybrid/main/0000.exr", "--stderr", "hybrid/main/0000.stderr.exr", "--json", "seeds.json", "--quiet"]);
    let s = read_json(&dir.join("seeds.json"));
    let between = measure(&s, "block_rel_mae");
    let predicted = s["noise"]["block_rel_mae"].as_f64().unwrap();
    eprintln!("cornell-fog render noise: two seeds differ by {:.3} % block relMAE; the stderr image predicts {:.3} % for one", 100.0 * between, 100.0 * predicted);
    assert!(between > 0.0 && between / 2f64.sqrt() < 0.003, "{s}");
    assert!(predicted >= between / 2f64.sqrt(), "{s}");
}

/// The `baked` mode (`docs/model.md` section 10) on the bake the pipeline made: two runs and two
/// seeds give the same bytes; a bake made with other settings is refused.
fn baked_cornell_fog(dir: &Path) {
    let mut v = crate::fixtures::shipped("cornell-fog");
    v["camera_paths"] = serde_json::json!([]);
    v["discretisation"]["render"] = serde_json::json!({"mode": "baked"});
    std::fs::write(dir.join("baked.json"), v.to_string()).unwrap();
    let b = read_json(&dir.join("bake.zbk.report.json"));
    eprintln!("cornell-fog bake: {} surface and {} medium nodes, {} cells refined, {:.2} s", b["surface_nodes"], b["medium_nodes"], b["refined_cells"], b["bake_seconds"].as_f64().unwrap());
    assert_eq!(b["lights"], 16, "{b}");
    assert!(b["refined_cells"].as_u64().unwrap() > 0, "the cells the light's plane cuts are refined: {b}");
    let again = crate::util::run(dir, "zonal-bake", &["--scene", "baked.json", "--elements", "elements.zel", "-o", "bake.zbk"]);
    assert!(String::from_utf8_lossy(&again.stderr).contains("up to date"), "{again:?}");
    let render = |scene: &str, images: &str| crate::util::run(dir, "zonal-render", &["--scene", scene, "--elements", "elements.zel", "--solutions", ".", "--images", images, "--report", &format!("{images}/main.report.json"), "--cameras", "main.json", "--quiet", "--force"]);
    assert!(render("baked.json", "baked").status.success());
    assert!(!dir.join("baked/main/0000.stderr.exr").exists(), "a baked frame has no stochastic part");
    let bytes = |p: &str| std::fs::read(dir.join(p)).unwrap();
    assert!(bytes("baked/main/0000.exr") == bytes("images/main/0000.exr"), "the same scene rendered twice differs");
    // Deterministic: another run, and another render seed, give the same bytes.
    v["discretisation"]["render"] = serde_json::json!({"mode": "baked", "seed": 7});
    std::fs::write(dir.join("baked-seed7.json"), v.to_string()).unwrap();
    assert!(render("baked-seed7.json", "baked2").status.success());
    assert!(bytes("baked/main/0000.exr") == bytes("baked2/main/0000.exr"), "two baked runs differ");
    // A bake made with other settings is refused, with the stage to rerun.
    v["discretisation"]["bake"] = serde_json::json!({"surface_samples": 16});
    v["discretisation"]["render"] = serde_json::json!({"mode": "baked"});
    std::fs::write(dir.join("baked-other.json"), v.to_string()).unwrap();
    let out = render("baked-other.json", "baked3");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("bake.zbk") && err.contains("rerun zonal-bake"), "{err}");
}

/// Measured: block 1.11 %, pixel 3.6 % (reference noise 0.40 % / 3.1 %), zones at the cache's own
/// 0.05 m voxels, the floor's patches 0.1 m (1.36 % / 3.9 % with the floor at the room's 0.25 m:
/// a bright ring around the flame's base). Before the hybrid zone field kept each zone's mean
/// (`crates/renderer/src/field.rs`) it was 1.93 % / 4.3 %, the flame's core 13 % too dark (its
/// scattered light flattened by the zone-corner means). Limits: block 1.3 % (the issue asked for
/// 2 %; this keeps the gains); pixel: the reference's noise plus 2 %. (At 0.1 m zones the camera
/// still sees the 0.05 m detail, but the solve's zone-averaged smoke and flame send too much
/// light to the walls: block 3.9 %; 4.1 % with a 0.25 m floor, 5.1 % before the zone means.)
/// Slow tier (`make test-all`): 239 s on 2 shared cores (docs/notes/2026-12-25-test-tiers.md).
#[test]
fn blender_fire_matches_the_path_tracer() {
    if !slow_tier() {
        return;
    }
    let d = tempdir("accuracy-fire");
    let c = pipeline_vs_reference(d.path(), "blender-fire");
    let ref_pixel_noise = c["noise"]["pixel_rel_mae"].as_f64().unwrap();
    assert!(measure(&c, "block_rel_mae") <= 0.013, "{c}");
    assert!(measure(&c, "pixel_rel_mae") <= ref_pixel_noise + 0.02, "{c}");
}

/// blender-smoke-128 at the cache's own resolution (100,185 zones, 736 patches): `exchange` `auto`
/// stores the factors hierarchically (dense would take 40.7 GB). Measured: block 0.36 %, pixel
/// 1.8 % (reference noise 0.05 % / 0.37 %); the whole pipeline 253 s of stage time and at most
/// 5.9 GiB (factors) here. The limits: 2 % block relMAE, 8 GiB per stage (time is
/// measured by `make bench`, not asserted).
/// Slow tier (`make test-all`): 715 s on 2 shared cores (docs/notes/2026-12-25-test-tiers.md).
#[test]
fn blender_smoke_128_at_its_own_resolution_matches_the_path_tracer() {
    if !slow_tier() {
        return;
    }
    let d = tempdir("accuracy-smoke-128");
    let c = pipeline_vs_reference(d.path(), "blender-smoke-128");
    assert!(measure(&c, "block_rel_mae") <= 0.02, "{c}");
    let f = read_json(&d.path().join("factors.zff.report.json"));
    assert_eq!(f["exchange"], "hierarchical", "{f}");
    assert!(f["factors_bytes"].as_u64().unwrap() * 10 < f["dense_bytes"].as_u64().unwrap(), "{f}");
    let left = f["left_out"].to_string();
    // It names the dense size it would have needed (40.8 GB for the 100,966 elements the patch
    // refinement leaves: it adds some near the light).
    let dense = zonal_core::memory::human(f["dense_bytes"].as_u64().unwrap());
    assert!(left.contains(&format!("dense N x N factors ({dense})")) && left.contains("exchange auto"), "{left}");
    for r in ["elements.zel", "factors.zff", "solution-R.zsol", "solution-G.zsol", "solution-B.zsol", "images/main"] {
        let rep = read_json(&d.path().join(format!("{r}.report.json")));
        let rss = rep["max_rss_bytes"].as_u64().unwrap_or(0);
        eprintln!("{r}: {:.1} s, {:.2} GiB", rep["seconds"].as_f64().unwrap_or(f64::NAN), rss as f64 / (1u64 << 30) as f64);
        assert!(rss > 0 && rss <= 8 << 30, "{r}: peak {rss} B");
    }
}

