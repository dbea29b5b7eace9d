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

/// The level the hot loops run at: this CPU's, capped by the environment variable
/// `ADF_SIMD` (`avx2` or `baseline`, any case) where it is set, so that the narrower
/// variants can be measured on a wider CPU. The cap changes only the instruction width of
/// adf's own loops; faer's dense products and the memory system stay the CPU's.
pub(crate) fn detected() -> Simd {
    use std::sync::OnceLock;
    static DETECTED: OnceLock<Simd> = OnceLock::new();
    *DETECTED.get_or_init(|| {
        let cpu = cpu_level();
        match cap() {
            Some(cap) if rank(cap) < rank(cpu) => cap,
            _ => cpu,
        }
    })
}

/// The CPU's own level.
fn cpu_level() -> Simd {
    #[cfg(target_arch = "x86_64")]
    {
        let fma = std::arch::is_x86_feature_detected!("fma");
        if fma && std::arch::is_x86_feature_detected!("avx512f") {
            Simd::Avx512
        } else if fma && std::arch::is_x86_feature_detected!("avx2") {
            Simd::Avx2
        } else {
            Simd::Baseline
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    Simd::Baseline
}

/// `ADF_SIMD`'s level; a value it does not name is reported once and ignored.
fn cap() -> Option<Simd> {
    let value = std::env::var("ADF_SIMD").ok()?;
    match value.to_ascii_lowercase().as_str() {
        "avx512" | "avx-512" => Some(Simd::Avx512),
        "avx2" => Some(Simd::Avx2),
        "baseline" => Some(Simd::Baseline),
        _ => {
            eprintln!("adf: ADF_SIMD={value:?} ignored: it takes avx512, avx2 or baseline");
            None
        }
    }
}

fn rank(level: Simd) -> u8 {
    match level {
        Simd::Baseline => 0,
        Simd::Avx2 => 1,
        Simd::Avx512 => 2,
    }
}

/// The level's name, for the machine descriptions of figures: "AVX-512", "AVX2" (both with
/// FMA) or "baseline", and the CPU's own where `ADF_SIMD` capped it ("AVX2 (ADF_SIMD; the
/// CPU has AVX-512)").
pub(crate) fn name() -> &'static str {
    match (detected(), cpu_level()) {
        (Simd::Avx512, _) => "AVX-512",
        (Simd::Avx2, Simd::Avx2) => "AVX2",
        (Simd::Avx2, _) => "AVX2 (ADF_SIMD; the CPU has AVX-512)",
        (Simd::Baseline, Simd::Baseline) => "baseline",
        (Simd::Baseline, Simd::Avx2) => "baseline (ADF_SIMD; the CPU has AVX2)",
        (Simd::Baseline, Simd::Avx512) => "baseline (ADF_SIMD; the CPU has AVX-512)",
    }
}
