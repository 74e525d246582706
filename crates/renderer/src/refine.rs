//! Light-driven patch refinement before the solve (`docs/model.md` section 11).
//!
//! A patch is one radiosity. Where the direct light from emitting patches changes much across a
//! patch, the solve carries it to the rest of the scene as if it were spread evenly, and the error
//! is not random: it follows the geometry. The case that made this visible is a Blender light
//! panel (emissive on both sides) 2 cm under a ceiling: the ceiling above the panel is lit
//! hundreds of times brighter than beside it, a 10 cm patch straddling the panel's edge shows that
//! light to the room through its uncovered half, and the whole room read 7 % bright
//! (`docs/notes/2026-12-25-cavity-bias.md`).
//!
//! The error of one patch in what it sends to the rest is `int (B(x) - B_mean) (F(x -> j) -
//! F_mean(j)) dx` summed over receivers `j`: it needs both the light and the patch's view of the
//! scene to change across the patch, and is at most `A (B_max - B_min) 2 TV`, with `TV` how much the
//! view changes (a total-variation distance, below). A wall whose light falls off smoothly but
//! which sees the same room from every point is carried right; the ceiling patch whose one half
//! sees the panel's back at 2 cm and the other half the room is not.
//!
//! So for every reflecting patch we estimate, at nine points, the direct irradiance `sum_b E_d,b`
//! (the bake's estimate, [`DirectProbe`]: closed form per light, shadow rays through the zones only
//! for the visible fraction) and the scene surface met in each of [`VIEW_RAYS`] fixed directions.
//! The patch's measure is `A (max - min)` of the irradiance times the largest total-variation
//! distance between one point's distribution of surfaces met and the patch's mean. A patch is
//! split in four (edge midpoints; children of a parallelogram are parallelograms, of a triangle
//! similar triangles, each a quarter of the area) while its measure exceeds `tolerance` times the
//! direct light all reflecting patches receive, `sum A mean`,
//! level by level, largest first, until no patch is above it, the patches reach `levels` splits, or
//! the added patches reach `max_growth` times the patches there were. Children take their parent's
//! place in the patch order and share the midpoints of edges with neighbours split too (a
//! neighbour left whole meets them at a T-junction: the geometry stays watertight).
//!
//! The measure leaves reflectance out on purpose: the split, and so the factors, must not change
//! when a user changes a colour (`geometry_hash`: a colour change reruns the solve, not the
//! factors). It changes with the geometry, the media's Kt and the lights' relative emission; a
//! surface that turns from black (never split) to reflecting changes it too.

use crate::bake::{DirectProbe, ProbeScratch};
use rayon::prelude::*;
use std::collections::HashMap;
use zonal_core::sampling::cosine_direction;
use zonal_core::sobol::RowSampler;
use zonal_core::{DVec3, Elements, Ray, NO_VERTEX};
use zonal_format::reports::PatchRefinementReport;
use zonal_media::fine::FineMedium;
use zonal_scene::PatchRefinement;
use zonal_trace::Tracer;

/// Most `points x emitting patches` the refinement takes on (each costs one closed-form polygon
/// integral); beyond it, refinement is left out and the report says so.
pub const WORK_LIMIT: f64 = 2e9;

/// One leaf of a patch's split tree.
#[derive(Clone, Copy, Debug)]
struct Piece {
    corners: [u32; 4],
    level: u32,
    /// `A (max - min)` of the direct irradiance at its points times the change of its view
    /// ([`view_change`]) (W).
    spread: f64,
}

/// The parameters of a piece's nine points: a 3 x 3 grid of cell centres `(u, v)` on a
/// parallelogram, the centroids `(u, v)` (barycentric weights of corners 1 and 2) of the nine
/// similar sub-triangles on a triangle.
fn params(triangle: bool) -> [(f64, f64); 9] {
    let mut out = [(0.0, 0.0); 9];
    let mut k = 0;
    for b in 0..3 {
        if triangle {
            for a in 0..(3 - b) {
                out[k] = ((a as f64 + 1.0 / 3.0) / 3.0, (b as f64 + 1.0 / 3.0) / 3.0);
                k += 1;
                if a + b < 2 {
                    out[k] = ((a as f64 + 2.0 / 3.0) / 3.0, (b as f64 + 2.0 / 3.0) / 3.0);
                    k += 1;
                }
            }
        } else {
            for a in 0..3 {
                out[k] = ((a as f64 + 0.5) / 3.0, (b as f64 + 0.5) / 3.0);
                k += 1;
            }
        }
    }
    debug_assert_eq!(k, 9);
    out
}

/// The point of parameters `(u, v)` on a piece with corners `c`.
fn point(c: &[DVec3], (u, v): (f64, f64)) -> DVec3 {
    if c.len() == 4 {
        c[0] * ((1.0 - u) * (1.0 - v)) + c[1] * (u * (1.0 - v)) + c[2] * (u * v) + c[3] * ((1.0 - u) * v)
    } else {
        c[0] * (1.0 - u - v) + c[1] * u + c[2] * v
    }
}

/// Directions per point in which a piece's view of the scene is compared.
pub const VIEW_RAYS: u32 = 16;

/// The fixed sample pairs of the [`VIEW_RAYS`] view directions (the same at every point).
fn view_samples() -> [(f64, f64); VIEW_RAYS as usize] {
    let smp = RowSampler::new(0x7669_6577, 0);
    std::array::from_fn(|k| (smp.direction(k as u32, 0), smp.direction(k as u32, 1)))
}

/// The surface (scene surface index, `u32::MAX` for nothing) that each of the fixed
/// cosine-distributed directions `dirs` about `n` meets from `x`, skipping patch `skip`.
fn view(tracer: &Tracer, surface: &[u32], dirs: &[(f64, f64); VIEW_RAYS as usize], x: DVec3, n: DVec3, skip: u32) -> [u32; VIEW_RAYS as usize] {
    let mut out = [u32::MAX; VIEW_RAYS as usize];
    for (o, &(u1, u2)) in out.iter_mut().zip(dirs) {
        let d = cosine_direction(n, u1, u2);
        if let Some(h) = tracer.closest_hit_skip(&Ray::new(x, d), 0.0, f64::INFINITY, skip) {
            *o = surface[h.patch as usize];
        }
    }
    out
}

/// How much a piece's view changes across it: the largest total-variation distance between one
/// point's distribution of surfaces met and the piece's mean distribution (0: every point sees the
/// same surfaces in the same proportions; 1: points see disjoint surfaces, as the two halves of a
/// ceiling patch that straddles a light panel's edge do, one the panel's back, one the room).
fn view_change(seen: &[[u32; VIEW_RAYS as usize]]) -> f64 {
    let mut kinds: Vec<u32> = seen.iter().flatten().copied().collect();
    kinds.sort_unstable();
    kinds.dedup();
    if kinds.len() < 2 {
        return 0.0;
    }
    let count = |v: &[u32; VIEW_RAYS as usize], s: u32| v.iter().filter(|&&x| x == s).count() as f64 / VIEW_RAYS as f64;
    let mean: Vec<f64> = kinds.iter().map(|&s| seen.iter().map(|v| count(v, s)).sum::<f64>() / seen.len() as f64).collect();
    seen.iter().map(|v| 0.5 * kinds.iter().zip(&mean).map(|(&s, m)| (count(v, s) - m).abs()).sum::<f64>()).fold(0.0, f64::max)
}

/// Splits patches of `e` across which the direct light changes much (module docs). `e` must hold
/// its zones (the light is seen through them). Returns what it did; `e` is unchanged when nothing
/// was split.
pub fn refine_patches(e: &mut Elements, settings: &PatchRefinement) -> PatchRefinementReport {
    let t0 = std::time::Instant::now();
    let np = e.patch_count();
    let nb = e.band_count();
    let mut rep = PatchRefinementReport { patches_before: np as u64, ..Default::default() };
    let done = |mut r: PatchRefinementReport, why: &str| {
        r.stopped_by = why.to_string();
        r.seconds = t0.elapsed().as_secs_f64();
        r
    };
    if settings.tolerance <= 0.0 || settings.levels == 0 {
        return done(rep, "off");
    }
    let reflects = |i: usize| e.patch_reflectance[i * nb..(i + 1) * nb].iter().any(|&r| r > 0.0);
    let candidates: Vec<usize> = (0..np).filter(|&i| reflects(i) && e.patch_area[i] > 0.0).collect();
    if candidates.is_empty() {
        return done(rep, "no reflecting patches");
    }
    let tracer = Tracer::new(e);
    let medium = FineMedium::from_zones(e);
    let probe = DirectProbe::new(e, &tracer, &medium);
    rep.emitting_patches = probe.light_count() as u64;
    if probe.light_count() == 0 {
        return done(rep, "no emitting patches");
    }
    if candidates.len() as f64 * 9.0 * probe.light_count() as f64 > WORK_LIMIT {
        return done(rep, "work");
    }
    let samples = settings.samples;
    let dirs = view_samples();
    let eps = 1e-7 * e.bounds().map_or(1.0, |(lo, hi)| (hi - lo).length()).max(f64::MIN_POSITIVE);
    let eval = |i: usize, corners: &[u32; 4], verts: &[[f64; 3]], sc: &mut ProbeScratch, out: &mut [f64]| -> (f64, f64) {
        let c: Vec<DVec3> = corners.iter().filter(|&&v| v != NO_VERTEX).map(|&v| DVec3::from(verts[v as usize])).collect();
        let n = DVec3::from(e.patch_normal[i]);
        let p = params(c.len() == 3);
        let (mut lo, mut hi, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
        let mut seen: Vec<[u32; VIEW_RAYS as usize]> = Vec::with_capacity(9);
        for &uv in &p {
            let x = point(&c, uv);
            probe.surface(x, n, i as u32, samples, sc, out);
            let y: f64 = out.iter().sum();
            lo = lo.min(y);
            hi = hi.max(y);
            sum += y;
            seen.push(view(&tracer, &e.patch_surface, &dirs, x + n * eps, n, i as u32));
        }
        ((hi - lo) * view_change(&seen), sum / 9.0)
    };
    // Level 0: every reflecting patch.
    let first: Vec<(f64, f64)> = candidates
        .par_iter()
        .map_init(|| (DirectProbe::scratch(nb), vec![0.0; nb]), |(sc, out), &i| eval(i, &e.patch_vertices[i], &e.vertices, sc, out))
        .collect();
    rep.points = 9 * candidates.len() as u64;
    let mut leaves: Vec<Vec<Piece>> = (0..np).map(|i| vec![Piece { corners: e.patch_vertices[i], level: 0, spread: 0.0 }]).collect();
    let mut total = 0.0;
    for (&i, &(spread, mean)) in candidates.iter().zip(&first) {
        let a = e.patch_area[i];
        leaves[i][0].spread = a * spread;
        total += a * mean;
    }
    if !(total > 0.0) {
        return done(rep, "no emitting patches");
    }
    let threshold = settings.tolerance * total;
    let budget = (settings.max_growth * np as f64).floor() as u64;
    let mut verts = e.vertices.clone();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
    let mut midpoint = |a: u32, b: u32, verts: &mut Vec<[f64; 3]>| -> u32 {
        let key = (a.min(b), a.max(b));
        *mid.entry(key).or_insert_with(|| {
            let p = (DVec3::from(verts[a as usize]) + DVec3::from(verts[b as usize])) * 0.5;
            verts.push(p.to_array());
            (verts.len() - 1) as u32
        })
    };
    let mut why = "tolerance";
    loop {
        // The pieces above the threshold, largest first.
        let mut over: Vec<(f64, usize, usize)> = vec![];
        let mut at_bottom = false;
        for &i in &candidates {
            for (k, p) in leaves[i].iter().enumerate() {
                if p.spread > threshold {
                    if p.level < settings.levels {
                        over.push((p.spread, i, k));
                    } else {
                        at_bottom = true;
                    }
                }
            }
        }
        if over.is_empty() {
            if at_bottom {
                why = "levels";
            }
            break;
        }
        over.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let room = (budget.saturating_sub(rep.patches_added) / 3) as usize;
        if room < over.len() {
            over.truncate(room);
            why = "max_growth";
        }
        if over.is_empty() {
            break;
        }
        // Split (sequential: the shared midpoints), then estimate the children in parallel.
        let mut children: Vec<(usize, usize, [u32; 4], u32)> = Vec::with_capacity(4 * over.len());
        for &(_, i, k) in &over {
            let p = leaves[i][k];
            let c = p.corners;
            let l = p.level + 1;
            if c[3] == NO_VERTEX {
                let (m01, m12, m20) = (midpoint(c[0], c[1], &mut verts), midpoint(c[1], c[2], &mut verts), midpoint(c[2], c[0], &mut verts));
                for q in [[c[0], m01, m20], [m01, c[1], m12], [m20, m12, c[2]], [m01, m12, m20]] {
                    children.push((i, k, [q[0], q[1], q[2], NO_VERTEX], l));
                }
            } else {
                let (m01, m12, m23, m30) = (midpoint(c[0], c[1], &mut verts), midpoint(c[1], c[2], &mut verts), midpoint(c[2], c[3], &mut verts), midpoint(c[3], c[0], &mut verts));
                let centre = midpoint(m01, m23, &mut verts);
                for q in [[c[0], m01, centre, m30], [m01, c[1], m12, centre], [centre, m12, c[2], m23], [m30, centre, m23, c[3]]] {
                    children.push((i, k, q, l));
                }
            }
        }
        let vref = &verts;
        let est: Vec<(f64, f64)> = children
            .par_iter()
            .map_init(|| (DirectProbe::scratch(nb), vec![0.0; nb]), |(sc, out), (i, _, q, _)| eval(*i, q, vref, sc, out))
            .collect();
        rep.points += 9 * children.len() as u64;
        rep.splits += over.len() as u64;
        rep.patches_added += 3 * over.len() as u64;
        // Replace each split piece by its four children, in place.
        let mut by_patch: HashMap<usize, Vec<(usize, Vec<Piece>)>> = HashMap::new();
        for (chunk, e4) in children.chunks(4).zip(est.chunks(4)) {
            let (i, k) = (chunk[0].0, chunk[0].1);
            let a = e.patch_area[i] / 4f64.powi(chunk[0].3 as i32);
            let kids = chunk.iter().zip(e4).map(|(c, &(s, _))| Piece { corners: c.2, level: c.3, spread: a * s }).collect();
            rep.deepest_level = rep.deepest_level.max(chunk[0].3);
            by_patch.entry(i).or_default().push((k, kids));
        }
        for (i, mut splits) in by_patch {
            splits.sort_by_key(|s| std::cmp::Reverse(s.0));
            for (k, kids) in splits {
                leaves[i].splice(k..=k, kids);
            }
        }
        if why == "max_growth" {
            break;
        }
    }
    rep.largest_left = candidates.iter().flat_map(|&i| leaves[i].iter().map(|p| p.spread)).fold(0.0, f64::max) / total;
    if rep.splits > 0 {
        rebuild(e, &leaves, verts);
    }
    done(rep, why)
}

/// Replaces `e`'s patch arrays by the leaves, in patch order.
fn rebuild(e: &mut Elements, leaves: &[Vec<Piece>], verts: Vec<[f64; 3]>) {
    let nb = e.band_count();
    let n: usize = leaves.iter().map(|l| l.len()).sum();
    let mut pv = Vec::with_capacity(n);
    let mut area = Vec::with_capacity(n);
    let mut normal = Vec::with_capacity(n);
    let mut centroid = Vec::with_capacity(n);
    let mut surface = Vec::with_capacity(n);
    let mut refl = Vec::with_capacity(n * nb);
    let mut emis = Vec::with_capacity(n * nb);
    for (i, l) in leaves.iter().enumerate() {
        for p in l {
            pv.push(p.corners);
            area.push(e.patch_area[i] / 4f64.powi(p.level as i32));
            normal.push(e.patch_normal[i]);
            let c: Vec<DVec3> = p.corners.iter().filter(|&&v| v != NO_VERTEX).map(|&v| DVec3::from(verts[v as usize])).collect();
            centroid.push((c.iter().copied().sum::<DVec3>() / c.len() as f64).to_array());
            surface.push(e.patch_surface[i]);
            refl.extend_from_slice(&e.patch_reflectance[i * nb..(i + 1) * nb]);
            emis.extend_from_slice(&e.patch_emission[i * nb..(i + 1) * nb]);
        }
    }
    e.vertices = verts;
    e.patch_vertices = pv;
    e.patch_area = area;
    e.patch_normal = normal;
    e.patch_centroid = centroid;
    e.patch_surface = surface;
    e.patch_reflectance = refl;
    e.patch_emission = emis;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::add_quad;

    /// A floor (2 x 2 patches of 0.5 m, plus one triangle beside it) under a small downward light
    /// whose outline crosses the floor's patches: the light's shadow-free falloff is strong near it.
    fn scene() -> Elements {
        let mut e = Elements { bands: vec!["a".into(), "b".into()], ..Default::default() };
        add_quad(&mut e, DVec3::ZERO, DVec3::X, DVec3::Y, 2, 2, 0, &[0.5, 0.7], &[0.0, 0.0]);
        let v = e.vertices.len() as u32;
        for p in [[1.1, 0.0, 0.0], [1.6, 0.0, 0.0], [1.1, 0.5, 0.0]] {
            e.vertices.push(p);
        }
        e.patch_vertices.push([v, v + 1, v + 2, NO_VERTEX]);
        e.patch_area.push(0.125);
        e.patch_normal.push([0.0, 0.0, 1.0]);
        e.patch_centroid.push([(1.1 + 1.6 + 1.1) / 3.0, 0.5 / 3.0, 0.0]);
        e.patch_surface.push(1);
        e.patch_reflectance.extend([0.3, 0.3]);
        e.patch_emission.extend([0.0, 0.0]);
        add_quad(&mut e, DVec3::new(0.4, 0.4, 0.05), DVec3::new(0.0, 0.2, 0.0), DVec3::new(0.2, 0.0, 0.0), 1, 1, 2, &[0.0, 0.0], &[10.0, 5.0]);
        e
    }

    fn corners(e: &Elements, i: usize) -> Vec<DVec3> {
        e.patch_corners(i).collect()
    }

    /// Children tile their parent exactly: areas sum to the parent's (each a quarter per level),
    /// the same normal, surface and materials, corners on the parent's plane and inside it, the
    /// centroid the corners' mean; a shared edge's midpoint is one vertex.
    #[test]
    fn children_tile_their_parents() {
        let before = scene();
        let mut e = before.clone();
        let r = refine_patches(&mut e, &PatchRefinement { tolerance: 1e-3, levels: 2, samples: 16, max_growth: 100.0 });
        assert!(r.splits >= 4 && r.deepest_level == 2, "{r:?}");
        assert_eq!(e.patch_count() as u64, r.patches_before + r.patches_added);
        e.check_shapes().unwrap();
        for s in 0..3u32 {
            let area = |e: &Elements| -> f64 { (0..e.patch_count()).filter(|&i| e.patch_surface[i] == s).map(|i| e.patch_area[i]).sum() };
            assert!((area(&e) - area(&before)).abs() < 1e-15, "surface {s}");
        }
        for i in 0..e.patch_count() {
            let c = corners(&e, i);
            let n = DVec3::from(e.patch_normal[i]);
            let geometric = if c.len() == 4 { (c[1] - c[0]).cross(c[3] - c[0]) } else { 0.5 * (c[1] - c[0]).cross(c[2] - c[0]) };
            assert!((geometric.length() - e.patch_area[i]).abs() < 1e-12, "patch {i}: area");
            assert!(geometric.normalize().dot(n) > 1.0 - 1e-12, "patch {i}: counter-clockwise about its normal");
            let mean = c.iter().copied().sum::<DVec3>() / c.len() as f64;
            assert!((mean - DVec3::from(e.patch_centroid[i])).length() < 1e-15);
            if c.len() == 4 {
                assert!(((c[0] + c[2]) - (c[1] + c[3])).length() < 1e-15, "patch {i}: a parallelogram");
            }
        }
        // The light (reflectance 0) is never split; materials follow the surface.
        assert_eq!(e.patch_surface.iter().filter(|&&s| s == 2).count(), 1);
        for i in 0..e.patch_count() {
            let want = if e.patch_surface[i] == 1 { [0.3, 0.3] } else if e.patch_surface[i] == 0 { [0.5, 0.7] } else { [0.0, 0.0] };
            assert_eq!(&e.patch_reflectance[2 * i..2 * i + 2], &want);
        }
        // No two vertices coincide: neighbours split on both sides of an edge share its midpoint.
        let mut seen = std::collections::HashSet::new();
        for v in &e.vertices {
            assert!(seen.insert([v[0].to_bits(), v[1].to_bits(), v[2].to_bits()]), "duplicate vertex {v:?}");
        }
    }

    /// Deterministic, ordered (children in their parent's place), and bounded: the budget stops it
    /// largest first, tolerance 0 turns it off, a scene without light is left alone.
    #[test]
    fn deterministic_bounded_and_off() {
        let s = PatchRefinement { tolerance: 1e-3, levels: 3, samples: 16, max_growth: 100.0 };
        let (mut a, mut b) = (scene(), scene());
        let (ra, rb) = (refine_patches(&mut a, &s), refine_patches(&mut b, &s));
        assert_eq!(a, b);
        assert_eq!((ra.splits, ra.points), (rb.splits, rb.points));
        assert!(a.patch_surface.windows(2).all(|w| w[0] <= w[1]), "children stay in their parent's place");
        let mut c = scene();
        let rc = refine_patches(&mut c, &PatchRefinement { max_growth: 1.0, ..s });
        assert_eq!(rc.stopped_by, "max_growth");
        assert!(rc.patches_added <= 6 && rc.patches_added > 0, "{rc:?}");
        let mut off = scene();
        assert_eq!(refine_patches(&mut off, &PatchRefinement { tolerance: 0.0, ..s }).stopped_by, "off");
        assert_eq!(off, scene());
        let mut dark = scene();
        for x in dark.patch_emission.iter_mut() {
            *x = 0.0;
        }
        let before = dark.clone();
        assert_eq!(refine_patches(&mut dark, &s).stopped_by, "no emitting patches");
        assert_eq!(dark, before);
    }
}
