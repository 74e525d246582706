//! From the integer sums to exchange areas: each block's `G_ab` ([`block_g`]) and each far-block
//! member's share of its side ([`shares_in_place`]).

use super::*;

/// What [`block_g`] and [`shares_in_place`] weigh the two directions by, per node: its total
/// and mean weight and the weighted mean of `d` (1 for a patch, the self-absorbed fraction
/// `G_jj / w_j` of a zone).
pub(super) struct Weights {
    pub(super) node_w: Vec<f64>,
    pub(super) mean_w: Vec<f64>,
    pub(super) mean_d: Vec<f64>,
}

impl Weights {
    pub(super) fn new(h: &HierRows, tree: &Tree, blocks: &[[u32; 2]], mi: usize) -> Self {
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
