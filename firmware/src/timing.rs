//! Measured timing of the control chain on the Cortex-M4F: the one conversion from emulated
//! instructions to cycles of a 168 MHz STM32F405, the 1 kHz tick's budgets, and bounded
//! per-tick statistics (worst case, mean, a fixed-bin histogram for the 99th percentile,
//! overruns) a board keeps without a heap.
//!
//! Under `qemu-system-arm -icount shift=0` the emulator's virtual clock advances exactly 1 ns
//! per guest instruction, so any timer of the emulated board counts instructions,
//! deterministically (QEMU does not model the DWT cycle counter, pipeline, wait states or the
//! flash accelerator). A board reports instructions; everything here that speaks of cycles or
//! microseconds goes through [`CENTICYCLES_PER_INSTRUCTION`], fixed before the first
//! measurement (`docs/qemu.md`, "Timing the control chain").

/// Core clock of the STM32F405 at full speed (HSE 8 MHz, PLL to 168 MHz), Hz.
pub const CPU_HZ: u64 = 168_000_000;

/// Rate of the control chain's base tick, Hz (`LoopRates::default().base_hz`).
pub const TICK_HZ: u64 = 1_000;

/// Cycles in one base tick: the hard deadline, 1 ms at 168 MHz.
pub const TICK_CYCLES: u64 = CPU_HZ / TICK_HZ;

/// Issue 14's goal for the control chain (sensor intake, failsafe monitor, estimator,
/// position, attitude, mixer): a quarter of the tick, us.
pub const CONTROL_CHAIN_BUDGET_US: u64 = 250;

/// The control chain's budget in cycles at [`CPU_HZ`]: 42,000.
pub const CONTROL_CHAIN_BUDGET_CYCLES: u64 = CPU_HZ * CONTROL_CHAIN_BUDGET_US / 1_000_000;

/// Cycles per emulated instruction, in hundredths: 2.00 cycles per instruction.
///
/// Fixed before measuring, and the only conversion every report uses. The Cortex-M4 core
/// issues ALU, multiply and single-precision add/multiply in 1 cycle, but loads take 2
/// (pipelined runs 1 each), taken branches 2-4 (pipeline refill), VFMA 3, push/pop 1 + N, and
/// VDIV/VSQRT 14; compiled float code averages about 1.5 cycles per instruction with
/// zero-wait memory (the floor this project takes). At 168 MHz the flash needs 5 wait
/// states; the ART accelerator hides them for sequential code (a 128-bit prefetch every
/// 6 cycles, 4 Thumb-2 32-bit instructions, about 1.5 cycles each, so no more than the core
/// rate) and for loops inside its 1 KiB instruction cache, but the control chain's hot path is
/// several KiB (the estimator, position and attitude loops, the mixer), so a taken branch to a
/// line not in the cache stalls 6 cycles. One taken branch in 10 instructions, half of them
/// missing, adds 0.3; one VDIV or VSQRT in 100 instructions adds 0.13. Soft-float `f64`
/// routines are instructions and are counted as such. 1.5 + 0.3 + 0.13 is rounded up to 2.0.
pub const CENTICYCLES_PER_INSTRUCTION: u64 = 200;

/// The control chain's budget in instructions at [`CENTICYCLES_PER_INSTRUCTION`]: 21,000.
pub const CONTROL_CHAIN_BUDGET_INSTRUCTIONS: u64 =
    CONTROL_CHAIN_BUDGET_CYCLES * 100 / CENTICYCLES_PER_INSTRUCTION;

/// One tick in instructions at [`CENTICYCLES_PER_INSTRUCTION`]: 84,000.
pub const TICK_INSTRUCTIONS: u64 = TICK_CYCLES * 100 / CENTICYCLES_PER_INSTRUCTION;

/// Width of one histogram bin, instructions (the resolution of the 99th percentile).
pub const HISTOGRAM_BIN_INSTRUCTIONS: u32 = 50;

/// Histogram bins: 0 to 51,200 instructions (2.4 times the budget); the last bin also
/// holds every longer tick (the worst case is kept exactly beside it).
pub const HISTOGRAM_BINS: usize = 1024;

/// Cycles of `instructions` at the fixed conversion, rounded up.
pub const fn cycles(instructions: u64) -> u64 {
    (instructions * CENTICYCLES_PER_INSTRUCTION).div_ceil(100)
}

/// Microseconds at [`CPU_HZ`] of `instructions` at the fixed conversion.
pub fn micros(instructions: u64) -> f32 {
    cycles(instructions) as f32 * 1.0e6 / CPU_HZ as f32
}

/// A free-running measure of elapsed instructions on the board (a timer read under
/// `-icount`).
pub trait Stopwatch {
    /// Starts (or restarts) the measurement.
    fn start(&mut self);
    /// Instructions since the last [`Stopwatch::start`].
    fn elapsed_instructions(&mut self) -> u32;
}

/// The summary of [`TickStats`] the board reports to the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TimingSummary {
    /// Ticks measured.
    pub ticks: u32,
    /// Worst tick, instructions.
    pub worst: u32,
    /// 99th percentile, instructions: the upper edge of the histogram bin that holds it
    /// (at most [`HISTOGRAM_BIN_INSTRUCTIONS`] high, never above the worst case).
    pub p99: u32,
    /// Sum over every tick, instructions (the mean is `sum / ticks`).
    pub sum: u64,
    /// Ticks over [`CONTROL_CHAIN_BUDGET_INSTRUCTIONS`].
    pub overruns: u32,
    /// Ticks over the whole tick, [`TICK_INSTRUCTIONS`] (missed 1 kHz deadlines).
    pub missed: u32,
    /// Worst call of the commander between ticks (a command, or following the goal after a
    /// batch), instructions.
    pub commander_worst: u32,
}

impl TimingSummary {
    /// Mean tick, instructions (0 before the first).
    pub fn mean(&self) -> f64 {
        if self.ticks == 0 {
            0.0
        } else {
            self.sum as f64 / f64::from(self.ticks)
        }
    }
}

/// Per-tick statistics in bounded memory (4 KiB of histogram).
#[derive(Debug, Clone)]
pub struct TickStats {
    summary: TimingSummary,
    bins: [u32; HISTOGRAM_BINS],
}

impl Default for TickStats {
    fn default() -> Self {
        Self::new()
    }
}

impl TickStats {
    /// No tick measured yet.
    pub const fn new() -> Self {
        TickStats {
            summary: TimingSummary {
                ticks: 0,
                worst: 0,
                p99: 0,
                sum: 0,
                overruns: 0,
                missed: 0,
                commander_worst: 0,
            },
            bins: [0; HISTOGRAM_BINS],
        }
    }

    /// Records one tick of `instructions`.
    pub fn record_tick(&mut self, instructions: u32) {
        let s = &mut self.summary;
        s.ticks = s.ticks.saturating_add(1);
        s.sum = s.sum.saturating_add(u64::from(instructions));
        s.worst = s.worst.max(instructions);
        if u64::from(instructions) > CONTROL_CHAIN_BUDGET_INSTRUCTIONS {
            s.overruns = s.overruns.saturating_add(1);
        }
        if u64::from(instructions) > TICK_INSTRUCTIONS {
            s.missed = s.missed.saturating_add(1);
        }
        let bin = (instructions / HISTOGRAM_BIN_INSTRUCTIONS) as usize;
        if let Some(count) = self.bins.get_mut(bin.min(HISTOGRAM_BINS - 1)) {
            *count = count.saturating_add(1);
        }
    }

    /// Records one call of the commander between ticks.
    pub fn record_commander(&mut self, instructions: u32) {
        let s = &mut self.summary;
        s.commander_worst = s.commander_worst.max(instructions);
    }

    /// The figures so far, with the 99th percentile read from the histogram.
    pub fn summary(&self) -> TimingSummary {
        let mut summary = self.summary;
        summary.p99 = self.percentile_99();
        summary
    }

    fn percentile_99(&self) -> u32 {
        let ticks = u64::from(self.summary.ticks);
        if ticks == 0 {
            return 0;
        }
        // The smallest bin at which at least 99 % of the ticks are counted.
        let wanted = (ticks * 99).div_ceil(100);
        let mut counted = 0u64;
        for (index, &count) in self.bins.iter().enumerate() {
            counted += u64::from(count);
            if counted >= wanted {
                if index == HISTOGRAM_BINS - 1 {
                    return self.summary.worst;
                }
                let upper = (index as u32 + 1).saturating_mul(HISTOGRAM_BIN_INSTRUCTIONS);
                return upper.min(self.summary.worst);
            }
        }
        self.summary.worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversion_and_budgets() {
        assert_eq!(TICK_CYCLES, 168_000);
        assert_eq!(CONTROL_CHAIN_BUDGET_CYCLES, 42_000);
        assert_eq!(CONTROL_CHAIN_BUDGET_INSTRUCTIONS, 21_000);
        assert_eq!(TICK_INSTRUCTIONS, 84_000);
        assert_eq!(cycles(21_000), 42_000);
        assert!((micros(21_000) - 250.0).abs() < 1e-3);
    }

    #[test]
    fn statistics_of_known_ticks() {
        let mut stats = TickStats::new();
        assert_eq!(stats.summary(), TimingSummary::default());
        // 990 short ticks, 9 at 10,000 and one over the budget: the 99th percentile is the
        // short ticks' bin, the worst the long one.
        for _ in 0..990 {
            stats.record_tick(1_020);
        }
        for _ in 0..9 {
            stats.record_tick(10_000);
        }
        stats.record_tick(21_001);
        stats.record_commander(5_000);
        stats.record_commander(300);
        let s = stats.summary();
        assert_eq!(s.ticks, 1_000);
        assert_eq!(s.worst, 21_001);
        assert_eq!(s.p99, 1_050);
        assert_eq!(s.sum, 990 * 1_020 + 90_000 + 21_001);
        assert_eq!(s.overruns, 1);
        assert_eq!(s.missed, 0);
        assert_eq!(s.commander_worst, 5_000);
        assert!((s.mean() - s.sum as f64 / 1_000.0).abs() < 1e-9);
    }

    #[test]
    fn long_ticks_land_in_the_last_bin_and_p99_never_exceeds_the_worst() {
        let mut stats = TickStats::new();
        stats.record_tick(90_000);
        let s = stats.summary();
        assert_eq!(
            (s.worst, s.p99, s.overruns, s.missed),
            (90_000, 90_000, 1, 1)
        );
        let mut stats = TickStats::new();
        stats.record_tick(1_001);
        assert_eq!(stats.summary().p99, 1_001);
    }
}
