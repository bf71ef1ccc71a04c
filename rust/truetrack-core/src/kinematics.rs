//! The 3D kinematic model (paper section III, eqs. 1-4), derived again from
//! the geometry, with the paper's sign error in eq. 4 fixed, and an exact
//! 3D form for comparison.
//!
//! # Derivation
//! Body frame (REP-103): x forward, y left, z up; frame zero at the chassis
//! centre. The right rocker pivot is at `(0, -ρ/2, 0)`, the left one at
//! `(0, +ρ/2, 0)`. At zero rocker angle each arm points `φ` below the
//! horizontal, towards the front or rear wheel. The averaging linkage turns
//! the rockers by equal and opposite angles: the right one by `θ` (positive
//! raises FR), the left one by `-θ`. In the rocker's own plane the wheel
//! centres are therefore at
//!
//! ```text
//! FR: ℓ ( cos(θ-φ),  sin(θ-φ))       RR: ℓ (-cos(θ+φ), -sin(θ+φ))
//! FL: ℓ ( cos(θ+φ), -sin(θ+φ))       RL: ℓ (-cos(θ-φ),  sin(θ-φ))
//! ```
//!
//! Pitch β (positive nose down) adds `-β` to every arm's angle in the side
//! plane, and roll γ (positive left side up) lifts the pivots by `±(ρ/2) sin γ`
//! and foreshortens the side plane by `cos γ`. The heights (eqs. 1-4) are:
//!
//! ```text
//! H_FR = -(ρ/2) sin γ + ℓ cos γ sin(θ - β - φ)     (1)
//! H_RR = -(ρ/2) sin γ - ℓ cos γ sin(θ - β + φ)     (2)
//! H_FL = +(ρ/2) sin γ - ℓ cos γ sin(θ + β + φ)     (3)
//! H_RL = +(ρ/2) sin γ + ℓ cos γ sin(θ + β - φ)     (4, fixed)
//! ```
//!
//! **The paper prints eq. 4 with a minus sign** (`- ℓ cos γ sin(θ + β - φ)`).
//! That is wrong: at zero angles it puts RL at `+ℓ sin φ`, above the pivot,
//! while the other three wheels are at `-ℓ sin φ`; it breaks the left/right
//! mirror symmetry (eq. 2 mirrored must give eq. 4); and on a plane the four
//! wheels stop being coplanar. [`heights_as_printed`] keeps the printed form
//! so that tests can show each failure.
//!
//! The four equations are exact for the rotation `Rx(γ)·Ry(β)` (roll applied
//! after pitch). An IMU reports ZYX Euler angles, `Rz(α)·Ry(β)·Rx(γ)`, whose
//! height row is `-x sin β + cos β (y sin γ + z cos γ)`. The two agree to
//! first order; [`heights_exact`] is the ZYX form, and the tests state the
//! difference at 10° and 20°.

use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::avx::Avx;
use crate::geometry::{Geometry, WHEELS};

/// Which form of the kinematic model the controller uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum KinematicModel {
    /// Paper eqs. 1-4 with eq. 4 fixed (exact for roll after pitch).
    #[default]
    Paper,
    /// Exact ZYX Euler rotation of the full 3D wheel positions.
    Exact,
}

impl KinematicModel {
    /// Wheel-centre heights relative to frame zero, m, in FL, FR, RL, RR order.
    /// `roll`, `pitch` and `rocker` in radians.
    #[inline]
    pub fn heights(self, g: &Geometry, roll: f64, pitch: f64, rocker: f64) -> [f64; WHEELS] {
        match self {
            KinematicModel::Paper => heights(g, roll, pitch, rocker),
            KinematicModel::Exact => heights_exact(g, roll, pitch, rocker),
        }
    }

    /// Heights and along-track offsets (level-frame x of each wheel centre
    /// relative to frame zero), m, in one pass.
    #[inline(always)]
    pub fn heights_and_x(
        self,
        g: &Geometry,
        roll: f64,
        pitch: f64,
        rocker: f64,
    ) -> ([f64; WHEELS], [f64; WHEELS]) {
        match self {
            KinematicModel::Paper => (
                heights(g, roll, pitch, rocker),
                along_track(g, pitch, rocker),
            ),
            KinematicModel::Exact => exact_z_x(g, roll, pitch, rocker),
        }
    }
}

/// Wheel-centre positions in the body frame, m, FL, FR, RL, RR.
pub fn body_positions(g: &Geometry, rocker: f64) -> [Vector3<f64>; WHEELS] {
    let (l, a, phi, t) = (g.arm_m, g.wheel_y_m(), g.phi_rad(), rocker);
    [
        Vector3::new(l * (t + phi).cos(), a, -l * (t + phi).sin()),
        Vector3::new(l * (t - phi).cos(), -a, l * (t - phi).sin()),
        Vector3::new(-l * (t - phi).cos(), a, l * (t - phi).sin()),
        Vector3::new(-l * (t + phi).cos(), -a, -l * (t + phi).sin()),
    ]
}

/// Paper eqs. 1-4 (eq. 4 fixed): wheel heights relative to frame zero, m.
#[inline]
pub fn heights(g: &Geometry, roll: f64, pitch: f64, rocker: f64) -> [f64; WHEELS] {
    let (l, phi) = (g.arm_m, g.phi_rad());
    let (sg, cg) = roll.sin_cos();
    let side = 0.5 * g.rho_m * sg;
    let lc = l * cg;
    [
        side - lc * (rocker + pitch + phi).sin(),
        -side + lc * (rocker - pitch - phi).sin(),
        side + lc * (rocker + pitch - phi).sin(),
        -side - lc * (rocker - pitch + phi).sin(),
    ]
}

/// Eqs. 1-4 exactly as printed, with the wrong sign in eq. 4. Kept only so
/// that tests can show why it is wrong; never used by the controller.
pub fn heights_as_printed(g: &Geometry, roll: f64, pitch: f64, rocker: f64) -> [f64; WHEELS] {
    let mut h = heights(g, roll, pitch, rocker);
    let (l, phi) = (g.arm_m, g.phi_rad());
    h[2] = 0.5 * g.rho_m * roll.sin() - l * roll.cos() * (rocker + pitch - phi).sin();
    h
}

/// Partial derivatives of [`heights`] with respect to (pitch, roll, rocker),
/// per wheel, in m/rad. Used by the simulator's Newton pose solver.
pub fn heights_jacobian(g: &Geometry, roll: f64, pitch: f64, rocker: f64) -> [[f64; 3]; WHEELS] {
    let (l, a, phi) = (g.arm_m, 0.5 * g.rho_m, g.phi_rad());
    let (sg, cg) = roll.sin_cos();
    let (b, t) = (pitch, rocker);
    let (s_fl, c_fl) = (t + b + phi).sin_cos();
    let (s_fr, c_fr) = (t - b - phi).sin_cos();
    let (s_rl, c_rl) = (t + b - phi).sin_cos();
    let (s_rr, c_rr) = (t - b + phi).sin_cos();
    [
        [-l * cg * c_fl, a * cg + l * sg * s_fl, -l * cg * c_fl],
        [-l * cg * c_fr, -a * cg - l * sg * s_fr, l * cg * c_fr],
        [l * cg * c_rl, a * cg - l * sg * s_rl, l * cg * c_rl],
        [l * cg * c_rr, -a * cg + l * sg * s_rr, -l * cg * c_rr],
    ]
}

/// Horizontal (along-track) offset of each wheel centre from frame zero, m,
/// in the same rotation order as [`heights`] (roll does not move x).
#[inline]
pub fn along_track(g: &Geometry, pitch: f64, rocker: f64) -> [f64; WHEELS] {
    let (l, phi) = (g.arm_m, g.phi_rad());
    [
        l * (rocker + pitch + phi).cos(),
        l * (rocker - pitch - phi).cos(),
        -l * (rocker + pitch - phi).cos(),
        -l * (rocker - pitch + phi).cos(),
    ]
}

/// Wheel-centre positions in a level frame at frame zero, m, for the exact
/// ZYX attitude (yaw, then pitch, then roll), FL, FR, RL, RR.
pub fn positions_exact(
    g: &Geometry,
    roll: f64,
    pitch: f64,
    yaw: f64,
    rocker: f64,
) -> [Vector3<f64>; WHEELS] {
    let r = Rotation3::from_euler_angles(roll, pitch, yaw);
    body_positions(g, rocker).map(|p| r * p)
}

/// Heights and level-frame x offsets for the exact ZYX attitude (yaw 0), m.
/// The x row of `Ry(β)·Rx(γ)` is `cos β x + sin β (y sin γ + z cos γ)`.
#[inline]
pub fn exact_z_x(
    g: &Geometry,
    roll: f64,
    pitch: f64,
    rocker: f64,
) -> ([f64; WHEELS], [f64; WHEELS]) {
    let (l, a, phi) = (g.arm_m, g.wheel_y_m(), g.phi_rad());
    let (sb, cb) = pitch.sin_cos();
    let (sg, cg) = roll.sin_cos();
    let (sp, cp) = (rocker + phi).sin_cos();
    let (sm, cm) = (rocker - phi).sin_cos();
    exact_rows(l, a * sg, cg, (sb, cb), (sp, cp), (sm, cm))
}

/// The exact model's heights and along-track x from the trigonometry: `ys`
/// is the wheels' lateral distance times sin γ, then cos γ, (sin, cos) of β, of θ + φ and of θ - φ.
#[inline]
fn exact_rows(
    l: f64,
    ys: f64,
    cg: f64,
    (sb, cb): (f64, f64),
    (sp, cp): (f64, f64),
    (sm, cm): (f64, f64),
) -> ([f64; WHEELS], [f64; WHEELS]) {
    // (body x, body y sin γ, body z) per wheel.
    let w = [
        (l * cp, ys, -l * sp),
        (l * cm, -ys, l * sm),
        (-l * cm, ys, l * sm),
        (-l * cp, -ys, -l * sp),
    ];
    let mut z = [0.0; WHEELS];
    let mut x = [0.0; WHEELS];
    for (i, &(xb, yb, zb)) in w.iter().enumerate() {
        let q = yb + zb * cg;
        z[i] = -xb * sb + cb * q;
        x[i] = cb * xb + sb * q;
    }
    (z, x)
}

/// Partial derivatives of [`exact_z_x`]'s heights with respect to (pitch,
/// roll, rocker), per wheel, m/rad; and the level-frame lateral (y) offset
/// of each wheel centre, m. Used by the simulator's pose solver.
pub fn exact_jacobian(
    g: &Geometry,
    roll: f64,
    pitch: f64,
    rocker: f64,
) -> ([[f64; 3]; WHEELS], [f64; WHEELS]) {
    let (l, a, phi) = (g.arm_m, g.wheel_y_m(), g.phi_rad());
    let (sb, cb) = pitch.sin_cos();
    let (sg, cg) = roll.sin_cos();
    let (sp, cp) = (rocker + phi).sin_cos();
    let (sm, cm) = (rocker - phi).sin_cos();
    // (body x, body y, body z, +1 for a left wheel whose rocker turns by -θ)
    let w = [
        (l * cp, a, -l * sp, 1.0),
        (l * cm, -a, l * sm, -1.0),
        (-l * cm, a, l * sm, 1.0),
        (-l * cp, -a, -l * sp, -1.0),
    ];
    let mut j = [[0.0; 3]; WHEELS];
    let mut y = [0.0; WHEELS];
    for (i, &(xb, yb, zb, left)) in w.iter().enumerate() {
        // d(xb, zb)/dθ: (zb, -xb) on the left rocker, (-zb, xb) on the right.
        let (dx, dz) = (left * zb, -left * xb);
        let q = yb * sg + zb * cg;
        j[i] = [
            -xb * cb - sb * q,
            cb * (yb * cg - zb * sg),
            -sb * dx + cb * cg * dz,
        ];
        y[i] = cg * yb - sg * zb;
    }
    (j, y)
}

/// Heights for the exact ZYX attitude (yaw does not change them), m: the
/// z row of `Ry(pitch)·Rx(roll)`, `-x sin β + cos β (y sin γ + z cos γ)`,
/// applied to [`body_positions`] in scalar form. Equal to the z components
/// of [`positions_exact`] (tested), at the cost of four `sin_cos`.
#[inline]
pub fn heights_exact(g: &Geometry, roll: f64, pitch: f64, rocker: f64) -> [f64; WHEELS] {
    let (l, a, phi) = (g.arm_m, g.wheel_y_m(), g.phi_rad());
    let (sb, cb) = pitch.sin_cos();
    let (sg, cg) = roll.sin_cos();
    let (sp, cp) = (rocker + phi).sin_cos();
    let (sm, cm) = (rocker - phi).sin_cos();
    let side = cb * a * sg;
    let z = |x: f64, y_side: f64, zb: f64| -x * sb + y_side + cb * zb * cg;
    [
        z(l * cp, side, -l * sp),
        z(l * cm, -side, l * sm),
        z(-l * cm, side, l * sm),
        z(-l * cp, -side, -l * sp),
    ]
}

/// Heights for the paper's rotation order, `Rx(roll)·Ry(pitch)`, computed with
/// nalgebra from the full positions. Equal to [`heights`]; it is the proof
/// that eqs. 1-4 (fixed) are exact for that order.
pub fn heights_roll_after_pitch(g: &Geometry, roll: f64, pitch: f64, rocker: f64) -> [f64; WHEELS] {
    let r = Rotation3::from_axis_angle(&Vector3::x_axis(), roll)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), pitch);
    body_positions(g, rocker).map(|p| (r * p).z)
}

/// The arm's constants a controller step needs, computed once from the
/// geometry, so that the exact model's step takes one `sin_cos3` call
/// (roll, pitch, rocker): `θ ± φ` come from the angle-addition identities.
/// Equal to [`KinematicModel::heights_and_x`] to rounding (a few ulps) for
/// the exact model, and bit for bit for the paper's, which is computed as
/// printed: Algorithm 1 breaks exact ties (a symmetric stance) by a strict
/// comparison, so an ulp there can change the reference wheel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm {
    /// ℓ, m.
    l: f64,
    /// The wheels' lateral distance from the centre line, m.
    wheel_y: f64,
    sin_phi: f64,
    cos_phi: f64,
    geometry: Geometry,
}

impl Arm {
    /// The constants of `g`.
    pub fn new(g: &Geometry) -> Self {
        let (sin_phi, cos_phi) = g.phi_rad().sin_cos();
        Self {
            l: g.arm_m,
            wheel_y: g.wheel_y_m(),
            sin_phi,
            cos_phi,
            geometry: *g,
        }
    }

    /// Wheel heights and along-track x (m) under `model`; see
    /// [`KinematicModel::heights_and_x`].
    #[inline(always)]
    pub fn heights_and_x(
        &self,
        model: KinematicModel,
        roll: f64,
        pitch: f64,
        rocker: f64,
    ) -> ([f64; WHEELS], [f64; WHEELS]) {
        self.heights_and_x_with(model, roll, pitch, rocker, None)
    }

    /// [`Self::heights_and_x`], with the AVX form of the exact model's
    /// rows where `avx` says the CPU has it (the same bits).
    #[inline(always)]
    pub(crate) fn heights_and_x_with(
        &self,
        model: KinematicModel,
        roll: f64,
        pitch: f64,
        rocker: f64,
        avx: Option<Avx>,
    ) -> ([f64; WHEELS], [f64; WHEELS]) {
        if model == KinematicModel::Paper {
            return model.heights_and_x(&self.geometry, roll, pitch, rocker);
        }
        let phi = (self.sin_phi, self.cos_phi);
        if let Some(rows) =
            avx.and_then(|a| a.exact_heights(self.l, self.wheel_y, phi, [roll, pitch, rocker]))
        {
            return rows;
        }
        let trig = crate::trig::sin_cos3([roll, pitch, rocker]);
        exact_from_trig(self.l, self.wheel_y, phi, trig)
    }
}

/// The exact model's heights and along-track x from the trigonometry: `l`
/// the arm (m), `y` the wheels' lateral offset (m), `phi` (sin, cos) of
/// the arm's angle, `trig` (sin, cos) of roll, pitch and rocker.
#[inline(always)]
fn exact_from_trig(
    l: f64,
    y: f64,
    (sf, cf): (f64, f64),
    [(sg, cg), (sb, cb), (st, ct)]: [(f64, f64); 3],
) -> ([f64; WHEELS], [f64; WHEELS]) {
    let plus = (st * cf + ct * sf, ct * cf - st * sf); // θ + φ
    let minus = (st * cf - ct * sf, ct * cf + st * sf); // θ - φ
    exact_rows(l, y * sg, cg, (sb, cb), plus, minus)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Where this CPU has AVX, the exact model's kernel gives the portable
    /// form's heights and x to the bit, over angles within ±π/4 (tiny
    /// ones, signed zeros and the edge included), and leaves angles beyond
    /// it, or NaN, to the portable form.
    #[test]
    fn the_exact_models_avx_kernel_is_the_portable_form() {
        let Some(avx) = crate::avx::Avx::detect() else {
            return;
        };
        let arm = Arm::new(&Geometry::default());
        let quarter = std::f64::consts::FRAC_PI_4;
        let odd = [
            0.0,
            -0.0,
            1e-12,
            -1e-10,
            5e-324,
            quarter,
            -quarter,
            quarter.next_up(),
        ];
        let mut rng = crate::test_rng::XorShift(0x853c_49e6_748f_ea9b);
        let (mut kernel, mut portable) = (0, 0);
        for k in 0..100_000 {
            let mut angle = |i: usize| {
                if k % 5 == 0 {
                    odd[(k / 5 + 3 * i) % odd.len()]
                } else {
                    1.7 * (rng.unit() - 0.5)
                }
            };
            let (r, p, t) = (angle(0), angle(1), angle(2));
            let want = arm.heights_and_x_with(KinematicModel::Exact, r, p, t, None);
            let got = arm.heights_and_x_with(KinematicModel::Exact, r, p, t, Some(avx));
            let bits = |a: [f64; WHEELS]| a.map(f64::to_bits);
            assert_eq!(bits(got.0), bits(want.0), "heights at {r:e}, {p:e}, {t:e}");
            assert_eq!(bits(got.1), bits(want.1), "x at {r:e}, {p:e}, {t:e}");
            let phi = (arm.sin_phi, arm.cos_phi);
            match avx.exact_heights(arm.l, arm.wheel_y, phi, [r, p, t]) {
                Some(_) => kernel += 1,
                None => portable += 1,
            }
        }
        assert!(kernel > 50_000 && portable > 10_000, "{kernel} {portable}");
    }
}
