//! The robot firmware on QEMU's mps2-an386 (Cortex-M4F).
//!
//! At boot it reads the car's flash slot at 0x00100000 (identity and
//! strategy table, `shared_proto::link::Slot`), checks the table exactly as
//! on the host (`robot_fw::Executor::new`: magic, version, CRC, steps,
//! mission, robot), and reports the outcome on the semihosting console and
//! on UART0. A missing, corrupt or foreign table is refused and the
//! firmware exits with a failure status. Otherwise it runs the executor in
//! lockstep with the host that simulates its body: COBS-framed postcard
//! frames over UART0 (`shared_proto::link`), sensor interrupts and radio
//! frames in, motion commands, broadcasts and reports out.
#![no_std]
#![no_main]

mod uart;

use core::panic::PanicInfo;

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use robot_fw::hal::{Clock, Drive, ErrorKind, ErrorType, Radio, Sensors, Service};
use robot_fw::run::{perform, run_once};
use robot_fw::time::Instant;
use robot_fw::{Config, Executor, Fault, Input, Sensor};
use shared_proto::link::{self, Down, MAX_FRAME, Slot, Up};
use shared_proto::table::Primitive;

unsafe extern "C" {
    static _slot_start: u8;
    static _slot_size: u8;
    static _stack_start: u32;
    static __sheap: u32;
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

fn fail(board: &mut Board, msg: &Up<'_>) -> ! {
    let _ = board.send(msg);
    board.flush();
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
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
    // SAFETY: the slot is a read-only region of the image's memory map,
    // filled by the flasher (or QEMU's loader) before boot.
    let slot_bytes: &'static [u8] = unsafe {
        core::slice::from_raw_parts(
            core::ptr::addr_of!(_slot_start),
            core::ptr::addr_of!(_slot_size) as usize,
        )
    };
    let Some(slot) = Slot::parse(slot_bytes) else {
        hprintln!("rule-board: refused: no strategy table in the flash slot");
        fail(&mut board, &Up::NoTable);
    };
    let mut exec = match Executor::new(slot.table, slot.mission, slot.robot, Config::default()) {
        Ok(e) => e,
        Err(e) => {
            hprintln!("rule-board: refused: {}", e);
            fail(&mut board, &Up::Refused(e));
        }
    };
    let header = *exec.table().header();
    hprintln!(
        "rule-board: robot {} of mission {:016x}: {} steps",
        header.robot,
        header.plan_hash,
        header.steps
    );
    let _ = board.send(&Up::Hello {
        robot: header.robot,
        mission: header.plan_hash,
        steps: header.steps,
    });
    board.flush();
    let mut bad_frames = 0u32;
    let mut frame = [0u8; MAX_FRAME];
    loop {
        let n = board.uart.read_frame(&mut frame);
        let Ok(msg) = link::decode::<Down<'_>>(&mut frame[..n]) else {
            bad_frames = bad_frames.saturating_add(1);
            continue;
        };
        match msg {
            Down::Start => {
                let now = board.now;
                for o in &exec.handle(Input::Start, now) {
                    let _ = perform(&mut board, o);
                }
                board.flush();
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
            Down::EndOfTick => {
                let pass = run_once(&mut exec, &mut board).unwrap_or_default();
                passes = passes.saturating_add(1);
                bad_frames = bad_frames.saturating_add(u32::from(pass.bad_frames));
                let next_ms = exec.poll_at().map(Instant::total_millis);
                let _ = board.send(&Up::Idle { done: exec.is_done(), bad_frames, next_ms });
                board.flush();
            }
            Down::Shutdown => {
                let (stack_peak, stack_size) = stack_use();
                let _ = board.send(&Up::Memory { stack_peak, stack_size, passes });
                board.flush();
                hprintln!(
                    "rule-board: done={} stack peak {} of {} bytes",
                    exec.is_done(),
                    stack_peak,
                    stack_size
                );
                debug::exit(if exec.is_done() { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
            }
        }
    }
}

#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
