//! "Is this artifact already current?" — the check behind every stage's skip.

use crate::container::{Artifact, Kind};
use crate::hash::InputHash;
use std::path::Path;

/// True when `path` is a valid artifact of `kind` made from inputs hashing to `hash` (and its
/// report exists). A stage that finds its output current does no work; it refreshes the file's
/// time so that Make takes it as fresh.
///
/// A file whose data does not match its CRC is not current (it is made again), unless the CRC
/// check is off ([`crate::container::set_verify_on_open`]).
///
/// A file in an unreleased earlier layout of its kind, which the kind's reader refuses, is not
/// current either.
pub fn is_current(path: &Path, kind: Kind, hash: &InputHash) -> bool {
    let Ok(a) = Artifact::open_current(path, kind, hash) else { return false };
    let old = match kind {
        Kind::Elements => crate::elements::old_layout(&a.meta().info),
        Kind::Factors => crate::factors::old_layout(&a.meta().info),
        Kind::Solution | Kind::Bake => None,
    };
    old.is_none() && (!crate::container::verify_on_open() || a.verify().is_ok()) && crate::report::report_path(path).exists()
}
