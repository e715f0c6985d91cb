//! The firmware over MAVLink: lockstep determinism and every transport flying a maneuver.

mod common;

use common::{READY_TIMEOUT, TestDir, bound_udp};
use firmware::flight::FlightStack;
use firmware::link::{SecretKey, SigningStats, Vehicle};
use firmware::params::FlightParams;
use shared::Medium;
use sitl::link::{
    LinkSpec, Serial, Tcp, Transport, Udp, parse_signing_key, serve_vehicle, wall_clock_timestamp,
};
use sitl::linked::{CONNECT_TIMEOUT, LinkOptions};
use sitl::maneuver::{ManeuverSpec, ManeuverStart, fly, fly_linked, fly_linked_over};
use sitl::physics::PhysicsConfig;
use sitl::sensors::SensorConfig;
use std::io::BufRead;
use std::net::TcpListener;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

fn short_spec() -> ManeuverSpec {
    let mut spec = ManeuverSpec::new(Medium::Air, [0.0; 3], [0.3, 0.0, 0.0]);
    spec.sensors = SensorConfig::ideal();
    spec
}

fn options(link: LinkSpec, tlog: Option<PathBuf>) -> LinkOptions {
    LinkOptions {
        link,
        gcs: None,
        tlog,
        state_csv: None,
        speed: None,
        signing_key: None,
        storage: None,
        trusted_link: false,
    }
}

/// The air firmware as the maneuver configures it.
fn air_vehicle() -> Vehicle {
    let flight = PhysicsConfig::open_air().flight_config();
    Vehicle::new(FlightStack::new(flight, FlightParams::default()).unwrap())
}

#[test]
fn identical_runs_give_byte_identical_tlogs_and_match_the_direct_call() {
    let mut spec = short_spec();
    spec.sensors = SensorConfig::default();
    let dir = TestDir::new("link-identical-runs");
    let a = dir.join("a.tlog");
    let b = dir.join("b.tlog");
    let ra = fly_linked(
        &spec,
        &options(LinkSpec::InProcess, Some(a.clone())),
        ManeuverStart::Scripted,
    )
    .unwrap();
    let rb = fly_linked(
        &spec,
        &options(LinkSpec::InProcess, Some(b.clone())),
        ManeuverStart::Scripted,
    )
    .unwrap();
    let (ta, tb) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(ta.len() > 100_000, "{} bytes", ta.len());
    assert!(ta == tb, "tlogs differ");
    assert_eq!(ra.final_position, rb.final_position);
    assert!(ra.settled);
    // The link changes no value: the linked flight lands where the direct one does (the
    // scenario's commands take a few extra ticks over MAVLink).
    let direct = fly(&spec).unwrap();
    let gap: f64 = (0..3)
        .map(|i| (direct.final_position[i] - ra.final_position[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        gap < 0.02,
        "{:?} vs {:?}",
        direct.final_position,
        ra.final_position
    );
}

/// Flies the short maneuver with the firmware in a thread at the far end of `connect`; the
/// simulator's end is `simulator` (bound before the thread starts, opened after).
fn fly_remote(
    link: LinkSpec,
    simulator: impl FnOnce() -> Box<dyn Transport>,
    connect: impl FnOnce() -> Box<dyn Transport> + Send + 'static,
) {
    let stop = Arc::new(AtomicBool::new(false));
    let firmware = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut transport = connect();
            let mut vehicle = air_vehicle();
            let served = serve_vehicle(&mut vehicle, transport.as_mut(), &stop, None);
            (served.is_ok(), vehicle.lockstep_stats())
        })
    };
    let result = fly_linked_over(
        &short_spec(),
        simulator(),
        &options(link, None),
        ManeuverStart::Scripted,
    );
    stop.store(true, Ordering::Relaxed);
    let (_, stats) = firmware.join().unwrap();
    let result = result.unwrap().result;
    assert!(result.settled, "{result:?}");
    assert!((result.final_position[0] - 0.3).abs() < 0.02);
    assert!(u64::from(stats.steps) * 1000 >= (result.sim_time_s * 1e6) as u64 - 1000);
}

/// A TCP listener on a loopback port the system picks, held until the firmware has connected,
/// and its address.
fn bound_tcp() -> (TcpListener, String) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    (listener, addr)
}

#[test]
fn udp_loopback_flies_a_maneuver() {
    let (mut udp, addr) = bound_udp();
    let target = addr.clone();
    fly_remote(
        LinkSpec::Udp(addr),
        move || {
            udp.wait_for_peer(CONNECT_TIMEOUT).unwrap();
            Box::new(udp)
        },
        // The simulator's socket is bound: the firmware's hello datagram reaches it.
        move || Box::new(Udp::connect(&target).unwrap()),
    );
}

#[test]
fn tcp_loopback_flies_a_maneuver() {
    let (listener, addr) = bound_tcp();
    let target = addr.clone();
    fly_remote(
        LinkSpec::Tcp(addr),
        move || Box::new(Tcp::accept(&listener, CONNECT_TIMEOUT).unwrap()),
        // The listener is bound: the connection waits in its backlog until accepted.
        move || Box::new(Tcp::connect(&target).unwrap()),
    );
}

/// Starts socat with a linked pair of pseudo-terminals `sim` and `fw` and waits for its
/// "starting data transfer loop" line (`-d -d`): both ends exist from then on.
fn socat_pty_pair(sim: &std::path::Path, fw: &std::path::Path) -> std::process::Child {
    let mut socat = std::process::Command::new("socat")
        .args(["-d", "-d"])
        .arg(format!("pty,raw,echo=0,link={}", sim.display()))
        .arg(format!("pty,raw,echo=0,link={}", fw.display()))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| {
            panic!("socat is required for the serial transport test (apt-get install socat): {e}")
        });
    let stderr = socat.stderr.take().unwrap();
    let (lines_tx, lines) = std::sync::mpsc::channel();
    // Reads socat's log to its end, so that socat never blocks on a full pipe.
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            let _ = lines_tx.send(line);
        }
    });
    let mut log = Vec::new();
    loop {
        match lines.recv_timeout(READY_TIMEOUT) {
            Ok(line) if line.contains("starting data transfer loop") => return socat,
            Ok(line) => log.push(line),
            Err(e) => {
                socat.kill().ok();
                socat.wait().ok();
                panic!("socat not ready ({e}): {}", log.join("\n"));
            }
        }
    }
}

#[test]
fn serial_over_a_socat_pty_pair_flies_a_maneuver() {
    let dir = TestDir::new("link-serial-pty");
    let (sim_end, fw_end) = (dir.join("sim"), dir.join("fw"));
    let mut socat = socat_pty_pair(&sim_end, &fw_end);
    let sim = sim_end.to_str().unwrap().to_string();
    let fw = fw_end.to_str().unwrap().to_string();
    fly_remote(
        LinkSpec::Serial {
            path: sim.clone(),
            baud: 921_600,
        },
        move || Box::new(Serial::open(&sim, 921_600).unwrap()),
        move || Box::new(Serial::open(&fw, 921_600).unwrap()),
    );
    socat.kill().ok();
    socat.wait().ok();
}

/// Flies the short maneuver over TCP to a firmware keyed with `vehicle_key` while the
/// simulator signs with `simulator_key`; returns whether it settled and the firmware's
/// signature counters (`None`: the flight failed).
fn fly_signed(
    vehicle_key: [u8; 32],
    simulator_key: Option<[u8; 32]>,
) -> (Option<bool>, SigningStats) {
    let (listener, addr) = bound_tcp();
    let target = addr.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let firmware = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut transport = Tcp::connect(&target).unwrap();
            let mut vehicle = air_vehicle();
            vehicle.set_signing_key(Some(SecretKey::new(vehicle_key)), wall_clock_timestamp());
            let _served = serve_vehicle(&mut vehicle, &mut transport, &stop, None);
            vehicle.link_stats().signing
        })
    };
    let mut options = options(LinkSpec::Tcp(addr), None);
    options.signing_key = simulator_key.map(SecretKey::new);
    let simulator = Tcp::accept(&listener, CONNECT_TIMEOUT).unwrap();
    let result = fly_linked_over(
        &short_spec(),
        Box::new(simulator),
        &options,
        ManeuverStart::Scripted,
    );
    stop.store(true, Ordering::Relaxed);
    let stats = firmware.join().unwrap();
    (result.ok().map(|r| r.result.settled), stats)
}

#[test]
fn a_keyed_firmware_flies_with_a_signing_simulator_and_refuses_a_wrong_key() {
    let key = *b"hil-link-signing-key-for-a-test!";
    let (settled, stats) = fly_signed(key, Some(key));
    assert_eq!(settled, Some(true));
    // Every HIL tick and script command was signed and verified.
    assert!(stats.accepted > 1000, "{stats:?}");
    assert_eq!(stats.refused(), 0, "{stats:?}");
    // The HIL input under another key is refused: the lockstep gets no answer.
    let (flown, stats) = fly_signed(key, Some(*b"not-the-key-the-firmware-holds!!"));
    assert_eq!(flown, None);
    assert_eq!(stats.accepted, 0);
    assert!(stats.bad_signature > 0, "{stats:?}");
}

#[test]
fn signing_keys_parse_from_64_hex_digits() {
    let bytes: [u8; 32] = std::array::from_fn(|i| (i * 8 + 1) as u8);
    let text: String = bytes.iter().map(|b| format!("{b:02X}")).collect();
    assert_eq!(parse_signing_key(&text), Ok(SecretKey::new(bytes)));
    assert_eq!(
        parse_signing_key(&text.to_lowercase()),
        Ok(SecretKey::new(bytes))
    );
    assert!(parse_signing_key(&text[..62]).is_err());
    assert!(parse_signing_key(&format!("{}zz", &text[..62])).is_err());
    assert!(parse_signing_key(&format!("{}é", &text[..62])).is_err());
}

fn cave_spec() -> sitl::mission::MissionSpec {
    sitl::mission::MissionSpec {
        seed: 2,
        problem: Medium::Air,
        vehicle: sitl::mission::Vehicle::Air,
    }
}

fn fly_cave(link: LinkSpec, tlog: Option<PathBuf>) -> sitl::mission::LinkedMissionRun {
    sitl::mission::run_linked(
        &cave_spec(),
        &sitl::mission::MissionOptions::default(),
        &options(link, tlog),
        sitl::mission::MissionStart::Scripted,
    )
    .unwrap()
}

#[test]
fn cave_mission_over_inproc_mavlink_is_deterministic_and_flies_like_the_direct_call() {
    let dir = TestDir::new("link-cave-inproc");
    let (a, b) = (dir.join("cave-a.tlog"), dir.join("cave-b.tlog"));
    let ra = fly_cave(LinkSpec::InProcess, Some(a.clone()));
    let rb = fly_cave(LinkSpec::InProcess, Some(b.clone()));
    let (ta, tb) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(
        ta == tb,
        "tlogs differ ({} vs {} bytes)",
        ta.len(),
        tb.len()
    );
    let (r, s) = (&ra.run.result, &rb.run.result);
    assert!(r.solved, "{r:?}");
    assert_eq!(
        (r.actual_energy_j, r.duration_s, r.replans, r.nodes_final),
        (s.actual_energy_j, s.duration_s, s.replans, s.nodes_final)
    );
    assert_eq!(ra.run.nodes, rb.run.nodes);
    // Every range reading asked for was answered, in lockstep, without a retry.
    let ranges = ra.firmware.ranges;
    assert_eq!(ranges.requests, ranges.sweeps + ranges.probes);
    assert_eq!((ranges.resent, ranges.unmatched), (0, 0));
    assert_eq!((ra.lockstep.lost, ra.lockstep.late), (0, 0));
    // A sweep at the start and at every node reached.
    assert_eq!(ranges.sweeps as usize, ra.run.nodes.len());
    assert_eq!(
        ra.firmware.mission.flown.nodes as usize + 1,
        ra.run.nodes.len()
    );
    // Over MAVLink the mission flies the direct call's path: the readings arrive a tick
    // later, so the energy and duration agree closely, not exactly.
    let direct = sitl::mission::run(&cave_spec(), &sitl::mission::MissionOptions::default())
        .unwrap()
        .result;
    assert!(direct.solved);
    assert_eq!(direct.graph_cost_j, r.graph_cost_j);
    assert_eq!(direct.replans, r.replans);
    assert!((direct.actual_energy_j - r.actual_energy_j).abs() / direct.actual_energy_j < 0.01);
    assert!((direct.duration_s - r.duration_s).abs() < 1.0);
    check_planner_status(&a, r.replans);
}

/// AQWUA_PLANNER_STATUS in a mission's tlog: the remaining path's energy and length while
/// the mission flies (finite, positive, shrinking toward the goal) and the re-plan count.
fn check_planner_status(tlog: &std::path::Path, replans: u32) {
    use shared::mavlink::aqwua::{AqwuaPlannerState, MavMessage};
    let mut reader = sitl::link::TlogReader::open(tlog).unwrap();
    let mut statuses = Vec::new();
    while let Some(record) = reader.next_record().unwrap() {
        if let Some(MavMessage::AQWUA_PLANNER_STATUS(s)) = sitl::link::frame_message(record.frame) {
            statuses.push(s);
        }
    }
    let flying: Vec<_> = statuses
        .iter()
        .filter(|s| s.planner_state == AqwuaPlannerState::AQWUA_PLANNER_STATE_FOLLOWING)
        .collect();
    assert!(!flying.is_empty(), "{} statuses", statuses.len());
    for s in &flying {
        assert!(
            s.remaining_energy.is_finite() && s.remaining_energy > 0.0,
            "{s:?}"
        );
        assert!(
            s.remaining_length.is_finite() && s.remaining_length > 0.0,
            "{s:?}"
        );
    }
    // The first plan's remaining path is longer than the last leg's. (The run stops once the
    // vehicle rests at the goal, before the next 1 Hz status could say so.)
    assert!(flying[0].remaining_length > flying[flying.len() - 1].remaining_length);
    assert!(flying[0].remaining_energy > flying[flying.len() - 1].remaining_energy);
    // The re-plan count only grows, up to the mission's.
    assert!(statuses.windows(2).all(|w| w[0].replans <= w[1].replans));
    let last = statuses.last().unwrap();
    assert!(
        last.replans > 0 && last.replans <= replans,
        "{} of {replans}",
        last.replans
    );
}

#[test]
fn cave_mission_over_tcp_flies_with_the_firmware_in_a_thread() {
    let run = fly_cave(LinkSpec::Tcp("127.0.0.1:0".into()), None);
    let r = &run.run.result;
    assert!(r.solved, "{r:?}");
    assert_eq!(run.firmware.lockstep.steps as u64, run.lockstep.ticks);
    assert_eq!(run.firmware.ranges.resent, 0);
}

#[test]
fn cave_mission_refuses_qemu_and_serial_links() {
    for link in [
        LinkSpec::Qemu,
        LinkSpec::Serial {
            path: "/dev/null".into(),
            baud: 921_600,
        },
    ] {
        let refused = sitl::mission::run_linked(
            &cave_spec(),
            &sitl::mission::MissionOptions::default(),
            &options(link, None),
            sitl::mission::MissionStart::Scripted,
        );
        assert!(matches!(
            refused,
            Err(sitl::mission::MissionSetupError::Unsupported(_))
        ));
    }
}

#[test]
fn the_cave_vehicle_rides_out_a_hold_failsafe_over_the_link() {
    // Odometry lost for 1 s mid-mission: the stack holds (OdometryLost) and, the failsafe
    // cleared, the cave vehicle flies on to the goal instead of ending the mission in Hold.
    let mission_options = sitl::mission::MissionOptions {
        faults: sitl::faults::FaultPlan::parse(&["dropout:odometry@20+1"]).unwrap(),
        ..sitl::mission::MissionOptions::default()
    };
    let run = sitl::mission::run_linked(
        &cave_spec(),
        &mission_options,
        &options(LinkSpec::InProcess, None),
        sitl::mission::MissionStart::Scripted,
    )
    .unwrap();
    assert!(
        run.run
            .failsafes
            .contains(firmware::failsafe::Failsafe::OdometryLost),
        "{:?}",
        run.run.failsafes
    );
    assert!(run.run.result.solved, "{:?}", run.run.result);
}

/// A transport that passes only the HIL frames of each tick to the firmware: the ground
/// station's commands and mission messages are lost, every tick is answered.
struct DeafToTheGroundStation(Box<dyn Transport>);

impl Transport for DeafToTheGroundStation {
    fn send(&mut self, bytes: &[u8]) -> Result<(), sitl::link::TransportError> {
        let mut splitter = sitl::link::FrameSplitter::default();
        splitter.push(bytes);
        let mut passed = Vec::new();
        while let Some(frame) = splitter.next_frame() {
            use shared::mavlink::aqwua::MavMessage::{COMMAND_LONG, MISSION_COUNT};
            if !matches!(
                sitl::link::frame_message(&frame),
                Some(COMMAND_LONG(_) | MISSION_COUNT(_))
            ) {
                passed.extend_from_slice(&frame);
            }
        }
        self.0.send(&passed)
    }

    fn receive(
        &mut self,
        buffer: &mut Vec<u8>,
        timeout: std::time::Duration,
    ) -> Result<usize, sitl::link::TransportError> {
        self.0.receive(buffer, timeout)
    }
}

/// The air firmware in this process behind `faults`, aligned on the stand.
fn scripted(
    faults: &[&str],
    wrap: impl FnOnce(Box<dyn Transport>) -> Box<dyn Transport>,
) -> sitl::linked::LinkedSimulation {
    use sitl::sim::Pilot;
    let physics = PhysicsConfig::open_air();
    let config = sitl::sim::SimConfig {
        physics,
        sensors: SensorConfig::ideal(),
        seed: 5,
        params: FlightParams::default(),
    };
    let initial = sitl::physics::RigidBodyState {
        position: nalgebra::Vector3::new(0.0, 0.0, -1.0),
        rotor_speeds: [shared::rotor::RotorConstants::hover_speed(Medium::Air); 4],
        ..Default::default()
    };
    let plan = sitl::faults::FaultPlan::parse(faults).unwrap();
    let transport = wrap(Box::new(sitl::link::InProcess::new(air_vehicle())));
    let (mut sim, _) = sitl::linked::LinkedSimulation::new_with_faults(
        &config,
        initial,
        transport,
        &options(LinkSpec::InProcess, None),
        &plan,
    )
    .unwrap();
    while sim.time() < 1.0 {
        sim.advance_clamped().unwrap();
    }
    sim
}

#[test]
fn the_scripted_ground_station_arms_uploads_and_starts_through_half_the_packets_lost() {
    use firmware::link::FlightState;
    use sitl::linked::{COMMAND_MAX_ATTEMPTS, MISSION_MAX_ATTEMPTS};
    use sitl::sim::Pilot;
    let mut sim = scripted(&["loss:0.5"], |t| t);
    sim.arm().unwrap();
    // Three goals: three items, each requested and sent until it arrives.
    sim.upload_mission(&[[0.5, 0.0, -1.0], [1.0, 0.0, -1.0], [1.5, 0.0, -1.0]])
        .unwrap();
    sim.fly_to([0.3, 0.0, -1.0]).unwrap();
    for _ in 0..1500 {
        sim.advance().unwrap();
    }
    let script = sim.script_counters();
    let lockstep = sim.link().counters();
    eprintln!("{script:?} {lockstep:?}");
    // At 50 % loss each way an exchange fails three times in four: the script resent.
    assert!(
        script.command_resends + script.acks_inferred > 0,
        "{script:?}"
    );
    assert!(
        script.mission_resends + script.items_rerequested > 0,
        "{script:?}"
    );
    assert!(script.command_resends < 3 * u32::from(COMMAND_MAX_ATTEMPTS));
    assert!(script.mission_resends < 5 * MISSION_MAX_ATTEMPTS);
    assert!(lockstep.lost > lockstep.ticks / 2, "{lockstep:?}");
    // The last upload (the one goal of fly_to) was flown: the vehicle went to its goal,
    // and is in the mission or holding after it.
    let x = sim.hardware.physics.state().position.x;
    assert!(x > 0.1, "{x}");
    let state = sim.flight_state().unwrap();
    assert!(
        [FlightState::Mission as u32, FlightState::Hold as u32].contains(&state),
        "{state}"
    );
}

#[test]
fn a_dead_link_fails_the_scripted_commands_with_a_clear_error() {
    use sitl::linked::{COMMAND_ACK_TIMEOUT_TICKS, COMMAND_MAX_ATTEMPTS, MISSION_MAX_ATTEMPTS};
    use sitl::sim::Pilot;
    // Ticks answered, every command and MISSION_COUNT lost: the script gives up after its
    // attempts, each a timeout of simulated ticks.
    let mut sim = scripted(&[], |t| Box::new(DeafToTheGroundStation(t)));
    let start = sim.time();
    let error = sim.arm().unwrap_err().to_string();
    assert!(
        error.contains(&format!(
            "no answer to MAV_CMD_COMPONENT_ARM_DISARM after {COMMAND_MAX_ATTEMPTS} transmissions"
        )),
        "{error}"
    );
    let waited = sim.time() - start;
    let expected = f64::from(COMMAND_MAX_ATTEMPTS) * f64::from(COMMAND_ACK_TIMEOUT_TICKS) * 1e-3;
    assert!((waited - expected).abs() < 1e-6, "{waited}");
    let error = sim
        .upload_mission(&[[1.0, 0.0, -1.0]])
        .unwrap_err()
        .to_string();
    assert!(
        error.contains(&format!(
            "no answer to the mission upload after {MISSION_MAX_ATTEMPTS} transmissions of MISSION_COUNT"
        )),
        "{error}"
    );
    let counters = sim.script_counters();
    assert_eq!(
        counters.command_resends,
        u32::from(COMMAND_MAX_ATTEMPTS) - 1
    );
    assert_eq!(counters.mission_resends, MISSION_MAX_ATTEMPTS - 1);
    // Nothing answered at all: the lockstep itself declares the link dead.
    let mut sim = scripted(&["loss:1@1.5"], |t| t);
    let error = sim.arm().and_then(|()| {
        for _ in 0..1000 {
            sim.advance()?;
        }
        Ok(())
    });
    let error = error.unwrap_err().to_string();
    assert!(
        error.contains("no answer from the firmware for tick"),
        "{error}"
    );
}
