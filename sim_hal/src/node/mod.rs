//! The car node, sans-IO: one car process's side of the deployment
//! conversation (`docs/deployment.md`) as state machines with no network
//! in them. [`CarNode`] holds what lasts across plans (the boot key, the
//! plan's keys and stamps, the lights, the team's liveliness, the status
//! and events it says); [`PlanRun`] runs one accepted plan on the
//! simulated body with the `robot-fw` executor, or with the firmware on
//! the car's board behind its link (`sim_hal::qemu`): a table the car
//! accepts for its board comes out of [`CarNode::answer`] as
//! [`Answer::ToBoard`], the driver flashes it, and
//! [`CarNode::board_took`] says the car's reply from what the board said.
//! They are fed bytes that arrived (table queries, controls, lights, wait-and-leave frames,
//! liveliness changes) and the wall clock in Unix microseconds, and queue
//! what to say ([`NodeOutput`]). `sim_hal::net::run_car` (feature `zenoh`)
//! is their driver: it moves bytes between zenoh and these machines, and
//! sleeps between passes.
//!
//! The files: this one holds the types and what lasts across plans;
//! `keys` the key expressions; `flash` hellos, flashes and the plan held;
//! `controls` the station's controls, lights and presence; `outbox` the
//! status and events a car says; `run` the plan run ([`PlanRun`]).
//!
//! ```text
//!            on_query (hello, flash)              on_control: Start
//! Unflashed ──────────────────────────► Armed ───────────────────────► running (PlanRun)
//!     ▲          on_query with a resume point ─────────────────────────►   │ tick: Done, GaveUp,
//!     └──────────── forget_plan (after the linger) ◄──────── finish ◄──────┘ on_control: Abort
//! ```

use std::collections::{BTreeMap, VecDeque};
use std::fmt;
use std::hash::{Hash, Hasher};
use std::time::Duration as WallDuration;

use nalgebra::Point2;
use robot_fw::Executor;
use robot_fw::executor::State;
use robot_fw::run::{perform, run_once};
use robot_fw::time::Instant;
use shared_proto::auth::{self, CarKey, CarPublic, Context, StationPublic};
use shared_proto::deploy::{
    Body, CarStatus, Control, DecodeError, Envelope, Event, EventKind, FlashReply, HelloReply,
    LIGHT_CYCLE_MS, Light, Phase, Refusal, Resume, Stamp, TIME_SCALE_MILLI, light_east_west,
};
use shared_proto::sync::SyncMessage;
use shared_proto::table::{PeerSet, StrategyTable, TableError};

use crate::car::{CarIo, Report};
use crate::chassis::{Chassis, green_for_axis};
use crate::qemu::{QemuCar, QemuError, timings};
use crate::spec::{Kind, WorldSpec};
use crate::world::layout;
use shared_proto::link::FlashError;

/// The sender of a signed wait-and-leave frame of plan `plan` (its hash),
/// read without checking its signature: `None` for a frame that does not
/// decode, or is of another plan. The cars and the station's relay read it
/// so.
pub fn sync_sender(bytes: &[u8], plan: u64) -> Option<usize> {
    let (frame, _) = auth::split(bytes).ok()?;
    let m = SyncMessage::decode(frame).ok()?;
    (m.mission == plan).then_some(usize::from(m.sender))
}

/// How many of its run's latest event frames a car keeps to say again
/// ([`Control::Resend`]): a plan says two to four events a step, so this
/// is every event of a plan of a thousand steps.
pub const EVENT_LOG: usize = 4096;

/// How many event frames a car says again for one [`Control::Resend`].
pub const RESEND_MAX: usize = 64;

/// How often the station says [`Control::Present`] while a plan runs, in
/// its µs: a car takes a peer it lost as still there from the second
/// `Present` naming it, at least this much later than the first.
pub const PRESENT_EVERY_US: u64 = 1_000_000;

/// How long a car trusts the station's last [`Control::Present`].
pub const PRESENT_FOR_US: u64 = 2_500_000;

/// The longest a car whose plan ended waits for the station to say it
/// holds every event of the run ([`Control::Heard`]) before it goes on
/// (or exits, `--once`): a station that is gone says nothing.
pub const LINGER_MAX: WallDuration = WallDuration::from_secs(5);

/// The window of the budgets of signature checks, in µs.
pub const BUDGET_WINDOW_US: u64 = 100_000;

/// How many signatures of the station a car checks a window at most, on
/// the control key and on the lights' keys each (2,000 a second; the
/// station says a few a second).
pub const STATION_CHECKS: u32 = 200;

/// How many signatures of wait-and-leave frames a car checks a window at
/// most (4,000 a second; each peer at a meeting says 5 a second).
pub const SYNC_CHECKS: u32 = 400;

/// A budget of work a window of time: a flood of frames that look
/// genuine costs at most this many checks of a signature a window, so a
/// pass of a loop stays short whatever arrives (what is past the budget
/// is dropped and counted). Time is given, never read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    per_window: u32,
    window_us: u64,
    used: u32,
}

impl Budget {
    /// A budget of `per_window` a [`BUDGET_WINDOW_US`].
    pub const fn new(per_window: u32) -> Budget {
        Budget { per_window, window_us: 0, used: 0 }
    }

    /// Spends one at `now_us`: `false` when this window's are spent.
    pub fn spend(&mut self, now_us: u64) -> bool {
        if now_us.saturating_sub(self.window_us) >= BUDGET_WINDOW_US || now_us < self.window_us {
            (self.window_us, self.used) = (now_us, 0);
        }
        if self.used >= self.per_window {
            return false;
        }
        self.used += 1;
        true
    }
}

/// A network failure, or a name that cannot be a key.
#[derive(Debug)]
pub struct NetError(pub String);

impl fmt::Display for NetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NetError {}

/// One car process's setup.
#[derive(Clone, Debug)]
pub struct CarConfig {
    /// The car's name.
    pub name: String,
    /// Its robot index in the mission.
    pub robot: u8,
    /// The hash of the mission file it loaded.
    pub mission: u64,
    /// The station's public key: the car acts only on what it signed.
    pub station: StationPublic,
    /// The robot's identity key (`rule-station enroll`): it signs
    /// everything the car says.
    pub identity: CarKey,
    /// The mission's keys.
    pub keys: Keys,
    /// The city, the requests and the team (tables unused).
    pub world: WorldSpec,
    /// Its speed in m/s.
    pub speed: f64,
    /// Time from being in front of a lot to being parked (simulated).
    pub park: robot_fw::time::Duration,
    /// The firmware's timings (simulated).
    pub executor: robot_fw::Config,
    /// The loop period, in wall time.
    pub tick: WallDuration,
    /// Status is published on change and at least this often.
    pub status_every: WallDuration,
    /// Exit after one plan ends (done or aborted) instead of waiting for
    /// the next flash.
    pub once: bool,
    /// Exit if no plan starts within this long (of the start, or of the
    /// end of the last plan).
    pub idle_limit: Option<WallDuration>,
    /// Give a plan up after this long, in wall time.
    pub run_limit: Option<WallDuration>,
    /// After a plan ends, keep publishing the final status this long before
    /// the next plan (or the exit), so watchers see it; and on, up to
    /// [`LINGER_MAX`] after a plan done, until the station says it holds
    /// every event of the run ([`CarNode::all_heard`]).
    pub linger: WallDuration,
    /// With no signed light from the station for this long, the car follows
    /// the lights' rule on its own ([`light_east_west`], from the start's
    /// cycle): a station that died does not leave the team at red lights.
    pub lights_silence: WallDuration,
    /// A running car that finds this long since its last pass was frozen
    /// or starved long enough for the network to see its liveliness token
    /// go: the station may have given its plan to another process of its
    /// name. It stops the plan at once ([`CarExit::Fenced`]) and waits to
    /// be flashed again. Keep it below the network's liveliness lease.
    pub fence: WallDuration,
}

/// How a car process ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CarExit {
    /// It finished its plan.
    Done,
    /// The station aborted the plan.
    Aborted,
    /// The car gave the plan up: its run limit passed.
    GaveUp,
    /// No plan started within the idle limit.
    Idle,
    /// It stopped its plan after a pass came later than the fence: it had
    /// been frozen or starved. It waits for a flash again.
    Fenced,
    /// The station stopped the plan for a replan: it waits for its new
    /// table.
    Halted,
    /// The car's board stopped answering on its link (QEMU ended, power
    /// lost): the plan is stopped as when fenced, and the car waits, with a
    /// fresh board, to be flashed again from its progress.
    BoardLost,
}

/// How much a car log line matters: `rule-car` shows warnings always,
/// information by default, and details with `-v`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// Something went wrong or was refused.
    Warn,
    /// Connection, flash, start, every step, meetings, the end of the plan.
    Info,
    /// Every wait-and-leave message sent.
    Debug,
}

/// What the node says.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum NodeOutput {
    /// A log line.
    Log(Level, String),
    /// Publish this on the car's status key.
    Status(Vec<u8>),
    /// Publish this on the car's events key.
    Event(Vec<u8>),
    /// Publish this tagged wait-and-leave frame on the sync key of the
    /// request (its name, or index) and occurrence.
    Sync {
        /// The request's key chunk ([`Keys::chunk`]).
        request: String,
        /// The occurrence.
        occurrence: u16,
        /// The tagged frame.
        bytes: Vec<u8>,
    },
}

/// The keys of a flashed plan.
#[derive(Clone, Debug)]
struct PlanKeys {
    run: u64,
    /// The team's identity keys, in robot order, from the flash: a peer's
    /// wait-and-leave frames are believed under its own key only.
    identities: Vec<CarPublic>,
}

/// A plan accepted by a flash.
#[derive(Clone, Debug)]
pub struct Plan {
    table: Vec<u8>,
    plan: u64,
    steps: u16,
    resume: Option<Resume>,
    scale: u32,
    keys: PlanKeys,
}

impl Hash for Plan {
    /// A plan is what it was flashed as: its table, run, resume point and
    /// time scale (its keys follow from the run).
    fn hash<H: Hasher>(&self, h: &mut H) {
        (&self.table, self.plan, self.resume, self.scale, self.keys.run).hash(h);
    }
}

impl Plan {
    /// The plan's hash.
    pub fn hash(&self) -> u64 {
        self.plan
    }

    /// The resume point it was flashed with.
    pub fn resume(&self) -> Option<Resume> {
        self.resume
    }
}

/// What the station asked on the control key, kept until the node acts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Asked {
    /// A start, and when it was heard (Unix µs, the car's clock).
    Start {
        plan: u64,
        scale: u32,
        cycle: u32,
        since_us: u64,
        heard_us: u64,
    },
    Abort {
        plan: u64,
    },
    Halt {
        plan: u64,
    },
}

/// Where a node stands between plans.
#[derive(Clone, Debug, Hash)]
enum Holding {
    /// No plan.
    Nothing,
    /// A flashed plan, waiting for its start.
    Armed(Plan),
    /// A flashed plan with a resume point: it runs at once.
    Resumed(Plan),
}

/// What [`CarNode::poll_idle`] says.
#[derive(Debug)]
pub enum Idle {
    /// Still waiting for a plan.
    Waiting,
    /// Run this plan now.
    Run(Plan),
    /// No plan started within the idle limit.
    TimedOut,
}

/// One car process's side of the conversation. See the module's docs.
/// It clones, and hashes its logical state (everything but its setup and
/// the queue of what it has yet to say), for model checking.
#[derive(Clone, Debug)]
pub struct CarNode<'c> {
    cfg: &'c CarConfig,
    boot: [u8; 32],
    /// Team members whose liveliness token is not on the network, as this
    /// car's own links see it.
    absent: PeerSet,
    /// The station's last `Present`: its stamp (station µs), the set, and
    /// when it was heard (Unix µs).
    present: Option<(u64, PeerSet, u64)>,
    /// Per robot: the stamp of the first `Present` naming it after its
    /// token went from this car's view (a vouch counts from a second one,
    /// a refresh later: the first may have been said before the station
    /// saw it go too).
    vouch_from: Vec<Option<u64>>,
    lights: BTreeMap<u16, bool>,
    /// When each intersection's light last came from the station, Unix µs.
    light_heard: BTreeMap<u16, u64>,
    /// The lights' rule of the running plan: cycle (simulated ms), its
    /// wall-clock start (µs) and the time scale (thousandths).
    light_rule: Option<(u64, u64, u64)>,
    pos: Vec<Point2<f64>>,
    /// The number of the next event, counted from 0 in each run.
    seq: u32,
    /// The run `seq` counts in.
    seq_run: u64,
    /// The station's last [`Control::Heard`] of this car: the run and the
    /// first event number it has not taken.
    heard: Option<(u64, u32)>,
    /// The frames of this run's events, the first numbered `sent_from`
    /// (the last [`EVENT_LOG`]), to say again when the station asks.
    sent: VecDeque<Vec<u8>>,
    sent_from: u32,
    status: CarStatus,
    last_status_us: Option<u64>,
    /// The keys of the plan it holds (armed or running).
    keys: Option<PlanKeys>,
    /// The last stamp taken on the control key, and per intersection.
    last_control: u64,
    last_light: BTreeMap<u16, u64>,
    holding: Holding,
    asked: Option<Asked>,
    /// When the node began to wait for a plan, Unix µs.
    idle_since_us: u64,
    /// The last pass of the running plan, Unix µs.
    last_pass_us: Option<u64>,
    /// Frames dropped as unauthenticated since the last report, and when it was.
    unreported: u64,
    dropped_total: u64,
    dropped_said_us: Option<u64>,
    /// What is left of this window's signature checks of the station's
    /// controls and lights, and of the team's wait-and-leave frames (a
    /// flood on one key does not starve the others).
    control_checks: Budget,
    light_checks: Budget,
    sync_checks: Budget,
    out: VecDeque<NodeOutput>,
}

impl Hash for CarNode<'_> {
    fn hash<H: Hasher>(&self, h: &mut H) {
        (self.boot, self.absent, &self.lights, &self.light_heard, self.light_rule).hash(h);
        (self.present, &self.vouch_from).hash(h);
        (self.seq, self.status, self.last_status_us, self.keys.as_ref().map(|k| k.run)).hash(h);
        (self.seq_run, self.heard, &self.sent, self.sent_from).hash(h);
        (self.last_control, &self.last_light, &self.holding, self.asked).hash(h);
        (self.idle_since_us, self.last_pass_us, self.unreported, self.dropped_total).hash(h);
        self.dropped_said_us.hash(h);
        // The budgets are left out: they only matter under a flood of
        // hundreds of frames a window, which no model check sends.
        self.out.hash(h);
    }
}

impl<'c> CarNode<'c> {
    /// A car process of `cfg` with boot key `boot` (random bytes, fresh
    /// for each process), started at `now_us`; it says its status at once.
    pub fn new(cfg: &'c CarConfig, boot: [u8; 32], now_us: u64) -> CarNode<'c> {
        let mut node = CarNode {
            cfg,
            boot,
            absent: PeerSet(
                (0..cfg.world.cars.len().min(64))
                    .filter(|&i| i != usize::from(cfg.robot))
                    .fold(0, |m, i| m | 1 << i),
            ),
            present: None,
            vouch_from: vec![None; cfg.world.cars.len().min(64)],
            lights: BTreeMap::new(),
            light_heard: BTreeMap::new(),
            light_rule: None,
            pos: layout(&cfg.world).into_iter().collect(),
            seq: 0,
            seq_run: 0,
            heard: None,
            sent: VecDeque::new(),
            sent_from: 0,
            status: CarStatus {
                robot: cfg.robot,
                run: 0,
                boot: auth::boot_id(&boot),
                plan: 0,
                phase: Phase::Unflashed,
                step: 0,
                steps: 0,
                vertex: cfg.world.cars.get(usize::from(cfg.robot)).map_or(0, |c| c.start),
                waiting_on: PeerSet::default(),
                // Filled in by `status()`, from the event count and the
                // station's `Present`.
                next_event: 0,
                cut_off: PeerSet::default(),
            },
            last_status_us: None,
            keys: None,
            last_control: 0,
            last_light: BTreeMap::new(),
            holding: Holding::Nothing,
            asked: None,
            idle_since_us: now_us,
            last_pass_us: None,
            unreported: 0,
            dropped_total: 0,
            dropped_said_us: None,
            control_checks: Budget::new(STATION_CHECKS),
            light_checks: Budget::new(STATION_CHECKS),
            sync_checks: Budget::new(SYNC_CHECKS),
            out: VecDeque::new(),
        };
        node.publish_status(now_us, true);
        node
    }

    /// The next thing to say, in order.
    pub fn poll_output(&mut self) -> Option<NodeOutput> {
        self.out.pop_front()
    }

    /// The car's status as it last said it (or will say it), naming the
    /// events it follows.
    pub fn status(&self) -> CarStatus {
        CarStatus { next_event: self.seq, cut_off: self.cut_off(), ..self.status }
    }

    /// The peers whose liveliness this car's own links lost but the
    /// station vouches for (its last `Present`, whatever its age): their
    /// frames reach this car only through the station.
    pub(super) fn cut_off(&self) -> PeerSet {
        let Some((_, alive, _)) = self.present else { return PeerSet::default() };
        PeerSet(self.absent.0 & alive.0)
    }

    /// Frames dropped as unauthenticated since the start.
    pub fn dropped(&self) -> u64 {
        self.dropped_total
    }

    /// The team members whose car process is gone at `now_us`: those
    /// whose token this car's links no longer see, but for those the
    /// station still reaches (its [`Control::Present`], heard within
    /// [`PRESENT_FOR_US`], a refresh after the loss).
    pub fn absent(&self, now_us: u64) -> PeerSet {
        let Some((stamp, alive, heard)) = self.present else { return self.absent };
        if now_us.saturating_sub(heard) > PRESENT_FOR_US {
            return self.absent;
        }
        let vouched = (0..self.vouch_from.len()).filter(|&i| {
            alive.contains(i)
                && self.vouch_from[i].is_some_and(|f| stamp >= f.saturating_add(PRESENT_EVERY_US))
        });
        PeerSet(vouched.fold(self.absent.0, |a, i| a & !(1u64 << i)))
    }

    pub(super) fn log(&mut self, level: Level, line: impl Into<String>) {
        self.out.push_back(NodeOutput::Log(level, line.into()));
    }

    pub(super) fn envelope<'a>(&self, body: Body<'a>) -> Envelope<'a> {
        Envelope { mission: self.cfg.mission, body }
    }

    /// Counts a frame dropped as unauthenticated, and says how many at most
    /// once a second (a flood is one line, not one per frame).
    pub(super) fn drop_frame(&mut self, now_us: u64, what: &str) {
        self.unreported += 1;
        self.dropped_total += 1;
        if self.dropped_said_us.is_none_or(|t| now_us.saturating_sub(t) >= 1_000_000) {
            let n = self.unreported;
            self.log(Level::Warn, format!("dropped {n} unauthenticated frame(s), the last {what}"));
            self.unreported = 0;
            self.dropped_said_us = Some(now_us);
        }
    }

    /// The message of a frame the station signed that is `wanted` (of the
    /// key's kind, fresh), or `None` (counted). What the frame says is
    /// checked before its signature, and signatures are checked within
    /// the budget of the key (`light`: the lights', else the control
    /// key's): a flood of frames costs a decoding each, and at most
    /// [`STATION_CHECKS`] signature checks a [`BUDGET_WINDOW_US`], so a
    /// pass of the car's loop stays short whatever arrives.
    pub(super) fn signed<'b>(
        &mut self,
        now_us: u64,
        bytes: &'b [u8],
        what: &str,
        light: bool,
        wanted: impl Fn(&Self, &Body<'_>) -> bool,
    ) -> Option<Envelope<'b>> {
        let env = auth::split(bytes)
            .ok()
            .and_then(|(m, _)| Envelope::decode(m, self.cfg.mission).ok())
            .filter(|env| wanted(self, &env.body));
        let Some(env) = env else {
            self.drop_frame(now_us, what);
            return None;
        };
        let budget = if light { &mut self.light_checks } else { &mut self.control_checks };
        if !budget.spend(now_us) {
            self.drop_frame(now_us, "past the budget of signature checks (a flood?)");
            return None;
        }
        if auth::open_signed(bytes, &self.cfg.station).is_err() {
            self.drop_frame(now_us, what);
            return None;
        }
        Some(env)
    }
}

mod controls;
mod flash;
mod keys;
mod outbox;
mod run;

pub use flash::{Answer, BoardFlash};
pub use keys::{Keys, check_chunk};
pub use run::{FirmwareAt, PlanRun};
