//! Helpers for end-to-end tests that run the real stage binaries in a fresh directory.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Path of a stage binary. `make test` builds them (release) and sets `ZONAL_BIN_DIR`; without
/// it, `target/release` then `target/debug` are tried. Panics with the fix when none is built.
pub fn bin(name: &str) -> PathBuf {
    let dirs: Vec<PathBuf> = match std::env::var_os("ZONAL_BIN_DIR") {
        Some(d) => vec![PathBuf::from(d)],
        None => vec![root().join("target/release"), root().join("target/debug")],
    };
    for d in &dirs {
        let p = d.join(name);
        if p.exists() {
            return p;
        }
    }
    panic!("{name} is not built in {dirs:?}: run `make test` (it builds the tools first) or `cargo build --release --workspace --bins`");
}

/// A fresh temporary directory for one test.
pub fn tempdir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new().prefix(&format!("zonal-{name}-")).tempdir().expect("temporary directory")
}

/// Runs `bin` with `args` in `dir`, returning its output.
pub fn run(dir: &Path, bin_name: &str, args: &[&str]) -> Output {
    Command::new(bin(bin_name)).args(args).current_dir(dir).output().unwrap_or_else(|e| panic!("cannot start {bin_name}: {e}"))
}

/// Runs and asserts success, printing stderr on failure.
pub fn run_ok(dir: &Path, bin_name: &str, args: &[&str]) -> Output {
    let o = run(dir, bin_name, args);
    assert!(o.status.success(), "{bin_name} {args:?} failed ({}):\n{}", o.status, String::from_utf8_lossy(&o.stderr));
    o
}

/// Reads a JSON file.
pub fn read_json(p: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&t).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The input hash that elements made from `scene` carry, for tests that write hand-made elements
/// beside a scene file (every stage refuses elements that do not belong to its scene).
pub fn elements_hash_for(scene: &Path) -> zonal_format::InputHash {
    let s = zonal_scene::LoadedScene::load(scene).unwrap_or_else(|e| panic!("{e}"));
    zonal_cli::inputs::elements_input_hash(&s).unwrap_or_else(|e| panic!("{e:#}"))
}

/// The test running on this thread (libtest names each test's thread after it).
fn current_test() -> String {
    std::thread::current().name().unwrap_or("?").to_string()
}

/// Whether `ZONAL_PRETEND_MISSING` (a comma list: `blender`, `bpy`, `slurm`, `tmpfs`) asks to act
/// as if `what` were not installed: how `make setup`'s absence on a fresh machine is checked here
/// without uninstalling anything.
pub fn pretend_missing(what: &str) -> bool {
    std::env::var("ZONAL_PRETEND_MISSING").is_ok_and(|v| v.split(',').any(|w| w.trim() == what))
}

/// Whether the variable is set to 1.
fn env_is_1(var: &str) -> bool {
    std::env::var(var).as_deref() == Ok("1")
}

/// Why a test cannot run here: what is missing, and the command that installs or allows it.
pub struct Missing {
    pub what: String,
    pub enable: String,
}

impl Missing {
    /// Missing where `make setup` installs it, or `cmd` by hand.
    pub fn setup(what: impl Into<String>, cmd: &str) -> Missing {
        Missing { what: what.into(), enable: format!("'make setup' (or '{cmd}')") }
    }
}

/// What a test needs from the machine: `probe` finds it or says what is [`Missing`]; `skip_var`
/// is the test's own `ZONAL_SKIP_...`. `None` means the test returns, skipped: said on stderr
/// (written so that libtest does not capture it) and recorded as one line in `ZONAL_SKIP_FILE`
/// (default `target/test-skips.txt`; `make test` clears it first and sums it up at the end). A
/// missing need fails the test instead with `ZONAL_REQUIRE_ALL=1` (CI). `skip_var=1` skips the
/// test always, recorded the same way: an explicit opt-out that holds in CI too.
pub fn need<T>(probe: impl FnOnce() -> Result<T, Missing>, skip_var: &str) -> Option<T> {
    let test = current_test();
    if env_is_1(skip_var) {
        record_skip(&test, &format!("{skip_var}=1"), &format!("'unset {skip_var}'"));
        return None;
    }
    match probe() {
        Ok(t) => Some(t),
        Err(Missing { what, enable }) if env_is_1("ZONAL_REQUIRE_ALL") => {
            panic!("{test}: {what}; run {enable} to enable it (ZONAL_REQUIRE_ALL=1 runs every test; {skip_var}=1 opts this one out)")
        }
        Err(Missing { what, enable }) => {
            record_skip(&test, &what, &enable);
            None
        }
    }
}

/// Whether this slow test runs: `ZONAL_TEST_ALL=1` (`make test-all`, CI) runs the slow tier;
/// otherwise the test is skipped, said and recorded as [`need`] does. Which tests are slow and
/// their times: CONTRIBUTING.md and each test's comment.
pub fn slow_tier() -> bool {
    if env_is_1("ZONAL_TEST_ALL") {
        return true;
    }
    record_skip(&current_test(), "slow tier", "'make test-all'");
    false
}

fn record_skip(test: &str, why: &str, enable: &str) {
    use std::io::Write;
    let line = format!("SKIPPED {test}: {why}; run {enable} to enable it\n");
    let _ = std::io::stderr().lock().write_all(line.as_bytes());
    let file = std::env::var_os("ZONAL_SKIP_FILE").map(PathBuf::from).unwrap_or_else(|| root().join("target/test-skips.txt"));
    let _ = std::fs::create_dir_all(file.parent().unwrap_or(Path::new(".")));
    // One write of one short line to a file opened for appending: lines of tests running at once
    // do not interleave.
    let rec = format!("{test}\t{why}\t{enable}\n");
    match std::fs::OpenOptions::new().create(true).append(true).open(&file) {
        Ok(mut f) => {
            let _ = f.write_all(rec.as_bytes());
        }
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "(cannot record the skip in {}: {e})", file.display());
        }
    }
}
