//! Energy meter: the electrical energy the four motors draw, `E = integral of P_total dt`
//! (paper Section II-E), priced by the shared DC motor model `shared::motor` so the
//! simulator and the stop-stop energy table agree.

use crate::physics::Physics;
use shared::motor::rotor_power;
use shared::rotor::torque_constant;

/// Electrical power of each motor at the current state, W: `shared::motor::rotor_power` with
/// the rotor's `K_Q` at its hub's blended density and its actual speed.
pub fn rotor_powers(physics: &Physics) -> [f64; 4] {
    let forces = physics.forces();
    let speeds = physics.state().rotor_speeds;
    let mut powers = [0.0; 4];
    for ((p, rho), omega) in powers.iter_mut().zip(forces.rotor_density).zip(speeds) {
        *p = rotor_power(torque_constant(rho), omega);
    }
    powers
}

/// Total electrical power of the four motors at the current state, W.
pub fn total_power(physics: &Physics) -> f64 {
    rotor_powers(physics).iter().sum()
}

/// Integrates the motors' electrical power over a run with the trapezoidal rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyMeter {
    energy: f64,
    power: f64,
}

impl EnergyMeter {
    /// A meter at 0 J that starts from the power at the current state of `physics`.
    pub fn new(physics: &Physics) -> Self {
        EnergyMeter {
            energy: 0.0,
            power: total_power(physics),
        }
    }

    /// Adds the energy of the step of `dt` seconds that has just brought `physics` to its
    /// current state: the mean of the power before and after the step, times `dt`.
    pub fn update(&mut self, physics: &Physics, dt: f64) {
        let power = total_power(physics);
        self.energy += 0.5 * (self.power + power) * dt;
        self.power = power;
    }

    /// Energy drawn since the meter was created, J.
    pub fn energy(&self) -> f64 {
        self.energy
    }

    /// Total electrical power at the last update, W.
    pub fn power(&self) -> f64 {
        self.power
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::{PhysicsConfig, RigidBodyState};
    use shared::medium::Medium;
    use shared::motor::{MOTOR_KV_RPM_PER_VOLT, MOTOR_NO_LOAD_CURRENT, MOTOR_WINDING_RESISTANCE};
    use shared::rotor::RotorConstants;
    use shared::vehicle::{ROTOR_RADIUS, TORQUE_COEFFICIENT};

    /// Motor power written out from first principles: `I = Q / K_t + I_0`,
    /// `V = I R + K_e w`, `K_e = K_t = 1 / KV` in SI units; an idle ESC draws nothing.
    fn hand_power(rho: f64, omega: f64) -> f64 {
        if omega <= 0.0 {
            return 0.0;
        }
        let k_e = 1.0 / (MOTOR_KV_RPM_PER_VOLT * 2.0 * std::f64::consts::PI / 60.0);
        let area = std::f64::consts::PI * ROTOR_RADIUS * ROTOR_RADIUS;
        let torque =
            TORQUE_COEFFICIENT * rho * area * (omega * ROTOR_RADIUS).powi(2) * ROTOR_RADIUS;
        let current = torque / k_e + MOTOR_NO_LOAD_CURRENT;
        current * (current * MOTOR_WINDING_RESISTANCE + k_e * omega)
    }

    fn run_with_constant_speeds(
        config: PhysicsConfig,
        speeds: [f64; 4],
        seconds: f64,
    ) -> (f64, f64) {
        let mut physics = Physics::new(config);
        physics.set_state(RigidBodyState {
            rotor_speeds: speeds,
            ..RigidBodyState::default()
        });
        let mut meter = EnergyMeter::new(&physics);
        let dt = config.time_step;
        let steps = (seconds / dt).round() as usize;
        for _ in 0..steps {
            physics.step(&speeds);
            meter.update(&physics, dt);
        }
        (meter.energy(), meter.power())
    }

    #[test]
    fn constant_speeds_give_power_times_time() {
        for (config, medium) in [
            (PhysicsConfig::open_air(), Medium::Air),
            (PhysicsConfig::open_water(), Medium::Water),
        ] {
            let hover = RotorConstants::hover_speed(medium);
            let speeds = [hover, 0.9 * hover, 1.1 * hover, hover];
            let seconds = 2.0;
            let (energy, power) = run_with_constant_speeds(config, speeds, seconds);
            let expected_power: f64 = speeds
                .iter()
                .map(|&w| hand_power(medium.density(), w))
                .sum();
            assert!(
                (power - expected_power).abs() < 1e-9 * expected_power,
                "{medium:?}: {power} W vs {expected_power} W"
            );
            let expected_energy = expected_power * seconds;
            assert!(
                (energy - expected_energy).abs() < 1e-9 * expected_energy,
                "{medium:?}: {energy} J vs {expected_energy} J"
            );
        }
    }

    #[test]
    fn spin_up_energy_matches_a_fine_quadrature_of_the_lagged_speed() {
        let config = PhysicsConfig::open_air();
        let target = RotorConstants::hover_speed(Medium::Air);
        let mut physics = Physics::new(config);
        let mut meter = EnergyMeter::new(&physics);
        let seconds = 0.2;
        let steps = (seconds / config.time_step).round() as usize;
        for _ in 0..steps {
            physics.step(&[target; 4]);
            meter.update(&physics, config.time_step);
        }
        // Simpson's rule on 20000 intervals of w(t) = target (1 - exp(-t / tau)).
        let n = 20_000;
        let h = seconds / n as f64;
        let power_at = |t: f64| {
            let w = target * (1.0 - (-t / config.rotor_time_constant).exp());
            4.0 * hand_power(Medium::Air.density(), w)
        };
        let mut sum = power_at(0.0) + power_at(seconds);
        for k in 1..n {
            sum += power_at(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
        }
        let expected = sum * h / 3.0;
        // The trapezoidal error is about (dt / tau)^2 / 12 of the transient's energy.
        assert!(
            (meter.energy() - expected).abs() < 1e-3 * expected,
            "{} J vs {expected} J",
            meter.energy()
        );
    }

    #[test]
    fn stopped_rotors_draw_nothing() {
        let (energy, power) = run_with_constant_speeds(PhysicsConfig::open_air(), [0.0; 4], 0.5);
        assert_eq!(energy, 0.0);
        assert_eq!(power, 0.0);
    }
}
