//! Polled driver of USART1 of the STM32F405 (RM0090 section 30.6: SR, DR, BRR, CR1).
//!
//! QEMU's `stm32f2xx_usart` model implements these registers; its RCC and GPIO are
//! unimplemented devices that ignore writes. The clock and pin set-up below is what a real
//! board needs (USART1 on PA9 = TX, PA10 = RX, alternate function 7) and is harmless under
//! QEMU.
// Memory-mapped registers can only be reached through raw pointers.
#![allow(unsafe_code)]

use core::ptr::{read_volatile, write_volatile};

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
/// CR1: USART enable, transmitter enable, receiver enable.
const CR1_UE_TE_RE: u32 = (1 << 13) | (1 << 3) | (1 << 2);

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

/// USART1, owned by the main loop.
#[derive(Debug)]
pub struct Usart1 {
    _private: (),
}

impl Usart1 {
    /// Clocks, pins and USART1 at 115200 8N1, polled.
    pub fn init() -> Self {
        modify(RCC_AHB1ENR, 0, RCC_AHB1ENR_GPIOAEN);
        modify(RCC_APB2ENR, 0, RCC_APB2ENR_USART1EN);
        modify(GPIOA_MODER, MODER_PA9_PA10_MASK, MODER_PA9_PA10_AF);
        modify(GPIOA_AFRH, AFRH_PA9_PA10_MASK, AFRH_PA9_PA10_AF7);
        write(BRR, BRR_115200_AT_16MHZ);
        write(CR1, CR1_UE_TE_RE);
        Usart1 { _private: () }
    }

    /// The received byte, if one is waiting.
    pub fn try_read(&mut self) -> Option<u8> {
        (read(SR) & SR_RXNE != 0).then(|| read(DR) as u8)
    }

    /// Sends every byte of `bytes`, waiting for the transmit register each time.
    pub fn write_all(&mut self, bytes: &[u8]) {
        for &byte in bytes {
            while read(SR) & SR_TXE == 0 {}
            write(DR, u32::from(byte));
        }
    }
}
