//! Graphviz DOT export of automata, with request names on the edges.
//!
//! States are numbered as in the CLI's JSON: the dead state is left out (it
//! would be the target of every missing edge) and the others are shifted down
//! by one, so the initial state of a non-empty language is 0.

use std::collections::BTreeMap;
use std::fmt::Write;

use super::alphabet::Alphabet;
use super::dfa::Dfa;
use super::ids::StateId;
use super::nfa::Nfa;

/// The public number of a DFA state: the dead state is dropped from the
/// numbering unless it is the only state.
pub fn public_id(dfa: &Dfa, q: StateId) -> usize {
    if dfa.start().is_dead() { q.index() } else { q.index().saturating_sub(1) }
}

fn quote(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}

/// The DOT text of `dfa`, titled `name`.
pub fn dfa_to_dot(dfa: &Dfa, alphabet: &Alphabet, name: &str) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "digraph {} {{", quote(name));
    let _ = writeln!(out, "  rankdir=LR;\n  node [shape=circle];\n  __start [shape=point];");
    for q in dfa.states() {
        if q.is_dead() && !dfa.start().is_dead() {
            continue;
        }
        let shape = if dfa.is_accepting(q) { "doublecircle" } else { "circle" };
        let _ = writeln!(out, "  {} [shape={shape}];", public_id(dfa, q));
    }
    let _ = writeln!(out, "  __start -> {};", public_id(dfa, dfa.start()));
    let mut edges: BTreeMap<(usize, usize), Vec<&str>> = BTreeMap::new();
    for (from, sym, to) in dfa.live_transitions() {
        edges
            .entry((public_id(dfa, from), public_id(dfa, to)))
            .or_default()
            .push(alphabet.name(sym));
    }
    for ((from, to), labels) in edges {
        let _ = writeln!(out, "  {from} -> {to} [label={}];", quote(&labels.join(", ")));
    }
    out.push_str("}\n");
    out
}

/// The DOT text of `nfa`, titled `name`; epsilon moves are labelled `ε`.
pub fn nfa_to_dot(nfa: &Nfa, alphabet: &Alphabet, name: &str) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "digraph {} {{", quote(name));
    let _ = writeln!(out, "  rankdir=LR;\n  node [shape=circle];");
    for (i, st) in nfa.states().iter().enumerate() {
        let shape = if st.accepting { "doublecircle" } else { "circle" };
        let _ = writeln!(out, "  {i} [shape={shape}];");
    }
    for (k, s) in nfa.start().iter().enumerate() {
        let _ = writeln!(out, "  __start{k} [shape=point];\n  __start{k} -> {};", s.index());
    }
    let mut edges: BTreeMap<(usize, usize), Vec<&str>> = BTreeMap::new();
    for (i, st) in nfa.states().iter().enumerate() {
        for r in &st.eps {
            edges.entry((i, r.index())).or_default().push("ε");
        }
        for &(sym, r) in &st.trans {
            edges.entry((i, r.index())).or_default().push(alphabet.name(sym));
        }
    }
    for ((from, to), labels) in edges {
        let _ = writeln!(out, "  {from} -> {to} [label={}];", quote(&labels.join(", ")));
    }
    out.push_str("}\n");
    out
}
