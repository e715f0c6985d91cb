//! Tests of MAVLink 2 signing against an independent implementation: Python's `hashlib` signs
//! and verifies frames at test time (the spec's construction written out in Python), and the
//! frames themselves come from the `mavlink` crate's encoder.
//! Test code only: the parent declares this module under #[cfg(test)].

extern crate std;

use std::process::Command;
use std::string::String;
use std::vec::Vec;

use shared::mavlink::aqwua::*;
use shared::mavlink::mavlink_core::{MAVLinkV2MessageRaw, MavlinkReader, calculate_crc};
use shared::mavlink::{MavHeader, MavMessage, MessageData};

use super::signing::*;
use super::*;

const GCS: (u8, u8) = (255, 190);
const KEY: [u8; SECRET_KEY_LEN] = *b"aqwua-signing-test-key-32-bytes!";
const OTHER_KEY: [u8; SECRET_KEY_LEN] = *b"a-different-key-of-thirty-two-b!";
/// 2026-01-01 in signing units, roughly: any plausible wall-clock time.
const START_TIMESTAMP: u64 = 350_000_000_000_000 / TIMESTAMP_UNIT_US;

/// The oracle: `sign KEY LINK TS FRAME` prints the signed frame; `verify KEY FRAME...`
/// prints `link timestamp ok|bad` per frame; `epoch` prints 2015-01-01 in Unix microseconds.
const ORACLE: &str = r#"
import datetime, hashlib, sys
mode = sys.argv[1]
if mode == "epoch":
    t = datetime.datetime(2015, 1, 1, tzinfo=datetime.timezone.utc)
    print(int(t.timestamp()) * 1000000)
elif mode == "sign":
    key, link, ts, frame = bytes.fromhex(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), bytes.fromhex(sys.argv[5])
    tail = bytes([link]) + ts.to_bytes(6, "little")
    print((frame + tail + hashlib.sha256(key + frame + tail).digest()[:6]).hex())
else:
    key = bytes.fromhex(sys.argv[2])
    for f in sys.argv[3:]:
        frame = bytes.fromhex(f)
        ok = frame[2] & 1 and hashlib.sha256(key + frame[:-6]).digest()[:6] == frame[-6:]
        print(frame[-13], int.from_bytes(frame[-12:-6], "little"), "ok" if ok else "bad")
"#;

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| std::format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Vec<u8> {
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).unwrap())
        .collect()
}

fn oracle(args: &[String]) -> String {
    let out = Command::new("python3")
        .args(["-c", ORACLE])
        .args(args)
        .output()
        .expect("python3 is required for the signing oracle");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// A frame of the `mavlink` crate with the signed flag set (checksum recomputed), signed by
/// the oracle.
fn oracle_signed<M: MessageData>(
    message: &M,
    sender: (u8, u8),
    key: &[u8; SECRET_KEY_LEN],
    link_id: u8,
    timestamp: u64,
) -> Vec<u8> {
    let mut frame = unsigned(message, sender);
    frame[2] |= frame::INCOMPAT_FLAG_SIGNED;
    let crc_end = frame.len() - frame::CHECKSUM_LEN;
    let crc = calculate_crc(&frame[1..crc_end], M::EXTRA_CRC);
    frame[crc_end..].copy_from_slice(&crc.to_le_bytes());
    let signed = oracle(&[
        "sign".into(),
        hex(key),
        std::format!("{link_id}"),
        std::format!("{timestamp}"),
        hex(&frame),
    ]);
    unhex(signed.trim())
}

fn unsigned<M: MessageData>(message: &M, sender: (u8, u8)) -> Vec<u8> {
    let header = MavHeader {
        system_id: u32::from(sender.0),
        component_id: sender.1,
        sequence: 0,
    };
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_data(header, message);
    raw.raw_bytes().to_vec()
}

/// (link id, timestamp, signature valid) of each frame, per the oracle.
fn oracle_verify(key: &[u8; SECRET_KEY_LEN], frames: &[Vec<u8>]) -> Vec<(u8, u64, bool)> {
    let mut args = std::vec!["verify".into(), hex(key)];
    args.extend(frames.iter().map(|f| hex(f)));
    oracle(&args)
        .lines()
        .map(|line| {
            let parts: Vec<&str> = line.split(' ').collect();
            (
                parts[0].parse().unwrap(),
                parts[1].parse().unwrap(),
                parts[2] == "ok",
            )
        })
        .collect()
}

/// One parameter, so that a PARAM_SET shows whether it was obeyed.
struct OneParam(f32);

impl ParameterTable for OneParam {
    fn count(&self) -> u16 {
        1
    }
    fn name(&self, index: u16) -> Option<&str> {
        (index == 0).then_some("AIR_VC")
    }
    fn get(&self, index: u16) -> Option<f32> {
        (index == 0).then_some(self.0)
    }
    fn index_of(&self, name: &str) -> Option<u16> {
        (name == "AIR_VC").then_some(0)
    }
    fn set(&mut self, index: u16, value: f32) -> Result<f32, ParamError> {
        if index != 0 {
            return Err(ParamError::UnknownIndex);
        }
        self.0 = value;
        Ok(value)
    }
}

fn keyed_endpoint() -> Endpoint {
    let mut endpoint = Endpoint::new(VEHICLE_SYSTEM_ID, AUTOPILOT_COMPONENT_ID);
    endpoint.set_signing_key(Some(SecretKey::new(KEY)), START_TIMESTAMP);
    endpoint
}

fn feed(
    endpoint: &mut Endpoint,
    bytes: &[u8],
    now_us: u64,
    table: &mut OneParam,
) -> Vec<LinkEvent> {
    let mut input = bytes;
    let mut events = Vec::new();
    while let Some(event) = endpoint.receive(&mut input, now_us, table) {
        events.push(event);
    }
    events
}

/// The whole frames in the transmit buffer, drained.
fn sent_frames(endpoint: &mut Endpoint) -> Vec<Vec<u8>> {
    let bytes = endpoint.pending_tx().to_vec();
    endpoint.consume_tx(bytes.len());
    let mut frames = Vec::new();
    let mut rest = bytes.as_slice();
    while !rest.is_empty() {
        assert_eq!(rest[0], shared::mavlink::MAGIC_V2);
        let signature = if rest[2] & frame::INCOMPAT_FLAG_SIGNED != 0 {
            SIGNATURE_LEN
        } else {
            0
        };
        let len = frame::V2_HEADER_LEN + usize::from(rest[1]) + frame::CHECKSUM_LEN + signature;
        frames.push(rest[..len].to_vec());
        rest = &rest[len..];
    }
    frames
}

fn messages(frames: &[Vec<u8>]) -> Vec<MavMessage> {
    let bytes = frames.concat();
    let mut reader = MavlinkReader::new(bytes.as_slice());
    let mut out = Vec::new();
    while let Ok((_, message)) = reader.read_any_message::<MavMessage>() {
        out.push(message);
    }
    out
}

fn arm() -> COMMAND_LONG_DATA {
    COMMAND_LONG_DATA {
        target_system: VEHICLE_SYSTEM_ID,
        target_component: AUTOPILOT_COMPONENT_ID,
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        param1: 1.0,
        ..COMMAND_LONG_DATA::DEFAULT
    }
}

fn param_set(value: f32) -> PARAM_SET_DATA {
    let mut param_id = [0u8; 16];
    param_id[..6].copy_from_slice(b"AIR_VC");
    PARAM_SET_DATA {
        target_system: VEHICLE_SYSTEM_ID,
        target_component: AUTOPILOT_COMPONENT_ID,
        param_id: param_id.into(),
        param_value: value,
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    }
}

fn mission_count() -> MISSION_COUNT_DATA {
    MISSION_COUNT_DATA {
        target_system: VEHICLE_SYSTEM_ID,
        target_component: AUTOPILOT_COMPONENT_ID,
        count: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        ..MISSION_COUNT_DATA::DEFAULT
    }
}

fn setup_signing(key: [u8; SECRET_KEY_LEN], initial_timestamp: u64) -> SETUP_SIGNING_DATA {
    SETUP_SIGNING_DATA {
        target_system: VEHICLE_SYSTEM_ID,
        target_component: AUTOPILOT_COMPONENT_ID,
        secret_key: key,
        initial_timestamp,
    }
}

fn is_command(events: &[LinkEvent]) -> bool {
    matches!(events, [LinkEvent::Command(_)])
}

#[test]
fn the_signing_epoch_is_2015_per_the_oracle() {
    let epoch: u64 = oracle(&["epoch".into()]).trim().parse().unwrap();
    assert_eq!(SIGNING_EPOCH_UNIX_US, epoch);
    assert_eq!(timestamp_from_unix_us(epoch + 25), 2);
    assert_eq!(timestamp_from_unix_us(epoch - 1), 0);
}

#[test]
fn signed_telemetry_verifies_with_the_oracle_and_its_timestamps_increase() {
    let mut endpoint = keyed_endpoint();
    let mut table = OneParam(0.5);
    let snapshot = TelemetrySnapshot::default();
    let mut frames = Vec::new();
    // Three rounds within one timestamp unit, then rounds 1 ms apart.
    for now_us in [0, 3, 6, 1000, 2000, 3000] {
        endpoint.tick(now_us, &table);
        endpoint.send_telemetry(&snapshot, None).unwrap();
        frames.extend(sent_frames(&mut endpoint));
    }
    assert!(frames.len() >= 30);
    let verdicts = oracle_verify(&KEY, &frames);
    assert_eq!(verdicts.len(), frames.len());
    assert!(
        verdicts
            .iter()
            .all(|&(link, _, ok)| ok && link == VEHICLE_LINK_ID)
    );
    let stamps: Vec<u64> = verdicts.iter().map(|v| v.1).collect();
    assert!(stamps.windows(2).all(|w| w[0] < w[1]), "{stamps:?}");
    assert!(stamps[0] >= START_TIMESTAMP);
    // 3 ms of boot time moved the clock 300 units past the start.
    assert!(*stamps.last().unwrap() >= START_TIMESTAMP + 300);
    // The wrong key does not verify them.
    assert!(oracle_verify(&OTHER_KEY, &frames).iter().all(|v| !v.2));
    // The mavlink crate's reader still decodes the signed frames.
    assert_eq!(messages(&frames).len(), frames.len());
    // A PARAM_SET answer is signed as well.
    let set = oracle_signed(&param_set(0.8), GCS, &KEY, 0, START_TIMESTAMP + 400);
    feed(&mut endpoint, &set, 4000, &mut table);
    let answer = sent_frames(&mut endpoint);
    assert_eq!(answer.len(), 1);
    assert!(oracle_verify(&KEY, &answer)[0].2);
}

#[test]
fn frames_signed_by_the_oracle_are_obeyed() {
    let mut endpoint = keyed_endpoint();
    let mut table = OneParam(0.5);
    let t = START_TIMESTAMP + 10;
    let events = feed(
        &mut endpoint,
        &oracle_signed(&arm(), GCS, &KEY, 0, t),
        0,
        &mut table,
    );
    assert!(is_command(&events), "{events:?}");
    feed(
        &mut endpoint,
        &oracle_signed(&param_set(0.8), GCS, &KEY, 0, t + 1),
        0,
        &mut table,
    );
    assert_eq!(table.0, 0.8);
    sent_frames(&mut endpoint);
    feed(
        &mut endpoint,
        &oracle_signed(&mission_count(), GCS, &KEY, 0, t + 2),
        0,
        &mut table,
    );
    let replies = messages(&sent_frames(&mut endpoint));
    assert!(
        matches!(replies.as_slice(), [MavMessage::MISSION_REQUEST_INT(r)] if r.seq == 0),
        "{replies:?}"
    );
    let stats = endpoint.stats().signing;
    assert_eq!((stats.accepted, stats.refused()), (3, 0));
}

#[test]
fn unsigned_wrongly_signed_and_replayed_frames_are_refused_and_counted() {
    let mut endpoint = keyed_endpoint();
    let mut table = OneParam(0.5);
    let t = START_TIMESTAMP + 10;
    // Unsigned: command, parameter set, mission upload.
    assert!(feed(&mut endpoint, &unsigned(&arm(), GCS), 0, &mut table).is_empty());
    feed(
        &mut endpoint,
        &unsigned(&param_set(0.8), GCS),
        0,
        &mut table,
    );
    feed(
        &mut endpoint,
        &unsigned(&mission_count(), GCS),
        0,
        &mut table,
    );
    // Wrong key.
    let forged = oracle_signed(&arm(), GCS, &OTHER_KEY, 0, t);
    assert!(feed(&mut endpoint, &forged, 0, &mut table).is_empty());
    feed(
        &mut endpoint,
        &oracle_signed(&param_set(0.8), GCS, &OTHER_KEY, 0, t),
        0,
        &mut table,
    );
    assert_eq!(table.0, 0.5);
    assert!(
        sent_frames(&mut endpoint).is_empty(),
        "a refused frame got an answer"
    );
    // A tampered payload under a valid signature.
    let mut tampered = oracle_signed(&param_set(0.1), GCS, &KEY, 0, t);
    tampered[frame::V2_HEADER_LEN] ^= 0x40;
    let crc_end = tampered.len() - SIGNATURE_LEN - frame::CHECKSUM_LEN;
    let crc = calculate_crc(&tampered[1..crc_end], PARAM_SET_DATA::EXTRA_CRC);
    tampered[crc_end..crc_end + 2].copy_from_slice(&crc.to_le_bytes());
    feed(&mut endpoint, &tampered, 0, &mut table);
    assert_eq!(table.0, 0.5);
    let stats = endpoint.stats().signing;
    assert_eq!((stats.unsigned, stats.bad_signature), (3, 3));
    // Replay: the same signed frame twice, then an older timestamp on the same stream.
    let good = oracle_signed(&arm(), GCS, &KEY, 0, t + 5);
    assert!(is_command(&feed(&mut endpoint, &good, 0, &mut table)));
    assert!(feed(&mut endpoint, &good, 0, &mut table).is_empty());
    let older = oracle_signed(&arm(), GCS, &KEY, 0, t + 4);
    assert!(feed(&mut endpoint, &older, 0, &mut table).is_empty());
    // A new stream (another link id) more than a minute behind the clock is a replay too;
    // within the minute it is accepted.
    let stale = oracle_signed(&arm(), GCS, &KEY, 1, t - NEW_STREAM_WINDOW - 20);
    assert!(feed(&mut endpoint, &stale, 0, &mut table).is_empty());
    let recent = oracle_signed(&arm(), GCS, &KEY, 2, t - NEW_STREAM_WINDOW + 20);
    assert!(is_command(&feed(&mut endpoint, &recent, 0, &mut table)));
    let stats = endpoint.stats().signing;
    assert_eq!((stats.replayed, stats.accepted), (3, 2));
    assert_eq!(stats.refused(), 9);
}

/// A signed COMMAND_LONG from (255, `component`) on link `link` at `timestamp`, signed by
/// the firmware's own signer (the oracle tests cover the signature itself).
fn signed_by_us(component: u8, link: u8, timestamp: u64) -> Vec<u8> {
    let mut signer = Signer::new(SecretKey::new(KEY), link, timestamp);
    let mut frame = unsigned(&arm(), (255, component));
    frame[2] |= frame::INCOMPAT_FLAG_SIGNED;
    let crc_end = frame.len() - frame::CHECKSUM_LEN;
    let crc = calculate_crc(&frame[1..crc_end], COMMAND_LONG_DATA::EXTRA_CRC);
    frame[crc_end..].copy_from_slice(&crc.to_le_bytes());
    let trailer = signer.sign(&frame);
    frame.extend_from_slice(&trailer);
    frame
}

fn keyed_verifier() -> Verifier {
    let mut verifier = Verifier::new();
    verifier.set_key(Some(SecretKey::new(KEY)), START_TIMESTAMP);
    verifier
}

#[test]
fn a_full_stream_table_evicts_its_least_recently_used_stream() {
    let mut verifier = keyed_verifier();
    let t = START_TIMESTAMP + 100;
    for component in 0..STREAM_CAPACITY as u8 {
        let frame = signed_by_us(component, 0, t + u64::from(component));
        assert_eq!(verifier.check(&frame, true, 255, component), Ok(()));
    }
    // Stream 0 is used again, so stream 1 is now the least recently used.
    let again = signed_by_us(0, 0, t + 50);
    assert_eq!(verifier.check(&again, true, 255, 0), Ok(()));
    let newcomer = STREAM_CAPACITY as u8;
    let frame = signed_by_us(newcomer, 0, t + 60);
    assert_eq!(verifier.check(&frame, true, 255, newcomer), Ok(()));
    assert_eq!(verifier.stats().streams_evicted, 1);
    // Stream 0 was kept: its old frame is still a replay on its stream.
    assert_eq!(verifier.check(&again, true, 255, 0), Err(Refusal::Replay));
    // Stream 1 was evicted: replaying its last frame opens a new stream, but the frame is not
    // above the floor the eviction left, so it is still a replay.
    let evicted = signed_by_us(1, 0, t + 1);
    assert_eq!(verifier.check(&evicted, true, 255, 1), Err(Refusal::Replay));
    // Stream 1 with a fresh timestamp is welcome back (evicting stream 2).
    let back = signed_by_us(1, 0, t + 70);
    assert_eq!(verifier.check(&back, true, 255, 1), Ok(()));
    assert_eq!(verifier.stats().streams_evicted, 2);
    assert_eq!(verifier.stats().refused(), 2);
}

#[test]
fn a_ground_station_that_reconnects_on_a_new_link_id_every_time_is_never_locked_out() {
    // pymavlink's setup_signing picks a new link id on every call: 100 reconnects, each a new
    // stream, are all accepted (the table evicts the oldest).
    let mut verifier = keyed_verifier();
    for reconnect in 0..100u64 {
        let link = (reconnect % 256) as u8;
        let frame = signed_by_us(190, link, START_TIMESTAMP + 1 + reconnect);
        assert_eq!(
            verifier.check(&frame, true, 255, 190),
            Ok(()),
            "{reconnect}"
        );
    }
    assert_eq!(verifier.stats().accepted, 100);
    assert_eq!(
        verifier.stats().streams_evicted,
        100 - STREAM_CAPACITY as u32
    );
}

#[test]
fn a_timestamp_near_the_end_of_the_field_is_refused_and_the_link_lives_on() {
    let mut verifier = keyed_verifier();
    let far = signed_by_us(190, 3, MAX_TIMESTAMP - 5);
    assert_eq!(
        verifier.check(&far, true, 255, 190),
        Err(Refusal::FutureTimestamp)
    );
    assert_eq!(verifier.timestamp(), START_TIMESTAMP);
    // More than a day ahead of the synchronised clock: refused too; within the day: accepted.
    let jump = signed_by_us(190, 4, START_TIMESTAMP + FORWARD_JUMP_LIMIT + 1);
    assert_eq!(
        verifier.check(&jump, true, 255, 190),
        Err(Refusal::FutureTimestamp)
    );
    let ahead = signed_by_us(190, 5, START_TIMESTAMP + FORWARD_JUMP_LIMIT);
    assert_eq!(verifier.check(&ahead, true, 255, 190), Ok(()));
    assert_eq!(verifier.stats().future_timestamp, 2);
    // The ground station's ordinary frames keep working on its stream.
    let next = signed_by_us(190, 5, START_TIMESTAMP + FORWARD_JUMP_LIMIT + 10);
    assert_eq!(verifier.check(&next, true, 255, 190), Ok(()));
}

#[test]
fn a_key_restored_at_boot_lets_the_first_signed_frame_set_the_clock() {
    // The vehicle was off for a month: the stored timestamp is far behind the ground
    // station's clock. Unsynchronised, the first correctly signed frame moves the clock.
    let mut verifier = Verifier::new();
    verifier.restore_key(SecretKey::new(KEY), START_TIMESTAMP);
    assert!(!verifier.synchronised());
    let month = 30 * FORWARD_JUMP_LIMIT;
    let first = signed_by_us(190, 0, START_TIMESTAMP + month);
    assert_eq!(verifier.check(&first, true, 255, 190), Ok(()));
    assert!(verifier.synchronised());
    assert_eq!(verifier.timestamp(), START_TIMESTAMP + month);
    // From then on the forward bound holds.
    let jump = signed_by_us(190, 0, START_TIMESTAMP + month + FORWARD_JUMP_LIMIT + 1);
    assert_eq!(
        verifier.check(&jump, true, 255, 190),
        Err(Refusal::FutureTimestamp)
    );
    // The ceiling holds even unsynchronised.
    let mut fresh = Verifier::new();
    fresh.restore_key(SecretKey::new(KEY), START_TIMESTAMP);
    let beyond = signed_by_us(190, 0, TIMESTAMP_CEILING);
    assert_eq!(
        fresh.check(&beyond, true, 255, 190),
        Err(Refusal::FutureTimestamp)
    );
}

#[test]
fn setup_signing_installs_the_first_key_then_must_be_signed() {
    let mut endpoint = Endpoint::new(VEHICLE_SYSTEM_ID, AUTOPILOT_COMPONENT_ID);
    // A cable on the bench: keys may be installed over this link.
    endpoint.set_link_trusted(true);
    let mut table = OneParam(0.5);
    // No key: unsigned frames are obeyed as without signing.
    assert!(is_command(&feed(
        &mut endpoint,
        &unsigned(&arm(), GCS),
        0,
        &mut table
    )));
    // First key, unsigned SETUP_SIGNING: installed.
    let install = unsigned(&setup_signing(KEY, START_TIMESTAMP), GCS);
    feed(&mut endpoint, &install, 0, &mut table);
    assert!(endpoint.signing_enabled());
    assert!(feed(&mut endpoint, &unsigned(&arm(), GCS), 0, &mut table).is_empty());
    let t = START_TIMESTAMP + 10;
    assert!(is_command(&feed(
        &mut endpoint,
        &oracle_signed(&arm(), GCS, &KEY, 0, t),
        0,
        &mut table
    )));
    // An unsigned or wrongly signed SETUP_SIGNING cannot replace the key.
    feed(
        &mut endpoint,
        &unsigned(&setup_signing(OTHER_KEY, t), GCS),
        0,
        &mut table,
    );
    let forged = oracle_signed(&setup_signing(OTHER_KEY, t), GCS, &OTHER_KEY, 0, t + 1);
    feed(&mut endpoint, &forged, 0, &mut table);
    let by_other = oracle_signed(&arm(), GCS, &OTHER_KEY, 0, t + 2);
    assert!(feed(&mut endpoint, &by_other, 0, &mut table).is_empty());
    // Signed with the current key, it does.
    let rotate = oracle_signed(&setup_signing(OTHER_KEY, t + 3), GCS, &KEY, 0, t + 3);
    feed(&mut endpoint, &rotate, 0, &mut table);
    assert!(is_command(&feed(
        &mut endpoint,
        &oracle_signed(&arm(), GCS, &OTHER_KEY, 0, t + 4),
        0,
        &mut table
    )));
    assert!(
        feed(
            &mut endpoint,
            &oracle_signed(&arm(), GCS, &KEY, 0, t + 5),
            0,
            &mut table
        )
        .is_empty()
    );
    // A signed all-zero key disables signing.
    let disable = oracle_signed(
        &setup_signing([0; SECRET_KEY_LEN], 0),
        GCS,
        &OTHER_KEY,
        0,
        t + 6,
    );
    feed(&mut endpoint, &disable, 0, &mut table);
    assert!(!endpoint.signing_enabled());
    assert!(is_command(&feed(
        &mut endpoint,
        &unsigned(&arm(), GCS),
        0,
        &mut table
    )));
    // The status texts go out with the next tick.
    sent_frames(&mut endpoint);
    endpoint.tick(0, &table);
    let texts: Vec<String> = messages(&sent_frames(&mut endpoint))
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::STATUSTEXT(t) => Some(String::from(t.text.to_str().unwrap_or(""))),
            _ => None,
        })
        .collect();
    assert_eq!(
        texts,
        [
            "signing key installed",
            "signing key installed",
            "signing disabled"
        ]
    );
}

#[test]
fn the_vehicle_refuses_unsigned_commands_once_keyed() {
    let mut vehicle = Vehicle::new(
        crate::flight::FlightStack::new(
            crate::flight::FlightConfig::default(),
            crate::params::FlightParams::default(),
        )
        .unwrap(),
    );
    vehicle.set_signing_key(Some(SecretKey::new(KEY)), START_TIMESTAMP);
    vehicle.receive(&unsigned(&arm(), GCS));
    vehicle.receive(&oracle_signed(
        &arm(),
        GCS,
        &OTHER_KEY,
        0,
        START_TIMESTAMP + 1,
    ));
    let stats = vehicle.link_stats().signing;
    assert_eq!((stats.unsigned, stats.bad_signature), (1, 1));
    let replies = vehicle.pending_tx().to_vec();
    assert!(replies.is_empty(), "refused commands were answered");
}

#[test]
fn a_new_key_goes_on_above_the_last_timestamp_sent() {
    let mut encoder = FrameEncoder::new(VEHICLE_SYSTEM_ID, AUTOPILOT_COMPONENT_ID);
    let heartbeat = telemetry::heartbeat(&TelemetrySnapshot::default());
    encoder.set_signer(Some(Signer::new(SecretKey::new(KEY), 0, START_TIMESTAMP)));
    for _ in 0..5 {
        encoder.send(&heartbeat).unwrap();
    }
    let before = encoder.pending().len();
    // The new signer's clock is where the old one started: behind what was sent.
    encoder.set_signer(Some(Signer::new(
        SecretKey::new(OTHER_KEY),
        0,
        START_TIMESTAMP,
    )));
    encoder.send(&heartbeat).unwrap();
    let bytes = encoder.pending().to_vec();
    // Six heartbeats of one length.
    let frame_len = before / 5;
    let split =
        |bytes: &[u8]| -> Vec<Vec<u8>> { bytes.chunks(frame_len).map(<[u8]>::to_vec).collect() };
    let old = oracle_verify(&KEY, &split(&bytes[..before]));
    let new = oracle_verify(&OTHER_KEY, &split(&bytes[before..]));
    assert!(old.iter().all(|v| v.2) && new.iter().all(|v| v.2));
    assert_eq!(old.len(), 5);
    assert_eq!(new[0].1, old[4].1 + 1);
}

#[test]
fn setup_signing_is_refused_over_an_untrusted_link_and_while_armed() {
    let mut endpoint = Endpoint::new(VEHICLE_SYSTEM_ID, AUTOPILOT_COMPONENT_ID);
    let mut table = OneParam(0.5);
    // Any local sender on an untrusted link (the default): refused, counted, no lockout.
    let install = unsigned(&setup_signing(KEY, START_TIMESTAMP), GCS);
    feed(&mut endpoint, &install, 0, &mut table);
    assert!(!endpoint.signing_enabled());
    assert_eq!(endpoint.stats().setup_signing_refused, 1);
    assert!(endpoint.stats().comm_errors() >= 1);
    assert!(!endpoint.take_persistent_change());
    assert!(is_command(&feed(
        &mut endpoint,
        &unsigned(&arm(), GCS),
        0,
        &mut table
    )));
    // Trusted, but armed: refused.
    endpoint.set_link_trusted(true);
    endpoint.set_armed(true);
    feed(&mut endpoint, &install, 0, &mut table);
    assert!(!endpoint.signing_enabled());
    assert_eq!(endpoint.stats().setup_signing_refused, 2);
    // Trusted and disarmed: installed, and a change to persist.
    endpoint.set_armed(false);
    feed(&mut endpoint, &install, 0, &mut table);
    assert!(endpoint.signing_enabled());
    assert!(endpoint.take_persistent_change());
    assert!(!endpoint.take_persistent_change(), "told once");
}
