//! Decomposition: a task whose top-level shuffle has parts that no robot
//! connects is synthesized part by part and the plans are combined.

use super::*;
use crate::automata::regex::NodeId;

/// The groups of top-level shuffle operands that no robot connects, as
/// tasks of their own (their text for reports, their expression cut from
/// the task's), when there are at least two.
pub(super) fn decompose(mission: &Mission, task: &Task) -> Option<Vec<Task>> {
    use crate::automata::regex::NodeKind;
    let ast = &task.ast;
    let NodeKind::Shuffle(items) = ast.node(ast.root()).kind() else { return None };
    // The robots that own a request of each operand.
    let owners: Vec<Vec<bool>> = items
        .iter()
        .map(|&item| {
            let mut own = vec![false; mission.robots.len()];
            let mut stack = vec![item];
            while let Some(n) = stack.pop() {
                match ast.node(n).kind() {
                    NodeKind::Symbol(s) => {
                        for &i in mission.distribution.owners(*s) {
                            own[i] = true;
                        }
                    }
                    other => stack.extend(other.children().iter().copied()),
                }
            }
            own
        })
        .collect();
    // Union-find over operands that share a robot.
    let mut group: Vec<usize> = (0..items.len()).collect();
    fn find(g: &mut [usize], x: usize) -> usize {
        let mut r = x;
        while g[r] != r {
            r = g[r];
        }
        g[x] = r;
        r
    }
    for a in 0..items.len() {
        for b in a + 1..items.len() {
            if owners[a].iter().zip(&owners[b]).any(|(x, y)| *x && *y) {
                let (ra, rb) = (find(&mut group, a), find(&mut group, b));
                group[ra] = rb;
            }
        }
    }
    let mut groups: Vec<(usize, Vec<NodeId>)> = Vec::new();
    for (k, &item) in items.iter().enumerate() {
        let root = find(&mut group, k);
        match groups.iter_mut().find(|(r, _)| *r == root) {
            Some((_, v)) => v.push(item),
            None => groups.push((root, vec![item])),
        }
    }
    let text = |id: NodeId| match task.source.get(ast.node(id).span()) {
        Some(t) if !t.is_empty() => format!("({t})"),
        _ => ast.subtree(id).to_text(&mission.alphabet),
    };
    (groups.len() > 1).then(|| {
        groups
            .into_iter()
            .map(|(_, ids)| Task {
                source: ids.iter().map(|&id| text(id)).collect::<Vec<_>>().join(" & "),
                ast: ast.shuffle_of(&ids),
            })
            .collect()
    })
}

/// Synthesizes each independent group of the task and combines the plans.
pub(super) fn synthesize_parts(
    mission: &Mission,
    task: &Task,
    config: &Config,
    groups: &[Task],
    hash: u64,
) -> Result<Synthesis, SynthesisError> {
    let mut results = Vec::new();
    let mut parts = Vec::new();
    for part in groups {
        let text = &part.source;
        let s = synthesize_whole(mission, part, config, hash)?;
        let used: Vec<Symbol> = part
            .ast
            .nodes()
            .iter()
            .filter_map(|n| match n.kind() {
                crate::automata::regex::NodeKind::Symbol(x) => Some(*x),
                _ => None,
            })
            .collect();
        let mut robots: Vec<usize> =
            used.iter().flat_map(|&x| mission.distribution.owners(x).iter().copied()).collect();
        robots.sort_unstable();
        robots.dedup();
        parts.push(Part {
            task: text.clone(),
            robots,
            global: s.automata.global.clone(),
            product: s.automata.product.clone(),
            ag: s.automata.ag.clone(),
        });
        if s.status != Status::Ok {
            let mut s = s;
            s.reason =
                s.reason.map(|r| format!("in the independent part `{text}` of the task: {r}"));
            s.provenance = Provenance::Parts(parts);
            s.automata.global = None;
            s.automata.product = None;
            s.automata.ag = None;
            s.lazy_task = Some(task.ast.clone());
            return Ok(s);
        }
        results.push(s);
    }
    let mut out = results.remove(0);
    let rest = results;
    let mut timings = out.timings.clone();
    for r in &rest {
        for (name, d) in &r.timings {
            match timings.iter_mut().find(|(n, _)| n == name) {
                Some((_, t)) => *t += *d,
                None => timings.push((name, *d)),
            }
        }
    }
    let mut word = out.word.take().unwrap_or_default();
    for r in &rest {
        word.extend(r.word.iter().flatten().copied());
    }
    // Each robot takes its plan and its local automata from the part that
    // gives it services.
    for (i, plan) in out.robots.iter_mut().enumerate() {
        if let Some(r) = rest.iter().find(|r| !r.robots[i].service_plan.is_empty()) {
            *plan = r.robots[i].clone();
            out.automata.projected[i] = r.automata.projected[i].clone();
            out.automata.implementable[i] = r.automata.implementable[i].clone();
            out.automata.built_on_demand[i] = r.automata.built_on_demand[i];
        }
    }
    let rank = |m: Option<Method>| match m {
        Some(Method::ExactSearch) => 3,
        Some(Method::Ag) => 2,
        _ => 1,
    };
    for r in &rest {
        if rank(r.method) > rank(out.method) {
            out.method = r.method;
        }
        out.trace_closed = Some(out.trace_closed == Some(true) && r.trace_closed == Some(true));
        if out.trace_witness.is_none() {
            out.trace_witness = r.trace_witness.clone();
        }
        out.compared = out.compared.max(r.compared);
    }
    let plans: Vec<PlanOut> =
        out.robots.iter().map(|p| (p.ms_plan.clone(), p.distance, Vec::new())).collect();
    out.quality = Some(estimate(mission, &word, &plans, config));
    out.baseline = None;
    out.word = Some(word);
    out.timings = timings;
    // No automaton of the whole task was built: words are judged by its
    // derivatives, and the parts keep their own automata.
    out.automata.global = None;
    out.automata.product = None;
    out.automata.ag = None;
    out.lazy_task = Some(task.ast.clone());
    out.provenance = Provenance::Parts(parts);
    Ok(out)
}
