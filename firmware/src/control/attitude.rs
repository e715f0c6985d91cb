//! Quaternion attitude controller for air and water (paper Section II-D).
//!
//! `q_e = q_d* (x) q_m`, `U_123 = -K_p q_e - K_d w_e`. The error quaternion is taken with a
//! non-negative scalar part (the shorter of the two equivalent rotations), which keeps the
//! paper's Lyapunov function `V = 1/2 w_e^T K_p^-1 J w_e + (q0e - 1)^2 + |q_e|^2` continuous
//! and non-increasing.

use crate::math::{Quat, Vec3, rotate, rotate_inverse};
use crate::params::AttitudeGains;

/// Attitude error `q_e = q_d* (x) q_m` with `q0e >= 0`.
pub fn attitude_error(desired: &Quat, measured: &Quat) -> Quat {
    let e = desired.inverse() * measured;
    if e.w < 0.0 {
        Quat::new_unchecked(-e.into_inner())
    } else {
        e
    }
}

/// Body-rate error: the measured rates minus the desired rates expressed in the measured
/// body frame.
pub fn rate_error(error: &Quat, desired_rates: &Vec3, measured_rates: &Vec3) -> Vec3 {
    // w_d lives in the desired body frame; q_e maps measured-body vectors into it.
    measured_rates - rotate_inverse(error, desired_rates)
}

/// The paper's control law (eq. C1): body moments `U_1, U_2, U_3`, N m.
pub fn control_moments(error: &Quat, rate_error: &Vec3, gains: &AttitudeGains) -> Vec3 {
    let q = error.vector();
    let mut u = Vec3::zeros();
    for axis in 0..3 {
        u[axis] = -gains.kp * q[axis] - gains.kd[axis] * rate_error[axis];
    }
    u
}

/// One attitude-loop update: moments that drive `measured` to `desired`.
///
/// A non-finite input gives zero moments rather than propagating NaN into the mixer.
pub fn attitude_control(
    desired: &Quat,
    desired_rates: &Vec3,
    measured: &Quat,
    measured_rates: &Vec3,
    gains: &AttitudeGains,
) -> Vec3 {
    let e = attitude_error(desired, measured);
    let w_e = rate_error(&e, desired_rates, measured_rates);
    let u = control_moments(&e, &w_e, gains);
    if u.iter().all(|c| c.is_finite()) {
        u
    } else {
        Vec3::zeros()
    }
}

/// The paper's Lyapunov function for the error state (Section II-D).
pub fn lyapunov(error: &Quat, rate_error: &Vec3, gains: &AttitudeGains, inertia: &[f32; 3]) -> f32 {
    let mut kinetic = 0.0;
    for axis in 0..3 {
        kinetic += 0.5 * rate_error[axis] * rate_error[axis] * inertia[axis] / gains.kp;
    }
    let e = if error.w < 0.0 {
        -error.into_inner()
    } else {
        error.into_inner()
    };
    kinetic + (e.w - 1.0) * (e.w - 1.0) + e.i * e.i + e.j * e.j + e.k * e.k
}

/// The inertial direction of the body thrust axis for attitude `q` (for telemetry/tests).
pub fn thrust_direction(q: &Quat) -> Vec3 {
    rotate(q, &Vec3::new(0.0, 0.0, -1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::quat_from_wxyz;
    use rand::{RngExt, SeedableRng};

    const J: [f32; 3] = [0.0165, 0.0324, 0.0385];

    fn gains() -> AttitudeGains {
        AttitudeGains {
            kp: 20.0,
            kd: [0.65, 0.9, 1.0],
        }
    }

    /// Rigid-body attitude dynamics J w' = U - w x J w, q' = 1/2 q (x) [0, w], RK4 in f64.
    fn rk4_step(q: &mut [f64; 4], w: &mut [f64; 3], u: [f64; 3], dt: f64) {
        fn deriv(q: &[f64; 4], w: &[f64; 3], u: &[f64; 3]) -> ([f64; 4], [f64; 3]) {
            let j = [J[0] as f64, J[1] as f64, J[2] as f64];
            let jw = [j[0] * w[0], j[1] * w[1], j[2] * w[2]];
            let wxjw = [
                w[1] * jw[2] - w[2] * jw[1],
                w[2] * jw[0] - w[0] * jw[2],
                w[0] * jw[1] - w[1] * jw[0],
            ];
            let dw = [
                (u[0] - wxjw[0]) / j[0],
                (u[1] - wxjw[1]) / j[1],
                (u[2] - wxjw[2]) / j[2],
            ];
            let (q0, q1, q2, q3) = (q[0], q[1], q[2], q[3]);
            let dq = [
                -0.5 * (q1 * w[0] + q2 * w[1] + q3 * w[2]),
                0.5 * (q0 * w[0] + q2 * w[2] - q3 * w[1]),
                0.5 * (q0 * w[1] + q3 * w[0] - q1 * w[2]),
                0.5 * (q0 * w[2] + q1 * w[1] - q2 * w[0]),
            ];
            (dq, dw)
        }
        let add = |q: &[f64; 4], w: &[f64; 3], dq: &[f64; 4], dw: &[f64; 3], s: f64| {
            let mut q2 = *q;
            let mut w2 = *w;
            for i in 0..4 {
                q2[i] += s * dq[i];
            }
            for i in 0..3 {
                w2[i] += s * dw[i];
            }
            (q2, w2)
        };
        let (k1q, k1w) = deriv(q, w, &u);
        let (q2, w2) = add(q, w, &k1q, &k1w, dt / 2.0);
        let (k2q, k2w) = deriv(&q2, &w2, &u);
        let (q3, w3) = add(q, w, &k2q, &k2w, dt / 2.0);
        let (k3q, k3w) = deriv(&q3, &w3, &u);
        let (q4, w4) = add(q, w, &k3q, &k3w, dt);
        let (k4q, k4w) = deriv(&q4, &w4, &u);
        for i in 0..4 {
            q[i] += dt / 6.0 * (k1q[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + k4q[i]);
        }
        for i in 0..3 {
            w[i] += dt / 6.0 * (k1w[i] + 2.0 * k2w[i] + 2.0 * k3w[i] + k4w[i]);
        }
        let n = (q.iter().map(|c| c * c).sum::<f64>()).sqrt();
        for c in q.iter_mut() {
            *c /= n;
        }
    }

    #[test]
    fn error_is_identity_when_attitudes_agree_and_short_way_round() {
        let q = quat_from_wxyz(0.7, 0.1, 0.5, -0.2);
        let e = attitude_error(&q, &q);
        assert!((e.w - 1.0).abs() < 1e-6);
        let flipped = Quat::new_unchecked(-q.into_inner());
        assert!(attitude_error(&q, &flipped).w > 0.99);
    }

    #[test]
    fn moments_oppose_the_error() {
        // Measured attitude rolled right of desired: the moment rolls left.
        let rolled = quat_from_wxyz(libm::cosf(0.1), libm::sinf(0.1), 0.0, 0.0);
        let u = attitude_control(
            &Quat::identity(),
            &Vec3::zeros(),
            &rolled,
            &Vec3::zeros(),
            &gains(),
        );
        assert!(u.x < 0.0 && u.y.abs() < 1e-6 && u.z.abs() < 1e-6);
        let nan = attitude_control(
            &Quat::identity(),
            &Vec3::new(f32::NAN, 0.0, 0.0),
            &rolled,
            &Vec3::zeros(),
            &gains(),
        );
        assert_eq!(nan, Vec3::zeros());
    }

    /// Paper Section II-D: from random initial errors V never increases and q_e -> identity.
    #[test]
    fn lyapunov_function_never_increases_and_error_vanishes() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let dt = 1e-4;
        for case in 0..40 {
            let mut q = [
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0f64),
            ];
            let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
            q.iter_mut().for_each(|c| *c /= n);
            let mut w = [
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0f64),
            ];
            let desired = Quat::identity();
            let mut last_v = f32::INFINITY;
            for _ in 0..40_000 {
                let qm = quat_from_wxyz(q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32);
                let wm = Vec3::new(w[0] as f32, w[1] as f32, w[2] as f32);
                let e = attitude_error(&desired, &qm);
                let v = lyapunov(&e, &wm, &gains(), &J);
                assert!(
                    v <= last_v + 2e-5,
                    "case {case}: V rose from {last_v} to {v}"
                );
                last_v = v;
                let u = attitude_control(&desired, &Vec3::zeros(), &qm, &wm, &gains());
                rk4_step(&mut q, &mut w, [u.x as f64, u.y as f64, u.z as f64], dt);
            }
            let qm = quat_from_wxyz(q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32);
            let e = attitude_error(&desired, &qm);
            assert!(e.w > 0.9999, "case {case}: q_e = {e:?}");
        }
    }
}
