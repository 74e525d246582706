//! zonal-solve: solves one band's radiosity system (docs/model.md) from the elements and the
//! exchange factors, writing `OUT/solution-BAND.zsol`, its report and the residual history.
use clap::Parser;
use std::process::ExitCode;

/// Solve one band's radiosity system.
#[derive(Parser)]
#[command(name = "zonal-solve", version, about)]
struct Args {
    #[command(flatten)]
    run: zonal_solve::Request,
    /// Skip the CRC check of the input artifacts (for a huge file you trust; it costs one read
    /// of each input, see docs/reliability.md).
    #[arg(long)]
    no_verify: bool,
}

fn main() -> ExitCode {
    zonal_cli::main_wrapper("zonal-solve", || {
        let a = Args::parse();
        zonal_cli::set_quiet(a.run.quiet);
        zonal_format::set_verify_on_open(!a.no_verify);
        zonal_solve::run(&a.run)
    })
}
