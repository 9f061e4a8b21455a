//! Running compiled plans in the simulated city (`sim-hal`) and judging the
//! result against the task.

use sim_hal::{CarSpec, Kind, Outcome, SimReport, VertexSpec, WorldSpec};

use crate::automata::Symbol;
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

/// The judgement of a run, simulated or deployed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Every car finished, no shared request was serviced early, and the
    /// task accepts the team's word.
    Satisfied,
    /// Every car finished, but the word is rejected or a shared request was
    /// serviced before all its owners were there.
    Violated,
    /// The team stopped making progress.
    Deadlock,
    /// The time limit passed.
    Timeout,
    /// The station aborted a deployed run (a car restarted where the plan
    /// cannot be resumed, or refused its re-flash).
    Aborted,
}

impl Verdict {
    /// The verdict's name, as the JSON and every summary spell it.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Satisfied => "satisfied",
            Verdict::Violated => "violated",
            Verdict::Deadlock => "deadlock",
            Verdict::Timeout => "timeout",
            Verdict::Aborted => "aborted",
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The replay page of `report`'s run (`sim --html`, [`sim_hal::replay`]):
/// the run under `title` with its verdict, and the task's state along the
/// team's word.
pub fn replay_page(
    mission: &Mission,
    s: &Synthesis,
    spec: &WorldSpec,
    report: &SimReport,
    title: &str,
) -> String {
    let (verdict, accepted) = judge(report, s);
    let word: Vec<Symbol> =
        report.word.iter().filter_map(|&r| Symbol::new(usize::from(r))).collect();
    let states = s.task_states(&word, &mission.alphabet);
    let notes = notes(mission);
    let judgement = sim_hal::replay::Judgement {
        title,
        verdict: verdict.name(),
        accepted,
        states: &states,
        notes: &notes,
    };
    sim_hal::replay::page(spec, &edges(mission), report, &judgement)
}

/// The verdict of a run and whether the task accepts its word.
pub fn judge(report: &SimReport, s: &Synthesis) -> (Verdict, bool) {
    let word: Vec<Symbol> =
        report.word.iter().filter_map(|&r| Symbol::new(usize::from(r))).collect();
    let accepted = s.accepts(&word);
    let verdict = match report.outcome {
        Outcome::Completed if accepted && report.safety_violations.is_empty() => Verdict::Satisfied,
        Outcome::Completed => Verdict::Violated,
        Outcome::Deadlock => Verdict::Deadlock,
        Outcome::Timeout => Verdict::Timeout,
    };
    (verdict, accepted)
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
