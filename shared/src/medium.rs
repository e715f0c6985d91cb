//! The two media the AQWUA flies in (paper Section II-C) and their constants.

/// Density of air at sea level, ISA 15 degC, kg/m^3 (design brief section 3).
pub const AIR_DENSITY: f64 = 1.225;
/// Density of fresh water at 25 degC, kg/m^3 (design brief section 3).
pub const WATER_DENSITY: f64 = 997.0;
/// Air pressure at the water surface, Pa: the ISO 2533 standard atmosphere at sea level (the
/// depth sensor's reading becomes SCALED_PRESSURE with it).
pub const SURFACE_PRESSURE: f64 = 101_325.0;
/// Buoyancy factor `b` in water: the motors carry `b m g` (paper Section II-C, b = 0.75).
pub const WATER_BUOYANCY_FACTOR: f64 = 0.75;

/// The medium the vehicle (or one of its rotors) is in (`--problem air|water`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Medium {
    /// Above the water surface.
    Air,
    /// Below the water surface.
    Water,
}

impl Medium {
    /// Both media, air first.
    pub const ALL: [Medium; 2] = [Medium::Air, Medium::Water];

    /// Fluid density, kg/m^3.
    pub fn density(self) -> f64 {
        match self {
            Medium::Air => AIR_DENSITY,
            Medium::Water => WATER_DENSITY,
        }
    }

    /// Fraction of the weight the motors must carry (`b`; 1 in air, paper Section II-C).
    pub fn buoyancy_factor(self) -> f64 {
        match self {
            Medium::Air => 1.0,
            Medium::Water => WATER_BUOYANCY_FACTOR,
        }
    }

    /// Lower-case name used on the command line, in files and in telemetry.
    pub fn name(self) -> &'static str {
        match self {
            Medium::Air => "air",
            Medium::Water => "water",
        }
    }

    /// Parses `air` or `water` (the names of [`Medium::name`]).
    pub fn from_name(name: &str) -> Option<Medium> {
        match name {
            "air" => Some(Medium::Air),
            "water" => Some(Medium::Water),
            _ => None,
        }
    }

    /// Density of a mixture with `water_fraction` in [0, 1] of water, kg/m^3. Used for a
    /// body or rotor that is partly submerged (transition zone, [`crate::transition`]).
    pub fn blended_density(water_fraction: f64) -> f64 {
        let f = water_fraction.clamp(0.0, 1.0);
        AIR_DENSITY + f * (WATER_DENSITY - AIR_DENSITY)
    }

    /// Buoyancy factor of a body with `water_fraction` of its volume submerged.
    pub fn blended_buoyancy_factor(water_fraction: f64) -> f64 {
        let f = water_fraction.clamp(0.0, 1.0);
        1.0 + f * (WATER_BUOYANCY_FACTOR - 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for m in Medium::ALL {
            assert_eq!(Medium::from_name(m.name()), Some(m));
        }
        assert_eq!(Medium::from_name("vacuum"), None);
    }

    #[test]
    fn blends_are_the_end_points_at_zero_and_one() {
        assert_eq!(Medium::blended_density(0.0), AIR_DENSITY);
        assert_eq!(Medium::blended_density(1.0), WATER_DENSITY);
        assert_eq!(Medium::blended_buoyancy_factor(0.0), 1.0);
        assert_eq!(Medium::blended_buoyancy_factor(1.0), WATER_BUOYANCY_FACTOR);
        assert_eq!(Medium::blended_density(7.0), WATER_DENSITY);
    }
}
