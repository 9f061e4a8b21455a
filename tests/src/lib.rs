//! Shared helpers of the workspace integration tests: loading the bundled
//! examples, and brute-force oracles for plans.
#![allow(missing_docs)]

pub mod counted;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use rule_station::automata::Symbol;
use rule_station::mission::{Mission, Vertex};
use rule_station::synthesis::motion::MsEntry;
use rule_station::task::Task;

/// The path of a file of `examples/`.
pub fn example(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples").join(path)
}

/// Loads an example's mission and task.
pub fn load_example(dir: &str) -> (Mission, Task) {
    let mission = Mission::load(&example(&format!("{dir}/mission.toml"))).expect("example mission");
    let path = example(&format!("{dir}/task.re"));
    let src = Task::read(&path).expect("example task");
    let task = Task::for_mission(&path, src, &mission).expect("example task");
    (mission, task)
}

/// Every word the team can produce from service plans `plans` (Eq. 3): the
/// words whose projection on each robot's alphabet is its plan, enumerated
/// by brute force. A symbol can come next when every owner has it next.
pub fn interleavings(mission: &Mission, plans: &[Vec<Symbol>]) -> BTreeSet<Vec<Symbol>> {
    fn go(
        mission: &Mission,
        plans: &[Vec<Symbol>],
        pos: &mut Vec<usize>,
        word: &mut Vec<Symbol>,
        out: &mut BTreeSet<Vec<Symbol>>,
    ) {
        if pos.iter().zip(plans).all(|(&p, s)| p == s.len()) {
            out.insert(word.clone());
            return;
        }
        let candidates: BTreeSet<Symbol> =
            pos.iter().zip(plans).filter_map(|(&p, s)| s.get(p).copied()).collect();
        for sym in candidates {
            let owners = mission.distribution.owners(sym);
            if owners.iter().all(|&i| plans[i].get(pos[i]) == Some(&sym)) {
                for &i in owners {
                    pos[i] += 1;
                }
                word.push(sym);
                go(mission, plans, pos, word, out);
                word.pop();
                for &i in owners {
                    pos[i] -= 1;
                }
            }
        }
    }
    let mut out = BTreeSet::new();
    go(mission, plans, &mut vec![0; plans.len()], &mut Vec::new(), &mut out);
    out
}

/// `true` when robot `robot` can serve `word` in order, each request at one
/// of its locations (plain graph search over (vertex, services done), an
/// oracle independent of the synthesis).
pub fn implementable(mission: &Mission, robot: usize, word: &[Symbol]) -> bool {
    let allowed: Vec<Vec<Vertex>> = word.iter().map(|&s| mission.locations(s).to_vec()).collect();
    implementable_at(mission, robot, word, &allowed)
}

/// `true` when robot `robot` can serve `word` in order, service k at one of
/// `allowed[k]` (which must be locations of the request).
pub fn implementable_at(
    mission: &Mission,
    robot: usize,
    word: &[Symbol],
    allowed: &[Vec<Vertex>],
) -> bool {
    let r = &mission.robots[robot];
    let city = &mission.city;
    let n = city.len();
    let mut seen = vec![false; n * (word.len() + 1)];
    let mut stack = vec![(r.start, 0usize)];
    seen[r.start.index()] = true;
    while let Some((v, k)) = stack.pop() {
        if k == word.len() {
            return true;
        }
        let mut next: Vec<_> =
            city.successors(v).iter().filter(|&&w| r.may_enter(w)).map(|&w| (w, k)).collect();
        if r.serves.contains(word[k]) && mission.occurs_at(word[k], v) && allowed[k].contains(&v) {
            next.push((v, k + 1));
        }
        for (w, j) in next {
            if !seen[j * n + w.index()] {
                seen[j * n + w.index()] = true;
                stack.push((w, j));
            }
        }
    }
    false
}

/// `true` when the team can carry out the service plans `w|Sigma_i` of the
/// word `w`: for some choice of one meeting place per occurrence of each
/// shared request (a location of it), every robot can serve its plan,
/// meeting there. Brute force over all choices.
pub fn team_can_serve(mission: &Mission, w: &[Symbol]) -> bool {
    let dist = &mission.distribution;
    let shared: Vec<usize> = (0..w.len()).filter(|&p| dist.is_shared(w[p])).collect();
    let mut choice = vec![0usize; shared.len()];
    loop {
        let ok = (0..mission.robots.len()).all(|i| {
            let positions: Vec<usize> =
                (0..w.len()).filter(|&p| dist.parts()[i].contains(w[p])).collect();
            let word: Vec<Symbol> = positions.iter().map(|&p| w[p]).collect();
            let allowed: Vec<Vec<Vertex>> = positions
                .iter()
                .map(|&p| match shared.iter().position(|&q| q == p) {
                    Some(k) => vec![mission.locations(w[p])[choice[k]]],
                    None => mission.locations(w[p]).to_vec(),
                })
                .collect();
            implementable_at(mission, i, &word, &allowed)
        });
        if ok {
            return true;
        }
        // Next choice, odometer style.
        let mut k = 0;
        loop {
            if k == shared.len() {
                return false;
            }
            choice[k] += 1;
            if choice[k] < mission.locations(w[shared[k]]).len() {
                break;
            }
            choice[k] = 0;
            k += 1;
        }
    }
}

/// The vertex and request names of an MS plan.
pub use rule_station::cli::cmd::compile::ms_names;

/// Checks Definition 5 by hand (independently of `synthesis::verify`).
pub fn assert_ms_plan(mission: &Mission, robot: usize, plan: &[MsEntry]) {
    let r = &mission.robots[robot];
    assert_eq!(plan.first(), Some(&MsEntry::Visit(r.start)), "{}: starts at its start", r.name);
    for (j, pair) in plan.windows(2).enumerate() {
        match (pair[0], pair[1]) {
            (MsEntry::Visit(v), MsEntry::Serve(s)) => {
                assert!(
                    mission.occurs_at(s, v),
                    "{}: entry {}: request served where it occurs",
                    r.name,
                    j + 1
                );
                assert!(r.serves.contains(s), "{}: serves only its own requests", r.name);
            }
            (MsEntry::Serve(_), MsEntry::Serve(_)) => {
                panic!("{}: two requests in a row at {}", r.name, j)
            }
            _ => {}
        }
    }
    let vertices: Vec<_> = plan
        .iter()
        .filter_map(|e| match e {
            MsEntry::Visit(v) => Some(*v),
            MsEntry::Serve(_) => None,
        })
        .collect();
    for w in vertices.windows(2) {
        assert!(
            w[0] == w[1] || mission.city.successors(w[0]).contains(&w[1]),
            "{}: {} -> {} is not an edge",
            r.name,
            mission.city.name(w[0]),
            mission.city.name(w[1])
        );
        assert!(r.may_enter(w[1]), "{} enters an avoided vertex", r.name);
    }
}

/// Every word of length at most `bound` over the first `k` symbols, by
/// length.
pub fn words(k: usize, bound: usize) -> Vec<Vec<Symbol>> {
    let mut all = vec![vec![]];
    let mut layer: Vec<Vec<Symbol>> = vec![vec![]];
    for _ in 0..bound {
        layer = layer
            .iter()
            .flat_map(|w| {
                (0..k).map(move |s| {
                    let mut v = w.clone();
                    v.push(Symbol::new(s).unwrap());
                    v
                })
            })
            .collect();
        all.extend(layer.iter().cloned());
    }
    all
}

/// The number of proptest cases: `PROPTEST_CASES` when set, else `default`.
pub fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

/// A formula of LTL over finite runs, as a brute-force evaluator sees it:
/// the semantics by the definitions, sharing no code with the translation.
#[derive(Clone, Debug)]
pub enum F {
    Prop(usize),
    True,
    False,
    Last,
    Not(Box<F>),
    And(Box<F>, Box<F>),
    Or(Box<F>, Box<F>),
    Implies(Box<F>, Box<F>),
    Iff(Box<F>, Box<F>),
    Next(Box<F>),
    WeakNext(Box<F>),
    Eventually(Box<F>),
    Always(Box<F>),
    Until(Box<F>, Box<F>),
    Release(Box<F>, Box<F>),
    WeakUntil(Box<F>, Box<F>),
}

impl F {
    /// The formula in the task syntax, fully parenthesized.
    pub fn text(&self, names: &[&str]) -> String {
        let b = |x: &F, op: &str, y: &F| format!("({} {op} {})", x.text(names), y.text(names));
        match self {
            F::Prop(i) => names[*i].to_owned(),
            F::True => "true".into(),
            F::False => "false".into(),
            F::Last => "last".into(),
            F::Not(x) => format!("!{}", x.text(names)),
            F::Next(x) => format!("X {}", x.text(names)),
            F::WeakNext(x) => format!("WX {}", x.text(names)),
            F::Eventually(x) => format!("F {}", x.text(names)),
            F::Always(x) => format!("G {}", x.text(names)),
            F::And(x, y) => b(x, "&&", y),
            F::Or(x, y) => b(x, "||", y),
            F::Implies(x, y) => b(x, "->", y),
            F::Iff(x, y) => b(x, "<->", y),
            F::Until(x, y) => b(x, "U", y),
            F::Release(x, y) => b(x, "R", y),
            F::WeakUntil(x, y) => b(x, "W", y),
        }
    }

    /// `w, i |= self` by the definitions (w non-empty, i < |w|).
    pub fn holds(&self, w: &[usize], i: usize) -> bool {
        let n = w.len();
        match self {
            F::Prop(p) => w[i] == *p,
            F::True => true,
            F::False => false,
            F::Last => i + 1 == n,
            F::Not(x) => !x.holds(w, i),
            F::And(x, y) => x.holds(w, i) && y.holds(w, i),
            F::Or(x, y) => x.holds(w, i) || y.holds(w, i),
            F::Implies(x, y) => !x.holds(w, i) || y.holds(w, i),
            F::Iff(x, y) => x.holds(w, i) == y.holds(w, i),
            F::Next(x) => i + 1 < n && x.holds(w, i + 1),
            F::WeakNext(x) => i + 1 >= n || x.holds(w, i + 1),
            F::Eventually(x) => (i..n).any(|j| x.holds(w, j)),
            F::Always(x) => (i..n).all(|j| x.holds(w, j)),
            F::Until(x, y) => (i..n).any(|j| y.holds(w, j) && (i..j).all(|k| x.holds(w, k))),
            F::Release(x, y) => (i..n).all(|j| y.holds(w, j) || (i..j).any(|k| x.holds(w, k))),
            F::WeakUntil(x, y) => {
                F::Until(x.clone(), y.clone()).holds(w, i) || (i..n).all(|j| x.holds(w, j))
            }
        }
    }

    /// `true` when the run `w` (never empty) satisfies the formula.
    pub fn satisfied_by(&self, w: &[Symbol]) -> bool {
        let w: Vec<usize> = w.iter().map(|s| s.index()).collect();
        !w.is_empty() && self.holds(&w, 0)
    }
}

/// What a simulated run did, read off the simulator's event log by a
/// second construction, independent of the verdict machine
/// (`rule_station::deployment::verdict`) and of the synthesizer's
/// automata: the oracle its judgement is compared with.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunOracle {
    /// The team's word: every service start in time order (ties by car), a
    /// shared request's occurrence once, at its first start.
    pub word: Vec<Symbol>,
    /// The starts of a shared service at which some owner had not yet
    /// arrived at its meeting step for that occurrence.
    pub early: usize,
    /// Whether every car said it was done.
    pub all_done: bool,
}

/// The [`RunOracle`] of `events`, the plans' tables being `tables` (one
/// per robot, its step's actions read from the encoded table).
pub fn run_oracle(
    mission: &Mission,
    tables: &[Vec<u8>],
    events: &[sim_hal::CarEvent],
) -> RunOracle {
    use shared_proto::deploy::EventKind;
    use shared_proto::table::{Action, StrategyTable};
    // Where each robot meets for each (request, occurrence): the step.
    let mut meets = std::collections::BTreeMap::new();
    for (robot, bytes) in tables.iter().enumerate() {
        let t = StrategyTable::from_bytes(bytes).expect("a compiled table");
        for (k, st) in t.steps().enumerate() {
            if let Action::WaitAndLeave { request, occurrence, .. } = st.action {
                meets.insert((robot, request, occurrence), k);
            }
        }
    }
    let mut starts: Vec<(u64, usize, u16, Option<u16>)> = Vec::new();
    let mut early = 0;
    for e in events {
        let EventKind::ServiceStart { request, occurrence } = e.kind else { continue };
        starts.push((e.at_us, e.car, request, occurrence));
        let Some(occ) = occurrence else { continue };
        let sym = Symbol::new(usize::from(request)).expect("a request");
        for &o in mission.distribution.owners(sym) {
            let step = meets.get(&(o, request, occ)).copied();
            let arrived = events.iter().any(|a| {
                a.car == o
                    && a.at_us <= e.at_us
                    && matches!(a.kind, EventKind::Reached { step: s, .. } if Some(usize::from(s)) == step)
            });
            if !arrived {
                early += 1;
            }
        }
    }
    starts.sort();
    let mut once = BTreeSet::new();
    let word = starts
        .into_iter()
        .filter(|&(_, _, r, occ)| occ.is_none_or(|k| once.insert((r, k))))
        .map(|(_, _, r, _)| Symbol::new(usize::from(r)).expect("a request"))
        .collect();
    let done: BTreeSet<usize> =
        events.iter().filter(|e| e.kind == EventKind::Done).map(|e| e.car).collect();
    RunOracle { word, early, all_done: done.len() == mission.robots.len() }
}

/// Whether the task `task` of `mission` accepts `word`, by its Thompson
/// NFA (not the synthesizer's automata, not the derivatives).
///
/// # Panics
/// When the NFA is past its bound (see [`nfa_accepts_within`]).
pub fn nfa_accepts(mission: &Mission, task: &Task, word: &[Symbol]) -> bool {
    nfa_accepts_within(mission, task, word).expect("a task's NFA within its bound")
}

/// [`nfa_accepts`], `None` when the task's NFA is past its state bound (a
/// shuffle of many robots' requests: its NFA is their product).
pub fn nfa_accepts_within(mission: &Mission, task: &Task, word: &[Symbol]) -> Option<bool> {
    let nfa = rule_station::automata::Nfa::thompson(&task.ast, mission.alphabet.full_set()).ok()?;
    Some(nfa.accepts(word))
}

/// The judgement of `report`'s simulated run of `s`'s plans for `task`
/// (`rule_station::simulation::judge`), checked against the oracle: the
/// same word, unsafe services exactly when the oracle finds early ones,
/// acceptance as the task's NFA says (where the NFA is within its bound:
/// a shuffle of many robots' requests is not, and then acceptance is the
/// machine's), and the verdict that follows from them.
///
/// # Panics
/// When the judgement and the oracle disagree.
pub fn judged(
    mission: &Mission,
    task: &Task,
    s: &rule_station::synthesis::Synthesis,
    report: &sim_hal::SimReport,
) -> rule_station::simulation::Judgement {
    use rule_station::simulation::Verdict;
    let j = rule_station::simulation::judge(mission, &task.ast, s, report);
    let tables: Vec<Vec<u8>> = s.robots.iter().map(|p| p.table.clone()).collect();
    let o = run_oracle(mission, &tables, &report.events);
    assert_eq!(j.symbols(), o.word, "the judged word is the log's");
    assert_eq!(j.violations.is_empty(), o.early == 0, "{:?}", j.violations);
    let accepted = nfa_accepts_within(mission, task, &o.word).unwrap_or(j.accepted);
    assert_eq!(j.accepted, accepted, "acceptance of {:?}", o.word);
    let outcome = match report.outcome {
        sim_hal::Outcome::Completed => Verdict::Satisfied,
        sim_hal::Outcome::Deadlock => Verdict::Deadlock,
        sim_hal::Outcome::Timeout => Verdict::Timeout,
    };
    match (o.early, outcome) {
        (1.., _) => assert_eq!(j.verdict, Verdict::Violated, "{}", j.reason),
        (0, Verdict::Satisfied) => {
            assert!(o.all_done, "a completed run whose cars did not all say done");
            let expected = if accepted { Verdict::Satisfied } else { Verdict::Violated };
            assert_eq!(j.verdict, expected, "{}", j.reason);
        }
        // A run that stopped: its own verdict, or a violation when its word
        // already left the task (then the task cannot accept it).
        (0, stopped) => assert!(
            j.verdict == stopped || (j.verdict == Verdict::Violated && !accepted),
            "{:?}: {}",
            j.verdict,
            j.reason
        ),
    }
    j
}
