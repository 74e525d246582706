//! Bias check of the rays estimator on parallel unit squares: per-row errors against each patch's
//! exact factor (contour integral), mean and spread over rows and seeds.
//!
//! `cargo run --release -p zonal-formfactor --example bias -- K RAYS SEEDS D` (per-row study at
//! distance D; `DUMP=1` writes `seed,row,error,exact` lines to stderr), or `-- K RAYS SEEDS` for
//! the one-sided and smoothed totals at d = 0.5, 1, 2.
mod common;
use common::quads;
use zonal_core::{DVec3, Elements};
use zonal_formfactor::{compute, smooth::smooth, Settings, RawRows, analytic};

fn block(f: &RawRows, a: std::ops::Range<usize>, b: std::ops::Range<usize>) -> f64 {
    a.map(|i| b.clone().map(|j| f.row(0, i)[j] as f64).sum::<f64>()).sum()
}
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let k: usize = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(16);
    let rays: u32 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(4096);
    let seeds: u64 = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(8);
    if let Some(d) = args.get(4) { rows_study(k, rays, seeds, d.parse().unwrap()); return; }
    for d in [0.5, 1.0, 2.0] {
        let mut e = Elements { bands: vec!["b".into()], ..Default::default() };
        let lo = quads(&mut e, DVec3::ZERO, DVec3::X, DVec3::Y, k, k);
        let hi = quads(&mut e, DVec3::new(0.0, 0.0, d), DVec3::Y, DVec3::X, k, k);
        let exact = analytic::parallel_rectangles(1.0, 1.0, d);
        let (mut a, mut b, mut s) = (vec![], vec![], vec![]);
        for seed in 0..seeds {
            let st = Settings { rays_per_element: rays, seed, ..Settings::default() };
            let (mut f, _) = compute(&e, &st, 0..e.element_count(), &|_| {}).unwrap();
            a.push(block(&f, lo.clone(), hi.clone()) / exact - 1.0);
            b.push(block(&f, hi.clone(), lo.clone()) / exact - 1.0);
            smooth(&mut f);
            s.push(block(&f, lo.clone(), hi.clone()) / exact - 1.0);
        }
        let ms = |v: &[f64]| { let n = v.len() as f64; let m = v.iter().sum::<f64>() / n; let sd = (v.iter().map(|x| (x-m)*(x-m)).sum::<f64>() / (n-1.0)).sqrt(); (m, sd, sd / n.sqrt()) };
        let (am, asd, ase) = ms(&a); let (bm, bsd, bse) = ms(&b); let (sm, ssd, sse) = ms(&s);
        println!("k={k} rays={rays} d={d}: lo->hi mean {am:+.2e} sd {asd:.2e} se {ase:.1e} | hi->lo {bm:+.2e} sd {bsd:.2e} se {bse:.1e} | smoothed {sm:+.2e} sd {ssd:.2e} se {sse:.1e}");
    }
}

#[allow(dead_code, clippy::needless_range_loop)]
pub fn rows_study(k: usize, rays: u32, seeds: u64, d: f64) {
    let mut e = Elements { bands: vec!["b".into()], ..Default::default() };
    let lo = quads(&mut e, DVec3::ZERO, DVec3::X, DVec3::Y, k, k);
    let hi = quads(&mut e, DVec3::new(0.0, 0.0, d), DVec3::Y, DVec3::X, k, k);
    let o = DVec3::new(0.0, 0.0, d);
    let sq_hi = [o, o + DVec3::Y, o + DVec3::X + DVec3::Y, o + DVec3::X];
    let sq_lo = [DVec3::ZERO, DVec3::X, DVec3::X + DVec3::Y, DVec3::Y];
    let corners = |e: &Elements, i: usize| -> Vec<DVec3> { e.patch_corners(i).collect() };
    let ex: Vec<f64> = (0..e.element_count()).map(|i| {
        let tgt: &[DVec3] = if i < lo.end { &sq_hi } else { &sq_lo };
        analytic::polygon_exchange_area(&corners(&e, i), tgt, 16)
    }).collect();
    let mut z = vec![]; // normalised errors
    let mut rel_tot = vec![];
    for seed in 0..seeds {
        let st = Settings { rays_per_element: rays, seed, ..Settings::default() };
        let (f, _) = compute(&e, &st, 0..e.element_count(), &|_| {}).unwrap();
        let mut tot = 0.0; let mut extot = 0.0;
        for i in 0..e.element_count() {
            let tgt = if i < lo.end { hi.clone() } else { lo.clone() };
            let g: f64 = tgt.map(|j| f.row(0, i)[j] as f64).sum();
            let a = e.patch_area[i];
            z.push((g - ex[i]) / a);
            if std::env::var("DUMP").is_ok() { eprintln!("{seed},{i},{},{}", (g - ex[i]) / a, ex[i] / a); }
            tot += g; extot += ex[i];
        }
        rel_tot.push(tot / extot - 1.0);
    }
    let n = z.len() as f64;
    let m = z.iter().sum::<f64>() / n;
    let sd = (z.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)).sqrt();
    let mut abs: Vec<f64> = z.iter().map(|x| ((x - m) / sd).abs()).collect();
    abs.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let q = |p: f64| abs[((abs.len() - 1) as f64 * p) as usize];
    let kurt = z.iter().map(|x| ((x - m) / sd).powi(4)).sum::<f64>() / n;
    let fex = ex[0] / e.patch_area[0];
    println!("rows k={k} rays={rays} d={d}: per-row F error mean {m:+.3e} (se {:.1e}), sd {sd:.3e} (rel to F~{fex:.3}: {:.2e}); |z| q50 {:.2} q99 {:.2} max {:.2} kurtosis {kurt:.2}; totals {:?}", sd / n.sqrt(), sd / fex, q(0.5), q(0.99), abs[abs.len()-1], rel_tot.iter().map(|x| format!("{x:+.1e}")).collect::<Vec<_>>());
}
