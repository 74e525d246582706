//! zonal-study: error against run time. Runs the zonal pipeline at a ladder of settings and the
//! reference path tracer at a ladder of sample counts, and writes `DIR/study.csv`,
//! `DIR/study.json` and `DIR/study.png`. See `schemas/study.md`.
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

mod metrics;
mod plot;
mod study;

/// Error against run time of the zonal pipeline and the Monte Carlo reference.
#[derive(Parser)]
#[command(name = "zonal-study", version, about)]
struct Args {
    /// The scene file.
    #[arg(long, required_unless_present = "replot")]
    scene: Option<PathBuf>,
    /// Output folder (scene copies, artifacts, images, study.csv, study.json, study.png).
    #[arg(long)]
    out: PathBuf,
    /// A short ladder on small images (minutes, not hours).
    #[arg(long)]
    quick: bool,
    // Samples per pixel of the converged reference; the help names the defaults study.rs uses.
    #[arg(long, help = format!("Samples per pixel of the converged reference (default {}, {} with --quick)", study::REFERENCE_SPP, study::REFERENCE_SPP_QUICK))]
    reference_spp: Option<u32>,
    /// No progress output from the tools.
    #[arg(long)]
    quiet: bool,
    /// Only redraw OUT/study.png from OUT/study.json (no tools run).
    #[arg(long, conflicts_with_all = ["scene", "quick", "reference_spp"])]
    replot: bool,
}

fn main() -> ExitCode {
    zonal_cli::main_wrapper("zonal-study", || {
        let a = Args::parse();
        zonal_cli::set_quiet(a.quiet);
        match a.scene {
            Some(scene) if !a.replot => study::run(&study::StudyArgs { scene, out: a.out, quick: a.quick, reference_spp: a.reference_spp, quiet: a.quiet }),
            _ => study::replot(&a.out),
        }
    })
}
