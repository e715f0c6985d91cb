//! MAVLink command protocol (COMMAND_LONG or COMMAND_INT -> COMMAND_ACK).
//!
//! COMMAND_LONG is decoded by hand rather than through the generated type so that a command
//! id outside the dialect's `MAV_CMD` enum can still be echoed in its MAV_RESULT_UNSUPPORTED
//! acknowledgement. Supported commands become a [`PendingCommand`] that the flight stack must
//! resolve (accept or refuse) into the [`CommandAck`] that answers it: a translator between
//! MAVLink and the commander's [`Command`] (`crate::commander`).

use super::modes::{self, ModeRefusal};
use crate::commander::{Command, Refusal};
use crate::flight::CommandError;
use crate::geo::GlobalPosition;
use shared::mavlink::aqwua::{
    COMMAND_ACK_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA, MavCmd, MavFrame, MavResult,
};

/// MAV_CMD_COMPONENT_ARM_DISARM param2 value that forces arming/disarming.
pub const FORCE_ARM_DISARM_MAGIC: f32 = 21196.0;

/// A command received over COMMAND_LONG (payload layout of the common set, id 76).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandRequest {
    /// Command id (`MAV_CMD`), possibly unknown to the dialect.
    pub command: u16,
    /// param1 .. param7.
    pub params: [f32; 7],
    /// Addressed system.
    pub target_system: u8,
    /// Addressed component.
    pub target_component: u8,
    /// Retransmission counter.
    pub confirmation: u8,
    /// A COMMAND_INT's frame and its `x` and `y` as sent, which param5 and param6 carry only
    /// to `f32` precision (`None` for COMMAND_LONG and SET_MODE).
    pub int_location: Option<IntLocation>,
}

/// COMMAND_INT's position fields as sent: in the global frames `x` and `y` are latitude and
/// longitude in degE7.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IntLocation {
    /// `MAV_FRAME` of the position.
    pub frame: u8,
    /// Latitude, degE7, in the global frames.
    pub x: i32,
    /// Longitude, degE7, in the global frames.
    pub y: i32,
}

impl CommandRequest {
    /// Decodes a COMMAND_LONG payload; MAVLink 2 truncated payloads are zero-extended.
    pub fn decode(payload: &[u8]) -> Self {
        let mut bytes = [0u8; COMMAND_LONG_DATA::ENCODED_LEN];
        for (slot, &byte) in bytes.iter_mut().zip(payload) {
            *slot = byte;
        }
        let mut params = [0.0f32; 7];
        for (param, chunk) in params.iter_mut().zip(bytes.chunks_exact(4)) {
            if let [b0, b1, b2, b3] = *chunk {
                *param = f32::from_le_bytes([b0, b1, b2, b3]);
            }
        }
        let [.., c0, c1, target_system, target_component, confirmation] = bytes;
        Self {
            command: u16::from_le_bytes([c0, c1]),
            params,
            target_system,
            target_component,
            confirmation,
            int_location: None,
        }
    }
}

impl CommandRequest {
    /// Decodes a COMMAND_INT payload (id 75: param1..4, x, y i32, z, command u16, target
    /// system and component, frame, current, autocontinue) into the same request: `x` and `y`
    /// become param5 and param6 as `f32` and are kept exactly with the frame in
    /// [`CommandRequest::int_location`], `z` is param7.
    pub fn decode_int(payload: &[u8]) -> Self {
        let mut bytes = [0u8; COMMAND_INT_DATA::ENCODED_LEN];
        for (slot, &byte) in bytes.iter_mut().zip(payload) {
            *slot = byte;
        }
        let word = |at: usize| {
            let mut w = [0u8; 4];
            for (slot, &byte) in w.iter_mut().zip(bytes.iter().skip(at)) {
                *slot = byte;
            }
            w
        };
        let float = |at: usize| f32::from_le_bytes(word(at));
        let int = |at: usize| i32::from_le_bytes(word(at)) as f32;
        let [c0, c1, target_system, target_component] = word(28);
        let [frame, ..] = word(32);
        let exact = |at: usize| i32::from_le_bytes(word(at));
        Self {
            command: u16::from_le_bytes([c0, c1]),
            params: [
                float(0),
                float(4),
                float(8),
                float(12),
                int(16),
                int(20),
                float(24),
            ],
            target_system,
            target_component,
            confirmation: 0,
            int_location: Some(IntLocation {
                frame,
                x: exact(16),
                y: exact(20),
            }),
        }
    }

    /// The global position of a command with a location in param5..7 (MAV_CMD_DO_SET_HOME,
    /// MAV_CMD_DO_SET_GLOBAL_ORIGIN), altitude in metres above mean sea level: from
    /// COMMAND_INT exactly, in MAV_FRAME_GLOBAL (or its deprecated `_INT` twin); from
    /// COMMAND_LONG in `f32` degrees (about 1 m at 180 degrees of longitude), the frame
    /// MAV_FRAME_GLOBAL assumed, as the commands' specification says. `None` in another
    /// frame or for a value that is not a number or beyond the earth's range (a latitude
    /// beyond 90 degrees is [`crate::geo::GeoOrigin`]'s to refuse).
    #[allow(deprecated)]
    pub fn global_location(&self) -> Option<GlobalPosition> {
        let [.., p5, p6, p7] = self.params;
        let alt_mm = scaled(p7, 1e3, MAX_ALTITUDE_M)?;
        let (lat_e7, lon_e7) = match self.int_location {
            Some(IntLocation { frame, x, y }) => {
                let global = [MavFrame::MAV_FRAME_GLOBAL, MavFrame::MAV_FRAME_GLOBAL_INT];
                global.iter().any(|f| *f as u8 == frame).then_some((x, y))?
            }
            None => (scaled(p5, 1e7, 180.0)?, scaled(p6, 1e7, 180.0)?),
        };
        Some(GlobalPosition {
            lat_e7,
            lon_e7,
            alt_mm,
        })
    }
}

/// Largest altitude a command's location may give, m (either side of mean sea level): more
/// than any cave or mountain, well inside `i32` millimetres.
pub const MAX_ALTITUDE_M: f32 = 100_000.0;

/// `value * scale`, rounded, when `value` is a number within `limit`.
fn scaled(value: f32, scale: f64, limit: f32) -> Option<i32> {
    (value.is_finite() && value.abs() <= limit)
        .then(|| libm::round(f64::from(value) * scale) as i32)
}

impl CommandRequest {
    /// The MAV_CMD_DO_SET_MODE request a SET_MODE message (id 11, deprecated but still sent
    /// by pymavlink and MAVProxy) stands for: the payload (custom_mode u32, target_system u8,
    /// base_mode u8) decoded by hand, since its base mode need not be a MAV_MODE value, the
    /// main and sub mode of `custom_mode` ([`modes::main_sub`]) in param2 and param3. It is
    /// then answered as MAV_CMD_DO_SET_MODE is (COMMAND_ACK of command 176), as PX4 does.
    pub fn decode_set_mode(payload: &[u8]) -> Self {
        let mut bytes = [0u8; 6];
        for (slot, &byte) in bytes.iter_mut().zip(payload) {
            *slot = byte;
        }
        let [c0, c1, c2, c3, target_system, base_mode] = bytes;
        let (main, sub) = modes::main_sub(u32::from_le_bytes([c0, c1, c2, c3]));
        let mut params = [0.0; 7];
        params[..3].copy_from_slice(&[f32::from(base_mode), f32::from(main), f32::from(sub)]);
        Self {
            command: MavCmd::MAV_CMD_DO_SET_MODE as u16,
            params,
            target_system,
            target_component: 0,
            confirmation: 0,
            int_location: None,
        }
    }
}

/// The answer to a [`Command`], as COMMAND_ACK gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandDecision {
    /// Executed or started.
    Accepted,
    /// Not allowed in the current state (e.g. arming refused by a pre-arm check).
    Denied,
    /// Valid but cannot be executed right now; the sender may retry.
    TemporarilyRejected,
    /// Executing failed.
    Failed,
}

impl CommandDecision {
    /// The answer to the commander's decision. Refusals of the stack map to: estimator not
    /// ready or a failsafe hold -> temporarily rejected (retry after alignment or once it
    /// clears); not armed or an invalid goal -> denied; no trajectory -> failed. The
    /// commander's own refusals (a disarm in flight, no start position, no goal, items out
    /// of range) are denied.
    pub fn of(decision: Result<(), Refusal>) -> Self {
        match decision {
            Ok(()) => CommandDecision::Accepted,
            Err(Refusal::Flight(CommandError::EstimatorNotReady | CommandError::FailsafeHold)) => {
                CommandDecision::TemporarilyRejected
            }
            Err(Refusal::Flight(CommandError::TrajectoryFailed)) => CommandDecision::Failed,
            Err(
                Refusal::Flight(CommandError::NotArmed | CommandError::InvalidTarget)
                | Refusal::InFlight(_)
                | Refusal::NotArmed
                | Refusal::NoMission
                | Refusal::ItemRange,
            ) => CommandDecision::Denied,
        }
    }

    /// The answer to `command`'s decision: as [`CommandDecision::of`], but a current item
    /// outside the mission fails (MAV_CMD_DO_SET_MISSION_CURRENT's spec).
    pub fn answer(command: Command, decision: Result<(), Refusal>) -> Self {
        match (command, decision) {
            (Command::SetCurrentItem { .. }, Err(Refusal::ItemRange)) => CommandDecision::Failed,
            (_, decision) => Self::of(decision),
        }
    }
}

/// A COMMAND_ACK to send, addressed to the command's sender.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandAck {
    /// The acknowledged command id.
    pub command: u16,
    /// Outcome.
    pub result: MavResult,
    /// Sender of the command.
    pub target_system: u8,
    /// Sender component of the command.
    pub target_component: u8,
}

impl CommandAck {
    /// COMMAND_ACK payload (id 77): command u16, result u8, progress u8, result_param2 i32,
    /// target_system u8, target_component u8.
    pub fn payload(&self) -> [u8; COMMAND_ACK_DATA::ENCODED_LEN] {
        let [c0, c1] = self.command.to_le_bytes();
        [
            c0,
            c1,
            self.result as u8,
            0,
            0,
            0,
            0,
            0,
            self.target_system,
            self.target_component,
        ]
    }
}

/// A supported command waiting for its decision: the commander's [`Command`] (the flight
/// stack decides) or a [`GeodeticCommand`] (the vehicle decides).
#[derive(Debug, Clone, Copy, PartialEq)]
#[must_use = "a pending command must be resolved into its COMMAND_ACK"]
pub struct Pending<T> {
    command: T,
    command_id: u16,
    sender: (u8, u8),
}

/// A command for the commander waiting for the flight stack's decision.
pub type PendingCommand = Pending<Command>;

impl<T: Copy> Pending<T> {
    /// What the ground station asked for.
    pub fn command(&self) -> T {
        self.command
    }

    /// The acknowledgement carrying `decision`.
    pub fn resolve(self, decision: CommandDecision) -> CommandAck {
        let result = match decision {
            CommandDecision::Accepted => MavResult::MAV_RESULT_ACCEPTED,
            CommandDecision::Denied => MavResult::MAV_RESULT_DENIED,
            CommandDecision::TemporarilyRejected => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            CommandDecision::Failed => MavResult::MAV_RESULT_FAILED,
        };
        ack(self.command_id, result, self.sender)
    }
}

/// A command on the vehicle's geodetic frame (`link::vehicle_origin`): the link's vehicle
/// owns the origin and the home, not the commander.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeodeticCommand {
    /// MAV_CMD_DO_SET_GLOBAL_ORIGIN: the local origin's position.
    Origin(GlobalPosition),
    /// MAV_CMD_DO_SET_HOME: home at this position, or (`None`, param1 = 1) at the vehicle's.
    Home(Option<GlobalPosition>),
}

/// MAV_CMD_DO_SET_GLOBAL_ORIGIN and MAV_CMD_DO_SET_HOME (`None` for any other command): the
/// pending command, or its refusal when the location is not one
/// ([`CommandRequest::global_location`], DENIED) or DO_SET_HOME's param1 is neither 0 nor 1.
pub fn interpret_geodetic(
    request: &CommandRequest,
    sender: (u8, u8),
) -> Option<Result<Pending<GeodeticCommand>, CommandAck>> {
    let id = request.command;
    let denied = ack(id, MavResult::MAV_RESULT_DENIED, sender);
    let command = if id == MavCmd::MAV_CMD_DO_SET_GLOBAL_ORIGIN as u16 {
        request.global_location().map(GeodeticCommand::Origin)
    } else if id == MavCmd::MAV_CMD_DO_SET_HOME as u16 {
        match request.params[0] {
            1.0 => Some(GeodeticCommand::Home(None)),
            0.0 => request
                .global_location()
                .map(|at| GeodeticCommand::Home(Some(at))),
            _ => None,
        }
    } else {
        return None;
    };
    Some(command.map_or(Err(denied), |command| {
        Ok(Pending {
            command,
            command_id: id,
            sender,
        })
    }))
}

/// The COMMAND_ACK answering `request` with `result` (the link's own answers).
pub fn refusal(request: &CommandRequest, result: MavResult, sender: (u8, u8)) -> CommandAck {
    ack(request.command, result, sender)
}

fn ack(command: u16, result: MavResult, sender: (u8, u8)) -> CommandAck {
    CommandAck {
        command,
        result,
        target_system: sender.0,
        target_component: sender.1,
    }
}

/// Maps a command to the vehicle, or answers it directly: MAV_RESULT_UNSUPPORTED for
/// commands (and modes) the vehicle does not implement, MAV_RESULT_DENIED for invalid
/// parameters or a mode that cannot be selected; mode requests are read by [`modes`].
pub fn interpret(request: &CommandRequest, sender: (u8, u8)) -> Result<PendingCommand, CommandAck> {
    let [p1, p2, ..] = request.params;
    let refuse = |result| ack(request.command, result, sender);
    let mode_refusal = |refusal, unknown| match refusal {
        ModeRefusal::Unknown => refuse(unknown),
        ModeRefusal::NotSelectable => refuse(MavResult::MAV_RESULT_DENIED),
    };
    let id = request.command;
    let command = if id == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM as u16 {
        let force = p2 == FORCE_ARM_DISARM_MAGIC;
        if p1 == 1.0 {
            Command::Arm { force }
        } else if p1 == 0.0 {
            Command::Disarm { force }
        } else {
            return Err(refuse(MavResult::MAV_RESULT_DENIED));
        }
    } else if id == MavCmd::MAV_CMD_MISSION_START as u16 {
        // `as` saturates and maps NaN to 0, the protocol's "default".
        Command::StartMission {
            first_item: p1 as u16,
            last_item: p2 as u16,
            resent: request.confirmation > 0,
        }
    } else if id == MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH as u16 {
        Command::ReturnToStart
    } else if id == MavCmd::MAV_CMD_DO_SET_MODE as u16 {
        modes::requested_mode(&request.params)
            .map_err(|r| mode_refusal(r, MavResult::MAV_RESULT_UNSUPPORTED))?
    } else if id == MavCmd::MAV_CMD_DO_SET_STANDARD_MODE as u16 {
        // An unsupported standard mode fails (the command's spec).
        modes::requested_standard_mode(&request.params)
            .map_err(|r| mode_refusal(r, MavResult::MAV_RESULT_FAILED))?
    } else if id == MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT as u16 {
        mission_current_item(p1).map_err(refuse)?
    } else {
        return Err(refuse(MavResult::MAV_RESULT_UNSUPPORTED));
    };
    Ok(PendingCommand {
        command,
        command_id: request.command,
        sender,
    })
}

/// MAV_CMD_DO_SET_MISSION_CURRENT param1: an item number (a whole number 0..=65535), or -1
/// (keep the item, reset jump counters: this vehicle's missions have no jumps, so
/// unsupported); anything else is denied.
fn mission_current_item(seq: f32) -> Result<Command, MavResult> {
    if seq == -1.0 {
        Err(MavResult::MAV_RESULT_UNSUPPORTED)
    } else {
        let item = crate::math::whole_number(seq, u32::from(u16::MAX))
            .ok_or(MavResult::MAV_RESULT_DENIED)?;
        Ok(Command::SetCurrentItem { item: item as u16 })
    }
}
