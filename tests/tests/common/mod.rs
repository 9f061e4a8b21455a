//! Proptest strategies shared by the integration tests.

use proptest::prelude::*;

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
