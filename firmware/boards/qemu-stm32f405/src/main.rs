//! The AQWUA flight stack on an emulated STM32F405 (QEMU `netduinoplus2`), flown by the
//! simulator through USART1 in lockstep (processor-in-the-loop, `docs/qemu.md`).
//!
//! A thin shell: bytes from the UART go to the library's [`PilLink`]; every command goes to
//! the commander ([`apply_command`]) and every sample it decodes becomes a
//! [`Batch`](firmware::link::pil::Batch) of base ticks the [`PilVehicle`] runs exactly as
//! the simulator does, every tick timed with SysTick ([`systick`]; instructions under
//! `qemu-system-arm -icount shift=0`, `docs/qemu.md`); the answer, with the timing figures,
//! goes back out of the UART.
#![no_std]
#![no_main]

mod systick;
mod usart;

use cortex_m_rt::{entry, exception};
use firmware::link::pil::{PilLink, PilRequest, PilVehicle, apply_timed_command};
use firmware::link::{AUTOPILOT_COMPONENT_ID, VEHICLE_SYSTEM_ID};
use firmware::scheduler::LoopRates;
use panic_semihosting as _;

/// One line to the host over semihosting (nothing without the `semihosting-log` feature).
macro_rules! log {
    ($($arg:tt)*) => {
        #[cfg(feature = "semihosting-log")]
        cortex_m_semihosting::hprintln!($($arg)*);
    };
}

#[entry]
fn main() -> ! {
    let Some(core) = cortex_m::Peripherals::take() else {
        // Only ever taken here, once.
        panic!("core peripherals already taken");
    };
    let mut stopwatch = systick::SysTickStopwatch::new(core.SYST);
    let _calibration = systick::calibrate(&mut stopwatch);
    log!(
        "board-qemu: SysTick read {} instructions over a loop of {} (exact under -icount shift=0)",
        _calibration,
        2 * systick::CALIBRATION_ITERATIONS
    );
    let mut serial = usart::Usart1::init();
    let base_hz = LoopRates::default().base_hz;
    let mut link = PilLink::new(base_hz, VEHICLE_SYSTEM_ID, AUTOPILOT_COMPONENT_ID);
    let mut vehicle: Option<PilVehicle> = None;
    let mut tx_dropped: u32 = 0;
    let mut rx_dropped: u32 = 0;
    log!(
        "board-qemu: flight stack at {} Hz, waiting on USART1",
        base_hz
    );
    if link.announce().is_ok() {
        serial.write_all(link.pending_tx());
        let sent = link.pending_tx().len();
        link.consume_tx(sent);
    }
    loop {
        let Some(byte) = serial.next_byte_or_sleep() else {
            continue;
        };
        let mut input: &[u8] = &[byte];
        while let Some(request) = link.receive(&mut input) {
            match request {
                PilRequest::Command(command) => {
                    // Timed with interrupts masked, as the highest-priority context: the bytes
                    // still arriving wait in USART1 (an ISR would add host-timed work).
                    let result = cortex_m::interrupt::free(|_| {
                        apply_timed_command(&mut vehicle, &command, &mut stopwatch)
                    });
                    link.set_command_result(result);
                }
                PilRequest::Batch(mut batch) => {
                    if let Some(vehicle) = vehicle.as_mut() {
                        cortex_m::interrupt::free(|_| {
                            vehicle.run_timed(&mut batch, &mut stopwatch)
                        });
                    }
                    if link.answer(&batch, vehicle.as_ref()).is_err() {
                        tx_dropped = tx_dropped.wrapping_add(1);
                        log!("board-qemu: answer dropped ({} so far)", tx_dropped);
                    }
                    if serial.dropped() != rx_dropped {
                        rx_dropped = serial.dropped();
                        log!("board-qemu: {} received bytes dropped", rx_dropped);
                    }
                }
            }
        }
        let pending = link.pending_tx().len();
        if pending > 0 {
            serial.write_all(link.pending_tx());
            link.consume_tx(pending);
        }
    }
}

/// Every device interrupt lands here (cortex-m-rt's table without a device crate); only
/// USART1's is enabled.
#[allow(unsafe_code)]
#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    if irqn == usart::USART1_IRQ {
        usart::on_interrupt();
    }
}
