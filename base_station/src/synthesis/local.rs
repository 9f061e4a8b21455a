//! Steps 2-3 on demand: the local automata A_i = A|Sigma_i, from the
//! expression with the other robots' requests erased (projection is a
//! homomorphism, so it commutes with every operator, shuffle included), and
//! the implementable automata A_i^E = collapse(T_i (x) Â_i) (Definition 6),
//! one robot at a time, so never exponential in the team.

use crate::automata::compile::min_dfa_with_limit;
use crate::automata::determinize::determinize_with_limit;
use crate::automata::regex::{Ast, NodeId, NodeKind};
use crate::automata::{Dfa, Nfa, TooLarge, minimize, project};
use crate::mission::Mission;
use crate::task::Task;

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

/// A_i = A|Sigma_i for every robot, from the erased expressions, each
/// within `limit` states.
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
        .map(|(i, p)| {
            let erased = erase(&task.ast, p);
            let d = min_dfa_with_limit(&erased, &mission.alphabet, limit).map_err(|e| (i, e))?;
            project(&d, p).map_err(|e| (i, e))
        })
        .collect()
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
