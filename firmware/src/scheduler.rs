//! Fixed-rate loop scheduling from one tick counter (design brief section 2).
//!
//! The board (a timer interrupt) or the simulator (lockstep) ticks at the base rate; every
//! loop runs on ticks that are multiples of its divider, so loop phases are deterministic
//! and no loop ever waits for another.

/// Loop rates, Hz. Each must divide the base rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoopRates {
    /// Tick rate: IMU sampling and estimator prediction.
    pub base_hz: u32,
    /// Attitude controller and mixer.
    pub attitude_hz: u32,
    /// Position controller.
    pub position_hz: u32,
    /// Trajectory generation and navigation.
    pub navigation_hz: u32,
    /// Mapping and planning (bounded work per tick).
    pub planning_hz: u32,
}

impl Default for LoopRates {
    fn default() -> Self {
        LoopRates {
            base_hz: 1000,
            attitude_hz: 1000,
            position_hz: 250,
            navigation_hz: 50,
            planning_hz: 10,
        }
    }
}

/// A rate that does not divide the base rate, or is zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RateError {
    /// The offending rate, Hz.
    pub rate_hz: u32,
    /// The base rate, Hz.
    pub base_hz: u32,
}

impl core::fmt::Display for RateError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "loop rate {} Hz is zero, above or not a divisor of the base rate {} Hz",
            self.rate_hz, self.base_hz
        )
    }
}

/// Which loops run on this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DueLoops {
    /// Attitude and mixer.
    pub attitude: bool,
    /// Position controller.
    pub position: bool,
    /// Navigation / trajectory.
    pub navigation: bool,
    /// Mapping and planning.
    pub planning: bool,
}

/// Tick counter with one divider per loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scheduler {
    rates: LoopRates,
    dividers: [u32; 4],
    tick: u64,
}

impl Scheduler {
    /// A scheduler for `rates`, or the first rate that does not divide the base rate.
    pub fn new(rates: LoopRates) -> Result<Self, RateError> {
        let mut dividers = [1u32; 4];
        let loops = [
            rates.attitude_hz,
            rates.position_hz,
            rates.navigation_hz,
            rates.planning_hz,
        ];
        for (d, rate) in dividers.iter_mut().zip(loops) {
            if rate == 0
                || rates.base_hz == 0
                || rate > rates.base_hz
                || !rates.base_hz.is_multiple_of(rate)
            {
                return Err(RateError {
                    rate_hz: rate,
                    base_hz: rates.base_hz,
                });
            }
            *d = rates.base_hz / rate;
        }
        Ok(Scheduler {
            rates,
            dividers,
            tick: 0,
        })
    }

    /// The configured rates.
    pub fn rates(&self) -> &LoopRates {
        &self.rates
    }

    /// Ticks elapsed.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Seconds per base tick.
    pub fn base_period(&self) -> f32 {
        1.0 / self.rates.base_hz as f32
    }

    /// Period of a loop with `divider` base ticks, s.
    fn period(&self, divider: u32) -> f32 {
        divider as f32 / self.rates.base_hz as f32
    }

    /// Attitude-loop period, s.
    pub fn attitude_period(&self) -> f32 {
        self.period(self.dividers[0])
    }

    /// Position-loop period, s.
    pub fn position_period(&self) -> f32 {
        self.period(self.dividers[1])
    }

    /// Navigation-loop period, s.
    pub fn navigation_period(&self) -> f32 {
        self.period(self.dividers[2])
    }

    /// Planning-loop period, s.
    pub fn planning_period(&self) -> f32 {
        self.period(self.dividers[3])
    }

    /// The loops due on the current tick; then advances to the next tick. The control loops
    /// run on the first tick of their period; planning on the last, after the control loops
    /// of its period have run (the planning tick of the autopilot: `crate::autopilot`).
    pub fn advance(&mut self) -> DueLoops {
        let due = |d: u32| self.tick.is_multiple_of(u64::from(d));
        let last_of_period = |d: u32| self.tick.wrapping_add(1).is_multiple_of(u64::from(d));
        let loops = DueLoops {
            attitude: due(self.dividers[0]),
            position: due(self.dividers[1]),
            navigation: due(self.dividers[2]),
            planning: last_of_period(self.dividers[3]),
        };
        self.tick = self.tick.wrapping_add(1);
        loops
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_rates_run_each_loop_at_its_rate() {
        let mut s = Scheduler::new(LoopRates::default()).unwrap_or_else(|e| panic!("{e:?}"));
        let mut counts = [0u32; 4];
        for _ in 0..1000 {
            let d = s.advance();
            counts[0] += d.attitude as u32;
            counts[1] += d.position as u32;
            counts[2] += d.navigation as u32;
            counts[3] += d.planning as u32;
        }
        assert_eq!(counts, [1000, 250, 50, 10]);
        assert!((s.position_period() - 0.004).abs() < 1e-9);
    }

    #[test]
    fn planning_runs_on_the_last_tick_of_its_period() {
        let mut s = Scheduler::new(LoopRates::default()).unwrap_or_else(|e| panic!("{e:?}"));
        let mut due = [0u64; 3];
        let mut n = 0;
        for tick in 0..300u64 {
            if s.advance().planning {
                due[n] = tick;
                n += 1;
            }
        }
        assert_eq!((n, due), (3, [99, 199, 299]));
    }

    #[test]
    fn rates_that_do_not_divide_the_base_are_refused() {
        let bad = LoopRates {
            position_hz: 300,
            ..LoopRates::default()
        };
        assert_eq!(
            Scheduler::new(bad),
            Err(RateError {
                rate_hz: 300,
                base_hz: 1000
            })
        );
        let zero = LoopRates {
            planning_hz: 0,
            ..LoopRates::default()
        };
        assert!(Scheduler::new(zero).is_err());
    }
}
