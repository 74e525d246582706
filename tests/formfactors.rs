//! zonal-formfactors end to end: sharded (`--rows`) + `merge` equals an unsharded run exactly,
//! the report has the fields, a second run is "up to date".

use crate::util;
use zonal_core::{DVec3, Elements, ZoneGrid, NO_VERTEX, VACUUM};

/// A closed unit box (2 x 2 patches a face, inward) filled with 2 x 2 x 2 zones of Kt 0.7.
fn box_elements() -> Elements {
    let mut e = Elements { bands: vec!["R".into(), "G".into(), "B".into()], ..Default::default() };
    let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
    for (o, eu, ev) in [(DVec3::ZERO, x, y), (z, y, x), (DVec3::ZERO, z, x), (y, x, z), (DVec3::ZERO, y, z), (x, z, y)] {
        let nrm = eu.cross(ev);
        for j in 0..2 {
            for i in 0..2 {
                let p = |a: usize, b: usize| o + eu * ((i + a) as f64 / 2.0) + ev * ((j + b) as f64 / 2.0);
                let base = e.vertices.len() as u32;
                for c in [p(0, 0), p(1, 0), p(1, 1), p(0, 1)] {
                    e.vertices.push(c.to_array());
                }
                e.patch_vertices.push([base, base + 1, base + 2, base + 3]);
                e.patch_area.push(0.25);
                e.patch_normal.push(nrm.to_array());
                e.patch_centroid.push(((p(0, 0) + p(1, 1)) * 0.5).to_array());
                e.patch_surface.push(0);
                e.patch_reflectance.extend([0.5; 3]);
                e.patch_emission.extend([0.0; 3]);
            }
        }
    }
    assert!(e.patch_vertices.iter().all(|v| v[3] != NO_VERTEX));
    let g = ZoneGrid { origin: [0.0; 3], cell: [0.5; 3], dims: [2, 2, 2] };
    e.grid = Some(g);
    e.cell_zone = vec![VACUUM; 8];
    for c in 0..8u32 {
        e.cell_zone[c as usize] = c;
        e.zone_cell.push(c);
        e.zone_kt.extend([0.7; 3]);
        e.zone_albedo.extend([0.5; 3]);
        e.zone_emission.extend([0.0; 3]);
        e.zone_volume.push(0.125);
    }
    e
}

#[test]
fn shards_merge_to_the_unsharded_factors_and_reports_are_complete() {
    let dir = util::tempdir("formfactors");
    let d = dir.path();
    let el = d.join("elements.zel");
    zonal_format::elements::write(&el, "test", zonal_format::Hasher::new("t").finish(), &box_elements()).unwrap();
    let scene = util::root().join("scenes/cornell-fog.json");
    let scene = scene.to_str().unwrap();
    let args = |out: &str, rows: Option<&str>| {
        let mut v = vec!["--scene".to_string(), scene.to_string(), "--elements".into(), "elements.zel".into(), "-o".into(), out.to_string(), "--quiet".into()];
        if let Some(r) = rows {
            v.push("--rows".into());
            v.push(r.into());
        }
        v
    };
    let run = |a: Vec<String>| util::run_ok(d, "zonal-formfactors", &a.iter().map(String::as_str).collect::<Vec<_>>());
    run(args("whole.zff", None));
    run(args("a.zff", Some("0..10")));
    run(args("b.zff", Some("10..32")));
    util::run_ok(d, "zonal-formfactors", &["merge", "-o", "merged.zff", "b.zff", "a.zff"]);
    let w = zonal_format::factors::Factors::open(&d.join("whole.zff"), None).unwrap();
    let m = zonal_format::factors::Factors::open(&d.join("merged.zff"), None).unwrap();
    assert_eq!(w.info.n(), 32);
    assert_eq!(w.info.matrices, 1);
    assert_eq!(w.g(0), m.g(0));
    assert_eq!(w.weight(0), m.weight(0));
    assert_eq!(w.escape(0), m.escape(0));
    let rep = util::read_json(&d.join("whole.zff.report.json"));
    for k in ["method", "seconds", "rays", "rays_per_second", "grid_steps", "row_sum_defect_max", "row_sum_defect_mean", "reciprocity_defect_max_before", "reciprocity_defect_max_after", "standard_error_estimate", "matrices", "left_out"] {
        assert!(rep.get(k).is_some(), "report lacks {k}: {rep}");
    }
    assert!(rep["row_sum_defect_max"].as_f64().unwrap() < 1e-6);
    assert_eq!(rep["reciprocity_defect_max_after"].as_f64().unwrap(), 0.0);
    // Up to date the second time.
    let o = run(args("whole.zff", None));
    assert!(String::from_utf8_lossy(&o.stderr).contains("up to date"));
    // A merge of a non-shard is refused with the reason.
    let o = util::run(d, "zonal-formfactors", &["merge", "-o", "x.zff", "whole.zff"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a shard"));
}
