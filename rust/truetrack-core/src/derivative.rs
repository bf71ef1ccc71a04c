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

/// Pushes between full recomputations of the running sums: each push adds
/// and subtracts, so their rounding error walks; a recomputation resets it.
const RESUM_EVERY: u32 = 256;

/// Least-squares derivative over the last `window` samples, of `N`
/// series: the first `R` with their rates and means, the rest (series
/// only averaged, such as the wheels' speeds) with their means alone, a
/// rate of 0.
///
/// The samples sit in a ring, and the fit's sums (of the times, their
/// squares, the values and their products with the times) are kept
/// running: a push adds the new sample and takes off those that left, so a
/// step costs the same for a 5-sample window as for a 64-sample one. The
/// sums are taken relative to the newest sample's time and values (rebased
/// at every push), so that neither an hour's clock nor a large height costs
/// precision.
#[derive(Debug, Clone)]
pub struct Derivative<const N: usize, const R: usize = N> {
    window: usize,
    /// Time span, s; 0: the last `window` samples, whatever their span.
    span_s: f64,
    len: usize,
    /// Ring index of the oldest sample.
    head: usize,
    t: [f64; MAX_WINDOW],
    y: [[f64; N]; MAX_WINDOW],
    /// The time (the newest sample's) the sums' times are relative to, s.
    t_ref: f64,
    /// The values (the newest sample's) the sums' values are relative to.
    y_ref: [f64; N],
    /// `Σ τ` and `Σ τ²`, τ = t - t_ref.
    st: f64,
    stt: f64,
    /// `Σ y'` and `Σ τ y'`, y' = y - y_ref.
    sy: [f64; N],
    sty: [f64; N],
    pushes: u32,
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

impl<const N: usize, const R: usize> Derivative<N, R> {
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
            head: 0,
            t: [0.0; MAX_WINDOW],
            y: [[0.0; N]; MAX_WINDOW],
            t_ref: 0.0,
            y_ref: [0.0; N],
            st: 0.0,
            stt: 0.0,
            sy: [0.0; N],
            sty: [0.0; N],
            pushes: 0,
        }
    }

    /// Change the time span, s (0: none). A longer span fills from the
    /// samples that arrive after the change; a shorter one drops the
    /// oldest at the next push.
    pub fn set_span(&mut self, span_s: f64) {
        self.span_s = if span_s.is_finite() {
            span_s.max(0.0)
        } else {
            0.0
        };
    }

    /// The time span, s.
    pub fn span(&self) -> f64 {
        self.span_s
    }

    /// Forget the history.
    pub fn reset(&mut self) {
        self.len = 0;
        self.head = 0;
    }

    #[inline]
    fn at(&self, k: usize) -> usize {
        (self.head + k) % MAX_WINDOW
    }

    /// Add a sample at time `t` (s).
    #[inline(always)]
    pub fn push(&mut self, t: f64, y: &[f64; N]) {
        // Drop what falls out of the window: beyond the count, or older than
        // the span (a small tolerance keeps a steady rate's sample count
        // steady under timestamp jitter).
        let mut drop = (self.len + 1).saturating_sub(self.window);
        if self.span_s > 0.0 {
            let oldest = t - self.span_s * (1.0 + 1e-3) - 1e-6;
            while drop + 1 < self.len && self.t[self.at(drop)] < oldest {
                drop += 1;
            }
        }
        // A two-sample window is the paper's difference, which needs no
        // sums.
        let sums = self.window > 2;
        let resum = sums && (self.len == 0 || self.pushes >= RESUM_EVERY);
        if sums && !resum {
            for _ in 0..drop {
                let k = self.head;
                let tau = self.t[k] - self.t_ref;
                self.st -= tau;
                self.stt -= tau * tau;
                for i in 0..N {
                    let v = self.y[k][i] - self.y_ref[i];
                    self.sy[i] -= v;
                    if i < R {
                        self.sty[i] -= tau * v;
                    }
                }
                self.head = (self.head + 1) % MAX_WINDOW;
                self.len -= 1;
            }
        } else {
            self.head = self.at(drop);
            self.len -= drop;
        }
        let k = self.at(self.len);
        self.t[k] = t;
        self.y[k] = *y;
        self.len += 1;
        if resum {
            self.resum();
            return;
        }
        if !sums {
            return;
        }
        // Rebase the times and values on the new sample's (whose τ and y'
        // are then 0), so that the sums stay the size of the window's
        // spread and the fit's differences lose nothing to cancellation.
        let n = (self.len - 1) as f64;
        let d = t - self.t_ref;
        let st = self.st;
        self.stt += d * (n * d - 2.0 * st);
        self.st -= n * d;
        for i in 0..N {
            let e = y[i] - self.y_ref[i];
            // Σ (τ - d)(v - e) = Σ τ v - e Σ τ - d Σ v + n d e
            if i < R {
                self.sty[i] += n * d * e - e * st - d * self.sy[i];
            }
            self.sy[i] -= n * e;
        }
        self.t_ref = t;
        self.y_ref = *y;
        self.pushes += 1;
    }

    /// Sum the window afresh, relative to its newest sample.
    fn resum(&mut self) {
        let newest = self.at(self.len - 1);
        self.t_ref = self.t[newest];
        self.y_ref = self.y[newest];
        self.st = 0.0;
        self.stt = 0.0;
        self.sy = [0.0; N];
        self.sty = [0.0; N];
        for j in 0..self.len {
            let k = self.at(j);
            let tau = self.t[k] - self.t_ref;
            self.st += tau;
            self.stt += tau * tau;
            for i in 0..N {
                let v = self.y[k][i] - self.y_ref[i];
                self.sy[i] += v;
                if i < R {
                    self.sty[i] += tau * v;
                }
            }
        }
        self.pushes = 0;
    }

    /// The slope, once two samples are in.
    #[inline(always)]
    pub fn slope(&self) -> Option<Slope<N>> {
        let n = self.len;
        if n < 2 {
            return None;
        }
        if n == 2 {
            // The paper's two-point difference, computed exactly as printed.
            let (a, b) = (self.at(0), self.at(1));
            let dt = self.t[b] - self.t[a];
            let (y0, y1) = (&self.y[a], &self.y[b]);
            let mut rate = [0.0; N];
            let mut mean = [0.0; N];
            for i in 0..N {
                if i < R {
                    rate[i] = (y1[i] - y0[i]) / dt;
                }
                mean[i] = 0.5 * (y0[i] + y1[i]);
            }
            return Some(Slope {
                rate,
                sxx: 0.5 * dt * dt,
                lag_s: 0.5 * dt,
                mean,
            });
        }
        let inv = 1.0 / n as f64;
        let tm = self.st * inv;
        let sxx = self.stt - tm * self.st;
        let inv_sxx = 1.0 / sxx;
        let mut rate = [0.0; N];
        let mut mean = [0.0; N];
        for i in 0..N {
            if i < R {
                rate[i] = (self.sty[i] - tm * self.sy[i]) * inv_sxx;
            }
            mean[i] = self.y_ref[i] + self.sy[i] * inv;
        }
        Some(Slope {
            rate,
            sxx,
            lag_s: -tm,
            mean,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Series without rates change nothing for those with them: the same
    /// rates and means bit for bit as with every series' rate, through
    /// windows that slide, change span and are summed afresh, on a
    /// jittered clock; their own means are the same too, their rates 0.
    #[test]
    fn averaged_series_leave_the_rates_and_means_unchanged() {
        for window in [2, 5, 40] {
            let mut all = Derivative::<3>::new(window, 0.2);
            let mut part = Derivative::<3, 2>::new(window, 0.2);
            let mut u = 0x2545_f491_4f6c_dd1du64;
            let mut t = 100.0;
            for k in 0..2000 {
                u ^= u << 13;
                u ^= u >> 7;
                u ^= u << 17;
                let jitter = (u >> 11) as f64 / (1u64 << 53) as f64;
                t += 0.005 * (1.0 + 0.1 * (jitter - 0.5));
                let x = k as f64 * 0.01;
                let y = [x.sin(), 3.0 * x.cos() + 1e3, 0.1 * x + jitter];
                if k == 700 {
                    all.set_span(0.05);
                    part.set_span(0.05);
                }
                all.push(t, &y);
                part.push(t, &y);
                let (a, p) = (all.slope(), part.slope());
                assert_eq!(a.is_some(), p.is_some());
                let (Some(a), Some(p)) = (a, p) else { continue };
                assert_eq!(a.rate[..2], p.rate[..2], "window {window}, step {k}");
                assert_eq!(a.mean, p.mean, "window {window}, step {k}");
                assert_eq!((a.sxx, a.lag_s), (p.sxx, p.lag_s));
                assert_eq!(p.rate[2], 0.0);
            }
        }
    }
}
