//! The Blender exporter (`tools/blender/zonal_export.py`) in real Blender: a shot built and baked
//! by `tools/blender/tests/make_shot.py`, exported, checked against what Blender itself reports
//! (`tools/blender/tests/truth.py`: the camera's view frame, `world_to_camera_view`, the domain's
//! `density_grid` and cells), and rendered by the real pipeline.
//!
//! Needs `blender` on PATH (Debian 12: `apt-get install -y --no-install-recommends blender`, 3.4;
//! `make setup` installs it). Without it these tests are skipped, loudly and recorded
//! (`util::need`); with `ZONAL_REQUIRE_ALL=1` (CI) they fail; `ZONAL_SKIP_BLENDER=1` skips them.

use crate::util::{need, pretend_missing, read_json, root, run_ok, tempdir, Missing};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use zonal_core::DVec3;
use zonal_image::camera::PinholeCamera;

/// `blender` on PATH, or `None` when the test is skipped without it (`util::need`).
fn blender() -> Option<PathBuf> {
    let probe = || {
        let found = std::env::var_os("PATH").and_then(|p| std::env::split_paths(&p).map(|d| d.join("blender")).find(|b| b.is_file()));
        found.filter(|_| !pretend_missing("blender")).ok_or_else(|| Missing::setup("blender is not installed", "apt-get install -y --no-install-recommends blender"))
    };
    need(probe, "ZONAL_SKIP_BLENDER")
}

/// Runs `blender -b [blend] [--factory-startup] -P script -- args` in `dir`.
fn blender_run(exe: &Path, dir: &Path, blend: Option<&Path>, script: &str, args: &[&str]) -> Output {
    let mut c = Command::new(exe);
    c.arg("-b");
    match blend {
        Some(b) => c.arg(b),
        None => c.arg("--factory-startup"),
    };
    c.args(["-P", root().join(script).to_str().unwrap(), "--"]).args(args).current_dir(dir);
    // Blender makes a session directory under $TMPDIR (a fluid bake's cache too) and does not
    // always remove it: keep it inside the test's own directory, which is removed with it.
    let tmp = dir.join(".blender-tmp");
    std::fs::create_dir_all(&tmp).expect("Blender's temporary directory");
    c.env("TMPDIR", &tmp);
    c.output().unwrap_or_else(|e| panic!("cannot start blender: {e}"))
}

fn blender_ok(exe: &Path, dir: &Path, blend: Option<&Path>, script: &str, args: &[&str]) -> Output {
    let o = blender_run(exe, dir, blend, script, args);
    assert!(o.status.success(), "blender {script} {args:?} failed ({}):\n{}\n{}", o.status, String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    o
}

/// Sets the exported scene's first medium to `interpolation` (the exporter writes `trilinear`,
/// as Cycles samples a domain; the placement checks compare voxel boxes, `box`).
fn set_interpolation(scene: &Path, interpolation: &str) {
    let mut v = read_json(scene);
    assert_eq!(v["media"][0]["interpolation"], "trilinear", "the exporter reads fluid grids as Cycles does");
    v["media"][0]["interpolation"] = interpolation.into();
    std::fs::write(scene, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

const SHOT: &str = "tools/blender/tests/make_shot.py";
const EXPORT: &str = "tools/blender/zonal_export.py";
const TRUTH: &str = "tools/blender/tests/truth.py";

fn v3(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().unwrap_or_else(|| panic!("not a vector: {v}"));
    [a[0].as_f64().unwrap(), a[1].as_f64().unwrap(), a[2].as_f64().unwrap()]
}

fn camera(v: &serde_json::Value) -> zonal_scene::Camera {
    serde_json::from_value(v.clone()).unwrap_or_else(|e| panic!("{v}: {e}"))
}

/// Pixel (x right, y down, from the top left corner) where our camera model puts world point `p`:
/// the exact inverse of `PinholeCamera::ray`, read off its rays through the image centre and the
/// middles of the right and top edges.
fn project(c: &PinholeCamera, p: [f64; 3]) -> [f64; 2] {
    let f = c.ray(0.5, 0.5).dir;
    let axis = |u: f64, v: f64| {
        let d = c.ray(u, v).dir;
        d / d.dot(f) - f
    };
    let (r, u) = (axis(1.0, 0.5), axis(0.5, 0.0));
    let d = DVec3::from(p) - c.ray(0.5, 0.5).origin;
    let s = d / d.dot(f);
    let x = 0.5 * (1.0 + s.dot(r) / r.length_squared());
    let y = 0.5 * (1.0 - s.dot(u) / u.length_squared());
    [x * c.width as f64, y * c.height as f64]
}

/// Builds the shot (baked), exports frame 2, asks Blender for the truth: returns (dir, stderr of
/// the export, truth.json).
fn baked_shot(exe: &Path, name: &str) -> (tempfile::TempDir, String, serde_json::Value) {
    let d = tempdir(name);
    let p = d.path();
    blender_ok(exe, p, None, SHOT, &["--out", "shot", "--fit", "AUTO", "--width", "1920", "--height", "1080"]);
    let blend = p.join("shot/shot.blend");
    let o = blender_ok(exe, p, Some(&blend), EXPORT, &["--out", "export/scene.json", "--frame", "2", "--patch-size", "0.5", "--rays-per-element", "256"]);
    blender_ok(exe, p, Some(&blend), TRUTH, &["--out", "truth.json", "--frame", "2"]);
    let t = read_json(&p.join("truth.json"));
    (d, String::from_utf8_lossy(&o.stderr).into_owned(), t)
}

/// The shot: AUTO sensor fit at 1920 x 1080, 35 mm, a 3-frame camera move, a baked
/// quick_smoke domain turned 90 degrees about the up axis. Measured (2 loaded cores): about 10 s.
#[test]
fn a_baked_blender_shot_exports_and_renders_where_blender_puts_it() {
    let Some(exe) = blender() else { return };
    let (d, stderr, t) = baked_shot(&exe, "blender-shot");
    let p = d.path();
    let scene_path = p.join("export/scene.json");
    let scene = read_json(&scene_path);
    // The point light has no zonal counterpart: listed in the description and on stderr.
    let desc = scene["description"].as_str().unwrap();
    assert!(desc.contains("Left out: object 'Light' (LIGHT): a point light"), "{desc}");
    assert!(stderr.contains("left out: object 'Light'"), "{stderr}");
    // Blender's default grey world lights the scene in Cycles; zonal has no environment light.
    assert!(desc.contains("the world: its world 'World' (radiance [0.050876, 0.050876, 0.050876]) lights the scene"), "{desc}");
    assert!(stderr.contains("zonal has no environment light: left out"), "{stderr}");
    // The area light (2000 W, 2 m x 1 m, facing down): E = P / A = 1000 W/m^2 from its lower face.
    let area = scene["surfaces"].as_array().unwrap().iter().find(|x| x["name"] == "Area").unwrap();
    assert_eq!(scene["materials"][area["material"].as_str().unwrap()], serde_json::json!({"reflectance": [0.0, 0.0, 0.0], "emission": [1000.0, 1000.0, 1000.0]}));
    let n = DVec3::from(v3(&area["edge_u"])).cross(DVec3::from(v3(&area["edge_v"])));
    assert!((n - DVec3::new(0.0, -2.0, 0.0)).length() < 1e-9 && (v3(&area["origin"])[1] - 6.0).abs() < 1e-9, "{area}");
    // The scene loads (and validates) as zonal reads it.
    let loaded = zonal_scene::LoadedScene::load(&scene_path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(loaded.scene.media.len(), 1);

    // Voxel counts and the smoke's world box, against Blender's own density_grid and cells.
    set_interpolation(&scene_path, "box");
    let s = scene_path.to_str().unwrap();
    run_ok(p, "zonal-voxelize", &["--scene", s, "-o", "elements.zel", "--quiet"]);
    let rep = read_json(&p.join("elements.zel.report.json"));
    let m = &rep["media"][0];
    let dom = &t["domain"];
    assert_eq!(dom["resolution"], serde_json::json!([24, 16, 24]));
    assert!((dom["voxel"].as_f64().unwrap() - 0.25).abs() < 1e-9);
    assert!(dom["cells_kept"].as_u64().unwrap() > 100, "the bake made almost no smoke: {dom}");
    assert_eq!(m["voxels_read"]["density"], dom["cells_nonzero"], "active density voxels vs Blender's non-zero cells");
    assert_eq!(m["voxels_kept"], dom["cells_kept"], "voxels kept vs Blender's cells >= 1e-4");
    assert_eq!(m["voxel_size"].as_f64().unwrap(), 0.25);
    let (b, kb, wb) = (&m["bounds"], &dom["kept_world_box"], &dom["world_box"]);
    for k in 0..2 {
        let (ours, blender, domain) = (v3(&b[k]), v3(&kb[k]), v3(&wb[k]));
        for i in 0..3 {
            // Float32 noise of Blender's matrices only; half a voxel would be 0.125 m.
            assert!((ours[i] - blender[i]).abs() < 1e-6, "smoke box {b} vs Blender's cells {kb}");
            assert!(if k == 0 { ours[i] >= domain[i] - 1e-6 } else { ours[i] <= domain[i] + 1e-6 }, "smoke {b} outside the domain {wb}");
        }
    }
    // The domain (4 m along world x, 6 m along world z: the 90-degree turn) where Blender has it.
    let (lo, hi) = (v3(&wb[0]), v3(&wb[1]));
    for (i, want) in [(0, 4.0), (1, 6.0), (2, 6.0)] {
        assert!((hi[i] - lo[i] - want).abs() < 1e-6, "domain box {wb}");
    }
    assert!((lo[0] + 1.5).abs() < 1e-6 && (lo[1] + 0.5).abs() < 1e-6 && (lo[2] + 3.25).abs() < 1e-6, "domain box {wb}");

    // The camera path: one frame per Blender frame, Blender's eye and vertical fov.
    let path = read_json(&p.join("export/Camera.json"));
    let frames = path["frames"].as_array().unwrap();
    let tf = t["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 3);
    for (f, b) in frames.iter().zip(tf) {
        // Blender's view frame is float32: 3e-7 relative.
        assert!((f["vfov_deg"].as_f64().unwrap() - b["vfov_deg"].as_f64().unwrap()).abs() < 1e-5, "{f} vs {b}");
        let (e, be) = (v3(&f["eye"]), v3(&b["eye"]));
        assert!((0..3).all(|i| (e[i] - be[i]).abs() < 1e-5), "{f} vs {b}");
        assert_eq!((f["width"].as_u64(), f["height"].as_u64()), (Some(1920), Some(1080)));
    }
    // AUTO at 16:9 fits the 36 mm sensor across: vfov = 2 atan(18 * 9/16 / 35).
    assert!((frames[1]["vfov_deg"].as_f64().unwrap() - 2.0 * (18.0f64 * 1080.0 / 1920.0 / 35.0).atan().to_degrees()).abs() < 1e-9);

    // Frame 2 (path frame 1): our camera puts the domain's 8 corners on Blender's pixels.
    let cam = PinholeCamera::new(&camera(&frames[1])).unwrap();
    let corners = dom["world_corners"].as_array().unwrap();
    let bpx = t["corners_px"].as_array().unwrap();
    let mut worst: f64 = 0.0;
    for (c, bp) in corners.iter().zip(bpx) {
        let (ours, theirs) = (project(&cam, v3(c)), [bp[0].as_f64().unwrap(), bp[1].as_f64().unwrap()]);
        worst = worst.max((ours[0] - theirs[0]).abs().max((ours[1] - theirs[1]).abs()));
        assert!((ours[0] - theirs[0]).abs() <= 0.5 && (ours[1] - theirs[1]).abs() <= 0.5, "corner {c}: ours {ours:?}, Blender's {theirs:?} (pixels at 1920 x 1080)");
    }
    eprintln!("blender shot: the 8 domain corners within {worst:.2e} px of Blender's projection");

    // The pipeline at a tenth of the resolution (0.25 m zones, 0.5 m patches): the smoke is drawn
    // inside the domain's projected box and fills the projection of Blender's smoke box.
    let small: Vec<serde_json::Value> = frames
        .iter()
        .map(|f| {
            let mut f = f.clone();
            f["width"] = 192.into();
            f["height"] = 108.into();
            f
        })
        .collect();
    std::fs::write(p.join("small.json"), serde_json::json!({"name": "small", "frames": small}).to_string()).unwrap();
    run_ok(p, "zonal-formfactors", &["--scene", s, "--elements", "elements.zel", "-o", "factors.zff", "--quiet"]);
    for b in ["R", "G", "B"] {
        run_ok(p, "zonal-solve", &["--scene", s, "--elements", "elements.zel", "--factors", "factors.zff", "--band", b, "-o", &format!("solution-{b}.zsol"), "--quiet"]);
    }
    run_ok(p, "zonal-bake", &["--scene", s, "--elements", "elements.zel", "-o", "bake.zbk", "--quiet"]);
    run_ok(p, "zonal-render", &["--scene", s, "--elements", "elements.zel", "--solutions", ".", "--images", "images", "--report", "images/r.json", "--cameras", "small.json", "--quiet"]);
    let (w, h, ch) = zonal_image::files::read_exr(&p.join("images/small/0001.exr")).unwrap();
    assert_eq!((w, h, ch.len()), (192, 108, 3));
    let bbox = |pts: &[serde_json::Value]| {
        let xs: Vec<f64> = pts.iter().map(|q| q[0].as_f64().unwrap() * 0.1).collect();
        let ys: Vec<f64> = pts.iter().map(|q| q[1].as_f64().unwrap() * 0.1).collect();
        let f = |v: &[f64], mx: bool| v.iter().copied().fold(if mx { f64::MIN } else { f64::MAX }, if mx { f64::max } else { f64::min });
        [f(&xs, false), f(&ys, false), f(&xs, true), f(&ys, true)]
    };
    let domain_px = bbox(bpx);
    let smoke_px = bbox(t["kept_corners_px"].as_array().unwrap());
    let (mut lit, mut outside) = (0usize, 0usize);
    let mut seen = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    for j in 0..h as usize {
        for i in 0..w as usize {
            let v: f32 = ch.iter().map(|(_, c)| c[j * w as usize + i]).fold(0.0, f32::max);
            if v > 0.0 {
                lit += 1;
                let (x, y) = (i as f64 + 0.5, j as f64 + 0.5);
                // A pixel is lit when any of its samples is: allow its half width.
                if x < domain_px[0] - 0.5 || x > domain_px[2] + 0.5 || y < domain_px[1] - 0.5 || y > domain_px[3] + 0.5 {
                    outside += 1;
                }
                seen = [seen[0].min(x - 0.5), seen[1].min(y - 0.5), seen[2].max(x + 0.5), seen[3].max(y + 0.5)];
            }
        }
    }
    eprintln!("blender shot: {lit} lit pixels, {outside} outside the domain's box {domain_px:?}; lit box {seen:?}, Blender's smoke box {smoke_px:?}");
    assert!(lit > 500 && outside == 0, "{lit} lit pixels, {outside} outside the domain's projected box {domain_px:?}");
    // The lit pixels (smoke and the emitter cube inside it) lie inside the projected box of
    // Blender's smoke cells, to the half pixel a sample may reach, and span most of it (the
    // smoke is no box, so the box's projected corners are empty). Measured: 93 % x 90 %.
    for k in 0..2 {
        assert!(seen[k] >= smoke_px[k] - 0.5 && seen[k + 2] <= smoke_px[k + 2] + 0.5, "lit box {seen:?} outside Blender's smoke box {smoke_px:?}");
        let cover = (seen[k + 2] - seen[k]) / (smoke_px[k + 2] - smoke_px[k]);
        assert!(cover > 0.8, "the lit pixels span {:.0} % of Blender's smoke box along {}: {seen:?} vs {smoke_px:?}", 100.0 * cover, ["x", "y"][k]);
    }
}

/// The vertical field of view for every sensor fit, landscape and portrait, against Blender's own
/// view frame (camera.data.angle_y is right only for VERTICAL). Measured: about 12 s.
#[test]
fn every_sensor_fit_exports_blenders_vertical_fov() {
    let Some(exe) = blender() else { return };
    let d = tempdir("blender-fits");
    let p = d.path();
    for (fit, w, h) in [("AUTO", 1920, 1080), ("AUTO", 1080, 1920), ("HORIZONTAL", 1920, 1080), ("HORIZONTAL", 1080, 1920), ("VERTICAL", 1920, 1080), ("VERTICAL", 1080, 1920)] {
        let dir = p.join(format!("{fit}-{w}x{h}"));
        std::fs::create_dir_all(&dir).unwrap();
        let (ws, hs) = (w.to_string(), h.to_string());
        blender_ok(&exe, &dir, None, SHOT, &["--out", "shot", "--no-smoke", "--fit", fit, "--width", &ws, "--height", &hs]);
        let blend = dir.join("shot/shot.blend");
        blender_ok(&exe, &dir, Some(&blend), EXPORT, &["--out", "export/scene.json"]);
        blender_ok(&exe, &dir, Some(&blend), TRUTH, &["--out", "truth.json"]);
        let t = read_json(&dir.join("truth.json"));
        let frames = read_json(&dir.join("export/Camera.json"))["frames"].as_array().unwrap().clone();
        if fit == "AUTO" && w > h {
            conversions(&dir.join("export"));
        }
        let tf = t["frames"].as_array().unwrap();
        assert_eq!((frames.len(), tf.len()), (3, 3));
        // The sensor-fit rule, by hand: the 36 mm sensor width spans the width (AUTO landscape,
        // HORIZONTAL) or the height (AUTO portrait); VERTICAL: the 24 mm sensor height the height.
        let half = match (fit, h > w) {
            ("VERTICAL", _) => 12.0 / 35.0,
            ("AUTO", true) => 18.0 / 35.0,
            _ => 18.0 * h as f64 / w as f64 / 35.0,
        };
        let want = 2.0 * f64::atan(half).to_degrees();
        for (f, b) in frames.iter().zip(tf) {
            let ours = f["vfov_deg"].as_f64().unwrap();
            // Blender's view frame is float32 (3e-7 relative); the rule by hand is exact.
            assert!((ours - b["vfov_deg"].as_f64().unwrap()).abs() < 1e-5 && (ours - want).abs() < 1e-9, "{fit} {w}x{h}: ours {ours}, Blender's {}, by hand {want}", b["vfov_deg"]);
            assert_eq!((f["width"].as_u64(), f["height"].as_u64()), (Some(w as u64), Some(h as u64)));
            // Our horizontal fov (aspect times the vertical tangent) is Blender's too.
            let hf = 2.0 * ((ours / 2.0).to_radians().tan() * w as f64 / h as f64).atan().to_degrees();
            assert!((hf - b["hfov_deg"].as_f64().unwrap()).abs() < 1e-5, "{fit} {w}x{h}: hfov {hf} vs {}", b["hfov_deg"]);
        }
    }
}

/// The shot without smoke has an emissive plane, a hidden sphere and a text object: the plane's
/// Emission shader (strength 2, colour (1, 0.5, 0.25)) gives E = pi S c, its OBJ is in zonal's
/// y-up frame, and the other two are listed as left out.
fn conversions(export: &Path) {
    let scene = read_json(&export.join("scene.json"));
    let desc = scene["description"].as_str().unwrap();
    for want in ["object 'Hidden' (MESH): hidden from render", "object 'Text' (FONT)", "object 'Light' (LIGHT): a point light"] {
        assert!(desc.contains(want), "{want:?} not in {desc}");
    }
    let glow = scene["surfaces"].as_array().unwrap().iter().find(|x| x["name"] == "Glow:0").unwrap_or_else(|| panic!("{scene}"));
    assert_eq!(glow["sides"], "two");
    let pi = std::f64::consts::PI;
    let m = &scene["materials"][glow["material"].as_str().unwrap()];
    let e = v3(&m["emission"]);
    assert!(v3(&m["reflectance"]) == [0.0; 3] && [2.0 * pi, pi, 0.5 * pi].iter().zip(e).all(|(a, b)| (a - b).abs() < 1e-6), "{m}");
    // Blender's plane at z = -3 (x, y in [-0.5, 0.5]) is zonal's y = -3.
    let obj = std::fs::read_to_string(export.join(glow["file"].as_str().unwrap())).unwrap();
    let verts: Vec<Vec<f64>> = obj.lines().filter(|l| l.starts_with("v ")).map(|l| l[2..].split(' ').map(|x| x.parse().unwrap()).collect()).collect();
    // A plane is a parallelogram: one quad face, meshed as quad patches (not two triangles).
    let faces: Vec<&str> = obj.lines().filter(|l| l.starts_with("f ")).collect();
    assert_eq!((verts.len(), faces.len(), faces[0].split(' ').count()), (4, 1, 5), "{obj}");
    assert!(verts.iter().all(|v| (v[1] + 3.0).abs() < 1e-6 && v[0].abs() <= 0.5 + 1e-6 && v[2].abs() <= 0.5 + 1e-6), "{obj}");
}

/// Refusals: a domain turned by 30 degrees, and a domain without a bake for --frame: exit 2, one
/// line naming the object and the fix, and nothing written.
#[test]
fn the_exporter_refuses_what_it_cannot_export_naming_the_object() {
    let Some(exe) = blender() else { return };
    let d = tempdir("blender-refusals");
    let p = d.path();
    for (rot, want) in [("30", "fluid domain 'Smoke Domain' is rotated (Euler XYZ [0.0, -0.0, 30.0] deg)"), ("90", "fluid domain 'Smoke Domain': no baked cache for frame 2")] {
        let dir = p.join(rot);
        std::fs::create_dir_all(&dir).unwrap();
        blender_ok(&exe, &dir, None, SHOT, &["--out", "shot", "--no-bake", "--domain-rot-deg", rot]);
        let o = blender_run(&exe, &dir, Some(&dir.join("shot/shot.blend")), EXPORT, &["--out", "export/scene.json", "--frame", "2"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        let line = err.lines().find(|l| l.starts_with("zonal_export: error: ")).unwrap_or_else(|| panic!("no error line: {err}"));
        assert!(line.contains(want), "{line}");
        assert!(line.contains("bake"), "{line}");
        assert!(!dir.join("export").exists(), "an export was written despite the error");
    }
}

/// The Python that has PyPI's `bpy` (Blender 5.x as a module): `ZONAL_BPY_PYTHON`, else
/// `target/bpy-venv/bin/python` (where `make setup` installs it), else `python3`; `None` when the
/// test is skipped without it (`util::need`).
fn bpy_python() -> Option<PathBuf> {
    let probe = || {
        let mut tries: Vec<PathBuf> = std::env::var_os("ZONAL_BPY_PYTHON").map(PathBuf::from).into_iter().collect();
        tries.push(root().join("target/bpy-venv/bin/python"));
        tries.push(PathBuf::from("python3"));
        // bpy makes a session directory under $TMPDIR on import and leaves it: give it one that goes.
        let probe = tempdir("bpy-probe");
        let has_bpy = |p: &PathBuf| Command::new(p).args(["-c", "import bpy"]).env("TMPDIR", probe.path()).output().is_ok_and(|o| o.status.success());
        let what = "PyPI's bpy (Blender 5.x as a Python module, CPython 3.11) is not installed";
        let cmd = "python3 -m venv target/bpy-venv && target/bpy-venv/bin/pip install bpy";
        tries.into_iter().find(has_bpy).filter(|_| !pretend_missing("bpy")).ok_or_else(|| Missing::setup(what, cmd))
    };
    need(probe, "ZONAL_SKIP_BPY")
}

/// The camera export under PyPI's bpy (5.x) on the .blend Blender 3.4 made: the same camera path
/// as Blender 3.4's export, and Blender 5's own view frame. Measured: about 15 s.
#[test]
fn the_camera_export_runs_under_pypi_bpy_too() {
    let Some(exe) = blender() else { return };
    let Some(py) = bpy_python() else { return };
    let d = tempdir("blender-bpy");
    for (fit, w, h) in [("AUTO", 1920, 1080), ("AUTO", 1080, 1920), ("VERTICAL", 1080, 1920)] {
        let dir = d.path().join(format!("{fit}-{w}x{h}"));
        std::fs::create_dir_all(&dir).unwrap();
        let (ws, hs) = (w.to_string(), h.to_string());
        blender_ok(&exe, &dir, None, SHOT, &["--out", "shot", "--no-smoke", "--fit", fit, "--width", &ws, "--height", &hs]);
        let blend = dir.join("shot/shot.blend");
        blender_ok(&exe, &dir, Some(&blend), EXPORT, &["--out", "b34/scene.json"]);
        for (script, args) in [(EXPORT, ["--out", "bpy/scene.json"]), (TRUTH, ["--out", "truth5.json"])] {
            let o = Command::new(&py).arg(root().join(script)).args(["--", "--blend", blend.to_str().unwrap()]).args(args).current_dir(&dir).env("TMPDIR", dir.join(".blender-tmp")).output().unwrap();
            assert!(o.status.success(), "bpy {script} failed:\n{}", String::from_utf8_lossy(&o.stderr));
        }
        let a = read_json(&dir.join("b34/Camera.json"))["frames"].as_array().unwrap().clone();
        let b = read_json(&dir.join("bpy/Camera.json"))["frames"].as_array().unwrap().clone();
        let t = read_json(&dir.join("truth5.json"));
        assert_eq!((a.len(), b.len()), (3, 3));
        for ((fa, fb), tf) in a.iter().zip(&b).zip(t["frames"].as_array().unwrap()) {
            for k in ["eye", "look_at", "up"] {
                let (x, y) = (v3(&fa[k]), v3(&fb[k]));
                assert!((0..3).all(|i| (x[i] - y[i]).abs() < 1e-6), "{fit} {w}x{h} {k}: Blender 3.4 {fa}, bpy {fb}");
            }
            assert_eq!((&fa["width"], &fa["height"], &fa["vfov_deg"]), (&fb["width"], &fb["height"], &fb["vfov_deg"]), "{fit} {w}x{h}");
            assert!((fb["vfov_deg"].as_f64().unwrap() - tf["vfov_deg"].as_f64().unwrap()).abs() < 1e-5, "{fb} vs Blender 5's {tf}");
        }
    }
}

#[test]
fn blackbody_colours_match_cycles_blackbody_node() {
    // zonal computes the blackbody colour from Planck's law and the CIE 1931 observer; Cycles
    // evaluates a fit to it. Rendered by Cycles itself (an Emission plane of the Blackbody
    // node's colour), the two agree to 0.2 % of the colour's largest component over 800-10,000 K.
    let Some(exe) = blender() else { return };
    let dir = tempdir("blender-blackbody");
    let temps = [800.0, 1000.0, 1200.0, 1500.0, 1800.0, 2000.0, 2500.0, 3000.0, 4000.0, 6500.0, 10000.0];
    let mut args = vec!["--out".to_string(), dir.path().display().to_string()];
    args.extend(temps.iter().map(|t| format!("{t}")));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = blender_ok(&exe, dir.path(), None, "tools/blender/tests/blackbody.py", &args);
    let text = String::from_utf8_lossy(&o.stdout);
    let line = text.lines().find_map(|l| l.strip_prefix("BLACKBODY ")).unwrap_or_else(|| panic!("no BLACKBODY line in:\n{text}"));
    let cycles: serde_json::Value = serde_json::from_str(line).unwrap();
    for t in temps {
        let want: Vec<f64> = cycles[format!("{t:.1}")].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let ours = zonal_media::blackbody::colour(t);
        let tol = 2e-3 * want.iter().cloned().fold(0.0, f64::max);
        for k in 0..3 {
            assert!((ours[k] - want[k]).abs() <= tol, "T {t} K, band {k}: zonal {ours:?}, Cycles {want:?}");
        }
    }
}

const SET_VOLUME: &str = "tools/blender/tests/set_volume.py";

/// The medium of an export's scene file.
fn medium(export: &Path) -> serde_json::Value {
    let scene = read_json(&export.join("scene.json"));
    assert_eq!(scene["media"].as_array().map(|m| m.len()), Some(1), "{scene}");
    scene["media"][0].clone()
}

/// Fire as Cycles draws it (issue 28), on a baked quick_smoke(style='FIRE') shot whose domain
/// has flame ignition 1.2 and maximum temperature 2.6: Blender's own material (Principled Volume,
/// density 5, Blackbody Intensity 1, Temperature 1000, Temperature Attribute 'temperature') gives
/// blackbody with T = 1000 (1.2 + 1.4 flame) where flame > 0.01, and no old 'emission'; a
/// hand-built Emission (Attribute 'flame' x 20, colour (1, 0.5, 0.25)) + Volume Absorption and
/// Volume Scatter (each Attribute 'density' x 5, the scatter's colour 0.5 and anisotropy 0.3)
/// gives radiance = flame x (20, 10, 5), Kt = 7.5 density, albedo 1/3, and the anisotropy warning;
/// the Color Attribute is a warning too. Measured (2 loaded cores): about 15 s.
#[test]
fn fire_exports_as_cycles_draws_it_blackbody_and_radiance() {
    let Some(exe) = blender() else { return };
    let d = tempdir("blender-fire");
    let p = d.path();
    blender_ok(&exe, p, None, SHOT, &["--out", "shot", "--fire", "--width", "64", "--height", "36"]);
    let blend = p.join("shot/shot.blend");
    blender_ok(&exe, p, Some(&blend), EXPORT, &["--out", "quick/scene.json", "--frame", "2"]);
    let m = medium(&p.join("quick"));
    assert_eq!(m["kt"], serde_json::json!({"grid": "density", "scale": [5.0, 5.0, 5.0]}), "{m}");
    assert_eq!(m["albedo"], serde_json::json!([0.5, 0.5, 0.5]), "{m}");
    assert_eq!(
        m["blackbody"],
        serde_json::json!({"temperature": {"grid": "flame", "offset": 1200.0, "scale": 1400.0, "above": 0.01}, "intensity": 1.0, "tint": [1.0, 1.0, 1.0]}),
        "{m}"
    );
    assert!(m.get("emission").is_none() && m.get("radiance").is_none(), "{m}");

    for (kind, want_warn) in [("hand", "ShaderNodeVolumeScatter 'Volume Scatter': Anisotropy 0.3 is exported as isotropic scattering"), ("colour-attribute", "Color Attribute 'color' is not exported")] {
        let b = p.join(format!("{kind}.blend"));
        blender_ok(&exe, p, Some(&blend), SET_VOLUME, &["--volume", kind, "--out", b.to_str().unwrap()]);
        let o = blender_ok(&exe, p, Some(&b), EXPORT, &["--out", &format!("{kind}/scene.json"), "--frame", "2"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.lines().any(|l| l.starts_with("[warn] zonal_export: fluid domain 'Smoke Domain'") && l.contains(want_warn)), "{kind}: no warning {want_warn:?}:\n{err}");
        let m = medium(&p.join(kind));
        if kind == "hand" {
            assert_eq!(m["radiance"], serde_json::json!({"grid": "flame", "scale": [20.0, 10.0, 5.0]}), "{m}");
            assert_eq!(m["kt"], serde_json::json!({"grid": "density", "scale": [7.5, 7.5, 7.5]}), "{m}");
            let alb = v3(&m["albedo"]);
            assert!(alb.iter().all(|a| (a - 1.0 / 3.0).abs() < 1e-9), "{m}");
            assert!(m.get("blackbody").is_none() && m.get("emission").is_none(), "{m}");
        } else {
            assert!(m["blackbody"].is_object(), "{m}");
        }
    }
}

/// A constant Emission Strength (2, white) on quick fire's Principled Volume glows over Cycles'
/// volume bounds: the export is `cycles_bounds` seeded by the grids the shader reads (Density
/// Attribute 'density' above the domain's Empty Space, Temperature Attribute 'temperature', which
/// is flame > 0.01), padded by 1 (Linear); zonal's blocks are those Blender's own dense grids give
/// (`cycles_bounds.py`, the rule of Cycles' VolumeMeshBuilder), and the kept medium's world box
/// is theirs to 1e-6 m. Likewise Blackbody Intensity 1 with an empty Temperature Attribute:
/// `cycles_bounds.blackbody` at T0 = 1000 K, seeded by the density alone. Measured: about 20 s.
#[test]
fn a_constant_volume_emission_exports_over_cycles_volume_bounds() {
    let Some(exe) = blender() else { return };
    let d = tempdir("blender-bounds");
    let p = d.path();
    blender_ok(&exe, p, None, SHOT, &["--out", "shot", "--fire", "--width", "64", "--height", "36"]);
    let b = p.join("emission.blend");
    blender_ok(&exe, p, Some(&p.join("shot/shot.blend")), SET_VOLUME, &["--volume", "emission", "--out", b.to_str().unwrap()]);
    blender_ok(&exe, p, Some(&b), EXPORT, &["--out", "export/scene.json", "--frame", "2"]);
    blender_ok(&exe, p, Some(&b), "tools/blender/tests/cycles_bounds.py", &["--out", "bounds.json", "--frame", "2", "--attributes", "density,temperature"]);
    let truth = read_json(&p.join("bounds.json"));
    let m = medium(&p.join("export"));
    let clip = truth["clipping"].as_f64().unwrap();
    assert_eq!(
        m["cycles_bounds"],
        serde_json::json!({"grids": [{"grid": "density", "above": clip}, {"grid": "flame", "above": 0.01}], "padding": 1, "radiance": [2.0, 2.0, 2.0]}),
        "{m}"
    );
    assert!(m.get("radiance").is_none(), "{m}");
    let check = |dir: &str, truth: &serde_json::Value| {
        let s = p.join(dir).join("scene.json");
        run_ok(p, "zonal-voxelize", &["--scene", s.to_str().unwrap(), "-o", &format!("{dir}.zel"), "--quiet"]);
        let r = &read_json(&p.join(format!("{dir}.zel.report.json")))["media"][0];
        let blocks = truth["blocks"].as_array().unwrap().len() as u64;
        assert!(blocks > 4, "the bake made almost no smoke: {truth}");
        assert_eq!(r["cycles_bounds_blocks"].as_u64(), Some(blocks), "{dir}: {r} vs Blender's {blocks} blocks");
        for k in 0..2 {
            let (ours, theirs) = (v3(&r["bounds"][k]), v3(&truth["world_box"][k]));
            assert!((0..3).all(|i| (ours[i] - theirs[i]).abs() < 1e-6), "{dir}: kept box {} vs Blender's blocks {}", r["bounds"], truth["world_box"]);
        }
    };
    check("export", &truth);
    // Blackbody with an empty Temperature Attribute: T0 = 1000 K over the bounds, which only the
    // density seeds now (the shader reads no temperature).
    let b = p.join("no-temperature.blend");
    blender_ok(&exe, p, Some(&p.join("shot/shot.blend")), SET_VOLUME, &["--volume", "no-temperature", "--out", b.to_str().unwrap()]);
    blender_ok(&exe, p, Some(&b), EXPORT, &["--out", "no-temperature/scene.json", "--frame", "2"]);
    blender_ok(&exe, p, Some(&b), "tools/blender/tests/cycles_bounds.py", &["--out", "bounds-nt.json", "--frame", "2", "--attributes", "density"]);
    let m = medium(&p.join("no-temperature"));
    assert_eq!(
        m["cycles_bounds"],
        serde_json::json!({"grids": [{"grid": "density", "above": clip}], "padding": 1, "blackbody": {"temperature": 1000.0, "intensity": 1.0, "tint": [1.0, 1.0, 1.0]}}),
        "{m}"
    );
    assert!(m.get("blackbody").is_none(), "{m}");
    check("no-temperature", &read_json(&p.join("bounds-nt.json")));
}

/// What a fire material cannot give zonal is refused (exit 2, one line naming the domain and the
/// fix, nothing written): blackbody with the Temperature Attribute 'heat' (no grid zonal maps), a
/// constant Emission Strength with a Color Attribute (its vector grid is part of Cycles' bounds),
/// a texture driving a density, a constant density (the Density Attribute emptied: it fills
/// Cycles' volume bounds, empty voxels too). Measured: about 12 s.
#[test]
fn fire_materials_zonal_cannot_express_are_refused_with_the_fix() {
    let Some(exe) = blender() else { return };
    let d = tempdir("blender-fire-refusals");
    let p = d.path();
    blender_ok(&exe, p, None, SHOT, &["--out", "shot", "--fire", "--width", "64", "--height", "36"]);
    let blend = p.join("shot/shot.blend");
    for (kind, want, fix) in [
        ("heat-temperature", "Blackbody Intensity 1.0 with Temperature Attribute 'heat', which is not a grid zonal can map", "set Temperature Attribute to 'temperature'"),
        ("emission-colour-attribute", "a constant emission glows over Cycles' volume bounds, and the shader reads the 'color' attribute", "clear it"),
        ("texture", "ShaderNodeVolumeAbsorption 'Volume Absorption': Density is driven by a ShaderNodeTexNoise node", "bake the field into the domain's grids or unlink it"),
        ("constant-density", "a constant scattering", "link an Attribute node 'density' (times a constant) to it, or set it to 0"),
    ] {
        let b = p.join(format!("{kind}.blend"));
        blender_ok(&exe, p, Some(&blend), SET_VOLUME, &["--volume", kind, "--out", b.to_str().unwrap()]);
        let o = blender_run(&exe, p, Some(&b), EXPORT, &["--out", &format!("{kind}/scene.json"), "--frame", "2"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{kind}: {err}");
        let line = err.lines().find(|l| l.starts_with("zonal_export: error: fluid domain 'Smoke Domain'")).unwrap_or_else(|| panic!("{kind}: no error line: {err}"));
        assert!(line.contains(want) && line.contains(fix), "{kind}: {line}");
        assert!(!p.join(kind).exists(), "{kind}: an export was written despite the error");
    }
}

/// A domain with Noise: Cycles renders the upres grids, so the export is the noise cache
/// (density_noise at half the voxel), and zonal reads exactly Blender's upres density_grid: its
/// non-zero and kept cell counts and the kept cells' world box (to 1e-6 m). Measured: about 15 s.
#[test]
fn a_noise_domain_exports_the_upres_grids_blender_renders() {
    let Some(exe) = blender() else { return };
    let d = tempdir("blender-noise");
    let p = d.path();
    blender_ok(&exe, p, None, SHOT, &["--out", "shot", "--noise", "--width", "64", "--height", "36"]);
    let blend = p.join("shot/shot.blend");
    blender_ok(&exe, p, Some(&blend), EXPORT, &["--out", "export/scene.json", "--frame", "2"]);
    blender_ok(&exe, p, Some(&blend), TRUTH, &["--out", "truth.json", "--frame", "2"]);
    let m = medium(&p.join("export"));
    assert_eq!(m["kt"]["grid"], "density_noise", "{m}");
    assert!(m["file"].as_str().unwrap().contains("fluid_noise_0002"), "{m}");
    let t = read_json(&p.join("truth.json"));
    let dom = &t["domain"];
    assert_eq!(dom["resolution"], serde_json::json!([48, 32, 48]), "{dom}");
    let s = p.join("export/scene.json");
    set_interpolation(&s, "box");
    run_ok(p, "zonal-voxelize", &["--scene", s.to_str().unwrap(), "-o", "elements.zel", "--quiet"]);
    let rep = read_json(&p.join("elements.zel.report.json"));
    let r = &rep["media"][0];
    assert!(dom["cells_kept"].as_u64().unwrap() > 100, "the bake made almost no smoke: {dom}");
    assert_eq!(r["voxels_read"]["density_noise"], dom["cells_nonzero"], "{r} vs {dom}");
    assert_eq!(r["voxels_kept"], dom["cells_kept"], "{r} vs {dom}");
    for k in 0..2 {
        let (ours, theirs) = (v3(&r["bounds"][k]), v3(&dom["kept_world_box"][k]));
        assert!((0..3).all(|i| (ours[i] - theirs[i]).abs() < 1e-6), "smoke box {} vs Blender's upres cells {}", r["bounds"], dom["kept_world_box"]);
    }
}

#[test]
fn the_add_on_exports_the_same_scene_as_the_command_line() {
    // tools/blender/zonal_export.py is also a Blender add-on (File > Export > zonal scene): loaded
    // as a module, registered, its operator in the File > Export menu, it writes the same files
    // as the command line with the same options, and refuses with the exporter's own message.
    let Some(exe) = blender() else { return };
    let d = tempdir("blender-addon");
    let p = d.path();
    blender_ok(&exe, p, None, SHOT, &["--out", "shot", "--no-smoke", "--width", "64", "--height", "36"]);
    let blend = p.join("shot/shot.blend");
    let o = blender_ok(&exe, p, Some(&blend), "tools/blender/tests/addon.py", &["--out", "addon/scene.json", "--patch-size", "0.5"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("ADDON menu=True result=['FINISHED']"), "{text}");
    blender_ok(&exe, p, Some(&blend), EXPORT, &["--out", "cli/scene.json", "--patch-size", "0.5"]);
    let (a, c) = (read_json(&p.join("addon/scene.json")), read_json(&p.join("cli/scene.json")));
    assert_eq!(a, c, "the add-on and the command line wrote different scenes");
    let files = |dir: &str| {
        let mut v: Vec<String> = std::fs::read_dir(p.join(dir)).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        v.sort();
        v
    };
    assert_eq!(files("addon"), files("cli"));
    let o = blender_ok(&exe, p, Some(&blend), "tools/blender/tests/addon.py", &["--out", "refused/scene.json", "--no-camera"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("result=['CANCELLED']") && text.contains("has no active camera: set Scene > Camera"), "{text}");
    assert!(!p.join("refused").exists(), "a refused export wrote files");
}
