//! The word search of Algorithm 1, built on demand: the words of
//! L(A) ∩ L(||A_i^E) by one shortest-first (breadth-first) search of the
//! product of the task's derivatives ([`crate::automata::derive`]) with the
//! robots' implementable automata A_i^E, each state built when the search
//! first reaches it, as a lazy DFA builds only the states a search visits.
//!
//! # Partial-order reduction: persistent sets of robots
//!
//! Requests of robots that share nothing commute, so most interleavings of
//! a team's services are the same plans. At a search state the search
//! follows only the requests of a *closed set of robots* R (Godefroid's
//! persistent sets, 1996, with robots as the processes):
//!
//! - R holds a robot that must still act (its A_i^E state is not accepting,
//!   or it owns a request that every word of the task's derivative holds);
//! - for every robot r in R and every request b robot r may serve next (a
//!   live transition of its A_r^E state), every owner of b is in R.
//!
//! Claim: every solution w from the state has a member of its trace that
//! starts with a request c of R that is enabled. Let c be the first request
//! of w served by a robot of R, w = u c v. Some robot r of R owns c, and c
//! is r's first request in w (u has no request of R's robots), so c is one
//! r may serve next, and all owners of c are in R: no request of u shares an
//! owner with c, so c u v is in the trace of w. That trace is inside L(A)
//! (for [`Mode::Closed`], because L(A) is trace-closed; for
//! [`Mode::Exact`], because a solution's trace is by definition) and inside
//! L(||A_i^E) (a synchronous product is trace-closed), so c is enabled and
//! u v is a solution from the state after c, of the same length. By
//! induction the reduced search reaches a solution as short as the shortest
//! one, whichever R it picks at each state; it picks the R with the fewest
//! requests to follow. A shuffle of n requests that must all happen is then
//! walked in n steps, not 2^n.
//!
//! # Merging states
//!
//! In [`Mode::Closed`] two prefixes that reach the same (derivative, tuple of
//! A_i^E states) have the same solutions, so the state is built once; the
//! search space is finite and an exhausted search proves that no word
//! exists. In [`Mode::Exact`] a word is a solution only when its whole
//! trace is in L(A), which depends on the prefix, not only on the state:
//! prefixes are merged only when they are also the same trace (the same
//! projection onto every robot's requests, by the projection lemma).
//!
//! Known limitations: the merge in [`Mode::Exact`] keys traces by a 64-bit
//! hash of the robots' local words, so a collision could hide a prefix (a
//! missed plan, never a wrong one: every plan is verified); the state and
//! depth limits bound the work, and a search cut by them reports it.

use std::collections::{HashMap, HashSet, VecDeque};

use crate::automata::derive::{TermId, Terms};
use crate::automata::{CELLS_PER_STATE, Dfa, Distribution, StateId, Symbol, state_budget};
use crate::generate::mix64;

/// Which prefixes the search merges.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Prefixes that reach the same state: complete when L(A) is
    /// trace-closed (every word of L(A) ∩ L(||A_i^E) is then a solution);
    /// for another task fast but not complete, its words still judged by
    /// the caller's `visit`.
    Closed,
    /// Only prefixes of one trace: complete for any task, a word being a
    /// solution when its whole trace is in L(A), which `visit` decides.
    Exact,
}

/// The bounds of one search.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// The most search states built.
    pub max_states: usize,
    /// The longest word.
    pub max_depth: usize,
    /// Show progress on standard error ([`super::progress`]).
    pub progress: bool,
}

/// What a search did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Outcome {
    /// Search states built (the lazy product's states).
    pub states: usize,
    /// Accepted words handed to `visit`.
    pub words: usize,
    /// The length of the longest word examined.
    pub depth: usize,
    /// A limit cut the search: words beyond it were not examined.
    pub bounded: bool,
    /// The whole (reduced) search space was examined.
    pub exhausted: bool,
}

/// What `visit` tells the search.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Visit {
    /// Stop: the caller has what it needs.
    Stop,
    /// Go on to the next word.
    Continue,
}

/// A robot's A_i^E in a [`Space`]: explicit, or built as the search asks.
#[derive(Debug)]
pub enum Local<'a> {
    /// A DFA, with per state the requests that have a live transition.
    Explicit(&'a Dfa, Vec<Vec<Symbol>>),
    /// Built on demand ([`super::local::Implementable`]).
    Lazy(Box<super::local::Implementable<'a>>),
}

impl<'a> Local<'a> {
    /// An explicit A_i^E.
    pub fn explicit(d: &'a Dfa) -> Self {
        let next = d
            .states()
            .map(|q| {
                d.alphabet()
                    .symbols()
                    .iter()
                    .copied()
                    .filter(|&a| d.next(q, a).is_some_and(|r| !r.is_dead()))
                    .collect()
            })
            .collect();
        Local::Explicit(d, next)
    }

    fn start(&self) -> StateId {
        match self {
            Local::Explicit(d, _) => d.start(),
            Local::Lazy(l) => l.start(),
        }
    }

    fn is_accepting(&self, q: StateId) -> bool {
        match self {
            Local::Explicit(d, _) => d.is_accepting(q),
            Local::Lazy(l) => l.is_accepting(q),
        }
    }

    /// The state after `a`, [`StateId::DEAD`] when there is none.
    fn next(&mut self, q: StateId, a: Symbol) -> StateId {
        match self {
            Local::Explicit(d, _) => d.next(q, a).unwrap_or(StateId::DEAD),
            Local::Lazy(l) => l.next(q, a),
        }
    }

    /// The lazy A_i^E, when it is one.
    pub fn lazy(&self) -> Option<&super::local::Implementable<'a>> {
        match self {
            Local::Lazy(l) => Some(l),
            Local::Explicit(..) => None,
        }
    }

    /// The requests the robot may serve next at `q`.
    fn enabled(&mut self, q: StateId) -> &[Symbol] {
        match self {
            Local::Explicit(_, next) => &next[q.index()],
            Local::Lazy(l) => l.enabled(q),
        }
    }
}

/// The product of the task's derivatives with the robots' A_i^E.
#[derive(Debug)]
pub struct Space<'a> {
    dist: &'a Distribution,
    local: Vec<Local<'a>>,
}

impl<'a> Space<'a> {
    /// The product space of the robots' explicit A_i^E (`local`, one per
    /// robot of `dist`).
    pub fn new(dist: &'a Distribution, local: &'a [Dfa]) -> Self {
        Space { dist, local: local.iter().map(Local::explicit).collect() }
    }

    /// The product space of the robots' A_i^E of any kind.
    pub fn of(dist: &'a Distribution, local: Vec<Local<'a>>) -> Self {
        Space { dist, local }
    }

    /// The robots' A_i^E, to read what was built.
    pub fn locals(&self) -> &[Local<'a>] {
        &self.local
    }

    fn start(&self) -> Box<[StateId]> {
        self.local.iter().map(Local::start).collect()
    }

    fn accepting(&self, terms: &Terms, t: TermId, q: &[StateId]) -> bool {
        terms.nullable(t) && q.iter().zip(&self.local).all(|(&s, d)| d.is_accepting(s))
    }

    /// The state after `a`, when `a` is enabled.
    fn step(
        &mut self,
        terms: &mut Terms,
        t: TermId,
        q: &[StateId],
        a: Symbol,
    ) -> Option<(TermId, Box<[StateId]>)> {
        let mut q2: Box<[StateId]> = q.into();
        for &i in self.dist.owners(a) {
            let s = self.local[i].next(q2[i], a);
            if s.is_dead() {
                return None;
            }
            q2[i] = s;
        }
        let d = terms.derive(t, a);
        (!terms.is_empty_language(d)).then_some((d, q2))
    }

    /// The requests of the smallest persistent set of robots found at the
    /// state, in symbol order (see the module's documentation); every
    /// request when no robot must act. A robot must act when its A_i^E
    /// state is not accepting, or when it owns a request that every word of
    /// the task's derivative holds (`must`).
    fn persistent(&mut self, q: &[StateId], must: &[Symbol]) -> Vec<Symbol> {
        let robots = q.len();
        let mut must_act = vec![false; robots];
        for &a in must {
            for &o in self.dist.owners(a) {
                must_act[o] = true;
            }
        }
        let waiting: Vec<usize> =
            (0..robots).filter(|&j| must_act[j] || !self.local[j].is_accepting(q[j])).collect();
        // Each robot's next requests, asked of its A_i^E only when needed (a
        // lazy one builds states to answer).
        let mut next: Vec<Option<Vec<Symbol>>> = vec![None; robots];
        let local = &mut self.local;
        let mut fill = |j: usize, next: &mut [Option<Vec<Symbol>>]| {
            if next[j].is_none() {
                next[j] = Some(local[j].enabled(q[j]).to_vec());
            }
        };
        // A robot whose next requests are all its own is a closed set by
        // itself: the cheapest kind, found without any closure.
        let mut own: Option<usize> = None;
        for &j in &waiting {
            fill(j, &mut next);
            let n = next[j].as_deref().unwrap_or(&[]);
            let mine = n.iter().all(|&b| self.dist.owners(b) == [j]);
            let len = |k: usize| next[k].as_ref().map_or(0, Vec::len);
            if mine && own.is_none_or(|o| n.len() < len(o)) {
                own = Some(j);
            }
        }
        if let Some(j) = own {
            return next[j].take().unwrap_or_default();
        }
        // Else the closure of each waiting robot, the smallest kept (a
        // robot inside an earlier closure has a closure inside it too, so
        // it is tried as well).
        let mut best: Option<Vec<Symbol>> = None;
        for &j in &waiting {
            let mut in_r = vec![false; robots];
            let mut todo = vec![j];
            in_r[j] = true;
            let mut t: Vec<Symbol> = Vec::new();
            while let Some(r) = todo.pop() {
                fill(r, &mut next);
                for &b in next[r].as_deref().unwrap_or(&[]) {
                    t.push(b);
                    for &o in self.dist.owners(b) {
                        if !in_r[o] {
                            in_r[o] = true;
                            todo.push(o);
                        }
                    }
                }
            }
            t.sort_unstable();
            t.dedup();
            if best.as_ref().is_none_or(|b| t.len() < b.len()) {
                best = Some(t);
            }
        }
        best.unwrap_or_else(|| (0..self.dist.universe()).filter_map(Symbol::new).collect())
    }
}

/// One built search state.
#[derive(Debug)]
struct Node {
    term: TermId,
    q: Box<[StateId]>,
    parent: u32,
    sym: Option<Symbol>,
    depth: u32,
}

/// Searches the words of L(`root`) ∩ L(||A_i^E) shortest first, handing
/// each accepted word to `visit`
/// (at most one word per merged state, see the module's documentation)
/// until it says [`Visit::Stop`] or the search space or `limits` end.
pub fn search(
    space: &mut Space<'_>,
    terms: &mut Terms,
    root: TermId,
    mode: Mode,
    limits: Limits,
    mut visit: impl FnMut(&[Symbol]) -> Visit,
) -> Outcome {
    let mut out = Outcome::default();
    let start = space.start();
    let start_len = start.len();
    let mut nodes: Vec<Node> =
        vec![Node { term: root, q: start.clone(), parent: u32::MAX, sym: None, depth: 0 }];
    let mut seen: HashSet<(TermId, Box<[StateId]>, u64)> = HashSet::new();
    seen.insert((root, start, 0));
    out.states = 1;
    if terms.is_empty_language(root) {
        out.exhausted = true;
        return out;
    }
    if space.accepting(terms, root, &nodes[0].q) {
        out.words += 1;
        if visit(&[]) == Visit::Stop {
            return out;
        }
    }
    // Memory: each node holds a state per robot, twice (node and seen set).
    let node_limit = state_budget(limits.max_states, 2 * (start_len + 1));
    let mut queue: VecDeque<u32> = VecDeque::from([0]);
    let mut progress = super::progress::Spinner::new("on-demand search", limits.progress);
    while let Some(n) = queue.pop_front() {
        if n % 4096 == 0 {
            progress.tick(nodes.len());
        }
        let (t, q, depth) = {
            let node = &nodes[n as usize];
            (node.term, node.q.clone(), node.depth as usize)
        };
        let moves: Vec<(Symbol, TermId, Box<[StateId]>)> = space
            .persistent(&q, &terms.must(t))
            .into_iter()
            .filter_map(|a| space.step(terms, t, &q, a).map(|(t2, q2)| (a, t2, q2)))
            .collect();
        if depth >= limits.max_depth {
            out.bounded |= !moves.is_empty();
            continue;
        }
        for (a, t2, q2) in moves {
            let trace = match mode {
                Mode::Closed => 0,
                Mode::Exact => trace_hash(&nodes, n, a, space.dist),
            };
            if !seen.insert((t2, q2.clone(), trace)) {
                continue;
            }
            if nodes.len() >= node_limit
                || terms.cells() > limits.max_states.saturating_mul(CELLS_PER_STATE)
            {
                out.bounded = true;
                return out;
            }
            let accepting = space.accepting(terms, t2, &q2);
            nodes.push(Node { term: t2, q: q2, parent: n, sym: Some(a), depth: depth as u32 + 1 });
            out.states = nodes.len();
            out.depth = out.depth.max(depth + 1);
            let id = (nodes.len() - 1) as u32;
            queue.push_back(id);
            if accepting {
                out.words += 1;
                if visit(&word(&nodes, id)) == Visit::Stop {
                    return out;
                }
            }
        }
    }
    out.exhausted = !out.bounded;
    out
}

/// The word of the path to node `n`.
fn word(nodes: &[Node], mut n: u32) -> Vec<Symbol> {
    let mut w = Vec::new();
    while let Some(node) = nodes.get(n as usize) {
        let Some(a) = node.sym else { break };
        w.push(a);
        n = node.parent;
    }
    w.reverse();
    w
}

/// A hash of the trace of the path to node `n` followed by `a`: of every
/// robot's local word (the projection lemma: two words are the same trace
/// when they have the same projections).
fn trace_hash(nodes: &[Node], n: u32, a: Symbol, dist: &Distribution) -> u64 {
    let mut w = word(nodes, n);
    w.push(a);
    let mut per_robot: HashMap<usize, u64> = HashMap::new();
    for s in &w {
        for &i in dist.owners(*s) {
            let h = per_robot.entry(i).or_insert(0xcbf2_9ce4_8422_2325);
            *h = (*h ^ (s.index() as u64 + 1)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    per_robot.into_iter().fold(0u64, |acc, (i, h)| acc.wrapping_add(mix64(h ^ mix64(i as u64 + 1))))
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::automata::regex::parse;
    use crate::automata::{Alphabet, SymbolSet};

    /// `n` robots, robot i serving `a{i}` alone and `h` with all others;
    /// the local automata accept what the task's projection does, as if
    /// the city were no obstacle.
    fn team(n: usize, task: &str) -> (Alphabet, Distribution, Vec<Dfa>, Terms, TermId) {
        let mut names: Vec<String> = (0..n).map(|i| format!("a{i}")).collect();
        names.push("h".into());
        let alpha = Alphabet::new(names.iter().map(String::as_str)).unwrap();
        let h = Symbol::new(n).unwrap();
        let parts: Vec<SymbolSet> =
            (0..n).map(|i| SymbolSet::new(n + 1, [Symbol::new(i).unwrap(), h])).collect();
        let (dist, _, local, terms, root) = fixture(&alpha, parts, task);
        (alpha, dist, local, terms, root)
    }

    /// The task over `alpha` with robots of `parts`: its distribution, its
    /// minimal DFA, the robots' local automata (the task's projections, as
    /// if the city were no obstacle) and its term.
    fn fixture(
        alpha: &Alphabet,
        parts: Vec<SymbolSet>,
        task: &str,
    ) -> (Distribution, Dfa, Vec<Dfa>, Terms, TermId) {
        let dist = Distribution::new(alpha.len(), parts.clone()).unwrap();
        let ast = parse(task, alpha).unwrap();
        let full = crate::automata::compile::min_dfa(&ast, alpha).unwrap();
        let local: Vec<Dfa> = parts
            .iter()
            .map(|p| crate::automata::minimize(&crate::automata::project(&full, p).unwrap()))
            .collect();
        let mut terms = Terms::new();
        let (root, _) = terms.from_ast(&ast);
        (dist, full, local, terms, root)
    }

    fn first(n: usize, task: &str, mode: Mode) -> (Option<Vec<Symbol>>, Outcome) {
        let (_, dist, local, mut terms, root) = team(n, task);
        let mut space = Space::new(&dist, &local);
        let mut found = None;
        let limits = Limits { max_states: 100_000, max_depth: 64, progress: false };
        let o = search(&mut space, &mut terms, root, mode, limits, |w| {
            found = Some(w.to_vec());
            Visit::Stop
        });
        (found, o)
    }

    fn shuffle(n: usize) -> String {
        (0..n).map(|i| format!("a{i}")).collect::<Vec<_>>().join(" & ")
    }

    #[test]
    fn a_shuffle_of_forced_requests_is_walked_in_as_many_steps() {
        let (w, o) = first(12, &format!("({}) h", shuffle(12)), Mode::Closed);
        assert_eq!(w.map(|w| w.len()), Some(13));
        // The root and one state per request: no interleaving is built.
        assert_eq!(o.states, 14, "{o:?}");
    }

    #[test]
    fn the_shortest_word_comes_first() {
        let (w, o) = first(10, &format!("(({}) h)* h", shuffle(10)), Mode::Closed);
        assert_eq!(w, Some(vec![Symbol::new(10).unwrap()]));
        assert!(o.states <= 12, "{o:?}");
    }

    #[test]
    fn an_empty_intersection_is_exhausted_not_bounded() {
        // a0 must come after h for robot 0's task but before it in A.
        let (w, o) = first(2, "a0 h a0", Mode::Closed);
        assert!(w.is_some());
        let (_, dist, _, mut terms, root) = team(2, "a0 h");
        let (_, _, local, ..) = team(2, "h a0");
        let mut space = Space::new(&dist, &local);
        let limits = Limits { max_states: 1000, max_depth: 64, progress: false };
        let o2 = search(&mut space, &mut terms, root, Mode::Exact, limits, |_| Visit::Stop);
        assert_eq!(o2.words, 0);
        assert!(o2.exhausted && !o2.bounded, "{o2:?} {o:?}");
    }

    #[test]
    fn the_state_limit_bounds_the_search() {
        let (_, dist, local, mut terms, root) = team(12, &format!("(({}) h)*", shuffle(12)));
        let mut space = Space::new(&dist, &local);
        let limits = Limits { max_states: 5, max_depth: 64, progress: false };
        let o = search(&mut space, &mut terms, root, Mode::Exact, limits, |_| Visit::Continue);
        assert!(o.bounded && !o.exhausted && o.states <= 5, "{o:?}");
    }

    use proptest::prelude::*;

    /// Random tasks over a, b, c, d.
    fn expr() -> impl Strategy<Value = String> {
        let leaf = prop_oneof![Just("a"), Just("b"), Just("c"), Just("d")].prop_map(str::to_owned);
        leaf.prop_recursive(4, 12, 3, |inner| {
            prop_oneof![
                (inner.clone(), inner.clone()).prop_map(|(x, y)| format!("({x} {y})")),
                (inner.clone(), inner.clone()).prop_map(|(x, y)| format!("({x} + {y})")),
                (inner.clone(), inner.clone()).prop_map(|(x, y)| format!("({x} & {y})")),
                inner.prop_map(|x| format!("({x})*")),
            ]
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1000))]

        /// The persistent-set search, merging only prefixes of one trace,
        /// finds a solution (a word whose whole trace the task accepts) as
        /// short as the shortest one that a search without any reduction
        /// finds by enumerating words; the search merging states finds
        /// only true solutions.
        #[test]
        fn the_reduction_keeps_a_shortest_solution(
            task in expr(),
            robots in 2usize..4,
            masks in proptest::collection::vec(1u8..8, 4),
        ) {
            let alpha = Alphabet::new(["a", "b", "c", "d"]).unwrap();
            // Every request has an owner: the mask's robots, or robot
            // mask mod robots when none of its bits is a robot.
            let own = |s: usize, r: usize| {
                let m = masks[s] & ((1 << robots) - 1);
                if m == 0 { usize::from(masks[s]) % robots == r } else { m & (1 << r) != 0 }
            };
            let parts: Vec<SymbolSet> = (0..robots)
                .map(|r| SymbolSet::new(4, (0..4).filter(|&s| own(s, r)).filter_map(Symbol::new)))
                .collect();
            let (dist, full, local, mut terms, root) = fixture(&alpha, parts.clone(), &task);
            let (mut judge_terms, judge_root) = (terms.clone(), root);
            let mut solution = |w: &[Symbol]| {
                crate::synthesis::verify::naive_member_outside(&mut judge_terms, judge_root, &dist, w)
                    == Some(None)
            };
            // The oracle: every word by length, no reduction, no merging.
            const DEPTH: usize = 5;
            let mut shortest: Option<usize> = None;
            let mut layer: Vec<Vec<Symbol>> = vec![vec![]];
            'by_length: for len in 0..=DEPTH {
                for w in &layer {
                    let in_local = local.iter().zip(&parts).all(|(d, p)| {
                        let lw: Vec<Symbol> = w.iter().copied().filter(|&s| p.contains(s)).collect();
                        d.accepts(&lw)
                    });
                    if in_local && full.accepts(w) && solution(w) {
                        shortest = Some(len);
                        break 'by_length;
                    }
                }
                layer = layer
                    .iter()
                    .flat_map(|w| (0..4).filter_map(Symbol::new).map(move |s| {
                        let mut v = w.clone();
                        v.push(s);
                        v
                    }))
                    .collect();
            }
            let mut space = Space::new(&dist, &local);
            let limits = Limits { max_states: 100_000, max_depth: DEPTH, progress: false };
            let mut first_solution = |mode: Mode| {
                let mut found: Option<Vec<Symbol>> = None;
                search(&mut space, &mut terms, root, mode, limits, |w| {
                    if solution(w) {
                        found = Some(w.to_vec());
                        Visit::Stop
                    } else {
                        Visit::Continue
                    }
                });
                found
            };
            let found = first_solution(Mode::Exact);
            prop_assert_eq!(found.as_ref().map(Vec::len), shortest, "{} with {:?}", task, parts);
            let merged = first_solution(Mode::Closed);
            if let Some(w) = merged {
                prop_assert!(full.accepts(&w) && shortest.is_some_and(|n| w.len() >= n));
            }
        }
    }
}
