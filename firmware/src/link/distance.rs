//! DISTANCE_SENSOR for the range array (issue 15): one message per ray of a sweep, `id` the
//! ray's index in `RangeScan::rays` (the order of `planning::rays::RAY_DIRECTIONS`).
//!
//! The array's 26 rays point along the map's grid directions, fixed in the NED frame (paper
//! Section III-C), not in the body. Each message's `quaternion` is the ray's direction in the
//! body frame at the time of the sweep (the rotation taking body x onto it, the field's
//! convention), and `orientation` the MAV_SENSOR_ORIENTATION it is within
//! [`STANDARD_ORIENTATION_TOLERANCE_RAD`] of (the six axis rays of a level vehicle at yaw 0:
//! forward, right, back, left, up, down), else MAV_SENSOR_ROTATION_CUSTOM. A ray that stopped on
//! no obstacle (at its range, or at the water surface, which rays do not cross) reads
//! `max_distance + 1` cm, the convention of OBSTACLE_DISTANCE for "nothing within range".
//!
//! Pure: no IO.

use crate::hal::RangeReading;
use crate::math::{Quat, Vec3, quat_from_wxyz, rotate_inverse, shortest_arc, unit3};
use crate::planning::rays::{DEFAULT_MAX_RANGE_M, RAY_DIRECTIONS};
use shared::mavlink::aqwua::{DISTANCE_SENSOR_DATA, MavDistanceSensor, MavSensorOrientation};

/// Largest angle between a ray and a body axis for which the axis' standard orientation is
/// reported, rad (10 deg: the tilt of a braking vehicle still reads "forward").
pub const STANDARD_ORIENTATION_TOLERANCE_RAD: f32 = 0.174_532_93;
/// The array's range, cm (`planning::rays::DEFAULT_MAX_RANGE_M`, what the planner assumes).
pub const MAX_DISTANCE_CM: u16 = (DEFAULT_MAX_RANGE_M * 100.0) as u16;

/// The standard orientations and the body direction each names (FRD).
const STANDARD: [(MavSensorOrientation, [f32; 3]); 6] = [
    (
        MavSensorOrientation::MAV_SENSOR_ROTATION_NONE,
        [1.0, 0.0, 0.0],
    ),
    (
        MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_90,
        [0.0, 1.0, 0.0],
    ),
    (
        MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_180,
        [-1.0, 0.0, 0.0],
    ),
    (
        MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_270,
        [0.0, -1.0, 0.0],
    ),
    (
        MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_90,
        [0.0, 0.0, -1.0],
    ),
    (
        MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_270,
        [0.0, 0.0, 1.0],
    ),
];

/// DISTANCE_SENSOR of ray `ray` reading `reading`, the vehicle at `attitude` (body to NED,
/// `[w, x, y, z]`); `None` for an index beyond the array.
pub fn distance_sensor(
    ray: usize,
    reading: &RangeReading,
    attitude: [f32; 4],
    time_boot_ms: u32,
) -> Option<DISTANCE_SENSOR_DATA> {
    let d = RAY_DIRECTIONS.get(ray)?;
    let ned = unit3(&Vec3::new(
        f32::from(d[0]),
        f32::from(d[1]),
        f32::from(d[2]),
    ))?;
    let [w, x, y, z] = attitude;
    let q: Quat = quat_from_wxyz(w, x, y, z);
    let body = rotate_inverse(&q, &ned);
    let cos_tolerance = libm::cosf(STANDARD_ORIENTATION_TOLERANCE_RAD);
    let orientation = STANDARD
        .iter()
        .find(|(_, axis)| body.dot(&Vec3::from(*axis)) >= cos_tolerance)
        .map_or(
            MavSensorOrientation::MAV_SENSOR_ROTATION_CUSTOM,
            |(o, _)| *o,
        );
    let arc = shortest_arc(&Vec3::new(1.0, 0.0, 0.0), &body);
    let quaternion = [arc.w, arc.i, arc.j, arc.k];
    let quaternion = if quaternion.iter().all(|c| c.is_finite()) {
        quaternion
    } else {
        [0.0; 4]
    };
    let current_distance = if reading.hit && reading.distance.is_finite() {
        libm::roundf(reading.distance * 100.0).clamp(0.0, f32::from(MAX_DISTANCE_CM)) as u16
    } else {
        MAX_DISTANCE_CM + 1
    };
    Some(DISTANCE_SENSOR_DATA {
        time_boot_ms,
        min_distance: 0,
        max_distance: MAX_DISTANCE_CM,
        current_distance,
        mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_UNKNOWN,
        id: ray as u8,
        orientation,
        covariance: u8::MAX,
        horizontal_fov: 0.0,
        vertical_fov: 0.0,
        quaternion,
        signal_quality: 0,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::math::rotate;

    const LEVEL: [f32; 4] = [1.0, 0.0, 0.0, 0.0];

    fn ray_of(direction: [i8; 3]) -> usize {
        RAY_DIRECTIONS.iter().position(|d| *d == direction).unwrap()
    }

    #[test]
    fn a_level_vehicle_reports_the_axis_rays_in_their_standard_orientations() {
        let hit = RangeReading {
            distance: 1.234,
            hit: true,
        };
        for (direction, expected) in [
            ([1, 0, 0], MavSensorOrientation::MAV_SENSOR_ROTATION_NONE),
            ([0, 1, 0], MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_90),
            (
                [-1, 0, 0],
                MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_180,
            ),
            (
                [0, -1, 0],
                MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_270,
            ),
            (
                [0, 0, -1],
                MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_90,
            ),
            (
                [0, 0, 1],
                MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_270,
            ),
            ([1, 1, 0], MavSensorOrientation::MAV_SENSOR_ROTATION_CUSTOM),
            ([1, 1, 1], MavSensorOrientation::MAV_SENSOR_ROTATION_CUSTOM),
        ] {
            let ray = ray_of(direction);
            let m = distance_sensor(ray, &hit, LEVEL, 7).unwrap();
            assert_eq!(m.orientation, expected, "{direction:?}");
            assert_eq!(
                (m.id, m.current_distance, m.time_boot_ms),
                (ray as u8, 123, 7)
            );
            // The quaternion takes body x onto the ray.
            let [w, x, y, z] = m.quaternion;
            let onto = rotate(&quat_from_wxyz(w, x, y, z), &Vec3::new(1.0, 0.0, 0.0));
            let d = Vec3::new(
                f32::from(direction[0]),
                f32::from(direction[1]),
                f32::from(direction[2]),
            )
            .normalize();
            assert!((onto - d).norm() < 1e-5, "{direction:?}: {onto:?}");
        }
    }

    #[test]
    fn the_rays_turn_against_the_body_and_a_miss_reads_beyond_the_range() {
        // Yawed 90 deg right: the north ray is on the vehicle's left.
        let half = core::f32::consts::FRAC_PI_4;
        let yawed = [libm::cosf(half), 0.0, 0.0, libm::sinf(half)];
        let miss = RangeReading {
            distance: 5.0,
            hit: false,
        };
        let m = distance_sensor(ray_of([1, 0, 0]), &miss, yawed, 0).unwrap();
        assert_eq!(
            m.orientation,
            MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_270
        );
        assert_eq!(m.current_distance, MAX_DISTANCE_CM + 1);
        assert!(distance_sensor(26, &miss, LEVEL, 0).is_none());
        let nan = RangeReading {
            distance: f32::NAN,
            hit: true,
        };
        let m = distance_sensor(0, &nan, LEVEL, 0).unwrap();
        assert_eq!(m.current_distance, MAX_DISTANCE_CM + 1);
    }
}
