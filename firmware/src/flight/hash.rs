//! The key of the energy tables: a hash of everything a flown edge energy depends on.

use super::FlightConfig;
use crate::params::{FlightParams, MediumGains, VehicleModel};
use shared::energy_table::ParameterHasher;

/// Hash of everything a flown edge energy depends on: the flight parameters, the loop rates,
/// the estimator and pre-filter settings of `config` (not its water level, a property of
/// the world) and the physical constants of `shared`: the key of the energy tables
/// (`crate::planning::energy::EnergyTable::is_built_for`). A table whose header carries
/// another hash is stale.
pub fn flight_parameter_hash(params: &FlightParams, config: &FlightConfig) -> u64 {
    let mut h = ParameterHasher::new();
    let gains = |h: &mut ParameterHasher, g: &MediumGains| {
        for x in g
            .position
            .kp
            .iter()
            .chain(&g.position.kd)
            .chain(&g.position.ki)
            .chain(core::iter::once(&g.position.integral_limit))
            .chain(core::iter::once(&g.attitude.kp))
            .chain(&g.attitude.kd)
            .chain([&g.cruise_speed, &g.max_tilt])
        {
            h.write_f32(*x);
        }
    };
    gains(&mut h, &params.air);
    gains(&mut h, &params.water);
    h.write_f32(params.force_rate_filter);
    h.write_f32(params.max_body_rate);
    let r = config.rates;
    for rate in [
        r.base_hz,
        r.attitude_hz,
        r.position_hz,
        r.navigation_hz,
        r.planning_hz,
    ] {
        h.write_u32(rate);
    }
    let e = config.estimator;
    for x in [
        e.attitude_kp,
        e.attitude_ki,
        e.acceleration_filter,
        e.accel_gate,
        e.process_acceleration,
        e.odometry_position_sigma,
        e.odometry_velocity_sigma,
        e.depth_sigma,
        e.depth_min,
    ] {
        h.write_f32(x);
    }
    h.write_u32(u32::from(config.prefilter));
    let m = VehicleModel::aqwua();
    h.write_f32(m.torque_per_thrust);
    h.write_physical_constants();
    h.finish()
}
