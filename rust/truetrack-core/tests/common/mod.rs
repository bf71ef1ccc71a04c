//! Test helpers: place the rover on a ground of known wheel heights.
#![allow(dead_code)]

use truetrack_core::geometry::{Geometry, WHEELS};
use truetrack_core::kinematics::{heights, heights_jacobian};

/// A pose: chassis height z (m), pitch, roll, rocker (rad).
#[derive(Debug, Clone, Copy, Default)]
pub struct Pose {
    pub z: f64,
    pub pitch: f64,
    pub roll: f64,
    pub rocker: f64,
}

/// Solve `z + H_i(pitch, roll, rocker) = ground_i` by Newton's method.
pub fn solve(g: &Geometry, ground: &[f64; WHEELS], mut p: Pose) -> Pose {
    for _ in 0..50 {
        let h = heights(g, p.roll, p.pitch, p.rocker);
        let jac = heights_jacobian(g, p.roll, p.pitch, p.rocker);
        let mut a = nalgebra::Matrix4::zeros();
        let mut r = nalgebra::Vector4::zeros();
        for i in 0..WHEELS {
            a[(i, 0)] = 1.0;
            a[(i, 1)] = jac[i][0];
            a[(i, 2)] = jac[i][1];
            a[(i, 3)] = jac[i][2];
            r[i] = ground[i] - (p.z + h[i]);
        }
        let dx = a.lu().solve(&r).expect("solvable");
        p.z += dx[0];
        p.pitch += dx[1];
        p.roll += dx[2];
        p.rocker += dx[3];
        if dx.norm() < 1e-15 {
            break;
        }
    }
    p
}
