//! `zonal-mc`: an unbiased Monte Carlo volumetric path tracer over the same patches the zonal
//! pipeline uses and the scene's media at their own resolution ([`zonal_media::FineMedium`]), so
//! that comparing the two measures the zonal method's discretisation and estimation error, zone
//! averaging included. [`World::new`] traces the elements' own zones instead (`FineMedium::from_zones`).
//!
//! Overview of types:
//! - [`World`]: the elements, a BVH over the patches ([`zonal_trace::Tracer`]), the medium and
//!   the band groups; [`World::radiance`] is one path sample, [`World::patch_radiosity`] and
//!   [`World::zone_radiosity`] are one sample of an element's radiosity. The module [`world`]
//!   states the estimators (regular tracking, collision estimator, next-event estimation, Russian
//!   roulette).
//! - [`render`]: images with per-pixel standard errors, element radiosity estimates, in parallel.
//!   The camera (docs/scenes.md's exact film-to-ray mapping) and the EXR layout are zonal-render's
//!   too, from zonal-image ([`zonal_image::camera::PinholeCamera`],
//!   [`zonal_image::files::exr_bytes`]): one piece of code for both, so that the images compare
//!   pixel for pixel.
//! - [`closed`]: closed-form answers (van de Hulst's slab, `1 - 2 E3(tau)`, emitting paths).
//! - [`stage`]: the `zonal-reference` tool's work (views, EXR files, radiosity JSON, report).
//! - [`rng::Rng`]: seeded, per-sample streams: results are deterministic for a seed.
//!
//! Useful for: reference images and radiosities, the exact-solution tests, the convergence study.
//! Not useful for: production rendering (it is slow by design: no denoising, no caching).
#![deny(missing_docs)]

pub mod closed;
pub mod render;
pub mod rng;
pub mod sampling;
pub mod stage;
pub mod world;

pub use world::{BandGroup, Collision, Spec, Start, World, MAX_GROUP};
