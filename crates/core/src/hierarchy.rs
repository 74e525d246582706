//! The hierarchical exchange representation (docs/model.md section 9): a binary cluster tree over
//! all elements and a set of **blocks** `(a, b)` of tree nodes that partitions the element pairs,
//! so that every pair `(i, j)` lies in exactly one block (either orientation). A block between two
//! far clusters stands for all `|a| x |b|` pairs with one exchange area `G_ab = sum G_ij`,
//! distributed over the *parts* of its sides (their nodes [`SHARE_DEPTH`] levels down) by
//! estimated shares, and within a part by weight ([`Members`], [`BlockOperator`]):
//!
//! `G_ij ~ G_ab s_p (w_i / W_p) t_q (w_j / W_q)`   for the block `(a, b)` holding `(i, j)`,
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

/// Levels below a far block's side at which its shares are kept ([`Members`]): 3, a k-d tree's
/// octants (docs/model.md section 9).
pub const SHARE_DEPTH: u32 = 3;

/// The deepest parts [`Members`] lays out (the bound of [`Members::part_position`]'s path);
/// [`BlockOperator::new`] refuses deeper ones, and a factors file may not say more.
pub const MAX_SHARE_DEPTH: u32 = 16;

/// Where the shares of the far blocks are. A far block `(a, b)` (not two leaves) keeps one share
/// per *part* of each side: the nodes `depth` levels below the side (or the leaves above that
/// level), in preorder, first `a`'s, then `b`'s. A near block has none. Entries of all far
/// blocks follow each other in block order. Within a part, an element's share is the part's
/// split by weight (`w_i / W_part`), so a far block stands for
/// `G_ij = G_ab s_p(i) (w_i / W_p(i)) t_q(j) (w_j / W_q(j))`. A depth at or below a side's leaves
/// makes every part one element.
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
    /// The depth of the parts below a side.
    pub depth: u32,
    /// Per entry, its part (a node).
    pub part: Vec<u32>,
    /// Per node `x` and level `k <= depth`: how many parts `x` has `k` levels down,
    /// `[x * (depth + 1) + k]`.
    parts: Vec<u32>,
    total: u64,
}

/// Per node `x` and level `k <= depth`: how many parts `x` has `k` levels down.
fn parts_table(tree: &Tree, depth: u32) -> Vec<u32> {
    let d = depth as usize + 1;
    let mut parts = vec![1u32; tree.len() * d];
    for a in (0..tree.len()).rev() {
        let [c0, c1] = tree.child[a];
        if c0 != NONE {
            for k in 1..d {
                parts[a * d + k] = parts[c0 as usize * d + k - 1] + parts[c1 as usize * d + k - 1];
            }
        }
    }
    parts
}

/// The number of parts of side `a` ([`parts_table`]).
fn side_len(parts: &[u32], depth: u32, a: u32) -> usize {
    parts[a as usize * (depth as usize + 1) + depth as usize] as usize
}

/// The entries of block `[a, b]`: both sides' parts for a far block, `None` for two leaves.
fn block_entries(tree: &Tree, parts: &[u32], depth: u32, [a, b]: [u32; 2]) -> Option<u64> {
    let near = tree.is_leaf(a as usize) && tree.is_leaf(b as usize);
    (!near).then(|| (side_len(parts, depth, a) + side_len(parts, depth, b)) as u64)
}

impl Members {
    /// The layout of `blocks` over `tree` with parts `depth` levels below each side.
    pub fn new(tree: &Tree, blocks: &[[u32; 2]], depth: u32) -> Members {
        let ranges = tree.ranges();
        let (mut rank, mut order) = (vec![0u32; tree.leaf.len()], vec![0u32; tree.leaf.len()]);
        for (e, &l) in tree.leaf.iter().enumerate() {
            rank[e] = ranges[l as usize].0;
            order[rank[e] as usize] = e as u32;
        }
        let parts = parts_table(tree, depth);
        let mut m = Members { offset: Vec::with_capacity(blocks.len()), ranges, rank, order, depth, part: vec![], parts, total: 0 };
        let mut total = 0u64;
        for &block in blocks {
            match block_entries(tree, &m.parts, depth, block) {
                Some(count) => {
                    m.offset.push(total);
                    total += count;
                }
                None => m.offset.push(u64::MAX),
            }
        }
        m.total = total;
        let mut part = Vec::with_capacity(total as usize);
        let mut stack = vec![];
        for (&[a, b], &off) in blocks.iter().zip(&m.offset) {
            if off != u64::MAX {
                m.push_parts(tree, a, &mut part, &mut stack);
                m.push_parts(tree, b, &mut part, &mut stack);
            }
        }
        m.part = part;
        m
    }
    /// The entries E that [`Members::new`] lays out for `blocks`, without laying them out (the
    /// memory check before the estimate).
    pub fn entries_for(tree: &Tree, blocks: &[[u32; 2]], depth: u32) -> u64 {
        let parts = parts_table(tree, depth);
        blocks.iter().filter_map(|&block| block_entries(tree, &parts, depth, block)).sum()
    }
    /// Entries E.
    pub fn entries(&self) -> usize {
        self.total as usize
    }
    /// The number of parts of side `a`.
    fn side_len(&self, a: u32) -> usize {
        side_len(&self.parts, self.depth, a)
    }
    /// Appends the parts of side `a` of `tree` in preorder (`stack`: a buffer).
    fn push_parts(&self, tree: &Tree, a: u32, out: &mut Vec<u32>, stack: &mut Vec<(u32, u32)>) {
        stack.clear();
        stack.push((a, 0));
        while let Some((x, k)) = stack.pop() {
            let [c0, c1] = tree.child[x as usize];
            if c0 == NONE || k == self.depth {
                out.push(x);
            } else {
                stack.push((c1, k + 1));
                stack.push((c0, k + 1));
            }
        }
    }
    /// The entries of `side` (0: the block's first node, 1: its second) of block `k` (`None` for
    /// a near block). `blocks[k]` must be the block the layout was made from.
    pub fn side_of(&self, k: usize, side: usize, block: [u32; 2]) -> Option<std::ops::Range<usize>> {
        let off = self.offset[k];
        if off == u64::MAX {
            return None;
        }
        let ca = self.side_len(block[0]);
        let cb = self.side_len(block[1]);
        let off = off as usize;
        Some(if side == 0 { off..off + ca } else { off + ca..off + ca + cb })
    }
    /// The position of element `e`'s part among the parts of side node `a` of `tree` (`e` under
    /// `a`).
    #[inline]
    pub fn part_index(&self, tree: &Tree, a: u32, e: usize) -> usize {
        let d = self.depth as usize + 1;
        let (mut x, mut idx) = (a as usize, 0usize);
        for k in (1..d).rev() {
            let [c0, c1] = tree.child[x];
            if c0 == NONE {
                break;
            }
            if self.rank[e] < self.ranges[c1 as usize].0 {
                x = c0 as usize;
            } else {
                idx += self.parts[c0 as usize * d + k - 1] as usize;
                x = c1 as usize;
            }
        }
        idx
    }
    /// The position of part node `p` among the parts of its ancestor `a` ([`Members::part_index`]
    /// of any element under `p`), found from `p` up: the few nodes between them, none of the
    /// per-element arrays (the estimate asks this once per row and part its rays land on).
    #[inline]
    pub fn part_position(&self, tree: &Tree, a: u32, p: u32) -> usize {
        let d = self.depth as usize + 1;
        // The path from p up to a (at most `depth` steps).
        let mut path = [NONE; MAX_SHARE_DEPTH as usize + 1];
        let (mut y, mut len) = (p, 0usize);
        while y != a && len < d {
            path[len] = y;
            len += 1;
            y = tree.parent[y as usize];
        }
        let mut idx = 0usize;
        for (r, &y) in path[..len].iter().rev().enumerate() {
            // y is a child of the node at relative depth r below a, whose level is depth - r.
            let [c0, c1] = tree.child[tree.parent[y as usize] as usize];
            if y == c1 {
                idx += self.parts[c0 as usize * d + self.depth as usize - r - 1] as usize;
            }
        }
        idx
    }
}

/// [`Members`] with its tree and blocks, for lookups by block number.
pub struct MemberIndex<'a> {
    /// The layout.
    pub members: Members,
    tree: &'a Tree,
    blocks: &'a [[u32; 2]],
}

impl<'a> MemberIndex<'a> {
    /// The layout of `blocks` over `tree`, parts `depth` levels down.
    pub fn new(tree: &'a Tree, blocks: &'a [[u32; 2]], depth: u32) -> Self {
        MemberIndex::with(Members::new(tree, blocks, depth), tree, blocks)
    }
    /// `members`, the layout of `blocks` over `tree` (built by [`Members::new`] with them), for
    /// lookups.
    pub fn with(members: Members, tree: &'a Tree, blocks: &'a [[u32; 2]]) -> Self {
        debug_assert_eq!(members.offset.len(), blocks.len(), "a layout of other blocks");
        MemberIndex { members, tree, blocks }
    }
    /// Entries E.
    pub fn entries(&self) -> usize {
        self.members.entries()
    }
    /// The entry of element `e`'s part on `side` of block `k` (`None` for a near block).
    #[inline]
    pub fn entry(&self, k: u32, side: u32, e: usize) -> Option<usize> {
        let r = self.side(k as usize, side as usize)?;
        let node = self.blocks[k as usize][side as usize];
        Some(r.start + self.members.part_index(self.tree, node, e))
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

/// `(G 1)_i` of blocks with exchange areas `g`, far-block shares `share` (f64 [E]) in the parts
/// of `members` (the layout of `blocks` over `tree`), elements of weights `weight`: near blocks
/// add `G_ab` to both sides (once to a self pair), a far block `G_ab s_p w_i / W_p` to each
/// element `i` of each part `p`. Borrows all of them (no copy of the blocks and shares, which
/// are gigabytes at 10^5 elements).
pub fn row_sums(tree: &Tree, blocks: &[[u32; 2]], g: &[f64], share: &[f64], weight: &[f64], members: &Members) -> Result<Vec<f64>, String> {
    check_weights(tree, weight)?;
    check_values(blocks, g, share, members)?;
    let node_weight = tree.sums(|e| weight[e]);
    let view = BlockView { tree, blocks, g, share, members, weight, node_weight: &node_weight };
    let mut rs = vec![0.0; weight.len()];
    view.apply(&vec![1.0; weight.len()], &mut rs);
    Ok(rs)
}

/// One weight per element of `tree`.
fn check_weights(tree: &Tree, weight: &[f64]) -> Result<(), String> {
    if weight.len() != tree.leaf.len() {
        return Err(format!("{} weights for {} elements", weight.len(), tree.leaf.len()));
    }
    Ok(())
}

/// `members` laid out for `blocks`, one exchange area per block and one share per part.
fn check_values(blocks: &[[u32; 2]], g: &[f64], share: &[f64], members: &Members) -> Result<(), String> {
    if members.offset.len() != blocks.len() {
        return Err(format!("a member layout of {} blocks for {}", members.offset.len(), blocks.len()));
    }
    if g.len() != blocks.len() || share.len() != members.entries() {
        return Err(format!("{} exchange areas for {} blocks, {} shares for {} far-block parts", g.len(), blocks.len(), share.len(), members.entries()));
    }
    Ok(())
}

/// What [`BlockOperator::apply`] reads, borrowed (also by [`row_sums`]).
struct BlockView<'a> {
    tree: &'a Tree,
    blocks: &'a [[u32; 2]],
    g: &'a [f64],
    share: &'a [f64],
    members: &'a Members,
    weight: &'a [f64],
    node_weight: &'a [f64],
}

/// The operator `x -> G x` of one matrix's blocks.
///
/// A near block (two leaves) is one pair: `G_ij = G_ab`. A far block is **rank one**, in parts
/// ([`Members`]): `G_ij = G_ab s_p (w_i / W_p) t_q (w_j / W_q)` for `i` in part `p` of `a` and
/// `j` in part `q` of `b`, with `s` the parts' shares of `a`'s exchange with `b` (summing to 1;
/// estimated from the parts' own rays and the rays of `b` landing on them) and `t` those of
/// `b`'s parts; the block stays symmetric. One product costs the near blocks, the far blocks'
/// parts, and two passes over the tree (the parts' weighted means of `x` up, what they receive
/// down): O(near blocks + far-block parts + nodes).
#[derive(Clone, Debug)]
pub struct BlockOperator {
    /// The tree.
    pub tree: Tree,
    /// The blocks.
    pub blocks: Vec<[u32; 2]>,
    /// Per block, its exchange area `G_ab` (m^2).
    pub g: Vec<f64>,
    /// The far blocks' part shares (f64 [E], [`Members`]).
    pub share: Vec<f64>,
    /// The layout of `share`.
    pub members: Members,
    /// Per element, its weight (m^2).
    pub weight: Vec<f64>,
    /// Per node, the weight of its elements (m^2).
    pub node_weight: Vec<f64>,
    /// Per element, `(G 1)_i` (self term included).
    pub row_sum: Vec<f64>,
    /// Per element, the self term `G_ii` (its leaf's self block, 0 when it has none).
    pub self_term: Vec<f64>,
}

impl BlockOperator {
    /// The operator of `blocks` with exchange areas `g` and far-block shares `share` in parts
    /// `depth` levels down over `tree`, for elements of weights `weight`. Refuses arrays of the
    /// wrong length and a depth above [`MAX_SHARE_DEPTH`].
    pub fn new(tree: Tree, blocks: Vec<[u32; 2]>, g: Vec<f64>, share: Vec<f64>, weight: Vec<f64>, depth: u32) -> Result<BlockOperator, String> {
        if depth > MAX_SHARE_DEPTH {
            return Err(format!("share depth {depth} is above {MAX_SHARE_DEPTH}"));
        }
        check_weights(&tree, &weight)?;
        let members = Members::new(&tree, &blocks, depth);
        check_values(&blocks, &g, &share, &members)?;
        let mut self_term = vec![0.0; weight.len()];
        for (l, &[a, b]) in blocks.iter().enumerate() {
            if a == b {
                self_term[tree.element[a as usize] as usize] = g[l];
            }
        }
        let node_weight = tree.sums(|e| weight[e]);
        let mut op = BlockOperator { tree, blocks, g, share, members, weight, node_weight, row_sum: vec![], self_term };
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
        let view = BlockView { tree: &self.tree, blocks: &self.blocks, g: &self.g, share: &self.share, members: &self.members, weight: &self.weight, node_weight: &self.node_weight };
        view.apply(x, y);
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

impl BlockView<'_> {
    /// `y = G x` over all elements.
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        let n = self.weight.len();
        let t = self.tree;
        let wn = self.node_weight;
        // Up: every node's weighted mean of x, `sum w x / W`.
        let mut mean = t.sums(|e| self.weight[e] * x[e]);
        for (v, &w) in mean.iter_mut().zip(wn) {
            *v = if w > 0.0 { *v / w } else { 0.0 };
        }
        // Far blocks: what each part receives (per unit of its weight); near blocks directly.
        let mut recv = vec![0.0; t.len()];
        for v in y.iter_mut().take(n) {
            *v = 0.0;
        }
        let part = &self.members.part;
        for (k, &[a, b]) in self.blocks.iter().enumerate() {
            let g = self.g[k];
            let Some((ra, rb)) = self.members.side_of(k, 0, [a, b]).zip(self.members.side_of(k, 1, [a, b])) else {
                let (i, j) = (t.element[a as usize] as usize, t.element[b as usize] as usize);
                if a == b {
                    y[i] += g * x[i];
                } else {
                    y[i] += g * x[j];
                    y[j] += g * x[i];
                }
                continue;
            };
            let xa: f64 = ra.clone().map(|q| self.share[q] * mean[part[q] as usize]).sum();
            let xb: f64 = rb.clone().map(|q| self.share[q] * mean[part[q] as usize]).sum();
            for q in ra {
                recv[part[q] as usize] += g * self.share[q] * xb;
            }
            for q in rb {
                recv[part[q] as usize] += g * self.share[q] * xa;
            }
        }
        // Down: each element gets its parts' receipts split by weight, `w_i / W_p`.
        for a in 0..t.len() {
            let w = wn[a];
            recv[a] = if w > 0.0 { recv[a] / w } else { 0.0 };
            let up = t.parent[a];
            if up != NONE {
                recv[a] += recv[up as usize];
            }
            if t.child[a][0] == NONE {
                let e = t.element[a] as usize;
                y[e] += self.weight[e] * recv[a];
            }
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
        assert_eq!(Members::new(&t, &[], SHARE_DEPTH).order, vec![0, 1, 2, 3]);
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

    /// The operator equals the dense matrix it stands for: `(W_i/W_a)(W_j/W_b) G_ab`, with
    /// one part per side (depth 0), one per child (1) and one per element (the deepest, below the
    /// leaves).
    #[test]
    fn operator_is_the_dense_matrix_of_its_blocks() {
        let blocks = vec![[2, 2], [3, 3], [5, 5], [6, 6], [2, 3], [5, 6], [1, 4]];
        let g = vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 2.0];
        let w = vec![1.0, 3.0, 2.0, 2.0];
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
        // The far block (1, 4) shares by weight: W_i / W_a per element, or 1 per side's one part.
        for (depth, share) in [(MAX_SHARE_DEPTH, vec![0.25, 0.75, 0.5, 0.5]), (0, vec![1.0, 1.0]), (1, vec![0.25, 0.75, 0.5, 0.5])] {
            assert!(BlockOperator::new(four(), blocks.clone(), g.clone(), share.clone(), w.clone(), MAX_SHARE_DEPTH + 1).is_err());
            let op = BlockOperator::new(four(), blocks.clone(), g.clone(), share, w.clone(), depth).unwrap();
            assert_eq!(op.members.entries(), if depth == 0 { 2 } else { 4 });
            let x = [1.0, -2.0, 0.5, 3.0];
            let mut y = vec![0.0; 4];
            op.apply(&x, &mut y);
            let mut yd = vec![0.0; 4];
            op.apply_diff(&x, &mut yd);
            for i in 0..4 {
                let want: f64 = (0..4).map(|j| dense[i][j] * x[j]).sum();
                let want_d: f64 = (0..4).map(|j| dense[i][j] * (x[i] - x[j])).sum();
                let rs: f64 = dense[i].iter().sum();
                assert!((y[i] - want).abs() < 1e-14, "depth {depth}, {i}: {} {want}", y[i]);
                assert!((yd[i] - want_d).abs() < 1e-14, "depth {depth}, {i}: {} {want_d}", yd[i]);
                assert!((op.row_sum[i] - rs).abs() < 1e-14);
            }
            assert_eq!(op.self_term, vec![0.1, 0.2, 0.3, 0.4]);
            let rs = row_sums(&op.tree, &op.blocks, &op.g, &op.share, &op.weight, &op.members).unwrap();
            assert!(rs.iter().zip(&op.row_sum).all(|(a, b)| (a - b).abs() < 1e-14));
            // Arrays of the wrong length, or the layout of other blocks, are refused.
            assert!(row_sums(&op.tree, &op.blocks, &op.g[1..], &op.share, &op.weight, &op.members).is_err());
            assert!(row_sums(&op.tree, &op.blocks, &op.g, &op.share[1..], &op.weight, &op.members).is_err());
            assert!(row_sums(&op.tree, &op.blocks, &op.g, &op.share, &op.weight[1..], &op.members).is_err());
            assert!(row_sums(&op.tree, &op.blocks[1..], &op.g[1..], &op.share, &op.weight, &op.members).is_err());
            // A uniform x gives an exactly zero difference form.
            op.apply_diff(&[7.25; 4], &mut yd);
            assert!(yd.iter().all(|&v| v.abs() < 1e-14), "{yd:?}");
        }
    }

    /// Parts: a side's nodes `depth` levels down in preorder, each element found in its part.
    #[test]
    fn parts_of_a_side() {
        let t = four();
        for (depth, want) in [(0u32, vec![0u32]), (1, vec![1, 4]), (2, vec![2, 3, 5, 6]), (7, vec![2, 3, 5, 6])] {
            let m = MemberIndex::new(&t, &[[1, 4]], depth);
            let mut root = vec![];
            m.push_parts(&t, 0, &mut root, &mut vec![]);
            assert_eq!(root, want, "depth {depth}");
            // The count without the layout: a near block has none, a far one both sides' parts.
            for blocks in [vec![[1, 4]], vec![[1, 4], [2, 4], [2, 3], [2, 2]]] {
                assert_eq!(Members::entries_for(&t, &blocks, depth), Members::new(&t, &blocks, depth).entries() as u64, "depth {depth}");
            }
            for e in 0..4 {
                let side = (e >= 2) as u32;
                let x = m.entry(0, side, e).unwrap();
                let p = m.part[x] as usize;
                let (f, c) = m.ranges[p];
                assert!(f <= m.rank[e] && m.rank[e] < f + c, "depth {depth}: element {e} not in its part {p}");
                let side_node = [1u32, 4][side as usize];
                assert_eq!(m.part_position(&t, side_node, p as u32), m.part_index(&t, side_node, e), "depth {depth}: element {e}'s part {p}");
            }
        }
    }
}
