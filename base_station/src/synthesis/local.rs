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
use crate::automata::{Dfa, Nfa, TooLarge, minimize, project};
use crate::mission::Mission;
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
