//! Synthesis of per-robot plans from the global task: the paper's
//! Algorithm 1, every step real, with every automaton built explicitly
//! where it is small and on demand where it is not (`docs/synthesis.md`).
//!
//! The modules, in the order of the algorithm:
//!
//! ```text
//! 1    A                      task_automaton (derivatives, certificate)   explicit: automata::compile
//! 2-3  A_i, P_i, A_i^E        local (per robot, from the erased task)     explicit: explicit + motion
//! 4-7  ||A_i^E, A_G, words    search (one shortest-first search with      explicit: explicit (A_G,
//!                             persistent sets of robots)                            exact search)
//! 8-11 plans, meeting places  plans, motion
//!      verification           verify (Definition 5, Theorem 1)
//!      strategies, tables     strategy
//! ```
//!
//! [`synthesize`] splits a task into independent parts when it can
//! (`parts`), and each part is synthesized explicitly (`explicit`) or on
//! demand (`on_demand`) by [`Config::construction`]; `centralized` is the
//! bottom-up baseline that the benchmarks compare against. Every plan
//! returned has passed [`verify`].
//!
//! Limitation: for a shared request with several locations, the owners must
//! meet at one of them for each occurrence; the location of every
//! occurrence is chosen by a bounded backtracking search once a word is
//! fixed, and the next word is tried when the meetings cannot be arranged.

pub mod allocation;
mod candidates;
pub mod centralized;
pub mod explain;
mod explicit;
pub mod local;
pub mod motion;
mod on_demand;
mod parts;
mod plans;
pub mod progress;
pub mod replan;
pub mod search;
pub mod strategy;
pub mod task_automaton;
pub mod verify;

use std::time::{Duration, Instant};

use shared_proto::table::{self, Header, Step};

use crate::automata::product::ProductError;
use crate::automata::trace::TraceWitness;
use crate::automata::{
    Dfa, Nfa, Symbol, check_trace_closed, intersection, minimize, project, synchronous_product,
};
use crate::mission::{Mission, Vertex};
use crate::task::Task;
pub use centralized::synthesize_centralized;
use explicit::{synthesize_explicit, trace_class};
use motion::MsEntry;
use on_demand::synthesize_on_demand;
use parts::{decompose, synthesize_parts};
pub use plans::estimate;
use plans::{PlanOut, better, plans};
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
    /// Show the progress of long searches on standard error (when it is a
    /// terminal).
    pub progress: bool,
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
            progress: false,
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

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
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
    /// On demand, the distinct derivatives of the task built: the states
    /// of A that the search actually visited (0 for the explicit search).
    pub task_states: usize,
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
    /// A; `None` when the task was built on demand ([`task_automaton`]).
    pub global: Option<Dfa>,
    /// A_i per robot: whole, or the states the search built of it.
    pub projected: Vec<Dfa>,
    /// A_i^E per robot: whole, or the states the search built of it
    /// (`built_on_demand`).
    pub implementable: Vec<Dfa>,
    /// Per robot, `true` when its A_i and A_i^E were built on demand and
    /// `projected` and `implementable` hold the states the search built.
    pub built_on_demand: Vec<bool>,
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
    /// The plan hash in every table.
    pub plan_hash: u64,
    /// The objective the plans were chosen for.
    pub objective: Objective,
    /// The estimated quality of the chosen plans.
    pub quality: Option<Quality>,
    /// The quality of the first word found (the paper's arbitrary choice),
    /// and that word, when the objective chose another.
    pub baseline: Option<(Quality, Vec<Symbol>)>,
    /// How many distinct sets of service plans were compared.
    pub compared: usize,
    /// How the plans were synthesized: explicitly, on demand, in parts,
    /// or by the centralized baseline.
    pub provenance: Provenance,
    /// The task, when its words are judged by derivatives: it was
    /// synthesized on demand or in parts (`automata.global` is then `None`).
    pub lazy_task: Option<crate::automata::regex::Ast>,
    /// How the teams of requests that capable robots may serve were chosen.
    pub allocation: allocation::Mode,
}

/// How a synthesis was carried out.
#[derive(Clone, Debug)]
pub enum Provenance {
    /// The paper's steps with explicit minimal DFAs: `automata` holds A,
    /// ||A_i^E and A_G.
    Explicit,
    /// On demand ([`search`]): no automaton of the whole task was built;
    /// [`Synthesis::search`] says how many states the search built.
    OnDemand,
    /// Part by part: the task's independent parts, each synthesized on its
    /// own (explicitly or on demand) and the plans combined.
    Parts(Vec<Part>),
    /// The centralized baseline: the product states it visited.
    Centralized {
        /// States of the product of every robot's motion with A visited.
        states: usize,
    },
}

impl Provenance {
    /// The name in reports (`construction` in the JSON).
    pub fn name(&self) -> &'static str {
        match self {
            Provenance::Explicit => "explicit",
            Provenance::OnDemand => "on-demand",
            Provenance::Parts(_) => "parts",
            Provenance::Centralized { .. } => "centralized",
        }
    }
}

impl Synthesis {
    /// The task's independent parts, when it was synthesized part by part.
    pub fn parts(&self) -> &[Part] {
        match &self.provenance {
            Provenance::Parts(p) => p,
            _ => &[],
        }
    }

    /// The product states the centralized baseline visited, when it ran.
    pub fn centralized_states(&self) -> Option<usize> {
        match self.provenance {
            Provenance::Centralized { states } => Some(states),
            _ => None,
        }
    }
}

/// One independent part of a decomposed task, synthesized on its own.
#[derive(Clone, Debug)]
pub struct Part {
    /// The part: the task's shuffle operands that share robots.
    pub task: String,
    /// The robots that serve a request of the part.
    pub robots: Vec<usize>,
    /// The part's A, ||A_i^E and A_G, where they were built (explicitly).
    pub global: Option<Dfa>,
    /// ||A_i^E of the part.
    pub product: Option<Dfa>,
    /// A_G of the part.
    pub ag: Option<Dfa>,
}

impl Synthesis {
    /// A synthesis with no plan yet, `status` saying what is known so far
    /// (a construction claims "no solution exists" only where it proved
    /// it), with its automata so far, its tables' plan hash and its
    /// objective.
    fn unsolved(status: Status, automata: Automata, plan_hash: u64, objective: Objective) -> Self {
        Synthesis {
            status,
            reason: None,
            method: None,
            trace_closed: None,
            trace_witness: None,
            search: None,
            word: None,
            robots: Vec::new(),
            automata,
            timings: Vec::new(),
            plan_hash,
            objective,
            quality: None,
            baseline: None,
            compared: 0,
            provenance: Provenance::Explicit,
            lazy_task: None,
            allocation: allocation::Mode::None,
        }
    }
}

/// A synthesis that could not run to an answer.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SynthesisError {
    /// An automaton of the whole task exceeded its size limit.
    #[error("{0} (raise --max-states, or build on demand: --construction on-demand)")]
    TooLarge(crate::automata::TooLarge),
    /// A product of automata exceeded its size limit.
    #[error("{0}")]
    Product(ProductError),
    /// What is left of a task after a run, written as an expression,
    /// passed the size limit (a replan).
    #[error("{0}")]
    Residual(replan::ResidualError),
    /// One robot's automaton exceeded its size limit.
    #[error(
        "robot {robot}'s {automaton}: {error} (raise --max-states; it grows with the task's length, not with the team)"
    )]
    RobotTooLarge {
        /// The robot.
        robot: String,
        /// Which of its automata.
        automaton: RobotAutomaton,
        /// The limit it passed.
        error: crate::automata::TooLarge,
    },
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

impl SynthesisError {
    /// Whether a construction passed its size limit (another construction,
    /// or a smaller search, may still answer).
    pub fn is_too_large(&self) -> bool {
        matches!(
            self,
            SynthesisError::TooLarge(_)
                | SynthesisError::Product(_)
                | SynthesisError::RobotTooLarge { .. }
                | SynthesisError::Residual(_)
        )
    }
}

/// A robot's automaton that can pass its size limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RobotAutomaton {
    /// A_i: the task with the other robots' requests erased.
    Local,
    /// A_i^E: what the robot can carry out of it in the city.
    Implementable,
}

impl std::fmt::Display for RobotAutomaton {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RobotAutomaton::Local => {
                "local automaton A_i (the task with the other robots' requests erased)"
            }
            RobotAutomaton::Implementable => "implementable automaton A_i^E",
        })
    }
}

impl From<crate::automata::TooLarge> for SynthesisError {
    fn from(e: crate::automata::TooLarge) -> Self {
        SynthesisError::TooLarge(e)
    }
}

impl From<ProductError> for SynthesisError {
    fn from(e: ProductError) -> Self {
        SynthesisError::Product(e)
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
    if !allocation::has_choices(mission, &task.ast) {
        return synthesize_fixed(mission, task, config);
    }
    // Requests that capable robots may serve: first with every team's copy
    // in the search, so the teams are chosen with the plans; past a bound
    // (the copies multiply the states), each choice fixed to the nearest
    // team, and the same pipeline again.
    let exact = Config { max_states: config.max_states.min(allocation::EXACT_STATES), ..*config };
    let why = match synthesize_fixed(mission, task, &exact) {
        Ok(mut s) if s.status != Status::NoSolutionFound => {
            s.allocation = allocation::Mode::Exact;
            return Ok(s);
        }
        Ok(s) => s.reason.unwrap_or_default(),
        Err(e) if e.is_too_large() => e.to_string(),
        Err(e) => return Err(e),
    };
    let fixed = Task {
        source: task.source.clone(),
        ast: allocation::nearest(mission, &task.ast, config.speed, config.service),
    };
    let mut s = synthesize_fixed(mission, &fixed, config)?;
    s.allocation = allocation::Mode::Nearest;
    if s.status != Status::Ok {
        s.status = Status::NoSolutionFound;
        s.reason = Some(format!(
            "with every team's copy, the search was bounded ({why}); with each request given to its nearest capable team: {}",
            s.reason.as_deref().unwrap_or("no plan")
        ));
    }
    Ok(s)
}

/// [`synthesize`] of a task whose teams are fixed (or chosen by the search
/// among the copies in it).
fn synthesize_fixed(
    mission: &Mission,
    task: &Task,
    config: &Config,
) -> Result<Synthesis, SynthesisError> {
    // The one place the plan hash is computed: every table of this
    // synthesis, of every part, carries it.
    let hash = strategy::plan_hash(&mission.source, &task.source);
    match decompose(mission, task) {
        Some(groups) => synthesize_parts(mission, task, config, &groups, hash),
        None => synthesize_whole(mission, task, config, hash),
    }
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
    hash: u64,
) -> Result<Synthesis, SynthesisError> {
    let shape = task_automaton::shape(&task.ast);
    let shallow = shape.shallow();
    match config.construction {
        Construction::OnDemand if shallow => synthesize_on_demand(mission, task, config, hash),
        Construction::Auto if shallow && shape.wide() => {
            synthesize_on_demand(mission, task, config, hash)
        }
        Construction::Auto if shallow => {
            let started = Instant::now();
            match synthesize_explicit(mission, task, config, hash) {
                Err(e) if e.is_too_large() => {
                    let why = e.to_string();
                    let attempt = started.elapsed();
                    let mut s = synthesize_on_demand(mission, task, config, hash)?;
                    s.timings.insert(0, ("explicit_attempt", attempt));
                    if s.status != Status::Ok {
                        s.reason =
                            s.reason.map(|r| format!("{r} (the explicit construction: {why})"));
                    }
                    Ok(s)
                }
                other => other,
            }
        }
        _ => synthesize_explicit(mission, task, config, hash),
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
    let hash = out.plan_hash;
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

/// Robot `robot`'s strategy table for `steps`, under plan hash `hash`.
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
        plan_hash: hash,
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
