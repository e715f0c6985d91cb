//! Issue 13, item 6: sensor loss in closed loop (the firmware's flight stack against sitl
//! physics and noisy sensors). Which IMU dropouts the vehicle survives, per medium, flying a
//! leg through a cave's corridor of free voxels (docs/reliability.md "Sensor loss").

mod common;

use firmware::commander::Command;
use firmware::failsafe::{Failsafe, FailsafeSet};
use firmware::params::FlightParams;
use nalgebra::Vector3;
use sitl::maneuver::{World, tilt_deg};
use sitl::sim::Pilot;

/// Seed of the sensor noise and of the fault realisations.
const SEED: u64 = 11;
/// The fault window opens half a second into the leg, under way at about 1 m/s and tilted
/// into it.
const FAULT_START_S: f64 = 2.5;
/// The leg starts at this time (1 s on the stand, 1 s of hover).
const LEG_START_S: f64 = 2.0;
/// Half the width of a cave corridor one voxel wide, m: a leg runs through the centres of
/// free voxels, and the vehicle's centre hits rock 0.25 m into the next voxel
/// (`sitl::mission::COLLISION_DEPTH_M`), 0.75 m from the leg.
const CORRIDOR_HALF_WIDTH_M: f64 =
    0.5 * firmware::planning::voxel::VOXEL_SIZE_M as f64 + sitl::mission::COLLISION_DEPTH_M;
/// Time after the fault window closed that the flight goes on (recovery and the re-flown
/// leg), s.
const AFTER_S: f64 = 15.0;

const AIR_FROM: [f64; 3] = [0.0, 0.0, -1.0];
const AIR_TO: [f64; 3] = [2.0, 0.0, -1.0];
const WATER_FROM: [f64; 3] = [0.0, 0.0, 1.0];
const WATER_TO: [f64; 3] = [2.0, 0.0, 1.0];
/// The water surface of the water flights, h in m.
const WATER_SURFACE_H: f64 = 0.0;

/// What a flight through a sensor loss showed.
#[derive(Debug, Default, Clone, Copy)]
struct Flight {
    /// Largest distance of the true position from the leg's segment, m.
    max_off_corridor_m: f64,
    /// Largest true tilt after the fault window opened, deg.
    max_tilt_deg: f64,
    /// Largest true speed during the window and after it, m/s.
    max_speed: f64,
    /// True position at the end, m.
    final_position: [f64; 3],
    /// Every failsafe entered.
    entered: FailsafeSet,
    /// Failsafes active at the end.
    active_at_end: FailsafeSet,
    /// True speed on the last tick the dead-reckoning stop had an axis open, m/s.
    last_stopped_speed: Option<f64>,
}

impl Flight {
    fn survived(&self) -> bool {
        self.max_off_corridor_m < CORRIDOR_HALF_WIDTH_M && self.max_tilt_deg < 60.0
    }
}

fn distance_to_segment(p: &Vector3<f64>, a: [f64; 3], b: [f64; 3]) -> f64 {
    let (a, b) = (Vector3::from(a), Vector3::from(b));
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// A leg from `from` to `to` in `world`, the fault in force; re-flown whenever the
/// failsafes have cleared, as the mission layer re-plans.
fn fly(world: World, from: [f64; 3], to: [f64; 3], faults: &[&str], window_end_s: f64) -> Flight {
    let mut sim = common::armed(world, from, faults, FlightParams::default(), SEED);
    let goal = to.map(|c| c as f32);
    let mut flight = Flight::default();
    let mut commanded = false;
    let mut was_active = false;
    let end = window_end_s + AFTER_S;
    while sim.time() < end {
        if !commanded && sim.time() >= LEG_START_S {
            sim.command(Command::FlyTo { target: goal }).unwrap();
            commanded = true;
        }
        sim.step();
        let status = sim.firmware.status();
        let state = *sim.hardware.physics.state();
        flight.entered = flight.entered.union(status.failsafe);
        if commanded && was_active && status.failsafe.is_empty() {
            sim.command(Command::FlyTo { target: goal }).unwrap();
        }
        was_active = !status.failsafe.is_empty();
        flight.max_off_corridor_m =
            flight
                .max_off_corridor_m
                .max(distance_to_segment(&state.position, from, to));
        if sim.time() >= FAULT_START_S {
            flight.max_tilt_deg = flight.max_tilt_deg.max(tilt_deg(&state));
            flight.max_speed = flight.max_speed.max(state.velocity.norm());
        }
        if sim.firmware.dead_reckoning_open_axes().contains(&true) {
            flight.last_stopped_speed = Some(state.velocity.norm());
        }
        flight.active_at_end = status.failsafe;
        flight.final_position = state.position.into();
    }
    flight
}

/// The leg through a dropout of the IMU for `seconds` from [`FAULT_START_S`].
fn imu_dropout(world: World, seconds: f64) -> Flight {
    dropout(world, "imu", seconds)
}

/// The leg through a dropout of `sensor` (a `dropout:` fault's sensor) for `seconds` from
/// [`FAULT_START_S`].
fn dropout(world: World, sensor: &str, seconds: f64) -> Flight {
    let fault = format!("dropout:{sensor}@{FAULT_START_S}+{seconds}");
    let (from, to) = match world {
        World::OpenAir => (AIR_FROM, AIR_TO),
        _ => (WATER_FROM, WATER_TO),
    };
    let f = fly(world, from, to, &[&fault], FAULT_START_S + seconds);
    eprintln!("{world:?} {fault}: {f:?} survived {}", f.survived());
    f
}

#[test]
#[ignore = "measurement: cargo test --release -p sitl --test sensor_loss -- --ignored --nocapture"]
fn measure_imu_dropouts() {
    for seconds in [0.2, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 12.0, 15.0] {
        imu_dropout(World::OpenAir, seconds);
        imu_dropout(World::Surface(WATER_SURFACE_H), seconds);
    }
}

/// The leg through an IMU dropout of `seconds` from [`FAULT_START_S`] with rotor 2 weak
/// (`loss` of its thrust) from the start.
fn imu_dropout_with_a_weak_rotor(world: World, seconds: f64, loss: f64) -> Flight {
    let faults = [
        format!("dropout:imu@{FAULT_START_S}+{seconds}"),
        format!("rotor:2={loss}"),
    ];
    let (from, to) = match world {
        World::OpenAir => (AIR_FROM, AIR_TO),
        _ => (WATER_FROM, WATER_TO),
    };
    let faults: Vec<&str> = faults.iter().map(String::as_str).collect();
    let f = fly(world, from, to, &faults, FAULT_START_S + seconds);
    eprintln!("{world:?} {faults:?}: {f:?} survived {}", f.survived());
    f
}

#[test]
#[ignore = "measurement: cargo test --release -p sitl --test sensor_loss -- --ignored --nocapture"]
fn measure_imu_dropouts_with_a_weak_rotor() {
    for loss in [0.1, 0.2, 0.3] {
        for seconds in [1.0, 3.0, 8.0, 15.0] {
            imu_dropout_with_a_weak_rotor(World::OpenAir, seconds, loss);
            imu_dropout_with_a_weak_rotor(World::Surface(WATER_SURFACE_H), seconds, loss);
        }
    }
}

#[test]
#[ignore = "measurement: cargo test --release -p sitl --test sensor_loss -- --ignored --nocapture"]
fn measure_odometry_and_all_sensor_dropouts() {
    for seconds in [0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 15.0] {
        for sensor in ["odometry", "all"] {
            dropout(World::OpenAir, sensor, seconds);
            dropout(World::Surface(WATER_SURFACE_H), sensor, seconds);
        }
    }
}

/// The flight entered every failsafe of `entered`, stayed within the corridor and recovered.
fn assert_survived(f: &Flight, entered: &[Failsafe]) {
    for failsafe in entered {
        assert!(
            f.entered.contains(*failsafe),
            "{failsafe:?} not entered: {f:?}"
        );
    }
    assert!(f.survived(), "{f:?}");
    assert!(f.active_at_end.is_empty(), "not recovered: {f:?}");
}

/// The vehicle stays within the corridor through an odometry dropout of `seconds` and
/// recovers.
fn assert_survives_odometry_loss(world: World, seconds: f64) -> Flight {
    let f = dropout(world, "odometry", seconds);
    assert_survived(&f, &[Failsafe::OdometryLost]);
    f
}

#[test]
fn in_air_an_odometry_dropout_of_3_s_is_survived() {
    // 0.46 m off the leg at most (the same without the stop: it opens 3.2 s into the loss).
    assert_survives_odometry_loss(World::OpenAir, 3.0);
}

#[test]
fn in_water_an_odometry_dropout_of_5_s_is_survived_with_the_dead_reckoning_stop() {
    // 0.62 m off the leg at most; 0.81 m (into rock) without the stop.
    let f = assert_survives_odometry_loss(World::Surface(WATER_SURFACE_H), 5.0);
    assert!(
        f.last_stopped_speed.is_some(),
        "the stop never opened: {f:?}"
    );
}

/// Largest true speed at the end of a long odometry loss under the dead-reckoning stop in
/// water, m/s: the drift that drag balances against the push of a level-looking thrust tilted
/// by the accelerometer's residual bias (0.26 m/s measured; without the stop the vehicle ran
/// at 2 m/s and 15 m off the leg).
const STOPPED_DRIFT_MAX_MPS: f64 = 0.35;

#[test]
fn in_water_the_dead_reckoning_stop_bounds_the_drift_of_a_long_odometry_loss() {
    for seconds in [8.0, 15.0] {
        let f = dropout(World::Surface(WATER_SURFACE_H), "odometry", seconds);
        let speed = f.last_stopped_speed.expect("the stop opened");
        assert!(
            speed < STOPPED_DRIFT_MAX_MPS,
            "{seconds} s: {speed} m/s, {f:?}"
        );
        assert!(f.active_at_end.is_empty(), "not recovered: {f:?}");
    }
}

/// Largest distance from the leg's goal at the end, m: the leg re-flown after the recovery
/// ends near its goal (0.16 m at most measured: the heading the blind flight left is
/// re-learnt over the odometry's velocity windows; 0.05 m without a fault).
const END_MISS_M: f64 = 0.2;

/// The vehicle stays within the corridor, level enough to brake, recovers once the IMU is
/// back and ends the re-flown leg on its goal.
fn assert_survives(world: World, seconds: f64) {
    let f = imu_dropout(world, seconds);
    let to = match world {
        World::OpenAir => AIR_TO,
        _ => WATER_TO,
    };
    assert_survived(&f, &[Failsafe::ImuLost]);
    let miss = (Vector3::from(f.final_position) - Vector3::from(to)).norm();
    assert!(miss < END_MISS_M, "{miss} m from the goal: {f:?}");
}

#[test]
fn in_air_an_imu_dropout_of_0_2_s_is_survived() {
    assert_survives(World::OpenAir, 0.2);
}

#[test]
fn in_air_an_imu_dropout_of_1_s_is_survived() {
    assert_survives(World::OpenAir, 1.0);
}

#[test]
fn in_air_an_imu_dropout_of_3_s_is_survived() {
    assert_survives(World::OpenAir, 3.0);
}

#[test]
fn in_air_an_imu_dropout_of_8_s_is_survived() {
    assert_survives(World::OpenAir, 8.0);
}

#[test]
fn in_water_an_imu_dropout_of_0_2_s_is_survived() {
    assert_survives(World::Surface(WATER_SURFACE_H), 0.2);
}

#[test]
fn in_water_an_imu_dropout_of_1_s_is_survived() {
    assert_survives(World::Surface(WATER_SURFACE_H), 1.0);
}

#[test]
fn in_water_an_imu_dropout_of_3_s_is_survived() {
    assert_survives(World::Surface(WATER_SURFACE_H), 3.0);
}

#[test]
fn in_water_an_imu_dropout_of_8_s_is_survived() {
    assert_survives(World::Surface(WATER_SURFACE_H), 8.0);
}

#[test]
fn in_water_an_imu_dropout_of_15_s_is_survived() {
    assert_survives(World::Surface(WATER_SURFACE_H), 15.0);
}

#[test]
fn in_air_an_imu_dropout_of_15_s_is_survived() {
    assert_survives(World::OpenAir, 15.0);
}

#[test]
fn in_air_an_imu_dropout_on_a_diagonal_leg_is_survived() {
    // A leg along both horizontal axes brakes on one diagonal rotor pair, saturated at 0 and
    // full speed: with the motor lag modelled on the moments rather than on each rotor's
    // speed the model's heading ran off and the vehicle ended 43 m from the leg.
    let (from, to) = (AIR_FROM, [6.0, 6.0, -1.0]);
    let f = fly(World::OpenAir, from, to, &["dropout:imu@2.5+6"], 8.5);
    assert_survived(&f, &[Failsafe::ImuLost]);
    let miss = (Vector3::from(f.final_position) - Vector3::from(to)).norm();
    assert!(miss < END_MISS_M, "{miss} m from the goal: {f:?}");
}

/// Every sensor lost for `seconds`: the vehicle stays in the corridor and recovers.
fn assert_survives_losing_every_sensor(world: World, seconds: f64) {
    let f = dropout(world, "all", seconds);
    assert_survived(&f, &[Failsafe::ImuLost, Failsafe::OdometryLost]);
}

#[test]
fn in_air_every_sensor_lost_for_3_s_is_survived() {
    assert_survives_losing_every_sensor(World::OpenAir, 3.0);
}

#[test]
fn in_water_every_sensor_lost_for_5_s_is_survived() {
    assert_survives_losing_every_sensor(World::Surface(WATER_SURFACE_H), 5.0);
}

#[test]
fn in_air_an_imu_dropout_of_3_s_with_a_rotor_10_percent_weak_is_survived() {
    // 0.48 m off the leg: the model IMU adds the moment it learnt while the IMU worked (the
    // mixer's compensation of the weak rotor). Without that, 1 s was 638 m off.
    let f = imu_dropout_with_a_weak_rotor(World::OpenAir, 3.0, 0.1);
    assert_survived(&f, &[Failsafe::ImuLost]);
}

#[test]
fn in_water_an_imu_dropout_of_15_s_with_a_rotor_20_percent_weak_is_survived() {
    // 0.57 m off the leg (1 s was 3.4 m off without the learnt moment).
    let f = imu_dropout_with_a_weak_rotor(World::Surface(WATER_SURFACE_H), 15.0, 0.2);
    assert_survived(&f, &[Failsafe::ImuLost]);
}

#[test]
fn the_soak_s_mission_136_with_the_imu_frozen_for_14_6_s_in_air_reaches_its_goal() {
    // `tools soak --missions 1000 --faults random`, seed 1, mission 136, and two windows
    // opening beside it. The model IMU's gyroscopic term on its own rates (a rate offset it
    // carried from its start in a hard turn) made a yaw moment that was not there; the
    // attitude loop cancelled it on the real vehicle and turned the heading 87 deg into the
    // wall 11 s into the window.
    use sitl::mission::{MissionOptions, MissionSpec, Vehicle, run};
    let spec = MissionSpec {
        seed: 90981,
        problem: shared::Medium::Air,
        vehicle: Vehicle::Air,
    };
    for window in [
        "stale:imu@20.1+14.6",
        "stale:imu@20.05+14.6",
        "stale:imu@20.15+14.6",
    ] {
        let options = MissionOptions {
            faults: sitl::faults::FaultPlan::parse(&[window]).unwrap(),
            ..MissionOptions::default()
        };
        let flown = run(&spec, &options).unwrap();
        assert_eq!(
            flown.result.reason,
            firmware::outcome::Outcome::GoalReached,
            "{window}: {:?}",
            flown.result
        );
        assert!(
            flown.result.duration_s > 35.0,
            "{window}: the window closed in flight"
        );
    }
}
