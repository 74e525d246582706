//! Infeasible settings are refused before any allocation: one line on stderr naming the file,
//! the field or size and the fix, exit code 2, no backtrace, no output file (issue 13's cases).

use crate::util::{bin, root, tempdir};
use std::path::Path;
use std::process::{Command, Output};

/// A copy of a shipped scene with `edit` applied, written to `dir/scene.json` (camera paths
/// dropped: they refer to files beside the original).
fn scene_from(dir: &Path, name: &str, edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v = crate::fixtures::shipped(name);
    v["camera_paths"] = serde_json::json!([]);
    edit(&mut v);
    crate::fixtures::write_pretty(dir, "scene.json", &v)
}

fn tool(name: &str, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(bin(name));
    c.args(args).env_remove("ZONAL_MEMORY_LIMIT").env_remove("RUST_BACKTRACE");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap_or_else(|e| panic!("cannot start {name}: {e}"))
}

/// Exit code 2 and exactly one line on stderr, containing every one of `want`; returns the line.
fn refused(o: &Output, want: &[&str]) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "expected exit code 2:\n{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "expected one line:\n{err}");
    assert!(!err.contains("panicked") && !err.contains("backtrace") && !err.contains("memory allocation"), "{err}");
    for w in want {
        assert!(err.contains(w), "{w:?} missing in:\n{err}");
    }
    err
}

#[test]
fn a_million_patches_are_refused_by_the_factors_stage_with_the_ways_out() {
    let tmp = tempdir("limits-patches");
    let d = tmp.path();
    let scene = scene_from(d, "cornell-clear", |v| v["discretisation"]["patch_size"] = 0.002.into());
    let (zel, zff) = (d.join("e.zel"), d.join("f.zff"));
    // 1.26 M patches are made (a few hundred MB) ...
    let o = tool("zonal-voxelize", &["--scene", &scene, "-o", zel.to_str().unwrap(), "--quiet"], &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // ... but `auto` stores them hierarchically: 17.7 M blocks and 80 M part entries, 2.64 GB
    // (3.04 GB before the light's 10,000 patches got clusters of their own)
    // (it runs under the machine's budget, for hours); under a 2 GB budget they are refused before
    // any is allocated, with the ways out ...
    let o = tool("zonal-formfactors", &["--scene", &scene, "--elements", zel.to_str().unwrap(), "-o", zff.to_str().unwrap()], &[("ZONAL_MEMORY_LIMIT", "2G")]);
    refused(&o, &["scene.json", "1260000 patches and 0 zones", "2.64 GB", "link_ratio", "patch_size larger", "ZONAL_MEMORY_LIMIT=2G"]);
    assert!(!zff.exists());
    // ... and their 6.35 TB of dense factors are refused, naming the scene, the size and the ways out.
    let o = tool("zonal-formfactors", &["--scene", &scene, "--elements", zel.to_str().unwrap(), "-o", zff.to_str().unwrap(), "--exchange", "dense"], &[]);
    let line = refused(&o, &["scene.json", "1260000 patches", "6.35 TB", "discretisation.patch_size larger", "--rows", "ZONAL_MEMORY_LIMIT"]);
    assert!(!zff.exists());
    // The suggested patch size does fit the same budget: take it from the message and check the
    // prediction for it (patches scale as patch_size^-2).
    let suggested: f64 = line.split("about ").nth(1).and_then(|r| r.split(' ').next()).and_then(|x| x.parse().ok()).unwrap_or_else(|| panic!("no suggestion in {line}"));
    let budget = parse_budget(&line);
    let n = 1_260_000.0 * (0.002f64 / suggested).powi(2);
    assert!(n * n * 4.0 < budget, "suggested patch_size {suggested} m gives {n:.0} patches, {:.3e} B > {budget:.3e} B", n * n * 4.0);
    // Under a small explicit budget the voxelizer refuses too, before it makes the patches.
    let o = tool("zonal-voxelize", &["--scene", &scene, "-o", d.join("e2.zel").to_str().unwrap()], &[("ZONAL_MEMORY_LIMIT", "50M")]);
    refused(&o, &["scene.json", "discretisation.patch_size", "250000 patches (the surfaces up to surfaces[0] (\"floor\")", "ZONAL_MEMORY_LIMIT=50M", "larger"]);
    assert!(!d.join("e2.zel").exists());
}

/// The budget's bytes from a message's "the memory budget is 24.5 GB".
fn parse_budget(line: &str) -> f64 {
    let t = line.split("the memory budget is ").nth(1).unwrap();
    let mut it = t.split(' ');
    let x: f64 = it.next().unwrap().parse().unwrap();
    let unit = it.next().unwrap();
    x * match unit {
        "kB" => 1e3,
        "MB" => 1e6,
        "GB" => 1e9,
        "TB" => 1e12,
        u => panic!("unit {u}"),
    }
}

#[test]
fn a_fine_zone_grid_is_refused_before_it_is_filled() {
    let tmp = tempdir("limits-zones");
    let d = tmp.path();
    // The fog box at 1 cm zones: 8 M cells, about 2 GB of grid against a 100 MB budget.
    let scene = scene_from(d, "cornell-fog", |v| v["discretisation"]["zone_size"] = 0.01.into());
    let o = tool("zonal-voxelize", &["--scene", &scene, "-o", d.join("e.zel").to_str().unwrap()], &[("ZONAL_MEMORY_LIMIT", "100M")]);
    refused(&o, &["scene.json", "discretisation.zone_size", "zone grid", "make zone_size larger"]);
    assert!(!d.join("e.zel").exists());
}

#[test]
fn a_huge_camera_is_refused_by_both_renderers_before_allocating() {
    let tmp = tempdir("limits-camera");
    let d = tmp.path();
    let scene = scene_from(d, "cornell-clear", |v| {
        v["discretisation"]["patch_size"] = 0.25.into();
        v["discretisation"]["formfactors"]["rays_per_element"] = 64.into();
        v["cameras"][0]["width"] = 100_000.into();
        v["cameras"][0]["height"] = 100_000.into();
    });
    let p = |f: &str| d.join(f).to_str().unwrap().to_string();
    let ok = |o: Output| assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    ok(tool("zonal-voxelize", &["--scene", &scene, "-o", &p("e.zel"), "--quiet"], &[]));
    ok(tool("zonal-formfactors", &["--scene", &scene, "--elements", &p("e.zel"), "-o", &p("f.zff"), "--quiet"], &[]));
    for band in ["R", "G", "B"] {
        ok(tool("zonal-solve", &["--scene", &scene, "--elements", &p("e.zel"), "--factors", &p("f.zff"), "--band", band, "-o", &p(&format!("solution-{band}.zsol")), "--quiet"], &[]));
    }
    ok(tool("zonal-bake", &["--scene", &scene, "--elements", &p("e.zel"), "-o", &p("bake.zbk"), "--quiet"], &[]));
    // 10^10 pixels x 60 B (3 bands): 600 GB, refused even where the machine might have it.
    let o = tool("zonal-render", &["--scene", &scene, "--elements", &p("e.zel"), "--solutions", &p(""), "--images", &p("img"), "--report", &p("img/render.report.json")], &[("ZONAL_MEMORY_LIMIT", "64G")]);
    refused(&o, &["scene.json", "view \"main\" frame 0", "100000 x 100000 pixels", "600 GB", "ZONAL_MEMORY_LIMIT=64G", "width and height smaller"]);
    assert!(!d.join("img/render.report.json").exists() && !d.join("img/main/0000.exr").exists());
    let o = tool("zonal-reference", &["--scene", &scene, "--elements", &p("e.zel"), "--images", &p("ref"), "--spp", "4"], &[("ZONAL_MEMORY_LIMIT", "64G")]);
    refused(&o, &["scene.json", "100000 x 100000 pixels", "600 GB", "width and height smaller"]);
    // A budget that does not parse is an error naming the variable.
    let o = tool("zonal-render", &["--scene", &scene, "--elements", &p("e.zel"), "--solutions", &p(""), "--images", &p("img"), "--report", &p("img/r.json")], &[("ZONAL_MEMORY_LIMIT", "lots")]);
    refused(&o, &["ZONAL_MEMORY_LIMIT=\"lots\" is not a size", "8G"]);
}

#[test]
fn merging_shards_beyond_the_budget_is_refused() {
    let tmp = tempdir("limits-merge");
    let d = tmp.path();
    let scene = scene_from(d, "cornell-clear", |v| {
        v["discretisation"]["patch_size"] = 0.1.into();
        v["discretisation"]["formfactors"]["rays_per_element"] = 16.into();
    });
    let p = |f: &str| d.join(f).to_str().unwrap().to_string();
    let o = tool("zonal-voxelize", &["--scene", &scene, "-o", &p("e.zel"), "--quiet"], &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let n = crate::util::read_json(&d.join("e.zel.report.json"))["patches"].as_u64().unwrap();
    let half = (n / 2).to_string();
    for (name, rows) in [("a.zff", format!("0..{half}")), ("b.zff", format!("{half}..{n}"))] {
        let o = tool("zonal-formfactors", &["--scene", &scene, "--elements", &p("e.zel"), "-o", &p(name), "--rows", &rows, "--quiet"], &[]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    // The merge needs 2 x N^2 x 4 B; give it less.
    let limit = (n * n * 4).to_string();
    let o = tool("zonal-formfactors", &["merge", "-o", &p("m.zff"), &p("a.zff"), &p("b.zff")], &[("ZONAL_MEMORY_LIMIT", &limit)]);
    refused(&o, &["m.zff", "merging", "memory budget", "more memory"]);
    assert!(!d.join("m.zff").exists());
    let o = tool("zonal-formfactors", &["merge", "-o", &p("m.zff"), &p("a.zff"), &p("b.zff")], &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Settings that do nothing are said: a warning on stderr (also with --quiet) naming the scene
/// and the field, and a `left_out` entry in the report of the stage they concern.
#[test]
fn settings_that_do_nothing_are_warned_about_and_reported() {
    let tmp = tempdir("limits-ineffective");
    let d = tmp.path();
    let scene = scene_from(d, "cornell-fog", |v| {
        v["discretisation"]["patch_size"] = 0.25.into();
        v["discretisation"]["zone_size"] = 0.25.into();
        v["discretisation"]["formfactors"] = serde_json::json!({"rays_per_element": 64, "hemicube_resolution": 32});
        // A fog that scatters everything cannot absorb, so it cannot emit.
        v["media"][0]["albedo"] = 1.0.into();
        v["media"][0]["emission"] = 5.0.into();
    });
    let p = |f: &str| d.join(f).to_str().unwrap().to_string();
    let o = tool("zonal-voxelize", &["--scene", &scene, "-o", &p("e.zel"), "--quiet"], &[]);
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("[warn]") && err.contains("scene.json: media[0].emission does nothing") && err.contains("4 Ka E V"), "{err}");
    let left: Vec<String> = crate::util::read_json(&d.join("e.zel.report.json"))["left_out"].as_array().unwrap().iter().map(|x| x["what"].as_str().unwrap().to_string()).collect();
    assert!(left.contains(&"media[0].emission".to_string()), "{left:?}");
    let o = tool("zonal-formfactors", &["--scene", &scene, "--elements", &p("e.zel"), "-o", &p("f.zff"), "--quiet"], &[]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("discretisation.formfactors.hemicube_resolution does nothing"));
    let left = crate::util::read_json(&d.join("f.zff.report.json"))["left_out"].to_string();
    assert!(left.contains("discretisation.formfactors.hemicube_resolution"), "{left}");
    // The shipped scenes have none.
    for s in ["cornell-clear.json", "cornell-fog.json", "cornell-thick-block.json", "blender-fire.json"] {
        let text = std::fs::read_to_string(root().join("scenes").join(s)).unwrap();
        let sc = zonal_scene::LoadedScene::from_str(&root().join("scenes").join(s), &text).unwrap().scene;
        let notes = [zonal_scene::ineffective::for_voxelize(&sc), zonal_scene::ineffective::for_render(&sc), zonal_scene::ineffective::for_formfactors(&sc, sc.discretisation.formfactors.method)].concat();
        assert!(notes.is_empty(), "{s}: {notes:?}");
    }
}
