//! zonal-solve: not built yet (issue #5). It says so and exits non-zero, so that nothing pretends to work.
use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!("zonal-solve: error: this stage is not built yet (issue #5); no artifact was written");
    ExitCode::from(2)
}
