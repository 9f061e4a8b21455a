//! The robots' motion: the transition systems T_i of the paper (Eq. 2), the
//! products P_i = T_i (x) Â_i of Definition 6, and shortest runs of the
//! local products P_i^loc (Algorithm 1, steps 9-11).

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap, VecDeque};

use crate::automata::{Dfa, Nfa, StateId, Symbol};
use crate::mission::{Mission, Vertex};

/// `true` when a robot's part of the task, `a_i`, is only the empty word:
/// it implements it by staying put, so no product with its motion is
/// needed.
pub fn idle(a_i: &Dfa) -> bool {
    a_i.is_accepting(a_i.start()) && a_i.live_transitions().next().is_none()
}

/// The product P_i = T_i (x) Â_i (Definition 6) as an epsilon-NFA over
/// Sigma_i, built from the states reachable from (v_0i, q_0i).
///
/// A state is a pair (v, q) of a vertex the robot may enter and a live state
/// of A_i. Driving along an edge (or staying) is an epsilon move; serving
/// sigma at v, where sigma occurs at v, moves A_i on sigma. The paper's
/// transition (v, q) -sigma-> (v', q') is here the service move to (v, q')
/// followed by the epsilon move to (v', q'), which accepts the same words.
pub fn implementation_product(mission: &Mission, robot: usize, a_i: &Dfa) -> Nfa {
    let r = &mission.robots[robot];
    let city = &mission.city;
    let mut nfa = Nfa::new(a_i.alphabet().clone());
    let mut index: HashMap<(Vertex, StateId), StateId> = HashMap::new();
    let mut queue = VecDeque::new();
    if a_i.start().is_dead() {
        return nfa;
    }
    let start = nfa.add_state(a_i.is_accepting(a_i.start()));
    nfa.add_start(start);
    index.insert((r.start, a_i.start()), start);
    queue.push_back((r.start, a_i.start()));
    let services: Vec<(usize, Symbol)> =
        a_i.alphabet().symbols().iter().copied().enumerate().collect();
    while let Some((v, q)) = queue.pop_front() {
        let from = index[&(v, q)];
        let mut targets: Vec<(Option<Symbol>, (Vertex, StateId))> = city
            .successors(v)
            .iter()
            .filter(|&&w| r.may_enter(w))
            .map(|&w| (None, (w, q)))
            .collect();
        for &(col, sym) in &services {
            if mission.occurs_at(sym, v) {
                let q2 = a_i.next_by_column(q, col);
                if !q2.is_dead() {
                    targets.push((Some(sym), (v, q2)));
                }
            }
        }
        for (label, key) in targets {
            let to = *index.entry(key).or_insert_with(|| {
                queue.push_back(key);
                nfa.add_state(a_i.is_accepting(key.1))
            });
            match label {
                None => nfa.add_eps(from, to),
                Some(sym) => nfa.add_transition(from, sym, to),
            }
        }
    }
    nfa
}

/// The vertices robot `robot` can reach from `from` (itself included).
pub fn reachable(mission: &Mission, robot: usize, from: &[Vertex]) -> Vec<bool> {
    let r = &mission.robots[robot];
    let mut seen = vec![false; mission.city.len()];
    let mut queue: VecDeque<Vertex> = VecDeque::new();
    for &v in from {
        if r.may_enter(v) && !seen[v.index()] {
            seen[v.index()] = true;
            queue.push_back(v);
        }
    }
    while let Some(v) = queue.pop_front() {
        for &w in mission.city.successors(v) {
            if r.may_enter(w) && !seen[w.index()] {
                seen[w.index()] = true;
                queue.push_back(w);
            }
        }
    }
    seen
}

/// Shortest paths by edge length from `from` through the vertices `enter`
/// allows: per vertex its distance in micrometres (`u64::MAX` when
/// unreachable, so sums are exact and deterministic) and its predecessor on
/// a shortest path (Dijkstra; among equal distances, lower vertex ids are
/// settled first).
pub fn distances(
    mission: &Mission,
    from: Vertex,
    enter: impl Fn(Vertex) -> bool,
) -> (Vec<u64>, Vec<Option<Vertex>>) {
    let city = &mission.city;
    let mut dist = vec![u64::MAX; city.len()];
    let mut prev: Vec<Option<Vertex>> = vec![None; city.len()];
    dist[from.index()] = 0;
    let mut heap = BinaryHeap::from([Reverse((0u64, from))]);
    while let Some(Reverse((d, v))) = heap.pop() {
        if d > dist[v.index()] {
            continue;
        }
        for &w in city.successors(v) {
            let nd = d.saturating_add((city.edge_length(v, w) * 1e6).round() as u64);
            if enter(w) && nd < dist[w.index()] {
                dist[w.index()] = nd;
                prev[w.index()] = Some(v);
                heap.push(Reverse((nd, w)));
            }
        }
    }
    (dist, prev)
}

/// One entry of an MS plan (Definition 5): visit a vertex, or serve a
/// request at the vertex just visited.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MsEntry {
    /// Visit the vertex.
    Visit(Vertex),
    /// Serve the request at the previous vertex.
    Serve(Symbol),
}

/// A shortest accepted run of P_i^loc: the robot serves `word` in order,
/// service j at one of `allowed[j]`, along edges of least total length.
/// Returns the MS plan and its length in metres, or `None` when the robot
/// cannot do it.
pub fn shortest_plan(
    mission: &Mission,
    robot: usize,
    word: &[Symbol],
    allowed: &[Vec<Vertex>],
) -> Option<(Vec<MsEntry>, f64)> {
    let r = &mission.robots[robot];
    let city = &mission.city;
    let n = city.len();
    let layers = word.len() + 1;
    // Node (v, k): at v with k services done. Costs in micrometres, so the
    // search is exact and deterministic.
    let node = |v: Vertex, k: usize| k * n + v.index();
    let mut dist = vec![u64::MAX; n * layers];
    let mut prev: Vec<Option<usize>> = vec![None; n * layers];
    let mut heap = BinaryHeap::new();
    let s = node(r.start, 0);
    dist[s] = 0;
    heap.push(Reverse((0u64, s)));
    let mut goal = None;
    while let Some(Reverse((d, x))) = heap.pop() {
        if d > dist[x] {
            continue;
        }
        let (k, v) = (x / n, Vertex::from_usize(x % n));
        if k == word.len() {
            goal = Some(x);
            break;
        }
        let mut relax = |y: usize, cost: u64, heap: &mut BinaryHeap<Reverse<(u64, usize)>>| {
            let nd = d.saturating_add(cost);
            if nd < dist[y] {
                dist[y] = nd;
                prev[y] = Some(x);
                heap.push(Reverse((nd, y)));
            }
        };
        if allowed[k].contains(&v) {
            relax(node(v, k + 1), 0, &mut heap);
        }
        for &w in city.successors(v) {
            if r.may_enter(w) {
                let um = (city.edge_length(v, w) * 1e6).round() as u64;
                relax(node(w, k), um, &mut heap);
            }
        }
    }
    let goal = goal?;
    let mut path = vec![goal];
    let mut cur = goal;
    while let Some(p) = prev[cur] {
        path.push(p);
        cur = p;
    }
    path.reverse();
    let mut plan = vec![MsEntry::Visit(r.start)];
    for pair in path.windows(2) {
        let (kx, ky) = (pair[0] / n, pair[1] / n);
        let w = Vertex::from_usize(pair[1] % n);
        if ky > kx {
            if matches!(plan.last(), Some(MsEntry::Serve(_))) {
                plan.push(MsEntry::Visit(w));
            }
            plan.push(MsEntry::Serve(word[kx]));
        } else {
            plan.push(MsEntry::Visit(w));
        }
    }
    Some((plan, dist[goal] as f64 / 1e6))
}

/// The motion plan of an MS plan: its vertices (m_i = ms_i restricted to V).
pub fn motion_plan(plan: &[MsEntry]) -> Vec<Vertex> {
    plan.iter()
        .filter_map(|e| match e {
            MsEntry::Visit(v) => Some(*v),
            MsEntry::Serve(_) => None,
        })
        .collect()
}

/// The service plan of an MS plan (s_i = ms_i restricted to Sigma_i).
pub fn service_plan(plan: &[MsEntry]) -> Vec<Symbol> {
    plan.iter()
        .filter_map(|e| match e {
            MsEntry::Serve(s) => Some(*s),
            MsEntry::Visit(_) => None,
        })
        .collect()
}
