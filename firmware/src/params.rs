//! Flight parameters: the vehicle model the controllers use and the tunable gains.
//!
//! The vehicle model is derived once, at start-up, from the `shared` crate (paper Table 1),
//! so the firmware and the simulator cannot disagree on a constant. Gains are tunable at run
//! time (the MAVLink parameter protocol writes them).

use crate::failsafe::FailsafeParams;
use crate::geo::{GeoOrigin, GlobalPosition};
use crate::math::Vec3;
use shared::Medium;
use shared::rotor::RotorConstants;

/// The vehicle as the controllers model it, in `f32`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleModel {
    /// Mass, kg.
    pub mass: f32,
    /// Principal inertia, kg m^2.
    pub inertia: [f32; 3],
    /// Flat-plate drag areas `C_D A`, m^2.
    pub drag_area: [f32; 3],
    /// Gravity, m/s^2 (positive down).
    pub gravity: f32,
    /// Rotor hub positions in the body frame `[x, y]`, m.
    pub rotor_positions: [[f32; 2]; 4],
    /// Yaw reaction sign of each rotor.
    pub rotor_yaw_signs: [f32; 4],
    /// Height of the rotor plane above the centre of mass, m.
    pub rotor_plane_height: f32,
    /// Ratio `K_Q / K_T` = `C_Q R / C_T`, m: the same in both media.
    pub torque_per_thrust: f32,
    /// The hull's medium terms in air and in water (`shared`'s constants as `f32`).
    pub media: [MediumTerms; 2],
}

/// The terms of the medium around the hull that the model IMU and the step observer use on
/// every tick, in `f32`: the Cortex-M4F's FPU is single precision and `f64` is a software
/// routine there (issue 14). Taken once from `shared`'s `f64` constants, one place for each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MediumTerms {
    /// Fluid density, kg/m^3 (`shared::Medium::density`).
    pub density: f32,
    /// Buoyancy factor `b`: the motors carry `b m g` (`shared::Medium::buoyancy_factor`).
    pub buoyancy_factor: f32,
    /// Rotational drag per body axis, N m s/rad (`shared::vehicle::ATTITUDE_DRAG_*`).
    pub attitude_drag: [f32; 3],
}

impl MediumTerms {
    /// The terms of `medium`.
    pub fn of(medium: Medium) -> Self {
        let drag = match medium {
            Medium::Air => shared::vehicle::ATTITUDE_DRAG_AIR,
            Medium::Water => shared::vehicle::ATTITUDE_DRAG_WATER,
        };
        MediumTerms {
            density: medium.density() as f32,
            buoyancy_factor: medium.buoyancy_factor() as f32,
            attitude_drag: drag.map(|d| d as f32),
        }
    }
}

impl VehicleModel {
    /// The AQWUA of paper Table 1.
    pub fn aqwua() -> Self {
        use shared::vehicle as v;
        let air = RotorConstants::for_medium(Medium::Air);
        let mut rotor_positions = [[0.0; 2]; 4];
        let mut rotor_yaw_signs = [0.0; 4];
        for ((pos, sign), rotor) in rotor_positions
            .iter_mut()
            .zip(rotor_yaw_signs.iter_mut())
            .zip(v::ROTORS)
        {
            *pos = [rotor.position[0] as f32, rotor.position[1] as f32];
            *sign = rotor.spin.yaw_sign() as f32;
        }
        VehicleModel {
            mass: v::MASS as f32,
            inertia: v::INERTIA.map(|j| j as f32),
            drag_area: v::DRAG_AREA.map(|a| a as f32),
            gravity: shared::frames::GRAVITY as f32,
            rotor_positions,
            rotor_yaw_signs,
            rotor_plane_height: v::ROTOR_PLANE_HEIGHT as f32,
            torque_per_thrust: (air.k_q / air.k_t) as f32,
            media: Medium::ALL.map(MediumTerms::of),
        }
    }

    /// The medium terms of a hull with `water_fraction` of it submerged: air's and water's
    /// blended linearly, as `shared::Medium`'s blends do, in `f32`.
    pub fn medium_terms(&self, water_fraction: f32) -> MediumTerms {
        let f = water_fraction.clamp(0.0, 1.0);
        let [air, water] = &self.media;
        let blend = |a: f32, w: f32| a + f * (w - a);
        let mut attitude_drag = air.attitude_drag;
        for (d, w) in attitude_drag.iter_mut().zip(water.attitude_drag) {
            *d = blend(*d, w);
        }
        MediumTerms {
            density: blend(air.density, water.density),
            buoyancy_factor: blend(air.buoyancy_factor, water.buoyancy_factor),
            attitude_drag,
        }
    }

    /// Gravity vector in the inertial frame, m/s^2.
    pub fn gravity_vector(&self) -> Vec3 {
        Vec3::new(0.0, 0.0, self.gravity)
    }
}

/// Rotor constants of a (possibly partly submerged) rotor, `f32`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorLimits {
    /// Thrust constant `K_T`, N/(rad/s)^2.
    pub k_t: f32,
    /// Highest rotor speed the motor sustains, rad/s.
    pub max_speed: f32,
}

impl RotorLimits {
    /// Constants for a rotor whose disk is `water_fraction` submerged.
    pub fn for_water_fraction(water_fraction: f32) -> Self {
        let rho = Medium::blended_density(water_fraction as f64);
        let c = RotorConstants::for_density(rho);
        RotorLimits {
            k_t: c.k_t as f32,
            max_speed: shared::motor::max_rotor_speed(c.k_q) as f32,
        }
    }

    /// Largest thrust, N.
    pub fn max_thrust(&self) -> f32 {
        self.k_t * self.max_speed * self.max_speed
    }
}

/// Position controller gains (paper eq. 2 with an integral term):
/// `r'' = x_d'' + K_p (x_d - x) + K_d (x_d' - x') + integral K_i (x_d - x) dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionGains {
    /// Proportional gain per axis, 1/s^2.
    pub kp: [f32; 3],
    /// Derivative gain per axis, 1/s.
    pub kd: [f32; 3],
    /// Integral gain per axis, 1/s^3. The loop `s^3 + K_d s^2 + K_p s + K_i` is stable for
    /// `K_i < K_p K_d` (Routh).
    pub ki: [f32; 3],
    /// Largest |integral| per axis, m/s^2: the largest unmodelled acceleration it may cancel.
    pub integral_limit: f32,
}

/// Attitude controller gains (paper eq. C1): `U = -K_p q_e - K_d w_e`.
///
/// `K_p` is isotropic (`k_p I`): the paper's Lyapunov function
/// `V = 1/2 w^T K_p^-1 J w + (q0 - 1)^2 + |q|^2` has `V' = -w^T K_p^-1 K_d w` only when the
/// gyroscopic term `w^T K_p^-1 (w x J w)` vanishes, which needs `K_p` proportional to the
/// identity. `K_d` stays diagonal, one value per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeGains {
    /// Proportional gain on the quaternion error vector, N m.
    pub kp: f32,
    /// Derivative gain on the body-rate error per axis, N m s/rad.
    pub kd: [f32; 3],
}

/// Gains of one medium.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MediumGains {
    /// Position loop.
    pub position: PositionGains,
    /// Attitude loop.
    pub attitude: AttitudeGains,
    /// Cruise speed `v_c` of the trajectory generator, m/s.
    pub cruise_speed: f32,
    /// Largest trajectory acceleration; shorter edges are flown slower than `v_c`, m/s^2.
    pub max_acceleration: f32,
    /// Largest tilt the position controller may command, rad.
    pub max_tilt: f32,
}

impl MediumGains {
    /// Linear blend `a + f (b - a)` of two gain sets (used across the surface).
    pub fn blend(a: &MediumGains, b: &MediumGains, f: f32) -> MediumGains {
        let f = f.clamp(0.0, 1.0);
        let mix = |x: f32, y: f32| x + f * (y - x);
        let mix3 = |x: [f32; 3], y: [f32; 3]| [mix(x[0], y[0]), mix(x[1], y[1]), mix(x[2], y[2])];
        MediumGains {
            position: PositionGains {
                kp: mix3(a.position.kp, b.position.kp),
                kd: mix3(a.position.kd, b.position.kd),
                ki: mix3(a.position.ki, b.position.ki),
                integral_limit: mix(a.position.integral_limit, b.position.integral_limit),
            },
            attitude: AttitudeGains {
                kp: mix(a.attitude.kp, b.attitude.kp),
                kd: mix3(a.attitude.kd, b.attitude.kd),
            },
            cruise_speed: mix(a.cruise_speed, b.cruise_speed),
            max_acceleration: mix(a.max_acceleration, b.max_acceleration),
            max_tilt: mix(a.max_tilt, b.max_tilt),
        }
    }
}

/// Every tunable value of the flight stack.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightParams {
    /// Gains in air.
    pub air: MediumGains,
    /// Gains in water.
    pub water: MediumGains,
    /// Time constant of the low-pass on the numerically differentiated thrust vector, s.
    pub force_rate_filter: f32,
    /// Largest desired body rate from the thrust-vector derivative, rad/s.
    pub max_body_rate: f32,
    /// Failsafe settings (`crate::failsafe`).
    pub failsafe: FailsafeParams,
    /// Where the local frame's origin is on the earth (`crate::geo`): GLOBAL_POSITION_INT,
    /// HOME_POSITION and global-frame mission items are read against it. Set with
    /// SET_GPS_GLOBAL_ORIGIN or the `ORIGIN_*` parameters, persisted with them.
    pub origin: GlobalPosition,
}

impl Default for FlightParams {
    /// Defaults tuned in closed loop against the simulator (docs/model.md): attitude
    /// `k_p = 20` gives a natural frequency of about 25 rad/s in roll; `K_d` is set well above
    /// critical (about 1.5x) because the 30 ms rotor lag eats phase margin; in water `K_d` is
    /// lowered by the attitude drag `D_w`. Position bandwidth about 1.7 rad/s in air and
    /// 1.4 rad/s in water, critically damped. The integral gain `K_i = 1 /s^3` (well inside
    /// `K_p K_d` = 10.5 in air and 5.6 in water) adds a slow pole: a 10 N buoyancy error under
    /// water (2.6 m/s^2) is back within 0.3 m about 5 s after its onset (docs/model.md,
    /// "Position loop"). Its limit covers that error with margin in water (4 m/s^2) and the
    /// accelerometer biases of the fault model in air (2 m/s^2).
    fn default() -> Self {
        FlightParams {
            air: MediumGains {
                position: PositionGains {
                    kp: [3.0, 3.0, 3.0],
                    kd: [3.5, 3.5, 3.5],
                    ki: [1.0, 1.0, 1.0],
                    integral_limit: 2.0,
                },
                attitude: AttitudeGains {
                    kp: 20.0,
                    kd: [1.3, 1.8, 2.0],
                },
                cruise_speed: 1.0,
                max_acceleration: 3.0,
                max_tilt: 0.6,
            },
            water: MediumGains {
                position: PositionGains {
                    kp: [2.0, 2.0, 2.0],
                    kd: [2.8, 2.8, 2.8],
                    ki: [1.0, 1.0, 1.0],
                    integral_limit: 4.0,
                },
                attitude: AttitudeGains {
                    kp: 20.0,
                    kd: [1.2, 1.7, 1.9],
                },
                cruise_speed: 0.5,
                max_acceleration: 1.0,
                max_tilt: 0.6,
            },
            force_rate_filter: 0.02,
            max_body_rate: 3.0,
            failsafe: FailsafeParams::default(),
            origin: GeoOrigin::DEFAULT.position(),
        }
    }
}

impl FlightParams {
    /// Gains of a medium.
    pub fn gains(&self, medium: Medium) -> &MediumGains {
        match medium {
            Medium::Air => &self.air,
            Medium::Water => &self.water,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_matches_table_1() {
        let m = VehicleModel::aqwua();
        assert_eq!(m.mass, 3.865);
        assert_eq!(m.inertia, [0.0165, 0.0324, 0.0385]);
        assert!((m.torque_per_thrust - 0.00118 * 0.1905 / 0.0103).abs() < 1e-6);
    }

    #[test]
    fn the_f32_medium_terms_are_shared_s_blends_to_f32_rounding() {
        let m = VehicleModel::aqwua();
        for f in [0.0f32, 0.1, 0.25, 0.5, 0.75, 0.999, 1.0, -1.0, 2.0] {
            let terms = m.medium_terms(f);
            let g = f64::from(f);
            let close = |a: f32, b: f64| (f64::from(a) - b).abs() <= 1e-6 * b.abs().max(1.0);
            assert!(close(terms.density, Medium::blended_density(g)), "{f}");
            let b = Medium::blended_buoyancy_factor(g);
            assert!(close(terms.buoyancy_factor, b), "{f}");
            let c = g.clamp(0.0, 1.0);
            let (air, water) = (
                shared::vehicle::ATTITUDE_DRAG_AIR,
                shared::vehicle::ATTITUDE_DRAG_WATER,
            );
            for axis in 0..3 {
                let d = air[axis] + c * (water[axis] - air[axis]);
                assert!(close(terms.attitude_drag[axis], d), "{f} axis {axis}");
            }
        }
        assert_eq!(m.medium_terms(0.0), MediumTerms::of(Medium::Air));
        assert_eq!(m.medium_terms(1.0), MediumTerms::of(Medium::Water));
    }

    #[test]
    fn rotor_limits_leave_authority_above_hover_in_both_media() {
        let m = VehicleModel::aqwua();
        let air = RotorLimits::for_water_fraction(0.0);
        let water = RotorLimits::for_water_fraction(1.0);
        assert!(4.0 * air.max_thrust() > 1.8 * m.mass * m.gravity);
        assert!(4.0 * water.max_thrust() > 1.8 * 0.75 * m.mass * m.gravity);
    }

    #[test]
    fn blend_hits_both_ends() {
        let p = FlightParams::default();
        assert_eq!(MediumGains::blend(&p.air, &p.water, 0.0), p.air);
        assert_eq!(MediumGains::blend(&p.air, &p.water, 1.0), p.water);
    }
}
