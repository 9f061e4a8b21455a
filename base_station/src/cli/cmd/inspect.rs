//! `rule-station inspect`: decode a strategy table and print its steps.

use std::fmt::Write;
use std::process::ExitCode;

use shared_proto::table::{Action, StrategyTable};

use crate::cli::CliError;
use crate::cli::args::InspectArgs;
use crate::diagnostic::InputError;
use crate::mission::Mission;
use crate::synthesis::strategy::describe;

/// Runs the command.
///
/// # Errors
/// An unreadable or corrupt table, or a bad mission (exit 2).
pub fn run(args: &InspectArgs) -> Result<ExitCode, CliError> {
    let bytes = crate::diagnostic::read_capped(&args.table)?;
    let table = StrategyTable::from_bytes(&bytes)
        .map_err(|e| InputError::file(&args.table, format!("refused: {e}")))?;
    let mission = args.mission.as_deref().map(Mission::load).transpose()?;
    let h = table.header();
    if let Some(m) = &mission {
        if usize::from(h.vertices) != m.city.len() || usize::from(h.requests) != m.alphabet.len() {
            return Err(InputError::file(
                &args.table,
                format!(
                    "the table does not belong to mission {} (its city or requests differ)",
                    m.name
                ),
            )
            .into());
        }
    }
    if args.json {
        let name = |v: u16| {
            mission.as_ref().and_then(|m| m.city.vertices().nth(usize::from(v))).map_or_else(
                || serde_json::json!(v),
                |x| serde_json::json!(mission.as_ref().map_or("", |m| m.city.name(x))),
            )
        };
        let req = |r: u16| {
            mission
                .as_ref()
                .and_then(|m| m.alphabet.names().get(usize::from(r)).cloned())
                .map_or_else(|| serde_json::json!(r), |n| serde_json::json!(n))
        };
        let steps: Vec<serde_json::Value> = table
            .steps()
            .map(|step| {
                let action = match step.action {
                    Action::None => serde_json::json!(null),
                    Action::Serve { request } => serde_json::json!({"serve": req(request)}),
                    Action::WaitAndLeave { request, occurrence, peers } => serde_json::json!({
                        "wait_and_leave": req(request),
                        // For people, as everywhere: the first meeting is 1.
                        "occurrence": occurrence + 1,
                        "peers": peers.iter().map(|i| mission.as_ref()
                            .and_then(|m| m.robots.get(i))
                            .map_or_else(|| serde_json::json!(i), |r| serde_json::json!(r.name)))
                            .collect::<Vec<_>>(),
                    }),
                };
                serde_json::json!({
                    "vertex": name(step.vertex),
                    "primitive": step.primitive.to_string(),
                    "until": step.until.to_string(),
                    "action": action,
                })
            })
            .collect();
        let robot = mission
            .as_ref()
            .and_then(|m| m.robots.get(usize::from(h.robot)))
            .map_or_else(|| serde_json::json!(h.robot), |r| serde_json::json!(r.name));
        println!(
            "{}",
            serde_json::json!({
                "path": args.table.display().to_string(),
                "format_version": shared_proto::table::FORMAT_VERSION,
                "plan_hash": format!("{:016x}", h.plan_hash),
                "robot": robot,
                "team": h.team,
                "requests": h.requests,
                "vertices": h.vertices,
                "bytes": bytes.len(),
                "steps": steps,
            })
        );
        return Ok(ExitCode::SUCCESS);
    }
    let mut t = String::new();
    let robot = mission
        .as_ref()
        .and_then(|m| m.robots.get(usize::from(h.robot)))
        .map_or_else(|| format!("#{}", h.robot), |r| r.name.clone());
    let _ = writeln!(
        t,
        "{}: strategy table, format version {}",
        args.table.display(),
        shared_proto::table::FORMAT_VERSION
    );
    let _ = writeln!(t, "  plan hash {:016x}, robot {robot} of {}", h.plan_hash, h.team);
    let _ = writeln!(
        t,
        "  {} requests, {} vertices, {} steps, {} bytes",
        h.requests,
        h.vertices,
        h.steps,
        bytes.len()
    );
    for (k, step) in table.steps().enumerate() {
        let line = match &mission {
            Some(m) => describe(m, &step),
            None => {
                let action = match step.action {
                    Action::None => String::new(),
                    Action::Serve { request } => format!(", serve request #{request}"),
                    Action::WaitAndLeave { request, occurrence, peers } => {
                        let p: Vec<String> = peers.iter().map(|i| format!("#{i}")).collect();
                        format!(
                            ", wait-and-leave request #{request} (occurrence {}) with {}",
                            occurrence + 1,
                            p.join(", ")
                        )
                    }
                };
                format!("vertex #{}: {} until {}{action}", step.vertex, step.primitive, step.until)
            }
        };
        let _ = writeln!(t, "  {k:>3}  {line}");
    }
    print!("{t}");
    Ok(ExitCode::SUCCESS)
}
