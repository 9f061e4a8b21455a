//! `rule-station sim`: compile, flash the tables into simulated cars, run.

use std::fmt::Write;
use std::path::Path;
use std::process::ExitCode;

use robot_fw::time::Duration;
use serde_json::json;
use sim_hal::qemu::QemuOptions;
use sim_hal::{Hil, SimConfig, simulate_hil};

use crate::cli::CliError;
use crate::cli::args::SimArgs;
use crate::diagnostic::InputError;
use crate::mission::Mission;
use crate::simulation::{Verdict, edges, judge, world_spec};
use crate::synthesis::{Config, Status, Synthesis, synthesize};
use crate::task::Task;

/// Loads the mission (`mission`, else `mission.toml` beside the task) and
/// the task, and synthesizes plans with the default configuration.
///
/// # Errors
/// Bad input (exit 2); an automaton too large, or no plan ("no plan to
/// `purpose`: the reason", exit 1).
pub fn compile_plans(
    task_path: &Path,
    mission: Option<&Path>,
    purpose: &str,
) -> Result<(Mission, Task, Synthesis, std::path::PathBuf), CliError> {
    let src = Task::read(task_path)?;
    let mission_path = crate::mission::mission_path_for(task_path, mission)?;
    let mission = Mission::load(&mission_path)?;
    let task = Task::for_mission_as(task_path, src, &mission, crate::cli::logic(task_path))?;
    let s = synthesize(
        &mission,
        &task,
        &Config { progress: !crate::cli::quiet(), ..Config::default() },
    )
    .map_err(|e| CliError::Failed(e.to_string()))?;
    if s.status != Status::Ok {
        return Err(CliError::Failed(format!(
            "no plan to {purpose}: {}",
            s.reason.as_deref().unwrap_or("no solution")
        )));
    }
    Ok((mission, task, s, mission_path))
}

/// Runs the command.
///
/// # Errors
/// Bad input (exit 2) or a failure to compile or simulate (exit 1).
pub fn run(args: &SimArgs) -> Result<ExitCode, CliError> {
    let (mission, task, s, mission_path) =
        match compile_plans(&args.task, args.mission.as_deref(), "simulate") {
            Ok(x) => x,
            Err(e) => {
                // No plan to run: the map is what helps now.
                draw_map_only(args);
                return Err(e);
            }
        };
    let spec = world_spec(&mission, &s);
    let config = SimConfig {
        seed: args.seed,
        loss: args.loss,
        dup: args.dup,
        max_delay: Duration::from_millis(args.max_delay),
        time_limit: Duration::from_secs(args.time_limit),
        ..SimConfig::default()
    };
    let hil = match &args.qemu {
        Some(name) => {
            let car = mission.robot(name).ok_or_else(|| {
                InputError::file(&mission_path, format!("--qemu names unknown robot `{name}`"))
            })?;
            let firmware = crate::cli::cmd::flash::firmware_path(args.firmware.as_deref());
            Some(Hil {
                car,
                options: QemuOptions {
                    firmware,
                    qemu: "qemu-system-arm".into(),
                    extra: args.qemu_arg.clone(),
                },
            })
        }
        None => None,
    };
    let report =
        simulate_hil(&spec, &config, hil.as_ref()).map_err(|e| CliError::Failed(e.to_string()))?;
    let judgement = judge(&mission, &task.ast, &s, &report);
    let (verdict, accepted) = (judgement.verdict, judgement.accepted);
    let title = format!(
        "{}: {}, {} cars, {}, makespan {:.1} s",
        mission.name,
        args.task.display(),
        mission.robots.len(),
        verdict.name(),
        report.makespan
    );
    if let Some(path) = &args.svg {
        crate::cli::write_file(
            path,
            &sim_hal::svg::draw(&spec, &edges(&mission), &report, &title),
        )?;
    }
    if let Some(path) = &args.html {
        let page = crate::simulation::replay_page(&mission, &spec, &report, &judgement, &title);
        crate::cli::write_file(path, &page)?;
    }
    let name = |v: u16| {
        mission.city.vertices().nth(usize::from(v)).map_or("?", |v| mission.city.name(v)).to_owned()
    };
    let req = |r: u16| mission.alphabet.names().get(usize::from(r)).cloned().unwrap_or_default();
    let word: Vec<String> = judgement.word.iter().map(|&(_, r)| req(r)).collect();
    if args.json {
        let cars: Vec<_> = report
            .cars
            .iter()
            .map(|c| {
                json!({
                    "name": c.name,
                    "speed_mps": c.speed,
                    "done_at_s": c.done_at,
                    "vertices": c.vertices.iter().map(|&(v, _)| name(v)).collect::<Vec<_>>(),
                    "services": c.services.iter().map(|x| json!({
                        "request": req(x.request),
                        "vertex": name(x.vertex),
                        "t_start": x.t_start,
                        "t_end": if x.t_end.is_nan() { None } else { Some(x.t_end) },
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        let j = json!({
            "verdict": verdict,
            "word": word,
            "accepted": accepted,
            "makespan_s": report.makespan,
            "seed": args.seed,
            "cars": cars,
            "messages": {
                "sent": report.messages.sent,
                "delivered": report.messages.delivered,
                "lost": report.messages.lost,
                "duplicated": report.messages.duplicated,
                "out_of_range": report.messages.out_of_range,
                "refused": report.bad_frames,
            },
            "safety_violations": judgement.violations.iter().map(|v| v.what.clone()).collect::<Vec<_>>(),
            "qemu": report.qemu.map(|q| json!({
                "car": mission.robots[q.car].name,
                "stack_peak_bytes": q.stack_peak,
                "stack_size_bytes": q.stack_size,
                "uart_frames": q.frames,
                "run_loop_passes": q.passes,
                "flash_frames": q.flash.map(|f| f.frames),
                "flash_bytes": q.flash.map(|f| f.bytes),
            })),
        });
        println!("{j}");
    } else {
        print!("{}", summary(&args.task, &mission, &report, &judgement, &word, &name, &req));
    }
    Ok(if verdict == Verdict::Satisfied { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// Writes the city alone (no runs) to `--svg` and `--html`, when the
/// mission loads: `--svg` the map with the cars' starts, `--html` the
/// page `city --html` writes.
fn draw_map_only(args: &SimArgs) {
    if args.svg.is_none() && args.html.is_none() {
        return;
    }
    let Ok(m) = crate::mission::mission_path_for(&args.task, args.mission.as_deref())
        .and_then(|p| Mission::load(&p))
    else {
        return;
    };
    let spec = crate::simulation::city_spec(&m);
    let title = format!("{}: the city and the cars' starts (no plan to run)", m.name);
    let mut wrote = false;
    if let Some(path) = &args.svg {
        let map = sim_hal::svg::draw_map(&spec, &edges(&m), &title);
        wrote |= crate::cli::write_file(path, &map).is_ok();
    }
    if let Some(path) = &args.html {
        let page = crate::cli::cmd::city::page(&m, &title);
        wrote |= crate::cli::write_file(path, &page).is_ok();
    }
    if wrote {
        crate::cli::note("the map shows the city alone: there is no plan to run");
    }
}

#[allow(clippy::too_many_arguments)]
fn summary(
    task: &Path,
    mission: &Mission,
    report: &sim_hal::SimReport,
    judgement: &crate::simulation::Judgement,
    word: &[String],
    name: &dyn Fn(u16) -> String,
    req: &dyn Fn(u16) -> String,
) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "{}: simulated mission {} with {} cars",
        task.display(),
        mission.name,
        report.cars.len()
    );
    let _ = writeln!(
        t,
        "verdict: {} (word {} by the task)",
        judgement.verdict,
        if judgement.accepted { "accepted" } else { "rejected" }
    );
    let _ = writeln!(t, "team word: {}", word.join(" "));
    let _ = writeln!(t, "makespan: {:.1} s simulated", report.makespan);
    let m = &report.messages;
    let _ = writeln!(
        t,
        "radio: {} frames sent, {} copies delivered, {} lost, {} duplicated, {} refused",
        m.sent, m.delivered, m.lost, m.duplicated, report.bad_frames
    );
    if let Some(q) = &report.qemu {
        let _ = writeln!(
            t,
            "{} ran on the emulated Cortex-M4F: {} UART frames, {} run-loop passes, stack peak {} of {} bytes",
            mission.robots[q.car].name, q.frames, q.passes, q.stack_peak, q.stack_size
        );
        if let Some(f) = q.flash {
            let _ = writeln!(
                t,
                "  its table went over the link: {} frames, {} bytes ({:.1} ms at 115,200 baud)",
                f.frames,
                f.bytes,
                f.seconds_at(115_200) * 1000.0
            );
        }
    }
    for v in &judgement.violations {
        let _ = writeln!(t, "SAFETY VIOLATION: {}", v.what);
    }
    for c in &report.cars {
        let _ = writeln!(
            t,
            "\n{} ({:.2} m/s, done at {}):",
            c.name,
            c.speed,
            c.done_at.map_or("never".into(), |d| format!("{d:.1} s"))
        );
        let path: Vec<String> = c.vertices.iter().map(|&(v, _)| name(v)).collect();
        let _ = writeln!(t, "  path: {}", path.join(" "));
        for s in &c.services {
            let _ = writeln!(
                t,
                "  {:>7.1} s - {:>7.1} s  {} at {}",
                s.t_start,
                s.t_end,
                req(s.request),
                name(s.vertex)
            );
        }
    }
    t
}
