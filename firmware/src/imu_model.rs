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
use shared::Medium;

/// First-order lag of the rotors' thrust behind their command, s
/// (`shared::vehicle::MOTOR_TIME_CONSTANT`, the motors' speed time constant).
pub const THRUST_LAG_S: f32 = shared::vehicle::MOTOR_TIME_CONSTANT as f32;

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
}

impl Default for ModelImu {
    fn default() -> Self {
        ModelImu {
            rates: Vec3::zeros(),
            speeds: [0.0; 4],
            bias: Vec3::zeros(),
            running: false,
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

    /// Advances the model by `dt` s under the delivered `inputs.command` and returns the
    /// sample an IMU would have given.
    pub fn sample(&mut self, model: &VehicleModel, inputs: &ModelInputs<'_>, dt: f32) -> ImuSample {
        let [thrust, mx, my, mz] = inputs.command;
        let moment = Vec3::new(mx, my, mz);
        let f = f64::from(inputs.water_fraction.clamp(0.0, 1.0));
        let inertia = Vec3::from(model.inertia);
        let drag = |air: f64, water: f64| (air + (water - air) * f) as f32;
        let (a, w) = (
            shared::vehicle::ATTITUDE_DRAG_AIR,
            shared::vehicle::ATTITUDE_DRAG_WATER,
        );
        let rotational_drag = Vec3::new(drag(a[0], w[0]), drag(a[1], w[1]), drag(a[2], w[2]));
        let r = self.rates;
        let gyroscopic = -r.cross(&inertia.component_mul(&r));
        let damping = -rotational_drag.component_mul(&r);
        let angular = (moment + gyroscopic + damping).component_div(&inertia);
        self.rates += angular * dt;
        if !self.rates.iter().all(|c| c.is_finite()) {
            self.rates = Vec3::zeros();
        }

        // Specific force: thrust along body -z, the buoyancy's lift (weight times 1 - b) and
        // the body drag on the estimated velocity, per unit mass.
        let buoyancy_factor = Medium::blended_buoyancy_factor(f) as f32;
        let lift_inertial = Vec3::new(
            0.0,
            0.0,
            -(1.0 - buoyancy_factor) * model.mass * model.gravity,
        );
        let lift = rotate_inverse(inputs.attitude, &lift_inertial);
        let body_velocity = rotate_inverse(inputs.attitude, inputs.velocity);
        let density = Medium::blended_density(f) as f32;
        let area = Vec3::from(model.drag_area);
        let body_drag = -(area
            .component_mul(&body_velocity.abs())
            .component_mul(&body_velocity))
            * (0.5 * density);
        let force = Vec3::new(0.0, 0.0, -thrust.max(0.0)) + lift + body_drag;
        let accel = force / model.mass;
        let gyro = self.rates + self.bias;
        ImuSample {
            gyro: [gyro.x, gyro.y, gyro.z],
            accel: [accel.x, accel.y, accel.z],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::quat_from_wxyz;

    fn inputs<'a>(
        command: [f32; 4],
        attitude: &'a Quat,
        velocity: &'a Vec3,
        water_fraction: f32,
    ) -> ModelInputs<'a> {
        ModelInputs {
            command,
            attitude,
            velocity,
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
            imu.sample(&model, &inputs(command, &q, &v, 0.0), 1e-3);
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
    fn water_damps_the_rates_within_a_fraction_of_a_second() {
        let model = VehicleModel::aqwua();
        let mut imu = ModelImu::new();
        let (q, v) = (Quat::identity(), Vec3::zeros());
        let command = [28.0, 0.0, 0.0, 0.0];
        imu.begin(&Vec3::new(0.5, 0.0, 0.0), &Vec3::zeros());
        for _ in 0..500 {
            imu.sample(&model, &inputs(command, &q, &v, 1.0), 1e-3);
        }
        // Time constant J / c = 0.0165 / 0.12 = 0.14 s: after 0.5 s under 3 % is left.
        assert!(imu.rates().x.abs() < 0.03 * 0.5, "{:?}", imu.rates());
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
        let air = imu.sample(&model, &inputs(command, &tilt, &v, 0.0), 1e-3);
        assert!((air.accel[2] + model.gravity).abs() < 1e-4, "{air:?}");
        assert!(air.accel[0].abs() < 1e-6 && air.accel[1].abs() < 1e-6);
        assert!((Vec3::from(air.gyro) - b).norm() < 1e-7);
        // Submerged, a quarter of the weight is lifted by the hull: vertical in the inertial
        // frame, so it has a body y component under a roll.
        let water_command = [0.75 * hover, 0.0, 0.0, 0.0];
        imu.begin(&Vec3::zeros(), &b);
        let wet = imu.sample(&model, &inputs(water_command, &tilt, &v, 1.0), 1e-3);
        let lift = 0.25 * model.gravity;
        let expected_y = -lift * libm::sinf(0.2);
        assert!((wet.accel[1] - expected_y).abs() < 1e-3, "{wet:?}");
    }
}
