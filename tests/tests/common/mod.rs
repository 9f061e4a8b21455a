//! Proptest strategies shared by the integration tests.

use proptest::prelude::*;
use rule_station::automata::regex::parse;
use rule_station::automata::{Alphabet, Nfa, Symbol};
use rule_tests::F;

/// The request names of the random tasks.
pub const NAMES: [&str; 3] = ["a", "b", "c"];

/// A random task over [`NAMES`]: concatenations, unions, shuffles,
/// options, and stars when `star`, about `size` nodes.
#[allow(dead_code)]
pub fn regex_text(size: u32, star: bool) -> impl Strategy<Value = String> {
    let leaf = (0..3usize).prop_map(|i| NAMES[i].to_owned());
    leaf.prop_recursive(3, size, 2, move |inner| {
        let stars = if star { 1 } else { 0 };
        prop_oneof![
            3 => (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} {b})")),
            2 => (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} + {b})")),
            1 => (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} & {b})")),
            1 => inner.clone().prop_map(|a| format!("({a})?")),
            stars => inner.prop_map(|a| format!("({a})*")),
        ]
    })
}

/// A random formula over [`NAMES`] of every LTLf operator, about 14
/// nodes.
#[allow(dead_code)]
pub fn formula() -> impl Strategy<Value = rule_tests::F> {
    use rule_tests::F;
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

/// A task judged independently of the derivatives: a regular expression's
/// Thompson NFA, or a formula's brute-force evaluator.
#[allow(dead_code)]
pub enum Oracle {
    Nfa(Nfa),
    Formula(F),
}

#[allow(dead_code)]
impl Oracle {
    /// The oracle of the task `text` over `names`: `formula` when it is
    /// one.
    pub fn new(text: &str, formula: Option<&F>, names: &Alphabet) -> Oracle {
        match formula {
            Some(f) => Oracle::Formula(f.clone()),
            None => {
                Oracle::Nfa(Nfa::thompson(&parse(text, names).unwrap(), names.full_set()).unwrap())
            }
        }
    }

    pub fn accepts(&self, w: &[Symbol]) -> bool {
        match self {
            Oracle::Nfa(n) => n.accepts(w),
            Oracle::Formula(f) => f.satisfied_by(w),
        }
    }

    /// `true` when some continuation over `allowed` of `prefix` is
    /// accepted (for a formula, among those of up to 6 requests).
    pub fn continues(&self, prefix: &[Symbol], allowed: &[Symbol]) -> bool {
        match self {
            Oracle::Nfa(n) => accepts_some_continuation(n, prefix, allowed),
            Oracle::Formula(f) => {
                let mut layer = vec![prefix.to_vec()];
                for _ in 0..=6 {
                    if layer.iter().any(|w| f.satisfied_by(w)) {
                        return true;
                    }
                    layer = layer
                        .iter()
                        .flat_map(|w| {
                            allowed.iter().map(move |&a| {
                                let mut v = w.clone();
                                v.push(a);
                                v
                            })
                        })
                        .collect();
                }
                false
            }
        }
    }
}

/// `true` when the NFA, after reading `prefix`, accepts some word over
/// `allowed` (a subset search, independent of the derivatives).
#[allow(dead_code)]
fn accepts_some_continuation(nfa: &Nfa, prefix: &[Symbol], allowed: &[Symbol]) -> bool {
    use std::collections::{BTreeSet, VecDeque};
    let states = nfa.states();
    let close = |set: BTreeSet<usize>| {
        let mut out = set.clone();
        let mut stack: Vec<usize> = set.into_iter().collect();
        while let Some(q) = stack.pop() {
            for e in &states[q].eps {
                if out.insert(e.index()) {
                    stack.push(e.index());
                }
            }
        }
        out
    };
    let step = |set: &BTreeSet<usize>, a: Symbol| {
        close(
            set.iter()
                .flat_map(|&q| {
                    states[q].trans.iter().filter(|(s, _)| *s == a).map(|(_, r)| r.index())
                })
                .collect(),
        )
    };
    let mut cur = close(nfa.start().iter().map(|q| q.index()).collect());
    for &a in prefix {
        cur = step(&cur, a);
    }
    let mut seen = BTreeSet::from([cur.clone()]);
    let mut queue = VecDeque::from([cur]);
    while let Some(set) = queue.pop_front() {
        if set.iter().any(|&q| states[q].accepting) {
            return true;
        }
        for &a in allowed {
            let next = step(&set, a);
            if !next.is_empty() && seen.insert(next.clone()) {
                queue.push_back(next);
            }
        }
    }
    false
}

/// The language of a random task: a formula's when it has one.
#[allow(dead_code)]
pub fn logic(formula: Option<&F>) -> rule_station::task::Logic {
    match formula {
        Some(_) => rule_station::task::Logic::Ltlf,
        None => rule_station::task::Logic::Regex,
    }
}
