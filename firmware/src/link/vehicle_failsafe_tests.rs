//! The failsafes as the ground station sees them: STATUSTEXT on entry and exit, HEARTBEAT
//! `system_status` and `custom_mode`, SYS_STATUS health, and the vehicle's reaction.
//! Test code only: the parent (`vehicle_tests`, whose helpers and oracle it uses) declares this
//! module under #[cfg(test)].

use super::*;
use crate::failsafe::FailsafeParams;

/// Runs `ticks` lockstep ticks at rest from `start_us`, each frame passed through `fault`.
fn run_faulty(
    vehicle: &mut Vehicle,
    start_us: u64,
    ticks: u64,
    fault: fn(&mut SensorFrame),
) -> Vec<MavMessage> {
    let mut out = Vec::new();
    for k in 0..ticks {
        let mut frame = resting_frame(start_us + k * 1000, [0.0, 0.0, -1.0]);
        fault(&mut frame);
        vehicle.receive(&tick_bytes(&frame));
        out.extend(drain(vehicle));
    }
    out
}

fn clean(_: &mut SensorFrame) {}

fn texts_with_severity(messages: &[MavMessage]) -> Vec<(MavSeverity, std::string::String)> {
    messages
        .iter()
        .filter_map(|m| match m {
            MavMessage::STATUSTEXT(t) => Some((t.severity, t.text.to_str().unwrap().into())),
            _ => None,
        })
        .collect()
}

fn last_heartbeat(messages: &[MavMessage]) -> HEARTBEAT_DATA {
    heartbeats(messages)
        .last()
        .map(|b| (*b).clone())
        .expect("a heartbeat")
}

fn last_health(messages: &[MavMessage]) -> MavSysStatusSensor {
    messages
        .iter()
        .rev()
        .find_map(|m| match m {
            MavMessage::SYS_STATUS(s) => Some(s.onboard_control_sensors_health),
            _ => None,
        })
        .expect("a SYS_STATUS")
}

/// A vehicle aligned for 0.5 s, armed and flying a mission toward a goal 30 m ahead; the
/// time of the next tick is 1 s.
fn flying(params: FlightParams) -> Vehicle {
    let mut v = Vehicle::new(FlightStack::new(FlightConfig::default(), params).unwrap());
    run(&mut v, 0, 500);
    v.receive(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    upload_one_goal(&mut v, 300_000);
    v.receive(&command(MavCmd::MAV_CMD_MISSION_START, 0.0, 0.0));
    run(&mut v, 500_000, 500);
    assert_eq!(v.state(), FlightState::Mission);
    v
}

#[test]
fn lost_odometry_is_a_critical_hold_reported_on_entry_and_exit() {
    let mut v = flying(FlightParams::default());
    let m = run_faulty(&mut v, 1_000_000, 1000, |f| f.odometry = None);
    assert!(
        texts_with_severity(&m).contains(&(
            MavSeverity::MAV_SEVERITY_CRITICAL,
            "failsafe: odometry lost, holding".into()
        )),
        "{:?}",
        texts(&m)
    );
    let beat = last_heartbeat(&m);
    assert_eq!(beat.system_status, MavState::MAV_STATE_CRITICAL);
    assert_eq!(
        beat.custom_mode,
        FlightState::Hold as u32,
        "custom_mode says hold"
    );
    assert_eq!(v.state(), FlightState::Hold);
    assert!(v.stack().failsafe_holding());
    let health = last_health(&m);
    assert!(!health.contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_VISION_POSITION));
    assert!(health.contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO));
    // Odometry back for the recovery time: cleared, and the vehicle stays in hold.
    let m = run_faulty(&mut v, 2_000_000, 1500, clean);
    assert!(
        texts_with_severity(&m).contains(&(
            MavSeverity::MAV_SEVERITY_NOTICE,
            "failsafe cleared: odometry back".into()
        )),
        "{:?}",
        texts(&m)
    );
    assert_eq!(last_heartbeat(&m).system_status, MavState::MAV_STATE_ACTIVE);
    assert_eq!(v.state(), FlightState::Hold);
    assert!(last_health(&m).contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_VISION_POSITION));
}

#[test]
fn a_rejected_imu_sample_is_a_warning_and_an_unhealthy_gyro() {
    let mut v = flying(FlightParams::default());
    let mut m = run_faulty(&mut v, 1_000_000, 1, |f| {
        if let Some(imu) = &mut f.imu {
            imu.gyro[1] = f32::NAN;
        }
    });
    m.extend(run_faulty(&mut v, 1_001_000, 600, clean));
    assert!(texts_with_severity(&m).contains(&(
        MavSeverity::MAV_SEVERITY_WARNING,
        "failsafe: implausible sensor sample rejected".into()
    )));
    assert_eq!(v.stack().failsafe().rejected().imu, 1);
    assert_eq!(
        last_heartbeat(&m).system_status,
        MavState::MAV_STATE_CRITICAL
    );
    assert!(!last_health(&m).contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO));
    assert_eq!(v.state(), FlightState::Mission, "the mission goes on");
    let m = run_faulty(&mut v, 1_601_000, 1000, clean);
    assert!(texts(&m).contains(&"failsafe cleared: sensor samples plausible".into()));
    assert_eq!(last_heartbeat(&m).system_status, MavState::MAV_STATE_ACTIVE);
}

#[test]
fn diverged_odometry_is_an_emergency() {
    let mut v = flying(FlightParams::default());
    let m = run_faulty(&mut v, 1_000_000, 1000, |f| {
        if let Some(o) = &mut f.odometry {
            o.position[1] += 5.0;
        }
    });
    assert!(
        texts_with_severity(&m).contains(&(
            MavSeverity::MAV_SEVERITY_ALERT,
            "failsafe: estimator diverged, holding".into()
        )),
        "{:?}",
        texts(&m)
    );
    assert!(
        heartbeats(&m)
            .iter()
            .any(|b| b.system_status == MavState::MAV_STATE_EMERGENCY)
    );
    assert_eq!(v.state(), FlightState::Hold);
}

/// A gyro bias step of 0.05 rad/s on y (the vehicle at rest).
fn gyro_bias_step(frame: &mut SensorFrame) {
    if let Some(imu) = &mut frame.imu {
        imu.gyro[1] += 0.05;
    }
}

#[test]
fn an_inconsistent_imu_is_a_critical_hold_reported_on_entry_and_exit() {
    let mut v = flying(FlightParams::default());
    let m = run_faulty(&mut v, 1_000_000, 5000, gyro_bias_step);
    assert!(
        texts_with_severity(&m).contains(&(
            MavSeverity::MAV_SEVERITY_CRITICAL,
            "failsafe: imu inconsistent, holding".into()
        )),
        "{:?}",
        texts(&m)
    );
    assert!(
        heartbeats(&m)
            .iter()
            .any(|b| b.system_status == MavState::MAV_STATE_CRITICAL
                && b.custom_mode == FlightState::Hold as u32)
    );
    assert_eq!(v.state(), FlightState::Hold);
    // The bias stays; the boosted gains learn it and the failsafe clears.
    let m = run_faulty(&mut v, 6_000_000, 10_000, gyro_bias_step);
    assert!(
        texts_with_severity(&m).contains(&(
            MavSeverity::MAV_SEVERITY_NOTICE,
            "failsafe cleared: imu consistent".into()
        )),
        "{:?}",
        texts(&m)
    );
    assert_eq!(last_heartbeat(&m).system_status, MavState::MAV_STATE_ACTIVE);
}

#[test]
fn the_energy_reserve_turns_a_mission_into_a_return() {
    // 222 W drawn: a 1.2 kJ battery with no reserve turns back at 600 J, after 2.7 s.
    let params = FlightParams {
        failsafe: FailsafeParams {
            battery_energy_j: 1200.0,
            energy_reserve: 0.0,
            ..FailsafeParams::default()
        },
        ..FlightParams::default()
    };
    let mut v = flying(params);
    let m = run_faulty(&mut v, 1_000_000, 2000, clean);
    let texts = texts(&m);
    assert!(
        texts.contains(&"failsafe: energy reserve, returning to start".into())
            && texts.contains(&"returning to start".into()),
        "{texts:?}"
    );
    assert_eq!(v.state(), FlightState::ReturnToStart);
    let beat = last_heartbeat(&m);
    assert_eq!(beat.custom_mode, FlightState::ReturnToStart as u32);
    assert_eq!(beat.system_status, MavState::MAV_STATE_CRITICAL);
}

fn gcs_heartbeat() -> Vec<u8> {
    frame_bytes(
        &HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            ..HEARTBEAT_DATA::DEFAULT
        },
        GCS,
    )
}

fn set_param(v: &mut Vehicle, name: &str, value: f32) {
    v.receive(&param_set_frame(name, value));
    drain(v);
}

#[test]
fn a_lost_gcs_continues_the_mission_unless_configured_otherwise() {
    for (action, expected) in [
        (0.0, FlightState::Mission),
        (1.0, FlightState::Hold),
        (2.0, FlightState::ReturnToStart),
    ] {
        let mut v = flying(FlightParams::default());
        set_param(&mut v, "FS_GCS_ACTION", action);
        v.receive(&gcs_heartbeat());
        drain(&mut v);
        // Silent for 4.9 s: not lost yet.
        let m = run_faulty(&mut v, 1_000_000, 4900, clean);
        assert!(!texts(&m).contains(&"failsafe: gcs link lost".into()));
        let m = run_faulty(&mut v, 5_900_000, 200, clean);
        assert!(
            texts_with_severity(&m).contains(&(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "failsafe: gcs link lost".into()
            )),
            "{action}: {:?}",
            texts(&m)
        );
        assert_eq!(v.state(), expected, "FS_GCS_ACTION = {action}");
        // The link returns: cleared.
        v.receive(&gcs_heartbeat());
        let m = run_faulty(&mut v, 6_100_000, 10, clean);
        assert!(texts(&m).contains(&"failsafe cleared: gcs link back".into()));
    }
}
