//! Proptest strategies shared by the integration tests.

use proptest::prelude::*;

/// The request names of the random tasks.
pub const NAMES: [&str; 3] = ["a", "b", "c"];

/// A random task over [`NAMES`]: concatenations, unions, shuffles,
/// options, and stars when `star`, about `size` nodes.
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
