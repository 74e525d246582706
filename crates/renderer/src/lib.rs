//! `zonal-renderer`: pictures from one solve, for any number of cameras and camera paths
//! (`docs/model.md` section 4, seed eq. 13 and 33).
//!
//! Overview of types:
//! - [`Renderer`]: everything frame-independent, built once per run (the BVH over the patches and
//!   the radiosity [`Field`]); [`Renderer::render`] turns a [`zonal_scene::Camera`] into a
//!   [`Frame`] of linear radiance, rows in parallel (rayon).
//! - [`Field`]: the radiosity shown, `flat` (per patch, per zone) or `smooth` (patch-vertex and
//!   zone-corner means, interpolated; linear along the ray inside a zone).
//! - [`integrate`]: the closed-form segment integrals (constant and linear B), stable for every
//!   optical thickness.
//! - The [`Frame`], the camera ([`camera::PinholeCamera`], the exact model of `docs/scenes.md`)
//!   and the image files (EXR, PNG, `schemas/images.md`) are zonal-image's, shared with the
//!   Monte Carlo reference.
//! - [`stage`]: the `zonal-render` stage: inputs, input hash, skip, image files, report
//!   (`schemas/render-report.md`).
//! - [`synthetic`]: hand-built element sets for tests and benchmarks.
//!
//! Useful for: viewing a solve from anywhere, any number of times, without recomputing it.
//! Not useful for: light transport — the renderer shows radiosities, it computes none
//! (no reflection of the camera ray, no environment).
//!
//! **Architecture Invariant:** rendering never changes a radiosity: what a pixel shows is fixed
//! by the solve and the interpolation mode.
#![deny(missing_docs)]

pub mod bake;
pub mod camera;
pub mod field;
pub mod hybrid;
pub mod integrate;
pub mod refine;
pub mod render;
pub mod stage;
pub mod synthetic;

pub use field::Field;
pub use render::{Frame, Rendered, Renderer, Sampling};
pub use stage::{run_stage, RenderArgs, RenderSummary};

use std::path::PathBuf;

/// Why rendering failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// The inputs disagree or are out of range; the message names the file, the field and the fix.
    #[error("{0}")]
    Input(String),
    /// The scene or camera path file.
    #[error(transparent)]
    Scene(#[from] zonal_scene::SceneError),
    /// An artifact could not be read.
    #[error(transparent)]
    Format(#[from] zonal_format::FormatError),
    /// A file could not be written or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// An image could not be encoded or written.
    #[error(transparent)]
    Image(#[from] zonal_image::ImageError),
}
