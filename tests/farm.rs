//! The Slurm farm backend (`make FARM=slurm`, tools/farm/slurm) and the stage flags under it.
//!
//! Without Slurm: `zonal-render --frames A..B --part P` slices joined by `--combine` equal a whole
//! run (images byte for byte, the same report hashes) and a bad set of parts is refused;
//! `--check` of zonal-render and zonal-formfactors says whether the output is current.
//!
//! With Slurm (one test function, so that two Slurms never run at once): a single-node Slurm on
//! localhost (its own munged, slurmctld and slurmd, config, key and state in a temporary folder,
//! free ports) runs cornell-fog (coarsened) through `make FARM=slurm`; the files equal a local
//! `make`'s byte for byte; a second `make FARM=slurm` submits nothing; a shard made to fail (a
//! folder in the way of its file) fails make, names the shard, and leaves no factors file; a
//! failed frame range leaves no report; the rerun redoes only what failed and again equals the
//! local run; make killed while its jobs wait cancels them. The daemons are stopped by their process ids, also when the test fails (Drop).

use crate::fixtures::{coarse_fog, shipped, write_pretty};
use crate::util::{bin, need, pretend_missing, read_json, root, run, run_ok, tempdir, Missing};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The elements (rows of the factors) in an ELEMENTS file.
fn elements_in(path: &Path) -> u64 {
    zonal_format::elements::read(path, None).unwrap().elements.element_count() as u64
}

/// cornell-fog, coarse (145 elements before the patch refinement, 226 after), a 24 x 24 camera and
/// the first 5 frames of dolly-60 at 24 x 24.
fn small_scene(dir: &Path, white: f64) {
    let mut v = coarse_fog(256, 24);
    v["materials"]["white"]["reflectance"] = serde_json::json!(white);
    let mut path = shipped("dolly-60");
    path["name"] = "dolly-5".into();
    path["frames"] = serde_json::Value::Array(path["frames"].as_array().unwrap()[..5].to_vec());
    for f in path["frames"].as_array_mut().unwrap() {
        f["width"] = 24.into();
        f["height"] = 24.into();
    }
    write_pretty(dir, "dolly-5.json", &path);
    v["camera_paths"] = serde_json::json!([{"name": "dolly-5", "file": "dolly-5.json"}]);
    write_pretty(dir, "scene.json", &v);
}

/// `make` in the repository with the tools already built, on `dir/scene.json` into `dir/OUT`:
/// (success, stdout, stderr).
fn make(dir: &Path, out: &str, extra: &[&str], slurm_conf: Option<&Path>) -> (bool, String, String) {
    let bin_dir = bin("zonal-voxelize").parent().unwrap().to_path_buf();
    let mut c = Command::new("make");
    c.current_dir(root()).arg("--no-print-directory").arg("NO_BUILD=1").arg(format!("BIN={}", bin_dir.display()));
    c.arg(format!("SCENE={}", dir.join("scene.json").display())).arg(format!("OUT={}", dir.join(out).display()));
    c.arg("STAGE_FLAGS=--quiet").args(extra);
    if let Some(conf) = slurm_conf {
        c.env("SLURM_CONF", conf);
    }
    let o = c.output().expect("make runs");
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn make_ok(dir: &Path, out: &str, extra: &[&str], slurm_conf: Option<&Path>) -> (String, String) {
    let (ok, stdout, stderr) = make(dir, out, extra, slurm_conf);
    assert!(ok, "make {extra:?} into {out} failed:\n{stdout}\n{stderr}");
    (stdout, stderr)
}

/// Every file under `dir` (relative paths, sorted), without the reports, the farm folder and the
/// outputs' lock files (they name the last holder's process id, not a result).
fn artifacts(dir: &Path) -> Vec<PathBuf> {
    fn walk(base: &Path, d: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                if p.file_name().unwrap() != "farm" {
                    walk(base, &p, out);
                }
            } else if !p.to_string_lossy().ends_with(".json") && !p.to_string_lossy().ends_with(".lock") {
                out.push(p.strip_prefix(base).unwrap().to_path_buf());
            }
        }
    }
    let mut v = vec![];
    walk(dir, dir, &mut v);
    v.sort();
    v
}

/// Asserts that `a` and `b` hold the same artifacts and images, byte for byte, among them
/// `required`; returns how many.
fn assert_same_files(a: &Path, b: &Path, required: &[&str]) -> usize {
    let (fa, fb) = (artifacts(a), artifacts(b));
    assert_eq!(fa, fb, "{} and {} hold other files", a.display(), b.display());
    for f in &fa {
        assert!(std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(), "{} differs between {} and {}", f.display(), a.display(), b.display());
    }
    for kind in required {
        assert!(fa.iter().any(|f| f.to_string_lossy() == *kind), "{kind} was not made: {fa:?}");
    }
    fa.len()
}

fn render_args<'a>(d: &'a str, out: &'a str) -> Vec<String> {
    ["--scene", &format!("{d}/scene.json"), "--elements", &format!("{out}/elements.zel"), "--solutions", out, "--images", &format!("{out}/images"), "--quiet"]
        .iter()
        .map(|s| s.to_string())
        .collect()
}

#[test]
fn frame_ranges_combine_into_the_whole_render() {
    let tmp = tempdir("frames");
    let d = tmp.path();
    small_scene(d, 0.725);
    // An ineffective setting, so that the reports carry a left_out entry of their own.
    let mut v = read_json(&d.join("scene.json"));
    v["discretisation"]["render"] = serde_json::json!({"edge_samples_per_axis": 1});
    std::fs::write(d.join("scene.json"), v.to_string()).unwrap();
    make_ok(d, "whole", &[], None);
    // The solve, then the same render in ranges (no previous report: every frame is rendered).
    let out = d.join("parts");
    std::fs::create_dir_all(&out).unwrap();
    for f in ["elements.zel", "elements.zel.report.json", "solution-R.zsol", "solution-G.zsol", "solution-B.zsol", "bake.zbk", "bake.zbk.report.json"] {
        std::fs::copy(d.join("whole").join(f), out.join(f)).unwrap();
    }
    let (ds, os) = (d.to_str().unwrap(), out.to_str().unwrap());
    let base = render_args(ds, os);
    let report = format!("{os}/images/render.report.json");
    let render = |extra: &[&str]| {
        let mut a: Vec<&str> = base.iter().map(|s| s.as_str()).collect();
        a.extend(["--report", &report]);
        a.extend(extra);
        run(d, "zonal-render", &a)
    };
    let check = render(&["--check"]);
    assert!(check.status.success());
    let check: serde_json::Value = serde_json::from_slice(&check.stdout).unwrap();
    assert_eq!(check, serde_json::json!({"up_to_date": false, "frames": 6}));
    let (p1, p2) = (format!("{os}/p0-4.json"), format!("{os}/p4-6.json"));
    for (r, p) in [("0..4", &p1), ("4..6", &p2)] {
        let o = render(&["--frames", r, "--part", p]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert!(!Path::new(&report).exists(), "a --frames run wrote the run's report");
    assert_eq!(read_json(Path::new(&p2))["frames_range"], serde_json::json!([4, 6]));
    // Refusals: a gap, an overlap, a range past the end, a part of other inputs.
    let o = render(&["--combine", &p1]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("frames 4..6 are in no part"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = render(&["--combine", &p1, &p2, &p1]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("overlap"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = render(&["--frames", "5..7", "--part", &p2]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("need A < B <= 6"), "{}", String::from_utf8_lossy(&o.stderr));
    let mut stale = read_json(Path::new(&p2));
    stale["input_hash"] = "0".repeat(64).into();
    let stale_path = format!("{os}/stale.json");
    std::fs::write(&stale_path, stale.to_string()).unwrap();
    let o = render(&["--combine", &p1, &stale_path]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("other inputs"), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!Path::new(&report).exists(), "a refused combine wrote the report");
    // The combine: the whole run's hashes, every frame's stats, and it is current for a whole run.
    let o = render(&["--combine", &p2, &p1]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (whole, joined) = (read_json(&d.join("whole/images/render.report.json")), read_json(Path::new(&report)));
    assert!(whole["left_out"].to_string().contains("edge_samples_per_axis"), "{}", whole["left_out"]);
    for k in ["input_hash", "frame_hashes", "frames", "frames_rendered", "pixels", "rays", "edge_pixels", "edge_pixels_full", "left_out"] {
        assert_eq!(whole[k], joined[k], "{k}");
    }
    assert_eq!(joined["frame_stats"].as_object().unwrap().len(), 6);
    assert_same_files(&d.join("whole/images"), &out.join("images"), &["main/0000.exr", "dolly-5/0004.exr", "dolly-5/0004.png"]);
    let o = render(&[]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("up to date"), "{}", String::from_utf8_lossy(&o.stderr));
    let check: serde_json::Value = serde_json::from_slice(&render(&["--check"]).stdout).unwrap();
    assert_eq!(check["up_to_date"], true);
    // zonal-formfactors --check: current for the whole run, not for a shard never made.
    let ff = |o: &str, extra: &[&str]| {
        let mut a = ["--scene", &format!("{ds}/scene.json"), "--elements", &format!("{os}/elements.zel"), "-o", o, "--check"].iter().map(|s| s.to_string()).collect::<Vec<_>>();
        a.extend(extra.iter().map(|s| s.to_string()));
        let o = run_ok(d, "zonal-formfactors", &a.iter().map(|s| s.as_str()).collect::<Vec<_>>());
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    let whole_ff = format!("{ds}/whole/factors.zff");
    assert_eq!(ff(&whole_ff, &[]), serde_json::json!({"up_to_date": true, "rows": elements_in(&out.join("elements.zel"))}));
    assert_eq!(ff(&whole_ff, &["--force"])["up_to_date"], false);
    assert_eq!(ff(&format!("{os}/shard.zff"), &["--rows", "0..10"])["up_to_date"], false);
    assert!(!out.join("shard.zff").exists(), "--check computed a shard");
}

/// A single-node Slurm on localhost; dropping it stops its daemons by their process ids.
struct Slurm {
    dir: PathBuf,
    conf: PathBuf,
    daemons: Vec<(&'static str, Child)>,
}

fn find_tool(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path).chain(["/usr/sbin", "/sbin", "/usr/bin"].map(PathBuf::from)).map(|d| d.join(name)).find(|p| p.is_file())
}

/// The Slurm test's daemons (munged, slurmctld, slurmd) when it can run here: the tools are
/// installed and we are root (it starts the daemons). `None` when the test is skipped (`util::need`).
fn slurm_tools() -> Option<[PathBuf; 3]> {
    let probe = || {
        let tools = ["munged", "slurmctld", "slurmd", "sbatch", "sinfo", "squeue", "scancel"];
        let missing: Vec<&str> = tools.into_iter().filter(|t| pretend_missing("slurm") || find_tool(t).is_none()).collect();
        let uid = Command::new("id").arg("-u").output().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string()).unwrap_or_default();
        if !missing.is_empty() {
            Err(Missing::setup(format!("{} not installed (Slurm and munge)", missing.join(", ")), "apt-get install -y --no-install-recommends slurm-wlm munge"))
        } else if uid != "0" {
            let what = format!("it starts slurmctld and slurmd, which needs root (uid is {uid:?})");
            Err(Missing { what, enable: "the tests as root".into() })
        } else {
            Ok(["munged", "slurmctld", "slurmd"].map(|t| find_tool(t).unwrap()))
        }
    };
    need(probe, "ZONAL_SKIP_SLURM")
}

/// SIGTERM to one process id (the shell's builtin `kill`: a kill binary may not be installed).
fn sigterm(pid: u32) {
    let _ = Command::new("sh").args(["-c", &format!("kill -TERM {pid}")]).status();
}

fn free_port() -> std::net::TcpListener {
    std::net::TcpListener::bind("127.0.0.1:0").expect("a free port")
}

impl Slurm {
    fn start(dir: &Path, [munged, slurmctld, slurmd]: [PathBuf; 3]) -> Slurm {
        use std::os::unix::fs::PermissionsExt;
        for d in ["munge", "state", "spool", "log"] {
            std::fs::create_dir_all(dir.join(d)).unwrap();
        }
        let mut key = vec![0u8; 1024];
        std::io::Read::read_exact(&mut std::fs::File::open("/dev/urandom").unwrap(), &mut key).unwrap();
        let key_path = dir.join("munge/munge.key");
        std::fs::write(&key_path, key).unwrap();
        std::fs::set_permissions(&key_path, std::fs::Permissions::from_mode(0o600)).unwrap();
        std::fs::set_permissions(dir.join("munge"), std::fs::Permissions::from_mode(0o700)).unwrap();
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").expect("hostname").trim().split('.').next().unwrap().to_string();
        let (l1, l2) = (free_port(), free_port());
        let (ctld_port, d_port) = (l1.local_addr().unwrap().port(), l2.local_addr().unwrap().port());
        drop((l1, l2));
        let p = |s: &str| dir.join(s).display().to_string();
        // MinJobAge=4 keeps `sbatch --wait` polling every 2 s (it waits up to MinJobAge/2);
        // config_overrides lets the node offer 8 CPUs so that every shard of the test starts at once.
        let conf = format!(
            "ClusterName=zonaltest\nSlurmctldHost={host}(127.0.0.1)\nSlurmctldPort={ctld_port}\nSlurmdPort={d_port}\n\
             SlurmUser=root\nSlurmdUser=root\nAuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket={}\n\
             StateSaveLocation={}\nSlurmdSpoolDir={}\nSlurmctldPidFile={}\nSlurmdPidFile={}\n\
             SlurmctldLogFile={}\nSlurmdLogFile={}\nProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
             JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\nJobCompType=jobcomp/none\n\
             SchedulerType=sched/backfill\nSelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\nReturnToService=2\n\
             MpiDefault=none\nSwitchType=switch/none\nMailProg=/bin/true\nMinJobAge=4\nSlurmdParameters=config_overrides\n\
             NodeName={host} NodeAddr=127.0.0.1 CPUs=8 RealMemory=1000 State=UNKNOWN\n\
             PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
            p("munge/munge.sock"),
            p("state"),
            p("spool"),
            p("slurmctld.pid"),
            p("slurmd.pid"),
            p("log/slurmctld.log"),
            p("log/slurmd.log"),
        );
        let conf_path = dir.join("slurm.conf");
        std::fs::write(&conf_path, conf).unwrap();
        let mut s = Slurm { dir: dir.to_path_buf(), conf: conf_path.clone(), daemons: vec![] };
        let spawn = |name: &'static str, exe: &Path, args: Vec<String>| -> (&'static str, Child) {
            let log = std::fs::File::create(dir.join(format!("log/{name}.out"))).unwrap();
            let child = Command::new(exe)
                .args(args)
                .env("SLURM_CONF", &conf_path)
                .stdin(Stdio::null())
                .stdout(log.try_clone().unwrap())
                .stderr(log)
                .spawn()
                .unwrap_or_else(|e| panic!("cannot start {}: {e}", exe.display()));
            (name, child)
        };
        s.daemons.push(spawn(
            "munged",
            &munged,
            vec!["-F".into(), "-f".into(), format!("--socket={}", p("munge/munge.sock")), format!("--key-file={}", key_path.display()), format!("--log-file={}", p("log/munged.log")), format!("--pid-file={}", p("munge/munged.pid")), format!("--seed-file={}", p("munge/seed"))],
        ));
        s.wait_for("munge socket", |s| s.dir.join("munge/munge.sock").exists());
        s.daemons.push(spawn("slurmctld", &slurmctld, vec!["-D".into(), "-f".into(), conf_path.display().to_string()]));
        s.daemons.push(spawn("slurmd", &slurmd, vec!["-D".into(), "-f".into(), conf_path.display().to_string()]));
        s.wait_for("the node to be idle", |s| {
            let o = Command::new(find_tool("sinfo").unwrap()).args(["-h", "-o", "%T"]).env("SLURM_CONF", &s.conf).output();
            o.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle")
        });
        s
    }

    /// Polls `ready` for up to 60 s; panics with the daemons' logs when a daemon exits or time runs out.
    fn wait_for(&mut self, what: &str, ready: impl Fn(&Slurm) -> bool) {
        let t = Instant::now();
        while !ready(self) {
            let dead: Vec<&str> = self.daemons.iter_mut().filter_map(|(n, c)| c.try_wait().ok().flatten().map(|_| *n)).collect();
            if !dead.is_empty() || t.elapsed() > Duration::from_secs(60) {
                panic!("Slurm did not come up (waiting for {what}; exited: {dead:?}):\n{}", self.logs());
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    fn logs(&self) -> String {
        ["munged.out", "slurmctld.out", "slurmd.out"].iter().map(|f| format!("--- {f}\n{}", std::fs::read_to_string(self.dir.join("log").join(f)).unwrap_or_default())).collect()
    }

    /// The job ids in the queue (pending or running).
    fn queue(&self) -> Vec<String> {
        let o = Command::new(find_tool("squeue").unwrap()).args(["-h", "-o", "%i"]).env("SLURM_CONF", &self.conf).output().expect("squeue runs");
        String::from_utf8_lossy(&o.stdout).split_whitespace().map(String::from).collect()
    }

    /// Jobs submitted so far (one controller log line per sbatch).
    fn submissions(&self) -> usize {
        std::fs::read_to_string(self.dir.join("log/slurmctld.log")).unwrap_or_default().matches("_slurm_rpc_submit_batch_job").count()
    }

    /// Stops the daemons in reverse order: SIGTERM by process id, SIGKILL after 10 s.
    fn stop(&mut self) -> Vec<&'static str> {
        let mut killed = vec![];
        while let Some((name, mut c)) = self.daemons.pop() {
            sigterm(c.id());
            let t = Instant::now();
            while c.try_wait().ok().flatten().is_none() && t.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(100));
            }
            if c.try_wait().ok().flatten().is_none() {
                let _ = c.kill();
                killed.push(name);
            }
            let _ = c.wait();
        }
        killed
    }
}

impl Drop for Slurm {
    fn drop(&mut self) {
        self.stop();
    }
}

#[test]
fn make_farm_slurm_equals_local_make() {
    let all = ["factors.zff", "solution-R.zsol", "solution-B.zsol", "images/main/0000.exr", "images/dolly-5/0004.png"];
    let Some(tools) = slurm_tools() else { return };
    let tmp = tempdir("farm");
    let d = tmp.path();
    small_scene(d, 0.725);
    make_ok(d, "local", &[], None);
    let mut slurm = Slurm::start(&d.join("slurm"), tools);
    let conf = slurm.conf.clone();
    let farm = ["FARM=slurm", "SHARDS=4", "FRAMES_PER_TASK=2"];

    // The farm run: 4 shards, the merge, 3 frame ranges; the same files as the local run.
    let t = Instant::now();
    let before = slurm.submissions();
    let (log, _) = make_ok(d, "farm", &farm, Some(&conf));
    assert!(log.contains("tools/farm/slurm formfactors") && log.contains("tools/farm/slurm render"), "{log}");
    assert_eq!(slurm.submissions() - before, 3, "expected the shard array, the merge and the frame array");
    let n = assert_same_files(&d.join("local"), &d.join("farm"), &all);
    let report = read_json(&d.join("farm/images/render.report.json"));
    let local = read_json(&d.join("local/images/render.report.json"));
    assert_eq!((&report["input_hash"], &report["frame_hashes"], report["combined_parts"].as_u64()), (&local["input_hash"], &local["frame_hashes"], Some(3)));
    eprintln!("farm run: {n} files identical to the local run in {:.1} s", t.elapsed().as_secs_f64());

    // Nothing stale: nothing runs, nothing is submitted (and the local path agrees).
    let (log, _) = make_ok(d, "farm", &farm, Some(&conf));
    let settled = |log: &str| log.lines().filter(|l| l.contains("zonal-")).all(|l| l.contains("/zonal-voxelize "));
    assert!(!log.contains("tools/farm") && settled(&log), "a second make FARM=slurm ran:\n{log}");
    let (log, _) = make_ok(d, "farm", &[], None);
    assert!(settled(&log), "the local make reran the farm's outputs:\n{log}");
    assert_eq!(slurm.submissions() - before, 3, "a second make FARM=slurm submitted jobs");

    // Make killed while its shards wait in the queue (--begin holds them): the jobs are cancelled.
    let before = slurm.submissions();
    let mut c = Command::new("make");
    c.current_dir(root()).args(["--no-print-directory", "NO_BUILD=1", "STAGE_FLAGS=--quiet", "SBATCH_ARRAY_FLAGS=--begin=now+600"]).args(farm);
    c.arg(format!("BIN={}", bin("zonal-voxelize").parent().unwrap().display()));
    c.arg(format!("SCENE={}", d.join("scene.json").display())).arg(format!("OUT={}", d.join("cancel").display()));
    // Output to a file, not a pipe: a farm script that outlived make must not hang the test.
    let log_path = d.join("cancel.log");
    let log = std::fs::File::create(&log_path).unwrap();
    let mut make_run = c.env("SLURM_CONF", &conf).stdout(log.try_clone().unwrap()).stderr(log).spawn().unwrap();
    slurm.wait_for("the shards and the merge in the queue", |s| s.queue().len() == 2);
    sigterm(make_run.id());
    let t_kill = Instant::now();
    let status = loop {
        if let Some(st) = make_run.try_wait().unwrap() {
            break st;
        }
        if t_kill.elapsed() > Duration::from_secs(30) {
            let _ = make_run.kill();
            panic!("make did not stop within 30 s of SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let out = std::fs::read_to_string(&log_path).unwrap();
    assert!(!status.success() && out.contains("interrupted: cancelled jobs"), "the farm script did not cancel its jobs:\n{out}");
    slurm.wait_for("the cancelled jobs to leave the queue", |s| s.queue().is_empty());
    assert_eq!(slurm.submissions() - before, 2);
    assert!(!d.join("cancel/factors.zff").exists());

    // A failed shard: make fails naming it, the merge never runs, no factors file.
    let rows = elements_in(&d.join("local/elements.zel"));
    let (a, b) = (rows / 4, 2 * rows / 4);
    let blocker = d.join(format!("fail/farm/shards/factors.rows-{a}-{b}.zff"));
    std::fs::create_dir_all(&blocker).unwrap();
    let before = slurm.submissions();
    let (ok, stdout, stderr) = make(d, "fail", &farm, Some(&conf));
    assert!(!ok, "make succeeded with a failed shard:\n{stdout}\n{stderr}");
    assert!(stderr.contains(&format!("shard 1 (rows {a}..{b})")) && stderr.contains("Is a directory") && stderr.contains("1 of 4 factor shards failed"), "{stderr}");
    assert!(!d.join("fail/factors.zff").exists(), "a merged factors file appeared although a shard failed");
    assert!(!stdout.contains("zonal-solve"), "make went on after the failed shard:\n{stdout}");
    assert_eq!(slurm.submissions() - before, 2, "expected the shard array and the merge");

    // Fixed; now a frame range fails (a folder in the way of frame 2's PNG): make fails naming
    // the range and writes no report; the shards that had succeeded were not computed again.
    std::fs::remove_dir(&blocker).unwrap();
    let png = d.join("fail/images/dolly-5/0001.png");
    std::fs::create_dir_all(&png).unwrap();
    let (ok, stdout, stderr) = make(d, "fail", &farm, Some(&conf));
    assert!(!ok, "make succeeded with a failed frame range:\n{stdout}\n{stderr}");
    assert!(stderr.contains("frames 2..4 (task 1 of job array") && stderr.contains("1 of 3 frame ranges failed"), "{stderr}");
    assert!(d.join("fail/factors.zff").exists() && !d.join("fail/images/render.report.json").exists());
    let shard0 = std::fs::read_to_string(d.join("fail/farm/logs/factors.shard-0.log")).unwrap();
    assert!(shard0.contains("up to date"), "shard 0 was computed again: {shard0}");

    // Fixed: the rerun finishes and equals the local run.
    std::fs::remove_dir(&png).unwrap();
    make_ok(d, "fail", &farm, Some(&conf));
    assert_same_files(&d.join("local"), &d.join("fail"), &all);

    // A colour change: the factors stay (checked, nothing submitted for them); the solve runs
    // here, the render on the farm, and it equals the local run again.
    small_scene(d, 0.5);
    let before = slurm.submissions();
    let (_, stderr) = make_ok(d, "farm", &farm, Some(&conf));
    assert!(stderr.contains("factors.zff is up to date (nothing submitted)"), "{stderr}");
    assert_eq!(slurm.submissions() - before, 1, "expected only the frame array");
    make_ok(d, "local", &[], None);
    assert_same_files(&d.join("local"), &d.join("farm"), &all);

    let killed = slurm.stop();
    assert!(killed.is_empty(), "{killed:?} did not stop on SIGTERM within 10 s");
    eprintln!("Slurm farm test: {:.1} s", t.elapsed().as_secs_f64());
}

/// What the farm's merge job relies on: `zonal-formfactors merge` refuses a missing shard file, a
/// gap in the rows and a truncated shard, and then writes no factors file.
#[test]
fn merge_refuses_missing_gapped_and_truncated_shards() {
    let tmp = tempdir("farm-merge");
    let d = tmp.path();
    small_scene(d, 0.725);
    run_ok(d, "zonal-voxelize", &["--scene", "scene.json", "-o", "elements.zel", "--quiet"]);
    let n = elements_in(&d.join("elements.zel"));
    for (r, file) in [("0..72".to_string(), "s0.zff"), (format!("72..{n}"), "s72.zff")] {
        run_ok(d, "zonal-formfactors", &["--scene", "scene.json", "--elements", "elements.zel", "-o", file, "--rows", &r, "--quiet"]);
    }
    let merge = |shards: &[&str]| {
        let mut a = vec!["merge", "-o", "factors.zff", "--quiet"];
        a.extend(shards);
        let o = run(d, "zonal-formfactors", &a);
        assert_eq!(o.status.code(), Some(2), "merge of {shards:?} did not fail");
        assert!(!d.join("factors.zff").exists(), "merge of {shards:?} wrote a factors file");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let e = merge(&["s0.zff", "missing.zff"]);
    assert!(e.contains("missing.zff"), "{e}");
    let e = merge(&["s0.zff"]);
    assert!(e.contains(&format!("rows 72..{n} are missing")), "{e}");
    let bytes = std::fs::read(d.join("s72.zff")).unwrap();
    std::fs::write(d.join("cut.zff"), &bytes[..bytes.len() / 2]).unwrap();
    let e = merge(&["s0.zff", "cut.zff"]);
    assert!(e.contains("cut.zff"), "{e}");
    // Both shards: the merge succeeds.
    run_ok(d, "zonal-formfactors", &["merge", "-o", "factors.zff", "s0.zff", "s72.zff", "--quiet"]);
}
