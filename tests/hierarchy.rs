//! The hierarchical exchange (docs/model.md section 9) against the dense factors of the same rays:
//! radiosities and rendered images on cornell-fog and blender-fire, shards and merge, `auto`, and
//! the refusals.

use crate::util::{read_json, root, run, run_ok, slow_tier, tempdir};
use std::path::Path;
use zonal_format::factors::Factors;

/// `scenes/<name>.json` with `edit` applied, its data files made absolute, written into `dir`.
fn scene_variant(dir: &Path, name: &str, edit: impl Fn(&mut serde_json::Value)) -> String {
    let mut v = crate::fixtures::shipped(name);
    if let Some(media) = v["media"].as_array_mut() {
        for m in media {
            if let Some(f) = m["file"].as_str() {
                m["file"] = root().join("scenes").join(f).to_str().unwrap().into();
            }
        }
    }
    edit(&mut v);
    crate::fixtures::write_pretty(dir, &format!("{name}.json"), &v)
}

/// Relative RMS difference of `a` from `b` over `range`.
fn rel_rms(a: &[f64], b: &[f64], range: std::ops::Range<usize>) -> f64 {
    let (mut d, mut s) = (0.0, 0.0);
    for i in range {
        d += (a[i] - b[i]).powi(2);
        s += b[i].powi(2);
    }
    (d / s.max(f64::MIN_POSITIVE)).sqrt()
}

/// Factors (`exchange`), the solve of every band and the main camera's image, in `dir/<exchange>`:
/// per band the radiosities, the patch count, and per band the direct flux the patches that do not
/// emit receive from the emitters, `sum A_i H^(1)_i` (W).
fn pipeline(dir: &Path, scene: &str, exchange: &str) -> (Vec<Vec<f64>>, usize, Vec<f64>) {
    let d = dir.join(exchange);
    std::fs::create_dir_all(&d).unwrap();
    run_ok(&d, "zonal-voxelize", &["--scene", scene, "-o", "e.zel", "--quiet"]);
    run_ok(&d, "zonal-formfactors", &["--scene", scene, "--elements", "e.zel", "-o", "f.zff", "--exchange", exchange, "--quiet"]);
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(scene).unwrap()).unwrap();
    let mut b = vec![];
    let mut patches = 0;
    let mut direct = vec![];
    let e = zonal_format::elements::read(&d.join("e.zel"), None).unwrap().elements;
    let dark: Vec<f64> = (0..e.patch_count()).map(|i| if e.patch_emits(i) { 0.0 } else { e.patch_area[i] }).collect();
    for band in v["bands"].as_array().unwrap().iter().map(|b| b["name"].as_str().unwrap()) {
        let out = format!("solution-{band}.zsol");
        run_ok(&d, "zonal-solve", &["--scene", scene, "--elements", "e.zel", "--factors", "f.zff", "--band", band, "-o", &out, "--quiet"]);
        let s = zonal_format::solution::read(&d.join(&out), None).unwrap();
        patches = s.info.patches as usize;
        direct.push(dark.iter().zip(&s.incident_direct).map(|(a, h)| a * h).sum());
        b.push(s.radiosity.clone());
    }
    let cams = serde_json::json!({"name": "main", "frames": [v["cameras"][0].clone()]});
    std::fs::write(d.join("main.json"), cams.to_string()).unwrap();
    run_ok(&d, "zonal-bake", &["--scene", scene, "--elements", "e.zel", "-o", "bake.zbk", "--quiet"]);
    run_ok(&d, "zonal-render", &["--scene", scene, "--elements", "e.zel", "--solutions", ".", "--images", "images", "--report", "images/r.json", "--cameras", "main.json", "--quiet"]);
    (b, patches, direct)
}

/// Hierarchical against dense: every band's patch and zone radiosities within `limit` relative
/// RMS, the direct flux the patches receive within `limit` too, the image within 0.5 % block
/// relMAE; returns the worst radiosity difference.
fn matches_dense(dir: &Path, scene: &str, limit: f64) -> f64 {
    let (dense, p, direct_dense) = pipeline(dir, scene, "dense");
    let (hier, _, direct_hier) = pipeline(dir, scene, "hierarchical");
    for (k, (h, d)) in direct_hier.iter().zip(&direct_dense).enumerate() {
        eprintln!("{scene} band {k}: direct flux on the patches {:+.3} % from dense", 100.0 * (h / d - 1.0));
        assert!((h / d - 1.0).abs() <= limit, "band {k}: direct flux on the patches {h} W against {d} W dense");
    }
    let fr = read_json(&dir.join("hierarchical/f.zff.report.json"));
    assert_eq!(fr["exchange"], "hierarchical", "{fr}");
    assert!(Factors::open(&dir.join("dense/f.zff"), None).unwrap().hierarchy.is_none());
    let n = dense[0].len();
    let mut worst = 0.0f64;
    for (k, (h, d)) in hier.iter().zip(&dense).enumerate() {
        let (rp, rz) = (rel_rms(h, d, 0..p), if n > p { rel_rms(h, d, p..n) } else { 0.0 });
        eprintln!("{scene} band {k}: patches {:.3} %, zones {:.3} % relative RMS from dense", 100.0 * rp, 100.0 * rz);
        assert!(rp <= limit && rz <= limit, "band {k}: patches {rp:.4}, zones {rz:.4} (limit {limit})");
        worst = worst.max(rp).max(rz);
    }
    run_ok(dir, "zonal-compare", &["hierarchical/images/main/0000.exr", "dense/images/main/0000.exr", "--json", "c.json", "--quiet"]);
    let c = read_json(&dir.join("c.json"));
    let block = c["block_rel_mae"].as_f64().unwrap();
    eprintln!("{scene}: image {:.3} % block relMAE from dense", 100.0 * block);
    assert!(block <= 0.005, "image {block:.4} block relMAE from the dense one: {c}");
    worst
}

/// cornell-fog at its own settings (0.05 m, 512 rays, 10,016 elements). Measured: patches
/// 0.015-0.021 %, zones 0.28 % (dense itself is 0.37 % / 2.6 % from dense at 4096 rays); image
/// 0.049 % block relMAE; direct flux -0.06 %.
/// Slow tier (`make test-all`): 197 s on 2 shared cores (docs/notes/2026-12-25-test-tiers.md).
#[test]
fn hierarchical_matches_dense_on_cornell_fog() {
    if !slow_tier() {
        return;
    }
    let t = tempdir("hier-fog");
    let s = scene_variant(t.path(), "cornell-fog", |_| {});
    matches_dense(t.path(), &s, 0.01);
}

/// cornell-fog at 0.04 m (18,775 elements), where a cluster held the light and the ceiling
/// patches hidden behind it, and within that part the light's exchange went out by area: the
/// floor's direct light was 16 % low, the image 1.4 % block relMAE from the path tracer at
/// 0.035 m. Emitting patches now get clusters of their own. Measured: patches 0.11 %, zones
/// 0.63 %, direct flux +0.1 %.
/// Slow tier (`make test-all`): 276 s on 2 shared cores (docs/notes/2026-12-25-test-tiers.md).
#[test]
fn hierarchical_matches_dense_on_cornell_fog_at_0_04_m() {
    if !slow_tier() {
        return;
    }
    let t = tempdir("hier-fog-004");
    let s = scene_variant(t.path(), "cornell-fog", |v| {
        v["discretisation"]["patch_size"] = 0.04.into();
        v["discretisation"]["zone_size"] = 0.04.into();
    });
    matches_dense(t.path(), &s, 0.01);
}

/// blender-fire's floor at the scene's 0.25 m patches, not its own 0.1 m. At 512 rays the 0.1 m
/// floor patches that the smoke column shadows from the light are noisy: dense itself is 1.2 %
/// RMS (their direct light 15 %) from dense at 2048 rays, and hierarchical, with the same rays,
/// 1.08 % from dense (1.83 % before the medium between two sets of patches counted in the
/// admissibility), beyond this file's 1 % limit; the image is 0.10 % block relMAE from the dense
/// one. docs/stages.md, Hierarchical factors.
fn coarse_floor(v: &mut serde_json::Value) {
    for s in v["surfaces"].as_array_mut().unwrap() {
        s.as_object_mut().unwrap().remove("patch_size");
    }
}

/// blender-fire at 0.1 m zones (the size dense was limited to before), 512 rays. Measured:
/// patches 0.10 %, zones 0.28 % (band 0); image 0.071 % block relMAE; direct flux +0.14 %
/// (0.16 %, 0.43 % and 0.089 % with the floor a face of the room's box, before emitting zones got
/// parts of their own).
/// Slow tier (`make test-all`): 115 s on 2 shared cores (docs/notes/2026-12-25-test-tiers.md).
#[test]
fn hierarchical_matches_dense_on_blender_fire_at_0_1_m() {
    if !slow_tier() {
        return;
    }
    let t = tempdir("hier-fire");
    let s = scene_variant(t.path(), "blender-fire", |v| {
        v["discretisation"]["zone_size"] = 0.1.into();
        coarse_floor(v);
    });
    matches_dense(t.path(), &s, 0.01);
}

/// blender-fire at its own zones (the cache's 0.05 m voxels) and 0.25 m patches (13,503 elements;
/// [`coarse_floor`]), where clusters of flame zones and of the smoke beside them were far block sides
/// like any zones: a block carries its side's radiosity as a share-weighted mean, and the flame's
/// light spread by share went out too readily. The surfaces took 0.44 % more of the red band's
/// power than dense (1.3 % at 0.1 m patches), and the image was 0.33 % block relMAE from the dense
/// one. Emitting zones now share no far block's side with others, and blocks with emitting zones
/// take a 5 times smaller `link_tolerance`. Measured: the surfaces' absorbed power -0.04, -0.09,
/// -0.16 % (R, G, B; the blue band has the least flame light and the most of the ceiling's, which
/// the smoke shadows: see [`coarse_floor`]); image 0.077 % block relMAE (0.33 % before). Limits:
/// image 0.15 %, bias 0.1 %, absorbed power 0.25 % per band.
/// Slow tier (`make test-all`): 406 s on 2 shared cores (docs/notes/2026-12-25-test-tiers.md).
#[test]
fn hierarchical_matches_dense_on_blender_fire_with_its_flame() {
    if !slow_tier() {
        return;
    }
    let t = tempdir("hier-fire-005");
    let s = scene_variant(t.path(), "blender-fire", coarse_floor);
    matches_dense(t.path(), &s, 0.01);
    let c = read_json(&t.path().join("c.json"));
    let block = c["block_rel_mae"].as_f64().unwrap();
    let bias = c["bias"].as_f64().unwrap();
    assert!(block <= 0.0015 && bias.abs() <= 0.001, "image {block:.5} block relMAE, bias {bias:+.5} from the dense one");
    for band in ["R", "G", "B"] {
        let absorbed = |x: &str| read_json(&t.path().join(format!("{x}/solution-{band}.zsol.report.json")))["absorbed_by_surfaces"].as_f64().unwrap();
        let (h, d) = (absorbed("hierarchical"), absorbed("dense"));
        eprintln!("blender-fire band {band}: the surfaces absorb {:+.3} % of dense", 100.0 * (h / d - 1.0));
        assert!((h / d - 1.0).abs() <= 0.0025, "band {band}: the surfaces absorb {h} W, dense {d} W");
    }
}

/// A small fog box for the file-level tests: cornell-fog at 0.1 m with 64 rays.
fn small(dir: &Path) -> String {
    scene_variant(dir, "cornell-fog", |v| {
        v["discretisation"]["patch_size"] = 0.1.into();
        v["discretisation"]["zone_size"] = 0.1.into();
        v["discretisation"]["formfactors"]["rays_per_element"] = 64.into();
        v["discretisation"]["formfactors"]["exchange"] = "hierarchical".into();
    })
}

#[test]
fn hierarchical_shards_merge_to_the_unsharded_file() {
    let t = tempdir("hier-shards");
    let d = t.path();
    let s = small(d);
    run_ok(d, "zonal-voxelize", &["--scene", &s, "-o", "e.zel", "--quiet"]);
    let ff = |out: &str, rows: Option<&str>| {
        let mut a = vec!["--scene", s.as_str(), "--elements", "e.zel", "-o", out, "--quiet"];
        if let Some(r) = rows {
            a.extend(["--rows", r]);
        }
        run_ok(d, "zonal-formfactors", &a);
    };
    ff("whole.zff", None);
    let n = Factors::open(&d.join("whole.zff"), None).unwrap().n();
    let cut = format!("0..{}", n / 3);
    let rest = format!("{}..{n}", n / 3);
    ff("a.zff", Some(&cut));
    ff("b.zff", Some(&rest));
    // A shard is not a file to solve.
    let o = run(d, "zonal-solve", &["--scene", &s, "--elements", "e.zel", "--factors", "a.zff", "--band", "R", "-o", "x.zsol"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("merge"), "{}", String::from_utf8_lossy(&o.stderr));
    run_ok(d, "zonal-formfactors", &["merge", "-o", "merged.zff", "b.zff", "a.zff", "--quiet"]);
    let (w, m) = (Factors::open(&d.join("whole.zff"), None).unwrap(), Factors::open(&d.join("merged.zff"), None).unwrap());
    assert!(w.is_hierarchical() && m.is_hierarchical());
    assert_eq!(w.hierarchy, m.hierarchy);
    let (hw, hm) = (w.hier_data(0).unwrap(), m.hier_data(0).unwrap());
    assert!(hw.complete && hm.complete);
    assert_eq!((hw.tree_child, hw.tree_element, hw.blocks), (hm.tree_child, hm.tree_element, hm.blocks));
    // Bit for bit: integer sums added in any order.
    assert_eq!(hw.values, hm.values);
    assert_eq!(hw.members, hm.members);
    assert_eq!((w.weight(0), w.escape(0)), (m.weight(0), m.escape(0)));
    assert_eq!(w.artifact.meta().input_hash, m.artifact.meta().input_hash);
    // The unsharded command finds the merged file current.
    std::fs::rename(d.join("merged.zff"), d.join("whole.zff")).unwrap();
    std::fs::rename(d.join("merged.zff.report.json"), d.join("whole.zff.report.json")).unwrap();
    let o = run_ok(d, "zonal-formfactors", &["--scene", &s, "--elements", "e.zel", "-o", "whole.zff"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("up to date"), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read_json(&d.join("whole.zff.report.json"));
    assert_eq!(r["merged_shards"], 2, "{r}");
}

#[test]
fn gauss_seidel_is_refused_on_hierarchical_factors_and_cg_solves_them() {
    let t = tempdir("hier-gs");
    let d = t.path();
    let s = small(d);
    run_ok(d, "zonal-voxelize", &["--scene", &s, "-o", "e.zel", "--quiet"]);
    run_ok(d, "zonal-formfactors", &["--scene", &s, "--elements", "e.zel", "-o", "f.zff", "--quiet"]);
    let o = run(d, "zonal-solve", &["--scene", &s, "--elements", "e.zel", "--factors", "f.zff", "--band", "R", "-o", "s.zsol", "--method", "gauss-seidel"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("hierarchical") && err.contains("--method cg"), "{err}");
    assert!(!d.join("s.zsol").exists());
    for method in ["cg", "jacobi"] {
        let out = format!("s-{method}.zsol");
        run_ok(d, "zonal-solve", &["--scene", &s, "--elements", "e.zel", "--factors", "f.zff", "--band", "R", "-o", &out, "--method", method, "--quiet"]);
        let r = read_json(&d.join(format!("{out}.report.json")));
        assert!(r["energy_balance_error"].as_f64().unwrap() < 1e-6, "{r}");
    }
    let (a, b) = (zonal_format::solution::read(&d.join("s-cg.zsol"), None).unwrap(), zonal_format::solution::read(&d.join("s-jacobi.zsol"), None).unwrap());
    assert!(rel_rms(&a.radiosity, &b.radiosity, 0..a.radiosity.len()) < 1e-6);
}

/// `auto` keeps dense factors where they fit (its choice when they do not is unit-tested in
/// zonal-formfactors' `hier.rs`, and blender-smoke-128's accuracy test runs it at 40.7 GB).
#[test]
fn auto_keeps_dense_factors_where_they_fit() {
    let t = tempdir("hier-auto");
    let d = t.path();
    let s = scene_variant(d, "cornell-fog", |v| {
        v["discretisation"]["patch_size"] = 0.1.into();
        v["discretisation"]["zone_size"] = 0.1.into();
        v["discretisation"]["formfactors"]["rays_per_element"] = 64.into();
        v["discretisation"]["formfactors"]["link_ratio"] = 2.0.into();
    });
    run_ok(d, "zonal-voxelize", &["--scene", &s, "-o", "e.zel", "--quiet"]);
    let o = run_ok(d, "zonal-formfactors", &["--scene", &s, "--elements", "e.zel", "-o", "dense.zff"]);
    assert!(!Factors::open(&d.join("dense.zff"), None).unwrap().is_hierarchical());
    // The hierarchy's settings do nothing then, and are said to.
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("discretisation.formfactors.link_ratio") && err.contains("exchange auto: dense factors take"), "{err}");
}
