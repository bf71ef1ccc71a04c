//! Invariants of the kinematic model, and why the printed eq. 4 is wrong.

use truetrack_core::geometry::{mirror_wheels, Geometry};
use truetrack_core::kinematics::*;

const G: Geometry = Geometry::ORYX2;

fn close(a: &[f64; 4], b: &[f64; 4], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn flat_ground_zero_angles_all_heights_equal() {
    let expect = -G.arm_m * G.phi_rad().sin();
    for h in [heights(&G, 0.0, 0.0, 0.0), heights_exact(&G, 0.0, 0.0, 0.0)] {
        for x in h {
            assert!((x - expect).abs() < 1e-15, "{h:?}");
        }
    }
}

#[test]
fn printed_eq4_fails_flat_ground() {
    let h = heights_as_printed(&G, 0.0, 0.0, 0.0);
    // RL is put above the pivot by ℓ sin φ; the others are below it.
    assert!((h[2] - G.arm_m * G.phi_rad().sin()).abs() < 1e-15);
    assert!((h[2] - h[0]).abs() > 0.09);
}

#[test]
fn mirror_symmetry() {
    for &(r, p, t) in &[(0.1, 0.05, 0.07), (-0.2, 0.15, -0.1), (0.3, -0.2, 0.25)] {
        let h = heights(&G, r, p, t);
        let m = heights(&G, -r, p, -t);
        assert_eq!(m, mirror_wheels(&h), "fixed model must mirror exactly");
        let he = heights_exact(&G, r, p, t);
        let me = heights_exact(&G, -r, p, -t);
        assert!(close(&me, &mirror_wheels(&he), 1e-15));
        let hp = heights_as_printed(&G, r, p, t);
        let mp = heights_as_printed(&G, -r, p, -t);
        assert!(
            !close(&mp, &mirror_wheels(&hp), 1e-3),
            "printed eq. 4 mirrors: {hp:?}"
        );
    }
}

/// On a plane the four wheel centres stay coplanar: with the rockers at zero
/// and any tilt, FL + RR = FR + RL (the "twist" is zero), and the heights are
/// those of the rigidly tilted body.
#[test]
fn rigid_tilt_on_a_plane_is_consistent() {
    for &(r, p) in &[(0.1, 0.0), (0.0, 0.2), (0.15, -0.1), (-0.3, 0.25)] {
        let h = heights(&G, r, p, 0.0);
        let twist = h[0] + h[3] - h[1] - h[2];
        assert!(twist.abs() < 1e-15, "twist {twist}");
        assert!(close(&h, &heights_roll_after_pitch(&G, r, p, 0.0), 1e-15));
        let he = heights_exact(&G, r, p, 0.0);
        assert!((he[0] + he[3] - he[1] - he[2]).abs() < 1e-15);
        let hp = heights_as_printed(&G, r, p, 0.0);
        assert!(
            (hp[0] + hp[3] - hp[1] - hp[2]).abs() > 0.02,
            "printed eq. 4 is not planar"
        );
    }
}

#[test]
fn fixed_equations_are_exact_for_roll_after_pitch() {
    for &(r, p, t) in &[(0.3, 0.2, 0.1), (-0.4, 0.3, -0.2), (0.5, -0.5, 0.4)] {
        assert!(close(
            &heights(&G, r, p, t),
            &heights_roll_after_pitch(&G, r, p, t),
            1e-15
        ));
    }
}

fn max_err(deg: f64) -> f64 {
    let a = deg.to_radians();
    let mut worst: f64 = 0.0;
    for &(sr, sp, st) in &[
        (1.0, 1.0, 0.0),
        (1.0, -1.0, 1.0),
        (-1.0, 1.0, -1.0),
        (1.0, 1.0, 1.0),
    ] {
        let h = heights(&G, sr * a, sp * a, st * a);
        let e = heights_exact(&G, sr * a, sp * a, st * a);
        for i in 0..4 {
            worst = worst.max((h[i] - e[i]).abs());
        }
    }
    worst
}

/// The paper's form agrees with the exact ZYX form to third order: the
/// difference is `y sin γ (1 - cos β) + x sin β (1 - cos γ)`, a product of
/// three angles. The worst height difference, with roll and pitch both at
/// the angle and the rocker at 0 or ±the angle: 1°: 2.0 µm; 10°: 2.0 mm;
/// 20°: 15.6 mm (printed by this test).
#[test]
fn paper_form_vs_exact_zyx() {
    let e1 = max_err(1.0);
    let e10 = max_err(10.0);
    let e20 = max_err(20.0);
    println!("paper vs exact ZYX, worst |dH|: 1°: {e1:.3e} m, 10°: {e10:.5} m, 20°: {e20:.5} m");
    assert!(e1 < 3e-6, "small angles must agree: {e1}");
    // Third order: ten times the angle, about a thousand times the error.
    assert!(e10 / e1 > 800.0 && e10 / e1 < 1200.0, "{e10} / {e1}");
    assert!(e10 > 1.5e-3 && e10 < 2.5e-3, "{e10}");
    assert!(e20 > 1.3e-2 && e20 < 1.8e-2, "{e20}");
}

#[test]
fn jacobian_matches_finite_differences() {
    let (r, p, t) = (0.12, -0.07, 0.09);
    let j = heights_jacobian(&G, r, p, t);
    let e = 1e-7;
    let fd = |dp: f64, dr: f64, dt: f64| {
        let a = heights(&G, r + dr, p + dp, t + dt);
        let b = heights(&G, r - dr, p - dp, t - dt);
        [0, 1, 2, 3].map(|i| (a[i] - b[i]) / (2.0 * e))
    };
    let (dp, dr, dt) = (fd(e, 0.0, 0.0), fd(0.0, e, 0.0), fd(0.0, 0.0, e));
    for i in 0..4 {
        assert!((j[i][0] - dp[i]).abs() < 1e-7);
        assert!((j[i][1] - dr[i]).abs() < 1e-7);
        assert!((j[i][2] - dt[i]).abs() < 1e-7);
    }
}

#[test]
fn sign_conventions() {
    // Positive rocker raises FR (and, through the linkage, FL... no: the
    // left rocker turns the other way, so FL goes down and RL up).
    let h0 = heights(&G, 0.0, 0.0, 0.0);
    let h = heights(&G, 0.0, 0.0, 0.05);
    assert!(h[1] > h0[1] && h[3] < h0[3] && h[0] < h0[0] && h[2] > h0[2]);
    // Positive pitch is nose down.
    let h = heights(&G, 0.0, 0.05, 0.0);
    assert!(h[0] < h0[0] && h[1] < h0[1] && h[2] > h0[2] && h[3] > h0[3]);
    // Positive roll raises the left side.
    let h = heights(&G, 0.05, 0.0, 0.0);
    assert!(h[0] > h0[0] && h[2] > h0[2] && h[1] < h0[1] && h[3] < h0[3]);
    // The exact model agrees on every sign.
    let h = heights_exact(&G, 0.05, 0.0, 0.0);
    assert!(h[0] > h0[0] && h[1] < h0[1]);
}

#[test]
fn scalar_exact_heights_equal_nalgebra_positions() {
    for &(r, p, t) in &[(0.3, 0.2, 0.1), (-0.4, 0.3, -0.2), (0.5, -0.5, 0.4)] {
        let h = heights_exact(&G, r, p, t);
        let pos = positions_exact(&G, r, p, 0.7, t).map(|v| v.z);
        assert!(close(&h, &pos, 1e-15), "{h:?} {pos:?}");
    }
}

#[test]
fn exact_jacobian_matches_finite_differences() {
    let (r, p, t) = (0.15, -0.11, 0.07);
    let (j, _) = exact_jacobian(&G, r, p, t);
    let e = 1e-7;
    let fd = |dp: f64, dr: f64, dt: f64| {
        let a = heights_exact(&G, r + dr, p + dp, t + dt);
        let b = heights_exact(&G, r - dr, p - dp, t - dt);
        [0, 1, 2, 3].map(|i| (a[i] - b[i]) / (2.0 * e))
    };
    let (dp, dr, dt) = (fd(e, 0.0, 0.0), fd(0.0, e, 0.0), fd(0.0, 0.0, e));
    for i in 0..4 {
        assert!((j[i][0] - dp[i]).abs() < 1e-7, "pitch {i}");
        assert!((j[i][1] - dr[i]).abs() < 1e-7, "roll {i}");
        assert!((j[i][2] - dt[i]).abs() < 1e-7, "rocker {i}");
    }
    // The x offsets agree with nalgebra's full rotation too.
    let (_, x) = exact_z_x(&G, r, p, t);
    let pos = positions_exact(&G, r, p, 0.0, t);
    for i in 0..4 {
        assert!((x[i] - pos[i].x).abs() < 1e-15);
    }
}

#[test]
fn arm_constants_give_the_same_heights_and_x() {
    // Three sin_cos calls and angle addition against the direct form, over
    // the whole accepted range (±45° each); the paper's model bit for bit.
    let arm = Arm::new(&G);
    let mut worst = 0.0f64;
    let n = 41;
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let a = |m: usize| (m as f64 / (n - 1) as f64 - 0.5) * 90f64.to_radians();
                let (r, p, t) = (a(i), a(j), a(k));
                let (h, x) = KinematicModel::Paper.heights_and_x(&G, r, p, t);
                assert_eq!((h, x), arm.heights_and_x(KinematicModel::Paper, r, p, t));
                {
                    let model = KinematicModel::Exact;
                    let (h0, x0) = model.heights_and_x(&G, r, p, t);
                    let (h1, x1) = arm.heights_and_x(model, r, p, t);
                    for w in 0..4 {
                        worst = worst.max((h0[w] - h1[w]).abs()).max((x0[w] - x1[w]).abs());
                    }
                }
            }
        }
    }
    assert!(worst < 1e-15, "largest difference {worst:e} m");
}
