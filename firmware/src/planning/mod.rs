//! Motion planning for air and water (paper Section III).

pub mod dstar;
pub mod edge_pool;
pub mod energy;
pub mod evidence;
pub mod graph;
pub mod lattice;
pub mod planner;
pub mod prm;
pub mod ray_cast;
pub mod rays;
pub mod supercover;
pub mod voxel;
pub mod voxel_state;

#[cfg(test)]
#[allow(clippy::expect_used)] // a test reports failure by panicking
pub(crate) mod test_support;
