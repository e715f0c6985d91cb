//! The vehicle's geodetic origin and home (a child of `vehicle`; issue 15). The origin is set
//! by SET_GPS_GLOBAL_ORIGIN, MAV_CMD_DO_SET_GLOBAL_ORIGIN or the `ORIGIN_*` parameters
//! (`FlightParams::origin`), only while disarmed, persisted with the parameters, and followed
//! by GLOBAL_POSITION_INT, GPS_GLOBAL_ORIGIN, HOME_POSITION and the global-frame mission
//! items. The home is where the vehicle arms, or where MAV_CMD_DO_SET_HOME put it while
//! disarmed.
//!
//! ArduPilot takes SET_GPS_GLOBAL_ORIGIN once, to place an EKF flying without GPS, and answers
//! with GPS_GLOBAL_ORIGIN; so does this vehicle, as often as a ground station sends it while
//! disarmed. Armed, a new origin would move the vehicle on every map under the pilot's eyes
//! and re-read the uploaded mission's global items against another point, so it is refused
//! (STATUSTEXT) and the parameters are read-only.

// SET_GPS_GLOBAL_ORIGIN is deprecated for MAV_CMD_DO_SET_GLOBAL_ORIGIN (2025-04), and
// ArduPilot and the ground stations still send it.
#![allow(deprecated)]

use super::*;
use crate::geo::{GeoOrigin, GlobalPosition};
use crate::link::params::{ParamError, ParameterTable};
use crate::link::{CommandDecision, GeodeticCommand, Pending};
use shared::mavlink::aqwua::SET_GPS_GLOBAL_ORIGIN_DATA;

/// The prefix of the origin's parameters (`crate::link::flight_params`).
const ORIGIN_PARAM_PREFIX: &str = "ORIGIN_";

/// A parameter table whose origin parameters refuse writes while `armed`.
pub(super) struct OriginGuard<'a, T: ParameterTable> {
    /// The table.
    pub table: &'a mut T,
    /// Whether the vehicle is armed.
    pub armed: bool,
}

impl<T: ParameterTable> ParameterTable for OriginGuard<'_, T> {
    fn count(&self) -> u16 {
        self.table.count()
    }

    fn name(&self, index: u16) -> Option<&str> {
        self.table.name(index)
    }

    fn get(&self, index: u16) -> Option<f32> {
        self.table.get(index)
    }

    fn index_of(&self, name: &str) -> Option<u16> {
        self.table.index_of(name)
    }

    fn set(&mut self, index: u16, value: f32) -> Result<f32, ParamError> {
        let origin = self
            .table
            .name(index)
            .is_some_and(|name| name.starts_with(ORIGIN_PARAM_PREFIX));
        if origin && self.armed {
            return Err(ParamError::ReadOnly);
        }
        self.table.set(index, value)
    }
}

impl<P: FlightProgram> Vehicle<P> {
    /// Whether the vehicle is armed (the origin is fixed then).
    pub(super) fn armed(&self) -> bool {
        self.program.stack().mode() != crate::flight::FlightMode::Disarmed
    }

    /// Follows the parameters' origin: the transform, the home's global position (its local
    /// point stays) and the mission's geodetic frame. Called after every receive and restore.
    pub(super) fn refresh_origin(&mut self) {
        let position = self.program.stack().params().origin;
        if position == self.origin.position() {
            return;
        }
        let Ok(origin) = GeoOrigin::new(position) else {
            // The table and the record validate it; keep the last good one.
            return;
        };
        self.origin = origin;
        self.home = global::Home::at(&origin, self.home.ned_m)
            .unwrap_or_else(|_| global::Home::origin(&origin));
        self.endpoint.set_geodetic(crate::link::mission::Geodetic {
            origin,
            home: self.home,
        });
        // Home's global position moved with the origin: sent at once.
        self.endpoint.send_stream_once(HOME_POSITION_DATA::ID);
    }

    /// SET_GPS_GLOBAL_ORIGIN: as [`Self::move_origin`], a refusal said in a STATUSTEXT.
    pub(super) fn set_global_origin(&mut self, request: &SET_GPS_GLOBAL_ORIGIN_DATA) {
        let position = GlobalPosition {
            lat_e7: request.latitude,
            lon_e7: request.longitude,
            alt_mm: request.altitude,
        };
        let _ = self.move_origin(position);
    }

    /// While disarmed the origin moves to `position` and is persisted; armed, or out of
    /// range, it is refused with a STATUSTEXT saying why. GPS_GLOBAL_ORIGIN answers either
    /// way (the origin in force), as the specification of both the message and the command
    /// asks.
    fn move_origin(&mut self, position: GlobalPosition) -> CommandDecision {
        let decision = if self.armed() {
            self.warn("origin not changed: armed");
            CommandDecision::TemporarilyRejected
        } else if GeoOrigin::new(position).is_err() {
            self.warn("origin not changed: out of range");
            CommandDecision::Denied
        } else {
            self.program.stack_mut().params_mut().origin = position;
            self.endpoint.note_persistent_change();
            self.refresh_origin();
            self.report("origin set");
            CommandDecision::Accepted
        };
        let _dropped = self
            .endpoint
            .send(&global::gps_global_origin(&self.origin, self.now_us));
        decision
    }

    /// MAV_CMD_DO_SET_GLOBAL_ORIGIN and MAV_CMD_DO_SET_HOME, acknowledged with the decision.
    pub(super) fn geodetic_command(&mut self, pending: Pending<GeodeticCommand>) {
        let decision = match pending.command() {
            GeodeticCommand::Origin(position) => self.move_origin(position),
            GeodeticCommand::Home(at) => self.set_home(at),
        };
        // A full transmit buffer drops the ack (counted); the sender retries the command.
        let _dropped = self.endpoint.acknowledge(pending, decision);
    }

    /// MAV_CMD_DO_SET_HOME while disarmed: home at `at` (or, `None`, at the vehicle's
    /// position), kept through the next armings until a reboot, and HOME_POSITION sent at
    /// once. Armed it is refused (temporarily): the mission's relative-altitude goals are read
    /// against the home, and moving them under a flying vehicle is what the origin's rule
    /// also forbids. A point the local frame cannot hold is denied.
    fn set_home(&mut self, at: Option<GlobalPosition>) -> CommandDecision {
        if self.armed() {
            self.warn("home not changed: armed");
            return CommandDecision::TemporarilyRejected;
        }
        let local = match at {
            None => Ok(self.snapshot().position),
            Some(global) => self.origin.to_local(global),
        };
        let Ok(home) = local.and_then(|ned| global::Home::at(&self.origin, ned)) else {
            self.warn("home not changed: beyond the local frame");
            return CommandDecision::Denied;
        };
        // A given point is kept as given, not as its local point's rounding.
        let home = global::Home {
            global: at.unwrap_or(home.global),
            ..home
        };
        self.set_home_point(home);
        self.home_set_by_command = true;
        self.report("home set");
        let _dropped = self
            .endpoint
            .send(&global::home_position(&self.home, self.now_us));
        CommandDecision::Accepted
    }

    /// Home at the vehicle's position (at arming; a position beyond the map keeps the old),
    /// and HOME_POSITION with the next telemetry round (as PX4 sends it when it changes), not
    /// at the stream's next 2 Hz slot.
    pub(super) fn move_home_here(&mut self) {
        if let Ok(home) = global::Home::at(&self.origin, self.snapshot().position) {
            self.set_home_point(home);
            self.endpoint.send_stream_once(HOME_POSITION_DATA::ID);
        }
    }

    /// Home at `home`, and the mission's geodetic frame with it.
    fn set_home_point(&mut self, home: global::Home) {
        self.home = home;
        self.endpoint.set_geodetic(crate::link::mission::Geodetic {
            origin: self.origin,
            home,
        });
    }

    /// A STATUSTEXT warning (a full queue counts the drop).
    fn warn(&mut self, text: &str) {
        let _dropped = self
            .endpoint
            .report(MavSeverity::MAV_SEVERITY_WARNING, text);
    }
}
