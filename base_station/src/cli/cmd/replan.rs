//! `rule-station replan`: ask the running station to give robots up for
//! good and replan what is left of the task for the others.

use std::process::ExitCode;

use crate::cli::CliError;
use crate::cli::args::ReplanArgs;

/// Runs the command.
///
/// # Errors
/// Bad input (exit 2: an unknown robot, dropping the whole team), no
/// running team heard, a network failure (exit 1).
pub fn run(args: &ReplanArgs) -> Result<ExitCode, CliError> {
    #[cfg(feature = "zenoh")]
    {
        use super::net;
        use crate::diagnostic::InputError;
        use shared_proto::table::PeerSet;

        let d = net::deployment(
            &args.outdir,
            args.mission.as_deref(),
            args.task.as_deref(),
            &args.net,
        )?;
        let mut drop = PeerSet::default();
        for name in &args.drop {
            let i = d.mission.robot(name).ok_or_else(|| {
                let names: Vec<&str> = d.mission.robots.iter().map(|r| r.name.as_str()).collect();
                InputError::flag(
                    "--drop",
                    format!("unknown robot `{name}` (the team: {})", names.join(", ")),
                )
            })?;
            drop = drop.with(i);
        }
        if (0..d.mission.robots.len()).all(|i| drop.contains(i)) {
            return Err(CliError::Input(InputError::flag(
                "--drop",
                "that is the whole team: nobody would be left to plan for",
            )));
        }
        let mut netargs = args.net.clone();
        if netargs.connect.is_empty() && netargs.listen.is_empty() {
            let scheme = if netargs.tls.tls_ca.is_some() { "tls" } else { "tcp" };
            netargs.connect.push(format!("{scheme}/127.0.0.1:7447"));
        }
        let session = net::session(&d, &netargs)?;
        let wait = net::seconds("wait", netargs.wait)?;
        let (run, plan) = crate::deploy::ask_replan(&d, &session, drop, wait)
            .map_err(|e| CliError::Failed(e.to_string()))?;
        println!(
            "asked the station of {} to replan without {} (run {run:016x}, plan {plan:016x}); it says what it does in its log",
            d.mission.name,
            args.drop.join(", ")
        );
        Ok(ExitCode::SUCCESS)
    }
    #[cfg(not(feature = "zenoh"))]
    {
        let _ = args;
        Err(CliError::Failed(super::net::NO_ZENOH.into()))
    }
}
