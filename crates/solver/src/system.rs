//! One band's system, assembled from the exchange matrix and the band's materials (docs/model.md section 3,
//! the seed's eqs. 15 and 16):
//!
//! ```text
//! (W - R G) B = W e,   W = diag(A_i ; 4 Kt_k V_k),  R = diag(rho_i ; Om_k),  e = (E_i ; (1 - Om_k) E_k)
//! ```
//!
//! **Restoring the summation rules.** G is stored f32, so a closed enclosure's rows sum to `W`
//! only to about 1e-7; at R = 0.999999 that defect becomes an error of ~0.1 in B. When every stored
//! row conserves to within [`RESTORE_TOLERANCE`] of its weight, the self term `G_ii` is replaced by
//! the value conservation implies, `D_i = W_i - sum_{j != i} G_ij - escape_i`, with the sum in f64.
//! Only the diagonal changes, so symmetry is kept; every row of a closed enclosure then sums to
//! its weight in f64 arithmetic. The solver never forms `D_i` in a difference, though: writing
//! `leak_i = W_i - D_i - sum_{j != i} G_ij` (= `escape_i` once restored),
//!
//! ```text
//! (A B)_i = (1 - R_i) W_i B_i + R_i ( sum_{j != i} G_ij (B_i - B_j) + leak_i B_i )
//! ```
//!
//! which is free of cancellation for the nearly uniform B of stiff cases: the isothermal check
//! B = Eb gives `(1 - R) W Eb` exactly. Likewise the diagonal of the symmetric form,
//! `R^-1 W - G_ii = W (1 - R) / R + sum_{j != i} G_ij + leak_i`, is a sum of non-negative terms.
//!
//! **Elimination.** Elements with R = 0 (black patches, zones with albedo 0) or weight 0 need no
//! solve: `B = e`. Their exchange with the rest moves to the right-hand side,
//! `b_i = W_i e_i + R_i sum_{j eliminated} G_ij e_j`.
//!
//! **Residual.** The relative residual is `|W^-1 (b - A B)|_2 / |W^-1 b|_2` over the solved rows:
//! a residual in flux density (W/m^2), so that a zone of tiny weight counts as much as a wall,
//! and, because the smallest eigenvalue of `W^-1 A` is about `1 - max R` while `W^-1 b` scales
//! with `1 - R` too, a relative residual `t` bounds the relative error in B by about `t`.

use crate::exchange::{Exchange, RowStats};
use crate::SolveError;

/// The self terms are restored from conservation when every row's stored sum is within this
/// fraction of its weight. f32 storage alone leaves about 1e-7; the ray estimator conserves exactly
/// before rounding; a larger defect is estimator error that restoring would hide in the self terms,
/// so then the rows are used as stored and the energy balance shows the defect.
pub const RESTORE_TOLERANCE: f64 = 1e-3;

/// A group of elements that loses less than this fraction of its weight is lossless: singular.
pub const SINGULAR_THRESHOLD: f64 = 1e-12;

/// The factors' weights must match the elements' to this relative tolerance.
pub const WEIGHT_TOLERANCE: f64 = 1e-6;

/// One band's materials in the global element order (patches first, then zones).
#[derive(Clone, Debug, PartialEq)]
pub struct BandInput {
    /// Number of patches P (for messages: elements below P are patches).
    pub patches: usize,
    /// R: reflectance of patches, albedo of zones, in [0, 1].
    pub reflect: Vec<f64>,
    /// e: the emitted part of B: `E_i` for patches, `(1 - Om_k) E_k` for zones (W/m^2).
    pub source: Vec<f64>,
}

impl BandInput {
    /// The band's R and e from explicit per-element values: `emission` is `E_i` for patches and
    /// `E_k` for zones (the zone emits `4 Ka E V`); it is checked for range.
    pub fn new(patches: usize, reflect: Vec<f64>, emission: Vec<f64>) -> Result<Self, SolveError> {
        if emission.len() != reflect.len() {
            return Err(SolveError::Shape { what: "emission", got: emission.len(), want: reflect.len() });
        }
        let kind = |i: usize| if i < patches { "patch" } else { "zone" };
        let mut source = emission;
        for (i, (r, e)) in reflect.iter().zip(source.iter_mut()).enumerate() {
            let what = if i < patches { "reflectance" } else { "albedo" };
            if !(r.is_finite() && (0.0..=1.0).contains(r)) {
                return Err(SolveError::OutOfRange { element: i, kind: kind(i), what, value: *r, range: "[0, 1]" });
            }
            if !(e.is_finite() && *e >= 0.0) {
                return Err(SolveError::OutOfRange { element: i, kind: kind(i), what: "emission", value: *e, range: "[0, inf)" });
            }
            if i >= patches {
                // A zone's source term: 4 Kt V B = 4 Ka V E + Om (G B), so e = (1 - Om) E.
                *e *= 1.0 - r;
            }
        }
        Ok(BandInput { patches, reflect, source })
    }

    /// Band `b` of `elements`.
    pub fn from_elements(elements: &zonal_core::Elements, b: usize) -> Result<Self, SolveError> {
        let nb = elements.band_count();
        let (p, z) = (elements.patch_count(), elements.zone_count());
        let mut reflect = Vec::with_capacity(p + z);
        let mut emission = Vec::with_capacity(p + z);
        for i in 0..p {
            reflect.push(elements.patch_reflectance[i * nb + b]);
            emission.push(elements.patch_emission[i * nb + b]);
        }
        for k in 0..z {
            reflect.push(elements.zone_albedo[k * nb + b]);
            emission.push(elements.zone_emission[k * nb + b]);
        }
        Self::new(p, reflect, emission)
    }

    /// N.
    pub fn n(&self) -> usize {
        self.reflect.len()
    }
}

/// Checks that the factors' weights are the elements' `A_i` and `4 Kt V` of band `b`.
pub fn check_weights(elements: &zonal_core::Elements, b: usize, weight: &[f64]) -> Result<(), SolveError> {
    if weight.len() != elements.element_count() {
        return Err(SolveError::Shape { what: "weight", got: weight.len(), want: elements.element_count() });
    }
    for (i, &w) in weight.iter().enumerate() {
        let we = elements.weight(i, b);
        if (w - we).abs() > WEIGHT_TOLERANCE * w.abs().max(we.abs()) {
            return Err(SolveError::WeightMismatch { element: i, factors: w, elements: we });
        }
    }
    Ok(())
}

/// Why an element needed no solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Eliminated {
    /// A patch of reflectance 0: B = E.
    BlackPatch,
    /// A zone of albedo 0: B = E.
    AbsorbingZone,
    /// Weight 0 (a degenerate patch, a zone with Kt = 0 in this band): it exchanges nothing, B = e.
    ZeroWeight,
}

/// One band's assembled system.
pub struct System<'a> {
    /// The exchange matrix.
    pub x: Exchange<'a>,
    /// R per element.
    pub r: Vec<f64>,
    /// e per element.
    pub e: Vec<f64>,
    /// The solved rows, ascending.
    pub active: Vec<usize>,
    /// Per element: why it needed no solve, or `None` when solved.
    pub eliminated: Vec<Option<Eliminated>>,
    /// Per element: `leak_i = W_i - G_ii - sum_{j != i} G_ij` with the self term in use
    /// (`escape_i` when restored).
    pub leak: Vec<f64>,
    /// Per element: the self term in use (restored or stored).
    pub diag: Vec<f64>,
    /// Per solved row (by position in `active`): `A_ii = (1 - R) W + R (sum_{j != i} G_ij + leak)`.
    pub a_diag: Vec<f64>,
    /// Per solved row (by position): the right-hand side with eliminated elements moved over.
    pub b: Vec<f64>,
    /// `|W^-1 b|_2` over the solved rows.
    pub b_norm: f64,
    /// The row analysis.
    pub stats: RowStats,
    /// Whether the self terms were restored from conservation.
    pub restored: bool,
}

impl<'a> System<'a> {
    /// Assembles band `input` over `x`: analyses the rows, restores the summation rules when they
    /// hold to [`RESTORE_TOLERANCE`], eliminates what needs no solve, and refuses a singular
    /// system.
    pub fn new(x: Exchange<'a>, input: &BandInput) -> Result<Self, SolveError> {
        let n = x.n;
        if input.n() != n {
            return Err(SolveError::Shape { what: "materials", got: input.n(), want: n });
        }
        let stats = x.row_stats()?;
        // Hierarchical rows conserve only in the mean over a cluster (the weights share a block's
        // exchange): the summation rule is always restored from the escapes, and the defect
        // (how unevenly the blocks share) is reported.
        let restored = stats.max_defect <= RESTORE_TOLERANCE || !x.is_dense();
        let (mut leak, mut diag) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for i in 0..n {
            if restored {
                leak.push(x.escape[i]);
                diag.push(x.weight[i] - stats.offdiag_sum[i] - x.escape[i]);
            } else {
                leak.push(x.weight[i] - stats.stored_diag[i] - stats.offdiag_sum[i]);
                diag.push(stats.stored_diag[i]);
            }
        }
        let eliminated: Vec<Option<Eliminated>> = (0..n)
            .map(|i| {
                if x.weight[i] == 0.0 {
                    Some(Eliminated::ZeroWeight)
                } else if input.reflect[i] == 0.0 {
                    Some(if i < input.patches { Eliminated::BlackPatch } else { Eliminated::AbsorbingZone })
                } else {
                    None
                }
            })
            .collect();
        let active: Vec<usize> = (0..n).filter(|&i| eliminated[i].is_none()).collect();
        let (r, e) = (input.reflect.clone(), input.source.clone());
        // Move the eliminated elements' exchange to the right-hand side: b_i = W e + R G_ie e_e.
        let any_elim = active.len() < n;
        let mut ge = vec![0.0; active.len()];
        if any_elim && !active.is_empty() {
            let e_elim: Vec<f64> = (0..n).map(|j| if eliminated[j].is_some() { e[j] } else { 0.0 }).collect();
            x.mul_rows(&active, &e_elim, &mut ge);
        }
        let mut b = Vec::with_capacity(active.len());
        let mut a_diag = Vec::with_capacity(active.len());
        let mut sq = 0.0;
        for (p, &i) in active.iter().enumerate() {
            let w = x.weight[i];
            let bi = w * e[i] + r[i] * ge[p];
            sq += (bi / w) * (bi / w);
            b.push(bi);
            a_diag.push((1.0 - r[i]) * w + r[i] * (stats.offdiag_sum[i] + leak[i]));
        }
        let sys = System { x, r, e, active, eliminated, leak, diag, a_diag, b, b_norm: sq.sqrt(), stats, restored };
        sys.check_singular()?;
        Ok(sys)
    }

    /// N.
    pub fn n(&self) -> usize {
        self.x.n
    }

    /// Refuses a group of solved elements that keeps all its energy: every one has R = 1 (to
    /// [`SINGULAR_THRESHOLD`]), no leak, and it exchanges only within the group.
    fn check_singular(&self) -> Result<(), SolveError> {
        let n = self.n();
        let w = self.x.weight;
        // Own loss in the symmetric form: W (1 - R) / R + leak (what leaves without reaching
        // another element).
        let own_loss = |i: usize| w[i] * (1.0 - self.r[i]) / self.r[i] + self.leak[i];
        let candidate: Vec<bool> = (0..n).map(|i| self.eliminated[i].is_none() && own_loss(i) <= SINGULAR_THRESHOLD * w[i]).collect();
        if !candidate.iter().any(|&c| c) {
            return Ok(());
        }
        if !self.x.is_dense() {
            // No rows to walk: all lossless candidates taken as one group; what they pass to the
            // others (G 1_others) leaves it.
            let others: Vec<f64> = (0..n).map(|i| if candidate[i] { 0.0 } else { 1.0 }).collect();
            let all: Vec<usize> = (0..n).collect();
            let mut out = vec![0.0; n];
            self.x.mul_rows(&all, &others, &mut out);
            let (mut lost, mut weight, mut count, mut first) = (0.0, 0.0, 0usize, usize::MAX);
            for i in (0..n).filter(|&i| candidate[i]) {
                lost += own_loss(i) + out[i];
                weight += w[i];
                count += 1;
                first = first.min(i);
            }
            if lost <= SINGULAR_THRESHOLD * weight {
                return Err(SolveError::Singular { count, first, lost: lost / weight, threshold: SINGULAR_THRESHOLD });
            }
            return Ok(());
        }
        let mut seen = vec![false; n];
        for start in 0..n {
            if !candidate[start] || seen[start] {
                continue;
            }
            // Breadth-first over the lossless candidates; energy passed to anything else leaves.
            let (mut queue, mut head) = (vec![start], 0);
            seen[start] = true;
            let (mut lost, mut weight) = (0.0, 0.0);
            while head < queue.len() {
                let i = queue[head];
                head += 1;
                lost += own_loss(i);
                weight += w[i];
                for (j, &g) in self.x.row(i).iter().enumerate() {
                    if j == i || g == 0.0 {
                        continue;
                    }
                    if candidate[j] {
                        if !seen[j] {
                            seen[j] = true;
                            queue.push(j);
                        }
                    } else {
                        lost += g as f64;
                    }
                }
            }
            if lost <= SINGULAR_THRESHOLD * weight {
                return Err(SolveError::Singular { count: queue.len(), first: start, lost: lost / weight, threshold: SINGULAR_THRESHOLD });
            }
        }
        Ok(())
    }

    /// The full radiosity vector for a start: `B = e` everywhere.
    pub fn start(&self) -> Vec<f64> {
        self.e.clone()
    }

    /// `r = b - A B` over the solved rows (by position), in the cancellation-free difference form;
    /// `ldiff` receives `sum_j G_ij (B_i - B_j)` of each solved row.
    pub fn residual(&self, bvec: &[f64], r: &mut [f64], ldiff: &mut [f64]) {
        self.x.diff_rows(&self.active, bvec, ldiff);
        for (p, &i) in self.active.iter().enumerate() {
            let w = self.x.weight[i];
            // b_i already holds the eliminated columns; ldiff counts them as G_ij (B_i - e_j), so
            // add their G_ij e_j back by using W e (not b) here: A B over all columns.
            r[p] = w * self.e[i] - (1.0 - self.r[i]) * w * bvec[i] - self.r[i] * (ldiff[p] + self.leak[i] * bvec[i]);
        }
    }

    /// `|W^-1 r|_2 / |W^-1 b|_2` for a residual `r` over the solved rows (by position).
    pub fn relative(&self, r: &[f64]) -> f64 {
        let sq: f64 = self.active.iter().zip(r).map(|(&i, &v)| (v / self.x.weight[i]).powi(2)).sum();
        if self.b_norm > 0.0 {
            sq.sqrt() / self.b_norm
        } else {
            sq.sqrt()
        }
    }

    /// The true relative residual of `bvec`.
    pub fn true_residual(&self, bvec: &[f64]) -> f64 {
        let m = self.active.len();
        let (mut r, mut l) = (vec![0.0; m], vec![0.0; m]);
        self.residual(bvec, &mut r, &mut l);
        self.relative(&r)
    }

    /// The incident flux density of every element for a radiosity vector `x` (W/m^2):
    /// `H_i = (G x)_i / W_i` with the self terms in use (restored or stored), 0 for an element of
    /// weight 0. For a patch it is its irradiance, for a zone one quarter of the incident
    /// radiation over 4 pi. At a solution, `B_i = e_i + R_i H_i(B)` on every solved row.
    ///
    /// `uniform_form`: evaluate `(G x)_i` as `diag_i x_i + sum_{j != i} G_ij x_j` through the
    /// cancellation-free difference form `W x_i - sum_j G_ij (x_i - x_j) - leak_i x_i` (exact for a
    /// nearly uniform x, the stiff cases); otherwise as a plain product (for sparse x such as the
    /// emission of a few patches).
    pub fn incident(&self, x: &[f64], uniform_form: bool) -> Vec<f64> {
        let n = self.n();
        let all: Vec<usize> = (0..n).collect();
        let mut y = vec![0.0; n];
        if uniform_form {
            self.x.diff_rows(&all, x, &mut y);
            for i in 0..n {
                y[i] = self.x.weight[i] * x[i] - y[i] - self.leak[i] * x[i];
            }
        } else {
            self.x.mul_rows(&all, x, &mut y);
            for i in 0..n {
                // The stored self term is in the product; use the one in effect.
                y[i] += (self.diag[i] - self.stats.stored_diag[i]) * x[i];
            }
        }
        for i in 0..n {
            let w = self.x.weight[i];
            y[i] = if w > 0.0 { y[i] / w } else { 0.0 };
        }
        y
    }

    /// The power budget of a solution (W).
    pub fn energy(&self, bvec: &[f64], patches: usize) -> Energy {
        let n = self.n();
        let all: Vec<usize> = (0..n).collect();
        let mut ldiff = vec![0.0; n];
        self.x.diff_rows(&all, bvec, &mut ldiff);
        let mut en = Energy::default();
        for i in 0..n {
            let w = self.x.weight[i];
            // Incident power (G B)_i = W B - sum_j G_ij (B_i - B_j) - leak B, then absorbed (1 - R).
            let incident = w * bvec[i] - ldiff[i] - self.leak[i] * bvec[i];
            let absorbed = (1.0 - self.r[i]) * incident;
            en.emitted_power += w * self.e[i];
            if i < patches {
                en.absorbed_by_surfaces += absorbed;
            } else {
                en.absorbed_by_zones += absorbed;
            }
            en.escaped_power += self.x.escape[i] * bvec[i];
        }
        en.absorbed_power = en.absorbed_by_surfaces + en.absorbed_by_zones;
        let out = en.absorbed_power + en.escaped_power;
        en.energy_balance_error = if en.emitted_power > 0.0 { (en.emitted_power - out).abs() / en.emitted_power } else { out.abs() };
        en
    }
}

/// A solution's power budget (W).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energy {
    /// `sum W e`: `A E` of patches plus `4 Ka V E` of zones.
    pub emitted_power: f64,
    /// Absorbed by surfaces and zones together.
    pub absorbed_power: f64,
    /// Absorbed by surfaces.
    pub absorbed_by_surfaces: f64,
    /// Absorbed by zones.
    pub absorbed_by_zones: f64,
    /// Through openings: `sum escape_i B_i`.
    pub escaped_power: f64,
    /// `|emitted - absorbed - escaped| / emitted`.
    pub energy_balance_error: f64,
}
