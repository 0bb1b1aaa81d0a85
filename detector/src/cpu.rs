//! CPU feature levels and their run-time selection.
//!
//! The engine never branches on the CPU behind the caller's back: every kernel entry point takes a
//! [`CpuLevel`], so tests, benches and the command line can force any level the machine supports.
//! [`CpuLevel::detect`] finds the best level once; the environment variable `PLACED_CPU`
//! (`scalar`, `avx2`, `neon`) may lower it, never raise it above what the CPU has.

use std::fmt;
use std::sync::OnceLock;

/// An ordered instruction-set level. Higher levels include everything the lower ones need.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum CpuLevel {
    /// Portable Rust, no explicit SIMD: the reference every other level is tested against.
    Scalar,
    /// aarch64 Advanced SIMD (NEON), always present on aarch64.
    Neon,
    /// x86-64 AVX2 with FMA3.
    Avx2Fma,
}

impl CpuLevel {
    /// The best level this CPU supports, lowered by `PLACED_CPU` if set. Detected once per process.
    pub fn detect() -> CpuLevel {
        static LEVEL: OnceLock<CpuLevel> = OnceLock::new();
        *LEVEL.get_or_init(|| {
            let best = Self::best_supported();
            match std::env::var("PLACED_CPU") {
                Ok(s) => match CpuLevel::parse(&s) {
                    Some(req) if req <= best && req.is_supported() => req,
                    _ => best,
                },
                Err(_) => best,
            }
        })
    }

    /// The best level supported by this CPU, ignoring the environment.
    pub fn best_supported() -> CpuLevel {
        Self::all()
            .into_iter()
            .rev()
            .find(|l| l.is_supported())
            .unwrap_or(CpuLevel::Scalar)
    }

    /// Every level this build knows, lowest first.
    pub fn all() -> Vec<CpuLevel> {
        vec![CpuLevel::Scalar, CpuLevel::Neon, CpuLevel::Avx2Fma]
    }

    /// The levels this CPU supports, lowest first (always includes [`CpuLevel::Scalar`]).
    pub fn supported() -> Vec<CpuLevel> {
        Self::all()
            .into_iter()
            .filter(|l| l.is_supported())
            .collect()
    }

    /// Whether this CPU (and this build's target) can run the level.
    pub fn is_supported(self) -> bool {
        match self {
            CpuLevel::Scalar => true,
            CpuLevel::Neon => cfg!(target_arch = "aarch64"),
            CpuLevel::Avx2Fma => {
                #[cfg(target_arch = "x86_64")]
                {
                    std::arch::is_x86_feature_detected!("avx2")
                        && std::arch::is_x86_feature_detected!("fma")
                }
                #[cfg(not(target_arch = "x86_64"))]
                {
                    false
                }
            }
        }
    }

    /// Parses `scalar`, `neon` or `avx2` (also `avx2fma`), case-insensitively.
    pub fn parse(s: &str) -> Option<CpuLevel> {
        match s.trim().to_ascii_lowercase().as_str() {
            "scalar" | "rust" | "none" => Some(CpuLevel::Scalar),
            "neon" => Some(CpuLevel::Neon),
            "avx2" | "avx2fma" | "avx2+fma" => Some(CpuLevel::Avx2Fma),
            _ => None,
        }
    }
}

impl fmt::Display for CpuLevel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CpuLevel::Scalar => "scalar",
            CpuLevel::Neon => "neon",
            CpuLevel::Avx2Fma => "avx2+fma",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_always_supported_and_ordered() {
        assert!(CpuLevel::Scalar.is_supported());
        assert!(CpuLevel::supported().contains(&CpuLevel::Scalar));
        assert!(CpuLevel::Scalar < CpuLevel::Avx2Fma);
        assert!(CpuLevel::detect().is_supported());
        assert_eq!(CpuLevel::parse("AVX2"), Some(CpuLevel::Avx2Fma));
        assert_eq!(CpuLevel::parse("sse9"), None);
    }
}
