//! State estimation (not in the paper, which feeds its controllers the true state).
//!
//! * Attitude: a Mahony complementary filter on the gyro, corrected by the accelerometer's
//!   specific-force direction. A quadrotor's accelerometer mostly sees its own thrust, so the
//!   reference direction is not gravity alone but `a^I - g^I`, with `a^I` from the
//!   differentiated odometry velocity (the acceleration compensation ArduPilot's DCM does with
//!   GPS velocity). The integral term estimates the gyro bias.
//! * Heading: the specific-force direction says nothing about yaw while the vehicle hovers,
//!   so a gyro bias about the vertical would turn the heading estimate away at the bias rate
//!   (0.1 deg/s is 60 degrees in ten minutes, enough to turn the position loop's thrust
//!   direction so far that it spirals out). Over a window of about a second the horizontal
//!   velocity change the IMU predicts (the rotated specific force plus gravity, integrated) is
//!   compared with the one the odometry measures: the angle between them is the heading error
//!   (the GPS-velocity yaw correction of ArduPilot's DCM without a compass). A fraction of it
//!   corrects the heading whenever the velocity changed enough.
//! * Position and velocity: a two-state Kalman filter per axis, predicted with the rotated
//!   specific force plus gravity, corrected by odometry position and velocity and, under
//!   water, by the pressure depth on the h axis.

use crate::hal::{ImuSample, OdometrySample};
use crate::math::{
    Quat, Vec3, quat_from_wxyz, rotate, rotate_inverse, unit3, vec3, yaw_quaternion,
};

/// Tuning of the estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    /// Mahony proportional gain, rad/s per unit of direction error.
    pub attitude_kp: f32,
    /// Mahony integral gain (gyro bias), rad/s^2 per unit of direction error.
    pub attitude_ki: f32,
    /// Time constant of the low-pass on the odometry-derived acceleration, s.
    pub acceleration_filter: f32,
    /// Accelerometer samples are used for attitude only when |f| is within this fraction of g.
    pub accel_gate: f32,
    /// Process noise: white acceleration, m/s^2.
    pub process_acceleration: f32,
    /// Odometry position noise, m.
    pub odometry_position_sigma: f32,
    /// Odometry velocity noise, m/s.
    pub odometry_velocity_sigma: f32,
    /// Depth sensor noise, m.
    pub depth_sigma: f32,
    /// Depth below which the depth sensor is not used for h (the sensor reads 0 in air), m.
    pub depth_min: f32,
    /// Length of the heading-correction window, s.
    pub heading_window: f32,
    /// Smallest horizontal velocity change over a window that corrects the heading, m/s.
    pub heading_min_velocity_change: f32,
    /// Fraction of a window's heading error applied to the heading.
    pub heading_gain: f32,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            attitude_kp: 0.3,
            attitude_ki: 0.05,
            acceleration_filter: 0.04,
            accel_gate: 0.3,
            process_acceleration: 0.3,
            odometry_position_sigma: 0.01,
            odometry_velocity_sigma: 0.02,
            depth_sigma: 0.005,
            depth_min: 0.05,
            heading_window: 1.0,
            heading_min_velocity_change: 0.25,
            heading_gain: 0.3,
        }
    }
}

/// Kalman filter on one axis: state `[position, velocity]`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisFilter {
    x: [f32; 2],
    p: [[f32; 2]; 2],
}

impl AxisFilter {
    fn new(position: f32, velocity: f32, sigma_p: f32, sigma_v: f32) -> Self {
        AxisFilter {
            x: [position, velocity],
            p: [[sigma_p * sigma_p, 0.0], [0.0, sigma_v * sigma_v]],
        }
    }

    fn predict(&mut self, accel: f32, dt: f32, q_accel: f32) {
        let [p, v] = self.x;
        self.x = [p + v * dt + 0.5 * accel * dt * dt, v + accel * dt];
        let [[a, b], [c, d]] = self.p;
        // F P F^T with F = [[1, dt], [0, 1]], plus white-acceleration process noise.
        let q = q_accel * q_accel;
        let (dt2, dt3, dt4) = (dt * dt, dt * dt * dt, dt * dt * dt * dt);
        self.p = [
            [
                a + dt * (b + c) + dt2 * d + q * dt4 / 4.0,
                b + dt * d + q * dt3 / 2.0,
            ],
            [c + dt * d + q * dt3 / 2.0, d + q * dt2],
        ];
    }

    /// Scalar measurement of one state component with noise `sigma`.
    fn update(&mut self, component: Component, measured: f32, sigma: f32) {
        let [[p00, p01], [p10, p11]] = self.p;
        // Column of P for the measured component (H selects it), and its row.
        let (column, row, predicted) = match component {
            Component::Position => ([p00, p10], [p00, p01], self.x[0]),
            Component::Velocity => ([p01, p11], [p10, p11], self.x[1]),
        };
        let s = match component {
            Component::Position => p00,
            Component::Velocity => p11,
        } + sigma * sigma;
        if s.partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater) || !measured.is_finite() {
            return;
        }
        let innovation = measured - predicted;
        let k = [column[0] / s, column[1] / s];
        self.x = [self.x[0] + k[0] * innovation, self.x[1] + k[1] * innovation];
        self.p = [
            [p00 - k[0] * row[0], p01 - k[0] * row[1]],
            [p10 - k[1] * row[0], p11 - k[1] * row[1]],
        ];
    }
}

/// A component of an [`AxisFilter`] state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Component {
    Position,
    Velocity,
}

/// The velocity changes of one heading-correction window (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct HeadingWindow {
    /// Odometry velocity at the window's start, m/s.
    start_velocity: Option<Vec3>,
    /// Velocity change predicted by the IMU since the start, m/s.
    predicted_change: Vec3,
    /// Time since the start, s.
    elapsed: f32,
}

/// The estimated state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavigationEstimate {
    /// Position, m.
    pub position: Vec3,
    /// Velocity, m/s.
    pub velocity: Vec3,
    /// Attitude, body to inertial.
    pub attitude: Quat,
    /// Body rates with the bias removed, rad/s.
    pub body_rates: Vec3,
    /// Estimated gyro bias, rad/s.
    pub gyro_bias: Vec3,
    /// Inertial acceleration from the IMU, m/s^2.
    pub acceleration: Vec3,
}

/// Why the estimator is not ready.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimatorState {
    /// No IMU or odometry sample yet.
    Initialising,
    /// Attitude and position are being estimated.
    Running,
}

/// The estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimator {
    config: EstimatorConfig,
    attitude: Quat,
    gyro_bias: Vec3,
    body_rates: Vec3,
    acceleration: Vec3,
    axes: Option<[AxisFilter; 3]>,
    attitude_ready: bool,
    last_odometry_velocity: Option<Vec3>,
    odometry_acceleration: Vec3,
    accelerometer_correction: bool,
    heading_window: HeadingWindow,
}

impl Estimator {
    /// A fresh estimator.
    pub fn new(config: EstimatorConfig) -> Self {
        Estimator {
            config,
            attitude: Quat::identity(),
            gyro_bias: Vec3::zeros(),
            body_rates: Vec3::zeros(),
            acceleration: Vec3::zeros(),
            axes: None,
            attitude_ready: false,
            last_odometry_velocity: None,
            odometry_acceleration: Vec3::zeros(),
            accelerometer_correction: true,
            heading_window: HeadingWindow::default(),
        }
    }

    /// Whether the estimate can be flown on.
    pub fn state(&self) -> EstimatorState {
        if self.attitude_ready && self.axes.is_some() {
            EstimatorState::Running
        } else {
            EstimatorState::Initialising
        }
    }

    /// The current estimate (position zero until the first odometry sample).
    pub fn estimate(&self) -> NavigationEstimate {
        let (position, velocity) = match &self.axes {
            Some(a) => (
                Vec3::new(a[0].x[0], a[1].x[0], a[2].x[0]),
                Vec3::new(a[0].x[1], a[1].x[1], a[2].x[1]),
            ),
            None => (Vec3::zeros(), Vec3::zeros()),
        };
        NavigationEstimate {
            position,
            velocity,
            attitude: self.attitude,
            body_rates: self.body_rates,
            gyro_bias: self.gyro_bias,
            acceleration: self.acceleration,
        }
    }

    /// Propagates with one IMU sample taken `dt` s after the previous one.
    pub fn predict(&mut self, imu: &ImuSample, dt: f32, gravity: f32) {
        let gyro = vec3(imu.gyro);
        let specific_force = vec3(imu.accel);
        if !self.attitude_ready {
            // Level the initial attitude on the first sample (vehicle at rest, yaw 0).
            if let Some(down) = unit3(&specific_force) {
                self.attitude = crate::math::shortest_arc(&down, &Vec3::new(0.0, 0.0, -1.0));
                self.attitude_ready = true;
            }
            return;
        }
        let g = Vec3::new(0.0, 0.0, gravity);
        let mut correction = Vec3::zeros();
        let magnitude = specific_force.norm();
        let reference = self.odometry_acceleration - g;
        let gate = self.config.accel_gate * gravity;
        if self.accelerometer_correction
            && (magnitude - reference.norm()).abs() < gate
            && let (Some(measured), Some(expected_inertial)) =
                (unit3(&specific_force), unit3(&reference))
        {
            let expected = rotate_inverse(&self.attitude, &expected_inertial);
            let error = measured.cross(&expected);
            correction = error * self.config.attitude_kp;
            self.gyro_bias -= error * (self.config.attitude_ki * dt);
        }
        self.body_rates = gyro - self.gyro_bias;
        let w = self.body_rates + correction;
        // q <- q (x) exp(w dt / 2), first order, renormalised.
        let half = w * (0.5 * dt);
        let dq = quat_from_wxyz(1.0, half.x, half.y, half.z);
        let q = self.attitude * dq;
        self.attitude = quat_from_wxyz(q.w, q.i, q.j, q.k);

        self.acceleration = rotate(&self.attitude, &specific_force) + g;
        self.heading_window.predicted_change += self.acceleration * dt;
        self.heading_window.elapsed += dt;
        if let Some(axes) = &mut self.axes {
            for (axis, filter) in axes.iter_mut().enumerate() {
                filter.predict(
                    self.acceleration[axis],
                    dt,
                    self.config.process_acceleration,
                );
            }
        }
    }

    /// Corrects with an odometry sample; `dt` is the time since the previous odometry sample.
    pub fn fuse_odometry(&mut self, odometry: &OdometrySample, dt: f32) {
        let p = vec3(odometry.position);
        let v = vec3(odometry.velocity);
        if !(p.iter().chain(v.iter()).all(|c| c.is_finite())) {
            return;
        }
        if let Some(last) = self.last_odometry_velocity
            && dt > 0.0
        {
            let raw = (v - last) / dt;
            let alpha = dt / (self.config.acceleration_filter + dt);
            self.odometry_acceleration += (raw - self.odometry_acceleration) * alpha;
        }
        self.last_odometry_velocity = Some(v);
        self.correct_heading(&v);
        let (sp, sv) = (
            self.config.odometry_position_sigma,
            self.config.odometry_velocity_sigma,
        );
        match &mut self.axes {
            None => {
                self.axes = Some([
                    AxisFilter::new(p.x, v.x, sp, sv),
                    AxisFilter::new(p.y, v.y, sp, sv),
                    AxisFilter::new(p.z, v.z, sp, sv),
                ]);
            }
            Some(axes) => {
                for (axis, filter) in axes.iter_mut().enumerate() {
                    filter.update(Component::Position, p[axis], sp);
                    filter.update(Component::Velocity, v[axis], sv);
                }
            }
        }
    }

    /// Enables or suspends the accelerometer's attitude correction. Without recent odometry
    /// the reference acceleration is stale (a braking vehicle would be levelled toward a
    /// wrong tilt), so the attitude then runs on the bias-corrected gyro alone.
    pub fn set_accelerometer_correction(&mut self, enabled: bool) {
        self.accelerometer_correction = enabled;
    }

    /// Re-initialises position and velocity (and their covariance) to an odometry sample,
    /// keeping the attitude: after an odometry loss or a declared divergence
    /// (`crate::failsafe`).
    pub fn reset_translation(&mut self, odometry: &OdometrySample) {
        self.axes = None;
        self.last_odometry_velocity = None;
        self.heading_window = HeadingWindow::default();
        self.fuse_odometry(odometry, 0.0);
    }

    /// Largest position standard deviation of the per-axis filters, m (`None` before the
    /// first odometry sample).
    pub fn position_sigma(&self) -> Option<f32> {
        self.axes.as_ref().map(|axes| {
            let variance = axes
                .iter()
                .map(|a| a.p[0][0])
                .fold(0.0, |m: f32, v| if v > m || v.is_nan() { v } else { m });
            libm::sqrtf(variance)
        })
    }

    /// Closes a heading window at the odometry velocity `v` once it is long enough: the angle
    /// about the vertical from the IMU's horizontal velocity change to the odometry's is the
    /// heading error; a fraction of it turns the attitude about the inertial vertical. (The
    /// vertical gyro bias is left alone: its drift, 0.1 deg/s, is small against the correction,
    /// and an integral on these noisy windows wandered by 2 deg/s.)
    fn correct_heading(&mut self, v: &Vec3) {
        let window = self.heading_window;
        let Some(start) = window.start_velocity else {
            self.heading_window = HeadingWindow {
                start_velocity: Some(*v),
                ..HeadingWindow::default()
            };
            return;
        };
        if window.elapsed < self.config.heading_window {
            return;
        }
        self.heading_window = HeadingWindow {
            start_velocity: Some(*v),
            ..HeadingWindow::default()
        };
        let measured = *v - start;
        let predicted = window.predicted_change;
        let (mx, my, px, py) = (measured.x, measured.y, predicted.x, predicted.y);
        let min = self.config.heading_min_velocity_change;
        if libm::hypotf(mx, my) < min || libm::hypotf(px, py) < min {
            return;
        }
        let error = libm::atan2f(px * my - py * mx, px * mx + py * my);
        if !error.is_finite() {
            return;
        }
        let turn = yaw_quaternion(error * self.config.heading_gain);
        let q = turn * self.attitude;
        self.attitude = quat_from_wxyz(q.w, q.i, q.j, q.k);
    }

    /// Corrects h with a pressure depth (m below the surface at `water_level` h).
    pub fn fuse_depth(&mut self, depth: f32, water_level: f32) {
        if !(depth.is_finite() && depth > self.config.depth_min) {
            return;
        }
        let sigma = self.config.depth_sigma;
        if let Some(axes) = &mut self.axes {
            axes[2].update(Component::Position, water_level + depth, sigma);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::tilt_angle;

    #[test]
    fn levels_on_the_first_sample_and_holds_still() {
        let mut e = Estimator::new(EstimatorConfig::default());
        let imu = ImuSample {
            gyro: [0.0; 3],
            accel: [0.0, 0.0, -9.81],
        };
        e.predict(&imu, 0.001, 9.81);
        e.fuse_odometry(
            &OdometrySample {
                position: [1.0, 2.0, 3.0],
                velocity: [0.0; 3],
            },
            0.02,
        );
        assert_eq!(e.state(), EstimatorState::Running);
        for _ in 0..1000 {
            e.predict(&imu, 0.001, 9.81);
        }
        let est = e.estimate();
        assert!((est.position - Vec3::new(1.0, 2.0, 3.0)).norm() < 1e-4);
        assert!(tilt_angle(&est.attitude) < 1e-4);
    }

    #[test]
    fn accelerometer_corrects_a_wrong_tilt_and_learns_the_gyro_bias() {
        let mut e = Estimator::new(EstimatorConfig::default());
        let level = ImuSample {
            gyro: [0.0; 3],
            accel: [0.0, 0.0, -9.81],
        };
        e.predict(&level, 0.001, 9.81);
        e.fuse_odometry(&OdometrySample::default(), 0.02);
        // Inject a 10 degree tilt error and a constant gyro bias.
        let tilt = quat_from_wxyz(libm::cosf(0.0873), libm::sinf(0.0873), 0.0, 0.0);
        e.attitude = tilt;
        let biased = ImuSample {
            gyro: [0.01, -0.02, 0.0],
            accel: [0.0, 0.0, -9.81],
        };
        for _ in 0..60_000 {
            e.predict(&biased, 0.001, 9.81);
        }
        let est = e.estimate();
        assert!(
            tilt_angle(&est.attitude) < 0.005,
            "tilt {}",
            tilt_angle(&est.attitude)
        );
        assert!(
            (est.gyro_bias - Vec3::new(0.01, -0.02, 0.0)).norm() < 2e-3,
            "{:?}",
            est.gyro_bias
        );
    }

    /// A level vehicle accelerating back and forth along x at 0.5 m/s^2, with odometry every
    /// 20 ms; the estimator's heading starts `yaw_error` rad away from the truth (yaw 0).
    fn heading_after_shuttling(yaw_error: f32, accelerate: bool, seconds: u32) -> f32 {
        let mut e = Estimator::new(EstimatorConfig::default());
        let rest = ImuSample {
            gyro: [0.0; 3],
            accel: [0.0, 0.0, -9.81],
        };
        e.predict(&rest, 0.001, 9.81);
        e.fuse_odometry(&OdometrySample::default(), 0.02);
        e.attitude = yaw_quaternion(yaw_error);
        let (mut position, mut velocity) = (0.0f32, 0.0f32);
        for step in 1..=seconds * 1000 {
            // +a for 2 s, -a for 2 s: the velocity shuttles between 0 and 1 m/s.
            let a = match (accelerate, (step / 2000) % 2) {
                (false, _) => 0.0,
                (true, 0) => 0.5,
                (true, _) => -0.5,
            };
            e.predict(
                &ImuSample {
                    gyro: [0.0; 3],
                    accel: [a, 0.0, -9.81],
                },
                0.001,
                9.81,
            );
            position += velocity * 0.001 + 0.5 * a * 1e-6;
            velocity += a * 0.001;
            if step % 20 == 0 {
                let odometry = OdometrySample {
                    position: [position, 0.0, 0.0],
                    velocity: [velocity, 0.0, 0.0],
                };
                e.fuse_odometry(&odometry, 0.02);
            }
        }
        crate::math::euler_angles(&e.estimate().attitude)[2]
    }

    #[test]
    fn odometry_velocity_changes_correct_a_wrong_heading() {
        let yaw = heading_after_shuttling(0.8, true, 30);
        assert!(yaw.abs() < 0.01, "heading error left {yaw}");
        let yaw = heading_after_shuttling(-0.8, true, 30);
        assert!(yaw.abs() < 0.01, "heading error left {yaw}");
        // Hovering says nothing about the heading: it is left where it was.
        let yaw = heading_after_shuttling(0.8, false, 30);
        assert!((yaw - 0.8).abs() < 1e-3, "hover moved the heading to {yaw}");
    }

    #[test]
    fn kalman_filter_tracks_constant_acceleration() {
        let mut e = Estimator::new(EstimatorConfig::default());
        let a = 0.5f32;
        // Level body accelerating along +x: specific force = a - g.
        let imu = ImuSample {
            gyro: [0.0; 3],
            accel: [a, 0.0, -9.81],
        };
        // Aligned at rest, then the acceleration starts.
        let rest = ImuSample {
            gyro: [0.0; 3],
            accel: [0.0, 0.0, -9.81],
        };
        e.predict(&rest, 0.001, 9.81);
        e.fuse_odometry(&OdometrySample::default(), 0.02);
        let mut t = 0.0f32;
        for step in 1..=4000 {
            e.predict(&imu, 0.001, 9.81);
            t += 0.001;
            if step % 20 == 0 {
                let odo = OdometrySample {
                    position: [0.5 * a * t * t, 0.0, 0.0],
                    velocity: [a * t, 0.0, 0.0],
                };
                e.fuse_odometry(&odo, 0.02);
            }
        }
        let est = e.estimate();
        assert!(
            (est.position.x - 0.5 * a * t * t).abs() < 0.01,
            "{:?}",
            est.position
        );
        assert!((est.velocity.x - a * t).abs() < 0.01);
    }

    #[test]
    fn non_finite_samples_are_ignored() {
        let mut e = Estimator::new(EstimatorConfig::default());
        e.predict(
            &ImuSample {
                gyro: [0.0; 3],
                accel: [0.0, 0.0, -9.81],
            },
            0.001,
            9.81,
        );
        e.fuse_odometry(&OdometrySample::default(), 0.02);
        e.fuse_odometry(
            &OdometrySample {
                position: [f32::NAN, 0.0, 0.0],
                velocity: [0.0; 3],
            },
            0.02,
        );
        e.fuse_depth(f32::INFINITY, 0.0);
        assert!(e.estimate().position.iter().all(|c| c.is_finite()));
    }
}
