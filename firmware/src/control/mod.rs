//! The control chain of paper Section II: position, attitude, mixer.

pub mod attitude;
pub mod disturbance;
pub mod mixer;
pub mod position;
