//! The driver of the explicit construction: a task's AST to its minimal DFA.
//!
//! ```text
//! Ast --thompson--> Nfa --determinize (subset)--> Dfa --minimize (Hopcroft)--> minimal Dfa
//! Ast with logic operators (a formula) --derivatives--> Dfa --minimize--> minimal Dfa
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
    if ast.uses_logic() {
        return min_dfa_with_limit(ast, alphabet, super::determinize::DEFAULT_STATE_LIMIT);
    }
    let nfa = Nfa::thompson(ast, alphabet.full_set())?;
    Ok(minimize(&determinize(&nfa)?))
}

/// The DFA of `ast` over `alphabet` by derivatives (for a formula, its
/// progressions), within `limit` states, minimized.
///
/// # Errors
/// More than `limit` derivatives.
pub fn derivative_dfa(
    ast: &Ast,
    alphabet: &super::SymbolSet,
    limit: usize,
) -> Result<Dfa, TooLarge> {
    let mut terms = super::derive::Terms::new();
    let (root, _) = terms.from_ast(ast);
    Ok(minimize(&terms.dfa(root, alphabet, limit)?))
}

/// [`min_dfa`], every stage bounded by `limit` states.
///
/// # Errors
/// An automaton of a stage exceeds `limit` states.
pub fn min_dfa_with_limit(ast: &Ast, alphabet: &Alphabet, limit: usize) -> Result<Dfa, TooLarge> {
    if ast.uses_logic() {
        return derivative_dfa(ast, &alphabet.full_set(), limit);
    }
    let nfa = Nfa::thompson_with_limit(ast, alphabet.full_set(), limit)?;
    Ok(minimize(&super::determinize::determinize_with_limit(&nfa, limit)?))
}
