//! Prediction of the slope, against the paper's one-step delay and the
//! derivative's lag: each wheel's path slope is extrapolated along its rate
//! of change, `horizon` seconds ahead ([`crate::config::PredictionConfig`]).
//!
//! The rate of change is measured over at least `rate_span_s`: over one
//! step at 20 Hz, over several at higher rates, so that the extrapolation's
//! gain (horizon / span) does not grow with the rate and amplify the
//! step-to-step jitter of the estimate.

use crate::config::PredictionConfig;
use crate::geometry::WHEELS;

/// Entries of the slope history: 0.05 s at up to 1.2 kHz.
const SLOPE_HISTORY: usize = 64;

/// A ring of recent path slopes with their times, s.
#[derive(Debug, Clone)]
struct SlopeHistory {
    t: [f64; SLOPE_HISTORY],
    s: [[f64; WHEELS]; SLOPE_HISTORY],
    head: usize,
    len: usize,
}

impl Default for SlopeHistory {
    fn default() -> Self {
        Self {
            t: [0.0; SLOPE_HISTORY],
            s: [[0.0; WHEELS]; SLOPE_HISTORY],
            head: 0,
            len: 0,
        }
    }
}

impl SlopeHistory {
    fn clear(&mut self) {
        self.len = 0;
    }

    fn push(&mut self, t: f64, s: [f64; WHEELS]) {
        self.t[self.head] = t;
        self.s[self.head] = s;
        self.head = (self.head + 1) % SLOPE_HISTORY;
        self.len = (self.len + 1).min(SLOPE_HISTORY);
    }

    /// The newest entry at least `span` seconds before `t` (the oldest one
    /// if none is that old), if any is older than `t`.
    fn at_least(&self, t: f64, span: f64) -> Option<(f64, [f64; WHEELS])> {
        let mut found = None;
        for k in 1..=self.len {
            let i = (self.head + SLOPE_HISTORY - k) % SLOPE_HISTORY;
            if self.t[i] < t {
                found = Some((self.t[i], self.s[i]));
                if t - self.t[i] >= span * (1.0 - 1e-3) {
                    break;
                }
            }
        }
        found
    }
}

/// The prediction's state.
#[derive(Debug, Clone, Default)]
pub struct Prediction {
    history: SlopeHistory,
}

impl Prediction {
    /// Forget the history.
    pub fn reset(&mut self) {
        self.history.clear();
    }

    /// The slopes `s` (dz/dx) at time `t` (s), extrapolated by `cfg`; `s`
    /// itself when off or before there is a history.
    #[inline(always)]
    pub fn apply(&mut self, cfg: &PredictionConfig, t: f64, s: [f64; WHEELS]) -> [f64; WHEELS] {
        let mut used = s;
        if !cfg.enabled {
            return used;
        }
        if let Some((t0, prev)) = self.history.at_least(t, cfg.rate_span_s) {
            let k = cfg.horizon_s / (t - t0);
            for i in 0..WHEELS {
                used[i] = s[i] + k * (s[i] - prev[i]);
            }
        }
        self.history.push(t, s);
        used
    }
}
