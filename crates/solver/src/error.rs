//! The solver's error type.

/// Why a band could not be solved. Shortfalls (a tolerance not reached) are not errors: they are
/// reported in [`crate::Outcome::converged`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SolveError {
    /// A hierarchical factors file that cannot be used as it is; the message names the file and
    /// the fix.
    #[error("{0}")]
    Factors(String),
    /// An input array has the wrong length.
    #[error("{what} has {got} entries, expected {want} (the elements and factors files do not belong together: re-run zonal-formfactors on these elements)")]
    Shape {
        /// Which array.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length the element count implies.
        want: usize,
    },
    /// A reflectance, albedo, emission or weight is out of range or not finite.
    #[error("element {element} ({kind}): {what} = {value} is outside {range}; fix the scene's material or medium")]
    OutOfRange {
        /// Element index (patches first, then zones).
        element: usize,
        /// `patch` or `zone`.
        kind: &'static str,
        /// The quantity.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        range: &'static str,
    },
    /// The exchange matrix or the escape areas hold a NaN or an infinity.
    #[error("the exchange factors hold a non-finite value ({what}) in row {row}: the factors file is corrupt or the estimator failed; re-run zonal-formfactors")]
    NonFinite {
        /// Which array (`g`, `escape`, `weight`).
        what: &'static str,
        /// The row.
        row: usize,
    },
    /// The factors' weights disagree with the elements' areas and volumes.
    #[error("element {element}: the factors give weight {factors} m^2 but the elements give {elements} m^2 (A or 4 Kt V): the factors were computed for other elements or another Kt; re-run zonal-formfactors")]
    WeightMismatch {
        /// Element index.
        element: usize,
        /// Weight stored with the factors.
        factors: f64,
        /// Weight implied by the elements.
        elements: f64,
    },
    /// The system has no unique solution: a group of elements keeps all its energy.
    #[error("the system is singular: {count} elements (the first is element {first}) reflect or scatter everything they receive (reflectance or albedo 1) and exchange with nothing that absorbs or lets energy escape (lost fraction {lost:.1e} of their weight, below {threshold:.0e}), so energy never leaves and the radiosity is undefined; lower a reflectance or albedo below 1, add an absorber, or open the enclosure")]
    Singular {
        /// Elements in the closed, lossless group.
        count: usize,
        /// The first of them.
        first: usize,
        /// The fraction of their weight that is lost (absorbed or escaped).
        lost: f64,
        /// The threshold below which a group counts as lossless.
        threshold: f64,
    },
    /// Conjugate gradients were asked for but the matrix is not symmetric enough.
    #[error("conjugate gradients need symmetric exchange areas, but G_ij and G_ji differ by up to {defect:.2e} of the smaller row weight (limit {limit:.0e}): use --method gauss-seidel, or re-run zonal-formfactors so that reciprocity is restored")]
    NotSymmetric {
        /// Largest relative reciprocity defect.
        defect: f64,
        /// The limit.
        limit: f64,
    },
    /// Conjugate gradients met a direction of non-positive curvature.
    #[error("conjugate gradients found the system not positive definite (p.Sp = {curvature:.3e} at iteration {iteration}): the exchange rows gain energy (largest summation defect {defect:.2e} of the row weight, negative entries {negative}); use --method gauss-seidel or re-run zonal-formfactors with more rays")]
    Indefinite {
        /// The curvature found.
        curvature: f64,
        /// The iteration.
        iteration: usize,
        /// The largest relative summation defect.
        defect: f64,
        /// Number of negative off-diagonal entries.
        negative: usize,
    },
    /// A method that sweeps stored rows was asked for on hierarchical factors.
    #[error("{method} sweeps stored rows, but these factors are hierarchical (blocks of clusters, no rows): use --method cg (the default) or jacobi")]
    NeedsRows {
        /// The method asked for.
        method: &'static str,
    },
}
