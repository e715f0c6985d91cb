//! Issue 6, "a test per fault": each sensor and physical fault injected into a closed-loop
//! flight (the firmware's flight stack against sitl physics and noisy sensors), the
//! firmware's reaction checked against docs/reliability.md "Failsafes", and the vehicle kept
//! within measured bounds (true tilt, true position).

mod common;

use firmware::commander::Command;
use firmware::estimator::INCONSISTENCY_ENTER;
use firmware::failsafe::{
    DEPTH_STALE_REPEATS, DEPTH_TIMEOUT_US, Failsafe, FailsafeSet, IMU_STALE_REPEATS,
    IMU_TIMEOUT_US, ODOMETRY_STALE_REPEATS, ODOMETRY_TIMEOUT_US, RejectionCounts,
};
use firmware::flight::FlightMode;
use firmware::params::FlightParams;
use nalgebra::Vector3;
use shared::Medium;
use sitl::faults::FaultPlan;
use sitl::maneuver::{World, tilt_deg};
use sitl::sim::{Pilot, Simulation};

/// The fault window of every flight: it opens half a second into a 2 m leg, under way.
const FAULT_START_S: f64 = 2.5;
/// The leg starts at this time (1 s on the stand, 1 s of hover).
const LEG_START_S: f64 = 2.0;
/// Longest wait past a flight's end for a failsafe to clear before the leg is re-flown, s.
const RECOVERY_WAIT_S: f64 = 10.0;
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
    /// Largest filtered Mahony direction error of the estimator's gyro-consistency monitor.
    max_direction_error: f32,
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

/// The simulation of `world` with noisy sensors and `faults`, aligned and armed at `from`.
fn armed(world: World, from: [f64; 3], faults: &[&str]) -> Simulation {
    common::armed(world, from, faults, FlightParams::default(), SEED)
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
        record.max_direction_error = record
            .max_direction_error
            .max(sim.firmware.imu_direction_error());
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
    sim.command(Command::FlyTo { target: goal }).unwrap();
    fly_until(&mut sim, end_s, &mut record, &mut reference);
    if record.held {
        // A failsafe still active (the gyro-consistency monitor re-learning a bias) is waited
        // out, as the mission layer waits for the clear before it re-plans.
        let mut waited_until = end_s;
        while !record.active_at_end.is_empty() && waited_until < end_s + RECOVERY_WAIT_S {
            waited_until += 0.1;
            fly_until(&mut sim, waited_until, &mut record, &mut reference);
        }
        assert!(record.active_at_end.is_empty(), "not recovered: {record:?}");
        sim.command(Command::FlyTo { target: goal }).unwrap();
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
fn non_finite_imu_is_rejected_the_stack_holds_on_the_model_imu_and_recovers() {
    let r = air(&["non-finite:imu@2.5+1"]);
    // Every sample of the 1 s window rejected and counted; IMU lost after its timeout.
    assert_eq!(r.rejected.imu, 1000, "{r:?}");
    assert!(delay(&r, Failsafe::SampleRejected) < 0.002);
    assert!(within(&r, Failsafe::ImuLost, IMU_TIMEOUT_US), "{r:?}");
    assert!(r.held);
    // Blind for a second on the model IMU (`firmware::imu_model`): the vehicle levels out
    // and brakes (37.5 deg and 5.3 m on the collective alone, before the model); the leg is
    // flown again after the recovery.
    assert!(r.max_tilt_deg < 30.0, "{r:?}");
    assert!(r.max_hold_offset_m < 3.0, "{r:?}");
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
fn a_frozen_imu_is_caught_as_stale_lost_and_flown_on_the_model_imu() {
    // A frozen driver repeats a plausible sample: no plausibility check can see it, but no
    // working IMU repeats all six channels bit for bit (`IMU_STALE_REPEATS`). The repeats are
    // dropped as stale, the model IMU stands in, and `ImuLost` follows its timeout. (Before
    // the stale check the consistency monitor caught it after 0.32 s, the odometry gate
    // after 0.54 s, at 47 deg of tilt.)
    let r = air(&["stale:imu@2.5+0.2"]);
    assert_eq!(r.rejected.imu, 0);
    let lost = delay(&r, Failsafe::ImuLost);
    let expected = (IMU_STALE_REPEATS as f64 + 1.0) * 1e-3 + IMU_TIMEOUT_US as f64 * 1e-6;
    assert!((lost - expected).abs() < 0.003, "{lost} s: {r:?}");
    assert!(r.entered(Failsafe::ImuInconsistent).is_none(), "{r:?}");
    assert!(r.held, "{r:?}");
    assert!(r.max_tilt_deg < 30.0, "{r:?}");
    assert!(r.max_hold_offset_m < 2.5, "{r:?}");
    assert!(distance(r.final_position, AIR_TO) < 0.09, "{r:?}");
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
fn stale_odometry_is_dropped_and_lost_within_0_6_s() {
    // A VIO that lost track and repeats its last pose: plausible, and within the gate while
    // the IMU prediction moves away from it slowly (undetected within a second before the
    // stale check, 0.34 m of estimate error). Its repeats are dropped after
    // `ODOMETRY_STALE_REPEATS`, and `OdometryLost` follows the timeout.
    let r = air(&["stale:odometry@2.5+1"]);
    let lost = delay(&r, Failsafe::OdometryLost);
    let stale_s = f64::from(ODOMETRY_STALE_REPEATS) * 0.02;
    assert!(
        lost <= stale_s + ODOMETRY_TIMEOUT_US as f64 * 1e-6 + 0.02,
        "{lost} s: {r:?}"
    );
    assert!(r.held, "{r:?}");
    assert!(r.max_position_error_m < 0.15, "{r:?}");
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
fn stale_depth_under_water_is_dropped_lost_and_held() {
    // A frozen pressure sensor: its repeats are dropped after `DEPTH_STALE_REPEATS` (0.14 s
    // at 50 Hz) and `DepthLost` follows the timeout; the odometry still fuses h.
    let r = water(&["stale:depth@2.5+1"]);
    let lost = delay(&r, Failsafe::DepthLost);
    let stale_s = f64::from(DEPTH_STALE_REPEATS) * 0.02;
    assert!(
        lost <= stale_s + DEPTH_TIMEOUT_US as f64 * 1e-6 + 0.02,
        "{lost} s: {r:?}"
    );
    assert!(r.held && r.max_tilt_deg < 5.0, "{r:?}");
    assert!(r.max_position_error_m < 0.1, "{r:?}");
    assert!(distance(r.final_position, WATER_TO) < 0.1, "{r:?}");
}

#[test]
fn imu_noise_a_yaw_gyro_bias_and_an_accelerometer_bias_stay_controlled_and_undetected() {
    // The gyro-consistency monitor does not see these: noise averages out in its low-pass,
    // the heading is not in the specific-force direction (the odometry's velocity windows
    // correct it), and an accelerometer bias only tilts the attitude the Mahony filter
    // settles on by 0.05 rad (nothing on board can tell it from a tilt).
    // (fault, bound on the attitude error deg, bound on the final miss m)
    for (fault, attitude_bound, miss_bound) in [
        ("imu-noise:10@2.5", 2.0, 0.1),
        ("imu-bias:gz=0.05@2.5", 30.0, 0.1),
        ("imu-bias:ax=0.5@2.5", 5.0, 0.3),
    ] {
        let r = air(&[fault]);
        assert!(r.entered.is_empty(), "{r:?}");
        assert!(r.max_direction_error < INCONSISTENCY_ENTER, "{r:?}");
        assert!(r.max_attitude_error_deg < attitude_bound, "{r:?}");
        assert!(r.max_tilt_deg < 30.0, "{r:?}");
        assert!(r.max_position_error_m < 0.2, "{r:?}");
        assert!(distance(r.final_position, AIR_TO) < miss_bound, "{r:?}");
    }
}

#[test]
fn a_roll_gyro_bias_step_is_caught_by_the_consistency_monitor_held_and_re_learnt() {
    // 0.05 rad/s on x under way: the direction error builds up as the normal Mahony gains
    // learn the bias only over ten seconds; the monitor declares the IMU inconsistent, the
    // stack holds while the boosted gains re-learn it, and the re-flown leg ends on its goal
    // (without the monitor it held 0.74 m to the side).
    let r = air(&["imu-bias:gx=0.05@2.5"]);
    assert_eq!(
        r.entered.iter().map(|(k, _)| *k).collect::<Vec<_>>(),
        [Failsafe::ImuInconsistent],
        "{r:?}"
    );
    let d = delay(&r, Failsafe::ImuInconsistent);
    assert!((1.0..3.0).contains(&d), "{r:?}");
    assert!(r.held, "{r:?}");
    assert!(r.max_attitude_error_deg < 20.0, "{r:?}");
    assert!(r.max_tilt_deg < 30.0, "{r:?}");
    assert!(r.max_position_error_m < 0.2, "{r:?}");
    assert!(distance(r.final_position, AIR_TO) < 0.1, "{r:?}");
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

/// The hybrid missions of caves 1-6, air and water problems, with `faults`; each ends by the
/// mission logic's own decision: the goal, "no path", a full roadmap or the energy reserve
/// (never a wall, a time limit or a stop; `Outcome::is_planned_end`).
fn hybrid_cave_missions(faults: &[&str]) -> Vec<sitl::mission::MissionRun> {
    use sitl::mission::{MissionOptions, MissionSpec, Vehicle, run};
    let options = MissionOptions {
        faults: FaultPlan::parse(faults).unwrap(),
        ..MissionOptions::default()
    };
    let mut runs = Vec::new();
    for seed in 1..=6 {
        for problem in [Medium::Air, Medium::Water] {
            let spec = MissionSpec {
                seed,
                problem,
                vehicle: Vehicle::Hybrid,
            };
            let run = run(&spec, &options).unwrap();
            let r = &run.result;
            eprintln!(
                "cave {seed} {problem:?} {faults:?}: {r:?} {:?}",
                run.stats.map_evidence
            );
            assert!(r.reason.is_planned_end(), "cave {seed} {problem:?}: {r:?}");
            runs.push(run);
        }
    }
    runs
}

#[test]
fn false_range_hits_cost_re_plans_but_most_cave_missions_still_complete() {
    // One clear reading in ten turned into an echo from a random voxel of the ray. A false
    // echo in seen-free space is weighed, not obeyed (planning::evidence), and a probe blocks
    // only on echoes that agree (autopilot::ProbeVote); the ones that get through cost
    // detours, re-plans and sometimes the mission, never a wall.
    let clean = hybrid_cave_missions(&[]);
    let spooked = hybrid_cave_missions(&["ray-false-hit:0.1"]);
    let solved =
        |runs: &[sitl::mission::MissionRun]| runs.iter().filter(|r| r.result.solved).count();
    let replans =
        |runs: &[sitl::mission::MissionRun]| runs.iter().map(|r| r.result.replans).sum::<u32>();
    let (clean_solved, spooked_solved) = (solved(&clean), solved(&spooked));
    let (clean_replans, spooked_replans) = (replans(&clean), replans(&spooked));
    eprintln!(
        "solved {spooked_solved} of 12 with false hits, {clean_solved} clean; re-plans \
         {spooked_replans} against {clean_replans}"
    );
    assert!(
        spooked_solved * 3 >= clean_solved * 2,
        "{spooked_solved} vs {clean_solved}"
    );
    assert!(spooked_replans > clean_replans);
}

#[test]
fn missed_range_echoes_are_outweighed_and_never_fly_the_vehicle_into_rock() {
    // One echo in ten lost, on every ray of every sweep and every probe. The map weighs the
    // contradicting readings (planning::evidence) and the pointed probes are voted
    // (autopilot::ProbeVote): missions take longer or find no path, but none hits a wall.
    // (docs/reliability.md gives the 40-mission figures at 0.05, 0.1 and 0.2.)
    let runs = hybrid_cave_missions(&["ray-miss:0.1"]);
    // The probes meet rock en route (a mission whose route stays in seen-free space need not).
    let met: u32 = runs.iter().map(|r| r.stats.obstacles_reported).sum();
    assert!(met > 0, "no obstacle met en route in 12 missions");
    let contradictions: u32 = runs
        .iter()
        .map(|r| r.stats.map_evidence.contradictions)
        .sum();
    let overturned: u32 = runs.iter().map(|r| r.stats.map_evidence.overturned).sum();
    let solved = runs.iter().filter(|r| r.result.solved).count();
    eprintln!("{solved} of 12 solved; {contradictions} contradictions, {overturned} overturned");
    assert!(contradictions > 100 && overturned > 0);
    assert!(solved >= 3);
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
        storage: None,
        trusted_link: false,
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
    assert_eq!(r.reason.to_string(), "goal reached");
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
    let (config, initial) =
        common::world_at_rest(World::OpenAir, AIR_FROM, FlightParams::default(), SEED);
    let options = LinkOptions {
        link: LinkSpec::InProcess,
        gcs: None,
        tlog: None,
        state_csv: None,
        speed: None,
        signing_key: None,
        storage: None,
        trusted_link: false,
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
