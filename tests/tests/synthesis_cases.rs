//! The synthesis on chosen cases: each method, and each kind of "no plan"
//! with the reason the user gets.

use std::path::Path;

use rule_station::mission::Mission;
use rule_station::synthesis::{Config, Construction, Method, Status, Synthesis, synthesize};
use rule_station::task::Task;
use rule_tests::{example, interleavings, judged, nfa_accepts};

fn run(mission_src: &str, task: &str) -> (Mission, Synthesis) {
    let mission = Mission::parse(Path::new("m.toml"), mission_src.to_owned()).unwrap();
    let task = Task::parse(Path::new("t.re"), task.to_owned(), &mission.alphabet).unwrap();
    let s = synthesize(&mission, &task, &Config::default()).unwrap();
    (mission, s)
}

fn paper_mission() -> String {
    std::fs::read_to_string(example("rule_city/mission.toml")).unwrap()
}

/// The paper's city with C2 forbidden to enter R6l, the only way to P3.
fn paper_mission_c2_avoids_r6l() -> String {
    paper_mission().replace("start = \"R1l\"\n", "start = \"R1l\"\navoid = [\"R6l\"]\n")
}

fn services(m: &Mission, s: &Synthesis) -> Vec<String> {
    s.robots.iter().map(|p| m.alphabet.format_word(&p.service_plan)).collect()
}

#[test]
fn trace_closed_task_uses_the_direct_construction() {
    let (m, s) = run(&paper_mission(), "H1 (L1 & L2) H2 (L1 & L3)");
    assert_eq!(s.status, Status::Ok);
    assert_eq!(s.trace_closed, Some(true));
    assert_eq!(s.method, Some(Method::TraceClosed));
    assert_eq!(services(&m, &s), ["H1 L1 H2 L1", "H1 L2 H2 L3"]);
}

/// L(A) = {ab, ba, abb, aab} with a and b owned by different robots: A_G is
/// empty (every good word's projections are also projections of bad
/// words), but the trace class {ab, ba} is inside L(A).
const TWO_ROBOTS_ONE_PLACE: &str = r#"
[city.vertices]
V0 = { kind = "region" }
[requests]
a = "V0"
b = "V0"
[[robot]]
name = "A"
start = "V0"
serves = ["a"]
[[robot]]
name = "B"
start = "V0"
serves = ["b"]
"#;

#[test]
fn exact_search_finds_what_ag_misses() {
    let (m, s) = run(TWO_ROBOTS_ONE_PLACE, "a b + b a + a b b + a a b");
    assert_eq!(s.status, Status::Ok, "{:?}", s.reason);
    assert_eq!(s.trace_closed, Some(false));
    assert_eq!(s.automata.ag.as_ref().map(|d| d.is_empty()), Some(true), "A_G is empty");
    assert_eq!(s.method, Some(Method::ExactSearch));
    assert_eq!(m.alphabet.format_word(s.word.as_ref().unwrap()), "a b");
    assert_eq!(services(&m, &s), ["a", "b"]);
    let report = s.search.unwrap();
    assert!(!report.bounded);
    let plans: Vec<_> = s.robots.iter().map(|p| p.service_plan.clone()).collect();
    let t =
        Task::parse(Path::new("t.re"), "a b + b a + a b b + a a b".into(), &m.alphabet).unwrap();
    assert!(interleavings(&m, &plans).iter().all(|w| nfa_accepts(&m, &t, w)));
}

#[test]
fn exact_search_reports_its_bound() {
    // Not trace-closed and never implementable as a trace: a must come
    // before b, but nothing orders the two robots. One word per trace is
    // enough, so the search exhausts the traces: no solution exists.
    let (_, s) = run(TWO_ROBOTS_ONE_PLACE, "a b (a b)*");
    assert_eq!(s.status, Status::NoSolutionExists);
    let reason = s.reason.unwrap();
    assert!(reason.contains("the task is not trace-closed (a b accepted, b a not)"), "{reason}");
    assert!(reason.contains("all 1 words were checked"), "{reason}");
    assert!(!s.search.unwrap().bounded);
    // A solution of length 2 beyond a search depth of 1: bounded, not found.
    let shallow = Config { search_depth: 1, ..Config::default() };
    let (_, s) = run_with(TWO_ROBOTS_ONE_PLACE, "a b + b a + a b b + a a b", shallow);
    assert_eq!(s.status, Status::NoSolutionFound);
    let reason = s.reason.unwrap();
    assert!(reason.contains("bounded") && reason.contains("--search-depth"), "{reason}");
    assert!(s.search.unwrap().bounded);
}

#[test]
fn unreachable_lot_is_named() {
    let (_, s) = run(&paper_mission_c2_avoids_r6l(), "L3");
    assert_eq!(s.status, Status::NoSolutionExists);
    let reason = s.reason.unwrap();
    assert!(reason.contains("robot C2 cannot reach P3 (lot of L3) from R1l"), "{reason}");
}

#[test]
fn untraceable_task_without_implementable_part() {
    let (_, s) = run(&paper_mission_c2_avoids_r6l(), "L4L5 + H1(L1L2 + L2L1)H2(L1L3 + L3L1)");
    assert_ne!(s.status, Status::Ok);
    let reason = s.reason.unwrap();
    assert!(
        reason.contains(
            "the task is not trace-closed (L4 L5 accepted, L5 L4 not) and no trace-closed part of it is implementable"
        ),
        "{reason}"
    );
    // The language left to search is finite and was exhausted.
    assert_eq!(s.status, Status::NoSolutionExists);
}

/// A line V0 -> V1 -> V2; H is shared by A and B and occurs at V2; L at V1.
const LINE: &str = r#"
[city.vertices]
V0 = { kind = "region" }
V1 = { kind = "region" }
V2 = { kind = "region" }
[city]
edges = [["V0", "V1"], ["V1", "V2"]]
[requests]
L = "V1"
M = "V0"
H = "V2"
[[robot]]
name = "A"
start = "V0"
serves = ["L", "M", "H"]
[[robot]]
name = "B"
start = "V0"
serves = ["H"]
"#;

#[test]
fn shared_request_one_owner_never_serves() {
    // A must serve M (at V0) after L (at V1): impossible on the line, so A's
    // implementable part is {L} and never serves H, which B needs.
    let (_, s) = run(LINE, "L (M H + ())");
    assert_eq!(s.status, Status::Ok, "L alone is a plan: {:?}", s.reason);
    let (_, s) = run(LINE, "L M H");
    assert_eq!(s.status, Status::NoSolutionExists);
    let reason = s.reason.unwrap();
    assert!(
        reason.contains("robot A cannot reach V0 (region of M) from V1 after serving L"),
        "{reason}"
    );
    // N occurs on an island that B cannot reach, and A cannot serve H
    // before L: A can only do M, B only H, and they disagree on H.
    let island = LINE
        .replace("H = \"V2\"", "H = \"V2\"\nN = \"V3\"")
        .replace(
            "V2 = { kind = \"region\" }",
            "V2 = { kind = \"region\" }\nV3 = { kind = \"region\" }",
        )
        .replace("serves = [\"H\"]", "serves = [\"N\", \"H\"]");
    let (_, s) = run(&island, "M N + H L");
    assert_eq!(s.status, Status::NoSolutionExists);
    let reason = s.reason.unwrap();
    assert!(
        reason.contains("request H is shared by A and B but A's part of the task never serves it"),
        "{reason}"
    );
}

#[test]
fn shared_request_out_of_reach_of_one_owner() {
    let line = LINE.replace(
        "name = \"B\"\nstart = \"V0\"\nserves = [\"H\"]",
        "name = \"B\"\nstart = \"V0\"\nserves = [\"H\"]\navoid = [\"V1\"]",
    );
    let (_, s) = run(&line, "H + L");
    // B cannot reach V2, so only L is possible.
    assert_eq!(s.status, Status::Ok);
    let (_, s) = run(&line, "H");
    assert_eq!(s.status, Status::NoSolutionExists);
    assert!(s.reason.unwrap().contains("robot B cannot reach V2 (region of H) from V0"));
}

fn run_with(mission_src: &str, task: &str, config: Config) -> (Mission, Synthesis) {
    let mission = Mission::parse(Path::new("m.toml"), mission_src.to_owned()).unwrap();
    let task = Task::parse(Path::new("t.re"), task.to_owned(), &mission.alphabet).unwrap();
    let s = synthesize(&mission, &task, &config).unwrap();
    (mission, s)
}

#[test]
fn the_objective_picks_the_faster_plan() {
    use rule_station::synthesis::Objective;
    // C1 starts at R2l, near P4 (L4) and farther from P1 (L1).
    let task = "L1 + L4";
    let any = Config { objective: Objective::Any, ..Config::default() };
    let (m, s) = run_with(&paper_mission(), task, any);
    assert_eq!(m.alphabet.format_word(s.word.as_ref().unwrap()), "L1", "the first word found");
    assert!(s.baseline.is_none());
    let slow = s.quality.unwrap();
    let (m, s) = run_with(&paper_mission(), task, Config::default());
    assert_eq!(m.alphabet.format_word(s.word.as_ref().unwrap()), "L4");
    let fast = s.quality.unwrap();
    assert!(fast.makespan_s < slow.makespan_s, "{fast:?} vs {slow:?}");
    let (q, w) = s.baseline.as_ref().unwrap();
    assert_eq!((m.alphabet.format_word(w), q.makespan_s), ("L1".to_owned(), slow.makespan_s));
    assert_eq!(s.compared, 2);
    // The distance objective agrees here, and every choice is verified.
    let (_, s) = run_with(
        &paper_mission(),
        task,
        Config { objective: Objective::Distance, ..Config::default() },
    );
    assert!(s.quality.unwrap().distance_m <= slow.distance_m);
}

#[test]
fn the_makespan_estimate_counts_waiting() {
    use rule_station::synthesis::estimate;
    let (m, s) = run(&paper_mission(), "L4L5 + H1(L1L2 + L2L1)H2(L1L3 + L3L1)");
    let q = s.quality.unwrap();
    // Both cars wait for each other at H1 and H2: the makespan is at least
    // each car's own driving time plus its four services.
    for p in &s.robots {
        assert!(q.makespan_s >= p.distance / 0.25 + 4.0 * 2.0 - 1e-9);
    }
    let plans: Vec<_> =
        s.robots.iter().map(|p| (p.ms_plan.clone(), p.distance, vec![0u16; 4])).collect();
    let again = estimate(&m, s.word.as_ref().unwrap(), &plans, &Config::default());
    assert_eq!(again, q);
    assert!((q.distance_m - s.robots.iter().map(|p| p.distance).sum::<f64>()).abs() < 1e-9);
}

#[test]
fn independent_parts_are_synthesized_apart() {
    // C1 owns L1 and L4, C2 owns L2 and L3: the two chains share no robot.
    let (m, s) = run(&paper_mission(), "(L1 L4) & (L2 L3)");
    let t = Task::parse(Path::new("t.re"), "(L1 L4) & (L2 L3)".into(), &m.alphabet).unwrap();
    let accepts = |w: &[rule_station::automata::Symbol]| nfa_accepts(&m, &t, w);
    assert_eq!(s.status, Status::Ok, "{:?}", s.reason);
    let texts: Vec<&str> = s.parts().iter().map(|p| p.task.as_str()).collect();
    assert_eq!(texts, ["((L1 L4))", "((L2 L3))"]);
    assert!(s.parts().iter().all(|p| p.global.is_some()));
    assert_eq!(services(&m, &s), ["L1 L4", "L2 L3"]);
    let w = |t: &str| t.split(' ').map(|n| m.alphabet.lookup(n).unwrap()).collect::<Vec<_>>();
    assert!(accepts(&w("L2 L1 L4 L3")));
    assert!(accepts(s.word.as_ref().unwrap()));
    assert!(!accepts(&w("L4 L1 L2 L3")));
    assert!(!accepts(&w("L1 L4 L2")));
    assert!(!accepts(&w("L1 L4 L2 L3 L5")));
    // The tables carry the whole task's plan hash, and the team's words
    // are the task's.
    for (i, p) in s.robots.iter().enumerate() {
        let t = shared_proto::table::StrategyTable::from_bytes(&p.table).unwrap();
        t.check_owner(s.plan_hash, i as u8).unwrap();
    }
    let plans: Vec<_> = s.robots.iter().map(|p| p.service_plan.clone()).collect();
    let team = interleavings(&m, &plans);
    assert_eq!(team.len(), 6);
    assert!(team.iter().all(|w| accepts(w)));
    // A shared request joins the parts: no decomposition.
    let (_, s) = run(&paper_mission(), "(L1 H1) & (L2 H1)");
    assert!(s.parts().is_empty());
}

#[test]
fn thirty_two_robots_tied_by_shared_requests_are_synthesized_on_the_fly() {
    use rule_station::generate::{Family, grid_for, mission};
    // 32 robots in a 1,105-vertex city, each serving its own request, then
    // all of them together a shared one, twice: A has 2^32 states per layer.
    let g = mission(Family::Joined, 32, 2, grid_for(1000), 7);
    let m = Mission::parse(std::path::Path::new("joined.toml"), g.mission.clone()).unwrap();
    let t = Task::parse(std::path::Path::new("joined.re"), g.task.clone(), &m.alphabet).unwrap();
    let s = synthesize(&m, &t, &Config::default()).unwrap();
    assert_eq!(s.status, Status::Ok, "{:?}", s.reason);
    assert_eq!(s.method, Some(Method::TraceClosed));
    assert!(s.automata.global.is_none(), "A was built");
    let word = s.word.clone().unwrap();
    assert_eq!(word.len(), 32 * 2 + 2);
    assert!(rule_station::deployment::verdict::TaskTrack::accepts(&t.ast, &word));
    // The team carries it out in the simulator.
    let spec = rule_station::simulation::world_spec(&m, &s);
    let report = sim_hal::simulate(&spec, &sim_hal::SimConfig::default()).unwrap();
    assert_eq!(
        judged(&m, &t, &s, &report).verdict,
        rule_station::simulation::Verdict::Satisfied,
        "{:?}",
        report.outcome
    );
}

#[test]
fn the_objective_also_chooses_on_demand() {
    use rule_station::generate::{Family, grid_for, mission};
    use rule_station::synthesis::Objective;
    // Sixteen robots, robot 0 with a choice of two requests at different
    // lots, then a meeting of all: trace-closed by its expression, and
    // wide enough to be synthesized on demand.
    let g = mission(Family::Joined, 16, 2, grid_for(300), 11);
    let m = Mission::parse(Path::new("joined.toml"), g.mission.clone()).unwrap();
    let rest: Vec<String> = (1..16).map(|i| format!("r{i}_0")).collect();
    let text = format!("((r0_0 | r0_1) & {}) H0", rest.join(" & "));
    let t = Task::parse(Path::new("choice.re"), text, &m.alphabet).unwrap();
    let run = |objective| {
        let s = synthesize(&m, &t, &Config { objective, ..Config::default() }).unwrap();
        assert_eq!(s.status, Status::Ok, "{:?}", s.reason);
        assert!(s.automata.global.is_none(), "not on demand");
        s
    };
    let any = run(Objective::Any);
    let best = run(Objective::Makespan);
    assert_eq!(any.compared, 1);
    assert!(best.compared >= 2, "{}", best.compared);
    let (qa, qb) = (any.quality.unwrap(), best.quality.unwrap());
    // Lexicographic: makespan first, distance breaking ties.
    assert!(
        (qb.makespan_s, qb.distance_m) <= (qa.makespan_s, qa.distance_m),
        "{qb:?} worse than {qa:?}"
    );
    if qb != qa {
        assert_eq!(best.baseline.as_ref().map(|b| b.0), Some(qa));
    }
}

/// The team's words (the shuffle of the service plans, shared requests
/// together) are all in the task's language, decided on DFAs.
fn team_inside_task(m: &Mission, t: &Task, s: &Synthesis) -> bool {
    use rule_station::automata::intersection;
    let plans: Vec<Vec<_>> = s.robots.iter().map(|p| p.service_plan.clone()).collect();
    let team = rule_station::synthesis::team_language(m, &plans).unwrap();
    let a = t.min_dfa(&m.alphabet).unwrap();
    !team.is_empty() && intersection(&team, &a.complement()).unwrap().is_empty()
}

#[test]
fn a_wide_choice_is_synthesized_on_demand() {
    use rule_station::generate::{Family, grid_for, mission};
    // `r0_0 r1_0 .. r13_0 + H0 (r0_1 & .. & r13_1)`: not trace-closed (the
    // chain), and wide (the shuffle of 14): built on demand, the chain's
    // words refuted (their traces leave the task), the second
    // alternative's accepted.
    let g = mission(Family::Untraceable, 14, 2, grid_for(100), 3);
    let m = Mission::parse(Path::new("u.toml"), g.mission.clone()).unwrap();
    let t = Task::parse(Path::new("u.re"), g.task.clone(), &m.alphabet).unwrap();
    let s = synthesize(&m, &t, &Config::default()).unwrap();
    assert_eq!(s.status, Status::Ok, "{:?}", s.reason);
    assert_eq!(s.method, Some(Method::ExactSearch));
    assert!(s.automata.global.is_none(), "not built on demand");
    assert_eq!(s.word.as_ref().unwrap()[0], m.alphabet.lookup("H0").unwrap());
    // Every table carries the whole task's hash.
    let hash = rule_station::synthesis::strategy::plan_hash(&m.source, &t.source);
    assert_eq!(s.plan_hash, hash);
    for p in &s.robots {
        let table = shared_proto::table::StrategyTable::from_bytes(&p.table).unwrap();
        table.check_owner(hash, table.header().robot).unwrap();
    }
    // Theorem 1 against the whole task's DFA (2^14 states: buildable here).
    assert!(team_inside_task(&m, &t, &s));
    let word = s.word.clone().unwrap();
    assert!(nfa_accepts(&m, &t, &word));
    let report = sim_hal::simulate(
        &rule_station::simulation::world_spec(&m, &s),
        &sim_hal::SimConfig::default(),
    )
    .unwrap();
    assert_eq!(
        judged(&m, &t, &s, &report).verdict,
        rule_station::simulation::Verdict::Satisfied,
        "{:?}",
        report.outcome
    );
    // With 32 robots the task's DFA is out of reach; the search built on
    // demand is not.
    let g = mission(Family::Untraceable, 32, 2, grid_for(300), 3);
    let m = Mission::parse(Path::new("u.toml"), g.mission.clone()).unwrap();
    let t = Task::parse(Path::new("u.re"), g.task.clone(), &m.alphabet).unwrap();
    let s = synthesize(&m, &t, &Config::default()).unwrap();
    assert_eq!(s.status, Status::Ok, "{:?}", s.reason);
    assert!(s.search.unwrap().states < 1000, "{:?}", s.search);
    assert!(rule_station::deployment::verdict::TaskTrack::accepts(
        &t.ast,
        s.word.as_ref().unwrap()
    ));
}

#[test]
fn a_task_its_expression_cannot_prove_trace_closed_is_judged_exactly() {
    use rule_station::generate::{Family, grid_for, mission};
    let g = mission(Family::Joined, 15, 1, grid_for(100), 5);
    let m = Mission::parse(Path::new("j.toml"), g.mission.clone()).unwrap();
    let wide: Vec<String> = (3..15).map(|i| format!("r{i}_0")).collect();
    let wide = wide.join(" & ");
    // `r0_0 r1_0 H0 S + r1_0 r0_0 H0 S` is `(r0_0 & r1_0) H0 S` (H0 is
    // everyone's): trace-closed, but its expression does not prove it, and
    // neither alternative is trace-closed: each word's whole trace is
    // checked against the task.
    let text = format!("r0_0 r1_0 H0 ({wide}) + r1_0 r0_0 H0 ({wide})");
    let t = Task::parse(Path::new("j.re"), text, &m.alphabet).unwrap();
    let s = synthesize(&m, &t, &Config::default()).unwrap();
    assert_eq!(s.status, Status::Ok, "{:?}", s.reason);
    assert!(team_inside_task(&m, &t, &s));
    // `r0_0 r1_0 ..` has `r1_0 r0_0 ..` in its trace, which the task does
    // not accept: no plan exists, and the reason shows the member the task
    // rejects. The paper's steps literally agree.
    let text = format!("r0_0 r1_0 H0 ({wide}) + r1_0 r2_0 H0 ({wide})");
    let t = Task::parse(Path::new("j.re"), text, &m.alphabet).unwrap();
    let s = synthesize(&m, &t, &Config::default()).unwrap();
    assert_eq!(s.status, Status::NoSolutionExists, "{:?}", s.reason);
    let why = s.reason.unwrap();
    assert!(
        why.contains("the task rejects r1_0 r0_0") || why.contains("the task rejects r2_0 r1_0"),
        "{why}"
    );
    let explicit = Config { construction: Construction::Explicit, ..Config::default() };
    let e = synthesize(&m, &t, &explicit).unwrap();
    assert_ne!(e.status, Status::Ok, "{:?}", e.word);
}

/// The issue's shapes that no special route recognized: built on demand,
/// a few states each, and (where the task's DFA is small enough to build)
/// judged by it, independently of the pipeline.
#[test]
fn every_task_shape_is_synthesized_on_demand_in_few_states() {
    use rule_station::generate::{Family, grid_for, mission};
    for (family, robots) in [
        (Family::Tailed, 10),
        (Family::Looped, 10),
        (Family::Untraceable, 10),
        (Family::Mixed, 10),
        (Family::Tailed, 32),
        (Family::Mixed, 32),
        (Family::Looped, 32),
        (Family::Untraceable, 32),
        (Family::Joined, 32),
    ] {
        let g = mission(family, robots, 2, grid_for(145), 7);
        let m = Mission::parse(Path::new("g.toml"), g.mission.clone()).unwrap();
        let t = Task::parse(Path::new("g.re"), g.task.clone(), &m.alphabet).unwrap();
        // The first plans found (the objective's second search is capped
        // separately).
        let config = Config {
            construction: Construction::OnDemand,
            objective: rule_station::synthesis::Objective::Any,
            ..Config::default()
        };
        let s = synthesize(&m, &t, &config).unwrap();
        let name = family.name();
        assert_eq!(s.status, Status::Ok, "{name} {robots}: {:?}", s.reason);
        assert!(s.automata.global.is_none(), "{name}: not on demand");
        assert!(matches!(s.provenance, rule_station::synthesis::Provenance::OnDemand));
        let search = s.search.unwrap();
        // Linear in the team, not exponential: the search walks each
        // shuffle in as many steps as it has requests.
        assert!(search.states < 20 * robots, "{name} {robots}: {search:?}");
        let word = s.word.clone().unwrap();
        let h0 = m.alphabet.lookup("H0").unwrap();
        match family {
            Family::Looped => assert_eq!(word, vec![h0], "{name}: the one-meeting plan"),
            Family::Tailed => assert_eq!(word.last(), Some(&h0), "{name}: {word:?}"),
            _ => {}
        }
        if robots <= 10 {
            assert!(team_inside_task(&m, &t, &s), "{name} {robots}: Theorem 1 on the DFA");
        }
    }
}

/// A task that orders the requests of two robots that share nothing can
/// never be distributed: said with certainty at once, with the order the
/// task rejects.
#[test]
fn an_order_between_independent_robots_is_refused_with_certainty() {
    use rule_station::generate::{Family, grid_for, mission};
    let g = mission(Family::Chains, 2, 1, grid_for(27), 3);
    let m = Mission::parse(Path::new("c.toml"), g.mission.clone()).unwrap();
    let t = Task::parse(Path::new("c.re"), "r0_0 r1_0".into(), &m.alphabet).unwrap();
    for construction in [Construction::OnDemand, Construction::Explicit] {
        let s = synthesize(&m, &t, &Config { construction, ..Config::default() }).unwrap();
        assert_eq!(s.status, Status::NoSolutionExists, "{construction:?}: {:?}", s.reason);
    }
    let s =
        synthesize(&m, &t, &Config { construction: Construction::OnDemand, ..Config::default() })
            .unwrap();
    let why = s.reason.unwrap();
    assert!(why.contains("the task rejects r1_0 r0_0"), "{why}");
}

/// A_G is sound but not complete: `a` alone is a plan of `a b a + a + c`
/// (C0 serves a, the others nothing), but its local word `a` also combines
/// with words outside the task (`a b`), so the paper's A_G leaves it out,
/// and its only word, `c`, cannot be met (no roads). The exact search
/// follows A_G when none of A_G's words works out, with either
/// construction. (Found by the Theorem 1 proptest.)
#[test]
fn a_plan_outside_a_g_is_found_by_the_exact_search_that_follows() {
    let mission = "[city.vertices]\nV0 = { kind = \"region\" }\nV1 = { kind = \"region\" }\n\
        [city]\nedges = []\n[requests]\na = [\"V0\", \"V1\"]\nb = \"V0\"\nc = [\"V1\", \"V0\"]\n\
        [[robot]]\nname = \"C0\"\nstart = \"V0\"\nserves = [\"a\", \"c\"]\n\
        [[robot]]\nname = \"C1\"\nstart = \"V1\"\nserves = [\"c\"]\n\
        [[robot]]\nname = \"C2\"\nstart = \"V0\"\nserves = [\"b\", \"c\"]\n";
    let m = Mission::parse(Path::new("m.toml"), mission.to_owned()).unwrap();
    let task = Task::parse(Path::new("t.re"), "((a (b a)) + (a + c))".into(), &m.alphabet).unwrap();
    for construction in [Construction::Explicit, Construction::OnDemand, Construction::Auto] {
        let s = synthesize(&m, &task, &Config { construction, ..Config::default() }).unwrap();
        assert_eq!(s.status, Status::Ok, "{construction:?}: {:?}", s.reason);
        assert_eq!(m.alphabet.format_word(s.word.as_ref().unwrap()), "a");
        assert_eq!(services(&m, &s), ["a", "ε", "ε"]);
    }
}

/// `s` is shared by A and B, who can reach none of each other's places
/// (there are no roads): a word with `s` is implementable for each robot
/// alone but its meeting cannot be arranged; `y` is A's alone.
const UNMEETABLE: &str = r#"
[city.vertices]
V0 = { kind = "region" }
V1 = { kind = "region" }
[requests]
s = ["V0", "V1"]
y = "V0"
[[robot]]
name = "A"
start = "V0"
serves = ["s", "y"]
[[robot]]
name = "B"
start = "V1"
serves = ["s"]
"#;

/// `--candidates` counts the sets of service plans the objective compared,
/// the same on both constructions: a word whose meeting cannot be arranged
/// is no candidate (the explicit search once counted it, and stopped one
/// plan set early). The reasons for no plan are the same words too.
#[test]
fn both_constructions_count_the_same_candidates_and_give_the_same_reasons() {
    let mission = Mission::parse(Path::new("m.toml"), UNMEETABLE.to_owned()).unwrap();
    for (text, plans) in [("s + y", 1), ("s + y + y y", 2), ("s", 0)] {
        let task = Task::parse(Path::new("t.re"), text.to_owned(), &mission.alphabet).unwrap();
        let mut outs = Vec::new();
        for construction in [Construction::Explicit, Construction::OnDemand] {
            let config = Config { construction, candidates: 2, ..Config::default() };
            let s = synthesize(&mission, &task, &config).unwrap();
            assert_eq!(s.compared, plans, "{text}, {construction:?}: {:?}", s.reason);
            if plans == 0 {
                assert_ne!(s.status, Status::Ok);
                let reason = s.reason.clone().unwrap();
                assert!(reason.contains("cannot meet at a common location of s"), "{reason}");
            } else {
                assert_eq!(m_word(&mission, &s), "y", "{text}, {construction:?}");
            }
            outs.push((s.status, s.compared));
        }
        assert_eq!(outs[0], outs[1], "{text}");
    }
}

fn m_word(m: &Mission, s: &Synthesis) -> String {
    m.alphabet.format_word(s.word.as_ref().unwrap())
}
