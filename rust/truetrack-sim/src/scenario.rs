//! Scenarios: terrain, drive command, rates, duration and sensor/actuator
//! realism. Built-ins by name, or loaded from TOML.

use serde::{Deserialize, Serialize};

use crate::terrain::{Bump, Side, TerrainSpec};
use crate::SimError;

/// Sensor and actuator imperfections. Every field defaults to "ideal".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Realism {
    /// RMS white noise on IMU roll and pitch, degrees.
    pub imu_noise_deg: f64,
    /// Constant IMU bias on roll and pitch, degrees.
    pub imu_bias_deg: [f64; 2],
    /// Rocker encoder resolution, bits per turn (0 = exact).
    pub rocker_bits: u32,
    /// First-order lag of the wheel drives, s (0 = ideal).
    pub actuator_tau_s: f64,
    /// Control steps between a command and the drives acting on it.
    pub delay_steps: usize,
    /// IMU and rocker sample rate, Hz (0 = the control rate).
    pub sensor_hz: u32,
    /// Time constant of the IMU's attitude filter (an AHRS low-pass on
    /// roll and pitch), s (0 = none).
    pub imu_lowpass_s: f64,
    /// Age of the attitude an IMU sample reports, s (0 = current).
    pub imu_latency_s: f64,
    /// Random walk of the IMU's roll and pitch bias, degrees per √s
    /// (0 = a constant bias).
    pub imu_bias_walk_deg: f64,
    /// Correlation time of the IMU's angle noise (first-order Gauss-Markov,
    /// the RMS stays `imu_noise_deg`), s (0 = white).
    pub imu_noise_corr_s: f64,
    /// RMS white noise on the drives' measured wheel speeds, m/s.
    pub wheel_speed_noise_mps: f64,
    /// Friction coefficient of wheel on ground for the slip model (0 = the
    /// wheels roll without slip).
    pub friction: f64,
    /// Longitudinal slip ratio of a wheel that asks for half the traction
    /// friction allows; it grows as `ρ / (1 − |ρ|)` with the traction ratio
    /// `ρ` (see [`crate::sim::slip_ratio`]).
    pub slip_at_half_traction: f64,
    /// Share of a wheel's climbing resistance the other wheels carry
    /// through the chassis, 0 to 1 (0: each wheel climbs on its own).
    pub slip_load_sharing: f64,
    /// The IMU has a gyro and reports body angular rates with each sample.
    pub gyro: bool,
    /// RMS white noise on each body rate, degrees per second.
    pub gyro_noise_dps: f64,
    /// The gyro's bias at the start, degrees per second (x, y, z).
    pub gyro_bias_dps: [f64; 3],
    /// Random walk of the gyro's bias, degrees per second per √s.
    pub gyro_bias_walk_dps: f64,
    /// RMS white noise on the IMU's yaw, degrees.
    pub imu_yaw_noise_deg: f64,
    /// Drift of the IMU's yaw (an AHRS without a magnetometer), degrees
    /// per second.
    pub imu_yaw_drift_dps: f64,
}

/// [`REALISTIC`] on a vibrating rover whose IMU also reports its gyro:
/// 0.5° of angle noise (which the controller is not told), and body rates
/// with 0.05°/s of white noise and a bias of (0.2, −0.15, 0.1)°/s drifting
/// by 0.01°/s per √s. `paper-trapezoid-gyro` runs it.
pub const GYRO: Realism = Realism {
    imu_noise_deg: 0.5,
    gyro: true,
    gyro_noise_dps: 0.05,
    gyro_bias_dps: [0.2, -0.15, 0.1],
    gyro_bias_walk_dps: 0.01,
    ..REALISTIC
};

/// A scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Desired forward speed v_d, m/s.
    #[serde(default = "default_speed")]
    pub forward_mps: f64,
    /// Desired yaw rate, rad/s.
    #[serde(default)]
    pub yaw_rate: f64,
    /// Control rate, Hz.
    #[serde(default = "default_rate")]
    pub control_hz: u32,
    /// Length of the run, s.
    pub duration_s: f64,
    /// Terrain.
    pub terrain: TerrainSpec,
    /// Imperfections.
    #[serde(default)]
    pub realism: Realism,
    /// The simulated rover's geometry where it differs from the
    /// controller's (by default the rover is exactly what the controller
    /// assumes).
    #[serde(default)]
    pub truth: crate::body::Truth,
}

fn default_speed() -> f64 {
    0.13
}
fn default_rate() -> u32 {
    20
}

/// The realism of `paper-trapezoid-realistic`: 0.1° IMU noise, a 12-bit
/// rocker encoder, a 0.1 s drive lag and one step of transport delay.
pub const REALISTIC: Realism = Realism {
    imu_noise_deg: 0.1,
    imu_bias_deg: [0.0, 0.0],
    rocker_bits: 12,
    actuator_tau_s: 0.1,
    delay_steps: 1,
    sensor_hz: 0,
    imu_lowpass_s: 0.0,
    imu_latency_s: 0.0,
    imu_bias_walk_deg: 0.0,
    imu_noise_corr_s: 0.0,
    wheel_speed_noise_mps: 0.0,
    friction: 0.0,
    slip_at_half_traction: 0.0,
    slip_load_sharing: 0.0,
    gyro: false,
    gyro_noise_dps: 0.0,
    gyro_bias_dps: [0.0; 3],
    gyro_bias_walk_dps: 0.0,
    imu_yaw_noise_deg: 0.0,
    imu_yaw_drift_dps: 0.0,
};

/// What a field rover's sensors and ground add to [`REALISTIC`], at levels
/// the controller is not told: 0.3° IMU noise correlated over 50 ms, an
/// AHRS low-pass of 30 ms, 20 ms of IMU latency, a bias of 0.2° and 0.1°
/// drifting by 0.05°/√s, 5 mm/s of wheel-speed noise, and wheels that slip
/// (friction 1.0, 5 % slip at half traction, half the climbing load shared).
/// `paper-trapezoid-field` runs it.
pub const FIELD: Realism = Realism {
    imu_noise_deg: 0.3,
    imu_bias_deg: [0.2, -0.1],
    imu_lowpass_s: 0.03,
    imu_latency_s: 0.02,
    imu_bias_walk_deg: 0.05,
    imu_noise_corr_s: 0.05,
    wheel_speed_noise_mps: 0.005,
    friction: 1.0,
    slip_at_half_traction: 0.05,
    slip_load_sharing: 0.5,
    ..REALISTIC
};

/// The paper's trapezoid (Figs. 6-7): 45° ramps, 0.18 m high, 0.33 m flat
/// top, under the right wheels, its foot 0.5 m ahead of the rover's centre.
/// The text gives no dimensions; these fit Figs. 8 and 9's timeline (FR
/// climbs from step ~20 to ~50, RR leaves it near step 240 at 20 Hz) and
/// the 20 cm obstacle limit.
pub fn paper_trapezoid(side: Side) -> TerrainSpec {
    TerrainSpec::Trapezoid {
        side,
        start_m: 0.5,
        height_m: 0.18,
        ramp_deg: 45.0,
        top_m: 0.33,
    }
}

fn base(name: &str, duration_s: f64, terrain: TerrainSpec) -> Scenario {
    Scenario {
        name: name.to_string(),
        forward_mps: 0.13,
        yaw_rate: 0.0,
        control_hz: 20,
        duration_s,
        terrain,
        realism: Realism::default(),
        truth: crate::body::Truth::default(),
    }
}

/// Names of the built-in scenarios.
pub const BUILTIN: [&str; 10] = [
    "paper-trapezoid",
    "paper-trapezoid-realistic",
    "paper-trapezoid-field",
    "paper-trapezoid-gyro",
    "pit",
    "bumps",
    "step",
    "rough",
    "turning-trapezoid",
    "flat",
];

/// The suite (besides the paper scenarios); `rough` runs over the
/// evaluation seeds.
pub const SUITE: [&str; 5] = ["pit", "bumps", "step", "rough", "turning-trapezoid"];

impl Scenario {
    /// A built-in scenario by name.
    pub fn builtin(name: &str) -> Option<Scenario> {
        Some(match name {
            "paper-trapezoid" => base(name, 14.0, paper_trapezoid(Side::Right)),
            "paper-trapezoid-realistic" => Scenario {
                realism: REALISTIC,
                ..base(name, 14.0, paper_trapezoid(Side::Right))
            },
            "paper-trapezoid-field" => Scenario {
                realism: FIELD,
                ..base(name, 14.0, paper_trapezoid(Side::Right))
            },
            "paper-trapezoid-gyro" => Scenario {
                realism: GYRO,
                ..base(name, 14.0, paper_trapezoid(Side::Right))
            },
            "pit" => base(
                name,
                12.0,
                TerrainSpec::Pit {
                    side: Side::Right,
                    start_m: 0.5,
                    depth_m: 0.1,
                    wall_deg: 45.0,
                    bottom_m: 0.3,
                },
            ),
            "bumps" => base(
                name,
                14.0,
                TerrainSpec::Bumps {
                    left: vec![
                        Bump {
                            at_m: 0.7,
                            height_m: 0.08,
                            width_m: 0.3,
                        },
                        Bump {
                            at_m: 1.4,
                            height_m: 0.05,
                            width_m: 0.2,
                        },
                    ],
                    right: vec![
                        Bump {
                            at_m: 0.9,
                            height_m: 0.12,
                            width_m: 0.4,
                        },
                        Bump {
                            at_m: 1.2,
                            height_m: -0.04,
                            width_m: 0.25,
                        },
                    ],
                },
            ),
            "step" => base(
                name,
                10.0,
                TerrainSpec::Step {
                    side: Side::Right,
                    start_m: 0.5,
                    height_m: 0.08,
                },
            ),
            "rough" => base(
                name,
                16.0,
                TerrainSpec::Rough {
                    amplitude_m: 0.06,
                    from_m: 0.4,
                    to_m: 2.0,
                    density_per_m: 3.0,
                },
            ),
            "turning-trapezoid" => Scenario {
                yaw_rate: 0.05,
                ..base(name, 14.0, paper_trapezoid(Side::Right))
            },
            "flat" => base(name, 10.0, TerrainSpec::Flat),
            _ => return None,
        })
    }

    /// A built-in by name, or a TOML file if `name` ends in `.toml`.
    pub fn load(name: &str) -> Result<Scenario, SimError> {
        if name.ends_with(".toml") {
            let text = std::fs::read_to_string(name).map_err(|e| SimError::Io {
                path: name.to_string(),
                reason: e.to_string(),
            })?;
            return Self::from_toml(&text, name);
        }
        Self::builtin(name).ok_or_else(|| SimError::UnknownScenario(name.to_string()))
    }

    /// Parse and validate TOML; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Scenario, SimError> {
        let s: Scenario = toml::from_str(text).map_err(|e| SimError::Toml {
            path: origin.to_string(),
            reason: e.to_string(),
        })?;
        s.validate()?;
        Ok(s)
    }

    /// Check the values.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |key: &'static str, reason: &str| {
            Err(SimError::Scenario {
                key,
                reason: reason.to_string(),
            })
        };
        if !(self.forward_mps.is_finite() && self.forward_mps.abs() <= 2.0) {
            return bad("forward_mps", "must be finite and at most 2 m/s");
        }
        if !(self.yaw_rate.is_finite() && self.yaw_rate.abs() <= 2.0) {
            return bad("yaw_rate", "must be finite and at most 2 rad/s");
        }
        if !(1..=2000).contains(&self.control_hz) {
            return bad("control_hz", "must be 1 to 2000 Hz");
        }
        if !(self.duration_s > 0.0 && self.duration_s <= 3600.0) {
            return bad("duration_s", "must be in (0, 3600] s");
        }
        let r = &self.realism;
        if !(r.imu_noise_deg >= 0.0 && r.imu_noise_deg < 10.0) {
            return bad("realism.imu_noise_deg", "must be in [0, 10)");
        }
        if r.rocker_bits > 24 {
            return bad("realism.rocker_bits", "must be at most 24");
        }
        if !(r.actuator_tau_s >= 0.0 && r.actuator_tau_s < 10.0) {
            return bad("realism.actuator_tau_s", "must be in [0, 10) s");
        }
        if r.delay_steps > 64 {
            return bad("realism.delay_steps", "must be at most 64");
        }
        if r.sensor_hz > 10_000 {
            return bad("realism.sensor_hz", "must be at most 10 kHz");
        }
        if !r
            .imu_bias_deg
            .iter()
            .all(|b| b.is_finite() && b.abs() < 10.0)
        {
            return bad("realism.imu_bias_deg", "must be in (-10, 10)");
        }
        let span = |v: f64, hi: f64| v.is_finite() && (0.0..hi).contains(&v);
        if !span(r.imu_lowpass_s, 2.0) {
            return bad("realism.imu_lowpass_s", "must be in [0, 2) s");
        }
        if !span(r.imu_latency_s, 0.5) {
            return bad("realism.imu_latency_s", "must be in [0, 0.5) s");
        }
        if !span(r.imu_bias_walk_deg, 5.0) {
            return bad("realism.imu_bias_walk_deg", "must be in [0, 5) °/√s");
        }
        if !span(r.imu_noise_corr_s, 10.0) {
            return bad("realism.imu_noise_corr_s", "must be in [0, 10) s");
        }
        if !span(r.wheel_speed_noise_mps, 1.0) {
            return bad("realism.wheel_speed_noise_mps", "must be in [0, 1) m/s");
        }
        if !span(r.friction, 5.0) {
            return bad("realism.friction", "must be in [0, 5)");
        }
        if r.friction > 0.0 && !(r.slip_at_half_traction > 0.0 && r.slip_at_half_traction < 0.5) {
            return bad(
                "realism.slip_at_half_traction",
                "must be in (0, 0.5) when realism.friction is set",
            );
        }
        if !(r.slip_load_sharing.is_finite() && (0.0..=1.0).contains(&r.slip_load_sharing)) {
            return bad("realism.slip_load_sharing", "must be in [0, 1]");
        }
        if !span(r.gyro_noise_dps, 100.0) {
            return bad("realism.gyro_noise_dps", "must be in [0, 100) °/s");
        }
        if !r
            .gyro_bias_dps
            .iter()
            .all(|b| b.is_finite() && b.abs() < 100.0)
        {
            return bad("realism.gyro_bias_dps", "must be within ±100 °/s");
        }
        if !span(r.gyro_bias_walk_dps, 10.0) {
            return bad("realism.gyro_bias_walk_dps", "must be in [0, 10) °/s/√s");
        }
        if !span(r.imu_yaw_noise_deg, 10.0) {
            return bad("realism.imu_yaw_noise_deg", "must be in [0, 10)");
        }
        if !(r.imu_yaw_drift_dps.is_finite() && r.imu_yaw_drift_dps.abs() < 10.0) {
            return bad("realism.imu_yaw_drift_dps", "must be within ±10 °/s");
        }
        Ok(())
    }

    /// The sensor rate, Hz.
    pub fn sensor_hz(&self) -> u32 {
        if self.realism.sensor_hz == 0 {
            self.control_hz
        } else {
            self.realism.sensor_hz
        }
    }
}
