//! Quasi-static pose: given where the rover is on the track, solve the four
//! wheel-contact conditions for chassis height, pitch, roll and rocker.
//!
//! Each wheel centre must lie on its side's centre path:
//! `z + H_i(pitch, roll, rocker) = c_side(x_i)`, with `H_i` the core's exact
//! kinematic model (ZYX Euler angles, as an IMU reports them) used in
//! reverse. Newton's method on the
//! 4×4 system, warm-started from the last pose, converges in one or two
//! iterations per step; the wheels' along-track positions are refreshed each
//! iteration.

use nalgebra::{Matrix4, Vector4};
use truetrack_core::geometry::{Geometry, WHEELS};
use truetrack_core::kinematics::{exact_jacobian, exact_z_x};

use crate::terrain::CentrePath;

/// Chassis pose. Angles in rad with the core's sign conventions (pitch
/// positive nose down, roll positive left up, rocker positive raises FR),
/// ZYX Euler angles: the body is `Rz(yaw)·Ry(pitch)·Rx(roll)`, whose
/// horizontal heading of the body x axis (the wheels' rolling direction)
/// is exactly `yaw`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Chassis centre height, m.
    pub z: f64,
    /// Pitch, rad.
    pub pitch: f64,
    /// Roll, rad.
    pub roll: f64,
    /// Rocker angle, rad.
    pub rocker: f64,
}

/// Wheel centres' world x for a rover centre at `x` heading `yaw`.
#[inline]
pub fn wheel_x(g: &Geometry, x: f64, yaw: f64, pose: &Pose) -> [f64; WHEELS] {
    let (_, ax) = exact_z_x(g, pose.roll, pose.pitch, pose.rocker);
    let (_, lat) = exact_jacobian(g, pose.roll, pose.pitch, pose.rocker);
    let (s, c) = yaw.sin_cos();
    [0, 1, 2, 3].map(|i| x + c * ax[i] - s * lat[i])
}

/// Solve the pose at `x`, heading `yaw`, from the guess `p`. Returns the
/// pose and the wheel centres' world x. `paths` is left, right.
pub fn solve(
    g: &Geometry,
    paths: &[CentrePath; 2],
    x: f64,
    yaw: f64,
    mut p: Pose,
) -> (Pose, [f64; WHEELS]) {
    let (sy, cy) = yaw.sin_cos();
    let mut wx = [0.0; WHEELS];
    for _ in 0..8 {
        let (h, ax) = exact_z_x(g, p.roll, p.pitch, p.rocker);
        let (j, lat) = exact_jacobian(g, p.roll, p.pitch, p.rocker);
        let mut a = Matrix4::zeros();
        let mut r = Vector4::zeros();
        for i in 0..WHEELS {
            wx[i] = x + cy * ax[i] - sy * lat[i];
            let (target, _) = paths[i % 2].at(wx[i]);
            a[(i, 0)] = 1.0;
            a[(i, 1)] = j[i][0];
            a[(i, 2)] = j[i][1];
            a[(i, 3)] = j[i][2];
            r[i] = target - (p.z + h[i]);
        }
        let Some(dx) = a.lu().solve(&r) else { break };
        p.z += dx[0];
        p.pitch += dx[1];
        p.roll += dx[2];
        p.rocker += dx[3];
        if dx.amax() < 1e-10 {
            break;
        }
    }
    (p, wheel_x(g, x, yaw, &p))
}
