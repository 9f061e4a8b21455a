//! Independent checks of synthesized plans: Definition 5 for each MS plan
//! and Theorem 1 for the team. `synthesize` runs them on every plan it
//! returns, so a wrong plan is a loud internal error, never a silent one.

use crate::automata::{Dfa, Symbol, intersection};
use crate::mission::Mission;
use crate::synthesis::motion::MsEntry;
use crate::synthesis::team_language;

/// Checks that `plan` is an MS plan of robot `robot` (Definition 5): it
/// starts at the robot's start, every request follows a vertex where it
/// occurs and belongs to the robot, and the vertices form a trajectory of
/// T_i (edges of the city or staying put, never entering an avoided vertex).
///
/// # Errors
/// A description of the first violation.
pub fn check_ms_plan(mission: &Mission, robot: usize, plan: &[MsEntry]) -> Result<(), String> {
    let r = &mission.robots[robot];
    let city = &mission.city;
    match plan.first() {
        Some(MsEntry::Visit(v)) if *v == r.start => {}
        _ => {
            return Err(format!("the plan of {} does not start at {}", r.name, city.name(r.start)));
        }
    }
    let mut last_vertex = r.start;
    let mut prev_was_vertex = true;
    for (j, e) in plan.iter().enumerate().skip(1) {
        match *e {
            MsEntry::Visit(v) => {
                if !r.may_enter(v) {
                    return Err(format!("entry {j}: {} may not enter {}", r.name, city.name(v)));
                }
                if !city.has_move(last_vertex, v) {
                    return Err(format!(
                        "entry {j}: no edge {} -> {}",
                        city.name(last_vertex),
                        city.name(v)
                    ));
                }
                last_vertex = v;
                prev_was_vertex = true;
            }
            MsEntry::Serve(s) => {
                let name = mission.alphabet.name(s);
                if !prev_was_vertex {
                    return Err(format!("entry {j}: request {name} does not follow a vertex"));
                }
                if !r.serves.contains(s) {
                    return Err(format!("entry {j}: {} does not serve {name}", r.name));
                }
                if !mission.occurs_at(s, last_vertex) {
                    return Err(format!(
                        "entry {j}: {name} does not occur at {}",
                        city.name(last_vertex)
                    ));
                }
                prev_was_vertex = false;
            }
        }
    }
    Ok(())
}

/// Checks Theorem 1 for service plans `plans`: the team's language
/// ||_i {s_i} is not empty and is included in L(A).
///
/// # Errors
/// A description of the violation: a word the team can produce that the
/// task rejects, or a deadlock (no word at all).
pub fn check_team(mission: &Mission, global: &Dfa, plans: &[Vec<Symbol>]) -> Result<(), String> {
    let team = team_language(mission, plans).map_err(|e| e.to_string())?;
    if team.is_empty() {
        return Err(
            "the robots' service plans deadlock: no team word is consistent with them".into()
        );
    }
    let bad = intersection(&team, &global.complement()).map_err(|e| e.to_string())?;
    match bad.shortest_word() {
        None => Ok(()),
        Some(w) => Err(format!(
            "the team can serve {}, which the task rejects",
            mission.alphabet.format_word(&w)
        )),
    }
}

/// Theorem 1 for plans found on the fly: the expression certifies that the
/// task is trace-closed, `word` is in its language, and every robot's
/// service plan is `word`'s projection onto its requests. The team's words
/// are then exactly the trace of `word` (projection lemma), all in L(A).
///
/// # Errors
/// Which of the three fails.
pub fn check_team_closed(
    mission: &Mission,
    task: &crate::automata::regex::Ast,
    word: &[Symbol],
    plans: &[Vec<Symbol>],
) -> Result<(), String> {
    if !crate::synthesis::onthefly::certify(task, &mission.distribution).trace_closed {
        return Err("the task's expression does not certify it trace-closed".into());
    }
    if !crate::synthesis::onthefly::accepts(task, word) {
        return Err(format!(
            "the chosen word {} is not in the task's language",
            mission.alphabet.format_word(word)
        ));
    }
    let locals = crate::synthesis::local_words(&mission.distribution, word);
    for (i, (p, l)) in plans.iter().zip(&locals).enumerate() {
        if p != l {
            return Err(format!(
                "robot {}'s service plan is not the chosen word's projection",
                mission.robots[i].name
            ));
        }
    }
    Ok(())
}
