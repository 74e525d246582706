//! The `hemicube` estimator (placeholder until written).
use crate::{RawRows, Settings, Stats};
use std::ops::Range;
use zonal_core::Elements;
pub(crate) fn estimate(e: &Elements, st: &Settings, rows: Range<usize>, progress: &(dyn Fn(u64) + Sync)) -> (RawRows, Stats) {
    let _ = (st, progress);
    unimplemented!("{} {:?}", e.element_count(), rows)
}
