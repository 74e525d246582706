//! Every artifact kind: round trip, and refusal of truncated, wrong-version, stale, foreign and
//! wrong-kind files, each with a message that names the stage to rerun.

use std::path::Path;
use zonal_format::testing::tiny_elements;
use zonal_format::factors::{self, FactorsInfo};
use zonal_format::solution::{self, SolutionInfo};
use zonal_format::bake::{self, BakeInfo};
use zonal_format::{elements, Artifact, Hasher, InputHash, Kind};

/// Writes one artifact of `kind` made from inputs hashing to `h`.
fn write(kind: Kind, path: &Path, h: InputHash) {
    let bands = vec!["R".to_string(), "G".to_string()];
    match kind {
        Kind::Elements => elements::write(path, "test", h, &tiny_elements(), &[]).unwrap(),
        Kind::Factors => {
            let info = FactorsInfo { method: "rays".into(), patches: 1, zones: 1, matrices: 1, band_matrix: vec![0, 0], row_start: 0, row_end: 2, elements_geometry_hash: "g".into() };
            factors::write(path, "test", h, &bands, &info, None, &[0.0, 1.0, 1.0, 2.0], &[1.0, 3.0], &[0.0, 0.0]).unwrap()
        }
        Kind::Solution => {
            let info = SolutionInfo { band: "R".into(), band_index: 0, patches: 1, zones: 1, method: "cg".into() };
            solution::write(path, "test", h, &bands, &info, solution::SolutionData { radiosity: &[1.0, 2.0], incident: &[0.0; 2], incident_direct: &[0.0; 2] }).unwrap()
        }
        Kind::Bake => {
            let info = BakeInfo { patches: 1, surface_nodes: 4, grid: None, refine: 4, refined_cells: 0, medium_nodes: 0 };
            let data = bake::BakeData { patch_subdivisions: &[1], patch_nodes: &[4], surface: &[1.0; 8], medium: &[], cell_refined: &[], refined_levels: &[], refined: &[] };
            bake::write(path, "test", h, &bands, &info, data).unwrap()
        }
    }
}

/// Opens `path` as `kind` the way its consumer does.
fn open(kind: Kind, path: &Path, h: &InputHash) -> Result<(), String> {
    let r = match kind {
        Kind::Elements => elements::read(path, Some(h)).map(|_| ()),
        Kind::Factors => factors::Factors::open(path, Some(h)).map(|_| ()),
        Kind::Solution => solution::read(path, Some(h)).map(|_| ()),
        Kind::Bake => bake::read(path, Some(h)).map(|_| ()),
    };
    r.map_err(|e| e.to_string())
}

fn hash(s: &str) -> InputHash {
    Hasher::new(s).finish()
}

#[test]
fn round_trip_every_kind() {
    let dir = tempfile::tempdir().unwrap();
    for kind in Kind::ALL {
        let p = dir.path().join(kind.name());
        write(kind, &p, hash("a"));
        open(kind, &p, &hash("a")).unwrap();
        let a = Artifact::open(&p, Some(kind)).unwrap();
        a.verify().unwrap();
        for s in &a.meta().sections {
            assert_eq!(s.offset % 256, 0, "{kind}: section {} not aligned", s.name);
        }
    }
    let e = elements::read(&dir.path().join("ELEMENTS"), None).unwrap();
    assert_eq!(e.elements, tiny_elements());
    let s = solution::read(&dir.path().join("SOLUTION"), None).unwrap();
    assert_eq!(s.radiosity, vec![1.0, 2.0]);
    let f = factors::Factors::open(&dir.path().join("FACTORS"), None).unwrap();
    assert_eq!(f.g(0), &[0.0, 1.0, 1.0, 2.0]);
}

#[test]
fn truncated_file_is_refused_naming_the_stage() {
    let dir = tempfile::tempdir().unwrap();
    for kind in Kind::ALL {
        let p = dir.path().join(kind.name());
        write(kind, &p, hash("a"));
        let bytes = std::fs::read(&p).unwrap();
        for cut in [bytes.len() - 1, bytes.len() / 2, 100, 10] {
            std::fs::write(&p, &bytes[..cut]).unwrap();
            let e = open(kind, &p, &hash("a")).unwrap_err();
            assert!(e.contains("truncated") || e.contains("bad magic") || e.contains("bytes but its header says"), "{kind} cut at {cut}: {e}");
            if cut > 16 {
                assert!(e.contains(kind.producer()), "{kind} cut at {cut}: {e}");
            }
        }
    }
}

#[test]
fn wrong_version_is_refused_with_both_versions() {
    let dir = tempfile::tempdir().unwrap();
    for kind in Kind::ALL {
        let p = dir.path().join(kind.name());
        write(kind, &p, hash("a"));
        let mut bytes = std::fs::read(&p).unwrap();
        bytes[16..20].copy_from_slice(&99u32.to_le_bytes());
        std::fs::write(&p, &bytes).unwrap();
        let e = open(kind, &p, &hash("a")).unwrap_err();
        assert!(e.contains(&format!("format version 99 of {kind}, but this build of zonal reads version {}", kind.version())), "{e}");
        assert!(e.contains(kind.producer()), "{e}");
    }
}

#[test]
fn stale_input_hash_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    for kind in Kind::ALL {
        let p = dir.path().join(kind.name());
        write(kind, &p, hash("old inputs"));
        let e = open(kind, &p, &hash("new inputs")).unwrap_err();
        assert!(e.contains("stale: made from inputs with hash"), "{e}");
        assert!(e.contains(kind.producer()), "{e}");
        assert!(e.contains(&p.display().to_string()), "the message names the file: {e}");
    }
}

#[test]
fn foreign_and_wrong_kind_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("foreign.bin");
    std::fs::write(&p, b"P6\n2 2\n255\n0123456789ab").unwrap();
    for kind in Kind::ALL {
        let e = open(kind, &p, &hash("a")).unwrap_err();
        assert!(e.contains("not a zonal artifact (bad magic bytes)"), "{e}");
    }
    let s = dir.path().join("solution");
    write(Kind::Solution, &s, hash("a"));
    let e = open(Kind::Factors, &s, &hash("a")).unwrap_err();
    assert!(e.contains("this is a SOLUTION artifact; expected a FACTORS file made by zonal-formfactors"), "{e}");
    // A byte flipped in the data passes `open` (cheap) but fails `verify` (the CRC).
    let mut bytes = std::fs::read(&s).unwrap();
    let n = bytes.len();
    bytes[n - 1] ^= 0x40;
    std::fs::write(&s, &bytes).unwrap();
    let a = Artifact::open(&s, Some(Kind::Solution)).unwrap();
    let e = a.verify().unwrap_err().to_string();
    assert!(e.contains("data checksum"), "{e}");
    // Corrupt metadata JSON.
    let mut bytes = std::fs::read(&s).unwrap();
    bytes[130] = b'#';
    std::fs::write(&s, &bytes).unwrap();
    let e = open(Kind::Solution, &s, &hash("a")).unwrap_err();
    assert!(e.contains("corrupt SOLUTION artifact: metadata JSON"), "{e}");
}

#[test]
fn failed_write_keeps_the_previous_artifact() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("e.zel");
    write(Kind::Elements, &p, hash("a"));
    let before = std::fs::read(&p).unwrap();
    let mut bad = tiny_elements();
    bad.zone_kt.pop(); // shape mismatch: the writer refuses before touching the file
    assert!(elements::write(&p, "test", hash("b"), &bad, &[]).is_err());
    assert_eq!(std::fs::read(&p).unwrap(), before);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary left behind");
}

/// A hierarchical factors file in the layout development builds wrote before parts (no
/// `share_depth`, one share per element) is refused by name, not read as one.
#[test]
fn hierarchical_factors_without_share_depth_are_refused() {
    use zonal_format::container::Data;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("factors.zff");
    let info = FactorsInfo { method: "rays".into(), patches: 1, zones: 0, matrices: 1, band_matrix: vec![0], row_start: 0, row_end: 1, elements_geometry_hash: "g".into() };
    let hier = factors::HierInfo { nodes: 1, blocks: 1, members: 0, share_depth: 3, unit: vec![1.0], link_ratio: 0.5, link_tolerance: 0.1, cluster_cone_deg: 30.0 };
    let (child, element, blocks) = ([u32::MAX; 2], [0u32], [0u32; 2]);
    let data = factors::HierData { tree_child: &child, tree_element: &element, blocks: &blocks, values: &[0.5], complete: true, members: &[] };
    factors::write_hierarchical(&p, "test", hash("a"), &["R".into()], &info, None, &hier, data, &[1.0], &[0.5]).unwrap();
    let f = factors::Factors::open(&p, Some(&hash("a"))).unwrap();
    assert_eq!(f.hierarchy.as_ref().map(|h| h.share_depth), Some(3));
    assert_eq!(f.hier_tree().unwrap().unwrap().share_depth, 3);
    // The same file with `info.hierarchy` as those builds wrote it.
    let mut v = serde_json::to_value(&info).unwrap();
    let mut h = serde_json::to_value(&hier).unwrap();
    h.as_object_mut().unwrap().remove("share_depth");
    v.as_object_mut().unwrap().insert("hierarchy".into(), h);
    let mut w = zonal_format::ArtifactWriter::new(Kind::Factors, "test", hash("a"), &["R".into()]);
    w.info(v);
    w.section("weight", &[1, 1], Data::F64(&[1.0])).section("escape", &[1, 1], Data::F64(&[0.5]));
    w.section("tree_child", &[1, 2], Data::U32(&child)).section("tree_element", &[1], Data::U32(&element)).section("blocks", &[1, 2], Data::U32(&blocks));
    w.section("block_g", &[1, 1], Data::F64(&[0.5])).section("member_share", &[1, 0], Data::F64(&[]));
    w.write(&p).unwrap();
    let e = open(Kind::Factors, &p, &hash("a")).unwrap_err();
    assert!(e.contains("FACTORS artifact in an unreleased earlier layout (info.hierarchy has no share_depth"), "{e}");
    assert!(e.contains(&p.display().to_string()) && e.contains("rerun zonal-formfactors"), "{e}");
    // Not current either, so that rerunning zonal-formfactors remakes it.
    std::fs::write(zonal_format::report::report_path(&p), "{}").unwrap();
    assert!(!zonal_format::current::is_current(&p, Kind::Factors, &hash("a")));
    factors::write_hierarchical(&p, "test", hash("a"), &["R".into()], &info, None, &hier, data, &[1.0], &[0.5]).unwrap();
    std::fs::write(zonal_format::report::report_path(&p), "{}").unwrap();
    assert!(zonal_format::current::is_current(&p, Kind::Factors, &hash("a")));
    // A depth deeper than the operator lays out is refused as corrupt.
    let hier = factors::HierInfo { share_depth: factors::MAX_SHARE_DEPTH + 1, ..hier };
    factors::write_hierarchical(&p, "test", hash("a"), &["R".into()], &info, None, &hier, data, &[1.0], &[0.5]).unwrap();
    let e = open(Kind::Factors, &p, &hash("a")).unwrap_err();
    assert!(e.contains("corrupt FACTORS artifact: info.hierarchy.share_depth 17 is above 16"), "{e}");
}

/// An ELEMENTS file in the layout development builds wrote before the input files were recorded
/// (no `info.files`) is refused by name, and is not current.
#[test]
fn elements_without_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("elements.zel");
    write(Kind::Elements, &p, hash("a"));
    std::fs::write(zonal_format::report::report_path(&p), "{}").unwrap();
    assert!(zonal_format::current::is_current(&p, Kind::Elements, &hash("a")));
    // The key renamed in place (same length: offsets and checksum stay valid).
    let mut bytes = std::fs::read(&p).unwrap();
    let at = bytes.windows(8).position(|w| w == b"\"files\":").unwrap();
    bytes[at + 1..at + 6].copy_from_slice(b"fileZ");
    std::fs::write(&p, &bytes).unwrap();
    for e in [open(Kind::Elements, &p, &hash("a")).unwrap_err(), elements::read_info(&p).unwrap_err().to_string()] {
        assert!(e.contains("ELEMENTS artifact in an unreleased earlier layout (info has no files") && e.contains("rerun zonal-voxelize"), "{e}");
        assert!(e.contains(&p.display().to_string()), "{e}");
    }
    assert!(!zonal_format::current::is_current(&p, Kind::Elements, &hash("a")));
}
