//! Nondeterministic automata with epsilon moves (Thompson's construction
//! from a task's AST is in [`super::thompson`]).
//!
//! One representation serves every NFA of the pipeline: the Thompson NFA of
//! the task, the projection of a DFA onto a sub-alphabet (erased symbols turn
//! into epsilon moves), and the product P_i = T_i (x) Â_i of Definition 6, whose
//! epsilon-labelled moves are the robot driving without serving.

use super::alphabet::SymbolSet;
use super::ids::{StateId, Symbol};

/// One NFA state: its epsilon moves, its symbol moves, and whether it accepts.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct NfaState {
    /// Targets of epsilon moves.
    pub eps: Vec<StateId>,
    /// Moves on a symbol.
    pub trans: Vec<(Symbol, StateId)>,
    /// `true` for accepting states.
    pub accepting: bool,
}

/// An epsilon-NFA over a [`SymbolSet`], with a set of initial states.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Nfa {
    pub(super) alphabet: SymbolSet,
    pub(super) states: Vec<NfaState>,
    pub(super) start: Vec<StateId>,
}

impl Nfa {
    /// An NFA with no states over `alphabet`.
    pub fn new(alphabet: SymbolSet) -> Self {
        Nfa { alphabet, states: Vec::new(), start: Vec::new() }
    }

    /// Adds a state.
    pub fn add_state(&mut self, accepting: bool) -> StateId {
        let id = StateId::from_index(self.states.len());
        self.states.push(NfaState { accepting, ..NfaState::default() });
        id
    }

    /// Adds an epsilon move.
    pub fn add_eps(&mut self, from: StateId, to: StateId) {
        self.states[from.index()].eps.push(to);
    }

    /// Adds a move on `sym`. Symbols outside the alphabet are refused.
    ///
    /// # Panics
    /// When `sym` is not in the NFA's alphabet (a bug in the caller).
    pub fn add_transition(&mut self, from: StateId, sym: Symbol, to: StateId) {
        assert!(self.alphabet.contains(sym), "symbol {sym} is outside the NFA's alphabet");
        self.states[from.index()].trans.push((sym, to));
    }

    /// Marks `state` as initial.
    pub fn add_start(&mut self, state: StateId) {
        self.start.push(state);
    }

    /// Sets whether `state` accepts.
    pub fn set_accepting(&mut self, state: StateId, accepting: bool) {
        self.states[state.index()].accepting = accepting;
    }

    /// The symbols the NFA reads.
    pub fn alphabet(&self) -> &SymbolSet {
        &self.alphabet
    }

    /// The initial states.
    pub fn start(&self) -> &[StateId] {
        &self.start
    }

    /// The states, by id.
    pub fn states(&self) -> &[NfaState] {
        &self.states
    }

    /// The number of states.
    pub fn state_count(&self) -> usize {
        self.states.len()
    }

    /// Adds to `set` every state reachable from it by epsilon moves. `mark` is
    /// scratch space of [`Nfa::state_count`] entries, all `false` on entry and
    /// on return.
    pub(crate) fn close(&self, set: &mut Vec<StateId>, mark: &mut [bool]) {
        let mut stack: Vec<StateId> = Vec::with_capacity(set.len());
        for &q in set.iter() {
            if !mark[q.index()] {
                mark[q.index()] = true;
                stack.push(q);
            }
        }
        set.clear();
        while let Some(q) = stack.pop() {
            set.push(q);
            for &r in &self.states[q.index()].eps {
                if !mark[r.index()] {
                    mark[r.index()] = true;
                    stack.push(r);
                }
            }
        }
        for &q in set.iter() {
            mark[q.index()] = false;
        }
        set.sort_unstable();
    }

    /// `true` when the NFA accepts `word` (direct simulation, no DFA).
    pub fn accepts(&self, word: &[Symbol]) -> bool {
        let mut mark = vec![false; self.states.len()];
        let mut cur = self.start.clone();
        self.close(&mut cur, &mut mark);
        for &s in word {
            let mut next: Vec<StateId> = cur
                .iter()
                .flat_map(|q| self.states[q.index()].trans.iter())
                .filter(|&&(t, _)| t == s)
                .map(|&(_, r)| r)
                .collect();
            self.close(&mut next, &mut mark);
            cur = next;
        }
        cur.iter().any(|q| self.states[q.index()].accepting)
    }
}
