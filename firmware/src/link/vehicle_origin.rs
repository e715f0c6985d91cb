//! The vehicle's geodetic origin (a child of `vehicle`; issue 15): set by
//! SET_GPS_GLOBAL_ORIGIN or the `ORIGIN_*` parameters (`FlightParams::origin`), only while
//! disarmed, persisted with the parameters, and followed by GLOBAL_POSITION_INT,
//! GPS_GLOBAL_ORIGIN, HOME_POSITION and the global-frame mission items.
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

    /// SET_GPS_GLOBAL_ORIGIN: while disarmed the origin moves there, is persisted, and
    /// GPS_GLOBAL_ORIGIN answers at once; armed, or out of range, it is refused with a
    /// STATUSTEXT saying why.
    pub(super) fn set_global_origin(&mut self, request: &SET_GPS_GLOBAL_ORIGIN_DATA) {
        let position = GlobalPosition {
            lat_e7: request.latitude,
            lon_e7: request.longitude,
            alt_mm: request.altitude,
        };
        if self.armed() {
            let _dropped = self.endpoint.report(
                MavSeverity::MAV_SEVERITY_WARNING,
                "origin not changed: armed",
            );
            return;
        }
        if GeoOrigin::new(position).is_err() {
            let _dropped = self.endpoint.report(
                MavSeverity::MAV_SEVERITY_WARNING,
                "origin not changed: out of range",
            );
            return;
        }
        self.program.stack_mut().params_mut().origin = position;
        self.endpoint.note_persistent_change();
        self.refresh_origin();
        let _dropped = self
            .endpoint
            .send(&global::gps_global_origin(&self.origin, self.now_us));
        self.report("origin set");
    }
}
