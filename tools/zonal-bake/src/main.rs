//! zonal-bake: the direct light from emitting patches at nodes finer than the elements
//! (`docs/model.md` section 10), for the `baked` render: `OUT/bake.zbk` and its report.
use clap::Parser;
use std::process::ExitCode;

/// Bake the direct light of a scene's emitting patches on its surfaces and in its media.
#[derive(Parser)]
#[command(name = "zonal-bake", version, about)]
struct Args {
    #[command(flatten)]
    run: zonal_bake::Request,
    /// Skip the CRC check of the input artifacts (for a huge file you trust).
    #[arg(long)]
    no_verify: bool,
}

fn main() -> ExitCode {
    zonal_cli::main_wrapper("zonal-bake", || {
        let a = Args::parse();
        zonal_cli::set_quiet(a.run.quiet);
        zonal_format::set_verify_on_open(!a.no_verify);
        zonal_bake::run(&a.run)
    })
}
