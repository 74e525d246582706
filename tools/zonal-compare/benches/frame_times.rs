//! The time of one frame, on the real tools: per shipped scene the pipeline once (voxelize,
//! formfactors, solve, bake), then the main camera rendered `RUNS` times in the default `baked`
//! mode and `RUNS` times in `hybrid`, each a fresh zonal-render run; the median of the render
//! reports' `render_seconds` (the frame itself, without reading the inputs, the setup and the
//! encoding) per mode, their ratio and the target for the scene. Prints JSON lines; asserts
//! nothing about the times.
//!
//! Run: `make bench`, or `cargo bench -p zonal-compare --bench frame_times` with the tools built
//! (`cargo build --release --workspace --bins`). Environment:
//! - `ZONAL_BIN_DIR`: the tools' folder (default `target/release` of the workspace).
//! - `ZONAL_BENCH_FRAME_SCENES`: comma-separated scene names under `scenes/` (default the Cornell
//!   trio and blender-smoke-128).
use anyhow::{ensure, Context, Result};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// zonal-render runs per mode.
const RUNS: usize = 5;

/// The per-frame goal of issue 26 (seconds, 2 cores).
fn target(scene: &str) -> f64 {
    if scene.starts_with("cornell") {
        0.1
    } else {
        0.5
    }
}

mod common;
use common::TempDir;

fn line(scene: &str, mut v: Value) {
    let mut o = serde_json::Map::new();
    o.insert("bench".into(), json!("frame_times"));
    o.insert("scene".into(), json!(scene));
    if let Value::Object(fields) = &mut v {
        o.append(fields);
    }
    println!("{}", Value::Object(o));
}

fn p(x: &Path) -> Result<&str> {
    zonal_cli::path_arg(x)
}

/// The scene `name` with its files resolved, in `d`, in `mode`; its main camera as a path file.
fn write_scene(root: &Path, name: &str, d: &Path, mode: &str) -> Result<(PathBuf, PathBuf, Vec<String>, Value)> {
    let scenes = root.join("scenes");
    let src = scenes.join(format!("{name}.json"));
    let mut scene: Value = serde_json::from_str(&std::fs::read_to_string(&src).with_context(|| format!("{}", src.display()))?)?;
    for key in ["surfaces", "media"] {
        for it in scene[key].as_array_mut().into_iter().flatten() {
            if let Some(Value::String(f)) = it.get_mut("file") {
                *f = scenes.join(f.as_str()).to_string_lossy().into_owned();
            }
        }
    }
    scene.as_object_mut().context("a scene is an object")?.remove("camera_paths");
    scene["discretisation"]["render"]["mode"] = json!(mode);
    let sc = d.join(format!("scene-{mode}.json"));
    std::fs::write(&sc, serde_json::to_string_pretty(&scene)?)?;
    let cam = scene["cameras"][0].clone();
    let cams = d.join("main.json");
    std::fs::write(&cams, serde_json::to_string(&json!({"name": "main", "frames": [cam]}))?)?;
    let bands = scene["bands"].as_array().context("no bands")?.iter().filter_map(|b| b["name"].as_str().map(String::from)).collect();
    Ok((sc, cams, bands, cam))
}

fn main() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize()?;
    let bin = std::env::var_os("ZONAL_BIN_DIR").map(PathBuf::from).unwrap_or_else(|| root.join("target/release"));
    let names = std::env::var("ZONAL_BENCH_FRAME_SCENES").unwrap_or_else(|_| "cornell-clear,cornell-thick-block,cornell-fog,blender-smoke-128".into());
    for t in ["zonal-voxelize", "zonal-formfactors", "zonal-solve", "zonal-bake", "zonal-render"] {
        if !bin.join(t).exists() {
            line("-", json!({"skipped": format!("{} is not built: cargo build --release --workspace --bins (or set ZONAL_BIN_DIR)", bin.join(t).display())}));
            return Ok(());
        }
    }
    let tools = zonal_cli::Tools { dir: bin, quiet: true };
    let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    for name in names.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let tmp = TempDir::new(name)?;
        let d = tmp.0.as_path();
        let load = std::fs::read_to_string("/proc/loadavg").ok().and_then(|s| s.split_whitespace().next().and_then(|x| x.parse::<f64>().ok()));
        let (baked, cams, bands, cam) = write_scene(&root, name, d, "baked")?;
        let (hybrid, _, _, _) = write_scene(&root, name, d, "hybrid")?;
        let (el, ff) = (d.join("elements.zel"), d.join("factors.zff"));
        tools.run("zonal-voxelize", &["--scene", p(&baked)?, "-o", p(&el)?])?;
        tools.run("zonal-formfactors", &["--scene", p(&baked)?, "--elements", p(&el)?, "-o", p(&ff)?])?;
        for b in &bands {
            tools.run("zonal-solve", &["--scene", p(&baked)?, "--elements", p(&el)?, "--factors", p(&ff)?, "--band", b, "-o", p(&d.join(format!("solution-{b}.zsol")))?])?;
        }
        let bake_s = tools.run("zonal-bake", &["--scene", p(&baked)?, "--elements", p(&el)?, "-o", p(&d.join("bake.zbk"))?])?;
        let mut medians = vec![];
        for (mode, sc) in [("baked", &baked), ("hybrid", &hybrid)] {
            let (images, report) = (d.join(format!("images-{mode}")), d.join(format!("render-{mode}.json")));
            let mut times = vec![];
            let mut rays = 0;
            for _ in 0..RUNS {
                tools.run("zonal-render", &["--scene", p(sc)?, "--elements", p(&el)?, "--solutions", p(d)?, "--images", p(&images)?, "--report", p(&report)?, "--cameras", p(&cams)?, "--force"])?;
                let r: Value = serde_json::from_str(&std::fs::read_to_string(&report)?)?;
                ensure!(r["mode"] == mode, "{}: mode {} is not {mode}", report.display(), r["mode"]);
                times.push(r["render_seconds"].as_f64().context("render_seconds")?);
                rays = r["rays"].as_u64().unwrap_or(0);
            }
            let m = zonal_cli::median(times.clone());
            medians.push(m);
            line(name, json!({"mode": mode, "width": cam["width"], "height": cam["height"], "runs": RUNS, "median_frame_seconds": zonal_cli::round4(m),
                "frame_seconds": times.iter().map(|&t| zonal_cli::round4(t)).collect::<Vec<_>>(), "rays": rays, "cpus": cpus, "load_at_start": load}));
        }
        let t = target(name);
        line(name, json!({"summary": true, "baked_median_seconds": zonal_cli::round4(medians[0]), "hybrid_median_seconds": zonal_cli::round4(medians[1]),
            "hybrid_over_baked": zonal_cli::round4(medians[1] / medians[0]), "target_seconds": t, "meets_target": medians[0] <= t, "bake_seconds": zonal_cli::round4(bake_s)}));
    }
    Ok(())
}
