//! Trace theory over a distribution (paper, Def. 4; Mazurkiewicz 1995).
//!
//! Two words are trace-equivalent when every robot sees the same projection;
//! equivalently, one is obtained from the other by swapping adjacent
//! independent requests. A language is trace-closed when it contains, with
//! each word, its whole trace class.
//!
//! For a minimal complete DFA, L is trace-closed iff for every reachable state
//! q and every independent pair (a, b): delta(q, ab) = delta(q, ba) (the dead
//! state counts as a state). The check is O(|Q| |Sigma|^2). When two such
//! states differ they are distinguishable (the DFA is minimal), so a suffix v
//! tells them apart, and u a b v / u b a v (u reaching q) is a witness pair.

use super::alphabet::Distribution;
use super::dfa::{Dfa, distinguish};
use super::ids::Symbol;
use super::minimize::minimize;

/// A word of the language whose trace class leaves it: `swapped` is `word`
/// with two adjacent independent requests exchanged, and is not accepted.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TraceWitness {
    /// A word the automaton accepts.
    pub word: Vec<Symbol>,
    /// The same word with one adjacent independent pair swapped, rejected.
    pub swapped: Vec<Symbol>,
    /// The position of the swapped pair in both words.
    pub at: usize,
}

/// Checks whether L(dfa) is trace-closed over `dist`.
///
/// The DFA need not be minimal: it is minimized first (a no-op on the
/// pipeline's already minimal automata, up to renumbering).
///
/// # Errors
/// A [`TraceWitness`] when the language is not trace-closed.
pub fn check_trace_closed(dfa: &Dfa, dist: &Distribution) -> Result<(), TraceWitness> {
    let dfa = minimize(dfa);
    let access = dfa.access_tree();
    let symbols = dfa.alphabet().symbols();
    let pairs: Vec<(usize, usize)> = (0..symbols.len())
        .flat_map(|i| (i + 1..symbols.len()).map(move |j| (i, j)))
        .filter(|&(i, j)| dist.independent(symbols[i], symbols[j]))
        .collect();
    // States in breadth-first order (the canonical numbering), so the witness
    // prefix is as short as any.
    for q in dfa.states() {
        let reachable = q == dfa.start() || access[q.index()].is_some();
        if !reachable {
            continue;
        }
        for &(i, j) in &pairs {
            let ab = dfa.next_by_column(dfa.next_by_column(q, i), j);
            let ba = dfa.next_by_column(dfa.next_by_column(q, j), i);
            if ab == ba {
                continue;
            }
            let v = distinguish(&dfa, ab, &dfa, ba).expect("distinct states of a minimal DFA");
            let u = dfa.access_word(&access, q).unwrap_or_default();
            let (a, b) = (symbols[i], symbols[j]);
            let build = |x: Symbol, y: Symbol| {
                let mut w = u.clone();
                w.extend([x, y]);
                w.extend_from_slice(&v);
                w
            };
            let (w_ab, w_ba) = (build(a, b), build(b, a));
            let (word, swapped) = if dfa.accepts(&w_ab) { (w_ab, w_ba) } else { (w_ba, w_ab) };
            return Err(TraceWitness { word, swapped, at: u.len() });
        }
    }
    Ok(())
}

/// `true` when `w1` and `w2` are trace-equivalent: equal projections onto
/// every part of `dist`.
pub fn trace_equivalent(w1: &[Symbol], w2: &[Symbol], dist: &Distribution) -> bool {
    dist.parts().iter().all(|part| {
        w1.iter().filter(|&&s| part.contains(s)).eq(w2.iter().filter(|&&s| part.contains(s)))
    })
}
