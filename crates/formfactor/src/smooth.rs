//! Reciprocity-restoring smoothing that keeps the summation rules.
//!
//! Estimated rows conserve (`sum_j G_ij + e_i = w_i`) but are not symmetric (`G_ij != G_ji` by
//! noise). We take the weighted least-squares adjustment of the exchange areas, in the spirit of
//! Larsen & Howell (1985) and Lawson (1995):
//!
//! ```text
//! minimise   sum_{i<=j} (G'_ij - S_ij)^2 / V_ij  +  sum_i (e'_i - e_i)^2 / V_ei
//! subject to G' symmetric,  sum_j G'_ij + e'_i = w_i  for every row i,
//! ```
//!
//! where `S_ij` is the variance-weighted mean of the pair's two estimates. Row i estimates
//! `G_ij` from `n` rays of weight `w_i / n`, each depositing a fraction of about `d_j` when it
//! meets element j (`d_j = 1` for a patch: a ray hits or misses it; for a zone, the fraction a
//! ray crossing it deposits, estimated by the zone's own re-absorption `G_jj / w_j`), so its
//! variance is about `w_i d_j G_ij / n`, and
//!
//! ```text
//! S_ij = (w_j d_i G_ij + w_i d_j G_ji) / (w_j d_i + w_i d_j).
//! ```
//!
//! For two patches of equal area it is the plain average; a zone of thin medium takes its
//! factors with patches from the patches' rows (whose every ray deposits a little), a thick zone
//! (`4 Kt V` much larger than a patch's area) from the patches' rows too. `V_ij = S_ij h_ij`,
//! `h_ij = (w_i d_j)(w_j d_i) / (w_i d_j + w_j d_i)`, is the variance of `S_ij` (up to a common
//! factor) and `V_ei = w_i e_i` that of the escape: a zero stays zero, and each value moves in
//! proportion to its own uncertainty (a precise zone-patch factor is not dragged by the noise of
//! the patch-patch factors in the same row). The escape (the black environment) takes part like
//! one more element without a reciprocity constraint. With Lagrange multipliers `lambda_i`:
//!
//! ```text
//! G'_ij = S_ij + V_ij (lambda_i + lambda_j)  (i != j),   G'_ii = S_ii + V_ii lambda_i,   e'_i = e_i + V_ei lambda_i
//! (D + V_off) lambda = w - s - e,   D = diag(sum_j V_ij + V_ei),  s_i = sum_j S_ij
//! ```
//!
//! The matrix is symmetric and positive definite whenever each connected set of elements has an
//! odd cycle, a self term or an escape (`x^T A x = sum (V_ii + V_ei) x_i^2 + 1/2 sum_{i!=j} V_ij
//! (x_i + x_j)^2`), which holds for every enclosure; we solve it with Jacobi-preconditioned
//! conjugate gradients in f64. A closed row (`e_i = 0`) stays closed. `G'` is written once per pair
//! to both triangles, so the stored f32 matrix is exactly symmetric.

use crate::RawRows;
use rayon::prelude::*;

/// What the smoothing did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SmoothStats {
    /// Largest `|G_ij - G_ji| / min(w_i, w_j)` before (a defect in F units).
    pub reciprocity_defect_max_before: f64,
    /// The same after (0: the stored matrix is symmetric).
    pub reciprocity_defect_max_after: f64,
    /// Largest `|lambda_i| h`-scaled adjustment relative to the row weight.
    pub adjustment_max: f64,
    /// Conjugate-gradient iterations (summed over matrices).
    pub iterations: u32,
    /// Factors that the adjustment would have made negative (set to 0; never seen in practice).
    pub clamped: u64,
}

/// Largest reciprocity defect of matrix `m` of a full set of rows.
pub fn reciprocity_defect(f: &RawRows, m: usize) -> f64 {
    let n = f.n();
    let w = &f.weight[m * n..(m + 1) * n];
    let g = &f.g[m * n * n..(m + 1) * n * n];
    (0..n)
        .into_par_iter()
        .map(|i| {
            let mut d = 0.0f64;
            for j in i + 1..n {
                let den = w[i].min(w[j]);
                if den > 0.0 {
                    d = d.max((g[i * n + j] as f64 - g[j * n + i] as f64).abs() / den);
                }
            }
            d
        })
        .reduce(|| 0.0, f64::max)
}

/// Smooths a full set of rows (`0..N`) in place; see the module documentation.
///
/// # Panics
/// When `f` does not hold every row.
pub fn smooth(f: &mut RawRows) -> SmoothStats {
    let n = f.n();
    assert!(f.rows == (0..n), "smoothing needs every row");
    let mut st = SmoothStats::default();
    for m in 0..f.matrices {
        st.reciprocity_defect_max_before = st.reciprocity_defect_max_before.max(reciprocity_defect(f, m));
        let (it, lmax, clamped) = smooth_one(&mut f.g[m * n * n..(m + 1) * n * n], &f.weight[m * n..(m + 1) * n], &mut f.escape[m * n..(m + 1) * n], f.patches);
        st.iterations += it;
        st.adjustment_max = st.adjustment_max.max(lmax);
        st.clamped += clamped;
        st.reciprocity_defect_max_after = st.reciprocity_defect_max_after.max(reciprocity_defect(f, m));
    }
    st
}

fn smooth_one(g: &mut [f32], w: &[f64], e: &mut [f64], patches: usize) -> (u32, f64, u64) {
    let n = w.len();
    if n == 0 {
        return (0, 0.0, 0);
    }
    // Deposit fraction of a ray meeting each element (see the module documentation).
    let d: Vec<f64> = (0..n).map(|i| if i < patches { 1.0 } else if w[i] > 0.0 { (g[i * n + i] as f64 / w[i]).clamp(1e-300, 1.0) } else { 1e-300 }).collect();
    // S: the variance-weighted mean of each pair's two estimates, stored in place.
    for i in 0..n {
        for j in i + 1..n {
            let (a, b) = (w[j] * d[i], w[i] * d[j]);
            let s = if a + b > 0.0 { (a * g[i * n + j] as f64 + b * g[j * n + i] as f64) / (a + b) } else { 0.0 } as f32;
            g[i * n + j] = s;
            g[j * n + i] = s;
        }
    }
    let g: &mut [f32] = g;
    // Variance scale of each S_ij: the two estimates' variances w_i d_j S and w_j d_i S combined
    // harmonically, V_ij = S_ij h_ij; the escape's is w_i e_i (a ray escapes or not).
    let h = |i: usize, j: usize| {
        let (a, b) = (w[i] * d[j], w[j] * d[i]);
        if a + b > 0.0 {
            a * b / (a + b)
        } else {
            0.0
        }
    };
    let (lambda, iters) = {
        let gs: &[f32] = g;
        let vmul = |x: &[f64], y: &mut [f64]| {
            y.par_iter_mut().enumerate().for_each(|(i, yi)| {
                let row = &gs[i * n..(i + 1) * n];
                *yi = row.iter().enumerate().map(|(j, &a)| if a != 0.0 { a as f64 * h(i, j) * x[j] } else { 0.0 }).sum::<f64>();
            });
        };
        let ones = vec![1.0; n];
        let s: Vec<f64> = (0..n).map(|i| gs[i * n..(i + 1) * n].iter().map(|&v| v as f64).sum()).collect();
        let mut vsum = vec![0.0; n];
        vmul(&ones, &mut vsum);
        let ve: Vec<f64> = (0..n).map(|i| w[i] * e[i]).collect();
        let vdiag: Vec<f64> = (0..n).map(|i| gs[i * n + i] as f64 * h(i, i)).collect();
        // Active rows: positive weight and something to adjust.
        let active: Vec<bool> = (0..n).map(|i| w[i] > 0.0 && vsum[i] + ve[i] > 0.0).collect();
        let dg: Vec<f64> = (0..n).map(|i| if active[i] { vsum[i] + ve[i] - vdiag[i] } else { 1.0 }).collect();
        let b: Vec<f64> = (0..n).map(|i| if active[i] { w[i] - s[i] - e[i] } else { 0.0 }).collect();
        // A x = (Vsum + Ve - diag V) x + V x on the active rows.
        let apply = |x: &[f64], y: &mut [f64]| {
            vmul(x, y);
            for i in 0..n {
                y[i] = if active[i] { y[i] + dg[i] * x[i] } else { x[i] };
            }
        };
        let precond: Vec<f64> = (0..n).map(|i| if active[i] { 1.0 / (dg[i] + vdiag[i]) } else { 1.0 }).collect();
        let mut lambda = vec![0.0; n];
        let mut iters = 0;
        let bnorm = b.iter().map(|v| v * v).sum::<f64>().sqrt();
        if bnorm > 0.0 {
            let wnorm = w.iter().map(|v| v * v).sum::<f64>().sqrt();
            let mut r = b.clone();
            let mut z: Vec<f64> = r.iter().zip(&precond).map(|(a, p)| a * p).collect();
            let mut p = z.clone();
            let mut rz: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
            let mut ap = vec![0.0; n];
            for _ in 0..(10 * n).clamp(50, 2000) {
                apply(&p, &mut ap);
                let pap: f64 = p.iter().zip(&ap).map(|(a, b)| a * b).sum();
                if !(pap > 0.0) {
                    break;
                }
                let alpha = rz / pap;
                for i in 0..n {
                    lambda[i] += alpha * p[i];
                    r[i] -= alpha * ap[i];
                }
                iters += 1;
                let rn = r.iter().map(|v| v * v).sum::<f64>().sqrt();
                if rn <= 1e-15 * wnorm {
                    break;
                }
                for i in 0..n {
                    z[i] = r[i] * precond[i];
                }
                let rz_new: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
                let beta = rz_new / rz;
                rz = rz_new;
                for i in 0..n {
                    p[i] = z[i] + beta * p[i];
                }
            }
        }
        for i in 0..n {
            e[i] += ve[i] * lambda[i];
        }
        (lambda, iters)
    };
    // Write G' once per pair into both triangles.
    let mut clamped = 0u64;
    let mut lmax = 0.0f64;
    for i in 0..n {
        for j in i..n {
            let sij = g[i * n + j] as f64;
            let dv = if i == j { sij * h(i, i) * lambda[i] } else { sij * h(i, j) * (lambda[i] + lambda[j]) };
            if sij > 0.0 {
                lmax = lmax.max((dv / sij).abs());
            }
            let v = sij + dv;
            let v = if v < 0.0 {
                clamped += 1;
                0.0
            } else {
                v
            } as f32;
            g[i * n + j] = v;
            g[j * n + i] = v;
        }
    }
    (iters, lmax, clamped)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random conserving, non-symmetric set of rows.
    fn noisy(n: usize, open: bool) -> RawRows {
        let mut s = 99u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut base = vec![0.0; n * n];
        for i in 0..n {
            for j in i..n {
                let v = if (i + j) % 5 == 3 { 0.0 } else { rnd() };
                base[i * n + j] = v;
                base[j * n + i] = v;
            }
        }
        let mut g = vec![0f32; n * n];
        let mut w = vec![0.0; n];
        let mut e = vec![0.0; n];
        for i in 0..n {
            let mut sum = 0.0;
            for j in 0..n {
                let v = base[i * n + j] * (1.0 + 0.05 * (rnd() - 0.5));
                g[i * n + j] = v as f32;
                sum += g[i * n + j] as f64;
            }
            e[i] = if open && i % 3 == 0 { 0.2 * rnd() } else { 0.0 };
            w[i] = sum + e[i];
        }
        RawRows { patches: n, zones: 0, matrices: 1, band_matrix: vec![0], rows: 0..n, g, weight: w, escape: e }
    }

    #[test]
    fn smoothing_symmetrises_and_keeps_row_sums() {
        for open in [false, true] {
            let mut f = noisy(40, open);
            let zeros: Vec<usize> = (0..1600).filter(|&k| f.g[k] == 0.0).collect();
            let closed: Vec<usize> = (0..40).filter(|&i| f.escape[i] == 0.0).collect();
            let st = smooth(&mut f);
            assert!(st.reciprocity_defect_max_before > 1e-3);
            assert_eq!(st.reciprocity_defect_max_after, 0.0);
            assert_eq!(st.clamped, 0);
            let (max, _) = f.row_sum_defects();
            // f32 storage of G: about 1e-7 relative per row.
            assert!(max < 1e-6, "row sum defect {max}");
            // Zeros stay zero, closed rows stay closed, the adjustment is of the noise's size.
            assert!(zeros.iter().all(|&k| f.g[k] == 0.0));
            assert!(closed.iter().all(|&i| f.escape[i] == 0.0));
            assert!(st.adjustment_max < 0.05, "{st:?}");
        }
    }
}
