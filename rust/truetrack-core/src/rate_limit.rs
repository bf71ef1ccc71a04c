//! The output limits: a speed limit, and a rate limit over the time since
//! the last command (the per-value rule is [`crate::compensation::limit`]).

use crate::avx::Avx;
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
        self.apply_with(cmd, utime, max_speed, None)
    }

    /// [`Self::apply`], with the AVX form of the usual case where `avx`
    /// says the CPU has it (the same bits).
    #[inline(always)]
    pub(crate) fn apply_with(
        &mut self,
        cmd: &mut [f64; WHEELS],
        utime: i64,
        max_speed: f64,
        avx: Option<Avx>,
    ) -> bool {
        let step = if self.max_rate.is_infinite() {
            f64::INFINITY
        } else {
            let dt = self
                .prev_utime
                .map_or(0.0, |u| ((utime - u) as f64 * 1e-6).max(0.0));
            self.max_rate * dt
        };
        let kernel = avx.and_then(|a| a.limit_finite(cmd, &self.prev, max_speed, step));
        let hit = match kernel {
            Some((limited, hit)) => {
                *cmd = limited;
                hit
            }
            None => self.limit_portable(cmd, max_speed, step),
        };
        self.sync(*cmd, utime);
        hit
    }

    /// `cmd` limited to `±max_speed` and to `step` (m/s) from the last
    /// command, in portable code; whether a limit acted.
    #[inline(always)]
    fn limit_portable(&self, cmd: &mut [f64; WHEELS], max_speed: f64, step: f64) -> bool {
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
        hit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The four wheels limited in step give what `limit` gives one wheel
    /// at a time, to the bit, with the same flag: over finite commands,
    /// NaN and infinite ones, with and without a rate limit, and negative
    /// and NaN speed limits (the path one at a time); the AVX kernel too,
    /// where this CPU has AVX.
    #[test]
    fn in_step_is_one_at_a_time() {
        let mut rng = crate::test_rng::XorShift(0x2545_f491_4f6c_dd1d);
        let mut next = move || rng.unit();
        let odd = [f64::NAN, f64::INFINITY, -f64::INFINITY, 0.0, -0.0];
        let (mut fast, mut slow) = (0, 0);
        for k in 0..20_000 {
            let accel = if k % 3 == 0 { 0.0 } else { 4.0 * next() };
            let mut lim = RateLimit::new(accel);
            let max_speed = match k % 50 {
                0 => -1.0,
                1 => f64::NAN,
                _ => 1.5 * next(),
            };
            let prev: [f64; WHEELS] = std::array::from_fn(|_| 2.0 * next() - 1.0);
            lim.sync(prev, 1_000_000);
            let mut cmd: [f64; WHEELS] = std::array::from_fn(|_| 2.0 * next() - 1.0);
            if k % 7 == 0 {
                cmd[k % WHEELS] = odd[k % odd.len()];
            }
            let utime = 1_000_000 + (next() * 100_000.0) as i64;
            let step = if accel > 0.0 {
                accel * ((utime - 1_000_000) as f64 * 1e-6)
            } else {
                f64::INFINITY
            };
            let mut want = cmd;
            let mut want_hit = false;
            for i in 0..WHEELS {
                let (v, h) = limit(cmd[i], prev[i], max_speed, step);
                want[i] = v;
                want_hit |= h;
            }
            let all_finite = cmd.iter().all(|v| v.is_finite()) && max_speed >= 0.0;
            if all_finite {
                fast += 1;
            } else {
                slow += 1;
            }
            let mut kernel = (lim.clone(), cmd);
            let hit = lim.apply(&mut cmd, utime, max_speed);
            assert_eq!(cmd.map(f64::to_bits), want.map(f64::to_bits), "step {k}");
            assert_eq!(hit, want_hit, "step {k}");
            assert_eq!(lim.last().map(f64::to_bits), want.map(f64::to_bits));
            // The AVX copy's kernel, where this CPU has AVX: the same.
            if let Some(avx) = crate::avx::Avx::detect() {
                let hit = kernel
                    .0
                    .apply_with(&mut kernel.1, utime, max_speed, Some(avx));
                assert_eq!(
                    kernel.1.map(f64::to_bits),
                    want.map(f64::to_bits),
                    "step {k}"
                );
                assert_eq!(hit, want_hit, "step {k}");
            }
        }
        assert!(
            fast > 10_000 && slow > 1_000,
            "{fast} in step, {slow} one at a time"
        );
    }
}
