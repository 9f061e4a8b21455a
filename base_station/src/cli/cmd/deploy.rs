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
        use std::path::Path;

        use super::net;
        use crate::mission::{Mission, default_mission_path};
        use crate::synthesis::{Config, Status, synthesize};
        use crate::task::Task;

        let mission_path = args.mission.clone().unwrap_or_else(|| default_mission_path(&args.task));
        let mission = Mission::load(&mission_path)?;
        let task = Task::load(&args.task, &mission.alphabet)?;
        let s = synthesize(&mission, &task, &Config::default())
            .map_err(|e| CliError::Failed(e.to_string()))?;
        if s.status != Status::Ok {
            return Err(CliError::Failed(format!(
                "no plan to deploy: {}",
                s.reason.as_deref().unwrap_or("no solution")
            )));
        }
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| args.task.parent().unwrap_or(Path::new(".")).join("out"));
        let io = |e: std::io::Error| {
            CliError::Input(crate::diagnostic::InputError::file(&out, format!("cannot write: {e}")))
        };
        std::fs::create_dir_all(&out).map_err(io)?;
        let mut tables = Vec::new();
        for (r, p) in mission.robots.iter().zip(&s.robots) {
            std::fs::write(out.join(format!("{}.strat", r.name)), &p.table).map_err(io)?;
            tables.push(p.table.clone());
        }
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
            s.method.map_or("?".to_owned(), |m| format!("{m:?}")),
            out.display()
        ));
        let d = crate::deploy::Deployment::new(mission, &task, tables, &out)?;
        let session = net::session(&args.net)?;
        net::flash(&d, &session, &args.net)?;
        net::run(&d, &session, &args.net, &args.run)
    }
    #[cfg(not(feature = "zenoh"))]
    {
        let _ = args;
        Err(CliError::Failed(super::net::NO_ZENOH.into()))
    }
}
