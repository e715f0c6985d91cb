//! Edges flown at speed: the maneuvers of the dynamic energy tables (beyond the paper).
//!
//! A displacement `d` is flown as the straight chain `0 -> d -> 2d -> 3d` the way the
//! autopilot flies a cave path (paper Section III-D): from rest, the firmware's receding
//! 3-node trajectory is re-planned from its own state as each node is reached, and the last
//! node is the goal, reached at rest. Energy is metered by the same motor model as every
//! other flight and split at the node passages: the first edge is flown from rest to passing,
//! the second passing at both ends, the third from passing to rest, complete when the
//! firmware holds at the goal and the vehicle is at rest, as a cave mission ends (not at the
//! 2 % settling criterion of the stop-stop maneuvers: a mission never waits for it).

use crate::maneuver::{ManeuverError, ManeuverSpec, World, refused, setup};
use crate::sim::{Pilot, Simulation};
use shared::Medium;

/// Energies of the three edges of a chain, J, in the order rest-pass, pass-pass, pass-rest;
/// the last is NaN when the vehicle did not come to rest at the goal.
pub type ChainEnergies = [f32; 3];

/// Longest wait for a node passage or the stop at the goal, s: far beyond any edge of the
/// table.
const NODE_TIMEOUT_S: f64 = 60.0;

/// Speed below which the vehicle holding at the goal is at rest, m/s (the end of a cave
/// mission, `crate::mission::run`).
pub const REST_SPEED_MPS: f64 = 0.05;

/// Flies the chain of `displacement` voxels (of `voxel_size_m`) in open `medium` with ideal
/// sensors and the default parameters. The null displacement costs 0 at every end.
pub fn chain_energies(
    displacement: [i32; 3],
    medium: Medium,
    voxel_size_m: f64,
) -> Result<ChainEnergies, ManeuverError> {
    if displacement == [0; 3] {
        return Ok([0.0; 3]);
    }
    let node = |k: i32| displacement.map(|c| f64::from(c * k) * voxel_size_m);
    let spec = ManeuverSpec {
        world: World::open(medium),
        sensors: crate::sensors::SensorConfig::ideal(),
        ..ManeuverSpec::new(medium, node(0), node(3))
    };
    let (config, initial) = setup(&spec);
    let mut sim = Simulation::new(&config, initial).map_err(ManeuverError::Setup)?;
    let ticks_per_s = 1e6 / sim.hardware().step_us() as f64;
    for _ in 0..(spec.timing.alignment_s * ticks_per_s) as u32 {
        sim.advance_clamped().map_err(refused)?;
    }
    sim.arm().map_err(refused)?;
    sim.hold(spec.from).map_err(refused)?;
    for _ in 0..(spec.timing.pre_move_hover_s * ticks_per_s) as u32 {
        sim.advance().map_err(refused)?;
    }
    let f32s = |p: [f64; 3]| p.map(|c| c as f32);
    let mut energies = [f32::NAN; 3];
    // Edges 0 -> d and d -> 2d, each metered from its first node to its last.
    for (k, slot) in (1..=2).zip(energies.iter_mut()) {
        let energy_at_start = sim.hardware().energy.energy();
        let node_time = sim
            .firmware
            .follow(f32s(node(k)), f32s(node(k + 1)))
            .map_err(|e| ManeuverError::Refused(format!("follow: {e}")))?;
        let arrival = sim.firmware.time() + node_time;
        let deadline = arrival + NODE_TIMEOUT_S;
        while sim.firmware.time() < arrival && sim.firmware.time() < deadline {
            sim.advance().map_err(refused)?;
        }
        *slot = (sim.hardware().energy.energy() - energy_at_start) as f32;
    }
    // The last edge: to the goal, complete when the firmware holds there and the vehicle
    // is at rest, the end of a cave mission.
    sim.firmware
        .follow(f32s(node(3)), f32s(node(3)))
        .map_err(|e| ManeuverError::Refused(format!("follow: {e}")))?;
    let energy_at_start = sim.hardware().energy.energy();
    let deadline = sim.firmware.time() + NODE_TIMEOUT_S;
    while sim.firmware.time() < deadline {
        sim.advance().map_err(refused)?;
        let speed = sim.hardware().physics.state().velocity.norm();
        if sim.view().holding && speed < REST_SPEED_MPS {
            if let Some(slot) = energies.get_mut(2) {
                *slot = (sim.hardware().energy.energy() - energy_at_start) as f32;
            }
            break;
        }
    }
    Ok(energies)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maneuver::fly;

    #[test]
    fn passing_through_costs_less_than_stopping_for_the_same_edge() {
        for medium in [Medium::Air, Medium::Water] {
            let d = [2, 1, 0];
            let [rest_pass, pass_pass, pass_rest] = chain_energies(d, medium, 1.0).unwrap();
            let stop_stop = fly(&ManeuverSpec::for_table_entry(
                shared::energy_table::Entry::StopStop {
                    medium,
                    displacement: d,
                },
                1.0,
            ))
            .unwrap();
            assert!(stop_stop.settled);
            let stop_stop = stop_stop.energy_j as f32;
            assert!(pass_pass > 0.0, "{medium:?}: {pass_pass}");
            // Coming to rest at the end costs the braking and the wait for rest; leaving
            // from rest or passing through at both ends saves the stop-stop settling.
            assert!(pass_pass < pass_rest, "{medium:?}: {pass_pass} {pass_rest}");
            assert!(
                pass_pass < stop_stop && rest_pass < stop_stop,
                "{medium:?}: {rest_pass} {pass_pass} vs stop-stop {stop_stop}"
            );
        }
    }

    #[test]
    fn the_null_displacement_costs_nothing() {
        assert_eq!(chain_energies([0; 3], Medium::Air, 1.0).unwrap(), [0.0; 3]);
    }
}
