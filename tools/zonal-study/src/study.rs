//! The study: modified scene copies, the real tools (found beside this executable), timings,
//! errors against a converged reference, CSV, JSON and plot.

use crate::metrics::{break_even, element_errors, element_rel_rms_corrected, k_views, rel_mae, rel_rmse_corrected, rmse, time_at_error, Point};
use crate::plot::{Labels, Series};
use anyhow::{bail, Context};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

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
    /// `discretisation.formfactors.method`: `"rays"` or `"hemicube"`.
    pub estimator: &'static str,
    /// `discretisation.formfactors.hemicube_resolution` (`hemicube`).
    pub resolution: u32,
}

impl Level {
    /// The rung's settings in a few words (plot labels, table).
    pub fn label(&self) -> String {
        match self.estimator {
            "hemicube" => format!("{} m, {}^2 cells", self.patch_size, self.resolution),
            _ => format!("{} m, {} rays", self.patch_size, self.rays),
        }
    }
}

/// The zonal ladders, each coarse to fine: the rays estimator (patch and zone size with rays
/// per element), then the hemicube (patch and zone size with face resolution).
pub fn ladder(quick: bool) -> Vec<Level> {
    let l = |p, z, r| Level { patch_size: p, zone_size: z, rays: r, estimator: "rays", resolution: 0 };
    let h = |p, z, res| Level { patch_size: p, zone_size: z, rays: 0, estimator: "hemicube", resolution: res };
    if quick {
        vec![l(0.25, 0.25, 256), l(0.2, 0.2, 512), l(0.125, 0.125, 1024), h(0.25, 0.25, 16), h(0.2, 0.2, 24), h(0.125, 0.125, 32)]
    } else {
        vec![
            l(0.25, 0.25, 512),
            l(0.2, 0.2, 1024),
            l(0.125, 0.125, 2048),
            l(0.1, 0.1, 4096),
            l(0.0625, 0.0625, 8192),
            h(0.25, 0.25, 32),
            h(0.2, 0.2, 48),
            h(0.125, 0.125, 64),
            h(0.1, 0.1, 96),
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

/// A copy of `scene` (parsed JSON of the file at `dir`) with `level`'s settings, file paths made
/// absolute, camera paths dropped, and (quick) images at most `max_px` on a side.
pub fn scene_copy(scene: &Value, dir: &Path, level: Level, max_px: Option<u32>) -> anyhow::Result<Value> {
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
    d["formfactors"]["method"] = json!(level.estimator);
    if level.estimator == "hemicube" {
        d["formfactors"]["hemicube_resolution"] = json!(level.resolution);
    } else {
        d["formfactors"]["rays_per_element"] = json!(level.rays);
    }
    Ok(s)
}

struct Tools {
    dir: PathBuf,
    quiet: bool,
}

impl Tools {
    /// Runs tool `name` with `args`, returning its wall-clock seconds.
    fn run(&self, name: &str, args: &[&str]) -> anyhow::Result<f64> {
        let exe = self.dir.join(name);
        if !exe.exists() {
            bail!("{} is not built: run `cargo build --release --workspace --bins` (zonal-study runs the tools beside it)", exe.display());
        }
        let mut all: Vec<&str> = args.to_vec();
        if self.quiet {
            all.push("--quiet");
        }
        let t0 = Instant::now();
        let o = Command::new(&exe).args(&all).output().with_context(|| format!("cannot start {}", exe.display()))?;
        let secs = t0.elapsed().as_secs_f64();
        if !o.status.success() {
            bail!("{name} {} failed ({}):\n{}", all.join(" "), o.status, String::from_utf8_lossy(&o.stderr).trim_end());
        }
        Ok(secs)
    }
}

fn p(x: &Path) -> &str {
    x.to_str().unwrap_or_default()
}

/// The band planes of an EXR, band-fastest, in `bands` order.
fn read_image(path: &Path, bands: &[String]) -> anyhow::Result<Vec<f32>> {
    let (w, h, ch) = zonal_renderer::image::read_exr(path)?;
    let n = (w * h) as usize;
    let mut out = vec![0f32; n * bands.len()];
    for (b, name) in bands.iter().enumerate() {
        let (_, v) = ch.iter().find(|(c, _)| c == name).with_context(|| format!("{}: no channel {name}", path.display()))?;
        for (i, x) in v.iter().enumerate() {
            out[i * bands.len() + b] = *x;
        }
    }
    Ok(out)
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
    // The zonal ladder.
    let mut zonal = vec![];
    for (i, lv) in levels.iter().enumerate() {
        let d = a.out.join(format!("zonal-{i}-{}", lv.estimator));
        std::fs::create_dir_all(&d)?;
        let sc = d.join("scene.json");
        std::fs::write(&sc, serde_json::to_string_pretty(&scene_copy(&scene, &scene_dir, *lv, max_px)?)?)?;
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
        zonal.push((d, sc, el, [t_vox, t_ff, t_solve, t_render]));
    }
    // The converged reference on the finest elements (a homogeneous or grid medium is the same
    // scene at every zone size only when the grid is exact; the finest is the closest).
    let size = |l: &Level| l.patch_size.min(l.zone_size);
    let finest = (0..levels.len()).min_by(|&x, &y| size(&levels[x]).total_cmp(&size(&levels[y]))).context("empty ladder")?;
    let (_, fine_scene, fine_el, _) = zonal[finest].clone();
    let ref_spp = a.reference_spp.unwrap_or(if a.quick { REFERENCE_SPP_QUICK } else { REFERENCE_SPP });
    let conv = a.out.join("reference-converged");
    let t_conv = tools.run("zonal-reference", &["--scene", p(&fine_scene), "--elements", p(&fine_el), "--images", p(&conv), "--spp", &ref_spp.to_string(), "--seed", "1"])?;
    let ref_img = read_image(&zonal_renderer::stage::frame_path(&conv, &view, 0, "exr"), &bands)?;
    let ref_se = read_image(&zonal_renderer::stage::frame_path(&conv, &view, 0, "stderr.exr"), &bands)?;
    // The reference ladder, with other seeds than the converged one.
    let mut ref_curve = vec![];
    for (k, spp) in spp_ladder(a.quick).into_iter().enumerate() {
        let d = a.out.join(format!("reference-{spp}"));
        let secs = tools.run("zonal-reference", &["--scene", p(&fine_scene), "--elements", p(&fine_el), "--images", p(&d), "--spp", &spp.to_string(), "--seed", &(100 + k).to_string()])?;
        let img = read_image(&zonal_renderer::stage::frame_path(&d, &view, 0, "exr"), &bands)?;
        let (e_rmse, e_rel) = (rmse(&img, &ref_img), rel_mae(&img, &ref_img));
        let (e_rrms, e_rrms_raw) = rel_rmse_corrected(&img, &ref_img, &ref_se);
        ref_curve.push((Point { seconds: secs, error: e_rel }, format!("{spp} spp")));
        rows.push(json!({"method": "reference", "spp": spp, "seconds_total": secs, "image_rmse": e_rmse, "image_rel_mae": e_rel,
            "image_rel_rmse": e_rrms, "image_rel_rmse_raw": e_rrms_raw}));
    }
    // Zonal errors: images against the converged reference, radiosities against reference
    // estimates for the same elements.
    let rad_samples = if a.quick { 128 } else { 1024 };
    let ref_points: Vec<Point> = ref_curve.iter().map(|p| p.0).collect();
    let (mut rays_curve, mut cube_curve) = (vec![], vec![]);
    let mut kv = vec![];
    // Reference radiosities per element set (rungs of the two estimators share elements).
    let mut rad_cache: Vec<((u64, u64), PathBuf)> = vec![];
    for (i, (d, sc, el, t)) in zonal.iter().enumerate() {
        let img = read_image(&zonal_renderer::stage::frame_path(&d.join("images"), &view, 0, "exr"), &bands)?;
        let (e_rmse, e_rel) = (rmse(&img, &ref_img), rel_mae(&img, &ref_img));
        let (e_rrms, e_rrms_raw) = rel_rmse_corrected(&img, &ref_img, &ref_se);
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
        let total: f64 = t.iter().sum();
        let curve = if lv.estimator == "hemicube" { &mut cube_curve } else { &mut rays_curve };
        curve.push((Point { seconds: total, error: e_rel }, lv.label()));
        let (rays, res) = if lv.estimator == "hemicube" { (Value::Null, json!(lv.resolution)) } else { (json!(lv.rays), Value::Null) };
        rows.push(json!({"method": "zonal", "estimator": lv.estimator, "level": i, "patch_size": lv.patch_size, "zone_size": lv.zone_size, "rays_per_element": rays, "hemicube_resolution": res,
            "elements": b.len() / bands.len().max(1), "seconds_voxelize": t[0], "seconds_formfactors": t[1], "seconds_solve": t[2], "seconds_render": t[3],
            "seconds_total": total, "image_rmse": e_rmse, "image_rel_mae": e_rel,
            "image_rel_rmse": e_rrms, "image_rel_rmse_raw": e_rrms_raw, "element_rel_rms": e_rms, "element_max_rel": mx, "element_mean_rel": mean, "elements_counted": counted,
            "reference_radiosity_rel_stderr": ref_noise}));
        let setup = t[0] + t[1] + t[2];
        let ref_t = time_at_error(&ref_points, e_rel);
        let ks = [1u32, 2, 5, 10, 20, 60, 100, 1000];
        kv.push(json!({"level": i, "estimator": lv.estimator, "image_rel_mae": e_rel, "setup_seconds": setup, "render_seconds": t[3], "reference_seconds_per_view": ref_t,
            "break_even_views": ref_t.and_then(|r| break_even(setup, t[3], r)),
            "table": ref_t.map(|r| k_views(setup, t[3], r, &ks).into_iter().map(|(k, z, r)| json!({"views": k, "zonal_seconds": z, "reference_seconds": r})).collect::<Vec<_>>())}));
    }
    // Outputs.
    let cols = ["method", "estimator", "level", "patch_size", "zone_size", "rays_per_element", "hemicube_resolution", "spp", "elements", "seconds_voxelize", "seconds_formfactors", "seconds_solve", "seconds_render", "seconds_total", "image_rmse", "image_rel_mae", "image_rel_rmse", "image_rel_rmse_raw", "element_rel_rms", "element_max_rel", "element_mean_rel", "elements_counted", "reference_radiosity_rel_stderr"];
    let mut csv = cols.join(",") + "\n";
    for r in &rows {
        let cells: Vec<String> = cols.iter().map(|c| match &r[*c] { Value::Null => String::new(), Value::String(s) => s.clone(), v => v.to_string() }).collect();
        csv += &(cells.join(",") + "\n");
    }
    zonal_format::atomic::write_bytes_atomic(&a.out.join("study.csv"), csv.as_bytes())?;
    let mut kcsv = String::from("level,estimator,views,zonal_seconds,reference_seconds\n");
    for k in &kv {
        if let Some(t) = k["table"].as_array() {
            for r in t {
                kcsv += &format!("{},{},{},{},{}\n", k["level"], k["estimator"].as_str().unwrap_or(""), r["views"], r["zonal_seconds"], r["reference_seconds"]);
            }
        }
    }
    zonal_format::atomic::write_bytes_atomic(&a.out.join("study-kviews.csv"), kcsv.as_bytes())?;
    let name = a.scene.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let (w, h) = fine_cam_size(&fine_scene)?;
    let title = format!("{name}: error against run time ({w} x {h} px, view {view})");
    let series = [
        Series { name: "zonal, rays factors (voxelize + factors + solve + render)".into(), colour: plotters::style::RGBColor(20, 80, 200), points: rays_curve },
        Series { name: "zonal, hemicube factors".into(), colour: plotters::style::RGBColor(230, 130, 0), points: cube_curve },
        Series { name: "Monte Carlo reference".into(), colour: plotters::style::RGBColor(210, 30, 30), points: ref_curve },
    ];
    // The converged reference's own expected relative MAE against the truth (Gaussian noise of
    // standard error se has E|n| = sqrt(2/pi) se): measured errors near it are not resolved.
    let floor = (2.0 / std::f64::consts::PI).sqrt() * ref_se.iter().map(|&x| x as f64).sum::<f64>() / ref_img.iter().map(|&x| (x as f64).abs()).sum::<f64>();
    let labels = Labels { title: &title, x: "wall-clock seconds for one view", y: "image relative mean absolute error", floor: Some((floor, format!("noise of the converged reference ({ref_spp} spp)"))) };
    let (xr, yr) = crate::plot::plot(&a.out.join("study.png"), &labels, &series)?;
    let doc = json!({"scene": a.scene, "quick": a.quick, "view": view, "bands": bands, "reference_spp": ref_spp, "reference_seconds": t_conv,
        "rows": rows, "k_views": kv, "reference_noise_rel_mae": floor,
        "plot": {"file": "study.png", "x": "seconds (log)", "y": "image_rel_mae (log)", "x_range": xr, "y_range": yr, "zonal_rays": "blue", "zonal_hemicube": "orange", "reference": "red"}});
    zonal_format::atomic::write_bytes_atomic(&a.out.join("study.json"), (serde_json::to_string_pretty(&doc)? + "\n").as_bytes())?;
    print_table(&rows);
    eprintln!("zonal-study: wrote {}/study.csv, study-kviews.csv, study.json, study.png", a.out.display());
    Ok(())
}

/// Width and height of the first camera of the scene copy at `path`.
fn fine_cam_size(path: &Path) -> anyhow::Result<(u64, u64)> {
    let v: Value = serde_json::from_str(&std::fs::read_to_string(path)?)?;
    Ok((v["cameras"][0]["width"].as_u64().unwrap_or(0), v["cameras"][0]["height"].as_u64().unwrap_or(0)))
}

/// The rows as an aligned table on stdout (the data; logs go to stderr).
fn print_table(rows: &[Value]) {
    println!("{:<10} {:>32} {:>10} {:>15} {:>15} {:>13}", "method", "setting", "seconds", "image_rel_rmse", "image_rel_mae", "element_rms");
    for r in rows {
        let setting = if r["estimator"] == "hemicube" {
            format!("{} m / {} m / hemicube {}", r["patch_size"], r["zone_size"], r["hemicube_resolution"])
        } else if r["method"] == "zonal" {
            format!("{} m / {} m / {} rays", r["patch_size"], r["zone_size"], r["rays_per_element"])
        } else {
            format!("{} spp", r["spp"])
        };
        let f = |k: &str| r[k].as_f64().map(|x| format!("{x:.4}")).unwrap_or_default();
        println!("{:<10} {:>32} {:>10} {:>15} {:>15} {:>13}", r["method"].as_str().unwrap_or(""), setting, f("seconds_total"), f("image_rel_rmse"), f("image_rel_mae"), f("element_rel_rms"));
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
        let c = scene_copy(&s, Path::new("/scenes"), Level { patch_size: 0.5, zone_size: 0.25, rays: 64, estimator: "rays", resolution: 0 }, Some(64)).unwrap();
        assert_eq!(c["discretisation"]["patch_size"], json!(0.5));
        assert_eq!(c["discretisation"]["zone_size"], json!(0.25));
        assert_eq!(c["discretisation"]["formfactors"]["rays_per_element"], json!(64));
        assert_eq!(c["surfaces"][0]["file"], json!("/scenes/m.obj"));
        assert!(c.get("camera_paths").is_none());
        assert_eq!((c["cameras"][0]["width"].clone(), c["cameras"][0]["height"].clone()), (json!(64), json!(48)));
    }

    #[test]
    fn ladders_go_coarse_to_fine() {
        for q in [true, false] {
            for est in ["rays", "hemicube"] {
                let l: Vec<Level> = ladder(q).into_iter().filter(|l| l.estimator == est).collect();
                assert!(l.len() >= 3);
                assert!(l.windows(2).all(|w| w[1].patch_size < w[0].patch_size && (w[1].rays > w[0].rays || w[1].resolution > w[0].resolution)));
            }
            assert!(spp_ladder(q).windows(2).all(|w| w[1] > w[0]));
        }
    }
}
