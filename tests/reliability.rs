//! Interrupted, concurrent and disk-full runs (docs/reliability.md).
//!
//! - Every stage is `SIGKILL`ed at each of its write events (the `ZONAL_TEST_KILL_AT` hook of
//!   `zonal_format::atomic`) and at delays spread over its measured uninterrupted duration
//!   until 20 have landed (a kill after the stage finished halves the delays that follow);
//!   then `make` runs: every artifact and image must be byte-identical to an uninterrupted run,
//!   every artifact must have its report, and no temporary file may stand in for an output.
//!   Two starting points: "fresh" (the outputs of the earlier stages only) and "revert" (a
//!   complete output; the killed run had a changed scene; the scene is changed back before
//!   `make`: nothing the killed run wrote may be taken as current).
//! - Two `make`s at once on one `OUT`; a stage waiting for a held lock; `ZONAL_NO_WAIT`.
//! - A full disk (a 4 MB tmpfs, mounted here as root).

use crate::util::{bin, need, pretend_missing, root, tempdir, Missing};
use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

/// The coarse cornell-fog: every stage well under a second; a 16 x 16 camera and a 1-frame path.
/// `change` edits one setting, for the "revert" runs.
fn scene(change: Option<&str>) -> serde_json::Value {
    let mut v = crate::fixtures::coarse_fog(1024, 16);
    v["discretisation"]["render"] = serde_json::json!({"edge_samples_per_axis": 2, "medium_samples": 2});
    v["camera_paths"] = serde_json::json!([{"name": "orbit", "file": "orbit.json"}]);
    match change {
        None => {}
        // Each changes only what the stage makes (its inputs stay valid for it).
        Some("zonal-voxelize") => v["media"][0]["kt"] = 2.0.into(),
        Some("zonal-formfactors") => v["discretisation"]["formfactors"]["seed"] = 7.into(),
        Some("zonal-solve") => v["discretisation"]["solve"] = serde_json::json!({"tolerance": 1e-4}),
        Some("zonal-bake") => v["discretisation"]["bake"] = serde_json::json!({"surface_samples": 16}),
        Some("zonal-render") => {
            v["discretisation"]["render"]["seed"] = 7.into();
            v["discretisation"]["render"]["png_exposure"] = 2.0.into();
        }
        Some(c) => panic!("{c}"),
    }
    v
}

fn write_scene(dir: &Path, change: Option<&str>) {
    crate::fixtures::write_pretty(dir, "scene.json", &scene(change));
    std::fs::write(
        dir.join("orbit.json"),
        r#"{"name": "orbit", "frames": [{"eye": [0.6, 0.5, 2.1], "look_at": [0.5, 0.5, 0.5], "vfov_deg": 40, "width": 16, "height": 16}]}"#,
    )
    .unwrap();
}

/// `make` in the repository with the tools already built, on `dir/scene.json` into `out`.
fn make(dir: &Path, out: &Path, quiet: bool) -> Command {
    let bin_dir = bin("zonal-voxelize").parent().unwrap().to_path_buf();
    let mut c = Command::new("make");
    c.current_dir(root()).arg("--no-print-directory").arg("NO_BUILD=1").arg(format!("BIN={}", bin_dir.display()));
    c.arg(format!("SCENE={}", dir.join("scene.json").display())).arg(format!("OUT={}", out.display()));
    if quiet {
        c.arg("STAGE_FLAGS=--quiet");
    }
    c.env_remove("ZONAL_TEST_KILL_AT").env_remove("ZONAL_NO_WAIT");
    c
}

fn make_ok(dir: &Path, out: &Path) -> Output {
    let o = make(dir, out, true).output().expect("make runs");
    assert!(o.status.success(), "make failed ({}):\n{}\n{}", o.status, String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    o
}

const STAGES: [&str; 5] = ["zonal-voxelize", "zonal-formfactors", "zonal-solve", "zonal-bake", "zonal-render"];

/// The stage's command line, as the Makefile has it (band R for the solve).
fn stage_command(stage: &str, dir: &Path, out: &Path) -> Command {
    let s = dir.join("scene.json");
    let p = |x: &str| out.join(x).display().to_string();
    let sc = s.display().to_string();
    let args: Vec<String> = match stage {
        "zonal-voxelize" => vec!["--scene".into(), sc, "-o".into(), p("elements.zel")],
        "zonal-formfactors" => vec!["--scene".into(), sc, "--elements".into(), p("elements.zel"), "-o".into(), p("factors.zff")],
        "zonal-solve" => vec!["--scene".into(), sc, "--elements".into(), p("elements.zel"), "--factors".into(), p("factors.zff"), "--band".into(), "R".into(), "-o".into(), p("solution-R.zsol")],
        "zonal-bake" => vec!["--scene".into(), sc, "--elements".into(), p("elements.zel"), "-o".into(), p("bake.zbk")],
        "zonal-render" => vec!["--scene".into(), sc, "--elements".into(), p("elements.zel"), "--solutions".into(), out.display().to_string(), "--images".into(), p("images"), "--report".into(), p("images/render.report.json")],
        _ => unreachable!(),
    };
    let mut c = Command::new(bin(stage));
    c.args(args).arg("--quiet").stdout(Stdio::null()).stderr(Stdio::piped()).env_remove("ZONAL_TEST_KILL_AT");
    c
}

/// Every file under `dir`, by relative path.
fn files(dir: &Path) -> BTreeMap<String, PathBuf> {
    fn walk(base: &Path, d: &Path, m: &mut BTreeMap<String, PathBuf>) {
        for e in std::fs::read_dir(d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, m);
            } else {
                m.insert(p.strip_prefix(base).unwrap().display().to_string(), p);
            }
        }
    }
    let mut m = BTreeMap::new();
    if dir.exists() {
        walk(dir, dir, &mut m);
    }
    m
}

fn is_report(rel: &str) -> bool {
    rel.ends_with(".report.json")
}
fn is_temporary(rel: &str) -> bool {
    Path::new(rel).file_name().unwrap().to_string_lossy().starts_with('.') && rel.ends_with(".tmp")
}

/// `out` against the uninterrupted `reference`: the same outputs, artifacts and images byte for
/// byte, every report present (the render report with the same hashes), no temporary file except
/// at most one per image folder (a killed render's frame; never read). Returns the first difference.
fn compare(out: &Path, reference: &Path) -> Result<(), String> {
    let (got, want) = (files(out), files(reference));
    let outputs = |m: &BTreeMap<String, PathBuf>| m.keys().filter(|k| !k.ends_with(".lock") && !is_temporary(k)).cloned().collect::<Vec<_>>();
    if outputs(&got) != outputs(&want) {
        return Err(format!("files differ: {:?} vs uninterrupted {:?}", outputs(&got), outputs(&want)));
    }
    for t in got.keys().filter(|k| is_temporary(k)) {
        if !t.starts_with("images/") || t.matches('/').count() != 2 {
            return Err(format!("temporary file {t} left beside an output whose stage reran"));
        }
    }
    for (rel, p) in &want {
        if rel.ends_with(".lock") || is_temporary(rel) {
            continue;
        }
        let (a, b) = (std::fs::read(&got[rel]).unwrap(), std::fs::read(p).unwrap());
        if is_report(rel) {
            let a: serde_json::Value = serde_json::from_slice(&a).map_err(|e| format!("{rel}: {e}"))?;
            let b: serde_json::Value = serde_json::from_slice(&b).unwrap();
            for k in ["input_hash", "frame_hashes", "frames"] {
                if a.get(k) != b.get(k) {
                    return Err(format!("{rel}: {k} differs"));
                }
            }
        } else if a != b {
            return Err(format!("{rel} differs from the uninterrupted run ({} vs {} bytes)", a.len(), b.len()));
        }
    }
    Ok(())
}

/// Copies `from` to `to` with the given modification time.
fn copy_at(from: &Path, to: &Path, t: SystemTime) {
    std::fs::create_dir_all(to.parent().unwrap()).unwrap();
    std::fs::copy(from, to).unwrap();
    std::fs::OpenOptions::new().append(true).open(to).unwrap().set_modified(t).unwrap();
}

/// Which stage made a reference output file.
fn stage_of(rel: &str) -> usize {
    if rel.starts_with("elements.zel") {
        0
    } else if rel.starts_with("factors.zff") {
        1
    } else if rel.starts_with("solution-") {
        2
    } else if rel.starts_with("bake.zbk") {
        3
    } else {
        4
    }
}

/// The uninterrupted run, shared by the tests of one process. It lives under Cargo's
/// `CARGO_TARGET_TMPDIR` (a static is never dropped, so a `TempDir` here was never removed):
/// each run starts it afresh, and `cargo clean` removes it.
fn reference() -> &'static Path {
    static R: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    R.get_or_init(|| {
        let t = Path::new(env!("CARGO_TARGET_TMPDIR")).join("reliability-reference");
        let _ = std::fs::remove_dir_all(&t);
        std::fs::create_dir_all(&t).expect("the reference run's directory");
        write_scene(&t, None);
        make_ok(&t, &t.join("out"));
        // Deterministic: a second uninterrupted run gives the same bytes.
        make_ok(&t, &t.join("out2"));
        compare(&t.join("out2"), &t.join("out")).unwrap_or_else(|e| panic!("two uninterrupted runs differ: {e}"));
        t
    })
}

/// Sets up `dir` for killing stage `s`: the scene, and in `dir/out` the reference outputs of the
/// earlier stages ("fresh") or of every stage ("revert", with the scene changed for stage `s`).
/// Times: scene files an hour ago, outputs in pipeline order after it (Make takes them as current).
fn prepare(dir: &Path, s: usize, revert: bool) {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
    write_scene(dir, if revert { Some(STAGES[s]) } else { None });
    let hour_ago = SystemTime::now() - Duration::from_secs(3600);
    for f in ["scene.json", "orbit.json"] {
        std::fs::OpenOptions::new().append(true).open(dir.join(f)).unwrap().set_modified(hour_ago).unwrap();
    }
    let r = reference().join("out");
    for (rel, p) in files(&r) {
        let k = stage_of(&rel);
        if (k < s || revert) && !rel.ends_with(".lock") {
            copy_at(&p, &dir.join("out").join(&rel), hour_ago + Duration::from_secs(60 * (k as u64 + 1)));
        }
    }
}

/// After the killed run: the scene as it should be (a new time, as an edit gives), `make`, compare.
fn finish(dir: &Path, s: usize, revert: bool, what: &str) {
    if revert {
        // An edit after the killed run, later than its last write on the filesystem's clock.
        std::thread::sleep(Duration::from_millis(20));
        write_scene(dir, None);
    }
    let o = make(dir, &dir.join("out"), true).output().unwrap();
    assert!(o.status.success(), "{} killed {what}: the next make failed:\n{}", STAGES[s], String::from_utf8_lossy(&o.stderr));
    if let Err(e) = compare(&dir.join("out"), &reference().join("out")) {
        panic!("{} killed {what} ({}): after make, {e}", STAGES[s], if revert { "revert" } else { "fresh" });
    }
}

/// Kills stage `s` at each of its write events, then at delays over its duration until 20 have
/// landed; returns (write events, kills that landed).
fn kill_stage(s: usize) -> (u32, u32) {
    let tmp = tempdir(&format!("reliability-kill-{s}"));
    let dir = tmp.path().join("run");
    let t0 = Instant::now();
    // Every write event, alternately fresh and revert.
    let mut events = 0;
    let mut landed = 0;
    for n in 1.. {
        assert!(n < 500, "{}: no end to its write events", STAGES[s]);
        let revert = n % 2 == 1;
        prepare(&dir, s, revert);
        let o = stage_command(STAGES[s], &dir, &dir.join("out")).env("ZONAL_TEST_KILL_AT", n.to_string()).output().unwrap();
        if o.status.signal() == Some(9) {
            events = n;
            landed += 1;
            finish(&dir, s, revert, &format!("at write event {n}"));
        } else {
            assert!(o.status.success(), "{} with ZONAL_TEST_KILL_AT={n}: {}", STAGES[s], String::from_utf8_lossy(&o.stderr));
            break;
        }
    }
    assert!(events >= 5, "{}: only {events} write events", STAGES[s]);
    // Its uninterrupted duration from a fresh start (the shortest of three).
    let mut duration = Duration::MAX;
    for _ in 0..3 {
        prepare(&dir, s, false);
        let t = Instant::now();
        let o = stage_command(STAGES[s], &dir, &dir.join("out")).output().unwrap();
        duration = duration.min(t.elapsed());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    // Delays spread over it, alternately fresh and revert, until 20 kills have landed. A kill that
    // comes after the stage has finished does not land (on a loaded machine the sleep overshoots
    // and the shortest of three is optimistic): that run is still checked, and the delays that
    // follow are halved, so that a busy machine cannot leave the stage's middle untested.
    let (mut delays, mut scale) = (0u32, 1.0f64);
    let mut attempts = 0u32;
    while delays < 20 {
        attempts += 1;
        assert!(attempts <= 80, "{}: only {delays} of 80 delayed kills landed (the last delay {:.2} ms)", STAGES[s], duration.as_secs_f64() * scale * 1e3);
        let revert = attempts % 2 == 0;
        prepare(&dir, s, revert);
        let delay = duration.mul_f64(scale * (delays as f64 + 0.5) / 20.0);
        let mut child = stage_command(STAGES[s], &dir, &dir.join("out")).stderr(Stdio::null()).spawn().unwrap();
        std::thread::sleep(delay);
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
        }
        // Landed only if it died of the kill (not if it had just finished).
        if child.wait().unwrap().signal() == Some(9) {
            delays += 1;
        } else {
            scale *= 0.5;
        }
        finish(&dir, s, revert, &format!("after {:.1} ms", delay.as_secs_f64() * 1e3));
    }
    let landed = landed + delays;
    eprintln!(
        "[reliability] {}: {events} write events + 20 delayed kills ({attempts} tries) over {:.0} ms: {landed} kills landed, all remade identically ({:.1} s)",
        STAGES[s],
        duration.as_secs_f64() * 1e3,
        t0.elapsed().as_secs_f64()
    );
    (events, landed)
}

#[test]
fn a_killed_voxelize_is_remade_identically() {
    let (_, landed) = kill_stage(0);
    assert!(landed >= 20, "only {landed} kills landed");
}

#[test]
fn a_killed_formfactors_is_remade_identically() {
    let (_, landed) = kill_stage(1);
    assert!(landed >= 20, "only {landed} kills landed");
}

#[test]
fn a_killed_solve_is_remade_identically() {
    let (_, landed) = kill_stage(2);
    assert!(landed >= 20, "only {landed} kills landed");
}

#[test]
fn a_killed_bake_is_remade_identically() {
    let (_, landed) = kill_stage(3);
    assert!(landed >= 20, "only {landed} kills landed");
}

#[test]
fn a_killed_render_is_remade_identically() {
    let (_, landed) = kill_stage(4);
    assert!(landed >= 20, "only {landed} kills landed");
}

/// Two `make`s at once on one OUT: both succeed, the result is a single run's, and one of them
/// said it was waiting for a lock (the factors take about half a second here, so the two overlap).
#[test]
fn two_makes_at_once_give_one_result() {
    let tmp = tempdir("reliability-concurrent");
    let slow = |dir: &Path| {
        write_scene(dir, None);
        let mut v = scene(None);
        v["discretisation"]["formfactors"]["rays_per_element"] = 8192.into();
        std::fs::write(dir.join("scene.json"), serde_json::to_string_pretty(&v).unwrap()).unwrap();
    };
    let single = tmp.path().join("single");
    std::fs::create_dir_all(&single).unwrap();
    slow(&single);
    make_ok(&single, &single.join("out"));
    let d = &tmp.path().join("two");
    std::fs::create_dir_all(d).unwrap();
    slow(d);
    let out = d.join("out");
    let spawn = || make(d, &out, false).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let (a, b) = (spawn(), spawn());
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let err = |o: &Output| String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(a.status.success() && b.status.success(), "make A ({}):\n{}\nmake B ({}):\n{}", a.status, err(&a), b.status, err(&b));
    compare(&out, &single.join("out")).unwrap_or_else(|e| panic!("{e}"));
    let waited: Vec<&str> = err(&a).lines().chain(err(&b).lines()).filter(|l| l.starts_with("[info] waiting for ")).map(|_| "").collect();
    assert!(!waited.is_empty(), "neither make waited for a lock:\nA:\n{}\nB:\n{}", err(&a), err(&b));
}

/// A stage whose output lock is held waits, saying for which lock and which pid, and finishes
/// once it is released; with ZONAL_NO_WAIT=1 it refuses at once (exit 2), naming the holder.
#[test]
fn a_held_lock_is_waited_for_or_refused() {
    let tmp = tempdir("reliability-lock");
    let d = tmp.path();
    write_scene(d, None);
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let lock = out.join("elements.zel.lock");
    let mut f = std::fs::OpenOptions::new().create(true).truncate(true).read(true).write(true).open(&lock).unwrap();
    f.lock().unwrap();
    use std::io::Write;
    write!(f, "pid {} (the test)", std::process::id()).unwrap();

    let o = stage_command("zonal-voxelize", d, &out).env("ZONAL_NO_WAIT", "1").output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(e.contains(&format!("is being made by pid {} (the test)", std::process::id())), "{e}");
    assert!(e.contains("ZONAL_NO_WAIT") && e.contains("elements.zel"), "{e}");
    assert!(!out.join("elements.zel").exists());

    // Without --quiet, to see the [info] line.
    let mut child = Command::new(bin("zonal-voxelize"))
        .arg("--scene")
        .arg(d.join("scene.json"))
        .arg("-o")
        .arg(out.join("elements.zel"))
        .env_remove("ZONAL_NO_WAIT")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for l in std::io::BufReader::new(stderr).lines() {
            let _ = tx.send(l.unwrap_or_default());
        }
    });
    let line = rx.recv_timeout(Duration::from_secs(20)).expect("zonal-voxelize said nothing while the lock was held");
    assert_eq!(line, format!("[info] waiting for {}: held by pid {} (the test)", lock.display(), std::process::id()));
    std::thread::sleep(Duration::from_millis(300));
    assert!(child.try_wait().unwrap().is_none(), "zonal-voxelize did not wait for the lock");
    assert!(!out.join("elements.zel").exists());
    drop(f);
    let st = child.wait().unwrap();
    assert!(st.success());
    assert_eq!(std::fs::read(out.join("elements.zel")).unwrap(), std::fs::read(reference().join("out/elements.zel")).unwrap());
    assert_eq!(std::fs::read_to_string(&lock).unwrap(), format!("pid {} (zonal-voxelize)", child.id()));
}

/// A tmpfs mounted for the test, unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Result<Tmpfs, String> {
        std::fs::create_dir_all(dir).unwrap();
        let o = Command::new("mount").args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"]).arg(dir).output().map_err(|e| format!("cannot run mount: {e}"))?;
        if !o.status.success() {
            return Err(String::from_utf8_lossy(&o.stderr).trim().to_string());
        }
        Ok(Tmpfs(dir.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let ok = Command::new("umount").arg(&self.0).status().map(|s| s.success()).unwrap_or(false);
        if !ok {
            let _ = Command::new("umount").arg("-l").arg(&self.0).status();
        }
    }
}

/// A disk that fills up: the factors of a finer scene do not fit in a 4 MB tmpfs. The stage says
/// so in one line naming the file (exit 2), leaves no temporary file, and the previous factors
/// stay byte for byte and current (the old scene finds them up to date).
#[test]
fn a_full_disk_is_said_and_leaves_the_previous_artifact() {
    let tmp = tempdir("reliability-disk");
    let d = tmp.path();
    let coarse = |dir: &Path, patch: f64| {
        write_scene(dir, None);
        let mut v = scene(None);
        v["discretisation"]["patch_size"] = patch.into();
        v["discretisation"]["formfactors"]["rays_per_element"] = 256.into();
        std::fs::write(dir.join("scene.json"), serde_json::to_string_pretty(&v).unwrap()).unwrap();
    };
    let out = d.join("out");
    // A missing `mount` is installed by `make setup`; a refused mount needs root (and, in a
    // container, CAP_SYS_ADMIN), which no install gives.
    let which = |t: &str| std::env::var_os("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(t).is_file()));
    let mount = || {
        if pretend_missing("tmpfs") || !which("mount") || !which("umount") {
            return Err(Missing::setup("mount or umount is not installed", "apt-get install -y mount"));
        }
        let why = |e| format!("cannot mount a 4 MB tmpfs on {} ({e}): it needs root and CAP_SYS_ADMIN", out.display());
        Tmpfs::mount(&out, "4m").map_err(|e| Missing { what: why(e), enable: "the tests as root, outside an unprivileged container".into() })
    };
    let Some(_fs) = need(mount, "ZONAL_SKIP_TMPFS") else { return };
    coarse(d, 0.25);
    make_ok(d, &out);
    let factors = std::fs::read(out.join("factors.zff")).unwrap();
    let report = std::fs::read(out.join("factors.zff.report.json")).unwrap();

    // Finer patches: about 1200 elements, 5.8 MB of factors.
    std::thread::sleep(Duration::from_millis(20));
    coarse(d, 0.07);
    let o = make(d, &out, true).output().unwrap();
    assert!(!o.status.success());
    let o = stage_command("zonal-formfactors", d, &out).output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(e.starts_with(&format!("zonal-formfactors: error: {}: cannot write: the disk is full", out.join("factors.zff").display())), "{e}");
    assert!(e.contains("OUT=") && !e.contains("panicked"), "{e}");
    let left: Vec<String> = files(&out).into_keys().filter(|k| is_temporary(k)).collect();
    assert!(left.is_empty(), "temporary files left on the full disk: {left:?}");
    assert_eq!(std::fs::read(out.join("factors.zff")).unwrap(), factors, "the previous factors changed");
    assert_eq!(std::fs::read(out.join("factors.zff.report.json")).unwrap(), report, "the previous report changed");

    // Back to the scene that fits: the factors are current as they were.
    coarse(d, 0.25);
    let o = make_ok(d, &out);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains(&format!("zonal-formfactors: {} is up to date", out.join("factors.zff").display())), "{e}");
    assert_eq!(std::fs::read(out.join("factors.zff")).unwrap(), factors);
}
