//! Tests of the failsafe monitor, the flight stack's hold and the autopilot's return.
//! Test code only: the parent declares this module under #[cfg(test)].

extern crate std;
use std::string::ToString;

use super::*;
use crate::autopilot::{Autopilot, NotReady, RangeSensors};
use crate::flight::{CommandError, FlightConfig, FlightMode, FlightStack};
use crate::hal::{BatterySample, ImuSample, OdometrySample, RANGE_RAYS, RangeScan, SensorFrame};
use crate::math::{Quat, Vec3, quat_from_wxyz};
use crate::mission::{Leg, Mission, MissionConfig};
use crate::outcome::{Container, Outcome};
use crate::params::FlightParams;
use crate::planning::graph::{BOARD_ROADMAP_NODES, BoardRoadmap, CostPolicy, VehicleMode};
use crate::planning::planner::Planner;
use crate::planning::supercover::Supercover;
use crate::planning::test_support::{LinearModel, map_with, scan_truth};
use crate::planning::voxel::{Occupancy, Voxel, VoxelMap};
use std::boxed::Box;
use std::vec::Vec;

const TICK_US: u64 = 1000;
const START: [f32; 3] = [0.0, 0.0, -1.0];

/// What a vehicle at rest at `position` senses at `time_us`: IMU every tick, odometry at
/// 50 Hz, battery at 100 Hz (22.2 V, 10 A) and, when given, a depth at 50 Hz.
fn resting(time_us: u64, position: [f32; 3], depth: Option<f32>) -> SensorFrame {
    let every = |period_us: u64| time_us.is_multiple_of(period_us);
    SensorFrame {
        time_us,
        imu: Some(ImuSample {
            gyro: [crate::hal::test_dither(0.0, time_us, 1000), 0.0, 0.0],
            accel: [0.0, 0.0, -9.81],
        }),
        depth: depth
            .filter(|_| every(20_000))
            .map(|d| crate::hal::test_dither(d, time_us, 20_000)),
        odometry: every(20_000).then_some(OdometrySample {
            position,
            velocity: [crate::hal::test_dither(0.0, time_us, 20_000), 0.0, 0.0],
        }),
        battery: every(10_000).then_some(BatterySample {
            voltage: 22.2,
            current: 10.0,
        }),
        range: None,
    }
}

/// A stack aligned at rest at `START` for 0.5 s and armed; returns it and the next time.
fn armed(config: FlightConfig, params: FlightParams, depth: Option<f32>) -> (FlightStack, u64) {
    let mut stack = FlightStack::new(config, params).unwrap();
    let mut t = 0;
    for _ in 0..500 {
        stack.step(&resting(t, START, depth));
        t += TICK_US;
    }
    stack.arm().unwrap();
    (stack, t)
}

fn finite_estimate(stack: &FlightStack) -> bool {
    let e = stack.status().estimate;
    estimate_sound(&e, None)
}

#[test]
fn implausible_samples_are_rejected_counted_and_not_fused() {
    let (mut stack, mut t) = armed(FlightConfig::default(), FlightParams::default(), None);
    let bad_imu = [
        ImuSample {
            gyro: [f32::NAN, 0.0, 0.0],
            accel: [0.0, 0.0, -9.81],
        },
        ImuSample {
            gyro: [0.0; 3],
            accel: [0.0, 0.0, -20.0 * 9.81],
        },
        ImuSample {
            gyro: [0.0, 40.0, 0.0],
            accel: [0.0, 0.0, -9.81],
        },
    ];
    let bad_odometry = [
        OdometrySample {
            position: [f32::INFINITY, 0.0, 0.0],
            velocity: [0.0; 3],
        },
        OdometrySample {
            position: [2.0e4, 0.0, 0.0],
            velocity: [0.0; 3],
        },
        OdometrySample {
            position: START,
            velocity: [0.0, 25.0, 0.0],
        },
    ];
    let bad_depth = [f32::NAN, -5.0, 1.0e4];
    let bad_battery = [
        BatterySample {
            voltage: f32::NAN,
            current: 1.0,
        },
        BatterySample {
            voltage: 22.0,
            current: 1.0e4,
        },
    ];
    let energy_before = stack.status().energy_consumed;
    for k in 0..3 {
        let mut frame = resting(t, START, None);
        frame.imu = bad_imu.get(k).copied();
        frame.odometry = bad_odometry.get(k).copied();
        frame.depth = bad_depth.get(k).copied();
        frame.battery = bad_battery.get(k).copied();
        stack.step(&frame);
        t += TICK_US;
        assert!(finite_estimate(&stack));
    }
    let counts = stack.failsafe().rejected();
    assert_eq!(
        counts,
        RejectionCounts {
            imu: 3,
            depth: 3,
            odometry: 3,
            battery: 2,
            range_rays: 0,
        }
    );
    assert!(stack.failsafe().active().contains(Failsafe::SampleRejected));
    assert!(!stack.failsafe().plausible(Sensor::Odometry));
    // Nothing of it reached the estimator or the energy count: still at rest at the start.
    let e = stack.status().estimate;
    assert!((e.position - Vec3::new(START[0], START[1], START[2])).norm() < 1e-3);
    // (The model IMU stood in for the last tick, `crate::flight::IMU_MODEL_AFTER_US`: a
    // millisecond of modelled acceleration.)
    assert!(e.velocity.norm() < 1e-2, "{:?}", e.velocity);
    assert!(stack.status().energy_consumed - energy_before < 1e-9);
    assert_eq!(stack.status().mode, FlightMode::Hold);
    // A rejected sample is reported, not flown around: the stack does not hold for it.
    assert!(!stack.failsafe_holding());
    // Clean data for the report window clears it.
    for _ in 0..(REJECTION_REPORT_US / TICK_US + 1) {
        stack.step(&resting(t, START, None));
        t += TICK_US;
    }
    assert!(stack.failsafe().active().is_empty());
    assert!(stack.failsafe().plausible(Sensor::Odometry));
}

#[test]
fn implausible_rays_are_removed_from_the_scan_and_counted() {
    let mut monitor = FailsafeMonitor::new();
    let mut scan = RangeScan::default();
    for (i, ray) in scan.rays.iter_mut().enumerate() {
        ray.distance = 0.25 * i as f32;
        ray.hit = i % 2 == 0;
    }
    let good = scan;
    let bad = [(0, f32::NAN), (3, -0.5), (7, f32::INFINITY), (9, 150.0)];
    for &(i, d) in &bad {
        scan.rays[i].distance = d;
    }
    let clean = monitor.screen_scan(&scan);
    assert_eq!(monitor.rejected().range_rays, bad.len() as u32);
    for i in 0..RANGE_RAYS {
        if bad.iter().any(|&(b, _)| b == i) {
            assert!(clean.rays[i].distance.is_nan() && !clean.rays[i].hit);
        } else {
            assert_eq!(clean.rays[i], good.rays[i]);
        }
    }
}

/// Flies toward a goal 4 m ahead and drops `drop` from the frames after 0.5 s; returns the
/// time the failsafe `kind` became active, with the stack and the next time.
fn drop_mid_flight(
    config: FlightConfig,
    depth: Option<f32>,
    drop: fn(&mut SensorFrame),
    kind: Failsafe,
) -> (FlightStack, u64, u64) {
    let (mut stack, mut t) = armed(config, FlightParams::default(), depth);
    stack.fly_to([4.0, 0.0, -1.0]).unwrap();
    for _ in 0..500 {
        stack.step(&resting(t, START, depth));
        t += TICK_US;
    }
    assert_eq!(stack.status().mode, FlightMode::Trajectory);
    let dropped_at = t;
    let entered = loop {
        let mut frame = resting(t, START, depth);
        drop(&mut frame);
        stack.step(&frame);
        t += TICK_US;
        if stack.failsafe().active().contains(kind) {
            break t - TICK_US;
        }
        assert!(t - dropped_at < 2_000_000, "{kind:?} never entered");
    };
    (stack, t, entered - dropped_at)
}

/// The hold of a failsafe: no trajectory, the setpoint fixed at rest, no new leg accepted.
fn assert_holds(stack: &mut FlightStack, frames: impl Iterator<Item = SensorFrame>) {
    let held = stack.status().setpoint;
    assert_eq!(stack.status().mode, FlightMode::Hold);
    assert!(stack.trajectory().is_none());
    assert_eq!(held.velocity, Vec3::zeros());
    for frame in frames {
        stack.step(&frame);
        assert_eq!(stack.status().setpoint.position, held.position);
        assert_eq!(stack.status().setpoint.velocity, Vec3::zeros());
    }
    assert_eq!(
        stack.fly_to([0.0, 0.0, -1.0]),
        Err(CommandError::FailsafeHold)
    );
}

#[test]
fn lost_odometry_holds_within_the_timeout_and_resumes_after_recovery() {
    let (mut stack, mut t, after) = drop_mid_flight(
        FlightConfig::default(),
        None,
        |f| f.odometry = None,
        Failsafe::OdometryLost,
    );
    // The last odometry sample came at most one period before the drop.
    assert!(
        (ODOMETRY_TIMEOUT_US - 20_000..=ODOMETRY_TIMEOUT_US + TICK_US).contains(&after),
        "{after}"
    );
    assert!(stack.failsafe_holding());
    let hold_h = stack.status().setpoint.position.z;
    assert!((hold_h - START[2]).abs() < 1e-3, "hovers at its height");
    let frames: Vec<SensorFrame> = (0..300)
        .map(|k| {
            let mut f = resting(t + k * TICK_US, START, None);
            f.odometry = None;
            f
        })
        .collect();
    t += 300 * TICK_US;
    assert_holds(&mut stack, frames.into_iter());
    // Odometry back: the hold stays until it has been fresh for RECOVERY_US.
    let back = t;
    while stack.failsafe().active().contains(Failsafe::OdometryLost) {
        stack.step(&resting(t, START, None));
        t += TICK_US;
        assert!(t - back < 2 * RECOVERY_US);
    }
    let recovered = t - back;
    assert!(
        (RECOVERY_US..=RECOVERY_US + 20_000 + TICK_US).contains(&recovered),
        "{recovered}"
    );
    assert!(!stack.failsafe_holding());
    assert!(finite_estimate(&stack));
    assert_eq!(stack.fly_to([1.0, 0.0, -1.0]), Ok(()));
    // The flight's record keeps the loss after it cleared.
    assert!(stack.failsafe().active().is_empty());
    assert_eq!(
        stack.failsafe().entered(),
        FailsafeSet::EMPTY.with(Failsafe::OdometryLost, true)
    );
}

#[test]
fn lost_depth_under_water_holds_depth() {
    let config = FlightConfig {
        water_level: -3.0,
        ..FlightConfig::default()
    };
    // 2 m under a surface at h = -3.
    let (mut stack, t, after) =
        drop_mid_flight(config, Some(2.0), |f| f.depth = None, Failsafe::DepthLost);
    assert!(
        (DEPTH_TIMEOUT_US - 20_000..=DEPTH_TIMEOUT_US + TICK_US).contains(&after),
        "{after}"
    );
    assert_eq!(stack.status().medium, Medium::Water);
    let held = stack.status().setpoint.position;
    assert!(
        (held.z - START[2]).abs() < 1e-3,
        "holds its depth, h = {}",
        held.z
    );
    let frames = (0..200).map(|k| {
        let mut f = resting(t + k * TICK_US, START, Some(2.0));
        f.depth = None;
        f
    });
    assert_holds(&mut stack, frames);
    // In air no depth is needed.
    let (mut dry, mut t) = armed(FlightConfig::default(), FlightParams::default(), None);
    for _ in 0..2000 {
        dry.step(&resting(t, START, None));
        t += TICK_US;
    }
    assert!(dry.failsafe().active().is_empty());
}

#[test]
fn lost_imu_is_an_emergency_hold() {
    let (stack, _, after) = drop_mid_flight(
        FlightConfig::default(),
        None,
        |f| f.imu = None,
        Failsafe::ImuLost,
    );
    assert!(
        (IMU_TIMEOUT_US..=IMU_TIMEOUT_US + TICK_US).contains(&after),
        "{after}"
    );
    assert!(stack.failsafe_holding());
    assert_eq!(stack.failsafe().active().alarm(), Some(Alarm::Emergency));
}

#[test]
fn without_the_imu_the_model_imu_brakes_the_last_rate() {
    // The IMU's last samples report a roll rate; then it goes silent. Rate feedback on the
    // frozen estimate would keep commanding a roll moment forever; the model IMU
    // (`crate::imu_model`) carries the rate on and the rate loop brakes it: the commanded
    // roll moment opposes the roll, and the modelled rate dies out.
    let (mut stack, mut t) = armed(FlightConfig::default(), FlightParams::default(), None);
    let rolling = |t: u64| {
        let mut f = resting(t, START, None);
        f.imu = Some(ImuSample {
            gyro: [0.5, 0.0, 0.0],
            accel: [0.0, 0.0, -9.81],
        });
        f
    };
    for _ in 0..20 {
        stack.step(&rolling(t));
        t += TICK_US;
    }
    let roll_moment = |stack: &FlightStack| {
        let thrust = stack.status().mixer.rotor_thrust;
        crate::control::mixer::Mixer::new(stack.model()).control_from_thrusts(&thrust)[1]
    };
    assert!(
        roll_moment(&stack) < -0.01,
        "the rate loop acts on the roll"
    );
    let mut blind = |stack: &mut FlightStack, ticks: u32| {
        for _ in 0..ticks {
            let mut f = resting(t, START, None);
            f.imu = None;
            stack.step(&f);
            t += TICK_US;
        }
    };
    blind(&mut stack, 10);
    let early = stack.status().estimate.body_rates.x;
    assert!(early > 0.1 && early < 0.5, "{early}");
    assert!(roll_moment(&stack) < 0.0, "the roll is braked");
    blind(&mut stack, 500);
    assert!(stack.failsafe().active().contains(Failsafe::ImuLost));
    let late = stack.status().estimate.body_rates.x;
    assert!(late.abs() < 0.05, "{late}");
    assert!(roll_moment(&stack).abs() < 0.05, "{}", roll_moment(&stack));
}

#[test]
fn repeated_samples_are_dropped_as_stale_in_flight_only() {
    // `frozen` repeats its samples bit for bit, as a frozen sensor does. On the stand
    // (disarmed) they are not checked; armed, the IMU's repeats beyond `IMU_STALE_REPEATS`
    // are dropped and the IMU is lost after its timeout, the odometry's likewise.
    let frozen = |t: u64| {
        let mut frame = resting(t, START, None);
        if let Some(imu) = frame.imu.as_mut() {
            imu.gyro = [0.0; 3];
        }
        if let Some(odometry) = frame.odometry.as_mut() {
            odometry.velocity = [0.0; 3];
        }
        frame
    };
    let mut stack = FlightStack::new(FlightConfig::default(), FlightParams::default()).unwrap();
    let mut t = 0;
    for _ in 0..500 {
        stack.step(&frozen(t));
        t += TICK_US;
    }
    stack.arm().unwrap();
    assert_eq!(stack.failsafe().stale(), StaleCounts::default());
    assert!(stack.failsafe().active().is_empty());
    let mut ticks = 0u64;
    while !stack.failsafe().active().contains(Failsafe::ImuLost) {
        stack.step(&frozen(t));
        t += TICK_US;
        ticks += 1;
        assert!(ticks < 100, "{:?}", stack.failsafe().stale());
    }
    // The first armed sample starts the count; its first IMU_STALE_REPEATS repeats are
    // taken, the later ones dropped.
    assert_eq!(
        ticks,
        u64::from(IMU_STALE_REPEATS) + 1 + IMU_TIMEOUT_US / TICK_US
    );
    assert!(stack.failsafe_holding());
    for _ in 0..500 {
        stack.step(&frozen(t));
        t += TICK_US;
    }
    let stale = stack.failsafe().stale();
    assert!(stale.imu > 500 && stale.odometry > 20, "{stale:?}");
    assert!(stack.failsafe().active().contains(Failsafe::OdometryLost));
    // Samples that change, however little, are never stale.
    let (mut stack, mut t) = armed(FlightConfig::default(), FlightParams::default(), None);
    for k in 0..2000u32 {
        let mut frame = resting(t, START, None);
        let wiggle = f32::from_bits(0x3000_0000 + k % 3);
        if let Some(imu) = frame.imu.as_mut() {
            imu.gyro[0] = wiggle;
        }
        if let Some(odometry) = frame.odometry.as_mut() {
            odometry.velocity[0] = wiggle;
        }
        stack.step(&frame);
        t += TICK_US;
    }
    assert_eq!(stack.failsafe().stale(), StaleCounts::default());
    assert!(!stack.failsafe().active().contains(Failsafe::ImuLost));
}

#[test]
fn odometry_diverging_from_the_imu_is_detected_and_reset() {
    let (mut stack, mut t) = armed(FlightConfig::default(), FlightParams::default(), None);
    // The IMU says at rest; the odometry suddenly says 3 m further on.
    let away = [START[0] + 3.0, START[1], START[2]];
    let mut samples = 0;
    while !stack
        .failsafe()
        .active()
        .contains(Failsafe::EstimatorDiverged)
    {
        let frame = resting(t, away, None);
        samples += u32::from(frame.odometry.is_some());
        stack.step(&frame);
        t += TICK_US;
        assert!(samples <= GATED_SAMPLES_TO_DIVERGE, "not detected");
        if samples < GATED_SAMPLES_TO_DIVERGE {
            // Gated out: the estimate did not jump.
            let e = stack.status().estimate.position;
            assert!((e.x - START[0]).abs() < 1e-3, "{e:?}");
        }
    }
    assert_eq!(samples, GATED_SAMPLES_TO_DIVERGE);
    assert_eq!(
        stack.failsafe().rejected().odometry,
        GATED_SAMPLES_TO_DIVERGE
    );
    assert!(stack.failsafe_holding());
    assert_eq!(stack.failsafe().active().alarm(), Some(Alarm::Emergency));
    // Odometry is the only absolute source: the estimate was reset to it.
    let e = stack.status().estimate.position;
    assert!((e.x - away[0]).abs() < 1e-3, "{e:?}");
    // Consistent again for RECOVERY_US: cleared.
    for _ in 0..(RECOVERY_US / TICK_US + 1) {
        stack.step(&resting(t, away, None));
        t += TICK_US;
    }
    assert!(stack.failsafe().active().is_empty());
    assert!(!stack.failsafe_holding());
}

#[test]
fn every_failsafe_has_its_bit_and_its_own_statustexts() {
    for (bit, kind) in Failsafe::ALL.into_iter().enumerate() {
        assert_eq!(kind as usize, bit);
        for text in [kind.entry_text(), kind.exit_text()] {
            // STATUSTEXT carries 50 characters.
            assert!(text.len() <= 50, "{text}");
            let same = Failsafe::ALL
                .iter()
                .filter(|k| k.entry_text() == text || k.exit_text() == text)
                .count();
            assert_eq!(same, 1, "{text}");
        }
    }
    assert_eq!(
        crate::link::telemetry::failsafe_severity(Failsafe::ImuInconsistent),
        crate::link::telemetry::failsafe_severity(Failsafe::OdometryLost)
    );
}

/// A resting frame whose gyro reads `bias` rad/s.
fn biased(time_us: u64, bias: [f32; 3]) -> SensorFrame {
    let mut frame = resting(time_us, START, None);
    if let Some(imu) = &mut frame.imu {
        // (The dither keeps the frames from being stale when the x bias is 0.)
        imu.gyro = [bias[0] + imu.gyro[0], bias[1], bias[2]];
    }
    frame
}

#[test]
fn a_gyro_bias_step_is_an_inconsistent_imu_held_until_the_bias_is_re_learnt() {
    let (mut stack, mut t) = armed(FlightConfig::default(), FlightParams::default(), None);
    let bias = [0.0, 0.05, 0.0];
    let step_us = t;
    while !stack
        .failsafe()
        .active()
        .contains(Failsafe::ImuInconsistent)
    {
        stack.step(&biased(t, bias));
        t += TICK_US;
        assert!(t - step_us < 5_000_000, "not detected");
    }
    assert_eq!(stack.failsafe().active().iter().count(), 1);
    assert_eq!(
        Failsafe::ImuInconsistent.reaction(&FailsafeParams::default()),
        Reaction::Hold
    );
    assert!(stack.failsafe_holding());
    assert_eq!(stack.failsafe().active().alarm(), Some(Alarm::Critical));
    assert_eq!(
        stack.fly_to([1.0, 0.0, -1.0]),
        Err(CommandError::FailsafeHold)
    );
    let detected_us = t;
    while stack
        .failsafe()
        .active()
        .contains(Failsafe::ImuInconsistent)
    {
        stack.step(&biased(t, bias));
        t += TICK_US;
        assert!(t - detected_us < 15_000_000, "not cleared");
    }
    assert!(!stack.failsafe_holding());
    let learnt = stack.status().estimate.gyro_bias;
    assert!((learnt.y - bias[1]).abs() < 0.01, "{learnt:?}");
    assert!(stack.fly_to([1.0, 0.0, -1.0]).is_ok());
}

#[test]
fn divergence_restores_the_gyro_bias_from_before_the_fault() {
    let (mut stack, mut t) = armed(FlightConfig::default(), FlightParams::default(), None);
    // Two seconds trusted at rest: the snapshots hold the good (zero) bias.
    for _ in 0..2000 {
        stack.step(&resting(t, START, None));
        t += TICK_US;
    }
    let good = stack.status().estimate.gyro_bias;
    // A faulty gyro teaches the estimator a wrong bias for 0.4 s, then the odometry jumps
    // and the gate declares divergence.
    for _ in 0..400 {
        stack.step(&biased(t, [0.0, 0.5, 0.0]));
        t += TICK_US;
    }
    let wrong = stack.status().estimate.gyro_bias;
    assert!((wrong - good).norm() > 1e-3, "{wrong:?}");
    let away = [START[0] + 3.0, START[1], START[2]];
    while !stack
        .failsafe()
        .active()
        .contains(Failsafe::EstimatorDiverged)
    {
        stack.step(&resting(t, away, None));
        t += TICK_US;
        assert!(t < 10_000_000, "not diverged");
    }
    let restored = stack.status().estimate.gyro_bias;
    assert!((restored - good).norm() < 1e-4, "{restored:?} {good:?}");
}

#[test]
fn unsound_estimates_are_diverged() {
    let mut e = FlightStack::new(FlightConfig::default(), FlightParams::default())
        .unwrap()
        .status()
        .estimate;
    assert!(estimate_sound(&e, Some(0.1)));
    assert!(!estimate_sound(&e, Some(POSITION_SIGMA_LIMIT_M * 1.01)));
    assert!(!estimate_sound(&e, Some(f32::NAN)));
    // A quaternion off the unit sphere (the constructor normalises; build it unchecked).
    e.attitude = Quat::new_unchecked(nalgebra::Quaternion::new(1.01, 0.0, 0.0, 0.0));
    assert!(!estimate_sound(&e, None));
    e.attitude = quat_from_wxyz(1.0, 0.0, 0.0, 0.0);
    e.velocity.y = f32::NAN;
    assert!(!estimate_sound(&e, None));
    let mut monitor = FailsafeMonitor::new();
    let params = FailsafeParams::default();
    let inputs = MonitorInputs {
        medium: Medium::Air,
        estimate: &e,
        position_sigma_m: Some(0.1),
        energy_consumed_j: 0.0,
        imu_inconsistent: false,
        params: &params,
    };
    assert!(
        monitor
            .update(&inputs)
            .contains(Failsafe::EstimatorDiverged)
    );
}

#[test]
fn the_estimate_of_a_long_odometry_loss_becomes_too_uncertain() {
    let (mut stack, mut t) = armed(FlightConfig::default(), FlightParams::default(), None);
    let lost_at = t;
    while !stack
        .failsafe()
        .active()
        .contains(Failsafe::EstimatorDiverged)
    {
        let mut f = resting(t, START, None);
        f.odometry = None;
        stack.step(&f);
        t += TICK_US;
        assert!(t - lost_at < 90_000_000, "never too uncertain");
    }
    // The filter's process noise adds (q dt)^2 to the velocity variance each step: a velocity
    // random walk, sigma_p = q sqrt(dt t^3 / 3), which reaches the limit at this time.
    let q = FlightConfig::default().estimator.process_acceleration;
    let dt = TICK_US as f32 * 1e-6;
    let expected =
        libm::cbrtf(3.0 * POSITION_SIGMA_LIMIT_M * POSITION_SIGMA_LIMIT_M / (q * q * dt));
    let took = (t - lost_at) as f32 * 1e-6;
    assert!(
        (took - expected).abs() < 0.1 * expected,
        "{took} vs {expected}"
    );
}

#[test]
fn energy_reserve_is_the_rule_of_thirds_and_latches() {
    let defaults = FailsafeParams::default();
    assert!((defaults.turn_around_energy_j() - 1.2e6 / 3.0).abs() < 1.0);
    let params = FlightParams {
        failsafe: FailsafeParams {
            battery_energy_j: 2000.0,
            energy_reserve: 0.5,
            ..FailsafeParams::default()
        },
        ..FlightParams::default()
    };
    // 222 W drawn: the turn at 500 J comes after 500 / 222 s.
    let turn_s = 500.0 / (22.2 * 10.0);
    let (mut stack, mut t) = armed(FlightConfig::default(), params, None);
    let mut entered = None;
    for _ in 0..3000 {
        stack.step(&resting(t, START, None));
        t += TICK_US;
        if entered.is_none() && stack.failsafe().active().contains(Failsafe::EnergyReserve) {
            entered = Some(t as f32 * 1e-6);
        }
    }
    // The power monitor integrates from its first sample (t = 0).
    let entered = entered.unwrap();
    assert!((entered - turn_s).abs() < 0.02, "{entered} vs {turn_s}");
    assert!(stack.failsafe().active().contains(Failsafe::EnergyReserve));
    assert_eq!(
        stack.failsafe().active().reaction(&params.failsafe),
        Reaction::ReturnToStart
    );
    assert!(!stack.failsafe_holding(), "a return, not a hold");
}

#[test]
fn gcs_loss_follows_the_parameter() {
    let params = FailsafeParams::default();
    assert!(
        !gcs_lost(None, 1_000_000_000, &params),
        "never heard: no link"
    );
    assert!(!gcs_lost(Some(1_000_000), 6_000_000, &params));
    assert!(gcs_lost(Some(1_000_000), 6_000_001, &params));
    let lost = FailsafeSet::EMPTY.with(Failsafe::GcsLost, true);
    assert_eq!(lost.reaction(&params), Reaction::Continue);
    for (action, reaction) in [
        (GcsLossAction::Hold, Reaction::Hold),
        (GcsLossAction::ReturnToStart, Reaction::ReturnToStart),
    ] {
        let p = FailsafeParams {
            gcs_action: action,
            ..params
        };
        assert_eq!(lost.reaction(&p), reaction);
    }
    // A hold beats a return.
    let both = lost.with(Failsafe::EnergyReserve, true);
    let hold = FailsafeParams {
        gcs_action: GcsLossAction::Hold,
        ..params
    };
    assert_eq!(both.reaction(&hold), Reaction::Hold);
    // Only the link and mission conditions can be reported from outside.
    let mut monitor = FailsafeMonitor::new();
    monitor.report(Failsafe::OdometryLost, true);
    assert!(monitor.active().is_empty());
    monitor.report(Failsafe::GcsLost, true);
    assert_eq!(monitor.active(), lost);
    // Cleared, it stays in the record of entered failsafes.
    monitor.report(Failsafe::GcsLost, false);
    assert!(monitor.active().is_empty());
    assert_eq!(monitor.entered(), lost);
}

/// The range sensors of a truth map (the simulator's caster stand-in).
struct Truth<'a> {
    map: &'a VoxelMap,
}

impl RangeSensors for Truth<'_> {
    fn sweep(&mut self, at: Voxel) -> Result<RangeScan, NotReady> {
        Ok(scan_truth(
            self.map,
            at,
            MissionConfig::default().sensor_range_m,
        ))
    }

    fn probe(&mut self, from: Voxel, to: Voxel) -> Result<Option<Voxel>, NotReady> {
        Ok(Supercover::new(from, to)
            .map(|c| c.voxel)
            .find(|&v| self.map.is_obstacle(v)))
    }
}

/// Truth: a wall at `i = wall` over the whole map.
fn walled(dims: [u32; 3], wall: i32) -> VoxelMap {
    let mut rock = Vec::new();
    for k in 0..dims[2] as i32 {
        for j in 0..dims[1] as i32 {
            rock.push(Voxel::new(wall, j, k));
        }
    }
    map_with(dims, 0, &rock)
}

/// An autopilot at rest at the start voxel's centre (the resting frames never move it: legs
/// end on time), armed and started.
fn autopilot(
    roadmap: Box<BoardRoadmap>,
    map: VoxelMap,
    start: Voxel,
    goal: Voxel,
    params: FlightParams,
    truth: &mut Truth<'_>,
) -> (Box<Autopilot<LinearModel>>, [f32; 3]) {
    let here = map.voxel_centre_m(start);
    let planner = Planner::new(map, *roadmap, LinearModel, 1);
    let mission = Mission::new(planner, start, goal, MissionConfig::default()).unwrap();
    let flight = FlightStack::new(FlightConfig::default(), params).unwrap();
    let mut pilot = Box::new(Autopilot::new(flight, mission, LinearModel));
    for k in 0..500 {
        pilot.step(&resting(k * TICK_US, here, None), truth);
    }
    pilot.flight_mut().arm().unwrap();
    pilot.start(truth);
    (pilot, here)
}

/// Runs until the mission ends; returns the outcome and the mission legs seen.
fn fly_out(
    pilot: &mut Autopilot<LinearModel>,
    here: [f32; 3],
    truth: &mut Truth<'_>,
) -> (Outcome, Vec<Leg>) {
    let mut legs = Vec::new();
    for k in 500..400_000u64 {
        pilot.step(&resting(k * TICK_US, here, None), truth);
        let leg = pilot.mission().leg();
        if legs.last() != Some(&leg) {
            legs.push(leg);
        }
        if let Some(outcome) = pilot.outcome() {
            return (outcome, legs);
        }
    }
    panic!("mission does not end");
}

fn open_roadmap(map: &VoxelMap) -> Box<BoardRoadmap> {
    let mut roadmap = Box::new(BoardRoadmap::new(
        map,
        1.5,
        VehicleMode::AirOnly,
        CostPolicy::Modified,
        &LinearModel,
    ));
    for index in 0..map.voxel_count() {
        let v = map.voxel_at_index(index).unwrap();
        roadmap.insert_node(map, &LinearModel, v).unwrap();
    }
    roadmap
}

#[test]
fn energy_reserve_turns_the_mission_back_to_the_start() {
    let dims = [40, 3, 1];
    let truth_map = map_with(dims, 0, &[]);
    let mut truth = Truth { map: &truth_map };
    let params = FlightParams {
        failsafe: FailsafeParams {
            battery_energy_j: 3000.0,
            energy_reserve: 0.0,
            ..FailsafeParams::default()
        },
        ..FlightParams::default()
    };
    let (start, goal) = (Voxel::new(0, 1, 0), Voxel::new(39, 1, 0));
    let map = truth_map.clone();
    let (mut pilot, here) = autopilot(open_roadmap(&map), map, start, goal, params, &mut truth);
    let (outcome, legs) = fly_out(&mut pilot, here, &mut truth);
    // 1500 J at 222 W is 6.8 s: far short of the 39 m to the goal at 1 m/s.
    assert!(
        pilot
            .flight()
            .failsafe()
            .active()
            .contains(Failsafe::EnergyReserve)
    );
    assert_eq!(pilot.turned_back_by(), Some(Failsafe::EnergyReserve));
    assert_eq!(legs, [Leg::Outbound, Leg::Returning]);
    assert_eq!(
        outcome,
        Outcome::Failsafe {
            failsafe: Failsafe::EnergyReserve,
            at_start: true
        }
    );
    assert_eq!(outcome.to_string(), "energy reserve (returned to start)");
    assert_eq!(pilot.mission().current().voxel, start);
    assert!(
        pilot.mission().stats().nodes_visited > 2,
        "it flew out first"
    );
}

#[test]
fn no_path_is_reported_as_the_planner_failsafe() {
    let dims = [12, 5, 1];
    let truth_map = walled(dims, 7);
    let mut truth = Truth { map: &truth_map };
    let map = map_with(dims, 0, &[]);
    let (start, goal) = (Voxel::new(1, 2, 0), Voxel::new(11, 2, 0));
    let (mut pilot, here) = autopilot(
        open_roadmap(&map),
        map,
        start,
        goal,
        FlightParams::default(),
        &mut truth,
    );
    let (outcome, legs) = fly_out(&mut pilot, here, &mut truth);
    assert_eq!(outcome, Outcome::NoPath { at_start: true });
    assert_eq!(outcome.to_string(), "no path (returned to start)");
    assert_eq!(legs, [Leg::Outbound, Leg::Returning]);
    assert_eq!(pilot.turned_back_by(), Some(Failsafe::PlannerNoPath));
    assert!(
        pilot
            .flight()
            .failsafe()
            .active()
            .contains(Failsafe::PlannerNoPath)
    );
}

#[test]
fn a_full_planner_turns_the_mission_back_and_reports_capacity_not_no_path() {
    // Behind a wall at i = 8 the roadmap is full (the mission test of the capacity failure).
    let dims = [64, 32, 1];
    let truth_map = walled(dims, 8);
    let mut truth = Truth { map: &truth_map };
    let map = map_with(dims, 0, &[]);
    let mut roadmap = Box::new(BoardRoadmap::new(
        &map,
        1.5,
        VehicleMode::AirOnly,
        CostPolicy::Modified,
        &LinearModel,
    ));
    let mut index = 0;
    while roadmap.node_count() < BOARD_ROADMAP_NODES - 2 {
        let v = map.voxel_at_index(index).unwrap();
        if v.i > 9 {
            roadmap.insert_node(&map, &LinearModel, v).unwrap();
        }
        index += 1;
    }
    let (start, goal) = (Voxel::new(1, 16, 0), Voxel::new(60, 16, 0));
    let (mut pilot, here) = autopilot(
        roadmap,
        map,
        start,
        goal,
        FlightParams::default(),
        &mut truth,
    );
    let (outcome, legs) = fly_out(&mut pilot, here, &mut truth);
    assert_eq!(pilot.turned_back_by(), Some(Failsafe::PlannerFull));
    assert!(
        pilot
            .flight()
            .failsafe()
            .active()
            .contains(Failsafe::PlannerFull)
    );
    assert_eq!(legs, [Leg::Outbound, Leg::Returning]);
    // Back at the start, the outcome names the full container: a full roadmap is not "no
    // path".
    assert_eq!(
        outcome,
        Outcome::Capacity {
            container: Container::Nodes,
            at_start: true
        }
    );
    assert_eq!(
        outcome.to_string(),
        "capacity: roadmap nodes (returned to start)"
    );
}
