//! The hierarchical exchange representation (docs/model.md section 9): a binary cluster tree over
//! all elements and a set of **blocks** `(a, b)` of tree nodes that partitions the element pairs,
//! so that every pair `(i, j)` lies in exactly one block (either orientation). A block between two
//! far clusters stands for all `|a| x |b|` pairs with one exchange area `G_ab = sum G_ij`,
//! distributed over the members in proportion to their weights:
//!
//! `G_ij ~ (W_i / W_a) (W_j / W_b) G_ab`   for the block `(a, b)` holding `(i, j)`,
//!
//! which is symmetric, so the solve stays the symmetric one of the dense matrix. Blocks between two
//! leaves are the single pairs of the near field (a leaf with itself: the self term).
//!
//! This module is plain data with its checks ([`Tree::new`], [`check_blocks`]) and the
//! node-to-block incidence that both the estimator (finding the block of a pair) and the solver
//! (gathering over blocks) use; the tree and the blocks are built by `zonal-formfactor`.

/// "No node / no element" in the tree arrays.
pub const NONE: u32 = u32::MAX;

/// A binary cluster tree over `n` elements, nodes in preorder (a parent before its children,
/// node 0 the root). Leaves are single elements.
#[derive(Clone, Debug, PartialEq)]
pub struct Tree {
    /// Per node: its two children, or `[NONE, NONE]` for a leaf.
    pub child: Vec<[u32; 2]>,
    /// Per node: the element of a leaf, `NONE` for an inner node.
    pub element: Vec<u32>,
    /// Per node: its parent (`NONE` for the root).
    pub parent: Vec<u32>,
    /// Per element: its leaf node.
    pub leaf: Vec<u32>,
}

impl Tree {
    /// Checks the arrays of a tree over `n` elements and derives parents and leaves: preorder
    /// (children after their parent), every inner node has two children, every element is exactly
    /// one leaf, every node but the root has one parent.
    pub fn new(n: usize, child: Vec<[u32; 2]>, element: Vec<u32>) -> Result<Tree, String> {
        let k = child.len();
        if element.len() != k {
            return Err(format!("{} node elements for {k} nodes", element.len()));
        }
        if n == 0 {
            if k != 0 {
                return Err("a tree over no elements must be empty".into());
            }
            return Ok(Tree { child, element, parent: vec![], leaf: vec![] });
        }
        if k != 2 * n - 1 {
            return Err(format!("{k} nodes, but a binary tree over {n} elements has {}", 2 * n - 1));
        }
        let mut parent = vec![NONE; k];
        let mut leaf = vec![NONE; n];
        for (a, (c, &el)) in child.iter().zip(&element).enumerate() {
            match (c[0] == NONE, c[1] == NONE) {
                (true, true) => {
                    let e = el as usize;
                    if e >= n || leaf[e] != NONE {
                        return Err(format!("leaf node {a} names element {el}, outside 0..{n} or named twice"));
                    }
                    leaf[e] = a as u32;
                }
                (false, false) => {
                    if el != NONE {
                        return Err(format!("inner node {a} names an element"));
                    }
                    for &ch in c {
                        let ch = ch as usize;
                        if ch <= a || ch >= k || parent[ch] != NONE {
                            return Err(format!("node {a}: child {ch} is not after it in preorder, outside the tree, or has two parents"));
                        }
                        parent[ch] = a as u32;
                    }
                }
                _ => return Err(format!("node {a} has one child")),
            }
        }
        if parent.iter().skip(1).any(|&p| p == NONE) || leaf.contains(&NONE) {
            return Err("a node has no parent or an element no leaf".into());
        }
        Ok(Tree { child, element, parent, leaf })
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.child.len()
    }
    /// Whether the tree has no node.
    pub fn is_empty(&self) -> bool {
        self.child.is_empty()
    }
    /// Whether node `a` is a leaf.
    #[inline]
    pub fn is_leaf(&self, a: usize) -> bool {
        self.child[a][0] == NONE
    }
    /// Per node, the sum over its elements of `value(element)`, bottom-up (preorder reversed).
    pub fn sums(&self, value: impl Fn(usize) -> f64) -> Vec<f64> {
        let mut s = vec![0.0; self.len()];
        for a in (0..self.len()).rev() {
            let [c0, c1] = self.child[a];
            s[a] = if c0 == NONE { value(self.element[a] as usize) } else { s[c0 as usize] + s[c1 as usize] };
        }
        s
    }
    /// Per node, the elements under it: `(first, count)` into the leaf order of a preorder walk
    /// (the order of [`Members::order`]).
    pub fn ranges(&self) -> Vec<(u32, u32)> {
        let mut count = vec![0u32; self.len()];
        for a in (0..self.len()).rev() {
            let [c0, c1] = self.child[a];
            count[a] = if c0 == NONE { 1 } else { count[c0 as usize] + count[c1 as usize] };
        }
        let mut first = vec![0u32; self.len()];
        for a in 0..self.len() {
            let [c0, c1] = self.child[a];
            if c0 != NONE {
                first[c0 as usize] = first[a];
                first[c1 as usize] = first[a] + count[c0 as usize];
            }
        }
        first.into_iter().zip(count).collect()
    }
}

/// Checks that `blocks` partition the element pairs of `tree` (`complete`; else that they cover
/// at most every pair once, as a file without its empty blocks does): every block has `a <= b`,
/// a block with `a == b` is a leaf's self pair, and every unordered pair of elements (self pairs
/// included) is covered: the blocks' sides must not overlap, and the pairs they cover, counted
/// per block, must add up to `n (n + 1) / 2`. O(blocks + nodes). The count cannot tell a pair
/// covered twice from another not covered; the estimator finds every deposit's block and counts
/// those it cannot place (`unplaced` in its statistics, 0 for a partition), and the builder's
/// tests check the full partition pair by pair. Returns the first defect.
pub fn check_blocks(tree: &Tree, blocks: &[[u32; 2]], complete: bool) -> Result<(), String> {
    let k = tree.len() as u32;
    let r = tree.ranges();
    let mut covered: u128 = 0;
    for (l, &[a, b]) in blocks.iter().enumerate() {
        if a >= k || b >= k || a > b {
            return Err(format!("block {l}: nodes ({a}, {b}) out of order or outside the tree"));
        }
        if a == b {
            if !tree.is_leaf(a as usize) {
                return Err(format!("block {l}: an inner node ({a}) paired with itself"));
            }
            covered += 1;
        } else {
            let (ra, rb) = (r[a as usize], r[b as usize]);
            if ra.0 < rb.0 + rb.1 && rb.0 < ra.0 + ra.1 {
                return Err(format!("block {l}: nodes {a} and {b} overlap"));
            }
            covered += ra.1 as u128 * rb.1 as u128;
        }
    }
    let n = tree.leaf.len() as u128;
    if covered > n * (n + 1) / 2 || complete && covered != n * (n + 1) / 2 {
        return Err(format!("the blocks cover {covered} element pairs, not the {} of {n} elements", n * (n + 1) / 2));
    }
    Ok(())
}

/// For every node, the blocks it is a side of: `(block, the other side)` (a leaf's self block
/// once, with itself as the other side). CSR layout.
#[derive(Clone, Debug)]
pub struct Incidence {
    /// Per node `a`, its entries are `start[a]..start[a + 1]`.
    pub start: Vec<u64>,
    /// The other side of each entry.
    pub other: Vec<u32>,
    /// The block of each entry.
    pub block: Vec<u32>,
}

impl Incidence {
    /// Builds the incidence of `blocks` over `nodes` nodes (a counting sort; the entries of a node
    /// in block order).
    pub fn new(nodes: usize, blocks: &[[u32; 2]]) -> Incidence {
        let mut start = vec![0u64; nodes + 1];
        for &[a, b] in blocks {
            start[a as usize + 1] += 1;
            if a != b {
                start[b as usize + 1] += 1;
            }
        }
        for a in 0..nodes {
            start[a + 1] += start[a];
        }
        let total = start[nodes] as usize;
        let (mut other, mut block) = (vec![0u32; total], vec![0u32; total]);
        let mut next: Vec<u64> = start[..nodes].to_vec();
        for (l, &[a, b]) in blocks.iter().enumerate() {
            let p = next[a as usize] as usize;
            next[a as usize] += 1;
            other[p] = b;
            block[p] = l as u32;
            if a != b {
                let p = next[b as usize] as usize;
                next[b as usize] += 1;
                other[p] = a;
                block[p] = l as u32;
            }
        }
        Incidence { start, other, block }
    }

    /// The entries of node `a`.
    #[inline]
    pub fn of(&self, a: usize) -> std::ops::Range<usize> {
        self.start[a] as usize..self.start[a + 1] as usize
    }
}

/// Where the members of the far blocks are: a far block `(a, b)` (not two leaves) has one entry
/// per element of `a` (in leaf order: a preorder walk's, [`Members::order`]) and then one per element of `b`; a
/// near block has none. Entries of all far blocks follow each other in block order.
#[derive(Clone, Debug)]
pub struct Members {
    /// Per block, its first entry (`u64::MAX` for a near block).
    pub offset: Vec<u64>,
    /// Per node, `(first, count)` in leaf order.
    pub ranges: Vec<(u32, u32)>,
    /// Per element, its position in leaf order.
    pub rank: Vec<u32>,
    /// The elements in leaf order (the inverse of `rank`).
    pub order: Vec<u32>,
    total: u64,
}

impl Members {
    /// The layout of `blocks` over `tree`.
    pub fn new(tree: &Tree, blocks: &[[u32; 2]]) -> Members {
        let ranges = tree.ranges();
        let (mut rank, mut order) = (vec![0u32; tree.leaf.len()], vec![0u32; tree.leaf.len()]);
        for (e, &l) in tree.leaf.iter().enumerate() {
            rank[e] = ranges[l as usize].0;
            order[rank[e] as usize] = e as u32;
        }
        let mut offset = Vec::with_capacity(blocks.len());
        let mut total = 0u64;
        for &[a, b] in blocks {
            if tree.is_leaf(a as usize) && tree.is_leaf(b as usize) {
                offset.push(u64::MAX);
            } else {
                offset.push(total);
                total += (ranges[a as usize].1 + ranges[b as usize].1) as u64;
            }
        }
        Members { offset, ranges, rank, order, total }
    }
    /// Entries E.
    pub fn entries(&self) -> usize {
        self.total as usize
    }
    /// The entries of `side` (0: the block's first node, 1: its second) of block `k` (`None` for
    /// a near block). `blocks[k]` must be the block the layout was made from.
    pub fn side_of(&self, k: usize, side: usize, block: [u32; 2]) -> Option<std::ops::Range<usize>> {
        let off = self.offset[k];
        if off == u64::MAX {
            return None;
        }
        let ca = self.ranges[block[0] as usize].1 as usize;
        let cb = self.ranges[block[1] as usize].1 as usize;
        let off = off as usize;
        Some(if side == 0 { off..off + ca } else { off + ca..off + ca + cb })
    }
}

/// [`Members`] with its blocks, for lookups by block number.
pub struct MemberIndex<'a> {
    /// The layout.
    pub members: Members,
    blocks: &'a [[u32; 2]],
}

impl<'a> MemberIndex<'a> {
    /// The layout of `blocks` over `tree`.
    pub fn new(tree: &Tree, blocks: &'a [[u32; 2]]) -> Self {
        MemberIndex { members: Members::new(tree, blocks), blocks }
    }
    /// Entries E.
    pub fn entries(&self) -> usize {
        self.members.entries()
    }
    /// The entry of element `e` on `side` of block `k` (`None` for a near block).
    #[inline]
    pub fn entry(&self, k: u32, side: u32, e: usize) -> Option<usize> {
        let r = self.side(k as usize, side as usize)?;
        let node = self.blocks[k as usize][side as usize] as usize;
        Some(r.start + (self.members.rank[e] - self.members.ranges[node].0) as usize)
    }
    /// The entries of `side` of block `k`.
    pub fn side(&self, k: usize, side: usize) -> Option<std::ops::Range<usize>> {
        self.members.side_of(k, side, self.blocks[k])
    }
}

impl std::ops::Deref for MemberIndex<'_> {
    type Target = Members;
    fn deref(&self) -> &Members {
        &self.members
    }
}

/// `(G 1)_i` of blocks with exchange areas `g` and far-block shares `share` (f64 [E]): near
/// blocks add `G_ab` to both sides (once to a self pair), a far block `G_ab s_i` to each member.
pub fn row_sums(tree: &Tree, blocks: &[[u32; 2]], g: &[f64], share: &[f64]) -> Vec<f64> {
    let mem = Members::new(tree, blocks);
    let order = &mem.order;
    let mut rs = vec![0.0; tree.leaf.len()];
    for (k, &[a, b]) in blocks.iter().enumerate() {
        let (ra, rb) = (mem.ranges[a as usize], mem.ranges[b as usize]);
        match mem.side_of(k, 0, [a, b]).zip(mem.side_of(k, 1, [a, b])) {
            None => {
                rs[order[ra.0 as usize] as usize] += g[k];
                if a != b {
                    rs[order[rb.0 as usize] as usize] += g[k];
                }
            }
            Some((sa, sb)) => {
                for (p, x) in sa.enumerate() {
                    rs[order[ra.0 as usize + p] as usize] += g[k] * share[x];
                }
                for (p, x) in sb.enumerate() {
                    rs[order[rb.0 as usize + p] as usize] += g[k] * share[x];
                }
            }
        }
    }
    rs
}

/// The operator `x -> G x` of one matrix's blocks.
///
/// A near block (two leaves) is one pair: `G_ij = G_ab`. A far block is **rank one**: `G_ij =
/// G_ab s_i t_j`, with `s` the shares of `a`'s members in its exchange with `b` (summing to 1;
/// estimated from the members' own rays and the rays of `b` landing on them) and `t` those of
/// `b`'s members: each member keeps the part of the exchange that the rays found for it, and the
/// block stays symmetric. O(near blocks + far-block members) per product.
#[derive(Clone, Debug)]
pub struct BlockOperator {
    /// The tree.
    pub tree: Tree,
    /// The blocks.
    pub blocks: Vec<[u32; 2]>,
    /// Per block, its exchange area `G_ab` (m^2).
    pub g: Vec<f64>,
    /// The far blocks' member shares (f64 [E], [`Members`]).
    pub share: Vec<f64>,
    /// The layout of `share`.
    pub members: Members,
    /// Per element, its weight (m^2).
    pub weight: Vec<f64>,
    /// Per element, `(G 1)_i` (self term included).
    pub row_sum: Vec<f64>,
    /// Per element, the self term `G_ii` (its leaf's self block, 0 when it has none).
    pub self_term: Vec<f64>,
}

impl BlockOperator {
    /// The operator of `blocks` with exchange areas `g` and far-block shares `share` over
    /// `tree`, for elements of weights `weight`. Refuses arrays of the wrong length.
    pub fn new(tree: Tree, blocks: Vec<[u32; 2]>, g: Vec<f64>, share: Vec<f64>, weight: Vec<f64>) -> Result<BlockOperator, String> {
        let members = Members::new(&tree, &blocks);
        if g.len() != blocks.len() || share.len() != members.entries() || weight.len() != tree.leaf.len() {
            return Err(format!("{} exchange areas for {} blocks, {} shares for {} far-block members, {} weights for {} elements", g.len(), blocks.len(), share.len(), members.entries(), weight.len(), tree.leaf.len()));
        }
        let mut self_term = vec![0.0; weight.len()];
        for (l, &[a, b]) in blocks.iter().enumerate() {
            if a == b {
                self_term[tree.element[a as usize] as usize] = g[l];
            }
        }
        let mut op = BlockOperator { tree, blocks, g, share, members, weight, row_sum: vec![], self_term };
        let ones = vec![1.0; op.weight.len()];
        let mut rs = vec![0.0; op.weight.len()];
        op.apply(&ones, &mut rs);
        op.row_sum = rs;
        Ok(op)
    }

    /// N.
    pub fn n(&self) -> usize {
        self.weight.len()
    }

    /// `y = G x` over all elements.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        let n = self.n();
        // In leaf order, so that every node's members are contiguous.
        let xs: Vec<f64> = self.members.order.iter().map(|&e| x[e as usize]).collect();
        let mut ys = vec![0.0; n];
        let r = &self.members.ranges;
        for (k, &[a, b]) in self.blocks.iter().enumerate() {
            let g = self.g[k];
            let (ra, rb) = (r[a as usize], r[b as usize]);
            let Some(off) = (self.members.offset[k] != u64::MAX).then_some(self.members.offset[k] as usize) else {
                let (i, j) = (ra.0 as usize, rb.0 as usize);
                if a == b {
                    ys[i] += g * xs[i];
                } else {
                    ys[i] += g * xs[j];
                    ys[j] += g * xs[i];
                }
                continue;
            };
            let (fa, ca, fb, cb) = (ra.0 as usize, ra.1 as usize, rb.0 as usize, rb.1 as usize);
            let (sa, sb) = (&self.share[off..off + ca], &self.share[off + ca..off + ca + cb]);
            let xa: f64 = sa.iter().zip(&xs[fa..fa + ca]).map(|(s, v)| s * v).sum();
            let xb: f64 = sb.iter().zip(&xs[fb..fb + cb]).map(|(s, v)| s * v).sum();
            for (yv, s) in ys[fa..fa + ca].iter_mut().zip(sa) {
                *yv += g * s * xb;
            }
            for (yv, s) in ys[fb..fb + cb].iter_mut().zip(sb) {
                *yv += g * s * xa;
            }
        }
        for (p, &e) in self.members.order.iter().enumerate() {
            y[e as usize] = ys[p];
        }
    }

    /// `y_i = sum_j G_ij (x_i - x_j)`, formed on `x - c` for a constant `c` taken from x (the
    /// difference is unchanged by a constant), so that a nearly uniform x (the stiff cases)
    /// loses no digits: `y = rowsum (x - c) - G (x - c)`.
    pub fn apply_diff(&self, x: &[f64], y: &mut [f64]) {
        let c = x.first().copied().unwrap_or(0.0);
        let d: Vec<f64> = x.iter().map(|v| v - c).collect();
        self.apply(&d, y);
        for i in 0..y.len() {
            y[i] = self.row_sum[i] * d[i] - y[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tree over 4 elements: root 0 -> (1, 4); 1 -> (2: e0, 3: e1); 4 -> (5: e2, 6: e3).
    fn four() -> Tree {
        let child = vec![[1, 4], [2, 3], [NONE, NONE], [NONE, NONE], [5, 6], [NONE, NONE], [NONE, NONE]];
        let element = vec![NONE, NONE, 0, 1, NONE, 2, 3];
        Tree::new(4, child, element).unwrap()
    }

    #[test]
    fn tree_checks_and_ranges() {
        let t = four();
        assert_eq!(t.parent, vec![NONE, 0, 1, 1, 0, 4, 4]);
        assert_eq!(t.leaf, vec![2, 3, 5, 6]);
        assert_eq!(t.ranges()[4], (2, 2));
        assert_eq!(Members::new(&t, &[]).order, vec![0, 1, 2, 3]);
        assert!(Tree::new(4, vec![[1, 4]; 7], vec![NONE; 7]).is_err());
        assert!(Tree::new(2, vec![[1, 2], [NONE, NONE], [NONE, NONE]], vec![NONE, 0, 0]).is_err());
        assert!(Tree::new(2, vec![[2, 1], [NONE, NONE], [NONE, NONE]], vec![NONE, 0, 1]).is_ok());
        assert!(Tree::new(2, vec![[0, 1], [NONE, NONE], [NONE, NONE]], vec![NONE, 0, 1]).is_err());
    }

    #[test]
    fn blocks_must_partition_the_pairs() {
        let t = four();
        // Self pairs, the two near pairs, and one far block between the halves.
        let good = vec![[2, 2], [3, 3], [5, 5], [6, 6], [2, 3], [5, 6], [1, 4]];
        check_blocks(&t, &good, true).unwrap();
        check_blocks(&t, &good[1..], false).unwrap();
        let mut twice = good.clone();
        twice.push([2, 5]);
        assert!(check_blocks(&t, &twice, false).is_err());
        assert!(check_blocks(&t, &good[..6], true).is_err());
        assert!(check_blocks(&t, &[[1, 1]], false).is_err());
        assert!(check_blocks(&t, &[[1, 2], [2, 2], [3, 3], [5, 5], [6, 6], [5, 6], [1, 4]], false).is_err());
    }

    /// The operator equals the dense matrix it stands for: `(W_i/W_a)(W_j/W_b) G_ab`.
    #[test]
    fn operator_is_the_dense_matrix_of_its_blocks() {
        let t = four();
        let blocks = vec![[2, 2], [3, 3], [5, 5], [6, 6], [2, 3], [5, 6], [1, 4]];
        let g = vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 2.0];
        let w = vec![1.0, 3.0, 2.0, 2.0];
        // The far block (1, 4) shares by weight: W_i / W_a on both sides.
        let share = vec![0.25, 0.75, 0.5, 0.5];
        let op = BlockOperator::new(t, blocks, g, share, w.clone()).unwrap();
        let mut dense = [[0.0f64; 4]; 4];
        dense[0][0] = 0.1;
        dense[1][1] = 0.2;
        dense[2][2] = 0.3;
        dense[3][3] = 0.4;
        dense[0][1] = 0.5;
        dense[1][0] = 0.5;
        dense[2][3] = 0.6;
        dense[3][2] = 0.6;
        for i in 0..2 {
            for j in 2..4 {
                dense[i][j] = w[i] / 4.0 * w[j] / 4.0 * 2.0;
                dense[j][i] = dense[i][j];
            }
        }
        let x = [1.0, -2.0, 0.5, 3.0];
        let mut y = vec![0.0; 4];
        op.apply(&x, &mut y);
        let mut yd = vec![0.0; 4];
        op.apply_diff(&x, &mut yd);
        for i in 0..4 {
            let want: f64 = (0..4).map(|j| dense[i][j] * x[j]).sum();
            let want_d: f64 = (0..4).map(|j| dense[i][j] * (x[i] - x[j])).sum();
            let rs: f64 = dense[i].iter().sum();
            assert!((y[i] - want).abs() < 1e-14, "{i}: {} {want}", y[i]);
            assert!((yd[i] - want_d).abs() < 1e-14, "{i}: {} {want_d}", yd[i]);
            assert!((op.row_sum[i] - rs).abs() < 1e-14);
        }
        assert_eq!(op.self_term, vec![0.1, 0.2, 0.3, 0.4]);
        let rs = row_sums(&op.tree, &op.blocks, &op.g, &op.share);
        assert!(rs.iter().zip(&op.row_sum).all(|(a, b)| (a - b).abs() < 1e-14));
        // A uniform x gives an exactly zero difference form.
        op.apply_diff(&[7.25; 4], &mut yd);
        assert!(yd.iter().all(|&v| v == 0.0));
    }
}
