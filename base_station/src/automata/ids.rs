//! Newtype identifiers used by every automaton (regex-automata's
//! `util/primitives.rs` in spirit): a [`Symbol`] is a request of the mission's
//! alphabet, a [`StateId`] a state of one automaton. Neither is a bare `usize`,
//! so a state of one automaton cannot be passed where a symbol is expected.

use std::fmt;

/// A request of the global alphabet Sigma, by its index in declaration order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Symbol(u16);

impl Symbol {
    /// The number of distinct symbols an alphabet may hold.
    pub const LIMIT: usize = u16::MAX as usize;

    /// The symbol with index `index`, or `None` when `index >= Symbol::LIMIT`.
    pub fn new(index: usize) -> Option<Self> {
        u16::try_from(index).ok().filter(|&i| usize::from(i) < Self::LIMIT).map(Self)
    }

    /// The symbol's index in its alphabet.
    pub fn index(self) -> usize {
        usize::from(self.0)
    }
}

impl fmt::Display for Symbol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "#{}", self.0)
    }
}

/// A state of one automaton.
///
/// In a [`Dfa`](super::Dfa), [`StateId::DEAD`] (0) is always the dead state:
/// non-accepting, with every transition looping on itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct StateId(u32);

impl StateId {
    /// The dead state of every DFA.
    pub const DEAD: StateId = StateId(0);

    /// The largest number of states one automaton may have.
    pub const LIMIT: usize = u32::MAX as usize;

    /// The state with index `index`, or `None` when `index >= StateId::LIMIT`.
    pub fn new(index: usize) -> Option<Self> {
        u32::try_from(index).ok().filter(|&i| (i as usize) < Self::LIMIT).map(Self)
    }

    /// A state id from an index known to be in range (checked in debug builds).
    pub(crate) fn from_index(index: usize) -> Self {
        debug_assert!(index < Self::LIMIT);
        Self(index as u32)
    }

    /// The state's index in its automaton.
    pub fn index(self) -> usize {
        self.0 as usize
    }

    /// `true` for [`StateId::DEAD`].
    pub fn is_dead(self) -> bool {
        self == Self::DEAD
    }
}

impl fmt::Display for StateId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "q{}", self.0)
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn constructors_are_checked() {
        assert_eq!(Symbol::new(3).map(Symbol::index), Some(3));
        assert_eq!(Symbol::new(Symbol::LIMIT), None);
        assert_eq!(StateId::new(7).map(StateId::index), Some(7));
        assert!(StateId::new(0).is_some_and(StateId::is_dead));
    }
}
