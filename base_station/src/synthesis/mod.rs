//! Synthesis of per-robot plans from the global task: the paper's
//! Algorithm 1, every step real, and an exact search where it gives up.
//!
//! ```text
//! 1  A = minimal DFA of the task;  A_i = A|Sigma_i                  (projection)
//! 2  P_i = T_i (x) Â_i                                              (motion::implementation_product)
//! 3  A_i^E = minimize(determinize(P_i))                             (implementable local tasks)
//! 4  ||A_i^E                                                        (synchronous product)
//! 5  empty?  -> no solution exists, with a reason
//! 6  L(A) trace-closed?  A_G = A x ||A_i^E
//!                  else  A_G = not(||_i B_i) x ||A_i^E,  B = ||A_i^E x not A,  B_i = B|Sigma_i
//! 7  empty?  -> exact search (below), else no solution found
//! 8  w_g = a shortest word of A_G;  w_i = w_g|Sigma_i
//! 9-11 shortest runs of P_i^loc = T_i (x) Â_i^loc -> MS plans ms_i
//! ```
//!
//! The construction of A_G is sufficient but not complete when L(A) is not
//! trace-closed (paper, Remark 4). When A_G is empty the exact search
//! enumerates the words of L(A) ∩ L(||A_i^E) by length, up to a bound, and
//! takes the first word w whose whole trace class is in L(A), checked
//! exactly: ||_i {w|Sigma_i} x not A is empty. Any such w is a solution
//! (Theorem 1's argument applies to the single trace [w]).
//!
//! Limitation: for a shared request with several locations, the owners must
//! meet at one of them for each occurrence; the location of every occurrence
//! is chosen by a bounded backtracking search after w_g is fixed, and a
//! choice of w_g whose meetings cannot be arranged is reported, not retried.

pub mod centralized;
pub mod explain;
pub mod motion;
pub mod onthefly;
pub mod search;
pub mod strategy;
pub mod verify;

use std::time::{Duration, Instant};

use shared_proto::table::{self, Header, Step};

use crate::automata::product::ProductError;
use crate::automata::trace::TraceWitness;
use crate::automata::{
    Dfa, Nfa, Symbol, check_trace_closed, determinize, intersection, minimize, project,
    synchronous_product,
};
use crate::mission::{Mission, Vertex};
use crate::task::Task;
use motion::MsEntry;

/// Knobs of the synthesis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    /// The longest word the exact search examines.
    pub search_depth: usize,
    /// The most words the exact search examines.
    pub search_words: usize,
    /// What the chosen plans minimize.
    pub objective: Objective,
    /// How many distinct sets of service plans the objective compares.
    pub candidates: usize,
    /// The car speed the plan estimates assume, in m/s.
    pub speed: f64,
    /// How long a service takes, in seconds, for the plan estimates.
    pub service: f64,
    /// The most states the on-demand search builds.
    pub max_states: usize,
    /// How the automata are built.
    pub construction: Construction,
}

/// How the automata of Algorithm 1 are built.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Construction {
    /// Explicit minimal DFAs where they are small, on demand where the
    /// task's shuffles make them large (or where an explicit one turns
    /// out too large).
    Auto,
    /// The paper's steps literally: every automaton eager and minimal.
    Explicit,
    /// The task's derivatives and one search of the lazy product
    /// ([`search`]), whatever the task's size.
    OnDemand,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            search_depth: 16,
            search_words: 100_000,
            objective: Objective::Makespan,
            candidates: 64,
            speed: 0.25,
            service: 2.0,
            max_states: 4_000_000,
            construction: Construction::Auto,
        }
    }
}

/// What the chosen plans minimize, among the words the method admits (all
/// of them correct by construction).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// The team's makespan (travel at `speed`, `service` per request, and
    /// the waiting that wait-and-leave imposes), then the total distance.
    Makespan,
    /// The total distance, then the makespan.
    Distance,
    /// The first word found (the paper: any word of A_G).
    Any,
}

/// The estimated quality of a set of plans.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Quality {
    /// When the last robot finishes its last service, in seconds.
    pub makespan_s: f64,
    /// The total length of the motion plans, in metres.
    pub distance_m: f64,
}

/// Whether a plan was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Plans were found.
    Ok,
    /// No set of plans can satisfy the task (the method is complete here).
    NoSolutionExists,
    /// None was found; one may exist beyond what the methods can decide.
    NoSolutionFound,
}

/// Which method found the plans.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Method {
    /// L(A) is trace-closed: A_G = A x ||A_i^E.
    #[serde(rename = "trace-closed")]
    TraceClosed,
    /// L(A) is not trace-closed and the paper's A_G is not empty.
    #[serde(rename = "ag")]
    Ag,
    /// A_G is empty; the exact bounded search found a word.
    #[serde(rename = "exact-search")]
    ExactSearch,
    /// The bottom-up baseline: one search of the product of every robot's
    /// motion with A (`compile --method centralized`).
    #[serde(rename = "centralized")]
    Centralized,
}

impl Method {
    /// The name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::TraceClosed => "trace-closed",
            Method::Ag => "ag",
            Method::ExactSearch => "exact-search",
            Method::Centralized => "centralized",
        }
    }
}

/// What the exact search did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct SearchReport {
    /// The words of L(A) ∩ L(||A_i^E) examined.
    pub words_checked: usize,
    /// The length reached.
    pub depth_reached: usize,
    /// The search states built (on demand; for the explicit search, the
    /// words examined).
    pub states: usize,
    /// `true` when the search stopped at a bound (depth or word count)
    /// rather than exhausting the language.
    pub bounded: bool,
}

/// The plan of one robot.
#[derive(Clone, Debug)]
pub struct RobotPlan {
    /// States of A_i = A|Sigma_i (dead state not counted).
    pub projected_states: usize,
    /// States of A_i^E (dead state not counted).
    pub implementable_states: usize,
    /// The service plan s_i = w_g|Sigma_i.
    pub service_plan: Vec<Symbol>,
    /// The MS plan ms_i (Definition 5).
    pub ms_plan: Vec<MsEntry>,
    /// The length of the motion plan in metres.
    pub distance: f64,
    /// The strategy.
    pub steps: Vec<Step>,
    /// The encoded strategy table.
    pub table: Vec<u8>,
}

/// Every automaton of the pipeline, for reports and `--dot`.
#[derive(Clone, Debug)]
pub struct Automata {
    /// A; `None` when the task was explored on the fly ([`onthefly`]).
    pub global: Option<Dfa>,
    /// A_i per robot.
    pub projected: Vec<Dfa>,
    /// A_i^E per robot.
    pub implementable: Vec<Dfa>,
    /// ||A_i^E (minimized).
    pub product: Option<Dfa>,
    /// A_G (minimized), when it was built.
    pub ag: Option<Dfa>,
}

/// The outcome of a synthesis.
#[derive(Clone, Debug)]
pub struct Synthesis {
    /// Whether plans were found.
    pub status: Status,
    /// Why not, when not.
    pub reason: Option<String>,
    /// The method that found the plans.
    pub method: Option<Method>,
    /// `Some(true)` when L(A) is trace-closed (`None` if not checked).
    pub trace_closed: Option<bool>,
    /// Why L(A) is not trace-closed.
    pub trace_witness: Option<TraceWitness>,
    /// The exact search, when it ran.
    pub search: Option<SearchReport>,
    /// The chosen global word w_g.
    pub word: Option<Vec<Symbol>>,
    /// One plan per robot, when the status is ok.
    pub robots: Vec<RobotPlan>,
    /// The automata.
    pub automata: Automata,
    /// The time each step took, in pipeline order.
    pub timings: Vec<(&'static str, Duration)>,
    /// The mission hash in every table.
    pub mission_hash: u64,
    /// The objective the plans were chosen for.
    pub objective: Objective,
    /// The estimated quality of the chosen plans.
    pub quality: Option<Quality>,
    /// The quality of the first word found (the paper's arbitrary choice),
    /// and that word, when the objective chose another.
    pub baseline: Option<(Quality, Vec<Symbol>)>,
    /// How many distinct sets of service plans were compared.
    pub compared: usize,
    /// For the centralized baseline: the product states it visited.
    pub centralized_states: Option<usize>,
    /// The independent parts the task was decomposed into (empty if none).
    pub parts: Vec<String>,
    /// The minimal DFA of each part, when the task was decomposed (then
    /// `automata.global` is the first part's).
    pub part_automata: Vec<Dfa>,
    /// The task, when its words are judged by derivatives: it was
    /// synthesized on demand (`automata.global` is then `None`).
    pub lazy_task: Option<crate::automata::regex::Ast>,
}

impl Synthesis {
    /// A synthesis with no plan yet (status "no solution exists"), its
    /// automata so far, its tables' mission hash and its objective.
    fn unsolved(automata: Automata, mission_hash: u64, objective: Objective) -> Self {
        Synthesis {
            status: Status::NoSolutionExists,
            reason: None,
            method: None,
            trace_closed: None,
            trace_witness: None,
            search: None,
            word: None,
            robots: Vec::new(),
            automata,
            timings: Vec::new(),
            mission_hash,
            objective,
            quality: None,
            baseline: None,
            compared: 0,
            centralized_states: None,
            parts: Vec::new(),
            part_automata: Vec::new(),
            lazy_task: None,
        }
    }

    /// `true` when the task accepts `word`: by derivatives of the task
    /// when it has no DFA ([`Synthesis::lazy_task`]), else the task's DFA,
    /// or, for a decomposed task, every part's DFA on the word's requests of
    /// that part.
    pub fn accepts(&self, word: &[Symbol]) -> bool {
        if let Some(ast) = &self.lazy_task {
            return onthefly::accepts(ast, word);
        }
        if self.part_automata.is_empty() {
            return self.automata.global.as_ref().is_some_and(|g| g.accepts(word));
        }
        self.part_automata.iter().all(|d| {
            let used: Vec<Symbol> = d.live_transitions().map(|(_, s, _)| s).collect();
            let part: Vec<Symbol> = word.iter().copied().filter(|s| used.contains(s)).collect();
            d.accepts(&part)
        }) && word.iter().all(|s| {
            self.part_automata.iter().any(|d| d.live_transitions().any(|(_, t, _)| t == *s))
        })
    }
}

/// A synthesis that could not run to an answer.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SynthesisError {
    /// An automaton exceeded its size limit.
    #[error("{0}")]
    TooLarge(String),
    /// A synthesized plan failed its own verification (a bug: please report).
    #[error("internal error, a synthesized plan failed verification: {0}")]
    Unverified(String),
    /// A strategy does not fit the table format.
    #[error("robot {robot}: {reason}")]
    Table {
        /// The robot.
        robot: String,
        /// Why.
        reason: String,
    },
}

impl From<crate::automata::TooLarge> for SynthesisError {
    fn from(e: crate::automata::TooLarge) -> Self {
        SynthesisError::TooLarge(e.to_string())
    }
}

impl From<ProductError> for SynthesisError {
    fn from(e: ProductError) -> Self {
        SynthesisError::TooLarge(e.to_string())
    }
}

struct Clock {
    timings: Vec<(&'static str, Duration)>,
    last: Instant,
}

impl Clock {
    fn new() -> Self {
        Clock { timings: Vec::new(), last: Instant::now() }
    }

    fn lap(&mut self, name: &'static str) {
        let now = Instant::now();
        self.timings.push((name, now - self.last));
        self.last = now;
    }
}

/// The local words w|Sigma_i of a global word, one per robot.
pub fn local_words(dist: &crate::automata::Distribution, w: &[Symbol]) -> Vec<Vec<Symbol>> {
    dist.parts().iter().map(|p| w.iter().copied().filter(|&s| p.contains(s)).collect()).collect()
}

/// The language of the team for service plans `plans`: ||_i {s_i}, as a DFA
/// over Sigma (Eq. 3).
///
/// # Errors
/// The product exceeds its size limit.
pub fn team_language(mission: &Mission, plans: &[Vec<Symbol>]) -> Result<Dfa, ProductError> {
    let words: Vec<Dfa> = mission
        .distribution
        .parts()
        .iter()
        .zip(plans)
        .map(|(part, s)| Dfa::word(part.clone(), s))
        .collect();
    let refs: Vec<&Dfa> = words.iter().collect();
    synchronous_product(&refs)
}

/// `true` when the whole trace class of `w` is in L(A): every interleaving
/// the team can produce from the plans w|Sigma_i is accepted.
fn trace_class_inside(
    mission: &Mission,
    global_not: &Dfa,
    w: &[Symbol],
) -> Result<bool, ProductError> {
    let team = team_language(mission, &local_words(&mission.distribution, w))?;
    Ok(intersection(&team, global_not)?.is_empty())
}

/// Visits the accepted words of `dfa` in order of length (then symbol
/// order), one per trace, up to the configured bounds, until `visit`
/// returns a value.
///
/// Partial-order reduction: a word is never extended by a symbol that is
/// independent of its last symbol and smaller than it, since swapping the
/// two gives a smaller word of the same trace. The lexicographically least
/// word of every trace survives (it has no such adjacent pair), so for a
/// trace-closed language every trace is visited; the exact search, which
/// only accepts words whose whole trace class is in L(A), loses nothing
/// either. A layer is also capped at `search_words` words, to bound memory.
fn search_words<T, E>(
    dfa: &Dfa,
    dist: &crate::automata::Distribution,
    config: &Config,
    mut visit: impl FnMut(&[Symbol]) -> Result<Option<T>, E>,
) -> Result<(Option<T>, SearchReport), E> {
    let mut report = SearchReport { words_checked: 0, depth_reached: 0, states: 0, bounded: false };
    if dfa.start().is_dead() {
        return Ok((None, report));
    }
    // Breadth-first over (state, word); in a minimal DFA every live state
    // reaches an accepting one, so no branch is wasted.
    let mut layer = vec![(dfa.start(), Vec::new())];
    for depth in 0..=config.search_depth {
        report.depth_reached = depth;
        let mut next: Vec<(crate::automata::StateId, Vec<Symbol>)> = Vec::new();
        for (q, w) in &layer {
            if dfa.is_accepting(*q) {
                report.words_checked += 1;
                report.states = report.words_checked;
                if let Some(t) = visit(w)? {
                    return Ok((Some(t), report));
                }
                if report.words_checked >= config.search_words {
                    report.bounded = true;
                    return Ok((None, report));
                }
            }
            if depth < config.search_depth {
                for (c, &s) in dfa.alphabet().symbols().iter().enumerate() {
                    let r = dfa.next_by_column(*q, c);
                    let reducible = w.last().is_some_and(|&a| s < a && dist.independent(a, s));
                    if r.is_dead() || reducible {
                        continue;
                    }
                    if next.len() >= config.search_words {
                        report.bounded = true;
                        break;
                    }
                    let mut v = w.clone();
                    v.push(s);
                    next.push((r, v));
                }
            }
        }
        if next.is_empty() {
            // At the depth bound nothing was expanded: the search was
            // bounded if some word could have been extended.
            report.bounded |= depth == config.search_depth
                && layer.iter().any(|(q, _)| {
                    (0..dfa.alphabet().len()).any(|c| !dfa.next_by_column(*q, c).is_dead())
                });
            return Ok((None, report));
        }
        layer = next;
    }
    report.bounded = true;
    Ok((None, report))
}

/// Runs Algorithm 1 (and the exact search) on a mission and a task.
///
/// A task whose top level is a shuffle `T1 & T2 & ..` of parts that no robot
/// shares (no robot serves requests of two parts) is decomposed: each group
/// of parts is synthesized on its own and the plans are combined. That is
/// exact: the team's language is then the shuffle of the groups' languages,
/// each inside its part, so inside the task, and never empty; and it avoids
/// the task's DFA, whose size is the product of the parts'.
///
/// # Errors
/// An automaton too large to build, or a strategy that does not fit the
/// table format. "No plan" is not an error: it is a [`Status`].
pub fn synthesize(
    mission: &Mission,
    task: &Task,
    config: &Config,
) -> Result<Synthesis, SynthesisError> {
    match decompose(mission, task) {
        Some(groups) => synthesize_parts(mission, task, config, &groups),
        None => synthesize_whole(mission, task, config),
    }
}

/// The groups of top-level shuffle operands that no robot connects, as task
/// texts, when there are at least two.
fn decompose(mission: &Mission, task: &Task) -> Option<Vec<String>> {
    use crate::automata::regex::NodeKind;
    let ast = &task.ast;
    let NodeKind::Shuffle(items) = ast.node(ast.root()).kind() else { return None };
    // The robots that own a request of each operand.
    let owners: Vec<Vec<bool>> = items
        .iter()
        .map(|&item| {
            let mut own = vec![false; mission.robots.len()];
            let mut stack = vec![item];
            while let Some(n) = stack.pop() {
                match ast.node(n).kind() {
                    NodeKind::Symbol(s) => {
                        for &i in mission.distribution.owners(*s) {
                            own[i] = true;
                        }
                    }
                    NodeKind::Empty => {}
                    NodeKind::Star(c) | NodeKind::Optional(c) => stack.push(*c),
                    NodeKind::Concat(cs) | NodeKind::Union(cs) | NodeKind::Shuffle(cs) => {
                        stack.extend(cs.iter().copied());
                    }
                }
            }
            own
        })
        .collect();
    // Union-find over operands that share a robot.
    let mut group: Vec<usize> = (0..items.len()).collect();
    fn find(g: &mut [usize], x: usize) -> usize {
        let mut r = x;
        while g[r] != r {
            r = g[r];
        }
        g[x] = r;
        r
    }
    for a in 0..items.len() {
        for b in a + 1..items.len() {
            if owners[a].iter().zip(&owners[b]).any(|(x, y)| *x && *y) {
                let (ra, rb) = (find(&mut group, a), find(&mut group, b));
                group[ra] = rb;
            }
        }
    }
    let mut texts: Vec<(usize, Vec<String>)> = Vec::new();
    for (k, &item) in items.iter().enumerate() {
        let root = find(&mut group, k);
        let text = format!("({})", &task.source[ast.node(item).span()]);
        match texts.iter_mut().find(|(r, _)| *r == root) {
            Some((_, v)) => v.push(text),
            None => texts.push((root, vec![text])),
        }
    }
    (texts.len() > 1).then(|| texts.into_iter().map(|(_, v)| v.join(" & ")).collect())
}

/// Synthesizes each independent group of the task and combines the plans.
fn synthesize_parts(
    mission: &Mission,
    task: &Task,
    config: &Config,
    groups: &[String],
) -> Result<Synthesis, SynthesisError> {
    let hash = strategy::mission_hash(&mission.source, &task.source);
    let mut results = Vec::new();
    for text in groups {
        let part = Task::parse(std::path::Path::new("task part"), text.clone(), &mission.alphabet)
            .map_err(|e| {
                SynthesisError::Unverified(format!("a part of the task does not parse: {e}"))
            })?;
        let s = synthesize_whole(mission, &part, config)?;
        if s.status != Status::Ok {
            let mut s = s;
            s.reason =
                s.reason.map(|r| format!("in the independent part `{text}` of the task: {r}"));
            s.mission_hash = hash;
            s.parts = groups.to_vec();
            return Ok(s);
        }
        results.push(s);
    }
    let mut out = results.remove(0);
    let rest = results;
    let mut timings = out.timings.clone();
    for r in &rest {
        for (name, d) in &r.timings {
            match timings.iter_mut().find(|(n, _)| n == name) {
                Some((_, t)) => *t += *d,
                None => timings.push((name, *d)),
            }
        }
    }
    let mut word = out.word.take().unwrap_or_default();
    for r in &rest {
        word.extend(r.word.iter().flatten().copied());
    }
    // Each robot takes its plan from the group that gives it services.
    for (i, plan) in out.robots.iter_mut().enumerate() {
        if let Some(r) = rest.iter().find(|r| !r.robots[i].service_plan.is_empty()) {
            *plan = r.robots[i].clone();
        }
        plan.table = encode_table(mission, hash, i, &plan.steps)?;
    }
    let rank = |m: Option<Method>| match m {
        Some(Method::ExactSearch) => 3,
        Some(Method::Ag) => 2,
        _ => 1,
    };
    for r in &rest {
        if rank(r.method) > rank(out.method) {
            out.method = r.method;
        }
        out.trace_closed = Some(out.trace_closed == Some(true) && r.trace_closed == Some(true));
        if out.trace_witness.is_none() {
            out.trace_witness = r.trace_witness.clone();
        }
        out.compared = out.compared.max(r.compared);
    }
    let plans: Vec<PlanOut> =
        out.robots.iter().map(|p| (p.ms_plan.clone(), p.distance, Vec::new())).collect();
    out.quality = Some(estimate(mission, &word, &plans, config));
    out.baseline = None;
    out.word = Some(word);
    out.mission_hash = hash;
    out.timings = timings;
    // Each part's DFA when every part was built explicitly; else the whole
    // task's derivatives judge words.
    let globals: Vec<Option<Dfa>> = std::iter::once(&out.automata.global)
        .chain(rest.iter().map(|r| &r.automata.global))
        .cloned()
        .collect();
    if globals.iter().all(Option::is_some) {
        out.part_automata = globals.into_iter().flatten().collect();
        out.lazy_task = None;
    } else {
        out.part_automata = Vec::new();
        out.automata.global = None;
        out.lazy_task = Some(task.ast.clone());
    }
    out.parts = groups.to_vec();
    Ok(out)
}

/// Algorithm 1 on the whole task.
///
/// Explicitly when [`Config::construction`] asks for it, or when it is
/// `Auto` and the task's shuffles are narrow; on demand otherwise, and also
/// when an explicit automaton turns out too large.
fn synthesize_whole(
    mission: &Mission,
    task: &Task,
    config: &Config,
) -> Result<Synthesis, SynthesisError> {
    let shallow = onthefly::certify(&task.ast, &mission.distribution).depth <= onthefly::MAX_DEPTH;
    match config.construction {
        Construction::OnDemand if shallow => synthesize_on_demand(mission, task, config),
        Construction::Auto if shallow && onthefly::applies(mission, task) => {
            synthesize_on_demand(mission, task, config)
        }
        Construction::Auto if shallow => match synthesize_explicit(mission, task, config) {
            Err(SynthesisError::TooLarge(why)) => {
                let mut s = synthesize_on_demand(mission, task, config)?;
                s.timings.insert(0, ("explicit_attempt", Duration::ZERO));
                if s.status != Status::Ok {
                    s.reason = s.reason.map(|r| format!("{r} (the explicit construction: {why})"));
                }
                Ok(s)
            }
            other => other,
        },
        _ => synthesize_explicit(mission, task, config),
    }
}

/// Algorithm 1 with every automaton explicit and minimal: the paper's
/// steps literally.
fn synthesize_explicit(
    mission: &Mission,
    task: &Task,
    config: &Config,
) -> Result<Synthesis, SynthesisError> {
    let mut clock = Clock::new();
    let dist = &mission.distribution;
    let global = task.min_dfa(&mission.alphabet)?;
    clock.lap("global_dfa");
    let projected: Vec<Dfa> =
        dist.parts().iter().map(|p| project(&global, p)).collect::<Result<_, _>>()?;
    clock.lap("projections");
    let products: Vec<Option<Nfa>> = (0..mission.robots.len())
        .map(|i| {
            (!motion::idle(&projected[i]))
                .then(|| motion::implementation_product(mission, i, &projected[i]))
        })
        .collect();
    clock.lap("motion_products");
    let implementable: Vec<Dfa> = products
        .iter()
        .zip(&projected)
        .map(|(p, a)| match p {
            Some(p) => determinize(p).map(|d| minimize(&d)),
            None => Ok(a.clone()),
        })
        .collect::<Result<_, _>>()?;
    drop(products);
    clock.lap("implementable");
    let refs: Vec<&Dfa> = implementable.iter().collect();
    let product = minimize(&synchronous_product(&refs)?);
    clock.lap("synchronous_product");
    let hash = strategy::mission_hash(&mission.source, &task.source);
    let automata =
        Automata { global: Some(global), projected, implementable, product: None, ag: None };
    let mut out = Synthesis::unsolved(automata, hash, config.objective);
    if product.is_empty() {
        out.reason = Some(explain::why_product_empty(
            mission,
            &out.automata.projected,
            &out.automata.implementable,
        ));
        out.automata.product = Some(product);
        out.timings = clock.timings;
        return Ok(out);
    }
    let Some(global) = &out.automata.global else {
        return Err(SynthesisError::Unverified("the task's DFA is missing".into()));
    };
    let witness = check_trace_closed(global, dist).err();
    out.trace_closed = Some(witness.is_none());
    clock.lap("trace_check");
    let ag = match &witness {
        None => minimize(&intersection(global, &product)?),
        Some(_) => {
            let b = intersection(&product, &global.complement())?;
            let b_parts: Vec<Dfa> =
                dist.parts().iter().map(|p| project(&b, p)).collect::<Result<_, _>>()?;
            let b_refs: Vec<&Dfa> = b_parts.iter().collect();
            let b_prod = synchronous_product(&b_refs)?;
            minimize(&intersection(&b_prod.complement(), &product)?)
        }
    };
    clock.lap("ag");
    out.trace_witness = witness.clone();
    let trace_closed = witness.is_none();
    let (candidates, method) = if !ag.is_empty() {
        (ag.clone(), if trace_closed { Method::TraceClosed } else { Method::Ag })
    } else if !trace_closed {
        (minimize(&intersection(global, &product)?), Method::ExactSearch)
    } else {
        // Trace-closed: the method is complete, so no plan exists.
        let shortest = global.shortest_word().unwrap_or_default();
        let why = (0..mission.robots.len())
            .find_map(|i| {
                let s: Vec<Symbol> =
                    shortest.iter().copied().filter(|&x| dist.parts()[i].contains(x)).collect();
                explain::why_robot_cannot(mission, i, &s)
            })
            .unwrap_or_else(|| "the robots cannot agree on the shared requests".into());
        out.reason = Some(format!(
            "no word of the task can be carried out by the team; e.g. for {}: {why}",
            mission.alphabet.format_word(&shortest)
        ));
        out.automata.product = Some(product);
        out.automata.ag = Some(ag);
        out.timings = clock.timings;
        return Ok(out);
    };
    // Words of A_G (or, for the exact search, of L(A) ∩ L(||A_i^E) whose
    // trace class stays in L(A)) in order of length; the first whose shared
    // requests' meetings can be arranged gives the plans. With one location
    // per request that is always the first word.
    let not_a = global.complement();
    let mut meeting_failure = None;
    // With an objective, go on after the first word: compare up to
    // `candidates` distinct sets of service plans (interleavings of one
    // trace give the same plans and are skipped cheaply).
    let mut seen: std::collections::HashSet<Vec<Vec<Symbol>>> = std::collections::HashSet::new();
    let mut best: Option<(Quality, Vec<Symbol>, Vec<PlanOut>)> = None;
    let mut first: Option<(Quality, Vec<Symbol>)> = None;
    // A_G's words are all plans: look at least as deep as its shortest one.
    let depth = match method {
        Method::ExactSearch | Method::Centralized => config.search_depth,
        Method::TraceClosed | Method::Ag => {
            config.search_depth.max(candidates.shortest_word().map_or(0, |w| w.len()))
        }
    };
    let search_config = Config { search_depth: depth, ..*config };
    let (_, report) =
        search_words(&candidates, dist, &search_config, |w| -> Result<_, SynthesisError> {
            if !seen.insert(local_words(dist, w)) {
                return Ok(None);
            }
            if method == Method::ExactSearch && !trace_class_inside(mission, &not_a, w)? {
                return Ok(None);
            }
            match plans(mission, w) {
                Ok(p) => {
                    let q = estimate(mission, w, &p, config);
                    first.get_or_insert_with(|| (q, w.to_vec()));
                    let improves =
                        best.as_ref().is_none_or(|(b, ..)| better(config.objective, &q, b));
                    if improves {
                        best = Some((q, w.to_vec(), p));
                    }
                    let enough =
                        config.objective == Objective::Any || seen.len() >= config.candidates;
                    Ok(enough.then_some(()))
                }
                Err(reason) => {
                    meeting_failure = Some(reason);
                    Ok(None)
                }
            }
        })?;
    out.compared = seen.len();
    let found = best.map(|(q, w, p)| {
        out.quality = Some(q);
        if let Some((fq, fw)) = first.take().filter(|(_, fw)| *fw != w) {
            out.baseline = Some((fq, fw));
        }
        (w, p)
    });
    // The field reports the exact search, and only when it ran.
    if method == Method::ExactSearch {
        out.search = Some(report);
    }
    clock.lap("word");
    out.automata.product = Some(product);
    out.automata.ag = Some(ag);
    let Some((word, ms)) = found else {
        out.status =
            if report.bounded { Status::NoSolutionFound } else { Status::NoSolutionExists };
        let limit = if report.bounded {
            format!(
                "the search was bounded: {} words up to length {} checked (raise --search-depth)",
                report.words_checked, report.depth_reached
            )
        } else {
            format!("all {} words were checked", report.words_checked)
        };
        out.reason = Some(match (&meeting_failure, &out.trace_witness) {
            (Some(m), _) => format!("{m}; no other word works either ({limit})"),
            (None, Some(w)) => format!(
                "the task is not trace-closed ({} accepted, {} not) and no trace-closed part of it is \
                 implementable; {limit}",
                mission.alphabet.format_word(&w.word),
                mission.alphabet.format_word(&w.swapped)
            ),
            (None, None) => format!("no implementable word of the task was found; {limit}"),
        });
        out.timings = clock.timings;
        return Ok(out);
    };
    finish(mission, &mut out, word, ms, method)?;
    clock.lap("plans_and_tables");
    out.timings = clock.timings;
    Ok(out)
}

/// Algorithm 1 on demand: A as derivatives of the task, A_i from the
/// expression with the other robots' requests erased, A_i^E per robot, and
/// one shortest-first search of the lazy product ([`search`]). When the
/// task's expression proves it trace-closed every word of the product is a
/// solution; otherwise a word is one when its whole trace stays in L(A)
/// ([`verify::trace_inside`]), which also covers what the paper's A_G and
/// the exact search decide. The first solution whose meetings can be
/// arranged gives the plans; under an objective, the search goes on for up
/// to `candidates` more solutions within a budget of states.
fn synthesize_on_demand(
    mission: &Mission,
    task: &Task,
    config: &Config,
) -> Result<Synthesis, SynthesisError> {
    use search::{Limits, Mode, Visit};
    let mut clock = Clock::new();
    let dist = &mission.distribution;
    let projected = onthefly::projections(mission, task)?;
    clock.lap("projections");
    let implementable = onthefly::implementable(mission, &projected)?;
    clock.lap("implementable");
    let hash = strategy::mission_hash(&mission.source, &task.source);
    let automata = Automata { global: None, projected, implementable, product: None, ag: None };
    let mut out = Synthesis::unsolved(automata, hash, config.objective);
    out.lazy_task = Some(task.ast.clone());
    if out.automata.implementable.iter().any(Dfa::is_empty) {
        // Certain at once: a robot can carry out none of its local words.
        out.reason = Some(explain::why_product_empty(
            mission,
            &out.automata.projected,
            &out.automata.implementable,
        ));
        out.timings = clock.timings;
        return Ok(out);
    }
    let (mut terms, root) = onthefly::terms_of(&task.ast);
    let closed = terms.trace_closed(root, dist);
    out.trace_closed = closed.then_some(true);
    clock.lap("trace_check");
    let (mut check_terms, check_root) = onthefly::terms_of(&task.ast);
    let space = search::Space::new(dist, &out.automata.implementable);
    // A trace-closed task's search space is finite (states are merged);
    // otherwise traces are, and the depth bounds them as in the explicit
    // exact search (at least one request of every kind).
    let max_depth =
        if closed { usize::MAX } else { config.search_depth.max(mission.alphabet.len() + 1) };
    let limits = Limits { max_states: config.max_states, max_depth };
    let mut f = Judged::default();
    let mut judge = |f: &mut Judged, w: &[Symbol], mode: Mode| -> Visit {
        if !f.seen_locals.insert(local_words(dist, w)) {
            return Visit::Continue;
        }
        if mode == Mode::Exact && !closed {
            match verify::trace_inside(&mut check_terms, check_root, dist, w) {
                verify::TraceVerdict::Inside => {}
                verify::TraceVerdict::Leaves(cex) => {
                    f.refuted.get_or_insert_with(|| (w.to_vec(), cex));
                    return Visit::Continue;
                }
                verify::TraceVerdict::Undecided => {
                    f.undecided += 1;
                    return Visit::Continue;
                }
            }
        }
        match plans(mission, w) {
            Ok(p) => {
                let q = estimate(mission, w, &p, config);
                f.compared += 1;
                f.first.get_or_insert_with(|| (q, w.to_vec()));
                if f.best.as_ref().is_none_or(|(b, ..)| better(config.objective, &q, b)) {
                    f.best = Some((q, w.to_vec(), p));
                }
                // After the first plans, the objective looks at more
                // solutions within this many further states.
                let enough = f.first_only
                    || config.objective == Objective::Any
                    || f.compared >= config.candidates;
                if enough { Visit::Stop } else { Visit::Continue }
            }
            Err(why) => {
                f.meeting_failure = Some(why);
                Visit::Continue
            }
        }
    };
    let mode = if closed { Mode::Closed } else { Mode::Exact };
    f.first_only = true;
    let mut outcome =
        search::search(&space, &mut terms, root, mode, limits, |w| judge(&mut f, w, mode));
    let (mut words, mut states) = (outcome.words, outcome.states);
    f.first_only = false;
    let more = config.objective != Objective::Any && config.candidates > 1;
    if f.best.is_some() && more {
        // The objective: more solutions, other plans. Merged states would
        // hide them (two plans may reach one state), so this search merges
        // only prefixes of one trace, within a few times the first
        // search's states.
        let cap = states.saturating_mul(4).max(states + 10_000).min(limits.max_states);
        let limits = Limits { max_states: cap, ..limits };
        let o = search::search(&space, &mut terms, root, Mode::Exact, limits, |w| {
            judge(&mut f, w, Mode::Exact)
        });
        (words, states) = (words + o.words, states + o.states);
    } else if closed && f.best.is_none() && f.meeting_failure.is_some() {
        // Merged states hide words whose meetings may work where the first
        // ones' did not: search again, merging only prefixes of one trace
        // (meetings depend on the trace alone).
        let limits = Limits { max_depth: config.search_depth, ..limits };
        f.seen_locals.clear();
        outcome = search::search(&space, &mut terms, root, Mode::Exact, limits, |w| {
            judge(&mut f, w, Mode::Exact)
        });
        (words, states) = (words + outcome.words, states + outcome.states);
    }
    out.compared = f.compared;
    out.search = Some(SearchReport {
        words_checked: words,
        depth_reached: outcome.depth,
        states,
        bounded: outcome.bounded,
    });
    clock.lap("word");
    let Judged { best, first, meeting_failure, refuted, undecided, .. } = f;
    let Some((q, word, ms)) = best else {
        let certain = outcome.exhausted && undecided == 0;
        out.status = if certain { Status::NoSolutionExists } else { Status::NoSolutionFound };
        let limit = if outcome.bounded {
            format!(
                "the on-demand search was bounded: {} states built, words up to length {} \
                 examined (raise --max-states or --search-depth)",
                outcome.states, outcome.depth
            )
        } else if undecided > 0 {
            format!(
                "{undecided} words could not be checked within {} states each",
                verify::TRACE_CHECK_BUDGET
            )
        } else {
            format!("all {} states of the reduced product were examined", outcome.states)
        };
        out.reason = Some(match (&meeting_failure, &refuted) {
            (Some(m), _) => format!("{m}; no other word works either ({limit})"),
            (None, Some((w, cex))) => format!(
                "the team can carry out words of the task such as {}, but the task rejects {}, the \
                 same services in another order that the robots cannot rule out (no robot serves \
                 two requests whose order differs); {limit}",
                mission.alphabet.format_word(w),
                mission.alphabet.format_word(cex)
            ),
            (None, None) => format!("no word of the task can be carried out by the team; {limit}"),
        });
        out.timings = clock.timings;
        return Ok(out);
    };
    out.quality = Some(q);
    if let Some((fq, fw)) = first.filter(|(_, fw)| *fw != word) {
        out.baseline = Some((fq, fw));
    }
    let method = if closed { Method::TraceClosed } else { Method::ExactSearch };
    finish(mission, &mut out, word, ms, method)?;
    clock.lap("plans_and_tables");
    out.timings = clock.timings;
    Ok(out)
}

/// What the on-demand search's words gave.
#[derive(Default)]
struct Judged {
    seen_locals: std::collections::HashSet<Vec<Vec<Symbol>>>,
    best: Option<(Quality, Vec<Symbol>, Vec<PlanOut>)>,
    first: Option<(Quality, Vec<Symbol>)>,
    meeting_failure: Option<String>,
    /// A word of the product whose trace leaves the task, and the member
    /// that does.
    refuted: Option<(Vec<Symbol>, Vec<Symbol>)>,
    undecided: usize,
    compared: usize,
    /// Stop at the first plans.
    first_only: bool,
}

/// `true` when `q` beats `best` under the objective (ties: the other measure).
fn better(objective: Objective, q: &Quality, best: &Quality) -> bool {
    match objective {
        Objective::Any => false,
        Objective::Makespan => (q.makespan_s, q.distance_m) < (best.makespan_s, best.distance_m),
        Objective::Distance => (q.distance_m, q.makespan_s) < (best.distance_m, best.makespan_s),
    }
}

/// Steps 9-11 and the tables: strategies, encoded tables, and the checks of
/// Definition 5 and Theorem 1 on everything that is returned.
fn finish(
    mission: &Mission,
    out: &mut Synthesis,
    word: Vec<Symbol>,
    ms: Vec<PlanOut>,
    method: Method,
) -> Result<(), SynthesisError> {
    let dist = &mission.distribution;
    let hash = out.mission_hash;
    for (i, (ms_plan, distance, occurrences)) in ms.into_iter().enumerate() {
        let steps = strategy::steps(mission, dist, i, &ms_plan, &occurrences);
        let bytes = encode_table(mission, hash, i, &steps)?;
        out.robots.push(RobotPlan {
            projected_states: out.automata.projected[i].live_state_count(),
            implementable_states: out.automata.implementable[i].live_state_count(),
            service_plan: motion::service_plan(&ms_plan),
            ms_plan,
            distance,
            steps,
            table: bytes,
        });
    }
    for (i, p) in out.robots.iter().enumerate() {
        verify::check_ms_plan(mission, i, &p.ms_plan).map_err(SynthesisError::Unverified)?;
    }
    let services: Vec<Vec<Symbol>> = out.robots.iter().map(|p| p.service_plan.clone()).collect();
    match (&out.automata.global, &out.lazy_task) {
        (Some(global), _) => verify::check_team(mission, global, &services),
        (None, Some(ast)) => verify::check_team_on_demand(mission, ast, &word, &services),
        (None, None) => Err("nothing to verify the plans against".into()),
    }
    .map_err(SynthesisError::Unverified)?;
    out.status = Status::Ok;
    out.method = Some(method);
    out.word = Some(word);
    Ok(())
}

/// Robot `robot`'s strategy table for `steps`, under mission hash `hash`.
fn encode_table(
    mission: &Mission,
    hash: u64,
    robot: usize,
    steps: &[Step],
) -> Result<Vec<u8>, SynthesisError> {
    let fail = |reason: String| SynthesisError::Table {
        robot: mission.robots[robot].name.clone(),
        reason,
    };
    let header = Header {
        mission_hash: hash,
        robot: robot as u8,
        team: mission.robots.len() as u8,
        requests: mission.alphabet.len() as u16,
        vertices: mission.city.len() as u16,
        steps: u16::try_from(steps.len()).map_err(|_| {
            fail(format!("{} steps, the table holds at most {}", steps.len(), u16::MAX))
        })?,
    };
    table::to_vec(&header, steps).map_err(|e| fail(e.to_string()))
}

type PlanOut = (Vec<MsEntry>, f64, Vec<u16>);

/// The bottom-up baseline (`compile --method centralized`): the task's DFA,
/// then one search of the product of every robot's motion with it
/// ([`centralized::search`]); the word found becomes plans only if its
/// whole trace class is in L(A), checked exactly, and then goes through the
/// same plans, tables and verification as Algorithm 1's.
///
/// # Errors
/// As for [`synthesize`].
pub fn synthesize_centralized(
    mission: &Mission,
    task: &Task,
    config: &Config,
) -> Result<Synthesis, SynthesisError> {
    let mut clock = Clock::new();
    let global = task.min_dfa(&mission.alphabet)?;
    clock.lap("global_dfa");
    let not_a = global.complement();
    let mut failed = Ok(());
    let run = centralized::search(mission, &global, centralized::DEFAULT_LIMIT, |w| {
        match trace_class_inside(mission, &not_a, w) {
            Ok(inside) => inside,
            Err(e) => {
                failed = Err(e);
                true
            }
        }
    });
    failed?;
    clock.lap("centralized_search");
    let automata = Automata {
        projected: vec![Dfa::empty(global.alphabet().clone()); mission.robots.len()],
        implementable: vec![Dfa::empty(global.alphabet().clone()); mission.robots.len()],
        global: Some(global),
        product: None,
        ag: None,
    };
    let hash = strategy::mission_hash(&mission.source, &task.source);
    let mut out = Synthesis::unsolved(automata, hash, Objective::Any);
    out.status = Status::NoSolutionFound;
    out.centralized_states = Some(run.states);
    let Some(word) = run.word else {
        out.status = if run.bounded { Status::NoSolutionFound } else { Status::NoSolutionExists };
        out.reason = Some(if run.bounded {
            format!("the centralized product exceeded {} states", centralized::DEFAULT_LIMIT)
        } else {
            format!(
                "the team cannot carry out any word of the task that wait-and-leave can keep it to \
                 ({} product states searched)",
                run.states
            )
        });
        out.timings = clock.timings;
        return Ok(out);
    };
    let ms = plans(mission, &word).map_err(SynthesisError::Unverified)?;
    out.quality = Some(estimate(mission, &word, &ms, config));
    out.compared = 1;
    finish(mission, &mut out, word, ms, Method::Centralized)?;
    clock.lap("plans_and_tables");
    out.timings = clock.timings;
    Ok(out)
}

/// The team's makespan and distance for `plans` of `word`: each robot
/// drives at `config.speed` between its services, each service takes
/// `config.service`, and a shared service starts when its last owner
/// arrives (wait-and-leave). Evaluated along `word`, which orders every
/// robot's services consistently; any such order gives the same times.
pub fn estimate(mission: &Mission, word: &[Symbol], plans: &[PlanOut], config: &Config) -> Quality {
    let city = &mission.city;
    // legs[i][k]: metres robot i drives before its k-th service.
    let legs: Vec<Vec<f64>> = plans
        .iter()
        .map(|(ms, ..)| {
            let mut legs = Vec::new();
            let mut acc = 0.0;
            let mut last: Option<Vertex> = None;
            for e in ms {
                match *e {
                    MsEntry::Visit(v) => {
                        if let Some(u) = last {
                            acc += city.edge_length(u, v);
                        }
                        last = Some(v);
                    }
                    MsEntry::Serve(_) => {
                        legs.push(acc);
                        acc = 0.0;
                    }
                }
            }
            legs
        })
        .collect();
    let speed = config.speed.max(1e-9);
    let mut time = vec![0.0f64; plans.len()];
    let mut next = vec![0usize; plans.len()];
    for &s in word {
        let owners = mission.distribution.owners(s);
        let start = owners
            .iter()
            .map(|&i| time[i] + legs[i].get(next[i]).copied().unwrap_or(0.0) / speed)
            .fold(0.0, f64::max);
        for &i in owners {
            time[i] = start + config.service;
            next[i] += 1;
        }
    }
    Quality {
        makespan_s: time.iter().copied().fold(0.0, f64::max),
        distance_m: plans.iter().map(|(_, d, _)| d).sum(),
    }
}

/// The meeting places of the shared occurrences of a word, found by bounded
/// backtracking (single-location requests make it a single pass).
struct Meetings<'a> {
    mission: &'a Mission,
    word: &'a [Symbol],
    /// Shared occurrences in word order: position, and the places every
    /// owner may enter.
    shared: Vec<(usize, Vec<Vertex>)>,
    /// Per robot, the positions of its local word in `word`.
    locals: Vec<Vec<usize>>,
    /// The place chosen for each shared occurrence so far.
    chosen: Vec<Option<Vertex>>,
    budget: usize,
}

impl Meetings<'_> {
    /// Where robot `i` may serve each request of its local word.
    fn allowed(&self, i: usize) -> Vec<Vec<Vertex>> {
        let r = &self.mission.robots[i];
        self.locals[i]
            .iter()
            .map(|&p| match self.shared.iter().position(|(q, _)| *q == p) {
                Some(k) => self.chosen[k].map_or_else(|| self.shared[k].1.clone(), |v| vec![v]),
                None => self
                    .mission
                    .locations(self.word[p])
                    .iter()
                    .copied()
                    .filter(|&v| r.may_enter(v))
                    .collect(),
            })
            .collect()
    }

    /// Robot `i`'s shortest MS plan under the current choices.
    fn plan(&self, i: usize) -> Option<(Vec<MsEntry>, f64)> {
        let w: Vec<Symbol> = self.locals[i].iter().map(|&p| self.word[p]).collect();
        motion::shortest_plan(self.mission, i, &w, &self.allowed(i))
    }

    /// Chooses places for the shared occurrences from `k` on.
    fn search(&mut self, k: usize) -> bool {
        if k == self.shared.len() {
            return true;
        }
        let (p, places) = self.shared[k].clone();
        let owners = self.mission.distribution.owners(self.word[p]).to_vec();
        for v in places {
            if self.budget == 0 {
                return false;
            }
            self.budget -= 1;
            self.chosen[k] = Some(v);
            if owners.iter().all(|&i| self.plan(i).is_some()) && self.search(k + 1) {
                return true;
            }
        }
        self.chosen[k] = None;
        false
    }
}

/// Steps 8-11: the local words of `word`, the meeting place of every shared
/// occurrence, and each robot's shortest MS plan.
fn plans(mission: &Mission, word: &[Symbol]) -> Result<Vec<PlanOut>, String> {
    let dist = &mission.distribution;
    let mut count = vec![0u16; mission.alphabet.len()];
    let occ: Vec<u16> = word
        .iter()
        .map(|s| {
            let k = count[s.index()];
            count[s.index()] = k.saturating_add(1);
            k
        })
        .collect();
    let shared: Vec<(usize, Vec<Vertex>)> = (0..word.len())
        .filter(|&p| dist.is_shared(word[p]))
        .map(|p| {
            let owners = dist.owners(word[p]);
            let places = mission
                .locations(word[p])
                .iter()
                .copied()
                .filter(|&v| owners.iter().all(|&i| mission.robots[i].may_enter(v)))
                .collect();
            (p, places)
        })
        .collect();
    let locals: Vec<Vec<usize>> = (0..mission.robots.len())
        .map(|i| (0..word.len()).filter(|&p| dist.parts()[i].contains(word[p])).collect())
        .collect();
    let mut m = Meetings {
        mission,
        word,
        chosen: vec![None; shared.len()],
        shared,
        locals,
        budget: 10_000,
    };
    if !m.search(0) {
        let k = m.chosen.iter().position(Option::is_none).unwrap_or(0);
        let p = m.shared.get(k).map_or(0, |s| s.0);
        let owners: Vec<&str> =
            dist.owners(word[p]).iter().map(|&i| mission.robots[i].name.as_str()).collect();
        return Err(format!(
            "for the chosen word {}, {} cannot meet at a common location of {} for its occurrence {}",
            mission.alphabet.format_word(word),
            owners.join(" and "),
            mission.alphabet.name(word[p]),
            occ[p] + 1
        ));
    }
    (0..mission.robots.len())
        .map(|i| {
            let (plan, d) = m.plan(i).ok_or_else(|| {
                format!("robot {} cannot carry out its service plan", mission.robots[i].name)
            })?;
            let occurrences = m.locals[i].iter().map(|&p| occ[p]).collect();
            Ok((plan, d, occurrences))
        })
        .collect()
}
