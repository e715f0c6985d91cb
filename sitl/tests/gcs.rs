//! The ground-station side of `sitl` runs: where telemetry goes by default, the `.tlog`
//! clock, and `sitl mission --signing-key` (issue 15, items 8 and 9).

mod common;

use common::TestDir;
use firmware::link::frame::{FrameHeader, FrameLayout};
use sitl::link::{DEFAULT_GCS, TLOG_EPOCH_US, TlogReader, ground_station, tlog_epoch_us};
use std::process::Command;

#[test]
fn telemetry_goes_to_the_default_port_only_when_paced_at_real_time_or_asked() {
    let default = Some(DEFAULT_GCS.to_string());
    // Not given: only at real time or slower, or when waiting for a ground station.
    assert_eq!(ground_station(None, None, false), None, "--speed max");
    assert_eq!(ground_station(None, Some(10.0), false), None);
    assert_eq!(ground_station(None, Some(1.0), false), default);
    assert_eq!(ground_station(None, Some(0.5), false), default);
    assert_eq!(ground_station(None, None, true), default, "--wait-for-gcs");
    // Given: as given, at any speed; `none` is nowhere.
    assert_eq!(ground_station(Some(DEFAULT_GCS), None, false), default);
    assert_eq!(
        ground_station(Some("127.0.0.1:24550"), Some(1.0), false).as_deref(),
        Some("127.0.0.1:24550")
    );
    assert_eq!(ground_station(Some("none"), Some(1.0), true), None);
}

#[test]
fn tlog_stamps_are_the_wall_clock_at_real_time_and_simulated_time_otherwise() {
    let start = 1_765_000_000_000_000;
    assert_eq!(tlog_epoch_us(Some(1.0), start), start);
    assert_eq!(tlog_epoch_us(None, start), TLOG_EPOCH_US);
    assert_eq!(tlog_epoch_us(Some(2.0), start), TLOG_EPOCH_US);
}

/// The sender, incompatibility flags and message id of each frame in a tlog.
fn tlog_frames(bytes: &[u8]) -> Vec<(u8, u8, u32)> {
    let mut log = TlogReader::new(bytes);
    let mut frames = Vec::new();
    while let Some(record) = log.next_record().unwrap() {
        let layout = FrameLayout::of_prefix(record.frame).unwrap();
        let header = FrameHeader::read(record.frame).unwrap();
        frames.push((header.system_id, layout.incompat_flags, header.message_id));
    }
    frames
}

/// `sitl mission --signing-key` flies a signed cave mission: the firmware signs every frame
/// it sends (system 1), the simulator every frame it sends, and the mission is solved; a
/// malformed key is an argument error (exit 2, one line).
#[test]
fn mission_takes_a_signing_key_like_maneuver() {
    let work = TestDir::new("gcs-signed-mission");
    let dir = work.path();
    let key = "5f1d3a0c9b2e4f6a8c7d1e0b3a5c7e9f00112233445566778899aabbccddeeff";
    let out = Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args([
            "mission",
            "--seed",
            "2",
            "--problem",
            "air",
            "--vehicle",
            "air",
            "--gcs",
            "none",
            "--signing-key",
            key,
            "--json",
            "--out",
        ])
        .arg(dir)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let json: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(json["solved"], true, "{json}");
    let frames = tlog_frames(&std::fs::read(dir.join("run.tlog")).unwrap());
    let from_vehicle: Vec<_> = frames.iter().filter(|f| f.0 == 1).collect();
    assert!(from_vehicle.len() > 1000);
    assert!(
        frames.iter().all(|&(_, flags, _)| flags & 1 == 1),
        "every frame of the run is signed"
    );
    let bad = Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args(["mission", "--gcs", "none", "--signing-key", "12ab"])
        .current_dir(dir)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        stderr.contains("signing key must be 64 hexadecimal digits"),
        "{stderr}"
    );
    let direct = Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args(["mission", "--link", "direct", "--signing-key", key])
        .current_dir(dir)
        .output()
        .unwrap();
    assert_eq!(direct.status.code(), Some(2));
}

/// Polls `link` until `done` (given the foreign datagrams counted so far) holds: a bounded
/// wait for datagrams to cross loopback, never a pacing.
fn poll_until(
    link: &mut sitl::link::GcsLink,
    done: impl Fn(&sitl::link::GcsLink, u64) -> bool,
) -> u64 {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    let mut splitter = sitl::link::FrameSplitter::default();
    let mut foreign = 0;
    while !done(link, foreign) {
        assert!(
            std::time::Instant::now() < deadline,
            "no datagram within 5 s"
        );
        foreign += link.poll(&mut splitter);
    }
    foreign
}

/// `--gcs listen:IP:PORT` (for a ground station that connects out, as MAVSDK's `udpout://`
/// and MAVProxy's `udpout:` do): the simulator binds the address and keeps it, sends nothing
/// until a ground station sends, then answers that first sender alone (others are dropped and
/// counted); an address already taken is an error that names it.
#[test]
fn listening_the_simulator_answers_the_first_ground_station_that_sends() {
    use sitl::link::{GcsLink, parse_gcs_address};
    use std::net::UdpSocket;
    assert_eq!(
        parse_gcs_address("listen:127.0.0.1:0").as_deref(),
        Ok("listen:127.0.0.1:0")
    );
    assert!(parse_gcs_address("listen:nowhere").is_err());
    let mut link = GcsLink::new("listen:127.0.0.1:0").unwrap();
    let local = link.listening_on().expect("listening");
    assert_ne!(local.port(), 0, "the port the system picked");
    assert_eq!(link.ground_station(), None);
    let taken = GcsLink::new(&format!("listen:{local}")).unwrap_err();
    assert!(taken.to_string().contains(&local.to_string()), "{taken}");

    let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
    gcs.set_read_timeout(Some(std::time::Duration::from_secs(5)))
        .unwrap();
    gcs.send_to(b"hello", local).unwrap();
    poll_until(&mut link, |link, _| link.ground_station().is_some());
    assert_eq!(link.ground_station(), Some(gcs.local_addr().unwrap()));
    link.forward(b"telemetry");
    let mut buffer = [0u8; 64];
    let (n, from) = gcs.recv_from(&mut buffer).unwrap();
    assert_eq!((&buffer[..n], from), (&b"telemetry"[..], local));

    let other = UdpSocket::bind("127.0.0.1:0").unwrap();
    other.send_to(b"intruder", local).unwrap();
    assert_eq!(poll_until(&mut link, |_, foreign| foreign > 0), 1);
    assert_eq!(
        link.ground_station(),
        Some(gcs.local_addr().unwrap()),
        "the first sender stays"
    );
}

/// A ground station on `socket` (blocking, with a read timeout): uploads one waypoint in
/// MAV_FRAME_GLOBAL_RELATIVE_ALT (what MAVSDK and MAVProxy send) 36e-7 degree (0.40 m) north
/// of the default origin, arms and starts the mission; panics after 30 s.
fn global_mission_station(socket: std::net::UdpSocket) {
    use firmware::link::frame::FrameEncoder;
    use firmware::link::{AUTOPILOT_COMPONENT_ID, VEHICLE_SYSTEM_ID};
    use shared::mavlink::aqwua::{
        COMMAND_LONG_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MavCmd, MavFrame, MavMessage,
        MavResult,
    };
    use sitl::link::{FrameSplitter, frame_message};
    let origin = firmware::geo::GeoOrigin::default().position();
    let mut encoder = FrameEncoder::new(255, 190);
    let command = |command, param1| COMMAND_LONG_DATA {
        command,
        param1,
        target_system: VEHICLE_SYSTEM_ID,
        target_component: AUTOPILOT_COMPONENT_ID,
        ..COMMAND_LONG_DATA::DEFAULT
    };
    // Each step sent once, but arming: again at each HEARTBEAT until accepted.
    let (mut counted, mut uploaded, mut armed) = (false, false, false);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let mut datagram = vec![0u8; 65_536];
    loop {
        assert!(
            std::time::Instant::now() < deadline,
            "no mission start in 30 s"
        );
        let Ok((n, simulator)) = socket.recv_from(&mut datagram) else {
            continue;
        };
        let mut splitter = FrameSplitter::default();
        splitter.push_datagram(&datagram[..n]);
        while let Some(frame) = splitter.next_frame() {
            let sent = match frame_message(&frame) {
                Some(MavMessage::HEARTBEAT(_)) if !counted => {
                    counted = true;
                    encoder.send(&MISSION_COUNT_DATA {
                        count: 1,
                        target_system: VEHICLE_SYSTEM_ID,
                        target_component: AUTOPILOT_COMPONENT_ID,
                        ..MISSION_COUNT_DATA::DEFAULT
                    })
                }
                Some(MavMessage::MISSION_REQUEST_INT(r)) if r.target_system == 255 => {
                    encoder.send(&MISSION_ITEM_INT_DATA {
                        x: origin.lat_e7 + 36,
                        y: origin.lon_e7,
                        z: 0.0,
                        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                        autocontinue: 1,
                        target_system: VEHICLE_SYSTEM_ID,
                        target_component: AUTOPILOT_COMPONENT_ID,
                        ..MISSION_ITEM_INT_DATA::DEFAULT
                    })
                }
                Some(MavMessage::MISSION_ACK(a)) if a.target_system == 255 => {
                    uploaded = true;
                    Ok(())
                }
                Some(MavMessage::HEARTBEAT(_)) if uploaded && !armed => {
                    encoder.send(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0))
                }
                Some(MavMessage::COMMAND_ACK(a))
                    if a.target_system == 255 && a.result == MavResult::MAV_RESULT_ACCEPTED =>
                {
                    match a.command {
                        MavCmd::MAV_CMD_MISSION_START => return,
                        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if !armed => {
                            armed = true;
                            encoder.send(&command(MavCmd::MAV_CMD_MISSION_START, 0.0))
                        }
                        _ => Ok(()),
                    }
                }
                _ => Ok(()),
            };
            sent.unwrap();
        }
        if !encoder.pending().is_empty() {
            socket.send_to(encoder.pending(), simulator).unwrap();
            encoder.consume(encoder.pending().len());
        }
    }
}

/// `--wait-for-gcs` flies to the ground station's first item read in its own frame: a global
/// one (degrees, as MAVSDK's mission plugin and MAVProxy's `wp load` send) is placed where the
/// firmware places it, 0.40 m north, not read as metres (it was -35363 m).
#[test]
fn the_first_item_of_a_global_mission_is_the_goal_in_metres() {
    use sitl::link::LinkSpec;
    use sitl::linked::{LinkOptions, LinkedSimulation};
    let (config, initial) = common::world_at_rest(
        sitl::maneuver::World::OpenAir,
        [0.0; 3],
        firmware::params::FlightParams::default(),
        1,
    );
    let (socket, address) = common::ground_station();
    socket
        .set_read_timeout(Some(std::time::Duration::from_millis(100)))
        .unwrap();
    let options = LinkOptions {
        link: LinkSpec::InProcess,
        gcs: Some(address),
        tlog: None,
        state_csv: None,
        speed: None,
        signing_key: None,
        storage: None,
        trusted_link: false,
    };
    let mut sim = LinkedSimulation::open(&config, initial, &options).unwrap();
    let station = std::thread::spawn(move || global_mission_station(socket));
    let goal = sim.wait_for_mission_start([9.0, 9.0, 9.0], 120.0).unwrap();
    station.join().unwrap();
    assert!(
        (goal[0] - 0.40).abs() < 0.01 && goal[1].abs() < 1e-6 && goal[2].abs() < 0.01,
        "{goal:?}"
    );
}
