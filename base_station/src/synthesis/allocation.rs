//! Who serves what: the allocation of the requests that any capable robots
//! may serve, read off a team word.
//!
//! A request `pick = { at = .., by = "crane" }` stands in the task for the
//! union of its copies, one per team of capable robots (`pick@C1 +
//! pick@C2`, see `mission::Requests`). The synthesis then runs unchanged:
//! the word it chooses holds one copy per occurrence, so the allocation is
//! chosen together with the plans, for the objective, and Theorem 1 is
//! checked on the copies, whose owners are exactly the team.

use std::collections::VecDeque;

use serde::Serialize;

use crate::automata::Symbol;
use crate::mission::{Mission, Vertex};
use crate::synthesis::replan::Progress;

/// Whether a team was the only one that could serve an occurrence.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Choice {
    /// Only one team of capable robots can reach the request at all.
    Forced,
    /// Several could: the synthesis chose this one with the plans.
    Chosen,
}

/// One occurrence of an allocated request in the team's word.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Allocated {
    /// The request, as the mission declares it.
    pub request: String,
    /// Which occurrence of it in the word (1-based).
    pub occurrence: usize,
    /// The position of the occurrence in the word (0-based).
    pub position: usize,
    /// The robots that serve it.
    pub by: Vec<String>,
    /// Forced or chosen.
    pub choice: Choice,
    /// How many teams of capable robots can reach the request.
    pub teams: usize,
}

/// `reach[i][v]`: robot `i` can drive from its start to `v` without
/// entering a vertex its `avoid` forbids.
pub fn reachable(mission: &Mission) -> Vec<Vec<bool>> {
    mission
        .robots
        .iter()
        .map(|r| {
            let mut seen = vec![false; mission.city.len()];
            let mut queue = VecDeque::from([r.start]);
            seen[r.start.index()] = true;
            while let Some(u) = queue.pop_front() {
                for &v in mission.city.successors(u) {
                    if !seen[v.index()] && r.may_enter(v) {
                        seen[v.index()] = true;
                        queue.push_back(v);
                    }
                }
            }
            seen
        })
        .collect()
}

/// The copies of `sym`'s declared request whose whole team can reach one
/// of its locations, by `reach` ([`reachable`]).
pub fn able_teams(mission: &Mission, reach: &[Vec<bool>], sym: Symbol) -> Vec<Symbol> {
    let origin = mission.requests.origin(sym);
    mission.requests.copies[origin.index()]
        .iter()
        .copied()
        .filter(|&c| {
            mission
                .distribution
                .owners(c)
                .iter()
                .all(|&i| mission.locations(c).iter().any(|v: &Vertex| reach[i][v.index()]))
        })
        .collect()
}

/// The allocation in `word`: one entry per occurrence of a request that
/// capable robots may serve, in word order. After a replan's `progress`,
/// occurrences count on from those served, and teams with a lost robot do
/// not count.
pub fn allocation(
    mission: &Mission,
    word: &[Symbol],
    progress: Option<&Progress>,
) -> Vec<Allocated> {
    let requests = &mission.requests;
    if !requests.allocates() {
        return Vec::new();
    }
    let mut reach = reachable(mission);
    let mut seen = vec![0usize; requests.names.len()];
    if let Some(p) = progress {
        for &s in &p.served {
            seen[requests.origin(s).index()] += 1;
        }
        for (i, lost) in p.lost.iter().enumerate() {
            if *lost {
                reach[i].fill(false);
            }
        }
    }
    let mut out = Vec::new();
    for (position, &s) in word.iter().enumerate() {
        let origin = requests.origin(s);
        if requests.by[origin.index()].is_none() {
            continue;
        }
        seen[origin.index()] += 1;
        let teams = able_teams(mission, &reach, s).len();
        out.push(Allocated {
            request: requests.names.name(origin).to_owned(),
            occurrence: seen[origin.index()],
            position,
            by: mission
                .distribution
                .owners(s)
                .iter()
                .map(|&i| mission.robots[i].name.clone())
                .collect(),
            choice: if teams <= 1 { Choice::Forced } else { Choice::Chosen },
            teams,
        });
    }
    out
}
