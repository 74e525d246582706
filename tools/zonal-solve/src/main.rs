//! zonal-solve: solves one band's radiosity system (SPEC section 3) from the elements and the
//! exchange factors, writing `OUT/solution-BAND.zsol`, its report and the residual history.
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

mod stage;

/// The linear solver (overrides the scene's `discretisation.solve.method`).
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum MethodArg {
    /// Conjugate gradients when the factors are symmetric, else Gauss-Seidel.
    Auto,
    /// Gauss-Seidel (the seed's choice).
    GaussSeidel,
    /// Jacobi.
    Jacobi,
    /// Preconditioned conjugate gradients on the symmetric form.
    Cg,
}

/// Solve one band's radiosity system.
#[derive(Parser)]
#[command(name = "zonal-solve", version, about)]
struct Args {
    /// The scene file (band names and solver settings).
    #[arg(long)]
    scene: PathBuf,
    /// The ELEMENTS artifact (zonal-voxelize).
    #[arg(long)]
    elements: PathBuf,
    /// The FACTORS artifact (zonal-formfactors), all rows.
    #[arg(long)]
    factors: PathBuf,
    /// The band to solve, by name.
    #[arg(long)]
    band: String,
    /// The SOLUTION artifact to write.
    #[arg(short = 'o', long = "output")]
    output: PathBuf,
    /// The solver.
    #[arg(long, value_enum)]
    method: Option<MethodArg>,
    /// Solve even when the output is current.
    #[arg(long)]
    force: bool,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
    /// Skip the CRC check of the input artifacts (for a huge file you trust; it costs one read
    /// of each input, see README "Reliability").
    #[arg(long)]
    no_verify: bool,
}

fn main() -> ExitCode {
    zonal_cli::main_wrapper("zonal-solve", || {
        let a = Args::parse();
        zonal_cli::set_quiet(a.quiet);
        zonal_format::set_verify_on_open(!a.no_verify);
        let method = a.method.map(|m| match m {
            MethodArg::Auto => zonal_solver::Method::Auto,
            MethodArg::GaussSeidel => zonal_solver::Method::GaussSeidel,
            MethodArg::Jacobi => zonal_solver::Method::Jacobi,
            MethodArg::Cg => zonal_solver::Method::Cg,
        });
        stage::run(&stage::Request { scene: a.scene, elements: a.elements, factors: a.factors, band: a.band, output: a.output, method, force: a.force, quiet: a.quiet })
    })
}
