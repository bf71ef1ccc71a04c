//! The step benchmark's inputs, shared by `benches/step.rs` and the
//! `profile_step` and `stage_costs` examples, so that their figures are of
//! the same work: 4096 attitudes along slow sinusoids (±0.1 rad roll, ±0.08
//! pitch, ±0.12 rocker), stepped at 20 Hz and 0.13 m/s.

use truetrack_core::Sample;

/// The attitudes (roll, pitch, rocker), rad, made before timing.
pub fn attitudes() -> Vec<(f64, f64, f64)> {
    (0..4096)
        .map(|k| {
            let x = k as f64 * 0.003;
            (0.1 * x.sin(), 0.08 * x.cos(), 0.12 * (1.3 * x).sin())
        })
        .collect()
}

/// Step `k`'s sample.
#[inline]
pub fn sample(attitudes: &[(f64, f64, f64)], k: i64) -> Sample {
    let (roll, pitch, rocker) = attitudes[(k as usize) & 4095];
    Sample {
        utime: k * 50_000,
        roll,
        pitch,
        rocker,
        forward: 0.13,
        yaw_rate: 0.0,
        yaw: None,
    }
}
