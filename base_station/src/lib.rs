//! `rule-station`: the base station of the RULE deployment toolchain.
//!
//! A user writes a team task as a regular expression over service requests
//! (`task.re`) and describes the city, the requests' locations and the robots
//! (`mission.toml`). The base station turns them into automata and, following
//! Chen, Ding, Stefanescu and Belta, *A Formal Approach to Deployment of
//! Robotic Teams in an Urban-Like Environment* (Algorithm 1), into per-robot
//! plans and strategy tables for the `robot-fw` firmware.
//!
//! ```text
//! task.re + mission.toml
//!   -> task::Task (regex Ast) -> automata::Nfa -> automata::Dfa (minimal)  A
//!   -> projections, products, trace-closedness            (automata::*)
//!   -> plans and strategy tables                           (synthesis, later)
//! ```
//!
//! The CLI lives in [`cli`]; `main.rs` only calls it.
#![deny(missing_docs)]
#![warn(missing_debug_implementations)]

pub mod automata;
#[cfg(feature = "zenoh")]
pub mod certs;
pub mod cli;
#[cfg(feature = "zenoh")]
pub mod deploy;
pub mod deployment;
pub mod diagnostic;
pub mod generate;
pub mod keys;
pub mod mission;
pub mod simulation;
pub mod synthesis;
pub mod task;
#[cfg(feature = "web")]
pub mod web;
