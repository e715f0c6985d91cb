//! Static RAM of the firmware planner at its default capacities, as the linker places it for
//! the STM32F405: `arm-none-eabi-size` of this ELF gives .bss + .data (docs/performance.md).
//! It is not flown; it only reserves the mission's storage the way a board would hold it.
#![no_std]
#![no_main]

use core::mem::MaybeUninit;
use cortex_m_rt::entry;
use firmware::mission::Mission;
use firmware::planning::energy::EnergyTable;
use panic_semihosting as _;

/// The mission logic with its planner: map, roadmap and D* Lite (paper Section III).
#[allow(unsafe_code)]
static mut MISSION: MaybeUninit<Mission<EnergyTable<'static>>> = MaybeUninit::uninit();

#[entry]
fn main() -> ! {
    let storage = core::ptr::addr_of_mut!(MISSION);
    core::hint::black_box(storage);
    loop {
        cortex_m::asm::wfi();
    }
}
