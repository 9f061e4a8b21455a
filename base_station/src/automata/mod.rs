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
pub mod derive;
pub mod determinize;
pub mod dfa;
pub mod dot;
pub mod ids;
pub mod minimize;
pub mod nfa;
pub mod product;
pub mod project;
pub mod regex;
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
