//! zonal-render end to end: the real binary on real zonal-voxelize elements with solutions
//! written here (their radiosities known exactly), then cornell-clear through voxelize,
//! formfactors, solve and render. Image values are checked in the renderer's unit tests (this
//! package has no EXR or PNG decoder); here: the folder layout, the file headers and EXR channel
//! list, the report, the skips, and the refusals.

use crate::util::{read_json, run, run_ok, tempdir};
use std::path::Path;
use zonal_format::solution::{self, SolutionInfo};
use zonal_format::Hasher;

/// cornell-clear with coarse patches, a small main camera and a 3-frame inline camera path.
fn small_cornell(dir: &Path, width: u32, height: u32) -> serde_json::Value {
    let mut s = crate::fixtures::shipped("cornell-clear");
    s["discretisation"]["patch_size"] = 0.25.into();
    s["discretisation"]["formfactors"] = serde_json::json!({"rays_per_element": 1024});
    let cam = |z: f64| serde_json::json!({"eye": [0.5, 0.5, z], "look_at": [0.5, 0.5, 0.5], "vfov_deg": 40, "width": width, "height": height});
    s["cameras"][0]["width"] = width.into();
    s["cameras"][0]["height"] = height.into();
    s["camera_paths"] = serde_json::json!([{"name": "orbit", "frames": [cam(2.2), cam(2.1), cam(2.0)]}]);
    write_scene(dir, &s);
    s
}

fn write_scene(dir: &Path, s: &serde_json::Value) {
    crate::fixtures::write_pretty(dir, "scene.json", s);
}

/// Writes `solution-<BAND>.zsol` for the elements in `dir`: B = E + `extra` on patches, `extra`
/// on zones. Returns (P, Z).
fn hand_solutions(dir: &Path, extra: f64) -> (u64, u64) {
    let ef = zonal_format::elements::read(&dir.join("elements.zel"), None).unwrap();
    let e = &ef.elements;
    let nb = e.band_count();
    for (b, band) in e.bands.iter().enumerate() {
        let mut rad: Vec<f64> = (0..e.patch_count()).map(|i| e.patch_emission[i * nb + b] + extra).collect();
        rad.extend(std::iter::repeat_n(extra, e.zone_count()));
        let info = SolutionInfo { band: band.clone(), band_index: b as u64, patches: e.patch_count() as u64, zones: e.zone_count() as u64, method: "hand".into() };
        let h = Hasher::new("hand solution").str(band).f64s(&[extra]).finish();
        // Nothing incident: the hybrid mode then shows B = E + extra only through its direct light.
        let zero = vec![0.0; rad.len()];
        solution::write(&dir.join(format!("solution-{band}.zsol")), "test", h, &e.bands, &info, solution::SolutionData { radiosity: &rad, incident: &zero, incident_direct: &zero }).unwrap();
    }
    (e.patch_count() as u64, e.zone_count() as u64)
}

const RENDER: [&str; 10] = ["--scene", "scene.json", "--elements", "elements.zel", "--solutions", ".", "--images", "images", "--report", "images/render.report.json"];

fn render_args(extra: &[&'static str]) -> Vec<&'static str> {
    RENDER.iter().copied().chain(extra.iter().copied()).collect()
}

/// Width, height and colour type of a PNG, after checking its signature.
fn png_header(p: &Path) -> (u32, u32, u8) {
    let b = std::fs::read(p).unwrap();
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}", p.display());
    assert_eq!(&b[12..16], b"IHDR");
    let be = |o: usize| u32::from_be_bytes(b[o..o + 4].try_into().unwrap());
    assert_eq!(b[24], 8, "bit depth");
    (be(16), be(20), b[25])
}

/// The channel list of an EXR file as (name, pixel type), after checking the magic number.
fn exr_channels(p: &Path) -> Vec<(String, i32)> {
    let b = std::fs::read(p).unwrap();
    assert_eq!(&b[..4], &[0x76, 0x2f, 0x31, 0x01], "{}: EXR magic", p.display());
    let key = b"channels\0chlist\0";
    let at = b.windows(key.len()).position(|w| w == key).expect("channels attribute") + key.len() + 4;
    let mut out = vec![];
    let mut o = at;
    while b[o] != 0 {
        let end = o + b[o..].iter().position(|&c| c == 0).unwrap();
        let name = String::from_utf8(b[o..end].to_vec()).unwrap();
        let ty = i32::from_le_bytes(b[end + 1..end + 5].try_into().unwrap());
        out.push((name, ty));
        o = end + 1 + 16;
    }
    out
}

fn mtime(p: &Path) -> std::time::SystemTime {
    std::fs::metadata(p).unwrap().modified().unwrap()
}

#[test]
fn render_hand_solutions_layout_report_and_skips() {
    let dir = tempdir("render");
    let d = dir.path();
    let mut scene = small_cornell(d, 16, 16);
    // Hand-made radiosities are shown as they are by `smooth` (the hybrid mode would recompute
    // the direct light they leave out).
    // No edge refinement: at 16 px the light covers no whole pixel, and only the strata centres
    // (all four on the light) show its radiance unmixed.
    scene["discretisation"]["render"] = serde_json::json!({"mode": "smooth", "edge_samples_per_axis": 0});
    write_scene(d, &scene);
    run_ok(d, "zonal-voxelize", &["--scene", "scene.json", "-o", "elements.zel", "--quiet"]);
    hand_solutions(d, 1.0);
    run_ok(d, "zonal-render", &render_args(&["--quiet"]));

    // Layout: <images>/<view>/NNNN.exr and .png; one channel per band, f32 (EXR type 2).
    let views = [("main", 1), ("orbit", 3)];
    for (view, n) in views {
        for f in 0..n {
            let stem = d.join(format!("images/{view}/{f:04}"));
            assert_eq!(png_header(&stem.with_extension("png")), (16, 16, 2), "{view}/{f}: RGB 16 x 16");
            let ch = exr_channels(&stem.with_extension("exr"));
            assert_eq!(ch, [("B".to_string(), 2), ("G".to_string(), 2), ("R".to_string(), 2)]);
        }
    }
    let rep = read_json(&d.join("images/render.report.json"));
    assert_eq!(rep["stage"], "zonal-render");
    assert_eq!(rep["frames"], 4);
    assert_eq!(rep["frames_rendered"], 4);
    assert_eq!(rep["pixels"], 4 * 16 * 16);
    // Default samples_per_axis 2: 4 rays per pixel (edge refinement is off in this scene).
    assert_eq!(rep["edge_pixels"].as_u64(), Some(0));
    assert_eq!(rep["rays"].as_u64().unwrap(), 4 * 4 * 16 * 16);
    assert!(rep["mpix_per_second"].as_f64().unwrap() > 0.0);
    assert!(rep["seconds"].as_f64().unwrap() > 0.0);
    assert_eq!(rep["mode"], "smooth");
    assert_eq!(rep["medium"], "zones");
    assert_eq!(rep["png_channels"], serde_json::json!(["R", "G", "B"]));
    assert_eq!(rep["input_hash"].as_str().unwrap().len(), 64);
    // The main camera sees the light (B = E + 1): its brightest pixels show (E + 1) / pi =
    // 10 + 1/pi in every band, and no pixel is darker than the walls' 1/pi (every ray hits a
    // wall or the light; f32 pixels).
    let st = &rep["frame_stats"]["main/0000"];
    for b in 0..3 {
        let (lo, hi) = (st["min"][b].as_f64().unwrap(), st["max"][b].as_f64().unwrap());
        let pi = std::f64::consts::PI;
        assert!((hi - (10.0 + 1.0 / pi)).abs() < 1e-5, "max {hi}");
        assert!((lo - 1.0 / pi).abs() < 1e-6, "min {lo}");
    }

    // Nothing changed: up to date, no image rewritten.
    let exr = d.join("images/orbit/0001.exr");
    let before = mtime(&exr);
    let o = run_ok(d, "zonal-render", &render_args(&[]));
    assert!(String::from_utf8_lossy(&o.stderr).contains("up to date"));
    assert_eq!(mtime(&exr), before);

    // One more frame on the path: only it is rendered.
    let first = scene["camera_paths"][0]["frames"][0].clone();
    scene["camera_paths"][0]["frames"].as_array_mut().unwrap().push(first);
    write_scene(d, &scene);
    run_ok(d, "zonal-render", &render_args(&["--quiet"]));
    let rep = read_json(&d.join("images/render.report.json"));
    assert_eq!((rep["frames"].as_u64(), rep["frames_rendered"].as_u64(), rep["frames_skipped"].as_u64()), (Some(5), Some(1), Some(4)));
    assert!(d.join("images/orbit/0003.exr").exists());
    assert_eq!(mtime(&exr), before);

    // A new solution: everything is rendered again. --force renders even when current.
    hand_solutions(d, 2.0);
    run_ok(d, "zonal-render", &render_args(&["--quiet"]));
    assert_eq!(read_json(&d.join("images/render.report.json"))["frames_rendered"], 5);
    run_ok(d, "zonal-render", &render_args(&["--quiet", "--force"]));
    assert_eq!(read_json(&d.join("images/render.report.json"))["frames_rendered"], 5);

    // --cameras: only that camera path file, into a folder named after it.
    let path = serde_json::json!({"name": "closeup", "frames": [scene["camera_paths"][0]["frames"][2]]});
    std::fs::write(d.join("closeup.json"), path.to_string()).unwrap();
    let mut args: Vec<&str> = RENDER[..8].to_vec();
    args.extend(["--cameras", "closeup.json", "--report", "images/closeup.report.json", "--quiet"]);
    run_ok(d, "zonal-render", &args);
    assert!(d.join("images/closeup/0000.png").exists());
    let rep = read_json(&d.join("images/closeup.report.json"));
    assert_eq!(rep["frames"], 1);
    assert_eq!(rep["views"][0]["name"], "closeup");
}

#[test]
fn render_refuses_solutions_that_do_not_fit() {
    let dir = tempdir("render-refuse");
    let d = dir.path();
    small_cornell(d, 8, 8);
    run_ok(d, "zonal-voxelize", &["--scene", "scene.json", "-o", "elements.zel", "--quiet"]);
    let (p, z) = hand_solutions(d, 1.0);
    // A solution for other elements (one patch fewer).
    let bands: Vec<String> = ["R", "G", "B"].map(String::from).to_vec();
    let info = SolutionInfo { band: "G".into(), band_index: 1, patches: p - 1, zones: z, method: "hand".into() };
    let v = vec![1.0; (p - 1 + z) as usize];
    solution::write(&d.join("solution-G.zsol"), "test", Hasher::new("x").finish(), &bands, &info, solution::SolutionData { radiosity: &v, incident: &v, incident_direct: &v }).unwrap();
    let o = run(d, "zonal-render", &render_args(&["--quiet"]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("solution-G.zsol") && err.contains(&format!("{} patches", p - 1)) && err.contains("rerun zonal-solve --band G"), "{err}");
    assert!(!d.join("images/render.report.json").exists(), "no report after a refusal");
    // A missing band.
    std::fs::remove_file(d.join("solution-G.zsol")).unwrap();
    let o = run(d, "zonal-render", &render_args(&["--quiet"]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(err.contains("no solution for band G"), "{err}");
    // The wrong band in the file.
    hand_solutions(d, 1.0);
    std::fs::copy(d.join("solution-R.zsol"), d.join("solution-B.zsol")).unwrap();
    let o = run(d, "zonal-render", &render_args(&["--quiet"]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("solution-B.zsol: it is the solution of band \"R\""), "{err}");
}

/// cornell-clear (coarse, small image) through the four real stages. The light's solved
/// radiosity is its emission (reflectance 0), so the brightest pixels show L = 10 exactly.
#[test]
fn cornell_clear_through_the_real_pipeline() {
    let dir = tempdir("render-pipeline");
    let d = dir.path();
    let mut s = small_cornell(d, 32, 32);
    // No edge refinement: at 32 px the light (1.5 px tall) covers hardly any whole pixel, and only
    // the strata centres (all four on the light) show its radiance unmixed.
    s["discretisation"]["render"] = serde_json::json!({"edge_samples_per_axis": 0});
    write_scene(d, &s);
    pipeline_image(d);
    let rep = read_json(&d.join("images/render.report.json"));
    assert_eq!(rep["frames_rendered"], 4);
    assert_eq!(rep["edge_pixels"], 0);
    let st = &rep["frame_stats"]["main/0000"];
    for b in 0..3 {
        let hi = st["max"][b].as_f64().unwrap();
        assert!((hi - 10.0).abs() < 1e-5, "band {b}: brightest pixel {hi}, want the light's L = 10");
        let mean = st["mean"][b].as_f64().unwrap();
        assert!(mean > 0.05 && mean < 10.0, "band {b}: mean {mean}");
    }
}

/// Runs voxelize, formfactors, the three solves and render on `scene.json` in `d`; returns the
/// main camera's first frame as per-band channels.
fn pipeline_image(d: &Path) -> zonal_image::files::ExrChannels {
    run_ok(d, "zonal-voxelize", &["--scene", "scene.json", "-o", "elements.zel", "--quiet"]);
    run_ok(d, "zonal-formfactors", &["--scene", "scene.json", "--elements", "elements.zel", "-o", "factors.zff", "--quiet"]);
    for band in ["R", "G", "B"] {
        let out = format!("solution-{band}.zsol");
        run_ok(d, "zonal-solve", &["--scene", "scene.json", "--elements", "elements.zel", "--factors", "factors.zff", "--band", band, "-o", &out, "--quiet"]);
    }
    run_ok(d, "zonal-bake", &["--scene", "scene.json", "--elements", "elements.zel", "-o", "bake.zbk", "--quiet"]);
    run_ok(d, "zonal-render", &render_args(&["--quiet"]));
    zonal_image::files::read_exr(&d.join("images/main/0000.exr")).unwrap()
}

/// cornell-clear through the real tools, read back from the EXR: with both side walls made the
/// same white the image is mirror-symmetric about its vertical centre line up to the factors'
/// Monte Carlo noise; with the real colours the red wall is on the image's left, the green on
/// its right.
///
/// Tolerance: with 16384 rays an element the smooth image's mirror pairs differ by the factors'
/// noise alone, which falls as 1/sqrt(rays) (measured: mean 2.3e-2 at 1024 rays, 5.7e-3 at
/// 16384, diagonals included): the mean pair difference must be below 5e-3 and the largest below
/// 5e-2 (measured 1.9e-2). Left out: the light (L > 5), and the image diagonals, whose sub-pixel
/// samples run exactly along the room's edges, where which of two surfaces a ray meets is decided
/// by rounding (a legitimate radiance discontinuity, 25 % there).
#[test]
fn cornell_clear_is_mirror_symmetric_through_the_real_tools() {
    let dir = tempdir("render-mirror");
    let d = dir.path();
    let mut s = small_cornell(d, 48, 48);
    s["materials"]["red"]["reflectance"] = s["materials"]["white"]["reflectance"].clone();
    s["materials"]["green"]["reflectance"] = s["materials"]["white"]["reflectance"].clone();
    s["discretisation"]["formfactors"]["rays_per_element"] = 16384.into();
    // The hybrid render's light samples are scrambled per pixel, so mirror pixels differ by
    // their noise too: 64 light samples per camera sample keep it below the factors' noise.
    s["discretisation"]["render"] = serde_json::json!({"mode": "hybrid", "light_samples": 64});
    write_scene(d, &s);
    let (w, h, channels) = pipeline_image(d);
    let (w, h) = (w as usize, h as usize);
    let (mut sum, mut n, mut worst) = (0.0f64, 0usize, 0.0f64);
    for (_, ch) in &channels {
        for j in 0..h {
            for i in 0..w / 2 {
                let (a, b) = (ch[j * w + i] as f64, ch[j * w + (w - 1 - i)] as f64);
                if a.max(b) > 5.0 || i.abs_diff(j) <= 1 || (i + j).abs_diff(h - 1) <= 1 {
                    continue; // the light; and the image diagonals, where samples run exactly along the room's edges
                }
                let rel = (a - b).abs() / (0.5 * (a + b)).max(1e-6);
                sum += rel;
                n += 1;
                worst = worst.max(rel);
            }
        }
    }
    let mean = sum / n as f64;
    assert!(n > 2000, "{n} pixel pairs compared");
    assert!(mean < 5e-3 && worst < 5e-2, "mirror asymmetry: mean {mean:.2e}, worst {worst:.2e}");

    // The real colours: red (R-heavy) on the left third, green (G-heavy) on the right third.
    let dir = tempdir("render-colours");
    let d = dir.path();
    small_cornell(d, 48, 48);
    let (w, h, channels) = pipeline_image(d);
    let (w, h) = (w as usize, h as usize);
    let mean_of = |name: &str, cols: std::ops::Range<usize>| {
        let ch = &channels.iter().find(|(n, _)| n == name).unwrap().1;
        let (mut s, mut k) = (0.0, 0);
        for j in 0..h {
            for i in cols.clone() {
                s += ch[j * w + i] as f64;
                k += 1;
            }
        }
        s / k as f64
    };
    let (left, right) = (0..w / 6, w - w / 6..w);
    assert!(mean_of("R", left.clone()) / mean_of("G", left.clone()) > 2.0, "the red wall is not on the left");
    assert!(mean_of("G", right.clone()) / mean_of("R", right.clone()) > 1.5, "the green wall is not on the right");
}
