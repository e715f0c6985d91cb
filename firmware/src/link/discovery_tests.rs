//! Tests of the discovery and plumbing answers ([`super::discovery`]) through the vehicle:
//! COMMAND_INT as COMMAND_LONG, PING, TIMESYNC, the MAVFTP NAK, MAV_CMD_REQUEST_MESSAGE, and
//! the telemetry a ground station reads (ATTITUDE, EXTENDED_SYS_STATE, MISSION_CURRENT,
//! MISSION_ITEM_REACHED, SYS_STATUS's pre-arm bit and `battery_remaining`).
//! Test code only: the parent declares this module under #[cfg(test)].
#![allow(deprecated)]

extern crate std;

use std::vec::Vec;

use shared::mavlink::aqwua::*;
use shared::mavlink::mavlink_core::{MAVLinkV2MessageRaw, MavlinkReader};
use shared::mavlink::{MavHeader, MavMessage, MessageData};

use super::*;
use crate::flight::{FlightConfig, FlightStack};
use crate::params::FlightParams;

const GCS: (u8, u8) = (255, 190);

fn frame<M: MessageData>(message: &M) -> Vec<u8> {
    let header = MavHeader {
        system_id: u32::from(GCS.0),
        component_id: GCS.1,
        sequence: 0,
    };
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_data(header, message);
    raw.raw_bytes().to_vec()
}

fn drain(v: &mut Vehicle) -> Vec<MavMessage> {
    let bytes = v.pending_tx().to_vec();
    v.consume_tx(bytes.len());
    let mut reader = MavlinkReader::new(&bytes[..]);
    let mut out = Vec::new();
    while let Ok((_, message)) = reader.read_any_message::<MavMessage>() {
        out.push(message);
    }
    out
}

fn vehicle() -> Vehicle {
    Vehicle::new(FlightStack::new(FlightConfig::default(), FlightParams::default()).unwrap())
}

fn command_int(command: MavCmd, p1: f32) -> COMMAND_INT_DATA {
    COMMAND_INT_DATA {
        param1: p1,
        command,
        target_system: VEHICLE_SYSTEM_ID,
        target_component: AUTOPILOT_COMPONENT_ID,
        ..COMMAND_INT_DATA::DEFAULT
    }
}

fn acks(m: &[MavMessage]) -> Vec<(MavCmd, MavResult)> {
    m.iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
            _ => None,
        })
        .collect()
}

#[test]
fn command_int_is_acked_like_command_long() {
    let mut v = vehicle();
    v.receive(&frame(&command_int(MavCmd::MAV_CMD_DO_SET_ROI_NONE, 0.0)));
    assert_eq!(
        acks(&drain(&mut v)),
        [(
            MavCmd::MAV_CMD_DO_SET_ROI_NONE,
            MavResult::MAV_RESULT_UNSUPPORTED
        )]
    );
    // Arming before the estimator runs: the same refusal as over COMMAND_LONG.
    v.receive(&frame(&command_int(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        1.0,
    )));
    assert_eq!(
        acks(&drain(&mut v)),
        [(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        )]
    );
}

#[test]
fn request_message_answers_the_version_messages_and_refuses_others() {
    let mut v = vehicle();
    let request = MavCmd::MAV_CMD_REQUEST_MESSAGE;
    v.receive(&frame(&command_int(
        request,
        AUTOPILOT_VERSION_DATA::ID as f32,
    )));
    let m = drain(&mut v);
    assert_eq!(acks(&m), [(request, MavResult::MAV_RESULT_ACCEPTED)]);
    let Some(MavMessage::AUTOPILOT_VERSION(version)) = m.get(1) else {
        panic!("{m:?}");
    };
    assert!(
        version
            .capabilities
            .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2)
    );
    assert!(
        !version
            .capabilities
            .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP),
        "no file server"
    );
    v.receive(&frame(&COMMAND_LONG_DATA {
        param1: PROTOCOL_VERSION_DATA::ID as f32,
        command: request,
        target_system: VEHICLE_SYSTEM_ID,
        target_component: AUTOPILOT_COMPONENT_ID,
        ..COMMAND_LONG_DATA::DEFAULT
    }));
    let m = drain(&mut v);
    assert_eq!(acks(&m), [(request, MavResult::MAV_RESULT_ACCEPTED)]);
    assert!(
        matches!(m.get(1), Some(MavMessage::PROTOCOL_VERSION(p)) if p.version == 200 && p.min_version == 100),
        "{m:?}"
    );
    // RC_CHANNELS: this vehicle has no radio, so nothing streams it.
    v.receive(&frame(&command_int(request, 65.0)));
    assert_eq!(
        acks(&drain(&mut v)),
        [(request, MavResult::MAV_RESULT_UNSUPPORTED)]
    );
}

#[test]
fn ping_timesync_and_ftp_are_answered() {
    let mut v = vehicle();
    v.receive(&frame(&PING_DATA {
        time_usec: 123_456,
        seq: 7,
        target_system: 0,
        target_component: 0,
    }));
    assert_eq!(
        drain(&mut v),
        [MavMessage::PING(PING_DATA {
            time_usec: 123_456,
            seq: 7,
            target_system: GCS.0,
            target_component: GCS.1,
        })]
    );
    // A ping reply addressed to us is not answered again.
    v.receive(&frame(&PING_DATA {
        seq: 8,
        target_system: VEHICLE_SYSTEM_ID,
        target_component: AUTOPILOT_COMPONENT_ID,
        ..PING_DATA::DEFAULT
    }));
    assert!(drain(&mut v).is_empty());
    v.receive(&frame(&TIMESYNC_DATA {
        tc1: 0,
        ts1: 42,
        ..TIMESYNC_DATA::DEFAULT
    }));
    let m = drain(&mut v);
    assert!(
        matches!(m.as_slice(), [MavMessage::TIMESYNC(t)] if t.ts1 == 42 && t.target_system == GCS.0),
        "{m:?}"
    );
    let mut payload = [0u8; 251];
    payload[..4].copy_from_slice(&[5, 0, 0, 3]); // seq 5, session 0, ListDirectory
    v.receive(&frame(&FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: VEHICLE_SYSTEM_ID,
        target_component: AUTOPILOT_COMPONENT_ID,
        payload,
    }));
    let m = drain(&mut v);
    let [MavMessage::FILE_TRANSFER_PROTOCOL(nak)] = m.as_slice() else {
        panic!("{m:?}");
    };
    assert_eq!(nak.target_system, GCS.0);
    assert_eq!(
        nak.payload[..6],
        [6, 0, 0, discovery::FTP_OPCODE_NAK, 1, 3],
        "next seq, NAK of ListDirectory"
    );
    assert_eq!(nak.payload[12], discovery::FTP_ERROR_UNKNOWN_COMMAND);
}

#[test]
fn attitude_extended_state_and_system_status_follow_the_vehicle() {
    let snapshot = TelemetrySnapshot {
        // 90 degrees of yaw.
        attitude: [
            core::f32::consts::FRAC_1_SQRT_2,
            0.0,
            0.0,
            core::f32::consts::FRAC_1_SQRT_2,
        ],
        state: FlightState::Standby,
        armable: true,
        battery: telemetry::BatteryTelemetry {
            remaining: Some(0.25),
            ..Default::default()
        },
        ..TelemetrySnapshot::default()
    };
    let a = telemetry::attitude(&snapshot);
    assert!(a.roll.abs() < 1e-6 && a.pitch.abs() < 1e-6, "{a:?}");
    assert!((a.yaw - core::f32::consts::FRAC_PI_2).abs() < 1e-5, "{a:?}");
    assert_eq!(
        telemetry::extended_sys_state(&snapshot).landed_state,
        MavLandedState::MAV_LANDED_STATE_ON_GROUND
    );
    let armed = TelemetrySnapshot {
        state: FlightState::Hold,
        armable: false,
        ..snapshot
    };
    assert_eq!(
        telemetry::extended_sys_state(&armed).landed_state,
        MavLandedState::MAV_LANDED_STATE_IN_AIR
    );
    let prearm = MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
    let status = telemetry::sys_status(&snapshot, 0);
    assert!(status.onboard_control_sensors_present.contains(prearm));
    assert!(status.onboard_control_sensors_health.contains(prearm));
    assert_eq!(status.battery_remaining, 25);
    assert!(
        !telemetry::sys_status(&armed, 0)
            .onboard_control_sensors_health
            .contains(prearm)
    );
}

#[test]
fn scaled_pressure_is_the_surface_pressure_plus_the_water_column() {
    let at_2m = telemetry::scaled_pressure(5, 2.0);
    // 101325 Pa + 997 kg/m^3 x 9.81 m/s^2 x 2 m = 120886.1 Pa.
    assert!((at_2m.press_abs - 1208.861).abs() < 1e-2, "{at_2m:?}");
    assert!((at_2m.press_diff - 195.611).abs() < 1e-2, "{at_2m:?}");
    assert_eq!(at_2m.time_boot_ms, 5);
    // Out of the water (a negative depth) the sensor reads the surface pressure.
    assert!((telemetry::scaled_pressure(0, -0.5).press_abs - 1013.25).abs() < 1e-3);
}
