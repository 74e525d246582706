//! Issue 11's N log N check of the hierarchical exchange, on the real tools: one scene with a
//! medium at three zone sizes (patch size scaled with it), `exchange: "hierarchical"` forced,
//! through zonal-voxelize, zonal-formfactors and zonal-solve (one band). From the reports: N
//! (patches + zones), the factors stage's `seconds` and `max_rss_bytes`, `factors_bytes`,
//! `blocks` and `member_entries`, the solve's `seconds` and `max_rss_bytes`. Each quantity y is
//! fitted as `log y = a + p log N` by least squares over the sizes, and its exponent p is printed
//! next to the exponent N log N itself has over the same N (`p_nlogn`, the slope of
//! `log(N log N)` against `log N` fitted the same way): `PASS` when `p <= p_nlogn + 0.05`, else
//! `over`. Steps per ray and seconds per element are also fitted as `a + b ln N` (a line there
//! is N log N, whatever the sign of `a`; printed with its largest residual, unjudged). The parts
//! those are made of (the estimate's and the tree's seconds, DDA steps per ray, blocks and member
//! entries apart, the factors stage's CPU seconds, which another job on
//! the machine disturbs less than wall time) are fitted too, unjudged. Prints one table, one
//! JSON line per size and one per fitted quantity; asserts nothing (a benchmark, not a test).
//!
//! Run: `make bench`, or with the tools built (`cargo build --release --workspace --bins`)
//! `ZONAL_BIN_DIR=$PWD/target/release cargo bench -p zonal-formfactors --bench hierarchy_scaling`.
//! Environment (or arguments after `--`: the scene, then the sizes):
//! - `ZONAL_BIN_DIR`: the tools' folder (default `target/release` of the workspace).
//! - `ZONAL_BENCH_SCENE`: the scene file (default `scenes/cornell-fog.json`; relative paths are
//!   taken from the workspace root). Its data files are found relative to its own folder.
//! - `ZONAL_BENCH_SIZES`: zone sizes (m), comma-separated, at least two (default: the scene's
//!   zone size times 1, 1/sqrt 2 and 1/2, N up by 8; for cornell-fog 0.05, 0.0354, 0.025, N 10,016
//!   to 72,064, 3.5 min and 4 GB on 2 cores; below that the near field still fills much of the
//!   room and the counts grow faster, `0.1,0.0707,0.05` in 15 s shows it). The patch size is the
//!   scene's times the same ratio. E.g. `ZONAL_BENCH_SCENE=scenes/blender-smoke-128.json
//!   ZONAL_BENCH_SIZES=0.0625,0.03125,0.015625` (patches 1, 0.5, 0.25 m).
//! - `ZONAL_BENCH_BAND`: the band solved (default the scene's first).
//! - `ZONAL_BENCH_RUNS`: runs of the factors and solve stages per size (default 1); times are
//!   the median, peak RSS the largest. The runs go round the sizes (every size's first run, then
//!   every size's second), so that a drift of the machine's speed falls on all sizes alike.
use anyhow::{bail, ensure, Context, Result};
use serde::de::DeserializeOwned;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;
use zonal_format::reports::{FormFactorsReport, SolveReport, StageReport};

/// An exponent this much above N log N's is `over`.
const SLACK: f64 = 0.05;

use zonal_cli::Tools;

/// A path as a command-line argument.
fn p(x: &Path) -> Result<&str> {
    zonal_cli::path_arg(x)
}

fn read_report<T: DeserializeOwned>(artifact: &Path) -> Result<StageReport<T>> {
    let f = PathBuf::from(format!("{}.report.json", artifact.display()));
    let text = std::fs::read_to_string(&f).with_context(|| format!("{}: cannot read", f.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not the expected report", f.display()))
}

/// CPU seconds (user + system) of this process's waited-for children so far, from
/// `/proc/self/stat` (clock ticks of 1/100 s, Linux's `USER_HZ`); NaN where it cannot be read.
/// Less sensitive than wall time to other work on a shared machine.
fn children_cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return f64::NAN };
    // Fields after the command's closing parenthesis: state is field 3, cutime 16, cstime 17.
    let Some((_, rest)) = stat.rsplit_once(')') else { return f64::NAN };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(f64::NAN);
    (tick(13) + tick(14)) / 100.0
}


/// `x` rounded to 4 significant digits (null if not finite).
fn r4(x: f64) -> Value {
    json!(zonal_cli::round4(x))
}

fn line(kind: &str, scene: &str, mut v: Value) {
    let mut o = serde_json::Map::new();
    o.insert("bench".into(), json!("hierarchy_scaling"));
    o.insert("line".into(), json!(kind));
    o.insert("scene".into(), json!(scene));
    if let Value::Object(fields) = &mut v {
        o.append(fields);
    }
    println!("{}", Value::Object(o));
}

/// The least-squares slope of `y` against `x`.
fn slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    sxy / sxx
}

/// The least-squares `y = a + b ln n`: `(a, b, the largest |residual| / y)`. A cost of
/// `N (a + b ln N)` is O(N log N) whatever the sign of `a`, yet with `a < 0` its power-law fit over
/// a decade of N reads above N log N's own (`p_nlogn`); this fit tells the two apart.
fn log_law(n: &[f64], y: &[f64]) -> (f64, f64, f64) {
    let lx: Vec<f64> = n.iter().map(|v| v.ln()).collect();
    let b = slope(&lx, y);
    let k = n.len() as f64;
    let a = (y.iter().sum::<f64>() - b * lx.iter().sum::<f64>()) / k;
    let worst = lx.iter().zip(y).map(|(x, v)| ((a + b * x - v) / v).abs()).fold(0.0, f64::max);
    (a, b, worst)
}

/// The exponent p of `log y = a + p log n`, least squares (NaN where a y is not positive).
fn exponent(n: &[f64], y: &[f64]) -> f64 {
    if y.iter().any(|&v| !(v > 0.0 && v.is_finite())) {
        return f64::NAN;
    }
    let lx: Vec<f64> = n.iter().map(|v| v.ln()).collect();
    let ly: Vec<f64> = y.iter().map(|v| v.ln()).collect();
    slope(&lx, &ly)
}

/// A scene path as given: relative paths from the workspace root.
fn scene_path(root: &Path, s: &str) -> PathBuf {
    let q = Path::new(s);
    if q.is_absolute() {
        q.to_path_buf()
    } else {
        root.join(q)
    }
}

/// The scene's data files (surfaces, media, camera paths) made absolute against `dir`.
fn absolute_files(scene: &mut Value, dir: &Path) {
    for key in ["surfaces", "media", "camera_paths"] {
        // `get_mut`: indexing a missing key would insert a null the scene parser refuses.
        for it in scene.get_mut(key).and_then(Value::as_array_mut).into_iter().flatten() {
            if let Some(Value::String(f)) = it.get_mut("file") {
                if Path::new(f.as_str()).is_relative() {
                    *f = dir.join(f.as_str()).to_string_lossy().into_owned();
                }
            }
        }
    }
}

/// One size's measurements.
struct Size {
    zone: f64,
    patch: f64,
    n: u64,
    patches: u64,
    zones: u64,
    ff_s: f64,
    ff_wall_s: f64,
    ff_cpu_s: f64,
    ff_rss: f64,
    estimate_s: f64,
    build_s: f64,
    rays: u64,
    grid_steps: u64,
    factors_bytes: u64,
    dense_bytes: u64,
    blocks: u64,
    near_blocks: u64,
    member_entries: u64,
    depth: u64,
    solve_s: f64,
    solve_rss: f64,
    solve_iterations: u64,
}

fn main() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize()?;
    // cargo bench passes `--bench` (and filters after it); positional arguments are ours.
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    let scene_arg = args.first().cloned().or_else(|| std::env::var("ZONAL_BENCH_SCENE").ok()).unwrap_or_else(|| "scenes/cornell-fog.json".into());
    let sizes_arg = args.get(1).cloned().or_else(|| std::env::var("ZONAL_BENCH_SIZES").ok());
    let runs: usize = std::env::var("ZONAL_BENCH_RUNS").ok().map(|s| s.parse()).transpose().context("ZONAL_BENCH_RUNS")?.unwrap_or(1);
    ensure!(runs >= 1, "ZONAL_BENCH_RUNS must be at least 1");
    let bin = std::env::var_os("ZONAL_BIN_DIR").map(PathBuf::from).unwrap_or_else(|| root.join("target/release"));
    let scene_src = scene_path(&root, &scene_arg);
    let scene_name = scene_src.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| scene_arg.clone());
    let tools_needed = ["zonal-voxelize", "zonal-formfactors", "zonal-solve"];
    if let Some(t) = tools_needed.iter().find(|t| !bin.join(t).exists()) {
        line("skipped", &scene_name, json!({"why": format!("{} is not built: cargo build --release --workspace --bins (or set ZONAL_BIN_DIR)", bin.join(t).display())}));
        return Ok(());
    }
    let tools = Tools { dir: bin, quiet: true };
    let t_bench = Instant::now();
    let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let load = std::fs::read_to_string("/proc/loadavg").ok().and_then(|s| s.split_whitespace().next().and_then(|x| x.parse::<f64>().ok()));

    // The scene, its data files made absolute, and its own sizes.
    let text = std::fs::read_to_string(&scene_src).with_context(|| format!("{}: cannot read", scene_src.display()))?;
    let mut scene: Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", scene_src.display()))?;
    let scene_dir = scene_src.parent().map(Path::to_path_buf).unwrap_or_else(|| root.clone());
    absolute_files(&mut scene, &scene_dir);
    ensure!(scene["media"].as_array().is_some_and(|m| !m.is_empty()), "{}: no media (the benchmark scales zones)", scene_src.display());
    if scene.get("discretisation").is_none() {
        scene["discretisation"] = json!({});
    }
    let disc = &scene["discretisation"];
    let base_patch = disc.get("patch_size").map_or(Some(0.1), Value::as_f64).context("discretisation.patch_size is not a number")?;
    // Zones per axis scale together: the reference edge of `[dx, dy, dz]` is the largest.
    let base_zone: Vec<f64> = match disc.get("zone_size") {
        None => vec![0.1],
        Some(Value::Number(z)) => vec![z.as_f64().context("zone_size")?],
        Some(Value::Array(a)) => a.iter().map(Value::as_f64).collect::<Option<Vec<_>>>().context("discretisation.zone_size: not numbers")?,
        Some(v) => bail!("discretisation.zone_size = {v}: not a number or [dx, dy, dz]"),
    };
    let base_edge = base_zone.iter().copied().fold(0.0, f64::max);
    let sizes: Vec<f64> = match &sizes_arg {
        Some(s) => s.split(',').map(|x| x.trim().parse::<f64>().with_context(|| format!("ZONAL_BENCH_SIZES: {x:?} is not a number"))).collect::<Result<_>>()?,
        None => vec![base_edge, base_edge / std::f64::consts::SQRT_2, base_edge / 2.0],
    };
    ensure!(sizes.len() >= 2 && sizes.iter().all(|&z| z > 0.0), "ZONAL_BENCH_SIZES needs at least two positive zone sizes");
    let band = match std::env::var("ZONAL_BENCH_BAND") {
        Ok(b) => b,
        Err(_) => scene["bands"][0]["name"].as_str().context("the scene has no bands")?.to_string(),
    };

    let tmp = tempfile::Builder::new().prefix("zonal-bench-hier-").tempdir().context("cannot create a temporary folder")?;
    let d = tmp.path();
    // Every size voxelized first; then the runs go round the sizes (run 1 of every size, then
    // run 2, ...), so that a drift of the machine's speed falls on every size alike.
    struct Case {
        zone: f64,
        patch: f64,
        sc: PathBuf,
        el: PathBuf,
        ff: PathBuf,
        so: PathBuf,
    }
    #[derive(Default)]
    struct Runs {
        ff_s: Vec<f64>,
        ff_wall: Vec<f64>,
        ff_cpu: Vec<f64>,
        ff_rss: u64,
        estimate_s: Vec<f64>,
        solve_s: Vec<f64>,
        solve_rss: u64,
        last_ff: Option<StageReport<FormFactorsReport>>,
        last_solve: Option<StageReport<SolveReport>>,
    }
    let mut cases = vec![];
    for (k, &zone) in sizes.iter().enumerate() {
        let ratio = zone / base_edge;
        let patch = base_patch * ratio;
        let mut s = scene.clone();
        let disc = &mut s["discretisation"];
        disc["patch_size"] = json!(patch);
        disc["zone_size"] = if base_zone.len() == 1 { json!(zone) } else { json!(base_zone.iter().map(|z| z * ratio).collect::<Vec<_>>()) };
        if disc.get("formfactors").is_none() {
            disc["formfactors"] = json!({});
        }
        disc["formfactors"]["exchange"] = json!("hierarchical");
        let sc = d.join(format!("scene-{k}.json"));
        std::fs::write(&sc, serde_json::to_string_pretty(&s)?)?;
        let (el, ff, so) = (d.join(format!("elements-{k}.zel")), d.join(format!("factors-{k}.zff")), d.join(format!("solution-{k}-{band}.zsol")));
        tools.run("zonal-voxelize", &["--scene", p(&sc)?, "-o", p(&el)?])?;
        cases.push(Case { zone, patch, sc, el, ff, so });
    }
    let mut runs_of: Vec<Runs> = cases.iter().map(|_| Runs::default()).collect();
    for _ in 0..runs {
        for (c, r) in cases.iter().zip(&mut runs_of) {
            let (sc, el, ff, so) = (&c.sc, &c.el, &c.ff, &c.so);
            let cpu0 = children_cpu_seconds();
            r.ff_wall.push(tools.run("zonal-formfactors", &["--scene", p(sc)?, "--elements", p(el)?, "-o", p(ff)?, "--exchange", "hierarchical", "--force"])?);
            r.ff_cpu.push(children_cpu_seconds() - cpu0);
            let f: StageReport<FormFactorsReport> = read_report(ff)?;
            r.ff_s.push(f.seconds);
            r.estimate_s.push(f.fields.estimate_seconds);
            r.ff_rss = r.ff_rss.max(f.max_rss_bytes.unwrap_or(0));
            r.last_ff = Some(f);
            tools.run("zonal-solve", &["--scene", p(sc)?, "--elements", p(el)?, "--factors", p(ff)?, "--band", &band, "-o", p(so)?, "--force"])?;
            let v: StageReport<SolveReport> = read_report(so)?;
            r.solve_s.push(v.seconds);
            r.solve_rss = r.solve_rss.max(v.max_rss_bytes.unwrap_or(0));
            r.last_solve = Some(v);
        }
    }
    let mut measured: Vec<Size> = vec![];
    for (c, r) in cases.iter().zip(runs_of) {
        let (Some(f), Some(sv)) = (r.last_ff, r.last_solve) else { bail!("no run") };
        let h = f.fields.hierarchy.as_ref().with_context(|| format!("{}: not hierarchical factors", c.ff.display()))?;
        let (patches, zones) = (f.fields.factors.patches, f.fields.factors.zones);
        let m = Size {
            zone: c.zone,
            patch: c.patch,
            n: patches + zones,
            patches,
            zones,
            ff_s: zonal_cli::median(r.ff_s),
            ff_wall_s: zonal_cli::median(r.ff_wall),
            ff_cpu_s: zonal_cli::median(r.ff_cpu),
            ff_rss: r.ff_rss as f64,
            estimate_s: zonal_cli::median(r.estimate_s),
            build_s: h.hierarchy_build_seconds,
            rays: f.fields.rays,
            grid_steps: f.fields.grid_steps,
            factors_bytes: h.factors_bytes,
            dense_bytes: h.dense_bytes,
            blocks: h.blocks,
            near_blocks: h.near_blocks,
            member_entries: h.member_entries,
            depth: h.depth,
            solve_s: zonal_cli::median(r.solve_s),
            solve_rss: r.solve_rss as f64,
            solve_iterations: sv.fields.iterations,
        };
        line("size", &scene_name, json!({"zone_size": r4(m.zone), "patch_size": r4(m.patch), "n": m.n, "patches": m.patches, "zones": m.zones,
            "formfactors_s": r4(m.ff_s), "formfactors_wall_s": r4(m.ff_wall_s), "formfactors_cpu_s": r4(m.ff_cpu_s), "formfactors_max_rss_bytes": m.ff_rss as u64,
            "estimate_s": r4(m.estimate_s), "hierarchy_build_s": r4(m.build_s), "rays": m.rays, "grid_steps": m.grid_steps,
            "grid_steps_per_ray": r4(m.grid_steps as f64 / m.rays as f64), "factors_bytes": m.factors_bytes, "dense_bytes": m.dense_bytes,
            "blocks": m.blocks, "near_blocks": m.near_blocks, "member_entries": m.member_entries, "depth": m.depth,
            "solve_s": r4(m.solve_s), "solve_max_rss_bytes": m.solve_rss as u64, "solve_iterations": m.solve_iterations,
            "band": band, "runs": runs, "cpus": cpus}));
        measured.push(m);
    }

    // The fits.
    let n: Vec<f64> = measured.iter().map(|m| m.n as f64).collect();
    let nlogn: Vec<f64> = n.iter().map(|v| v * v.ln()).collect();
    let p_nlogn = exponent(&n, &nlogn);
    let col = |f: &dyn Fn(&Size) -> f64| measured.iter().map(f).collect::<Vec<f64>>();
    let steps_per_ray = col(&|m| m.grid_steps as f64 / m.rays as f64);
    // (name, values, judged against N log N)
    let quantities: Vec<(&str, Vec<f64>, bool)> = vec![
        ("formfactors_seconds", col(&|m| m.ff_s), true),
        ("formfactors_max_rss_bytes", col(&|m| m.ff_rss), true),
        ("factors_bytes", col(&|m| m.factors_bytes as f64), true),
        ("blocks_plus_member_entries", col(&|m| (m.blocks + m.member_entries) as f64), true),
        ("solve_seconds", col(&|m| m.solve_s), true),
        // What the above are made of (not judged):
        ("formfactors_cpu_seconds", col(&|m| m.ff_cpu_s), false),
        ("estimate_seconds", col(&|m| m.estimate_s), false),
        ("hierarchy_build_seconds", col(&|m| m.build_s), false),
        ("grid_steps", col(&|m| m.grid_steps as f64), false),
        ("grid_steps_per_ray", steps_per_ray.clone(), false),
        ("blocks", col(&|m| m.blocks as f64), false),
        ("member_entries", col(&|m| m.member_entries as f64), false),
        ("solve_max_rss_bytes", col(&|m| m.solve_rss), false),
        ("solve_iterations", col(&|m| m.solve_iterations as f64), false),
    ];

    // The table.
    let mib = |b: f64| b / (1024.0 * 1024.0);
    println!("hierarchy scaling, {scene_name}, band {band}, {cpus} cpus, {runs} run(s) per size");
    println!("{:>8} {:>8} {:>7} {:>8} {:>9} {:>10} {:>8} {:>9} {:>11} {:>10} {:>10} {:>8} {:>9}", "zone m", "patch m", "N", "ff s", "ff cpu s", "ff RSS MiB", "est s", "steps/ray", "factors MiB", "blocks", "members", "solve s", "solve MiB");
    for m in &measured {
        println!(
            "{:>8.4} {:>8.4} {:>7} {:>8.2} {:>9.2} {:>10.1} {:>8.2} {:>9.1} {:>11.1} {:>10} {:>10} {:>8.3} {:>9.1}",
            m.zone,
            m.patch,
            m.n,
            m.ff_s,
            m.ff_cpu_s,
            mib(m.ff_rss),
            m.estimate_s,
            m.grid_steps as f64 / m.rays as f64,
            mib(m.factors_bytes as f64),
            m.blocks,
            m.member_entries,
            m.solve_s,
            mib(m.solve_rss)
        );
    }
    println!("exponent p of y ~ N^p over N = {}; N log N has p = {p_nlogn:.3} here; over = p > {:.3}", n.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(", "), p_nlogn + SLACK);
    println!("{:<28} {:>7} {:>9}  verdict", "quantity", "p", "p_NlogN");
    for (name, y, judged) in &quantities {
        let pv = exponent(&n, y);
        let verdict = if !judged {
            "(part)"
        } else if pv <= p_nlogn + SLACK {
            "PASS"
        } else {
            "over"
        };
        println!("{name:<28} {pv:>7.3} {p_nlogn:>9.3}  {verdict}");
    }
    // Per element and per ray against ln N: a line there is N log N (unjudged: with three sizes
    // its one residual is the curvature, and the machine's noise is a few per cent).
    let per_element = |f: &dyn Fn(&Size) -> f64| measured.iter().map(|m| f(m) / m.n as f64).collect::<Vec<f64>>();
    let laws: Vec<(&str, Vec<f64>)> = vec![
        ("grid_steps_per_ray", steps_per_ray),
        ("formfactors_seconds_per_element", per_element(&|m| m.ff_s)),
        ("estimate_seconds_per_element", per_element(&|m| m.estimate_s)),
    ];
    println!("log law y = a + b ln N (a line in ln N: N log N for a cost N y); N0 = exp(-a / b), where the line is 0");
    println!("{:<32} {:>11} {:>11} {:>10} {:>13}", "quantity", "a", "b", "N0", "max residual");
    for (name, y) in &laws {
        let (a, b, worst) = log_law(&n, y);
        let n0 = (-a / b).exp();
        println!("{name:<32} {a:>11.4e} {b:>11.4e} {n0:>10.0} {:>12.2}%", 100.0 * worst);
        line("log_law", &scene_name, json!({"quantity": name, "a": r4(a), "b": r4(b), "n0": r4(n0), "max_relative_residual": r4(worst),
            "n": measured.iter().map(|m| m.n).collect::<Vec<_>>(), "values": y.iter().map(|&v| r4(v)).collect::<Vec<_>>()}));
    }
    for (name, y, judged) in &quantities {
        let pv = exponent(&n, y);
        let verdict = if !judged {
            Value::Null
        } else if pv <= p_nlogn + SLACK {
            json!("PASS")
        } else {
            json!("over")
        };
        line("fit", &scene_name, json!({"quantity": name, "p": r4(pv), "p_nlogn": r4(p_nlogn), "slack": SLACK, "judged": judged, "verdict": verdict,
            "n": measured.iter().map(|m| m.n).collect::<Vec<_>>(), "values": y.iter().map(|&v| r4(v)).collect::<Vec<_>>()}));
    }
    line("summary", &scene_name, json!({"sizes": sizes.iter().map(|&z| r4(z)).collect::<Vec<_>>(), "p_nlogn": r4(p_nlogn),
        "over": quantities.iter().filter(|(_, y, j)| *j && exponent(&n, y) > p_nlogn + SLACK).map(|(q, _, _)| *q).collect::<Vec<_>>(),
        "cpus": cpus, "loadavg_1min_at_start": load, "bench_wall_s": r4(t_bench.elapsed().as_secs_f64())}));
    Ok(())
}
