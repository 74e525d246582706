//! zonal-voxelize: the scene's surfaces into patches and its media into zones (the ELEMENTS artifact).
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// Turn a scene's surfaces into patches and its media into zones: writes ELEMENTS and its report.
#[derive(Parser)]
#[command(name = "zonal-voxelize", version, about)]
struct Args {
    /// The scene file (.json).
    #[arg(long)]
    scene: PathBuf,
    /// The ELEMENTS artifact to write (its report goes beside it as OUT.report.json).
    #[arg(short = 'o', long = "output")]
    output: PathBuf,
    /// Rebuild even when the output is already current.
    #[arg(long)]
    force: bool,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
}

fn main() -> ExitCode {
    zonal_cli::main_wrapper("zonal-voxelize", || {
        let a = Args::parse();
        zonal_cli::set_quiet(a.quiet);
        zonal_voxelize::run(&zonal_voxelize::Options { scene: a.scene, output: a.output, force: a.force, quiet: a.quiet }).map(|_| ())
    })
}
