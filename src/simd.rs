//! The CPU's vector instruction level, detected once: which compiled variant of a hot loop
//! (the triangular solves, the nearest-neighbour kernels) runs.

/// The widest level with FMA that this CPU runs.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(crate) enum Simd {
    /// AVX-512F with FMA.
    Avx512,
    /// AVX2 with FMA.
    Avx2,
    /// Neither (or not x86-64).
    Baseline,
}

/// This CPU's level.
pub(crate) fn detected() -> Simd {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static DETECTED: OnceLock<Simd> = OnceLock::new();
        *DETECTED.get_or_init(|| {
            let fma = std::arch::is_x86_feature_detected!("fma");
            if fma && std::arch::is_x86_feature_detected!("avx512f") {
                Simd::Avx512
            } else if fma && std::arch::is_x86_feature_detected!("avx2") {
                Simd::Avx2
            } else {
                Simd::Baseline
            }
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    Simd::Baseline
}

/// The level's name, for the machine descriptions of figures: "AVX-512", "AVX2" (both with
/// FMA) or "baseline".
pub(crate) fn name() -> &'static str {
    match detected() {
        Simd::Avx512 => "AVX-512",
        Simd::Avx2 => "AVX2",
        Simd::Baseline => "baseline",
    }
}
