//! The continuous air-water transition zone (design brief section 3).
//!
//! Public simulators switch buoyancy, drag and thrust in one step at the surface. Here a
//! body or a rotor that straddles the surface has a submerged fraction that rises smoothly
//! (C1 smoothstep) from 0 to 1 over its vertical extent, and buoyancy, drag and rotor
//! constants blend with it. The simulator evaluates it on the true state; the firmware on its
//! estimate, so its feed-forward follows the same model.

use crate::vehicle::{BODY_HEIGHT, ROTOR_TRANSITION_HEIGHT};

/// Fraction in [0, 1] of an object of vertical extent `extent` (m) that is below the water
/// surface, when its centre is `depth` metres below the surface (negative above).
pub fn submerged_fraction(depth: f64, extent: f64) -> f64 {
    if !depth.is_finite() {
        return if depth > 0.0 { 1.0 } else { 0.0 };
    }
    let x = (depth / extent + 0.5).clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Submerged fraction of the hull whose centre of mass is `depth` m below the surface.
pub fn body_fraction(depth: f64) -> f64 {
    submerged_fraction(depth, BODY_HEIGHT)
}

/// Submerged fraction of a rotor disk whose hub is `depth` m below the surface.
pub fn rotor_fraction(depth: f64) -> f64 {
    submerged_fraction(depth, ROTOR_TRANSITION_HEIGHT)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fraction_is_monotone_continuous_and_saturates() {
        assert_eq!(body_fraction(-1.0), 0.0);
        assert_eq!(body_fraction(1.0), 1.0);
        assert!((body_fraction(0.0) - 0.5).abs() < 1e-12);
        assert_eq!(body_fraction(f64::INFINITY), 1.0);
        assert_eq!(body_fraction(f64::NAN), 0.0);
        let mut last = 0.0;
        let mut d = -0.2;
        while d < 0.2 {
            let f = body_fraction(d);
            assert!(f >= last && f - last < 0.01, "jump at {d}");
            last = f;
            d += 0.001;
        }
    }
}
