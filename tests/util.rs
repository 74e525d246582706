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
