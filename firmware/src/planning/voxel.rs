//! The voxel map of the workspace (paper Section III-A): a 3D occupancy grid of 1 m cubes,
//! one voxel per node, with the prior map's assumed obstacles and the sensor-confirmed states.
//!
//! Voxel `(i, j, k)` is the closed unit cube centred on the integer point `(i, j, k)`; `k` is
//! the h axis (down). The water surface lies on a half-integer `k`, so every voxel is wholly
//! air or wholly water.

use super::evidence::{EvidenceLedger, Reading};
pub use super::voxel_state::VoxelState;
use shared::Medium;

/// Edge length of one voxel, m (paper Section III-A: one voxel per metre).
pub const VOXEL_SIZE_M: f32 = 1.0;

/// Largest number of voxels a [`VoxelMap`] can hold (2 bits each: 16 KiB of state).
pub const MAP_CAPACITY_VOXELS: usize = 65_536;

/// Bytes of packed state for [`MAP_CAPACITY_VOXELS`] voxels at 2 bits per voxel.
const MAP_STATE_BYTES: usize = MAP_CAPACITY_VOXELS / 4;

/// Integer voxel coordinates; `k` is the h axis, positive down.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Voxel {
    /// Index along x.
    pub i: i32,
    /// Index along y.
    pub j: i32,
    /// Index along h (down).
    pub k: i32,
}

impl Voxel {
    /// The voxel centred on `(i, j, k)`.
    pub const fn new(i: i32, j: i32, k: i32) -> Self {
        Self { i, j, k }
    }

    /// Coordinates as an array `[i, j, k]`.
    pub const fn to_array(self) -> [i32; 3] {
        [self.i, self.j, self.k]
    }

    /// The voxel with coordinates `[i, j, k]`.
    pub const fn from_array(c: [i32; 3]) -> Self {
        Self::new(c[0], c[1], c[2])
    }

    /// `other - self`, per axis.
    pub const fn displacement_to(self, other: Voxel) -> [i32; 3] {
        [other.i - self.i, other.j - self.j, other.k - self.k]
    }

    /// Squared Euclidean distance between the centres, in voxels^2 (exact).
    pub const fn distance_squared(self, other: Voxel) -> i64 {
        let di = (other.i - self.i) as i64;
        let dj = (other.j - self.j) as i64;
        let dk = (other.k - self.k) as i64;
        di * di + dj * dj + dk * dk
    }

    /// Euclidean distance between the centres, m.
    pub fn distance_m(self, other: Voxel) -> f32 {
        libm::sqrtf(self.distance_squared(other) as f32) * VOXEL_SIZE_M
    }

    /// The six voxels sharing a face with this one (the steps that obey the collision rule
    /// alone: a segment between face neighbours touches only the two of them).
    pub fn face_neighbours(self) -> impl Iterator<Item = Voxel> {
        FACE_STEPS
            .into_iter()
            .map(move |d| Voxel::new(self.i + d[0], self.j + d[1], self.k + d[2]))
    }
}

/// Displacements to the six face neighbours of a voxel.
pub const FACE_STEPS: [[i32; 3]; 6] = [
    [1, 0, 0],
    [-1, 0, 0],
    [0, 1, 0],
    [0, -1, 0],
    [0, 0, 1],
    [0, 0, -1],
];

/// Where the water surface is: between layer `last_air_layer` (air) and the next (water).
/// The surface's h in voxel coordinates is `last_air_layer + 0.5`; voxels with
/// `k > last_air_layer` are water (h positive down).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WaterLevel {
    last_air_layer: i32,
}

impl WaterLevel {
    /// The surface lying just below layer `last_air_layer`.
    pub const fn below_layer(last_air_layer: i32) -> Self {
        Self { last_air_layer }
    }

    /// The deepest layer of air.
    pub const fn last_air_layer(self) -> i32 {
        self.last_air_layer
    }

    /// The surface's h in voxel coordinates (a half-integer).
    pub fn surface_k(self) -> f32 {
        self.last_air_layer as f32 + 0.5
    }

    /// The medium filling voxel `v`.
    pub const fn medium_of(self, v: Voxel) -> Medium {
        if v.k > self.last_air_layer {
            Medium::Water
        } else {
            Medium::Air
        }
    }
}

/// What the ray caster and the planner need to know about a world of voxels. Implemented by
/// the firmware's [`VoxelMap`] (its belief) and by the simulator's cave truth.
pub trait Occupancy {
    /// True when `v` lies inside the mapped workspace.
    fn in_bounds(&self, v: Voxel) -> bool;
    /// True when `v` holds an obstacle. Voxels outside the bounds are obstacles (the walls).
    fn is_obstacle(&self, v: Voxel) -> bool;
    /// The water surface.
    fn water_level(&self) -> WaterLevel;
}

/// Why a [`VoxelMap`] could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapError {
    /// A dimension is zero.
    EmptyDimension,
    /// The map needs more than [`MAP_CAPACITY_VOXELS`] voxels.
    TooLarge {
        /// Voxels the requested dimensions need.
        voxels: u64,
    },
}

impl core::fmt::Display for MapError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            MapError::EmptyDimension => f.write_str("a map dimension is zero"),
            MapError::TooLarge { voxels } => write!(
                f,
                "the map needs {voxels} voxels, more than its capacity of {MAP_CAPACITY_VOXELS}"
            ),
        }
    }
}

/// The onboard map `M`: dimensions, origin, water level and 2 bits of [`VoxelState`] per
/// voxel in a fixed array. Voxels run over `0..dims[axis]` on each axis.
#[derive(Debug, Clone)]
pub struct VoxelMap {
    dims: [u32; 3],
    origin_m: [f32; 3],
    water_level: WaterLevel,
    state_bits: [u8; MAP_STATE_BYTES],
    evidence: EvidenceLedger,
}

impl VoxelMap {
    /// An all-[`VoxelState::Free`] map of `dims` voxels whose voxel `(0,0,0)` is centred on
    /// the world point `origin_m` (inertial frame, m).
    pub fn new(
        dims: [u32; 3],
        origin_m: [f32; 3],
        water_level: WaterLevel,
    ) -> Result<Self, MapError> {
        if dims.contains(&0) {
            return Err(MapError::EmptyDimension);
        }
        let voxels = dims.iter().map(|&d| u64::from(d)).product::<u64>();
        if voxels > MAP_CAPACITY_VOXELS as u64 {
            return Err(MapError::TooLarge { voxels });
        }
        Ok(Self {
            dims,
            origin_m,
            water_level,
            state_bits: [0; MAP_STATE_BYTES],
            evidence: EvidenceLedger::default(),
        })
    }

    /// Voxels per axis.
    pub const fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// Number of voxels in the map.
    pub const fn voxel_count(&self) -> usize {
        (self.dims[0] * self.dims[1] * self.dims[2]) as usize
    }

    /// Linear index of an in-bounds voxel (`i` fastest), `None` outside the map.
    pub fn index_of(&self, v: Voxel) -> Option<usize> {
        let c = v.to_array();
        let mut index = 0usize;
        for axis in (0..3).rev() {
            let d = self.dims[axis] as i64;
            let x = i64::from(c[axis]);
            if x < 0 || x >= d {
                return None;
            }
            index = index * d as usize + x as usize;
        }
        Some(index)
    }

    /// The voxel with linear index `index` (inverse of [`Self::index_of`]).
    pub fn voxel_at_index(&self, index: usize) -> Option<Voxel> {
        if index >= self.voxel_count() {
            return None;
        }
        let nx = self.dims[0] as usize;
        let ny = self.dims[1] as usize;
        Some(Voxel::new(
            (index % nx) as i32,
            ((index / nx) % ny) as i32,
            (index / (nx * ny)) as i32,
        ))
    }

    /// State of `v`; `None` outside the map.
    pub fn state(&self, v: Voxel) -> Option<VoxelState> {
        let index = self.index_of(v)?;
        let byte = self.state_bits.get(index / 4)?;
        Some(VoxelState::from_bits(byte >> ((index % 4) * 2)))
    }

    /// Sets the state of `v`; returns the previous state, `None` (and no change) outside the map.
    /// A change closes any dispute over `v` (see [`Self::weigh`]).
    pub fn set_state(&mut self, v: Voxel, state: VoxelState) -> Option<VoxelState> {
        let index = self.index_of(v)?;
        let previous = self.write_state(index, state)?;
        if previous != state {
            self.evidence.forget(index);
        }
        Some(previous)
    }

    fn write_state(&mut self, index: usize, state: VoxelState) -> Option<VoxelState> {
        let byte = self.state_bits.get_mut(index / 4)?;
        let shift = (index % 4) * 2;
        let previous = VoxelState::from_bits(*byte >> shift);
        *byte = (*byte & !(0b11 << shift)) | ((state as u8) << shift);
        Some(previous)
    }

    /// Weighs a range `reading` of `v` against its state ([`EvidenceLedger::weigh`]) and stores
    /// the outcome; returns the previous and the new state, `None` outside the map.
    pub fn weigh(&mut self, v: Voxel, reading: Reading) -> Option<(VoxelState, VoxelState)> {
        let index = self.index_of(v)?;
        let previous = self.state(v)?;
        let state = self.evidence.weigh(index, previous, reading);
        self.write_state(index, state)?;
        Some((previous, state))
    }

    /// The ledger of disputed voxels.
    pub fn evidence(&self) -> &EvidenceLedger {
        &self.evidence
    }

    /// World position of the centre of `v`, m.
    pub fn voxel_centre_m(&self, v: Voxel) -> [f32; 3] {
        let c = v.to_array();
        core::array::from_fn(|axis| self.origin_m[axis] + c[axis] as f32 * VOXEL_SIZE_M)
    }

    /// The voxel containing the world point `p_m` (nearest centre), `None` outside the map.
    pub fn voxel_at_m(&self, p_m: [f32; 3]) -> Option<Voxel> {
        let c: [f32; 3] = core::array::from_fn(|axis| {
            libm::floorf((p_m[axis] - self.origin_m[axis]) / VOXEL_SIZE_M + 0.5)
        });
        if c.iter()
            .any(|x| !x.is_finite() || x.abs() > i32::MAX as f32 / 2.0)
        {
            return None;
        }
        let v = Voxel::new(c[0] as i32, c[1] as i32, c[2] as i32);
        self.index_of(v).map(|_| v)
    }

    /// Number of voxels of `medium` in the map.
    pub fn medium_voxel_count(&self, medium: Medium) -> usize {
        let layer = self.dims[0] as usize * self.dims[1] as usize;
        let air_layers = (i64::from(self.water_level.last_air_layer()) + 1)
            .clamp(0, i64::from(self.dims[2])) as usize;
        match medium {
            Medium::Air => layer * air_layers,
            Medium::Water => layer * (self.dims[2] as usize - air_layers),
        }
    }
}

impl Occupancy for VoxelMap {
    fn in_bounds(&self, v: Voxel) -> bool {
        self.index_of(v).is_some()
    }

    /// The map's belief: assumed and confirmed obstacles (and everything out of bounds).
    fn is_obstacle(&self, v: Voxel) -> bool {
        self.state(v).is_none_or(VoxelState::is_obstacle)
    }

    fn water_level(&self) -> WaterLevel {
        self.water_level
    }
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;

    fn map(dims: [u32; 3]) -> VoxelMap {
        VoxelMap::new(dims, [10.0, -5.0, 2.0], WaterLevel::below_layer(3)).expect("fits")
    }

    #[test]
    fn states_pack_independently() {
        let mut m = map([7, 5, 9]);
        let states = [
            VoxelState::Free,
            VoxelState::AssumedObstacle,
            VoxelState::ConfirmedFree,
            VoxelState::ConfirmedObstacle,
        ];
        for index in 0..m.voxel_count() {
            let v = m.voxel_at_index(index).expect("in range");
            assert_eq!(m.index_of(v), Some(index));
            m.set_state(v, states[(index * 7 + index / 3) % 4]);
        }
        for index in 0..m.voxel_count() {
            let v = m.voxel_at_index(index).expect("in range");
            assert_eq!(m.state(v), Some(states[(index * 7 + index / 3) % 4]));
        }
    }

    #[test]
    fn out_of_bounds_is_obstacle_and_unchanged() {
        let mut m = map([4, 4, 4]);
        for v in [
            Voxel::new(-1, 0, 0),
            Voxel::new(0, 4, 0),
            Voxel::new(0, 0, 4),
        ] {
            assert!(!m.in_bounds(v));
            assert!(m.is_obstacle(v));
            assert_eq!(m.set_state(v, VoxelState::ConfirmedFree), None);
        }
        assert!(!m.is_obstacle(Voxel::new(3, 3, 3)));
    }

    #[test]
    fn capacity_is_enforced() {
        assert!(VoxelMap::new([64, 64, 16], [0.0; 3], WaterLevel::below_layer(7)).is_ok());
        assert_eq!(
            VoxelMap::new([64, 64, 17], [0.0; 3], WaterLevel::below_layer(7)).err(),
            Some(MapError::TooLarge {
                voxels: 64 * 64 * 17
            })
        );
        assert_eq!(
            VoxelMap::new([0, 4, 4], [0.0; 3], WaterLevel::below_layer(1)).err(),
            Some(MapError::EmptyDimension)
        );
    }

    #[test]
    fn world_transform_round_trips_and_rounds_to_nearest_centre() {
        let m = map([8, 8, 8]);
        let v = Voxel::new(3, 6, 1);
        let c = m.voxel_centre_m(v);
        assert_eq!(c, [13.0, 1.0, 3.0]);
        assert_eq!(m.voxel_at_m(c), Some(v));
        assert_eq!(m.voxel_at_m([13.49, 0.51, 2.6]), Some(v));
        assert_eq!(m.voxel_at_m([9.0, 0.0, 0.0]), None);
    }

    #[test]
    fn water_level_splits_media() {
        let m = map([2, 3, 8]);
        let level = m.water_level();
        assert_eq!(level.surface_k(), 3.5);
        assert_eq!(level.medium_of(Voxel::new(0, 0, 3)), Medium::Air);
        assert_eq!(level.medium_of(Voxel::new(0, 0, 4)), Medium::Water);
        assert_eq!(m.medium_voxel_count(Medium::Air), 2 * 3 * 4);
        assert_eq!(m.medium_voxel_count(Medium::Water), 2 * 3 * 4);
    }
}
