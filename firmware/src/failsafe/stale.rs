//! Stale sensors (issue 13, item 6; docs/reliability.md "Sensor loss"): a sample that
//! repeats the sensor's previous one bit for bit, again and again, comes from a frozen driver,
//! bus or odometry, never from a working sensor's noisy output. Such samples are dropped, so
//! the sensor's loss failsafe follows after its timeout.

use super::{FailsafeMonitor, depth_plausible, imu_plausible, odometry_plausible};
use crate::hal::SensorFrame;

/// Consecutive bit-identical repeats of an IMU sample after which it is stale (5 ms at
/// 1 kHz): a frozen driver or bus. A working IMU never repeats all six channels: at the
/// ICM-42688-P's noise (1.5 mrad/s and 0.022 m/s^2 per sample) and resolution (1.1 mrad/s and
/// 4.8 mm/s^2 per LSB at 2000 dps and 16 g) one channel repeats its LSB with probability
/// 0.2 (gyro) or 0.06 (accelerometer), all six about 2e-6, four times in a row about 1e-23.
pub const IMU_STALE_REPEATS: u32 = 4;
/// Consecutive bit-identical repeats of an odometry sample (position and velocity) after
/// which it is stale (60 ms at 50 Hz): a VIO that lost track and repeats its last pose. Six
/// floating-point values with centimetre noise never repeat while the estimator runs.
pub const ODOMETRY_STALE_REPEATS: u32 = 3;
/// Consecutive bit-identical repeats of a depth sample after which it is stale (0.14 s at
/// 50 Hz). The MS5837-30BA resolves 0.016 mbar (0.16 mm) against 3 mm of noise: a repeat has a
/// probability of about 0.015, seven in a row about 2e-13.
pub const DEPTH_STALE_REPEATS: u32 = 7;
/// Depth at or below which depth samples are not checked for repeats, m: the estimator does
/// not fuse them (`EstimatorConfig::depth_min`), and a sensor in air may read a clamped 0.
pub const DEPTH_STALE_MIN_M: f32 = 0.05;

/// Stale (bit-identically repeated) samples dropped so far, per sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StaleCounts {
    /// IMU samples.
    pub imu: u32,
    /// Depth samples.
    pub depth: u32,
    /// Odometry samples.
    pub odometry: u32,
}

/// Counts consecutive bit-identical repeats of a sample's values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Repeats<const N: usize> {
    last: Option<[u32; N]>,
    count: u32,
}

impl<const N: usize> Default for Repeats<N> {
    fn default() -> Self {
        Repeats {
            last: None,
            count: 0,
        }
    }
}

impl<const N: usize> Repeats<N> {
    /// Notes a sample; returns how many times in a row it repeated the one before.
    fn observe(&mut self, values: [f32; N]) -> u32 {
        let bits = values.map(f32::to_bits);
        if self.last == Some(bits) {
            self.count = self.count.saturating_add(1);
        } else {
            self.count = 0;
        }
        self.last = Some(bits);
        self.count
    }
}

impl FailsafeMonitor {
    /// The frame with every stale sample removed (counted, [`StaleCounts`]): a plausible one
    /// (implausible ones are [`Self::screen`]'s to reject and count) that
    /// repeats the sensor's previous sample bit for bit the sensor's stale-repeat count of
    /// times in a row ([`IMU_STALE_REPEATS`], [`ODOMETRY_STALE_REPEATS`],
    /// [`DEPTH_STALE_REPEATS`]). A dropped sample is a missing one: the sensor's loss
    /// failsafe follows after its timeout.
    pub(super) fn drop_stale(&mut self, frame: &SensorFrame) -> SensorFrame {
        let mut fresh = *frame;
        if !self.stale_check {
            return fresh;
        }
        if let Some(imu) = frame.imu.as_ref().filter(|s| imu_plausible(s)) {
            let [a, b, c] = imu.gyro;
            let [d, e, f] = imu.accel;
            if self.imu_repeats.observe([a, b, c, d, e, f]) >= IMU_STALE_REPEATS {
                fresh.imu = None;
                self.stale.imu = self.stale.imu.saturating_add(1);
            }
        }
        if let Some(odometry) = frame.odometry.as_ref().filter(|s| odometry_plausible(s)) {
            let [a, b, c] = odometry.position;
            let [d, e, f] = odometry.velocity;
            if self.odometry_repeats.observe([a, b, c, d, e, f]) >= ODOMETRY_STALE_REPEATS {
                fresh.odometry = None;
                self.stale.odometry = self.stale.odometry.saturating_add(1);
            }
        }
        if let Some(depth) = frame.depth
            && depth_plausible(depth)
            && depth > DEPTH_STALE_MIN_M
            && self.depth_repeats.observe([depth]) >= DEPTH_STALE_REPEATS
        {
            fresh.depth = None;
            self.stale.depth = self.stale.depth.saturating_add(1);
        }
        fresh
    }
}
