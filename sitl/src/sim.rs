//! The closed loop: physics, sensors and energy meter around the firmware, in lockstep.
//!
//! Each base tick the simulated hardware hands the firmware one sensor frame through
//! `firmware::hal::SensorBus`, takes its rotor commands through `MotorOutputs`, and only then
//! advances the physics by one step: the firmware never sees a world that ran ahead of it.

use crate::energy::EnergyMeter;
use crate::faults::{FaultPlan, PhysicalFaults, SensorFaults};
use crate::physics::{Physics, PhysicsConfig, RigidBodyState};
use crate::sensors::{SensorConfig, Sensors};
use firmware::commander::{Command, Commander, Program};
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
    /// Injected sensor faults, applied to every frame after the sensor model (none by default).
    sensor_faults: SensorFaults,
    /// Injected vehicle and environment faults: the physics' disturbance at each tick.
    physical_faults: PhysicalFaults,
}

impl SensorBus for SimulatedHardware {
    fn read(&mut self) -> SensorFrame {
        if !self.physical_faults.is_empty() {
            let disturbance = self.physical_faults.disturbance_at(self.time_us);
            if disturbance != *self.physics.disturbance() {
                self.physics.set_disturbance(disturbance);
            }
        }
        let mut frame = self.sensors.sample(&self.physics, self.time_us);
        if !self.sensor_faults.is_empty() {
            self.sensor_faults.apply(&mut frame);
        }
        self.last_frame = frame;
        frame
    }
}

impl SimulatedHardware {
    /// The world of `config` with the vehicle in `initial` state; checks that the physics
    /// step equals the firmware's tick.
    pub fn new(config: &SimConfig, initial: RigidBodyState) -> Result<Self, SimError> {
        config.check()?;
        let mut physics = Physics::new(config.physics);
        physics.set_state(initial);
        let energy = EnergyMeter::new(&physics);
        let sensors = Sensors::new(config.sensors, config.seed);
        Ok(Self::from_parts(
            physics,
            sensors,
            energy,
            initial.rotor_speeds,
        ))
    }

    /// Hardware over built parts, disarmed at time zero, without faults; `commands` are the
    /// rotor speeds held until the firmware writes its first frame, rad/s.
    pub fn from_parts(
        physics: Physics,
        sensors: Sensors,
        energy: EnergyMeter,
        commands: [f64; 4],
    ) -> Self {
        SimulatedHardware {
            physics,
            sensors,
            energy,
            commands,
            armed: false,
            time_us: 0,
            last_frame: SensorFrame::default(),
            sensor_faults: SensorFaults::default(),
            physical_faults: PhysicalFaults::default(),
        }
    }

    /// Installs the sensor and physical faults of `plan`, realised from `seed` (the range and
    /// link faults act in the mission's range sensors and the link).
    pub fn inject_faults(&mut self, plan: &FaultPlan, seed: u64) {
        self.sensor_faults = plan.sensor_faults(seed);
        self.physical_faults = plan.physical_faults(seed);
    }

    /// Microseconds per lockstep tick (the physics step).
    pub fn step_us(&self) -> u64 {
        (self.physics.config().time_step * 1e6).round() as u64
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time_us as f64 * 1e-6
    }

    /// Advances the world one tick with the last rotor commands (after the firmware's answer).
    pub fn advance(&mut self) {
        let dt = self.physics.config().time_step;
        self.physics.step(&self.commands);
        self.energy.update(&self.physics, dt);
        self.time_us += self.step_us();
    }

    /// Advances the clock one tick with the vehicle held on its stand.
    pub fn advance_clamped(&mut self) {
        self.time_us += self.step_us();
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
    /// Firmware parameters.
    pub params: FlightParams,
}

impl SimConfig {
    /// Checks that the physics can be integrated and that its step equals the firmware's
    /// tick (the lockstep's premise).
    pub fn check(&self) -> Result<(), SimError> {
        self.physics.validate().map_err(SimError::Physics)?;
        let tick = 1.0 / f64::from(self.flight().rates.base_hz);
        if (self.physics.time_step - tick).abs() > 1e-12 {
            return Err(SimError::StepMismatch {
                physics: self.physics.time_step,
                firmware: tick,
            });
        }
        Ok(())
    }

    /// The firmware configuration of this world ([`PhysicsConfig::flight_config`]: the water
    /// level is the physics surface).
    pub fn flight(&self) -> FlightConfig {
        self.physics.flight_config()
    }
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
    /// The link to the firmware failed.
    Link(String),
    /// The firmware's persistent record could not be restored (`--storage`).
    Storage(String),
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
            SimError::Link(why) => write!(f, "link: {why}"),
            SimError::Storage(why) => write!(f, "{why}"),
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

/// The firmware end of a direct closed loop: a program the commander drives, called tick by
/// tick on the simulated hardware through the firmware's `SensorBus` and `MotorOutputs`.
pub trait DirectProgram {
    /// The program the commander drives.
    type Program: Program + ?Sized;
    /// The program, for the commander.
    fn program(&mut self) -> &mut Self::Program;
    /// One base tick: read the sensors, run the program, command the rotors.
    fn tick(&mut self, hardware: &mut SimulatedHardware);
    /// The flight stack under the program.
    fn flight(&self) -> &FlightStack;
}

/// The flight stack alone (maneuvers, crossings).
impl DirectProgram for FlightStack {
    type Program = FlightStack;

    fn program(&mut self) -> &mut FlightStack {
        self
    }

    fn tick(&mut self, hardware: &mut SimulatedHardware) {
        self.run_tick(hardware);
    }

    fn flight(&self) -> &FlightStack {
        self
    }
}

/// Firmware plus simulated hardware, stepped in lockstep: the firmware called directly.
#[derive(Debug)]
pub struct Simulation<P = FlightStack> {
    /// The flight software.
    pub firmware: P,
    /// Its commander: every command of a scenario goes through it ([`Pilot::command`]).
    pub commander: Commander,
    /// The world around it.
    pub hardware: SimulatedHardware,
}

/// The direct loop has no uploaded goal list: goals come one at a time.
const NO_GOALS: &[[f32; 3]] = &[];

impl Simulation {
    /// A simulation of the flight stack with the vehicle in `initial` state.
    pub fn new(config: &SimConfig, initial: RigidBodyState) -> Result<Self, SimError> {
        let hardware = SimulatedHardware::new(config, initial)?;
        let firmware = FlightStack::new(config.flight(), config.params)
            .map_err(|e| SimError::Rates(format!("{e}")))?;
        Ok(Simulation::with_program(firmware, hardware))
    }
}

impl<P: DirectProgram> Simulation<P> {
    /// `firmware` flying in `hardware`, with a fresh commander.
    pub fn with_program(firmware: P, hardware: SimulatedHardware) -> Self {
        Simulation {
            firmware,
            commander: Commander::new(),
            hardware,
        }
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.hardware.time_us as f64 * 1e-6
    }

    /// One lockstep tick: firmware reads, commands (the commander follows the goal); then
    /// physics and meter advance.
    pub fn step(&mut self) {
        self.firmware.tick(&mut self.hardware);
        self.follow();
        self.hardware.advance();
    }

    /// The commander's mission-level decisions, at the planning tick (the flight stack's own
    /// reactions, a hold on a failsafe, were taken in the control tick itself).
    fn follow(&mut self) {
        if self.firmware.flight().due().planning {
            let _events = self.commander.follow(self.firmware.program(), NO_GOALS);
        }
    }

    /// One tick with the vehicle held still (on a stand: alignment before take-off). The
    /// firmware runs and reads sensors; the physics does not move.
    pub fn step_clamped(&mut self) {
        self.firmware.tick(&mut self.hardware);
        self.follow();
        self.hardware.advance_clamped();
    }
}

/// What a scenario sees of the firmware: from its status (direct call) or its telemetry
/// (over MAVLink).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirmwareView {
    /// Holding a position (not following a trajectory, not disarmed).
    pub holding: bool,
    /// Estimated position, m.
    pub position: [f64; 3],
    /// Estimated attitude, body to inertial.
    pub attitude: nalgebra::UnitQuaternion<f64>,
    /// Position setpoint (position, velocity, acceleration), if known.
    pub setpoint: Option<[[f64; 3]; 3]>,
    /// Attitude target and desired body rates, if known (not in the telemetry).
    pub attitude_target: Option<(nalgebra::UnitQuaternion<f64>, [f64; 3])>,
}

/// A closed loop a scenario can fly: the firmware called directly ([`Simulation`]) or over
/// a MAVLink link (`crate::linked::LinkedSimulation`).
pub trait Pilot {
    /// The simulated hardware.
    fn hardware(&self) -> &SimulatedHardware;
    /// One lockstep tick.
    fn advance(&mut self) -> Result<(), SimError>;
    /// One tick on the stand: the firmware runs, the physics does not move.
    fn advance_clamped(&mut self) -> Result<(), SimError>;
    /// Hands `command` to the firmware's commander (directly, or as a ground station would
    /// over MAVLink); a refusal is [`SimError::Refused`].
    fn command(&mut self, command: Command) -> Result<(), SimError>;
    /// Arms (holding the estimated position).
    fn arm(&mut self) -> Result<(), SimError> {
        self.command(Command::Arm { force: false })
    }
    /// Holds `target` exactly where the firmware allows it; over MAVLink arming already holds.
    fn hold(&mut self, target: [f64; 3]) -> Result<(), SimError> {
        self.command(Command::Hold {
            target: target.map(|c| c as f32),
        })
    }
    /// Starts the stop-stop maneuver to `target`.
    fn fly_to(&mut self, target: [f64; 3]) -> Result<(), SimError> {
        self.command(Command::FlyTo {
            target: target.map(|c| c as f32),
        })
    }
    /// The firmware's state.
    fn view(&self) -> FirmwareView;
    /// Simulated time, s.
    fn time(&self) -> f64 {
        self.hardware().time_us as f64 * 1e-6
    }
}

/// The name a refusal of `command` is reported under.
pub(crate) fn command_name(command: Command) -> &'static str {
    match command {
        Command::Arm { .. } => "arm",
        Command::Disarm { .. } => "disarm",
        Command::StartMission { .. } => "start mission",
        Command::ReturnToStart => "return to start",
        Command::Hold { .. } => "hold",
        Command::FlyTo { .. } => "fly_to",
        Command::HoldPosition => "hold mode",
        Command::FlyMission => "mission mode",
        Command::SetCurrentItem { .. } => "set current item",
    }
}

fn quat64(q: &firmware::math::Quat) -> nalgebra::UnitQuaternion<f64> {
    nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        f64::from(q.w),
        f64::from(q.i),
        f64::from(q.j),
        f64::from(q.k),
    ))
}

fn vec64(v: &firmware::math::Vec3) -> [f64; 3] {
    [f64::from(v.x), f64::from(v.y), f64::from(v.z)]
}

impl<P: DirectProgram> Pilot for Simulation<P> {
    fn hardware(&self) -> &SimulatedHardware {
        &self.hardware
    }

    fn advance(&mut self) -> Result<(), SimError> {
        self.step();
        Ok(())
    }

    fn advance_clamped(&mut self) -> Result<(), SimError> {
        self.step_clamped();
        Ok(())
    }

    fn command(&mut self, command: Command) -> Result<(), SimError> {
        let (result, _events) = self
            .commander
            .command(command, self.firmware.program(), NO_GOALS);
        result.map_err(|e| SimError::Refused(format!("{}: {e}", command_name(command))))
    }

    fn view(&self) -> FirmwareView {
        let status = self.firmware.flight().status();
        FirmwareView {
            holding: status.mode == firmware::flight::FlightMode::Hold,
            position: vec64(&status.estimate.position),
            attitude: quat64(&status.estimate.attitude),
            setpoint: Some([
                vec64(&status.setpoint.position),
                vec64(&status.setpoint.velocity),
                vec64(&status.setpoint.acceleration),
            ]),
            attitude_target: Some((
                quat64(&status.attitude_target.attitude),
                vec64(&status.attitude_target.body_rates),
            )),
        }
    }
}
