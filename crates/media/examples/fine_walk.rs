//! Load time, voxel count and single-thread walk throughput of a scene's fine medium.
//!
//! `cargo run --release -p zonal-media --example fine_walk -- [scene.json] [rays]`
//! (default `scenes/blender-fire.json`, 200000 rays). Rays start at random points of a box twice
//! the medium's bounds and aim at random points of the bounds; a step is one interval visited.

use std::time::Instant;
use zonal_core::{DVec3, Ray};
use zonal_media::FineMedium;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).map(String::as_str).unwrap_or("scenes/blender-fire.json");
    let rays: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(200_000);
    let scene = zonal_scene::LoadedScene::load(std::path::Path::new(path)).unwrap_or_else(|e| panic!("{e}"));
    let t = Instant::now();
    let m = FineMedium::from_scene(&scene).unwrap_or_else(|e| panic!("{e}"));
    let load = t.elapsed().as_secs_f64();
    let Some((lo, hi)) = m.bounds() else {
        println!("{path}: no media");
        return;
    };
    println!("{path}: loaded in {:.3} s: {} voxels kept in {} cells, grids {:?}", load, m.voxel_count(), m.cell_count(), m.grids());
    let mut s = 0x1234_5678_9abc_def0u64;
    let mut u = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let ext = hi - lo;
    let mut pt = |a: DVec3, b: DVec3| a + (b - a) * DVec3::new(u(), u(), u());
    let rs: Vec<Ray> = (0..rays)
        .map(|_| {
            let o = pt(lo - 0.5 * ext, hi + 0.5 * ext);
            let d = (pt(lo, hi) - o).normalize();
            Ray::new(o, d)
        })
        .collect();
    let mut tau = [0.0; 16];
    let nb = m.bands();
    for (name, full) in [("walk (all intervals)", true), ("optical_depth", false)] {
        let t = Instant::now();
        let mut steps = 0u64;
        let mut sum = 0.0;
        for r in &rs {
            if full {
                m.walk(r, 0.0, f64::INFINITY, |sg| {
                    steps += 1;
                    sum += sg.kt[0] * (sg.t1 - sg.t0);
                    true
                });
            } else {
                m.optical_depth(r, 0.0, f64::INFINITY, &mut tau[..nb]);
                sum += tau[0];
            }
        }
        let secs = t.elapsed().as_secs_f64();
        if full {
            // DDA cells crossed (vacuum included) by the same rays through the voxel grids.
            let mut cells = 0u64;
            for g in m.grids() {
                for r in &rs {
                    g.walk(r, 0.0, f64::INFINITY, |_| {
                        cells += 1;
                        true
                    });
                }
            }
            println!("{name}: {cells} grid cells crossed, {:.1} M cells/s", cells as f64 / secs / 1e6);
            println!(
                "{name}: {rays} rays, {steps} intervals in {secs:.3} s: {:.1} M intervals/s, {:.2} M rays/s (mean tau {:.4})",
                steps as f64 / secs / 1e6,
                rays as f64 / secs / 1e6,
                sum / rays as f64
            );
        } else {
            println!("{name}: {:.2} M rays/s (mean tau {:.4})", rays as f64 / secs / 1e6, sum / rays as f64);
        }
    }
}
