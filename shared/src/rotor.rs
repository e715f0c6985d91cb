//! Rotor thrust and torque (paper Section II-E).
//!
//! `T_i = C_T rho A (Omega_i R)^2 = K_T Omega_i^2` and
//! `Q_i = C_Q rho A (Omega_i R)^2 R = K_Q Omega_i^2`, with `A = pi R^2`.

use crate::medium::Medium;
use crate::vehicle::{ROTOR_RADIUS, THRUST_COEFFICIENT, TORQUE_COEFFICIENT};

/// Rotor disk area `A = pi R^2`, m^2.
pub fn disk_area() -> f64 {
    core::f64::consts::PI * ROTOR_RADIUS * ROTOR_RADIUS
}

/// Thrust constant `K_T`, N/(rad/s)^2, for fluid density `rho` (kg/m^3).
pub fn thrust_constant(rho: f64) -> f64 {
    THRUST_COEFFICIENT * rho * disk_area() * ROTOR_RADIUS * ROTOR_RADIUS
}

/// Torque constant `K_Q`, N m/(rad/s)^2, for fluid density `rho` (kg/m^3).
pub fn torque_constant(rho: f64) -> f64 {
    TORQUE_COEFFICIENT * rho * disk_area() * ROTOR_RADIUS * ROTOR_RADIUS * ROTOR_RADIUS
}

/// `K_T` and `K_Q` of one medium.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorConstants {
    /// Thrust constant, N/(rad/s)^2.
    pub k_t: f64,
    /// Torque constant, N m/(rad/s)^2.
    pub k_q: f64,
}

impl RotorConstants {
    /// Constants for fluid density `rho`, kg/m^3.
    pub fn for_density(rho: f64) -> Self {
        RotorConstants {
            k_t: thrust_constant(rho),
            k_q: torque_constant(rho),
        }
    }

    /// Constants in a medium.
    pub fn for_medium(medium: Medium) -> Self {
        Self::for_density(medium.density())
    }

    /// Rotor speed (rad/s) that produces `thrust` N; 0 for non-positive thrust.
    pub fn speed_for_thrust(&self, thrust: f64) -> f64 {
        if thrust > 0.0 {
            libm::sqrt(thrust / self.k_t)
        } else {
            0.0
        }
    }

    /// Speed of each of four equal rotors holding the vehicle still in `medium`,
    /// `sqrt(b m g / (4 K_T))`, rad/s.
    pub fn hover_speed(medium: Medium) -> f64 {
        let c = Self::for_medium(medium);
        c.speed_for_thrust(medium.buoyancy_factor() * crate::vehicle::weight() / 4.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_scale_with_density() {
        let air = RotorConstants::for_medium(Medium::Air);
        let water = RotorConstants::for_medium(Medium::Water);
        let ratio = Medium::Water.density() / Medium::Air.density();
        assert!((water.k_t / air.k_t - ratio).abs() < 1e-9);
        assert!((water.k_q / air.k_q - ratio).abs() < 1e-9);
        // Hand check: C_T rho pi R^4 = 0.0103 * 1.225 * pi * 0.1905^4.
        assert!((air.k_t - 5.2204e-5).abs() < 1e-8, "{}", air.k_t);
    }

    #[test]
    fn hover_speeds_are_those_of_a_15_inch_rotor() {
        let air = RotorConstants::hover_speed(Medium::Air);
        let water = RotorConstants::hover_speed(Medium::Water);
        assert!((air - 426.1).abs() < 0.5, "{air}");
        assert!((water - 12.93).abs() < 0.05, "{water}");
    }
}
