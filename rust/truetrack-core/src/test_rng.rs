//! A small deterministic generator for the unit tests' sweeps (xorshift64):
//! the same numbers in every run, no dependency.

/// Uniform numbers in `[0, 1)` from a seed.
pub(crate) struct XorShift(pub(crate) u64);

impl XorShift {
    /// The next number, in `[0, 1)`.
    pub(crate) fn unit(&mut self) -> f64 {
        let u = &mut self.0;
        *u ^= *u << 13;
        *u ^= *u >> 7;
        *u ^= *u << 17;
        (*u >> 11) as f64 / (1u64 << 53) as f64
    }
}
