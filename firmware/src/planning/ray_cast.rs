//! The ideal range sensor array (paper Section III-C): the 26 rays of [`super::rays`] cast
//! against a world's truth. A ray stops at the first touch group holding an obstacle
//! (touching by the supercover rule), never crosses the water surface (it ends on the last
//! group wholly on its own side) and ends at its maximum range. One pass over each ray's
//! supercover. The simulator's sensor (`sitl::range_sensor`), the firmware's tests and the
//! measurement board all cast with it.

use super::rays::{RAY_DIRECTIONS, RayExtent, ray_steps};
use super::supercover::Supercover;
use super::voxel::{Occupancy, Voxel};
use crate::hal::{RangeReading, RangeScan};

/// Where a ray from the centre of `sensor` along `direction` ends in `truth`.
pub fn ray_extent(
    truth: &impl Occupancy,
    sensor: Voxel,
    direction: [i8; 3],
    max_range_m: f32,
) -> RayExtent {
    let level = truth.water_level();
    let side = level.medium_of(sensor);
    let steps = ray_steps(direction, max_range_m);
    let mut group = 1;
    let mut obstacle_in_group = false;
    let mut other_side_in_group = false;
    let resolve = |group: u32, obstacle: bool, other_side: bool| {
        if obstacle {
            Some(RayExtent::Hit { group })
        } else if other_side {
            Some(RayExtent::Clear {
                last_group: group - 1,
            })
        } else {
            None
        }
    };
    for covered in Supercover::ray(sensor, direction, steps).skip(1) {
        if covered.group != group {
            if let Some(extent) = resolve(group, obstacle_in_group, other_side_in_group) {
                return extent;
            }
            group = covered.group;
            obstacle_in_group = false;
            other_side_in_group = false;
        }
        if level.medium_of(covered.voxel) == side {
            obstacle_in_group |= truth.is_obstacle(covered.voxel);
        } else {
            other_side_in_group = true;
        }
    }
    if steps >= 1
        && let Some(extent) = resolve(group, obstacle_in_group, other_side_in_group)
    {
        return extent;
    }
    RayExtent::Clear { last_group: steps }
}

/// One reading of the ray along `direction`.
pub fn cast_ray(
    truth: &impl Occupancy,
    sensor: Voxel,
    direction: [i8; 3],
    max_range_m: f32,
) -> RangeReading {
    ray_extent(truth, sensor, direction, max_range_m).to_reading(direction)
}

/// One sweep of all 26 rays from the centre of `sensor`.
pub fn scan(truth: &impl Occupancy, sensor: Voxel, max_range_m: f32) -> RangeScan {
    let mut out = RangeScan::default();
    for (reading, direction) in out.rays.iter_mut().zip(RAY_DIRECTIONS) {
        *reading = cast_ray(truth, sensor, direction, max_range_m);
    }
    out
}
