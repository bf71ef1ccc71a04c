//! The controller against the paper's numbers, its invariants, bad input and
//! limits.

mod common;
use common::{solve, Pose};
use truetrack_core::config::{CompensationMode, ControllerConfig};
use truetrack_core::flags;
use truetrack_core::geometry::Geometry;
use truetrack_core::preview::TerrainMemory;
use truetrack_core::{Controller, Sample, StepError};

const G: Geometry = Geometry::ORYX2;
const DT_US: i64 = 50_000;

/// Samples for a rover whose wheels stand on `ground(k)` at step k.
fn samples(n: usize, vd: f64, yaw_rate: f64, ground: impl Fn(usize) -> [f64; 4]) -> Vec<Sample> {
    let mut pose = Pose::default();
    (0..n)
        .map(|k| {
            pose = solve(&G, &ground(k), pose);
            Sample {
                utime: 1_000_000 + k as i64 * DT_US,
                roll: pose.roll,
                pitch: pose.pitch,
                rocker: pose.rocker,
                forward: vd,
                yaw_rate,
                yaw: None,
            }
        })
        .collect()
}

/// FR climbs a 45° ramp at 0.13 m/s horizontally from step 5.
fn ramp45(k: usize) -> [f64; 4] {
    let rise = 0.13 * 0.05 * (k.saturating_sub(5)) as f64;
    [0.0, rise, 0.0, 0.0]
}

#[test]
fn paper_45_degree_slope_gives_0_1838() {
    let mut c = Controller::new(ControllerConfig::paper()).unwrap();
    let out: Vec<_> = samples(20, 0.13, 0.0, ramp45)
        .iter()
        .map(|s| c.step(s).unwrap())
        .collect();
    let v = out[15].wheel_velocity;
    assert!((v[1] - 0.18385).abs() < 1e-4, "{v:?}");
    assert!(
        (v[1] / 0.13 - 1.0 - 0.414).abs() < 1e-3,
        "about 41 % faster"
    );
    for i in [0, 2, 3] {
        assert!((v[i] - 0.13).abs() < 1e-12, "{v:?}");
    }
}

#[test]
fn paper_profile_output_is_eq5_number_for_number() {
    let mut c = Controller::new(ControllerConfig::paper()).unwrap();
    let seq = samples(60, 0.2, 0.0, |k| {
        let x = k as f64 * 0.01;
        [
            0.02 * (3.0 * x).sin(),
            0.05 * x,
            -0.01 * x * x,
            0.03 * (5.0 * x).cos(),
        ]
    });
    let mut prev: Option<truetrack_core::Output> = None;
    for s in &seq {
        let o = c.step(s).unwrap();
        if let Some(p) = prev {
            for i in 0..4 {
                let vz = o.vertical_velocity[i];
                let expect = (vz * vz + 0.2 * 0.2).sqrt();
                assert_eq!(o.wheel_velocity[i], expect, "eq. 5 exactly");
                let dp = (o.pseudo_height[i] - p.pseudo_height[i]) / o.dt_s;
                assert!((dp - vz).abs() < 1e-9, "vz is the pseudo-height difference");
            }
        }
        prev = Some(o);
    }
}

#[test]
fn first_step_commands_base_speed() {
    for cfg in [ControllerConfig::paper(), ControllerConfig::truetrack()] {
        let mut c = Controller::new(ControllerConfig {
            compensation: truetrack_core::config::CompensationConfig {
                max_accel_mps2: 0.0,
                ..cfg.compensation
            },
            ..cfg
        })
        .unwrap();
        let s = samples(1, 0.13, 0.0, ramp45)[0];
        let o = c.step(&s).unwrap();
        assert_eq!(o.wheel_velocity, [0.13; 4]);
        assert!(o.flags & flags::FIRST_STEP != 0);
    }
}

#[test]
fn flat_ground_constant_attitude_gives_vd() {
    // Ground level along the track (tilted sideways only): every wheel at
    // one height along x. (With pitch or a rocker angle the wheels stand at
    // different heights; the anchored preview then reads that as terrain
    // they will climb, see `a_uniform_incline_gives_every_wheel_the_slope_speed`.)
    for cfg in [ControllerConfig::paper(), ControllerConfig::truetrack()] {
        let mut c = Controller::new(cfg).unwrap();
        for k in 0..200 {
            let s = Sample {
                utime: k * DT_US,
                roll: 0.05,
                pitch: 0.0,
                rocker: 0.0,
                forward: 0.13,
                yaw_rate: 0.0,
                yaw: None,
            };
            let o = c.step(&s).unwrap();
            if k > 10 {
                assert_eq!(o.wheel_velocity, [0.13; 4], "step {k}");
            }
        }
    }
}

#[test]
fn zero_demand_never_moves_a_wheel() {
    for cfg in [ControllerConfig::paper(), ControllerConfig::truetrack()] {
        let mut c = Controller::new(cfg).unwrap();
        for s in samples(40, 0.0, 0.0, ramp45) {
            let o = c.step(&s).unwrap();
            assert_eq!(o.wheel_velocity, [0.0; 4], "{o:?}");
        }
    }
}

#[test]
fn reverse_is_signed_and_compensated() {
    let mut c = Controller::new(ControllerConfig::paper()).unwrap();
    let out: Vec<_> = samples(20, -0.13, 0.0, ramp45)
        .iter()
        .map(|s| c.step(s).unwrap())
        .collect();
    let v = out[15].wheel_velocity;
    assert!((v[1] + 0.18385).abs() < 1e-4, "{v:?}");
    assert!((v[0] + 0.13).abs() < 1e-12);
}

#[test]
fn turning_uses_per_side_base_speeds() {
    let mut c = Controller::new(ControllerConfig::paper()).unwrap();
    let w = 0.2;
    let out: Vec<_> = samples(20, 0.13, w, ramp45)
        .iter()
        .map(|s| c.step(s).unwrap())
        .collect();
    let o = out[15];
    let t = G.effective_track_m();
    let (l, r) = (0.13 - 0.5 * w * t, 0.13 + 0.5 * w * t);
    assert_eq!(o.base_velocity, [l, r, l, r]);
    assert!((o.wheel_velocity[0] - l).abs() < 1e-12);
    let vz = o.vertical_velocity[1];
    assert!((o.wheel_velocity[1] - (vz * vz + r * r).sqrt()).abs() < 1e-15);
}

#[test]
fn slope_clamp_limits_compensation() {
    let mut cfg = ControllerConfig::paper();
    cfg.compensation.max_slope_deg = 60.0;
    let mut c = Controller::new(cfg).unwrap();
    // An 80° ramp: vz = 0.13 tan 80° per unit of horizontal speed.
    let steep = 80f64.to_radians().tan();
    let seq = samples(12, 0.13, 0.0, |k| {
        [
            0.0,
            0.13 * steep * 0.05 * k.saturating_sub(5) as f64,
            0.0,
            0.0,
        ]
    });
    let out: Vec<_> = seq.iter().map(|s| c.step(s).unwrap()).collect();
    let o = out[10];
    assert!(o.flags & flags::SLOPE_CLAMPED != 0);
    assert!(
        (o.wheel_velocity[1] - 0.26).abs() < 1e-9,
        "2 v_d at 60°: {:?}",
        o.wheel_velocity
    );
}

#[test]
fn bad_input_is_rejected_and_changes_nothing() {
    let seq = samples(40, 0.13, 0.0, ramp45);
    for cfg in [ControllerConfig::paper(), ControllerConfig::truetrack()] {
        let mut clean = Controller::new(cfg).unwrap();
        let mut dirty = Controller::new(cfg).unwrap();
        for (k, s) in seq.iter().enumerate() {
            if k == 12 {
                let mut bad = *s;
                bad.pitch = f64::NAN;
                assert_eq!(
                    dirty.step(&bad),
                    Err(StepError::NonFinite { field: "pitch" })
                );
                bad = *s;
                bad.forward = f64::INFINITY;
                assert!(matches!(dirty.step(&bad), Err(StepError::NonFinite { .. })));
                bad = *s;
                bad.roll = 1.0; // 57°
                assert!(matches!(
                    dirty.step(&bad),
                    Err(StepError::OutOfRange { field: "roll", .. })
                ));
                bad = *s;
                bad.utime = seq[k - 1].utime;
                assert!(matches!(
                    dirty.step(&bad),
                    Err(StepError::TimeNotIncreasing { .. })
                ));
                bad.utime -= 10;
                assert!(matches!(
                    dirty.step(&bad),
                    Err(StepError::TimeNotIncreasing { .. })
                ));
                bad.utime = s.utime + 2_000_000;
                assert!(matches!(dirty.step(&bad), Err(StepError::Gap { .. })));
            }
            let a = clean.step(s).unwrap();
            let b = dirty.step(s).unwrap();
            assert_eq!(a, b, "state changed by rejected input at step {k}");
        }
    }
}

#[test]
fn after_a_gap_reset_commands_base_speed() {
    let mut cfg = ControllerConfig::paper();
    cfg.compensation.max_accel_mps2 = 0.0;
    let mut c = Controller::new(cfg).unwrap();
    let seq = samples(20, 0.13, 0.0, ramp45);
    for s in &seq[..15] {
        c.step(s).unwrap();
    }
    let mut late = seq[15];
    late.utime += 5_000_000;
    assert!(matches!(c.step(&late), Err(StepError::Gap { .. })));
    c.reset();
    let o = c.step(&late).unwrap();
    assert_eq!(o.wheel_velocity, [0.13; 4]);
    assert!(o.flags & flags::FIRST_STEP != 0);
}

#[test]
fn speed_and_acceleration_limits_hold() {
    let mut cfg = ControllerConfig::truetrack();
    cfg.compensation.max_speed_mps = 0.3;
    cfg.compensation.max_accel_mps2 = 1.0;
    let mut c = Controller::new(cfg).unwrap();
    // A violent ground: big steps every few samples.
    let seq = samples(80, 0.28, 0.0, |k| {
        [0.0, if (k / 3) % 2 == 0 { 0.0 } else { 0.12 }, 0.0, 0.0]
    });
    let mut prev = [0.0; 4];
    let mut limited = false;
    for s in &seq {
        let o = c.step(s).unwrap();
        for i in 0..4 {
            assert!(o.wheel_velocity[i].abs() <= 0.3);
            assert!((o.wheel_velocity[i] - prev[i]).abs() <= 1.0 * 0.05 + 1e-12);
        }
        limited |= o.flags & flags::LIMITED != 0;
        prev = o.wheel_velocity;
    }
    assert!(limited, "the limits should have acted");
}

#[test]
fn ramp_to_zero_uses_the_acceleration_limit() {
    let mut c = Controller::new(ControllerConfig::truetrack()).unwrap();
    for s in samples(40, 0.13, 0.0, |_| [0.0; 4]) {
        c.step(&s).unwrap();
    }
    assert_eq!(c.last_command(), [0.13; 4]);
    let t = 39 * DT_US + 1_000_000;
    let v = c.ramp_to_zero(t + DT_US);
    assert!((v[0] - 0.03).abs() < 1e-12, "2 m/s² for 50 ms: {v:?}");
    assert_eq!(c.ramp_to_zero(t + 2 * DT_US), [0.0; 4]);
    let base = c.command_base(t + 3 * DT_US, 0.1, 0.0);
    assert!((base[0] - 0.1).abs() < 1e-12);
    let base = c.command_base(t + 3 * DT_US, 0.3, 0.0);
    assert!((base[0] - 0.1).abs() < 1e-12, "no time passed: held");
}

#[test]
fn slope_mode_uses_forward_progress() {
    // A wheel commanded at 0.1838 that climbs at 0.13 m/s moves 0.13 m/s
    // horizontally: slope 1, and the command stays at 0.1838, where eq. 5
    // on the same data would also give 0.1838 only because v_d = 0.13. With
    // v_d = 0.1 but the wheel still climbing at 0.13 (it was moving faster),
    // eq. 5 says sqrt(0.13² + 0.1²) = 0.164; the slope form says 0.1 sqrt(2).
    let mut cfg = ControllerConfig::truetrack();
    cfg.derivative.window = 2;
    cfg.derivative.noise_bias_correction = false;
    cfg.prediction.enabled = false;
    cfg.preview.enabled = false;
    cfg.compensation.max_accel_mps2 = 0.0;
    // The synthetic poses are not rigid-body motion along x; test the
    // forward-progress slope on its own.
    cfg.compensation.rocker_swing = false;
    cfg.actuator.tau_s = 0.0;
    cfg.actuator.delay_steps = 0;
    assert_eq!(cfg.compensation.mode, CompensationMode::Slope);
    let mut c = Controller::new(cfg).unwrap();
    let seq = samples(20, 0.13, 0.0, ramp45);
    let mut last = None;
    for s in &seq {
        last = Some(c.step(s).unwrap());
    }
    let v = last.unwrap().wheel_velocity[1];
    assert!((v - 0.13 * 2f64.sqrt()).abs() < 1e-3, "{v}");
}

#[test]
fn terrain_memory_reads_what_was_written_in_both_directions() {
    let mut m = TerrainMemory::new(0.01);
    // A profile z = 100 x written every 7 mm forwards.
    for k in 0..150 {
        let x = k as f64 * 0.007;
        m.write(x, 100.0 * x);
    }
    assert!((m.read(0.505).unwrap() - 50.5).abs() < 1e-9);
    assert!((m.read(0.51).unwrap() - 51.0).abs() < 1e-9);
    assert!((m.secant(0.2, 0.3).unwrap() - 100.0).abs() < 1e-9);
    assert_eq!(m.read(5.0), None, "never written");
    assert_eq!(m.secant(0.5, 5.0), None);
    // In reverse, over the same cells: z = -2 x now.
    for k in (0..150).rev() {
        let x = k as f64 * 0.007;
        m.write(x, -2.0 * x);
    }
    assert!((m.secant(0.3, 0.2).unwrap() + 2.0).abs() < 1e-9);
    // Far away, the ring wraps: old cells must not alias.
    let span = 0.01 * truetrack_core::preview::CELLS as f64;
    m.clear();
    m.write(span, 1.0);
    m.write(span + 0.1, 2.0);
    assert_eq!(m.read(0.05), None);
    assert!((m.read(span + 0.05).unwrap() - 1.5).abs() < 1e-9);
    // Negative coordinates work the same way.
    m.write(-0.3, -3.0);
    m.clear();
    m.write(-0.3, -3.0);
    m.write(-0.2, -2.0);
    assert!((m.read(-0.25).unwrap() + 2.5).abs() < 1e-9);
}

#[test]
fn bad_configs_name_the_key() {
    let mut cfg = ControllerConfig::truetrack();
    cfg.geometry.arm_m = -0.3;
    assert_eq!(Controller::new(cfg).unwrap_err().key, "geometry.arm_m");
    let mut cfg = ControllerConfig::truetrack();
    cfg.geometry.phi_deg = 95.0;
    assert_eq!(Controller::new(cfg).unwrap_err().key, "geometry.phi_deg");
    let mut cfg = ControllerConfig::truetrack();
    cfg.derivative.window = 1;
    assert_eq!(Controller::new(cfg).unwrap_err().key, "derivative.window");
    let mut cfg = ControllerConfig::truetrack();
    cfg.compensation.max_slope_deg = 0.0;
    assert_eq!(
        Controller::new(cfg).unwrap_err().key,
        "compensation.max_slope_deg"
    );
    let err = toml::from_str::<ControllerConfig>("[estimator]\nkind = \"median\"\n").unwrap_err();
    assert!(
        err.to_string().contains("unknown variant `median`"),
        "{err}"
    );
    let err = toml::from_str::<ControllerConfig>("[geometry]\nrho = 1.0\n").unwrap_err();
    assert!(err.to_string().contains("unknown field `rho`"), "{err}");
}

#[test]
fn profiles_round_trip_through_toml() {
    for p in [
        truetrack_core::Profile::Paper,
        truetrack_core::Profile::Truetrack,
    ] {
        let cfg = p.config();
        let text = toml::to_string(&cfg).unwrap();
        let back: ControllerConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, cfg);
        assert_eq!(truetrack_core::Profile::from_name(p.name()), Some(p));
    }
}

#[test]
fn terrain_memory_fills_between_sparse_writes() {
    let mut m = TerrainMemory::new(0.005);
    // A wheel moving 6.5 mm per step on a 5 mm grid, over a 45° ramp.
    for k in 0..40 {
        let x = k as f64 * 0.0065;
        m.write(x, x);
    }
    for k in 0..40 {
        let x0 = 0.01 + k as f64 * 0.006;
        let s = m.secant(x0, x0 + 0.0065).expect("no holes");
        assert!((s - 1.0).abs() < 1e-9, "secant {s} at {x0}");
    }
}

#[test]
fn the_memory_starts_on_the_most_level_plane() {
    use truetrack_core::preview::seed_plane;
    let g = Geometry::ORYX2;
    let (h, ax) = truetrack_core::KinematicModel::Exact.heights_and_x(&g, 0.0, 0.0, 0.0);
    // Level ground: the plane is the wheels themselves.
    assert_eq!(seed_plane(&ax, &h, g.track_m), h);
    // A uniform incline (any pitch and roll, rocker level): still coplanar,
    // so the memory starts with the incline, not with an obstacle.
    let (hi, axi) = truetrack_core::KinematicModel::Exact.heights_and_x(&g, 0.05, -0.12, 0.0);
    let p = seed_plane(&axi, &hi, g.track_m);
    for i in 0..4 {
        assert!((p[i] - hi[i]).abs() < 1e-12, "incline, wheel {i}");
    }
    // One wheel on a 4 cm block or in a 3 cm hole, the others level: the
    // plane through the three is level, and the odd wheel is off it by the
    // block's height.
    for (wheel, dz) in [(0, 0.04), (1, -0.03), (2, 0.05), (3, 0.04)] {
        let mut hb = h;
        hb[wheel] += dz;
        let p = seed_plane(&ax, &hb, g.track_m);
        for i in 0..4 {
            assert!(
                (p[i] - h[i]).abs() < 1e-9,
                "wheel {wheel} up {dz}: plane at {i} is {}",
                p[i]
            );
        }
    }
    // Below the threshold, the wheels are taken as they are.
    let mut hs = h;
    hs[0] += 0.5 * truetrack_core::preview::SEED_OBSTACLE_M;
    assert_eq!(seed_plane(&ax, &hs, g.track_m), hs);
}

#[test]
fn the_derivative_window_is_a_time_span() {
    use truetrack_core::derivative::Derivative;
    // y = 3 t, sampled at 20 and at 100 Hz: the same 0.2 s window (5 and 21
    // samples), the same lag, the exact rate.
    for (hz, samples) in [(20.0, 5.0), (100.0, 21.0)] {
        let mut d = Derivative::<1>::new(32, 0.2);
        let dt = 1.0 / hz;
        for k in 0..200 {
            let t = k as f64 * dt;
            d.push(t, &[3.0 * t]);
        }
        let s = d.slope().unwrap();
        assert!((s.rate[0] - 3.0).abs() < 1e-9, "{hz} Hz: {}", s.rate[0]);
        assert!((s.lag_s - 0.1).abs() < 1e-9, "{hz} Hz: lag {}", s.lag_s);
        // Σ(t - t̄)² of n evenly spaced samples over the span T.
        let n: f64 = samples;
        let want = n * (n * n - 1.0) / 12.0 * dt * dt;
        assert!((s.sxx - want).abs() < 1e-12, "{hz} Hz: {} samples", n);
    }
    // No span: a count of samples, whatever the rate (the paper's 2).
    let mut d = Derivative::<1>::new(2, 0.0);
    for k in 0..10 {
        d.push(k as f64 * 0.001, &[(k * k) as f64]);
    }
    let r = d.slope().unwrap().rate[0];
    assert!((r - 17_000.0).abs() < 1e-6, "{r}");
}

/// The sensors' zeros are taken off each sample: a controller told its
/// IMU reads 0.8° of roll and -0.5° of pitch on level ground, and its
/// encoder 0.7°, commands exactly what one with ideal sensors commands
/// from the corrected samples.
#[test]
fn sensor_zeros_are_taken_off_every_sample() {
    let mut told = ControllerConfig::truetrack();
    told.sensors.imu_roll_offset_deg = 0.8;
    told.sensors.imu_pitch_offset_deg = -0.5;
    told.sensors.rocker_zero_deg = 0.7;
    let mut a = Controller::new(told).unwrap();
    let mut b = Controller::new(ControllerConfig::truetrack()).unwrap();
    for k in 0..200i64 {
        let x = k as f64 * 0.05;
        let roll = 0.05 * x.sin();
        let pitch = 0.04 * (0.7 * x).cos();
        let rocker = 0.06 * (1.3 * x).sin();
        let s = |r: f64, p: f64, q: f64| Sample {
            utime: k * 50_000,
            roll: r,
            pitch: p,
            rocker: q,
            forward: 0.13,
            yaw_rate: 0.0,
            yaw: None,
        };
        let raw = s(
            roll + 0.8f64.to_radians(),
            pitch - 0.5f64.to_radians(),
            rocker + 0.7f64.to_radians(),
        );
        let oa = a.step(&raw).unwrap();
        let ob = b.step(&s(roll, pitch, rocker)).unwrap();
        for i in 0..4 {
            assert!(
                (oa.wheel_velocity[i] - ob.wheel_velocity[i]).abs() < 1e-9,
                "step {k} wheel {i}"
            );
        }
    }
}

/// The derivative's span is the gyro's while its rates come, and returns
/// to the configured span when they stop (with the adaptation off too).
#[test]
fn the_span_follows_the_gyro_in_and_out() {
    let mut cfg = ControllerConfig::truetrack();
    cfg.derivative.adaptive_span = false;
    cfg.derivative.window_s = 0.3;
    cfg.gyro.window_s = 0.1;
    let mut c = Controller::new(cfg).unwrap();
    let sample = |k: i64| Sample {
        utime: k * 50_000,
        roll: 0.0,
        pitch: 0.0,
        rocker: 0.0,
        forward: 0.13,
        yaw_rate: 0.0,
        yaw: None,
    };
    for k in 0..60 {
        let gyro = (20..40).contains(&k);
        if gyro {
            c.set_body_rates([0.0; 3]);
        }
        let o = c.step(&sample(k)).unwrap();
        let want = if gyro { 0.1 } else { 0.3 };
        assert_eq!(o.window_s, want, "step {k}");
        assert_eq!(o.flags & truetrack_core::flags::GYRO != 0, gyro, "step {k}");
    }
}

/// The new settings' bad values are refused at construction, each naming
/// its key.
#[test]
fn bad_noise_gyro_heading_and_sensor_settings_name_their_key() {
    type Spoil = fn(&mut ControllerConfig);
    let cases: [(&str, Spoil); 7] = [
        ("derivative.min_window_s", |c| {
            c.derivative.min_window_s = 0.6;
            c.derivative.max_window_s = 0.5;
        }),
        ("derivative.angle_noise_deg", |c| {
            c.derivative.angle_noise_deg = Some(f64::NAN)
        }),
        ("gyro.tau_s", |c| c.gyro.tau_s = 0.0),
        ("heading.kp", |c| c.heading.kp = -1.0),
        ("heading.max_rate", |c| c.heading.max_rate = 5.0),
        ("sensors.rocker_zero_deg", |c| {
            c.sensors.rocker_zero_deg = 30.0
        }),
        ("geometry.wheel_lateral_m", |c| {
            c.geometry.wheel_lateral_m = Some(-0.38)
        }),
    ];
    for (key, spoil) in cases {
        let mut c = ControllerConfig::truetrack();
        spoil(&mut c);
        let e = Controller::new(c).unwrap_err();
        assert_eq!(e.key, key, "{e}");
    }
}
