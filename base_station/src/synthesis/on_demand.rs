//! Algorithm 1 on demand: the task's derivatives, the robots' A_i^E and one
//! search of their lazy product ([`super::search`]).

use super::*;

/// Algorithm 1 on demand: A as derivatives of the task, A_i from the
/// expression with the other robots' requests erased, A_i^E per robot, and
/// one shortest-first search of the lazy product ([`search`]). When the
/// task's expression proves it trace-closed every word of the product is a
/// solution; otherwise a word is one when its whole trace stays in L(A)
/// ([`verify::trace_inside`]), which also covers what the paper's A_G and
/// the exact search decide. The first solution whose meetings can be
/// arranged gives the plans; under an objective, the search goes on for up
/// to `candidates` more solutions within a budget of states.
pub(super) fn synthesize_on_demand(
    mission: &Mission,
    task: &Task,
    config: &Config,
    hash: u64,
) -> Result<Synthesis, SynthesisError> {
    use search::{Limits, Mode, Visit};
    let mut clock = Clock::new();
    let dist = &mission.distribution;
    // Per robot, so never exponential in the team, and within --max-states
    // like every other step (a long task makes long local automata).
    let too_large = |automaton, (i, error): (usize, crate::automata::TooLarge)| {
        let robot = mission.robots.get(i).map_or("?", |r| r.name.as_str()).to_owned();
        SynthesisError::RobotTooLarge { robot, automaton, error }
    };
    let a_too_large = |e| too_large(RobotAutomaton::Local, e);
    // A_i and A_i^E on demand: only the states the search reaches are built.
    let locals = local::local_tasks(mission, task, config.max_states).map_err(a_too_large)?;
    clock.lap("projections");
    let (mut terms, root) = task_automaton::terms_of(&task.ast);
    let all: Vec<Symbol> = mission.alphabet.symbols().collect();
    let mut lazy: Vec<local::Implementable<'_>> = locals
        .into_iter()
        .enumerate()
        .map(|(i, a)| local::Implementable::new(mission, i, a))
        .collect();
    let empty: Vec<bool> =
        lazy.iter_mut().map(|l| l.is_empty(config.max_states) == Some(true)).collect();
    // A robot's A_i that passed the bound cut its walk (or the search) short.
    let overflow = |lazy: &[&local::Implementable<'_>]| {
        lazy.iter().enumerate().find_map(|(i, l)| l.overflow().map(|e| a_too_large((i, e))))
    };
    if let Some(e) = overflow(&lazy.iter().collect::<Vec<_>>()) {
        return Err(e);
    }
    if empty.contains(&true) {
        // Certain at once: a robot can carry out none of its local words,
        // or the task has none (an unsatisfiable formula). The explicit
        // A_i and A_i^E say which and why.
        drop(lazy);
        let projected =
            local::projections(mission, task, config.max_states).map_err(a_too_large)?;
        let implementable = local::implementable(mission, &projected, config.max_states)
            .map_err(|e| too_large(RobotAutomaton::Implementable, e))?;
        clock.lap("implementable");
        let mut out = unsolved(task, projected, implementable, false, hash, config);
        out.status = Status::NoSolutionExists;
        let empty_task = task_automaton::certainly_empty(&task.ast, &mut terms, root, &all);
        out.reason = Some(explain::why_none(mission, task, empty_task, &out.automata));
        out.timings = clock.timings;
        return Ok(out);
    }
    clock.lap("implementable");
    let closed = terms.trace_closed(root, dist);
    clock.lap("trace_check");
    // The trace check's own store (the search holds the other mutably).
    let (mut check_terms, check_root) = (terms.clone(), root);
    let mut space = search::Space::of(
        dist,
        lazy.into_iter().map(|l| search::Local::Lazy(Box::new(l))).collect(),
    );
    // A trace-closed task's search space is finite (states are merged);
    // otherwise traces are, and the depth bounds them as in the explicit
    // exact search (at least one request of every kind).
    let max_depth =
        if closed { usize::MAX } else { config.search_depth.max(mission.alphabet.len() + 1) };
    let limits = Limits { max_states: config.max_states, max_depth, progress: config.progress };
    let mut f = candidates::Candidates::default();
    // A word is a solution when its whole trace is in L(A): given when the
    // task is proven trace-closed, checked otherwise.
    let mut judge = |f: &mut candidates::Candidates, w: &[Symbol]| -> Visit {
        let trace = |w: &[Symbol]| -> Result<candidates::Trace, std::convert::Infallible> {
            if closed {
                return Ok(candidates::Trace::Inside);
            }
            Ok(match verify::trace_inside(&mut check_terms, check_root, dist, w) {
                verify::TraceVerdict::Inside => candidates::Trace::Inside,
                verify::TraceVerdict::Leaves(cex) => candidates::Trace::Leaves(cex),
                verify::TraceVerdict::Undecided => candidates::Trace::Undecided,
            })
        };
        match f.judge(mission, config, w, trace) {
            Ok(v) => v,
            Err(never) => match never {},
        }
    };
    // First merging states: complete when the task is proven trace-closed;
    // otherwise fast (a prefix that reaches a state already built is not
    // followed) but not complete, so when it finds nothing, the search is
    // repeated merging only prefixes of one trace.
    f.first_only = true;
    let mut outcome =
        search::search(&mut space, &mut terms, root, Mode::Closed, limits, |w| judge(&mut f, w));
    let (mut words, mut states) = (outcome.words, outcome.states);
    if !closed && !f.found_any() {
        outcome =
            search::search(&mut space, &mut terms, root, Mode::Exact, limits, |w| judge(&mut f, w));
        (words, states) = (words + outcome.words, states + outcome.states);
    }
    f.first_only = false;
    let more = config.objective != Objective::Any && config.candidates > 1;
    if f.found_any() && more {
        // The objective: more solutions, other plans. Merged states would
        // hide them (two plans may reach one state), so this search merges
        // only prefixes of one trace, within a few times the first
        // search's states.
        let cap = states.saturating_mul(4).max(states + 10_000).min(limits.max_states);
        // As deep as the explicit path compares words: the search depth, or
        // the first plans' length when longer.
        let first_len = f.first_len();
        let depth = config.search_depth.max(first_len).min(limits.max_depth);
        let limits = Limits { max_states: cap, max_depth: depth, ..limits };
        let o =
            search::search(&mut space, &mut terms, root, Mode::Exact, limits, |w| judge(&mut f, w));
        (words, states) = (words + o.words, states + o.states);
    } else if closed && !f.found_any() && f.has_meeting_failure() {
        // Merged states hide words whose meetings may work where the first
        // ones' did not: search again, merging only prefixes of one trace
        // (meetings depend on the trace alone).
        let limits = Limits { max_depth: config.search_depth, ..limits };
        f.forget_seen();
        outcome =
            search::search(&mut space, &mut terms, root, Mode::Exact, limits, |w| judge(&mut f, w));
        (words, states) = (words + outcome.words, states + outcome.states);
    }
    // Every robot's A_i^E here is lazy.
    let lazy: Vec<&local::Implementable<'_>> =
        space.locals().iter().filter_map(search::Local::lazy).collect();
    if let Some(e) = overflow(&lazy) {
        return Err(e);
    }
    // What the search built of each A_i and A_i^E, for the summary.
    let (projected, implementable): (Vec<Dfa>, Vec<Dfa>) =
        lazy.iter().map(|l| (l.local_task().built_dfa(), l.built_dfa())).unzip();
    drop(space);
    let mut out = unsolved(task, projected, implementable, true, hash, config);
    out.trace_closed = closed.then_some(true);
    out.compared = f.compared();
    out.search = Some(SearchReport {
        words_checked: words,
        depth_reached: outcome.depth,
        states,
        task_states: terms.len(),
        bounded: outcome.bounded,
    });
    clock.lap("word");
    let undecided = f.undecided();
    let Some(found) = f.found() else {
        let certain = outcome.exhausted && undecided == 0;
        out.status = if certain { Status::NoSolutionExists } else { Status::NoSolutionFound };
        if task_automaton::certainly_empty(&task.ast, &mut terms, root, &all) {
            out.status = Status::NoSolutionExists;
            out.reason = Some(explain::why_task_empty(task));
            out.timings = clock.timings;
            return Ok(out);
        }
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
        out.reason = Some(f.reason(mission, None, closed, &limit));
        out.timings = clock.timings;
        return Ok(out);
    };
    out.quality = Some(found.quality);
    out.baseline = found.baseline;
    let method = if closed { Method::TraceClosed } else { Method::ExactSearch };
    finish(mission, &mut out, found.word, found.plans, method)?;
    clock.lap("plans_and_tables");
    out.timings = clock.timings;
    Ok(out)
}

/// The on-demand result before its plans, with the local automata (`built`
/// when they hold the states the search built).
fn unsolved(
    task: &Task,
    projected: Vec<Dfa>,
    implementable: Vec<Dfa>,
    built: bool,
    hash: u64,
    config: &Config,
) -> Synthesis {
    let built_on_demand = vec![built; projected.len()];
    let automata = Automata {
        global: None,
        projected,
        implementable,
        built_on_demand,
        product: None,
        ag: None,
    };
    let mut out = Synthesis::unsolved(Status::NoSolutionFound, automata, hash, config.objective);
    out.lazy_task = Some(task.ast.clone());
    out.provenance = Provenance::OnDemand;
    out
}
