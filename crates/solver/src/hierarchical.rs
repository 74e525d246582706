//! The block operator of hierarchical factors, checked: the tree and the blocks from the file's
//! one decoder ([`Factors::hier_tree`]), the partition of the element pairs, a complete file (not
//! a shard), finite non-negative values; zonal-solve and the fuzzer's factors target both build it
//! here.

use crate::SolveError;
use std::path::Path;
use zonal_core::hierarchy::{check_blocks, BlockOperator};
use zonal_format::factors::Factors;

/// The block operator of matrix `m` of hierarchical factors (`None` for dense ones): the tree
/// and the blocks checked, the blocks' exchange areas from their integer sums.
pub fn block_operator(path: &Path, factors: &Factors, m: usize) -> Result<Option<BlockOperator>, SolveError> {
    let bad = |what: String| SolveError::Factors(format!("{}: {what}", path.display()));
    let Some(d) = factors.hier_data(m) else { return Ok(None) };
    let Some(h) = factors.hier_tree() else { return Ok(None) };
    let h = h.map_err(|w| bad(format!("the cluster tree is corrupt: {w}; re-run zonal-formfactors")))?;
    check_blocks(&h.tree, &h.blocks, false).map_err(|w| bad(format!("the blocks are corrupt: {w}; re-run zonal-formfactors")))?;
    if !d.complete {
        return Err(bad("holds only some rows' deposits (a shard): merge the shards first with `zonal-formfactors merge`".into()));
    }
    if d.values.iter().chain(d.members).any(|v| !(v.is_finite() && *v >= 0.0)) {
        return Err(bad("a block's exchange area or a member's share is negative or not finite; re-run zonal-formfactors".into()));
    }
    let g: Vec<f64> = d.values.to_vec();
    let op = BlockOperator::new(h.tree, h.blocks, g, d.members.to_vec(), factors.weight(m).to_vec(), h.share_depth).map_err(|w| bad(format!("{w}; re-run zonal-formfactors")))?;
    Ok(Some(op))
}
