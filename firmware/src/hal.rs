//! The hardware boundary: what the flight software reads and writes each tick.
//!
//! A board shell fills a [`SensorFrame`] from its drivers and sends the [`ActuatorFrame`] to
//! its ESCs; the simulator does the same from its physics. Nothing else crosses.

/// Number of range rays of the onboard sensor array (paper Section III-C: 45 degree
/// resolution in azimuth and elevation gives the 26 directions of a voxel's neighbourhood).
pub const RANGE_RAYS: usize = 26;

/// One inertial sample in the body frame (FRD).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuSample {
    /// Angular rate, rad/s.
    pub gyro: [f32; 3],
    /// Specific force (acceleration minus gravity), m/s^2.
    pub accel: [f32; 3],
}

/// Position and velocity from the odometry source (visual/inertial odometry or DVL), inertial frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OdometrySample {
    /// Position, m.
    pub position: [f32; 3],
    /// Velocity, m/s.
    pub velocity: [f32; 3],
}

/// Battery power monitor reading.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BatterySample {
    /// Bus voltage, V.
    pub voltage: f32,
    /// Total current of the four motors, A.
    pub current: f32,
}

/// One range ray: distance travelled and whether it ended on an obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RangeReading {
    /// Distance from the sensor to where the ray stopped, m.
    pub distance: f32,
    /// True when the ray stopped on an obstacle; false when it reached its maximum range
    /// or the water surface (rays never cross the surface, paper Section III-C).
    pub hit: bool,
}

/// One sweep of the range sensor array, along the fixed directions of the array.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RangeScan {
    /// One reading per direction.
    pub rays: [RangeReading; RANGE_RAYS],
}

/// Everything the sensors delivered since the previous tick. `None` means no fresh sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorFrame {
    /// Time of the tick, microseconds since boot.
    pub time_us: u64,
    /// Inertial measurement unit.
    pub imu: Option<ImuSample>,
    /// Pressure depth below the water surface, m (0 in air).
    pub depth: Option<f32>,
    /// Odometry.
    pub odometry: Option<OdometrySample>,
    /// Battery power monitor.
    pub battery: Option<BatterySample>,
    /// Range sensor sweep.
    pub range: Option<RangeScan>,
}

/// What the flight software commands each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorFrame {
    /// Commanded rotor speeds, rad/s, in the rotor order of `shared::vehicle::ROTORS`.
    pub rotor_speed: [f32; 4],
    /// False while disarmed: the ESCs must not spin the rotors.
    pub armed: bool,
}

/// Source of sensor data (board drivers or the simulator).
pub trait SensorBus {
    /// The samples available at this tick.
    fn read(&mut self) -> SensorFrame;
}

/// Sink for rotor commands (board ESC outputs or the simulator).
pub trait MotorOutputs {
    /// Applies the commands of this tick.
    fn write(&mut self, command: &ActuatorFrame);
}

/// `value` moved by 0 to 2 units in its last place, differently between consecutive
/// samples of period `period_us`: the test frames of a vehicle at rest carry it, as a real
/// sensor's noise would, so that they are not stale (`crate::failsafe::IMU_STALE_REPEATS`).
#[cfg(test)]
pub fn test_dither(value: f32, time_us: u64, period_us: u64) -> f32 {
    let k = (time_us / period_us.max(1) % 3) as u32;
    f32::from_bits(value.to_bits().wrapping_add(k))
}
