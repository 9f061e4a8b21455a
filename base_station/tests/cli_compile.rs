//! `rule-station compile` and `rule-station inspect`, end to end.

use std::path::PathBuf;
use std::process::Output;

use serde_json::Value;

mod common;

use common::{rule_station, s, stderr};

/// A copy of `examples/<name>` in a fresh scratch directory.
fn scratch_example(name: &str, tag: &str) -> PathBuf {
    common::scratch_example("compile", name, tag)
}

fn json(o: &Output) -> Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", stderr(o)))
}

#[test]
fn compile_the_paper_case_study_as_json() {
    let dir = scratch_example("rule_city", "json");
    let o = rule_station(&["compile", s(&dir.join("task.re")), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["status"], "ok");
    assert_eq!(j["method"], "ag");
    assert_eq!(j["construction"], "explicit");
    assert!(j["search"].is_null(), "no exact search ran");
    assert_eq!(j["trace_closed"], false);
    assert_eq!(j["trace_witness"]["word"], serde_json::json!(["L4", "L5"]));
    assert_eq!(j["trace_witness"]["swapped"], serde_json::json!(["L5", "L4"]));
    assert_eq!(j["alphabet"][0], "L1");
    assert_eq!(j["global_dfa_states"], 10);
    assert!(j["product_states"].as_u64().unwrap() > 0);
    assert!(j["ag_states"].as_u64().unwrap() > 0);
    assert_eq!(j["word"], serde_json::json!(["H1", "L1", "L2", "H2", "L1", "L3"]));
    let robots = j["robots"].as_array().unwrap();
    assert_eq!(robots.len(), 2);
    assert_eq!(robots[0]["name"], "C1");
    assert_eq!(robots[0]["service_plan"], serde_json::json!(["H1", "L1", "H2", "L1"]));
    assert_eq!(robots[1]["service_plan"], serde_json::json!(["H1", "L2", "H2", "L3"]));
    assert_eq!(robots[0]["ms_plan"][0], "R2l");
    assert_eq!(robots[1]["ms_plan"][0], "R1l");
    for r in robots {
        let path = PathBuf::from(r["table"]["path"].as_str().unwrap());
        assert_eq!(path, dir.join("out").join(format!("{}.strat", r["name"].as_str().unwrap())));
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes.len() as u64, r["table"]["bytes"].as_u64().unwrap());
        assert!(r["projected_states"].as_u64().unwrap() > 0);
        assert!(r["implementable_states"].as_u64().unwrap() > 0);
        let steps = r["table"]["steps"].as_u64().unwrap();
        let ms_vertices = r["ms_plan"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| !e.as_str().unwrap().starts_with(['L', 'H']))
            .count() as u64;
        assert_eq!(steps, ms_vertices, "one step per vertex of the motion plan");
    }
    let t = &j["timings_us"];
    assert!(t["total"].is_u64() && t["global_dfa"].is_u64() && t["implementable"].is_u64());
}

#[test]
fn compile_summary_dot_and_out_dir() {
    let dir = scratch_example("rule_city", "text");
    let out = dir.join("tables");
    let dots = dir.join("dots");
    let o = rule_station(&[
        "compile",
        s(&dir.join("task.re")),
        "--mission",
        s(&dir.join("mission.toml")),
        "--out",
        s(&out),
        "--dot",
        s(&dots),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    for needle in [
        "trace-closed: no (L4 L5 accepted, L5 L4 not)",
        "method: ag",
        "word w_g: H1 L1 L2 H2 L1 L3",
        "service plan: H1 L1 H2 L1",
        "MS plan:      R1l I1 R3l I2 R4r I3 R8r P4 H1",
        "wait-and-leave H1 (occurrence 1) with C2",
        "total synthesis time",
    ] {
        assert!(text.contains(needle), "missing `{needle}` in\n{text}");
    }
    assert!(out.join("C1.strat").exists() && out.join("C2.strat").exists());
    for f in ["A", "A_C1", "AE_C1", "A_C2", "AE_C2", "product", "AG"] {
        let dot = std::fs::read_to_string(dots.join(format!("{f}.dot"))).unwrap();
        assert!(dot.starts_with("digraph"), "{f}");
    }
}

#[test]
fn five_cars_compile() {
    let dir = scratch_example("five_cars", "five");
    let o = rule_station(&["compile", s(&dir.join("task.re")), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["status"], "ok");
    assert_eq!(j["robots"].as_array().unwrap().len(), 5);
    for r in j["robots"].as_array().unwrap() {
        let plan = r["service_plan"].as_array().unwrap();
        assert_eq!(plan[0], "H1", "everybody meets for H1 first");
    }
}

#[test]
fn no_plan_exits_1_with_a_reason() {
    let dir = scratch_example("rule_city", "noplan");
    let m = std::fs::read_to_string(dir.join("mission.toml")).unwrap();
    std::fs::write(
        dir.join("mission.toml"),
        m.replace("start = \"R1l\"\n", "start = \"R1l\"\navoid = [\"R6l\"]\n"),
    )
    .unwrap();
    std::fs::write(dir.join("task.re"), "L3 L2").unwrap();
    let o = rule_station(&["compile", s(&dir.join("task.re")), "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let j = json(&o);
    assert_eq!(j["status"], "no_solution_exists");
    assert!(
        j["reason"].as_str().unwrap().contains("robot C2 cannot reach P3 (lot of L3) from R1l"),
        "{j}"
    );
    assert!(!dir.join("out").exists(), "no tables are written without a plan");
    let o = rule_station(&["compile", s(&dir.join("task.re"))]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("no solution exists: robot C2 cannot reach P3")
    );
}

#[test]
fn bad_missions_exit_2() {
    let dir = scratch_example("rule_city", "badmission");
    let m = std::fs::read_to_string(dir.join("mission.toml")).unwrap();
    std::fs::write(dir.join("mission.toml"), m.replace("start = \"R2l\"", "start = \"R9l\""))
        .unwrap();
    let o = rule_station(&["compile", s(&dir.join("task.re"))]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("mission.toml:") && e.contains("robot `C1` starts at unknown vertex `R9l`"),
        "{e}"
    );
    assert!(e.contains('^'), "{e}");
    std::fs::write(dir.join("mission.toml"), m).unwrap();
    std::fs::write(dir.join("task.re"), "L1 (L2").unwrap();
    let o = rule_station(&["compile", s(&dir.join("task.re"))]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("task.re:1:4: unclosed `(`"), "{}", stderr(&o));
}

#[test]
fn inspect_decodes_and_refuses() {
    let dir = scratch_example("rule_city", "inspect");
    let o = rule_station(&["compile", s(&dir.join("task.re"))]);
    assert!(o.status.success());
    let table = dir.join("out/C2.strat");
    let o = rule_station(&["inspect", s(&table), "--mission", s(&dir.join("mission.toml"))]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("robot C2 of 2"), "{text}");
    assert!(
        text.contains(
            "P4: enter_lot until at_lot AND parked, wait-and-leave H1 (occurrence 1) with C1"
        ),
        "{text}"
    );
    assert!(text.contains("P3: enter_lot until at_lot AND parked, serve L3"), "{text}");
    let o = rule_station(&["inspect", s(&table)]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("vertex #"));

    let good = std::fs::read(&table).unwrap();
    let cases: [(&str, Vec<u8>, &str); 4] = [
        (
            "corrupt",
            {
                let mut b = good.clone();
                b[30] ^= 0x40;
                b
            },
            "corrupt strategy table: CRC",
        ),
        ("truncated", good[..good.len() / 2].to_vec(), "corrupt strategy table"),
        ("foreign", b"#!/bin/sh\necho not a table\n".to_vec(), "not a strategy table (bad magic)"),
        (
            "future",
            {
                let mut b = good.clone();
                b[4] = 9;
                b
            },
            "unsupported strategy table version 9",
        ),
    ];
    for (name, bytes, message) in cases {
        let path = dir.join(format!("{name}.strat"));
        std::fs::write(&path, bytes).unwrap();
        let o = rule_station(&["inspect", s(&path)]);
        assert_eq!(o.status.code(), Some(2), "{name}");
        assert!(stderr(&o).contains(message), "{name}: {}", stderr(&o));
    }
}

#[test]
fn centralized_baseline_finds_the_same_plans() {
    let dir = scratch_example("rule_city", "central");
    let o =
        rule_station(&["compile", s(&dir.join("task.re")), "--method", "centralized", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["method"], "centralized");
    assert_eq!(j["construction"], "centralized");
    assert!(
        j["centralized_states"].as_u64().unwrap() > 100,
        "it searches the product of the motions"
    );
    assert_eq!(j["word"], serde_json::json!(["H1", "L1", "L2", "H2", "L1", "L3"]));
    let robots = j["robots"].as_array().unwrap();
    assert_eq!(robots[0]["service_plan"], serde_json::json!(["H1", "L1", "H2", "L1"]));
    assert_eq!(robots[1]["service_plan"], serde_json::json!(["H1", "L2", "H2", "L3"]));
    assert!(robots[0]["projected_states"].is_null(), "no projections in the baseline");
}

#[test]
fn bench_runs_one_case_and_reports_it() {
    let o = rule_station(&["bench", "--case", "joined:2:2:top-down"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["ok"], true);
    assert_eq!(j["robots"], 2);
    assert_eq!(j["vertices"], 16);
    assert!(j["global_dfa_states"].as_u64().unwrap() > 1);
    assert!(j["peak_kib"].as_u64().unwrap() > 0);
    let o = rule_station(&["bench", "--case", "joined:2:2:centralized"]);
    let j = json(&o);
    assert_eq!(j["ok"], true);
    assert!(j["centralized_states"].as_u64().unwrap() > 0);
    let o = rule_station(&["bench", "--case", "nonsense"]);
    assert_eq!(o.status.code(), Some(1));
}

#[test]
fn inspect_as_json_agrees_with_the_compile_report_and_the_table() {
    let dir = scratch_example("rule_city", "inspect-json");
    let c = json(&rule_station(&["compile", s(&dir.join("task.re")), "--json"]));
    for robot in c["robots"].as_array().unwrap() {
        let path = robot["table"]["path"].as_str().unwrap();
        let o =
            rule_station(&["inspect", path, "--mission", s(&dir.join("mission.toml")), "--json"]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let j = json(&o);
        assert_eq!(j["plan_hash"], c["plan_hash"]);
        assert_eq!(j["robot"], robot["name"]);
        assert_eq!(j["bytes"], robot["table"]["bytes"]);
        let steps = j["steps"].as_array().unwrap();
        assert_eq!(Some(steps.len() as u64), robot["table"]["steps"].as_u64());
        // The vertices entered are the motion plan (the MS plan without its
        // requests), and the services are its requests, in order.
        let requests: Vec<&str> =
            c["alphabet"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        let ms: Vec<&str> =
            robot["ms_plan"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        let motion: Vec<&str> = ms.iter().copied().filter(|x| !requests.contains(x)).collect();
        let vertices: Vec<&str> = steps.iter().map(|st| st["vertex"].as_str().unwrap()).collect();
        assert_eq!(vertices, motion);
        let served: Vec<&str> = steps
            .iter()
            .filter_map(|st| {
                st["action"]["serve"].as_str().or(st["action"]["wait_and_leave"].as_str())
            })
            .collect();
        let plan: Vec<&str> =
            robot["service_plan"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        assert_eq!(served, plan);
    }
}

#[test]
fn completions_and_man_pages_cover_every_command() {
    // The commands, as `--help` lists them.
    let help = String::from_utf8(rule_station(&["--help"]).stdout).unwrap();
    let commands: Vec<&str> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert!(commands.contains(&"compile") && commands.contains(&"man"), "{commands:?}");
    let bash = rule_station(&["completions", "bash"]);
    assert_eq!(bash.status.code(), Some(0));
    let script = String::from_utf8(bash.stdout).unwrap();
    for c in &commands {
        assert!(script.contains(c), "no completion for {c}");
    }
    let dir = std::env::temp_dir().join(format!("rule-man-{}", std::process::id()));
    let o = rule_station(&["man", "--out", s(&dir)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for c in std::iter::once("rule-station".to_owned())
        .chain(commands.iter().map(|c| format!("rule-station-{c}")))
    {
        let page = std::fs::read_to_string(dir.join(format!("{c}.1")))
            .unwrap_or_else(|e| panic!("{c}: {e}"));
        assert!(page.contains(".TH"), "{c}.1 is not a man page");
    }
    let o = rule_station(&["completions", "tcsh"]);
    assert_eq!(o.status.code(), Some(2), "an unknown shell is bad input");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn one_bound_on_the_work_names_what_grew_and_what_to_try() {
    let dir = scratch_example("rule_city", "bound");
    // Explicitly, the task's DFA (10 states) outgrows a bound of 5.
    let o = rule_station(&[
        "compile",
        s(&dir.join("task.re")),
        "--construction",
        "explicit",
        "--max-states",
        "5",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("more than 5 states") && e.contains("--max-states"), "{e}");
    // On demand, every step is within the bound too: here a robot's local
    // automaton (whose NFA grows with the task's text) outgrows it first.
    let o = rule_station(&[
        "compile",
        s(&dir.join("task.re")),
        "--construction",
        "on-demand",
        "--max-states",
        "3",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("robot C1's local automaton") && e.contains("more than 3 states"), "{e}");
    assert!(e.contains("--max-states"), "{e}");
    // With the default bound both find the paper's plans.
    for construction in ["explicit", "on-demand"] {
        let o = rule_station(&[
            "compile",
            s(&dir.join("task.re")),
            "--construction",
            construction,
            "--json",
        ]);
        assert_eq!(
            json(&o)["word"],
            serde_json::json!(["H1", "L1", "L2", "H2", "L1", "L3"]),
            "{construction}"
        );
    }
}

#[test]
fn generate_writes_a_mission_that_compiles_and_bounds_its_sizes() {
    let dir = std::env::temp_dir().join(format!("rule-generate-{}", std::process::id()));
    let o = rule_station(&["generate", "--family", "tailed", "--robots", "5", "--out", s(&dir)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let c = rule_station(&["compile", s(&dir.join("task.re")), "--json"]);
    let j = json(&c);
    assert_eq!(j["robots"].as_array().unwrap().len(), 5);
    assert_eq!(j["status"], "ok", "{}", j["reason"]);
    for bad in [["--robots", "0"], ["--robots", "257"], ["--vertices", "15"], ["--len", "65"]] {
        let o = rule_station(&["generate", bad[0], bad[1], "--out", s(&dir)]);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
        assert!(stderr(&o).contains(bad[0]), "{bad:?}: {}", stderr(&o));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn capability_requests_are_allocated_and_reported() {
    let dir = scratch_example("cranes", "alloc");
    let o = rule_station(&["compile", s(&dir.join("task.re")), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["allocation_mode"], "exact");
    let alloc = j["allocation"].as_array().unwrap();
    assert_eq!(alloc.len(), 3, "one entry per pick-up: {alloc:?}");
    let word: Vec<&str> =
        j["word"].as_array().unwrap().iter().map(|w| w.as_str().unwrap()).collect();
    for a in alloc {
        // The entry names the copy's team, at its place in the word.
        let at = word[a["position"].as_u64().unwrap() as usize];
        let team = a["by"][0].as_str().unwrap();
        assert_eq!(at, format!("{}@{team}", a["request"].as_str().unwrap()));
        assert_eq!(a["choice"], "chosen");
        assert_eq!(a["teams"], 2);
    }
    // Every K1 or K2 copy is in exactly its team's plan.
    for r in j["robots"].as_array().unwrap() {
        let name = r["name"].as_str().unwrap();
        for x in r["service_plan"].as_array().unwrap() {
            let x = x.as_str().unwrap();
            assert!(!x.contains('@') || x.ends_with(&format!("@{name}")), "{name} serves {x}");
        }
    }
    // A capability nobody has is bad input, located.
    let m = std::fs::read_to_string(dir.join("mission.toml")).unwrap();
    std::fs::write(
        dir.join("mission.toml"),
        m.replace(
            "pick5 = { at = \"P5\", by = \"crane\" }",
            "pick5 = { at = \"P5\", by = \"drill\" }",
        ),
    )
    .unwrap();
    let o = rule_station(&["compile", s(&dir.join("task.re"))]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("request `pick5` needs a robot that can `drill`, but no robot can"), "{e}");
    assert!(e.contains("mission.toml:") && e.contains('^'), "{e}");
}

#[test]
fn progress_files_are_checked_and_replanned() {
    let dir = scratch_example("cover", "progress");
    let task = dir.join("task.re");
    let write = |text: &str| {
        let p = dir.join("p.json");
        std::fs::write(&p, text).unwrap();
        p
    };
    let run =
        |p: &std::path::Path| rule_station(&["compile", s(&task), "--progress", s(p), "--json"]);
    // Nothing lost: the rest of the plan from where the cars stand.
    let p = write(r#"{"served": ["H1@C1+C2+C3+C4+C5", "L1"], "at": {"C1": "P1"}}"#);
    let o = run(&p);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["replan"]["served"], serde_json::json!(["H1@C1+C2+C3+C4+C5", "L1"]));
    assert_eq!(j["replan"]["at"]["C1"], "P1");
    assert_eq!(j["robots"][0]["ms_plan"][0], "P1", "C1 starts where it stands");
    let word: Vec<&str> =
        j["word"].as_array().unwrap().iter().map(|w| w.as_str().unwrap()).collect();
    assert!(!word.contains(&"L1") && !word.iter().any(|w| w.starts_with("H1")), "{word:?}");
    // Bad input, each named (exit 2).
    for (text, says) in [
        (r#"{"served": ["H1"]}"#, "`H1` is served by any 5 robot(s) that can `lift`"),
        (r#"{"served": ["L9"]}"#, "unknown request `L9`"),
        (
            r#"{"served": ["L1", "L1"]}"#,
            "the served word leaves the task at `L1` (service 1 of the word)",
        ),
        (r#"{"lost": ["C9"]}"#, "unknown robot `C9`"),
        (r#"{"at": {"C1": "Q"}}"#, "robot `C1` is at unknown vertex `Q`"),
        (r#"{"lost": ["C1", "C2", "C3", "C4", "C5"]}"#, "every robot is lost"),
        (r#"{"served": [}"#, "invalid progress"),
        (r#"{"servd": []}"#, "unknown field `servd`"),
    ] {
        let o = run(&write(text));
        assert_eq!(o.status.code(), Some(2), "{text}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{text}: {}", stderr(&o));
    }
}

#[test]
fn local_automata_built_on_demand_are_reported_as_built_and_drawn_whole() {
    // The paper's task on demand: each robot's A_i and A_i^E are the states
    // the search built (marked so), and --dot draws the whole automata,
    // as the explicit construction builds them.
    let dir = scratch_example("rule_city", "built");
    let task = dir.join("task.re");
    let run = |construction: &str, dot: &str| {
        let o = rule_station(&[
            "compile",
            s(&task),
            "--construction",
            construction,
            "--json",
            "--dot",
            s(&dir.join(dot)),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        json(&o)
    };
    let lazy = run("on-demand", "dot-lazy");
    let eager = run("explicit", "dot-eager");
    for (l, e) in lazy["robots"].as_array().unwrap().iter().zip(eager["robots"].as_array().unwrap())
    {
        assert_eq!(l["built_on_demand"], true, "{l}");
        assert_eq!(e["built_on_demand"], false, "{e}");
        let name = l["name"].as_str().unwrap();
        for file in [format!("A_{name}.dot"), format!("AE_{name}.dot")] {
            let a = std::fs::read_to_string(dir.join("dot-lazy").join(&file)).unwrap();
            let b = std::fs::read_to_string(dir.join("dot-eager").join(&file)).unwrap();
            assert_eq!(a, b, "{file}: the whole minimal automaton either way");
        }
    }
    let o = rule_station(&["compile", s(&task), "--construction", "on-demand"]);
    let summary = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        summary.lines().any(|l| l.contains("A^E_C1") && l.trim_end().ends_with("built")),
        "{summary}"
    );
}
