//! Closed-form segment integrals along a ray through one zone (seed eq. 13 and 33).
//!
//! Inside zone `k` the extinction `Kt` is constant. Over a segment of length `d`, with optical
//! thickness `x = Kt d`, the radiance the segment sends towards the eye (before the attenuation
//! `tau(0, t_a)` in front of it, and before the division by pi) is
//!
//! ```text
//!   I = int_0^d Kt B(s) exp(-Kt s) ds
//! ```
//!
//! - constant `B` (flat mode): `I = B (1 - exp(-x))`;
//! - `B` linear from `B_a` at the entry (`s = 0`, the side nearer the eye) to `B_b` at the exit
//!   (smooth mode, eq. 33): `I = w_a B_a + w_b B_b` with
//!   `w_b = g(x) = (1 - exp(-x) (1 + x)) / x` and `w_a = (1 - exp(-x)) - g(x)`.
//!
//! `1 - exp(-x)` is `-expm1(-x)`, exact to rounding for every `x >= 0`. `g` is a difference of
//! nearly equal terms for small `x` (both are about `x`, the difference `x^2/2`): below
//! [`SERIES_BELOW`] it is evaluated from its Taylor series instead, which converges fast there
//! and has no cancellation. For large `x`, `exp(-x)` underflows harmlessly and `g -> 1/x`.

/// Below this optical thickness, `g(x)` is evaluated by its Taylor series.
pub const SERIES_BELOW: f64 = 0.0625;

/// `c_2 .. c_12` of `g(x) = sum_{n>=2} c_n x^(n-1)`, `c_n = (-1)^n (n-1)/n!`.
const G_SERIES: [f64; 11] = {
    let mut c = [0.0; 11];
    let mut fact = 2.0; // n!
    let mut i = 0;
    while i < 11 {
        let n = (i + 2) as f64;
        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
        c[i] = sign * (n - 1.0) / fact;
        fact *= n + 1.0;
        i += 1;
    }
    c
};

/// `1 - exp(-x)` for `x >= 0`, without cancellation.
#[inline]
pub fn one_minus_exp(x: f64) -> f64 {
    -(-x).exp_m1()
}

/// `g(x) = (1 - exp(-x) (1 + x)) / x = int_0^1 x r exp(-x r) dr`, the weight of the exit value
/// of a linearly varying B; `g(0) = 0`.
#[inline]
pub fn exit_weight(x: f64) -> f64 {
    exit_weight_from(x, one_minus_exp(x))
}

/// [`exit_weight`] given `total = 1 - exp(-x)`.
#[inline]
fn exit_weight_from(x: f64, total: f64) -> f64 {
    if x < SERIES_BELOW {
        // g(x) = sum_{n>=2} c_n x^(n-1) with c_n = (-1)^n (n-1)/n!:
        // x/2 - x^2/3 + x^3/8 - x^4/30 + x^5/144 - ... Eleven terms leave a remainder below
        // 1e-20 relative for x < 1/16; Horner's rule over the constants [`G_SERIES`].
        let mut sum = 0.0;
        for &c in G_SERIES.iter().rev() {
            sum = sum * x + c;
        }
        sum * x
    } else if x < 745.0 {
        // 1 - exp(-x) - x exp(-x); at x >= 1/16 the cancellation costs at most two digits.
        (total - x * (1.0 - total)) / x
    } else {
        // exp(-x) is 0 in f64 (and x * 0 would be NaN for x = inf).
        1.0 / x
    }
}

/// The entry and exit weights `(w_a, w_b)` of a linearly varying B over optical thickness `x`:
/// `int_0^d Kt B(s) exp(-Kt s) ds = w_a B_a + w_b B_b`. They sum to `1 - exp(-x)`.
#[inline]
pub fn linear_weights(x: f64) -> (f64, f64) {
    let (wa, wb, _) = linear_segment(x);
    (wa, wb)
}

/// `exp(-x) - 1` for `x >= 0`: below [`SERIES_BELOW`] (most cells of a thin medium) by its Taylor
/// series, 10 terms (remainder below 1e-19 relative), which is several times cheaper than
/// libm's `expm1`; `expm1` above.
#[inline]
pub fn expm1_neg(x: f64) -> f64 {
    if x < SERIES_BELOW {
        // -x + x^2/2! - x^3/3! + ... = x * sum_{n>=1} (-x)^(n-1) (-1) / n!
        let mut sum = 0.0;
        for &c in EXPM1_SERIES.iter().rev() {
            sum = sum * -x + c;
        }
        -x * sum
    } else {
        (-x).exp_m1()
    }
}

/// `1/n!` for `n = 1 ..= 10`.
const EXPM1_SERIES: [f64; 10] = {
    let mut c = [0.0; 10];
    let mut fact = 1.0;
    let mut i = 0;
    while i < 10 {
        fact *= (i + 1) as f64;
        c[i] = 1.0 / fact;
        i += 1;
    }
    c
};

/// `(w_a, w_b, exp(-x))`: [`linear_weights`] and the segment's transmittance, from one `expm1`.
#[inline]
pub fn linear_segment(x: f64) -> (f64, f64, f64) {
    let em = expm1_neg(x);
    let total = -em;
    let wb = exit_weight_from(x, total);
    (total - wb, wb, 1.0 + em)
}

/// `(1 - exp(-x), exp(-x))` from one `expm1`: the flat segment's weight and transmittance.
#[inline]
pub fn flat_segment(x: f64) -> (f64, f64) {
    let em = (-x).exp_m1();
    (-em, 1.0 + em)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The series agrees with libm's `expm1` to 2 ulp-ish relative below the switch and at it.
    #[test]
    fn expm1_series_matches_libm() {
        for k in 0..=1000 {
            let x = SERIES_BELOW * k as f64 / 1000.0 * (1.0 - 1e-15);
            let (a, b) = (expm1_neg(x), (-x).exp_m1());
            assert!((a - b).abs() <= 4e-16 * b.abs(), "x {x}: {a} vs {b}");
        }
        assert_eq!(expm1_neg(0.0), 0.0);
        assert_eq!(expm1_neg(1.0), (-1.0f64).exp_m1());
    }

    /// Composite Simpson quadrature of `int_0^d Kt B(s) exp(-Kt s) ds` for linear B.
    fn simpson(kt: f64, d: f64, ba: f64, bb: f64) -> f64 {
        let n = 20_000;
        let h = d / n as f64;
        let f = |s: f64| kt * (ba + (bb - ba) * s / d) * (-kt * s).exp();
        let mut sum = f(0.0) + f(d);
        for i in 1..n {
            sum += f(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        sum * h / 3.0
    }

    #[test]
    fn closed_form_matches_quadrature() {
        for &(kt, d) in &[(1.5, 0.1), (8.0, 0.5), (0.3, 2.0), (20.0, 1.0), (1.0, 0.06), (1.0, 0.07)] {
            let (wa, wb) = linear_weights(kt * d);
            let got = wa * 2.0 + wb * 5.0;
            let want = simpson(kt, d, 2.0, 5.0);
            assert!((got - want).abs() < 1e-12 * want.abs().max(1.0), "kt {kt} d {d}: {got} vs {want}");
        }
    }

    #[test]
    fn series_and_direct_agree_at_the_switch_and_limits_hold() {
        // Both branches at the switch point: the direct form loses at most ~2 digits there.
        let x = SERIES_BELOW;
        let direct = exit_weight(x);
        let series = exit_weight(x * (1.0 - 1e-15)) / (1.0 - 1e-15);
        assert!((direct - series).abs() < 1e-14, "{direct} vs {series}");
        // Small x: g(x) = x/2 - x^2/3 + x^3/8 - x^4/30 + x^5/144 - O(x^6), accurate to full relative precision.
        for x in [1e-300, 1e-12, 1e-6, 1e-3] {
            let g = exit_weight(x);
            let want = x * (0.5 - x * (1.0 / 3.0 - x * (1.0 / 8.0 - x * (1.0 / 30.0 - x / 144.0))));
            assert!((g - want).abs() <= 1e-15 * want + 1e-17 * x, "{x}: {g} vs {want}");
            let (wa, wb) = linear_weights(x);
            assert!(wa > 0.0 && wb > 0.0);
        }
        assert_eq!(exit_weight(0.0), 0.0);
        assert_eq!(linear_weights(0.0), (0.0, 0.0));
        // Large x: no overflow, g -> 1/x, total -> 1.
        for x in [50.0, 1e4, 1e300, f64::INFINITY] {
            let (wa, wb) = linear_weights(x);
            assert!(wa.is_finite() && wb.is_finite(), "{x}");
            assert!((wb - 1.0 / x).abs() <= 1e-15 / x.min(1e10), "{x}: {wb}");
            assert!((wa + wb - 1.0).abs() < 1e-15);
        }
        // The entry value dominates in a thick zone (the eye sees the near side).
        let (wa, wb) = linear_weights(10.0);
        assert!(wa > 8.0 * wb);
    }

    #[test]
    fn constant_b_reduces_to_flat() {
        for x in [1e-9, 0.01, 0.3, 3.0, 40.0] {
            let (wa, wb) = linear_weights(x);
            assert!(((wa + wb) - one_minus_exp(x)).abs() < 1e-16);
        }
        assert!((one_minus_exp(1e-20) - 1e-20).abs() < 1e-36);
    }
}
