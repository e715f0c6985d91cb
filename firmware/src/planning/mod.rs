//! Motion planning for air and water (paper Section III).

pub mod supercover;
pub mod voxel;
