//! `zonal-solver`: the zonal method's per-band radiosity solve (docs/model.md section 3; the seed's eqs.
//! 15 and 16), stable on the stiff and extreme cases of docs/model.md section 6.
//!
//! Overview of types:
//! - [`Exchange`]: one exchange matrix over borrowed slices (a `Vec` or a memory-mapped
//!   `zonal_format::factors::Factors`), with the dense f32 x f64 kernels.
//! - [`BandInput`]: one band's reflectances, albedos and sources; [`System`]: the assembled
//!   system, with the summation rules restored in f64, the eliminated elements moved to the
//!   right-hand side, and a singular system refused.
//! - [`methods`]: Gauss-Seidel, Jacobi and preconditioned conjugate gradients.
//! - [`solve`]: all of it for one band, returning an [`Outcome`] with the residual history and
//!   the power budget ([`Energy`]).
//! - [`synthetic`]: exactly conserving, symmetric test systems (closed boxes with a medium) for
//!   tests and benchmarks.
//!
//! **Architecture Invariant:** this crate does no I/O; the `zonal-solve` tool maps the files and
//! writes the artifacts.
#![deny(missing_docs)]

mod error;
pub mod exchange;
pub mod hierarchical;
pub mod methods;
pub mod synthetic;
pub mod system;

pub use error::SolveError;
pub use exchange::Exchange;
pub use methods::Limits;
pub use system::{BandInput, Eliminated, Energy, System};

/// Conjugate gradients need G symmetric to this fraction of the smaller row weight (f32 rounding
/// of a symmetric matrix gives 0; estimator noise left after smoothing is far larger than this
/// only when reciprocity was not restored).
pub const SYMMETRY_LIMIT: f64 = 1e-5;

/// The linear solver: the scene's own type (one definition, one set of names, also zonal-solve's
/// `--method` value type).
pub use zonal_scene::SolveMethod as Method;

/// Solver settings.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    /// The method.
    pub method: Method,
    /// Tolerance and iteration cap.
    pub limits: Limits,
}

impl Default for Settings {
    fn default() -> Self {
        Settings { method: Method::Auto, limits: Limits { tolerance: 1e-8, max_iterations: 100_000 } }
    }
}

/// The result of one band's solve.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// Radiosity per element (patches first), W/m^2.
    pub radiosity: Vec<f64>,
    /// Incident flux density per element, `H = W^-1 G B` (W/m^2): `B = e + R H` on every solved
    /// row (see [`System::incident`]).
    pub incident: Vec<f64>,
    /// The part of `incident` that arrives in one transfer from emitting patches,
    /// `H^(1) = W^-1 G e_P` with `e_P` the patch emission (zones' own emission is not in it).
    pub incident_direct: Vec<f64>,
    /// The method that ran (never `Auto`).
    pub method: Method,
    /// Iterations (sweeps, or matrix products for CG).
    pub iterations: usize,
    /// The true relative residual reached, `|W^-1 (b - A B)| / |W^-1 b|`.
    pub relative_residual: f64,
    /// Whether it reached the tolerance.
    pub converged: bool,
    /// Relative residual per iteration.
    pub history: Vec<f64>,
    /// The power budget.
    pub energy: Energy,
    /// Elements that needed no solve, with why (count per reason, in [`Eliminated`] order:
    /// black patches, absorbing zones, zero weight).
    pub eliminated: [usize; 3],
    /// Largest relative summation defect of the stored rows.
    pub summation_defect: f64,
    /// Whether the self terms were restored from conservation.
    pub restored: bool,
    /// Largest reciprocity defect `|G_ij - G_ji| / min(W_i, W_j)`.
    pub reciprocity_defect: f64,
    /// Negative off-diagonal entries.
    pub negative_entries: usize,
}

/// Solves one band: `x` its exchange matrix, `input` its materials.
pub fn solve(x: Exchange, input: &BandInput, settings: &Settings) -> Result<Outcome, SolveError> {
    solve_observed(x, input, settings, &|_, _| {})
}

/// [`solve`], calling `observe(iteration, relative_residual)` after every iteration.
pub fn solve_observed(x: Exchange, input: &BandInput, settings: &Settings, observe: &dyn Fn(usize, f64)) -> Result<Outcome, SolveError> {
    let sys = System::new(x, input)?;
    let reciprocity_defect = x.reciprocity_defect();
    let symmetric = reciprocity_defect <= SYMMETRY_LIMIT;
    let method = match settings.method {
        Method::Auto if symmetric => Method::Cg,
        Method::Auto => {
            log::warn!("exchange areas are not symmetric (defect {reciprocity_defect:.2e} > {SYMMETRY_LIMIT:.0e}): using Gauss-Seidel instead of conjugate gradients");
            Method::GaussSeidel
        }
        Method::Cg if !symmetric => return Err(SolveError::NotSymmetric { defect: reciprocity_defect, limit: SYMMETRY_LIMIT }),
        m => m,
    };
    if !x.is_dense() && method == Method::GaussSeidel {
        return Err(SolveError::NeedsRows { method: method.name() });
    }
    if !sys.restored {
        log::warn!("the stored exchange rows conserve only to {:.2e} of their weight (> {:.0e}): self terms kept as stored; the energy balance shows the defect", sys.stats.max_defect, system::RESTORE_TOLERANCE);
    }
    let run = if sys.active.is_empty() {
        methods::Run { radiosity: sys.start(), iterations: 0, relative_residual: 0.0, converged: true, history: vec![] }
    } else {
        match method {
            Method::GaussSeidel => methods::gauss_seidel(&sys, settings.limits, observe),
            Method::Jacobi => methods::jacobi(&sys, settings.limits, observe),
            Method::Cg | Method::Auto => methods::cg(&sys, settings.limits, observe)?,
        }
    };
    let energy = sys.energy(&run.radiosity, input.patches);
    let incident = sys.incident(&run.radiosity, true);
    let patch_emission: Vec<f64> = (0..sys.n()).map(|i| if i < input.patches { sys.e[i] } else { 0.0 }).collect();
    let incident_direct = sys.incident(&patch_emission, false);
    let mut eliminated = [0usize; 3];
    for e in sys.eliminated.iter().flatten() {
        eliminated[*e as usize] += 1;
    }
    Ok(Outcome {
        radiosity: run.radiosity,
        incident,
        incident_direct,
        method,
        iterations: run.iterations,
        relative_residual: run.relative_residual,
        converged: run.converged,
        history: run.history,
        energy,
        eliminated,
        summation_defect: sys.stats.max_defect,
        restored: sys.restored,
        reciprocity_defect,
        negative_entries: sys.stats.negative,
    })
}

#[cfg(test)]
mod tests;
