//! The simulated rover's own body: where its wheel centres are, written
//! from the rover's geometry. It is not the controller's kinematic model
//! (`truetrack_core::kinematics`), so that the two can disagree: the
//! simulated rover may have its wheels on their true track inside the
//! rocker pivots, other lengths than the controller assumes, or a rocker
//! encoder whose zero is off.

use serde::{Deserialize, Serialize};
use truetrack_core::geometry::Geometry;

/// Wheels, in the order FL, FR, RL, RR.
pub const WHEELS: usize = 4;

/// The simulated rover's geometry. Lengths in m, angles in rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Rocker pivot to pivot, across.
    pub pivot_spacing_m: f64,
    /// Pivot to wheel centre.
    pub arm_m: f64,
    /// Arms below horizontal at a level rocker.
    pub arm_angle_rad: f64,
    /// Wheel radius.
    pub wheel_radius_m: f64,
    /// Wheel centre to the rover's centre line, across.
    pub wheel_lateral_m: f64,
    /// What the rocker encoder reads at a true angle of zero.
    pub rocker_zero_rad: f64,
    /// The track the rover turns with when its sides' speeds differ: the
    /// wheel track widened by the skid-steer losses, m.
    pub skid_track_m: f64,
    /// How far the rear wheels run to the side of the front wheels'
    /// tracks, m (positive: outboard). Features narrower than the offset
    /// are then met by one wheel of a side only.
    pub rear_track_offset_m: f64,
}

/// A scenario's `[truth]`: the simulated rover's geometry where it differs
/// from the controller's (every key optional; degrees for angles).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Truth {
    /// Rocker pivot to pivot, m.
    pub pivot_spacing_m: Option<f64>,
    /// Pivot to wheel centre, m.
    pub arm_m: Option<f64>,
    /// Arms below horizontal, degrees.
    pub arm_angle_deg: Option<f64>,
    /// Wheel radius, m.
    pub wheel_radius_m: Option<f64>,
    /// Wheel centre to wheel centre across, m (ORYX 2.0: 0.76).
    pub wheel_track_m: Option<f64>,
    /// Rocker encoder zero offset, degrees.
    pub rocker_zero_deg: Option<f64>,
    /// The track the rover turns with under skid steering, m (the
    /// controller's `geometry.track_m × icr_expansion` by default).
    pub skid_track_m: Option<f64>,
    /// Rear wheels' tracks to the side of the front wheels', m.
    pub rear_track_offset_m: Option<f64>,
}

impl Truth {
    /// The model mismatch the figures are measured under: a rover built
    /// differently from `g` by ρ and ℓ 3 % (opposite ways), φ 1°, the wheel
    /// radius 5 mm and the rocker encoder's zero 0.5°, all at once, in the
    /// direction of `sign` (+1 or −1: ρ longer and ℓ shorter with +1).
    pub fn mismatch(g: &Geometry, sign: f64) -> Truth {
        Truth {
            pivot_spacing_m: Some(g.rho_m * (1.0 + 0.03 * sign)),
            arm_m: Some(g.arm_m * (1.0 - 0.03 * sign)),
            arm_angle_deg: Some(g.phi_deg + sign),
            wheel_radius_m: Some(g.wheel_radius_m + 0.005 * sign),
            rocker_zero_deg: Some(0.5 * sign),
            ..Default::default()
        }
    }
}

impl Body {
    /// The body the controller assumes: its lengths, and the wheels at the
    /// pivots' lateral position.
    pub fn assumed_by(g: &Geometry) -> Body {
        Body {
            pivot_spacing_m: g.rho_m,
            arm_m: g.arm_m,
            arm_angle_rad: g.phi_rad(),
            wheel_radius_m: g.wheel_radius_m,
            wheel_lateral_m: g.wheel_y_m(),
            rocker_zero_rad: 0.0,
            skid_track_m: g.icr_expansion * g.track_m,
            rear_track_offset_m: 0.0,
        }
    }

    /// `self` with a scenario's `[truth]` applied.
    pub fn with(mut self, t: &Truth) -> Body {
        if let Some(v) = t.pivot_spacing_m {
            self.pivot_spacing_m = v;
        }
        if let Some(v) = t.arm_m {
            self.arm_m = v;
        }
        if let Some(v) = t.arm_angle_deg {
            self.arm_angle_rad = v.to_radians();
        }
        if let Some(v) = t.wheel_radius_m {
            self.wheel_radius_m = v;
        }
        if let Some(v) = t.wheel_track_m {
            self.wheel_lateral_m = 0.5 * v;
        }
        if let Some(v) = t.rocker_zero_deg {
            self.rocker_zero_rad = v.to_radians();
        }
        if let Some(v) = t.skid_track_m {
            self.skid_track_m = v;
        }
        if let Some(v) = t.rear_track_offset_m {
            self.rear_track_offset_m = v;
        }
        self
    }

    /// Whether every length is positive and the angles are sane; the key
    /// that is not.
    pub fn check(&self) -> Result<(), &'static str> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !ok(self.pivot_spacing_m) {
            return Err("truth.pivot_spacing_m");
        }
        if !ok(self.arm_m) {
            return Err("truth.arm_m");
        }
        if !(self.arm_angle_rad.is_finite() && self.arm_angle_rad.abs() < 1.2) {
            return Err("truth.arm_angle_deg");
        }
        if !ok(self.wheel_radius_m) {
            return Err("truth.wheel_radius_m");
        }
        if !ok(self.wheel_lateral_m) {
            return Err("truth.wheel_track_m");
        }
        if !(self.rocker_zero_rad.is_finite() && self.rocker_zero_rad.abs() < 0.2) {
            return Err("truth.rocker_zero_deg");
        }
        if !ok(self.skid_track_m) {
            return Err("truth.skid_track_m");
        }
        if !(self.rear_track_offset_m.is_finite() && self.rear_track_offset_m.abs() < 0.5) {
            return Err("truth.rear_track_offset_m");
        }
        Ok(())
    }

    /// Wheel centres in the chassis frame (x forward, y left, z up, from
    /// the rocker pivots' axis), FL, FR, RL, RR, for a right rocker at
    /// `theta` (positive raises the front-right wheel; the left rocker
    /// turns by `-theta`).
    pub fn wheels_in_chassis(&self, theta: f64) -> [[f64; 3]; WHEELS] {
        let (l, phi, y) = (self.arm_m, self.arm_angle_rad, self.wheel_lateral_m);
        // A rocker at angle `a`: front wheel at (l cos(a - phi), l sin(a -
        // phi)), rear wheel at (-l cos(a + phi), -l sin(a + phi)), in (x, z).
        let front = |a: f64| (l * (a - phi).cos(), l * (a - phi).sin());
        let rear = |a: f64| (-l * (a + phi).cos(), -l * (a + phi).sin());
        let (fl, rl) = (front(-theta), rear(-theta));
        let (fr, rr) = (front(theta), rear(theta));
        [
            [fl.0, y, fl.1],
            [fr.0, -y, fr.1],
            [rl.0, y, rl.1],
            [rr.0, -y, rr.1],
        ]
    }

    /// Wheel centres relative to the chassis origin in the level frame
    /// (world axes turned by the heading only): `Ry(pitch)·Rx(roll)` applied
    /// to [`Body::wheels_in_chassis`], with pitch positive nose down and
    /// roll positive left side up.
    pub fn wheels_level(&self, roll: f64, pitch: f64, theta: f64) -> [[f64; 3]; WHEELS] {
        let (sb, cb) = pitch.sin_cos();
        let (sg, cg) = roll.sin_cos();
        self.wheels_in_chassis(theta).map(|[x, y, z]| {
            // Rx(roll), then Ry(pitch).
            let (y1, z1) = (y * cg - z * sg, y * sg + z * cg);
            [x * cb + z1 * sb, y1, -x * sb + z1 * cb]
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use truetrack_core::kinematics::{exact_jacobian, exact_z_x};

    #[test]
    fn agrees_with_the_controllers_model_where_it_must() {
        // With the controller's own body (wheels at the pivots), the two
        // models are the same function, written twice.
        let g = Geometry::ORYX2;
        let b = Body::assumed_by(&g);
        for &(roll, pitch, theta) in &[
            (0.0, 0.0, 0.0),
            (0.1, -0.2, 0.05),
            (-0.3, 0.25, -0.2),
            (0.02, 0.4, 0.3),
        ] {
            let w = b.wheels_level(roll, pitch, theta);
            let (h, x) = exact_z_x(&g, roll, pitch, theta);
            let (_, y) = exact_jacobian(&g, roll, pitch, theta);
            for i in 0..WHEELS {
                assert!((w[i][0] - x[i]).abs() < 1e-12, "x {i}");
                assert!((w[i][1] - y[i]).abs() < 1e-12, "y {i}");
                assert!((w[i][2] - h[i]).abs() < 1e-12, "z {i}");
            }
        }
    }

    #[test]
    fn disagrees_where_the_controller_approximates() {
        // On the true 0.76 m track a roll moves the wheels less than the
        // controller's pivots-wide model says: 0.1 rad gives 3.8 cm, not 4.3.
        let g = Geometry::ORYX2;
        let b = Body::assumed_by(&g).with(&Truth {
            wheel_track_m: Some(0.76),
            ..Truth::default()
        });
        let w = b.wheels_level(0.1, 0.0, 0.0);
        let (h, _) = exact_z_x(&g, 0.1, 0.0, 0.0);
        let rise = w[0][2] - w[1][2];
        let assumed = h[0] - h[1];
        assert!((rise - 0.76 * 0.1f64.sin()).abs() < 1e-12, "{rise}");
        assert!(
            (assumed - rise - 0.101 * 0.1f64.sin()).abs() < 1e-9,
            "{assumed} {rise}"
        );
    }
}
