//! The exact-solution suite through the real tools, against closed forms: analytic view factors
//! (Howell's parallel squares), the isothermal enclosure, the slab emissivity 1 - 2 E3(tau), an
//! emitting box seen head on. Each case runs zonal-voxelize, zonal-formfactors, zonal-solve and
//! zonal-render as separate processes, and the reference tracer (zonal-reference) on the same
//! elements; and zonal-study --quick runs once. Every tolerance is derived in its test: 4
//! standard errors of the estimator (binomial or exact per-ray variance for the rays estimator,
//! the reference's own reported standard errors), plus a stated bias bound of the set-up.

use crate::util::{read_json, run_ok, tempdir};
use std::path::Path;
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

// ---------------------------------------------------------------------------------------------
// The zonal pipeline itself against closed forms: every case below runs zonal-voxelize,
// zonal-formfactors (rays), zonal-solve and zonal-render as separate processes.

/// Runs the four stages on the scene at `scene` in `dir` (outputs `elements.zel`, `factors.zff`,
/// `solution-<band>.zsol`, `images/`); returns the elements and one radiosity vector per band.
fn pipeline(dir: &Path, scene: &str, bands: &[&str]) -> (zonal_core::Elements, Vec<Vec<f64>>) {
    pipeline_with(dir, scene, bands, &[])
}

/// [`pipeline`] with extra zonal-formfactors flags (e.g. `--method hemicube`).
fn pipeline_with(dir: &Path, scene: &str, bands: &[&str], ff_flags: &[&str]) -> (zonal_core::Elements, Vec<Vec<f64>>) {
    run_ok(dir, "zonal-voxelize", &["--scene", scene, "-o", "elements.zel", "--quiet"]);
    let mut ff = vec!["--scene", scene, "--elements", "elements.zel", "-o", "factors.zff", "--quiet"];
    ff.extend_from_slice(ff_flags);
    run_ok(dir, "zonal-formfactors", &ff);
    let mut b = vec![];
    for band in bands {
        let out = format!("solution-{band}.zsol");
        run_ok(dir, "zonal-solve", &["--scene", scene, "--elements", "elements.zel", "--factors", "factors.zff", "--band", band, "-o", &out, "--quiet"]);
        b.push(zonal_format::solution::read(&dir.join(&out), None).unwrap().radiosity);
    }
    run_ok(dir, "zonal-bake", &["--scene", scene, "--elements", "elements.zel", "-o", "bake.zbk", "--quiet"]);
    run_ok(dir, "zonal-render", &["--scene", scene, "--elements", "elements.zel", "--solutions", ".", "--images", "images", "--report", "images/render.report.json", "--quiet"]);
    let e = zonal_format::elements::read(&dir.join("elements.zel"), None).unwrap().elements;
    (e, b)
}

/// The channel `band` of frame 0 of `view` in `images`.
fn image(dir: &Path, images: &str, view: &str, band: &str) -> Vec<f32> {
    let (_, _, ch) = zonal_image::files::read_exr(&dir.join(images).join(view).join("0000.exr")).unwrap();
    ch.into_iter().find(|(n, _)| n == band).unwrap_or_else(|| panic!("no channel {band}")).1
}

/// Howell's catalogue C-11: view factor between two directly opposed, parallel, equal rectangles
/// a x b at distance c.
fn parallel_rectangles(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let (x2, y2) = (x * x, y * y);
    2.0 / (PI * x * y)
        * ((((1.0 + x2) * (1.0 + y2)) / (1.0 + x2 + y2)).sqrt().ln() + x * (1.0 + y2).sqrt() * (x / (1.0 + y2).sqrt()).atan()
            + y * (1.0 + x2).sqrt() * (y / (1.0 + x2).sqrt()).atan()
            - x * x.atan()
            - y * y.atan())
}

#[test]
fn parallel_rectangles_formula_is_howells() {
    // Howell's table: unit squares at unit distance, 0.1998 (0.199825 to six digits).
    assert!((parallel_rectangles(1.0, 1.0, 1.0) - 0.199825).abs() < 5e-7);
}

/// Two unit squares 1 apart: the emitter (E, black) at y = 1 facing down, the receiver
/// (reflectance `RHO`) at y = 0 facing up, in vacuum; `n` rays per element.
fn two_squares(dir: &Path, rays: u32) -> String {
    let scene = json!({
        "bands": [{"name": "R"}],
        "materials": {"emitter": {"reflectance": 0.0, "emission": SQ_E}, "receiver": {"reflectance": SQ_RHO}},
        "surfaces": [
            {"type": "quad", "name": "receiver", "origin": [0, 0, 0], "edge_u": [0, 0, 1], "edge_v": [1, 0, 0], "material": "receiver"},
            {"type": "quad", "name": "emitter", "origin": [0, 1, 0], "edge_u": [1, 0, 0], "edge_v": [0, 0, 1], "material": "emitter"}],
        "discretisation": {"patch_size": 1.0, "formfactors": {"rays_per_element": rays}, "render": {"mode": "hybrid", "light_samples": 1024}},
        // Between the planes, looking down at the receiver's middle from the side, 4 x 4 pixels
        // of 2 degrees: every pixel sees the receiver.
        "cameras": [{"name": "side", "eye": [0.5, 0.5, 3.0], "look_at": [0.5, 0.0, 0.5], "vfov_deg": 2.0, "width": 4, "height": 4}]
    });
    write(dir, "squares.json", &scene)
}
const SQ_E: f64 = 2.0;
const SQ_RHO: f64 = 0.5;

#[test]
fn analytic_view_factor_through_the_pipeline() {
    // The receiver's radiosity is B = rho H with H = E F (the emitter is black, so nothing comes
    // back; the receiver sees no other surface). F = 0.199825.
    // Tolerance: the receiver's row of F is the mean of N = 2^18 Bernoulli(F) hits from its own
    // cosine-distributed rays, standard error sqrt(F (1 - F) / N) = 7.8e-4 for independent rays
    // (the emitter's row is an independent estimate of the same number: the variance-weighted
    // smoothing of the two has no larger error; stratification only lowers it): 4 sigma.
    let d = tempdir("study-squares");
    let rays = 1u32 << 18;
    let s = two_squares(d.path(), rays);
    let (e, b) = pipeline(d.path(), &s, &["R"]);
    assert_eq!(e.patch_count(), 2);
    assert_eq!(e.zone_count(), 0);
    let f = parallel_rectangles(1.0, 1.0, 1.0);
    let sigma = (f * (1.0 - f) / rays as f64).sqrt();
    let r = (0..2).find(|&i| e.patch_normal[i][1] > 0.5).unwrap();
    let h = b[0][r] / SQ_RHO;
    eprintln!("view factor: F = {} want {f} (4 sigma = {})", h / SQ_E, 4.0 * sigma);
    assert!((h / SQ_E - f).abs() < 4.0 * sigma, "F from the solved receiver: {} want {f} +- {}", h / SQ_E, 4.0 * sigma);
    assert_eq!(b[0][1 - r], SQ_E, "the black emitter's radiosity is its emission");
    // The hybrid render shows the receiver's exact direct light at each sample point,
    // rho E F(x) / pi with F the closed-form point-to-square view factor, averaged over the
    // pixel's 2 x 2 samples. Tolerance: 4 x 1024 Owen-scrambled light samples per pixel on a
    // smooth integrand, 1e-4 relative (measured 2e-4 at 4 x 256; f32 pixels 1e-7).
    let cam = zonal_image::camera::PinholeCamera::new(&zonal_scene::Camera { name: "side".into(), eye: [0.5, 0.5, 3.0], look_at: [0.5, 0.0, 0.5], up: [0.0, 1.0, 0.0], vfov_deg: 2.0, width: 4, height: 4 }).unwrap();
    for (i, px) in image(d.path(), "images", "side", "R").iter().enumerate() {
        let mut want = 0.0;
        for (a, bb) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let (u, v) = cam.sample_uv(i as u32 % 4, i as u32 / 4, a, bb, 2);
            let ray = cam.ray(u, v);
            let x = ray.at(-ray.origin.y / ray.dir.y);
            // The emitter spans x, z in [0, 1] at height 1 above the receiver's point.
            want += SQ_RHO * SQ_E * zonal_formfactor::analytic::point_to_parallel_rectangle(-x.x, 1.0 - x.x, -x.z, 1.0 - x.z, 1.0) / PI / 4.0;
        }
        assert!((*px as f64 / want - 1.0).abs() < 1e-4, "pixel {i}: {px}, want {want}");
    }
}

#[test]
fn reference_analytic_view_factor() {
    // The reference tracer on the same elements: B_receiver = rho E F within 4 of its own
    // standard errors.
    let d = tempdir("study-squares-ref");
    let s = two_squares(d.path(), 64);
    run_ok(d.path(), "zonal-voxelize", &["--scene", &s, "-o", "elements.zel", "--quiet"]);
    run_ok(d.path(), "zonal-reference", &["--scene", &s, "--elements", "elements.zel", "--images", "ref", "--spp", "2", "--no-images", "--radiosity", "rad.json", "--radiosity-samples", "20000", "--quiet"]);
    let f = parallel_rectangles(1.0, 1.0, 1.0);
    let rad = read_json(&d.path().join("rad.json"));
    let e = zonal_format::elements::read(&d.path().join("elements.zel"), None).unwrap().elements;
    let r = (0..2).find(|&i| e.patch_normal[i][1] > 0.5).unwrap();
    let el = &rad["elements"][r];
    let (b, se) = (el["radiosity"][0].as_f64().unwrap(), el["stderr"][0].as_f64().unwrap());
    assert!(se > 0.0 && se < 0.01 * b, "{el}");
    eprintln!("reference view factor: B = {b} +- {se}, want {}", SQ_RHO * SQ_E * f);
    assert!((b - SQ_RHO * SQ_E * f).abs() < 4.0 * se, "B = {b} +- {se}, want {}", SQ_RHO * SQ_E * f);
}

#[test]
fn isothermal_enclosure_through_all_four_tools() {
    // A closed room (reflectance 0.6 emitting 0.4 Eb) filled with 4 x 4 x 4 zones of Kt 2,
    // albedo 0.7 emitting Eb: B = Eb for every patch and zone whatever the factors' noise (the
    // rows sum exactly, docs/model.md 3), and every pixel of a camera inside shows Eb / pi. Tolerances:
    // 1e-6 relative for the solve (its convergence criterion is far tighter), 1e-5 for pixels
    // (f32 storage and f32 interpolation weights). Both form-factor estimators (the hemicube's
    // self terms come from the summation rule, so its rows sum exactly too).
    for method in ["rays", "hemicube"] {
        let d = tempdir("study-iso-pipeline");
        let eb = 3.0;
        let scene = json!({
            "bands": [{"name": "R"}, {"name": "G"}],
            "materials": {"wall": {"reflectance": [0.6, 0.9], "emission": [0.4 * eb, 0.1 * eb]}},
            "surfaces": [{"type": "box", "min": [0, 0, 0], "max": [1, 1, 1], "material": "wall", "facing": "inward"}],
            "media": [{"type": "homogeneous", "min": [0, 0, 0], "max": [1, 1, 1], "kt": 2.0, "albedo": [0.7, 0.95], "emission": eb}],
            // The zonal solution's exactness is shown by the modes that display it as solved;
            // the hybrid mode's (direct light exact, the rest from the solve) follows below.
            "discretisation": {"patch_size": 0.25, "zone_size": 0.25, "formfactors": {"rays_per_element": 256, "hemicube_resolution": 32}, "render": {"mode": "smooth"}},
            "cameras": [{"name": "in", "eye": [0.5, 0.5, 0.9], "look_at": [0.3, 0.4, 0.0], "vfov_deg": 70, "width": 12, "height": 10}]
        });
        let s = write(d.path(), "iso.json", &scene);
        let (e, b) = pipeline_with(d.path(), &s, &["R", "G"], &["--method", method]);
        assert_eq!((e.patch_count(), e.zone_count()), (96, 64));
        for (band, bb) in b.iter().enumerate() {
            for (i, x) in bb.iter().enumerate() {
                assert!((x / eb - 1.0).abs() < 1e-6, "{method} band {band} element {i}: B = {x}, want {eb}");
            }
            let img = image(d.path(), "images", "in", ["R", "G"][band]);
            assert_eq!(img.len(), 120);
            for (i, px) in img.iter().enumerate() {
                assert!((*px as f64 * PI / eb - 1.0).abs() < 1e-5, "{method} band {band} pixel {i}: {px}, want {}", eb / PI);
            }
        }
    }
}

/// A slab z in [0, SLAB_D] of width SLAB_W (zones of SLAB_D, one layer), non-scattering, Kt =
/// tau / SLAB_D, emitting Eb = 1, between a black floor (z = 0, facing +z) and a ceiling (z = d,
/// facing -z) of reflectance SLAB_RHO; 5 x 5 patches a wall, so one sits at the centre.
fn slab(dir: &Path, tau: f64, rays: u32) -> String {
    let (w, dd) = (SLAB_W, SLAB_D);
    let scene = json!({
        "bands": [{"name": "R"}],
        "materials": {"black": {"reflectance": 0.0}, "ceiling": {"reflectance": SLAB_RHO}},
        "surfaces": [
            {"type": "quad", "name": "floor", "origin": [-w / 2.0, -w / 2.0, 0.0], "edge_u": [w, 0, 0], "edge_v": [0, w, 0], "material": "black"},
            {"type": "quad", "name": "ceiling", "origin": [-w / 2.0, -w / 2.0, dd], "edge_u": [0, w, 0], "edge_v": [w, 0, 0], "material": "ceiling"}],
        "media": [{"type": "homogeneous", "min": [-w / 2.0, -w / 2.0, 0.0], "max": [w / 2.0, w / 2.0, dd], "kt": tau / dd, "albedo": 0.0, "emission": 1.0}],
        "discretisation": {"patch_size": w / 5.0, "zone_size": dd, "formfactors": {"rays_per_element": rays}},
        "cameras": [{"name": "up", "eye": [0, 0, 0.5 * dd], "look_at": [0, 0, dd], "up": [0, 1, 0], "vfov_deg": 1.0, "width": 1, "height": 1}]
    });
    write(dir, &format!("slab-{tau}.json"), &scene)
}
const SLAB_W: f64 = 2.0;
const SLAB_D: f64 = 0.1;
const SLAB_RHO: f64 = 0.5;

/// The exponential integral `E3(x) = int_0^1 mu exp(-x / mu) dmu` by Simpson's rule on 20000
/// intervals (the integrand is smooth on [0, 1], all its derivatives vanish at 0): an independent
/// evaluation of what zonal-mc's `closed::expint` computes by series and continued fraction.
fn e3(x: f64) -> f64 {
    let n = 20_000;
    let h = 1.0 / n as f64;
    let f = |m: f64| if m <= 0.0 { 0.0 } else { m * (-x / m).exp() };
    let s: f64 = (0..=n).map(|i| f(i as f64 * h) * if i == 0 || i == n { 1.0 } else if i % 2 == 1 { 4.0 } else { 2.0 }).sum();
    s * h / 3.0
}

#[test]
fn e3_matches_abramowitz_and_stegun() {
    // Table 5.1: E3(0.5) = 0.2216043643, E3(1) = 0.1096919670, E3(2) = 0.0301333807; E3(0) = 1/2.
    for (x, want) in [(0.0, 0.5), (0.5, 0.221_604_364_3), (1.0, 0.109_691_967_0), (2.0, 0.030_133_380_7)] {
        assert!((e3(x) - want).abs() < 1e-9, "E3({x}) = {}", e3(x));
    }
}

/// Cosine-weighted mean and variance of `1 - exp(-tau / mu)` over the hemisphere: the flux one
/// ray of the ceiling's row carries into the slab. Mean `1 - 2 E3(tau)`, second moment
/// `1 - 4 E3(tau) + 2 E3(2 tau)`.
fn slab_ray_moments(tau: f64) -> (f64, f64) {
    let m = 1.0 - 2.0 * e3(tau);
    (m, 1.0 - 4.0 * e3(tau) + 2.0 * e3(2.0 * tau) - m * m)
}

/// The finite width's bias bound on the centre patch's H / Eb: directions that leave the slab
/// through its side before the floor still cross at least R = W / 2 - patch / 2 of medium
/// horizontally, and they are the cosine-weighted share `1 / (1 + (R / d)^2)` of directions, so
/// the infinite slab's extra contribution is at most `exp(-Kt R) / (1 + (R / d)^2)`.
fn slab_width_bias(tau: f64) -> f64 {
    let r = SLAB_W / 2.0 - SLAB_W / 10.0;
    (-(tau / SLAB_D) * r).exp() / (1.0 + (r / SLAB_D).powi(2))
}

fn centre_patch(e: &zonal_core::Elements) -> usize {
    (0..e.patch_count()).find(|&i| e.patch_normal[i][2] < -0.5 && e.patch_centroid[i][0].abs() < 1e-9 && e.patch_centroid[i][1].abs() < 1e-9).expect("a ceiling patch at the centre")
}

#[test]
fn slab_emissivity_through_the_pipeline() {
    // B_centre = rho H, H / Eb = 1 - 2 E3(tau) for the infinite slab (zones are non-scattering,
    // so B_zone = Eb exactly, and the ceiling sees only the slab and the black floor).
    // Tolerance: 4 standard errors of the centre patch's own row, sd / sqrt(N) with the exact
    // per-ray sd (slab_ray_moments), plus the width bias bound.
    let rays = 1u32 << 14;
    for tau in [0.3, 1.0, 3.0] {
        let d = tempdir("study-slab");
        let s = slab(d.path(), tau, rays);
        let (e, b) = pipeline(d.path(), &s, &["R"]);
        assert_eq!((e.patch_count(), e.zone_count()), (50, 400));
        let c = centre_patch(&e);
        let (want, var) = slab_ray_moments(tau);
        let tol = 4.0 * (var / rays as f64).sqrt() + slab_width_bias(tau);
        let got = b[0][c] / SLAB_RHO;
        eprintln!("slab tau {tau}: H/Eb = {got} want {want} tol {tol} (bias bound {})", slab_width_bias(tau));
        assert!((got - want).abs() < tol, "tau {tau}: H/Eb = {got}, want {want} +- {tol}");
        for (k, x) in b[0][e.patch_count()..].iter().enumerate() {
            assert!((x - 1.0).abs() < 1e-12, "zone {k}: B = {x}, want Eb = 1");
        }
    }
}

#[test]
fn reference_slab_emissivity() {
    // The reference tracer's estimate of the same patch's radiosity (one element, 1e5 paths):
    // 4 of its standard errors plus the same width bias bound.
    for tau in [0.3, 3.0] {
        let d = tempdir("study-slab-ref");
        let s = slab(d.path(), tau, 64);
        run_ok(d.path(), "zonal-voxelize", &["--scene", &s, "-o", "elements.zel", "--quiet"]);
        let e = zonal_format::elements::read(&d.path().join("elements.zel"), None).unwrap().elements;
        let c = centre_patch(&e);
        let sel = c.to_string();
        run_ok(d.path(), "zonal-reference", &["--scene", &s, "--elements", "elements.zel", "--images", "ref", "--spp", "2", "--no-images", "--radiosity", "rad.json", "--radiosity-samples", "100000", "--radiosity-elements", &sel, "--quiet"]);
        let rad = read_json(&d.path().join("rad.json"));
        let el = rad["elements"].as_array().unwrap().iter().find(|x| x["element"] == json!(c)).unwrap_or_else(|| panic!("{rad}"));
        let (b, se) = (el["radiosity"][0].as_f64().unwrap() / SLAB_RHO, el["stderr"][0].as_f64().unwrap() / SLAB_RHO);
        let want = 1.0 - 2.0 * e3(tau);
        eprintln!("reference slab tau {tau}: H/Eb = {b} +- {se}, want {want}");
        assert!(se > 0.0 && se < 0.005 * want, "{el}");
        assert!((b - want).abs() < 4.0 * se + slab_width_bias(tau), "tau {tau}: H/Eb = {b} +- {se}, want {want}");
    }
}

#[test]
fn emitting_box_seen_head_on_through_the_pipeline() {
    // The box of reference_emitting_box_seen_head_on through the four stages, flat and smooth:
    // non-scattering zones have B = E exactly and the render's segment integral is exact for
    // constant B (docs/model.md 4), so L = (E/pi)(1 - exp(-Kt)) to the pixel-footprint bias (1e-5,
    // see that test) and f32 (1e-6 relative).
    for mode in ["flat", "smooth"] {
        let d = tempdir("study-box-pipeline");
        let scene = json!({
            "bands": [{"name": "R"}],
            "materials": {"black": {"reflectance": 0.0}},
            "surfaces": [{"type": "quad", "origin": [-5, -5, -10], "edge_u": [10, 0, 0], "edge_v": [0, 10, 0], "material": "black"}],
            "media": [{"type": "homogeneous", "min": [0, 0, 0], "max": [1, 1, 1], "kt": 1.5, "albedo": 0.0, "emission": 2.0}],
            "discretisation": {"patch_size": 10.0, "zone_size": 0.25, "formfactors": {"rays_per_element": 64}, "render": {"mode": mode}},
            "cameras": [{"name": "main", "eye": [0.5, 0.5, 3.0], "look_at": [0.5, 0.5, 0.0], "vfov_deg": 0.5, "width": 1, "height": 1}]
        });
        let s = write(d.path(), "box.json", &scene);
        let (e, b) = pipeline(d.path(), &s, &["R"]);
        assert_eq!(e.zone_count(), 64);
        assert!(b[0][e.patch_count()..].iter().all(|&x| x == 2.0), "zone radiosities {:?}", &b[0][e.patch_count()..]);
        let want = 2.0 / PI * (1.0 - (-1.5f64).exp());
        let px = image(d.path(), "images", "main", "R")[0] as f64;
        eprintln!("emitting box {mode}: L = {px} want {want}");
        assert!((px - want).abs() < 1e-5 + 1e-6 * want, "{mode}: L = {px}, want {want}");
    }
}

#[test]
fn quick_study_runs_and_its_errors_fall() {
    // zonal-study --quick on cornell-fog (64 x 64 pixels, three rungs of the reference and of
    // each form-factor estimator (and of the hierarchical rays factors), hybrid render, and the rays rungs rendered again in the smooth
    // mode): the outputs exist,
    // the reference's noise-corrected error falls as 1/sqrt(spp) (spp x4 per rung: ratio 2, within
    // 25 %: the estimate of a mean square over 12288 pixel values from a 256-spp reference), and
    // the zonal image error (pixel and 8x8-block relMAE) falls as the settings refine (both
    // estimators, and the smooth rendering).
    let d = tempdir("study-quick");
    let scene = crate::util::root().join("scenes/cornell-fog.json");
    let o = std::process::Command::new(crate::util::bin("zonal-study"))
        .args(["--scene", scene.to_str().unwrap(), "--out", "study", "--quick", "--quiet"])
        .current_dir(d.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let study = read_json(&d.path().join("study/study.json"));
    let rows = study["rows"].as_array().unwrap();
    let col = |m: &str, k: &str| rows.iter().filter(|r| r["method"] == m).map(|r| r[k].as_f64().unwrap()).collect::<Vec<f64>>();
    let r = col("reference", "image_rel_rmse");
    assert_eq!(r.len(), 3);
    for w in r.windows(2) {
        assert!((w[0] / w[1] - 2.0).abs() < 0.5, "reference errors {r:?}");
    }
    for (est, mode) in [("rays", "hybrid"), ("hemicube", "hybrid"), ("hierarchical", "hybrid"), ("rays", "smooth")] {
        for k in ["image_rel_mae", "image_block_rel_mae"] {
            let z: Vec<f64> = rows.iter().filter(|r| r["estimator"] == est && r["render_mode"] == mode).map(|r| r[k].as_f64().unwrap()).collect();
            assert_eq!(z.len(), 3);
            assert!(z.windows(2).all(|w| w[1] < w[0]), "zonal ({est}, {mode}) {k} {z:?}");
        }
    }
    // The plotted measure and its floor: every point's block error, the converged reference's
    // block noise.
    assert!(rows.iter().all(|r| r["image_block_rel_mae"].as_f64().is_some_and(|x| x > 0.0)));
    assert!(study["reference_noise_block_rel_mae"].as_f64().is_some_and(|x| x > 0.0));
    let csv = std::fs::read_to_string(d.path().join("study/study.csv")).unwrap();
    assert_eq!(csv.lines().count(), 16, "a header, 3 reference rows, 3 + 3 + 3 hybrid zonal rows, 3 smooth rows");
    assert!(csv.lines().next().unwrap().split(',').any(|c| c == "image_block_rel_mae"));
    let png = std::fs::read(d.path().join("study/study.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(String::from_utf8_lossy(&o.stdout).contains("spp"), "the summary table");
}
