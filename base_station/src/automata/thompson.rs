//! Thompson's construction: a task's [`Ast`] to an epsilon-NFA.
//!
//! Thompson's construction (K. Thompson, "Regular expression search
//! algorithm", CACM 1968) is extended with the shuffle `A & B`: each operand's
//! fragment is turned into its minimal DFA, the DFAs are shuffled (a product
//! in which each move advances exactly one side) and minimized operand by
//! operand, and the result is embedded back as a fragment. Its size is still
//! the product of the operands' sizes, which is inherent to shuffle (the
//! minimal DFA of `a1 & ... & an` has 2^n states), but no larger. Construction walks the AST's arena in index order, never
//! recursively, so 10,000 nested groups need no stack.

use std::collections::HashMap;

use super::alphabet::SymbolSet;
use super::determinize::determinize_with_limit;
use super::dfa::Dfa;
use super::ids::{StateId, Symbol};
use super::minimize::minimize;
use super::nfa::Nfa;
use super::regex::{Ast, NodeKind};
use super::{Stage, TooLarge};

impl Nfa {
    /// Thompson's construction: an NFA accepting the language of `ast`, over
    /// `alphabet` (usually the whole mission alphabet).
    ///
    /// # Errors
    /// More than [`DEFAULT_STATE_LIMIT`](super::determinize::DEFAULT_STATE_LIMIT)
    /// states (large shuffles grow as the product of their operands).
    pub fn thompson(ast: &Ast, alphabet: SymbolSet) -> Result<Nfa, TooLarge> {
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
    ) -> Result<Nfa, TooLarge> {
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
                NodeKind::Any => {
                    let s = nfa.add_state(false);
                    for &a in nfa.alphabet.symbols().to_vec().iter() {
                        nfa.add_transition(s, a, s);
                    }
                    Fragment { start: s, end: s }
                }
                // A formula's operator: its sub-expression's automaton by
                // derivatives (its operands' fragments are not needed).
                NodeKind::Not(_) | NodeKind::And(_) | NodeKind::Next(_) | NodeKind::Until(_) => {
                    for &c in node.kind().children() {
                        take(c);
                    }
                    let id = super::regex::NodeId::from_index(i);
                    let d = super::compile::derivative_dfa(&ast.subtree(id), &nfa.alphabet, limit)?;
                    nfa.embed(&d)
                }
                NodeKind::Shuffle(items) => {
                    // Shuffle minimal DFAs, not Thompson fragments: the
                    // product of the operands' minimal automata, minimized
                    // after each operand, stays as small as the language
                    // allows (Thompson fragments multiply their epsilon
                    // states too).
                    let parts: Vec<Fragment> = items.iter().map(|&c| take(c)).collect();
                    let mut acc = nfa.fragment_dfa(parts[0], limit)?;
                    for &f in &parts[1..] {
                        let d = nfa.fragment_dfa(f, limit)?;
                        acc = shuffle_dfas(&acc, &d, limit)?;
                    }
                    nfa.embed(&acc)
                }
            };
            frags[i] = Some(frag);
            // As it grows, not at the end: a long task stops at the limit.
            if nfa.states.len() > limit {
                return Err(TooLarge { stage: Stage::Thompson, limit });
            }
        }
        let root = frags[ast.root().index()].take().expect("the root is built last");
        nfa.add_start(root.start);
        nfa.set_accepting(root.end, true);
        if nfa.states.len() > limit {
            return Err(TooLarge { stage: Stage::Thompson, limit });
        }
        Ok(nfa)
    }

    /// The minimal DFA of a (closed) fragment's language.
    fn fragment_dfa(&self, f: Fragment, limit: usize) -> Result<Dfa, TooLarge> {
        let mut sub = Nfa::new(self.alphabet.clone());
        let mut map: HashMap<StateId, StateId> = HashMap::new();
        let mut stack = vec![f.start];
        map.insert(f.start, sub.add_state(f.start == f.end));
        while let Some(q) = stack.pop() {
            let from = map[&q];
            let st = &self.states[q.index()];
            let moves: Vec<(Option<Symbol>, StateId)> = st
                .eps
                .iter()
                .map(|&r| (None, r))
                .chain(st.trans.iter().map(|&(s, r)| (Some(s), r)))
                .collect();
            for (label, r) in moves {
                let to = match map.get(&r) {
                    Some(&to) => to,
                    None => {
                        let to = sub.add_state(r == f.end);
                        map.insert(r, to);
                        stack.push(r);
                        to
                    }
                };
                match label {
                    None => sub.add_eps(from, to),
                    Some(s) => sub.add_transition(from, s, to),
                }
            }
        }
        sub.add_start(map[&f.start]);
        Ok(minimize(&determinize_with_limit(&sub, limit)?))
    }

    /// A closed fragment accepting the language of `dfa`.
    fn embed(&mut self, dfa: &Dfa) -> Fragment {
        let end = self.add_state(false);
        let ids: Vec<StateId> = dfa.states().map(|_| self.add_state(false)).collect();
        for q in dfa.states().filter(|q| !q.is_dead()) {
            for (c, &s) in dfa.alphabet().symbols().iter().enumerate() {
                let r = dfa.next_by_column(q, c);
                if !r.is_dead() {
                    self.add_transition(ids[q.index()], s, ids[r.index()]);
                }
            }
            if dfa.is_accepting(q) {
                self.add_eps(ids[q.index()], end);
            }
        }
        Fragment { start: ids[dfa.start().index()], end }
    }
}

/// A piece of a Thompson NFA under construction: one entry, one exit, and no
/// move leaving the exit yet.
#[derive(Clone, Copy, Debug)]
struct Fragment {
    start: StateId,
    end: StateId,
}

/// The minimal DFA of L(a) & L(b) (all interleavings): the product of the
/// two automata in which every move advances one side.
fn shuffle_dfas(a: &Dfa, b: &Dfa, limit: usize) -> Result<Dfa, TooLarge> {
    let mut nfa = Nfa::new(a.alphabet().clone());
    let mut index: HashMap<(StateId, StateId), StateId> = HashMap::new();
    let start = (a.start(), b.start());
    index.insert(start, nfa.add_state(a.is_accepting(start.0) && b.is_accepting(start.1)));
    let mut work = vec![start];
    while let Some((p, q)) = work.pop() {
        let from = index[&(p, q)];
        for (c, &s) in a.alphabet().symbols().iter().enumerate() {
            for pair in [(a.next_by_column(p, c), q), (p, b.next_by_column(q, c))] {
                if pair.0.is_dead() || pair.1.is_dead() {
                    continue;
                }
                let to = match index.get(&pair) {
                    Some(&to) => to,
                    None => {
                        if nfa.state_count() >= limit {
                            return Err(TooLarge { stage: Stage::Shuffle, limit });
                        }
                        let to = nfa.add_state(a.is_accepting(pair.0) && b.is_accepting(pair.1));
                        index.insert(pair, to);
                        work.push(pair);
                        to
                    }
                };
                nfa.add_transition(from, s, to);
            }
        }
    }
    nfa.add_start(index[&start]);
    Ok(minimize(&determinize_with_limit(&nfa, limit)?))
}
