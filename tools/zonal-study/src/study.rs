//! The study: modified scene copies, the real tools (found beside this executable), timings,
//! errors against a converged reference, CSV, JSON and plot.

use crate::metrics::{break_even, element_errors, element_rel_rms_corrected, k_views, rel_mae, rel_rmse_corrected, rmse, time_at_error, Point};
use crate::plot::{Labels, Series};
use zonal_image::metrics::{compare, Image};
use anyhow::{bail, Context};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Block size (pixels) of the block relMAE, as zonal-compare's default.
pub const BLOCK: usize = 8;

/// Samples per pixel of the converged reference without `--reference-spp`.
pub const REFERENCE_SPP: u32 = 4096;
/// [`REFERENCE_SPP`] with `--quick`.
pub const REFERENCE_SPP_QUICK: u32 = 256;

/// The study's settings (the command line).
pub struct StudyArgs {
    /// Scene file.
    pub scene: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// Short ladder, small images.
    pub quick: bool,
    /// Converged reference samples per pixel.
    pub reference_spp: Option<u32>,
    /// Pass `--quiet` to the tools.
    pub quiet: bool,
}

/// One rung of the zonal ladder.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Level {
    /// `discretisation.patch_size` (m).
    pub patch_size: f64,
    /// `discretisation.zone_size` (m).
    pub zone_size: f64,
    /// `discretisation.formfactors.rays_per_element` (`rays`).
    pub rays: u32,
    /// `"rays"` or `"hemicube"` (`discretisation.formfactors.method`, dense factors), or
    /// `"hierarchical"` (the rays estimator, `exchange` `hierarchical`).
    pub estimator: &'static str,
    /// `discretisation.formfactors.hemicube_resolution` (`hemicube`).
    pub resolution: u32,
}

/// The zonal ladders, each coarse to fine: the rays estimator (patch and zone size with rays
/// per element), then the hemicube (patch and zone size with face resolution). The hybrid render
/// computes direct light per pixel and takes only the smooth remainder (light that reflected or
/// scattered at least once) from the factors, so a few hundred rays per element suffice: the rays
/// ladder refines the elements far more than the rays.
pub fn ladder(quick: bool) -> Vec<Level> {
    let l = |p, z, r| Level { patch_size: p, zone_size: z, rays: r, estimator: "rays", resolution: 0 };
    let h = |p, z, res| Level { patch_size: p, zone_size: z, rays: 0, estimator: "hemicube", resolution: res };
    let t = |p, z, r| Level { patch_size: p, zone_size: z, rays: r, estimator: "hierarchical", resolution: 0 };
    if quick {
        vec![l(0.25, 0.25, 128), l(0.2, 0.2, 256), l(0.125, 0.125, 256), h(0.25, 0.25, 16), h(0.2, 0.2, 24), h(0.125, 0.125, 32), t(0.25, 0.25, 128), t(0.2, 0.2, 256), t(0.125, 0.125, 256)]
    } else {
        vec![
            l(0.25, 0.25, 128),
            l(0.2, 0.2, 256),
            l(0.125, 0.125, 256),
            l(0.1, 0.1, 512),
            l(0.0625, 0.0625, 512),
            l(0.05, 0.05, 512),
            h(0.25, 0.25, 32),
            h(0.2, 0.2, 48),
            h(0.125, 0.125, 64),
            h(0.1, 0.1, 96),
            // The hierarchy goes on where dense rows stop fitting (0.035 m: 27,000 elements).
            t(0.1, 0.1, 512),
            t(0.0625, 0.0625, 512),
            t(0.05, 0.05, 512),
            t(0.035, 0.035, 512),
        ]
    }
}

/// The reference ladder (samples per pixel).
pub fn spp_ladder(quick: bool) -> Vec<u32> {
    if quick {
        vec![2, 8, 32]
    } else {
        vec![4, 16, 64, 256, 1024]
    }
}

/// A copy of `scene` (parsed JSON of the file at `dir`) with `level`'s settings, render mode
/// `mode` (`discretisation.render.mode`: "hybrid", "smooth" or "flat"), file paths made absolute,
/// camera paths dropped, and images at most `max_px` on a side.
pub fn scene_copy(scene: &Value, dir: &Path, level: Level, mode: &str, max_px: Option<u32>) -> anyhow::Result<Value> {
    let mut s = scene.clone();
    let obj = s.as_object_mut().context("the scene is not a JSON object")?;
    for key in ["surfaces", "media"] {
        if let Some(Value::Array(items)) = obj.get_mut(key) {
            for it in items {
                if let Some(Value::String(f)) = it.get_mut("file") {
                    if Path::new(f.as_str()).is_relative() {
                        *f = dir.join(f.as_str()).to_string_lossy().into_owned();
                    }
                }
            }
        }
    }
    obj.remove("camera_paths");
    if let (Some(m), Some(Value::Array(cams))) = (max_px, obj.get_mut("cameras")) {
        for c in cams {
            let (w, h) = (c["width"].as_u64().unwrap_or(1) as f64, c["height"].as_u64().unwrap_or(1) as f64);
            let f = (m as f64 / w.max(h)).min(1.0);
            c["width"] = json!(((w * f).round() as u64).max(1));
            c["height"] = json!(((h * f).round() as u64).max(1));
        }
    }
    let d = obj.entry("discretisation").or_insert_with(|| json!({}));
    d["patch_size"] = json!(level.patch_size);
    d["zone_size"] = json!(level.zone_size);
    if d.get("formfactors").is_none() {
        d["formfactors"] = json!({});
    }
    d["formfactors"]["method"] = json!(if level.estimator == "hierarchical" { "rays" } else { level.estimator });
    d["formfactors"]["exchange"] = json!(if level.estimator == "hierarchical" { "hierarchical" } else { "dense" });
    if level.estimator == "hemicube" {
        d["formfactors"]["hemicube_resolution"] = json!(level.resolution);
    } else {
        d["formfactors"]["rays_per_element"] = json!(level.rays);
    }
    if d.get("render").is_none() {
        d["render"] = json!({});
    }
    d["render"]["mode"] = json!(mode);
    Ok(s)
}

use zonal_cli::Tools;

fn p(x: &Path) -> &str {
    x.to_str().unwrap_or_default()
}

/// An EXR as zonal-compare's image: one plane per band, in `bands` order.
fn read_image(path: &Path, bands: &[String]) -> anyhow::Result<Image> {
    let (w, h, ch) = zonal_image::files::read_exr(path)?;
    let mut img = Image { width: w as usize, height: h as usize, bands: bands.to_vec(), planes: vec![] };
    for name in bands {
        let (_, v) = ch.iter().find(|(c, _)| c == name).with_context(|| format!("{}: no channel {name}", path.display()))?;
        img.planes.push(v.clone());
    }
    Ok(img)
}

/// The image's values, band after band (the pixel measures are sums over all values).
fn flat(img: &Image) -> Vec<f32> {
    img.planes.concat()
}

/// An image's errors against the converged reference `r` (with its standard errors `se`).
struct ImageErrors {
    rmse: f64,
    rel_mae: f64,
    block_rel_mae: f64,
    rel_rmse: f64,
    rel_rmse_raw: f64,
}

fn image_errors(img: &Image, r: &Image, se: &Image) -> anyhow::Result<ImageErrors> {
    if (img.width, img.height, img.planes.len()) != (r.width, r.height, r.planes.len()) {
        bail!("an image is {}x{} with {} bands but the converged reference is {}x{} with {}", img.width, img.height, img.planes.len(), r.width, r.height, r.planes.len());
    }
    let (a, b, s) = (flat(img), flat(r), flat(se));
    let (rel_rmse, rel_rmse_raw) = rel_rmse_corrected(&a, &b, &s);
    Ok(ImageErrors { rmse: rmse(&a, &b), rel_mae: rel_mae(&a, &b), block_rel_mae: compare(img, r, None, BLOCK).block_rel_mae, rel_rmse, rel_rmse_raw })
}

/// Reference radiosities per element, band-fastest, their standard errors, and their mean
/// relative standard error.
fn read_radiosity(path: &Path) -> anyhow::Result<(Vec<f64>, Vec<f64>, f64)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let v: Value = serde_json::from_str(&text).with_context(|| format!("{}", path.display()))?;
    let (mut out, mut ses) = (vec![], vec![]);
    let (mut rel, mut n) = (0.0, 0);
    for e in v["elements"].as_array().context("no elements")? {
        for (b, s) in e["radiosity"].as_array().context("no radiosity")?.iter().zip(e["stderr"].as_array().context("no stderr")?) {
            let (b, s) = (b.as_f64().unwrap_or(f64::NAN), s.as_f64().unwrap_or(f64::NAN));
            out.push(b);
            ses.push(s);
            if b > 0.0 {
                rel += s / b;
                n += 1;
            }
        }
    }
    Ok((out, ses, rel / n.max(1) as f64))
}

/// Runs the study.
pub fn run(a: &StudyArgs) -> anyhow::Result<()> {
    let exe = std::env::current_exe().context("cannot find this executable's folder")?;
    let tools = Tools { dir: exe.parent().map(Path::to_path_buf).unwrap_or_default(), quiet: a.quiet };
    let text = std::fs::read_to_string(&a.scene).with_context(|| format!("{}: cannot read the scene", a.scene.display()))?;
    let scene: Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", a.scene.display()))?;
    let scene_dir = a.scene.parent().map(Path::to_path_buf).unwrap_or_default();
    let scene_dir = std::fs::canonicalize(if scene_dir.as_os_str().is_empty() { Path::new(".") } else { &scene_dir })?;
    let bands: Vec<String> = scene["bands"].as_array().context("scene has no bands")?.iter().filter_map(|b| b["name"].as_str().map(String::from)).collect();
    let view = scene["cameras"][0]["name"].as_str().context("the study needs a camera in `cameras` (the first one is measured)")?.to_string();
    // Images at most 64 (quick) or 96 pixels on a side: the reference's cost is per pixel and the
    // error measures are means over pixels, so a smaller image measures the same thing with a
    // lower noise floor of the converged reference for the same time.
    let max_px = Some(if a.quick { 64 } else { 96 });
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}", a.out.display()))?;
    let levels = ladder(a.quick);
    let mut rows: Vec<Value> = vec![];
    // The zonal ladder, rendered in the hybrid mode; each rays rung's solutions are rendered
    // again in the smooth mode (the seed's rendering) from a scene copy that differs in
    // `discretisation.render.mode` alone.
    let mut zonal = vec![];
    for (i, lv) in levels.iter().enumerate() {
        let d = a.out.join(format!("zonal-{i}-{}", lv.estimator));
        std::fs::create_dir_all(&d)?;
        let sc = d.join("scene.json");
        std::fs::write(&sc, serde_json::to_string_pretty(&scene_copy(&scene, &scene_dir, *lv, "hybrid", max_px)?)?)?;
        let el = d.join("elements.zel");
        let ff = d.join("factors.zff");
        let t_vox = tools.run("zonal-voxelize", &["--scene", p(&sc), "-o", p(&el), "--force"])?;
        let t_ff = tools.run("zonal-formfactors", &["--scene", p(&sc), "--elements", p(&el), "-o", p(&ff), "--force"])?;
        let mut t_solve = 0.0;
        for b in &bands {
            let so = d.join(format!("solution-{b}.zsol"));
            t_solve += tools.run("zonal-solve", &["--scene", p(&sc), "--elements", p(&el), "--factors", p(&ff), "--band", b, "-o", p(&so), "--force"])?;
        }
        let images = d.join("images");
        let t_render = tools.run("zonal-render", &["--scene", p(&sc), "--elements", p(&el), "--solutions", p(&d), "--images", p(&images), "--report", p(&d.join("render.report.json")), "--force"])?;
        let t_smooth = if lv.estimator == "rays" {
            let sc_s = d.join("scene-smooth.json");
            std::fs::write(&sc_s, serde_json::to_string_pretty(&scene_copy(&scene, &scene_dir, *lv, "smooth", max_px)?)?)?;
            let images_s = d.join("images-smooth");
            Some(tools.run("zonal-render", &["--scene", p(&sc_s), "--elements", p(&el), "--solutions", p(&d), "--images", p(&images_s), "--report", p(&d.join("render-smooth.report.json")), "--force"])?)
        } else {
            None
        };
        zonal.push((d, sc, el, [t_vox, t_ff, t_solve, t_render], t_smooth));
    }
    // The converged reference on the finest elements (a homogeneous or grid medium is the same
    // scene at every zone size only when the grid is exact; the finest is the closest).
    let size = |l: &Level| l.patch_size.min(l.zone_size);
    let finest = (0..levels.len()).min_by(|&x, &y| size(&levels[x]).total_cmp(&size(&levels[y]))).context("empty ladder")?;
    let (_, fine_scene, fine_el, _, _) = zonal[finest].clone();
    let ref_spp = a.reference_spp.unwrap_or(if a.quick { REFERENCE_SPP_QUICK } else { REFERENCE_SPP });
    let conv = a.out.join("reference-converged");
    let t_conv = tools.run("zonal-reference", &["--scene", p(&fine_scene), "--elements", p(&fine_el), "--images", p(&conv), "--spp", &ref_spp.to_string(), "--seed", "1"])?;
    let ref_img = read_image(&zonal_image::files::frame_path(&conv, &view, 0, "exr"), &bands)?;
    let ref_se = read_image(&zonal_image::files::frame_path(&conv, &view, 0, "stderr.exr"), &bands)?;
    // The converged reference's own noise (zonal-compare's prediction from its standard errors):
    // the block and pixel relMAE an exact image would show against it. Errors near it are not
    // resolved.
    let noise = compare(&ref_img, &ref_img, Some(&ref_se), BLOCK).noise.context("no noise estimate")?;
    // The reference ladder, with other seeds than the converged one.
    let mut ref_points = vec![];
    for (k, spp) in spp_ladder(a.quick).into_iter().enumerate() {
        let d = a.out.join(format!("reference-{spp}"));
        let secs = tools.run("zonal-reference", &["--scene", p(&fine_scene), "--elements", p(&fine_el), "--images", p(&d), "--spp", &spp.to_string(), "--seed", &(100 + k).to_string()])?;
        let img = read_image(&zonal_image::files::frame_path(&d, &view, 0, "exr"), &bands)?;
        let e = image_errors(&img, &ref_img, &ref_se)?;
        ref_points.push(Point { seconds: secs, error: e.block_rel_mae });
        rows.push(json!({"method": "reference", "spp": spp, "seconds_total": secs, "image_rmse": e.rmse, "image_rel_mae": e.rel_mae, "image_block_rel_mae": e.block_rel_mae,
            "image_rel_rmse": e.rel_rmse, "image_rel_rmse_raw": e.rel_rmse_raw}));
    }
    // Zonal errors: images against the converged reference, radiosities against reference
    // estimates for the same elements.
    let rad_samples = if a.quick { 128 } else { 1024 };
    let mut kv = vec![];
    let mut smooth_rows = vec![];
    // Reference radiosities per element set (rungs of the two estimators share elements).
    let mut rad_cache: Vec<((u64, u64), PathBuf)> = vec![];
    for (i, (d, sc, el, t, t_smooth)) in zonal.iter().enumerate() {
        let lv = levels[i];
        let key = (lv.patch_size.to_bits(), lv.zone_size.to_bits());
        let rad = match rad_cache.iter().find(|c| c.0 == key) {
            Some(c) => c.1.clone(),
            None => {
                let rad = d.join("reference-radiosity.json");
                tools.run("zonal-reference", &["--scene", p(sc), "--elements", p(el), "--images", p(&d.join("reference-radiosity")), "--no-images", "--radiosity", p(&rad), "--radiosity-samples", &rad_samples.to_string(), "--seed", "7"])?;
                rad_cache.push((key, rad.clone()));
                rad
            }
        };
        let (b_ref, b_se, ref_noise) = read_radiosity(&rad)?;
        let mut b = vec![0.0; b_ref.len()];
        for (bi, name) in bands.iter().enumerate() {
            let s = zonal_format::solution::read(&d.join(format!("solution-{name}.zsol")), None)?;
            for (e, v) in s.radiosity.iter().enumerate() {
                b[e * bands.len() + bi] = *v;
            }
        }
        let (mx, mean, counted) = element_errors(&b, &b_ref, 0.01);
        let e_rms = element_rel_rms_corrected(&b, &b_ref, &b_se);
        let setup = t[0] + t[1] + t[2];
        let (rays, res) = if lv.estimator == "hemicube" { (Value::Null, json!(lv.resolution)) } else { (json!(lv.rays), Value::Null) };
        // One row (and one K-views entry) per rendering of this rung's solutions.
        let mut renders = vec![("hybrid", d.join("images"), t[3])];
        if let Some(ts) = t_smooth {
            renders.push(("smooth", d.join("images-smooth"), *ts));
        }
        for (mode, images, t_render) in renders {
            let img = read_image(&zonal_image::files::frame_path(&images, &view, 0, "exr"), &bands)?;
            let e = image_errors(&img, &ref_img, &ref_se)?;
            let total = setup + t_render;
            let row = json!({"method": "zonal", "estimator": lv.estimator, "render_mode": mode, "level": i, "patch_size": lv.patch_size, "zone_size": lv.zone_size, "rays_per_element": rays, "hemicube_resolution": res,
                "elements": b.len() / bands.len().max(1), "seconds_voxelize": t[0], "seconds_formfactors": t[1], "seconds_solve": t[2], "seconds_render": t_render,
                "seconds_total": total, "image_rmse": e.rmse, "image_rel_mae": e.rel_mae, "image_block_rel_mae": e.block_rel_mae,
                "image_rel_rmse": e.rel_rmse, "image_rel_rmse_raw": e.rel_rmse_raw, "element_rel_rms": e_rms, "element_max_rel": mx, "element_mean_rel": mean, "elements_counted": counted,
                "reference_radiosity_rel_stderr": ref_noise});
            // The smooth rows follow all hybrid rows (the table reads series by series).
            if mode == "smooth" {
                smooth_rows.push(row);
            } else {
                rows.push(row);
            }
            let ref_t = time_at_error(&ref_points, e.block_rel_mae);
            let ks = [1u32, 2, 5, 10, 20, 60, 100, 1000];
            kv.push(json!({"level": i, "estimator": lv.estimator, "render_mode": mode, "image_block_rel_mae": e.block_rel_mae, "setup_seconds": setup, "render_seconds": t_render, "reference_seconds_per_view": ref_t,
                "break_even_views": ref_t.and_then(|r| break_even(setup, t_render, r)),
                "table": ref_t.map(|r| k_views(setup, t_render, r, &ks).into_iter().map(|(k, z, r)| json!({"views": k, "zonal_seconds": z, "reference_seconds": r})).collect::<Vec<_>>())}));
        }
    }
    rows.extend(smooth_rows);
    // Outputs.
    let cols = ["method", "estimator", "render_mode", "level", "patch_size", "zone_size", "rays_per_element", "hemicube_resolution", "spp", "elements", "seconds_voxelize", "seconds_formfactors", "seconds_solve", "seconds_render", "seconds_total", "image_rmse", "image_rel_mae", "image_block_rel_mae", "image_rel_rmse", "image_rel_rmse_raw", "element_rel_rms", "element_max_rel", "element_mean_rel", "elements_counted", "reference_radiosity_rel_stderr"];
    let mut csv = cols.join(",") + "\n";
    for r in &rows {
        let cells: Vec<String> = cols.iter().map(|c| match &r[*c] { Value::Null => String::new(), Value::String(s) => s.clone(), v => v.to_string() }).collect();
        csv += &(cells.join(",") + "\n");
    }
    zonal_format::atomic::write_bytes_atomic(&a.out.join("study.csv"), csv.as_bytes())?;
    let mut kcsv = String::from("level,estimator,render_mode,views,zonal_seconds,reference_seconds\n");
    for k in &kv {
        if let Some(t) = k["table"].as_array() {
            for r in t {
                kcsv += &format!("{},{},{},{},{},{}\n", k["level"], k["estimator"].as_str().unwrap_or(""), k["render_mode"].as_str().unwrap_or(""), r["views"], r["zonal_seconds"], r["reference_seconds"]);
            }
        }
    }
    zonal_format::atomic::write_bytes_atomic(&a.out.join("study-kviews.csv"), kcsv.as_bytes())?;
    let name = a.scene.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let (w, h) = fine_cam_size(&fine_scene)?;
    let mut doc = json!({"scene": a.scene, "scene_name": name, "quick": a.quick, "view": view, "image_size": [w, h], "bands": bands, "block_size": BLOCK, "reference_spp": ref_spp, "reference_seconds": t_conv,
        "rows": rows, "k_views": kv, "reference_noise_block_rel_mae": noise.block_rel_mae, "reference_noise_rel_mae": noise.pixel_rel_mae});
    let (xr, yr) = plot_doc(&doc, &a.out.join("study.png"))?;
    doc["plot"] = json!({"file": "study.png", "x": "seconds_total (log)", "y": "image_block_rel_mae (log)", "x_range": xr, "y_range": yr,
        "zonal_hybrid_rays": "blue", "zonal_smooth_rays": "purple", "zonal_hybrid_hemicube": "orange", "reference": "red", "reference_noise_block_rel_mae": "green"});
    zonal_format::atomic::write_bytes_atomic(&a.out.join("study.json"), (serde_json::to_string_pretty(&doc)? + "\n").as_bytes())?;
    print_table(&rows);
    eprintln!("zonal-study: wrote {}/study.csv, study-kviews.csv, study.json, study.png", a.out.display());
    Ok(())
}

/// The plot of a study document (`study.json`'s content): block relMAE against seconds per row,
/// one series per method, estimator and render mode, the reference's block noise as the floor.
pub fn plot_doc(doc: &Value, path: &Path) -> anyhow::Result<((f64, f64), (f64, f64))> {
    let rows = doc["rows"].as_array().context("the study has no rows")?;
    let pick = |method: &str, est: Option<&str>, mode: Option<&str>| -> Vec<(Point, String)> {
        rows.iter()
            .filter(|r| r["method"] == method && est.is_none_or(|e| r["estimator"] == e) && mode.is_none_or(|m| r["render_mode"] == m))
            .filter_map(|r| {
                let q = Point { seconds: r["seconds_total"].as_f64()?, error: r["image_block_rel_mae"].as_f64()? };
                let label = match r["estimator"].as_str() {
                    Some("hemicube") => format!("{} m, {}^2 cells", r["patch_size"], r["hemicube_resolution"]),
                    Some(_) => format!("{} m, {} rays", r["patch_size"], r["rays_per_element"]),
                    None => format!("{} spp", r["spp"]),
                };
                Some((q, label))
            })
            .collect()
    };
    let rgb = plotters::style::RGBColor;
    let series = [
        Series { name: "zonal hybrid, rays factors (voxelize + factors + solve + render)".into(), colour: rgb(20, 80, 200), points: pick("zonal", Some("rays"), Some("hybrid")), labelled: true },
        // The same solutions as the blue points (their labels would repeat the blue ones).
        Series { name: "zonal smooth (seed's rendering), rays factors".into(), colour: rgb(140, 60, 170), points: pick("zonal", Some("rays"), Some("smooth")), labelled: false },
        Series { name: "zonal hybrid, hemicube factors".into(), colour: rgb(230, 130, 0), points: pick("zonal", Some("hemicube"), Some("hybrid")), labelled: true },
        Series { name: "zonal hybrid, hierarchical rays factors".into(), colour: rgb(20, 150, 60), points: pick("zonal", Some("hierarchical"), Some("hybrid")), labelled: true },
        Series { name: "Monte Carlo reference".into(), colour: rgb(210, 30, 30), points: pick("reference", None, None), labelled: true },
    ];
    let title = format!(
        "{}: error against run time ({} x {} px, view {})",
        doc["scene_name"].as_str().unwrap_or(""),
        doc["image_size"][0],
        doc["image_size"][1],
        doc["view"].as_str().unwrap_or("")
    );
    let block = doc["block_size"].as_u64().unwrap_or(BLOCK as u64);
    let y = format!("image block relative MAE ({block} x {block} px blocks)");
    let floor = doc["reference_noise_block_rel_mae"].as_f64().map(|f| (f, format!("block noise of the converged reference ({} spp)", doc["reference_spp"])));
    let labels = Labels { title: &title, x: "wall-clock seconds for one view", y: &y, floor };
    crate::plot::plot(path, &labels, &series)
}

/// Redraws `DIR/study.png` from `DIR/study.json` (no tool runs).
pub fn replot(dir: &Path) -> anyhow::Result<()> {
    let f = dir.join("study.json");
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(&f).with_context(|| format!("{}", f.display()))?).with_context(|| format!("{}", f.display()))?;
    plot_doc(&doc, &dir.join("study.png"))?;
    eprintln!("zonal-study: redrew {}/study.png", dir.display());
    Ok(())
}

/// Width and height of the first camera of the scene copy at `path`.
fn fine_cam_size(path: &Path) -> anyhow::Result<(u64, u64)> {
    let v: Value = serde_json::from_str(&std::fs::read_to_string(path)?)?;
    Ok((v["cameras"][0]["width"].as_u64().unwrap_or(0), v["cameras"][0]["height"].as_u64().unwrap_or(0)))
}

/// The rows as an aligned table on stdout (the data; logs go to stderr).
fn print_table(rows: &[Value]) {
    println!("{:<10} {:<7} {:>32} {:>10} {:>15} {:>15} {:>15} {:>13}", "method", "render", "setting", "seconds", "image_block_mae", "image_rel_mae", "image_rel_rmse", "element_rms");
    for r in rows {
        let setting = if r["estimator"] == "hemicube" {
            format!("{} m / {} m / hemicube {}", r["patch_size"], r["zone_size"], r["hemicube_resolution"])
        } else if r["method"] == "zonal" {
            format!("{} m / {} m / {} rays", r["patch_size"], r["zone_size"], r["rays_per_element"])
        } else {
            format!("{} spp", r["spp"])
        };
        let f = |k: &str| r[k].as_f64().map(|x| format!("{x:.4}")).unwrap_or_default();
        println!("{:<10} {:<7} {:>32} {:>10} {:>15} {:>15} {:>15} {:>13}", r["method"].as_str().unwrap_or(""), r["render_mode"].as_str().unwrap_or(""), setting, f("seconds_total"), f("image_block_rel_mae"), f("image_rel_mae"), f("image_rel_rmse"), f("element_rel_rms"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_copy_sets_the_ladder_and_absolutises_files() {
        let s = json!({"bands": [{"name": "R"}], "materials": {}, "surfaces": [{"type": "obj", "file": "m.obj", "material": "w"}],
            "media": [], "cameras": [{"name": "main", "eye": [0,0,1], "look_at": [0,0,0], "vfov_deg": 40, "width": 320, "height": 240}],
            "camera_paths": [{"name": "p", "file": "p.json"}], "discretisation": {"patch_size": 0.1}});
        let c = scene_copy(&s, Path::new("/scenes"), Level { patch_size: 0.5, zone_size: 0.25, rays: 64, estimator: "rays", resolution: 0 }, "smooth", Some(64)).unwrap();
        assert_eq!(c["discretisation"]["patch_size"], json!(0.5));
        assert_eq!(c["discretisation"]["zone_size"], json!(0.25));
        assert_eq!(c["discretisation"]["formfactors"]["rays_per_element"], json!(64));
        assert_eq!(c["discretisation"]["render"]["mode"], json!("smooth"));
        // A scene's own render settings are kept; only the mode is set.
        let mut s2 = s.clone();
        s2["discretisation"]["render"] = json!({"mode": "flat", "light_samples": 3});
        let c2 = scene_copy(&s2, Path::new("/scenes"), Level { patch_size: 0.5, zone_size: 0.25, rays: 64, estimator: "rays", resolution: 0 }, "hybrid", None).unwrap();
        assert_eq!(c2["discretisation"]["render"], json!({"mode": "hybrid", "light_samples": 3}));
        assert_eq!(c2["cameras"][0]["width"], json!(320));
        assert_eq!(c["surfaces"][0]["file"], json!("/scenes/m.obj"));
        assert!(c.get("camera_paths").is_none());
        assert_eq!((c["cameras"][0]["width"].clone(), c["cameras"][0]["height"].clone()), (json!(64), json!(48)));
    }

    #[test]
    fn ladders_go_coarse_to_fine() {
        for q in [true, false] {
            for est in ["rays", "hemicube", "hierarchical"] {
                let l: Vec<Level> = ladder(q).into_iter().filter(|l| l.estimator == est).collect();
                assert!(l.len() >= 3);
                // Finer elements at every rung, and never fewer rays or cells.
                assert!(l.windows(2).all(|w| w[1].patch_size < w[0].patch_size && w[1].rays >= w[0].rays && w[1].resolution >= w[0].resolution));
                assert!(l.iter().all(|x| x.patch_size == x.zone_size));
            }
            // The hybrid mode's rays ladder: few rays per element (128 to 512).
            assert!(ladder(q).iter().filter(|l| l.estimator != "hemicube").all(|l| (128..=512).contains(&l.rays)));
            assert!(spp_ladder(q).windows(2).all(|w| w[1] > w[0]));
        }
    }
}
