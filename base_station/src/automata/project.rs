//! Projection of a language onto a sub-alphabet (paper, Sec. 2): erase every
//! symbol outside the sub-alphabet. On automata: relabel the erased moves as
//! epsilon, take the epsilon-closure, determinize and minimize.

use super::TooLarge;
use super::alphabet::SymbolSet;
use super::determinize::determinize;
use super::dfa::Dfa;
use super::minimize::minimize;
use super::nfa::Nfa;

/// The epsilon-NFA of L(dfa) projected onto `onto`: the DFA's states and
/// moves, with the symbols outside `onto` turned into epsilon moves. Moves into
/// the dead state are dropped (they lead to no accepted word).
pub fn projection_nfa(dfa: &Dfa, onto: &SymbolSet) -> Nfa {
    let mut nfa = Nfa::new(onto.clone());
    for q in dfa.states() {
        nfa.add_state(dfa.is_accepting(q));
    }
    for (from, sym, to) in dfa.live_transitions() {
        if onto.contains(sym) {
            nfa.add_transition(from, sym, to);
        } else {
            nfa.add_eps(from, to);
        }
    }
    nfa.add_start(dfa.start());
    nfa
}

/// The minimal DFA of L(dfa) projected onto `onto` (A|S in the paper).
///
/// # Errors
/// The determinized projection exceeds the state limit.
pub fn project(dfa: &Dfa, onto: &SymbolSet) -> Result<Dfa, TooLarge> {
    Ok(minimize(&determinize(&projection_nfa(dfa, onto))?))
}
