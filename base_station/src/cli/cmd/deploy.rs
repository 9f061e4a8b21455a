//! `rule-station deploy`: compile, flash the running cars over zenoh and
//! monitor the run, in one session.

use std::process::ExitCode;

use crate::cli::CliError;
use crate::cli::args::DeployArgs;

/// Runs the command.
///
/// # Errors
/// Bad input (exit 2); no plan, a car missing or refusing, a network
/// failure (exit 1).
pub fn run(args: &DeployArgs) -> Result<ExitCode, CliError> {
    #[cfg(feature = "zenoh")]
    {
        use super::{compile, net, sim};

        let creds = crate::keys::Credentials::load(&args.net.key, &args.net.robots)?;
        let (mission, task, s, _) =
            sim::compile_plans(&args.task, args.mission.as_deref(), "deploy")?;
        let out = compile::out_dir(&args.task, args.out.as_deref());
        compile::write_tables(&out, &mission, &s)?;
        let tables: Vec<Vec<u8>> = s.robots.iter().map(|p| p.table.clone()).collect();
        let say = |line: String| {
            if args.run.json {
                eprintln!("{line}");
            } else {
                println!("{line}");
            }
        };
        say(format!(
            "compiled {} plans for {} ({} method) into {}",
            tables.len(),
            mission.name,
            s.method.map_or("?".to_owned(), |m| m.to_string()),
            out.display()
        ));
        let mut d = crate::deploy::Deployment::new(mission, &task, tables, &out, creds)?;
        let session = net::session(&d, &args.net)?;
        net::flash(&mut d, &session, &args.net)?;
        net::run(&d, &session, &args.net, &args.run)
    }
    #[cfg(not(feature = "zenoh"))]
    {
        let _ = args;
        Err(CliError::Failed(super::net::NO_ZENOH.into()))
    }
}
