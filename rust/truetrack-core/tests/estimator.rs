//! Ground-plane estimators against bumps, holes and the trapezoid's
//! transition, including why the literal reading of Algorithm 1 fails.

mod common;
use common::{solve, Pose};
use truetrack_core::estimator::{paper_reference, Estimator, EstimatorConfig, EstimatorKind};
use truetrack_core::geometry::Geometry;
use truetrack_core::kinematics::heights;

const G: Geometry = Geometry::ORYX2;

/// Kinematic heights when the wheels stand at the given ground heights.
fn kin(ground: [f64; 4], pose: &mut Pose) -> [f64; 4] {
    *pose = solve(&G, &ground, *pose);
    heights(&G, pose.roll, pose.pitch, pose.rocker)
}

fn run(kind: EstimatorKind, grounds: &[[f64; 4]]) -> Vec<([f64; 4], [f64; 4])> {
    let mut e = Estimator::new(EstimatorConfig {
        kind,
        ..Default::default()
    });
    let mut pose = Pose::default();
    grounds
        .iter()
        .map(|g| {
            let est = e.update(&kin(*g, &mut pose), 0.05);
            (est.track, est.display)
        })
        .collect()
}

/// A bump of height `b(k)` under wheel `w`, rising over 20 steps.
fn obstacle(w: usize, height: f64) -> Vec<[f64; 4]> {
    (0..=40)
        .map(|k| {
            let mut g = [0.0; 4];
            g[w] = height * (k.min(20) as f64 / 20.0);
            g
        })
        .collect()
}

#[test]
fn every_estimator_sees_a_bump_under_the_bumped_wheel() {
    for kind in EstimatorKind::ALL {
        for w in 0..4 {
            let r = run(kind, &obstacle(w, 0.15));
            let (track, display) = r.last().unwrap();
            let track0 = r[0].0;
            for i in 0..4 {
                let want = if i == w { 0.15 } else { 0.0 };
                assert!(
                    (display[i] - want).abs() < 1e-9,
                    "{kind:?} wheel {w}: {display:?}"
                );
                assert!(
                    (track[i] - track0[i] - want).abs() < 1e-9,
                    "{kind:?}: {track:?}"
                );
            }
        }
    }
}

#[test]
fn paper_hysteresis_consensus_see_a_hole() {
    for kind in [
        EstimatorKind::Paper,
        EstimatorKind::Hysteresis,
        EstimatorKind::Consensus,
    ] {
        for w in 0..4 {
            let r = run(kind, &obstacle(w, -0.12));
            let (track, _) = r.last().unwrap();
            for i in 0..4 {
                let want = if i == w { -0.12 } else { 0.0 };
                assert!(
                    (track[i] - r[0].0[i] - want).abs() < 1e-9,
                    "{kind:?} wheel {w}: {track:?}"
                );
            }
        }
    }
    // `lowest` assumes positive obstacles: the sunk wheel becomes the ground
    // and the other three seem to rise. This is documented, and the reason
    // it is not the default.
    let r = run(EstimatorKind::Lowest, &obstacle(1, -0.12));
    let (track, _) = r.last().unwrap();
    assert!((track[0] - r[0].0[0] - 0.12).abs() < 1e-9);
}

/// Read literally, zero is frame zero. Every wheel centre is below it, so
/// the largest magnitude is always negative and the highest wheel is always
/// the reference: a wheel climbing a bump is taken as the ground.
#[test]
fn literal_reading_of_algorithm_1_fails_on_a_bump() {
    let mut pose = Pose::default();
    let h = kin([0.0, 0.1, 0.0, 0.0], &mut pose);
    // Every wheel centre hangs below frame zero by about ℓ sin φ plus the
    // chassis' rise, so the largest magnitude is a negative height.
    let biggest = h
        .iter()
        .copied()
        .fold(0.0f64, |a, x| if x.abs() > a.abs() { x } else { a });
    assert!(biggest < 0.0, "{h:?}");
    let literal = paper_reference(&h, false);
    assert_eq!(
        literal, 1,
        "literal reading picks the bumped wheel as ground"
    );
    let pseudo: Vec<f64> = h.iter().map(|x| x - h[literal]).collect();
    assert!(
        pseudo[1] == 0.0 && pseudo[0] < -0.09,
        "bump reads as the others sinking"
    );
    // The mean-centred reading picks a wheel on the ground.
    let centred = paper_reference(&h, true);
    assert_ne!(centred, 1);
    assert!((h[1] - h[centred] - 0.1).abs() < 1e-9);
}

/// The trapezoid's transition: FR descends the far ramp while RR climbs the
/// near one. Half-way, the mean-centred sign test flips, the paper's
/// reference jumps between a flat wheel and a ramp wheel, and its heights
/// jump. The other estimators' tracked series stay continuous.
#[test]
fn transition_jumps_in_paper_but_not_in_the_others() {
    let d = 0.18;
    let grounds: Vec<[f64; 4]> = (0..=40)
        .map(|k| {
            let u = k as f64 / 40.0;
            [0.0, d * (1.0 - u), 0.0, d * u]
        })
        .collect();
    let step = d / 40.0;
    for kind in EstimatorKind::ALL {
        let r = run(kind, &grounds);
        let worst = r
            .windows(2)
            .map(|w| {
                (0..4)
                    .map(|i| (w[1].0[i] - w[0].0[i]).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        if kind == EstimatorKind::Paper {
            assert!(worst > 0.05, "paper should jump: {worst}");
        } else {
            assert!(worst < 1.5 * step, "{kind:?} jumps by {worst}");
        }
    }
}

#[test]
fn names_round_trip() {
    for k in EstimatorKind::ALL {
        assert_eq!(EstimatorKind::from_name(k.name()), Some(k));
    }
    assert_eq!(EstimatorKind::from_name("median"), None);
}

/// Which wheels' noise the bias correction takes off: the median's path
/// leaves the compensation's two-wheel model (no shares), the ground set
/// followed over time gives each wheel its share above the set it chose,
/// half the model's with all four on the ground.
#[test]
fn the_noise_shares_come_only_from_the_ground_set_followed_over_time() {
    let mut cfg = EstimatorConfig::default();
    assert!(cfg.hypotheses.enabled, "on by default");
    let mut followed = Estimator::new(cfg);
    cfg.hypotheses.enabled = false;
    let mut median = Estimator::new(cfg);
    let noise = 0.1f64.to_radians();
    for k in 0..20 {
        // Level ground rising as one, with a little attitude noise.
        let n = 0.0004 * if k % 2 == 0 { 1.0 } else { -1.0 };
        let h = [
            0.001 * k as f64 + n,
            0.001 * k as f64 - n,
            0.001 * k as f64 + n,
            0.001 * k as f64 - n,
        ];
        median.update_with_noise(&h, 0.05, noise);
        followed.update_with_noise(&h, 0.05, noise);
        assert_eq!(median.noise_scale(), None, "step {k}");
        if k > 0 {
            let s = followed.noise_scale().expect("the hypotheses decided");
            for share in s {
                assert!((share - 0.5).abs() < 0.05, "step {k}: {s:?}");
            }
        }
    }
    // Out of their band (a quiet attitude), the median decides again.
    followed.update_with_noise(&[0.02; 4], 0.05, 0.0);
    assert_eq!(followed.noise_scale(), None);
}
