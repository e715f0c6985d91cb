//! One closed-loop tick: sensors, the whole firmware tick, physics and energy meter, with the
//! firmware called directly and behind the in-process MAVLink lockstep link (every tick
//! HIL_SENSOR encoded, parsed and stepped, HIL_ACTUATOR_CONTROLS encoded and parsed back,
//! telemetry and a `.tlog` written). The real-time factor is 1 ms divided by the time per
//! tick.
//!
//! `cargo bench -p sitl --bench closed_loop`

use criterion::{Criterion, criterion_group, criterion_main};
use firmware::params::FlightParams;
use shared::Medium;
use shared::rotor::RotorConstants;
use sitl::link::LinkSpec;
use sitl::linked::{LinkOptions, LinkedSimulation};
use sitl::physics::{PhysicsConfig, RigidBodyState};
use sitl::sensors::SensorConfig;
use sitl::sim::{Pilot, SimConfig, Simulation};

fn config(medium: Medium) -> (SimConfig, RigidBodyState) {
    let physics = match medium {
        Medium::Air => PhysicsConfig::open_air(),
        Medium::Water => PhysicsConfig::open_water(),
    };
    let config = SimConfig {
        physics,
        sensors: SensorConfig::default(),
        seed: 1,
        params: FlightParams::default(),
    };
    let initial = RigidBodyState {
        rotor_speeds: [RotorConstants::hover_speed(medium); 4],
        ..RigidBodyState::default()
    };
    (config, initial)
}

fn flying<P: Pilot>(mut pilot: P) -> P {
    for _ in 0..1000 {
        pilot.advance_clamped().expect("alignment tick");
    }
    pilot.arm().expect("arm");
    pilot.fly_to([1.0, 2.0, 3.0]).expect("trajectory");
    pilot
}

fn closed_loop(c: &mut Criterion) {
    let tlog = std::env::temp_dir().join(format!("aqwua-bench-{}.tlog", std::process::id()));
    for medium in Medium::ALL {
        let (config, initial) = config(medium);
        let mut sim = flying(Simulation::new(&config, initial).expect("simulation"));
        c.bench_function(
            &format!("closed-loop tick, {} (1 ms simulated)", medium.name()),
            |b| b.iter(|| sim.step()),
        );
        let options = LinkOptions {
            link: LinkSpec::InProcess,
            gcs: None,
            tlog: Some(tlog.clone()),
            state_csv: None,
            speed: None,
            signing_key: None,
            storage: None,
            trusted_link: false,
        };
        let linked = LinkedSimulation::open(&config, initial, &options).expect("linked simulation");
        let mut linked = flying(linked);
        c.bench_function(
            &format!(
                "MAVLink lockstep tick, in process, {} (1 ms simulated)",
                medium.name()
            ),
            |b| b.iter(|| linked.advance().expect("lockstep tick")),
        );
    }
    let _ = std::fs::remove_file(&tlog);
}

criterion_group!(benches, closed_loop);
criterion_main!(benches);
