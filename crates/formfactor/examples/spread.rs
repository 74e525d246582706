//! Spread of the rays estimator over seeds on the analytic configurations of the tests.
//!
//! `cargo run --release -p zonal-formfactor --example spread -- CONFIG K SEEDS [RAYS [RINGS|KTL]]`
//! with CONFIG one of `p05`, `p1`, `p2` (parallel unit squares, K x K patches, d = 0.5, 1, 2),
//! `perp` (perpendicular squares), `disk` (coaxial 64-gons when K = 64, RINGS equal-area rings),
//! `cube` (one zone of Kt L = KTL in a closed box of K x K patches a face). Prints the mean and
//! standard deviation over seeds 0..SEEDS of the relative error of the one-sided (raw rows) and
//! smoothed factors; `TIMES=1` prints the smoothing's time.
mod common;
use common::{patch, quads};
use zonal_core::{DVec3, Elements};
use zonal_formfactor::{compute, smooth::smooth, Settings, RawRows, analytic};

fn ring_polygon(k: usize, z: f64, up: bool) -> Vec<DVec3> {
    let mut v: Vec<DVec3> = (0..k).map(|i| { let a = std::f64::consts::TAU * i as f64 / k as f64; DVec3::new(a.cos(), a.sin(), z) }).collect();
    if !up { v.reverse(); }
    v
}
/// A k-gon of circumradius 1 as `rings` concentric rings of k (quads, the centre ring triangles).
fn disk(e: &mut Elements, k: usize, rings: usize, z: f64, up: bool) -> std::ops::Range<usize> {
    let start = e.patch_count();
    let n = if up { DVec3::Z } else { -DVec3::Z };
    let pt = |i: usize, r: f64| { let a = std::f64::consts::TAU * (i % k) as f64 / k as f64; DVec3::new(r * a.cos(), r * a.sin(), z) };
    for ring in 0..rings {
        // equal-area rings of the polygon: radius sqrt(ring / rings)
        let (r0, r1) = (((ring) as f64 / rings as f64).sqrt(), ((ring + 1) as f64 / rings as f64).sqrt());
        for i in 0..k {
            let mut c: Vec<DVec3> = if ring == 0 { vec![DVec3::new(0.0, 0.0, z), pt(i, r1), pt(i + 1, r1)] } else { vec![pt(i, r0), pt(i + 1, r0), pt(i + 1, r1), pt(i, r1)] };
            if !up { c.reverse(); }
            patch(e, &c, n);
        }
    }
    start..e.patch_count()
}
fn block(f: &RawRows, a: std::ops::Range<usize>, b: std::ops::Range<usize>) -> f64 {
    a.map(|i| b.clone().map(|j| f.row(0, i)[j] as f64).sum::<f64>()).sum()
}
fn ms(v: &[f64]) -> (f64, f64) { let n = v.len() as f64; let m = v.iter().sum::<f64>() / n; (m, (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt()) }
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let what = a[1].as_str();
    let k: usize = a[2].parse().unwrap();
    let seeds: u64 = a[3].parse().unwrap();
    let rays: u32 = a.get(4).map(|s| s.parse().unwrap()).unwrap_or(4096);
    let rings: usize = a.get(5).map(|s| s.parse().unwrap()).unwrap_or(1);
    let mut e = Elements { bands: vec!["b".into()], ..Default::default() };
    if what == "cube" {
        let ktl: f64 = a.get(5).map(|s| s.parse().unwrap()).unwrap_or(1.0);
        let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
        let faces: Vec<_> = [(DVec3::ZERO, x, y), (z, y, x), (DVec3::ZERO, z, x), (y, x, z), (DVec3::ZERO, y, z), (x, z, y)].iter().map(|&(o, u, v)| quads(&mut e, o, u, v, k, k)).collect();
        let g = zonal_core::ZoneGrid { origin: [0.0; 3], cell: [1.0; 3], dims: [1, 1, 1] };
        e.grid = Some(g); e.cell_zone = vec![0]; e.zone_cell.push(0); e.zone_kt.push(ktl); e.zone_albedo.push(0.5); e.zone_emission.push(0.0); e.zone_volume.push(1.0);
        let zk = e.patch_count();
        let mut vals: Vec<Vec<f64>> = vec![vec![]; 3];
        for seed in 0..seeds {
            let st = Settings { rays_per_element: rays, seed, ..Settings::default() };
            let (mut f, _) = compute(&e, &st, 0..e.element_count(), &|_| {}).unwrap();
            let raw_z: Vec<f64> = faces.iter().map(|fr| block(&f, zk..zk + 1, fr.clone())).collect();
            let raw_p: Vec<f64> = faces.iter().map(|fr| block(&f, fr.clone(), zk..zk + 1)).collect();
            smooth(&mut f);
            let sm: Vec<f64> = faces.iter().map(|fr| block(&f, zk..zk + 1, fr.clone())).collect();
            vals[0].extend(raw_z); vals[1].extend(raw_p); vals[2].extend(sm);
        }
        let all: Vec<f64> = vals.concat();
        let mean = all.iter().sum::<f64>() / all.len() as f64;
        let r: Vec<String> = vals.iter().map(|v| { let (m, s) = ms(v); format!("{:+.2e}±{:.2e}", m / mean - 1.0, s / mean) }).collect();
        println!("cube k={k} ktl={ktl} seeds={seeds}: zone row {} | patch rows {} | smoothed {}", r[0], r[1], r[2]);
        return;
    }
    let (lo, hi, exact, area) = match what {
        "p05" | "p1" | "p2" => {
            let d = match what { "p05" => 0.5, "p1" => 1.0, _ => 2.0 };
            let lo = quads(&mut e, DVec3::ZERO, DVec3::X, DVec3::Y, k, k);
            let hi = quads(&mut e, DVec3::new(0.0, 0.0, d), DVec3::Y, DVec3::X, k, k);
            (lo, hi, analytic::parallel_rectangles(1.0, 1.0, d), 1.0)
        }
        "perp" => {
            let lo = quads(&mut e, DVec3::ZERO, DVec3::X, DVec3::Y, k, k);
            let hi = quads(&mut e, DVec3::ZERO, DVec3::Y, DVec3::Z, k, k);
            (lo, hi, analytic::perpendicular_rectangles(1.0, 1.0, 1.0), 1.0)
        }
        _ => {
            let lo = disk(&mut e, k, rings, 0.0, true);
            let hi = disk(&mut e, k, rings, 1.0, false);
            let area: f64 = lo.clone().map(|i| e.patch_area[i]).sum();
            let g = analytic::polygon_exchange_area(&ring_polygon(k, 0.0, true), &ring_polygon(k, 1.0, false), 8);
            (lo, hi, g / area, area)
        }
    };
    let (mut x, mut y, mut s) = (vec![], vec![], vec![]);
    let t0 = std::time::Instant::now();
    for seed in 0..seeds {
        let st = Settings { rays_per_element: rays, seed, ..Settings::default() };
        let (mut f, _) = compute(&e, &st, 0..e.element_count(), &|_| {}).unwrap();
        x.push(block(&f, lo.clone(), hi.clone()) / area / exact - 1.0);
        y.push(block(&f, hi.clone(), lo.clone()) / area / exact - 1.0);
        let ts = std::time::Instant::now();
        let sm = smooth(&mut f);
        if std::env::var("TIMES").is_ok() { eprintln!("smooth {:.3}s iters {}", ts.elapsed().as_secs_f64(), sm.iterations); }
        s.push(block(&f, lo.clone(), hi.clone()) / area / exact - 1.0);
    }
    let dt = t0.elapsed().as_secs_f64() / seeds as f64;
    let (xm, xs) = ms(&x); let (ym, ys) = ms(&y); let (sm, ss) = ms(&s);
    let worst = s.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    println!("{what} k={k} rings={rings} rays={rays} rows={} seeds={seeds} {dt:.2}s/run: one-sided {xm:+.2e}±{xs:.1e} {ym:+.2e}±{ys:.1e} | smoothed mean {sm:+.2e} (se {:.1e}) sd {ss:.2e} worst {worst:.2e}", e.element_count(), ss / (seeds as f64).sqrt());
}
