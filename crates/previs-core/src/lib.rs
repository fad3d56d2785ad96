//! previs-core: the atomic model of Rönkkö's "Previsualization in robotics: an atomic approach".
//!
//! Atoms are unit balls of unit mass with a position and a velocity. Each round every atom sums the
//! impulses on it — damping, bonds, collisions, gravity and the caller's — from the state of that
//! round, then `v += j; c += tau v`. A [`Model`] is the immutable description (built and validated
//! from a [`ModelSpec`]); a [`World`] holds the state and computes rounds, in parallel and
//! deterministically. Nothing here knows of Python, files or rendering.

// Index loops over atoms read more like the paper than iterator chains.
#![allow(clippy::needless_range_loop)]

#[macro_use]
pub mod cpu;

pub mod cells;
pub mod diagnostics;
pub mod error;
pub mod forces;
pub mod friction;
pub mod model;
pub mod neighbours;
mod spans;
pub mod stability;
pub mod threads;
#[cfg(feature = "workloads")]
pub mod workloads;
pub mod world;

pub use cpu::{simd_build, Build};
pub use diagnostics::{momentum, Energy};
pub use error::{ModelError, RunError};
pub use forces::Vec3;
pub use model::{Model, ModelSpec};
pub use neighbours::Neighbours;
pub use stability::Stability;
pub use world::{default_threads, Profile, World};

/// Helpers shared by the unit tests.
#[cfg(test)]
pub(crate) mod testing {
    /// The states of a linear congruential generator from `seed` (Knuth's MMIX constants): the
    /// tests need reproducible numbers, not a crate.
    pub(crate) fn lcg(seed: u64) -> impl FnMut() -> u64 {
        let mut s = seed;
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            s
        }
    }

    /// Numbers in [0, 1) from `seed`: the top 53 bits of [`lcg`]'s states.
    pub(crate) fn uniform(seed: u64) -> impl FnMut() -> f64 {
        let mut g = lcg(seed);
        move || (g() >> 11) as f64 / (1u64 << 53) as f64
    }
}
