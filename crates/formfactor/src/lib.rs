//! `zonal-formfactor`: the direct exchange areas `SiSj`, `SiVk` and `VkVm` (docs/model.md section 2,
//! seed eqs. 20, 22, 25) of every pair of elements, self terms included.
//!
//! Overview of types:
//! - [`Settings`] and [`Method`]: the estimator and its parameters (`rays` is the default, the
//!   seed's `hemicube` is the other).
//! - [`compute`] estimates a range of rows of `G` for every band matrix and returns [`RawRows`]:
//!   `g` in f32 as stored, `weight` and `escape` in f64. Rays conserve each row by construction:
//!   `sum_j G_ij + escape_i = weight_i` before rounding to f32.
//! - [`smooth::smooth`] restores reciprocity (a symmetric `G`) on a full set of rows while keeping
//!   every row's summation rule; [`merge`] joins shards (`--rows`) before smoothing, so that a
//!   sharded run gives bit-identical factors to an unsharded one.
//! - [`analytic`]: closed-form configuration factors and exact polygon factors, for tests.
//!
//! Matrices: one per distinct set of zone extinctions across bands ([`band_matrices`]); grey media
//! (or no media) need one.
//!
//! Units: exchange areas and weights in m^2 (`A_i` for a patch, `4 Kt_k V_k` for a zone).
#![deny(missing_docs)]

pub mod analytic;
pub mod hemicube;
pub mod hierarchy;
pub mod rays;
pub mod smooth;
mod transport;
#[cfg(test)]
mod validation;

use std::ops::Range;
use zonal_core::Elements;

/// The estimator (the scene's type: one definition, one set of names).
pub use zonal_scene::FormFactorMethod as Method;
/// Estimator settings: the scene's `discretisation.formfactors` type itself (one default each).
pub use zonal_scene::FormFactorSettings as Settings;

/// Errors of the estimators.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The elements are inconsistent.
    #[error("the elements are inconsistent: {0}; re-run zonal-voxelize")]
    Elements(String),
    /// A bad row range.
    #[error("row range {start}..{end} is not inside 0..{n}; give --rows A..B with A < B <= {n}")]
    Rows {
        /// Start.
        start: usize,
        /// End.
        end: usize,
        /// Element count.
        n: usize,
    },
    /// A bad setting.
    #[error("{0}")]
    Settings(String),
    /// Shards that do not fit together.
    #[error("cannot merge: {0}")]
    Merge(String),
    /// The hierarchy needs more blocks than allowed.
    #[error("the hierarchy needs more than {limit} blocks")]
    TooManyBlocks {
        /// The limit.
        limit: usize,
    },
}

/// Rows of the exchange-area matrices as estimated (before smoothing) or after it.
#[derive(Clone, Debug, PartialEq)]
pub struct RawRows {
    /// Number of patches P.
    pub patches: usize,
    /// Number of zones Z.
    pub zones: usize,
    /// Number of matrices M.
    pub matrices: usize,
    /// For each band, its matrix.
    pub band_matrix: Vec<u32>,
    /// Rows held.
    pub rows: Range<usize>,
    /// f32 [M, rows, N]: G (m^2).
    pub g: Vec<f32>,
    /// f64 [M, rows]: weights (m^2).
    pub weight: Vec<f64>,
    /// f64 [M, rows]: what each row sends to no element (m^2).
    pub escape: Vec<f64>,
}

impl RawRows {
    /// N = P + Z.
    pub fn n(&self) -> usize {
        self.patches + self.zones
    }
    /// Row `i` (global index) of matrix `m`.
    pub fn row(&self, m: usize, i: usize) -> &[f32] {
        let n = self.n();
        let r = self.rows.len();
        let k = i - self.rows.start;
        &self.g[(m * r + k) * n..(m * r + k + 1) * n]
    }
    /// The summation-rule defects `1 - (sum_j G_ij + escape_i) / weight_i` of every row with a
    /// positive weight, summed in f64 from the stored f32: `(max |d|, mean |d|)`.
    pub fn row_sum_defects(&self) -> (f64, f64) {
        let r = self.rows.len();
        let (mut max, mut sum, mut count) = (0.0f64, 0.0, 0usize);
        for m in 0..self.matrices {
            for k in 0..r {
                let w = self.weight[m * r + k];
                if w <= 0.0 {
                    continue;
                }
                let s: f64 = self.row(m, self.rows.start + k).iter().map(|&x| x as f64).sum::<f64>() + self.escape[m * r + k];
                let d = (1.0 - s / w).abs();
                max = max.max(d);
                sum += d;
                count += 1;
            }
        }
        (max, if count > 0 { sum / count as f64 } else { 0.0 })
    }
}

/// Statistics of an estimation run (for the report).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stats {
    /// Rays traced (closest-hit queries).
    pub rays: u64,
    /// 3D-DDA steps (zone cells crossed).
    pub grid_steps: u64,
    /// Root mean square over rows of the binomial standard error of a row of F,
    /// `sqrt(sum_j F_ij (1 - F_ij) / n)`: an upper bound on the error of independent sampling
    /// (stratification does better). `None` for the hemi-cube.
    pub standard_error: Option<f64>,
    /// Seconds spent estimating.
    pub seconds: f64,
}

/// Groups bands by their extinction: bands whose every zone has the same Kt share a matrix.
/// Returns the matrix of each band and, per matrix, the Kt of every zone.
pub fn band_matrices(e: &Elements) -> (Vec<u32>, Vec<Vec<f64>>) {
    let z = e.zone_count();
    let column = |b: usize| -> Vec<f64> { (0..z).map(|k| e.kt(k, b)).collect() };
    let groups = zonal_core::group_bands(e.band_count(), usize::MAX, |a, b| (0..z).all(|k| e.kt(k, a).to_bits() == e.kt(k, b).to_bits()));
    let mut map = vec![0u32; e.band_count()];
    for (m, g) in groups.iter().enumerate() {
        for &b in g {
            map[b] = m as u32;
        }
    }
    let mut kts: Vec<Vec<f64>> = groups.iter().map(|g| column(g[0])).collect();
    if kts.is_empty() {
        kts.push(vec![0.0; z]);
    }
    (map, kts)
}

/// The bytes [`compute`] allocates for rows `rows` of `e`: the `f32` exchange rows of every band
/// matrix, their weights and escapes, twice when several matrices are estimated together (rows
/// are estimated element-major, then regrouped matrix-major).
pub fn predicted_bytes(e: &Elements, rows: &Range<usize>) -> u64 {
    let m = band_matrices(e).1.len() as u64;
    let (r, n) = (rows.len() as u64, e.element_count() as u64);
    let copies = if m > 1 { 2 } else { 1 };
    zonal_core::memory::product(&[m, r, n, 4, copies]).saturating_add(zonal_core::memory::product(&[m, r, 16, copies]))
}

fn check(e: &Elements, s: &Settings, rows: &Range<usize>) -> Result<(), Error> {
    e.check_shapes().map_err(Error::Elements)?;
    let n = e.element_count();
    if rows.start >= rows.end && n > 0 || rows.end > n {
        return Err(Error::Rows { start: rows.start, end: rows.end, n });
    }
    if let Err((field, why)) = s.check() {
        return Err(Error::Settings(format!("discretisation.formfactors.{field} {why}")));
    }
    if e.zone_kt.iter().any(|&k| !(k >= 0.0 && k.is_finite())) {
        return Err(Error::Elements("a zone has a negative or non-finite Kt".into()));
    }
    Ok(())
}

/// Estimates rows `rows` of every band matrix of `e` (not smoothed). `progress` is called with
/// the number of rows finished since its last call.
pub fn compute(e: &Elements, s: &Settings, rows: Range<usize>, progress: &(dyn Fn(u64) + Sync)) -> Result<(RawRows, Stats), Error> {
    check(e, s, &rows)?;
    let t0 = std::time::Instant::now();
    let (mut out, mut stats) = match s.method {
        Method::Rays => rays::estimate(e, s, rows, progress),
        Method::Hemicube => hemicube::estimate(e, s, rows, progress),
    };
    stats.seconds = t0.elapsed().as_secs_f64();
    out.g.shrink_to_fit();
    Ok((out, stats))
}

/// Joins shards (any order) into one set of rows `0..N`; they must come from the same elements and
/// cover every row exactly once.
pub fn merge(mut shards: Vec<RawRows>) -> Result<RawRows, Error> {
    shards.sort_by_key(|s| s.rows.start);
    let Some(first) = shards.first() else { return Err(Error::Merge("no shards given".into())) };
    let (p, z, m, bm) = (first.patches, first.zones, first.matrices, first.band_matrix.clone());
    let n = p + z;
    let mut next = 0;
    for s in &shards {
        if (s.patches, s.zones, s.matrices) != (p, z, m) || s.band_matrix != bm {
            return Err(Error::Merge("the shards were computed from different elements".into()));
        }
        if s.rows.start != next {
            return Err(Error::Merge(format!("rows {next}..{} are missing or given twice (next shard starts at row {})", s.rows.start.max(next), s.rows.start)));
        }
        next = s.rows.end;
    }
    if next != n {
        return Err(Error::Merge(format!("rows {next}..{n} are missing")));
    }
    let mut g = Vec::with_capacity(m * n * n);
    let mut weight = Vec::with_capacity(m * n);
    let mut escape = Vec::with_capacity(m * n);
    for mi in 0..m {
        for s in &shards {
            let r = s.rows.len();
            g.extend_from_slice(&s.g[mi * r * n..(mi + 1) * r * n]);
            weight.extend_from_slice(&s.weight[mi * r..(mi + 1) * r]);
            escape.extend_from_slice(&s.escape[mi * r..(mi + 1) * r]);
        }
    }
    Ok(RawRows { patches: p, zones: z, matrices: m, band_matrix: bm, rows: 0..n, g, weight, escape })
}

/// Assembles per-row results, laid out `[rows][M][N]` / `[rows][M]`, into [`RawRows`].
pub(crate) fn assemble(e: &Elements, band_matrix: Vec<u32>, rows: Range<usize>, m: usize, g_rm: Vec<f32>, w_rm: Vec<f64>, esc_rm: Vec<f64>) -> RawRows {
    let n = e.element_count();
    let r = rows.len();
    let (g, weight, escape) = if m == 1 {
        (g_rm, w_rm, esc_rm)
    } else {
        let mut g = vec![0f32; m * r * n];
        let mut w = vec![0f64; m * r];
        let mut es = vec![0f64; m * r];
        for k in 0..r {
            for mi in 0..m {
                g[(mi * r + k) * n..(mi * r + k + 1) * n].copy_from_slice(&g_rm[(k * m + mi) * n..(k * m + mi + 1) * n]);
                w[mi * r + k] = w_rm[k * m + mi];
                es[mi * r + k] = esc_rm[k * m + mi];
            }
        }
        (g, w, es)
    };
    RawRows { patches: e.patch_count(), zones: e.zone_count(), matrices: m, band_matrix, rows, g, weight, escape }
}
