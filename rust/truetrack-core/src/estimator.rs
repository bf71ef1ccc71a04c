//! Ground-plane estimators (paper section IV-A, Algorithm 1, and better ones).
//!
//! All estimators answer one question: the kinematic heights say where each
//! wheel is relative to the chassis, but the chassis itself moves up and
//! down, so which vertical motion is the ground's? Each returns a
//! *pseudo-global* height per wheel: its height above the estimated ground.
//!
//! They return two series:
//! - `track`: the series the controller differentiates. For every estimator
//!   but `paper` it is continuous in time: when the reference wheel changes,
//!   the series is re-anchored instead of jumping, so that a reference switch
//!   never shows up as a vertical velocity.
//! - `display`: the height above the current reference, what a person wants
//!   to see in a plot (the paper's Fig. 8).

use serde::{Deserialize, Serialize};

use crate::avx::Avx;
use crate::geometry::WHEELS;
use crate::hypotheses::{Hypotheses, HypothesesConfig};

/// Which ground-plane estimator runs. Selectable by name in the config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorKind {
    /// Algorithm 1 as printed, with the sign test read on heights relative
    /// to their mean (see [`paper_reference`]).
    Paper,
    /// Lowest wheel is the ground, with hysteresis and jump-free switching.
    /// Assumes positive obstacles, like Zoe's controller.
    Lowest,
    /// Algorithm 1's sign test (bumps and holes), with hysteresis and
    /// jump-free switching.
    Hysteresis,
    /// Velocity consensus: the ground moves with the majority of wheels.
    #[default]
    Consensus,
}

impl EstimatorKind {
    /// Every estimator, for comparisons.
    pub const ALL: [EstimatorKind; 4] = [
        EstimatorKind::Paper,
        EstimatorKind::Lowest,
        EstimatorKind::Hysteresis,
        EstimatorKind::Consensus,
    ];

    /// The config name.
    pub const fn name(self) -> &'static str {
        match self {
            EstimatorKind::Paper => "paper",
            EstimatorKind::Lowest => "lowest",
            EstimatorKind::Hysteresis => "hysteresis",
            EstimatorKind::Consensus => "consensus",
        }
    }

    /// Numeric code used on the wire (`ff_status_t.estimator`).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// Parse a config name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// Tuning shared by the estimators.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Which estimator.
    pub kind: EstimatorKind,
    /// Margin a new reference wheel must win by before the reference
    /// changes (`lowest`, `hysteresis`), m. Because a switch re-anchors the
    /// tracked series, switching between two wheels on the same ground costs
    /// nothing; the margin only has to exceed the height noise (about 1 mm
    /// at 0.1° IMU noise). While a wheel that is the reference starts to
    /// move, up to this much of its motion is attributed to the others.
    pub hysteresis_m: f64,
    /// Two wheels whose vertical velocities differ by less than this move
    /// with the same ground (`consensus`), m/s.
    pub agreement_mps: f64,
    /// `consensus` under a noisy attitude: the ground set followed over
    /// time ([`crate::hypotheses`]).
    pub hypotheses: HypothesesConfig,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            kind: EstimatorKind::Consensus,
            hysteresis_m: 0.002,
            agreement_mps: 0.02,
            hypotheses: HypothesesConfig::default(),
        }
    }
}

/// One estimate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// Series to differentiate, m (continuous except for `paper`).
    pub track: [f64; WHEELS],
    /// Height above the current reference, m.
    pub display: [f64; WHEELS],
    /// Index of the reference wheel (one wheel of the ground set).
    pub reference: u8,
    /// Bitmask of wheels judged to be on the ground plane.
    pub ground_set: u8,
}

/// Algorithm 1's choice of reference wheel.
///
/// "Determine the largest magnitude wheel height; if positive subtract the
/// smallest, if negative subtract the largest." The sign only means
/// something if zero is the ground plane. Frame zero is the chassis centre,
/// which every wheel centre lies below by about `ℓ sin φ`, so read literally
/// (`centred = false`) the largest magnitude is always negative, the highest
/// wheel is always the reference, and a wheel climbing a bump is taken as the
/// ground while the other three seem to sink. The reading that does what the
/// paper says it does (handles both bumps and holes) measures the heights
/// from their mean, the plane the averaging suspension holds the chassis in:
/// then one raised wheel is the largest positive deviation (the ground is the
/// lowest wheel) and one sunk wheel is the largest negative one (the ground
/// is the highest wheel).
pub fn paper_reference(h: &[f64; WHEELS], centred: bool) -> usize {
    let mean = if centred { mean4(h) } else { 0.0 };
    let mut dominant = 0;
    for i in 1..WHEELS {
        if (h[i] - mean).abs() > (h[dominant] - mean).abs() {
            dominant = i;
        }
    }
    if h[dominant] - mean > 0.0 {
        argmin(h)
    } else {
        argmax(h)
    }
}

/// Mean of four heights, summed as `(FL + FR) + (RL + RR)` so that a
/// left/right mirror gives the same bits.
fn mean4(h: &[f64; WHEELS]) -> f64 {
    ((h[0] + h[1]) + (h[2] + h[3])) * 0.25
}

fn argmin(h: &[f64; WHEELS]) -> usize {
    (1..WHEELS).fold(0, |m, i| if h[i] < h[m] { i } else { m })
}

fn argmax(h: &[f64; WHEELS]) -> usize {
    (1..WHEELS).fold(0, |m, i| if h[i] > h[m] { i } else { m })
}

fn sub_ref(h: &[f64; WHEELS], r: usize) -> [f64; WHEELS] {
    h.map(|x| x - h[r])
}

/// Heights above wheel `r`, as both series, with `r` the ground.
fn single_reference(h: &[f64; WHEELS], r: usize) -> Estimate {
    let d = sub_ref(h, r);
    Estimate {
        track: d,
        display: d,
        reference: r as u8,
        ground_set: 1 << r,
    }
}

/// Estimator state: the current reference and ground set, and the last
/// continuous series. Fixed size, no allocation.
#[derive(Debug, Clone)]
pub struct Estimator {
    cfg: EstimatorConfig,
    reference: usize,
    ground: u8,
    prev_h: [f64; WHEELS],
    prev_track: [f64; WHEELS],
    hole_mode: bool,
    started: bool,
    hypotheses: Hypotheses,
    /// The last step's noise shares, when the hypotheses decided it.
    noise_scale: Option<[f64; WHEELS]>,
}

impl Estimator {
    /// A new estimator with no history, for ORYX 2.0's geometry.
    pub fn new(cfg: EstimatorConfig) -> Self {
        Self::for_geometry(cfg, &crate::geometry::Geometry::ORYX2)
    }

    /// A new estimator with no history, for a rover of this geometry (the
    /// levers of its height noise).
    pub fn for_geometry(cfg: EstimatorConfig, g: &crate::geometry::Geometry) -> Self {
        let pitch_lever = g.arm_m * g.phi_deg.to_radians().cos();
        Self {
            cfg,
            reference: 0,
            ground: 0b1111,
            prev_h: [0.0; WHEELS],
            prev_track: [0.0; WHEELS],
            hole_mode: false,
            started: false,
            hypotheses: Hypotheses::new(cfg.hypotheses, g.wheel_y_m(), pitch_lever),
            noise_scale: None,
        }
    }

    /// Forget all history (after a gap or restart).
    pub fn reset(&mut self) {
        self.reference = 0;
        self.ground = 0b1111;
        self.prev_h = [0.0; WHEELS];
        self.prev_track = [0.0; WHEELS];
        self.hole_mode = false;
        self.started = false;
        self.hypotheses.reset();
        self.noise_scale = None;
    }

    /// Which estimator this is.
    pub fn kind(&self) -> EstimatorKind {
        self.cfg.kind
    }

    /// The attitude noise's variance in each wheel's last `track`, as a
    /// multiple of the compensation's model of it
    /// ([`crate::compensation::height_noise_var`], a two-wheel difference),
    /// when the estimator knows it: the ground set followed over time
    /// ([`crate::hypotheses`]) takes its ground from a weighted mean of the
    /// wheels, which cancels some of each wheel's noise or adds to it. None
    /// otherwise (the model holds).
    pub fn noise_scale(&self) -> Option<&[f64; WHEELS]> {
        self.noise_scale.as_ref()
    }

    /// Feed the kinematic heights of one step (m) taken `dt` seconds after
    /// the previous one, with a quiet attitude.
    pub fn update(&mut self, h: &[f64; WHEELS], dt: f64) -> Estimate {
        self.update_with_noise(h, dt, 0.0)
    }

    /// Feed the kinematic heights of one step (m) taken `dt` seconds after
    /// the previous one, from an attitude of this noise (rad RMS per
    /// sample, measured).
    #[inline(always)]
    pub fn update_with_noise(&mut self, h: &[f64; WHEELS], dt: f64, noise_rad: f64) -> Estimate {
        self.update_with(h, dt, noise_rad, None)
    }

    /// [`Self::update_with_noise`], with the AVX form of the consensus's
    /// agreement test where `avx` says the CPU has it (the same bits).
    #[inline(always)]
    pub(crate) fn update_with(
        &mut self,
        h: &[f64; WHEELS],
        dt: f64,
        noise_rad: f64,
        avx: Option<Avx>,
    ) -> Estimate {
        self.noise_scale = None;
        let est = if !self.started {
            self.first(h)
        } else {
            match self.cfg.kind {
                EstimatorKind::Paper => self.paper(h),
                EstimatorKind::Lowest => self.switching(h, false),
                EstimatorKind::Hysteresis => self.switching(h, true),
                EstimatorKind::Consensus => self.consensus(h, dt, noise_rad, avx),
            }
        };
        self.started = true;
        self.prev_h = *h;
        self.prev_track = est.track;
        self.reference = est.reference as usize;
        self.ground = est.ground_set;
        est
    }

    fn first(&self, h: &[f64; WHEELS]) -> Estimate {
        let r = match self.cfg.kind {
            EstimatorKind::Lowest | EstimatorKind::Hysteresis => argmin(h),
            _ => paper_reference(h, true),
        };
        single_reference(h, r)
    }

    fn paper(&self, h: &[f64; WHEELS]) -> Estimate {
        single_reference(h, paper_reference(h, true))
    }

    /// `lowest` and `hysteresis`: pick a reference wheel in height, but only
    /// leave the current one when the candidate is better by
    /// `hysteresis_m`, and re-anchor the tracked series on a switch so that
    /// it stays continuous: the ground's motion this step is taken as the
    /// new reference wheel's motion.
    ///
    /// `hysteresis` also keeps Algorithm 1's bump/hole decision until the
    /// other sign dominates by the margin: in the trapezoid's transition the
    /// largest positive and negative deviations are nearly equal, and a
    /// plain sign test flips the reference between a wheel on the ground and
    /// one on a ramp at every step.
    fn switching(&mut self, h: &[f64; WHEELS], signed: bool) -> Estimate {
        let cur = self.reference;
        let m = self.cfg.hysteresis_m;
        let cand = if signed {
            let mean = mean4(h);
            let up = h.iter().fold(f64::MIN, |a, &x| a.max(x - mean));
            let down = h.iter().fold(f64::MIN, |a, &x| a.max(mean - x));
            if self.hole_mode && up > down + m {
                self.hole_mode = false;
            } else if !self.hole_mode && down > up + m {
                self.hole_mode = true;
            }
            if self.hole_mode {
                argmax(h)
            } else {
                argmin(h)
            }
        } else {
            argmin(h)
        };
        let r = if (h[cand] - h[cur]).abs() > m {
            cand
        } else {
            cur
        };
        let dr = h[r] - self.prev_h[r];
        let mut track = [0.0; WHEELS];
        for (i, t) in track.iter_mut().enumerate() {
            *t = self.prev_track[i] + (h[i] - self.prev_h[i]) - dr;
        }
        Estimate {
            track,
            display: sub_ref(h, r),
            reference: r as u8,
            ground_set: 1 << r,
        }
    }

    /// `consensus`: the ground plane is where most wheels are, so its
    /// vertical motion is the one most wheels share. With the chassis'
    /// unknown vertical velocity `c`, every wheel's ground-relative velocity
    /// is `dH_i/dt - c`; choosing `c` to minimise `Σ|dH_i/dt - c|` gives the
    /// median, which is exact whenever three wheels are on the ground, and
    /// also in the trapezoid's transition (one wheel up, one down, two
    /// flat). When the wheels split two against two the median is
    /// ambiguous; the pair that holds more of the previous ground set is
    /// kept (continuity), and failing that the lower pair (a positive
    /// obstacle is the likelier one). Bumps and holes are handled alike,
    /// and a switch of reference never causes a jump.
    ///
    /// With a noisy attitude no two wheels agree, and the ground set is
    /// followed over time instead ([`crate::hypotheses`]).
    #[inline(always)]
    fn consensus(
        &mut self,
        h: &[f64; WHEELS],
        dt: f64,
        noise_rad: f64,
        avx: Option<Avx>,
    ) -> Estimate {
        let mut d = [0.0; WHEELS];
        for i in 0..WHEELS {
            d[i] = h[i] - self.prev_h[i];
        }
        if dt > 0.0 && self.hypotheses.active(noise_rad, dt) {
            let (c, ground, scale) = self.hypotheses.update(&d, noise_rad, dt);
            self.noise_scale = Some(scale);
            return self.ground_step(&d, c, ground);
        }
        // The median decides: the hypotheses start afresh when they are
        // next used (a no-op unless they were used last).
        self.hypotheses.reset();
        let mut idx = [0usize, 1, 2, 3];
        // Sort four indices by d, and the values with them (`v[k]` is
        // `d[idx[k]]`, without a load through the index): a fixed
        // network, no allocation. Branch-free: on noisy data each
        // comparison is a coin toss.
        let mut v = d;
        for (a, b) in [(0, 1), (2, 3), (0, 2), (1, 3), (1, 2)] {
            let (x, y) = (idx[a], idx[b]);
            let (vx, vy) = (v[a], v[b]);
            let swap = vy < vx;
            idx[a] = if swap { y } else { x };
            idx[b] = if swap { x } else { y };
            v[a] = if swap { vy } else { vx };
            v[b] = if swap { vx } else { vy };
        }
        let tol = self.cfg.agreement_mps * dt.max(0.0);
        let (c, ground) = if v[2] - v[1] <= tol {
            let c = 0.5 * (v[1] + v[2]);
            let g = match avx {
                Some(avx) => avx.agreeing(&d, c, tol),
                None => agreeing(&d, c, tol),
            };
            let g = g | (1 << idx[1]) | (1 << idx[2]);
            // Keep the ground set continuous: when all wheels move together
            // again after an obstacle, the ground is still the wheels that
            // were on it.
            let keep = g & self.ground;
            (c, if keep != 0 { keep } else { g })
        } else {
            let low = (1u8 << idx[0]) | (1 << idx[1]);
            let high = (1u8 << idx[2]) | (1 << idx[3]);
            let lo_keep = (low & self.ground).count_ones();
            let hi_keep = (high & self.ground).count_ones();
            let low_wins = if lo_keep != hi_keep {
                lo_keep > hi_keep
            } else {
                let lo_h = self.prev_track[idx[0]] + self.prev_track[idx[1]];
                let hi_h = self.prev_track[idx[2]] + self.prev_track[idx[3]];
                lo_h <= hi_h
            };
            if low_wins {
                (0.5 * (v[0] + v[1]), low)
            } else {
                (0.5 * (v[2] + v[3]), high)
            }
        };
        self.ground_step(&d, c, ground)
    }

    /// The estimate for height changes `d` (m) when the ground moved by `c`
    /// (m) and the wheels of `ground` are on it.
    #[inline(always)]
    fn ground_step(&self, d: &[f64; WHEELS], c: f64, ground: u8) -> Estimate {
        let mut track = [0.0; WHEELS];
        for i in 0..WHEELS {
            track[i] = self.prev_track[i] + d[i] - c;
        }
        let r = reference_wheel(d, c, ground);
        let mut base = ground_sum(&track, ground);
        // The mean over the ground set, by a reciprocal (exact for one, two
        // and four wheels; within an ulp for three): a division here held
        // up the whole step.
        const INV: [f64; 5] = [0.0, 1.0, 0.5, 1.0 / 3.0, 0.25];
        base *= INV[ground.count_ones() as usize];
        Estimate {
            track,
            display: track.map(|t| t - base),
            reference: r as u8,
            ground_set: ground,
        }
    }
}

/// The wheels whose height change `d` (m) is within `tol` (m) of the
/// ground's `c` (m), as a bitmask; each wheel's bit without a branch.
#[inline(always)]
pub(crate) fn agreeing(d: &[f64; WHEELS], c: f64, tol: f64) -> u8 {
    let mut g = 0u8;
    for (i, di) in d.iter().enumerate() {
        g |= u8::from((di - c).abs() <= tol) << i;
    }
    g
}

/// The ground wheel whose height change `d` (m) is closest to the
/// ground's `c` (m), the first of them on a tie. In selects, not
/// branches: with noise, which wheel that is changes from step to step.
#[inline(always)]
fn reference_wheel(d: &[f64; WHEELS], c: f64, ground: u8) -> usize {
    let e: [f64; WHEELS] = std::array::from_fn(|i| (d[i] - c).abs());
    let mut r = ground.trailing_zeros() as usize;
    let mut er = e[r];
    for i in 0..WHEELS {
        let closer = (ground & (1 << i) != 0) & (e[i] < er);
        r = if closer { i } else { r };
        er = if closer { e[i] } else { er };
    }
    r
}

/// The sum of the ground set's `track` heights (m), in wheel order:
/// adding 0 for the others changes no bit (a sum from +0 is never -0).
#[inline(always)]
fn ground_sum(track: &[f64; WHEELS], ground: u8) -> f64 {
    let mut sum = 0.0;
    for (i, t) in track.iter().enumerate() {
        sum += if ground & (1 << i) != 0 { *t } else { 0.0 };
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference wheel and the ground sum in selects are the branching
    /// forms (the first closest ground wheel; the ground tracks added in
    /// order) to the bit, over every nonempty ground set and changes with
    /// ties, signed zeros, NaN and infinities; and the agreeing wheels'
    /// mask (in AVX too, where this CPU has it) is each wheel's test.
    #[test]
    fn the_selects_are_the_branching_forms() {
        let branching_reference = |d: &[f64; WHEELS], c: f64, ground: u8| {
            let mut r = ground.trailing_zeros() as usize;
            for i in 0..WHEELS {
                if ground & (1 << i) != 0 && (d[i] - c).abs() < (d[r] - c).abs() {
                    r = i;
                }
            }
            r
        };
        let branching_sum = |t: &[f64; WHEELS], ground: u8| {
            let mut s = 0.0;
            for (i, x) in t.iter().enumerate() {
                if ground & (1 << i) != 0 {
                    s += x;
                }
            }
            s
        };
        let odd = [
            0.0,
            -0.0,
            1e-3,
            -1e-3,
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
        ];
        let mut rng = crate::test_rng::XorShift(0x2545_f491_4f6c_dd1d);
        for k in 0..200_000 {
            let mut pick = |i: usize| {
                if k % 3 == 0 {
                    odd[(k / 3 + 5 * i) % odd.len()]
                } else {
                    // Few distinct values: ties are common.
                    0.001 * (rng.unit() * 5.0).floor() - 0.002
                }
            };
            let d: [f64; WHEELS] = std::array::from_fn(&mut pick);
            let t: [f64; WHEELS] = std::array::from_fn(&mut pick);
            let c = pick(7);
            let ground = (1 + k % 15) as u8;
            assert_eq!(
                reference_wheel(&d, c, ground),
                branching_reference(&d, c, ground),
                "{d:?} {c} {ground:04b}"
            );
            assert_eq!(
                ground_sum(&t, ground).to_bits(),
                branching_sum(&t, ground).to_bits(),
                "{t:?} {ground:04b}"
            );
            let tol = [0.0, 0.001, 0.0015, f64::NAN][k % 4];
            let want: u8 = (0..WHEELS)
                .map(|i| u8::from((d[i] - c).abs() <= tol) << i)
                .sum();
            assert_eq!(agreeing(&d, c, tol), want, "{d:?} {c} {tol}");
            if let Some(avx) = crate::avx::Avx::detect() {
                assert_eq!(avx.agreeing(&d, c, tol), want, "{d:?} {c} {tol}");
            }
        }
    }
}
