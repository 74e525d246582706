//! The `zonal-solve` stage: open the inputs, check they belong together, skip when current,
//! solve, write the solution, the report and the residual history. The binary is a thin
//! `main.rs` over [`run`]; [`Request`] is its command line.

use anyhow::{bail, Context};
use clap::builder::{EnumValueParser, TypedValueParser};
use std::path::{Path, PathBuf};
use std::time::Instant;
use zonal_format::factors::Factors;
use zonal_format::report::Report;
use zonal_format::reports::SolveReport;
use zonal_format::{Hasher, InputHash, Kind};
use zonal_solver::{BandInput, Eliminated, Limits, Method, Settings};


const TOOL: &str = "zonal-solve";

/// What to do: zonal-solve's flags themselves (`zonal-solve --help`).
#[derive(Clone, Debug, clap::Args)]
pub struct Request {
    /// The scene file (band names and solver settings).
    #[arg(long)]
    pub scene: PathBuf,
    /// The ELEMENTS artifact (zonal-voxelize).
    #[arg(long)]
    pub elements: PathBuf,
    /// The FACTORS artifact (zonal-formfactors), all rows.
    #[arg(long)]
    pub factors: PathBuf,
    /// The band to solve, by name.
    #[arg(long)]
    pub band: String,
    /// The SOLUTION artifact to write.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// The linear solver (overrides the scene's `discretisation.solve.method`).
    #[arg(long, value_parser = EnumValueParser::<MethodArg>::new().map(Method::from))]
    pub method: Option<Method>,
    /// Solve even when the output is current.
    #[arg(long)]
    pub force: bool,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

// The command line's names for the scene's `SolveMethod` (the scene library does not parse
// command lines); `From` both ways is an exhaustive match, and a test checks the names.
/// `--method`: [`zonal_scene::SolveMethod`] on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "kebab-case")]
enum MethodArg {
    /// Conjugate gradients where they apply, else Gauss-Seidel (default).
    Auto,
    /// Gauss-Seidel (the seed's choice).
    GaussSeidel,
    /// Jacobi.
    Jacobi,
    /// Conjugate gradients on the symmetric form.
    Cg,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Method {
        match m {
            MethodArg::Auto => Method::Auto,
            MethodArg::GaussSeidel => Method::GaussSeidel,
            MethodArg::Jacobi => Method::Jacobi,
            MethodArg::Cg => Method::Cg,
        }
    }
}

impl From<Method> for MethodArg {
    fn from(m: Method) -> MethodArg {
        match m {
            Method::Auto => MethodArg::Auto,
            Method::GaussSeidel => MethodArg::GaussSeidel,
            Method::Jacobi => MethodArg::Jacobi,
            Method::Cg => MethodArg::Cg,
        }
    }
}

/// `<artifact>.residuals.csv`.
pub fn residuals_path(artifact: &Path) -> PathBuf {
    let mut s = artifact.as_os_str().to_owned();
    s.push(".residuals.csv");
    PathBuf::from(s)
}

/// Runs the stage.
pub fn run(req: &Request) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let scene = zonal_scene::LoadedScene::load(&req.scene)?;
    let names = scene.band_names();
    let Some(b) = names.iter().position(|n| *n == req.band) else {
        bail!("{}: --band {}: the scene has no such band; its bands are {}", req.scene.display(), req.band, names.join(", "));
    };
    let ef = zonal_format::elements::read(&req.elements, None)?;
    zonal_cli::inputs::check_elements(&scene, &ef)?;
    let el = &ef.elements;
    if el.bands != names {
        bail!("{}: its bands {:?} are not the scene's {:?}: re-run zonal-voxelize on {}", req.elements.display(), el.bands, names, req.scene.display());
    }
    let factors = Factors::open(&req.factors, None)?;
    let fi = &factors.info;
    if fi.elements_geometry_hash != ef.info.geometry_hash {
        bail!("{}: computed from other elements (geometry hash {} is not {}'s {}): re-run zonal-formfactors", req.factors.display(), short(&fi.elements_geometry_hash), req.elements.display(), short(&ef.info.geometry_hash));
    }
    if fi.n() as usize != el.element_count() || fi.patches as usize != el.patch_count() {
        bail!("{}: {} patches and {} zones, but {} has {} and {}: re-run zonal-formfactors", req.factors.display(), fi.patches, fi.zones, req.elements.display(), el.patch_count(), el.zone_count());
    }
    if fi.row_start != 0 || fi.row_end != fi.n() {
        bail!("{}: holds only rows {}..{} of {} (a shard): merge the shards first with `zonal-formfactors merge`", req.factors.display(), fi.row_start, fi.row_end, fi.n());
    }
    let cfg = &scene.scene.discretisation.solve;
    let method = req.method.unwrap_or(cfg.method);
    if !(cfg.tolerance > 0.0 && cfg.tolerance < 1.0) {
        bail!("{}: discretisation.solve.tolerance = {} must be in (0, 1)", req.scene.display(), cfg.tolerance);
    }
    let settings = Settings { method, limits: Limits { tolerance: cfg.tolerance, max_iterations: cfg.max_iterations as usize } };
    let input = BandInput::from_elements(el, b).with_context(|| format!("{}: band {}", req.elements.display(), req.band))?;

    // Exactly what the solution depends on: the factors, this band's materials, the settings.
    let hash = input_hash(&factors, &ef.info.geometry_hash, b, &req.band, &input, &settings);
    let _lock = zonal_format::lock::OutputLock::acquire(&req.output, TOOL)?; // one writer per output, until we return
    let residuals = residuals_path(&req.output);
    let also: &[&Path] = if residuals.exists() { &[residuals.as_path()] } else { &[] };
    if zonal_cli::skip_if_current(TOOL, &req.output, Kind::Solution, &hash, req.force, also)? {
        return Ok(());
    }

    let m = factors.matrix_of_band(b);
    zonal_solver::system::check_weights(el, b, factors.weight(m)).with_context(|| format!("{}: band {}", req.factors.display(), req.band))?;
    let op = zonal_solver::hierarchical::block_operator(&req.factors, &factors, m)?;
    let x = match &op {
        Some(op) => zonal_solver::Exchange::hierarchical(op, factors.escape(m)),
        None => zonal_solver::Exchange::new(factors.n(), factors.g(m), factors.weight(m), factors.escape(m)),
    }
    .with_context(|| req.factors.display().to_string())?;
    if !req.quiet {
        log::info!("band {}: {} elements ({} patches, {} zones), method {}", req.band, el.element_count(), el.patch_count(), el.zone_count(), method.name());
    }
    let ts = Instant::now();
    // Progress in decades of residual: from 1 down to the tolerance.
    let decades = (-settings.limits.tolerance.log10()).ceil().max(1.0) as u64;
    let bar = zonal_cli::progress(decades, &format!("solve {}", req.band), req.quiet);
    let observe = |it: usize, rel: f64| {
        bar.set_position(((-rel.max(1e-300).log10()).max(0.0) as u64).min(decades));
        bar.set_message(format!("solve {} it {it}", req.band));
    };
    let o = zonal_solver::solve_observed(x, &input, &settings, &observe).with_context(|| format!("band {}", req.band))?;
    bar.finish_and_clear();
    let solve_seconds = ts.elapsed().as_secs_f64();

    // The residual history, beside the artifact.
    let mut csv = String::from("iteration,relative_residual\n");
    for (i, r) in o.history.iter().enumerate() {
        csv.push_str(&format!("{},{:e}\n", i + 1, r));
    }
    let cp = residuals_path(&req.output);
    // Written after the solution (uncommitted until its report): a killed or failed run never leaves a new history beside the old solution.
    let write_residuals = || zonal_format::atomic::write_bytes_atomic(&cp, csv.as_bytes()).with_context(|| cp.display().to_string());

    let mut rep = Report::new(TOOL);
    let en = &o.energy;
    let elim: usize = o.eliminated.iter().sum();
    rep.fields(&SolveReport {
        band: req.band.clone(),
        band_index: b as u64,
        method: o.method.name().to_string(),
        method_requested: method.name().to_string(),
        converged: o.converged,
        iterations: o.iterations as u64,
        relative_residual: o.relative_residual,
        tolerance: settings.limits.tolerance,
        max_iterations: settings.limits.max_iterations as u64,
        solve_seconds,
        elements: el.element_count() as u64,
        patches: el.patch_count() as u64,
        zones: el.zone_count() as u64,
        solved: (el.element_count() - elim) as u64,
        eliminated: elim as u64,
        eliminated_black_patches: o.eliminated[Eliminated::BlackPatch as usize] as u64,
        eliminated_absorbing_zones: o.eliminated[Eliminated::AbsorbingZone as usize] as u64,
        eliminated_zero_weight: o.eliminated[Eliminated::ZeroWeight as usize] as u64,
        emitted_power: en.emitted_power,
        absorbed_power: en.absorbed_power,
        absorbed_by_surfaces: en.absorbed_by_surfaces,
        absorbed_by_zones: en.absorbed_by_zones,
        escaped_power: en.escaped_power,
        energy_balance_error: en.energy_balance_error,
        summation_defect: o.summation_defect,
        summation_restored: o.restored,
        restore_tolerance: zonal_solver::system::RESTORE_TOLERANCE,
        reciprocity_defect: o.reciprocity_defect,
        negative_entries: o.negative_entries as u64,
        factors_matrix: m as u64,
        residuals: cp.file_name().map(|f| f.to_string_lossy().into_owned()),
    });
    let names = [("patches with reflectance 0", "B = E: black patches reflect nothing, no row to solve"), ("zones with albedo 0", "B = E: purely absorbing zones scatter nothing, no row to solve"), ("elements of weight 0", "B = e: they exchange nothing (zero area, or Kt = 0 in this band)")];
    for (k, (what, why)) in names.iter().enumerate() {
        if o.eliminated[k] > 0 {
            rep.left_out(format!("solving {} {what}", o.eliminated[k]), *why);
        }
    }
    if el.zone_count() == 0 {
        rep.left_out("zones", "the scene has no medium");
    }
    if !o.converged {
        // No artifact: a shortfall must not look current to Make or to the next run, and a
        // solution left from earlier inputs must not be rendered as if it were this one.
        if req.output.exists() {
            std::fs::remove_file(&req.output).with_context(|| format!("{}: removing the stale solution", req.output.display()))?;
        }
        write_residuals()?;
        rep.write(&req.output, t0.elapsed().as_secs_f64()).with_context(|| req.output.display().to_string())?;
        return Err(zonal_cli::Shortfall(format!(
            "band {}: {} stopped after {} iterations at relative residual {:.3e}, above the tolerance {:.1e}; no solution written (raise discretisation.solve.max_iterations, or try --method cg); the residual history is in {}",
            req.band,
            o.method.name(),
            o.iterations,
            o.relative_residual,
            settings.limits.tolerance,
            cp.display()
        ))
        .into());
    }
    let info = zonal_format::solution::SolutionInfo { band: req.band.clone(), band_index: b as u64, patches: el.patch_count() as u64, zones: el.zone_count() as u64, method: o.method.name().into() };
    let data = zonal_format::solution::SolutionData { radiosity: &o.radiosity, incident: &o.incident, incident_direct: &o.incident_direct };
    zonal_format::solution::write(&req.output, &zonal_cli::writer(TOOL), hash, &el.bands, &info, data)?;
    write_residuals()?;
    rep.write(&req.output, t0.elapsed().as_secs_f64()).with_context(|| req.output.display().to_string())?;
    if !req.quiet {
        log::info!("band {}: {} in {} iterations, residual {:.2e}, energy balance {:.2e}, {:.3} s", req.band, o.method.name(), o.iterations, o.relative_residual, en.energy_balance_error, solve_seconds);
    }
    Ok(())
}

fn short(h: &str) -> &str {
    &h[..h.len().min(16)]
}

fn input_hash(factors: &Factors, geometry: &str, b: usize, band: &str, input: &BandInput, s: &Settings) -> InputHash {
    let mut h = Hasher::new("zonal-solve v1");
    h.hash(&factors.artifact.input_hash()).str(geometry).u64(b as u64).str(band);
    h.f64s(&input.reflect).f64s(&input.source);
    h.str(s.method.name()).f64s(&[s.limits.tolerance]).u64(s.limits.max_iterations as u64);
    h.str(env!("CARGO_PKG_VERSION"));
    h.finish()
}

#[cfg(test)]
mod tests {
    #[test]
    fn command_line_names_are_the_scene_names() {
        use clap::ValueEnum;
        for &m in zonal_scene::SolveMethod::ALL {
            assert_eq!(super::MethodArg::from(m).to_possible_value().unwrap().get_name(), m.name());
            assert_eq!(super::Method::from(super::MethodArg::from(m)), m);
        }
    }
}
