//! zonal-formfactors: not built yet (issue #4). It says so and exits non-zero, so that nothing pretends to work.
use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!("zonal-formfactors: error: this stage is not built yet (issue #4); no artifact was written");
    ExitCode::from(2)
}
