//! A mark on a branch that is rarely taken, for the compiler's layout and
//! inlining: a call to a function marked `#[cold]`, which the branch
//! weights follow. (`std::hint::cold_path` does the same from Rust 1.95,
//! newer than the toolchains this workspace supports.) The inliner takes
//! a call site it estimates rare under a lower threshold: without the
//! marks, the fit's AVX kernel was left out of line where the step calls
//! it every step.

/// Call on a path that is rarely taken.
#[cold]
#[inline(never)]
pub(crate) fn path() {
    // Not empty, so that the call stays (a call of an empty function is
    // removed before the branch weights are read).
    std::hint::black_box(());
}
