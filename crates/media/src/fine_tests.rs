//! The fine medium against exact results and against `build`.

use super::*;
use crate::tests::{build_ok, rel, repo, scene_in};
use crate::MediaStats;
use std::path::Path;
use zonal_core::Elements;

/// SplitMix64: a few reproducible random numbers without a dependency.
struct Rand(u64);

impl Rand {
    fn f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn dir(&mut self) -> DVec3 {
        let z = 2.0 * self.f64() - 1.0;
        let phi = 2.0 * std::f64::consts::PI * self.f64();
        let r = (1.0 - z * z).sqrt();
        DVec3::new(r * phi.cos(), r * phi.sin(), z)
    }
    fn point(&mut self, lo: DVec3, hi: DVec3) -> DVec3 {
        lo + (hi - lo) * DVec3::new(self.f64(), self.f64(), self.f64())
    }
}

/// The chord of `ray` (unit direction) through the box `[lo, hi]` on `[t0, t1]`, found without the
/// slab test: the crossings of the six face planes whose point lies on the face, sorted.
fn chord(ray: &Ray, lo: DVec3, hi: DVec3, t0: f64, t1: f64) -> f64 {
    let inside = |p: DVec3| (0..3).all(|a| p[a] >= lo[a] - 1e-12 && p[a] <= hi[a] + 1e-12);
    let mut ts = vec![];
    for a in 0..3 {
        if ray.dir[a] == 0.0 {
            continue;
        }
        for plane in [lo[a], hi[a]] {
            let t = (plane - ray.origin[a]) / ray.dir[a];
            if inside(ray.at(t)) {
                ts.push(t);
            }
        }
    }
    if inside(ray.origin) {
        ts.push(0.0);
    }
    let (Some(a), Some(b)) = (ts.iter().cloned().reduce(f64::min), ts.iter().cloned().reduce(f64::max)) else { return 0.0 };
    (b.min(t1) - a.max(t0)).max(0.0)
}

/// Brute force: the optical depth of band 0 by midpoint sampling of `at` with step `h`, and a
/// bound on its error: each sample interval that holds a jump of Kt is off by at most
/// `h * |jump|`, and the walk's intervals bound the jumps (two per interval, each at most its Kt).
fn sampled(m: &FineMedium, ray: &Ray, t0: f64, t1: f64, h: f64) -> (f64, f64) {
    let nb = m.bands();
    let (mut kt, mut al, mut em) = (vec![0.0; nb], vec![0.0; nb], vec![0.0; nb]);
    let n = ((t1 - t0) / h).ceil() as usize;
    let h = (t1 - t0) / n as f64;
    let mut sum = 0.0;
    for i in 0..n {
        m.at(ray.at(t0 + (i as f64 + 0.5) * h), &mut kt, &mut al, &mut em);
        sum += kt[0] * h;
    }
    let mut bound = 0.0;
    m.walk(ray, t0, t1, |s| {
        bound += 2.0 * h * s.kt[0];
        true
    });
    (sum, bound)
}

fn depth(m: &FineMedium, ray: &Ray, t0: f64, t1: f64) -> Vec<f64> {
    let mut out = vec![0.0; m.bands()];
    m.optical_depth(ray, t0, t1, &mut out);
    out
}

#[test]
fn homogeneous_box_optical_depth_is_kt_times_the_chord() {
    let (lo, hi) = (DVec3::new(0.23, -0.4, 1.0), DVec3::new(0.71, 0.9, 1.37));
    let m = FineMedium::from_boxes(2, vec![(lo.to_array(), hi.to_array(), vec![3.5, 0.25], vec![0.4, 1.0], vec![2.0, 7.0])]);
    assert_eq!(m.bands(), 2);
    assert_eq!(m.bounds(), Some((lo, hi)));
    let mut r = Rand(1);
    let mut crossed = 0;
    for i in 0..2000 {
        let o = r.point(lo - 1.0, hi + 1.0);
        // Half of the rays aimed at a point of the box.
        let d = if i % 4 < 2 { (r.point(lo, hi) - o).normalize() } else { r.dir() };
        let ray = Ray::new(o, d);
        // Unbounded, and clipped to a random [t0, t1].
        let (t0, t1) = if i % 2 == 0 { (0.0, f64::INFINITY) } else { (r.f64(), 1.0 + 2.0 * r.f64()) };
        let c = chord(&ray, lo, hi, t0, t1);
        let d = depth(&m, &ray, t0, t1);
        assert!((d[0] - 3.5 * c).abs() <= 1e-12 * (1.0 + 3.5 * c), "ray {i}: {} vs {}", d[0], 3.5 * c);
        assert!((d[1] - 0.25 * c).abs() <= 1e-12 * (1.0 + 0.25 * c));
        crossed += (c > 0.0) as u32;
    }
    assert!(crossed > 600, "{crossed}");
    // One segment with the box's coefficients; emission is dropped where albedo is 1 (Ka = 0).
    let ray = Ray::new(DVec3::new(0.0, 0.0, 1.1), DVec3::X);
    let mut n = 0;
    m.walk(&ray, 0.0, 10.0, |s| {
        assert!((s.t0 - 0.23).abs() < 1e-15 && (s.t1 - 0.71).abs() < 1e-15);
        assert_eq!((s.kt, s.albedo, s.emission), (&[3.5, 0.25][..], &[0.4, 1.0][..], &[2.0, 0.0][..]));
        n += 1;
        true
    });
    assert_eq!(n, 1);
    let (mut kt, mut al, mut em) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    m.at(DVec3::new(0.5, 0.0, 1.2), &mut kt, &mut al, &mut em);
    assert_eq!((kt, al, em), ([3.5, 0.25], [0.4, 1.0], [2.0, 0.0]));
    m.at(DVec3::new(0.1, 0.0, 1.2), &mut kt, &mut al, &mut em);
    assert_eq!((kt, al, em), ([0.0; 2], [0.0; 2], [0.0; 2]));
    assert!(FineMedium::empty(3).is_empty() && FineMedium::empty(3).bounds().is_none());
}

#[test]
fn overlapping_boxes_add_with_weighted_albedo_and_emission() {
    // build's overlapping-media case: Kt adds, albedo Ks-weighted, emission Ka-weighted.
    let m = FineMedium::from_boxes(1, vec![([0.0; 3], [1.0; 3], vec![1.0], vec![0.5], vec![2.0]), ([0.55, 0.0, 0.0], [1.25, 1.0, 1.0], vec![4.0], vec![0.25], vec![10.0])]);
    let ray = Ray::new(DVec3::new(-1.0, 0.5, 0.5), DVec3::X);
    let mut segs = vec![];
    m.walk(&ray, 0.0, f64::INFINITY, |s| {
        segs.push((s.t0 - 1.0, s.t1 - 1.0, s.kt[0], s.albedo[0], s.emission[0]));
        true
    });
    let want = [(0.0, 0.55, 1.0, 0.5, 2.0), (0.55, 1.0, 5.0, 1.5 / 5.0, (0.5 * 2.0 + 3.0 * 10.0) / 3.5), (1.0, 1.25, 4.0, 0.25, 10.0)];
    assert_eq!(segs.len(), 3, "{segs:?}");
    for (g, w) in segs.iter().zip(want) {
        assert!((g.0 - w.0).abs() < 1e-12 && (g.1 - w.1).abs() < 1e-12, "{g:?} vs {w:?}");
        assert!(rel(g.2, w.2) < 1e-12 && rel(g.3, w.3) < 1e-12 && rel(g.4, w.4) < 1e-12, "{g:?} vs {w:?}");
    }
    assert!(rel(depth(&m, &ray, 0.0, f64::INFINITY)[0], 0.55 + 5.0 * 0.45 + 4.0 * 0.25) < 1e-12);
    let (mut kt, mut al, mut em) = ([0.0], [0.0], [0.0]);
    m.at(DVec3::new(0.8, 0.5, 0.5), &mut kt, &mut al, &mut em);
    assert!(rel(kt[0], 5.0) < 1e-12 && rel(al[0], 0.3) < 1e-12 && rel(em[0], 31.0 / 3.5) < 1e-12);
    // Stopping early stops: only the first interval is seen.
    let mut n = 0;
    m.walk(&ray, 0.0, f64::INFINITY, |_| {
        n += 1;
        false
    });
    assert_eq!(n, 1);
    // A visit that walks again (a shadow ray from inside a walk) gets its own scratch.
    let mut inner = 0.0;
    m.walk(&ray, 0.0, f64::INFINITY, |s| {
        inner += depth(&m, &ray, s.t0, s.t1)[0];
        true
    });
    assert!(rel(inner, 0.55 + 5.0 * 0.45 + 4.0 * 0.25) < 1e-12);
    // Disjoint boxes along one ray: passed through one after the other, in order.
    let d = FineMedium::from_boxes(1, vec![([2.0, 0.0, 0.0], [3.0, 1.0, 1.0], vec![2.0], vec![0.0], vec![0.0]), ([0.0; 3], [1.0; 3], vec![1.0], vec![0.0], vec![0.0])]);
    let mut segs = vec![];
    d.walk(&ray, 0.0, f64::INFINITY, |s| {
        segs.push((s.t0, s.t1, s.kt[0]));
        true
    });
    assert_eq!(segs, vec![(1.0, 2.0, 1.0), (3.0, 4.0, 2.0)]);
    // Random rays: optical depth adds over the two boxes (each alone is exact).
    let a = FineMedium::from_boxes(1, vec![([0.0; 3], [1.0; 3], vec![1.0], vec![0.5], vec![2.0])]);
    let b = FineMedium::from_boxes(1, vec![([0.55, 0.0, 0.0], [1.25, 1.0, 1.0], vec![4.0], vec![0.25], vec![10.0])]);
    let mut r = Rand(2);
    for _ in 0..2000 {
        let ray = Ray::new(r.point(DVec3::splat(-0.5), DVec3::splat(1.5)), r.dir());
        let (t0, t1) = (0.3 * r.f64(), 0.5 + 3.0 * r.f64());
        let want = depth(&a, &ray, t0, t1)[0] + depth(&b, &ray, t0, t1)[0];
        assert!((depth(&m, &ray, t0, t1)[0] - want).abs() < 1e-12 * (1.0 + want));
    }
}

/// The blender-fire scene's medium, and build's zones of it.
fn fire() -> (LoadedScene, FineMedium, Elements, MediaStats) {
    let s = LoadedScene::load(&repo().join("scenes/blender-fire.json")).unwrap();
    let m = FineMedium::from_scene(&s).unwrap_or_else(|e| panic!("{e}"));
    let (e, st) = build_ok(&s);
    (s, m, e, st)
}

#[test]
fn blender_fire_keeps_every_voxel_and_the_kt_integral() {
    let (_, m, _, st) = fire();
    let ms = &st.media[0];
    assert_eq!(m.voxel_count(), ms.voxels_kept);
    assert!(m.voxel_count() > 5000, "{}", m.voxel_count());
    let g = m.grids();
    assert_eq!(g.len(), 1);
    // The VDB's own voxel (float32 0.05), the bounds of what build kept.
    assert!(g[0].cell.iter().all(|&c| rel(c, ms.voxel.unwrap()) < 1e-15), "{:?}", g[0].cell);
    let [lo, hi] = ms.bounds.unwrap();
    let (blo, bhi) = m.bounds().unwrap();
    assert!((blo - DVec3::from(lo)).abs().max_element() < 1e-12 && (bhi - DVec3::from(hi)).abs().max_element() < 1e-12, "{blo} {bhi} vs {lo:?} {hi:?}");
    let ki = m.kt_integral();
    for b in 0..3 {
        assert!(rel(ki[b], st.kt_integral_zones[b]) < 1e-6, "band {b}: {} vs {}", ki[b], st.kt_integral_zones[b]);
        assert!(rel(ki[b], st.kt_integral_input[b]) < 1e-12);
    }
    // Grey Kt: every band's Kt is the same everywhere.
    assert!(m.same_kt(0, 1) && m.same_kt(0, 2));
}

#[test]
fn blender_fire_walk_agrees_with_point_sampling() {
    let (_, m, e, _) = fire();
    let (lo, hi) = m.bounds().unwrap();
    let mut r = Rand(3);
    let nb = m.bands();
    let (mut kt, mut al, mut em) = (vec![0.0; nb], vec![0.0; nb], vec![0.0; nb]);
    let mut total = 0.0;
    for i in 0..150 {
        // Rays from outside and from inside the medium, some clipped.
        let o = if i % 3 == 0 { r.point(lo, hi) } else { r.point(lo - 1.0, hi + 1.0) };
        let ray = Ray::new(o, r.dir());
        let (t0, t1) = if i % 4 == 0 { (0.1, 1.5) } else { (0.0, 6.0) };
        let d = depth(&m, &ray, t0, t1);
        let (s, bound) = sampled(&m, &ray, t0, t1, 2e-4);
        assert!((d[0] - s).abs() <= bound + 1e-9, "ray {i}: walk {} vs sampled {s} (bound {bound})", d[0]);
        total += d[0];
        // Each interval's coefficients are the point values at its middle; intervals increase.
        let mut last = t0;
        m.walk(&ray, t0, t1, |sg| {
            assert!(sg.t0 >= last - 1e-12 && sg.t1 > sg.t0 && sg.t1 <= t1);
            last = sg.t1;
            m.at(ray.at(0.5 * (sg.t0 + sg.t1)), &mut kt, &mut al, &mut em);
            assert_eq!((&kt[..], &al[..], &em[..]), (sg.kt, sg.albedo, sg.emission));
            true
        });
    }
    assert!(total > 1.0, "the rays must see the fire: {total}");
    // The zone average along the same rays is a different field (it smooths the voxels) but holds
    // the same Kt: a ray through the middle sees comparable optical depth.
    let grid = e.grid.unwrap();
    let ray = Ray::new(DVec3::new(-3.0, 0.5 * (lo.y + hi.y), 0.5 * (lo.z + hi.z)), DVec3::X);
    let mut zone = 0.0;
    grid.walk(&ray, 0.0, 10.0, |s| {
        let k = e.cell_zone[s.cell as usize];
        if k != zonal_core::VACUUM {
            zone += e.kt(k as usize, 0) * (s.t1 - s.t0);
        }
        true
    });
    let fine = depth(&m, &ray, 0.0, 10.0)[0];
    assert!(fine > 0.0 && zone > 0.0 && (fine / zone) < 3.0 && (zone / fine) < 3.0, "{fine} vs {zone}");
}

#[test]
fn overlapping_vdb_and_box_add_and_match_point_sampling() {
    let file = repo().join("scenes/data/fire_zip_full_f030.vdb");
    let vdb = format!(
        r#"{{"type": "vdb", "file": "{}", "placement": {{"origin": [-1,0,1], "x_axis": [1,0,0], "y_axis": [0,0,-1], "z_axis": [0,1,0]}},
            "kt": {{"grid": "density", "scale": 20.0}}, "albedo": 0.9, "emission": {{"grid": "flame", "scale": [60, 24, 6]}}, "vacuum_below": 0.0001}}"#,
        file.display()
    );
    let bx = r#"{"type": "homogeneous", "min": [-0.33, 0.21, -0.4], "max": [0.17, 0.93, 0.26], "kt": [2.0, 3.0, 0.5], "albedo": 0.2, "emission": 5.0}"#;
    let both = FineMedium::from_scene(&scene_in(Path::new("/x"), &format!("{vdb}, {bx}"), 0.1)).unwrap();
    let a = FineMedium::from_scene(&scene_in(Path::new("/x"), &vdb, 0.1)).unwrap();
    let b = FineMedium::from_scene(&scene_in(Path::new("/x"), bx, 0.1)).unwrap();
    assert!(!both.same_kt(0, 1));
    let (lo, hi) = (DVec3::new(-0.4, 0.1, -0.5), DVec3::new(0.3, 1.0, 0.4));
    let mut r = Rand(4);
    let nb = 3;
    let (mut k1, mut a1, mut e1) = (vec![0.0; nb], vec![0.0; nb], vec![0.0; nb]);
    let (mut k2, mut a2, mut e2) = (vec![0.0; nb], vec![0.0; nb], vec![0.0; nb]);
    for i in 0..150 {
        let ray = Ray::new(r.point(lo, hi), r.dir());
        let want: Vec<f64> = (0..nb).map(|c| depth(&a, &ray, 0.0, 4.0)[c] + depth(&b, &ray, 0.0, 4.0)[c]).collect();
        let got = depth(&both, &ray, 0.0, 4.0);
        for c in 0..nb {
            assert!((got[c] - want[c]).abs() < 1e-11 * (1.0 + want[c]), "ray {i} band {c}: {} vs {}", got[c], want[c]);
        }
        let (s, bound) = sampled(&both, &ray, 0.0, 4.0, 2e-4);
        assert!((got[0] - s).abs() <= bound + 1e-9, "ray {i}: {} vs {s} +- {bound}", got[0]);
        // Merged intervals: Ka-weighted emission, Ks-weighted albedo, from the two parts.
        both.walk(&ray, 0.0, 4.0, |sg| {
            let p = ray.at(0.5 * (sg.t0 + sg.t1));
            a.at(p, &mut k1, &mut a1, &mut e1);
            b.at(p, &mut k2, &mut a2, &mut e2);
            for c in 0..nb {
                let kt = k1[c] + k2[c];
                let ks = a1[c] * k1[c] + a2[c] * k2[c];
                let (ka1, ka2) = (k1[c] * (1.0 - a1[c]), k2[c] * (1.0 - a2[c]));
                assert!(rel(sg.kt[c], kt) < 1e-12 && (sg.albedo[c] - ks / kt).abs() < 1e-12, "{sg:?}");
                let em = if ka1 + ka2 > 0.0 { (ka1 * e1[c] + ka2 * e2[c]) / (ka1 + ka2) } else { 0.0 };
                assert!((sg.emission[c] - em).abs() <= 1e-12 * em.max(1.0), "{sg:?} vs {em}");
            }
            true
        });
    }
    let ki = both.kt_integral();
    for c in 0..nb {
        assert!(rel(ki[c], a.kt_integral()[c] + b.kt_integral()[c]) < 1e-12);
    }
}

#[test]
fn from_zones_is_the_zone_field() {
    let (_, _, e, _) = fire();
    let grid = e.grid.unwrap();
    let nb = e.band_count();
    let m = FineMedium::from_zones(&e);
    assert_eq!(m.voxel_count(), e.zone_count() as u64);
    let (mut k, mut a, mut x) = (vec![0.0; nb], vec![0.0; nb], vec![0.0; nb]);
    for z in 0..e.zone_count() {
        m.at(grid.cell_center(e.zone_cell[z]), &mut k, &mut a, &mut x);
        assert_eq!(&k[..], &e.zone_kt[z * nb..(z + 1) * nb]);
        assert_eq!(&a[..], &e.zone_albedo[z * nb..(z + 1) * nb]);
    }
    // The walk is the grid's own DDA over the zones.
    let mut r = Rand(5);
    for _ in 0..200 {
        let ray = Ray::new(r.point(grid.min() - 1.0, grid.max() + 1.0), r.dir());
        let mut want = 0.0;
        grid.walk(&ray, 0.0, 8.0, |s| {
            let z = e.cell_zone[s.cell as usize];
            if z != zonal_core::VACUUM {
                want += e.kt(z as usize, 0) * (s.t1 - s.t0);
            }
            true
        });
        assert_eq!(depth(&m, &ray, 0.0, 8.0)[0], want);
    }
}

#[test]
fn a_vacuum_scene_is_empty() {
    let s = LoadedScene::load(&repo().join("scenes/cornell-clear.json")).unwrap();
    let m = FineMedium::from_scene(&s).unwrap();
    assert!(m.is_empty() && m.bounds().is_none() && m.bands() == 3);
    let mut out = [1.0; 3];
    m.optical_depth(&Ray::new(DVec3::ZERO, DVec3::X), 0.0, 1.0, &mut out);
    assert_eq!(out, [0.0; 3]);
    // vacuum_kt applies to a box too.
    let s = scene_in(Path::new("/x"), r#"{"type": "homogeneous", "min": [0,0,0], "max": [1,1,1], "kt": 1e-9, "albedo": 0.5}"#, 0.5);
    assert!(FineMedium::from_scene(&s).unwrap().is_empty());
}
