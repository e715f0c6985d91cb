//! The closed loop: physics, sensors and energy meter around the firmware, in lockstep.
//!
//! Each base tick the simulated hardware hands the firmware one sensor frame through
//! `firmware::hal::SensorBus`, takes its rotor commands through `MotorOutputs`, and only then
//! advances the physics by one step: the firmware never sees a world that ran ahead of it.

use crate::energy::EnergyMeter;
use crate::physics::{Physics, PhysicsConfig, RigidBodyState};
use crate::sensors::{SensorConfig, Sensors};
use firmware::flight::{FlightConfig, FlightStack};
use firmware::hal::{ActuatorFrame, MotorOutputs, SensorBus, SensorFrame};
use firmware::params::FlightParams;

/// The simulated vehicle hardware: what the firmware's traits read and write.
#[derive(Debug)]
pub struct SimulatedHardware {
    /// Rigid-body physics.
    pub physics: Physics,
    /// Sensor models.
    pub sensors: Sensors,
    /// True electrical energy meter.
    pub energy: EnergyMeter,
    /// Last rotor commands from the firmware, rad/s.
    pub commands: [f64; 4],
    /// Whether the firmware reported armed.
    pub armed: bool,
    /// Simulated time, microseconds.
    pub time_us: u64,
    /// Last frame delivered (for logs).
    pub last_frame: SensorFrame,
}

impl SensorBus for SimulatedHardware {
    fn read(&mut self) -> SensorFrame {
        self.last_frame = self.sensors.sample(&self.physics, self.time_us);
        self.last_frame
    }
}

impl MotorOutputs for SimulatedHardware {
    fn write(&mut self, command: &ActuatorFrame) {
        self.armed = command.armed;
        for (out, c) in self.commands.iter_mut().zip(command.rotor_speed) {
            *out = if command.armed { f64::from(c) } else { 0.0 };
        }
    }
}

/// Everything needed to set up a closed loop.
#[derive(Debug, Clone, Copy)]
pub struct SimConfig {
    /// Physics settings (time step must equal the firmware's base period).
    pub physics: PhysicsConfig,
    /// Sensor noise and rates.
    pub sensors: SensorConfig,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Firmware configuration.
    pub flight: FlightConfig,
    /// Firmware parameters.
    pub params: FlightParams,
}

/// A simulation that could not be set up.
#[derive(Debug, Clone, PartialEq)]
pub enum SimError {
    /// Physics settings rejected.
    Physics(&'static str),
    /// Loop rates rejected by the firmware scheduler.
    Rates(String),
    /// The firmware refused a command of the scenario.
    Refused(String),
    /// The physics step does not match the firmware tick.
    StepMismatch {
        /// Physics time step, s.
        physics: f64,
        /// Firmware base period, s.
        firmware: f64,
    },
}

impl core::fmt::Display for SimError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SimError::Physics(why) => write!(f, "physics settings: {why}"),
            SimError::Rates(why) => write!(f, "loop rates: {why}"),
            SimError::Refused(why) => write!(f, "firmware refused: {why}"),
            SimError::StepMismatch { physics, firmware } => {
                write!(
                    f,
                    "physics step {physics} s differs from the firmware tick {firmware} s"
                )
            }
        }
    }
}

impl std::error::Error for SimError {}

/// Firmware plus simulated hardware, stepped in lockstep.
#[derive(Debug)]
pub struct Simulation {
    /// The flight software.
    pub firmware: FlightStack,
    /// The world around it.
    pub hardware: SimulatedHardware,
    step_us: u64,
}

impl Simulation {
    /// A simulation with the vehicle in `initial` state.
    pub fn new(config: &SimConfig, initial: RigidBodyState) -> Result<Self, SimError> {
        config.physics.validate().map_err(SimError::Physics)?;
        let firmware = FlightStack::new(config.flight, config.params)
            .map_err(|e| SimError::Rates(format!("{e:?}")))?;
        let tick = 1.0 / f64::from(config.flight.rates.base_hz);
        if (config.physics.time_step - tick).abs() > 1e-12 {
            return Err(SimError::StepMismatch {
                physics: config.physics.time_step,
                firmware: tick,
            });
        }
        let mut physics = Physics::new(config.physics);
        physics.set_state(initial);
        let energy = EnergyMeter::new(&physics);
        let hardware = SimulatedHardware {
            physics,
            sensors: Sensors::new(config.sensors, config.seed),
            energy,
            commands: initial.rotor_speeds,
            armed: false,
            time_us: 0,
            last_frame: SensorFrame::default(),
        };
        Ok(Simulation {
            firmware,
            hardware,
            step_us: (tick * 1e6).round() as u64,
        })
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.hardware.time_us as f64 * 1e-6
    }

    /// One lockstep tick: firmware reads, commands; then physics and meter advance.
    pub fn step(&mut self) {
        self.firmware.run_tick(&mut self.hardware);
        let dt = self.hardware.physics.config().time_step;
        self.hardware.physics.step(&self.hardware.commands);
        self.hardware.energy.update(&self.hardware.physics, dt);
        self.hardware.time_us += self.step_us;
    }

    /// One tick with the vehicle held still (on a stand: alignment before take-off). The
    /// firmware runs and reads sensors; the physics does not move.
    pub fn step_clamped(&mut self) {
        self.firmware.run_tick(&mut self.hardware);
        self.hardware.time_us += self.step_us;
    }
}
