//! The vehicle's telemetry streams (a child of `vehicle`): each message of
//! [`STREAMS`](crate::link::streams::STREAMS) when the endpoint's stream table says it is
//! due, at the rate a ground station set (MAV_CMD_SET_MESSAGE_INTERVAL) or its default.

use super::*;
use crate::link::TxFull;
use crate::link::streams::STREAMS;
use shared::mavlink::MessageData;
use shared::mavlink::aqwua::{
    AQWUA_PLANNER_STATUS_DATA, ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, BATTERY_STATUS_DATA,
    CURRENT_MODE_DATA, EXTENDED_SYS_STATE_DATA, GLOBAL_POSITION_INT_DATA, GPS_GLOBAL_ORIGIN_DATA,
    HEARTBEAT_DATA, HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, SCALED_PRESSURE_DATA,
    SYS_STATUS_DATA,
};

impl<P: FlightProgram> Vehicle<P> {
    /// CURRENT_MODE: the mode flown and the one the last accepted command left.
    pub(super) fn current_mode(&self) -> CURRENT_MODE_DATA {
        crate::link::modes::current_mode(self.state, self.intended)
    }

    /// MISSION_CURRENT: the item flown (or next to fly), the count, and the mission's state.
    pub(super) fn mission_current(&self) -> MISSION_CURRENT_DATA {
        let total = self.endpoint.mission().len();
        let progress = self.commander.state().progress();
        let mission_state = match (total, progress, self.commander.mission_completed()) {
            (0, None, _) => MissionState::MISSION_STATE_NO_MISSION,
            (_, Some(_), _) if self.state == FlightState::Mission => {
                MissionState::MISSION_STATE_ACTIVE
            }
            (_, _, true) => MissionState::MISSION_STATE_COMPLETE,
            _ => MissionState::MISSION_STATE_NOT_STARTED,
        };
        MISSION_CURRENT_DATA {
            seq: self.commander.current_item() as u16,
            total: total as u16,
            mission_state,
            ..MISSION_CURRENT_DATA::DEFAULT
        }
    }

    /// The current position setpoint (position, velocity and acceleration, NED).
    fn position_target(&self) -> POSITION_TARGET_LOCAL_NED_DATA {
        let setpoint = self.program.stack().status().setpoint;
        POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: (self.now_us / 1000) as u32,
            x: setpoint.position.x,
            y: setpoint.position.y,
            z: setpoint.position.z,
            vx: setpoint.velocity.x,
            vy: setpoint.velocity.y,
            vz: setpoint.velocity.z,
            afx: setpoint.acceleration.x,
            afy: setpoint.acceleration.y,
            afz: setpoint.acceleration.z,
            yaw: setpoint.yaw,
            yaw_rate: 0.0,
            type_mask: PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        }
    }

    /// Sends every stream due now, in table order. A full transmit buffer ends the round
    /// (counted); the streams not yet sent stay due for the next tick.
    pub(super) fn send_telemetry(&mut self) {
        let now = self.now_us;
        let snapshot = self.snapshot();
        for spec in STREAMS.iter() {
            if !self.endpoint.stream_due(spec.id, now) {
                continue;
            }
            if self.send_stream(spec.id, &snapshot).is_err() {
                break;
            }
        }
    }

    /// One message of stream `id` (nothing when it has nothing to say: no global position
    /// beyond the map, no fresh depth sample, no planner).
    fn send_stream(&mut self, id: u32, snapshot: &TelemetrySnapshot) -> Result<(), TxFull> {
        let now = self.now_us;
        let time_boot_ms = snapshot.time_boot_ms;
        match id {
            HEARTBEAT_DATA::ID => self.endpoint.send(&telemetry::heartbeat(snapshot)),
            CURRENT_MODE_DATA::ID => self.endpoint.send(&self.current_mode()),
            ATTITUDE_QUATERNION_DATA::ID => self
                .endpoint
                .send(&telemetry::attitude_quaternion(snapshot)),
            ATTITUDE_DATA::ID => self.endpoint.send(&telemetry::attitude(snapshot)),
            LOCAL_POSITION_NED_DATA::ID => {
                self.endpoint.send(&telemetry::local_position_ned(snapshot))
            }
            POSITION_TARGET_LOCAL_NED_DATA::ID => self.endpoint.send(&self.position_target()),
            GLOBAL_POSITION_INT_DATA::ID => global::global_position_int(
                time_boot_ms,
                &self.origin,
                &self.home,
                snapshot.position,
                snapshot.velocity,
                snapshot.attitude,
            )
            .map_or(Ok(()), |m| self.endpoint.send(&m)),
            SYS_STATUS_DATA::ID => {
                let comm_errors = self.endpoint.comm_errors();
                self.endpoint
                    .send(&telemetry::sys_status(snapshot, comm_errors))
            }
            BATTERY_STATUS_DATA::ID => self.endpoint.send(&telemetry::battery_status(snapshot)),
            EXTENDED_SYS_STATE_DATA::ID => {
                self.endpoint.send(&telemetry::extended_sys_state(snapshot))
            }
            MISSION_CURRENT_DATA::ID => self.endpoint.send(&self.mission_current()),
            GPS_GLOBAL_ORIGIN_DATA::ID => self
                .endpoint
                .send(&global::gps_global_origin(&self.origin, now)),
            HOME_POSITION_DATA::ID => self.endpoint.send(&global::home_position(&self.home, now)),
            SCALED_PRESSURE_DATA::ID if snapshot.sensors.depth => self
                .endpoint
                .send(&telemetry::scaled_pressure(time_boot_ms, self.depth_m)),
            // The planner's status is read only when it is due (its path is walked for the
            // length).
            AQWUA_PLANNER_STATUS_DATA::ID => match self.program.planner() {
                Some(planner) => self
                    .endpoint
                    .send(&telemetry::planner_status(time_boot_ms, &planner)),
                None => Ok(()),
            },
            _ => Ok(()),
        }
    }
}
