//! Steps 2-3 on demand: the local automata A_i = A|Sigma_i, from the
//! expression with the other robots' requests erased (projection is a
//! homomorphism, so it commutes with every operator of a regular
//! expression, shuffle included; for a formula, whose complements it does
//! not commute with, see [`projections`]), and
//! the implementable automata A_i^E = collapse(T_i (x) Â_i) (Definition 6),
//! one robot at a time, so never exponential in the team.

use crate::automata::compile::derivative_dfa;
use crate::automata::determinize::determinize_with_limit;
use crate::automata::regex::{Ast, NodeId, NodeKind};
use crate::automata::{Dfa, Nfa, StateId, Symbol, TooLarge, minimize, project};
use std::collections::HashMap;

use crate::mission::{Mission, Vertex};
use crate::task::Task;

/// The task with every request outside `keep` erased (replaced by ε): its
/// projection, for an expression without logic operators.
fn erase(ast: &Ast, keep: &crate::automata::SymbolSet) -> Ast {
    use crate::automata::regex::AstBuilder;
    let mut b = AstBuilder::default();
    let mut map: Vec<Option<NodeId>> = vec![None; ast.nodes().len()];
    for id in ast.post_order() {
        let node = ast.node(id);
        let m = |c: &NodeId| map[c.index()].unwrap_or(*c);
        let kind = match node.kind() {
            NodeKind::Symbol(s) if keep.contains(*s) => NodeKind::Symbol(*s),
            NodeKind::Symbol(_) | NodeKind::Empty => NodeKind::Empty,
            other => {
                let kids: Vec<NodeId> = other.children().iter().map(m).collect();
                other.with_children(&kids)
            }
        };
        map[id.index()] = Some(b.push(kind, node.span()));
    }
    let root = map[ast.root().index()].unwrap_or(ast.root());
    b.finish(root)
}

/// A_i = A|Sigma_i for every robot, from the erased expressions, each
/// within `limit` states.
///
/// A formula's conjuncts are projected one by one (a conjunct without
/// logic operators by erasing, one with them from its automaton by
/// derivatives) and intersected: a language that holds A|Sigma_i, exactly
/// it when there is one conjunct, and never exponential in the team when
/// each conjunct speaks of a few requests. A conjunct whose automaton
/// passes `limit` states counts as Sigma_i*. That is sound for the search,
/// which keeps the task's own derivatives beside the A_i^E: a larger A_i
/// only prunes less.
///
/// # Errors
/// A projection's automaton exceeds `limit` states: the robot's index,
/// and the stage that grew.
pub fn projections(
    mission: &Mission,
    task: &Task,
    limit: usize,
) -> Result<Vec<Dfa>, (usize, TooLarge)> {
    mission
        .distribution
        .parts()
        .iter()
        .enumerate()
        .map(|(i, p)| projection(&task.ast, &mission.alphabet, p, limit).map_err(|e| (i, e)))
        .collect()
}

/// A_i of the task `ast` onto `part` (see [`projections`]).
fn projection(
    ast: &Ast,
    alphabet: &crate::automata::Alphabet,
    part: &crate::automata::SymbolSet,
    limit: usize,
) -> Result<Dfa, TooLarge> {
    // Erasing projects an expression without logic operators. Its DFA by
    // derivatives: Thompson's construction of a shuffle is the product of
    // its operands' automata, exponential in a shuffle as wide as the team
    // (`(Σ* a0 Σ*) & .. & (Σ* a31 Σ*)` erased to robot 0's `a0` is 31
    // copies of `a0*` and one of `a0* a0 a0*`), where the derivatives
    // merge the stars into one (`a0* & a0`, two states).
    let erased = |e: &Ast| derivative_dfa(&erase(e, part), part, limit);
    if !ast.uses_logic() {
        return erased(ast);
    }
    let mut conjuncts = Vec::new();
    let mut stack = vec![ast.root()];
    while let Some(n) = stack.pop() {
        match ast.node(n).kind() {
            NodeKind::And(kids) => stack.extend(kids.iter().copied()),
            _ => conjuncts.push(ast.subtree(n)),
        }
    }
    let mut parts = Vec::new();
    for c in conjuncts {
        let d = if c.uses_logic() {
            match derivative_dfa(&c, &alphabet.full_set(), limit) {
                Ok(d) => project(&d, part)?,
                Err(_) => Dfa::empty(part.clone()).complement(),
            }
        } else {
            erased(&c)?
        };
        if d.is_empty() {
            return Ok(d);
        }
        parts.push(d);
    }
    // One by one, minimized after each: the intersection stays as small as
    // its language allows.
    let mut acc = parts.pop().unwrap_or_else(|| Dfa::empty(part.clone()).complement());
    for d in parts {
        acc = crate::automata::product::synchronous_product_with_limit(&[&acc, &d], limit)
            .map(|p| minimize(&p))
            .map_err(|e| match e {
                crate::automata::product::ProductError::TooLarge(t) => t,
                _ => TooLarge { stage: crate::automata::Stage::Product, limit },
            })?;
    }
    Ok(acc)
}

/// P_i = T_i (x) Â_i of robot `i` (Definition 6), or `None` when the robot
/// has nothing to do (its A_i^E is then A_i itself).
pub fn motion_product(mission: &Mission, i: usize, a_i: &Dfa) -> Option<Nfa> {
    (!super::motion::idle(a_i)).then(|| super::motion::implementation_product(mission, i, a_i))
}

/// A_i^E from P_i (epsilon-closure, determinization within `limit` states,
/// minimization), or A_i when there is no P_i.
///
/// # Errors
/// The determinization exceeds `limit` states.
pub fn collapse(product: Option<&Nfa>, a_i: &Dfa, limit: usize) -> Result<Dfa, TooLarge> {
    match product {
        Some(p) => determinize_with_limit(p, limit).map(|d| minimize(&d)),
        None => Ok(a_i.clone()),
    }
}

/// A_i^E for every robot, one robot at a time (each P_i is dropped once
/// collapsed).
///
/// # Errors
/// A determinization exceeds `limit` states: the robot's index, and the
/// stage.
pub fn implementable(
    mission: &Mission,
    projected: &[Dfa],
    limit: usize,
) -> Result<Vec<Dfa>, (usize, TooLarge)> {
    projected
        .iter()
        .enumerate()
        .map(|(i, a)| {
            collapse(motion_product(mission, i, a).as_ref(), a, limit).map_err(|e| (i, e))
        })
        .collect()
}

/// A_i^E built on demand (Definition 6 without building P_i): the subset
/// construction of P_i = T_i (x) Â_i, one state when a search first asks
/// for it, as a lazy DFA builds only the states a search visits.
///
/// A state of the subset construction is an epsilon-closed set of pairs
/// (vertex, state of A_i). Driving is the only epsilon move, and it keeps
/// the state of A_i, so such a set is a set of pairs (place, q): the robot
/// is anywhere it can reach from `place` with A_i in `q`. A place is the
/// set of vertices reachable from where the robot last served (its
/// start before it serves), interned: two lots with the same reach are one
/// place, so in a city where every vertex reaches every other the state is
/// the set of A_i's states alone. Serving `a` from (place, q) leads to
/// (reach of l, A_i's q after `a`) for each location l of `a` in the place.
///
/// Unlike the explicit A_i^E ([`implementable`]) it is not minimized: two
/// states may have one language, which only makes a search merge less. A
/// state whose A_i states are all dead is [`StateId::DEAD`]; one that can
/// never accept for lack of reach is not detected, and a search simply
/// finds no solution through it.
#[derive(Debug)]
pub struct Implementable<'a> {
    mission: &'a Mission,
    robot: usize,
    a_i: LocalTask,
    /// Per place, the vertices the robot reaches from it.
    places: Vec<Vec<bool>>,
    place_index: HashMap<Vec<bool>, u32>,
    /// Per vertex where the robot served, its place.
    place_of: HashMap<Vertex, u32>,
    /// States by index (0 is the dead state): their pairs, sorted.
    states: Vec<Box<[(u32, StateId)]>>,
    index: HashMap<Box<[(u32, StateId)]>, StateId>,
    accepting: Vec<bool>,
    next: HashMap<(StateId, Symbol), StateId>,
    /// Per state, the requests with a transition to a state not dead.
    enabled: Vec<Option<Vec<Symbol>>>,
}

impl<'a> Implementable<'a> {
    /// Robot `robot`'s A_i^E over its A_i, `a_i`, with only its start built.
    pub fn new(mission: &'a Mission, robot: usize, a_i: LocalTask) -> Self {
        let mut me = Implementable {
            mission,
            robot,
            a_i,
            places: Vec::new(),
            place_index: HashMap::new(),
            place_of: HashMap::new(),
            states: vec![Box::new([])],
            index: HashMap::new(),
            accepting: vec![false],
            next: HashMap::new(),
            enabled: vec![Some(Vec::new())],
        };
        let r = &mission.robots[robot];
        // The start is where the robot is, even in a vertex it may not
        // enter again.
        let onward: Vec<Vertex> =
            mission.city.successors(r.start).iter().copied().filter(|&w| r.may_enter(w)).collect();
        let mut reach = super::motion::reachable(mission, robot, &onward);
        reach[r.start.index()] = true;
        let start_place = me.intern_place(reach);
        let q0 = me.a_i.start();
        if !q0.is_dead() {
            me.intern(vec![(start_place, q0)]);
        }
        me
    }

    fn intern_place(&mut self, reach: Vec<bool>) -> u32 {
        if let Some(&p) = self.place_index.get(&reach) {
            return p;
        }
        let p = u32::try_from(self.places.len()).unwrap_or(u32::MAX);
        self.places.push(reach.clone());
        self.place_index.insert(reach, p);
        p
    }

    fn place_of(&mut self, v: Vertex) -> u32 {
        if let Some(&p) = self.place_of.get(&v) {
            return p;
        }
        let reach = super::motion::reachable(self.mission, self.robot, &[v]);
        let p = self.intern_place(reach);
        self.place_of.insert(v, p);
        p
    }

    fn intern(&mut self, mut pairs: Vec<(u32, StateId)>) -> StateId {
        pairs.sort_unstable();
        pairs.dedup();
        if pairs.is_empty() {
            return StateId::DEAD;
        }
        let key: Box<[(u32, StateId)]> = pairs.into();
        if let Some(&s) = self.index.get(&key) {
            return s;
        }
        let s = StateId::new(self.states.len()).unwrap_or(StateId::DEAD);
        self.accepting.push(key.iter().any(|&(_, q)| self.a_i.is_accepting(q)));
        self.states.push(key.clone());
        self.enabled.push(None);
        self.index.insert(key, s);
        s
    }

    /// The start state ([`StateId::DEAD`] when A_i has no word).
    pub fn start(&self) -> StateId {
        if self.states.len() > 1 { StateId::from_index(1) } else { StateId::DEAD }
    }

    /// `true` when the state accepts.
    pub fn is_accepting(&self, s: StateId) -> bool {
        self.accepting.get(s.index()).copied().unwrap_or(false)
    }

    /// The state after serving `a` ([`StateId::DEAD`] when it cannot).
    pub fn next(&mut self, s: StateId, a: Symbol) -> StateId {
        if s.is_dead() {
            return s;
        }
        if let Some(&t) = self.next.get(&(s, a)) {
            return t;
        }
        let mut pairs = Vec::new();
        let from = self.states[s.index()].clone();
        for &(place, q) in from.iter() {
            let q2 = self.a_i.next(q, a);
            if q2.is_dead() {
                continue;
            }
            for &l in self.mission.locations(a) {
                if self.places[place as usize][l.index()] {
                    let p = self.place_of(l);
                    pairs.push((p, q2));
                }
            }
        }
        let t = self.intern(pairs);
        self.next.insert((s, a), t);
        t
    }

    /// The requests the robot can serve at the state.
    pub fn enabled(&mut self, s: StateId) -> &[Symbol] {
        if self.enabled.get(s.index()).is_some_and(Option::is_none) {
            let syms: Vec<Symbol> = self.a_i.alphabet().symbols().to_vec();
            let live = syms.into_iter().filter(|&a| !self.next(s, a).is_dead()).collect();
            self.enabled[s.index()] = Some(live);
        }
        self.enabled.get(s.index()).and_then(Option::as_deref).unwrap_or(&[])
    }

    /// `Some(true)` when the robot can carry out no word of A_i, by a
    /// depth-first walk to an accepting state within `limit` states;
    /// `None` when the walk passed the limit first.
    pub fn is_empty(&mut self, limit: usize) -> Option<bool> {
        let start = self.start();
        if start.is_dead() {
            return Some(true);
        }
        let mut seen: std::collections::HashSet<StateId> = std::collections::HashSet::from([start]);
        let mut stack = vec![start];
        while let Some(s) = stack.pop() {
            if self.is_accepting(s) {
                return Some(false);
            }
            let next: Vec<StateId> =
                self.enabled(s).to_vec().into_iter().map(|a| self.next(s, a)).collect();
            for t in next {
                if seen.insert(t) {
                    if seen.len() > limit {
                        return None;
                    }
                    stack.push(t);
                }
            }
        }
        Some(true)
    }

    /// The states built so far as a DFA (the transitions not yet asked
    /// for lead to the dead state): what the summary counts.
    pub fn built_dfa(&self) -> Dfa {
        built_dfa(self.a_i.alphabet(), &self.accepting, &self.next)
    }

    /// Its A_i: what was built of it.
    pub fn local_task(&self) -> &LocalTask {
        &self.a_i
    }

    /// The bound its A_i passed, when it did ([`LocalTask::overflow`]).
    pub fn overflow(&self) -> Option<TooLarge> {
        self.a_i.overflow()
    }
}

/// The DFA of the states `accepting[1..]` (state 1 the start, 0 dead) and
/// the transitions `next` that were built.
fn built_dfa(
    alphabet: &crate::automata::SymbolSet,
    accepting: &[bool],
    next: &HashMap<(StateId, Symbol), StateId>,
) -> Dfa {
    use crate::automata::dfa::DfaBuilder;
    let mut b = DfaBuilder::new(alphabet.clone());
    // The builder's states 1.. are ours 1..; its dead state is ours.
    let ids: Vec<StateId> = accepting.iter().skip(1).map(|&acc| b.add_state(acc)).collect();
    for (&(s, a), &t) in next {
        if let (Some(col), false, false) = (alphabet.column(a), t.is_dead(), s.is_dead()) {
            b.set(ids[s.index() - 1], col, ids[t.index() - 1]);
        }
    }
    match ids.first() {
        Some(&start) => b.build(start),
        None => Dfa::empty(alphabet.clone()),
    }
}

/// A robot's A_i for the on-demand search: explicit (a formula's, from its
/// conjuncts' projections), or the derivatives of the task with the other
/// robots' requests erased, each state built when the search asks for it.
#[derive(Debug)]
pub enum LocalTask {
    /// A DFA.
    Dfa(Dfa),
    /// Derivatives of the erased expression.
    Terms(Box<LazyTerms>),
}

/// A_i by derivatives on demand (state 1 is the root, 0 the dead state).
#[derive(Debug)]
pub struct LazyTerms {
    terms: crate::automata::derive::Terms,
    alphabet: crate::automata::SymbolSet,
    of: Vec<crate::automata::derive::TermId>,
    ids: HashMap<crate::automata::derive::TermId, StateId>,
    accepting: Vec<bool>,
    next: HashMap<(StateId, Symbol), StateId>,
    /// The most states it may build (and `CELLS_PER_STATE` cells of terms
    /// per state); past it, what would be a new state is dead and
    /// `overflow` says so.
    limit: usize,
    overflow: bool,
}

impl LocalTask {
    /// A_i by derivatives of `ast` (an expression without logic operators)
    /// over the requests `part`, within `limit` states.
    pub fn lazy(ast: &Ast, part: &crate::automata::SymbolSet, limit: usize) -> LocalTask {
        use crate::automata::derive::Terms;
        let mut terms = Terms::new();
        let (root, _) = terms.from_ast(&erase(ast, part));
        let mut l = LazyTerms {
            terms,
            alphabet: part.clone(),
            of: vec![Terms::EMPTY],
            ids: HashMap::from([(Terms::EMPTY, StateId::DEAD)]),
            accepting: vec![false],
            next: HashMap::new(),
            limit,
            overflow: false,
        };
        l.intern(root);
        LocalTask::Terms(Box::new(l))
    }

    /// Its requests.
    pub fn alphabet(&self) -> &crate::automata::SymbolSet {
        match self {
            LocalTask::Dfa(d) => d.alphabet(),
            LocalTask::Terms(l) => &l.alphabet,
        }
    }

    /// The start state.
    pub fn start(&self) -> StateId {
        match self {
            LocalTask::Dfa(d) => d.start(),
            LocalTask::Terms(l) => {
                if l.of.len() > 1 {
                    StateId::from_index(1)
                } else {
                    StateId::DEAD
                }
            }
        }
    }

    /// `true` when the state accepts.
    pub fn is_accepting(&self, q: StateId) -> bool {
        match self {
            LocalTask::Dfa(d) => d.is_accepting(q),
            LocalTask::Terms(l) => l.accepting.get(q.index()).copied().unwrap_or(false),
        }
    }

    /// The state after `a` ([`StateId::DEAD`] when there is none).
    pub fn next(&mut self, q: StateId, a: Symbol) -> StateId {
        match self {
            LocalTask::Dfa(d) => d.next(q, a).unwrap_or(StateId::DEAD),
            LocalTask::Terms(l) => {
                if q.is_dead() || !l.alphabet.contains(a) {
                    return StateId::DEAD;
                }
                if let Some(&r) = l.next.get(&(q, a)) {
                    return r;
                }
                let d = l.terms.derive(l.of[q.index()], a);
                let r = l.intern(d);
                l.next.insert((q, a), r);
                r
            }
        }
    }

    /// The bound it passed, when it did: a search of it missed states and
    /// its answer does not count.
    pub fn overflow(&self) -> Option<TooLarge> {
        match self {
            LocalTask::Terms(l) if l.overflow => {
                Some(TooLarge { stage: crate::automata::Stage::Derivatives, limit: l.limit })
            }
            _ => None,
        }
    }

    /// What was built of it, as a DFA (all of it when explicit).
    pub fn built_dfa(&self) -> Dfa {
        match self {
            LocalTask::Dfa(d) => d.clone(),
            LocalTask::Terms(l) => built_dfa(&l.alphabet, &l.accepting, &l.next),
        }
    }
}

impl LazyTerms {
    /// The state of term `t` (an expression's term other than `∅` has a
    /// word, so `∅` is the only dead one).
    fn intern(&mut self, t: crate::automata::derive::TermId) -> StateId {
        if let Some(&q) = self.ids.get(&t) {
            return q;
        }
        // The states, and the store's cells (a long concatenation's
        // derivatives are as long), like every other automaton's bound.
        let cells = self.limit.saturating_mul(crate::automata::CELLS_PER_STATE);
        if self.of.len() > self.limit || self.terms.cells() > cells {
            self.overflow = true;
            return StateId::DEAD;
        }
        let q = StateId::new(self.of.len()).unwrap_or(StateId::DEAD);
        self.of.push(t);
        self.accepting.push(self.terms.nullable(t));
        self.ids.insert(t, q);
        q
    }
}

/// Every robot's A_i for the on-demand search: by derivatives on demand
/// for an expression, explicit for a formula ([`projections`]).
///
/// # Errors
/// A formula's projection exceeds `limit` states: the robot's index and
/// the stage.
pub fn local_tasks(
    mission: &Mission,
    task: &Task,
    limit: usize,
) -> Result<Vec<LocalTask>, (usize, TooLarge)> {
    if task.ast.uses_logic() {
        return Ok(projections(mission, task, limit)?.into_iter().map(LocalTask::Dfa).collect());
    }
    Ok(mission.distribution.parts().iter().map(|p| LocalTask::lazy(&task.ast, p, limit)).collect())
}
