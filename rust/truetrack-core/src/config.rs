//! Typed controller configuration, its validation, and the two shipped
//! profiles (`paper` and `truetrack`).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::derivative::MAX_WINDOW;
use crate::estimator::{EstimatorConfig, EstimatorKind};
use crate::geometry::Geometry;
use crate::heading::HeadingConfig;
use crate::kinematics::KinematicModel;

/// A configuration value that cannot be used. `key` is the dotted config
/// path, for example `compensation.max_slope_deg`.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("invalid config `{key}`: {reason}")]
pub struct ConfigError {
    /// Dotted path of the offending key.
    pub key: &'static str,
    /// What is wrong with it.
    pub reason: String,
}

impl ConfigError {
    /// Build an error for `key`.
    pub fn invalid(key: &'static str, reason: impl Into<String>) -> Self {
        Self {
            key,
            reason: reason.into(),
        }
    }
}

/// How the vertical velocity turns into a wheel speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum CompensationMode {
    /// Eq. 5 as printed: `v = sqrt(vz² + v_d²)`, which assumes the wheel
    /// moved forward at exactly `v_d` (the paper's assumption 3).
    Paper,
    /// Forward progress from the wheels: the slope is `vz / h`, where `h`
    /// is the wheel's horizontal speed estimated from its own surface speed
    /// (`h = sqrt(w² - vz²)`), and the command is `v_d sqrt(1 + slope²)`.
    /// Eq. 5 converges to the same speed only over several steps, because an
    /// under-compensated wheel climbs slower and so measures a smaller vz.
    #[default]
    Slope,
}

/// Derivative settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DerivativeConfig {
    /// Samples in the least-squares window (the most, when `window_s` is
    /// set); 2 with `window_s = 0` is the paper's difference.
    pub window: usize,
    /// Time span of the window, s (0: `window` samples, whatever their
    /// span). A span keeps the filter's lag and noise the same at any
    /// control rate. With `adaptive_span`, this is the span at
    /// [`REFERENCE_NOISE_DEG`] and 20 Hz, and the span in use follows the
    /// measured noise.
    pub window_s: f64,
    /// Subtract the noise's expected contribution to `vz²` (see
    /// [`crate::compensation`]).
    pub noise_bias_correction: bool,
    /// RMS noise of the roll and pitch samples, degrees, if known. Unset
    /// (the default), the controller measures it online from the samples
    /// ([`crate::noise`]) and reports it (`Output::angle_noise_rad`). Set,
    /// that value is used as it is.
    pub angle_noise_deg: Option<f64>,
    /// Follow the attitude noise with the window's span: `window_s` is
    /// right for [`REFERENCE_NOISE_DEG`] at 20 Hz, and the span scales
    /// with the square root of the noise's density, within
    /// `min_window_s..=max_window_s` (see [`DerivativeConfig::span_for`]).
    pub adaptive_span: bool,
    /// Shortest span the adaptation may choose, s.
    pub min_window_s: f64,
    /// Longest span the adaptation may choose, s.
    pub max_window_s: f64,
}

/// The attitude noise `derivative.window_s` is chosen for, degrees RMS
/// per sample at [`REFERENCE_PERIOD_S`].
pub const REFERENCE_NOISE_DEG: f64 = 0.1;

/// The sample period of [`REFERENCE_NOISE_DEG`], s (20 Hz).
pub const REFERENCE_PERIOD_S: f64 = 0.05;

impl DerivativeConfig {
    /// The window's span for an attitude noise of `noise_rad` RMS per
    /// sample at a sample period of `dt_s`, s.
    ///
    /// White noise of RMS `σ` at period `dt` has the density `σ² dt`; a
    /// least-squares rate over a span `T` has the variance `12 σ² dt / T³`.
    /// Holding that variance fixed would lengthen the span as `σ^(2/3)`,
    /// but a longer span also lags and rounds the ramps' edges, so the
    /// best span grows more slowly. Over the tuning seeds (the trapezoid
    /// at 0.1-0.8°, the field trapezoid and rough ground) it grows as the
    /// square root of `σ √dt`: 0.2 s at 0.1°, 0.35 s at 0.3° and 0.45 s
    /// at 0.5°, at 20 Hz; at no noise, the shortest span.
    pub fn span_for(&self, noise_rad: f64, dt_s: f64) -> f64 {
        if !self.adaptive_span || self.window_s <= 0.0 {
            return self.window_s;
        }
        let density = noise_rad.to_degrees() * (dt_s / REFERENCE_PERIOD_S).max(0.0).sqrt();
        let span = self.window_s * (density / REFERENCE_NOISE_DEG).sqrt();
        span.max(self.min_window_s).min(self.max_window_s)
    }
}

impl Default for DerivativeConfig {
    fn default() -> Self {
        Self {
            window: MAX_WINDOW,
            window_s: 0.2,
            noise_bias_correction: true,
            angle_noise_deg: None,
            adaptive_span: true,
            min_window_s: 0.2,
            max_window_s: 0.5,
        }
    }
}

/// The sensors' zeros: what the IMU reads on level ground (its mounting)
/// and what the rocker encoder reads with the rocker level. Each is taken
/// off every sample before anything else. `truetrack calibrate LOG`
/// measures them from a drive on level ground.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// IMU roll on level ground, degrees.
    pub imu_roll_offset_deg: f64,
    /// IMU pitch on level ground, degrees.
    pub imu_pitch_offset_deg: f64,
    /// Rocker encoder reading with the rocker level, degrees.
    pub rocker_zero_deg: f64,
    /// Learn what is left of the rocker's zero error while driving, from a
    /// twist of the wheel heights that stays the same over more than a
    /// wheelbase ([`crate::rocker_zero`]), up to 3°.
    pub learn_rocker_zero: bool,
    /// The travel over which the learned zero follows, m.
    pub rocker_zero_learn_m: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            imu_roll_offset_deg: 0.0,
            imu_pitch_offset_deg: 0.0,
            rocker_zero_deg: 0.0,
            learn_rocker_zero: true,
            rocker_zero_learn_m: 1.0,
        }
    }
}

/// Use of the IMU's gyro, when samples come with body rates
/// ([`crate::Controller::set_body_rates`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GyroConfig {
    /// Fuse the body rates into roll and pitch ([`crate::attitude`]).
    pub enabled: bool,
    /// Crossover time constant of the fusion, s: the gyro rules below it,
    /// the angles above.
    pub tau_s: f64,
    /// The derivative's span while the gyro is used, s.
    pub window_s: f64,
}

impl Default for GyroConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            tau_s: 3.0,
            window_s: 0.2,
        }
    }
}

/// Compensation and output limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CompensationConfig {
    /// Eq. 5 or slope-based.
    pub mode: CompensationMode,
    /// Steepest slope compensated, degrees, in (0, 90]. 90 disables the clamp.
    pub max_slope_deg: f64,
    /// Largest wheel surface speed commanded, m/s.
    pub max_speed_mps: f64,
    /// Largest change of a wheel's command, m/s²; 0 disables the limit.
    pub max_accel_mps2: f64,
    /// Rocker-swing compensation (slope mode only): as the rocker turns,
    /// each wheel moves fore and aft relative to the chassis (the kinematic
    /// model gives how fast). Use that in the wheel's ground speed when
    /// measuring its slope, and command each wheel the speed its own centre
    /// must move, so that the chassis, not the wheels' mean, keeps v_d.
    pub rocker_swing: bool,
}

impl Default for CompensationConfig {
    fn default() -> Self {
        Self {
            mode: CompensationMode::Slope,
            max_slope_deg: 60.0,
            max_speed_mps: 0.5,
            max_accel_mps2: 2.0,
            rocker_swing: true,
        }
    }
}

/// Prediction of the slope, against the paper's one-step delay and the
/// derivative's lag: the slope is extrapolated along its rate of change.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictionConfig {
    /// On or off.
    pub enabled: bool,
    /// How far ahead, s (0.08 s is 1.6 steps at 20 Hz).
    pub horizon_s: f64,
    /// Shortest span the slope's rate of change is measured over, s (one
    /// step at 20 Hz; several at higher rates).
    pub rate_span_s: f64,
}

impl Default for PredictionConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            horizon_s: 0.08,
            rate_span_s: 0.05,
        }
    }
}

/// Rear-wheel preview from the front wheel's measured terrain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PreviewConfig {
    /// On or off.
    pub enabled: bool,
    /// Memory cell length, m.
    pub cell_m: f64,
    /// Length of ground the trailing wheel's slope is fitted over, m:
    /// longer is less noisy, shorter follows sharp edges more closely.
    pub baseline_m: f64,
    /// How far ahead in time the trailing wheel looks, s: the drives' lag and
    /// transport delay, so that the command meets the ground it was meant
    /// for.
    pub lead_s: f64,
    /// Anchor the leading wheel's height to the recorded profile under the
    /// trailing wheel: the leading wheel's height is that ground height plus
    /// the (exact, kinematic) height difference between the two, so the
    /// ground-plane estimator's common-mode error, which no estimator can
    /// avoid on ground with no plane, drops out once the trailing wheel is
    /// on recorded ground.
    pub anchor: bool,
    /// Time constant of the smoothing of the anchor's correction, s (0:
    /// none).
    pub anchor_tau_s: f64,
}

impl Default for PreviewConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            cell_m: 0.005,
            baseline_m: 0.045,
            lead_s: 0.08,
            anchor: true,
            anchor_tau_s: 0.12,
        }
    }
}

/// What the controller assumes about the drives, to estimate each wheel's
/// real surface speed from its past commands (when no measured speed is
/// given).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorConfig {
    /// First-order time constant of the drive's velocity loop, s (0 = ideal).
    pub tau_s: f64,
    /// Whole steps between a command and its effect.
    pub delay_steps: usize,
}

impl Default for ActuatorConfig {
    fn default() -> Self {
        Self {
            tau_s: 0.1,
            delay_steps: 1,
        }
    }
}

/// Largest delay the actuator model holds, steps.
pub const MAX_DELAY_STEPS: usize = 8;

/// Physical ranges for inputs. Anything outside is rejected.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InputLimits {
    /// |roll| limit, degrees.
    pub max_roll_deg: f64,
    /// |pitch| limit, degrees.
    pub max_pitch_deg: f64,
    /// |rocker| limit, degrees.
    pub max_rocker_deg: f64,
    /// |forward velocity| limit, m/s.
    pub max_forward_mps: f64,
    /// |yaw rate| limit, rad/s.
    pub max_yaw_rate: f64,
    /// Longest time step accepted, s. A longer one is a gap: the step is
    /// rejected and the caller resets.
    pub max_dt_s: f64,
}

impl Default for InputLimits {
    fn default() -> Self {
        Self {
            max_roll_deg: 45.0,
            max_pitch_deg: 45.0,
            max_rocker_deg: 45.0,
            max_forward_mps: 2.0,
            max_yaw_rate: 3.0,
            max_dt_s: 0.5,
        }
    }
}

/// The whole controller configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Rover geometry.
    pub geometry: Geometry,
    /// Kinematic model form.
    pub kinematics: KinematicModel,
    /// Ground-plane estimator.
    pub estimator: EstimatorConfig,
    /// Vertical-velocity estimate.
    pub derivative: DerivativeConfig,
    /// The gyro, when there is one.
    pub gyro: GyroConfig,
    /// The sensors' zeros.
    pub sensors: SensorConfig,
    /// Heading hold (closed loop on the IMU's yaw; off by default).
    pub heading: HeadingConfig,
    /// Compensation and limits.
    pub compensation: CompensationConfig,
    /// One-step prediction.
    pub prediction: PredictionConfig,
    /// Rear-wheel preview.
    pub preview: PreviewConfig,
    /// Drive model.
    pub actuator: ActuatorConfig,
    /// Input ranges.
    pub limits: InputLimits,
}

/// A named, shipped configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// Exactly the paper's controller.
    Paper,
    /// truetrack's best settings.
    #[default]
    Truetrack,
}

impl Profile {
    /// Parse `paper` or `truetrack`.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "paper" => Some(Profile::Paper),
            "truetrack" => Some(Profile::Truetrack),
            _ => None,
        }
    }

    /// The name.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Paper => "paper",
            Profile::Truetrack => "truetrack",
        }
    }

    /// The configuration.
    pub fn config(self) -> ControllerConfig {
        match self {
            Profile::Paper => ControllerConfig::paper(),
            Profile::Truetrack => ControllerConfig::truetrack(),
        }
    }
}

impl ControllerConfig {
    /// The paper's controller: eqs. 1-4 (eq. 4 fixed), Algorithm 1 read on
    /// mean-centred heights, a two-point difference, eq. 5, and none of the
    /// improvements. No slope clamp, no acceleration limit and a 10 m/s
    /// speed limit, so the output is eq. 5 number for number.
    pub fn paper() -> Self {
        Self {
            geometry: Geometry::ORYX2,
            kinematics: KinematicModel::Paper,
            estimator: EstimatorConfig {
                kind: EstimatorKind::Paper,
                hypotheses: crate::hypotheses::HypothesesConfig {
                    enabled: false,
                    ..Default::default()
                },
                ..EstimatorConfig::default()
            },
            derivative: DerivativeConfig {
                window: 2,
                window_s: 0.0,
                noise_bias_correction: false,
                angle_noise_deg: Some(0.0),
                adaptive_span: false,
                min_window_s: 0.0,
                max_window_s: 0.0,
            },
            gyro: GyroConfig {
                enabled: false,
                ..GyroConfig::default()
            },
            heading: HeadingConfig::default(),
            sensors: SensorConfig {
                learn_rocker_zero: false,
                ..SensorConfig::default()
            },
            compensation: CompensationConfig {
                mode: CompensationMode::Paper,
                max_slope_deg: 90.0,
                max_speed_mps: 10.0,
                max_accel_mps2: 0.0,
                rocker_swing: false,
            },
            prediction: PredictionConfig {
                enabled: false,
                horizon_s: 0.05,
                rate_span_s: 0.05,
            },
            preview: PreviewConfig {
                enabled: false,
                ..PreviewConfig::default()
            },
            actuator: ActuatorConfig {
                tau_s: 0.0,
                delay_steps: 0,
            },
            limits: InputLimits::default(),
        }
    }

    /// truetrack's defaults (the same as `ControllerConfig::default()`).
    pub fn truetrack() -> Self {
        Self {
            kinematics: KinematicModel::Exact,
            ..Self::default()
        }
    }

    /// Check every value. The error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.geometry.validate()?;
        let e = &self.estimator;
        non_negative("estimator.hysteresis_m", e.hysteresis_m, 1.0)?;
        non_negative("estimator.agreement_mps", e.agreement_mps, 10.0)?;
        let h = &e.hypotheses;
        positive("estimator.hypotheses.excursion_mps", h.excursion_mps, 10.0)?;
        positive("estimator.hypotheses.model_noise_m", h.model_noise_m, 0.1)?;
        non_negative("estimator.hypotheses.switch_nats", h.switch_nats, 1000.0)?;
        non_negative("estimator.hypotheses.min_noise_deg", h.min_noise_deg, 10.0)?;
        non_negative("estimator.hypotheses.max_noise_deg", h.max_noise_deg, 10.0)?;
        let d = &self.derivative;
        if !(2..=crate::derivative::MAX_WINDOW).contains(&d.window) {
            return Err(ConfigError::invalid(
                "derivative.window",
                format!(
                    "{} samples; it must be 2 to {}",
                    d.window,
                    crate::derivative::MAX_WINDOW
                ),
            ));
        }
        non_negative("derivative.window_s", d.window_s, 5.0)?;
        if let Some(n) = d.angle_noise_deg {
            non_negative("derivative.angle_noise_deg", n, 10.0)?;
        }
        non_negative("derivative.min_window_s", d.min_window_s, 5.0)?;
        non_negative("derivative.max_window_s", d.max_window_s, 5.0)?;
        if d.adaptive_span && d.min_window_s > d.max_window_s {
            return Err(ConfigError::invalid(
                "derivative.min_window_s",
                format!(
                    "{} s is longer than max_window_s ({} s)",
                    d.min_window_s, d.max_window_s
                ),
            ));
        }
        let c = &self.compensation;
        if !(c.max_slope_deg.is_finite() && c.max_slope_deg > 0.0 && c.max_slope_deg <= 90.0) {
            return Err(ConfigError::invalid(
                "compensation.max_slope_deg",
                format!("{} must be in (0, 90] degrees", c.max_slope_deg),
            ));
        }
        positive("compensation.max_speed_mps", c.max_speed_mps, 100.0)?;
        non_negative("compensation.max_accel_mps2", c.max_accel_mps2, 1000.0)?;
        positive("gyro.tau_s", self.gyro.tau_s, 100.0)?;
        let z = &self.sensors;
        for (key, v) in [
            ("sensors.imu_roll_offset_deg", z.imu_roll_offset_deg),
            ("sensors.imu_pitch_offset_deg", z.imu_pitch_offset_deg),
            ("sensors.rocker_zero_deg", z.rocker_zero_deg),
        ] {
            if !(v.is_finite() && v.abs() <= 20.0) {
                return Err(ConfigError::invalid(
                    key,
                    format!("{v} is outside ±20 degrees"),
                ));
            }
        }
        positive("sensors.rocker_zero_learn_m", z.rocker_zero_learn_m, 1000.0)?;
        let h = &self.heading;
        non_negative("heading.kp", h.kp, 100.0)?;
        non_negative("heading.ki", h.ki, 100.0)?;
        non_negative("heading.kd", h.kd, 100.0)?;
        non_negative("heading.max_rate", h.max_rate, 3.0)?;
        non_negative("heading.deadband_deg", h.deadband_deg, 45.0)?;
        non_negative("gyro.window_s", self.gyro.window_s, 5.0)?;
        non_negative("prediction.horizon_s", self.prediction.horizon_s, 2.0)?;
        non_negative("prediction.rate_span_s", self.prediction.rate_span_s, 1.0)?;
        let p = &self.preview;
        positive("preview.cell_m", p.cell_m, 1.0)?;
        positive("preview.baseline_m", p.baseline_m, 1.0)?;
        non_negative("preview.lead_s", p.lead_s, 2.0)?;
        non_negative("preview.anchor_tau_s", p.anchor_tau_s, 10.0)?;
        if p.enabled && p.cell_m * crate::preview::CELLS as f64 <= 1.5 * self.geometry.wheelbase_m()
        {
            return Err(ConfigError::invalid(
                "preview.cell_m",
                format!(
                    "{} m cells hold {:.2} m of track, less than 1.5 wheelbases",
                    p.cell_m,
                    p.cell_m * crate::preview::CELLS as f64
                ),
            ));
        }
        non_negative("actuator.tau_s", self.actuator.tau_s, 10.0)?;
        if self.actuator.delay_steps > MAX_DELAY_STEPS {
            return Err(ConfigError::invalid(
                "actuator.delay_steps",
                format!(
                    "{} is more than {MAX_DELAY_STEPS}",
                    self.actuator.delay_steps
                ),
            ));
        }
        let l = &self.limits;
        angle("limits.max_roll_deg", l.max_roll_deg)?;
        angle("limits.max_pitch_deg", l.max_pitch_deg)?;
        angle("limits.max_rocker_deg", l.max_rocker_deg)?;
        positive("limits.max_forward_mps", l.max_forward_mps, 100.0)?;
        positive("limits.max_yaw_rate", l.max_yaw_rate, 100.0)?;
        positive("limits.max_dt_s", l.max_dt_s, 60.0)?;
        Ok(())
    }
}

fn positive(key: &'static str, v: f64, max: f64) -> Result<(), ConfigError> {
    if !(v.is_finite() && v > 0.0 && v <= max) {
        return Err(ConfigError::invalid(
            key,
            format!("{v} must be positive and at most {max}"),
        ));
    }
    Ok(())
}

fn non_negative(key: &'static str, v: f64, max: f64) -> Result<(), ConfigError> {
    if !(v.is_finite() && (0.0..=max).contains(&v)) {
        return Err(ConfigError::invalid(
            key,
            format!("{v} must be in [0, {max}]"),
        ));
    }
    Ok(())
}

fn angle(key: &'static str, v: f64) -> Result<(), ConfigError> {
    if !(v.is_finite() && v > 0.0 && v < 90.0) {
        return Err(ConfigError::invalid(
            key,
            format!("{v} must be in (0, 90) degrees"),
        ));
    }
    Ok(())
}
