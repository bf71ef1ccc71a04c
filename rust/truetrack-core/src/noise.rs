//! Online estimate of a signal's sample noise, from the signal itself.
//!
//! The controller's noise handling (the derivative's span and the bias
//! correction of eq. 5) needs the attitude's noise level. An IMU on a
//! driving rover rarely holds its data sheet's figure: vibration, its
//! attitude filter and mounting flex set it, and they change with the
//! ground and the speed. So the level is measured, not configured.
//!
//! Each new sample gives a residual: the middle one of the last three
//! samples against the straight line through its neighbours,
//! `e = x₁ − (a x₀ + b x₂)` with `a = (t₂−t₁)/(t₂−t₀)`, `b = 1 − a`. For
//! white noise of variance `σ²` on a signal that is straight over the
//! three samples, `E[e²] = σ² (1 + a² + b²)` (1.5 σ² at a steady rate), so
//! `e² / (1 + a² + b²)` measures `σ²` whatever the motion's rate. Where the
//! motion bends (a wheel meeting a ramp), the residual is large for a
//! sample or two: those are outliers, and the estimate is robust to them.
//! It is a running mean of the measurements, each clipped to `CLIP²` times
//! the current estimate (a Huber-type scale), divided by what clipping
//! takes off a Gaussian's mean square, so that it is unbiased for white
//! noise. The first [`WARMUP`] measurements are averaged without clipping,
//! so the estimate holds within a second of the start.
//!
//! Noise correlated over several samples (an attitude filter's output)
//! shows a smaller residual than its RMS: the estimate is then the level
//! of the noise's fast part, which is what a short derivative amplifies.

/// Measurements clipped at this many estimated standard deviations.
const CLIP: f64 = 3.5;

/// `E[min(X², CLIP²)]` for a standard normal `X`: what clipping leaves of
/// its mean square (`(2Φ(c) − 1) − 2cφ(c) + c² · 2(1 − Φ(c))` at c = 3.5).
const CLIPPED_MEAN_SQUARE: f64 = 0.999_13;

/// Measurements averaged without clipping at the start.
pub const WARMUP: u32 = 10;

/// Running noise estimate over `M` channels of one noise level (roll and
/// pitch share one: the same sensor, the same vibration).
#[derive(Debug, Clone)]
pub struct NoiseEstimator<const M: usize> {
    /// The last two samples: time, s, and values.
    t: [f64; 2],
    x: [[f64; M]; 2],
    /// Samples held (0-2).
    held: usize,
    /// Estimated variance of one sample, units².
    var: f64,
    /// Measurements taken.
    count: u32,
    /// Time constant of the running mean, s.
    tau_s: f64,
    /// Last (interval, 1 - exp(-interval/τ)), to skip `exp` at a steady
    /// rate.
    beta_cache: (f64, f64),
}

impl<const M: usize> NoiseEstimator<M> {
    /// An estimator that reports `prior` (RMS, the signal's units) until
    /// its first measurement, and then averages over about `tau_s` seconds.
    pub fn new(prior: f64, tau_s: f64) -> Self {
        Self {
            t: [0.0; 2],
            x: [[0.0; M]; 2],
            held: 0,
            var: prior * prior,
            count: 0,
            tau_s: tau_s.max(1e-3),
            beta_cache: (f64::NAN, 0.0),
        }
    }

    /// Forget the samples (after a gap), but keep the noise level: it is
    /// the sensor's, and outlives a gap.
    pub fn reset(&mut self) {
        self.held = 0;
    }

    /// The estimate, RMS per sample, the signal's units.
    pub fn rms(&self) -> f64 {
        self.var.sqrt()
    }

    /// Add a sample at time `t` (s, increasing) and return the estimate.
    #[inline(always)]
    pub fn update(&mut self, t: f64, x: [f64; M]) -> f64 {
        self.update_variance(t, x).sqrt()
    }

    /// [`Self::update`], returning the variance (units²): the estimate
    /// squared, before its square root.
    #[inline(always)]
    pub fn update_variance(&mut self, t: f64, x: [f64; M]) -> f64 {
        if self.held < 2 {
            self.t[self.held] = t;
            self.x[self.held] = x;
            self.held += 1;
            return self.var;
        }
        let (t0, t1) = (self.t[0], self.t[1]);
        let span = t - t0;
        if span > 0.0 && t > t1 {
            let a = (t - t1) / span;
            let b = 1.0 - a;
            let k = 1.0 / (1.0 + a * a + b * b);
            let mut ss = 0.0;
            let mut clipped = 0.0;
            let cap = CLIP * CLIP * self.var;
            for j in 0..M {
                let e = self.x[1][j] - (a * self.x[0][j] + b * x[j]);
                let z = e * e * k;
                ss += z;
                clipped += z.min(cap);
            }
            let z = ss / M as f64;
            // By a reciprocal made at compile time: no division on the
            // way to the variance.
            let zc = clipped * const { 1.0 / (M as f64 * CLIPPED_MEAN_SQUARE) };
            self.count = self.count.saturating_add(1);
            if self.count <= WARMUP {
                // A plain mean of the first measurements, with the prior
                // counted as one of them.
                self.var += (z - self.var) / f64::from(self.count + 1);
            } else {
                let h = t - t1;
                // The same interval to a part in 10⁹ (sample times in
                // seconds differ in their last bits at a steady rate): the
                // same weight, to well below the estimate's own wander.
                let beta = if (h - self.beta_cache.0).abs() <= 1e-9 * h {
                    self.beta_cache.1
                } else {
                    let b = 1.0 - (-h / self.tau_s).exp();
                    self.beta_cache = (h, b);
                    b
                };
                self.var += beta * (zc - self.var);
            }
        }
        self.t = [t1, t];
        self.x = [self.x[1], x];
        self.var
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic standard normal sequence (Box-Muller on an LCG).
    fn normals(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        move || {
            let mut u = || {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (u1, u2) = (u(), u());
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        }
    }

    #[test]
    fn white_noise_on_a_moving_signal_is_measured() {
        for (sigma, seed) in [(0.001, 1), (0.005, 2), (0.01, 3)] {
            let mut n = normals(seed);
            let mut e = NoiseEstimator::<2>::new(0.002, 3.0);
            let (mut sum, mut last) = (0.0, 0.0);
            for k in 0..4000 {
                let t = k as f64 * 0.05;
                // A steady roll rate and a slow pitch oscillation.
                let x = [0.1 * t + sigma * n(), 0.05 * (0.5 * t).sin() + sigma * n()];
                last = e.update(t, x);
                if k >= 200 {
                    sum += last;
                }
            }
            // Its mean over the run is unbiased; any one value is within
            // its spread (a few per cent at a 3 s average).
            let mean = sum / 3800.0;
            assert!((mean / sigma - 1.0).abs() < 0.03, "{sigma}: {mean}");
            assert!((last / sigma - 1.0).abs() < 0.15, "{sigma}: {last}");
        }
    }

    #[test]
    fn a_bend_in_the_motion_is_an_outlier() {
        let sigma = 0.002;
        let mut n = normals(7);
        let mut e = NoiseEstimator::<2>::new(0.002, 3.0);
        let mut worst: f64 = 0.0;
        for k in 0..400 {
            let t = k as f64 * 0.05;
            // The pitch rate jumps by 0.2 rad/s every 5 s (a wheel meeting
            // a ramp and leaving it).
            let p = if ((t / 5.0) as u64).is_multiple_of(2) {
                0.0
            } else {
                0.2
            };
            let x = [sigma * n(), p * (t % 5.0) + sigma * n()];
            let r = e.update(t, x);
            if k > 40 {
                worst = worst.max(r / sigma);
            }
        }
        // An unclipped mean would jump by a factor of 2.6 at each bend.
        assert!(worst < 1.4, "{worst}");
    }

    #[test]
    fn it_follows_a_tenfold_rise_in_the_noise_within_seconds() {
        let mut n = normals(11);
        let mut e = NoiseEstimator::<2>::new(0.001, 3.0);
        let mut at = None;
        for k in 0..600 {
            let t = k as f64 * 0.05;
            let sigma = if t < 10.0 { 0.001 } else { 0.01 };
            let r = e.update(t, [sigma * n(), sigma * n()]);
            if t >= 10.0 && at.is_none() && r > 0.008 {
                at = Some(t - 10.0);
            }
        }
        let at = at.expect("never followed");
        // 4.8 s: the clipping holds each measurement to 3.5 σ of the
        // estimate, so a tenfold rise is followed at 10 % a sample.
        assert!(at < 6.0, "{at} s");
    }

    #[test]
    fn uneven_sample_times_measure_the_same() {
        let sigma = 0.004;
        let mut n = normals(5);
        let mut jitter = normals(6);
        let mut e = NoiseEstimator::<1>::new(0.001, 3.0);
        let mut t = 0.0;
        let mut got = 0.0;
        for _ in 0..3000 {
            t += 0.05 + 0.01 * jitter().clamp(-3.0, 3.0);
            got = e.update(t, [0.3 * t + sigma * n()]);
        }
        assert!((got / sigma - 1.0).abs() < 0.15, "{got}");
    }

    #[test]
    fn reset_keeps_the_level() {
        let mut n = normals(9);
        let mut e = NoiseEstimator::<2>::new(0.001, 3.0);
        for k in 0..200 {
            e.update(k as f64 * 0.05, [0.01 * n(), 0.01 * n()]);
        }
        let before = e.rms();
        e.reset();
        assert_eq!(e.update(100.0, [5.0, 5.0]), before);
        assert_eq!(e.update(100.05, [5.0, 5.0]), before);
    }
}
