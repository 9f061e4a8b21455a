//! Deployment over zenoh from the base station: flash each car process its
//! table, start the team, publish the traffic lights, watch the team's
//! progress and its service word, re-flash a car that restarted, and give
//! the verdict. The key expressions and payloads are in `sim_hal::net` and
//! `shared_proto::deploy`; the conversation is in `docs/deployment.md`.

use std::cell::Cell;
use std::path::Path;
use std::time::{Duration, Instant};

use shared_proto::auth::{self, StationKey, TeamKey};
use shared_proto::deploy::{Body, Envelope, FlashReply, Refusal, Resume};
use shared_proto::table::{Step, StrategyTable};
use sim_hal::net::{Keys, NetError, now_us};
use zenoh::Wait;
use zenoh::query::ConsolidationMode;
use zenoh::sample::SampleKind;

use crate::automata::regex::Ast;
use crate::diagnostic::{InputError, read_text};
use crate::mission::Mission;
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

mod judge;
pub use judge::{Input, Judge, MonitorReport, Output};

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
    let robot_of = |key: &str| keys.car_of(key).and_then(|c| d.mission.robot(c));
    let mut judge = Judge::new(d, opts.clone(), now_us());
    loop {
        // What the network delivered, in the order the judge reads it:
        // liveliness first (a car down), then events, then status.
        while let Ok(Some(s)) = alive.try_recv() {
            if let Some(robot) = robot_of(s.key_expr().as_str()) {
                let present = s.kind() == SampleKind::Put;
                judge.handle(now_us(), Input::Alive { robot, present });
            }
        }
        for (sub, is_event) in [(&events, true), (&status, false)] {
            while let Ok(Some(s)) = sub.try_recv() {
                let Some(robot) = robot_of(s.key_expr().as_str()) else { continue };
                let bytes = s.payload().to_bytes();
                let input = if is_event {
                    Input::Event { robot, bytes: &bytes }
                } else {
                    Input::Status { robot, bytes: &bytes }
                };
                judge.handle(now_us(), input);
            }
        }
        judge.tick(now_us());
        while let Some(o) = judge.poll_output() {
            match o {
                Output::Log(line) => out(&line),
                Output::Control(bytes) => {
                    let _ = control.put(bytes).wait();
                }
                Output::Light { chunk, bytes } => {
                    let _ = session.put(keys.light(&chunk), bytes).wait();
                }
                Output::Abort(frames) => {
                    for bytes in frames {
                        let _ = control.put(bytes).wait();
                        std::thread::sleep(Duration::from_millis(20));
                    }
                }
                Output::Hello(robot) => {
                    let boot = hello(d, session, robot, opts.flash_timeout, Instant::now())?
                        .ok()
                        .map(|b| auth::boot_id(&b));
                    judge.handle(now_us(), Input::Hello { robot, boot });
                }
                Output::Reflash(robot, resume) => {
                    let outcome = flash_one(d, session, robot, Some(resume), opts.flash_timeout)?;
                    judge.handle(now_us(), Input::Flashed { robot, outcome });
                }
                Output::NotReady(why) => return Err(NetError(why)),
                Output::End(report) => return Ok(report),
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}
