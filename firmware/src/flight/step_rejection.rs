//! The flight stack's part in buoyancy-step rejection (`control::disturbance`,
//! docs/model.md "Buoyancy steps"): the accelerometer's residual against the model's specific
//! force, and the vertical integral set when a step is detected.

use super::FlightStack;
use crate::hal::ImuSample;
use crate::imu_model::{ModelInputs, specific_force};
use crate::math::{Vec3, rotate};
use crate::params::PositionGains;

impl FlightStack {
    /// What the rotors deliver `[U0, U1, U2, U3]`: each rotor's commanded speed through the
    /// motor lag (`ModelImu::track`), its thrust, then the mixer's forward map.
    pub(super) fn delivered_command(&self) -> [f32; 4] {
        let k_t = self.rotor_limits.map(|limits| limits.k_t);
        self.mixer
            .control_from_thrusts(&self.imu_model.delivered_thrusts(k_t))
    }

    /// Feeds the step observer one measured IMU sample: `R (a_meas - a_model)`.
    pub(super) fn observe_disturbance(&mut self, imu: &ImuSample, dt: f32) {
        let estimate = self.estimator.estimate();
        let modelled = specific_force(
            &self.model,
            &ModelInputs {
                command: self.delivered_command(),
                attitude: &estimate.attitude,
                velocity: &estimate.velocity,
                water_fraction: self.body_water_fraction,
            },
        );
        let measured = Vec3::from(imu.accel);
        self.step_observer
            .observe(&rotate(&estimate.attitude, &(measured - modelled)), dt);
    }

    /// One position-loop update of the observer: in water, while the integral may learn, a
    /// detected step sets the vertical integral; otherwise a step being followed ends. It acts
    /// through the integral, so with the vertical `K_i` at 0 (the integral turned off) it is
    /// off too.
    pub(super) fn absorb_buoyancy_steps(&mut self, learning: bool, gains: &PositionGains) {
        if !(learning && self.body_water_fraction >= 1.0 && gains.ki[2] > 0.0) {
            self.step_observer.pause();
            return;
        }
        let integral_z = self.position_controller.integral().z;
        let period = self.scheduler.position_period();
        if let Some(value) = self.step_observer.absorb(integral_z, period) {
            self.position_controller.set_vertical_integral(value, gains);
        }
    }
}

impl FlightStack {
    /// The buoyancy-step observer, for logs and the threshold's measurement.
    pub fn step_observer(&self) -> &crate::control::disturbance::StepObserver {
        &self.step_observer
    }
}
