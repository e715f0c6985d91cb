//! Virtual time from the MPS2's CMSDK APB dual timer (timer 1, 0x4000_2000 on AN385/AN386):
//! a free-running 32-bit down-counter on the 25 MHz TIMCLK, so one count is 40 ns of the
//! emulator's virtual clock. Under `qemu-system-arm -icount shift=0` the virtual clock
//! advances exactly 1 ns per guest instruction, so a count is 40 instructions and readings
//! repeat run after run; without `-icount` they follow the host's wall clock and vary.

/// Timer 1 of the dual timer.
const TIMER1: usize = 0x4000_2000;
const LOAD: usize = TIMER1;
const VALUE: usize = TIMER1 + 0x04;
const CONTROL: usize = TIMER1 + 0x08;
/// CONTROL: 32-bit counter.
const SIZE_32: u32 = 1 << 1;
/// CONTROL: counting.
const ENABLE: u32 = 1 << 7;

/// Nanoseconds of virtual time per count (TIMCLK is the MPS2's 25 MHz SYSCLK).
pub const NS_PER_COUNT: u64 = 40;

fn write(address: usize, value: u32) {
    #[allow(unsafe_code)]
    // SAFETY: a word register of the dual timer, which nothing else on this board uses.
    unsafe {
        core::ptr::write_volatile(address as *mut u32, value);
    }
}

fn read(address: usize) -> u32 {
    #[allow(unsafe_code)]
    // SAFETY: as in `write`; reading VALUE has no side effect.
    unsafe {
        core::ptr::read_volatile(address as *const u32)
    }
}

/// Starts timer 1 free-running from 0xFFFF_FFFF (interrupt off: prescale 1, no INTEN).
pub fn start() {
    write(CONTROL, SIZE_32);
    write(LOAD, u32::MAX);
    write(CONTROL, SIZE_32 | ENABLE);
}

/// Counts since [`start`] (wraps after 2^32 counts, 171.8 s of virtual time).
pub fn now() -> u32 {
    u32::MAX - read(VALUE)
}

/// Virtual nanoseconds between two readings of [`now`].
pub fn elapsed_ns(from: u32, to: u32) -> u64 {
    u64::from(to.wrapping_sub(from)) * NS_PER_COUNT
}

/// Executes exactly `2 * iterations` instructions (a `subs`/`bne` loop), `iterations >= 1`:
/// a yardstick for the reading of virtual time as instructions.
#[cfg(target_arch = "arm")]
pub fn spin(iterations: u32) {
    #[allow(unsafe_code)]
    // SAFETY: a register-only loop: no memory, no stack, flags are clobbered (no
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
pub fn spin(_iterations: u32) {}
