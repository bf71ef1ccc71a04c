//! The output limits: a speed limit, and a rate limit over the time since
//! the last command (the per-value rule is [`crate::compensation::limit`]).

use crate::compensation::{limit, limit_finite};
use crate::geometry::WHEELS;

/// The last command and when it was sent, for the rate limit.
#[derive(Debug, Clone)]
pub struct RateLimit {
    /// Largest change per second, m/s² (infinite: none).
    max_rate: f64,
    prev: [f64; WHEELS],
    /// Sample time of `prev`, µs (None before the first command).
    prev_utime: Option<i64>,
}

impl RateLimit {
    /// A limit of `max_accel_mps2` (0: none), starting from standstill.
    pub fn new(max_accel_mps2: f64) -> Self {
        Self {
            max_rate: if max_accel_mps2 > 0.0 {
                max_accel_mps2
            } else {
                f64::INFINITY
            },
            prev: [0.0; WHEELS],
            prev_utime: None,
        }
    }

    /// The last command, m/s.
    pub fn last(&self) -> [f64; WHEELS] {
        self.prev
    }

    /// Take `cmd`, sent at `utime` (µs), as the last command.
    pub fn sync(&mut self, cmd: [f64; WHEELS], utime: i64) {
        self.prev = cmd;
        self.prev_utime = Some(utime);
    }

    /// Limit `cmd` to `±max_speed` and to the rate limit over the time
    /// since the last command (at the very first command that time is
    /// unknown and taken as zero, so a rate-limited controller starts from
    /// standstill), and record it. Returns whether a limit acted.
    #[inline(always)]
    pub fn apply(&mut self, cmd: &mut [f64; WHEELS], utime: i64, max_speed: f64) -> bool {
        let step = if self.max_rate.is_infinite() {
            f64::INFINITY
        } else {
            let dt = self
                .prev_utime
                .map_or(0.0, |u| ((utime - u) as f64 * 1e-6).max(0.0));
            self.max_rate * dt
        };
        let mut hit = false;
        // The usual case, tested once for all four: every value finite and
        // the bounds not negative. Then the four wheels are limited in
        // step (a vector unit runs them as one), else one at a time.
        let finite = |x: &[f64; WHEELS]| x.iter().fold(true, |ok, v| ok & v.is_finite());
        if finite(cmd) & finite(&self.prev) & (max_speed >= 0.0) & (step >= 0.0) {
            let mut changed = [false; WHEELS];
            for i in 0..WHEELS {
                let v = limit_finite(cmd[i], self.prev[i], max_speed, step);
                changed[i] = v != cmd[i];
                cmd[i] = v;
            }
            hit = changed[0] | changed[1] | changed[2] | changed[3];
        } else {
            for (i, c) in cmd.iter_mut().enumerate() {
                let (v, h) = limit(*c, self.prev[i], max_speed, step);
                *c = v;
                hit |= h;
            }
        }
        self.sync(*cmd, utime);
        hit
    }
}
