//! Edge energy, the planner's one view of what a flight costs: the stop-stop energy table
//! (paper Section II-E) read in place from flash, the pass-through tables of the dynamic
//! edge cost and [`EdgeEnergy`], the [`EdgeCostModel`](super::graph::EdgeCostModel) a mission
//! plans and predicts with.
//!
//! The table format is [`shared::energy_table`]. A table's header carries the hash of the
//! flight parameters it was flown with; planning does not know the flight stack, so the
//! caller computes the key (`crate::flight::flight_parameter_hash`) and passes it to
//! [`EnergyTable::is_built_for`].

mod dynamic;
mod table;

pub use dynamic::{
    DYNAMIC_EXTENT, EMBEDDED_PASS_PASS, EMBEDDED_PASS_REST, EMBEDDED_REST_PASS, EdgeCost,
    EdgeEnergy, PASS_THROUGH_ENDS, PassThroughError, PassThroughTables, ends_name, mission_factor,
};
pub use table::{EMBEDDED_TABLE, EnergyTable, EnergyTableError};
