//! The fuzz harness (tools/zonal-fuzz): it catches what it must, a short fixed-seed run of every
//! target finds nothing, and every committed finding stays fixed. `make fuzz` is the long run.

use crate::util::{bin, root, tempdir};
use std::process::Command;

const TARGETS: [&str; 8] = ["scene", "camera_path", "obj", "vdb", "elements", "factors", "solution", "container"];

#[test]
fn fuzz_harness_records_panics_aborts_and_hangs() {
    // Each input runs in a memory-limited child: a panic is reported, a huge allocation aborts the
    // child (not the harness), a hang runs into the per-input timeout; an ordinary input passes.
    let t = tempdir("fuzz-self");
    let inputs: Vec<_> = ["panic", "alloc", "hang", "fine"]
        .iter()
        .map(|n| {
            let p = t.path().join(n);
            std::fs::write(&p, n).unwrap();
            p
        })
        .collect();
    let o = Command::new(bin("zonal-fuzz")).args(["--target", "selftest", "--timeout-ms", "1500", "--mem-mb", "512", "--replay"]).args(&inputs).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    for (name, want) in [("panic", ": panic: panicked at"), ("alloc", ": abort: the child died"), ("hang", ": hang: no answer in 1500 ms"), ("fine", ": accepted")] {
        let line = out.lines().find(|l| l.contains(&format!("/{name}: "))).unwrap_or_else(|| panic!("no line for {name}:\n{out}"));
        assert!(line.contains(want), "{name}: want {want:?}, got {line}");
    }
    assert!(out.contains("memory allocation of 1099511627776 bytes failed"), "{out}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("3 of 4 inputs still fail"));
}

#[test]
fn short_fuzz_run_of_every_target_finds_nothing() {
    let t = tempdir("fuzz-short");
    let save = t.path().join("found");
    let json = t.path().join("summary.json");
    let o = Command::new(bin("zonal-fuzz"))
        .current_dir(root())
        .args(["--count", "1500", "--seed", "1", "--quiet", "--save"])
        .arg(&save)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "zonal-fuzz found failures or failed:\n{}\n{}", String::from_utf8_lossy(&o.stderr), String::from_utf8_lossy(&o.stdout));
    let s = crate::util::read_json(&json);
    assert_eq!(s["failures"], 0);
    let rows = s["targets"].as_array().unwrap();
    assert_eq!(rows.len(), TARGETS.len());
    for (r, name) in rows.iter().zip(TARGETS) {
        assert_eq!(r["target"], name);
        assert_eq!(r["inputs"], 1500, "{r}");
        for k in ["panics", "aborts", "hangs", "guard_panics"] {
            assert_eq!(r[k], 0, "{name}: {k}: {r}");
        }
        // The mutations reach both sides: some inputs are still accepted, most are refused.
        let (acc, refused) = (r["accepted"].as_u64().unwrap(), r["refused"].as_u64().unwrap());
        assert!(acc >= 15 && refused >= 150 && acc + refused == 1500, "{name}: {acc} accepted, {refused} refused");
    }
    assert!(!save.exists(), "failing inputs were saved under {}", save.display());
}

#[test]
fn committed_fuzz_findings_stay_fixed() {
    let dir = root().join("tests/data/fuzz");
    let mut replayed = 0;
    for target in TARGETS {
        let d = dir.join(target);
        let Ok(rd) = std::fs::read_dir(&d) else { continue };
        let mut files: Vec<_> = rd.map(|e| e.unwrap().path()).filter(|p| !p.to_string_lossy().ends_with(".recipe.json") && !p.ends_with("README.md")).collect();
        files.sort();
        if files.is_empty() {
            continue;
        }
        let o = Command::new(bin("zonal-fuzz")).args(["--target", target, "--replay"]).args(&files).output().unwrap();
        assert!(o.status.success(), "{target}: a committed finding fails again:\n{}", String::from_utf8_lossy(&o.stdout));
        replayed += files.len();
    }
    assert!(replayed >= 2, "only {replayed} committed findings under {}", dir.display());
    // The two container findings, independently: zonal-inspect refuses them with exit 2 and a
    // one-line error (before the fix: a panic, and a section whose shape product wrapped to its size).
    for (file, want) in [
        ("solution/panic-meta-len-wraps.zsol", "header offsets meta 128+18446744073709551516, data 1280, length 2024 are inconsistent; rerun zonal-solve"),
        ("container/accepted-shape-product-wraps.zsol", "section radiosity (offset 1280, 232 bytes, shape [29, 2305843009213693953]) is out of bounds or inconsistent"),
    ] {
        let o = Command::new(bin("zonal-inspect")).arg(dir.join(file)).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file}: {err}");
        assert!(err.contains(want) && err.lines().count() == 1, "{file}: {err}");
    }
}

#[test]
fn vdb_files_that_made_vdb_rs_abort_are_refused_by_the_stage() {
    // Found by zonal-fuzz with our own walk switched off: vdb-rs allocated what the file declared
    // (an abort) or panicked. zonal-voxelize now refuses them with one line, exit 2.
    let t = tempdir("fuzz-vdb");
    for (file, grid, want) in [
        ("abort-2e44ad66dbe22c13.vdb", "shadow", "grid \"shadow\": root node 0 at byte 8921: an uncompressed block of 1131462124294396398 bytes where 32768 values take 131072: the file is truncated or corrupt"),
        ("abort-306a5f62270fbc44.vdb", "shadow", "grid \"shadow\": length of transform name at byte 571 is 2147483647, more than the 9923 bytes left can hold (limit 65536)"),
        ("guard-c82780665b90c21b.vdb", "flame", "grid \"flame\": tree at byte 708 has 0 buffers; vdb-rs 0.6 reads single-buffer trees only"),
        ("guard-36078e3f979222a2.vdb", "flame", "grid \"flame\": has transform \"Uniform\"; vdb-rs 0.6 reads only UniformScaleMap"),
    ] {
        let path = root().join("tests/data/fuzz/vdb").join(file);
        let mut v = crate::fixtures::shipped("blender-fire");
        v["media"][0]["file"] = path.display().to_string().into();
        v["media"][0]["kt"]["grid"] = grid.into();
        v["media"][0].as_object_mut().unwrap().remove("emission");
        v["camera_paths"] = serde_json::json!([]);
        std::fs::write(t.path().join("scene.json"), v.to_string()).unwrap();
        let o = crate::util::run(t.path(), "zonal-voxelize", &["--scene", "scene.json", "-o", "elements.zel"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file}: {err}");
        let lines: Vec<&str> = err.lines().filter(|l| !l.starts_with("[info]")).collect();
        assert_eq!(lines.len(), 1, "{file}: {err}");
        assert!(lines[0].starts_with(&format!("zonal-voxelize: error: {}: ", path.display())) && lines[0].contains(want), "{file}: want {want:?}, got {}", lines[0]);
        assert!(!t.path().join("elements.zel").exists());
    }
}
