//! `zonal-core`: the vocabulary every stage shares, with no I/O.
//!
//! Overview of types:
//! - [`Elements`]: the surface patches and volume zones of one scene, as produced by `zonal-voxelize`
//!   and stored by `zonal-format` (struct of arrays, per-band values flattened band-fastest).
//! - [`ZoneGrid`]: the regular grid the zones live on, with the 3D-DDA walk ([`ZoneGrid::walk`]) that
//!   form factors and rendering use for transmittance.
//! - [`Ray`] and the ray/triangle and ray/box helpers in [`geom`].
//!
//! **Architecture Invariant:** this crate never touches the filesystem.
#![deny(missing_docs)]

pub mod elements;
pub mod geom;
pub mod grid;
pub mod hierarchy;
pub mod memory;
pub mod sampling;
pub mod sobol;
pub mod special;

pub use elements::{group_bands, ElementRef, Elements, NO_VERTEX, VACUUM};
pub use geom::Ray;
pub use glam::{DVec3, Vec3};
pub use grid::{GridSegment, GridWalk, ZoneGrid};
