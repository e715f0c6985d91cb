//! What ground stations ask before and beside flying: PING and TIMESYNC answers, the MAVFTP
//! NAK (no file server here, so clients fall back at once), and what MAV_CMD_REQUEST_MESSAGE
//! may ask for: AUTOPILOT_VERSION, PROTOCOL_VERSION, the modes, MESSAGE_INTERVAL and one
//! message of any stream (HOME_POSITION, which MAVSDK asks for until it has home, as the
//! message's spec says). Pure functions from a request to its reply.
//!
//! PING and PROTOCOL_VERSION are deprecated in MAVLink's common set, but MAVProxy, pymavlink
//! and QGroundControl still send PING and ask for PROTOCOL_VERSION, so both are answered.
#![allow(deprecated)]

use shared::mavlink::MessageData;
use shared::mavlink::aqwua::{
    AUTOPILOT_VERSION_DATA, AVAILABLE_MODES_DATA, CURRENT_MODE_DATA, FILE_TRANSFER_PROTOCOL_DATA,
    MESSAGE_INTERVAL_DATA, MavProtocolCapability, PING_DATA, PROTOCOL_VERSION_DATA, TIMESYNC_DATA,
};

/// What a MAV_CMD_REQUEST_MESSAGE asks for, of the messages sent on request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Requested {
    /// AUTOPILOT_VERSION.
    AutopilotVersion,
    /// PROTOCOL_VERSION.
    ProtocolVersion,
    /// CURRENT_MODE.
    CurrentMode,
    /// AVAILABLE_MODES of these mode indices (from 1).
    Modes(core::ops::RangeInclusive<u8>),
    /// MESSAGE_INTERVAL of this message id.
    Interval(u32),
    /// One message of this stream ([`super::streams::STREAMS`]), with the next telemetry round.
    Stream(u32),
    /// AVAILABLE_MODES of an index that is no mode, or MESSAGE_INTERVAL of no message id
    /// (denied).
    NoSuchMode,
}

impl Requested {
    /// The request of message `id` (param1) with `index` (param2); `None` for a message not
    /// sent on request (UNSUPPORTED).
    pub fn of(id: f32, index: f32) -> Option<Self> {
        let is = |message_id: u32| id == message_id as f32;
        if is(AUTOPILOT_VERSION_DATA::ID) {
            Some(Self::AutopilotVersion)
        } else if is(PROTOCOL_VERSION_DATA::ID) {
            Some(Self::ProtocolVersion)
        } else if is(CURRENT_MODE_DATA::ID) {
            Some(Self::CurrentMode)
        } else if is(AVAILABLE_MODES_DATA::ID) {
            let count = super::modes::MODES.len() as u8;
            Some(if index == 0.0 || index.is_nan() {
                Self::Modes(1..=count)
            } else {
                match crate::math::whole_number(index, u32::from(count)) {
                    Some(i @ 1..) => Self::Modes(i as u8..=i as u8),
                    _ => Self::NoSuchMode,
                }
            })
        } else if is(MESSAGE_INTERVAL_DATA::ID) {
            Some(
                crate::math::whole_number(index, u32::MAX).map_or(Self::NoSuchMode, Self::Interval),
            )
        } else {
            crate::math::whole_number(id, u32::MAX)
                .filter(|&id| super::streams::StreamTable::is_streamed(id))
                .map(Self::Stream)
        }
    }
}

/// MAVFTP opcode of a negative acknowledgement (MAVLink FTP spec, `NAK`).
pub const FTP_OPCODE_NAK: u8 = 129;
/// MAVFTP error code "unknown command" (MAVLink FTP spec, `UnknownCommand`).
pub const FTP_ERROR_UNKNOWN_COMMAND: u8 = 7;
/// MAVLink version this endpoint speaks (PROTOCOL_VERSION.version, x 100).
pub const PROTOCOL_VERSION: u16 = 200;
/// Oldest MAVLink version it reads (MAVLink 1 frames are parsed).
pub const PROTOCOL_MIN_VERSION: u16 = 100;

/// The capabilities the endpoint really has: MAVLink 2, MISSION_ITEM_INT uploads,
/// COMMAND_INT, and float parameters. No MAVFTP, no offboard setpoints, no terrain.
pub fn capabilities() -> MavProtocolCapability {
    MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
}

/// The firmware version in AUTOPILOT_VERSION's layout: major, minor, patch bytes and the
/// release type (0 = development) from the crate's version.
fn flight_sw_version() -> u32 {
    let part = |text: &str| text.parse::<u8>().unwrap_or(0);
    let mut parts = env!("CARGO_PKG_VERSION").split('.');
    let major = part(parts.next().unwrap_or("0"));
    let minor = part(parts.next().unwrap_or("0"));
    let patch = part(parts.next().unwrap_or("0"));
    u32::from_be_bytes([major, minor, patch, 0])
}

/// AUTOPILOT_VERSION of this firmware.
pub fn autopilot_version() -> AUTOPILOT_VERSION_DATA {
    AUTOPILOT_VERSION_DATA {
        capabilities: capabilities(),
        flight_sw_version: flight_sw_version(),
        ..AUTOPILOT_VERSION_DATA::DEFAULT
    }
}

/// PROTOCOL_VERSION of this endpoint.
pub fn protocol_version() -> PROTOCOL_VERSION_DATA {
    PROTOCOL_VERSION_DATA {
        version: PROTOCOL_VERSION,
        min_version: PROTOCOL_MIN_VERSION,
        max_version: PROTOCOL_VERSION,
        ..PROTOCOL_VERSION_DATA::DEFAULT
    }
}

/// The answer to a PING request (one addressed to nobody); `None` for a reply to someone.
pub fn ping_reply(request: &PING_DATA, sender: (u8, u8)) -> Option<PING_DATA> {
    (request.target_system == 0 && request.target_component == 0).then_some(PING_DATA {
        time_usec: request.time_usec,
        seq: request.seq,
        target_system: sender.0,
        target_component: sender.1,
    })
}

/// The answer to a TIMESYNC request (`tc1` = 0): our time in ns as `tc1`, the request's `ts1`
/// echoed; `None` for a reply.
pub fn timesync_reply(
    request: &TIMESYNC_DATA,
    now_us: u64,
    sender: (u8, u8),
) -> Option<TIMESYNC_DATA> {
    (request.tc1 == 0).then(|| TIMESYNC_DATA {
        tc1: i64::try_from(now_us.saturating_mul(1000)).unwrap_or(i64::MAX),
        ts1: request.ts1,
        target_system: sender.0,
        target_component: sender.1,
    })
}

/// The MAVFTP NAK (UnknownCommand) answering any FTP request: the next sequence number,
/// the request's session and opcode.
pub fn ftp_nak(
    request: &FILE_TRANSFER_PROTOCOL_DATA,
    sender: (u8, u8),
) -> FILE_TRANSFER_PROTOCOL_DATA {
    let [s0, s1, session, opcode, ..] = request.payload;
    let [n0, n1] = u16::from_le_bytes([s0, s1]).wrapping_add(1).to_le_bytes();
    let mut payload = [0u8; 251];
    // seq u16, session, opcode, size, req_opcode, burst_complete, padding, offset u32, data.
    for (slot, byte) in payload.iter_mut().zip([
        n0,
        n1,
        session,
        FTP_OPCODE_NAK,
        1,
        opcode,
        0,
        0,
        0,
        0,
        0,
        0,
        FTP_ERROR_UNKNOWN_COMMAND,
    ]) {
        *slot = byte;
    }
    FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: sender.0,
        target_component: sender.1,
        payload,
    }
}
