//! Factor time and rays per second on a cornell-fog-sized element set (5 walls of a unit room,
//! open front, filled with Kt 1.5), at default settings (4096 rays per element), for cell sizes
//! 1/4, 1/6 and 1/10 (cornell-fog: 500 patches + 1000 zones). Prints one JSON line per size
//! (medians of 3 runs), then the real scenes/cornell-fog.json (voxelized as zonal-voxelize does:
//! 504 patches with the light, 1000 zones). Run: `cargo bench -p zonal-formfactor`.
mod common;
use common::{cornell_fog, room};
use zonal_core::Elements;
use zonal_formfactor::{compute, smooth::smooth, Settings};

fn main() {
    let sets: Vec<(&str, Elements)> = vec![("room-4", room(4)), ("room-6", room(6)), ("room-10", room(10)), ("cornell-fog", cornell_fog())];
    for (name, e) in sets {
        let s = Settings::default();
        let mut runs = vec![];
        for _ in 0..3 {
            let t = std::time::Instant::now();
            let (mut f, st) = compute(&e, &s, 0..e.element_count(), &|_| {}).expect("valid");
            let est = t.elapsed().as_secs_f64();
            smooth(&mut f);
            runs.push((t.elapsed().as_secs_f64(), est, st.rays, st.grid_steps));
        }
        runs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (total, est, rays, steps) = runs[1];
        println!(
            "{{\"bench\":\"formfactors_rays\",\"set\":\"{name}\",\"elements\":{},\"patches\":{},\"zones\":{},\"seconds\":{total:.3},\"estimate_seconds\":{est:.3},\"rays\":{rays},\"rays_per_second\":{:.0},\"grid_steps_per_second\":{:.0},\"threads\":{}}}",
            e.element_count(), e.patch_count(), e.zone_count(), rays as f64 / est, steps as f64 / est, rayon::current_num_threads()
        );
    }
}
