//! The compiled plans of the bundled examples, run by the unmodified
//! firmware in the simulated city: end to end, and under random speeds,
//! light phases and radio faults (proptest).

use proptest::prelude::*;
use robot_fw::time::Duration;
use rule_station::simulation::{Verdict, world_spec};
use rule_station::synthesis::motion::motion_plan;
use rule_station::synthesis::{Config, Synthesis, synthesize};
use rule_station::task::Task;
use rule_tests::{judged, load_example};
use sim_hal::{Outcome, SimConfig, SimError, simulate};

fn compiled(example: &str) -> (rule_station::mission::Mission, Task, Synthesis) {
    let (mission, task) = load_example(example);
    let s = synthesize(&mission, &task, &Config::default()).unwrap();
    (mission, task, s)
}

/// Runs `example` and checks everything a run must satisfy.
fn run_and_check(example: &str, config: &SimConfig) -> Result<(), TestCaseError> {
    let (mission, task, s) = compiled(example);
    let spec = world_spec(&mission, &s);
    let report = simulate(&spec, config).unwrap();
    let j = judged(&mission, &task, &s, &report);
    prop_assert_eq!(report.outcome, Outcome::Completed, "{:?}", config);
    prop_assert!(j.violations.is_empty(), "{:?}", j.violations);
    prop_assert!(j.accepted, "word {:?} rejected", j.word);
    prop_assert_eq!(j.verdict, Verdict::Satisfied);
    for (car, plan) in report.cars.iter().zip(&s.robots) {
        // Each car served its service plan, in order, where it occurs...
        let served: Vec<usize> = car.services.iter().map(|x| usize::from(x.request)).collect();
        let planned: Vec<usize> = plan.service_plan.iter().map(|x| x.index()).collect();
        prop_assert_eq!(served, planned, "{}", car.name);
        for x in &car.services {
            let sym = rule_station::automata::Symbol::new(usize::from(x.request)).unwrap();
            let v = mission.city.vertices().nth(usize::from(x.vertex)).unwrap();
            prop_assert!(mission.occurs_at(sym, v));
            prop_assert!(x.t_end >= x.t_start);
        }
        // ...along its motion plan.
        let visited: Vec<u16> = car.vertices.iter().map(|&(v, _)| v).collect();
        let planned: Vec<u16> = motion_plan(&plan.ms_plan).iter().map(|v| v.to_u16()).collect();
        prop_assert_eq!(visited, planned, "{}", car.name);
    }
    Ok(())
}

#[test]
fn paper_case_study_satisfies_its_task() {
    run_and_check("rule_city", &SimConfig::default()).unwrap();
}

#[test]
fn five_cars_satisfy_their_task() {
    run_and_check("five_cars", &SimConfig::default()).unwrap();
}

#[test]
fn a_corrupt_table_is_refused() {
    let (mission, _, s) = compiled("rule_city");
    let mut spec = world_spec(&mission, &s);
    spec.cars[1].table[25] ^= 0x10;
    match simulate(&spec, &SimConfig::default()) {
        Err(SimError::Refused { car, error }) => {
            assert_eq!(car, "C2");
            assert!(matches!(error, shared_proto::table::TableError::BadCrc { .. }));
        }
        other => panic!("{other:?}"),
    }
    let mut spec = world_spec(&mission, &s);
    spec.cars.swap(0, 1);
    assert!(
        matches!(simulate(&spec, &SimConfig::default()), Err(SimError::Refused { .. })),
        "a table of another robot"
    );
    let mut spec = world_spec(&mission, &s);
    spec.plan_hash ^= 1;
    assert!(
        matches!(simulate(&spec, &SimConfig::default()), Err(SimError::Refused { .. })),
        "a table of another mission"
    );
}

#[test]
fn a_missing_peer_is_a_deadlock() {
    // C2 never leaves its start: C1 waits at P4 for H1 forever.
    let (mission, task, s) = compiled("rule_city");
    let mut spec = world_spec(&mission, &s);
    let mut alone = spec.clone();
    alone.cars.truncate(1);
    let config = SimConfig { stall: Duration::from_secs(60), ..SimConfig::default() };
    let report = simulate(&alone, &config).unwrap();
    assert_eq!(report.outcome, Outcome::Deadlock);
    assert_eq!(judged(&mission, &task, &s, &report).verdict, Verdict::Deadlock);
    assert!(report.cars[0].services.is_empty(), "C1 never serviced H1 alone");
    // A radio that loses everything also deadlocks, and never services early.
    spec.cars.truncate(2);
    let deaf = SimConfig { loss: 1.0, stall: Duration::from_secs(60), ..SimConfig::default() };
    let report = simulate(&spec, &deaf).unwrap();
    assert_eq!(report.outcome, Outcome::Deadlock);
    assert!(report.cars.iter().all(|c| c.services.is_empty()));
    assert!(judged(&mission, &task, &s, &report).violations.is_empty());
}

#[test]
fn runs_are_deterministic_from_the_seed() {
    let (mission, _, s) = compiled("rule_city");
    let spec = world_spec(&mission, &s);
    let config = SimConfig {
        seed: 9,
        loss: 0.2,
        dup: 0.1,
        max_delay: Duration::from_millis(300),
        ..SimConfig::default()
    };
    let a = simulate(&spec, &config).unwrap();
    let b = simulate(&spec, &config).unwrap();
    assert_eq!(a, b);
    let c = simulate(&spec, &SimConfig { seed: 10, ..config }).unwrap();
    assert_ne!(a.makespan, c.makespan, "another seed, other speeds");
}

fn config() -> impl Strategy<Value = SimConfig> {
    (any::<u64>(), 0.0..=0.3f64, 0.0..=0.3f64, 0u64..=1000, 0.05f64..0.5, 0.0f64..0.3, 2u64..20)
        .prop_map(|(seed, loss, dup, delay, slow, spread, cycle)| SimConfig {
            seed,
            loss,
            dup,
            max_delay: Duration::from_millis(delay),
            speed: (slow, slow + spread),
            light_cycle: Duration::from_secs(cycle),
            ..SimConfig::default()
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(rule_tests::cases(24)))]

    #[test]
    fn paper_under_faults(config in config()) {
        run_and_check("rule_city", &config)?;
    }

    #[test]
    fn five_cars_under_faults(config in config()) {
        run_and_check("five_cars", &config)?;
    }
}
