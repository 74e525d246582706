//! The `zonal-bake` stage: open the elements, check they belong to the scene, skip when current,
//! bake, write the `BAKE` artifact and its report. The binary is a thin `main.rs` over [`run`];
//! [`Request`] is its command line.
//!
//! The bake depends on the geometry, the emitting patches and the media (all in the elements'
//! input hash) and on `discretisation.bake`, not on the solve: a changed reflectance reruns the
//! solve and the render, not the bake.

use anyhow::Context;
use std::path::PathBuf;
use std::time::Instant;
use zonal_format::bake::{BakeData, BakeGrid, BakeInfo};
use zonal_format::report::Report;
use zonal_format::reports::BakeReport;
use zonal_format::Kind;
use zonal_renderer::bake::{bake_hash, Bake};

const TOOL: &str = "zonal-bake";

/// What to do: zonal-bake's flags themselves (`zonal-bake --help`).
#[derive(Clone, Debug, clap::Args)]
pub struct Request {
    /// The scene file (media and `discretisation.bake`).
    #[arg(long)]
    pub scene: PathBuf,
    /// The ELEMENTS artifact (zonal-voxelize).
    #[arg(long)]
    pub elements: PathBuf,
    /// The BAKE artifact to write.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Bake even when the output is current.
    #[arg(long)]
    pub force: bool,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs the stage.
pub fn run(req: &Request) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let scene = zonal_scene::LoadedScene::load(&req.scene)?;
    let ef = zonal_format::elements::read(&req.elements, None)?;
    zonal_cli::inputs::check_elements(&scene, &ef)?;
    let settings = scene.scene.discretisation.bake;
    let hash = bake_hash(&ef.artifact.input_hash(), &settings);
    let _lock = zonal_format::lock::OutputLock::acquire(&req.output, TOOL)?;
    if zonal_cli::skip_if_current(TOOL, &req.output, Kind::Bake, &hash, req.force, &[])? {
        return Ok(());
    }
    let e = &ef.elements;
    let medium = zonal_media::fine::FineMedium::from_scene(&scene).with_context(|| format!("{}: the media", req.scene.display()))?;
    // The largest arrays, before they are allocated.
    let nb = e.band_count() as u64;
    let grid = zonal_renderer::bake::bake_grid(e, &medium, settings.medium_subdivisions);
    let corners = grid.map_or(0, |(g, _)| (g.dims[0] as u64 + 1) * (g.dims[1] as u64 + 1) * (g.dims[2] as u64 + 1));
    // The surface nodes if every patch were refined to the end.
    let finest = settings.surface_subdivisions.saturating_mul(1 << zonal_renderer::bake::SURFACE_REFINE_STEPS);
    let surface_nodes: u64 = (0..e.patch_count()).map(|i| zonal_renderer::bake::node_count(e.patch_corners(i).count(), finest)).sum();
    let budget = zonal_cli::memory_budget()?;
    let predicted = 4 * nb * (surface_nodes + corners) + 4 * grid.map_or(0, |(g, _)| g.cell_count() as u64) * 2;
    budget.check(predicted, format!("the bake's {surface_nodes} surface nodes and {corners} medium nodes")).map_err(|over| {
        anyhow::anyhow!("{}: {over}: lower discretisation.bake.surface_subdivisions or medium_subdivisions", req.scene.display())
    })?;
    let tracer = zonal_trace::Tracer::new(e);
    let steps = Bake::progress_steps(e, &medium, &settings);
    let bar = zonal_cli::progress(steps, "bake", req.quiet);
    let tb = Instant::now();
    let bake = Bake::compute(e, &tracer, &medium, &settings, &|n| bar.inc(n));
    bar.finish_and_clear();
    let bake_seconds = tb.elapsed().as_secs_f64();

    let refined_cells = bake.refined_level.len() as u64;
    let info = BakeInfo {
        patches: e.patch_count() as u64,
        surface_nodes: *bake.patch_offset.last().unwrap_or(&0),
        grid: bake.grid.map(|g| BakeGrid { origin: g.origin, cell: g.cell, dims: g.dims, subdivisions: bake.medium_subdivisions }),
        refine: bake.refine,
        refined_cells,
        medium_nodes: bake.medium_nodes,
    };
    let patch_nodes: Vec<u32> = bake.patch_offset.windows(2).map(|w| (w[1] - w[0]) as u32).collect();
    let data = BakeData { patch_subdivisions: &bake.patch_subdivisions, patch_nodes: &patch_nodes, surface: &bake.surface, medium: &bake.medium, cell_refined: &bake.cell_refined, refined_levels: &bake.refined_level, refined: &bake.refined };
    zonal_format::bake::write(&req.output, &zonal_cli::writer(TOOL), hash, &e.bands, &info, data)?;

    let lights = zonal_renderer::hybrid::Lights::new(e).len() as u64;
    let mut rep = Report::new(TOOL);
    rep.fields(&BakeReport {
        elements: req.elements.display().to_string(),
        lights,
        patches_baked: bake.patch_subdivisions.iter().filter(|&&n| n > 0).count() as u64,
        surface_nodes: info.surface_nodes,
        surface_subdivisions: settings.surface_subdivisions,
        surface_samples: settings.surface_samples,
        medium_subdivisions: bake.grid.map(|_| bake.medium_subdivisions),
        bake_cells: bake.grid.map(|g| g.cell_count() as u64),
        medium_nodes: bake.medium_nodes,
        medium_samples: settings.medium_samples,
        refined_cells,
        refine: bake.refine,
        refine_tolerance: settings.refine_tolerance,
        bake_seconds,
        bytes: 4 * (bake.surface.len() + bake.medium.len() + bake.refined.len() + bake.cell_refined.len()) as u64,
    });
    if lights == 0 {
        rep.left_out("direct light", "no patch emits: every node is 0, and all light comes from the solve (emitting zones)");
    }
    let dark = bake.patch_subdivisions.iter().filter(|&&n| n == 0).count();
    if dark > 0 {
        rep.left_out(format!("{dark} patches with reflectance 0"), "they reflect nothing: no nodes");
    }
    if bake.grid.is_none() {
        rep.left_out("medium nodes", "the scene has no medium (no zone grid)");
    } else if bake.medium_subdivisions < settings.medium_subdivisions {
        rep.left_out(format!("medium_subdivisions {} (used {})", settings.medium_subdivisions, bake.medium_subdivisions), "bake cells are never finer than the media's own voxels");
    }
    rep.left_out("light from emitting zones", "it reaches surfaces and the medium through the solve's remainder, at zone resolution");
    rep.write(&req.output, t0.elapsed().as_secs_f64()).with_context(|| req.output.display().to_string())?;
    if !req.quiet {
        log::info!("{} surface and {} medium nodes ({refined_cells} cells refined) in {bake_seconds:.2} s", info.surface_nodes, bake.medium_nodes);
    }
    Ok(())
}
