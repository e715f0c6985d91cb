//! The flight stack's part in sensor loss (docs/reliability.md "Sensor loss"): the model
//! IMU standing in for a silent IMU.

use super::{FlightMode, FlightStack};
use crate::hal::ImuSample;
use crate::imu_model::ModelInputs;
use crate::math::Vec3;

/// IMU silence after which the model IMU stands in for it, us: two missed 1 kHz samples (a
/// healthy IMU misses none; the model should take over long before `IMU_TIMEOUT_US`, while
/// the attitude loop still acts on the last estimate).
pub const IMU_MODEL_AFTER_US: u64 = 2_000;

impl FlightStack {
    /// The IMU sample to predict with: the IMU's own, or the model IMU's once the IMU has
    /// been silent for [`IMU_MODEL_AFTER_US`] in flight (`None` otherwise). The model follows
    /// the rotors' commanded speeds at all times, so it starts from what they deliver. A
    /// measured sample also feeds the model's moment observer and the buoyancy-step
    /// observer, both driven by the same model inputs, built once here.
    pub(super) fn imu_or_model(&mut self, imu: Option<&ImuSample>, dt: f32) -> Option<ImuSample> {
        let Some(imu) = imu else {
            return self.modelled_imu(dt);
        };
        self.imu_model.track(self.mixer_output.rotor_speed, dt);
        let estimate = self.estimator.estimate();
        let inputs = ModelInputs {
            command: self.delivered_command(),
            attitude: &estimate.attitude,
            velocity: &estimate.velocity,
            body_rates: &estimate.body_rates,
            water_fraction: self.body_water_fraction,
        };
        if self.mode != FlightMode::Disarmed {
            let rates = Vec3::from(imu.gyro) - estimate.gyro_bias;
            self.learn_unknown_moment(&inputs, &rates, dt);
        }
        if self.imu_model.running() {
            self.imu_model.end();
            self.estimator.set_imu_modelled(false);
        }
        self.observe_disturbance(imu, &inputs, dt);
        Some(*imu)
    }

    /// One step of the model's moment observer (`ModelImu::learn`) on a measured sample's
    /// bias-corrected `rates`, while the model's moments are the rotors': the hull in one
    /// medium and every rotor's constants that medium's (near the surface they are shifted a
    /// transition height ahead, `FlightStack::estimated_rotor_limits`, and the crossing's
    /// moments are not modelled).
    fn learn_unknown_moment(&mut self, inputs: &ModelInputs<'_>, rates: &Vec3, dt: f32) {
        let f = self.body_water_fraction;
        let [air, water] = self.medium_rotors.map(|limits| limits.k_t);
        let medium = (f == 0.0).then_some(air).or((f >= 1.0).then_some(water));
        let one_medium = medium.is_some_and(|k_t| self.rotor_limits.iter().all(|l| l.k_t == k_t));
        if one_medium {
            self.imu_model.learn(&self.model, inputs, rates, dt);
        } else {
            self.imu_model.pause_learning();
        }
    }

    /// Whether the IMU has been silent for more than [`IMU_MODEL_AFTER_US`].
    pub(super) fn imu_silent(&self) -> bool {
        self.failsafe
            .imu_silent_us()
            .is_some_and(|t| t > IMU_MODEL_AFTER_US)
    }

    /// The model IMU's sample once the IMU has been silent for [`IMU_MODEL_AFTER_US`] in
    /// flight (started from the last estimate and the rotors' last command), else `None`.
    fn modelled_imu(&mut self, dt: f32) -> Option<ImuSample> {
        self.imu_model.track(self.mixer_output.rotor_speed, dt);
        if !self.imu_silent() || self.mode == FlightMode::Disarmed || !self.armable() {
            return None;
        }
        let command = self.delivered_command();
        let estimate = self.estimator.estimate();
        if !self.imu_model.running() {
            self.imu_model
                .begin(&estimate.body_rates, &estimate.gyro_bias);
            self.estimator.set_imu_modelled(true);
        }
        Some(self.imu_model.sample(
            &self.model,
            &ModelInputs {
                command,
                attitude: &estimate.attitude,
                velocity: &estimate.velocity,
                body_rates: &estimate.body_rates,
                water_fraction: self.body_water_fraction,
            },
            dt,
        ))
    }
}
