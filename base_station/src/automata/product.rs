//! Products of automata.
//!
//! [`synchronous_product`] is the paper's Definition 2: the product of DFAs
//! A_i over alphabets Sigma_i reads the union of the alphabets, and on a symbol
//! sigma every component that owns sigma moves while the others stay. With
//! equal alphabets it is the ordinary product, whose language is the
//! intersection ([`intersection`]). Only states reachable from the initial
//! tuple are built, and a tuple with a dead component is the dead state
//! (from it no tuple of accepting states is reachable).

use std::collections::HashMap;

use super::alphabet::SymbolSet;
use super::dfa::{AlphabetMismatch, Dfa, DfaBuilder};
use super::ids::StateId;

/// The product of more than `limit` states was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ProductError {
    /// The components read alphabets of different universes, or an
    /// intersection was asked of automata over different alphabets.
    #[error("the automata read incompatible alphabets")]
    Alphabet,
    /// More reachable tuples than the limit.
    #[error(transparent)]
    TooLarge(#[from] super::TooLarge),
    /// A product of no automata.
    #[error("a product needs at least one automaton")]
    NoComponents,
}

impl From<AlphabetMismatch> for ProductError {
    fn from(_: AlphabetMismatch) -> Self {
        ProductError::Alphabet
    }
}

/// The default bound on the reachable states of a product.
pub const DEFAULT_PRODUCT_LIMIT: usize = 4_000_000;

/// The synchronous product ||_i A_i of Definition 2 (not minimized).
///
/// # Errors
/// No components, components over different universes, or more than
/// [`DEFAULT_PRODUCT_LIMIT`] reachable states.
pub fn synchronous_product(dfas: &[&Dfa]) -> Result<Dfa, ProductError> {
    synchronous_product_with_limit(dfas, DEFAULT_PRODUCT_LIMIT)
}

/// [`synchronous_product`] with an explicit state limit.
///
/// # Errors
/// As for [`synchronous_product`], with `limit` as the bound.
pub fn synchronous_product_with_limit(dfas: &[&Dfa], limit: usize) -> Result<Dfa, ProductError> {
    let first = dfas.first().ok_or(ProductError::NoComponents)?;
    let universe = first.alphabet().universe();
    if dfas.iter().any(|d| d.alphabet().universe() != universe) {
        return Err(ProductError::Alphabet);
    }
    let alphabet = dfas.iter().fold(SymbolSet::new(universe, []), |acc, d| acc.union(d.alphabet()));
    // moves[c] lists, for product column c, (component, component column).
    let moves: Vec<Vec<(usize, usize)>> = alphabet
        .symbols()
        .iter()
        .map(|&s| {
            dfas.iter()
                .enumerate()
                .filter_map(|(i, d)| d.alphabet().column(s).map(|col| (i, col)))
                .collect()
        })
        .collect();

    // Memory: a row of the table and a tuple per state.
    let limit = super::state_budget(limit, alphabet.len() + dfas.len());
    let too_large =
        || ProductError::TooLarge(super::TooLarge { stage: super::Stage::Product, limit });
    let mut builder = DfaBuilder::new(alphabet.clone());
    let mut index: HashMap<Box<[StateId]>, StateId> = HashMap::new();
    let mut tuples: Vec<Box<[StateId]>> = vec![Box::new([])];
    let start_tuple: Box<[StateId]> = dfas.iter().map(|d| d.start()).collect();
    let start = if start_tuple.iter().any(|q| q.is_dead()) {
        StateId::DEAD
    } else {
        let s =
            builder.add_state(dfas.iter().zip(start_tuple.iter()).all(|(d, &q)| d.is_accepting(q)));
        index.insert(start_tuple.clone(), s);
        tuples.push(start_tuple);
        s
    };
    // A product that is sure to pass the limit is refused before it is
    // built (64 robots of 2 states each that share no request: 2^64).
    if start != StateId::DEAD && reachable_floor(dfas) > limit {
        return Err(too_large());
    }
    let mut next = Vec::with_capacity(dfas.len());
    let mut i = 1;
    while i < tuples.len() {
        let from = StateId::from_index(i);
        for (c, comps) in moves.iter().enumerate() {
            next.clear();
            next.extend_from_slice(&tuples[i]);
            let mut dead = false;
            for &(comp, col) in comps {
                let r = dfas[comp].next_by_column(next[comp], col);
                dead |= r.is_dead();
                next[comp] = r;
            }
            if dead {
                continue;
            }
            let to = match index.get(next.as_slice()) {
                Some(&to) => to,
                None => {
                    if builder.len() >= limit {
                        return Err(too_large());
                    }
                    let acc = dfas.iter().zip(next.iter()).all(|(d, &q)| d.is_accepting(q));
                    let to = builder.add_state(acc);
                    let key: Box<[StateId]> = next.clone().into_boxed_slice();
                    index.insert(key.clone(), to);
                    tuples.push(key);
                    to
                }
            };
            builder.set(from, c, to);
        }
        i += 1;
    }
    Ok(builder.build(start))
}

/// A floor on the states (the dead one not counted) of the synchronous
/// product of `dfas` whose initial tuple is not dead, from the components
/// alone: one that shares no symbol with another moves on its own, so each
/// of its reachable states, with any of the other such components' and the
/// others' initial states, is a reachable tuple. The product of their
/// reachable state counts, saturating; 1 when every component shares a
/// symbol. [`synchronous_product_with_limit`] refuses a product whose floor
/// passes its limit before it builds anything.
pub fn reachable_floor(dfas: &[&Dfa]) -> usize {
    let universe = dfas.first().map_or(0, |d| d.alphabet().universe());
    let mut owners = vec![0u32; universe];
    for d in dfas {
        for s in d.alphabet().symbols() {
            if let Some(n) = owners.get_mut(s.index()) {
                *n += 1;
            }
        }
    }
    dfas.iter()
        .filter(|d| d.alphabet().symbols().iter().all(|s| owners.get(s.index()) == Some(&1)))
        .map(|d| reachable_states(d))
        .fold(1usize, usize::saturating_mul)
}

/// The states of `d` reachable from its start ([`Dfa::access_tree`]), the
/// dead state not counted.
fn reachable_states(d: &Dfa) -> usize {
    if d.start().is_dead() {
        return 0;
    }
    let tree = d.access_tree();
    let reached = |q: StateId| q == d.start() || tree[q.index()].is_some();
    d.states().filter(|&q| !q.is_dead() && reached(q)).count()
}

/// The product A x B of two automata over the same alphabet: L(A) ∩ L(B).
///
/// # Errors
/// The automata read different alphabets, or the product is too large.
pub fn intersection(a: &Dfa, b: &Dfa) -> Result<Dfa, ProductError> {
    if a.alphabet() != b.alphabet() {
        return Err(ProductError::Alphabet);
    }
    synchronous_product(&[a, b])
}
