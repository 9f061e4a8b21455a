//! Deployment over zenoh from the base station: flash each car process its
//! table, start the team, publish the traffic lights, watch the team's
//! progress and its service word, re-flash a car that restarted, and give
//! the verdict. The key expressions and payloads are in `sim_hal::net` and
//! `shared_proto::deploy`; the conversation is in `docs/deployment.md`.

use std::cell::Cell;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;
use std::time::{Duration, Instant};

use shared_proto::auth::{self, StationKey, TeamKey};
use shared_proto::deploy::{
    Body, CarStatus, Control, Envelope, Event, EventKind, FlashReply, Light, Phase, Refusal,
    Resume, Stamp,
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
    /// The station's signing key.
    pub station: StationKey,
    /// The run: fresh for each flash of the team (`flash_team` draws it); a
    /// separate `monitor` learns it from the cars' authenticated status.
    pub run: Cell<u64>,
}

impl Deployment {
    /// Loads the tables `compile` wrote into `outdir` for the mission and
    /// task, and checks each as its car will.
    ///
    /// # Errors
    /// Unreadable or refused tables, a bad mission or task, a mission name
    /// that cannot be a key expression.
    pub fn load(
        outdir: &Path,
        mission_path: &Path,
        task_path: &Path,
        station: StationKey,
    ) -> Result<Self, InputError> {
        let mission = Mission::load(mission_path)?;
        let task_src = read_text(task_path)?;
        let task = Task::parse(task_path, task_src, &mission.alphabet)?;
        let mut tables = Vec::new();
        for r in &mission.robots {
            let path = outdir.join(format!("{}.strat", r.name));
            let bytes = crate::diagnostic::read_capped(&path)?;
            tables.push(bytes);
        }
        Self::new(mission, &task, tables, outdir, station)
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
        station: StationKey,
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
            station,
            run: Cell::new(0),
        })
    }

    fn envelope<'a>(&self, body: Body<'a>) -> Vec<u8> {
        Envelope { mission: self.mission_file, body }.to_vec()
    }

    /// A message signed by the station.
    fn signed(&self, body: Body<'_>) -> Vec<u8> {
        auth::signed(&self.envelope(body), &self.station)
    }

    /// The team key of the run.
    pub fn team_key(&self) -> TeamKey {
        self.station.team_key(self.run.get(), self.plan)
    }

    /// The key of robot `robot`'s car process of boot `boot` in the run.
    fn car_key(&self, robot: usize, boot: u64) -> TeamKey {
        self.team_key().car_key(robot as u8, boot)
    }

    /// What a car's tagged frame (status, event) says, before its tag is
    /// checked: the message, and the robot, run and boot id it claims.
    fn claimed<'b>(&self, bytes: &'b [u8]) -> Option<(Envelope<'b>, u8, u64, u64)> {
        let inner = bytes.get(..bytes.len().checked_sub(auth::TAG_LEN)?)?;
        let env = Envelope::decode(inner, self.mission_file).ok()?;
        let (who, run, boot) = match env.body {
            Body::Status(st) => (st.robot, st.run, st.boot),
            Body::Event(ev) => (ev.robot, ev.run, ev.boot),
            _ => return None,
        };
        Some((env, who, run, boot))
    }

    /// A car's frame (status, event) of robot `robot`, if it is tagged with
    /// that car's key in run `run`: the message, else `None`.
    fn car_message_of<'b>(&self, run: u64, robot: usize, bytes: &'b [u8]) -> Option<Envelope<'b>> {
        let (env, who, claimed_run, boot) = self.claimed(bytes)?;
        if usize::from(who) != robot || claimed_run != run {
            return None;
        }
        let key = self.station.team_key(run, self.plan).car_key(robot as u8, boot);
        auth::open_tagged(bytes, &key).ok()?;
        Some(env)
    }

    /// [`Deployment::car_message_of`] in the deployment's run.
    fn car_message<'b>(&self, robot: usize, bytes: &'b [u8]) -> Option<Envelope<'b>> {
        self.car_message_of(self.run.get(), robot, bytes)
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
        /// The boot key id of the car process that took it.
        boot: u64,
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

/// Every answer to one query on robot `robot`'s table key: two car
/// processes of one name answer on one key, and must not pass for one car.
fn ask(
    d: &Deployment,
    session: &zenoh::Session,
    robot: usize,
    payload: Vec<u8>,
    timeout: Duration,
    t0: Instant,
) -> Result<Option<Vec<Vec<u8>>>, NetError> {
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
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let replies =
        querier.get().payload(payload).wait().map_err(|e| NetError(format!("flash query: {e}")))?;
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result() {
            out.push(sample.payload().to_bytes().into_owned());
        }
    }
    Ok(Some(out))
}

/// Asks robot `robot`'s car process for its boot key (a signed hello): the
/// key, or why there is none (no answer, two answers, a refusal).
///
/// # Errors
/// A zenoh failure.
fn hello(
    d: &Deployment,
    session: &zenoh::Session,
    robot: usize,
    timeout: Duration,
    t0: Instant,
) -> Result<Result<[u8; 32], FlashOutcome>, NetError> {
    let Some(hellos) = ask(d, session, robot, d.signed(Body::Hello), timeout, t0)? else {
        return Ok(Err(FlashOutcome::Timeout));
    };
    if hellos.len() > 1 {
        return Ok(Err(FlashOutcome::Duplicate(hellos.len())));
    }
    let Some(answer) = hellos.first() else { return Ok(Err(FlashOutcome::Timeout)) };
    Ok(match Envelope::decode(answer, d.mission_file) {
        Ok(Envelope { body: Body::HelloReply(h), .. }) if usize::from(h.robot) == robot => {
            Ok(h.boot)
        }
        Ok(Envelope { body: Body::HelloReply(h), .. }) => Err(FlashOutcome::Refused(format!(
            "it says it is robot {} of the mission, not robot {robot}",
            h.robot
        ))),
        Ok(Envelope { body: Body::FlashReply(FlashReply::Refused(r)), .. }) => {
            Err(FlashOutcome::Refused(r.to_string()))
        }
        _ => Err(FlashOutcome::Refused("its answer to the hello is unreadable".into())),
    })
}

/// Flashes robot `robot`'s table, with a resume point for a car that
/// restarted mid-run: asks the car process for its boot key (a signed
/// hello), then sends the signed flash with the run's team key sealed for
/// that process. Only an acceptance tagged with the car key (which proves
/// the car opened the team key) counts.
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
    let t0 = Instant::now();
    let boot = match hello(d, session, robot, timeout, t0)? {
        Ok(boot) => boot,
        Err(outcome) => return Ok(outcome),
    };
    let ephemeral = sim_hal::net::random_key()?;
    let Some(sealed) = auth::seal(&ephemeral, &boot, d.run.get(), robot as u8, &d.team_key())
    else {
        return Ok(FlashOutcome::Refused("its boot key is not a usable key".into()));
    };
    let payload = d.signed(Body::Flash {
        robot: robot as u8,
        run: d.run.get(),
        boot,
        station_key: auth::public_of(&ephemeral),
        sealed,
        resume,
        table: &d.tables[robot],
    });
    let Some(replies) = ask(d, session, robot, payload, timeout, t0)? else {
        return Ok(FlashOutcome::Timeout);
    };
    if replies.len() > 1 {
        return Ok(FlashOutcome::Duplicate(replies.len()));
    }
    let Some(bytes) = replies.first() else { return Ok(FlashOutcome::Timeout) };
    let car = d.car_key(robot, auth::boot_id(&boot));
    // Refusals come plain (the car may have no key); an acceptance tagged.
    if let Ok(inner) = auth::open_tagged(bytes, &car) {
        return Ok(match Envelope::decode(inner, d.mission_file) {
            Ok(Envelope {
                body: Body::FlashReply(FlashReply::Accepted { plan, steps }), ..
            }) if plan == d.plan => {
                FlashOutcome::Accepted { steps, elapsed: t0.elapsed(), boot: auth::boot_id(&boot) }
            }
            Ok(Envelope { body: Body::FlashReply(FlashReply::Accepted { plan, .. }), .. }) => {
                FlashOutcome::Refused(format!("it loaded another plan ({plan:016x})"))
            }
            _ => FlashOutcome::Refused("it answered with something else than a flash reply".into()),
        });
    }
    Ok(match Envelope::decode(bytes, d.mission_file) {
        Ok(Envelope {
            body: Body::FlashReply(FlashReply::Refused(Refusal::DuplicateName)),
            ..
        }) => FlashOutcome::Duplicate(2),
        Ok(Envelope { body: Body::FlashReply(FlashReply::Refused(r)), .. }) => {
            FlashOutcome::Refused(r.to_string())
        }
        Ok(Envelope { body: Body::FlashReply(FlashReply::Accepted { .. }), .. }) => {
            FlashOutcome::Refused("its acceptance is not tagged with its key (an impostor?)".into())
        }
        Ok(_) => FlashOutcome::Refused("it answered with something else than a flash reply".into()),
        Err(e) => FlashOutcome::Refused(format!("its answer is unreadable: {e}")),
    })
}

/// Flashes every car: draws a fresh run, waits up to `wait` for the team to
/// be on the network, then sends each car its table.
///
/// # Errors
/// A zenoh failure.
pub fn flash_team(
    d: &Deployment,
    session: &zenoh::Session,
    wait: Duration,
    timeout: Duration,
) -> Result<Vec<FlashOutcome>, NetError> {
    let r = sim_hal::net::random_key()?;
    d.run.set(u64::from_le_bytes([r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]]).max(1));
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
    seq: u32,
}

/// A car as the station sees it.
#[derive(Clone, Debug, Default)]
struct Watch {
    alive: bool,
    /// Its last authenticated status.
    status: Option<CarStatus>,
    /// The boot id of the car process that runs the plan, and the events'
    /// numbers taken from it.
    boot: Option<u64>,
    last_seq: Option<u32>,
    /// The last step reached, and its vertex (kept across restarts: the
    /// resume point of any number of crashes).
    reached: Option<(u16, u16)>,
    /// A service ended after `reached`.
    ended: bool,
    started: bool,
    done: bool,
    /// Liveliness gone, not yet back.
    lost: bool,
    /// When the car was down (liveliness gone), in Unix microseconds.
    down: Vec<(u64, u64)>,
}

/// The end of a monitored run.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MonitorReport {
    /// How it ended.
    pub verdict: Verdict,
    /// Why, in words: the car and the event the verdict rests on.
    pub reason: String,
    /// The team's service word.
    pub word: Vec<String>,
    /// The task accepts the word.
    pub accepted: bool,
    /// Shared services that started before all owners were there.
    pub safety_violations: Vec<String>,
    /// Cars re-flashed after a restart.
    pub reflashed: Vec<String>,
    /// Frames dropped as unauthenticated (forged, replayed, of another run).
    pub dropped: u64,
    /// Wall time from the start to the end, in seconds.
    pub seconds: f64,
}

/// Starts the flashed team and watches it to the end: publishes the
/// signed lights and start, prints a progress line per car on every
/// change to `out`, checks the word and the safety of every shared service
/// as they arrive, tells a frozen car from a restarted one, re-flashes a
/// restarted car, and ends with a verdict naming the car and event it
/// rests on. Only frames tagged with the run's car keys are believed.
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
    let mut dropped = 0u64;

    // 1. The team, flashed and armed. A monitor started on its own learns
    // the run from the cars' status, which only the run's keys can tag.
    let until = Instant::now() + opts.wait;
    loop {
        drain_alive(&alive, &robot_of, &mut cars);
        while let Ok(Some(s)) = status.try_recv() {
            let Some(i) = robot_of(s.key_expr().as_str()) else { continue };
            let bytes = s.payload().to_bytes();
            if d.run.get() == 0 {
                if let Some((_, _, run, _)) = d.claimed(&bytes) {
                    if d.car_message_of(run, i, &bytes).is_some() {
                        d.run.set(run);
                    }
                }
            }
            match d.car_message(i, &bytes) {
                Some(Envelope { body: Body::Status(st), .. }) => {
                    cars[i].status = Some(st);
                    cars[i].boot = Some(st.boot);
                }
                _ => {
                    // Before a flash a car's status is plain: a hint.
                    if let Ok(Envelope { body: Body::Status(st), .. }) =
                        Envelope::decode(&bytes, d.mission_file)
                    {
                        if st.phase != Phase::Unflashed {
                            dropped += 1;
                        } else if cars[i].status.is_none_or(|s| s.phase == Phase::Unflashed) {
                            cars[i].status = Some(st);
                        }
                    } else {
                        dropped += 1;
                    }
                }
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

    // 2. Lights and the start, signed, each with a later stamp.
    let intersections: Vec<(u16, String)> = d
        .mission
        .city
        .vertices()
        .filter(|&v| d.mission.city.kind(v) == VertexKind::Intersection)
        .map(|v| (v.to_u16(), Keys::chunk(d.mission.city.name(v), v.to_u16())))
        .collect();
    let cycle = (opts.light_cycle.as_millis() as u64).clamp(100, 3_600_000);
    let mut light_state: HashMap<u16, bool> = HashMap::new();
    let t0 = Instant::now();
    let lights_since_us = now_us();
    let sim_ms =
        |at: Instant| (at.duration_since(t0).as_secs_f64() * opts.time_scale * 1000.0) as u64;
    let scale_milli = (opts.time_scale * 1000.0).round().clamp(1.0, 1_000_000.0) as u32;
    let mut seq = 0u64;
    let mut stamp = || {
        // Wall-clock microseconds, strictly increasing: a later station
        // process of the same run still stamps later than an earlier one.
        seq = (seq + 1).max(now_us());
        Stamp { run: d.run.get(), seq }
    };
    let start_control = Control::Start {
        plan: d.plan,
        time_scale_milli: scale_milli,
        light_cycle_ms: cycle as u32,
        lights_since_us,
    };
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
               refl: Vec<String>,
               dropped: u64| {
        let syms: Vec<Symbol> =
            word.iter().filter_map(|s| Symbol::new(usize::from(s.request))).collect();
        MonitorReport {
            verdict,
            reason,
            accepted: crate::synthesis::task_automaton::accepts(&d.task, &syms),
            word: word.iter().map(|s| d.request_name(s.request).to_owned()).collect(),
            safety_violations: viol,
            reflashed: refl,
            dropped,
            seconds: t0.elapsed().as_secs_f64(),
        }
    };
    let abort = |why: &str, stamp: &mut dyn FnMut() -> Stamp| {
        // Repeated: a car that connects late must still hear it.
        for _ in 0..5 {
            let bytes = d.signed(Body::Control(stamp(), Control::Abort { plan: d.plan }));
            let _ = control.put(bytes).wait();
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
            let _ = control.put(d.signed(Body::Control(stamp(), start_control))).wait();
            last_start = Some(now);
        }
        let t = sim_ms(now);
        let refresh = last_lights.is_none_or(|l| now.duration_since(l) >= Duration::from_secs(1));
        for (v, name) in &intersections {
            let ew = shared_proto::deploy::light_east_west(*v, t, cycle);
            if refresh || light_state.get(v) != Some(&ew) {
                light_state.insert(*v, ew);
                let bytes = d.signed(Body::Light(stamp(), Light { vertex: *v, east_west: ew }));
                let _ = session.put(keys.light(name), bytes).wait();
            }
        }
        if refresh {
            last_lights = Some(now);
        }

        // Liveliness: a car is down exactly while its token is gone.
        for (i, kind) in drain_alive(&alive, &robot_of, &mut cars) {
            let w = &mut cars[i];
            if w.done {
                continue;
            }
            if kind == SampleKind::Delete && w.started && !w.lost {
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
            if kind == SampleKind::Put && w.lost {
                // Back: the same process (it was frozen or cut off), or a
                // new one that needs its plan again.
                let back_us = now_us();
                w.lost = false;
                if let Some(last) = w.down.last_mut() {
                    last.1 = back_us;
                }
                let boot = hello(d, session, i, opts.flash_timeout, Instant::now())?
                    .ok()
                    .map(|b| auth::boot_id(&b));
                if boot.is_some() && boot == cars[i].boot {
                    log(format!(
                        "{:7.2}s {} is back (the same car process: it was unreachable)",
                        secs(t0),
                        d.name(i)
                    ));
                    continue;
                }
                if !opts.reflash {
                    let why = abort(
                        &format!("{} restarted and re-flashing is off", d.name(i)),
                        &mut stamp,
                    );
                    return Ok(end(Verdict::Aborted, why, &word, vec![], reflashed, dropped));
                }
                match resume_point(d, i, &cars, &mut pending, &mut word) {
                    Err(why) => {
                        let why = abort(&why, &mut stamp);
                        log(format!("{:7.2}s ABORT: {why}", secs(t0)));
                        return Ok(end(Verdict::Aborted, why, &word, vec![], reflashed, dropped));
                    }
                    Ok(mut r) => {
                        r.time_scale_milli = scale_milli;
                        match flash_one(d, session, i, Some(r), opts.flash_timeout)? {
                            FlashOutcome::Accepted { boot, .. } => {
                                log(format!(
                                    "{:7.2}s {} re-flashed: resuming at step {} ({}{})",
                                    secs(t0),
                                    d.name(i),
                                    r.step,
                                    d.vertex_name(r.vertex),
                                    if r.arrived { ", already there" } else { "" }
                                ));
                                reflashed.push(d.name(i).to_owned());
                                cars[i].boot = Some(boot);
                                cars[i].last_seq = None;
                            }
                            other => {
                                let why = abort(
                                    &format!(
                                        "{} restarted and its re-flash failed: {other:?}",
                                        d.name(i)
                                    ),
                                    &mut stamp,
                                );
                                return Ok(end(
                                    Verdict::Aborted,
                                    why,
                                    &word,
                                    vec![],
                                    reflashed,
                                    dropped,
                                ));
                            }
                        }
                    }
                }
            }
        }

        // Events, authenticated, of the car's current process, in order.
        while let Ok(Some(s)) = events.try_recv() {
            let Some(i) = robot_of(s.key_expr().as_str()) else { continue };
            let bytes = s.payload().to_bytes();
            let ev: Event = match d.car_message(i, &bytes) {
                Some(Envelope { body: Body::Event(ev), .. }) => ev,
                _ => {
                    dropped += 1;
                    continue;
                }
            };
            let w = &mut cars[i];
            if w.boot != Some(ev.boot) || w.last_seq.is_some_and(|l| ev.seq <= l) {
                // An earlier process's, or a replay.
                dropped += 1;
                continue;
            }
            w.last_seq = Some(ev.seq);
            all_events.push((i, ev.at_us, ev.kind));
            match ev.kind {
                EventKind::Started { .. } => w.started = true,
                EventKind::Reached { step, vertex } => {
                    w.reached = Some((step, vertex));
                    w.ended = false;
                }
                EventKind::ServiceStart { request, occurrence } => {
                    let step = w.reached.map_or(0, |r| r.0);
                    pending.push(Service {
                        at_us: ev.at_us,
                        robot: i,
                        step,
                        request,
                        occurrence,
                        seq: ev.seq,
                    });
                }
                EventKind::ServiceEnd { .. } => w.ended = true,
                EventKind::StepTimeout { step, vertex } => log(format!(
                    "{:7.2}s {} step {step} to {} overran its timeout",
                    secs(t0),
                    d.name(i),
                    d.vertex_name(vertex)
                )),
                EventKind::Done => w.done = true,
                EventKind::GaveUp { step } => {
                    let why = abort(
                        &format!(
                            "{} gave the plan up at step {step} (its run timeout; event #{} of {})",
                            d.name(i),
                            ev.seq,
                            d.name(i)
                        ),
                        &mut stamp,
                    );
                    log(format!("{:7.2}s ABORT: {why}", secs(t0)));
                    return Ok(end(Verdict::Aborted, why, &word, vec![], reflashed, dropped));
                }
                EventKind::Aborted => {}
            }
        }

        // Status: a progress line on every change.
        while let Ok(Some(s)) = status.try_recv() {
            let Some(i) = robot_of(s.key_expr().as_str()) else { continue };
            let bytes = s.payload().to_bytes();
            let st = match d.car_message(i, &bytes) {
                Some(Envelope { body: Body::Status(st), .. }) if cars[i].boot == Some(st.boot) => {
                    st
                }
                Some(_) => continue,
                // A plain status: a restarted car, not yet re-flashed.
                None => match Envelope::decode(&bytes, d.mission_file) {
                    Ok(Envelope { body: Body::Status(st), .. }) if st.phase == Phase::Unflashed => {
                        st
                    }
                    _ => {
                        dropped += 1;
                        continue;
                    }
                },
            };
            if st.phase != Phase::Unflashed {
                cars[i].status = Some(st);
            }
            let line = progress_line(d, i, &st);
            // A car that finished and then dropped its table (`--once`) has
            // nothing more to say about this run.
            let after_done = cars[i].done && st.phase == Phase::Unflashed;
            if !after_done && shown[i].as_ref() != Some(&line) {
                log(format!("{:7.2}s {line}", secs(t0)));
                shown[i] = Some(line);
            }
        }

        // The word, as it grows; each shared service checked once ripe.
        let now_us = now_us();
        let hold = opts.hold_back.as_micros() as u64;
        let everyone_done = cars.iter().all(|w| w.done);
        pending.sort();
        let ripe = pending.iter().take_while(|s| everyone_done || s.at_us + hold <= now_us).count();
        for s in pending.drain(..ripe).collect::<Vec<_>>() {
            let dup = s.occurrence.is_some()
                && word.iter().any(|w| w.request == s.request && w.occurrence == s.occurrence);
            if let Some(v) = unsafe_service(d, &s, &all_events, &cars).into_iter().next() {
                let why =
                    abort(&format!("{v} (event #{} of {})", s.seq, d.name(s.robot)), &mut stamp);
                log(format!("{:7.2}s VIOLATED: {why}", secs(t0)));
                return Ok(end(
                    Verdict::Violated,
                    why.clone(),
                    &word,
                    vec![why],
                    reflashed,
                    dropped,
                ));
            }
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
            let last = word.last().map_or(String::new(), |s| {
                format!(
                    " ({} serving {}, event #{})",
                    d.name(s.robot),
                    d.request_name(s.request),
                    s.seq
                )
            });
            let why = abort(
                &format!("the team's word {} left the task's language{last}", names.join(" ")),
                &mut stamp,
            );
            log(format!("{:7.2}s VIOLATED: {why}", secs(t0)));
            return Ok(end(Verdict::Violated, why, &word, vec![], reflashed, dropped));
        }
        if everyone_done && pending.is_empty() {
            let (verdict, why) = if terms.nullable(state) {
                (Verdict::Satisfied, "every car finished and the task accepts the word".to_owned())
            } else {
                (Verdict::Violated, "every car finished but the task rejects the word".to_owned())
            };
            return Ok(end(verdict, why, &word, vec![], reflashed, dropped));
        }
        if now.duration_since(t0) >= opts.timeout {
            let waiting: Vec<String> = cars
                .iter()
                .enumerate()
                .filter(|(_, w)| !w.done)
                .map(|(i, w)| match w.status {
                    Some(st) if !w.lost => progress_line(d, i, &st),
                    _ if w.lost => format!("{} is down", d.name(i)),
                    _ => format!("{} has sent no status", d.name(i)),
                })
                .collect();
            let why = abort(
                &format!(
                    "no verdict after {:.0} s: {}",
                    opts.timeout.as_secs_f64(),
                    waiting.join("; ")
                ),
                &mut stamp,
            );
            return Ok(end(Verdict::Timeout, why, &word, vec![], reflashed, dropped));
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

/// Why one shared service was unsafe: an owner had not reached its meeting
/// step for that occurrence when it began, or was down. Empty when safe
/// (and for a private service).
fn unsafe_service(
    d: &Deployment,
    s: &Service,
    events: &[(usize, u64, EventKind)],
    cars: &[Watch],
) -> Vec<String> {
    let Some(occ) = s.occurrence else { return Vec::new() };
    let Some(sym) = Symbol::new(usize::from(s.request)) else { return Vec::new() };
    let mut out = Vec::new();
    for &o in d.mission.distribution.owners(sym) {
        let meeting = d.steps.get(o).and_then(|steps| {
            steps.iter().position(|st| {
                matches!(st.action, Action::WaitAndLeave { request, occurrence, .. }
                    if request == s.request && occurrence == occ)
            })
        });
        let Some(k) = meeting else { continue };
        let there = events.iter().any(|&(r, at, e)| {
            r == o
                && at <= s.at_us
                && matches!(e, EventKind::Reached { step, .. } if usize::from(step) == k)
        });
        let what = format!(
            "{} serviced {} (occurrence {})",
            d.name(s.robot),
            d.request_name(s.request),
            occ + 1
        );
        if !there {
            out.push(format!("{what} before {} was there", d.name(o)));
        }
        if cars[o].down.iter().any(|&(from, to)| from <= s.at_us && s.at_us < to) {
            out.push(format!("{what} while {} was down", d.name(o)));
        }
    }
    out
}
