//! The simulated rover: quasi-static pose over the terrain, wheels rolling
//! without slip, skid-steer motion, and the sensors and drives with their
//! imperfections. Stepwise, so that a daemon (the sim node) can drive it,
//! and in a batch [`run`] for the command line and the tests.

use std::collections::VecDeque;

use truetrack_core::geometry::{Geometry, WHEELS};
use truetrack_core::{Controller, ControllerConfig, Profile, Sample};

use crate::body::Body;
use crate::pose::{solve, Pose};
use crate::rng::Rng;
use crate::scenario::Scenario;
use crate::terrain::CentrePath;
use crate::SimError;

/// Largest transport delay, control steps.
const MAX_DELAY: usize = 64;

/// What the sensors report at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorSample {
    /// Sample time, µs since the start of the run.
    pub utime: i64,
    /// IMU roll, pitch, yaw (ZYX Euler), rad, with noise and bias.
    pub roll: f64,
    /// Pitch, rad.
    pub pitch: f64,
    /// Yaw, rad.
    pub yaw: f64,
    /// Rocker encoder, rad, quantised.
    pub rocker: f64,
    /// Gyro body rates (x, y, z), rad/s, with noise and bias, when the
    /// scenario's IMU has a gyro.
    pub rates: Option<[f64; 3]>,
}

/// The rover and its world.
#[derive(Debug, Clone)]
pub struct Sim {
    scenario: Scenario,
    /// The controller's geometry (for the base speeds `off` commands).
    geometry: Geometry,
    /// The simulated rover's own body.
    body: Body,
    /// Each wheel's centre path, FL, FR, RL, RR.
    paths: [CentrePath; WHEELS],
    rng: Rng,
    /// Position of the rover centre, m, and heading, rad.
    x: f64,
    y: f64,
    yaw: f64,
    pose: Pose,
    wheel_x: [f64; WHEELS],
    /// Actual wheel surface speeds, m/s.
    wheel_speed: [f64; WHEELS],
    /// Commands in flight (transport delay), a ring of control steps.
    queue: [[f64; WHEELS]; MAX_DELAY + 1],
    queue_head: usize,
    target: [f64; WHEELS],
    t_us: i64,
    max_abs_yaw_err: f64,
    bias: [f64; 2],
    /// Rate of each wheel centre's body-frame x over the last step, m/s:
    /// the rocker's fore-aft swing.
    wheel_x_rate: [f64; WHEELS],
    /// Wheel centres' body-frame x and y at the current pose, m.
    body_x: [f64; WHEELS],
    body_y: [f64; WHEELS],
    /// The IMU's filtered roll and pitch (its AHRS output), rad.
    ahrs: [f64; 2],
    /// Past AHRS outputs (µs, roll, pitch, yaw) while the IMU has latency.
    history: VecDeque<(i64, f64, f64, f64)>,
    /// The IMU's angle noise now (correlated noise has a state), rad, and
    /// when it was last drawn, µs.
    noise: [f64; 2],
    noise_utime: Option<i64>,
    /// Each wheel's slip ratio over the last sub-step (positive: it made
    /// less progress than it rolled).
    slip: [f64; WHEELS],
    /// True body angular rates (x, y, z) over the last step, rad/s.
    body_rates: [f64; 3],
    /// The gyro's bias now, rad/s.
    gyro_bias: [f64; 3],
}

/// Gravity, m/s².
const G: f64 = 9.81;

/// A wheel's longitudinal slip ratio for a traction ratio `rho` (the
/// traction it must transmit over what friction allows, signed with its
/// rolling direction): `s_half · ρ / (1 − |ρ|)`, which is `s_half` at half
/// the available traction and grows without bound as the wheel approaches
/// sliding. `|ρ|` is held below 0.95 and the ratio within ±0.9: past that
/// a wheel spins (or skids) in place, and the rover's other wheels carry
/// it.
pub fn slip_ratio(rho: f64, s_half: f64) -> f64 {
    let r = rho.clamp(-0.95, 0.95);
    (s_half * r / (1.0 - r.abs())).clamp(-0.9, 0.9)
}

/// Body angular rates (x, y, z), rad/s, of a body whose ZYX Euler angles
/// (roll, pitch, yaw) went from `a` to `b` over `dt` seconds: the Euler
/// rates by difference, turned into body rates at the midpoint attitude
/// (`p = φ̇ − ψ̇ sin θ`, `q = θ̇ cos φ + ψ̇ sin φ cos θ`,
/// `r = −θ̇ sin φ + ψ̇ cos φ cos θ`).
pub fn body_rates(a: [f64; 3], b: [f64; 3], dt: f64) -> [f64; 3] {
    if dt <= 0.0 {
        return [0.0; 3];
    }
    let d = [0, 1, 2].map(|j| (b[j] - a[j]) / dt);
    let (sr, cr) = (0.5 * (a[0] + b[0])).sin_cos();
    let (sp, cp) = (0.5 * (a[1] + b[1])).sin_cos();
    [
        d[0] - d[2] * sp,
        d[1] * cr + d[2] * sr * cp,
        -d[1] * sr + d[2] * cr * cp,
    ]
}

/// Longest physics sub-step, s (see [`Sim::advance`]).
pub const SUBSTEP_S: f64 = 0.005;

impl Sim {
    /// A rover at the start of `scenario`, moving at the base speeds.
    pub fn new(scenario: &Scenario, geometry: Geometry, seed: u64) -> Result<Sim, SimError> {
        scenario.validate()?;
        geometry.validate().map_err(|e| SimError::Scenario {
            key: e.key,
            reason: e.reason,
        })?;
        // Terrain only where the rover can go: its wheels start within a
        // wheelbase of the origin, and it cannot outrun its fastest wheel.
        let body = Body::assumed_by(&geometry).with(&scenario.truth);
        body.check().map_err(|key| SimError::Scenario {
            key,
            reason: "must be a positive length or a small angle".into(),
        })?;
        let travel = scenario.forward_mps.abs() * scenario.duration_s * 1.5;
        let margin = 2.0 * body.arm_m + 2.0 * body.wheel_radius_m + 0.5;
        let (lo, hi) = if scenario.forward_mps >= 0.0 {
            (-margin, travel + margin)
        } else {
            (-travel - margin, margin)
        };
        let ground = scenario
            .terrain
            .sample_tracks(lo, hi, seed, body.rear_track_offset_m)?;
        let r = body.wheel_radius_m;
        let (left, right) = (
            CentrePath::new(ground.x0, &ground.left, r),
            CentrePath::new(ground.x0, &ground.right, r),
        );
        let (rear_left, rear_right) = match &ground.rear {
            Some((rl, rr)) => (
                CentrePath::new(ground.x0, rl, r),
                CentrePath::new(ground.x0, rr, r),
            ),
            None => (left.clone(), right.clone()),
        };
        let paths = [left, right, rear_left, rear_right];
        // The rover starts at the commanded speeds, turning over its own
        // skid-steer track.
        let half = 0.5 * scenario.yaw_rate * body.skid_track_m;
        let (vl, vr) = (scenario.forward_mps - half, scenario.forward_mps + half);
        let base = [vl, vr, vl, vr];
        let (pose, wheel_x) = solve(
            &body,
            &paths,
            0.0,
            0.0,
            Pose {
                z: r + body.arm_m * body.arm_angle_rad.sin(),
                ..Pose::default()
            },
        );
        let level = body.wheels_level(pose.roll, pose.pitch, pose.rocker);
        let bias = scenario.realism.imu_bias_deg.map(f64::to_radians);
        let mut history = VecDeque::new();
        if scenario.realism.imu_latency_s > 0.0 {
            history.push_back((0, pose.roll, pose.pitch, 0.0));
        }
        Ok(Sim {
            scenario: scenario.clone(),
            geometry,
            body,
            paths,
            rng: Rng::new(seed),
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
            pose,
            wheel_x,
            wheel_speed: base,
            queue: [base; MAX_DELAY + 1],
            queue_head: 0,
            target: base,
            t_us: 0,
            max_abs_yaw_err: 0.0,
            bias,
            wheel_x_rate: [0.0; WHEELS],
            body_x: level.map(|w| w[0]),
            body_y: level.map(|w| w[1]),
            ahrs: [pose.roll, pose.pitch],
            history,
            noise: [0.0; 2],
            noise_utime: None,
            slip: [0.0; WHEELS],
            body_rates: [0.0; 3],
            gyro_bias: scenario.realism.gyro_bias_dps.map(f64::to_radians),
        })
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Time since the start, µs.
    pub fn utime(&self) -> i64 {
        self.t_us
    }

    /// True pose (no sensor errors).
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Rover centre (x, y), m, and heading, rad.
    pub fn position(&self) -> (f64, f64, f64) {
        (self.x, self.y, self.yaw)
    }

    /// Actual wheel surface speeds, m/s (what the drives' encoders measure).
    pub fn wheel_speeds(&self) -> [f64; WHEELS] {
        self.wheel_speed
    }

    /// What the drives' encoders report: the wheels' rolling speeds, m/s,
    /// with the scenario's measurement noise.
    pub fn measured_wheel_speeds(&mut self) -> [f64; WHEELS] {
        let sigma = self.scenario.realism.wheel_speed_noise_mps;
        let mut v = self.wheel_speed;
        if sigma > 0.0 {
            for x in &mut v {
                *x += sigma * self.rng.normal();
            }
        }
        v
    }

    /// Each wheel's longitudinal slip ratio over the last sub-step, FL,
    /// FR, RL, RR (0 without the slip model).
    pub fn slip(&self) -> [f64; WHEELS] {
        self.slip
    }

    /// The simulated rover's own body.
    pub fn body(&self) -> &Body {
        &self.body
    }

    /// True wheel-centre heights, m (world z).
    pub fn wheel_centre_heights(&self) -> [f64; WHEELS] {
        let mut h = [0.0; WHEELS];
        for i in 0..WHEELS {
            h[i] = self.paths[i].at(self.wheel_x[i]).0;
        }
        h
    }

    /// The IMU's attitude output (roll, pitch, yaw) as of `imu_latency_s`
    /// ago, interpolated between physics steps, before noise and bias.
    fn imu_attitude(&mut self) -> (f64, f64, f64) {
        let lat = self.scenario.realism.imu_latency_s;
        if lat <= 0.0 {
            return (self.ahrs[0], self.ahrs[1], self.yaw);
        }
        let t = self.t_us as f64 - lat * 1e6;
        // Keep one entry at or before `t`.
        while self.history.len() > 1 && (self.history[1].0 as f64) <= t {
            self.history.pop_front();
        }
        let a = self.history[0];
        let Some(&b) = self.history.get(1) else {
            return (a.1, a.2, a.3);
        };
        let u = ((t - a.0 as f64) / (b.0 - a.0) as f64).clamp(0.0, 1.0);
        let mix = |p: f64, q: f64| p + (q - p) * u;
        (mix(a.1, b.1), mix(a.2, b.2), mix(a.3, b.3))
    }

    /// Read the sensors now.
    pub fn sense(&mut self) -> SensorSample {
        let p = self.pose;
        let (roll, pitch, yaw) = self.imu_attitude();
        let re = self.scenario.realism;
        let sigma = re.imu_noise_deg.to_radians();
        let (nr, np) = if sigma > 0.0 {
            let fresh = [sigma * self.rng.normal(), sigma * self.rng.normal()];
            // Gauss-Markov: the noise keeps `a` of itself over the interval
            // since the last sample, and the RMS stays `sigma`.
            let a = match (re.imu_noise_corr_s > 0.0, self.noise_utime) {
                (true, Some(t0)) => (-((self.t_us - t0) as f64 * 1e-6) / re.imu_noise_corr_s).exp(),
                _ => 0.0,
            };
            let k = (1.0 - a * a).sqrt();
            self.noise = [0, 1].map(|j| a * self.noise[j] + k * fresh[j]);
            self.noise_utime = Some(self.t_us);
            (self.noise[0], self.noise[1])
        } else {
            (0.0, 0.0)
        };
        // The encoder reads the true angle plus its zero offset.
        let read = p.rocker + self.body.rocker_zero_rad;
        let rocker = if re.rocker_bits > 0 {
            let q = std::f64::consts::TAU / f64::from(1u32 << re.rocker_bits);
            (read / q).round() * q
        } else {
            read
        };
        let mut yaw = yaw + (re.imu_yaw_drift_dps * self.t_us as f64 * 1e-6).to_radians();
        if re.imu_yaw_noise_deg > 0.0 {
            yaw += re.imu_yaw_noise_deg.to_radians() * self.rng.normal();
        }
        let rates = re.gyro.then(|| {
            let sigma = re.gyro_noise_dps.to_radians();
            [0, 1, 2].map(|j| self.body_rates[j] + self.gyro_bias[j] + sigma * self.rng.normal())
        });
        SensorSample {
            utime: self.t_us,
            roll: roll + self.bias[0] + nr,
            pitch: pitch + self.bias[1] + np,
            yaw,
            rocker,
            rates,
        }
    }

    /// Hand the drives a new command (one control step). It takes effect
    /// after the scenario's transport delay.
    pub fn command(&mut self, cmd: [f64; WHEELS]) {
        let d = self.scenario.realism.delay_steps.min(MAX_DELAY);
        let n = MAX_DELAY + 1;
        self.queue[self.queue_head] = cmd;
        self.target = self.queue[(self.queue_head + n - d) % n];
        self.queue_head = (self.queue_head + 1) % n;
    }

    /// Set the wheels' actual rolling speeds, m/s: the drives are real (or
    /// emulated) and report what they do, so the simulator's own drive
    /// model and delay are bypassed.
    pub fn set_wheel_speeds(&mut self, v: [f64; WHEELS]) {
        self.wheel_speed = v;
        self.target = v;
        self.queue = [v; MAX_DELAY + 1];
    }

    /// Advance the world by `dt` seconds.
    ///
    /// The world is continuous: within `dt` the slope under each wheel
    /// changes and the drives' speeds follow their lag, while the command
    /// is held. So `dt` is cut into sub-steps of at most [`SUBSTEP_S`]. In
    /// each, every wheel moves at its exact mean speed over the sub-step
    /// (first-order lag) divided by the slope under it at the sub-step's
    /// midpoint (a second-order rule); the wheels' positions are
    /// extrapolated from the step's start with their fore-aft swing rates.
    /// The pose (four contact conditions) is solved once at the end of the
    /// step. Integrating at the control rate alone would hold the slope at
    /// the step's start for the whole step, which rewards a controller for
    /// matching the simulator rather than the ground.
    pub fn advance(&mut self, dt: f64) {
        let n = (dt / SUBSTEP_S).ceil().max(1.0);
        let h = dt / n;
        let n = n as usize;
        let tau = self.scenario.realism.actuator_tau_s;
        // Over a sub-step the speed moves a fraction `e` of the way to the
        // target; its mean over the sub-step moves a fraction `m`.
        let (e, m) = if tau > 0.0 {
            let e = 1.0 - (-h / tau).exp();
            (e, 1.0 - tau / h * e)
        } else {
            (1.0, 1.0)
        };
        let (ax0, lat) = (self.body_x, self.body_y);
        let re = self.scenario.realism;
        let (friction, s_half, sharing) =
            (re.friction, re.slip_at_half_traction, re.slip_load_sharing);
        let mut slip = [0.0; WHEELS];
        // Skid steer: each side's wheels move over the ground at the mean
        // of their rolling speeds. As the rocker swings, the wheels also
        // move fore and aft relative to the chassis (up to 2.6 cm on the
        // paper's trapezoid), so the chassis' side moves at that mean less
        // the wheels' own body-x rate. That rate depends on the new pose:
        // predict it from the last step, solve, correct once.
        let start = (self.x, self.y, self.yaw, self.pose, self.wheel_speed);
        let (yaw_start, pose_start) = (self.yaw, self.pose);
        let mut rate = self.wheel_x_rate;
        for _ in 0..2 {
            let (x0, y0, yaw0, pose0, speed0) = start;
            let (mut x, mut y, mut yaw, mut speed) = (x0, y0, yaw0, speed0);
            // The chassis' speed over the last sub-step, to place the
            // wheels at each sub-step's midpoint (a second-order rule).
            let mut u = 0.25 * (speed.iter().sum::<f64>() - rate.iter().sum::<f64>());
            // The heading turns by a few mrad per call at most: its sine and
            // cosine to second order from the call's start.
            let (sy0, cy0) = yaw0.sin_cos();
            let rot = |a: f64| {
                let q = 1.0 - 0.5 * a * a;
                (sy0 * q + cy0 * a, cy0 * q - sy0 * a)
            };
            for k in 0..n {
                let t = (k as f64 + 0.5) * h;
                let (sy, cy) = rot(yaw - yaw0);
                let ahead = 0.5 * u * h;
                let mut hz = [0.0; WHEELS];
                let mut climb = [0.0; WHEELS];
                let mut accel = [0.0; WHEELS];
                for i in 0..WHEELS {
                    let mean = speed[i] + m * (self.target[i] - speed[i]);
                    let before = speed[i];
                    speed[i] += e * (self.target[i] - speed[i]);
                    accel[i] = (speed[i] - before) / h;
                    let wx = x + cy * (ahead + ax0[i] + rate[i] * t) - sy * lat[i];
                    let s = self.paths[i].at(wx).1 * cy;
                    hz[i] = mean / (1.0 + s * s).sqrt();
                    // The slope's tangent in the wheel's rolling direction.
                    climb[i] = if mean < 0.0 { -s } else { s };
                }
                if friction > 0.0 {
                    let shared = climb.iter().sum::<f64>() / WHEELS as f64;
                    for i in 0..WHEELS {
                        let dir = if hz[i] < 0.0 { -1.0 } else { 1.0 };
                        let rho =
                            ((1.0 - sharing) * climb[i] + sharing * shared + dir * accel[i] / G)
                                / friction;
                        let sigma = slip_ratio(rho, s_half);
                        hz[i] *= 1.0 - sigma;
                        slip[i] = sigma;
                    }
                }
                let left = 0.5 * (hz[0] + hz[2] - rate[0] - rate[2]);
                let right = 0.5 * (hz[1] + hz[3] - rate[1] - rate[3]);
                u = 0.5 * (left + right);
                let w = (right - left) / self.body.skid_track_m;
                let (s, c) = rot(yaw + 0.5 * w * h - yaw0);
                x += u * c * h;
                y += u * s * h;
                yaw += w * h;
            }
            (self.x, self.y, self.yaw, self.wheel_speed) = (x, y, yaw, speed);
            let (pose, wx) = solve(&self.body, &self.paths, x, yaw, pose0);
            self.pose = pose;
            self.wheel_x = wx;
            let ax1 = self
                .body
                .wheels_level(pose.roll, pose.pitch, pose.rocker)
                .map(|w| w[0]);
            for i in 0..WHEELS {
                rate[i] = (ax1[i] - ax0[i]) / dt;
            }
        }
        self.wheel_x_rate = rate;
        self.slip = slip;
        let p = self.pose;
        self.body_rates = body_rates(
            [pose_start.roll, pose_start.pitch, yaw_start],
            [p.roll, p.pitch, self.yaw],
            dt,
        );
        if re.gyro_bias_walk_dps > 0.0 {
            let step = re.gyro_bias_walk_dps.to_radians() * dt.sqrt();
            for b in &mut self.gyro_bias {
                *b += step * self.rng.normal();
            }
        }
        let level = self.body.wheels_level(p.roll, p.pitch, p.rocker);
        self.body_x = level.map(|w| w[0]);
        self.body_y = level.map(|w| w[1]);
        self.t_us += (dt * 1e6).round() as i64;
        // The IMU: its attitude filter, its bias's drift, its latency line.
        let k = if re.imu_lowpass_s > 0.0 {
            1.0 - (-dt / re.imu_lowpass_s).exp()
        } else {
            1.0
        };
        self.ahrs[0] += k * (p.roll - self.ahrs[0]);
        self.ahrs[1] += k * (p.pitch - self.ahrs[1]);
        if re.imu_bias_walk_deg > 0.0 {
            let step = re.imu_bias_walk_deg.to_radians() * dt.sqrt();
            for b in &mut self.bias {
                *b += step * self.rng.normal();
            }
        }
        if re.imu_latency_s > 0.0 {
            self.history
                .push_back((self.t_us, self.ahrs[0], self.ahrs[1], self.yaw));
        }
        let err = self.yaw_error().abs();
        if err > self.max_abs_yaw_err {
            self.max_abs_yaw_err = err;
        }
    }

    /// The command an observer who knows the terrain would send now for
    /// the next `dt` seconds, m/s: each wheel must move along x at its base
    /// speed plus its fore-aft swing rate, so it must roll the length of
    /// its centre path over that stretch (the mean of `sqrt(1 + s²)` over
    /// it, the slope `s` taken along the heading). With ideal drives no
    /// estimator can do better from the same actuators; `examples/oracle.rs`
    /// uses it to measure how much of a scenario's yaw feedforward can
    /// remove at all.
    pub fn oracle_command(&self, base: [f64; WHEELS], dt: f64) -> [f64; WHEELS] {
        const K: usize = 8;
        let cy = self.yaw.cos();
        let mut v = [0.0; WHEELS];
        for i in 0..WHEELS {
            let along = base[i] + self.wheel_x_rate[i];
            let mut stretch = 0.0;
            for k in 0..K {
                let x = self.wheel_x[i] + along * cy * dt * (k as f64 + 0.5) / K as f64;
                let s = self.paths[i].at(x).1 * cy;
                stretch += (1.0 + s * s).sqrt();
            }
            v[i] = along * stretch / K as f64;
        }
        v
    }

    /// Heading error from the commanded path (yaw − yaw_rate·t), rad.
    pub fn yaw_error(&self) -> f64 {
        self.yaw - self.scenario.yaw_rate * self.t_us as f64 * 1e-6
    }

    /// The run's figures so far.
    pub fn metrics(&self) -> Metrics {
        // The ideal path: v_d and yaw_rate held exactly from the start.
        let t = self.t_us as f64 * 1e-6;
        let (v, w) = (self.scenario.forward_mps, self.scenario.yaw_rate);
        let (xi, yi, psi) = if w.abs() < 1e-12 {
            (v * t, 0.0, 0.0)
        } else {
            let psi = w * t;
            (v / w * psi.sin(), v / w * (1.0 - psi.cos()), psi)
        };
        let (dx, dy) = (self.x - xi, self.y - yi);
        Metrics {
            end_yaw_deg: self.yaw_error().to_degrees(),
            max_abs_yaw_deg: self.max_abs_yaw_err.to_degrees(),
            lateral_offset_m: -psi.sin() * dx + psi.cos() * dy,
            distance_m: (self.x * self.x + self.y * self.y).sqrt(),
        }
    }
}

/// A run's headline figures.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Metrics {
    /// Heading error at the end, degrees (positive: turned left).
    pub end_yaw_deg: f64,
    /// Largest |heading error| during the run, degrees.
    pub max_abs_yaw_deg: f64,
    /// Sideways offset from the commanded path at the end, m (positive left).
    pub lateral_offset_m: f64,
    /// Straight-line distance from the start, m.
    pub distance_m: f64,
}

/// Which controller drives the simulated rover.
// A few hundred bytes by value, once per run: being `Copy` is worth more
// than boxing the custom config.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControllerChoice {
    /// No compensation: every wheel gets its base speed.
    Off,
    /// A shipped profile.
    Profile(Profile),
    /// Any configuration, named for reports.
    Custom(&'static str, ControllerConfig),
}

impl ControllerChoice {
    /// Parse `off`, `paper` or `truetrack`.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "off" => Some(ControllerChoice::Off),
            _ => Profile::from_name(s).map(ControllerChoice::Profile),
        }
    }

    /// Its name.
    pub fn name(&self) -> &'static str {
        match self {
            ControllerChoice::Off => "off",
            ControllerChoice::Profile(p) => p.name(),
            ControllerChoice::Custom(n, _) => n,
        }
    }
}

/// One recorded step.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct TraceRow {
    /// Time, s.
    pub t_s: f64,
    /// Rover centre, m.
    pub x_m: f64,
    /// Sideways position, m.
    pub y_m: f64,
    /// Heading error, degrees.
    pub yaw_err_deg: f64,
    /// Measured roll, pitch (rad) and rocker (rad).
    pub roll: f64,
    /// Measured pitch, rad.
    pub pitch: f64,
    /// Measured rocker, rad.
    pub rocker: f64,
    /// Commanded wheel speeds, m/s.
    pub command: [f64; WHEELS],
    /// Actual wheel speeds, m/s.
    pub wheel_speed: [f64; WHEELS],
    /// Controller's kinematic heights, m (0 when off).
    pub kinematic: [f64; WHEELS],
    /// Controller's pseudo-global heights, m (0 when off).
    pub pseudo: [f64; WHEELS],
    /// True wheel-centre heights, m.
    pub true_height: [f64; WHEELS],
    /// Controller flags.
    pub flags: u32,
    /// The controller's input: the sample's time, µs.
    pub sample_utime: i64,
    /// The controller's input: the measured wheel speeds it was given for
    /// this step, m/s, if any.
    pub measured: Option<[f64; WHEELS]>,
    /// The controller's input: the gyro's body rates for this step, rad/s,
    /// if any.
    pub rates: Option<[f64; 3]>,
    /// The attitude noise the controller measured (or was told), degrees
    /// RMS (0 when off).
    pub angle_noise_deg: f64,
    /// The controller's derivative span, s (0 when off).
    pub window_s: f64,
    /// The controller's odometry, each side's pivot along x, m (0 when
    /// off).
    pub odometry_m: [f64; 2],
}

/// Options of a batch run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Seed for noise and rough terrain.
    pub seed: u64,
    /// Keep a trace of every control step.
    pub record: bool,
    /// Feed the drives' measured wheel speeds to the controller, as the
    /// daemon does from `ROVER_WHEEL_STATE`.
    pub measured_wheel_speed: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            record: false,
            measured_wheel_speed: true,
        }
    }
}

/// The result of a batch run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunResult {
    /// Scenario name.
    pub scenario: String,
    /// Controller name.
    pub controller: String,
    /// Seed.
    pub seed: u64,
    /// Figures.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Control steps run.
    pub steps: u64,
    /// Samples the controller rejected.
    pub rejected: u64,
    /// The trace, when recorded.
    #[serde(skip)]
    pub trace: Vec<TraceRow>,
}

fn gcd(a: u32, b: u32) -> u32 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// Run a scenario to its end.
pub fn run(
    scenario: &Scenario,
    choice: ControllerChoice,
    opts: RunOptions,
) -> Result<RunResult, SimError> {
    let cfg = match choice {
        ControllerChoice::Off => None,
        ControllerChoice::Profile(p) => Some(p.config()),
        ControllerChoice::Custom(_, c) => Some(c),
    };
    let geometry = cfg.map_or(Geometry::ORYX2, |c| c.geometry);
    let sim = Sim::new(scenario, geometry, opts.seed)?;
    run_sim(sim, choice, opts)
}

/// Mean |end yaw|, degrees, of `scenario` under `choice` over `seeds`: the
/// figure the demo and the parameter sweeps compare.
pub fn mean_abs_end_yaw(
    scenario: &Scenario,
    choice: ControllerChoice,
    seeds: std::ops::Range<u64>,
) -> Result<f64, SimError> {
    let n = seeds.end.saturating_sub(seeds.start).max(1) as f64;
    let mut sum = 0.0;
    for seed in seeds {
        let opts = RunOptions {
            seed,
            ..Default::default()
        };
        sum += run(scenario, choice, opts)?.metrics.end_yaw_deg.abs();
    }
    Ok(sum / n)
}

/// |end yaw| (degrees) of `scenario` under `choice` over `seeds`: mean
/// and spread.
pub fn abs_end_yaw_spread(
    scenario: &Scenario,
    choice: ControllerChoice,
    seeds: std::ops::Range<u64>,
) -> Result<crate::Spread, SimError> {
    let v = seeds
        .map(|seed| {
            let opts = RunOptions {
                seed,
                ..Default::default()
            };
            Ok(run(scenario, choice, opts)?.metrics.end_yaw_deg.abs())
        })
        .collect::<Result<Vec<f64>, SimError>>()?;
    Ok(crate::Spread::of(&v))
}

/// Run a world built with [`Sim::new`] to the end of its scenario (a clone
/// of one world can be run many times, as parameter sweeps do).
pub fn run_sim(
    mut sim: Sim,
    choice: ControllerChoice,
    opts: RunOptions,
) -> Result<RunResult, SimError> {
    let scenario = &sim.scenario().clone();
    let cfg = match choice {
        ControllerChoice::Off => None,
        ControllerChoice::Profile(p) => Some(p.config()),
        ControllerChoice::Custom(_, c) => Some(c),
    };
    let geometry = sim.geometry;
    let mut ctl = match cfg {
        Some(c) => Some(Controller::new(c).map_err(|e| SimError::Scenario {
            key: e.key,
            reason: e.reason,
        })?),
        None => None,
    };
    let (fc, fs) = (scenario.control_hz, scenario.sensor_hz());
    let physics_hz = u64::from(fc / gcd(fc, fs)) * u64::from(fs);
    if physics_hz > 20_000 {
        return Err(SimError::Scenario {
            key: "realism.sensor_hz",
            reason: format!(
                "control {fc} Hz and sensor {fs} Hz need a {physics_hz} Hz physics rate"
            ),
        });
    }
    let physics_hz = physics_hz as u32;
    let (every_c, every_s) = (physics_hz / fc, physics_hz / fs);
    let dt = 1.0 / f64::from(physics_hz);
    let total = (scenario.duration_s * f64::from(physics_hz)).round() as u64;
    let base = truetrack_core::compensation::base_speeds(
        &geometry,
        scenario.forward_mps,
        scenario.yaw_rate,
    );
    let mut trace = Vec::new();
    if opts.record {
        trace.reserve((total / u64::from(every_c) + 1) as usize);
    }
    let mut latest = None;
    let mut used_utime = i64::MIN;
    let (mut steps, mut rejected) = (0u64, 0u64);
    for k in 0..total {
        if k % u64::from(every_s) == 0 {
            latest = Some(sim.sense());
        }
        if k % u64::from(every_c) == 0 {
            let s = latest.expect("sensed at k = 0");
            let mut row = TraceRow::default();
            let cmd = match ctl.as_mut() {
                None => Some(base),
                Some(c) if s.utime != used_utime => {
                    used_utime = s.utime;
                    if let Some(r) = s.rates {
                        c.set_body_rates(r);
                        row.rates = Some(r);
                    }
                    if opts.measured_wheel_speed {
                        let m = sim.measured_wheel_speeds();
                        c.set_measured_wheel_speeds(m);
                        row.measured = Some(m);
                    }
                    row.sample_utime = s.utime;
                    let sample = Sample {
                        utime: s.utime,
                        roll: s.roll,
                        pitch: s.pitch,
                        rocker: s.rocker,
                        forward: scenario.forward_mps,
                        yaw_rate: scenario.yaw_rate,
                        yaw: Some(s.yaw),
                    };
                    match c.step(&sample) {
                        Ok(o) => {
                            row.kinematic = o.kinematic_height;
                            row.pseudo = o.pseudo_height;
                            row.flags = o.flags;
                            row.angle_noise_deg = o.angle_noise_rad.to_degrees();
                            row.window_s = o.window_s;
                            row.odometry_m = o.odometry_m;
                            Some(o.wheel_velocity)
                        }
                        Err(_) => {
                            rejected += 1;
                            None
                        }
                    }
                }
                Some(_) => None,
            };
            if let Some(cmd) = cmd {
                sim.command(cmd);
                steps += 1;
                if opts.record {
                    let (x, y, _) = sim.position();
                    row.t_s = sim.utime() as f64 * 1e-6;
                    row.x_m = x;
                    row.y_m = y;
                    row.yaw_err_deg = sim.yaw_error().to_degrees();
                    row.roll = s.roll;
                    row.pitch = s.pitch;
                    row.rocker = s.rocker;
                    row.command = cmd;
                    row.wheel_speed = sim.wheel_speeds();
                    row.true_height = sim.wheel_centre_heights();
                    trace.push(row);
                }
            }
        }
        sim.advance(dt);
    }
    Ok(RunResult {
        scenario: scenario.name.clone(),
        controller: choice.name().to_string(),
        seed: opts.seed,
        metrics: sim.metrics(),
        steps,
        rejected,
        trace,
    })
}
