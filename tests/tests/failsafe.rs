//! Issue 6: a failsafe in closed loop (firmware + sitl physics and sensor noise).

use firmware::commander::Command;
use firmware::failsafe::{Failsafe, ODOMETRY_TIMEOUT_US, RECOVERY_US};
use firmware::flight::FlightMode;
use firmware::hal::{MotorOutputs, SensorBus};
use firmware::math::tilt_angle;
use firmware::params::FlightParams;
use nalgebra::Vector3;
use shared::Medium;
use shared::rotor::RotorConstants;
use sitl::physics::{PhysicsConfig, RigidBodyState};
use sitl::sensors::SensorConfig;
use sitl::sim::{Pilot, SimConfig, Simulation};

/// One lockstep tick; the odometry sample is withheld when `drop_odometry`.
fn step(sim: &mut Simulation, drop_odometry: bool) {
    let mut frame = sim.hardware.read();
    if drop_odometry {
        frame.odometry = None;
    }
    let command = sim.firmware.step(&frame);
    sim.hardware.write(&command);
    sim.hardware.advance();
}

#[test]
fn an_odometry_dropout_mid_flight_holds_position_under_control_and_recovers() {
    let physics = PhysicsConfig::open_air();
    let config = SimConfig {
        physics,
        sensors: SensorConfig::default(),
        seed: 11,
        params: FlightParams::default(),
    };
    let start = Vector3::new(0.0, 0.0, -1.0);
    let initial = RigidBodyState {
        position: start,
        rotor_speeds: [RotorConstants::hover_speed(Medium::Air); 4],
        ..RigidBodyState::default()
    };
    let mut sim = Simulation::new(&config, initial).expect("simulation");
    for _ in 0..1000 {
        sim.step_clamped();
    }
    sim.arm().expect("arm");
    let goal = [4.0f32, 0.0, -1.0];
    sim.command(Command::FlyTo { target: goal }).expect("fly");
    // Cruising: 1.5 s into the leg, then the odometry goes silent for 3 s.
    for _ in 0..1500 {
        step(&mut sim, false);
    }
    let speed_at_drop = sim.hardware.physics.state().velocity.norm();
    assert!(speed_at_drop > 0.5, "under way: {speed_at_drop} m/s");
    let mut entered = None;
    let mut hold_truth = Vector3::zeros();
    let (mut worst_offset, mut worst_tilt) = (0.0f64, 0.0f32);
    for k in 0..3000u64 {
        step(&mut sim, true);
        let status = sim.firmware.status();
        let truth = sim.hardware.physics.state().position;
        if entered.is_none() && status.failsafe.contains(Failsafe::OdometryLost) {
            entered = Some(k);
            hold_truth = truth;
            assert_eq!(status.mode, FlightMode::Hold);
        }
        if entered.is_some() {
            worst_offset = worst_offset.max((truth - hold_truth).norm());
            worst_tilt = worst_tilt.max(tilt_angle(&status.estimate.attitude));
            assert!(sim.firmware.failsafe_holding());
        }
    }
    let entered_ms = entered.expect("odometry loss detected");
    assert!(
        entered_ms <= ODOMETRY_TIMEOUT_US / 1000 + 20,
        "held after {entered_ms} ms"
    );
    let state = sim.hardware.physics.state();
    let true_tilt = tilt_angle(&firmware::math::quat_from_wxyz(
        state.attitude.w as f32,
        state.attitude.i as f32,
        state.attitude.j as f32,
        state.attitude.k as f32,
    ));
    println!(
        "speed at drop {speed_at_drop:.2} m/s, hold after {entered_ms} ms, worst offset from the \
         hold entry {worst_offset:.3} m, worst estimated tilt {worst_tilt:.3} rad, final speed \
         {:.3} m/s, final true tilt {true_tilt:.3} rad",
        state.velocity.norm()
    );
    // Braking from cruise, then 2.5 s of dead reckoning on a noisy, biased IMU: the drift
    // grows slowly (an odometry-free hold can only be as good as the IMU).
    assert!(worst_offset < 0.6, "drifted {worst_offset} m");
    assert!(worst_tilt < 0.5, "tilt {worst_tilt} rad");
    assert!(state.velocity.norm() < 0.5, "drifting away");
    assert!(true_tilt < 0.1, "attitude out of control: {true_tilt}");
    // Odometry back: the estimate resets to it and the hold clears after the recovery time.
    for _ in 0..(RECOVERY_US / 1000 + 100) {
        step(&mut sim, false);
    }
    let status = sim.firmware.status();
    assert!(status.failsafe.is_empty(), "{:?}", status.failsafe);
    let truth = sim.hardware.physics.state().position;
    assert!(
        (status.estimate.position.cast::<f64>() - truth).norm() < 0.05,
        "estimate back on the odometry"
    );
    // The mission layer resumes: the leg to the goal is flown to its end.
    sim.command(Command::FlyTo { target: goal })
        .expect("accepted after recovery");
    for _ in 0..12_000 {
        step(&mut sim, false);
    }
    let end = sim.hardware.physics.state().position;
    let miss = (end - Vector3::new(4.0, 0.0, -1.0)).norm();
    println!("goal missed by {miss:.3} m after recovery");
    assert!(miss < 0.1, "{miss}");
}
