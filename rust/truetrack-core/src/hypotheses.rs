//! Which wheels are on the ground, decided over time: the `consensus`
//! estimator's choice when the attitude is noisy.
//!
//! The median of the four height steps (`consensus` without this) is exact
//! when three wheels agree, but attitude noise makes no two wheels agree:
//! roll noise moves the left wheels against the right, pitch noise the
//! front against the rear, 1-2 mm a step at 0.1° and 20 Hz. On the
//! trapezoid's long middle phase (one rocker's front wheel going down, its
//! rear wheel going up, the other side flat) the median then splits the
//! wheels two against two and keeps a pair that mixes a flat wheel with a
//! moving one, a step's excursion off, summed into a random walk.
//!
//! Here each ground set of two or more wheels (eleven of them) is a
//! hypothesis about a step's height changes `d` (m):
//!
//! `d = c·1 + Σ_{i off the ground} m_i e_i + n`,
//!
//! with `c` the ground's step (unknown, flat prior), `m_i` the excursion of
//! a wheel off the ground (Gaussian, `excursion_mps · dt` RMS), and `n` the
//! noise: the attitude's, in its two modes, roll `(+,−,+,−) ρ/2` and pitch
//! `(+,+,−,−) ℓ cos φ` times the angle's step noise `√2 σ`, plus
//! `model_noise_m` on each wheel (the rocker's quantisation, the model's
//! error). Each hypothesis scores its marginal (restricted) log-likelihood
//! `−½ (dᵀ P d + log det C + log 1ᵀC⁻¹1)`, with `C` its covariance and
//! `P = C⁻¹ − C⁻¹11ᵀC⁻¹ / 1ᵀC⁻¹1`; the scores are followed over time as a
//! max-product filter in which a switch costs `switch_nats`:
//! `s_k ← ℓ_k + max(s_k, max_j s_j − K)`. The best one gives the ground
//! set, and the ground's step is its generalised least-squares estimate
//! `c = wᵀd`, `w = C⁻¹1 / 1ᵀC⁻¹1` (the plain mean of the four when all are
//! on the ground: neither noise mode reaches it). Each wheel's attitude
//! noise above that ground, `n_i − wᵀn`, is what the compensation's bias
//! correction then takes off its rate: with all four on the ground each
//! keeps its own, half a two-wheel difference's; with one side's pair,
//! the other side's wheels carry twice the roll lever.
//!
//! Outside `min_noise_deg..=max_noise_deg` of measured attitude noise the
//! median decides: below, the wheels on the ground agree and it is exact;
//! above, a step's excursion is inside the noise and no set gathers
//! evidence fast enough. The upper limit is set at 20 Hz and falls as
//! `√dt` at faster rates ([`Hypotheses::active`]).
//!
//! The matrices depend only on the noise level and the step interval; they
//! are made again (a few thousand operations) when either moves by 10 %,
//! and a step costs eleven dot products of ten terms. Fixed size, no
//! allocation.

use nalgebra::{Matrix4, Vector4};
use serde::{Deserialize, Serialize};

use crate::config::REFERENCE_PERIOD_S;
use crate::geometry::WHEELS;

/// The hypotheses: every set of two or more wheels (bit `i` is wheel `i`,
/// FL, FR, RL, RR), all four first.
pub const SETS: [u8; 11] = [
    0b1111, 0b1110, 0b1101, 0b1011, 0b0111, 0b0011, 0b0101, 0b1001, 0b0110, 0b1010, 0b1100,
];

/// The left-right mirror of a set (FL ↔ FR, RL ↔ RR).
const fn mirror_set(set: u8) -> u8 {
    ((set & 0b0101) << 1) | ((set & 0b1010) >> 1)
}

/// Each hypothesis' mirror, by index into [`SETS`].
const MIRROR: [usize; 11] = {
    let mut m = [0; 11];
    let mut k = 0;
    while k < 11 {
        let want = mirror_set(SETS[k]);
        let mut j = 0;
        while SETS[j] != want {
            j += 1;
        }
        m[k] = j;
        k += 1;
    }
    m
};

/// The roll mode's sign on each wheel (left up with positive roll).
const MODE_ROLL: [f64; WHEELS] = [1.0, -1.0, 1.0, -1.0];
/// The pitch mode's sign on each wheel (front against rear).
const MODE_PITCH: [f64; WHEELS] = [1.0, 1.0, -1.0, -1.0];

/// Where each of the ten [`products`] goes under the mirror.
const MIRROR_PRODUCTS: [usize; 10] = [1, 0, 3, 2, 4, 8, 7, 6, 5, 9];

/// The noise level or interval must move by this fraction before the
/// matrices are made again.
const REBUILD: f64 = 0.1;

/// Tuning of the hypotheses (chosen on the tuning seeds' trapezoids and
/// suite at 0.13 m/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HypothesesConfig {
    /// Follow the hypotheses over time when the attitude is noisy; off,
    /// `consensus` is the median of each step alone. On by default, within
    /// `min_noise_deg..=max_noise_deg`: on the home simulator's evaluation
    /// seeds it takes the realistic trapezoid from 0.21° to 0.08° and the
    /// field one from 0.51° to 0.41°, and the independent MuJoCo
    /// simulation, which shares none of its contact, ties the median there
    /// (docs/paper.md). A wrong geometry costs it more than the median
    /// (the arm 3 % off, or the wheels' lateral position left at ρ/2 with
    /// a gyro): calibrate the arm (`truetrack calibrate` over an obstacle)
    /// and measure the wheels' lateral position.
    pub enabled: bool,
    /// RMS vertical speed of a wheel off the ground plane, m/s: a step's
    /// excursion is this times the interval (on the 45° trapezoid at
    /// 0.13 m/s a climbing wheel rises at up to 0.09 m/s).
    pub excursion_mps: f64,
    /// Height noise per wheel and step outside the attitude's two modes, m
    /// (the rocker encoder's quantisation, the model's error).
    pub model_noise_m: f64,
    /// What a change of ground set costs, in log-likelihood (nats): the
    /// evidence a new set must gather over its first steps.
    pub switch_nats: f64,
    /// Below this measured attitude noise (degrees RMS) the wheels on the
    /// ground agree within the median's tolerance and the median is exact:
    /// it decides alone.
    pub min_noise_deg: f64,
    /// Above this measured attitude noise (degrees RMS, at 20 Hz; at an
    /// interval `dt` the limit is this times `√(dt / 0.05 s)`) the median
    /// decides alone. On the home simulator the hypotheses keep winning up
    /// to about 0.35° (a step's excursion, 5 mm at 20 Hz and 0.13 m/s, is
    /// then inside the noise); in MuJoCo their turn under noise adds to the
    /// slip's from about 0.2° on (its field trapezoid, tuning seeds: 0.39°
    /// with the median, 0.42° at a limit of 0.2°, 0.60° at 0.25°), so 0.2°.
    pub max_noise_deg: f64,
}

impl Default for HypothesesConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            excursion_mps: 0.1,
            model_noise_m: 3e-4,
            switch_nats: 10.0,
            min_noise_deg: 0.04,
            max_noise_deg: 0.2,
        }
    }
}

/// The eleven hypotheses' matrices and running scores.
#[derive(Debug, Clone)]
pub struct Hypotheses {
    cfg: HypothesesConfig,
    /// Roll and pitch levers of the height noise, m.
    levers: [f64; 2],
    /// (angle noise, rad; interval, s) the matrices were made for.
    made_for: (f64, f64),
    /// `P`'s ten distinct terms per hypothesis, off-diagonal ones doubled,
    /// in the order of [`products`].
    quad: [[f64; 10]; 11],
    /// The ground step's weights per hypothesis.
    weight: [[f64; WHEELS]; 11],
    /// `−½ (log det C + log 1ᵀC⁻¹1)` per hypothesis.
    constant: [f64; 11],
    /// Each wheel's attitude noise in its height above this hypothesis'
    /// ground (`n_i − wᵀn`, a sample's noise in the two modes), as a
    /// multiple of a two-wheel difference's (`2 σ² (ρ²/4 + ℓ² cos² φ)`,
    /// what the compensation's bias correction assumes).
    spread: [[f64; WHEELS]; 11],
    /// Running scores, the best at 0.
    score: [f64; 11],
    /// The scores are all 0 (nothing to forget).
    fresh: bool,
    /// `min_noise_deg` in rad, squared (rad²), and `max_noise_deg` in rad,
    /// squared and divided by the reference period (rad²/s); an empty band
    /// when disabled: a step's test is two multiplies and two comparisons.
    band: (f64, f64),
}

/// The larger of two scores (finite: the heights are checked before the
/// step), as one instruction where `f64::max`'s NaN rules take several.
#[inline]
fn larger(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// The ten distinct products `d_i d_j` (`i ≤ j`).
fn products(d: &[f64; WHEELS]) -> [f64; 10] {
    [
        d[0] * d[0],
        d[1] * d[1],
        d[2] * d[2],
        d[3] * d[3],
        d[0] * d[1],
        d[0] * d[2],
        d[0] * d[3],
        d[1] * d[2],
        d[1] * d[3],
        d[2] * d[3],
    ]
}

impl Hypotheses {
    /// Hypotheses for a rover whose height noise has these roll and pitch
    /// levers, m (half the rocker pivots' spacing, and the arm's
    /// horizontal reach `ℓ cos φ`).
    pub fn new(cfg: HypothesesConfig, roll_lever_m: f64, pitch_lever_m: f64) -> Self {
        Self {
            cfg,
            levers: [roll_lever_m, pitch_lever_m],
            made_for: (f64::NAN, f64::NAN),
            quad: [[0.0; 10]; 11],
            weight: [[0.25; WHEELS]; 11],
            constant: [0.0; 11],
            spread: [[1.0; WHEELS]; 11],
            score: [0.0; 11],
            fresh: true,
            band: if cfg.enabled {
                let sq = |deg: f64| deg.to_radians() * deg.to_radians();
                (
                    sq(cfg.min_noise_deg),
                    sq(cfg.max_noise_deg) / REFERENCE_PERIOD_S,
                )
            } else {
                (f64::INFINITY, f64::NEG_INFINITY)
            },
        }
    }

    /// Forget the scores (all hypotheses equal again).
    pub fn reset(&mut self) {
        if !self.fresh {
            self.score = [0.0; 11];
            self.fresh = true;
        }
    }

    /// Whether the attitude's noise (rad RMS per sample) at this interval
    /// (s) is within the band for the hypotheses to decide. The upper limit
    /// is set at 20 Hz ([`REFERENCE_PERIOD_S`]): a step's excursion is
    /// `excursion_mps · dt`, so the evidence a set gathers over a given
    /// time grows as `dt / σ²`, and a noise of `σ` at `dt` decides as
    /// `σ √(0.05 s / dt)` does at 20 Hz (0.1° at 100 Hz as 0.22° at 20 Hz).
    /// The lower limit is the noise itself: below it the attitude is all
    /// but exact at any rate (what the noise estimator then measures is
    /// the ground's bends), and the median is exact.
    #[inline]
    pub fn active(&self, noise_rad: f64, dt: f64) -> bool {
        let x = noise_rad * noise_rad;
        x >= self.band.0 && x <= self.band.1 * dt
    }

    fn stale(&self, noise_rad: f64, dt: f64) -> bool {
        let (n, t) = self.made_for;
        !((noise_rad - n).abs() <= REBUILD * n && (dt - t).abs() <= REBUILD * t)
    }

    /// Make the matrices for this noise level (rad RMS per sample) and
    /// interval (s).
    fn make(&mut self, noise_rad: f64, dt: f64) {
        self.made_for = (noise_rad, dt);
        let step = std::f64::consts::SQRT_2 * noise_rad;
        let roll = Vector4::from(MODE_ROLL) * (self.levers[0] * step);
        let pitch = Vector4::from(MODE_PITCH) * (self.levers[1] * step);
        let e = self.cfg.model_noise_m;
        let noise =
            roll * roll.transpose() + pitch * pitch.transpose() + Matrix4::identity() * (e * e);
        let m = self.cfg.excursion_mps * dt;
        let one = Vector4::repeat(1.0);
        for (k, &set) in SETS.iter().enumerate() {
            let mut c = noise;
            for i in 0..WHEELS {
                if set & (1 << i) == 0 {
                    c[(i, i)] += m * m;
                }
            }
            // Symmetric positive definite (the model noise's diagonal
            // is positive: the config requires it).
            let Some(ci) = c.cholesky() else {
                continue;
            };
            let det = ci.determinant();
            let ci = ci.inverse();
            let ci1 = ci * one;
            let s1 = one.dot(&ci1);
            let p = ci - ci1 * ci1.transpose() / s1;
            self.quad[k] = [
                p[(0, 0)],
                p[(1, 1)],
                p[(2, 2)],
                p[(3, 3)],
                2.0 * p[(0, 1)],
                2.0 * p[(0, 2)],
                2.0 * p[(0, 3)],
                2.0 * p[(1, 2)],
                2.0 * p[(1, 3)],
                2.0 * p[(2, 3)],
            ];
            let w = ci1 / s1;
            self.weight[k] = [w[0], w[1], w[2], w[3]];
            self.constant[k] = -0.5 * (det.ln() + s1.ln());
        }
        // A mirrored run must decide as the mirror of the run, to the bit:
        // each pair of mirrored hypotheses shares one set of numbers, and a
        // hypothesis that is its own mirror is made exactly symmetric.
        for k in 0..SETS.len() {
            let m = MIRROR[k];
            if m == k {
                let q = self.quad[k];
                self.quad[k] = std::array::from_fn(|i| 0.5 * (q[i] + q[MIRROR_PRODUCTS[i]]));
                let w = self.weight[k];
                self.weight[k] = [
                    0.5 * (w[0] + w[1]),
                    0.5 * (w[0] + w[1]),
                    0.5 * (w[2] + w[3]),
                    0.5 * (w[2] + w[3]),
                ];
            } else if m > k {
                let q = self.quad[k];
                self.quad[m] = std::array::from_fn(|i| q[MIRROR_PRODUCTS[i]]);
                let w = self.weight[k];
                self.weight[m] = [w[1], w[0], w[3], w[2]];
                self.constant[m] = self.constant[k];
            }
        }
        // The spreads from the symmetric weights, a set's mirror's copied
        // (a self-mirrored set's weights are symmetric, so are its spreads).
        let [y, l] = self.levers;
        let model = 2.0 * (y * y + l * l);
        for k in 0..SETS.len() {
            let m = MIRROR[k];
            if m < k {
                let s = self.spread[m];
                self.spread[k] = [s[1], s[0], s[3], s[2]];
                continue;
            }
            let w = &self.weight[k];
            // Per radian of each mode: the modes' levers on each wheel,
            // less the ground's weighted mean of them.
            let roll_ground = y * ((w[0] - w[1]) + (w[2] - w[3]));
            let pitch_ground = l * ((w[0] + w[1]) - (w[2] + w[3]));
            for i in 0..WHEELS {
                let r = y * MODE_ROLL[i] - roll_ground;
                let p = l * MODE_PITCH[i] - pitch_ground;
                self.spread[k][i] = (r * r + p * p) / model;
            }
            if m == k {
                let s = self.spread[k];
                let (front, rear) = (0.5 * (s[0] + s[1]), 0.5 * (s[2] + s[3]));
                self.spread[k] = [front, front, rear, rear];
            }
        }
    }

    /// One step's height changes `d` (m) over `dt` seconds at this angle
    /// noise (rad RMS per sample): the ground's step (m), the ground
    /// set's bits, and each wheel's noise above that ground as a multiple
    /// of the compensation's model of it.
    pub fn update(
        &mut self,
        d: &[f64; WHEELS],
        noise_rad: f64,
        dt: f64,
    ) -> (f64, u8, [f64; WHEELS]) {
        if self.stale(noise_rad, dt) {
            self.make(noise_rad, dt);
        }
        let x = products(d);
        let stay = -self.cfg.switch_nats;
        let mut score = [0.0; 11];
        for (k, s) in score.iter_mut().enumerate() {
            let t: [f64; 10] = std::array::from_fn(|i| self.quad[k][i] * x[i]);
            // Summed in mirrored pairs, so that a mirror gives the same bits.
            let q =
                ((t[0] + t[1]) + (t[2] + t[3])) + ((t[5] + t[8]) + (t[6] + t[7])) + (t[4] + t[9]);
            *s = self.constant[k] - 0.5 * q + larger(self.score[k], stay);
        }
        // The first best, without a branch per hypothesis.
        let best = score.iter().fold(f64::NEG_INFINITY, |m, &s| larger(m, s));
        let arg = score.iter().position(|&s| s == best).unwrap_or(0);
        // The scores are kept shifted so that the best is 0.
        self.score = score.map(|s| s - best);
        self.fresh = false;
        let ground = |k: usize| {
            let w = &self.weight[k];
            (w[0] * d[0] + w[1] * d[1]) + (w[2] * d[2] + w[3] * d[3])
        };
        let m = MIRROR[arg];
        if m != arg && self.score[m] == 0.0 {
            // A set and its mirror tie: their mean, which a mirror keeps.
            let (a, b) = (&self.spread[arg], &self.spread[m]);
            let spread = std::array::from_fn(|i| 0.5 * (a[i] + b[i]));
            return (0.5 * (ground(arg) + ground(m)), SETS[arg] | SETS[m], spread);
        }
        (ground(arg), SETS[arg], self.spread[arg])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator of standard normal deviates.
    struct Gauss(u64);
    impl Gauss {
        fn next(&mut self) -> f64 {
            let mut u = [0.0; 2];
            for v in &mut u {
                self.0 ^= self.0 << 13;
                self.0 ^= self.0 >> 7;
                self.0 ^= self.0 << 17;
                *v = ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
            }
            (-2.0 * u[0].ln()).sqrt() * (std::f64::consts::TAU * u[1]).cos()
        }
    }

    const ON: HypothesesConfig = HypothesesConfig {
        enabled: true,
        excursion_mps: 0.1,
        model_noise_m: 3e-4,
        switch_nats: 10.0,
        min_noise_deg: 0.04,
        max_noise_deg: 0.35,
    };

    const ROLL: f64 = 0.4305;
    const PITCH: f64 = 0.3264;

    /// Attitude noise of `sigma` rad RMS per sample, in its two height
    /// modes: a step's height changes are the ground's step, the wheels'
    /// excursions and the difference of two samples' noise.
    struct Attitude {
        g: Gauss,
        sigma: f64,
        last: [f64; 2],
    }

    impl Attitude {
        fn new(seed: u64, sigma: f64) -> Self {
            Self {
                g: Gauss(seed),
                sigma,
                last: [0.0; 2],
            }
        }

        fn step(&mut self, c: f64, excursion: [f64; 4]) -> [f64; 4] {
            let now = [
                self.sigma * self.g.next() * ROLL,
                self.sigma * self.g.next() * PITCH,
            ];
            let (r, p) = (now[0] - self.last[0], now[1] - self.last[1]);
            self.last = now;
            let mode_r = [1.0, -1.0, 1.0, -1.0];
            let mode_p = [1.0, 1.0, -1.0, -1.0];
            std::array::from_fn(|i| c + excursion[i] + r * mode_r[i] + p * mode_p[i])
        }
    }

    /// The median of four.
    fn median(d: &[f64; 4]) -> f64 {
        let mut s = *d;
        s.sort_by(f64::total_cmp);
        0.5 * (s[1] + s[2])
    }

    #[test]
    fn all_four_on_the_ground_give_the_noise_free_mean() {
        let mut h = Hypotheses::new(ON, ROLL, PITCH);
        let sigma = 0.1f64.to_radians();
        let mut a = Attitude::new(7, sigma);
        for k in 0..200 {
            let c = 0.002 * (k as f64 * 0.1).sin();
            let d = a.step(c, [0.0; 4]);
            let (got, set, _) = h.update(&d, sigma, 0.05);
            if k > 5 {
                assert_eq!(set, 0b1111, "step {k}");
                assert!((got - c).abs() < 1e-12, "step {k}: {got} against {c}");
            }
        }
    }

    /// The trapezoid's middle phase: FR goes down and RR up by a step's
    /// excursion each, the left wheels are the ground. The attitude's noise
    /// is a difference of samples, so the ground's height summed from
    /// correct steps only wanders by a sample's noise; a moving wheel in
    /// the ground set adds half its excursion, which the sum keeps. The
    /// hypotheses find the left pair, and their sum stays within a few
    /// samples' noise where the median's walks away (over 2,000 steps,
    /// seeds 5, 11 and 99: 2.1-2.3 mm against 8.5-12 mm).
    #[test]
    fn one_rockers_opposite_excursions_are_told_from_noise() {
        let mut h = Hypotheses::new(ON, ROLL, PITCH);
        let sigma = 0.1f64.to_radians();
        let mut a = Attitude::new(11, sigma);
        let x = 0.005;
        let (mut sum, mut sum_median, mut right) = (0.0f64, 0.0f64, 0);
        let (mut worst, mut worst_median) = (0.0f64, 0.0f64);
        let n = 2000;
        for k in 0..n {
            let c = -0.001;
            let d = a.step(c, [0.0, -x, 0.0, x]);
            let (got, set, _) = h.update(&d, sigma, 0.05);
            if k >= 10 {
                right += usize::from(set == 0b0101);
                sum += got - c;
                sum_median += median(&d) - c;
                worst = worst.max(sum.abs());
                worst_median = worst_median.max(sum_median.abs());
            }
        }
        assert!(right > 1970, "left pair {right} of 1990");
        assert!(worst < 0.004, "the ground wandered by {worst} m");
        assert!(
            worst < 0.4 * worst_median,
            "{worst} m against the median's {worst_median} m"
        );
    }

    #[test]
    fn one_wheel_off_the_ground_is_found_and_left_out() {
        let mut h = Hypotheses::new(ON, ROLL, PITCH);
        let sigma = 0.1f64.to_radians();
        let mut a = Attitude::new(3, sigma);
        let mut right = 0;
        for k in 0..100 {
            let d = a.step(0.0005, [0.0, 0.0, 0.004, 0.0]);
            let (got, set, _) = h.update(&d, sigma, 0.05);
            if k >= 5 {
                right += usize::from(set == 0b1011);
                if set == 0b1011 {
                    // Within the attitude noise of the three.
                    assert!((got - 0.0005).abs() < 0.003, "step {k}: {got}");
                }
            }
        }
        assert!(right >= 90, "{right} of 95");
    }

    #[test]
    fn quiet_or_very_noisy_attitudes_leave_the_decision_to_the_median() {
        let h = Hypotheses::new(ON, ROLL, PITCH);
        let dt = REFERENCE_PERIOD_S;
        assert!(!h.active(0.02f64.to_radians(), dt));
        assert!(h.active(0.1f64.to_radians(), dt));
        assert!(!h.active(0.5f64.to_radians(), dt));
        assert!(!h.active(f64::NAN, dt));
        // At 100 Hz, 0.1° decides as 0.22° does at 20 Hz, within the
        // tests' 0.35°; 0.2° there (0.45° at 20 Hz) is not.
        assert!(h.active(0.1f64.to_radians(), 0.01));
        assert!(!h.active(0.2f64.to_radians(), 0.01));
        // The lower limit does not scale: 0.03° is below it at 200 Hz.
        assert!(!h.active(0.03f64.to_radians(), 0.005));
        let off = HypothesesConfig {
            enabled: false,
            ..ON
        };
        assert!(!Hypotheses::new(off, ROLL, PITCH).active(1.0, dt));
        // The tests' tuning is the default's, with the upper limit the home
        // simulator alone would choose (the tests drive it up to 0.35°).
        let default = HypothesesConfig {
            max_noise_deg: ON.max_noise_deg,
            ..Default::default()
        };
        assert_eq!(ON, default);
        assert!(HypothesesConfig::default().enabled);
    }

    #[test]
    fn a_mirrored_step_is_decided_as_the_mirror() {
        let sigma = 0.1f64.to_radians();
        let mut a = Attitude::new(5, sigma);
        let mut h = Hypotheses::new(ON, ROLL, PITCH);
        let mut hm = h.clone();
        for k in 0..300 {
            let x = 0.004 * ((k / 40) % 3) as f64;
            let d = a.step(0.0003, [x, 0.0, 0.0, -x]);
            let (c, set, s) = h.update(&d, sigma, 0.05);
            let (cm, setm, sm) = hm.update(&[d[1], d[0], d[3], d[2]], sigma, 0.05);
            assert_eq!(c.to_bits(), cm.to_bits(), "step {k}");
            assert_eq!(mirror_set(set), setm, "step {k}");
            assert_eq!(
                [s[1], s[0], s[3], s[2]].map(f64::to_bits),
                sm.map(f64::to_bits)
            );
        }
    }

    /// Each wheel's noise above the ground, against the two-wheel
    /// difference the bias correction assumes (`2 (y² + l²) σ²`), worked by
    /// hand: with all four on the ground the ground's step is their mean,
    /// which neither mode reaches, so each wheel keeps its own noise, half
    /// the difference's; with the left pair the ground takes the roll
    /// mode's left lever, so the left wheels keep pitch alone (`l²`) and
    /// the right ones twice the roll lever and the pitch (`4y² + l²`).
    #[test]
    fn each_wheels_noise_above_the_ground_is_the_sets() {
        let mut h = Hypotheses::new(ON, ROLL, PITCH);
        let model = 2.0 * (ROLL * ROLL + PITCH * PITCH);
        // A long interval: a wheel off the ground may have moved far, and
        // takes (almost) no part in the ground's step.
        h.make(0.1f64.to_radians(), 1.0);
        let all = h.spread[0];
        for s in all {
            assert!((s - 0.5).abs() < 1e-9, "{all:?}");
        }
        let left = SETS.iter().position(|&s| s == 0b0101).unwrap();
        let s = h.spread[left];
        // The off-ground wheels' weights are small but not zero (their
        // excursion's prior is finite), hence the tolerance.
        let (on, off) = (
            PITCH * PITCH / model,
            (4.0 * ROLL * ROLL + PITCH * PITCH) / model,
        );
        for (i, want) in [on, off, on, off].into_iter().enumerate() {
            assert!(
                (s[i] - want).abs() < 0.02 * want,
                "wheel {i}: {} against {want}",
                s[i]
            );
        }
        // The mirror's, mirrored.
        let right = SETS.iter().position(|&s| s == 0b1010).unwrap();
        assert_eq!(h.spread[right], [s[1], s[0], s[3], s[2]]);
    }

    #[test]
    fn each_hypothesis_has_its_mirror() {
        for k in 0..SETS.len() {
            assert_eq!(SETS[MIRROR[k]], mirror_set(SETS[k]));
            assert_eq!(MIRROR[MIRROR[k]], k);
        }
    }

    #[test]
    fn the_matrices_are_made_again_only_for_a_real_change() {
        let mut h = Hypotheses::new(ON, ROLL, PITCH);
        let d = [0.001, 0.0, -0.001, 0.0];
        h.update(&d, 0.002, 0.05);
        assert!(!h.stale(0.00201, 0.0501));
        assert!(h.stale(0.0023, 0.05));
        assert!(h.stale(0.002, 0.06));
    }
}
