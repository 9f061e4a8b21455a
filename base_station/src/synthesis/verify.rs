//! Independent checks of synthesized plans: Definition 5 for each MS plan
//! and Theorem 1 for the team. `synthesize` runs them on every plan it
//! returns, so a wrong plan is a loud internal error, never a silent one.

use std::collections::{HashMap, HashSet};

use crate::automata::derive::{TermId, Terms};
use crate::automata::{Dfa, Distribution, Symbol, intersection};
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

/// Whether the whole trace of a word is in the language of term `root`:
/// every interleaving of its robots' local words (the team's words for the
/// service plans that are its projections) is accepted.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TraceVerdict {
    /// Every member of the trace is accepted.
    Inside,
    /// This member of the trace is rejected.
    Leaves(Vec<Symbol>),
    /// The check visited `budget` states without deciding.
    Undecided,
}

/// The most states [`trace_inside`] visits.
pub const TRACE_CHECK_BUDGET: usize = 1_000_000;

/// The members of the trace of a word, walked as tuples of positions in
/// the robots' local words: a request is enabled when it is the next one
/// of every owner (the projection lemma: these are exactly the words with
/// the same projections).
struct TraceWalk<'a> {
    dist: &'a Distribution,
    locals: Vec<Vec<Symbol>>,
}

impl<'a> TraceWalk<'a> {
    fn new(dist: &'a Distribution, word: &[Symbol]) -> Self {
        TraceWalk { dist, locals: crate::synthesis::local_words(dist, word) }
    }

    fn start(&self) -> Box<[u32]> {
        vec![0; self.locals.len()].into()
    }

    fn next_of(&self, pos: &[u32], i: usize) -> Option<Symbol> {
        self.locals[i].get(pos[i] as usize).copied()
    }

    /// The enabled requests, in symbol order.
    fn enabled(&self, pos: &[u32]) -> Vec<Symbol> {
        let mut v: Vec<Symbol> = (0..self.locals.len())
            .filter_map(|i| self.next_of(pos, i))
            .filter(|&a| self.dist.owners(a).iter().all(|&o| self.next_of(pos, o) == Some(a)))
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The positions after the enabled request `a`.
    fn advance(&self, pos: &[u32], a: Symbol) -> Box<[u32]> {
        let mut p: Box<[u32]> = pos.into();
        for &o in self.dist.owners(a) {
            p[o] += 1;
        }
        p
    }

    /// Appends to `w` the rest of a member from `pos` (the smallest enabled
    /// request each time).
    fn complete(&self, pos: &[u32], w: &mut Vec<Symbol>) {
        let mut p: Box<[u32]> = pos.into();
        while let Some(&a) = self.enabled(&p).first() {
            p = self.advance(&p, a);
            w.push(a);
        }
    }

    /// `true` when every local word is done.
    fn at_end(&self, pos: &[u32]) -> bool {
        self.locals.iter().zip(pos).all(|(l, &p)| p as usize == l.len())
    }

    /// How many occurrences of each request are left, as `(least, most)`
    /// bounds for [`Terms::restrict_counts`]. A shared request is in every
    /// owner's local word but is one occurrence: each is counted in the
    /// words of its first owner.
    fn rest_counts(&self, pos: &[u32]) -> Vec<(u32, u32)> {
        let mut need = vec![(0u32, 0u32); self.dist.universe()];
        for (i, local) in self.locals.iter().enumerate() {
            for a in &local[pos[i] as usize..] {
                if self.dist.owners(*a).first() == Some(&i) {
                    if let Some(n) = need.get_mut(a.index()) {
                        *n = (n.0 + 1, n.1 + 1);
                    }
                }
            }
        }
        need
    }
}

/// Decides [`TraceVerdict`] for `word` against term `root` of `terms`.
///
/// A depth-first search of the trace's members (`TraceWalk`) with the
/// task's derivative. A member leaving the task is found as soon as a
/// derivative is empty, so refuting is cheap. Proving is cut short by the
/// certificate ([`Terms::trace_closed`]): at every state the rest of the
/// trace has some count of each request, and when the derivative cut to
/// words of those counts ([`Terms::restrict_counts`], whose language lies
/// between the words of the derivative with those counts and the
/// derivative) proves itself trace-closed, one member of the rest decides
/// for all of them. A request every robot serves is thus a barrier, and an
/// alternative that makes the task untraceable but cannot produce the rest
/// is no obstacle.
pub fn trace_inside(
    terms: &mut Terms,
    root: TermId,
    dist: &Distribution,
    word: &[Symbol],
) -> TraceVerdict {
    let walk = TraceWalk::new(dist, word);
    // Arena of states: positions, term, parent and the request that led here.
    struct At {
        pos: Box<[u32]>,
        term: TermId,
        parent: usize,
        sym: Option<Symbol>,
    }
    let path = |arena: &[At], mut n: usize| {
        let mut w = Vec::new();
        while let Some(a) = arena.get(n) {
            let Some(s) = a.sym else { break };
            w.push(s);
            n = a.parent;
        }
        w.reverse();
        w
    };
    let mut arena = vec![At { pos: walk.start(), term: root, parent: usize::MAX, sym: None }];
    let mut seen: HashSet<(Box<[u32]>, TermId)> = HashSet::new();
    seen.insert((arena[0].pos.clone(), root));
    let mut stack = vec![0usize];
    while let Some(n) = stack.pop() {
        let (pos, t) = (arena[n].pos.clone(), arena[n].term);
        if walk.at_end(&pos) {
            if !terms.nullable(t) {
                return TraceVerdict::Leaves(path(&arena, n));
            }
            continue;
        }
        let restricted = terms.restrict_counts(t, &walk.rest_counts(&pos));
        if terms.trace_closed(restricted, dist) {
            // One member of the rest decides for all.
            let mut w = path(&arena, n);
            let from = w.len();
            walk.complete(&pos, &mut w);
            // (An empty derivative is absorbing: not nullable at the end.)
            let u = w[from..].iter().fold(t, |u, &a| terms.derive(u, a));
            if !terms.nullable(u) {
                return TraceVerdict::Leaves(w);
            }
            continue;
        }
        for a in walk.enabled(&pos) {
            let p = walk.advance(&pos, a);
            let u = terms.derive(t, a);
            if terms.is_empty_language(u) {
                // A whole member: this prefix, then the rest in any order.
                let mut w = path(&arena, n);
                w.push(a);
                walk.complete(&p, &mut w);
                return TraceVerdict::Leaves(w);
            }
            if seen.insert((p.clone(), u)) {
                if seen.len() > TRACE_CHECK_BUDGET {
                    return TraceVerdict::Undecided;
                }
                arena.push(At { pos: p, term: u, parent: n, sym: Some(a) });
                stack.push(arena.len() - 1);
            }
        }
    }
    TraceVerdict::Inside
}

/// Every member of the trace of `word` against term `root`, one by one
/// (no certificate, no shortcut): `Some(None)` when all are accepted,
/// `Some(Some(member))` for one the task rejects, `None` when the trace has
/// more than [`NAIVE_TRACE_STATES`] prefixes.
pub fn naive_member_outside(
    terms: &mut Terms,
    root: TermId,
    dist: &Distribution,
    word: &[Symbol],
) -> Option<Option<Vec<Symbol>>> {
    let walk = TraceWalk::new(dist, word);
    // Breadth-first over position tuples, each with every term its prefixes
    // reach (a set, since different prefixes may reach different terms).
    let mut layer: Layer = HashMap::new();
    layer.insert(walk.start(), vec![(root, Vec::new())]);
    let mut seen = 0usize;
    for _ in 0..=word.len() {
        let mut next: Layer = HashMap::new();
        for (pos, reached) in &layer {
            let enabled = walk.enabled(pos);
            if enabled.is_empty() {
                if let Some((_, w)) = reached.iter().find(|(t, _)| !terms.nullable(*t)) {
                    return Some(Some(w.clone()));
                }
                continue;
            }
            for a in enabled {
                let p = walk.advance(pos, a);
                let entry = next.entry(p.clone()).or_default();
                for (t, w) in reached {
                    let u = terms.derive(*t, a);
                    let mut w2 = w.clone();
                    w2.push(a);
                    if terms.is_empty_language(u) {
                        // A whole member: this prefix, then the rest.
                        walk.complete(&p, &mut w2);
                        return Some(Some(w2));
                    }
                    if !entry.iter().any(|(x, _)| *x == u) {
                        entry.push((u, w2));
                        seen += 1;
                        if seen > NAIVE_TRACE_STATES {
                            return None;
                        }
                    }
                }
            }
        }
        if next.is_empty() {
            return Some(None);
        }
        layer = next;
    }
    Some(None)
}

/// Position tuples, each with the terms its prefixes reach and a prefix
/// for each.
type Layer = HashMap<Box<[u32]>, Vec<(TermId, Vec<Symbol>)>>;

/// The most prefixes [`naive_member_outside`] keeps.
pub const NAIVE_TRACE_STATES: usize = 5_000;

/// Theorem 1 for plans synthesized on demand (no DFA of the task): every
/// robot's service plan is `word`'s projection onto its requests, so the
/// team's words are exactly the trace of `word` (projection lemma), and
/// that whole trace is in the task's language ([`trace_inside`], with the
/// task's derivatives).
///
/// # Errors
/// Which of the two fails, with a member of the trace that the task
/// rejects.
pub fn check_team_on_demand(
    mission: &Mission,
    task: &crate::automata::regex::Ast,
    word: &[Symbol],
    plans: &[Vec<Symbol>],
) -> Result<(), String> {
    let locals = crate::synthesis::local_words(&mission.distribution, word);
    for (i, (p, l)) in plans.iter().zip(&locals).enumerate() {
        if p != l {
            return Err(format!(
                "robot {}'s service plan is not the chosen word's projection",
                mission.robots[i].name
            ));
        }
    }
    let (mut terms, root) = crate::synthesis::task_automaton::terms_of(task);
    // Where the team's words are few, every one of them is checked, with no
    // certificate: a second judgement, independent of the one the search
    // used.
    if let Some(w) = naive_member_outside(&mut terms, root, &mission.distribution, word) {
        return match w {
            None => Ok(()),
            Some(w) => Err(format!(
                "the team can serve {}, which the task rejects",
                mission.alphabet.format_word(&w)
            )),
        };
    }
    match trace_inside(&mut terms, root, &mission.distribution, word) {
        TraceVerdict::Inside => Ok(()),
        TraceVerdict::Leaves(w) => Err(format!(
            "the team can serve {}, which the task rejects",
            mission.alphabet.format_word(&w)
        )),
        TraceVerdict::Undecided => Err(format!(
            "the team's words for {} could not be checked within {TRACE_CHECK_BUDGET} states",
            mission.alphabet.format_word(word)
        )),
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::automata::regex::parse;
    use crate::automata::{Alphabet, SymbolSet};

    /// a: robot 0's; c: robot 1's; b: both robots'.
    fn setup(task: &str) -> (Distribution, Terms, TermId) {
        let alpha = Alphabet::new(["a", "b", "c"]).unwrap();
        let s = |i: usize| Symbol::new(i).unwrap();
        let dist = Distribution::new(
            3,
            vec![SymbolSet::new(3, [s(0), s(1)]), SymbolSet::new(3, [s(1), s(2)])],
        )
        .unwrap();
        let mut terms = Terms::new();
        let (root, _) = terms.from_ast(&parse(task, &alpha).unwrap());
        (dist, terms, root)
    }

    fn word(w: &[usize]) -> Vec<Symbol> {
        w.iter().map(|&i| Symbol::new(i).unwrap()).collect()
    }

    #[test]
    fn a_member_outside_is_found_by_both_judges() {
        // `a c b`: its trace holds `c a b` (a and c share no robot), which
        // the task rejects; the shared b counts once.
        let (dist, mut terms, root) = setup("a c b");
        let w = word(&[0, 2, 1]);
        assert_eq!(
            trace_inside(&mut terms, root, &dist, &w),
            TraceVerdict::Leaves(word(&[2, 0, 1]))
        );
        assert_eq!(naive_member_outside(&mut terms, root, &dist, &w), Some(Some(word(&[2, 0, 1]))));
        // `(a & c) b` holds both orders.
        let (dist, mut terms, root) = setup("(a & c) b");
        assert_eq!(trace_inside(&mut terms, root, &dist, &w), TraceVerdict::Inside);
        assert_eq!(naive_member_outside(&mut terms, root, &dist, &w), Some(None));
        // An alternative that cannot produce the word is no obstacle to the
        // certificate: `(a & c) b + c a` is not trace-closed, `a c b` is safe.
        let (dist, mut terms, root) = setup("(a & c) b + c a");
        assert_eq!(trace_inside(&mut terms, root, &dist, &w), TraceVerdict::Inside);
    }
}
