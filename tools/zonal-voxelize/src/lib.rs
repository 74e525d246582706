//! The `zonal-voxelize` stage: a scene into its ELEMENTS artifact (patches from `zonal-mesh`, zones
//! from `zonal-media`) and the report `<artifact>.report.json` (fields: `schemas/voxelize-report.md`).
//!
//! The input hash covers exactly what the elements depend on: the scene's bands, materials,
//! surfaces and media (as canonical JSON), `discretisation.patch_size`, `zone_size` and
//! `vacuum_kt`, and the bytes of every OBJ and VDB file the scene refers to. Camera, estimator,
//! solver and render settings are not in it, so changing them does not rerun this stage.
#![deny(missing_docs)]

use anyhow::Context;
use std::path::PathBuf;
use std::time::Instant;
use zonal_core::Elements;
use zonal_format::report::Report;
use zonal_format::reports::{GridReport, MediumReport, SurfaceReport, VoxelizeReport};
use zonal_format::Kind;
use zonal_scene::LoadedScene;

/// The tool's name, as reports and artifacts record it.
pub const TOOL: &str = "zonal-voxelize";

/// What to do.
#[derive(Clone, Debug)]
pub struct Options {
    /// The scene file.
    pub scene: PathBuf,
    /// The ELEMENTS artifact to write.
    pub output: PathBuf,
    /// Rebuild even when current.
    pub force: bool,
    /// No progress output.
    pub quiet: bool,
}

/// What [`run`] did.
#[derive(Clone, Debug)]
pub enum Outcome {
    /// The output was already current: nothing was built, its time was refreshed.
    UpToDate,
    /// Built and written; the report as written.
    Built(serde_json::Value),
}

pub use zonal_cli::inputs::{elements_input_hash as input_hash, referenced_files};

/// Builds the elements of a loaded scene and the report (without `seconds`).
pub fn build(scene: &LoadedScene) -> anyhow::Result<(Elements, Report)> {
    let mut e = Elements { bands: scene.band_names(), ..Default::default() };
    let budget = zonal_cli::memory_budget()?;
    let ms = zonal_mesh::build(scene, &mut e, &budget)?;
    let zs = zonal_media::build(scene, &mut e, &budget)?;
    let refinement = zonal_renderer::refine::refine_patches(&mut e, &scene.scene.discretisation.patch_refinement);
    e.check_shapes().map_err(|d| anyhow::anyhow!("internal error: inconsistent elements: {d}"))?;
    let mut r = Report::new(TOOL);
    let patch_area: f64 = e.patch_area.iter().sum();
    r.fields(&VoxelizeReport {
        bands: e.bands.clone(),
        patches: e.patch_count() as u64,
        vertices: e.vertices.len() as u64,
        zones: e.zone_count() as u64,
        empty_zones_left_out: zs.empty_zones_left_out as u64,
        dropped_triangles: ms.dropped_triangles,
        surface_area: ms.surface_area,
        patch_area,
        max_quad_aspect: ms.max_quad_aspect,
        kt_integral_input: zs.kt_integral_input.clone(),
        kt_integral_zones: zs.kt_integral_zones.clone(),
        kt_integral_left_out: zs.kt_integral_left_out.clone(),
        kt_integral_defect: zs
            .kt_integral_input
            .iter()
            .zip(&zs.kt_integral_zones)
            .zip(&zs.kt_integral_left_out)
            .map(|((i, z), l)| if *i > 0.0 { (z + l - i).abs() / i } else { 0.0 })
            .collect(),
        grid: zs.grid.map(|g| GridReport { origin: g.origin, cell: g.cell, dims: g.dims, cells: g.cell_count() as u64 }),
        surfaces: ms
            .surfaces
            .iter()
            .enumerate()
            .map(|(si, s)| SurfaceReport { name: s.name.clone(), patches: e.patch_surface.iter().filter(|&&x| x as usize == si).count() as u64, area: s.area, dropped_triangles: s.dropped_triangles })
            .collect(),
        media: zs
            .media
            .iter()
            .map(|m| MediumReport {
                name: m.name.clone(),
                kind: m.kind.to_string(),
                file: m.file.as_ref().map(|f| f.display().to_string()),
                voxels_read: m.voxels_read.iter().cloned().collect(),
                voxels_kept: m.voxels_kept,
                voxels_vacuum: m.voxels_vacuum,
                kt_integral: m.kt_integral.clone(),
                bounds: m.bounds,
                voxel_size: m.voxel,
                emitting_voxels_raised: m.emitting_voxels_raised,
                emitting_voxels_left_out: m.emitting_voxels_left_out,
                cycles_bounds_blocks: m.cycles_bounds_blocks,
            })
            .collect(),
        patch_refinement: refinement.clone(),
    });
    if refinement.stopped_by == "work" {
        r.left_out(
            "patch_refinement",
            format!(
                "{} patches times {} emitting patches is more than the {:e} point-light pairs the refinement takes on: no patch was split where the direct light changes across it (make the emitters' patch_size larger)",
                refinement.patches_before,
                refinement.emitting_patches,
                zonal_renderer::refine::WORK_LIMIT
            ),
        );
    }
    zonal_cli::say_ineffective(&mut r, &scene.path, zonal_scene::ineffective::for_voxelize(&scene.scene));
    for m in zs.media.iter().filter(|m| m.emitting_voxels_left_out > 0) {
        log::warn!("{}: {} emitting voxels of medium {} lie where its Kt grid has no active voxel: their light is left out", scene.path.display(), m.emitting_voxels_left_out, m.name);
        r.left_out(
            "emission",
            format!("medium {}: {} emitting voxels lie outside its Kt grid's active voxels (or at Kt 0 with vacuum_below 0); raise vacuum_below above 0 to keep the latter", m.name, m.emitting_voxels_left_out),
        );
    }
    if let Some(why) = &zs.no_zones_because {
        r.left_out("zones", why.clone());
    }
    if ms.dropped_triangles > 0 {
        log::warn!("{}: dropped {} degenerate mesh triangles", scene.path.display(), ms.dropped_triangles);
        r.left_out("triangles", format!("{} degenerate mesh triangles (zero area) were dropped", ms.dropped_triangles));
    }
    Ok((e, r))
}

/// True when `output` is at least as new as the scene file and every file it refers to.
fn newer_than_inputs(output: &std::path::Path, scene: &LoadedScene) -> bool {
    let time = |p: &std::path::Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let Some(out) = time(output) else { return false };
    std::iter::once(scene.path.clone()).chain(referenced_files(scene).into_iter().map(|(_, p)| p)).all(|p| time(&p).is_some_and(|t| t <= out))
}

/// Runs the stage: skips when current (unless forced), else builds, writes the artifact
/// atomically, then the report.
pub fn run(o: &Options) -> anyhow::Result<Outcome> {
    let t0 = Instant::now();
    let scene = LoadedScene::load(&o.scene)?;
    // The files an existing output recorded: unchanged ones (same length and time) are not read
    // again to find out whether it is current.
    let known = if o.force { vec![] } else { zonal_format::elements::read_info(&o.output).map(|i| i.files).unwrap_or_default() };
    let inputs = zonal_cli::inputs::elements_inputs(&scene, &known)?;
    let hash = inputs.hash.clone();
    let report_path = zonal_format::report::report_path(&o.output);
    let _lock = zonal_format::lock::OutputLock::acquire(&o.output, TOOL)?; // one writer per output, until we return
    // Make runs this stage every time (the Makefile's FORCE): a current output that is already
    // newer than the scene and its files keeps its time, so that later stages stay put.
    if !o.force && zonal_format::current::is_current(&o.output, Kind::Elements, &hash) && newer_than_inputs(&o.output, &scene) {
        eprintln!("{TOOL}: {} is up to date", o.output.display());
        return Ok(Outcome::UpToDate);
    }
    if zonal_cli::skip_if_current(TOOL, &o.output, Kind::Elements, &hash, o.force, &[])? {
        return Ok(Outcome::UpToDate);
    }
    let (e, report) = build(&scene)?;
    zonal_format::elements::write(&o.output, &zonal_cli::writer(TOOL), hash, &e, &inputs.files)?;
    let seconds = t0.elapsed().as_secs_f64();
    report.write(&o.output, seconds).with_context(|| format!("{}: cannot write the report", report_path.display()))?;
    if !o.quiet {
        log::info!(
            "{}: {} patches, {} zones ({} vacuum cells left out) in {seconds:.3} s",
            o.output.display(),
            e.patch_count(),
            e.zone_count(),
            report.to_json(0.0)["empty_zones_left_out"]
        );
    }
    Ok(Outcome::Built(report.to_json(seconds)))
}
