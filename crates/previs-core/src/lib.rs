//! previs-core: the atomic model of Rönkkö's "Previsualization in robotics: an atomic approach".
//!
//! Atoms are unit balls of unit mass with a position and a velocity. Each round every atom sums the
//! impulses on it — damping, bonds, collisions, gravity and the caller's — from the state of that
//! round, then `v += j; c += tau v`. A [`Model`] is the immutable description (built and validated
//! from a [`ModelSpec`]); a [`World`] holds the state and computes rounds, in parallel and
//! deterministically. Nothing here knows of Python, files or rendering.

// Index loops over atoms read more like the paper than iterator chains.
#![allow(clippy::needless_range_loop)]

/// `fn $name(simd, wide, args..) -> $ret`: `$body::<K>(args..)` compiled three times and picked at
/// run time, portable, for AVX2 (`simd`), or for AVX2 with AVX-512 F/VL, POPCNT and BMI2 (`simd`
/// and `wide`), with the body's const parameter `K` given for each build (or its const
/// parameters, as `body::<[K1, K2], [..], [..]>`). The flags are only ever set where the CPU has
/// those instruction sets (`World::set_simd`, `set_wide`; the AVX2 build also needs FMA). Every
/// build fuses the same multiply-adds of the pair terms (`forces::length2`, `forces::add_term`:
/// `f64::mul_add` in the portable build, `_mm256_fmadd_pd` in the others) and no other, so all
/// three give the same bits. The bodies are `#[inline(always)]` generic
/// functions, so each build compiles them, and the intrinsics they inline, for its own set.
macro_rules! cpu_builds {
    (
        fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty =
            $body:ident::<$portable:literal, $avx2:literal, $avx512:literal>
    ) => {
        cpu_builds!(fn $name($($arg: $ty),*) -> $ret = $body::<[$portable], [$avx2], [$avx512]>);
    };
    (
        fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty =
            $body:ident::<[$($portable:literal),+], [$($avx2:literal),+], [$($avx512:literal),+]>
    ) => {
        #[allow(clippy::too_many_arguments)]
        fn $name(simd: bool, wide: bool, $($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx2($($arg: $ty),*) -> $ret {
                    $body::<$($avx2),+>($($arg),*)
                }
                #[target_feature(enable = "avx2,fma,avx512f,avx512vl,popcnt,bmi2")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx512($($arg: $ty),*) -> $ret {
                    $body::<$($avx512),+>($($arg),*)
                }
                if simd {
                    // SAFETY: `simd` is only set where the CPU has AVX2, `wide` only where it also
                    // has AVX-512 F and VL, POPCNT and BMI2.
                    return unsafe { if wide { avx512($($arg),*) } else { avx2($($arg),*) } };
                }
            }
            let _ = (simd, wide);
            $body::<$($portable),+>($($arg),*)
        }
    };
}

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
pub mod world;

pub use diagnostics::{momentum, Energy};
pub use error::{ModelError, RunError};
pub use forces::Vec3;
pub use model::{Model, ModelSpec};
pub use neighbours::Neighbours;
pub use stability::Stability;
pub use world::{default_threads, simd_build, Profile, World};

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
