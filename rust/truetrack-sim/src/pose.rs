//! Quasi-static pose: given where the rover is on the track, solve the four
//! wheel-contact conditions for chassis height, pitch, roll and rocker.
//!
//! Each wheel centre must lie on its side's centre path:
//! `z + h_i(pitch, roll, rocker) = c_side(x_i)`, with `h_i` the simulated
//! rover's own body ([`crate::body::Body`], not the controller's model).
//! Newton's method on the 4×4 system, with a central-difference Jacobian,
//! warm-started from the last pose, converges in two or three iterations
//! per step; the wheels' along-track positions are refreshed each
//! iteration.

use crate::body::{Body, WHEELS};
use crate::terrain::CentrePath;
use nalgebra::{Matrix4, Vector4};

/// Chassis pose. Angles in rad with the conventions of the messages (pitch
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
pub fn wheel_x(b: &Body, x: f64, yaw: f64, pose: &Pose) -> [f64; WHEELS] {
    let w = b.wheels_level(pose.roll, pose.pitch, pose.rocker);
    let (s, c) = yaw.sin_cos();
    w.map(|[ax, lat, _]| x + c * ax - s * lat)
}

/// Solve the pose at `x`, heading `yaw`, from the guess `p`. Returns the
/// pose and the wheel centres' world x. `paths` is each wheel's (FL, FR,
/// RL, RR).
pub fn solve(
    b: &Body,
    paths: &[CentrePath; WHEELS],
    x: f64,
    yaw: f64,
    mut p: Pose,
) -> (Pose, [f64; WHEELS]) {
    const H: f64 = 1e-6;
    for _ in 0..10 {
        let wx = wheel_x(b, x, yaw, &p);
        let h = b.wheels_level(p.roll, p.pitch, p.rocker);
        let mut a = Matrix4::zeros();
        let mut r = Vector4::zeros();
        // d h_i / d(pitch, roll, rocker), by central differences.
        let d = |dp: f64, dr: f64, dq: f64| {
            let hi = b.wheels_level(p.roll + dr, p.pitch + dp, p.rocker + dq);
            let lo = b.wheels_level(p.roll - dr, p.pitch - dp, p.rocker - dq);
            [0, 1, 2, 3].map(|i| (hi[i][2] - lo[i][2]) / (2.0 * H))
        };
        let (dpitch, droll, drocker) = (d(H, 0.0, 0.0), d(0.0, H, 0.0), d(0.0, 0.0, H));
        for i in 0..WHEELS {
            let (target, _) = paths[i].at(wx[i]);
            a[(i, 0)] = 1.0;
            a[(i, 1)] = dpitch[i];
            a[(i, 2)] = droll[i];
            a[(i, 3)] = drocker[i];
            r[i] = target - (p.z + h[i][2]);
        }
        let Some(dx) = a.lu().solve(&r) else { break };
        p.z += dx[0];
        p.pitch += dx[1];
        p.roll += dx[2];
        p.rocker += dx[3];
        if dx.amax() < 1e-11 {
            break;
        }
    }
    (p, wheel_x(b, x, yaw, &p))
}
