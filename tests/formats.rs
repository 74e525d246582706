//! zonal-inspect on real artifacts: the header as text and as JSON, and a refused file.

use crate::util::{read_json, run, run_ok, tempdir};
use zonal_format::solution::{self, SolutionInfo};
use zonal_format::Hasher;

#[test]
fn inspect_prints_headers_and_refuses_corrupt_files() {
    let dir = tempdir("formats");
    let p = dir.path().join("solution-R.zsol");
    let info = SolutionInfo { band: "R".into(), band_index: 0, patches: 2, zones: 1, method: "cg".into() };
    solution::write(&p, "test", Hasher::new("x").finish(), &["R".into()], &info, solution::SolutionData { radiosity: &[1.0, 2.0, 3.0], incident: &[0.0; 3], incident_direct: &[0.0; 3] }).unwrap();
    let o = run_ok(dir.path(), "zonal-inspect", &["--verify", "solution-R.zsol"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("SOLUTION artifact, format version 2") && text.contains("(verified)") && text.contains("radiosity"), "{text}");
    let o = run_ok(dir.path(), "zonal-inspect", &["--json", "solution-R.zsol"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["kind"], "SOLUTION");
    assert_eq!(v["sections"][0]["name"], "radiosity");
    assert_eq!(v["sections"][0]["offset"].as_u64().unwrap() % 256, 0);
    assert_eq!(v["info"]["band"], "R");
    // numpy reads it the documented way: offset, dtype <f8, shape.
    let off = v["sections"][0]["offset"].as_u64().unwrap() as usize;
    let bytes = std::fs::read(&p).unwrap();
    let b1 = f64::from_le_bytes(bytes[off + 8..off + 16].try_into().unwrap());
    assert_eq!(b1, 2.0);
    std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
    let o = run(dir.path(), "zonal-inspect", &["solution-R.zsol"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("truncated or corrupt; rerun zonal-solve (make solve)"), "{err}");
    let _ = read_json; // (used by other modules)

    // A foreign file names what zonal-inspect reads; a stage report is printed, not taken for a scene.
    std::fs::write(dir.path().join("image.exr"), b"v/1\x01not ours").unwrap();
    let o = run(dir.path(), "zonal-inspect", &["image.exr"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("not a zonal artifact (bad magic bytes); zonal-inspect reads ELEMENTS, FACTORS, SOLUTION"), "{err}");
    let mut report = zonal_format::report::Report::new("zonal-solve");
    report.set("iterations", 14).left_out("zones", "the scene has no medium");
    report.write(&p, 0.5).unwrap();
    let o = run_ok(dir.path(), "zonal-inspect", &["solution-R.zsol.report.json"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("report of zonal-solve (0.5 s)") && text.contains("left out: zones: the scene has no medium") && text.contains("iterations"), "{text}");
    std::fs::write(dir.path().join("x.report.json"), r#"{"stage": "zonal-solve"}"#).unwrap();
    let o = run(dir.path(), "zonal-inspect", &["x.report.json"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a zonal stage report: it has no `seconds` field"));
}

/// `--bands` and `--files` print what the Makefile needs from a scene (no python3 needed).
#[test]
fn inspect_lists_a_scenes_bands_and_files_for_make() {
    let root = crate::util::root();
    let out = |args: &[&str]| String::from_utf8(run_ok(&root, "zonal-inspect", args).stdout).unwrap().trim_end().to_string();
    assert_eq!(out(&["--bands", "scenes/cornell-clear.json"]), "R G B");
    assert_eq!(out(&["--files", "scenes/cornell-clear.json"]), "scenes/dolly-60.json");
    assert_eq!(out(&["--files", "scenes/blender-fire.json"]), "scenes/data/fire_zip_full_f030.vdb");
    // A scene that does not load is an error, not an empty list.
    let dir = crate::util::tempdir("inspect-bands");
    std::fs::write(dir.path().join("bad.json"), "{\"bands\": 3}").unwrap();
    let o = crate::util::run(dir.path(), "zonal-inspect", &["--bands", "bad.json"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `schemas/reports/*.schema.json` are generated from the report types of `zonal_format::reports`;
/// `UPDATE_EXPECT=1` rewrites them.
#[test]
fn checked_in_report_schemas_match_the_types() {
    let dir = crate::util::root().join("schemas/reports");
    let schemas = zonal_format::reports::schemas();
    if std::env::var_os("UPDATE_EXPECT").is_some() {
        std::fs::create_dir_all(&dir).unwrap();
        for (file, now) in &schemas {
            std::fs::write(dir.join(file), now).unwrap();
        }
    }
    for (file, now) in &schemas {
        let checked_in = std::fs::read_to_string(dir.join(file)).unwrap_or_default();
        assert!(checked_in == *now, "schemas/reports/{file} drifted from the report types (crates/format/src/reports.rs): run `UPDATE_EXPECT=1 make test` and commit it");
    }
    let mut on_disk: Vec<String> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    on_disk.sort();
    let mut expected: Vec<String> = schemas.iter().map(|(f, _)| f.to_string()).collect();
    expected.sort();
    assert_eq!(on_disk, expected, "schemas/reports/ holds a schema of no report type");
}
