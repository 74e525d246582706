//! The cluster tree and its blocks ([`build`]): see the module documentation of
//! [`crate::hierarchy`] for the splits and the admissibility of a block.

use super::*;

/// What a node's members are, for the admissibility of its blocks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Class {
    /// Zones only.
    Zones,
    /// Patches of one plane: normal and offset `n . x`.
    Plane([f64; 3], f64),
    /// Patches within the normal cone.
    Cone,
    /// Anything else: never one side of a far block.
    Mixed,
}

pub(super) struct Node {
    pub(super) child: [u32; 2],
    pub(super) element: u32,
    pub(super) lo: DVec3,
    pub(super) hi: DVec3,
    pub(super) class: Class,
    /// Sum of `A` (patches) and `max_b Kt V` (zones): the node's exchange capacity (m^2).
    pub(super) capacity: f64,
    /// Largest Kt of its zones over the bands (1/m).
    pub(super) kt_max: f64,
    /// Some member is an emitting zone.
    pub(super) emitting_zones: bool,
}

pub(super) struct BuildInput<'a> {
    pub(super) e: &'a Elements,
    pub(super) center: Vec<DVec3>,
    pub(super) lo: Vec<DVec3>,
    pub(super) hi: Vec<DVec3>,
    pub(super) capacity: Vec<f64>,
    pub(super) kt_max: Vec<f64>,
    pub(super) cone_cos: f64,
    /// Per element: it emits (any band).
    pub(super) emits: Vec<bool>,
    /// Plane tolerance (m).
    pub(super) eps: f64,
    pub(super) nodes: Vec<Node>,
    pub(super) depth: usize,
}

impl BuildInput<'_> {
    pub(super) fn class(&self, items: &[u32]) -> Class {
        let p = self.e.patch_count() as u32;
        let patches = items.iter().filter(|&&i| i < p).count();
        if patches == 0 {
            // Emitting zones likewise never share a far block's side with zones that do not
            // emit: a block carries its side's radiosity as a share-weighted mean, and a zone of
            // flame beside dark smoke has a radiosity orders of magnitude apart (blender-fire at
            // 0.1 m patches: 1.3 % too much of the flame's light reached the surfaces).
            let emitters = items.iter().filter(|&&i| self.emits[i as usize]).count();
            if emitters > 0 && emitters < items.len() {
                return Class::Mixed;
            }
            return Class::Zones;
        }
        if patches < items.len() {
            return Class::Mixed;
        }
        // Emitting patches never share a part with others: within a part a block's exchange is
        // split by area, so a light mixed with the ceiling patches hidden behind it would hand
        // them a share of its light (cornell-fog at 0.04 m: the floor's direct light 16 % low).
        let emitters = items.iter().filter(|&&i| self.emits[i as usize]).count();
        if emitters > 0 && emitters < items.len() {
            return Class::Mixed;
        }
        let nrm = |i: u32| DVec3::from(self.e.patch_normal[i as usize]);
        let n0 = nrm(items[0]);
        let off0 = n0.dot(self.center[items[0] as usize]);
        if items.iter().all(|&i| (nrm(i) - n0).length() <= 1e-9 && (n0.dot(self.center[i as usize]) - off0).abs() <= self.eps) {
            return Class::Plane(n0.to_array(), off0);
        }
        let mean: DVec3 = items.iter().map(|&i| nrm(i)).sum();
        if mean.length() < 1e-12 {
            return Class::Mixed;
        }
        let m = mean.normalize();
        if items.iter().all(|&i| nrm(i).dot(m) >= self.cone_cos) {
            Class::Cone
        } else {
            Class::Mixed
        }
    }

    /// Builds the subtree over `items` (preorder) and returns its root.
    pub(super) fn node(&mut self, items: &mut [u32], depth: usize) -> u32 {
        let id = self.nodes.len() as u32;
        self.depth = self.depth.max(depth);
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for &i in items.iter() {
            lo = lo.min(self.lo[i as usize]);
            hi = hi.max(self.hi[i as usize]);
        }
        let class = self.class(items);
        let (mut capacity, mut kt_max) = (0.0, 0.0f64);
        for &i in items.iter() {
            capacity += self.capacity[i as usize];
            kt_max = kt_max.max(self.kt_max[i as usize]);
        }
        let p = self.e.patch_count() as u32;
        let emitting_zones = items.iter().any(|&i| i >= p && self.emits[i as usize]);
        self.nodes.push(Node { child: [NONE, NONE], element: NONE, lo, hi, class, capacity, kt_max, emitting_zones });
        if items.len() == 1 {
            self.nodes[id as usize].element = items[0];
            return id;
        }
        let mid = self.split(items, class);
        let (left, right) = items.split_at_mut(mid);
        let c0 = self.node(left, depth + 1);
        let c1 = self.node(right, depth + 1);
        self.nodes[id as usize].child = [c0, c1];
        id
    }

    /// Reorders `items` and returns the split point (both sides non-empty).
    pub(super) fn split(&self, items: &mut [u32], class: Class) -> usize {
        let p = self.e.patch_count() as u32;
        let n = items.len();
        // Zones only (mixed: emitting and not) split in space like any set of zones, so that no
        // node's box holds a cell of another node.
        let zones = items.iter().all(|&i| i >= p);
        if class == Class::Mixed && !zones {
            // Patches apart from zones first.
            items.sort_unstable_by_key(|&i| (i >= p, i));
            let k = items.iter().filter(|&&i| i < p).count();
            if k > 0 && k < n {
                return k;
            }
            // Emitting patches apart from the others.
            items.sort_unstable_by_key(|&i| (!self.emits[i as usize], i));
            let k = items.iter().filter(|&&i| self.emits[i as usize]).count();
            if k > 0 && k < n {
                return k;
            }
            // Patches spreading too wide: split the normal component of widest range at its middle.
            let nrm = |i: u32| DVec3::from(self.e.patch_normal[i as usize]);
            let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            for &i in items.iter() {
                lo = lo.min(nrm(i));
                hi = hi.max(nrm(i));
            }
            let ax = (hi - lo).max_position();
            let cut = 0.5 * (lo[ax] + hi[ax]);
            items.sort_unstable_by(|&a, &b| (nrm(a)[ax] >= cut, a).cmp(&(nrm(b)[ax] >= cut, b)));
            let k = items.iter().filter(|&&i| nrm(i)[ax] < cut).count();
            if k > 0 && k < n {
                return k;
            }
        }
        // The median of the longest axis of the centres (ties by element number).
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for &i in items.iter() {
            lo = lo.min(self.center[i as usize]);
            hi = hi.max(self.center[i as usize]);
        }
        let ax = (hi - lo).max_position();
        let c = &self.center;
        let mid = n / 2;
        items.select_nth_unstable_by(mid, |&a, &b| c[a as usize][ax].total_cmp(&c[b as usize][ax]).then(a.cmp(&b)));
        if !zones {
            return mid;
        }
        // Zones split between two layers of cells, never inside one, so that every node's box
        // holds no cell of another node (a full box of uniform medium is one span for the rays):
        // the layer of the median goes to the side that leaves the halves nearer equal.
        let v = c[items[mid] as usize][ax];
        let below = items.iter().filter(|&&i| c[i as usize][ax] < v).count();
        let upto = items.iter().filter(|&&i| c[i as usize][ax] <= v).count();
        let k = if below > 0 && (upto == n || mid - below <= upto - mid) { below } else { upto };
        let cut = |i: u32| if k == below { c[i as usize][ax] >= v } else { c[i as usize][ax] > v };
        items.sort_unstable_by_key(|&i| (cut(i), i));
        k
    }
}

/// Distance between two boxes (0 when they touch or overlap).
pub(super) fn gap(a: &Node, b: &Node) -> f64 {
    let d = (a.lo - b.hi).max(b.lo - a.hi).max(DVec3::ZERO);
    d.length()
}

pub(super) fn diameter(a: &Node) -> f64 {
    (a.hi - a.lo).length()
}

/// Whether `a` and `b` may share one block: both homogeneous, and either parts of one plane, or
/// far enough (`link_ratio`) with a small estimated error: the fraction of the smaller side's
/// capacity the block carries, bounded by `C_max / (pi r^2)` (transmittance at most 1), times the
/// relative spread of the exchange over the block's pairs, about `2 D / r + Kt_max D` (distance
/// and transmittance), at most `link_tolerance` (times [`EMITTING_ZONES_TOLERANCE`] where a side
/// holds emitting zones). Between two sets of patches the medium between them adds its shadow's
/// spread, `shadow(a, b)` ([`shadow_spread`]), asked only when the rest admits the block.
pub(super) fn admissible(a: &Node, b: &Node, ratio: f64, tolerance: f64, eps: f64, shadow: impl Fn(&Node, &Node) -> f64) -> bool {
    if a.class == Class::Mixed || b.class == Class::Mixed {
        return false;
    }
    if let (Class::Plane(na, oa), Class::Plane(nb, ob)) = (a.class, b.class) {
        if (DVec3::from(na) - DVec3::from(nb)).length() <= 1e-9 && (oa - ob).abs() <= eps {
            return true; // parts of one plane see nothing of each other
        }
    }
    let g = gap(a, b);
    let d = diameter(a).max(diameter(b));
    if !(g > 0.0 && d <= ratio * g) {
        return false;
    }
    let r = (0.5 * (a.lo + a.hi - b.lo - b.hi)).length().max(g);
    let fraction = a.capacity.max(b.capacity) / (std::f64::consts::PI * r * r);
    let spread = (2.0 * d / r + a.kt_max.max(b.kt_max) * d).min(1.0);
    let tolerance = if a.emitting_zones || b.emitting_zones { tolerance * EMITTING_ZONES_TOLERANCE } else { tolerance };
    if fraction * spread > tolerance {
        return false;
    }
    let patches = |x: &Node| matches!(x.class, Class::Plane(..) | Class::Cone);
    !(patches(a) && patches(b)) || fraction * (spread + shadow(a, b)).min(1.0) <= tolerance
}

/// How much the medium between two boxes shadows their pairs unevenly: the spread (largest less
/// smallest) of the optical depth (largest Kt over the bands) along five segments between them,
/// centre to centre and corner to corner (`lo` to `lo`, `hi` to `hi`, and the two mixed ones).
/// A uniform fog gives about `Kt` times the spread of the lengths; a column of smoke that hides
/// part of a floor from a light gives its own depth. (blender-fire with a 0.1 m floor: the floor
/// patches under the flame were 1.8 % RMS from dense, their direct light 13 %, while the image
/// was 0.10 % block relMAE from the dense one.)
pub(super) fn shadow_spread(e: &Elements, kt_max: &[f64], a: &Node, b: &Node) -> f64 {
    let Some(g) = e.grid.as_ref() else { return 0.0 };
    let p = e.patch_count();
    let depth = |x: DVec3, y: DVec3| {
        let d = y - x;
        let len = d.length();
        if !(len > 0.0) {
            return 0.0;
        }
        let ray = Ray::new(x, d / len);
        let mut tau = 0.0;
        g.walk(&ray, 0.0, len, |z| {
            let k = e.cell_zone[z.cell as usize];
            if k != VACUUM {
                tau += kt_max[p + k as usize] * (z.t1 - z.t0);
            }
            true
        });
        tau
    };
    let (ca, cb) = (0.5 * (a.lo + a.hi), 0.5 * (b.lo + b.hi));
    let mixed = |x: &Node, f: [bool; 3]| DVec3::new(if f[0] { x.hi.x } else { x.lo.x }, if f[1] { x.hi.y } else { x.lo.y }, if f[2] { x.hi.z } else { x.lo.z });
    let taus = [depth(ca, cb), depth(a.lo, b.lo), depth(a.hi, b.hi), depth(mixed(a, [true, false, true]), mixed(b, [false, true, false])), depth(mixed(a, [false, true, false]), mixed(b, [true, false, true]))];
    let (lo, hi) = taus.iter().fold((f64::INFINITY, 0.0f64), |(l, h), &t| (l.min(t), h.max(t)));
    hi - lo
}

/// The factor on `link_tolerance` for a block with emitting zones on a side. Such a block carries
/// the emitted light itself, whose share-weighted mean over a side of flame errs more than a
/// mean of scattered light does. Measured on blender-fire at 0.1 m patches, the red band's power
/// that the surfaces absorb against dense, and the blocks: factor 1 +0.62 % (20.2 M blocks), 0.5
/// +0.30 % (24.2 M), 0.2 +0.03 % (28.1 M), 0.1 +0.01 % (29.5 M); before emitting zones got parts
/// of their own, +1.33 % (14.1 M).
pub const EMITTING_ZONES_TOLERANCE: f64 = 0.2;

/// Builds the tree over every element of `e` and the blocks for settings `s`; refuses, before
/// allocating them, more than `max_blocks` blocks.
pub fn build(e: &Elements, s: &Settings, max_blocks: usize) -> Result<Hierarchy, Error> {
    let n = e.element_count();
    let p = e.patch_count();
    if n > MAX_ELEMENTS {
        return Err(Error::Settings(format!("{n} elements, but the hierarchical estimate takes at most {MAX_ELEMENTS}: make discretisation.patch_size or zone_size larger")));
    }
    if n == 0 {
        let tree = Tree::new(0, vec![], vec![]).map_err(Error::Elements)?;
        return Ok(Hierarchy { tree, blocks: vec![], near_blocks: 0, depth: 0, share_depth: SHARE_DEPTH });
    }
    let (mut center, mut lo, mut hi) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..p {
        let (mut l, mut h) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for c in e.patch_corners(i) {
            l = l.min(c);
            h = h.max(c);
        }
        center.push(DVec3::from(e.patch_centroid[i]));
        lo.push(l);
        hi.push(h);
    }
    if let Some(g) = &e.grid {
        for k in 0..e.zone_count() {
            let c = e.zone_cell[k];
            center.push(g.cell_center(c));
            let l = g.cell_min(c);
            lo.push(l);
            hi.push(l + DVec3::from(g.cell));
        }
    }
    let scale = e.bounds().map_or(1.0, |(l, h)| (h - l).length().max(f64::MIN_POSITIVE));
    let eps = 1e-9 * scale;
    let nb = e.band_count();
    let mut capacity = e.patch_area.clone();
    let mut kt_max = vec![0.0; p];
    for k in 0..e.zone_count() {
        let kt = (0..nb).map(|b| e.kt(k, b)).fold(0.0, f64::max);
        capacity.push(kt * e.zone_volume[k]);
        kt_max.push(kt);
    }
    let emits: Vec<bool> = (0..n).map(|i| if i < p { e.patch_emits(i) } else { e.zone_emits(i - p) }).collect();
    let mut ctx = BuildInput { e, center, lo, hi, capacity, kt_max, cone_cos: s.cluster_cone_deg.to_radians().cos(), emits, eps, nodes: Vec::with_capacity(2 * n - 1), depth: 0 };
    let mut items: Vec<u32> = (0..n as u32).collect();
    ctx.node(&mut items, 0);
    let nodes = ctx.nodes;
    let leaf = |a: u32| nodes[a as usize].child[0] == NONE;
    // Dual traversal from (root, root).
    let mut blocks: Vec<[u32; 2]> = vec![];
    let mut near = 0usize;
    let mut stack: Vec<(u32, u32)> = vec![(0, 0)];
    while let Some((a, b)) = stack.pop() {
        if blocks.len() >= max_blocks {
            return Err(Error::TooManyBlocks { limit: max_blocks });
        }
        if a == b {
            if leaf(a) {
                blocks.push([a, a]);
                near += 1;
            } else {
                let [c0, c1] = nodes[a as usize].child;
                stack.extend([(c1, c1), (c0, c1), (c0, c0)]);
            }
            continue;
        }
        let (na, nb) = (&nodes[a as usize], &nodes[b as usize]);
        if leaf(a) && leaf(b) {
            blocks.push([a.min(b), a.max(b)]);
            near += 1;
        } else if admissible(na, nb, s.link_ratio, s.link_tolerance, eps, |x, y| shadow_spread(e, &ctx.kt_max, x, y)) {
            blocks.push([a.min(b), a.max(b)]);
        } else if leaf(a) || (!leaf(b) && diameter(nb) > diameter(na)) {
            let [c0, c1] = nb.child;
            stack.extend([(a, c1), (a, c0)]);
        } else {
            let [c0, c1] = na.child;
            stack.extend([(c1, b), (c0, b)]);
        }
    }
    // Unique pairs: any sort gives the one order (in parallel: 36 M blocks at 72,000 elements).
    blocks.par_sort_unstable();
    let child = nodes.iter().map(|x| x.child).collect();
    let element = nodes.iter().map(|x| x.element).collect();
    let tree = Tree::new(n, child, element).map_err(|w| Error::Elements(format!("cluster tree: {w}")))?;
    Ok(Hierarchy { tree, blocks, near_blocks: near, depth: ctx.depth, share_depth: SHARE_DEPTH })
}
