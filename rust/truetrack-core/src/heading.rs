//! Heading hold: a closed-loop yaw term over the feedforward.
//!
//! The feedforward removes the yaw the terrain would cause by giving each
//! wheel the speed its path needs; what it cannot see (slip on a steep
//! face, a wheel that cannot climb on its own traction, a model error)
//! still turns the rover. Heading hold closes the loop on the IMU's yaw:
//! the reference heading integrates the commanded yaw rate, and a PID with
//! limits, anti-windup and a deadband adds a yaw-rate correction to the
//! drive command,
//!
//! ```text
//! ψ_ref ← ψ_ref + ω_cmd dt
//! e = wrap(ψ_ref − ψ),  e_d = sign(e) max(|e| − deadband, 0)
//! u = kp e_d + ki ∫e_d dt + kd (ω_cmd − ψ̇)        |u| ≤ max_rate
//! ```
//!
//! `ψ̇` is the Euler yaw rate from the gyro when there is one, else the
//! yaw's own difference.
//!
//! The gains (kp 7, ki 0.2, kd 0.5) were chosen on the home simulator's
//! tuning seeds with a factor of two to spare on both: with drives that
//! follow at once, the derivative term alone is `u ← −kd u` from step to
//! step, so `kd` = 1 sustains an oscillation (a test); and the field
//! trapezoid, the slowest loop (the IMU's latency and low-pass, the
//! drives' lag, a period's delay), rings from kp 10-11 and is no better
//! than the feedforward alone from kp 15 (a test holds twice the default
//! to it). The integral stops growing while the output is at its limit
//! (conditional integration) and is held within what `max_rate` can use. It is off by default: the feedforward figures are
//! the headline, since they are what removes the wheels' fighting and
//! slip; heading hold steers out what is left.
//!
//! A rover at standstill (no forward speed and no yaw rate commanded) is
//! never turned: the reference follows the measured heading there, so that
//! holding still stays holding still.

use serde::{Deserialize, Serialize};

/// Heading hold's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadingConfig {
    /// On or off.
    pub enabled: bool,
    /// Proportional gain, (rad/s) per rad.
    pub kp: f64,
    /// Integral gain, (rad/s) per rad·s.
    pub ki: f64,
    /// Derivative gain, (rad/s) per rad/s.
    pub kd: f64,
    /// Largest yaw-rate correction, rad/s.
    pub max_rate: f64,
    /// Heading error below which nothing is corrected, degrees.
    pub deadband_deg: f64,
}

impl Default for HeadingConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            kp: 7.0,
            ki: 0.2,
            kd: 0.5,
            max_rate: 0.2,
            deadband_deg: 0.0,
        }
    }
}

/// Wrap an angle to (−π, π].
#[inline]
pub fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a - t * (a / t).round();
    if w <= -std::f64::consts::PI {
        w + t
    } else {
        w
    }
}

/// The hold's state.
#[derive(Debug, Clone, Default)]
pub struct HeadingHold {
    cfg: HeadingConfig,
    /// Reference heading, rad (None until the first heading).
    reference: Option<f64>,
    /// Last measured heading, rad, for its difference.
    last: Option<f64>,
    integral: f64,
}

/// What one step of heading hold gave.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Correction {
    /// Yaw-rate correction added to the drive command, rad/s.
    pub rate: f64,
    /// Heading error, rad (reference minus measured).
    pub error: f64,
    /// Whether the hold acted: on, with a heading, and moving.
    pub active: bool,
}

impl HeadingHold {
    /// A hold with these settings.
    pub fn new(cfg: HeadingConfig) -> Self {
        Self {
            cfg,
            ..Self::default()
        }
    }

    /// Its settings.
    pub fn config(&self) -> HeadingConfig {
        self.cfg
    }

    /// Change the settings (a config reload); the state starts afresh when
    /// the hold is switched on.
    pub fn set_config(&mut self, cfg: HeadingConfig) {
        if cfg.enabled && !self.cfg.enabled {
            self.reset();
        }
        self.cfg = cfg;
    }

    /// Forget the reference and the integral (a gap, stale data, a stop):
    /// the next heading becomes the reference.
    pub fn reset(&mut self) {
        self.reference = None;
        self.last = None;
        self.integral = 0.0;
    }

    /// One step of `dt` seconds: the commanded forward speed (m/s) and yaw
    /// rate (rad/s), the measured heading `yaw` (rad) and, if known, its
    /// rate (rad/s). Returns no correction when off, without a heading,
    /// or at standstill.
    #[inline(always)]
    pub fn update(
        &mut self,
        forward: f64,
        yaw_rate: f64,
        yaw: Option<f64>,
        yaw_dot: Option<f64>,
        dt: f64,
    ) -> Correction {
        let c = self.cfg;
        let Some(yaw) = yaw.filter(|_| c.enabled) else {
            self.reset();
            return Correction::default();
        };
        if forward == 0.0 && yaw_rate == 0.0 {
            self.reference = Some(yaw);
            self.last = Some(yaw);
            self.integral = 0.0;
            return Correction::default();
        }
        let reference = match self.reference {
            Some(r) if dt > 0.0 => wrap(r + yaw_rate * dt),
            _ => yaw,
        };
        self.reference = Some(reference);
        let error = wrap(reference - yaw);
        let db = c.deadband_deg.to_radians();
        let e = if error.abs() <= db {
            0.0
        } else {
            error - db.copysign(error)
        };
        let rate = yaw_dot.or_else(|| match self.last {
            Some(l) if dt > 0.0 => Some(wrap(yaw - l) / dt),
            _ => None,
        });
        self.last = Some(yaw);
        let d = rate.map_or(0.0, |r| c.kd * (yaw_rate - r));
        let p = c.kp * e + d;
        let i_next = self.integral + e * dt;
        let unclamped = p + c.ki * i_next;
        let saturated = unclamped.abs() > c.max_rate;
        // Conditional integration: no growth that pushes further into the
        // limit; and the integral alone never exceeds the limit.
        if !saturated || (i_next.abs() < self.integral.abs()) {
            self.integral = i_next;
        }
        if c.ki > 0.0 {
            let cap = c.max_rate / c.ki;
            self.integral = self.integral.clamp(-cap, cap);
        }
        let out = (p + c.ki * self.integral).clamp(-c.max_rate, c.max_rate);
        Correction {
            rate: out,
            error,
            active: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The defaults' structure at gains the tests' arithmetic is written
    /// for.
    fn on() -> HeadingConfig {
        HeadingConfig {
            enabled: true,
            kp: 1.0,
            ki: 0.2,
            kd: 0.0,
            max_rate: 0.1,
            deadband_deg: 0.0,
        }
    }

    /// A rover whose heading drifts at `disturbance` rad/s and turns at
    /// the correction it is given; `steps` at 20 Hz; returns the error.
    fn closed_loop(cfg: HeadingConfig, disturbance: f64, steps: usize) -> f64 {
        let mut h = HeadingHold::new(cfg);
        let mut yaw = 0.0;
        let dt = 0.05;
        let mut err = 0.0;
        for _ in 0..steps {
            let c = h.update(0.13, 0.0, Some(yaw), None, dt);
            err = c.error;
            yaw = wrap(yaw + (disturbance + c.rate) * dt);
        }
        err
    }

    #[test]
    fn a_steady_disturbance_is_held_to_zero_by_the_integral() {
        let e = closed_loop(on(), 0.02, 2000);
        assert!(e.abs() < 1e-6, "{e}");
        // Without the integral, the error stays at −disturbance / kp.
        let p_only = closed_loop(HeadingConfig { ki: 0.0, ..on() }, 0.02, 2000);
        assert!((p_only + 0.02).abs() < 1e-3, "{p_only}");
    }

    /// The default gains settle a disturbance with drives that follow at
    /// once (the home simulator's ideal drives, the fastest loop the hold
    /// meets); a derivative gain of 1, twice the default, does not: the
    /// yaw-rate error then changes sign every step at the same size.
    #[test]
    fn the_default_derivative_gain_has_a_factor_of_two_to_spare() {
        // Without the integral, whose slow mode is not the subject here.
        let d = HeadingConfig {
            enabled: true,
            ki: 0.0,
            ..HeadingConfig::default()
        };
        let settle = |cfg: HeadingConfig| {
            let mut h = HeadingHold::new(cfg);
            let (mut yaw, dt) = (0.0, 0.05);
            let mut rates = [0.0; 2];
            for k in 0..400 {
                // A kick: 0.05 rad/s of slip for one step.
                let disturbance = if k == 10 { 0.05 } else { 0.0 };
                let c = h.update(0.13, 0.0, Some(yaw), None, dt);
                yaw = wrap(yaw + (disturbance + c.rate) * dt);
                rates = [rates[1], c.rate];
            }
            (yaw.abs(), rates[0].abs().max(rates[1].abs()))
        };
        let (e, r) = settle(d);
        assert!(e < 1e-9 && r < 1e-9, "default: error {e}, rate {r}");
        let (_, r) = settle(HeadingConfig { kd: 1.0, ..d });
        assert!(r > 1e-4, "kd 1: rate {r}");
    }

    #[test]
    fn the_output_is_limited_and_does_not_wind_up() {
        let mut h = HeadingHold::new(on());
        let dt = 0.05;
        // The rover is held 30° off its heading for 20 s (a wheel stuck):
        // the output stays at the limit and the integral does not grow
        // past what the limit can use.
        h.update(0.13, 0.0, Some(0.0), None, dt);
        let mut yaw = 30f64.to_radians();
        for _ in 0..400 {
            let c = h.update(0.13, 0.0, Some(yaw), None, dt);
            assert!(c.rate.abs() <= 0.1 + 1e-12);
        }
        assert!(h.integral.abs() <= 0.1 / 0.2 + 1e-12, "{}", h.integral);
        // Released, it turns back; the overshoot is what the bounded
        // integral can drive, not 20 s of accumulated error.
        let mut overshoot: f64 = 0.0;
        for _ in 0..1200 {
            let c = h.update(0.13, 0.0, Some(yaw), None, dt);
            yaw = wrap(yaw + c.rate * dt);
            overshoot = overshoot.max(-yaw);
        }
        assert!(yaw.abs() < 1e-3, "{yaw}");
        assert!(
            overshoot < 12f64.to_radians(),
            "{}°",
            overshoot.to_degrees()
        );
    }

    #[test]
    fn the_deadband_leaves_small_errors_alone() {
        let mut h = HeadingHold::new(HeadingConfig {
            deadband_deg: 0.5,
            ..on()
        });
        h.update(0.13, 0.0, Some(0.0), None, 0.05);
        let c = h.update(0.13, 0.0, Some(0.4f64.to_radians()), None, 0.05);
        assert_eq!(c.rate, 0.0);
        let c = h.update(0.13, 0.0, Some(1.0f64.to_radians()), None, 0.05);
        assert!(c.rate < 0.0, "{c:?}");
    }

    #[test]
    fn standstill_is_never_turned_and_off_is_off() {
        let mut h = HeadingHold::new(on());
        for k in 0..100 {
            let c = h.update(0.0, 0.0, Some(0.01 * k as f64), None, 0.05);
            assert_eq!(c.rate, 0.0);
        }
        let mut off = HeadingHold::new(HeadingConfig {
            enabled: false,
            ..on()
        });
        for k in 0..100 {
            let c = off.update(0.13, 0.0, Some(0.01 * k as f64), None, 0.05);
            assert_eq!(c, Correction::default());
        }
    }

    #[test]
    fn the_reference_follows_the_commanded_turn_across_pi() {
        let mut h = HeadingHold::new(on());
        let dt = 0.05;
        let w = 0.5;
        let mut yaw = 3.0;
        for _ in 0..200 {
            // The rover turns exactly as commanded, through ±π.
            let c = h.update(0.1, w, Some(yaw), Some(w), dt);
            assert!(c.error.abs() < 1e-9, "{c:?}");
            yaw = wrap(yaw + w * dt);
        }
    }

    #[test]
    fn wrap_is_in_range() {
        for a in [-7.0, -3.2, -1.0, 0.0, 3.1, 3.2, 10.0, std::f64::consts::PI] {
            let w = wrap(a);
            assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            let turns = (a - w) / std::f64::consts::TAU;
            assert!((turns - turns.round()).abs() < 1e-12, "{a}: {w}");
        }
    }
}
