//! Formulas of LTL over finite runs against ground truth that shares no
//! code with the translation: a brute-force evaluator of the LTLf semantics
//! (De Giacomo and Vardi's definitions, position by position) on every word
//! up to length 6 over three requests. The translation (parse, derivatives
//! = progression, DFA by derivatives, minimization) must accept exactly the
//! words the evaluator says satisfy the formula; the Thompson construction
//! (formula sub-expressions embedded by their own automata) must agree; and
//! when the expression's certificate calls the formula trace-closed, the
//! minimal DFA's language must be.

use proptest::prelude::*;

mod common;

use common::formula;
use rule_station::automata::derive::Terms;
use rule_station::automata::{
    Alphabet, Distribution, Symbol, SymbolSet, check_trace_closed, determinize, minimize,
};

/// Every word over three requests of length 1 to `len`.
fn words(len: usize) -> Vec<Vec<usize>> {
    let mut all = Vec::new();
    let mut layer: Vec<Vec<usize>> = vec![Vec::new()];
    for _ in 0..len {
        layer = layer
            .iter()
            .flat_map(|w| {
                (0..3).map(move |s| {
                    let mut v = w.clone();
                    v.push(s);
                    v
                })
            })
            .collect();
        all.extend(layer.iter().cloned());
    }
    all
}

fn sym(i: usize) -> Symbol {
    Symbol::new(i).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(rule_tests::cases(300)))]

    #[test]
    fn the_translation_accepts_exactly_the_runs_that_satisfy_the_formula(f in formula(), shared in any::<bool>()) {
        let alpha = Alphabet::new(common::NAMES).unwrap();
        let text = f.text(&common::NAMES);
        let ast = rule_station::automata::ltlf::parse(&text, &alpha).unwrap();
        let dfa = rule_station::automata::compile::min_dfa(&ast, &alpha).unwrap();
        let nfa = rule_station::automata::Nfa::thompson(&ast, alpha.full_set()).unwrap();
        let thompson = minimize(&determinize(&nfa).unwrap());
        let (mut terms, root) = {
            let mut t = Terms::new();
            let (r, _) = t.from_ast(&ast);
            (t, r)
        };
        prop_assert!(!dfa.accepts(&[]), "{text}: a run is never empty");
        for w in words(6) {
            let truth = f.holds(&w, 0);
            let syms: Vec<Symbol> = w.iter().map(|&i| sym(i)).collect();
            prop_assert_eq!(dfa.accepts(&syms), truth, "{} on {:?}", text, w);
            prop_assert_eq!(thompson.accepts(&syms), truth, "{} (Thompson) on {:?}", text, w);
            prop_assert_eq!(terms.accepts(root, &syms), truth, "{} (derivatives) on {:?}", text, w);
        }
        // The certificate never claims a language that is not trace-closed:
        // a and b are independent (robots 0 and 1), c is shared or robot
        // 0's own.
        let c_owners = if shared { vec![0, 1] } else { vec![0] };
        let parts: Vec<SymbolSet> = (0..2)
            .map(|r| {
                let mut s = vec![sym(r)];
                if c_owners.contains(&r) {
                    s.push(sym(2));
                }
                SymbolSet::new(3, s)
            })
            .collect();
        let dist = Distribution::new(3, parts).unwrap();
        if terms.trace_closed(root, &dist) {
            prop_assert!(check_trace_closed(&dfa, &dist).is_ok(), "{text} is called trace-closed");
        }
    }
}

#[test]
fn the_certificate_proves_the_patterns_that_only_count() {
    let alpha = Alphabet::new(common::NAMES).unwrap();
    let dist = Distribution::new(
        3,
        vec![SymbolSet::new(3, [sym(0), sym(2)]), SymbolSet::new(3, [sym(1), sym(2)])],
    )
    .unwrap();
    let closed = |text: &str| {
        let ast = rule_station::automata::ltlf::parse(text, &alpha).unwrap();
        let mut t = Terms::new();
        let (r, _) = t.from_ast(&ast);
        t.trace_closed(r, &dist)
    };
    assert!(closed("F a && F b"));
    assert!(closed("F a && F b && G !c"));
    assert!(closed("F (a || b) -> !F c"));
    assert!(!closed("a && F b"), "b a is not in, a b is");
    assert!(!closed("!b U a"), "a and b are independent: b a and a b are one trace");
    // Determined by the order of requests that one robot serves.
    assert!(closed("!c U a"), "a before the first c, and a and c are robot 0's");
    assert!(closed("(!c U a) && (!c U b) && F c"), "a rendezvous: a and b before c");
    assert!(closed("G (c -> F a)"));
    assert!(!closed("G (a -> F b)"), "a b is in, b a is not");
    assert!(!closed("!c U X a"), "X counts the requests in between");
}

#[test]
fn formulas_with_many_requests_have_few_progressions_along_one_run() {
    // F x0 && ... && F x39: 2^40 states in its minimal DFA, 41 progressions
    // along one run.
    let names: Vec<String> = (0..40).map(|i| format!("x{i}")).collect();
    let alpha = Alphabet::new(names.iter().map(String::as_str)).unwrap();
    let text = names.iter().map(|n| format!("F {n}")).collect::<Vec<_>>().join(" && ");
    let ast = rule_station::automata::ltlf::parse(&text, &alpha).unwrap();
    let mut terms = Terms::new();
    let (root, _) = terms.from_ast(&ast);
    let word: Vec<Symbol> = (0..40).rev().map(sym).collect();
    assert!(terms.accepts(root, &word));
    assert!(!terms.accepts(root, &word[1..]));
    assert!(terms.len() < 2_000, "{}", terms.len());
}

#[test]
fn an_unsatisfiable_formula_is_said_so_with_either_construction() {
    use rule_station::synthesis::{Config, Construction, Status, synthesize};
    let (mission, _) = rule_tests::load_example("rule_city");
    for text in ["false", "L1 && L2", "F L1 && G !L1", "G X true"] {
        let task = rule_station::task::Task::parse_as(
            std::path::Path::new("t.ltl"),
            text.into(),
            &mission.alphabet,
            rule_station::task::Logic::Ltlf,
        )
        .unwrap();
        for construction in [Construction::Explicit, Construction::OnDemand] {
            let s =
                synthesize(&mission, &task, &Config { construction, ..Config::default() }).unwrap();
            assert_eq!(s.status, Status::NoSolutionExists, "{text}");
            let reason = s.reason.unwrap();
            assert!(reason.contains("formula is unsatisfiable"), "{text}: {reason}");
        }
    }
}
