//! `rule-station dfa`: the minimal DFA of a task.

use std::fmt::Write;
use std::process::ExitCode;

use serde::Serialize;

use crate::automata::dot::{dfa_to_dot, public_id};
use crate::automata::{Alphabet, Dfa};
use crate::cli::CliError;
use crate::cli::args::DfaArgs;
use crate::mission::MissionAlphabet;
use crate::task::Task;

/// The stable JSON form of a DFA: `states` counts the states without the dead
/// state, and transitions into the dead state are left out.
#[derive(Debug, Serialize, PartialEq, Eq)]
pub struct DfaJson {
    /// The request names, in the mission's order.
    pub alphabet: Vec<String>,
    /// The number of states, the dead state not counted.
    pub states: usize,
    /// The initial state (0 unless the language is empty).
    pub initial: usize,
    /// The accepting states.
    pub accepting: Vec<usize>,
    /// `[from, "SYMBOL", to]` triples.
    pub transitions: Vec<(usize, String, usize)>,
}

impl DfaJson {
    /// The JSON form of `dfa` over `alphabet`.
    pub fn new(dfa: &Dfa, alphabet: &Alphabet) -> Self {
        let id = |q| public_id(dfa, q);
        DfaJson {
            alphabet: alphabet.names().to_vec(),
            states: dfa.live_state_count(),
            initial: id(dfa.start()),
            accepting: dfa.accepting_states().map(id).collect(),
            transitions: dfa
                .live_transitions()
                .map(|(f, s, t)| (id(f), alphabet.name(s).to_owned(), id(t)))
                .collect(),
        }
    }

    /// A readable listing of the automaton.
    pub fn to_text(&self, title: &str) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "minimal DFA of {title}: {} states (dead state not counted), {} requests",
            self.states,
            self.alphabet.len()
        );
        let _ = writeln!(out, "initial:   {}", self.initial);
        let acc: Vec<String> = self.accepting.iter().map(usize::to_string).collect();
        let _ = writeln!(out, "accepting: {}", acc.join(", "));
        let _ = writeln!(out, "transitions:");
        for (f, s, t) in &self.transitions {
            let _ = writeln!(out, "  {f} --{s}--> {t}");
        }
        out
    }
}

/// Runs the command.
///
/// # Errors
/// Bad input (exit 2) or an automaton too large to build (exit 1).
pub fn run(args: &DfaArgs) -> Result<ExitCode, CliError> {
    let src = Task::read(&args.task)?;
    let mission_path = crate::mission::mission_path_for(&args.task, args.mission.as_deref())?;
    let mission = MissionAlphabet::load(&mission_path)?;
    let task = Task::parse_as(&args.task, src, &mission.alphabet, crate::cli::logic(&args.task))?;
    let dfa = task.min_dfa(&mission.alphabet).map_err(|e| CliError::Failed(e.to_string()))?;
    let title = args.task.display().to_string();
    if args.json {
        let json = DfaJson::new(&dfa, &mission.alphabet);
        let text = serde_json::to_string(&json).map_err(|e| CliError::Failed(e.to_string()))?;
        println!("{text}");
    } else if args.dot {
        print!("{}", dfa_to_dot(&dfa, &mission.alphabet, &title));
    } else {
        print!("{}", DfaJson::new(&dfa, &mission.alphabet).to_text(&title));
    }
    Ok(ExitCode::SUCCESS)
}
