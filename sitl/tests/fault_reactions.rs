//! Issue 6, "a test per fault": each sensor and physical fault injected into a closed-loop
//! flight (the firmware's flight stack against sitl physics and noisy sensors), the
//! firmware's reaction checked against docs/reliability.md "Failsafes", and the vehicle kept
//! within measured bounds (true tilt, true position).

use firmware::failsafe::{
    DEPTH_TIMEOUT_US, Failsafe, FailsafeSet, IMU_TIMEOUT_US, ODOMETRY_TIMEOUT_US, RejectionCounts,
};
use firmware::flight::FlightMode;
use firmware::params::FlightParams;
use nalgebra::Vector3;
use shared::Medium;
use shared::rotor::RotorConstants;
use sitl::faults::FaultPlan;
use sitl::maneuver::{World, tilt_deg};
use sitl::physics::{PhysicsConfig, RigidBodyState};
use sitl::sensors::SensorConfig;
use sitl::sim::{SimConfig, Simulation};

/// The fault window of every flight: it opens half a second into a 2 m leg, under way.
const FAULT_START_S: f64 = 2.5;
/// The leg starts at this time (1 s on the stand, 1 s of hover).
const LEG_START_S: f64 = 2.0;
/// Seed of the sensor noise and of the fault realisations.
const SEED: u64 = 11;

/// What a flight through a fault showed.
#[derive(Debug, Default)]
struct Record {
    /// First time each failsafe was active, s.
    entered: Vec<(Failsafe, f64)>,
    /// Failsafes active at the end.
    active_at_end: FailsafeSet,
    /// Samples the firmware rejected.
    rejected: RejectionCounts,
    /// Largest true tilt, deg.
    max_tilt_deg: f64,
    /// Largest distance of the true position from where the first hold began (or from the
    /// leg's straight line when no hold), m.
    max_hold_offset_m: f64,
    /// Largest angle between estimated and true attitude, deg.
    max_attitude_error_deg: f64,
    /// Largest distance between estimated and true position, m.
    max_position_error_m: f64,
    /// True position at the end, m.
    final_position: Vector3<f64>,
    /// Whether the stack was in its failsafe hold at any time.
    held: bool,
}

impl Record {
    fn entered(&self, kind: Failsafe) -> Option<f64> {
        self.entered
            .iter()
            .find(|(k, _)| *k == kind)
            .map(|(_, t)| *t)
    }
}

/// The world at rest at `from` with noisy sensors.
fn setup(world: World, from: [f64; 3]) -> (SimConfig, RigidBodyState) {
    let physics = PhysicsConfig::with_surface(world.water_surface());
    let config = SimConfig {
        physics,
        sensors: SensorConfig::default(),
        seed: SEED,
        flight: firmware::flight::FlightConfig {
            water_level: physics.water_surface as f32,
            ..Default::default()
        },
        params: FlightParams::default(),
    };
    let initial = RigidBodyState {
        position: Vector3::from(from),
        rotor_speeds: [RotorConstants::hover_speed(world.medium_at(from[2])); 4],
        ..RigidBodyState::default()
    };
    (config, initial)
}

/// The simulation of `world` with noisy sensors and `faults`, aligned and armed at `from`.
fn armed(world: World, from: [f64; 3], faults: &[&str]) -> Simulation {
    let (config, initial) = setup(world, from);
    let mut sim = Simulation::new(&config, initial).unwrap();
    sim.hardware
        .inject_faults(&FaultPlan::parse(faults).unwrap(), SEED);
    while sim.time() < 1.0 {
        sim.step_clamped();
    }
    sim.firmware.arm().unwrap();
    sim
}

/// Flies until `until_s`, recording into `record`.
fn fly_until(
    sim: &mut Simulation,
    until_s: f64,
    record: &mut Record,
    reference: &mut Vector3<f64>,
) {
    while sim.time() < until_s {
        sim.step();
        let status = sim.firmware.status();
        let state = *sim.hardware.physics.state();
        for kind in status.failsafe.iter() {
            if record.entered(kind).is_none() {
                record.entered.push((kind, sim.time()));
            }
        }
        if sim.firmware.failsafe_holding() && !record.held {
            record.held = true;
            *reference = state.position;
        }
        record.max_tilt_deg = record.max_tilt_deg.max(tilt_deg(&state));
        record.max_hold_offset_m = record
            .max_hold_offset_m
            .max((state.position - *reference).norm());
        let q = status.estimate.attitude;
        let estimated = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(q.w),
            f64::from(q.i),
            f64::from(q.j),
            f64::from(q.k),
        ));
        record.max_attitude_error_deg = record
            .max_attitude_error_deg
            .max(estimated.angle_to(&state.attitude).to_degrees());
        record.max_position_error_m = record
            .max_position_error_m
            .max((status.estimate.position.cast::<f64>() - state.position).norm());
        record.active_at_end = status.failsafe;
        record.final_position = state.position;
    }
    record.rejected = sim.firmware.failsafe().rejected();
}

/// A hover at `from` until the leg starts, a leg to `to` with `faults` in force, and flight
/// until `end_s`; when the stack held and has recovered, the leg is flown again from the hold
/// (the mission layer's re-plan) and the flight continues until the vehicle has come to rest.
fn fly_leg(world: World, from: [f64; 3], to: [f64; 3], faults: &[&str], end_s: f64) -> Record {
    let mut sim = armed(world, from, faults);
    let mut record = Record::default();
    let mut reference = Vector3::from(from);
    fly_until(&mut sim, LEG_START_S, &mut record, &mut reference);
    let goal = to.map(|c| c as f32);
    sim.firmware.fly_to(goal).unwrap();
    fly_until(&mut sim, end_s, &mut record, &mut reference);
    if record.held {
        assert!(record.active_at_end.is_empty(), "not recovered: {record:?}");
        sim.firmware.fly_to(goal).unwrap();
        fly_until(&mut sim, end_s + 8.0, &mut record, &mut reference);
    }
    assert_eq!(sim.firmware.status().mode, FlightMode::Hold);
    record
}

const AIR_FROM: [f64; 3] = [0.0, 0.0, -1.0];
const AIR_TO: [f64; 3] = [2.0, 0.0, -1.0];
/// The water surface of the water flights, h in m (a shallow pool: the depth sensor reads
/// metres, as in a cave).
const WATER_SURFACE_H: f64 = 0.0;
const WATER_FROM: [f64; 3] = [0.0, 0.0, 1.0];
const WATER_TO: [f64; 3] = [0.0, 0.0, 3.0];

fn air(faults: &[&str]) -> Record {
    let r = fly_leg(World::OpenAir, AIR_FROM, AIR_TO, faults, 8.0);
    eprintln!("{faults:?}: {r:?}");
    r
}

fn water(faults: &[&str]) -> Record {
    let r = fly_leg(
        World::Surface(WATER_SURFACE_H),
        WATER_FROM,
        WATER_TO,
        faults,
        10.0,
    );
    eprintln!("{faults:?}: {r:?}");
    r
}

fn distance(a: Vector3<f64>, b: [f64; 3]) -> f64 {
    (a - Vector3::from(b)).norm()
}

/// Seconds after the fault window opened that `kind` became active.
fn delay(r: &Record, kind: Failsafe) -> f64 {
    r.entered(kind).expect("failsafe entered") - FAULT_START_S
}

/// Whether the failsafe entered within its timeout (plus a tick) of the window's start.
fn within(r: &Record, kind: Failsafe, timeout_us: u64) -> bool {
    let d = delay(r, kind);
    (0.0..=timeout_us as f64 * 1e-6 + 0.002).contains(&d)
}

#[test]
fn non_finite_imu_is_rejected_the_stack_holds_on_the_collective_and_recovers() {
    let r = air(&["non-finite:imu@2.5+1"]);
    // Every sample of the 1 s window rejected and counted; IMU lost after its timeout.
    assert_eq!(r.rejected.imu, 1000, "{r:?}");
    assert!(delay(&r, Failsafe::SampleRejected) < 0.002);
    assert!(within(&r, Failsafe::ImuLost, IMU_TIMEOUT_US), "{r:?}");
    assert!(r.held);
    // Blind for a second on the collective alone: the attitude stays under control, the
    // vehicle drifts; the leg is flown again after the recovery.
    assert!(r.max_tilt_deg < 40.0, "{r:?}");
    assert!(r.max_hold_offset_m < 8.0, "{r:?}");
    assert!(distance(r.final_position, AIR_TO) < 0.5, "{r:?}");
}

#[test]
fn an_imu_dropout_holds_and_recovers() {
    let r = air(&["dropout:imu@2.5+0.2"]);
    assert_eq!(r.rejected.imu, 0);
    assert!(within(&r, Failsafe::ImuLost, IMU_TIMEOUT_US), "{r:?}");
    assert!(r.held && r.max_tilt_deg < 30.0, "{r:?}");
    assert!(r.max_hold_offset_m < 2.5, "{r:?}");
    assert!(distance(r.final_position, AIR_TO) < 0.5, "{r:?}");
}

#[test]
fn a_frozen_imu_is_caught_by_the_odometry_gate_as_divergence() {
    // A frozen driver repeats a plausible sample: no plausibility check can see it. The
    // estimate drifts from the odometry until the innovation gate declares divergence.
    let r = air(&["stale:imu@2.5+0.2"]);
    assert_eq!(r.rejected.imu, 0);
    assert!(r.entered(Failsafe::ImuLost).is_none());
    let d = delay(&r, Failsafe::EstimatorDiverged);
    assert!(d < 0.7, "{r:?}");
    assert!(r.held && r.rejected.odometry >= 5, "{r:?}");
    assert!(r.max_tilt_deg < 60.0, "{r:?}");
    assert!(r.max_hold_offset_m < 4.0, "{r:?}");
    // Known weakness (docs/reliability.md): the gyro bias learnt from the frozen samples
    // (about 0.06 rad/s on y) is not reset with the translation and decays over tens of
    // seconds, so the re-flown leg ends short of its goal with no failsafe active. The miss
    // is bounded here, not hidden: it is the figure the documentation gives.
    let miss = distance(r.final_position, AIR_TO);
    assert!(miss < 1.2, "{r:?}");
}

#[test]
fn lost_or_non_finite_odometry_holds_within_half_a_second_and_recovers() {
    for fault in ["non-finite:odometry@2.5+1", "dropout:odometry@2.5+1"] {
        let r = air(&[fault]);
        let expected_rejections = if fault.starts_with("non-finite") {
            50
        } else {
            0
        };
        assert_eq!(r.rejected.odometry, expected_rejections, "{r:?}");
        assert!(
            within(&r, Failsafe::OdometryLost, ODOMETRY_TIMEOUT_US),
            "{r:?}"
        );
        assert!(r.held && r.max_tilt_deg < 30.0, "{r:?}");
        // Braking from cruise, then dead reckoning on the IMU.
        assert!(r.max_hold_offset_m < 2.0, "{r:?}");
        assert!(distance(r.final_position, AIR_TO) < 0.1, "{r:?}");
    }
}

#[test]
fn stale_odometry_goes_undetected_and_costs_a_third_of_a_metre_of_estimate() {
    // A VIO that lost track and repeats its last pose: plausible, and within the gate while
    // the IMU prediction moves away from it slowly. Not detected within a second.
    let r = air(&["stale:odometry@2.5+1"]);
    assert!(r.entered.is_empty() && !r.held, "{r:?}");
    assert!(r.max_position_error_m < 0.6, "{r:?}");
    assert!(distance(r.final_position, AIR_TO) < 0.1, "{r:?}");
}

#[test]
fn a_non_finite_battery_is_rejected_and_the_leg_continues() {
    let r = air(&["non-finite:battery@2.5+1"]);
    assert_eq!(r.rejected.battery, 50);
    assert_eq!(r.entered.len(), 1, "{r:?}");
    assert!(delay(&r, Failsafe::SampleRejected) < 0.03);
    assert!(!r.held);
    assert!(distance(r.final_position, AIR_TO) < 0.1, "{r:?}");
}

#[test]
fn lost_or_non_finite_depth_under_water_holds_depth_and_recovers() {
    for fault in ["non-finite:depth@2.5+1", "dropout:depth@2.5+1"] {
        let r = water(&[fault]);
        let expected_rejections = if fault.starts_with("non-finite") {
            50
        } else {
            0
        };
        assert_eq!(r.rejected.depth, expected_rejections, "{r:?}");
        assert!(within(&r, Failsafe::DepthLost, DEPTH_TIMEOUT_US), "{r:?}");
        assert!(r.held && r.max_tilt_deg < 5.0, "{r:?}");
        assert!(r.max_hold_offset_m < 2.5, "{r:?}");
        assert!(distance(r.final_position, WATER_TO) < 0.1, "{r:?}");
    }
}

#[test]
fn stale_depth_is_harmless_while_the_odometry_fuses_h() {
    let r = water(&["stale:depth@2.5+1"]);
    assert!(r.entered.is_empty() && !r.held, "{r:?}");
    assert!(r.max_position_error_m < 0.5, "{r:?}");
    assert!(distance(r.final_position, WATER_TO) < 0.1, "{r:?}");
}

#[test]
fn imu_bias_steps_and_noise_leave_the_flight_controlled_but_go_undetected() {
    // (fault, bound on the attitude error deg, bound on the final miss m)
    for (fault, attitude_bound, miss_bound) in [
        ("imu-noise:10@2.5", 2.0, 0.1),
        ("imu-bias:gz=0.05@2.5", 30.0, 0.1),
        ("imu-bias:gx=0.05@2.5", 20.0, 1.0),
        ("imu-bias:ax=0.5@2.5", 5.0, 0.3),
    ] {
        let r = air(&[fault]);
        assert!(r.entered.is_empty(), "{r:?}");
        assert!(r.max_attitude_error_deg < attitude_bound, "{r:?}");
        assert!(r.max_tilt_deg < 30.0, "{r:?}");
        assert!(r.max_position_error_m < 0.2, "{r:?}");
        assert!(distance(r.final_position, AIR_TO) < miss_bound, "{r:?}");
    }
}

#[test]
fn physical_faults_keep_the_flight_controlled_within_measured_bounds() {
    // (fault, water?, bound on the final miss m, bound on the tilt deg)
    for (fault, in_water, miss_bound, tilt_bound) in [
        ("rotor:1=0.2@2.5", false, 0.5, 30.0),
        ("gust:2,0,0,1@2.5", false, 0.1, 30.0),
        ("buoyancy:10@2.5", true, 1.6, 5.0),
        ("buoyancy:-10@2.5", true, 1.6, 5.0),
        ("current:0.4,0,0@2.5", true, 0.2, 5.0),
    ] {
        let r = if in_water {
            water(&[fault])
        } else {
            air(&[fault])
        };
        let to = if in_water { WATER_TO } else { AIR_TO };
        assert!(r.entered.is_empty(), "{r:?}");
        assert!(distance(r.final_position, to) < miss_bound, "{r:?}");
        assert!(r.max_tilt_deg < tilt_bound, "{r:?}");
    }
}

#[test]
fn false_range_hits_cost_re_plans_and_energy_but_the_cave_mission_completes() {
    use sitl::mission::{MissionOptions, MissionSpec, Vehicle, run};
    let spec = MissionSpec {
        seed: 2,
        problem: Medium::Air,
        vehicle: Vehicle::Air,
    };
    let with = |faults: &[&str]| MissionOptions {
        faults: FaultPlan::parse(faults).unwrap(),
        ..MissionOptions::default()
    };
    let clean = run(&spec, &with(&[])).unwrap().result;
    let spooked = run(&spec, &with(&["ray-false-hit:0.2"])).unwrap().result;
    eprintln!("clean {clean:?}\nfalse hits {spooked:?}");
    assert!(clean.solved && spooked.solved, "{spooked:?}");
    assert_eq!(spooked.reason, "goal reached");
    assert!(spooked.replans > clean.replans, "{spooked:?}");
    assert!(spooked.path_length_m > clean.path_length_m);
}

#[test]
fn a_cave_mission_over_udp_recovers_from_loss_and_latency_and_completes() {
    use sitl::link::LinkSpec;
    use sitl::linked::LinkOptions;
    use sitl::mission::{
        ALIGNMENT_TICKS, MissionOptions, MissionSpec, MissionStart, Vehicle, run_linked,
    };
    // The shortest solved mission of the campaign (57 s).
    let spec = MissionSpec {
        seed: 17,
        problem: Medium::Air,
        vehicle: Vehicle::Air,
    };
    // 20 % loss each way the whole mission; 50 ms latency each way over the scripted arm,
    // upload and start (from the end of the alignment) and for a tenth of a second under
    // way. A tick under latency costs over 100 ms of wall time.
    let arm_s = f64::from(ALIGNMENT_TICKS) * 1e-3;
    let exchanges = format!("latency:50@{}+0.2", arm_s - 0.01);
    let options = MissionOptions {
        faults: FaultPlan::parse(&["loss:0.2", &exchanges, "latency:50@10+0.1"]).unwrap(),
        ..MissionOptions::default()
    };
    let link = LinkOptions {
        link: LinkSpec::Udp("127.0.0.1:0".into()),
        gcs: None,
        tlog: None,
        state_csv: None,
        speed: None,
        signing_key: None,
    };
    let wall = std::time::Instant::now();
    let run = run_linked(&spec, &options, &link, MissionStart::Scripted).unwrap();
    let (r, l, f) = (&run.run.result, run.lockstep, run.link_faults.unwrap());
    eprintln!(
        "{r:?}\n{l:?}\n{f:?}\n{:?}\n{:?} {:?}\n{:.1} s wall",
        run.script,
        run.firmware.lockstep,
        run.firmware.ranges,
        wall.elapsed().as_secs_f64()
    );
    assert!(r.solved, "{r:?}");
    assert_eq!(r.reason, "goal reached");
    // Packets were lost the whole way and delayed in both windows (300 ticks).
    assert!(f.lost as f64 > 0.25 * l.ticks as f64, "{f:?}");
    assert!(f.delayed >= 300, "{f:?}");
    // The firmware stepped each tick exactly once: answers lost on the way back were
    // answered again without stepping.
    assert_eq!(u64::from(run.firmware.lockstep.steps), l.ticks);
    assert!(run.firmware.lockstep.repeated > 0);
    // Every lost packet cost one resend; a resend beyond those was spurious (an answer
    // slower than the margin) and its own answer came late, or was lost in turn (counted
    // lost); one answer may still be in flight at the end.
    assert!(l.lost >= f.lost, "{l:?} {f:?}");
    assert!(l.lost <= f.lost + l.late + 1, "{l:?} {f:?}");
}

#[test]
fn over_mavlink_the_ground_station_is_told_of_the_loss_the_hold_and_the_recovery() {
    use firmware::link::FlightState;
    use sitl::link::LinkSpec;
    use sitl::linked::{LinkOptions, LinkedSimulation};
    use sitl::sim::Pilot;
    let (config, initial) = setup(World::OpenAir, AIR_FROM);
    let options = LinkOptions {
        link: LinkSpec::InProcess,
        gcs: None,
        tlog: None,
        state_csv: None,
        speed: None,
        signing_key: None,
    };
    let plan = FaultPlan::parse(&["dropout:odometry@2.5+1"]).unwrap();
    let (mut sim, _) =
        LinkedSimulation::open_with_faults(&config, initial, &options, &plan).unwrap();
    while sim.time() < 1.0 {
        sim.advance_clamped().unwrap();
    }
    sim.arm().unwrap();
    while sim.time() < LEG_START_S {
        sim.advance().unwrap();
    }
    sim.fly_to(AIR_TO).unwrap();
    let hold = FlightState::Hold as u32;
    let (mut texts, mut hold_from) = (Vec::new(), None);
    while sim.time() < 6.0 {
        sim.advance().unwrap();
        for text in sim.take_status_texts() {
            texts.push((sim.time(), text));
        }
        if hold_from.is_none() && sim.flight_state() == Some(hold) {
            hold_from = Some(sim.time());
        }
    }
    let at = |text: &str| texts.iter().find(|(_, t)| t == text).map(|(t, _)| *t);
    let entry = at(Failsafe::OdometryLost.entry_text()).expect("entry announced");
    let exit = at(Failsafe::OdometryLost.exit_text()).expect("exit announced");
    eprintln!("{texts:?}, hold from {hold_from:?}");
    // The leg would last well past 4 s: HEARTBEAT reports Hold at the failsafe's entry.
    let limit = FAULT_START_S + ODOMETRY_TIMEOUT_US as f64 * 1e-6;
    assert!((FAULT_START_S..=limit + 0.05).contains(&entry), "{entry}");
    let hold_from = hold_from.expect("hold reported");
    assert!(
        (entry - 0.05..=entry + 0.05).contains(&hold_from),
        "{hold_from}"
    );
    // Cleared one recovery time after the odometry came back; the link vehicle stays in
    // Hold until the ground station restarts the mission.
    let back = FAULT_START_S + 1.0;
    assert!((back + 0.9..=back + 1.1).contains(&exit), "{exit}");
    assert_eq!(sim.flight_state(), Some(hold));
}
