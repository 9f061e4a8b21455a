//! `rule-station compile`: plans and strategy tables for every robot.

use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use serde::Serialize;
use serde_json::{Value, json};

use crate::automata::dot::dfa_to_dot;
use crate::automata::{Alphabet, Dfa, Symbol};
use crate::cli::CliError;
use crate::cli::args::CompileArgs;
use crate::diagnostic::InputError;
use crate::mission::Mission;
use crate::synthesis::allocation::{Choice, allocation};
use crate::synthesis::motion::{MsEntry, motion_plan};
use crate::synthesis::replan::{Progress, Replan, replan};
use crate::synthesis::strategy::describe;
use crate::synthesis::{Config, Status, Synthesis, synthesize};
use crate::task::Task;

fn names(alpha: &Alphabet, w: &[Symbol]) -> Vec<String> {
    alpha.word_names(w)
}

/// The MS plan as the paper writes it: vertex and request names.
pub fn ms_names(mission: &Mission, plan: &[MsEntry]) -> Vec<String> {
    plan.iter()
        .map(|e| match *e {
            MsEntry::Visit(v) => mission.city.name(v).to_owned(),
            MsEntry::Serve(s) => mission.alphabet.name(s).to_owned(),
        })
        .collect()
}

#[derive(Serialize)]
struct TableJson {
    path: String,
    bytes: usize,
    steps: usize,
}

fn table_path(out: &Path, robot: &str) -> PathBuf {
    out.join(format!("{robot}.strat"))
}

/// Where the tables go: `out`, else `out/` beside the task.
pub fn out_dir(task: &Path, out: Option<&Path>) -> PathBuf {
    out.map_or_else(|| task.parent().unwrap_or(Path::new(".")).join("out"), Path::to_owned)
}

/// Writes one `<robot>.strat` per robot into `out` (created if need be).
///
/// # Errors
/// `out` cannot be written (exit 2, naming it).
pub fn write_tables(out: &Path, mission: &Mission, s: &Synthesis) -> Result<(), CliError> {
    write_tables_of(out, mission, s, &vec![false; mission.robots.len()])
}

/// Writes one `<robot>.strat` per robot into `out`, except for the robots
/// `lost` marks.
///
/// # Errors
/// As for [`write_tables`].
pub fn write_tables_of(
    out: &Path,
    mission: &Mission,
    s: &Synthesis,
    lost: &[bool],
) -> Result<(), CliError> {
    let io =
        |e: std::io::Error| CliError::Input(InputError::file(out, format!("cannot write: {e}")));
    std::fs::create_dir_all(out).map_err(io)?;
    for ((r, p), _) in mission.robots.iter().zip(&s.robots).zip(lost).filter(|(_, l)| !**l) {
        let path = table_path(out, &r.name);
        std::fs::write(&path, &p.table).map_err(io)?;
        crate::cli::note(format!("wrote {}", path.display()));
    }
    Ok(())
}

/// The stable JSON report of a synthesis.
pub fn to_json(mission: &Mission, s: &Synthesis, out: &Path) -> Value {
    to_json_after(mission, s, out, None)
}

/// The JSON report of a synthesis, after a replan's `progress` when given.
pub fn to_json_after(
    mission: &Mission,
    s: &Synthesis,
    out: &Path,
    progress: Option<&Progress>,
) -> Value {
    let alpha = &mission.alphabet;
    let robots: Vec<Value> = mission
        .robots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let centralized = s.method == Some(crate::synthesis::Method::Centralized);
            let mut o = json!({
                "name": r.name,
                "alphabet": names(alpha, r.serves.symbols()),
                "projected_states": (!centralized).then(|| s.automata.projected[i].live_state_count()),
                "implementable_states": (!centralized).then(|| s.automata.implementable[i].live_state_count()),
                "built_on_demand": (!centralized).then(|| s.automata.built_on_demand[i]),
            });
            if let Some(p) = s.robots.get(i) {
                o["service_plan"] = json!(names(alpha, &p.service_plan));
                o["ms_plan"] = json!(ms_names(mission, &p.ms_plan));
                o["distance_m"] = json!(p.distance);
                o["table"] = json!(TableJson {
                    path: table_path(out, &r.name).display().to_string(),
                    bytes: p.table.len(),
                    steps: p.steps.len(),
                });
            }
            o
        })
        .collect();
    let mut timings = serde_json::Map::new();
    let mut total = 0u128;
    for (name, d) in &s.timings {
        timings.insert((*name).to_owned(), json!(d.as_micros()));
        total += d.as_micros();
    }
    timings.insert("total".into(), json!(total));
    json!({
        "status": s.status,
        "reason": s.reason,
        "method": s.method,
        "mission": mission.name,
        "plan_hash": format!("{:016x}", s.plan_hash),
        "alphabet": alpha.names(),
        "construction": s.provenance.name(),
        "global_dfa_states": s.automata.global.as_ref().map(Dfa::live_state_count),
        "task_parts": (!s.parts().is_empty()).then(|| s.parts().iter()
            .map(|p| json!({
                "task": p.task,
                "robots": p.robots.iter().map(|&i| &mission.robots[i].name).collect::<Vec<_>>(),
                "dfa_states": p.global.as_ref().map(Dfa::live_state_count),
                "product_states": p.product.as_ref().map(Dfa::live_state_count),
                "ag_states": p.ag.as_ref().map(Dfa::live_state_count),
            })).collect::<Vec<_>>()),
        "trace_closed": s.trace_closed,
        "trace_witness": s.trace_witness.as_ref().map(|w| json!({
            "word": names(alpha, &w.word),
            "swapped": names(alpha, &w.swapped),
        })),
        "product_states": s.automata.product.as_ref().map(|d| d.live_state_count()),
        "ag_states": s.automata.ag.as_ref().map(|d| d.live_state_count()),
        "search": s.search,
        "centralized_states": s.centralized_states(),
        "word": s.word.as_ref().map(|w| names(alpha, w)),
        "objective": s.objective,
        "makespan_s": s.quality.map(|q| q.makespan_s),
        "distance_m": s.quality.map(|q| q.distance_m),
        "candidates_compared": s.compared,
        "allocation": s.word.as_ref().map(|w| allocation(mission, w, progress)),
        "allocation_mode": s.allocation,
        "baseline": s.baseline.as_ref().map(|(q, w)| json!({
            "word": names(alpha, w),
            "makespan_s": q.makespan_s,
            "distance_m": q.distance_m,
        })),
        "robots": robots,
        "timings_us": timings,
    })
}

/// The allocation lines of the summary: who serves each occurrence of a
/// request that capable robots may serve, and why.
fn write_allocation(
    t: &mut String,
    mission: &Mission,
    s: &Synthesis,
    word: &[Symbol],
    progress: Option<&Progress>,
) {
    let all = allocation(mission, word, progress);
    if all.is_empty() {
        return;
    }
    let _ = writeln!(t, "allocation:");
    for a in all {
        let why = match a.choice {
            Choice::Forced => "forced: the only team that can".to_owned(),
            Choice::Chosen if s.allocation == crate::synthesis::allocation::Mode::Nearest => {
                format!(
                    "the nearest of {} teams (the search among every team's copy passed its bound)",
                    a.teams
                )
            }
            Choice::Chosen if s.objective == crate::synthesis::Objective::Any => {
                format!("chosen among {} teams: the first plans found", a.teams)
            }
            Choice::Chosen => format!(
                "chosen among {} teams with the plans, for the objective ({} plan sets compared)",
                a.teams, s.compared
            ),
        };
        let _ = writeln!(t, "  {} #{} by {}: {why}", a.request, a.occurrence, a.by.join(", "));
    }
}

/// The readable summary of a synthesis.
pub fn to_text(mission: &Mission, task: &Path, s: &Synthesis, out: &Path) -> String {
    to_text_after(mission, task, s, out, None)
}

/// The readable summary of a synthesis, after a replan's `progress` when
/// given.
pub fn to_text_after(
    mission: &Mission,
    task: &Path,
    s: &Synthesis,
    out: &Path,
    progress: Option<&Progress>,
) -> String {
    let alpha = &mission.alphabet;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "{}: mission {} ({} robots, {} requests, {} vertices, {} edges)",
        task.display(),
        mission.name,
        mission.robots.len(),
        alpha.len(),
        mission.city.len(),
        mission.city.edge_count()
    );
    let timing = |name: &str| {
        s.timings
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(String::new(), |(_, d)| format!("{:>9.1} µs", d.as_secs_f64() * 1e6))
    };
    let _ = writeln!(t, "\nautomata (states, dead state not counted):");
    match &s.automata.global {
        Some(g) => {
            let _ = writeln!(
                t,
                "  A (task)              {:>6}  {}",
                g.live_state_count(),
                timing("global_dfa")
            );
        }
        None if !s.parts().is_empty() => {
            let _ = writeln!(
                t,
                "  A (task)              split into {} independent parts (no robot serves two):",
                s.parts().len()
            );
            for p in s.parts() {
                let names: Vec<&str> =
                    p.robots.iter().map(|&i| mission.robots[i].name.as_str()).collect();
                let states = |d: &Option<Dfa>| {
                    d.as_ref().map_or("on demand".to_owned(), |d| d.live_state_count().to_string())
                };
                let _ = writeln!(
                    t,
                    "    `{}` ({}): A {}, ||A_i^E {}, A_G {}",
                    p.task,
                    names.join(", "),
                    states(&p.global),
                    states(&p.product),
                    states(&p.ag)
                );
            }
        }
        None => {
            let _ = writeln!(
                t,
                "  A (task)              built on demand: {} derivatives of the task{}",
                s.search.map_or(0, |r| r.task_states),
                if s.trace_closed == Some(true) { ", trace-closed by its expression" } else { "" }
            );
        }
    }
    if let Some(n) = s.centralized_states() {
        let _ = writeln!(
            t,
            "  centralized product   {n:>6} states visited  {}",
            timing("centralized_search")
        );
    } else {
        for (i, r) in mission.robots.iter().enumerate() {
            let built = if s.automata.built_on_demand[i] { " built" } else { "" };
            let _ = writeln!(
                t,
                "  A_{:<8} A^E_{:<8} {:>4} / {:<4}{built}",
                r.name,
                r.name,
                s.automata.projected[i].live_state_count(),
                s.automata.implementable[i].live_state_count()
            );
        }
        let _ = writeln!(t, "  projections                   {}", timing("projections"));
        let _ = writeln!(t, "  P_i = T_i x Â_i               {}", timing("motion_products"));
        let _ = writeln!(t, "  A_i^E                         {}", timing("implementable"));
    }
    if let Some(p) = &s.automata.product {
        let _ = writeln!(
            t,
            "  ||A_i^E               {:>6}  {}",
            p.live_state_count(),
            timing("synchronous_product")
        );
    }
    if let Some(ag) = &s.automata.ag {
        let _ =
            writeln!(t, "  A_G                   {:>6}  {}", ag.live_state_count(), timing("ag"));
    }
    match (s.trace_closed, &s.trace_witness) {
        (Some(true), _) => {
            let _ = writeln!(t, "\ntrace-closed: yes");
        }
        (Some(false), Some(w)) => {
            let _ = writeln!(
                t,
                "\ntrace-closed: no ({} accepted, {} not)",
                alpha.format_word(&w.word),
                alpha.format_word(&w.swapped)
            );
        }
        _ => {}
    }
    if let Some(r) = &s.search {
        if s.automata.global.is_none() {
            let _ = writeln!(
                t,
                "on-demand search of A x ||A_i^E: {} states built, {} words judged, up to length {}{}  {}",
                r.states,
                r.words_checked,
                r.depth_reached,
                if r.bounded { " (bounded)" } else { "" },
                timing("word")
            );
        } else {
            let _ = writeln!(
                t,
                "exact search: {} words checked, up to length {}{}",
                r.words_checked,
                r.depth_reached,
                if r.bounded { " (bounded)" } else { "" }
            );
        }
    }
    match s.status {
        Status::Ok => {
            let _ = writeln!(t, "method: {}", s.method.map_or("?", |m| m.name()));
            if let Some(w) = &s.word {
                let _ = writeln!(t, "word w_g: {}", alpha.format_word(w));
            }
            if let Some(w) = &s.word {
                write_allocation(&mut t, mission, s, w, progress);
            }
            if let Some(q) = &s.quality {
                let _ = writeln!(
                    t,
                    "plans: makespan {:.1} s, distance {:.2} m (objective {}, {} candidate plan sets compared)",
                    q.makespan_s,
                    q.distance_m,
                    serde_json::to_value(s.objective)
                        .ok()
                        .and_then(|v| v.as_str().map(str::to_owned))
                        .unwrap_or_default(),
                    s.compared
                );
            }
            if let Some((q, w)) = &s.baseline {
                let _ = writeln!(
                    t,
                    "first word found ({}): makespan {:.1} s, distance {:.2} m",
                    alpha.format_word(w),
                    q.makespan_s,
                    q.distance_m
                );
            }
            for (r, p) in mission.robots.iter().zip(&s.robots) {
                let _ =
                    writeln!(t, "\nrobot {} (starts at {}):", r.name, mission.city.name(r.start));
                let _ = writeln!(t, "  service plan: {}", alpha.format_word(&p.service_plan));
                let _ = writeln!(t, "  MS plan:      {}", ms_names(mission, &p.ms_plan).join(" "));
                let _ = writeln!(
                    t,
                    "  motion:       {} vertices, {:.2} m",
                    motion_plan(&p.ms_plan).len(),
                    p.distance
                );
                let _ = writeln!(
                    t,
                    "  table:        {} ({} bytes, {} steps)",
                    table_path(out, &r.name).display(),
                    p.table.len(),
                    p.steps.len()
                );
                for (k, step) in p.steps.iter().enumerate() {
                    let _ = writeln!(t, "    {k:>3}  {}", describe(mission, step));
                }
            }
        }
        Status::NoSolutionExists | Status::NoSolutionFound => {
            let what = if s.status == Status::NoSolutionExists {
                "no solution exists"
            } else {
                "no solution found"
            };
            let _ = writeln!(t, "\n{what}: {}", s.reason.as_deref().unwrap_or("?"));
        }
    }
    let total: f64 = s.timings.iter().map(|(_, d)| d.as_secs_f64()).sum();
    let _ = writeln!(t, "\ntotal synthesis time: {:.3} ms", total * 1e3);
    t
}

fn write_dots(
    dir: &Path,
    mission: &Mission,
    task: &crate::task::Task,
    s: &Synthesis,
) -> Result<(), CliError> {
    let io =
        |e: std::io::Error| CliError::Input(InputError::file(dir, format!("cannot write: {e}")));
    std::fs::create_dir_all(dir).map_err(io)?;
    let alpha = &mission.alphabet;
    let mut files: Vec<(String, &Dfa)> =
        s.automata.global.iter().map(|g| ("A".to_owned(), g)).collect();
    // A task split into parts: each part's own automata.
    for (k, p) in s.parts().iter().enumerate() {
        for (name, d) in [("A", &p.global), ("product", &p.product), ("AG", &p.ag)] {
            if let Some(d) = d {
                files.push((format!("{name}_part{k}"), d));
            }
        }
    }
    // A_i and A_i^E built on demand are built whole here, since they are
    // asked for.
    let built = s.automata.built_on_demand.iter().any(|&b| b);
    let limit = crate::automata::determinize::DEFAULT_STATE_LIMIT;
    let whole_a: Vec<Dfa> = if built {
        crate::synthesis::local::projections(mission, task, limit).map_err(|(i, e)| {
            CliError::Failed(format!("{}'s A_i for --dot: {e}", mission.robots[i].name))
        })?
    } else {
        Vec::new()
    };
    let whole_ae: Vec<Dfa> = whole_a
        .iter()
        .enumerate()
        .map(|(i, a_i)| {
            let p = crate::synthesis::local::motion_product(mission, i, a_i);
            crate::synthesis::local::collapse(p.as_ref(), a_i, limit).map_err(|e| {
                CliError::Failed(format!("{}'s A_i^E for --dot: {e}", mission.robots[i].name))
            })
        })
        .collect::<Result<_, _>>()?;
    // The centralized baseline builds no local automata.
    for (i, r) in mission.robots.iter().enumerate().filter(|_| s.centralized_states().is_none()) {
        let whole = s.automata.built_on_demand.get(i).copied().unwrap_or(false);
        let (a, ae) = match (whole_a.get(i), whole_ae.get(i)) {
            (Some(a), Some(ae)) if whole => (a, ae),
            _ => (&s.automata.projected[i], &s.automata.implementable[i]),
        };
        files.push((format!("A_{}", r.name), a));
        files.push((format!("AE_{}", r.name), ae));
    }
    if let Some(p) = &s.automata.product {
        files.push(("product".into(), p));
    }
    if let Some(ag) = &s.automata.ag {
        files.push(("AG".into(), ag));
    }
    let mut names = Vec::new();
    for (name, dfa) in files {
        std::fs::write(dir.join(format!("{name}.dot")), dfa_to_dot(dfa, alpha, &name))
            .map_err(io)?;
        names.push(format!("{name}.dot"));
    }
    crate::cli::note(format!(
        "wrote {} automata into {}: {}",
        names.len(),
        dir.display(),
        names.join(" ")
    ));
    Ok(())
}

/// The `replan` object of the JSON: what the plans continue from.
pub fn replan_json(mission: &Mission, progress: &Progress, r: &Replan) -> Value {
    json!({
        "served": names(&mission.alphabet, &progress.served),
        "lost": progress.lost_names(mission),
        "at": mission.robots.iter().enumerate().map(|(i, x)| {
            let at = r.residual.as_ref().map_or(x.start, |res| res.mission.robots[i].start);
            (x.name.clone(), json!(mission.city.name(at)))
        }).collect::<serde_json::Map<_, _>>(),
        "residual_task": r.residual.as_ref().map(|res| res.task.ast.to_text(&mission.alphabet)),
    })
}

/// The replan lines before the summary.
pub fn replan_text(mission: &Mission, progress: &Progress, r: &Replan) -> String {
    let mut t = String::new();
    let lost = progress.lost_names(mission);
    let _ = writeln!(
        t,
        "replanning after: {} (lost: {})",
        mission.alphabet.format_word(&progress.served),
        if lost.is_empty() { "none".to_owned() } else { lost.join(", ") }
    );
    if let Some(res) = &r.residual {
        let _ = writeln!(t, "what is left:     {}", res.task.ast.to_text(&mission.alphabet));
    }
    t
}

/// Runs the command.
///
/// # Errors
/// Bad input (exit 2) or an automaton too large (exit 1). No plan is exit 1
/// with the report printed.
pub fn run(args: &CompileArgs) -> Result<ExitCode, CliError> {
    let src = Task::read(&args.task)?;
    let mission_path = crate::mission::mission_path_for(&args.task, args.mission.as_deref())?;
    let mission = Mission::load(&mission_path)?;
    let task = Task::for_mission_as(&args.task, src, &mission, crate::cli::logic(&args.task))?;
    let progress = match &args.progress {
        Some(p) => Some((p, Progress::load(p, &mission)?)),
        None => None,
    };
    let config = Config {
        search_depth: args.search_depth,
        search_words: args.search_words,
        objective: args.objective,
        candidates: args.candidates,
        max_states: args.max_states,
        construction: args.construction,
        progress: !crate::cli::quiet(),
        ..Config::default()
    };
    let failed = |e: crate::synthesis::SynthesisError| CliError::Failed(e.to_string());
    let out = out_dir(&args.task, args.out.as_deref());
    if let Some((path, progress)) = progress {
        if args.method == crate::cli::args::SynthesisMethod::Centralized {
            return Err(CliError::Input(InputError::flag(
                "--progress",
                "replanning runs Algorithm 1 (leave out --method centralized)",
            )));
        }
        let r = replan(&mission, &task, &progress, &config)
            .map_err(failed)?
            .map_err(|e| CliError::Input(InputError::file(path, e.to_string())))?;
        let m = r.residual.as_ref().map_or(&mission, |x| &x.mission);
        let s = &r.synthesis;
        if s.status == Status::Ok {
            write_tables_of(&out, m, s, &progress.lost)?;
        }
        if args.json {
            let mut j = to_json_after(m, s, &out, Some(&progress));
            j["replan"] = replan_json(&mission, &progress, &r);
            println!("{j}");
        } else {
            print!("{}", replan_text(&mission, &progress, &r));
            match &r.residual {
                Some(_) => print!("{}", to_text_after(m, &args.task, s, &out, Some(&progress))),
                None => println!("\nno solution exists: {}", s.reason.as_deref().unwrap_or("?")),
            }
        }
        return Ok(if s.status == Status::Ok { ExitCode::SUCCESS } else { ExitCode::from(1) });
    }
    let s = match args.method {
        crate::cli::args::SynthesisMethod::TopDown => synthesize(&mission, &task, &config),
        crate::cli::args::SynthesisMethod::Centralized => {
            crate::synthesis::synthesize_centralized(&mission, &task, &config)
        }
    }
    .map_err(failed)?;
    if s.status == Status::Ok {
        write_tables(&out, &mission, &s)?;
    }
    if let Some(dir) = &args.dot {
        write_dots(dir, &mission, &task, &s)?;
    }
    if args.json {
        println!("{}", to_json(&mission, &s, &out));
    } else {
        print!("{}", to_text(&mission, &args.task, &s, &out));
    }
    Ok(if s.status == Status::Ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
