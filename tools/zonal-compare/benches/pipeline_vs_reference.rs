//! The zonal pipeline against the path tracer at equal image error, on the real tools: the whole
//! pipeline for a scene along its camera path `dolly-60` (60 frames), timed stage by stage; our
//! block relMAE `eps_z` on frame 0 (= the scene's main camera) against the committed converged
//! reference; then zonal-reference on frame 0 alone at a short `n0` spp, whose standard-error
//! image predicts its own block relMAE `e0`. The reference is unbiased with standard error
//! ~ 1/sqrt(spp); against the same converged reference (whose own block noise `f` adds in
//! quadrature) it shows `eps_z` at `n* = n0 (e0 / sqrt(eps_z^2 - f^2))^2` spp (`n_star_vs_truth
//! = n0 (e0 / eps_z)^2` is the conservative variant, `ratio_vs_truth`); a `4 n0` run checks the
//! scaling (predicted errors in the ratio ~2). Its cost per spp per frame (start-up taken out, from
//! 2-spp runs) times `n*` times 60 frames plus its start-up once is the reference's time for the
//! path at our error. Prints JSON lines (what they mean: tools/zonal-compare/README.md); asserts
//! nothing about the ratio.
//!
//! Run: `make bench`, or `cargo bench -p zonal-compare --bench pipeline_vs_reference` with the
//! tools built (`cargo build --release --workspace --bins`). Environment:
//! - `ZONAL_BIN_DIR`: the tools' folder (default `target/release` of the workspace).
//! - `ZONAL_BENCH_SCENE`: `cornell-fog` (default) or `cornell-clear`: `scenes/<scene>.json`.
//! - `ZONAL_BENCH_REFERENCE`: the converged reference's `0000.exr` (its `0000.stderr.exr` beside
//!   it); default `tests/data/reference/<scene>/main/0000.exr`. Without it the bench prints a
//!   `skipped` line and exits 0.
//! - `ZONAL_BENCH_N0`: the short reference run's spp (default 64).
use anyhow::{ensure, Context, Result};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;
use zonal_image::metrics::{compare, Image};

/// Block size of the block relMAE (zonal-compare's default).
const BLOCK: usize = 8;
/// The camera path.
const PATH: &str = "dolly-60";
/// The name of the one-frame camera path the reference renders.
const FRAME0: &str = "frame0";
/// Start-up runs at 2 spp (the median is used).
const STARTUP_RUNS: usize = 3;

mod common;
use common::TempDir;

use zonal_cli::Tools;

/// A path as a command-line argument.
fn p(x: &Path) -> Result<&str> {
    zonal_cli::path_arg(x)
}

/// An EXR as zonal-render and zonal-reference write it (channels sorted by name).
fn read(path: &Path) -> Result<Image> {
    let (w, h, channels) = zonal_image::files::read_exr(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let (bands, planes) = channels.into_iter().unzip();
    Ok(Image { width: w as usize, height: h as usize, bands, planes })
}

fn same_layout(a: &Image, b: &Image, what: &str) -> Result<()> {
    ensure!((a.width, a.height, &a.bands) == (b.width, b.height, &b.bands), "{what}: {}x{} [{}] vs {}x{} [{}]", a.width, a.height, a.bands.join(","), b.width, b.height, b.bands.join(","));
    Ok(())
}


/// `x` rounded to 4 significant digits (null if not finite).
fn r4(x: f64) -> Value {
    json!(zonal_cli::round4(x))
}

fn line(kind: &str, scene: &str, mut v: Value) {
    let mut o = serde_json::Map::new();
    o.insert("bench".into(), json!("pipeline_vs_reference"));
    o.insert("line".into(), json!(kind));
    o.insert("scene".into(), json!(scene));
    if let Value::Object(fields) = &mut v {
        o.append(fields);
    }
    println!("{}", Value::Object(o));
}

fn main() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize()?;
    let scene_name = std::env::var("ZONAL_BENCH_SCENE").unwrap_or_else(|_| "cornell-fog".into());
    ensure!(["cornell-fog", "cornell-clear"].contains(&scene_name.as_str()), "ZONAL_BENCH_SCENE must be cornell-fog or cornell-clear, not {scene_name}");
    let bin = std::env::var_os("ZONAL_BIN_DIR").map(PathBuf::from).unwrap_or_else(|| root.join("target/release"));
    let n0: u32 = std::env::var("ZONAL_BENCH_N0").ok().map(|s| s.parse()).transpose().context("ZONAL_BENCH_N0")?.unwrap_or(64);
    ensure!(n0 > 2, "ZONAL_BENCH_N0 must exceed 2 (the start-up runs use 2 spp)");
    let ref_exr = std::env::var_os("ZONAL_BENCH_REFERENCE").map(PathBuf::from).unwrap_or_else(|| root.join(format!("tests/data/reference/{scene_name}/main/0000.exr")));
    let ref_se_exr = ref_exr.with_file_name(format!("{}.stderr.exr", ref_exr.file_stem().and_then(|s| s.to_str()).unwrap_or("0000")));
    for (what, f) in [("converged reference", &ref_exr), ("its standard errors", &ref_se_exr)] {
        if !f.exists() {
            line("skipped", &scene_name, json!({"why": format!("no {what} {} (set ZONAL_BENCH_REFERENCE, or ZONAL_BENCH_SCENE=cornell-clear)", f.display())}));
            return Ok(());
        }
    }
    let tools_needed = ["zonal-voxelize", "zonal-formfactors", "zonal-solve", "zonal-bake", "zonal-render", "zonal-reference"];
    if let Some(t) = tools_needed.iter().find(|t| !bin.join(t).exists()) {
        line("skipped", &scene_name, json!({"why": format!("{} is not built: cargo build --release --workspace --bins (or set ZONAL_BIN_DIR)", bin.join(t).display())}));
        return Ok(());
    }
    let tools = Tools { dir: bin, quiet: true };
    let t_bench = Instant::now();
    let load = std::fs::read_to_string("/proc/loadavg").ok().and_then(|s| s.split_whitespace().next().and_then(|x| x.parse::<f64>().ok()));
    let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);

    // 1. The scene and its camera path in a fresh folder.
    let tmp = TempDir::new("dolly")?;
    let d = tmp.0.as_path();
    let scenes = root.join("scenes");
    let scene_src = scenes.join(format!("{scene_name}.json"));
    let mut scene: Value = serde_json::from_str(&std::fs::read_to_string(&scene_src).with_context(|| format!("{}", scene_src.display()))?)?;
    for key in ["surfaces", "media"] {
        for it in scene[key].as_array_mut().into_iter().flatten() {
            if let Some(Value::String(f)) = it.get_mut("file") {
                *f = scenes.join(f.as_str()).to_string_lossy().into_owned();
            }
        }
    }
    let path_file = scene["camera_paths"].as_array().and_then(|v| v.iter().find(|c| c["name"] == PATH)).and_then(|c| c["file"].as_str()).with_context(|| format!("{}: no camera path {PATH}", scene_src.display()))?.to_string();
    let dolly_text = std::fs::read_to_string(scenes.join(&path_file))?;
    std::fs::write(d.join(&path_file), &dolly_text)?;
    let sc = d.join("scene.json");
    std::fs::write(&sc, serde_json::to_string_pretty(&scene)?)?;
    let dolly: Value = serde_json::from_str(&dolly_text)?;
    let frames = dolly["frames"].as_array().context("the camera path has no frames")?;
    let n_frames = frames.len();
    let main_cam = &scene["cameras"][0];
    let frame0_is_main = ["eye", "look_at", "up", "vfov_deg", "width", "height"].iter().all(|k| frames[0][k] == main_cam[k]);
    let bands: Vec<String> = scene["bands"].as_array().context("no bands")?.iter().filter_map(|b| b["name"].as_str().map(String::from)).collect();

    // The pipeline.
    let (el, ff) = (d.join("elements.zel"), d.join("factors.zff"));
    let t_vox = tools.run("zonal-voxelize", &["--scene", p(&sc)?, "-o", p(&el)?])?;
    let t_ff = tools.run("zonal-formfactors", &["--scene", p(&sc)?, "--elements", p(&el)?, "-o", p(&ff)?])?;
    let mut t_solve = serde_json::Map::new();
    for b in &bands {
        let so = d.join(format!("solution-{b}.zsol"));
        let t = tools.run("zonal-solve", &["--scene", p(&sc)?, "--elements", p(&el)?, "--factors", p(&ff)?, "--band", b, "-o", p(&so)?])?;
        t_solve.insert(b.clone(), json!(t));
    }
    let t_solve_sum: f64 = t_solve.values().filter_map(Value::as_f64).sum();
    // The bake (the default baked render reads it; other modes do not need it).
    let baked = scene["discretisation"]["render"]["mode"].as_str().is_none_or(|m| m == "baked");
    let t_bake = if baked { tools.run("zonal-bake", &["--scene", p(&sc)?, "--elements", p(&el)?, "-o", p(&d.join("bake.zbk"))?])? } else { 0.0 };
    let images = d.join("images");
    let cams = d.join(&path_file);
    let t_render = tools.run("zonal-render", &["--scene", p(&sc)?, "--elements", p(&el)?, "--solutions", p(d)?, "--images", p(&images)?, "--report", p(&images.join(format!("{PATH}.report.json")))?, "--cameras", p(&cams)?])?;
    let rendered = (0..n_frames).filter(|&k| zonal_image::files::frame_path(&images, PATH, k, "exr").exists()).count();
    ensure!(rendered == n_frames, "zonal-render wrote {rendered} of {n_frames} frames");
    let setup = t_vox + t_ff + t_solve_sum + t_bake;
    let total = setup + t_render;
    let r4map = |m: &serde_json::Map<String, Value>| Value::Object(m.iter().map(|(k, v)| (k.clone(), r4(v.as_f64().unwrap_or(f64::NAN)))).collect());
    line("zonal", &scene_name, json!({"path": PATH, "frames": n_frames, "cpus": cpus, "loadavg_1min_at_start": load,
        "voxelize_s": r4(t_vox), "formfactors_s": r4(t_ff), "solve_s": r4(t_solve_sum), "solve_s_per_band": r4map(&t_solve),
        "bake_s": r4(t_bake), "render_s": r4(t_render), "render_s_per_frame": r4(t_render / n_frames as f64), "total_s": r4(total), "runs": 1}));

    // 2. Our error on frame 0 against the converged reference.
    let truth = read(&ref_exr)?;
    let truth_se = read(&ref_se_exr)?;
    same_layout(&truth_se, &truth, "converged reference vs its standard errors")?;
    let ours = read(&zonal_image::files::frame_path(&images, PATH, 0, "exr"))?;
    same_layout(&ours, &truth, "our frame 0 vs the converged reference")?;
    let m = compare(&ours, &truth, Some(&truth_se), BLOCK);
    let eps_z = m.block_rel_mae;
    let truth_noise = m.noise.as_ref().map_or(f64::NAN, |n| n.block_rel_mae);
    line("zonal_error", &scene_name, json!({"frame": 0, "frame0_is_main_camera": frame0_is_main, "block": BLOCK,
        "eps_z_block_rel_mae": r4(eps_z), "pixel_rel_mae": r4(m.pixel_rel_mae), "bias": r4(m.bias),
        "converged_reference_noise_block_rel_mae": r4(truth_noise), "reference": ref_exr.display().to_string()}));

    // 3. The reference on frame 0 alone: start-up (2 spp), n0 and 4 n0.
    let f0 = d.join("frame0.json");
    std::fs::write(&f0, serde_json::to_string(&json!({"name": FRAME0, "frames": [frames[0].clone()]}))?)?;
    let reference = |spp: u32, seed: u32, tag: &str| -> Result<(f64, PathBuf)> {
        let out = d.join(format!("reference-{tag}"));
        let t = tools.run("zonal-reference", &["--scene", p(&sc)?, "--elements", p(&el)?, "--images", p(&out)?, "--cameras", p(&f0)?, "--spp", &spp.to_string(), "--seed", &seed.to_string()])?;
        Ok((t, out))
    };
    let startup_2spp = zonal_cli::median((0..STARTUP_RUNS).map(|k| reference(2, 1000 + k as u32, &format!("2spp-{k}")).map(|r| r.0)).collect::<Result<Vec<_>>>()?);
    let mut runs = vec![];
    for (spp, seed) in [(n0, 11), (4 * n0, 12)] {
        let (t, out) = reference(spp, seed, &format!("{spp}spp"))?;
        let img = read(&zonal_image::files::frame_path(&out, FRAME0, 0, "exr"))?;
        let se = read(&zonal_image::files::frame_path(&out, FRAME0, 0, "stderr.exr"))?;
        same_layout(&img, &truth, "reference frame 0 vs the converged reference")?;
        same_layout(&se, &truth, "reference standard errors vs the converged reference")?;
        // The prediction depends on the run's own image and standard errors only; the measured
        // error against the converged reference (with its noise in it) is a check.
        let c = compare(&truth, &img, Some(&se), BLOCK);
        let predicted = c.noise.as_ref().map_or(f64::NAN, |n| n.block_rel_mae);
        let measured = compare(&img, &truth, None, BLOCK).block_rel_mae;
        runs.push((spp, t, predicted, measured));
    }
    let (_, t_n0, e0, e0_measured) = runs[0];
    let (_, t_4n0, e4, e4_measured) = runs[1];
    // Seconds per spp for this one frame, its start-up taken out.
    let per_spp = (t_n0 - startup_2spp) / (n0 - 2) as f64;
    let per_spp_4n0 = (t_4n0 - startup_2spp) / (4 * n0 - 2) as f64;
    let startup = startup_2spp - 2.0 * per_spp;
    // Equal error on the same yardstick: both images judged against the converged reference,
    // whose own noise f adds in quadrature to a run's (independent Gaussian block means: checked
    // by `quadrature_check_*`), so the reference's run shows eps_z against it at
    // e(n) = sqrt(eps_z^2 - f^2). `n_star_vs_truth` instead asks the reference's error against
    // the truth to reach our error against the noisy reference: conservative (our error keeps the
    // floor f, the reference's does not).
    let n_star_vs_truth = n0 as f64 * (e0 / eps_z).powi(2);
    let e_same = (eps_z * eps_z - truth_noise * truth_noise).max(0.0).sqrt();
    let n_star = if e_same > 0.0 { n0 as f64 * (e0 / e_same).powi(2) } else { f64::INFINITY };
    let quad = |e: f64| (e * e + truth_noise * truth_noise).sqrt();
    line("reference", &scene_name, json!({"frame": 0, "n0": n0, "runs": runs.iter().map(|&(spp, t, pr, me)| json!({"spp": spp, "seconds": r4(t),
            "predicted_block_rel_mae": r4(pr), "measured_block_rel_mae_vs_converged": r4(me)})).collect::<Vec<_>>(),
        "startup_2spp_s_median": r4(startup_2spp), "startup_runs": STARTUP_RUNS, "startup_s": r4(startup),
        "e0": r4(e0), "e0_measured_vs_converged": r4(e0_measured), "measured_over_predicted_n0": r4(e0_measured / e0),
        "prediction_ratio_n0_over_4n0": r4(e0 / e4), "measured_ratio_n0_over_4n0": r4(e0_measured / e4_measured),
        "s_per_spp_per_frame": r4(per_spp), "s_per_spp_per_frame_from_4n0": r4(per_spp_4n0),
        "quadrature_check_n0": r4(e0_measured / quad(e0)), "quadrature_check_4n0": r4(e4_measured / quad(e4)),
        "n_star": r4(n_star), "n_star_vs_truth": r4(n_star_vs_truth)}));

    // 4. Equal error, the whole path and per frame.
    let ref_frame = per_spp * n_star;
    let ref_total = ref_frame * n_frames as f64 + startup;
    let ref_total_vs_truth = per_spp * n_star_vs_truth * n_frames as f64 + startup;
    let our_frame = t_render / n_frames as f64;
    // Frames at which both cost the same (ours has the larger one-time cost): null if the
    // reference's frame is not dearer than ours.
    let break_even_frames = if ref_frame > our_frame { (setup - startup) / (ref_frame - our_frame) } else { f64::NAN };
    // The block error at which the reference's whole path costs our total.
    let break_even_error = if total > startup { e0 * (per_spp * n0 as f64 * n_frames as f64 / (total - startup)).sqrt() } else { f64::NAN };
    line("equal_error", &scene_name, json!({"eps_z": r4(eps_z), "n_star": r4(n_star), "frames": n_frames,
        "reference_time_s": r4(ref_total), "our_total_s": r4(total), "ratio": r4(ref_total / total),
        "n_star_vs_truth": r4(n_star_vs_truth), "ratio_vs_truth": r4(ref_total_vs_truth / total),
        "reference_s_per_frame": r4(ref_frame), "render_s_per_frame": r4(our_frame), "ratio_per_frame": r4(ref_frame / our_frame),
        "our_setup_s": r4(setup), "reference_startup_s": r4(startup),
        "break_even_frames": r4(break_even_frames), "break_even_block_rel_mae": r4(break_even_error),
        "bench_wall_s": r4(t_bench.elapsed().as_secs_f64())}));
    Ok(())
}
