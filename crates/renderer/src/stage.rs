//! The `zonal-render` stage: scene, elements and per-band solutions in; one EXR and one PNG per
//! frame of every view out; the report last.
//!
//! Inputs are checked against each other before any work: the elements' bands must be the
//! scene's, and `solution-<BAND>.zsol` must exist for every band with that band's name and the
//! elements' patch and zone counts. A mismatch names the file and the stage to rerun.
//!
//! **Input hash.** The run hash covers the elements' and every solution's input hash (which
//! identify their contents), the band names and the render settings (mode, samples, exposure).
//! Each frame's hash adds the view name, the frame index and the camera; the report's
//! `input_hash` adds every view. With the same report `input_hash` and every image present, the
//! stage prints "up to date", touches the report and exits. Otherwise a frame whose hash is
//! recorded in the previous report's `frame_hashes` and whose EXR and PNG both exist is not
//! rendered again (so adding a camera path to a scene renders only the new path).

use zonal_image::files::{exr_bytes, frame_path, png_bytes, write_file, PngMapping};
use crate::{RenderError, Renderer};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use zonal_format::report::Report;
use zonal_format::reports::{FrameNoise, FrameStats, RenderReport, ViewReport};
use zonal_format::{Hasher, InputHash};
use crate::{Frame, Sampling};
use zonal_media::fine::FineMedium;
use zonal_scene::{Camera, LoadedScene, RenderMode};

/// The inputs of the stage: zonal-render's flags (`zonal-render --help`, parsed by the tool).
#[derive(Clone, Debug)]
pub struct RenderArgs {
    /// The scene file (cameras, camera paths and render settings).
    pub scene: PathBuf,
    /// The ELEMENTS artifact (zonal-voxelize).
    pub elements: PathBuf,
    /// The directory holding solution-<BAND>.zsol for every band (zonal-solve).
    pub solutions: PathBuf,
    /// Render only this camera path file (instead of the scene's cameras and camera paths).
    pub cameras: Option<PathBuf>,
    /// The BAKE artifact (zonal-bake) of the `baked` mode [default: SOLUTIONS/bake.zbk].
    pub bake: Option<PathBuf>,
    /// Root of the image folders: IMAGES/<view>/NNNN.exr and .png.
    pub images: PathBuf,
    /// The report file (written last). With --frames it is only read (for the frames it says
    /// are current); with --combine it is written from the parts.
    pub report: PathBuf,
    /// Render even when the images are current.
    pub force: bool,
    /// No progress bar.
    pub quiet: bool,
    /// Render only frames A..B of the run, numbered over all its views in order (a farm task);
    /// writes the part report --part instead of --report.
    pub frames: Option<std::ops::Range<usize>>,
    /// The part report of a --frames run.
    pub part: Option<PathBuf>,
    /// Join the part reports of --frames runs that together cover every frame into --report
    /// (renders nothing; refuses a missing, stale or overlapping part).
    pub combine: Vec<PathBuf>,
    /// Print {"up_to_date": BOOL, "frames": N} on stdout and render nothing (a current report is
    /// touched, as a run would).
    pub check: bool,
}

pub mod parts;

/// What a run did.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSummary {
    /// True when everything was current and nothing was rendered.
    pub up_to_date: bool,
    /// Frames in all views.
    pub frames: usize,
    /// Frames rendered in this run.
    pub frames_rendered: usize,
    /// Pixels rendered in this run.
    pub pixels: u64,
    /// Camera rays cast in this run.
    pub rays: u64,
}

/// One view to render: folder name and frames.
struct View {
    name: String,
    frames: Vec<Camera>,
}

fn check_view_name(name: &str, whence: &Path) -> Result<(), RenderError> {
    let bad = name.is_empty() || name == "." || name == ".." || name.contains(['/', '\\']) || name.chars().any(char::is_control);
    if bad {
        return Err(RenderError::Input(format!(
            "{}: view name {name:?} cannot be an image folder name: give the camera or camera path a plain non-empty name without slashes",
            whence.display()
        )));
    }
    Ok(())
}

/// The views of this run: the camera path file given with `--cameras`, else every camera and
/// camera path of the scene.
fn views(scene: &LoadedScene, cameras: Option<&Path>) -> Result<Vec<View>, RenderError> {
    let (list, whence) = match cameras {
        Some(p) => {
            let f = zonal_scene::load_camera_path(p)?;
            (vec![(f.name, f.frames)], p.to_path_buf())
        }
        None => (scene.views()?, scene.path.clone()),
    };
    let mut seen = std::collections::BTreeSet::new();
    let mut out = vec![];
    for (name, frames) in list {
        check_view_name(&name, &whence)?;
        if !seen.insert(name.clone()) {
            return Err(RenderError::Input(format!("{}: two views are named {name:?}: their images would overwrite each other; rename one", whence.display())));
        }
        out.push(View { name, frames });
    }
    Ok(out)
}

/// The solved inputs: elements, per-band radiosities and the run hash.
struct Inputs {
    elements: zonal_core::Elements,
    radiosity: Vec<Vec<f64>>,
    /// Per band: `H - H^(1)`, the incident light that did not come straight from an emitting patch.
    rest: Vec<Vec<f64>>,
    elements_hash: InputHash,
    solution_hashes: Vec<InputHash>,
    solution_files: Vec<PathBuf>,
    /// The `baked` mode's bake, checked against the elements and `discretisation.bake` (taken
    /// out for the renderer), and its input hash.
    bake: Option<crate::bake::Bake>,
    bake_hash: Option<InputHash>,
}

fn read_inputs(scene: &LoadedScene, args: &RenderArgs) -> Result<Inputs, RenderError> {
    let ef = zonal_format::elements::read(&args.elements, None)?;
    zonal_stage::inputs::check_elements(scene, &ef).map_err(|e| RenderError::Input(format!("{e:#}")))?;
    let bands = scene.band_names();
    if ef.elements.bands != bands {
        return Err(RenderError::Input(format!(
            "{}: the elements have bands {:?} but the scene {} has {:?}: rerun zonal-voxelize",
            args.elements.display(),
            ef.elements.bands,
            scene.path.display(),
            bands
        )));
    }
    let (np, nz) = (ef.elements.patch_count() as u64, ef.elements.zone_count() as u64);
    let mut radiosity = vec![];
    let mut rest = vec![];
    let mut solution_hashes = vec![];
    let mut solution_files = vec![];
    for (b, band) in bands.iter().enumerate() {
        let path = args.solutions.join(format!("solution-{band}.zsol"));
        let rerun = format!("rerun zonal-solve --band {band} on these elements");
        if !path.exists() {
            return Err(RenderError::Input(format!("{}: no solution for band {band} (every band needs one): {rerun}", path.display())));
        }
        let s = zonal_format::solution::read(&path, None)?;
        let info = &s.info;
        let why = if info.band != *band {
            Some(format!("it is the solution of band {:?}, expected {band:?}", info.band))
        } else if info.band_index != b as u64 {
            Some(format!("its band index is {}, expected {b}", info.band_index))
        } else if (info.patches, info.zones) != (np, nz) {
            Some(format!("it has {} patches and {} zones but the elements {} have {np} and {nz}", info.patches, info.zones, args.elements.display()))
        } else if s.artifact.meta().bands != bands {
            Some(format!("it was solved for bands {:?}, the scene has {bands:?}", s.artifact.meta().bands))
        } else {
            None
        };
        if let Some(why) = why {
            return Err(RenderError::Input(format!("{}: {why}: {rerun}", path.display())));
        }
        if let Some(i) = s.radiosity.iter().position(|v| !v.is_finite()) {
            return Err(RenderError::Input(format!("{}: radiosity of element {i} is {}: {rerun}", path.display(), s.radiosity[i])));
        }
        solution_hashes.push(s.artifact.input_hash());
        solution_files.push(path);
        rest.push(s.incident.iter().zip(&s.incident_direct).map(|(h, d)| (h - d).max(0.0)).collect());
        radiosity.push(s.radiosity);
    }
    let elements_hash = ef.artifact.input_hash();
    let bake = if scene.scene.discretisation.render.mode == RenderMode::Baked {
        let path = args.bake.clone().unwrap_or_else(|| args.solutions.join("bake.zbk"));
        let rerun = format!("rerun zonal-bake --scene {} --elements {} -o {} (make bake)", scene.path.display(), args.elements.display(), path.display());
        if !path.exists() {
            return Err(RenderError::Input(format!("{}: no bake, and the scene's render mode is \"baked\": {rerun}", path.display())));
        }
        let want = crate::bake::bake_hash(&elements_hash, &scene.scene.discretisation.bake);
        let f = zonal_format::bake::read(&path, None)?;
        if f.artifact.input_hash() != want {
            return Err(RenderError::Input(format!("{}: the bake was made from other elements or other discretisation.bake settings: {rerun}", path.display())));
        }
        if f.info.patches != np || f.artifact.meta().bands != bands {
            return Err(RenderError::Input(format!("{}: the bake has {} patches and bands {:?}, the elements {np} and {bands:?}: {rerun}", path.display(), f.info.patches, f.artifact.meta().bands)));
        }
        Some((crate::bake::Bake::from(f), want))
    } else {
        None
    };
    let (bake, bake_hash) = bake.unzip();
    Ok(Inputs { elements_hash, elements: ef.elements, radiosity, rest, solution_hashes, solution_files, bake, bake_hash })
}

/// The hash of everything every frame depends on except its camera.
fn run_hash(inputs: &Inputs, scene: &LoadedScene) -> InputHash {
    let r = &scene.scene.discretisation.render;
    // v2: the hybrid zone field keeps each zone's mean (images of media scenes changed).
    let mut h = Hasher::new("zonal-render run v2");
    h.hash(&inputs.elements_hash);
    if let Some(b) = &inputs.bake_hash {
        h.hash(b);
    }
    for s in &inputs.solution_hashes {
        h.hash(s);
    }
    h.json(&inputs.elements.bands).json(&r.mode).u64(r.samples() as u64).f64s(&[r.png_exposure]);
    h.u64(r.edge_samples_per_axis as u64).u64(r.light_samples as u64).u64(r.medium_samples as u64).u64(r.seed);
    if r.mode == RenderMode::Baked {
        h.f64s(&[r.contrast_threshold]);
    }
    h.finish()
}

fn frame_hash(run: &InputHash, view: &str, index: usize, cam: &Camera) -> InputHash {
    Hasher::new("zonal-render frame v1").hash(run).str(view).u64(index as u64).json(cam).finish()
}

fn frame_key(view: &str, index: usize) -> String {
    format!("{view}/{index:04}")
}

/// The previous report, if it parses: (`input_hash`, `frame_hashes`).
fn previous_report(path: &Path) -> Option<(String, BTreeMap<String, String>)> {
    let text = std::fs::read_to_string(path).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let hash = v.get("input_hash")?.as_str()?.to_string();
    let frames = v.get("frame_hashes").and_then(|f| serde_json::from_value(f.clone()).ok()).unwrap_or_default();
    Some((hash, frames))
}

/// Runs the stage.
pub fn run_stage(args: &RenderArgs) -> Result<RenderSummary, RenderError> {
    let start = Instant::now();
    let scene = LoadedScene::load(&args.scene)?;
    let settings = scene.scene.discretisation.render.clone();
    let views = views(&scene, args.cameras.as_deref())?;
    let mut inputs = read_inputs(&scene, args)?;
    let bake = inputs.bake.take();
    let run = run_hash(&inputs, &scene);
    // Frame hashes, and the whole render's hash over them.
    let mut all = Hasher::new("zonal-render v1");
    all.hash(&run);
    let mut jobs: Vec<(usize, usize, InputHash)> = vec![];
    for (v, view) in views.iter().enumerate() {
        all.str(&view.name).u64(view.frames.len() as u64);
        for (i, cam) in view.frames.iter().enumerate() {
            let h = frame_hash(&run, &view.name, i, cam);
            all.hash(&h);
            jobs.push((v, i, h));
        }
    }
    let input_hash = all.finish();
    let frames_total = jobs.len();
    let hybrid = settings.mode == RenderMode::Hybrid;
    let exts: &[&str] = if hybrid { &["exr", "png", "stderr.exr"] } else { &["exr", "png"] };
    let present = |v: usize, i: usize| exts.iter().all(|ext| frame_path(&args.images, &views[v].name, i, ext).exists());

    // Skip: the whole render when nothing changed, else every frame that is already current.
    // One writer per output, until we return: a --frames task writes only its part report (and
    // its own frames), so farm tasks of one render lock their parts and run side by side.
    let lock_target = if args.frames.is_some() { args.part.as_deref().unwrap_or(&args.report) } else { &args.report };
    let _lock = zonal_format::lock::OutputLock::acquire(lock_target, "zonal-render")?;
    let previous = if args.force { None } else { previous_report(&args.report) };
    let whole_current = previous.as_ref().is_some_and(|(h, _)| *h == input_hash.hex()) && jobs.iter().all(|&(v, i, _)| present(v, i));
    if args.check {
        if whole_current {
            zonal_stage::touch(&args.report).map_err(|e| RenderError::Io { path: args.report.clone(), source: e })?;
        }
        println!("{}", serde_json::json!({"up_to_date": whole_current, "frames": frames_total}));
        return Ok(RenderSummary { up_to_date: whole_current, frames: frames_total, frames_rendered: 0, pixels: 0, rays: 0 });
    }
    let ctx = parts::Context { args, scene: &scene, inputs: &inputs, views: &views, settings: &settings, input_hash, frames_total, start };
    if !args.combine.is_empty() {
        return parts::combine(&ctx, &jobs, &present);
    }
    if whole_current && args.frames.is_none() {
        eprintln!("zonal-render: {} is up to date", args.report.display());
        zonal_stage::touch(&args.report).map_err(|e| RenderError::Io { path: args.report.clone(), source: e })?;
        return Ok(RenderSummary { up_to_date: true, frames: frames_total, frames_rendered: 0, pixels: 0, rays: 0 });
    }
    let range = parts::range(args, frames_total)?;
    let old_frames = previous.map(|p| p.1).unwrap_or_default();
    // A --frames run also keeps the frames its own previous part report made.
    let old_part = match (&args.part, args.force) {
        (Some(p), false) => previous_report(p).map(|p| p.1).unwrap_or_default(),
        _ => BTreeMap::new(),
    };
    let todo: Vec<(usize, usize, InputHash)> = jobs[range.clone()]
        .iter()
        .copied()
        .filter(|&(v, i, h)| {
            let key = frame_key(&views[v].name, i);
            !((old_frames.get(&key) == Some(&h.hex()) || old_part.get(&key) == Some(&h.hex())) && present(v, i))
        })
        .collect();

    // Every frame's images must fit before anything is built (a huge camera is refused, not an abort).
    let budget = zonal_stage::memory_budget().map_err(|e| RenderError::Input(format!("{e:#}")))?;
    let whence = args.cameras.as_deref().unwrap_or(&scene.path);
    for &(v, i, _) in &todo {
        let cam = &views[v].frames[i];
        let what = format!("{}: view {:?} frame {i}", whence.display(), views[v].name);
        zonal_image::files::check_frame_memory(cam.width, cam.height, inputs.elements.band_count(), &budget, &what)?;
    }
    // A frame about to be overwritten must not stay listed as current if this run is killed.
    if todo.iter().any(|&(v, i, _)| old_frames.contains_key(&frame_key(&views[v].name, i))) {
        zonal_format::atomic::remove_file_if_exists(&args.report).map_err(|e| RenderError::Io { path: args.report.clone(), source: e })?;
    }
    // Everything frame-independent, once: the BVH and the corner radiosities.
    let setup = Instant::now();
    let sampling = Sampling::from(&settings);
    let renderer = if let Some(bake) = bake {
        let medium = FineMedium::from_scene(&scene).map_err(|e| RenderError::Input(format!("{e}")))?;
        Renderer::baked(&inputs.elements, &inputs.radiosity, &inputs.rest, medium, sampling, bake)?
    } else if hybrid {
        let medium = FineMedium::from_scene(&scene).map_err(|e| RenderError::Input(format!("{e}")))?;
        Renderer::hybrid(&inputs.elements, &inputs.radiosity, &inputs.rest, medium, sampling)?
    } else {
        Renderer::with_sampling(&inputs.elements, &inputs.radiosity, settings.mode, sampling)?
    };
    let setup_seconds = setup.elapsed().as_secs_f64();
    let mapping = PngMapping::for_bands(&inputs.elements.bands);

    let bar = zonal_stage::progress(todo.len() as u64, "rendering", args.quiet);
    let (mut pixels, mut rays, mut render_seconds, mut edge_pixels, mut full_edge_pixels) = (0u64, 0u64, 0.0f64, 0u64, 0u64);
    let mut stats = BTreeMap::new();
    let mut noise = BTreeMap::new();
    for &(v, i, _) in &todo {
        let cam = &views[v].frames[i];
        let t = Instant::now();
        let rendered = renderer.render_full(cam).map_err(|e| match e {
            RenderError::Input(m) => RenderError::Input(format!("view {:?} frame {i}: {m}", views[v].name)),
            e => e,
        })?;
        let frame_seconds = t.elapsed().as_secs_f64();
        render_seconds += frame_seconds;
        let frame = &rendered.frame;
        let n = cam.width as u64 * cam.height as u64;
        pixels += n;
        rays += rendered.camera_rays;
        edge_pixels += rendered.edge_pixels;
        full_edge_pixels += rendered.full_edge_pixels;
        if let Some(se) = &rendered.stderr {
            noise.insert(frame_key(&views[v].name, i), noise_summary(frame, se));
            write_file(&frame_path(&args.images, &views[v].name, i, "stderr.exr"), &exr_bytes(se, &inputs.elements.bands)?)?;
        }
        let st = frame.stats();
        stats.insert(
            frame_key(&views[v].name, i),
            FrameStats {
                min: st.iter().map(|s| finite(s.0)).collect(),
                max: st.iter().map(|s| finite(s.1)).collect(),
                mean: st.iter().map(|s| finite(s.2)).collect(),
                render_seconds: frame_seconds,
            },
        );
        write_file(&frame_path(&args.images, &views[v].name, i, "exr"), &exr_bytes(frame, &inputs.elements.bands)?)?;
        write_file(&frame_path(&args.images, &views[v].name, i, "png"), &png_bytes(frame, mapping, settings.png_exposure)?)?;
        bar.inc(1);
    }
    bar.finish_and_clear();

    // What the scene did not need (the same in every part; `--combine` takes them from the parts).
    let mut left_out = vec![];
    if let Some(h) = renderer.hybrid_parts() {
        if h.lights.is_empty() {
            left_out.push(("direct light sampling".to_string(), "no patch emits: all light comes from the solve's remainder (emitting zones)".to_string()));
        }
        let hidden = h.openness.iter().filter(|&&o| o < crate::hybrid::HIDDEN_BELOW).count();
        if hidden > 0 {
            left_out.push((format!("{hidden} hidden patches from the surface interpolation"), "they see only back faces (e.g. the ceiling above a light): their remainder would darken their visible neighbours".to_string()));
        }
    }
    let tally = parts::RunTotals { frames_rendered: todo.len(), pixels, rays, edge_pixels, full_edge_pixels, setup_seconds, render_seconds, stats, noise, left_out };
    let hashes = jobs[range.clone()].iter().map(|&(v, i, h)| (frame_key(&views[v].name, i), h.hex())).collect::<BTreeMap<_, _>>();
    // The report, last: Make takes it as the target (a --frames run writes its part report).
    let target = if args.frames.is_some() { args.part.as_deref().unwrap_or(&args.report) } else { &args.report };
    write_report(&ctx, target, args.frames.as_ref().map(|_| range.clone()), hashes, &tally)?;
    Ok(RenderSummary { up_to_date: false, frames: frames_total, frames_rendered: todo.len(), pixels, rays })
}

/// Why the frames left out of a run were left out (a `--combine` recognises its own entry by it).
const FRAMES_CURRENT: &str = "their images are current (same frame hash in the previous report)";

/// Writes the report (or a part report, with `frames_range`) to `path`.
fn write_report(ctx: &parts::Context, path: &Path, range: Option<std::ops::Range<usize>>, hashes: BTreeMap<String, String>, t: &parts::RunTotals) -> Result<(), RenderError> {
    let (args, inputs, settings) = (ctx.args, ctx.inputs, ctx.settings);
    let hybrid = settings.mode == RenderMode::Hybrid;
    let mapping = PngMapping::for_bands(&inputs.elements.bands);
    let frames_here = range.as_ref().map_or(ctx.frames_total, |r| r.len());
    let mut rep = Report::new("zonal-render");
    rep.fields(&RenderReport {
        input_hash: ctx.input_hash.hex(),
        elements: args.elements.display().to_string(),
        solutions: inputs.solution_files.iter().map(|p| p.display().to_string()).collect(),
        images: args.images.display().to_string(),
        bands: inputs.elements.bands.clone(),
        mode: mode_name(settings.mode),
        samples_per_axis: settings.samples(),
        edge_samples_per_axis: settings.edge_samples_per_axis,
        light_samples: hybrid.then_some(settings.light_samples),
        medium_samples: hybrid.then_some(settings.medium_samples),
        edge_pixels: t.edge_pixels,
        edge_pixels_full: t.full_edge_pixels,
        low_contrast_edge_samples_per_axis: (settings.mode == RenderMode::Baked).then(|| crate::render::low_contrast_samples(settings.edge_samples_per_axis)),
        medium: if hybrid || settings.mode == RenderMode::Baked { "scene (own resolution)" } else { "zones" }.to_string(),
        noise: t.noise.clone(),
        png_exposure: settings.png_exposure,
        png_channels: mapping.describe(&inputs.elements.bands),
        views: ctx.views.iter().map(|v| ViewReport { name: v.name.clone(), frames: v.frames.len() as u64, folder: args.images.join(&v.name).display().to_string() }).collect(),
        frames: ctx.frames_total as u64,
        frames_rendered: t.frames_rendered as u64,
        frames_skipped: (frames_here - t.frames_rendered) as u64,
        pixels: t.pixels,
        rays: t.rays,
        setup_seconds: t.setup_seconds,
        render_seconds: t.render_seconds,
        mpix_per_second: if t.render_seconds > 0.0 { Some(t.pixels as f64 / t.render_seconds / 1e6) } else { None },
        frame_stats: t.stats.clone(),
        frame_hashes: hashes,
        frames_range: range.as_ref().map(|r| [r.start as u64, r.end as u64]),
        combined_parts: (!ctx.args.combine.is_empty()).then_some(ctx.args.combine.len() as u64),
    });
    zonal_stage::say_ineffective(&mut rep, &ctx.scene.path, zonal_scene::ineffective::for_render(&ctx.scene.scene));
    if inputs.elements.grid.is_none() {
        rep.left_out("volume integration", "the scene has no medium (no zone grid)");
    }
    for (what, why) in &t.left_out {
        rep.left_out(what.clone(), why.clone());
    }
    if t.frames_rendered < frames_here {
        rep.left_out(format!("{} of {frames_here} frames", frames_here - t.frames_rendered), FRAMES_CURRENT);
    }
    let mut text = serde_json::to_string_pretty(&rep.to_json(ctx.start.elapsed().as_secs_f64())).map_err(|e| RenderError::Input(format!("report: {e}")))?;
    text.push('\n');
    Ok(write_file(path, text.as_bytes())?)
}

/// The noise of a frame's stochastic part: mean relative standard error per pixel, and the
/// expected 8x8-block relative mean absolute error it causes (`sqrt(2/pi)` times the block mean's
/// standard error, summed like the block error).
fn noise_summary(frame: &Frame, se: &Frame) -> FrameNoise {
    let (w, h, nb) = (frame.width as usize, frame.height as usize, frame.bands);
    let total: f64 = frame.pixels.iter().map(|&v| (v as f64).abs()).sum();
    let se_sum: f64 = se.pixels.iter().map(|&v| v as f64).sum();
    let (mut block_num, mut block_den) = (0.0, 0.0);
    for by in (0..h).step_by(8) {
        for bx in (0..w).step_by(8) {
            for b in 0..nb {
                let (mut var, mut sum, mut count) = (0.0f64, 0.0f64, 0usize);
                for y in by..(by + 8).min(h) {
                    for x in bx..(bx + 8).min(w) {
                        let k = (y * w + x) * nb + b;
                        var += (se.pixels[k] as f64).powi(2);
                        sum += frame.pixels[k] as f64;
                        count += 1;
                    }
                }
                let n = count as f64;
                block_num += n * (2.0 / std::f64::consts::PI).sqrt() * var.sqrt() / n;
                block_den += n * (sum / n).abs();
            }
        }
    }
    FrameNoise { pixel_rel_stderr: if total > 0.0 { se_sum / total } else { 0.0 }, expected_block_rel_mae: if block_den > 0.0 { block_num / block_den } else { 0.0 } }
}

/// A frame statistic as the report holds it: null when not finite (JSON has no infinities).
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// The render mode's name in the report (its scene-file spelling: `flat`, `smooth`, `hybrid`).
fn mode_name(mode: RenderMode) -> String {
    serde_json::to_value(mode).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()
}
