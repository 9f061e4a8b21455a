//! `rule-station bench`: the synthesis on generated missions
//! (`rule_station::generate::mission`), Algorithm 1 and the centralized
//! baseline side by side. Each case runs in a child process, so that its
//! peak memory is its own and a case that blows up cannot take the suite
//! down; a case that runs out of time is reported as such.

use std::fmt::Write;
use std::path::Path;
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::cli::CliError;
use crate::cli::args::BenchArgs;
use crate::generate::{Family, grid_for, mission};
use crate::mission::Mission;
use crate::synthesis::{Config, Status, synthesize, synthesize_centralized};
use crate::task::Task;

/// One case: a family, a team size, a city size and a method.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Case {
    family: Family,
    robots: usize,
    grid: usize,
    centralized: bool,
}

impl Case {
    fn id(&self) -> String {
        format!(
            "{}:{}:{}:{}",
            self.family.name(),
            self.robots,
            self.grid,
            if self.centralized { "centralized" } else { "top-down" }
        )
    }

    fn parse(s: &str) -> Option<Case> {
        let mut it = s.split(':');
        let name = it.next()?;
        let family = Family::ALL.into_iter().find(|f| f.name() == name)?;
        let robots = it.next()?.parse().ok()?;
        let grid = it.next()?.parse().ok()?;
        let centralized = match it.next()? {
            "centralized" => true,
            "top-down" => false,
            _ => return None,
        };
        Some(Case { family, robots, grid, centralized })
    }
}

fn suite(quick: bool) -> Vec<Case> {
    let mut cases = Vec::new();
    let small = grid_for(27);
    let both = |cases: &mut Vec<Case>, family, robots, grid| {
        cases.push(Case { family, robots, grid, centralized: false });
        cases.push(Case { family, robots, grid, centralized: true });
    };
    let central: &[usize] = if quick { &[2, 3] } else { &[2, 3, 4, 8] };
    for &robots in central {
        both(&mut cases, Family::Joined, robots, small);
        both(&mut cases, Family::Chains, robots, small);
    }
    let sizes: &[usize] = if quick { &[27, 300] } else { &[27, 300, 1000, 3000] };
    let teams: &[usize] = if quick { &[2, 8] } else { &[2, 8, 16, 32, 64] };
    for &v in sizes {
        for &r in teams {
            for family in Family::ALL {
                let c = Case { family, robots: r, grid: grid_for(v), centralized: false };
                if !cases.contains(&c) {
                    cases.push(c);
                }
            }
        }
    }
    cases
}

fn peak_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// Runs one case here and prints its JSON line.
fn run_case(case: Case) -> Result<ExitCode, CliError> {
    let g = mission(case.family, case.robots, 2, case.grid, 1);
    let m = Mission::parse(Path::new("generated.toml"), g.mission).map_err(CliError::Input)?;
    let t = Task::for_mission_as(Path::new("generated"), g.task, &m, g.logic)
        .map_err(CliError::Input)?;
    let config = Config::default();
    let start = Instant::now();
    let s = if case.centralized {
        synthesize_centralized(&m, &t, &config)
    } else {
        synthesize(&m, &t, &config)
    };
    let total = start.elapsed();
    let mut j = json!({
        "case": case.id(), "family": case.family.name(), "robots": case.robots,
        "vertices": m.city.len(), "method": if case.centralized { "centralized" } else { "top-down" },
        "total_ms": total.as_secs_f64() * 1e3, "peak_kib": peak_kib(),
    });
    match s {
        Ok(s) => {
            j["status"] = json!(s.status);
            // Stable types: numbers or null, and the construction by name.
            let construction = s.provenance.name();
            j["construction"] = json!(construction);
            j["allocation"] = json!(s.allocation);
            j["global_dfa_states"] =
                json!(s.automata.global.as_ref().map(|g| g.live_state_count()));
            j["parts"] = json!(s.parts().len());
            j["part_dfa_states_max"] = json!(
                s.parts()
                    .iter()
                    .filter_map(|p| p.global.as_ref())
                    .map(|d| d.live_state_count())
                    .max()
            );
            j["search_states"] = json!(s.search.map(|r| r.states));
            if !case.centralized {
                j["implementable_max"] =
                    json!(s.automata.implementable.iter().map(|d| d.live_state_count()).max());
            }
            j["product_states"] = json!(s.automata.product.as_ref().map(|d| d.live_state_count()));
            j["ag_states"] = json!(s.automata.ag.as_ref().map(|d| d.live_state_count()));
            j["centralized_states"] = json!(s.centralized_states());
            j["ok"] = json!(s.status == Status::Ok);
            let mut steps = serde_json::Map::new();
            for (name, d) in &s.timings {
                steps.insert((*name).into(), json!(d.as_secs_f64() * 1e3));
            }
            j["steps_ms"] = Value::Object(steps);
        }
        Err(e) => j["error"] = json!(e.to_string()),
    }
    println!("{j}");
    Ok(ExitCode::SUCCESS)
}

fn run_child(case: Case, timeout: Duration) -> Value {
    let exe = std::env::current_exe().unwrap_or_else(|_| "rule-station".into());
    let child = Command::new(exe)
        .args(["bench", "--case", &case.id()])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn();
    let Ok(mut child) = child else { return json!({"case": case.id(), "error": "cannot start"}) };
    let start = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if start.elapsed() > timeout => {
                let _ = child.kill();
                let _ = child.wait();
                return json!({"case": case.id(), "error": format!("timeout after {} s", timeout.as_secs())});
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(5)),
            Err(e) => return json!({"case": case.id(), "error": e.to_string()}),
        }
    }
    let mut out = String::new();
    if let Some(mut s) = child.stdout.take() {
        use std::io::Read;
        let _ = s.read_to_string(&mut out);
    }
    serde_json::from_str(out.trim())
        .unwrap_or_else(|_| json!({"case": case.id(), "error": "no result"}))
}

/// The three slowest steps of a case, e.g. `product 40.2, dfa 3.1, ag 1.0`.
fn slowest_steps(r: &Value) -> String {
    let Some(steps) = r["steps_ms"].as_object() else { return "-".into() };
    let mut v: Vec<(&String, f64)> =
        steps.iter().filter_map(|(k, ms)| ms.as_f64().map(|ms| (k, ms))).collect();
    v.sort_by(|a, b| b.1.total_cmp(&a.1));
    let top: Vec<String> = v.iter().take(3).map(|(k, ms)| format!("{k} {ms:.1}")).collect();
    if top.is_empty() { "-".into() } else { top.join(", ") }
}

fn cell(v: &Value) -> String {
    match v {
        Value::Null => "-".into(),
        Value::Number(n) => n.to_string(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The table row of one case's JSON.
fn row(case: Case, r: &Value) -> String {
    let explored = if case.centralized {
        cell(&r["centralized_states"])
    } else if !r["product_states"].is_null() {
        cell(&r["product_states"])
    } else if !r["search_states"].is_null() {
        format!("{} built", cell(&r["search_states"]))
    } else {
        // Decomposed: each part has its own (see compile --json).
        "-".to_owned()
    };
    let a = match r["construction"].as_str() {
        Some("parts") => {
            format!("{} parts, max {}", cell(&r["parts"]), cell(&r["part_dfa_states_max"]))
        }
        Some("on-demand") => "on demand".to_owned(),
        _ => cell(&r["global_dfa_states"]),
    };
    let status = r.get("error").map_or_else(|| cell(&r["status"]), cell);
    format!(
        "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
        case.family.name(),
        case.robots,
        crate::generate::city_vertices(case.grid),
        if case.centralized { "centralized" } else { "top-down" },
        a,
        cell(&r["implementable_max"]),
        explored,
        cell(&r["ag_states"]),
        status,
        slowest_steps(r),
        r["total_ms"].as_f64().map_or("-".into(), |x| format!("{x:.1}")),
        r["peak_kib"].as_u64().map_or("-".into(), |k| format!("{:.1}", k as f64 / 1024.0)),
    )
}

/// Runs the command.
///
/// # Errors
/// A bad `--case`.
pub fn run(args: &BenchArgs) -> Result<ExitCode, CliError> {
    if let Some(c) = &args.case {
        let case = Case::parse(c).ok_or_else(|| CliError::Failed(format!("bad case `{c}`")))?;
        return run_case(case);
    }
    let timeout = Duration::from_secs(args.timeout.unwrap_or(if args.quick { 20 } else { 120 }));
    // Each row is printed as soon as its case ends.
    let mut rows = Vec::new();
    if !args.json {
        println!(
            "| family | robots | vertices | method | A | max A_i^E | ||A_i^E or states built | A_G | status | slowest steps (ms) | total ms | peak MiB |"
        );
        println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    }
    for case in suite(args.quick) {
        let r = run_child(case, timeout);
        if args.json {
            println!("{r}");
        } else {
            println!("{}", row(case, &r));
        }
        rows.push((case, r));
    }
    if !args.json {
        let mut t = String::new();
        // Speed-ups where both methods ran.
        for (case, r) in rows.iter().filter(|(c, _)| c.centralized) {
            let top = rows.iter().find(|(c, _)| {
                !c.centralized
                    && c.family == case.family
                    && c.robots == case.robots
                    && c.grid == case.grid
            });
            if let (Some(a), Some((_, b))) = (r["total_ms"].as_f64(), top) {
                if let Some(b) = b["total_ms"].as_f64() {
                    let _ = writeln!(
                        t,
                        "\n{} robots, {}: centralized {a:.1} ms / top-down {b:.1} ms = {:.0}x",
                        case.robots,
                        case.family.name(),
                        a / b.max(1e-6)
                    );
                }
            }
        }
        print!("{t}");
    }
    Ok(ExitCode::SUCCESS)
}
