//! The simulated hardware layer: a RULE city, cars with simple kinematics,
//! traffic lights and radio links, implementing the firmware's HAL traits so
//! that the unmodified `robot-fw` executor drives simulated cars in CI.
//!
//! The simulator is deterministic from a seed and runs simulated time as fast
//! as the machine allows. Its clock hands [`robot_fw::time::Instant`]s to the
//! firmware; the firmware never reads a clock itself.
#![deny(missing_docs)]
#![warn(missing_debug_implementations)]
#![deny(unsafe_code)]

use robot_fw::time::{Duration, Instant};

/// A virtual clock: simulated time advances only when the simulator says so.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VirtualClock {
    now: Instant,
}

impl VirtualClock {
    /// A clock at the boot instant.
    pub const fn new() -> Self {
        Self { now: Instant::ZERO }
    }

    /// The current simulated time.
    pub const fn now(&self) -> Instant {
        self.now
    }

    /// Advances simulated time by `d` and returns the new time.
    pub fn advance(&mut self, d: Duration) -> Instant {
        self.now = self.now.saturating_add(d);
        self.now
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn clock_advances_only_when_told() {
        let mut clock = VirtualClock::new();
        assert_eq!(clock.now(), Instant::ZERO);
        assert_eq!(
            clock.advance(Duration::from_millis(250)).total_millis(),
            250
        );
        assert_eq!(clock.now().total_millis(), 250);
    }
}
