//! Steps 2-3 on demand: the local automata A_i = A|Sigma_i, from the
//! expression with the other robots' requests erased (projection is a
//! homomorphism, so it commutes with every operator, shuffle included), and
//! the implementable automata A_i^E = collapse(T_i (x) Â_i) (Definition 6),
//! one robot at a time, so never exponential in the team.

use crate::automata::compile::min_dfa;
use crate::automata::regex::{Ast, NodeId, NodeKind};
use crate::automata::{determinize, minimize, project};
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

/// A_i = A|Sigma_i for every robot, from the erased expressions.
///
/// # Errors
/// A projection's automaton exceeds the determinization limit.
pub fn projections(
    mission: &Mission,
    task: &Task,
) -> Result<Vec<crate::automata::Dfa>, crate::automata::TooLarge> {
    mission
        .distribution
        .parts()
        .iter()
        .map(|p| {
            let erased = erase(&task.ast, p);
            let d = min_dfa(&erased, &mission.alphabet)?;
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
) -> Result<Vec<crate::automata::Dfa>, crate::automata::TooLarge> {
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
