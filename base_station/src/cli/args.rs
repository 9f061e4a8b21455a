//! Command-line arguments (clap derive).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Deploy a team of robot cars from one global task.
#[derive(Debug, Parser)]
#[command(name = "rule-station", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the minimal DFA of a task.
    Dfa(DfaArgs),
}

/// `rule-station dfa TASK.re [--mission M.toml] [--json | --dot]`.
#[derive(Debug, Args)]
pub struct DfaArgs {
    /// The task: a regular expression over the mission's requests.
    pub task: PathBuf,
    /// The mission that declares the requests (default: mission.toml beside the task).
    #[arg(long, value_name = "M.toml")]
    pub mission: Option<PathBuf>,
    /// Print the automaton as JSON.
    #[arg(long, conflicts_with = "dot")]
    pub json: bool,
    /// Print the automaton as Graphviz DOT.
    #[arg(long)]
    pub dot: bool,
}
