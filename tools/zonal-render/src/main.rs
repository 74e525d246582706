//! zonal-render: images of one solve for every camera and camera-path frame of a scene (or of one
//! camera path file), as linear EXR and sRGB PNG, then the report. See `schemas/images.md` and
//! `schemas/render-report.md`. `--frames A..B --part P` renders a slice of the frames (a farm
//! task) and `--combine P...` joins the slices' part reports into the report.
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// Render every camera and camera path of a scene from its elements and solutions.
#[derive(Parser)]
#[command(name = "zonal-render", version, about)]
struct Args {
    #[command(flatten)]
    run: Run,
    /// Skip the CRC check of the input artifacts (for a huge file you trust; it costs one read
    /// of each input, see docs/reliability.md).
    #[arg(long)]
    no_verify: bool,
}

/// zonal-render's flags: the stage's inputs ([`zonal_renderer::RenderArgs`]).
#[derive(clap::Args)]
struct Run {
    /// The scene file (cameras, camera paths and render settings).
    #[arg(long)]
    scene: PathBuf,
    /// The ELEMENTS artifact (zonal-voxelize).
    #[arg(long)]
    elements: PathBuf,
    /// The directory holding solution-<BAND>.zsol for every band (zonal-solve).
    #[arg(long)]
    solutions: PathBuf,
    /// Render only this camera path file (instead of the scene's cameras and camera paths).
    #[arg(long)]
    cameras: Option<PathBuf>,
    /// The BAKE artifact (zonal-bake) of the `baked` mode [default: SOLUTIONS/bake.zbk].
    #[arg(long)]
    bake: Option<PathBuf>,
    /// Root of the image folders: IMAGES/<view>/NNNN.exr and .png.
    #[arg(long)]
    images: PathBuf,
    /// The report file (written last). With --frames it is only read (for the frames it says
    /// are current); with --combine it is written from the parts.
    #[arg(long)]
    report: PathBuf,
    /// Render even when the images are current.
    #[arg(long)]
    force: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Render only frames A..B of the run, numbered over all its views in order (a farm task);
    /// writes the part report --part instead of --report.
    #[arg(long, value_name = "A..B", value_parser = zonal_renderer::stage::parts::parse_frames, requires = "part", conflicts_with_all = ["combine", "check"])]
    frames: Option<std::ops::Range<usize>>,
    /// The part report of a --frames run.
    #[arg(long, value_name = "FILE", requires = "frames")]
    part: Option<PathBuf>,
    /// Join the part reports of --frames runs that together cover every frame into --report
    /// (renders nothing; refuses a missing, stale or overlapping part).
    #[arg(long, value_name = "PART", num_args = 1.., conflicts_with = "check")]
    combine: Vec<PathBuf>,
    /// Print {"up_to_date": BOOL, "frames": N} on stdout and render nothing (a current report is
    /// touched, as a run would).
    #[arg(long)]
    check: bool,
}

impl From<Run> for zonal_renderer::RenderArgs {
    fn from(r: Run) -> Self {
        zonal_renderer::RenderArgs { scene: r.scene, elements: r.elements, solutions: r.solutions, cameras: r.cameras, bake: r.bake, images: r.images, report: r.report, force: r.force, quiet: r.quiet, frames: r.frames, part: r.part, combine: r.combine, check: r.check }
    }
}

fn main() -> ExitCode {
    zonal_cli::main_wrapper("zonal-render", || {
        let a = Args::parse();
        zonal_cli::set_quiet(a.run.quiet);
        zonal_format::set_verify_on_open(!a.no_verify);
        zonal_renderer::run_stage(&a.run.into())?;
        Ok(())
    })
}
