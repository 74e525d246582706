//! `zonal-cli`: what every stage binary shares: the exit-code convention, error printing and
//! logging to stderr (the stage skeleton itself, which libraries use too, is `zonal-stage`,
//! re-exported here).
//!
//! Exit codes: 0 success, 1 the stage ran but did not reach its goal (e.g. a solver missed its
//! tolerance), 2 error (bad input, refused artifact, I/O). Errors print as
//! `zonal-STAGE: error: CHAIN` on stderr, causes joined by `: `.
#![deny(missing_docs)]

// What stages and the libraries behind them share lives in zonal-stage (no CLI there); the
// tools reach it through these re-exports as before.
pub use zonal_stage::{inputs, memory_budget, progress, say_ineffective, skip_if_current, touch, writer, MEMORY_LIMIT_VAR};

use std::process::ExitCode;

/// A failure that is not an input error: the stage ran and says why it fell short (exit code 1).
#[derive(Debug)]
pub struct Shortfall(pub String);

impl std::fmt::Display for Shortfall {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for Shortfall {}

/// Runs a stage's main function and maps its result to an exit code, printing the error chain.
pub fn main_wrapper(tool: &str, f: impl FnOnce() -> anyhow::Result<()>) -> ExitCode {
    init_logging();
    // The format's messages name the tool that remakes an artifact; the tools add the Make target.
    zonal_format::hints::set(zonal_format::hints::Hints { rerun: make_rerun, elsewhere: " (make OUT=DIR)" });
    match f() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // A closed stdout (e.g. piping into `head`) is not an error.
            if let Some(io) = e.downcast_ref::<std::io::Error>() {
                if io.kind() == std::io::ErrorKind::BrokenPipe {
                    return ExitCode::SUCCESS;
                }
            }
            eprintln!("{tool}: error: {e:#}");
            if e.downcast_ref::<Shortfall>().is_some() {
                ExitCode::from(1)
            } else {
                ExitCode::from(2)
            }
        }
    }
}

/// The tool and the Make target that re-create an artifact of `kind` (the tools are run by the
/// Makefile; the format names only the tool).
fn make_rerun(kind: zonal_format::Kind) -> &'static str {
    use zonal_format::Kind;
    match kind {
        Kind::Elements => "zonal-voxelize (make voxelize)",
        Kind::Factors => "zonal-formfactors (make formfactors)",
        Kind::Solution => "zonal-solve (make solve)",
        Kind::Bake => "zonal-bake (make bake)",
    }
}

struct StderrLogger(log::LevelFilter);

impl log::Log for StderrLogger {
    fn enabled(&self, m: &log::Metadata) -> bool {
        m.level() <= self.0
    }
    fn log(&self, r: &log::Record) {
        if self.enabled(r.metadata()) {
            eprintln!("[{}] {}", r.level().as_str().to_lowercase(), r.args());
        }
    }
    fn flush(&self) {}
}

/// Logs to stderr; the level comes from `ZONAL_LOG` (error, warn, info, debug, trace; default info).
pub fn init_logging() {
    let level = std::env::var("ZONAL_LOG").ok().and_then(|s| s.parse().ok()).unwrap_or(log::LevelFilter::Info);
    // The logger passes everything; the global maximum (here, and in `set_quiet`) filters.
    let _ = log::set_boxed_logger(Box::new(StderrLogger(log::LevelFilter::Trace))).map(|()| log::set_max_level(level));
}

/// `--quiet`: only warnings and errors are logged from here on (an explicit `ZONAL_LOG` wins).
/// Without it the level is `ZONAL_LOG`'s, default info.
pub fn set_quiet(quiet: bool) {
    let explicit = std::env::var("ZONAL_LOG").ok().and_then(|s| s.parse::<log::LevelFilter>().ok());
    log::set_max_level(match explicit {
        Some(l) => l,
        None if quiet => log::LevelFilter::Warn,
        None => log::LevelFilter::Info,
    });
}

/// The stage binaries in one folder, for the drivers and benchmarks that run the real tools
/// (zonal-study, `make bench`): [`Tools::run`] runs and times one, [`path_arg`] passes a path.
#[derive(Clone, Debug)]
pub struct Tools {
    /// The folder holding the binaries.
    pub dir: std::path::PathBuf,
    /// Pass `--quiet` to every tool.
    pub quiet: bool,
}

impl Tools {
    /// Runs tool `name` with `args`, returning its wall-clock seconds; a tool that is not built
    /// is an error saying how to build it.
    pub fn run(&self, name: &str, args: &[&str]) -> anyhow::Result<f64> {
        let exe = self.dir.join(name);
        if !exe.exists() {
            anyhow::bail!("{} is not built: run `cargo build --release --workspace --bins` (or point ZONAL_BIN_DIR at the tools)", exe.display());
        }
        run_timed(&exe, args, self.quiet)
    }
}

/// The median of `v` (the upper middle one for an even count, NaN for none): the benchmarks'
/// summary of repeated runs.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// `x` rounded to 4 significant digits, for benchmark JSON that stays readable (large values come
/// out as whole numbers, not 207799999.99999997); zero and non-finite values unchanged.
pub fn round4(x: f64) -> f64 {
    if !x.is_finite() || x == 0.0 {
        return x;
    }
    let k = 3 - x.abs().log10().floor() as i32;
    if k >= 0 {
        let f = 10f64.powi(k);
        (x * f).round() / f
    } else {
        let f = 10f64.powi(-k);
        (x / f).round() * f
    }
}

/// A path as a command-line argument: the tools take UTF-8 paths.
pub fn path_arg(x: &std::path::Path) -> anyhow::Result<&str> {
    use anyhow::Context;
    x.to_str().with_context(|| format!("{}: not a UTF-8 path (set TMPDIR to a folder with a UTF-8 name)", x.display()))
}

/// Runs the tool `exe` with `args` (plus `--quiet` when `quiet`), waiting for it; returns its
/// wall-clock seconds, or an error with its command line and stderr when it fails. The drivers
/// (zonal-study, the benchmarks) time the real tools through this.
pub fn run_timed(exe: &std::path::Path, args: &[&str], quiet: bool) -> anyhow::Result<f64> {
    use anyhow::Context;
    let mut all: Vec<&str> = args.to_vec();
    if quiet {
        all.push("--quiet");
    }
    let t0 = std::time::Instant::now();
    let o = std::process::Command::new(exe).args(&all).output().with_context(|| format!("cannot start {}", exe.display()))?;
    let secs = t0.elapsed().as_secs_f64();
    if !o.status.success() {
        let name = exe.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        anyhow::bail!("{name} {} failed ({}):\n{}", all.join(" "), o.status, String::from_utf8_lossy(&o.stderr).trim_end());
    }
    Ok(secs)
}

#[cfg(test)]
mod bench_helpers {
    #[test]
    fn median_and_round4() {
        assert_eq!(super::median(vec![3.0, 1.0, 2.0]), 2.0);
        assert!(super::median(vec![]).is_nan());
        assert_eq!(super::round4(0.123456), 0.1235);
        assert_eq!(super::round4(207799999.99999997), 207800000.0);
        assert_eq!(super::round4(0.0), 0.0);
        assert!(super::round4(f64::NAN).is_nan());
    }
}
