//! The AQWUA vehicle: paper Table 1 and the X-configuration geometry (paper Section II).

/// Vehicle mass, kg (Table 1).
pub const MASS: f64 = 3.865;
/// Principal moments of inertia `diag(J_xx, J_yy, J_zz)`, kg m^2 (Table 1).
pub const INERTIA: [f64; 3] = [0.0165, 0.0324, 0.0385];
/// Arm length, centre of mass to rotor axis, m (Table 1, L = 200 mm).
pub const ARM_LENGTH: f64 = 0.200;
/// Rotor radius, m (Table 1, R = 190.5 mm: a 15-inch propeller).
pub const ROTOR_RADIUS: f64 = 0.1905;
/// Rotor thrust coefficient `C_T` (Table 1).
pub const THRUST_COEFFICIENT: f64 = 0.0103;
/// Rotor torque coefficient `C_Q` (Table 1).
pub const TORQUE_COEFFICIENT: f64 = 0.00118;
/// Body flat-plate drag areas `C_D A = diag(f1, f2, f3)`, m^2 (Table 1).
pub const DRAG_AREA: [f64; 3] = [0.01, 0.01, 0.03];

/// Linear attitude drag `D_w` in air, N m s/rad (paper Section II-D gives no value).
///
/// Chosen: the water value below scaled by the density ratio 1.225 / 997, i.e. negligible,
/// as the paper neglects drag in air.
pub const ATTITUDE_DRAG_AIR: [f64; 3] = [1.5e-4, 1.5e-4, 0.5e-4];
/// Linear attitude drag `D_w` in water, N m s/rad (chosen; see docs/model.md).
///
/// Derivation: the body's flat-plate areas at the arm radius r = L see a speed `w r`, giving a
/// quadratic damping torque `0.5 rho f r^3 |w| w`; linearised at |w| = 1 rad/s with the
/// vertical area f3 = 0.03 m^2 for roll and pitch and the side area f1 = 0.01 m^2 for yaw:
/// 0.5 * 997 * 0.03 * 0.2^3 = 0.12 and 0.5 * 997 * 0.01 * 0.2^3 = 0.04.
pub const ATTITUDE_DRAG_WATER: [f64; 3] = [0.12, 0.12, 0.04];

/// Time constant of a rotor's speed response to its command (motor, ESC and propeller), s.
/// Chosen: 30 ms. Measured step responses of 12-15 inch propellers on 5212-class motors under
/// a closed-loop ESC lie between 20 and 50 ms; 30 ms sits in the middle.
pub const MOTOR_TIME_CONSTANT: f64 = 0.030;

/// Height of the rotor plane above the centre of mass, m (body -z). Chosen: 4 cm, typical
/// of a quadrotor whose battery hangs below the arms. It makes the rotors leave the water
/// after the body's centre, as on the real vehicle.
pub const ROTOR_PLANE_HEIGHT: f64 = 0.04;
/// Vertical extent of the body used for its submerged fraction, m (chosen, a 15 cm hull).
pub const BODY_HEIGHT: f64 = 0.15;
/// Vertical extent over which a rotor goes from dry to wet, m (chosen: about a blade chord
/// plus the surface's disturbance, 3 cm).
pub const ROTOR_TRANSITION_HEIGHT: f64 = 0.03;

/// Sense of rotation of a rotor seen from above (looking along +h).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spin {
    /// Counter-clockwise seen from above: the reaction torque on the body yaws it clockwise
    /// (+z in FRD).
    CounterClockwise,
    /// Clockwise seen from above: reaction torque yaws the body counter-clockwise (-z).
    Clockwise,
}

impl Spin {
    /// Sign of the reaction (drag) torque the rotor puts on the body about body z.
    pub fn yaw_sign(self) -> f64 {
        match self {
            Spin::CounterClockwise => 1.0,
            Spin::Clockwise => -1.0,
        }
    }
}

/// One rotor of the X configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotor {
    /// Rotor hub position in the body frame (x forward, y right), m.
    pub position: [f64; 2],
    /// Sense of rotation.
    pub spin: Spin,
}

const D: f64 = ARM_LENGTH * core::f64::consts::FRAC_1_SQRT_2;

/// The four rotors in PX4's quad-X order: 1 front-right (CCW), 2 rear-left (CCW),
/// 3 front-left (CW), 4 rear-right (CW). The mixer and the physics both use this table.
pub const ROTORS: [Rotor; 4] = [
    Rotor {
        position: [D, D],
        spin: Spin::CounterClockwise,
    },
    Rotor {
        position: [-D, -D],
        spin: Spin::CounterClockwise,
    },
    Rotor {
        position: [D, -D],
        spin: Spin::Clockwise,
    },
    Rotor {
        position: [-D, D],
        spin: Spin::Clockwise,
    },
];

/// Weight of the vehicle, N.
pub fn weight() -> f64 {
    MASS * crate::frames::GRAVITY
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotors_sit_on_the_arm_circle_and_cancel_yaw_in_pairs() {
        let mut yaw = 0.0;
        for r in ROTORS {
            let radius = libm::hypot(r.position[0], r.position[1]);
            assert!((radius - ARM_LENGTH).abs() < 1e-12);
            yaw += r.spin.yaw_sign();
        }
        assert_eq!(yaw, 0.0);
    }
}
