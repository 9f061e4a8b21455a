//! Hardware abstraction: one small trait per capability, embedded-hal style.
//!
//! Every method is fallible; errors expose a portable [`ErrorKind`]. There
//! are no registers or pins here: a board crate or the simulator implements
//! these traits, and [`crate::run`] drives the executor through them.

use core::fmt::Debug;

use shared_proto::table::Primitive;

use crate::executor::{Fault, Sensor};
use crate::time::Instant;

/// What kind of failure a HAL error is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The device is busy; try again.
    Busy,
    /// The device is gone (unplugged, powered off).
    Disconnected,
    /// A buffer or queue overflowed.
    Overflow,
    /// Anything else.
    Other,
}

/// A HAL error.
pub trait Error: Debug {
    /// The portable kind of the error.
    fn kind(&self) -> ErrorKind;
}

impl Error for core::convert::Infallible {
    fn kind(&self) -> ErrorKind {
        match *self {}
    }
}

/// The error type of a HAL implementation.
pub trait ErrorType {
    /// The error.
    type Error: Error;
}

/// The car's motion controllers.
pub trait Drive: ErrorType {
    /// Runs `primitive`, entering `vertex` (the city's vertex index), until
    /// told otherwise.
    fn run(&mut self, primitive: Primitive, vertex: u16) -> Result<(), Self::Error>;
    /// Stops where the car is.
    fn stop(&mut self) -> Result<(), Self::Error>;
}

/// The car's sensors: interrupts queued by their handlers.
pub trait Sensors: ErrorType {
    /// The oldest pending interrupt, if any. A queue overflow is an error of
    /// kind [`ErrorKind::Overflow`], never a silent drop.
    fn next_event(&mut self) -> Result<Option<Sensor>, Self::Error>;
}

/// The radio: frames of bytes, broadcast to whoever is in range.
pub trait Radio: ErrorType {
    /// Broadcasts one frame.
    fn send(&mut self, frame: &[u8]) -> Result<(), Self::Error>;
    /// The next received frame, copied into `buf`, if any.
    fn receive<'b>(&mut self, buf: &'b mut [u8]) -> Result<Option<&'b [u8]>, Self::Error>;
}

/// A monotonic clock.
pub trait Clock: ErrorType {
    /// The current time.
    fn now(&mut self) -> Result<Instant, Self::Error>;
}

/// The car's service equipment, and where it reports progress.
pub trait Service: ErrorType {
    /// Starts servicing `request`.
    fn begin(&mut self, request: u16, occurrence: Option<u16>) -> Result<(), Self::Error>;
    /// Ends servicing `request`.
    fn end(&mut self, request: u16) -> Result<(), Self::Error>;
    /// Reports that step `step` reached `vertex`.
    fn progress(&mut self, step: u16, vertex: u16) -> Result<(), Self::Error>;
    /// Reports waiting at a meeting for the robots of the mask `missing`.
    fn waiting(&mut self, request: u16, occurrence: u16, missing: u64) -> Result<(), Self::Error>;
    /// Reports a fault the executor detected.
    fn fault(&mut self, fault: Fault) -> Result<(), Self::Error>;
}

/// Everything the run loop needs.
pub trait Hal: Drive + Sensors + Radio + Clock + Service {}

impl<T: Drive + Sensors + Radio + Clock + Service> Hal for T {}
