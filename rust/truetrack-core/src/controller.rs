//! The feedforward controller: one call per sensor step, fixed-size state,
//! no allocation, no clock. Time comes from the samples' `utime`.

use thiserror::Error;

use crate::anchor::Anchor;
use crate::attitude::AttitudeFilter;
use crate::avx::Avx;
use crate::compensation::{base_speeds, debias, eq5_each, height_noise_var, same_sign};
use crate::config::{
    CompensationMode, ConfigError, ControllerConfig, REFERENCE_NOISE_DEG, REFERENCE_PERIOD_S,
};
use crate::derivative::Derivative;
use crate::drive_model::DriveModel;
use crate::estimator::{Estimator, EstimatorKind};
use crate::flags;
use crate::geometry::WHEELS;
use crate::heading::{HeadingConfig, HeadingHold};
use crate::instruction_set::InstructionSet;
use crate::kinematics::Arm;
use crate::noise::NoiseEstimator;
use crate::prediction::Prediction;
use crate::preview::{travel, EachSide, Forward, Preview, Reverse};
use crate::rate_limit::RateLimit;
use crate::rocker_zero::RockerZero;
use crate::slope::{paper_slopes, Progress};
use crate::span_gate::SpanGate;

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
    /// Distance each side's pivot has moved along x (left, right), m,
    /// since the controller started: its slope-aware odometry, from the
    /// wheels' speeds and their paths' slopes.
    pub odometry_m: [f64; 2],
    /// What is left of the rocker encoder's zero error, learned while
    /// driving ([`crate::rocker_zero`]), rad: taken off the rocker angle
    /// after `sensors.rocker_zero_deg`.
    pub rocker_zero_learned: f64,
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

/// The controller.
#[derive(Debug, Clone)]
pub struct Controller {
    cfg: ControllerConfig,
    /// Stage 1, kinematics: wheel heights and along-track offsets.
    arm: Arm,
    /// The attitude: its noise, measured; the gyro's; the fusion with the
    /// gyro; the sample period, s, smoothed (0 before the second sample);
    /// body rates for the next step, rad/s.
    noise: NoiseEstimator<2>,
    rate_noise: NoiseEstimator<3>,
    fusion: AttitudeFilter,
    period_s: f64,
    rates: Option<[f64; 3]>,
    /// The sensors' zeros, rad: IMU roll, IMU pitch, rocker.
    zeros: [f64; 3],
    /// What is left of the rocker's zero error, learned.
    rocker_zero: RockerZero,
    /// Heading hold.
    heading: HeadingHold,
    /// Stage 2, the ground plane.
    estimator: Estimator,
    /// Stage 3, rates: tracked heights (0..4) and along-track offsets
    /// (4..8), with their rates; the wheel speeds (8..12), only averaged.
    derivative: Derivative<12, 8>,
    /// Whether the derivative's span stays, from the attitude noise.
    span_gate: SpanGate,
    /// A height's noise variance per rad² of attitude noise variance (0
    /// without the bias correction).
    height_gain: f64,
    /// What the drives did.
    drives: DriveModel,
    /// Stage 4, slopes and progress.
    progress: Progress,
    tan_max: f64,
    /// Stage 5, prediction.
    prediction: Prediction,
    /// Stage 6, preview and its anchor.
    preview: Preview,
    anchor: Anchor,
    /// Stage 8, limits.
    limits: RateLimit,
    epoch: Option<i64>,
    prev_utime: i64,
    /// The copy of the step that runs.
    isa: InstructionSet,
}

/// What the compensation stages give the step's output: each wheel's
/// vertical velocity and path slope, each side's odometry, and the flags
/// they raised (all zero on a first step, which has no rate yet).
#[derive(Debug, Clone, Copy, Default)]
struct Compensated {
    /// m/s, FL, FR, RL, RR.
    vertical_velocity: [f64; WHEELS],
    /// dz/dx, FL, FR, RL, RR.
    slope: [f64; WHEELS],
    /// Each side's distance travelled, m.
    odometry_m: [f64; 2],
    flags: u32,
}

/// The bias correction again, with each wheel's own share `k` of the
/// noise variance `var` ((m/s)²) on its rate (m/s): out of line and cold,
/// since only the ground set followed over time knows the shares. Returns
/// the flag that says so (raised here, so that the usual path pays
/// nothing for it).
#[cold]
#[inline(never)]
fn debias_each(vz: &mut [f64; WHEELS], rate: &[f64], var: f64, k: &[f64; WHEELS]) -> u32 {
    for i in 0..WHEELS {
        vz[i] = debias(rate[i], var * k[i]);
    }
    flags::GROUND_SET_FOLLOWED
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
            noise: NoiseEstimator::new(REFERENCE_NOISE_DEG.to_radians(), NOISE_TAU_S),
            rate_noise: NoiseEstimator::new(0.0, NOISE_TAU_S),
            fusion: AttitudeFilter::new(cfg.gyro.tau_s),
            period_s: 0.0,
            rates: None,
            zeros: [
                cfg.sensors.imu_roll_offset_deg.to_radians(),
                cfg.sensors.imu_pitch_offset_deg.to_radians(),
                cfg.sensors.rocker_zero_deg.to_radians(),
            ],
            rocker_zero: RockerZero::new(&cfg.geometry, cfg.sensors.rocker_zero_learn_m),
            heading: HeadingHold::new(cfg.heading),
            estimator: Estimator::for_geometry(cfg.estimator, &cfg.geometry),
            derivative: Derivative::new(d.window, d.window_s),
            span_gate: SpanGate::NONE,
            height_gain,
            drives: DriveModel::new(cfg.actuator),
            progress: Progress::new(tan_max),
            tan_max,
            prediction: Prediction::default(),
            preview: Preview::new(cfg.preview.cell_m),
            anchor: Anchor::default(),
            limits: RateLimit::new(c.max_accel_mps2),
            epoch: None,
            prev_utime: 0,
            isa: InstructionSet::detect(),
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// The rocker encoder's zero in use, degrees: the configured one plus
    /// what was learned while driving ([`crate::rocker_zero`]).
    pub fn rocker_zero_deg(&self) -> f64 {
        (self.zeros[2] + self.rocker_zero.learned()).to_degrees()
    }

    /// The last command, m/s.
    pub fn last_command(&self) -> [f64; WHEELS] {
        self.limits.last()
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
        self.preview.clear();
        self.epoch = None;
        self.prediction.reset();
        self.progress.reset();
        self.anchor.reset();
        self.rocker_zero.restart();
    }

    /// Record `cmd` as the last command, sent at sample time `utime` (µs):
    /// a supervisor that published something else than the controller's
    /// last output (a guard, a stop) tells it, so that its rate limit
    /// starts from what the wheels were actually given.
    pub fn sync_command(&mut self, cmd: [f64; WHEELS], utime: i64) {
        self.limits.sync(cmd, utime);
    }

    /// Give the measured wheel surface speeds (m/s) for the next step; they
    /// replace the drive model's estimate for that step.
    pub fn set_measured_wheel_speeds(&mut self, v: [f64; WHEELS]) {
        self.drives.set_measured(v);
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

    #[inline(always)]
    fn validate(&self, s: &Sample) -> Result<f64, StepError> {
        let l = &self.cfg.limits;
        // The usual case, in one pass: every field within its (finite)
        // limit, which NaN and ±∞ never are. Anything else takes the field
        // by field checks below, which name what is wrong.
        let within = s.roll.to_degrees().abs() <= l.max_roll_deg
            && s.pitch.to_degrees().abs() <= l.max_pitch_deg
            && s.rocker.to_degrees().abs() <= l.max_rocker_deg
            && s.forward.abs() <= l.max_forward_mps
            && s.yaw_rate.abs() <= l.max_yaw_rate;
        if !within {
            self.reject(s)?;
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

    /// Why a sample's fields are not all within their limits: the first
    /// that is not finite, else the first out of range.
    #[cold]
    fn reject(&self, s: &Sample) -> Result<(), StepError> {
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
        Ok(())
    }

    /// The copy of the step that runs ([`crate::instruction_set`]): the
    /// fastest this CPU has, unless set.
    pub fn instruction_set(&self) -> InstructionSet {
        self.isa
    }

    /// Run the step's copy for `isa` from now on (a benchmark or a test
    /// comparing the two). One this CPU does not have is refused, and
    /// nothing changes.
    pub fn set_instruction_set(&mut self, isa: InstructionSet) -> bool {
        if isa.available() {
            self.isa = isa;
        }
        self.isa == isa
    }

    /// Run one step. On error nothing inside the controller changes.
    pub fn step(&mut self, s: &Sample) -> Result<Output, StepError> {
        #[cfg(target_arch = "x86_64")]
        if self.isa == InstructionSet::Avx {
            // SAFETY: `isa` is `Avx` only where the CPU was found to have
            // AVX (`new` and `set_instruction_set` check it).
            return unsafe { self.step_avx(s) };
        }
        self.step_baseline(s)
    }

    /// The step compiled for the baseline.
    #[inline(never)]
    fn step_baseline(&mut self, s: &Sample) -> Result<Output, StepError> {
        self.step_in_place(s, None)
    }

    /// The step compiled with AVX.
    ///
    /// # Safety
    ///
    /// The CPU must have AVX ([`InstructionSet::available`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn step_avx(&mut self, s: &Sample) -> Result<Output, StepError> {
        // SAFETY: the caller's contract: the CPU has AVX.
        let avx = unsafe { Avx::new_unchecked() };
        self.step_in_place(s, Some(avx))
    }

    /// The step's body, compiled into each caller: into `step_avx` with
    /// AVX (and its kernels, `avx`), into `step_baseline` without.
    #[inline(always)]
    fn step_in_place(&mut self, s: &Sample, avx: Option<Avx>) -> Result<Output, StepError> {
        let dt = self.validate(s)?;
        // The sensors' zeros (0 unless calibrated: then exactly the sample).
        let z = self.zeros;
        let learned = self.rocker_zero.learned();
        let corrected;
        let s = if z == [0.0; 3] && learned == 0.0 {
            s
        } else {
            corrected = Sample {
                roll: s.roll - z[0],
                pitch: s.pitch - z[1],
                rocker: s.rocker - z[2] - learned,
                ..*s
            };
            &corrected
        };
        let epoch = *self.epoch.get_or_insert(s.utime);
        let t = (s.utime - epoch) as f64 * 1e-6;
        let (attitude, noise, noise_var, rate_noise, rates) = self.attitude(t, s, dt);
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
            .heights_and_x_with(self.cfg.kinematics, roll, pitch, s.rocker, avx);
        if self.cfg.sensors.learn_rocker_zero
            && dt > 0.0
            && self
                .rocker_zero
                .update(&h, roll, pitch, s.rocker, s.forward * dt)
        {
            // What was recorded with the old zero climbs by its error every
            // wheelbase: start the recording afresh.
            self.preview.clear();
        }
        // The noise of the attitude in use: the fused one's when fused.
        let used_noise = if fused {
            self.fusion.fused_noise(noise, rate_noise, self.period_s)
        } else {
            noise
        };
        let est = self.estimator.update_with(&h, dt, used_noise, avx);
        self.drives.update(dt);
        let mut series = [0.0; 12];
        series[..WHEELS].copy_from_slice(&est.track);
        series[WHEELS..2 * WHEELS].copy_from_slice(&ax);
        series[2 * WHEELS..].copy_from_slice(&self.drives.speeds());
        self.derivative.push(t, &series);
        let base = base_speeds(&self.cfg.geometry, s.forward, s.yaw_rate + hold.rate);
        let mut raised = 0;
        if fused {
            raised |= flags::GYRO;
        }
        if hold.active {
            raised |= flags::HEADING;
        }
        let mut cmd = base;
        let mut comp = Compensated::default();
        match self.derivative.slope() {
            None => raised |= flags::FIRST_STEP,
            Some(slope) => {
                // The attitude's variance as measured (not the square of
                // its root: the root is off the way to the rates), or the
                // fused attitude's.
                let used_var = if fused {
                    used_noise * used_noise
                } else {
                    noise_var
                };
                let var = self.height_gain * used_var;
                comp = self.compensate(&slope, var, &est.track, &ax, &base, t, dt, avx, &mut cmd);
                raised |= comp.flags;
            }
        }
        if self.apply_limits(&mut cmd, s.utime, avx) {
            raised |= flags::LIMITED;
        }
        self.prev_utime = s.utime;
        // Built in one expression at the end, so that it is written where
        // the caller receives it, with no copy of the whole.
        Ok(Output {
            wheel_velocity: cmd,
            base_velocity: base,
            kinematic_height: h,
            pseudo_height: est.display,
            vertical_velocity: comp.vertical_velocity,
            slope: comp.slope,
            reference: est.reference,
            ground_set: est.ground_set,
            estimator: self.estimator.kind(),
            flags: raised,
            dt_s: dt,
            angle_noise_rad: noise,
            window_s: self.derivative.span(),
            rate_noise_rad_s: rate_noise,
            attitude,
            yaw_correction: hold.rate,
            heading_error: hold.error,
            odometry_m: comp.odometry_m,
            rocker_zero_learned: self.rocker_zero.learned(),
        })
    }

    /// This step's roll and pitch (fused with the gyro's rates when they
    /// came), the attitude's noise (measured or configured) and the gyro's
    /// (rad RMS per sample, rad/s), and the gyro's rates if used; sets
    /// the derivative's span for them.
    #[inline(always)]
    fn attitude(
        &mut self,
        t: f64,
        s: &Sample,
        dt: f64,
    ) -> ([f64; 2], f64, f64, f64, Option<[f64; 3]>) {
        let d = &self.cfg.derivative;
        // The noise (rad RMS) and its square (rad²).
        let (noise, noise_var) = match d.angle_noise_deg {
            Some(deg) => {
                let n = deg.to_radians();
                (n, n * n)
            }
            None => {
                let v = self.noise.update_variance(t, [s.roll, s.pitch]);
                (v.sqrt(), v)
            }
        };
        if dt > 0.0 {
            self.period_s = if self.period_s > 0.0 {
                self.period_s + 0.1 * (dt - self.period_s)
            } else {
                dt
            };
        }
        let rates = self.rates.take().filter(|_| self.cfg.gyro.enabled);
        let now = self.derivative.span();
        let (attitude, rate_noise) = match rates {
            Some(r) => {
                let rn = self.rate_noise.update(t, r);
                let a = self.fusion.update([s.roll, s.pitch], r, dt);
                self.follow_span(self.cfg.gyro.window_s, now);
                (a, rn)
            }
            None => {
                self.fusion.reset();
                self.rate_noise.reset();
                let period = if self.period_s > 0.0 {
                    self.period_s
                } else {
                    REFERENCE_PERIOD_S
                };
                // Most steps, the gate tells that the span stays, from the
                // variance: the span's own arithmetic only where it cannot.
                // (NaN where the gate must not answer: a negative noise.)
                let gate_var = if noise >= 0.0 { noise_var } else { f64::NAN };
                if !self.span_gate.keeps(now, gate_var * period) {
                    self.follow_noise_span(noise, period, now);
                }
                ([s.roll, s.pitch], 0.0)
            }
        };
        (attitude, noise, noise_var, rate_noise, rates)
    }

    /// Follow `span` (s) from the derivative's span `now`, past the
    /// hysteresis: the estimate wanders by a few per cent, and each
    /// change of span can change the window's sample count, a step in the
    /// rate's lag. So the span moves only for a real change.
    #[inline(always)]
    fn follow_span(&mut self, span: f64, now: f64) {
        if (span - now).abs() > SPAN_HYSTERESIS * now {
            self.derivative.set_span(span);
        }
    }

    /// Follow the span the attitude noise calls for (`noise` rad RMS per
    /// sample at `period` s), and set the gate for the span then in use.
    /// Out of line: where the gate answers, no step comes here.
    #[cold]
    #[inline(never)]
    fn follow_noise_span(&mut self, noise: f64, period: f64, now: f64) {
        let span = self.cfg.derivative.span_for(noise, period);
        self.follow_span(span, now);
        self.span_gate = SpanGate::new(
            &self.cfg.derivative,
            SPAN_HYSTERESIS,
            self.derivative.span(),
        );
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn compensate(
        &mut self,
        slope: &crate::derivative::Slope<12>,
        height_var: f64,
        track: &[f64; WHEELS],
        ax: &[f64; WHEELS],
        base: &[f64; WHEELS],
        t: f64,
        dt: f64,
        avx: Option<Avx>,
        cmd: &mut [f64; WHEELS],
    ) -> Compensated {
        // The parts of the config this uses (not all of it: a step copies
        // no more than it needs).
        let (prediction, preview) = (self.cfg.prediction, self.cfg.preview);
        // By the window's `1 / sxx` (the derivative's, the same bits):
        // a division the variance need not wait for.
        let var = if height_var > 0.0 {
            height_var * (1.0 / slope.sxx)
        } else {
            0.0
        };
        let paper_mode = self.cfg.compensation.mode == CompensationMode::Paper;
        let swing = self.cfg.compensation.rocker_swing && !paper_mode;
        let mut raised = 0;
        let mut vz = [0.0; WHEELS];
        let mut axr = [0.0; WHEELS];
        for i in 0..WHEELS {
            vz[i] = debias(slope.rate[i], var);
        }
        if swing {
            axr.copy_from_slice(&slope.rate[WHEELS..2 * WHEELS]);
        }
        // Each wheel's own share of the noise, where the estimator knows it
        // (the ground set followed over time), out of line: the smooth
        // path pays one test for it.
        if let Some(k) = self.estimator.noise_scale() {
            raised = debias_each(&mut vz, &slope.rate, var, k);
        }
        // Stage 6a: the anchor corrects the leading wheels' rates.
        if preview.enabled && preview.anchor {
            let (cfg, progress) = (&self.cfg.preview, &self.progress);
            let (a, p) = (&mut self.anchor, &mut self.preview);
            match travel(base) {
                1 => a.apply::<Forward>(cfg, p, progress, dt, ax, &axr, base, avx, &mut vz),
                -1 => a.apply::<Reverse>(cfg, p, progress, dt, ax, &axr, base, avx, &mut vz),
                _ => a.apply::<EachSide>(cfg, p, progress, dt, ax, &axr, base, avx, &mut vz),
            }
        }
        // Stage 4: the slope of each wheel's path, dz/dx, from its vertical
        // velocity and its ground speed along x; and each side's pivot
        // speed.
        let mut s = [0.0; WHEELS];
        let pivot = if paper_mode {
            paper_slopes(&vz, base, &mut s)
        } else {
            let w = self.drives.speeds();
            self.progress
                .pivot_speeds(&vz, &axr, &slope.mean, w, avx, &mut s)
        };
        let odo = self.preview.advance(pivot, dt);
        // Stage 5: prediction.
        let mut used = self.prediction.apply(&prediction, t, s);
        // Stage 6b: preview.
        let mut previewed = [false; WHEELS];
        if preview.enabled {
            let (cfg, t_max, p) = (&self.cfg, self.tan_max, &mut self.preview);
            let (u, pv) = (&mut used, &mut previewed);
            // `travel` again (two comparisons): held from the anchor's
            // across the pivot speeds, it cost 69 instructions a step in
            // the compiler's layout.
            let any = match travel(base) {
                1 => p.apply::<Forward>(
                    cfg, t_max, base, pivot, odo, ax, &axr, track, dt, avx, u, pv,
                ),
                -1 => p.apply::<Reverse>(
                    cfg, t_max, base, pivot, odo, ax, &axr, track, dt, avx, u, pv,
                ),
                _ => p.apply::<EachSide>(
                    cfg, t_max, base, pivot, odo, ax, &axr, track, dt, avx, u, pv,
                ),
            };
            if any {
                raised |= flags::PREVIEW;
            }
        }
        // Stage 7: compensation. The four wheels in step, in selects: each
        // wheel's arithmetic is `eq5`'s, so that a vector unit runs them
        // as one.
        let keep_vz = paper_mode && !prediction.enabled;
        // The speed each wheel's centre must move along x for its pivot to
        // move at the base speed: the rocker swings it fore and aft. (The
        // config's choices are made once, outside the wheels' lanes.)
        let b: [f64; WHEELS] = if swing {
            std::array::from_fn(|i| {
                let swung = base[i] + axr[i];
                let swung = if same_sign(swung, base[i]) {
                    swung
                } else {
                    0.0
                };
                if base[i] != 0.0 {
                    swung
                } else {
                    base[i]
                }
            })
        } else {
            *base
        };
        let vz_used: [f64; WHEELS] = if keep_vz {
            std::array::from_fn(|i| if previewed[i] { used[i] * b[i] } else { vz[i] })
        } else {
            std::array::from_fn(|i| used[i] * b[i])
        };
        let (v, any_clamped) = match avx {
            Some(avx) => avx.eq5_each(&vz_used, &b, self.tan_max),
            None => eq5_each(&vz_used, &b, self.tan_max),
        };
        for i in 0..WHEELS {
            cmd[i] = if base[i] == 0.0 { 0.0 } else { v[i] };
        }
        if any_clamped {
            raised |= flags::SLOPE_CLAMPED;
        }
        Compensated {
            vertical_velocity: vz,
            slope: used,
            odometry_m: self.preview.odometry_m(),
            flags: raised,
        }
    }

    /// Stage 8: the speed and rate limits; records the command. Returns
    /// whether a limit acted.
    #[inline(always)]
    fn apply_limits(&mut self, cmd: &mut [f64; WHEELS], utime: i64, avx: Option<Avx>) -> bool {
        let max_speed = self.cfg.compensation.max_speed_mps;
        let hit = self.limits.apply_with(cmd, utime, max_speed, avx);
        self.drives.record(*cmd);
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
        self.apply_limits(&mut cmd, utime, None);
        cmd
    }

    /// Ramp every wheel towards zero at the acceleration limit (at once if
    /// there is none) at time `utime` (µs), dropping the sensor history.
    pub fn ramp_to_zero(&mut self, utime: i64) -> [f64; WHEELS] {
        self.reset();
        let mut cmd = [0.0; WHEELS];
        self.apply_limits(&mut cmd, utime, None);
        cmd
    }
}
