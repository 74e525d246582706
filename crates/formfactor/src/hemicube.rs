//! The `hemicube` estimator: not written yet (issue #4). [`estimate`] is never reached:
//! [`crate::compute`] refuses the method with an error that says so.
use crate::{RawRows, Settings, Stats};
use std::ops::Range;
use zonal_core::Elements;

/// True when this build has the hemi-cube estimator.
pub const AVAILABLE: bool = false;

pub(crate) fn estimate(e: &Elements, st: &Settings, rows: Range<usize>, progress: &(dyn Fn(u64) + Sync)) -> (RawRows, Stats) {
    // Unreachable: compute() checks AVAILABLE first. Returning the rays estimate would be a stub
    // that pretends; panicking names the gap.
    let _ = (e, st, rows, progress);
    panic!("the hemicube estimator is not built yet (issue #4)")
}
