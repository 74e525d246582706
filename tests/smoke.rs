//! Production-size Blender smoke (issue 11's test data): `scenes/blender-smoke-128.json` and its
//! 128^3 bake `scenes/data/smoke_128_zip_full_f016.vdb`, checked against what Blender itself says
//! about that frame: `tools/blender/bake_smoke.py` counted the cells of its `density_grid` (read
//! back from the cache) into `scenes/data/smoke_128_zip_full_f016.json`, independently of zonal's
//! VDB reader (docs/scenes.md, blender-smoke-128).

use crate::util::{bin, read_json, root, tempdir};
use std::path::Path;
use std::process::{Command, Output};

const SCENE: &str = "scenes/blender-smoke-128.json";
const VDB: &str = "scenes/data/smoke_128_zip_full_f016.vdb";
const STATS: &str = "scenes/data/smoke_128_zip_full_f016.json";

fn stats() -> serde_json::Value {
    read_json(&root().join(STATS))
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    [f(&v[0]), f(&v[1]), f(&v[2])]
}

fn tool(name: &str, args: &[&str], limit: &str) -> Output {
    Command::new(bin(name)).args(args).env("ZONAL_MEMORY_LIMIT", limit).env_remove("RUST_BACKTRACE").output().unwrap_or_else(|e| panic!("cannot start {name}: {e}"))
}

fn voxelize(dir: &Path, scene: &Path) -> serde_json::Value {
    let zel = dir.join("e.zel");
    let o = tool("zonal-voxelize", &["--scene", scene.to_str().unwrap(), "-o", zel.to_str().unwrap(), "--quiet"], "8G");
    assert!(o.status.success(), "zonal-voxelize failed:\n{}", String::from_utf8_lossy(&o.stderr));
    read_json(&dir.join("e.zel.report.json"))
}

#[test]
fn blender_smoke_128_validates_and_is_placed_as_blender_shows_it() {
    let st = stats();
    let p = root().join(SCENE);
    let s = zonal_scene::LoadedScene::load(&p).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.band_names(), ["R", "G", "B"]);
    assert_eq!(s.views().unwrap()[0].0, "main");
    let notes = [zonal_scene::ineffective::for_voxelize(&s.scene), zonal_scene::ineffective::for_render(&s.scene), zonal_scene::ineffective::for_formfactors(&s.scene, s.scene.discretisation.formfactors.method)].concat();
    assert!(notes.is_empty(), "{notes:?}");
    let zonal_scene::Medium::Vdb(m) = &s.scene.media[0] else { panic!("a vdb medium") };
    assert_eq!(s.scene.media.len(), 1);
    assert!(s.resolve(&m.file).ends_with(VDB) && s.resolve(&m.file).exists(), "{}", m.file);
    assert_eq!(st["file"], "smoke_128_zip_full_f016.vdb");
    assert_eq!(std::fs::metadata(root().join(VDB)).unwrap().len(), st["file_bytes"].as_u64().unwrap(), "the committed VDB is not the one bake_smoke.py described");
    assert_eq!((st["settings"]["resolution_max"].as_u64(), st["frame"].as_u64()), (Some(128), Some(16)));
    // Zones at the cache's own voxel: 2 m / 128.
    let h = f(&st["domain"]["voxel"]);
    assert_eq!(h, 2.0 / 128.0);
    assert_eq!(s.scene.discretisation.zone_size, zonal_scene::ZoneSize::Cube(h));
    // The cache centres voxel i at local i h, Blender's cell i spans [i h, (i + 1) h] from the
    // domain's corner: local -h/2 and 128 h - h/2 are the domain's corners in Blender's world box.
    let bx = &st["domain"]["world_box"];
    let (lo, hi) = (vec3(&bx[0]), vec3(&bx[1]));
    let (a, b) = (m.placement.apply([-h / 2.0; 3]), m.placement.apply([128.0 * h - h / 2.0; 3]));
    for i in 0..3 {
        assert!((a[i].min(b[i]) - lo[i]).abs() < 1e-12 && (a[i].max(b[i]) - hi[i]).abs() < 1e-12, "axis {i}: {a:?} {b:?} vs {lo:?} {hi:?}");
    }
    // Smoke only: no emission, albedo 0.9, and Kt scaled so that the optical depth through the
    // thickest line of cells (Blender's column integrals of density) is 1 to 3.
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let med = &v["media"][0];
    assert!(med.get("emission").is_none(), "{med}");
    assert_eq!(f(&med["albedo"]), 0.9);
    let col = &st["max_column_density_integral_m"];
    let tau = f(&med["kt"]["scale"]) * ["x", "y", "z"].iter().map(|k| f(&col[*k])).fold(0.0, f64::max);
    assert!((1.0..=3.0).contains(&tau), "optical depth {tau}");
    // The room holds the domain: [-1.5, 1.5] x [0, 3] x [-1.5, 1.5] around [-1, 1] x [0, 2] x [-1, 1].
    assert!(lo[0] >= -1.5 && hi[0] <= 1.5 && lo[1] >= 0.0 && hi[1] <= 3.0 && lo[2] >= -1.5 && hi[2] <= 1.5, "{lo:?} {hi:?}");
}

#[test]
fn blender_smoke_128_voxelizes_every_blender_cell_inside_the_domain() {
    let st = stats();
    let (active, kept) = (&st["cells_above_clipping"], &st["cells_ge_vacuum_below"]);
    // zonal's VDB reader sees Blender's cells: the file's active voxels are the cells above the
    // domain's clipping (those Mantaflow writes), with Blender's min, max and mean.
    let mut file = zonal_media::vdb::VdbFile::open(&root().join(VDB)).unwrap_or_else(|e| panic!("{e}"));
    let g = file.read_float_grid("density").unwrap_or_else(|e| panic!("{e}")).summary();
    assert_eq!(g.active_voxels, active["count"].as_u64().unwrap());
    assert_eq!((g.min, g.max), (f(&active["density_min"]), f(&active["density_max"])));
    assert!((g.mean - f(&active["density_mean"])).abs() < 1e-12 * g.mean, "{} vs {}", g.mean, active["density_mean"]);

    let tmp = tempdir("smoke-128");
    let r = voxelize(tmp.path(), &root().join(SCENE));
    let m = &r["media"][0];
    assert_eq!(m["voxels_read"]["density"].as_u64(), active["count"].as_u64());
    let n = kept["count"].as_u64().unwrap();
    assert!(n >= 100_000, "{n} cells with density >= vacuum_below");
    assert_eq!(m["voxels_kept"].as_u64(), Some(n));
    assert_eq!(m["voxels_vacuum"].as_u64(), Some(active["count"].as_u64().unwrap() - n));
    // One zone per kept voxel (zones at the voxel size, the grid on the voxels).
    assert_eq!(r["zones"].as_u64(), Some(n));
    assert_eq!(f(&m["voxel_size"]), f(&st["domain"]["voxel"]));
    // Kt dV = scale * (sum of kept densities) * h^3.
    let h = f(&st["domain"]["voxel"]);
    let scale = f(&read_json(&root().join(SCENE))["media"][0]["kt"]["scale"]);
    let want = scale * f(&kept["density_sum"]) * h * h * h;
    for k in r["kt_integral_zones"].as_array().unwrap() {
        assert!((f(k) - want).abs() < 1e-9 * want, "{k} vs {want}");
    }
    // The kept smoke is exactly Blender's kept cells, inside the domain's world box.
    let (b, kb, dom) = (&m["bounds"], &kept["world_box"], &st["domain"]["world_box"]);
    for c in 0..2 {
        for i in 0..3 {
            assert!((f(&b[c][i]) - f(&kb[c][i])).abs() < 1e-9, "bounds {b} vs Blender's {kb}");
        }
    }
    for i in 0..3 {
        assert!(f(&b[0][i]) >= f(&dom[0][i]) && f(&b[1][i]) <= f(&dom[1][i]), "{b} outside the domain {dom}");
    }
}

#[test]
fn blender_smoke_128_dense_factors_are_refused_with_the_ways_out() {
    let tmp = tempdir("smoke-128-ff");
    let d = tmp.path();
    let r = voxelize(d, &root().join(SCENE));
    let (patches, zones) = (r["patches"].as_u64().unwrap(), r["zones"].as_u64().unwrap());
    let n = patches + zones;
    let zff = d.join("f.zff");
    let scene = root().join(SCENE);
    // Dense asked for (auto would store them hierarchically: tests/accuracy.rs runs that).
    let o = tool("zonal-formfactors", &["--scene", scene.to_str().unwrap(), "--elements", d.join("e.zel").to_str().unwrap(), "-o", zff.to_str().unwrap(), "--exchange", "dense"], "8G");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(!err.contains("panicked") && !err.contains("backtrace") && !err.contains("memory allocation"), "{err}");
    // The dense factors: n^2 f32 (one matrix: the medium is grey).
    let gb = format!("need {:.1} GB", (n * n * 4) as f64 / 1e9);
    for w in [SCENE, &format!("{patches} patches and {zones} zones"), &gb, "ZONAL_MEMORY_LIMIT=8G", "discretisation.zone_size larger", "--rows", "zonal-formfactors merge", "exchange \"hierarchical\""] {
        assert!(err.contains(w), "{w:?} missing in:\n{err}");
    }
    assert!(!zff.exists());
    // The suggested zone size fits the same budget.
    let zs: f64 = err.split("about ").nth(1).and_then(|x| x.split(' ').next()).and_then(|x| x.parse().ok()).unwrap_or_else(|| panic!("no suggestion in {err}"));
    let mut v = crate::fixtures::shipped("blender-smoke-128");
    v["discretisation"]["zone_size"] = zs.into();
    v["media"][0]["file"] = root().join(VDB).to_str().unwrap().into();
    let coarse = d.join("coarse.json");
    std::fs::write(&coarse, serde_json::to_string(&v).unwrap()).unwrap();
    let c = tmp.path().join("c");
    std::fs::create_dir(&c).unwrap();
    let r = voxelize(&c, &coarse);
    let n2 = r["patches"].as_u64().unwrap() + r["zones"].as_u64().unwrap();
    assert!(n2 * n2 * 4 <= 8_000_000_000, "zone_size {zs}: {n2} elements need {} B", n2 * n2 * 4);
}
