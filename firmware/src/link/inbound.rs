//! The messages the endpoint decodes: the table of accepted ids ([`ACCEPTED_MESSAGES`],
//! ground-station messages first, then HIL input), the decoded [`Inbound`] message and its
//! decoder, and who a request is addressed to.

// PING is deprecated in common but still used (see `super::discovery`).
#[allow(deprecated)]
use shared::mavlink::aqwua::{
    AQWUA_DEPTH_DATA, AQWUA_POWER_DATA, AQWUA_RANGE_PROBE_DATA, AQWUA_RANGE_SCAN_DATA,
    COMMAND_ACK_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA, FILE_TRANSFER_PROTOCOL_DATA,
    HEARTBEAT_DATA, HIL_SENSOR_DATA, HIL_STATE_QUATERNION_DATA, MISSION_ACK_DATA,
    MISSION_CLEAR_ALL_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA,
    MISSION_REQUEST_LIST_DATA, ODOMETRY_DATA, PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA,
    PARAM_SET_DATA, PING_DATA, SET_GPS_GLOBAL_ORIGIN_DATA, SET_MODE_DATA, SETUP_SIGNING_DATA,
    TIMESYNC_DATA,
};
use shared::mavlink::{MavlinkVersion, MessageData};

use super::command::CommandRequest;
use super::frame::{Frame, MessageSpec};

/// Messages the endpoint decodes; any other id is counted as unknown. The first
/// [`GROUND_STATION_MESSAGE_COUNT`] are what a ground station sends (the simulator's router
/// forwards those ids only); the rest are HIL input, accepted from the simulator alone.
#[allow(deprecated)]
pub static ACCEPTED_MESSAGES: [MessageSpec; 26] = [
    MessageSpec::of::<HEARTBEAT_DATA>(),
    MessageSpec::of::<PARAM_REQUEST_LIST_DATA>(),
    MessageSpec::of::<PARAM_REQUEST_READ_DATA>(),
    MessageSpec::of::<PARAM_SET_DATA>(),
    MessageSpec::of::<COMMAND_LONG_DATA>(),
    MessageSpec::of::<MISSION_COUNT_DATA>(),
    MessageSpec::of::<MISSION_ITEM_INT_DATA>(),
    MessageSpec::of::<MISSION_REQUEST_INT_DATA>(),
    MessageSpec::of::<MISSION_REQUEST_LIST_DATA>(),
    MessageSpec::of::<MISSION_ACK_DATA>(),
    MessageSpec::of::<MISSION_CLEAR_ALL_DATA>(),
    MessageSpec::of::<COMMAND_ACK_DATA>(),
    MessageSpec::of::<SETUP_SIGNING_DATA>(),
    MessageSpec::of::<COMMAND_INT_DATA>(),
    MessageSpec::of::<PING_DATA>(),
    MessageSpec::of::<TIMESYNC_DATA>(),
    MessageSpec::of::<FILE_TRANSFER_PROTOCOL_DATA>(),
    MessageSpec::of::<SET_MODE_DATA>(),
    MessageSpec::of::<SET_GPS_GLOBAL_ORIGIN_DATA>(),
    // HIL input from here on.
    MessageSpec::of::<HIL_SENSOR_DATA>(),
    MessageSpec::of::<HIL_STATE_QUATERNION_DATA>(),
    MessageSpec::of::<AQWUA_RANGE_SCAN_DATA>(),
    MessageSpec::of::<AQWUA_DEPTH_DATA>(),
    MessageSpec::of::<ODOMETRY_DATA>(),
    MessageSpec::of::<AQWUA_POWER_DATA>(),
    MessageSpec::of::<AQWUA_RANGE_PROBE_DATA>(),
];

/// How many of [`ACCEPTED_MESSAGES`], from the first, a ground station sends.
pub const GROUND_STATION_MESSAGE_COUNT: usize = 19;

/// The messages a ground station sends the vehicle (the front of [`ACCEPTED_MESSAGES`]).
pub fn ground_station_messages() -> &'static [MessageSpec] {
    ACCEPTED_MESSAGES
        .get(..GROUND_STATION_MESSAGE_COUNT)
        .unwrap_or(&[])
}

/// Whether message `id` is one a ground station sends the vehicle (anything else from a
/// ground station's address is not forwarded to the firmware).
pub fn is_ground_station_message(id: u32) -> bool {
    ground_station_messages().iter().any(|spec| spec.id == id)
}

/// A decoded message of [`ACCEPTED_MESSAGES`].
#[allow(deprecated)]
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum Inbound {
    /// HEARTBEAT of a ground station or companion.
    Heartbeat(HEARTBEAT_DATA),
    /// PARAM_REQUEST_LIST.
    ParamRequestList(PARAM_REQUEST_LIST_DATA),
    /// PARAM_REQUEST_READ.
    ParamRequestRead(PARAM_REQUEST_READ_DATA),
    /// PARAM_SET.
    ParamSet(PARAM_SET_DATA),
    /// COMMAND_LONG (decoded by hand, see [`command`]).
    CommandLong(CommandRequest),
    /// MISSION_COUNT.
    MissionCount(MISSION_COUNT_DATA),
    /// MISSION_ITEM_INT.
    MissionItemInt(MISSION_ITEM_INT_DATA),
    /// MISSION_REQUEST_INT.
    MissionRequestInt(MISSION_REQUEST_INT_DATA),
    /// MISSION_REQUEST_LIST.
    MissionRequestList(MISSION_REQUEST_LIST_DATA),
    /// MISSION_ACK (end of a download).
    MissionAck(MISSION_ACK_DATA),
    /// MISSION_CLEAR_ALL.
    MissionClearAll(MISSION_CLEAR_ALL_DATA),
    /// COMMAND_ACK (from a peer to which the vehicle sent a command).
    CommandAck(COMMAND_ACK_DATA),
    /// HIL_SENSOR from the simulator.
    HilSensor(HIL_SENSOR_DATA),
    /// HIL_STATE_QUATERNION (ground truth) from the simulator.
    HilStateQuaternion(HIL_STATE_QUATERNION_DATA),
    /// AQWUA_RANGE_SCAN from the simulator.
    RangeScan(AQWUA_RANGE_SCAN_DATA),
    /// AQWUA_DEPTH from the simulator.
    Depth(AQWUA_DEPTH_DATA),
    /// ODOMETRY from the simulator.
    Odometry(ODOMETRY_DATA),
    /// AQWUA_POWER from the simulator.
    Power(AQWUA_POWER_DATA),
    /// SETUP_SIGNING (handled by the endpoint, see [`signing`]).
    SetupSigning(SETUP_SIGNING_DATA),
    /// AQWUA_RANGE_PROBE (the pointed rangefinder's answer) from the simulator.
    RangeProbe(AQWUA_RANGE_PROBE_DATA),
    /// COMMAND_INT (decoded by hand into the COMMAND_LONG request, see [`command`]).
    CommandInt(CommandRequest),
    /// PING (answered, see [`discovery`]).
    Ping(PING_DATA),
    /// TIMESYNC (answered, see [`discovery`]).
    Timesync(TIMESYNC_DATA),
    /// FILE_TRANSFER_PROTOCOL (MAVFTP; answered with a NAK, see [`discovery`]).
    FileTransfer(FILE_TRANSFER_PROTOCOL_DATA),
    /// SET_MODE, decoded by hand into the MAV_CMD_DO_SET_MODE it stands for (see
    /// [`CommandRequest::decode_set_mode`]).
    SetMode(CommandRequest),
    /// SET_GPS_GLOBAL_ORIGIN (the vehicle sets its origin while disarmed, see
    /// `super::vehicle_origin`).
    SetGpsGlobalOrigin(SET_GPS_GLOBAL_ORIGIN_DATA),
}

impl Inbound {
    /// Whether this is HIL input (the simulator's sensor messages), accepted from the
    /// simulator alone ([`hil::SIMULATOR_ID`]).
    pub fn is_hil_input(&self) -> bool {
        matches!(
            self,
            Inbound::HilSensor(_)
                | Inbound::HilStateQuaternion(_)
                | Inbound::RangeScan(_)
                | Inbound::Depth(_)
                | Inbound::Odometry(_)
                | Inbound::Power(_)
                | Inbound::RangeProbe(_)
        )
    }
}

/// A valid frame whose payload does not decode (e.g. an enum value outside the dialect).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecodeError;

impl core::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("payload does not decode as its message")
    }
}

fn deser<M: MessageData>(
    version: MavlinkVersion,
    payload: &[u8],
    wrap: fn(M) -> Inbound,
) -> Result<Inbound, DecodeError> {
    M::deser(version, payload)
        .map(wrap)
        .map_err(|_| DecodeError)
}

/// Decodes a frame of [`ACCEPTED_MESSAGES`].
#[allow(deprecated)]
pub fn decode(frame: &Frame<'_>) -> Result<Inbound, DecodeError> {
    let version = frame.header.version;
    let payload = frame.payload;
    match frame.header.message_id {
        HEARTBEAT_DATA::ID => deser(version, payload, Inbound::Heartbeat),
        PARAM_REQUEST_LIST_DATA::ID => deser(version, payload, Inbound::ParamRequestList),
        PARAM_REQUEST_READ_DATA::ID => deser(version, payload, Inbound::ParamRequestRead),
        PARAM_SET_DATA::ID => deser(version, payload, Inbound::ParamSet),
        COMMAND_LONG_DATA::ID => Ok(Inbound::CommandLong(CommandRequest::decode(payload))),
        MISSION_COUNT_DATA::ID => deser(version, payload, Inbound::MissionCount),
        MISSION_ITEM_INT_DATA::ID => deser(version, payload, Inbound::MissionItemInt),
        MISSION_REQUEST_INT_DATA::ID => deser(version, payload, Inbound::MissionRequestInt),
        MISSION_REQUEST_LIST_DATA::ID => deser(version, payload, Inbound::MissionRequestList),
        MISSION_ACK_DATA::ID => deser(version, payload, Inbound::MissionAck),
        MISSION_CLEAR_ALL_DATA::ID => deser(version, payload, Inbound::MissionClearAll),
        COMMAND_ACK_DATA::ID => deser(version, payload, Inbound::CommandAck),
        HIL_SENSOR_DATA::ID => deser(version, payload, Inbound::HilSensor),
        HIL_STATE_QUATERNION_DATA::ID => deser(version, payload, Inbound::HilStateQuaternion),
        AQWUA_RANGE_SCAN_DATA::ID => deser(version, payload, Inbound::RangeScan),
        AQWUA_DEPTH_DATA::ID => deser(version, payload, Inbound::Depth),
        ODOMETRY_DATA::ID => deser(version, payload, Inbound::Odometry),
        AQWUA_POWER_DATA::ID => deser(version, payload, Inbound::Power),
        SETUP_SIGNING_DATA::ID => deser(version, payload, Inbound::SetupSigning),
        AQWUA_RANGE_PROBE_DATA::ID => deser(version, payload, Inbound::RangeProbe),
        COMMAND_INT_DATA::ID => Ok(Inbound::CommandInt(CommandRequest::decode_int(payload))),
        PING_DATA::ID => deser(version, payload, Inbound::Ping),
        TIMESYNC_DATA::ID => deser(version, payload, Inbound::Timesync),
        FILE_TRANSFER_PROTOCOL_DATA::ID => deser(version, payload, Inbound::FileTransfer),
        SET_MODE_DATA::ID => Ok(Inbound::SetMode(CommandRequest::decode_set_mode(payload))),
        SET_GPS_GLOBAL_ORIGIN_DATA::ID => deser(version, payload, Inbound::SetGpsGlobalOrigin),
        _ => Err(DecodeError),
    }
}

/// The system and component (0: any) a request is addressed to, for the requests the
/// endpoint answers only when they are its own. `None` for the messages taken whatever their
/// target: PING and TIMESYNC (answered by their own rules, [`discovery`]), the MISSION_ACK
/// ending a download, simulator input and peer messages.
#[allow(deprecated)]
pub(super) fn addressee(message: &Inbound) -> Option<(u8, u8)> {
    match message {
        Inbound::ParamRequestList(m) => Some((m.target_system, m.target_component)),
        Inbound::ParamRequestRead(m) => Some((m.target_system, m.target_component)),
        Inbound::ParamSet(m) => Some((m.target_system, m.target_component)),
        Inbound::CommandLong(m) | Inbound::CommandInt(m) | Inbound::SetMode(m) => {
            Some((m.target_system, m.target_component))
        }
        Inbound::MissionCount(m) => Some((m.target_system, m.target_component)),
        Inbound::MissionItemInt(m) => Some((m.target_system, m.target_component)),
        Inbound::MissionRequestList(m) => Some((m.target_system, m.target_component)),
        Inbound::MissionRequestInt(m) => Some((m.target_system, m.target_component)),
        Inbound::MissionClearAll(m) => Some((m.target_system, m.target_component)),
        Inbound::SetupSigning(m) => Some((m.target_system, m.target_component)),
        // MAVFTP and SET_GPS_GLOBAL_ORIGIN name no component.
        Inbound::FileTransfer(m) => Some((m.target_system, 0)),
        Inbound::SetGpsGlobalOrigin(m) => Some((m.target_system, 0)),
        Inbound::MissionAck(_)
        | Inbound::Ping(_)
        | Inbound::Timesync(_)
        | Inbound::Heartbeat(_)
        | Inbound::CommandAck(_)
        | Inbound::HilSensor(_)
        | Inbound::HilStateQuaternion(_)
        | Inbound::RangeScan(_)
        | Inbound::Depth(_)
        | Inbound::Odometry(_)
        | Inbound::Power(_)
        | Inbound::RangeProbe(_) => None,
    }
}
