//! Render benchmarks (plain `fn main`, JSON lines on stdout; medians of several runs).
//!
//! - `mpix`: Mpixels/s at 512 x 512 on a cornell-fog-sized element set (10 x 10 patches per
//!   wall, 2 x 2 on the light, 10^3 zones of Kt = 1.5), flat and smooth, 2 x 2 samples.
//! - `dolly-60`: the 60 frames of docs/scenes.md's dolly-60 (256 x 256, rendered and encoded to EXR
//!   and PNG) from one `Renderer`, against one frame; the setup (BVHs, corner radiosities) is
//!   timed apart because it is done once per run.
//!
//! Run: `cargo bench -p zonal-renderer` (add `RUSTFLAGS="-C target-cpu=native"` to compare with
//! LIMITS.md).

use std::time::Instant;
use zonal_core::DVec3;
use zonal_image::files::{exr_bytes, png_bytes, PngMapping};
use zonal_renderer::synthetic::{cornell, radiosity_from};
use zonal_renderer::Renderer;
use zonal_scene::{Camera, RenderMode};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn camera(z: f64, size: u32) -> Camera {
    Camera { name: "main".into(), eye: [0.5, 0.5, z], look_at: [0.5, 0.5, 0.5], up: [0.0, 1.0, 0.0], vfov_deg: 40.0, width: size, height: size }
}

fn main() {
    let e = cornell(10, 2, Some((10, 1.5)));
    // A plausible smooth field: brighter near the light, dimmer towards the floor.
    let light = DVec3::new(0.5, 1.0, 0.5);
    let rad = radiosity_from(
        &e,
        |i, b, p| e.patch_emission[i * 3 + b] + 2.0 / (0.2 + (p - light).length_squared()),
        |_, _, p| 1.0 / (0.3 + (p - light).length_squared()),
    );
    let threads = rayon::current_num_threads();
    for mode in [RenderMode::Flat, RenderMode::Smooth] {
        let r = Renderer::new(&e, &rad, mode, 2).expect("renderer");
        let cam = camera(2.2, 512);
        let times: Vec<f64> = (0..3)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(r.render(&cam).expect("render"));
                t.elapsed().as_secs_f64()
            })
            .collect();
        let s = median(times);
        let px = 512.0 * 512.0;
        println!(
            "{}",
            serde_json::json!({"bench": "mpix", "scene": "cornell-fog-sized", "mode": mode, "width": 512, "height": 512, "samples": 4,
                "patches": e.patch_count(), "zones": e.zone_count(), "threads": threads, "seconds": s,
                "mpix_per_second": px / s / 1e6, "mrays_per_second": 4.0 * px / s / 1e6})
        );
    }

    // dolly-60: one Renderer, 60 frames, each rendered and encoded; against one frame.
    let setup = Instant::now();
    let r = Renderer::new(&e, &rad, RenderMode::Smooth, 2).expect("renderer");
    let setup_s = setup.elapsed().as_secs_f64();
    let names = e.bands.clone();
    let map = PngMapping::for_bands(&names);
    let frame = |f: usize| {
        let t = Instant::now();
        let img = r.render(&camera(2.2 - 0.01 * f as f64, 256)).expect("render");
        std::hint::black_box((exr_bytes(&img, &names).expect("exr"), png_bytes(&img, map, 1.0).expect("png")));
        t.elapsed().as_secs_f64()
    };
    let one = median((0..5).map(|_| frame(0)).collect());
    let t = Instant::now();
    let per: Vec<f64> = (0..60).map(frame).collect();
    let total = t.elapsed().as_secs_f64();
    println!(
        "{}",
        serde_json::json!({"bench": "dolly-60", "scene": "cornell-fog-sized", "mode": "smooth", "width": 256, "height": 256, "samples": 4,
            "threads": threads, "setup_seconds": setup_s, "one_frame_seconds": one, "sixty_frames_seconds": total,
            "median_frame_seconds": median(per), "ratio_sixty_to_one": total / one})
    );
}
