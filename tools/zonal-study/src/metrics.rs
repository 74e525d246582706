//! Error measures and the K-views analysis, on plain numbers (unit-tested on synthetic data).

/// Root mean square difference over all values.
pub fn rmse(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let s: f64 = a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).powi(2)).sum();
    (s / a.len().max(1) as f64).sqrt()
}

/// Relative mean absolute error `sum |a - b| / sum |b|` (b is the reference).
pub fn rel_mae(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let num: f64 = a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).abs()).sum();
    let den: f64 = b.iter().map(|&y| (y as f64).abs()).sum();
    num / den
}

/// Relative RMS error against the *expected* reference, corrected for the reference's own noise:
/// `sqrt(max(0, mean((a - b)^2 - se^2))) / mean(|b|)`, where `se` is the reference's standard
/// error per value. `E[(a - b)^2] = (a - mu)^2 + se^2` when the reference `b` is an unbiased
/// estimate of `mu` with variance `se^2` independent of `a`, so the sum is an unbiased estimate
/// of the squared distance to `mu`: the curve does not level off at the reference's noise floor.
/// Also returns the uncorrected relative RMS error.
pub fn rel_rmse_corrected(a: &[f32], b: &[f32], se: &[f32]) -> (f64, f64) {
    assert!(a.len() == b.len() && b.len() == se.len());
    let n = a.len().max(1) as f64;
    let (mut d2, mut s2, mut m) = (0.0f64, 0.0f64, 0.0f64);
    for ((&x, &y), &s) in a.iter().zip(b).zip(se) {
        d2 += (x as f64 - y as f64).powi(2);
        s2 += (s as f64).powi(2);
        m += (y as f64).abs();
    }
    let m = m / n;
    (((d2 - s2).max(0.0) / n).sqrt() / m, (d2 / n).sqrt() / m)
}

/// The same correction for element radiosities: `sqrt(max(0, sum (B - B_ref)^2 - se^2) / sum B_ref^2)`
/// over all elements and bands (bright elements weigh most; no floor is needed).
pub fn element_rel_rms_corrected(b: &[f64], b_ref: &[f64], se: &[f64]) -> f64 {
    assert!(b.len() == b_ref.len() && b_ref.len() == se.len());
    let (mut d2, mut r2) = (0.0, 0.0);
    for ((&x, &r), &s) in b.iter().zip(b_ref).zip(se) {
        d2 += (x - r).powi(2) - s * s;
        r2 += r * r;
    }
    (d2.max(0.0) / r2).sqrt()
}

/// Relative errors of element radiosities against a reference: `(max, mean, counted)` of
/// `|B - B_ref| / B_ref` over the values whose reference exceeds `floor` times the reference
/// mean (darker elements' relative errors are noise over nothing and are not counted).
pub fn element_errors(b: &[f64], b_ref: &[f64], floor: f64) -> (f64, f64, usize) {
    assert_eq!(b.len(), b_ref.len());
    let mean_ref = b_ref.iter().sum::<f64>() / b_ref.len().max(1) as f64;
    let (mut mx, mut sum, mut n) = (0.0f64, 0.0, 0usize);
    for (&x, &r) in b.iter().zip(b_ref) {
        if r > floor * mean_ref && r > 0.0 {
            let e = (x - r).abs() / r;
            mx = mx.max(e);
            sum += e;
            n += 1;
        }
    }
    (mx, if n > 0 { sum / n as f64 } else { f64::NAN }, n)
}

/// A measured point: run time and error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Seconds.
    pub seconds: f64,
    /// Error (same measure for every point of a curve).
    pub error: f64,
}

/// The time a method needs to reach error `target`, interpolated log-log between the measured
/// points of its curve (sorted by time); `None` when no point reaches it.
pub fn time_at_error(curve: &[Point], target: f64) -> Option<f64> {
    let mut c: Vec<Point> = curve.iter().copied().filter(|p| p.seconds > 0.0 && p.error > 0.0).collect();
    c.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
    if let Some(first) = c.first() {
        if first.error <= target {
            return Some(first.seconds);
        }
    }
    for w in c.windows(2) {
        let (p, q) = (w[0], w[1]);
        if q.error <= target && p.error > target {
            let (lp, lq) = (p.error.ln(), q.error.ln());
            let f = (target.ln() - lp) / (lq - lp);
            return Some((p.seconds.ln() + f * (q.seconds.ln() - p.seconds.ln())).exp());
        }
    }
    None
}

/// K views at equal error: the zonal method pays `setup` (voxelize, factors, solve) once and
/// `per_view` per render; the reference pays `reference_per_view` (its time to reach the zonal
/// error on one view) for each. Returns `(K, zonal seconds, reference seconds)`.
pub fn k_views(setup: f64, per_view: f64, reference_per_view: f64, ks: &[u32]) -> Vec<(u32, f64, f64)> {
    ks.iter().map(|&k| (k, setup + k as f64 * per_view, k as f64 * reference_per_view)).collect()
}

/// The smallest K at which the zonal method is faster, if any (`setup / (ref - per_view)`).
pub fn break_even(setup: f64, per_view: f64, reference_per_view: f64) -> Option<f64> {
    if reference_per_view > per_view {
        Some(setup / (reference_per_view - per_view))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_measures() {
        let b = [1.0f32, 2.0, 3.0, 4.0];
        let a = [1.5f32, 2.0, 2.0, 4.0];
        assert!((rmse(&a, &b) - (0.25f64 + 1.0).sqrt() / 2.0).abs() < 1e-12);
        assert!((rel_mae(&a, &b) - 1.5 / 10.0).abs() < 1e-12);
        assert_eq!(rmse(&b, &b), 0.0);
    }

    #[test]
    fn element_measures_skip_dark_references() {
        let r = [1.0, 2.0, 1e-6, 1.0];
        let b = [1.1, 1.0, 5.0, 1.0];
        let (mx, mean, n) = element_errors(&b, &r, 0.01);
        assert_eq!(n, 3);
        assert!((mx - 0.5).abs() < 1e-12);
        assert!((mean - 0.2).abs() < 1e-12);
    }

    #[test]
    fn time_at_error_interpolates_log_log() {
        // error = 1 / sqrt(t): at error 0.1, t = 100.
        let c: Vec<Point> = [1.0, 10.0, 1000.0].iter().map(|&t: &f64| Point { seconds: t, error: 1.0 / t.sqrt() }).collect();
        assert!((time_at_error(&c, 0.1).unwrap() - 100.0).abs() < 1e-9);
        assert_eq!(time_at_error(&c, 1e-3), None);
        assert_eq!(time_at_error(&c, 2.0), Some(1.0));
    }

    #[test]
    fn k_views_break_even() {
        let kv = k_views(10.0, 1.0, 3.0, &[1, 5, 10]);
        assert_eq!(kv, vec![(1, 11.0, 3.0), (5, 15.0, 15.0), (10, 20.0, 30.0)]);
        assert_eq!(break_even(10.0, 1.0, 3.0), Some(5.0));
        assert_eq!(break_even(10.0, 3.0, 1.0), None);
    }
    #[test]
    fn noise_correction_removes_the_reference_floor() {
        // Truth mu = 1 everywhere; the candidate is off by 0.01; the reference carries noise of
        // standard error 0.05 (deterministic +-0.05 pattern, so its mean square is exactly 0.0025).
        let n = 10_000;
        let a = vec![1.01f32; n];
        let b: Vec<f32> = (0..n).map(|i| if i % 2 == 0 { 1.05 } else { 0.95 }).collect();
        let se = vec![0.05f32; n];
        let (c, raw) = rel_rmse_corrected(&a, &b, &se);
        assert!((c - 0.01).abs() < 1e-4, "{c}");
        assert!((raw - (0.0025f64 + 0.0001).sqrt()).abs() < 1e-4, "{raw}");
        let bf: Vec<f64> = b.iter().map(|&x| x as f64).collect();
        let af: Vec<f64> = a.iter().map(|&x| x as f64).collect();
        let sf = vec![0.05; n];
        assert!((element_rel_rms_corrected(&af, &bf, &sf) - 0.01).abs() < 2e-4);
    }
}
