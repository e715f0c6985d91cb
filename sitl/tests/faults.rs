//! Fault injection in closed loop: each physical fault changes what the firmware must do,
//! and the lockstep survives a faulty link (issue 6).

mod common;

use common::{TestDir, bound_udp};
use firmware::flight::FlightStack;
use firmware::link::Vehicle;
use firmware::params::FlightParams;
use shared::Medium;
use shared::rotor::RotorConstants;
use sitl::faults::FaultPlan;
use sitl::link::{LinkSpec, Transport, Udp, serve_vehicle};
use sitl::linked::{CONNECT_TIMEOUT, LinkOptions};
use sitl::maneuver::{
    ManeuverResult, ManeuverSpec, ManeuverStart, fly, fly_linked_over, fly_linked_report,
};
use sitl::mission::{ClosedLoopRunner, MissionOptions, MissionRunner};
use sitl::physics::PhysicsConfig;
use sitl::sensors::SensorConfig;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

fn spec(medium: Medium, to: [f64; 3], faults: &[&str]) -> ManeuverSpec {
    let mut spec = ManeuverSpec::new(medium, [0.0; 3], to);
    spec.sensors = SensorConfig::ideal();
    spec.faults = FaultPlan::parse(faults).unwrap();
    spec
}

/// Total thrust, N, of the final rotor speeds in `medium`.
fn final_thrust(r: &ManeuverResult, medium: Medium) -> f64 {
    let k_t = RotorConstants::for_medium(medium).k_t;
    r.rotor_rpm
        .iter()
        .map(|rpm| k_t * (rpm * std::f64::consts::PI / 30.0).powi(2))
        .sum()
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn ten_newtons_of_extra_buoyancy_take_ten_newtons_off_the_hover_thrust_in_water() {
    let to = [0.3, 0.0, 0.0];
    let nominal = fly(&spec(Medium::Water, to, &[])).unwrap();
    let buoyant = fly(&spec(Medium::Water, to, &["buoyancy:+10"])).unwrap();
    let heavy = fly(&spec(Medium::Water, to, &["buoyancy:-10"])).unwrap();
    eprintln!(
        "buoyancy: final {:?} (+10 N), {:?} (-10 N)",
        buoyant.final_position, heavy.final_position
    );
    // At rest the thrust balances the net weight, so the buoyancy error moves it one for one.
    let t0 = final_thrust(&nominal, Medium::Water);
    let up = t0 - final_thrust(&buoyant, Medium::Water);
    let down = final_thrust(&heavy, Medium::Water) - t0;
    assert!((up - 10.0).abs() < 0.5, "thrust drop {up} N");
    assert!((down - 10.0).abs() < 0.5, "thrust rise {down} N");
    // The position loop's integral learns the error (docs/model.md, "Position loop"): the
    // vehicle ends on its target however the buoyancy is off; the PD law alone held it
    // F / (m K_p) = 1.29 m off.
    for r in [&buoyant, &heavy] {
        assert!(
            distance(r.final_position, to) < 0.05,
            "{:?}",
            r.final_position
        );
    }
    for r in [&buoyant, &heavy] {
        assert!(!r.non_finite);
        assert!(r.max_tilt_deg < 30.0);
    }
}

#[test]
fn a_weak_rotor_spins_faster_by_one_over_the_root_of_its_remaining_thrust() {
    let to = [0.5, 0.0, 0.0];
    let r = fly(&spec(Medium::Air, to, &["rotor:1=0.2"])).unwrap();
    // Moment balance of the X frame: every rotor gives the same effective thrust, so
    // K_T w_1^2 (1 - 0.2) = K_T w_i^2.
    let others = (r.rotor_rpm[0] + r.rotor_rpm[2] + r.rotor_rpm[3]) / 3.0;
    let ratio = r.rotor_rpm[1] / others;
    let expected = 1.0 / 0.8f64.sqrt();
    assert!(
        (ratio - expected).abs() < 0.01 * expected,
        "{ratio} vs {expected}"
    );
    assert!(!r.non_finite && r.max_tilt_deg < 30.0);
    assert!(
        distance(r.final_position, to) < 0.5,
        "{:?}",
        r.final_position
    );
}

#[test]
fn a_water_current_pushes_the_holding_vehicle_downstream_and_costs_energy() {
    let to = [0.3, 0.0, 0.0];
    let calm = fly(&spec(Medium::Water, to, &[])).unwrap();
    let current = fly(&spec(Medium::Water, to, &["current:0.4,0,0"])).unwrap();
    // Holding against the current costs energy; without integral action the vehicle holds
    // downstream of its target, close to it.
    assert!(
        current.energy_j > calm.energy_j,
        "{} {}",
        current.energy_j,
        calm.energy_j
    );
    let downstream = current.final_position[0] - to[0];
    assert!(
        downstream > calm.final_position[0] - to[0],
        "{:?}",
        current.final_position
    );
    assert!(distance(current.final_position, to) < 0.5);
    assert!(!current.non_finite);
}

#[test]
fn a_linked_maneuver_completes_through_loss_duplication_reordering_and_corruption() {
    let spec = spec(
        Medium::Air,
        [0.3, 0.0, 0.0],
        // From 2.5 s on: after the scenario's arm, upload and start (sent once each).
        &[
            "loss:0.2@2.5",
            "duplicate:0.1@2.5",
            "reorder:0.1@2.5",
            "corrupt:0.05@2.5",
        ],
    );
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
    let flown = fly_linked_report(&spec, &options, ManeuverStart::Scripted).unwrap();
    let (l, f) = (flown.lockstep, flown.faults);
    assert!(flown.result.settled, "{:?}", flown.result);
    assert!(!flown.result.non_finite);
    // Every tick that lost its packet or its answer was resent until answered.
    assert!(
        f.lost > 0 && f.duplicated > 0 && f.reordered > 0 && f.corrupted > 0,
        "{f:?}"
    );
    assert!(l.lost >= f.lost / 2, "{l:?} {f:?}");
    assert!(l.duplicated > 0, "{l:?}");
    assert_eq!(f.packets_out, l.ticks + l.lost, "one packet per send");
    eprintln!("in-process faulty link: {l:?} {f:?}");
}

/// The air firmware as the maneuver configures it.
fn air_vehicle() -> Vehicle {
    let flight = PhysicsConfig::open_air().flight_config();
    Vehicle::new(FlightStack::new(flight, FlightParams::default()).unwrap())
}

/// Flies `spec` over UDP loopback to the firmware in a thread; returns the maneuver and the
/// firmware's lockstep and link statistics.
fn fly_udp(
    spec: &ManeuverSpec,
) -> (
    sitl::maneuver::LinkedManeuver,
    firmware::link::vehicle::LockstepStats,
    firmware::link::LinkStats,
) {
    // The simulator's socket is bound before the firmware sends its hello to it.
    let (mut udp, addr) = bound_udp();
    let target = addr.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let firmware = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut transport: Box<dyn Transport> = Box::new(Udp::connect(&target).unwrap());
            let mut vehicle = air_vehicle();
            serve_vehicle(&mut vehicle, transport.as_mut(), &stop, None).unwrap();
            (vehicle.lockstep_stats(), vehicle.link_stats())
        })
    };
    let options = LinkOptions {
        link: LinkSpec::Udp(addr),
        gcs: None,
        tlog: None,
        state_csv: None,
        speed: None,
        signing_key: None,
        storage: None,
        trusted_link: false,
    };
    let flown = udp
        .wait_for_peer(CONNECT_TIMEOUT)
        .map_err(|e| format!("{e:#}"))
        .and_then(|_| {
            fly_linked_over(spec, Box::new(udp), &options, ManeuverStart::Scripted)
                .map_err(|e| e.to_string())
        });
    stop.store(true, Ordering::Relaxed);
    let (lockstep, link) = firmware.join().unwrap();
    (flown.unwrap(), lockstep, link)
}

#[test]
fn over_udp_twenty_percent_loss_and_fifty_ms_latency_the_lockstep_recovers() {
    // The faults hit the flight itself (the move starts at 2 s; the scenario's commands,
    // sent once each, are through by 2.5 s); 50 ms each way makes every tick of the window
    // last over 100 ms of wall time, so the window is kept short.
    let to = [0.3, 0.0, 0.0];
    let spec = spec(
        Medium::Air,
        to,
        &["loss:0.2@2.5+0.15", "latency:50@2.5+0.15"],
    );
    let wall = std::time::Instant::now();
    let (flown, firmware, _) = fly_udp(&spec);
    let (l, f) = (flown.lockstep, flown.faults);
    assert!(flown.result.settled, "{:?}", flown.result);
    assert!(distance(flown.result.final_position, to) < 0.02);
    // Every packet of the 150 ticks of the window was held back by the latency.
    assert!(f.lost > 0 && f.delayed >= 150, "{f:?}");
    assert!(l.lost > 0, "{l:?}");
    // Answers lost on the way back make the firmware answer a tick again without stepping:
    // it stepped each tick exactly once.
    let ticks = (flown.result.sim_time_s * 1000.0).round() as u64;
    assert!(
        u64::from(firmware.steps).abs_diff(ticks) <= 2,
        "{firmware:?} vs {ticks}"
    );
    assert!(firmware.repeated > 0, "{firmware:?}");
    eprintln!(
        "udp 20% loss + 50 ms: {l:?} {f:?} firmware {firmware:?}, {:.1} s wall",
        wall.elapsed().as_secs_f64()
    );
}

#[test]
#[ignore = "explicit experiment, about 21 min of wall time: \
            cargo test --release -p sitl --test faults -- --ignored --nocapture"]
fn over_udp_the_whole_flight_under_twenty_percent_loss_and_fifty_ms_latency() {
    // Loss and latency from the first tick to the last: the scripted arm and start are
    // retried through them, every tick costs a 100 ms round trip and a lost one a resend.
    let to = [0.3, 0.0, 0.0];
    let spec = spec(Medium::Air, to, &["loss:0.2", "latency:50"]);
    let wall = std::time::Instant::now();
    let (flown, firmware, _) = fly_udp(&spec);
    let (l, f) = (flown.lockstep, flown.faults);
    eprintln!(
        "whole flight, udp 20% loss + 50 ms: {:?}\n{l:?}\n{f:?}\nfirmware {firmware:?}\n\
         {:.1} s wall for {:.1} s simulated",
        flown.result,
        wall.elapsed().as_secs_f64(),
        flown.result.sim_time_s
    );
    assert!(flown.result.settled, "{:?}", flown.result);
    assert!(distance(flown.result.final_position, to) < 0.02);
    let ticks = (flown.result.sim_time_s * 1000.0).round() as u64;
    assert!(f.delayed >= ticks, "every packet delayed: {f:?}");
    assert!(l.lost > 0 && firmware.repeated > 0, "{l:?} {firmware:?}");
    assert!(
        u64::from(firmware.steps).abs_diff(ticks) <= 2,
        "{firmware:?} vs {ticks}"
    );
}

#[test]
fn over_udp_corrupted_and_duplicated_packets_are_counted_by_the_firmware() {
    let spec = spec(
        Medium::Air,
        [0.3, 0.0, 0.0],
        &["corrupt:0.05", "duplicate:0.05", "reorder:0.05"],
    );
    let (flown, firmware, link) = fly_udp(&spec);
    assert!(flown.result.settled, "{:?}", flown.result);
    let f = flown.faults;
    assert!(
        f.corrupted > 0 && f.duplicated > 0 && f.reordered > 0,
        "{f:?}"
    );
    // Corrupted frames fail the firmware's checksum; duplicated ticks are answered again
    // without stepping.
    assert!(
        link.parser.bad_crc > 0 || link.parser.bytes_discarded > 0,
        "{link:?}"
    );
    assert!(firmware.repeated + firmware.stale > 0, "{firmware:?}");
    eprintln!(
        "udp corrupt/duplicate/reorder: {f:?} firmware {firmware:?} {:?}",
        link.parser
    );
}

#[test]
fn the_campaign_records_its_faults_and_fault_free_runs_keep_their_parameters() {
    let clean = ClosedLoopRunner::default();
    let text = "# faults\nbuoyancy:+10\nray-miss:0.1@30+10\n";
    let faulty = ClosedLoopRunner {
        options: MissionOptions {
            faults: FaultPlan::parse_file_text(text).unwrap(),
            ..MissionOptions::default()
        },
    };
    let parsed: serde_json::Value = serde_json::from_str(&faulty.parameters_json()).unwrap();
    assert_eq!(parsed["faults"], "buoyancy:10 ray-miss:0.1@30+10");
    let clean: serde_json::Value = serde_json::from_str(&clean.parameters_json()).unwrap();
    assert!(clean.get("faults").is_none());
}

#[test]
fn missed_rays_reach_the_cave_mission_s_map_the_same_way_on_every_run() {
    use sitl::mission::{MissionSpec, Vehicle, run};
    let spec = MissionSpec {
        seed: 1,
        problem: Medium::Air,
        vehicle: Vehicle::Hybrid,
    };
    let with = |faults: &[&str]| MissionOptions {
        faults: FaultPlan::parse(faults).unwrap(),
        ..MissionOptions::default()
    };
    let clean = run(&spec, &with(&[])).unwrap();
    assert_eq!(
        clean.stats.map_evidence.contradictions, 0,
        "{:?}",
        clean.stats
    );
    // A missed ray reports free space through rock the map already holds: the map sees the
    // contradiction (and weighs it, firmware::planning::evidence; the reaction is tested in
    // fault_reactions.rs). At one echo in ten lost no mission of the fault sweeps hits a wall;
    // at one in five some still do (cave 1 among them since the lattice planner:
    // docs/reliability.md), so this check of determinism flies at one in ten.
    let blind = with(&["ray-miss:0.1"]);
    let first = run(&spec, &blind).unwrap();
    let second = run(&spec, &blind).unwrap();
    assert!(
        first.stats.map_evidence.contradictions > 0,
        "{:?}",
        first.stats
    );
    assert_ne!(first.result.reason, firmware::outcome::Outcome::Collision);
    assert_eq!(
        (
            first.result.duration_s,
            first.result.path_length_m,
            first.stats
        ),
        (
            second.result.duration_s,
            second.result.path_length_m,
            second.stats
        ),
        "the same seed flies the same faulty mission"
    );
    assert_ne!(first.result.path_length_m, clean.result.path_length_m);
}

#[test]
fn the_cli_lists_the_fault_kinds_and_refuses_a_bad_fault_in_one_line() {
    // Refused runs write nothing, and would write into the test's own directory, with no
    // ground station.
    let dir = TestDir::new("faults-cli");
    let sitl = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_sitl"))
            .args(args)
            .current_dir(dir.path())
            .output()
    };
    let help = sitl(&["mission", "--fault", "help"]).unwrap();
    assert!(help.status.success());
    let text = String::from_utf8_lossy(&help.stdout);
    for kind in [
        "imu-bias:CH=VALUE",
        "rotor:INDEX=LOSS",
        "latency:MS",
        "corrupt:P",
    ] {
        assert!(text.contains(kind), "{kind} missing from:\n{text}");
    }
    let bad = sitl(&[
        "maneuver", "--medium", "air", "--to", "1,0,0", "--gcs", "none", "--fault", "loss:2",
    ])
    .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("fault 'loss:2'") && stderr.contains("not in [0, 1]"));
    let direct = sitl(&[
        "maneuver", "--medium", "air", "--to", "1,0,0", "--link", "direct", "--gcs", "none",
        "--fault", "loss:0.1",
    ])
    .unwrap();
    assert_eq!(direct.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&direct.stderr).contains("need a MAVLink link"));
}
