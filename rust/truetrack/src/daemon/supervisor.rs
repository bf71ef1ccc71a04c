//! The supervisor: everything the daemon decides on each step, as a pure,
//! deterministic state machine over an ordered stream of inputs, each with
//! its arrival time. The live RT thread and `truetrack replay` both run it,
//! so a replay gives the same commands as the live run, bit for bit.
//!
//! Per IMU sample (sensor trigger) or per tick (timer trigger) it:
//! - pairs the IMU sample with the newest rocker sample within
//!   `max_skew_s` of it;
//! - judges staleness by arrival time and skew, never by comparing a
//!   sample's `utime` with a clock;
//! - commands the compensated speeds, the base speeds (a sensor stale for
//!   `stale_s`), or a ramp to zero (stale for `stop_s`, no drive command for
//!   `drive_timeout_s`, or no drive command yet), always publishing;
//! - rejects and counts NaN and out-of-range samples, samples going back in
//!   time, and undecodable messages, and resynchronises after
//!   `resync_after` consecutive samples of a new timeline.
//!
//! No allocation, no lock, no I/O.

use truetrack_core::{flags, Controller, Sample, StepError, WHEELS};
use truetrack_msgs::truetrack::{DriveCmdT, FfStatusT, ImuT, RockerT, WheelCmdT, WheelStateT};

use super::config::{DaemonConfig, Safety, Trigger, TriggerMode};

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
    /// A message that did not decode (wrong fingerprint, truncated...).
    Undecodable(i64, Source),
    /// A timer tick (timer trigger only).
    Tick(i64),
}

/// What one step publishes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Step {
    /// On the wheel command channel.
    pub cmd: WheelCmdT,
    /// On the status channel.
    pub status: FfStatusT,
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
    /// utime of the last IMU sample accepted.
    last_imu_utime: Option<i64>,
    /// A run of samples behind the current timeline: (last utime, count).
    new_timeline: Option<(i64, u32)>,
    rejected: i64,
    /// Flags raised by inputs since the last step.
    pending_flags: u32,
    /// Time of the last tick (timer mode), µs.
    last_tick_us: Option<i64>,
}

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
            last_imu_utime: None,
            new_timeline: None,
            rejected: 0,
            pending_flags: 0,
            last_tick_us: None,
        })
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
                let l = &self.ctl.config().limits;
                let in_range = m.roll.abs().to_degrees() <= l.max_roll_deg
                    && m.pitch.abs().to_degrees() <= l.max_pitch_deg;
                if !finite(&[m.roll, m.pitch, m.yaw]) || !in_range {
                    self.reject();
                    return self.fallback_on_trigger(at, m.utime);
                }
                if !self.accept_imu_time(m.utime) {
                    self.reject();
                    return self.fallback_on_trigger(at, m.utime);
                }
                self.imu = Some((at, m.clone()));
                match self.trigger.mode {
                    TriggerMode::Sensor => Some(self.step(at, m.utime)),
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
                if finite(&[m.forward_velocity, m.yaw_rate]) {
                    self.drive = Some((at, m.clone()));
                } else {
                    self.reject();
                }
                None
            }
            Input::WheelState(at, ref m) => {
                if finite(&m.velocity) {
                    self.wheels = Some((at, m.velocity));
                } else {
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
        }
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
        if fresh {
            let f = flags::INPUT_REJECTED | std::mem::take(&mut self.pending_flags);
            let mut s = self.publish(utime, self.ctl.last_command(), f);
            s.cmd.source_utime = self.imu.as_ref().map_or(utime, |(_, m)| m.utime);
            return Some(s);
        }
        Some(self.step(at, self.last_imu_utime.unwrap_or(utime).max(utime)))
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
                let cmd = self.ctl.ramp_to_zero(utime);
                return self.publish(utime, cmd, f | flags::STOPPED);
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
            let cmd = self.ctl.ramp_to_zero(utime);
            return self.publish(utime, cmd, f | flags::STOPPED);
        }
        if worst > self.safety.stale_s {
            let cmd = self.ctl.command_base(utime, forward, yaw_rate);
            return self.publish(utime, cmd, f | flags::UNCOMPENSATED);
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
        let sample = Sample {
            utime,
            roll: imu.roll,
            pitch: imu.pitch,
            rocker: rocker.angle,
            forward,
            yaw_rate,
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
                let mut s = self.publish(utime, o.wheel_velocity, f | o.flags);
                s.status.kinematic_height = o.kinematic_height;
                s.status.pseudo_height = o.pseudo_height;
                s.status.vertical_velocity = o.vertical_velocity;
                s.status.reference_wheel = o.reference as i8;
                s.status.estimator = o.estimator.code() as i8;
                s
            }
            Err(_) => {
                // Out of range (or time not increasing in timer mode): hold
                // the last command for this step and flag it.
                self.reject();
                let f = f | std::mem::take(&mut self.pending_flags);
                self.publish(utime, self.ctl.last_command(), f)
            }
        }
    }

    fn publish(&self, utime: i64, cmd: [f64; WHEELS], flags: u32) -> Step {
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
        }
    }

    /// The command to send when shutting down: zero, flagged stopped.
    pub fn final_zero(&self, utime: i64) -> Step {
        self.publish(utime, [0.0; WHEELS], flags::STOPPED)
    }
}
