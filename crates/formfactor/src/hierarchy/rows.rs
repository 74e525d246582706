//! The row table: per row, the blocks its pairs fall in, each zone's cut (block, part, reach)
//! and the deposits summed per block and per landing part before they reach the shared sums.

use super::*;

/// Per node: its depth in the tree (the root 0).
pub(super) fn node_depths(tree: &Tree) -> Vec<u32> {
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
pub(super) struct PathRecord {
    pub(super) depth: u32,
    pub(super) pos: [u8; HOT_PARTS],
}

/// Share depths up to which [`PathRecord`] holds part positions (at most 2^4 parts a side).
pub(super) const HOT_PARTS: usize = 4;

pub(super) fn hot_nodes(tree: &Tree, mem: &MemberIndex) -> Vec<PathRecord> {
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
            PathRecord { depth: depth[x], pos }
        })
        .collect()
}

/// The position of part node `p` among the parts of its ancestor `b` ([`Members::part_position`]),
/// read from `p`'s [`PathRecord`] record where it holds it.
///
/// [`Members::part_position`]: zonal_core::hierarchy::Members::part_position
#[inline]
pub(super) fn part_position(hot: &[PathRecord], tree: &Tree, mem: &MemberIndex, b: u32, p: u32) -> u32 {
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
pub(super) struct RowBlocks {
    pub(super) m: usize,
    /// Per element `j`: the local block holding the row's pair with `j` (with its far bit set for a
    /// far block; `NONE` where the chain has none), `j`'s part's position among the parts of the
    /// block's other side, and the box a ray in zone `j` crosses in one step (the smaller of
    /// that part and the uniform node above `j`, [`UniformNodes::top`]), as its reach from `j`'s cell
    /// (none where there is no such node or the block is near). What a span reads, in one load.
    /// Written when a block enters the chain and cleared when it leaves: the blocks of one node
    /// are written once per worker, not once per row (rows in leaf order), and every deposit
    /// finds its block and part in one load instead of a walk up from its leaf.
    pub(super) cut: Vec<CellEntry>,
    /// The chain, root first: its node and its first local block.
    pub(super) frames: Vec<(u32, u32)>,
    /// Per frame: the row's own part index below the frame's node.
    pub(super) own_part: Vec<u32>,
    /// Per local block: `2 block + side` (`side` 0 when the row is under the block's first
    /// node), its other side, its frame, its entries on the row's side and on the other side
    /// (`start, parts`; no parts for a near block), and where its integers start in `pool`.
    pub(super) code: Vec<u32>,
    pub(super) other: Vec<u32>,
    pub(super) frame: Vec<u32>,
    pub(super) own: Vec<(u64, u32)>,
    pub(super) far: Vec<(u64, u32)>,
    pub(super) at: Vec<usize>,
    /// Per local block and matrix: the block sum, then the own parts', then the other side's
    /// parts' landings (integer units).
    pub(super) pool: Vec<u64>,
    /// Per local block: the row's slot, `NONE` before the row deposits in it.
    pub(super) slot_of: Vec<u32>,
    /// Per slot: its local block; per slot and matrix (`[slot * m + matrix]`): the row's
    /// deposits (weighted m^2).
    pub(super) slots: Vec<u32>,
    pub(super) amount: Vec<f64>,
    /// Per local block: where its landings start in `landed` (f64 per part of the other side
    /// and matrix, `[start + position * m + matrix]`: what the row's rays deposited on each
    /// part, weighted m^2, zero between rows).
    pub(super) land_at: Vec<usize>,
    pub(super) landed: Vec<f64>,
    /// The row's landings so far (local block, position; repeats are harmless).
    pub(super) lands: Vec<(u32, u32)>,
}

/// A [`RowBlocks::cut`] entry, 8 bytes (the table is read at every cell step, so its size is
/// what of it stays in a core's cache): the local block ([`BLOCK_BITS`] bits, [`NO_BLOCK`] for
/// none), a bit for a far block, the part's position (3 bits) and the span's reach from the
/// zone's cell (6 bits each: cells below along x, y, z, then above; all zero for no span).
/// A reach is clamped at [`REACH_MAX`] cells: a box inside a uniform node's and the part's box
/// is a span too, so a longer span is crossed as several.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct CellEntry(pub(super) u64);

/// Bits of a [`CellEntry`]'s local block. The local blocks of a row's chain are the blocks of its
/// ancestors, whose other sides partition the elements, so there are fewer than the elements
/// ([`MAX_ELEMENTS`]).
pub(super) const BLOCK_BITS: u32 = 24;
/// A [`CellEntry`] without a block.
pub(super) const NO_BLOCK: u32 = (1 << BLOCK_BITS) - 1;
/// The elements a hierarchical estimate takes: every local block fits a [`CellEntry`].
pub const MAX_ELEMENTS: usize = NO_BLOCK as usize;
pub(super) const FAR_BIT: u64 = 1 << BLOCK_BITS;
pub(super) const POSITION_SHIFT: u32 = BLOCK_BITS + 1;
pub(super) const REACH_SHIFT: u32 = POSITION_SHIFT + 3;
/// The longest reach a [`CellEntry`] holds, in cells.
pub(super) const REACH_MAX: u32 = 63;

// A part's position among the 2^SHARE_DEPTH parts of a side fits its 3 bits; six reaches fill
// the rest of the 64.
const _: () = assert!(SHARE_DEPTH <= 3 && REACH_SHIFT + 6 * 6 == 64 && REACH_MAX == (1 << 6) - 1);

impl CellEntry {
    pub(super) const NONE: CellEntry = CellEntry(NO_BLOCK as u64);

    /// Local block `k` (`NONE`: none) of a near block, or of a far one without parts.
    #[inline]
    pub(super) fn near(k: u32) -> CellEntry {
        debug_assert!(k == NONE || k < NO_BLOCK);
        CellEntry(k.min(NO_BLOCK) as u64)
    }

    /// Far local block `k`, the part at `position`, a span reaching `below` and `above` cells
    /// from the zone's cell (clamped at [`REACH_MAX`]; all zero: none).
    #[inline]
    pub(super) fn far(k: u32, position: u32, below: [u32; 3], above: [u32; 3]) -> CellEntry {
        debug_assert!(k < NO_BLOCK && position < 8);
        let mut bits = k as u64 | FAR_BIT | (position as u64) << POSITION_SHIFT;
        for (a, r) in below.into_iter().chain(above).enumerate() {
            bits |= (r.min(REACH_MAX) as u64) << (REACH_SHIFT + 6 * a as u32);
        }
        CellEntry(bits)
    }

    /// The local block (`None`: none).
    #[inline]
    pub(super) fn block(self) -> Option<u32> {
        let k = (self.0 & NO_BLOCK as u64) as u32;
        (k != NO_BLOCK).then_some(k)
    }

    #[inline]
    pub(super) fn is_far(self) -> bool {
        self.0 & FAR_BIT != 0
    }

    #[inline]
    pub(super) fn position(self) -> u32 {
        (self.0 >> POSITION_SHIFT) as u32 & 7
    }

    /// The span's reach below and above the zone's cell, `None` for no span.
    #[inline]
    pub(super) fn span(self) -> Option<([u32; 3], [u32; 3])> {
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
pub(super) fn units_of(amount: f64, unit: f64) -> u64 {
    let q = (amount / unit).round();
    if q > 0.0 {
        q as u64
    } else {
        0
    }
}

/// The shared sums of one estimate: block sums `[matrix * 2 L + 2 block + side]`, part entries
/// `[(matrix * E + entry) * 2 + (0 own, 1 landing)]`.
pub(super) struct EstimateSums<'a> {
    pub(super) sums: &'a [AtomicU64],
    pub(super) members: &'a [AtomicU64],
    pub(super) blocks: usize,
    pub(super) entries: usize,
}

impl EstimateSums<'_> {
    #[inline]
    pub(super) fn add(a: &AtomicU64, q: u64) {
        if q > 0 {
            a.fetch_add(q, Ordering::Relaxed);
        }
    }
}

impl RowBlocks {
    pub(super) fn new(elements: usize, m: usize) -> RowBlocks {
        RowBlocks {
            m,
            cut: vec![CellEntry::NONE; elements],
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
    pub(super) fn enter(&mut self, chain: &[u32], h: &Hierarchy, hot: &[PathRecord], inc: &Incidence, mem: &MemberIndex, shared: &EstimateSums, u: Option<&UniformNodes>) {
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
    pub(super) fn mark(&mut self, b: u32, far: (u64, u32), k: u32, mem: &MemberIndex, hot: &[PathRecord], u: Option<&UniformNodes>) {
        let order = |p: u32| {
            let (first, count) = mem.ranges[p as usize];
            &mem.order[first as usize..(first + count) as usize]
        };
        if k == NONE || far.1 == 0 {
            for &e in order(b) {
                self.cut[e as usize] = CellEntry::near(k);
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
                self.cut[e as usize] = CellEntry::far(k, position as u32, below, above);
            }
        }
    }

    /// Flushes and drops the frames from `keep` on.
    pub(super) fn pop_to(&mut self, keep: usize, shared: &EstimateSums, mem: &MemberIndex, hot: &[PathRecord], u: Option<&UniformNodes>) {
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
                EstimateSums::add(&shared.sums[mi * 2 * l + code], self.pool[base]);
                for p in 0..own.1 as usize {
                    EstimateSums::add(&shared.members[(mi * ne + own.0 as usize + p) * 2], self.pool[base + 1 + p]);
                }
                for p in 0..far.1 as usize {
                    EstimateSums::add(&shared.members[(mi * ne + far.0 as usize + p) * 2 + 1], self.pool[base + 1 + own.1 as usize + p]);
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
    pub(super) fn slot(&mut self, k: u32) -> usize {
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
    pub(super) fn land(&mut self, k: u32, position: u32) -> usize {
        self.lands.push((k, position));
        self.land_at[k as usize] + position as usize * self.m
    }

    /// Rounds the row's deposits to integer units (per matrix, `unit`) into the chain's
    /// integers, and forgets them.
    pub(super) fn end_row(&mut self, unit: &[f64]) {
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
