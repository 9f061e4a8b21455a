//! Step 1 on demand: the task's automaton A as derivatives of its expression
//! ([`crate::automata::derive`]), and what the expression proves about it
//! ([`certify`]): whether it is trace-closed ([`Terms::trace_closed`]), and
//! how wide its shuffles are, which decides whether the explicit automata
//! are cheap enough to build ([`shape`], [`Shape::wide`]).

use crate::automata::derive::{TermId, Terms};
use crate::automata::regex::{Ast, NodeKind};
use crate::automata::{Distribution, Symbol};

/// What the expression proves about its language.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Certificate {
    /// The language is trace-closed under the distribution's independence.
    pub trace_closed: bool,
    /// The expression's size facts.
    pub shape: Shape,
}

/// The size facts of an expression, computed without recursion: what
/// decides between the explicit and the on-demand construction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shape {
    /// The largest product of (operand alphabet size + 1) over the
    /// expression's shuffles: a rough size of the explicit automaton.
    pub widest_shuffle: u64,
    /// The expression's nesting depth.
    pub depth: usize,
}

impl Shape {
    /// `true` when the derivatives (which recurse on the term) may be used.
    pub fn shallow(self) -> bool {
        self.depth <= MAX_DEPTH
    }

    /// `true` when the shuffles are too wide for explicit automata: the
    /// task is synthesized on demand.
    pub fn wide(self) -> bool {
        self.widest_shuffle >= WIDE_SHUFFLE
    }
}

/// The [`Shape`] of `ast`.
pub fn shape(ast: &Ast) -> Shape {
    let mut widest = 1u64;
    let mut alph: Vec<Vec<Symbol>> = vec![Vec::new(); ast.nodes().len()];
    let mut depth: Vec<usize> = vec![0; ast.nodes().len()];
    for id in ast.post_order() {
        let kind = ast.node(id).kind();
        let children = kind.children();
        depth[id.index()] = children.iter().map(|c| depth[c.index()]).max().map_or(1, |d| d + 1);
        let mut a: Vec<Symbol> = children.iter().flat_map(|c| alph[c.index()].clone()).collect();
        if let NodeKind::Symbol(s) = kind {
            a.push(*s);
        }
        a.sort_unstable();
        a.dedup();
        // A shuffle's automaton, and a formula's intersection's, is the
        // product of its operands'.
        if let NodeKind::Shuffle(_) | NodeKind::And(_) = kind {
            let size = children
                .iter()
                .fold(1u64, |acc, c| acc.saturating_mul(alph[c.index()].len() as u64 + 1));
            widest = widest.max(size);
        }
        alph[id.index()] = a;
    }
    Shape { widest_shuffle: widest, depth: depth[ast.root().index()] }
}

/// The certificate of `ast` under `dist`: trace-closedness by
/// [`Terms::trace_closed`] on the expression's term, and its [`Shape`].
pub fn certify(ast: &Ast, dist: &Distribution) -> Certificate {
    let shape = shape(ast);
    // The derivatives and the certificate recurse on the term: only for
    // expressions of bounded depth.
    let trace_closed = shape.shallow() && {
        let (mut terms, root) = terms_of(ast);
        terms.trace_closed(root, dist)
    };
    Certificate { trace_closed, shape }
}

/// Shuffles at least this large (see [`Shape::widest_shuffle`]) are built
/// on demand; smaller tasks keep the explicit automata (and their reports).
pub const WIDE_SHUFFLE: u64 = 4096;

/// Deeper expressions stay explicit (the derivatives recurse).
pub const MAX_DEPTH: usize = 1000;

/// The expression's term in a new store.
pub fn terms_of(ast: &Ast) -> (Terms, TermId) {
    let mut terms = Terms::new();
    let (root, _) = terms.from_ast(ast);
    (terms, root)
}

/// The most derivatives built to decide that a formula has no word.
pub const EMPTINESS_BUDGET: usize = 100_000;

/// `true` when the term `root` of `ast` (in `terms`) certainly has no word
/// over `symbols`. Only a formula's expression can be empty (a regular
/// expression cannot write ∅, and a substitution that would make it drops
/// it), so only a formula is walked: depth first through its
/// progressions, within [`EMPTINESS_BUDGET`]; past it, `false`.
pub fn certainly_empty(ast: &Ast, terms: &mut Terms, root: TermId, symbols: &[Symbol]) -> bool {
    ast.uses_logic() && terms.some_word(root, symbols, EMPTINESS_BUDGET) == Some(None)
}

/// The most nodes of a residual task spelled out by [`residual_text`].
pub const SHOWN: usize = 60;

/// The residual task `q` (what is left of a task, in `terms`) as the
/// replay and the live view show it: its expression, `∅` once it cannot
/// be done, or a note when it has more than [`SHOWN`] nodes.
pub fn residual_text(terms: &Terms, q: TermId, alphabet: &crate::automata::Alphabet) -> String {
    match terms.to_ast(q, SHOWN) {
        Ok(Some(a)) => a.to_text(alphabet),
        Ok(None) => "∅".to_owned(),
        Err(_) => format!("a residual of more than {SHOWN} nodes"),
    }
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
        assert!(closed("a & h"), "both orders are in, although a and h share robot 0");
        assert!(closed("(a h) & (h b)"), "a shuffle of closed parts, dependent or not");
        assert!(!closed("(a & b) (a & b)"), "a b a b is in, a a b b is not");
    }

    #[test]
    fn the_widest_shuffle_is_measured() {
        let (alpha, dist) = setup();
        let c = certify(&parse("(a & b) h", &alpha).unwrap(), &dist);
        assert_eq!(c.shape.widest_shuffle, 4);
        assert_eq!(c.shape.depth, 3);
    }
}
