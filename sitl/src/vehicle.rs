//! Which vehicle and planner fly a mission: hybrid, air-only or water-only (paper Section IV).

use shared::Medium;

/// Which planner/vehicle flies (paper Section IV: hybrid, air-only, water-only on graphs of
/// equal node density).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, clap::ValueEnum)]
pub enum Vehicle {
    /// Air and water, crossing the surface along vertical edges.
    Hybrid,
    /// Air voxels only.
    Air,
    /// Water voxels only.
    Water,
}

impl Vehicle {
    /// All vehicles.
    pub const ALL: [Vehicle; 3] = [Vehicle::Hybrid, Vehicle::Air, Vehicle::Water];

    /// Name on the command line and in the database.
    pub fn name(self) -> &'static str {
        match self {
            Vehicle::Hybrid => "hybrid",
            Vehicle::Air => "air",
            Vehicle::Water => "water",
        }
    }

    /// Parses [`Vehicle::name`].
    pub fn from_name(name: &str) -> Option<Vehicle> {
        Vehicle::ALL.into_iter().find(|v| v.name() == name)
    }

    /// The firmware roadmap's mode for this vehicle.
    pub fn mode(self) -> firmware::planning::graph::VehicleMode {
        use firmware::planning::graph::VehicleMode;
        match self {
            Vehicle::Hybrid => VehicleMode::Hybrid,
            Vehicle::Air => VehicleMode::AirOnly,
            Vehicle::Water => VehicleMode::WaterOnly,
        }
    }

    /// Whether this vehicle can fly a problem whose endpoints are in `medium`.
    pub fn can_fly(self, medium: Medium) -> bool {
        match self {
            Vehicle::Hybrid => true,
            Vehicle::Air => medium == Medium::Air,
            Vehicle::Water => medium == Medium::Water,
        }
    }
}
