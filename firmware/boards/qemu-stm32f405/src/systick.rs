//! SysTick as the control chain's stopwatch (`firmware::timing::Stopwatch`).
//!
//! QEMU's netduinoplus2 clocks the Cortex-M4's SysTick from the SoC's SYSCLK, which the board
//! model fixes at the STM32F405's 168 MHz (with CLKSOURCE = processor clock; the external
//! reference is SYSCLK / 8). Its counter is derived from the emulator's virtual clock, and
//! under `qemu-system-arm -icount shift=0` the virtual clock advances exactly 1 ns per guest
//! instruction, so a reading converts to instructions, deterministically, at a resolution of
//! 1e9 / 168e6 = 5.95 instructions per count. [`calibrate`] checks that at boot with a loop
//! of known length. On a real STM32F405 running from the PLL at 168 MHz the same counter
//! counts core cycles instead; this board only runs under QEMU.

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use firmware::timing::Stopwatch;

/// SysTick's clock on QEMU's netduinoplus2: the processor clock, SYSCLK, Hz.
pub const SYSTICK_HZ: u64 = 168_000_000;
/// Nanoseconds of QEMU's virtual clock per guest instruction under `-icount shift=0` (2^0).
pub const NS_PER_INSTRUCTION: u64 = 1;
/// SysTick's counter is 24 bits wide: it wraps every 16.8 M counts (0.1 s, 100 M
/// instructions), far longer than one tick.
const COUNTER_MASK: u32 = 0x00FF_FFFF;
/// Nanoseconds per second.
const NS_PER_S: u64 = 1_000_000_000;

/// SysTick counting down from its full 24-bit reload, interrupt off, cleared at every start.
///
/// Clearing the counter at the start aligns its counts with the start, so a reading does
/// not depend on where in a count the start fell: the emulator's virtual time between
/// batches follows the host's clock (the core sleeps in WFI for the next sample), and a
/// free-running counter read at two arbitrary instants rounds each tick by up to one count
/// (about 6 instructions) differently on every run.
pub struct SysTickStopwatch {
    syst: SYST,
}

impl core::fmt::Debug for SysTickStopwatch {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SysTickStopwatch")
            .field("current", &SYST::get_current())
            .finish_non_exhaustive()
    }
}

impl SysTickStopwatch {
    /// Starts SysTick counting down on the processor clock.
    pub fn new(mut syst: SYST) -> Self {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(COUNTER_MASK);
        syst.clear_current();
        syst.disable_interrupt();
        syst.enable_counter();
        SysTickStopwatch { syst }
    }
}

/// Instructions of `counts` SysTick counts under `-icount shift=0`.
fn instructions_of(counts: u32) -> u32 {
    let instructions = u64::from(counts) * NS_PER_S / SYSTICK_HZ / NS_PER_INSTRUCTION;
    u32::try_from(instructions).unwrap_or(u32::MAX)
}

impl Stopwatch for SysTickStopwatch {
    fn start(&mut self) {
        // Writing CVR clears it to 0; the next count reloads it from RVR (ARMv7-M ARM
        // B3.3.1), so k counts after the clear it reads 2^24 - k.
        self.syst.clear_current();
    }

    fn elapsed_instructions(&mut self) -> u32 {
        let counts = 0u32.wrapping_sub(SYST::get_current()) & COUNTER_MASK;
        instructions_of(counts)
    }
}

/// Iterations of the calibration loop: 2,000,000 instructions, 20 ms of virtual time.
pub const CALIBRATION_ITERATIONS: u32 = 1_000_000;

/// Instructions the stopwatch reads over a loop of exactly `2 * CALIBRATION_ITERATIONS`
/// instructions (a `subs`/`bne` pair per iteration): 2,000,000 under `-icount shift=0`, up to
/// the counter's resolution and the few instructions around the loop.
pub fn calibrate(stopwatch: &mut SysTickStopwatch) -> u32 {
    stopwatch.start();
    spin(CALIBRATION_ITERATIONS);
    stopwatch.elapsed_instructions()
}

/// Executes exactly `2 * iterations` instructions, `iterations >= 1`.
#[cfg(target_arch = "arm")]
fn spin(iterations: u32) {
    #[allow(unsafe_code)]
    // SAFETY: a register-only loop: no memory, no stack, flags clobbered (no
    // `preserves_flags`).
    unsafe {
        core::arch::asm!(
            "2:",
            "subs {n}, {n}, #1",
            "bne 2b",
            n = inout(reg) iterations.max(1) => _,
            options(nomem, nostack),
        );
    }
}

/// Host builds (clippy) have no Thumb loop; the board never runs on the host.
#[cfg(not(target_arch = "arm"))]
fn spin(_iterations: u32) {}
