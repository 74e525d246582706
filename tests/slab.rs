//! The radiative-equilibrium slab: a purely scattering medium (albedo 1) of optical thickness
//! tau0 between a hot and a cold black wall. Its nondimensional flux Psi = q / (E_hot - E_cold) is
//! the classic result of Heaslet & Warming (1965), "Radiative transport and wall temperature slip
//! in an absorbing planar medium", Int. J. Heat Mass Transfer 8, 979-994 (tabulated in Modest,
//! "Radiative Heat Transfer", chapter on the one-dimensional slab). Here it is computed from the
//! 1-D integral equation, then the whole pipeline is run on a wide slab with per-axis zones.

use crate::util::{bin, elements_hash_for, root, run, run_ok, tempdir};
use serde_json::json;
use std::path::Path;
use zonal_core::special::expint;

fn e3(x: f64) -> f64 {
    expint(3, x)
}

/// Solves `a x = b` in place (Gaussian elimination with partial pivoting; `a` row-major n x n).
fn gauss(a: &mut [f64], b: &mut [f64]) {
    let n = b.len();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i * n + c].abs().total_cmp(&a[j * n + c].abs())).unwrap();
        if p != c {
            for k in 0..n {
                a.swap(c * n + k, p * n + k);
            }
            b.swap(c, p);
        }
        let d = a[c * n + c];
        for r in c + 1..n {
            let f = a[r * n + c] / d;
            if f != 0.0 {
                for k in c..n {
                    a[r * n + k] -= f * a[c * n + k];
                }
                b[r] -= f * b[c];
            }
        }
    }
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r * n + k] * b[k]).sum();
        b[r] = (b[r] - s) / a[r * n + r];
    }
}

/// Psi(tau0) at the cold wall and at the hot wall, from the layers with optical boundaries `t`
/// (t[0] = 0, t[n] = tau0): the 1-D zonal (piecewise-constant Galerkin) solution of the
/// nondimensional source function Phi = (S - E_cold) / (E_hot - E_cold),
///   Phi(tau) = 1/2 E2(tau) + 1/2 int_0^tau0 Phi(t) E1(|tau - t|) dt,
/// with every layer-layer and wall-layer integral exact in E3 (d/dx E3 = -E2, d/dx E2 = -E1), and
///   Psi = 2 E3(tau0) + 2 int_0^tau0 Phi(t) E2(tau0 - t) dt = 1 - 2 int_0^tau0 Phi(t) E2(t) dt.
fn psi_layers(t: &[f64]) -> (f64, f64) {
    let n = t.len() - 1;
    let tau0 = t[n];
    let mut a = vec![0.0; n * n];
    let mut b = vec![0.0; n];
    for i in 0..n {
        let (ai, bi) = (t[i], t[i + 1]);
        let di = bi - ai;
        b[i] = 0.5 * (e3(ai) - e3(bi));
        for j in 0..n {
            let (aj, bj) = (t[j], t[j + 1]);
            let k = if i == j {
                2.0 * (di - 0.5 + e3(di))
            } else {
                let ((a1, b1), (a2, b2)) = if i < j { ((ai, bi), (aj, bj)) } else { ((aj, bj), (ai, bi)) };
                e3(a2 - b1) - e3(a2 - a1) - e3(b2 - b1) + e3(b2 - a1)
            };
            a[i * n + j] = if i == j { di } else { 0.0 } - 0.5 * k;
        }
    }
    gauss(&mut a, &mut b);
    let cold = 2.0 * e3(tau0) + 2.0 * (0..n).map(|j| b[j] * (e3(tau0 - t[j + 1]) - e3(tau0 - t[j]))).sum::<f64>();
    let hot = 1.0 - 2.0 * (0..n).map(|j| b[j] * (e3(t[j]) - e3(t[j + 1]))).sum::<f64>();
    (cold, hot)
}

/// `n` equal layers: the 1-D zonal method.
fn psi_uniform(tau0: f64, n: usize) -> f64 {
    psi_layers(&(0..=n).map(|i| tau0 * i as f64 / n as f64).collect::<Vec<_>>()).0
}

/// The exact Psi(tau0): equal layers at n = 400 and 800, Richardson extrapolated (the error is
/// second order, 64 -> 128 layers divides it by 3.9 at tau0 = 10; the test checks that the
/// extrapolations from 200/400 and 400/800 agree to 1e-6).
fn psi_exact(tau0: f64) -> f64 {
    let (p1, p2) = (psi_uniform(tau0, 400), psi_uniform(tau0, 800));
    p2 + (p2 - p1) / 3.0
}

/// Psi(10) as [`psi_exact`] computes it (the test checks it), so the pipeline test need not solve it again.
const PSI_10: f64 = 0.116_745;

#[test]
fn exact_psi_converges_and_matches_the_literature() {
    for tau0 in [0.1, 1.0, 10.0] {
        let (p200, p400) = (psi_uniform(tau0, 200), psi_uniform(tau0, 400));
        let coarse = p400 + (p400 - p200) / 3.0;
        let p = psi_exact(tau0);
        assert!((coarse - p).abs() < 1e-6, "tau0 {tau0}: {coarse} vs {p}");
        // Energy: the flux is the same at both walls.
        let (cold, hot) = psi_layers(&(0..=400).map(|i| tau0 * i as f64 / 400.0).collect::<Vec<_>>());
        assert!((cold - hot).abs() < 1e-9, "tau0 {tau0}: cold {cold} hot {hot}");
        eprintln!(
            "tau0 {tau0}: Psi = {p:.6}; 1-D zonal at 16/32/64/128 layers: {:+.3} / {:+.3} / {:+.3} / {:+.3} %",
            100.0 * (psi_uniform(tau0, 16) / p - 1.0),
            100.0 * (psi_uniform(tau0, 32) / p - 1.0),
            100.0 * (psi_uniform(tau0, 64) / p - 1.0),
            100.0 * (psi_uniform(tau0, 128) / p - 1.0)
        );
    }
    // The tables (Heaslet & Warming; Modest): Psi(0.1) = 0.9157, Psi(1) = 0.553 to the digits
    // checked here (0.5532 as quoted in some texts is 2e-4 below the converged 0.553406).
    assert!((psi_exact(0.1) - 0.9157).abs() < 1e-4, "{}", psi_exact(0.1));
    assert!((psi_exact(1.0) - 0.553).abs() < 5e-4, "{}", psi_exact(1.0));
    // Thick slabs: Psi -> 4 / (3 (tau0 + 2 q)) with the Milne extrapolation length q = 0.7104461
    // (Chandrasekhar, "Radiative Transfer", 1950), exact up to terms exponentially small in tau0.
    let milne = 4.0 / (3.0 * (10.0 + 2.0 * 0.710_446_1));
    let p10 = psi_exact(10.0);
    assert!((p10 - milne).abs() < 1e-5 && (p10 - PSI_10).abs() < 1e-6, "Psi(10) = {p10}, Milne {milne}");
    // The 1-D zonal method needs 64 layers for 1 % at tau0 = 10 (and is 27 % high at 8).
    assert!(psi_uniform(10.0, 32) / p10 - 1.0 > 0.02 && psi_uniform(10.0, 64) / p10 - 1.0 < 0.006);
}

/// The slab scene: x in [0, L] (L = 1 m, Kt = tau0 / L, albedo 1) of width `w` in y and z, a hot
/// black wall (E = 1) at x = 0 facing +x and a cold black wall at x = L facing -x, the sides open.
fn slab_scene(dir: &Path, name: &str, w: f64, zone_size: serde_json::Value, patch_size: f64) -> String {
    let scene = json!({
        "bands": [{"name": "R"}],
        "materials": {"hot": {"reflectance": 0.0, "emission": 1.0}, "black": {"reflectance": 0.0}},
        "surfaces": [
            {"type": "quad", "name": "hot", "origin": [0, 0, 0], "edge_u": [0, w, 0], "edge_v": [0, 0, w], "material": "hot"},
            {"type": "quad", "name": "cold", "origin": [1, 0, 0], "edge_u": [0, 0, w], "edge_v": [0, w, 0], "material": "black"}],
        "media": [{"type": "homogeneous", "min": [0, 0, 0], "max": [1, w, w], "kt": 10.0, "albedo": 1.0}],
        "discretisation": {"patch_size": patch_size, "zone_size": zone_size}
    });
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_string_pretty(&scene).unwrap()).unwrap();
    p.display().to_string()
}

/// Voxelizes, estimates and solves `scene`; returns the elements and the band's solution.
fn pipeline(dir: &Path, scene: &str) -> (zonal_core::Elements, zonal_format::solution::Solution) {
    run_ok(dir, "zonal-voxelize", &["--quiet", "--scene", scene, "-o", "e.zel"]);
    run_ok(dir, "zonal-formfactors", &["--quiet", "--scene", scene, "--elements", "e.zel", "-o", "f.zff"]);
    run_ok(
        dir,
        "zonal-solve",
        &["--quiet", "--scene", scene, "--elements", "e.zel", "--factors", "f.zff", "--band", "R", "-o", "s.zsol"],
    );
    let e = zonal_format::elements::read(&dir.join("e.zel"), None).unwrap().elements;
    (e, zonal_format::solution::read(&dir.join("s.zsol"), None).unwrap())
}

/// The cold wall's irradiance at its centre patch (the cold wall is black: this is the flux q;
/// E_hot - E_cold = 1).
fn centre_flux(e: &zonal_core::Elements, sol: &zonal_format::solution::Solution, w: f64) -> f64 {
    let r = |i: usize| (e.patch_centroid[i][1] - w / 2.0).hypot(e.patch_centroid[i][2] - w / 2.0);
    let centre = (0..e.patch_count()).filter(|&i| e.patch_normal[i][0] < -0.5).min_by(|&a, &b| r(a).total_cmp(&r(b))).unwrap();
    assert!(r(centre) < 1e-9);
    sol.incident[centre]
}

#[test]
fn slab_of_optical_thickness_10_with_thin_layers_gives_the_cold_wall_flux_within_1_percent() {
    // 64 layers across the slab (the 1-D zonal bias is +0.55 %), 9 x 9 columns along it: 5184
    // zones, 162 patches, at two widths to measure what the open sides still take.
    let psi64 = psi_uniform(10.0, 64);
    let mut q = vec![];
    for w in [24.0, 32.0] {
        let d = tempdir("slab");
        let scene = slab_scene(d.path(), "slab.json", w, json!([1.0 / 64.0, w / 9.0, w / 9.0]), w / 9.0);
        let (e, sol) = pipeline(d.path(), &scene);
        assert_eq!(e.grid.unwrap().dims, [64, 9, 9]);
        let f = centre_flux(&e, &sol, w);
        eprintln!(
            "slab tau0 10, W = {w} m, zone_size [1/64, W/9, W/9]: cold-wall flux {f:.6}: {:+.2} % from Psi(10) = {PSI_10}, {:+.2} % from the 1-D zonal {psi64:.6} at 64 layers",
            100.0 * (f / PSI_10 - 1.0),
            100.0 * (f / psi64 - 1.0)
        );
        q.push(f);
    }
    // The side loss shrinks with the width (measured: -0.42 % at 24 m, -0.16 % at 32 m against
    // the 1-D zonal value): at 32 m it is below the step from 24 m.
    assert!(q[1] > q[0] && q[1] < psi64 && (q[1] - q[0]) / q[1] < 0.005, "{q:?} vs {psi64}");
    let rel = q[1] / PSI_10 - 1.0;
    assert!(rel.abs() < 0.01, "cold-wall flux {} is {:+.2} % from Heaslet & Warming's {PSI_10}", q[1], 100.0 * rel);
}

#[test]
fn per_axis_zones_keep_the_kt_integral_and_the_transmittance() {
    // A 0.8 m cube of Kt 1.25 (no scattering) between two black walls 0.8 m apart, zones of
    // [0.1, 0.2, 0.4] (8 x 4 x 2): every ray's transmittance sums Kt over cells of three sizes.
    let d = tempdir("slab-axes");
    let scene = json!({
        "bands": [{"name": "R"}],
        "materials": {"hot": {"reflectance": 0.0, "emission": 1.0}, "black": {"reflectance": 0.0}},
        "surfaces": [
            {"type": "quad", "name": "hot", "origin": [0, 0, 0], "edge_u": [0.8, 0, 0], "edge_v": [0, 0.8, 0], "material": "hot"},
            {"type": "quad", "name": "cold", "origin": [0, 0, 0.8], "edge_u": [0, 0.8, 0], "edge_v": [0.8, 0, 0], "material": "black"}],
        "media": [{"type": "homogeneous", "min": [0, 0, 0], "max": [0.8, 0.8, 0.8], "kt": 1.25, "albedo": 0.0}],
        "discretisation": {"patch_size": 0.2, "zone_size": [0.1, 0.2, 0.4], "formfactors": {"rays_per_element": 16384}}
    });
    std::fs::write(d.path().join("s.json"), scene.to_string()).unwrap();
    let (e, sol) = pipeline(d.path(), "s.json");
    let g = e.grid.unwrap();
    assert_eq!((g.dims, g.cell), ([8, 4, 2], [0.1, 0.2, 0.4]));
    let kt_dv: f64 = (0..e.zone_count()).map(|k| e.kt(k, 0) * e.zone_volume[k]).sum();
    assert!((kt_dv / (1.25 * 0.512) - 1.0).abs() < 1e-12, "{kt_dv}");
    // The direct irradiance of a cold patch [x0, x0 + 0.2] x [y0, y0 + 0.2] from the hot wall through
    // the medium: (1 / A) int_A int_hot D^2 exp(-Kt r) / (pi r^4), by Gauss-Legendre.
    let rule = zonal_formfactor::analytic::gauss_legendre(6);
    let integ = |a: f64, b: f64, f: &mut dyn FnMut(f64) -> f64| zonal_formfactor::analytic::integrate(a, b, 2, &rule, f);
    let exact = |x0: f64, y0: f64| {
        integ(x0, x0 + 0.2, &mut |x| {
            integ(y0, y0 + 0.2, &mut |y| {
                integ(0.0, 0.8, &mut |u| {
                    integ(0.0, 0.8, &mut |v| {
                        let r2 = (x - u).powi(2) + (y - v).powi(2) + 0.64;
                        0.64 * (-1.25 * r2.sqrt()).exp() / (std::f64::consts::PI * r2 * r2)
                    })
                })
            })
        }) / 0.04
    };
    // Per patch the estimate is noisy (about 1 % at 16384 rays); the wall's total is not.
    let (mut got, mut want) = (0.0, 0.0);
    for i in (0..e.patch_count()).filter(|&i| e.patch_normal[i][2] < -0.5) {
        let [cx, cy, _] = e.patch_centroid[i];
        got += sol.incident_direct[i] * e.patch_area[i];
        want += exact(cx - 0.1, cy - 0.1) * 0.04;
    }
    eprintln!(
        "direct power on the cold wall through [0.1, 0.2, 0.4] zones: {got:.6} W, exact {want:.6} W, {:+.3} %",
        100.0 * (got / want - 1.0)
    );
    assert!((got / want - 1.0).abs() < 2e-3, "{got} vs {want}");
}

#[test]
fn a_scalar_zone_size_hashes_as_before_and_bad_forms_are_refused() {
    // cornell-fog's ELEMENTS input hash, pinned so that what it covers changes only on purpose.
    // A scalar zone_size hashes as it did before zone_size could be an array (main at 48311dc:
    // b6cd080a...). It changed once since, on purpose, when `discretisation.patch_refinement`
    // entered it (elements are refined since then, so older ones must be remade).
    let fog = root().join("scenes/cornell-fog.json");
    assert_eq!(elements_hash_for(&fog).hex(), "12c752b81ac8bdf5c1c620ea8c434675f7455fe2385e6c849a815269110e4021");
    let d = tempdir("slab-hash");
    let mut v = crate::fixtures::shipped("cornell-fog");
    let z = v["discretisation"]["zone_size"].as_f64().unwrap();
    let with = |v: &mut serde_json::Value, zone: serde_json::Value, name: &str| {
        v["discretisation"]["zone_size"] = zone;
        let p = d.path().join(name);
        std::fs::write(&p, v.to_string()).unwrap();
        p
    };
    // The array form hashes differently even where it gives the same grid.
    let axes = with(&mut v, json!([z, z, z]), "axes.json");
    assert_ne!(elements_hash_for(&axes).hex(), elements_hash_for(&fog).hex());
    for (zone, want) in [
        (json!([0.1, 0.2]), "at discretisation.zone_size: expected [dx, dy, dz], three numbers (m), got 2 entries"),
        (json!([0.1, -0.2, 0.1]), "at discretisation.zone_size[1]: must be positive, got -0.2"),
        (json!([0.1, 0.0, 0.1]), "at discretisation.zone_size[1]: must be positive, got 0"),
        (json!([0.1, "a", 0.1]), "at discretisation.zone_size[1]: expected a number (m)"),
        (
            json!(true),
            "at discretisation.zone_size: invalid type: boolean true, expected a number (m, cubic zones) or [dx, dy, dz]",
        ),
    ] {
        let p = with(&mut v, zone.clone(), "bad.json");
        let o = run(d.path(), "zonal-voxelize", &["--scene", p.to_str().unwrap(), "-o", "e.zel"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{zone}: {err}");
        assert!(err.contains("bad.json") && err.contains(want) && err.lines().count() == 1, "{zone}: {err}");
        assert!(!d.path().join("e.zel").exists());
    }
}

#[test]
fn the_memory_refusal_suggests_a_per_axis_zone_size_in_the_same_form() {
    let d = tempdir("slab-memory");
    let scene = slab_scene(d.path(), "slab.json", 6.0, json!([1.0 / 16.0, 0.5, 0.5]), 0.5);
    run_ok(d.path(), "zonal-voxelize", &["--quiet", "--scene", &scene, "-o", "e.zel"]);
    let o = std::process::Command::new(bin("zonal-formfactors"))
        .args(["--scene", &scene, "--elements", "e.zel", "-o", "f.zff", "--exchange", "dense"])
        .env(zonal_cli::MEMORY_LIMIT_VAR, "1000000")
        .current_dir(d.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    // 2304 zones and 288 patches: 26.9 MB of factors, 26.9x the budget: every axis 26.9^(1/6) x 1.05
    // = 1.82x larger (rounded up to two digits), so that zones shrink the factors as N^2 = h^-6.
    assert!(
        err.contains("make discretisation.zone_size larger (about [0.12, 0.91, 0.91] m instead of [0.0625, 0.5, 0.5] fits)"),
        "{err}"
    );
    assert!(!d.path().join("f.zff").exists());
}
