use super::*;
use std::path::{Path, PathBuf};

pub(crate) fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
}

pub(crate) fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub(crate) fn vdb_dir() -> PathBuf {
    repo().join("tests/data/vdb")
}

pub(crate) fn scene_in(dir: &Path, media: &str, zone: f64) -> LoadedScene {
    let text = format!(
        r#"{{"bands": [{{"name": "R"}}, {{"name": "G"}}, {{"name": "B"}}],
            "materials": {{"w": {{"reflectance": 0.5}}}},
            "surfaces": [{{"type": "quad", "origin": [0,0,0], "edge_u": [1,0,0], "edge_v": [0,1,0], "material": "w"}}],
            "media": [{media}], "discretisation": {{"zone_size": {zone}}}}}"#
    );
    LoadedScene::from_str(&dir.join("scene.json"), &text).unwrap_or_else(|e| panic!("{e}"))
}

pub(crate) fn build_ok(s: &LoadedScene) -> (Elements, MediaStats) {
    let mut e = Elements { bands: s.band_names(), ..Default::default() };
    let st = build(s, &mut e, &zonal_core::memory::Budget::unlimited()).unwrap_or_else(|e| panic!("{e}"));
    e.check_shapes().unwrap();
    (e, st)
}

fn build_err(s: &LoadedScene) -> String {
    let mut e = Elements { bands: s.band_names(), ..Default::default() };
    build(s, &mut e, &zonal_core::memory::Budget::unlimited()).expect_err("expected an error").to_string()
}

#[test]
fn box_medium_gives_exact_zone_volumes_and_kt() {
    // cornell-thick-block: a 0.5 m cube at zone size 0.0625: 8 x 8 x 8 whole zones.
    let s = scene_in(Path::new("/x"), r#"{"type": "homogeneous", "min": [0.25,0,0.25], "max": [0.75,0.5,0.75], "kt": 8.0, "albedo": 0.95}"#, 0.0625);
    let (e, st) = build_ok(&s);
    let g = e.grid.unwrap();
    assert_eq!(g.dims, [8, 8, 8]);
    assert_eq!(g.origin, [0.25, 0.0, 0.25]);
    assert_eq!(e.zone_count(), 512);
    assert_eq!(st.empty_zones_left_out, 0);
    for k in 0..512 {
        assert!(rel(e.zone_volume[k], 0.0625f64.powi(3)) < 1e-15);
        for b in 0..3 {
            assert!(rel(e.kt(k, b), 8.0) < 1e-13, "{}", e.kt(k, b));
            assert!(rel(e.zone_albedo[3 * k + b], 0.95) < 1e-13);
            assert_eq!(e.zone_emission[3 * k + b], 0.0);
        }
        assert_eq!(e.cell_zone[e.zone_cell[k] as usize], k as u32);
    }
    for b in 0..3 {
        assert!(rel(st.kt_integral_input[b], 8.0 * 0.125) < 1e-15);
        assert!(rel(st.kt_integral_zones[b], st.kt_integral_input[b]) < 1e-12);
    }
    // A box that is no whole number of zones: the cell shrinks per axis, never grows.
    let s = scene_in(Path::new("/x"), r#"{"type": "homogeneous", "min": [0,0,0], "max": [0.5,0.3,0.73], "ka": [0.3, 0.2, 0.1], "ks": 1.2}"#, 0.1);
    let (e, st) = build_ok(&s);
    let g = e.grid.unwrap();
    assert_eq!(g.dims, [5, 3, 8]);
    assert!(rel(g.cell[2], 0.73 / 8.0) < 1e-15 && g.cell.iter().all(|&c| c <= 0.1 * (1.0 + 1e-12)));
    assert_eq!(e.zone_count(), 120);
    assert!(rel(e.zone_volume.iter().sum::<f64>(), 0.5 * 0.3 * 0.73) < 1e-12);
    for k in 0..120 {
        for (b, ka) in [0.3, 0.2, 0.1].into_iter().enumerate() {
            assert!(rel(e.kt(k, b), ka + 1.2) < 1e-12);
            assert!(rel(e.zone_albedo[3 * k + b], 1.2 / (ka + 1.2)) < 1e-12);
        }
    }
    assert!(!e.is_grey());
    assert!(rel(st.kt_integral_zones[2], 1.3 * 0.5 * 0.3 * 0.73) < 1e-12);
}

#[test]
fn overlapping_boxes_add_with_weighted_albedo_and_emission() {
    let s = scene_in(
        Path::new("/x"),
        r#"{"type": "homogeneous", "min": [0,0,0], "max": [1,1,1], "kt": 1.0, "albedo": 0.5, "emission": 2.0},
           {"type": "homogeneous", "min": [0.55,0,0], "max": [1.25,1,1], "ka": 3.0, "ks": 1.0, "emission": 10.0}"#,
        0.1,
    );
    let (e, st) = build_ok(&s);
    let g = e.grid.unwrap();
    assert_eq!(g.dims, [13, 10, 10]);
    assert_eq!(g.cell, [0.1; 3]);
    let zone_at = |x: f64| e.cell_zone[g.cell_of(DVec3::new(x, 0.55, 0.55)).unwrap() as usize] as usize;
    let expect = [
        // x, Kt, albedo, E
        (0.05, 1.0, 0.5, 2.0),
        // Half of the cell holds the second box: Ks = 0.5 + 0.5, Kt = 1 + 2, E = (0.5 * 2 + 1.5 * 10) / 2.
        (0.55, 3.0, 1.0 / 3.0, 8.0),
        (0.75, 5.0, 1.5 / 5.0, (0.5 * 2.0 + 3.0 * 10.0) / 3.5),
        // The last cell sticks out past the media: volume-weighted.
        (1.25, 2.0, 0.25, 10.0),
    ];
    for (x, kt, om, em) in expect {
        let k = zone_at(x);
        for b in 0..3 {
            assert!(rel(e.kt(k, b), kt) < 1e-12, "x {x}: Kt {} vs {kt}", e.kt(k, b));
            assert!(rel(e.zone_albedo[3 * k + b], om) < 1e-12, "x {x}");
            assert!(rel(e.zone_emission[3 * k + b], em) < 1e-12, "x {x}");
        }
    }
    // Emitted power 4 Ka E V is kept: (1 * 0.5 * 2 + 0.7 * 3 * 10) * 4.
    let power: f64 = (0..e.zone_count()).map(|k| 4.0 * e.kt(k, 0) * (1.0 - e.zone_albedo[3 * k]) * e.zone_emission[3 * k] * e.zone_volume[k]).sum();
    assert!(rel(power, 4.0 * (0.5 * 2.0 + 0.7 * 3.0 * 10.0)) < 1e-12);
    for b in 0..3 {
        assert!(rel(st.kt_integral_input[b], 1.0 + 0.7 * 4.0) < 1e-14);
        assert!(rel(st.kt_integral_zones[b], st.kt_integral_input[b]) < 1e-12);
    }
    assert_eq!(st.empty_zones_left_out, 0);
}

#[test]
fn a_scene_without_media_has_no_zones_and_says_why() {
    let s = LoadedScene::load(&repo().join("scenes/cornell-clear.json")).unwrap();
    let (e, st) = build_ok(&s);
    assert_eq!((e.zone_count(), e.grid, st.zones), (0, None, 0));
    assert_eq!(st.no_zones_because.as_deref(), Some("the scene has no media"));
    // A medium that is all vacuum: no zones either, and the reason.
    let s = scene_in(Path::new("/x"), r#"{"type": "homogeneous", "min": [0,0,0], "max": [1,1,1], "kt": 1e-9, "albedo": 0.5}"#, 0.5);
    let (e, st) = build_ok(&s);
    assert_eq!((e.zone_count(), e.grid, e.cell_zone.len()), (0, None, 0));
    assert_eq!(st.empty_zones_left_out, 8);
    assert!(st.no_zones_because.unwrap().contains("vacuum_kt"));
    assert!(rel(st.kt_integral_left_out[0], 1e-9) < 1e-12);
}

// ---- VDB ----------------------------------------------------------------------------------

/// One row of the README's tables: grid, value type, active voxels, min, max, mean.
struct ReadmeRow {
    file: String,
    grid: String,
    ty: String,
    count: u64,
    min: String,
    max: String,
    mean: String,
}

/// Parses tests/data/vdb/README.md: the numbers OpenVDB 12 itself printed for every grid.
fn readme_rows() -> Vec<ReadmeRow> {
    let text = std::fs::read_to_string(vdb_dir().join("README.md")).unwrap();
    let mut file = String::new();
    let mut rows = vec![];
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("## ") {
            file = rest.split_whitespace().next().unwrap_or("").to_string();
            continue;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if !file.ends_with(".vdb") || cells.len() < 10 || cells[1] == "grid" || cells[1].starts_with("---") {
            continue;
        }
        rows.push(ReadmeRow {
            file: file.clone(),
            grid: cells[1].into(),
            ty: cells[2].into(),
            count: cells[3].parse().unwrap(),
            min: cells[6].into(),
            max: cells[7].into(),
            mean: cells[8].into(),
        });
    }
    rows
}

/// The README prints 6 significant digits (`%g`): agree to half a unit in the 6th digit.
fn agrees(x: f64, printed: &str) -> bool {
    let p: f64 = printed.parse().unwrap();
    (x - p).abs() <= 5e-6 * p.abs() + 1e-300
}

#[test]
fn every_vdb_file_matches_openvdbs_counts_and_means() {
    let rows = readme_rows();
    let files: std::collections::BTreeSet<&str> = rows.iter().map(|r| r.file.as_str()).collect();
    let on_disk: std::collections::BTreeSet<String> =
        std::fs::read_dir(vdb_dir()).unwrap().map(|d| d.unwrap().file_name().into_string().unwrap()).filter(|n| n.ends_with(".vdb")).collect();
    assert_eq!(files.len(), 5);
    assert_eq!(files.iter().map(|s| s.to_string()).collect::<std::collections::BTreeSet<_>>(), on_disk, "every file is in the README and on disk");
    let mut checked = 0;
    for file in files {
        let mut f = VdbFile::open(&vdb_dir().join(file)).unwrap();
        assert_eq!(f.grid_names().len(), 8, "{file}");
        for r in rows.iter().filter(|r| r.file == file) {
            if r.ty == "vec3s" {
                let err = f.read_float_grid(&r.grid).unwrap_err().to_string();
                assert!(err.contains(file) && err.contains("\"velocity\"") && err.contains("is a vector grid (Tree_vec3s_5_4_3"), "{err}");
                continue;
            }
            let g = f.read_float_grid(&r.grid).unwrap_or_else(|e| panic!("{e}"));
            let sm = g.summary();
            assert_eq!(sm.active_voxels, r.count, "{file} {}", r.grid);
            if r.count > 0 {
                assert!(agrees(sm.mean, &r.mean), "{file} {}: mean {} vs README {}", r.grid, sm.mean, r.mean);
                assert!(agrees(sm.min, &r.min) && agrees(sm.max, &r.max), "{file} {}: {sm:?}", r.grid);
            } else {
                assert_eq!(r.mean, "-");
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 5 * 7);
}

fn fire_scene(dir: &Path, file: &Path, kt_grid: &str, extra: &str, placement: &str) -> LoadedScene {
    scene_in(
        dir,
        &format!(
            r#"{{"type": "vdb", "name": "fire", "file": "{}", "placement": {placement},
                "kt": {{"grid": "{kt_grid}", "scale": 20.0}}, "albedo": 0.9, "vacuum_below": 0.0001 {extra}}}"#,
            file.display()
        ),
        0.1,
    )
}

const TURN: &str = r#"{"origin": [-1,0,1], "x_axis": [1,0,0], "y_axis": [0,0,-1], "z_axis": [0,1,0]}"#;

#[test]
fn vdb_resampling_conserves_the_kt_integral_and_places_the_domain() {
    // The shipped scene at 0.1 m zones (two voxels a zone: resampling, not a copy).
    let p = repo().join("scenes/blender-fire.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    v["discretisation"]["zone_size"] = 0.1.into();
    let s = LoadedScene::from_str(&p, &v.to_string()).unwrap();
    let (e, st) = build_ok(&s);
    // The integral of Kt dV over the kept voxels, computed here from the grid directly.
    let mut f = VdbFile::open(&repo().join("scenes/data/fire_zip_full_f030.vdb")).unwrap();
    let g = f.read_float_grid("density").unwrap();
    let h = g.map.scale[0];
    let direct: f64 = g.items.iter().filter(|i| i.value as f64 >= 1e-4).map(|i| 20.0 * i.value as f64 * h.powi(3)).sum();
    let m = &st.media[0];
    assert_eq!(m.voxels_kept + m.voxels_vacuum, 15437);
    assert_eq!(m.voxels_read, vec![("density".to_string(), 15437), ("flame".to_string(), 4907)]);
    for b in 0..3 {
        assert!(rel(st.kt_integral_input[b], direct) < 1e-12);
        assert!(rel(st.kt_integral_zones[b], st.kt_integral_input[b]) < 1e-6, "band {b}: {} vs {}", st.kt_integral_zones[b], st.kt_integral_input[b]);
        assert!(rel(st.kt_integral_zones[b] + st.kt_integral_left_out[b], st.kt_integral_input[b]) < 1e-12);
    }
    // Voxel i spans (i +- 0.5) h; the kept density lies in index 1..38: local (0.5 h, 38.5 h).
    // The placement puts local (0, 0, 0) half a voxel inside the domain's corner (-1, 0, 1)
    // (Blender's cell i spans [i h, (i + 1) h] from the corner), and Blender's z-up turns into
    // world y-up: local z -> world y, local y -> world -z. So the smoke stays at least one
    // boundary cell inside the domain [-1, 1] x [0, 2] x [-1, 1] on every side, as in Blender, and
    // touches that cell's inner face at the floor and the top (kept voxels span z index 1..38).
    let grid = e.grid.unwrap();
    let [lo, hi] = m.bounds.unwrap();
    // (h is Blender's float32 0.05, hence the 1e-7 slack.)
    assert!(DVec3::from(lo).cmpge(DVec3::new(-1.0, 0.0, -1.0) + h - 1e-7).all(), "{lo:?}");
    assert!(DVec3::from(hi).cmple(DVec3::new(1.0, 2.0, 1.0) - h + 1e-7).all(), "{hi:?}");
    assert!((lo[1] - h).abs() < 1e-7 && (hi[1] - (2.0 - h)).abs() < 1e-7, "{lo:?} {hi:?}");
    assert_eq!(grid.origin, lo);
    // zone_size 0.1 is two voxels: the cell is exactly two float32 voxels, so zones hold whole voxels.
    assert_eq!(grid.cell, [2.0 * h; 3]);
    assert_eq!(st.kt_integral_left_out, vec![0.0; 3]);
    assert!(rel(h, 0.05) < 1e-7);
    assert!(grid.max().cmpge(DVec3::from(hi) - 1e-9).all());
    assert!(e.zone_count() > 1000 && e.is_grey(), "{}", e.zone_count());
    // Flame makes emission, red > green > blue as (60, 24, 6); albedo stays 0.9 everywhere.
    let hot = (0..e.zone_count()).filter(|&k| e.zone_emission[3 * k] > 0.0).count();
    assert!(hot > 100);
    for k in 0..e.zone_count() {
        let em = &e.zone_emission[3 * k..3 * k + 3];
        assert!((em[0] * 24.0 - em[1] * 60.0).abs() <= 1e-9 * em[0] && (em[1] * 6.0 - em[2] * 24.0).abs() <= 1e-9 * em[1]);
        assert!(em[0] <= 60.0 * 0.99 && em[0] >= 0.0);
        assert!(rel(e.zone_albedo[3 * k], 0.9) < 1e-12);
    }
}

#[test]
fn vdb_tiles_count_as_the_voxels_they_cover() {
    // `shadow` is constant -1 stored as 8^3 tiles: mapped to Kt it is negative, an error.
    let dir = tempfile::tempdir().unwrap();
    let file = vdb_dir().join("fire_none_full_f030.vdb");
    let mut f = VdbFile::open(&file).unwrap();
    let g = f.read_float_grid("shadow").unwrap();
    assert!(g.items.iter().all(|i| i.size == 8 && i.value == -1.0));
    assert_eq!(g.active_voxels(), 32768);
    let err = build_err(&fire_scene(dir.path(), &file, "shadow", "", TURN));
    assert!(err.contains("grid \"shadow\": value -1 at voxel") && err.contains("must be finite and at least 0"), "{err}");
}

#[test]
fn vdb_emission_from_per_band_grids_and_colour() {
    let dir = tempfile::tempdir().unwrap();
    let file = vdb_dir().join("smoke_default_blosc_half_f030.vdb");
    let s = fire_scene(dir.path(), &file, "density", r#", "emission": {"grids": ["color_r", "color_g", "color_b"], "scale": 2.0}"#, TURN);
    let (e, st) = build_ok(&s);
    assert_eq!(st.media[0].voxels_read.len(), 4);
    let em = |b: usize| (0..e.zone_count()).map(|k| e.zone_emission[3 * k + b]).sum::<f64>();
    // Smoke colour (0.9, 0.4, 0.1): red the brightest.
    assert!(em(0) > em(1) && em(1) > em(2) && em(2) > 0.0);
    for b in 0..3 {
        assert!(rel(st.kt_integral_zones[b], st.kt_integral_input[b]) < 1e-6);
    }
}

/// A copy of `name` with `edit` applied to its bytes, in `dir`.
fn corrupt(dir: &Path, name: &str, edit: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let mut b = std::fs::read(vdb_dir().join(name)).unwrap();
    edit(&mut b);
    let p = dir.join(format!("bad-{name}"));
    std::fs::write(&p, b).unwrap();
    p
}

fn find(hay: &[u8], needle: &[u8]) -> usize {
    hay.windows(needle.len()).position(|w| w == needle).expect("pattern in file")
}

#[test]
fn bad_vdb_inputs_give_clear_errors_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = vdb_dir().join("fire_none_full_f030.vdb");
    // The uncompressed file stores density values as raw f32: replace one with NaN, one with -2.
    let g = VdbFile::open(&good).unwrap().read_float_grid("density").unwrap();
    let v = g.items.iter().map(|i| i.value).find(|v| *v > 0.5).unwrap();
    let nan = corrupt(d, "fire_none_full_f030.vdb", |b| {
        let at = find(b, &v.to_le_bytes());
        b[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    });
    std::fs::rename(&nan, d.join("nan.vdb")).unwrap();
    let neg = corrupt(d, "fire_none_full_f030.vdb", |b| {
        let at = find(b, &v.to_le_bytes());
        b[at..at + 4].copy_from_slice(&(-2.0f32).to_le_bytes());
    });
    let maq = corrupt(d, "fire_zip_full_f030.vdb", |b| {
        // Every grid's transform: a map type vdb-rs does not know makes it panic.
        while let Some(at) = b.windows(15).position(|w| w == b"UniformScaleMap") {
            b[at..at + 15].copy_from_slice(b"AffineMapXXXXXX");
        }
    });
    std::fs::rename(&maq, d.join("map.vdb")).unwrap();
    let old = corrupt(d, "fire_zip_full_f030.vdb", |b| b[8..12].copy_from_slice(&213u32.to_le_bytes()));
    std::fs::rename(&old, d.join("old.vdb")).unwrap();
    let trunc = corrupt(d, "fire_blosc_full_f030.vdb", |b| b.truncate(b.len() / 2));
    std::fs::write(d.join("garbage.vdb"), b"this is not a volume, just text\n".repeat(10)).unwrap();
    std::fs::write(d.join("empty.vdb"), b"").unwrap();
    let cases: Vec<(PathBuf, &str, &str, &str)> = vec![
        (good.clone(), "velocity", "", "grid \"velocity\": is a vector grid (Tree_vec3s_5_4_3"),
        (good.clone(), "smoke", "", "grid \"smoke\": no such grid; the file has [\"color_b\""),
        (good.clone(), "density", r#", "emission": {"grid": "flame_typo", "scale": 1}"#, "grid \"flame_typo\": no such grid"),
        (good.clone(), "density", r#", "emission": {"grid": "velocity", "scale": 1}"#, "grid \"velocity\": is a vector grid"),
        (d.join("nan.vdb"), "density", "", "grid \"density\": value NaN at voxel"),
        (neg, "density", "", "grid \"density\": value -2 at voxel"),
        (d.join("map.vdb"), "density", "", "grid \"density\": has transform \"AffineMapXXXXXX\"; vdb-rs 0.6 reads only UniformScaleMap"),
        (d.join("old.vdb"), "density", "", "OpenVDB file format version 213 is older than the oldest vdb-rs 0.6 reads"),
        (trunc, "density", "", "lies beyond the end of the file (389000 bytes): the file is truncated or corrupt"),
        (d.join("garbage.vdb"), "density", "", "not an OpenVDB file (bad magic bytes)"),
        (d.join("empty.vdb"), "density", "", "not an OpenVDB file (bad magic bytes)"),
        (d.join("missing.vdb"), "density", "", "cannot read the VDB file"),
    ];
    for (file, grid, extra, want) in cases {
        let err = build_err(&fire_scene(d, &file, grid, extra, TURN));
        assert!(err.starts_with(&file.display().to_string()), "{err}");
        assert!(err.contains(want), "{}: want {want:?}, got {err}", file.display());
    }
    // Placements that would tilt the zones.
    for (p, want) in [
        (r#"{"x_axis": [0.6, 0.8, 0], "y_axis": [-0.8, 0.6, 0]}"#, "x_axis [0.6, 0.8, 0.0] is not along a world axis"),
        (r#"{"z_axis": [0, 0, 2]}"#, "z_axis [0.0, 0.0, 2.0] has length 2 but x_axis has length 1"),
    ] {
        let err = build_err(&fire_scene(d, &good, "density", "", p));
        assert!(err.contains("at media[0].placement: ") && err.contains(want), "{err}");
    }
}

#[test]
fn guarded_turns_panics_into_errors() {
    assert_eq!(vdb::guarded(|| 3), Ok(3));
    assert_eq!(vdb::guarded(|| -> i32 { panic!("boom {}", 1) }), Err("boom 1".to_string()));
    assert_eq!(vdb::guarded(|| -> i32 { todo!() }), Err("not yet implemented".to_string()));
}

#[test]
fn zone_size_per_axis_gives_cells_of_that_size() {
    // A 1 x 0.6 x 1.2 box at [0.1, 0.2, 0.4]: 10 x 3 x 3 whole cells of exactly that size.
    let text = r#"{"bands": [{"name": "R"}], "materials": {"w": {"reflectance": 0.5}},
        "surfaces": [{"type": "quad", "origin": [0,0,0], "edge_u": [1,0,0], "edge_v": [0,1,0], "material": "w"}],
        "media": [{"type": "homogeneous", "min": [0,0,0], "max": [1,0.6,1.2], "kt": 3.0, "albedo": 0.5}],
        "discretisation": {"zone_size": [0.1, 0.2, 0.4]}}"#;
    let s = LoadedScene::from_str(Path::new("/x/scene.json"), text).unwrap_or_else(|e| panic!("{e}"));
    let (e, st) = build_ok(&s);
    let g = e.grid.unwrap();
    assert_eq!(g.dims, [10, 3, 3]);
    for (c, want) in g.cell.iter().zip([0.1, 0.2, 0.4]) {
        assert!(rel(*c, want) < 1e-15, "{:?}", g.cell);
    }
    assert_eq!(e.zone_count(), 90);
    assert!(e.zone_volume.iter().all(|&v| rel(v, 0.1 * 0.2 * 0.4) < 1e-14));
    assert!(rel(st.kt_integral_zones[0], 3.0 * 0.72) < 1e-13 && rel(st.kt_integral_input[0], 3.0 * 0.72) < 1e-15);
    assert!((0..90).all(|k| rel(e.kt(k, 0), 3.0) < 1e-13));
    // The scalar and the equal-axes form give the same grid.
    let cube = |z: &str| {
        let t = text.replace("[0.1, 0.2, 0.4]", z);
        build_ok(&LoadedScene::from_str(Path::new("/x/scene.json"), &t).unwrap()).0.grid.unwrap()
    };
    assert_eq!(cube("0.2"), cube("[0.2, 0.2, 0.2]"));
}

#[test]
fn vdb_zone_size_per_axis_holds_whole_voxels_along_each_axis() {
    // blender-fire's 0.05 m (float32) voxels at [0.1, 0.05, 0.15]: 2, 1 and 3 voxels a cell, exactly.
    let p = repo().join("scenes/blender-fire.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    v["discretisation"]["zone_size"] = serde_json::json!([0.1, 0.05, 0.15]);
    let (e, st) = build_ok(&LoadedScene::from_str(&p, &v.to_string()).unwrap());
    let h = st.media[0].voxel.unwrap();
    assert!(rel(h, 0.05) < 1e-7);
    assert_eq!(e.grid.unwrap().cell, [2.0 * h, h, 3.0 * h]);
    for b in 0..3 {
        assert!(rel(st.kt_integral_zones[b] + st.kt_integral_left_out[b], st.kt_integral_input[b]) < 1e-12);
    }
    // An axis that is no whole number of voxels keeps its size (and cuts voxels, conserving Kt dV).
    v["discretisation"]["zone_size"] = serde_json::json!([0.1, 0.07, 0.1]);
    let (e, st) = build_ok(&LoadedScene::from_str(&p, &v.to_string()).unwrap());
    assert_eq!(e.grid.unwrap().cell, [2.0 * h, 0.07, 2.0 * h]);
    assert!(rel(st.kt_integral_zones[0] + st.kt_integral_left_out[0], st.kt_integral_input[0]) < 1e-12);
}

/// Per band, the power `sum_k 4 Ka_k E_k V_k` the zones of `e` emit (W).
fn zone_power(e: &Elements) -> Vec<f64> {
    let nb = e.band_count();
    (0..nb)
        .map(|b| (0..e.zone_count()).map(|k| 4.0 * (1.0 - e.zone_albedo[nb * k + b]) * e.zone_kt[nb * k + b] * e.zone_emission[nb * k + b] * e.zone_volume[k]).sum())
        .collect()
}

#[test]
fn vdb_radiance_and_blackbody_emit_4_pi_l_per_unit_volume_whatever_the_density() {
    // Cycles' volume emission is radiance L per unit length, not multiplied by the density: the
    // zones must emit 4 pi L V, summed here voxel by voxel from the grids themselves.
    let dir = tempfile::tempdir().unwrap();
    let file = repo().join("scenes/data/fire_zip_full_f030.vdb");
    let mut f = VdbFile::open(&file).unwrap();
    let (density, flame) = (f.read_float_grid("density").unwrap().sampler(), f.read_float_grid("flame").unwrap());
    let h = flame.map.scale[0];
    let lr = [3.0, 1.5, 0.25];
    let temp = zonal_scene::Temperature { grid: "flame".into(), offset: 1500.0, scale: 1500.0, above: 0.01 };
    let (mut want_rad, mut want_bb, mut outside, mut raised) = ([0.0f64; 3], [0.0f64; 3], 0u64, 0u64);
    for it in &flame.items {
        assert_eq!(it.size, 1);
        let v = it.value as f64;
        let d = density.get(it.index) as f64;
        // Not active in the density grid (sampler 0) and not kept: left out; below 1e-4: raised.
        let active = d > 0.0;
        let bb = crate::blackbody::radiance(temp.kelvin(v), 1.0, [1.0, 0.8, 1.2]);
        if v > 0.0 && !active {
            outside += 1;
            continue;
        }
        if (v > 0.0 || bb.iter().any(|&x| x > 0.0)) && d < 1e-4 {
            raised += 1;
        }
        for b in 0..3 {
            want_rad[b] += 4.0 * std::f64::consts::PI * lr[b] * v * h.powi(3);
            want_bb[b] += 4.0 * std::f64::consts::PI * bb[b] * h.powi(3);
        }
    }
    let rad = format!(r#", "radiance": {{"grid": "flame", "scale": [{}, {}, {}]}}"#, lr[0], lr[1], lr[2]);
    let (e, st) = build_ok(&fire_scene(dir.path(), &file, "density", &rad, TURN));
    let got = zone_power(&e);
    for b in 0..3 {
        assert!(rel(got[b], want_rad[b]) < 1e-9, "band {b}: {} vs {}", got[b], want_rad[b]);
    }
    assert_eq!((st.media[0].emitting_voxels_left_out, st.media[0].emitting_voxels_raised), (outside, raised));
    let bb = r#", "blackbody": {"temperature": {"grid": "flame", "offset": 1500, "scale": 1500, "above": 0.01}, "tint": [1.0, 0.8, 1.2]}"#;
    let (e, _) = build_ok(&fire_scene(dir.path(), &file, "density", bb, TURN));
    let got = zone_power(&e);
    for b in 0..3 {
        // The colour table interpolates (1e-6).
        assert!(rel(got[b], want_bb[b]) < 1e-5, "band {b}: {} vs {}", got[b], want_bb[b]);
    }
    // The fine medium holds the same light voxel by voxel: Ka E = pi L at a flame voxel's centre.
    let s = fire_scene(dir.path(), &file, "density", &rad, TURN);
    let fine = crate::FineMedium::from_scene(&s).unwrap();
    let (mut kt, mut al, mut em) = (vec![0.0; 3], vec![0.0; 3], vec![0.0; 3]);
    let it = flame.items.iter().find(|it| it.value > 0.5 && density.get(it.index) > 0.01).unwrap();
    // Local voxel centre i h, placed by TURN: world = origin + (x, z, -y).
    let c = DVec3::from(it.index.map(|i| i as f64 * h));
    fine.at(DVec3::new(-1.0, 0.0, 1.0) + DVec3::new(c.x, c.z, -c.y), &mut kt, &mut al, &mut em);
    for b in 0..3 {
        let ka = (1.0 - al[b]) * kt[b];
        assert!(rel(ka * em[b], std::f64::consts::PI * lr[b] * it.value as f64) < 1e-9, "band {b}");
    }
}

#[test]
fn emitting_voxels_below_vacuum_are_raised_and_outside_the_kt_grid_left_out() {
    // Kt from `flame` with a high vacuum_below, light from `density`: density voxels where the
    // flame grid is below 0.05 keep their light at Kt 20 x 0.05; those where it has no active
    // voxel are left out and counted.
    let dir = tempfile::tempdir().unwrap();
    let file = repo().join("scenes/data/fire_zip_full_f030.vdb");
    let mut f = VdbFile::open(&file).unwrap();
    let (flame, density) = (f.read_float_grid("flame").unwrap().sampler(), f.read_float_grid("density").unwrap());
    let active: std::collections::HashSet<[i32; 3]> = f.read_float_grid("flame").unwrap().items.iter().map(|i| i.index).collect();
    let h = density.map.scale[0];
    let (mut want, mut outside, mut raised) = (0.0f64, 0u64, 0u64);
    for it in density.items.iter().filter(|i| i.value > 0.0) {
        if !active.contains(&it.index) {
            outside += 1;
            continue;
        }
        if (flame.get(it.index) as f64) < 0.05 {
            raised += 1;
        }
        want += 4.0 * std::f64::consts::PI * 2.0 * it.value as f64 * h.powi(3);
    }
    assert!(outside > 100 && raised > 100, "{outside} {raised}");
    let s = scene_in(
        dir.path(),
        &format!(
            r#"{{"type": "vdb", "file": "{}", "placement": {TURN}, "kt": {{"grid": "flame", "scale": 20.0}}, "albedo": 0.5, "vacuum_below": 0.05, "radiance": {{"grid": "density", "scale": 2.0}}}}"#,
            file.display()
        ),
        0.1,
    );
    let (e, st) = build_ok(&s);
    assert_eq!((st.media[0].emitting_voxels_left_out, st.media[0].emitting_voxels_raised), (outside, raised));
    let got = zone_power(&e);
    assert!(rel(got[0], want) < 1e-9, "{} vs {want}", got[0]);
}

#[test]
fn emission_where_nothing_absorbs_is_refused_with_the_fix() {
    let dir = tempfile::tempdir().unwrap();
    let file = repo().join("scenes/data/fire_zip_full_f030.vdb");
    let s = scene_in(
        dir.path(),
        &format!(
            r#"{{"type": "vdb", "file": "{}", "kt": {{"grid": "density", "scale": 20.0}}, "albedo": 1.0, "vacuum_below": 0.0001, "radiance": {{"grid": "flame", "scale": 1.0}}}}"#,
            file.display()
        ),
        0.1,
    );
    let err = build_err(&s);
    assert!(err.contains("emits") && err.contains("absorbs nothing") && err.contains("albedo below 1"), "{err}");
}

#[test]
fn homogeneous_radiance_is_pi_l_over_ka() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene_in(dir.path(), r#"{"type": "homogeneous", "min": [0,0,0], "max": [1,1,1], "ka": [0.5, 2.0, 1.0], "ks": 1.0, "radiance": [1.0, 0.5, 0.0]}"#, 0.5);
    let (e, _) = build_ok(&s);
    let p = zone_power(&e);
    for (b, l) in [1.0, 0.5, 0.0].iter().enumerate() {
        assert!((p[b] - 4.0 * std::f64::consts::PI * l).abs() < 1e-12 * (1.0 + p[b]), "band {b}: {}", p[b]);
    }
    // Radiance where Ka is 0 (band G here) is refused by validation, naming the field and band.
    let text = std::fs::read_to_string(repo().join("scenes/cornell-fog.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["media"][0] = serde_json::json!({"type": "homogeneous", "min": [0.5, 0.5, 0.5], "max": [1, 1, 1], "ka": [0.5, 0.0, 1.0], "ks": 1.0, "radiance": 1.0});
    let err = LoadedScene::from_str(&repo().join("scenes/cornell-fog.json"), &v.to_string()).expect_err("refused").to_string();
    assert!(err.contains("media[0].radiance") && err.contains("band 1") && err.contains("absorbs nothing"), "{err}");
}

#[test]
fn trilinear_media_keep_the_kt_integral_and_read_cycles_interpolated_values() {
    // `interpolation: trilinear` draws the grids as Cycles samples them: trilinear between voxel
    // centres (0 outside the active voxels), as cells of half a voxel. The field's integral is the
    // grid's sum times the voxel volume, and a cell's value is the field at its centre.
    let dir = tempfile::tempdir().unwrap();
    let file = repo().join("scenes/data/fire_zip_full_f030.vdb");
    let mut f = VdbFile::open(&file).unwrap();
    let g = f.read_float_grid("density").unwrap();
    let h = g.map.scale[0];
    let sum: f64 = g.items.iter().map(|i| i.value as f64 * (i.size as f64).powi(3)).sum();
    let medium = |vacuum: f64| {
        format!(
            r#"{{"type": "vdb", "file": "{}", "placement": {TURN}, "kt": {{"grid": "density", "scale": 20.0}}, "albedo": 0.5, "vacuum_below": {vacuum}, "interpolation": "trilinear"}}"#,
            file.display()
        )
    };
    let s = scene_in(dir.path(), &medium(0.0), 0.1);
    let (_, st) = build_ok(&s);
    for b in 0..3 {
        assert!(rel(st.kt_integral_input[b], 20.0 * sum * h.powi(3)) < 1e-9, "{} vs {}", st.kt_integral_input[b], 20.0 * sum * h.powi(3));
        assert!(rel(st.kt_integral_zones[b] + st.kt_integral_left_out[b], st.kt_integral_input[b]) < 1e-9);
    }
    // At the centre of a half-voxel cell the fine medium holds the trilinear interpolant there.
    let fine = crate::FineMedium::from_scene(&s).unwrap();
    let smp = g.sampler();
    let it = g.items.iter().find(|i| i.value > 0.3).unwrap();
    let (mut kt, mut al, mut em) = (vec![0.0; 3], vec![0.0; 3], vec![0.0; 3]);
    for corner in [[0.25, 0.25, 0.25], [-0.25, 0.25, -0.25], [0.25, -0.25, 0.25]] {
        let p: [f64; 3] = std::array::from_fn(|a| it.index[a] as f64 + corner[a]);
        let mut want = 0.0;
        let i0 = p.map(|x| x.floor() as i32);
        for c in 0..8 {
            let o = [c & 1, (c >> 1) & 1, (c >> 2) & 1];
            let w: f64 = (0..3).map(|a| if o[a] == 1 { p[a] - i0[a] as f64 } else { 1.0 - (p[a] - i0[a] as f64) }).product();
            want += w * smp.get([i0[0] + o[0], i0[1] + o[1], i0[2] + o[2]]) as f64;
        }
        // Local p h, placed by TURN: world = origin + (x, z, -y).
        let l = DVec3::from(p.map(|x| x * h));
        fine.at(DVec3::new(-1.0, 0.0, 1.0) + DVec3::new(l.x, l.z, -l.y), &mut kt, &mut al, &mut em);
        assert!(rel(kt[0], 20.0 * want) < 1e-6, "at {p:?}: {} vs {}", kt[0], 20.0 * want);
    }
    // vacuum_below still applies, to the interpolated value.
    let (_, st2) = build_ok(&scene_in(dir.path(), &medium(0.0001), 0.1));
    assert!(st2.kt_integral_input[0] < st.kt_integral_input[0] && st2.kt_integral_input[0] > 0.999 * st.kt_integral_input[0]);
}

/// The blocks `n` face dilations of the seed voxels reach, by brute force (Cycles'
/// `dilateActiveValues(NN_FACE)` `n` times, then the leaf nodes holding a voxel).
fn dilated_blocks(seeds: &[[i32; 3]], n: u32) -> std::collections::BTreeSet<[i32; 3]> {
    let mut set: std::collections::HashSet<[i32; 3]> = seeds.iter().copied().collect();
    for _ in 0..n {
        let mut next = set.clone();
        for v in &set {
            for a in 0..3 {
                for d in [-1, 1] {
                    let mut w = *v;
                    w[a] += d;
                    next.insert(w);
                }
            }
        }
        set = next;
    }
    set.iter().map(|v| v.map(|c| c.div_euclid(CYCLES_BLOCK))).collect()
}

#[test]
fn cycles_bounds_are_the_whole_8_cubed_blocks_around_the_padded_seed_voxels() {
    let blocks = |seeds: &[[i32; 3]], p: u32| cycles_blocks(seeds.iter().map(|&s| (s, s)), p).into_iter().collect::<Vec<_>>();
    // A voxel inside a block, padding 1: that block only.
    assert_eq!(blocks(&[[3, 3, 3]], 1), vec![[0, 0, 0]]);
    // At the corner voxel 0: its face neighbours at -1 are in the blocks below (not the edge or
    // corner blocks, two or three steps away).
    assert_eq!(blocks(&[[0, 0, 0]], 1), vec![[-1, 0, 0], [0, -1, 0], [0, 0, -1], [0, 0, 0]]);
    assert_eq!(blocks(&[[7, 7, 7]], 1), vec![[0, 0, 0], [0, 0, 1], [0, 1, 0], [1, 0, 0]]);
    assert_eq!(blocks(&[[7, 7, 7]], 0), vec![[0, 0, 0]]);
    assert_eq!(blocks(&[[7, 7, 7]], 2).len(), 7, "the three edge blocks at L1 distance 2, not the corner at 3");
    assert_eq!(blocks(&[[-1, 8, 16]], 0), vec![[-1, 1, 2]]);
    // A seed tile (a leaf-sized box of voxels): its block and the six face neighbours.
    assert_eq!(cycles_blocks([([8, 8, 8], [15, 15, 15])], 1).len(), 7);
    // Against brute-force dilation, for scattered seeds and paddings 0 to 3.
    let mut x = 12345u64;
    let mut next = || {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((x >> 33) % 40) as i32 - 12
    };
    let seeds: Vec<[i32; 3]> = (0..60).map(|_| [next(), next(), next()]).collect();
    for p in 0..=3 {
        assert_eq!(cycles_blocks(seeds.iter().map(|&s| (s, s)), p), dilated_blocks(&seeds, p), "padding {p}");
    }
}

#[test]
fn cycles_bounds_emit_4_pi_l_over_every_voxel_of_their_blocks() {
    // A constant radiance over Cycles' volume bounds (the fire cache's density voxels above 1e-6,
    // padded by 1, as whole 8^3 blocks): the zones emit 4 pi L times the blocks' volume exactly,
    // empty voxels included, in `box` and `trilinear`; the fine medium holds Ka E = pi L in an
    // empty voxel of a block, and nothing outside the blocks.
    let dir = tempfile::tempdir().unwrap();
    let file = repo().join("scenes/data/fire_zip_full_f030.vdb");
    let mut f = VdbFile::open(&file).unwrap();
    let g = f.read_float_grid("density").unwrap();
    let h = g.map.scale[0];
    let mut seeds = vec![];
    for it in g.items.iter().filter(|it| it.value as f64 > 1e-6) {
        for v in 0..it.size.pow(3) {
            seeds.push([it.index[0] + v % it.size, it.index[1] + (v / it.size) % it.size, it.index[2] + v / (it.size * it.size)]);
        }
    }
    let want_blocks = dilated_blocks(&seeds, 1);
    let l = [0.3, 0.2, 0.1];
    let vol = want_blocks.len() as f64 * 512.0 * h.powi(3);
    let cb = format!(r#", "cycles_bounds": {{"grids": [{{"grid": "density", "above": 1e-6}}], "padding": 1, "radiance": [{}, {}, {}]}}"#, l[0], l[1], l[2]);
    let smp = g.sampler();
    let empty = want_blocks.iter().flat_map(|b| (0..512).map(move |v| [b[0] * 8 + v % 8, b[1] * 8 + (v / 8) % 8, b[2] * 8 + v / 64])).find(|&v| smp.active(v).is_none()).expect("an empty voxel in the bounds");
    for interp in ["box", "trilinear"] {
        let s = fire_scene(dir.path(), &file, "density", &format!(r#"{cb}, "interpolation": "{interp}""#), TURN);
        let (e, st) = build_ok(&s);
        assert_eq!(st.media[0].cycles_bounds_blocks, want_blocks.len() as u64);
        let got = zone_power(&e);
        for b in 0..3 {
            let want = 4.0 * std::f64::consts::PI * l[b] * vol;
            assert!(rel(got[b], want) < 1e-9, "{interp}, band {b}: {} vs {want}", got[b]);
        }
        let fine = crate::FineMedium::from_scene(&s).unwrap();
        let (mut kt, mut al, mut em) = (vec![0.0; 3], vec![0.0; 3], vec![0.0; 3]);
        // Local voxel centre i h (a quarter voxel off it for the half-voxel cells), placed by TURN.
        let at = |ijk: [i32; 3]| {
            let c = DVec3::from(ijk.map(|i| (i as f64 + 0.25) * h));
            DVec3::new(-1.0, 0.0, 1.0) + DVec3::new(c.x, c.z, -c.y)
        };
        fine.at(at(empty), &mut kt, &mut al, &mut em);
        for b in 0..3 {
            let ka = (1.0 - al[b]) * kt[b];
            assert!(rel(ka * em[b], std::f64::consts::PI * l[b]) < 1e-9, "{interp}, band {b}: Ka E {} at the empty voxel {empty:?}", ka * em[b]);
        }
        // Just outside the blocks along x: no light (and no medium unless the grid has some).
        let b0 = want_blocks.iter().next().unwrap();
        let outside = [b0[0] * 8 - 1, b0[1] * 8, b0[2] * 8];
        if !want_blocks.contains(&outside.map(|c| c.div_euclid(8))) {
            fine.at(at(outside), &mut kt, &mut al, &mut em);
            assert!(em.iter().zip(&kt).all(|(e, k)| *e == 0.0 || *k == 0.0), "{interp}: light outside the bounds at {outside:?}");
        }
    }
}

#[test]
fn cycles_bounds_that_cannot_emit_are_refused_with_the_fix() {
    let dir = tempfile::tempdir().unwrap();
    let file = repo().join("scenes/data/fire_zip_full_f030.vdb");
    let cb = r#"{"grids": [{"grid": "density", "above": 1e-6}], "padding": 1, "radiance": [0.3, 0.2, 0.1]}"#;
    let medium = |vacuum: f64, cb: &str, albedo: f64| {
        format!(r#"{{"type": "vdb", "file": "{}", "kt": {{"grid": "density", "scale": 20.0}}, "albedo": {albedo}, "vacuum_below": {vacuum}, "cycles_bounds": {cb}}}"#, file.display())
    };
    let scene = |m: String| {
        let text = format!(
            r#"{{"bands": [{{"name": "R"}}, {{"name": "G"}}, {{"name": "B"}}], "materials": {{"w": {{"reflectance": 0.5}}}},
                "surfaces": [{{"type": "quad", "origin": [0,0,0], "edge_u": [1,0,0], "edge_v": [0,1,0], "material": "w"}}],
                "media": [{m}], "discretisation": {{"zone_size": 0.1}}}}"#
        );
        LoadedScene::from_str(&dir.path().join("scene.json"), &text)
    };
    for (m, want) in [
        (medium(0.0, cb, 0.5), "media[0].cycles_bounds: needs vacuum_below above 0"),
        (medium(1e-4, r#"{"grids": [], "padding": 1, "radiance": 1}"#, 0.5), "media[0].cycles_bounds.grids: is empty"),
        (medium(1e-4, r#"{"grids": [{"grid": "density", "above": -1}], "padding": 1, "radiance": 1}"#, 0.5), "media[0].cycles_bounds.grids[0].above: must be at least 0"),
        (medium(1e-4, r#"{"grids": [{"grid": "density", "above": 0}], "padding": 1, "radiance": 0}"#, 0.5), "media[0].cycles_bounds.radiance: is 0 in every band"),
        (medium(1e-4, r#"{"grids": [{"grid": "density", "above": 0}], "padding": 100, "radiance": 1}"#, 0.5), "media[0].cycles_bounds.padding: 100 is more than 64"),
        (medium(1e-4, r#"{"grids": [{"grid": "density", "above": 0}], "padding": 1, "radiance": 1, "clip": 2}"#, 0.5), "unknown field `clip`"),
    ] {
        let err = scene(m).expect_err("refused").to_string();
        assert!(err.contains(want), "want {want:?} in: {err}");
    }
    // A grid the file lacks, and bounds where nothing absorbs, are the stage's errors.
    let s = scene(medium(1e-4, r#"{"grids": [{"grid": "smoke", "above": 0}], "padding": 1, "radiance": 1}"#, 0.5)).unwrap();
    let err = build_err(&s);
    assert!(err.contains("grid \"smoke\"") && err.contains("no such grid"), "{err}");
    let err = build_err(&scene(medium(1e-4, cb, 1.0)).unwrap());
    assert!(err.contains("absorbs nothing") && err.contains("albedo below 1"), "{err}");
}

#[test]
fn cycles_bounds_blackbody_emits_cycles_radiance_at_its_temperature() {
    // A Principled Volume's blackbody with no Temperature Attribute: T0 over the bounds, added to
    // the constant radiance; the zones emit 4 pi (L + L_bb(T0)) times the blocks' volume.
    let dir = tempfile::tempdir().unwrap();
    let file = repo().join("scenes/data/fire_zip_full_f030.vdb");
    let cb = r#", "cycles_bounds": {"grids": [{"grid": "flame", "above": 0.01}], "padding": 2, "radiance": [0.1, 0.0, 0.0], "blackbody": {"temperature": 1500, "intensity": 0.5, "tint": [1.0, 0.5, 0.25]}}"#;
    let (e, st) = build_ok(&fire_scene(dir.path(), &file, "density", &format!(r#"{cb}, "interpolation": "trilinear""#), TURN));
    let mut f = VdbFile::open(&file).unwrap();
    let g = f.read_float_grid("flame").unwrap();
    let h = g.map.scale[0];
    let seeds: Vec<[i32; 3]> = g.items.iter().filter(|it| it.value > 0.01).map(|it| it.index).collect();
    assert!(g.items.iter().all(|it| it.size == 1));
    let blocks = dilated_blocks(&seeds, 2).len() as f64;
    assert_eq!(st.media[0].cycles_bounds_blocks, blocks as u64);
    let bb = crate::blackbody::radiance(1500.0, 0.5, [1.0, 0.5, 0.25]);
    let got = zone_power(&e);
    for b in 0..3 {
        let want = 4.0 * std::f64::consts::PI * ([0.1, 0.0, 0.0][b] + bb[b]) * blocks * 512.0 * h.powi(3);
        assert!(rel(got[b], want) < 1e-9, "band {b}: {} vs {want}", got[b]);
    }
}
