//! Tests of the HIL mapping and the [`Vehicle`] against the `mavlink` crate's encoder and
//! reader (the oracle).
//! Test code only: the parent declares this module under #[cfg(test)].

extern crate std;

use std::vec::Vec;

use shared::mavlink::aqwua::*;
use shared::mavlink::mavlink_core::{MAVLinkV2MessageRaw, MavlinkReader};
use shared::mavlink::{MavHeader, MavMessage, MessageData};

use super::hil::{self, HilAdapter, ROTOR_SPEED_FULL_SCALE};
use super::*;
use crate::flight::{FlightConfig, FlightStack};
use crate::hal::{
    ActuatorFrame, BatterySample, ImuSample, OdometrySample, RANGE_RAYS, RangeReading, RangeScan,
    SensorFrame,
};
use crate::params::FlightParams;

const SIM: (u8, u8) = hil::SIMULATOR_ID;
const GCS: (u8, u8) = (255, 190);

fn frame_bytes<M: MessageData>(message: &M, sender: (u8, u8)) -> Vec<u8> {
    let header = MavHeader {
        system_id: u32::from(sender.0),
        component_id: sender.1,
        sequence: 0,
    };
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_data(header, message);
    raw.raw_bytes().to_vec()
}

fn read_all(bytes: &[u8]) -> Vec<MavMessage> {
    let mut reader = MavlinkReader::new(bytes);
    let mut out = Vec::new();
    while let Ok((_, message)) = reader.read_any_message::<MavMessage>() {
        out.push(message);
    }
    out
}

fn drain(vehicle: &mut Vehicle) -> Vec<MavMessage> {
    let bytes = vehicle.pending_tx().to_vec();
    vehicle.consume_tx(bytes.len());
    read_all(&bytes)
}

/// A ground station's PARAM_SET of `name` to `value` (REAL32).
fn param_set_frame(name: &str, value: f32) -> Vec<u8> {
    frame_bytes(
        &PARAM_SET_DATA {
            param_value: value,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        },
        GCS,
    )
}

/// Uploads a one-item mission: a waypoint `x` forward of the origin (in the wire's
/// `1 / LOCAL_POSITION_SCALE` m), 1 m up; the replies are drained.
fn upload_one_goal(v: &mut Vehicle, x: i32) {
    v.receive(&frame_bytes(
        &MISSION_COUNT_DATA {
            count: 1,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            ..MISSION_COUNT_DATA::DEFAULT
        },
        GCS,
    ));
    drain(v);
    v.receive(&frame_bytes(
        &MISSION_ITEM_INT_DATA {
            x,
            z: -1.0,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            ..MISSION_ITEM_INT_DATA::DEFAULT
        },
        GCS,
    ));
    drain(v);
}

/// The wire bytes of one simulator tick.
fn tick_bytes(frame: &SensorFrame) -> Vec<u8> {
    let m = hil::sensor_messages(frame);
    let mut bytes = Vec::new();
    if let Some(d) = &m.depth {
        bytes.extend(frame_bytes(d, SIM));
    }
    if let Some(o) = &m.odometry {
        bytes.extend(frame_bytes(o, SIM));
    }
    if let Some(p) = &m.power {
        bytes.extend(frame_bytes(p, SIM));
    }
    if let Some(r) = &m.range {
        bytes.extend(frame_bytes(r, SIM));
    }
    bytes.extend(frame_bytes(&m.sensor, SIM));
    bytes
}

fn full_frame(time_us: u64) -> SensorFrame {
    let mut rays = [RangeReading::default(); RANGE_RAYS];
    for (i, ray) in rays.iter_mut().enumerate() {
        *ray = RangeReading {
            distance: 0.5 + i as f32 * 0.1,
            hit: i % 3 == 0,
        };
    }
    SensorFrame {
        time_us,
        imu: Some(ImuSample {
            gyro: [0.01, -0.02, 0.03],
            accel: [0.1, -0.2, -9.81],
        }),
        depth: Some(1.25),
        odometry: Some(OdometrySample {
            position: [1.0, -2.0, 0.5],
            velocity: [0.1, 0.2, -0.3],
        }),
        battery: Some(BatterySample {
            voltage: 22.2,
            current: 12.5,
        }),
        range: Some(RangeScan { rays }),
    }
}

/// The frame at rest at `position` that a stationary vehicle's sensors produce.
fn resting_frame(time_us: u64, position: [f32; 3]) -> SensorFrame {
    SensorFrame {
        time_us,
        imu: Some(ImuSample {
            gyro: [crate::hal::test_dither(0.0, time_us, 1000), 0.0, 0.0],
            accel: [0.0, 0.0, -9.81],
        }),
        depth: None,
        odometry: time_us.is_multiple_of(20_000).then_some(OdometrySample {
            position,
            velocity: [crate::hal::test_dither(0.0, time_us, 20_000), 0.0, 0.0],
        }),
        battery: time_us.is_multiple_of(10_000).then_some(BatterySample {
            voltage: 22.2,
            current: 10.0,
        }),
        range: None,
    }
}

fn adapt(bytes: &[u8], adapter: &mut HilAdapter) -> Vec<SensorFrame> {
    let mut reader = MavlinkReader::new(bytes);
    let mut frames = Vec::new();
    let mut parser = frame::FrameParser::new(&ACCEPTED_MESSAGES);
    let mut input = bytes;
    while let Some(frame) = parser.next_frame(&mut input) {
        if let Some(sensor_frame) = adapter.accept(&decode(&frame).unwrap()) {
            frames.push(sensor_frame);
        }
    }
    // The oracle reads the same number of frames the parser accepted.
    let mut count = 0;
    while reader.read_any_message::<MavMessage>().is_ok() {
        count += 1;
    }
    assert_eq!(count, parser.stats().frames);
    frames
}

#[test]
fn sensor_frames_survive_the_link_unchanged() {
    let mut adapter = HilAdapter::default();
    let full = full_frame(123_456);
    let imu_only = SensorFrame {
        time_us: 124_456,
        imu: full.imu,
        ..SensorFrame::default()
    };
    let nothing = SensorFrame {
        time_us: 125_456,
        ..SensorFrame::default()
    };
    let mut bytes = tick_bytes(&full);
    bytes.extend(tick_bytes(&imu_only));
    bytes.extend(tick_bytes(&nothing));
    assert_eq!(adapt(&bytes, &mut adapter), [full, imu_only, nothing]);
    assert_eq!(adapter.stats().sensor_frames, 3);
    assert_eq!(adapter.stats().non_finite_values, 0);
    assert_eq!(adapter.stats().rejected_messages, 0);
}

#[test]
fn non_finite_values_pass_through_and_are_counted() {
    let mut adapter = HilAdapter::default();
    let mut frame = full_frame(1000);
    frame.imu = Some(ImuSample {
        gyro: [f32::NAN, 0.0, 0.0],
        accel: [0.0, f32::INFINITY, -9.81],
    });
    frame.depth = Some(f32::NAN);
    let out = adapt(&tick_bytes(&frame), &mut adapter);
    let imu = out[0].imu.unwrap();
    assert!(imu.gyro[0].is_nan() && imu.accel[1] == f32::INFINITY);
    assert!(out[0].depth.unwrap().is_nan());
    assert_eq!(adapter.stats().non_finite_values, 3);
}

#[test]
fn auxiliary_messages_of_another_tick_are_rejected() {
    let mut adapter = HilAdapter::default();
    let mut bytes = tick_bytes(&full_frame(1000));
    // Drop the HIL_SENSOR of tick 1000: its depth etc. must not reach tick 2000.
    let sensor_len = frame_bytes(&hil::sensor_messages(&full_frame(1000)).sensor, SIM).len();
    bytes.truncate(bytes.len() - sensor_len);
    bytes.extend(frame_bytes(
        &hil::sensor_messages(&SensorFrame {
            time_us: 2000,
            ..SensorFrame::default()
        })
        .sensor,
        SIM,
    ));
    let out = adapt(&bytes, &mut adapter);
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].depth, None);
    assert_eq!(out[0].odometry, None);
    assert_eq!(adapter.stats().rejected_messages, 1);
}

#[test]
fn actuator_controls_scale_exactly_and_carry_armed() {
    let max_air = shared::motor::max_rotor_speed(
        shared::rotor::RotorConstants::for_medium(shared::Medium::Air).k_q,
    );
    assert!(f64::from(ROTOR_SPEED_FULL_SCALE) > max_air);
    let command = ActuatorFrame {
        rotor_speed: [812.345, 0.0, 1234.5678, 99.99],
        armed: true,
    };
    let message = hil::actuator_controls(&command, 42);
    assert_eq!(message.time_usec, 42);
    assert!(message.controls.iter().all(|c| (0.0..=1.0).contains(c)));
    assert_eq!(hil::actuator_frame(&message), command);
    let disarmed = ActuatorFrame::default();
    assert_eq!(
        hil::actuator_frame(&hil::actuator_controls(&disarmed, 0)),
        disarmed
    );
}

fn vehicle() -> Vehicle {
    Vehicle::new(FlightStack::new(FlightConfig::default(), FlightParams::default()).unwrap())
}

fn actuator_times(messages: &[MavMessage]) -> Vec<u64> {
    messages
        .iter()
        .filter_map(|m| match m {
            MavMessage::HIL_ACTUATOR_CONTROLS(c) => Some(c.time_usec),
            _ => None,
        })
        .collect()
}

/// Runs `ticks` lockstep ticks at rest from `start_us`; returns every message sent.
fn run(vehicle: &mut Vehicle, start_us: u64, ticks: u64) -> Vec<MavMessage> {
    let mut out = Vec::new();
    for k in 0..ticks {
        let t = start_us + k * 1000;
        vehicle.receive(&tick_bytes(&resting_frame(t, [0.0, 0.0, -1.0])));
        let replies = drain(vehicle);
        assert_eq!(actuator_times(&replies), [t], "one answer per HIL_SENSOR");
        out.extend(replies);
    }
    out
}

#[test]
fn every_hil_sensor_gets_one_answer_and_repeats_do_not_step() {
    let mut v = vehicle();
    run(&mut v, 0, 10);
    assert_eq!(v.lockstep_stats().steps, 10);
    let time = v.stack().time();
    // The simulator retries tick 9000: answered again, the stack does not advance.
    v.receive(&tick_bytes(&resting_frame(9000, [0.0; 3])));
    assert_eq!(actuator_times(&drain(&mut v)), [9000]);
    assert_eq!(v.stack().time(), time);
    assert_eq!(v.lockstep_stats().repeated, 1);
}

fn command(id: MavCmd, p1: f32, p2: f32) -> Vec<u8> {
    frame_bytes(
        &COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            command: id,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            ..COMMAND_LONG_DATA::DEFAULT
        },
        GCS,
    )
}

fn acks(messages: &[MavMessage]) -> Vec<(MavCmd, MavResult)> {
    messages
        .iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
            _ => None,
        })
        .collect()
}

fn heartbeats(messages: &[MavMessage]) -> Vec<&HEARTBEAT_DATA> {
    messages
        .iter()
        .filter_map(|m| match m {
            MavMessage::HEARTBEAT(h) => Some(h),
            _ => None,
        })
        .collect()
}

fn texts(messages: &[MavMessage]) -> Vec<std::string::String> {
    messages
        .iter()
        .filter_map(|m| match m {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap().into()),
            _ => None,
        })
        .collect()
}

#[test]
fn commands_are_acked_per_the_stacks_answer_and_the_mission_is_flown() {
    let mut v = vehicle();
    let arm = command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0);
    let start = command(MavCmd::MAV_CMD_MISSION_START, 0.0, 0.0);
    // Before any sensor data the estimator cannot hold a position.
    v.receive(&arm);
    let m = drain(&mut v);
    assert_eq!(
        acks(&m),
        [(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        )]
    );
    run(&mut v, 0, 500);
    v.receive(&start);
    assert_eq!(
        acks(&drain(&mut v)),
        [(MavCmd::MAV_CMD_MISSION_START, MavResult::MAV_RESULT_DENIED)],
        "no mission uploaded"
    );
    v.receive(&arm);
    let m = drain(&mut v);
    assert_eq!(
        acks(&m),
        [(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_ACCEPTED
        )]
    );
    let beat = heartbeats(&m)[0];
    assert!(
        beat.base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
    );
    assert_eq!(beat.custom_mode, FlightState::Hold as u32);
    // Status texts go out with the next tick's periodic work.
    assert_eq!(texts(&run(&mut v, 500_000, 1)), ["armed"]);
    let home = v.start_position().unwrap();
    assert!((home[2] + 1.0).abs() < 0.05, "{home:?}");

    // Upload one goal 0.3 m forward.
    upload_one_goal(&mut v, 3000);
    v.receive(&start);
    let m = drain(&mut v);
    assert_eq!(
        acks(&m),
        [(
            MavCmd::MAV_CMD_MISSION_START,
            MavResult::MAV_RESULT_ACCEPTED
        )]
    );
    assert_eq!(v.state(), FlightState::Mission);
    v.receive(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0));
    assert_eq!(
        acks(&drain(&mut v)),
        [(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_DENIED
        )],
        "no disarm during a mission without force"
    );
    // The resting frames never move, but the trajectory ends on time: the mission completes.
    let m = run(&mut v, 501_000, 3000);
    assert_eq!(v.state(), FlightState::Hold);
    assert!(
        texts(&m).iter().any(|t| t == "mission complete"),
        "{:?}",
        texts(&m)
    );
    v.receive(&command(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0));
    assert_eq!(
        acks(&drain(&mut v)),
        [(
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            MavResult::MAV_RESULT_ACCEPTED
        )]
    );
    assert_eq!(v.state(), FlightState::ReturnToStart);
}

#[test]
fn telemetry_streams_at_the_documented_rates() {
    let mut v = vehicle();
    run(&mut v, 0, 1000);
    // Two full seconds after the first.
    let m = run(&mut v, 1_000_000, 2000);
    let count = |f: fn(&MavMessage) -> bool| m.iter().filter(|x| f(x)).count();
    assert_eq!(count(|x| matches!(x, MavMessage::HEARTBEAT(_))), 2);
    assert_eq!(
        count(|x| matches!(x, MavMessage::ATTITUDE_QUATERNION(_))),
        100
    );
    assert_eq!(
        count(|x| matches!(x, MavMessage::LOCAL_POSITION_NED(_))),
        100
    );
    assert_eq!(count(|x| matches!(x, MavMessage::SYS_STATUS(_))), 4);
    assert_eq!(count(|x| matches!(x, MavMessage::BATTERY_STATUS(_))), 4);
    // The global frame (issue 15): the estimate on the map at the state rate, the origin and
    // home (the origin until the first arming) at the system rate.
    assert_eq!(
        count(|x| matches!(x, MavMessage::GLOBAL_POSITION_INT(_))),
        100
    );
    assert_eq!(count(|x| matches!(x, MavMessage::GPS_GLOBAL_ORIGIN(_))), 4);
    assert_eq!(count(|x| matches!(x, MavMessage::HOME_POSITION(_))), 4);
    let origin = v.origin().position();
    let estimate = v.snapshot().position;
    let last_global = m.iter().rev().find_map(|x| match x {
        MavMessage::GLOBAL_POSITION_INT(g) => Some(g.clone()),
        _ => None,
    });
    let expected_global = v.origin().to_global(estimate).ok();
    assert_eq!(
        last_global.map(|g| (g.lat, g.lon, g.alt)),
        expected_global.map(|g| (g.lat_e7, g.lon_e7, g.alt_mm)),
        "origin {origin:?}"
    );
    let home = m.iter().find_map(|x| match x {
        MavMessage::HOME_POSITION(h) => Some(h.clone()),
        _ => None,
    });
    assert_eq!(
        home.map(|h| (h.latitude, h.longitude, h.altitude)),
        Some((origin.lat_e7, origin.lon_e7, origin.alt_mm))
    );
    let energy: Vec<i32> = m
        .iter()
        .filter_map(|x| match x {
            MavMessage::BATTERY_STATUS(b) => Some(b.energy_consumed),
            _ => None,
        })
        .collect();
    // 22.2 V x 10 A = 222 W; BATTERY_STATUS counts hJ.
    let expected = (v.stack().status().energy_consumed / 100.0) as i32;
    assert!(
        (energy[3] - expected).abs() <= 3,
        "{energy:?} vs {expected}"
    );
    assert!(energy.windows(2).all(|w| w[0] <= w[1]));
}

#[test]
fn parameters_are_listed_and_set_through_the_stack() {
    let mut v = vehicle();
    v.receive(&param_set_frame("AIR_POS_KP_Z", 2.5));
    let m = drain(&mut v);
    let MavMessage::PARAM_VALUE(value) = &m[0] else {
        panic!("{m:?}");
    };
    assert_eq!(value.param_value, 2.5);
    assert_eq!(
        usize::from(value.param_count),
        flight_params::FLIGHT_PARAM_COUNT
    );
    assert_eq!(v.stack().params().air.position.kp[2], 2.5);
}

#[cfg(test)]
#[path = "vehicle_failsafe_tests.rs"]
mod failsafe_tests;

#[cfg(test)]
#[path = "vehicle_persist_tests.rs"]
mod persist_tests;

#[test]
fn a_retransmitted_mission_start_is_acked_without_restarting_the_mission() {
    let mut v = vehicle();
    run(&mut v, 0, 500);
    v.receive(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    drain(&mut v);
    upload_one_goal(&mut v, 30_000);
    let start_with = |confirmation: u8| {
        frame_bytes(
            &COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_MISSION_START,
                confirmation,
                target_system: VEHICLE_SYSTEM_ID,
                target_component: AUTOPILOT_COMPONENT_ID,
                ..COMMAND_LONG_DATA::DEFAULT
            },
            GCS,
        )
    };
    let accepted = [(
        MavCmd::MAV_CMD_MISSION_START,
        MavResult::MAV_RESULT_ACCEPTED,
    )];
    v.receive(&start_with(0));
    assert_eq!(acks(&drain(&mut v)), accepted);
    assert_eq!(
        texts(&run(&mut v, 501_000, 1)),
        ["armed", "mission uploaded", "mission started"]
    );
    // Its ack was lost: the ground station sends it again with confirmation 1.
    v.receive(&start_with(1));
    assert_eq!(acks(&drain(&mut v)), accepted);
    assert!(texts(&run(&mut v, 502_000, 1)).is_empty(), "not restarted");
    assert_eq!(v.state(), FlightState::Mission);
    // A fresh start (confirmation 0) is a new command: the mission starts over.
    v.receive(&start_with(0));
    assert_eq!(acks(&drain(&mut v)), accepted);
    assert_eq!(texts(&run(&mut v, 503_000, 1)), ["mission started"]);
}

/// Armed and at rest at `position` (with `depth` from the water pressure sensor, if any).
fn armed_at(v: &mut Vehicle, position: [f32; 3], depth: Option<f32>) {
    let tick = |v: &mut Vehicle, t: u64| {
        let frame = SensorFrame {
            depth: depth.filter(|_| t.is_multiple_of(10_000)),
            ..resting_frame(t, position)
        };
        v.receive(&tick_bytes(&frame));
        drain(v);
    };
    for k in 0..500 {
        tick(v, k * 1000);
    }
    v.receive(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    assert_eq!(
        acks(&drain(v)),
        [(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_ACCEPTED
        )]
    );
    tick(v, 500_000);
}

/// A disarm without the force code is refused while armed (the vehicle is off its stand, in
/// air or in water): DENIED with a STATUSTEXT warning; param2 = 21196 disarms.
#[test]
fn disarm_in_flight_is_refused_unless_forced_in_air_and_in_water() {
    let water = FlightConfig {
        water_level: 0.0,
        ..FlightConfig::default()
    };
    for (config, position, depth, text) in [
        (
            FlightConfig::default(),
            [0.0, 0.0, -1.0],
            None,
            crate::commander::DISARM_REFUSED_IN_AIR,
        ),
        (
            water,
            [0.0, 0.0, 2.0],
            Some(2.0),
            crate::commander::DISARM_REFUSED_IN_WATER,
        ),
    ] {
        let mut v = Vehicle::new(FlightStack::new(config, FlightParams::default()).unwrap());
        armed_at(&mut v, position, depth);
        assert_eq!(v.state(), FlightState::Hold);
        let disarm = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
        v.receive(&command(disarm, 0.0, 0.0));
        assert_eq!(
            acks(&drain(&mut v)),
            [(disarm, MavResult::MAV_RESULT_DENIED)]
        );
        assert_eq!(v.state(), FlightState::Hold, "{text}");
        assert!(v.stack().status().mode != crate::flight::FlightMode::Disarmed);
        let m = run(&mut v, 501_000, 1);
        assert_eq!(texts(&m), [text]);
        // A wrong force code is no force.
        v.receive(&command(disarm, 0.0, 21195.0));
        assert_eq!(
            acks(&drain(&mut v)),
            [(disarm, MavResult::MAV_RESULT_DENIED)]
        );
        v.receive(&command(
            disarm,
            0.0,
            super::command::FORCE_ARM_DISARM_MAGIC,
        ));
        assert_eq!(
            acks(&drain(&mut v)),
            [(disarm, MavResult::MAV_RESULT_ACCEPTED)]
        );
        assert_eq!(v.state(), FlightState::Standby);
        // Disarmed on the stand, a plain disarm is accepted (nothing to refuse).
        v.receive(&command(disarm, 0.0, 0.0));
        assert_eq!(
            acks(&drain(&mut v)),
            [(disarm, MavResult::MAV_RESULT_ACCEPTED)]
        );
    }
}

/// Each link numbers its own frames: the ground station's have no gap although the 1 kHz
/// HIL_ACTUATOR_CONTROLS go out between them on the same byte stream (their own sequence).
#[test]
fn the_ground_link_and_the_hil_link_number_their_frames_apart() {
    let mut v = vehicle();
    let mut ground = Vec::new();
    let mut hil_seq = Vec::new();
    for k in 0..3000u64 {
        if k == 600 {
            v.receive(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
        }
        v.receive(&tick_bytes(&resting_frame(k * 1000, [0.0, 0.0, -1.0])));
        let bytes = v.pending_tx().to_vec();
        v.consume_tx(bytes.len());
        let mut reader = MavlinkReader::new(&bytes[..]);
        while let Ok((header, message)) = reader.read_any_message::<MavMessage>() {
            match message {
                MavMessage::HIL_ACTUATOR_CONTROLS(_) => hil_seq.push(header.sequence),
                _ => ground.push(header.sequence),
            }
        }
    }
    assert_eq!(hil_seq.len(), 3000);
    assert!(
        ground.len() > 300,
        "{} ground frames (past one wrap)",
        ground.len()
    );
    let consecutive = |seqs: &[u8]| seqs.iter().enumerate().all(|(i, &s)| s == (i % 256) as u8);
    assert!(consecutive(&ground), "{ground:?}");
    assert!(consecutive(&hil_seq), "{hil_seq:?}");
}

#[test]
fn hil_input_from_another_sender_is_refused_and_counted() {
    let mut v = vehicle();
    run(&mut v, 0, 10);
    let time = v.stack().time();
    // A HIL_SENSOR as a ground station (or any other sender) would inject it, far ahead.
    let mut forged = hil::sensor_messages(&resting_frame(1 << 62, [0.0; 3])).sensor;
    forged.time_usec = 1 << 62;
    v.receive(&frame_bytes(&forged, GCS));
    assert!(actuator_times(&drain(&mut v)).is_empty(), "not answered");
    assert_eq!(v.stack().time(), time, "the stack did not step");
    assert_eq!(v.lockstep_stats().foreign_input, 1);
    // The simulator's next tick flies on.
    run(&mut v, 10_000, 5);
    assert_eq!(v.lockstep_stats().steps, 15);
}

#[test]
fn a_forward_jump_of_hil_time_beyond_the_bound_is_refused_and_the_next_tick_flies() {
    let mut v = vehicle();
    run(&mut v, 0, 10);
    let jump = 9_000 + hil::HIL_TIME_JUMP_LIMIT_US + 1_000;
    v.receive(&tick_bytes(&resting_frame(jump, [0.0, 0.0, -1.0])));
    assert!(actuator_times(&drain(&mut v)).is_empty());
    assert_eq!(v.lockstep_stats().time_jumps, 1);
    assert_eq!(v.lockstep_stats().steps, 10);
    // Within the bound is a step (a simulator may skip ticks it never sent).
    let within = 9_000 + hil::HIL_TIME_JUMP_LIMIT_US;
    v.receive(&tick_bytes(&resting_frame(within, [0.0, 0.0, -1.0])));
    assert_eq!(actuator_times(&drain(&mut v)), [within]);
    assert_eq!(v.lockstep_stats().steps, 11);
}

#[test]
fn a_board_vehicle_takes_no_hil_input_at_all() {
    let stack = FlightStack::new(FlightConfig::default(), FlightParams::default()).unwrap();
    let mut v = Vehicle::without_hil(stack);
    v.receive(&tick_bytes(&full_frame(1_000)));
    assert!(actuator_times(&drain(&mut v)).is_empty());
    // HIL_SENSOR, ODOMETRY, AQWUA_DEPTH, AQWUA_POWER and AQWUA_RANGE_SCAN: each refused.
    assert_eq!(v.lockstep_stats().foreign_input, 5);
    assert_eq!(v.lockstep_stats().steps, 0);
}

#[test]
#[allow(deprecated)]
fn the_ground_station_table_holds_what_a_ground_station_sends_and_no_hil_input() {
    for id in [
        HEARTBEAT_DATA::ID,
        COMMAND_LONG_DATA::ID,
        COMMAND_INT_DATA::ID,
        PARAM_SET_DATA::ID,
        MISSION_ITEM_INT_DATA::ID,
        SETUP_SIGNING_DATA::ID,
        TIMESYNC_DATA::ID,
        SET_GPS_GLOBAL_ORIGIN_DATA::ID,
    ] {
        assert!(is_ground_station_message(id), "{id}");
    }
    for id in [
        HIL_SENSOR_DATA::ID,
        HIL_STATE_QUATERNION_DATA::ID,
        ODOMETRY_DATA::ID,
        AQWUA_DEPTH_DATA::ID,
        AQWUA_POWER_DATA::ID,
        AQWUA_RANGE_SCAN_DATA::ID,
        AQWUA_RANGE_PROBE_DATA::ID,
        HIL_ACTUATOR_CONTROLS_DATA::ID,
    ] {
        assert!(!is_ground_station_message(id), "{id}");
    }
    assert_eq!(
        ACCEPTED_MESSAGES.len() - ground_station_messages().len(),
        7,
        "the HIL input after the ground-station messages"
    );
}

#[path = "modes_tests.rs"]
mod modes_tests;

#[path = "streams_tests.rs"]
mod streams_tests;

#[path = "vehicle_origin_tests.rs"]
mod origin_tests;

#[path = "vehicle_distance_tests.rs"]
mod distance_tests;
