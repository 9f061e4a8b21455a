//! The data-driven task suite of `tests/testdata/tasks.toml`, run against the
//! Thompson NFA, the subset DFA and the minimal DFA.

use rule_station::automata::regex::parse;
use rule_station::automata::{Alphabet, Nfa, Symbol, determinize, minimize};

#[derive(serde::Deserialize)]
struct Suite {
    case: Vec<Case>,
}

#[derive(serde::Deserialize)]
struct Case {
    name: String,
    requests: Vec<String>,
    task: String,
    accept: Vec<String>,
    reject: Vec<String>,
}

fn word(alpha: &Alphabet, text: &str) -> Vec<Symbol> {
    text.split_whitespace()
        .map(|n| alpha.lookup(n).expect("suite words use declared names"))
        .collect()
}

#[test]
fn every_case_agrees_on_every_automaton() {
    let src = include_str!("../testdata/tasks.toml");
    let suite: Suite = toml::from_str(src).unwrap();
    assert!(suite.case.len() >= 8);
    for case in &suite.case {
        let alpha = Alphabet::new(case.requests.iter().cloned()).unwrap();
        let ast = parse(&case.task, &alpha).unwrap_or_else(|e| panic!("{}: {e}", case.name));
        let nfa = Nfa::thompson(&ast, alpha.full_set()).unwrap();
        let dfa = determinize(&nfa).unwrap();
        let min = minimize(&dfa);
        for (words, expected) in [(&case.accept, true), (&case.reject, false)] {
            for w in words {
                let w_syms = word(&alpha, w);
                assert_eq!(nfa.accepts(&w_syms), expected, "{}: NFA on `{w}`", case.name);
                assert_eq!(dfa.accepts(&w_syms), expected, "{}: DFA on `{w}`", case.name);
                assert_eq!(min.accepts(&w_syms), expected, "{}: minimal DFA on `{w}`", case.name);
            }
        }
    }
}
