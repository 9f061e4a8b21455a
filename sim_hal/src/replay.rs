//! The replay of a run: one self-contained HTML page (inline style and
//! script, nothing fetched, works from `file://`) with the city to scale,
//! each car moving along its simulated timeline, the services and meetings
//! where and when they happen, the lights, the team's word and the task's
//! state, each car's step and the radio's counts, and the run's faults on
//! the map and on a timeline, with play, pause, speed and a time slider.
//!
//! The page is the map of [`crate::svg`] (without its panel) and the run as
//! JSON in a `<script type="application/json" id="run">` element; the
//! script (`replay.js`) draws the cars and the panel from it at each frame.
//! The run's format is documented in `docs/cli.md` ("The replay page").

use serde_json::{Value, json};
use shared_proto::table::{Action, Interrupts, StrategyTable};

use crate::spec::{Kind, WorldSpec};
use crate::svg::{COLORS, CityNotes, escape};
use crate::world::{Outcome, SimReport};

/// What the page says of the run that the simulator does not know: the
/// station's judgement and the task.
#[derive(Clone, Debug, PartialEq)]
pub struct Judgement<'a> {
    /// The page's title.
    pub title: &'a str,
    /// The verdict's name (`satisfied`, `violated`, ...).
    pub verdict: &'a str,
    /// Whether the task accepts the team's word.
    pub accepted: bool,
    /// The team's word: when each letter was served (simulated seconds)
    /// and which request.
    pub word: &'a [(f64, u16)],
    /// The task's state after each prefix of the word, the empty one
    /// first, and whether it accepts there.
    pub states: &'a [(String, bool)],
    /// The shared services that were unsafe.
    pub violations: &'a [Violation],
    /// The requests where they occur and the `avoid` sets, drawn on the
    /// map as on the city's picture.
    pub notes: &'a CityNotes,
}

/// A service of a shared request that was unsafe, as the page marks it.
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// Simulated seconds.
    pub t: f64,
    /// The car that started the service.
    pub car: usize,
    /// Where.
    pub vertex: u16,
    /// What happened, in words.
    pub what: String,
}

/// The replay page of `report`'s run in `spec`'s city (directed edges
/// `edges`).
pub fn page(spec: &WorldSpec, edges: &[(u16, u16)], report: &SimReport, j: &Judgement) -> String {
    page_of(spec, edges, report, j, false)
}

/// The live page of a deployed run in `spec`'s city: the same page with no
/// run yet, whose script reads the run's events as they happen from
/// `events`, beside the page (server-sent events, see `docs/cli.md`, "The
/// live view"). `j.states` holds the task's initial state.
pub fn live_page(spec: &WorldSpec, edges: &[(u16, u16)], j: &Judgement) -> String {
    use crate::world::{CarReport, Lights, Outcome};
    let report = SimReport {
        outcome: Outcome::Completed,
        events: Vec::new(),
        makespan: 0.0,
        cars: spec
            .cars
            .iter()
            .map(|c| CarReport {
                name: c.name.clone(),
                vertices: Vec::new(),
                services: Vec::new(),
                done_at: None,
                faults: Vec::new(),
                speed: 0.0,
                track: Vec::new(),
            })
            .collect(),
        messages: crate::radio::MessageStats::default(),
        bad_frames: 0,
        positions: crate::layout::layout(spec).iter().map(|p| [p.x, p.y]).collect(),
        radio: Vec::new(),
        lights: Lights::default(),
        losses: Vec::new(),
        qemu: None,
    };
    page_of(spec, edges, &report, j, true)
}

fn page_of(
    spec: &WorldSpec,
    edges: &[(u16, u16)],
    report: &SimReport,
    j: &Judgement,
    live: bool,
) -> String {
    let marks = crate::svg::markers(spec, report);
    let (svg, px, (w, h)) = crate::svg::replay_map(spec, edges, report, &marks, j.notes, j.title);
    // The script draws the cars, lights and faults on a layer of their own
    // over the map, so that a frame repaints them and not the map.
    let svg = format!(
        "{svg}<svg id=\"live\" class=\"overlay\" viewBox=\"0 0 {w:.0} {h:.0}\" font-family=\"sans-serif\" font-size=\"11\"></svg>\n"
    );
    let mut data = run_json(spec, report, j, &marks, &px);
    data["live"] = live.into();
    let data = data.to_string();
    // The JSON sits in a script element: no `<` may close it early.
    let data = data.replace('<', "\\u003c");
    TEMPLATE
        .replace("{{title}}", &escape(j.title))
        .replace("{{style}}", STYLE)
        .replace("{{svg}}", &svg)
        .replace("{{script}}", SCRIPT)
        .replace("{{run}}", &data)
}

/// The page's skeleton: `{{title}}`, `{{style}}`, `{{svg}}`, `{{run}}` and
/// `{{script}}` are filled in by [`page`].
const TEMPLATE: &str = include_str!("replay.html");
/// The page's style.
const STYLE: &str = include_str!("replay.css");
/// The page's script.
const SCRIPT: &str = include_str!("replay.js");

/// The run as the page's script reads it.
fn run_json(
    spec: &WorldSpec,
    report: &SimReport,
    j: &Judgement,
    marks: &[crate::svg::Marker],
    px: &[(f64, f64)],
) -> Value {
    let vname = |v: u16| spec.vertices.get(usize::from(v)).map_or("?", |v| v.name.as_str());
    let rname = |r: u16| spec.requests.get(usize::from(r)).map_or("?", String::as_str);
    let names: Vec<&str> = report.cars.iter().map(|c| c.name.as_str()).collect();
    let vertices: Vec<Value> = spec
        .vertices
        .iter()
        .zip(px)
        .map(|(v, &(x, y))| {
            json!({
                "name": v.name,
                "kind": match v.kind {
                    Kind::Intersection => "intersection",
                    Kind::Lane => "lane",
                    Kind::Lot => "lot",
                    Kind::Region => "region",
                },
                "x": round(x),
                "y": round(y),
            })
        })
        .collect();
    let cars: Vec<Value> = report
        .cars
        .iter()
        .zip(&spec.cars)
        .enumerate()
        .map(|(k, (c, s))| {
            // `[t, at, to (-1: none), fraction, driving (0/1), phase, step
            // (-1: none), interrupts seen]`.
            let track: Vec<Value> = c
                .track
                .iter()
                .map(|m| {
                    json!([
                        round(m.t),
                        m.at,
                        m.to.map_or(-1, i32::from),
                        round(m.fraction),
                        u8::from(m.driving),
                        m.phase,
                        m.step.map_or(-1, i32::from),
                        m.seen
                    ])
                })
                .collect();
            let services: Vec<Value> = c
                .services
                .iter()
                .map(|x| {
                    json!({
                        "request": rname(x.request),
                        "vertex": vname(x.vertex),
                        "t": round(x.t_start),
                        "end": if x.t_end.is_nan() { None } else { Some(round(x.t_end)) },
                        "waiting_since": x.waiting_since.map(round),
                    })
                })
                .collect();
            json!({
                "name": c.name,
                "color": COLORS[k % COLORS.len()],
                "start": s.start,
                "speed": round(c.speed),
                "done_at": c.done_at.map(round),
                "steps": steps(spec, &s.table, &names),
                "track": track,
                "services": services,
            })
        })
        .collect();
    let states = |k: usize| j.states.get(k).cloned().unwrap_or_else(|| ("?".into(), false));
    let word: Vec<Value> = j
        .word
        .iter()
        .enumerate()
        .map(|(k, &(t, r))| {
            let (state, accepting) = states(k + 1);
            json!({"t": round(t), "request": rname(r), "state": state, "accepting": accepting})
        })
        .collect();
    let (state0, accepting0) = states(0);
    let marks: Vec<Value> = marks
        .iter()
        .enumerate()
        .map(|(n, m)| {
            json!({
                "n": n + 1,
                "t": round(m.t),
                "end": if m.end.is_nan() { None } else { Some(round(m.end)) },
                "request": m.request,
                "vertex": vname(m.vertex),
                "meeting": m.meeting,
                "cars": m.cars.iter().map(|&(k, _)| names.get(k).copied().unwrap_or("?")).collect::<Vec<_>>(),
                "waits": m.waits(&names),
            })
        })
        .collect();
    json!({
        "title": j.title,
        "verdict": j.verdict,
        "accepted": j.accepted,
        "outcome": match report.outcome {
            Outcome::Completed => "completed",
            Outcome::Deadlock => "deadlock",
            Outcome::Timeout => "timeout",
        },
        "makespan": round(report.makespan),
        "vertices": vertices,
        "cars": cars,
        "word": word,
        "initial": {"state": state0, "accepting": accepting0},
        "marks": marks,
        "faults": faults(spec, report, j),
        "radio": report.radio.iter().map(|&(t, s)| json!([
            round(t), s.sent, s.delivered, s.lost, s.duplicated, s.out_of_range
        ])).collect::<Vec<_>>(),
        "refused": report.bad_frames,
        "losses": losses(report).iter().map(|&(t, v, n)| json!([round(t), vname(v), n]))
            .collect::<Vec<_>>(),
        "lights": {
            "cycle_ms": report.lights.cycle_ms,
            "phase_ms": report.lights.phase_ms,
        },
        "interrupts": Interrupts::ALL.names().collect::<Vec<_>>(),
    })
}

/// A car's strategy table, step by step: where it goes, by which primitive,
/// until which interrupts, and what it does there.
fn steps(spec: &WorldSpec, table: &[u8], names: &[&str]) -> Vec<Value> {
    let vname = |v: u16| spec.vertices.get(usize::from(v)).map_or("?", |v| v.name.as_str());
    let rname = |r: u16| spec.requests.get(usize::from(r)).map_or("?", String::as_str);
    let Ok(table) = StrategyTable::from_bytes(table) else {
        return Vec::new();
    };
    table
        .steps()
        .map(|s| {
            let action = match s.action {
                Action::None => String::new(),
                Action::Serve { request } => format!("serve {}", rname(request)),
                Action::WaitAndLeave { request, occurrence, peers } => {
                    let peers: Vec<&str> =
                        peers.iter().map(|p| names.get(p).copied().unwrap_or("?")).collect();
                    format!(
                        "wait-and-leave {} #{} with {}",
                        rname(request),
                        occurrence + 1,
                        peers.join(", ")
                    )
                }
            };
            json!({
                "vertex": vname(s.vertex),
                "primitive": s.primitive.name(),
                "until": s.until.to_string(),
                "action": action,
            })
        })
        .collect()
}

/// What went wrong, where and when: the firmware's faults, the safety
/// violations, and a deadlock or time-out at the end of the run (at each
/// car that was not done).
fn faults(spec: &WorldSpec, report: &SimReport, j: &Judgement) -> Vec<Value> {
    let vname = |v: u16| spec.vertices.get(usize::from(v)).map_or("?", |v| v.name.as_str());
    let mut out = Vec::new();
    for c in &report.cars {
        for (t, f) in &c.faults {
            let (what, vertex) = match f {
                robot_fw::Fault::StepTimeout { step, vertex } => {
                    (format!("step {step} to {} timed out", vname(*vertex)), Some(*vertex))
                }
                #[allow(unreachable_patterns)]
                other => (format!("{other:?}"), None),
            };
            out.push(json!({
                "t": round(*t), "kind": "fault", "car": c.name,
                "vertex": vertex.map(vname), "what": what,
            }));
        }
    }
    for v in j.violations {
        out.push(json!({
            "t": round(v.t), "kind": "violation",
            "car": report.cars.get(v.car).map_or("?", |c| c.name.as_str()),
            "vertex": vname(v.vertex), "what": v.what,
        }));
    }
    let stuck = match report.outcome {
        Outcome::Completed => None,
        Outcome::Deadlock => Some("deadlock"),
        Outcome::Timeout => Some("timeout"),
    };
    if let Some(kind) = stuck {
        for c in report.cars.iter().filter(|c| c.done_at.is_none()) {
            let at = c.track.last().map(|m| m.at);
            out.push(json!({
                "t": round(report.makespan), "kind": kind, "car": c.name,
                "vertex": at.map(vname),
                "what": format!("{} was not done when the run ended ({kind})", c.name),
            }));
        }
    }
    out.sort_by(|a, b| a["t"].as_f64().unwrap_or(0.0).total_cmp(&b["t"].as_f64().unwrap_or(0.0)));
    out
}

/// The radio's losses, a second at a time: `(t, vertex, copies lost)`,
/// the copies lost at `vertex` from `t` on for up to a second (a meeting
/// broadcasts every 200 ms; a page needs no more detail).
fn losses(report: &SimReport) -> Vec<(f64, u16, u64)> {
    let mut out: Vec<(f64, u16, u64)> = Vec::new();
    for &(t, v, n) in &report.losses {
        match out.iter_mut().rev().find(|x| x.1 == v) {
            Some(x) if t < x.0 + 1.0 => x.2 += n,
            _ => out.push((t, v, n)),
        }
    }
    out
}

/// `x` to the millisecond (or the tenth of a pixel): a smaller page.
fn round(x: f64) -> f64 {
    (x * 1000.0).round() / 1000.0
}
