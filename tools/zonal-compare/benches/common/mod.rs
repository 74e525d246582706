//! What the zonal-compare benches share.
use anyhow::{Context, Result};
use std::path::PathBuf;

/// A fresh folder under the system's temp folder, removed when dropped.
pub struct TempDir(pub PathBuf);

impl TempDir {
    /// `zonal-bench-TAG-PID-NANOS` under the temp folder.
    pub fn new(tag: &str) -> Result<TempDir> {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH)?.subsec_nanos();
        let d = std::env::temp_dir().join(format!("zonal-bench-{tag}-{}-{nanos}", std::process::id()));
        std::fs::create_dir(&d).with_context(|| format!("{}: cannot create", d.display()))?;
        Ok(TempDir(d))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
