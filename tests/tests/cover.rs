//! Property tests of teams that cover for each other, on random small
//! missions, against brute force: allocation (requests that any `count`
//! robots with a capability may serve) and replanning (what is left after
//! part of a run, for the robots that are left).
//!
//! - Completeness against every assignment: for each way of fixing one
//!   team per capability request (a mission of fixed owners, synthesized
//!   as the paper's missions are), when one of them has plans, the
//!   allocating synthesis has plans too; when it says "no solution exists",
//!   none of them has plans.
//! - Completeness against brute force over the copies: a set of
//!   implementable plans over robots' copies (words of length <= 4) whose
//!   every interleaving the task accepts means the synthesis has plans.
//! - Theorem 1 on the copies: every interleaving of the plans, read back
//!   as declared requests (a copy `pick@C2` is the request `pick`), is
//!   accepted by the task's own Thompson NFA over the declared requests,
//!   every plan is a trajectory of its robot, and every shared copy is
//!   served only by its whole team (its owners are exactly the team).
//! - The objective: with `--objective makespan`, the chosen plans are no
//!   worse than the first plans found (the paper's arbitrary choice).
//! - Replanning after a random prefix of the plans' word, with the robots
//!   where they served last and perhaps one robot lost: the served prefix
//!   followed by any interleaving of the new plans is a word of the task
//!   (by its Thompson NFA over the declared requests); lost robots serve
//!   nothing; every wait-and-leave occurrence continues after those
//!   served. With nobody lost, the rest of the old plans is a witness, so
//!   a plan must be found. "Can no longer be done" is confirmed by a
//!   subset search of the NFA after the prefix over the requests a
//!   survivor can still serve.

use std::path::Path;

use proptest::prelude::*;
use rule_station::automata::Symbol;
use rule_station::mission::Mission;
use rule_station::synthesis::allocation::allocation;
use rule_station::synthesis::motion::MsEntry;
use rule_station::synthesis::replan::{Progress, replan};
use rule_station::synthesis::{Config, Objective, Status, synthesize};
use rule_station::task::Task;
use rule_tests::{F, assert_ms_plan, interleavings, team_can_serve, words};
use shared_proto::table::Action;

mod common;

use common::{NAMES, Oracle};

/// A task: its text, and the formula when it is one (`None`: a regular
/// expression).
fn regex_text() -> BoxedStrategy<(String, Option<F>)> {
    common::regex_text(8, false).prop_map(|t| (t, None)).boxed()
}

fn formula_text() -> BoxedStrategy<(String, Option<F>)> {
    common::formula().prop_map(|f| (f.text(&NAMES), Some(f))).boxed()
}

#[derive(Debug, Clone)]
struct Spec {
    vertices: usize,
    edges: Vec<bool>,
    locations: Vec<usize>,
    robots: usize,
    /// Per request: `None` for fixed owners (the bit set of `fixed`), or
    /// the team size of a capability request.
    count: Vec<Option<usize>>,
    fixed: Vec<u8>,
    /// Per robot, whether it has the capability.
    can: Vec<bool>,
    starts: Vec<usize>,
    task: String,
    formula: Option<F>,
}

impl Spec {
    fn logic(&self) -> rule_station::task::Logic {
        common::logic(self.formula.as_ref())
    }

    fn task(&self, mission: &Mission) -> Task {
        Task::for_mission_as(Path::new("random"), self.task.clone(), mission, self.logic())
            .unwrap_or_else(|e| panic!("{e}\n{}", self.task))
    }
}

fn spec() -> impl Strategy<Value = Spec> {
    spec_with(regex_text())
}

fn spec_with(tasks: BoxedStrategy<(String, Option<F>)>) -> impl Strategy<Value = Spec> {
    (2usize..=4, 2usize..=3).prop_flat_map(move |(n, robots)| {
        (
            proptest::collection::vec(prop::bool::weighted(0.5), n * n),
            proptest::collection::vec(0..n, 3),
            proptest::collection::vec(prop::option::weighted(0.6, 1usize..=2), 3),
            proptest::collection::vec(1u8..(1 << robots), 3),
            proptest::collection::vec(prop::bool::weighted(0.7), robots),
            proptest::collection::vec(0..n, robots),
            tasks.clone(),
        )
            .prop_map(
                move |(edges, locations, count, fixed, mut can, starts, (task, formula))| {
                    // Enough capable robots for every team size asked.
                    let need = count.iter().flatten().copied().max().unwrap_or(0);
                    for c in can.iter_mut().take(need) {
                        *c = true;
                    }
                    Spec {
                        vertices: n,
                        edges,
                        locations,
                        robots,
                        count,
                        fixed,
                        can,
                        starts,
                        task,
                        formula,
                    }
                },
            )
    })
}

/// The mission's text; `assign[r]`, when given, fixes the team of
/// capability request `r` (a bit set of robots) instead.
fn mission_toml(s: &Spec, assign: &[Option<u8>]) -> String {
    let mut t = String::from("[city.vertices]\n");
    for v in 0..s.vertices {
        t.push_str(&format!("V{v} = {{ kind = \"region\" }}\n"));
    }
    let edges: Vec<String> = (0..s.vertices * s.vertices)
        .filter(|&k| s.edges[k] && k / s.vertices != k % s.vertices)
        .map(|k| format!("[\"V{}\", \"V{}\"]", k / s.vertices, k % s.vertices))
        .collect();
    t.push_str(&format!("[city]\nedges = [{}]\n[requests]\n", edges.join(", ")));
    // Who serves each request by name: fixed owners, or the assigned team.
    let mut owners = [0u8; 3];
    for r in 0..3 {
        match (s.count[r], assign.get(r).copied().flatten()) {
            (Some(k), None) => t.push_str(&format!(
                "{} = {{ at = \"V{}\", by = \"x\", count = {k} }}\n",
                NAMES[r], s.locations[r]
            )),
            (Some(_), Some(team)) => {
                owners[r] = team;
                t.push_str(&format!("{} = \"V{}\"\n", NAMES[r], s.locations[r]));
            }
            (None, _) => {
                owners[r] = s.fixed[r];
                t.push_str(&format!("{} = \"V{}\"\n", NAMES[r], s.locations[r]));
            }
        }
    }
    for i in 0..s.robots {
        let serves: Vec<String> = (0..3)
            .filter(|&r| owners[r] & (1 << i) != 0)
            .map(|r| format!("\"{}\"", NAMES[r]))
            .collect();
        t.push_str(&format!(
            "[[robot]]\nname = \"C{i}\"\nstart = \"V{}\"\nserves = [{}]\n",
            s.starts[i],
            serves.join(", ")
        ));
        if s.can[i] {
            t.push_str("can = [\"x\"]\n");
        }
    }
    t
}

/// Every assignment of one team (a bit set of capable robots of the right
/// size) to each capability request.
fn assignments(s: &Spec) -> Vec<Vec<Option<u8>>> {
    let capable: u8 = (0..s.robots).filter(|&i| s.can[i]).map(|i| 1 << i).sum();
    let mut all = vec![vec![]];
    for r in 0..3 {
        let teams: Vec<Option<u8>> = match s.count[r] {
            None => vec![None],
            Some(k) => (1u8..(1 << s.robots))
                .filter(|t| t & !capable == 0 && t.count_ones() as usize == k)
                .map(Some)
                .collect(),
        };
        all = all
            .into_iter()
            .flat_map(|a: Vec<Option<u8>>| {
                teams.iter().map(move |t| {
                    let mut b = a.clone();
                    b.push(*t);
                    b
                })
            })
            .collect();
    }
    all
}

fn config() -> Config {
    Config { search_depth: 8, ..Config::default() }
}

/// The declared request of each symbol of `mission`'s alphabet, as a
/// symbol of the declared requests.
fn declared(mission: &Mission, w: &[Symbol]) -> Vec<Symbol> {
    w.iter().map(|&s| mission.requests.origin(s)).collect()
}

/// Plans over the copies, by brute force over words of length <= 4: a
/// word of copies whose declared requests the task accepts, that the team
/// can serve, and whose every interleaving the task accepts.
fn brute_force_solution(mission: &Mission, nfa: &Oracle) -> Option<Vec<Symbol>> {
    let all = words(mission.alphabet.len(), 4);
    all.into_iter().find(|w| {
        if !nfa.accepts(&declared(mission, w)) {
            return false;
        }
        let plans: Vec<Vec<Symbol>> = mission
            .distribution
            .parts()
            .iter()
            .map(|p| w.iter().copied().filter(|&s| p.contains(s)).collect())
            .collect();
        team_can_serve(mission, w)
            && interleavings(mission, &plans).iter().all(|u| nfa.accepts(&declared(mission, u)))
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(rule_tests::cases(300)))]

    #[test]
    fn allocation_agrees_with_every_assignment_and_brute_force(spec in spec()) {
        allocation_agrees(&spec)?;
    }

    #[test]
    fn allocation_agrees_with_every_assignment_and_brute_force_for_formulas(spec in spec_with(formula_text())) {
        allocation_agrees(&spec)?;
    }
}

fn allocation_agrees(spec: &Spec) -> Result<(), TestCaseError> {
    let toml = mission_toml(spec, &[]);
    let mission = Mission::parse(Path::new("alloc.toml"), toml.clone())
        .unwrap_or_else(|e| panic!("{e}\n{toml}"));
    let task = spec.task(&mission);
    let s = synthesize(&mission, &task, &config()).unwrap();
    let nfa = Oracle::new(&spec.task, spec.formula.as_ref(), &mission.requests.names);

    // Every assignment of fixed teams, as a mission of its own.
    let mut fixed_ok = None;
    for assign in assignments(spec) {
        let t = mission_toml(spec, &assign);
        let m = Mission::parse(Path::new("fixed.toml"), t.clone()).unwrap();
        let task = spec.task(&m);
        let f = synthesize(&m, &task, &config()).unwrap();
        if f.status == Status::Ok {
            fixed_ok = Some(t);
            break;
        }
    }
    if let Some(t) = &fixed_ok {
        prop_assert_eq!(
            s.status,
            Status::Ok,
            "{:?} ({:?}) though a fixed assignment has plans for {}\n{}\nthe assignment:\n{}",
            s.status,
            s.reason,
            spec.task,
            toml,
            t
        );
    }
    match s.status {
        Status::Ok => {
            for (i, p) in s.robots.iter().enumerate() {
                assert_ms_plan(&mission, i, &p.ms_plan);
            }
            let plans: Vec<Vec<Symbol>> = s.robots.iter().map(|p| p.service_plan.clone()).collect();
            let team = interleavings(&mission, &plans);
            prop_assert!(!team.is_empty(), "deadlock for {}\n{}", spec.task, toml);
            for w in &team {
                prop_assert!(
                    nfa.accepts(&declared(&mission, w)),
                    "team word {} rejected by {}\n{}",
                    mission.alphabet.format_word(w),
                    spec.task,
                    toml
                );
            }
            // Each occurrence of a copy is served by its whole team,
            // and the report names exactly that team.
            let word = s.word.clone().unwrap();
            let alloc = allocation(&mission, &word, None);
            for a in &alloc {
                let sym = word[a.position];
                let team: Vec<String> = mission
                    .distribution
                    .owners(sym)
                    .iter()
                    .map(|&i| mission.robots[i].name.clone())
                    .collect();
                prop_assert_eq!(&a.by, &team);
                for &i in mission.distribution.owners(sym) {
                    prop_assert!(
                        plans[i].contains(&sym),
                        "{} does not serve {}",
                        i,
                        mission.alphabet.name(sym)
                    );
                }
            }
            let copies = word
                .iter()
                .filter(|&&x| mission.requests.by[mission.requests.origin(x).index()].is_some())
                .count();
            prop_assert_eq!(alloc.len(), copies);
            if let (Some(q), Some((b, _))) = (s.quality, &s.baseline) {
                prop_assert!(q.makespan_s <= b.makespan_s + 1e-9);
            }
            prop_assert_eq!(s.objective, Objective::Makespan);
        }
        Status::NoSolutionExists => {
            let found = brute_force_solution(&mission, &nfa);
            prop_assert!(
                found.is_none(),
                "no solution exists ({:?}) but {} works for {}\n{}",
                s.reason,
                mission.alphabet.format_word(found.as_deref().unwrap_or(&[])),
                spec.task,
                toml
            );
        }
        Status::NoSolutionFound => prop_assert!(s.reason.is_some()),
    }
    Ok(())
}

proptest! {
    // Plans first (the assumption): about a third of the random missions
    // have none, so many cases are rejected at large case counts.
    #![proptest_config(ProptestConfig {
        max_global_rejects: 4 * rule_tests::cases(300),
        ..ProptestConfig::with_cases(rule_tests::cases(300))
    })]

    #[test]
    fn replanned_plans_continue_the_served_prefix_inside_the_task(
        spec in spec(),
        cut in 0usize..8,
        lose in prop::option::weighted(0.5, 0usize..3),
    ) {
        replanned_plans_continue(&spec, cut, lose)?;
    }

    #[test]
    fn replanned_plans_continue_the_served_prefix_inside_the_task_for_formulas(
        spec in spec_with(formula_text()),
        cut in 0usize..8,
        lose in prop::option::weighted(0.5, 0usize..3),
    ) {
        replanned_plans_continue(&spec, cut, lose)?;
    }
}

fn replanned_plans_continue(
    spec: &Spec,
    cut: usize,
    lose: Option<usize>,
) -> Result<(), TestCaseError> {
    let toml = mission_toml(spec, &[]);
    let mission = Mission::parse(Path::new("replan.toml"), toml.clone()).unwrap();
    let task = spec.task(&mission);
    let s = synthesize(&mission, &task, &config()).unwrap();
    prop_assume!(s.status == Status::Ok);
    let word = s.word.clone().unwrap();
    let k = cut.min(word.len());
    let served = word[..k].to_vec();
    // Where each robot served last in the prefix (or its start).
    let mut progress = Progress::start(&mission);
    progress.served = served.clone();
    for (i, p) in s.robots.iter().enumerate() {
        let mine = served.iter().filter(|x| mission.distribution.owners(**x).contains(&i)).count();
        let mut done = 0;
        let mut at = None;
        for e in &p.ms_plan {
            match *e {
                MsEntry::Visit(v) if done < mine || at.is_none() => at = Some(v),
                MsEntry::Serve(_) => {
                    done += 1;
                    if done == mine {
                        break;
                    }
                }
                _ => {}
            }
        }
        progress.at[i] = if mine == 0 { None } else { at };
    }
    if let Some(l) = lose.filter(|&l| l < spec.robots) {
        progress.lost[l] = true;
    }
    let nfa = Oracle::new(&spec.task, spec.formula.as_ref(), &mission.requests.names);
    let r = replan(&mission, &task, &progress, &config()).unwrap().unwrap();
    let rs = &r.synthesis;
    if !progress.lost.contains(&true) {
        prop_assert_eq!(
            rs.status,
            Status::Ok,
            "{:?} for {} after {}\n{}",
            rs.reason,
            spec.task,
            mission.alphabet.format_word(&served),
            toml
        );
    }
    match rs.status {
        Status::Ok => {
            let m = &r.residual.as_ref().unwrap().mission;
            for (i, p) in rs.robots.iter().enumerate() {
                assert_ms_plan(m, i, &p.ms_plan);
                if progress.lost[i] {
                    prop_assert!(p.service_plan.is_empty(), "a lost robot serves");
                }
                // Occurrences continue after the served ones.
                let mut nth = vec![0u16; mission.alphabet.len()];
                for step in &p.steps {
                    if let Action::WaitAndLeave { request, occurrence, .. } = step.action {
                        let x = usize::from(request);
                        let before = served.iter().filter(|y| y.index() == x).count() as u16;
                        prop_assert_eq!(occurrence, before + nth[x]);
                        nth[x] += 1;
                    }
                }
            }
            let plans: Vec<Vec<Symbol>> =
                rs.robots.iter().map(|p| p.service_plan.clone()).collect();
            let team = interleavings(&mission, &plans);
            prop_assert!(!team.is_empty());
            for u in &team {
                let mut whole = served.clone();
                whole.extend_from_slice(u);
                prop_assert!(
                    nfa.accepts(&declared(&mission, &whole)),
                    "{} then {} is not in {}\n{}",
                    mission.alphabet.format_word(&served),
                    mission.alphabet.format_word(u),
                    spec.task,
                    toml
                );
            }
        }
        Status::NoSolutionExists if r.residual.is_none() => {
            // Nothing a survivor can serve finishes the task.
            let allowed: Vec<Symbol> = mission
                .requests
                .names
                .symbols()
                .filter(|&d| {
                    mission.requests.copies[d.index()]
                        .iter()
                        .any(|&c| mission.distribution.owners(c).iter().all(|&i| !progress.lost[i]))
                })
                .collect();
            prop_assert!(
                !nfa.continues(&declared(&mission, &served), &allowed),
                "said impossible ({:?}) for {} after {}\n{}",
                rs.reason,
                spec.task,
                mission.alphabet.format_word(&served),
                toml
            );
            prop_assert!(rs.reason.as_deref().is_some_and(|r| r.contains("can no longer be done")));
        }
        _ => prop_assert!(rs.reason.is_some()),
    }
    Ok(())
}
