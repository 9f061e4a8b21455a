//! Loading a task file against a mission's alphabet: a regular expression
//! (`task.re`) or a formula of LTL over finite runs (`task.ltl`), both
//! parsed into the engine's one kind of expression ([`Ast`]).

use std::path::Path;

use crate::automata::ltlf::FormulaError;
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

/// The language a task file is written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Logic {
    /// A regular expression with shuffle (`docs/task-language.md`).
    #[default]
    Regex,
    /// A formula of LTL over finite runs, in `ltlf2dfa`'s syntax.
    Ltlf,
}

impl Logic {
    /// The language of the task file `path` by its extension: `.ltl` and
    /// `.ltlf` are formulas, every other file a regular expression.
    pub fn of_path(path: &Path) -> Logic {
        match path.extension().and_then(|e| e.to_str()) {
            Some("ltl" | "ltlf") => Logic::Ltlf,
            _ => Logic::Regex,
        }
    }

    /// `logic` when given (a `--logic` flag), else [`Logic::of_path`].
    pub fn choose(logic: Option<Logic>, path: &Path) -> Logic {
        logic.unwrap_or_else(|| Logic::of_path(path))
    }
}

/// Turns a parse error into an input error located in `path`.
pub fn parse_error(path: &Path, src: &str, e: &ParseError) -> InputError {
    InputError::at(path, src, e.span(), e.to_string(), e.label(), e.help())
}

/// Turns a formula's syntax error into an input error located in `path`.
pub fn formula_error(path: &Path, src: &str, e: &FormulaError) -> InputError {
    InputError::at(path, src, e.span.clone(), e.message.clone(), e.label, e.help.clone())
}

/// Parses `src` in `logic` over `names`.
fn parse_in(path: &Path, src: &str, names: &Alphabet, logic: Logic) -> Result<Ast, InputError> {
    match logic {
        Logic::Regex => parse(src, names).map_err(|e| parse_error(path, src, &e)),
        Logic::Ltlf => {
            crate::automata::ltlf::parse(src, names).map_err(|e| formula_error(path, src, &e))
        }
    }
}

impl Task {
    /// Parses the task `src`, read from `path`, over `alphabet`, in the
    /// language of its extension ([`Logic::of_path`]).
    ///
    /// # Errors
    /// A syntax error or an unknown request, located in `path`.
    pub fn parse(path: &Path, src: String, alphabet: &Alphabet) -> Result<Task, InputError> {
        Task::parse_as(path, src, alphabet, Logic::of_path(path))
    }

    /// [`Task::parse`] in `logic`.
    ///
    /// # Errors
    /// A syntax error or an unknown request, located in `path`.
    pub fn parse_as(
        path: &Path,
        src: String,
        alphabet: &Alphabet,
        logic: Logic,
    ) -> Result<Task, InputError> {
        let ast = parse_in(path, &src, alphabet, logic)?;
        Ok(Task { source: src, ast })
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
        Task::for_mission_as(path, src, mission, Logic::of_path(path))
    }

    /// [`Task::for_mission`] in `logic`.
    ///
    /// # Errors
    /// A syntax error or an unknown request, located in `path`.
    pub fn for_mission_as(
        path: &Path,
        src: String,
        mission: &Mission,
        logic: Logic,
    ) -> Result<Task, InputError> {
        let requests = &mission.requests;
        let ast = parse_in(path, &src, &requests.names, logic)?;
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
            let inside = ["task.re", "task.ltl"].map(|f| path.join(f));
            let hint = match inside.iter().find(|p| p.is_file()) {
                Some(p) => format!(" (did you mean {}?)", p.display()),
                None => String::new(),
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
