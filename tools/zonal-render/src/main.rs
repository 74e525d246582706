//! zonal-render: images of one solve for every camera and camera-path frame of a scene (or of one
//! camera path file), as linear EXR and sRGB PNG, then the report. See `schemas/images.md` and
//! `schemas/render-report.md`. `--frames A..B --part P` renders a slice of the frames (a farm
//! task) and `--combine P...` joins the slices' part reports into the report.
use clap::Parser;
use std::process::ExitCode;

/// Render every camera and camera path of a scene from its elements and solutions.
#[derive(Parser)]
#[command(name = "zonal-render", version, about)]
struct Args {
    #[command(flatten)]
    run: zonal_renderer::RenderArgs,
    /// Skip the CRC check of the input artifacts (for a huge file you trust; it costs one read
    /// of each input, see docs/reliability.md).
    #[arg(long)]
    no_verify: bool,
}

fn main() -> ExitCode {
    zonal_cli::main_wrapper("zonal-render", || {
        let a = Args::parse();
        zonal_cli::set_quiet(a.run.quiet);
        zonal_format::set_verify_on_open(!a.no_verify);
        zonal_renderer::run_stage(&a.run)?;
        Ok(())
    })
}
