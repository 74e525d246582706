//! zonal-render: not built yet (issue #6). It says so and exits non-zero, so that nothing pretends to work.
use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!("zonal-render: error: this stage is not built yet (issue #6); no artifact was written");
    ExitCode::from(2)
}
