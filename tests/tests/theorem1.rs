//! Property tests of the synthesis on random small missions.
//!
//! - Theorem 1: whenever plans are returned, every word the team can produce
//!   (all interleavings of the service plans, enumerated by brute force) is
//!   accepted by the task, and there is at least one; every MS plan is a
//!   trajectory of its robot that serves each request where it occurs.
//!   (At 3,000 cases about 70% of the missions get plans: 94% of them by the
//!   trace-closed construction, 4% by the paper's A_G, 2% by the exact search.)
//! - Remark 4 and beyond: whenever a brute-force search over words of
//!   length <= 4 finds a set of implementable plans all of whose
//!   interleavings satisfy the task, the compiler finds plans too (by any
//!   method: trace-closed, A_G or the exact search).
//! - On demand against explicit (the on-demand construction forced on small
//!   tasks, the paper's steps literally beside it): the same status where
//!   neither was bounded, never "no solution exists" where the explicit one
//!   has plans, Theorem 1 on the on-demand plans by brute force, and "no
//!   solution exists" confirmed by brute force.
//! - The same for tasks written as formulas of LTLf: random formulas of
//!   every operator, judged by a brute-force evaluator of the semantics
//!   (`rule_tests::F`) rather than by any automaton of the code under test.

use proptest::prelude::*;
use rule_station::automata::Symbol;
use rule_station::mission::Mission;
use rule_station::synthesis::{Config, Construction, Status, Synthesis, synthesize};
use rule_station::task::Task;
use rule_tests::{F, assert_ms_plan, interleavings, team_can_serve, words};

mod common;

use common::{NAMES, Oracle};

/// A task: its text, and the formula when it is one (`None`: a regular
/// expression).
fn regex_text() -> BoxedStrategy<(String, Option<F>)> {
    common::regex_text(10, true).prop_map(|t| (t, None)).boxed()
}

fn formula_text() -> BoxedStrategy<(String, Option<F>)> {
    common::formula().prop_map(|f| (f.text(&NAMES), Some(f))).boxed()
}

#[derive(Debug, Clone)]
struct Spec {
    vertices: usize,
    edges: Vec<bool>,
    locations: Vec<(usize, Option<usize>)>,
    robots: usize,
    owner: Vec<usize>,
    extra: Vec<u8>,
    starts: Vec<usize>,
    avoid: Vec<Option<usize>>,
    task: String,
    formula: Option<F>,
}

impl Spec {
    fn logic(&self) -> rule_station::task::Logic {
        common::logic(self.formula.as_ref())
    }

    fn parse(&self, mission: &Mission) -> Task {
        Task::parse_as(
            std::path::Path::new("random"),
            self.task.clone(),
            &mission.alphabet,
            self.logic(),
        )
        .unwrap_or_else(|e| panic!("{e}\n{}", self.task))
    }

    /// The oracle: the regular expression's Thompson NFA, or the
    /// formula's brute-force evaluator.
    fn oracle(&self, mission: &Mission) -> Oracle {
        Oracle::new(&self.task, self.formula.as_ref(), &mission.alphabet)
    }
}

fn spec() -> impl Strategy<Value = Spec> {
    spec_with(regex_text())
}

fn spec_with(tasks: BoxedStrategy<(String, Option<F>)>) -> impl Strategy<Value = Spec> {
    (2usize..=5, 2usize..=3).prop_flat_map(move |(n, robots)| {
        (
            proptest::collection::vec(prop::bool::weighted(0.45), n * n),
            proptest::collection::vec((0..n, prop::option::weighted(0.2, 0..n)), 3),
            proptest::collection::vec(0..robots, 3),
            proptest::collection::vec(any::<u8>(), robots),
            proptest::collection::vec(0..n, robots),
            proptest::collection::vec(prop::option::weighted(0.3, 0..n), robots),
            tasks.clone(),
        )
            .prop_map(
                move |(edges, locations, owner, extra, starts, avoid, (task, formula))| Spec {
                    vertices: n,
                    edges,
                    locations,
                    robots,
                    owner,
                    extra,
                    starts,
                    avoid,
                    task,
                    formula,
                },
            )
    })
}

fn mission_toml(s: &Spec) -> String {
    let mut t = String::from("[city.vertices]\n");
    for v in 0..s.vertices {
        t.push_str(&format!("V{v} = {{ kind = \"region\" }}\n"));
    }
    let edges: Vec<String> = (0..s.vertices * s.vertices)
        .filter(|&k| s.edges[k] && k / s.vertices != k % s.vertices)
        .map(|k| format!("[\"V{}\", \"V{}\"]", k / s.vertices, k % s.vertices))
        .collect();
    t.push_str(&format!("[city]\nedges = [{}]\n[requests]\n", edges.join(", ")));
    for (r, (a, b)) in s.locations.iter().enumerate() {
        match b {
            Some(b) if b != a => t.push_str(&format!("{} = [\"V{a}\", \"V{b}\"]\n", NAMES[r])),
            _ => t.push_str(&format!("{} = \"V{a}\"\n", NAMES[r])),
        }
    }
    for i in 0..s.robots {
        let serves: Vec<String> = (0..3)
            .filter(|&r| s.owner[r] == i || s.extra[i] & (1 << r) != 0)
            .map(|r| format!("\"{}\"", NAMES[r]))
            .collect();
        t.push_str(&format!(
            "[[robot]]\nname = \"C{i}\"\nstart = \"V{}\"\nserves = [{}]\n",
            s.starts[i],
            serves.join(", ")
        ));
        if let Some(a) = s.avoid[i].filter(|&a| a != s.starts[i]) {
            t.push_str(&format!("avoid = [\"V{a}\"]\n"));
        }
    }
    t
}

/// Plans {w|Sigma_i} that every robot can implement and whose every
/// interleaving the task accepts, found by brute force over short words.
fn brute_force_solution(mission: &Mission, oracle: &Oracle) -> Option<Vec<Symbol>> {
    words(3, 4).into_iter().find(|w| {
        if !oracle.accepts(w) {
            return false;
        }
        let plans: Vec<Vec<Symbol>> = mission
            .distribution
            .parts()
            .iter()
            .map(|p| w.iter().copied().filter(|&s| p.contains(s)).collect())
            .collect();
        team_can_serve(mission, w)
            && interleavings(mission, &plans).iter().all(|u| oracle.accepts(u))
    })
}

/// Theorem 1 for plans `s` of `spec`'s task, by brute force: every MS plan
/// is a trajectory serving its requests; the team's words (every
/// interleaving of the service plans) are not none and all accepted by
/// the task's Thompson NFA and by `s`; the firmware carries the plans out
/// in the simulator, over a lossy radio, and the observed word is one of
/// them.
fn check_theorem_1(
    spec: &Spec,
    toml: &str,
    mission: &Mission,
    s: &Synthesis,
) -> Result<(), TestCaseError> {
    let accepts = spec.oracle(mission);
    for (i, p) in s.robots.iter().enumerate() {
        assert_ms_plan(mission, i, &p.ms_plan);
    }
    let plans: Vec<Vec<Symbol>> = s.robots.iter().map(|p| p.service_plan.clone()).collect();
    let team = interleavings(mission, &plans);
    prop_assert!(!team.is_empty(), "deadlock for {}\n{}", spec.task, toml);
    for w in &team {
        prop_assert!(accepts.accepts(w), "team word {:?} rejected by {}\n{}", w, spec.task, toml);
    }
    let config = sim_hal::SimConfig { seed: spec.extra[0].into(), loss: 0.2, ..Default::default() };
    let report =
        sim_hal::simulate(&rule_station::simulation::world_spec(mission, s), &config).unwrap();
    let j = rule_tests::judged(mission, &spec.parse(mission), s, &report);
    prop_assert_eq!(
        j.verdict,
        rule_station::simulation::Verdict::Satisfied,
        "{:?}\n{}\n{}",
        report,
        spec.task,
        toml
    );
    let observed: Vec<Symbol> = j.symbols();
    prop_assert!(team.contains(&observed), "{:?} not among the team's words", observed);
    Ok(())
}

// Each property says whether a case checked something (`Ok(false)`: a
// construction past its bound, a search that gave up); a run passes only
// if at least the share below of its cases did (`rule_tests::counted`;
// the counts of a run are in docs/testing.md).
const CASES: u32 = 500;

/// At least this many of `cases` must check something: 3 in 5.
fn most(cases: u32) -> u32 {
    cases * 3 / 5
}

fn run<S>(name: &str, strategy: S, property: impl Fn(S::Value) -> Result<bool, TestCaseError>)
where
    S: Strategy,
    S::Value: std::fmt::Debug,
{
    let cases = rule_tests::cases(CASES);
    rule_tests::counted::counted(file!(), name, cases, most(cases), strategy, property);
}

#[test]
fn theorem_1_and_completeness() {
    run("theorem 1 and completeness", spec(), |s| theorem_1_and_completeness_of(&s));
}

#[test]
fn theorem_1_and_completeness_for_formulas() {
    run("theorem 1 and completeness, formulas", spec_with(formula_text()), |s| {
        theorem_1_and_completeness_of(&s)
    });
}

#[test]
fn on_demand_synthesis_agrees_with_the_explicit_one_for_formulas() {
    run("on demand = explicit, formulas", spec_with(formula_text()), |s| {
        on_demand_agrees_with_explicit(&s)
    });
}

#[test]
fn on_demand_synthesis_agrees_with_the_explicit_one() {
    run("on demand = explicit", spec(), |s| on_demand_agrees_with_explicit(&s));
}

#[test]
fn the_lazy_implementable_automata_are_the_explicit_ones() {
    run("lazy A_i^E = explicit A_i^E", spec(), |s| lazy_implementable_agrees(&s));
}

/// Every robot's A_i^E built on demand (over its A_i by derivatives on
/// demand) accepts, over its requests up to length 4, what the explicit one
/// (A_i projected, P_i built whole, determinized, minimized) accepts, and
/// what the brute force says: a word of A_i the robot can serve in order
/// through the city.
fn lazy_implementable_agrees(spec: &Spec) -> Result<bool, TestCaseError> {
    use rule_station::synthesis::local;
    let toml = mission_toml(spec);
    let mission = Mission::parse(std::path::Path::new("random.toml"), toml.clone())
        .unwrap_or_else(|e| panic!("{e}\n{toml}"));
    let task = spec.parse(&mission);
    let (Ok(projected), Ok(lazies)) = (
        local::projections(&mission, &task, 100_000),
        local::local_tasks(&mission, &task, 100_000),
    ) else {
        // Past the construction's bound: nothing to compare.
        return Ok(false);
    };
    for ((i, a_i), lazy_a) in projected.iter().enumerate().zip(lazies) {
        let explicit =
            local::collapse(local::motion_product(&mission, i, a_i).as_ref(), a_i, 100_000)
                .unwrap();
        let mut lazy = local::Implementable::new(&mission, i, lazy_a);
        let own: Vec<Symbol> = a_i.alphabet().symbols().to_vec();
        let mut all: Vec<Vec<Symbol>> = vec![vec![]];
        let mut layer: Vec<Vec<Symbol>> = vec![vec![]];
        for _ in 0..4 {
            layer = layer
                .iter()
                .flat_map(|w| own.iter().map(move |&a| [w.as_slice(), &[a]].concat()))
                .collect();
            all.extend(layer.iter().cloned());
        }
        for w in &all {
            let mut q = lazy.start();
            for &a in w {
                q = lazy.next(q, a);
            }
            let got = lazy.is_accepting(q);
            let oracle = a_i.accepts(w) && rule_tests::implementable(&mission, i, w);
            prop_assert_eq!(
                got,
                explicit.accepts(w),
                "robot {} on {:?}\n{}\n{}",
                i,
                w,
                spec.task,
                toml
            );
            prop_assert_eq!(
                got,
                oracle,
                "robot {} on {:?} (brute force)\n{}\n{}",
                i,
                w,
                spec.task,
                toml
            );
        }
        prop_assert_eq!(lazy.is_empty(100_000) == Some(true), explicit.is_empty());
    }
    Ok(true)
}

/// Checked: plans judged by Theorem 1, or "no plan" confirmed by brute
/// force (not: a search that hit its bound).
fn theorem_1_and_completeness_of(spec: &Spec) -> Result<bool, TestCaseError> {
    let toml = mission_toml(spec);
    let mission = Mission::parse(std::path::Path::new("random.toml"), toml.clone())
        .unwrap_or_else(|e| panic!("{e}\n{toml}"));
    let task = spec.parse(&mission);
    let accepts = spec.oracle(&mission);
    let s = synthesize(
        &mission,
        &task,
        &Config { search_depth: 8, search_words: 100_000, ..Config::default() },
    )
    .unwrap();
    if s.status == Status::Ok {
        prop_assert!(s.method.is_some());
        check_theorem_1(spec, &toml, &mission, &s)?;
        Ok(true)
    } else {
        prop_assert!(s.reason.is_some());
        let bounded = s.search.is_some_and(|r| r.words_checked >= 100_000);
        if !bounded {
            let found = brute_force_solution(&mission, &accepts);
            prop_assert!(
                found.is_none(),
                "the compiler said {:?} ({:?}) but {:?} works for {}\n{}",
                s.status,
                s.reason,
                found,
                spec.task,
                toml
            );
        }
        Ok(!bounded)
    }
}

/// Checked: both constructions decided (neither's search gave up), so
/// their answers were compared.
fn on_demand_agrees_with_explicit(spec: &Spec) -> Result<bool, TestCaseError> {
    // The on-demand pipeline forced on small tasks, against the paper's
    // steps literally (eager minimal DFAs): the same answer where
    // neither was bounded; its plans judged by the independent oracle
    // (Theorem 1 by brute force); "no solution exists" checked by brute
    // force too.
    let toml = mission_toml(spec);
    let mission = Mission::parse(std::path::Path::new("random.toml"), toml.clone()).unwrap();
    let task = spec.parse(&mission);
    let base = Config { search_depth: 8, ..Config::default() };
    let lazy =
        synthesize(&mission, &task, &Config { construction: Construction::OnDemand, ..base })
            .unwrap();
    let explicit =
        synthesize(&mission, &task, &Config { construction: Construction::Explicit, ..base })
            .unwrap();
    let decided = |s: &Synthesis| s.status != Status::NoSolutionFound;
    if decided(&lazy) && decided(&explicit) {
        prop_assert_eq!(
            lazy.status,
            explicit.status,
            "on demand {:?} ({:?}), explicit {:?} ({:?}) for {}\n{}",
            lazy.status,
            lazy.reason,
            explicit.status,
            explicit.reason,
            spec.task,
            toml
        );
    }
    if explicit.status == Status::Ok {
        prop_assert!(
            lazy.status != Status::NoSolutionExists,
            "on demand says none exists ({:?}) for {}\n{}",
            lazy.reason,
            spec.task,
            toml
        );
    }
    match lazy.status {
        Status::Ok => {
            prop_assert!(lazy.automata.global.is_none(), "not built on demand");
            check_theorem_1(spec, &toml, &mission, &lazy)?;
        }
        Status::NoSolutionExists => {
            let found = brute_force_solution(&mission, &spec.oracle(&mission));
            prop_assert!(
                found.is_none(),
                "on demand said none exists ({:?}) but {:?} works for {}\n{}",
                lazy.reason,
                found,
                spec.task,
                toml
            );
        }
        Status::NoSolutionFound => prop_assert!(lazy.reason.is_some()),
    }
    Ok(decided(&lazy) && decided(&explicit))
}
