//! Electrical model of one motor and its battery (paper Section II-E).
//!
//! The paper measured motor power against RPM in air and water and did not publish the data.
//! We use a physically grounded brushless DC motor model instead (design brief section 3):
//!
//! `I = Q / K_t + I_0`, `V = I R_w + K_e Omega`, `P = V I`,
//!
//! where `Q` is the shaft torque the rotor demands in its medium (`K_Q Omega^2`). The same
//! function prices the simulator's energy meter and the stop-stop energy table, so the two
//! can never disagree. Constants are those of a 340 KV outrunner of the 5212 class on a 6S
//! battery swinging a 15-inch propeller, typical of a 3.9 kg quadrotor (docs/model.md).

/// Motor velocity constant, rpm/V (chosen: 340 KV, 5212-class outrunner).
pub const MOTOR_KV_RPM_PER_VOLT: f64 = 340.0;
/// Winding resistance, ohm (chosen, typical of the class).
pub const MOTOR_WINDING_RESISTANCE: f64 = 0.12;
/// No-load current, A (chosen, typical of the class at 10 V).
pub const MOTOR_NO_LOAD_CURRENT: f64 = 0.6;
/// Continuous current limit of motor and ESC, A (chosen).
pub const MOTOR_CURRENT_LIMIT: f64 = 35.0;
/// Battery voltage, V (6S lithium-polymer at its nominal 3.7 V per cell).
pub const BATTERY_VOLTAGE: f64 = 22.2;
/// Usable battery energy, J. The paper counts a failed run as the whole battery, 1.2e6 J.
pub const BATTERY_ENERGY: f64 = 1.2e6;

/// Back-EMF (and torque) constant `K_e = K_t`, V s/rad, from the KV rating.
pub fn back_emf_constant() -> f64 {
    60.0 / (2.0 * core::f64::consts::PI * MOTOR_KV_RPM_PER_VOLT)
}

/// Electrical operating point of one motor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OperatingPoint {
    /// Current drawn, A.
    pub current: f64,
    /// Terminal voltage, V.
    pub voltage: f64,
    /// Electrical power, W.
    pub power: f64,
}

/// Electrical operating point of a motor turning at `omega` rad/s against `torque` N m.
///
/// A motor at rest draws nothing (its ESC is idle). Negative torque (the fluid driving the
/// rotor) is treated as zero load: the ESC does not regenerate.
pub fn operating_point(omega: f64, torque: f64) -> OperatingPoint {
    if omega.partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater) {
        return OperatingPoint::default();
    }
    let k = back_emf_constant();
    let current = torque.max(0.0) / k + MOTOR_NO_LOAD_CURRENT;
    let voltage = current * MOTOR_WINDING_RESISTANCE + k * omega;
    OperatingPoint {
        current,
        voltage,
        power: current * voltage,
    }
}

/// Electrical power, W, of a rotor with torque constant `k_q` turning at `omega` rad/s.
pub fn rotor_power(k_q: f64, omega: f64) -> f64 {
    operating_point(omega, k_q * omega * omega).power
}

/// Highest steady rotor speed, rad/s, for a rotor of torque constant `k_q`: the lower of the
/// battery-voltage limit and the current limit. In water the current limit binds.
pub fn max_rotor_speed(k_q: f64) -> f64 {
    let k = back_emf_constant();
    let r = MOTOR_WINDING_RESISTANCE;
    // Voltage: r (k_q w^2 / k + I0) + k w = V_b, a quadratic in w.
    let a = r * k_q / k;
    let b = k;
    let c = r * MOTOR_NO_LOAD_CURRENT - BATTERY_VOLTAGE;
    let voltage_limit = (-b + libm::sqrt(b * b - 4.0 * a * c)) / (2.0 * a);
    let current_limit = libm::sqrt((MOTOR_CURRENT_LIMIT - MOTOR_NO_LOAD_CURRENT) * k / k_q);
    voltage_limit.min(current_limit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::medium::Medium;
    use crate::rotor::RotorConstants;

    #[test]
    fn hover_power_in_air_is_that_of_a_4_kg_quadrotor() {
        let c = RotorConstants::for_medium(Medium::Air);
        let omega = RotorConstants::hover_speed(Medium::Air);
        let total = 4.0 * rotor_power(c.k_q, omega);
        // 3.9 kg quadrotors with 15-inch props hover at 350-500 W.
        assert!((350.0..500.0).contains(&total), "{total}");
    }

    #[test]
    fn water_hover_is_cheaper_but_not_free() {
        let air = 4.0
            * rotor_power(
                RotorConstants::for_medium(Medium::Air).k_q,
                RotorConstants::hover_speed(Medium::Air),
            );
        let c = RotorConstants::for_medium(Medium::Water);
        let water = 4.0 * rotor_power(c.k_q, RotorConstants::hover_speed(Medium::Water));
        assert!(
            water > 5.0 && water < air / 5.0,
            "water {water} W, air {air} W"
        );
    }

    #[test]
    fn power_is_zero_at_rest_and_grows_with_speed() {
        let k_q = RotorConstants::for_medium(Medium::Air).k_q;
        assert_eq!(rotor_power(k_q, 0.0), 0.0);
        assert_eq!(rotor_power(k_q, f64::NAN), 0.0);
        let mut last = 0.0;
        for i in 1..60 {
            let p = rotor_power(k_q, i as f64 * 10.0);
            assert!(p > last);
            last = p;
        }
    }

    #[test]
    fn speed_limits_respect_voltage_and_current() {
        for m in Medium::ALL {
            let k_q = RotorConstants::for_medium(m).k_q;
            let w = max_rotor_speed(k_q);
            let op = operating_point(w, k_q * w * w);
            assert!(op.voltage <= BATTERY_VOLTAGE + 1e-6, "{m:?} {op:?}");
            assert!(op.current <= MOTOR_CURRENT_LIMIT + 1e-6, "{m:?} {op:?}");
            assert!(
                (op.voltage - BATTERY_VOLTAGE).abs() < 1e-6
                    || (op.current - MOTOR_CURRENT_LIMIT).abs() < 1e-6
            );
            // Enough margin above hover for control authority.
            assert!(w > 1.4 * RotorConstants::hover_speed(m), "{m:?}: {w}");
        }
    }
}
