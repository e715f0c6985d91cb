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

    /// Feeds the step observer one measured IMU sample: `R (a_meas - a_model)`, with the
    /// model driven by `inputs`.
    pub(super) fn observe_disturbance(
        &mut self,
        imu: &ImuSample,
        inputs: &ModelInputs<'_>,
        dt: f32,
    ) {
        let modelled = specific_force(&self.model, inputs);
        let measured = Vec3::from(imu.accel);
        self.step_observer
            .observe(&rotate(inputs.attitude, &(measured - modelled)), dt);
    }

    /// One position-loop update of the observer: in water, with the IMU and the position
    /// measured (`sensed`), a detected step sets the vertical integral; otherwise a step
    /// being followed ends. On a leg that crosses the surface (where the integral does not
    /// learn) it acts once the hull and every rotor are under water: a vehicle diving in
    /// with a buoyancy error sinks below its leg at once, and near the surface the rotors'
    /// constants, shifted a transition height ahead (`FlightStack::estimated_rotor_limits`),
    /// are not the model's. It acts through the integral, so with the vertical `K_i` at 0
    /// (the integral turned off) it is off too.
    pub(super) fn absorb_buoyancy_steps(
        &mut self,
        sensed: bool,
        crossing: bool,
        gains: &PositionGains,
    ) {
        let submerged = self.body_water_fraction >= 1.0 && (!crossing || self.rotors_wet());
        if !(sensed && submerged && gains.ki[2] > 0.0) {
            self.step_observer.pause();
            return;
        }
        let integral_z = self.position_controller.integral().z;
        let period = self.scheduler.position_period();
        if let Some(value) = self.step_observer.absorb(integral_z, period) {
            self.position_controller.set_vertical_integral(value, gains);
        }
    }

    /// Whether every rotor's constants are the submerged ones.
    fn rotors_wet(&self) -> bool {
        let [_, wet] = self.medium_rotors;
        self.rotor_limits.iter().all(|limits| limits.k_t == wet.k_t)
    }
}

impl FlightStack {
    /// The buoyancy-step observer, for logs and the threshold's measurement.
    pub fn step_observer(&self) -> &crate::control::disturbance::StepObserver {
        &self.step_observer
    }
}
