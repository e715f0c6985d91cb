//! The dead-reckoning stop (docs/reliability.md "The dead-reckoning stop"): once an axis'
//! position is known no better than half a voxel, the position loop stops steering by it.
//!
//! Without odometry (or with every sensor lost) the estimator integrates the IMU, and its
//! velocity error grows with every residual accelerometer bias. A position loop closed on that
//! estimate turns the error into real motion: it "corrects" a drift the vehicle does not have
//! and pushes itself the other way, at a speed that grows for as long as the loss lasts (in
//! water 0.6 m/s after 5 s of a 13 s odometry dropout, into the wall). Once an axis'
//! position bound (`Estimator::dead_reckoning_sigmas`: the filter's sigma plus the drift of an
//! unmeasured axis) passes [`STOP_SIGMA_M`], that axis of the position loop is opened:
//!
//! - **In water** it commands no force along the axis (no position, velocity or drag term on
//!   the drifting estimate, no feed-forward): the vehicle levels out and the water's drag
//!   brakes it to rest (a 1 m/s drift halves in about 0.8 s). With the depth sensor working
//!   the vertical axis stays closed on the measured depth, so this is "stop and hold depth";
//!   with it lost too the thrust is the learnt hover thrust, `b m g` plus the integral.
//! - **In air** the horizontal axes likewise command no force (level, coasting on whatever
//!   velocity remains; air drag is too weak to brake it). The vertical axis keeps its damping
//!   on the IMU's vertical velocity and descends at [`AIR_STOP_DESCENT_MPS`] when the
//!   mission's water surface lies within [`AIR_STOP_DESCENT_RANGE_M`] below: it settles on
//!   the water, where the water rule holds it, rather than hover on a height it cannot
//!   observe. Without water below it holds the vertical velocity at zero.
//!
//! The integral does not learn while the position goes unmeasured
//! (`INTEGRAL_MEASUREMENT_AGE_S`): the drift is not learnt as a push that would outlast it.
//! When the position is known again (the odometry returns and resets the estimate) the axis
//! closes and the loop flies back to the hold point set when the failsafe began.

use super::FlightStack;
use crate::control::position::PositionSetpoint;
use crate::estimator::{AccelerometerReference, NavigationEstimate};
use shared::Medium;

/// Position sigma above which an axis of the position loop is opened, m: half a voxel (the
/// map's voxels are 1 m, `../shared/design.md` section 4), the uncertainty at which the
/// vehicle may already be in the next voxel.
pub const STOP_SIGMA_M: f32 = 0.5;

/// Farthest the water surface may lie below for the air stop to descend to it, m (beyond,
/// in open air or over a dry cave, it holds its height): a cave's height span.
pub const AIR_STOP_DESCENT_RANGE_M: f32 = 20.0;

/// Vertical speed of the air stop's descent towards the water below, m/s (h grows
/// downwards): slow enough that the surface crossing at the end needs no braking.
pub const AIR_STOP_DESCENT_MPS: f32 = 0.2;

impl FlightStack {
    /// The axes whose position is no longer known within [`STOP_SIGMA_M`] (all closed before
    /// the estimator runs and while disarmed).
    pub fn dead_reckoning_open_axes(&self) -> [bool; 3] {
        match self.estimator.dead_reckoning_sigmas() {
            Some(sigmas) if self.mode != super::FlightMode::Disarmed => {
                sigmas.map(|s| s.is_nan() || s > STOP_SIGMA_M)
            }
            _ => [false; 3],
        }
    }

    /// The setpoint and the estimate the position loop is given under the stop: on an open
    /// axis the setpoint equals the estimated position (no position term) and asks for no
    /// velocity or acceleration; the estimated velocity is kept only on the vertical axis in
    /// air (its damping and the descent), and is zero elsewhere (no velocity or drag term).
    pub(super) fn stopped_view(
        &self,
        open: [bool; 3],
        setpoint: &PositionSetpoint,
        estimate: &NavigationEstimate,
    ) -> (PositionSetpoint, NavigationEstimate) {
        let mut setpoint = *setpoint;
        let mut estimate = *estimate;
        let in_air = self.medium == Medium::Air;
        for axis in (0..3).filter(|&a| open[a]) {
            setpoint.position[axis] = estimate.position[axis];
            setpoint.acceleration[axis] = 0.0;
            setpoint.velocity[axis] = 0.0;
            if axis == 2 && in_air {
                let below = self.config.water_level - estimate.position.z;
                if (0.0..=AIR_STOP_DESCENT_RANGE_M).contains(&below) {
                    setpoint.velocity.z = AIR_STOP_DESCENT_MPS;
                }
            } else {
                estimate.velocity[axis] = 0.0;
            }
        }
        (setpoint, estimate)
    }

    /// What the accelerometer's attitude correction compares with: the odometry's
    /// acceleration while it is fresh; rest in water once the stop has opened a horizontal
    /// axis (drag brings the vehicle to rest, so the specific force shows the true vertical
    /// and the thrust is levelled by it instead of by a drifting gyro); otherwise nothing.
    pub(super) fn accelerometer_reference(&self, odometry_fresh: bool) -> AccelerometerReference {
        let open = self.dead_reckoning_open_axes();
        if odometry_fresh {
            AccelerometerReference::Odometry
        } else if self.medium == Medium::Water && (open[0] || open[1]) {
            AccelerometerReference::Rest
        } else {
            AccelerometerReference::Off
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::flight::{FlightConfig, FlightMode};
    use crate::hal::{ImuSample, OdometrySample, SensorFrame, test_dither};
    use crate::math::{Quat, Vec3};
    use crate::params::FlightParams;

    /// A stack at rest at `position`, armed after 0.5 s of samples; water below at
    /// `water_level` (h grows downwards).
    fn armed_at(position: [f32; 3], water_level: f32) -> (FlightStack, u64) {
        let config = FlightConfig {
            water_level,
            ..FlightConfig::default()
        };
        let mut stack = FlightStack::new(config, FlightParams::default()).unwrap();
        let mut now = 0;
        for _ in 0..500 {
            now += 1_000;
            stack.step(&frame(now, position, true, water_level));
        }
        stack.arm().unwrap();
        (stack, now)
    }

    /// One tick's samples at rest: the IMU always, the odometry at 50 Hz if `odometry`, the
    /// depth when below the surface; each with the project's last-place dither
    /// (`hal::test_dither`), so the stale check (`crate::failsafe::stale`) sees live sensors.
    fn frame(time_us: u64, position: [f32; 3], odometry: bool, water_level: f32) -> SensorFrame {
        let dither = |v: f32, period_us: u64| test_dither(v, time_us, period_us);
        let depth = position[2] - water_level;
        SensorFrame {
            time_us,
            imu: Some(ImuSample {
                gyro: [dither(0.0, 1_000); 3],
                accel: [dither(0.0, 1_000), dither(0.0, 1_000), dither(-9.81, 1_000)],
            }),
            depth: Some(dither(depth.max(0.0), 1_000)),
            odometry: (odometry && time_us.is_multiple_of(20_000)).then_some(OdometrySample {
                position: position.map(|c| dither(c, 20_000)),
                velocity: [dither(0.0, 20_000); 3],
            }),
            battery: None,
            range: None,
        }
    }

    fn unmeasured_seconds_to_open() -> f32 {
        libm::sqrtf(2.0 * STOP_SIGMA_M / crate::estimator::DEAD_RECKONING_ACCELERATION_ERROR)
    }

    #[test]
    fn the_bound_grows_with_the_unmeasured_time_and_opens_the_axes_it_passes() {
        // In air (water 5 m below): every axis goes unmeasured without odometry.
        let (mut stack, mut now) = armed_at([1.0, 2.0, -1.0], 4.0);
        assert_eq!(stack.dead_reckoning_open_axes(), [false; 3]);
        let opens = unmeasured_seconds_to_open();
        let mut opened_at = None;
        while now < 10_000_000 && opened_at.is_none() {
            now += 1_000;
            stack.step(&frame(now, [1.0, 2.0, -1.0], false, 4.0));
            if stack.dead_reckoning_open_axes() == [true; 3] {
                opened_at = Some(now);
            }
        }
        let since_loss = (opened_at.unwrap() - 500_000) as f32 * 1e-6;
        // Opened within a tick or two of 1/2 A t^2 passing half a voxel, less the filter's
        // own sigma (which makes it a little earlier).
        assert!(
            since_loss <= opens + 0.03 && since_loss > opens - 0.3,
            "{since_loss} vs {opens}"
        );
        // The odometry closes every axis again.
        for _ in 0..40 {
            now += 1_000;
            stack.step(&frame(now, [1.0, 2.0, -1.0], true, 4.0));
        }
        assert_eq!(stack.dead_reckoning_open_axes(), [false; 3]);
    }

    #[test]
    fn in_water_the_depth_keeps_the_vertical_axis_closed() {
        let (mut stack, mut now) = armed_at([0.0, 0.0, 3.0], 1.0);
        for _ in 0..(1_000.0 * (unmeasured_seconds_to_open() + 0.5)) as u32 {
            now += 1_000;
            stack.step(&frame(now, [0.0, 0.0, 3.0], false, 1.0));
        }
        assert_eq!(stack.dead_reckoning_open_axes(), [true, true, false]);
        assert_eq!(
            stack.accelerometer_reference(false),
            AccelerometerReference::Rest
        );
        assert_eq!(
            stack.accelerometer_reference(true),
            AccelerometerReference::Odometry
        );
    }

    #[test]
    fn disarmed_or_before_the_estimator_runs_nothing_is_open() {
        let config = FlightConfig::default();
        let stack = FlightStack::new(config, FlightParams::default()).unwrap();
        assert_eq!(stack.dead_reckoning_open_axes(), [false; 3]);
        let (mut stack, mut now) = armed_at([0.0, 0.0, -1.0], 1.0e3);
        stack.disarm();
        assert_eq!(stack.mode, FlightMode::Disarmed);
        for _ in 0..5_000 {
            now += 1_000;
            stack.step(&frame(now, [0.0, 0.0, -1.0], false, 1.0e3));
        }
        assert_eq!(stack.dead_reckoning_open_axes(), [false; 3]);
    }

    fn estimate_at(position: Vec3, velocity: Vec3) -> NavigationEstimate {
        NavigationEstimate {
            position,
            velocity,
            attitude: Quat::identity(),
            body_rates: Vec3::zeros(),
            gyro_bias: Vec3::zeros(),
            acceleration: Vec3::zeros(),
        }
    }

    #[test]
    fn an_open_axis_loses_its_position_velocity_and_feed_forward_terms() {
        let (mut stack, _) = armed_at([0.0, 0.0, -1.0], 1.0);
        let setpoint = PositionSetpoint {
            position: Vec3::new(1.0, 2.0, -1.5),
            velocity: Vec3::new(0.5, 0.5, 0.5),
            acceleration: Vec3::new(1.0, 1.0, 1.0),
            yaw: 0.0,
        };
        let estimate = estimate_at(Vec3::new(0.3, 0.4, -1.2), Vec3::new(0.1, 0.2, 0.3));
        // Water: an open horizontal axis commands nothing; the closed vertical one is untouched.
        stack.medium = Medium::Water;
        let (s, e) = stack.stopped_view([true, true, false], &setpoint, &estimate);
        assert_eq!((s.position.x, s.position.y), (0.3, 0.4));
        assert_eq!(
            (s.velocity.x, s.velocity.y, e.velocity.x, e.velocity.y),
            (0.0, 0.0, 0.0, 0.0)
        );
        assert_eq!((s.acceleration.x, s.acceleration.y), (0.0, 0.0));
        assert_eq!((s.position.z, s.velocity.z, e.velocity.z), (-1.5, 0.5, 0.3));
        // Air, water 2.2 m below: the vertical axis descends on the IMU's velocity.
        stack.medium = Medium::Air;
        let (s, e) = stack.stopped_view([true; 3], &setpoint, &estimate);
        assert_eq!(
            (s.position.z, s.velocity.z, e.velocity.z),
            (-1.2, AIR_STOP_DESCENT_MPS, 0.3)
        );
        assert_eq!((e.velocity.x, e.velocity.y), (0.0, 0.0));
        // No water within reach below: it holds its height.
        stack.config.water_level = 1.0e3;
        let (s, _) = stack.stopped_view([true; 3], &setpoint, &estimate);
        assert_eq!(s.velocity.z, 0.0);
        // Nothing open: the view is the loop's own.
        let (s, e) = stack.stopped_view([false; 3], &setpoint, &estimate);
        assert_eq!((s, e), (setpoint, estimate));
    }
}
