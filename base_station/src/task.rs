//! Loading a task file (`task.re`) against a mission's alphabet.

use std::path::Path;

use crate::automata::regex::{Ast, ParseError, parse};
use crate::automata::{Alphabet, Dfa};
use crate::diagnostic::{InputError, read_text};
use crate::mission::Mission;

/// A parsed task and its source.
#[derive(Clone, Debug)]
pub struct Task {
    /// The text of the task.
    pub source: String,
    /// The parsed expression.
    pub ast: Ast,
}

/// Turns a parse error into an input error located in `path`.
pub fn parse_error(path: &Path, src: &str, e: &ParseError) -> InputError {
    InputError::at(path, src, e.span(), e.to_string(), e.label(), e.help())
}

impl Task {
    /// Parses the task `src`, read from `path`, over `alphabet`.
    ///
    /// # Errors
    /// A syntax error or an unknown request, located in `path`.
    pub fn parse(path: &Path, src: String, alphabet: &Alphabet) -> Result<Task, InputError> {
        match parse(&src, alphabet) {
            Ok(ast) => Ok(Task { source: src, ast }),
            Err(e) => Err(parse_error(path, &src, &e)),
        }
    }

    /// Parses the task `src`, read from `path`, over the requests of
    /// `mission`, and substitutes for each request that capable robots
    /// may serve the union of its copies (`mission::Requests`): the task
    /// the synthesis, the simulator and the station work with, over
    /// `mission.alphabet`.
    ///
    /// # Errors
    /// A syntax error or an unknown request, located in `path`.
    pub fn for_mission(path: &Path, src: String, mission: &Mission) -> Result<Task, InputError> {
        let requests = &mission.requests;
        let ast = parse(&src, &requests.names).map_err(|e| parse_error(path, &src, &e))?;
        let ast = ast
            .substitute(|s| requests.copies[s.index()].clone())
            .expect("every declared request has at least one symbol");
        Ok(Task { source: src, ast })
    }

    /// Reads and parses the task file `path`.
    ///
    /// # Errors
    /// An unreadable, empty or binary file, or a parse error.
    pub fn load(path: &Path, alphabet: &Alphabet) -> Result<Task, InputError> {
        let src = read_text(path)?;
        Task::parse(path, src, alphabet)
    }

    /// The text of the task file `path`, read before its mission so that
    /// a missing or unreadable task is named as such.
    ///
    /// # Errors
    /// An unreadable (missing, a directory), empty or binary file.
    pub fn read(path: &Path) -> Result<String, InputError> {
        if path.is_dir() {
            let inside = path.join("task.re");
            let hint = if inside.is_file() {
                format!(" (did you mean {}?)", inside.display())
            } else {
                String::new()
            };
            return Err(InputError::file(path, format!("is a folder, not a task file{hint}")));
        }
        read_text(path)
    }

    /// The minimal DFA of the task over the whole alphabet.
    ///
    /// # Errors
    /// The task's automaton exceeds the determinization limit.
    pub fn min_dfa(&self, alphabet: &Alphabet) -> Result<Dfa, crate::automata::TooLarge> {
        crate::automata::compile::min_dfa(&self.ast, alphabet)
    }
}
