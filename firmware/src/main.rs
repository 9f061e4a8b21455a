//! The robot firmware on QEMU's mps2-an386 (Cortex-M4F).
//!
//! At boot it reads its identity block (0x00110000) and its two table
//! slots (0x00100000, `robot_fw::flash`), finds the table in force (the
//! newest slot that passes the same checks as on the host: magic,
//! version, CRC, steps, plan, robot, and the mission's sizes), and reports
//! it on the semihosting console and on UART0 (`Hello`, or `NoTable` /
//! `Refused` with the reason). Then it serves the host over UART0
//! (`shared_proto::link`): it says who it is, takes tables over the link
//! into the slot not in force (committed only once checked whole), and
//! runs the table in force in lockstep with the host that simulates its
//! body: sensor interrupts and radio frames in, motion commands,
//! broadcasts and reports out.
#![no_std]
#![no_main]

mod uart;

use core::panic::PanicInfo;

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use robot_fw::flash::{Flasher, MappedFlash, Owner, Slots};
use robot_fw::hal::{Clock, Drive, ErrorKind, ErrorType, Radio, Sensors, Service};
use robot_fw::run::{perform, run_once};
use robot_fw::time::Duration;
use robot_fw::time::Instant;
use robot_fw::{Config, Executor, Fault, Input, Sensor};
use shared_proto::link::{self, Down, FlashError, MAX_FRAME, SlotState, Up};
use shared_proto::table::{PeerSet, Primitive};

unsafe extern "C" {
    static _slot_start: u8;
    static _slot_size: u8;
    static _identity_start: u8;
    static _stack_start: u32;
    static __sheap: u32;
}

/// This firmware's version (its crate's), as `Identity` tells it.
const VERSION: (u8, u8, u8) = (
    digits(env!("CARGO_PKG_VERSION_MAJOR")),
    digits(env!("CARGO_PKG_VERSION_MINOR")),
    digits(env!("CARGO_PKG_VERSION_PATCH")),
);

/// A decimal number of at most 255, at compile time.
const fn digits(s: &str) -> u8 {
    let b = s.as_bytes();
    let mut n = 0u8;
    let mut i = 0;
    while i < b.len() {
        n = n * 10 + (b[i] - b'0');
        i += 1;
    }
    n
}

/// The two table slots: on this board, code SRAM that the firmware erases
/// and writes as NOR flash (a bit is only ever cleared after an erase), so
/// the slot logic is the one a flash part needs. A real board implements
/// the same `embedded-storage` traits over its flash controller.
struct SlotFlash {
    base: *mut u8,
    len: usize,
}

const PAGE: usize = 1024;

#[derive(Debug)]
struct OutOfRange;

impl embedded_storage::nor_flash::NorFlashError for OutOfRange {
    fn kind(&self) -> embedded_storage::nor_flash::NorFlashErrorKind {
        embedded_storage::nor_flash::NorFlashErrorKind::OutOfBounds
    }
}

impl embedded_storage::nor_flash::ErrorType for SlotFlash {
    type Error = OutOfRange;
}

impl SlotFlash {
    fn range(&self, offset: u32, len: usize, align: usize) -> Result<usize, OutOfRange> {
        let at = offset as usize;
        if at % align != 0 || len % align != 0 || at.checked_add(len).is_none_or(|e| e > self.len) {
            return Err(OutOfRange);
        }
        Ok(at)
    }
}

impl embedded_storage::nor_flash::ReadNorFlash for SlotFlash {
    const READ_SIZE: usize = 1;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), OutOfRange> {
        let at = self.range(offset, bytes.len(), 1)?;
        bytes.copy_from_slice(&self.bytes()[at..at + bytes.len()]);
        Ok(())
    }

    fn capacity(&self) -> usize {
        self.len
    }
}

impl embedded_storage::nor_flash::NorFlash for SlotFlash {
    const WRITE_SIZE: usize = 4;
    const ERASE_SIZE: usize = PAGE;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), OutOfRange> {
        let at = self.range(from, (to.saturating_sub(from)) as usize, PAGE)?;
        for i in at..to as usize {
            // SAFETY: inside the slot region (checked), which only this
            // driver writes; no table slice of the running strategy
            // points into a slot being erased (flashing waits for a halt).
            unsafe { core::ptr::write_volatile(self.base.add(i), 0xff) };
        }
        Ok(())
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), OutOfRange> {
        let at = self.range(offset, bytes.len(), 4)?;
        for (i, b) in bytes.iter().enumerate() {
            // SAFETY: as for erase. NOR flash clears bits only.
            unsafe {
                let p = self.base.add(at + i);
                core::ptr::write_volatile(p, core::ptr::read_volatile(p) & b);
            }
        }
        Ok(())
    }
}

impl MappedFlash for SlotFlash {
    fn bytes(&self) -> &[u8] {
        // SAFETY: the slot region of the memory map, `len` bytes.
        unsafe { core::slice::from_raw_parts(self.base, self.len) }
    }
}

const STACK_PAINT: u32 = 0x5354_4b21; // "STK!"

/// Paints the free stack so that its peak use can be measured at shutdown.
fn paint_stack() {
    let sp = cortex_m::register::msp::read() as usize;
    let mut p = core::ptr::addr_of!(__sheap) as usize;
    while p + 64 < sp {
        // SAFETY: between the end of .bss/.uninit and the current stack
        // pointer (less a margin) nothing is live.
        unsafe { core::ptr::write_volatile(p as *mut u32, STACK_PAINT) };
        p += 4;
    }
}

/// The deepest the stack went, and its size.
fn stack_use() -> (u32, u32) {
    let bottom = core::ptr::addr_of!(__sheap) as usize;
    let top = core::ptr::addr_of!(_stack_start) as usize;
    let mut p = bottom;
    // SAFETY: reading painted or used stack words below the stack top.
    while p < top && unsafe { core::ptr::read_volatile(p as *const u32) } == STACK_PAINT {
        p += 4;
    }
    ((top - p) as u32, (top - bottom) as u32)
}

#[derive(Debug)]
struct LinkError;

impl robot_fw::hal::Error for LinkError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Other
    }
}

/// The car's hardware as the host simulates it, behind UART0. Frames for
/// the host are queued in RAM during a run-loop pass and written after it,
/// so that measuring the pass measures the firmware, not the UART.
struct Board {
    uart: uart::Uart,
    out: heapless::Vec<u8, 1024>,
    now: Instant,
    sensors: heapless::Deque<Sensor, 16>,
    radio: heapless::Deque<heapless::Vec<u8, 64>, 8>,
}

impl Board {
    fn send(&mut self, msg: &Up<'_>) -> Result<(), LinkError> {
        let mut buf = [0u8; MAX_FRAME];
        let frame = link::encode(msg, &mut buf).map_err(|_| LinkError)?;
        if self.out.extend_from_slice(frame).is_err() {
            self.flush();
            self.uart.write_all(frame);
        }
        Ok(())
    }

    fn flush(&mut self) {
        mark_uart();
        self.uart.write_all(&self.out);
        self.out.clear();
        self.uart.flush();
    }
}

impl ErrorType for Board {
    type Error = LinkError;
}

impl Drive for Board {
    fn run(&mut self, primitive: Primitive, vertex: u16) -> Result<(), LinkError> {
        mark_drive();
        self.send(&Up::Drive { primitive, vertex })
    }

    fn stop(&mut self) -> Result<(), LinkError> {
        self.send(&Up::Stop)
    }
}

impl Sensors for Board {
    fn next_event(&mut self) -> Result<Option<Sensor>, LinkError> {
        Ok(self.sensors.pop_front())
    }
}

impl Radio for Board {
    fn send(&mut self, frame: &[u8]) -> Result<(), LinkError> {
        Board::send(self, &Up::Broadcast(frame))
    }

    fn receive<'b>(&mut self, buf: &'b mut [u8]) -> Result<Option<&'b [u8]>, LinkError> {
        match self.radio.pop_front() {
            Some(f) if f.len() <= buf.len() => {
                buf[..f.len()].copy_from_slice(&f);
                Ok(Some(&buf[..f.len()]))
            }
            _ => Ok(None),
        }
    }
}

impl Clock for Board {
    fn now(&mut self) -> Result<Instant, LinkError> {
        Ok(self.now)
    }
}

impl Service for Board {
    fn begin(&mut self, request: u16, occurrence: Option<u16>) -> Result<(), LinkError> {
        self.send(&Up::ServiceStart { request, occurrence })
    }

    fn end(&mut self, request: u16) -> Result<(), LinkError> {
        self.send(&Up::ServiceEnd { request })
    }

    fn progress(&mut self, step: u16, vertex: u16) -> Result<(), LinkError> {
        self.send(&Up::Progress { step, vertex })
    }

    fn waiting(&mut self, request: u16, occurrence: u16, missing: u64) -> Result<(), LinkError> {
        self.send(&Up::Waiting { request, occurrence, missing })
    }

    fn fault(&mut self, fault: Fault) -> Result<(), LinkError> {
        match fault {
            Fault::StepTimeout { step, vertex } => self.send(&Up::StepTimeout { step, vertex }),
            _ => Ok(()),
        }
    }
}

/// The strategy, borrowing the table in force for as long as it runs.
///
/// SAFETY of the `'static`: the table lies in the slot in force, which the
/// flasher never erases or writes (it writes the other slot, and only while
/// no strategy runs: a flash during a run is refused as busy, and a commit
/// changes which slot is in force only after the run was halted).
fn load(slots: &Slots<SlotFlash>, config: Config) -> Option<Executor<'static>> {
    let a = slots.active()?;
    let table: &'static [u8] =
        unsafe { core::slice::from_raw_parts(a.slot.table.as_ptr(), a.slot.table.len()) };
    Executor::new(table, a.slot.mission, a.header.robot, config).ok()
}

#[entry]
fn main() -> ! {
    paint_stack();
    let mut passes = 0u32;
    let mut board = Board {
        uart: uart::Uart::new(),
        out: heapless::Vec::new(),
        now: Instant::ZERO,
        sensors: heapless::Deque::new(),
        radio: heapless::Deque::new(),
    };
    // SAFETY: the slot and identity regions of the image's memory map,
    // filled by the flasher (or QEMU's loader) before boot.
    let flash = SlotFlash {
        base: core::ptr::addr_of!(_slot_start) as *mut u8,
        len: core::ptr::addr_of!(_slot_size) as usize,
    };
    let identity: &'static [u8] = unsafe {
        core::slice::from_raw_parts(
            core::ptr::addr_of!(_identity_start),
            robot_fw::flash::IDENTITY_LEN,
        )
    };
    let mut slots = Slots::new(flash, (flash_len() / 2) as u32, Owner::parse(identity));
    let mut flasher = Flasher::default();
    let mut config = Config::default();
    match slots.active() {
        Some(a) => {
            hprintln!(
                "rule-board: robot {} of mission {:016x}: {} steps",
                a.header.robot,
                a.header.plan_hash,
                a.header.steps
            );
            let hello = Up::Hello {
                robot: a.header.robot,
                mission: a.header.plan_hash,
                steps: a.header.steps,
            };
            let _ = board.send(&hello);
        }
        None => match slots.state() {
            SlotState::Refused(e) => {
                hprintln!("rule-board: refused: {}", e);
                let _ = board.send(&Up::Refused(e));
            }
            _ => {
                hprintln!("rule-board: no strategy table in the flash slot; waiting for a flash");
                let _ = board.send(&Up::NoTable);
            }
        },
    }
    board.flush();
    let mut exec: Option<Executor<'static>> = None;
    let mut bad_frames = 0u32;
    let mut frame = [0u8; MAX_FRAME];
    loop {
        let n = board.uart.read_frame(&mut frame);
        let Ok(msg) = link::decode::<Down<'_>>(&mut frame[..n]) else {
            bad_frames = bad_frames.saturating_add(1);
            continue;
        };
        match msg {
            Down::Who => {
                let _ = board.send(&Up::Identity(slots.identity(VERSION)));
            }
            Down::FlashBegin(h) => {
                let r = if exec.is_some() {
                    Err(FlashError::Busy)
                } else {
                    flasher.begin(&mut slots, h)
                };
                let _ = board.send(&flash_reply(r));
            }
            Down::FlashChunk { offset, data } => {
                let r = flasher.chunk(&mut slots, offset, data);
                let _ = board.send(&flash_reply(r));
            }
            Down::FlashEnd => {
                let reply = match flasher.end(&mut slots) {
                    Ok((h, seq)) => {
                        hprintln!(
                            "rule-board: flashed plan {:016x}: {} steps",
                            h.plan_hash,
                            h.steps
                        );
                        Up::Flashed { plan: h.plan_hash, steps: h.steps, seq }
                    }
                    Err(e) => {
                        // The reason goes to the host on the link (it costs 1.2 KB of
                        // flash to format it here as well).
                        hprintln!("rule-board: flash refused; the reason went to the host");
                        Up::FlashRefused(e)
                    }
                };
                let _ = board.send(&reply);
            }
            Down::Configure(t) => {
                let ms = |v: u32| Duration::from_millis(u64::from(v));
                config = Config::new(ms(t.service_ms), ms(t.rebroadcast_ms), ms(t.linger_ms));
                config.step_timeout = ms(t.step_timeout_ms);
            }
            Down::Start | Down::Resume { .. } => {
                flasher.cancel();
                exec = load(&slots, config);
                match exec.as_mut() {
                    Some(e) => {
                        let now = board.now;
                        let outputs = match msg {
                            Down::Resume { step, arrived } => e.resume(step, arrived, now),
                            _ => e.handle(Input::Start, now),
                        };
                        for o in &outputs {
                            let _ = perform(&mut board, o);
                        }
                    }
                    None => {
                        let _ = board.send(&Up::Halted);
                    }
                }
            }
            Down::Tick { now_ms } => board.now = Instant::from_millis(now_ms),
            Down::Sensor(code) => {
                if let Some(s) = Sensor::from_code(code) {
                    let _ = board.sensors.push_back(s);
                }
            }
            Down::Radio(bytes) => {
                if let Ok(v) = heapless::Vec::from_slice(bytes) {
                    let _ = board.radio.push_back(v);
                }
            }
            Down::Absent(mask) => {
                if let Some(e) = exec.as_mut() {
                    e.set_absent(PeerSet(mask));
                }
            }
            Down::EndOfTick => {
                let (done, next_ms) = match exec.as_mut() {
                    Some(e) => {
                        if !board.sensors.is_empty() {
                            mark_sensed();
                        }
                        let pass = run_once(e, &mut board).unwrap_or_default();
                        passes = passes.saturating_add(1);
                        bad_frames = bad_frames.saturating_add(u32::from(pass.bad_frames));
                        let (step, phase, waiting) = e.state().progress();
                        let _ = board.send(&Up::At { step, phase, waiting });
                        (e.is_done(), e.poll_at().map(Instant::total_millis))
                    }
                    None => {
                        board.sensors.clear();
                        board.radio.clear();
                        (false, None)
                    }
                };
                let _ = board.send(&Up::Idle { done, bad_frames, next_ms });
            }
            Down::Halt => {
                exec = None;
                let _ = board.send(&Up::Halted);
            }
            Down::Reset => {
                board.flush();
                cortex_m::peripheral::SCB::sys_reset();
            }
            Down::Shutdown => {
                let (stack_peak, stack_size) = stack_use();
                let _ = board.send(&Up::Memory { stack_peak, stack_size, passes });
                board.flush();
                let done = exec.as_ref().is_some_and(Executor::is_done);
                hprintln!(
                    "rule-board: done={} stack peak {} of {} bytes",
                    done,
                    stack_peak,
                    stack_size
                );
                debug::exit(if done { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
            }
        }
        board.flush();
    }
}

/// Markers for measuring the firmware from an instruction trace (QEMU's
/// `-d exec` with `-singlestep`, `docs/firmware.md`): a pass begins with a
/// sensor interrupt queued; the executor commands the drive; the pass's
/// frames start down the UART. Each is a few `nop`s, distinct so that
/// the linker does not fold them into one, kept out of line.
#[inline(never)]
fn mark_sensed() {
    cortex_m::asm::nop();
}

#[inline(never)]
fn mark_drive() {
    cortex_m::asm::nop();
    cortex_m::asm::nop();
}

#[inline(never)]
fn mark_uart() {
    cortex_m::asm::nop();
    cortex_m::asm::nop();
    cortex_m::asm::nop();
}

fn flash_len() -> usize {
    core::ptr::addr_of!(_slot_size) as usize
}

fn flash_reply(r: Result<u32, FlashError>) -> Up<'static> {
    match r {
        Ok(next) => Up::FlashAck { next },
        Err(e) => Up::FlashRefused(e),
    }
}

#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
