//! Rays and the small geometric kernels shared by the estimators and the renderer.

use glam::DVec3;

/// A ray `origin + t * dir`; `dir` need not be normalised, but every caller in zonal uses unit
/// directions so that `t` is a distance in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Start point.
    pub origin: DVec3,
    /// Direction.
    pub dir: DVec3,
}

impl Ray {
    /// A ray from `origin` along `dir`.
    pub fn new(origin: DVec3, dir: DVec3) -> Self {
        Ray { origin, dir }
    }
    /// The point at parameter `t`.
    pub fn at(&self, t: f64) -> DVec3 {
        self.origin + t * self.dir
    }
}

/// Slab test: the parameter interval where `ray` is inside the box `[lo, hi]`, clipped to
/// `[t_min, t_max]`, or `None` when it misses.
pub fn ray_box(ray: &Ray, lo: DVec3, hi: DVec3, t_min: f64, t_max: f64) -> Option<(f64, f64)> {
    let mut t0 = t_min;
    let mut t1 = t_max;
    for a in 0..3 {
        let d = ray.dir[a];
        let o = ray.origin[a];
        if d == 0.0 {
            if o < lo[a] || o > hi[a] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d;
        let (mut ta, mut tb) = ((lo[a] - o) * inv, (hi[a] - o) * inv);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
        if t0 > t1 {
            return None;
        }
    }
    Some((t0, t1))
}

/// Möller–Trumbore ray/triangle intersection: `(t, u, v)` with barycentrics `u`, `v` of `b`, `c`.
pub fn ray_triangle(ray: &Ray, a: DVec3, b: DVec3, c: DVec3) -> Option<(f64, f64, f64)> {
    ray_triangle_margin(ray, a, b, c, 0.0)
}

/// Möller–Trumbore accepting hits up to `margin` (in barycentric units) outside the triangle,
/// with the barycentrics clamped back inside. Two triangles sharing an edge compute it from
/// different vertex orders and round differently: with a zero margin a ray through the edge can
/// miss both (a crack); with a small one it hits at least one.
pub fn ray_triangle_margin(ray: &Ray, a: DVec3, b: DVec3, c: DVec3, margin: f64) -> Option<(f64, f64, f64)> {
    let e1 = b - a;
    let e2 = c - a;
    let p = ray.dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = ray.origin - a;
    let u = s.dot(p) * inv;
    if !(-margin..=1.0 + margin).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = ray.dir.dot(q) * inv;
    if v < -margin || u + v > 1.0 + margin {
        return None;
    }
    let t = e2.dot(q) * inv;
    if margin == 0.0 {
        return Some((t, u, v));
    }
    let (u, v) = (u.clamp(0.0, 1.0), v.clamp(0.0, 1.0));
    let w = (u + v).max(1.0);
    Some((t, u / w, v / w))
}

/// An orthonormal basis `(t, b)` completing unit vector `n` (Duff et al. 2017).
pub fn basis(n: DVec3) -> (DVec3, DVec3) {
    let s = if n.z >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (DVec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x), DVec3::new(b, s + n.y * n.y * a, -n.y))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_is_orthonormal() {
        for n in [DVec3::Z, -DVec3::Z, DVec3::new(0.3, -0.5, 0.81).normalize(), DVec3::X] {
            let (t, b) = basis(n);
            assert!((t.length() - 1.0).abs() < 1e-12 && (b.length() - 1.0).abs() < 1e-12);
            assert!(t.dot(n).abs() < 1e-12 && b.dot(n).abs() < 1e-12 && t.dot(b).abs() < 1e-12);
        }
    }

    #[test]
    fn triangle_hit_and_miss() {
        let r = Ray::new(DVec3::new(0.2, 0.2, 1.0), -DVec3::Z);
        let (t, u, v) = ray_triangle(&r, DVec3::ZERO, DVec3::X, DVec3::Y).unwrap();
        assert!((t - 1.0).abs() < 1e-12 && (u - 0.2).abs() < 1e-12 && (v - 0.2).abs() < 1e-12);
        let r = Ray::new(DVec3::new(0.8, 0.8, 1.0), -DVec3::Z);
        assert!(ray_triangle(&r, DVec3::ZERO, DVec3::X, DVec3::Y).is_none());
    }
}
