//! Failsafes (issue 6, item 2; docs/reliability.md, section "Failsafes").
//!
//! A pure monitor: fed the sensor frames, the estimate, the energy drawn and the conditions
//! the mission and link layers report, it screens out implausible samples and says which
//! failsafes are active. It does no IO and commands nothing: the flight stack holds when a
//! failsafe asks for a hold, the autopilot and the link vehicle return toward the start, and
//! the link reports every change over STATUSTEXT and HEARTBEAT.

use crate::estimator::NavigationEstimate;
use crate::hal::{BatterySample, ImuSample, OdometrySample, RangeReading, RangeScan, SensorFrame};
use shared::Medium;

mod stale;
use stale::Repeats;
pub use stale::{
    DEPTH_STALE_MIN_M, DEPTH_STALE_REPEATS, IMU_STALE_REPEATS, ODOMETRY_STALE_REPEATS, StaleCounts,
};

/// Largest plausible angular rate, rad/s: 2000 deg/s, the widest full scale of the MEMS
/// gyroscopes flight controllers carry (ICM-42688-P, BMI088 datasheets).
pub const GYRO_LIMIT: f32 = 34.9;
/// Largest plausible specific force, m/s^2: 16 g, the ICM-42688-P accelerometer full scale.
pub const ACCEL_LIMIT: f32 = 16.0 * 9.806_65;
/// Lowest plausible depth, m: the sensor reads about 0 in air; 1 m of water is 98 hPa, twice
/// the weather's swing of the air pressure.
pub const DEPTH_MIN: f32 = -1.0;
/// Deepest plausible depth, m: 30 bar absolute (MS5837-30BA full scale) is about 290 m.
pub const DEPTH_MAX: f32 = 300.0;
/// Largest plausible odometry coordinate, m: ten times the longest cave of the campaign.
pub const ODOMETRY_POSITION_LIMIT: f32 = 1.0e4;
/// Largest plausible odometry speed, m/s: four times the highest cruise-speed parameter.
pub const ODOMETRY_SPEED_LIMIT: f32 = 20.0;
/// Longest plausible range reading, m (long-range time-of-flight lidars).
pub const RANGE_DISTANCE_MAX: f32 = 100.0;
/// Highest plausible bus voltage, V: 1.5 times the 6S battery's nominal voltage.
pub const BATTERY_VOLTAGE_MAX: f32 = 1.5 * shared::motor::BATTERY_VOLTAGE as f32;
/// Largest plausible bus current either way, A: 1.5 times four motors at their limit.
pub const BATTERY_CURRENT_LIMIT: f32 = 1.5 * 4.0 * shared::motor::MOTOR_CURRENT_LIMIT as f32;

/// No accepted IMU sample for this long is an IMU loss, us (50 missed 1 kHz samples).
pub const IMU_TIMEOUT_US: u64 = 50_000;
/// No accepted odometry sample for this long is an odometry loss, us (25 missed at 50 Hz).
pub const ODOMETRY_TIMEOUT_US: u64 = 500_000;
/// No accepted depth sample for this long, under water, is a depth loss, us.
pub const DEPTH_TIMEOUT_US: u64 = 500_000;
/// Odometry older than this no longer gives the accelerometer its reference acceleration, us
/// (five 50 Hz samples): the attitude then runs on the gyro alone
/// (`Estimator::set_accelerometer_reference`).
pub const ACCELERATION_REFERENCE_AGE_US: u64 = 100_000;
/// A lost sensor counts as back once it has delivered for this long without a gap, us.
pub const RECOVERY_US: u64 = 1_000_000;
/// "Sample rejected" stays reported this long after the last rejection, us.
pub const REJECTION_REPORT_US: u64 = 1_000_000;

/// Odometry position innovation (odometry minus the IMU-propagated estimate) above which the
/// sample is gated out, m: 100 odometry sigmas, far above a 20 ms prediction's error.
pub const ODOMETRY_POSITION_GATE_M: f32 = 1.0;
/// Odometry velocity innovation above which the sample is gated out, m/s (50 sigmas).
pub const ODOMETRY_VELOCITY_GATE: f32 = 1.0;
/// Consecutive gated odometry samples that declare the estimator diverged (0.1 s at 50 Hz).
pub const GATED_SAMPLES_TO_DIVERGE: u32 = 5;
/// Deviation of the attitude quaternion's norm from 1 that declares divergence (the
/// estimator renormalises every step, so only a numerical fault gets here).
pub const QUATERNION_NORM_TOLERANCE: f32 = 1.0e-3;
/// Position standard deviation of the Kalman filter above which the estimate is diverged, m.
pub const POSITION_SIGMA_LIMIT_M: f32 = 2.0;

/// One failsafe condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Failsafe {
    /// A sample was non-finite or outside its plausible range within the last
    /// [`REJECTION_REPORT_US`] (it was dropped, not fused).
    SampleRejected = 0,
    /// No accepted IMU sample for [`IMU_TIMEOUT_US`].
    ImuLost = 1,
    /// No accepted odometry sample for [`ODOMETRY_TIMEOUT_US`].
    OdometryLost = 2,
    /// Under water, no accepted depth sample for [`DEPTH_TIMEOUT_US`].
    DepthLost = 3,
    /// Odometry and the integrated IMU disagree, or the estimate is numerically unsound.
    EstimatorDiverged = 4,
    /// The energy drawn reached the turn-around point of [`FailsafeParams::energy_reserve`].
    EnergyReserve = 5,
    /// The planner found no path to the goal.
    PlannerNoPath = 6,
    /// A planner container is full.
    PlannerFull = 7,
    /// No ground station heartbeat for [`FailsafeParams::gcs_timeout_s`].
    GcsLost = 8,
    /// The gyro-propagated attitude disagrees with the accelerometer's specific-force
    /// direction (`crate::estimator::Estimator::gyro_inconsistent`): a gyro bias step, or an
    /// attitude a faulty gyro carried away. The estimator re-learns the bias with boosted
    /// gains meanwhile.
    ImuInconsistent = 9,
}

/// What a failsafe asks the vehicle to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Reaction {
    /// Carry on.
    Continue,
    /// Fly back toward the start.
    ReturnToStart,
    /// Hold where the vehicle is: hover in air, hold depth (and the estimated position) in
    /// water.
    Hold,
}

/// How serious a failsafe is (HEARTBEAT `system_status`, STATUSTEXT severity).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Alarm {
    /// The vehicle flies its documented reaction (MAV_STATE_CRITICAL).
    Critical,
    /// Attitude or position control itself is in doubt (MAV_STATE_EMERGENCY).
    Emergency,
}

impl Failsafe {
    /// Every failsafe, in bit order.
    pub const ALL: [Failsafe; 10] = [
        Failsafe::SampleRejected,
        Failsafe::ImuLost,
        Failsafe::OdometryLost,
        Failsafe::DepthLost,
        Failsafe::EstimatorDiverged,
        Failsafe::EnergyReserve,
        Failsafe::PlannerNoPath,
        Failsafe::PlannerFull,
        Failsafe::GcsLost,
        Failsafe::ImuInconsistent,
    ];

    /// The failsafe's name, as mission outcomes print it (`crate::outcome`).
    pub fn name(self) -> &'static str {
        match self {
            Failsafe::SampleRejected => "sample rejected",
            Failsafe::ImuLost => "imu lost",
            Failsafe::OdometryLost => "odometry lost",
            Failsafe::DepthLost => "depth lost",
            Failsafe::EstimatorDiverged => "estimator diverged",
            Failsafe::EnergyReserve => "energy reserve",
            Failsafe::PlannerNoPath => "planner no path",
            Failsafe::PlannerFull => "planner full",
            Failsafe::GcsLost => "gcs lost",
            Failsafe::ImuInconsistent => "imu inconsistent",
        }
    }

    /// The reaction; the ground link's is a parameter.
    pub fn reaction(self, params: &FailsafeParams) -> Reaction {
        match self {
            Failsafe::SampleRejected => Reaction::Continue,
            Failsafe::ImuLost
            | Failsafe::OdometryLost
            | Failsafe::DepthLost
            | Failsafe::EstimatorDiverged
            | Failsafe::ImuInconsistent => Reaction::Hold,
            Failsafe::EnergyReserve | Failsafe::PlannerNoPath | Failsafe::PlannerFull => {
                Reaction::ReturnToStart
            }
            Failsafe::GcsLost => match params.gcs_action {
                GcsLossAction::Continue => Reaction::Continue,
                GcsLossAction::Hold => Reaction::Hold,
                GcsLossAction::ReturnToStart => Reaction::ReturnToStart,
            },
        }
    }

    /// How serious it is.
    pub fn alarm(self) -> Alarm {
        match self {
            Failsafe::ImuLost | Failsafe::EstimatorDiverged => Alarm::Emergency,
            _ => Alarm::Critical,
        }
    }

    /// STATUSTEXT on entry.
    pub fn entry_text(self) -> &'static str {
        match self {
            Failsafe::SampleRejected => "failsafe: implausible sensor sample rejected",
            Failsafe::ImuLost => "failsafe: imu lost, holding",
            Failsafe::OdometryLost => "failsafe: odometry lost, holding",
            Failsafe::DepthLost => "failsafe: depth lost, holding",
            Failsafe::EstimatorDiverged => "failsafe: estimator diverged, holding",
            Failsafe::EnergyReserve => "failsafe: energy reserve, returning to start",
            Failsafe::PlannerNoPath => "failsafe: no path, returning to start",
            Failsafe::PlannerFull => "failsafe: planner full, returning to start",
            Failsafe::GcsLost => "failsafe: gcs link lost",
            Failsafe::ImuInconsistent => "failsafe: imu inconsistent, holding",
        }
    }

    /// STATUSTEXT on exit.
    pub fn exit_text(self) -> &'static str {
        match self {
            Failsafe::SampleRejected => "failsafe cleared: sensor samples plausible",
            Failsafe::ImuLost => "failsafe cleared: imu back",
            Failsafe::OdometryLost => "failsafe cleared: odometry back",
            Failsafe::DepthLost => "failsafe cleared: depth back",
            Failsafe::EstimatorDiverged => "failsafe cleared: estimator consistent",
            Failsafe::EnergyReserve => "failsafe cleared: energy reserve",
            Failsafe::PlannerNoPath => "failsafe cleared: path found",
            Failsafe::PlannerFull => "failsafe cleared: planner has room",
            Failsafe::GcsLost => "failsafe cleared: gcs link back",
            Failsafe::ImuInconsistent => "failsafe cleared: imu consistent",
        }
    }

    fn bit(self) -> u16 {
        1 << (self as u8)
    }
}

/// A set of active failsafes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FailsafeSet(u16);

impl FailsafeSet {
    /// No failsafe.
    pub const EMPTY: FailsafeSet = FailsafeSet(0);

    /// Whether `kind` is active.
    pub fn contains(self, kind: Failsafe) -> bool {
        self.0 & kind.bit() != 0
    }

    /// The set with `kind` active or not.
    pub fn with(self, kind: Failsafe, active: bool) -> FailsafeSet {
        if active {
            FailsafeSet(self.0 | kind.bit())
        } else {
            FailsafeSet(self.0 & !kind.bit())
        }
    }

    /// True when nothing is active.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The active failsafes, in bit order.
    pub fn iter(self) -> impl Iterator<Item = Failsafe> {
        Failsafe::ALL.into_iter().filter(move |&k| self.contains(k))
    }

    /// The strongest reaction asked for (a hold beats a return: without sensors the vehicle
    /// cannot navigate home).
    pub fn reaction(self, params: &FailsafeParams) -> Reaction {
        self.iter()
            .map(|k| k.reaction(params))
            .max()
            .unwrap_or(Reaction::Continue)
    }

    /// The most serious alarm, if any failsafe is active.
    pub fn alarm(self) -> Option<Alarm> {
        self.iter().map(Failsafe::alarm).max()
    }

    /// Failsafes active in `self` but not in `before`.
    pub fn entered_since(self, before: FailsafeSet) -> FailsafeSet {
        FailsafeSet(self.0 & !before.0)
    }

    /// Failsafes active in `self` or in `other`.
    pub fn union(self, other: FailsafeSet) -> FailsafeSet {
        FailsafeSet(self.0 | other.0)
    }
}

/// What the vehicle does when the ground station link is lost (`FS_GCS_ACTION`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GcsLossAction {
    /// Go on with the autonomous mission (caves have no link): 0.
    Continue = 0,
    /// Hold: 1.
    Hold = 1,
    /// Return toward the start: 2.
    ReturnToStart = 2,
}

impl GcsLossAction {
    /// The action of a parameter value (an exact 0, 1 or 2).
    pub fn from_param(value: f32) -> Option<GcsLossAction> {
        [
            GcsLossAction::Continue,
            GcsLossAction::Hold,
            GcsLossAction::ReturnToStart,
        ]
        .into_iter()
        .find(|&a| a as u8 as f32 == value)
    }
}

/// Failsafe parameters (the `FS_` entries of the parameter protocol).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeParams {
    /// Usable battery energy, J (`FS_BATT_ENERGY`).
    pub battery_energy_j: f32,
    /// Fraction of the battery kept in reserve at the end of the return (`FS_ENERGY_RES`).
    pub energy_reserve: f32,
    /// Ground station heartbeat timeout, s (`FS_GCS_TIMEOUT`).
    pub gcs_timeout_s: f32,
    /// Reaction to a lost ground station (`FS_GCS_ACTION`).
    pub gcs_action: GcsLossAction,
}

impl Default for FailsafeParams {
    /// The paper's battery (shared::motor::BATTERY_ENERGY), the cave divers' rule of thirds
    /// (a third out, a third back, a third in reserve), ArduPilot's 5 s FS_GCS_TIMEOUT, and
    /// "continue": a cave has no link.
    fn default() -> Self {
        FailsafeParams {
            battery_energy_j: shared::motor::BATTERY_ENERGY as f32,
            energy_reserve: 1.0 / 3.0,
            gcs_timeout_s: 5.0,
            gcs_action: GcsLossAction::Continue,
        }
    }
}

impl FailsafeParams {
    /// Energy drawn at which the vehicle turns back, J: the way back costs about what the way
    /// out did, and the reserve must be left at the end, so the turn is at
    /// `(1 - reserve) / 2` of the battery.
    pub fn turn_around_energy_j(&self) -> f32 {
        0.5 * (1.0 - self.energy_reserve) * self.battery_energy_j
    }
}

/// Whether the ground station link is lost: a ground station was heard (its last HEARTBEAT
/// at `last_heartbeat_us`) and has been silent for longer than the timeout. A vehicle that
/// never heard one (a cave mission started on the bench) has no link to lose.
pub fn gcs_lost(last_heartbeat_us: Option<u64>, now_us: u64, params: &FailsafeParams) -> bool {
    let timeout_us = (params.gcs_timeout_s.max(0.0) * 1.0e6) as u64;
    last_heartbeat_us.is_some_and(|t| now_us.saturating_sub(t) > timeout_us)
}

/// Samples rejected so far, per sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RejectionCounts {
    /// IMU samples.
    pub imu: u32,
    /// Depth samples.
    pub depth: u32,
    /// Odometry samples (implausible, or gated out by the innovation check).
    pub odometry: u32,
    /// Battery monitor samples.
    pub battery: u32,
    /// Range rays.
    pub range_rays: u32,
}

/// A sensor of the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sensor {
    /// Gyroscope and accelerometer.
    Imu,
    /// Pressure depth.
    Depth,
    /// Odometry.
    Odometry,
    /// Battery monitor.
    Battery,
    /// Range array.
    Range,
}

/// Number of [`Sensor`]s (the length of the per-sensor rejection times).
const SENSOR_COUNT: usize = 5;

/// What to do with an odometry sample that passed the plausibility screen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OdometryUse {
    /// Fuse it (Kalman update).
    Fuse,
    /// Reset position and velocity to it: the first sample after a loss (dead reckoning has
    /// drifted), or the sample that declared divergence (odometry is the only absolute
    /// source).
    Reset,
    /// Drop it: its innovation is beyond the gate.
    Reject,
}

/// When one sensor last delivered, and since when without a gap.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct SensorClock {
    last_us: Option<u64>,
    streak_since_us: u64,
}

impl SensorClock {
    fn accept(&mut self, now_us: u64, timeout_us: u64) {
        if !self.fresh(now_us, timeout_us) {
            self.streak_since_us = now_us;
        }
        self.last_us = Some(now_us);
    }

    fn fresh(&self, now_us: u64, timeout_us: u64) -> bool {
        self.last_us
            .is_some_and(|t| now_us.saturating_sub(t) <= timeout_us)
    }

    /// Lost when silent beyond the timeout; once lost, until fresh for [`RECOVERY_US`]. A
    /// sensor never heard is lost only when `required_from_boot`.
    fn lost(&self, now_us: u64, timeout_us: u64, was_lost: bool, required_from_boot: bool) -> bool {
        match self.last_us {
            None => required_from_boot,
            Some(_) if !self.fresh(now_us, timeout_us) => true,
            Some(_) => was_lost && now_us.saturating_sub(self.streak_since_us) < RECOVERY_US,
        }
    }
}

/// What the monitor is told each tick besides the frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorInputs<'a> {
    /// Medium from the depth sensor.
    pub medium: Medium,
    /// The estimate after this tick's fusion.
    pub estimate: &'a NavigationEstimate,
    /// Largest position standard deviation of the Kalman filter, m, once it runs.
    pub position_sigma_m: Option<f32>,
    /// Energy drawn according to the power monitor, J.
    pub energy_consumed_j: f32,
    /// Whether the estimator's gyro-consistency monitor finds the gyro inconsistent.
    pub imu_inconsistent: bool,
    /// Failsafe parameters.
    pub params: &'a FailsafeParams,
}

/// The failsafe monitor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FailsafeMonitor {
    active: FailsafeSet,
    /// Every failsafe active at some time since boot (the flight's record).
    entered: FailsafeSet,
    reported: FailsafeSet,
    now_us: u64,
    rejected: RejectionCounts,
    last_rejection_us: Option<u64>,
    last_rejection: [Option<u64>; SENSOR_COUNT],
    imu: SensorClock,
    odometry: SensorClock,
    depth: SensorClock,
    gated_in_a_row: u32,
    diverged_since_us: Option<u64>,
    energy_reserve_reached: bool,
    stale_check: bool,
    stale: StaleCounts,
    imu_repeats: Repeats<6>,
    odometry_repeats: Repeats<6>,
    depth_repeats: Repeats<1>,
}

fn finite(values: &[f32]) -> bool {
    values.iter().all(|v| v.is_finite())
}

fn norm(v: &[f32; 3]) -> f32 {
    libm::sqrtf(v.iter().map(|c| c * c).sum())
}

fn within(v: &[f32; 3], limit: f32) -> bool {
    finite(v) && norm(v) <= limit
}

/// Whether an IMU sample is finite and within the sensors' full scale.
pub fn imu_plausible(imu: &ImuSample) -> bool {
    within(&imu.gyro, GYRO_LIMIT) && within(&imu.accel, ACCEL_LIMIT)
}

/// Whether a depth is finite and within [`DEPTH_MIN`]..[`DEPTH_MAX`].
pub fn depth_plausible(depth: f32) -> bool {
    (DEPTH_MIN..=DEPTH_MAX).contains(&depth)
}

/// Whether an odometry sample is finite and within the position and speed limits.
pub fn odometry_plausible(odometry: &OdometrySample) -> bool {
    finite(&odometry.position)
        && odometry
            .position
            .iter()
            .all(|c| c.abs() <= ODOMETRY_POSITION_LIMIT)
        && within(&odometry.velocity, ODOMETRY_SPEED_LIMIT)
}

/// Whether a battery sample is finite and within the voltage and current limits.
pub fn battery_plausible(battery: &BatterySample) -> bool {
    (0.0..=BATTERY_VOLTAGE_MAX).contains(&battery.voltage)
        && (-BATTERY_CURRENT_LIMIT..=BATTERY_CURRENT_LIMIT).contains(&battery.current)
}

/// Whether a range reading is a finite distance within 0..[`RANGE_DISTANCE_MAX`].
pub fn ray_plausible(ray: &RangeReading) -> bool {
    (0.0..=RANGE_DISTANCE_MAX).contains(&ray.distance)
}

/// Whether an estimate is numerically sound: finite, a unit attitude quaternion (within
/// [`QUATERNION_NORM_TOLERANCE`]) and a position uncertainty within [`POSITION_SIGMA_LIMIT_M`].
pub fn estimate_sound(estimate: &NavigationEstimate, position_sigma_m: Option<f32>) -> bool {
    let (q, p, v) = (&estimate.attitude, &estimate.position, &estimate.velocity);
    let q_norm = libm::sqrtf(q.w * q.w + q.i * q.i + q.j * q.j + q.k * q.k);
    finite(&[q_norm, p.x, p.y, p.z, v.x, v.y, v.z])
        && (q_norm - 1.0).abs() <= QUATERNION_NORM_TOLERANCE
        && position_sigma_m.is_none_or(|s| s <= POSITION_SIGMA_LIMIT_M)
}

impl FailsafeMonitor {
    /// A monitor that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// The active failsafes.
    pub fn active(&self) -> FailsafeSet {
        self.active
    }

    /// Every failsafe that was active at some time since boot, however briefly (the record
    /// a soak or an onboard log reads after the flight).
    pub fn entered(&self) -> FailsafeSet {
        self.entered
    }

    /// Time since the last accepted IMU sample, us (`None` before the first).
    pub fn imu_silent_us(&self) -> Option<u64> {
        self.imu.last_us.map(|t| self.now_us.saturating_sub(t))
    }

    /// Stale samples dropped so far.
    pub fn stale(&self) -> StaleCounts {
        self.stale
    }

    /// Turns the stale-sample check on or off: the flight stack runs it while armed. On the
    /// stand a simulator's noise-free sensors (`sitl --ideal-sensors`) repeat every sample of a
    /// vehicle at rest; no real sensor does, and in flight neither does a simulated one.
    pub fn set_stale_check(&mut self, on: bool) {
        self.stale_check = on;
        if !on {
            self.imu_repeats = Repeats::default();
            self.odometry_repeats = Repeats::default();
            self.depth_repeats = Repeats::default();
        }
    }

    /// Samples rejected so far.
    pub fn rejected(&self) -> RejectionCounts {
        self.rejected
    }

    /// Whether `sensor` delivered no rejected sample within [`REJECTION_REPORT_US`] (SYS_STATUS
    /// health; freshness is the link's own check).
    pub fn plausible(&self, sensor: Sensor) -> bool {
        self.last_rejection
            .get(sensor as usize)
            .copied()
            .flatten()
            .is_none_or(|t| self.now_us.saturating_sub(t) > REJECTION_REPORT_US)
    }

    fn reject(&mut self, sensor: Sensor) {
        self.last_rejection_us = Some(self.now_us);
        if let Some(slot) = self.last_rejection.get_mut(sensor as usize) {
            *slot = Some(self.now_us);
        }
        let counts = &mut self.rejected;
        let counter = match sensor {
            Sensor::Imu => &mut counts.imu,
            Sensor::Depth => &mut counts.depth,
            Sensor::Odometry => &mut counts.odometry,
            Sensor::Battery => &mut counts.battery,
            Sensor::Range => &mut counts.range_rays,
        };
        *counter = counter.saturating_add(1);
    }

    /// The frame with every implausible or stale sample removed (counted); notes the
    /// accepted ones.
    pub fn screen(&mut self, frame: &SensorFrame) -> SensorFrame {
        self.now_us = frame.time_us;
        let now = frame.time_us;
        let frame = &self.drop_stale(frame);
        let mut clean = *frame;
        if let Some(imu) = &frame.imu {
            if imu_plausible(imu) {
                self.imu.accept(now, IMU_TIMEOUT_US);
            } else {
                clean.imu = None;
                self.reject(Sensor::Imu);
            }
        }
        if let Some(depth) = frame.depth {
            if depth_plausible(depth) {
                self.depth.accept(now, DEPTH_TIMEOUT_US);
            } else {
                clean.depth = None;
                self.reject(Sensor::Depth);
            }
        }
        if let Some(odometry) = &frame.odometry
            && !odometry_plausible(odometry)
        {
            clean.odometry = None;
            self.reject(Sensor::Odometry);
        }
        if let Some(battery) = &frame.battery
            && !battery_plausible(battery)
        {
            clean.battery = None;
            self.reject(Sensor::Battery);
        }
        if let Some(scan) = &frame.range {
            clean.range = Some(self.screen_scan(scan));
        }
        clean
    }

    /// The scan with every implausible ray replaced by a NaN reading, which the mapper
    /// ignores (`planning::rays`), each counted.
    pub fn screen_scan(&mut self, scan: &RangeScan) -> RangeScan {
        let mut clean = *scan;
        for ray in clean.rays.iter_mut() {
            if !ray_plausible(ray) {
                *ray = RangeReading {
                    distance: f32::NAN,
                    hit: false,
                };
                self.reject(Sensor::Range);
            }
        }
        clean
    }

    /// The innovation check of a plausible odometry sample against the IMU-propagated
    /// estimate (`None` before the filter runs: the sample initialises it).
    pub fn gate_odometry(
        &mut self,
        odometry: &OdometrySample,
        estimate: Option<&NavigationEstimate>,
    ) -> OdometryUse {
        let now = self.now_us;
        let returning = !self.odometry.fresh(now, ODOMETRY_TIMEOUT_US);
        let decision = match estimate {
            None => OdometryUse::Fuse,
            Some(_) if returning => OdometryUse::Reset,
            Some(e) => {
                let position = [
                    odometry.position[0] - e.position.x,
                    odometry.position[1] - e.position.y,
                    odometry.position[2] - e.position.z,
                ];
                let velocity = [
                    odometry.velocity[0] - e.velocity.x,
                    odometry.velocity[1] - e.velocity.y,
                    odometry.velocity[2] - e.velocity.z,
                ];
                let consistent = within(&position, ODOMETRY_POSITION_GATE_M)
                    && within(&velocity, ODOMETRY_VELOCITY_GATE);
                if consistent {
                    self.gated_in_a_row = 0;
                    OdometryUse::Fuse
                } else {
                    self.gated_in_a_row = self.gated_in_a_row.saturating_add(1);
                    self.reject(Sensor::Odometry);
                    if self.gated_in_a_row >= GATED_SAMPLES_TO_DIVERGE {
                        self.gated_in_a_row = 0;
                        self.diverged_since_us = Some(now);
                        OdometryUse::Reset
                    } else {
                        OdometryUse::Reject
                    }
                }
            }
        };
        if decision != OdometryUse::Reject {
            self.odometry.accept(now, ODOMETRY_TIMEOUT_US);
        }
        decision
    }

    /// Sets a condition only the mission or link layer can see ([`Failsafe::PlannerNoPath`],
    /// [`Failsafe::PlannerFull`], [`Failsafe::GcsLost`]); other kinds are the monitor's own and
    /// are left alone.
    pub fn report(&mut self, kind: Failsafe, active: bool) {
        if matches!(
            kind,
            Failsafe::PlannerNoPath | Failsafe::PlannerFull | Failsafe::GcsLost
        ) {
            self.reported = self.reported.with(kind, active);
            self.active = self.active.with(kind, active);
            self.entered = self.entered.union(self.active);
        }
    }

    /// Re-evaluates every condition after the tick's fusion; returns the active set.
    pub fn update(&mut self, inputs: &MonitorInputs<'_>) -> FailsafeSet {
        let now = self.now_us;
        let was = self.active;
        let rejected = self
            .last_rejection_us
            .is_some_and(|t| now.saturating_sub(t) <= REJECTION_REPORT_US);
        let imu_lost = self
            .imu
            .lost(now, IMU_TIMEOUT_US, was.contains(Failsafe::ImuLost), false);
        let odometry_lost = self.odometry.lost(
            now,
            ODOMETRY_TIMEOUT_US,
            was.contains(Failsafe::OdometryLost),
            false,
        );
        let depth_lost = inputs.medium == Medium::Water
            && self.depth.lost(
                now,
                DEPTH_TIMEOUT_US,
                was.contains(Failsafe::DepthLost),
                true,
            );
        if !estimate_sound(inputs.estimate, inputs.position_sigma_m) {
            self.diverged_since_us = Some(now);
        }
        let diverged = self
            .diverged_since_us
            .is_some_and(|t| now.saturating_sub(t) < RECOVERY_US);
        self.energy_reserve_reached |=
            inputs.energy_consumed_j >= inputs.params.turn_around_energy_j();
        self.active = self
            .reported
            .with(Failsafe::SampleRejected, rejected)
            .with(Failsafe::ImuLost, imu_lost)
            .with(Failsafe::OdometryLost, odometry_lost)
            .with(Failsafe::DepthLost, depth_lost)
            .with(Failsafe::EstimatorDiverged, diverged)
            .with(Failsafe::EnergyReserve, self.energy_reserve_reached)
            .with(Failsafe::ImuInconsistent, inputs.imu_inconsistent);
        self.entered = self.entered.union(self.active);
        self.active
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests;
