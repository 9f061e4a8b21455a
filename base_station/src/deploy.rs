//! Deployment over zenoh from the base station: flash each car process its
//! table, start the team, publish the traffic lights, watch the team's
//! progress and its service word, re-flash a car that restarted, and give
//! the verdict. The key expressions and payloads are in `sim_hal::net` and
//! `shared_proto::deploy`; the conversation is in `docs/deployment.md`.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::Path;
use std::time::{Duration, Instant};

use shared_proto::deploy::{
    Body, CarStatus, Control, Envelope, EventKind, FlashReply, Light, Phase, Refusal, Resume,
};
use shared_proto::table::{Action, Step, StrategyTable};
use sim_hal::net::{Keys, NetError, now_us};
use zenoh::Wait;
use zenoh::query::ConsolidationMode;
use zenoh::sample::SampleKind;

use crate::automata::Symbol;
use crate::automata::regex::Ast;
use crate::diagnostic::{InputError, read_text};
use crate::mission::{Mission, VertexKind};
use crate::synthesis::strategy::{mission_file_hash, plan_hash};
use crate::task::Task;

/// A compiled mission, ready to be flashed: the tables and what the
/// station needs to watch them run.
#[derive(Debug)]
pub struct Deployment {
    /// The mission.
    pub mission: Mission,
    /// The task's expression, to judge the team's word as it grows, by
    /// derivatives: a task synthesized on demand may have no DFA small
    /// enough to build.
    pub task: Ast,
    /// Each robot's table, in robot order.
    pub tables: Vec<Vec<u8>>,
    /// Each robot's steps, decoded.
    pub steps: Vec<Vec<Step>>,
    /// The plan's identity (the tables' plan hash: mission and task).
    pub plan: u64,
    /// The hash of the mission file.
    pub mission_file: u64,
    /// The mission's keys.
    pub keys: Keys,
}

impl Deployment {
    /// Loads the tables `compile` wrote into `outdir` for the mission and
    /// task, and checks each as its car will.
    ///
    /// # Errors
    /// Unreadable or refused tables, a bad mission or task, a mission name
    /// that cannot be a key expression.
    pub fn load(outdir: &Path, mission_path: &Path, task_path: &Path) -> Result<Self, InputError> {
        let mission = Mission::load(mission_path)?;
        let task_src = read_text(task_path)?;
        let task = Task::parse(task_path, task_src, &mission.alphabet)?;
        let mut tables = Vec::new();
        for r in &mission.robots {
            let path = outdir.join(format!("{}.strat", r.name));
            let bytes = crate::diagnostic::read_capped(&path)?;
            tables.push(bytes);
        }
        Self::new(mission, &task, tables, outdir)
    }

    /// A deployment of tables already in memory (`deploy` after `compile`).
    ///
    /// # Errors
    /// As for [`Deployment::load`]; `origin` names where the tables are.
    pub fn new(
        mission: Mission,
        task: &Task,
        tables: Vec<Vec<u8>>,
        origin: &Path,
    ) -> Result<Self, InputError> {
        let plan = plan_hash(&mission.source, &task.source);
        let mut steps = Vec::new();
        for (i, (r, bytes)) in mission.robots.iter().zip(&tables).enumerate() {
            let path = origin.join(format!("{}.strat", r.name));
            let t = StrategyTable::from_bytes(bytes)
                .and_then(|t| t.check_owner(plan, i as u8).map(|()| t))
                .map_err(|e| {
                    InputError::file(&path, format!("refused for robot {}: {e}", r.name))
                })?;
            steps.push(t.steps().collect());
        }
        let keys =
            Keys::new(&mission.name).map_err(|e| InputError::file(&mission.path, e.to_string()))?;
        for r in &mission.robots {
            sim_hal::net::check_chunk("robot name", &r.name)
                .map_err(|e| InputError::file(&mission.path, e.to_string()))?;
        }
        Ok(Deployment {
            mission_file: mission_file_hash(&mission.source),
            mission,
            task: task.ast.clone(),
            tables,
            steps,
            plan,
            keys,
        })
    }

    fn envelope<'a>(&self, body: Body<'a>) -> Vec<u8> {
        Envelope { mission: self.mission_file, body }.to_vec()
    }

    fn name(&self, robot: usize) -> &str {
        self.mission.robots.get(robot).map_or("?", |r| r.name.as_str())
    }

    fn vertex_name(&self, v: u16) -> &str {
        self.mission.city.vertices().nth(usize::from(v)).map_or("?", |v| self.mission.city.name(v))
    }

    fn request_name(&self, r: u16) -> &str {
        self.mission.alphabet.names().get(usize::from(r)).map_or("?", String::as_str)
    }
}

/// What one car said to its flash.
#[derive(Clone, Debug, PartialEq)]
pub enum FlashOutcome {
    /// It took the table.
    Accepted {
        /// Steps in the table.
        steps: u16,
        /// From the query to the answer.
        elapsed: Duration,
    },
    /// It refused it.
    Refused(String),
    /// No car process of that name is on the network.
    Missing,
    /// It did not answer in time.
    Timeout,
    /// At least this many car processes run as this robot: they answered,
    /// or the car refused because it sees another of its name. The team is
    /// not started.
    Duplicate(usize),
}

/// Waits until every car's liveliness token is on the network, or `wait`
/// passes; returns the cars still missing.
///
/// # Errors
/// A zenoh failure.
pub fn await_cars(
    d: &Deployment,
    session: &zenoh::Session,
    wait: Duration,
) -> Result<Vec<usize>, NetError> {
    let sub = session
        .liveliness()
        .declare_subscriber(d.keys.every_car("alive"))
        .history(true)
        .wait()
        .map_err(|e| NetError(format!("liveliness subscriber: {e}")))?;
    let mut alive = vec![false; d.mission.robots.len()];
    let until = Instant::now() + wait;
    while alive.iter().any(|a| !a) {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        if let Ok(Some(s)) = sub.recv_timeout(left.min(Duration::from_millis(50))) {
            if let Some(i) = d.keys.car_of(s.key_expr().as_str()).and_then(|n| d.mission.robot(n)) {
                alive[i] = s.kind() == SampleKind::Put;
            }
        }
    }
    Ok((0..alive.len()).filter(|&i| !alive[i]).collect())
}

/// Flashes robot `robot`'s table, with a resume point for a car that
/// restarted mid-run.
///
/// # Errors
/// A zenoh failure.
pub fn flash_one(
    d: &Deployment,
    session: &zenoh::Session,
    robot: usize,
    resume: Option<Resume>,
    timeout: Duration,
) -> Result<FlashOutcome, NetError> {
    let payload = d.envelope(Body::Flash { robot: robot as u8, resume, table: &d.tables[robot] });
    let t0 = Instant::now();
    // Every answer, not the latest one: two car processes of one name
    // answer on one key, and must not pass for one car.
    let querier = session
        .declare_querier(d.keys.table(d.name(robot)))
        .consolidation(ConsolidationMode::None)
        .timeout(timeout)
        .wait()
        .map_err(|e| NetError(format!("flash querier: {e}")))?;
    // A car's queryable reaches the station a moment after its liveliness
    // token: wait until the query has somewhere to go.
    while !querier.matching_status().wait().is_ok_and(|m| m.matching()) {
        if t0.elapsed() >= timeout {
            return Ok(FlashOutcome::Timeout);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let replies =
        querier.get().payload(payload).wait().map_err(|e| NetError(format!("flash query: {e}")))?;
    let mut outcome = None;
    let mut answers = 0;
    while let Ok(reply) = replies.recv() {
        let Ok(sample) = reply.result() else { continue };
        answers += 1;
        let bytes = sample.payload().to_bytes();
        if outcome.is_some() {
            continue;
        }
        outcome = Some(match Envelope::decode(&bytes, d.mission_file) {
            Ok(Envelope {
                body: Body::FlashReply(FlashReply::Accepted { plan, steps }), ..
            }) if plan == d.plan => FlashOutcome::Accepted { steps, elapsed: t0.elapsed() },
            Ok(Envelope { body: Body::FlashReply(FlashReply::Accepted { plan, .. }), .. }) => {
                FlashOutcome::Refused(format!("it loaded another plan ({plan:016x})"))
            }
            // It sees another car of its name: two at least.
            Ok(Envelope {
                body: Body::FlashReply(FlashReply::Refused(Refusal::DuplicateName)),
                ..
            }) => FlashOutcome::Duplicate(2),
            Ok(Envelope { body: Body::FlashReply(FlashReply::Refused(r)), .. }) => {
                FlashOutcome::Refused(r.to_string())
            }
            Ok(_) => {
                FlashOutcome::Refused("it answered with something else than a flash reply".into())
            }
            Err(e) => FlashOutcome::Refused(format!("its answer is unreadable: {e}")),
        });
    }
    Ok(match outcome {
        _ if answers > 1 => FlashOutcome::Duplicate(answers),
        Some(o) => o,
        None => FlashOutcome::Timeout,
    })
}

/// Flashes every car: waits up to `wait` for the team to be on the network,
/// then sends each car its table.
///
/// # Errors
/// A zenoh failure.
pub fn flash_team(
    d: &Deployment,
    session: &zenoh::Session,
    wait: Duration,
    timeout: Duration,
) -> Result<Vec<FlashOutcome>, NetError> {
    let missing = await_cars(d, session, wait)?;
    let mut out = Vec::new();
    for i in 0..d.mission.robots.len() {
        if missing.contains(&i) {
            out.push(FlashOutcome::Missing);
        } else {
            out.push(flash_one(d, session, i, None, timeout)?);
        }
    }
    Ok(out)
}

pub use crate::simulation::Verdict;

/// Knobs of [`monitor`].
#[derive(Clone, Debug)]
pub struct MonitorOptions {
    /// Simulated time runs this many times as fast as the wall clock.
    pub time_scale: f64,
    /// Give the run up after this long (wall time).
    pub timeout: Duration,
    /// How long to wait for the team to be flashed and on the network.
    pub wait: Duration,
    /// The traffic-light cycle in simulated time (half east-west green).
    pub light_cycle: Duration,
    /// Services are put into the word in time order once they are this old
    /// (events of different cars travel separately).
    pub hold_back: Duration,
    /// Re-flash a car that restarted mid-run (else abort the run).
    pub reflash: bool,
    /// How long a flash may take.
    pub flash_timeout: Duration,
}

impl Default for MonitorOptions {
    fn default() -> Self {
        MonitorOptions {
            time_scale: 1.0,
            timeout: Duration::from_secs(3600),
            wait: Duration::from_secs(10),
            light_cycle: Duration::from_secs(8),
            hold_back: Duration::from_millis(200),
            reflash: true,
            flash_timeout: Duration::from_secs(5),
        }
    }
}

/// One service in the team's word.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Service {
    at_us: u64,
    robot: usize,
    step: u16,
    request: u16,
    occurrence: Option<u16>,
}

/// A car as the station sees it.
#[derive(Clone, Debug, Default)]
struct Watch {
    alive: bool,
    status: Option<CarStatus>,
    /// The last step reached in the current run of the car, and its vertex.
    reached: Option<(u16, u16)>,
    /// A service ended after `reached`.
    ended: bool,
    started: bool,
    done: bool,
    lost: bool,
    /// When the car was down (lost until re-flashed), in Unix microseconds.
    down: Vec<(u64, u64)>,
}

/// The end of a monitored run.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MonitorReport {
    /// How it ended.
    pub verdict: Verdict,
    /// Why, in words.
    pub reason: String,
    /// The team's service word.
    pub word: Vec<String>,
    /// The task accepts the word.
    pub accepted: bool,
    /// Shared services that started before all owners were there.
    pub safety_violations: Vec<String>,
    /// Cars re-flashed after a restart.
    pub reflashed: Vec<String>,
    /// Wall time from the start to the end, in seconds.
    pub seconds: f64,
}

/// Starts the flashed team and watches it to the end: publishes the
/// lights and the start, prints a progress line per car on every change
/// to `out`, checks the word as it grows, re-flashes restarted cars.
///
/// # Errors
/// A zenoh failure, or a team that is not on the network or not flashed
/// within `opts.wait` (naming the cars).
pub fn monitor(
    d: &Deployment,
    session: &zenoh::Session,
    opts: &MonitorOptions,
    out: &mut dyn FnMut(&str),
) -> Result<MonitorReport, NetError> {
    let zerr = |what: &'static str| move |e: zenoh::Error| NetError(format!("{what}: {e}"));
    let keys = &d.keys;
    let n = d.mission.robots.len();
    let status = session
        .declare_subscriber(keys.every_car("status"))
        .wait()
        .map_err(zerr("status subscriber"))?;
    let events = session
        .declare_subscriber(keys.every_car("events"))
        .wait()
        .map_err(zerr("events subscriber"))?;
    let alive = session
        .liveliness()
        .declare_subscriber(keys.every_car("alive"))
        .history(true)
        .wait()
        .map_err(zerr("liveliness subscriber"))?;
    let control = session.declare_publisher(keys.control()).wait().map_err(zerr("control"))?;
    let mut cars = vec![Watch::default(); n];
    let robot_of = |key: &str| keys.car_of(key).and_then(|c| d.mission.robot(c));
    let mut log = |line: String| out(&line);

    // 1. The team, flashed and armed.
    let until = Instant::now() + opts.wait;
    loop {
        drain_alive(&alive, &robot_of, &mut cars);
        while let Ok(Some(s)) = status.try_recv() {
            let Some(i) = robot_of(s.key_expr().as_str()) else { continue };
            if let Ok(Envelope { body: Body::Status(st), .. }) =
                Envelope::decode(&s.payload().to_bytes(), d.mission_file)
            {
                cars[i].status = Some(st);
            }
        }
        let armed =
            |w: &Watch| w.status.is_some_and(|s| s.plan == d.plan && s.phase == Phase::Armed);
        if cars.iter().all(armed) {
            break;
        }
        if Instant::now() >= until {
            let mut why = String::new();
            for (i, w) in cars.iter().enumerate().filter(|(_, w)| !armed(w)) {
                let state = match (w.alive, w.status) {
                    (false, _) => "is not on the network".to_owned(),
                    (true, None) => "has sent no status".to_owned(),
                    (true, Some(s)) if s.plan != d.plan => {
                        format!("has not taken this plan ({})", s.phase)
                    }
                    (true, Some(s)) => format!("is {}", s.phase),
                };
                let _ = write!(
                    why,
                    "{}car {} {state}",
                    if why.is_empty() { "" } else { "; " },
                    d.name(i)
                );
            }
            return Err(NetError(format!(
                "the team is not ready after {:.1} s: {why} (run `rule-car` for each robot and `rule-station flash` first)",
                opts.wait.as_secs_f64()
            )));
        }
        std::thread::sleep(Duration::from_millis(5));
    }

    // 2. Lights and the start.
    let intersections: Vec<(u16, String)> = d
        .mission
        .city
        .vertices()
        .filter(|&v| d.mission.city.kind(v) == VertexKind::Intersection)
        .map(|v| (v.to_u16(), Keys::chunk(d.mission.city.name(v), v.to_u16())))
        .collect();
    let cycle = (opts.light_cycle.as_millis() as u64).max(2);
    let phase = |v: u16| (u64::from(v).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 20) % cycle;
    let mut light_state: HashMap<u16, bool> = HashMap::new();
    let t0 = Instant::now();
    let sim_ms =
        |at: Instant| (at.duration_since(t0).as_secs_f64() * opts.time_scale * 1000.0) as u64;
    let scale_milli = (opts.time_scale * 1000.0).round().clamp(1.0, f64::from(u32::MAX)) as u32;
    let start =
        d.envelope(Body::Control(Control::Start { plan: d.plan, time_scale_milli: scale_milli }));
    let mut last_start = None::<Instant>;
    let mut last_lights = None::<Instant>;
    let mut shown: Vec<Option<String>> = vec![None; n];
    let mut pending: Vec<Service> = Vec::new();
    let mut word: Vec<Service> = Vec::new();
    let mut reflashed = Vec::new();
    let mut all_events: Vec<(usize, u64, EventKind)> = Vec::new();
    // The task's derivative by the word judged so far.
    let (mut terms, mut state) = crate::synthesis::task_automaton::terms_of(&d.task);
    let mut judged = 0;
    log(format!(
        "{}: {} cars armed with plan {:016x}; starting (time x{})",
        d.mission.name, n, d.plan, opts.time_scale
    ));
    let end = |verdict: Verdict,
               reason: String,
               word: &[Service],
               viol: Vec<String>,
               refl: Vec<String>| {
        let syms: Vec<Symbol> =
            word.iter().filter_map(|s| Symbol::new(usize::from(s.request))).collect();
        MonitorReport {
            verdict,
            reason,
            accepted: crate::synthesis::task_automaton::accepts(&d.task, &syms),
            word: word.iter().map(|s| d.request_name(s.request).to_owned()).collect(),
            safety_violations: viol,
            reflashed: refl,
            seconds: t0.elapsed().as_secs_f64(),
        }
    };
    let abort = |why: &str| {
        let bytes = d.envelope(Body::Control(Control::Abort { plan: d.plan }));
        // Repeated: a car that connects late must still hear it.
        for _ in 0..5 {
            let _ = control.put(bytes.clone()).wait();
            std::thread::sleep(Duration::from_millis(20));
        }
        why.to_owned()
    };
    loop {
        let now = Instant::now();
        // Start, repeated until every car has started (a put can precede a
        // subscriber's arrival); lights on change and every second.
        if cars.iter().any(|w| !w.started)
            && last_start.is_none_or(|t| now.duration_since(t) >= Duration::from_millis(200))
        {
            let _ = control.put(start.clone()).wait();
            last_start = Some(now);
        }
        let t = sim_ms(now);
        let refresh = last_lights.is_none_or(|l| now.duration_since(l) >= Duration::from_secs(1));
        for (v, name) in &intersections {
            let ew = (t + phase(*v)) % cycle < cycle / 2;
            if refresh || light_state.get(v) != Some(&ew) {
                light_state.insert(*v, ew);
                let bytes = d.envelope(Body::Light(Light { vertex: *v, east_west: ew }));
                let _ = session.put(keys.light(name), bytes).wait();
            }
        }
        if refresh {
            last_lights = Some(now);
        }

        // Liveliness: lost and returning cars.
        for (i, kind) in drain_alive(&alive, &robot_of, &mut cars) {
            let w = &mut cars[i];
            if kind == SampleKind::Delete && w.started && !w.done {
                w.lost = true;
                w.down.push((now_us(), u64::MAX));
                let at = w.reached.map_or("its start".to_owned(), |(k, v)| {
                    format!("step {k} ({})", d.vertex_name(v))
                });
                log(format!(
                    "{:7.2}s {} LOST (liveliness token gone) after {at}",
                    secs(t0),
                    d.name(i)
                ));
            }
        }

        // Events, in the order each car sent them.
        while let Ok(Some(s)) = events.try_recv() {
            let Some(i) = robot_of(s.key_expr().as_str()) else { continue };
            let ev = match Envelope::decode(&s.payload().to_bytes(), d.mission_file) {
                Ok(Envelope { body: Body::Event(ev), .. }) => ev,
                Ok(_) => continue,
                Err(e) => {
                    log(format!("ignored an event from {}: {e}", d.name(i)));
                    continue;
                }
            };
            all_events.push((i, ev.at_us, ev.kind));
            let w = &mut cars[i];
            match ev.kind {
                EventKind::Started { .. } => w.started = true,
                EventKind::Reached { step, vertex } => {
                    w.reached = Some((step, vertex));
                    w.ended = false;
                }
                EventKind::ServiceStart { request, occurrence } => {
                    let step = w.reached.map_or(0, |r| r.0);
                    pending.push(Service { at_us: ev.at_us, robot: i, step, request, occurrence });
                }
                EventKind::ServiceEnd { .. } => w.ended = true,
                EventKind::StepTimeout { step, vertex } => log(format!(
                    "{:7.2}s {} step {step} to {} overran its timeout",
                    secs(t0),
                    d.name(i),
                    d.vertex_name(vertex)
                )),
                EventKind::Done => w.done = true,
                EventKind::Aborted => {}
            }
        }

        // Status: a progress line on every change; a restarted car is re-flashed.
        while let Ok(Some(s)) = status.try_recv() {
            let Some(i) = robot_of(s.key_expr().as_str()) else { continue };
            let Ok(Envelope { body: Body::Status(st), .. }) =
                Envelope::decode(&s.payload().to_bytes(), d.mission_file)
            else {
                continue;
            };
            cars[i].status = Some(st);
            let line = progress_line(d, i, &st);
            // A car that finished and then dropped its table (`--once`) has
            // nothing more to say about this run.
            let after_done = cars[i].done && st.phase == Phase::Unflashed;
            if !after_done && shown[i].as_ref() != Some(&line) {
                log(format!("{:7.2}s {line}", secs(t0)));
                shown[i] = Some(line);
            }
            let w = &cars[i];
            if st.phase == Phase::Unflashed && w.started && !w.done {
                // The car came back without its table.
                if !opts.reflash {
                    let why = abort(&format!("{} restarted and re-flashing is off", d.name(i)));
                    return Ok(end(Verdict::Aborted, why, &word, vec![], reflashed));
                }
                match resume_point(d, i, &cars, &mut pending, &mut word) {
                    Err(why) => {
                        let why = abort(&why);
                        log(format!("{:7.2}s ABORT: {why}", secs(t0)));
                        return Ok(end(Verdict::Aborted, why, &word, vec![], reflashed));
                    }
                    Ok(mut r) => {
                        r.time_scale_milli = scale_milli;
                        // The car cannot act on its table before it is sent.
                        let sent = now_us();
                        match flash_one(d, session, i, Some(r), opts.flash_timeout)? {
                            FlashOutcome::Accepted { .. } => {
                                log(format!(
                                    "{:7.2}s {} re-flashed: resuming at step {} ({}{})",
                                    secs(t0),
                                    d.name(i),
                                    r.step,
                                    d.vertex_name(r.vertex),
                                    if r.arrived { ", already there" } else { "" }
                                ));
                                reflashed.push(d.name(i).to_owned());
                                cars[i].lost = false;
                                if let Some(last) = cars[i].down.last_mut() {
                                    last.1 = sent;
                                }
                                cars[i].reached = None;
                            }
                            other => {
                                let why = abort(&format!(
                                    "{} restarted and its re-flash failed: {other:?}",
                                    d.name(i)
                                ));
                                return Ok(end(Verdict::Aborted, why, &word, vec![], reflashed));
                            }
                        }
                    }
                }
            }
        }

        // The word, as it grows.
        let now_us = now_us();
        let hold = opts.hold_back.as_micros() as u64;
        let everyone_done = cars.iter().all(|w| w.done);
        pending.sort();
        let ripe = pending.iter().take_while(|s| everyone_done || s.at_us + hold <= now_us).count();
        for s in pending.drain(..ripe) {
            let dup = s.occurrence.is_some()
                && word.iter().any(|w| w.request == s.request && w.occurrence == s.occurrence);
            if !dup {
                word.push(s);
            }
        }
        let syms: Vec<Symbol> =
            word.iter().filter_map(|s| Symbol::new(usize::from(s.request))).collect();
        for &a in &syms[judged..] {
            state = terms.derive(state, a);
        }
        judged = syms.len();
        if terms.is_empty_language(state) {
            let names: Vec<&str> = word.iter().map(|s| d.request_name(s.request)).collect();
            let why =
                abort(&format!("the team's word {} left the task's language", names.join(" ")));
            log(format!("{:7.2}s VIOLATED: {why}", secs(t0)));
            return Ok(end(Verdict::Violated, why, &word, vec![], reflashed));
        }
        if everyone_done && pending.is_empty() {
            let viol = safety(d, &all_events, &cars);
            let accepted = terms.nullable(state);
            let (verdict, why) = if !viol.is_empty() {
                (Verdict::Violated, format!("{} shared service(s) without every owner", viol.len()))
            } else if accepted {
                (Verdict::Satisfied, "every car finished and the task accepts the word".to_owned())
            } else {
                (Verdict::Violated, "every car finished but the task rejects the word".to_owned())
            };
            return Ok(end(verdict, why, &word, viol, reflashed));
        }
        if now.duration_since(t0) >= opts.timeout {
            let why = abort(&format!("no verdict after {:.0} s", opts.timeout.as_secs_f64()));
            return Ok(end(Verdict::Timeout, why, &word, vec![], reflashed));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn secs(t0: Instant) -> f64 {
    t0.elapsed().as_secs_f64()
}

type AliveSub =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

fn drain_alive(
    sub: &AliveSub,
    robot_of: &dyn Fn(&str) -> Option<usize>,
    cars: &mut [Watch],
) -> Vec<(usize, SampleKind)> {
    let mut changes = Vec::new();
    while let Ok(Some(s)) = sub.try_recv() {
        if let Some(i) = robot_of(s.key_expr().as_str()) {
            cars[i].alive = s.kind() == SampleKind::Put;
            changes.push((i, s.kind()));
        }
    }
    changes
}

fn progress_line(d: &Deployment, i: usize, st: &CarStatus) -> String {
    let what = match st.phase {
        Phase::Unflashed => "no table".to_owned(),
        Phase::Armed => "armed".to_owned(),
        Phase::Moving => "moving".to_owned(),
        Phase::Serving => "serving".to_owned(),
        Phase::Meeting if st.waiting_on.0 != 0 => {
            let who: Vec<&str> = (0..d.mission.robots.len())
                .filter(|&r| st.waiting_on.contains(r))
                .map(|r| d.name(r))
                .collect();
            format!("meeting, waiting for {}", who.join(", "))
        }
        Phase::Meeting => "meeting".to_owned(),
        Phase::Done => "done".to_owned(),
        Phase::Aborted => "aborted".to_owned(),
    };
    let step = if st.step == u16::MAX { st.steps } else { st.step };
    format!("{} step {}/{} at {}: {what}", d.name(i), step, st.steps, d.vertex_name(st.vertex))
}

/// Where car `i`, restarted, picks its plan up, from what it reported
/// before it was lost; removes an interrupted private service from the word.
fn resume_point(
    d: &Deployment,
    i: usize,
    cars: &[Watch],
    pending: &mut Vec<Service>,
    word: &mut Vec<Service>,
) -> Result<Resume, String> {
    let w = &cars[i];
    let start = d.mission.robots[i].start.to_u16();
    let Some((k, v)) = w.reached else {
        return Ok(Resume { step: 0, vertex: start, arrived: false, time_scale_milli: 1000 });
    };
    let next =
        Resume { step: k.saturating_add(1), vertex: v, arrived: false, time_scale_milli: 1000 };
    let again = Resume { step: k, vertex: v, arrived: true, time_scale_milli: 1000 };
    match d.steps[i].get(usize::from(k)).map(|s| s.action) {
        None | Some(Action::None) => Ok(next),
        Some(Action::Serve { .. }) if w.ended => Ok(next),
        Some(Action::Serve { .. }) => {
            // The interrupted service is done again from the start.
            pending.retain(|s| !(s.robot == i && s.step == k));
            word.retain(|s| !(s.robot == i && s.step == k));
            Ok(again)
        }
        Some(Action::WaitAndLeave { .. }) if w.ended => Ok(next),
        Some(Action::WaitAndLeave { request, occurrence, .. }) => {
            let begun: Vec<&str> = pending
                .iter()
                .chain(word.iter())
                .filter(|s| s.request == request && s.occurrence == Some(occurrence))
                .map(|s| d.name(s.robot))
                .collect();
            if begun.is_empty() {
                Ok(again)
            } else {
                Err(format!(
                    "{} restarted during the shared service of {} (occurrence {}), which {} had begun: the plan cannot be resumed",
                    d.name(i),
                    d.request_name(request),
                    occurrence + 1,
                    begun.join(", ")
                ))
            }
        }
    }
}

/// Shared services that started before every owner had reached its meeting
/// step for that occurrence, or while an owner was down.
fn safety(d: &Deployment, events: &[(usize, u64, EventKind)], cars: &[Watch]) -> Vec<String> {
    // (robot, request, occurrence) -> the robot's meeting step.
    let mut meeting_step: BTreeMap<(usize, u16, u16), u16> = BTreeMap::new();
    for (r, steps) in d.steps.iter().enumerate() {
        for (k, s) in steps.iter().enumerate() {
            if let Action::WaitAndLeave { request, occurrence, .. } = s.action {
                meeting_step.insert((r, request, occurrence), k as u16);
            }
        }
    }
    let mut out = Vec::new();
    for &(i, t, kind) in events {
        let EventKind::ServiceStart { request, occurrence: Some(occ) } = kind else { continue };
        let Some(sym) = Symbol::new(usize::from(request)) else { continue };
        for &o in d.mission.distribution.owners(sym) {
            let Some(&k) = meeting_step.get(&(o, request, occ)) else { continue };
            let there = events.iter().any(|&(r, at, e)| {
                r == o && at <= t && matches!(e, EventKind::Reached { step, .. } if step == k)
            });
            if !there {
                out.push(format!(
                    "{} serviced {} (occurrence {}) before {} was there",
                    d.name(i),
                    d.request_name(request),
                    occ + 1,
                    d.name(o)
                ));
            }
            if cars[o].down.iter().any(|&(from, to)| from <= t && t < to) {
                out.push(format!(
                    "{} serviced {} (occurrence {}) while {} was down",
                    d.name(i),
                    d.request_name(request),
                    occ + 1,
                    d.name(o)
                ));
            }
        }
    }
    out
}
