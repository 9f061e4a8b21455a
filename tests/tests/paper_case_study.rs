//! The paper's case study (Sec. 5), end to end through the library.

use rule_station::automata::trace::check_trace_closed;
use rule_station::synthesis::{Config, Method, Status, synthesize};
use rule_tests::{assert_ms_plan, interleavings, judged, load_example, ms_names, nfa_accepts};
use shared_proto::table::{Action, StrategyTable};

#[test]
fn paper_plans() {
    let (mission, task) = load_example("rule_city");
    let s = synthesize(&mission, &task, &Config::default()).unwrap();
    assert_eq!(s.status, Status::Ok, "{:?}", s.reason);

    // L(A) is not trace-closed: L4 L5 is accepted, L5 L4 is not.
    assert_eq!(s.trace_closed, Some(false));
    let w = s.trace_witness.as_ref().unwrap();
    assert_eq!(mission.alphabet.format_word(&w.word), "L4 L5");
    assert_eq!(mission.alphabet.format_word(&w.swapped), "L5 L4");
    assert!(
        check_trace_closed(s.automata.global.as_ref().unwrap(), &mission.distribution).is_err()
    );
    assert_eq!(s.method, Some(Method::Ag));

    // The paper's service plans and its w_g.
    let word = s.word.as_ref().unwrap();
    assert_eq!(mission.alphabet.format_word(word), "H1 L1 L2 H2 L1 L3");
    let plans: Vec<String> =
        s.robots.iter().map(|p| mission.alphabet.format_word(&p.service_plan)).collect();
    assert_eq!(plans, ["H1 L1 H2 L1", "H1 L2 H2 L3"]);

    // Each MS plan is a trajectory from the robot's start serving each
    // request where it occurs.
    for (i, p) in s.robots.iter().enumerate() {
        assert_ms_plan(&mission, i, &p.ms_plan);
    }
    let ms1 = ms_names(&mission, &s.robots[0].ms_plan);
    assert_eq!(&ms1[..7], ["R2l", "I2", "R4r", "I3", "R8r", "P4", "H1"]);
    // C2's plan is the paper's ms_2, vertex for vertex.
    let ms2 = ms_names(&mission, &s.robots[1].ms_plan).join(" ");
    assert_eq!(
        ms2,
        "R1l I1 R3l I2 R4r I3 R8r P4 H1 R8r I4 R5l I1 R3l I2 R3r P2 L2 R3r I1 R5r I4 R8l P5 H2 \
         R8l I3 R8r I4 R6l P3 L3"
    );

    // Theorem 1: every interleaving is accepted, and there is one.
    let services: Vec<_> = s.robots.iter().map(|p| p.service_plan.clone()).collect();
    let team = interleavings(&mission, &services);
    assert!(!team.is_empty());
    for w in &team {
        assert!(nfa_accepts(&mission, &task, w), "{}", mission.alphabet.format_word(w));
    }
    assert_eq!(team.len(), 4, "L1/L2 and L1/L3 interleave freely");

    // The tables decode, belong to the mission and carry the handshake.
    for (i, p) in s.robots.iter().enumerate() {
        let t = StrategyTable::from_bytes(&p.table).unwrap();
        t.check_owner(s.plan_hash, i as u8).unwrap();
        assert_eq!(usize::from(t.header().steps), p.steps.len());
        assert!(t.steps().eq(p.steps.iter().copied()));
        let handshakes: Vec<_> = t
            .steps()
            .filter_map(|st| match st.action {
                Action::WaitAndLeave { request, occurrence, peers } => {
                    Some((request, occurrence, peers))
                }
                _ => None,
            })
            .collect();
        assert_eq!(handshakes.len(), 2, "H1 and H2 are shared");
        assert!(handshakes.iter().all(|h| h.2.contains(1 - i) && h.1 == 0));
    }
}

/// The paper's task written as a formula of LTLf (`task.ltl`) is the same
/// language: the same minimal automaton, word, plans and steps; only the
/// plan hash (of the task's text) differs. Its tables run in the simulated
/// city, over a lossy radio, to a run the formula accepts.
#[test]
fn the_paper_task_as_a_formula_gives_the_same_plans() {
    use rule_station::task::Task;
    let (mission, task) = load_example("rule_city");
    let path = rule_tests::example("rule_city/task.ltl");
    let formula =
        Task::for_mission(&path, Task::read(&path).unwrap(), &mission).expect("the formula parses");
    assert!(formula.ast.uses_logic());
    let a = task.min_dfa(&mission.alphabet).unwrap();
    let b = formula.min_dfa(&mission.alphabet).unwrap();
    assert_eq!(a.equivalent(&b), Ok(true));
    assert_eq!(a.live_state_count(), b.live_state_count());
    let config = Config::default();
    let (r, f) = (
        synthesize(&mission, &task, &config).unwrap(),
        synthesize(&mission, &formula, &config).unwrap(),
    );
    assert_eq!(f.status, Status::Ok, "{:?}", f.reason);
    assert_eq!(r.method, f.method);
    assert_eq!(r.word, f.word);
    assert_ne!(r.plan_hash, f.plan_hash);
    for (x, y) in r.robots.iter().zip(&f.robots) {
        assert_eq!(x.ms_plan, y.ms_plan);
        assert_eq!(x.steps, y.steps);
    }
    let report = sim_hal::simulate(
        &rule_station::simulation::world_spec(&mission, &f),
        &sim_hal::SimConfig { loss: 0.2, ..Default::default() },
    )
    .unwrap();
    let j = judged(&mission, &formula, &f, &report);
    assert_eq!(j.verdict, rule_station::simulation::Verdict::Satisfied);
    assert!(!j.word.is_empty());
}
