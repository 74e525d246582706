//! Hemi-cube factor time on a cornell-fog-sized element set (5 walls of a unit room, open front,
//! filled with Kt 1.5; cell size 1/k for k = 4, 6, 10: cornell-fog is k = 10, 500 patches + 1000
//! zones), at resolutions 32 and 64 (medians of 3 runs) and the default 128 at k = 10 (one run).
//! One JSON line per case. Run: `cargo bench -p zonal-formfactor --bench hemicube`.
mod common;
use common::room;
use zonal_formfactor::{compute, smooth::smooth, Method, Settings};

fn main() {
    let mut cases: Vec<(usize, u32, usize)> = vec![];
    for k in [4usize, 6, 10] {
        for res in [32u32, 64] {
            cases.push((k, res, 3));
        }
    }
    cases.push((10, 128, 1));
    for (k, res, n) in cases {
        let e = room(k);
        let s = Settings { method: Method::Hemicube, hemicube_resolution: res, ..Settings::default() };
        let mut runs = vec![];
        for _ in 0..n {
            let t = std::time::Instant::now();
            let (mut f, st) = compute(&e, &s, 0..e.element_count(), &|_| {}).expect("valid");
            let est = t.elapsed().as_secs_f64();
            smooth(&mut f);
            runs.push((t.elapsed().as_secs_f64(), est, st.rays, st.grid_steps));
        }
        runs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (total, est, rays, steps) = runs[runs.len() / 2];
        println!(
            "{{\"bench\":\"formfactors_hemicube\",\"resolution\":{res},\"elements\":{},\"patches\":{},\"zones\":{},\"seconds\":{total:.3},\"estimate_seconds\":{est:.3},\"rays\":{rays},\"rays_per_second\":{:.0},\"grid_steps_per_second\":{:.0},\"runs\":{n},\"threads\":{}}}",
            e.element_count(), e.patch_count(), e.zone_count(), rays as f64 / est, steps as f64 / est, rayon::current_num_threads()
        );
    }
}
