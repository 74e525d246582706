//! `zonal-format`: every byte layout zonal writes, and the only place that maps files.
//!
//! Overview of types:
//! - [`container`]: the one container all artifacts share: a fixed 128-byte header (magic, kind,
//!   version, byte-order mark, offsets, file length, input hash, CRC), a JSON metadata block listing
//!   the sections, then raw little-endian arrays each aligned to 256 bytes. `schemas/artifact.md`
//!   is the byte table.
//! - [`InputHash`] / [`Hasher`]: SHA-256 of the inputs and settings an artifact was made from; a
//!   reader that is given the hash it expects refuses a stale file.
//! - Typed artifacts on top of the container: [`elements`] (zonal-voxelize), [`factors`]
//!   (zonal-formfactors), [`solution`] (zonal-solve), [`bake`] (zonal-bake).
//! - [`report`]: the JSON report written beside every artifact; [`reports`]: its typed fields, one
//!   struct per stage, and their JSON Schemas (`schemas/reports/`).
//! - [`atomic`]: write-to-temporary-then-rename, so no stage leaves a half-written artifact; an
//!   artifact is committed (its time set) only after its report is written.
//! - [`lock`]: one writer per output (`flock` on `<output>.lock`), taken before the currency check.
//!
//! **API Boundary:** the layouts here are documented in `schemas/` and read by numpy; change them
//! only together with the format version and the schema documents.
//!
//! **Architecture Invariant:** `unsafe` (memory mapping and the cast of mapped bytes to typed slices)
//! lives only in this crate, in [`container`].
#![deny(missing_docs)]

pub mod atomic;
pub mod bake;
pub mod container;
pub mod current;
pub mod elements;
pub mod error;
pub mod factors;
pub mod hash;
pub mod hints;
pub mod lock;
pub mod report;
pub mod reports;
pub mod solution;
#[doc(hidden)]
pub mod testing;

pub use container::{set_verify_on_open, verify_on_open, Artifact, ArtifactWriter, Dtype, Kind, SectionInfo};
pub use error::{FormatError, FormatErrorKind};
pub use hash::{Hasher, InputHash};
