//! Facts that the firmware, the simulator and the tools agree on, defined once.
//!
//! Every physical constant of the AQWUA stack lives in this crate, with its unit and its
//! source (the paper's Table 1, or a documented choice). Values are `f64`; the firmware
//! converts them to `f32` once, at start-up.
//!
//! Conventions (design brief section 2): SI units; inertial frame x, y horizontal and h
//! positive down (`g = [0, 0, +9.81]`); body frame FRD with the thrust unit vector
//! `[0, 0, -1]`; quaternions Hamilton, scalar first, body to inertial.
#![no_std]

// The host-only `clap` feature derives `clap::ValueEnum`, whose code names `std`.
#[cfg(feature = "clap")]
extern crate std;

pub mod energy_table;
pub mod frames;
pub mod mavlink;
pub mod medium;
pub mod motor;
pub mod rotor;
pub mod transition;
pub mod vehicle;

pub use medium::Medium;
