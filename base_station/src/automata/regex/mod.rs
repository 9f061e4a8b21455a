//! The task language: regular expressions over the mission's requests.
//!
//! ```text
//! &str --lex/parse--> Ast
//! ```
//!
//! The stages after the AST are [`super::thompson`], [`mod@super::determinize`]
//! and [`mod@super::minimize`], driven by [`super::compile`].
//!
//! The syntax follows the paper (JFLAP style) and adds the shuffle `&`; see
//! [`parser`] for the grammar and the precedence of the operators.

mod ast;
pub mod parser;

pub(crate) use ast::AstBuilder;
pub use ast::{Ast, Node, NodeId, NodeKind};
pub use parser::{ParseError, ParseErrorKind, parse};
