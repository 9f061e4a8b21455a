//! `rule-station completions` and `rule-station man`: shell completions and
//! man pages, generated from the command-line definitions themselves, so
//! they never drift from the flags that exist.

use std::process::ExitCode;

use clap::CommandFactory;

use crate::cli::CliError;
use crate::cli::args::{Cli, CompletionsArgs, ManArgs};

/// Prints the completion script for the shell.
///
/// # Errors
/// None in practice (standard output closed is ignored).
pub fn completions(args: &CompletionsArgs) -> Result<ExitCode, CliError> {
    let mut cmd = Cli::command();
    clap_complete::generate(args.shell, &mut cmd, "rule-station", &mut std::io::stdout());
    Ok(ExitCode::SUCCESS)
}

/// Writes `rule-station.1` and one page per command into the folder.
///
/// # Errors
/// The folder or a page cannot be written (exit 1).
pub fn man(args: &ManArgs) -> Result<ExitCode, CliError> {
    let io =
        |e: std::io::Error| CliError::Failed(format!("{}: cannot write: {e}", args.out.display()));
    std::fs::create_dir_all(&args.out).map_err(io)?;
    let cmd = Cli::command();
    let mut written = Vec::new();
    let mut page = |name: String, c: clap::Command| -> Result<(), CliError> {
        let mut buf = Vec::new();
        clap_mangen::Man::new(c).render(&mut buf).map_err(io)?;
        let path = args.out.join(format!("{name}.1"));
        std::fs::write(&path, buf).map_err(io)?;
        written.push(path);
        Ok(())
    };
    page("rule-station".into(), cmd.clone())?;
    for sub in cmd.get_subcommands() {
        let name = format!("rule-station-{}", sub.get_name());
        page(name.clone(), sub.clone().name(name))?;
    }
    for p in &written {
        crate::cli::note(format!("wrote {}", p.display()));
    }
    Ok(ExitCode::SUCCESS)
}
