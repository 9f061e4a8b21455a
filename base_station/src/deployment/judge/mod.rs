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
//!
//! The files: this one holds the types and the driver's interface
//! (`handle`, `tick`, `poll_output`, `seen`); `intake` the car frames and
//! their gaps; `recovery` a car lost and back, and its re-flash;
//! `beacons` the clock (start, lights, presence, `poll_at`); `replan` the
//! robots lost for good; `ending` the word as it ripens and the report.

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

    pub(super) fn name(&self, i: usize) -> &'d str {
        self.d.name(i)
    }

    pub(super) fn secs(&self, now_us: u64) -> f64 {
        now_us.saturating_sub(self.t0_us) as f64 / 1e6
    }

    pub(super) fn log(&mut self, now_us: u64, line: impl std::fmt::Display) {
        let s = format!("{:7.2}s {line}", self.secs(now_us));
        self.out.push_back(Output::Log(s));
    }

    /// A stamp later than every earlier one: wall-clock microseconds,
    /// strictly increasing, so a later station process of the same run
    /// still stamps later than an earlier one.
    pub(super) fn stamp(&mut self, now_us: u64) -> Stamp {
        self.seq = (self.seq + 1).max(now_us);
        Stamp { run: self.run, seq: self.seq }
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

mod beacons;
mod ending;
mod intake;
mod recovery;
mod replan;
#[cfg(test)]
mod tests;
