//! Telemetry messages built from a plain [`TelemetrySnapshot`] of the flight stack.
//!
//! HEARTBEAT reports `MAV_TYPE_QUADROTOR` with `MAV_AUTOPILOT_GENERIC`: the airframe is an
//! X quadrotor (paper Section II-E) that also dives; `MAV_TYPE_SUBMARINE` would make ground
//! stations treat it as a surface-launched ROV. The flight state goes into `custom_mode`
//! (its [`FlightState`] number, PX4's main/sub-mode layout, see [`super::modes`]) and the standard `base_mode` flags. An active failsafe raises
//! `system_status` while armed, as ArduPilot and PX4 do: MAV_STATE_CRITICAL while the vehicle
//! flies the failsafe's reaction, MAV_STATE_EMERGENCY when attitude or position control itself
//! is in doubt (IMU lost, estimator diverged); `custom_mode` stays what the vehicle does.

use crate::failsafe::{Alarm, Failsafe, FailsafeSet};
use heapless::{Deque, String};
use shared::mavlink::aqwua::{
    AQWUA_PLANNER_STATUS_DATA, ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, AqwuaMedium,
    AqwuaPlannerState, BATTERY_STATUS_DATA, EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA,
    LOCAL_POSITION_NED_DATA, MavAutopilot, MavBatteryChargeState, MavBatteryFault,
    MavBatteryFunction, MavBatteryMode, MavBatteryType, MavLandedState, MavSeverity, MavState,
    MavSysStatusSensor, MavSysStatusSensorExtended, MavType, MavVtolState, SCALED_PRESSURE_DATA,
    STATUSTEXT_DATA, SYS_STATUS_DATA,
};
use shared::mavlink::mavlink_core::types::CharArray;

/// MAVLink protocol version reported in HEARTBEAT.
pub const MAVLINK_VERSION: u8 = 3;
/// Longest STATUSTEXT text, bytes.
pub const STATUS_TEXT_LEN: usize = 50;
/// Status events waiting to be sent.
pub const STATUS_QUEUE_CAPACITY: usize = 8;

pub use super::modes::FlightState;

/// Battery state for telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BatteryTelemetry {
    /// Bus voltage, V.
    pub voltage: f32,
    /// Current, A.
    pub current: f32,
    /// Charge drawn since boot, A h.
    pub charge_consumed_ah: f32,
    /// Energy drawn since boot, J.
    pub energy_consumed_j: f32,
    /// Remaining fraction 0..1, if estimated.
    pub remaining: Option<f32>,
}

/// Which sensors deliver fresh, plausible data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorHealth {
    /// Gyroscope and accelerometer.
    pub imu: bool,
    /// Water pressure (depth) sensor.
    pub depth: bool,
    /// Odometry (position source).
    pub odometry: bool,
    /// Range sensor array.
    pub range: bool,
    /// Battery monitor.
    pub battery: bool,
}

/// Planner status for AQWUA_PLANNER_STATUS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerTelemetry {
    /// Medium of the vehicle.
    pub medium: AqwuaMedium,
    /// Planner state.
    pub state: AqwuaPlannerState,
    /// Energy of the remaining planned path, J (NaN if unknown).
    pub remaining_energy_j: f32,
    /// Length of the remaining planned path, m (NaN if unknown).
    pub remaining_length_m: f32,
    /// Re-plans of the mission so far.
    pub replans: u32,
}

/// What the flight stack reports, in the firmware's own units and frames.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TelemetrySnapshot {
    /// Milliseconds since boot.
    pub time_boot_ms: u32,
    /// Flight state.
    pub state: FlightState,
    /// Attitude quaternion, Hamilton, scalar first, body (FRD) to inertial (NED).
    pub attitude: [f32; 4],
    /// Body angular rate, rad/s.
    pub body_rate: [f32; 3],
    /// Position, m, inertial NED (h positive down).
    pub position: [f32; 3],
    /// Velocity, m/s, inertial NED.
    pub velocity: [f32; 3],
    /// Battery.
    pub battery: BatteryTelemetry,
    /// Sensor health.
    pub sensors: SensorHealth,
    /// Main loop load, 0..1.
    pub load: f32,
    /// Active failsafes.
    pub failsafe: FailsafeSet,
    /// The pre-arm check passes (SYS_STATUS's MAV_SYS_STATUS_PREARM_CHECK health bit).
    pub armable: bool,
}

/// HEARTBEAT of the vehicle.
pub fn heartbeat(snapshot: &TelemetrySnapshot) -> HEARTBEAT_DATA {
    HEARTBEAT_DATA {
        custom_mode: snapshot.state as u32,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
        base_mode: snapshot.state.base_mode(),
        system_status: system_status(snapshot),
        mavlink_version: MAVLINK_VERSION,
    }
}

/// `system_status`: the flight state's, raised by an active failsafe while armed.
pub fn system_status(snapshot: &TelemetrySnapshot) -> MavState {
    match (snapshot.state.is_armed(), snapshot.failsafe.alarm()) {
        (true, Some(Alarm::Emergency)) => MavState::MAV_STATE_EMERGENCY,
        (true, Some(Alarm::Critical)) => MavState::MAV_STATE_CRITICAL,
        _ => snapshot.state.system_status(),
    }
}

/// STATUSTEXT severity of a failsafe's entry: ALERT when control is in doubt, CRITICAL for
/// a failsafe reaction, WARNING for a rejected sample (the vehicle carries on). Exits are
/// NOTICE.
pub fn failsafe_severity(kind: Failsafe) -> MavSeverity {
    match (kind, kind.alarm()) {
        (Failsafe::SampleRejected, _) => MavSeverity::MAV_SEVERITY_WARNING,
        (_, Alarm::Emergency) => MavSeverity::MAV_SEVERITY_ALERT,
        (_, Alarm::Critical) => MavSeverity::MAV_SEVERITY_CRITICAL,
    }
}

/// SYS_STATUS / BATTERY_STATUS `battery_remaining`: the fraction of the usable battery
/// energy (`FS_BATT_ENERGY`) not yet drawn; `None` without a usable energy.
pub fn battery_remaining(consumed_j: f32, usable_j: f32) -> Option<f32> {
    (usable_j > 0.0 && consumed_j.is_finite())
        .then(|| (1.0 - consumed_j / usable_j).clamp(0.0, 1.0))
}

fn remaining_percent(battery: &BatteryTelemetry) -> i8 {
    battery
        .remaining
        .map_or(-1, |fraction| (fraction.clamp(0.0, 1.0) * 100.0) as i8)
}

/// SYS_STATUS; `comm_errors` is the count of rejected receive frames.
pub fn sys_status(snapshot: &TelemetrySnapshot, comm_errors: u32) -> SYS_STATUS_DATA {
    let health = snapshot.sensors;
    let present = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_VISION_POSITION
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_PROXIMITY
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY
        | MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
    let mut healthy = MavSysStatusSensor::empty();
    for (ok, sensor) in [
        (
            health.imu,
            MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL,
        ),
        (
            health.depth,
            MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
        ),
        (
            health.odometry,
            MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_VISION_POSITION,
        ),
        (
            health.range,
            MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_PROXIMITY,
        ),
        (
            health.battery,
            MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY,
        ),
        (
            snapshot.armable,
            MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK,
        ),
    ] {
        if ok {
            healthy |= sensor;
        }
    }
    let battery = &snapshot.battery;
    SYS_STATUS_DATA {
        onboard_control_sensors_present: present,
        onboard_control_sensors_enabled: present,
        onboard_control_sensors_health: healthy,
        load: (snapshot.load.clamp(0.0, 1.0) * 1000.0) as u16,
        voltage_battery: (battery.voltage * 1000.0) as u16,
        current_battery: (battery.current * 100.0) as i16,
        drop_rate_comm: 0,
        errors_comm: comm_errors.min(u32::from(u16::MAX)) as u16,
        errors_count1: 0,
        errors_count2: 0,
        errors_count3: 0,
        errors_count4: 0,
        battery_remaining: remaining_percent(battery),
        onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
    }
}

/// ATTITUDE: the attitude as roll, pitch and yaw (Z-Y-X Euler angles of the body FRD to NED
/// rotation, rad) with the body rates.
pub fn attitude(snapshot: &TelemetrySnapshot) -> ATTITUDE_DATA {
    let [w, x, y, z] = snapshot.attitude;
    let [rollspeed, pitchspeed, yawspeed] = snapshot.body_rate;
    ATTITUDE_DATA {
        time_boot_ms: snapshot.time_boot_ms,
        roll: libm::atan2f(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        pitch: libm::asinf((2.0 * (w * y - z * x)).clamp(-1.0, 1.0)),
        yaw: libm::atan2f(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
        rollspeed,
        pitchspeed,
        yawspeed,
    }
}

/// EXTENDED_SYS_STATE: ON_GROUND while disarmed (on the stand), IN_AIR while armed, in air
/// as in water and through the surface (the vehicle flies free in both; MAV_LANDED_STATE has
/// no underwater state, the medium is in STATUSTEXT and AQWUA_PLANNER_STATUS). No VTOL state.
pub fn extended_sys_state(snapshot: &TelemetrySnapshot) -> EXTENDED_SYS_STATE_DATA {
    EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: if snapshot.state.is_armed() {
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        } else {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        },
    }
}

/// SCALED_PRESSURE from the water pressure (depth) sensor's depth below the surface, m:
/// absolute pressure = surface pressure + rho g depth (hPa, `shared::medium`), the water
/// column alone as the differential pressure; no temperature sensor (0).
pub fn scaled_pressure(time_boot_ms: u32, depth_m: f32) -> SCALED_PRESSURE_DATA {
    let water_pa =
        shared::medium::WATER_DENSITY * shared::frames::GRAVITY * f64::from(depth_m.max(0.0));
    SCALED_PRESSURE_DATA {
        time_boot_ms,
        press_abs: ((shared::medium::SURFACE_PRESSURE + water_pa) / 100.0) as f32,
        press_diff: (water_pa / 100.0) as f32,
        temperature: 0,
        temperature_press_diff: 0,
    }
}

/// ATTITUDE_QUATERNION (same convention: Hamilton, w first, body FRD to NED).
pub fn attitude_quaternion(snapshot: &TelemetrySnapshot) -> ATTITUDE_QUATERNION_DATA {
    let [q1, q2, q3, q4] = snapshot.attitude;
    let [rollspeed, pitchspeed, yawspeed] = snapshot.body_rate;
    ATTITUDE_QUATERNION_DATA {
        time_boot_ms: snapshot.time_boot_ms,
        q1,
        q2,
        q3,
        q4,
        rollspeed,
        pitchspeed,
        yawspeed,
        repr_offset_q: [0.0; 4],
    }
}

/// LOCAL_POSITION_NED (the firmware's inertial frame is NED with h down).
pub fn local_position_ned(snapshot: &TelemetrySnapshot) -> LOCAL_POSITION_NED_DATA {
    let [x, y, z] = snapshot.position;
    let [vx, vy, vz] = snapshot.velocity;
    LOCAL_POSITION_NED_DATA {
        time_boot_ms: snapshot.time_boot_ms,
        x,
        y,
        z,
        vx,
        vy,
        vz,
    }
}

/// BATTERY_STATUS with energy consumed in hJ and charge consumed in mAh.
pub fn battery_status(snapshot: &TelemetrySnapshot) -> BATTERY_STATUS_DATA {
    let battery = &snapshot.battery;
    let mut voltages = [u16::MAX; 10];
    voltages[0] = (battery.voltage * 1000.0).clamp(0.0, f32::from(u16::MAX - 1)) as u16;
    BATTERY_STATUS_DATA {
        current_consumed: (battery.charge_consumed_ah * 1000.0) as i32,
        energy_consumed: (battery.energy_consumed_j / 100.0) as i32,
        temperature: i16::MAX,
        voltages,
        current_battery: (battery.current * 100.0) as i16,
        id: 0,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: remaining_percent(battery),
        time_remaining: 0,
        charge_state: MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK,
        voltages_ext: [0; 4],
        mode: MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
        fault_bitmask: MavBatteryFault::empty(),
    }
}

/// AQWUA_PLANNER_STATUS.
pub fn planner_status(time_boot_ms: u32, planner: &PlannerTelemetry) -> AQWUA_PLANNER_STATUS_DATA {
    AQWUA_PLANNER_STATUS_DATA {
        time_boot_ms,
        medium: planner.medium,
        planner_state: planner.state,
        remaining_energy: planner.remaining_energy_j,
        remaining_length: planner.remaining_length_m,
        replans: planner.replans,
    }
}

/// The status event queue is full; the event was dropped (and counted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StatusQueueFull;

/// Bounded queue of STATUSTEXT events.
#[derive(Debug, Default)]
pub struct StatusQueue {
    events: Deque<(MavSeverity, String<STATUS_TEXT_LEN>), STATUS_QUEUE_CAPACITY>,
    dropped: u32,
}

impl StatusQueue {
    /// Queues an event; text beyond [`STATUS_TEXT_LEN`] bytes is cut at a character boundary.
    pub fn push(&mut self, severity: MavSeverity, text: &str) -> Result<(), StatusQueueFull> {
        let mut stored = String::new();
        for character in text.chars() {
            if stored.push(character).is_err() {
                break;
            }
        }
        self.events.push_back((severity, stored)).map_err(|_| {
            self.dropped = self.dropped.wrapping_add(1);
            StatusQueueFull
        })
    }

    /// Events dropped because the queue was full.
    pub fn dropped(&self) -> u32 {
        self.dropped
    }

    /// The oldest event as a STATUSTEXT, without removing it.
    pub fn peek(&self) -> Option<STATUSTEXT_DATA> {
        let (severity, text) = self.events.front()?;
        Some(STATUSTEXT_DATA {
            severity: *severity,
            text: CharArray::from(text.as_str()),
            id: 0,
            chunk_seq: 0,
        })
    }

    /// Removes the oldest event.
    pub fn pop(&mut self) {
        let _sent = self.events.pop_front();
    }
}
