//! The exchange matrix over borrowed slices, so that the same kernels run over a `Vec` and over a
//! memory-mapped factors file; the dense kernels; and the one-pass analysis of the stored rows.
//!
//! G is stored f32 [N, N] (full symmetric rows), the weights and escape areas f64 [N]. Every
//! product accumulates in f64.

use crate::SolveError;
use rayon::prelude::*;

/// Rows below this count run on one thread (rayon's overhead dominates small products).
const PARALLEL_ROWS: usize = 256;

/// One exchange matrix with its row weights and escape areas, borrowed: dense rows, or the
/// blocks of a hierarchical file ([`Exchange::hierarchical`]).
#[derive(Clone, Copy, Debug)]
pub struct Exchange<'a> {
    /// N.
    pub n: usize,
    /// G, f32 [N, N] row-major, m^2 (empty for hierarchical factors).
    pub g: &'a [f32],
    /// The block operator of hierarchical factors (`None`: dense rows in `g`).
    pub blocks: Option<&'a zonal_core::hierarchy::BlockOperator>,
    /// Row weights `A_i` or `4 Kt V`, m^2.
    pub weight: &'a [f64],
    /// Per row, the part of the weight that reaches no element, m^2.
    pub escape: &'a [f64],
}

/// Lane-wise f64 dot product of an f32 row with an f64 vector. Eight independent accumulators
/// let the compiler vectorise without reassociating (no fast-math needed).
#[inline]
pub fn dot(g: &[f32], x: &[f64]) -> f64 {
    debug_assert_eq!(g.len(), x.len());
    let mut acc = [0.0f64; 8];
    let gc = g.chunks_exact(8);
    let xc = x.chunks_exact(8);
    let (gr, xr) = (gc.remainder(), xc.remainder());
    for (a, b) in gc.zip(xc) {
        for k in 0..8 {
            acc[k] += a[k] as f64 * b[k];
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (a, b) in gr.iter().zip(xr) {
        s += *a as f64 * b;
    }
    s
}

/// `sum_j g_j (xi - x_j)`: the difference form, free of cancellation when x is nearly uniform
/// (the isothermal and stiff cases). The self term drops out by itself (`xi - x_i = 0`).
#[inline]
pub fn dot_diff(g: &[f32], x: &[f64], xi: f64) -> f64 {
    let mut acc = [0.0f64; 8];
    let gc = g.chunks_exact(8);
    let xc = x.chunks_exact(8);
    let (gr, xr) = (gc.remainder(), xc.remainder());
    for (a, b) in gc.zip(xc) {
        for k in 0..8 {
            acc[k] += a[k] as f64 * (xi - b[k]);
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (a, b) in gr.iter().zip(xr) {
        s += *a as f64 * (xi - b);
    }
    s
}

/// Four rows at once against one pass over x (`diff`: the difference form with `xi[r]`; else
/// the plain product): x is read once for four rows, which lifts a memory-bound product.
#[inline]
fn dot4(g: [&[f32]; 4], x: &[f64], xi: Option<[f64; 4]>) -> [f64; 4] {
    let n = x.len();
    let mut acc = [[0.0f64; 4]; 4];
    let m = n - n % 4;
    let mut k = 0;
    match xi {
        None => {
            while k < m {
                for r in 0..4 {
                    for l in 0..4 {
                        acc[r][l] += g[r][k + l] as f64 * x[k + l];
                    }
                }
                k += 4;
            }
        }
        Some(c) => {
            while k < m {
                for r in 0..4 {
                    for l in 0..4 {
                        acc[r][l] += g[r][k + l] as f64 * (c[r] - x[k + l]);
                    }
                }
                k += 4;
            }
        }
    }
    let mut out = [0.0; 4];
    for r in 0..4 {
        let mut s = (acc[r][0] + acc[r][2]) + (acc[r][1] + acc[r][3]);
        for j in m..n {
            s += g[r][j] as f64 * xi.map_or(x[j], |c| c[r] - x[j]);
        }
        out[r] = s;
    }
    out
}

/// What one pass over the stored rows found.
#[derive(Clone, Debug, Default)]
pub struct RowStats {
    /// Per row, `sum_{j != i} G_ij` in f64.
    pub offdiag_sum: Vec<f64>,
    /// Per row, the stored self term `G_ii`.
    pub stored_diag: Vec<f64>,
    /// Largest `|sum_j G_ij + escape_i - W_i| / W_i` over rows with W > 0 (stored self terms).
    pub max_defect: f64,
    /// Off-diagonal entries below zero.
    pub negative: usize,
    /// Most negative off-diagonal entry relative to its row weight (0 when none).
    pub most_negative: f64,
}

impl<'a> Exchange<'a> {
    /// Checks the slice lengths.
    pub fn new(n: usize, g: &'a [f32], weight: &'a [f64], escape: &'a [f64]) -> Result<Self, SolveError> {
        if g.len() != n * n {
            return Err(SolveError::Shape { what: "g", got: g.len(), want: n * n });
        }
        if weight.len() != n {
            return Err(SolveError::Shape { what: "weight", got: weight.len(), want: n });
        }
        if escape.len() != n {
            return Err(SolveError::Shape { what: "escape", got: escape.len(), want: n });
        }
        Ok(Exchange { n, g, blocks: None, weight, escape })
    }

    /// Hierarchical factors: the block operator (which holds the weights) and the escape areas.
    pub fn hierarchical(op: &'a zonal_core::hierarchy::BlockOperator, escape: &'a [f64]) -> Result<Self, SolveError> {
        let n = op.n();
        if escape.len() != n {
            return Err(SolveError::Shape { what: "escape", got: escape.len(), want: n });
        }
        Ok(Exchange { n, g: &[], blocks: Some(op), weight: &op.weight, escape })
    }

    /// Whether G is stored as dense rows ([`Exchange::row`] is available).
    pub fn is_dense(&self) -> bool {
        self.blocks.is_none()
    }

    /// Row `i` of G.
    #[inline]
    pub fn row(&self, i: usize) -> &'a [f32] {
        &self.g[i * self.n..(i + 1) * self.n]
    }

    /// `y_i = (G x)_i` for every `i` in `rows` (y is indexed by position in `rows`).
    pub fn mul_rows(&self, rows: &[usize], x: &[f64], y: &mut [f64]) {
        self.rows_kernel(rows, x, y, false)
    }

    /// `y_i = sum_j G_ij (x_i - x_j)` for every `i` in `rows` (the off-diagonal Laplacian of G).
    pub fn diff_rows(&self, rows: &[usize], x: &[f64], y: &mut [f64]) {
        self.rows_kernel(rows, x, y, true)
    }

    fn rows_kernel(&self, rows: &[usize], x: &[f64], y: &mut [f64], diff: bool) {
        debug_assert_eq!(rows.len(), y.len());
        if let Some(op) = self.blocks {
            let mut all = vec![0.0; self.n];
            if diff {
                op.apply_diff(x, &mut all);
            } else {
                op.apply(x, &mut all);
            }
            for (v, &i) in y.iter_mut().zip(rows) {
                *v = all[i];
            }
            return;
        }
        let block = |(y, rows): (&mut [f64], &[usize])| {
            if rows.len() == 4 {
                let g = [self.row(rows[0]), self.row(rows[1]), self.row(rows[2]), self.row(rows[3])];
                let xi = diff.then(|| [x[rows[0]], x[rows[1]], x[rows[2]], x[rows[3]]]);
                y.copy_from_slice(&dot4(g, x, xi));
            } else {
                for (y, &i) in y.iter_mut().zip(rows) {
                    *y = if diff { dot_diff(self.row(i), x, x[i]) } else { dot(self.row(i), x) };
                }
            }
        };
        if rows.len() >= PARALLEL_ROWS {
            y.par_chunks_mut(4).zip(rows.par_chunks(4)).for_each(block);
        } else {
            y.chunks_mut(4).zip(rows.chunks(4)).for_each(block);
        }
    }

    /// One pass over the rows: off-diagonal sums, self terms, the summation defect, negative and
    /// non-finite entries.
    pub fn row_stats(&self) -> Result<RowStats, SolveError> {
        for i in 0..self.n {
            if !self.weight[i].is_finite() || self.weight[i] < 0.0 {
                return Err(SolveError::NonFinite { what: "weight", row: i });
            }
            if !self.escape[i].is_finite() {
                return Err(SolveError::NonFinite { what: "escape", row: i });
            }
        }
        if let Some(op) = self.blocks {
            return self.block_stats(op);
        }
        // Per row: (off-diagonal sum, self term, negatives, most negative relative, finite).
        let per_row = |i: usize| {
            let r = self.row(i);
            let mut neg = 0usize;
            let mut most_neg = 0.0f64;
            let mut finite = true;
            let mut sum = [0.0f64; 2];
            for (j, &v) in r.iter().enumerate() {
                if !v.is_finite() {
                    finite = false;
                }
                if j != i {
                    sum[j & 1] += v as f64;
                    if v < 0.0 {
                        neg += 1;
                        most_neg = most_neg.min(v as f64 / self.weight[i].max(f64::MIN_POSITIVE));
                    }
                }
            }
            (sum[0] + sum[1], r[i] as f64, neg, most_neg, finite)
        };
        let rows: Vec<_> = if self.n >= PARALLEL_ROWS { (0..self.n).into_par_iter().map(per_row).collect() } else { (0..self.n).map(per_row).collect() };
        let mut st = RowStats { offdiag_sum: Vec::with_capacity(self.n), stored_diag: Vec::with_capacity(self.n), ..Default::default() };
        for (i, (s, d, neg, mn, finite)) in rows.into_iter().enumerate() {
            if !finite {
                return Err(SolveError::NonFinite { what: "g", row: i });
            }
            let w = self.weight[i];
            if w > 0.0 {
                st.max_defect = st.max_defect.max(((s + d + self.escape[i]) - w).abs() / w);
            }
            st.negative += neg;
            st.most_negative = st.most_negative.min(mn);
            st.offdiag_sum.push(s);
            st.stored_diag.push(d);
        }
        Ok(st)
    }

    /// [`Exchange::row_stats`] of hierarchical factors: the row sums through the operator.
    fn block_stats(&self, op: &zonal_core::hierarchy::BlockOperator) -> Result<RowStats, SolveError> {
        if let Some(k) = op.g.iter().position(|v| !v.is_finite()) {
            return Err(SolveError::NonFinite { what: "g", row: k });
        }
        let mut st = RowStats { offdiag_sum: Vec::with_capacity(self.n), stored_diag: op.self_term.clone(), ..Default::default() };
        st.negative = op.g.iter().filter(|&&v| v < 0.0).count();
        for i in 0..self.n {
            let off = op.row_sum[i] - op.self_term[i];
            let w = self.weight[i];
            if w > 0.0 {
                st.max_defect = st.max_defect.max(((op.row_sum[i] + self.escape[i]) - w).abs() / w);
            }
            st.offdiag_sum.push(off);
        }
        Ok(st)
    }

    /// The largest reciprocity defect `|G_ij - G_ji| / min(W_i, W_j)` over pairs with both
    /// weights positive, in cache-friendly tiles (0 for hierarchical factors: one block serves
    /// both directions).
    pub fn reciprocity_defect(&self) -> f64 {
        if self.blocks.is_some() {
            return 0.0;
        }
        const T: usize = 64;
        let n = self.n;
        let tiles: Vec<usize> = (0..n.div_ceil(T)).collect();
        let tile_row = |&bi: &usize| {
            let mut worst = 0.0f64;
            for bj in bi..n.div_ceil(T) {
                for i in bi * T..((bi + 1) * T).min(n) {
                    let wi = self.weight[i];
                    let j0 = if bi == bj { i + 1 } else { bj * T };
                    for j in j0..((bj + 1) * T).min(n) {
                        let (a, b) = (self.g[i * n + j] as f64, self.g[j * n + i] as f64);
                        if a != b {
                            let w = wi.min(self.weight[j]);
                            if w > 0.0 {
                                worst = worst.max((a - b).abs() / w);
                            }
                        }
                    }
                }
            }
            worst
        };
        if n >= PARALLEL_ROWS {
            tiles.par_iter().map(tile_row).reduce(|| 0.0, f64::max)
        } else {
            tiles.iter().map(tile_row).fold(0.0, f64::max)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_and_diff_match_naive() {
        let n = 37;
        let g: Vec<f32> = (0..n).map(|j| (j as f32 * 0.37).sin().abs()).collect();
        let x: Vec<f64> = (0..n).map(|j| 1.0 + (j as f64 * 0.11).cos()).collect();
        let naive: f64 = g.iter().zip(&x).map(|(a, b)| *a as f64 * b).sum();
        assert!((dot(&g, &x) - naive).abs() < 1e-13 * naive.abs());
        let xi = 1.3;
        let naive_d: f64 = g.iter().zip(&x).map(|(a, b)| *a as f64 * (xi - b)).sum();
        assert!((dot_diff(&g, &x, xi) - naive_d).abs() < 1e-13);
    }

    #[test]
    fn four_row_kernels_match_one_row_kernels() {
        let n = 23;
        let g: Vec<f32> = (0..n * n).map(|k| ((k * 7919) % 101) as f32 / 101.0).collect();
        let (w, e) = (vec![1.0; n], vec![0.0; n]);
        let ex = Exchange::new(n, &g, &w, &e).unwrap();
        let x: Vec<f64> = (0..n).map(|j| 0.5 + (j as f64).sqrt()).collect();
        let rows: Vec<usize> = (0..n).filter(|i| i % 3 != 1).collect();
        let (mut y, mut d) = (vec![0.0; rows.len()], vec![0.0; rows.len()]);
        ex.mul_rows(&rows, &x, &mut y);
        ex.diff_rows(&rows, &x, &mut d);
        for (p, &i) in rows.iter().enumerate() {
            assert!((y[p] - dot(ex.row(i), &x)).abs() < 1e-12 * y[p].abs());
            assert!((d[p] - dot_diff(ex.row(i), &x, x[i])).abs() < 1e-12 * y[p].abs());
        }
    }

    #[test]
    fn row_stats_and_reciprocity() {
        // Two patches of area 1 facing each other fully, plus a perturbed copy.
        let g = vec![0.0f32, 1.0, 1.0, 0.0];
        let (w, e) = (vec![1.0, 1.0], vec![0.0, 0.0]);
        let x = Exchange::new(2, &g, &w, &e).unwrap();
        let st = x.row_stats().unwrap();
        assert_eq!(st.offdiag_sum, vec![1.0, 1.0]);
        assert_eq!(st.max_defect, 0.0);
        assert_eq!(x.reciprocity_defect(), 0.0);
        let g2 = vec![0.0f32, 1.0, 0.75, 0.0];
        let x2 = Exchange::new(2, &g2, &w, &e).unwrap();
        assert_eq!(x2.reciprocity_defect(), 0.25);
        assert_eq!(x2.row_stats().unwrap().max_defect, 0.25);
        let bad = vec![0.0f32, f32::NAN, 1.0, 0.0];
        assert!(matches!(Exchange::new(2, &bad, &w, &e).unwrap().row_stats(), Err(SolveError::NonFinite { what: "g", row: 0 })));
        assert!(matches!(Exchange::new(3, &g, &w, &e), Err(SolveError::Shape { what: "g", .. })));
    }
}
