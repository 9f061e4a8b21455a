//! Algorithm 1 without building A or ||A_i^E, for tasks whose trace-closedness
//! the expression itself proves.
//!
//! A task such as `(r0 & r1 & ... & r31) H0 (r0' & ... & r31') H1` (every
//! robot's own request, then one they all serve together) is trace-closed,
//! but its minimal DFA has 2^32 states per layer, and so has ||A_i^E. Here:
//!
//! 1. A syntactic certificate of trace-closedness ([`certify`]): symbols are
//!    closed; unions of closed languages are closed; a shuffle of closed
//!    languages over pairwise independent requests is closed; `E F` is
//!    closed when both are and every possible last request of `E` depends on
//!    every request of `E` and of `F` (it is then the unique maximum of any
//!    word of `E`, and everything of `F` comes after it), or when every
//!    request of `E` depends on every request of `F`; `E*` is closed when
//!    `E E` is by that rule. The certificate is sufficient, not necessary:
//!    tasks it cannot prove go through the explicit construction.
//! 2. A_i from the expression with the other robots' requests erased
//!    (projection is a homomorphism, so it commutes with every operator),
//!    then A_i^E as in the explicit path.
//! 3. One depth-first search of L(A) x L(||A_i^E), A explored by derivatives
//!    ([`crate::automata::derive`]) and ||A_i^E as tuples of states, with the
//!    partial-order reduction of the explicit search (never extend by a
//!    request independent of, and smaller than, the last one). Both
//!    languages are trace-closed, so every trace of their intersection keeps
//!    its lexicographically least word and the search is complete.
//! 4. Verification by the trace argument: the robots' service plans are the
//!    projections of one word w in L(A), so the team's words are exactly the
//!    trace of w (the projection lemma), all in L(A) since L(A) is
//!    trace-closed (Theorem 1).

use std::collections::HashSet;

use crate::automata::derive::{TermId, Terms};
use crate::automata::regex::{Ast, NodeId, NodeKind, ast_to_min_dfa};
use crate::automata::{Distribution, StateId, Symbol, determinize, minimize, project};
use crate::mission::Mission;
use crate::task::Task;

/// What the expression proves about its language.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Certificate {
    /// The language is trace-closed under the distribution's independence.
    pub trace_closed: bool,
    /// The largest product of (operand alphabet size + 1) over the
    /// expression's shuffles: a rough size of the explicit automaton.
    pub widest_shuffle: u64,
    /// The expression's nesting depth.
    pub depth: usize,
}

#[derive(Clone, Debug)]
struct Facts {
    alph: Vec<Symbol>,
    last: Vec<Symbol>,
    closed: bool,
    depth: usize,
}

fn union(a: &[Symbol], b: &[Symbol]) -> Vec<Symbol> {
    let mut v: Vec<Symbol> = a.iter().chain(b).copied().collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// The certificate of `ast` under `dist` (computed without recursion).
pub fn certify(ast: &Ast, dist: &Distribution) -> Certificate {
    let dep = |a: Symbol, b: Symbol| a == b || !dist.independent(a, b);
    let all_dep = |xs: &[Symbol], ys: &[Symbol]| xs.iter().all(|&x| ys.iter().all(|&y| dep(x, y)));
    // Whether L(e) L(f) keeps closedness, from their facts.
    let cat_ok = |e: &Facts, f: &Facts| {
        let after = union(&e.alph, &f.alph);
        all_dep(&e.alph, &f.alph) || all_dep(&e.last, &after)
    };
    let mut widest = 1u64;
    let mut facts: Vec<Option<Facts>> = vec![None; ast.nodes().len()];
    let mut nullable: Vec<bool> = vec![false; ast.nodes().len()];
    for id in ast.post_order() {
        let kind = ast.node(id).kind();
        let children = kind.children();
        let kids: Vec<Facts> = children.iter().filter_map(|c| facts[c.index()].clone()).collect();
        let kid_null: Vec<bool> = children.iter().map(|c| nullable[c.index()]).collect();
        let depth = kids.iter().map(|k| k.depth).max().map_or(1, |d| d + 1);
        let (f, null) = match kind {
            NodeKind::Symbol(s) => {
                (Facts { alph: vec![*s], last: vec![*s], closed: true, depth }, false)
            }
            NodeKind::Empty => (Facts { alph: vec![], last: vec![], closed: true, depth }, true),
            NodeKind::Union(_) => {
                let mut acc = Facts { alph: vec![], last: vec![], closed: true, depth };
                for k in &kids {
                    acc.alph = union(&acc.alph, &k.alph);
                    acc.last = union(&acc.last, &k.last);
                    acc.closed &= k.closed;
                }
                (acc, kid_null.iter().any(|&n| n))
            }
            NodeKind::Shuffle(_) => {
                let mut acc = Facts { alph: vec![], last: vec![], closed: true, depth };
                let mut size = 1u64;
                for k in &kids {
                    let independent = acc.alph.iter().all(|&x| k.alph.iter().all(|&y| !dep(x, y)));
                    acc.closed &= k.closed && independent;
                    acc.alph = union(&acc.alph, &k.alph);
                    acc.last = union(&acc.last, &k.last);
                    size = size.saturating_mul(k.alph.len() as u64 + 1);
                }
                widest = widest.max(size);
                (acc, kid_null.iter().all(|&n| n))
            }
            NodeKind::Concat(_) => {
                let mut acc = Facts { alph: vec![], last: vec![], closed: true, depth };
                let mut null = true;
                for (k, &kn) in kids.iter().zip(&kid_null) {
                    acc.closed &= k.closed && cat_ok(&acc, k);
                    acc.alph = union(&acc.alph, &k.alph);
                    acc.last = if kn { union(&acc.last, &k.last) } else { k.last.clone() };
                    null &= kn;
                }
                (acc, null)
            }
            NodeKind::Star(_) | NodeKind::Optional(_) => {
                let k = kids.first().cloned().unwrap_or(Facts {
                    alph: vec![],
                    last: vec![],
                    closed: true,
                    depth,
                });
                let star = matches!(kind, NodeKind::Star(_));
                let closed = k.closed && (!star || cat_ok(&k, &k));
                (Facts { closed, depth, ..k }, true)
            }
        };
        nullable[id.index()] = null;
        facts[id.index()] = Some(f);
    }
    let root = facts[ast.root().index()].clone();
    Certificate {
        trace_closed: root.as_ref().is_some_and(|f| f.closed),
        widest_shuffle: widest,
        depth: root.map_or(0, |f| f.depth),
    }
}

/// Shuffles at least this large (see [`Certificate::widest_shuffle`]) go on
/// the fly; smaller tasks keep the explicit automata (and their reports).
pub const WIDE_SHUFFLE: u64 = 4096;

/// Deeper expressions stay explicit (the derivatives recurse).
pub const MAX_DEPTH: usize = 1000;

/// `true` when the task should be synthesized on the fly.
pub fn applies(mission: &Mission, task: &Task) -> bool {
    let c = certify(&task.ast, &mission.distribution);
    c.trace_closed && c.widest_shuffle >= WIDE_SHUFFLE && c.depth <= MAX_DEPTH
}

/// The task with every request outside `keep` erased (replaced by ε).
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
            NodeKind::Concat(c) => NodeKind::Concat(c.iter().map(m).collect()),
            NodeKind::Union(c) => NodeKind::Union(c.iter().map(m).collect()),
            NodeKind::Shuffle(c) => NodeKind::Shuffle(c.iter().map(m).collect()),
            NodeKind::Star(c) => NodeKind::Star(m(c)),
            NodeKind::Optional(c) => NodeKind::Optional(m(c)),
        };
        map[id.index()] = Some(b.push(kind, node.span()));
    }
    let root = map[ast.root().index()].unwrap_or(ast.root());
    b.finish(root)
}

/// A_i = A|Sigma_i for every robot, from the erased expressions.
///
/// # Errors
/// A projection's automaton exceeds the determinization limit.
pub fn projections(
    mission: &Mission,
    task: &Task,
) -> Result<Vec<crate::automata::Dfa>, crate::automata::determinize::DeterminizeError> {
    mission
        .distribution
        .parts()
        .iter()
        .map(|p| {
            let erased = erase(&task.ast, p);
            let d = ast_to_min_dfa(&erased, &mission.alphabet)?;
            project(&d, p)
        })
        .collect()
}

/// A_i^E, as in the explicit path.
///
/// # Errors
/// A determinization exceeds its limit.
pub fn implementable(
    mission: &Mission,
    projected: &[crate::automata::Dfa],
) -> Result<Vec<crate::automata::Dfa>, crate::automata::determinize::DeterminizeError> {
    projected
        .iter()
        .enumerate()
        .map(|(i, a)| {
            if super::motion::idle(a) {
                Ok(a.clone())
            } else {
                determinize(&super::motion::implementation_product(mission, i, a))
                    .map(|d| minimize(&d))
            }
        })
        .collect()
}

/// The search's outcome.
#[derive(Debug)]
pub struct Found {
    /// Words handed to `visit`.
    pub words: usize,
    /// Search states visited.
    pub states: usize,
    /// The state budget ran out.
    pub bounded: bool,
}

/// Depth-first search of L(A) x L(||A_i^E): hands accepted words (at most
/// one per trace) to `visit` until it returns `true`.
///
/// Without `depth`, every search state is visited once: the search decides
/// whether the intersection is empty and finds a word fast, but skips
/// words that reach a visited state (their plans may differ). With
/// `depth`, every word up to that length is visited (still one per trace).
/// Either way at most `budget` search states. Requests are tried in
/// `order`, which is also the order of the partial-order reduction (of two
/// independent requests side by side, the earlier in `order` goes first):
/// every order keeps a word of each trace, and the first word found is the
/// one greedy in that order. `terms` holds the task's term `root` and
/// keeps the derivatives for the next search.
#[allow(clippy::too_many_arguments)]
pub fn search(
    mission: &Mission,
    terms: &mut Terms,
    root: TermId,
    implementable: &[crate::automata::Dfa],
    order: &[Symbol],
    depth: Option<usize>,
    budget: usize,
    mut visit: impl FnMut(&[Symbol]) -> bool,
) -> Found {
    let dist = &mission.distribution;
    let start: Vec<StateId> = implementable.iter().map(|d| d.start()).collect();
    let symbols = order;
    let mut rank = vec![usize::MAX; mission.alphabet.len()];
    for (i, &a) in order.iter().enumerate() {
        rank[a.index()] = i;
    }
    let mut seen: HashSet<(TermId, Vec<StateId>, Option<Symbol>)> = HashSet::new();
    // Frames: the state, and the next symbol index to try.
    let mut word: Vec<Symbol> = Vec::new();
    let mut stack: Vec<(TermId, Vec<StateId>, usize)> = vec![(root, start, 0)];
    let mut found = Found { words: 0, states: 0, bounded: false };
    let accepting = |q: &[StateId]| q.iter().zip(implementable).all(|(&s, d)| d.is_accepting(s));
    let mut entered = true;
    while let Some((t, q, next)) = stack.last().cloned() {
        if entered {
            entered = false;
            let last = word.last().copied();
            if depth.is_none() && !seen.insert((t, q.clone(), last)) {
                stack.pop();
                word.pop();
                continue;
            }
            found.states += 1;
            if found.states > budget {
                found.bounded = true;
                return found;
            }
            if terms.nullable(t) && accepting(&q) {
                found.words += 1;
                if visit(&word) {
                    return found;
                }
            }
        }
        let at_bound = depth.is_some_and(|d| word.len() >= d);
        let Some(&a) = symbols.get(next).filter(|_| !at_bound) else {
            if at_bound && symbols.iter().any(|&a| terms.derive(t, a) != Terms::EMPTY) {
                found.bounded = true;
            }
            stack.pop();
            word.pop();
            continue;
        };
        if let Some(top) = stack.last_mut() {
            top.2 = next + 1;
        }
        // Partial-order reduction.
        if word.last().is_some_and(|&b| rank[a.index()] < rank[b.index()] && dist.independent(a, b))
        {
            continue;
        }
        let d = terms.derive(t, a);
        if terms.is_empty_language(d) {
            continue;
        }
        let mut q2 = q.clone();
        let mut ok = true;
        for &i in dist.owners(a) {
            match implementable[i].next(q2[i], a) {
                Some(s) if s != StateId::DEAD => q2[i] = s,
                _ => {
                    ok = false;
                    break;
                }
            }
        }
        if !ok {
            continue;
        }
        word.push(a);
        stack.push((d, q2, 0));
        entered = true;
    }
    found
}

/// The expression's term in a new store.
pub fn terms_of(ast: &Ast) -> (Terms, TermId) {
    let mut terms = Terms::new();
    let (root, _) = terms.from_ast(ast);
    (terms, root)
}

/// `true` when `word` is in the task's language (by derivatives).
pub fn accepts(ast: &Ast, word: &[Symbol]) -> bool {
    let (mut terms, t) = terms_of(ast);
    terms.accepts(t, word)
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::automata::regex::parse;
    use crate::automata::{Alphabet, SymbolSet};

    /// a, b: robot 0's and robot 1's own; h: both robots'.
    fn setup() -> (Alphabet, Distribution) {
        let alpha = Alphabet::new(["a", "b", "h"]).unwrap();
        let s = |i: usize| Symbol::new(i).unwrap();
        let dist = Distribution::new(
            3,
            vec![SymbolSet::new(3, [s(0), s(2)]), SymbolSet::new(3, [s(1), s(2)])],
        )
        .unwrap();
        (alpha, dist)
    }

    fn closed(src: &str) -> bool {
        let (alpha, dist) = setup();
        certify(&parse(src, &alpha).unwrap(), &dist).trace_closed
    }

    #[test]
    fn the_certificate_proves_what_it_should_and_nothing_else() {
        assert!(closed("a & b"));
        assert!(closed("(a & b) h"));
        assert!(closed("((a & b) h)*"));
        assert!(closed("(a & b) h (a & b) h + h"));
        assert!(closed("a h b"), "h separates a and b");
        assert!(!closed("a b"), "b a is missing");
        assert!(!closed("(a b)*"));
        assert!(!closed("a & h"), "a and h share robot 0");
        assert!(!closed("(a & b) (a & b)"), "a b a b is in, a a b b is not");
    }

    #[test]
    fn the_widest_shuffle_is_measured() {
        let (alpha, dist) = setup();
        let c = certify(&parse("(a & b) h", &alpha).unwrap(), &dist);
        assert_eq!(c.widest_shuffle, 4);
        assert_eq!(c.depth, 3);
    }
}
