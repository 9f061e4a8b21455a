//! Nondeterministic automata with epsilon moves, and Thompson's construction
//! from a task's [`Ast`].
//!
//! One representation serves every NFA of the pipeline: the Thompson NFA of
//! the task, the projection of a DFA onto a sub-alphabet (erased symbols turn
//! into epsilon moves), and the product P_i = T_i (x) Â_i of Definition 6, whose
//! epsilon-labelled moves are the robot driving without serving.
//!
//! Thompson's construction (K. Thompson, "Regular expression search
//! algorithm", CACM 1968) is extended with the shuffle `A & B`: the fragment of
//! a shuffle is the product of its operands' fragments in which each move
//! advances exactly one side. Its size is the product of the operands' sizes,
//! which is inherent to shuffle (the minimal DFA of `a1 & ... & an` has 2^n
//! states). Construction walks the AST's arena in index order, never
//! recursively, so 10,000 nested groups need no stack.

use std::collections::HashMap;

use super::alphabet::SymbolSet;
use super::determinize::DeterminizeError;
use super::ids::{StateId, Symbol};
use super::regex::{Ast, NodeKind};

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
    alphabet: SymbolSet,
    states: Vec<NfaState>,
    start: Vec<StateId>,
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

    /// Thompson's construction: an NFA accepting the language of `ast`, over
    /// `alphabet` (usually the whole mission alphabet).
    ///
    /// # Errors
    /// More than [`DEFAULT_STATE_LIMIT`](super::determinize::DEFAULT_STATE_LIMIT)
    /// states (large shuffles grow as the product of their operands).
    pub fn thompson(ast: &Ast, alphabet: SymbolSet) -> Result<Nfa, DeterminizeError> {
        Self::thompson_with_limit(ast, alphabet, super::determinize::DEFAULT_STATE_LIMIT)
    }

    /// [`Nfa::thompson`] with an explicit state limit.
    ///
    /// # Errors
    /// More than `limit` states.
    pub fn thompson_with_limit(
        ast: &Ast,
        alphabet: SymbolSet,
        limit: usize,
    ) -> Result<Nfa, DeterminizeError> {
        let mut nfa = Nfa::new(alphabet);
        let mut frags: Vec<Option<Fragment>> = vec![None; ast.nodes().len()];
        for (i, node) in ast.nodes().iter().enumerate() {
            let mut take = |id: super::regex::NodeId| {
                frags[id.index()].take().expect("every node is the child of one parent")
            };
            let frag = match node.kind() {
                NodeKind::Symbol(sym) => {
                    let (s, e) = (nfa.add_state(false), nfa.add_state(false));
                    nfa.add_transition(s, *sym, e);
                    Fragment { start: s, end: e }
                }
                NodeKind::Empty => {
                    let s = nfa.add_state(false);
                    Fragment { start: s, end: s }
                }
                NodeKind::Concat(items) => {
                    let parts: Vec<Fragment> = items.iter().map(|&c| take(c)).collect();
                    for w in parts.windows(2) {
                        nfa.add_eps(w[0].end, w[1].start);
                    }
                    Fragment { start: parts[0].start, end: parts[parts.len() - 1].end }
                }
                NodeKind::Union(items) => {
                    let parts: Vec<Fragment> = items.iter().map(|&c| take(c)).collect();
                    let (s, e) = (nfa.add_state(false), nfa.add_state(false));
                    for p in parts {
                        nfa.add_eps(s, p.start);
                        nfa.add_eps(p.end, e);
                    }
                    Fragment { start: s, end: e }
                }
                NodeKind::Star(c) => {
                    let f = take(*c);
                    let (s, e) = (nfa.add_state(false), nfa.add_state(false));
                    nfa.add_eps(s, f.start);
                    nfa.add_eps(s, e);
                    nfa.add_eps(f.end, f.start);
                    nfa.add_eps(f.end, e);
                    Fragment { start: s, end: e }
                }
                NodeKind::Optional(c) => {
                    let f = take(*c);
                    let (s, e) = (nfa.add_state(false), nfa.add_state(false));
                    nfa.add_eps(s, f.start);
                    nfa.add_eps(s, e);
                    nfa.add_eps(f.end, e);
                    Fragment { start: s, end: e }
                }
                NodeKind::Shuffle(items) => {
                    let mut parts = items.iter().map(|&c| take(c));
                    let first = parts.next().expect("a shuffle has operands");
                    let mut acc = first;
                    for f in parts {
                        acc = nfa.shuffle(acc, f, limit)?;
                    }
                    acc
                }
            };
            frags[i] = Some(frag);
        }
        let root = frags[ast.root().index()].take().expect("the root is built last");
        nfa.add_start(root.start);
        nfa.set_accepting(root.end, true);
        if nfa.states.len() > limit {
            return Err(DeterminizeError { limit });
        }
        Ok(nfa)
    }

    /// The fragment of `a & b`: pairs of states, each move advancing one side.
    fn shuffle(
        &mut self,
        a: Fragment,
        b: Fragment,
        limit: usize,
    ) -> Result<Fragment, DeterminizeError> {
        let mut index: HashMap<(StateId, StateId), StateId> = HashMap::new();
        let start = self.add_state(false);
        index.insert((a.start, b.start), start);
        let mut work = vec![(a.start, b.start)];
        while let Some((p, q)) = work.pop() {
            let from = index[&(p, q)];
            let (sp, sq) = (self.states[p.index()].clone(), self.states[q.index()].clone());
            let moves = sp
                .eps
                .iter()
                .map(|&r| (None, (r, q)))
                .chain(sp.trans.iter().map(|&(s, r)| (Some(s), (r, q))))
                .chain(sq.eps.iter().map(|&r| (None, (p, r))))
                .chain(sq.trans.iter().map(|&(s, r)| (Some(s), (p, r))));
            for (label, pair) in moves.collect::<Vec<_>>() {
                let to = match index.get(&pair) {
                    Some(&to) => to,
                    None => {
                        if self.states.len() >= limit {
                            return Err(DeterminizeError { limit });
                        }
                        let to = self.add_state(false);
                        index.insert(pair, to);
                        work.push(pair);
                        to
                    }
                };
                match label {
                    None => self.add_eps(from, to),
                    Some(s) => self.add_transition(from, s, to),
                }
            }
        }
        let end = match index.get(&(a.end, b.end)) {
            Some(&e) => e,
            // Both operands accept some word, so the pair of ends is reachable;
            // this arm only keeps the fragment well-formed.
            None => self.add_state(false),
        };
        Ok(Fragment { start, end })
    }
}

/// A piece of a Thompson NFA under construction: one entry, one exit, and no
/// move leaving the exit yet.
#[derive(Clone, Copy, Debug)]
struct Fragment {
    start: StateId,
    end: StateId,
}
