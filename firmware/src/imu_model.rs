//! A model IMU for flight with the IMU lost (issue 13, item 6; docs/reliability.md
//! "Sensor loss").
//!
//! The IMU is the only attitude source. Without it the attitude and rate estimates freeze,
//! and feedback on a frozen estimate holds a constant moment. What the vehicle still knows is
//! the attitude and body rates of its last sample, the moments and collective thrust it
//! commands, and its rigid-body model. [`ModelImu`] turns those into the samples an IMU would
//! give: body rates from Euler's equations driven by the moments the rotors deliver (each
//! rotor's commanded speed through the motor lag, as the motor follows it, then its thrust)
//! against the medium's rotational drag, and a specific force from the delivered thrust, the
//! buoyancy and the body drag. Fed to the estimator in place of the lost sensor,
//! the model's gyro propagates the attitude and its accelerometer is compared, as any
//! accelerometer is, with the specific-force direction the odometry's velocity derivative
//! implies (`a - g`): roll and pitch stay observed through the odometry while it lasts, and
//! the attitude loop can level the vehicle and the position loop brake it.
//!
//! Pure: no IO, no state beyond the modelled rates and moments.

use crate::hal::ImuSample;
use crate::math::{Quat, Vec3, rotate_inverse};
use crate::params::VehicleModel;

/// First-order lag of the rotors' thrust behind their command, s
/// (`shared::vehicle::MOTOR_TIME_CONSTANT`, the motors' speed time constant).
pub const THRUST_LAG_S: f32 = shared::vehicle::MOTOR_TIME_CONSTANT as f32;

/// Natural frequency of the moment observer, rad/s ([`ModelImu::learn`]): it learns a
/// constant moment the model does not know (a damaged rotor, an offset centre of mass) within
/// about a second, slowly enough that a manoeuvre's brief model error is averaged out.
pub const MOMENT_OBSERVER_RAD_S: f32 = 4.0;

/// Largest moment the observer may learn per axis, N m: a rotor that lost all its thrust at the
/// arm's lever (`shared::vehicle::ARM_LENGTH`) while hovering carries a quarter of the
/// weight, `m g / 4 * l`; the same bound holds the yaw axis.
pub const MOMENT_BIAS_LIMIT_NM: f32 =
    (shared::vehicle::MASS * shared::frames::GRAVITY / 4.0 * shared::vehicle::ARM_LENGTH) as f32;

/// The modelled IMU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelImu {
    /// Modelled body rates, rad/s.
    rates: Vec3,
    /// Modelled rotor speeds (the commanded speeds through the motor lag), rad/s.
    speeds: [f32; 4],
    /// The gyro bias the estimator removed when the model started, rad/s: added to every
    /// modelled rate so that the estimator's own (modelled-mode) integral is left with the
    /// model's error alone.
    bias: Vec3,
    /// Whether the model runs (set by [`ModelImu::begin`]).
    running: bool,
    /// The moment observer's body rates, rad/s, following the gyro while it works.
    observed_rates: Vec3,
    /// The moment the model does not know, body frame, N m: learnt while the IMU works
    /// ([`ModelImu::learn`]), added to the delivered moments while the model runs.
    moment_bias: Vec3,
    /// Whether the observer follows the gyro (false after [`ModelImu::pause_learning`]).
    observing: bool,
}

impl Default for ModelImu {
    fn default() -> Self {
        ModelImu {
            rates: Vec3::zeros(),
            speeds: [0.0; 4],
            bias: Vec3::zeros(),
            running: false,
            observed_rates: Vec3::zeros(),
            moment_bias: Vec3::zeros(),
            observing: false,
        }
    }
}

/// What the model is driven with on one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelInputs<'a> {
    /// What the rotors deliver `[U0, U1, U2, U3]`, collective thrust N and moments N m: the
    /// mixer's forward map of [`ModelImu::delivered_thrusts`].
    pub command: [f32; 4],
    /// Estimated attitude, body to inertial.
    pub attitude: &'a Quat,
    /// Estimated inertial velocity, m/s.
    pub velocity: &'a Vec3,
    /// Estimated body rates, rad/s: the gyroscopic and damping terms of the model's rates
    /// are taken at them ([`ModelImu::sample`]).
    pub body_rates: &'a Vec3,
    /// Submerged fraction of the hull.
    pub water_fraction: f32,
}

impl ModelImu {
    /// A model that does not run yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether the model runs.
    pub fn running(&self) -> bool {
        self.running
    }

    /// Follows the commanded rotor speeds through the motor lag, at all times, so the model
    /// starts from what the rotors deliver, not from what they were last told. The lag is on
    /// each rotor's speed, as the motor has it: a moment lag instead is wrong as soon as the
    /// mixer saturates (a braking hold commands 0 and full speed on a diagonal pair, and the
    /// thrust, which goes with the speed squared, follows neither linearly).
    pub fn track(&mut self, rotor_speed: [f32; 4], dt: f32) {
        let alpha = dt / (THRUST_LAG_S + dt);
        for (speed, command) in self.speeds.iter_mut().zip(rotor_speed) {
            if command.is_finite() {
                *speed += (command.max(0.0) - *speed) * alpha;
            }
        }
    }

    /// Each rotor's modelled thrust, N, for thrust constants `k_t` (N/(rad/s)^2).
    pub fn delivered_thrusts(&self, k_t: [f32; 4]) -> [f32; 4] {
        let mut thrusts = [0.0; 4];
        for ((t, speed), k) in thrusts.iter_mut().zip(self.speeds).zip(k_t) {
            *t = k * speed * speed;
        }
        thrusts
    }

    /// Starts the model from the last measured body rates (`gyro_bias` removed, the
    /// estimator's bias then).
    pub fn begin(&mut self, rates: &Vec3, gyro_bias: &Vec3) {
        self.rates = *rates;
        self.bias = *gyro_bias;
        self.running = true;
    }

    /// Stops the model (the IMU is back).
    pub fn end(&mut self) {
        self.running = false;
    }

    /// Modelled body rates, rad/s.
    pub fn rates(&self) -> Vec3 {
        self.rates
    }

    /// The learnt moment the model does not know, N m.
    pub fn moment_bias(&self) -> Vec3 {
        self.moment_bias
    }

    /// Holds the learnt moment while the model's moments are not the rotors' (the rotors or
    /// the hull between the media); [`ModelImu::learn`] resumes from the gyro.
    pub fn pause_learning(&mut self) {
        self.observing = false;
    }

    /// Forgets the learnt moment (a change of medium: a damaged rotor's missing moment goes
    /// with its thrust, which the medium changes several-fold).
    pub fn forget_moment_bias(&mut self) {
        self.moment_bias = Vec3::zeros();
        self.observing = false;
    }

    /// While the IMU works: one step of the moment observer against the measured body rates
    /// `rates` (gyro bias removed). The rates are predicted from Euler's equations under the
    /// delivered moments plus the learnt bias, and the prediction's error corrects both (a
    /// second-order observer, critically damped at [`MOMENT_OBSERVER_RAD_S`]):
    ///
    ///   `w_o' = (M + b + gyro + drag) / J + 2 w_n (w - w_o)`,   `b' = w_n^2 J (w - w_o)`.
    ///
    /// A damaged rotor's missing moment, which the mixer's compensation leaves the model
    /// seeing as a moment the vehicle does not turn under, is the bias; flying on without the
    /// IMU the model adds it to the delivered moments.
    pub fn learn(&mut self, model: &VehicleModel, inputs: &ModelInputs<'_>, rates: &Vec3, dt: f32) {
        if !rates.iter().all(|c| c.is_finite()) {
            return;
        }
        if !self.observing {
            // Resuming: start from the gyro, not from where the observer was left.
            self.observed_rates = *rates;
            self.observing = true;
            return;
        }
        let [_, mx, my, mz] = inputs.command;
        let moment = Vec3::new(mx, my, mz) + self.moment_bias;
        let f = inputs.water_fraction;
        let predicted = angular_acceleration(model, &moment, rates, rates, f);
        let innovation = rates - self.observed_rates;
        let wn = MOMENT_OBSERVER_RAD_S;
        let inertia = Vec3::from(model.inertia);
        self.observed_rates += (predicted + innovation * (2.0 * wn)) * dt;
        self.moment_bias += inertia.component_mul(&innovation) * (wn * wn * dt);
        let limit = MOMENT_BIAS_LIMIT_NM;
        self.moment_bias = self.moment_bias.map(|c| c.clamp(-limit, limit));
        if !(self.observed_rates.iter().chain(self.moment_bias.iter())).all(|c| c.is_finite()) {
            self.observed_rates = *rates;
            self.moment_bias = Vec3::zeros();
        }
    }

    /// Advances the model by `dt` s under the delivered `inputs.command` plus the learnt
    /// moment bias and returns the sample an IMU would have given.
    pub fn sample(&mut self, model: &VehicleModel, inputs: &ModelInputs<'_>, dt: f32) -> ImuSample {
        let [_, mx, my, mz] = inputs.command;
        let moment = Vec3::new(mx, my, mz) + self.moment_bias;
        // The gyroscopic term at the estimated rates, not the model's own: the model
        // integrates open loop, and a rate offset it carries from its start (which the
        // estimator learns as a bias) makes a gyroscopic moment that is not there (soak
        // mission 136: -0.34 and 0.16 rad/s of roll and pitch made 8.6e-4 N m of yaw, which
        // the attitude loop cancelled on the real vehicle and so spun it up). The drag damps
        // the model's own rates, as the water damps the vehicle's: the offset decays with it.
        let (rates, f) = (self.rates, inputs.water_fraction);
        let angular = angular_acceleration(model, &moment, &rates, inputs.body_rates, f);
        self.rates += angular * dt;
        if !self.rates.iter().all(|c| c.is_finite()) {
            self.rates = Vec3::zeros();
        }

        let accel = specific_force(model, inputs);
        let gyro = self.rates + self.bias;
        ImuSample {
            gyro: [gyro.x, gyro.y, gyro.z],
            accel: [accel.x, accel.y, accel.z],
        }
    }
}

/// Euler's equations: the body's angular acceleration, rad/s^2, under `moment` (N m) at body
/// rates `rates`, with the gyroscopic term taken at `gyroscopic_rates` and the medium's
/// rotational drag (blended by the submerged fraction) at `rates`.
fn angular_acceleration(
    model: &VehicleModel,
    moment: &Vec3,
    rates: &Vec3,
    gyroscopic_rates: &Vec3,
    water_fraction: f32,
) -> Vec3 {
    let inertia = Vec3::from(model.inertia);
    let rotational_drag = Vec3::from(model.medium_terms(water_fraction).attitude_drag);
    let w = gyroscopic_rates;
    let gyroscopic = -w.cross(&inertia.component_mul(w));
    let damping = -rotational_drag.component_mul(rates);
    (moment + gyroscopic + damping).component_div(&inertia)
}

/// The specific force an accelerometer would read under `inputs`, body frame, m/s^2: the
/// delivered thrust along body -z, the buoyancy's lift (weight times `1 - b`) and the body
/// drag on the estimated velocity, per unit mass. The model IMU's accelerometer, and the
/// reference the step observer (`crate::control::disturbance`) compares the real one with.
pub fn specific_force(model: &VehicleModel, inputs: &ModelInputs<'_>) -> Vec3 {
    let medium = model.medium_terms(inputs.water_fraction);
    let lift_inertial = Vec3::new(
        0.0,
        0.0,
        -(1.0 - medium.buoyancy_factor) * model.mass * model.gravity,
    );
    let lift = rotate_inverse(inputs.attitude, &lift_inertial);
    let body_velocity = rotate_inverse(inputs.attitude, inputs.velocity);
    let density = medium.density;
    let area = Vec3::from(model.drag_area);
    let body_drag = -(area
        .component_mul(&body_velocity.abs())
        .component_mul(&body_velocity))
        * (0.5 * density);
    let force = Vec3::new(0.0, 0.0, -inputs.command[0].max(0.0)) + lift + body_drag;
    force / model.mass
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::quat_from_wxyz;

    /// The model driven by `command` at the estimate `attitude`, `velocity` and `body_rates`
    /// (the model's own rates in the tests that fly the model alone: with the IMU lost the
    /// estimate's rates are the model's less the bias the estimator learns).
    fn inputs<'a>(
        command: [f32; 4],
        attitude: &'a Quat,
        velocity: &'a Vec3,
        body_rates: &'a Vec3,
        water_fraction: f32,
    ) -> ModelInputs<'a> {
        ModelInputs {
            command,
            attitude,
            velocity,
            body_rates,
            water_fraction,
        }
    }

    #[test]
    fn a_constant_moment_spins_the_body_up_at_moment_over_inertia() {
        let model = VehicleModel::aqwua();
        let mut imu = ModelImu::new();
        let (q, v) = (Quat::identity(), Vec3::zeros());
        let command = [30.0, 0.01, 0.0, 0.0];
        imu.begin(&Vec3::zeros(), &Vec3::zeros());
        for _ in 0..100 {
            imu.sample(&model, &inputs(command, &q, &v, &imu.rates(), 0.0), 1e-3);
        }
        // 0.1 s at 0.01 / 0.0165 rad/s^2, less the (tiny) air drag.
        let expected = 0.01 / model.inertia[0] * 0.1;
        assert!(
            (imu.rates().x - expected).abs() < 0.01 * expected,
            "{:?}",
            imu.rates()
        );
        assert!(imu.rates().y.abs() < 1e-6 && imu.rates().z.abs() < 1e-6);
    }

    #[test]
    fn the_observer_learns_a_moment_the_model_does_not_know_and_the_model_flies_with_it() {
        // The body holds still (the gyro reads zero) while the rotors are told to deliver a
        // moment of 0.05 N m about x: a damaged rotor's compensation. The observer learns
        // -0.05 N m, and the model started from it then stays still as the body did.
        let model = VehicleModel::aqwua();
        let mut imu = ModelImu::new();
        let (q, v) = (Quat::identity(), Vec3::zeros());
        let command = [30.0, 0.05, 0.0, 0.0];
        for _ in 0..2000 {
            imu.learn(
                &model,
                &inputs(command, &q, &v, &Vec3::zeros(), 0.0),
                &Vec3::zeros(),
                1e-3,
            );
        }
        let b = imu.moment_bias();
        assert!((b.x + 0.05).abs() < 0.0025, "{b:?}");
        assert!(b.y.abs() < 1e-6 && b.z.abs() < 1e-6, "{b:?}");
        imu.begin(&Vec3::zeros(), &Vec3::zeros());
        for _ in 0..1000 {
            imu.sample(&model, &inputs(command, &q, &v, &imu.rates(), 0.0), 1e-3);
        }
        // Without the bias 1 s of 0.05 N m would spin it up to 3 rad/s.
        assert!(imu.rates().norm() < 0.15, "{:?}", imu.rates());
    }

    #[test]
    fn the_learnt_moment_is_bounded_non_finite_rates_are_ignored_and_a_non_finite_command_resets_it()
     {
        let model = VehicleModel::aqwua();
        let mut imu = ModelImu::new();
        let (q, v) = (Quat::identity(), Vec3::zeros());
        for _ in 0..5000 {
            imu.learn(
                &model,
                &inputs([30.0, 50.0, 0.0, 0.0], &q, &v, &Vec3::zeros(), 0.0),
                &Vec3::zeros(),
                1e-3,
            );
        }
        assert!((imu.moment_bias().x + MOMENT_BIAS_LIMIT_NM).abs() < 1e-6);
        let nan = Vec3::new(f32::NAN, 0.0, 0.0);
        imu.learn(
            &model,
            &inputs([30.0, 0.0, 0.0, 0.0], &q, &v, &Vec3::zeros(), 0.0),
            &nan,
            1e-3,
        );
        assert!((imu.moment_bias().x + MOMENT_BIAS_LIMIT_NM).abs() < 1e-6);
        let command = [30.0, f32::NAN, 0.0, 0.0];
        imu.learn(
            &model,
            &inputs(command, &q, &v, &Vec3::zeros(), 0.0),
            &Vec3::zeros(),
            1e-3,
        );
        assert_eq!(imu.moment_bias(), Vec3::zeros());
    }

    #[test]
    fn water_damps_the_rates_within_a_fraction_of_a_second() {
        let model = VehicleModel::aqwua();
        let mut imu = ModelImu::new();
        let (q, v) = (Quat::identity(), Vec3::zeros());
        let command = [28.0, 0.0, 0.0, 0.0];
        imu.begin(&Vec3::new(0.5, 0.0, 0.0), &Vec3::zeros());
        for _ in 0..500 {
            imu.sample(&model, &inputs(command, &q, &v, &imu.rates(), 1.0), 1e-3);
        }
        // Time constant J / c = 0.0165 / 0.12 = 0.14 s: after 0.5 s under 3 % is left.
        assert!(imu.rates().x.abs() < 0.03 * 0.5, "{:?}", imu.rates());
    }

    #[test]
    fn a_rate_offset_of_the_model_makes_no_gyroscopic_moment_when_the_estimate_is_still() {
        // Soak mission 136: the model started from rates 3 ms old in a hard turn and carried
        // (-0.34, 0.16, 0) rad/s of roll and pitch while the vehicle (and the estimate, the
        // estimator having learnt the offset as a bias) was still. The gyroscopic term on the
        // model's own rates would yaw it at -w_x w_y (J_y - J_x) / J_z = 0.0225 rad/s^2.
        let model = VehicleModel::aqwua();
        let mut imu = ModelImu::new();
        let (q, v, still) = (Quat::identity(), Vec3::zeros(), Vec3::zeros());
        imu.begin(&Vec3::new(-0.34, 0.16, 0.0), &Vec3::zeros());
        for _ in 0..1000 {
            imu.sample(
                &model,
                &inputs([38.0, 0.0, 0.0, 0.0], &q, &v, &still, 0.0),
                1e-3,
            );
        }
        assert!(imu.rates().z.abs() < 1e-4, "{:?}", imu.rates());
        // The offset itself stays (in air nothing damps it); the estimator carries it.
        assert!((imu.rates().x + 0.34).abs() < 0.01, "{:?}", imu.rates());
        // At rates the estimate shares, the term is there: Euler's equations are unchanged.
        let mut turning = ModelImu::new();
        let w = Vec3::new(-0.34, 0.16, 0.0);
        turning.begin(&w, &Vec3::zeros());
        turning.sample(
            &model,
            &inputs([38.0, 0.0, 0.0, 0.0], &q, &v, &w, 0.0),
            1e-3,
        );
        let j = model.inertia;
        let expected = -w.x * w.y * (j[1] - j[0]) / j[2] * 1e-3;
        assert!(
            (turning.rates().z - expected).abs() < 1e-3 * expected.abs(),
            "{:?}",
            turning.rates()
        );
    }

    #[test]
    fn the_specific_force_is_the_thrust_and_buoyancy_and_the_gyro_carries_the_bias() {
        let model = VehicleModel::aqwua();
        let mut imu = ModelImu::new();
        let tilt = quat_from_wxyz(libm::cosf(0.1), libm::sinf(0.1), 0.0, 0.0);
        let (v, b) = (Vec3::zeros(), Vec3::new(0.01, -0.02, 0.003));
        let hover = model.mass * model.gravity;
        let command = [hover, 0.0, 0.0, 0.0];
        imu.begin(&Vec3::zeros(), &b);
        let air = imu.sample(&model, &inputs(command, &tilt, &v, &imu.rates(), 0.0), 1e-3);
        assert!((air.accel[2] + model.gravity).abs() < 1e-4, "{air:?}");
        assert!(air.accel[0].abs() < 1e-6 && air.accel[1].abs() < 1e-6);
        assert!((Vec3::from(air.gyro) - b).norm() < 1e-7);
        // Submerged, a quarter of the weight is lifted by the hull: vertical in the inertial
        // frame, so it has a body y component under a roll.
        let water_command = [0.75 * hover, 0.0, 0.0, 0.0];
        imu.begin(&Vec3::zeros(), &b);
        let wet = imu.sample(
            &model,
            &inputs(water_command, &tilt, &v, &imu.rates(), 1.0),
            1e-3,
        );
        let lift = 0.25 * model.gravity;
        let expected_y = -lift * libm::sinf(0.2);
        assert!((wet.accel[1] - expected_y).abs() < 1e-3, "{wet:?}");
    }
}
