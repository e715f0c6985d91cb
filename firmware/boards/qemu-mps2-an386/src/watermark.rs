//! Stack high-water marks by painting: the free stack below the caller is filled with a known
//! word, the code under test runs, and the lowest word no longer holding the pattern is the
//! deepest the stack went.
//!
//! Nothing but this board's main loop runs (no interrupt is enabled), so the memory below the
//! stack pointer belongs to nobody: writing it is safe as long as the writer stays below its
//! own stack pointer. The window is bounded by the end of `.bss`/`.uninit` (cortex-m-rt's
//! `__sheap`).

/// The paint: a word unlikely to be stored by the planner (not a small integer, not a float
/// the planner computes, not an address in this board's memory map).
const PAINT: u32 = 0xC5A3_5A3C;

/// Bytes kept unpainted just below the painter's own stack pointer.
const GUARD_BYTES: usize = 64;

#[allow(unsafe_code)]
unsafe extern "C" {
    /// End of the statics (cortex-m-rt's link.x): the lowest address the stack may reach.
    /// Only its address is used.
    safe static __sheap: u32;
}

/// The current stack pointer.
#[inline(always)]
fn stack_pointer() -> usize {
    cortex_m::register::msp::read() as usize
}

/// A window of the stack kept painted between measurements.
#[derive(Debug)]
pub struct Watermark {
    /// Lowest painted address (word aligned).
    bottom: usize,
}

/// Why a measurement could not be made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WatermarkError {
    /// The window would reach into the statics.
    WindowTooLarge,
    /// The code under test used the whole window: its stack use is at least the window.
    WindowExhausted,
}

impl Watermark {
    /// A window of `bytes` below the caller's stack pointer.
    pub fn new(bytes: usize) -> Result<Self, WatermarkError> {
        let statics_end = core::ptr::addr_of!(__sheap) as usize;
        let bottom = stack_pointer()
            .checked_sub(bytes)
            .filter(|&b| b >= statics_end)
            .ok_or(WatermarkError::WindowTooLarge)?;
        Ok(Self {
            bottom: bottom & !3,
        })
    }

    /// Runs `f` on freshly painted stack; returns its result and the bytes of stack it used
    /// below this call's stack pointer (its frames, the closure call and everything it
    /// called).
    #[inline(never)]
    pub fn measure<R>(&self, f: impl FnOnce() -> R) -> Result<(R, usize), WatermarkError> {
        let base = stack_pointer();
        self.paint();
        let result = f();
        let deepest = self.deepest();
        if deepest <= self.bottom {
            return Err(WatermarkError::WindowExhausted);
        }
        Ok((result, base.saturating_sub(deepest)))
    }

    /// Paints the window up to just below this function's own stack pointer.
    #[inline(never)]
    fn paint(&self) {
        let top = (stack_pointer() - GUARD_BYTES) & !3;
        let mut at = self.bottom;
        while at < top {
            #[allow(unsafe_code)]
            // SAFETY: `bottom..top` lies between the end of the statics and this leaf
            // function's stack pointer: memory no live frame uses and nothing else (no
            // interrupt is enabled) touches; word aligned.
            unsafe {
                core::ptr::write_volatile(at as *mut u32, PAINT);
            }
            at += 4;
        }
    }

    /// The lowest address whose word no longer holds the paint (the window's top when the
    /// whole window still does).
    #[inline(never)]
    fn deepest(&self) -> usize {
        let top = stack_pointer() & !3;
        let mut at = self.bottom;
        while at < top {
            #[allow(unsafe_code)]
            // SAFETY: as in `paint`, a word aligned address of this board's RAM between the
            // statics and the stack pointer; reading it has no side effect.
            let word = unsafe { core::ptr::read_volatile(at as *const u32) };
            if word != PAINT {
                return at;
            }
            at += 4;
        }
        top
    }
}
