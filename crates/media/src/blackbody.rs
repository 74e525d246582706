//! Blackbody emission as Cycles' Principled Volume draws it, from first principles.
//!
//! Cycles' volume blackbody radiance per unit length is
//! `sigma 1e-6 / pi * mix(1, T^4, intensity) * colour(T) * tint` with `sigma` = 5.670373e-8
//! W m^-2 K^-4 and `colour(T)` the linear Rec.709 colour of a blackbody at `T` scaled to luminance
//! 1 (Cycles evaluates a piecewise fit to it, held at its 800 K value below 800 K and at its
//! 12,000 K value above). Here `colour(T)` is computed from Planck's law and the CIE 1931
//! colour matching functions, then XYZ to linear Rec.709 (D65): over 800-12,000 K it agrees with
//! Cycles' fit to 0.15 % of the colour's largest component (tests/blender.rs renders Cycles'
//! Blackbody node to check it). Components below 0 (a flame under 1900 K is bluer than Rec.709
//! can show) are clamped to 0: zonal's emission is non-negative.

/// The Stefan-Boltzmann constant Cycles uses (W m^-2 K^-4).
pub const STEFAN_BOLTZMANN: f64 = 5.670373e-8;

/// CIE 1931 2-degree standard observer colour matching functions x, y, z at 5 nm steps from
/// 360 to 830 nm (CIE 015:2018 tables, as published by the CIE; read from colour-science 0.4.7).
const CIE_1931: [[f64; 3]; 95] = [
    [1.299000e-04, 3.917000e-06, 6.061000e-04], // 360
    [2.321000e-04, 6.965000e-06, 1.086000e-03], // 365
    [4.149000e-04, 1.239000e-05, 1.946000e-03], // 370
    [7.416000e-04, 2.202000e-05, 3.486000e-03], // 375
    [1.368000e-03, 3.900000e-05, 6.450001e-03], // 380
    [2.236000e-03, 6.400000e-05, 1.054999e-02], // 385
    [4.243000e-03, 1.200000e-04, 2.005001e-02], // 390
    [7.650000e-03, 2.170000e-04, 3.621000e-02], // 395
    [1.431000e-02, 3.960000e-04, 6.785001e-02], // 400
    [2.319000e-02, 6.400000e-04, 1.102000e-01], // 405
    [4.351000e-02, 1.210000e-03, 2.074000e-01], // 410
    [7.763000e-02, 2.180000e-03, 3.713000e-01], // 415
    [1.343800e-01, 4.000000e-03, 6.456000e-01], // 420
    [2.147700e-01, 7.300000e-03, 1.039050e+00], // 425
    [2.839000e-01, 1.160000e-02, 1.385600e+00], // 430
    [3.285000e-01, 1.684000e-02, 1.622960e+00], // 435
    [3.482800e-01, 2.300000e-02, 1.747060e+00], // 440
    [3.480600e-01, 2.980000e-02, 1.782600e+00], // 445
    [3.362000e-01, 3.800000e-02, 1.772110e+00], // 450
    [3.187000e-01, 4.800000e-02, 1.744100e+00], // 455
    [2.908000e-01, 6.000000e-02, 1.669200e+00], // 460
    [2.511000e-01, 7.390000e-02, 1.528100e+00], // 465
    [1.953600e-01, 9.098000e-02, 1.287640e+00], // 470
    [1.421000e-01, 1.126000e-01, 1.041900e+00], // 475
    [9.564000e-02, 1.390200e-01, 8.129501e-01], // 480
    [5.795001e-02, 1.693000e-01, 6.162000e-01], // 485
    [3.201000e-02, 2.080200e-01, 4.651800e-01], // 490
    [1.470000e-02, 2.586000e-01, 3.533000e-01], // 495
    [4.900000e-03, 3.230000e-01, 2.720000e-01], // 500
    [2.400000e-03, 4.073000e-01, 2.123000e-01], // 505
    [9.300000e-03, 5.030000e-01, 1.582000e-01], // 510
    [2.910000e-02, 6.082000e-01, 1.117000e-01], // 515
    [6.327000e-02, 7.100000e-01, 7.824999e-02], // 520
    [1.096000e-01, 7.932000e-01, 5.725001e-02], // 525
    [1.655000e-01, 8.620000e-01, 4.216000e-02], // 530
    [2.257499e-01, 9.148501e-01, 2.984000e-02], // 535
    [2.904000e-01, 9.540000e-01, 2.030000e-02], // 540
    [3.597000e-01, 9.803000e-01, 1.340000e-02], // 545
    [4.334499e-01, 9.949501e-01, 8.749999e-03], // 550
    [5.120501e-01, 1.000000e+00, 5.749999e-03], // 555
    [5.945000e-01, 9.950000e-01, 3.900000e-03], // 560
    [6.784000e-01, 9.786000e-01, 2.749999e-03], // 565
    [7.621000e-01, 9.520000e-01, 2.100000e-03], // 570
    [8.425000e-01, 9.154000e-01, 1.800000e-03], // 575
    [9.163000e-01, 8.700000e-01, 1.650001e-03], // 580
    [9.786000e-01, 8.163000e-01, 1.400000e-03], // 585
    [1.026300e+00, 7.570000e-01, 1.100000e-03], // 590
    [1.056700e+00, 6.949000e-01, 1.000000e-03], // 595
    [1.062200e+00, 6.310000e-01, 8.000000e-04], // 600
    [1.045600e+00, 5.668000e-01, 6.000000e-04], // 605
    [1.002600e+00, 5.030000e-01, 3.400000e-04], // 610
    [9.384000e-01, 4.412000e-01, 2.400000e-04], // 615
    [8.544499e-01, 3.810000e-01, 1.900000e-04], // 620
    [7.514000e-01, 3.210000e-01, 1.000000e-04], // 625
    [6.424000e-01, 2.650000e-01, 4.999999e-05], // 630
    [5.419000e-01, 2.170000e-01, 3.000000e-05], // 635
    [4.479000e-01, 1.750000e-01, 2.000000e-05], // 640
    [3.608000e-01, 1.382000e-01, 1.000000e-05], // 645
    [2.835000e-01, 1.070000e-01, 0.000000e+00], // 650
    [2.187000e-01, 8.160000e-02, 0.000000e+00], // 655
    [1.649000e-01, 6.100000e-02, 0.000000e+00], // 660
    [1.212000e-01, 4.458000e-02, 0.000000e+00], // 665
    [8.740000e-02, 3.200000e-02, 0.000000e+00], // 670
    [6.360000e-02, 2.320000e-02, 0.000000e+00], // 675
    [4.677000e-02, 1.700000e-02, 0.000000e+00], // 680
    [3.290000e-02, 1.192000e-02, 0.000000e+00], // 685
    [2.270000e-02, 8.210000e-03, 0.000000e+00], // 690
    [1.584000e-02, 5.723000e-03, 0.000000e+00], // 695
    [1.135916e-02, 4.102000e-03, 0.000000e+00], // 700
    [8.110916e-03, 2.929000e-03, 0.000000e+00], // 705
    [5.790346e-03, 2.091000e-03, 0.000000e+00], // 710
    [4.109457e-03, 1.484000e-03, 0.000000e+00], // 715
    [2.899327e-03, 1.047000e-03, 0.000000e+00], // 720
    [2.049190e-03, 7.400000e-04, 0.000000e+00], // 725
    [1.439971e-03, 5.200000e-04, 0.000000e+00], // 730
    [9.999493e-04, 3.611000e-04, 0.000000e+00], // 735
    [6.900786e-04, 2.492000e-04, 0.000000e+00], // 740
    [4.760213e-04, 1.719000e-04, 0.000000e+00], // 745
    [3.323011e-04, 1.200000e-04, 0.000000e+00], // 750
    [2.348261e-04, 8.480000e-05, 0.000000e+00], // 755
    [1.661505e-04, 6.000000e-05, 0.000000e+00], // 760
    [1.174130e-04, 4.240000e-05, 0.000000e+00], // 765
    [8.307527e-05, 3.000000e-05, 0.000000e+00], // 770
    [5.870652e-05, 2.120000e-05, 0.000000e+00], // 775
    [4.150994e-05, 1.499000e-05, 0.000000e+00], // 780
    [2.935326e-05, 1.060000e-05, 0.000000e+00], // 785
    [2.067383e-05, 7.465700e-06, 0.000000e+00], // 790
    [1.455977e-05, 5.257800e-06, 0.000000e+00], // 795
    [1.025398e-05, 3.702900e-06, 0.000000e+00], // 800
    [7.221456e-06, 2.607800e-06, 0.000000e+00], // 805
    [5.085868e-06, 1.836600e-06, 0.000000e+00], // 810
    [3.581652e-06, 1.293400e-06, 0.000000e+00], // 815
    [2.522525e-06, 9.109300e-07, 0.000000e+00], // 820
    [1.776509e-06, 6.415300e-07, 0.000000e+00], // 825
    [1.251141e-06, 4.518100e-07, 0.000000e+00], // 830
];

/// Linear Rec.709 (sRGB primaries, D65) from CIE XYZ.
const XYZ_TO_REC709: [[f64; 3]; 3] = [[3.2404542, -1.5371385, -0.4985314], [-0.9692660, 1.8760108, 0.0415560], [0.0556434, -0.2040259, 1.0572252]];

/// The temperatures Cycles holds its colour at, below and above.
const T_MIN: f64 = 800.0;
const T_MAX: f64 = 12000.0;

/// The linear Rec.709 colour of a blackbody at `t` kelvin, of luminance 1 (components may be
/// negative: out of gamut), held at its 800 K value below 800 K and its 12,000 K value above.
pub fn colour_unclamped(t: f64) -> [f64; 3] {
    let t = if t.is_nan() { T_MIN } else { t.clamp(T_MIN, T_MAX) };
    // Planck's spectral radiance up to constant factors: lambda^-5 / (exp(c2 / (lambda T)) - 1).
    const C2: f64 = 1.438_776_877e-2; // m K
    let mut xyz = [0.0f64; 3];
    for (i, cmf) in CIE_1931.iter().enumerate() {
        let l = (360.0 + 5.0 * i as f64) * 1e-9;
        let p = 1.0 / (l.powi(5) * (C2 / (l * t)).exp_m1());
        for k in 0..3 {
            xyz[k] += p * cmf[k];
        }
    }
    let y = xyz[1];
    XYZ_TO_REC709.map(|row| (row[0] * xyz[0] + row[1] * xyz[1] + row[2] * xyz[2]) / y)
}

/// [`colour_unclamped`] with negative components set to 0.
pub fn colour(t: f64) -> [f64; 3] {
    colour_unclamped(t).map(|c| c.max(0.0))
}

/// Cycles' radiance scale `sigma 1e-6 / pi * mix(1, T^4, intensity)` at `t` kelvin (`t` < 0 as 0).
fn law(t: f64, intensity: f64) -> f64 {
    let t = t.max(0.0);
    let t4 = (t * t) * (t * t);
    STEFAN_BOLTZMANN * 1e-6 / std::f64::consts::PI * ((1.0 - intensity) + intensity * t4)
}

/// Radiance `law(t) * colour * tint` per band, 0 where the law is 0.
fn scaled(t: f64, intensity: f64, tint: [f64; 3], colour: impl FnOnce(f64) -> [f64; 3]) -> [f64; 3] {
    let scale = law(t, intensity);
    if scale <= 0.0 {
        return [0.0; 3];
    }
    let c = colour(t.max(0.0));
    [0, 1, 2].map(|k| scale * c[k] * tint[k])
}

/// Cycles' volume blackbody radiance per unit length (W m^-3 sr^-1) at `t` kelvin in R, G, B,
/// for Blackbody Intensity `intensity` and tint `tint`; 0 at `t` <= 0 with intensity 1.
pub fn radiance(t: f64, intensity: f64, tint: [f64; 3]) -> [f64; 3] {
    scaled(t, intensity, tint, colour)
}

/// A table of [`colour`] over 800-12,000 K at 1 K, read by linear interpolation (a voxel
/// grid asks for millions of colours; the colour's curvature over 1 K is below 1e-7).
pub struct ColourTable {
    c: Vec<[f32; 3]>,
}

impl Default for ColourTable {
    fn default() -> Self {
        Self::new()
    }
}

impl ColourTable {
    /// Tabulates [`colour`].
    pub fn new() -> ColourTable {
        let n = (T_MAX - T_MIN) as usize + 1;
        ColourTable { c: (0..n).map(|i| colour_unclamped(T_MIN + i as f64).map(|x| x as f32)).collect() }
    }

    /// [`colour`] at `t`, interpolated.
    pub fn colour(&self, t: f64) -> [f64; 3] {
        let x = if t.is_nan() { 0.0 } else { (t.clamp(T_MIN, T_MAX) - T_MIN).min((self.c.len() - 1) as f64) };
        let i = (x as usize).min(self.c.len() - 2);
        let f = x - i as f64;
        [0, 1, 2].map(|k| (self.c[i][k] as f64 * (1.0 - f) + self.c[i + 1][k] as f64 * f).max(0.0))
    }

    /// [`radiance`] with the tabulated colour.
    pub fn radiance(&self, t: f64, intensity: f64, tint: [f64; 3]) -> [f64; 3] {
        scaled(t, intensity, tint, |t| self.colour(t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_has_luminance_one_and_follows_temperature() {
        // Rec.709 luminance of the unclamped colour is Y / Y = 1 (the matrix's inverse has
        // Y = 0.2126 R + 0.7152 G + 0.0722 B, to the 4 digits that leave 4e-4 at 800 K).
        for t in [800.0, 1500.0, 3000.0, 6500.0, 12000.0] {
            let c = colour_unclamped(t);
            let y = 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
            assert!((y - 1.0).abs() < 1e-3, "T {t}: luminance {y}");
        }
        // Redder when colder: R/B falls with T; near D65 (6504 K) the colour is near white.
        let (a, b) = (colour(2000.0), colour(4000.0));
        assert!(a[0] / a[2] > b[0] / b[2]);
        let w = colour(6504.0);
        assert!(w.iter().all(|&x| (x - 1.0).abs() < 0.06), "{w:?}");
        // Held outside 800-12,000 K.
        assert_eq!(colour(300.0), colour(800.0));
        assert_eq!(colour(20000.0), colour(12000.0));
    }

    #[test]
    fn radiance_is_stefan_boltzmann_over_pi_in_luminance() {
        // Intensity 1: luminance of the radiance is sigma T^4 1e-6 / pi (unclamped colour).
        let t: f64 = 2500.0;
        let r = radiance(t, 1.0, [1.0; 3]);
        let c = colour_unclamped(t);
        assert!(c.iter().all(|&x| x >= 0.0));
        let y = 0.2126 * r[0] + 0.7152 * r[1] + 0.0722 * r[2];
        let want = STEFAN_BOLTZMANN * 1e-6 / std::f64::consts::PI * t.powi(4);
        assert!((y / want - 1.0).abs() < 1e-3, "{y} vs {want}");
        assert_eq!(radiance(0.0, 1.0, [1.0; 3]), [0.0; 3]);
        // Intensity 0: sigma 1e-6 / pi whatever T; the tint scales each band.
        let r0 = radiance(2500.0, 0.0, [2.0, 1.0, 0.0]);
        assert!((r0[0] / (2.0 * STEFAN_BOLTZMANN * 1e-6 / std::f64::consts::PI * c[0]) - 1.0).abs() < 1e-12);
        assert_eq!(r0[2], 0.0);
    }

    #[test]
    fn the_table_matches_the_integral() {
        let tab = ColourTable::new();
        for t in [800.0, 801.5, 1234.567, 1900.25, 2999.9, 7777.7, 11999.5, 12000.0, 15000.0, 100.0] {
            let (a, b) = (tab.colour(t), colour(t));
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 2e-6 * (1.0 + b[k].abs()), "T {t}: {a:?} vs {b:?}");
            }
        }
    }
}
