//! The simulated range sensor array (paper Section III-C): the 26 rays of
//! `firmware::planning::rays` cast against the world's truth by the firmware's ideal caster
//! (`firmware::planning::ray_cast`), re-exported here for the simulator's callers.

pub use firmware::planning::ray_cast::{cast_ray, ray_extent, scan};

#[cfg(test)]
#[allow(clippy::panic)]
mod tests {
    use super::*;
    use firmware::hal::RangeReading;
    use firmware::planning::rays::RAY_DIRECTIONS;
    use firmware::planning::rays::{DEFAULT_MAX_RANGE_M, apply_scan, step_length_m};
    use firmware::planning::voxel::{Occupancy, Voxel};
    use firmware::planning::voxel::{VoxelMap, VoxelState, WaterLevel};
    use proptest::prelude::*;

    /// A truth world: obstacles are the map's `AssumedObstacle` voxels.
    fn world(dims: [u32; 3], last_air: i32, obstacles: &[Voxel]) -> VoxelMap {
        let mut m = VoxelMap::new(dims, [0.0; 3], WaterLevel::below_layer(last_air))
            .unwrap_or_else(|e| panic!("{e:?}"));
        for &v in obstacles {
            m.set_state(v, VoxelState::AssumedObstacle);
        }
        m
    }

    /// Voxels touched by the point `sensor + (n / 20) direction` (independent of the
    /// supercover walk): per axis every integer within 1/2, in units of 1/20 voxel.
    fn touched_at(sensor: Voxel, direction: [i8; 3], n: i64) -> impl Iterator<Item = Voxel> {
        let c = sensor.to_array();
        let scaled: [i64; 3] =
            core::array::from_fn(|x| 20 * i64::from(c[x]) + n * i64::from(direction[x]));
        let candidates = |x: i64| {
            [x.div_euclid(20), x.div_euclid(20) + 1]
                .into_iter()
                .filter(move |v| (x - 20 * v).abs() <= 10)
        };
        candidates(scaled[0]).flat_map(move |i| {
            candidates(scaled[1]).flat_map(move |j| {
                candidates(scaled[2]).map(move |k| Voxel::new(i as i32, j as i32, k as i32))
            })
        })
    }

    #[test]
    fn stops_at_obstacle_and_hides_what_lies_behind() {
        let sensor = Voxel::new(2, 5, 2);
        let truth = world([12, 12, 6], 5, &[Voxel::new(5, 5, 2), Voxel::new(7, 5, 2)]);
        let reading = cast_ray(&truth, sensor, [1, 0, 0], DEFAULT_MAX_RANGE_M);
        assert!(reading.hit);
        assert!((reading.distance - 2.5).abs() < 1e-6);

        let mut map = world([12, 12, 6], 5, &[]);
        let update = apply_scan(
            &mut map,
            sensor,
            &scan(&truth, sensor, DEFAULT_MAX_RANGE_M),
            DEFAULT_MAX_RANGE_M,
        );
        assert_eq!(
            map.state(Voxel::new(3, 5, 2)),
            Some(VoxelState::ConfirmedFree)
        );
        assert_eq!(
            map.state(Voxel::new(4, 5, 2)),
            Some(VoxelState::ConfirmedFree)
        );
        assert_eq!(
            map.state(Voxel::new(5, 5, 2)),
            Some(VoxelState::ConfirmedObstacle)
        );
        assert_eq!(map.state(Voxel::new(6, 5, 2)), Some(VoxelState::Free));
        assert_eq!(map.state(Voxel::new(7, 5, 2)), Some(VoxelState::Free));
        assert!(update.changed.contains(&Voxel::new(5, 5, 2)));
        assert!(!update.changes_overflowed);
        // Open directions see out to the range: 5 voxels along -x would leave the map at i = -1.
        assert_eq!(
            map.state(Voxel::new(0, 5, 2)),
            Some(VoxelState::ConfirmedFree)
        );
        assert_eq!(
            map.state(Voxel::new(2, 10, 2)),
            Some(VoxelState::ConfirmedFree)
        );
        assert_eq!(map.state(Voxel::new(2, 11, 2)), Some(VoxelState::Free));
    }

    #[test]
    fn never_crosses_the_surface() {
        let truth = world([10, 10, 10], 4, &[]);
        let in_air = Voxel::new(5, 5, 3);
        let down = cast_ray(&truth, in_air, [0, 0, 1], DEFAULT_MAX_RANGE_M);
        assert!(!down.hit);
        assert!((down.distance - 1.0).abs() < 1e-6, "{down:?}");
        let at_surface = Voxel::new(5, 5, 4);
        let diagonal = cast_ray(&truth, at_surface, [1, 1, 1], DEFAULT_MAX_RANGE_M);
        assert_eq!(
            diagonal,
            RangeReading {
                distance: 0.0,
                hit: false
            }
        );
        let mut map = world([10, 10, 10], 4, &[]);
        apply_scan(
            &mut map,
            in_air,
            &scan(&truth, in_air, DEFAULT_MAX_RANGE_M),
            DEFAULT_MAX_RANGE_M,
        );
        for index in 0..map.voxel_count() {
            let Some(v) = map.voxel_at_index(index) else {
                continue;
            };
            if v.k >= 5 {
                assert_eq!(
                    map.state(v),
                    Some(VoxelState::Free),
                    "{v:?} across the surface was sensed"
                );
            }
        }
        assert_eq!(
            map.state(Voxel::new(5, 5, 4)),
            Some(VoxelState::ConfirmedFree)
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        #[test]
        fn rays_agree_with_point_sampling(
            obstacles in proptest::collection::vec(proptest::array::uniform3(0i32..9), 0..40),
            sensor in proptest::array::uniform3(1i32..8),
            last_air in 0i32..9,
        ) {
            let obstacles: Vec<Voxel> = obstacles.into_iter().map(Voxel::from_array).collect();
            let sensor = Voxel::from_array(sensor);
            let truth = world([9, 9, 9], last_air, &obstacles);
            prop_assume!(!truth.is_obstacle(sensor));
            let side = truth.water_level().medium_of(sensor);
            for direction in RAY_DIRECTIONS {
                let reading = cast_ray(&truth, sensor, direction, DEFAULT_MAX_RANGE_M);
                let steps_travelled = reading.distance / step_length_m(direction);
                let stop = (f64::from(steps_travelled) * 20.0).round() as i64;
                // Everything strictly before the stop point is free and on the sensor's side.
                for n in 0..stop {
                    for v in touched_at(sensor, direction, n) {
                        prop_assert!(truth.water_level().medium_of(v) == side, "crossed the surface at {:?}", v);
                        prop_assert!(!truth.is_obstacle(v), "passed through {:?}", v);
                    }
                }
                let at_stop: Vec<Voxel> = touched_at(sensor, direction, stop).collect();
                if reading.hit {
                    prop_assert!(at_stop.iter().any(|&v| truth.is_obstacle(v) && truth.water_level().medium_of(v) == side));
                } else {
                    prop_assert!(at_stop.iter().all(|&v| !truth.is_obstacle(v)));
                    let max = DEFAULT_MAX_RANGE_M / step_length_m(direction);
                    if steps_travelled + 1.0 <= max + 1e-3 {
                        // Stopped early: the next half step touches the other medium.
                        let next: Vec<Voxel> = touched_at(sensor, direction, stop + 10).collect();
                        prop_assert!(next.iter().any(|&v| truth.water_level().medium_of(v) != side));
                    }
                }
            }
        }
    }
}
