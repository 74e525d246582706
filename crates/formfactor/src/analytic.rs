//! Closed-form configuration factors (Howell's catalogue) and exact references used by the tests
//! and by anyone checking an estimator: parallel and perpendicular rectangles, coaxial disks, a
//! differential element below a rectangle, the exponential integral `E3`, and the exact factor
//! between two planar polygons by the double contour integral (Stokes' theorem), evaluated with
//! Gauss–Legendre quadrature.

use glam::DVec3;
use std::f64::consts::PI;

/// F from one `a x b` rectangle to an identical, directly opposed parallel one at distance `c`
/// (Howell C-11).
pub fn parallel_rectangles(a: f64, b: f64, c: f64) -> f64 {
    let x = a / c;
    let y = b / c;
    let (x2, y2) = (x * x, y * y);
    let s1x = (1.0 + x2).sqrt();
    let s1y = (1.0 + y2).sqrt();
    2.0 / (PI * x * y)
        * (0.5 * ((1.0 + x2) * (1.0 + y2) / (1.0 + x2 + y2)).ln() + x * s1y * (x / s1y).atan() + y * s1x * (y / s1x).atan() - x * x.atan() - y * y.atan())
}

/// F from rectangle 1 (`w` wide, perpendicular to the common edge) to rectangle 2 (`h` high),
/// two rectangles at right angles sharing an edge of length `l` (Howell C-14).
pub fn perpendicular_rectangles(l: f64, w: f64, h: f64) -> f64 {
    let hh = h / l;
    let ww = w / l;
    let (h2, w2) = (hh * hh, ww * ww);
    let s = (h2 + w2).sqrt();
    let log = ((1.0 + w2) * (1.0 + h2) / (1.0 + w2 + h2)).ln()
        + w2 * (w2 * (1.0 + w2 + h2) / ((1.0 + w2) * (w2 + h2))).ln()
        + h2 * (h2 * (1.0 + h2 + w2) / ((1.0 + h2) * (h2 + w2))).ln();
    (ww * (1.0 / ww).atan() + hh * (1.0 / hh).atan() - s * (1.0 / s).atan() + 0.25 * log) / (PI * ww)
}

/// F from a disk of radius `r1` to a coaxial parallel disk of radius `r2` at distance `h`
/// (Howell C-41).
pub fn coaxial_disks(r1: f64, r2: f64, h: f64) -> f64 {
    let a = r1 / h;
    let b = r2 / h;
    let x = 1.0 + (1.0 + b * b) / (a * a);
    0.5 * (x - (x * x - 4.0 * (b / a).powi(2)).sqrt())
}

/// F from a differential element at the origin (normal +z) to the rectangle
/// `[x0, x1] x [y0, y1]` in the plane `z = c` facing it.
pub fn point_to_parallel_rectangle(x0: f64, x1: f64, y0: f64, y1: f64, c: f64) -> f64 {
    // Corner formula (one corner above the element), odd in both extents, combined by
    // inclusion-exclusion.
    let f = |a: f64, b: f64| {
        let (a, b) = (a / c, b / c);
        let sa = (1.0 + a * a).sqrt();
        let sb = (1.0 + b * b).sqrt();
        (a / sa * (b / sa).atan() + b / sb * (a / sb).atan()) / (2.0 * PI)
    };
    f(x1, y1) - f(x0, y1) - f(x1, y0) + f(x0, y0)
}

/// The exponential integral `E_n(x)` (zonal-core's, shared with the Monte Carlo tests).
pub use zonal_core::special::expint as expint_e;

/// The regular `k`-gon inscribed in the unit circle in the plane `z`, counter-clockwise seen
/// from +z when `up` (its normal is +z), clockwise otherwise.
pub fn regular_polygon(k: usize, z: f64, up: bool) -> Vec<DVec3> {
    let mut v: Vec<DVec3> = (0..k)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / k as f64;
            DVec3::new(a.cos(), a.sin(), z)
        })
        .collect();
    if !up {
        v.reverse();
    }
    v
}

/// Gauss–Legendre nodes and weights on [-1, 1] (Newton iteration on P_n).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n.div_ceil(2) {
        let mut z = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let pn = if n == 0 { 1.0 } else if n == 1 { z } else { p1 };
            let pn1 = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (z * pn - pn1) / (z * z - 1.0);
            let dz = pn / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[i] = -z;
        x[n - 1 - i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
        w[n - 1 - i] = w[i];
    }
    (x, w)
}

/// Integrates `f` over `[a, b]` with `pieces` equal sub-intervals of an `n`-point Gauss rule.
pub fn integrate(a: f64, b: f64, pieces: usize, rule: &(Vec<f64>, Vec<f64>), mut f: impl FnMut(f64) -> f64) -> f64 {
    let h = (b - a) / pieces as f64;
    let mut s = 0.0;
    for p in 0..pieces {
        let lo = a + p as f64 * h;
        for (x, w) in rule.0.iter().zip(&rule.1) {
            s += w * f(lo + 0.5 * h * (x + 1.0));
        }
    }
    0.5 * h * s
}

/// The exact exchange area `A1 F12` between two planar polygons that see each other entirely
/// (no shared edges or vertices, nothing in between), by the double contour integral
/// `A1 F12 = 1/(2 pi) sum over edge pairs of int int ln(r) ds1 . ds2`, each polygon's contour
/// counter-clockwise about its own front normal. With `n` Gauss points per edge the error falls
/// geometrically when the contours are well apart (the integrand is analytic).
pub fn polygon_exchange_area(p1: &[DVec3], p2: &[DVec3], n: usize) -> f64 {
    let rule = gauss_legendre(n);
    let mut total = 0.0;
    for i in 0..p1.len() {
        let (a0, a1) = (p1[i], p1[(i + 1) % p1.len()]);
        for j in 0..p2.len() {
            let (b0, b1) = (p2[j], p2[(j + 1) % p2.len()]);
            let (da, db) = (a1 - a0, b1 - b0);
            let mut s = 0.0;
            for (xa, wa) in rule.0.iter().zip(&rule.1) {
                let pa = a0 + 0.5 * (xa + 1.0) * da;
                for (xb, wb) in rule.0.iter().zip(&rule.1) {
                    let pb = b0 + 0.5 * (xb + 1.0) * db;
                    s += wa * wb * (pa - pb).length().ln();
                }
            }
            total += 0.25 * s * da.dot(db);
        }
    }
    total / (2.0 * PI)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalogue_values() {
        // The values the issue lists (6 digits).
        assert!((parallel_rectangles(1.0, 1.0, 1.0) - 0.199825).abs() < 5e-7);
        assert!((parallel_rectangles(1.0, 1.0, 0.5) - 0.415253).abs() < 5e-7);
        assert!((parallel_rectangles(1.0, 1.0, 2.0) - 0.068590).abs() < 5e-7);
        assert!((perpendicular_rectangles(1.0, 1.0, 1.0) - 0.200044).abs() < 5e-7);
        assert!((coaxial_disks(1.0, 1.0, 1.0) - 0.381966).abs() < 5e-7);
        assert!((coaxial_disks(1.0, 1.0, 1.0) - (3.0 - 5f64.sqrt()) / 2.0).abs() < 1e-15);
    }

    #[test]
    fn point_to_rectangle_integrates_to_the_area_factor() {
        // The mean over the emitting square of the point factor is the area-to-area factor.
        let rule = gauss_legendre(24);
        let f = integrate(0.0, 1.0, 4, &rule, |x| integrate(0.0, 1.0, 4, &rule, |y| point_to_parallel_rectangle(-x, 1.0 - x, -y, 1.0 - y, 1.0)));
        assert!((f - parallel_rectangles(1.0, 1.0, 1.0)).abs() < 1e-12, "{f}");
    }

    #[test]
    fn expint_known_values() {
        // E1(1) = 0.219383934395520, E3(0) = 1/2, E3(1) = 0.109691967197760 (A&S table 5.1).
        assert!((expint_e(1, 1.0) - 0.219_383_934_395_520).abs() < 1e-13);
        assert!((expint_e(3, 1.0) - 0.109_691_967_197_760).abs() < 1e-13);
        assert!((expint_e(3, 1e-12) - 0.5).abs() < 1e-10);
        assert!((expint_e(1, 0.5) - 0.559_773_594_776_161).abs() < 1e-13);
    }

    #[test]
    fn gauss_legendre_is_exact_for_polynomials() {
        let r = gauss_legendre(10);
        let s: f64 = r.1.iter().sum();
        assert!((s - 2.0).abs() < 1e-14);
        let m18: f64 = r.0.iter().zip(&r.1).map(|(x, w)| w * x.powi(18)).sum();
        assert!((m18 - 2.0 / 19.0).abs() < 1e-14);
    }

    #[test]
    fn contour_integral_matches_closed_forms() {
        let sq = |z: f64, up: bool| {
            let c = [DVec3::new(0.0, 0.0, z), DVec3::new(1.0, 0.0, z), DVec3::new(1.0, 1.0, z), DVec3::new(0.0, 1.0, z)];
            if up {
                c.to_vec()
            } else {
                c.iter().rev().copied().collect()
            }
        };
        for d in [0.5, 1.0, 2.0] {
            let g = polygon_exchange_area(&sq(0.0, true), &sq(d, false), 32);
            assert!((g - parallel_rectangles(1.0, 1.0, d)).abs() < 1e-12, "d={d}: {g}");
        }
        // Regular polygons approach the disks.
        let poly = regular_polygon;
        let area = |k: usize| 0.5 * k as f64 * (std::f64::consts::TAU / k as f64).sin();
        let exact = coaxial_disks(1.0, 1.0, 1.0);
        let f256 = polygon_exchange_area(&poly(256, 0.0, true), &poly(256, 1.0, false), 8) / area(256);
        assert!((f256 - exact).abs() < 1e-4, "{f256}");
    }
}
