//! The deployment conversation checked exhaustively: the station's real
//! judge (`rule_station::deployment::Judge`, with the real flash, hello and
//! signing of `Deployment`) and the cars' real nodes (`sim_hal::node::
//! CarNode`: flash acceptance, starts, aborts, status, events, liveliness)
//! over every interleaving of their messages, the clock's ticks and the
//! faults of a scenario (a car crashes and restarts, freezes and thaws, a
//! second process of one name, the station dies, an attacker replays and
//! forges frames, an impostor takes a crashed car's place, a stolen car
//! speaks for the other), explored by
//! the explorer that checks wait-and-leave (`robot_fw/tests/model/explore.rs`).
//!
//! What is abstract: a car's body and firmware. A running car steps
//! through its table (reach a step's vertex, serve, meet), reporting
//! through the node's own `firmware_said`/`finish`; a meeting's service
//! starts once every owner has been at it at once and none is known gone
//! (the firmware's wait-and-leave is checked on the real executor by
//! `robot_fw/tests/model_check.rs`). The network is zenoh's: reliable and in
//! order from one process to another, nothing reaches a frozen or dead
//! process, frames a process had not sent when it died are lost; liveliness
//! changes reach everyone at once. Time is a clock of ticks of 100 ms;
//! timers fire at ticks; the run has a horizon past every time limit, so
//! the model is finite, and liveness is "from every state the run can
//! still end" over fair steps (ticks, deliveries, a car's progress).
//!
//! Properties, in every reachable state:
//! - no car runs a table of another mission, plan, run or robot;
//! - two car processes of one robot never both run (a frozen process with a
//!   plan counts as running: it goes on when it thaws);
//! - the station never flashes a process without its robot's identity
//!   key (an impostor);
//! - a stolen car's frames that speak for another car change nothing (a
//!   run with no other fault is satisfied);
//! - no robot serves one occurrence of a shared request twice (a car
//!   re-flashed with a resume point never repeats a shared service);
//! - a verdict of "satisfied" only when every robot did its whole plan, and
//!   never when a shared service was unsafe;
//! - and the run ends: a living station gives a verdict (or says the team
//!   is not ready), and no car process is left running a plan (one left
//!   waiting for a flash ends by its idle limit).
//!
//! State counts and times are printed (`--nocapture`); the facts are in
//! `docs/deployment.md`.

mod common;
#[path = "../../robot_fw/tests/model/explore.rs"]
mod explore;

use std::collections::VecDeque;
use std::hash::{DefaultHasher, Hash, Hasher};
use std::path::Path;
use std::time::Duration;

use explore::{Model, Report, explore};
use rule_station::deployment::{Deployment, Input, Judge, MonitorOptions, Output, Verdict};
use rule_station::mission::Mission;
use rule_station::task::Task;
use shared_proto::auth;
use shared_proto::deploy::{Body, Control, Envelope, Phase, Stamp};
use shared_proto::table::{Action, PeerSet, Step};
use sim_hal::car::Report as Said;
use sim_hal::node::{CarConfig, CarExit, CarNode, FirmwareAt, Idle, NodeOutput, Plan};

const T0: u64 = 1_800_000_000_000_000;
/// One tick of the model's clock, in wall microseconds.
const TICK: u64 = 100_000;
/// Ticks after which nothing happens any more: past the station's wait
/// (4), its run timeout (10 after the start), the cars' run limit (12)
/// and idle limit (14).
const HORIZON: u32 = 20;
const RUN: u64 = 0x0d15_ea5e;
/// The network's liveliness lease: a frozen process's token goes this many
/// ticks after it froze (a dead one's at once: its links close).
const LEASE: u32 = 3;
/// The cars' fence, in ticks (below the lease, as `rule-car`'s 5 s is
/// below zenoh's 10 s).
const FENCE: u32 = 2;

fn deployment(task: &str, station: [u8; 32]) -> Deployment {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/deployment_model");
    let mission = Mission::load(&dir.join("mission.toml")).unwrap();
    let path = dir.join("task.re");
    let task = Task::parse(&path, task.to_owned(), &mission.alphabet).unwrap();
    let s = rule_station::synthesis::synthesize(&mission, &task, &Default::default()).unwrap();
    let tables = s.robots.iter().map(|p| p.table.clone()).collect();
    let creds = common::credentials(&mission, station);
    let mut d = Deployment::new(mission, &task, tables, &dir, creds).unwrap();
    d.run = RUN;
    d
}

fn config(d: &Deployment, robot: usize, fence: u32) -> CarConfig {
    CarConfig {
        idle_limit: Some(Duration::from_micros(14 * TICK)),
        run_limit: Some(Duration::from_micros(12 * TICK)),
        linger: Duration::ZERO,
        fence: Duration::from_micros(u64::from(fence) * TICK),
        ..common::car_config(d, robot)
    }
}

fn options() -> MonitorOptions {
    MonitorOptions {
        time_scale: 1.0,
        timeout: Duration::from_micros(10 * TICK),
        wait: Duration::from_micros(4 * TICK),
        hold_back: Duration::from_micros(2 * TICK),
        ..MonitorOptions::default()
    }
}

/// The faults a scenario allows, each at most this many times.
#[derive(Clone, Copy, Debug, Default, Hash)]
struct Faults {
    /// A car process dies (crash-stop).
    crash: u8,
    /// A new process of a robot with no process up starts (crash-restart).
    restart: u8,
    /// A car process freezes (or is cut off), and may thaw later.
    freeze: u8,
    /// A second process of a robot that has one up starts.
    twin: u8,
    /// The station dies.
    station: u8,
    /// An attacker without the station's key hands a car a frame: a flash
    /// or a start it made, or a replay of a frame the station sent.
    attack: u8,
    /// An impostor of a robot comes up: a car process with the robot's
    /// name, the team's tables and everything said on the network, but its
    /// own identity key (not the one the robot enrolled). It answers the
    /// station's hello, and says status and events as that robot.
    impostor: u8,
    /// C2's machine is stolen: with C2's identity key, the attacker hands
    /// the station a frame that speaks for C1 (a give-up or a fenced
    /// status of C1's running process, signed with C2's key, on C1's keys
    /// or on C2's own). Not a fault of the run: the run must go on as if
    /// the frame never came.
    stolen: u8,
}

/// Where a running car is in its table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum At {
    /// Driving to step `k`'s vertex.
    Going,
    /// At a meeting, waiting for the other owners.
    Waiting,
    /// Serving (alone, or at a meeting).
    Serving,
}

#[derive(Clone, Debug, Hash)]
struct Run {
    plan: Plan,
    k: u16,
    at: At,
    since: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Life {
    Up,
    /// Frozen (or starved) since this tick.
    Frozen(u32),
    Dead,
    /// It ended by itself (plan over, idle limit).
    Exited,
}

#[derive(Clone, Debug, Hash)]
struct Proc<'m> {
    robot: usize,
    /// Which process of the robot (its boot key's seed).
    nth: u8,
    node: CarNode<'m>,
    run: Option<Run>,
    life: Life,
    /// What it said and the station has not heard yet, in order; `None`:
    /// its liveliness token went (it exited after saying the rest).
    up: VecDeque<Option<NodeOutput>>,
    /// Its token, as the station last heard of it.
    seen: bool,
    /// It acted (drove) since the last tick.
    moved: bool,
    /// It does not hold the robot's identity key.
    impostor: bool,
}

/// How the station's side ended.
#[derive(Clone, Debug, Hash, PartialEq, Eq)]
enum Ending {
    /// A flash of the team failed: nothing is started (`deploy` exits 1).
    NotStarted(String),
    NotReady,
    /// The judge's verdict, the cars it re-flashed, the unsafe services.
    Verdict(String, Vec<String>, usize),
}

#[derive(Clone, Debug, Hash)]
struct World<'m> {
    tick: u32,
    judge: Option<Judge<'m>>,
    ending: Option<Ending>,
    procs: Vec<Proc<'m>>,
    /// Ghost: every shared service a robot completed, `(robot, request,
    /// occurrence)`, once per time (one interrupted by a crash is not
    /// complete, and is done again at the same meeting).
    served: Vec<(usize, u16, u16)>,
    /// Ghost: meetings every owner has been at at once, with the processes
    /// that were there (each of them knows it may serve; a process that
    /// comes later must see every owner there again).
    ready: Vec<(u16, u16, Vec<u8>)>,
    /// Ghost: robots that did their whole plan.
    finished: Vec<usize>,
    /// Ghost: for each robot, the last process that acted on a plan, and a
    /// process that acted after a later one had (two of one name ran).
    actor: Vec<u8>,
    twice: Option<(usize, u8, u8)>,
    /// Frames the station sent (an attacker may replay them).
    heard: Vec<Vec<u8>>,
    /// Ghost: a robot whose flash the station addressed to an impostor's
    /// boot key (an impostor that would take it and run the robot's plan).
    fooled: Option<usize>,
    left: Faults,
    faulty: bool,
}

#[derive(Clone, Debug)]
enum Act {
    /// The clock ticks: the cars' and the station's timers.
    Tick,
    /// The next frame process `p` said reaches the station.
    ToStation(usize),
    /// Process `p`'s car makes progress on its table.
    Drive(usize),
    Crash(usize),
    Restart(usize),
    Freeze(usize),
    Thaw(usize),
    Twin(usize),
    /// An impostor of robot `.0` comes up.
    Impostor(usize),
    /// Forgery `.0` of the stolen car C2 reaches the station: 0 C1's
    /// give-up, 1 C1's fenced status, on C1's keys; 2 and 3 the same on
    /// C2's own keys.
    Stolen(usize),
    StationDies,
    /// Attack `.1` on process `.0`: 0 a flash made by another station, 1 a
    /// start made by another station, 2.. a replay of the station's frame
    /// `.1 - 2`.
    Attack(usize, usize),
}

struct Scenario {
    name: &'static str,
    task: &'static str,
    faults: Faults,
    /// Robots with two processes up when the team is flashed.
    twins_at_flash: Vec<usize>,
    /// The cars' fence, in ticks.
    fence: u32,
}

impl Scenario {
    fn new(name: &'static str, faults: Faults) -> Scenario {
        Scenario { name, task: "a H b", faults, twins_at_flash: Vec::new(), fence: FENCE }
    }
}

struct DeployModel<'m> {
    d: &'m Deployment,
    /// The attacker's deployment: same mission and tables, its own key.
    rogue: &'m Deployment,
    cfgs: &'m [CarConfig],
    /// The impostors' setups: each robot's, with an identity key of the
    /// attacker's.
    impostors: &'m [CarConfig],
    /// C2's identity key, as a thief of C2's machine holds it.
    c2_key: auth::CarKey,
    s: Scenario,
}

fn now(tick: u32) -> u64 {
    T0 + u64::from(tick) * TICK
}

fn secret(robot: usize, nth: u8) -> [u8; 32] {
    let mut s = [0u8; 32];
    s[0] = robot as u8 + 1;
    s[1] = nth + 1;
    s
}

impl<'m> DeployModel<'m> {
    fn steps(&self, robot: usize) -> &'m [Step] {
        &self.d.steps[robot]
    }

    /// Whether robot `r`'s liveliness token is on the network.
    fn present(w: &World<'_>, r: usize) -> bool {
        w.procs.iter().any(|p| {
            p.robot == r
                && match p.life {
                    Life::Up => true,
                    Life::Frozen(since) => w.tick - since < LEASE,
                    Life::Dead | Life::Exited => false,
                }
        })
    }

    /// The robots' tokens, to compare after the clock moved.
    fn presence(&self, w: &World<'_>) -> Vec<bool> {
        (0..self.cfgs.len()).map(|r| Self::present(w, r)).collect()
    }

    /// After process `p`'s life changed: liveliness to the station and the
    /// cars up, if robot `r`'s presence changed.
    fn liveliness(&self, w: &mut World<'m>, r: usize, was: bool) {
        let is = Self::present(w, r);
        if is == was {
            return;
        }
        let name = &self.cfgs[r].name;
        for p in w.procs.iter_mut().filter(|p| p.life == Life::Up) {
            p.node.on_alive(name, is);
        }
    }

    /// Process `i`'s token as the station hears of it: it tells the judge
    /// when robot `r`'s token appears or goes.
    fn station_sees(&self, w: &mut World<'m>, i: usize, seen: bool) {
        let r = w.procs[i].robot;
        let heard = |w: &World<'m>| w.procs.iter().any(|p| p.robot == r && p.seen);
        let was = heard(w);
        w.procs[i].seen = seen;
        let is = heard(w);
        if is != was {
            if let Some(j) = w.judge.as_mut() {
                j.handle(now(w.tick), Input::Alive { robot: r, present: is });
            }
            self.station_says(w);
        }
    }

    /// Moves what each node said into its queue to the station.
    fn collect(w: &mut World<'m>) {
        for p in &mut w.procs {
            while let Some(o) = p.node.poll_output() {
                if matches!(o, NodeOutput::Status(_) | NodeOutput::Event(_)) && p.life != Life::Dead
                {
                    p.up.push_back(Some(o));
                }
            }
        }
    }

    /// A new process of robot `r`, up (an impostor's, without the robot's
    /// identity key, if `impostor`).
    fn boot(&self, w: &mut World<'m>, r: usize, impostor: bool) {
        let was = Self::present(w, r);
        let nth = w.procs.iter().filter(|p| p.robot == r).count() as u8;
        let cfg = if impostor { &self.impostors[r] } else { &self.cfgs[r] };
        let mut node = CarNode::new(cfg, secret(r, nth), now(w.tick));
        for k in 0..self.cfgs.len() {
            if k != r && Self::present(w, k) {
                node.on_alive(&self.cfgs[k].name, true);
            }
        }
        w.procs.push(Proc {
            robot: r,
            nth,
            node,
            run: None,
            life: Life::Up,
            up: VecDeque::new(),
            seen: false,
            moved: false,
            impostor,
        });
        Self::collect(w);
        self.liveliness(w, r, was);
        let i = w.procs.len() - 1;
        self.station_sees(w, i, true);
    }

    /// The station asks robot `r` who it is: the boot keys of the
    /// processes up that answered.
    fn hello(&self, w: &mut World<'m>, r: usize) -> Vec<Vec<u8>> {
        let t = now(w.tick);
        let q = self.d.hello_request();
        let mut answers = Vec::new();
        for p in w.procs.iter_mut().filter(|p| p.robot == r && p.life == Life::Up) {
            answers.push(p.node.on_query(t, &q, false, None));
        }
        answers
    }

    /// `deploy::flash_one` on robot `r`: a hello, then the flash to the
    /// one process that answered, refused by a process that sees a twin.
    fn flash(
        &self,
        w: &mut World<'m>,
        r: usize,
        resume: Option<shared_proto::deploy::Resume>,
    ) -> rule_station::deployment::FlashOutcome {
        let t = now(w.tick);
        let answers = self.hello(w, r);
        let boot = match self.d.hello_answer(r, &answers) {
            Ok(b) => b,
            Err(o) => return o,
        };
        if w.procs.iter().any(|p| p.impostor && p.robot == r && secret(r, p.nth) == boot) {
            w.fooled = Some(r);
        }
        let req = self.d.flash_request(r, self.d.run, &boot, resume);
        if self.s.faults.attack > 0 {
            w.heard.push(req.clone());
        }
        let ups = w.procs.iter().filter(|p| p.robot == r && p.life == Life::Up).count();
        let mut replies = Vec::new();
        for p in w.procs.iter_mut().filter(|p| p.robot == r && p.life == Life::Up) {
            let running = p.run.as_ref().map(|run| (run.plan.hash(), run.k));
            replies.push(p.node.on_query(t, &req, ups > 1, running));
        }
        Self::collect(w);
        self.d.flash_answer(r, &boot, &req, &replies, Duration::ZERO)
    }

    /// Carries out what the judge says, until it says nothing more.
    fn station_says(&self, w: &mut World<'m>) {
        let t = now(w.tick);
        loop {
            let Some(o) = w.judge.as_mut().and_then(Judge::poll_output) else { return };
            match o {
                Output::Log(_) | Output::Light { .. } => {}
                Output::Control(b) => self.broadcast(w, vec![b]),
                Output::Abort(frames) => self.broadcast(w, frames),
                Output::Hello(r) => {
                    let answers = self.hello(w, r);
                    let boot = self.d.hello_answer(r, &answers).ok().map(|b| auth::boot_id(&b));
                    w.judge.as_mut().unwrap().handle(t, Input::Hello { robot: r, boot });
                }
                Output::Reflash(r, resume) => {
                    let outcome = self.flash(w, r, Some(resume));
                    w.judge.as_mut().unwrap().handle(t, Input::Flashed { robot: r, outcome });
                }
                Output::NotReady(_) => w.ending = Some(Ending::NotReady),
                Output::Replan(_) => panic!("the model runs without --grace and no operator"),
                Output::End(report) => {
                    w.ending = Some(Ending::Verdict(
                        report.verdict.to_string(),
                        report.reflashed,
                        report.safety_violations.len(),
                    ));
                }
            }
        }
    }

    fn broadcast(&self, w: &mut World<'m>, frames: Vec<Vec<u8>>) {
        for b in frames {
            if self.s.faults.attack > 0 && !w.heard.contains(&b) {
                w.heard.push(b.clone());
            }
            // A car acts on a control only at its next pass, after every
            // delivery of the tick: it may as well hear it now.
            for p in w.procs.iter_mut().filter(|p| p.life == Life::Up) {
                p.node.on_control(now(w.tick), &b);
            }
            Self::collect(w);
        }
    }

    /// The clock ticks: each car process's timers (a plan to start, an
    /// abort, its run and idle limits, its status), then the station's.
    fn tick(&self, w: &mut World<'m>) {
        let before = self.presence(w);
        w.tick += 1;
        let t = now(w.tick);
        for (r, was) in before.into_iter().enumerate() {
            self.liveliness(w, r, was);
        }
        for i in 0..w.procs.len() {
            w.procs[i].moved = false;
            if matches!(w.procs[i].life, Life::Frozen(since) if w.tick - since == LEASE) {
                self.station_sees(w, i, false);
            }
        }
        for i in 0..w.procs.len() {
            if w.procs[i].life != Life::Up {
                continue;
            }
            self.pass(w, i);
        }
        Self::collect(w);
        if let Some(j) = w.judge.as_mut() {
            j.tick(t);
        }
        self.station_says(w);
    }

    /// One pass of process `i`'s driver (`sim_hal::net::run_car`): a plan
    /// to start, or the running plan's fence, abort and run limit, and the
    /// status.
    fn pass(&self, w: &mut World<'m>, i: usize) {
        let t = now(w.tick);
        {
            let p = &mut w.procs[i];
            if p.run.is_some() && p.node.fenced(t) {
                p.node.finish(t, CarExit::Fenced);
                p.node.stand_by(t);
                p.run = None;
                return;
            }
            let mut exited = false;
            match p.run.as_mut() {
                None => match p.node.poll_idle(t) {
                    Idle::Run(plan) => {
                        p.node.begin(t, &plan);
                        let (k, at) = match plan.resume() {
                            Some(r) if r.arrived => (r.step, At::Going),
                            Some(r) => (r.step, At::Going),
                            None => (0, At::Going),
                        };
                        p.run = Some(Run { plan, k, at, since: w.tick });
                    }
                    Idle::TimedOut => exited = true,
                    Idle::Waiting => {}
                },
                Some(run) => {
                    if let Some(exit) = p.node.stop_asked(&run.plan) {
                        p.node.finish(t, exit);
                        exited = true;
                    } else if w.tick - run.since >= 12 {
                        p.node.finish(t, CarExit::GaveUp);
                        exited = true;
                    } else {
                        p.node.publish_status(t, false);
                    }
                }
            }
            if !exited {
                return;
            }
        }
        self.exit(w, i);
    }

    /// Process `i` ends by itself (`once`): its plan is over.
    fn exit(&self, w: &mut World<'m>, i: usize) {
        let r = w.procs[i].robot;
        let was = Self::present(w, r);
        w.procs[i].run = None;
        w.procs[i].life = Life::Exited;
        Self::collect(w);
        w.procs[i].up.push_back(None);
        self.liveliness(w, r, was);
    }

    /// The processes at meeting `(request, occurrence)`, if every owner has
    /// one waiting there now.
    fn all_at(&self, w: &World<'m>, request: u16, occurrence: u16) -> Option<Vec<u8>> {
        let owners = (0..self.cfgs.len()).filter(|&r| {
            self.steps(r).iter().any(|s| {
                matches!(s.action, Action::WaitAndLeave { request: q, occurrence: o, .. }
                    if q == request && o == occurrence)
            })
        });
        let mut procs = Vec::new();
        for r in owners {
            let at = w.procs.iter().position(|p| {
                p.robot == r
                    && p.life == Life::Up
                    && p.run.as_ref().is_some_and(|run| {
                        run.at == At::Waiting
                            && matches!(self.steps(r)[usize::from(run.k)].action,
                                Action::WaitAndLeave { request: q, occurrence: o, .. }
                                    if q == request && o == occurrence)
                    })
            })?;
            procs.push(at as u8);
        }
        Some(procs)
    }

    /// Whether process `i`'s car can make a step of progress in this tick.
    fn can_drive(&self, w: &World<'m>, i: usize) -> bool {
        let p = &w.procs[i];
        let Some(run) = p.run.as_ref().filter(|_| p.life == Life::Up && !p.moved) else {
            return false;
        };
        if run.plan.hash() != self.d.plan {
            return false;
        }
        match (run.at, self.steps(p.robot)[usize::from(run.k)].action) {
            (At::Going, _) => true,
            (At::Waiting, Action::WaitAndLeave { request, occurrence, peers }) => {
                Self::may_serve(w, i, request, occurrence, peers)
            }
            (At::Serving, Action::Serve { .. } | Action::WaitAndLeave { .. }) => true,
            _ => false,
        }
    }

    /// Whether process `i`, waiting at meeting `(request, occurrence)`,
    /// knows every owner was there at once, and none is known gone.
    fn may_serve(w: &World<'m>, i: usize, request: u16, occurrence: u16, peers: PeerSet) -> bool {
        let knows = w
            .ready
            .iter()
            .any(|(q, o, procs)| (*q, *o) == (request, occurrence) && procs.contains(&(i as u8)));
        knows && w.procs[i].node.absent(now(w.tick)).0 & peers.0 == 0
    }

    /// Process `i`'s car makes one step of progress; `None` if it cannot
    /// ([`DeployModel::can_drive`]).
    fn drive(&self, w: &mut World<'m>, i: usize) -> Option<()> {
        if !self.can_drive(w, i) {
            return None;
        }
        let t = now(w.tick);
        let r = w.procs[i].robot;
        let steps = self.steps(r);
        let run = w.procs[i].run.as_ref()?;
        let (k, at) = (run.k, run.at);
        let step = steps[usize::from(k)];
        let nth = w.procs[i].nth;
        w.procs[i].moved = true;
        if w.actor[r] > nth {
            w.twice.get_or_insert((r, w.actor[r], nth));
        }
        w.actor[r] = w.actor[r].max(nth);
        let mut said = Vec::new();
        let next_at = match (at, step.action) {
            (At::Going, a) => {
                said.push(Said::Progress(k, step.vertex));
                match a {
                    Action::None => None,
                    Action::Serve { request } => {
                        said.push(Said::Begin(request, None));
                        Some(At::Serving)
                    }
                    Action::WaitAndLeave { .. } => Some(At::Waiting),
                }
            }
            (At::Waiting, Action::WaitAndLeave { request, occurrence, .. }) => {
                said.push(Said::Begin(request, Some(occurrence)));
                Some(At::Serving)
            }
            (At::Serving, Action::Serve { request }) => {
                said.push(Said::End(request));
                None
            }
            (At::Serving, Action::WaitAndLeave { request, occurrence, .. }) => {
                said.push(Said::End(request));
                w.served.push((r, request, occurrence));
                None
            }
            _ => return None,
        };
        let last = usize::from(k) + 1 == steps.len();
        let (k, at) = match next_at {
            Some(a) => (k, a),
            None => (k + 1, At::Going),
        };
        let phase = match at {
            At::Going => Phase::Moving,
            At::Waiting => Phase::Meeting,
            At::Serving => Phase::Serving,
        };
        let p = &mut w.procs[i];
        let changed = p.node.firmware_said(
            t,
            said,
            FirmwareAt { step: k, phase, waiting: at == At::Waiting },
        );
        if next_at.is_none() && last {
            p.node.finish(t, CarExit::Done);
            w.finished.push(r);
            self.exit(w, i);
            return Some(());
        }
        p.node.publish_status(t, changed);
        let run = p.run.as_mut().unwrap();
        (run.k, run.at) = (k, at);
        if at == At::Waiting {
            if let Action::WaitAndLeave { request, occurrence, .. } = step.action {
                if let Some(procs) = self.all_at(w, request, occurrence) {
                    w.ready.push((request, occurrence, procs));
                }
            }
        }
        Self::collect(w);
        Some(())
    }

    /// The attacker's frames for process `p`: a flash of the rogue
    /// station sealed to its boot key, a start of the rogue station, and
    /// every frame the station sent.
    fn attack_frame(&self, w: &World<'m>, p: usize, which: usize) -> Option<(bool, Vec<u8>)> {
        match which {
            0 => {
                let answer = w.procs[p].node.clone().on_query(
                    now(w.tick),
                    &self.rogue.hello_request(),
                    false,
                    None,
                );
                let boot = self.rogue.hello_answer(w.procs[p].robot, &[answer]).ok()?;
                Some((
                    true,
                    self.rogue.flash_request(w.procs[p].robot, self.rogue.run, &boot, None),
                ))
            }
            1 => {
                let start = Control::Start {
                    plan: self.d.plan,
                    time_scale_milli: 1000,
                    light_cycle_ms: 8000,
                    lights_since_us: T0,
                };
                let stamp = Stamp { run: RUN, seq: u64::MAX - 1 };
                let plain =
                    Envelope { mission: self.d.mission_file, body: Body::Control(stamp, start) }
                        .to_vec();
                Some((false, auth::signed(&plain, &self.rogue.station)))
            }
            k => w.heard.get(k - 2).map(|f| (is_flash(self.d, f), f.clone())),
        }
    }
}

impl DeployModel<'_> {
    /// The stolen car C2's forgery `k` (see [`Act::Stolen`]): the robot
    /// whose keys it is put on, and the frame, about C1's latest process
    /// (its run, boot and next event number, all said in the clear).
    fn forgery(&self, w: &World<'_>, k: usize) -> Option<(usize, Vec<u8>)> {
        let c1 = w.procs.iter().rev().find(|p| p.robot == 0)?;
        let st = c1.node.status();
        let body = if k % 2 == 0 {
            Body::Event(shared_proto::deploy::Event {
                robot: 0,
                run: st.run,
                boot: st.boot,
                seq: st.next_event,
                at_us: now(w.tick),
                kind: shared_proto::deploy::EventKind::GaveUp { step: st.step },
            })
        } else {
            Body::Status(shared_proto::deploy::CarStatus { phase: Phase::Fenced, ..st })
        };
        let plain = Envelope { mission: self.d.mission_file, body }.to_vec();
        let frame = auth::car_signed(&plain, &self.c2_key, auth::Context::Report);
        Some((if k < 2 { 0 } else { 1 }, frame))
    }
}

fn is_flash(d: &Deployment, bytes: &[u8]) -> bool {
    auth::open_signed(bytes, &d.station.public())
        .ok()
        .and_then(|m| Envelope::decode(m, d.mission_file).ok())
        .is_some_and(|e| matches!(e.body, Body::Flash { .. }))
}

impl<'m> Model for DeployModel<'m> {
    type State = World<'m>;
    type Action = Act;

    fn init(&self) -> Vec<World<'m>> {
        let mut w = World {
            tick: 0,
            judge: None,
            ending: None,
            procs: Vec::new(),
            served: Vec::new(),
            ready: Vec::new(),
            finished: Vec::new(),
            actor: vec![0; self.cfgs.len()],
            twice: None,
            heard: Vec::new(),
            fooled: None,
            left: self.s.faults,
            faulty: false,
        };
        for r in 0..self.cfgs.len() {
            self.boot(&mut w, r, false);
            if self.s.twins_at_flash.contains(&r) {
                self.boot(&mut w, r, false);
            }
        }
        // `deploy`: flash every car, then watch the run.
        for r in 0..self.cfgs.len() {
            let outcome = self.flash(&mut w, r, None);
            if !matches!(outcome, rule_station::deployment::FlashOutcome::Accepted { .. }) {
                w.ending = Some(Ending::NotStarted(format!("{}: {outcome:?}", self.cfgs[r].name)));
                return vec![w];
            }
        }
        let mut judge = Judge::new(self.d, options(), now(0));
        for p in &w.procs {
            judge.handle(now(0), Input::Alive { robot: p.robot, present: true });
        }
        w.judge = Some(judge);
        vec![w]
    }

    fn actions(&self, w: &World<'m>, out: &mut Vec<Act>) {
        // A frame arrives within the tick it was sent in (in any order
        // between processes): the clock waits for the deliveries.
        let pending = w.procs.iter().any(|p| {
            matches!(p.life, Life::Up | Life::Exited) && !p.up.is_empty() && w.judge.is_some()
        });
        // And each car that can make progress makes one step of it in a
        // tick (its pace; waiting at a meeting is not progress).
        let driving = (0..w.procs.len()).any(|i| self.can_drive(w, i));
        if w.tick < HORIZON && !pending && !driving && !self.is_goal(w) {
            out.push(Act::Tick);
        }
        let station = w.judge.as_ref().is_some_and(|j| !j.is_done());
        for (i, p) in w.procs.iter().enumerate() {
            let reachable = matches!(p.life, Life::Up | Life::Exited);
            if reachable && !p.up.is_empty() && w.judge.is_some() {
                out.push(Act::ToStation(i));
            }
            if self.can_drive(w, i) {
                out.push(Act::Drive(i));
            }
            // An impostor may leave at any point (and its place be taken
            // by the robot's own new process).
            if p.life == Life::Up && (w.left.crash > 0 || p.impostor) {
                out.push(Act::Crash(i));
            }
            if p.life == Life::Up && w.left.freeze > 0 {
                out.push(Act::Freeze(i));
            }
            // It thaws once its token is gone (sooner, it was only slow).
            if matches!(p.life, Life::Frozen(since) if w.tick - since >= LEASE) {
                out.push(Act::Thaw(i));
            }
            if p.life == Life::Up && w.left.attack > 0 {
                for k in 0..2 + w.heard.len() {
                    out.push(Act::Attack(i, k));
                }
            }
        }
        for r in 0..self.cfgs.len() {
            let up = Self::present(w, r);
            if !up && w.left.restart > 0 {
                out.push(Act::Restart(r));
            }
            if !up && w.left.impostor > 0 {
                out.push(Act::Impostor(r));
            }
            if up && w.left.twin > 0 {
                out.push(Act::Twin(r));
            }
        }
        if station && w.left.station > 0 {
            out.push(Act::StationDies);
        }
        if station && w.left.stolen > 0 {
            for k in 0..4 {
                out.push(Act::Stolen(k));
            }
        }
    }

    fn next(&self, w: &World<'m>, a: &Act) -> Option<World<'m>> {
        let mut w = w.clone();
        let t = now(w.tick);
        match *a {
            Act::Tick => self.tick(&mut w),
            Act::ToStation(i) => {
                // What one pass of a car said arrives together.
                while let Some(o) = w.procs[i].up.pop_front() {
                    let robot = w.procs[i].robot;
                    let j = w.judge.as_mut()?;
                    match &o {
                        Some(NodeOutput::Status(b)) => {
                            j.handle(t, Input::Status { robot, bytes: b });
                        }
                        Some(NodeOutput::Event(b)) => j.handle(t, Input::Event { robot, bytes: b }),
                        Some(_) => {}
                        None => self.station_sees(&mut w, i, false),
                    }
                    self.station_says(&mut w);
                }
            }
            Act::Drive(i) => self.drive(&mut w, i)?,
            Act::Crash(i) => {
                if !w.procs[i].impostor {
                    w.left.crash -= 1;
                }
                w.faulty = true;
                let r = w.procs[i].robot;
                let was = Self::present(&w, r);
                let p = &mut w.procs[i];
                (p.life, p.run) = (Life::Dead, None);
                p.up.clear();
                self.liveliness(&mut w, r, was);
                self.station_sees(&mut w, i, false);
            }
            Act::Restart(r) | Act::Twin(r) => {
                if matches!(a, Act::Restart(_)) {
                    w.left.restart -= 1;
                } else {
                    w.left.twin -= 1;
                }
                w.faulty = true;
                self.boot(&mut w, r, false);
            }
            Act::Stolen(k) => {
                // The run goes on as if nothing came: `faulty` stays.
                w.left.stolen -= 1;
                let (on, frame) = self.forgery(&w, k)?;
                let j = w.judge.as_mut()?;
                if k % 2 == 0 {
                    j.handle(t, Input::Event { robot: on, bytes: &frame });
                } else {
                    j.handle(t, Input::Status { robot: on, bytes: &frame });
                }
                self.station_says(&mut w);
            }
            Act::Impostor(r) => {
                w.left.impostor -= 1;
                w.faulty = true;
                self.boot(&mut w, r, true);
            }
            Act::Freeze(i) => {
                w.left.freeze -= 1;
                w.faulty = true;
                w.procs[i].life = Life::Frozen(w.tick);
            }
            Act::Thaw(i) => {
                let r = w.procs[i].robot;
                let was = Self::present(&w, r);
                w.procs[i].life = Life::Up;
                // Its first pass, before it acts on anything.
                self.pass(&mut w, i);
                for k in 0..self.cfgs.len() {
                    if k != r {
                        let up = Self::present(&w, k);
                        w.procs[i].node.on_alive(&self.cfgs[k].name, up);
                    }
                }
                Self::collect(&mut w);
                self.liveliness(&mut w, r, was);
                self.station_sees(&mut w, i, true);
            }
            Act::StationDies => {
                w.left.station -= 1;
                w.faulty = true;
                w.judge = None;
            }
            Act::Attack(i, k) => {
                w.left.attack -= 1;
                w.faulty = true;
                let (flash, frame) = self.attack_frame(&w, i, k)?;
                let p = &mut w.procs[i];
                if flash {
                    let twin = false;
                    let running = p.run.as_ref().map(|run| (run.plan.hash(), run.k));
                    let _ = p.node.on_query(t, &frame, twin, running);
                } else {
                    p.node.on_control(t, &frame);
                }
                Self::collect(&mut w);
            }
        }
        Some(w)
    }

    fn fingerprint(&self, w: &World<'m>) -> u64 {
        let mut h = DefaultHasher::new();
        w.hash(&mut h);
        h.finish()
    }

    fn is_fault(&self, a: &Act) -> bool {
        !matches!(a, Act::Tick | Act::ToStation(_) | Act::Drive(_))
    }

    fn violation(&self, w: &World<'m>) -> Option<String> {
        let d = self.d;
        for p in &w.procs {
            let name = &self.cfgs[p.robot].name;
            if p.impostor && p.node.status().phase != Phase::Unflashed {
                return Some(format!("an impostor of {name} was flashed"));
            }
            if w.fooled == Some(p.robot) {
                return Some(format!("the station flashed an impostor of {name}"));
            }
            if let Some(run) = &p.run {
                let st = p.node.status();
                if run.plan.hash() != d.plan || st.run != RUN || st.robot as usize != p.robot {
                    return Some(format!(
                        "process {} of {name} runs plan {:016x} of run {:x}",
                        p.nth,
                        run.plan.hash(),
                        st.run
                    ));
                }
            }
        }
        if matches!(w.ending, Some(Ending::NotStarted(_)))
            && w.procs.iter().any(|p| p.run.is_some())
        {
            return Some("a car runs although the team was not started".to_owned());
        }
        if let Some((r, later, earlier)) = w.twice {
            return Some(format!(
                "process {earlier} of {} acted on the plan after process {later} had",
                self.cfgs[r].name
            ));
        }
        for (k, s) in w.served.iter().enumerate() {
            if w.served[..k].contains(s) {
                return Some(format!(
                    "{} served occurrence {} of request {} twice",
                    self.cfgs[s.0].name,
                    s.2 + 1,
                    d.mission.alphabet.names()[usize::from(s.1)]
                ));
            }
        }
        if let Some(Ending::Verdict(v, _, unsafe_services)) = &w.ending {
            if v == &Verdict::Satisfied.to_string() {
                let all = (0..self.cfgs.len()).all(|r| w.finished.contains(&r));
                if !all || *unsafe_services > 0 {
                    return Some(format!("satisfied, but finished only {:?}", w.finished));
                }
            }
            if !w.faulty && v != &Verdict::Satisfied.to_string() {
                return Some(format!("a run with no fault ended {v}"));
            }
        }
        None
    }

    /// The station has given its verdict (or is dead), and no car process
    /// up runs a plan: each left ends by its idle limit, as nothing can
    /// flash it any more.
    fn is_goal(&self, w: &World<'m>) -> bool {
        let station_done = w.judge.is_none() || w.ending.is_some();
        station_done && w.procs.iter().all(|p| p.life != Life::Up || p.run.is_none())
    }
}

/// The state bound (`RULE_MODEL_STATES` raises it for a longer run).
fn bound() -> usize {
    std::env::var("RULE_MODEL_STATES").ok().and_then(|s| s.parse().ok()).unwrap_or(1_000_000)
}

fn check(s: Scenario) -> Report<Act> {
    let d = deployment(s.task, [3; 32]);
    let rogue = deployment(s.task, [4; 32]);
    let cfgs: Vec<CarConfig> =
        (0..d.mission.robots.len()).map(|r| config(&d, r, s.fence)).collect();
    let name = s.name;
    let faults = s.faults;
    let impostors: Vec<CarConfig> = cfgs
        .iter()
        .map(|c| CarConfig {
            identity: shared_proto::auth::CarKey::from_secret([0xa7; 32]),
            // It says its status once (the station drops it: not signed
            // by the robot), not every tick: its chatter only multiplies
            // the interleavings.
            status_every: Duration::from_secs(3600),
            ..c.clone()
        })
        .collect();
    let c2_key = common::identity(&d.mission, 1);
    let m = DeployModel { d: &d, rogue: &rogue, cfgs: &cfgs, impostors: &impostors, c2_key, s };
    let r = explore(&m, bound());
    eprintln!(
        "{name} ({faults:?}): {} states, {} steps, depth {}, {:.2?}{}",
        r.states,
        r.edges,
        r.depth,
        r.elapsed,
        if r.complete { ", complete" } else { ", bounded" }
    );
    r
}

/// Safe, explored completely, and every run ends.
fn holds(s: Scenario) -> Report<Act> {
    let r = check(s);
    assert!(r.violation.is_none(), "{:?}", r.violation);
    assert!(r.complete, "bounded: raise RULE_MODEL_STATES");
    assert!(r.stranded.is_none(), "stranded: {:?}", r.stranded);
    r
}

/// Safe within the bound, and where explored completely, every run ends.
fn safe(s: Scenario) -> Report<Act> {
    let r = check(s);
    assert!(r.violation.is_none(), "{:?}", r.violation);
    assert!(r.stranded.is_none(), "stranded: {:?}", r.stranded);
    r
}

#[test]
fn a_run_with_no_fault_is_satisfied_on_every_interleaving() {
    holds(Scenario::new("fair", Faults::default()));
}

#[test]
fn a_car_that_crashes_and_restarts_anywhere_never_repeats_a_shared_service() {
    safe(Scenario::new("crash-restart", Faults { crash: 1, restart: 1, ..Faults::default() }));
}

#[test]
fn a_frozen_car_and_a_new_process_of_it_never_both_run() {
    let faults = Faults { freeze: 1, restart: 1, ..Faults::default() };
    safe(Scenario::new("freeze-restart", faults));
    // Without the fence, the thawed car goes on beside the process the
    // station gave its plan to: the checker finds it.
    let r = check(Scenario { fence: u32::MAX / 2, ..Scenario::new("no fence", faults) });
    let (why, trace) = r.violation.expect("a car with no fence is found");
    assert!(why.contains("acted on the plan after process"), "{why}");
    assert!(trace.iter().any(|a| matches!(a, Act::Freeze(_))), "{trace:?}");
}

#[test]
fn two_processes_of_one_name_at_the_flash_start_nothing_and_a_late_twin_never_runs() {
    holds(Scenario {
        twins_at_flash: vec![0],
        ..Scenario::new("twin at flash", Faults::default())
    });
    safe(Scenario::new("late twin", Faults { twin: 1, crash: 1, ..Faults::default() }));
}

#[test]
fn when_the_station_dies_anywhere_every_car_still_ends() {
    safe(Scenario::new("station dies", Faults { station: 1, ..Faults::default() }));
}

#[test]
fn an_impostor_in_a_crashed_car_s_place_is_never_flashed() {
    // The impostor comes up in the place of a car that crashed, at any
    // point, and may leave at any point. (With a restart of the robot's
    // own process after it left too, the check is 3.8 million states and
    // 5 minutes here: that the car itself then resumes is the process
    // test's, `tests/deploy.rs`.)
    safe(Scenario::new("impostor", Faults { crash: 1, impostor: 1, ..Faults::default() }));
}

#[test]
fn a_stolen_car_cannot_speak_for_the_other() {
    // Two forgeries of the stolen C2 at any points: the run is judged as
    // if they never came (satisfied: no fault of the run), with C1 never
    // taken for given up or fenced.
    holds(Scenario::new("stolen car", Faults { stolen: 2, ..Faults::default() }));
}

#[test]
fn frames_of_another_station_and_replays_never_make_a_car_act() {
    safe(Scenario::new("attacker", Faults { attack: 2, ..Faults::default() }));
}
