//! `rule-station monitor`: start the flashed team and watch it over zenoh.

use std::process::ExitCode;

use crate::cli::CliError;
use crate::cli::args::MonitorArgs;

/// Runs the command.
///
/// # Errors
/// Bad input (exit 2), the team not ready or a network failure (exit 1).
pub fn run(args: &MonitorArgs) -> Result<ExitCode, CliError> {
    #[cfg(feature = "zenoh")]
    {
        use super::net;
        let d = net::deployment(
            &args.outdir,
            args.mission.as_deref(),
            args.task.as_deref(),
            &args.net,
        )?;
        let s = net::session(&d, &args.net)?;
        net::run(&d, &s, &args.net, &args.run)
    }
    #[cfg(not(feature = "zenoh"))]
    {
        let _ = args;
        Err(CliError::Failed(super::net::NO_ZENOH.into()))
    }
}
