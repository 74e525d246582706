//! zonal-formfactors end to end: sharded (`--rows`) + `merge` equals an unsharded run exactly and
//! is "up to date" for the unsharded command, the report has the fields, a second run is
//! "up to date".

use crate::util;
use zonal_core::{DVec3, Elements, ZoneGrid, NO_VERTEX, VACUUM};

/// A closed unit box (2 x 2 patches a face, inward) filled with 2 x 2 x 2 zones of Kt 0.7.
fn box_elements() -> Elements {
    let mut e = Elements { bands: vec!["R".into(), "G".into(), "B".into()], ..Default::default() };
    let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
    for (o, eu, ev) in [(DVec3::ZERO, x, y), (z, y, x), (DVec3::ZERO, z, x), (y, x, z), (DVec3::ZERO, y, z), (x, z, y)] {
        let nrm = eu.cross(ev);
        for j in 0..2 {
            for i in 0..2 {
                let p = |a: usize, b: usize| o + eu * ((i + a) as f64 / 2.0) + ev * ((j + b) as f64 / 2.0);
                let base = e.vertices.len() as u32;
                for c in [p(0, 0), p(1, 0), p(1, 1), p(0, 1)] {
                    e.vertices.push(c.to_array());
                }
                e.patch_vertices.push([base, base + 1, base + 2, base + 3]);
                e.patch_area.push(0.25);
                e.patch_normal.push(nrm.to_array());
                e.patch_centroid.push(((p(0, 0) + p(1, 1)) * 0.5).to_array());
                e.patch_surface.push(0);
                e.patch_reflectance.extend([0.5; 3]);
                e.patch_emission.extend([0.0; 3]);
            }
        }
    }
    assert!(e.patch_vertices.iter().all(|v| v[3] != NO_VERTEX));
    let g = ZoneGrid { origin: [0.0; 3], cell: [0.5; 3], dims: [2, 2, 2] };
    e.grid = Some(g);
    e.cell_zone = vec![VACUUM; 8];
    for c in 0..8u32 {
        e.cell_zone[c as usize] = c;
        e.zone_cell.push(c);
        e.zone_kt.extend([0.7; 3]);
        e.zone_albedo.extend([0.5; 3]);
        e.zone_emission.extend([0.0; 3]);
        e.zone_volume.push(0.125);
    }
    e
}

#[test]
fn shards_merge_to_the_unsharded_factors_and_reports_are_complete() {
    let dir = util::tempdir("formfactors");
    let d = dir.path();
    let el = d.join("elements.zel");
    let scene = util::root().join("scenes/cornell-fog.json");
    // Hand-made elements; the scene gives the estimator settings, so they are stamped as its own.
    zonal_format::elements::write(&el, "test", util::elements_hash_for(&scene), &box_elements(), &[]).unwrap();
    let scene = scene.to_str().unwrap();
    let args = |out: &str, rows: Option<&str>| {
        let mut v = vec!["--scene".to_string(), scene.to_string(), "--elements".into(), "elements.zel".into(), "-o".into(), out.to_string(), "--quiet".into()];
        if let Some(r) = rows {
            v.push("--rows".into());
            v.push(r.into());
        }
        v
    };
    let run = |a: Vec<String>| util::run_ok(d, "zonal-formfactors", &a.iter().map(String::as_str).collect::<Vec<_>>());
    run(args("whole.zff", None));
    run(args("a.zff", Some("0..10")));
    run(args("b.zff", Some("10..32")));
    util::run_ok(d, "zonal-formfactors", &["merge", "-o", "merged.zff", "b.zff", "a.zff"]);
    let w = zonal_format::factors::Factors::open(&d.join("whole.zff"), None).unwrap();
    let m = zonal_format::factors::Factors::open(&d.join("merged.zff"), None).unwrap();
    assert_eq!(w.info.n(), 32);
    assert_eq!(w.info.matrices, 1);
    assert_eq!(w.g(0), m.g(0));
    assert_eq!(w.weight(0), m.weight(0));
    assert_eq!(w.escape(0), m.escape(0));
    // The merged file stands for the unsharded run: same input hash and settings, so the
    // unsharded command finds it current (and recomputes nothing).
    assert_eq!(w.artifact.meta().input_hash, m.artifact.meta().input_hash);
    assert_eq!(w.settings(), m.settings());
    assert_eq!(w.settings().unwrap()["method"], "rays");
    drop(m);
    let o = run(args("merged.zff", None));
    assert!(String::from_utf8_lossy(&o.stderr).contains("up to date"), "{}", String::from_utf8_lossy(&o.stderr));
    // Shards made with other settings (another seed) do not merge.
    let mut sc = crate::fixtures::shipped("cornell-fog");
    sc["discretisation"]["formfactors"]["seed"] = serde_json::json!(12345);
    std::fs::write(d.join("seed.json"), serde_json::to_string(&sc).unwrap()).unwrap();
    // The scene's camera paths are files beside it.
    for f in sc["camera_paths"].as_array().into_iter().flatten().filter_map(|v| v["file"].as_str()) {
        std::fs::copy(util::root().join("scenes").join(f), d.join(f)).unwrap();
    }
    util::run_ok(d, "zonal-formfactors", &["--scene", "seed.json", "--elements", "elements.zel", "-o", "c.zff", "--rows", "10..32", "--quiet"]);
    let o = util::run(d, "zonal-formfactors", &["merge", "-o", "y.zff", "a.zff", "c.zff"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("other settings"), "{}", String::from_utf8_lossy(&o.stderr));
    let rep = util::read_json(&d.join("whole.zff.report.json"));
    for k in ["method", "seconds", "rays", "rays_per_second", "grid_steps", "row_sum_defect_max", "row_sum_defect_mean", "reciprocity_defect_max_before", "reciprocity_defect_max_after", "standard_error_estimate", "matrices", "left_out"] {
        assert!(rep.get(k).is_some(), "report lacks {k}: {rep}");
    }
    assert!(rep["row_sum_defect_max"].as_f64().unwrap() < 1e-6);
    assert_eq!(rep["reciprocity_defect_max_after"].as_f64().unwrap(), 0.0);
    // Up to date the second time.
    let o = run(args("whole.zff", None));
    assert!(String::from_utf8_lossy(&o.stderr).contains("up to date"));
    // A merge of a non-shard is refused with the reason.
    let o = util::run(d, "zonal-formfactors", &["merge", "-o", "x.zff", "whole.zff"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a shard"));
}

/// Total exchange areas between the scene's surfaces (`[s * ns + t]`, SiSj summed over the
/// patches of surfaces s and t) and from the medium to each surface (VkSj summed over all zones
/// and the surface's patches), from a factors file.
fn totals(e: &Elements, path: &std::path::Path) -> (usize, Vec<f64>, Vec<f64>) {
    let f = zonal_format::factors::Factors::open(path, None).unwrap();
    let g = f.g(0);
    let (p, n) = (e.patch_count(), e.element_count());
    let ns = e.patch_surface.iter().max().map_or(0, |&s| s as usize + 1);
    let mut ss = vec![0.0; ns * ns];
    let mut vs = vec![0.0; ns];
    for i in 0..p {
        let si = e.patch_surface[i] as usize;
        for j in 0..p {
            ss[si * ns + e.patch_surface[j] as usize] += g[i * n + j] as f64;
        }
    }
    for k in p..n {
        for j in 0..p {
            vs[e.patch_surface[j] as usize] += g[k * n + j] as f64;
        }
    }
    (ns, ss, vs)
}

/// `int int exp(-kt r) cos cos / (pi r^2)` between two directly opposed unit squares at distance
/// 1: `4 int int (1-u)(1-v) exp(-kt r) / (pi r^4)`, `r^2 = u^2 + v^2 + 1`, midpoint rule on a
/// 400 x 400 grid (smooth integrand: error ~ 1e-6 relative).
fn opposed_unit_squares_with_medium(kt: f64) -> f64 {
    let n = 400;
    let mut s = 0.0;
    for i in 0..n {
        let u = (i as f64 + 0.5) / n as f64;
        for j in 0..n {
            let v = (j as f64 + 0.5) / n as f64;
            let r2 = u * u + v * v + 1.0;
            s += (1.0 - u) * (1.0 - v) * (-kt * r2.sqrt()).exp() / (std::f64::consts::PI * r2 * r2);
        }
    }
    4.0 * s / (n * n) as f64
}

/// cornell-fog through the real tools: `rays` at the scene's defaults (4096 rays an element) and
/// `hemicube` at resolution 32 (a scene copy sets it; 3072 cells a patch, 6144 a zone).
///
/// Independent check: the left and right walls (surfaces 3, 4) are opposed unit squares at
/// distance 1 in the homogeneous fog (Kt 1.5) with nothing between them: SiSj = 0.0381948. The
/// hemicube's raw patch rows (a `--rows 0..N` shard: not smoothed) give it to about 2.5e-3
/// (measured +1.0e-3 / +2.5e-3 for the two directions; bound 5e-3: aliasing ~ 0.1 / res and the
/// midpoint rule of 0.1 m patches); rays within 2e-3 (measured 4e-4).
///
/// After smoothing the hemicube's wall-to-wall factors are higher than the rays' by up to 1.1e-2
/// (opposite walls; 2e-3..5e-3 for adjacent ones), the same at res 32, 64 and 128, so not
/// aliasing. Cause: the zone rows are the seed's centre-point values, and from a zone's centre the
/// rays run further through the zone itself than from its average point (the distance to the
/// zone's boundary is a concave function of the start point): their VkSj are about 1 % low
/// (raw fog-to-wall 0.559 vs the rays' 0.565; the single cubic zone test shows -1.7 % at Kt L =
/// 0.1). The least-squares smoothing takes the patch-zone pairs mostly from the accurate patch
/// rows but must keep every zone row's sum, and the mismatch moves into the patches' SiSj. So the
/// stated agreement: wall pairs within 1.5e-2, fog-to-wall totals within 1e-2 (measured at most
/// 4.0e-3); both files conserve every row to 1e-6.
#[test]
fn hemicube_and_rays_agree_on_cornell_fog() {
    let res = 32;
    let dir = util::tempdir("formfactors-hemicube");
    let d = dir.path();
    let mut scene = crate::fixtures::shipped("cornell-fog");
    // 0.1 m patches and zones, 4096 rays per element (the tolerances below are for these).
    scene["discretisation"] = serde_json::json!({"patch_size": 0.1, "zone_size": 0.1, "formfactors": {"rays_per_element": 4096}});
    crate::fixtures::write_pretty(d, "rays.json", &scene);
    scene["discretisation"]["formfactors"] = serde_json::json!({ "method": "hemicube", "hemicube_resolution": res });
    crate::fixtures::write_pretty(d, "hemicube.json", &scene);
    std::fs::copy(util::root().join("scenes/dolly-60.json"), d.join("dolly-60.json")).unwrap();
    let src = "rays.json";
    util::run_ok(d, "zonal-voxelize", &["--scene", src, "-o", "elements.zel", "--quiet"]);
    util::run_ok(d, "zonal-formfactors", &["--scene", src, "--elements", "elements.zel", "-o", "rays.zff", "--quiet"]);
    util::run_ok(d, "zonal-formfactors", &["--scene", "hemicube.json", "--elements", "elements.zel", "-o", "hemicube.zff", "--quiet"]);
    // --method on the command line names the same method: same hash, up to date.
    let o = util::run_ok(d, "zonal-formfactors", &["--scene", "hemicube.json", "--elements", "elements.zel", "-o", "hemicube.zff", "--quiet", "--method", "hemicube"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("up to date"));
    let rep = util::read_json(&d.join("hemicube.zff.report.json"));
    assert_eq!(rep["method"], "hemicube");
    assert_eq!(rep["hemicube_resolution"], res);
    assert_eq!(rep["hemicube_cells_per_patch"], res * res + 4 * res * res / 2);
    assert_eq!(rep["cube_cells_per_zone"], 6 * res * res);
    assert!(rep["standard_error_estimate"].is_null());
    assert!(rep["row_sum_defect_max"].as_f64().unwrap() < 1e-6);
    assert_eq!(rep["reciprocity_defect_max_after"].as_f64().unwrap(), 0.0);
    let e = zonal_format::elements::read(&d.join("elements.zel"), None).unwrap().elements;
    let all = format!("0..{}", e.element_count());
    util::run_ok(d, "zonal-formfactors", &["--scene", "hemicube.json", "--elements", "elements.zel", "-o", "raw.zff", "--quiet", "--rows", &all]);
    let (ns, rs, rv) = totals(&e, &d.join("rays.zff"));
    let (_, hs, hv) = totals(&e, &d.join("hemicube.zff"));
    let (_, xs, _) = totals(&e, &d.join("raw.zff"));
    // The five walls are surfaces 0..5 (floor, ceiling, back, left, right); 5 is the light.
    assert_eq!(ns, 6);
    let exact = opposed_unit_squares_with_medium(1.5);
    assert!((opposed_unit_squares_with_medium(0.0) / 0.199825 - 1.0).abs() < 1e-5);
    for (what, v, tol) in [("hemicube raw 3->4", xs[3 * ns + 4], 5e-3), ("hemicube raw 4->3", xs[4 * ns + 3], 5e-3), ("rays", rs[3 * ns + 4], 2e-3)] {
        println!("left-right {what}: {v:.6} exact {exact:.6} ({:+.2e})", v / exact - 1.0);
        assert!((v / exact - 1.0).abs() < tol, "left-right wall {what}: {v}, exact {exact}");
    }
    for s in 0..5 {
        for t in s + 1..5 {
            let (a, b) = (rs[s * ns + t], hs[s * ns + t]);
            println!("walls {s}-{t}: rays {a:.5} hemicube {b:.5} ({:+.2e})", b / a - 1.0);
            assert!((b / a - 1.0).abs() < 1.5e-2, "walls {s}-{t}: rays {a}, hemicube {b}");
        }
        let (a, b) = (rv[s], hv[s]);
        println!("fog-wall {s}: rays {a:.5} hemicube {b:.5} ({:+.2e})", b / a - 1.0);
        assert!((b / a - 1.0).abs() < 1e-2, "fog to wall {s}: rays {a}, hemicube {b}");
    }
}

/// A closed unit box (0.5 m patches and zones: 24 patches, 8 zones) holding a homogeneous medium
/// of per-band extinction `kt` (bands R, G, B), walls of reflectance 0.5 glowing 1 W/m^2 in every
/// band, albedo 0.5; 256 rays an element.
fn banded_scene(kt: [f64; 3]) -> serde_json::Value {
    serde_json::json!({
        "bands": [{"name": "R"}, {"name": "G"}, {"name": "B"}],
        "materials": {"wall": {"reflectance": 0.5, "emission": 1.0}},
        "surfaces": [{"type": "box", "min": [0, 0, 0], "max": [1, 1, 1], "material": "wall", "facing": "inward"}],
        "media": [{"type": "homogeneous", "min": [0, 0, 0], "max": [1, 1, 1], "kt": kt, "albedo": 0.5}],
        "discretisation": {"patch_size": 0.5, "zone_size": 0.5, "formfactors": {"rays_per_element": 256}}
    })
}

/// Issue #4, one matrix per distinct Kt, through the real zonal-voxelize, zonal-formfactors and
/// zonal-solve. Kt = [8, 8, 2]: the report says `matrices: 2`, the file maps R and G to one
/// matrix and B to the other, the two matrices differ and carry their own zone weights
/// `4 Kt V` (4 and 1 m^2 for V = 0.125) while sharing the patch weights. Solving every band: R and G
/// (same matrix, same materials) give bit-identical radiosities, B's report names the other
/// matrix and its zone radiosities differ from R's by more than 1 % (measured: at least 178 %;
/// Kt L 2 against 8 changes how much of the walls' light reaches the zones; a band solved on the
/// wrong matrix would differ by 0). Kt = [8, 8, 8] (grey, though given per band):
/// `matrices: 1`, every band on matrix 0, and the report lists "one matrix per band" as left out.
#[test]
fn one_matrix_per_distinct_kt_through_the_real_tools() {
    let dir = util::tempdir("formfactors-bands");
    let d = dir.path();
    for (name, kt) in [("banded", [8.0, 8.0, 2.0]), ("grey", [8.0; 3])] {
        let sub = d.join(name);
        std::fs::create_dir_all(&sub).unwrap();
        std::fs::write(sub.join("scene.json"), serde_json::to_string_pretty(&banded_scene(kt)).unwrap()).unwrap();
        util::run_ok(&sub, "zonal-voxelize", &["--scene", "scene.json", "-o", "elements.zel", "--quiet"]);
        util::run_ok(&sub, "zonal-formfactors", &["--scene", "scene.json", "--elements", "elements.zel", "-o", "factors.zff", "--quiet"]);
        let rep = util::read_json(&sub.join("factors.zff.report.json"));
        let f = zonal_format::factors::Factors::open(&sub.join("factors.zff"), None).unwrap();
        let (n, p) = (f.n(), f.info.patches as usize);
        assert_eq!((p, n), (24, 32), "{name}: {:?}", f.info);
        let one_per_band = rep["left_out"].as_array().unwrap().iter().any(|l| l["what"] == "one matrix per band");
        if name == "grey" {
            assert_eq!(rep["matrices"], 1, "{rep}");
            assert_eq!(f.info.matrices, 1);
            assert_eq!(f.info.band_matrix, vec![0, 0, 0]);
            assert!(one_per_band, "grey: left_out lacks \"one matrix per band\": {rep}");
            continue;
        }
        assert_eq!(rep["matrices"], 2, "{rep}");
        assert_eq!(f.info.matrices, 2);
        let bm = &f.info.band_matrix;
        assert_eq!(bm.len(), 3);
        assert!(bm[0] == bm[1] && bm[2] != bm[0], "R, G share a matrix and B has its own: {bm:?}");
        assert!(!one_per_band, "two matrices, yet left_out says one serves every band: {rep}");
        let (mr, mb) = (bm[0] as usize, bm[2] as usize);
        assert_ne!(f.g(mr), f.g(mb));
        for (m, kt) in [(mr, 8.0), (mb, 2.0)] {
            let w = f.weight(m);
            assert!(w[..p].iter().all(|&a| (a - 0.25).abs() < 1e-12), "matrix {m}: patch weights {:?}", &w[..p]);
            assert!(w[p..].iter().all(|&a| (a - 4.0 * kt * 0.125).abs() < 1e-12), "matrix {m}: zone weights {:?}, want 4 Kt V = {}", &w[p..], 4.0 * kt * 0.125);
        }
        drop(f);
        let mut solved = vec![];
        for band in ["R", "G", "B"] {
            let out = format!("solution-{band}.zsol");
            util::run_ok(&sub, "zonal-solve", &["--scene", "scene.json", "--elements", "elements.zel", "--factors", "factors.zff", "--band", band, "-o", &out, "--quiet"]);
            let r = util::read_json(&sub.join(format!("{out}.report.json")));
            assert_eq!(r["factors_matrix"], if band == "B" { mb } else { mr }, "band {band}: {r}");
            solved.push(zonal_format::solution::read(&sub.join(&out), None).unwrap().radiosity);
        }
        assert_eq!(solved[0], solved[1], "R and G: same matrix and materials, same radiosities");
        let diff = (p..n).map(|i| (solved[2][i] / solved[0][i] - 1.0).abs()).fold(f64::INFINITY, f64::min);
        println!("zone radiosities B vs R: smallest relative difference {diff:.3e}; R zone 0 {:.5}, B zone 0 {:.5}", solved[0][p], solved[2][p]);
        assert!(diff > 1e-2, "B's zones should differ from R's (Kt 2 vs 8): smallest relative difference {diff:e}");
    }
}
