//! Issue 5: cave missions flown in closed loop by the firmware's autopilot.

use shared::Medium;
use sitl::mission::{MissionOptions, MissionSpec, Vehicle, run};

fn fly(seed: u64, problem: Medium, vehicle: Vehicle) -> sitl::mission::MissionRun {
    let options = MissionOptions {
        trace: true,
        ..MissionOptions::default()
    };
    run(
        &MissionSpec {
            seed,
            problem,
            vehicle,
        },
        &options,
    )
    .expect("mission set up")
}

/// Seeds whose problems these vehicles solve with the default settings (found by running
/// `sitl mission`; the test checks they still do, and what the solution looks like).
#[test]
fn fixed_seeds_solve_in_air_and_in_water() {
    for (seed, problem, vehicle) in [
        (2, Medium::Air, Vehicle::Air),
        (5, Medium::Water, Vehicle::Water),
    ] {
        let run = fly(seed, problem, vehicle);
        let r = &run.result;
        assert!(r.solved, "seed {seed} {problem:?} {vehicle:?}: {r:?}");
        assert_eq!(r.reason.to_string(), "goal reached");
        // The vehicle ends in the goal voxel.
        let end = run.trace.last().expect("trace").position;
        let goal = run.scenario.goal.to_array();
        for axis in 0..3 {
            assert!(
                (end[axis] - f64::from(goal[axis])).abs() < 0.5,
                "ended at {end:?}, goal {goal:?}"
            );
        }
        // Single-medium vehicles never leave their medium.
        assert_eq!(r.medium_changes, 0);
        assert!(
            run.trace
                .iter()
                .all(|s| s.in_water == (problem == Medium::Water))
        );
        assert!(r.graph_cost_j > 0.0 && r.actual_energy_j > 0.0);
        assert!(r.path_length_m >= r.graph_length_m * 0.9, "{r:?}");
        assert!(r.mean_speed_mps > 0.0 && r.mean_speed_mps < 1.5);
    }
}

/// The large roadmap (`--roadmap-nodes 2048`) flies the same closed loop: the capacity is a
/// run-time choice of the same binary.
#[test]
fn a_mission_flies_with_the_large_roadmap_capacity() {
    let options = MissionOptions {
        roadmap: sitl::mission::RoadmapCapacity::Large,
        ..MissionOptions::default()
    };
    let spec = MissionSpec {
        seed: 2,
        problem: Medium::Air,
        vehicle: Vehicle::Air,
    };
    let r = run(&spec, &options).expect("mission set up").result;
    assert!(r.solved, "{r:?}");
    assert_eq!(r.reason.to_string(), "goal reached");
    assert!(r.nodes_final as usize <= sitl::mission::RoadmapCapacity::Large.nodes());
}

/// The metered energy equals the integral of the logged power.
#[test]
fn metered_energy_is_the_integral_of_the_logged_power() {
    let run = fly(5, Medium::Water, Vehicle::Water);
    let t = &run.trace;
    let integral: f64 = t
        .windows(2)
        .map(|w| 0.5 * (w[0].power + w[1].power) * (w[1].time - w[0].time))
        .sum();
    let logged = t.last().expect("trace").energy - t.first().expect("trace").energy;
    assert!(
        (integral - logged).abs() / logged < 0.01,
        "{integral} J vs {logged} J"
    );
}

/// A hybrid vehicle crosses the surface only along vertical edges: consecutive nodes in
/// different media share their column (i, j), and the hull crosses the surface within
/// 0.3 m of such a column (the smooth trajectory bends a little around the nodes).
#[test]
fn hybrid_vehicle_crosses_the_surface_vertically() {
    let mut crossings = 0;
    for seed in [1, 2, 3] {
        let run = fly(seed, Medium::Air, Vehicle::Hybrid);
        let level = run.scenario.cave.water_level;
        for pair in run.nodes.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            if (f64::from(a[2]) > level) != (f64::from(b[2]) > level) {
                assert_eq!(
                    (a[0], a[1]),
                    (b[0], b[1]),
                    "seed {seed}: non-vertical transition edge {a:?} -> {b:?}"
                );
            }
        }
        for w in run.trace.windows(2) {
            if w[0].in_water != w[1].in_water {
                crossings += 1;
                let p = w[1].position;
                let off = ((p[0] - p[0].round()).powi(2) + (p[1] - p[1].round()).powi(2)).sqrt();
                assert!(
                    off < 0.3,
                    "seed {seed}: crossed the surface at {p:?}, {off} m from a vertical edge"
                );
            }
        }
    }
    assert!(crossings > 0, "no surface crossing flown in seeds 1-3");
}

#[test]
fn same_seed_same_mission() {
    let a = fly(2, Medium::Air, Vehicle::Air).result;
    let b = fly(2, Medium::Air, Vehicle::Air).result;
    let strip = |r: &sitl::mission::MissionResult| sitl::mission::MissionResult {
        real_time_factor: 0.0,
        ..r.clone()
    };
    assert_eq!(strip(&a), strip(&b));
}

/// The two water-only missions of the 200-cave campaign that hit a wall (docs/reproduction.md):
/// a re-plan outlasted the onward stretch, the vehicle flew on to the following node, and the
/// next edge was flown from there although it was planned and probed from the node before.
/// The autopilot now flies back to its node first.
#[test]
fn a_re_plan_that_outlasts_the_onward_stretch_does_not_fly_an_edge_from_elsewhere() {
    for seed in [107, 128] {
        let run = fly(seed, Medium::Water, Vehicle::Water);
        let r = &run.result;
        // Never the wall: the goal, "no path", or (exploring a cave that does not connect
        // them) a full roadmap, each named.
        assert!(r.reason.is_planned_end(), "cave {seed}: {r:?}");
        assert_ne!(
            r.reason,
            firmware::outcome::Outcome::Collision,
            "cave {seed}"
        );
    }
}

/// Issue 11: on caves drawn at random (from a fixed, recorded generator seed, so the same
/// caves every run), a closed-loop mission concludes `no path` only where the flood fill of
/// the true cave says start and goal are not connected, and reaches its goal only where they
/// are. The caves carry the generator's prior-map errors (phantom rock, unknown rock).
#[test]
fn closed_loop_missions_conclude_no_path_only_where_the_cave_is_not_connected() {
    use firmware::outcome::Outcome;
    use sitl::cave::{Cave, CaveParams};
    /// The draw's seed: change it only together with the recorded caves below.
    const DRAW_SEED: u64 = 0x11_c0_a1_e5;
    const CAVES: usize = 5;
    let mut state = DRAW_SEED;
    let mut next_seed = move || {
        // SplitMix64 over the whole 32-bit cave seed range, far from the campaign's seeds.
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        (z ^ (z >> 31)) >> 32
    };
    let mut flown = Vec::new();
    let mut verdicts = Vec::new();
    while flown.len() < CAVES {
        let seed = next_seed();
        let Ok(summary) = Cave::generate(seed, &CaveParams::default()).and_then(|c| c.summary())
        else {
            continue;
        };
        flown.push(seed);
        for (problem, connection) in [(Medium::Air, &summary.air), (Medium::Water, &summary.water)]
        {
            let single = if problem == Medium::Air {
                Vehicle::Air
            } else {
                Vehicle::Water
            };
            for (vehicle, connected) in [
                (Vehicle::Hybrid, connection.hybrid),
                (single, connection.single_medium),
            ] {
                let reason = fly(seed, problem, vehicle).result.reason;
                let line = format!(
                    "cave {seed} {problem:?} {vehicle:?}: {reason} (connected: {connected})"
                );
                if matches!(reason, Outcome::NoPath { .. }) {
                    assert!(!connected, "false no path: {line}");
                }
                if reason == Outcome::GoalReached {
                    assert!(connected, "goal reached through rock: {line}");
                }
                assert!(reason != Outcome::Collision, "{line}");
                verdicts.push((connected, reason.solved(), line));
            }
        }
    }
    let text: Vec<&str> = verdicts.iter().map(|(_, _, l)| l.as_str()).collect();
    // The draw must exercise both sides of the property, and nearly every connected problem is
    // solved (issue 11's goal is 97 % over many caves; here at most one miss in the sample).
    assert!(verdicts.iter().any(|v| v.0), "{text:#?}");
    assert!(verdicts.iter().any(|v| !v.0), "{text:#?}");
    let missed = verdicts.iter().filter(|v| v.0 && !v.1).count();
    assert!(
        missed <= 1,
        "{missed} connected problems not solved: {text:#?}"
    );
    eprintln!("caves {flown:?}:\n{}", text.join("\n"));
}
