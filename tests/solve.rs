//! zonal-solve end to end: the real binary on ELEMENTS and FACTORS artifacts written here (a wall
//! pair and a zone forming a closed enclosure whose solution is known exactly), on real
//! zonal-voxelize elements, then the isothermal grid and a scale change through zonal-voxelize,
//! zonal-formfactors and zonal-solve.

use crate::util::{read_json, run, run_ok, tempdir};
use std::path::Path;
use zonal_core::{Elements, ZoneGrid, NO_VERTEX};
use zonal_format::factors::{self, FactorsInfo};
use zonal_format::{elements, solution, Hasher};

/// Two unit patches and one zone (Kt = 0.5, V = 1, so 4 Kt V = 2) in a closed enclosure:
/// G_12 = 0.625, G_1z = G_2z = 0.375, G_zz = 1.25 (exact in f32). Every row sums to its weight.
fn enclosure(dir: &Path, rho: [f64; 2], om: f64, emission: [f64; 3], max_iterations: u32) {
    let scene = serde_json::json!({
        "bands": [{"name": "R"}],
        "materials": {"m": {"reflectance": 0.5}},
        "surfaces": [{"type": "quad", "origin": [0, 0, 0], "edge_u": [1, 0, 0], "edge_v": [0, 1, 0], "material": "m"}],
        "discretisation": {"solve": {"tolerance": 1e-10, "max_iterations": max_iterations}}
    });
    std::fs::write(dir.join("scene.json"), serde_json::to_string_pretty(&scene).unwrap()).unwrap();
    let e = Elements {
        bands: vec!["R".into()],
        vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
        patch_vertices: vec![[0, 1, 2, 3], [3, 2, 1, NO_VERTEX]],
        patch_area: vec![1.0, 1.0],
        patch_normal: vec![[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]],
        patch_centroid: vec![[0.5, 0.5, 0.0], [0.5, 0.5, 0.0]],
        patch_surface: vec![0, 0],
        patch_reflectance: rho.to_vec(),
        patch_emission: emission[..2].to_vec(),
        grid: Some(ZoneGrid { origin: [0.0; 3], cell: [1.0, 1.0, 1.0], dims: [1, 1, 1] }),
        zone_cell: vec![0],
        zone_kt: vec![0.5],
        zone_albedo: vec![om],
        zone_emission: vec![emission[2]],
        zone_volume: vec![1.0],
        cell_zone: vec![0],
    };
    // Hand-made elements, stamped as made from the scene file beside them.
    elements::write(&dir.join("elements.zel"), "test", crate::util::elements_hash_for(&dir.join("scene.json")), &e, &[]).unwrap();
    let info = FactorsInfo { method: "rays".into(), patches: 2, zones: 1, matrices: 1, band_matrix: vec![0], row_start: 0, row_end: 3, elements_geometry_hash: elements::geometry_hash(&e).hex() };
    let g = [0.0f32, 0.625, 0.375, 0.625, 0.0, 0.375, 0.375, 0.375, 1.25];
    factors::write(&dir.join("factors.zff"), "test", Hasher::new("factors").finish(), &["R".into()], &info, None, &g, &[1.0, 1.0, 2.0], &[0.0; 3]).unwrap();
}

const ARGS: [&str; 10] = ["--scene", "scene.json", "--elements", "elements.zel", "--factors", "factors.zff", "--band", "R", "-o", "solution-R.zsol"];

fn args(extra: &[&'static str]) -> Vec<&'static str> {
    ARGS.iter().copied().chain(extra.iter().copied()).collect()
}

#[test]
fn solve_isothermal_enclosure_with_every_method() {
    let dir = tempdir("solve");
    let d = dir.path();
    let (rho, om, eb) = ([0.999999, 0.5], 0.99, 2.5);
    enclosure(d, rho, om, [(1.0 - rho[0]) * eb, (1.0 - rho[1]) * eb, eb], 100_000);
    for m in ["cg", "gauss-seidel", "jacobi", "auto"] {
        run_ok(d, "zonal-solve", &args(&["--method", m]));
        let s = solution::read(&d.join("solution-R.zsol"), None).unwrap();
        for b in &s.radiosity {
            assert!((b - eb).abs() < 1e-6 * eb, "{m}: {:?}", s.radiosity);
        }
        let r = read_json(&d.join("solution-R.zsol.report.json"));
        for k in ["method", "iterations", "relative_residual", "seconds", "emitted_power", "absorbed_power", "escaped_power", "energy_balance_error", "eliminated", "left_out"] {
            assert!(r.get(k).is_some(), "{m}: report lacks {k}: {r}");
        }
        assert_eq!(r["method"], if m == "auto" { "cg" } else { m });
        assert!(r["relative_residual"].as_f64().unwrap() < 1e-10);
        assert!(r["energy_balance_error"].as_f64().unwrap() < 1e-6, "{r}");
        assert_eq!(r["escaped_power"].as_f64().unwrap(), 0.0);
        let csv = std::fs::read_to_string(d.join("solution-R.zsol.residuals.csv")).unwrap();
        assert!(csv.starts_with("iteration,relative_residual\n1,"), "{csv}");
        assert_eq!(csv.lines().count() as u64, r["iterations"].as_u64().unwrap() + 1);
    }
    // Nothing changed: up to date, no work.
    let o = run_ok(d, "zonal-solve", &args(&["--method", "auto"]));
    assert!(String::from_utf8_lossy(&o.stderr).contains("up to date"), "{}", String::from_utf8_lossy(&o.stderr));
    // A changed reflectance reruns.
    enclosure(d, [0.3, 0.5], om, [0.7 * eb, 0.5 * eb, eb], 100_000);
    let o = run_ok(d, "zonal-solve", &args(&[]));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("up to date"));
}

#[test]
fn solve_matches_hand_solution_and_eliminates_black_patches() {
    let dir = tempdir("solve-hand");
    let d = dir.path();
    // Patch 1 black and glowing (E = 4), patch 2 reflects 0.5, zone albedo 0.8, no other source.
    enclosure(d, [0.0, 0.5], 0.8, [4.0, 0.0, 0.0], 100_000);
    run_ok(d, "zonal-solve", &args(&[]));
    // B1 = 4; 1 B2 = 0.5 (0.625*4 + 0.375 Bz); 2 Bz = 0.8 (0.375*4 + 0.375 B2 + 1.25 Bz).
    // => B2 = 1.25 + 0.1875 Bz, Bz = 1.2 + 0.3 B2 = 1.575 + 0.05625 Bz.
    let bz = 1.575 / (1.0 - 0.05625);
    let b2 = 1.25 + 0.1875 * bz;
    let s = solution::read(&d.join("solution-R.zsol"), None).unwrap();
    for (got, want) in s.radiosity.iter().zip([4.0, b2, bz]) {
        assert!((got - want).abs() < 1e-9 * want, "{:?} vs {:?}", s.radiosity, [4.0, b2, bz]);
    }
    let r = read_json(&d.join("solution-R.zsol.report.json"));
    assert_eq!(r["eliminated"], 1);
    assert!((r["emitted_power"].as_f64().unwrap() - 4.0).abs() < 1e-12);
    assert!(r["left_out"][0]["what"].as_str().unwrap().contains("reflectance 0"), "{r}");
}

#[test]
fn solve_refuses_singular_and_reports_shortfall() {
    let dir = tempdir("solve-refuse");
    let d = dir.path();
    enclosure(d, [1.0, 1.0], 1.0, [1.0, 0.0, 0.0], 100_000);
    let o = run(d, "zonal-solve", &args(&[]));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("zonal-solve: error: band R: the system is singular: 3 elements") && err.contains("energy never leaves"), "{err}");
    assert!(!d.join("solution-R.zsol").exists());
    // Two Gauss-Seidel sweeps cannot reach 1e-10 at reflectance 0.99: exit 1, no artifact, the
    // residual reached in the message and the report.
    enclosure(d, [0.99, 0.99], 0.99, [0.01, 0.01, 1.0], 2);
    let o = run(d, "zonal-solve", &args(&["--method", "gauss-seidel"]));
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("gauss-seidel stopped after 2 iterations at relative residual") && err.contains("above the tolerance 1.0e-10"), "{err}");
    assert!(!d.join("solution-R.zsol").exists());
    let r = read_json(&d.join("solution-R.zsol.report.json"));
    assert_eq!(r["converged"], false);
    // An unknown band names the bands there are.
    let mut a = args(&[]);
    a[7] = "Q";
    let o = run(d, "zonal-solve", &a);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--band Q: the scene has no such band; its bands are R"));
    // Hierarchical factors in the unreleased layout before parts (no `share_depth`) are refused,
    // naming the file and the stage to rerun, not read.
    let info = FactorsInfo { method: "rays".into(), patches: 2, zones: 1, matrices: 1, band_matrix: vec![0], row_start: 0, row_end: 3, elements_geometry_hash: "g".into() };
    let mut v = serde_json::to_value(&info).unwrap();
    let hier = serde_json::json!({"nodes": 5, "blocks": 0, "members": 0, "unit": [1.0], "link_ratio": 0.5, "link_tolerance": 0.1, "cluster_cone_deg": 30.0});
    v.as_object_mut().unwrap().insert("hierarchy".into(), hier);
    let mut w = zonal_format::ArtifactWriter::new(zonal_format::Kind::Factors, "test", Hasher::new("factors").finish(), &["R".into()]);
    w.info(v);
    w.section("weight", &[1, 3], zonal_format::container::Data::F64(&[1.0, 1.0, 2.0])).section("escape", &[1, 3], zonal_format::container::Data::F64(&[0.0; 3]));
    w.write(&d.join("factors.zff")).unwrap();
    let o = run(d, "zonal-solve", &args(&[]));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("factors.zff: FACTORS artifact in an unreleased earlier layout (info.hierarchy has no share_depth") && err.contains("rerun zonal-formfactors (make formfactors)"), "{err}");
}

/// Real ELEMENTS from zonal-voxelize (a closed box holding a medium, isothermal sources), with
/// exchange areas made here: a symmetric kernel scaled (symmetric Sinkhorn) so that every row
/// sums to the element's own `A_i` or `4 Kt V`, rounded to f32. zonal-solve must accept them
/// (its weight check compares with the elements), restore the f32 rows and give B = Eb to 1e-6
/// at reflectance = albedo = 0.999999.
#[test]
fn solve_on_voxelized_elements_gives_eb() {
    let dir = tempdir("solve-voxelized");
    let d = dir.path();
    let (rho, om, eb) = (0.999999, 0.999999, 1.5);
    let scene = serde_json::json!({
        "bands": [{"name": "R"}, {"name": "G"}],
        "materials": {"wall": {"reflectance": rho, "emission": (1.0 - rho) * eb}},
        "surfaces": [{"type": "box", "min": [0, 0, 0], "max": [2, 2, 2], "material": "wall", "facing": "inward"}],
        "media": [{"type": "homogeneous", "min": [0, 0, 0], "max": [2, 2, 2], "kt": [0.7, 3.0], "albedo": om, "emission": eb}],
        "discretisation": {"patch_size": 1.0, "zone_size": 1.0}
    });
    std::fs::write(d.join("scene.json"), serde_json::to_string_pretty(&scene).unwrap()).unwrap();
    run_ok(d, "zonal-voxelize", &["--scene", "scene.json", "-o", "elements.zel", "--quiet"]);
    let ef = elements::read(&d.join("elements.zel"), None).unwrap();
    let e = &ef.elements;
    let (n, p) = (e.element_count(), e.patch_count());
    assert!(p == 24 && n == 32, "{p} patches, {n} elements");
    // Two bands of different Kt: two matrices.
    let centre = |i: usize| if i < p { e.patch_centroid[i] } else { e.grid.unwrap().cell_center(e.zone_cell[i - p]).to_array() };
    let mut g = vec![];
    let mut weight = vec![];
    for b in 0..2 {
        let w: Vec<f64> = (0..n).map(|i| e.weight(i, b)).collect();
        let kernel = |i: usize, j: usize| {
            if i < p && j < p && (i == j || e.patch_normal[i] == e.patch_normal[j]) {
                return 0.0; // coplanar patches exchange nothing
            }
            let (a, c) = (centre(i), centre(j));
            let r2: f64 = (0..3).map(|k| (a[k] - c[k]).powi(2)).sum();
            1.0 / (1.0 + r2)
        };
        let mut x = vec![1.0f64; n];
        for _ in 0..5000 {
            for i in 0..n {
                let kx: f64 = (0..n).map(|j| kernel(i, j) * x[j]).sum();
                x[i] = (x[i] * w[i] / kx).sqrt();
            }
        }
        for i in 0..n {
            let row: Vec<f64> = (0..n).map(|j| x[i] * kernel(i, j) * x[j]).collect();
            let sum: f64 = row.iter().sum();
            assert!((sum - w[i]).abs() < 1e-9 * w[i], "Sinkhorn did not converge: row {i} {sum} vs {}", w[i]);
            g.extend(row.iter().map(|&v| v as f32));
        }
        weight.extend(w);
    }
    let info = FactorsInfo { method: "rays".into(), patches: p as u64, zones: (n - p) as u64, matrices: 2, band_matrix: vec![0, 1], row_start: 0, row_end: n as u64, elements_geometry_hash: ef.info.geometry_hash.clone() };
    factors::write(&d.join("factors.zff"), "test", Hasher::new("factors").finish(), &e.bands, &info, None, &g, &weight, &vec![0.0; 2 * n]).unwrap();
    for band in ["R", "G"] {
        let out = format!("solution-{band}.zsol");
        run_ok(d, "zonal-solve", &["--scene", "scene.json", "--elements", "elements.zel", "--factors", "factors.zff", "--band", band, "-o", &out, "--quiet"]);
        let s = solution::read(&d.join(&out), None).unwrap();
        let err = s.radiosity.iter().map(|b| (b - eb).abs() / eb).fold(0.0, f64::max);
        assert!(err < 1e-6, "band {band}: max |B - Eb| / Eb = {err:.2e}");
        let r = read_json(&d.join(format!("{out}.report.json")));
        assert_eq!(r["summation_restored"], true);
        assert_eq!(r["factors_matrix"], if band == "R" { 0 } else { 1 });
    }
}

/// Runs zonal-stability (1024 rays an element) into `d/out` with `extra` flags and returns the
/// CSV's rows, after checking its header, that it holds `cases` rows and that the summary line
/// counts every case within 1e-6.
fn stability_grid(d: &Path, out: &str, extra: &[&str], cases: usize) -> Vec<Vec<String>> {
    let bin_dir = crate::util::bin("zonal-solve").parent().unwrap().to_path_buf();
    let mut a = vec!["--out", out, "--bin-dir", bin_dir.to_str().unwrap(), "--rays", "1024"];
    a.extend_from_slice(extra);
    let o = run(d, "zonal-stability", &a);
    let (stdout, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "zonal-stability {extra:?} failed ({}):\n{stdout}\n{err}", o.status);
    let csv = std::fs::read_to_string(d.join(out).join("stability.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("case,reflectance,albedo,kt_l,method,iterations,relative_residual,max_rel_error,energy_balance_error,summation_defect,passed"));
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
    assert_eq!(rows.len(), cases, "{extra:?}: {csv}");
    assert!(stdout.contains(&format!("{cases} of {cases} cases within 1e-6")), "{stdout}");
    rows
}

/// Every row solved by `method` to B = Eb within 1e-6 relative, and its factors conserve on
/// their own: `summation_defect` (zonal-solve's report; `Outcome::summation_defect`) is the
/// largest `|sum_j G_ij + escape_i - W_i| / W_i` over the rows of the factors file as stored
/// (f32 entries summed in f64, self terms as the estimator wrote them), measured *before* the
/// solver replaces the self terms by the value conservation implies. That restoration accepts
/// rows off by up to 1e-3 and then gives B = Eb regardless, so only this column shows an
/// estimator that loses (or makes) energy. The rays estimator conserves every row by
/// construction and the smoothing keeps the row sums, so f32 storage alone leaves a few 1e-8 (measured 1.7e-8 .. 4.6e-8 over the five Kt L at 1024 rays),
/// so it must be below 1e-6.
fn check_rows(rows: &[Vec<String>], method: &str) {
    for r in rows {
        let (err, defect): (f64, f64) = (r[7].parse().unwrap(), r[9].parse().unwrap());
        assert_eq!(r[4], method, "{r:?}");
        assert!(err <= 1e-6 && r[10] == "true", "{method}: max |B - Eb| / Eb {err:e}: {r:?}");
        assert!(defect < 1e-6, "{method}: stored factor rows miss conservation by {defect:e} of their weight: {r:?}");
    }
    // Not all eliminated (reflectance = albedo = 0 needs no iteration): the method really ran.
    assert!(rows.iter().any(|r| r[5].parse::<u64>().unwrap() > 0), "{method}: no case iterated: {rows:?}");
}

/// `make stability`'s grid through the real zonal-voxelize, zonal-formfactors and zonal-solve:
/// every reflectance x albedo in {0, 0.5, 0.99, 0.999999} and Kt L in {1e-6, 1e-2, 1, 1e2, 1e4},
/// B = Eb to 1e-6 relative (zonal-stability exits 1 otherwise), and the CSV holds all 80 cases
/// (`auto`, which is CG on these symmetric factors). Then the iterative methods on the non-stiff
/// part: Gauss-Seidel at reflectance and albedo {0, 0.5} and every Kt L (20 cases), Jacobi at
/// reflectance 0.5, albedo {0, 0.5}, Kt L {1e-2, 1, 1e2} (6 cases), also to 1e-6. Every case's
/// stored factors must conserve to 1e-6 before restoration ([`check_rows`]).
#[test]
fn stability_grid_through_the_real_tools() {
    let dir = tempdir("stability");
    let d = dir.path();
    let rows = stability_grid(d, "grid", &[], 80);
    check_rows(&rows, "cg");
    let rows = stability_grid(d, "grid-gs", &["--method", "gauss-seidel", "--reflectance", "0,0.5", "--albedo", "0,0.5"], 20);
    check_rows(&rows, "gauss-seidel");
    let rows = stability_grid(d, "grid-jacobi", &["--method", "jacobi", "--reflectance", "0.5", "--albedo", "0,0.5", "--kt-l", "1e-2,1,1e2"], 6);
    check_rows(&rows, "jacobi");
}

/// The whole scene scaled by 1e-3 and 1e3 (geometry by s, Kt by 1/s) through the real tools: B is
/// unchanged. The estimator samples in parametric coordinates with a fixed seed, so its factors
/// scale as s^2 up to rounding; 1e-6 allows for f32 storage at R = 0.9 (6e-8 x 1/(1 - R)).
#[test]
fn scale_through_the_real_tools_leaves_b_unchanged() {
    let dir = tempdir("solve-scale");
    let d = dir.path();
    let mut solutions = vec![];
    for (k, s) in [1.0, 1e-3, 1e3].into_iter().enumerate() {
        let scene = serde_json::json!({
            "bands": [{"name": "R"}],
            "materials": {"wall": {"reflectance": 0.9}, "lamp": {"reflectance": 0.0, "emission": 10.0}},
            "surfaces": [
                {"type": "box", "min": [0, 0, 0], "max": [s, s, s], "material": "wall", "facing": "inward", "omit": ["+z"]},
                {"type": "quad", "origin": [0.25 * s, 0.999 * s, 0.25 * s], "edge_u": [0.5 * s, 0, 0], "edge_v": [0, 0, 0.5 * s], "material": "lamp"}
            ],
            "media": [{"type": "homogeneous", "min": [0, 0, 0], "max": [s, s, s], "kt": 1.5 / s, "albedo": 0.9}],
            "discretisation": {"patch_size": 0.5 * s, "zone_size": 0.5 * s, "vacuum_kt": 1e-6 / s, "formfactors": {"rays_per_element": 1024}}
        });
        let sub = d.join(format!("s{k}"));
        std::fs::create_dir_all(&sub).unwrap();
        std::fs::write(sub.join("scene.json"), serde_json::to_string_pretty(&scene).unwrap()).unwrap();
        run_ok(&sub, "zonal-voxelize", &["--scene", "scene.json", "-o", "elements.zel", "--quiet"]);
        let o = run(&sub, "zonal-formfactors", &["--scene", "scene.json", "--elements", "elements.zel", "-o", "factors.zff", "--quiet"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "zonal-formfactors: {err}");
        run_ok(&sub, "zonal-solve", &["--scene", "scene.json", "--elements", "elements.zel", "--factors", "factors.zff", "--band", "R", "-o", "solution-R.zsol", "--quiet"]);
        solutions.push(solution::read(&sub.join("solution-R.zsol"), None).unwrap().radiosity);
    }
    let scale = solutions[0].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (k, s) in solutions.iter().enumerate().skip(1) {
        let d = s.iter().zip(&solutions[0]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / scale;
        assert!(d < 1e-6, "scale #{k}: B differs by {d:.2e} of the largest radiosity");
    }
}
