//! A small, fast, seedable random number generator (SplitMix64, Steele et al. 2014).
//!
//! Every pixel sample and every radiosity sample gets its own stream, derived from the run's seed
//! and the sample's coordinates by [`Rng::stream`], so that results do not depend on thread
//! scheduling: a run is deterministic for a seed.

/// SplitMix64: 64 bits of state, passes BigCrush, one multiply-xorshift chain per output.
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Rng {
        Rng { state: mix(seed ^ 0x5851_f42d_4c95_7f2d) }
    }

    /// An independent stream for the coordinates `ids` (seed, view, frame, pixel, ...).
    pub fn stream(ids: &[u64]) -> Rng {
        let mut h = 0x9e37_79b9_7f4a_7c15u64;
        for &i in ids {
            h = mix(h ^ i.wrapping_mul(0xd1b5_4a32_d192_ed03)).wrapping_add(0x9e37_79b9_7f4a_7c15);
        }
        Rng::new(h)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix(self.state)
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_mean_and_variance() {
        let mut r = Rng::new(7);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = r.f64();
            assert!((0.0..1.0).contains(&x));
            s += x;
            s2 += x * x;
        }
        let m = s / n as f64;
        let v = s2 / n as f64 - m * m;
        // Standard error of the mean of U(0,1) is sqrt(1/12/n) = 6.5e-4.
        assert!((m - 0.5).abs() < 4.0 * (1.0f64 / 12.0 / n as f64).sqrt(), "{m}");
        assert!((v - 1.0 / 12.0).abs() < 2e-3, "{v}");
    }

    #[test]
    fn streams_differ_and_repeat() {
        let a = Rng::stream(&[1, 2, 3]).next_u64();
        assert_eq!(a, Rng::stream(&[1, 2, 3]).next_u64());
        assert_ne!(a, Rng::stream(&[1, 2, 4]).next_u64());
        assert_ne!(a, Rng::stream(&[2, 1, 3]).next_u64());
    }
}
