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

mod build;
mod estimate;
mod rows;
mod shares;
mod spans;
#[cfg(test)]
mod tests;

use rows::*;
use spans::*;

pub use build::{build, EMITTING_ZONES_TOLERANCE};
pub use estimate::{estimate, merge, units};
pub use rows::MAX_ELEMENTS;
pub use shares::{block_g, shares_in_place};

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
