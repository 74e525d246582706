//! The Makefile pipeline on a small scene: everything runs once; a second `make` does nothing but
//! zonal-voxelize's check; a changed reflectance reruns solve and render but not the factors;
//! elements newer than the scene but made from other inputs are remade; a changed Kt recomputes
//! the factors; a new camera path reruns only the render.

use crate::fixtures::{coarse_fog, write_pretty};
use crate::util::{bin, read_json, root};
use std::path::Path;
use std::process::Command;

/// cornell-fog, coarse, with a 24 x 24 camera and no camera path.
fn small_scene(dir: &Path, reflectance: f64, kt: f64) {
    let mut v = coarse_fog(256, 24);
    v["materials"]["white"]["reflectance"] = serde_json::json!(reflectance);
    v["media"][0]["kt"] = serde_json::json!(kt);
    v["camera_paths"] = serde_json::json!([]);
    write_pretty(dir, "scene.json", &v);
}

/// Runs make in the repository with the tools already built; returns the recipe lines it ran.
fn make(dir: &Path, extra: &[&str]) -> String {
    let bin_dir = bin("zonal-voxelize").parent().unwrap().to_path_buf();
    let mut c = Command::new("make");
    c.current_dir(root()).arg("--no-print-directory").arg("NO_BUILD=1").arg(format!("BIN={}", bin_dir.display()));
    c.arg(format!("SCENE={}", dir.join("scene.json").display())).arg(format!("OUT={}", dir.join("out").display()));
    c.arg("STAGE_FLAGS=--quiet").args(extra);
    let o = c.output().expect("make runs");
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "make {extra:?} failed:\n{out}\n{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn ran(log: &str, tool: &str) -> bool {
    log.lines().any(|l| l.contains(&format!("/{tool} ")))
}

fn report(dir: &Path, name: &str) -> serde_json::Value {
    read_json(&dir.join("out").join(name))
}

#[test]
fn make_reruns_only_stale_stages() {
    let tmp = crate::util::tempdir("pipeline");
    let d = tmp.path();
    small_scene(d, 0.7, 1.5);
    let log = make(d, &[]);
    for t in ["zonal-voxelize", "zonal-formfactors", "zonal-solve", "zonal-render"] {
        assert!(ran(&log, t), "{t} did not run:\n{log}");
    }
    for b in ["R", "G", "B"] {
        assert!(d.join(format!("out/solution-{b}.zsol")).exists());
    }
    assert!(d.join("out/images/main/0000.exr").exists() && d.join("out/images/main/0000.png").exists());
    let factors_report = report(d, "factors.zff.report.json");
    let solve_report = report(d, "solution-R.zsol.report.json");

    // Nothing changed: nothing runs but zonal-voxelize's own check (Make runs it every time, and
    // it leaves a current file's time alone).
    let settled = |log: &str| log.lines().filter(|l| l.contains("zonal-")).all(|l| l.contains("/zonal-voxelize "));
    let log = make(d, &[]);
    assert!(settled(&log), "a second make ran stages:\n{log}");

    // A changed reflectance: the factors stage only checks its hash; solve and render rerun.
    std::thread::sleep(std::time::Duration::from_millis(1100));
    small_scene(d, 0.5, 1.5);
    let log = make(d, &[]);
    assert!(ran(&log, "zonal-solve") && ran(&log, "zonal-render"), "{log}");
    assert_eq!(report(d, "factors.zff.report.json"), factors_report, "the factors were recomputed for a colour change");
    assert_ne!(report(d, "solution-R.zsol.report.json"), solve_report, "the solve did not rerun");
    let log = make(d, &[]);
    assert!(settled(&log), "make is not settled after a colour change:\n{log}");

    // Elements that no longer match the scene although they are newer than it (what a new zonal
    // that makes elements differently leaves behind): made for another reflectance by hand, the
    // scene then written back and dated an hour earlier. Times alone would keep them; the
    // elements' input hash remakes them, and the stages after them follow.
    small_scene(d, 0.6, 1.5);
    crate::util::run_ok(d, "zonal-voxelize", &["--scene", "scene.json", "-o", "out/elements.zel", "--quiet"]);
    small_scene(d, 0.5, 1.5);
    let hour_ago = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
    std::fs::File::options().append(true).open(d.join("scene.json")).unwrap().set_modified(hour_ago).unwrap();
    let log = make(d, &[]);
    assert!(ran(&log, "zonal-solve") && ran(&log, "zonal-render"), "{log}");
    assert!(settled(&make(d, &[])));

    // A changed extinction coefficient: the factors are recomputed.
    std::thread::sleep(std::time::Duration::from_millis(1100));
    small_scene(d, 0.5, 2.0);
    make(d, &[]);
    assert_ne!(report(d, "factors.zff.report.json"), factors_report, "a new Kt must recompute the factors");

    // A new camera path: only the render runs.
    let path = d.join("orbit.json");
    std::fs::write(&path, r#"{"name": "orbit", "frames": [
        {"eye": [0.5, 0.5, 2.2], "look_at": [0.5, 0.5, 0.5], "vfov_deg": 40, "width": 16, "height": 16},
        {"eye": [0.6, 0.5, 2.1], "look_at": [0.5, 0.5, 0.5], "vfov_deg": 40, "width": 16, "height": 16}]}"#).unwrap();
    let log = make(d, &["render", &format!("CAMERAS={}", path.display())]);
    assert!(ran(&log, "zonal-render"), "{log}");
    // zonal-voxelize only checks (it runs every time); nothing between it and the render runs.
    for t in ["zonal-formfactors", "zonal-solve"] {
        assert!(!ran(&log, t), "{t} ran for a new camera path:\n{log}");
    }
    assert!(d.join("out/images/orbit/0001.exr").exists());
}

/// A stage run by hand after the scene changed, without zonal-voxelize, refuses the old elements
/// (instead of silently using the old materials) and names the stage to rerun.
#[test]
fn later_stages_refuse_elements_of_an_edited_scene() {
    use crate::util::{run, run_ok};
    let tmp = crate::util::tempdir("edited-scene");
    let d = tmp.path();
    small_scene(d, 0.7, 1.5);
    run_ok(d, "zonal-voxelize", &["--scene", "scene.json", "-o", "elements.zel", "--quiet"]);
    run_ok(d, "zonal-formfactors", &["--scene", "scene.json", "--elements", "elements.zel", "-o", "factors.zff", "--quiet"]);
    small_scene(d, 0.5, 1.5);
    let solve = ["--scene", "scene.json", "--elements", "elements.zel", "--factors", "factors.zff", "--band", "R", "-o", "solution-R.zsol", "--quiet"];
    let render = ["--scene", "scene.json", "--elements", "elements.zel", "--solutions", ".", "--images", "images", "--report", "r.json", "--quiet"];
    for (tool, args) in [("zonal-solve", &solve[..]), ("zonal-formfactors", &["--scene", "scene.json", "--elements", "elements.zel", "-o", "f2.zff", "--quiet"][..]), ("zonal-render", &render[..])] {
        let o = run(d, tool, args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{tool}: {err}");
        assert!(err.contains("the elements do not belong to scene.json as it is now") && err.contains("rerun zonal-voxelize"), "{tool}: {err}");
    }
    assert!(!d.join("solution-R.zsol").exists() && !d.join("f2.zff").exists());
}

/// A factors file with 50 bytes changed inside its data (a flipped-bits copy on network storage):
/// every consumer checks the CRC when it opens an artifact, so zonal-solve refuses it naming the
/// file and the stage to rerun (exit 2, no solution written); `--no-verify` takes it anyway; and
/// `make` does not take it as current: it recomputes the factors, and the pipeline finishes.
#[test]
fn a_corrupt_artifact_is_refused_and_remade() {
    let tmp = crate::util::tempdir("pipeline-corrupt");
    let d = tmp.path();
    small_scene(d, 0.7, 1.5);
    make(d, &[]);
    let ff = d.join("out/factors.zff");
    let mut bytes = std::fs::read(&ff).unwrap();
    let data = u64::from_le_bytes(bytes[40..48].try_into().unwrap()) as usize;
    let n = bytes.len() - data;
    for k in 0..50u64 {
        // A fixed scatter of positions over the data (splitmix-like steps).
        let i = data + ((k.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 11) as usize % n);
        bytes[i] ^= 0x5a;
    }
    std::fs::write(&ff, &bytes).unwrap();
    let scene = d.join("scene.json");
    let args = |out: &str, extra: &[&str]| {
        let mut v: Vec<String> = ["--scene", scene.to_str().unwrap(), "--elements", d.join("out/elements.zel").to_str().unwrap(), "--factors", ff.to_str().unwrap(), "--band", "R", "-o", out, "--quiet", "--force"].iter().map(|s| s.to_string()).collect();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let o = Command::new(bin("zonal-solve")).args(args(d.join("trusted-R.zsol").to_str().unwrap(), &["--no-verify"])).output().unwrap();
    assert!(!String::from_utf8_lossy(&o.stderr).contains("checksum"), "--no-verify still checked");
    let o = Command::new(bin("zonal-solve")).args(args(d.join("bad-R.zsol").to_str().unwrap(), &[])).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("factors.zff") && err.contains("checksum") && err.contains("rerun zonal-formfactors"), "{err}");
    assert!(!d.join("bad-R.zsol").exists());
    // Moved aside, not lost.
    assert_eq!(std::fs::read(d.join("out/factors.zff.corrupt")).unwrap(), bytes);
    assert!(!ff.exists());
    // make: the corrupt factors are not current, so they are made again, and everything after.
    let log = make(d, &[]);
    assert!(ran(&log, "zonal-formfactors"), "the corrupt factors were taken as current:\n{log}");
    let o = Command::new(bin("zonal-inspect")).args(["--verify", ff.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `--quiet` prints only warnings and errors: no `[info]` line (without it, the stages print their
/// one-line summaries).
#[test]
fn quiet_stages_print_no_info_lines() {
    let tmp = crate::util::tempdir("pipeline-quiet");
    let d = tmp.path();
    small_scene(d, 0.7, 1.5);
    let s = d.join("scene.json");
    let e = d.join("elements.zel");
    let f = d.join("factors.zff");
    let run = |tool: &str, args: &[&str], env: Option<&str>| {
        let mut c = Command::new(bin(tool));
        c.args(args).env_remove("ZONAL_LOG");
        if let Some(l) = env {
            c.env("ZONAL_LOG", l);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{tool}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let (s, e, f) = (s.to_str().unwrap(), e.to_str().unwrap(), f.to_str().unwrap());
    for (tool, args) in [("zonal-voxelize", vec!["--scene", s, "-o", e, "--quiet", "--force"]), ("zonal-formfactors", vec!["--scene", s, "--elements", e, "-o", f, "--quiet", "--force"])] {
        let err = run(tool, &args, None);
        assert!(!err.contains("[info]"), "{tool} --quiet printed: {err}");
        let loud: Vec<&str> = args.iter().copied().filter(|a| *a != "--quiet").collect();
        let err = run(tool, &loud, None);
        assert!(err.contains("[info]"), "{tool} without --quiet printed no [info] line: {err}");
    }
}

/// The Makefile needs no python3 (nor anything else on PATH): with an empty PATH and the tools
/// given by BIN, `make` reads the scene through zonal-inspect and runs the whole chain.
#[test]
fn make_runs_with_an_empty_path() {
    let tmp = crate::util::tempdir("pipeline-no-path");
    let d = tmp.path();
    small_scene(d, 0.7, 1.5);
    let bin_dir = bin("zonal-voxelize").parent().unwrap().to_path_buf();
    let make = ["/usr/bin/make", "/bin/make"].into_iter().find(|p| Path::new(p).exists()).expect("GNU make in /usr/bin or /bin");
    let o = Command::new(make)
        .env_clear()
        .env("PATH", "/nonexistent")
        .current_dir(root())
        .args(["--no-print-directory", "NO_BUILD=1", "STAGE_FLAGS=--quiet"])
        .arg(format!("BIN={}", bin_dir.display()))
        .arg(format!("SCENE={}", d.join("scene.json").display()))
        .arg(format!("OUT={}", d.join("out").display()))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    for b in ["R", "G", "B"] {
        assert!(d.join(format!("out/solution-{b}.zsol")).exists(), "band {b} was not solved: the bands were not read");
    }
    assert!(d.join("out/images/main/0000.exr").exists());
}

/// Every report of a run reads back as its type (`zonal_format::reports`) and, written again from
/// the type, is the same JSON: the types hold every field the stages write, with its JSON type.
#[test]
fn reports_read_back_as_their_types() {
    use zonal_format::reports::*;
    macro_rules! same {
        ($t:ty, $p:expr) => {{
            let p: &Path = &$p;
            let v = read_json(p);
            let typed: StageReport<$t> = serde_json::from_value(v.clone()).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert_eq!(serde_json::to_value(&typed).unwrap(), v, "{}: the type does not write it back", p.display());
            assert!(typed.max_rss_bytes.is_some_and(|b| b > 1 << 20), "{}: max_rss_bytes {:?}", p.display(), typed.max_rss_bytes);
            typed
        }};
    }
    let tmp = crate::util::tempdir("typed-reports");
    let d = tmp.path();
    small_scene(d, 0.7, 1.5);
    make(d, &[]);
    let out = d.join("out");
    let v = same!(VoxelizeReport, out.join("elements.zel.report.json"));
    assert!(v.fields.grid.is_some() && !v.fields.media.is_empty());
    let f = same!(FormFactorsReport, out.join("factors.zff.report.json"));
    assert!(f.fields.smoothing.is_some() && f.fields.rays_per_element.is_some() && f.fields.hemicube_resolution.is_none());
    for b in ["R", "G", "B"] {
        assert!(same!(SolveReport, out.join(format!("solution-{b}.zsol.report.json"))).fields.converged);
    }
    same!(RenderReport, out.join("images/render.report.json"));
    // Shards, their merge, and the reference.
    let n = (v.fields.patches + v.fields.zones).to_string();
    let (scene, el) = (d.join("scene.json"), out.join("elements.zel"));
    let (scene, el) = (scene.to_str().unwrap(), el.to_str().unwrap());
    for (rows, name) in [(format!("0..{}", 10), "s0.zff"), (format!("10..{n}"), "s1.zff")] {
        crate::util::run_ok(d, "zonal-formfactors", &["--scene", scene, "--elements", el, "-o", name, "--rows", &rows, "--method", "hemicube", "--quiet"]);
        let s = same!(FormFactorsReport, d.join(format!("{name}.report.json")));
        assert!(s.fields.shard && s.fields.smoothing.is_none() && s.fields.hemicube_resolution.is_some());
    }
    crate::util::run_ok(d, "zonal-formfactors", &["merge", "-o", "merged.zff", "s0.zff", "s1.zff"]);
    assert_eq!(same!(MergeReport, d.join("merged.zff.report.json")).fields.merged_shards, 2);
    crate::util::run_ok(d, "zonal-reference", &["--scene", scene, "--elements", el, "--images", "ref", "--spp", "2", "--radiosity", "rad.json", "--radiosity-samples", "2", "--radiosity-elements", "0..3", "--quiet"]);
    let r = same!(ReferenceReport, d.join("ref/reference.report.json"));
    assert!(r.fields.radiosity.is_some() && !r.fields.frames.is_empty());
}
