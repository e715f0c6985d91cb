//! Positional controller for air (paper Section II-B) and water (Section II-C).
//!
//! From a trajectory setpoint and the estimated state it computes the desired thrust vector
//! `F^I`, the desired attitude `q_d` (the shortest-arc roll/pitch quaternion taking the body
//! thrust axis onto `F-bar^I`, then the yaw correction) and the desired body rates
//! `w_d = F-bar~ F-bar'` from the numerically differentiated thrust vector (eq. dFi).
//!
//! Beyond the paper's PD law (eq. 2) an integral term `I = integral K_i (x_d - x) dt` is added
//! to the commanded acceleration, so a constant force the model does not know (a buoyancy
//! error, an accelerometer bias seen through the estimate, a weak rotor) is learnt instead of
//! leaving a steady offset `F / (m K_p)`. Anti-windup: each axis of `I` is clamped to
//! `PositionGains::integral_limit`, and while the thrust limits cut the demanded force an axis
//! only integrates in the direction that unwinds it. The flight stack decides when the term may
//! learn at all (`set_integrating`) and when it is forgotten (`reset`, `reset_integral`).

use crate::math::{Quat, Vec3, norm3, rotate, rotate_inverse, shortest_arc, unit3, yaw_quaternion};
use crate::params::{PositionGains, VehicleModel};

/// Where the vehicle should be, from the trajectory generator.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PositionSetpoint {
    /// Desired position, m.
    pub position: Vec3,
    /// Desired velocity, m/s.
    pub velocity: Vec3,
    /// Desired acceleration (feed-forward), m/s^2.
    pub acceleration: Vec3,
    /// Desired yaw, rad (the paper holds 0).
    pub yaw: f32,
}

/// The medium model the controller compensates for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Formulation {
    /// Paper eq. (3): `F^I = m (r'' - g)`.
    Air,
    /// Paper Section II-C: `F^I = m (r'' - b g - F_D^I / m)`.
    Water {
        /// Buoyancy factor `b` (blended across the surface).
        buoyancy_factor: f32,
        /// Fluid density for the drag model, kg/m^3 (blended across the surface).
        density: f32,
    },
}

/// What the attitude loop must track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeTarget {
    /// Desired attitude `q_d`.
    pub attitude: Quat,
    /// Desired body rates `w_d`, rad/s, in the desired body frame.
    pub body_rates: Vec3,
    /// Collective thrust `U_0`, N.
    pub thrust: f32,
    /// The desired thrust vector `F^I`, N (after limits).
    pub force: Vec3,
}

/// Limits applied to the desired thrust vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustLimits {
    /// Largest tilt of `F^I` from the vertical, rad.
    pub max_tilt: f32,
    /// Smallest upward component of `F^I`, N (rotors cannot pull down).
    pub min_lift: f32,
    /// Largest magnitude of `F^I`, N.
    pub max_thrust: f32,
    /// Largest desired body rate, rad/s.
    pub max_body_rate: f32,
}

/// The positional controller with its state: the previous thrust vector for the numerical
/// derivative (paper: "found via numerical differentiation"), low-pass filtered, and the
/// integral term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionController {
    model: VehicleModel,
    previous_force: Option<Vec3>,
    force_rate: Vec3,
    filter_time_constant: f32,
    /// `integral K_i (x_d - x) dt`, m/s^2, added to the commanded acceleration.
    integral: Vec3,
    /// Whether the integral learns on the next updates (it still acts while frozen).
    integrating: bool,
}

/// Body drag in the inertial frame, paper Section II-C:
/// `F_D^B = -1/2 rho C_D A |v^B| .* v^B`, `F_D^I = R F_D^B`.
pub fn drag_force(model: &VehicleModel, attitude: &Quat, velocity: &Vec3, density: f32) -> Vec3 {
    let v_body = rotate_inverse(attitude, velocity);
    let mut f_body = Vec3::zeros();
    for axis in 0..3 {
        f_body[axis] = -0.5 * density * model.drag_area[axis] * v_body[axis].abs() * v_body[axis];
    }
    rotate(attitude, &f_body)
}

impl PositionController {
    /// A controller for `model` whose thrust-vector derivative is low-passed with time
    /// constant `filter_time_constant` s.
    pub fn new(model: VehicleModel, filter_time_constant: f32) -> Self {
        PositionController {
            model,
            previous_force: None,
            force_rate: Vec3::zeros(),
            filter_time_constant,
            integral: Vec3::zeros(),
            integrating: true,
        }
    }

    /// Forgets the derivative history and the integral (on arming).
    pub fn reset(&mut self) {
        self.previous_force = None;
        self.force_rate = Vec3::zeros();
        self.integral = Vec3::zeros();
    }

    /// Forgets the integral alone (a change of medium: what it learnt is no longer true).
    pub fn reset_integral(&mut self) {
        self.integral = Vec3::zeros();
    }

    /// Lets the integral learn (`true`) or holds it at its value (`false`).
    pub fn set_integrating(&mut self, on: bool) {
        self.integrating = on;
    }

    /// Sets the vertical integral to `value` (m/s^2, clamped to the gains' integral limit): a
    /// detected buoyancy step absorbed at once (`control::disturbance`).
    pub fn set_vertical_integral(&mut self, value: f32, gains: &PositionGains) {
        if value.is_finite() {
            let limit = gains.integral_limit;
            self.integral.z = value.clamp(-limit, limit);
        }
    }

    /// The integral term, m/s^2.
    pub fn integral(&self) -> Vec3 {
        self.integral
    }

    /// The desired thrust vector `F^I` before limits (paper eq. 2, 3 and Section II-C).
    pub fn desired_force(
        &self,
        setpoint: &PositionSetpoint,
        position: &Vec3,
        velocity: &Vec3,
        attitude: &Quat,
        gains: &PositionGains,
        formulation: Formulation,
    ) -> Vec3 {
        let mut accel = setpoint.acceleration + self.integral;
        for axis in 0..3 {
            accel[axis] += gains.kp[axis] * (setpoint.position[axis] - position[axis])
                + gains.kd[axis] * (setpoint.velocity[axis] - velocity[axis]);
        }
        let m = self.model.mass;
        let g = self.model.gravity_vector();
        match formulation {
            Formulation::Air => (accel - g) * m,
            Formulation::Water {
                buoyancy_factor,
                density,
            } => {
                let drag = drag_force(&self.model, attitude, velocity, density);
                (accel - g * buoyancy_factor) * m - drag
            }
        }
    }

    /// One position-loop update, `dt` seconds after the previous one.
    ///
    /// Non-finite inputs never reach the output: the estimate is validated upstream, and a
    /// non-finite force falls back to holding the weight level.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        setpoint: &PositionSetpoint,
        position: &Vec3,
        velocity: &Vec3,
        attitude: &Quat,
        gains: &PositionGains,
        formulation: Formulation,
        limits: &ThrustLimits,
        dt: f32,
    ) -> AttitudeTarget {
        let raw = self.desired_force(setpoint, position, velocity, attitude, gains, formulation);
        let hover = match formulation {
            Formulation::Air => self.model.mass * self.model.gravity,
            Formulation::Water {
                buoyancy_factor, ..
            } => buoyancy_factor * self.model.mass * self.model.gravity,
        };
        let force = limit_force(raw, hover, limits);
        if self.integrating && dt > 0.0 {
            self.integrate(&(setpoint.position - position), gains, force != raw, dt);
        }

        // Numerical derivative of F^I, low-pass filtered (first order).
        if let Some(previous) = self.previous_force
            && dt > 0.0
        {
            let rate = (force - previous) / dt;
            let alpha = dt / (self.filter_time_constant + dt);
            self.force_rate += (rate - self.force_rate) * alpha;
        }
        self.previous_force = Some(force);

        // q_d: roll/pitch from F-bar, then the yaw correction (paper Section II-B).
        let f_norm = norm3(&force);
        let f_bar = force / f_norm;
        let thrust_axis = Vec3::new(0.0, 0.0, -1.0);
        let roll_pitch = shortest_arc(&thrust_axis, &f_bar);
        let attitude_d = roll_pitch * yaw_quaternion(setpoint.yaw);

        // w_d = F-bar~ F-bar', F-bar' = F'/|F| - F (F.F') / |F|^3 (eq. dFi), in the desired body frame.
        let f_bar_rate = self.force_rate / f_norm
            - force * (force.dot(&self.force_rate)) / (f_norm * f_norm * f_norm);
        let omega_inertial = f_bar.cross(&f_bar_rate);
        let mut body_rates = rotate_inverse(&attitude_d, &omega_inertial);
        let rate_norm = norm3(&body_rates);
        if !(rate_norm.is_finite()) {
            body_rates = Vec3::zeros();
        } else if rate_norm > limits.max_body_rate {
            body_rates *= limits.max_body_rate / rate_norm;
        }

        // U_0: the part of F^I along the current thrust axis (zero when pointing away).
        let current_axis = rotate(attitude, &thrust_axis);
        let thrust = force.dot(&current_axis).clamp(0.0, limits.max_thrust);
        AttitudeTarget {
            attitude: attitude_d,
            body_rates,
            thrust,
            force,
        }
    }

    /// One step of `I += K_i e dt`, clamped per axis to the integral limit; while `saturated`
    /// (the limits cut the force) an axis only moves towards zero.
    fn integrate(&mut self, error: &Vec3, gains: &PositionGains, saturated: bool, dt: f32) {
        let limit = gains.integral_limit;
        for axis in 0..3 {
            let step = gains.ki[axis] * error[axis] * dt;
            let current = self.integral[axis];
            if !step.is_finite() || (saturated && step * current >= 0.0) {
                continue;
            }
            self.integral[axis] = (current + step).clamp(-limit, limit);
        }
    }
}

/// Applies the thrust limits: at least `min_lift` upward, a tilt of at most `max_tilt`
/// (horizontal part scaled down), a magnitude of at most `max_thrust`. A non-finite force
/// becomes `hover` straight up.
pub fn limit_force(force: Vec3, hover: f32, limits: &ThrustLimits) -> Vec3 {
    if !force.iter().all(|c| c.is_finite()) {
        return Vec3::new(0.0, 0.0, -hover);
    }
    let up = (-force.z).max(limits.min_lift);
    let horizontal = Vec3::new(force.x, force.y, 0.0);
    let max_horizontal = up * libm::tanf(limits.max_tilt);
    let h_norm = norm3(&horizontal);
    let horizontal = if h_norm > max_horizontal {
        horizontal * (max_horizontal / h_norm)
    } else {
        horizontal
    };
    let limited = Vec3::new(horizontal.x, horizontal.y, -up);
    let n = norm3(&limited);
    if n > limits.max_thrust {
        unit3(&limited).map_or(limited, |u| u * limits.max_thrust)
    } else {
        limited
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::tilt_angle;

    fn limits() -> ThrustLimits {
        ThrustLimits {
            max_tilt: 0.6,
            min_lift: 3.0,
            max_thrust: 80.0,
            max_body_rate: 3.0,
        }
    }

    fn gains() -> PositionGains {
        PositionGains {
            kp: [3.0; 3],
            kd: [3.5; 3],
            ki: [1.0; 3],
            integral_limit: 2.0,
        }
    }

    #[test]
    fn hover_demands_the_weight_in_air_and_b_times_weight_in_water() {
        let model = VehicleModel::aqwua();
        let mut c = PositionController::new(model, 0.02);
        let sp = PositionSetpoint::default();
        let q = Quat::identity();
        let z = Vec3::zeros();
        let air = c.update(
            &sp,
            &z,
            &z,
            &q,
            &gains(),
            Formulation::Air,
            &limits(),
            0.004,
        );
        assert!((air.thrust - model.mass * model.gravity).abs() < 1e-4);
        assert!(air.attitude.angle() < 1e-6);
        let water = Formulation::Water {
            buoyancy_factor: 0.75,
            density: 997.0,
        };
        let w = c.update(&sp, &z, &z, &q, &gains(), water, &limits(), 0.004);
        assert!((w.thrust - 0.75 * model.mass * model.gravity).abs() < 1e-4);
    }

    #[test]
    fn lateral_error_tilts_the_thrust_towards_the_target() {
        let model = VehicleModel::aqwua();
        let c = PositionController::new(model, 0.02);
        let sp = PositionSetpoint {
            position: Vec3::new(1.0, 0.0, 0.0),
            ..Default::default()
        };
        let f = c.desired_force(
            &sp,
            &Vec3::zeros(),
            &Vec3::zeros(),
            &Quat::identity(),
            &gains(),
            Formulation::Air,
        );
        assert!(f.x > 0.0 && f.z < 0.0);
        // Tilting the body towards +x: pitch nose down, i.e. the thrust axis leans forward.
        let mut c = c;
        let t = c.update(
            &sp,
            &Vec3::zeros(),
            &Vec3::zeros(),
            &Quat::identity(),
            &gains(),
            Formulation::Air,
            &limits(),
            0.004,
        );
        let axis = rotate(&t.attitude, &Vec3::new(0.0, 0.0, -1.0));
        assert!(axis.x > 0.0);
        assert!((unit3(&t.force).unwrap_or_default() - axis).norm() < 1e-5);
    }

    #[test]
    fn water_formulation_compensates_drag() {
        let model = VehicleModel::aqwua();
        let c = PositionController::new(model, 0.02);
        let v = Vec3::new(1.0, 0.0, 0.0);
        let sp = PositionSetpoint {
            velocity: v,
            ..Default::default()
        };
        let water = Formulation::Water {
            buoyancy_factor: 0.75,
            density: 997.0,
        };
        let f = c.desired_force(&sp, &Vec3::zeros(), &v, &Quat::identity(), &gains(), water);
        // Drag 1/2 rho f1 v^2 = 4.985 N backwards: the thrust must push forwards by as much.
        assert!((f.x - 0.5 * 997.0 * 0.01).abs() < 1e-3, "{f:?}");
    }

    #[test]
    fn limits_bound_tilt_and_lift_and_reject_nan() {
        let l = limits();
        let f = limit_force(Vec3::new(100.0, 0.0, 5.0), 37.9, &l);
        assert!(-f.z >= l.min_lift - 1e-6);
        let tilt = libm::atanf(libm::hypotf(f.x, f.y) / -f.z);
        assert!(tilt <= l.max_tilt + 1e-5);
        assert!(norm3(&f) <= l.max_thrust + 1e-4);
        assert_eq!(
            limit_force(Vec3::new(f32::NAN, 0.0, 0.0), 37.9, &l),
            Vec3::new(0.0, 0.0, -37.9)
        );
    }

    #[test]
    fn body_rates_follow_a_turning_thrust_vector() {
        let model = VehicleModel::aqwua();
        let mut c = PositionController::new(model, 0.001);
        let dt = 0.004;
        let mut last = None;
        for step in 0..200 {
            // Desired acceleration rotating about the vertical: F-bar precesses; w_d must be finite and bounded.
            let t = step as f32 * dt;
            let sp = PositionSetpoint {
                acceleration: Vec3::new(libm::cosf(t), libm::sinf(t), 0.0),
                ..Default::default()
            };
            let out = c.update(
                &sp,
                &Vec3::zeros(),
                &Vec3::zeros(),
                &Quat::identity(),
                &gains(),
                Formulation::Air,
                &limits(),
                dt,
            );
            assert!(out.body_rates.iter().all(|r| r.is_finite()));
            assert!(norm3(&out.body_rates) <= 3.0 + 1e-4);
            assert!(tilt_angle(&out.attitude) < 0.2);
            last = Some(out);
        }
        // A slowly precessing 1 m/s^2 tilt gives a small but non-zero rate.
        let r = last.map(|o| norm3(&o.body_rates)).unwrap_or(0.0);
        assert!(r > 0.01 && r < 0.5, "{r}");
    }

    /// A point mass under the controller's force plus an unknown constant force `push` (N),
    /// flown for `seconds` at 250 Hz from rest at the origin towards a hold at the origin;
    /// returns the final position and the controller.
    fn hold_under(
        push: Vec3,
        gains: &PositionGains,
        limits: &ThrustLimits,
        seconds: f32,
    ) -> (Vec3, PositionController) {
        let model = VehicleModel::aqwua();
        let mut c = PositionController::new(model, 0.02);
        let dt = 0.004;
        let (mut x, mut v) = (Vec3::zeros(), Vec3::zeros());
        let sp = PositionSetpoint::default();
        for _ in 0..(seconds / dt) as usize {
            let t = c.update(
                &sp,
                &x,
                &v,
                &Quat::identity(),
                gains,
                Formulation::Air,
                limits,
                dt,
            );
            let a = (t.force + push) / model.mass + model.gravity_vector();
            v += a * dt;
            x += v * dt;
        }
        (x, c)
    }

    #[test]
    fn the_integral_learns_a_constant_push_the_pd_law_leaves_as_an_offset() {
        let push = Vec3::new(2.0, -1.0, 3.0);
        let m = VehicleModel::aqwua().mass;
        let pd = PositionGains {
            ki: [0.0; 3],
            ..gains()
        };
        let (offset, _) = hold_under(push, &pd, &limits(), 20.0);
        // PD alone: the steady offset push / (m K_p).
        for axis in 0..3 {
            let expected = push[axis] / (m * 3.0);
            assert!((offset[axis] - expected).abs() < 1e-3, "{offset:?}");
        }
        let (x, c) = hold_under(push, &gains(), &limits(), 20.0);
        assert!(norm3(&x) < 0.01, "{x:?}");
        // The integral is the push as an acceleration, with the opposite sign.
        assert!(
            norm3(&(c.integral() + push / m)) < 0.01,
            "{:?}",
            c.integral()
        );
    }

    #[test]
    fn the_integral_is_clamped_frozen_and_reset() {
        let push = Vec3::new(15.0, 0.0, 0.0);
        let (x, mut c) = hold_under(push, &gains(), &limits(), 20.0);
        // 15 N (3.9 m/s^2) is more than the 2 m/s^2 limit cancels: clamped, and the rest
        // is the PD law's offset.
        assert!((c.integral().x + 2.0).abs() < 1e-6, "{:?}", c.integral());
        let m = VehicleModel::aqwua().mass;
        assert!((x.x - (15.0 / m - 2.0) / 3.0).abs() < 1e-3, "{x:?}");
        c.reset_integral();
        assert_eq!(c.integral(), Vec3::zeros());
        c.set_integrating(false);
        // One update 1 m off the hold on every axis, at rest, level.
        let off = |c: &mut PositionController| {
            let away = Vec3::new(1.0, 1.0, 1.0);
            let (sp, z, q) = (PositionSetpoint::default(), Vec3::zeros(), Quat::identity());
            c.update(
                &sp,
                &away,
                &z,
                &q,
                &gains(),
                Formulation::Air,
                &limits(),
                0.004,
            );
        };
        for _ in 0..100 {
            off(&mut c);
        }
        assert_eq!(c.integral(), Vec3::zeros());
        c.set_integrating(true);
        off(&mut c);
        assert!(c.integral().x < 0.0);
        c.reset();
        assert_eq!(c.integral(), Vec3::zeros());
    }

    #[test]
    fn the_integral_does_not_wind_up_while_the_thrust_is_limited() {
        // Far off target with the force cut by the tilt limit: the integral may not grow.
        let model = VehicleModel::aqwua();
        let mut c = PositionController::new(model, 0.02);
        let sp = PositionSetpoint {
            position: Vec3::new(50.0, 0.0, 0.0),
            ..Default::default()
        };
        let z = Vec3::zeros();
        for _ in 0..1000 {
            let t = c.update(
                &sp,
                &z,
                &z,
                &Quat::identity(),
                &gains(),
                Formulation::Air,
                &limits(),
                0.004,
            );
            assert!(tilt_angle(&t.attitude) <= 0.6 + 1e-4);
        }
        assert_eq!(c.integral(), Vec3::zeros());
    }
}
