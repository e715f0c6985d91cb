//! The range sensor array as the planner sees it (paper Section III-C): rays from the
//! vehicle's voxel centre in the 26 neighbourhood directions (45 degree resolution), each a
//! supercover walk between voxel centres, and the map update from one [`RangeScan`].
//!
//! Ray geometry shared with the simulator's caster: a ray in direction `d` advances `|d|`
//! metres per voxel step and touches, at the half-way point of step `g`, the voxels of its
//! touch group `g` (see [`Supercover::ray`]). A ray that stops on an obstacle in group `g`
//! reports the contact distance `(g - 1/2) |d|` with `hit`; a ray that ends after group `g`
//! (maximum range, or the next group would cross the water surface) reports `g |d|`
//! without `hit`.

use heapless::Vec;

use super::supercover::Supercover;
use super::voxel::{Occupancy, VOXEL_SIZE_M, Voxel, VoxelMap, VoxelState};
use crate::hal::{RANGE_RAYS, RangeReading, RangeScan};

/// Default maximum range of every ray, m (paper Section III-C: radius 5 m).
pub const DEFAULT_MAX_RANGE_M: f32 = 5.0;

/// The 26 ray directions, in the order of [`RangeScan::rays`]: every non-zero vector with
/// components in {-1, 0, 1}, enumerated with `i` fastest then `j` then `k`.
pub const RAY_DIRECTIONS: [[i8; 3]; RANGE_RAYS] = [
    [-1, -1, -1],
    [0, -1, -1],
    [1, -1, -1],
    [-1, 0, -1],
    [0, 0, -1],
    [1, 0, -1],
    [-1, 1, -1],
    [0, 1, -1],
    [1, 1, -1],
    [-1, -1, 0],
    [0, -1, 0],
    [1, -1, 0],
    [-1, 0, 0],
    [1, 0, 0],
    [-1, 1, 0],
    [0, 1, 0],
    [1, 1, 0],
    [-1, -1, 1],
    [0, -1, 1],
    [1, -1, 1],
    [-1, 0, 1],
    [0, 0, 1],
    [1, 0, 1],
    [-1, 1, 1],
    [0, 1, 1],
    [1, 1, 1],
];

/// Capacity of the list of voxels whose state one scan changed.
pub const SCAN_CHANGES_CAPACITY: usize = 256;

/// Capacity of the list of voxels one scan saw free (the set `S_i` of Section III-C).
pub const SENSED_VOXELS_CAPACITY: usize = 256;

/// Length of one voxel step along `direction`, m.
pub fn step_length_m(direction: [i8; 3]) -> f32 {
    let nonzero = direction.iter().filter(|&&c| c != 0).count();
    libm::sqrtf(nonzero as f32) * VOXEL_SIZE_M
}

/// Whole voxel steps a ray of `max_range_m` takes along `direction` (it ends on a centre).
pub fn ray_steps(direction: [i8; 3], max_range_m: f32) -> u32 {
    let step = step_length_m(direction);
    if step <= 0.0 || max_range_m.is_nan() || max_range_m <= 0.0 {
        return 0;
    }
    // A small tolerance keeps exactly representable ranges (e.g. 2 sqrt 2) on their step.
    libm::floorf(max_range_m / step + 1.0e-4) as u32
}

/// Where one ray ended, in touch groups of its supercover walk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RayExtent {
    /// The ray saw groups `0..=last_group` free and stopped there without a hit.
    Clear {
        /// Last group seen.
        last_group: u32,
    },
    /// Groups `0..group` were free; group `group` holds an obstacle.
    Hit {
        /// Group touched first by an obstacle (>= 1).
        group: u32,
    },
}

impl RayExtent {
    /// The reading the sensor reports for this extent along `direction`.
    pub fn to_reading(self, direction: [i8; 3]) -> RangeReading {
        let step = step_length_m(direction);
        match self {
            RayExtent::Clear { last_group } => RangeReading {
                distance: last_group as f32 * step,
                hit: false,
            },
            RayExtent::Hit { group } => RangeReading {
                distance: (group as f32 - 0.5) * step,
                hit: true,
            },
        }
    }

    /// The extent a reading along `direction` encodes (inverse of [`Self::to_reading`]),
    /// limited to `max_steps`; `None` for a non-finite or negative distance.
    pub fn from_reading(reading: RangeReading, direction: [i8; 3], max_steps: u32) -> Option<Self> {
        let step = step_length_m(direction);
        if !reading.distance.is_finite() || reading.distance < 0.0 || step <= 0.0 {
            return None;
        }
        let steps = reading.distance / step;
        if reading.hit {
            let group = libm::roundf(steps + 0.5).max(1.0) as u32;
            if group > max_steps {
                // The obstacle lies beyond the array's range: nothing on the ray was seen.
                return Some(RayExtent::Clear {
                    last_group: max_steps,
                });
            }
            Some(RayExtent::Hit { group })
        } else {
            Some(RayExtent::Clear {
                last_group: (libm::roundf(steps) as u32).min(max_steps),
            })
        }
    }
}

/// What one scan changed in the map, for the planner's edge updates.
#[derive(Debug, Clone, Default)]
pub struct ScanUpdate {
    /// Voxels whose state changed (each once).
    pub changed: Vec<Voxel, SCAN_CHANGES_CAPACITY>,
    /// True when more voxels changed than `changed` holds: the planner must re-check all
    /// edges near the sensor instead of only those through `changed`.
    pub changes_overflowed: bool,
    /// Voxels seen free by this scan (`S_i`), each once.
    pub sensed_free: Vec<Voxel, SENSED_VOXELS_CAPACITY>,
    /// True when more voxels were seen free than `sensed_free` holds.
    pub sensed_overflowed: bool,
    /// Hits whose touch group had several candidate voxels, so the obstacle's voxel could
    /// not be told; those voxels keep their state.
    pub ambiguous_hits: u8,
    /// Readings that were not a valid distance and were ignored.
    pub invalid_readings: u8,
}

impl ScanUpdate {
    fn record(&mut self, map: &mut VoxelMap, v: Voxel, state: VoxelState) {
        match map.set_state(v, state) {
            Some(previous) if previous != state && self.changed.push(v).is_err() => {
                self.changes_overflowed = true;
            }
            _ => {}
        }
        if state == VoxelState::ConfirmedFree
            && !self.sensed_free.contains(&v)
            && self.sensed_free.push(v).is_err()
        {
            self.sensed_overflowed = true;
        }
    }
}

/// Updates `map` from one `scan` taken at the centre of `sensor` with rays of
/// `max_range_m` (paper Section III-C): every voxel a ray touched before it stopped becomes
/// [`VoxelState::ConfirmedFree`]; the voxel a ray hit becomes
/// [`VoxelState::ConfirmedObstacle`] when it is the only voxel of its touch group on the
/// sensor's side of the surface that is out of bounds or not seen free by this or an
/// earlier scan. Voxels behind an obstacle keep their state.
pub fn apply_scan(
    map: &mut VoxelMap,
    sensor: Voxel,
    scan: &RangeScan,
    max_range_m: f32,
) -> ScanUpdate {
    let mut update = ScanUpdate::default();
    let mut extents = [None; RANGE_RAYS];
    // Pass 1: everything before the stop point is free.
    update.record(map, sensor, VoxelState::ConfirmedFree);
    for ((reading, direction), extent) in
        scan.rays.iter().zip(RAY_DIRECTIONS).zip(extents.iter_mut())
    {
        let max_steps = ray_steps(direction, max_range_m);
        *extent = RayExtent::from_reading(*reading, direction, max_steps);
        let free_groups = match *extent {
            None => {
                update.invalid_readings = update.invalid_readings.saturating_add(1);
                continue;
            }
            Some(RayExtent::Clear { last_group }) => last_group,
            Some(RayExtent::Hit { group }) => group - 1,
        };
        for covered in Supercover::ray(sensor, direction, free_groups) {
            if covered.group > 0 {
                update.record(map, covered.voxel, VoxelState::ConfirmedFree);
            }
        }
    }
    // Pass 2: a hit confirms an obstacle only where the group leaves a single candidate.
    let level = map.water_level();
    let side = level.medium_of(sensor);
    for (extent, direction) in extents.iter().zip(RAY_DIRECTIONS) {
        let Some(RayExtent::Hit { group }) = *extent else {
            continue;
        };
        let mut candidates = 0u32;
        let mut candidate = None;
        for covered in Supercover::ray(sensor, direction, group).filter(|c| c.group == group) {
            let v = covered.voxel;
            if level.medium_of(v) != side {
                continue;
            }
            if map.state(v) != Some(VoxelState::ConfirmedFree) {
                candidates += 1;
                candidate = map.in_bounds(v).then_some(v);
            }
        }
        match (candidates, candidate) {
            (1, Some(v)) => update.record(map, v, VoxelState::ConfirmedObstacle),
            (1, None) => {} // the wall at the map's edge
            _ => update.ambiguous_hits = update.ambiguous_hits.saturating_add(1),
        }
    }
    update
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directions_are_the_26_neighbourhood_once_each() {
        for (n, d) in RAY_DIRECTIONS.iter().enumerate() {
            assert_ne!(*d, [0, 0, 0]);
            assert!(RAY_DIRECTIONS.iter().skip(n + 1).all(|e| e != d));
        }
    }

    #[test]
    fn steps_follow_the_range() {
        assert_eq!(ray_steps([1, 0, 0], DEFAULT_MAX_RANGE_M), 5);
        assert_eq!(ray_steps([1, 1, 0], DEFAULT_MAX_RANGE_M), 3);
        assert_eq!(ray_steps([1, 1, 1], DEFAULT_MAX_RANGE_M), 2);
    }

    #[test]
    fn extents_round_trip_through_readings() {
        for d in RAY_DIRECTIONS {
            let max = ray_steps(d, DEFAULT_MAX_RANGE_M);
            for g in 0..=max {
                let clear = RayExtent::Clear { last_group: g };
                assert_eq!(
                    RayExtent::from_reading(clear.to_reading(d), d, max),
                    Some(clear)
                );
                if g >= 1 {
                    let hit = RayExtent::Hit { group: g };
                    assert_eq!(
                        RayExtent::from_reading(hit.to_reading(d), d, max),
                        Some(hit)
                    );
                }
            }
        }
    }
}
