//! The rocker encoder's zero, learned while driving
//! ([`crate::config::SensorConfig::learn_rocker_zero`]).
//!
//! Four wheel centres on a plane have no twist: `FL − FR − RL + RR = 0`
//! for their level-frame heights, at any roll, pitch and rocker angle,
//! because the centres' footprint is a parallelogram. Roll and pitch, and
//! their noise, tilt all four heights as a plane and leave the twist alone;
//! the rocker's angle is what moves it (`∂twist/∂θ = −ℓ cos φ cos θ`, with
//! the twist a quarter of that sum). So a twist that stays the same over
//! more than a wheelbase of travel is not the ground (one wheel on a
//! plateau lasts until its rocker partner climbs on too, a wheelbase
//! later): it is the encoder's zero error, and the learner takes it off.
//!
//! An uncorrected zero error matters more than its size suggests: the
//! anchored preview writes the recorded ground as the ground under the
//! trailing wheel plus the two wheels' height difference, and the zero's
//! error adds a constant to that difference, opposite on the two sides. The
//! recording then climbs by it every wheelbase, without end: 0.5° of error
//! gave 0.8° of heading and 0.2 m of sideways error over 26 m of level
//! ground, 2° gave 7°. The preview's memory is cleared whenever the
//! learned zero has moved by [`CLEAR_RAD`] since it was last cleared, so
//! that what was recorded with the error does not outlive it.

use crate::geometry::{Geometry, WHEELS};

/// How far the twist may wander while it counts as the same, m.
pub const STEADY_M: f64 = 0.000_5;

/// How many wheelbases of travel the twist must stay the same for.
pub const STEADY_WHEELBASES: f64 = 1.5;

/// The largest zero error learned, rad (3°): a twist beyond it is
/// terrain, or an encoder that needs `truetrack calibrate`.
pub const MAX_RAD: f64 = std::f64::consts::PI / 60.0;

/// The attitudes learned on: `roll² + pitch² + rocker²` below this, rad²
/// (each about 20° at most).
pub const MODERATE_RAD2: f64 = 0.36;

/// A change of the learned zero that clears the preview's memory, rad
/// (0.2°).
pub const CLEAR_RAD: f64 = std::f64::consts::PI / 900.0;

/// The twist of four wheel heights (FL, FR, RL, RR), m: a quarter of
/// `FL − FR − RL + RR`.
#[inline]
pub fn twist(h: &[f64; WHEELS]) -> f64 {
    ((h[0] - h[1]) - (h[2] - h[3])) * 0.25
}

/// The learner's state. Fixed size; no allocation.
#[derive(Debug, Clone, Copy)]
pub struct RockerZero {
    /// `ℓ cos φ`, m.
    reach_m: f64,
    /// Travel over which the twist must stay the same, m.
    steady_m: f64,
    /// The distance over which the learned zero follows the twist, m.
    learn_m: f64,
    /// The learned zero, rad: taken off the rocker angle (after the
    /// configured zero).
    learned: f64,
    /// The learned zero when the preview's memory was last cleared.
    cleared: f64,
    /// The zero error the uncorrected angle implied at the start of the
    /// current steady stretch, rad (NaN: none started), and the travel
    /// since, m.
    start: f64,
    travelled_m: f64,
}

impl RockerZero {
    /// For the rover `g`, following the twist over `learn_m` metres.
    pub fn new(g: &Geometry, learn_m: f64) -> Self {
        let reach_m = g.arm_m * g.phi_rad().cos();
        Self {
            reach_m,
            steady_m: STEADY_WHEELBASES * 2.0 * reach_m,
            learn_m,
            learned: 0.0,
            cleared: 0.0,
            start: f64::NAN,
            travelled_m: 0.0,
        }
    }

    /// The learned zero, rad.
    pub fn learned(&self) -> f64 {
        self.learned
    }

    /// Start the steady stretch again (after a gap in the data); the
    /// learned zero stays, as the encoder's does.
    pub fn restart(&mut self) {
        self.start = f64::NAN;
        self.travelled_m = 0.0;
    }

    /// Follow one step: `h` the wheel heights (m) at roll `roll`, pitch
    /// `pitch` and rocker angle `rocker` (rad; the learned zero already
    /// taken off), after `travel_m` metres of the rover's travel. Returns
    /// whether the preview's memory must be cleared.
    pub fn update(
        &mut self,
        h: &[f64; WHEELS],
        roll: f64,
        pitch: f64,
        rocker: f64,
        travel_m: f64,
    ) -> bool {
        // Learned on moderate attitudes only (NaN fails the comparison too),
        // where ∂twist/∂θ = −ℓ cos φ cos θ cos(roll) cos(pitch) (roll and
        // pitch scale the body's twist by their cosines; the footprint's
        // own twist is zero) is within 1 % of its second-order form, which
        // costs no trigonometry.
        let sq = rocker * rocker + roll * roll + pitch * pitch;
        let moderate = sq < MODERATE_RAD2;
        if !moderate {
            return false;
        }
        let slope = -self.reach_m * (1.0 - 0.5 * sq);
        // The zero error the uncorrected angle implies: what must stay the
        // same (the learning itself moves the corrected twist).
        let total = twist(h) / slope + self.learned;
        // Not steady, or not a number (NaN fails the comparison): a new
        // stretch starts.
        let steady = (total - self.start).abs() * self.reach_m <= STEADY_M;
        if !steady {
            self.start = total;
            self.travelled_m = 0.0;
            return false;
        }
        self.travelled_m += travel_m.abs();
        if self.travelled_m < self.steady_m || total.abs() > MAX_RAD {
            return false;
        }
        let gain = (travel_m.abs() / self.learn_m).min(1.0);
        self.learned += gain * (total - self.learned);
        if (self.learned - self.cleared).abs() > CLEAR_RAD {
            self.cleared = self.learned;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::exact_z_x;

    /// Roll and pitch scale the body's twist by their cosines and add
    /// none of their own (the footprint is a parallelogram), and the
    /// rocker moves it by `−ℓ cos φ cos θ` per radian.
    #[test]
    fn attitude_scales_the_twist_and_the_rocker_moves_it() {
        let g = Geometry::ORYX2;
        for (roll, pitch, rocker) in [
            (0.0, 0.0, 0.0),
            (0.2, -0.3, 0.15),
            (-0.4, 0.1, -0.3),
            (0.35, -0.2, 0.3),
            (0.0, 0.55, 0.2),
        ] {
            let (level, _) = exact_z_x(&g, 0.0, 0.0, rocker);
            let (h, _) = exact_z_x(&g, roll, pitch, rocker);
            let scaled = twist(&level) * roll.cos() * pitch.cos();
            assert!(
                (twist(&h) - scaled).abs() < 1e-15,
                "{} vs {scaled}",
                twist(&h)
            );
            let e = 1e-7;
            let (h2, _) = exact_z_x(&g, roll, pitch, rocker + e);
            let slope = (twist(&h2) - twist(&h)) / e;
            let want = -g.arm_m * g.phi_rad().cos() * rocker.cos() * roll.cos() * pitch.cos();
            assert!((slope - want).abs() < 1e-6, "{slope} vs {want}");
            // The learner's second-order form, where it learns.
            let sq: f64 = roll * roll + pitch * pitch + rocker * rocker;
            if sq < MODERATE_RAD2 {
                let approx = -g.arm_m * g.phi_rad().cos() * (1.0 - 0.5 * sq);
                assert!((approx / want - 1.0).abs() < 0.01, "{approx} vs {want}");
            }
        }
    }

    /// A constant zero error on level ground is learned within a few
    /// metres, and the memory is asked to be cleared as it is.
    #[test]
    fn a_steady_twist_is_learned() {
        let g = Geometry::ORYX2;
        let err = 0.5f64.to_radians();
        let mut z = RockerZero::new(&g, 2.0);
        let mut clears = 0;
        for _ in 0..2000 {
            // Level ground: the true rocker angle is 0; the encoder reads err.
            let used = err - z.learned();
            let (h, _) = exact_z_x(&g, 0.0, 0.0, used);
            clears += usize::from(z.update(&h, 0.0, 0.0, used, 0.0065));
        }
        assert!(
            (z.learned() - err).abs() < 1e-4,
            "{}",
            z.learned().to_degrees()
        );
        assert!((2..=3).contains(&clears), "{clears}");
    }

    /// A twist that changes (a wheel climbing, terrain) teaches nothing,
    /// nor does one that stays for less than the steady stretch (one
    /// wheel on a plateau until its partner follows).
    #[test]
    fn a_changing_or_short_twist_teaches_nothing() {
        let g = Geometry::ORYX2;
        let mut z = RockerZero::new(&g, 2.0);
        let steps = (STEADY_WHEELBASES * 2.0 * g.arm_m * g.phi_rad().cos() / 0.0065) as usize;
        for _ in 0..steps {
            let (h, _) = exact_z_x(&g, 0.0, 0.0, 0.01);
            z.update(&h, 0.0, 0.0, 0.01, 0.0065);
        }
        assert_eq!(z.learned(), 0.0);
        for k in 0..5000 {
            let rocker = 0.05 * (k as f64 * 0.01).sin();
            let (h, _) = exact_z_x(&g, 0.0, 0.0, rocker);
            z.update(&h, 0.0, 0.0, rocker, 0.0065);
        }
        assert_eq!(z.learned(), 0.0);
    }

    /// A steady twist beyond the largest zero error (a wheel on a long
    /// plateau of its own, or an encoder that needs calibrating) teaches
    /// nothing; one just within it is learned.
    #[test]
    fn a_twist_beyond_the_limit_is_left_alone() {
        let g = Geometry::ORYX2;
        for (err, learned) in [(MAX_RAD * 1.01, false), (MAX_RAD * 0.99, true)] {
            let mut z = RockerZero::new(&g, 2.0);
            for _ in 0..5000 {
                let used = err - z.learned();
                let (h, _) = exact_z_x(&g, 0.0, 0.0, used);
                z.update(&h, 0.0, 0.0, used, 0.0065);
            }
            assert_eq!(z.learned() != 0.0, learned, "{}", z.learned());
        }
    }
}
