//! `zonal-mc`: an unbiased Monte Carlo volumetric path tracer over the same patches and the same
//! zone grid the zonal pipeline uses, so that comparing the two measures the zonal method's
//! discretisation and estimation error, not a different scene.
//!
//! Overview of types:
//! - [`World`]: the elements, a BVH over the patches ([`zonal_trace::Tracer`]) and the band
//!   groups; [`World::radiance`] is one path sample, [`World::patch_radiosity`] and
//!   [`World::zone_radiosity`] are one sample of an element's radiosity. The module [`world`]
//!   states the estimators (regular tracking, collision estimator, next-event estimation, Russian
//!   roulette).
//! - [`camera::PinholeCamera`]: SCENES.md's exact film-to-ray mapping.
//! - [`render`]: images with per-pixel standard errors, element radiosity estimates, in parallel.
//! - [`exrio`]: the EXR layout shared with zonal-render (one f32 channel per band).
//! - [`closed`]: closed-form answers (van de Hulst's slab, `1 - 2 E3(tau)`, emitting paths).
//! - [`rng::Rng`]: seeded, per-sample streams: results are deterministic for a seed.
//!
//! Useful for: reference images and radiosities, the exact-solution tests, the convergence study.
//! Not useful for: production rendering (it is slow by design: no denoising, no caching).
#![deny(missing_docs)]

pub mod camera;
pub mod closed;
pub mod exrio;
pub mod render;
pub mod rng;
pub mod sampling;
pub mod world;

pub use world::{BandGroup, Spec, Start, World, MAX_GROUP};
