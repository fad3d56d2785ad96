//! The CPU builds of the round and the list search, chosen here and nowhere else: [`Build`]
//! detects what the CPU has, and `cpu_builds!` compiles a function once for each build and
//! enters the one a [`Build`] names.
//!
//! Every build fuses the same multiply-adds of the pair terms (`forces::length2`,
//! `forces::add_term`: `f64::mul_add` in the portable build, `_mm256_fmadd_pd` in the others) and
//! no other, so all three give the same bits.

/// A build of the round and the list search, in order of width.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Build {
    /// No instruction set beyond the target's baseline.
    Portable,
    /// AVX2 and FMA: four atoms of a round a step, eight candidates of a list search.
    Avx2,
    /// AVX2 and FMA with AVX-512 F and VL, POPCNT and BMI2: the same 256-bit round with 32 vector
    /// registers, sixteen candidates of a list search a step.
    Avx512,
}

impl Build {
    /// The widest build this CPU runs.
    pub fn detected() -> Build {
        match (has_avx2(), has_avx512()) {
            (true, true) => Build::Avx512,
            (true, false) => Build::Avx2,
            _ => Build::Portable,
        }
    }

    /// The build to run where the caller allows the SIMD builds (`simd`) and of those the
    /// AVX-512 one (`wide`): the widest allowed that the CPU has.
    pub fn allowed(simd: bool, wide: bool) -> Build {
        let asked = match (simd, wide) {
            (false, _) => Build::Portable,
            (true, false) => Build::Avx2,
            (true, true) => Build::Avx512,
        };
        asked.min(Build::detected())
    }

    /// `"portable"`, `"avx2"` or `"avx512"`.
    pub fn name(self) -> &'static str {
        match self {
            Build::Portable => "portable",
            Build::Avx2 => "avx2",
            Build::Avx512 => "avx512",
        }
    }
}

/// The build of the round and the list search that worlds run on this CPU (unless told
/// otherwise): `"avx512"`, `"avx2"` or `"portable"` ([`Build::detected`]). Timings from
/// different builds are not comparable.
pub fn simd_build() -> &'static str {
    Build::detected().name()
}

/// Does the CPU have AVX2 and FMA?
pub(crate) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Does the CPU have AVX-512 F and VL, POPCNT and BMI2?
pub(crate) fn has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512vl")
            && std::is_x86_feature_detected!("popcnt")
            && std::is_x86_feature_detected!("bmi2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `$vis fn $name(build, args..) -> $ret`: `$body::<K>(args..)` compiled three times, portable,
/// for AVX2 and FMA, and for those with AVX-512 F/VL, POPCNT and BMI2, and the one `build` names
/// entered, with the body's const parameter `K` given for each build (or its const parameters,
/// as `body::<[K1, K2], [..], [..]>`). A [`Build`] other than `Portable` comes only from
/// [`Build::detected`] or [`Build::allowed`], so only where the CPU has its instruction sets. The
/// bodies are `#[inline(always)]` generic functions, so each build compiles them, and the
/// intrinsics they inline, for its own set.
macro_rules! cpu_builds {
    (
        $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty =
            $body:ident::<$portable:literal, $avx2:literal, $avx512:literal>
    ) => {
        cpu_builds!($vis fn $name($($arg: $ty),*) -> $ret = $body::<[$portable], [$avx2], [$avx512]>);
    };
    (
        $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty =
            $body:ident::<[$($portable:literal),+], [$($avx2:literal),+], [$($avx512:literal),+]>
    ) => {
        #[allow(clippy::too_many_arguments)]
        $vis fn $name(build: $crate::cpu::Build, $($arg: $ty),*) -> $ret {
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
                match build {
                    // SAFETY: a `Build` names only instruction sets the CPU has (see `Build`).
                    $crate::cpu::Build::Avx2 => return unsafe { avx2($($arg),*) },
                    $crate::cpu::Build::Avx512 => return unsafe { avx512($($arg),*) },
                    $crate::cpu::Build::Portable => {}
                }
            }
            let _ = build;
            $body::<$($portable),+>($($arg),*)
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allowed_builds_stop_at_what_is_asked_and_what_the_cpu_has() {
        let most = Build::detected();
        assert_eq!(Build::allowed(false, true), Build::Portable);
        assert_eq!(Build::allowed(true, false), Build::Avx2.min(most));
        assert_eq!(Build::allowed(true, true), most);
        assert_eq!(simd_build(), most.name());
    }
}
