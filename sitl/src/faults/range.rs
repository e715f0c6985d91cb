//! The range-ray faults of a run (`ray-miss`, `ray-false-hit`), applied to the cave mission's
//! sweeps of the range array and to the pointed rangefinder's probes.

use super::{Fault, FaultPlan, ScheduledFault};
use firmware::hal::RangeScan;
use firmware::planning::rays::{RAY_DIRECTIONS, RayExtent, ray_steps};
use firmware::planning::voxel::Voxel;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Random-stream id of the range faults, mixed into the run's seed.
const RANGE_STREAM: u64 = 0x4a7e_0f17;

/// The range-ray faults of a run.
#[derive(Debug, Clone)]
pub struct RangeFaults {
    faults: Vec<ScheduledFault>,
    rng: Pcg64Mcg,
}

impl Default for RangeFaults {
    fn default() -> Self {
        FaultPlan::NONE.range_faults(0)
    }
}

impl RangeFaults {
    /// The range-ray faults `faults`, realised from `seed`.
    pub(super) fn new(faults: Vec<ScheduledFault>, seed: u64) -> Self {
        RangeFaults {
            faults,
            rng: Pcg64Mcg::seed_from_u64(seed ^ RANGE_STREAM),
        }
    }

    /// Whether there is no range fault.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// Probabilities of a miss and of a false hit at `time_us` (the largest of each kind).
    fn probabilities(&self, time_us: u64) -> (f64, f64) {
        let (mut miss, mut false_hit) = (0.0f64, 0.0f64);
        for f in self.faults.iter().filter(|f| f.active(time_us)) {
            match f.fault {
                Fault::RayMiss { probability } => miss = miss.max(probability),
                Fault::RayFalseHit { probability } => false_hit = false_hit.max(probability),
                _ => {}
            }
        }
        (miss, false_hit)
    }

    /// Applies the faults to a sweep of the 26 rays of `max_range_m`: a hit becomes clear to
    /// the maximum range; a clear ray that saw at least one group becomes a hit on one of
    /// its groups, drawn uniformly.
    pub fn corrupt_scan(&mut self, scan: &mut RangeScan, time_us: u64, max_range_m: f32) {
        let (miss, false_hit) = self.probabilities(time_us);
        if miss == 0.0 && false_hit == 0.0 {
            return;
        }
        for (reading, direction) in scan.rays.iter_mut().zip(RAY_DIRECTIONS) {
            let steps = ray_steps(direction, max_range_m);
            match RayExtent::from_reading(*reading, direction, steps) {
                Some(RayExtent::Hit { .. }) if self.rng.random_bool(miss) => {
                    *reading = RayExtent::Clear { last_group: steps }.to_reading(direction);
                }
                Some(RayExtent::Clear { last_group })
                    if last_group >= 1 && self.rng.random_bool(false_hit) =>
                {
                    let group = self.rng.random_range(1..=last_group);
                    *reading = RayExtent::Hit { group }.to_reading(direction);
                }
                _ => {}
            }
        }
    }

    /// Applies the faults to the pointed rangefinder's probe of an edge whose voxels, from
    /// the start, are `path`: an obstacle found is missed; a clear edge reports one of its
    /// voxels after the start, drawn uniformly.
    pub fn corrupt_probe(
        &mut self,
        found: Option<Voxel>,
        path: &[Voxel],
        time_us: u64,
    ) -> Option<Voxel> {
        let (miss, false_hit) = self.probabilities(time_us);
        match found {
            Some(_) if miss > 0.0 && self.rng.random_bool(miss) => None,
            None if path.len() > 1 && false_hit > 0.0 && self.rng.random_bool(false_hit) => {
                let k = self.rng.random_range(1..path.len());
                path.get(k).copied()
            }
            other => other,
        }
    }
}
