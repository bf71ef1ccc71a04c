//! Vertical velocity from a short history of pseudo-global heights.
//!
//! The paper differences two consecutive steps. That doubles the noise of
//! every height sample and, because eq. 5 squares the result, the noise
//! never averages out: it raises every wheel's speed. A least-squares slope
//! over the last `N` samples has variance `σ_h² / Σ(t_i - t̄)²`, which falls
//! as `N⁻³` at a fixed rate, for a lag of `(N-1)/2` steps. With `N = 2` it is
//! exactly the paper's difference.
//!
//! The window can also be a time span (`window_s`): then it holds the
//! samples of the last `window_s` seconds (at most `window` of them), so that
//! the filter's lag and noise are the same at any control rate. A fixed
//! count would shrink the span as the rate rises (5 samples are 0.2 s at
//! 20 Hz, 20 ms at 200 Hz), and the derivative's noise with it would grow
//! past what the bias correction can take.

/// Largest window, samples.
pub const MAX_WINDOW: usize = 64;

/// Least-squares derivative over the last `window` samples, kept oldest
/// first in a fixed array (a shift per push is cheaper than ring arithmetic
/// for the small windows used).
#[derive(Debug, Clone)]
pub struct Derivative<const N: usize> {
    window: usize,
    /// Time span, s; 0: the last `window` samples, whatever their span.
    span_s: f64,
    len: usize,
    t: [f64; MAX_WINDOW],
    y: [[f64; N]; MAX_WINDOW],
}

/// One derivative estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slope<const N: usize> {
    /// d/dt of each series, units per second.
    pub rate: [f64; N],
    /// `Σ (t_i - t̄)²`, s². A sample noise of `σ` gives a rate variance of
    /// `σ² / sxx`.
    pub sxx: f64,
    /// How far the window's centre lies behind the newest sample, s.
    pub lag_s: f64,
    /// Mean of each series over the window: its value at the window's
    /// centre, `lag_s` behind the newest sample, for a series that changes
    /// linearly.
    pub mean: [f64; N],
}

impl<const N: usize> Derivative<N> {
    /// A window of `window` samples, clamped to `2..=MAX_WINDOW`, and, if
    /// `span_s > 0`, of no more than the last `span_s` seconds (always at
    /// least two samples).
    pub fn new(window: usize, span_s: f64) -> Self {
        Self {
            window: window.clamp(2, MAX_WINDOW),
            span_s: if span_s.is_finite() {
                span_s.max(0.0)
            } else {
                0.0
            },
            len: 0,
            t: [0.0; MAX_WINDOW],
            y: [[0.0; N]; MAX_WINDOW],
        }
    }

    /// Forget the history.
    pub fn reset(&mut self) {
        self.len = 0;
    }

    /// Add a sample at time `t` (s).
    pub fn push(&mut self, t: f64, y: &[f64; N]) {
        // Drop what falls out of the window: beyond the count, or older than
        // the span (a small tolerance keeps a steady rate's sample count
        // steady under timestamp jitter).
        let mut drop = (self.len + 1).saturating_sub(self.window);
        if self.span_s > 0.0 {
            let oldest = t - self.span_s * (1.0 + 1e-3) - 1e-6;
            while drop + 1 < self.len && self.t[drop] < oldest {
                drop += 1;
            }
        }
        if drop > 0 {
            self.t.copy_within(drop..self.len, 0);
            self.y.copy_within(drop..self.len, 0);
            self.len -= drop;
        }
        self.t[self.len] = t;
        self.y[self.len] = *y;
        self.len += 1;
    }

    /// The slope, once two samples are in.
    pub fn slope(&self) -> Option<Slope<N>> {
        let n = self.len;
        if n < 2 {
            return None;
        }
        let (t, y) = (&self.t[..n], &self.y[..n]);
        if n == 2 {
            // The paper's two-point difference, computed exactly as printed.
            let dt = t[1] - t[0];
            let mut rate = [0.0; N];
            for (i, r) in rate.iter_mut().enumerate() {
                *r = (y[1][i] - y[0][i]) / dt;
            }
            return Some(Slope {
                rate,
                sxx: 0.5 * dt * dt,
                lag_s: 0.5 * dt,
                mean: core::array::from_fn(|i| 0.5 * (y[0][i] + y[1][i])),
            });
        }
        let t0 = t[n - 1];
        let inv = 1.0 / n as f64;
        let mut tm = 0.0;
        let mut ym = [0.0; N];
        for k in 0..n {
            tm += t[k] - t0;
            for i in 0..N {
                ym[i] += y[k][i];
            }
        }
        tm *= inv;
        for m in ym.iter_mut() {
            *m *= inv;
        }
        let mut sxx = 0.0;
        let mut sxy = [0.0; N];
        for k in 0..n {
            let d = t[k] - t0 - tm;
            sxx += d * d;
            for i in 0..N {
                sxy[i] += d * (y[k][i] - ym[i]);
            }
        }
        let inv_sxx = 1.0 / sxx;
        Some(Slope {
            rate: sxy.map(|s| s * inv_sxx),
            sxx,
            lag_s: -tm,
            mean: ym,
        })
    }
}
