//! AQWUA flight software (the system of Semenov, Brown and Otte, "Control and Dynamic Motion
//! Planning for a Hybrid Air-Underwater Quadrotor").
//!
//! `no_std` and heap-free: every algorithm is a plain struct or function with no IO, and
//! every buffer has a named capacity. The same code runs on a Cortex-M4F flight controller
//! and inside the host simulator; the boundary to hardware is the small set of traits in
//! [`hal`].
//!
//! Map of the paper onto the crate:
//!
//! | paper | module |
//! |---|---|
//! | II-A trajectory generator, pre-filter | [`trajectory`] |
//! | II-B / II-C positional controller, air and water | [`control::position`] |
//! | II-D quaternion attitude controller | [`control::attitude`] |
//! | II-E rotor mapping (X configuration) | [`control::mixer`] |
//! | state estimation (not in the paper) | [`estimator`] |
//! | failsafes (not in the paper) | [`failsafe`] |
//! | flight with the IMU lost: a model IMU (not in the paper) | [`imu_model`] |
//! | fixed-rate loops | [`scheduler`], [`flight`] |
//! | measured timing on the Cortex-M4F: instructions to cycles, tick budgets (not in the paper) | [`timing`] |
//! | the vehicle's state machine: commands in, events out (not in the paper) | [`commander`] |
//! | III planning | [`planning`] |
//! | III online loop, III-D hand-over to the trajectory generator | [`mission`], [`autopilot`] |
//! | the cave application (the autopilot as the commander's program) | [`cave`] |
//! | why a mission ended (the words every caller prints) | [`outcome`] |
#![no_std]
// Flight code never panics: a full buffer or bad input is a returned error or a reported state.
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::unreachable,
        clippy::todo,
        clippy::unimplemented
    )
)]

// The host-only `clap` feature derives `clap::ValueEnum`, whose code names `std`.
#[cfg(feature = "clap")]
extern crate std;

pub mod autopilot;
pub mod cave;
pub mod commander;
pub mod control;
pub mod estimator;
pub mod failsafe;
pub mod flight;
pub mod geo;
pub mod hal;
pub mod imu_model;
pub mod link;
pub mod math;
pub mod mission;
pub mod outcome;
pub mod params;
pub mod planning;
pub mod scheduler;
pub mod storage;
pub mod timing;
pub mod trajectory;
