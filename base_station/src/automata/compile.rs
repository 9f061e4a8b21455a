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
