//! Laws of the automata engine, checked against brute-force oracles that
//! enumerate every word up to a bound over small alphabets.

use std::collections::HashSet;

use proptest::prelude::*;
use rule_station::automata::derive::Terms;
use rule_station::automata::dfa::Dfa;
use rule_station::automata::regex::{Ast, NodeKind, parse};
use rule_station::automata::trace::check_trace_closed;
use rule_station::automata::{
    Alphabet, Distribution, Nfa, Symbol, SymbolSet, determinize, intersection, minimize, project,
    synchronous_product,
};
use rule_station::synthesis::task_automaton::certify;

const NAMES: [&str; 3] = ["a", "b", "c"];
const BOUND: usize = 5;

type Word = Vec<Symbol>;

fn sym(i: usize) -> Symbol {
    Symbol::new(i).unwrap()
}

fn alphabet(k: usize) -> Alphabet {
    Alphabet::new(NAMES[..k].iter().copied()).unwrap()
}

/// Every word over `symbols` of length at most `bound`.
fn words(symbols: &[Symbol], bound: usize) -> Vec<Word> {
    let mut all = vec![vec![]];
    let mut layer = vec![vec![]];
    for _ in 0..bound {
        layer = layer
            .iter()
            .flat_map(|w: &Word| {
                symbols.iter().map(move |&s| {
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

fn interleavings(a: &[Symbol], b: &[Symbol], out: &mut HashSet<Word>, prefix: &mut Word) {
    if a.is_empty() || b.is_empty() {
        let mut w = prefix.clone();
        w.extend_from_slice(a);
        w.extend_from_slice(b);
        out.insert(w);
        return;
    }
    prefix.push(a[0]);
    interleavings(&a[1..], b, out, prefix);
    prefix.pop();
    prefix.push(b[0]);
    interleavings(a, &b[1..], out, prefix);
    prefix.pop();
}

/// The words of the AST's language up to `bound`, by set semantics.
fn language(ast: &Ast, bound: usize) -> HashSet<Word> {
    let mut langs: Vec<HashSet<Word>> = Vec::new();
    let cat = |x: &HashSet<Word>, y: &HashSet<Word>| -> HashSet<Word> {
        let mut out = HashSet::new();
        for u in x {
            for v in y {
                if u.len() + v.len() <= bound {
                    out.insert(u.iter().chain(v).copied().collect());
                }
            }
        }
        out
    };
    for node in ast.nodes() {
        let l = match node.kind() {
            NodeKind::Symbol(s) => HashSet::from([vec![*s]]),
            NodeKind::Empty => HashSet::from([vec![]]),
            NodeKind::Concat(items) => items
                .iter()
                .skip(1)
                .fold(langs[items[0].index()].clone(), |acc, i| cat(&acc, &langs[i.index()])),
            NodeKind::Union(items) => {
                items.iter().flat_map(|i| langs[i.index()].iter().cloned()).collect()
            }
            NodeKind::Shuffle(items) => {
                items.iter().skip(1).fold(langs[items[0].index()].clone(), |acc, i| {
                    let mut out = HashSet::new();
                    for u in &acc {
                        for v in &langs[i.index()] {
                            if u.len() + v.len() <= bound {
                                interleavings(u, v, &mut out, &mut vec![]);
                            }
                        }
                    }
                    out
                })
            }
            NodeKind::Star(c) => {
                let mut acc = HashSet::from([vec![]]);
                for _ in 0..bound {
                    acc = acc.union(&cat(&acc, &langs[c.index()])).cloned().collect();
                }
                acc
            }
            NodeKind::Optional(c) => {
                let mut l = langs[c.index()].clone();
                l.insert(vec![]);
                l
            }
            k => panic!(
                "this oracle enumerates regular expressions; formulas ({k:?}) have theirs in tests/tests/ltlf.rs"
            ),
        };
        langs.push(l);
    }
    langs.swap_remove(ast.root().index())
}

/// Random task texts over the first `k` names.
fn regex_text(k: usize) -> impl Strategy<Value = String> {
    // A star of a union of requests, `(a + c)*`: the shapes the derivatives
    // simplify (`S* x S*` as `S* & x`, stars merged, unions inside others
    // dropped) and the certificate proves closed.
    let letters = move || {
        proptest::sample::subsequence(&NAMES[..k], 1..=k)
            .prop_map(|v| format!("({})*", v.join(" + ")))
    };
    let leaf = prop_oneof![
        8 => (0..k).prop_map(|i| NAMES[i].to_owned()),
        1 => Just("()".to_owned()),
        1 => Just("ε".to_owned()),
        2 => letters(),
    ];
    leaf.prop_recursive(4, 16, 2, move |inner| {
        prop_oneof![
            1 => (letters(), inner.clone()).prop_map(|(s, a)| format!("({s} {a} {s})")),
            3 => (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} {b})")),
            2 => (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} + {b})")),
            1 => (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} | {b})")),
            1 => (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} & {b})")),
            2 => inner.clone().prop_map(|a| format!("({a})*")),
            1 => inner.prop_map(|a| format!("{a}?")),
        ]
    })
}

fn task_dfa(text: &str, alpha: &Alphabet) -> Dfa {
    let ast = parse(text, alpha).expect("generated tasks parse");
    minimize(&determinize(&Nfa::thompson(&ast, alpha.full_set()).unwrap()).unwrap())
}

/// A distribution of `k` symbols over `robots` robots: `bits[s]` says which
/// robots own symbol s (never none).
fn distribution(k: usize, robots: usize, bits: &[u8]) -> Distribution {
    let parts = (0..robots)
        .map(|r| {
            SymbolSet::new(
                k,
                (0..k)
                    .filter(|&s| {
                        let b = bits[s] % ((1 << robots) - 1) + 1;
                        b & (1 << r) != 0
                    })
                    .map(sym),
            )
        })
        .collect();
    Distribution::new(k, parts).unwrap()
}

fn restrict(w: &[Symbol], set: &SymbolSet) -> Word {
    w.iter().copied().filter(|&s| set.contains(s)).collect()
}

/// The DFA over Sigma of the words whose projection onto `onto` is `u`.
fn inverse_projection(u: &[Symbol], onto: &SymbolSet, k: usize) -> Dfa {
    // A regex: (others)* u1 (others)* u2 ... (others)*
    let alpha = alphabet(k);
    let others: Vec<&str> = (0..k).filter(|&s| !onto.contains(sym(s))).map(|s| NAMES[s]).collect();
    let gap =
        if others.is_empty() { "()".to_owned() } else { format!("({})*", others.join(" + ")) };
    let mut text = gap.clone();
    for &s in u {
        text.push_str(&format!(" {} {gap}", NAMES[s.index()]));
    }
    task_dfa(&text, &alpha)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(192))]

    #[test]
    fn regex_nfa_dfa_and_minimal_dfa_agree(text in regex_text(3)) {
        let alpha = alphabet(3);
        let ast = parse(&text, &alpha).unwrap();
        let oracle = language(&ast, BOUND);
        let nfa = Nfa::thompson(&ast, alpha.full_set()).unwrap();
        let dfa = determinize(&nfa).unwrap();
        let min = minimize(&dfa);
        for w in words(alpha.full_set().symbols(), BOUND) {
            let expected = oracle.contains(&w);
            prop_assert_eq!(nfa.accepts(&w), expected, "NFA on {:?} for {}", w, text);
            prop_assert_eq!(dfa.accepts(&w), expected, "DFA on {:?} for {}", w, text);
            prop_assert_eq!(min.accepts(&w), expected, "minimal DFA on {:?} for {}", w, text);
        }
        prop_assert!(min.state_count() <= dfa.state_count().max(1));
        prop_assert!(min.equivalent(&dfa).unwrap());
    }

    #[test]
    fn minimal_dfa_has_no_equivalent_states(text in regex_text(2)) {
        let alpha = alphabet(2);
        let min = task_dfa(&text, &alpha);
        // Every state reachable, and every pair of states distinguishable.
        let tree = min.access_tree();
        for p in min.states() {
            let word = min.access_word(&tree, p);
            prop_assert!(p.is_dead() || word.is_some(), "unreachable state {p}");
            if let Some(w) = word {
                prop_assert_eq!(min.run_from(min.start(), &w), Some(p), "the access word of {} leads elsewhere", p);
            }
            for q in min.states().filter(|&q| q > p) {
                let (a, b) = (min.with_start(p), min.with_start(q));
                prop_assert!(!a.equivalent(&b).unwrap(), "states {p} and {q} are equivalent in {text}");
            }
        }
        // Minimizing again changes nothing: the canonical form is a fixpoint.
        prop_assert_eq!(minimize(&min), min);
    }

    #[test]
    fn complement_and_intersection_are_set_operations(a in regex_text(2), b in regex_text(2)) {
        let alpha = alphabet(2);
        let (da, db) = (task_dfa(&a, &alpha), task_dfa(&b, &alpha));
        let not_a = da.complement();
        let both = intersection(&da, &db).unwrap();
        for w in words(alpha.full_set().symbols(), BOUND) {
            prop_assert_eq!(not_a.accepts(&w), !da.accepts(&w));
            prop_assert_eq!(both.accepts(&w), da.accepts(&w) && db.accepts(&w));
        }
    }

    #[test]
    fn synchronous_product_is_the_product_language(
        texts in proptest::collection::vec(regex_text(3), 2..=3),
        bits in proptest::collection::vec(any::<u8>(), 3),
    ) {
        let alpha = alphabet(3);
        let dist = distribution(3, texts.len(), &bits);
        // A_i: a random language projected onto Sigma_i.
        let parts: Vec<Dfa> = texts
            .iter()
            .zip(dist.parts())
            .map(|(t, p)| project(&task_dfa(t, &alpha), p).unwrap())
            .collect();
        let refs: Vec<&Dfa> = parts.iter().collect();
        let product = synchronous_product(&refs).unwrap();
        for w in words(alpha.full_set().symbols(), BOUND) {
            let expected = parts.iter().zip(dist.parts()).all(|(d, p)| d.accepts(&restrict(&w, p)));
            prop_assert_eq!(product.accepts(&w), expected, "{:?}", w);
        }
        // The floor that refuses a product before it is built is a floor:
        // never above the states the product has (so a limit the product
        // fits in is never refused by it).
        if !product.start().is_dead() {
            let floor = rule_station::automata::product::reachable_floor(&refs);
            prop_assert!(floor < product.state_count(), "floor {} of {} states", floor, product.state_count());
            let fits = product.state_count();
            prop_assert!(
                rule_station::automata::product::synchronous_product_with_limit(&refs, fits).is_ok()
            );
        }
    }

    #[test]
    fn projection_is_the_image_of_the_language(text in regex_text(3), keep in 1u8..7) {
        let alpha = alphabet(3);
        let dfa = task_dfa(&text, &alpha);
        let onto = SymbolSet::new(3, (0..3).filter(|s| keep & (1 << s) != 0).map(sym));
        let proj = project(&dfa, &onto).unwrap();
        prop_assert_eq!(proj.alphabet(), &onto);
        // Every accepted word's image is accepted...
        for w in words(alpha.full_set().symbols(), BOUND) {
            if dfa.accepts(&w) {
                prop_assert!(proj.accepts(&restrict(&w, &onto)));
            }
        }
        // ...and a short word over `onto` is accepted iff some word of L maps to it.
        for u in words(onto.symbols(), 3) {
            let preimage = intersection(&dfa, &inverse_projection(&u, &onto, 3)).unwrap();
            prop_assert_eq!(proj.accepts(&u), !preimage.is_empty(), "{:?}", u);
        }
    }

    #[test]
    fn derivatives_agree_with_the_language(text in regex_text(3)) {
        let alpha = alphabet(3);
        let ast = parse(&text, &alpha).unwrap();
        let oracle = language(&ast, BOUND);
        let mut terms = Terms::new();
        let (t, _) = terms.from_ast(&ast);
        for w in words(alpha.full_set().symbols(), BOUND) {
            prop_assert_eq!(terms.accepts(t, &w), oracle.contains(&w), "{:?} for {}", w, text);
        }
    }

    #[test]
    fn trace_closedness_agrees_with_swapping(
        text in regex_text(3),
        robots in 2usize..=3,
        bits in proptest::collection::vec(any::<u8>(), 3),
    ) {
        let alpha = alphabet(3);
        let dfa = task_dfa(&text, &alpha);
        let dist = distribution(3, robots, &bits);
        let mut violation = None;
        for w in words(alpha.full_set().symbols(), BOUND) {
            if !dfa.accepts(&w) {
                continue;
            }
            for i in 0..w.len().saturating_sub(1) {
                if dist.independent(w[i], w[i + 1]) {
                    let mut v = w.clone();
                    v.swap(i, i + 1);
                    if !dfa.accepts(&v) {
                        violation = Some((w.clone(), v));
                    }
                }
            }
        }
        match check_trace_closed(&dfa, &dist) {
            Ok(()) => prop_assert!(violation.is_none(), "missed violation {:?} in {}", violation, text),
            Err(wit) => {
                prop_assert!(dfa.accepts(&wit.word));
                prop_assert!(!dfa.accepts(&wit.swapped));
                let mut swapped = wit.word.clone();
                swapped.swap(wit.at, wit.at + 1);
                prop_assert_eq!(&swapped, &wit.swapped);
                prop_assert!(dist.independent(wit.word[wit.at], wit.word[wit.at + 1]));
            }
        }
    }
}

#[path = "../../tests/src/counted.rs"]
mod counted;

#[test]
fn the_expression_certificate_of_trace_closedness_is_sound() {
    // Only a task the certificate says is closed is checked (it is sound,
    // not complete): a certificate that never said so would check nothing,
    // so at least half of the cases must be certified (171 of 194 were).
    let strategy = (regex_text(3), 2usize..=3, proptest::collection::vec(any::<u8>(), 3));
    counted::counted(
        file!(),
        "the certificate of trace-closedness is sound",
        192,
        96,
        strategy,
        |(text, robots, bits)| {
            let alpha = alphabet(3);
            let ast = parse(&text, &alpha).unwrap();
            let dist = distribution(3, robots, &bits);
            let certified = certify(&ast, &dist).trace_closed;
            if certified {
                let dfa = task_dfa(&text, &alpha);
                prop_assert!(
                    check_trace_closed(&dfa, &dist).is_ok(),
                    "certified {} is not closed",
                    text
                );
            }
            Ok(certified)
        },
    );
}

#[test]
fn a_product_of_components_that_share_nothing_is_refused_before_it_is_built() {
    // 64 robots of one request each, none shared: 2^64 tuples. The floor
    // says so (it saturates), so the product is refused at once, not after
    // building a million states (seen: 2.9 s and 715 MB in a 64-robot
    // strict order, before the on-demand search answered in 5 ms).
    use rule_station::automata::product::{reachable_floor, synchronous_product_with_limit};
    let parts: Vec<Dfa> =
        (0..64).map(|i| Dfa::word(SymbolSet::new(64, [sym(i)]), &[sym(i)])).collect();
    let refs: Vec<&Dfa> = parts.iter().collect();
    assert_eq!(reachable_floor(&refs), usize::MAX);
    assert_eq!(reachable_floor(&refs[..10]), 1 << 10);
    assert!(synchronous_product_with_limit(&refs, 1_000_000).is_err());
    // Sharing a symbol, two components count 1; the others still multiply.
    let shared = Dfa::word(SymbolSet::new(64, [sym(0)]), &[sym(0)]);
    let mut with_shared = refs[..10].to_vec();
    with_shared.push(&shared);
    assert_eq!(reachable_floor(&with_shared), 1 << 9);
    let product = synchronous_product_with_limit(&with_shared, 1 << 12).unwrap();
    assert!(product.state_count() > 1 << 9);
}

#[test]
fn ten_thousand_nested_groups_compile() {
    let alpha = alphabet(2);
    let text = format!("{}a b{}*", "(".repeat(10_000), ")".repeat(10_000));
    let dfa = task_dfa(&text, &alpha);
    assert!(dfa.accepts(&[sym(0), sym(1), sym(0), sym(1)]));
    assert!(!dfa.accepts(&[sym(1)]));
}

#[test]
fn shuffle_is_both_in_any_order() {
    let alpha = Alphabet::new(["H1", "L1", "L2", "H2"]).unwrap();
    let a = task_dfa("H1 (L1 & L2) H2", &alpha);
    let b = task_dfa("H1 (L1 L2 + L2 L1) H2", &alpha);
    assert!(a.equivalent(&b).unwrap());
}
