//! MAVLink 2 endpoint of the flight software (design brief section 1; dialect in
//! `shared::mavlink`).
//!
//! Layers, each a pure state machine with no IO:
//! - [`frame`]: resynchronising byte-stream parser and bounded frame encoder;
//! - `inbound`: the accepted messages ([`ACCEPTED_MESSAGES`]: the ground station's, then the
//!   HIL input) and their decoder ([`Inbound`]);
//! - [`params`], [`command`], [`mission`]: the parameter, command (COMMAND_LONG and
//!   COMMAND_INT) and mission protocols;
//! - [`discovery`]: PING, TIMESYNC, the MAVFTP NAK, AUTOPILOT_VERSION and PROTOCOL_VERSION
//!   (MAV_CMD_REQUEST_MESSAGE, which also asks for one message of any stream);
//! - [`modes`]: the flight modes (custom modes in PX4's layout, the standard modes,
//!   AVAILABLE_MODES, CURRENT_MODE) and the mode requests (DO_SET_MODE, SET_MODE,
//!   DO_SET_STANDARD_MODE);
//! - [`pil`]: the compact lockstep frames of processor-in-the-loop over a slow UART;
//! - [`telemetry`]: HEARTBEAT, SYS_STATUS, ATTITUDE_QUATERNION, ATTITUDE,
//!   LOCAL_POSITION_NED, GLOBAL_POSITION_INT, GPS_GLOBAL_ORIGIN, HOME_POSITION (`global`),
//!   BATTERY_STATUS, EXTENDED_SYS_STATE, STATUSTEXT and
//!   AQWUA_PLANNER_STATUS from a [`TelemetrySnapshot`];
//! - [`hil`]: HIL_SENSOR (+ AQWUA_DEPTH, ODOMETRY, AQWUA_POWER, AQWUA_RANGE_SCAN) to a
//!   sensor frame and rotor commands to HIL_ACTUATOR_CONTROLS, in lockstep;
//! - [`streams`]: the telemetry streams' rates (MAV_CMD_SET_MESSAGE_INTERVAL,
//!   MAV_CMD_GET_MESSAGE_INTERVAL, MESSAGE_INTERVAL) and the messages asked for once;
//! - [`flight_params`]: the flight stack's gains as a [`ParameterTable`];
//! - [`signing`]: MAVLink 2 message signing (see "Signing" below);
//! - [`vehicle`]: [`Vehicle`], a [`FlightProgram`] (the flight stack alone, or the cave
//!   mission of `crate::cave`) and its commander (`crate::commander`) behind the endpoint,
//!   which a board binary (or the simulator) runs over any byte stream; it translates
//!   MAVLink commands into the commander's and its events into telemetry;
//! - [`ranges`]: [`LinkRanges`], the range sensors read over the link (AQWUA_RANGE_REQUEST
//!   out, AQWUA_RANGE_SCAN and AQWUA_RANGE_PROBE in), and [`CaveProgram`], the cave mission
//!   reading them.
//!
//! [`Endpoint`] ties them together: the board shell (or the simulator) feeds received bytes
//! and the time, acts on the returned [`LinkEvent`]s and drains [`Endpoint::pending_tx`].
//! Only the messages in [`ACCEPTED_MESSAGES`] are decoded; frames of other ids are counted as
//! unknown and skipped, and each message is encoded on its own, so only the handful of
//! message types used here are linked into flash.
//!
//! # Signing
//!
//! With no key every frame is accepted, as without signing. SETUP_SIGNING installs a key,
//! only over a link marked trusted and while disarmed ([`Endpoint::set_link_trusted`];
//! refused and counted elsewhere); the first one may come unsigned. A key can also be given at
//! start-up ([`Endpoint::set_signing_key`]) or restored from the persistent record. Once a
//! key is set, every received frame must carry a valid signature with a fresh timestamp
//! ([`signing::Verifier`]): unsigned, wrongly signed and replayed frames of every message
//! (commands, parameter sets, mission uploads, SETUP_SIGNING itself, and also the HIL input,
//! which the simulator signs with the same key) are dropped before decoding and counted in
//! [`LinkStats::signing`]. A signed SETUP_SIGNING replaces the key; an all-zero key removes
//! it (the spec's "disable signing"). Every frame sent while a key is set is signed on
//! [`VEHICLE_LINK_ID`].

pub mod command;
pub mod discovery;
pub mod distance;
pub mod flight_params;
pub mod frame;
pub mod global;
pub mod hil;
mod inbound;
pub mod mission;
pub mod modes;
pub mod params;
pub mod pil;
pub mod ranges;
pub mod signing;
pub mod streams;
pub mod telemetry;
pub mod vehicle;

#[cfg(test)]
mod discovery_tests;
#[cfg(test)]
mod frame_tests;
#[cfg(test)]
mod signing_tests;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod vehicle_tests;

pub use command::{
    CommandAck, CommandDecision, CommandRequest, GeodeticCommand, Pending, PendingCommand,
};
pub use frame::{Frame, FrameEncoder, FrameParser, MessageSpec, ParserStats, TxFull, TxLink};
pub use inbound::{
    ACCEPTED_MESSAGES, DecodeError, GROUND_STATION_MESSAGE_COUNT, Inbound, decode,
    ground_station_messages, is_ground_station_message,
};
pub use mission::{LocalWaypoint, MISSION_CAPACITY, MissionReply, MissionServer};
pub use params::{ParamError, ParameterServer, ParameterTable};
pub use ranges::{CaveProgram, LinkRanges, RangeLinkStats};
pub use signing::{Refusal, SecretKey, Signer, SigningStats, Verifier};
pub use telemetry::{FlightState, PlannerTelemetry, StatusQueueFull, TelemetrySnapshot};
pub use vehicle::{FlightProgram, Vehicle};

use inbound::addressee;
use shared::mavlink::MessageData;
use shared::mavlink::aqwua::{
    COMMAND_ACK_DATA, MavCmd, MavResult, MavSeverity, SETUP_SIGNING_DATA,
};

/// Default system id of the vehicle.
pub const VEHICLE_SYSTEM_ID: u8 = 1;
/// Component id of the autopilot (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPONENT_ID: u8 = 1;
/// Link id of the vehicle's signed frames.
pub const VEHICLE_LINK_ID: u8 = 0;
/// PARAM_VALUE messages streamed per [`Endpoint::tick`] while a list is requested.
pub const PARAMS_PER_TICK: usize = 4;

/// What the flight stack must act on.
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum LinkEvent {
    /// A supported command; answer it with [`Endpoint::acknowledge`].
    Command(PendingCommand),
    /// A command on the geodetic origin or the home; answer it with
    /// [`Endpoint::acknowledge`].
    Geodetic(Pending<GeodeticCommand>),
    /// A mission upload completed; read it with [`Endpoint::mission`].
    MissionUploaded,
    /// Simulator input or a peer message the protocols here do not consume.
    Message {
        /// Sender system id.
        system_id: u8,
        /// Sender component id.
        component_id: u8,
        /// The message.
        message: Inbound,
    },
}

/// Counters of the whole endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkStats {
    /// Receive path.
    pub parser: ParserStats,
    /// Valid frames whose payload did not decode.
    pub decode_errors: u32,
    /// Frames sent.
    pub tx_frames: u32,
    /// Frames dropped because the transmit buffer was full.
    pub tx_dropped: u32,
    /// Status events dropped because their queue was full.
    pub status_dropped: u32,
    /// Signature checks: accepted and refused frames by reason.
    pub signing: SigningStats,
    /// COMMAND_LONG addressed to this vehicle whose COMMAND_ACK did not fit the transmit
    /// buffer (the command was executed or refused, but the sender hears nothing and retries).
    pub commands_dropped: u32,
    /// SETUP_SIGNING refused: over a link not marked trusted, or while armed.
    pub setup_signing_refused: u32,
    /// Commands the link refused for their parameters (a mode that does not exist or cannot
    /// be selected, an item number that is not one, an argument out of range): each answered
    /// with its COMMAND_ACK.
    pub commands_refused: u32,
}

impl LinkStats {
    /// Received frames rejected (bad checksum, oversize, unsupported flags, undecodable
    /// payload, refused by the signature check) plus commands left unanswered: the
    /// `errors_comm` of SYS_STATUS. Garbage between frames is counted in bytes
    /// ([`ParserStats::bytes_discarded`]), frames of unknown ids are not errors (another
    /// dialect's messages) and are counted in [`ParserStats::unknown_message`].
    pub fn comm_errors(&self) -> u32 {
        self.parser
            .bad_crc
            .saturating_add(self.parser.oversize_length)
            .saturating_add(self.parser.incompatible_flags)
            .saturating_add(self.decode_errors)
            .saturating_add(self.signing.refused())
            .saturating_add(self.commands_dropped)
            .saturating_add(self.setup_signing_refused)
    }
}

/// The vehicle's MAVLink endpoint.
#[derive(Debug)]
pub struct Endpoint {
    system_id: u8,
    component_id: u8,
    parser: FrameParser,
    encoder: FrameEncoder,
    params: ParameterServer,
    missions: MissionServer,
    status: telemetry::StatusQueue,
    decode_errors: u32,
    commands_dropped: u32,
    verifier: Verifier,
    /// Keys may be installed over this link (SETUP_SIGNING): a cable on the bench, not a
    /// radio or a network a stranger can reach. Off unless the owner says so.
    trusted: bool,
    /// The vehicle is armed (no key changes in flight).
    armed: bool,
    /// The flight state and the one last commanded (CURRENT_MODE on request).
    mode: (telemetry::FlightState, telemetry::FlightState),
    /// Commands refused by the link for their parameters (DENIED, FAILED).
    commands_refused: u32,
    /// The telemetry streams' rates.
    streams: streams::StreamTable,
    setup_signing_refused: u32,
    /// Something the vehicle persists changed (a key, a parameter) since the last call to
    /// [`Endpoint::take_persistent_change`].
    persistent_change: bool,
}

impl Endpoint {
    /// An endpoint speaking as `system_id` / `component_id`.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
            parser: FrameParser::new(&ACCEPTED_MESSAGES),
            encoder: FrameEncoder::new(system_id, component_id),
            params: ParameterServer::default(),
            missions: MissionServer::default(),
            status: telemetry::StatusQueue::default(),
            decode_errors: 0,
            commands_dropped: 0,
            verifier: Verifier::new(),
            trusted: false,
            armed: false,
            mode: Default::default(),
            commands_refused: 0,
            streams: streams::StreamTable::new(),
            setup_signing_refused: 0,
            persistent_change: false,
        }
    }

    /// Marks the link trusted (SETUP_SIGNING accepted while disarmed) or not (refused and
    /// counted, [`LinkStats::setup_signing_refused`]). A new endpoint is not trusted.
    pub fn set_link_trusted(&mut self, trusted: bool) {
        self.trusted = trusted;
    }

    /// Tells the endpoint whether the vehicle is armed (SETUP_SIGNING is refused in flight).
    pub fn set_armed(&mut self, armed: bool) {
        self.armed = armed;
    }

    /// Tells the endpoint the flight state and the one last commanded (CURRENT_MODE).
    pub fn set_mode(&mut self, state: telemetry::FlightState, intended: telemetry::FlightState) {
        self.mode = (state, intended);
    }

    /// True once after a change of what the vehicle persists: a key installed or removed by
    /// SETUP_SIGNING, a parameter set by PARAM_SET.
    pub fn take_persistent_change(&mut self) -> bool {
        core::mem::take(&mut self.persistent_change)
    }

    /// Notes a change the persistent record holds, made outside the endpoint (the origin
    /// set by SET_GPS_GLOBAL_ORIGIN).
    pub fn note_persistent_change(&mut self) {
        self.persistent_change = true;
    }

    /// The signing key in force and the signing clock (10 us units since 2015), as the
    /// persistent record stores them.
    pub fn signing_state(&self) -> (Option<&SecretKey>, u64) {
        (self.verifier.key(), self.verifier.timestamp())
    }

    /// Installs a key the persistent record restored at boot, the clock at least at the
    /// stored `timestamp` and not synchronised (`Verifier::restore_key`).
    pub fn restore_signing_key(&mut self, key: SecretKey, timestamp: u64) {
        self.verifier.restore_key(key.clone(), timestamp);
        let clock = self.verifier.timestamp();
        self.encoder
            .set_signer(Some(Signer::new(key, VEHICLE_LINK_ID, clock)));
    }

    /// Sets the origin and home that global-frame mission items are read against.
    pub fn set_geodetic(&mut self, geodetic: mission::Geodetic) {
        self.missions.set_geodetic(geodetic);
    }

    /// Installs `key` (or removes it with `None`) with the signing clock at least at
    /// `timestamp` (10 us units since 2015, see [`signing::timestamp_from_unix_us`]): from now
    /// on received frames must be signed with it and sent frames are signed.
    pub fn set_signing_key(&mut self, key: Option<SecretKey>, timestamp: u64) {
        self.verifier.set_key(key.clone(), timestamp);
        let clock = self.verifier.timestamp();
        self.encoder
            .set_signer(key.map(|key| Signer::new(key, VEHICLE_LINK_ID, clock)));
    }

    /// True once a signing key is set.
    pub fn signing_enabled(&self) -> bool {
        self.verifier.key().is_some()
    }

    fn advance_signing_clock(&mut self, now_us: u64) {
        self.verifier.advance(now_us);
        self.encoder
            .observe_signing_clock(self.verifier.timestamp());
    }

    /// Counters so far.
    pub fn stats(&self) -> LinkStats {
        let tx = self.encoder.stats();
        LinkStats {
            parser: self.parser.stats(),
            decode_errors: self.decode_errors,
            tx_frames: tx.frames,
            tx_dropped: tx.dropped,
            status_dropped: self.status.dropped(),
            signing: self.verifier.stats(),
            commands_dropped: self.commands_dropped,
            setup_signing_refused: self.setup_signing_refused,
            commands_refused: self.commands_refused,
        }
    }

    /// The stored mission.
    pub fn mission(&self) -> &[LocalWaypoint] {
        self.missions.mission()
    }

    /// Bytes waiting to be transmitted.
    pub fn pending_tx(&self) -> &[u8] {
        self.encoder.pending()
    }

    /// Removes `count` transmitted bytes from the front of the transmit buffer.
    pub fn consume_tx(&mut self, count: usize) {
        self.encoder.consume(count);
    }

    fn addressed_to_us(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.system_id)
            && (target_component == 0 || target_component == self.component_id)
    }

    /// Consumes received bytes from the front of `input`, answers protocol requests into the
    /// transmit buffer, and returns the next event for the flight stack (`None` once `input`
    /// is exhausted). A full transmit buffer drops the reply (counted); the peer retries.
    pub fn receive<P: ParameterTable>(
        &mut self,
        input: &mut &[u8],
        now_us: u64,
        params: &mut P,
    ) -> Option<LinkEvent> {
        self.advance_signing_clock(now_us);
        loop {
            let frame = self.parser.next_frame(input)?;
            let sender = (frame.header.system_id, frame.header.component_id);
            if self
                .verifier
                .check(frame.bytes, frame.header.signed, sender.0, sender.1)
                .is_err()
            {
                // Counted by reason in the verifier's statistics.
                continue;
            }
            self.encoder
                .observe_signing_clock(self.verifier.timestamp());
            let Ok(message) = decode(&frame) else {
                self.decode_errors = self.decode_errors.wrapping_add(1);
                continue;
            };
            if let Some(event) = self.handle(message, sender, now_us, params) {
                return Some(event);
            }
        }
    }

    /// Answers one decoded message into the transmit buffer, or returns what the flight
    /// stack must act on. Requests addressed to another system or component are ignored.
    fn handle<P: ParameterTable>(
        &mut self,
        message: Inbound,
        sender: (u8, u8),
        now_us: u64,
        params: &mut P,
    ) -> Option<LinkEvent> {
        if addressee(&message)
            .is_some_and(|(system, component)| !self.addressed_to_us(system, component))
        {
            return None;
        }
        match message {
            Inbound::ParamRequestList(_) | Inbound::ParamRequestRead(_) | Inbound::ParamSet(_) => {
                self.parameter_request(&message, params);
                None
            }
            Inbound::CommandLong(m) | Inbound::CommandInt(m) | Inbound::SetMode(m) => {
                self.command(&m, sender, now_us)
            }
            Inbound::MissionCount(_)
            | Inbound::MissionItemInt(_)
            | Inbound::MissionRequestList(_)
            | Inbound::MissionRequestInt(_)
            | Inbound::MissionClearAll(_)
            | Inbound::MissionAck(_) => self.mission_request(&message, sender, now_us),
            Inbound::Ping(_) | Inbound::Timesync(_) | Inbound::FileTransfer(_) => {
                self.discovery_request(&message, sender, now_us);
                None
            }
            Inbound::SetupSigning(m) => {
                self.setup_signing(&m);
                None
            }
            message @ (Inbound::Heartbeat(_)
            | Inbound::SetGpsGlobalOrigin(_)
            | Inbound::CommandAck(_)
            | Inbound::HilSensor(_)
            | Inbound::HilStateQuaternion(_)
            | Inbound::RangeScan(_)
            | Inbound::Depth(_)
            | Inbound::Odometry(_)
            | Inbound::Power(_)
            | Inbound::RangeProbe(_)) => Some(LinkEvent::Message {
                system_id: sender.0,
                component_id: sender.1,
                message,
            }),
        }
    }

    /// PARAM_REQUEST_LIST (streamed by [`Endpoint::tick`]), PARAM_REQUEST_READ and
    /// PARAM_SET (answered with the PARAM_VALUE at once).
    fn parameter_request<P: ParameterTable>(&mut self, message: &Inbound, params: &mut P) {
        let value = match message {
            Inbound::ParamRequestList(_) => {
                self.params.request_list();
                None
            }
            Inbound::ParamRequestRead(m) => self.params.request_read(m, params),
            Inbound::ParamSet(m) => {
                let value = self.params.set(m, params);
                self.persistent_change |= value.is_some();
                value
            }
            _ => None,
        };
        if let Some(value) = value {
            let _dropped = self.encoder.send(&value);
        }
    }

    /// COMMAND_LONG or COMMAND_INT: MAV_CMD_REQUEST_MESSAGE is answered here, a supported
    /// command goes to the flight stack, any other is refused with its COMMAND_ACK.
    fn command(&mut self, m: &CommandRequest, sender: (u8, u8), now_us: u64) -> Option<LinkEvent> {
        if m.command == MavCmd::MAV_CMD_REQUEST_MESSAGE as u16 {
            self.request_message(m, sender);
            return None;
        }
        if m.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL as u16
            || m.command == streams::GET_MESSAGE_INTERVAL
        {
            self.message_interval(m, sender, now_us);
            return None;
        }
        let interpreted = match command::interpret_geodetic(m, sender) {
            Some(geodetic) => geodetic.map(LinkEvent::Geodetic),
            None => command::interpret(m, sender).map(LinkEvent::Command),
        };
        match interpreted {
            Ok(event) => Some(event),
            Err(ack) => {
                if ack.result != MavResult::MAV_RESULT_UNSUPPORTED {
                    self.commands_refused = self.commands_refused.wrapping_add(1);
                }
                let _dropped = self.send_ack(&ack);
                None
            }
        }
    }

    /// The mission protocol's messages: uploads, downloads and clearing; a completed upload
    /// is the flight stack's to read. The MISSION_ACK ending a download needs nothing.
    fn mission_request(
        &mut self,
        message: &Inbound,
        sender: (u8, u8),
        now_us: u64,
    ) -> Option<LinkEvent> {
        let reply = match message {
            Inbound::MissionCount(m) => Some(self.missions.count(m, sender, now_us)),
            Inbound::MissionItemInt(m) => {
                let (reply, uploaded) = self.missions.item(m, sender, now_us);
                if let Some(reply) = reply {
                    self.send_mission(&reply);
                }
                return uploaded.then_some(LinkEvent::MissionUploaded);
            }
            Inbound::MissionRequestList(m) => {
                Some(self.missions.request_list(m.mission_type, sender))
            }
            Inbound::MissionRequestInt(m) => Some(self.missions.request_item(m, sender)),
            Inbound::MissionClearAll(m) => Some(self.missions.clear(m.mission_type, sender)),
            _ => None,
        };
        if let Some(reply) = reply {
            self.send_mission(&reply);
        }
        None
    }

    /// PING, TIMESYNC and MAVFTP (see [`discovery`]), answered when they ask for an answer.
    fn discovery_request(&mut self, message: &Inbound, sender: (u8, u8), now_us: u64) {
        let _dropped = match message {
            Inbound::Ping(m) => discovery::ping_reply(m, sender).map(|r| self.encoder.send(&r)),
            Inbound::Timesync(m) => {
                discovery::timesync_reply(m, now_us, sender).map(|r| self.encoder.send(&r))
            }
            Inbound::FileTransfer(m) => Some(self.encoder.send(&discovery::ftp_nak(m, sender))),
            _ => None,
        };
    }

    /// SETUP_SIGNING that passed the signature check (see [`signing`] for the policy).
    fn setup_signing(&mut self, m: &SETUP_SIGNING_DATA) {
        let refusal = if !self.trusted {
            Some("SETUP_SIGNING refused: link not trusted")
        } else if self.armed {
            Some("SETUP_SIGNING refused: armed")
        } else {
            None
        };
        if let Some(text) = refusal {
            self.setup_signing_refused = self.setup_signing_refused.wrapping_add(1);
            let _dropped = self.status.push(MavSeverity::MAV_SEVERITY_WARNING, text);
            return;
        }
        self.persistent_change = true;
        let key = SecretKey::new(m.secret_key);
        let text = if key.is_zero() {
            self.set_signing_key(None, 0);
            "signing disabled"
        } else {
            self.set_signing_key(Some(key), m.initial_timestamp);
            "signing key installed"
        };
        // A full queue counts the drop (LinkStats::status_dropped).
        let _dropped = self.status.push(MavSeverity::MAV_SEVERITY_NOTICE, text);
    }

    /// MAV_CMD_REQUEST_MESSAGE (param1 the message id): acknowledged, then the message, for
    /// AUTOPILOT_VERSION, PROTOCOL_VERSION, CURRENT_MODE, AVAILABLE_MODES (param2 the mode
    /// index from 1, or 0 for every mode; another index is denied), MESSAGE_INTERVAL
    /// (param2 the message id) and every streamed message (sent with the next telemetry
    /// round, even while its stream is off); UNSUPPORTED for any other message.
    fn request_message(&mut self, request: &CommandRequest, sender: (u8, u8)) {
        let [id, index, ..] = request.params;
        let Some(reply) = discovery::Requested::of(id, index) else {
            let ack = command::refusal(request, MavResult::MAV_RESULT_UNSUPPORTED, sender);
            let _dropped = self.send_ack(&ack);
            return;
        };
        let result = if reply == discovery::Requested::NoSuchMode {
            self.commands_refused = self.commands_refused.wrapping_add(1);
            MavResult::MAV_RESULT_DENIED
        } else {
            MavResult::MAV_RESULT_ACCEPTED
        };
        // A full transmit buffer drops the answer (counted); the ground station asks again.
        if self
            .send_ack(&command::refusal(request, result, sender))
            .is_err()
        {
            return;
        }
        let _dropped = match reply {
            discovery::Requested::AutopilotVersion => {
                self.encoder.send(&discovery::autopilot_version())
            }
            #[allow(deprecated)]
            discovery::Requested::ProtocolVersion => {
                self.encoder.send(&discovery::protocol_version())
            }
            discovery::Requested::CurrentMode => self
                .encoder
                .send(&modes::current_mode(self.mode.0, self.mode.1)),
            discovery::Requested::Modes(range) => range
                .filter_map(modes::available_mode)
                .try_for_each(|m| self.encoder.send(&m)),
            discovery::Requested::Interval(message) => {
                self.encoder.send(&self.streams.interval(message as f32))
            }
            discovery::Requested::Stream(message) => {
                self.streams.request_once(message);
                Ok(())
            }
            discovery::Requested::NoSuchMode => Ok(()),
        };
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL (param1 the message id, param2 the interval, see
    /// [`streams`]) and MAV_CMD_GET_MESSAGE_INTERVAL (param1 the message id): acknowledged,
    /// then the MESSAGE_INTERVAL in force; a refused interval is denied and counted.
    fn message_interval(&mut self, request: &CommandRequest, sender: (u8, u8), now_us: u64) {
        let [id, interval, ..] = request.params;
        let result = if request.command == streams::GET_MESSAGE_INTERVAL {
            Ok(())
        } else {
            self.streams.set(id, interval, now_us)
        };
        let result = match result {
            Ok(()) => MavResult::MAV_RESULT_ACCEPTED,
            Err(_) => {
                self.commands_refused = self.commands_refused.wrapping_add(1);
                MavResult::MAV_RESULT_DENIED
            }
        };
        // A full transmit buffer drops the answer (counted); the ground station asks again.
        if self
            .send_ack(&command::refusal(request, result, sender))
            .is_ok()
        {
            let _dropped = self.encoder.send(&self.streams.interval(id));
        }
    }

    /// True when telemetry stream `id` is due at `now_us` (see [`streams::StreamTable::due`]).
    pub fn stream_due(&mut self, id: u32, now_us: u64) -> bool {
        self.streams.due(id, now_us)
    }

    /// One message of stream `id` with the next telemetry round, whatever its rate (home
    /// moved, say); false when `id` is not streamed.
    pub fn send_stream_once(&mut self, id: u32) -> bool {
        self.streams.request_once(id)
    }

    /// Queues a COMMAND_ACK; one that does not fit counts its command as dropped.
    fn send_ack(&mut self, ack: &CommandAck) -> Result<(), TxFull> {
        let sent = self.encoder.send_payload(
            COMMAND_ACK_DATA::ID,
            COMMAND_ACK_DATA::EXTRA_CRC,
            &ack.payload(),
        );
        if sent.is_err() {
            self.commands_dropped = self.commands_dropped.wrapping_add(1);
        }
        sent
    }

    fn send_mission(&mut self, reply: &MissionReply) {
        let _dropped = match reply {
            MissionReply::Request(m) => self.encoder.send(m),
            MissionReply::Count(m) => self.encoder.send(m),
            MissionReply::Item(m) => self.encoder.send(m),
            MissionReply::Ack(m) => self.encoder.send(m),
        };
    }

    /// Answers a [`LinkEvent::Command`] with the flight stack's decision, or a
    /// [`LinkEvent::Geodetic`] with the vehicle's.
    pub fn acknowledge<T: Copy>(
        &mut self,
        pending: Pending<T>,
        decision: CommandDecision,
    ) -> Result<(), TxFull> {
        let ack = pending.resolve(decision);
        self.send_ack(&ack)
    }

    /// Queues one message (e.g. telemetry at a rate the caller picks) on the ground link.
    pub fn send<M: MessageData>(&mut self, message: &M) -> Result<(), TxFull> {
        self.encoder.send(message)
    }

    /// Queues one message for the simulator alone (HIL_ACTUATOR_CONTROLS), numbered on the
    /// HIL link's own sequence so that the ground link's numbers have no gaps.
    pub fn send_hil<M: MessageData>(&mut self, message: &M) -> Result<(), TxFull> {
        self.encoder.send_on(TxLink::Hil, message)
    }

    /// The `errors_comm` of SYS_STATUS so far ([`LinkStats::comm_errors`]).
    pub fn comm_errors(&self) -> u32 {
        self.stats().comm_errors()
    }

    /// Queues a STATUSTEXT event.
    pub fn report(&mut self, severity: MavSeverity, text: &str) -> Result<(), StatusQueueFull> {
        self.status.push(severity, text)
    }

    /// Periodic work: streams up to [`PARAMS_PER_TICK`] parameters, repeats or cancels timed
    /// out mission requests, and sends queued status texts while there is room.
    pub fn tick<P: ParameterTable>(&mut self, now_us: u64, params: &P) {
        self.advance_signing_clock(now_us);
        for _ in 0..PARAMS_PER_TICK {
            let Some(value) = self.params.peek_streamed(params) else {
                break;
            };
            if self.encoder.send(&value).is_err() {
                break;
            }
            self.params.advance_stream(params);
        }
        if let Some(reply) = self.missions.tick(now_us) {
            self.send_mission(&reply);
        }
        while let Some(text) = self.status.peek() {
            if self.encoder.send(&text).is_err() {
                break;
            }
            self.status.pop();
        }
    }

    /// Queues one set of telemetry (HEARTBEAT, SYS_STATUS, ATTITUDE_QUATERNION,
    /// LOCAL_POSITION_NED, BATTERY_STATUS, and AQWUA_PLANNER_STATUS when given); the caller
    /// picks the rate. Stops at the first message that does not fit the transmit buffer.
    pub fn send_telemetry(
        &mut self,
        snapshot: &TelemetrySnapshot,
        planner: Option<&PlannerTelemetry>,
    ) -> Result<(), TxFull> {
        let comm_errors = self.comm_errors();
        self.encoder.send(&telemetry::heartbeat(snapshot))?;
        self.encoder
            .send(&telemetry::sys_status(snapshot, comm_errors))?;
        self.encoder
            .send(&telemetry::attitude_quaternion(snapshot))?;
        self.encoder
            .send(&telemetry::local_position_ned(snapshot))?;
        self.encoder.send(&telemetry::battery_status(snapshot))?;
        if let Some(planner) = planner {
            self.encoder
                .send(&telemetry::planner_status(snapshot.time_boot_ms, planner))?;
        }
        Ok(())
    }
}
