//! Atomic file replacement: write beside the target, then rename over it.
//!
//! A crash, a `SIGKILL` or an error midway leaves the previous file (or none) in place, never a
//! half-written one that Make or the next stage could take as current. The temporary file is
//! `.<name>.XXXXXX.tmp` in the target's directory (hidden, never read by anything); a killed
//! process leaves it behind and the next run of the stage removes it ([`crate::lock`]).
//!
//! **Artifacts and their report** ([`write_artifact_atomic`], [`commit`]): an artifact is the
//! file Make takes as the target, and it is current only together with its report
//! (`<artifact>.report.json`, [`crate::current::is_current`]). The protocol, in order:
//! 1. the new artifact is written to a temporary file and synced (a full disk fails here, and
//!    nothing has changed);
//! 2. its modification time is set to the Unix epoch, so that Make takes it as older than any
//!    input (uncommitted);
//! 3. the old report is removed (it describes the old artifact);
//! 4. the temporary file is renamed onto the artifact, and the directory synced;
//! 5. the stage writes the new report (atomically), then [`commit`] sets the artifact's time to
//!    the report's. Only then does Make take it as current.
//!
//! Killed anywhere in between, the next `make` reruns the stage (the artifact is missing, old or
//! stamped 1970) and the stage rebuilds (the old artifact's hash is stale, or the report is
//! missing), or, killed between 5's two steps, finds both files current and only refreshes the time.
//!
//! **Test hook** (inert unless set): `ZONAL_TEST_KILL_AT=N` makes the process `SIGKILL` itself at
//! the N-th write event (1-based, counted over the process: a temporary file created, filled,
//! synced, an old report removed, a rename done, an artifact committed). `tests/reliability.rs`
//! kills every stage at each of its events.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

/// Writes a file atomically: `fill` writes the content into a temporary file in the target's
/// directory, which is then flushed, synced and renamed onto `path`. On error the temporary file
/// is removed and `path` is untouched. A full disk gives an error saying so
/// ([`std::io::ErrorKind::StorageFull`]); the caller adds the path.
pub fn write_atomic(path: &Path, fill: impl FnOnce(&mut std::io::BufWriter<&mut std::fs::File>) -> std::io::Result<()>) -> std::io::Result<()> {
    let tmp = stage(path, fill).map_err(explain)?;
    tmp.persist(path).map_err(|e| explain(e.error))?;
    kill_point("renamed", path);
    sync_dir(path);
    Ok(())
}

/// Writes `bytes` to `path` atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic(path, |w| w.write_all(bytes))
}

/// Writes an artifact atomically but uncommitted (steps 1 to 4 of the module's protocol): the
/// old report is removed and the new file has the epoch as its time until [`commit`].
pub fn write_artifact_atomic(path: &Path, fill: impl FnOnce(&mut std::io::BufWriter<&mut std::fs::File>) -> std::io::Result<()>) -> std::io::Result<()> {
    let tmp = stage(path, fill).map_err(explain)?;
    tmp.as_file().set_modified(std::time::UNIX_EPOCH)?;
    let report = crate::report::report_path(path);
    match std::fs::remove_file(&report) {
        Ok(()) => kill_point("old report removed", &report),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(std::io::Error::new(e.kind(), format!("cannot remove the old report {}: {e}", report.display()))),
    }
    tmp.persist(path).map_err(|e| explain(e.error))?;
    kill_point("renamed", path);
    sync_dir(path);
    Ok(())
}

/// Commits an artifact written by [`write_artifact_atomic`] once its report is written: sets its
/// modification time to the report's (the filesystem's clock, as any write gives, rather than
/// the finer system clock that runs ahead of it), so that Make takes it as current. Nothing
/// happens when `artifact` does not exist.
pub fn commit(artifact: &Path) -> std::io::Result<()> {
    match std::fs::OpenOptions::new().append(true).open(artifact) {
        Ok(f) => {
            let t = std::fs::metadata(crate::report::report_path(artifact)).and_then(|m| m.modified()).unwrap_or_else(|_| std::time::SystemTime::now());
            f.set_modified(t)?;
            kill_point("committed", artifact);
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

/// Removes `path`; a missing file is no error.
pub fn remove_file_if_exists(path: &Path) -> std::io::Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// The temporary file of `path`, filled, flushed and synced.
fn stage(path: &Path, fill: impl FnOnce(&mut std::io::BufWriter<&mut std::fs::File>) -> std::io::Result<()>) -> std::io::Result<tempfile::NamedTempFile> {
    let dir = dir_of(path);
    std::fs::create_dir_all(&dir)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let prefix = temporary_prefix(&name);
    let mut b = tempfile::Builder::new();
    b.prefix(&prefix).suffix(TEMPORARY_SUFFIX);
    // Outputs get the permissions of any new file (0666 less the umask, e.g. 0644), not
    // tempfile's private 0600: other users of a shared farm folder must read the images.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        b.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = b.tempfile_in(&dir)?;
    kill_point("temporary created", tmp.path());
    {
        let mut w = std::io::BufWriter::with_capacity(1 << 20, tmp.as_file_mut());
        fill(&mut w)?;
        w.flush()?;
    }
    kill_point("temporary filled", tmp.path());
    tmp.as_file().sync_all()?;
    kill_point("temporary synced", tmp.path());
    Ok(tmp)
}

/// The prefix of the temporary files of a file named `name` (and of its report and other files
/// named `<name>.*`): `.<name>.`.
pub fn temporary_prefix(name: &str) -> String {
    format!(".{name}.")
}

/// The suffix of every temporary file.
pub const TEMPORARY_SUFFIX: &str = ".tmp";

fn dir_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Syncs the directory holding `path` so that a rename survives a power loss (best effort: not
/// every filesystem syncs directories).
fn sync_dir(path: &Path) {
    if let Ok(d) = std::fs::File::open(dir_of(path)) {
        let _ = d.sync_all();
    }
}

/// True when `e` says the filesystem (or the user's quota) is full.
pub fn is_disk_full(e: &std::io::Error) -> bool {
    // ENOSPC 28, EDQUOT 122 on Linux.
    e.kind() == std::io::ErrorKind::StorageFull || e.kind() == std::io::ErrorKind::QuotaExceeded || matches!(e.raw_os_error(), Some(28) | Some(122))
}

/// A full disk says so and what to do; other errors pass unchanged.
fn explain(e: std::io::Error) -> std::io::Error {
    if is_disk_full(&e) {
        std::io::Error::new(
            std::io::ErrorKind::StorageFull,
            format!("cannot write: the disk is full ({e}); free space on that filesystem or write the output elsewhere{}; the previous file, if any, is unchanged", crate::hints::elsewhere()),
        )
    } else {
        e
    }
}

/// The `ZONAL_TEST_KILL_AT` hook: `SIGKILL`s this process at the N-th event (inert unless set).
fn kill_point(what: &str, path: &Path) {
    static AT: OnceLock<Option<u64>> = OnceLock::new();
    static COUNT: AtomicU64 = AtomicU64::new(0);
    let Some(at) = *AT.get_or_init(|| std::env::var("ZONAL_TEST_KILL_AT").ok().and_then(|s| s.trim().parse().ok())) else { return };
    let n = COUNT.fetch_add(1, Ordering::SeqCst) + 1;
    if n == at {
        eprintln!("[test] ZONAL_TEST_KILL_AT={at}: killing pid {} after: {what} ({})", std::process::id(), path.display());
        // A real SIGKILL (the shell's own kill: no procps needed): no destructor runs, so the
        // temporary files stay as a crash leaves them.
        let _ = std::process::Command::new("sh").arg("-c").arg(format!("kill -9 {}", std::process::id())).status();
        loop {
            std::thread::sleep(std::time::Duration::from_secs(1));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.bin");
        write_bytes_atomic(&p, b"old").unwrap();
        let r = write_atomic(&p, |w| {
            w.write_all(b"new but")?;
            Err(std::io::Error::other("fail midway"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn an_artifact_is_uncommitted_until_commit() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.zel");
        let rep = crate::report::report_path(&p);
        std::fs::write(&rep, b"old report").unwrap();
        write_artifact_atomic(&p, |w| w.write_all(b"artifact")).unwrap();
        assert!(!rep.exists(), "the old report must go before the new artifact is in place");
        assert_eq!(std::fs::metadata(&p).unwrap().modified().unwrap(), std::time::UNIX_EPOCH);
        write_bytes_atomic(&rep, b"new report").unwrap();
        commit(&p).unwrap();
        assert_eq!(std::fs::metadata(&p).unwrap().modified().unwrap(), std::fs::metadata(&rep).unwrap().modified().unwrap());
        commit(&dir.path().join("missing")).unwrap();
    }

    #[test]
    fn a_full_disk_says_so() {
        let e = explain(std::io::Error::from_raw_os_error(28));
        assert_eq!(e.kind(), std::io::ErrorKind::StorageFull);
        assert!(e.to_string().contains("the disk is full"), "{e}");
        let e = explain(std::io::Error::other("x"));
        assert_eq!(e.to_string(), "x");
    }

    #[cfg(unix)]
    #[test]
    fn outputs_are_readable_by_others_as_the_umask_allows() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.bin");
        write_bytes_atomic(&p, b"abc").unwrap();
        let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
        // 0666 less the process's umask (read without changing it: from /proc where there is one).
        let umask = std::fs::read_to_string("/proc/self/status").ok().and_then(|t| t.lines().find_map(|l| l.strip_prefix("Umask:").map(|u| u32::from_str_radix(u.trim(), 8).unwrap())));
        if let Some(u) = umask {
            assert_eq!(mode, 0o666 & !u, "mode {mode:o}, umask {u:o}");
        }
        assert_ne!(mode & 0o044, 0, "mode {mode:o}: not readable by group or others");
    }

}
