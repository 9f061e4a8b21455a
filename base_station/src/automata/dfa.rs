//! Dense deterministic automata.
//!
//! A [`Dfa`] is complete: every state has a transition on every symbol of its
//! [`SymbolSet`], stored row-major in one table (`next = table[state * stride +
//! column]`, regex-automata's dense DFA layout). State 0 is always the dead
//! state ([`StateId::DEAD`]): non-accepting, looping on every symbol. Missing
//! transitions of a partial automaton go to it, so "complete the DFA" is part
//! of every construction and [`Dfa::complement`] is exact.

use std::collections::VecDeque;

use super::alphabet::SymbolSet;
use super::ids::{StateId, Symbol};

/// A complete deterministic automaton over a [`SymbolSet`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Dfa {
    alphabet: SymbolSet,
    table: Vec<StateId>,
    accepting: Vec<bool>,
    start: StateId,
}

/// Incremental construction of a [`Dfa`], used by every algorithm that makes
/// one. It starts with the dead state.
#[derive(Clone, Debug)]
pub(crate) struct DfaBuilder {
    alphabet: SymbolSet,
    table: Vec<StateId>,
    accepting: Vec<bool>,
}

impl DfaBuilder {
    /// A builder holding only the dead state.
    pub(crate) fn new(alphabet: SymbolSet) -> Self {
        let stride = alphabet.len();
        DfaBuilder { alphabet, table: vec![StateId::DEAD; stride], accepting: vec![false] }
    }

    /// Adds a state whose transitions all go to the dead state.
    pub(crate) fn add_state(&mut self, accepting: bool) -> StateId {
        let id = StateId::from_index(self.accepting.len());
        self.accepting.push(accepting);
        self.table.extend(std::iter::repeat_n(StateId::DEAD, self.alphabet.len()));
        id
    }

    /// The number of states so far, the dead state included.
    pub(crate) fn len(&self) -> usize {
        self.accepting.len()
    }

    /// Sets the transition of `from` on column `column`.
    pub(crate) fn set(&mut self, from: StateId, column: usize, to: StateId) {
        let stride = self.alphabet.len();
        self.table[from.index() * stride + column] = to;
    }

    /// Finishes the automaton with `start` as its initial state.
    pub(crate) fn build(self, start: StateId) -> Dfa {
        Dfa { alphabet: self.alphabet, table: self.table, accepting: self.accepting, start }
    }
}

impl Dfa {
    /// The automaton accepting nothing over `alphabet`.
    pub fn empty(alphabet: SymbolSet) -> Dfa {
        DfaBuilder::new(alphabet).build(StateId::DEAD)
    }

    /// The automaton accepting exactly `word` over `alphabet` (empty when a
    /// symbol of the word is outside the alphabet).
    pub fn word(alphabet: SymbolSet, word: &[Symbol]) -> Dfa {
        let mut b = DfaBuilder::new(alphabet);
        if word.iter().any(|&s| !b.alphabet.contains(s)) {
            return b.build(StateId::DEAD);
        }
        let start = b.add_state(word.is_empty());
        let mut cur = start;
        for (i, &s) in word.iter().enumerate() {
            let next = b.add_state(i + 1 == word.len());
            let col = b.alphabet.column(s).expect("checked above");
            b.set(cur, col, next);
            cur = next;
        }
        b.build(start)
    }

    /// The symbols this automaton reads.
    pub fn alphabet(&self) -> &SymbolSet {
        &self.alphabet
    }

    /// The initial state.
    pub fn start(&self) -> StateId {
        self.start
    }

    /// The number of states, the dead state included.
    pub fn state_count(&self) -> usize {
        self.accepting.len()
    }

    /// The number of states without the dead state, unless the dead state is
    /// the only one (the empty language), which is then counted. This is the
    /// `states` of the CLI's JSON.
    pub fn live_state_count(&self) -> usize {
        if self.start.is_dead() { 1 } else { self.state_count() - 1 }
    }

    /// Every state id, the dead state first.
    pub fn states(&self) -> impl ExactSizeIterator<Item = StateId> + use<> {
        (0..self.state_count()).map(StateId::from_index)
    }

    /// `true` when `state` is accepting.
    pub fn is_accepting(&self, state: StateId) -> bool {
        self.accepting[state.index()]
    }

    /// The accepting states.
    pub fn accepting_states(&self) -> impl Iterator<Item = StateId> + '_ {
        self.states().filter(|&q| self.is_accepting(q))
    }

    /// The successor of `state` on column `column`.
    pub fn next_by_column(&self, state: StateId, column: usize) -> StateId {
        self.table[state.index() * self.alphabet.len() + column]
    }

    /// The successor of `state` on `sym`, or `None` when `sym` is not in the
    /// automaton's alphabet.
    pub fn next(&self, state: StateId, sym: Symbol) -> Option<StateId> {
        self.alphabet.column(sym).map(|c| self.next_by_column(state, c))
    }

    /// The state reached from `state` by reading `word`; `None` when the word
    /// leaves the alphabet.
    pub fn run_from(&self, state: StateId, word: &[Symbol]) -> Option<StateId> {
        word.iter().try_fold(state, |q, &s| self.next(q, s))
    }

    /// `true` when the automaton accepts `word`. A word with a symbol outside
    /// the alphabet is rejected.
    pub fn accepts(&self, word: &[Symbol]) -> bool {
        self.run_from(self.start, word).is_some_and(|q| self.is_accepting(q))
    }

    /// The transitions `(from, symbol, to)` that do not enter the dead state,
    /// in state and symbol order, from live states only.
    pub fn live_transitions(&self) -> impl Iterator<Item = (StateId, Symbol, StateId)> + '_ {
        self.states().filter(|q| !q.is_dead()).flat_map(move |q| {
            self.alphabet.symbols().iter().enumerate().filter_map(move |(c, &s)| {
                let to = self.next_by_column(q, c);
                (!to.is_dead()).then_some((q, s, to))
            })
        })
    }

    /// A shortest word from `from` to an accepting state, or `None` if no
    /// accepting state is reachable from it.
    pub fn shortest_word_from(&self, from: StateId) -> Option<Vec<Symbol>> {
        let n = self.state_count();
        let mut parent: Vec<Option<(StateId, usize)>> = vec![None; n];
        let mut seen = vec![false; n];
        let mut queue = VecDeque::from([from]);
        seen[from.index()] = true;
        while let Some(q) = queue.pop_front() {
            if self.is_accepting(q) {
                let mut word = Vec::new();
                let mut cur = q;
                while let Some((p, c)) = parent[cur.index()] {
                    word.push(self.alphabet.symbols()[c]);
                    cur = p;
                }
                word.reverse();
                return Some(word);
            }
            for c in 0..self.alphabet.len() {
                let r = self.next_by_column(q, c);
                if !seen[r.index()] {
                    seen[r.index()] = true;
                    parent[r.index()] = Some((q, c));
                    queue.push_back(r);
                }
            }
        }
        None
    }

    /// A shortest accepted word, or `None` when the language is empty.
    pub fn shortest_word(&self) -> Option<Vec<Symbol>> {
        self.shortest_word_from(self.start)
    }

    /// `true` when the language is empty.
    pub fn is_empty(&self) -> bool {
        self.shortest_word().is_none()
    }

    /// A breadth-first tree of shortest access words: for every state, the
    /// state and symbol it is first reached from (`None` for the start and
    /// for unreachable states). Linear in the automaton's size, where the
    /// words themselves would be quadratic; [`Dfa::access_word`] reads one.
    pub fn access_tree(&self) -> Vec<Option<(StateId, Symbol)>> {
        let n = self.state_count();
        let mut parent: Vec<Option<(StateId, Symbol)>> = vec![None; n];
        let mut seen = vec![false; n];
        seen[self.start.index()] = true;
        let mut queue = VecDeque::from([self.start]);
        while let Some(q) = queue.pop_front() {
            for c in 0..self.alphabet.len() {
                let r = self.next_by_column(q, c);
                if !seen[r.index()] {
                    seen[r.index()] = true;
                    parent[r.index()] = Some((q, self.alphabet.symbols()[c]));
                    queue.push_back(r);
                }
            }
        }
        parent
    }

    /// A shortest word that reaches `q`, read from `tree` (made by
    /// [`Dfa::access_tree`]); `None` when `q` is unreachable.
    pub fn access_word(
        &self,
        tree: &[Option<(StateId, Symbol)>],
        q: StateId,
    ) -> Option<Vec<Symbol>> {
        let mut word = Vec::new();
        let mut at = q;
        while at != self.start {
            let (p, a) = tree.get(at.index()).copied().flatten()?;
            word.push(a);
            at = p;
        }
        word.reverse();
        Some(word)
    }

    /// The same table with `state` as the initial state, so that the language
    /// of any state can be examined.
    pub fn with_start(&self, state: StateId) -> Dfa {
        Dfa { start: state, ..self.clone() }
    }

    /// The automaton of the complement, Sigma* minus L, over the same alphabet.
    pub fn complement(&self) -> Dfa {
        // The old dead state becomes an accepting sink, so every state moves up
        // by one and a fresh dead state takes id 0.
        let mut b = DfaBuilder::new(self.alphabet.clone());
        for q in self.states() {
            b.add_state(!self.is_accepting(q));
        }
        let shift = |q: StateId| StateId::from_index(q.index() + 1);
        for q in self.states() {
            for c in 0..self.alphabet.len() {
                b.set(shift(q), c, shift(self.next_by_column(q, c)));
            }
        }
        b.build(shift(self.start)).canonical()
    }

    /// The same automaton restricted to the states reachable from the start,
    /// renumbered in breadth-first order (dead state 0, then the start, then
    /// by column). Isomorphic automata get identical tables, so a minimal DFA
    /// is unique.
    pub fn canonical(&self) -> Dfa {
        let n = self.state_count();
        let mut map: Vec<Option<StateId>> = vec![None; n];
        map[StateId::DEAD.index()] = Some(StateId::DEAD);
        let mut b = DfaBuilder::new(self.alphabet.clone());
        let mut order = Vec::new();
        let start = if self.start.is_dead() {
            StateId::DEAD
        } else {
            let s = b.add_state(self.is_accepting(self.start));
            map[self.start.index()] = Some(s);
            order.push(self.start);
            s
        };
        let mut i = 0;
        while i < order.len() {
            let q = order[i];
            i += 1;
            let from = map[q.index()].expect("queued states are mapped");
            for c in 0..self.alphabet.len() {
                let r = self.next_by_column(q, c);
                let to = match map[r.index()] {
                    Some(to) => to,
                    None => {
                        let to = b.add_state(self.is_accepting(r));
                        map[r.index()] = Some(to);
                        order.push(r);
                        to
                    }
                };
                b.set(from, c, to);
            }
        }
        b.build(start)
    }

    /// A shortest word accepted by exactly one of `self` and `other`, or
    /// `None` when their languages are equal.
    ///
    /// # Errors
    /// The automata read different alphabets.
    pub fn distinguishing_word(
        &self,
        other: &Dfa,
    ) -> Result<Option<Vec<Symbol>>, AlphabetMismatch> {
        if self.alphabet != other.alphabet {
            return Err(AlphabetMismatch);
        }
        Ok(distinguish(self, self.start, other, other.start))
    }

    /// `true` when both automata accept the same language.
    ///
    /// # Errors
    /// The automata read different alphabets.
    pub fn equivalent(&self, other: &Dfa) -> Result<bool, AlphabetMismatch> {
        Ok(self.distinguishing_word(other)?.is_none())
    }
}

/// Two automata that must share an alphabet do not.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the automata read different alphabets")]
pub struct AlphabetMismatch;

/// A shortest word `v` such that exactly one of `a` from `p` and `b` from `q`
/// accepts `v`. Both automata must read the same alphabet.
pub(crate) fn distinguish(a: &Dfa, p: StateId, b: &Dfa, q: StateId) -> Option<Vec<Symbol>> {
    use std::collections::HashMap;
    use std::collections::hash_map::Entry;
    type Pair = (StateId, StateId);
    let mut parent: HashMap<Pair, Option<(Pair, usize)>> = HashMap::from([((p, q), None)]);
    let mut queue = VecDeque::from([(p, q)]);
    while let Some((x, y)) = queue.pop_front() {
        if a.is_accepting(x) != b.is_accepting(y) {
            let mut word = Vec::new();
            let mut cur = (x, y);
            while let Some(Some((prev, c))) = parent.get(&cur) {
                word.push(a.alphabet.symbols()[*c]);
                cur = *prev;
            }
            word.reverse();
            return Some(word);
        }
        for c in 0..a.alphabet.len() {
            let next = (a.next_by_column(x, c), b.next_by_column(y, c));
            if let Entry::Vacant(slot) = parent.entry(next) {
                slot.insert(Some(((x, y), c)));
                queue.push_back(next);
            }
        }
    }
    None
}

#[cfg(test)]
mod test {
    use super::*;

    fn sym(i: usize) -> Symbol {
        Symbol::new(i).unwrap()
    }

    /// a b* over {a, b}.
    fn ab_star() -> Dfa {
        let mut b = DfaBuilder::new(SymbolSet::full(2));
        let s = b.add_state(false);
        let t = b.add_state(true);
        b.set(s, 0, t);
        b.set(t, 1, t);
        b.build(s)
    }

    #[test]
    fn accepts_and_rejects() {
        let d = ab_star();
        assert!(d.accepts(&[sym(0)]));
        assert!(d.accepts(&[sym(0), sym(1), sym(1)]));
        assert!(!d.accepts(&[]));
        assert!(!d.accepts(&[sym(1)]));
        assert!(!d.accepts(&[sym(0), sym(5)]), "symbols outside the alphabet are rejected");
        assert_eq!(d.shortest_word(), Some(vec![sym(0)]));
        assert_eq!(d.live_state_count(), 2);
    }

    #[test]
    fn complement_flips_every_word() {
        let d = ab_star();
        let c = d.complement();
        assert!(c.start().index() != 0);
        for w in [vec![], vec![sym(0)], vec![sym(1), sym(0)], vec![sym(0), sym(1)]] {
            assert_ne!(d.accepts(&w), c.accepts(&w), "{w:?}");
        }
        assert!(!c.is_accepting(StateId::DEAD));
        assert!(d.equivalent(&c.complement()).unwrap());
    }

    #[test]
    fn distinguishing_word_is_shortest() {
        let d = ab_star();
        let e = Dfa::empty(SymbolSet::full(2));
        assert_eq!(d.distinguishing_word(&e).unwrap(), Some(vec![sym(0)]));
        assert!(e.is_empty());
        assert_eq!(e.live_state_count(), 1);
        assert_eq!(d.distinguishing_word(&Dfa::empty(SymbolSet::full(3))), Err(AlphabetMismatch));
    }

    #[test]
    fn canonical_numbers_breadth_first() {
        // Build a b* with the states in reverse order and an unreachable state.
        let mut b = DfaBuilder::new(SymbolSet::full(2));
        let junk = b.add_state(true);
        let t = b.add_state(true);
        let s = b.add_state(false);
        b.set(s, 0, t);
        b.set(t, 1, t);
        b.set(junk, 0, junk);
        let d = b.build(s).canonical();
        assert_eq!(d, ab_star());
    }
}
