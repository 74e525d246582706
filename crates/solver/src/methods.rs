//! The iterative methods: Gauss-Seidel (the seed's choice), Jacobi, and preconditioned conjugate
//! gradients on the symmetric form `(R^-1 W - G) B = R^-1 W e`.
//!
//! Each method works on the full radiosity vector (eliminated elements hold `B = e` throughout),
//! records one relative residual per iteration, and stops on the *true* residual (recomputed in
//! the difference form of [`crate::system`]) so that an estimate that drifts never ends a solve.

use crate::exchange::dot;
use crate::system::System;
use crate::SolveError;

/// Every method calls its `observe(iteration, relative_residual)` after each iteration (for a
/// progress bar).
///
/// Iteration limits and the tolerance.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Stop when the relative residual is below this.
    pub tolerance: f64,
    /// Give up after this many iterations (sweeps, or matrix products for CG).
    pub max_iterations: usize,
}

/// What a method returns.
#[derive(Clone, Debug)]
pub struct Run {
    /// The full radiosity vector.
    pub radiosity: Vec<f64>,
    /// Iterations done.
    pub iterations: usize,
    /// The true relative residual reached.
    pub relative_residual: f64,
    /// Whether it is below the tolerance.
    pub converged: bool,
    /// The relative residual after each iteration (the method's own estimate; the true one at
    /// restarts and at the end).
    pub history: Vec<f64>,
}

/// Gauss-Seidel: `B_i <- (b_i + R_i sum_{j != i} G_ij B_j) / A_ii`, in element order. The
/// residual estimate of a sweep is `A_ii (B_i_new - B_i_old)` per row.
pub fn gauss_seidel(s: &System, lim: Limits, observe: &dyn Fn(usize, f64)) -> Run {
    let mut bv = s.start();
    let mut history = vec![];
    let w = s.x.weight;
    let mut it = 0;
    let mut truth = s.true_residual(&bv);
    if truth < lim.tolerance {
        return Run { radiosity: bv, iterations: 0, relative_residual: truth, converged: true, history };
    }
    while it < lim.max_iterations {
        it += 1;
        let mut sq = 0.0;
        for (p, &i) in s.active.iter().enumerate() {
            let row = s.x.row(i);
            // Off-diagonal sum in two ranges: subtracting the self term from a full product
            // would cancel for thick zones, whose self term dominates.
            let off = dot(&row[..i], &bv[..i]) + dot(&row[i + 1..], &bv[i + 1..]);
            // The eliminated columns are inside `off` (their B is e), so use W e, not b.
            let new = (w[i] * s.e[i] + s.r[i] * off) / s.a_diag[p];
            let ri = s.a_diag[p] * (new - bv[i]);
            sq += (ri / w[i]).powi(2);
            bv[i] = new;
        }
        let est = if s.b_norm > 0.0 { sq.sqrt() / s.b_norm } else { sq.sqrt() };
        history.push(est);
        observe(it, est);
        if est < lim.tolerance {
            truth = s.true_residual(&bv);
            if truth < lim.tolerance {
                break;
            }
        }
    }
    truth = s.true_residual(&bv);
    if let Some(h) = history.last_mut() {
        *h = truth;
    }
    Run { radiosity: bv, iterations: it, relative_residual: truth, converged: truth < lim.tolerance, history }
}

/// Jacobi: `B <- B + D^-1 (b - A B)`, the residual computed exactly each iteration in the
/// difference form.
pub fn jacobi(s: &System, lim: Limits, observe: &dyn Fn(usize, f64)) -> Run {
    let mut bv = s.start();
    let m = s.active.len();
    let (mut r, mut l) = (vec![0.0; m], vec![0.0; m]);
    let mut history = vec![];
    let mut it = 0;
    loop {
        s.residual(&bv, &mut r, &mut l);
        let rel = s.relative(&r);
        if it > 0 {
            history.push(rel);
            observe(it, rel);
        }
        if rel < lim.tolerance || it >= lim.max_iterations {
            return Run { radiosity: bv, iterations: it, relative_residual: rel, converged: rel < lim.tolerance, history };
        }
        it += 1;
        for (p, &i) in s.active.iter().enumerate() {
            bv[i] += r[p] / s.a_diag[p];
        }
    }
}

/// Conjugate gradients with the diagonal (Jacobi) preconditioner on `S = R^-1 A`,
/// `S p = W (1 - R) / R p + sum_j G_ij (p_i - p_j) + leak p` over the solved rows (p = 0 on
/// eliminated ones). S is symmetric when G is, and positive definite unless the system is
/// singular (refused before). The recursive residual is checked against the true one before
/// stopping; when they part, CG restarts from the current iterate.
pub fn cg(s: &System, lim: Limits, observe: &dyn Fn(usize, f64)) -> Result<Run, SolveError> {
    let n = s.n();
    let m = s.active.len();
    let w = s.x.weight;
    let mut bv = s.start();
    let mut history = vec![];
    // Diagonal of S: a sum of non-negative terms (no cancellation).
    let sdiag: Vec<f64> = s.active.iter().zip(&s.a_diag).map(|(&i, &a)| a / s.r[i]).collect();
    let (mut r, mut l) = (vec![0.0; m], vec![0.0; m]);
    s.residual(&bv, &mut r, &mut l);
    let mut truth = s.relative(&r);
    let mut best = truth;
    let (mut z, mut q) = (vec![0.0; m], vec![0.0; m]);
    let mut pfull = vec![0.0; n];
    let mut it = 0;
    let mut restarts = 0;
    // Restart (or start) from the true residual, in the symmetric form: r_s = R^-1 r.
    'outer: while truth >= lim.tolerance && it < lim.max_iterations {
        for (p, &i) in s.active.iter().enumerate() {
            r[p] /= s.r[i];
            z[p] = r[p] / sdiag[p];
            pfull[i] = z[p];
        }
        let mut rz: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
        while it < lim.max_iterations {
            it += 1;
            // q = S p.
            s.x.diff_rows(&s.active, &pfull, &mut q);
            for (p, &i) in s.active.iter().enumerate() {
                q[p] += (w[i] * (1.0 - s.r[i]) / s.r[i] + s.leak[i]) * pfull[i];
            }
            let pq: f64 = s.active.iter().zip(&q).map(|(&i, &v)| pfull[i] * v).sum();
            if pq <= 0.0 || !pq.is_finite() {
                if rz == 0.0 {
                    break;
                }
                return Err(SolveError::Indefinite { curvature: pq, iteration: it, defect: s.stats.max_defect, negative: s.stats.negative });
            }
            let alpha = rz / pq;
            let mut sq = 0.0;
            for (p, &i) in s.active.iter().enumerate() {
                bv[i] += alpha * pfull[i];
                r[p] -= alpha * q[p];
                sq += (s.r[i] * r[p] / w[i]).powi(2);
            }
            let est = if s.b_norm > 0.0 { sq.sqrt() / s.b_norm } else { sq.sqrt() };
            history.push(est);
            observe(it, est);
            if est < lim.tolerance {
                break;
            }
            for p in 0..m {
                z[p] = r[p] / sdiag[p];
            }
            let rz_new: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
            let beta = rz_new / rz;
            rz = rz_new;
            for (p, &i) in s.active.iter().enumerate() {
                pfull[i] = z[p] + beta * pfull[i];
            }
        }
        s.residual(&bv, &mut r, &mut l);
        truth = s.relative(&r);
        if let Some(h) = history.last_mut() {
            *h = truth;
        }
        if truth < lim.tolerance {
            break 'outer;
        }
        // The recursive residual parted from the true one: restart, unless restarts stopped
        // helping (the attainable accuracy is reached).
        restarts += 1;
        if truth > 0.5 * best && restarts > 3 || restarts > 50 {
            break;
        }
        best = best.min(truth);
    }
    Ok(Run { radiosity: bv, iterations: it, relative_residual: truth, converged: truth < lim.tolerance, history })
}

