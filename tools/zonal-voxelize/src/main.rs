//! zonal-voxelize: not built yet (issue #3). It says so and exits non-zero, so that nothing pretends to work.
use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!("zonal-voxelize: error: this stage is not built yet (issue #3); no artifact was written");
    ExitCode::from(2)
}
