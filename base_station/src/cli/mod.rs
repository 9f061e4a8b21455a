//! The `rule-station` command line: argument definitions in [`args`], one
//! module per subcommand in [`cmd`] (regex-cli's layout).
//!
//! Exit codes: 0 success, 1 a failure that is not the input's fault, 2 bad
//! input (a located message on standard error).

pub mod args;
pub mod cmd;

use std::process::ExitCode;

use clap::Parser;

use crate::diagnostic::InputError;

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CliError {
    /// The user's input is wrong: exit code 2.
    #[error(transparent)]
    Input(#[from] InputError),
    /// Something else went wrong: exit code 1.
    #[error("{0}")]
    Failed(String),
}

impl CliError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Input(_) => 2,
            CliError::Failed(_) => 1,
        }
    }
}

/// Parses the process arguments and runs the command.
///
/// # Errors
/// Whatever the command reports; clap's own usage errors exit with code 2
/// before this returns.
pub fn run() -> Result<ExitCode, CliError> {
    let cli = args::Cli::parse();
    QUIET.store(cli.quiet, std::sync::atomic::Ordering::Relaxed);
    let _ = LOGIC.set(cli.logic);
    #[cfg(feature = "zenoh")]
    init_network_logging(cli.verbose);
    match cli.command {
        args::Command::Bench(a) => cmd::bench::run(&a),
        args::Command::City(a) => cmd::city::run(&a),
        args::Command::Compile(a) => cmd::compile::run(&a),
        args::Command::Deploy(a) => cmd::deploy::run(&a),
        args::Command::Dfa(a) => cmd::dfa::run(&a),
        args::Command::Generate(a) => cmd::generate::run(&a),
        args::Command::Completions(a) => cmd::docs::completions(&a),
        args::Command::Man(a) => cmd::docs::man(&a),
        args::Command::Flash(a) => cmd::flash::run(&a),
        args::Command::Inspect(a) => cmd::inspect::run(&a),
        args::Command::Keygen(a) => cmd::keygen::run(&a),
        args::Command::Enroll(a) => cmd::keygen::enroll(&a),
        args::Command::Certs(a) => cmd::certs::run(&a),
        args::Command::Monitor(a) => cmd::monitor::run(&a),
        args::Command::Sim(a) => cmd::sim::run(&a),
        args::Command::Replan(a) => cmd::replan::run(&a),
    }
}

static QUIET: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

static LOGIC: std::sync::OnceLock<Option<crate::task::Logic>> = std::sync::OnceLock::new();

/// The language of the task file `path`: `--logic` when given, else its
/// extension's ([`crate::task::Logic::of_path`]).
pub fn logic(path: &std::path::Path) -> crate::task::Logic {
    crate::task::Logic::choose(LOGIC.get().copied().flatten(), path)
}

/// `true` under `-q`: notes and progress are not shown.
pub fn quiet() -> bool {
    QUIET.load(std::sync::atomic::Ordering::Relaxed)
}

/// A note for the user on standard error (a file written, what is awaited),
/// silenced by `-q`.
pub fn note(line: impl std::fmt::Display) {
    if !quiet() {
        eprintln!("{line}");
    }
}

/// zenoh logs through `tracing`: nothing by default (the station reports
/// network failures itself, in one line), information with `-v`, debug
/// with `-vv`, to standard error.
#[cfg(feature = "zenoh")]
fn init_network_logging(verbose: u8) {
    use tracing_subscriber::filter::{LevelFilter, Targets};
    let level = match verbose {
        0 => LevelFilter::OFF,
        1 => LevelFilter::INFO,
        _ => LevelFilter::DEBUG,
    };
    init_tracing(Targets::new().with_default(level), true);
}

/// Writes `text` to `path`, its directory made first, and says so on
/// standard error.
///
/// # Errors
/// The file cannot be written (exit 2, naming it).
pub fn write_file(path: &std::path::Path, text: &str) -> Result<(), CliError> {
    let io = |e: std::io::Error| InputError::file(path, format!("cannot write: {e}"));
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    std::fs::write(path, text).map_err(io)?;
    note(format!("wrote {}", path.display()));
    Ok(())
}

/// Logs through `tracing` to standard error, in colour on a terminal, as
/// `filter` lets them through (the station's and the car processes').
#[cfg(feature = "zenoh")]
pub fn init_tracing(filter: tracing_subscriber::filter::Targets, show_target: bool) {
    use std::io::IsTerminal;
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(show_target);
    let _ = tracing_subscriber::registry().with(filter).with(fmt).try_init();
}

/// Prints an error as a report on standard error and returns its exit code.
pub fn report(err: &CliError) -> ExitCode {
    use std::io::IsTerminal;
    let styles = if std::io::stderr().is_terminal() {
        miette::ThemeStyles::ansi()
    } else {
        miette::ThemeStyles::none()
    };
    // ASCII art with a caret under the offending text, also for one-character spans.
    let characters = miette::ThemeCharacters { underbar: '^', ..miette::ThemeCharacters::ascii() };
    let theme = miette::GraphicalTheme { characters, styles };
    let handler = miette::GraphicalReportHandler::new_themed(theme);
    let mut out = String::new();
    let rendered = match err {
        CliError::Input(e) => handler.render_report(&mut out, e).is_ok(),
        CliError::Failed(_) => false,
    };
    if rendered {
        eprint!("{out}");
    } else {
        eprintln!("error: {err}");
    }
    ExitCode::from(err.exit_code())
}
