//! Property tests over random input sequences.

use proptest::prelude::*;
use truetrack_core::geometry::mirror_wheels;
use truetrack_core::{Controller, ControllerConfig, Profile, Sample};

#[derive(Debug, Clone, Copy)]
struct Step {
    dt_us: i64,
    roll: f64,
    pitch: f64,
    rocker: f64,
    forward: f64,
    yaw_rate: f64,
}

fn step() -> impl Strategy<Value = Step> {
    (
        1_000i64..200_000,
        -0.7f64..0.7,
        -0.7f64..0.7,
        -0.7f64..0.7,
        -1.5f64..1.5,
        -2.0f64..2.0,
    )
        .prop_map(|(dt_us, roll, pitch, rocker, forward, yaw_rate)| Step {
            dt_us,
            roll,
            pitch,
            rocker,
            forward,
            yaw_rate,
        })
}

fn run(cfg: ControllerConfig, steps: &[Step], mirror: bool) -> Vec<[f64; 4]> {
    let mut c = Controller::new(cfg).unwrap();
    let mut t = 0;
    let m = if mirror { -1.0 } else { 1.0 };
    steps
        .iter()
        .map(|s| {
            t += s.dt_us;
            let o = c
                .step(&Sample {
                    utime: t,
                    roll: m * s.roll,
                    pitch: s.pitch,
                    rocker: m * s.rocker,
                    forward: s.forward,
                    yaw_rate: m * s.yaw_rate,
                    yaw: None,
                })
                .unwrap();
            o.wheel_velocity
        })
        .collect()
}

fn profiles() -> [ControllerConfig; 2] {
    [Profile::Paper.config(), Profile::Truetrack.config()]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn never_nan_and_limits_hold(steps in prop::collection::vec(step(), 1..120)) {
        for cfg in profiles() {
            let out = run(cfg, &steps, false);
            let vmax = cfg.compensation.max_speed_mps;
            let amax = cfg.compensation.max_accel_mps2;
            let mut prev = [0.0; 4];
            for (k, v) in out.iter().enumerate() {
                for i in 0..4 {
                    prop_assert!(v[i].is_finite(), "NaN at step {}", k);
                    prop_assert!(v[i].abs() <= vmax);
                    if amax > 0.0 {
                        let dt = if k == 0 { 0.0 } else { steps[k].dt_us as f64 * 1e-6 };
                        prop_assert!((v[i] - prev[i]).abs() <= amax * dt + 1e-12);
                    }
                }
                prev = *v;
            }
        }
    }

    #[test]
    fn constant_attitude_gives_base_speed_without_the_anchor(
        roll in -0.7f64..0.7, pitch in -0.7f64..0.7, rocker in -0.7f64..0.7,
        forward in -1.0f64..1.0, n in 20usize..60,
    ) {
        // Without the anchored preview, nothing but wheel motion makes a
        // slope: constant readings are level ground. (With the rocker's
        // zero learned, a constant twist is taken for the encoder's error
        // after 1.5 wheelbases, and the correction, while it moves, moves
        // the heights: by 1e-4 m/s of command here, which exact equality
        // would not allow.)
        let mut unanchored = Profile::Truetrack.config();
        unanchored.preview.anchor = false;
        unanchored.sensors.learn_rocker_zero = false;
        for cfg in [Profile::Paper.config(), unanchored] {
            let steps: Vec<Step> = (0..n)
                .map(|_| Step { dt_us: 50_000, roll, pitch, rocker, forward, yaw_rate: 0.0 })
                .collect();
            let out = run(cfg, &steps, false);
            // Past the acceleration ramp every wheel runs at exactly v_d
            // (within the speed limit).
            let vmax = cfg.compensation.max_speed_mps;
            prop_assert_eq!(out[n - 1], [forward.clamp(-vmax, vmax); 4]);
        }
    }

    #[test]
    fn a_uniform_incline_gives_every_wheel_the_slope_speed(
        roll in -0.5f64..0.5, pitch in -0.6f64..0.6,
        forward in prop_oneof![-0.3f64..-0.02, 0.02f64..0.3], n in 100usize..140,
    ) {
        // Constant roll and pitch with the rocker level: all four wheels
        // stand on one plane, and driving along it each climbs (or
        // descends) it. With the anchored preview the truetrack profile
        // reads the plane's slope from the start and keeps the horizontal
        // progress at v_d on every wheel, v_d / cos(pitch), once settled
        // (100 steps, 5 s).
        let steps: Vec<Step> = (0..n)
            .map(|_| Step { dt_us: 50_000, roll, pitch, rocker: 0.0, forward, yaw_rate: 0.0 })
            .collect();
        let out = run(Profile::Truetrack.config(), &steps, false);
        // The exact speed, to 0.1 %, and the two sides alike: no yaw.
        let want = forward / pitch.cos();
        let v = out[n - 1];
        for x in v {
            prop_assert!((x - want).abs() <= 1e-3 * want.abs(), "{:?} vs {}", v, want);
        }
        for (l, r) in [(0, 1), (2, 3)] {
            prop_assert!((v[l] - v[r]).abs() <= 1e-6 * want.abs(), "left/right {:?}", v);
        }
    }

    #[test]
    fn mirror_symmetry(steps in prop::collection::vec(step(), 1..80)) {
        for cfg in profiles() {
            let a = run(cfg, &steps, false);
            let b = run(cfg, &steps, true);
            for (x, y) in a.iter().zip(&b) {
                let my = mirror_wheels(y);
                for i in 0..4 {
                    prop_assert!((x[i] - my[i]).abs() < 1e-9, "{:?} vs mirrored {:?}", x, my);
                }
            }
        }
    }

    #[test]
    fn zero_demand_is_exactly_zero(steps in prop::collection::vec(step(), 1..80)) {
        let steps: Vec<Step> = steps.into_iter().map(|s| Step { forward: 0.0, yaw_rate: 0.0, ..s }).collect();
        for cfg in profiles() {
            for v in run(cfg, &steps, false) {
                prop_assert_eq!(v, [0.0; 4]);
            }
        }
    }
}
