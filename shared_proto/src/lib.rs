//! Wire types shared by the base station (`rule-station`) and the robot
//! firmware (`robot-fw`).
//!
//! This crate is `no_std` and allocation-free so that the firmware can use it
//! on a Cortex-M microcontroller. It holds the identifiers that cross the
//! boundary between the host and the robots and the strategy-table format
//! ([`table`], specified byte by byte in `docs/wire-format.md`).
//!
//! ```text
//! base_station (std) --strategy table bytes--> robot_fw (no_std)
//!          \                                      /
//!           `------- shared_proto (this crate) --'
//! ```
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(missing_docs)]
#![warn(missing_debug_implementations)]
#![deny(unsafe_code)]

#[cfg(feature = "alloc")]
extern crate alloc;

#[cfg(feature = "auth")]
pub mod auth;
pub mod deploy;
pub mod link;
mod sealed;
pub mod sync;
pub mod table;

/// Index of a robot in its team, in the order the mission declares robots.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct RobotIndex(u8);

impl RobotIndex {
    /// The largest team the wire format can describe.
    pub const LIMIT: usize = u8::MAX as usize;

    /// Creates a robot index, or `None` when `index` is not below [`Self::LIMIT`].
    pub const fn new(index: usize) -> Option<Self> {
        if index < Self::LIMIT { Some(Self(index as u8)) } else { None }
    }

    /// The index as a `usize`.
    pub const fn as_usize(self) -> usize {
        self.0 as usize
    }
}

/// Index of a service request in the mission's alphabet, in declaration order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct RequestIndex(u16);

impl RequestIndex {
    /// The largest alphabet the wire format can describe.
    pub const LIMIT: usize = u16::MAX as usize;

    /// Creates a request index, or `None` when `index` is not below [`Self::LIMIT`].
    pub const fn new(index: usize) -> Option<Self> {
        if index < Self::LIMIT { Some(Self(index as u16)) } else { None }
    }

    /// The index as a `usize`.
    pub const fn as_usize(self) -> usize {
        self.0 as usize
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn robot_index_is_checked() {
        assert_eq!(RobotIndex::new(3).map(RobotIndex::as_usize), Some(3));
        assert_eq!(RobotIndex::new(RobotIndex::LIMIT), None);
    }

    #[test]
    fn request_index_is_checked() {
        assert_eq!(RequestIndex::new(0).map(RequestIndex::as_usize), Some(0));
        assert_eq!(RequestIndex::new(RequestIndex::LIMIT), None);
    }
}
