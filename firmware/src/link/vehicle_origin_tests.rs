//! Tests of the vehicle's geodetic origin and home (issue 15): SET_GPS_GLOBAL_ORIGIN,
//! MAV_CMD_DO_SET_GLOBAL_ORIGIN and the `ORIGIN_*` parameters move the origin while disarmed
//! and not while armed, the global messages follow it, and the persistent record keeps it
//! exactly; MAV_CMD_DO_SET_HOME moves the home while disarmed and arming keeps it.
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
        // Answered with the origin in force, as the message's specification asks.
        let unchanged = (before.lat_e7, before.lon_e7, before.alt_mm);
        assert_eq!(origins(&drain(&mut v)), [unchanged]);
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
    let unchanged = (before.lat_e7, before.lon_e7, before.alt_mm);
    assert_eq!(origins(&drain(&mut v)), [unchanged]);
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

/// A COMMAND_INT (or, `long`, a COMMAND_LONG) of `id` at `at` in `frame`, param1 `p1`.
fn located_command(
    id: MavCmd,
    p1: f32,
    at: GlobalPosition,
    frame: MavFrame,
    long: bool,
) -> Vec<u8> {
    let alt_m = at.alt_mm as f32 / 1000.0;
    if long {
        return frame_bytes(
            &COMMAND_LONG_DATA {
                param1: p1,
                param5: (f64::from(at.lat_e7) * 1e-7) as f32,
                param6: (f64::from(at.lon_e7) * 1e-7) as f32,
                param7: alt_m,
                command: id,
                target_system: VEHICLE_SYSTEM_ID,
                target_component: AUTOPILOT_COMPONENT_ID,
                ..COMMAND_LONG_DATA::DEFAULT
            },
            GCS,
        );
    }
    frame_bytes(
        &COMMAND_INT_DATA {
            param1: p1,
            x: at.lat_e7,
            y: at.lon_e7,
            z: alt_m,
            command: id,
            frame,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            ..COMMAND_INT_DATA::DEFAULT
        },
        GCS,
    )
}

fn set_global_origin(at: GlobalPosition, long: bool) -> Vec<u8> {
    let id = MavCmd::MAV_CMD_DO_SET_GLOBAL_ORIGIN;
    located_command(id, 0.0, at, MavFrame::MAV_FRAME_GLOBAL, long)
}

fn homes(messages: &[MavMessage]) -> Vec<(i32, i32, i32)> {
    messages
        .iter()
        .filter_map(|m| match m {
            MavMessage::HOME_POSITION(h) => Some((h.latitude, h.longitude, h.altitude)),
            _ => None,
        })
        .collect()
}

#[test]
fn do_set_global_origin_in_command_int_moves_the_origin_exactly() {
    let mut v = vehicle();
    v.receive(&set_global_origin(MAMMOTH, false));
    let m = drain(&mut v);
    let origin = MavCmd::MAV_CMD_DO_SET_GLOBAL_ORIGIN;
    assert_eq!(acks(&m), [(origin, MavResult::MAV_RESULT_ACCEPTED)]);
    assert_eq!(
        origins(&m),
        [(MAMMOTH.lat_e7, MAMMOTH.lon_e7, MAMMOTH.alt_mm)]
    );
    assert_eq!(v.origin().position(), MAMMOTH, "to the unit of 1e-7 degree");
    assert_eq!(texts(&run(&mut v, 0, 1)), ["origin set"]);
}

#[test]
fn do_set_global_origin_in_command_long_moves_it_to_f32_degrees() {
    let mut v = vehicle();
    v.receive(&set_global_origin(MAMMOTH, true));
    let origin = MavCmd::MAV_CMD_DO_SET_GLOBAL_ORIGIN;
    assert_eq!(
        acks(&drain(&mut v)),
        [(origin, MavResult::MAV_RESULT_ACCEPTED)]
    );
    let set = v.origin().position();
    // f32 degrees near 86 are 7.6e-6 degree apart (76 units of 1e-7): the nearest is within 38.
    assert!((set.lat_e7 - MAMMOTH.lat_e7).abs() <= 40, "{set:?}");
    assert!((set.lon_e7 - MAMMOTH.lon_e7).abs() <= 40, "{set:?}");
    assert_eq!(set.alt_mm, MAMMOTH.alt_mm);
}

#[test]
fn do_set_global_origin_refused_armed_out_of_range_or_in_another_frame_still_answers_the_origin() {
    let origin = MavCmd::MAV_CMD_DO_SET_GLOBAL_ORIGIN;
    let mut v = vehicle();
    let before = v.origin().position();
    let unchanged = (before.lat_e7, before.lon_e7, before.alt_mm);
    let beyond = GlobalPosition {
        lat_e7: 900_000_001,
        ..MAMMOTH
    };
    v.receive(&set_global_origin(beyond, false));
    let m = drain(&mut v);
    assert_eq!(acks(&m), [(origin, MavResult::MAV_RESULT_DENIED)]);
    assert_eq!(origins(&m), [unchanged]);
    // A frame that is not MAV_FRAME_GLOBAL: no location, denied before anything is read.
    let relative = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT;
    v.receive(&located_command(origin, 0.0, MAMMOTH, relative, false));
    assert_eq!(
        acks(&drain(&mut v)),
        [(origin, MavResult::MAV_RESULT_DENIED)]
    );
    armed_at(&mut v, [0.0, 0.0, -1.0], None);
    v.receive(&set_global_origin(MAMMOTH, false));
    let m = drain(&mut v);
    assert_eq!(
        acks(&m),
        [(origin, MavResult::MAV_RESULT_TEMPORARILY_REJECTED)]
    );
    assert_eq!(origins(&m), [unchanged]);
    assert_eq!(v.origin().position(), before);
}

#[test]
fn do_set_home_moves_the_home_while_disarmed_and_arming_keeps_it() {
    let home_cmd = MavCmd::MAV_CMD_DO_SET_HOME;
    let mut v = vehicle();
    // 30 m north-east of the origin, 2 m above it, exactly.
    let origin = v.origin().position();
    let at = GlobalPosition {
        lat_e7: origin.lat_e7 + 1_900,
        lon_e7: origin.lon_e7 + 2_300,
        alt_mm: origin.alt_mm + 2_000,
    };
    v.receive(&located_command(
        home_cmd,
        0.0,
        at,
        MavFrame::MAV_FRAME_GLOBAL,
        false,
    ));
    let m = drain(&mut v);
    assert_eq!(acks(&m), [(home_cmd, MavResult::MAV_RESULT_ACCEPTED)]);
    assert_eq!(homes(&m), [(at.lat_e7, at.lon_e7, at.alt_mm)]);
    assert_eq!(v.home().global, at);
    let [north, east, down] = v.home().ned_m;
    assert!(
        (north - 21.1).abs() < 0.1 && (east - 20.9).abs() < 0.1,
        "{north} {east}"
    );
    assert!((down + 2.0).abs() < 1e-3, "{down}");
    // Arming elsewhere keeps the home a ground station set.
    armed_at(&mut v, [0.0, 0.0, -1.0], None);
    assert_eq!(v.home().global, at);
    // Armed, it is fixed.
    v.receive(&command(home_cmd, 1.0, 0.0));
    let m = drain(&mut v);
    assert_eq!(
        acks(&m),
        [(home_cmd, MavResult::MAV_RESULT_TEMPORARILY_REJECTED)]
    );
    assert_eq!(v.home().global, at);
}

#[test]
fn do_set_home_at_the_current_position_or_refused_when_it_is_not_a_point_of_the_frame() {
    let home_cmd = MavCmd::MAV_CMD_DO_SET_HOME;
    let mut v = vehicle();
    // param1 = 1: the vehicle's own position, the origin on the stand.
    v.receive(&command(home_cmd, 1.0, 0.0));
    assert_eq!(
        acks(&drain(&mut v)),
        [(home_cmd, MavResult::MAV_RESULT_ACCEPTED)]
    );
    assert_eq!(v.home().ned_m, v.snapshot().position);
    // 200 km away: beyond the local frame. param1 = 2: not a choice. Both denied.
    let origin = v.origin().position();
    let far = GlobalPosition {
        lat_e7: origin.lat_e7 + 18_000_000,
        ..origin
    };
    let global = MavFrame::MAV_FRAME_GLOBAL;
    v.receive(&located_command(home_cmd, 0.0, far, global, false));
    v.receive(&located_command(home_cmd, 2.0, origin, global, false));
    let denied = (home_cmd, MavResult::MAV_RESULT_DENIED);
    assert_eq!(acks(&drain(&mut v)), [denied, denied]);
    assert_eq!(v.home().ned_m, v.snapshot().position);
}
