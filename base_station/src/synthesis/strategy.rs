//! From MS plans to control-and-communication strategies (paper, Sec. 3 and
//! 5): per vertex of the motion plan, the motion primitive that enters it,
//! the interrupts that end the primitive, and the action there.
//!
//! Primitives follow the RULE city: on a lane the car follows the road until
//! it is at the intersection and the light is green; at an intersection it
//! turns into the next lane (left, right, straight or back, from the angle
//! between the lanes' positions) until it is on the road; it enters a lot
//! until it is in front of it and parked, and leaves it until it is back on
//! the road. Edges between other kinds of vertices (general partitions) use
//! `move_to` until `arrived`. Without positions, a turn is `go_straight`.

use shared_proto::table::{Action, Interrupts, PeerSet, Primitive, Step};

use super::motion::MsEntry;
use crate::automata::{Distribution, Symbol};
use crate::mission::{Mission, Vertex, VertexKind};

/// The CRC-64 (XZ) of the mission and task texts: the plan hash that ties
/// every table of one compilation together.
pub fn plan_hash(mission_src: &str, task_src: &str) -> u64 {
    const CRC64: crc::Crc<u64> = crc::Crc::<u64>::new(&crc::CRC_64_XZ);
    let mut d = CRC64.digest();
    d.update(mission_src.as_bytes());
    d.update(&[0]);
    d.update(task_src.as_bytes());
    d.finalize()
}

/// The CRC-64 (XZ) of the mission file's text: what a car process and the
/// station compare before any table changes hands (the deployment
/// messages carry it, `shared_proto::deploy`).
pub fn mission_file_hash(mission_src: &str) -> u64 {
    const CRC64: crc::Crc<u64> = crc::Crc::<u64>::new(&crc::CRC_64_XZ);
    CRC64.checksum(mission_src.as_bytes())
}

fn turn(mission: &Mission, before: Option<Vertex>, at: Vertex, next: Vertex) -> Primitive {
    let city = &mission.city;
    let (Some(b), Some(a), Some(n)) =
        (before.and_then(|b| city.position(b)), city.position(at), city.position(next))
    else {
        return Primitive::GoStraight;
    };
    let din = [a[0] - b[0], a[1] - b[1]];
    let dout = [n[0] - a[0], n[1] - a[1]];
    let cross = din[0] * dout[1] - din[1] * dout[0];
    let dot = din[0] * dout[0] + din[1] * dout[1];
    let angle = cross.atan2(dot).to_degrees();
    if angle.abs() <= 45.0 {
        Primitive::GoStraight
    } else if angle.abs() >= 135.0 {
        Primitive::UTurn
    } else if angle > 0.0 {
        Primitive::TurnLeft
    } else {
        Primitive::TurnRight
    }
}

/// The primitive and interrupts that take a car from `prev` into `cur`
/// (`before` is the vertex before `prev`, for turns).
pub fn motion(
    mission: &Mission,
    before: Option<Vertex>,
    prev: Vertex,
    cur: Vertex,
) -> (Primitive, Interrupts) {
    use VertexKind::{Intersection, Lane, Lot};
    if prev == cur {
        return (Primitive::Hold, Interrupts::NONE);
    }
    let city = &mission.city;
    match (city.kind(prev), city.kind(cur)) {
        (Lane, Intersection) => {
            (Primitive::FollowRoad, Interrupts::AT_INTERSECTION.and(Interrupts::GREEN_LIGHT))
        }
        (Intersection, Lane) => (turn(mission, before, prev, cur), Interrupts::ON_ROAD),
        (Lane, Lot) => (Primitive::EnterLot, Interrupts::AT_LOT.and(Interrupts::PARKED)),
        (Lot, Lane) => (Primitive::LeaveLot, Interrupts::ON_ROAD),
        (Lane, Lane) => (Primitive::FollowRoad, Interrupts::ON_ROAD),
        _ => (Primitive::MoveTo, Interrupts::ARRIVED),
    }
}

/// The steps of robot `robot`'s strategy for its MS plan. `occurrence[j]`
/// is the occurrence number, in the team's word, of the plan's j-th service.
pub fn steps(
    mission: &Mission,
    dist: &Distribution,
    robot: usize,
    plan: &[MsEntry],
    occurrence: &[u16],
) -> Vec<Step> {
    let mut out: Vec<Step> = Vec::new();
    let mut visited: Vec<Vertex> = Vec::new();
    let mut served = 0;
    for entry in plan {
        match *entry {
            MsEntry::Visit(v) => {
                let n = visited.len();
                let (primitive, until) = match n {
                    0 => (Primitive::Hold, Interrupts::NONE),
                    _ => motion(mission, n.checked_sub(2).map(|i| visited[i]), visited[n - 1], v),
                };
                visited.push(v);
                out.push(Step { vertex: v.to_u16(), primitive, until, action: Action::None });
            }
            MsEntry::Serve(sym) => {
                let action = action(dist, robot, sym, occurrence.get(served).copied().unwrap_or(0));
                served += 1;
                if let Some(last) = out.last_mut() {
                    last.action = action;
                }
            }
        }
    }
    out
}

fn action(dist: &Distribution, robot: usize, sym: Symbol, occurrence: u16) -> Action {
    let request = u16::try_from(sym.index()).expect("alphabets fit u16");
    if dist.is_shared(sym) {
        let peers = dist
            .owners(sym)
            .iter()
            .filter(|&&i| i != robot)
            .fold(PeerSet::default(), |p, &i| p.with(i));
        Action::WaitAndLeave { request, occurrence, peers }
    } else {
        Action::Serve { request }
    }
}

/// A step as text, with the mission's names.
pub fn describe(mission: &Mission, step: &Step) -> String {
    let vertex = usize::from(step.vertex);
    let vname = mission
        .city
        .vertices()
        .nth(vertex)
        .map_or_else(|| format!("#{vertex}"), |v| mission.city.name(v).to_owned());
    let name = |r: u16| {
        crate::automata::Symbol::new(usize::from(r))
            .filter(|s| s.index() < mission.alphabet.len())
            .map_or_else(|| format!("#{r}"), |s| mission.alphabet.name(s).to_owned())
    };
    let action = match step.action {
        Action::None => String::new(),
        Action::Serve { request } => format!(", serve {}", name(request)),
        Action::WaitAndLeave { request, occurrence, peers } => {
            let peers: Vec<&str> = peers
                .iter()
                .filter_map(|i| mission.robots.get(i).map(|r| r.name.as_str()))
                .collect();
            format!(
                ", wait-and-leave {} (occurrence {}) with {}",
                name(request),
                occurrence + 1,
                peers.join(", ")
            )
        }
    };
    format!("{vname}: {} until {}{action}", step.primitive, step.until)
}
