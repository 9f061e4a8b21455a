//! The run loop: drives an [`Executor`] from a [`Hal`].
//!
//! One call of [`run_once`] reads the clock, feeds every pending sensor
//! interrupt and radio frame to the executor, handles the timer when it is
//! due, and performs the outputs. A board calls it from its main loop (or on
//! each interrupt); the simulator calls it once per simulated tick.

use shared_proto::sync::SyncMessage;

use crate::executor::{Executor, Input, Output};
use crate::hal::Hal;

/// What one pass of the run loop saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Pass {
    /// Inputs handled.
    pub inputs: u16,
    /// Radio frames refused (bad CRC, malformed).
    pub bad_frames: u16,
    /// The executor is done.
    pub done: bool,
}

/// Performs one output through the HAL.
///
/// # Errors
/// The HAL's error.
pub fn perform<H: Hal>(hal: &mut H, output: &Output) -> Result<(), H::Error> {
    match *output {
        Output::Drive { primitive, vertex } => hal.run(primitive, vertex),
        Output::Stop => hal.stop(),
        Output::Broadcast(m) => {
            let mut buf = [0u8; SyncMessage::MAX_LEN];
            match m.encode(&mut buf) {
                Ok(frame) => hal.send(frame),
                // MAX_LEN always suffices; nothing to send otherwise.
                Err(_) => Ok(()),
            }
        }
        Output::ServiceStart { request, occurrence } => hal.begin(request, occurrence),
        Output::ServiceEnd { request } => hal.end(request),
        Output::Progress { step, vertex } => hal.progress(step, vertex),
        Output::Waiting { request, occurrence, missing } => {
            hal.waiting(request, occurrence, missing.0)
        }
        Output::Fault(f) => hal.fault(f),
        Output::Done => Ok(()),
    }
}

/// One pass of the run loop.
///
/// # Errors
/// The first HAL error; the executor's state stays consistent (an output
/// that failed is not retried).
pub fn run_once<H: Hal>(exec: &mut Executor<'_>, hal: &mut H) -> Result<Pass, H::Error> {
    let mut pass = Pass::default();
    let now = hal.now()?;
    while let Some(event) = hal.next_event()? {
        pass.inputs = pass.inputs.saturating_add(1);
        for o in &exec.handle(Input::Sensor(event), now) {
            perform(hal, o)?;
        }
    }
    let mut buf = [0u8; 64];
    while let Some(frame) = hal.receive(&mut buf)? {
        pass.inputs = pass.inputs.saturating_add(1);
        match SyncMessage::decode(frame) {
            Ok(m) => {
                for o in &exec.handle(Input::Radio(m), now) {
                    perform(hal, o)?;
                }
            }
            Err(_) => pass.bad_frames = pass.bad_frames.saturating_add(1),
        }
    }
    // Timers: handle every deadline that is due (a transition may set a new
    // one that is due at once, e.g. a hold step); bounded, so a bug cannot
    // spin forever.
    for _ in 0..8 {
        match exec.poll_at() {
            Some(t) if t <= now => {
                pass.inputs = pass.inputs.saturating_add(1);
                for o in &exec.handle(Input::Tick, now) {
                    perform(hal, o)?;
                }
            }
            _ => break,
        }
    }
    pass.done = exec.is_done();
    Ok(pass)
}
