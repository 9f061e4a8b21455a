//! The automata engine: every step of the paper's Algorithm 1 stands on it.
//!
//! ```text
//! regex (task.re) -> Ast -> Thompson Nfa -> subset Dfa -> Hopcroft-minimal Dfa
//!                                                  |
//!   complement, intersection, synchronous product (Def. 2), projection onto
//!   Sigma_i, emptiness with a shortest word, equivalence with a distinguishing
//!   word, trace-closedness over a distribution with a witness, DOT export
//! ```
//!
//! All automata of one mission share one global [`Alphabet`]; each reads a
//! [`SymbolSet`] of it, which also fixes the columns of its dense table.
//! DFAs are complete and keep their dead state at id 0.

pub mod alphabet;
pub mod compile;
pub mod derive;
pub mod determinize;
pub mod dfa;
pub mod dot;
pub mod ids;
pub mod ltlf;
pub mod minimize;
pub mod nfa;
pub mod product;
pub mod project;
pub mod regex;
pub mod thompson;
pub mod trace;

pub use alphabet::{Alphabet, Distribution, SymbolSet};
pub use determinize::determinize;
pub use dfa::Dfa;
pub use ids::{StateId, Symbol};
pub use minimize::minimize;
pub use nfa::Nfa;
pub use product::{intersection, synchronous_product};
pub use project::project;
pub use trace::{TraceWitness, check_trace_closed};

/// An automaton grew past its state limit: the engine's one "too large"
/// error, naming the stage that grew.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{stage} has more than {limit} states")]
pub struct TooLarge {
    /// The construction that grew.
    pub stage: Stage,
    /// The limit that was exceeded.
    pub limit: usize,
}

/// Table cells (transitions and subset members) an automaton may hold per
/// state of its state limit: the limit bounds memory, not only states, so
/// a wide alphabet cannot turn 4 M states into gigabytes (4 M states of
/// 192 requests each would be a 3 GB table).
pub const CELLS_PER_STATE: usize = 32;

/// The states an automaton with `cells_per_state` table cells per state may
/// have under a state limit of `limit`: `limit` itself for narrow tables,
/// fewer for wide ones, so that states x cells stays within
/// `limit` x [`CELLS_PER_STATE`].
pub fn state_budget(limit: usize, cells_per_state: usize) -> usize {
    if cells_per_state <= CELLS_PER_STATE {
        return limit;
    }
    (limit.saturating_mul(CELLS_PER_STATE) / cells_per_state).max(1)
}

/// The stages of the engine that can grow past a limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Stage {
    /// Thompson's construction of a task's NFA.
    Thompson,
    /// The automaton of a shuffle (the product of its operands').
    Shuffle,
    /// The subset construction.
    Determinization,
    /// A product (intersection or synchronous product).
    Product,
    /// The automaton of a formula (or an expression) by its derivatives.
    Derivatives,
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Stage::Thompson => "the task's NFA (Thompson's construction)",
            Stage::Shuffle => "the automaton of a shuffle",
            Stage::Determinization => "the automaton after determinization",
            Stage::Product => "the product",
            Stage::Derivatives => "the automaton by derivatives",
        })
    }
}
