//! The live view of a deployed run, sans-IO: the replay page of the
//! mission (`sim_hal::replay`) in its live mode, and the events that feed
//! it, read off the judge ([`Judge::seen`](super::Judge::seen)) and the
//! station's own acts (a re-flash, the end). `crate::web` serves both over
//! HTTP (the page, and the events as server-sent events); the tests drive
//! this with no network.
//!
//! Each event is one JSON object with a `kind` and `t`, the station's
//! seconds since the judge started (see `docs/cli.md`, "The live view"):
//! `reached`, `started`, `service_start`, `service_end`, `timeout`,
//! `done`, `gave_up`, `aborted` (a car's events, with `car`), `light`,
//! `down` and `up` (a car's liveliness token gone and back), `reflash`
//! (with the resume point), `word` (a letter of the team's word with the
//! task's state after it), `clock` (time passes) and `end` (the verdict).

use std::collections::BTreeMap;

use serde_json::{Value, json};
use shared_proto::deploy::{EventKind, Resume};

use super::verdict::TaskTrack;
use super::{Deployment, MonitorReport, Seen};

/// What the page was last told.
#[derive(Debug)]
pub struct LiveView {
    /// The view's time 0, Unix µs (the first run's start: a replan's runs
    /// go on from it).
    t0_us: u64,
    events: usize,
    lights: BTreeMap<u16, bool>,
    /// Each car: how many of its down periods' starts and ends were told.
    down: Vec<(usize, usize)>,
    word: usize,
    /// The task at the start of the run (the page's first state).
    start: (String, bool),
    /// Each car's last vertex.
    at: Vec<u16>,
}

impl LiveView {
    /// A view of deployment `d`'s run from `t0_us` (Unix µs), nothing told
    /// yet.
    pub fn new(d: &Deployment, t0_us: u64) -> LiveView {
        LiveView {
            t0_us,
            events: 0,
            lights: BTreeMap::new(),
            down: vec![(0, 0); d.mission.robots.len()],
            word: 0,
            start: TaskTrack::new(&d.task).state_after(0, &d.mission.alphabet),
            at: d.mission.robots.iter().map(|r| r.start.to_u16()).collect(),
        }
    }

    /// The next run of a replan (its residual task, its judge's events
    /// from the first): the view goes on from where it is.
    pub fn next_run(&mut self) {
        (self.events, self.word) = (0, 0);
    }

    /// The page: the mission's city and team, no run yet, in live mode
    /// (its script reads the events from `events` beside it).
    pub fn page(&self, d: &Deployment, title: &str) -> String {
        let mut spec = crate::simulation::city_spec(&d.mission);
        for (car, table) in spec.cars.iter_mut().zip(&d.tables) {
            car.table = table.clone();
        }
        let notes = crate::simulation::notes(&d.mission);
        let states = [self.start.clone()];
        let j = sim_hal::replay::Judgement {
            title,
            verdict: "",
            accepted: false,
            word: &[],
            states: &states,
            violations: &[],
            notes: &notes,
        };
        sim_hal::replay::live_page(&spec, &spec.edges, &j)
    }

    fn secs(&self, at_us: u64) -> f64 {
        secs(self.t0_us, at_us)
    }

    /// What the judge saw since the last call, at `now_us`, as the page's
    /// events (a `clock` event last).
    pub fn update(&mut self, d: &Deployment, seen: &Seen<'_>, now_us: u64) -> Vec<Value> {
        let car = |i: usize| d.name(i).to_owned();
        let mut out = Vec::new();
        let referee = seen.referee;
        for &(i, at_us, kind) in referee.events().iter().skip(self.events) {
            let t = self.secs(at_us);
            let name = car(i);
            let e = match kind {
                EventKind::Started { step } => {
                    json!({"kind": "started", "car": name, "t": t, "step": step})
                }
                EventKind::Reached { step, vertex } => {
                    if let Some(a) = self.at.get_mut(i) {
                        *a = vertex;
                    }
                    json!({"kind": "reached", "car": name, "t": t, "step": step,
                           "vertex": d.vertex_name(vertex)})
                }
                EventKind::ServiceStart { request, occurrence } => {
                    let at = self.at.get(i).copied().unwrap_or(0);
                    json!({"kind": "service_start", "car": name, "t": t,
                           "request": d.request_name(request), "occurrence": occurrence,
                           "vertex": d.vertex_name(at)})
                }
                EventKind::ServiceEnd { request } => {
                    json!({"kind": "service_end", "car": name, "t": t,
                           "request": d.request_name(request)})
                }
                EventKind::StepTimeout { step, vertex } => {
                    json!({"kind": "timeout", "car": name, "t": t, "step": step,
                           "vertex": d.vertex_name(vertex)})
                }
                EventKind::Done => json!({"kind": "done", "car": name, "t": t}),
                EventKind::Aborted => json!({"kind": "aborted", "car": name, "t": t}),
                EventKind::GaveUp { step } => {
                    json!({"kind": "gave_up", "car": name, "t": t, "step": step})
                }
            };
            out.push(e);
        }
        self.events = referee.events().len();
        let now = self.secs(now_us);
        for &(v, ew) in &seen.lights {
            if self.lights.insert(v, ew) != Some(ew) {
                out.push(json!({"kind": "light", "t": now, "vertex": d.vertex_name(v),
                                "east_west": ew}));
            }
        }
        let t0 = self.t0_us;
        for (i, periods) in referee.down().iter().enumerate() {
            let vertex = d.vertex_name(self.at.get(i).copied().unwrap_or(0));
            let Some((downs, ups)) = self.down.get_mut(i) else { continue };
            // Every period's start and end once, the end once it came.
            for (k, &(from, to)) in periods.iter().enumerate().skip(*ups) {
                if k >= *downs {
                    out.push(json!({"kind": "down", "car": car(i), "t": secs(t0, from),
                                    "vertex": vertex}));
                    *downs = k + 1;
                }
                if to != u64::MAX {
                    out.push(json!({"kind": "up", "car": car(i), "t": secs(t0, to),
                                    "vertex": vertex}));
                    *ups = k + 1;
                }
            }
        }
        // The letters whose task state the judge followed, each with it.
        let judged = referee.judged();
        for (k, l) in referee.word().iter().enumerate().take(judged).skip(self.word) {
            let (state, accepting) = referee.state_after(k + 1);
            out.push(json!({"kind": "word", "t": self.secs(l.at_us),
                            "request": d.request_name(l.request),
                            "state": state, "accepting": accepting}));
        }
        self.word = self.word.max(judged);
        out.push(json!({"kind": "clock", "t": now}));
        out
    }

    /// The station re-flashes robot `robot` at `now_us` to resume at
    /// `resume`.
    pub fn reflash(&self, d: &Deployment, robot: usize, resume: &Resume, now_us: u64) -> Value {
        json!({"kind": "reflash", "car": d.name(robot), "t": self.secs(now_us),
               "step": resume.step, "vertex": d.vertex_name(resume.vertex),
               "arrived": resume.arrived})
    }

    /// The run ended at `now_us` with `report`.
    pub fn end(&self, report: &MonitorReport, now_us: u64) -> Value {
        json!({"kind": "end", "t": self.secs(now_us), "verdict": report.verdict.name(),
               "accepted": report.accepted, "reason": report.reason, "word": report.word})
    }
}

/// Seconds from `t0_us` to `at_us` (Unix µs), to the millisecond.
fn secs(t0_us: u64, at_us: u64) -> f64 {
    let t = at_us.saturating_sub(t0_us) as f64 / 1e6;
    (t * 1000.0).round() / 1000.0
}
