//! zonal-reference: unbiased Monte Carlo reference images (and element radiosities) over the same
//! elements the zonal pipeline uses, with per-pixel standard errors. See
//! `schemas/reference-report.md`.
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// Path-traced reference images of a scene's views from its elements file.
#[derive(Parser)]
#[command(name = "zonal-reference", version, about)]
struct Args {
    #[command(flatten)]
    run: Run,
    /// Skip the CRC check of the input artifacts (for a huge file you trust; it costs one read
    /// of each input, see docs/reliability.md).
    #[arg(long)]
    no_verify: bool,
}

/// zonal-reference's flags: the stage's settings ([`zonal_mc::stage::ReferenceArgs`]).
#[derive(clap::Args)]
struct Run {
    /// The scene file (cameras and camera paths).
    #[arg(long)]
    scene: PathBuf,
    /// The ELEMENTS artifact (zonal-voxelize): the patches and zone grid traced.
    #[arg(long)]
    elements: PathBuf,
    /// Root of the image folders: IMAGES/<view>/NNNN.exr and NNNN.stderr.exr.
    #[arg(long)]
    images: PathBuf,
    /// Samples per pixel (at least 2).
    #[arg(long, default_value_t = 64)]
    spp: u32,
    /// Render only this camera path file.
    #[arg(long)]
    cameras: Option<PathBuf>,
    /// The report file (default IMAGES/reference.report.json).
    #[arg(long)]
    report: Option<PathBuf>,
    /// Random seed; a run is deterministic for a seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Render no images (with --radiosity: only element radiosities).
    #[arg(long)]
    no_images: bool,
    /// Estimate element radiosities into this JSON file.
    #[arg(long)]
    radiosity: Option<PathBuf>,
    /// Samples per element for --radiosity.
    #[arg(long, default_value_t = 1024)]
    radiosity_samples: u32,
    /// Elements for --radiosity: all, patches, zones, or indices and ranges A..B, comma-separated.
    #[arg(long, default_value = "all")]
    radiosity_elements: zonal_mc::stage::Selection,
}

impl From<Run> for zonal_mc::stage::ReferenceArgs {
    fn from(r: Run) -> Self {
        zonal_mc::stage::ReferenceArgs { scene: r.scene, elements: r.elements, images: r.images, spp: r.spp, cameras: r.cameras, report: r.report, seed: r.seed, quiet: r.quiet, no_images: r.no_images, radiosity: r.radiosity, radiosity_samples: r.radiosity_samples, radiosity_elements: r.radiosity_elements }
    }
}

fn main() -> ExitCode {
    zonal_cli::main_wrapper("zonal-reference", || {
        let a = Args::parse();
        zonal_cli::set_quiet(a.run.quiet);
        zonal_format::set_verify_on_open(!a.no_verify);
        zonal_mc::stage::run(&a.run.into())?;
        Ok(())
    })
}
