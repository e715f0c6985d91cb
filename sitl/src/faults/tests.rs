//! Tests of the fault injection: the grammar and its bounds, windows, and each layer's
//! realisation (sensor samples, disturbances, range rays, packet fates).

#![allow(clippy::panic)]

use super::*;
use crate::physics::{Physics, PhysicsConfig, RigidBodyState};
use crate::sensors::{SensorConfig, Sensors};
use firmware::hal::SensorFrame;
use firmware::planning::rays::{DEFAULT_MAX_RANGE_M, RAY_DIRECTIONS, RayExtent, ray_steps};
use firmware::planning::voxel::{Voxel, VoxelMap, VoxelState, WaterLevel};
use nalgebra::Vector3;

fn plan(items: &[&str]) -> FaultPlan {
    FaultPlan::parse(items).unwrap_or_else(|e| panic!("{e}"))
}

fn only(text: &str) -> ScheduledFault {
    ScheduledFault::parse(text).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn every_kind_parses_and_prints_back_the_same_fault() {
    let cases = [
        "imu-noise:3",
        "imu-bias:gx=0.01@2",
        "imu-bias:az=-0.5@1.5+2",
        "dropout:odometry@10+1.5",
        "stale:depth@3",
        "non-finite:all@1+0.1",
        "ray-miss:0.2",
        "ray-false-hit:0.05",
        "buoyancy:10",
        "buoyancy:-10",
        "rotor:2=0.3",
        "current:0.3,-0.1,0",
        "gust:2,0,0,0.5",
        "loss:0.2",
        "latency:50",
        "duplicate:0.1",
        "reorder:0.1",
        "corrupt:0.01@5+5",
    ];
    for text in cases {
        let fault = only(text);
        assert_eq!(only(&fault.to_string()), fault, "{text}");
    }
    let f = only("buoyancy:+10@5");
    assert_eq!(f.fault, Fault::Buoyancy { newtons: 10.0 });
    assert_eq!(
        f.window,
        Window {
            start_s: 5.0,
            duration_s: f64::INFINITY
        }
    );
    assert_eq!(
        only("gust:1,2,3").fault,
        Fault::Gust {
            velocity: [1.0, 2.0, 3.0],
            turbulence_std: 0.0
        }
    );
    let bias = only("imu-bias:ay=0.2").fault;
    let channel = ImuChannel {
        gyro: false,
        axis: 1,
    };
    assert_eq!(
        bias,
        Fault::ImuBias {
            channel,
            value: 0.2
        }
    );
    assert_eq!(only("loss:0.2").fault.layer(), FaultLayer::Link);
    assert_eq!(only("rotor:0=1").fault.layer(), FaultLayer::Physics);
}

#[test]
fn bad_faults_are_refused_with_one_line_naming_the_cause() {
    let cases = [
        ("", "unknown fault kind"),
        ("wobble:1", "unknown fault kind 'wobble'"),
        ("loss", "loss needs :P"),
        ("loss:1.5", "not in [0, 1]"),
        ("loss:-0.1", "not in [0, 1]"),
        ("loss:nan", "not a finite number"),
        ("latency:-5", "negative"),
        ("latency:20000", "exceeds"),
        ("rotor:4=0.5", "rotor index '4'"),
        ("rotor:1", "not INDEX=LOSS"),
        ("rotor:1=2", "not a fraction"),
        ("imu-bias:gw=1", "unknown IMU channel 'gw'"),
        ("imu-bias:gx=", "not CH=VALUE"),
        ("dropout:lidar", "unknown sensor 'lidar'"),
        ("current:1,2", "expected X,Y,Z"),
        ("gust:1,2,3,-1", "negative"),
        ("imu-noise:2@-1", "window start '-1' is negative"),
        ("imu-noise:2@1+0", "window duration is zero"),
        ("imu-noise:2@1+x", "window duration 'x'"),
        // Physical bounds (docs/reliability.md, "Bounds").
        ("buoyancy:1e300", "beyond +-37.9 N"),
        ("buoyancy:-38", "beyond +-37.9 N"),
        ("imu-noise:1001", "beyond +-1000.0"),
        ("imu-bias:gz=35", "gyro's full scale"),
        ("imu-bias:ax=-157", "accelerometer's full scale"),
        ("current:4,4,0", "current speed"),
        ("gust:0,0,33", "gust speed"),
        ("gust:1,0,0,11", "turbulence 11 is beyond"),
        ("loss:0.1@1e300", "window start 1e300 is beyond"),
        ("loss:0.1@1+86401", "window duration 86401 is beyond"),
    ];
    for (text, cause) in cases {
        let Err(e) = ScheduledFault::parse(text) else {
            panic!("'{text}' was accepted");
        };
        assert!(!e.contains('\n'), "{e}");
        assert!(e.starts_with(&format!("fault '{text}'")), "{e}");
        assert!(e.contains(cause), "'{text}': {e}");
    }
    let too_many: Vec<String> = (0..=MAX_FAULTS).map(|_| "loss:0.1".into()).collect();
    assert!(FaultPlan::parse(&too_many).is_err_and(|e| e.contains("more than 16")));
}

#[test]
fn faults_at_their_physical_bounds_are_accepted() {
    for text in [
        "buoyancy:-37.9",
        "buoyancy:37.9",
        "imu-noise:1000",
        "imu-bias:gx=34.9",
        "imu-bias:az=-156.9",
        "current:3,4,0",
        "gust:32.7,0,0,10",
        "loss:0.1@86400+86400",
    ] {
        assert!(ScheduledFault::parse(text).is_ok(), "{text}");
    }
}

#[test]
fn a_fault_file_skips_comments_and_names_the_bad_line() {
    let text = "# campaign faults\n\nbuoyancy:+10   # ArduSub's test value\nrotor:1=0.2@30\n";
    let p = FaultPlan::parse_file_text(text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(p.to_string(), "buoyancy:10 rotor:1=0.2@30");
    assert_eq!(p, plan(&["buoyancy:10", "rotor:1=0.2@30"]));
    let e = FaultPlan::parse_file_text("loss:0.1\n\nloss:2\n").err();
    assert!(e.is_some_and(|e| e.starts_with("line 3: fault 'loss:2'")));
    assert!(FaultPlan::parse_file_text("# nothing\n").is_ok_and(|p| p.is_empty()));
}

#[test]
fn windows_start_and_end_where_they_say() {
    let w = only("loss:1@1.5+0.5").window;
    assert!(!w.contains(1_499_999));
    assert!(w.contains(1_500_000));
    assert!(w.contains(1_999_999));
    assert!(!w.contains(2_000_000));
    assert!(Window::ALWAYS.contains(0) && Window::ALWAYS.contains(u64::MAX / 2));
}

/// A vehicle at rest in open air, rotors at hover.
fn hovering() -> Physics {
    let mut physics = Physics::new(PhysicsConfig::open_air());
    physics.set_state(RigidBodyState {
        rotor_speeds: [shared::rotor::RotorConstants::hover_speed(shared::Medium::Air); 4],
        ..RigidBodyState::default()
    });
    physics
}

fn frames(plan: &FaultPlan, seed: u64, ticks: u64) -> Vec<SensorFrame> {
    let physics = hovering();
    let mut sensors = Sensors::new(SensorConfig::ideal(), seed);
    let mut faults = plan.sensor_faults(seed);
    (0..ticks)
        .map(|k| {
            let mut frame = sensors.sample(&physics, k * 1000);
            faults.apply(&mut frame);
            frame
        })
        .collect()
}

#[test]
fn an_imu_bias_step_shifts_the_reading_by_the_bias_from_its_start() {
    let clean = frames(&FaultPlan::NONE, 1, 100);
    let biased = frames(
        &plan(&["imu-bias:az=0.5@0.05", "imu-bias:gy=0.02@0.05"]),
        1,
        100,
    );
    for (k, (c, b)) in clean.iter().zip(&biased).enumerate() {
        let (c, b) = (c.imu.unwrap_or_default(), b.imu.unwrap_or_default());
        let (accel_shift, gyro_shift) = if k >= 50 { (0.5, 0.02) } else { (0.0, 0.0) };
        assert!(
            (b.accel[2] - c.accel[2] - accel_shift).abs() < 1e-5,
            "tick {k}"
        );
        assert!(
            (b.gyro[1] - c.gyro[1] - gyro_shift).abs() < 1e-6,
            "tick {k}"
        );
        assert_eq!((b.accel[0], b.gyro[2]), (c.accel[0], c.gyro[2]));
    }
}

#[test]
fn imu_noise_adds_the_scaled_datasheet_noise() {
    let truth = frames(&FaultPlan::NONE, 2, 1)[0].imu.unwrap_or_default();
    let noisy = frames(&plan(&["imu-noise:3"]), 2, 20_000);
    let gyro: Vec<f64> = noisy
        .iter()
        .map(|f| f64::from(f.imu.unwrap_or_default().gyro[0] - truth.gyro[0]))
        .collect();
    let std = (gyro.iter().map(|g| g * g).sum::<f64>() / gyro.len() as f64).sqrt();
    let expected = 3.0 * SensorConfig::default().gyro_noise_std();
    assert!(
        (std - expected).abs() < 0.03 * expected,
        "{std} vs {expected}"
    );
}

#[test]
fn dropout_gives_no_samples_stale_repeats_and_non_finite_gives_nan() {
    // Odometry every 20 ms; the window 100..160 ms holds the samples at 100, 120, 140.
    let moving = |time_us: u64| {
        let mut physics = hovering();
        let mut state = *physics.state();
        state.position.x = time_us as f64 * 1e-6;
        physics.set_state(state);
        physics
    };
    let run = |faults: &[&str]| {
        let p = plan(faults);
        let mut sensors = Sensors::new(SensorConfig::ideal(), 3);
        let mut faults = p.sensor_faults(3);
        (0..300u64)
            .map(|k| {
                let mut frame = sensors.sample(&moving(k * 1000), k * 1000);
                faults.apply(&mut frame);
                frame
            })
            .collect::<Vec<_>>()
    };
    let inside = |f: &SensorFrame| (100_000..160_000).contains(&f.time_us);
    for f in run(&["dropout:odometry@0.1+0.06"]) {
        let due = f.time_us % 20_000 == 0;
        assert_eq!(f.odometry.is_some(), due && !inside(&f), "{}", f.time_us);
        assert!(f.imu.is_some());
    }
    for f in run(&["stale:odometry@0.1+0.06"])
        .iter()
        .filter(|f| f.odometry.is_some())
    {
        let x = f.odometry.unwrap_or_default().position[0];
        let expected = if inside(f) {
            0.08
        } else {
            f.time_us as f32 * 1e-6
        };
        assert!((x - expected).abs() < 1e-6, "{} {x}", f.time_us);
    }
    for f in run(&["non-finite:all@0.1+0.06"]) {
        let imu = f.imu.unwrap_or_default();
        assert_eq!(imu.gyro[0].is_nan(), inside(&f));
        if let Some(d) = f.depth {
            assert_eq!(d.is_nan(), inside(&f));
        }
    }
    // A dropout wins over stale data of the same sensor; stale data with nothing held
    // before the window is no data.
    let both = run(&["stale:imu@0.05", "dropout:imu@0.1+0.06"]);
    assert!(both.iter().all(|f| f.imu.is_some() != inside(f)));
    assert!(run(&["stale:battery"]).iter().all(|f| f.battery.is_none()));
}

#[test]
fn the_same_seed_realises_the_same_faults_and_another_seed_does_not() {
    let p = plan(&[
        "imu-noise:2",
        "gust:1,0,0,0.5",
        "ray-miss:0.5",
        "loss:0.3",
        "corrupt:0.3",
    ]);
    assert_eq!(frames(&p, 7, 200), frames(&p, 7, 200));
    assert_ne!(frames(&p, 7, 200), frames(&p, 8, 200));
    let winds = |seed| {
        let mut f = p.physical_faults(seed);
        (0..200)
            .map(|k| f.disturbance_at(k * 1000))
            .collect::<Vec<_>>()
    };
    assert_eq!(winds(7), winds(7));
    assert_ne!(winds(7), winds(8));
    let fates = |seed| {
        let f = p.link_faults(seed);
        (0..200)
            .map(|k| f.fate(&key(k * 1000, k)))
            .collect::<Vec<_>>()
    };
    assert_eq!(fates(7), fates(7));
    assert_ne!(fates(7), fates(8));
}

#[test]
fn physical_faults_set_the_disturbance_inside_their_windows() {
    let p = plan(&[
        "buoyancy:+10@1",
        "rotor:3=0.25",
        "rotor:3=0.2",
        "current:0.5,0,0.1@0+2",
        "gust:0,3,0",
    ]);
    let mut f = p.physical_faults(1);
    let early = f.disturbance_at(500_000);
    assert_eq!(early.buoyancy_error_n, 0.0);
    assert_eq!(early.rotor_effectiveness, [1.0, 1.0, 1.0, 0.75 * 0.8]);
    assert_eq!(early.water_velocity, Vector3::new(0.5, 0.0, 0.1));
    assert_eq!(early.air_velocity, Vector3::new(0.0, 3.0, 0.0));
    let late = f.disturbance_at(2_500_000);
    assert_eq!(late.buoyancy_error_n, 10.0);
    assert_eq!(late.water_velocity, Vector3::zeros());
}

#[test]
fn gust_turbulence_has_the_configured_spread_and_correlation_time() {
    let mut f = plan(&["gust:1,0,0,0.8"]).physical_faults(5);
    let dt_us = 50_000;
    let samples: Vec<f64> = (0..100_000u64)
        .map(|k| f.disturbance_at(k * dt_us).air_velocity.y)
        .collect();
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<f64>() / n;
    let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    assert!((var.sqrt() - 0.8).abs() < 0.04, "std {}", var.sqrt());
    // Lag-one autocorrelation of a Gauss-Markov process: exp(-dt / tau).
    let lag: f64 = samples
        .windows(2)
        .map(|w| (w[0] - mean) * (w[1] - mean))
        .sum::<f64>()
        / (n - 1.0)
        / var;
    let expected = (-(dt_us as f64) * 1e-6 / GUST_CORRELATION_TIME_S).exp();
    assert!((lag - expected).abs() < 0.01, "{lag} vs {expected}");
}

/// A room of free air voxels 9 x 9 x 9 with walls all around; the water far below.
fn room() -> VoxelMap {
    let mut m = VoxelMap::new([11, 11, 11], [0.0; 3], WaterLevel::below_layer(100))
        .unwrap_or_else(|e| panic!("{e:?}"));
    for i in 0..11 {
        for j in 0..11 {
            for k in 0..11 {
                if [i, j, k].iter().any(|&c| c == 0 || c == 10) {
                    m.set_state(Voxel::new(i, j, k), VoxelState::AssumedObstacle);
                }
            }
        }
    }
    m
}

#[test]
fn ray_faults_miss_hits_and_invent_obstacles_at_their_rate() {
    let truth = room();
    let centre = Voxel::new(5, 5, 5);
    // Range 2 m from the centre of a 9-voxel room: every ray is clear.
    let clear = crate::range_sensor::scan(&truth, centre, 2.0);
    assert!(clear.rays.iter().all(|r| !r.hit));
    let near = Voxel::new(1, 5, 5);
    let hits = crate::range_sensor::scan(&truth, near, DEFAULT_MAX_RANGE_M);
    let hit_count = hits.rays.iter().filter(|r| r.hit).count();
    assert!(hit_count >= 9, "{hit_count}");

    let mut misses = plan(&["ray-miss:1@1"]).range_faults(1);
    let mut scan = hits;
    misses.corrupt_scan(&mut scan, 0, DEFAULT_MAX_RANGE_M);
    assert_eq!(scan, hits, "before the window");
    misses.corrupt_scan(&mut scan, 1_000_000, DEFAULT_MAX_RANGE_M);
    for (reading, direction) in scan.rays.iter().zip(RAY_DIRECTIONS) {
        let max = RayExtent::Clear {
            last_group: ray_steps(direction, DEFAULT_MAX_RANGE_M),
        };
        assert_eq!(*reading, max.to_reading(direction));
    }

    let (mut invented, trials) = (0usize, 400);
    let mut false_hits = plan(&["ray-false-hit:0.25"]).range_faults(2);
    for _ in 0..trials {
        let mut scan = clear;
        false_hits.corrupt_scan(&mut scan, 0, 2.0);
        for (reading, original) in scan.rays.iter().zip(clear.rays) {
            if reading.hit {
                invented += 1;
                assert!(reading.distance < original.distance);
            }
        }
    }
    let rate = invented as f64 / (trials * clear.rays.len()) as f64;
    assert!((rate - 0.25).abs() < 0.02, "{rate}");

    let path = [centre, Voxel::new(6, 5, 5), Voxel::new(7, 5, 5)];
    let mut probe = plan(&["ray-false-hit:1", "ray-miss:1"]).range_faults(3);
    let invented = probe.corrupt_probe(None, &path, 0);
    assert!(invented.is_some_and(|v| v != centre && path.contains(&v)));
    assert_eq!(probe.corrupt_probe(Some(path[2]), &path, 0), None);
}

#[test]
fn packet_fates_follow_their_probabilities_and_latency() {
    let f = plan(&["loss:0.2", "duplicate:0.1", "latency:50@1", "corrupt:0.05"]).link_faults(9);
    assert!((f.max_latency_s() - 0.05).abs() < 1e-12);
    let n = 20_000;
    let fates: Vec<PacketFate> = (0..n).map(|k| f.fate(&key(k * 100, 1))).collect();
    let rate =
        |pick: fn(&PacketFate) -> bool| fates.iter().filter(|x| pick(x)).count() as f64 / n as f64;
    assert!((rate(|x| x.lost) - 0.2).abs() < 0.015);
    assert!((rate(|x| x.duplicated) - 0.1).abs() < 0.01);
    assert!((rate(|x| x.corruption.is_some()) - 0.05).abs() < 0.008);
    assert_eq!(rate(|x| x.reordered), 0.0);
    assert!(
        fates
            .iter()
            .all(|x| x.corruption.is_none_or(|(_, mask)| mask != 0))
    );
    // Latency only from 1 s on.
    assert_eq!(f.fate(&key(999_999, 0)).delay_s, 0.0);
    assert!((f.fate(&key(1_000_000, 0)).delay_s - 0.05).abs() < 1e-12);
}

/// The key of a packet going to the firmware at `time_us` with content hash `content`.
fn key(time_us: u64, content: u64) -> PacketKey {
    PacketKey {
        to_firmware: true,
        time_us,
        content,
        occurrence: 0,
    }
}

#[test]
fn a_packet_fate_depends_on_the_packet_not_on_how_many_went_before() {
    let f = plan(&["loss:0.3", "corrupt:0.2"]).link_faults(5);
    let alone: Vec<PacketFate> = (0..100).map(|k| f.fate(&key(k * 1000, k))).collect();
    // The same packets with a resend (another occurrence of the same content) after each.
    let mut with_resends = Vec::new();
    for k in 0..100 {
        with_resends.push(f.fate(&key(k * 1000, k)));
        let resend = PacketKey {
            occurrence: 1,
            ..key(k * 1000, k)
        };
        let _ = f.fate(&resend);
    }
    assert_eq!(alone, with_resends);
    // Direction, content and occurrence each give another draw.
    let base = key(5000, 7);
    let others = [
        PacketKey {
            to_firmware: false,
            ..base
        },
        PacketKey { content: 8, ..base },
        PacketKey {
            occurrence: 1,
            ..base
        },
    ];
    let lost = |k: &PacketKey| {
        (0..64)
            .map(|s| plan(&["loss:0.5"]).link_faults(s).fate(k).lost)
            .collect::<Vec<_>>()
    };
    for other in &others {
        assert_ne!(lost(&base), lost(other), "{other:?}");
    }
}
