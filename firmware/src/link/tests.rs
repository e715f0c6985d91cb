//! Tests of the endpoint against the `mavlink` crate's own (std) encoder and reader.
//! Test code only: the parent declares this module under #[cfg(test)].

extern crate std;

use std::string::String;
use std::vec::Vec;

use proptest::prelude::*;
use shared::mavlink::aqwua::*;
use shared::mavlink::mavlink_core::{
    MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavlinkReader, calculate_crc, types::CharArray,
};
use shared::mavlink::{MavHeader, MavMessage, MessageData};

use super::*;
use crate::commander::Command;

const GCS: (u8, u8) = (255, 190);

/// A small parameter table with per-parameter ranges.
struct TestTable {
    entries: Vec<(String, f32, f32, f32)>,
}

impl TestTable {
    fn new() -> Self {
        let entries = [
            ("MPC_XY_P", 0.95, 0.0, 5.0),
            ("ATT_KP", 6.5, 0.0, 20.0),
            ("BAT_CAPACITY", 5.2, 0.1, 50.0),
        ]
        .into_iter()
        .map(|(name, value, min, max)| (String::from(name), value, min, max))
        .collect();
        Self { entries }
    }
}

impl ParameterTable for TestTable {
    fn count(&self) -> u16 {
        self.entries.len() as u16
    }
    fn name(&self, index: u16) -> Option<&str> {
        self.entries.get(usize::from(index)).map(|e| e.0.as_str())
    }
    fn get(&self, index: u16) -> Option<f32> {
        self.entries.get(usize::from(index)).map(|e| e.1)
    }
    fn index_of(&self, name: &str) -> Option<u16> {
        self.entries
            .iter()
            .position(|e| e.0 == name)
            .map(|i| i as u16)
    }
    fn set(&mut self, index: u16, value: f32) -> Result<f32, ParamError> {
        let entry = self
            .entries
            .get_mut(usize::from(index))
            .ok_or(ParamError::UnknownIndex)?;
        if !(entry.2..=entry.3).contains(&value) {
            return Err(ParamError::OutOfRange);
        }
        entry.1 = value;
        Ok(value)
    }
}

/// A frame encoded by the `mavlink` crate (the oracle encoder).
fn crate_frame<M: MessageData>(message: &M, sequence: u8, sender: (u8, u8)) -> Vec<u8> {
    let header = MavHeader {
        system_id: u32::from(sender.0),
        component_id: sender.1,
        sequence,
    };
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_data(header, message);
    raw.raw_bytes().to_vec()
}

fn crate_frame_v1<M: MessageData>(message: &M, sequence: u8, sender: (u8, u8)) -> Vec<u8> {
    let header = MavHeader {
        system_id: u32::from(sender.0),
        component_id: sender.1,
        sequence,
    };
    let mut raw = MAVLinkV1MessageRaw::new();
    raw.serialize_message_data(header, message);
    raw.raw_bytes().to_vec()
}

/// Every frame in `bytes`, read by the `mavlink` crate's reader (the oracle parser).
fn crate_read_all(bytes: &[u8]) -> Vec<(MavHeader, MavMessage)> {
    let mut reader = MavlinkReader::new(bytes);
    let mut out = Vec::new();
    while let Ok(frame) = reader.read_any_message::<MavMessage>() {
        out.push(frame);
    }
    out
}

/// Drains the endpoint's transmit buffer through the oracle parser.
fn replies(endpoint: &mut Endpoint) -> Vec<MavMessage> {
    let bytes = endpoint.pending_tx().to_vec();
    endpoint.consume_tx(bytes.len());
    crate_read_all(&bytes).into_iter().map(|(_, m)| m).collect()
}

fn only(mut messages: Vec<MavMessage>) -> MavMessage {
    assert_eq!(messages.len(), 1, "{messages:?}");
    messages.remove(0)
}

fn feed(
    endpoint: &mut Endpoint,
    bytes: &[u8],
    now_us: u64,
    table: &mut TestTable,
) -> Vec<LinkEvent> {
    let mut input = bytes;
    let mut events = Vec::new();
    while let Some(event) = endpoint.receive(&mut input, now_us, table) {
        events.push(event);
    }
    events
}

fn endpoint() -> Endpoint {
    Endpoint::new(VEHICLE_SYSTEM_ID, AUTOPILOT_COMPONENT_ID)
}

// ---------------------------------------------------------------- framing

proptest! {
    #[test]
    fn checksum_matches_the_crate(data in proptest::collection::vec(any::<u8>(), 0..300), extra in any::<u8>()) {
        prop_assert_eq!(frame::Checksum::of_frame(&data, extra), calculate_crc(&data, extra));
    }
}

#[test]
fn encoded_frames_are_read_by_the_crate_with_header_and_sequence() {
    let mut encoder = FrameEncoder::new(7, 1);
    let snapshot = TelemetrySnapshot {
        time_boot_ms: 1234,
        state: FlightState::Mission,
        attitude: [0.9, 0.1, -0.3, 0.2],
        position: [1.5, -2.0, 3.25],
        velocity: [0.1, 0.2, -0.3],
        ..TelemetrySnapshot::default()
    };
    let heartbeat = telemetry::heartbeat(&snapshot);
    let position = telemetry::local_position_ned(&snapshot);
    encoder.send(&heartbeat).unwrap();
    encoder.send(&position).unwrap();
    let frames = crate_read_all(encoder.pending());
    assert_eq!(frames.len(), 2);
    assert_eq!(
        (
            frames[0].0.system_id,
            frames[0].0.component_id,
            frames[0].0.sequence
        ),
        (7, 1, 0)
    );
    assert_eq!(frames[1].0.sequence, 1);
    assert_eq!(frames[0].1, MavMessage::HEARTBEAT(heartbeat));
    assert_eq!(frames[1].1, MavMessage::LOCAL_POSITION_NED(position));
}

#[test]
fn crate_frames_v1_and_v2_decode_to_the_same_messages() {
    let sensor = HIL_SENSOR_DATA {
        time_usec: 99,
        xacc: 1.0,
        zgyro: -0.5,
        abs_pressure: 1013.0,
        ..HIL_SENSOR_DATA::DEFAULT
    };
    let mut ranges = [0.0f32; 26];
    for (i, r) in ranges.iter_mut().enumerate() {
        *r = i as f32 * 0.5;
    }
    let scan = AQWUA_RANGE_SCAN_DATA {
        time_usec: 5,
        ranges,
        hit_mask: 0x0300_00F1,
    };
    let depth = AQWUA_DEPTH_DATA {
        time_usec: 6,
        depth: 1.25,
    };
    let mut bytes = crate_frame(&sensor, 3, (2, 3));
    bytes.extend(crate_frame(&scan, 4, (2, 3)));
    bytes.extend(crate_frame_v1(&sensor, 5, (2, 3)));
    bytes.extend(crate_frame(&depth, 6, (2, 3)));
    let mut parser = FrameParser::new(&ACCEPTED_MESSAGES);
    let mut input = bytes.as_slice();
    let mut decoded = Vec::new();
    while let Some(frame) = parser.next_frame(&mut input) {
        decoded.push((frame.header, decode(&frame).unwrap()));
    }
    assert_eq!(decoded.len(), 4);
    assert_eq!(decoded[0].1, Inbound::HilSensor(sensor.clone()));
    assert_eq!(decoded[1].1, Inbound::RangeScan(scan));
    assert_eq!(decoded[2].0.version, shared::mavlink::MavlinkVersion::V1);
    assert_eq!(decoded[2].1, Inbound::HilSensor(sensor));
    assert_eq!(decoded[3].1, Inbound::Depth(depth));
    assert_eq!(
        (
            decoded[3].0.sequence,
            decoded[3].0.system_id,
            decoded[3].0.component_id
        ),
        (6, 2, 3)
    );
}

#[test]
fn full_transmit_buffer_is_counted_not_fatal() {
    let mut encoder = FrameEncoder::new(1, 1);
    let text = STATUSTEXT_DATA {
        severity: MavSeverity::MAV_SEVERITY_INFO,
        text: CharArray::from("x".repeat(50).as_str()),
        id: 0,
        chunk_seq: 0,
    };
    let frame_len = crate_frame(&text, 0, (1, 1)).len();
    let fits = frame::TX_CAPACITY / frame_len;
    for _ in 0..fits {
        encoder.send(&text).unwrap();
    }
    assert_eq!(encoder.send(&text), Err(TxFull));
    assert_eq!(
        encoder.stats(),
        frame::EncoderStats {
            frames: fits as u32,
            dropped: 1
        }
    );
    assert_eq!(crate_read_all(encoder.pending()).len(), fits);
}

// ---------------------------------------------------------------- parameters

#[test]
fn parameter_list_streams_every_value_with_consistent_count_and_index() {
    let mut table = TestTable::new();
    let mut link = endpoint();
    let request = PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    };
    assert!(feed(&mut link, &crate_frame(&request, 0, GCS), 0, &mut table).is_empty());
    let mut values = Vec::new();
    for tick in 0..4 {
        link.tick(tick, &table);
        values.extend(replies(&mut link));
    }
    assert_eq!(values.len(), table.entries.len());
    for (i, message) in values.iter().enumerate() {
        let MavMessage::PARAM_VALUE(v) = message else {
            panic!("{message:?}")
        };
        assert_eq!((v.param_index, v.param_count), (i as u16, 3));
        assert_eq!(v.param_id.to_str().unwrap(), table.entries[i].0);
        assert_eq!(v.param_value, table.entries[i].1);
        assert_eq!(v.param_type, MavParamType::MAV_PARAM_TYPE_REAL32);
    }
}

#[test]
fn parameter_read_and_set_round_trip() {
    let mut table = TestTable::new();
    let mut link = endpoint();
    let by_name = PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 1,
        param_id: CharArray::from("BAT_CAPACITY"),
    };
    let by_index = PARAM_REQUEST_READ_DATA {
        param_index: 1,
        param_id: CharArray::from(""),
        ..by_name.clone()
    };
    let set = |name: &str, value: f32| PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: CharArray::from(name),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    };
    let mut bytes = crate_frame(&by_name, 0, GCS);
    bytes.extend(crate_frame(&by_index, 1, GCS));
    bytes.extend(crate_frame(&set("ATT_KP", 7.25), 2, GCS));
    bytes.extend(crate_frame(&set("ATT_KP", 99.0), 3, GCS)); // out of range
    bytes.extend(crate_frame(&set("NO_SUCH", 1.0), 4, GCS)); // unknown: no answer
    feed(&mut link, &bytes, 0, &mut table);
    let values: Vec<_> = replies(&mut link)
        .into_iter()
        .map(|m| match m {
            MavMessage::PARAM_VALUE(v) => (
                String::from(v.param_id.to_str().unwrap()),
                v.param_index,
                v.param_count,
                v.param_value,
            ),
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(
        values,
        [
            (String::from("BAT_CAPACITY"), 2, 3, 5.2),
            (String::from("ATT_KP"), 1, 3, 6.5),
            (String::from("ATT_KP"), 1, 3, 7.25),
            (String::from("ATT_KP"), 1, 3, 7.25),
        ]
    );
    assert_eq!(table.entries[1].1, 7.25);
}

// ---------------------------------------------------------------- commands

fn command_long(command: u16, p1: f32, p2: f32) -> Vec<u8> {
    // Built by hand: `MavCmd` cannot represent ids outside the dialect.
    let mut payload = Vec::new();
    for p in [p1, p2, 0.0, 0.0, 0.0, 0.0, 0.0] {
        payload.extend(p.to_le_bytes());
    }
    payload.extend(command.to_le_bytes());
    payload.extend([1, 1, 0]);
    let mut encoder = FrameEncoder::new(GCS.0, GCS.1);
    encoder
        .send_payload(
            COMMAND_LONG_DATA::ID,
            COMMAND_LONG_DATA::EXTRA_CRC,
            &payload,
        )
        .unwrap();
    encoder.pending().to_vec()
}

fn acks(link: &mut Endpoint) -> Vec<(u16, u8, u8, u8)> {
    let bytes = link.pending_tx().to_vec();
    link.consume_tx(bytes.len());
    let mut parser = FrameParser::new(&ACCEPTED_MESSAGES);
    let mut input = bytes.as_slice();
    let mut out = Vec::new();
    while let Some(frame) = parser.next_frame(&mut input) {
        // Unknown command ids do not fit the crate's `MavCmd`: read the ack payload directly.
        let p = frame.payload;
        let mut b = [0u8; 10];
        b[..p.len()].copy_from_slice(p);
        out.push((u16::from_le_bytes([b[0], b[1]]), b[2], b[8], b[9]));
    }
    out
}

#[test]
fn unsupported_commands_are_acked_unsupported_with_the_command_echoed() {
    let mut table = TestTable::new();
    let mut link = endpoint();
    let do_set_mode = MavCmd::MAV_CMD_DO_SET_MODE as u16;
    let mut bytes = command_long(do_set_mode, 1.0, 0.0);
    bytes.extend(command_long(61_234, 0.0, 0.0)); // not in the dialect at all
    assert!(feed(&mut link, &bytes, 0, &mut table).is_empty());
    assert_eq!(
        acks(&mut link),
        [
            (
                do_set_mode,
                MavResult::MAV_RESULT_UNSUPPORTED as u8,
                GCS.0,
                GCS.1
            ),
            (
                61_234,
                MavResult::MAV_RESULT_UNSUPPORTED as u8,
                GCS.0,
                GCS.1
            ),
        ]
    );
    // The crate reads the in-dialect ack too.
    let mut link = endpoint();
    feed(
        &mut link,
        &command_long(do_set_mode, 1.0, 0.0),
        0,
        &mut table,
    );
    let MavMessage::COMMAND_ACK(ack) = only(replies(&mut link)) else {
        panic!()
    };
    assert_eq!(
        (ack.command, ack.result),
        (
            MavCmd::MAV_CMD_DO_SET_MODE,
            MavResult::MAV_RESULT_UNSUPPORTED
        )
    );
}

#[test]
fn vehicle_commands_wait_for_the_flight_stack_decision() {
    let mut table = TestTable::new();
    let mut link = endpoint();
    let arm = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM as u16;
    let mut bytes = command_long(arm, 1.0, 0.0);
    bytes.extend(command_long(arm, 0.0, command::FORCE_ARM_DISARM_MAGIC));
    bytes.extend(command_long(MavCmd::MAV_CMD_MISSION_START as u16, 0.0, 0.0));
    bytes.extend(command_long(
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH as u16,
        0.0,
        0.0,
    ));
    let events = feed(&mut link, &bytes, 0, &mut table);
    let commands: Vec<_> = events
        .iter()
        .map(|e| match e {
            LinkEvent::Command(p) => p.command(),
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(
        commands,
        [
            Command::Arm { force: false },
            Command::Disarm { force: true },
            Command::StartMission {
                first_item: 0,
                last_item: 0,
                resent: false,
            },
            Command::ReturnToStart,
        ]
    );
    assert!(link.pending_tx().is_empty(), "no ack before the decision");
    let decisions = [
        CommandDecision::Denied,
        CommandDecision::Accepted,
        CommandDecision::TemporarilyRejected,
        CommandDecision::Failed,
    ];
    for (event, decision) in events.into_iter().zip(decisions) {
        let LinkEvent::Command(pending) = event else {
            unreachable!()
        };
        link.acknowledge(pending, decision).unwrap();
    }
    let results: Vec<_> = acks(&mut link).into_iter().map(|a| (a.0, a.1)).collect();
    assert_eq!(
        results,
        [
            (arm, MavResult::MAV_RESULT_DENIED as u8),
            (arm, MavResult::MAV_RESULT_ACCEPTED as u8),
            (
                MavCmd::MAV_CMD_MISSION_START as u16,
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED as u8
            ),
            (
                MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH as u16,
                MavResult::MAV_RESULT_FAILED as u8
            ),
        ]
    );
}

// ---------------------------------------------------------------- missions

fn count(n: u16) -> MISSION_COUNT_DATA {
    MISSION_COUNT_DATA {
        count: n,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }
}

fn item(seq: u16, xyz: [f32; 3]) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        x: (xyz[0] * 1e4) as i32,
        y: (xyz[1] * 1e4) as i32,
        z: xyz[2],
        seq,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_LOCAL_NED,
        autocontinue: 1,
        ..MISSION_ITEM_INT_DATA::DEFAULT
    }
}

fn mission_ack(message: &MavMessage) -> MavMissionResult {
    match message {
        MavMessage::MISSION_ACK(ack) => ack.mavtype,
        other => panic!("{other:?}"),
    }
}

fn requested_seq(message: &MavMessage) -> u16 {
    match message {
        MavMessage::MISSION_REQUEST_INT(request) => request.seq,
        other => panic!("{other:?}"),
    }
}

/// One step of a ground station talking to the mission server.
#[derive(Debug, Clone)]
enum MissionStep {
    Count {
        sender: usize,
        count: u16,
    },
    Item {
        sender: usize,
        seq: u16,
        xyz: [f32; 3],
        nan: bool,
    },
    Tick {
        seconds: u8,
    },
    Clear {
        sender: usize,
    },
}

fn mission_step() -> impl Strategy<Value = MissionStep> {
    prop_oneof![
        1 => (0..2usize, 0..5u16).prop_map(|(sender, count)| MissionStep::Count { sender, count }),
        4 => (0..2usize, 0..5u16, proptest::array::uniform3(-50.0f32..50.0), proptest::bool::weighted(0.05))
            .prop_map(|(sender, seq, xyz, nan)| MissionStep::Item { sender, seq, xyz, nan }),
        1 => (0..4u8).prop_map(|seconds| MissionStep::Tick { seconds }),
        1 => (0..2usize).prop_map(|sender| MissionStep::Clear { sender }),
    ]
}

proptest! {
    /// Any interleaving of uploads from two ground stations, repeated or skipped items,
    /// non-finite heights, timeouts and clears: the stored mission is always the complete
    /// upload that was last accepted (oracle: the items each sender had delivered in order),
    /// never more than MISSION_CAPACITY goals, and never a non-finite one.
    #[test]
    fn stored_mission_is_always_the_last_complete_upload(steps in proptest::collection::vec(mission_step(), 0..80)) {
        use mission::{MISSION_CAPACITY, MissionReply, MissionServer};
        const SENDERS: [(u8, u8); 2] = [GCS, (254, 1)];
        let mut server = MissionServer::default();
        // Per sender: the upload the server is running for it (count, items it stored).
        let mut uploads: [Option<(u16, Vec<[f32; 3]>)>; 2] = [None, None];
        let mut expected: Vec<[f32; 3]> = Vec::new();
        let mut now_us = 0u64;
        for step in steps {
            match step {
                MissionStep::Count { sender, count: n } => {
                    let reply = server.count(&count(n), SENDERS[sender], now_us);
                    let started = matches!(reply, MissionReply::Request(_));
                    // One upload at a time: a new count replaces any other.
                    uploads = [None, None];
                    if started {
                        uploads[sender] = Some((n, Vec::new()));
                    } else if n == 0 && matches!(&reply, MissionReply::Ack(a) if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED) {
                        expected.clear();
                    }
                }
                MissionStep::Item { sender, seq, xyz, nan } => {
                    let z = if nan { f32::NAN } else { xyz[2] };
                    let message = item(seq, [xyz[0], xyz[1], z]);
                    let (_, complete) = server.item(&message, SENDERS[sender], now_us);
                    if let Some((n, stored)) = &mut uploads[sender] {
                        let next = stored.len() as u16;
                        // An item already stored (seq below the next) is a repeat that
                        // crossed the request: ignored whatever it carries, NaN included; only
                        // the requested item is checked, and a skipped one ends the upload.
                        if seq == next && z.is_finite() {
                            stored.push([message.x as f32 / 1e4, message.y as f32 / 1e4, z]);
                            if stored.len() as u16 == *n {
                                expected = stored.clone();
                                uploads[sender] = None;
                            }
                        } else if seq >= next {
                            uploads[sender] = None;
                        }
                    }
                    prop_assert_eq!(complete, server.mission().len() == expected.len() && complete);
                }
                MissionStep::Tick { seconds } => {
                    now_us += u64::from(seconds) * 1_000_000;
                    server.tick(now_us);
                    if !server.is_receiving() {
                        uploads = [None, None];
                    }
                }
                MissionStep::Clear { sender } => {
                    server.clear(MavMissionType::MAV_MISSION_TYPE_MISSION, SENDERS[sender]);
                    uploads = [None, None];
                    expected.clear();
                }
            }
            let stored: Vec<[f32; 3]> = server.mission().iter().map(|w| w.position).collect();
            prop_assert!(stored.len() <= MISSION_CAPACITY);
            prop_assert!(stored.iter().all(|p| p[2].is_finite()));
            prop_assert_eq!(&stored, &expected);
        }
    }
}

#[test]
fn mission_upload_and_download_round_trip() {
    let mut table = TestTable::new();
    let mut link = endpoint();
    let goals = [[12.5, -3.0, 4.0], [20.0, 1.0001, 6.5]];
    feed(&mut link, &crate_frame(&count(2), 0, GCS), 0, &mut table);
    let mut uploaded = false;
    loop {
        let reply = replies(&mut link);
        let [message] = reply.as_slice() else {
            panic!("{reply:?}")
        };
        if let MavMessage::MISSION_ACK(ack) = message {
            assert_eq!(ack.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
            assert_eq!((ack.target_system, ack.target_component), GCS);
            break;
        }
        let seq = requested_seq(message);
        let events = feed(
            &mut link,
            &crate_frame(&item(seq, goals[usize::from(seq)]), 1, GCS),
            0,
            &mut table,
        );
        uploaded |= events == [LinkEvent::MissionUploaded];
    }
    assert!(uploaded);
    let stored: Vec<_> = link.mission().iter().map(|w| w.position).collect();
    for (stored, goal) in stored.iter().zip(goals) {
        for (s, g) in stored.iter().zip(goal) {
            assert!((s - g).abs() < 1e-4, "{stored:?} vs {goal:?}");
        }
    }
    // Download as QGroundControl does.
    let list = MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    };
    feed(&mut link, &crate_frame(&list, 2, GCS), 0, &mut table);
    let MavMessage::MISSION_COUNT(c) = only(replies(&mut link)) else {
        panic!()
    };
    assert_eq!(c.count, 2);
    for seq in 0..2u16 {
        let request = MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        };
        feed(&mut link, &crate_frame(&request, 3, GCS), 0, &mut table);
        let MavMessage::MISSION_ITEM_INT(got) = only(replies(&mut link)) else {
            panic!()
        };
        let sent = item(seq, goals[usize::from(seq)]);
        assert_eq!(
            (got.seq, got.x, got.y, got.z, got.frame, got.command),
            (sent.seq, sent.x, sent.y, sent.z, sent.frame, sent.command)
        );
    }
    // Fence lists are empty.
    let fence = MISSION_REQUEST_LIST_DATA {
        mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        ..list
    };
    feed(&mut link, &crate_frame(&fence, 4, GCS), 0, &mut table);
    let MavMessage::MISSION_COUNT(c) = only(replies(&mut link)) else {
        panic!()
    };
    assert_eq!(
        (c.count, c.mission_type),
        (0, MavMissionType::MAV_MISSION_TYPE_FENCE)
    );
}

#[test]
fn mission_upload_errors_are_acked() {
    let mut table = TestTable::new();
    // Too many items.
    let mut link = endpoint();
    feed(
        &mut link,
        &crate_frame(&count(MISSION_CAPACITY as u16 + 1), 0, GCS),
        0,
        &mut table,
    );
    assert_eq!(
        mission_ack(&replies(&mut link)[0]),
        MavMissionResult::MAV_MISSION_NO_SPACE
    );
    // Wrong sequence number.
    feed(&mut link, &crate_frame(&count(2), 0, GCS), 0, &mut table);
    assert_eq!(requested_seq(&replies(&mut link)[0]), 0);
    feed(
        &mut link,
        &crate_frame(&item(1, [0.0; 3]), 1, GCS),
        0,
        &mut table,
    );
    assert_eq!(
        mission_ack(&replies(&mut link)[0]),
        MavMissionResult::MAV_MISSION_INVALID_SEQUENCE
    );
    // Unsupported frame and command.
    for (bad, expected) in [
        (
            // A body frame has no fixed point (the global frames are read, link::global).
            MISSION_ITEM_INT_DATA {
                frame: MavFrame::MAV_FRAME_BODY_FRD,
                ..item(0, [0.0; 3])
            },
            MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
        ),
        (
            MISSION_ITEM_INT_DATA {
                command: MavCmd::MAV_CMD_NAV_LOITER_TIME,
                ..item(0, [0.0; 3])
            },
            MavMissionResult::MAV_MISSION_UNSUPPORTED,
        ),
    ] {
        feed(&mut link, &crate_frame(&count(1), 0, GCS), 0, &mut table);
        replies(&mut link);
        feed(&mut link, &crate_frame(&bad, 1, GCS), 0, &mut table);
        assert_eq!(mission_ack(&replies(&mut link)[0]), expected);
    }
    assert!(
        link.mission().is_empty(),
        "failed uploads leave the stored mission"
    );
}

#[test]
fn mission_requests_are_repeated_then_cancelled_on_timeout() {
    let mut table = TestTable::new();
    let mut link = endpoint();
    feed(&mut link, &crate_frame(&count(3), 0, GCS), 0, &mut table);
    assert_eq!(requested_seq(&replies(&mut link)[0]), 0);
    feed(
        &mut link,
        &crate_frame(&item(0, [1.0, 2.0, 3.0]), 1, GCS),
        10,
        &mut table,
    );
    assert_eq!(requested_seq(&replies(&mut link)[0]), 1);
    let mut now = 10;
    link.tick(now + mission::ITEM_TIMEOUT_US - 1, &table);
    assert!(
        replies(&mut link).is_empty(),
        "no repeat before the timeout"
    );
    for _ in 0..mission::MAX_RETRIES {
        now += mission::ITEM_TIMEOUT_US;
        link.tick(now, &table);
        assert_eq!(requested_seq(&replies(&mut link)[0]), 1);
    }
    now += mission::ITEM_TIMEOUT_US;
    link.tick(now, &table);
    assert_eq!(
        mission_ack(&replies(&mut link)[0]),
        MavMissionResult::MAV_MISSION_OPERATION_CANCELLED
    );
}

// ---------------------------------------------------------------- telemetry

#[test]
fn telemetry_reports_state_and_battery_in_mavlink_units() {
    let mut link = endpoint();
    let snapshot = TelemetrySnapshot {
        time_boot_ms: 42,
        state: FlightState::ReturnToStart,
        attitude: [1.0, 0.0, 0.0, 0.0],
        battery: telemetry::BatteryTelemetry {
            voltage: 15.2,
            current: 12.5,
            charge_consumed_ah: 0.75,
            energy_consumed_j: 40_550.0,
            remaining: Some(0.6),
        },
        ..TelemetrySnapshot::default()
    };
    let planner = PlannerTelemetry {
        medium: AqwuaMedium::AQWUA_MEDIUM_WATER,
        state: AqwuaPlannerState::AQWUA_PLANNER_STATE_FOLLOWING,
        remaining_energy_j: 900.0,
        remaining_length_m: 12.0,
        replans: 3,
    };
    link.send_telemetry(&snapshot, Some(&planner)).unwrap();
    link.report(MavSeverity::MAV_SEVERITY_WARNING, "entering water")
        .unwrap();
    link.tick(0, &TestTable::new());
    let messages = replies(&mut link);
    assert_eq!(messages.len(), 7);
    let MavMessage::HEARTBEAT(hb) = &messages[0] else {
        panic!()
    };
    assert_eq!(
        (hb.mavtype, hb.autopilot, hb.custom_mode, hb.system_status),
        (
            MavType::MAV_TYPE_QUADROTOR,
            MavAutopilot::MAV_AUTOPILOT_GENERIC,
            FlightState::ReturnToStart as u32,
            MavState::MAV_STATE_ACTIVE
        )
    );
    assert!(hb.base_mode.contains(
        MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
            | MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    ));
    let MavMessage::BATTERY_STATUS(battery) = &messages[4] else {
        panic!()
    };
    assert_eq!(
        (
            battery.energy_consumed,
            battery.current_consumed,
            battery.current_battery,
            battery.voltages[0],
            battery.battery_remaining
        ),
        (405, 750, 1250, 15200, 60)
    );
    let MavMessage::AQWUA_PLANNER_STATUS(status) = &messages[5] else {
        panic!()
    };
    assert_eq!(
        (status.medium, status.remaining_length, status.replans),
        (AqwuaMedium::AQWUA_MEDIUM_WATER, 12.0, 3)
    );
    let MavMessage::STATUSTEXT(text) = &messages[6] else {
        panic!()
    };
    assert_eq!(
        (text.severity, text.text.to_str().unwrap()),
        (MavSeverity::MAV_SEVERITY_WARNING, "entering water")
    );
    let disarmed = TelemetrySnapshot {
        state: FlightState::Standby,
        ..snapshot
    };
    assert!(
        !telemetry::heartbeat(&disarmed)
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
    );
}

#[test]
fn status_queue_is_bounded() {
    let mut link = endpoint();
    for _ in 0..telemetry::STATUS_QUEUE_CAPACITY {
        link.report(MavSeverity::MAV_SEVERITY_INFO, "event")
            .unwrap();
    }
    assert_eq!(
        link.report(MavSeverity::MAV_SEVERITY_INFO, "lost"),
        Err(StatusQueueFull)
    );
    assert_eq!(link.stats().status_dropped, 1);
}

// ---------------------------------------------------------------- parser robustness

/// Valid frames of several accepted messages, encoded by the crate.
fn sample_frames() -> Vec<Vec<u8>> {
    let mut frames = std::vec![
        crate_frame(&HEARTBEAT_DATA::DEFAULT, 1, GCS),
        crate_frame(
            &PARAM_REQUEST_LIST_DATA {
                target_system: 9,
                target_component: 9
            },
            2,
            GCS
        ),
        crate_frame(
            &HIL_SENSOR_DATA {
                time_usec: 77,
                xacc: 3.5,
                ..HIL_SENSOR_DATA::DEFAULT
            },
            3,
            GCS
        ),
        crate_frame(
            &AQWUA_RANGE_SCAN_DATA {
                time_usec: 8,
                ranges: [2.5; 26],
                hit_mask: 7
            },
            4,
            GCS
        ),
        crate_frame(
            &AQWUA_DEPTH_DATA {
                time_usec: 9,
                depth: 0.5
            },
            5,
            GCS
        ),
    ];
    frames.push(crate_frame_v1(&HEARTBEAT_DATA::DEFAULT, 6, GCS));
    frames
}

fn parse_all(parser: &mut FrameParser, bytes: &[u8]) -> Vec<Vec<u8>> {
    let mut input = bytes;
    let mut payloads = Vec::new();
    while let Some(frame) = parser.next_frame(&mut input) {
        payloads.push(frame.payload.to_vec());
    }
    payloads
}

fn payload_of(frame: &[u8]) -> Vec<u8> {
    let header = if frame[0] == 0xFD { 10 } else { 6 };
    frame[header..header + usize::from(frame[1])].to_vec()
}

fn accounted(parser: &FrameParser) -> u32 {
    let s = parser.stats();
    s.bytes_in_frames + s.bytes_discarded + parser.buffered() as u32
}

#[derive(Debug, Clone)]
enum Piece {
    Garbage(Vec<u8>),
    Intact(usize),
    Corrupted(usize, usize, u8),
    Truncated(usize, usize),
}

fn piece() -> impl Strategy<Value = Piece> {
    prop_oneof![
        proptest::collection::vec(any::<u8>(), 0..40).prop_map(Piece::Garbage),
        (0..6usize).prop_map(Piece::Intact),
        (0..6usize, any::<usize>(), 1..=255u8).prop_map(|(f, at, x)| Piece::Corrupted(f, at, x)),
        (0..6usize, any::<usize>()).prop_map(|(f, at)| Piece::Truncated(f, at)),
    ]
}

proptest! {
    #[test]
    fn random_bytes_never_panic_and_every_byte_is_accounted(bytes in proptest::collection::vec(any::<u8>(), 0..2000), chunk in 1..64usize) {
        let mut link = endpoint();
        let mut table = TestTable::new();
        for part in bytes.chunks(chunk) {
            feed(&mut link, part, 0, &mut table);
            link.consume_tx(link.pending_tx().len());
        }
        let s = link.stats().parser;
        prop_assert!(s.bytes_in_frames + s.bytes_discarded <= bytes.len() as u32);
        prop_assert!(bytes.len() as u32 - (s.bytes_in_frames + s.bytes_discarded) < frame::MAX_FRAME_LEN as u32);
    }

    #[test]
    fn frames_after_garbage_without_magic_bytes_are_all_recovered(
        garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>().prop_filter("no magic", |b| *b != 0xFD && *b != 0xFE), 0..50), 1..12),
        picks in proptest::collection::vec(0..6usize, 1..12),
    ) {
        let frames = sample_frames();
        let mut stream = Vec::new();
        let mut expected = Vec::new();
        let mut garbage_len = 0;
        for (g, &f) in garbage.iter().zip(&picks) {
            stream.extend(g);
            garbage_len += g.len();
            stream.extend(&frames[f]);
            expected.push(payload_of(&frames[f]));
        }
        let mut parser = FrameParser::new(&ACCEPTED_MESSAGES);
        let got = parse_all(&mut parser, &stream);
        prop_assert_eq!(&got, &expected);
        prop_assert_eq!(parser.stats().bytes_discarded as usize, garbage_len);
        prop_assert_eq!(accounted(&parser) as usize, stream.len());
    }

    #[test]
    fn corrupted_and_truncated_frames_never_hide_intact_ones(pieces in proptest::collection::vec(piece(), 1..30)) {
        let frames = sample_frames();
        let mut stream = Vec::new();
        let mut intact = Vec::new();
        for piece in &pieces {
            match piece {
                Piece::Garbage(g) => stream.extend(g),
                Piece::Intact(f) => {
                    stream.extend(&frames[*f]);
                    intact.push(payload_of(&frames[*f]));
                }
                Piece::Corrupted(f, at, x) => {
                    let mut frame = frames[*f].clone();
                    let at = at % frame.len();
                    frame[at] ^= x;
                    stream.extend(frame);
                }
                Piece::Truncated(f, at) => stream.extend(&frames[*f][..at % frames[*f].len()]),
            }
        }
        // A truncated candidate waits for as many bytes as its header claims, possibly
        // holding the frames after it; a frame's worth of filler decides it.
        stream.extend([0u8; frame::MAX_FRAME_LEN]);
        let mut parser = FrameParser::new(&ACCEPTED_MESSAGES);
        let got = parse_all(&mut parser, &stream);
        prop_assert_eq!(accounted(&parser) as usize, stream.len());
        // Every intact frame comes out, in order, as a subsequence of what was decoded. Extra
        // frames can only come from a corrupted byte that turned into another valid frame
        // (e.g. a flipped sequence number); when there are none the match is exact.
        let mut rest = got.iter();
        for frame in &intact {
            prop_assert!(rest.any(|g| g == frame), "intact frame lost: {:?}", frame);
        }
        let s = parser.stats();
        prop_assert_eq!(s.frames as usize, got.len());
    }
}

/// Writes the committed seed corpus of the `mavlink_endpoint` fuzz target
/// (`cargo test -p firmware --lib link::tests::write_fuzz_seed_corpus -- --ignored`).
#[test]
#[ignore = "regenerates fuzz/corpus/mavlink_endpoint"]
fn write_fuzz_seed_corpus() {
    let dir =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/mavlink_endpoint");
    std::fs::create_dir_all(&dir).unwrap();
    let mut seeds: Vec<(&str, Vec<u8>)> = Vec::new();
    for (i, frame) in sample_frames().into_iter().enumerate() {
        let name = [
            "heartbeat",
            "param_request_list",
            "hil_sensor",
            "range_scan",
            "depth",
            "heartbeat_v1",
        ][i];
        seeds.push((name, frame));
    }
    let mut upload = crate_frame(&count(1), 0, GCS);
    upload.extend(crate_frame(&item(0, [1.0, 2.0, 3.0]), 1, GCS));
    seeds.push(("mission_upload", upload));
    seeds.push((
        "arm",
        command_long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM as u16, 1.0, 0.0),
    ));
    let set = PARAM_SET_DATA {
        param_value: 3.0,
        target_system: 1,
        target_component: 1,
        param_id: CharArray::from("GAIN_A"),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    };
    seeds.push(("param_set", crate_frame(&set, 2, GCS)));
    for (name, frame) in seeds {
        // First byte: the fuzz target's chunk size.
        let mut seed = std::vec![64u8];
        seed.extend(frame);
        std::fs::write(dir.join(name), seed).unwrap();
    }
}
