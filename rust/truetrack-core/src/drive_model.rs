//! What the drives really did: each wheel's surface speed over the step
//! that just ended, measured (`wheel_state_t`) or, without a measurement,
//! modelled from the past commands (a first-order lag after a transport
//! delay, [`crate::config::ActuatorConfig`]).

use crate::config::{ActuatorConfig, MAX_DELAY_STEPS};
use crate::geometry::WHEELS;

/// The drive model's state.
#[derive(Debug, Clone)]
pub struct DriveModel {
    cfg: ActuatorConfig,
    /// Past commands, a ring.
    history: [[f64; WHEELS]; MAX_DELAY_STEPS + 1],
    head: usize,
    speed: [f64; WHEELS],
    measured: Option<[f64; WHEELS]>,
    /// Last (dt, 1 - exp(-dt/τ)), to skip `exp` when the rate is steady.
    lag_cache: (f64, f64),
}

impl DriveModel {
    /// A model of `cfg`'s drives, at standstill.
    pub fn new(cfg: ActuatorConfig) -> Self {
        Self {
            cfg,
            history: [[0.0; WHEELS]; MAX_DELAY_STEPS + 1],
            head: 0,
            speed: [0.0; WHEELS],
            measured: None,
            lag_cache: (f64::NAN, 0.0),
        }
    }

    /// The wheels' surface speeds over the last step, m/s.
    pub fn speeds(&self) -> [f64; WHEELS] {
        self.speed
    }

    /// Measured speeds for the next step (m/s); they replace the model's
    /// estimate for that step. Non-finite values are ignored.
    pub fn set_measured(&mut self, v: [f64; WHEELS]) {
        if v.iter().all(|x| x.is_finite()) {
            self.measured = Some(v);
        }
    }

    /// Advance by one step of `dt` seconds.
    #[inline(always)]
    pub fn update(&mut self, dt: f64) {
        if let Some(m) = self.measured.take() {
            self.speed = m;
            return;
        }
        let a = &self.cfg;
        let n = MAX_DELAY_STEPS + 1;
        let back = 1 + a.delay_steps.min(MAX_DELAY_STEPS);
        let k = if self.head >= back {
            self.head - back
        } else {
            self.head + n - back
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
        for (w, ui) in self.speed.iter_mut().zip(u) {
            *w += alpha * (ui - *w);
        }
    }

    /// Record the command sent at the end of a step.
    pub fn record(&mut self, cmd: [f64; WHEELS]) {
        self.history[self.head] = cmd;
        self.head += 1;
        if self.head == MAX_DELAY_STEPS + 1 {
            self.head = 0;
        }
    }
}
