//! Where the vertices of a city are: the mission's positions, and for the
//! vertices without one a layout of the city's graph. The simulator's
//! geometry (segment lengths, which approach a light faces) and every
//! picture use it, so a city without positions still drives and draws.
//!
//! The layout follows the city's structure:
//!
//! 1. a lane entered from intersection `a` and leaving to intersection `b`
//!    is one lane of the road `a`-`b`, and a lot reached from a lane hangs
//!    off it; every other vertex (intersections, regions, lanes of another
//!    shape) is a node of the city's skeleton, joined by its roads and
//!    edges;
//! 2. the skeleton's nodes without a position are laid out by a
//!    force-directed layout (Fruchterman and Reingold, 1991, the `fdg-sim`
//!    crate) in which the nodes with a position stay where the mission
//!    puts them, from a deterministic start (the same city, the same
//!    layout, in every process);
//! 3. each lane without a position goes beside its road's middle, to the
//!    left of its direction of travel ([`lane_at`], as the bundled cities
//!    draw their lanes), so the two lanes of a road are apart, and each lot
//!    without a position beyond its lane ([`lot_at`]); a road from an
//!    intersection back to it (a loop) points away from the city's middle.
//!
//! When the mission places none of the skeleton, the force layout starts
//! from the graph's own shape, by pivot MDS (`pivot_mds`: road
//! distances to a few spread pivots, projected on their two main axes), so
//! a grid city starts as a grid and is not folded; otherwise the unplaced
//! nodes start on a circle around the placed ones. A skeleton of more than
//! [`MAX_FORCE_NODES`] nodes without positions takes that shape as it is
//! (a road 2 m long), or, beside placed nodes, a square grid 2 m apart
//! (the force layout costs the square of the nodes at each step).

use fdg_sim::glam::Vec3;
use fdg_sim::{ForceGraph, ForceGraphHelper, Simulation, SimulationParameters};
use nalgebra::{Point2, Vector2};

use crate::spec::{Kind, WorldSpec};

/// How far a lane is from its road's axis, as a part of the road's length.
pub const LANE_OFFSET: f64 = 0.05;
/// How far beyond its lane a lot is, as a part of the road's length.
pub const LOT_OFFSET: f64 = 0.15;
/// The most skeleton nodes without positions laid out by forces.
pub const MAX_FORCE_NODES: usize = 400;
/// The force layout's steps.
const STEPS: usize = 300;
/// The force layout's units in a metre (its natural edge length is about
/// 45 units; roads are about 2 m).
const UNITS_PER_M: f64 = 22.5;

/// How far apart two roads between the same intersections are, at their
/// middles, as a part of their length.
pub const PARALLEL_OFFSET: f64 = 0.3;

/// Where the lane of a road from `a` to `b` goes (travel from `a` to
/// `b`): the road's middle, moved to the left of the direction of travel by
/// [`LANE_OFFSET`] of the road's length. `road` counts the roads between
/// the same two intersections before this one: the second and later ones
/// bend away from the first, on alternate sides, by [`PARALLEL_OFFSET`].
pub fn lane_at(a: [f64; 2], b: [f64; 2], road: usize) -> [f64; 2] {
    beside(a, b, road, LANE_OFFSET)
}

/// Where a lot of the lane of a road from `a` to `b` goes: beyond the lane,
/// on its side of the road, [`LOT_OFFSET`] of the road's length further.
pub fn lot_at(a: [f64; 2], b: [f64; 2], road: usize) -> [f64; 2] {
    beside(a, b, road, LANE_OFFSET + LOT_OFFSET)
}

/// The middle of road number `road` between `a` and `b` (see
/// [`lane_at`]), moved left of `a` -> `b` by `part` of its length.
fn beside(a: [f64; 2], b: [f64; 2], road: usize, part: f64) -> [f64; 2] {
    let d = [b[0] - a[0], b[1] - a[1]];
    // The left normal of d, as long as d; and the same normal for both
    // directions of travel, for the bend of parallel roads.
    let left = [-d[1], d[0]];
    let canonical = if (a[0], a[1]) <= (b[0], b[1]) { left } else { [-left[0], -left[1]] };
    let k = road.div_ceil(2) as f64;
    let bend = if road % 2 == 1 { k } else { -k } * PARALLEL_OFFSET;
    [
        (a[0] + b[0]) / 2.0 + left[0] * part + canonical[0] * bend,
        (a[1] + b[1]) / 2.0 + left[1] * part + canonical[1] * bend,
    ]
}

/// What a vertex is to the layout.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Role {
    /// A node of the skeleton.
    Node,
    /// A lane of the road from `.0` to `.1`.
    Lane(usize, usize),
    /// A lot off the lane `.0`.
    Lot(usize),
}

/// The positions of `spec`'s vertices (see the module's documentation).
pub fn layout(spec: &WorldSpec) -> Vec<Point2<f64>> {
    let n = spec.vertices.len();
    let kind = |v: usize| spec.vertices[v].kind;
    let mut into: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut out: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &(u, v) in &spec.edges {
        let (u, v) = (usize::from(u), usize::from(v));
        if u < n && v < n && u != v {
            out[u].push(v);
            into[v].push(u);
        }
    }
    let mut pos: Vec<Option<[f64; 2]>> = spec.vertices.iter().map(|v| v.at).collect();
    let roles: Vec<Role> = (0..n)
        .map(|v| {
            if pos[v].is_some() {
                return Role::Node;
            }
            let first =
                |list: &[usize]| list.iter().copied().find(|&u| kind(u) == Kind::Intersection);
            match kind(v) {
                Kind::Lane => match (first(&into[v]), first(&out[v])) {
                    (Some(a), Some(b)) => Role::Lane(a, b),
                    _ => Role::Node,
                },
                Kind::Lot => match into[v].iter().copied().find(|&u| kind(u) == Kind::Lane) {
                    Some(l) => Role::Lot(l),
                    None => Role::Node,
                },
                _ => Role::Node,
            }
        })
        .collect();
    // The skeleton: every node, joined by the roads its lanes make and by
    // its own edges. (A lot off a lane that is a node, placed or of
    // another shape, goes beside that lane once the nodes are placed.)
    let nodes: Vec<usize> = (0..n).filter(|&v| roles[v] == Role::Node).collect();
    let mut links: Vec<(usize, usize)> = Vec::new();
    for (v, role) in roles.iter().enumerate() {
        match *role {
            Role::Lane(a, b) if a != b => links.push((a, b)),
            Role::Node => {
                links.extend(out[v].iter().filter(|&&w| roles[w] == Role::Node).map(|&w| (v, w)));
            }
            _ => {}
        }
    }
    place_skeleton(&mut pos, &nodes, &links);
    let center = centroid(nodes.iter().filter_map(|&v| pos[v]));
    let road = mean_road(&pos, &links);
    // Lanes, then lots: beside their road, beyond their lane. A loop's
    // lanes alternate sides of its axis, in the city's order.
    // The j-th lane from a to b is a lane of the j-th road between them.
    let mut loops = vec![0usize; n];
    let mut parallel: std::collections::HashMap<(usize, usize), usize> = Default::default();
    let mut number = vec![0usize; n];
    for v in 0..n {
        if let Role::Lane(a, b) = roles[v] {
            let (pa, pb) = road_ends(&pos, a, b, center, road);
            pos[v] = Some(if a == b {
                loops[a] += 1;
                let side = if loops[a] % 2 == 1 { 1.0 } else { -1.0 };
                beside(pa, [2.0 * pb[0] - pa[0], 2.0 * pb[1] - pa[1]], 0, side * LANE_OFFSET * 0.5)
            } else {
                let j = parallel.entry((a, b)).or_insert(0);
                number[v] = *j;
                *j += 1;
                lane_at(pa, pb, number[v])
            });
        }
    }
    for v in 0..n {
        if let Role::Lot(l) = roles[v] {
            pos[v] = Some(match roles[l] {
                Role::Lane(a, b) => {
                    let (pa, pb) = road_ends(&pos, a, b, center, road);
                    if a == b {
                        beside(pa, pb, 0, LANE_OFFSET + LOT_OFFSET)
                    } else {
                        lot_at(pa, pb, number[l])
                    }
                }
                _ => {
                    let p = pos[l].unwrap_or(center);
                    [p[0] + 0.3 * road, p[1] - 0.3 * road]
                }
            });
        }
    }
    pos.iter()
        .map(|p| p.map_or(Point2::new(center[0], center[1]), |p| Point2::new(p[0], p[1])))
        .collect()
}

/// The skeleton's nodes without positions, laid out (see [`layout`]).
fn place_skeleton(pos: &mut [Option<[f64; 2]>], nodes: &[usize], links: &[(usize, usize)]) {
    let free: Vec<usize> = nodes.iter().copied().filter(|&v| pos[v].is_none()).collect();
    if free.is_empty() {
        return;
    }
    let fixed: Vec<[f64; 2]> = nodes.iter().filter_map(|&v| pos[v]).collect();
    let center = centroid(fixed.iter().copied());
    // With nothing placed, the start is the graph's own shape (pivot MDS):
    // a grid starts as a grid, a chain as a line.
    let shape = if fixed.is_empty() { pivot_mds(pos.len(), nodes, links) } else { Vec::new() };
    if free.len() > MAX_FORCE_NODES && !shape.is_empty() {
        // Too many for the force layout: the shape, a road 2 m long.
        for (&v, p) in nodes.iter().zip(&shape) {
            pos[v] = Some([center[0] + 2.0 * p[0], center[1] + 2.0 * p[1]]);
        }
        return;
    }
    if free.len() > MAX_FORCE_NODES {
        // A grid, 2 m apart, right of the positioned nodes.
        let side = (free.len() as f64).sqrt().ceil() as usize;
        let x0 = fixed.iter().map(|p| p[0]).fold(center[0], f64::max) + 2.0;
        for (k, &v) in free.iter().enumerate() {
            pos[v] = Some([x0 + 2.0 * (k % side) as f64, center[1] + 2.0 * (k / side) as f64]);
        }
        return;
    }
    let mut graph: ForceGraph<(), ()> = ForceGraph::default();
    let index: Vec<Option<fdg_sim::petgraph::graph::NodeIndex>> = {
        let mut index = vec![None; pos.len()];
        for &v in nodes {
            index[v] = Some(graph.add_force_node(v.to_string(), ()));
        }
        index
    };
    for &(u, v) in links {
        if let (Some(a), Some(b)) = (index[u], index[v]) {
            if a != b && !graph.contains_edge(a, b) {
                graph.add_edge(a, b, ());
            }
        }
    }
    // The start: the graph's shape when nothing is placed; else the nodes
    // with a position there, the others on a circle around them in the
    // city's order (no randomness).
    let radius = (free.len() as f64).sqrt() * 45.0 + 45.0;
    let mut start: Vec<(fdg_sim::petgraph::graph::NodeIndex, Vec3, bool)> = Vec::new();
    let mut k = 0;
    for (n, &v) in nodes.iter().enumerate() {
        let Some(i) = index[v] else { continue };
        let (p, pinned) = match (pos[v], shape.get(n)) {
            (Some(p), _) => (units(p, center), true),
            (None, Some(p)) => (Vec3::new((p[0] * 45.0) as f32, (p[1] * 45.0) as f32, 0.0), false),
            (None, None) => {
                let angle = std::f64::consts::TAU * k as f64 / free.len() as f64;
                k += 1;
                (
                    Vec3::new((radius * angle.cos()) as f32, (radius * angle.sin()) as f32, 0.0),
                    false,
                )
            }
        };
        start.push((i, p, pinned));
    }
    let mut sim = Simulation::from_graph(graph, SimulationParameters::default());
    let set = |sim: &mut Simulation<(), ()>, only_pinned: bool| {
        let g = sim.get_graph_mut();
        for &(i, p, pinned) in &start {
            if pinned || !only_pinned {
                g[i].location = p;
                g[i].old_location = p;
                if pinned {
                    g[i].velocity = Vec3::ZERO;
                }
            }
        }
    };
    set(&mut sim, false);
    for _ in 0..STEPS {
        sim.update(0.035);
        set(&mut sim, true);
    }
    let g = sim.get_graph();
    let laid: Vec<(usize, [f64; 2])> = nodes
        .iter()
        .filter(|&&v| pos[v].is_none())
        .filter_map(|&v| index[v].map(|i| (v, g[i].location)))
        .map(|(v, l)| {
            let p = [
                f64::from(l.x) / UNITS_PER_M + center[0],
                f64::from(l.y) / UNITS_PER_M + center[1],
            ];
            (v, if p[0].is_finite() && p[1].is_finite() { p } else { center })
        })
        .collect();
    for (v, p) in laid {
        pos[v] = Some(p);
    }
}

/// How many pivots [`pivot_mds`] measures from, at most.
const PIVOTS: usize = 40;

/// The skeleton's shape by pivot MDS (Brandes and Pich, *Eigensolver
/// methods for progressive multidimensional scaling of large data*, 2006):
/// each node's road distances to a few pivots spread over the graph (each
/// the farthest from those before), double-centred, projected on the two
/// main axes. The positions of `nodes`, in its order, a road 1 long on
/// average; components side by side. Empty when it cannot tell (no
/// nodes, or the axes are not finite).
fn pivot_mds(n: usize, nodes: &[usize], links: &[(usize, usize)]) -> Vec<[f64; 2]> {
    let m = nodes.len();
    let mut at = vec![usize::MAX; n];
    for (k, &v) in nodes.iter().enumerate() {
        at[v] = k;
    }
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); m];
    for &(u, v) in links {
        let (a, b) = (at.get(u).copied(), at.get(v).copied());
        if let (Some(a), Some(b)) = (a, b) {
            if a != usize::MAX && b != usize::MAX && a != b {
                adj[a].push(b);
                adj[b].push(a);
            }
        }
    }
    let bfs = |from: usize| {
        let mut d = vec![usize::MAX; m];
        let mut queue = std::collections::VecDeque::from([from]);
        d[from] = 0;
        while let Some(u) = queue.pop_front() {
            for &w in &adj[u] {
                if d[w] == usize::MAX {
                    d[w] = d[u] + 1;
                    queue.push_back(w);
                }
            }
        }
        d
    };
    let mut out = vec![[0.0; 2]; m];
    let mut done = vec![false; m];
    let mut x_next = 0.0;
    for first in 0..m {
        if done[first] {
            continue;
        }
        let reach = bfs(first);
        let part: Vec<usize> = (0..m).filter(|&k| reach[k] != usize::MAX).collect();
        for &k in &part {
            done[k] = true;
        }
        let coords = component_mds(&part, &reach, &bfs);
        let Some(coords) = coords else { return Vec::new() };
        let min_x = coords.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
        let max_x = coords.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max);
        for (&k, p) in part.iter().zip(&coords) {
            out[k] = [p[0] - min_x + x_next, p[1]];
        }
        x_next += max_x - min_x + 2.0;
    }
    // Centred, a road 1 long on average.
    let mean: f64 = {
        let lengths: Vec<f64> = (0..m)
            .flat_map(|a| adj[a].iter().map(move |&b| (a, b)))
            .map(|(a, b)| (out[a][0] - out[b][0]).hypot(out[a][1] - out[b][1]))
            .collect();
        if lengths.is_empty() { 1.0 } else { lengths.iter().sum::<f64>() / lengths.len() as f64 }
    };
    // Turned so that the roads run along the axes as far as they can (the
    // mean of their directions modulo a right angle), as maps draw a city.
    let (mut sin, mut cos) = (0.0, 0.0);
    for a in 0..m {
        for &b in &adj[a] {
            let phi = (out[b][1] - out[a][1]).atan2(out[b][0] - out[a][0]);
            sin += (4.0 * phi).sin();
            cos += (4.0 * phi).cos();
        }
    }
    let turn = if sin.hypot(cos) > 1e-9 { -sin.atan2(cos) / 4.0 } else { 0.0 };
    let (st, ct) = turn.sin_cos();
    let c = centroid(out.iter().copied());
    let scale = if mean > 1e-9 { 1.0 / mean } else { 1.0 };
    out.iter()
        .map(|p| {
            let (x, y) = ((p[0] - c[0]) * scale, (p[1] - c[1]) * scale);
            [x * ct - y * st, x * st + y * ct]
        })
        .collect()
}

/// Pivot MDS of one component `part` (`reach` its distances from its
/// first node), in road steps; `None` when the axes are not finite.
fn component_mds(
    part: &[usize],
    reach: &[usize],
    bfs: &dyn Fn(usize) -> Vec<usize>,
) -> Option<Vec<[f64; 2]>> {
    use nalgebra::DMatrix;
    let size = part.len();
    if size <= 2 {
        return Some((0..size).map(|k| [k as f64, 0.0]).collect());
    }
    // Pivots: each the farthest from those before (the first, from the
    // component's first node).
    let far = |d: &[usize]| part.iter().copied().max_by_key(|&k| (d[k], std::cmp::Reverse(k)));
    let mut nearest: Vec<usize> = reach.to_vec();
    let mut dists: Vec<Vec<usize>> = Vec::new();
    let mut pivot = far(reach)?;
    for _ in 0..PIVOTS.min(size) {
        let d = bfs(pivot);
        for &k in part {
            nearest[k] = nearest[k].min(d[k]);
        }
        dists.push(d);
        let next = far(&nearest)?;
        if nearest[next] == 0 {
            break;
        }
        pivot = next;
    }
    let piv = dists.len();
    // Squared distances, double-centred.
    let mut c = DMatrix::from_fn(size, piv, |i, j| {
        let d = dists[j][part[i]] as f64;
        d * d
    });
    let rows: Vec<f64> = (0..size).map(|i| c.row(i).mean()).collect();
    let cols: Vec<f64> = (0..piv).map(|j| c.column(j).mean()).collect();
    let all = c.mean();
    for i in 0..size {
        for j in 0..piv {
            c[(i, j)] = -0.5 * (c[(i, j)] - rows[i] - cols[j] + all);
        }
    }
    let eig = (c.transpose() * &c).symmetric_eigen();
    let mut order: Vec<usize> = (0..piv).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let axis = |k: usize| {
        order
            .get(k)
            .map(|&o| &c * eig.eigenvectors.column(o))
            .filter(|v| v.iter().all(|x| x.is_finite()))
    };
    let x = axis(0)?;
    let y = axis(1).unwrap_or_else(|| nalgebra::DVector::zeros(size));
    Some((0..size).map(|i| [x[i], y[i]]).collect())
}

/// A position in the force layout's units, about `center`.
fn units(p: [f64; 2], center: [f64; 2]) -> Vec3 {
    Vec3::new(
        ((p[0] - center[0]) * UNITS_PER_M) as f32,
        ((p[1] - center[1]) * UNITS_PER_M) as f32,
        0.0,
    )
}

/// The mean of `points` (the origin for none).
fn centroid(points: impl Iterator<Item = [f64; 2]>) -> [f64; 2] {
    let (mut sum, mut count) = (Vector2::zeros(), 0usize);
    for p in points {
        sum += Vector2::new(p[0], p[1]);
        count += 1;
    }
    if count == 0 { [0.0, 0.0] } else { [sum.x / count as f64, sum.y / count as f64] }
}

/// The mean length of the skeleton's links with both ends placed (2 m when
/// there is none).
fn mean_road(pos: &[Option<[f64; 2]>], links: &[(usize, usize)]) -> f64 {
    let lengths: Vec<f64> = links
        .iter()
        .filter_map(|&(u, v)| Some((pos[u]?, pos[v]?)))
        .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
        .filter(|&l| l > 1e-9)
        .collect();
    if lengths.is_empty() { 2.0 } else { lengths.iter().sum::<f64>() / lengths.len() as f64 }
}

/// The ends of the road from `a` to `b` to put its lanes beside: the
/// intersections, or for a loop (`a == b`) the intersection and a point a
/// third of a road away from the city's middle.
fn road_ends(
    pos: &[Option<[f64; 2]>],
    a: usize,
    b: usize,
    center: [f64; 2],
    road: f64,
) -> ([f64; 2], [f64; 2]) {
    let pa = pos[a].unwrap_or(center);
    let pb = pos[b].unwrap_or(center);
    if a != b && (pa[0] - pb[0]).hypot(pa[1] - pb[1]) > 1e-9 {
        return (pa, pb);
    }
    let away = Vector2::new(pa[0] - center[0], pa[1] - center[1]);
    let away = if away.norm() > 1e-9 { away.normalize() } else { Vector2::new(1.0, 0.0) };
    let far = [pa[0] + away.x * 0.6 * road, pa[1] + away.y * 0.6 * road];
    (pa, far)
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::spec::VertexSpec;

    /// An `n` x `n` grid of intersections (at their place when `placed`),
    /// a road between neighbours with two lanes and a lot on its `l` lane,
    /// and a loop road at the first intersection.
    fn grid(n: usize, placed: bool) -> (WorldSpec, Vec<(usize, usize, usize, usize)>) {
        let mut vertices = Vec::new();
        let mut edges = Vec::new();
        let mut vertex = |name: String, kind: Kind, at: Option<[f64; 2]>| {
            vertices.push(VertexSpec { name, kind, at, comm: false });
            vertices.len() - 1
        };
        for r in 0..n {
            for c in 0..n {
                let at = placed.then_some([2.0 * c as f64, 2.0 * r as f64]);
                vertex(format!("I{r}_{c}"), Kind::Intersection, at);
            }
        }
        let mut roads = Vec::new();
        let mut pairs = vec![(0, 0)];
        for r in 0..n {
            for c in 0..n {
                if c + 1 < n {
                    pairs.push((r * n + c, r * n + c + 1));
                }
                if r + 1 < n {
                    pairs.push((r * n + c, (r + 1) * n + c));
                }
            }
        }
        for (k, &(a, b)) in pairs.iter().enumerate() {
            let l = vertex(format!("R{k}l"), Kind::Lane, None);
            let rl = vertex(format!("R{k}r"), Kind::Lane, None);
            let lot = vertex(format!("P{k}"), Kind::Lot, None);
            for (u, v) in [(a, l), (l, b), (b, rl), (rl, a), (l, lot), (lot, l)] {
                edges.push((u as u16, v as u16));
            }
            roads.push((a, b, l, rl));
            let _ = lot;
        }
        let spec = WorldSpec {
            vertices,
            edges,
            requests: Vec::new(),
            owners: Vec::new(),
            plan_hash: 0,
            cars: Vec::new(),
        };
        (spec, roads)
    }

    fn dist(a: Point2<f64>, b: Point2<f64>) -> f64 {
        (a - b).norm()
    }

    #[test]
    fn a_city_without_positions_is_laid_out_road_by_road() {
        let (spec, roads) = grid(4, false);
        let pos = layout(&spec);
        assert_eq!(pos, layout(&spec), "the same city, the same layout");
        assert!(pos.iter().all(|p| p.x.is_finite() && p.y.is_finite()));
        // No two vertices at one place.
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                assert!(
                    dist(pos[i], pos[j]) > 1e-3,
                    "{} and {} overlap",
                    spec.vertices[i].name,
                    spec.vertices[j].name
                );
            }
        }
        // The force layout keeps roads short: neighbours are closer than
        // intersections in general.
        let ints: Vec<usize> = (0..16).collect();
        let mean_all = {
            let (mut sum, mut k) = (0.0, 0);
            for &i in &ints {
                for &j in &ints {
                    if i < j {
                        sum += dist(pos[i], pos[j]);
                        k += 1;
                    }
                }
            }
            sum / f64::from(k)
        };
        let real: Vec<_> = roads.iter().filter(|r| r.0 != r.1).collect();
        let mean_road =
            real.iter().map(|r| dist(pos[r.0], pos[r.1])).sum::<f64>() / real.len() as f64;
        assert!(mean_road < 0.6 * mean_all, "roads {mean_road}, all pairs {mean_all}");
        // The two lanes of a road on either side of it, near its middle;
        // the lot beyond its lane.
        for &(a, b, l, r) in &real {
            let (pa, pb) = (pos[*a], pos[*b]);
            let side = |p: Point2<f64>| {
                let d = pb - pa;
                let e = p - pa;
                d.x * e.y - d.y * e.x
            };
            assert!(side(pos[*l]) > 0.0 && side(pos[*r]) < 0.0, "lane l left of a->b, r right");
            let mid = Point2::from((pa.coords + pb.coords) / 2.0);
            let len = dist(pa, pb);
            assert!(dist(pos[*l], mid) < 0.25 * len && dist(pos[*r], mid) < 0.25 * len);
            let lot = l + 2;
            assert!(side(pos[lot]) > side(pos[*l]), "the lot beyond its lane");
        }
    }

    /// How many pairs of roads (between distinct intersections) cross.
    fn crossings(pos: &[Point2<f64>], roads: &[(usize, usize, usize, usize)]) -> usize {
        let real: Vec<(usize, usize)> =
            roads.iter().filter(|r| r.0 != r.1).map(|r| (r.0, r.1)).collect();
        let orient = |a: Point2<f64>, b: Point2<f64>, c: Point2<f64>| {
            let (d, e) = (b - a, c - a);
            d.x * e.y - d.y * e.x
        };
        let mut n = 0;
        for (i, &(a, b)) in real.iter().enumerate() {
            for &(c, d) in &real[i + 1..] {
                if [a, b].iter().any(|v| [c, d].contains(v)) {
                    continue;
                }
                let (pa, pb, pc, pd) = (pos[a], pos[b], pos[c], pos[d]);
                if orient(pa, pb, pc) * orient(pa, pb, pd) < 0.0
                    && orient(pc, pd, pa) * orient(pc, pd, pb) < 0.0
                {
                    n += 1;
                }
            }
        }
        n
    }

    #[test]
    fn a_grid_city_without_positions_is_drawn_without_crossings() {
        // A planar city is drawn planar: the layout starts from the graph's
        // shape, so the force layout does not fold it.
        for n in [3, 5, 8] {
            let (spec, roads) = grid(n, false);
            let pos = layout(&spec);
            assert_eq!(crossings(&pos, &roads), 0, "{n} x {n}");
            // Along the axes, as maps draw a grid.
            for r in roads.iter().filter(|r| r.0 != r.1) {
                let d = pos[r.1] - pos[r.0];
                assert!(d.x.abs().min(d.y.abs()) < 0.2 * d.norm(), "{n} x {n}: a road along {d}");
            }
        }
        // Past the force layout's bound, the shape alone.
        let (spec, roads) = grid(21, false);
        let pos = layout(&spec);
        assert_eq!(crossings(&pos, &roads), 0, "21 x 21");
        let mean =
            roads.iter().filter(|r| r.0 != r.1).map(|r| dist(pos[r.0], pos[r.1])).sum::<f64>()
                / roads.iter().filter(|r| r.0 != r.1).count() as f64;
        assert!((mean - 2.0).abs() < 0.5, "a road {mean} m");
    }

    #[test]
    fn two_roads_between_the_same_intersections_are_drawn_apart() {
        let (mut spec, _) = grid(2, true);
        // A second road between I0_0 and I0_1, its lanes the other way round.
        let base = spec.vertices.len() as u16;
        for name in ["Q0l", "Q0r"] {
            spec.vertices.push(VertexSpec {
                name: name.into(),
                kind: Kind::Lane,
                at: None,
                comm: false,
            });
        }
        spec.edges.extend([(1, base), (base, 0), (0, base + 1), (base + 1, 1)]);
        let pos = layout(&spec);
        let lanes: Vec<Point2<f64>> = (0..pos.len())
            .filter(|&v| ["R1l", "R1r", "Q0l", "Q0r"].contains(&spec.vertices[v].name.as_str()))
            .map(|v| pos[v])
            .collect();
        assert_eq!(lanes.len(), 4);
        for i in 0..4 {
            for j in i + 1..4 {
                assert!(dist(lanes[i], lanes[j]) > 0.15, "{lanes:?}");
            }
        }
    }

    #[test]
    fn positions_the_mission_gives_stay_and_the_rest_is_placed_beside_them() {
        let (spec, roads) = grid(3, true);
        let pos = layout(&spec);
        for (v, vs) in spec.vertices.iter().enumerate() {
            if let Some(at) = vs.at {
                assert_eq!((pos[v].x, pos[v].y), (at[0], at[1]));
            }
        }
        // Lanes of a placed road: exactly where the mission's own roads put
        // theirs.
        for &(a, b, l, r) in roads.iter().filter(|r| r.0 != r.1) {
            let (pa, pb) = (spec.vertices[a].at.unwrap(), spec.vertices[b].at.unwrap());
            assert_eq!([pos[l].x, pos[l].y], lane_at(pa, pb, 0));
            assert_eq!([pos[r].x, pos[r].y], lane_at(pb, pa, 0));
            assert_eq!([pos[l + 2].x, pos[l + 2].y], lot_at(pa, pb, 0));
        }
        // The loop's lanes: apart, away from the middle of the city.
        let (_, _, l, r) = roads[0];
        assert!(dist(pos[l], pos[r]) > 1e-3);
        assert!(pos[l].x < 0.0 && pos[r].x < 0.0, "{} {}", pos[l], pos[r]);
    }
}
