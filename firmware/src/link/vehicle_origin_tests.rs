//! Tests of the vehicle's geodetic origin (issue 15): SET_GPS_GLOBAL_ORIGIN and the `ORIGIN_*`
//! parameters move it while disarmed and not while armed, the global messages follow it, and
//! the persistent record keeps it exactly.
//! Test code only: the parent declares this module under #[cfg(test)].
#![allow(deprecated)]

use super::*;
use crate::geo::GlobalPosition;
use crate::storage::{RecordSink, RecordSource, StoreError};

/// Mammoth Cave's Historic Entrance, Kentucky: 37.1870 N, 86.1005 W, 200 m.
const MAMMOTH: GlobalPosition = GlobalPosition {
    lat_e7: 371_870_123,
    lon_e7: -861_005_321,
    alt_mm: 200_456,
};

fn set_origin(position: GlobalPosition) -> Vec<u8> {
    frame_bytes(
        &SET_GPS_GLOBAL_ORIGIN_DATA {
            latitude: position.lat_e7,
            longitude: position.lon_e7,
            altitude: position.alt_mm,
            target_system: VEHICLE_SYSTEM_ID,
            time_usec: 0,
        },
        GCS,
    )
}

fn origins(messages: &[MavMessage]) -> Vec<(i32, i32, i32)> {
    messages
        .iter()
        .filter_map(|m| match m {
            MavMessage::GPS_GLOBAL_ORIGIN(o) => Some((o.latitude, o.longitude, o.altitude)),
            _ => None,
        })
        .collect()
}

#[test]
fn set_gps_global_origin_moves_the_origin_exactly_and_is_answered() {
    let mut v = vehicle();
    v.receive(&set_origin(MAMMOTH));
    let m = drain(&mut v);
    let exact = (MAMMOTH.lat_e7, MAMMOTH.lon_e7, MAMMOTH.alt_mm);
    assert_eq!(origins(&m), [exact], "{m:?}");
    // STATUSTEXT goes out with the next tick's link work.
    assert_eq!(texts(&run(&mut v, 0, 1)), ["origin set"]);
    assert_eq!(v.origin().position(), MAMMOTH);
    assert_eq!(v.stack().params().origin, MAMMOTH);
    // Home follows until the first arming: it is the origin then.
    assert_eq!(v.home().global, MAMMOTH);
    // The parameters read it in degrees.
    let lat = v
        .stack()
        .params()
        .get(v.stack().params().index_of("ORIGIN_LAT").unwrap());
    assert!((lat.unwrap() - 37.187_01).abs() < 2e-5, "{lat:?}");
    // And the streams carry it: GLOBAL_POSITION_INT of the estimate at (0, 0, 0) is the origin.
    let streamed = run(&mut v, 1000, 1000);
    assert_eq!(origins(&streamed).last(), Some(&exact));
}

#[test]
fn an_origin_out_of_range_is_refused_and_changes_nothing() {
    let mut v = vehicle();
    let before = v.origin().position();
    for (k, bad) in [
        GlobalPosition {
            lat_e7: 900_000_001,
            ..MAMMOTH
        },
        GlobalPosition {
            lon_e7: i32::MIN,
            ..MAMMOTH
        },
    ]
    .into_iter()
    .enumerate()
    {
        v.receive(&set_origin(bad));
        assert!(origins(&drain(&mut v)).is_empty());
        let m = run(&mut v, k as u64 * 1000, 1);
        assert_eq!(texts(&m), ["origin not changed: out of range"]);
        assert_eq!(v.origin().position(), before);
    }
}

#[test]
fn armed_the_origin_is_fixed_by_message_and_by_parameter() {
    let mut v = vehicle();
    armed_at(&mut v, [0.0, 0.0, -1.0], None);
    let before = v.origin().position();
    v.receive(&set_origin(MAMMOTH));
    assert!(origins(&drain(&mut v)).is_empty());
    assert_eq!(
        texts(&run(&mut v, 501_000, 1)),
        ["origin not changed: armed"]
    );
    v.receive(&param_set_frame("ORIGIN_LAT", 10.0));
    let m = drain(&mut v);
    let MavMessage::PARAM_VALUE(value) = &m[0] else {
        panic!("{m:?}");
    };
    // The refused write is answered with the value in effect.
    assert!((value.param_value - before.lat_e7 as f32 * 1e-7).abs() < 1e-5);
    assert_eq!(v.origin().position(), before);
}

#[test]
fn the_origin_parameters_move_the_origin_while_disarmed() {
    let mut v = vehicle();
    v.receive(&param_set_frame("ORIGIN_LON", -86.1005));
    v.receive(&param_set_frame("ORIGIN_ALT", 200.5));
    drain(&mut v);
    let origin = v.origin().position();
    assert!((origin.lon_e7 + 861_005_000).abs() <= 38, "{origin:?}");
    assert_eq!(origin.alt_mm, 200_500);
    assert_eq!(v.home().global, origin);
}

/// A store in memory.
#[derive(Default)]
struct Memory(Vec<u8>);

impl RecordSource for Memory {
    fn read_record(&mut self, out: &mut [u8]) -> Result<usize, StoreError> {
        let n = self.0.len().min(out.len());
        out[..n].copy_from_slice(&self.0[..n]);
        Ok(n)
    }
}

impl RecordSink for Memory {
    fn write_record(&mut self, bytes: &[u8]) -> Result<(), StoreError> {
        self.0 = bytes.to_vec();
        Ok(())
    }
}

#[test]
fn the_origin_survives_a_reboot_to_the_unit_of_1e_7_degree() {
    let mut v = vehicle();
    let mut store = Memory::default();
    v.receive(&set_origin(MAMMOTH));
    v.persist(&mut store);
    assert!(!store.0.is_empty());
    let mut rebooted = vehicle();
    assert_ne!(rebooted.origin().position(), MAMMOTH);
    rebooted.restore(&mut store).unwrap();
    assert_eq!(rebooted.origin().position(), MAMMOTH);
    assert_eq!(rebooted.stack().params().origin, MAMMOTH);
}
