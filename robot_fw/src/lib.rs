//! The robot firmware: `no_std`, no heap, never panics.
//!
//! ```text
//!  strategy table bytes --Executor::new--> Executor (validated, borrowed)
//!  sensors, radio, timer --Input--> Executor::handle(input, now) --Output--> drive, radio, service
//!                                   ^ run::run_once drives it from a hal::Hal
//! ```
//!
//! The executor is sans-IO (smoltcp style): the caller passes every input and
//! the current time in, and gets commands back, so the same code runs on a
//! Cortex-M board and against the simulated hardware of `sim-hal`. Its state
//! is a plain enum ([`executor::State`]); its memory is a fixed-size struct
//! borrowing the table (see the README for the sizes).
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(missing_docs)]
#![warn(missing_debug_implementations)]
#![deny(unsafe_code)]

pub mod executor;
pub mod flash;
pub mod hal;
pub mod run;
pub mod time;

pub use executor::{Config, Executor, Fault, Input, Output, Sensor, State};
