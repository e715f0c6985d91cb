//! Issue 13 item 5: the position loop's integral term holds depth under a buoyancy error as
//! ArduSub's autotest checks it (within +-0.3 m for 5 s), at 5 m and 0.5 m below the surface,
//! and keeps the band through a buoyancy step.

mod common;

use firmware::commander::Command;
use firmware::params::FlightParams;
use nalgebra::Vector3;
use shared::Medium;
use sitl::maneuver::World;
use sitl::sim::{Pilot, Simulation};

/// Seed of the sensor noise.
const SEED: u64 = 5;
/// h of the water surface, m (h points down).
const SURFACE_H: f64 = 0.0;
/// When the buoyancy error starts, s (the vehicle armed and holding since 1 s).
const ONSET_S: f64 = 6.0;
/// ArduSub's depth-hold band, m, and how long the depth must stay in it, s.
const BAND_M: f64 = 0.3;
const BAND_HOLD_S: f64 = 5.0;

/// The true position every tick from the start of a window: (time since its start s, m).
struct Trace(Vec<(f64, Vector3<f64>)>);

impl Trace {
    /// Largest distance from `target`, m.
    fn max_offset(&self, target: Vector3<f64>) -> f64 {
        self.0
            .iter()
            .map(|(_, p)| (p - target).norm())
            .fold(0.0, f64::max)
    }

    /// The last time the vehicle was more than `band` from `target` (0 when never), s.
    fn last_outside(&self, target: Vector3<f64>, band: f64) -> f64 {
        self.0
            .iter()
            .filter(|(_, p)| (p - target).norm() > band)
            .map(|(t, _)| *t)
            .fold(0.0, f64::max)
    }
}

/// The simulation of `world` with noisy sensors, `faults` and `params`, armed at `at` (h
/// down) at 1 s.
fn armed(world: World, at: [f64; 3], faults: &[&str], params: FlightParams) -> Simulation {
    common::armed(world, at, faults, params, SEED)
}

/// Flies on until `from_s`, then records the true position until `from_s + for_s`.
fn record(sim: &mut Simulation, from_s: f64, for_s: f64) -> Trace {
    let mut trace = Vec::new();
    while sim.time() < from_s + for_s {
        sim.step();
        if sim.time() >= from_s {
            trace.push((sim.time() - from_s, sim.hardware.physics.state().position));
        }
    }
    Trace(trace)
}

fn without_integral() -> FlightParams {
    let mut p = FlightParams::default();
    p.air.position.ki = [0.0; 3];
    p.water.position.ki = [0.0; 3];
    p
}

const BUOYANCY_ERRORS: [&str; 2] = ["buoyancy:+10", "buoyancy:-10"];

#[test]
fn depth_hold_at_5_m_stays_within_0_3_m_for_5_s_under_a_10_n_buoyancy_error() {
    let at = [0.0, 0.0, SURFACE_H + 5.0];
    let target = Vector3::from(at);
    for fault in BUOYANCY_ERRORS {
        // As ArduSub's autotest: the error is there all along; after arming and 10 s of hold
        // the depth stays in the band for 5 s.
        let mut sim = armed(
            World::Surface(SURFACE_H),
            at,
            &[fault],
            FlightParams::default(),
        );
        let window = record(&mut sim, 11.0, BAND_HOLD_S);
        eprintln!("{fault}: max offset {:.3} m", window.max_offset(target));
        assert!(window.max_offset(target) <= BAND_M, "{fault}");
        // The PD law alone settles F / (m K_p) = 1.29 m off, outside the band.
        let mut sim = armed(World::Surface(SURFACE_H), at, &[fault], without_integral());
        let window = record(&mut sim, 11.0, BAND_HOLD_S);
        assert!(window.max_offset(target) > 1.2, "{fault}");
    }
}

#[test]
fn depth_hold_keeps_the_band_through_a_buoyancy_step() {
    let at = [0.0, 0.0, SURFACE_H + 5.0];
    let target = Vector3::from(at);
    for push in ["+10", "-10"] {
        let fault = format!("buoyancy:{push}@{ONSET_S}");
        let mut sim = armed(
            World::Surface(SURFACE_H),
            at,
            &[&fault],
            FlightParams::default(),
        );
        let after = record(&mut sim, ONSET_S, 5.0 + BAND_HOLD_S);
        let back = after.last_outside(target, BAND_M);
        eprintln!(
            "{fault}: max offset {:.3} m, back within {BAND_M} m {back:.2} s after the onset",
            after.max_offset(target)
        );
        // The step observer (control::disturbance) sees the step in the accelerometer's
        // residual within 50 ms and sets the integral: the vehicle never leaves the band (the
        // integral learning alone, before the observer, let the step push it 0.9 m).
        assert_eq!(sim.firmware.step_observer().steps(), 1, "{fault}");
        assert!(after.max_offset(target) < BAND_M, "{fault}");
        assert_eq!(back, 0.0, "{fault}");
    }
}

#[test]
fn depth_hold_half_a_metre_below_the_surface_holds_the_band_under_a_buoyancy_error() {
    let start = [0.0, 0.0, SURFACE_H + 3.0];
    let at = [0.0, 0.0, SURFACE_H + 0.5];
    let target = Vector3::from(at);
    for fault in BUOYANCY_ERRORS {
        // Settled at 3 m with the error, then up to 0.5 m: the hold there keeps the band.
        let mut sim = armed(
            World::Surface(SURFACE_H),
            start,
            &[fault],
            FlightParams::default(),
        );
        record(&mut sim, 11.0, 0.0);
        sim.command(Command::FlyTo {
            target: at.map(|c| c as f32),
        })
        .unwrap();
        let window = record(&mut sim, 25.0, BAND_HOLD_S);
        eprintln!("{fault}: max offset {:.3} m", window.max_offset(target));
        assert!(window.max_offset(target) <= BAND_M, "{fault}");
        assert_eq!(sim.firmware.status().medium, Medium::Water, "{fault}");
    }
}
