//! The seed protocol. Every default in `truetrack_core::ControllerConfig`
//! was chosen on runs whose seeds lie in [`TUNING`] (the demo's first ten
//! and the sweeps' 100-139 among them); the figures the demo, the README
//! and the tests report are means over [`EVALUATION`], which no default was
//! chosen on. A parameter study belongs on the tuning set, and a change
//! that moves a default should be judged again on the evaluation set.

use std::ops::Range;

/// Seeds for choosing parameters.
pub const TUNING: Range<u64> = 0..1000;

/// Seeds for reporting and gating: 200 runs, disjoint from [`TUNING`].
pub const EVALUATION: Range<u64> = 1_000_000..1_000_200;

/// The first `n` evaluation seeds (all of them if `n` is larger).
pub fn evaluation(n: u64) -> Range<u64> {
    EVALUATION.start..EVALUATION.end.min(EVALUATION.start + n)
}

/// Mean and spread of a figure over seeds.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Spread {
    /// Number of runs.
    pub n: u64,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation of one run.
    pub sd: f64,
}

impl Spread {
    /// Of `values`.
    pub fn of(values: &[f64]) -> Spread {
        let n = values.len();
        if n == 0 {
            return Spread::default();
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let sd = if n > 1 {
            let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
            (ss / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        Spread {
            n: n as u64,
            mean,
            sd,
        }
    }

    /// Standard error of the mean.
    pub fn standard_error(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sd / (self.n as f64).sqrt()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sets_are_disjoint_and_the_spread_is_the_sample_spread() {
        const { assert!(TUNING.end <= EVALUATION.start) };
        assert_eq!(evaluation(10), 1_000_000..1_000_010);
        assert_eq!(evaluation(1000), EVALUATION);
        let s = Spread::of(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(s.n, 4);
        assert!((s.mean - 2.5).abs() < 1e-15);
        assert!((s.sd - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert!((s.standard_error() - s.sd / 2.0).abs() < 1e-15);
    }
}
