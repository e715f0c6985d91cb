//! The belief about one voxel (paper Section III-A): free, assumed obstacle, confirmed free or
//! confirmed obstacle, two bits in the map.

/// What a voxel is believed to be (paper Section III-A: the assumed obstacles of the prior
/// map and the states confirmed by the sensors).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum VoxelState {
    /// The prior map says free; not yet sensed.
    Free = 0,
    /// The prior map says obstacle (`O-bar`); not yet sensed.
    AssumedObstacle = 1,
    /// A sensor saw the voxel free.
    ConfirmedFree = 2,
    /// A sensor saw an obstacle in the voxel (`O`).
    ConfirmedObstacle = 3,
}

impl VoxelState {
    /// The state stored in two bits of the map.
    pub(super) const fn from_bits(bits: u8) -> Self {
        match bits & 0b11 {
            0 => VoxelState::Free,
            1 => VoxelState::AssumedObstacle,
            2 => VoxelState::ConfirmedFree,
            _ => VoxelState::ConfirmedObstacle,
        }
    }

    /// True for an assumed or a confirmed obstacle.
    pub const fn is_obstacle(self) -> bool {
        matches!(
            self,
            VoxelState::AssumedObstacle | VoxelState::ConfirmedObstacle
        )
    }

    /// True once a sensor has seen the voxel.
    pub const fn is_confirmed(self) -> bool {
        matches!(
            self,
            VoxelState::ConfirmedFree | VoxelState::ConfirmedObstacle
        )
    }
}
