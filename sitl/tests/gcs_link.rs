//! The ground-station path of the HIL link: datagrams are split on their own (a stray byte
//! delays nothing), refused frames and skipped bytes are counted, and every COMMAND_LONG that
//! reaches the firmware is acknowledged or counted as dropped. Time is counted in lockstep
//! ticks; each test binds the UDP port it receives on and keeps it.

use firmware::flight::{FlightConfig, FlightStack};
use firmware::link::frame::FrameEncoder;
use firmware::link::{AUTOPILOT_COMPONENT_ID, VEHICLE_SYSTEM_ID, Vehicle};
use firmware::params::FlightParams;
use shared::mavlink::aqwua::{COMMAND_LONG_DATA, MavCmd, MavMessage};
use sitl::link::{FrameSplitter, GCS_POLL_TICKS, GcsLink, HilLink, InProcess, frame_message};
use sitl::physics::RigidBodyState;
use std::net::{SocketAddr, UdpSocket};

/// System and component id of the test's ground station.
const GCS_IDS: (u8, u8) = (255, 190);

fn vehicle() -> Vehicle {
    Vehicle::new(FlightStack::new(FlightConfig::default(), FlightParams::default()).unwrap())
}

/// A COMMAND_LONG (disarm) from the ground station, `confirmation` telling them apart.
fn command_frame(confirmation: u8) -> Vec<u8> {
    let mut encoder = FrameEncoder::new(GCS_IDS.0, GCS_IDS.1);
    encoder
        .send(&COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            confirmation,
            ..COMMAND_LONG_DATA::DEFAULT
        })
        .unwrap();
    encoder.pending().to_vec()
}

/// The simulator's HIL link to an in-process firmware, its telemetry going to a ground
/// station socket the test holds.
struct Bench {
    link: HilLink,
    gcs: UdpSocket,
    /// The simulator's ground-station socket, learnt from its first telemetry datagram.
    simulator: Option<SocketAddr>,
    time_us: u64,
}

impl Bench {
    fn new() -> Bench {
        let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
        gcs.set_nonblocking(true).unwrap();
        let address = gcs.local_addr().unwrap().to_string();
        let link = HilLink::new(
            Box::new(InProcess::new(vehicle())),
            Some(GcsLink::new(&address).unwrap()),
            None,
        );
        Bench {
            link,
            gcs,
            simulator: None,
            time_us: 0,
        }
    }

    /// One lockstep tick; returns the COMMAND_ACKs the ground station received with it.
    fn tick(&mut self) -> usize {
        self.time_us += 1000;
        let frame = firmware::hal::SensorFrame {
            time_us: self.time_us,
            ..Default::default()
        };
        self.link
            .exchange(&frame, &RigidBodyState::default(), [0.0; 3])
            .unwrap();
        // Loopback delivers a datagram within the send call: it is queued by now.
        let mut acks = 0;
        let mut datagram = [0u8; 65_536];
        while let Ok((n, from)) = self.gcs.recv_from(&mut datagram) {
            self.simulator = Some(from);
            let mut splitter = FrameSplitter::default();
            splitter.push_datagram(&datagram[..n]);
            while let Some(f) = splitter.next_frame() {
                acks += usize::from(matches!(
                    frame_message(&f),
                    Some(MavMessage::COMMAND_ACK(_))
                ));
            }
        }
        acks
    }

    /// Ticks until the simulator has sent telemetry (so its address is known).
    fn connect(&mut self) -> SocketAddr {
        for _ in 0..100 {
            self.tick();
            if let Some(address) = self.simulator {
                return address;
            }
        }
        panic!("no telemetry from the simulator in 100 ticks");
    }

    /// Ticks until `count` COMMAND_ACKs came back; returns the ticks it took.
    fn ticks_until_acks(&mut self, count: usize, limit: usize) -> Option<usize> {
        let mut seen = 0;
        (1..=limit).find(|_| {
            seen += self.tick();
            seen >= count
        })
    }
}

#[test]
fn a_stray_magic_byte_in_its_own_datagram_does_not_delay_the_next_command() {
    let mut bench = Bench::new();
    let simulator = bench.connect();
    bench
        .gcs
        .send_to(&[shared::mavlink::MAGIC_V2], simulator)
        .unwrap();
    bench.gcs.send_to(&command_frame(0), simulator).unwrap();
    // The ground-station socket is read every GCS_POLL_TICKS ticks; the ack comes back with
    // the tick that carries the command.
    let ticks = bench.ticks_until_acks(1, 100);
    assert!(
        ticks.is_some_and(|t| t <= GCS_POLL_TICKS as usize + 1),
        "ack after {ticks:?} ticks"
    );
    let counters = bench.link.counters();
    assert_eq!(counters.gcs_frames, 1);
    assert_eq!(
        (counters.gcs_rejected_frames, counters.gcs_skipped_bytes),
        (1, 1)
    );
    // A stray byte in front of a command in the same datagram costs that byte alone.
    let mut joined = vec![shared::mavlink::MAGIC_V2];
    joined.extend(command_frame(1));
    bench.gcs.send_to(&joined, simulator).unwrap();
    assert!(
        bench
            .ticks_until_acks(1, 2 * GCS_POLL_TICKS as usize)
            .is_some()
    );
    let counters = bench.link.counters();
    assert_eq!(counters.gcs_frames, 2);
    assert_eq!(
        (counters.gcs_rejected_frames, counters.gcs_skipped_bytes),
        (2, 2)
    );
}

#[test]
fn garbage_bad_checksums_and_truncated_frames_from_the_ground_station_are_counted() {
    let mut bench = Bench::new();
    let simulator = bench.connect();
    let good = command_frame(0);
    let mut bad_crc = good.clone();
    let last = bad_crc.len() - 1;
    bad_crc[last] ^= 0x55;
    let truncated = &good[..good.len() - 3];
    bench.gcs.send_to(b"hello", simulator).unwrap();
    bench.gcs.send_to(&bad_crc, simulator).unwrap();
    bench.gcs.send_to(truncated, simulator).unwrap();
    bench.gcs.send_to(&good, simulator).unwrap();
    assert!(
        bench
            .ticks_until_acks(1, 2 * GCS_POLL_TICKS as usize)
            .is_some()
    );
    let counters = bench.link.counters();
    assert_eq!(counters.gcs_frames, 1, "only the good frame goes on");
    assert_eq!(counters.gcs_rejected_frames, 2, "bad checksum, truncated");
    let skipped = (b"hello".len() + bad_crc.len() + truncated.len()) as u64;
    assert_eq!(counters.gcs_skipped_bytes, skipped);
}

#[test]
fn every_command_that_reaches_the_firmware_is_acknowledged_or_counted_as_dropped() {
    let mut firmware = vehicle();
    let burst: Vec<u8> = (0..5000u32).flat_map(|i| command_frame(i as u8)).collect();
    firmware.receive(&burst);
    let mut splitter = FrameSplitter::default();
    splitter.push(firmware.pending_tx());
    let mut acks = 0;
    while let Some(f) = splitter.next_frame() {
        acks += usize::from(matches!(
            frame_message(&f),
            Some(MavMessage::COMMAND_ACK(_))
        ));
    }
    let stats = firmware.link_stats();
    assert!(acks > 0 && stats.commands_dropped > 0, "{acks} acks");
    assert_eq!(acks + stats.commands_dropped as usize, 5000);
    assert!(stats.comm_errors() >= stats.commands_dropped);
}

#[test]
fn a_stream_resynchronises_after_a_bad_checksum_at_the_next_magic_byte() {
    let good = command_frame(7);
    let mut bad = good.clone();
    bad[12] ^= 0xFF;
    let mut splitter = FrameSplitter::default();
    // Garbage, a frame with a bad checksum, then a good frame split over two reads.
    splitter.push(b"\x00\x01");
    splitter.push(&bad);
    splitter.push(&good[..5]);
    assert_eq!(
        splitter.next_frame(),
        None,
        "the good frame is not whole yet"
    );
    splitter.push(&good[5..]);
    assert_eq!(splitter.next_frame(), Some(good.clone()));
    assert_eq!(splitter.rejected, 1);
    assert_eq!(splitter.skipped, (2 + bad.len()) as u64);
    // On a stream a cut-off candidate waits for the rest, across reads.
    splitter.push(&good[..good.len() - 1]);
    assert_eq!(splitter.next_frame(), None);
    splitter.push(&good[good.len() - 1..]);
    assert_eq!(splitter.next_frame(), Some(good));
}

#[test]
fn a_goal_200_km_away_is_refused_by_the_mission_upload_and_by_fly_to() {
    use shared::mavlink::aqwua::{
        MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MavFrame, MavMissionResult, MavMissionType,
    };
    let mut firmware = vehicle();
    let mut encoder = FrameEncoder::new(GCS_IDS.0, GCS_IDS.1);
    encoder
        .send(&MISSION_COUNT_DATA {
            count: 1,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..MISSION_COUNT_DATA::DEFAULT
        })
        .unwrap();
    encoder
        .send(&MISSION_ITEM_INT_DATA {
            seq: 0,
            x: 200_000 * 10_000,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..MISSION_ITEM_INT_DATA::DEFAULT
        })
        .unwrap();
    firmware.receive(encoder.pending());
    let mut splitter = FrameSplitter::default();
    splitter.push(firmware.pending_tx());
    let mut results = Vec::new();
    while let Some(f) = splitter.next_frame() {
        if let Some(MavMessage::MISSION_ACK(ack)) = frame_message(&f) {
            results.push(ack.mavtype);
        }
    }
    assert_eq!(results, [MavMissionResult::MAV_MISSION_INVALID_PARAM5_X]);
    let mut stack = FlightStack::new(FlightConfig::default(), FlightParams::default()).unwrap();
    assert_eq!(
        stack.fly_to([200_000.0, 0.0, 0.0]),
        Err(firmware::flight::CommandError::InvalidTarget)
    );
}

/// A HIL_SENSOR far in the future, as an attacker on the local network would send it.
fn forged_hil_sensor() -> Vec<u8> {
    let mut encoder = FrameEncoder::new(GCS_IDS.0, GCS_IDS.1);
    encoder
        .send(&shared::mavlink::aqwua::HIL_SENSOR_DATA {
            time_usec: 1 << 62,
            ..shared::mavlink::aqwua::HIL_SENSOR_DATA::DEFAULT
        })
        .unwrap();
    encoder.pending().to_vec()
}

#[test]
fn hil_input_sent_to_the_ground_station_port_never_reaches_the_firmware() {
    let firmware = std::sync::Arc::new(std::sync::Mutex::new(vehicle()));
    let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
    gcs.set_nonblocking(true).unwrap();
    let address = gcs.local_addr().unwrap().to_string();
    let mut bench = Bench {
        link: HilLink::new(
            Box::new(InProcess::shared(firmware.clone())),
            Some(GcsLink::new(&address).unwrap()),
            None,
        ),
        gcs,
        simulator: None,
        time_us: 0,
    };
    let simulator = bench.connect();
    // From the ground station's own address: not a ground-station message, not forwarded.
    bench.gcs.send_to(&forged_hil_sensor(), simulator).unwrap();
    // From any other local socket: dropped unread.
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    stranger.send_to(&forged_hil_sensor(), simulator).unwrap();
    stranger.send_to(&command_frame(0), simulator).unwrap();
    for _ in 0..3 * GCS_POLL_TICKS {
        bench.tick();
    }
    let counters = bench.link.counters();
    assert_eq!(counters.gcs_refused_messages, 1);
    assert_eq!(counters.gcs_foreign_datagrams, 2);
    assert_eq!(counters.gcs_frames, 0);
    let vehicle = firmware.lock().unwrap();
    let lockstep = vehicle.lockstep_stats();
    // Every tick of the simulator stepped the firmware once; nothing else reached it.
    assert_eq!(u64::from(lockstep.steps), counters.ticks);
    assert_eq!(
        (lockstep.stale, lockstep.time_jumps, lockstep.foreign_input),
        (0, 0, 0)
    );
    assert_eq!(vehicle.stack().time(), bench.time_us as f64 * 1e-6);
}
