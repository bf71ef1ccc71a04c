//! The supervisor: everything the daemon decides on each step, as a pure,
//! deterministic state machine over an ordered stream of inputs, each with
//! its arrival time. The live RT thread and `truetrack replay` both run it,
//! so a replay gives the same commands as the live run, bit for bit.
//!
//! Per IMU sample (sensor trigger, at most `max_rate_hz` steps a second),
//! per tick (timer trigger), or per watchdog wake-up when no IMU sample has
//! come for `stale_s`, it:
//! - pairs the IMU sample with the newest rocker sample within
//!   `max_skew_s` of it;
//! - judges staleness by arrival time and skew, never by comparing a
//!   sample's `utime` with a clock;
//! - commands the compensated speeds, the base speeds (a sensor stale for
//!   `stale_s`), or a ramp to zero (stale for `stop_s`, no valid drive
//!   command for `drive_timeout_s`, or none yet), always publishing;
//! - rejects and counts NaN and out-of-range samples and commands, samples
//!   going back in time, and undecodable messages (a rejected input
//!   refreshes no timeout), and resynchronises after `resync_after`
//!   consecutive samples of a new timeline;
//! - passes every command through the output guard: finite, within
//!   `safety.max_speed_mps`, and changing no faster than
//!   `safety.max_accel_mps2` on the arrival clock, whatever the profile and
//!   whatever the samples' `utime` do (a sensor that repeats its `utime`
//!   cannot freeze a command).
//!
//! No allocation, no lock, no I/O.

use truetrack_core::compensation::{base_speeds, limit};
use truetrack_core::{flags, Controller, Sample, StepError, WHEELS};
use truetrack_msgs::truetrack::{
    DriveCmdT, FfStatusT, GyroT, ImuT, RockerT, WheelCmdT, WheelStateT,
};

use super::config::{DaemonConfig, Safety, Trigger, TriggerMode};
use crate::calibrate::arm::DriveStep;
use crate::calibrate::arm_watch::Observation;

/// Which input channel something came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// IMU.
    Imu,
    /// Rocker.
    Rocker,
    /// Drive command.
    Drive,
    /// Wheel state.
    WheelState,
    /// Gyro body rates.
    Gyro,
}

/// One input, with its arrival time (ns, any monotonic clock).
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// An IMU sample.
    Imu(i64, ImuT),
    /// A rocker sample.
    Rocker(i64, RockerT),
    /// A drive command.
    Drive(i64, DriveCmdT),
    /// Measured wheel state.
    WheelState(i64, WheelStateT),
    /// The gyro's body rates.
    Gyro(i64, GyroT),
    /// New heading-hold settings (a config reload, validated).
    Heading(truetrack_core::heading::HeadingConfig),
    /// A message that did not decode (wrong fingerprint, truncated...).
    Undecodable(i64, Source),
    /// A timer tick (timer trigger only).
    Tick(i64),
    /// The RT thread's own clock (sensor trigger): it steps only when no
    /// IMU sample has come for `stale_s` and a watchdog period has passed.
    Watchdog(i64),
}

impl Input {
    /// The sender's time (µs, its `utime`) of a decoded message.
    pub fn sent_us(&self) -> Option<i64> {
        match self {
            Input::Imu(_, m) => Some(m.utime),
            Input::Rocker(_, m) => Some(m.utime),
            Input::Drive(_, m) => Some(m.utime),
            Input::WheelState(_, m) => Some(m.utime),
            Input::Gyro(_, m) => Some(m.utime),
            _ => None,
        }
    }
}

/// What one step publishes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Step {
    /// On the wheel command channel.
    pub cmd: WheelCmdT,
    /// On the status channel.
    pub status: FfStatusT,
    /// What the step shows of the drive, for the arm's online estimate
    /// (`daemon::watch`): None unless the controller ran.
    pub drive: Option<Observation>,
}

const NS: f64 = 1e-9;

/// The supervisor.
#[derive(Debug, Clone)]
pub struct Supervisor {
    ctl: Controller,
    trigger: Trigger,
    safety: Safety,
    imu: Option<(i64, ImuT)>,
    rocker: Option<(i64, RockerT)>,
    drive: Option<(i64, DriveCmdT)>,
    wheels: Option<(i64, [f64; WHEELS])>,
    /// The newest gyro sample: arrival (ns), its utime (µs) and rates.
    gyro: Option<(i64, i64, [f64; 3])>,
    /// utime of the last IMU sample accepted.
    last_imu_utime: Option<i64>,
    /// A run of samples behind the current timeline: (last utime, count).
    new_timeline: Option<(i64, u32)>,
    rejected: i64,
    /// Flags raised by inputs since the last step.
    pending_flags: u32,
    /// Time of the last tick (timer mode), µs.
    last_tick_us: Option<i64>,
    /// The output guard: the last command published, when (ns, arrival
    /// clock; not set by the watchdog's steps before any sample), and its
    /// `utime` if a sample made it (None after a watchdog step).
    out_prev: [f64; WHEELS],
    out_at: Option<i64>,
    out_utime: Option<i64>,
    /// The last step of any kind: when (for the watchdog's schedule), and
    /// its `utime` (for the watchdog's sample times).
    last_step_at: Option<i64>,
    last_step_utime: Option<i64>,
    /// IMU samples merged because they came faster than `max_rate_hz`.
    merged: u64,
    /// The step-rate cap: a token bucket refilled at `max_rate_hz` on the
    /// arrival clock, holding at most `RATE_BURST` steps.
    tokens: f64,
    tokens_at: Option<i64>,
}

/// Steps the rate cap lets through back to back (a burst of samples that
/// arrive together, as a log player or a busy host delivers them), before
/// it holds the rate to `max_rate_hz`.
const RATE_BURST: f64 = 10.0;

/// Largest body rate accepted from the gyro, rad/s (2000°/s, a MEMS
/// gyro's widest range): beyond it a sample is a fault.
const MAX_BODY_RATE: f64 = 35.0;

fn finite(xs: &[f64]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

impl Supervisor {
    /// A supervisor for `cfg` (already validated).
    pub fn new(cfg: &DaemonConfig) -> Result<Self, truetrack_core::ConfigError> {
        Ok(Self {
            ctl: Controller::new(cfg.controller)?,
            trigger: cfg.trigger,
            safety: cfg.safety,
            imu: None,
            rocker: None,
            drive: None,
            wheels: None,
            gyro: None,
            last_imu_utime: None,
            new_timeline: None,
            rejected: 0,
            pending_flags: 0,
            last_tick_us: None,
            out_prev: [0.0; WHEELS],
            out_at: None,
            out_utime: None,
            last_step_at: None,
            last_step_utime: None,
            merged: 0,
            tokens: RATE_BURST,
            tokens_at: None,
        })
    }

    /// The rocker encoder's zero in use, degrees (configured and learned).
    pub fn rocker_zero_deg(&self) -> f64 {
        self.ctl.rocker_zero_deg()
    }

    /// IMU samples merged so far (they came faster than `max_rate_hz`, or
    /// too late to step on).
    pub fn merged(&self) -> u64 {
        self.merged
    }

    /// Whether `input` is an IMU sample that arrived more than `stale_s`
    /// before `now` (ns): the daemon was held up (a stall, a paused
    /// process), and a step on it would publish a command for a moment
    /// long gone. The live RT thread then calls [`Supervisor::absorb`]
    /// instead of [`Supervisor::input`]; a replay never does, since it
    /// handles every input at its arrival time.
    pub fn is_late(&self, input: &Input, now: i64) -> bool {
        matches!(input, Input::Imu(at, _) if (now - at) as f64 * NS > self.safety.stale_s)
    }

    /// Take a late IMU sample as the newest one, without a step (counted
    /// as merged); rejected as `input` would reject it.
    pub fn absorb(&mut self, input: &Input) {
        if let Input::Imu(at, m) = input {
            self.accept_imu(*at, m);
            self.merged += 1;
        }
    }

    /// Check an IMU sample (finite, in range, on the timeline) and keep it
    /// as the newest; false, counted as rejected, if it is not taken.
    fn accept_imu(&mut self, at: i64, m: &ImuT) -> bool {
        let l = &self.ctl.config().limits;
        let in_range = m.roll.abs().to_degrees() <= l.max_roll_deg
            && m.pitch.abs().to_degrees() <= l.max_pitch_deg;
        if !finite(&[m.roll, m.pitch, m.yaw]) || !in_range || !self.accept_imu_time(m.utime) {
            self.reject();
            return false;
        }
        self.imu = Some((at, m.clone()));
        true
    }

    /// Take a step from the rate cap's bucket at arrival time `at` (ns);
    /// false when it is empty.
    fn take_token(&mut self, at: i64) -> bool {
        // The bucket's clock only moves forward: an arrival stamped a
        // little before the last one (the receive times are not strictly
        // monotone) refills nothing, and the interval is not counted twice.
        match self.tokens_at {
            Some(t) if at > t => {
                let refill = (at - t) as f64 * NS * self.trigger.max_rate_hz;
                self.tokens = (self.tokens + refill).min(RATE_BURST);
                self.tokens_at = Some(at);
            }
            Some(_) => {}
            None => self.tokens_at = Some(at),
        }
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }

    /// Inputs rejected so far.
    pub fn rejected(&self) -> i64 {
        self.rejected
    }

    /// Count an input rejected elsewhere (a full queue).
    pub fn count_rejected(&mut self, n: i64) {
        self.rejected += n;
        if n > 0 {
            self.pending_flags |= flags::INPUT_REJECTED;
        }
    }

    fn reject(&mut self) {
        self.rejected += 1;
        self.pending_flags |= flags::INPUT_REJECTED;
    }

    /// Feed one input. Returns the step it triggers, if any.
    pub fn input(&mut self, input: &Input) -> Option<Step> {
        match *input {
            Input::Imu(at, ref m) => {
                if !self.accept_imu(at, m) {
                    return self.fallback_on_trigger(at, m.utime);
                }
                match self.trigger.mode {
                    TriggerMode::Sensor => {
                        if !self.take_token(at) {
                            // Faster than the maximum rate: merged into the
                            // next step, which uses the newest sample.
                            self.merged += 1;
                            return None;
                        }
                        Some(self.step(at, m.utime))
                    }
                    TriggerMode::Timer => None,
                }
            }
            Input::Rocker(at, ref m) => {
                if m.angle.is_finite()
                    && m.angle.abs().to_degrees() <= self.ctl.config().limits.max_rocker_deg
                {
                    self.rocker = Some((at, m.clone()));
                } else {
                    self.reject();
                }
                None
            }
            Input::Drive(at, ref m) => {
                // Out of range is rejected like NaN: it refreshes no
                // timeout, so a planner stuck on a bad value stops the
                // rover after `drive_timeout_s`.
                let l = &self.ctl.config().limits;
                if finite(&[m.forward_velocity, m.yaw_rate])
                    && m.forward_velocity.abs() <= l.max_forward_mps
                    && m.yaw_rate.abs() <= l.max_yaw_rate
                {
                    self.drive = Some((at, m.clone()));
                } else {
                    self.reject();
                }
                None
            }
            Input::WheelState(at, ref m) => {
                let max = 2.0 * self.safety.max_speed_mps;
                if finite(&m.velocity) && m.velocity.iter().all(|v| v.abs() <= max) {
                    self.wheels = Some((at, m.velocity));
                } else {
                    self.reject();
                }
                None
            }
            Input::Gyro(at, ref m) => {
                let r = [m.rate_x, m.rate_y, m.rate_z];
                if finite(&r) && r.iter().all(|v| v.abs() <= MAX_BODY_RATE) {
                    self.gyro = Some((at, m.utime, r));
                } else {
                    self.reject();
                }
                None
            }
            Input::Heading(h) => {
                if self.ctl.set_heading_config(h).is_err() {
                    self.reject();
                }
                None
            }
            Input::Undecodable(_, _) => {
                self.reject();
                None
            }
            Input::Tick(now) => {
                let us = now / 1000;
                if self.last_tick_us.is_some_and(|t| us <= t) {
                    return None;
                }
                self.last_tick_us = Some(us);
                Some(self.step(now, us))
            }
            Input::Watchdog(now) => self.watchdog(now),
        }
    }

    /// When the watchdog is next due (ns on the arrival clock), in sensor
    /// mode: once the IMU has been quiet for `stale_s`, and a watchdog
    /// period after the last step (at once when there is neither).
    pub fn watchdog_due(&self) -> Option<i64> {
        if self.trigger.mode != TriggerMode::Sensor {
            return None;
        }
        let period = (1e9 / self.safety.watchdog_hz) as i64;
        let next = self.last_step_at.map_or(i64::MIN, |t| t + period);
        let stale = self.imu.as_ref().map_or(i64::MIN, |(t, _)| {
            t + (self.safety.stale_s * 1e9) as i64 + 1
        });
        Some(next.max(stale))
    }

    /// A step on the daemon's own clock, when the IMU has gone quiet.
    fn watchdog(&mut self, now: i64) -> Option<Step> {
        let due = self.watchdog_due()?;
        let quiet =
            !matches!(&self.imu, Some((t, _)) if (now - t) as f64 * NS <= self.safety.stale_s);
        if now < due || !quiet {
            return None;
        }
        // Sample time moves on with the arrival clock from the last step.
        let utime = match (self.last_step_utime, self.last_step_at) {
            (Some(u), Some(t)) => u + ((now - t) / 1000).max(1),
            _ => now / 1000,
        };
        self.pending_flags |= flags::WATCHDOG;
        Some(self.step(now, utime))
    }

    /// Is `utime` after the current IMU timeline? A run of `resync_after`
    /// increasing samples behind it starts a new timeline (a sensor that
    /// restarted): the controller resets and carries on.
    fn accept_imu_time(&mut self, utime: i64) -> bool {
        let Some(last) = self.last_imu_utime else {
            self.last_imu_utime = Some(utime);
            return true;
        };
        if utime > last {
            self.last_imu_utime = Some(utime);
            self.new_timeline = None;
            return true;
        }
        let run = match self.new_timeline {
            Some((prev, n)) if utime > prev => n + 1,
            _ => 1,
        };
        self.new_timeline = Some((utime, run));
        if run >= self.safety.resync_after {
            self.new_timeline = None;
            self.last_imu_utime = Some(utime);
            // A rocker sample from the old timeline fails the skew check by
            // itself; one from the new timeline is kept.
            self.ctl.reset();
            return true;
        }
        false
    }

    /// A rejected IMU sample still triggers a step in sensor mode, so the
    /// drives hear a command every step: the previous one while the last
    /// good sample is fresh, then the stale logic.
    fn fallback_on_trigger(&mut self, at: i64, utime: i64) -> Option<Step> {
        if self.trigger.mode != TriggerMode::Sensor {
            return None;
        }
        let fresh = self
            .imu
            .as_ref()
            .is_some_and(|(t, _)| (at - t) as f64 * NS <= self.safety.stale_s);
        let utime = self.last_imu_utime.unwrap_or(utime).max(utime);
        if fresh {
            let mut f = flags::INPUT_REJECTED | std::mem::take(&mut self.pending_flags);
            // Hold the last command while the drive command still asks for
            // motion; an explicit zero, or none, ramps to zero (on the
            // arrival clock, in the guard).
            let moving = match &self.drive {
                Some((t, d)) => {
                    (self.safety.drive_timeout_s <= 0.0
                        || (at - t) as f64 * NS <= self.safety.drive_timeout_s)
                        && (d.forward_velocity != 0.0 || d.yaw_rate != 0.0)
                }
                None => false,
            };
            let cmd = if moving {
                self.ctl.last_command()
            } else {
                self.ctl.reset();
                f |= flags::STOPPED;
                [0.0; WHEELS]
            };
            return Some(self.publish(at, utime, cmd, f));
        }
        Some(self.step(at, utime))
    }

    /// One step at arrival time `now` (ns) and sample time `utime` (µs).
    fn step(&mut self, now: i64, utime: i64) -> Step {
        let mut f = std::mem::take(&mut self.pending_flags);
        let age = |at: i64| (now - at) as f64 * NS;
        let (forward, yaw_rate) = match &self.drive {
            Some((at, d))
                if self.safety.drive_timeout_s <= 0.0
                    || age(*at) <= self.safety.drive_timeout_s =>
            {
                (d.forward_velocity, d.yaw_rate)
            }
            _ => {
                f |= flags::COMMAND_TIMEOUT;
                self.ctl.reset();
                return self.publish(now, utime, [0.0; WHEELS], f | flags::STOPPED);
            }
        };
        let imu_age = self.imu.as_ref().map_or(f64::INFINITY, |(at, _)| age(*at));
        let imu_utime = self.imu.as_ref().map_or(i64::MIN, |(_, m)| m.utime);
        let rocker_age = match &self.rocker {
            Some((at, r))
                if ((r.utime - imu_utime) as f64 * 1e-6).abs() <= self.trigger.max_skew_s =>
            {
                age(*at)
            }
            Some((at, _)) => age(*at)
                .max(self.safety.stale_s + f64::EPSILON)
                .max(imu_age),
            None => f64::INFINITY,
        };
        if imu_age > self.safety.stale_s {
            f |= flags::STALE_IMU;
        }
        if rocker_age > self.safety.stale_s {
            f |= flags::STALE_ROCKER;
        }
        let worst = imu_age.max(rocker_age);
        if worst > self.safety.stop_s {
            self.ctl.reset();
            return self.publish(now, utime, [0.0; WHEELS], f | flags::STOPPED);
        }
        if worst > self.safety.stale_s {
            // The sensor history is dropped: no old sample is ever used for
            // compensation.
            self.ctl.reset();
            let base = base_speeds(&self.ctl.config().geometry, forward, yaw_rate);
            return self.publish(now, utime, base, f | flags::UNCOMPENSATED);
        }
        if let Some((at, v)) = self.wheels {
            if self.safety.wheel_state_max_age_s > 0.0
                && age(at) <= self.safety.wheel_state_max_age_s
            {
                self.ctl.set_measured_wheel_speeds(v);
            }
        }
        let (imu, rocker) = match (&self.imu, &self.rocker) {
            (Some((_, i)), Some((_, r))) => (i, r),
            _ => unreachable!("ages above are infinite without samples"),
        };
        // The gyro's rates count for this step only if they are of this
        // IMU sample (within the trigger's skew on the sensor clock) and
        // fresh; otherwise the step uses the angles alone.
        if let Some((at, gyro_utime, r)) = self.gyro {
            if ((gyro_utime - imu.utime) as f64 * 1e-6).abs() <= self.trigger.max_skew_s
                && age(at) <= self.safety.stale_s
            {
                self.ctl.set_body_rates(r);
            }
        }
        let imu_yaw = imu.yaw;
        let sample = Sample {
            utime,
            roll: imu.roll,
            pitch: imu.pitch,
            rocker: rocker.angle,
            forward,
            yaw_rate,
            yaw: Some(imu.yaw),
        };
        let out = match self.ctl.step(&sample) {
            Err(StepError::Gap { .. }) => {
                self.ctl.reset();
                self.ctl.step(&sample)
            }
            r => r,
        };
        match out {
            Ok(o) => {
                let mut s = self.publish(now, utime, o.wheel_velocity, f | o.flags);
                s.status.kinematic_height = o.kinematic_height;
                s.status.pseudo_height = o.pseudo_height;
                s.status.vertical_velocity = o.vertical_velocity;
                s.status.reference_wheel = o.reference as i8;
                s.status.estimator = o.estimator.code() as i8;
                s.status.angle_noise_deg = o.angle_noise_rad.to_degrees() as f32;
                s.status.rate_noise_dps = o.rate_noise_rad_s.to_degrees() as f32;
                s.status.window_s = o.window_s as f32;
                s.status.odometry_m = o.odometry_m;
                s.drive = Some(Observation {
                    utime,
                    forward,
                    yaw_rate,
                    step: DriveStep {
                        odometry_m: o.odometry_m,
                        height_m: o.kinematic_height,
                        pitch: o.attitude[1],
                        rocker: sample.rocker - self.ctl.rocker_zero_deg().to_radians(),
                        yaw: imu_yaw,
                        stretch: 0,
                    },
                });
                s
            }
            Err(_) => {
                // Out of range (or time not increasing in timer mode): hold
                // the last command for this step and flag it.
                self.reject();
                let f = f | std::mem::take(&mut self.pending_flags);
                let last = self.ctl.last_command();
                self.publish(now, utime, last, f)
            }
        }
    }

    /// The output guard, then the step: every command finite, within
    /// `max_speed_mps`, and changing by at most `max_accel_mps2` times the
    /// time since the last one. Between two steps made by samples whose
    /// `utime` advances, that time is the samples' (as the controller's own
    /// limit, so the guard never acts where that one did, and a replay or a
    /// lockstep simulation gives the same commands); otherwise (a repeated
    /// or frozen `utime`, a step of the watchdog) it is the arrival clock's,
    /// so nothing can hold a speed. A non-finite command ramps every wheel
    /// to zero.
    fn publish(&mut self, now: i64, utime: i64, cmd: [f64; WHEELS], mut flags: u32) -> Step {
        let watchdog = flags & flags::WATCHDOG != 0;
        let dt = match (self.out_utime, self.out_at) {
            (Some(u), _) if !watchdog && utime > u => (utime - u) as f64 * 1e-6,
            (_, Some(t)) => ((now - t) as f64 * NS).max(0.0),
            _ => 0.0,
        };
        let max_step = self.safety.max_accel_mps2 * dt;
        let bad = !finite(&cmd);
        let mut out = [0.0; WHEELS];
        let mut acted = bad;
        for i in 0..WHEELS {
            let target = if bad { 0.0 } else { cmd[i] };
            let (v, hit) = limit(
                target,
                self.out_prev[i],
                self.safety.max_speed_mps,
                max_step,
            );
            out[i] = v;
            acted |= hit;
        }
        if acted {
            flags |= flags::GUARDED;
        }
        if bad {
            flags |= flags::STOPPED;
            self.ctl.reset();
        }
        if out != self.ctl.last_command() {
            self.ctl.sync_command(out, utime);
        }
        self.out_prev = out;
        // The watchdog's zeros before any sample do not start the guard's
        // clock: the first sample's step starts from standstill, as the
        // controller's does.
        if !(watchdog && self.last_imu_utime.is_none()) {
            self.out_at = Some(now);
        }
        self.out_utime = if watchdog { None } else { Some(utime) };
        self.last_step_at = Some(now);
        self.last_step_utime = Some(utime);
        self.make_step(utime, out, flags)
    }

    fn make_step(&self, utime: i64, cmd: [f64; WHEELS], flags: u32) -> Step {
        let source = self.imu.as_ref().map_or(utime, |(_, m)| m.utime);
        Step {
            cmd: WheelCmdT {
                utime,
                source_utime: source,
                velocity: cmd,
            },
            status: FfStatusT {
                utime,
                wheel_velocity: cmd,
                estimator: self.ctl.config().estimator.kind.code() as i8,
                flags: flags as i32,
                rejected_inputs: self.rejected,
                ..FfStatusT::default()
            },
            drive: None,
        }
    }

    /// The command to send when shutting down: zero, flagged stopped.
    pub fn final_zero(&self, utime: i64) -> Step {
        self.make_step(utime, [0.0; WHEELS], flags::STOPPED)
    }
}
