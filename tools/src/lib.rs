//! `tools` library: the parts of the tools that benchmarks and tests call in-process.

pub mod campaign;
pub mod completeness;
pub mod error;
pub mod plan;
pub mod soak;

pub use error::{DbError, Error, Result};
