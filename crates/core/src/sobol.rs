//! Stratified sample points: Owen-scrambled Sobol' points and the maps that take the unit square
//! to patches, the cosine-weighted hemisphere and the sphere.
//!
//! Why Sobol' with Owen scrambling: a ray is one point of the 4D (patch) or 5D (zone) scrambled
//! Sobol' sequence, its direction from dimensions 0 and 1 (the first `2^m` of which form a
//! (0, m, 2)-net: stratified in projected solid angle), its start point from dimensions 2, 3 (and
//! 4 in a zone). The nested uniform scramble (Owen 1995, in the hash-based form of Burley 2020)
//! keeps every point uniform, so the estimate is unbiased, and makes rows independent of each
//! other. Each dimension of each row is scrambled with its own seed derived from
//! `(seed, row, dim)`, so a row's rays do not depend on which thread or shard computes it.
//!
//! Why one joint point and not a direction net paired at random with a position net ("padding",
//! which an earlier version did, so that both 2D projections were (0, m, 2)-nets): the pairing
//! leaves the part of the integrand that depends on position and direction jointly (where the
//! target's outline, seen from the patch, moves as the start point moves; the deposit
//! `1 - exp(-Kt l)` along chords of a zone) at the plain Monte Carlo rate. Measured at 4096 rays
//! an element, seeds 0..8 (`examples/spread.rs`, standard deviation over seeds of the smoothed
//! factor, relative): 64 sliver triangles a coaxial disk (r = h) 2.4e-3 padded, 5.0e-4 joint;
//! parallel unit squares of 16 x 16 patches at d = 0.5, 1, 2: 2.5e-4, 3.6e-4, 9.1e-4 padded,
//! 1.4e-4, 2.7e-4, 5.1e-4 joint; the face patches' rows of a cubic zone (Kt L = 1, 3 x 3 patches a
//! face): 4.1e-3 padded, 1.1e-4 joint. Padding also gave heavy tails (kurtosis 5 over rows at
//! d = 1; 3.1 joint) from its weak hashed permutation. Neither is biased (means over 48 seeds
//! within 3e-5 of the exact factors).

use crate::sampling::mix64;
use crate::DVec3;

/// Number of Sobol' dimensions available.
pub const DIMS: usize = 5;

/// Sobol' direction numbers (Joe & Kuo 2008, `new-joe-kuo-6.21201`), 32 bits, first 5 dimensions.
fn directions() -> &'static [[u32; 32]; DIMS] {
    use std::sync::OnceLock;
    static D: OnceLock<[[u32; 32]; DIMS]> = OnceLock::new();
    D.get_or_init(|| {
        // (s, a, m_1..m_s) per dimension; dimension 0 is the van der Corput sequence.
        let params: [(usize, u32, &[u32]); DIMS - 1] = [(1, 0, &[1]), (2, 1, &[1, 3]), (3, 1, &[1, 3, 1]), (3, 2, &[1, 1, 1])];
        let mut d = [[0u32; 32]; DIMS];
        for (i, v) in d[0].iter_mut().enumerate() {
            *v = 1 << (31 - i);
        }
        for (k, &(s, a, m)) in params.iter().enumerate() {
            let v = &mut d[k + 1];
            for i in 0..32 {
                if i < s {
                    v[i] = m[i] << (31 - i);
                } else {
                    let mut x = v[i - s] ^ (v[i - s] >> s);
                    for j in 1..s {
                        if (a >> (s - 1 - j)) & 1 == 1 {
                            x ^= v[i - j];
                        }
                    }
                    v[i] = x;
                }
            }
        }
        d
    })
}

/// The unscrambled Sobol' point `index` in dimension `dim`, as a 0.32 fixed-point fraction.
pub fn sobol(index: u32, dim: usize) -> u32 {
    let d = &directions()[dim];
    let mut x = 0u32;
    let mut i = index;
    let mut b = 0;
    while i != 0 {
        if i & 1 == 1 {
            x ^= d[b];
        }
        i >>= 1;
        b += 1;
    }
    x
}

/// Laine–Karras style hash permutation (Vegdahl's constants): a bijection on u32 in which each
/// bit depends only on itself and the bits below it, so that applied to bit-reversed values it is a
/// nested uniform (Owen) scramble.
fn lk_permutation(mut x: u32, seed: u32) -> u32 {
    x ^= x.wrapping_mul(0x3d20_adea);
    x = x.wrapping_add(seed);
    x = x.wrapping_mul((seed >> 16) | 1);
    x ^= x.wrapping_mul(0x0552_6c56);
    x ^= x.wrapping_mul(0x53a2_2864);
    x
}

/// Owen (nested uniform) scramble of a 0.32 fixed-point fraction.
pub fn owen_scramble(x: u32, seed: u32) -> u32 {
    lk_permutation(x.reverse_bits(), seed).reverse_bits()
}

/// The scrambled sample points of one row: `(seed, row)` fixes every point.
///
/// Point `index` is the Owen-scrambled 5D Sobol' point `index`: [`RowSampler::direction`] gives
/// its dimensions 0, 1, [`RowSampler::position`] its dimensions 2, 3, 4 (see the module
/// documentation for why one joint point).
#[derive(Clone, Copy, Debug)]
pub struct RowSampler {
    seeds: [u32; DIMS],
}

impl RowSampler {
    /// The sampler of row `row` for the run's `seed`.
    pub fn new(seed: u64, row: u64) -> Self {
        let base = mix64(seed ^ mix64(row.wrapping_add(0x5a5a_0000)));
        let mut seeds = [0u32; DIMS];
        for (d, s) in seeds.iter_mut().enumerate() {
            *s = (mix64(base.wrapping_add(d as u64 + 1)) >> 32) as u32;
        }
        RowSampler { seeds }
    }

    #[inline]
    fn unit(x: u32) -> f64 {
        // Centre of the 2^-32 interval: never exactly 0 or 1.
        (x as f64 + 0.5) * (1.0 / 4_294_967_296.0)
    }

    /// Coordinate `dim` (0, 1 or 2) of the start point of ray `index` (Sobol' dimension
    /// `2 + dim`), in (0, 1).
    #[inline]
    pub fn position(&self, index: u32, dim: usize) -> f64 {
        self.get(index, 2 + dim)
    }

    /// Coordinate `dim` (0 or 1) of the direction of ray `index` (Sobol' dimension `dim`), in
    /// (0, 1).
    #[inline]
    pub fn direction(&self, index: u32, dim: usize) -> f64 {
        self.get(index, dim)
    }

    /// Coordinate `dim` of point `index` of the plain scrambled 5D Sobol' sequence, in (0, 1).
    #[inline]
    pub fn get(&self, index: u32, dim: usize) -> f64 {
        Self::unit(owen_scramble(sobol(index, dim), self.seeds[dim]))
    }
}

/// Uniform sampling of a patch given by its corners (3 or 4, planar).
#[derive(Clone, Copy, Debug)]
pub enum PatchSampler {
    /// A parallelogram `c0 + u e1 + v e2`: the bilinear map is area-preserving.
    Parallelogram {
        /// Corner 0.
        c0: DVec3,
        /// Edge to corner 1.
        e1: DVec3,
        /// Edge to corner 3.
        e2: DVec3,
    },
    /// One or two triangles `(a, b, c)`; `split` is the first triangle's share of the area.
    Triangles {
        /// The triangles.
        tris: [[DVec3; 3]; 2],
        /// Area fraction of the first triangle (1 for a single triangle).
        split: f64,
    },
}

impl PatchSampler {
    /// A sampler for a patch with these corners (counter-clockwise).
    pub fn new(c: &[DVec3]) -> Self {
        if c.len() == 4 {
            let e1 = c[1] - c[0];
            let e2 = c[3] - c[0];
            let scale = e1.length().max(e2.length());
            if (c[2] - (c[0] + e1 + e2)).length() <= 1e-12 * scale {
                return PatchSampler::Parallelogram { c0: c[0], e1, e2 };
            }
            let a0 = (c[1] - c[0]).cross(c[2] - c[0]).length();
            let a1 = (c[2] - c[0]).cross(c[3] - c[0]).length();
            let split = if a0 + a1 > 0.0 { a0 / (a0 + a1) } else { 1.0 };
            return PatchSampler::Triangles { tris: [[c[0], c[1], c[2]], [c[0], c[2], c[3]]], split };
        }
        PatchSampler::Triangles { tris: [[c[0], c[1], c[2]], [c[0], c[1], c[2]]], split: 1.0 }
    }

    /// The point for `(u, v)` in the unit square; uniform in area when `(u, v)` is uniform.
    pub fn point(&self, u: f64, v: f64) -> DVec3 {
        match *self {
            PatchSampler::Parallelogram { c0, e1, e2 } => c0 + u * e1 + v * e2,
            PatchSampler::Triangles { tris, split } => {
                let (t, u) = if u < split { (&tris[0], u / split) } else { (&tris[1], (u - split) / (1.0 - split)) };
                // Square-root map of the unit square to a triangle (keeps strata contiguous).
                let su = u.min(1.0).sqrt();
                let b1 = su * (1.0 - v);
                let b2 = su * v;
                t[0] + b1 * (t[1] - t[0]) + b2 * (t[2] - t[0])
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::{cosine_direction, sphere_direction};

    /// The smallest `t` for which the first `2^m` points of `dims` form a (t, m, s)-net in base 2:
    /// every elementary interval of volume `2^(t-m)` holds exactly `2^t` points.
    fn t_value(s: &RowSampler, m: u32, dims: &[usize]) -> u32 {
        let n = 1u32 << m;
        let pts: Vec<Vec<f64>> = (0..n).map(|i| dims.iter().map(|&d| s.get(i, d)).collect()).collect();
        (0..=m)
            .find(|&t| {
                // Every split of m - t digits over the dimensions.
                let mut splits = vec![vec![]];
                for _ in dims {
                    splits = splits.into_iter().flat_map(|v: Vec<u32>| (0..=m - t).map(move |k| [v.clone(), vec![k]].concat())).collect();
                }
                splits.iter().filter(|k| k.iter().sum::<u32>() == m - t).all(|k| {
                    let mut count = std::collections::HashMap::new();
                    for p in &pts {
                        let key: Vec<u32> = p.iter().zip(k).map(|(&x, &kd)| (x * (1u64 << kd) as f64) as u32).collect();
                        *count.entry(key).or_insert(0u32) += 1;
                    }
                    count.len() == 1 << (m - t) && count.values().all(|&c| c == 1 << t)
                })
            })
            .expect("t = m always holds")
    }

    #[test]
    fn rays_are_scrambled_sobol_nets() {
        // After scrambling (nets are kept by Owen scrambling): the first 2^m directions are a
        // (0, m, 2)-net, the start points on a patch a (1, m, 2)-net, the joint 4D points of a
        // patch's rays a (t, m, 4)-net with small t, the 5D points of a zone's rays likewise.
        let m = 8;
        for (seed, row) in [(7u64, 3u64), (0, 0)] {
            let s = RowSampler::new(seed, row);
            let dir: Vec<f64> = (0..1u32 << m).map(|i| s.direction(i, 0)).collect();
            assert!(dir.iter().enumerate().all(|(i, &u)| u == s.get(i as u32, 0)));
            assert_eq!(t_value(&s, m, &[0, 1]), 0);
            assert_eq!(t_value(&s, m, &[2, 3]), 1);
            assert_eq!(t_value(&s, m, &[0, 1, 2, 3]), 3);
            assert_eq!(t_value(&s, m, &[0, 1, 2, 3, 4]), 3);
        }
    }

    #[test]
    fn scramble_varies_with_row_and_is_deterministic() {
        let a = RowSampler::new(0, 0);
        let b = RowSampler::new(0, 1);
        assert_ne!(a.get(5, 0), b.get(5, 0));
        assert_eq!(RowSampler::new(0, 1).get(5, 0), b.get(5, 0));
        assert_eq!(b.position(5, 1), b.get(5, 3));
        assert_eq!(b.direction(5, 1), b.get(5, 1));
    }

    #[test]
    fn cosine_directions_have_the_right_moments() {
        let s = RowSampler::new(1, 2);
        let n = DVec3::new(0.3, -0.4, 0.866).normalize();
        let k = 4096;
        let (mut mean_cos, mut mean_cos2) = (0.0, 0.0);
        for i in 0..k {
            let d = cosine_direction(n, s.direction(i, 0), s.direction(i, 1));
            assert!((d.length() - 1.0).abs() < 1e-12 && d.dot(n) >= 0.0);
            mean_cos += d.dot(n) / k as f64;
            mean_cos2 += d.dot(n).powi(2) / k as f64;
        }
        // E[cos] = 2/3, E[cos^2] = 1/2 under pdf cos/pi.
        assert!((mean_cos - 2.0 / 3.0).abs() < 1e-4, "{mean_cos}");
        assert!((mean_cos2 - 0.5).abs() < 1e-4, "{mean_cos2}");
    }

    #[test]
    fn sphere_directions_are_uniform() {
        let s = RowSampler::new(1, 2);
        let k = 4096;
        let mut m = DVec3::ZERO;
        let mut z2 = 0.0;
        for i in 0..k {
            let d = sphere_direction(s.direction(i, 0), s.direction(i, 1));
            assert!((d.length() - 1.0).abs() < 1e-12);
            m += d / k as f64;
            z2 += d.z * d.z / k as f64;
        }
        assert!(m.length() < 1e-3, "{m}");
        assert!((z2 - 1.0 / 3.0).abs() < 1e-3);
    }

    #[test]
    fn patch_points_are_uniform_in_area() {
        // A trapezoid: the centroid of uniform points is the area centroid.
        let c = [DVec3::ZERO, DVec3::new(2.0, 0.0, 0.0), DVec3::new(1.5, 1.0, 0.0), DVec3::new(0.5, 1.0, 0.0)];
        let ps = PatchSampler::new(&c);
        assert!(matches!(ps, PatchSampler::Triangles { .. }));
        let s = RowSampler::new(3, 4);
        let k = 4096;
        let mut m = DVec3::ZERO;
        for i in 0..k {
            m += ps.point(s.get(i, 0), s.get(i, 1)) / k as f64;
        }
        // Parallel sides a = 2 (y = 0) and b = 1 (y = 1): centroid y = h (a + 2b) / (3 (a + b)) = 4/9.
        assert!((m.y - 4.0 / 9.0).abs() < 1e-3, "{m}");
        assert!((m.x - 1.0).abs() < 1e-3, "{m}");
    }
}
