//! Roll and pitch fused from the IMU's angles and its gyro's body rates.
//!
//! Differentiating noisy angles is what limits the controller under
//! vibration: the derivative must then average over a long window, which
//! lags and rounds every ramp's edge. An IMU that also reports its body
//! angular rates measures the attitude's rate directly. A complementary
//! filter uses each for what it is good at: the gyro over short times
//! (its noise integrates to little), the angles over long ones (they do
//! not drift). It is of second order, so that it also learns the gyro's
//! bias: with crossover `ω = 1/τ` and the angle's innovation `e`,
//!
//! ```text
//! a ← a + (ė(p, q, r; a) − b) dt      predict with the Euler rates
//! a ← a + 2ω e dt                     correct towards the measured angle
//! b ← b − ω² e dt                     learn the rate bias
//! ```
//!
//! which is critically damped. The Euler rates come from the body rates at
//! the fused attitude (ZYX, REP-103 body axes, pitch positive nose down):
//! `φ̇ = p + (q sin φ + r cos φ) tan θ`, `θ̇ = q cos φ − r sin φ`.
//!
//! A white angle noise `σ` per sample leaves `σ √(ω dt)` on the fused
//! angle (the correction's low-pass), and the gyro's noise `σ_g` adds
//! `σ_g √(dt / ω)`: [`AttitudeFilter::fused_noise`].

/// Euler rates (roll, pitch), rad/s, from body rates (x, y, z), rad/s, at
/// the attitude `roll`, `pitch`, rad.
#[inline]
pub fn euler_rates(rates: [f64; 3], roll: f64, pitch: f64) -> [f64; 2] {
    let (sr, cr) = roll.sin_cos();
    let [p, q, r] = rates;
    [p + (q * sr + r * cr) * pitch.tan(), q * cr - r * sr]
}

/// The fusion's state.
#[derive(Debug, Clone)]
pub struct AttitudeFilter {
    /// Crossover, rad/s (`1 / tau_s`).
    omega: f64,
    /// Fused roll and pitch, rad.
    angle: [f64; 2],
    /// Estimated bias of the Euler rates, rad/s.
    bias: [f64; 2],
    /// Whether `angle` holds a fused attitude.
    valid: bool,
}

impl AttitudeFilter {
    /// A filter with crossover time constant `tau_s`, s (> 0).
    pub fn new(tau_s: f64) -> Self {
        Self {
            omega: 1.0 / tau_s.max(1e-3),
            angle: [0.0; 2],
            bias: [0.0; 2],
            valid: false,
        }
    }

    /// Drop the fused attitude (no rates this step, or a gap); the bias is
    /// the gyro's and is kept.
    pub fn reset(&mut self) {
        self.valid = false;
    }

    /// The estimated rate bias (roll, pitch), rad/s.
    pub fn bias(&self) -> [f64; 2] {
        self.bias
    }

    /// The fused roll and pitch, rad, after a step of `dt` seconds with
    /// the measured angles `measured` (rad) and body rates `rates` (rad/s).
    /// The first step after a reset (or with `dt` = 0), and a step of half
    /// the time constant or more (the filter would be unstable), return
    /// the measured angles.
    pub fn update(&mut self, measured: [f64; 2], rates: [f64; 3], dt: f64) -> [f64; 2] {
        let w = self.omega;
        if !self.valid || dt <= 0.0 || 2.0 * w * dt >= 1.0 {
            self.angle = measured;
            self.valid = true;
            return measured;
        }
        let e_dot = euler_rates(rates, self.angle[0], self.angle[1]);
        let (k1, k2) = (2.0 * w * dt, w * w * dt);
        for j in 0..2 {
            self.angle[j] += (e_dot[j] - self.bias[j]) * dt;
            let e = measured[j] - self.angle[j];
            self.angle[j] += k1 * e;
            self.bias[j] -= k2 * e;
        }
        self.angle
    }

    /// The noise left on the fused angles, rad RMS per sample, for an
    /// angle noise `angle_noise` (rad) and a rate noise `rate_noise`
    /// (rad/s) per sample at period `dt` (s).
    pub fn fused_noise(&self, angle_noise: f64, rate_noise: f64, dt: f64) -> f64 {
        let w = self.omega;
        (angle_noise * angle_noise * (w * dt).min(1.0) + rate_noise * rate_noise * dt / w).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_rates_invert_the_body_rates_of_a_known_motion() {
        // A body at roll 0.3, pitch -0.2 turning about its Euler axes at
        // (0.1, -0.05, 0.2) rad/s has these body rates (the inverse map).
        let (roll, pitch) = (0.3f64, -0.2f64);
        let (dr, dp, dy) = (0.1, -0.05, 0.2);
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let body = [
            dr - dy * sp,
            dp * cr + dy * sr * cp,
            -dp * sr + dy * cr * cp,
        ];
        let e = euler_rates(body, roll, pitch);
        assert!(
            (e[0] - dr).abs() < 1e-15 && (e[1] - dp).abs() < 1e-15,
            "{e:?}"
        );
    }

    #[test]
    fn it_tracks_a_ramp_and_learns_a_bias() {
        let mut f = AttitudeFilter::new(1.0);
        let dt = 0.05;
        let bias = 0.01;
        let mut out = [0.0; 2];
        for k in 0..400 {
            let t = k as f64 * dt;
            // Pitching at 0.1 rad/s, level roll; the gyro reads a bias on
            // its y axis.
            let measured = [0.0, 0.1 * t];
            out = f.update(measured, [0.0, 0.1 + bias, 0.0], dt);
        }
        let t = 399.0 * dt;
        assert!((out[1] - 0.1 * t).abs() < 1e-6, "{out:?}");
        assert!((f.bias()[1] - bias).abs() < 1e-6, "{:?}", f.bias());
    }

    #[test]
    fn the_first_step_after_a_reset_is_the_measurement() {
        let mut f = AttitudeFilter::new(1.0);
        f.update([0.1, 0.2], [0.0; 3], 0.0);
        f.update([0.1, 0.2], [1.0, 1.0, 0.0], 0.05);
        f.reset();
        assert_eq!(f.update([0.3, -0.1], [1.0; 3], 0.05), [0.3, -0.1]);
    }
}
