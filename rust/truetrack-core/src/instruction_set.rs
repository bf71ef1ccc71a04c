//! The instruction set the step runs in.
//!
//! The step's arrays are four wheels of `f64`, which is one 256-bit AVX
//! register. Built for the x86-64 baseline (SSE2, what Debian targets),
//! the compiler uses 128-bit halves; the same source compiled with AVX
//! enabled takes about 13 % fewer instructions a step (docs/benchmarks.md).
//! So the step is compiled twice, once for each, and the controller runs
//! the AVX copy where the CPU has AVX (every x86-64 since 2011, but not
//! every embedded Atom or Celeron) and the baseline copy elsewhere.
//!
//! Both copies are the same arithmetic, to the bit: Rust never fuses a
//! multiply and an add on its own, and AVX's operations round as SSE2's
//! do (a test compares the two over every variant of the step benchmark's
//! inputs). Where the compiler would still split four wheels (or a terrain
//! fit's sixteen cells) into 128-bit halves, the AVX copy runs a kernel
//! written for 256-bit registers (`avx.rs`), operation for operation its
//! portable form's, so that the bits stay the same (unit tests compare
//! each pair).

/// Which copy of the step runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InstructionSet {
    /// The x86-64 baseline (or whatever the build targets elsewhere).
    Baseline,
    /// x86-64 with AVX (256-bit vectors).
    Avx,
}

impl InstructionSet {
    /// The fastest set this CPU runs: AVX where it has it, else the
    /// baseline. (The detection is made once per process and cached.)
    pub fn detect() -> Self {
        if Self::Avx.available() {
            Self::Avx
        } else {
            Self::Baseline
        }
    }

    /// Whether this CPU runs it.
    pub fn available(self) -> bool {
        match self {
            Self::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Self::Avx => std::arch::is_x86_feature_detected!("avx"),
            #[cfg(not(target_arch = "x86_64"))]
            Self::Avx => false,
        }
    }

    /// Parse `baseline` or `avx`.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "baseline" => Some(Self::Baseline),
            "avx" => Some(Self::Avx),
            _ => None,
        }
    }

    /// Its name, as reported.
    pub fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Avx => "avx",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_baseline_is_always_there_and_detect_picks_what_runs() {
        assert!(InstructionSet::Baseline.available());
        let d = InstructionSet::detect();
        assert!(d.available());
        assert_eq!(d == InstructionSet::Avx, InstructionSet::Avx.available());
        for i in [InstructionSet::Baseline, InstructionSet::Avx] {
            assert_eq!(InstructionSet::from_name(i.name()), Some(i));
        }
        assert_eq!(InstructionSet::from_name("sse2"), None);
    }
}
