//! The feedforward controller: one call per sensor step, fixed-size state,
//! no allocation, no clock. Time comes from the samples' `utime`.

use thiserror::Error;

use crate::attitude::AttitudeFilter;
use crate::compensation::{base_speeds, debias, eq5, height_noise_var, limit};
use crate::config::{
    CompensationMode, ConfigError, ControllerConfig, MAX_DELAY_STEPS, REFERENCE_NOISE_DEG,
    REFERENCE_PERIOD_S,
};
use crate::derivative::Derivative;
use crate::estimator::{Estimator, EstimatorKind};
use crate::flags;
use crate::geometry::WHEELS;
use crate::heading::{HeadingConfig, HeadingHold};
use crate::kinematics::Arm;
use crate::noise::NoiseEstimator;
use crate::preview::{seed_plane, TerrainMemory};

/// Time constant of the attitude noise estimate, s.
const NOISE_TAU_S: f64 = 3.0;

/// Relative change of the derivative's span that is followed.
const SPAN_HYSTERESIS: f64 = 0.1;

/// One step's inputs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Sample time, µs (the IMU sample's `utime`).
    pub utime: i64,
    /// Chassis roll, rad, positive left side up.
    pub roll: f64,
    /// Chassis pitch, rad, positive nose down.
    pub pitch: f64,
    /// Rocker angle θ, rad, positive raises FR.
    pub rocker: f64,
    /// Desired forward speed v_d, m/s (negative in reverse).
    pub forward: f64,
    /// Desired yaw rate, rad/s, positive counter-clockwise.
    pub yaw_rate: f64,
    /// The IMU's heading (yaw), rad, if known: heading hold's input. Not
    /// finite counts as unknown.
    pub yaw: Option<f64>,
}

/// What one step computed: the command and everything behind it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Output {
    /// Commanded wheel surface speed, m/s, FL, FR, RL, RR.
    pub wheel_velocity: [f64; WHEELS],
    /// Uncompensated per-wheel speed from the drive command, m/s.
    pub base_velocity: [f64; WHEELS],
    /// Kinematic wheel heights relative to frame zero, m.
    pub kinematic_height: [f64; WHEELS],
    /// Pseudo-global wheel heights above the estimated ground, m.
    pub pseudo_height: [f64; WHEELS],
    /// Estimated vertical velocity of each wheel, m/s.
    pub vertical_velocity: [f64; WHEELS],
    /// Terrain slope used for each wheel (dz per metre of travel).
    pub slope: [f64; WHEELS],
    /// The reference (ground) wheel's index.
    pub reference: u8,
    /// Bitmask of wheels judged on the ground plane.
    pub ground_set: u8,
    /// The estimator in use.
    pub estimator: EstimatorKind,
    /// [`crate::flags`] bits.
    pub flags: u32,
    /// The time step, s (0 on a first step).
    pub dt_s: f64,
    /// The roll and pitch noise in use, rad RMS per sample: measured
    /// online, or the configured value.
    pub angle_noise_rad: f64,
    /// The derivative's span in use, s.
    pub window_s: f64,
    /// The gyro's rate noise, measured, rad/s RMS per sample (0 without
    /// a gyro).
    pub rate_noise_rad_s: f64,
    /// The roll and pitch the step used, rad: the sample's, or fused with
    /// the gyro's rates ([`flags::GYRO`]).
    pub attitude: [f64; 2],
    /// Heading hold's yaw-rate correction, rad/s (in `base_velocity`).
    pub yaw_correction: f64,
    /// Heading hold's error, rad (reference minus measured; 0 when off).
    pub heading_error: f64,
}

/// Why a sample was rejected. The controller's state is unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum StepError {
    /// A field is NaN or infinite.
    #[error("`{field}` is not finite")]
    NonFinite {
        /// Field name.
        field: &'static str,
    },
    /// A field is outside its configured physical range.
    #[error("`{field}` = {value} is outside ±{limit}")]
    OutOfRange {
        /// Field name.
        field: &'static str,
        /// Its value (degrees for angles).
        value: f64,
        /// The limit.
        limit: f64,
    },
    /// The sample is not newer than the previous one.
    #[error("time step {dt_s} s is not positive")]
    TimeNotIncreasing {
        /// The step, s.
        dt_s: f64,
    },
    /// The step is longer than `limits.max_dt_s`: a gap. Call
    /// [`Controller::reset`]; the next step then commands the base speed.
    #[error("time step {dt_s} s exceeds the {max_s} s limit (a gap)")]
    Gap {
        /// The step, s.
        dt_s: f64,
        /// The limit, s.
        max_s: f64,
    },
}

/// Entries of [`SlopeHistory`]: 0.05 s at up to 1.2 kHz.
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

/// Front and rear wheel index of each side: left, right.
const SIDES: [(usize, usize); 2] = [(0, 2), (1, 3)];

/// A side's leading and trailing wheel for the direction of travel (the
/// rear wheel leads in reverse); None at standstill.
fn lead_trail(side: usize, base: &[f64; WHEELS]) -> Option<(usize, usize)> {
    let (f, r) = SIDES[side];
    match base[f] {
        v if v > 0.0 => Some((f, r)),
        v if v < 0.0 => Some((r, f)),
        _ => None,
    }
}

/// `[f(0), f(1)]`, written so that the compiler keeps the two lanes side by
/// side (one SIMD instruction for both sides' divisions and roots).
#[inline(always)]
fn lanes(f: impl Fn(usize) -> f64) -> [f64; 2] {
    [f(0), f(1)]
}

/// Path slope `vz / g` per lane, clamped to `±tan_max`, and 0 where the
/// wheel barely moves along x (|g| ≤ 1 µm/s). Branch-free, so both lanes
/// go through one division.
#[inline(always)]
fn path_slopes(vz: [f64; 2], g: [f64; 2], tan_max: f64) -> [f64; 2] {
    let moving = [g[0].abs() > 1e-6, g[1].abs() > 1e-6];
    let q = [
        vz[0] / if moving[0] { g[0] } else { 1.0 },
        vz[1] / if moving[1] { g[1] } else { 1.0 },
    ];
    lanes(|k| {
        if moving[k] {
            q[k].clamp(-tan_max, tan_max)
        } else {
            0.0
        }
    })
}

/// `1 / sqrt(1 + s²)` per lane for the path slope `s` that
/// [`path_slopes`] gives, without its division: `|g| / sqrt(g² + vz²)`
/// where the slope is within `±tan_max`, `cos_max` (`1 / sqrt(1 +
/// tan_max²)`) where it is clamped, and 1 where the wheel barely moves.
/// A wheel of surface speed `w` then moves along x at `w` times this.
#[inline(always)]
fn path_cos(vz: [f64; 2], g: [f64; 2], tan_max: f64, cos_max: f64) -> [f64; 2] {
    let mut num = [1.0; 2];
    let mut d2 = [1.0; 2];
    for k in 0..2 {
        let ga = g[k].abs();
        if ga > 1e-6 {
            if vz[k].abs() > tan_max * ga {
                num[k] = cos_max;
            } else {
                num[k] = ga;
                d2[k] = g[k] * g[k] + vz[k] * vz[k];
            }
        }
    }
    let d = [d2[0].sqrt(), d2[1].sqrt()];
    [num[0] / d[0], num[1] / d[1]]
}

/// The controller.
#[derive(Debug, Clone)]
pub struct Controller {
    cfg: ControllerConfig,
    arm: Arm,
    tan_max: f64,
    /// `1 / sqrt(1 + tan_max²)`: the path's cosine at the slope clamp.
    cos_max: f64,
    max_step_rate: f64,
    /// A height's noise variance per rad² of attitude noise variance (0
    /// without the bias correction).
    height_gain: f64,
    /// The attitude's noise, measured.
    noise: NoiseEstimator<2>,
    /// The sample period, s, smoothed (0 before the second sample).
    period_s: f64,
    /// Body rates for the next step, rad/s.
    rates: Option<[f64; 3]>,
    /// The gyro's rate noise, measured.
    rate_noise: NoiseEstimator<3>,
    /// Roll and pitch fused with the gyro.
    fusion: AttitudeFilter,
    /// Heading hold.
    heading: HeadingHold,
    estimator: Estimator,
    /// Tracked heights (0..4), along-track offsets (4..8) and wheel speeds
    /// (8..12).
    derivative: Derivative<12>,
    memory: [TerrainMemory; 2],
    /// The estimator's common error in vertical velocity, m/s, as the
    /// trailing wheels on recorded ground show it (smoothed).
    anchor_err: f64,
    odometry_m: [f64; 2],
    /// Last pivot speed of each side, m/s (warm start).
    progress: [Option<f64>; 2],
    epoch: Option<i64>,
    prev_utime: i64,
    last_cmd_utime: Option<i64>,
    prev_cmd: [f64; WHEELS],
    /// Recent path slopes and their times (s), for the prediction's rate.
    slope_history: SlopeHistory,
    history: [[f64; WHEELS]; MAX_DELAY_STEPS + 1],
    history_head: usize,
    wheel_speed: [f64; WHEELS],
    measured: Option<[f64; WHEELS]>,
    /// Last (dt, 1 - exp(-dt/τ)) of the drive model, to skip `exp` when the
    /// rate is steady.
    lag_cache: (f64, f64),
    /// The same for the anchor's smoothing.
    anchor_cache: (f64, f64),
}

impl Controller {
    /// Build a controller; the config is validated first.
    pub fn new(cfg: ControllerConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let c = &cfg.compensation;
        let tan_max = if c.max_slope_deg >= 90.0 {
            f64::INFINITY
        } else {
            c.max_slope_deg.to_radians().tan()
        };
        let d = &cfg.derivative;
        let height_gain = if d.noise_bias_correction {
            height_noise_var(&cfg.geometry, 1.0)
        } else {
            0.0
        };
        Ok(Self {
            arm: Arm::new(&cfg.geometry),
            tan_max,
            cos_max: 1.0 / (1.0 + tan_max * tan_max).sqrt(),
            max_step_rate: if c.max_accel_mps2 > 0.0 {
                c.max_accel_mps2
            } else {
                f64::INFINITY
            },
            height_gain,
            noise: NoiseEstimator::new(REFERENCE_NOISE_DEG.to_radians(), NOISE_TAU_S),
            period_s: 0.0,
            rates: None,
            rate_noise: NoiseEstimator::new(0.0, NOISE_TAU_S),
            fusion: AttitudeFilter::new(cfg.gyro.tau_s),
            heading: HeadingHold::new(cfg.heading),
            estimator: Estimator::new(cfg.estimator),
            derivative: Derivative::new(d.window, d.window_s),
            memory: [
                TerrainMemory::new(cfg.preview.cell_m),
                TerrainMemory::new(cfg.preview.cell_m),
            ],
            odometry_m: [0.0; 2],
            anchor_err: 0.0,
            progress: [None; 2],
            epoch: None,
            prev_utime: 0,
            last_cmd_utime: None,
            prev_cmd: [0.0; WHEELS],
            slope_history: SlopeHistory::default(),
            history: [[0.0; WHEELS]; MAX_DELAY_STEPS + 1],
            history_head: 0,
            wheel_speed: [0.0; WHEELS],
            measured: None,
            lag_cache: (f64::NAN, 0.0),
            anchor_cache: (f64::NAN, 0.0),
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// The last command, m/s.
    pub fn last_command(&self) -> [f64; WHEELS] {
        self.prev_cmd
    }

    /// Forget the sensor history (after a gap, a restart or stale data).
    /// The last command is kept, so rate limits still hold; the next step
    /// commands the base speed.
    pub fn reset(&mut self) {
        self.estimator.reset();
        self.derivative.reset();
        self.noise.reset();
        self.rate_noise.reset();
        self.fusion.reset();
        self.heading.reset();
        for m in self.memory.iter_mut() {
            m.clear();
        }
        self.epoch = None;
        self.slope_history.clear();
        self.progress = [None; 2];
        self.anchor_err = 0.0;
    }

    /// Record `cmd` as the last command, sent at sample time `utime` (µs):
    /// a supervisor that published something else than the controller's
    /// last output (a guard, a stop) tells it, so that its rate limit
    /// starts from what the wheels were actually given.
    pub fn sync_command(&mut self, cmd: [f64; WHEELS], utime: i64) {
        self.prev_cmd = cmd;
        self.last_cmd_utime = Some(utime);
    }

    /// Give the measured wheel surface speeds (m/s) for the next step; they
    /// replace the drive model's estimate for that step.
    pub fn set_measured_wheel_speeds(&mut self, v: [f64; WHEELS]) {
        if v.iter().all(|x| x.is_finite()) {
            self.measured = Some(v);
        }
    }

    /// Give the gyro's body angular rates (x, y, z; rad/s, REP-103 body
    /// axes) for the next step: with `gyro.enabled`, roll and pitch are
    /// then fused with them ([`crate::attitude`]). A step without them
    /// uses the sample's angles alone. Non-finite rates are ignored.
    pub fn set_body_rates(&mut self, rates: [f64; 3]) {
        if rates.iter().all(|x| x.is_finite()) {
            self.rates = Some(rates);
        }
    }

    /// Change heading hold's settings while running (a config reload):
    /// switched on, it takes the next heading as its reference. Invalid
    /// settings are refused and nothing changes.
    pub fn set_heading_config(&mut self, cfg: HeadingConfig) -> Result<(), ConfigError> {
        let mut next = self.cfg;
        next.heading = cfg;
        next.validate()?;
        self.cfg.heading = cfg;
        self.heading.set_config(cfg);
        Ok(())
    }

    fn validate(&self, s: &Sample) -> Result<f64, StepError> {
        let fields = [
            ("roll", s.roll),
            ("pitch", s.pitch),
            ("rocker", s.rocker),
            ("forward_velocity", s.forward),
            ("yaw_rate", s.yaw_rate),
        ];
        for (field, v) in fields {
            if !v.is_finite() {
                return Err(StepError::NonFinite { field });
            }
        }
        let l = &self.cfg.limits;
        let ranges = [
            ("roll", s.roll.to_degrees(), l.max_roll_deg),
            ("pitch", s.pitch.to_degrees(), l.max_pitch_deg),
            ("rocker", s.rocker.to_degrees(), l.max_rocker_deg),
            ("forward_velocity", s.forward, l.max_forward_mps),
            ("yaw_rate", s.yaw_rate, l.max_yaw_rate),
        ];
        for (field, value, limit) in ranges {
            if value.abs() > limit {
                return Err(StepError::OutOfRange {
                    field,
                    value,
                    limit,
                });
            }
        }
        if self.epoch.is_none() {
            return Ok(0.0);
        }
        let dt_s = (s.utime - self.prev_utime) as f64 * 1e-6;
        if dt_s <= 0.0 {
            return Err(StepError::TimeNotIncreasing { dt_s });
        }
        if dt_s > l.max_dt_s {
            return Err(StepError::Gap {
                dt_s,
                max_s: l.max_dt_s,
            });
        }
        Ok(dt_s)
    }

    /// Run one step. On error nothing inside the controller changes.
    pub fn step(&mut self, s: &Sample) -> Result<Output, StepError> {
        let dt = self.validate(s)?;
        let epoch = *self.epoch.get_or_insert(s.utime);
        let t = (s.utime - epoch) as f64 * 1e-6;
        let (attitude, noise, rate_noise, rates) = self.attitude(t, s, dt);
        let fused = rates.is_some();
        let [roll, pitch] = attitude;
        // Heading hold's yaw rate: the gyro's Euler yaw rate when there is
        // one (`ψ̇ = (q sin φ + r cos φ) / cos θ`).
        let yaw_dot = rates.map(|[_, q, r]| {
            let (sr, cr) = roll.sin_cos();
            (q * sr + r * cr) / pitch.cos()
        });
        let yaw = s.yaw.filter(|y| y.is_finite());
        let hold = self.heading.update(s.forward, s.yaw_rate, yaw, yaw_dot, dt);
        let (h, ax) = self
            .arm
            .heights_and_x(self.cfg.kinematics, roll, pitch, s.rocker);
        let est = self.estimator.update(&h, dt);
        self.update_wheel_speed(dt);
        let mut series = [0.0; 12];
        series[..WHEELS].copy_from_slice(&est.track);
        series[WHEELS..2 * WHEELS].copy_from_slice(&ax);
        series[2 * WHEELS..].copy_from_slice(&self.wheel_speed);
        self.derivative.push(t, &series);
        let base = base_speeds(&self.cfg.geometry, s.forward, s.yaw_rate + hold.rate);
        let mut out = Output {
            base_velocity: base,
            kinematic_height: h,
            pseudo_height: est.display,
            reference: est.reference,
            ground_set: est.ground_set,
            estimator: self.estimator.kind(),
            dt_s: dt,
            angle_noise_rad: noise,
            window_s: self.derivative.span(),
            rate_noise_rad_s: rate_noise,
            attitude,
            yaw_correction: hold.rate,
            heading_error: hold.error,
            ..Output::default()
        };
        if fused {
            out.flags |= flags::GYRO;
        }
        if self.cfg.heading.enabled && yaw.is_some() && (s.forward != 0.0 || s.yaw_rate != 0.0) {
            out.flags |= flags::HEADING;
        }
        let mut cmd = base;
        match self.derivative.slope() {
            None => out.flags |= flags::FIRST_STEP,
            Some(slope) => {
                let n = if fused {
                    self.fusion.fused_noise(noise, rate_noise, self.period_s)
                } else {
                    noise
                };
                let var = self.height_gain * n * n;
                self.compensate(&slope, var, &est.track, &ax, t, dt, &mut out, &mut cmd)
            }
        }
        if self.apply_limits(&mut cmd, s.utime) {
            out.flags |= flags::LIMITED;
        }
        out.wheel_velocity = cmd;
        self.prev_utime = s.utime;
        Ok(out)
    }

    /// This step's roll and pitch (fused with the gyro's rates when they
    /// came), the attitude's noise (measured or configured) and the gyro's
    /// (rad RMS per sample, rad/s), and the gyro's rates if used; sets
    /// the derivative's span for them.
    fn attitude(&mut self, t: f64, s: &Sample, dt: f64) -> ([f64; 2], f64, f64, Option<[f64; 3]>) {
        let d = &self.cfg.derivative;
        let noise = match d.angle_noise_deg {
            Some(deg) => deg.to_radians(),
            None => self.noise.update(t, [s.roll, s.pitch]),
        };
        if dt > 0.0 {
            self.period_s = if self.period_s > 0.0 {
                self.period_s + 0.1 * (dt - self.period_s)
            } else {
                dt
            };
        }
        let rates = self.rates.take().filter(|_| self.cfg.gyro.enabled);
        let (attitude, rate_noise, span) = match rates {
            Some(r) => {
                let rn = self.rate_noise.update(t, r);
                let a = self.fusion.update([s.roll, s.pitch], r, dt);
                (a, rn, self.cfg.gyro.window_s)
            }
            None => {
                self.fusion.reset();
                self.rate_noise.reset();
                let period = if self.period_s > 0.0 {
                    self.period_s
                } else {
                    REFERENCE_PERIOD_S
                };
                ([s.roll, s.pitch], 0.0, d.span_for(noise, period))
            }
        };
        if d.adaptive_span || rates.is_some() {
            // Hysteresis: the estimate wanders by a few per cent, and each
            // change of span can change the window's sample count, a step
            // in the rate's lag. So the span moves only for a real change.
            let now = self.derivative.span();
            if (span - now).abs() > SPAN_HYSTERESIS * now {
                self.derivative.set_span(span);
            }
        }
        (attitude, noise, rate_noise, rates)
    }

    #[allow(clippy::too_many_arguments)]
    fn compensate(
        &mut self,
        slope: &crate::derivative::Slope<12>,
        height_var: f64,
        track: &[f64; WHEELS],
        ax: &[f64; WHEELS],
        t: f64,
        dt: f64,
        out: &mut Output,
        cmd: &mut [f64; WHEELS],
    ) {
        // The parts of the config this uses (not all of it: a step copies
        // no more than it needs).
        let (prediction, preview) = (self.cfg.prediction, self.cfg.preview);
        let var = if height_var > 0.0 {
            height_var / slope.sxx
        } else {
            0.0
        };
        let paper_mode = self.cfg.compensation.mode == CompensationMode::Paper;
        let swing = self.cfg.compensation.rocker_swing && !paper_mode;
        let base = out.base_velocity;
        let mut vz = [0.0; WHEELS];
        let mut axr = [0.0; WHEELS];
        for i in 0..WHEELS {
            vz[i] = debias(slope.rate[i], var);
            if swing {
                axr[i] = slope.rate[WHEELS + i];
            }
        }
        if preview.enabled && preview.anchor {
            self.anchor(dt, ax, &axr, &base, &mut vz);
        }
        out.vertical_velocity = vz;
        // Slope of each wheel's path, dz/dx, from its vertical velocity and
        // its ground speed along x; and each side's pivot speed.
        let mut s = [0.0; WHEELS];
        let pivot = if paper_mode {
            // Assumption 3: the rover moves at v_d.
            for i in 0..WHEELS {
                s[i] = if base[i].abs() > 1e-9 {
                    vz[i] / base[i]
                } else {
                    0.0
                };
            }
            [base[0], base[1]]
        } else {
            self.pivot_speeds(&vz, &axr, &slope.mean, &mut s)
        };
        for side in 0..2 {
            self.odometry_m[side] += pivot[side] * dt;
        }
        let mut used = s;
        if prediction.enabled {
            // The slope's rate of change over at least `rate_span_s`: over
            // one step at 20 Hz, over several at higher rates, so that the
            // extrapolation's gain (horizon / span) does not grow with the
            // rate and amplify the step-to-step jitter of the estimate.
            if let Some((t0, prev)) = self.slope_history.at_least(t, prediction.rate_span_s) {
                let k = prediction.horizon_s / (t - t0);
                for i in 0..WHEELS {
                    used[i] = s[i] + k * (s[i] - prev[i]);
                }
            }
            self.slope_history.push(t, s);
        }
        let mut previewed = [false; WHEELS];
        if preview.enabled {
            // The two sides' memories are independent: each phase runs for
            // both before the next, so that their chains of reads, writes
            // and fits overlap (the arithmetic is that of one side alone).
            let sides = [lead_trail(0, &base), lead_trail(1, &base)];
            let mut z = [0.0; 2];
            for side in 0..2 {
                let Some((lead, trail)) = sides[side] else {
                    continue;
                };
                // The leading wheel's height, where it is now: anchored to
                // the recorded ground under the trailing wheel (plus the
                // exact height difference of the two wheels) when known.
                if preview.anchor && self.memory[side].is_empty() {
                    self.seed_memory(side, lead, trail, ax, track);
                }
                z[side] = if preview.anchor {
                    self.memory[side]
                        .read(self.odometry_m[side] + ax[trail])
                        .map_or(track[lead], |m| m + track[lead] - track[trail])
                } else {
                    track[lead]
                };
            }
            for side in 0..2 {
                if let Some((lead, _)) = sides[side] {
                    self.memory[side].write(self.odometry_m[side] + ax[lead], z[side]);
                }
            }
            for side in 0..2 {
                let Some((_, trail)) = sides[side] else {
                    continue;
                };
                // The slope under the trailing wheel over the next step,
                // after the drives' lead time: a centred fit over the
                // baseline (or the step, if longer).
                let v = pivot[side] + axr[trail];
                let x_mid = self.odometry_m[side] + ax[trail] + v * (preview.lead_s + 0.5 * dt);
                let half = (0.5 * preview.baseline_m).max((0.5 * v * dt).abs());
                if let Some(sx) = self.memory[side].slope(1, x_mid, half) {
                    used[trail] = sx.clamp(-self.tan_max, self.tan_max);
                    previewed[trail] = true;
                    out.flags |= flags::PREVIEW;
                }
            }
        }
        for i in 0..WHEELS {
            // The speed this wheel's centre must move along x for its pivot
            // to move at the base speed: the rocker swings it fore and aft.
            let b = if swing && base[i] != 0.0 {
                let b = base[i] + axr[i];
                if b.signum() == base[i].signum() {
                    b
                } else {
                    0.0
                }
            } else {
                base[i]
            };
            let vz_used = if paper_mode && !prediction.enabled && !previewed[i] {
                vz[i]
            } else {
                used[i] * b
            };
            let (v, clamped) = eq5(vz_used, b, self.tan_max);
            cmd[i] = if base[i] == 0.0 { 0.0 } else { v };
            if clamped {
                out.flags |= flags::SLOPE_CLAMPED;
            }
        }
        out.slope = used;
    }

    /// Start a side's memory, so that anchoring holds from the first step
    /// (also for a rover that starts on a ramp or on an obstacle): the
    /// ground is the plane [`seed_plane`] finds, from a little behind the
    /// trailing wheel (so that its first reads and slope fits find ground)
    /// to the leading wheel. A wheel off that plane stands on an obstacle
    /// whose shape is unknown; it is written as a ramp to the wheel's
    /// height over the distance a wheel of radius r rolls to climb a step
    /// of that height, `sqrt(2 r p)` (on both sides of a trailing wheel,
    /// which may be on either flank).
    fn seed_memory(
        &mut self,
        side: usize,
        lead: usize,
        trail: usize,
        ax: &[f64; WHEELS],
        track: &[f64; WHEELS],
    ) {
        let cfg = &self.cfg;
        let odo = self.odometry_m[side];
        let (xt, xl) = (odo + ax[trail], odo + ax[lead]);
        let span = xl - xt;
        if span.abs() < 1e-6 {
            return;
        }
        let plane = seed_plane(ax, track, cfg.geometry.track_m);
        let dir = span.signum();
        let grad = (plane[lead] - plane[trail]) / span;
        let at = |x: f64| (x, plane[trail] + grad * (x - xt));
        let ramp = |i: usize| {
            let p = (track[i] - plane[i]).abs();
            // max then min, not clamp: clamp panics if the bounds cross (a
            // wheelbase under 6.7 cells), this takes the upper one.
            dir * (2.0 * cfg.geometry.wheel_radius_m * p)
                .sqrt()
                .max(2.0 * cfg.preview.cell_m)
                .min(0.3 * span.abs())
        };
        let x0 = xt - dir * (cfg.preview.baseline_m + 3.0 * cfg.preview.cell_m);
        let mut pts = [(0.0, 0.0); 6];
        let mut n = 0;
        let mut push = |p: (f64, f64)| {
            pts[n] = p;
            n += 1;
        };
        if track[trail] == plane[trail] {
            push(at(x0));
            push((xt, track[trail]));
        } else {
            let r = ramp(trail);
            push(at(x0 - r));
            push(at(xt - r));
            push((xt, track[trail]));
            push(at(xt + r));
        }
        if track[lead] != plane[lead] {
            push(at(xl - ramp(lead)));
        }
        push((xl, track[lead]));
        for w in pts[..n].windows(2) {
            self.memory[side].write_line(w[0], w[1]);
        }
    }

    /// Correct the leading wheels' vertical velocities with the trailing
    /// wheels' recorded ground. A trailing wheel's true vertical velocity
    /// is M'(x_trail) ẋ_trail (M: the profile its leading wheel recorded);
    /// the estimator's differs from it by the estimator's common error,
    /// which is then taken off the leading wheels too. Equivalently, the
    /// leading wheel's height is M(x_trail) plus the exact kinematic height
    /// difference of the two wheels.
    fn anchor(
        &mut self,
        dt: f64,
        ax: &[f64; WHEELS],
        axr: &[f64; WHEELS],
        base: &[f64; WHEELS],
        vz: &mut [f64; WHEELS],
    ) {
        let mut err = [0.0; 2];
        let mut n = 0.0;
        let mut leads = [None; 2];
        for side in 0..2 {
            let Some((lead, trail)) = lead_trail(side, base) else {
                continue;
            };
            let x_trail = self.odometry_m[side] + ax[trail];
            let half = 0.5 * self.cfg.preview.baseline_m;
            if let Some(m) = self.memory[side].slope(0, x_trail, half) {
                let v_trail = self.progress[side].unwrap_or(base[trail]) + axr[trail];
                err[side] = vz[trail] - m * v_trail;
                leads[side] = Some(lead);
                n += 1.0;
            }
        }
        if n == 0.0 {
            return;
        }
        // The estimator's error is one vertical velocity shared by all
        // wheels (its ground-plane offset rate): average the sides, then
        // smooth it, since each side's reading carries the IMU's noise twice.
        let tau = self.cfg.preview.anchor_tau_s;
        let alpha = if tau <= 0.0 {
            1.0
        } else if dt == self.anchor_cache.0 {
            self.anchor_cache.1
        } else {
            let alpha = 1.0 - (-dt / tau).exp();
            self.anchor_cache = (dt, alpha);
            alpha
        };
        // n is 1 or 2: a multiply, exactly the division.
        let common = (err[0] + err[1]) * if n == 2.0 { 0.5 } else { 1.0 };
        self.anchor_err += alpha * (common - self.anchor_err);
        for lead in leads.into_iter().flatten() {
            vz[lead] -= self.anchor_err;
        }
    }

    /// Each side's pivot speed along x, m/s (signed), and its wheels' path
    /// slopes (dz/dx) into `s`.
    ///
    /// Each wheel rolls along its path at its surface speed `w`, so over
    /// the ground it moves along x at `w / sqrt(1 + s²)`. Both wheels of a
    /// rocker are tied to one pivot; skid steer drags them to the mean of
    /// those speeds. The rocker's swing also moves each wheel fore and aft
    /// relative to the pivot, at `ȧx` (from the kinematic model), so wheel
    /// `i` moves at `p + ȧx_i` and its slope is `vz_i / (p + ȧx_i)`, with
    /// `p = mean(w / sqrt(1 + s²)) - mean(ȧx)`: a fixed point, warm-started
    /// from the last step.
    ///
    /// The vertical velocities are least-squares rates over the derivative's
    /// window, so the slopes divide them by the wheels' speeds over the same
    /// window (their means, `mean`), not by the newest ones. Dividing by the
    /// newest speed closes a loop within one step (a faster wheel measures a
    /// smaller slope and is slowed, and the prediction amplifies the
    /// alternation): on a 45° ramp the commands alternated from step to
    /// step, and on a 55° one by ±0.1 m/s. Returns the pivot's speed now
    /// (from the newest speeds), for the odometry; the window's pivot speed
    /// is kept for the anchor.
    fn pivot_speeds(
        &mut self,
        vz: &[f64; WHEELS],
        axr: &[f64; WHEELS],
        mean: &[f64; 12],
        s: &mut [f64; WHEELS],
    ) -> [f64; 2] {
        // Both sides at once, lane by lane: two independent chains of
        // divisions and square roots overlap (the arithmetic of each side is
        // exactly that of one side alone).
        const F: [usize; 2] = [0, 1];
        const R: [usize; 2] = [2, 3];
        let t = self.tan_max;
        let pick = |a: &[f64; WHEELS], idx: [usize; 2]| [a[idx[0]], a[idx[1]]];
        let (vf, vr) = (pick(vz, F), pick(vz, R));
        let (af, ar) = (pick(axr, F), pick(axr, R));
        // The wheels' speeds over the derivative's window, the same window
        // the vertical velocities come from (see the doc above).
        let wf = [mean[2 * WHEELS], mean[2 * WHEELS + 1]];
        let wr = [mean[2 * WHEELS + 2], mean[2 * WHEELS + 3]];
        let swing = lanes(|k| 0.5 * (af[k] + ar[k]));
        let mut p = [0.0; 2];
        for k in 0..2 {
            p[k] = match self.progress[k] {
                Some(p) => p,
                None => 0.5 * (wf[k] + wr[k]) - swing[k],
            };
        }
        let cos_max = self.cos_max;
        let cosines = |p: [f64; 2]| {
            (
                path_cos(vf, lanes(|k| p[k] + af[k]), t, cos_max),
                path_cos(vr, lanes(|k| p[k] + ar[k]), t, cos_max),
            )
        };
        for _ in 0..2 {
            let (cf, cr) = cosines(p);
            p = lanes(|k| 0.5 * (wf[k] * cf[k] + wr[k] * cr[k]) - swing[k]);
        }
        let sf = path_slopes(vf, lanes(|k| p[k] + af[k]), t);
        let sr = path_slopes(vr, lanes(|k| p[k] + ar[k]), t);
        for k in 0..2 {
            s[F[k]] = sf[k];
            s[R[k]] = sr[k];
            self.progress[k] = Some(p[k]);
        }
        // The pivot's speed now, for the odometry: the newest speeds.
        let w = self.wheel_speed;
        let (cf, cr) = cosines(p);
        lanes(|k| 0.5 * (w[F[k]] * cf[k] + w[R[k]] * cr[k]) - swing[k])
    }

    /// Advance the drive model by one step: the speed each wheel really had
    /// over the step that just ended.
    fn update_wheel_speed(&mut self, dt: f64) {
        if let Some(m) = self.measured.take() {
            self.wheel_speed = m;
            return;
        }
        let a = &self.cfg.actuator;
        let n = MAX_DELAY_STEPS + 1;
        let back = 1 + a.delay_steps.min(MAX_DELAY_STEPS);
        let k = if self.history_head >= back {
            self.history_head - back
        } else {
            self.history_head + n - back
        };
        let u = self.history[k];
        let alpha = if a.tau_s <= 0.0 {
            1.0
        } else if dt == self.lag_cache.0 {
            self.lag_cache.1
        } else {
            let alpha = 1.0 - (-dt / a.tau_s).exp();
            self.lag_cache = (dt, alpha);
            alpha
        };
        for (w, ui) in self.wheel_speed.iter_mut().zip(u) {
            *w += alpha * (ui - *w);
        }
    }

    /// Apply the speed limit, and the rate limit over the time since the
    /// last command (at the very first command that time is unknown and
    /// taken as zero, so a rate-limited controller starts from standstill).
    /// Records the command. Returns whether a limit acted.
    fn apply_limits(&mut self, cmd: &mut [f64; WHEELS], utime: i64) -> bool {
        let step = if self.max_step_rate.is_infinite() {
            f64::INFINITY
        } else {
            let dt = self
                .last_cmd_utime
                .map_or(0.0, |u| ((utime - u) as f64 * 1e-6).max(0.0));
            self.max_step_rate * dt
        };
        let mut hit = false;
        for (i, c) in cmd.iter_mut().enumerate() {
            let (v, h) = limit(
                *c,
                self.prev_cmd[i],
                self.cfg.compensation.max_speed_mps,
                step,
            );
            *c = v;
            hit |= h;
        }
        self.prev_cmd = *cmd;
        self.last_cmd_utime = Some(utime);
        self.history[self.history_head] = *cmd;
        self.history_head += 1;
        if self.history_head == MAX_DELAY_STEPS + 1 {
            self.history_head = 0;
        }
        hit
    }

    /// Command the base speeds with no compensation (a stale sensor) at
    /// time `utime` (µs, the clock of the samples), with the speed and rate
    /// limits. The sensor history is dropped, so no old sample is ever used
    /// for compensation.
    pub fn command_base(&mut self, utime: i64, forward: f64, yaw_rate: f64) -> [f64; WHEELS] {
        self.reset();
        let mut cmd = if forward.is_finite() && yaw_rate.is_finite() {
            base_speeds(&self.cfg.geometry, forward, yaw_rate)
        } else {
            [0.0; WHEELS]
        };
        self.apply_limits(&mut cmd, utime);
        cmd
    }

    /// Ramp every wheel towards zero at the acceleration limit (at once if
    /// there is none) at time `utime` (µs), dropping the sensor history.
    pub fn ramp_to_zero(&mut self, utime: i64) -> [f64; WHEELS] {
        self.reset();
        let mut cmd = [0.0; WHEELS];
        self.apply_limits(&mut cmd, utime);
        cmd
    }
}
