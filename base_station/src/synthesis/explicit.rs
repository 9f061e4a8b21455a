//! Algorithm 1 with every automaton explicit and minimal: the paper's steps
//! literally (A, A_i, P_i, A_i^E, ||A_i^E, the diamond check, A_G), and the
//! exact search of L(A) ∩ L(||A_i^E) by length when A_G is empty.

use super::*;

/// Whether the whole trace class of `w` is in L(A) (`global_not` is its
/// complement): every interleaving the team can produce from the plans
/// w|Sigma_i is accepted, or the shortest one that is not.
pub(super) fn trace_class(
    mission: &Mission,
    global_not: &Dfa,
    w: &[Symbol],
) -> Result<candidates::Trace, ProductError> {
    let team = team_language(mission, &local_words(&mission.distribution, w))?;
    Ok(match intersection(&team, global_not)?.shortest_word() {
        None => candidates::Trace::Inside,
        Some(member) => candidates::Trace::Leaves(member),
    })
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
pub(super) fn search_words<T, E>(
    dfa: &Dfa,
    dist: &crate::automata::Distribution,
    config: &Config,
    mut visit: impl FnMut(&[Symbol]) -> Result<Option<T>, E>,
) -> Result<(Option<T>, SearchReport), E> {
    let mut report = SearchReport {
        words_checked: 0,
        depth_reached: 0,
        states: 0,
        task_states: 0,
        bounded: false,
    };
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

/// Algorithm 1 with every automaton explicit and minimal: the paper's
/// steps literally.
pub(super) fn synthesize_explicit(
    mission: &Mission,
    task: &Task,
    config: &Config,
    hash: u64,
) -> Result<Synthesis, SynthesisError> {
    let _busy = super::progress::Busy::new("explicit construction", config.progress);
    let mut clock = Clock::new();
    let dist = &mission.distribution;
    // The task's DFA, the robots' A_i^E and their product are the
    // constructions that grow: each bounded by --max-states.
    let limit = config.max_states;
    let global = crate::automata::compile::min_dfa_with_limit(&task.ast, &mission.alphabet, limit)?;
    clock.lap("global_dfa");
    let projected: Vec<Dfa> =
        dist.parts().iter().map(|p| project(&global, p)).collect::<Result<_, _>>()?;
    clock.lap("projections");
    let products: Vec<Option<Nfa>> = (0..mission.robots.len())
        .map(|i| local::motion_product(mission, i, &projected[i]))
        .collect();
    clock.lap("motion_products");
    let implementable: Vec<Dfa> = products
        .iter()
        .zip(&projected)
        .map(|(p, a)| local::collapse(p.as_ref(), a, limit))
        .collect::<Result<_, _>>()?;
    drop(products);
    clock.lap("implementable");
    let refs: Vec<&Dfa> = implementable.iter().collect();
    let product =
        minimize(&crate::automata::product::synchronous_product_with_limit(&refs, limit)?);
    clock.lap("synchronous_product");
    let automata = Automata {
        global: Some(global),
        built_on_demand: vec![false; projected.len()],
        projected,
        implementable,
        product: None,
        ag: None,
    };
    let mut out = Synthesis::unsolved(Status::NoSolutionFound, automata, hash, config.objective);
    if product.is_empty() {
        // Certain: the team can carry out no word at all.
        out.status = Status::NoSolutionExists;
        let empty_task = out.automata.global.as_ref().is_some_and(Dfa::is_empty);
        out.reason = Some(explain::why_none(mission, task, empty_task, &out.automata));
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
    // A_G's words are plans, but A_G is not complete: a word outside it
    // (whose robots' local words could combine with others outside the
    // task) may still be a plan, so when none of A_G's works out, the
    // exact search of L(A) ∩ L(||A_i^E) follows, keeping every word whose
    // trace class stays in L(A).
    let mut attempts: Vec<(Dfa, Method)> = Vec::new();
    if !ag.is_empty() {
        attempts.push((ag.clone(), if trace_closed { Method::TraceClosed } else { Method::Ag }));
    }
    if !trace_closed {
        attempts.push((minimize(&intersection(global, &product)?), Method::ExactSearch));
    }
    if attempts.is_empty() {
        // Trace-closed: the method is complete, so no plan exists.
        out.status = Status::NoSolutionExists;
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
    }
    // Words in order of length; the first whose shared requests' meetings
    // can be arranged gives the plans (with one location per request that
    // is always the first word); with an objective, up to `candidates`
    // sets of service plans are compared ([`candidates::Candidates`]).
    let not_a = global.complement();
    let mut found = candidates::Candidates::default();
    let mut bounded = false;
    let mut checked = (0usize, 0usize);
    let mut method_found = None;
    for (words, method) in attempts {
        // A_G's words are all plans: look at least as deep as its shortest one.
        let depth = match method {
            Method::ExactSearch | Method::Centralized => config.search_depth,
            Method::TraceClosed | Method::Ag => {
                config.search_depth.max(words.shortest_word().map_or(0, |w| w.len()))
            }
        };
        let search_config = Config { search_depth: depth, ..*config };
        let (_, report) =
            search_words(&words, dist, &search_config, |w| -> Result<_, SynthesisError> {
                // A_G's words keep their traces inside L(A) by construction.
                let trace = |w: &[Symbol]| match method {
                    Method::ExactSearch => trace_class(mission, &not_a, w),
                    _ => Ok(candidates::Trace::Inside),
                };
                let visit = found.judge(mission, config, w, trace)?;
                Ok((visit == search::Visit::Stop).then_some(()))
            })?;
        bounded |= report.bounded;
        checked = (checked.0 + report.words_checked, checked.1.max(report.depth_reached));
        // The field reports the exact search, and only when it ran.
        if method == Method::ExactSearch {
            out.search = Some(report);
        }
        if found.found_any() {
            method_found = Some(method);
            break;
        }
    }
    out.compared = found.compared();
    clock.lap("word");
    out.automata.product = Some(product);
    out.automata.ag = Some(ag);
    let (Some(f), Some(method)) = (found.found(), method_found) else {
        out.status = if bounded { Status::NoSolutionFound } else { Status::NoSolutionExists };
        let limit = if bounded {
            format!(
                "the search was bounded: {} words up to length {} checked (raise --search-depth)",
                checked.0, checked.1
            )
        } else {
            format!("all {} words were checked", checked.0)
        };
        out.reason = Some(found.reason(mission, out.trace_witness.as_ref(), trace_closed, &limit));
        out.timings = clock.timings;
        return Ok(out);
    };
    out.quality = Some(f.quality);
    out.baseline = f.baseline;
    let (word, ms) = (f.word, f.plans);
    finish(mission, &mut out, word, ms, method)?;
    clock.lap("plans_and_tables");
    out.timings = clock.timings;
    Ok(out)
}
