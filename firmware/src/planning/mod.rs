//! Motion planning for air and water (paper Section III).

pub mod dstar;
pub mod rays;
pub mod supercover;
pub mod voxel;
