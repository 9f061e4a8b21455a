//! The simulated hardware layer: a RULE city, cars with simple kinematics,
//! traffic lights and a faulty radio, implementing the firmware's HAL traits
//! so that the unmodified `robot-fw` executor drives simulated cars.
//!
//! ```text
//! WorldSpec (city, owners, cars + tables) --simulate(seed, faults)--> SimReport
//!     world: kinematics, lights, sensors --CarIo (HAL)--> robot_fw::run::run_once
//!     air:   broadcast at communication vertices, loss / duplication / delay
//! ```
//!
//! The simulator is deterministic from a seed and runs simulated time as fast
//! as the machine allows. Its clock hands [`robot_fw::time::Instant`]s to the
//! firmware; the firmware never reads a clock itself.
#![deny(missing_docs)]
#![warn(missing_debug_implementations)]
#![deny(unsafe_code)]

pub mod car;
pub mod chassis;
pub mod layout;
#[cfg(feature = "zenoh")]
pub mod net;
pub mod node;
pub mod qemu;
pub mod radio;
pub mod replay;
pub mod spec;
pub mod svg;
pub mod world;

pub use spec::{CarSpec, Kind, SimConfig, VertexSpec, WorldSpec};
pub use world::{CarEvent, Hil, Outcome, QemuReport, SimError, SimReport, simulate, simulate_hil};

/// Microseconds since the Unix epoch (the deployment's clock: stamps,
/// events, the live view).
pub fn now_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}
