//! Frames and units (paper Section II, Fig. 2b; design brief section 2).
//!
//! * Inertial frame `I`: x and y horizontal, h (third axis) positive **down**. This matches
//!   MAVLink's `LOCAL_POSITION_NED` with x = north, y = east, h = down.
//! * Body frame `B`: forward, right, down (FRD). Rotor thrust acts along `-z_B`.
//! * Quaternions: Hamilton product, scalar first, rotating body vectors into the inertial
//!   frame: `v_I = q (x) v_B (x) q*`. Attitude error `q_e = q_d* (x) q_m`.

/// Standard gravity, m/s^2, pointing along +h (down). Paper Section II-B: `g^I = [0 0 9.81]`.
pub const GRAVITY: f64 = 9.81;

/// Gravity vector in the inertial frame, m/s^2.
pub const GRAVITY_VECTOR: [f64; 3] = [0.0, 0.0, GRAVITY];

/// Unit thrust direction in the body frame (paper: `T-bar^B = [0 0 -1]`).
pub const THRUST_AXIS_BODY: [f64; 3] = [0.0, 0.0, -1.0];

/// Converts rotor speed from rad/s to revolutions per minute.
pub fn rad_s_to_rpm(omega: f64) -> f64 {
    omega * 60.0 / (2.0 * core::f64::consts::PI)
}

/// Converts rotor speed from revolutions per minute to rad/s.
pub fn rpm_to_rad_s(rpm: f64) -> f64 {
    rpm * 2.0 * core::f64::consts::PI / 60.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpm_round_trip() {
        let omega = 426.0;
        assert!((rpm_to_rad_s(rad_s_to_rpm(omega)) - omega).abs() < 1e-9);
        assert!((rad_s_to_rpm(2.0 * core::f64::consts::PI) - 60.0).abs() < 1e-9);
    }
}
