//! Tests of the range sweeps sent as DISTANCE_SENSOR (issue 15).
//! Test code only: the parent declares this module under #[cfg(test)].

use super::*;
use crate::link::distance::MAX_DISTANCE_CM;

fn distance_sensors(messages: &[MavMessage]) -> Vec<DISTANCE_SENSOR_DATA> {
    messages
        .iter()
        .filter_map(|m| match m {
            MavMessage::DISTANCE_SENSOR(d) => Some(d.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn a_sweep_goes_out_as_26_distance_sensors_a_few_per_tick_in_ray_order() {
    let mut v = vehicle();
    run(&mut v, 0, 10);
    let sweep = full_frame(10_000);
    v.receive(&tick_bytes(&sweep));
    let mut sent = Vec::new();
    let mut per_tick = Vec::new();
    let first = distance_sensors(&drain(&mut v));
    per_tick.push(first.len());
    sent.extend(first);
    for k in 0..10 {
        let d = distance_sensors(&run(&mut v, 11_000 + k * 1000, 1));
        per_tick.push(d.len());
        sent.extend(d);
    }
    assert_eq!(per_tick, [4, 4, 4, 4, 4, 4, 2, 0, 0, 0, 0]);
    let ids: Vec<u8> = sent.iter().map(|d| d.id).collect();
    assert_eq!(ids, (0..26).collect::<Vec<u8>>());
    let rays = sweep.range.unwrap().rays;
    for (d, reading) in sent.iter().zip(rays) {
        let expected = if reading.hit {
            (reading.distance * 100.0).round() as u16
        } else {
            MAX_DISTANCE_CM + 1
        };
        assert_eq!(d.current_distance, expected, "ray {}", d.id);
        assert_eq!(d.max_distance, MAX_DISTANCE_CM);
        assert_eq!(d.time_boot_ms, 10);
    }
}
