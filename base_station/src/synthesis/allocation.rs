//! Who serves what: the allocation of the requests that any capable robots
//! may serve, read off a team word.
//!
//! A request `pick = { at = .., by = "crane" }` stands in the task for the
//! union of its copies, one per team of capable robots (`pick@C1 +
//! pick@C2`, see `mission::Requests`). The synthesis then runs unchanged:
//! the word it chooses holds one copy per occurrence, so the allocation is
//! chosen together with the plans, for the objective, and Theorem 1 is
//! checked on the copies, whose owners are exactly the team.

use std::collections::{HashMap, HashSet};

use serde::Serialize;

use crate::automata::Symbol;
use crate::automata::regex::{Ast, NodeKind};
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
    (0..mission.robots.len())
        .map(|i| super::motion::reachable(mission, i, &[mission.robots[i].start]))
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

/// How the allocation of a synthesis was decided.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// No request is allocated by capability.
    #[default]
    None,
    /// With the plans: the search chose among every team's copy.
    Exact,
    /// Each choice fixed first to the team that can get there soonest
    /// (nearest capable robots, their load counted), after the exact
    /// search passed its bound.
    Nearest,
}

/// The most states the exact allocation (every team's copy in the search)
/// may build before the synthesis fixes each choice to the nearest team.
pub const EXACT_STATES: usize = 20_000;

/// `true` when `ast` holds a choice among teams: a union with two copies
/// of one request that capable robots may serve.
pub fn has_choices(mission: &Mission, ast: &Ast) -> bool {
    mission.requests.allocates()
        && ast.nodes().iter().any(|n| match n.kind() {
            NodeKind::Union(kids) => !choice_groups(mission, ast, kids).is_empty(),
            _ => false,
        })
}

/// The groups of a union's operands that are copies of one allocated
/// request (two or more of them): the union's choices among teams.
fn choice_groups(
    mission: &Mission,
    ast: &Ast,
    kids: &[crate::automata::regex::NodeId],
) -> Vec<Vec<Symbol>> {
    let mut groups: Vec<(Symbol, Vec<Symbol>)> = Vec::new();
    for &k in kids {
        if let NodeKind::Symbol(s) = ast.node(k).kind() {
            let origin = mission.requests.origin(*s);
            if mission.requests.by[origin.index()].is_some() {
                match groups.iter_mut().find(|(o, _)| *o == origin) {
                    Some((_, v)) => v.push(*s),
                    None => groups.push((origin, vec![*s])),
                }
            }
        }
    }
    groups.into_iter().filter(|(_, v)| v.len() > 1).map(|(_, v)| v).collect()
}

/// The task with every choice among teams fixed to one team: walking the
/// expression in order, each occurrence goes to the able team whose last
/// member would be done with it soonest (the time each robot was given so
/// far, driving at `speed` m/s along shortest paths from where it was sent
/// last, and `service` seconds a service), and every fixed request keeps
/// its owners busy too. A heuristic: the plans it leads to are
/// verified like any others, but a task may have plans only for an
/// allocation it does not pick.
pub fn nearest(mission: &Mission, ast: &Ast, speed: f64, service: f64) -> Ast {
    use crate::automata::regex::NodeId;
    let reach = reachable(mission);
    let n = mission.robots.len();
    let mut at: Vec<Vertex> = mission.robots.iter().map(|r| r.start).collect();
    let mut busy = vec![0.0f64; n];
    let mut dist_from: HashMap<Vertex, Vec<f64>> = HashMap::new();
    // The copies that are choices of a union: not served by themselves.
    let mut options: HashSet<NodeId> = HashSet::new();
    for node in ast.nodes() {
        if let NodeKind::Union(kids) = node.kind() {
            let groups = choice_groups(mission, ast, kids);
            for &k in kids {
                if let NodeKind::Symbol(s) = ast.node(k).kind() {
                    if groups.iter().any(|g| g.contains(s)) {
                        options.insert(k);
                    }
                }
            }
        }
    }
    let mut keep: HashMap<NodeId, Vec<Symbol>> = HashMap::new();
    for id in ast.post_order() {
        match ast.node(id).kind() {
            NodeKind::Symbol(s) if !options.contains(&id) => {
                serve(mission, *s, (speed, service), &mut at, &mut busy, &mut dist_from);
            }
            NodeKind::Union(kids) => {
                for group in choice_groups(mission, ast, kids) {
                    let able = able_teams(mission, &reach, group[0]);
                    let mut candidates: Vec<Symbol> =
                        group.iter().copied().filter(|c| able.contains(c)).collect();
                    if candidates.is_empty() {
                        candidates = group.clone();
                    }
                    // The team whose last member would get there first.
                    let mut best = (candidates[0], f64::INFINITY);
                    for &c in &candidates {
                        let (mut a, mut b) = (at.clone(), busy.clone());
                        let t = serve(mission, c, (speed, service), &mut a, &mut b, &mut dist_from);
                        if t < best.1 {
                            best = (c, t);
                        }
                    }
                    serve(mission, best.0, (speed, service), &mut at, &mut busy, &mut dist_from);
                    keep.entry(id).or_default().push(best.0);
                }
            }
            _ => {}
        }
    }
    let fixed = ast.without_operands(|union, operand| {
        let Some(kept) = keep.get(&union) else { return false };
        options.contains(&operand)
            && matches!(ast.node(operand).kind(), NodeKind::Symbol(s)
                if !kept.contains(s)
                    && kept.iter().any(|k| mission.requests.origin(*k) == mission.requests.origin(*s)))
    });
    // Under a formula's complements, fewer choices may mean more words:
    // keep the task's own words only.
    if ast.uses_logic() { ast.and(&fixed) } else { fixed }
}

/// Symbol `s` served: each owner drives from where it was sent last to
/// the nearest location of `s` and serves it; when the last of them is
/// done (by the time each was given so far).
fn serve(
    mission: &Mission,
    s: Symbol,
    (speed, service): (f64, f64),
    at: &mut [Vertex],
    busy: &mut [f64],
    dist_from: &mut HashMap<Vertex, Vec<f64>>,
) -> f64 {
    let mut last = 0.0f64;
    let owners = mission.distribution.owners(s);
    for &i in owners {
        let d = dist_from.entry(at[i]).or_insert_with(|| distances(mission, at[i]));
        let mut to = (mission.locations(s)[0], f64::INFINITY);
        for &v in mission.locations(s) {
            if d[v.index()] < to.1 {
                to = (v, d[v.index()]);
            }
        }
        busy[i] += if to.1.is_finite() { to.1 / speed.max(1e-9) } else { 1e12 };
        at[i] = to.0;
        last = last.max(busy[i]);
    }
    // A shared service starts when the last owner is there.
    for &i in owners {
        busy[i] = last + service;
    }
    last + service
}

/// Shortest distances (edge lengths, metres) from `from` to every vertex.
fn distances(mission: &Mission, from: Vertex) -> Vec<f64> {
    let (dist, _) = super::motion::distances(mission, from, |_| true);
    dist.into_iter().map(|d| if d == u64::MAX { f64::INFINITY } else { d as f64 / 1e6 }).collect()
}
