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

use super::evidence::Reading;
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
    /// Rays that contradicted a confirmed voxel: a clear stretch through confirmed rock, or
    /// an echo from a group the map holds wholly free (weighed by [`super::evidence`]).
    pub contradicting_rays: u8,
}

impl ScanUpdate {
    fn note_change(&mut self, v: Voxel) {
        if !self.changed.contains(&v) && self.changed.push(v).is_err() {
            self.changes_overflowed = true;
        }
    }

    fn note_sensed_free(&mut self, v: Voxel) {
        if !self.sensed_free.contains(&v) && self.sensed_free.push(v).is_err() {
            self.sensed_overflowed = true;
        }
    }

    /// Sets `v` to `state` outright (the sensor's own voxel).
    fn record(&mut self, map: &mut VoxelMap, v: Voxel, state: VoxelState) {
        if map
            .set_state(v, state)
            .is_some_and(|previous| previous != state)
        {
            self.note_change(v);
        }
        if state == VoxelState::ConfirmedFree {
            self.note_sensed_free(v);
        }
    }

    /// Weighs `reading` of `v` against the map ([`VoxelMap::weigh`]).
    fn weigh(&mut self, map: &mut VoxelMap, v: Voxel, reading: Reading) {
        let Some((previous, state)) = map.weigh(v, reading) else {
            return;
        };
        if previous != state {
            self.note_change(v);
        }
        if reading == Reading::Clear && state == VoxelState::ConfirmedFree {
            self.note_sensed_free(v);
        }
    }
}

/// Where the free stretch a reading claims first meets what cannot be free.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Blocked {
    /// A voxel of this group lies across the water surface: no ray crosses it.
    Surface(u32),
    /// A voxel of this group is confirmed rock: the reading contradicts the map.
    Rock(u32),
}

/// The first group in `1..=free_groups` of the ray from `sensor` along `direction` that a
/// ray cannot have passed, as the map believes.
fn first_blocked_group(
    map: &VoxelMap,
    sensor: Voxel,
    direction: [i8; 3],
    free_groups: u32,
) -> Option<Blocked> {
    let level = map.water_level();
    let side = level.medium_of(sensor);
    Supercover::ray(sensor, direction, free_groups)
        .filter(|c| c.group > 0)
        .find_map(|c| {
            if level.medium_of(c.voxel) != side {
                Some(Blocked::Surface(c.group))
            } else if map.state(c.voxel) == Some(VoxelState::ConfirmedObstacle) {
                Some(Blocked::Rock(c.group))
            } else {
                None
            }
        })
}

/// Updates `map` from one `scan` taken at the centre of `sensor` with rays of
/// `max_range_m` (paper Section III-C): every voxel a ray touched before it stopped is seen
/// free; the voxel a ray hit is seen as an obstacle when it is the only voxel of its touch
/// group on the sensor's side of the surface that is out of bounds or not confirmed free.
/// Voxels behind an obstacle keep their state.
///
/// Beyond the paper, readings of confirmed voxels are weighed, not obeyed
/// ([`super::evidence`]): a clear stretch stops at the first confirmed rock it passes (which
/// it disputes; the echo of that ray, if any, is not used), and an echo from a group the map
/// holds wholly free disputes each of its voxels. A stretch also stops at the water surface,
/// which no ray crosses, whatever a faulty reading claims.
pub fn apply_scan(
    map: &mut VoxelMap,
    sensor: Voxel,
    scan: &RangeScan,
    max_range_m: f32,
) -> ScanUpdate {
    let mut update = ScanUpdate::default();
    let mut hits = [None; RANGE_RAYS];
    // Pass 1: everything before the stop point is seen free.
    update.record(map, sensor, VoxelState::ConfirmedFree);
    for ((reading, direction), hit) in scan.rays.iter().zip(RAY_DIRECTIONS).zip(hits.iter_mut()) {
        let max_steps = ray_steps(direction, max_range_m);
        let (free_groups, echo) = match RayExtent::from_reading(*reading, direction, max_steps) {
            None => {
                update.invalid_readings = update.invalid_readings.saturating_add(1);
                continue;
            }
            Some(RayExtent::Clear { last_group }) => (last_group, None),
            Some(RayExtent::Hit { group }) => (group - 1, Some(group)),
        };
        let blocked = first_blocked_group(map, sensor, direction, free_groups);
        let seen_free = match blocked {
            None => free_groups,
            Some(Blocked::Surface(group) | Blocked::Rock(group)) => group - 1,
        };
        for covered in Supercover::ray(sensor, direction, seen_free) {
            if covered.group > 0 {
                update.weigh(map, covered.voxel, Reading::Clear);
            }
        }
        match blocked {
            None => *hit = echo,
            Some(Blocked::Surface(_)) => {}
            Some(Blocked::Rock(group)) => {
                update.contradicting_rays = update.contradicting_rays.saturating_add(1);
                for covered in Supercover::ray(sensor, direction, group) {
                    if covered.group == group
                        && map.state(covered.voxel) == Some(VoxelState::ConfirmedObstacle)
                    {
                        update.weigh(map, covered.voxel, Reading::Clear);
                    }
                }
            }
        }
    }
    // Pass 2: a hit is an obstacle only where the group leaves a single candidate.
    let level = map.water_level();
    let side = level.medium_of(sensor);
    for (hit, direction) in hits.iter().zip(RAY_DIRECTIONS) {
        let Some(group) = *hit else {
            continue;
        };
        let in_group = || {
            Supercover::ray(sensor, direction, group)
                .filter(move |c| c.group == group && level.medium_of(c.voxel) == side)
                .map(|c| c.voxel)
        };
        let mut candidates = 0u32;
        let mut candidate = None;
        for v in in_group().filter(|&v| map.state(v) != Some(VoxelState::ConfirmedFree)) {
            candidates += 1;
            candidate = map.in_bounds(v).then_some(v);
        }
        match (candidates, candidate) {
            (1, Some(v)) => update.weigh(map, v, Reading::Echo),
            (1, None) => {} // the wall at the map's edge
            (0, _) if in_group().next().is_some() => {
                update.contradicting_rays = update.contradicting_rays.saturating_add(1);
                for v in in_group() {
                    update.weigh(map, v, Reading::Echo);
                }
            }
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

    use crate::planning::evidence::{CLEARS_TO_OVERTURN_OBSTACLE, ECHOES_TO_OVERTURN_FREE};
    use crate::planning::test_support::{map_with, scan_truth};

    fn ray_index(direction: [i8; 3]) -> usize {
        RAY_DIRECTIONS
            .iter()
            .position(|&d| d == direction)
            .expect("one of the 26")
    }

    /// Ray index of direction +x.
    const PLUS_X: usize = 13;

    /// A corridor along +x with rock at i = 3 (`truth`), and the map after a truthful scan
    /// from (0, 2, 2) has confirmed it.
    fn wall_seen() -> (VoxelMap, VoxelMap, Voxel) {
        let sensor = Voxel::new(0, 2, 2);
        let wall = Voxel::new(3, 2, 2);
        let truth = map_with([8, 5, 5], 4, &[wall]);
        let mut map = map_with([8, 5, 5], 4, &[]);
        apply_scan(
            &mut map,
            sensor,
            &scan_truth(&truth, sensor, DEFAULT_MAX_RANGE_M),
            5.0,
        );
        assert_eq!(map.state(wall), Some(VoxelState::ConfirmedObstacle));
        (truth, map, sensor)
    }

    fn missed_echo(truth: &VoxelMap, sensor: Voxel) -> RangeScan {
        let mut scan = scan_truth(truth, sensor, DEFAULT_MAX_RANGE_M);
        scan.rays[PLUS_X] = RayExtent::Clear { last_group: 5 }.to_reading([1, 0, 0]);
        scan
    }

    #[test]
    fn plus_x_is_the_ray_the_tests_blind() {
        assert_eq!(ray_index([1, 0, 0]), PLUS_X);
    }

    #[test]
    fn a_missed_echo_does_not_free_confirmed_rock_or_what_lies_behind_it() {
        let (truth, mut map, sensor) = wall_seen();
        let update = apply_scan(&mut map, sensor, &missed_echo(&truth, sensor), 5.0);
        assert_eq!(update.contradicting_rays, 1);
        assert_eq!(
            map.state(Voxel::new(3, 2, 2)),
            Some(VoxelState::ConfirmedObstacle)
        );
        assert_eq!(map.state(Voxel::new(4, 2, 2)), Some(VoxelState::Free));
        assert!(update.changed.is_empty(), "{:?}", update.changed);
        assert_eq!(map.evidence().disputed(), 1);
        // The next truthful echo counts the dispute back.
        apply_scan(&mut map, sensor, &scan_truth(&truth, sensor, 5.0), 5.0);
        assert_eq!(map.evidence().disputed(), 0);
    }

    #[test]
    fn rock_turns_free_only_after_repeated_clear_readings() {
        let (truth, mut map, sensor) = wall_seen();
        let wall = Voxel::new(3, 2, 2);
        for scans in 1..=CLEARS_TO_OVERTURN_OBSTACLE {
            let update = apply_scan(&mut map, sensor, &missed_echo(&truth, sensor), 5.0);
            let freed = map.state(wall) == Some(VoxelState::ConfirmedFree);
            assert_eq!(freed, scans == CLEARS_TO_OVERTURN_OBSTACLE, "scan {scans}");
            assert_eq!(update.changed.contains(&wall), freed);
        }
        assert_eq!(map.evidence().stats().overturned, 1);
    }

    #[test]
    fn a_wrongly_freed_wall_is_filled_again_by_repeated_echoes() {
        // The first reading of the corridor missed the wall's echo: the wall and the rock
        // behind it were seen "free".
        let sensor = Voxel::new(0, 2, 2);
        let wall = Voxel::new(3, 2, 2);
        let truth = map_with([8, 5, 5], 4, &[wall, Voxel::new(4, 2, 2)]);
        let mut map = map_with([8, 5, 5], 4, &[]);
        apply_scan(&mut map, sensor, &missed_echo(&truth, sensor), 5.0);
        assert_eq!(map.state(wall), Some(VoxelState::ConfirmedFree));
        for scans in 1..=ECHOES_TO_OVERTURN_FREE {
            let update = apply_scan(&mut map, sensor, &scan_truth(&truth, sensor, 5.0), 5.0);
            assert_eq!(update.contradicting_rays, 1);
            let filled = map.state(wall) == Some(VoxelState::ConfirmedObstacle);
            assert_eq!(filled, scans == ECHOES_TO_OVERTURN_FREE, "scan {scans}");
        }
    }

    #[test]
    fn a_single_false_echo_in_seen_free_space_changes_nothing() {
        let sensor = Voxel::new(0, 2, 2);
        let open = map_with([8, 5, 5], 4, &[]);
        let mut map = map_with([8, 5, 5], 4, &[]);
        apply_scan(&mut map, sensor, &scan_truth(&open, sensor, 5.0), 5.0);
        let mut spooked = scan_truth(&open, sensor, 5.0);
        spooked.rays[PLUS_X] = RayExtent::Hit { group: 2 }.to_reading([1, 0, 0]);
        let update = apply_scan(&mut map, sensor, &spooked, 5.0);
        assert!(update.changed.is_empty());
        assert_eq!(
            map.state(Voxel::new(2, 2, 2)),
            Some(VoxelState::ConfirmedFree)
        );
        // The following truthful scans close the dispute.
        apply_scan(&mut map, sensor, &scan_truth(&open, sensor, 5.0), 5.0);
        assert_eq!(map.evidence().disputed(), 0);
    }

    #[test]
    fn a_clear_reading_never_frees_across_the_surface() {
        // Surface below layer 2: the sensor at k = 1 looks down through k = 2 into water.
        let sensor = Voxel::new(2, 2, 1);
        let truth = map_with([5, 5, 6], 1, &[]);
        let mut scan = scan_truth(&truth, sensor, 5.0);
        let down = ray_index([0, 0, 1]);
        scan.rays[down] = RayExtent::Clear { last_group: 5 }.to_reading([0, 0, 1]);
        let mut map = map_with([5, 5, 6], 1, &[]);
        apply_scan(&mut map, sensor, &scan, 5.0);
        for k in 2..6 {
            assert_eq!(
                map.state(Voxel::new(2, 2, k)),
                Some(VoxelState::Free),
                "k = {k}"
            );
        }
    }
}
