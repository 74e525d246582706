//! The numerics of sampling that every estimator shares: the SplitMix64 mixer and generator
//! (Steele, Lea & Flood 2014) and the warps of the unit square to the sphere, the cosine-weighted
//! hemisphere and the disk. The form factors' scrambled Sobol' sequences
//! ([`crate::sobol`]), the hybrid renderer and the path tracer (`zonal_mc`) draw
//! their random numbers and directions from here, so one change reaches all of them.

use crate::DVec3;

/// The golden-ratio increment of SplitMix64.
pub const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64's output function: a bijective 64-bit mix (multiply-xorshift chain).
#[inline]
pub fn splitmix_finalise(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// One SplitMix64 step from `z`: a good 64-bit mix for deriving seeds.
#[inline]
pub fn mix64(z: u64) -> u64 {
    splitmix_finalise(z.wrapping_add(GOLDEN))
}

/// SplitMix64: 64 bits of state, passes BigCrush, one multiply-xorshift chain per output.
///
/// Every pixel sample and every radiosity sample gets its own stream, derived from the run's seed
/// and the sample's coordinates by [`Rng::stream`], so that results do not depend on thread
/// scheduling: a run is deterministic for a seed.
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
}

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Rng {
        Rng { state: splitmix_finalise(seed ^ 0x5851_f42d_4c95_7f2d) }
    }

    /// An independent stream for the coordinates `ids` (seed, view, frame, pixel, ...).
    pub fn stream(ids: &[u64]) -> Rng {
        let mut h = GOLDEN;
        for &i in ids {
            h = splitmix_finalise(h ^ i.wrapping_mul(0xd1b5_4a32_d192_ed03)).wrapping_add(GOLDEN);
        }
        Rng::new(h)
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        splitmix_finalise(self.state)
    }

    /// Uniform in [0, 1) with 53 random bits.
    #[inline]
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Maps the unit square to the unit disk, keeping strata compact (Shirley & Chiu 1997).
pub fn concentric_disk(u: f64, v: f64) -> (f64, f64) {
    let a = 2.0 * u - 1.0;
    let b = 2.0 * v - 1.0;
    if a == 0.0 && b == 0.0 {
        return (0.0, 0.0);
    }
    let (r, phi) = if a.abs() > b.abs() { (a, std::f64::consts::FRAC_PI_4 * (b / a)) } else { (b, std::f64::consts::FRAC_PI_2 - std::f64::consts::FRAC_PI_4 * (a / b)) };
    (r * phi.cos(), r * phi.sin())
}

/// A cosine-distributed direction about unit normal `n` (pdf cos(theta) / pi), from the unit
/// square through the concentric disk.
pub fn cosine_direction(n: DVec3, u: f64, v: f64) -> DVec3 {
    let (x, y) = concentric_disk(u, v);
    let z = (1.0 - x * x - y * y).max(0.0).sqrt();
    let (t, b) = crate::geom::basis(n);
    (x * t + y * b + z * n).normalize()
}

/// A uniformly distributed direction on the unit sphere (pdf 1 / (4 pi)).
pub fn sphere_direction(u: f64, v: f64) -> DVec3 {
    let z = 1.0 - 2.0 * u;
    // sqrt(1 - z^2) = 2 sqrt(u (1 - u)) without cancellation near the poles.
    let r = 2.0 * (u * (1.0 - u)).max(0.0).sqrt();
    let phi = std::f64::consts::TAU * v;
    DVec3::new(r * phi.cos(), r * phi.sin(), z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_matches_the_reference_sequence() {
        // SplitMix64 from state 0 (Vigna's splitmix64.c): the first outputs.
        let mut s = 0u64;
        let mut next = || {
            s = s.wrapping_add(GOLDEN);
            splitmix_finalise(s)
        };
        assert_eq!(next(), 0xe220_a839_7b1d_cdaf);
        assert_eq!(next(), 0x6e78_9e6a_a1b9_65f4);
        assert_eq!(mix64(0), 0xe220_a839_7b1d_cdaf);
    }

    #[test]
    fn uniforms_have_the_right_moments_and_streams_differ() {
        let mut r = Rng::new(7);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = r.f64();
            assert!((0.0..1.0).contains(&x));
            s += x;
            s2 += x * x;
        }
        let (m, v) = (s / n as f64, s2 / n as f64 - (s / n as f64).powi(2));
        // 5 sigma: sd of the mean 0.29 / sqrt(n) = 6.5e-4; of the variance ~ 2e-4.
        assert!((m - 0.5).abs() < 3.3e-3 && (v - 1.0 / 12.0).abs() < 1e-3, "{m} {v}");
        assert_ne!(Rng::stream(&[1, 2]).next_u64(), Rng::stream(&[2, 1]).next_u64());
        assert_eq!(Rng::stream(&[1, 2]).next_u64(), Rng::stream(&[1, 2]).next_u64());
    }
}
