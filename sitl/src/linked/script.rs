//! The scripted ground station of a linked simulation: commands by the MAVLink command
//! protocol (COMMAND_LONG, resent on a lost ack) and the mission upload protocol, sent from
//! the script's own system id ([`super::SCRIPT_SYSTEM_ID`]) the way a ground station would.

use super::{
    COMMAND_ACK_TIMEOUT_TICKS, COMMAND_MAX_ATTEMPTS, LinkedSimulation, MISSION_MAX_ATTEMPTS,
    MISSION_REPLY_TIMEOUT_TICKS,
};
use crate::sim::{Pilot, SimError};
use firmware::link::mission::LOCAL_POSITION_SCALE;
use firmware::link::{AUTOPILOT_COMPONENT_ID, FlightState, VEHICLE_SYSTEM_ID};
use shared::mavlink::aqwua::{
    COMMAND_LONG_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MavCmd, MavFrame,
    MavMissionResult, MavMissionType, MavResult,
};

impl LinkedSimulation {
    fn script_send<M: shared::mavlink::MessageData>(
        &mut self,
        message: &M,
    ) -> Result<(), SimError> {
        self.script
            .observe_signing_clock(self.link.signing_timestamp());
        self.script
            .send(message)
            .map_err(|_| SimError::Link("script transmit buffer full".into()))?;
        let bytes = self.script.pending().to_vec();
        self.script.consume(bytes.len());
        self.link.queue_to_firmware(&bytes);
        Ok(())
    }

    /// Steps (on the stand while disarmed) until `done` gives a value, at most `ticks` ticks;
    /// `None` if it gave none.
    fn wait_for<T>(
        &mut self,
        ticks: u32,
        mut done: impl FnMut(&mut Self) -> Option<T>,
    ) -> Result<Option<T>, SimError> {
        for _ in 0..ticks {
            let armed = self.hardware.armed;
            self.tick(armed)?;
            if let Some(value) = done(self) {
                return Ok(Some(value));
            }
        }
        Ok(None)
    }

    /// The flight state `command` leads to when it takes effect, for the commands whose
    /// effect the HEARTBEAT shows (arming: Hold; mission start: Mission).
    fn state_after(command: MavCmd, param1: f32) -> Option<u32> {
        match command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if param1 == 1.0 => Some(FlightState::Hold as u32),
            MavCmd::MAV_CMD_MISSION_START => Some(FlightState::Mission as u32),
            _ => None,
        }
    }

    /// Sends `command` by the MAVLink command protocol: resent with `confirmation`
    /// incremented after [`COMMAND_ACK_TIMEOUT_TICKS`] without a COMMAND_ACK, at most
    /// [`COMMAND_MAX_ATTEMPTS`] transmissions. Before a resend the HEARTBEAT is read, as a
    /// ground station's operator would: if it shows the command's effect (a state change to
    /// the one the command leads to), the ack was lost, and the command is not sent again.
    pub(super) fn command_long(&mut self, command: MavCmd, param1: f32) -> Result<(), SimError> {
        self.acks.clear();
        let id = command as u16;
        let before = self.telemetry.custom_mode;
        let effect = Self::state_after(command, param1).filter(|&s| before != Some(s));
        for confirmation in 0..COMMAND_MAX_ATTEMPTS {
            if confirmation > 0 {
                if effect.is_some() && self.telemetry.custom_mode == effect {
                    self.script_counters.acks_inferred += 1;
                    return Ok(());
                }
                self.script_counters.command_resends += 1;
            }
            self.script_send(&COMMAND_LONG_DATA {
                param1,
                command,
                target_system: VEHICLE_SYSTEM_ID,
                target_component: AUTOPILOT_COMPONENT_ID,
                confirmation,
                ..COMMAND_LONG_DATA::DEFAULT
            })?;
            let answer = self.wait_for(COMMAND_ACK_TIMEOUT_TICKS, |sim| {
                sim.acks.iter().find(|(c, _)| *c == id).map(|&(_, r)| r)
            })?;
            if let Some(result) = answer {
                return if result == MavResult::MAV_RESULT_ACCEPTED {
                    Ok(())
                } else {
                    Err(SimError::Refused(format!("{command:?}: {result:?}")))
                };
            }
        }
        Err(SimError::Link(format!(
            "no answer to {command:?} after {COMMAND_MAX_ATTEMPTS} transmissions"
        )))
    }

    fn mission_item(goal: [f64; 3], seq: u16) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            x: (goal[0] * f64::from(LOCAL_POSITION_SCALE)).round() as i32,
            y: (goal[1] * f64::from(LOCAL_POSITION_SCALE)).round() as i32,
            z: goal[2] as f32,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..MISSION_ITEM_INT_DATA::DEFAULT
        }
    }

    /// Uploads a mission of goals through the mission protocol: MISSION_COUNT, then each item
    /// the firmware requests (again whenever it requests it again), until its MISSION_ACK.
    /// With no request or ack within [`MISSION_REPLY_TIMEOUT_TICKS`] the last message
    /// (MISSION_COUNT or the last item) is resent, at most [`MISSION_MAX_ATTEMPTS`]
    /// transmissions each.
    pub fn upload_mission(&mut self, goals: &[[f64; 3]]) -> Result<(), SimError> {
        self.mission_requests.clear();
        self.mission_acks.clear();
        let count = MISSION_COUNT_DATA {
            count: goals.len() as u16,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..MISSION_COUNT_DATA::DEFAULT
        };
        self.script_send(&count)?;
        // The item last sent (none: MISSION_COUNT was), and its transmissions.
        let mut last_item: Option<u16> = None;
        let mut transmissions = 1u32;
        let mut sent = 0usize;
        loop {
            enum Reply {
                Ack(MavMissionResult),
                Request(u16),
            }
            let reply = self.wait_for(MISSION_REPLY_TIMEOUT_TICKS, |sim| {
                if let Some(&result) = sim.mission_acks.first() {
                    return Some(Reply::Ack(result));
                }
                let &seq = sim.mission_requests.first()?;
                sim.mission_requests.clear();
                Some(Reply::Request(seq))
            })?;
            let seq = match reply {
                Some(Reply::Ack(result)) => {
                    return if result == MavMissionResult::MAV_MISSION_ACCEPTED
                        && sent == goals.len()
                    {
                        Ok(())
                    } else {
                        Err(SimError::Refused(format!("mission upload: {result:?}")))
                    };
                }
                Some(Reply::Request(seq)) => {
                    if last_item == Some(seq) {
                        self.script_counters.items_rerequested += 1;
                        transmissions += 1;
                    } else {
                        transmissions = 1;
                    }
                    last_item = Some(seq);
                    seq
                }
                None => {
                    if transmissions >= MISSION_MAX_ATTEMPTS {
                        return Err(SimError::Link(format!(
                            "no answer to the mission upload after {MISSION_MAX_ATTEMPTS} transmissions of {}",
                            last_item.map_or("MISSION_COUNT".to_string(), |s| format!("item {s}"))
                        )));
                    }
                    transmissions += 1;
                    self.script_counters.mission_resends += 1;
                    let Some(seq) = last_item else {
                        self.script_send(&count)?;
                        continue;
                    };
                    seq
                }
            };
            let goal = goals
                .get(usize::from(seq))
                .ok_or_else(|| SimError::Link(format!("mission item {seq} requested")))?;
            self.script_send(&Self::mission_item(*goal, seq))?;
            sent = sent.max(usize::from(seq) + 1);
        }
    }

    /// Steps (on the stand while disarmed) until a ground station has armed the vehicle and
    /// started the mission, at most `limit_s` simulated seconds; returns the mission's first
    /// goal if a ground station uploaded one, else `default_goal` (uploaded beforehand).
    pub fn wait_for_mission_start(
        &mut self,
        default_goal: [f64; 3],
        limit_s: f64,
    ) -> Result<[f64; 3], SimError> {
        let end = self.time() + limit_s;
        while self.time() < end {
            let armed = self.hardware.armed;
            self.tick(armed)?;
            if self.telemetry.custom_mode == Some(FlightState::Mission as u32) {
                return match self.link.gcs_first_item() {
                    Some(item) => self.local_goal(item),
                    None => Ok(default_goal),
                };
            }
        }
        Err(SimError::Link(format!(
            "no ground station started the mission within {limit_s} s"
        )))
    }

    /// The local goal of a ground station's mission item, placed as the firmware places it
    /// (`firmware::link::global::item_target`) with the origin and home it reported: a
    /// global-frame item is in degrees, not metres.
    fn local_goal(&self, item: &MISSION_ITEM_INT_DATA) -> Result<[f64; 3], SimError> {
        let origin = self.telemetry.origin.unwrap_or_default();
        let home = self
            .telemetry
            .home
            .unwrap_or_else(|| firmware::link::global::Home::origin(&origin));
        firmware::link::global::item_target(&origin, &home, item.frame, item.x, item.y, item.z)
            .map(|goal| goal.map(f64::from))
            .map_err(|e| SimError::Link(format!("the ground station's first item: {e}")))
    }
}
