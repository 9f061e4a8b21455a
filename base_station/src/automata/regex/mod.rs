//! The task language: regular expressions over the mission's requests.
//!
//! ```text
//! &str --lex/parse--> Ast --Thompson--> Nfa --subset--> Dfa --Hopcroft--> minimal Dfa
//! ```
//!
//! The syntax follows the paper (JFLAP style) and adds the shuffle `&`; see
//! [`parser`] for the grammar and the precedence of the operators.

mod ast;
pub mod parser;

pub(crate) use ast::AstBuilder;
pub use ast::{Ast, Node, NodeId, NodeKind};
pub use parser::{ParseError, ParseErrorKind, parse};

use super::alphabet::Alphabet;
use super::determinize::{DeterminizeError, determinize};
use super::dfa::Dfa;
use super::minimize::minimize;
use super::nfa::Nfa;

/// Compiles a parsed task to its minimal DFA over the whole `alphabet`.
///
/// # Errors
/// The subset construction exceeds its state limit.
pub fn ast_to_min_dfa(ast: &Ast, alphabet: &Alphabet) -> Result<Dfa, DeterminizeError> {
    let nfa = Nfa::thompson(ast, alphabet.full_set())?;
    Ok(minimize(&determinize(&nfa)?))
}
