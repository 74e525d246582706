//! zonal-reference: unbiased Monte Carlo reference images (and element radiosities) over the same
//! elements the zonal pipeline uses, with per-pixel standard errors. See
//! `schemas/reference-report.md`.
use clap::Parser;
use std::process::ExitCode;

/// Path-traced reference images of a scene's views from its elements file.
#[derive(Parser)]
#[command(name = "zonal-reference", version, about)]
struct Args {
    #[command(flatten)]
    run: zonal_mc::stage::ReferenceArgs,
    /// Skip the CRC check of the input artifacts (for a huge file you trust; it costs one read
    /// of each input, see docs/reliability.md).
    #[arg(long)]
    no_verify: bool,
}

fn main() -> ExitCode {
    zonal_cli::main_wrapper("zonal-reference", || {
        let a = Args::parse();
        zonal_cli::set_quiet(a.run.quiet);
        zonal_format::set_verify_on_open(!a.no_verify);
        zonal_mc::stage::run(&a.run)?;
        Ok(())
    })
}
