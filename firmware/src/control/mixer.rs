//! X-configuration mixer: control vector `U = [U0, U1, U2, U3]` to rotor speeds (paper
//! Section II-E).
//!
//! The allocation in thrust space is medium-independent: `U0 = sum T_i`, `U1 = sum -y_i T_i`,
//! `U2 = sum x_i T_i`, `U3 = sum s_i (K_Q/K_T) T_i`, and `K_Q/K_T = C_Q R / C_T` in both media.
//! Its rows are orthogonal, so the inverse is the transpose scaled by the row norms. Only the
//! last step, `Omega_i = sqrt(T_i / K_T,i)`, uses each rotor's (blended) medium.
//!
//! Saturation follows PX4's priority: roll and pitch first (scaled down only if they alone
//! exceed the thrust range), then the collective is shifted, and yaw gets whatever margin is
//! left. The output is always finite and within `[0, max_speed]`.

use crate::params::{RotorLimits, VehicleModel};

/// How much of the demand the mixer could honour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MixerOutput {
    /// Rotor speeds, rad/s.
    pub rotor_speed: [f32; 4],
    /// Rotor thrusts, N.
    pub rotor_thrust: [f32; 4],
    /// Fraction of the roll/pitch demand kept (1 when not saturated).
    pub roll_pitch_scale: f32,
    /// Fraction of the yaw demand kept (1 when not saturated).
    pub yaw_scale: f32,
    /// True when some input was not finite and was replaced by zero.
    pub rejected_input: bool,
}

/// The allocation of one airframe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mixer {
    /// Rows of the allocation matrix: collective, roll, pitch, yaw; one column per rotor.
    rows: [[f32; 4]; 4],
    /// Squared norm of each row.
    row_norms: [f32; 4],
}

impl Mixer {
    /// The mixer of `model`'s rotor geometry.
    pub fn new(model: &VehicleModel) -> Self {
        let mut rows = [[0.0f32; 4]; 4];
        for (i, (pos, sign)) in model
            .rotor_positions
            .iter()
            .zip(model.rotor_yaw_signs)
            .enumerate()
        {
            rows[0][i] = 1.0;
            rows[1][i] = -pos[1];
            rows[2][i] = pos[0];
            rows[3][i] = sign * model.torque_per_thrust;
        }
        let mut row_norms = [0.0f32; 4];
        for (norm, row) in row_norms.iter_mut().zip(rows.iter()) {
            *norm = row.iter().map(|c| c * c).sum();
        }
        Mixer { rows, row_norms }
    }

    /// Forward map: rotor thrusts to `U = [U0, U1, U2, U3]`.
    pub fn control_from_thrusts(&self, thrusts: &[f32; 4]) -> [f32; 4] {
        let mut u = [0.0f32; 4];
        for (out, row) in u.iter_mut().zip(self.rows.iter()) {
            *out = row.iter().zip(thrusts).map(|(a, t)| a * t).sum();
        }
        u
    }

    /// Thrust of each rotor contributed by control component `k` of value `value`.
    fn column_share(&self, k: usize, value: f32) -> [f32; 4] {
        let mut t = [0.0f32; 4];
        if let (Some(row), Some(norm)) = (self.rows.get(k), self.row_norms.get(k)) {
            for (ti, a) in t.iter_mut().zip(row) {
                *ti = a * value / norm;
            }
        }
        t
    }

    /// Allocates `u` to rotor speeds with each rotor's limits.
    pub fn mix(&self, u: [f32; 4], rotors: &[RotorLimits; 4]) -> MixerOutput {
        let rejected_input = !u.iter().all(|c| c.is_finite());
        let u = u.map(|c| if c.is_finite() { c } else { 0.0 });
        let mut t_max = [0.0f32; 4];
        for (m, r) in t_max.iter_mut().zip(rotors) {
            *m = r.max_thrust().max(0.0);
        }
        let range = t_max.iter().copied().fold(f32::INFINITY, f32::min);

        let collective = self.column_share(0, u[0].max(0.0));
        let roll = self.column_share(1, u[1]);
        let pitch = self.column_share(2, u[2]);
        let yaw = self.column_share(3, u[3]);

        let mut rp = [0.0f32; 4];
        let mut exact = [0.0f32; 4];
        for i in 0..4 {
            rp[i] = roll[i] + pitch[i];
            exact[i] = collective[i] + rp[i] + yaw[i];
        }
        if (0..4).all(|i| exact[i] >= 0.0 && exact[i] <= t_max[i]) {
            return Self::to_speeds(exact, rotors, 1.0, 1.0, rejected_input);
        }
        // Roll and pitch: scale down only if their spread alone exceeds the thrust range.
        let spread = max4(&rp) - min4(&rp);
        let roll_pitch_scale = if spread > range && spread > 0.0 {
            range / spread
        } else {
            1.0
        };
        let mut t = [0.0f32; 4];
        for i in 0..4 {
            t[i] = collective[i] + roll_pitch_scale * rp[i];
        }
        // Shift the collective into range, keeping the moments.
        let low = (0..4).map(|i| t[i]).fold(f32::INFINITY, f32::min);
        if low < 0.0 {
            t.iter_mut().for_each(|ti| *ti -= low);
        }
        let over = (0..4)
            .map(|i| t[i] - t_max[i])
            .fold(f32::NEG_INFINITY, f32::max);
        if over > 0.0 {
            t.iter_mut().for_each(|ti| *ti -= over);
            let low = t.iter().copied().fold(f32::INFINITY, f32::min);
            if low < 0.0 {
                t.iter_mut().for_each(|ti| *ti -= low);
            }
        }
        // Yaw: the largest share in [0, 1] that keeps every rotor in range.
        let mut yaw_scale = 1.0f32;
        for i in 0..4 {
            let y = yaw[i];
            if y > 0.0 {
                yaw_scale = yaw_scale.min(((t_max[i] - t[i]) / y).max(0.0));
            } else if y < 0.0 {
                yaw_scale = yaw_scale.min((t[i] / -y).max(0.0));
            }
        }
        for i in 0..4 {
            t[i] = (t[i] + yaw_scale * yaw[i]).clamp(0.0, t_max[i]);
        }
        Self::to_speeds(t, rotors, roll_pitch_scale, yaw_scale, rejected_input)
    }

    /// `Omega_i = sqrt(T_i / K_T,i)`, clamped to the rotor's range.
    fn to_speeds(
        thrust: [f32; 4],
        rotors: &[RotorLimits; 4],
        roll_pitch_scale: f32,
        yaw_scale: f32,
        rejected_input: bool,
    ) -> MixerOutput {
        let mut rotor_speed = [0.0f32; 4];
        for ((speed, t), r) in rotor_speed.iter_mut().zip(thrust).zip(rotors) {
            let s = if r.k_t > 0.0 {
                libm::sqrtf(t.max(0.0) / r.k_t)
            } else {
                0.0
            };
            *speed = if s.is_finite() {
                s.clamp(0.0, r.max_speed)
            } else {
                0.0
            };
        }
        MixerOutput {
            rotor_speed,
            rotor_thrust: thrust,
            roll_pitch_scale,
            yaw_scale,
            rejected_input,
        }
    }
}

fn max4(v: &[f32; 4]) -> f32 {
    v.iter().copied().fold(f32::NEG_INFINITY, f32::max)
}

fn min4(v: &[f32; 4]) -> f32 {
    v.iter().copied().fold(f32::INFINITY, f32::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn setup(fraction: f32) -> (Mixer, [RotorLimits; 4]) {
        let m = VehicleModel::aqwua();
        (
            Mixer::new(&m),
            [RotorLimits::for_water_fraction(fraction); 4],
        )
    }

    #[test]
    fn hover_gives_equal_rotor_speeds_of_the_medium() {
        for (fraction, b) in [(0.0f32, 1.0f32), (1.0, 0.75)] {
            let (mixer, rotors) = setup(fraction);
            let m = VehicleModel::aqwua();
            let out = mixer.mix([b * m.mass * m.gravity, 0.0, 0.0, 0.0], &rotors);
            let expected = shared::rotor::RotorConstants::hover_speed(if fraction > 0.5 {
                shared::Medium::Water
            } else {
                shared::Medium::Air
            }) as f32;
            for s in out.rotor_speed {
                assert!((s - expected).abs() / expected < 1e-5, "{s} vs {expected}");
            }
        }
    }

    #[test]
    fn roll_moment_raises_the_left_rotors() {
        let (mixer, rotors) = setup(0.0);
        let out = mixer.mix([38.0, 1.0, 0.0, 0.0], &rotors);
        // Rotors 2 (rear-left) and 3 (front-left) have y < 0 and push more for +roll (right side down).
        assert!(
            out.rotor_thrust[1] > out.rotor_thrust[0] && out.rotor_thrust[2] > out.rotor_thrust[3]
        );
    }

    proptest! {
        /// Within the feasible set the mixer is exact: thrusts -> U -> thrusts round trip.
        #[test]
        fn allocation_round_trip(t in proptest::array::uniform4(0.5f32..20.0), fraction in 0.0f32..1.0) {
            let (mixer, rotors) = setup(fraction);
            let t_max = rotors[0].max_thrust();
            prop_assume!(t.iter().all(|&x| x < t_max));
            let u = mixer.control_from_thrusts(&t);
            let out = mixer.mix(u, &rotors);
            for i in 0..4 {
                prop_assert!((out.rotor_thrust[i] - t[i]).abs() < 1e-3 * (1.0 + t[i]), "{:?} vs {:?}", out.rotor_thrust, t);
            }
            prop_assert_eq!(out.yaw_scale, 1.0);
            prop_assert_eq!(out.roll_pitch_scale, 1.0);
        }

        /// Any demand, however wild, gives finite in-range speeds; yaw is given up first.
        #[test]
        fn saturated_demands_stay_finite_and_in_range(
            u in proptest::array::uniform4(prop_oneof![-1e4f32..1e4, Just(f32::NAN), Just(f32::INFINITY)]),
            fraction in 0.0f32..1.0,
        ) {
            let (mixer, rotors) = setup(fraction);
            let out = mixer.mix(u, &rotors);
            for (s, r) in out.rotor_speed.iter().zip(&rotors) {
                prop_assert!(s.is_finite() && *s >= 0.0 && *s <= r.max_speed);
            }
            prop_assert!(out.yaw_scale <= 1.0 && out.roll_pitch_scale <= 1.0);
            if out.roll_pitch_scale < 1.0 {
                prop_assert!(out.yaw_scale <= 1e-6 || u[3] == 0.0 || !u[3].is_finite());
            }
        }
    }

    #[test]
    fn yaw_is_dropped_before_roll() {
        let (mixer, rotors) = setup(0.0);
        let t_max = rotors[0].max_thrust();
        // Near full thrust with a large roll and yaw demand.
        let out = mixer.mix([3.5 * t_max, 3.0, 0.0, 3.0], &rotors);
        let u = mixer.control_from_thrusts(&out.rotor_thrust);
        assert!((u[1] - 3.0).abs() < 1e-2, "roll kept: {u:?}");
        assert!(out.yaw_scale < 1.0);
    }
}
