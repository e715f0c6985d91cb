//! `tools` library: the parts of the tools that benchmarks and tests call in-process.

pub mod campaign;
pub mod completeness;
pub mod plan;
pub mod soak;
