//! The buoyancy-step observer (issue 13; docs/model.md "Buoyancy steps").
//!
//! The position loop's integral (`control::position`) learns a constant force the model does
//! not know at the rate `K_i`, so a sudden one (a buoyancy change of 10 N, 2.6 m/s^2 on the
//! 3.86 kg vehicle) first moves the vehicle by about `F / (m K_p)` (0.9 m at the water gains)
//! before it is learnt: in a narrow flooded passage, rock. The accelerometer sees the same
//! force at once. Its reading less the specific force the model predicts from the delivered
//! thrust, the buoyancy and the drag (`imu_model::specific_force`) is the unknown force per unit
//! mass, independent of what the controller commands (the command is in both terms):
//!
//!   `r = R (a_meas - a_model)`, low-passed with `RESIDUAL_TIME_CONSTANT_S`.
//!
//! While the integral holds a force the residual has not seen, `r_z + I_z` stays near zero
//! (the accelerometer bias, 0.05 m/s^2, and the model's error). When it passes
//! [`STEP_THRESHOLD_MPS2`] a step has happened: the vertical integral is set to `-r_z` and
//! follows it for [`FOLLOW_S`] while the low-pass settles, after which the integral learns on
//! as before. The threshold lies far above what nominal flight shows
//! (`StepObserver::peak_unlearnt`, measured over whole missions in docs/model.md), so a mission
//! without a step flies exactly as it did without the observer and the energy tables, flown
//! without steps, stay valid.
//!
//! Vertical only: a buoyancy error is vertical, and the horizontal residual carries the tilt
//! estimate's error times g. Water only: in air a vehicle resting on the floor reads the floor's
//! push as an unknown force, and a buoyancy error needs water.
//!
//! Pure: no IO.

use crate::math::Vec3;

/// Time constant of the residual's low-pass, s: the accelerometer's noise (about 0.015 m/s^2
/// per 1 kHz sample) is averaged down, and a 10 N step crosses the threshold 43 ms after onset.
pub const RESIDUAL_TIME_CONSTANT_S: f32 = 0.05;

/// Vertical force per unit mass the integral has not learnt beyond which a step is declared,
/// m/s^2 (1.5 m/s^2 = 5.8 N on the 3.86 kg vehicle).
pub const STEP_THRESHOLD_MPS2: f32 = 1.5;

/// How long the vertical integral follows the residual after a detected step, s: six time
/// constants of the low-pass, which by then has 99.8 % of the step.
pub const FOLLOW_S: f32 = 6.0 * RESIDUAL_TIME_CONSTANT_S;

/// How long after a reset (arming, a change of medium) the observer only watches, s: the
/// model's rotor speeds start from the firmware's command (zero while disarmed), the rotors'
/// from wherever they were, and the difference dies out with the motor lag (30 ms) and the
/// low-pass (50 ms); after 0.5 s less than 1e-4 of it is left.
pub const SETTLE_S: f32 = 0.5;

/// The observer's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepObserver {
    /// The low-passed residual `r`, inertial, m/s^2.
    residual: Vec3,
    /// Time left of following a detected step, s.
    following: f32,
    /// Time left of watching only after a reset, s.
    settling: f32,
    /// Steps detected since start.
    steps: u32,
    /// Largest `|r_z + I_z|` seen by [`StepObserver::absorb`] while not following, m/s^2.
    peak_unlearnt: f32,
}

impl StepObserver {
    /// An observer with nothing seen, settling.
    pub fn new() -> Self {
        StepObserver {
            settling: SETTLE_S,
            ..Self::default()
        }
    }

    /// Low-passes one residual sample `R (a_meas - a_model)`, m/s^2, `dt` s after the last. A
    /// non-finite sample is ignored.
    pub fn observe(&mut self, residual: &Vec3, dt: f32) {
        if !residual.iter().all(|c| c.is_finite()) || !dt.is_finite() || dt <= 0.0 {
            return;
        }
        let alpha = dt / (RESIDUAL_TIME_CONSTANT_S + dt);
        self.residual += (residual - self.residual) * alpha;
    }

    /// Forgets the residual and any step being followed, and settles again (arming, a change
    /// of medium).
    pub fn reset(&mut self) {
        self.residual = Vec3::zeros();
        self.following = 0.0;
        self.settling = SETTLE_S;
    }

    /// One position-loop update, `dt` s after the last, with the vertical integral `integral_z`
    /// (m/s^2) while the integral may learn: the value the integral must take to absorb a step,
    /// if one is detected or being followed.
    pub fn absorb(&mut self, integral_z: f32, dt: f32) -> Option<f32> {
        let absorbed = -self.residual.z;
        if self.settling > 0.0 {
            self.settling -= dt;
            return None;
        }
        if self.following > 0.0 {
            self.following -= dt;
            return Some(absorbed);
        }
        let unlearnt = (self.residual.z + integral_z).abs();
        if !unlearnt.is_finite() {
            return None;
        }
        if unlearnt > STEP_THRESHOLD_MPS2 {
            self.steps = self.steps.saturating_add(1);
            self.following = FOLLOW_S;
            return Some(absorbed);
        }
        self.peak_unlearnt = self.peak_unlearnt.max(unlearnt);
        None
    }

    /// Stops following a step (the integral may not learn now).
    pub fn pause(&mut self) {
        self.following = 0.0;
    }

    /// The low-passed residual, m/s^2.
    pub fn residual(&self) -> Vec3 {
        self.residual
    }

    /// Steps detected.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Largest `|r_z + I_z|` seen outside a step, m/s^2: nominal flight's distance from the
    /// threshold.
    pub fn peak_unlearnt(&self) -> f32 {
        self.peak_unlearnt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f32 = 1e-3;

    /// An observer past its settling time.
    fn settled() -> StepObserver {
        let mut o = StepObserver::new();
        while o.absorb(0.0, 4e-3).is_none() && o.settling > 0.0 {}
        o
    }

    fn observed(residual_z: f32, seconds: f32) -> StepObserver {
        let mut o = settled();
        for _ in 0..(seconds / DT) as usize {
            o.observe(&Vec3::new(0.0, 0.0, residual_z), DT);
        }
        o
    }

    #[test]
    fn a_learnt_force_is_no_step() {
        // The integral already holds -2.6 m/s^2 against a residual of 2.6 m/s^2.
        let mut o = observed(2.6, 1.0);
        assert_eq!(o.absorb(-2.6, 4e-3), None);
        assert_eq!(o.steps(), 0);
        assert!(o.peak_unlearnt() < 1e-3);
    }

    #[test]
    fn a_10_n_step_is_detected_within_50_ms_and_followed_to_its_full_size() {
        let mut o = settled();
        let mut detected_at = None;
        let mut integral = 0.0;
        for k in 1..=500 {
            o.observe(&Vec3::new(0.0, 0.0, 2.6), DT);
            if k % 4 == 0
                && let Some(i) = o.absorb(integral, 4e-3)
            {
                integral = i;
                detected_at.get_or_insert(k as f32 * DT);
            }
        }
        let at = detected_at.expect("the step is detected");
        // -tau ln(1 - 1.5 / 2.6) = 43 ms, rounded up to the 4 ms position period.
        assert!((0.040..=0.048).contains(&at), "{at}");
        assert_eq!(o.steps(), 1);
        // Followed until the low-pass has the whole step: within 0.5 % of it.
        assert!((integral + 2.6).abs() < 0.013, "{integral}");
        // Then the integral learns on by itself: no further absorption.
        assert_eq!(o.absorb(integral, 4e-3), None);
    }

    #[test]
    fn reset_forgets_and_non_finite_samples_are_ignored() {
        let mut o = observed(2.0, 0.5);
        o.observe(&Vec3::new(f32::NAN, 0.0, 0.0), DT);
        assert!(o.residual().iter().all(|c| c.is_finite()));
        o.reset();
        assert_eq!(o.residual(), Vec3::zeros());
        assert_eq!(o.absorb(0.0, 4e-3), None);
        assert_eq!(o.absorb(f32::NAN, 4e-3), None);
    }

    #[test]
    fn after_a_reset_it_only_watches_for_the_settling_time() {
        let mut o = settled();
        o.reset();
        let mut watched = 0.0;
        for _ in 0..200 {
            o.observe(&Vec3::new(0.0, 0.0, 3.0), 4e-3);
            if o.absorb(0.0, 4e-3).is_some() {
                break;
            }
            watched += 4e-3;
        }
        assert!((watched - SETTLE_S).abs() < 5e-3, "{watched}");
        assert_eq!(o.steps(), 1);
    }

    #[test]
    fn pause_ends_a_follow() {
        let mut o = observed(3.0, 0.5);
        assert!(o.absorb(0.0, 4e-3).is_some());
        o.pause();
        assert_eq!(o.absorb(-3.0, 4e-3), None);
    }
}
