//! Tests of the telemetry stream rates ([`super::super::streams`]): the table alone, and
//! MAV_CMD_SET_MESSAGE_INTERVAL / MAV_CMD_GET_MESSAGE_INTERVAL / MESSAGE_INTERVAL against a
//! vehicle on the link.
//! Test code only: the parent declares this module under #[cfg(test)].

use super::*;
use crate::link::streams::{IntervalRefusal, MIN_INTERVAL_US, StreamTable};

#[test]
fn the_table_lowers_raises_within_the_bound_and_refuses_garbage() {
    let mut table = StreamTable::new();
    let attitude = ATTITUDE_DATA::ID as f32;
    assert_eq!(
        table.interval(attitude).interval_us,
        20_000,
        "50 Hz default"
    );
    assert_eq!(table.set(attitude, 100_000.0, 0), Ok(()));
    let due: usize = (0..1_000u64)
        .filter(|ms| table.due(ATTITUDE_DATA::ID, ms * 1000))
        .count();
    assert_eq!(due, 10, "10 Hz over one second");
    assert_eq!(table.set(attitude, 1.0, 0), Ok(()));
    assert_eq!(
        table.interval(attitude).interval_us,
        MIN_INTERVAL_US as i32,
        "raised only to the bound"
    );
    assert_eq!(table.set(attitude, -1.0, 0), Ok(()));
    assert!((0..1_000u64).all(|ms| !table.due(ATTITUDE_DATA::ID, ms * 1000)));
    assert_eq!(table.interval(attitude).interval_us, -1);
    assert_eq!(table.set(attitude, 0.0, 0), Ok(()));
    assert_eq!(
        table.interval(attitude).interval_us,
        20_000,
        "the default again"
    );
    let heartbeat = HEARTBEAT_DATA::ID as f32;
    assert_eq!(
        table.set(heartbeat, -1.0, 0),
        Err(IntervalRefusal::HeartbeatOff)
    );
    for bad in [0.5, -2.0, f32::NAN, f32::INFINITY] {
        assert_eq!(
            table.set(attitude, bad, 0),
            Err(IntervalRefusal::BadInterval)
        );
    }
    assert_eq!(table.set(1234.0, 0.0, 0), Err(IntervalRefusal::NotStreamed));
    assert_eq!(
        table.set(f32::NAN, 0.0, 0),
        Err(IntervalRefusal::NotStreamed)
    );
    let unknown = table.interval(1234.0);
    assert_eq!((unknown.message_id, unknown.interval_us), (1234, 0));
}

fn intervals(m: &[MavMessage]) -> Vec<(u16, i32)> {
    m.iter()
        .filter_map(|x| match x {
            MavMessage::MESSAGE_INTERVAL(i) => Some((i.message_id, i.interval_us)),
            _ => None,
        })
        .collect()
}

/// A ground station lowers ATTITUDE to 10 Hz and turns SYS_STATUS off; both are answered
/// with MESSAGE_INTERVAL and the streams follow; unknown ids and bad intervals are denied.
#[test]
fn a_ground_station_sets_and_reads_stream_rates() {
    let mut v = vehicle();
    run(&mut v, 0, 10);
    let set = MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL;
    v.receive(&command(set, ATTITUDE_DATA::ID as f32, 100_000.0));
    let m = drain(&mut v);
    assert_eq!(acks(&m), [(set, MavResult::MAV_RESULT_ACCEPTED)]);
    assert_eq!(intervals(&m), [(ATTITUDE_DATA::ID as u16, 100_000)]);
    v.receive(&command(set, SYS_STATUS_DATA::ID as f32, -1.0));
    assert_eq!(
        intervals(&drain(&mut v)),
        [(SYS_STATUS_DATA::ID as u16, -1)]
    );
    // Ticks at 10 ms .. 1008 ms: ATTITUDE from 10 ms every 100 ms, the others on their grid.
    let m = run(&mut v, 10_000, 999);
    let count = |f: fn(&MavMessage) -> bool| m.iter().filter(|x| f(x)).count();
    assert_eq!(count(|x| matches!(x, MavMessage::ATTITUDE(_))), 10);
    assert_eq!(
        count(|x| matches!(x, MavMessage::ATTITUDE_QUATERNION(_))),
        50
    );
    assert_eq!(count(|x| matches!(x, MavMessage::SYS_STATUS(_))), 0);
    assert_eq!(count(|x| matches!(x, MavMessage::BATTERY_STATUS(_))), 2);

    #[allow(deprecated)]
    let get = MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL;
    v.receive(&command(get, SYS_STATUS_DATA::ID as f32, 0.0));
    let m = drain(&mut v);
    assert_eq!(acks(&m), [(get, MavResult::MAV_RESULT_ACCEPTED)]);
    assert_eq!(intervals(&m), [(SYS_STATUS_DATA::ID as u16, -1)]);
    let request = MavCmd::MAV_CMD_REQUEST_MESSAGE;
    v.receive(&command(
        request,
        MESSAGE_INTERVAL_DATA::ID as f32,
        ATTITUDE_DATA::ID as f32,
    ));
    assert_eq!(
        intervals(&drain(&mut v)),
        [(ATTITUDE_DATA::ID as u16, 100_000)]
    );
    v.receive(&command(get, 1234.0, 0.0));
    assert_eq!(intervals(&drain(&mut v)), [(1234, 0)], "not streamed");

    let refused = v.link_stats().commands_refused;
    for (id, interval) in [(1234.0, 0.0), (30.0, 0.5), (0.0, -1.0)] {
        v.receive(&command(set, id, interval));
        assert_eq!(
            acks(&drain(&mut v)),
            [(set, MavResult::MAV_RESULT_DENIED)],
            "{id} {interval}"
        );
    }
    assert_eq!(v.link_stats().commands_refused, refused + 3);
}

/// Every stream of the table is really sent (MESSAGE_INTERVAL reports no stream the vehicle
/// does not have), but for those with nothing to say here: no planner in the flight stack
/// alone, no depth sample in these resting frames (SCALED_PRESSURE is sent only while the depth
/// sensor is fresh, tested with a depth sensor in `discovery_tests`).
#[test]
fn every_stream_of_the_table_is_sent() {
    use shared::mavlink::Message;
    let mut v = vehicle();
    let sent: Vec<u32> = run(&mut v, 0, 1000)
        .iter()
        .map(|m| m.message_id())
        .collect();
    for spec in crate::link::streams::STREAMS {
        if spec.id == AQWUA_PLANNER_STATUS_DATA::ID || spec.id == SCALED_PRESSURE_DATA::ID {
            continue;
        }
        assert!(sent.contains(&spec.id), "stream {} never sent", spec.id);
    }
}

/// MAV_CMD_REQUEST_MESSAGE of a streamed message (HOME_POSITION, which MAVSDK asks for until
/// it has home; GLOBAL_POSITION_INT) is accepted and the message sent once with the next
/// round, even while its stream is off; arming sends the new home at once.
#[test]
fn a_streamed_message_is_sent_once_on_request_and_home_when_it_moves() {
    let mut v = vehicle();
    run(&mut v, 0, 10);
    let set = MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL;
    let home_id = HOME_POSITION_DATA::ID;
    v.receive(&command(set, home_id as f32, -1.0));
    assert_eq!(intervals(&drain(&mut v)), [(home_id as u16, -1)]);
    let homes = |m: &[MavMessage]| {
        m.iter()
            .filter(|x| matches!(x, MavMessage::HOME_POSITION(_)))
            .count()
    };
    assert_eq!(homes(&run(&mut v, 10_000, 1000)), 0, "off");
    let request = MavCmd::MAV_CMD_REQUEST_MESSAGE;
    v.receive(&command(request, home_id as f32, 0.0));
    assert_eq!(
        acks(&drain(&mut v)),
        [(request, MavResult::MAV_RESULT_ACCEPTED)]
    );
    let m = run(&mut v, 1_010_000, 1);
    assert_eq!(homes(&m), 1, "sent with the next round");
    assert_eq!(homes(&run(&mut v, 1_011_000, 1000)), 0, "once");

    v.receive(&command(request, GLOBAL_POSITION_INT_DATA::ID as f32, 0.0));
    assert_eq!(
        acks(&drain(&mut v)),
        [(request, MavResult::MAV_RESULT_ACCEPTED)]
    );
    let m = run(&mut v, 2_011_000, 1);
    assert!(
        m.iter()
            .any(|x| matches!(x, MavMessage::GLOBAL_POSITION_INT(_)))
    );

    v.receive(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    drain(&mut v);
    let m = run(&mut v, 2_012_000, 1);
    assert_eq!(homes(&m), 1, "the new home at arming, its stream off");
}
