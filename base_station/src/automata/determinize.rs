//! Subset construction (Rabin and Scott, 1959): an epsilon-NFA to a complete
//! DFA whose states are the epsilon-closed sets of NFA states reachable from
//! the closure of the initial states. The empty set is the dead state 0.
//!
//! Known limitation: the result can be exponentially larger than the NFA; the
//! construction stops with [`TooLarge`] past a state limit instead of
//! exhausting memory.

use std::collections::HashMap;

use super::dfa::{Dfa, DfaBuilder};
use super::ids::StateId;
use super::nfa::Nfa;
use super::{Stage, TooLarge};

/// The default bound on the states of one determinized automaton.
pub const DEFAULT_STATE_LIMIT: usize = 4_000_000;

/// Determinizes `nfa` with the default state limit.
///
/// # Errors
/// More than [`DEFAULT_STATE_LIMIT`] DFA states.
pub fn determinize(nfa: &Nfa) -> Result<Dfa, TooLarge> {
    determinize_with_limit(nfa, DEFAULT_STATE_LIMIT)
}

/// Determinizes `nfa`, giving up past `limit` DFA states, or past
/// `limit` x [`CELLS_PER_STATE`](super::CELLS_PER_STATE) table cells and
/// subset members (the memory it takes).
///
/// # Errors
/// More than `limit` DFA states, or as many cells.
pub fn determinize_with_limit(nfa: &Nfa, limit: usize) -> Result<Dfa, TooLarge> {
    let alphabet = nfa.alphabet().clone();
    let stride = alphabet.len();
    let mut budget = Cells { used: 0, max: limit.saturating_mul(super::CELLS_PER_STATE), stride };
    let mut builder = DfaBuilder::new(alphabet.clone());
    let mut mark = vec![false; nfa.state_count()];
    let mut index: HashMap<Box<[StateId]>, StateId> = HashMap::new();
    let mut sets: Vec<Box<[StateId]>> = vec![Box::new([])];
    index.insert(Box::new([]), StateId::DEAD);

    let mut start = nfa.start().to_vec();
    nfa.close(&mut start, &mut mark);
    let start_id = intern(nfa, &mut builder, &mut index, &mut sets, start, limit, &mut budget)?;

    let mut buckets: Vec<Vec<StateId>> = vec![Vec::new(); stride];
    let mut i = 1;
    while i < sets.len() {
        let from = StateId::from_index(i);
        for &q in sets[i].iter() {
            for &(sym, r) in &nfa.states()[q.index()].trans {
                let c = alphabet.column(sym).expect("NFA moves stay in its alphabet");
                buckets[c].push(r);
            }
        }
        for (c, bucket) in buckets.iter_mut().enumerate() {
            if bucket.is_empty() {
                continue;
            }
            let mut set = std::mem::take(bucket);
            nfa.close(&mut set, &mut mark);
            let to = intern(nfa, &mut builder, &mut index, &mut sets, set, limit, &mut budget)?;
            builder.set(from, c, to);
        }
        i += 1;
    }
    Ok(builder.build(start_id))
}

/// The memory a construction has taken, in table cells and subset members.
struct Cells {
    used: usize,
    max: usize,
    stride: usize,
}

#[allow(clippy::too_many_arguments)]
fn intern(
    nfa: &Nfa,
    builder: &mut DfaBuilder,
    index: &mut HashMap<Box<[StateId]>, StateId>,
    sets: &mut Vec<Box<[StateId]>>,
    set: Vec<StateId>,
    limit: usize,
    budget: &mut Cells,
) -> Result<StateId, TooLarge> {
    let set = set.into_boxed_slice();
    if let Some(&id) = index.get(&set) {
        return Ok(id);
    }
    budget.used = budget.used.saturating_add(budget.stride + set.len());
    if builder.len() >= limit || budget.used > budget.max {
        // The states it got to: the limit that spoke, in states.
        return Err(TooLarge { stage: Stage::Determinization, limit: builder.len().min(limit) });
    }
    let accepting = set.iter().any(|q| nfa.states()[q.index()].accepting);
    let id = builder.add_state(accepting);
    index.insert(set.clone(), id);
    sets.push(set);
    Ok(id)
}
