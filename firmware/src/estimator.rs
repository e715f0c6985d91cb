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
//! * Gyro consistency (issue 6, docs/reliability.md "Failsafes"): the Mahony direction error
//!   (the measured specific-force direction crossed with the one the gyro-propagated attitude
//!   expects from `a^I - g^I`) is low-passed as a vector, so sensor noise averages out and a
//!   persistent disagreement, a gyro bias step the integral has not learnt yet or an attitude
//!   the gyro carried away, remains. Above [`INCONSISTENCY_ENTER`] the gyro
//!   is inconsistent (`crate::failsafe::Failsafe::ImuInconsistent`) and the Mahony gains are
//!   boosted so the bias is re-learnt in seconds instead of tens of seconds; below
//!   [`INCONSISTENCY_EXIT`] (hysteresis) the normal gains return.
//! * Bias snapshots: while the IMU is trusted, the bias is copied every
//!   [`BIAS_SNAPSHOT_PERIOD_S`] into a newer snapshot, the newer one into an
//!   older one. The older one predates any fault detected within a period of its onset and is
//!   restored when the IMU is declared lost or the estimator diverged, so a frozen IMU's
//!   learnt bias is not kept.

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

/// Time constant of the direction-error low-pass, s. The fault-free error comes in pulses
/// where the vehicle tilts into and out of a leg (the odometry-derived reference acceleration
/// lags the specific force by some 50 ms); a bias persists. Measured peaks of a fault-free
/// 2 m air leg: 0.035 at 0.5 s, 0.020 at 1 s, 0.011 at 2 s; a 0.05 rad/s roll bias step
/// crosses 0.05 about 2 s after its onset at 1 s.
pub const CONSISTENCY_FILTER_S: f32 = 1.0;
/// Filtered direction error (sine of the angle) that declares the gyro inconsistent. Largest
/// fault-free values measured (seed 11 sensor noise in the tests, the missions' own seeds):
/// 0.033 in `sitl mission --link direct --seed 1` (air problem, hybrid, 553 s), 0.024 with
/// eight surface crossings (seed 1, water problem), 0.023 in cave 2 (air), 0.020 in the 2 m
/// legs of `sitl/tests/fault_reactions.rs` and the crossing and maneuver tests, 0.008 in
/// water; 0.027 with stale odometry and 0.037 with a 0.5 m/s^2 accelerometer bias step, which
/// must not trip it. The threshold is 1.5 times the largest.
pub const INCONSISTENCY_ENTER: f32 = 0.05;
/// Filtered direction error below which the gyro is consistent again: twice the 0.005 of a
/// fault-free hover. With the boosted gain the residual bias is then about
/// `INCONSISTENCY_EXIT * kp * INCONSISTENCY_KP_BOOST` = 0.015 rad/s, which the normal gains
/// take over with an attitude error under 2 deg.
pub const INCONSISTENCY_EXIT: f32 = 0.01;
/// Mahony proportional gain factor while inconsistent (Kp 1.5).
pub const INCONSISTENCY_KP_BOOST: f32 = 5.0;
/// Mahony integral gain factor while inconsistent (Ki 0.5): the error dynamics
/// `e'' + Kp e' + Ki e = 0` have a natural frequency of 0.71 rad/s, damping 1.06, and settle
/// in about 5 s, against 0.22 rad/s, damping 0.67 and some 25 s with the normal gains.
pub const INCONSISTENCY_KI_BOOST: f32 = 10.0;
/// Mahony proportional gain factor while the IMU samples are modelled (Kp 1.5, a 0.7 s time
/// constant): the model's gyro drifts with every unmodelled moment, so the odometry's
/// specific-force direction must pull the tilt back faster than with a real gyro.
pub const MODELLED_KP_BOOST: f32 = 5.0;
/// Mahony integral gain factor while the IMU samples are modelled (Ki 0.5): the integral
/// learns the model's rate error (a rate the model carries from its start or an unmodelled
/// moment), which the proportional term alone leaves as a standing tilt error of rate / Kp
/// (0.2 rad/s was 7.6 deg in the 3 s air dropout); with Kp 1.5 the error dynamics are
/// damped 1.06, as the inconsistency boost's.
pub const MODELLED_KI_BOOST: f32 = 10.0;
/// Bias snapshot rotation period, s: the older snapshot is one to two periods old.
pub const BIAS_SNAPSHOT_PERIOD_S: f32 = 1.0;

/// Acceleration error the dead-reckoning bound assumes, m/s^2: what an unmeasured axis' position
/// error grows with, `1/2 A t^2` (`Estimator::dead_reckoning_sigmas`). Measured in the simulator:
/// with the odometry lost in water the estimate's velocity error reached 0.5 m/s in 5 s
/// (soak mission 77 of seed 1, `dropout:odometry@4.2+10.1`), from the accelerometer's
/// residual bias and a tilt error of a few tenths of a degree (0.1 m/s^2 is 0.6 deg of g).
/// The Kalman filter's own process noise is tuned for fusion, not for this bound: it gives
/// 0.17 m after 10 s where the vehicle drifted metres.
pub const DEAD_RECKONING_ACCELERATION_ERROR: f32 = 0.1;

/// The same while the IMU samples are modelled (`crate::imu_model`), m/s^2: the model's
/// attitude error times g. Measured: with the IMU and the odometry lost together in water
/// while braking from 0.5 m/s, the vehicle reached 1 m/s 1 s later with the estimate at rest.
pub const MODELLED_ACCELERATION_ERROR: f32 = 2.0;

/// What the accelerometer's attitude correction takes the vehicle's acceleration to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AccelerometerReference {
    /// The acceleration the odometry's velocity shows (recent odometry).
    Odometry,
    /// Zero: in water under the dead-reckoning stop, where drag brings the vehicle to rest
    /// and a steady drift is unaccelerated too (`crate::flight`, "dead_reckoning").
    Rest,
    /// None: the correction is suspended and the attitude runs on the gyro.
    Off,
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

/// Gyro biases known to be good (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct BiasSnapshots {
    /// One to two periods old: restored after a fault.
    older: Vec3,
    /// Up to one period old.
    newer: Vec3,
    /// Trusted time since the last rotation, s.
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
    accelerometer_reference: AccelerometerReference,
    heading_window: HeadingWindow,
    direction_error: Vec3,
    gyro_inconsistent: bool,
    bias_trusted: bool,
    bias_snapshots: BiasSnapshots,
    /// While the IMU samples are modelled: the gyro's own bias, kept aside.
    modelled_gyro_bias: Option<Vec3>,
    /// Per axis, the time since its position was last measured (odometry; depth for h), s.
    unmeasured_s: [f32; 3],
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
            accelerometer_reference: AccelerometerReference::Odometry,
            heading_window: HeadingWindow::default(),
            direction_error: Vec3::zeros(),
            gyro_inconsistent: false,
            bias_trusted: false,
            bias_snapshots: BiasSnapshots::default(),
            modelled_gyro_bias: None,
            unmeasured_s: [0.0; 3],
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
        let reference = match self.accelerometer_reference {
            AccelerometerReference::Rest => -g,
            _ => self.odometry_acceleration - g,
        };
        let gate = self.config.accel_gate * gravity;
        if self.accelerometer_reference != AccelerometerReference::Off
            && (magnitude - reference.norm()).abs() < gate
            && let (Some(measured), Some(expected_inertial)) =
                (unit3(&specific_force), unit3(&reference))
        {
            let expected = rotate_inverse(&self.attitude, &expected_inertial);
            let error = measured.cross(&expected);
            let (kp, ki) = self.attitude_gains();
            correction = error * kp;
            // A modelled sample (`crate::imu_model`) teaches the consistency monitor nothing;
            // its "bias" is the model's rate error, learnt apart from the gyro's.
            if self.modelled_gyro_bias.is_none() {
                self.monitor_consistency(&error, dt);
            }
            self.gyro_bias -= error * (ki * dt);
        }
        self.rotate_bias_snapshots(dt);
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
            for t in &mut self.unmeasured_s {
                *t += dt;
            }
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
        self.unmeasured_s = [0.0; 3];
        if let Some(last) = self.last_odometry_velocity
            && dt > 0.0
        {
            let raw = (v - last) / dt;
            let alpha = dt / (self.config.acceleration_filter + dt);
            self.odometry_acceleration += (raw - self.odometry_acceleration) * alpha;
        }
        self.last_odometry_velocity = Some(v);
        if self.modelled_gyro_bias.is_none() {
            self.correct_heading(&v);
        }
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

    /// Low-passes the direction error and applies the hysteresis of the consistency monitor.
    fn monitor_consistency(&mut self, error: &Vec3, dt: f32) {
        let alpha = dt / (CONSISTENCY_FILTER_S + dt);
        self.direction_error += (error - self.direction_error) * alpha;
        let filtered = self.direction_error.norm();
        if filtered > INCONSISTENCY_ENTER {
            self.gyro_inconsistent = true;
        } else if filtered < INCONSISTENCY_EXIT {
            self.gyro_inconsistent = false;
        }
    }

    /// Mahony gains: boosted while the gyro is inconsistent or the samples are modelled.
    fn attitude_gains(&self) -> (f32, f32) {
        let (kp, ki) = (self.config.attitude_kp, self.config.attitude_ki);
        if self.modelled_gyro_bias.is_some() {
            (kp * MODELLED_KP_BOOST, ki * MODELLED_KI_BOOST)
        } else if self.gyro_inconsistent {
            (kp * INCONSISTENCY_KP_BOOST, ki * INCONSISTENCY_KI_BOOST)
        } else {
            (kp, ki)
        }
    }

    /// Rotates the bias snapshots once per period of trusted, consistent, finite bias.
    fn rotate_bias_snapshots(&mut self, dt: f32) {
        let snapshots = &mut self.bias_snapshots;
        if !(self.bias_trusted
            && !self.gyro_inconsistent
            && self.gyro_bias.iter().all(|c| c.is_finite()))
        {
            return;
        }
        snapshots.elapsed += dt;
        if snapshots.elapsed >= BIAS_SNAPSHOT_PERIOD_S {
            snapshots.older = snapshots.newer;
            snapshots.newer = self.gyro_bias;
            snapshots.elapsed = 0.0;
        }
    }

    /// Filtered Mahony direction error, the sine of the angle between the measured and the
    /// expected specific-force direction (see the module doc).
    pub fn direction_error(&self) -> f32 {
        self.direction_error.norm()
    }

    /// Whether the gyro disagrees with the accelerometer beyond the monitor's threshold.
    pub fn gyro_inconsistent(&self) -> bool {
        self.gyro_inconsistent
    }

    /// Whether the IMU is trusted (no IMU or estimator failsafe active): only then are the
    /// bias snapshots rotated.
    pub fn set_bias_trusted(&mut self, trusted: bool) {
        self.bias_trusted = trusted;
    }

    /// Restores the older bias snapshot (one that predates a fault detected within a snapshot
    /// period), after the IMU was declared lost or the estimator diverged. The newer snapshot
    /// may already hold the fault's bias, so it is overwritten too.
    pub fn restore_good_bias(&mut self) {
        let good = self.bias_snapshots.older;
        match &mut self.modelled_gyro_bias {
            Some(kept) => *kept = good,
            None => self.gyro_bias = good,
        }
        self.bias_snapshots = BiasSnapshots {
            older: good,
            newer: good,
            elapsed: 0.0,
        };
    }

    /// Whether the IMU samples [`Self::predict`] gets are modelled (`crate::imu_model`, the
    /// IMU lost). While they are, the Mahony gains are [`MODELLED_KP_BOOST`] and
    /// [`MODELLED_KI_BOOST`] times the normal ones, its integral learns the model's rate
    /// error in place of the gyro bias (kept aside and given back when the IMU returns), and
    /// neither the consistency monitor nor the heading windows run on them.
    pub fn set_imu_modelled(&mut self, modelled: bool) {
        match (modelled, self.modelled_gyro_bias) {
            (true, None) => self.modelled_gyro_bias = Some(self.gyro_bias),
            (false, Some(bias)) => {
                self.gyro_bias = bias;
                self.modelled_gyro_bias = None;
                self.heading_window = HeadingWindow::default();
            }
            _ => {}
        }
    }

    /// Chooses what the accelerometer's attitude correction compares with. Without recent
    /// odometry the odometry's acceleration is stale (a braking vehicle would be levelled
    /// toward a wrong tilt), so the attitude then runs on the bias-corrected gyro alone
    /// (`Off`), unless the vehicle is known to come to rest (`Rest`).
    pub fn set_accelerometer_reference(&mut self, reference: AccelerometerReference) {
        self.accelerometer_reference = reference;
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

    /// The acceleration error of dead reckoning, m/s^2: [`DEAD_RECKONING_ACCELERATION_ERROR`],
    /// or [`MODELLED_ACCELERATION_ERROR`] while the IMU samples are modelled.
    fn dead_reckoning_acceleration(&self) -> f32 {
        if self.modelled_gyro_bias.is_some() {
            MODELLED_ACCELERATION_ERROR
        } else {
            DEAD_RECKONING_ACCELERATION_ERROR
        }
    }

    /// The longest time since any axis' position was last measured, s.
    pub fn unmeasured_for(&self) -> f32 {
        self.unmeasured_s.iter().fold(0.0, |m: f32, &t| m.max(t))
    }

    /// Per axis, a bound on the position error of dead reckoning, m: the filter's position
    /// sigma plus `1/2 A t^2` with `A` = [`DEAD_RECKONING_ACCELERATION_ERROR`] and `t` the time
    /// since the axis was last measured (`None` before the first odometry sample; infinite if
    /// the filter's variance is not a number).
    pub fn dead_reckoning_sigmas(&self) -> Option<[f32; 3]> {
        let axes = self.axes.as_ref()?;
        let acceleration = self.dead_reckoning_acceleration();
        let mut sigmas = [0.0; 3];
        for ((sigma, filter), t) in sigmas.iter_mut().zip(axes).zip(self.unmeasured_s) {
            let variance = filter.p[0][0];
            *sigma = if variance.is_nan() {
                f32::INFINITY
            } else {
                libm::sqrtf(variance.max(0.0)) + 0.5 * acceleration * t * t
            };
        }
        Some(sigmas)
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
            self.unmeasured_s[2] = 0.0;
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

    /// Deterministic Gaussian samples (Box-Muller on a PCG stream).
    struct Gaussian(rand_pcg::Pcg32);

    impl Gaussian {
        fn new(seed: u64) -> Self {
            use rand::SeedableRng;
            Gaussian(rand_pcg::Pcg32::seed_from_u64(seed))
        }

        fn sample(&mut self, sigma: f32) -> f32 {
            use rand::RngExt;
            let u1: f32 = self.0.random_range(f32::EPSILON..1.0);
            let u2: f32 = self.0.random_range(0.0..1.0);
            sigma * libm::sqrtf(-2.0 * libm::logf(u1)) * libm::cosf(core::f32::consts::TAU * u2)
        }
    }

    /// A level vehicle at rest for `seconds`: IMU at 1 kHz with a gyro bias step of
    /// `bias_step` rad/s at `step_at` s, white gyro and accelerometer noise (sigmas `gyro_sigma`
    /// rad/s and `accel_sigma` m/s^2 per sample), odometry at 50 Hz with the sitl noise (1 cm,
    /// 2 cm/s). Returns the estimator and the first time the gyro was inconsistent.
    struct AtRest {
        bias_step: Vec3,
        step_at: f32,
        gyro_sigma: f32,
        accel_sigma: f32,
        seconds: f32,
        trusted: bool,
    }

    impl AtRest {
        fn fly(&self, e: &mut Estimator) -> Option<f32> {
            let mut noise = Gaussian::new(5);
            e.set_bias_trusted(self.trusted);
            let mut first_inconsistent = None;
            let steps = (self.seconds * 1000.0) as u32;
            for step in 0..steps {
                let t = step as f32 * 1e-3;
                let bias = if t >= self.step_at {
                    self.bias_step
                } else {
                    Vec3::zeros()
                };
                let n = |noise: &mut Gaussian, s| noise.sample(s);
                let imu = ImuSample {
                    gyro: [
                        bias.x + n(&mut noise, self.gyro_sigma),
                        bias.y + n(&mut noise, self.gyro_sigma),
                        bias.z + n(&mut noise, self.gyro_sigma),
                    ],
                    accel: [
                        n(&mut noise, self.accel_sigma),
                        n(&mut noise, self.accel_sigma),
                        -9.81 + n(&mut noise, self.accel_sigma),
                    ],
                };
                e.predict(&imu, 0.001, 9.81);
                if step % 20 == 0 {
                    let odometry = OdometrySample {
                        position: [
                            n(&mut noise, 0.01),
                            n(&mut noise, 0.01),
                            n(&mut noise, 0.01),
                        ],
                        velocity: [
                            n(&mut noise, 0.02),
                            n(&mut noise, 0.02),
                            n(&mut noise, 0.02),
                        ],
                    };
                    e.fuse_odometry(&odometry, 0.02);
                }
                if e.gyro_inconsistent() && first_inconsistent.is_none() {
                    first_inconsistent = Some(t);
                }
            }
            first_inconsistent
        }
    }

    fn aligned() -> Estimator {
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
        e
    }

    /// The sitl's ICM-42688-P noise densities at 1 kHz, rad/s and m/s^2 per sample.
    const GYRO_SIGMA: f32 = 2.8e-3 * core::f32::consts::PI / 180.0 * 31.62;
    const ACCEL_SIGMA: f32 = 70.0e-6 * 9.81 * 31.62;

    #[test]
    fn ten_times_the_imu_noise_does_not_trip_the_consistency_monitor() {
        let mut e = aligned();
        let rest = AtRest {
            bias_step: Vec3::zeros(),
            step_at: 0.0,
            gyro_sigma: 10.0 * GYRO_SIGMA,
            accel_sigma: 10.0 * ACCEL_SIGMA,
            seconds: 60.0,
            trusted: true,
        };
        assert_eq!(rest.fly(&mut e), None);
        assert!(
            e.direction_error() < 0.2 * INCONSISTENCY_ENTER,
            "{}",
            e.direction_error()
        );
    }

    /// The small-angle Mahony error dynamics after a bias step `b` with the normal gains,
    /// `e'' + kp e' + ki e = 0`, `e(0) = 0`, `e'(0) = b`: the first time `e` exceeds `level`.
    fn mahony_crossing(b: f32, level: f32, kp: f32, ki: f32) -> Option<f32> {
        let (mut e, mut rate, dt) = (0.0f32, b, 1e-3f32);
        for step in 0..20_000 {
            if e > level {
                return Some(step as f32 * dt);
            }
            let accel = -kp * rate - ki * e;
            rate += accel * dt;
            e += rate * dt;
        }
        None
    }

    /// The same dynamics' bias estimate error `b - b_hat` after `seconds`, where
    /// `b_hat' = ki e`.
    fn mahony_bias_error(b: f32, seconds: f32, kp: f32, ki: f32) -> f32 {
        let (mut e, mut learnt, dt) = (0.0f32, 0.0f32, 1e-3f32);
        for _ in 0..(seconds / dt) as u32 {
            let rate = (b - learnt) - kp * e;
            learnt += ki * e * dt;
            e += rate * dt;
        }
        b - learnt
    }

    #[test]
    fn a_gyro_bias_step_is_detected_re_learnt_with_boosted_gains_and_cleared() {
        let b = 0.05;
        let config = EstimatorConfig::default();
        let mut e = aligned();
        let rest = AtRest {
            bias_step: Vec3::new(b, 0.0, 0.0),
            step_at: 2.0,
            gyro_sigma: GYRO_SIGMA,
            accel_sigma: ACCEL_SIGMA,
            seconds: 6.0,
            trusted: true,
        };
        let detected = rest.fly(&mut e).expect("bias step detected") - rest.step_at;
        // The raw error crosses the threshold at the linear dynamics' time; the low-pass adds
        // about its time constant.
        let raw = mahony_crossing(
            b,
            INCONSISTENCY_ENTER,
            config.attitude_kp,
            config.attitude_ki,
        )
        .expect("the raw error crosses the threshold");
        assert!(
            (raw..raw + 1.5 * CONSISTENCY_FILTER_S).contains(&detected),
            "detected {detected} s after the step, the raw error crosses at {raw} s"
        );
        // Boosted, the bias is re-learnt within seconds and the monitor clears.
        let rest = AtRest {
            step_at: 0.0,
            seconds: 4.0,
            ..rest
        };
        rest.fly(&mut e);
        assert!(!e.gyro_inconsistent(), "{}", e.direction_error());
        assert!(
            (e.estimate().gyro_bias.x - b).abs() < 0.005,
            "{:?}",
            e.estimate().gyro_bias
        );
        assert!(tilt_angle(&e.estimate().attitude) < 0.01);
        // With the normal gains alone the linear error dynamics leave the learnt bias far
        // from the step as long after it (8 s).
        let elapsed = 8.0;
        let normal = mahony_bias_error(b, elapsed, config.attitude_kp, config.attitude_ki);
        assert!(normal > 0.01, "{normal}");
    }

    #[test]
    fn the_older_bias_snapshot_predates_a_fault_and_is_restored() {
        let b = Vec3::new(0.01, -0.02, 0.0);
        let mut e = aligned();
        e.gyro_bias = b;
        // Trusted for 2.5 s: two rotations, both snapshots hold b.
        AtRest {
            bias_step: b,
            step_at: 0.0,
            gyro_sigma: 0.0,
            accel_sigma: 0.0,
            seconds: 2.5,
            trusted: true,
        }
        .fly(&mut e);
        // A fault corrupts the bias; within a snapshot period it is detected.
        e.gyro_bias = Vec3::new(0.0, 0.06, 0.0);
        AtRest {
            bias_step: b,
            step_at: 0.0,
            gyro_sigma: 0.0,
            accel_sigma: 0.0,
            seconds: 0.6,
            trusted: true,
        }
        .fly(&mut e);
        e.restore_good_bias();
        assert!(
            (e.estimate().gyro_bias - b).norm() < 1e-3,
            "{:?}",
            e.estimate().gyro_bias
        );
        // Untrusted time rotates nothing: a second restore gives the same bias back.
        e.gyro_bias = Vec3::new(0.0, 0.06, 0.0);
        AtRest {
            bias_step: b,
            step_at: 0.0,
            gyro_sigma: 0.0,
            accel_sigma: 0.0,
            seconds: 3.0,
            trusted: false,
        }
        .fly(&mut e);
        e.restore_good_bias();
        assert!(
            (e.estimate().gyro_bias - b).norm() < 1e-3,
            "{:?}",
            e.estimate().gyro_bias
        );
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
