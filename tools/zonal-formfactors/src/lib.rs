//! The `zonal-formfactors` stage (the binary is a thin `main.rs` over [`run`] and [`merge`]; [`RunArgs`] is its command line): settings and input hash, the up-to-date check, estimation, smoothing, the file and
//! its report. Shards (`--rows`) hold raw rows (method `rays-shard` / `hemicube-shard`) and are
//! smoothed only when merged, so that merged shards equal an unsharded run bit for bit.

use anyhow::{anyhow, bail, Context, Result};
use std::path::{Path, PathBuf};
use zonal_format::factors::{Factors, FactorsInfo};
use zonal_format::report::Report;
use zonal_format::reports::{FactorsSummary, FormFactorsReport, MergeReport, SmoothingReport};
use zonal_format::{Hasher, InputHash, Kind};
use clap::builder::{EnumValueParser, TypedValueParser};
use zonal_formfactor::{Method, RawRows, Settings};
use zonal_scene::ExchangeStorage;

pub mod hier;

/// Flags of the estimation run.
#[derive(clap::Args)]
pub struct RunArgs {
    /// The scene file (its discretisation.formfactors settings).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// The ELEMENTS file from zonal-voxelize.
    #[arg(long)]
    pub elements: Option<PathBuf>,
    /// Output factors file.
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// Estimator (default: the scene's discretisation.formfactors.method).
    #[arg(long, value_parser = EnumValueParser::<MethodArg>::new().map(Method::from))]
    pub method: Option<zonal_scene::FormFactorMethod>,
    /// How the factors are stored (default: the scene's discretisation.formfactors.exchange).
    #[arg(long, value_parser = EnumValueParser::<ExchangeArg>::new().map(ExchangeStorage::from))]
    pub exchange: Option<zonal_scene::ExchangeStorage>,
    /// Compute only rows A..B (a shard, unsmoothed; join shards with `merge`).
    #[arg(long)]
    pub rows: Option<String>,
    /// Recompute even when the output is current.
    #[arg(long)]
    pub force: bool,
    /// Print {"up_to_date": BOOL, "rows": N} on stdout and compute nothing (a current output is
    /// touched, as a run would); the farm checks this before it submits shards.
    #[arg(long)]
    pub check: bool,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Skip the CRC check of the elements (for a huge file you trust).
    #[arg(long)]
    pub no_verify: bool,
}

// The command line's names for the scene's enums (the scene library does not parse command
// lines); `From` both ways is an exhaustive match, and a test checks the names are the scene's.
/// `--method`: [`zonal_scene::FormFactorMethod`] on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "snake_case")]
enum MethodArg {
    /// Stratified ray shooting through a BVH and the zone grid (default).
    Rays,
    /// The seed's hemi-cube with depth and attenuation buffers.
    Hemicube,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Method {
        match m {
            MethodArg::Rays => Method::Rays,
            MethodArg::Hemicube => Method::Hemicube,
        }
    }
}

impl From<Method> for MethodArg {
    fn from(m: Method) -> MethodArg {
        match m {
            Method::Rays => MethodArg::Rays,
            Method::Hemicube => MethodArg::Hemicube,
        }
    }
}

/// `--exchange`: [`zonal_scene::ExchangeStorage`] on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "snake_case")]
enum ExchangeArg {
    /// Dense where the N x N matrices take at most `AUTO_DENSE_BYTES` and fit the memory
    /// budget, else hierarchical (default).
    Auto,
    /// Every pair of elements (f32 [M, N, N]).
    Dense,
    /// Blocks of clusters, O(N log N) (docs/model.md section 9).
    Hierarchical,
}

impl From<ExchangeArg> for ExchangeStorage {
    fn from(x: ExchangeArg) -> ExchangeStorage {
        match x {
            ExchangeArg::Auto => ExchangeStorage::Auto,
            ExchangeArg::Dense => ExchangeStorage::Dense,
            ExchangeArg::Hierarchical => ExchangeStorage::Hierarchical,
        }
    }
}

impl From<ExchangeStorage> for ExchangeArg {
    fn from(x: ExchangeStorage) -> ExchangeArg {
        match x {
            ExchangeStorage::Auto => ExchangeArg::Auto,
            ExchangeStorage::Dense => ExchangeArg::Dense,
            ExchangeStorage::Hierarchical => ExchangeArg::Hierarchical,
        }
    }
}

pub(crate) const TOOL: &str = "zonal-formfactors";
pub(crate) const SHARD_SUFFIX: &str = "-shard";

/// The input hash: geometry hash of the elements, estimator settings, row range. A merge of shards
/// that cover every row gets the hash of the unsharded run (rows `0..N`), rebuilt from the
/// settings each shard records (`info.settings`, [`settings_json`]).
fn input_hash(geometry_hash: &str, s: &Settings, rows: std::ops::Range<usize>) -> InputHash {
    let mut h = Hasher::new("zonal-formfactors v1");
    h.str(geometry_hash).str(s.method.name());
    match s.method {
        Method::Rays => h.u64(s.rays_per_element as u64).u64(s.seed),
        Method::Hemicube => h.u64(s.hemicube_resolution as u64),
    };
    h.u64(rows.start as u64).u64(rows.end as u64);
    h.finish()
}

/// The settings the factors depend on, as recorded in every factors file (`info.settings`): the
/// method and that method's own settings (the same as enter [`input_hash`]).
fn settings_json(s: &Settings) -> serde_json::Value {
    match s.method {
        Method::Rays => serde_json::json!({ "method": s.method.name(), "rays_per_element": s.rays_per_element, "seed": s.seed }),
        Method::Hemicube => serde_json::json!({ "method": s.method.name(), "hemicube_resolution": s.hemicube_resolution }),
    }
}

/// The inverse of [`settings_json`]; `None` for a value it did not write.
fn settings_from_json(v: &serde_json::Value) -> Option<Settings> {
    let method = Method::from_name(v.get("method")?.as_str()?)?;
    let mut s = Settings { method, ..Settings::default() };
    match method {
        Method::Rays => {
            s.rays_per_element = u32::try_from(v.get("rays_per_element")?.as_u64()?).ok()?;
            s.seed = v.get("seed")?.as_u64()?;
        }
        Method::Hemicube => s.hemicube_resolution = u32::try_from(v.get("hemicube_resolution")?.as_u64()?).ok()?,
    }
    (settings_json(&s) == *v).then_some(s)
}

fn parse_rows(text: &str, n: usize) -> Result<std::ops::Range<usize>> {
    let (a, b) = text.split_once("..").ok_or_else(|| anyhow!("--rows {text:?}: give a range A..B, e.g. --rows 0..{n}"))?;
    let a: usize = a.trim().parse().with_context(|| format!("--rows {text:?}: A is not a row number"))?;
    let b: usize = b.trim().parse().with_context(|| format!("--rows {text:?}: B is not a row number"))?;
    if a >= b || b > n {
        bail!("--rows {text:?}: need A < B <= {n} (the elements have {n} rows)");
    }
    Ok(a..b)
}

fn required<'a>(v: &'a Option<PathBuf>, flag: &str) -> Result<&'a Path> {
    v.as_deref().ok_or_else(|| anyhow!("{flag} is required (zonal-formfactors --scene S.json --elements E.zel -o F.zff)"))
}

/// `zonal-formfactors --scene ... --elements ... -o ...`
pub fn run(a: &RunArgs) -> Result<()> {
    let t0 = std::time::Instant::now();
    let scene_path = required(&a.scene, "--scene")?;
    let elements_path = required(&a.elements, "--elements")?;
    let out = required(&a.output, "-o")?;
    let scene = zonal_scene::LoadedScene::load(scene_path)?;
    let ff = &scene.scene.discretisation.formfactors;
    let settings = Settings { method: a.method.unwrap_or(ff.method), exchange: a.exchange.unwrap_or(ff.exchange), ..*ff };
    if let Err((field, why)) = settings.check() {
        bail!("{}: discretisation.formfactors.{field} {why}", scene_path.display());
    }
    let method = settings.method;
    let ef = zonal_format::elements::read(elements_path, None)?;
    zonal_cli::inputs::check_elements(&scene, &ef)?;
    let e = &ef.elements;
    let n = e.element_count();
    let full = 0..n;
    let rows = match &a.rows {
        Some(t) => parse_rows(t, n)?,
        None => full.clone(),
    };
    let shard = a.rows.is_some();
    let budget = zonal_cli::memory_budget()?;
    let (storage, why) = hier::choose(&settings, e, &budget);
    if storage == zonal_scene::ExchangeStorage::Hierarchical {
        return hier::run(a, &scene, &ef, &settings, rows, &why, out, &budget, t0);
    }
    let hash = input_hash(&ef.info.geometry_hash, &settings, rows.clone());
    if a.check {
        return print_check(out, &hash, a.force, n);
    }
    let _lock = zonal_format::lock::OutputLock::acquire(out, TOOL)?; // one writer per output, until we return
    if zonal_cli::skip_if_current(TOOL, out, Kind::Factors, &hash, a.force, &[])? {
        return Ok(());
    }
    check_memory(&scene, e, &rows, &budget)?;
    let pb = zonal_cli::progress(rows.len() as u64, "factors", a.quiet);
    let (mut f, stats) = zonal_formfactor::compute(e, &settings, rows.clone(), &|k| pb.inc(k)).with_context(|| format!("{}", elements_path.display()))?;
    pb.finish_and_clear();
    let mut report = Report::new(TOOL);
    zonal_cli::say_ineffective(&mut report, &scene.path, [zonal_scene::ineffective::for_formfactors(&scene.scene, method), zonal_scene::ineffective::for_dense_exchange(&scene.scene, &why)].concat());
    if e.zone_count() == 0 {
        report.left_out("volume factors (SiVk, VkVm)", "the scene has no medium");
    }
    if f.matrices == 1 && e.band_count() > 1 {
        report.left_out("one matrix per band", "the media are grey (or absent): one matrix serves every band");
    }
    let smoothing = if shard {
        report.left_out("smoothing", "a shard holds raw rows; `zonal-formfactors merge` smooths the joined rows");
        None
    } else {
        Some(smoothing_report(&zonal_formfactor::smooth::smooth(&mut f)))
    };
    let rays = matches!(method, Method::Rays);
    let res = settings.hemicube_resolution;
    let fields = |report: &mut Report, factors| {
        report.fields(&FormFactorsReport {
            method: method.name().to_string(),
            rays_per_element: rays.then_some(settings.rays_per_element as u64),
            seed: rays.then_some(settings.seed),
            hemicube_resolution: (!rays).then_some(res as u64),
            hemicube_cells_per_patch: (!rays).then(|| zonal_formfactor::hemicube::hemicube_cells(res).len() as u64),
            cube_cells_per_zone: (!rays).then_some(if e.zone_count() > 0 { 6 * (res as u64) * (res as u64) } else { 0 }),
            rays: stats.rays,
            grid_steps: stats.grid_steps,
            rays_per_second: if stats.seconds > 0.0 { stats.rays as f64 / stats.seconds } else { 0.0 },
            estimate_seconds: stats.seconds,
            standard_error_estimate: stats.standard_error,
            row_start: rows.start as u64,
            row_end: rows.end as u64,
            shard,
            smoothing,
            factors,
            hierarchy: None,
        });
    };
    finish(out, &ef.info.geometry_hash, hash, &e.bands, &f, &settings_json(&settings), shard, report, fields, t0)
}

/// `--check`: prints `{"up_to_date": BOOL, "rows": N}` and touches a current output and its
/// report, as a run would.
pub(crate) fn print_check(out: &Path, hash: &InputHash, force: bool, n: usize) -> Result<()> {
    let current = !force && zonal_format::current::is_current(out, Kind::Factors, hash);
    if current {
        zonal_cli::touch(out)?;
        zonal_cli::touch(&zonal_format::report::report_path(out))?;
    }
    println!("{}", serde_json::json!({ "up_to_date": current, "rows": n }));
    Ok(())
}

/// Refuses, before any allocation, rows whose factors do not fit the memory budget: one line with
/// the predicted size and the ways out (a coarser discretisation, row shards, a larger budget).
fn check_memory(scene: &zonal_scene::LoadedScene, e: &zonal_core::Elements, rows: &std::ops::Range<usize>, budget: &zonal_core::memory::Budget) -> Result<()> {
    use zonal_core::memory::human;
    let need = zonal_formfactor::predicted_bytes(e, rows);
    let (np, nz, n) = (e.patch_count(), e.zone_count(), e.element_count());
    let m = zonal_formfactor::band_matrices(e).1.len();
    let Err(over) = budget.check(need, format!("the factors of rows {}..{} ({m} matri{} x {} rows x {n} elements x 4 B)", rows.start, rows.end, if m == 1 { "x" } else { "ces" }, rows.len())) else {
        return Ok(());
    };
    // N grows as patch_size^-2 (patches) or zone_size^-3 (zones); the factors as N^2.
    let ratio = need as f64 / budget.bytes.max(1) as f64;
    let d = &scene.scene.discretisation;
    let coarser = if np >= nz {
        format!("make discretisation.patch_size larger (about {} m instead of {} fits)", round_up_2(d.patch_size * ratio.powf(0.25) * 1.05), d.patch_size)
    } else {
        format!("make discretisation.zone_size larger (about {} m instead of {} fits)", d.zone_size.map(|z| round_up_2(z * ratio.powf(1.0 / 6.0) * 1.05)), d.zone_size)
    };
    let per_row = need / rows.len().max(1) as u64;
    let shard_rows = budget.bytes / per_row.max(1);
    let shards = if shard_rows >= 1 {
        format!(", or compute row shards of at most {shard_rows} rows each (--rows A..B, then `zonal-formfactors merge`; the merged file is {} and the solve maps it whole)", human(zonal_formfactor::predicted_bytes(e, &(0..n)) / if m > 1 { 2 } else { 1 }))
    } else {
        String::new()
    };
    let hier = if matches!(scene.scene.discretisation.formfactors.method, Method::Rays) { ", or store them hierarchically (discretisation.formfactors.exchange \"hierarchical\" or \"auto\", or --exchange hierarchical; docs/model.md section 9)" } else { "" };
    bail!("{}: {np} patches and {nz} zones: {over}: {coarser}{shards}{hier}, or raise {} if more memory is free", scene.path.display(), zonal_cli::MEMORY_LIMIT_VAR)
}

/// `x` rounded up to two significant digits (0.00842 -> 0.0085).
fn round_up_2(x: f64) -> f64 {
    if !(x > 0.0 && x.is_finite()) {
        return x;
    }
    let scale = 10f64.powi(x.log10().floor() as i32 - 1);
    let r = (x / scale).ceil() * scale;
    // Print without binary noise: as many decimals as the scale has.
    let decimals = (-(scale.log10().round())).max(0.0) as usize;
    format!("{r:.decimals$}").parse().unwrap_or(r)
}

fn smoothing_report(sm: &zonal_formfactor::smooth::SmoothStats) -> SmoothingReport {
    SmoothingReport {
        reciprocity_defect_max_before: sm.reciprocity_defect_max_before,
        reciprocity_defect_max_after: sm.reciprocity_defect_max_after,
        smoothing_adjustment_max: sm.adjustment_max,
        smoothing_iterations: sm.iterations as u64,
        smoothing_clamped: sm.clamped as u64,
    }
}

#[allow(clippy::too_many_arguments)]
fn finish(out: &Path, geometry_hash: &str, hash: InputHash, bands: &[String], f: &RawRows, settings: &serde_json::Value, shard: bool, mut report: Report, fields: impl FnOnce(&mut Report, FactorsSummary), t0: std::time::Instant) -> Result<()> {
    let method = settings["method"].as_str().unwrap_or("?");
    let (dmax, dmean) = f.row_sum_defects();
    fields(&mut report, FactorsSummary { row_sum_defect_max: dmax, row_sum_defect_mean: dmean, matrices: f.matrices as u64, patches: f.patches as u64, zones: f.zones as u64 });
    let info = FactorsInfo {
        method: if shard { format!("{method}{SHARD_SUFFIX}") } else { method.to_string() },
        patches: f.patches as u64,
        zones: f.zones as u64,
        matrices: f.matrices as u64,
        band_matrix: f.band_matrix.clone(),
        row_start: f.rows.start as u64,
        row_end: f.rows.end as u64,
        elements_geometry_hash: geometry_hash.to_string(),
    };
    zonal_format::factors::write(out, &zonal_cli::writer(TOOL), hash, bands, &info, Some(settings), &f.g, &f.weight, &f.escape)?;
    let seconds = t0.elapsed().as_secs_f64();
    report.write(out, seconds).with_context(|| format!("{}: cannot write the report", out.display()))?;
    log::info!(
        "{}: {method}, rows {}..{} of {} patches + {} zones, {} matri{}, row-sum defect max {dmax:.1e}, {seconds:.2} s",
        out.display(),
        f.rows.start,
        f.rows.end,
        f.patches,
        f.zones,
        f.matrices,
        if f.matrices == 1 { "x" } else { "ces" }
    );
    Ok(())
}

/// `zonal-formfactors merge -o OUT SHARD...`
pub fn merge(out: &Path, shards: &[PathBuf], _quiet: bool) -> Result<()> {
    let t0 = std::time::Instant::now();
    if let Some(p) = shards.first() {
        if Factors::open(p, None)?.is_hierarchical() {
            return hier::merge(out, shards, t0);
        }
        // The shards' rows are copied in, then joined: twice the merged matrices.
        let info = Factors::open(p, None)?.info.clone();
        let n = info.patches.saturating_add(info.zones);
        let need = zonal_core::memory::product(&[info.matrices, n, n, 4, 2]);
        if let Err(over) = zonal_cli::memory_budget()?.check(need, format!("merging {} patches + {} zones (the shards' rows and the joined {} matri{})", info.patches, info.zones, info.matrices, if info.matrices == 1 { "x" } else { "ces" })) {
            bail!("{}: {over}: merge on a machine with more memory, or raise {} if more memory is free", out.display(), zonal_cli::MEMORY_LIMIT_VAR);
        }
    }
    let mut parts = vec![];
    let mut first: Option<(FactorsInfo, Vec<String>, String, Option<serde_json::Value>)> = None;
    for p in shards {
        let fa = Factors::open(p, None)?;
        let info = fa.info.clone();
        let Some(method) = info.method.strip_suffix(SHARD_SUFFIX) else {
            bail!("{}: not a shard (method {:?}); merge joins files made with --rows", p.display(), info.method);
        };
        let bands = fa.artifact.meta().bands.clone();
        let settings = fa.settings().cloned();
        if let Some((f0, b0, m0, s0)) = &first {
            if f0.elements_geometry_hash != info.elements_geometry_hash || *b0 != bands || m0 != method {
                bail!("{}: made from other elements, bands or method than {}; recompute the shards from one ELEMENTS file", p.display(), shards[0].display());
            }
            if *s0 != settings {
                bail!("{}: made with other settings than {} ({} vs {}); recompute the shards with one scene's discretisation.formfactors", p.display(), shards[0].display(), settings.map_or("none recorded".into(), |s| s.to_string()), s0.as_ref().map_or("none recorded".into(), |s| s.to_string()));
            }
        } else {
            first = Some((info.clone(), bands, method.to_string(), settings));
        }
        let m = info.matrices as usize;
        parts.push(RawRows {
            patches: info.patches as usize,
            zones: info.zones as usize,
            matrices: m,
            band_matrix: info.band_matrix.clone(),
            rows: info.row_start as usize..info.row_end as usize,
            g: (0..m).flat_map(|k| fa.g(k).to_vec()).collect(),
            weight: (0..m).flat_map(|k| fa.weight(k).to_vec()).collect(),
            escape: (0..m).flat_map(|k| fa.escape(k).to_vec()).collect(),
        });
    }
    let (info0, bands, method, settings) = first.ok_or_else(|| anyhow!("merge: give at least one shard"))?;
    let mut f = zonal_formfactor::merge(parts)?;
    let sm = zonal_formfactor::smooth::smooth(&mut f);
    let report = Report::new(TOOL);
    let merged_shards = shards.len() as u64;
    let fields = |report: &mut Report, factors| {
        report.fields(&MergeReport { method: method.clone(), merged_shards, smoothing: smoothing_report(&sm), factors });
    };
    // The merged file stands for the unsharded run: the same factors (bit for bit) and, rebuilt
    // from the settings every shard records, the same input hash, so that the unsharded command
    // finds it up to date.
    let s = settings.as_ref().and_then(settings_from_json).ok_or_else(|| anyhow!("{}: the shard records no estimator settings it wrote itself (info.settings {}); recompute the shards with this zonal-formfactors", shards[0].display(), settings.as_ref().map_or("missing".into(), |v| v.to_string())))?;
    let (hash, settings) = (input_hash(&info0.elements_geometry_hash, &s, 0..f.n()), settings_json(&s));
    finish(out, &info0.elements_geometry_hash, hash, &bands, &f, &settings, false, report, fields, t0)
}

#[cfg(test)]
mod tests {
    #[test]
    fn suggestions_round_up_to_two_digits() {
        assert_eq!(super::round_up_2(0.00842), 0.0085);
        assert_eq!(super::round_up_2(0.084), 0.084);
        assert_eq!(super::round_up_2(1.234), 1.3);
        assert_eq!(super::round_up_2(0.0), 0.0);
    }

    #[test]
    fn command_line_names_are_the_scene_names() {
        use clap::ValueEnum;
        for &m in zonal_scene::FormFactorMethod::ALL {
            assert_eq!(super::MethodArg::from(m).to_possible_value().unwrap().get_name(), m.name());
            assert_eq!(super::Method::from(super::MethodArg::from(m)), m);
        }
        for x in [zonal_scene::ExchangeStorage::Auto, zonal_scene::ExchangeStorage::Dense, zonal_scene::ExchangeStorage::Hierarchical] {
            assert_eq!(super::ExchangeArg::from(x).to_possible_value().unwrap().get_name(), x.name());
            assert_eq!(super::ExchangeStorage::from(super::ExchangeArg::from(x)), x);
        }
    }
}
