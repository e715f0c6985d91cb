//! What a cave mission flies with: the firmware's autopilot as flashed before the flight
//! (prior map, roadmap, energy tables), the simulated world, and the range sensors cast
//! against the cave's truth.

use super::{MissionOptions, MissionSetupError, MissionSpec};

/// The range sensors of the simulated vehicle, cast against the cave's truth from the voxel
/// the vehicle really is in.
pub(crate) struct TruthSensors<'a> {
    pub(crate) truth: &'a firmware::planning::voxel::VoxelMap,
    pub(crate) range_m: f32,
    /// Injected ray faults.
    pub(crate) faults: crate::faults::RangeFaults,
    /// Simulated time of the current tick, microseconds since boot (for the fault windows).
    pub(crate) time_us: u64,
}

impl TruthSensors<'_> {
    pub(crate) fn scan(
        &mut self,
        at: firmware::planning::voxel::Voxel,
    ) -> firmware::hal::RangeScan {
        // Cast from the node the vehicle is passing: it is within a voxel of its centre
        // (tracking errors are centimetres), and the firmware reads the sweep from there.
        let mut scan = crate::range_sensor::scan(self.truth, at, self.range_m);
        self.faults
            .corrupt_scan(&mut scan, self.time_us, self.range_m);
        scan
    }

    pub(crate) fn first_rock(
        &mut self,
        from: firmware::planning::voxel::Voxel,
        to: firmware::planning::voxel::Voxel,
    ) -> Option<firmware::planning::voxel::Voxel> {
        use firmware::planning::voxel::Occupancy;
        let edge: Vec<_> = firmware::planning::supercover::Supercover::new(from, to)
            .map(|c| c.voxel)
            .collect();
        let found = edge.iter().copied().find(|&v| self.truth.is_obstacle(v));
        self.faults.corrupt_probe(found, &edge, self.time_us)
    }
}

impl firmware::autopilot::RangeSensors for TruthSensors<'_> {
    fn sweep(
        &mut self,
        at: firmware::planning::voxel::Voxel,
    ) -> Result<firmware::hal::RangeScan, firmware::autopilot::NotReady> {
        Ok(self.scan(at))
    }

    fn probe(
        &mut self,
        from: firmware::planning::voxel::Voxel,
        to: firmware::planning::voxel::Voxel,
    ) -> Result<Option<firmware::planning::voxel::Voxel>, firmware::autopilot::NotReady> {
        Ok(self.first_rock(from, to))
    }
}

/// The firmware's mission program: the autopilot priced by the embedded energy tables
/// (stop-stop, or dynamic with `--edge-cost dynamic`), with a roadmap of capacity `N`, `E`,
/// `D` (`firmware::planning::graph::Roadmap`).
pub type CaveAutopilot<const N: usize, const E: usize, const D: usize> =
    firmware::autopilot::Autopilot<firmware::planning::energy::EdgeEnergy<'static>, N, E, D>;

/// A mission ready for take-off: the scenario, the firmware's autopilot (with its prior map
/// and roadmap, as flashed before the flight), the simulated world and the start state.
pub(crate) struct Prepared<const N: usize, const E: usize, const D: usize> {
    pub(crate) scenario: crate::scenario::Scenario,
    pub(crate) autopilot: Box<CaveAutopilot<N, E, D>>,
    pub(crate) config: crate::sim::SimConfig,
    pub(crate) initial: crate::physics::RigidBodyState,
}

pub(crate) fn prepare<const N: usize, const E: usize, const D: usize>(
    spec: &MissionSpec,
    options: &MissionOptions,
) -> Result<Prepared<N, E, D>, MissionSetupError> {
    use crate::physics::{PhysicsConfig, RigidBodyState};
    use crate::sim::SimConfig;
    use firmware::autopilot::Autopilot;
    use firmware::flight::FlightStack;
    use firmware::mission::Mission;
    use firmware::planning::energy::EdgeEnergy;

    let scenario = crate::scenario::prepare(spec.seed, spec.problem, spec.vehicle)
        .map_err(MissionSetupError::Scenario)?;
    let table = EdgeEnergy::embedded(options.edge_cost)
        .map_err(|e| MissionSetupError::Setup(format!("energy table: {e}")))?;
    let planner = crate::scenario::build_planner(&scenario, &options.scenario, &table)
        .map_err(|e| MissionSetupError::Setup(format!("{e:#}")))?;
    let mission = Mission::new(
        *planner,
        scenario.start,
        scenario.goal,
        options.scenario.mission,
    )
    .map_err(|e| MissionSetupError::Setup(format!("start and goal nodes: {e}")))?;

    let config = SimConfig {
        physics: PhysicsConfig::with_surface(scenario.cave.water_level),
        sensors: options.sensors,
        seed: spec.seed,
        params: options.params,
    };
    let start_m = scenario.prior.voxel_centre_m(scenario.start).map(f64::from);
    let initial = RigidBodyState {
        position: nalgebra::Vector3::from(start_m),
        rotor_speeds: [shared::rotor::RotorConstants::hover_speed(spec.problem); 4],
        ..RigidBodyState::default()
    };
    let flight = FlightStack::new(config.flight(), options.params)
        .map_err(|e| MissionSetupError::Setup(format!("{e}")))?;
    let autopilot = Box::new(Autopilot::new(flight, mission, table));
    Ok(Prepared {
        scenario,
        autopilot,
        config,
        initial,
    })
}
