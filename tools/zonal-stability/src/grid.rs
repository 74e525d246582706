//! The grid: scenes, stage runs, comparison with B = Eb, the table.

use anyhow::{bail, Context};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use zonal_format::reports::{SolveReport, StageReport};

/// Wall reflectances of the grid.
pub const REFLECTANCE: [f64; 4] = [0.0, 0.5, 0.99, 0.999999];
/// Medium albedos of the grid.
pub const ALBEDO: [f64; 4] = [0.0, 0.5, 0.99, 0.999999];
/// Optical thicknesses Kt L of the grid.
pub const KT_L: [f64; 5] = [1e-6, 1e-2, 1.0, 1e2, 1e4];
/// The blackbody flux density of the isothermal check (W/m^2).
pub const EB: f64 = 1.0;

/// What to run.
pub struct Config {
    pub out: PathBuf,
    pub bin_dir: PathBuf,
    pub reflectance: Vec<f64>,
    pub albedo: Vec<f64>,
    pub kt_l: Vec<f64>,
    pub element_size: f64,
    pub rays: u32,
    pub method: String,
    pub tolerance: f64,
    pub force: bool,
}

/// One row of the table.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub case: String,
    pub reflectance: f64,
    pub albedo: f64,
    pub kt_l: f64,
    pub method: String,
    pub iterations: u64,
    pub relative_residual: f64,
    pub max_rel_error: f64,
    pub energy_balance_error: f64,
    pub summation_defect: f64,
    pub passed: bool,
}

/// The closed box [0,1]^3 (walls facing in) filled with a homogeneous medium, isothermal sources.
pub fn scene(rho: f64, om: f64, kt_l: f64, element_size: f64, rays: u32, method: &str) -> serde_json::Value {
    serde_json::json!({
        "description": format!("zonal-stability: isothermal closed box, reflectance {rho}, albedo {om}, Kt L {kt_l}; exact B = Eb = {EB}"),
        "bands": [{"name": "L"}],
        "materials": {"wall": {"reflectance": rho, "emission": (1.0 - rho) * EB}},
        "surfaces": [{"type": "box", "name": "room", "min": [0, 0, 0], "max": [1, 1, 1], "material": "wall", "facing": "inward"}],
        "media": [{"type": "homogeneous", "name": "gas", "min": [0, 0, 0], "max": [1, 1, 1], "kt": kt_l, "albedo": om, "emission": EB}],
        "discretisation": {
            "patch_size": element_size,
            "zone_size": element_size,
            "vacuum_kt": kt_l * 1e-6,
            "formfactors": {"rays_per_element": rays},
            "solve": {"method": method, "tolerance": 1e-10, "max_iterations": 100000}
        }
    })
}

/// The case's file stem, e.g. `rho0.99-om0.5-ktl1e-6`.
pub fn case_name(rho: f64, om: f64, kt_l: f64) -> String {
    format!("rho{rho}-om{om}-ktl{kt_l:e}")
}

fn stage(cfg: &Config, tool: &str, dir: &Path, args: &[&str]) -> anyhow::Result<std::process::Output> {
    let bin = cfg.bin_dir.join(tool);
    let mut all: Vec<&str> = args.to_vec();
    if cfg.force {
        all.push("--force");
    }
    all.push("--quiet");
    let o = Command::new(&bin).args(&all).current_dir(dir).output().with_context(|| format!("cannot run {} (build the tools first: cargo build --release --bins)", bin.display()))?;
    Ok(o)
}

fn require(tool: &str, o: &std::process::Output) -> anyhow::Result<()> {
    if !o.status.success() {
        bail!("{tool} failed ({}): {}", o.status, String::from_utf8_lossy(&o.stderr).trim());
    }
    Ok(())
}

/// Runs one case in `dir` (shared by the cases of one Kt L, so the factors are computed once).
pub fn run_case(cfg: &Config, dir: &Path, rho: f64, om: f64, kt_l: f64) -> anyhow::Result<Row> {
    let name = case_name(rho, om, kt_l);
    let scene_file = format!("{name}.json");
    let text = serde_json::to_string_pretty(&scene(rho, om, kt_l, cfg.element_size, cfg.rays, &cfg.method)).expect("plain data");
    std::fs::write(dir.join(&scene_file), text).with_context(|| dir.join(&scene_file).display().to_string())?;
    let elements = format!("{name}.zel");
    let solution = format!("{name}-L.zsol");
    require("zonal-voxelize", &stage(cfg, "zonal-voxelize", dir, &["--scene", &scene_file, "-o", &elements])?)?;
    // Factors depend only on geometry and Kt: one file serves every case of this Kt L.
    require("zonal-formfactors", &stage(cfg, "zonal-formfactors", dir, &["--scene", &scene_file, "--elements", &elements, "-o", "factors.zff"])?)?;
    let o = stage(cfg, "zonal-solve", dir, &["--scene", &scene_file, "--elements", &elements, "--factors", "factors.zff", "--band", "L", "-o", &solution])?;
    let report = zonal_format::report::report_path(&dir.join(&solution));
    // No report: the solve failed before it wrote one (an input error).
    let r: Option<SolveReport> = match std::fs::read_to_string(&report) {
        Ok(t) => Some(serde_json::from_str::<StageReport<SolveReport>>(&t).with_context(|| report.display().to_string())?.fields),
        Err(_) => None,
    };
    let solved = o.status.success();
    let max_rel_error = if solved {
        let s = zonal_format::solution::read(&dir.join(&solution), None)?;
        s.radiosity.iter().map(|b| (b - EB).abs() / EB).fold(0.0, f64::max)
    } else {
        log::warn!("{name}: zonal-solve: {}", String::from_utf8_lossy(&o.stderr).trim());
        f64::INFINITY
    };
    let num = |f: fn(&SolveReport) -> f64| r.as_ref().map_or(f64::NAN, f);
    Ok(Row {
        case: name,
        reflectance: rho,
        albedo: om,
        kt_l,
        method: r.as_ref().map_or("failed", |r| &r.method).to_string(),
        iterations: r.as_ref().map_or(0, |r| r.iterations),
        relative_residual: num(|r| r.relative_residual),
        max_rel_error,
        energy_balance_error: num(|r| r.energy_balance_error),
        summation_defect: num(|r| r.summation_defect),
        passed: solved && max_rel_error <= cfg.tolerance,
    })
}

/// The CSV header.
pub const HEADER: &str = "case,reflectance,albedo,kt_l,method,iterations,relative_residual,max_rel_error,energy_balance_error,summation_defect,passed";

/// One CSV line.
pub fn csv_line(r: &Row) -> String {
    format!(
        "{},{},{},{:e},{},{},{:e},{:e},{:e},{:e},{}",
        r.case, r.reflectance, r.albedo, r.kt_l, r.method, r.iterations, r.relative_residual, r.max_rel_error, r.energy_balance_error, r.summation_defect, r.passed
    )
}

/// One table line (fixed columns).
pub fn table_line(r: &Row) -> String {
    format!(
        "{:<32} {:<12} {:>6} {:>10.2e} {:>12.2e} {:>12.2e} {:>10.2e} {}",
        r.case,
        r.method,
        r.iterations,
        r.relative_residual,
        r.max_rel_error,
        r.energy_balance_error,
        r.summation_defect,
        if r.passed { "ok" } else { "FAIL" }
    )
}

/// Runs the grid, prints the table, writes `OUT/stability.csv`.
pub fn run(cfg: &Config) -> anyhow::Result<()> {
    std::fs::create_dir_all(&cfg.out).with_context(|| cfg.out.display().to_string())?;
    let mut rows = vec![];
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "{:<32} {:<12} {:>6} {:>10} {:>12} {:>12} {:>10} result", "case", "method", "iters", "residual", "max|B-Eb|/Eb", "energy_err", "sum_defect")?;
    for &kt_l in &cfg.kt_l {
        let dir = cfg.out.join(format!("ktl{kt_l:e}"));
        std::fs::create_dir_all(&dir).with_context(|| dir.display().to_string())?;
        for &rho in &cfg.reflectance {
            for &om in &cfg.albedo {
                let row = run_case(cfg, &dir, rho, om, kt_l)?;
                writeln!(stdout, "{}", table_line(&row))?;
                rows.push(row);
            }
        }
    }
    let mut csv = String::from(HEADER);
    csv.push('\n');
    for r in &rows {
        csv.push_str(&csv_line(r));
        csv.push('\n');
    }
    let path = cfg.out.join("stability.csv");
    zonal_format::atomic::write_bytes_atomic(&path, csv.as_bytes()).with_context(|| path.display().to_string())?;
    let failed: Vec<&str> = rows.iter().filter(|r| !r.passed).map(|r| r.case.as_str()).collect();
    writeln!(stdout, "{} of {} cases within {:e}; table in {}", rows.len() - failed.len(), rows.len(), cfg.tolerance, path.display())?;
    if !failed.is_empty() {
        return Err(zonal_cli::Shortfall(format!("{} cases miss |B - Eb| / Eb <= {:e}: {}", failed.len(), cfg.tolerance, failed.join(", "))).into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_grid_scene_is_valid() {
        for rho in REFLECTANCE {
            for om in ALBEDO {
                for kt_l in KT_L {
                    let text = serde_json::to_string(&scene(rho, om, kt_l, 0.5, 64, "auto")).unwrap();
                    let p = PathBuf::from(format!("{}.json", case_name(rho, om, kt_l)));
                    let s = zonal_scene::LoadedScene::from_str(&p, &text).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                    assert_eq!(s.band_names(), vec!["L".to_string()]);
                }
            }
        }
        assert_eq!(case_name(0.99, 0.5, 1e-6), "rho0.99-om0.5-ktl1e-6");
    }

    #[test]
    fn csv_columns_match_the_header() {
        let r = Row { case: "c".into(), reflectance: 0.5, albedo: 0.99, kt_l: 100.0, method: "cg".into(), iterations: 7, relative_residual: 1e-11, max_rel_error: 2e-9, energy_balance_error: 3e-12, summation_defect: 1e-7, passed: true };
        let line = csv_line(&r);
        assert_eq!(line.split(',').count(), HEADER.split(',').count());
        assert_eq!(line, "c,0.5,0.99,1e2,cg,7,1e-11,2e-9,3e-12,1e-7,true");
        assert!(table_line(&r).ends_with(" ok"));
    }
}
