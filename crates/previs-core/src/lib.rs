//! previs-core: the atomic model of Rönkkö's "Previsualization in robotics: an atomic approach".
//!
//! Atoms are unit balls of unit mass with a position and a velocity. Each round every atom sums the
//! impulses on it — damping, bonds, collisions, gravity and the caller's — from the state of that
//! round, then `v += j; c += tau v`. A [`Model`] is the immutable description (built and validated
//! from a [`ModelSpec`]); a [`World`] holds the state and computes rounds, in parallel and
//! deterministically. Nothing here knows of Python, files or rendering.

// Index loops over atoms read more like the paper than iterator chains.
#![allow(clippy::needless_range_loop)]

pub mod cells;
pub mod diagnostics;
pub mod error;
pub mod forces;
pub mod model;
pub mod neighbours;
pub mod stability;
pub mod world;

pub use diagnostics::{momentum, Energy};
pub use error::{ModelError, RunError};
pub use forces::Vec3;
pub use model::{Model, ModelSpec};
pub use neighbours::Neighbours;
pub use stability::Stability;
pub use world::{default_threads, Profile, World};
