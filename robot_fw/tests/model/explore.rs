//! An exhaustive explorer of finite models: breadth-first over every
//! state reachable from the initial ones, checking invariants in each
//! state (a violation comes with the shortest trace to it), and then
//! liveness as "from every reachable state the goal can still be reached
//! by fair steps" (AG EF goal, over the steps that are not faults such as a
//! lost frame or a crash): a state from which it cannot is a stranding,
//! reported with its trace. Under strong fairness of the fair steps this is
//! exactly "the goal is eventually reached" for a finite model.
//!
//! States are merged by a fingerprint the model computes (so it can
//! abstract what does not matter, such as absolute time); the explorer is
//! itself tested on models with planted bugs (`robot_fw/tests/model_check.rs`).

use std::collections::HashMap;
use std::fmt::Debug;
use std::time::{Duration, Instant};

/// A finite transition system.
pub trait Model {
    /// A state.
    type State: Clone;
    /// A step from one state to another.
    type Action: Clone + Debug;
    /// The initial states.
    fn init(&self) -> Vec<Self::State>;
    /// The steps enabled in `s`.
    fn actions(&self, s: &Self::State, out: &mut Vec<Self::Action>);
    /// The state after `a` in `s` (`None`: not possible after all).
    fn next(&self, s: &Self::State, a: &Self::Action) -> Option<Self::State>;
    /// States with one fingerprint are one state.
    fn fingerprint(&self, s: &Self::State) -> u64;
    /// Whether `a` is a fault (not a step fairness promises).
    fn is_fault(&self, a: &Self::Action) -> bool;
    /// Why `s` breaks an invariant, if it does.
    fn violation(&self, s: &Self::State) -> Option<String>;
    /// Whether `s` is a goal (the run is over as it should be).
    fn is_goal(&self, s: &Self::State) -> bool;
}

/// What an exploration found.
#[derive(Clone, Debug)]
pub struct Report<A> {
    /// Distinct states reached.
    pub states: usize,
    /// Steps taken (edges).
    pub edges: usize,
    /// The longest shortest trace.
    pub depth: usize,
    /// Whether every reachable state was explored (else the state bound
    /// was hit, and liveness was not checked).
    pub complete: bool,
    /// The first invariant broken: why, and the shortest trace to it.
    pub violation: Option<(String, Vec<A>)>,
    /// A state from which no fair steps reach the goal, with its trace.
    pub stranded: Option<Vec<A>>,
    /// How long it took.
    pub elapsed: Duration,
}

struct Node<S, A> {
    /// The state, until it is expanded (then only its trace and edges are
    /// needed: memory is the frontier's, not every state's).
    state: Option<S>,
    parent: usize,
    action: Option<A>,
    depth: usize,
}

/// Explores `model` up to `max_states` distinct states.
pub fn explore<M: Model>(model: &M, max_states: usize) -> Report<M::Action> {
    let t0 = Instant::now();
    let mut nodes: Vec<Node<M::State, M::Action>> = Vec::new();
    let mut index: HashMap<u64, usize> = HashMap::new();
    // Fair successors of each node, for the liveness check.
    let mut fair: Vec<Vec<usize>> = Vec::new();
    let mut edges = 0usize;
    let mut violation = None;
    // The goal states, found as they are expanded.
    let mut goals = Vec::new();
    for s in model.init() {
        let fp = model.fingerprint(&s);
        if let std::collections::hash_map::Entry::Vacant(e) = index.entry(fp) {
            e.insert(nodes.len());
            nodes.push(Node { state: Some(s), parent: usize::MAX, action: None, depth: 0 });
            fair.push(Vec::new());
        }
    }
    let trace = |nodes: &[Node<M::State, M::Action>], mut i: usize| {
        let mut t = Vec::new();
        while let Some(a) = &nodes[i].action {
            t.push(a.clone());
            i = nodes[i].parent;
        }
        t.reverse();
        t
    };
    for n in &nodes {
        if let Some(why) = n.state.as_ref().and_then(|s| model.violation(s)) {
            violation = Some((why, Vec::new()));
        }
    }
    let mut next = 0;
    let mut complete = true;
    let mut actions = Vec::new();
    while next < nodes.len() && violation.is_none() {
        if nodes.len() >= max_states {
            complete = false;
            break;
        }
        actions.clear();
        let Some(here) = nodes[next].state.take() else { break };
        if model.is_goal(&here) {
            goals.push(next);
        }
        model.actions(&here, &mut actions);
        for a in actions.drain(..) {
            let Some(s) = model.next(&here, &a) else { continue };
            edges += 1;
            let fp = model.fingerprint(&s);
            let to = match index.get(&fp) {
                Some(&j) => j,
                None => {
                    let j = nodes.len();
                    index.insert(fp, j);
                    let bad = model.violation(&s);
                    let depth = nodes[next].depth + 1;
                    nodes.push(Node {
                        state: Some(s),
                        parent: next,
                        action: Some(a.clone()),
                        depth,
                    });
                    fair.push(Vec::new());
                    if let Some(why) = bad {
                        violation = Some((why, trace(&nodes, j)));
                    }
                    j
                }
            };
            if !model.is_fault(&a) {
                fair[next].push(to);
            }
            if violation.is_some() {
                break;
            }
        }
        next += 1;
    }
    let depth = nodes.iter().map(|n| n.depth).max().unwrap_or(0);
    let mut stranded = None;
    if complete && violation.is_none() {
        // Backwards from the goals over fair steps: who can still finish.
        let mut preds: Vec<Vec<usize>> = vec![Vec::new(); nodes.len()];
        for (i, succ) in fair.iter().enumerate() {
            for &j in succ {
                preds[j].push(i);
            }
        }
        let mut can = vec![false; nodes.len()];
        let mut stack = goals;
        for &i in &stack {
            can[i] = true;
        }
        while let Some(j) = stack.pop() {
            for &i in &preds[j] {
                if !can[i] {
                    can[i] = true;
                    stack.push(i);
                }
            }
        }
        // The first such state in breadth-first order has a shortest trace.
        if let Some(i) = (0..nodes.len()).find(|&i| !can[i]) {
            stranded = Some(trace(&nodes, i));
        }
    }
    Report {
        states: nodes.len(),
        edges,
        depth,
        complete,
        violation,
        stranded,
        elapsed: t0.elapsed(),
    }
}
