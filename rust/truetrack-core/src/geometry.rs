//! Rover geometry: the paper's three kinematic parameters plus what a real
//! controller also needs (wheel radius, skid-steer track).

use serde::{Deserialize, Serialize};

use crate::ConfigError;

/// Number of wheels. The wheel order everywhere is FL, FR, RL, RR.
pub const WHEELS: usize = 4;

/// A wheel, in the fixed order used by every array in truetrack.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Wheel {
    /// Front left.
    FL = 0,
    /// Front right.
    FR = 1,
    /// Rear left.
    RL = 2,
    /// Rear right.
    RR = 3,
}

impl Wheel {
    /// All wheels in array order.
    pub const ALL: [Wheel; WHEELS] = [Wheel::FL, Wheel::FR, Wheel::RL, Wheel::RR];

    /// Array index of this wheel.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// True for the two left wheels.
    pub const fn is_left(self) -> bool {
        matches!(self, Wheel::FL | Wheel::RL)
    }

    /// True for the two front wheels.
    pub const fn is_front(self) -> bool {
        matches!(self, Wheel::FL | Wheel::FR)
    }

    /// The wheel on the other side at the same end (FL <-> FR, RL <-> RR).
    pub const fn mirror(self) -> Wheel {
        match self {
            Wheel::FL => Wheel::FR,
            Wheel::FR => Wheel::FL,
            Wheel::RL => Wheel::RR,
            Wheel::RR => Wheel::RL,
        }
    }

    /// The other wheel on the same rocker (FL <-> RL, FR <-> RR).
    pub const fn partner(self) -> Wheel {
        match self {
            Wheel::FL => Wheel::RL,
            Wheel::RL => Wheel::FL,
            Wheel::FR => Wheel::RR,
            Wheel::RR => Wheel::FR,
        }
    }

    /// Short name, as used in logs and plots.
    pub const fn name(self) -> &'static str {
        match self {
            Wheel::FL => "FL",
            Wheel::FR => "FR",
            Wheel::RL => "RL",
            Wheel::RR => "RR",
        }
    }
}

/// Mirror a per-wheel array left to right (FL <-> FR, RL <-> RR).
pub fn mirror_wheels<T: Copy>(a: &[T; WHEELS]) -> [T; WHEELS] {
    [a[1], a[0], a[3], a[2]]
}

/// Geometry of a 4-wheel rover with two rockers joined by an averaging
/// (differencing) linkage. Defaults are ORYX 2.0 (paper, section III).
///
/// The model: frame zero sits at the chassis centre, between the two rocker
/// pivots, which lie on the body y axis at `y = ±rho/2`. Each rocker carries a
/// front and a rear wheel, each `arm` from the pivot, at `phi` below the
/// horizontal when the rocker angle is zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Geometry {
    /// ρ: lateral distance between the left and right rocker pivots, m.
    pub rho_m: f64,
    /// ℓ: rocker pivot to wheel centre, m.
    pub arm_m: f64,
    /// φ: angle between each rocker arm and the horizontal, degrees.
    pub phi_deg: f64,
    /// Wheel radius, m. The paper gives 31, 32 and 35 cm diameters in
    /// different places; 32 cm is the one in the specification list that
    /// also gives the track and wheelbase, so the default is 0.16 m.
    pub wheel_radius_m: f64,
    /// Wheel track (distance between the left and right wheel contact
    /// lines), m. The paper gives 76 cm.
    pub track_m: f64,
    /// Skid-steer ICR expansion factor χ ≥ 1: a skid-steered vehicle turns
    /// as if its track were `χ · track_m`, because its wheels slip sideways
    /// (Mandow et al., IROS 2007, measured χ of 1.2 to 1.5 on small
    /// rovers). Used for the per-side speeds of a yaw-rate command, and by
    /// the simulator. 1.1 is a calibration: with it the simulator's
    /// uncompensated paper trapezoid ends at 8.9° of yaw, inside the
    /// 7-9° that ORYX 2.0 showed (9.8° at χ = 1).
    pub icr_expansion: f64,
    /// Lateral distance of each wheel centre from the chassis centre line,
    /// m, for the exact kinematic model's roll term. Unset: the pivots'
    /// `ρ/2`, as the paper's model has it. ORYX 2.0's wheels run on a
    /// 0.76 m track (0.38 m) inside pivots 0.861 m apart; a roll then lifts
    /// a wheel by 0.38 sin γ, not 0.4305 sin γ.
    pub wheel_lateral_m: Option<f64>,
}

impl Default for Geometry {
    fn default() -> Self {
        Self::ORYX2
    }
}

impl Geometry {
    /// ORYX 2.0: ρ = 0.861 m, ℓ = 0.330 m, φ = 8.5°, 32 cm wheels, 76 cm track.
    pub const ORYX2: Geometry = Geometry {
        rho_m: 0.861,
        arm_m: 0.330,
        phi_deg: 8.5,
        wheel_radius_m: 0.16,
        track_m: 0.76,
        icr_expansion: 1.1,
        wheel_lateral_m: None,
    };

    /// φ in radians.
    pub fn phi_rad(&self) -> f64 {
        self.phi_deg.to_radians()
    }

    /// Horizontal distance between front and rear wheel centres at zero
    /// rocker angle and level chassis, m (`2 ℓ cos φ`; 0.653 m for ORYX 2.0,
    /// matching the paper's 65 cm wheelbase).
    pub fn wheelbase_m(&self) -> f64 {
        2.0 * self.arm_m * self.phi_rad().cos()
    }

    /// The wheel centres' lateral distance from the centre line the exact
    /// model uses, m (`wheel_lateral_m`, else `ρ/2`).
    pub fn wheel_y_m(&self) -> f64 {
        self.wheel_lateral_m.unwrap_or(0.5 * self.rho_m)
    }

    /// The track a yaw rate acts over, `χ · track_m`, m.
    pub fn effective_track_m(&self) -> f64 {
        self.icr_expansion * self.track_m
    }

    /// Check every parameter; the error names the key and the reason.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("geometry.rho_m", self.rho_m, 10.0)?;
        positive("geometry.arm_m", self.arm_m, 10.0)?;
        positive("geometry.wheel_radius_m", self.wheel_radius_m, 5.0)?;
        positive("geometry.track_m", self.track_m, 10.0)?;
        if let Some(y) = self.wheel_lateral_m {
            positive("geometry.wheel_lateral_m", y, 5.0)?;
        }
        if !(self.icr_expansion.is_finite() && (1.0..=3.0).contains(&self.icr_expansion)) {
            return Err(ConfigError::invalid(
                "geometry.icr_expansion",
                format!("{} is outside [1, 3]", self.icr_expansion),
            ));
        }
        if !(self.phi_deg.is_finite() && self.phi_deg > -80.0 && self.phi_deg < 80.0) {
            return Err(ConfigError::invalid(
                "geometry.phi_deg",
                format!("{} is outside (-80, 80) degrees", self.phi_deg),
            ));
        }
        Ok(())
    }
}

fn positive(key: &'static str, v: f64, max: f64) -> Result<(), ConfigError> {
    if !(v.is_finite() && v > 0.0 && v <= max) {
        return Err(ConfigError::invalid(
            key,
            format!("{v} must be a positive length of at most {max} m"),
        ));
    }
    Ok(())
}
