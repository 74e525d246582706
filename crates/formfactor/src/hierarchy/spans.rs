//! Spans of uniform medium: the tree's nodes whose cells share one Kt ([`UniformNodes`]), and a
//! row's shortcut across them ([`RowCut`]).

use super::*;

/// The largest spread of optical depth over a span's box (`(Kt_max - Kt_min)` times its
/// diagonal): the relative error a span may make in any transmittance (voxelized media carry
/// rounding differences of about 1e-15 relative between cells of one density).
pub(super) const SPAN_TAU: f64 = 1e-9;

/// The tree's spans of uniform medium: per node of zones, the index box of its cells and whether
/// every cell in that box is one of its zones, all with one Kt in every matrix (to
/// [`SPAN_TAU`] over the box's diagonal). A ray crosses such a node's box in one step
/// (`tau (1 - exp(-Kt l))` over the whole chord, what the cells one by one sum to), so that in a
/// homogeneous medium the rays' cost no longer grows with the number of cells they cross.
pub(super) struct UniformNodes {
    /// Per node: the index box of its cells (lowest and highest cell along x, y, z).
    pub(super) bounds: Vec<([u32; 3], [u32; 3])>,
    /// Per element: the highest uniform node above its leaf and that node's depth (`NONE` for a
    /// patch and for a zone without a uniform node above its leaf).
    pub(super) top: Vec<[u32; 2]>,
    /// Per element: its cell's indices along x, y, z (zero for a patch).
    pub(super) cell: Vec<[u32; 3]>,
}

impl UniformNodes {
    /// The spans of `tree` over the zones of `e` (Kt `[zone * m + matrix]`), or `None` where no
    /// node with children is uniform (no ray could take a span).
    pub(super) fn new(e: &Elements, tree: &Tree, kt: &[f64], m: usize) -> Option<UniformNodes> {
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
        Some(UniformNodes { bounds, top, cell })
    }
}

/// Row `i`'s shortcut: a zone inside a uniform node, whose pair with the row lies in a far
/// block, is crossed to the end of the smaller of that uniform node and the zone's part of the
/// block's other side in one step; the absorption is added to the block (and to the row's own
/// entry, after the row) and lands on that part: exactly what the cells one by one would give,
/// to rounding. (Spans over several parts, split by the absorption along each part's piece of the
/// chord, took 19 % fewer steps but 31 % more time on cornell-fog at 0.05 m.)
pub(super) struct RowCut<'a> {
    /// The row's blocks and deposits.
    pub(super) rb: &'a mut RowBlocks,
    /// The row's weight per matrix (m^2): deposits are fractions of it.
    pub(super) weight: &'a [f64],
    /// The span last given: its block slot and where its landing is summed.
    pub(super) current: usize,
    pub(super) landing: usize,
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
