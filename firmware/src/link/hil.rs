//! Hardware/software-in-the-loop mapping between MAVLink HIL messages and the [`crate::hal`]
//! frames, both directions, so the simulator and the vehicle share one contract.
//!
//! Per base tick the simulator sends, each stamped with the tick's `time_usec`:
//! - AQWUA_DEPTH, ODOMETRY (MAV_FRAME_LOCAL_NED, position and velocity only), AQWUA_POWER
//!   (battery: HIL_SENSOR has no battery fields) and AQWUA_RANGE_SCAN, each only when that
//!   sensor has a fresh sample;
//! - then one HIL_SENSOR, every tick, which closes the tick: its `fields_updated` bits say
//!   whether the IMU sample is fresh (all six gyro and accelerometer bits, or none). Gyro
//!   and accelerometer go through unchanged in the body FRD frame.
//!
//! The vehicle answers every HIL_SENSOR with exactly one HIL_ACTUATOR_CONTROLS carrying the
//! same `time_usec` (lockstep): `controls[i]` = rotor speed `i` / [`ROTOR_SPEED_FULL_SCALE`]
//! in the rotor order of `shared::vehicle::ROTORS`, `mode` has MAV_MODE_FLAG_SAFETY_ARMED
//! while armed. All values are `f32` on both sides and the full scale is a power of two, so
//! the link changes no value: a run over MAVLink flies exactly like a direct call.
//!
//! Non-finite values are passed on unchanged (the flight stack validates its inputs) and
//! counted in [`HilStats::non_finite_values`].

use super::Inbound;
use crate::hal::{
    ActuatorFrame, BatterySample, ImuSample, OdometrySample, RANGE_RAYS, RangeReading, RangeScan,
    SensorFrame,
};
use shared::mavlink::aqwua::{
    AQWUA_DEPTH_DATA, AQWUA_POWER_DATA, AQWUA_RANGE_SCAN_DATA, HIL_ACTUATOR_CONTROLS_DATA,
    HIL_SENSOR_DATA, HilActuatorControlsFlags, HilSensorUpdatedFlags, MavFrame, MavModeFlag,
    ODOMETRY_DATA,
};

/// Rotor speed that maps to `controls[i] = 1.0`, rad/s. Above the fastest rotor in air
/// (`shared::motor::max_rotor_speed`) and a power of two, so scaling is exact in `f32`.
pub const ROTOR_SPEED_FULL_SCALE: f32 = 2048.0;

/// The `fields_updated` bits of a fresh IMU sample.
pub const IMU_FIELDS: HilSensorUpdatedFlags = HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_XACC
    .union(HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_YACC)
    .union(HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_ZACC)
    .union(HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_XGYRO)
    .union(HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_YGYRO)
    .union(HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_ZGYRO);

/// The messages that carry one [`SensorFrame`], in the order they are sent.
#[derive(Debug, Clone, PartialEq)]
pub struct HilSensorMessages {
    /// Fresh depth.
    pub depth: Option<AQWUA_DEPTH_DATA>,
    /// Fresh odometry.
    pub odometry: Option<ODOMETRY_DATA>,
    /// Fresh battery reading.
    pub power: Option<AQWUA_POWER_DATA>,
    /// Fresh range sweep.
    pub range: Option<AQWUA_RANGE_SCAN_DATA>,
    /// The IMU (or none) and the end of the tick.
    pub sensor: HIL_SENSOR_DATA,
}

/// The messages the simulator sends for `frame`.
pub fn sensor_messages(frame: &SensorFrame) -> HilSensorMessages {
    let time_usec = frame.time_us;
    let (gyro, accel, fields_updated) = match frame.imu {
        Some(imu) => (imu.gyro, imu.accel, IMU_FIELDS),
        None => ([0.0; 3], [0.0; 3], HilSensorUpdatedFlags::empty()),
    };
    let [xgyro, ygyro, zgyro] = gyro;
    let [xacc, yacc, zacc] = accel;
    let odometry = frame.odometry.map(|o| {
        let [x, y, z] = o.position;
        let [vx, vy, vz] = o.velocity;
        ODOMETRY_DATA {
            time_usec,
            x,
            y,
            z,
            vx,
            vy,
            vz,
            // NaN first element: attitude, rates and covariances are not measured.
            q: [f32::NAN, 0.0, 0.0, 0.0],
            rollspeed: f32::NAN,
            pitchspeed: f32::NAN,
            yawspeed: f32::NAN,
            pose_covariance: unknown_covariance(),
            velocity_covariance: unknown_covariance(),
            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            child_frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            ..ODOMETRY_DATA::DEFAULT
        }
    });
    let range = frame.range.map(|scan| {
        let mut ranges = [0.0f32; RANGE_RAYS];
        let mut hit_mask = 0u32;
        for (bit, (slot, ray)) in ranges.iter_mut().zip(scan.rays).enumerate() {
            *slot = ray.distance;
            if ray.hit {
                hit_mask |= 1 << bit;
            }
        }
        AQWUA_RANGE_SCAN_DATA {
            time_usec,
            ranges,
            hit_mask,
        }
    });
    HilSensorMessages {
        depth: frame
            .depth
            .map(|depth| AQWUA_DEPTH_DATA { time_usec, depth }),
        odometry,
        power: frame.battery.map(|b| AQWUA_POWER_DATA {
            time_usec,
            voltage: b.voltage,
            current: b.current,
        }),
        range,
        sensor: HIL_SENSOR_DATA {
            time_usec,
            xacc,
            yacc,
            zacc,
            xgyro,
            ygyro,
            zgyro,
            fields_updated,
            ..HIL_SENSOR_DATA::DEFAULT
        },
    }
}

fn unknown_covariance() -> [f32; 21] {
    let mut covariance = [0.0; 21];
    covariance[0] = f32::NAN;
    covariance
}

/// HIL_ACTUATOR_CONTROLS answering the HIL_SENSOR of `time_usec`.
pub fn actuator_controls(command: &ActuatorFrame, time_usec: u64) -> HIL_ACTUATOR_CONTROLS_DATA {
    let mut controls = [0.0f32; 16];
    for (slot, speed) in controls.iter_mut().zip(command.rotor_speed) {
        *slot = speed / ROTOR_SPEED_FULL_SCALE;
    }
    let mut mode = MavModeFlag::MAV_MODE_FLAG_HIL_ENABLED;
    if command.armed {
        mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    HIL_ACTUATOR_CONTROLS_DATA {
        time_usec,
        flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
        controls,
        mode,
    }
}

/// The rotor commands carried by HIL_ACTUATOR_CONTROLS (the simulator's side).
pub fn actuator_frame(message: &HIL_ACTUATOR_CONTROLS_DATA) -> ActuatorFrame {
    let mut rotor_speed = [0.0f32; 4];
    for (speed, control) in rotor_speed.iter_mut().zip(message.controls) {
        *speed = control * ROTOR_SPEED_FULL_SCALE;
    }
    ActuatorFrame {
        rotor_speed,
        armed: message
            .mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
    }
}

/// The simulator's (system, component) ids: HIL input is accepted from it alone. The
/// vehicle's own system (the simulator stands in for its sensors), component
/// MAV_COMP_ID_USER1.
pub const SIMULATOR_ID: (u8, u8) = (1, 25);
/// Longest forward jump of HIL time from one step to the next, us: a HIL_SENSOR further
/// ahead is refused and counted ([`crate::link::vehicle::LockstepStats::time_jumps`]). The
/// simulator steps one base tick (1 ms) at a time and resends a tick until it is answered,
/// so anything beyond 100 ticks is not its input.
pub const HIL_TIME_JUMP_LIMIT_US: u64 = 100_000;

/// Counters of the HIL input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HilStats {
    /// HIL_SENSOR messages turned into sensor frames.
    pub sensor_frames: u32,
    /// Non-finite sensor values passed on.
    pub non_finite_values: u32,
    /// Auxiliary messages dropped because their time differed from the HIL_SENSOR closing
    /// the tick, or ODOMETRY in another frame than MAV_FRAME_LOCAL_NED.
    pub rejected_messages: u32,
}

/// Collects one tick's HIL messages into a [`SensorFrame`].
#[derive(Debug, Default)]
pub struct HilAdapter {
    pending: SensorFrame,
    pending_time_us: Option<u64>,
    stats: HilStats,
}

fn count_non_finite(values: &[f32]) -> u32 {
    values.iter().filter(|v| !v.is_finite()).count() as u32
}

impl HilAdapter {
    /// Counters so far.
    pub fn stats(&self) -> HilStats {
        self.stats
    }

    /// Takes one HIL message; returns the tick's frame when `message` is the HIL_SENSOR that
    /// closes it. Other messages return `None`.
    pub fn accept(&mut self, message: &Inbound) -> Option<SensorFrame> {
        let time_us = match message {
            Inbound::HilSensor(m) => return Some(self.close(m)),
            Inbound::Odometry(m) if m.frame_id != MavFrame::MAV_FRAME_LOCAL_NED => {
                self.reject();
                return None;
            }
            Inbound::Depth(m) => m.time_usec,
            Inbound::Odometry(m) => m.time_usec,
            Inbound::Power(m) => m.time_usec,
            Inbound::RangeScan(m) => m.time_usec,
            _ => return None,
        };
        if !self.stage(time_us) {
            return None;
        }
        match message {
            Inbound::Depth(m) => self.pending.depth = Some(m.depth),
            Inbound::Odometry(m) => {
                self.pending.odometry = Some(OdometrySample {
                    position: [m.x, m.y, m.z],
                    velocity: [m.vx, m.vy, m.vz],
                });
            }
            Inbound::Power(m) => {
                self.pending.battery = Some(BatterySample {
                    voltage: m.voltage,
                    current: m.current,
                });
            }
            Inbound::RangeScan(m) => {
                let mut rays = [RangeReading::default(); RANGE_RAYS];
                for (bit, (ray, &distance)) in rays.iter_mut().zip(&m.ranges).enumerate() {
                    *ray = RangeReading {
                        distance,
                        hit: m.hit_mask & (1 << bit) != 0,
                    };
                }
                self.pending.range = Some(RangeScan { rays });
            }
            _ => {}
        }
        None
    }

    fn reject(&mut self) {
        self.stats.rejected_messages = self.stats.rejected_messages.wrapping_add(1);
    }

    /// Whether a message of `time_us` belongs to the tick being collected; a message of a
    /// newer tick drops what was collected for an older one (counted).
    fn stage(&mut self, time_us: u64) -> bool {
        match self.pending_time_us {
            Some(pending) if pending == time_us => true,
            Some(pending) if pending > time_us => {
                self.reject();
                false
            }
            Some(_) => {
                self.reject();
                self.pending = SensorFrame::default();
                self.pending_time_us = Some(time_us);
                true
            }
            None => {
                self.pending_time_us = Some(time_us);
                true
            }
        }
    }

    fn close(&mut self, sensor: &HIL_SENSOR_DATA) -> SensorFrame {
        let mut frame = if self.pending_time_us == Some(sensor.time_usec) {
            self.pending
        } else {
            if self.pending_time_us.is_some() {
                self.reject();
            }
            SensorFrame::default()
        };
        self.pending = SensorFrame::default();
        self.pending_time_us = None;
        frame.time_us = sensor.time_usec;
        frame.imu = sensor
            .fields_updated
            .contains(IMU_FIELDS)
            .then_some(ImuSample {
                gyro: [sensor.xgyro, sensor.ygyro, sensor.zgyro],
                accel: [sensor.xacc, sensor.yacc, sensor.zacc],
            });
        let mut non_finite = 0;
        if let Some(imu) = &frame.imu {
            non_finite += count_non_finite(&imu.gyro) + count_non_finite(&imu.accel);
        }
        if let Some(depth) = frame.depth {
            non_finite += count_non_finite(&[depth]);
        }
        if let Some(o) = &frame.odometry {
            non_finite += count_non_finite(&o.position) + count_non_finite(&o.velocity);
        }
        if let Some(b) = &frame.battery {
            non_finite += count_non_finite(&[b.voltage, b.current]);
        }
        if let Some(scan) = &frame.range {
            non_finite += scan
                .rays
                .iter()
                .filter(|ray| !ray.distance.is_finite())
                .count() as u32;
        }
        self.stats.non_finite_values = self.stats.non_finite_values.wrapping_add(non_finite);
        self.stats.sensor_frames = self.stats.sensor_frames.wrapping_add(1);
        frame
    }
}
