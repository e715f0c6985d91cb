//! The AQWUA software-in-the-loop simulator: the world the firmware flies in.
//!
//! The firmware crate is the flight software; this crate never re-implements control,
//! estimation or planning. It provides the physics, the sensors and the links, and drives
//! the firmware through `firmware::hal`.

pub mod cave;
pub mod cli;
pub mod crossing;
pub mod energy;
pub mod faults;
pub mod figures;
pub mod link;
pub mod linked;
pub mod maneuver;
pub mod mission;
pub mod mission_output;
pub mod output;
pub mod pass_through;
pub mod physics;
pub mod plot;
pub mod qemu;
pub mod range_sensor;
pub mod report;
pub mod scenario;
pub mod sensors;
pub mod sim;
pub mod storage;
pub mod vehicle;
