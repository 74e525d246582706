//! Special functions shared by the closed-form references (form-factor tests, the Monte Carlo
//! tracer's tests, the exact-solution suite).

/// The exponential integral `E_n(x) = int_1^inf exp(-x t) / t^n dt` for `n >= 1`, `x >= 0`
/// (`x > 0` for `n = 1`): the power series for `x <= 1`, Lentz's continued fraction beyond
/// (Numerical Recipes 6.3). Relative accuracy about 1e-15.
pub fn expint(n: u32, x: f64) -> f64 {
    const EULER: f64 = 0.577_215_664_901_532_9;
    let nm1 = n as i64 - 1;
    if x == 0.0 {
        return if n > 1 { 1.0 / nm1 as f64 } else { f64::INFINITY };
    }
    if x > 1.0 {
        let mut b = x + n as f64;
        let mut c = 1.0 / f64::MIN_POSITIVE;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (nm1 as f64 + i as f64);
            b += 2.0;
            d = 1.0 / (an * d + b);
            c = b + an / c;
            let del = c * d;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        h * (-x).exp()
    } else {
        let mut ans = if nm1 != 0 { 1.0 / nm1 as f64 } else { -x.ln() - EULER };
        let mut fact = 1.0;
        for i in 1..10_000i64 {
            fact *= -x / i as f64;
            let del = if i != nm1 {
                -fact / (i - nm1) as f64
            } else {
                let psi = -EULER + (1..=nm1).map(|k| 1.0 / k as f64).sum::<f64>();
                fact * (-x.ln() + psi)
            };
            ans += del;
            if del.abs() < ans.abs() * 1e-16 {
                break;
            }
        }
        ans
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expint_matches_tables() {
        // Abramowitz & Stegun table 5.1 (and E_n(0) = 1/(n-1)).
        let cases = [(1, 1.0, 0.219_383_934_4), (1, 0.5, 0.559_773_594_8), (1, 2.0, 0.048_900_510_7), (3, 1.0, 0.109_691_967_0), (3, 0.5, 0.221_604_364_3), (3, 2.0, 0.030_133_380_7), (2, 1.0, 0.148_495_506_8), (3, 0.0, 0.5)];
        for (n, x, want) in cases {
            let got = expint(n, x);
            assert!((got - want).abs() < 1e-9, "E_{n}({x}) = {got}, want {want}");
        }
        // The recurrence n E_{n+1}(x) = exp(-x) - x E_n(x) ties the two branches together.
        for x in [0.3, 0.99, 1.01, 4.0] {
            let lhs = 2.0 * expint(3, x);
            let rhs = (-x).exp() - x * expint(2, x);
            assert!((lhs - rhs).abs() < 1e-13, "{x}: {lhs} vs {rhs}");
        }
    }

}
