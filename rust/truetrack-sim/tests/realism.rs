//! Each of the simulator's imperfections does what its documentation says,
//! measured from outside: the sensors against the true pose, the ground
//! against the wheels' progress, the body against its own geometry.

use truetrack_core::geometry::Geometry;
use truetrack_sim::body::Truth;
use truetrack_sim::sim::slip_ratio;
use truetrack_sim::terrain::{self, parse_csv, Bump, TerrainSpec};
use truetrack_sim::*;

const R: f64 = 0.16;

fn flat(duration_s: f64, realism: Realism) -> Scenario {
    Scenario {
        duration_s,
        realism,
        ..Scenario::builtin("flat").unwrap()
    }
}

fn trapezoid(realism: Realism) -> Scenario {
    Scenario {
        realism,
        ..Scenario::builtin("paper-trapezoid").unwrap()
    }
}

fn slipping(friction: f64) -> Realism {
    Realism {
        friction,
        slip_at_half_traction: 0.05,
        slip_load_sharing: 0.5,
        ..Realism::default()
    }
}

#[test]
fn slip_grows_with_the_traction_asked_for() {
    assert_eq!(slip_ratio(0.0, 0.05), 0.0);
    assert!((slip_ratio(0.5, 0.05) - 0.05).abs() < 1e-15);
    assert!((slip_ratio(-0.5, 0.05) + 0.05).abs() < 1e-15);
    let mut last = 0.0;
    for k in 1..=95 {
        let s = slip_ratio(k as f64 * 0.01, 0.05);
        assert!(s > last, "monotone at {k}");
        last = s;
    }
    // Past sliding the wheel spins in place: bounded.
    assert_eq!(slip_ratio(3.0, 0.05), 0.9);
    assert_eq!(slip_ratio(-3.0, 0.05), -0.9);
}

/// The front-right wheel slips back while it climbs the trapezoid's first
/// face and runs ahead down the second; on flat ground it does not slip.
#[test]
fn a_wheel_slips_climbing_and_runs_ahead_descending() {
    let sc = trapezoid(slipping(1.0));
    let mut sim = Sim::new(&sc, Geometry::ORYX2, 0).unwrap();
    let (mut up, mut down) = (0.0f64, 0.0f64);
    assert_eq!(sim.slip(), [0.0; 4]);
    for _ in 0..280 {
        sim.command([0.13; 4]);
        sim.advance(0.05);
        let s = sim.slip();
        up = up.max(s[1]);
        down = down.min(s[1]);
        // The left wheels never climb; they share half the load.
        assert!(s[0].abs() <= s[1].abs() + 1e-12);
    }
    println!("FR slip: up to {up:.3} climbing, {down:.3} descending");
    assert!(up > 0.05, "{up}");
    assert!(down < -0.05, "{down}");
    // Less friction, more slip.
    let mut low = Sim::new(&trapezoid(slipping(0.6)), Geometry::ORYX2, 0).unwrap();
    let mut up_low = 0.0f64;
    for _ in 0..280 {
        low.command([0.13; 4]);
        low.advance(0.05);
        up_low = up_low.max(low.slip()[1]);
    }
    assert!(up_low > 2.0 * up, "{up_low} vs {up}");
}

/// Slip is what feedforward from the ground's shape cannot see: an
/// observer who knows every slope keeps the no-slip rover straight, and
/// not the slipping one.
#[test]
fn slip_leaves_yaw_that_the_ground_shape_cannot_explain() {
    let oracle = |realism: Realism| {
        let sc = trapezoid(realism);
        let mut sim = Sim::new(&sc, Geometry::ORYX2, 0).unwrap();
        let dt = 0.001;
        let mut worst = 0.0f64;
        for _ in 0..(sc.duration_s / dt).round() as usize {
            let c = sim.oracle_command([0.13; 4], dt);
            sim.command(c);
            sim.advance(dt);
            worst = worst.max(sim.yaw_error().abs());
        }
        worst.to_degrees()
    };
    let ideal = oracle(Realism::default());
    let slip = oracle(slipping(0.8));
    println!("oracle max |yaw|: {ideal:.4}° without slip, {slip:.3}° at friction 0.8");
    assert!(ideal < 0.005, "{ideal}");
    assert!(slip > 0.1, "{slip}");
}

/// Rear wheels 0.25 m outboard of the front wheels' tracks miss a bump
/// 0.4 m wide that the front wheel rolls over; ramps span the side, so
/// both wheels meet them.
#[test]
fn rear_wheels_off_the_front_tracks_meet_other_ground() {
    let bumps = Scenario {
        duration_s: 12.0,
        terrain: TerrainSpec::Bumps {
            left: vec![],
            right: vec![Bump {
                at_m: 0.9,
                height_m: 0.12,
                width_m: 0.4,
            }],
        },
        truth: Truth {
            rear_track_offset_m: Some(0.25),
            ..Truth::default()
        },
        ..Scenario::builtin("flat").unwrap()
    };
    let peak = |sc: &Scenario| {
        let mut sim = Sim::new(sc, Geometry::ORYX2, 0).unwrap();
        let mut top = [0.0f64; 4];
        for _ in 0..(sc.duration_s / 0.05) as usize {
            sim.command([0.13; 4]);
            sim.advance(0.05);
            let h = sim.wheel_centre_heights();
            for i in 0..4 {
                top[i] = top[i].max(h[i]);
            }
        }
        top
    };
    let top = peak(&bumps);
    assert!((top[1] - (R + 0.12)).abs() < 0.01, "FR {}", top[1]);
    assert!((top[3] - R).abs() < 1e-12, "RR {}", top[3]);
    // Half as far off the crest, the rear wheel meets half the bump.
    let mut half = bumps.clone();
    half.truth.rear_track_offset_m = Some(0.1);
    let top = peak(&half);
    assert!((top[3] - (R + 0.06)).abs() < 0.01, "RR {}", top[3]);
    let mut ramp = trapezoid(Realism::default());
    ramp.truth.rear_track_offset_m = Some(0.25);
    let top = peak(&ramp);
    assert!((top[1] - top[3]).abs() < 1e-9, "{top:?}");
}

/// The IMU reports the attitude of `imu_latency_s` ago, and its AHRS
/// low-pass is a first-order lag with the stated time constant.
#[test]
fn imu_latency_and_low_pass() {
    let dt = 0.005;
    let steps = (14.0 / dt) as usize;
    let truth = {
        let mut sim = Sim::new(&trapezoid(Realism::default()), Geometry::ORYX2, 0).unwrap();
        let mut v = Vec::with_capacity(steps);
        for _ in 0..steps {
            v.push((sim.pose().roll, sim.pose().pitch));
            sim.command([0.13; 4]);
            sim.advance(dt);
        }
        v
    };
    let late = Realism {
        imu_latency_s: 0.02,
        ..Realism::default()
    };
    let mut sim = Sim::new(&trapezoid(late), Geometry::ORYX2, 0).unwrap();
    for (k, &(roll, _)) in truth.iter().enumerate() {
        let s = sim.sense();
        let (r0, p0) = truth[k.saturating_sub(4)];
        assert!((s.roll - r0).abs() < 1e-12, "step {k}");
        assert!((s.pitch - p0).abs() < 1e-12, "step {k}");
        if k > 4 && (roll - r0).abs() > 1e-3 {
            assert_ne!(s.roll, roll);
        }
        sim.command([0.13; 4]);
        sim.advance(dt);
    }
    let tau = 0.03;
    let smooth = Realism {
        imu_lowpass_s: tau,
        ..Realism::default()
    };
    let mut sim = Sim::new(&trapezoid(smooth), Geometry::ORYX2, 0).unwrap();
    let a = (-dt / tau).exp();
    let mut y = truth[0].1;
    let mut worst_gap = 0.0f64;
    for k in 0..steps {
        let s = sim.sense();
        assert!((s.pitch - y).abs() < 1e-12, "step {k}: {} vs {y}", s.pitch);
        worst_gap = worst_gap.max((s.pitch - truth[k].1).abs());
        sim.command([0.13; 4]);
        sim.advance(dt);
        y = a * y + (1.0 - a) * truth[(k + 1).min(steps - 1)].1;
    }
    // 30 ms behind a pitch that changes at up to 0.15 rad/s: 3.9 mrad.
    assert!(
        worst_gap > 0.003,
        "the filter lags on the ramps: {worst_gap}"
    );
}

/// Correlated noise keeps its RMS and has the Gauss-Markov correlation
/// between samples; white noise has none.
#[test]
fn correlated_imu_noise() {
    let stats = |corr: f64| {
        let re = Realism {
            imu_noise_deg: 0.3,
            imu_noise_corr_s: corr,
            ..Realism::default()
        };
        let mut sim = Sim::new(&flat(600.0, re), Geometry::ORYX2, 11).unwrap();
        let mut e = Vec::with_capacity(12_000);
        for _ in 0..12_000 {
            e.push(sim.sense().roll - sim.pose().roll);
            sim.advance(0.05);
        }
        let n = e.len() as f64;
        let var = e.iter().map(|x| x * x).sum::<f64>() / n;
        let lag1 = e.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / (n - 1.0) / var;
        (var.sqrt().to_degrees(), lag1)
    };
    let (rms, rho) = stats(0.05);
    let expected = (-1.0f64).exp();
    println!("correlated: RMS {rms:.4}°, lag-1 correlation {rho:.3} (expected {expected:.3})");
    // 12,000 samples with correlation 0.37: the RMS within 3 % and the
    // correlation within 0.03 are four standard errors.
    assert!((rms - 0.3).abs() < 0.009, "{rms}");
    assert!((rho - expected).abs() < 0.03, "{rho}");
    let (rms, rho) = stats(0.0);
    assert!((rms - 0.3).abs() < 0.009, "{rms}");
    assert!(rho.abs() < 0.04, "{rho}");
}

/// A drifting bias is a random walk: after `t` seconds its spread over
/// rovers is `walk · √t`.
#[test]
fn drifting_imu_bias() {
    let walk = 0.05;
    let re = Realism {
        imu_bias_walk_deg: walk,
        ..Realism::default()
    };
    let sc = flat(20.0, re);
    let seeds = 300;
    let mut ss = 0.0;
    for seed in 0..seeds {
        let mut sim = Sim::new(&sc, Geometry::ORYX2, seed).unwrap();
        for _ in 0..400 {
            sim.advance(0.05);
        }
        let b = (sim.sense().pitch - sim.pose().pitch).to_degrees();
        ss += b * b;
    }
    let rms = (ss / seeds as f64).sqrt();
    let expected = walk * 20f64.sqrt();
    println!("bias after 20 s: RMS {rms:.4}° over {seeds} rovers (expected {expected:.4}°)");
    // The RMS of 300 normal draws has a relative standard error of 4 %.
    assert!((rms / expected - 1.0).abs() < 0.14, "{rms} vs {expected}");
}

#[test]
fn wheel_speed_measurement_noise() {
    let re = Realism {
        wheel_speed_noise_mps: 0.005,
        ..Realism::default()
    };
    let mut sim = Sim::new(&flat(10.0, re), Geometry::ORYX2, 2).unwrap();
    let mut ss = 0.0;
    let n = 2000;
    for _ in 0..n {
        let m = sim.measured_wheel_speeds();
        let v = sim.wheel_speeds();
        ss += (0..4).map(|i| (m[i] - v[i]).powi(2)).sum::<f64>();
    }
    let rms = (ss / (4 * n) as f64).sqrt();
    assert!((rms - 0.005).abs() < 0.0003, "{rms}");
}

/// The simulated rover turns over its own skid-steer track, whatever the
/// controller assumes.
#[test]
fn the_rover_turns_over_its_own_skid_track() {
    let mut sc = flat(10.0, Realism::default());
    sc.truth.skid_track_m = Some(1.0);
    let mut sim = Sim::new(&sc, Geometry::ORYX2, 0).unwrap();
    for _ in 0..200 {
        sim.command([0.10, 0.15, 0.10, 0.15]);
        sim.advance(0.05);
    }
    let (_, _, yaw) = sim.position();
    assert!((yaw - 0.05 * 10.0).abs() < 1e-9, "{yaw}");
    let bad = Scenario {
        truth: Truth {
            skid_track_m: Some(-1.0),
            ..Truth::default()
        },
        ..sc
    };
    let err = Sim::new(&bad, Geometry::ORYX2, 0).unwrap_err();
    assert!(err.to_string().contains("truth.skid_track_m"), "{err}");
}

#[test]
fn a_five_column_csv_gives_the_rear_tracks() {
    let g = parse_csv(
        "x_m,left_m,right_m,rear_left_m,rear_right_m\n0,0,0,0,0\n1,0.1,0,0,0.2\n2,0,0,0,0\n",
        "t.csv",
        -1.0,
        3.0,
    )
    .unwrap();
    let mid = ((1.0 - g.x0) / terrain::DX).round() as usize;
    let (rl, rr) = g.rear.as_ref().expect("rear tracks");
    assert!((g.left[mid] - 0.1).abs() < 1e-9 && rl[mid] == 0.0);
    assert!((rr[mid] - 0.2).abs() < 1e-9 && g.right[mid] == 0.0);
    let err = parse_csv("0,0,0\n1,0,0,0,0\n", "t.csv", 0.0, 1.0).unwrap_err();
    assert!(err.to_string().starts_with("t.csv:2: 5 fields"), "{err}");
    assert!(parse_csv("0,0,0\n1,0,0\n", "t.csv", 0.0, 1.0)
        .unwrap()
        .rear
        .is_none());
}

#[test]
fn realism_values_out_of_range_are_named() {
    for (key, re) in [
        (
            "realism.imu_latency_s",
            Realism {
                imu_latency_s: 1.0,
                ..Realism::default()
            },
        ),
        (
            "realism.slip_at_half_traction",
            Realism {
                friction: 0.8,
                ..Realism::default()
            },
        ),
        (
            "realism.imu_noise_corr_s",
            Realism {
                imu_noise_corr_s: f64::NAN,
                ..Realism::default()
            },
        ),
        (
            "realism.slip_load_sharing",
            Realism {
                slip_load_sharing: 1.5,
                ..Realism::default()
            },
        ),
    ] {
        let err = flat(1.0, re).validate().unwrap_err();
        assert!(err.to_string().contains(key), "{key}: {err}");
    }
}

/// The simulator's contact and pose are its own: the files that place the
/// wheels and solve the pose name nothing of the controller's model (the
/// body takes the controller's geometry as numbers to start from, and its
/// unit tests compare against the controller's kinematics).
#[test]
fn contact_and_pose_import_nothing_from_the_controller() {
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/src/");
    for (file, allowed) in [
        ("pose.rs", &[][..]),
        ("terrain.rs", &[][..]),
        ("body.rs", &["truetrack_core::geometry::Geometry"][..]),
    ] {
        let text = std::fs::read_to_string(format!("{src}{file}")).unwrap();
        let code = text.split("#[cfg(test)]").next().unwrap();
        for (n, line) in code.lines().enumerate() {
            if line.trim_start().starts_with("//") {
                continue;
            }
            if let Some(at) = line.find("truetrack_core") {
                let used = &line[at..];
                assert!(
                    allowed.iter().any(|a| used.starts_with(a)),
                    "{file}:{}: {line}",
                    n + 1
                );
            }
        }
    }
    let sim = std::fs::read_to_string(format!("{src}sim.rs")).unwrap();
    for name in ["kinematics", "exact_z_x", "exact_jacobian", "pivot_speed"] {
        assert!(!sim.contains(name), "sim.rs uses the controller's {name}");
    }
}
