//! Driver of USART1 of the STM32F405 (RM0090 section 30.6: SR, DR, BRR, CR1): receive by
//! interrupt into a bounded queue, transmit by polling.
//!
//! Receiving by interrupt lets the main loop sleep in WFI while it waits for bytes. Under
//! QEMU that matters: a core spinning on SR starves the emulator's I/O thread, and a byte then
//! takes milliseconds to arrive.
//!
//! QEMU's `stm32f2xx_usart` model implements these registers; its RCC and GPIO are
//! unimplemented devices that ignore writes. The clock and pin set-up below is what a real
//! board needs (USART1 on PA9 = TX, PA10 = RX, alternate function 7) and is harmless under
//! QEMU.
// Memory-mapped registers can only be reached through raw pointers.
#![allow(unsafe_code)]

use core::cell::RefCell;
use core::ptr::{read_volatile, write_volatile};
use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::interrupt::Mutex;
use heapless::Deque;

/// Received bytes the queue holds before the interrupt drops them (several compact frames).
pub const RX_CAPACITY: usize = 512;
/// Position of the USART1 global interrupt in the vector table (RM0090 table 61).
pub const USART1_IRQ: i16 = 37;

/// Base address of USART1 (APB2).
const USART1: usize = 0x4001_1000;
const SR: usize = USART1;
const DR: usize = USART1 + 0x04;
const BRR: usize = USART1 + 0x08;
const CR1: usize = USART1 + 0x0C;
/// SR: a received byte is waiting in DR.
const SR_RXNE: u32 = 1 << 5;
/// SR: DR can take the next byte to send.
const SR_TXE: u32 = 1 << 7;
/// CR1: USART enable, transmitter enable, receiver enable, RXNE interrupt enable.
const CR1_UE_TE_RE_RXNEIE: u32 = (1 << 13) | (1 << 3) | (1 << 2) | (1 << 5);
/// NVIC interrupt set-enable register for interrupts 32-63, and USART1's bit in it.
const NVIC_ISER1: usize = 0xE000_E104;
const ISER1_USART1: u32 = 1 << (USART1_IRQ - 32);

/// RCC AHB1 and APB2 peripheral clock enables.
const RCC_AHB1ENR: usize = 0x4002_3830;
const RCC_APB2ENR: usize = 0x4002_3844;
const RCC_AHB1ENR_GPIOAEN: u32 = 1 << 0;
const RCC_APB2ENR_USART1EN: u32 = 1 << 4;
/// GPIOA mode and alternate-function-high registers.
const GPIOA_MODER: usize = 0x4002_0000;
const GPIOA_AFRH: usize = 0x4002_0024;
/// MODER: PA9 and PA10 in alternate-function mode (0b10 each).
const MODER_PA9_PA10_MASK: u32 = 0b1111 << 18;
const MODER_PA9_PA10_AF: u32 = 0b1010 << 18;
/// AFRH: AF7 (USART1) on PA9 and PA10.
const AFRH_PA9_PA10_MASK: u32 = 0xFF << 4;
const AFRH_PA9_PA10_AF7: u32 = 0x77 << 4;
/// BRR for 115200 baud from the 16 MHz HSI clock at reset: USARTDIV = 8.6875.
const BRR_115200_AT_16MHZ: u32 = (8 << 4) | 11;

fn read(address: usize) -> u32 {
    // SAFETY: `address` is one of the register constants above: aligned, always mapped on the
    // STM32F405 (and in QEMU's netduinoplus2), and reading it has no side effect beyond the
    // documented one (reading DR clears RXNE).
    unsafe { read_volatile(address as *const u32) }
}

fn write(address: usize, value: u32) {
    // SAFETY: as in `read`; this driver is the only code touching these registers.
    unsafe { write_volatile(address as *mut u32, value) }
}

fn modify(address: usize, mask: u32, bits: u32) {
    write(address, (read(address) & !mask) | bits);
}

/// Bytes received by the interrupt and not yet taken by the main loop.
static RX_QUEUE: Mutex<RefCell<Deque<u8, RX_CAPACITY>>> = Mutex::new(RefCell::new(Deque::new()));
/// Bytes dropped because the queue was full.
static RX_DROPPED: AtomicU32 = AtomicU32::new(0);

/// The USART1 interrupt: moves every waiting byte into the queue.
pub fn on_interrupt() {
    while read(SR) & SR_RXNE != 0 {
        let byte = read(DR) as u8;
        let queued =
            cortex_m::interrupt::free(|cs| RX_QUEUE.borrow(cs).borrow_mut().push_back(byte));
        if queued.is_err() {
            RX_DROPPED.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// USART1, owned by the main loop.
#[derive(Debug)]
pub struct Usart1 {
    _private: (),
}

impl Usart1 {
    /// Clocks, pins and USART1 at 115200 8N1 with the receive interrupt on.
    pub fn init() -> Self {
        modify(RCC_AHB1ENR, 0, RCC_AHB1ENR_GPIOAEN);
        modify(RCC_APB2ENR, 0, RCC_APB2ENR_USART1EN);
        modify(GPIOA_MODER, MODER_PA9_PA10_MASK, MODER_PA9_PA10_AF);
        modify(GPIOA_AFRH, AFRH_PA9_PA10_MASK, AFRH_PA9_PA10_AF7);
        write(BRR, BRR_115200_AT_16MHZ);
        write(CR1, CR1_UE_TE_RE_RXNEIE);
        write(NVIC_ISER1, ISER1_USART1);
        Usart1 { _private: () }
    }

    /// The next received byte; when none is queued, sleeps until an interrupt and returns
    /// `None`. Interrupts are masked between the check and WFI, so a byte arriving in between
    /// still wakes the core (a pending interrupt ends WFI even while masked).
    pub fn next_byte_or_sleep(&mut self) -> Option<u8> {
        cortex_m::interrupt::free(|cs| {
            let byte = RX_QUEUE.borrow(cs).borrow_mut().pop_front();
            if byte.is_none() {
                cortex_m::asm::wfi();
            }
            byte
        })
    }

    /// Received bytes dropped so far because the queue was full.
    pub fn dropped(&self) -> u32 {
        RX_DROPPED.load(Ordering::Relaxed)
    }

    /// Sends every byte of `bytes`, waiting for the transmit register each time.
    pub fn write_all(&mut self, bytes: &[u8]) {
        for &byte in bytes {
            while read(SR) & SR_TXE == 0 {}
            write(DR, u32::from(byte));
        }
    }
}
