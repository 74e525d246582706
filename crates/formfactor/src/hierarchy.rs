//! The hierarchical exchange (docs/model.md section 9): the cluster tree over patches and zones,
//! the blocks that partition the element pairs, and the estimate of every block's exchange area
//! with the `rays` estimator's own rays.
//!
//! - [`build`]: the tree and the blocks. Patches and zones are split apart first, emitting
//!   patches from the others, patches whose normals spread wider than `cluster_cone_deg` by
//!   their normals, then every set at the median of the longest axis of its centres (a k-d
//!   tree; over a cubic zone grid, an octree's levels in three steps). Two nodes form one block
//!   when both are *homogeneous* (zones only, all emitting or none; or patches within the cone,
//!   all emitting or none) and the larger one's diameter is at most `link_ratio` times the gap
//!   between their boxes, or when both are parts of one plane (they exchange nothing); two
//!   leaves always do (the near field, exact pairs).
//! - [`estimate`]: the rays of every row, exactly as the dense estimator shoots them (same seed,
//!   same points, same deposits), each deposit added to the block that holds its pair. Sums are
//!   kept as integers of a fixed unit (`2^-52` of the matrix's total weight) added atomically, so
//!   they are the same whatever the thread count, the order or the row shards; a block's exchange
//!   area is the mean of its two directions, `G_ab = (D_ab + D_ba) / 2`: symmetric by construction.

use crate::transport::{row_weights, Scratch, Shortcut, Transport};
use crate::{Error, Settings, Stats};
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use zonal_core::hierarchy::{Incidence, MemberIndex, Members, Tree, NONE, SHARE_DEPTH};
use zonal_core::{DVec3, Elements, Ray, VACUUM};

/// Sums are integers of `total weight / 2^52`, exact in f64 and in any order.
pub const UNITS: f64 = 4503599627370496.0; // 2^52

/// The tree and its blocks.
#[derive(Clone, Debug)]
pub struct Hierarchy {
    /// The cluster tree (nodes in preorder).
    pub tree: Tree,
    /// The blocks `(a, b)`, `a <= b`, sorted.
    pub blocks: Vec<[u32; 2]>,
    /// Blocks between two leaves (the near field, self pairs included).
    pub near_blocks: usize,
    /// Deepest leaf (the root has depth 0).
    pub depth: usize,
    /// Levels below a far block's side at which its shares are kept
    /// ([`zonal_core::hierarchy::Members`]).
    pub share_depth: u32,
}

/// What a node's members are, for the admissibility of its blocks.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Class {
    /// Zones only.
    Zones,
    /// Patches of one plane: normal and offset `n . x`.
    Plane([f64; 3], f64),
    /// Patches within the normal cone.
    Cone,
    /// Anything else: never one side of a far block.
    Mixed,
}

struct Node {
    child: [u32; 2],
    element: u32,
    lo: DVec3,
    hi: DVec3,
    class: Class,
    /// Sum of `A` (patches) and `max_b Kt V` (zones): the node's exchange capacity (m^2).
    capacity: f64,
    /// Largest Kt of its zones over the bands (1/m).
    kt_max: f64,
    /// Some member is an emitting zone.
    emitting_zones: bool,
}

struct Ctx<'a> {
    e: &'a Elements,
    center: Vec<DVec3>,
    lo: Vec<DVec3>,
    hi: Vec<DVec3>,
    capacity: Vec<f64>,
    kt_max: Vec<f64>,
    cone_cos: f64,
    /// Per element: it emits (any band).
    emits: Vec<bool>,
    /// Plane tolerance (m).
    eps: f64,
    nodes: Vec<Node>,
    depth: usize,
}

impl Ctx<'_> {
    fn class(&self, items: &[u32]) -> Class {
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
    fn node(&mut self, items: &mut [u32], depth: usize) -> u32 {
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
    fn split(&self, items: &mut [u32], class: Class) -> usize {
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
fn gap(a: &Node, b: &Node) -> f64 {
    let d = (a.lo - b.hi).max(b.lo - a.hi).max(DVec3::ZERO);
    d.length()
}

fn diameter(a: &Node) -> f64 {
    (a.hi - a.lo).length()
}

/// Whether `a` and `b` may share one block: both homogeneous, and either parts of one plane, or
/// far enough (`link_ratio`) with a small estimated error: the fraction of the smaller side's
/// capacity the block carries, bounded by `C_max / (pi r^2)` (transmittance at most 1), times the
/// relative spread of the exchange over the block's pairs, about `2 D / r + Kt_max D` (distance
/// and transmittance), at most `link_tolerance` (times [`EMITTING_ZONES_TOLERANCE`] where a side
/// holds emitting zones). Between two sets of patches the medium between them adds its shadow's
/// spread, `shadow(a, b)` ([`shadow_spread`]), asked only when the rest admits the block.
fn admissible(a: &Node, b: &Node, ratio: f64, tolerance: f64, eps: f64, shadow: impl Fn(&Node, &Node) -> f64) -> bool {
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
fn shadow_spread(e: &Elements, kt_max: &[f64], a: &Node, b: &Node) -> f64 {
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
    let mut ctx = Ctx { e, center, lo, hi, capacity, kt_max, cone_cos: s.cluster_cone_deg.to_radians().cos(), emits, eps, nodes: Vec::with_capacity(2 * n - 1), depth: 0 };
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

/// Rows of a hierarchical estimate (a shard holds some rows' deposits in every block).
#[derive(Clone, Debug, PartialEq)]
pub struct HierRows {
    /// Number of patches P.
    pub patches: usize,
    /// Number of zones Z.
    pub zones: usize,
    /// Number of matrices M.
    pub matrices: usize,
    /// For each band, its matrix.
    pub band_matrix: Vec<u32>,
    /// Rows whose rays are in the sums.
    pub rows: Range<usize>,
    /// f64 [M, blocks, 2]: the deposits in every block from the rows under its first node (0)
    /// and under its second (1), in integer units.
    pub sums: Vec<f64>,
    /// Per matrix, the unit of `sums` (m^2): the total weight of its elements / 2^52.
    pub unit: Vec<f64>,
    /// f64 [M, rows]: weights (m^2).
    pub weight: Vec<f64>,
    /// f64 [M, rows]: what each row sends to no element (m^2).
    pub escape: Vec<f64>,
    /// f64 [M, E, 2]: per member of a far block ([`zonal_core::hierarchy::Members`]), what its
    /// own rays deposited in the other side (0) and what the other side's rays deposited on it
    /// (1), integer units: the two estimates of its share of the block.
    pub members: Vec<f64>,
    /// Deposits that found no block (0 when the blocks partition the pairs).
    pub unplaced: u64,
}

/// The largest spread of optical depth over a span's box (`(Kt_max - Kt_min)` times its
/// diagonal): the relative error a span may make in any transmittance (voxelized media carry
/// rounding differences of about 1e-15 relative between cells of one density).
const SPAN_TAU: f64 = 1e-9;

/// The tree's spans of uniform medium: per node of zones, the index box of its cells and whether
/// every cell in that box is one of its zones, all with one Kt in every matrix (to
/// [`SPAN_TAU`] over the box's diagonal). A ray crosses such a node's box in one step
/// (`tau (1 - exp(-Kt l))` over the whole chord, what the cells one by one sum to), so that in a
/// homogeneous medium the rays' cost no longer grows with the number of cells they cross.
struct Uniform {
    /// Per node: the index box of its cells (lowest and highest cell along x, y, z).
    bounds: Vec<([u32; 3], [u32; 3])>,
    /// Per element: the highest uniform node above its leaf and that node's depth (`NONE` for a
    /// patch and for a zone without a uniform node above its leaf).
    top: Vec<[u32; 2]>,
    /// Per element: its cell's indices along x, y, z (zero for a patch).
    cell: Vec<[u32; 3]>,
}

impl Uniform {
    /// The spans of `tree` over the zones of `e` (Kt `[zone * m + matrix]`), or `None` where no
    /// node with children is uniform (no ray could take a span).
    fn new(e: &Elements, tree: &Tree, kt: &[f64], m: usize) -> Option<Uniform> {
        let grid = e.grid?;
        let (nn, p) = (tree.len(), e.patch_count());
        let (mut lo, mut hi) = (vec![[u32::MAX; 3]; nn], vec![[0u32; 3]; nn]);
        let (mut zones, mut count) = (vec![false; nn], vec![0u64; nn]);
        // Per node and matrix: the smallest and largest Kt of its zones.
        let (mut kmin, mut kmax) = (vec![f64::INFINITY; nn * m], vec![0.0f64; nn * m]);
        // Children follow their parent in preorder: the reverse order sees them first.
        for a in (0..nn).rev() {
            let [c0, c1] = tree.child[a];
            if c0 == NONE {
                let el = tree.element[a] as usize;
                if el >= p {
                    let c = grid.coords(e.zone_cell[el - p]);
                    (lo[a], hi[a], zones[a], count[a]) = (c, c, true, 1);
                    for mi in 0..m {
                        (kmin[a * m + mi], kmax[a * m + mi]) = (kt[(el - p) * m + mi], kt[(el - p) * m + mi]);
                    }
                }
                continue;
            }
            let (c0, c1) = (c0 as usize, c1 as usize);
            zones[a] = zones[c0] && zones[c1];
            if !zones[a] {
                continue;
            }
            for x in 0..3 {
                lo[a][x] = lo[c0][x].min(lo[c1][x]);
                hi[a][x] = hi[c0][x].max(hi[c1][x]);
            }
            count[a] = count[c0] + count[c1];
            for mi in 0..m {
                kmin[a * m + mi] = kmin[c0 * m + mi].min(kmin[c1 * m + mi]);
                kmax[a * m + mi] = kmax[c0 * m + mi].max(kmax[c1 * m + mi]);
            }
        }
        let volume = |a: usize| (0..3).map(|x| (hi[a][x] - lo[a][x] + 1) as u64).product::<u64>();
        let diagonal = |a: usize| (0..3).map(|x| ((hi[a][x] - lo[a][x] + 1) as f64 * grid.cell[x]).powi(2)).sum::<f64>().sqrt();
        let same_kt = |a: usize| (0..m).all(|mi| (kmax[a * m + mi] - kmin[a * m + mi]) * diagonal(a) <= SPAN_TAU);
        let uniform: Vec<bool> = (0..nn).map(|a| zones[a] && count[a] == volume(a) && same_kt(a)).collect();
        if !(0..nn).any(|a| uniform[a] && !tree.is_leaf(a)) {
            return None;
        }
        let mut top_node = vec![NONE; nn];
        for a in 0..nn {
            let up = tree.parent[a];
            if uniform[a] {
                top_node[a] = if up != NONE && uniform[up as usize] { top_node[up as usize] } else { a as u32 };
            }
        }
        let depth = node_depths(tree);
        let top = tree.leaf.iter().map(|&l| top_node[l as usize]).map(|t| if t == NONE || tree.is_leaf(t as usize) { [NONE, 0] } else { [t, depth[t as usize]] }).collect();
        let cell = (0..e.element_count()).map(|el| if el < p { [0; 3] } else { grid.coords(e.zone_cell[el - p]) }).collect();
        let bounds = lo.into_iter().zip(hi).collect();
        Some(Uniform { bounds, top, cell })
    }
}

/// Per node: its depth in the tree (the root 0).
fn node_depths(tree: &Tree) -> Vec<u32> {
    let mut depth = vec![0u32; tree.len()];
    // Preorder: a parent comes before its children.
    for a in 0..tree.len() {
        let up = tree.parent[a];
        if up != NONE {
            depth[a] = depth[up as usize] + 1;
        }
    }
    depth
}

/// What the rays' path reads of a node, in one record: its depth, and its position among the
/// parts of each of its first [`HOT_PARTS`] ancestors (where it is one of their parts).
#[derive(Clone, Copy)]
struct Hot {
    depth: u32,
    pos: [u8; HOT_PARTS],
}

/// Share depths up to which [`Hot`] holds part positions (at most 2^4 parts a side).
const HOT_PARTS: usize = 4;

fn hot_nodes(tree: &Tree, mem: &MemberIndex) -> Vec<Hot> {
    let depth = node_depths(tree);
    // Deeper shares (and files' one share per element) have more parts than a byte holds.
    let d = if mem.depth as usize <= HOT_PARTS { mem.depth as usize } else { 0 };
    (0..tree.len())
        .map(|x| {
            let mut pos = [0u8; HOT_PARTS];
            let mut y = tree.parent[x];
            for slot in pos.iter_mut().take(d) {
                if y == NONE {
                    break;
                }
                *slot = mem.part_position(tree, y, x as u32) as u8;
                y = tree.parent[y as usize];
            }
            Hot { depth: depth[x], pos }
        })
        .collect()
}

/// The position of part node `p` among the parts of its ancestor `b` ([`Members::part_position`]),
/// read from `p`'s [`Hot`] record where it holds it.
///
/// [`Members::part_position`]: zonal_core::hierarchy::Members::part_position
#[inline]
fn part_position(hot: &[Hot], tree: &Tree, mem: &MemberIndex, b: u32, p: u32) -> u32 {
    match (hot[p as usize].depth - hot[b as usize].depth) as usize {
        0 => 0,
        d if d <= HOT_PARTS && mem.depth as usize <= HOT_PARTS => hot[p as usize].pos[d - 1] as u32,
        _ => mem.part_position(tree, b, p) as u32,
    }
}

/// A worker's view of the blocks of its current row, and what its rows deposited in them, all in
/// arrays over the tree's nodes and over the blocks of the row's ancestors (its *chain*): the
/// rays' path does no hashing, and the sums are added to the shared ones only when a node leaves
/// the chain, once per worker and block rather than once per row. (At 72,000 elements a hash
/// map here took about a quarter of the estimate's time, and the landings' atomic additions, one
/// per row and part landed on, about a third.)
///
/// The chain's blocks are numbered by *local* index `L`, ancestor by ancestor (a stack: a row's
/// chain differs from the last row's only below their common ancestor). Each row's deposits are
/// first summed in f64 and rounded to integer units per row and block (and per part landed on),
/// exactly as before they were added to the shared sums: integers add in any order, so the
/// result is the same whatever the thread count, order or shards.
struct RowBlocks {
    m: usize,
    /// Per element `j`: the local block holding the row's pair with `j` (with its far bit set for a
    /// far block; `NONE` where the chain has none), `j`'s part's position among the parts of the
    /// block's other side, and the box a ray in zone `j` crosses in one step (the smaller of
    /// that part and the uniform node above `j`, [`Uniform::top`]), as its reach from `j`'s cell
    /// (none where there is no such node or the block is near). What a span reads, in one load.
    /// Written when a block enters the chain and cleared when it leaves: the blocks of one node
    /// are written once per worker, not once per row (rows in leaf order), and every deposit
    /// finds its block and part in one load instead of a walk up from its leaf.
    cut: Vec<Cut>,
    /// The chain, root first: its node and its first local block.
    frames: Vec<(u32, u32)>,
    /// Per frame: the row's own part index below the frame's node.
    own_part: Vec<u32>,
    /// Per local block: `2 block + side` (`side` 0 when the row is under the block's first
    /// node), its other side, its frame, its entries on the row's side and on the other side
    /// (`start, parts`; no parts for a near block), and where its integers start in `pool`.
    code: Vec<u32>,
    other: Vec<u32>,
    frame: Vec<u32>,
    own: Vec<(u64, u32)>,
    far: Vec<(u64, u32)>,
    at: Vec<usize>,
    /// Per local block and matrix: the block sum, then the own parts', then the other side's
    /// parts' landings (integer units).
    pool: Vec<u64>,
    /// Per local block: the row's slot, `NONE` before the row deposits in it.
    slot_of: Vec<u32>,
    /// Per slot: its local block; per slot and matrix (`[slot * m + matrix]`): the row's
    /// deposits (weighted m^2).
    slots: Vec<u32>,
    amount: Vec<f64>,
    /// Per local block: where its landings start in `landed` (f64 per part of the other side
    /// and matrix, `[start + position * m + matrix]`: what the row's rays deposited on each
    /// part, weighted m^2, zero between rows).
    land_at: Vec<usize>,
    landed: Vec<f64>,
    /// The row's landings so far (local block, position; repeats are harmless).
    lands: Vec<(u32, u32)>,
}

/// A [`RowBlocks::cut`] entry, 8 bytes (the table is read at every cell step, so its size is
/// what of it stays in a core's cache): the local block ([`BLOCK_BITS`] bits, [`NO_BLOCK`] for
/// none), a bit for a far block, the part's position (3 bits) and the span's reach from the
/// zone's cell (6 bits each: cells below along x, y, z, then above; all zero for no span).
/// A reach is clamped at [`REACH_MAX`] cells: a box inside a uniform node's and the part's box
/// is a span too, so a longer span is crossed as several.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Cut(u64);

/// Bits of a [`Cut`]'s local block. The local blocks of a row's chain are the blocks of its
/// ancestors, whose other sides partition the elements, so there are fewer than the elements
/// ([`MAX_ELEMENTS`]).
const BLOCK_BITS: u32 = 24;
/// A [`Cut`] without a block.
const NO_BLOCK: u32 = (1 << BLOCK_BITS) - 1;
/// The elements a hierarchical estimate takes: every local block fits a [`Cut`].
pub const MAX_ELEMENTS: usize = NO_BLOCK as usize;
const FAR_BIT: u64 = 1 << BLOCK_BITS;
const POSITION_SHIFT: u32 = BLOCK_BITS + 1;
const REACH_SHIFT: u32 = POSITION_SHIFT + 3;
/// The longest reach a [`Cut`] holds, in cells.
const REACH_MAX: u32 = 63;

// A part's position among the 2^SHARE_DEPTH parts of a side fits its 3 bits; six reaches fill
// the rest of the 64.
const _: () = assert!(SHARE_DEPTH <= 3 && REACH_SHIFT + 6 * 6 == 64 && REACH_MAX == (1 << 6) - 1);

impl Cut {
    const NONE: Cut = Cut(NO_BLOCK as u64);

    /// Local block `k` (`NONE`: none) of a near block, or of a far one without parts.
    #[inline]
    fn near(k: u32) -> Cut {
        debug_assert!(k == NONE || k < NO_BLOCK);
        Cut(k.min(NO_BLOCK) as u64)
    }

    /// Far local block `k`, the part at `position`, a span reaching `below` and `above` cells
    /// from the zone's cell (clamped at [`REACH_MAX`]; all zero: none).
    #[inline]
    fn far(k: u32, position: u32, below: [u32; 3], above: [u32; 3]) -> Cut {
        debug_assert!(k < NO_BLOCK && position < 8);
        let mut bits = k as u64 | FAR_BIT | (position as u64) << POSITION_SHIFT;
        for (a, r) in below.into_iter().chain(above).enumerate() {
            bits |= (r.min(REACH_MAX) as u64) << (REACH_SHIFT + 6 * a as u32);
        }
        Cut(bits)
    }

    /// The local block (`None`: none).
    #[inline]
    fn block(self) -> Option<u32> {
        let k = (self.0 & NO_BLOCK as u64) as u32;
        (k != NO_BLOCK).then_some(k)
    }

    #[inline]
    fn is_far(self) -> bool {
        self.0 & FAR_BIT != 0
    }

    #[inline]
    fn position(self) -> u32 {
        (self.0 >> POSITION_SHIFT) as u32 & 7
    }

    /// The span's reach below and above the zone's cell, `None` for no span.
    #[inline]
    fn span(self) -> Option<([u32; 3], [u32; 3])> {
        let r = self.0 >> REACH_SHIFT;
        if r == 0 {
            return None;
        }
        let at = |a: u32| (r >> (6 * a)) as u32 & REACH_MAX;
        Some(([at(0), at(1), at(2)], [at(3), at(4), at(5)]))
    }
}

/// `amount` (weighted m^2) in integer units of `unit`.
#[inline]
fn units_of(amount: f64, unit: f64) -> u64 {
    let q = (amount / unit).round();
    if q > 0.0 {
        q as u64
    } else {
        0
    }
}

/// The shared sums of one estimate: block sums `[matrix * 2 L + 2 block + side]`, part entries
/// `[(matrix * E + entry) * 2 + (0 own, 1 landing)]`.
struct Shared<'a> {
    sums: &'a [AtomicU64],
    members: &'a [AtomicU64],
    blocks: usize,
    entries: usize,
}

impl Shared<'_> {
    #[inline]
    fn add(a: &AtomicU64, q: u64) {
        if q > 0 {
            a.fetch_add(q, Ordering::Relaxed);
        }
    }
}

impl RowBlocks {
    fn new(elements: usize, m: usize) -> RowBlocks {
        RowBlocks {
            m,
            cut: vec![Cut::NONE; elements],
            frames: vec![],
            own_part: vec![],
            code: vec![],
            other: vec![],
            frame: vec![],
            own: vec![],
            far: vec![],
            at: vec![],
            pool: vec![],
            slot_of: vec![],
            slots: vec![],
            amount: vec![],
            land_at: vec![],
            landed: vec![],
            lands: vec![],
        }
    }

    /// Makes the chain a row's ancestors (root first, `chain`): the frames below the
    /// common ancestor with the last row are flushed into `shared` and dropped, the new ones
    /// pushed with their blocks.
    #[allow(clippy::too_many_arguments)]
    fn enter(&mut self, chain: &[u32], h: &Hierarchy, hot: &[Hot], inc: &Incidence, mem: &MemberIndex, shared: &Shared, u: Option<&Uniform>) {
        let common = self.frames.iter().zip(chain).take_while(|(f, a)| f.0 == **a).count();
        self.pop_to(common, shared, mem, hot, u);
        for &a in &chain[common..] {
            let f = self.frames.len() as u32;
            self.frames.push((a, self.code.len() as u32));
            for q in inc.of(a as usize) {
                let (blk, b) = (inc.block[q], inc.other[q]);
                // A block's nodes are in order (check_blocks), so its nodes and this node's side
                // come without a load from the blocks (a random place in an array of 8 bytes a
                // block).
                let nodes = [a.min(b), a.max(b)];
                debug_assert_eq!(h.blocks[blk as usize], nodes);
                let side = (a > b) as usize;
                let range = |s: usize| mem.members.side_of(blk as usize, s, nodes).map_or((0, 0), |r| (r.start as u64, r.len() as u32));
                let (own, far) = (range(side), range(1 - side));
                self.mark(b, far, self.code.len() as u32, mem, hot, u);
                self.code.push(2 * blk + side as u32);
                self.other.push(b);
                self.frame.push(f);
                self.own.push(own);
                self.far.push(far);
                self.at.push(self.pool.len());
                self.pool.extend(std::iter::repeat_n(0, self.m * (1 + own.1 as usize + far.1 as usize)));
                self.land_at.push(self.landed.len());
                self.landed.extend(std::iter::repeat_n(0.0, self.m * far.1 as usize));
                self.slot_of.push(NONE);
            }
        }
        // The row's part below each frame's node: the chain's node `depth` levels further
        // down (the leaf where the chain ends first).
        self.own_part.clear();
        let last = chain.len() - 1;
        for (f, &(a, _)) in self.frames.iter().enumerate() {
            let p = chain[f.saturating_add(h.share_depth as usize).min(last)];
            self.own_part.push(part_position(hot, &h.tree, mem, a, p));
        }
    }

    /// Writes local block `k` (other side `b`, its parts' entries `far`) into [`RowBlocks::cut`]
    /// for every element under `b` (`k == NONE` clears them).
    fn mark(&mut self, b: u32, far: (u64, u32), k: u32, mem: &MemberIndex, hot: &[Hot], u: Option<&Uniform>) {
        let order = |p: u32| {
            let (first, count) = mem.ranges[p as usize];
            &mem.order[first as usize..(first + count) as usize]
        };
        if k == NONE || far.1 == 0 {
            for &e in order(b) {
                self.cut[e as usize] = Cut::near(k);
            }
            return;
        }
        let parts = &mem.part[far.0 as usize..far.0 as usize + far.1 as usize];
        for (position, &p) in parts.iter().enumerate() {
            let leaf = mem.ranges[p as usize].1 == 1;
            for &e in order(p) {
                // The span node: the smaller of the part and the uniform node above the zone
                // (a node under a uniform one is uniform), none inside a single cell.
                let node = match u.map(|u| u.top[e as usize]) {
                    Some([t, depth]) if t != NONE => {
                        if hot[p as usize].depth < depth {
                            t
                        } else if leaf {
                            NONE
                        } else {
                            p
                        }
                    }
                    _ => NONE,
                };
                let (below, above) = match u {
                    Some(u) if node != NONE => {
                        let ((lo, hi), c) = (u.bounds[node as usize], u.cell[e as usize]);
                        ([c[0] - lo[0], c[1] - lo[1], c[2] - lo[2]], [hi[0] - c[0], hi[1] - c[1], hi[2] - c[2]])
                    }
                    _ => ([0; 3], [0; 3]),
                };
                self.cut[e as usize] = Cut::far(k, position as u32, below, above);
            }
        }
    }

    /// Flushes and drops the frames from `keep` on.
    fn pop_to(&mut self, keep: usize, shared: &Shared, mem: &MemberIndex, hot: &[Hot], u: Option<&Uniform>) {
        if keep >= self.frames.len() {
            return;
        }
        let first = self.frames[keep].1 as usize;
        let (m, l, ne) = (self.m, shared.blocks, shared.entries);
        for k in first..self.code.len() {
            let code = self.code[k] as usize;
            let (own, far) = (self.own[k], self.far[k]);
            let stride = 1 + own.1 as usize + far.1 as usize;
            for mi in 0..m {
                let base = self.at[k] + mi * stride;
                Shared::add(&shared.sums[mi * 2 * l + code], self.pool[base]);
                for p in 0..own.1 as usize {
                    Shared::add(&shared.members[(mi * ne + own.0 as usize + p) * 2], self.pool[base + 1 + p]);
                }
                for p in 0..far.1 as usize {
                    Shared::add(&shared.members[(mi * ne + far.0 as usize + p) * 2 + 1], self.pool[base + 1 + own.1 as usize + p]);
                }
            }
            self.mark(self.other[k], far, NONE, mem, hot, u);
        }
        self.pool.truncate(self.at[first]);
        self.landed.truncate(self.land_at[first]);
        self.land_at.truncate(first);
        for v in [&mut self.code, &mut self.other, &mut self.frame, &mut self.slot_of] {
            v.truncate(first);
        }
        self.own.truncate(first);
        self.far.truncate(first);
        self.at.truncate(first);
        self.frames.truncate(keep);
    }

    /// The row's slot of local block `k`.
    #[inline]
    fn slot(&mut self, k: u32) -> usize {
        let s = self.slot_of[k as usize];
        if s != NONE {
            return s as usize;
        }
        let s = self.slots.len();
        self.slot_of[k as usize] = s as u32;
        self.slots.push(k);
        self.amount.extend(std::iter::repeat_n(0.0, self.m));
        s
    }

    /// Where the row's landings on the part at `position` of local block `k`'s other side are
    /// summed (`landed[..+ m]`).
    #[inline]
    fn land(&mut self, k: u32, position: u32) -> usize {
        self.lands.push((k, position));
        self.land_at[k as usize] + position as usize * self.m
    }

    /// Rounds the row's deposits to integer units (per matrix, `unit`) into the chain's
    /// integers, and forgets them.
    fn end_row(&mut self, unit: &[f64]) {
        let m = self.m;
        for (s, &k) in self.slots.iter().enumerate() {
            let k = k as usize;
            let (own, far) = (self.own[k], self.far[k]);
            let stride = 1 + own.1 as usize + far.1 as usize;
            let part = self.own_part[self.frame[k] as usize] as usize;
            for mi in 0..m {
                let q = units_of(self.amount[s * m + mi], unit[mi]);
                let base = self.at[k] + mi * stride;
                self.pool[base] += q;
                if own.1 > 0 {
                    // A far block: row i's own entry in its part of the row's side.
                    self.pool[base + 1 + part] += q;
                }
            }
            self.slot_of[k] = NONE;
        }
        for &(k, position) in &self.lands {
            let k = k as usize;
            let (own, far) = (self.own[k], self.far[k]);
            let stride = 1 + own.1 as usize + far.1 as usize;
            let at = self.land_at[k] + position as usize * m;
            for mi in 0..m {
                // A repeat finds zero: the first took the sum.
                let x = std::mem::take(&mut self.landed[at + mi]);
                self.pool[self.at[k] + mi * stride + 1 + own.1 as usize + position as usize] += units_of(x, unit[mi]);
            }
        }
        self.slots.clear();
        self.amount.clear();
        self.lands.clear();
    }
}

/// Row `i`'s shortcut: a zone inside a uniform node, whose pair with the row lies in a far
/// block, is crossed to the end of the smaller of that uniform node and the zone's part of the
/// block's other side in one step; the absorption is added to the block (and to the row's own
/// entry, after the row) and lands on that part: exactly what the cells one by one would give,
/// to rounding. (Spans over several parts, split by the absorption along each part's piece of the
/// chord, took 19 % fewer steps but 31 % more time on cornell-fog at 0.05 m.)
struct RowCut<'a> {
    /// The row's blocks and deposits.
    rb: &'a mut RowBlocks,
    /// The row's weight per matrix (m^2): deposits are fractions of it.
    weight: &'a [f64],
    /// The span last given: its block slot and where its landing is summed.
    current: usize,
    landing: usize,
}

impl Shortcut for RowCut<'_> {
    fn span(&mut self, zone: usize) -> Option<([u32; 3], [u32; 3])> {
        // The far block holding (row, zone), the zone's part of its other side and the box to
        // cross (none for a near block, or outside uniform medium).
        let cut = self.rb.cut[zone];
        let reach = cut.span()?;
        // Only far blocks have spans, and they have a block (without one, the cells are walked
        // one by one).
        debug_assert!(cut.is_far() && cut.block().is_some());
        let k = cut.block()?;
        self.current = self.rb.slot(k);
        self.landing = self.rb.land(k, cut.position());
        Some(reach)
    }

    #[inline]
    fn deposit(&mut self, mi: usize, amount: f64) {
        let amount = self.weight[mi] * amount;
        let m = self.rb.m;
        self.rb.amount[self.current * m + mi] += amount;
        self.rb.landed[self.landing + mi] += amount;
    }
}

/// Integer sums that the workers add to atomically, zero to begin with. Their memory is asked to
/// be backed by huge pages: the part entries are gigabytes (1.7 GB at 72,000 elements) reached
/// at scattered places, and with huge pages the estimate took 11 % less time at 10,000 elements
/// (measured when every row still added its landings itself).
struct Tally(Vec<u64>);

// The atomics are the integers' own memory.
const _: () = assert!(std::mem::size_of::<AtomicU64>() == 8 && std::mem::align_of::<AtomicU64>() == std::mem::align_of::<u64>());

impl Tally {
    fn new(len: usize) -> Tally {
        let v = vec![0u64; len];
        #[cfg(target_os = "linux")]
        {
            const HUGE: usize = 2 << 20;
            let (start, end) = (v.as_ptr() as usize, v.as_ptr() as usize + len * 8);
            let (lo, hi) = (start.div_ceil(HUGE) * HUGE, end / HUGE * HUGE);
            if hi > lo {
                // SAFETY: the range lies inside the vector's allocation; the advice changes how
                // the kernel backs the pages, not their contents. It is a hint: its failure
                // leaves small pages.
                unsafe { libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE) };
            }
        }
        Tally(v)
    }
    fn cells(&mut self) -> &[AtomicU64] {
        // SAFETY: AtomicU64 has the size and alignment of u64 (asserted above); the integers are
        // borrowed exclusively for the slice's life, so they are reached only as atomics.
        unsafe { std::slice::from_raw_parts(self.0.as_mut_ptr().cast::<AtomicU64>(), self.0.len()) }
    }
    /// The sums as f64 (exact below 2^53), in place.
    fn into_values(self) -> Vec<f64> {
        self.0.into_iter().map(|x| x as f64).collect()
    }
}

/// The units of each matrix's sums: its elements' total weight / 2^52.
pub fn units(e: &Elements, kts: &[Vec<f64>]) -> Vec<f64> {
    let area: f64 = e.patch_area.iter().sum();
    kts.iter()
        .map(|kt| {
            let total = area + kt.iter().zip(&e.zone_volume).map(|(k, v)| 4.0 * k * v).sum::<f64>();
            if total > 0.0 {
                total / UNITS
            } else {
                1.0
            }
        })
        .collect()
}

/// Estimates rows `rows` into the blocks of `h` (see the module documentation). `progress` is
/// called with the number of rows finished since its last call. Returns the member layout it
/// summed the parts by, for [`shares_in_place`] (instead of a second one: seconds at 10^5
/// elements).
pub fn estimate(e: &Elements, st: &Settings, h: &Hierarchy, rows: Range<usize>, progress: &(dyn Fn(u64) + Sync)) -> (HierRows, Stats, Members) {
    estimate_with(e, st, h, rows, progress, true)
}

/// [`estimate`], crossing spans of uniform medium in one step only when `spans`.
fn estimate_with(e: &Elements, st: &Settings, h: &Hierarchy, rows: Range<usize>, progress: &(dyn Fn(u64) + Sync), spans: bool) -> (HierRows, Stats, Members) {
    let t0 = std::time::Instant::now();
    let (t, band_matrix) = Transport::new(e);
    let (m, n) = (t.m, t.n);
    let l = h.blocks.len();
    let unit = units(e, &crate::band_matrices(e).1);
    let inc = Incidence::new(h.tree.len(), &h.blocks);
    let mut sums_tally = Tally::new(m * l * 2);
    let sums = sums_tally.cells();
    let unplaced = AtomicU64::new(0);
    let tree = &h.tree;
    let mem = MemberIndex::new(tree, &h.blocks, h.share_depth);
    let ne = mem.entries();
    let uniform = if spans { Uniform::new(e, tree, &t.kt, m) } else { None };
    let mut members_tally = Tally::new(m * ne * 2);
    let members = members_tally.cells();
    let shared = Shared { sums, members, blocks: l, entries: ne };
    let hot = hot_nodes(tree, &mem);
    struct Work {
        s: Scratch,
        rb: RowBlocks,
        /// The ancestors of the row (root first), a buffer.
        chain: Vec<u32>,
        out: Vec<(usize, RowOut)>,
    }
    // Per row: weights, escapes (per matrix), rays, grid steps, variance sum.
    type RowOut = (Vec<f64>, Vec<f64>, u64, u64, f64);
    // Rows in leaf order, so that a worker's next row shares most of its ancestors: its blocks
    // then change only below the common ancestor (each node's blocks enter a worker's chain
    // about once, not once per row under it).
    let mut seq: Vec<usize> = rows.clone().collect();
    seq.sort_by_key(|&i| mem.rank[i]);
    let outs: Vec<Vec<(usize, RowOut)>> = seq
        .into_par_iter()
        .fold(
            || Work { s: Scratch::tracking(m, n), rb: RowBlocks::new(n, m), chain: vec![], out: vec![] },
            |mut wk, i| {
                // The blocks of row i: every ancestor's blocks, by their other side.
                wk.chain.clear();
                let mut a = tree.leaf[i];
                loop {
                    wk.chain.push(a);
                    if a == 0 {
                        break;
                    }
                    a = tree.parent[a as usize];
                }
                wk.chain.reverse();
                wk.rb.enter(&wk.chain, h, &hot, &inc, &mem, &shared, uniform.as_ref());
                let s = &mut wk.s;
                s.clear_tracked();
                s.rays = 0;
                s.steps = 0;
                let w = row_weights(&t, i);
                if uniform.is_some() {
                    let mut cut = RowCut { rb: &mut wk.rb, weight: &w, current: 0, landing: 0 };
                    crate::rays::shoot_row(&t, st, i, s, &mut cut);
                } else {
                    crate::rays::shoot_row(&t, st, i, s, &mut crate::transport::NoShortcut);
                }
                let rb = &mut wk.rb;
                let mut var = 0.0;
                let mut lost = 0u64;
                for &j in &s.touched {
                    let cut = rb.cut[j as usize];
                    let Some(k) = cut.block() else {
                        lost += 1;
                        continue;
                    };
                    let slot = rb.slot(k);
                    // A far block: the deposit lands on j's part of the other side.
                    let landing = if cut.is_far() { Some(rb.land(k, cut.position())) } else { None };
                    for mi in 0..m {
                        let f = s.acc[mi * n + j as usize];
                        rb.amount[slot * m + mi] += w[mi] * f;
                        if mi == 0 {
                            var += f * (1.0 - f);
                        }
                        if let Some(x) = landing {
                            rb.landed[x + mi] += w[mi] * f;
                        }
                    }
                }
                rb.end_row(&unit);
                if lost > 0 {
                    unplaced.fetch_add(lost, Ordering::Relaxed);
                }
                let esc: Vec<f64> = (0..m).map(|mi| w[mi] * s.esc[mi]).collect();
                progress(1);
                wk.out.push((i, (w, esc, s.rays, s.steps, var / st.rays_per_element as f64)));
                wk
            },
        )
        .map(|mut wk| {
            wk.rb.pop_to(0, &shared, &mem, &hot, uniform.as_ref());
            wk.out
        })
        .collect();
    let mut per_row: Vec<(usize, RowOut)> = outs.into_iter().flatten().collect();
    per_row.sort_unstable_by_key(|&(i, _)| i);
    let r = rows.len();
    let (mut weight, mut escape) = (vec![0.0; m * r], vec![0.0; m * r]);
    let (mut rays, mut steps, mut var) = (0u64, 0u64, 0.0);
    for (k, (_, (w, es, ry, sp, v))) in per_row.into_iter().enumerate() {
        for mi in 0..m {
            weight[mi * r + k] = w[mi];
            escape[mi * r + k] = es[mi];
        }
        rays += ry;
        steps += sp;
        var += v;
    }
    let sums = sums_tally.into_values();
    let se = if r > 0 { Some((var / r as f64).sqrt()) } else { None };
    let stats = Stats { rays, grid_steps: steps, standard_error: se, seconds: t0.elapsed().as_secs_f64() };
    let members = members_tally.into_values();
    let out = HierRows { patches: e.patch_count(), zones: e.zone_count(), matrices: m, band_matrix, rows, sums, unit, weight, escape, members, unplaced: unplaced.into_inner() };
    (out, stats, mem.members)
}

/// Joins hierarchical shards (any order) that cover every row once: the sums add (exact integers),
/// weights and escapes are concatenated.
pub fn merge(mut shards: Vec<HierRows>) -> Result<HierRows, Error> {
    shards.sort_by_key(|s| s.rows.start);
    let Some(first) = shards.first() else { return Err(Error::Merge("no shards given".into())) };
    let n = first.patches + first.zones;
    let mut next = 0;
    for s in &shards {
        if (s.patches, s.zones, s.matrices, &s.band_matrix, &s.unit, s.sums.len()) != (first.patches, first.zones, first.matrices, &first.band_matrix, &first.unit, first.sums.len()) {
            return Err(Error::Merge("the shards were computed from different elements or blocks".into()));
        }
        if s.rows.start != next {
            return Err(Error::Merge(format!("rows {next}..{} are missing or given twice (next shard starts at row {})", s.rows.start.max(next), s.rows.start)));
        }
        next = s.rows.end;
    }
    if next != n {
        return Err(Error::Merge(format!("rows {next}..{n} are missing")));
    }
    let m = first.matrices;
    if shards.iter().any(|s| s.members.len() != first.members.len()) {
        return Err(Error::Merge("the shards were computed from different blocks".into()));
    }
    let mut out = HierRows { rows: 0..n, sums: vec![0.0; first.sums.len()], members: vec![0.0; first.members.len()], weight: Vec::with_capacity(m * n), escape: Vec::with_capacity(m * n), unplaced: 0, ..first.clone() };
    for s in &shards {
        for (o, v) in out.members.iter_mut().zip(&s.members) {
            *o += v;
        }
        for (o, v) in out.sums.iter_mut().zip(&s.sums) {
            *o += v;
        }
        out.unplaced += s.unplaced;
    }
    for mi in 0..m {
        for s in &shards {
            let r = s.rows.len();
            out.weight.extend_from_slice(&s.weight[mi * r..(mi + 1) * r]);
            out.escape.extend_from_slice(&s.escape[mi * r..(mi + 1) * r]);
        }
    }
    Ok(out)
}

/// What [`block_g`] and [`shares_in_place`] weigh the two directions by, per node: its total
/// and mean weight and the weighted mean of `d` (1 for a patch, the self-absorbed fraction
/// `G_jj / w_j` of a zone).
struct Weights {
    node_w: Vec<f64>,
    mean_w: Vec<f64>,
    mean_d: Vec<f64>,
}

impl Weights {
    fn new(h: &HierRows, tree: &Tree, blocks: &[[u32; 2]], mi: usize) -> Self {
        let l = blocks.len();
        let n = h.patches + h.zones;
        let w = &h.weight[mi * n..(mi + 1) * n];
        let sums = &h.sums[mi * 2 * l..(mi + 1) * 2 * l];
        let mut d = vec![1.0; n];
        for (k, &[a, b]) in blocks.iter().enumerate() {
            if a == b {
                let e = tree.element[a as usize] as usize;
                if e >= h.patches && w[e] > 0.0 {
                    d[e] = (sums[2 * k] * h.unit[mi] / w[e]).clamp(1e-6, 1.0);
                }
            }
        }
        let node_w = tree.sums(|e| w[e]);
        let node_wd = tree.sums(|e| w[e] * d[e]);
        let count = tree.sums(|_| 1.0);
        let mean_w = (0..tree.len()).map(|a| node_w[a] / count[a]).collect();
        let mean_d = (0..tree.len()).map(|a| if node_w[a] > 0.0 { node_wd[a] / node_w[a] } else { 1.0 }).collect();
        Weights { node_w, mean_w, mean_d }
    }
}

/// Exchange areas of the blocks of matrix `mi` (m^2) from a full set of rows: the self pair's one
/// direction; otherwise the two directions' variance-weighted mean, the block form of the dense
/// smoothing's (`smooth.rs`): row i estimates `G_ij` with a variance of about `w_i d_j G_ij / n`
/// (`d_j` = 1 for a patch, the zone's self-absorbed fraction `G_jj / w_j` for a zone), so a
/// block's direction from `a` has about `w_a d_b D_ab / n`, with `w_a` the mean weight of `a`'s
/// elements and `d_b` the weighted mean of `d` over `b`:
///
/// `G_ab = (w_b d_a D_ab + w_a d_b D_ba) / (w_b d_a + w_a d_b)`.
pub fn block_g(h: &HierRows, tree: &Tree, blocks: &[[u32; 2]], mi: usize) -> Vec<f64> {
    let l = blocks.len();
    let sums = &h.sums[mi * 2 * l..(mi + 1) * 2 * l];
    let unit = h.unit[mi];
    let wt = Weights::new(h, tree, blocks, mi);
    blocks
        .iter()
        .enumerate()
        .map(|(k, &[a, b])| {
            let (dab, dba) = (sums[2 * k] * unit, sums[2 * k + 1] * unit);
            if a == b {
                return dab;
            }
            let (a, b) = (a as usize, b as usize);
            let (ca, cb) = (wt.mean_w[b] * wt.mean_d[a], wt.mean_w[a] * wt.mean_d[b]);
            if ca + cb > 0.0 {
                (ca * dab + cb * dba) / (ca + cb)
            } else {
                0.5 * (dab + dba)
            }
        })
        .collect()
}

/// The parts' shares of the far blocks (f64 [E] per matrix, parts `depth` levels below each
/// side, [`zonal_core::hierarchy::Members`]): each part's exchange with the other side estimated
/// twice, by its own rays (`o`) and by the other side's rays landing on it (`l`), combined by the
/// same variance weights with the part's mean weight `w_p` and mean `d_p`,
/// `G_p,b = (w_b d_p o_p + w_p d_b l_p) / (w_b d_p + w_p d_b)`, and normalised over the side
/// (by weight where both estimates are 0 over the whole side).
///
/// The shares of every matrix are written over `h.members` (f64 [M, E, 2] of sums becomes
/// f64 [M, E] of shares) without another array of that size: entry x is written after entries
/// 2x and 2x + 1 were read, in increasing x. `layout` is the member layout of `blocks` over
/// `tree` (what [`estimate`] returns, or [`Members::new`]); it is given back for the caller that
/// needs it next.
pub fn shares_in_place(h: &mut HierRows, tree: &Tree, blocks: &[[u32; 2]], layout: Members) -> Members {
    let mem = MemberIndex::with(layout, tree, blocks);
    let ne = mem.entries();
    let part = &mem.part;
    for mi in 0..h.matrices {
        let unit = h.unit[mi];
        let mut members = std::mem::take(&mut h.members);
        {
            let wt = Weights::new(h, tree, blocks, mi);
            let raw = &mut members[mi * ne * 2..(mi + 1) * ne * 2];
            for (k, &[a, b]) in blocks.iter().enumerate() {
                for (side, (this, other)) in [(a, b), (b, a)].into_iter().enumerate() {
                    let Some(range) = mem.side(k, side) else { continue };
                    let (wo, dd) = (wt.mean_w[other as usize], wt.mean_d[other as usize]);
                    let mut total = 0.0;
                    for x in range.clone() {
                        let p = part[x] as usize;
                        let (o, l) = (raw[2 * x] * unit, raw[2 * x + 1] * unit);
                        let (co, cl) = (wo * wt.mean_d[p], wt.mean_w[p] * dd);
                        let v = if co + cl > 0.0 { (co * o + cl * l) / (co + cl) } else { 0.5 * (o + l) };
                        raw[x] = v;
                        total += v;
                    }
                    for x in range {
                        raw[x] = if total > 0.0 {
                            raw[x] / total
                        } else if wt.node_w[this as usize] > 0.0 {
                            wt.node_w[part[x] as usize] / wt.node_w[this as usize]
                        } else {
                            0.0
                        };
                    }
                }
            }
        }
        // Matrix mi's shares to their place in [M, E].
        members.copy_within(mi * ne * 2..mi * ne * 2 + ne, mi * ne);
        h.members = members;
    }
    h.members.truncate(h.matrices * ne);
    h.members.shrink_to_fit();
    mem.members
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validation::Builder;
    use zonal_core::ZoneGrid;

    /// A closed unit box of 4 x 4 patches a face, filled with a 16^3 grid of Kt 1.5.
    fn medium_box() -> (Builder, ZoneGrid) {
        let mut b = Builder::new(1);
        b.closed_box(1.0, 4);
        let g = ZoneGrid { origin: [0.0; 3], cell: [0.0625; 3], dims: [16, 16, 16] };
        b.medium(g, &[1.5]);
        (b, g)
    }

    /// [`medium_box`] with the rounding noise voxelized media carry in its Kt, and its hierarchy.
    fn fog() -> (Elements, Settings, Hierarchy) {
        let (mut b, _) = medium_box();
        for (k, kt) in b.e.zone_kt.iter_mut().enumerate() {
            *kt *= 1.0 + 1e-15 * (k % 3) as f64;
        }
        let s = Settings { rays_per_element: 16, ..Settings::default() };
        let h = build(&b.e, &s, usize::MAX).expect("hierarchy");
        (b.e, s, h)
    }

    /// The spans' sums against the cells' one by one (`estimate_with(.., false)`): equal but for
    /// rounding (every row's deposits are rounded to integer units once per row and block, and per
    /// part landed on). Returns the grid steps of both.
    fn spans_against_cells(e: &Elements, s: &Settings, h: &Hierarchy) -> (u64, u64) {
        let n = e.element_count();
        let (with, st_with, _) = estimate_with(e, s, h, 0..n, &|_| {}, true);
        let (without, st_without, _) = estimate_with(e, s, h, 0..n, &|_| {}, false);
        let total: f64 = without.sums.iter().sum();
        let diff: f64 = with.sums.iter().zip(&without.sums).map(|(a, b)| (a - b).abs()).sum();
        assert!(diff <= 1e-9 * total, "block sums differ by {diff} of {total}");
        // Own and landing estimates of every part, likewise.
        for (x, (a, b)) in with.members.iter().zip(&without.members).enumerate() {
            assert!((a - b).abs() <= 1e-9 * total, "{} estimate of part entry {}: {a} against {b}", ["own", "landing"][x % 2], x / 2);
        }
        assert!(without.members.iter().skip(1).step_by(2).sum::<f64>() > 0.0);
        assert_eq!(with.weight, without.weight);
        for (a, b) in with.escape.iter().zip(&without.escape) {
            assert!((a - b).abs() <= 1e-12 * total, "escape {a} against {b}");
        }
        assert_eq!((with.unplaced, without.unplaced), (0, 0));
        (st_with.grid_steps, st_without.grid_steps)
    }

    /// The elements under node `a`.
    fn under(t: &Tree, a: u32) -> Vec<usize> {
        let (mut stack, mut out) = (vec![a], vec![]);
        while let Some(x) = stack.pop() {
            match t.child[x as usize] {
                [NONE, NONE] => out.push(t.element[x as usize] as usize),
                c => stack.extend(c),
            }
        }
        out
    }

    /// Asserts that every side of every far block holds only elements with `flag` or none (and,
    /// with `one_subtree`, that the flagged elements form one subtree); returns the far blocks.
    fn far_sides_are_all_or_none(h: &Hierarchy, flag: &[bool], what: &str, one_subtree: bool) -> usize {
        let t = &h.tree;
        let leaf = |x: u32| t.child[x as usize][0] == NONE;
        let mut far = 0;
        for &[a, c] in &h.blocks {
            if leaf(a) && leaf(c) {
                continue;
            }
            far += 1;
            for side in [a, c] {
                let m = under(t, side);
                let k = m.iter().filter(|&&i| flag[i]).count();
                assert!(k == 0 || k == m.len(), "a far block's side holds {k} {what} of {}", m.len());
            }
        }
        let count = flag.iter().filter(|&&f| f).count();
        assert!(!one_subtree || (0..t.child.len() as u32).any(|a| { let m = under(t, a); m.len() == count && m.iter().all(|&i| flag[i]) }), "the {what} are no subtree");
        far
    }

    /// A light (4 emitting patches in the middle of the top face of a closed box of 8 x 8 patches
    /// a side): no side of a far block mixes emitting and other patches, and the light is one
    /// subtree of its own.
    #[test]
    fn emitting_patches_never_share_a_far_block_side() {
        let mut b = Builder::new(1);
        b.closed_box(1.0, 8);
        let light: Vec<bool> = b.e.patch_centroid.iter().map(|c| c[1] > 0.99 && (0.25..0.5).contains(&c[0]) && (0.25..0.5).contains(&c[2])).collect();
        assert_eq!(light.iter().filter(|&&l| l).count(), 4);
        for (i, &l) in light.iter().enumerate() {
            b.e.patch_emission[i] = if l { 10.0 } else { 0.0 };
        }
        let h = build(&b.e, &Settings { rays_per_element: 16, ..Settings::default() }, usize::MAX).expect("hierarchy");
        assert!(far_sides_are_all_or_none(&h, &light, "emitting patches", true) > 0);
    }

    /// A flame (a 4 x 4 x 4 cube of emitting zones, across the octree's cuts) in a 16^3 grid of
    /// smoke: no far block's side mixes flame and smoke (zones still split in space, so the flame
    /// is no one subtree), and the flame's blocks are refined further than the smoke's.
    #[test]
    fn emitting_zones_never_share_a_far_block_side() {
        let (mut b, g) = medium_box();
        let p = b.e.patch_count();
        let mut flame = vec![false; b.e.element_count()];
        for k in 0..b.e.zone_count() {
            let c = g.cell_center(b.e.zone_cell[k]);
            let lit = (0..3).all(|a| (0.3125..0.5625).contains(&c[a]));
            flame[p + k] = lit;
            b.e.zone_albedo[k] = 0.5;
            b.e.zone_emission[k] = if lit { 10.0 } else { 0.0 };
        }
        assert_eq!(flame.iter().filter(|&&f| f).count(), 64);
        assert!((0..b.e.zone_count()).all(|k| b.e.zone_emits(k) == flame[p + k]));
        let s = Settings { rays_per_element: 16, ..Settings::default() };
        let h = build(&b.e, &s, usize::MAX).expect("hierarchy");
        let far = far_sides_are_all_or_none(&h, &flame, "emitting zones", false);
        // Without emission the same grid has fewer blocks: the flame's are refined further.
        b.e.zone_emission.fill(0.0);
        let plain = build(&b.e, &s, usize::MAX).expect("hierarchy");
        assert!(far > 0 && h.blocks.len() > plain.blocks.len(), "{} blocks with the flame, {} without", h.blocks.len(), plain.blocks.len());
    }

    /// The shadow's spread between two flat boxes (a floor part and a ceiling part): `Kt` times the
    /// lengths' spread in a uniform medium, about a column's own depth where a column hides the
    /// centre line but not the corner lines, and 0 without a grid.
    #[test]
    fn shadow_spread_is_the_optical_depths_spread() {
        let (mut b, g) = medium_box();
        let node = |lo: [f64; 3], hi: [f64; 3]| Node { child: [NONE, NONE], element: NONE, lo: DVec3::from(lo), hi: DVec3::from(hi), class: Class::Cone, capacity: 0.0, kt_max: 0.0, emitting_zones: false };
        let (floor, ceiling) = (node([0.25, 0.01, 0.25], [0.75, 0.01, 0.75]), node([0.25, 0.99, 0.25], [0.75, 0.99, 0.75]));
        let kt_of = |e: &Elements| -> Vec<f64> { (0..e.element_count()).map(|i| if i < e.patch_count() { 0.0 } else { e.kt(i - e.patch_count(), 0) }).collect() };
        // Uniform: the centre and the lo-lo and hi-hi lines are 0.98 long, the mixed ones cross
        // the boxes' diagonals: sqrt(0.5^2 + 0.98^2 + 0.5^2).
        let want = 1.5 * ((0.5f64 * 0.5 + 0.98 * 0.98 + 0.5 * 0.5).sqrt() - 0.98);
        let got = shadow_spread(&b.e, &kt_of(&b.e), &floor, &ceiling);
        assert!((got - want).abs() <= 1e-9 * want, "{got} against {want}");
        // A column of Kt 100 over cells 7 and 8 in x and z, all heights, the rest clear: the centre
        // line runs 0.98 m in it, the corner lines at x, z = 0.25 or 0.75 miss it.
        for k in 0..b.e.zone_count() {
            let c = g.cell_center(b.e.zone_cell[k]);
            let inside = (0.4375..0.5625).contains(&c[0]) && (0.4375..0.5625).contains(&c[2]);
            b.e.zone_kt[k] = if inside { 100.0 } else { 0.0 };
        }
        let column = shadow_spread(&b.e, &kt_of(&b.e), &floor, &ceiling);
        assert!((column - 98.0).abs() <= 1e-6, "{column}");
        b.e.grid = None;
        assert_eq!(shadow_spread(&b.e, &kt_of(&b.e), &floor, &ceiling), 0.0);
    }

    #[test]
    fn cut_entries_keep_block_part_and_reach() {
        assert_eq!(std::mem::size_of::<Cut>(), 8);
        assert_eq!(Cut::NONE.block(), None);
        assert_eq!(Cut::near(NONE), Cut::NONE);
        let near = Cut::near(NO_BLOCK - 1);
        assert_eq!((near.block(), near.is_far(), near.span()), (Some(NO_BLOCK - 1), false, None));
        for (k, position) in [(0, 0), (1, 7), (NO_BLOCK - 1, 5), (123_456, 3)] {
            let (below, above) = ([0, 17, 63], [62, 1, 0]);
            let c = Cut::far(k, position, below, above);
            assert_eq!((c.block(), c.is_far(), c.position(), c.span()), (Some(k), true, position, Some((below, above))));
            // No reach: no span, but the block and part stay.
            let c = Cut::far(k, position, [0; 3], [0; 3]);
            assert_eq!((c.block(), c.is_far(), c.position(), c.span()), (Some(k), true, position, None));
        }
        // Longer reaches are clamped (a smaller box is a span too), each axis on its own.
        let c = Cut::far(9, 2, [64, 300, 5], [u32::MAX, 63, 70]);
        assert_eq!(c.span(), Some(([63, 63, 5], [63, 63, 63])));
        assert_eq!((c.block(), c.position()), (Some(9), 2));
    }

    #[test]
    fn spans_give_the_cells_sums_in_fewer_steps() {
        let (e, s, h) = fog();
        assert!(Uniform::new(&e, &h.tree, &Transport::new(&e).0.kt, 1).is_some(), "the fog is one uniform medium: spans expected");
        let (with, without) = spans_against_cells(&e, &s, &h);
        assert!(with < without, "{with} steps with spans, {without} without");
    }

    /// A medium of many densities with holes of vacuum (a smoke's kind) and one corner of one
    /// density, in two band matrices: spans only inside the corner, cells one by one elsewhere,
    /// the same sums.
    #[test]
    fn spans_give_the_cells_sums_in_uneven_media_with_vacuum() {
        let mut b = Builder::new(2);
        b.closed_box(1.0, 4);
        let grid = ZoneGrid { origin: [0.0; 3], cell: [0.0625; 3], dims: [16, 16, 16] };
        b.medium(grid, &[1.5, 0.5]);
        let e = &mut b.e;
        let corner = |[i, j, k]: [u32; 3]| i < 8 && j < 8 && k < 8;
        let mut z = 0;
        for c in 0..grid.cell_count() {
            let ijk = grid.coords(c as u32);
            let [i, j, k] = ijk;
            if !corner(ijk) && (i + 2 * j + 3 * k) % 7 == 0 {
                e.cell_zone[c] = zonal_core::VACUUM;
                continue;
            }
            let f = if corner(ijk) { 1.0 } else { 0.3 + 0.2 * ((i * 5 + j * 3 + k) % 9) as f64 };
            e.cell_zone[c] = z as u32;
            e.zone_cell[z] = c as u32;
            (e.zone_kt[2 * z], e.zone_kt[2 * z + 1]) = (1.5 * f, 0.5 * f);
            z += 1;
        }
        e.zone_cell.truncate(z);
        e.zone_kt.truncate(2 * z);
        e.zone_albedo.truncate(2 * z);
        e.zone_emission.truncate(2 * z);
        e.zone_volume.truncate(z);
        let s = Settings { rays_per_element: 16, ..Settings::default() };
        let h = build(&b.e, &s, usize::MAX).expect("hierarchy");
        let (t, _) = Transport::new(&b.e);
        assert_eq!(t.m, 2, "two band matrices");
        let u = Uniform::new(&b.e, &h.tree, &t.kt, t.m).expect("the corner is uniform");
        assert!(u.top.iter().any(|t| t[0] == NONE) && u.top.iter().any(|t| t[0] != NONE));
        let (with, without) = spans_against_cells(&b.e, &s, &h);
        assert!(with < without, "{with} steps with spans, {without} without");
    }
}
