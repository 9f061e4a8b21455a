//! Reasons a user can act on, when there is no plan.

use crate::automata::{Dfa, Symbol};
use crate::mission::Mission;
use crate::synthesis::motion::reachable;

fn vertex_list(mission: &Mission, vs: &[crate::mission::Vertex]) -> String {
    let names: Vec<&str> = vs.iter().map(|&v| mission.city.name(v)).collect();
    names.join(", ")
}

/// "P3 (lot of L3)", or "P4, P5 (locations of H1)".
pub fn location_phrase(mission: &Mission, sym: Symbol) -> String {
    let locs = mission.locations(sym);
    let name = mission.alphabet.name(sym);
    match locs {
        [v] => format!("{} ({} of {name})", mission.city.name(*v), mission.city.kind(*v).name()),
        _ => format!("any of {} (locations of {name})", vertex_list(mission, locs)),
    }
}

/// Why robot `robot` cannot serve `word` in order, if it cannot: the first
/// request it cannot reach.
pub fn why_robot_cannot(mission: &Mission, robot: usize, word: &[Symbol]) -> Option<String> {
    let r = &mission.robots[robot];
    let mut at = vec![r.start];
    let mut last: Option<Symbol> = None;
    for &sym in word {
        let reach = reachable(mission, robot, &at);
        let locs = mission.locations(sym);
        let ok: Vec<_> = locs.iter().copied().filter(|v| reach[v.index()]).collect();
        if ok.is_empty() {
            if locs.iter().all(|&v| !r.may_enter(v)) {
                return Some(format!(
                    "robot {} may not enter {} (it is in its avoid list)",
                    r.name,
                    location_phrase(mission, sym)
                ));
            }
            let from = match last {
                None => mission.city.name(r.start).to_owned(),
                Some(prev) if at.len() == 1 => {
                    format!(
                        "{} after serving {}",
                        mission.city.name(at[0]),
                        mission.alphabet.name(prev)
                    )
                }
                Some(prev) => format!("where it serves {}", mission.alphabet.name(prev)),
            };
            return Some(format!(
                "robot {} cannot reach {} from {from}",
                r.name,
                location_phrase(mission, sym)
            ));
        }
        at = ok;
        last = Some(sym);
    }
    None
}

/// `true` when some accepted word of `dfa` contains `sym`.
pub fn uses(dfa: &Dfa, sym: Symbol) -> bool {
    dfa.live_transitions().any(|(_, s, _)| s == sym)
}

/// Why there is no plan when the team's product is empty: the task's own
/// language is (`task_empty`, [`why_task_empty`]), or some robot can carry
/// out none of its local words ([`why_product_empty`]).
pub fn why_none(
    mission: &Mission,
    task: &crate::task::Task,
    task_empty: bool,
    automata: &super::Automata,
) -> String {
    if task_empty {
        why_task_empty(task)
    } else {
        why_product_empty(mission, &automata.projected, &automata.implementable)
    }
}

/// Why a task has no plan when its own language is empty: an
/// unsatisfiable formula (the event semantics: one request a step, so
/// `L1 && L2` never holds), or an expression of no word.
pub fn why_task_empty(task: &crate::task::Task) -> String {
    if task.ast.uses_logic() {
        "the task's formula is unsatisfiable: no run of the team, one request served at each \
         step, satisfies it"
            .into()
    } else {
        "the task's expression denotes no word".into()
    }
}

/// Why the synchronous product of the implementable local tasks is empty.
pub fn why_product_empty(mission: &Mission, projected: &[Dfa], implementable: &[Dfa]) -> String {
    for (i, ae) in implementable.iter().enumerate() {
        if ae.is_empty() {
            let r = &mission.robots[i];
            let shortest = projected[i].shortest_word().unwrap_or_default();
            let why = why_robot_cannot(mission, i, &shortest).unwrap_or_else(|| {
                format!("robot {} cannot implement any word of its part of the task", r.name)
            });
            return format!(
                "{why}, so it cannot do its part of the task (its shortest local word is {})",
                mission.alphabet.format_word(&shortest)
            );
        }
    }
    let dist = &mission.distribution;
    for sym in mission.alphabet.symbols().filter(|&s| dist.is_shared(s)) {
        let owners = dist.owners(sym);
        let names: Vec<&str> = owners.iter().map(|&i| mission.robots[i].name.as_str()).collect();
        let users: Vec<usize> =
            owners.iter().copied().filter(|&i| uses(&implementable[i], sym)).collect();
        if users.is_empty() || users.len() == owners.len() {
            continue;
        }
        let Some(&lazy) = owners.iter().find(|i| !users.contains(i)) else {
            continue;
        };
        let r = &mission.robots[lazy];
        let shared =
            format!("request {} is shared by {}", mission.alphabet.name(sym), names.join(" and "));
        let reach = reachable(mission, lazy, &[r.start]);
        if !mission.locations(sym).iter().any(|v| reach[v.index()]) {
            return format!(
                "{shared}, but {} cannot reach {} from {}",
                r.name,
                location_phrase(mission, sym),
                mission.city.name(r.start)
            );
        }
        return format!("{shared} but {}'s part of the task never serves it", r.name);
    }
    let shared: Vec<&str> = mission
        .alphabet
        .symbols()
        .filter(|&s| dist.is_shared(s))
        .map(|s| mission.alphabet.name(s))
        .collect();
    format!(
        "the robots' implementable parts of the task have no word in common: they cannot agree on \
         the order or the number of the shared requests {}",
        shared.join(", ")
    )
}
