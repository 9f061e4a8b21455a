//! The station's judge of a deployed run, sans-IO: a state machine fed
//! with what the network delivers (liveliness changes, car frames, answers
//! to its own questions) and the wall clock, that answers with what to say
//! (signed controls and lights, questions to a car, log lines) and, at the
//! end, the verdict. `crate::deploy::monitor` is its zenoh driver; the tests below
//! drive it one state at a time, with no network.
//!
//! ```text
//!   Judge::new ──► arming ──(every car armed with the plan)──► running ──► End(report)
//!                    │                                           │
//!                    └──(opts.wait passes)──► NotReady(why)      ├─ Hello(car)   ─► Input::Hello
//!                                                                └─ Reflash(car) ─► Input::Flashed
//! ```
//!
//! What it believes: only car frames signed by the car's own identity key,
//! of the run and of the car's current process (boot), each event once and
//! in increasing number.
//! What it judges it hands to the run's verdict machine
//! ([`super::verdict::Referee`], the simulator's too): the events it
//! believes, each car down exactly while its liveliness token is gone (a
//! frozen car that comes back is the same process; a restarted one is
//! re-flashed from the progress it reported, kept across any number of
//! crashes), and when services ripen (held back until the other owners'
//! reports had time to come). Its own are the transport, the re-flashes,
//! the stages, a car that gave up and the time limit.

use std::collections::{BTreeMap, VecDeque};
use std::fmt::Write as _;
use std::hash::{Hash, Hasher};

use shared_proto::deploy::{
    Body, CarStatus, Control, Envelope, Event, EventKind, Light, Phase, Resume, Stamp,
};
use shared_proto::table::{Action, PeerSet};

use super::Verdict;
use super::verdict::{Finding, Referee, Ripe};
use super::{Deployment, FlashOutcome, MonitorOptions};
use crate::mission::VertexKind;
use crate::synthesis::replan::Progress;
use shared_proto::auth;
use sim_hal::node::{Budget, Keys};

/// What the network delivered to the station.
#[derive(Clone, Debug)]
pub enum Input<'a> {
    /// Robot `robot`'s liveliness token appeared (`present`) or went away.
    Alive {
        /// The robot.
        robot: usize,
        /// Whether its token is there.
        present: bool,
    },
    /// A frame on robot `robot`'s status key.
    Status {
        /// The robot whose key it came on.
        robot: usize,
        /// The frame.
        bytes: &'a [u8],
    },
    /// A frame on robot `robot`'s events key.
    Event {
        /// The robot whose key it came on.
        robot: usize,
        /// The frame.
        bytes: &'a [u8],
    },
    /// The answer to [`Output::Hello`]: the boot id of the one car process
    /// that answered, or `None` (no answer, several, a refusal).
    Hello {
        /// The robot asked.
        robot: usize,
        /// Its process's boot id.
        boot: Option<u64>,
    },
    /// The answer to [`Output::Reflash`].
    Flashed {
        /// The robot flashed.
        robot: usize,
        /// What it said.
        outcome: FlashOutcome,
    },
    /// A frame on the station's key: an operator's signed replan request
    /// ([`Body::Replan`]).
    Replan {
        /// The frame.
        bytes: &'a [u8],
    },
}

/// What the station is to do.
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    /// A progress line for the operator.
    Log(String),
    /// Publish this signed control on the mission's control key.
    Control(Vec<u8>),
    /// Publish this signed light on the key of intersection `chunk`
    /// (`Keys::chunk` of its name).
    Light {
        /// The intersection's key chunk.
        chunk: String,
        /// The signed frame.
        bytes: Vec<u8>,
    },
    /// Publish these signed aborts, a moment apart (a car that connects
    /// late must still hear one); each has its own stamp.
    Abort(Vec<Vec<u8>>),
    /// Ask robot `.0`'s car process who it is (a signed hello) and answer
    /// with [`Input::Hello`].
    Hello(usize),
    /// Re-flash robot `.0` with this resume point and answer with
    /// [`Input::Flashed`].
    Reflash(usize, Resume),
    /// The team was not flashed and on the network in time: why, naming
    /// each car that is not ready. The judge is done.
    NotReady(String),
    /// The run ended. The judge is done.
    End(MonitorReport),
    /// Robots are lost for good and the team has stopped: plan what is
    /// left of the task from this progress, for the others, and run that
    /// (`deploy`'s driver does). The judge is done.
    Replan(Box<Replanning>),
}

/// What a replan starts from ([`Output::Replan`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Replanning {
    /// The services done in this run, where each robot stopped, and every
    /// robot lost (earlier or now).
    pub progress: Progress,
    /// Why, in words.
    pub why: String,
    /// The run so far: its word (the services done), re-flashes, dropped
    /// frames and time; its verdict is `aborted`.
    pub report: MonitorReport,
}

/// The end of a monitored run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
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
    /// Cars lost for good, whose part was replanned for the others.
    pub lost: Vec<String>,
    /// Frames dropped as unauthenticated (forged, replayed, of another run).
    pub dropped: u64,
    /// Wall time from the start to the end, in seconds.
    pub seconds: f64,
}

/// What a judge has seen of its run ([`Judge::seen`]).
#[derive(Clone, Debug)]
pub struct Seen<'a> {
    /// The lights as last published: intersection, east-west green.
    pub lights: Vec<(u16, bool)>,
    /// What it believes of the run: every event believed, in the order
    /// believed; each robot's down periods; the team's word and the task's
    /// state along it.
    pub referee: &'a Referee<'a>,
}

/// How many events past a gap the judge holds for one car.
const EARLY_MAX: usize = 1024;

/// How many car signatures (status, events) the judge checks a budget
/// window (`sim_hal::node::BUDGET_WINDOW_US`) at most: 10,000 a second,
/// far above what a team of 64 says, and a bounded share of a core under
/// a flood of frames that look genuine.
const CAR_CHECKS: u32 = 1000;

/// How many operator's replan requests it checks a window at most (the
/// operator's tool says five).
const REPLAN_CHECKS: u32 = 20;

/// What the judge asked a car about, and waits for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
enum Asking {
    #[default]
    Nothing,
    /// Who it is, after its liveliness came back.
    Hello,
    /// To take its table again, resuming here.
    Flash(Resume),
    /// Nothing now: what answered did not prove it is the robot (an
    /// impostor, or a car with another key); who it is is asked again at
    /// this time (Unix µs) while a token is on the network.
    Again(u64),
}

/// How long after an answer that did not prove who it is the station asks
/// again, in µs.
const ASK_AGAIN_US: u64 = 1_000_000;

/// A car process's fence, as the station sees it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
enum Fence {
    /// It runs (or has not stopped by itself).
    #[default]
    Clear,
    /// It stopped its plan and waits for a flash.
    Stopped,
    /// It was flashed again; what it said before that flash (its
    /// `Fenced` status, its `Aborted` event) may still arrive, and is
    /// stale until it says something of the new run of its plan.
    Reflashed,
}

/// A car as the station sees it.
#[derive(Clone, Debug, Default, Hash)]
struct Watch {
    alive: bool,
    /// Its last authenticated status.
    status: Option<CarStatus>,
    /// The boot id of the car process that runs the plan, and the events'
    /// numbers taken from it.
    boot: Option<u64>,
    last_seq: Option<u32>,
    /// Events numbered past a gap, held until the gap is filled (at most
    /// [`EARLY_MAX`]).
    early: BTreeMap<u32, Event>,
    /// The highest `next_event` a current status of the process named:
    /// events below it that have not come are missing.
    named: u32,
    /// Since when events are missing, and when they were last asked for.
    gap: Option<(u64, u64)>,
    started: bool,
    /// Whether its process stopped the plan by itself (its fence).
    fence: Fence,
    /// It stopped its plan for a replan (its `Aborted` event, or a final
    /// status, came).
    halted: bool,
    asking: Asking,
    /// The last progress line shown.
    shown: Option<String>,
    /// It said an event that names what its table or the mission does
    /// not hold (said once in the log; each is counted as dropped).
    nonsense: bool,
}

impl Watch {
    /// The number of the next event to take from its process.
    fn next_seq(&self) -> u32 {
        self.last_seq.map_or(0, |l| l.wrapping_add(1))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Stage {
    /// Waiting for every car to be armed with the plan, until this time.
    Arming {
        until_us: u64,
    },
    Running,
    /// Robots are lost for good: the others were told to stop, and are
    /// waited for until this time, before the replan.
    Stopping {
        until_us: u64,
    },
    Ended,
}

/// The judge of one run. See the module's documentation. It clones, and
/// hashes its logical state (what it believes and has judged, not its
/// deployment and options), for model checking.
#[derive(Clone, Debug)]
pub struct Judge<'d> {
    d: &'d Deployment,
    opts: MonitorOptions,
    stage: Stage,
    cars: Vec<Watch>,
    dropped: u64,
    /// What is left of this window's checks of car signatures, and of
    /// operator's replan requests (a flood of frames that look genuine
    /// costs at most these many checks a window).
    checks: Budget,
    replan_checks: Budget,
    /// Frames dropped since the last line that said so, and when it was.
    unreported: u64,
    dropped_said_us: Option<u64>,
    out: VecDeque<Output>,
    /// When the run started (the start of the lights' cycle), Unix µs.
    t0_us: u64,
    /// The intersections: vertex and key chunk.
    intersections: Vec<(u16, String)>,
    light_state: BTreeMap<u16, bool>,
    cycle_ms: u64,
    scale_milli: u32,
    seq: u64,
    last_start_us: Option<u64>,
    last_lights_us: Option<u64>,
    /// The car processes last said to be on the network
    /// (`Control::Present`).
    last_present: Option<PeerSet>,
    reflashed: Vec<String>,
    /// What it believes of the run, and its verdict: the word, the task's
    /// state, each car's progress and down periods.
    referee: Referee<'d>,
    /// Robots lost for good before this run (a replan's): they have no
    /// part in it.
    gone: Vec<bool>,
    /// Robots found lost for good in this run, and why.
    losing: Vec<bool>,
    why_losing: String,
    /// The last stamp taken on the station's key.
    last_request: u64,
    /// The run judged: the deployment's, or (a separate `monitor`'s, whose
    /// deployment's run is 0) learnt from the first status tagged with a
    /// car key of it.
    run: u64,
}

impl Hash for Judge<'_> {
    fn hash<H: Hasher>(&self, h: &mut H) {
        (self.run, self.stage, &self.cars, self.dropped, self.out.len(), self.t0_us).hash(h);
        (&self.light_state, self.seq, self.last_start_us, self.last_lights_us).hash(h);
        (&self.referee, &self.reflashed).hash(h);
        // Left out: the budgets and the drop lines' pace (they matter
        // under floods, which the model checks send none of).
        (&self.gone, &self.losing, self.last_request, self.last_present).hash(h);
    }
}

impl<'d> Judge<'d> {
    /// A judge of deployment `d`, created at `now_us` (Unix µs): it waits
    /// up to `opts.wait` for every car to be armed with the plan. A judge
    /// of a deployment whose run is 0 (a separate `monitor`) learns the
    /// run from the first status tagged with a car key of it.
    pub fn new(d: &'d Deployment, opts: MonitorOptions, now_us: u64) -> Judge<'d> {
        let n = d.mission.robots.len();
        let intersections = d
            .mission
            .city
            .vertices()
            .filter(|&v| d.mission.city.kind(v) == VertexKind::Intersection)
            .map(|v| (v.to_u16(), Keys::chunk(d.mission.city.name(v), v.to_u16())))
            .collect();
        let cycle_ms = u64::try_from(opts.light_cycle.as_millis()).unwrap_or(u64::MAX);
        let scale_milli = (opts.time_scale * 1000.0).round().clamp(1.0, 1_000_000.0) as u32;
        let wait = u64::try_from(opts.wait.as_micros()).unwrap_or(u64::MAX);
        Judge {
            d,
            stage: Stage::Arming { until_us: now_us.saturating_add(wait) },
            cars: vec![Watch::default(); n],
            dropped: 0,
            checks: Budget::new(CAR_CHECKS),
            replan_checks: Budget::new(REPLAN_CHECKS),
            unreported: 0,
            dropped_said_us: None,
            out: VecDeque::new(),
            t0_us: now_us,
            intersections,
            light_state: BTreeMap::new(),
            cycle_ms: cycle_ms.clamp(100, 3_600_000),
            scale_milli,
            seq: 0,
            last_start_us: None,
            last_lights_us: None,
            last_present: None,
            reflashed: Vec::new(),
            referee: Referee::new(d.rules()),
            gone: vec![false; n],
            losing: vec![false; n],
            why_losing: String::new(),
            last_request: 0,
            run: d.run,
            opts,
        }
    }

    /// The judge of a run without the robots `gone` marks (lost for good
    /// before it, in a replan): they are neither waited for nor judged.
    pub fn without(mut self, gone: &[bool]) -> Judge<'d> {
        for (i, w) in self.cars.iter_mut().enumerate() {
            if gone.get(i).copied().unwrap_or(false) {
                self.gone[i] = true;
                self.referee.excuse(i);
                w.started = true;
            }
        }
        self
    }

    /// The next thing to do, in order.
    pub fn poll_output(&mut self) -> Option<Output> {
        self.out.pop_front()
    }

    /// Whether the judge has ended (a verdict, or the team not ready).
    pub fn is_done(&self) -> bool {
        self.stage == Stage::Ended
    }

    /// When, at the latest, the judge next needs [`Judge::tick`] if
    /// nothing arrives (Unix µs; `None` once it has ended): now when it
    /// has something to say; else the earliest of the end of the wait for
    /// the team, the next start or lights to repeat, the next change of a
    /// light, a gap to chase, a car to ask again, a service to ripen, a
    /// car past its grace and the run's time limit. A driver sleeps until
    /// then or until the network delivers something, as
    /// `robot_fw::Executor::poll_at` lets a board's run loop sleep.
    pub fn poll_at(&self, now_us: u64) -> Option<u64> {
        if !self.out.is_empty() {
            return Some(now_us);
        }
        let us = |d: std::time::Duration| u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        let hold = us(self.opts.hold_back);
        let patience = hold.saturating_mul(25);
        let gaps =
            self.cars.iter().filter_map(|w| w.gap).map(|(since, asked)| {
                asked.saturating_add(hold).min(since.saturating_add(patience))
            });
        match self.stage {
            Stage::Ended => None,
            Stage::Arming { until_us } => Some(until_us),
            Stage::Stopping { until_us } => gaps.chain([until_us]).min(),
            Stage::Running => {
                let mut at = self.t0_us.saturating_add(us(self.opts.timeout));
                let mut soon = |t: u64| at = at.min(t);
                if self.cars.iter().any(|w| !w.started) {
                    soon(self.last_start_us.map_or(now_us, |t| t.saturating_add(200_000)));
                }
                soon(self.last_lights_us.map_or(now_us, |t| t.saturating_add(1_000_000)));
                if let Some(t) = self.next_light_change(now_us) {
                    soon(t);
                }
                gaps.for_each(&mut soon);
                for w in &self.cars {
                    if let Asking::Again(t) = w.asking {
                        soon(t);
                    }
                }
                if let Some(t) = self.referee.ripens_at(now_us, hold, patience) {
                    soon(t);
                }
                if let Some(grace) = self.opts.grace {
                    (0..self.cars.len())
                        .filter(|&i| !self.referee.done(i))
                        .filter_map(|i| self.referee.down_since(i))
                        .for_each(|from| soon(from.saturating_add(us(grace))));
                }
                Some(at)
            }
        }
    }

    /// When the first intersection's light next changes, after `now_us`:
    /// the first time [`Judge::tick`] reads the simulated millisecond at
    /// which it changes (as `tick_running` reads the time).
    fn next_light_change(&self, now_us: u64) -> Option<u64> {
        let scale = self.opts.time_scale.max(1e-9);
        let sim_ms = (now_us.saturating_sub(self.t0_us) as f64 / 1000.0 * scale) as u64;
        let to_change = self
            .intersections
            .iter()
            .map(|&(v, _)| shared_proto::deploy::light_changes_in(v, sim_ms, self.cycle_ms))
            .min()?;
        let at_sim_ms = sim_ms.saturating_add(to_change) as f64;
        let at = self.t0_us.saturating_add((at_sim_ms * 1000.0 / scale).ceil() as u64);
        Some(at.max(now_us.saturating_add(1)))
    }

    /// The run it judges (see [`Deployment::run`]).
    pub fn run(&self) -> u64 {
        self.run
    }

    /// Frames dropped so far as unauthenticated.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// What the judge has seen so far, for a live view of the run
    /// ([`crate::deployment::view`]).
    pub fn seen(&self) -> Seen<'_> {
        Seen {
            lights: self.light_state.iter().map(|(&v, &ew)| (v, ew)).collect(),
            referee: &self.referee,
        }
    }

    /// Takes what the network delivered at `now_us`.
    pub fn handle(&mut self, now_us: u64, input: Input<'_>) {
        if self.stage == Stage::Ended {
            return;
        }
        match input {
            Input::Alive { robot, present } => self.on_alive(now_us, robot, present),
            Input::Status { robot, bytes } => self.on_status(now_us, robot, bytes),
            Input::Event { robot, bytes } => self.on_event(now_us, robot, bytes),
            Input::Hello { robot, boot } => self.on_hello(now_us, robot, boot),
            Input::Flashed { robot, outcome } => self.on_flashed(now_us, robot, outcome),
            Input::Replan { bytes } => self.on_replan_request(now_us, bytes),
        }
    }

    /// The wait-and-leave keys of the meetings where an owner waits on
    /// another that is there but that its own links no longer reach (its
    /// status: `Meeting` at that occurrence, waiting on that owner, which
    /// is among its `cut_off` peers; the other's status: at the same
    /// meeting), each with the waiting owner and those it cannot hear: the
    /// station passes their frames on to it (`deploy::monitor`), for
    /// presence is first-hand and their own frames are what it needs. Only a link that dropped
    /// costs a frame passed on. Empty while no owner waits on an owner
    /// there that it cannot hear.
    pub fn stuck_meetings(&self) -> Vec<(String, usize, PeerSet)> {
        let d = self.d;
        let at_meeting = |i: usize| -> Option<(u16, u16, CarStatus)> {
            let st = self.cars.get(i)?.status?;
            if !matches!(st.phase, Phase::Meeting | Phase::Serving) || st.plan != d.plan {
                return None;
            }
            match d.steps.get(i)?.get(usize::from(st.step))?.action {
                Action::WaitAndLeave { request, occurrence, .. } => Some((request, occurrence, st)),
                _ => None,
            }
        };
        let mut out: Vec<(String, usize, PeerSet)> = Vec::new();
        for i in 0..self.cars.len() {
            let Some((request, occurrence, st)) = at_meeting(i) else { continue };
            if st.phase != Phase::Meeting {
                continue;
            }
            let needed = (0..self.cars.len().min(64))
                .filter(|&j| {
                    st.waiting_on.contains(j)
                        && st.cut_off.contains(j)
                        && at_meeting(j).is_some_and(|(r, o, _)| (r, o) == (request, occurrence))
                })
                .fold(PeerSet::default(), PeerSet::with);
            if needed.0 == 0 {
                continue;
            }
            let name = d.request_name(request);
            let key = d.keys.sync(&Keys::chunk(name, request), occurrence);
            out.push((key, i, needed));
        }
        out
    }

    /// Lets time pass to `now_us`: the start, the lights, the word as it
    /// ripens, the verdict, the time limits.
    pub fn tick(&mut self, now_us: u64) {
        match self.stage {
            Stage::Ended => {}
            Stage::Arming { until_us } => self.tick_arming(now_us, until_us),
            Stage::Running => self.tick_running(now_us),
            Stage::Stopping { until_us } => self.tick_stopping(now_us, until_us),
        }
    }

    fn name(&self, i: usize) -> &'d str {
        self.d.name(i)
    }

    fn secs(&self, now_us: u64) -> f64 {
        now_us.saturating_sub(self.t0_us) as f64 / 1e6
    }

    fn log(&mut self, now_us: u64, line: impl std::fmt::Display) {
        let s = format!("{:7.2}s {line}", self.secs(now_us));
        self.out.push_back(Output::Log(s));
    }

    /// A stamp later than every earlier one: wall-clock microseconds,
    /// strictly increasing, so a later station process of the same run
    /// still stamps later than an earlier one.
    fn stamp(&mut self, now_us: u64) -> Stamp {
        self.seq = (self.seq + 1).max(now_us);
        Stamp { run: self.run, seq: self.seq }
    }

    fn on_alive(&mut self, now_us: u64, i: usize, present: bool) {
        let Some(w) = self.cars.get_mut(i) else { return };
        w.alive = present;
        if self.stage != Stage::Running || self.referee.done(i) {
            return;
        }
        let lost = self.referee.is_down(i);
        if !present && w.started && !lost {
            self.referee.went_down(i, now_us);
            let at = self.referee.reached(i).map_or("its start".to_owned(), |(k, v)| {
                format!("step {k} ({})", self.d.vertex_name(v))
            });
            self.log(
                now_us,
                format_args!("{} LOST (liveliness token gone) after {at}", self.name(i)),
            );
        } else if present && lost {
            // Back: the same process (it was frozen or cut off), or a new
            // one that needs its plan again. Down time ends now.
            self.referee.came_up(i, now_us);
            if w.asking == Asking::Nothing {
                w.asking = Asking::Hello;
                self.out.push_back(Output::Hello(i));
            }
        }
    }

    fn on_hello(&mut self, now_us: u64, i: usize, boot: Option<u64>) {
        let Some(w) = self.cars.get_mut(i) else { return };
        if w.asking != Asking::Hello {
            return;
        }
        w.asking = Asking::Nothing;
        if boot.is_some() && boot == w.boot && w.fence != Fence::Stopped {
            self.log(
                now_us,
                format_args!("{} is back (the same car process: it was unreachable)", self.name(i)),
            );
            return;
        }
        if !self.opts.reflash {
            let why = format!("{} restarted and re-flashing is off", self.name(i));
            self.end_aborting(now_us, Verdict::Aborted, why, false);
            return;
        }
        match self.resume_point(i) {
            Err(why) => self.end_aborting(now_us, Verdict::Aborted, why, true),
            Ok(r) => {
                self.cars[i].asking = Asking::Flash(r);
                self.out.push_back(Output::Reflash(i, r));
            }
        }
    }

    fn on_flashed(&mut self, now_us: u64, i: usize, outcome: FlashOutcome) {
        let Some(w) = self.cars.get_mut(i) else { return };
        let Asking::Flash(r) = w.asking else { return };
        w.asking = Asking::Nothing;
        match outcome {
            FlashOutcome::Accepted { boot, .. } => {
                // A new process numbers its events from 0; the same one
                // goes on from where it was (its earlier events stay old).
                if w.boot != Some(boot) {
                    (w.last_seq, w.named, w.gap) = (None, 0, None);
                    w.early.clear();
                }
                w.boot = Some(boot);
                if w.fence == Fence::Stopped {
                    w.fence = Fence::Reflashed;
                }
                self.reflashed.push(self.name(i).to_owned());
                self.log(
                    now_us,
                    format_args!(
                        "{} re-flashed: resuming at step {} ({}{})",
                        self.name(i),
                        r.step,
                        self.d.vertex_name(r.vertex),
                        if r.arrived { ", already there" } else { "" }
                    ),
                );
            }
            FlashOutcome::Unproven(n) => {
                // Not the robot: it gets nothing, and the run goes on
                // without it until the robot itself answers.
                w.asking = Asking::Again(now_us.saturating_add(ASK_AGAIN_US));
                self.log(
                    now_us,
                    format_args!(
                        "{}: {n} answer(s) to the station, none signed by its identity key (an impostor?): nothing sent; asking again",
                        self.name(i)
                    ),
                );
            }
            other => {
                let why = format!("{} restarted and its re-flash failed: {other}", self.name(i));
                self.end_aborting(now_us, Verdict::Aborted, why, false);
            }
        }
    }

    /// Counts a frame dropped (forged, replayed, a copy, of another run),
    /// and says how many at most once a second, as the cars do (a flood
    /// is one line a second, not one a frame).
    fn drop_frame(&mut self, now_us: u64) {
        self.dropped += 1;
        self.unreported += 1;
        if self.dropped_said_us.is_none_or(|t| now_us.saturating_sub(t) >= 1_000_000) {
            let n = std::mem::take(&mut self.unreported);
            self.dropped_said_us = Some(now_us);
            self.log(
                now_us,
                format_args!(
                    "dropped {n} frame(s) (not signed by their car, replayed, copies, or of another run)"
                ),
            );
        }
    }

    fn on_status(&mut self, now_us: u64, i: usize, bytes: &[u8]) {
        if i >= self.cars.len() {
            return;
        }
        let d = self.d;
        // Who the status says it is from is checked first, its signature
        // (by that robot) last and within the budget: a flood costs a
        // decoding a frame.
        let claimed = match d.claimed(bytes) {
            Some((Envelope { body: Body::Status(st), .. }, who, run, _))
                if usize::from(who) == i =>
            {
                Some((st, run))
            }
            _ => None,
        };
        let Some((st, run)) =
            claimed.filter(|_| self.checks.spend(now_us) && d.signed_by(i, bytes))
        else {
            self.drop_frame(now_us);
            return;
        };
        if self.run == 0 && run != 0 && st.plan == d.plan {
            // A separate monitor learns the run from a car's status of
            // this plan.
            self.run = run;
        }
        // Of this run; else a status of before a flash, or of another run.
        let tagged = (run == self.run).then_some(st);
        if let Stage::Arming { .. } = self.stage {
            match tagged {
                Some(st) => {
                    self.cars[i].status = Some(st);
                    self.cars[i].boot = Some(st.boot);
                }
                // Before a flash a car's status is a hint.
                None if st.phase == Phase::Unflashed => {
                    let w = &mut self.cars[i];
                    if w.status.is_none_or(|s| s.phase == Phase::Unflashed) {
                        w.status = Some(st);
                    }
                }
                None => self.drop_frame(now_us),
            }
            return;
        }
        let st = match tagged {
            // Said before an event already seen: what the car was then
            // (a `fenced` status of before a re-flash, behind the resumed
            // run's start) is no news, and no reason to act.
            Some(st) if self.cars[i].last_seq.is_some_and(|l| st.next_event <= l) => return,
            Some(st) if self.cars[i].boot == Some(st.boot) => st,
            // An earlier process's (it goes quiet).
            Some(_) => return,
            // A restarted car, not yet re-flashed.
            None if st.phase == Phase::Unflashed => st,
            None => {
                self.drop_frame(now_us);
                return;
            }
        };
        if st.phase != Phase::Unflashed {
            self.cars[i].status = Some(st);
        }
        let taking = self.taking_events();
        let w = &mut self.cars[i];
        if w.boot == Some(st.boot) && st.phase != Phase::Unflashed && taking {
            w.named = w.named.max(st.next_event);
            if w.next_seq() < w.named {
                self.note_gap(now_us, i);
            } else if matches!(st.phase, Phase::Done | Phase::Aborted) {
                // Its plan ended and nothing of it is missing: it may go.
                self.say_heard(now_us, i);
            }
        }
        if matches!(self.stage, Stage::Stopping { .. })
            && matches!(st.phase, Phase::Halted | Phase::Aborted | Phase::Done | Phase::Fenced)
        {
            self.cars[i].halted = true;
        }
        // The car stopped its plan by itself (its `Aborted` event may have
        // been lost while its links came back; its status says it again,
        // tagged, every period).
        let w = &mut self.cars[i];
        if st.phase == Phase::Fenced
            && w.boot == Some(st.boot)
            && w.started
            && !self.referee.done(i)
        {
            self.on_stopped(now_us, i);
        } else if w.fence == Fence::Reflashed && st.phase != Phase::Fenced {
            w.fence = Fence::Clear;
        }
        let line = progress_line(d, i, &st);
        // A car that finished and then dropped its table (`--once`) has
        // nothing more to say about this run.
        let after_done = self.referee.done(i) && st.phase == Phase::Unflashed;
        if !after_done && self.cars[i].shown.as_ref() != Some(&line) {
            self.log(now_us, &line);
            self.cars[i].shown = Some(line);
        }
    }

    /// Car `i`'s process stopped its plan by itself (its fence): it is to
    /// be flashed again from its progress.
    fn on_stopped(&mut self, now_us: u64, i: usize) {
        let w = &mut self.cars[i];
        if w.fence != Fence::Clear {
            return;
        }
        w.fence = Fence::Stopped;
        let ask = w.asking == Asking::Nothing;
        if ask {
            w.asking = Asking::Hello;
        }
        self.log(
            now_us,
            format_args!(
                "{} stopped its plan (frozen or starved past its fence, or its board restarted); flashing it again",
                self.name(i)
            ),
        );
        if ask {
            self.out.push_back(Output::Hello(i));
        }
    }

    /// Whether events are taken now: while the plan runs, and while the
    /// team stops for a replan.
    fn taking_events(&self) -> bool {
        matches!(self.stage, Stage::Running | Stage::Stopping { .. })
    }

    fn on_event(&mut self, now_us: u64, i: usize, bytes: &[u8]) {
        if i >= self.cars.len() || !self.taking_events() {
            return;
        }
        // What the event says is checked first, its signature last (and
        // within the budget): a flood costs a decoding a frame.
        let ev: Event = match self.d.claimed(bytes) {
            Some((Envelope { body: Body::Event(ev), .. }, who, run, _))
                if usize::from(who) == i && run == self.run =>
            {
                ev
            }
            _ => {
                self.drop_frame(now_us);
                return;
            }
        };
        let w = &self.cars[i];
        let next = w.next_seq();
        if w.boot != Some(ev.boot) || ev.seq < next || w.early.contains_key(&ev.seq) {
            // An earlier process's, or a replay (or a copy of one said
            // again).
            self.drop_frame(now_us);
            return;
        }
        if !self.checks.spend(now_us) || !self.d.signed_by(i, bytes) {
            self.drop_frame(now_us);
            return;
        }
        let w = &mut self.cars[i];
        if ev.seq > next {
            // Events are missing before it: it waits for them.
            if w.early.len() < EARLY_MAX {
                w.early.insert(ev.seq, ev);
            }
            self.note_gap(now_us, i);
            return;
        }
        let last =
            matches!(ev.kind, EventKind::Done | EventKind::Aborted | EventKind::GaveUp { .. });
        self.take_event(now_us, i, ev);
        // The events it held that now follow.
        self.take_held(now_us, i);
        let w = &mut self.cars[i];
        if w.early.is_empty() && w.next_seq() >= w.named {
            w.gap = None;
            if last || self.referee.done(i) {
                // Its last word, with nothing missing before it.
                self.say_heard(now_us, i);
            }
        }
    }

    /// Car `i`'s events are missing (some later one, or a status naming
    /// later ones, came): it is asked for them at once, and again each
    /// hold-back while they do not come ([`Judge::chase_gaps`]).
    fn note_gap(&mut self, now_us: u64, i: usize) {
        if self.cars[i].gap.is_none() {
            self.cars[i].gap = Some((now_us, 0));
            self.ask_again(now_us, i);
        }
    }

    /// Tells car `i` that every event it said up to its next one is here
    /// ([`Control::Heard`]): a car whose plan ended lingers until it hears
    /// it, to say again what the station asks for.
    fn say_heard(&mut self, now_us: u64, i: usize) {
        let d = self.d;
        let Ok(robot) = u8::try_from(i) else { return };
        let heard = Control::Heard { plan: d.plan, robot, next: self.cars[i].next_seq() };
        let stamp = self.stamp(now_us);
        self.out.push_back(Output::Control(d.signed(Body::Control(stamp, heard))));
    }

    fn ask_again(&mut self, now_us: u64, i: usize) {
        let d = self.d;
        let w = &mut self.cars[i];
        let from = w.next_seq();
        if let Some((_, asked)) = &mut w.gap {
            *asked = now_us;
        }
        let Ok(robot) = u8::try_from(i) else { return };
        let resend = Control::Resend { plan: d.plan, robot, from };
        let stamp = self.stamp(now_us);
        self.out.push_back(Output::Control(d.signed(Body::Control(stamp, resend))));
    }

    /// Asks again for missing events each hold-back; past the patience,
    /// what is missing is missing: the events held after the gap are
    /// taken (and the gap said).
    fn chase_gaps(&mut self, now_us: u64) {
        let hold = u64::try_from(self.opts.hold_back.as_micros()).unwrap_or(u64::MAX);
        let patience = hold.saturating_mul(25);
        for i in 0..self.cars.len() {
            let Some((since, asked)) = self.cars[i].gap else { continue };
            if now_us.saturating_sub(since) >= patience {
                let w = &mut self.cars[i];
                let from = w.next_seq();
                let to = w.early.keys().next().copied().unwrap_or(w.named).max(from);
                w.gap = None;
                w.last_seq = to.checked_sub(1).or(w.last_seq);
                if to > from {
                    self.log(
                        now_us,
                        format_args!(
                            "events #{from} to #{} of {} never came; going on without them",
                            to - 1,
                            self.name(i)
                        ),
                    );
                }
                self.take_held(now_us, i);
            } else if now_us.saturating_sub(asked) >= hold {
                self.ask_again(now_us, i);
            }
        }
    }

    /// Takes the events car `i` held that now follow in its order.
    fn take_held(&mut self, now_us: u64, i: usize) {
        while self.taking_events() {
            let w = &mut self.cars[i];
            let next = w.next_seq();
            let Some(ev) = w.early.remove(&next) else { break };
            self.take_event(now_us, i, ev);
        }
    }

    /// Takes car `i`'s next event, in its order.
    fn take_event(&mut self, now_us: u64, i: usize, ev: Event) {
        let stopping = matches!(self.stage, Stage::Stopping { .. });
        let fits = self.referee.take(i, ev.seq, ev.at_us, ev.kind);
        let w = &mut self.cars[i];
        w.last_seq = Some(ev.seq);
        if !fits {
            // Its number is taken (asking for it again would bring the
            // same), what it says is not.
            self.dropped += 1;
            if !std::mem::replace(&mut w.nonsense, true) {
                self.log(
                    now_us,
                    format_args!(
                        "{}'s event #{} names what its table or the mission does not hold ({:?}): dropped, as any such event of it",
                        self.name(i),
                        ev.seq,
                        ev.kind
                    ),
                );
            }
            return;
        }
        match ev.kind {
            EventKind::Started { .. } => {
                w.started = true;
                // The new run of a re-flashed process: what it says from
                // now on is current.
                if w.fence == Fence::Reflashed {
                    w.fence = Fence::Clear;
                }
            }
            EventKind::StepTimeout { step, vertex } => {
                let v = self.d.vertex_name(vertex);
                self.log(
                    now_us,
                    format_args!("{} step {step} to {v} overran its timeout", self.name(i)),
                );
            }
            EventKind::GaveUp { step } => {
                let why = format!(
                    "{} gave the plan up at step {step} (its run timeout; event #{} of {})",
                    self.name(i),
                    ev.seq,
                    self.name(i)
                );
                self.end_aborting(now_us, Verdict::Aborted, why, true);
            }
            // Stopped for a replan.
            EventKind::Aborted if stopping => w.halted = true,
            // Before the station's abort, a car aborts only when it fences
            // itself: it is to be flashed again, from its progress.
            EventKind::Aborted if !self.referee.done(i) => self.on_stopped(now_us, i),
            // What the referee took alone.
            EventKind::Aborted
            | EventKind::Reached { .. }
            | EventKind::ServiceStart { .. }
            | EventKind::ServiceEnd { .. }
            | EventKind::Done => {}
        }
    }

    fn tick_arming(&mut self, now_us: u64, until_us: u64) {
        let d = self.d;
        let armed =
            |w: &Watch| w.status.is_some_and(|s| s.plan == d.plan && s.phase == Phase::Armed);
        let gone = &self.gone;
        if self.cars.iter().enumerate().all(|(i, w)| gone[i] || armed(w)) {
            self.stage = Stage::Running;
            self.t0_us = now_us;
            self.out.push_back(Output::Log(format!(
                "{}: {} cars armed with plan {:016x}; starting (time x{})",
                d.mission.name,
                self.gone.iter().filter(|g| !**g).count(),
                d.plan,
                self.opts.time_scale
            )));
            self.tick_running(now_us);
            return;
        }
        if now_us < until_us {
            return;
        }
        let mut why = String::new();
        for (i, w) in self.cars.iter().enumerate().filter(|(i, w)| !gone[*i] && !armed(w)) {
            let state = match (w.alive, w.status) {
                (false, _) => "is not on the network".to_owned(),
                (true, None) => "has sent no status".to_owned(),
                (true, Some(s)) if s.plan != d.plan => {
                    format!("has not taken this plan ({})", s.phase)
                }
                (true, Some(s)) => format!("is {}", s.phase),
            };
            let sep = if why.is_empty() { "" } else { "; " };
            let _ = write!(why, "{sep}car {} {state}", d.name(i));
        }
        self.stage = Stage::Ended;
        self.out.push_back(Output::NotReady(format!(
            "the team is not ready after {:.1} s: {why} (run `rule-car` for each robot and `rule-station flash` first)",
            self.opts.wait.as_secs_f64()
        )));
    }

    fn tick_running(&mut self, now_us: u64) {
        let d = self.d;
        self.chase_gaps(now_us);
        for i in 0..self.cars.len() {
            let w = &mut self.cars[i];
            if matches!(w.asking, Asking::Again(t) if now_us >= t) {
                w.asking = if w.alive { Asking::Hello } else { Asking::Nothing };
                if w.alive {
                    self.out.push_back(Output::Hello(i));
                }
            }
        }
        // Start, repeated until every car has started (a put can precede a
        // subscriber's arrival); lights on change and every second.
        if self.cars.iter().any(|w| !w.started)
            && self.last_start_us.is_none_or(|t| now_us.saturating_sub(t) >= 200_000)
        {
            let start = Control::Start {
                plan: d.plan,
                time_scale_milli: self.scale_milli,
                light_cycle_ms: self.cycle_ms as u32,
                lights_since_us: self.t0_us,
            };
            let stamp = self.stamp(now_us);
            self.out.push_back(Output::Control(d.signed(Body::Control(stamp, start))));
            self.last_start_us = Some(now_us);
        }
        let sim_ms =
            (now_us.saturating_sub(self.t0_us) as f64 / 1000.0 * self.opts.time_scale) as u64;
        let refresh = self.last_lights_us.is_none_or(|l| now_us.saturating_sub(l) >= 1_000_000);
        for k in 0..self.intersections.len() {
            let v = self.intersections[k].0;
            let ew = shared_proto::deploy::light_east_west(v, sim_ms, self.cycle_ms);
            if refresh || self.light_state.get(&v) != Some(&ew) {
                self.light_state.insert(v, ew);
                let stamp = self.stamp(now_us);
                let bytes = d.signed(Body::Light(stamp, Light { vertex: v, east_west: ew }));
                let chunk = self.intersections[k].1.clone();
                self.out.push_back(Output::Light { chunk, bytes });
            }
        }
        // Who is on the network, as the station sees it, on each change and
        // with the lights: a car whose own link to a peer dropped goes on
        // taking it as there (the station passes their frames on).
        let alive = PeerSet(
            (0..self.cars.len().min(64))
                .filter(|&i| self.cars[i].alive && !self.gone[i])
                .fold(0, |m, i| m | 1 << i),
        );
        if refresh || self.last_present != Some(alive) {
            self.last_present = Some(alive);
            let stamp = self.stamp(now_us);
            let present = Control::Present { plan: d.plan, alive };
            self.out.push_back(Output::Control(d.signed(Body::Control(stamp, present))));
        }
        if refresh {
            self.last_lights_us = Some(now_us);
        }
        if self.past_grace(now_us) {
            return;
        }
        self.judge_word(now_us);
    }

    /// With `--grace`, a car down longer than the grace is lost for good:
    /// the team stops to replan without it. `true` if that began.
    fn past_grace(&mut self, now_us: u64) -> bool {
        let Some(grace) = self.opts.grace else { return false };
        let grace_us = u64::try_from(grace.as_micros()).unwrap_or(u64::MAX);
        let lost: Vec<usize> = (0..self.cars.len())
            .filter(|&i| {
                !self.referee.done(i)
                    && self
                        .referee
                        .down_since(i)
                        .is_some_and(|from| now_us.saturating_sub(from) >= grace_us)
            })
            .collect();
        if lost.is_empty() {
            return false;
        }
        let names: Vec<&str> = lost.iter().map(|&i| self.name(i)).collect();
        let why = format!(
            "{} lost for good (down longer than the grace of {:.1} s)",
            names.join(", "),
            grace.as_secs_f64()
        );
        self.begin_replan(now_us, &lost, why);
        true
    }

    /// An operator's replan request on the station's key: taken when the
    /// station signed it for this run and plan, later than the last.
    fn on_replan_request(&mut self, now_us: u64, bytes: &[u8]) {
        let d = self.d;
        // What the request says is checked before its signature (a flood
        // of requests of another run, plan or an old stamp costs no
        // verification), and only then the signature.
        let req = auth::split(bytes)
            .ok()
            .and_then(|(m, _)| Envelope::decode(m, d.mission_file).ok())
            .and_then(|env| match env.body {
                Body::Replan(stamp, req) => Some((stamp, req)),
                _ => None,
            });
        let n = self.cars.len();
        let Some((stamp, req)) = req
            .filter(|(stamp, req)| {
                stamp.run == self.run
                    && stamp.seq > self.last_request
                    && req.plan == d.plan
                    && req.drop.0 != 0
                    && (n >= 64 || req.drop.0 >> n == 0)
            })
            .filter(|_| self.replan_checks.spend(now_us))
            .filter(|_| auth::open_signed(bytes, &d.station.public()).is_ok())
        else {
            self.drop_frame(now_us);
            return;
        };
        self.last_request = stamp.seq;
        if self.stage != Stage::Running {
            return;
        }
        let lost: Vec<usize> = (0..n).filter(|&i| req.drop.contains(i) && !self.gone[i]).collect();
        if lost.is_empty() || (0..n).all(|i| self.gone[i] || req.drop.contains(i)) {
            self.log(now_us, "refused a replan request: it drops nobody left, or everybody");
            return;
        }
        let names: Vec<&str> = lost.iter().map(|&i| self.name(i)).collect();
        let why = format!("the operator dropped {}", names.join(", "));
        self.begin_replan(now_us, &lost, why);
    }

    /// Robots `lost` are lost for good: every car is told to stop (a halt
    /// of the plan: it then waits for a new table), and the judge waits for the others to stop
    /// before it hands over the replan.
    fn begin_replan(&mut self, now_us: u64, lost: &[usize], why: String) {
        if self.stage != Stage::Running {
            return;
        }
        for &i in lost {
            self.losing[i] = true;
        }
        let left: Vec<&str> = (0..self.cars.len())
            .filter(|&i| !self.gone[i] && !self.losing[i])
            .map(|i| self.name(i))
            .collect();
        self.log(
            now_us,
            format_args!("{why}: stopping the team to replan for {}", left.join(", ")),
        );
        self.why_losing = why;
        let frames = self.five(now_us, Control::Halt { plan: self.d.plan });
        self.out.push_back(Output::Abort(frames));
        let wait = u64::try_from(self.opts.flash_timeout.as_micros()).unwrap_or(u64::MAX);
        self.stage = Stage::Stopping { until_us: now_us.saturating_add(wait) };
    }

    /// Waiting for the team to stop for a replan: every car that is on
    /// the network and still has a part stops (its `Aborted` event or a
    /// final status), or the wait ends; a car still down then is lost
    /// too, one still running ends the run.
    fn tick_stopping(&mut self, now_us: u64, until_us: u64) {
        self.chase_gaps(now_us);
        let running: Vec<usize> = (0..self.cars.len())
            .filter(|&i| {
                let w = &self.cars[i];
                let stopped =
                    self.gone[i] || self.referee.done(i) || w.halted || self.referee.is_down(i);
                !stopped && (w.alive || !self.losing[i])
            })
            .collect();
        let down: Vec<usize> = (0..self.cars.len())
            .filter(|&i| {
                !self.gone[i] && !self.losing[i] && !self.referee.done(i) && self.referee.is_down(i)
            })
            .collect();
        if running.is_empty() && down.is_empty() {
            self.finish_replan(now_us);
            return;
        }
        if now_us < until_us {
            return;
        }
        if let Some(&i) = running.first() {
            let why = format!(
                "{} did not stop for the replan within {:.1} s",
                self.name(i),
                self.opts.flash_timeout.as_secs_f64()
            );
            self.end_aborting(now_us, Verdict::Aborted, why, true);
            return;
        }
        for i in down {
            self.losing[i] = true;
            self.log(now_us, format_args!("{} is still down: lost for good too", self.name(i)));
        }
        self.finish_replan(now_us);
    }

    /// The team has stopped: what it served, where each car stands, and
    /// who is lost, for the replan.
    fn finish_replan(&mut self, now_us: u64) {
        let d = self.d;
        let served = self.referee.served_so_far();
        let at = (0..self.cars.len())
            .map(|i| {
                self.referee
                    .reached(i)
                    .map(|(_, v)| crate::mission::Vertex::from_usize(usize::from(v)))
            })
            .collect();
        // A car process that is not on the network (lost, or one that
        // ended after its plan) cannot take a new table.
        let lost = (0..self.cars.len())
            .map(|i| self.gone[i] || self.losing[i] || !self.cars[i].alive)
            .collect();
        let progress = Progress { served: served.clone(), at, lost };
        let why = std::mem::take(&mut self.why_losing);
        let report = MonitorReport {
            verdict: Verdict::Aborted,
            reason: why.clone(),
            word: served.iter().map(|&s| d.mission.alphabet.name(s).to_owned()).collect(),
            accepted: false,
            safety_violations: self.referee.violation_texts(),
            reflashed: std::mem::take(&mut self.reflashed),
            lost: self.gone_names(),
            dropped: self.dropped,
            seconds: self.secs(now_us),
        };
        self.stage = Stage::Ended;
        self.out.push_back(Output::Replan(Box::new(Replanning { progress, why, report })));
    }

    /// The word, as it grows; each shared service checked once ripe; the
    /// verdict when everyone is done; the run's time limit.
    fn judge_word(&mut self, now_us: u64) {
        let d = self.d;
        let hold = u64::try_from(self.opts.hold_back.as_micros()).unwrap_or(u64::MAX);
        // While a car's events are missing, one of them may be a service
        // earlier than any pending, or an owner's arrival: nothing ripens
        // until they come or the judge gives them up
        // ([`Judge::chase_gaps`]). A shared service waits, past the hold,
        // until every owner's own events have caught up with it (its
        // reports of that meeting travel on its own key and may come later
        // than a peer's); never longer than the patience, after which
        // what is missing is missing.
        if self.cars.iter().all(|w| w.gap.is_none()) {
            let patience_us = hold.saturating_mul(25);
            self.referee.settle(Ripe::After { now_us, hold_us: hold, patience_us });
        }
        match self.referee.finding() {
            Some(f @ (Finding::Unsafe(_) | Finding::LeftTask(_))) => {
                let why = f.text(&self.referee);
                self.end_aborting(now_us, Verdict::Violated, why, true);
                return;
            }
            Some(f @ (Finding::Accepted | Finding::Rejected)) => {
                let why = f.text(&self.referee);
                self.end(now_us, f.verdict(), why);
                return;
            }
            None => {}
        }
        let limit = u64::try_from(self.opts.timeout.as_micros()).unwrap_or(u64::MAX);
        if now_us.saturating_sub(self.t0_us) >= limit {
            let waiting: Vec<String> = self
                .cars
                .iter()
                .enumerate()
                .filter(|&(i, _)| !self.referee.done(i))
                .map(|(i, w)| match w.status {
                    _ if self.referee.is_down(i) => format!("{} is down", d.name(i)),
                    Some(st) => progress_line(d, i, &st),
                    None => format!("{} has sent no status", d.name(i)),
                })
                .collect();
            let why = format!(
                "no verdict after {:.0} s: {}",
                self.opts.timeout.as_secs_f64(),
                waiting.join("; ")
            );
            self.end_aborting(now_us, Verdict::Timeout, why, false);
        }
    }

    /// Five signed copies of `control`, each with its own stamp (a car that
    /// connects late must still hear one).
    fn five(&mut self, now_us: u64, control: Control) -> Vec<Vec<u8>> {
        (0..5)
            .map(|_| {
                let stamp = self.stamp(now_us);
                self.d.signed(Body::Control(stamp, control))
            })
            .collect()
    }

    /// Ends the run: signed aborts for every car, a log line when `say`,
    /// and the report.
    fn end_aborting(&mut self, now_us: u64, verdict: Verdict, why: String, say: bool) {
        let frames = self.five(now_us, Control::Abort { plan: self.d.plan });
        self.out.push_back(Output::Abort(frames));
        if say {
            let label = if verdict == Verdict::Violated { "VIOLATED" } else { "ABORT" };
            self.log(now_us, format_args!("{label}: {why}"));
        }
        self.end(now_us, verdict, why);
    }

    fn gone_names(&self) -> Vec<String> {
        (0..self.cars.len())
            .filter(|&i| self.gone[i] || self.losing[i])
            .map(|i| self.name(i).to_owned())
            .collect()
    }

    fn end(&mut self, now_us: u64, verdict: Verdict, reason: String) {
        let report = MonitorReport {
            verdict,
            accepted: self.referee.accepted(),
            word: self.referee.word_names(),
            safety_violations: self.referee.violation_texts(),
            reason,
            reflashed: std::mem::take(&mut self.reflashed),
            lost: self.gone_names(),
            dropped: self.dropped,
            seconds: self.secs(now_us),
        };
        self.stage = Stage::Ended;
        self.out.push_back(Output::End(report));
    }

    /// Where car `i`, restarted, picks its plan up, from what it reported
    /// before it was lost; removes an interrupted private service from the
    /// word.
    fn resume_point(&mut self, i: usize) -> Result<Resume, String> {
        let d = self.d;
        let start = d.mission.robots[i].start.to_u16();
        // With the run's time scale and lights, as in its start.
        let (time_scale_milli, light_cycle_ms, lights_since_us) =
            (self.scale_milli, self.cycle_ms as u32, self.t0_us);
        let at = |step: u16, vertex: u16, arrived: bool| Resume {
            step,
            vertex,
            arrived,
            time_scale_milli,
            light_cycle_ms,
            lights_since_us,
        };
        let Some((k, v)) = self.referee.reached(i) else { return Ok(at(0, start, false)) };
        let next = at(k.saturating_add(1), v, false);
        let again = at(k, v, true);
        match d.steps[i].get(usize::from(k)).map(|s| s.action) {
            None | Some(Action::None) => Ok(next),
            Some(Action::Serve { .. } | Action::WaitAndLeave { .. }) if self.referee.ended(i) => {
                Ok(next)
            }
            Some(Action::Serve { .. }) => {
                // The interrupted service is done again from the start.
                self.referee.redo_service(i, k);
                Ok(again)
            }
            Some(Action::WaitAndLeave { request, occurrence, .. }) => {
                let begun: Vec<&str> = self
                    .referee
                    .begun(request, occurrence)
                    .into_iter()
                    .map(|r| d.name(r))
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
}

/// One car's progress in words.
pub(super) fn progress_line(d: &Deployment, i: usize, st: &CarStatus) -> String {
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
        Phase::Fenced => {
            "stopped (frozen, starved or board restarted), waiting for a flash".to_owned()
        }
        Phase::Halted => "halted for a replan".to_owned(),
    };
    let step = if st.step == u16::MAX { st.steps } else { st.step };
    format!("{} step {}/{} at {}: {what}", d.name(i), step, st.steps, d.vertex_name(st.vertex))
}

#[cfg(test)]
mod tests {
    //! The judge, one state at a time: a team's events made from its
    //! tables by a small scheduler of their own (meetings start when every
    //! owner is there), signed as the cars sign them, fed at the times they
    //! happen; faults inserted where a scenario puts them.

    use std::path::Path;
    use std::time::Duration;

    use shared_proto::auth::{self, CarKey, Context};
    use shared_proto::deploy::{Body, CarStatus, Control, Envelope, Event, EventKind, Phase};
    use shared_proto::table::Action;

    use super::{Input, Judge, MonitorReport, Output};
    use crate::deployment::{Deployment, FlashOutcome, MonitorOptions, Verdict};
    use crate::keys::Credentials;
    use crate::mission::Mission;
    use crate::task::Task;

    const T0: u64 = 1_800_000_000_000_000;
    const RUN: u64 = 0x5eed;

    fn deployment() -> Deployment {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/rule_city");
        let mission = Mission::load(&dir.join("mission.toml")).expect("mission");
        let task_path = dir.join("task.re");
        let src = Task::read(&task_path).expect("task");
        let task = Task::for_mission(&task_path, src, &mission).expect("task parses");
        let s = crate::synthesis::synthesize(&mission, &task, &Default::default()).expect("plans");
        let tables = s.robots.iter().map(|p| p.table.clone()).collect();
        let (creds, _) = Credentials::from_seed(&mission, 7);
        let mut d = Deployment::new(mission, &task, tables, &dir, creds).expect("deployment");
        d.run = RUN;
        d
    }

    fn opts() -> MonitorOptions {
        MonitorOptions { wait: Duration::from_secs(5), ..MonitorOptions::default() }
    }

    /// A car process: its robot, boot id and the number of its next event.
    #[derive(Clone, Copy)]
    struct Car {
        robot: u8,
        boot: u64,
        seq: u32,
    }

    /// The robots' identity keys of [`deployment`].
    fn identity(d: &Deployment, robot: u8) -> CarKey {
        let keys = Credentials::from_seed(&d.mission, 7).1;
        keys.get(usize::from(robot)).cloned().unwrap_or_else(|| CarKey::from_secret([robot; 32]))
    }

    fn tagged(d: &Deployment, car: Car, body: Body<'_>) -> Vec<u8> {
        let plain = Envelope { mission: d.mission_file, body }.to_vec();
        auth::car_signed(&plain, &identity(d, car.robot), Context::Report)
    }

    fn status(d: &Deployment, car: Car, phase: Phase) -> Vec<u8> {
        let st = CarStatus {
            robot: car.robot,
            run: d.run,
            boot: car.boot,
            plan: d.plan,
            phase,
            step: 0,
            steps: d.steps[usize::from(car.robot)].len() as u16,
            vertex: 0,
            waiting_on: Default::default(),
            next_event: car.seq,
            cut_off: Default::default(),
        };
        tagged(d, car, Body::Status(st))
    }

    fn event(d: &Deployment, car: &mut Car, at_us: u64, kind: EventKind) -> Vec<u8> {
        let ev = Event { robot: car.robot, run: d.run, boot: car.boot, seq: car.seq, at_us, kind };
        car.seq += 1;
        tagged(d, *car, Body::Event(ev))
    }

    /// What the judge said, up to now.
    fn drain(j: &mut Judge<'_>) -> Vec<Output> {
        std::iter::from_fn(|| j.poll_output()).collect()
    }

    fn report(outs: &[Output]) -> Option<&MonitorReport> {
        outs.iter().find_map(|o| match o {
            Output::End(r) => Some(r),
            _ => None,
        })
    }

    /// The team's events from its tables: each car drives a step in 1 s,
    /// serves in 0.5 s, and a meeting's service starts when its last owner
    /// arrives. Sorted by time.
    fn schedule(d: &Deployment, start: u64) -> Vec<(usize, u64, EventKind)> {
        crate::deployment::verdict::tests::schedule(&d.steps, start)
    }

    /// A judge with every car armed and the run started at `T0`.
    fn started<'d>(d: &'d Deployment, cars: &[Car]) -> Judge<'d> {
        let mut j = Judge::new(d, opts(), T0 - 1_000_000);
        for (i, c) in cars.iter().enumerate() {
            j.handle(T0 - 500_000, Input::Alive { robot: i, present: true });
            j.handle(T0 - 500_000, Input::Status { robot: i, bytes: &status(d, *c, Phase::Armed) });
        }
        j.tick(T0);
        let outs = drain(&mut j);
        assert!(
            outs.iter().any(|o| matches!(o, Output::Log(l) if l.contains("armed"))),
            "{outs:?}"
        );
        j
    }

    /// Feeds `events` up to the first arrival of an owner at a meeting;
    /// that car's token goes (LOST) and comes back, and the hello finds the
    /// same process (`is back`). The arrival's index, the car and its time.
    fn frozen_at_a_meeting_and_back(
        d: &Deployment,
        j: &mut Judge<'_>,
        cars: &mut [Car],
        events: &[(usize, u64, EventKind)],
    ) -> (usize, usize, u64) {
        let arrive = events
            .iter()
            .position(|&(i, _, e)| {
                matches!(e, EventKind::Reached { step, .. }
                    if matches!(d.steps[i][usize::from(step)].action, Action::WaitAndLeave { .. }))
            })
            .expect("a meeting");
        let (frozen, at, _) = events[arrive];
        let mut outs = feed(d, j, cars, &events[..=arrive]);
        j.handle(at + 1, Input::Alive { robot: frozen, present: false });
        outs.extend(drain(j));
        assert!(outs.iter().any(|o| matches!(o, Output::Log(l) if l.contains("LOST"))));
        j.handle(at + 2, Input::Alive { robot: frozen, present: true });
        assert_eq!(drain(j), vec![Output::Hello(frozen)]);
        j.handle(at + 3, Input::Hello { robot: frozen, boot: Some(cars[frozen].boot) });
        let back = drain(j);
        assert!(matches!(&back[..], [Output::Log(l)] if l.contains("is back")), "{back:?}");
        (arrive, frozen, at)
    }

    fn team(d: &Deployment) -> Vec<Car> {
        (0..d.steps.len()).map(|i| Car { robot: i as u8, boot: 100 + i as u64, seq: 0 }).collect()
    }

    /// Feeds the scheduled events (skipping those `skip` says) and ticks
    /// to past the hold-back; the outputs.
    fn feed(
        d: &Deployment,
        j: &mut Judge<'_>,
        cars: &mut [Car],
        events: &[(usize, u64, EventKind)],
    ) -> Vec<Output> {
        let mut outs = Vec::new();
        for &(i, at, kind) in events {
            let bytes = event(d, &mut cars[i], at, kind);
            j.handle(at, Input::Event { robot: i, bytes: &bytes });
            j.tick(at);
            outs.extend(drain(j));
            if j.is_done() {
                return outs;
            }
        }
        let last = events.last().map_or(T0, |e| e.1);
        j.tick(last + 1_000_000);
        outs.extend(drain(j));
        outs
    }

    #[test]
    fn the_start_and_the_lights_are_signed_and_stamped_later_each_time() {
        let d = deployment();
        let mut j = started(&d, &team(&d));
        j.tick(T0 + 1);
        j.tick(T0 + 2_000_000);
        let outs = drain(&mut j);
        let public = d.station.public();
        let mut last = 0;
        let (mut starts, mut presents) = (0, 0);
        for o in &outs {
            let bytes = match o {
                Output::Control(b) | Output::Light { bytes: b, .. } => b,
                _ => continue,
            };
            let inner = auth::open_signed(bytes, &public).expect("signed by the station");
            let stamp = match Envelope::decode(inner, d.mission_file).expect("decodes").body {
                Body::Control(s, Control::Start { plan, .. }) => {
                    assert_eq!(plan, d.plan);
                    starts += 1;
                    s
                }
                Body::Light(s, _) => s,
                Body::Control(s, Control::Present { plan, alive }) => {
                    assert_eq!((plan, alive.0), (d.plan, 0b11), "both cars are on the network");
                    presents += 1;
                    s
                }
                other => panic!("unexpected {other:?}"),
            };
            assert_eq!(stamp.run, RUN);
            assert!(stamp.seq > last, "stamps grow");
            last = stamp.seq;
        }
        assert!(starts >= 1, "the start is repeated until the cars start");
        assert!(presents >= 1, "who is on the network, said again each second");
        assert!(outs.iter().any(|o| matches!(o, Output::Light { .. })));
    }

    /// A judge woken only when it asks ([`Judge::poll_at`]) or when an
    /// event comes judges the run as one ticked all the time: satisfied,
    /// with every light change and start said; and ticked halfway to
    /// when it asked, it says nothing.
    #[test]
    fn a_judge_woken_only_when_it_asks_judges_the_run_alike_and_is_quiet_before() {
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let events = schedule(&d, T0);
        let (mut now, mut k, mut wakes) = (T0, 0, 0);
        let mut outs = Vec::new();
        while !j.is_done() {
            let due = j.poll_at(now).expect("it runs");
            assert!(due >= now, "{due} before {now}");
            if due >= now + 2 {
                let mut early = j.clone();
                early.tick(now + (due - now) / 2);
                let said = drain(&mut early);
                assert!(said.is_empty(), "at {}: {said:?}", now + (due - now) / 2);
            }
            match events.get(k) {
                Some(&(i, at, kind)) if at <= due => {
                    now = now.max(at);
                    let bytes = event(&d, &mut cars[i], at, kind);
                    j.handle(now, Input::Event { robot: i, bytes: &bytes });
                    k += 1;
                }
                _ => {
                    now = due;
                    wakes += 1;
                }
            }
            j.tick(now);
            outs.extend(drain(&mut j));
            assert!(wakes < 100_000, "woken {wakes} times");
        }
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
        // The lights changed as the time went: each intersection said
        // both colours, through wake-ups the judge asked for.
        let lights = outs.iter().filter(|o| matches!(o, Output::Light { .. })).count();
        assert!(lights > 20, "{lights} light frames in {wakes} wake-ups");
        assert!(wakes > 10, "{wakes}");
    }

    #[test]
    fn a_clean_run_is_satisfied_with_the_task_s_word() {
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let outs = feed(&d, &mut j, &mut cars, &schedule(&d, T0));
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
        assert!(r.accepted && !r.word.is_empty() && r.safety_violations.is_empty());
        assert_eq!(r.dropped, 0);
    }

    #[test]
    fn events_naming_what_the_mission_does_not_hold_are_dropped_and_the_run_goes_on() {
        // A car that signs what it likes (broken, or stolen): its events
        // name a vertex past the city, a request past the mission, a step
        // past its table. The station must not index with them (a vertex
        // was taken as it came and named later, which panicked): each is
        // counted, the first said, and the run is judged on the rest.
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let steps = d.steps[0].len() as u16;
        let vertices = d.mission.city.len() as u16;
        let requests = d.mission.alphabet.len() as u16;
        let mut events = schedule(&d, T0);
        let first = events.iter().position(|e| e.0 == 0 && e.1 > T0).unwrap();
        let at = events[first].1;
        // Said in this order (each goes in before the last).
        for kind in [
            EventKind::GaveUp { step: steps + 1 },
            EventKind::Started { step: u16::MAX },
            EventKind::Reached { step: 0, vertex: vertices },
            EventKind::Reached { step: steps, vertex: 0 },
            EventKind::ServiceStart { request: requests, occurrence: None },
            EventKind::ServiceStart { request: u16::MAX, occurrence: Some(u16::MAX) },
            EventKind::ServiceEnd { request: requests },
            EventKind::StepTimeout { step: 0, vertex: u16::MAX },
        ] {
            events.insert(first, (0, at, kind));
        }
        let outs = feed(&d, &mut j, &mut cars, &events);
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
        assert_eq!(r.dropped, 8, "{r:?}");
        let said: Vec<&String> = outs
            .iter()
            .filter_map(|o| match o {
                Output::Log(l) if l.contains("does not hold") => Some(l),
                _ => None,
            })
            .collect();
        assert_eq!(said.len(), 1, "{said:?}");
        assert!(said[0].contains(d.name(0)), "{said:?}");
        assert!(resends(&d, &outs).is_empty(), "their numbers were taken: nothing is missing");
    }

    /// The controls the judge said, each checked signed by the station.
    fn controls(d: &Deployment, outs: &[Output]) -> Vec<Control> {
        let public = d.station.public();
        outs.iter()
            .filter_map(|o| match o {
                Output::Control(b) => {
                    let inner = auth::open_signed(b, &public).expect("signed by the station");
                    match Envelope::decode(inner, d.mission_file).expect("decodes").body {
                        Body::Control(_, c) => Some(c),
                        _ => None,
                    }
                }
                _ => None,
            })
            .collect()
    }

    /// The resends the judge asked for: (robot, first number).
    fn resends(d: &Deployment, outs: &[Output]) -> Vec<(u8, u32)> {
        controls(d, outs)
            .into_iter()
            .filter_map(|c| match c {
                Control::Resend { plan, robot, from } => {
                    assert_eq!(plan, d.plan);
                    Some((robot, from))
                }
                _ => None,
            })
            .collect()
    }

    /// The team's scheduled events as its cars say them: robot, time,
    /// number and bytes.
    fn said(d: &Deployment) -> Vec<(usize, u64, u32, Vec<u8>)> {
        let mut cars = team(d);
        schedule(d, T0)
            .into_iter()
            .map(|(i, at, kind)| {
                let seq = cars[i].seq;
                (i, at, seq, event(d, &mut cars[i], at, kind))
            })
            .collect()
    }

    /// Feeds `said` but the events `lost` marks; a car asked to say its
    /// events again says those it said so far from the number asked (as
    /// [`sim_hal::node::CarNode`] does) when `answer`. The outputs and
    /// the resends asked.
    fn lossy_run(
        d: &Deployment,
        said: &[(usize, u64, u32, Vec<u8>)],
        lost: impl Fn(usize, u32) -> bool,
        answer: bool,
    ) -> (Vec<Output>, Vec<(u8, u32)>) {
        let mut j = started(d, &team(d));
        let (mut outs, mut asked) = (Vec::new(), Vec::new());
        let mut last = T0;
        for (k, (i, at, seq, bytes)) in said.iter().enumerate() {
            last = *at;
            if !lost(*i, *seq) {
                j.handle(*at, Input::Event { robot: *i, bytes });
            }
            j.tick(*at);
            let mut now = drain(&mut j);
            while let Some((robot, from)) = resends(d, &now).first().copied() {
                asked.push((robot, from));
                outs.append(&mut now);
                if !answer {
                    break;
                }
                for (r, _, s, b) in &said[..=k] {
                    if *r == usize::from(robot) && *s >= from {
                        j.handle(*at, Input::Event { robot: *r, bytes: b });
                    }
                }
                j.tick(*at);
                now = drain(&mut j);
            }
            outs.append(&mut now);
            if j.is_done() {
                return (outs, asked);
            }
        }
        // Time passes: the patience with what is missing runs out.
        for s in 1..=20 {
            j.tick(last + s * 1_000_000);
            let now = drain(&mut j);
            asked.extend(resends(d, &now));
            outs.extend(now);
        }
        (outs, asked)
    }

    /// The `Heard` controls the judge said: (robot, next event number).
    fn heards(d: &Deployment, outs: &[Output]) -> Vec<(u8, u32)> {
        controls(d, outs)
            .into_iter()
            .filter_map(|c| match c {
                Control::Heard { plan, robot, next } => {
                    assert_eq!(plan, d.plan);
                    Some((robot, next))
                }
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_car_whose_plan_is_done_is_told_when_every_event_of_it_is_here() {
        // A `--once` car lingers until it hears this: its last events,
        // lost on the way (a link that dropped), are asked for again while
        // it is still there to say them.
        let d = deployment();
        let said = said(&d);
        let count = |i: usize| said.iter().filter(|e| e.0 == i).count() as u32;
        let (outs, _) = lossy_run(&d, &said, |_, _| false, true);
        let mut heard = heards(&d, &outs);
        heard.sort();
        assert_eq!(heard, vec![(0, count(0)), (1, count(1))], "each car once, at its Done");
        // The car's events before its Done are lost: no `Heard` until the
        // resend brings them; then it says every number.
        let last = |i: usize| count(i) - 1;
        let lost = |i: usize, seq: u32| i == 1 && (last(1) - 3..last(1)).contains(&seq);
        let (outs, asked) = lossy_run(&d, &said, lost, true);
        assert_eq!(asked, vec![(1, last(1) - 3)]);
        let heard = heards(&d, &outs);
        assert!(heard.contains(&(1, count(1))), "{heard:?}");
        assert!(heard.iter().all(|&(r, n)| r != 1 || n == count(1)), "never short: {heard:?}");
        // Unanswered, the car is never told it may go.
        let (outs, _) = lossy_run(&d, &said, lost, false);
        assert!(heards(&d, &outs).iter().all(|&(r, _)| r != 1), "{:?}", heards(&d, &outs));
    }

    #[test]
    fn events_lost_on_the_way_are_asked_for_again_and_the_word_is_the_run_s() {
        let d = deployment();
        let said = said(&d);
        let (outs, asked) = lossy_run(&d, &said, |_, _| false, true);
        let clean = report(&outs).expect("a verdict").clone();
        assert_eq!(clean.verdict, Verdict::Satisfied, "{clean:?}");
        assert!(asked.is_empty(), "{asked:?}");
        // A link of the first car to serve dropped while it said its first
        // service and the events around it: they did not arrive.
        let (lossy, serve) = said
            .iter()
            .zip(schedule(&d, T0))
            .find(|(_, e)| matches!(e.2, EventKind::ServiceStart { .. }))
            .map(|((i, _, seq, _), _)| (*i, *seq))
            .expect("a service");
        let gap = serve.saturating_sub(1)..serve + 3;
        let lost = |i: usize, seq: u32| i == lossy && gap.contains(&seq);
        let (outs, asked) = lossy_run(&d, &said, lost, true);
        // The first event past the gap makes the judge ask for it, once.
        assert_eq!(asked, vec![(lossy as u8, gap.start)]);
        let r = report(&outs).expect("a verdict");
        assert_eq!((r.verdict, &r.word), (Verdict::Satisfied, &clean.word), "{r:?}");
        // Unanswered, it asks each hold-back; past its patience it goes on
        // without them and says so, and the run still ends.
        let (outs, asked) = lossy_run(&d, &said, lost, false);
        assert!(asked.len() > 3 && asked.iter().all(|&a| a == (lossy as u8, gap.start)));
        let never =
            format!("events #{} to #{} of {} never came", gap.start, gap.end - 1, d.name(lossy));
        let logs: Vec<&String> = outs
            .iter()
            .filter_map(|o| if let Output::Log(l) = o { Some(l) } else { None })
            .collect();
        assert!(logs.iter().any(|l| l.contains(&never)), "{logs:?}");
        assert!(report(&outs).is_some(), "{logs:?}");
    }

    #[test]
    fn a_meeting_whose_owners_are_there_but_wait_on_each_other_is_passed_on() {
        let d = deployment();
        let cars = team(&d);
        let mut j = started(&d, &cars);
        let (request, occurrence) = d.steps[0]
            .iter()
            .find_map(|s| match s.action {
                Action::WaitAndLeave { request, occurrence, .. } => Some((request, occurrence)),
                _ => None,
            })
            .expect("a meeting");
        let at = |i: usize, phase: Phase, waiting: u64, cut: u64| {
            let step = d.rules().meeting_step(i, request, occurrence).expect("both own it") as u16;
            let st = CarStatus {
                robot: i as u8,
                run: d.run,
                boot: cars[i].boot,
                plan: d.plan,
                phase,
                step,
                steps: d.steps[i].len() as u16,
                vertex: 0,
                waiting_on: shared_proto::table::PeerSet(waiting),
                next_event: 0,
                cut_off: shared_proto::table::PeerSet(cut),
            };
            tagged(&d, cars[i], Body::Status(st))
        };
        let key =
            d.keys.sync(&sim_hal::node::Keys::chunk(d.request_name(request), request), occurrence);
        // C1 waits for C2, which is still driving: nothing to pass on.
        j.handle(T0 + 1, Input::Status { robot: 0, bytes: &at(0, Phase::Meeting, 0b10, 0) });
        j.handle(T0 + 1, Input::Status { robot: 1, bytes: &at(1, Phase::Moving, 0, 0) });
        assert!(j.stuck_meetings().is_empty());
        // C2 is there too and C1 still waits for it, but hears it: nothing
        // to pass on (it will hear it directly).
        j.handle(T0 + 2, Input::Status { robot: 1, bytes: &at(1, Phase::Meeting, 0, 0) });
        assert!(j.stuck_meetings().is_empty());
        // C1's own link to C2 dropped: C2's frames are passed on, for as
        // long as C1 waits on it.
        j.handle(T0 + 3, Input::Status { robot: 0, bytes: &at(0, Phase::Meeting, 0b10, 0b10) });
        assert_eq!(j.stuck_meetings(), vec![(key, 0, shared_proto::table::PeerSet(0b10))]);
        j.handle(T0 + 4, Input::Status { robot: 0, bytes: &at(0, Phase::Meeting, 0, 0b10) });
        assert!(j.stuck_meetings().is_empty());
    }

    #[test]
    fn a_status_naming_events_that_did_not_come_has_them_asked_for() {
        let d = deployment();
        let cars = team(&d);
        let mut j = started(&d, &cars);
        j.tick(T0);
        drain(&mut j);
        // Its first three events were lost; its status says it said them.
        let ahead = Car { seq: 3, ..cars[1] };
        j.handle(T0 + 1, Input::Status { robot: 1, bytes: &status(&d, ahead, Phase::Moving) });
        assert_eq!(resends(&d, &drain(&mut j)), vec![(1, 0)]);
        // One comes: the rest are asked for, from the next.
        let mut c = cars[1];
        let first = event(&d, &mut c, T0 + 2, EventKind::Started { step: 0 });
        j.handle(T0 + 2, Input::Event { robot: 1, bytes: &first });
        j.tick(T0 + 300_000);
        assert_eq!(resends(&d, &drain(&mut j)), vec![(1, 1)]);
    }

    #[test]
    fn the_team_not_ready_names_each_car_and_why() {
        let d = deployment();
        let cars = team(&d);
        let mut j = Judge::new(&d, opts(), T0);
        j.handle(T0, Input::Alive { robot: 0, present: true });
        j.handle(T0, Input::Status { robot: 0, bytes: &status(&d, cars[0], Phase::Armed) });
        j.tick(T0 + 4_000_000);
        assert!(drain(&mut j).is_empty(), "still waiting within --wait");
        j.tick(T0 + 5_000_000);
        let outs = drain(&mut j);
        let [Output::NotReady(why)] = &outs[..] else { panic!("{outs:?}") };
        assert!(why.contains(&format!("car {} is not on the network", d.name(1))), "{why}");
        assert!(!why.contains(&format!("car {} ", d.name(0))), "{why}");
        assert!(j.is_done());
    }

    #[test]
    fn forged_replayed_and_foreign_events_are_dropped_and_counted() {
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let events = schedule(&d, T0);
        let serve = events
            .iter()
            .find(|e| matches!(e.2, EventKind::ServiceStart { .. }))
            .copied()
            .expect("a service");
        let (i, at, kind) = serve;
        // Signed by another robot (a stolen car speaking for this one),
        // and by a key of no robot.
        let ev = Event { robot: i as u8, run: RUN, boot: cars[i].boot, seq: 0, at_us: at, kind };
        let plain = Envelope { mission: d.mission_file, body: Body::Event(ev) }.to_vec();
        let forged = auth::car_signed(&plain, &identity(&d, 1 - i as u8), Context::Report);
        let stranger = auth::car_signed(&plain, &CarKey::from_secret([9; 32]), Context::Report);
        // On the other car's key; of an earlier process; naming robot 9.
        let mut elsewhere = cars[i];
        let wrong_key = event(&d, &mut elsewhere, at, kind);
        let mut stale = Car { boot: 1, ..cars[i] };
        let earlier = event(&d, &mut stale, at, kind);
        let mut ghost = Car { robot: 9, ..cars[i] };
        let nine = event(&d, &mut ghost, at, kind);
        for (robot, bytes) in [
            (i, &forged),
            (i, &stranger),
            (1 - i, &wrong_key),
            (i, &earlier),
            (i, &nine),
            (i, &plain),
        ] {
            j.handle(at, Input::Event { robot, bytes });
        }
        assert_eq!(j.dropped(), 6);
        // A replay of a believed event counts once.
        let first = event(&d, &mut cars[i], at, EventKind::Started { step: 0 });
        j.handle(at, Input::Event { robot: i, bytes: &first });
        j.handle(at, Input::Event { robot: i, bytes: &first });
        assert_eq!(j.dropped(), 7);
        j.tick(at + 10_000_000);
        let outs = drain(&mut j);
        assert!(report(&outs).is_none(), "nothing forged was believed: {outs:?}");
    }

    #[test]
    fn a_car_frozen_at_a_meeting_and_back_is_the_same_process_and_the_run_is_satisfied() {
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let events = schedule(&d, T0);
        // Frozen at the meeting; back before its peer arrives.
        let (arrive, _, _) = frozen_at_a_meeting_and_back(&d, &mut j, &mut cars, &events);
        let outs = feed(&d, &mut j, &mut cars, &events[arrive + 1..]);
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
        assert!(r.reflashed.is_empty());
    }

    /// The live view of a run read off the judge as it goes: every car's
    /// events as the schedule has them, the frozen car down and back up,
    /// the lights, the word equal to the verdict's, the task accepting only
    /// after its last letter.
    #[test]
    fn the_live_view_tells_the_run_as_the_judge_sees_it() {
        use super::super::view::LiveView;
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let mut view = LiveView::new(&d, T0 - 1_000_000);
        let page = view.page(&d, "live");
        assert!(page.contains(r#""live":true"#) && page.contains("new EventSource('events')"));
        let events = schedule(&d, T0);
        let mut told: Vec<serde_json::Value> = Vec::new();
        let (arrive, frozen, at) = frozen_at_a_meeting_and_back(&d, &mut j, &mut cars, &events);
        // Told once the token went and came back: both, at their times.
        told.extend(view.update(&d, &j.seen(), at + 3));
        let down = told.iter().find(|e| e["kind"] == "down").expect("down");
        let up = told.iter().find(|e| e["kind"] == "up").expect("up");
        assert!(down["t"].as_f64() <= up["t"].as_f64(), "{down} {up}");
        let outs = feed(&d, &mut j, &mut cars, &events[arrive + 1..]);
        let r = report(&outs).expect("a verdict").clone();
        told.extend(view.update(&d, &j.seen(), T0 + 100_000_000));
        told.push(view.end(&r, T0 + 100_000_000));
        let kinds = |k: &str| told.iter().filter(|e| e["kind"] == k).collect::<Vec<_>>();
        let reached = events.iter().filter(|e| matches!(e.2, EventKind::Reached { .. })).count();
        assert_eq!(kinds("reached").len(), reached);
        assert_eq!(kinds("done").len(), d.steps.len());
        let name = d.name(frozen);
        assert_eq!(
            told.iter()
                .filter(|e| e["car"] == name && (e["kind"] == "down" || e["kind"] == "up"))
                .map(|e| e["kind"].as_str().unwrap())
                .collect::<Vec<_>>(),
            ["down", "up"]
        );
        assert!(!kinds("light").is_empty());
        let word: Vec<&str> =
            kinds("word").iter().map(|e| e["request"].as_str().unwrap()).collect();
        assert_eq!(word, r.word.iter().map(String::as_str).collect::<Vec<_>>());
        let accepting: Vec<bool> = kinds("word").iter().map(|e| e["accepting"] == true).collect();
        assert_eq!(accepting.last(), Some(&true));
        assert!(accepting[..accepting.len() - 1].iter().all(|a| !a));
        assert_eq!(kinds("end")[0]["verdict"], "satisfied");
        // Times never run backwards within a car.
        for i in 0..d.steps.len() {
            let ts: Vec<f64> = told
                .iter()
                .filter(|e| e["car"] == d.name(i) && e["kind"] != "down" && e["kind"] != "up")
                .map(|e| e["t"].as_f64().unwrap())
                .collect();
            assert!(ts.windows(2).all(|w| w[0] <= w[1]), "{ts:?}");
        }
    }

    #[test]
    fn a_car_that_fenced_itself_is_flashed_again_where_it_was_even_if_its_event_was_lost() {
        // The model check's counterexample, on the station's side: a car
        // frozen past its lease stops its plan when it thaws (it may have
        // been replaced); its `Aborted` event is lost while its links come
        // back, and its tagged status says `fenced`. The station asks who
        // it is, and the same process is flashed again from its progress.
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let events = schedule(&d, T0);
        let (arrive, frozen, at) = frozen_at_a_meeting_and_back(&d, &mut j, &mut cars, &events);
        // A forged plain status changes nothing; the tagged one does.
        let plain = Envelope {
            mission: d.mission_file,
            body: Body::Status(CarStatus {
                robot: frozen as u8,
                run: 0,
                boot: cars[frozen].boot,
                plan: 0,
                phase: Phase::Fenced,
                step: 0,
                steps: 0,
                vertex: 0,
                waiting_on: Default::default(),
                next_event: cars[frozen].seq,
                cut_off: Default::default(),
            }),
        }
        .to_vec();
        j.handle(at + 4, Input::Status { robot: frozen, bytes: &plain });
        assert!(!drain(&mut j).iter().any(|o| matches!(o, Output::Hello(_))));
        let fenced = status(&d, cars[frozen], Phase::Fenced);
        j.handle(at + 5, Input::Status { robot: frozen, bytes: &fenced });
        let outs = drain(&mut j);
        assert!(outs.iter().any(|o| matches!(o, Output::Log(l) if l.contains("stopped its plan"))));
        assert!(outs.contains(&Output::Hello(frozen)), "{outs:?}");
        j.handle(at + 6, Input::Hello { robot: frozen, boot: Some(cars[frozen].boot) });
        let outs = drain(&mut j);
        let Some(Output::Reflash(r, resume)) = outs.last() else { panic!("{outs:?}") };
        assert_eq!(*r, frozen);
        let step = match events[arrive].2 {
            EventKind::Reached { step, .. } => step,
            _ => unreachable!(),
        };
        assert!(resume.arrived && resume.step == step, "{resume:?}");
        let boot = cars[frozen].boot;
        let outcome = FlashOutcome::Accepted {
            steps: d.steps[frozen].len() as u16,
            elapsed: Duration::ZERO,
            boot,
        };
        j.handle(at + 7, Input::Flashed { robot: frozen, outcome });
        // A `fenced` status it said before that flash, arriving after it,
        // is stale: no second hello (a second flash of the running car
        // would be refused as busy and abort the run).
        j.handle(at + 8, Input::Status { robot: frozen, bytes: &fenced });
        let outs = drain(&mut j);
        assert!(!outs.iter().any(|o| matches!(o, Output::Hello(_))), "{outs:?}");
        // Nor when it arrives after the resumed run's start, which the
        // station took first (statuses and events travel apart): the
        // status is older than that event.
        let started = event(&d, &mut cars[frozen], at + 9, EventKind::Started { step });
        j.handle(at + 9, Input::Event { robot: frozen, bytes: &started });
        j.handle(at + 10, Input::Status { robot: frozen, bytes: &fenced });
        let outs = drain(&mut j);
        assert!(!outs.iter().any(|o| matches!(o, Output::Hello(_))), "{outs:?}");
        let outs = feed(&d, &mut j, &mut cars, &events[arrive + 1..]);
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
        assert_eq!(r.reflashed, vec![d.name(frozen).to_owned()]);
    }

    /// The scheduled events up to the first shared service, fed; then its
    /// other owner's token goes. The events, the service's index, its
    /// first owner (`server`), its time, the other owner and the outputs.
    struct PeerGone {
        events: Vec<(usize, u64, EventKind)>,
        start: usize,
        server: usize,
        at: u64,
        peer: usize,
        outs: Vec<Output>,
    }

    fn peer_gone_at_first_shared_service(
        d: &Deployment,
        j: &mut Judge<'_>,
        cars: &mut [Car],
    ) -> PeerGone {
        let events = schedule(d, T0);
        let start = events
            .iter()
            .position(|e| matches!(e.2, EventKind::ServiceStart { occurrence: Some(_), .. }))
            .expect("a shared service");
        let (server, at, _) = events[start];
        let peer = 1 - server;
        let outs = feed(d, j, cars, &events[..start]);
        j.handle(at - 1, Input::Alive { robot: peer, present: false });
        PeerGone { events, start, server, at, peer, outs }
    }

    #[test]
    fn a_shared_service_while_an_owner_is_down_is_a_violation_naming_both() {
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let PeerGone { events, start, server, at, peer, mut outs } =
            peer_gone_at_first_shared_service(&d, &mut j, &mut cars);
        outs.extend(feed(&d, &mut j, &mut cars, &events[start..=start]));
        j.tick(at + 1_000_000);
        outs.extend(drain(&mut j));
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Violated, "{r:?}");
        let why = &r.safety_violations[0];
        assert!(why.contains(&format!("while {} was down", d.name(peer))), "{why}");
        assert!(why.contains(d.name(server)) && why.contains("event #"), "{why}");
        assert!(outs.iter().any(|o| matches!(o, Output::Abort(f) if f.len() == 5)));
    }

    #[test]
    fn an_owner_cut_off_from_the_station_that_serves_meanwhile_was_not_down() {
        // The peer's link to the station drops just before the shared
        // service (its token goes) and comes back after: its own events,
        // stamped in that time, say it served. The same process: no
        // violation, and the run is satisfied.
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let PeerGone { events, start, at, peer, mut outs, .. } =
            peer_gone_at_first_shared_service(&d, &mut j, &mut cars);
        let end = events
            .iter()
            .position(|e| e.0 == peer && matches!(e.2, EventKind::ServiceEnd { .. }) && e.1 > at)
            .expect("the peer's end of it");
        outs.extend(feed(&d, &mut j, &mut cars, &events[start..=end]));
        let back = events[end].1 + 1;
        j.handle(back, Input::Alive { robot: peer, present: true });
        assert_eq!(drain(&mut j), vec![Output::Hello(peer)]);
        j.handle(back, Input::Hello { robot: peer, boot: Some(cars[peer].boot) });
        outs.extend(feed(&d, &mut j, &mut cars, &events[end + 1..]));
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
        assert!(r.safety_violations.is_empty(), "{r:?}");
    }

    #[test]
    fn a_shared_service_before_an_owner_arrived_is_a_violation() {
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let events = schedule(&d, T0);
        // The first shared service, claimed by one owner before anyone
        // reached the meeting.
        let &(server, _, kind) = events
            .iter()
            .find(|e| matches!(e.2, EventKind::ServiceStart { occurrence: Some(_), .. }))
            .expect("a shared service");
        let mut outs = feed(&d, &mut j, &mut cars, &[(server, T0 + 10, kind)]);
        assert!(report(&outs).is_none(), "the other owners' events may be on their way");
        // Past the patience (25 hold-backs), what is missing is missing.
        j.tick(T0 + 10 + 25 * opts().hold_back.as_micros() as u64);
        outs.extend(drain(&mut j));
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Violated);
        assert!(r.reason.contains("before") && r.reason.contains("was there"), "{}", r.reason);
    }

    #[test]
    fn an_owner_s_arrival_that_reaches_the_station_late_is_no_violation() {
        // One owner's reports of the first meeting (its arrival and its
        // start of the service) travel slowly: they reach the station a
        // second after the other owners' starts, five hold-backs late.
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let events = schedule(&d, T0);
        let first = events
            .iter()
            .position(|e| matches!(e.2, EventKind::ServiceStart { occurrence: Some(_), .. }))
            .expect("a shared service");
        let (request, occurrence) = match events[first].2 {
            EventKind::ServiceStart { request, occurrence } => (request, occurrence),
            _ => unreachable!(),
        };
        // The owner whose start comes last in the schedule, and its reports
        // from its arrival at that meeting to its start.
        let late = events
            .iter()
            .rev()
            .find(|e| e.2 == EventKind::ServiceStart { request, occurrence })
            .unwrap()
            .0;
        let start = events
            .iter()
            .position(|e| e.0 == late && e.2 == EventKind::ServiceStart { request, occurrence })
            .unwrap();
        let arrival = events[events[..start].iter().rposition(|e| e.0 == late).unwrap()].1;
        // From its arrival on, each of its reports reaches the station a
        // second late (in order); everyone else's on time.
        let delay = 1_000_000;
        let mut delivery: Vec<(u64, (usize, u64, EventKind))> = events
            .iter()
            .map(|&e| (if e.0 == late && e.1 >= arrival { e.1 + delay } else { e.1 }, e))
            .collect();
        delivery.sort_by_key(|&(at, e)| (at, e.1));
        let mut outs = Vec::new();
        for (at, (i, stamp, kind)) in delivery {
            let bytes = event(&d, &mut cars[i], stamp, kind);
            j.handle(at, Input::Event { robot: i, bytes: &bytes });
            j.tick(at);
            outs.extend(drain(&mut j));
        }
        j.tick(T0 + 600_000_000);
        outs.extend(drain(&mut j));
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Satisfied, "{}", r.reason);
        assert!(r.safety_violations.is_empty(), "{:?}", r.safety_violations);
    }

    #[test]
    fn a_car_restarted_twice_resumes_from_its_reported_progress_both_times() {
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let events = schedule(&d, T0);
        // Crash car 0 right after it reaches a step with nothing to do
        // there, past its first steps.
        let crash = events
            .iter()
            .position(|&(i, _, e)| {
                i == 0
                    && matches!(e, EventKind::Reached { step, .. }
                    if step >= 2 && d.steps[0][usize::from(step)].action == Action::None)
            })
            .expect("a plain step of car 0");
        let EventKind::Reached { step, vertex } = events[crash].2 else { unreachable!() };
        let at = events[crash].1;
        feed(&d, &mut j, &mut cars, &events[..=crash]);
        let mut resumes = Vec::new();
        for (k, boot) in [(1u64, 200u64), (2, 300)] {
            j.handle(at + k * 10, Input::Alive { robot: 0, present: false });
            j.handle(at + k * 10 + 1, Input::Alive { robot: 0, present: true });
            let outs = drain(&mut j);
            assert_eq!(outs.last(), Some(&Output::Hello(0)), "{outs:?}");
            j.handle(at + k * 10 + 2, Input::Hello { robot: 0, boot: Some(boot) });
            let outs = drain(&mut j);
            let [Output::Reflash(0, r)] = outs[..] else { panic!("{outs:?}") };
            resumes.push(r);
            let accepted = FlashOutcome::Accepted { steps: 1, elapsed: Duration::ZERO, boot };
            j.handle(at + k * 10 + 3, Input::Flashed { robot: 0, outcome: accepted });
            let outs = drain(&mut j);
            assert!(matches!(&outs[..], [Output::Log(l)] if l.contains("re-flashed")), "{outs:?}");
            cars[0] = Car { robot: 0, boot, seq: 0 };
        }
        assert_eq!(resumes[0].step, step + 1);
        assert_eq!(resumes[0].vertex, vertex);
        assert_eq!(resumes[0], resumes[1], "the second crash resumes where the first did");
        // The third process goes on from there: the run is satisfied, and
        // an event of the second process (gone) is not believed.
        let mut gone = Car { robot: 0, boot: 200, seq: 5 };
        let stale = event(&d, &mut gone, at + 100, EventKind::Done);
        j.handle(at + 100, Input::Event { robot: 0, bytes: &stale });
        assert_eq!(j.dropped(), 1);
        let mut rest = vec![(0, at + 40, EventKind::Started { step: step + 1 })];
        rest.extend_from_slice(&events[crash + 1..]);
        let outs = feed(&d, &mut j, &mut cars, &rest);
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
        assert_eq!(r.reflashed, vec![d.name(0).to_owned(), d.name(0).to_owned()]);
    }

    #[test]
    fn a_car_restarted_inside_a_begun_shared_service_aborts_the_run_naming_it() {
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let events = schedule(&d, T0);
        let start = events
            .iter()
            .position(|e| matches!(e.2, EventKind::ServiceStart { occurrence: Some(_), .. }))
            .expect("a shared service");
        // Both owners began; the one that has not ended restarts.
        let both = start + 2;
        let (i, at, _) = events[both];
        feed(&d, &mut j, &mut cars, &events[..both]);
        j.handle(at, Input::Alive { robot: i, present: false });
        j.handle(at + 1, Input::Alive { robot: i, present: true });
        drain(&mut j);
        j.handle(at + 2, Input::Hello { robot: i, boot: Some(999) });
        let outs = drain(&mut j);
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Aborted);
        assert!(r.reason.contains("cannot be resumed") && r.reason.contains(d.name(i)), "{r:?}");
    }

    #[test]
    fn a_car_that_gives_up_ends_the_run_aborted_naming_it_and_its_step() {
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        let outs = feed(&d, &mut j, &mut cars, &[(1, T0 + 5, EventKind::GaveUp { step: 3 })]);
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Aborted);
        assert!(r.reason.contains(&format!("{} gave the plan up at step 3", d.name(1))), "{r:?}");
        // The aborts are the station's, for this plan, each stamped later.
        let Some(Output::Abort(frames)) = outs.iter().find(|o| matches!(o, Output::Abort(_)))
        else {
            panic!("{outs:?}")
        };
        let mut last = 0;
        for f in frames {
            let inner = auth::open_signed(f, &d.station.public()).expect("signed");
            let Body::Control(s, Control::Abort { plan }) =
                Envelope::decode(inner, d.mission_file).expect("decodes").body
            else {
                panic!("not an abort")
            };
            assert!(plan == d.plan && s.seq > last);
            last = s.seq;
        }
        assert!(j.is_done());
        j.tick(T0 + 100_000_000);
        assert!(drain(&mut j).is_empty(), "an ended judge says nothing more");
    }

    #[test]
    fn a_word_that_leaves_the_task_is_a_violation_naming_the_service() {
        let d = deployment();
        let mut cars = team(&d);
        let mut j = started(&d, &cars);
        // L5 first: no word of the task begins with it.
        let l5 = d.mission.alphabet.names().iter().position(|n| n == "L5").expect("L5") as u16;
        let owner =
            d.mission.distribution.owners(crate::automata::Symbol::new(usize::from(l5)).unwrap())
                [0];
        let kind = EventKind::ServiceStart { request: l5, occurrence: None };
        let outs = feed(&d, &mut j, &mut cars, &[(owner, T0 + 5, kind)]);
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Violated);
        assert!(r.reason.contains("left the task's language") && r.reason.contains("L5"), "{r:?}");
        assert!(r.safety_violations.is_empty());
    }

    #[test]
    fn no_verdict_in_time_is_a_timeout_naming_who_is_where() {
        let d = deployment();
        let cars = team(&d);
        let mut j = started(&d, &cars);
        j.handle(T0 + 10, Input::Alive { robot: 1, present: false });
        j.tick(T0 + 3_599_000_000);
        assert!(report(&drain(&mut j)).is_none());
        j.tick(T0 + 3_600_000_000);
        let outs = drain(&mut j);
        let r = report(&outs).expect("a verdict");
        assert_eq!(r.verdict, Verdict::Timeout);
        assert!(r.reason.contains(d.name(0)), "{r:?}");
    }
}
