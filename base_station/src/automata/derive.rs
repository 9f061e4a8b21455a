//! Brzozowski derivatives of task expressions, shuffle included: the task's
//! automaton explored on the fly, one state per expression reached, instead
//! of built whole. The subset construction of `(a1 & a2 & ... & a32) H` has
//! 2^32 states; the derivatives along one word of it are 33 expressions.
//!
//! Terms are hash-consed and kept in a normal form (unions flattened, sorted
//! and without duplicates, `∅` and `ε` simplified away, shuffles flattened
//! and sorted), which keeps the derivatives of an expression finitely many.
//! The derivative rules (`d_a`):
//!
//! ```text
//! d_a(a) = ε        d_a(b) = d_a(ε) = d_a(∅) = ∅
//! d_a(E + F) = d_a(E) + d_a(F)
//! d_a(E F)   = d_a(E) F + (d_a(F) if E is nullable)
//! d_a(E & F) = d_a(E) & F + E & d_a(F)
//! d_a(E*)    = d_a(E) E*
//! ```
//!
//! The logic operators of formulas (LTLf tasks, [`crate::automata::ltlf`])
//! have derivatives too, which are the formula's progression: with `Σ*`
//! written `⊤` and `Σ+` (`!()`) written `⊤+`,
//!
//! ```text
//! d_a(!E)      = !d_a(E)            d_a(E && F) = d_a(E) && d_a(F)
//! d_a(X E)     = E && ⊤+            (a next position exists, and E holds there)
//! d_a(E U F)   = d_a(F) + (d_a(E) && ⊤+ && E U F)
//! ```
//!
//! `X E` is never nullable and `E U F` is when `F` is. Intersections are
//! kept flattened, sorted and distributed over unions (a union of
//! intersections of operands that are neither), and complements of
//! complements cancel, so the progressions of a formula are finitely many
//! terms like the derivatives of an expression.
//!
//! Derivation recurses on the term's structure; callers bound the depth of
//! the expressions they hand in (`from_ast` reports it).

use std::collections::HashMap;

use crate::automata::regex::{Ast, NodeId, NodeKind};
use crate::automata::{Distribution, Symbol};

/// An expression written from a term would pass its node limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the expression has more than {0} nodes")]
pub struct ExprTooLarge(pub usize);

/// A term, by index in its [`Terms`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct TermId(u32);

#[derive(Clone, Debug, PartialEq, Eq, Hash)]
enum Term {
    Empty,
    Eps,
    Sym(Symbol),
    Cat(Vec<TermId>),
    Alt(Vec<TermId>),
    Shuf(Vec<TermId>),
    Star(TermId),
    Not(TermId),
    And(Vec<TermId>),
    Next(TermId),
    Until([TermId; 2]),
}

/// The most intersections a distribution over a union may make before the
/// intersection is kept undistributed.
const DISTRIBUTE: usize = 256;

/// The most alternatives of a union whose inclusions in each other are
/// looked for (pairwise): a larger union is kept whole.
const SUBSUME: usize = 128;

/// A store of hash-consed terms with their nullability and memoized
/// derivatives.
#[derive(Clone, Debug, Default)]
pub struct Terms {
    terms: Vec<Term>,
    nullable: Vec<bool>,
    index: HashMap<Term, TermId>,
    derivs: HashMap<(TermId, Symbol), TermId>,
    /// The trace-closedness certificate's facts, for `facts_for`.
    facts: HashMap<TermId, Facts>,
    facts_for: Option<Distribution>,
    /// Per term, the least and most occurrences of each request.
    counts: HashMap<TermId, Vec<(u32, u32)>>,
    /// Per term, the requests every word holds.
    must: HashMap<TermId, Vec<Symbol>>,
    /// Per term, the requests its words may hold (`None` for a term with
    /// logic operators, whose words may hold any).
    symbols: HashMap<TermId, Option<Vec<Symbol>>>,
    /// Memoized answers of [`Terms::included`].
    included: HashMap<(TermId, TermId), bool>,
    /// Children held by the stored terms: with the term count, the
    /// store's memory.
    cells: usize,
}

/// What the certificate knows of a term: its requests, the requests that
/// may end one of its words, and whether it proves itself trace-closed.
#[derive(Clone, Debug)]
struct Facts {
    alph: Vec<Symbol>,
    /// The requests that may begin one of its words.
    first: Vec<Symbol>,
    last: Vec<Symbol>,
    closed: bool,
    /// The requests the term names.
    mentions: Vec<Symbol>,
    /// For a term whose value at each position of a word does not change
    /// when a request it does not name is inserted elsewhere: what it is
    /// at such a request (`None` for other terms).
    foreign: Option<Foreign>,
}

/// The value of a formula's term at a request it does not name, `x`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Foreign {
    /// `x w` is never in the term.
    False,
    /// `x w` always is.
    True,
    /// `x w` is when `w` is (`ε` included): the term is blind to `x`, and
    /// so determined by a word's projection onto the requests it names.
    Same,
}

impl Foreign {
    fn not(self) -> Foreign {
        match self {
            Foreign::False => Foreign::True,
            Foreign::True => Foreign::False,
            Foreign::Same => Foreign::Same,
        }
    }

    /// The intersection's (`absorb` False) or the union's (`absorb` True).
    fn join(values: impl Iterator<Item = Option<Foreign>>, absorb: Foreign) -> Option<Foreign> {
        let (mut same, mut constant, mut absorbed) = (false, false, false);
        for v in values {
            match v? {
                Foreign::Same => same = true,
                x if x == absorb => absorbed = true,
                _ => constant = true,
            }
        }
        // `Same || False` is not blind: at `x` it is the first operand's
        // value on the rest, on the rest it is both operands'.
        match (absorbed, same, constant) {
            (true, ..) => Some(absorb),
            (false, true, true) => None,
            (false, true, false) => Some(Foreign::Same),
            (false, false, _) => Some(absorb.not()),
        }
    }
}

/// `true` when sorted `a` is inside sorted `b`.
fn subset(a: &[Symbol], b: &[Symbol]) -> bool {
    a.iter().all(|x| b.binary_search(x).is_ok())
}

fn union(a: &[Symbol], b: &[Symbol]) -> Vec<Symbol> {
    let mut v: Vec<Symbol> = a.iter().chain(b).copied().collect();
    v.sort_unstable();
    v.dedup();
    v
}

impl Terms {
    /// The empty language.
    pub const EMPTY: TermId = TermId(0);
    /// The empty word.
    pub const EPS: TermId = TermId(1);
    /// Every word, `Σ*` (`!∅`).
    pub const ANY: TermId = TermId(2);
    /// Every non-empty word, `Σ+` (`!ε`).
    pub const NONEMPTY: TermId = TermId(3);

    /// A store with `∅`, `ε`, `Σ*` and `Σ+`.
    pub fn new() -> Terms {
        let mut t = Terms::default();
        t.intern(Term::Empty);
        t.intern(Term::Eps);
        t.intern(Term::Not(Terms::EMPTY));
        t.intern(Term::Not(Terms::EPS));
        t
    }

    /// The term of a task's expression, and the expression's depth.
    pub fn from_ast(&mut self, ast: &Ast) -> (TermId, usize) {
        let mut done: HashMap<NodeId, (TermId, usize)> = HashMap::new();
        for id in ast.post_order() {
            let kind = ast.node(id).kind();
            let children = kind.children();
            let kids: Vec<TermId> = children.iter().map(|c| done[c].0).collect();
            let depth = children.iter().map(|c| done[c].1).max().map_or(1, |d| d + 1);
            let t = match kind {
                NodeKind::Symbol(s) => self.sym(*s),
                NodeKind::Empty => Terms::EPS,
                NodeKind::Concat(_) => self.cat(kids),
                NodeKind::Union(_) => self.alt(kids),
                NodeKind::Shuffle(_) => self.shuf(kids),
                NodeKind::Star(_) => self.star(kids[0]),
                NodeKind::Optional(_) => self.alt(vec![kids[0], Terms::EPS]),
                NodeKind::Any => Terms::ANY,
                NodeKind::Not(_) => self.not(kids[0]),
                NodeKind::And(_) => self.and(kids),
                NodeKind::Next(_) => self.next(kids[0]),
                NodeKind::Until(_) => self.until(kids[0], kids[1]),
            };
            done.insert(id, (t, depth));
        }
        done[&ast.root()]
    }

    /// The term `t` as an expression (`None` for the empty language), so a
    /// derivative of a task (what is left of it after a word) can go
    /// through every construction a task goes through. Expressions are
    /// trees, so a term shared by several parents is written once per
    /// parent; without recursion, within `limit` nodes.
    ///
    /// # Errors
    /// The expression would have more than `limit` nodes.
    pub fn to_ast(&self, t: TermId, limit: usize) -> Result<Option<Ast>, ExprTooLarge> {
        use crate::automata::regex::AstBuilder;
        enum Frame {
            Enter(TermId),
            Exit(TermId),
        }
        if t == Terms::EMPTY {
            return Ok(None);
        }
        let kids = |id: TermId| -> &[TermId] {
            if id == Terms::ANY {
                return &[];
            }
            self.children(id)
        };
        let mut b = AstBuilder::default();
        let mut made = 0usize;
        let mut values: Vec<NodeId> = Vec::new();
        let mut stack = vec![Frame::Enter(t)];
        while let Some(frame) = stack.pop() {
            match frame {
                Frame::Enter(id) => {
                    stack.push(Frame::Exit(id));
                    stack.extend(kids(id).iter().rev().map(|&k| Frame::Enter(k)));
                }
                Frame::Exit(id) => {
                    made += 1;
                    if made > limit {
                        return Err(ExprTooLarge(limit));
                    }
                    let n = kids(id).len();
                    let children = values.split_off(values.len() - n);
                    let kind = match &self.terms[id.0 as usize] {
                        _ if id == Terms::ANY => NodeKind::Any,
                        // `∅` never survives inside a term.
                        Term::Empty | Term::Eps => NodeKind::Empty,
                        Term::Not(_) => NodeKind::Not(children[0]),
                        Term::And(_) => NodeKind::And(children),
                        Term::Next(_) => NodeKind::Next(children[0]),
                        Term::Until(..) => NodeKind::Until([children[0], children[1]]),
                        Term::Sym(s) => NodeKind::Symbol(*s),
                        Term::Cat(_) => NodeKind::Concat(children),
                        Term::Alt(_) => NodeKind::Union(children),
                        Term::Shuf(_) => NodeKind::Shuffle(children),
                        Term::Star(_) => NodeKind::Star(children[0]),
                    };
                    values.push(b.push(kind, 0..0));
                }
            }
        }
        Ok(Some(b.finish(values[0])))
    }

    fn intern(&mut self, t: Term) -> TermId {
        if let Some(&id) = self.index.get(&t) {
            return id;
        }
        let nullable = match &t {
            Term::Empty | Term::Sym(_) => false,
            Term::Eps | Term::Star(_) => true,
            Term::Cat(v) | Term::Shuf(v) | Term::And(v) => v.iter().all(|&c| self.nullable(c)),
            Term::Alt(v) => v.iter().any(|&c| self.nullable(c)),
            Term::Not(c) => !self.nullable(*c),
            Term::Next(_) => false,
            Term::Until([_, c]) => self.nullable(*c),
        };
        let id = TermId(u32::try_from(self.terms.len()).unwrap_or(u32::MAX));
        self.cells += 1 + match &t {
            Term::Cat(v) | Term::Alt(v) | Term::Shuf(v) | Term::And(v) => v.len(),
            _ => 0,
        };
        self.terms.push(t.clone());
        self.nullable.push(nullable);
        self.index.insert(t, id);
        id
    }

    /// How many distinct terms the store holds.
    pub fn len(&self) -> usize {
        self.terms.len()
    }

    /// The store's size in cells: a cell per term and per child of a term
    /// (its memory, up to a constant factor).
    pub fn cells(&self) -> usize {
        self.cells
    }

    /// `true` when only `∅` and `ε` are stored.
    pub fn is_empty(&self) -> bool {
        self.terms.len() <= 2
    }

    /// `true` when the term's language contains the empty word.
    pub fn nullable(&self, t: TermId) -> bool {
        self.nullable[t.0 as usize]
    }

    /// `true` for the empty language (every other term is non-empty: `∅`
    /// never survives inside a term).
    pub fn is_empty_language(&self, t: TermId) -> bool {
        t == Terms::EMPTY
    }

    /// The operands of `t`, in order.
    fn children(&self, t: TermId) -> &[TermId] {
        match &self.terms[t.0 as usize] {
            Term::Cat(v) | Term::Alt(v) | Term::Shuf(v) | Term::And(v) => v,
            Term::Star(c) | Term::Not(c) | Term::Next(c) => std::slice::from_ref(c),
            Term::Until(c) => c,
            Term::Empty | Term::Eps | Term::Sym(_) => &[],
        }
    }

    fn sym(&mut self, s: Symbol) -> TermId {
        self.intern(Term::Sym(s))
    }

    /// A concatenation: flattened, without `ε`; two adjacent stars of
    /// requests one of which holds the other's are the larger (`S* T*` is
    /// `T*` when `S ⊆ T`), and `S* p S*`, `p` a request or a union of
    /// requests, is the shuffle `S* & p` (both are the words `u p v` with
    /// `u`, `v` in `S*`), whose derivatives stay one term where the
    /// concatenation's grow a union per request.
    fn cat(&mut self, parts: Vec<TermId>) -> TermId {
        let mut v: Vec<TermId> = Vec::with_capacity(parts.len());
        let mut flat = Vec::with_capacity(parts.len());
        for p in parts {
            match &self.terms[p.0 as usize] {
                Term::Empty => return Terms::EMPTY,
                Term::Eps => {}
                Term::Cat(inner) => flat.extend_from_slice(inner),
                _ => flat.push(p),
            }
        }
        for p in flat {
            if let Some(&last) = v.last() {
                if let (Some(s), Some(t)) = (self.star_set(last), self.star_set(p)) {
                    if subset(&s, &t) {
                        let n = v.len();
                        v[n - 1] = p;
                        continue;
                    }
                    if subset(&t, &s) {
                        continue;
                    }
                }
            }
            v.push(p);
            if let [.., a, m, b] = v[..] {
                if a == b && self.star_set(a).is_some() && self.is_letters(m) {
                    v.truncate(v.len() - 3);
                    let sh = self.shuf(vec![a, m]);
                    v.push(sh);
                }
            }
        }
        match v.len() {
            0 => Terms::EPS,
            1 => v[0],
            _ => self.intern(Term::Cat(v)),
        }
    }

    fn alt(&mut self, parts: Vec<TermId>) -> TermId {
        let mut v = Vec::with_capacity(parts.len());
        for p in parts {
            match &self.terms[p.0 as usize] {
                Term::Empty => {}
                Term::Alt(inner) => v.extend_from_slice(inner),
                _ => v.push(p),
            }
        }
        v.sort_unstable();
        v.dedup();
        // `Σ*` absorbs a union (only formulas make it).
        if v.contains(&Terms::ANY) {
            return Terms::ANY;
        }
        // An alternative inside another is dropped: the derivatives of
        // `(Σ* a0 Σ*) & .. & (Σ* an Σ*)` stay one shuffle each, not a union
        // of every subset of the requests served. Against the alternatives
        // kept only, so of two equal languages one stays.
        if (2..=SUBSUME).contains(&v.len()) {
            let mut keep = vec![true; v.len()];
            for i in 0..v.len() {
                let inside = (0..v.len()).any(|j| j != i && keep[j] && self.included(v[i], v[j]));
                keep[i] = !inside;
            }
            let mut k = keep.iter();
            v.retain(|_| k.next().copied().unwrap_or(true));
        }
        match v.len() {
            0 => Terms::EMPTY,
            1 => v[0],
            _ => self.intern(Term::Alt(v)),
        }
    }

    /// `true` when `p`'s language is inside `q`'s, by the terms' shapes (a
    /// sufficient condition: `false` may be a language inside): equal
    /// terms, `∅`, `ε` in a nullable term, everything in `Σ*`, a term of
    /// requests of `S` in `S*`, unions, stars, concatenations part by part,
    /// complements reversed, and a shuffle in a shuffle whose operands
    /// each hold a group of its operands (a star of requests holding any
    /// number of them).
    fn included(&mut self, p: TermId, q: TermId) -> bool {
        if p == q || p == Terms::EMPTY || q == Terms::ANY {
            return true;
        }
        if q == Terms::EMPTY {
            return false;
        }
        if p == Terms::EPS {
            return self.nullable(q);
        }
        if self.nullable(p) && !self.nullable(q) {
            return false;
        }
        if let Some(&known) = self.included.get(&(p, q)) {
            return known;
        }
        let (tp, tq) = (self.terms[p.0 as usize].clone(), self.terms[q.0 as usize].clone());
        let within_star = match self.star_set(q) {
            Some(s) => self.symbols(p).is_some_and(|held| subset(&held, &s)),
            None => false,
        };
        let r = within_star
            || match (&tp, &tq) {
                (Term::Alt(v), _) => v.iter().all(|&x| self.included(x, q)),
                (Term::And(v), _) if v.iter().any(|&x| self.included(x, q)) => true,
                (_, Term::And(w)) => w.iter().all(|&y| self.included(p, y)),
                (_, Term::Alt(w)) => w.iter().any(|&y| self.included(p, y)),
                (Term::Star(x), Term::Star(_)) => self.included(*x, q),
                (_, Term::Star(y)) => self.included(p, *y),
                (Term::Cat(v), Term::Cat(w)) if v.len() == w.len() => {
                    v.iter().zip(w).all(|(&x, &y)| self.included(x, y))
                }
                (Term::Not(x), Term::Not(y)) => self.included(*y, *x),
                (Term::Shuf(v), Term::Shuf(w)) => self.shuffle_included(v, w),
                (_, Term::Shuf(w)) => self.shuffle_included(&[p], w),
                _ => false,
            };
        self.included.insert((p, q), r);
        r
    }

    /// `v`'s shuffle inside `w`'s (both sorted): operands of both are set
    /// aside; each other operand of `w` holds one of `v` (or is nullable
    /// and holds none), and a star of requests of `w` holds the rest of
    /// `v`'s, any number of them, when their requests are its.
    fn shuffle_included(&mut self, v: &[TermId], w: &[TermId]) -> bool {
        let (mut ps, mut qs) = (Vec::new(), Vec::new());
        let (mut i, mut j) = (0, 0);
        while i < v.len() || j < w.len() {
            match (v.get(i), w.get(j)) {
                (Some(a), Some(b)) if a == b => {
                    i += 1;
                    j += 1;
                }
                (Some(a), Some(b)) if a < b => {
                    ps.push(*a);
                    i += 1;
                }
                (Some(a), None) => {
                    ps.push(*a);
                    i += 1;
                }
                (_, Some(b)) => {
                    qs.push(*b);
                    j += 1;
                }
                (None, None) => break,
            }
        }
        let stars: Vec<Vec<Symbol>> = w.iter().filter_map(|&y| self.star_set(y)).collect();
        let mut used = vec![false; ps.len()];
        for y in qs {
            if self.star_set(y).is_some() {
                continue;
            }
            match (0..ps.len()).find(|&k| !used[k] && self.included(ps[k], y)) {
                Some(k) => used[k] = true,
                None if self.nullable(y) => {}
                None => return false,
            }
        }
        ps.iter().zip(&used).filter(|(_, u)| !**u).all(|(&x, _)| match self.symbols(x) {
            Some(held) => stars.iter().any(|s| subset(&held, s)),
            None => false,
        })
    }

    /// The requests the words of `t` may hold, sorted; `None` when it has
    /// logic operators.
    fn symbols(&mut self, t: TermId) -> Option<Vec<Symbol>> {
        if let Some(s) = self.symbols.get(&t) {
            return s.clone();
        }
        let term = self.terms[t.0 as usize].clone();
        let s = match &term {
            Term::Empty | Term::Eps => Some(Vec::new()),
            Term::Sym(a) => Some(vec![*a]),
            Term::Cat(v) | Term::Alt(v) | Term::Shuf(v) => {
                let mut acc = Some(Vec::new());
                for &k in v {
                    acc = match (acc, self.symbols(k)) {
                        (Some(a), Some(b)) => Some(union(&a, &b)),
                        _ => None,
                    };
                }
                acc
            }
            Term::Star(k) => self.symbols(*k),
            Term::Not(_) | Term::And(_) | Term::Next(_) | Term::Until(_) => None,
        };
        self.symbols.insert(t, s.clone());
        s
    }

    /// The requests `S` of a star of requests `S*`.
    fn star_set(&self, t: TermId) -> Option<Vec<Symbol>> {
        match &self.terms[t.0 as usize] {
            Term::Star(k) => self.letters(*k),
            _ => None,
        }
    }

    /// The requests of a request or a union of requests, sorted.
    fn letters(&self, x: TermId) -> Option<Vec<Symbol>> {
        match &self.terms[x.0 as usize] {
            Term::Sym(s) => Some(vec![*s]),
            Term::Alt(v) => {
                let mut s: Vec<Symbol> = v
                    .iter()
                    .map(|k| match self.terms[k.0 as usize] {
                        Term::Sym(s) => Some(s),
                        _ => None,
                    })
                    .collect::<Option<_>>()?;
                s.sort_unstable();
                Some(s)
            }
            _ => None,
        }
    }

    /// The complement of `t`.
    fn not(&mut self, t: TermId) -> TermId {
        match &self.terms[t.0 as usize] {
            Term::Not(inner) => *inner,
            _ => self.intern(Term::Not(t)),
        }
    }

    /// The intersection of `parts`: flattened, without `Σ*`, sorted, `∅`
    /// when two parts complement each other, and distributed over the
    /// unions among them (within [`DISTRIBUTE`] intersections).
    fn and(&mut self, parts: Vec<TermId>) -> TermId {
        let mut v = Vec::with_capacity(parts.len());
        for p in parts {
            match &self.terms[p.0 as usize] {
                Term::Empty => return Terms::EMPTY,
                _ if p == Terms::ANY => {}
                Term::And(inner) => v.extend_from_slice(inner),
                _ => v.push(p),
            }
        }
        v.sort_unstable();
        v.dedup();
        if v.iter().any(|&p| matches!(self.terms[p.0 as usize], Term::Not(q) if v.contains(&q))) {
            return Terms::EMPTY;
        }
        // `ε && E` is `ε` or `∅`, `Σ+ && E` is `E` without `ε`.
        if v.contains(&Terms::EPS) {
            return if v.iter().all(|&p| self.nullable(p)) { Terms::EPS } else { Terms::EMPTY };
        }
        if v.contains(&Terms::NONEMPTY)
            && v.iter().all(|&p| p == Terms::NONEMPTY || !self.nullable(p))
        {
            v.retain(|&p| p != Terms::NONEMPTY);
            if v.is_empty() {
                return Terms::NONEMPTY;
            }
        }
        let choices: Vec<&[TermId]> = v
            .iter()
            .map(|p| match &self.terms[p.0 as usize] {
                Term::Alt(alts) => alts.as_slice(),
                _ => std::slice::from_ref(p),
            })
            .collect();
        let unions = choices
            .iter()
            .try_fold(1usize, |acc, c| acc.checked_mul(c.len()).filter(|&m| m <= DISTRIBUTE))
            .unwrap_or(usize::MAX);
        if unions > 1 && unions <= DISTRIBUTE {
            let mut combos: Vec<Vec<TermId>> = vec![Vec::new()];
            for c in choices {
                combos = combos
                    .into_iter()
                    .flat_map(|pre| {
                        c.iter().map(move |&x| {
                            let mut p = pre.clone();
                            p.push(x);
                            p
                        })
                    })
                    .collect();
            }
            let ands = combos.into_iter().map(|c| self.and(c)).collect();
            return self.alt(ands);
        }
        match v.len() {
            0 => Terms::ANY,
            1 => v[0],
            _ => self.intern(Term::And(v)),
        }
    }

    /// LTLf's strong next of `t`.
    fn next(&mut self, t: TermId) -> TermId {
        if t == Terms::EMPTY { Terms::EMPTY } else { self.intern(Term::Next(t)) }
    }

    /// LTLf's `a U b`.
    fn until(&mut self, a: TermId, b: TermId) -> TermId {
        if b == Terms::EMPTY || a == Terms::EMPTY {
            return b;
        }
        self.intern(Term::Until([a, b]))
    }

    fn shuf(&mut self, parts: Vec<TermId>) -> TermId {
        let mut v = Vec::with_capacity(parts.len());
        for p in parts {
            match &self.terms[p.0 as usize] {
                Term::Empty => return Terms::EMPTY,
                Term::Eps => {}
                Term::Shuf(inner) => v.extend_from_slice(inner),
                _ => v.push(p),
            }
        }
        // Stars of requests are one: `S* & T*` is `(S + T)*`.
        let stars: Vec<Vec<Symbol>> = v.iter().filter_map(|&p| self.star_set(p)).collect();
        if stars.len() > 1 {
            v.retain(|&p| self.star_set(p).is_none());
            let all = stars.iter().fold(Vec::new(), |acc, s| union(&acc, s));
            let syms = all.into_iter().map(|s| self.sym(s)).collect();
            let letters = self.alt(syms);
            v.push(self.star(letters));
        }
        v.sort_unstable();
        match v.len() {
            0 => Terms::EPS,
            1 => v[0],
            _ => self.intern(Term::Shuf(v)),
        }
    }

    /// A star: `(ε + E)*` is `E*`.
    fn star(&mut self, t: TermId) -> TermId {
        match self.terms[t.0 as usize].clone() {
            Term::Empty | Term::Eps => Terms::EPS,
            Term::Star(_) => t,
            Term::Alt(v) if v.contains(&Terms::EPS) => {
                let rest = v.iter().copied().filter(|&k| k != Terms::EPS).collect();
                let rest = self.alt(rest);
                self.star(rest)
            }
            _ => self.intern(Term::Star(t)),
        }
    }

    /// The derivative of `t` by `a`: the words `w` with `a w` in `t`.
    pub fn derive(&mut self, t: TermId, a: Symbol) -> TermId {
        if let Some(&d) = self.derivs.get(&(t, a)) {
            return d;
        }
        let d = match self.terms[t.0 as usize].clone() {
            Term::Empty | Term::Eps => Terms::EMPTY,
            Term::Sym(s) => {
                if s == a {
                    Terms::EPS
                } else {
                    Terms::EMPTY
                }
            }
            Term::Alt(v) => {
                let ds = v.iter().map(|&c| self.derive(c, a)).collect();
                self.alt(ds)
            }
            Term::Cat(v) => {
                let head = self.derive(v[0], a);
                let mut first = vec![head];
                first.extend_from_slice(&v[1..]);
                let first = self.cat(first);
                if self.nullable(v[0]) {
                    let rest = self.cat(v[1..].to_vec());
                    let second = self.derive(rest, a);
                    self.alt(vec![first, second])
                } else {
                    first
                }
            }
            Term::Shuf(v) => {
                let mut alts = Vec::new();
                for i in 0..v.len() {
                    let di = self.derive(v[i], a);
                    if di == Terms::EMPTY {
                        continue;
                    }
                    let mut w = v.clone();
                    w[i] = di;
                    alts.push(self.shuf(w));
                }
                self.alt(alts)
            }
            Term::Star(inner) => {
                let di = self.derive(inner, a);
                self.cat(vec![di, t])
            }
            Term::Not(inner) => {
                let di = self.derive(inner, a);
                self.not(di)
            }
            Term::And(v) => {
                let ds = v.iter().map(|&c| self.derive(c, a)).collect();
                self.and(ds)
            }
            Term::Next(inner) => self.and(vec![inner, Terms::NONEMPTY]),
            Term::Until([e, f]) => {
                let df = self.derive(f, a);
                let de = self.derive(e, a);
                let rest = self.and(vec![de, Terms::NONEMPTY, t]);
                self.alt(vec![df, rest])
            }
        };
        self.derivs.insert((t, a), d);
        d
    }

    /// The requests that every word of the term holds, in symbol order
    /// (for `∅`, which has no word, none: the safe answer for a caller that
    /// relies on them).
    pub fn must(&mut self, t: TermId) -> Vec<Symbol> {
        if let Some(m) = self.must.get(&t) {
            return m.clone();
        }
        let term = self.terms[t.0 as usize].clone();
        let m: Vec<Symbol> = match &term {
            Term::Empty | Term::Eps | Term::Star(_) | Term::Not(_) => Vec::new(),
            Term::Sym(a) => vec![*a],
            // A word of `X E` ends with one of `E`, a word of `E U F` with
            // one of `F`.
            Term::Next(k) | Term::Until([_, k]) => self.must(*k),
            Term::Cat(v) | Term::Shuf(v) | Term::And(v) => {
                let mut all: Vec<Symbol> = v.iter().flat_map(|&k| self.must(k)).collect();
                all.sort_unstable();
                all.dedup();
                all
            }
            Term::Alt(v) => {
                let mut common: Option<Vec<Symbol>> = None;
                for &k in v {
                    let mk = self.must(k);
                    common = Some(match common {
                        None => mk,
                        Some(c) => c.into_iter().filter(|a| mk.contains(a)).collect(),
                    });
                }
                common.unwrap_or_default()
            }
        };
        self.must.insert(t, m.clone());
        m
    }

    /// How often each of the `universe` requests occurs in the term's
    /// words: `(least, most)`, `most` being `u32::MAX` for unbounded.
    fn counts(&mut self, t: TermId, universe: usize) -> Vec<(u32, u32)> {
        if let Some(c) = self.counts.get(&t).filter(|c| c.len() == universe) {
            return c.clone();
        }
        let term = self.terms[t.0 as usize].clone();
        let add = |a: u32, b: u32| a.saturating_add(b);
        let c: Vec<(u32, u32)> = match &term {
            Term::Empty | Term::Eps => vec![(0, 0); universe],
            Term::Sym(x) => {
                let mut c = vec![(0, 0); universe];
                if let Some(e) = c.get_mut(x.index()) {
                    *e = (1, 1);
                }
                c
            }
            Term::Cat(v) | Term::Shuf(v) => {
                let mut c = vec![(0, 0); universe];
                for &k in v {
                    for (e, k) in c.iter_mut().zip(self.counts(k, universe)) {
                        *e = (add(e.0, k.0), add(e.1, k.1));
                    }
                }
                c
            }
            Term::Alt(v) => {
                let mut c: Option<Vec<(u32, u32)>> = None;
                for &k in v {
                    let kc = self.counts(k, universe);
                    c = Some(match c {
                        None => kc,
                        Some(c) => {
                            c.iter().zip(&kc).map(|(a, b)| (a.0.min(b.0), a.1.max(b.1))).collect()
                        }
                    });
                }
                c.unwrap_or_else(|| vec![(0, 0); universe])
            }
            Term::Star(k) => self
                .counts(*k, universe)
                .into_iter()
                .map(|(_, most)| (0, if most == 0 { 0 } else { u32::MAX }))
                .collect(),
            Term::And(v) => {
                let mut c = vec![(0, u32::MAX); universe];
                for &k in v {
                    for (e, k) in c.iter_mut().zip(self.counts(k, universe)) {
                        *e = (e.0.max(k.0), e.1.min(k.1));
                    }
                }
                c
            }
            Term::Next(k) | Term::Until([_, k]) => {
                self.counts(*k, universe).into_iter().map(|(least, _)| (least, u32::MAX)).collect()
            }
            Term::Not(_) => vec![(0, u32::MAX); universe],
        };
        self.counts.insert(t, c.clone());
        c
    }

    /// A term of the words of `t` whose count of each request can lie in
    /// `need` (`(least, most)` per request of the universe): the branches
    /// that cannot are cut. Its language is inside L(t) and holds every
    /// word of L(t) whose counts lie in `need` (so, with `need` the counts
    /// of a word, it keeps every member of that word's trace that `t`
    /// accepts, and drops alternatives that cannot produce them).
    pub fn restrict_counts(&mut self, t: TermId, need: &[(u32, u32)]) -> TermId {
        let universe = need.len();
        let fits = |c: &[(u32, u32)]| c.iter().zip(need).all(|(c, n)| c.0 <= n.1 && c.1 >= n.0);
        let own = self.counts(t, universe);
        if !fits(&own) {
            return Terms::EMPTY;
        }
        let term = self.terms[t.0 as usize].clone();
        match &term {
            Term::Empty | Term::Eps | Term::Sym(_) => t,
            Term::Not(_) | Term::Next(_) | Term::Until(..) => t,
            Term::Alt(v) => {
                let kids: Vec<TermId> = v.iter().map(|&k| self.restrict_counts(k, need)).collect();
                self.alt(kids)
            }
            Term::And(v) => {
                let kids: Vec<TermId> = v.iter().map(|&k| self.restrict_counts(k, need)).collect();
                self.and(kids)
            }
            Term::Cat(v) | Term::Shuf(v) => {
                // Each part gets what the others leave: at least the need's
                // least minus the others' most, at most its most minus the
                // others' least.
                let cs: Vec<Vec<(u32, u32)>> =
                    v.iter().map(|&k| self.counts(k, universe)).collect();
                let mut kids = Vec::with_capacity(v.len());
                for (i, &k) in v.iter().enumerate() {
                    let part: Vec<(u32, u32)> = (0..universe)
                        .map(|s| {
                            let (mut lo_others, mut hi_others) = (0u32, 0u32);
                            for (j, c) in cs.iter().enumerate() {
                                if j != i {
                                    lo_others = lo_others.saturating_add(c[s].0);
                                    hi_others = hi_others.saturating_add(c[s].1);
                                }
                            }
                            let lo = need[s].0.saturating_sub(hi_others);
                            let hi = if need[s].1 == u32::MAX {
                                u32::MAX
                            } else {
                                need[s].1.saturating_sub(lo_others)
                            };
                            (lo, hi)
                        })
                        .collect();
                    kids.push(self.restrict_counts(k, &part));
                }
                if matches!(term, Term::Cat(_)) { self.cat(kids) } else { self.shuf(kids) }
            }
            Term::Star(k) => {
                // Every iteration lies within the whole's most.
                let each: Vec<(u32, u32)> = need.iter().map(|&(_, most)| (0, most)).collect();
                let inner = self.restrict_counts(*k, &each);
                self.star(inner)
            }
        }
    }

    /// `true` when the term proves its language trace-closed under `dist`'s
    /// independence (a sufficient condition, not a necessary one):
    ///
    /// - `∅`, `ε` and a request are closed; a union of closed terms is;
    /// - a shuffle of closed terms is, whatever their requests;
    /// - `E F` is, when both are and every request that may end a word of
    ///   `E` depends on every request that may begin one of `F` (no swap
    ///   crosses from one to the other);
    /// - `E*` is, when `E` is and `E E` is by the rule above; a star of
    ///   requests is (its words are every word over them);
    /// - a complement or an intersection of closed terms is (the traces
    ///   partition the words);
    /// - `F p` (`Σ* U p Σ*`, for a proposition `p` or a union of them) is:
    ///   its words are those that hold a `p`.
    ///
    /// The facts are memoized per term: use one distribution per store.
    pub fn trace_closed(&mut self, t: TermId, dist: &Distribution) -> bool {
        if self.facts_for.as_ref() != Some(dist) {
            self.facts.clear();
            self.facts_for = Some(dist.clone());
        }
        let mut stack = vec![(t, false)];
        while let Some((u, expanded)) = stack.pop() {
            if self.facts.contains_key(&u) {
                continue;
            }
            let term = self.terms[u.0 as usize].clone();
            let kids = self.children(u).to_vec();
            if !expanded && kids.iter().any(|k| !self.facts.contains_key(k)) {
                stack.push((u, true));
                stack.extend(kids.iter().map(|&k| (k, false)));
                continue;
            }
            let f = self.facts_of(&term, &kids, dist);
            self.facts.insert(u, f);
        }
        self.facts[&t].closed
    }

    /// The certificate's facts of a term from its children's.
    fn facts_of(&self, term: &Term, kids: &[TermId], dist: &Distribution) -> Facts {
        let dep = |a: Symbol, b: Symbol| a == b || !dist.independent(a, b);
        let all_dep =
            |xs: &[Symbol], ys: &[Symbol]| xs.iter().all(|&x| ys.iter().all(|&y| dep(x, y)));
        let mut f = self.shape_facts(term, kids, dist);
        // A language determined by the projection onto pairwise dependent
        // requests is trace-closed: a trace's words have one projection
        // onto them.
        f.closed |= f.foreign == Some(Foreign::Same) && all_dep(&f.mentions, &f.mentions);
        f
    }

    /// [`Terms::facts_of`] before the projection rule.
    fn shape_facts(&self, term: &Term, kids: &[TermId], dist: &Distribution) -> Facts {
        let dep = |a: Symbol, b: Symbol| a == b || !dist.independent(a, b);
        let all_dep =
            |xs: &[Symbol], ys: &[Symbol]| xs.iter().all(|&x| ys.iter().all(|&y| dep(x, y)));
        // In a word `x y` of `E F`, a swap inside `x` or `y` keeps it in
        // `E F` when both are closed, and one across them cannot happen
        // when every last request of `E` depends on every first of `F`.
        let cat_ok = |e: &Facts, f: &Facts| all_dep(&e.last, &f.first);
        let kid = |k: &TermId| &self.facts[k];
        let mentions = kids.iter().fold(Vec::new(), |acc, k| union(&acc, &kid(k).mentions));
        let none = Facts {
            alph: Vec::new(),
            first: Vec::new(),
            last: Vec::new(),
            closed: true,
            mentions: Vec::new(),
            foreign: None,
        };
        // The logic operators' words may hold any request, end with any.
        let every: Vec<Symbol> = (0..dist.universe()).filter_map(Symbol::new).collect();
        let logic = |closed: bool, foreign: Option<Foreign>| Facts {
            alph: every.clone(),
            first: every.clone(),
            last: every.clone(),
            closed,
            mentions: mentions.clone(),
            foreign,
        };
        let foreign = |absorb| Foreign::join(kids.iter().map(|k| kid(k).foreign), absorb);
        match term {
            Term::Empty | Term::Eps => Facts { foreign: Some(Foreign::False), ..none },
            Term::Not(k) => {
                let k = kid(k);
                logic(k.closed, k.foreign.map(Foreign::not))
            }
            Term::And(v) => logic(v.iter().all(|k| kid(k).closed), foreign(Foreign::False)),
            // `X a` at the request before an inserted one looks at it.
            Term::Next(_) => logic(false, None),
            Term::Until([e, f]) => {
                let (a, b) = (kid(e).foreign, kid(f).foreign);
                // At a request `x` neither names, `x w` is in `a U b` when
                // `w` is, if `a` holds at `x` or is blind to it, and `b`
                // is blind to it, or fails at it where `a` holds. `b` must
                // not be nullable: a last `x` would make `a U b` hold at
                // the positions before it.
                let a_ok = matches!(a, Some(Foreign::True | Foreign::Same));
                let b_ok = b == Some(Foreign::Same)
                    || (b == Some(Foreign::False) && a == Some(Foreign::True));
                let blind = a_ok && b_ok && !self.nullable(*f);
                let contains = *e == Terms::ANY && self.is_proposition(*f);
                logic(contains, blind.then_some(Foreign::Same))
            }
            Term::Sym(s) => {
                let one = vec![*s];
                Facts {
                    alph: one.clone(),
                    first: one.clone(),
                    last: one.clone(),
                    closed: true,
                    mentions: one,
                    ..none
                }
            }
            Term::Alt(_) => {
                let mut f = kids.iter().map(kid).fold(none, |acc, k| Facts {
                    alph: union(&acc.alph, &k.alph),
                    first: union(&acc.first, &k.first),
                    last: union(&acc.last, &k.last),
                    closed: acc.closed && k.closed,
                    ..acc
                });
                f.mentions = mentions.clone();
                f.foreign = foreign(Foreign::True);
                f
            }
            // A shuffle of closed languages is closed, whatever their
            // requests: two adjacent independent requests of a word of
            // E & F are adjacent in E's word or F's (swap them there), or
            // one is E's and the other F's (interleave them the other way).
            Term::Shuf(_) => {
                let f = kids.iter().map(kid).fold(none, |acc, k| Facts {
                    closed: acc.closed && k.closed,
                    alph: union(&acc.alph, &k.alph),
                    first: union(&acc.first, &k.first),
                    last: union(&acc.last, &k.last),
                    ..acc
                });
                Facts { mentions: mentions.clone(), ..f }
            }
            Term::Cat(_) => {
                // Whether the parts so far are nullable.
                let mut empty_so_far = true;
                let f = kids.iter().fold(none, |acc, k| {
                    let f = kid(k);
                    let first =
                        if empty_so_far { union(&acc.first, &f.first) } else { acc.first.clone() };
                    empty_so_far &= self.nullable(*k);
                    Facts {
                        closed: acc.closed && f.closed && cat_ok(&acc, f),
                        alph: union(&acc.alph, &f.alph),
                        first,
                        last: if self.nullable(*k) {
                            union(&acc.last, &f.last)
                        } else {
                            f.last.clone()
                        },
                        ..acc
                    }
                });
                // `p Σ*` is false at a request it does not name.
                let prop = self.is_one_proposition(term);
                Facts { mentions: mentions.clone(), foreign: prop.then_some(Foreign::False), ..f }
            }
            // `E*` is when `E E` is by the rule above, and the words of
            // a star of requests are every word over them.
            Term::Star(k) => {
                let f = kid(k);
                Facts {
                    closed: f.closed && (cat_ok(f, f) || self.is_letters(*k)),
                    mentions: mentions.clone(),
                    foreign: None,
                    ..f.clone()
                }
            }
        }
    }

    /// `true` for a request or a union of requests.
    fn is_letters(&self, x: TermId) -> bool {
        match &self.terms[x.0 as usize] {
            Term::Sym(_) => true,
            Term::Alt(v) => v.iter().all(|k| matches!(self.terms[k.0 as usize], Term::Sym(_))),
            _ => false,
        }
    }

    /// `true` when `t` is a proposition `p Σ*`, `p` a request or a union of
    /// requests.
    fn is_one_proposition(&self, term: &Term) -> bool {
        matches!(term, Term::Cat(v) if v.len() == 2 && v[1] == Terms::ANY && self.is_letters(v[0]))
    }

    /// `true` when `t` is a proposition ([`Terms::is_one_proposition`]) or
    /// a union of propositions.
    fn is_proposition(&self, t: TermId) -> bool {
        match &self.terms[t.0 as usize] {
            Term::Alt(v) => v.iter().all(|k| self.is_one_proposition(&self.terms[k.0 as usize])),
            term => self.is_one_proposition(term),
        }
    }

    /// The minimal-to-be DFA of `t` over `alphabet`, one state per
    /// derivative reached (a formula's progressions), within `limit`
    /// states; minimize it for the minimal DFA.
    ///
    /// # Errors
    /// More than `limit` derivatives.
    pub fn dfa(
        &mut self,
        t: TermId,
        alphabet: &crate::automata::SymbolSet,
        limit: usize,
    ) -> Result<crate::automata::Dfa, crate::automata::TooLarge> {
        use crate::automata::dfa::DfaBuilder;
        use crate::automata::{Stage, StateId, TooLarge};
        let mut b = DfaBuilder::new(alphabet.clone());
        let mut state: HashMap<TermId, StateId> = HashMap::new();
        let mut work = Vec::new();
        let start = b.add_state(self.nullable(t));
        if t != Terms::EMPTY {
            state.insert(t, start);
            work.push(t);
        }
        while let Some(u) = work.pop() {
            let from = state[&u];
            for (c, &a) in alphabet.symbols().iter().enumerate() {
                let d = self.derive(u, a);
                if d == Terms::EMPTY {
                    continue;
                }
                let to = match state.get(&d) {
                    Some(&to) => to,
                    None => {
                        if b.len() > limit {
                            return Err(TooLarge { stage: Stage::Derivatives, limit });
                        }
                        let to = b.add_state(self.nullable(d));
                        state.insert(d, to);
                        work.push(d);
                        to
                    }
                };
                b.set(from, c, to);
            }
        }
        Ok(b.build(start))
    }

    /// A word of `t` over `symbols`, by a depth-first walk of its
    /// derivatives (it reaches a word of `F a0 && .. && F a63` in 64 steps
    /// where a breadth-first walk would visit 2^64 sets of requests):
    /// `Some(None)` when it has none, `None` when more than `limit`
    /// derivatives were built before either was known.
    pub fn some_word(
        &mut self,
        t: TermId,
        symbols: &[Symbol],
        limit: usize,
    ) -> Option<Option<Vec<Symbol>>> {
        let mut seen: std::collections::HashSet<TermId> = std::collections::HashSet::from([t]);
        // The path: each term with the index of the next symbol to try.
        let mut path: Vec<(TermId, usize)> = vec![(t, 0)];
        let mut word: Vec<Symbol> = Vec::new();
        while let Some(&mut (u, ref mut next)) = path.last_mut() {
            if *next == 0 && self.nullable(u) {
                return Some(Some(word));
            }
            let Some(&a) = symbols.get(*next) else {
                path.pop();
                word.pop();
                continue;
            };
            *next += 1;
            let d = self.derive(u, a);
            if d != Terms::EMPTY && seen.insert(d) {
                if seen.len() > limit {
                    return None;
                }
                path.push((d, 0));
                word.push(a);
            }
        }
        Some(None)
    }

    /// `true` when `word` is in the term's language.
    pub fn accepts(&mut self, t: TermId, word: &[Symbol]) -> bool {
        let mut q = t;
        for &a in word {
            q = self.derive(q, a);
            if q == Terms::EMPTY {
                return false;
            }
        }
        self.nullable(q)
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::automata::Alphabet;
    use crate::automata::compile::min_dfa;
    use crate::automata::regex::parse;

    fn alphabet() -> Alphabet {
        Alphabet::new(["a", "b", "c", "d"]).unwrap()
    }

    fn words(n: usize, len: usize) -> Vec<Vec<Symbol>> {
        let mut all = vec![vec![]];
        let mut layer = vec![vec![]];
        for _ in 0..len {
            let mut next = Vec::new();
            for w in &layer {
                for s in 0..n {
                    let mut w2: Vec<Symbol> = w.clone();
                    w2.push(Symbol::new(s).unwrap());
                    next.push(w2);
                }
            }
            all.extend(next.iter().cloned());
            layer = next;
        }
        all
    }

    #[test]
    fn derivatives_agree_with_the_minimal_dfa() {
        let alpha = alphabet();
        for src in [
            "a",
            "()",
            "a b",
            "a + b",
            "a & b",
            "(a & b) c",
            "(a b)*",
            "(a & b)* c?",
            "(a b & c d) + a*",
            "((a & b) c & d)*",
            "a (b + c)* & d",
            "(a?)* & b*",
        ] {
            let ast = parse(src, &alpha).unwrap();
            let dfa = min_dfa(&ast, &alpha).unwrap();
            let mut terms = Terms::new();
            let (t, _) = terms.from_ast(&ast);
            for w in words(4, 5) {
                assert_eq!(terms.accepts(t, &w), dfa.accepts(&w), "{src} on {w:?}");
            }
        }
    }

    #[test]
    fn restricting_to_counts_keeps_exactly_the_words_with_those_counts() {
        // L(t) ∩ {counts = M} ⊆ L(restrict(t, M)) ⊆ L(t), by brute force.
        let alpha = alphabet();
        let mut checked = 0;
        for src in [
            "a b c",
            "a (c b + d)",
            "(a & b) (c + d d)",
            "(a b)* c?",
            "(a & b)* (c d + a)",
            "((a & b) c & d)*",
            "a (b + c)* & d",
        ] {
            let ast = parse(src, &alpha).unwrap();
            let mut terms = Terms::new();
            let (t, _) = terms.from_ast(&ast);
            let all = words(4, 5);
            for m in &all {
                let mut need = vec![(0u32, 0u32); 4];
                for s in m {
                    need[s.index()].0 += 1;
                    need[s.index()].1 += 1;
                }
                let r = terms.restrict_counts(t, &need);
                for w in &all {
                    let inside = terms.accepts(r, w);
                    assert!(!inside || terms.accepts(t, w), "{src}: {w:?} added");
                    let same_counts = (0..4)
                        .all(|s| w.iter().filter(|x| x.index() == s).count() as u32 == need[s].0);
                    if same_counts && terms.accepts(t, w) {
                        assert!(inside, "{src}: {w:?} lost under {need:?}");
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 100, "{checked}");
    }

    #[test]
    fn some_word_finds_a_word_of_the_term_or_proves_there_is_none() {
        let alpha = alphabet();
        let all: Vec<Symbol> = alpha.symbols().collect();
        for src in ["a", "a b", "(a & b) c", "(a b)* c", "a (b + c)* & d", "()"] {
            let mut terms = Terms::new();
            let (t, _) = terms.from_ast(&parse(src, &alpha).unwrap());
            let w = terms.some_word(t, &all, 1_000).unwrap().expect("a word");
            assert!(terms.accepts(t, &w), "{src}: {w:?}");
        }
        for src in ["F a && G !a", "a && b", "G X true"] {
            let mut terms = Terms::new();
            let (t, _) = terms.from_ast(&crate::automata::ltlf::parse(src, &alpha).unwrap());
            assert_eq!(terms.some_word(t, &all, 1_000), Some(None), "{src}");
        }
        // Within its bound: the shuffle of 12 requests has 2^12 derivatives
        // but a word 12 deep.
        let names: Vec<String> = (0..12).map(|i| format!("x{i}")).collect();
        let wide = Alphabet::new(names.iter().map(String::as_str)).unwrap();
        let mut terms = Terms::new();
        let (t, _) = terms.from_ast(&parse(&names.join(" & "), &wide).unwrap());
        let all: Vec<Symbol> = wide.symbols().collect();
        assert_eq!(terms.some_word(t, &all, 100).unwrap().map(|w| w.len()), Some(12));
    }

    #[test]
    fn words_holding_each_request_have_one_derivative_per_request_served() {
        // `(Σ* x0 Σ*) & .. & (Σ* x39 Σ*)` is `Σ* & x0 & .. & x39`: along a
        // run, one request less a step, not the unions of every subset.
        let names: Vec<String> = (0..40).map(|i| format!("x{i}")).collect();
        let alpha = Alphabet::new(names.iter().map(String::as_str)).unwrap();
        let sigma = format!("({})*", names.join(" + "));
        let src = names.iter().map(|r| format!("({sigma} {r} {sigma})")).collect::<Vec<_>>();
        let ast = parse(&src.join(" & "), &alpha).unwrap();
        let mut terms = Terms::new();
        let (t, _) = terms.from_ast(&ast);
        let before = terms.len();
        let mut w: Vec<Symbol> = (0..40).rev().map(|i| Symbol::new(i).unwrap()).collect();
        assert!(terms.accepts(t, &w));
        assert!(terms.len() - before <= 41, "{} terms", terms.len() - before);
        w.pop();
        assert!(!terms.accepts(t, &w), "x0 is never served");
        let dist = Distribution::new(
            40,
            (0..40)
                .map(|i| crate::automata::SymbolSet::new(40, [Symbol::new(i).unwrap()]))
                .collect(),
        )
        .unwrap();
        assert!(terms.trace_closed(t, &dist));
    }

    #[test]
    fn a_wide_shuffle_has_few_derivatives_along_one_word() {
        let names: Vec<String> = (0..40).map(|i| format!("x{i}")).chain(["h".into()]).collect();
        let alpha = Alphabet::new(names.iter().map(String::as_str)).unwrap();
        let src =
            format!("({}) h", (0..40).map(|i| format!("x{i}")).collect::<Vec<_>>().join(" & "));
        let ast = parse(&src, &alpha).unwrap();
        let mut terms = Terms::new();
        let (t, depth) = terms.from_ast(&ast);
        assert!(depth <= 4, "{depth}");
        // h, x39, ..., x0: h first is rejected; x39, ..., x0, h is accepted.
        let mut word: Vec<Symbol> = (0..41).rev().map(|i| Symbol::new(i).unwrap()).collect();
        assert!(!terms.accepts(t, &word));
        word.rotate_left(1);
        assert!(terms.accepts(t, &word));
        let mut w: Vec<Symbol> = (0..40).map(|i| Symbol::new(i).unwrap()).collect();
        w.push(Symbol::new(40).unwrap());
        assert!(terms.accepts(t, &w));
        assert!(terms.len() < 400, "{}", terms.len());
    }
}
