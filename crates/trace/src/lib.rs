//! `zonal-trace`: closest-hit ray casting against the scene's patches.
//!
//! A compressed wide BVH (obvhs CWBVH) is built over the patch triangles (each quad patch is two
//! triangles). obvhs works in f32 and finds the candidates; the final intersection is recomputed
//! in f64 (Möller–Trumbore), so hit distances and corner weights keep f64 precision at any scene
//! scale.
//!
//! Useful for: the form-factor estimators and the renderer (first hit, visibility).
//! Not useful for: media — transmittance is a walk through the zone grid (`ZoneGrid::walk`).
#![deny(missing_docs)]

use glam::Vec3A;
use obvhs::{
    aabb::Aabb,
    cwbvh::builder::build_cwbvh,
    ray::{Ray as BRay, RayHit},
    Boundable, BvhBuildParams,
};
use zonal_core::{geom::ray_triangle_margin, DVec3, Elements, Ray, NO_VERTEX};
#[cfg(test)]
use zonal_core::geom::ray_triangle;

/// The first surface a ray meets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray direction.
    pub t: f64,
    /// Patch index.
    pub patch: u32,
    /// True when the ray met the patch's front (the side its normal points to).
    pub front: bool,
    /// Interpolation weights of the patch's corners at the hit (bilinear on quads, barycentric on
    /// triangles; the fourth is 0 for a triangle). They sum to 1.
    pub weights: [f64; 4],
}

struct Tri {
    v: [DVec3; 3],
    patch: u32,
    /// 0: corners (0,1,2) of the patch; 1: corners (0,2,3).
    half: u8,
}

/// A BVH over all patches of an [`Elements`] set.
pub struct Tracer {
    /// How far behind a ray's origin the BVH query starts (see `closest_hit_skip`).
    backoff: f64,
    bvh: obvhs::cwbvh::CwBvh,
    tris: Vec<Tri>,
    normals: Vec<DVec3>,
    quad: Vec<bool>,
}

/// A triangle's bounding box grown by a margin. obvhs tests its f32 boxes without padding, so a
/// ray that runs exactly along a box face (the edge of a flat patch: an axis-aligned wall's box
/// has zero thickness, and a direction component of 0 meets `0 * inf = NaN` in the slab test)
/// would miss; the Cornell camera's image diagonals run exactly along the room's edges.
struct PaddedBox(Aabb);

impl Boundable for PaddedBox {
    fn aabb(&self) -> Aabb {
        self.0
    }
}

fn v3a(v: DVec3) -> Vec3A {
    Vec3A::new(v.x as f32, v.y as f32, v.z as f32)
}

impl Tracer {
    /// Builds the BVH over every patch of `e`. A scene without patches gives a tracer that
    /// never hits.
    pub fn new(e: &Elements) -> Tracer {
        let mut tris = Vec::with_capacity(2 * e.patch_count());
        let mut quad = Vec::with_capacity(e.patch_count());
        for (i, pv) in e.patch_vertices.iter().enumerate() {
            let c: Vec<DVec3> = pv.iter().filter(|&&v| v != NO_VERTEX).map(|&v| e.vertex(v)).collect();
            tris.push(Tri { v: [c[0], c[1], c[2]], patch: i as u32, half: 0 });
            let is_quad = c.len() == 4;
            if is_quad {
                tris.push(Tri { v: [c[0], c[2], c[3]], patch: i as u32, half: 1 });
            }
            quad.push(is_quad);
        }
        // The margin: 64 f32 ulps of the scene's size (about 4e-6 of it), so that f32 rounding of
        // the coordinates and of the slab test can never lose a hit that the f64 test finds.
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for t in &tris {
            for v in t.v {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        let size = (hi - lo).max_element().max(lo.abs().max_element()).max(hi.abs().max_element());
        let pad = DVec3::splat(size * 4e-6 + f64::from(f32::MIN_POSITIVE));
        let boxes: Vec<PaddedBox> = tris
            .iter()
            .map(|t| {
                let l = t.v[0].min(t.v[1]).min(t.v[2]) - pad;
                let h = t.v[0].max(t.v[1]).max(t.v[2]) + pad;
                PaddedBox(Aabb::new(v3a(l), v3a(h)))
            })
            .collect();
        let bvh = if boxes.is_empty() {
            obvhs::cwbvh::CwBvh::default()
        } else {
            build_cwbvh(&boxes, BvhBuildParams::medium_build(), &mut std::time::Duration::default())
        };
        let normals = e.patch_normal.iter().map(|&n| DVec3::from(n)).collect();
        // obvhs's CWBVH node test clamps a child's entry distance to at least 1e-4 (absolute, world
        // units: `cwbvh/node.rs` EPSILON), so any back-off must exceed that at every scene scale.
        let backoff = if size.is_finite() { (size * 1e-3).max(1e-3) } else { 0.0 };
        Tracer { backoff, bvh, tris, normals, quad }
    }

    /// Number of triangles in the BVH.
    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// The closest patch hit with `t` in `(t_min, t_max)`, if any. Of coincident hits (within
    /// 1e-9 of the scene size: the two patches of a two-sided surface), a front face wins over a
    /// back face, so a two-sided surface shows the side that faces the ray.
    pub fn closest_hit(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<Hit> {
        self.closest_hit_skip(ray, t_min, t_max, u32::MAX)
    }

    /// As [`Tracer::closest_hit`], ignoring patch `skip` (the patch a ray starts on).
    pub fn closest_hit_skip(&self, ray: &Ray, t_min: f64, t_max: f64, skip: u32) -> Option<Hit> {
        if self.tris.is_empty() || t_max.partial_cmp(&t_min) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        // obvhs culls in f32; widen its interval slightly so that no f64 hit is lost to rounding.
        // The query starts `backoff` behind the origin: obvhs's node test discards children the
        // ray leaves within 1e-4 world units of its origin, so hits that close were lost (rays
        // leaving a wall next to a corner lost about 1e-3 of their hits; a millimetre scene
        // would lose most). Triangles are still tested in f64 from
        // the true origin, so this changes which nodes are visited, never a result.
        let back = self.backoff;
        let bmax = if t_max.is_finite() { ((t_max + back) * (1.0 + 1e-5)) as f32 } else { f32::INFINITY };
        // `+ 0.0` turns -0.0 into +0.0: obvhs's slab test misses every node for a direction
        // component of -0.0 (its inverse is -inf and meets 0 * inf = NaN).
        let bray = BRay::new(v3a(ray.origin - ray.dir * back), v3a(ray.dir + DVec3::ZERO), 0.0, bmax);
        let tie = self.backoff * 1e-6;
        let mut best: Option<(f64, usize, f64, f64, bool)> = None;
        let mut rh = RayHit::none();
        self.bvh.ray_traverse(bray, &mut rh, |_r, id| {
            let ti = self.bvh.primitive_indices[id] as usize;
            let tri = &self.tris[ti];
            if tri.patch == skip {
                return f32::INFINITY;
            }
            // A margin of 1e-12 closes the cracks on edges shared by two triangles (far below any
            // patch's size; a ray through an edge may then hit both, and either is right).
            let Some((t, u, v)) = ray_triangle_margin(ray, tri.v[0], tri.v[1], tri.v[2], 1e-12) else { return f32::INFINITY };
            if !(t > t_min && t < t_max) {
                return f32::INFINITY;
            }
            let front = ray.dir.dot(self.normals[tri.patch as usize]) < 0.0;
            let better = match best {
                None => true,
                Some(b) => t < b.0 - tie || (t <= b.0 + tie && front && !b.4) || (t < b.0 && (front || !b.4)),
            };
            if !better {
                return f32::INFINITY;
            }
            best = Some((t, ti, u, v, front));
            // Keep the culling distance just beyond the hit so that a coincident twin is still visited.
            ((t + back + tie) as f32) * (1.0 + 1e-6) + f32::MIN_POSITIVE
        });
        let (t, ti, u, v, front) = best?;
        let tri = &self.tris[ti];
        let p = tri.patch as usize;
        let weights = if self.quad[p] {
            // Parallelogram coordinates (s, q) from the half's barycentrics, then bilinear weights.
            let (s, q) = if tri.half == 0 { (u + v, v) } else { (u, u + v) };
            [(1.0 - s) * (1.0 - q), s * (1.0 - q), s * q, (1.0 - s) * q]
        } else {
            [1.0 - u - v, u, v, 0.0]
        };
        Some(Hit { t, patch: tri.patch, front, weights })
    }

    /// True when some patch lies on the ray with `t` in `(t_min, t_max)`.
    pub fn occluded(&self, ray: &Ray, t_min: f64, t_max: f64) -> bool {
        self.occluded_skip(ray, t_min, t_max, u32::MAX)
    }

    /// As [`Tracer::occluded`], ignoring patch `skip`: an any-hit query that stops at the first
    /// patch found (shadow rays), with the same f64 triangle test and interval as
    /// [`Tracer::closest_hit_skip`].
    pub fn occluded_skip(&self, ray: &Ray, t_min: f64, t_max: f64, skip: u32) -> bool {
        if self.tris.is_empty() || t_max.partial_cmp(&t_min) != Some(std::cmp::Ordering::Greater) {
            return false;
        }
        let back = self.backoff;
        let bmax = if t_max.is_finite() { ((t_max + back) * (1.0 + 1e-5)) as f32 } else { f32::INFINITY };
        let bray = BRay::new(v3a(ray.origin - ray.dir * back), v3a(ray.dir + DVec3::ZERO), 0.0, bmax);
        let missed = self.bvh.ray_traverse_miss(bray, |_r, id| {
            let tri = &self.tris[self.bvh.primitive_indices[id] as usize];
            if tri.patch == skip {
                return f32::INFINITY;
            }
            match ray_triangle_margin(ray, tri.v[0], tri.v[1], tri.v[2], 1e-12) {
                Some((t, _, _)) if t > t_min && t < t_max => 0.0,
                _ => f32::INFINITY,
            }
        });
        !missed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit square in z = 0 facing +z, split into 2 x 2 patches, plus a triangle at z = 1
    /// facing -z.
    fn scene() -> Elements {
        let mut e = Elements { bands: vec!["g".into()], ..Default::default() };
        for j in 0..3 {
            for i in 0..3 {
                e.vertices.push([i as f64 * 0.5, j as f64 * 0.5, 0.0]);
            }
        }
        for j in 0..2u32 {
            for i in 0..2u32 {
                let v = |a: u32, b: u32| (i + a) + 3 * (j + b);
                e.patch_vertices.push([v(0, 0), v(1, 0), v(1, 1), v(0, 1)]);
                e.patch_normal.push([0.0, 0.0, 1.0]);
            }
        }
        let base = e.vertices.len() as u32;
        e.vertices.extend([[0.0, 0.0, 1.0], [0.0, 1.0, 1.0], [1.0, 0.0, 1.0]]);
        e.patch_vertices.push([base, base + 1, base + 2, NO_VERTEX]);
        e.patch_normal.push([0.0, 0.0, -1.0]);
        e
    }

    #[test]
    fn hits_the_right_patch_with_bilinear_weights() {
        let t = Tracer::new(&scene());
        assert_eq!(t.triangle_count(), 9);
        let r = Ray::new(DVec3::new(0.6, 0.3, 0.5), -DVec3::Z);
        let h = t.closest_hit(&r, 0.0, f64::INFINITY).unwrap();
        assert_eq!(h.patch, 1);
        assert!((h.t - 0.5).abs() < 1e-12);
        assert!(h.front);
        // (0.6, 0.3) in patch 1 spanning x 0.5..1, y 0..0.5: s = 0.2, q = 0.6.
        let want = [0.8 * 0.4, 0.2 * 0.4, 0.2 * 0.6, 0.8 * 0.6];
        for k in 0..4 {
            assert!((h.weights[k] - want[k]).abs() < 1e-12, "{:?}", h.weights);
        }
    }

    /// The any-hit query agrees with the closest-hit query on every ray of a sweep (including
    /// skips, limits and rays along patch edges).
    #[test]
    fn occluded_agrees_with_closest_hit() {
        let t = Tracer::new(&scene());
        let mut n = 0;
        for i in 0..21 {
            for j in 0..21 {
                for (dz, skip) in [(-1.0, u32::MAX), (1.0, u32::MAX), (-1.0, 0), (0.3, 2)] {
                    let o = DVec3::new(i as f64 * 0.05, j as f64 * 0.05, 0.5);
                    let ray = Ray::new(o, DVec3::new(0.1, -0.05, dz).normalize());
                    for t_max in [0.3, 0.6, f64::INFINITY] {
                        let want = t.closest_hit_skip(&ray, 0.0, t_max, skip).is_some();
                        assert_eq!(t.occluded_skip(&ray, 0.0, t_max, skip), want, "{o:?} {dz} skip {skip} t_max {t_max}");
                        n += usize::from(want);
                    }
                }
            }
        }
        assert!(n > 500, "{n} hits");
    }

    #[test]
    fn back_faces_skip_and_limits() {
        let t = Tracer::new(&scene());
        let up = Ray::new(DVec3::new(0.2, 0.2, 0.5), DVec3::Z);
        let h = t.closest_hit(&up, 0.0, f64::INFINITY).unwrap();
        assert_eq!(h.patch, 4);
        assert!(h.front, "the triangle faces -z, the ray goes +z: front");
        let down = Ray::new(DVec3::new(0.2, 0.2, 2.0), -DVec3::Z);
        let h = t.closest_hit(&down, 0.0, f64::INFINITY).unwrap();
        assert_eq!(h.patch, 4);
        assert!(!h.front);
        let h = t.closest_hit_skip(&down, 0.0, f64::INFINITY, 4).unwrap();
        assert_eq!(h.patch, 0);
        assert!(!t.occluded(&down, 0.0, 0.9));
        assert!(t.occluded(&down, 0.0, 1.1));
        // Negative zeros in the direction (from `-DVec3::Z`) must not make the BVH miss.
        let nz = Ray::new(DVec3::new(0.3, 0.3, 1.0), DVec3::new(-0.0, -0.0, -1.0));
        assert_eq!(t.closest_hit_skip(&nz, 0.0, f64::INFINITY, 4).map(|h| h.patch), Some(0));
        let miss = Ray::new(DVec3::new(5.0, 5.0, 0.5), -DVec3::Z);
        assert!(t.closest_hit(&miss, 0.0, f64::INFINITY).is_none());
    }

    #[test]
    fn front_face_wins_over_a_coincident_back_face() {
        // A two-sided unit square: two coincident patches facing apart, in either order.
        for order in [[1.0, -1.0], [-1.0, 1.0]] {
            let mut e = Elements { bands: vec!["g".into()], ..Default::default() };
            e.vertices = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
            for nz in order {
                e.patch_vertices.push(if nz > 0.0 { [0, 1, 2, 3] } else { [0, 3, 2, 1] });
                e.patch_normal.push([0.0, 0.0, nz]);
            }
            let t = Tracer::new(&e);
            for (z, d) in [(1.0, -1.0), (-1.0, 1.0)] {
                let h = t.closest_hit(&Ray::new(DVec3::new(0.3, 0.6, z), DVec3::new(0.0, 0.0, d)), 0.0, f64::INFINITY).unwrap();
                assert!(h.front, "order {order:?}, from z = {z}: {h:?}");
                assert_eq!(e.patch_normal[h.patch as usize][2], z);
            }
        }
    }

    #[test]
    fn rays_along_patch_edges_hit() {
        // The unit square's patches have boxes of zero thickness in z; rays exactly on their edges
        // (x = 0, x = 0.5, y = 1) with direction components of exactly 0 must still hit.
        let t = Tracer::new(&scene());
        for (o, want) in [([0.0, 0.3, 0.5], 0u32), ([0.5, 0.3, 0.5], 0), ([0.3, 1.0, 0.5], 2), ([1.0, 1.0, 0.5], 3), ([0.0, 0.0, 0.5], 0)] {
            let r = Ray::new(DVec3::from(o), DVec3::new(0.0, 0.0, -1.0));
            let h = t.closest_hit_skip(&r, 0.0, f64::INFINITY, 4).unwrap_or_else(|| panic!("ray at {o:?} missed"));
            // On a shared edge either neighbour is right; the corner weights put the hit on it.
            assert!(h.patch == want || h.weights.iter().filter(|&&w| w.abs() < 1e-12).count() >= 2, "{o:?}: {h:?}");
            assert!((h.t - 0.5).abs() < 1e-12);
        }
        // A ray in the plane of the square, along its edge y = 0, grazes it: no spurious hit of
        // zero-area intersections is required, but nothing may panic either.
        let _ = t.closest_hit(&Ray::new(DVec3::new(-1.0, 0.0, 0.0), DVec3::X), 0.0, f64::INFINITY);
    }

    #[test]
    fn random_rays_agree_with_brute_force() {
        let e = scene();
        let t = Tracer::new(&e);
        let mut s = 12345u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..2000 {
            let o = DVec3::new(rnd() * 1.4 - 0.2, rnd() * 1.4 - 0.2, rnd() * 1.2 - 0.1);
            let d = DVec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5).normalize();
            let r = Ray::new(o, d);
            let mut best: Option<(f64, u32)> = None;
            for (i, pv) in e.patch_vertices.iter().enumerate() {
                let c: Vec<DVec3> = pv.iter().filter(|&&v| v != NO_VERTEX).map(|&v| e.vertex(v)).collect();
                let mut halves = vec![(c[0], c[1], c[2])];
                if c.len() == 4 {
                    halves.push((c[0], c[2], c[3]));
                }
                for (a, b, cc) in halves {
                    if let Some((tt, _, _)) = ray_triangle(&r, a, b, cc) {
                        if tt > 0.0 && best.is_none_or(|x| tt < x.0) {
                            best = Some((tt, i as u32));
                        }
                    }
                }
            }
            let h = t.closest_hit(&r, 0.0, f64::INFINITY);
            match (best, h) {
                (None, None) => {}
                (Some((bt, _)), Some(h)) => assert!((bt - h.t).abs() < 1e-12),
                (b, h) => panic!("brute force {b:?} vs bvh {h:?}"),
            }
        }
    }
}

#[cfg(test)]
mod stress {
    use super::*;

    /// A closed box of edge `scale`, 8 x 8 patches a face, facing inward.
    fn closed_box(scale: f64) -> Elements {
        let mut e = Elements { bands: vec!["g".into()], ..Default::default() };
        let n = 8;
        let faces: [(DVec3, DVec3, DVec3); 6] = [
            (DVec3::ZERO, DVec3::Z, DVec3::X),
            (DVec3::Y, DVec3::X, DVec3::Z),
            (DVec3::ZERO, DVec3::X, DVec3::Y),
            (DVec3::Z, DVec3::Y, DVec3::X),
            (DVec3::ZERO, DVec3::Y, DVec3::Z),
            (DVec3::X, DVec3::Z, DVec3::Y),
        ];
        for (o, u, v) in faces {
            let base = e.vertices.len() as u32;
            for j in 0..=n {
                for i in 0..=n {
                    e.vertices.push(((o + u * (i as f64 / n as f64) + v * (j as f64 / n as f64)) * scale).to_array());
                }
            }
            for j in 0..n {
                for i in 0..n {
                    let id = |a: u32, b: u32| base + (i + a) + (n + 1) * (j + b);
                    e.patch_vertices.push([id(0, 0), id(1, 0), id(1, 1), id(0, 1)]);
                    e.patch_normal.push(u.cross(v).to_array());
                }
            }
        }
        e
    }

    #[test]
    fn no_ray_escapes_a_closed_box_at_any_scale() {
        for scale in [1e-3, 1.0, 1e3] {
            escapes(scale);
        }
    }

    fn escapes(scale: f64) {
        let e = closed_box(scale);
        let t = Tracer::new(&e);
        let mut s = 99u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut misses = 0;
        let n = 200_000;
        for k in 0..n {
            let p = k % e.patch_vertices.len();
            let c: Vec<DVec3> = e.patch_vertices[p].iter().map(|&v| e.vertex(v)).collect();
            // Start points on the patch, often right at its edges and corners.
            // (A start exactly on the box's edge may legitimately leave it.)
            let (a, b) = match k % 4 {
                0 => (rnd(), rnd()),
                1 => (1e-9, rnd()),
                2 => (1.0 - 1e-9, 1.0 - 1e-9),
                _ => (rnd() * 1e-6, rnd()),
            };
            let o = c[0] + (c[1] - c[0]) * a + (c[3] - c[0]) * b;
            let nrm = DVec3::from(e.patch_normal[p]);
            let (tu, tv) = zonal_core::geom::basis(nrm);
            let (r1, r2) = (rnd(), rnd());
            let (sx, sy) = ((2.0 * std::f64::consts::PI * r1).cos() * r2.sqrt(), (2.0 * std::f64::consts::PI * r1).sin() * r2.sqrt());
            let d = (tu * sx + tv * sy + nrm * (1.0 - r2).max(0.0).sqrt()).normalize();
            if t.closest_hit_skip(&Ray::new(o, d), 0.0, f64::INFINITY, p as u32).is_none() {
                misses += 1;
                if misses < 6 {
                    let r = Ray::new(o, d);
                    let mut bf = None;
                    for tri in &t.tris {
                        if tri.patch as usize == p { continue; }
                        if let Some((tt, u, v)) = ray_triangle(&r, tri.v[0], tri.v[1], tri.v[2]) {
                            if tt > 0.0 && bf.is_none_or(|(b, _, _, _): (f64, u32, f64, f64)| tt < b) { bf = Some((tt, tri.patch, u, v)); }
                        }
                    }
                    eprintln!("DBG miss k={k} case {} o={o:?} d={d:?} brute={bf:?}", k % 4);
                }
            }
        }
        assert_eq!(misses, 0, "{misses} of {n} rays from the walls escaped the closed box of size {scale}");
    }
}
