//! The robot firmware: `no_std`, no heap, never panics.
//!
//! The executor is sans-IO (smoltcp style): the caller passes every input and
//! the current time in, and gets commands back, so the same code runs on a
//! Cortex-M board and against the simulated hardware of `sim-hal`. This crate
//! currently provides the time base the executor is built on; the executor,
//! the HAL traits and the wait-and-leave protocol follow the design in
//! `DESIGN.md` ("Firmware model").
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(missing_docs)]
#![warn(missing_debug_implementations)]
#![deny(unsafe_code)]

pub mod time;
