//! The driver of the explicit construction: a task's AST to its minimal DFA.
//!
//! ```text
//! Ast --thompson--> Nfa --determinize (subset)--> Dfa --minimize (Hopcroft)--> minimal Dfa
//! ```

use super::TooLarge;
use super::alphabet::Alphabet;
use super::determinize::determinize;
use super::dfa::Dfa;
use super::minimize::minimize;
use super::nfa::Nfa;
use super::regex::Ast;

/// Compiles a parsed task to its minimal DFA over the whole `alphabet`.
///
/// # Errors
/// An automaton of a stage exceeds its state limit.
pub fn min_dfa(ast: &Ast, alphabet: &Alphabet) -> Result<Dfa, TooLarge> {
    let nfa = Nfa::thompson(ast, alphabet.full_set())?;
    Ok(minimize(&determinize(&nfa)?))
}

/// [`min_dfa`], every stage bounded by `limit` states.
///
/// # Errors
/// An automaton of a stage exceeds `limit` states.
pub fn min_dfa_with_limit(ast: &Ast, alphabet: &Alphabet, limit: usize) -> Result<Dfa, TooLarge> {
    let nfa = Nfa::thompson_with_limit(ast, alphabet.full_set(), limit)?;
    Ok(minimize(&super::determinize::determinize_with_limit(&nfa, limit)?))
}
