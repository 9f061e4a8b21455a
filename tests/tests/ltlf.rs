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
use rule_station::automata::derive::Terms;
use rule_station::automata::{
    Alphabet, Distribution, Symbol, SymbolSet, check_trace_closed, determinize, minimize,
};

/// A formula, as the evaluator sees it.
#[derive(Clone, Debug)]
enum F {
    Prop(usize),
    True,
    False,
    Last,
    Not(Box<F>),
    And(Box<F>, Box<F>),
    Or(Box<F>, Box<F>),
    Implies(Box<F>, Box<F>),
    Iff(Box<F>, Box<F>),
    Next(Box<F>),
    WeakNext(Box<F>),
    Eventually(Box<F>),
    Always(Box<F>),
    Until(Box<F>, Box<F>),
    Release(Box<F>, Box<F>),
    WeakUntil(Box<F>, Box<F>),
}

const NAMES: [&str; 3] = ["a", "b", "c"];

impl F {
    /// The formula in the task syntax, fully parenthesized.
    fn text(&self) -> String {
        let b = |x: &F, op: &str, y: &F| format!("({} {op} {})", x.text(), y.text());
        match self {
            F::Prop(i) => NAMES[*i].to_owned(),
            F::True => "true".into(),
            F::False => "false".into(),
            F::Last => "last".into(),
            F::Not(x) => format!("!{}", x.text()),
            F::Next(x) => format!("X {}", x.text()),
            F::WeakNext(x) => format!("WX {}", x.text()),
            F::Eventually(x) => format!("F {}", x.text()),
            F::Always(x) => format!("G {}", x.text()),
            F::And(x, y) => b(x, "&&", y),
            F::Or(x, y) => b(x, "||", y),
            F::Implies(x, y) => b(x, "->", y),
            F::Iff(x, y) => b(x, "<->", y),
            F::Until(x, y) => b(x, "U", y),
            F::Release(x, y) => b(x, "R", y),
            F::WeakUntil(x, y) => b(x, "W", y),
        }
    }

    /// `w, i |= self` by the definitions (w non-empty, i < |w|).
    fn holds(&self, w: &[usize], i: usize) -> bool {
        let n = w.len();
        match self {
            F::Prop(p) => w[i] == *p,
            F::True => true,
            F::False => false,
            F::Last => i + 1 == n,
            F::Not(x) => !x.holds(w, i),
            F::And(x, y) => x.holds(w, i) && y.holds(w, i),
            F::Or(x, y) => x.holds(w, i) || y.holds(w, i),
            F::Implies(x, y) => !x.holds(w, i) || y.holds(w, i),
            F::Iff(x, y) => x.holds(w, i) == y.holds(w, i),
            F::Next(x) => i + 1 < n && x.holds(w, i + 1),
            F::WeakNext(x) => i + 1 >= n || x.holds(w, i + 1),
            F::Eventually(x) => (i..n).any(|j| x.holds(w, j)),
            F::Always(x) => (i..n).all(|j| x.holds(w, j)),
            F::Until(x, y) => (i..n).any(|j| y.holds(w, j) && (i..j).all(|k| x.holds(w, k))),
            F::Release(x, y) => (i..n).all(|j| y.holds(w, j) || (i..j).any(|k| x.holds(w, k))),
            F::WeakUntil(x, y) => {
                F::Until(x.clone(), y.clone()).holds(w, i) || (i..n).all(|j| x.holds(w, j))
            }
        }
    }
}

fn formula() -> impl Strategy<Value = F> {
    let leaf = prop_oneof![
        6 => (0..3usize).prop_map(F::Prop),
        1 => Just(F::True),
        1 => Just(F::False),
        1 => Just(F::Last),
    ];
    leaf.prop_recursive(4, 14, 2, |inner| {
        let u = |f: fn(Box<F>) -> F| inner.clone().prop_map(move |x| f(Box::new(x)));
        let b = |f: fn(Box<F>, Box<F>) -> F| {
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| f(Box::new(x), Box::new(y)))
        };
        prop_oneof![
            u(F::Not),
            u(F::Next),
            u(F::WeakNext),
            u(F::Eventually),
            u(F::Always),
            b(F::And),
            b(F::Or),
            b(F::Implies),
            b(F::Iff),
            b(F::Until),
            b(F::Release),
            b(F::WeakUntil),
        ]
    })
}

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
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn the_translation_accepts_exactly_the_runs_that_satisfy_the_formula(f in formula(), shared in any::<bool>()) {
        let alpha = Alphabet::new(NAMES).unwrap();
        let text = f.text();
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
    let alpha = Alphabet::new(NAMES).unwrap();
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
