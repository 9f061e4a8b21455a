//! DFA minimization by Hopcroft's partition refinement.
//!
//! J. Hopcroft, "An n log n algorithm for minimizing states in a finite
//! automaton" (1971), in the formulation of Knuutila (2001) and with the
//! refinable-partition data structure of Valmari and Lehtinen (2008): blocks
//! are ranges of one permutation of the states, a split moves the marked
//! states to the front of their block, and of the two halves of a split block
//! only the smaller is added to the worklist (unless the block was already
//! waiting, when both are). That bounds the work by O(k n log n) for n states
//! and k symbols. The quadratic table-filling algorithm is not used.
//!
//! The input is first restricted to its reachable states; the output is
//! renumbered by [`Dfa::canonical`], so equal languages give equal tables.
//! Limitation: the inverse transition table takes O(k n) memory.

use super::dfa::{Dfa, DfaBuilder};
use super::ids::StateId;

/// The minimal complete DFA of `dfa`'s language, in canonical numbering.
pub fn minimize(dfa: &Dfa) -> Dfa {
    let dfa = dfa.canonical();
    let n = dfa.state_count();
    let k = dfa.alphabet().len();

    // Inverse transitions in CSR form: preds of t on column c are
    // inv[off[c * n + t] .. off[c * n + t + 1]].
    let mut off = vec![0u32; k * n + 1];
    for q in dfa.states() {
        for c in 0..k {
            off[c * n + dfa.next_by_column(q, c).index() + 1] += 1;
        }
    }
    for i in 1..off.len() {
        off[i] += off[i - 1];
    }
    let mut fill = off.clone();
    let mut inv = vec![StateId::DEAD; k * n];
    for q in dfa.states() {
        for c in 0..k {
            let slot = &mut fill[c * n + dfa.next_by_column(q, c).index()];
            inv[*slot as usize] = q;
            *slot += 1;
        }
    }

    let mut p = Partition::new(n, |q| dfa.is_accepting(StateId::from_index(q)));
    let mut waiting = Worklist::new(k);
    if p.blocks() == 2 {
        let smaller = if p.size(0) <= p.size(1) { 0 } else { 1 };
        for c in 0..k {
            waiting.push(smaller, c);
        }
    }
    let mut splitter = Vec::new();
    let mut touched = Vec::new();
    while let Some((block, c)) = waiting.pop() {
        splitter.clear();
        splitter.extend_from_slice(p.members(block));
        for &s in &splitter {
            let lo = off[c * n + s] as usize;
            let hi = off[c * n + s + 1] as usize;
            for &pred in &inv[lo..hi] {
                if let Some(b) = p.mark(pred.index()) {
                    touched.push(b);
                }
            }
        }
        for b in touched.drain(..) {
            if let Some(new) = p.split(b) {
                for d in 0..k {
                    // If (b, d) waits, both halves must; otherwise the smaller does.
                    if waiting.contains(b, d) || p.size(new) <= p.size(b) {
                        waiting.push(new, d);
                    } else {
                        waiting.push(b, d);
                    }
                }
            }
        }
    }

    // The quotient automaton: one state per block, the dead block first.
    let blocks = p.blocks();
    let dead_block = p.block_of(StateId::DEAD.index());
    let mut id_of = vec![StateId::DEAD; blocks];
    let mut builder = DfaBuilder::new(dfa.alphabet().clone());
    for (b, id) in id_of.iter_mut().enumerate() {
        if b != dead_block {
            *id = builder.add_state(dfa.is_accepting(StateId::from_index(p.members(b)[0])));
        }
    }
    for (b, &from) in id_of.iter().enumerate() {
        if b == dead_block {
            continue;
        }
        let rep = StateId::from_index(p.members(b)[0]);
        for c in 0..k {
            let to = id_of[p.block_of(dfa.next_by_column(rep, c).index())];
            builder.set(from, c, to);
        }
    }
    builder.build(id_of[p.block_of(dfa.start().index())]).canonical()
}

/// A refinable partition of `0..n`.
struct Partition {
    elems: Vec<usize>,
    loc: Vec<usize>,
    block: Vec<usize>,
    first: Vec<usize>,
    end: Vec<usize>,
    /// Elements `first[b]..mid[b]` of block `b` are marked.
    mid: Vec<usize>,
}

impl Partition {
    /// The partition of `0..n` into the states where `pred` holds and the rest
    /// (empty blocks are left out).
    fn new(n: usize, pred: impl Fn(usize) -> bool) -> Self {
        let mut elems: Vec<usize> = (0..n).filter(|&q| pred(q)).collect();
        let split = elems.len();
        elems.extend((0..n).filter(|&q| !pred(q)));
        let mut loc = vec![0; n];
        for (i, &q) in elems.iter().enumerate() {
            loc[q] = i;
        }
        let mut p = Partition {
            elems,
            loc,
            block: vec![0; n],
            first: Vec::new(),
            end: Vec::new(),
            mid: Vec::new(),
        };
        for (lo, hi) in [(0, split), (split, n)] {
            if lo < hi {
                let b = p.first.len();
                p.first.push(lo);
                p.end.push(hi);
                p.mid.push(lo);
                for i in lo..hi {
                    p.block[p.elems[i]] = b;
                }
            }
        }
        p
    }

    fn blocks(&self) -> usize {
        self.first.len()
    }

    fn size(&self, b: usize) -> usize {
        self.end[b] - self.first[b]
    }

    fn members(&self, b: usize) -> &[usize] {
        &self.elems[self.first[b]..self.end[b]]
    }

    fn block_of(&self, q: usize) -> usize {
        self.block[q]
    }

    /// Marks `q`; returns its block when it is the block's first mark.
    fn mark(&mut self, q: usize) -> Option<usize> {
        let b = self.block[q];
        let i = self.loc[q];
        if i < self.mid[b] {
            return None;
        }
        let first_mark = self.mid[b] == self.first[b];
        let j = self.mid[b];
        let other = self.elems[j];
        self.elems.swap(i, j);
        self.loc[q] = j;
        self.loc[other] = i;
        self.mid[b] += 1;
        first_mark.then_some(b)
    }

    /// Splits the marked part of `b` off into a new block, unless all of `b`
    /// is marked. Clears the marks either way.
    fn split(&mut self, b: usize) -> Option<usize> {
        if self.mid[b] == self.end[b] {
            self.mid[b] = self.first[b];
            return None;
        }
        let nb = self.first.len();
        self.first.push(self.first[b]);
        self.end.push(self.mid[b]);
        self.mid.push(self.first[b]);
        self.first[b] = self.mid[b];
        for i in self.first[nb]..self.end[nb] {
            self.block[self.elems[i]] = nb;
        }
        Some(nb)
    }
}

/// The set of waiting (block, column) splitters.
struct Worklist {
    k: usize,
    stack: Vec<(usize, usize)>,
    member: Vec<bool>,
}

impl Worklist {
    fn new(k: usize) -> Self {
        Worklist { k, stack: Vec::new(), member: Vec::new() }
    }

    fn contains(&self, b: usize, c: usize) -> bool {
        self.member.get(b * self.k + c).copied().unwrap_or(false)
    }

    fn push(&mut self, b: usize, c: usize) {
        let i = b * self.k + c;
        if self.member.len() <= i {
            self.member.resize(i + 1, false);
        }
        if !self.member[i] {
            self.member[i] = true;
            self.stack.push((b, c));
        }
    }

    fn pop(&mut self) -> Option<(usize, usize)> {
        let (b, c) = self.stack.pop()?;
        self.member[b * self.k + c] = false;
        Some((b, c))
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::automata::alphabet::SymbolSet;

    #[test]
    fn merges_equivalent_states() {
        // (a + b) a over {a, b}, built with two copies of the middle state.
        let mut b = DfaBuilder::new(SymbolSet::full(2));
        let s = b.add_state(false);
        let m1 = b.add_state(false);
        let m2 = b.add_state(false);
        let f = b.add_state(true);
        b.set(s, 0, m1);
        b.set(s, 1, m2);
        b.set(m1, 0, f);
        b.set(m2, 0, f);
        let d = b.build(s);
        let m = minimize(&d);
        assert_eq!(m.state_count(), 4, "dead, start, middle, final");
        assert!(m.equivalent(&d).unwrap());
    }

    #[test]
    fn states_that_cannot_accept_merge_into_dead() {
        let mut b = DfaBuilder::new(SymbolSet::full(1));
        let s = b.add_state(false);
        let trap = b.add_state(false);
        b.set(s, 0, trap);
        b.set(trap, 0, trap);
        let m = minimize(&b.build(s));
        assert_eq!(m.state_count(), 1);
        assert!(m.start().is_dead());
    }
}
