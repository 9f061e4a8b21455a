//! Running compiled plans in the simulated city (`sim-hal`) and judging the
//! result against the task.

use sim_hal::{CarSpec, Kind, Outcome, SimReport, VertexSpec, WorldSpec};

use shared_proto::table::Step;

use crate::automata::Symbol;
use crate::automata::regex::Ast;
use crate::deployment::verdict::{Finding, Referee, Ripe, Rules};
use crate::mission::{Mission, VertexKind};
use crate::synthesis::Synthesis;

/// The simulator's view of a mission and its compiled tables.
pub fn world_spec(mission: &Mission, s: &Synthesis) -> WorldSpec {
    let mut spec = city_spec(mission);
    spec.plan_hash = s.plan_hash;
    for (car, plan) in spec.cars.iter_mut().zip(&s.robots) {
        car.table = plan.table.clone();
    }
    spec
}

/// The simulator's view of a mission without plans: the city, the
/// requests, their owners and where each car starts (no tables, mission
/// hash 0). A car process builds its world from this.
pub fn city_spec(mission: &Mission) -> WorldSpec {
    let mut spec = city_alone_spec(&mission.city);
    for (v, comm) in spec.vertices.iter_mut().zip(&mission.comm) {
        v.comm = *comm;
    }
    WorldSpec {
        requests: mission.alphabet.names().to_vec(),
        owners: mission
            .alphabet
            .symbols()
            .map(|s| mission.distribution.owners(s).to_vec())
            .collect(),
        plan_hash: 0,
        cars: mission
            .robots
            .iter()
            .map(|r| CarSpec { name: r.name.clone(), start: r.start.to_u16(), table: Vec::new() })
            .collect(),
        ..spec
    }
}

/// The simulator's view of a city alone: its vertices and edges, nobody
/// in it (what `city` draws of a mission whose other parts are wrong).
pub fn city_alone_spec(city: &crate::mission::City) -> WorldSpec {
    WorldSpec {
        vertices: city
            .vertices()
            .map(|v| VertexSpec {
                name: city.name(v).to_owned(),
                kind: match city.kind(v) {
                    VertexKind::Intersection => Kind::Intersection,
                    VertexKind::Lane => Kind::Lane,
                    VertexKind::Lot => Kind::Lot,
                    VertexKind::Region => Kind::Region,
                },
                at: city.position(v),
                comm: false,
            })
            .collect(),
        edges: city_edges(city),
        requests: Vec::new(),
        owners: Vec::new(),
        plan_hash: 0,
        cars: Vec::new(),
    }
}

/// The directed edges of the city, for drawing.
pub fn edges(mission: &Mission) -> Vec<(u16, u16)> {
    city_edges(&mission.city)
}

/// The directed edges of `city`.
fn city_edges(city: &crate::mission::City) -> Vec<(u16, u16)> {
    city.vertices()
        .flat_map(|u| city.successors(u).iter().map(move |v| (u.to_u16(), v.to_u16())))
        .collect()
}

pub use crate::deployment::verdict::Verdict;

/// The replay page of `report`'s run (`sim --html`, [`sim_hal::replay`]):
/// the run under `title` with its judgement `j` ([`judge`]).
pub fn replay_page(
    mission: &Mission,
    spec: &WorldSpec,
    report: &SimReport,
    j: &Judgement,
    title: &str,
) -> String {
    let notes = notes(mission);
    let judgement = sim_hal::replay::Judgement {
        title,
        verdict: j.verdict.name(),
        accepted: j.accepted,
        word: &j.word,
        states: &j.states,
        violations: &j.violations,
        notes: &notes,
    };
    sim_hal::replay::page(spec, &edges(mission), report, &judgement)
}

/// The judgement of a simulated run ([`judge`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Judgement {
    /// The verdict.
    pub verdict: Verdict,
    /// Why, in words.
    pub reason: String,
    /// Whether the task accepts the team's word.
    pub accepted: bool,
    /// The team's word: when each letter was served (its service started,
    /// in simulated seconds) and which request; a shared request once per
    /// occurrence, at its first owner's start.
    pub word: Vec<(f64, u16)>,
    /// The task's state after each prefix of the word, the empty one
    /// first, named by what is left of the task, and whether it accepts
    /// there.
    pub states: Vec<(String, bool)>,
    /// The shared services that were unsafe (none in a correct run).
    pub violations: Vec<sim_hal::replay::Violation>,
}

impl Judgement {
    /// The word's letters.
    pub fn symbols(&self) -> Vec<Symbol> {
        self.word.iter().filter_map(|&(_, r)| Symbol::new(usize::from(r))).collect()
    }
}

/// The judgement of `report`'s run of `s`'s tables for `task`, by the
/// verdict machine a deployed run is judged by
/// ([`crate::deployment::verdict`]), from the simulator's event log. An
/// unsafe shared service, or a word that left the task, is a violation
/// however the run ended; else a run that completed is satisfied when the
/// task accepts its word, and one that did not is a deadlock or a timeout.
pub fn judge(mission: &Mission, task: &Ast, s: &Synthesis, report: &SimReport) -> Judgement {
    let steps: Vec<Vec<Step>> = s.robots.iter().map(|p| p.steps.clone()).collect();
    let mut referee = Referee::new(Rules { mission, task, steps: &steps });
    for e in &report.events {
        referee.take(e.car, e.seq, e.at_us, e.kind);
    }
    referee.settle(Ripe::All);
    let finding = referee.finding();
    let (verdict, reason) = match (finding, report.outcome) {
        (Some(f @ (Finding::Unsafe(_) | Finding::LeftTask(_))), _) => {
            (Verdict::Violated, f.text(&referee))
        }
        (Some(f), Outcome::Completed) => (f.verdict(), f.text(&referee)),
        (None, Outcome::Completed) => (Verdict::Violated, "a car did not say it finished".into()),
        (_, Outcome::Deadlock) => (Verdict::Deadlock, "the team stopped making progress".into()),
        (_, Outcome::Timeout) => (Verdict::Timeout, "the time limit passed".into()),
    };
    let word: Vec<(f64, u16)> =
        referee.word().iter().map(|l| (l.at_us as f64 / 1e6, l.request)).collect();
    let states = (0..=referee.judged()).map(|k| referee.state_after(k)).collect();
    let violations = referee
        .violations()
        .iter()
        .map(|v| {
            let l = v.letter();
            sim_hal::replay::Violation {
                t: l.at_us as f64 / 1e6,
                car: l.robot,
                vertex: l.vertex,
                what: v.text(referee.rules()),
            }
        })
        .collect();
    Judgement { verdict, reason, accepted: referee.accepted(), word, states, violations }
}

/// The requests where they occur, with who serves them (the owners, or
/// the capability and how many), and every robot's `avoid` vertices.
pub fn notes(mission: &Mission) -> sim_hal::svg::CityNotes {
    let mut notes = sim_hal::svg::CityNotes::default();
    for (name, first, by) in requests(mission) {
        let who = match by {
            Some((count, can)) => format!("{count} {can}"),
            None => owners(mission, first),
        };
        for &v in mission.locations(first) {
            notes.requests.push((v.index() as u16, format!("{name}: {who}")));
        }
    }
    for (i, r) in mission.robots.iter().enumerate() {
        for (v, &avoid) in r.avoid.iter().enumerate() {
            if avoid {
                notes.avoid.push((i, v as u16));
            }
        }
    }
    notes
}

/// A request of the mission file: its name, its first symbol (a capability
/// request's first team copy), and for a capability request how many
/// robots of which capability serve it.
pub type Request<'a> = (&'a str, crate::automata::Symbol, Option<(usize, &'a str)>);

/// The mission file's requests ([`Request`]).
pub fn requests(mission: &Mission) -> Vec<Request<'_>> {
    let reqs = &mission.requests;
    reqs.names
        .names()
        .iter()
        .enumerate()
        .filter_map(|(d, name)| {
            let first = *reqs.copies[d].first()?;
            let by = reqs.by[d].as_ref().map(|c| (c.count, c.name.as_str()));
            Some((name.as_str(), first, by))
        })
        .collect()
}

/// The robots that own request `sym`, by name.
pub fn owners(mission: &Mission, sym: crate::automata::Symbol) -> String {
    let names: Vec<&str> =
        mission.distribution.owners(sym).iter().map(|&i| mission.robots[i].name.as_str()).collect();
    names.join(", ")
}

#[cfg(test)]
mod tests {
    use shared_proto::deploy::EventKind;
    use shared_proto::table::Action;
    use sim_hal::{Outcome, SimConfig, simulate};

    use super::{Verdict, judge, world_spec};

    /// The paper's case run in the simulator is judged from its event log
    /// by the verdict machine; the same log with C1's part of the first
    /// meeting moved before C2's arrival is a violation naming them, even
    /// in a run that then stopped (the simulator's own rule, and a
    /// deadlock's verdict, once hid it).
    #[test]
    fn a_simulated_run_is_judged_by_its_events() {
        let (mission, task, s) = crate::deployment::verdict::tests::paper_case();
        let mut report = simulate(&world_spec(&mission, &s), &SimConfig::default()).expect("a run");
        let j = judge(&mission, &task.ast, &s, &report);
        assert_eq!(j.verdict, Verdict::Satisfied, "{}", j.reason);
        assert_eq!(j.reason, "every car finished and the task accepts the word");
        assert!(j.violations.is_empty());
        assert_eq!(j.states.len(), j.word.len() + 1);
        assert_eq!(j.states.last().map(|s| s.1), Some(true));
        // C2's arrival at its H1 meeting, and C1's start of H1 just before.
        let meets = |car: usize, step: u16| {
            matches!(s.robots[car].steps[usize::from(step)].action, Action::WaitAndLeave { .. })
        };
        let c2_there = report
            .events
            .iter()
            .find(|e| {
                e.car == 1 && matches!(e.kind, EventKind::Reached { step, .. } if meets(1, step))
            })
            .map(|e| e.at_us)
            .expect("C2 meets");
        let h1 = mission.alphabet.lookup("H1").expect("H1").index() as u16;
        for e in report.events.iter_mut().filter(|e| e.car == 0) {
            if e.kind == (EventKind::ServiceStart { request: h1, occurrence: Some(0) }) {
                e.at_us = c2_there - 1;
            }
        }
        report.outcome = Outcome::Deadlock;
        let j = judge(&mission, &task.ast, &s, &report);
        assert_eq!(j.verdict, Verdict::Violated);
        assert!(
            j.reason.starts_with("C1 serviced H1 (occurrence 1) before C2 was there"),
            "{}",
            j.reason
        );
        assert_eq!(j.violations.len(), 1);
        assert_eq!(j.violations[0].car, 0);
        assert_eq!(
            mission.city.name(
                mission.city.vertices().nth(usize::from(j.violations[0].vertex)).expect("a vertex")
            ),
            "P4"
        );
    }
}
