//! The AQWUA MAVLink 2 dialect, defined once for the firmware and the simulator.
//!
//! [`aqwua`] is generated at build time by `mavlink-bindgen` from `mavlink/aqwua.xml`: the
//! upstream `common` message set plus the project messages
//! [`AQWUA_RANGE_SCAN`](aqwua::AQWUA_RANGE_SCAN_DATA) (44000, one sweep of the 26-ray range
//! array), [`AQWUA_DEPTH`](aqwua::AQWUA_DEPTH_DATA) (44001, water depth from the pressure
//! sensor), [`AQWUA_PLANNER_STATUS`](aqwua::AQWUA_PLANNER_STATUS_DATA) (44002, medium and
//! planner state) and [`AQWUA_POWER`](aqwua::AQWUA_POWER_DATA) (44003, the battery power
//! monitor in the loop: HIL_SENSOR has no battery fields). Extension fields are included.
//!
//! Depth travels in its own message rather than in `HIL_SENSOR.abs_pressure`: the vehicle
//! carries an air barometer and a separate water pressure sensor, and sending depth in metres
//! keeps water density and surface pressure out of the link contract.
//!
//! Send single messages through [`MessageData`] (one message type per call) rather than the
//! whole [`aqwua::MavMessage`] enum: serialising the enum links every message of the set.

include!(concat!(env!("OUT_DIR"), "/aqwua_module.rs"));

pub use aqwua::MavMessage;
pub use mavlink_core;
pub use mavlink_core::{MavHeader, MavlinkVersion, Message, MessageData};

/// MAVLink 2 start-of-frame marker.
pub const MAGIC_V2: u8 = 0xFD;
/// MAVLink 1 start-of-frame marker.
pub const MAGIC_V1: u8 = 0xFE;
/// Largest MAVLink payload, bytes.
pub const MAX_PAYLOAD_LEN: usize = 255;
