//! `rule-station generate`: a generated mission and task, written to try the
//! toolchain on a city and team of one's own size.

use std::process::ExitCode;

use crate::cli::CliError;
use crate::cli::args::GenerateArgs;
use crate::generate::{grid_for, mission};

/// Runs the command.
///
/// # Errors
/// The output folder or its files cannot be written (exit 1).
pub fn run(args: &GenerateArgs) -> Result<ExitCode, CliError> {
    let (robots, len) = (usize::from(args.robots), usize::from(args.len));
    let g = mission(args.family, robots, len, grid_for(args.vertices as usize), args.seed);
    let io = |p: &std::path::Path, e: std::io::Error| {
        CliError::Failed(format!("{}: cannot write: {e}", p.display()))
    };
    std::fs::create_dir_all(&args.out).map_err(|e| io(&args.out, e))?;
    let mission_path = args.out.join("mission.toml");
    let task_path = args.out.join(match g.logic {
        crate::task::Logic::Regex => "task.re",
        crate::task::Logic::Ltlf => "task.ltl",
    });
    std::fs::write(&mission_path, &g.mission).map_err(|e| io(&mission_path, e))?;
    std::fs::write(&task_path, format!("{}\n", g.task)).map_err(|e| io(&task_path, e))?;
    println!(
        "wrote {} ({} robots, {} vertices) and {}",
        mission_path.display(),
        robots,
        g.vertices,
        task_path.display()
    );
    Ok(ExitCode::SUCCESS)
}
