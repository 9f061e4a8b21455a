//! Time as the firmware sees it: passed in by the caller, never read.
//!
//! Modelled on smoltcp's `time` module: an [`Instant`] is a count of
//! milliseconds since an arbitrary epoch (the boot of the car), and a
//! [`Duration`] the difference of two instants. Arithmetic saturates instead of
//! overflowing, so that no input can make the firmware panic.

use core::fmt;

/// A point in time, in milliseconds since the car booted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Instant {
    millis: u64,
}

/// A span of time, in milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Duration {
    millis: u64,
}

impl Instant {
    /// The boot of the car.
    pub const ZERO: Instant = Instant { millis: 0 };

    /// An instant `millis` milliseconds after boot.
    pub const fn from_millis(millis: u64) -> Self {
        Self { millis }
    }

    /// Milliseconds since boot.
    pub const fn total_millis(self) -> u64 {
        self.millis
    }

    /// The instant `d` later, saturating at the end of time.
    pub const fn saturating_add(self, d: Duration) -> Self {
        Self { millis: self.millis.saturating_add(d.millis) }
    }

    /// The time elapsed since `earlier`, or zero if `earlier` is later.
    pub const fn saturating_since(self, earlier: Instant) -> Duration {
        Duration { millis: self.millis.saturating_sub(earlier.millis) }
    }
}

impl Duration {
    /// No time at all.
    pub const ZERO: Duration = Duration { millis: 0 };

    /// A duration of `millis` milliseconds.
    pub const fn from_millis(millis: u64) -> Self {
        Self { millis }
    }

    /// A duration of `secs` seconds, saturating.
    pub const fn from_secs(secs: u64) -> Self {
        Self { millis: secs.saturating_mul(1000) }
    }

    /// The duration in milliseconds.
    pub const fn total_millis(self) -> u64 {
        self.millis
    }
}

impl fmt::Display for Instant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{:03}s", self.millis / 1000, self.millis % 1000)
    }
}

impl fmt::Display for Duration {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{:03}s", self.millis / 1000, self.millis % 1000)
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn arithmetic_saturates() {
        let end = Instant::from_millis(u64::MAX);
        assert_eq!(end.saturating_add(Duration::from_secs(1)), end);
        assert_eq!(Instant::ZERO.saturating_since(end), Duration::ZERO);
        assert_eq!(Duration::from_secs(u64::MAX).total_millis(), u64::MAX);
    }

    #[test]
    fn display_is_seconds_with_millis() {
        assert_eq!(Instant::from_millis(12_345).to_string(), "12.345s");
        assert_eq!(Duration::from_millis(7).to_string(), "0.007s");
    }
}
