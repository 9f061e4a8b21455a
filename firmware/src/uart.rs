//! The CMSDK APB UART0 of the mps2-an386 at 0x40004000: DATA +0x0, STATE
//! +0x4 (bit 0 TX full, bit 1 RX full), CTRL +0x8 (bit 0 TX enable, bit 1
//! RX enable, bit 3 RX interrupt enable), INTCLEAR +0xC, BAUDDIV +0x10.
//!
//! Blocking. While waiting for a byte the core sleeps in WFI, woken by the
//! UART0 RX interrupt (IRQ 0), which is enabled in the NVIC but never taken
//! (PRIMASK stays set): a sleeping core lets QEMU's I/O thread deliver the
//! next byte at once, where a busy poll would starve it.

const BASE: usize = 0x4000_4000;
const DATA: *mut u32 = BASE as *mut u32;
const STATE: *mut u32 = (BASE + 0x4) as *mut u32;
const CTRL: *mut u32 = (BASE + 0x8) as *mut u32;
const INTCLEAR: *mut u32 = (BASE + 0xC) as *mut u32;
const BAUDDIV: *mut u32 = (BASE + 0x10) as *mut u32;
const NVIC_ISER0: *mut u32 = 0xE000_E100 as *mut u32;
const NVIC_ICPR0: *mut u32 = 0xE000_E280 as *mut u32;
const UART0_RX_IRQ: u32 = 1 << 0;

pub struct Uart;

impl Uart {
    pub fn new() -> Self {
        // SAFETY: UART0's registers, owned by this single driver.
        unsafe {
            core::ptr::write_volatile(BAUDDIV, 16);
            core::ptr::write_volatile(CTRL, 0b1011);
        }
        cortex_m::interrupt::disable();
        // SAFETY: unmasks IRQ 0 in the NVIC; with PRIMASK set it only wakes WFI.
        unsafe { core::ptr::write_volatile(NVIC_ISER0, UART0_RX_IRQ) };
        Uart
    }

    pub fn write_byte(&mut self, b: u8) {
        // SAFETY: as above.
        unsafe {
            while core::ptr::read_volatile(STATE) & 1 != 0 {}
            core::ptr::write_volatile(DATA, u32::from(b));
        }
    }

    pub fn write_all(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_byte(b);
        }
    }

    pub fn flush(&mut self) {
        // SAFETY: as above.
        unsafe { while core::ptr::read_volatile(STATE) & 1 != 0 {} }
    }

    pub fn read_byte(&mut self) -> u8 {
        // SAFETY: as above.
        unsafe {
            loop {
                // Clear the wake-up first, then look: a byte that arrives in
                // between leaves the interrupt pending and WFI returns at once.
                core::ptr::write_volatile(INTCLEAR, 0b10);
                core::ptr::write_volatile(NVIC_ICPR0, UART0_RX_IRQ);
                if core::ptr::read_volatile(STATE) & 2 != 0 {
                    return core::ptr::read_volatile(DATA) as u8;
                }
                cortex_m::asm::wfi();
            }
        }
    }

    /// Reads one frame, up to and including its terminating zero (longer
    /// frames are cut and will fail to decode); returns its length.
    pub fn read_frame(&mut self, buf: &mut [u8]) -> usize {
        let mut n = 0;
        loop {
            let b = self.read_byte();
            if n < buf.len() {
                buf[n] = b;
                n += 1;
            }
            if b == 0 {
                return n;
            }
        }
    }
}
