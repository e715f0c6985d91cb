//! `tools` library: the parts of the tools that tests drive through their API.

pub mod campaign;
