//! The bottom-up baseline the paper avoids: the synchronous product of all
//! robots' transition systems with the task automaton, then one search.
//!
//! A state is the tuple of every robot's vertex and a state of A. A move is
//! one robot driving along one edge (interleaving semantics), or a service
//! of a request sigma when A can read it and every owner of sigma stands at
//! one location of it. Breadth-first search from the start positions and
//! A's initial state finds a shortest service word that the team can carry
//! out jointly; the word is then checked for distributability (its whole
//! trace class inside L(A)) before it becomes plans. The product has up to
//! |V|^robots x |A| states: that is the point of the comparison.
//!
//! Limitation: states are (positions, state of A), so two words reaching the
//! same state are not told apart. For a trace-closed task every accepted
//! word is distributable and the search is complete; for other tasks it can
//! miss plans that Algorithm 1 finds.

use super::{
    Automata, Clock, Config, Method, Objective, Status, Synthesis, SynthesisError, estimate,
    finish, plans, strategy, trace_class,
};
use crate::task::Task;
use std::collections::HashMap;
use std::collections::VecDeque;

use crate::automata::{Dfa, StateId, Symbol};
use crate::mission::{Mission, Vertex};

/// The default bound on the states the search may visit.
pub const DEFAULT_LIMIT: usize = 4_000_000;

/// What the centralized search did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CentralizedRun {
    /// A shortest service word the team can carry out together, if any.
    pub word: Option<Vec<Symbol>>,
    /// Product states visited.
    pub states: usize,
    /// `true` when the search stopped at the state limit.
    pub bounded: bool,
}

type Key = (Box<[Vertex]>, StateId);

/// Searches the product of the robots' motions and `global` for the
/// shortest service word that `accept` takes (the synthesis accepts only
/// words whose trace class stays in L(A)).
pub fn search(
    mission: &Mission,
    global: &Dfa,
    limit: usize,
    progress: bool,
    mut accept: impl FnMut(&[Symbol]) -> bool,
) -> CentralizedRun {
    let mut shown = super::progress::Spinner::new("centralized search", progress);
    let mut popped = 0usize;
    let city = &mission.city;
    let starts: Box<[Vertex]> = mission.robots.iter().map(|r| r.start).collect();
    let mut parent: HashMap<Key, Option<(Key, Option<Symbol>)>> = HashMap::new();
    let start: Key = (starts, global.start());
    let mut queue = VecDeque::from([start.clone()]);
    parent.insert(start, None);
    let symbols: Vec<(usize, Symbol)> =
        global.alphabet().symbols().iter().copied().enumerate().collect();
    let mut bounded = false;
    while let Some(key) = queue.pop_front() {
        popped += 1;
        if popped % 4096 == 0 {
            shown.tick(parent.len());
        }
        let (pos, q) = &key;
        if global.is_accepting(*q) {
            let mut word = Vec::new();
            let mut cur = key.clone();
            while let Some(Some((prev, sym))) = parent.get(&cur) {
                if let Some(s) = sym {
                    word.push(*s);
                }
                cur = prev.clone();
            }
            word.reverse();
            if accept(&word) {
                return CentralizedRun { word: Some(word), states: parent.len(), bounded: false };
            }
            // A rejected word is not extended: its motions would hide other
            // words reaching the same states.
            continue;
        }
        let mut next: Vec<(Key, Option<Symbol>)> = Vec::new();
        for (col, sym) in &symbols {
            let r = global.next_by_column(*q, *col);
            if r.is_dead() {
                continue;
            }
            let owners = mission.distribution.owners(*sym);
            let meet = mission.locations(*sym).iter().any(|&v| owners.iter().all(|&i| pos[i] == v));
            if meet {
                next.push(((pos.clone(), r), Some(*sym)));
            }
        }
        for (i, robot) in mission.robots.iter().enumerate() {
            for &w in city.successors(pos[i]) {
                if robot.may_enter(w) {
                    let mut p = pos.clone();
                    p[i] = w;
                    next.push(((p, *q), None));
                }
            }
        }
        for (k, sym) in next {
            if parent.contains_key(&k) {
                continue;
            }
            if parent.len() >= limit {
                bounded = true;
                break;
            }
            parent.insert(k.clone(), Some((key.clone(), sym)));
            queue.push_back(k);
        }
        if bounded {
            break;
        }
    }
    CentralizedRun { word: None, states: parent.len(), bounded }
}

/// The bottom-up baseline (`compile --method centralized`): the task's DFA,
/// then one search of the product of every robot's motion with it
/// ([`search`]); the word found becomes plans only if its
/// whole trace class is in L(A), checked exactly, and then goes through the
/// same plans, tables and verification as Algorithm 1's.
///
/// # Errors
/// As for [`super::synthesize`].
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
    let run = search(mission, &global, DEFAULT_LIMIT, config.progress, |w| {
        match trace_class(mission, &not_a, w) {
            Ok(t) => t == super::candidates::Trace::Inside,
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
        built_on_demand: vec![false; mission.robots.len()],
        global: Some(global),
        product: None,
        ag: None,
    };
    let hash = strategy::plan_hash(&mission.source, &task.source);
    let mut out = Synthesis::unsolved(Status::NoSolutionFound, automata, hash, Objective::Any);
    out.provenance = super::Provenance::Centralized { states: run.states };
    let Some(word) = run.word else {
        out.status = if run.bounded { Status::NoSolutionFound } else { Status::NoSolutionExists };
        out.reason = Some(if run.bounded {
            format!("the centralized product exceeded {} states", DEFAULT_LIMIT)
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
