//! The vehicle and environment faults of a run (`buoyancy`, `rotor`, `current`, `gust`): the
//! [`Disturbance`] of the physics at each tick, gust turbulence included.

use super::{Fault, FaultPlan, ScheduledFault, gaussian};
use crate::physics::Disturbance;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// Correlation time of the turbulence of a gust, s (first-order Gauss-Markov process, the
/// time scale of the low-altitude Dryden model's lateral gusts at a few m/s airspeed).
pub const GUST_CORRELATION_TIME_S: f64 = 1.0;
/// Random-stream id of the physical faults, mixed into the run's seed.
const PHYSICS_STREAM: u64 = 0x9b15_0f17;

/// The vehicle and environment faults of a run: the [`Disturbance`] at each tick.
#[derive(Debug, Clone)]
pub struct PhysicalFaults {
    faults: Vec<ScheduledFault>,
    rng: Pcg64Mcg,
    /// Turbulence of the gusts, inertial, m/s (one Gauss-Markov state for all gusts; `None`
    /// while no gust with turbulence acts).
    turbulence: Option<Vector3<f64>>,
    last_time_us: Option<u64>,
}

impl Default for PhysicalFaults {
    fn default() -> Self {
        FaultPlan::NONE.physical_faults(0)
    }
}

impl PhysicalFaults {
    /// The vehicle and environment faults `faults`, realised from `seed`.
    pub(super) fn new(faults: Vec<ScheduledFault>, seed: u64) -> Self {
        PhysicalFaults {
            faults,
            rng: Pcg64Mcg::seed_from_u64(seed ^ PHYSICS_STREAM),
            turbulence: None,
            last_time_us: None,
        }
    }

    /// Whether there is no physical fault.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// The disturbance at `time_us`, advancing the gust turbulence from the previous call
    /// (exact discretisation of `dx = -x/tau dt + sigma sqrt(2/tau) dW`).
    pub fn disturbance_at(&mut self, time_us: u64) -> Disturbance {
        let dt = self
            .last_time_us
            .map_or(0.0, |last| time_us.saturating_sub(last) as f64 * 1e-6);
        self.last_time_us = Some(time_us);
        let mut d = Disturbance::NONE;
        let mut turbulence_std: f64 = 0.0;
        for f in self.faults.iter().filter(|f| f.active(time_us)) {
            match f.fault {
                Fault::Buoyancy { newtons } => d.buoyancy_error_n += newtons,
                Fault::Rotor { index, loss } => {
                    if let Some(factor) = d.rotor_effectiveness.get_mut(index) {
                        *factor *= 1.0 - loss;
                    }
                }
                Fault::Current { velocity } => d.water_velocity += Vector3::from(velocity),
                Fault::Gust {
                    velocity,
                    turbulence_std: std,
                } => {
                    d.air_velocity += Vector3::from(velocity);
                    turbulence_std = turbulence_std.max(std);
                }
                _ => {}
            }
        }
        if turbulence_std > 0.0 {
            let decay = (-dt / GUST_CORRELATION_TIME_S).exp();
            let kick = turbulence_std * (1.0 - decay * decay).sqrt();
            let turbulence = match self.turbulence {
                Some(previous) => previous.map(|c| decay * c + gaussian(&mut self.rng, kick)),
                // The first gusty tick starts from the stationary distribution.
                None => Vector3::from_fn(|_, _| gaussian(&mut self.rng, turbulence_std)),
            };
            self.turbulence = Some(turbulence);
            d.air_velocity += turbulence;
        } else {
            self.turbulence = None;
        }
        d
    }
}
