//! End-to-end tests: the real tools on real scenes, in fresh directories.

mod fixtures;
mod util;

mod accuracy;
mod blender;
mod compare;
mod farm;
mod formats;
mod limits;
mod render;
mod scenes;
mod smoke;
mod slab;
mod formfactors;
mod hierarchy;
mod fuzz;
mod pipeline;
mod refine;
mod reliability;
mod solve;
mod study;
mod voxelize;
