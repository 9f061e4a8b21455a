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

/// Checks that `name` can be one chunk of a key expression: letters,
/// digits, `_`, `-` and `.` only.
///
/// # Errors
/// The name, and what it names, in words.
pub fn check_chunk(what: &str, name: &str) -> Result<(), NetError> {
    if !name.is_empty()
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
    {
        Ok(())
    } else {
        Err(NetError(format!(
            "{what} `{name}` cannot be part of a zenoh key expression: use letters, digits, `_`, `-` and `.` only"
        )))
    }
}

/// The key expressions of one mission.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keys {
    root: String,
}

impl Keys {
    /// The keys under `rule/<mission>`.
    ///
    /// # Errors
    /// A mission name that cannot be a key chunk.
    pub fn new(mission: &str) -> Result<Keys, NetError> {
        check_chunk("mission name", mission)?;
        Ok(Keys { root: format!("rule/{mission}") })
    }

    /// `rule/<mission>`.
    pub fn root(&self) -> &str {
        &self.root
    }

    /// Where a car takes its table.
    pub fn table(&self, car: &str) -> String {
        format!("{}/car/{car}/table", self.root)
    }

    /// A car's status.
    pub fn status(&self, car: &str) -> String {
        format!("{}/car/{car}/status", self.root)
    }

    /// A car's events.
    pub fn events(&self, car: &str) -> String {
        format!("{}/car/{car}/events", self.root)
    }

    /// A car's liveliness token.
    pub fn alive(&self, car: &str) -> String {
        format!("{}/car/{car}/alive", self.root)
    }

    /// Every car's `what` (`status`, `events`, `alive`).
    pub fn every_car(&self, what: &str) -> String {
        format!("{}/car/*/{what}", self.root)
    }

    /// Commands to the team.
    pub fn control(&self) -> String {
        format!("{}/control", self.root)
    }

    /// One intersection's lights.
    pub fn light(&self, vertex: &str) -> String {
        format!("{}/light/{vertex}", self.root)
    }

    /// Every intersection's lights.
    pub fn lights(&self) -> String {
        format!("{}/light/*", self.root)
    }

    /// The wait-and-leave messages of one occurrence of a shared request.
    pub fn sync(&self, request: &str, occurrence: u16) -> String {
        format!("{}/sync/{request}/{occurrence}", self.root)
    }

    /// Every wait-and-leave message (the cars' own, and those the
    /// station passes on).
    pub fn every_sync(&self) -> String {
        format!("{}/sync/**", self.root)
    }

    /// Where the station passes on to car `car` a peer's wait-and-leave
    /// frame that the car's own link to that peer no longer carries: its
    /// inbox, which that car alone subscribes to (a frame passed on
    /// reaches the one car that needs it, not the whole team).
    pub fn inbox(&self, car: &str) -> String {
        format!("{}/car/{car}/sync", self.root)
    }

    /// The station's own key: an operator's signed requests to the running
    /// station (a replan without lost robots).
    pub fn station(&self) -> String {
        format!("{}/station", self.root)
    }

    /// `name` as a key chunk, or `index` when the name has characters a key
    /// expression cannot hold (request names may contain `'`).
    pub fn chunk(name: &str, index: u16) -> String {
        if check_chunk("", name).is_ok() { name.to_owned() } else { index.to_string() }
    }

    /// The car named in a key of [`Keys::every_car`], if it is one.
    pub fn car_of<'k>(&self, key: &'k str) -> Option<&'k str> {
        let rest = key.strip_prefix(self.root.as_str())?.strip_prefix("/car/")?;
        rest.split('/').next()
    }
}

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

/// What a car answers a query on its table key ([`CarNode::answer`]).
#[derive(Debug)]
pub enum Answer {
    /// These bytes.
    Reply(Vec<u8>),
    /// Nothing yet: the car accepted a table its board must take first.
    /// The driver flashes it ([`BoardFlash::table`]) and hands what the
    /// board said to [`CarNode::board_took`], which gives the reply.
    ToBoard(Box<BoardFlash>),
}

/// A table the car accepted, for its board to take ([`Answer::ToBoard`]).
#[derive(Debug)]
pub struct BoardFlash {
    reply: FlashReply,
    plan: Plan,
    /// The station's signature of the flash (the reply names it).
    sig: [u8; auth::SIG_LEN],
    robot: u8,
    mission: u64,
}

impl BoardFlash {
    /// The table to flash.
    pub fn table(&self) -> &[u8] {
        &self.plan.table
    }

    /// The robot the board is to take it for.
    pub fn robot(&self) -> u8 {
        self.robot
    }

    /// The mission file it was compiled from.
    pub fn mission(&self) -> u64 {
        self.mission
    }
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
    fn cut_off(&self) -> PeerSet {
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

    fn log(&mut self, level: Level, line: impl Into<String>) {
        self.out.push_back(NodeOutput::Log(level, line.into()));
    }

    fn envelope<'a>(&self, body: Body<'a>) -> Envelope<'a> {
        Envelope { mission: self.cfg.mission, body }
    }

    /// Says the status when `force`, or when its period has passed.
    pub fn publish_status(&mut self, now_us: u64, force: bool) {
        let every = u64::try_from(self.cfg.status_every.as_micros()).unwrap_or(u64::MAX);
        let due = self.last_status_us.is_none_or(|t| now_us.saturating_sub(t) >= every);
        if force || due {
            let plain = self.envelope(Body::Status(self.status())).to_vec();
            let bytes = auth::car_signed(&plain, &self.cfg.identity, Context::Report);
            self.out.push_back(NodeOutput::Status(bytes));
            self.last_status_us = Some(now_us);
        }
    }

    fn event(&mut self, at_us: u64, kind: EventKind) {
        let Some(keys) = &self.keys else { return };
        let ev = Event {
            robot: self.cfg.robot,
            run: keys.run,
            boot: self.status.boot,
            seq: self.seq,
            at_us,
            kind,
        };
        let plain = self.envelope(Body::Event(ev)).to_vec();
        let bytes = auth::car_signed(&plain, &self.cfg.identity, Context::Report);
        self.seq = self.seq.wrapping_add(1);
        if self.sent.len() == EVENT_LOG {
            self.sent.pop_front();
            self.sent_from = self.sent_from.wrapping_add(1);
        }
        self.sent.push_back(bytes.clone());
        self.out.push_back(NodeOutput::Event(bytes));
    }

    /// Says this run's events again from number `from`, at most
    /// [`RESEND_MAX`] of them (the station asks again for more).
    fn resend(&mut self, from: u32) {
        let skip = from.saturating_sub(self.sent_from) as usize;
        let again: Vec<Vec<u8>> = self.sent.iter().skip(skip).take(RESEND_MAX).cloned().collect();
        self.out.extend(again.into_iter().map(NodeOutput::Event));
    }

    /// Counts a frame dropped as unauthenticated, and says how many at most
    /// once a second (a flood is one line, not one per frame).
    fn drop_frame(&mut self, now_us: u64, what: &str) {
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
    fn signed<'b>(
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

    /// Answers one query on the car's table key (a hello or a flash) with
    /// the bytes of its reply, for a car whose brain is this process (see
    /// [`CarNode::answer`]).
    pub fn on_query(
        &mut self,
        now_us: u64,
        bytes: &[u8],
        twin: bool,
        running: Option<(u64, u16)>,
    ) -> Vec<u8> {
        match self.answer(now_us, bytes, twin, running, false) {
            Answer::Reply(bytes) => bytes,
            Answer::ToBoard(f) => {
                let none = QemuError::Link("this car has no board".into());
                self.board_took(now_us, *f, Err(none))
            }
        }
    }

    /// What the car answers one query on its table key (a hello or a
    /// flash). `twin`: another car process of this name has a table
    /// queryable on the network (a flash is then refused). `running`: the
    /// plan and step the car runs (a flash is then refused as busy).
    /// `board`: the car's brain is a board: a table the car accepts is
    /// [`Answer::ToBoard`], to flash over the board's link before the car
    /// says anything ([`CarNode::board_took`]). An accepted flash is held:
    /// armed, or, with a resume point, to run at once
    /// ([`CarNode::poll_idle`]).
    pub fn answer(
        &mut self,
        now_us: u64,
        bytes: &[u8],
        twin: bool,
        running: Option<(u64, u16)>,
        board: bool,
    ) -> Answer {
        // One verification of the signature. Whatever does not decode as
        // this mission's is dropped and counted; a signed flash of another
        // mission file is refused by name.
        let env = auth::open_signed(bytes, &self.cfg.station)
            .map(|m| Envelope::decode(m, self.cfg.mission));
        // What the car's answer is about: the hello, or this flash (its
        // station signature, which names the run, the process and the table).
        let sig = auth::split(bytes).map_or([0; auth::SIG_LEN], |(_, s)| *s);
        if !matches!(env, Ok(Ok(_))) {
            self.drop_frame(now_us, "on the table key");
        }
        let env = match env {
            Ok(Ok(env)) => Ok(env),
            Ok(Err(DecodeError::ForeignMission { found, .. })) => {
                Err(Refusal::ForeignMissionFile { found })
            }
            Ok(Err(_)) | Err(_) => Err(Refusal::Unauthenticated),
        };
        let (reply, plan) = match env {
            Err(r) => (FlashReply::Refused(r), None),
            Ok(Envelope { body: Body::Hello, .. }) => {
                // Signed: the robot's identity names this process's boot key.
                let hello = HelloReply { robot: self.cfg.robot, boot: self.boot };
                let plain = self.envelope(Body::HelloReply(hello)).to_vec();
                return Answer::Reply(auth::car_signed(&plain, &self.cfg.identity, Context::Hello));
            }
            Ok(env) => self.judge_flash(env, twin, running),
        };
        match (reply, plan) {
            (FlashReply::Accepted { .. }, Some(plan)) if board => {
                let (robot, mission) = (self.cfg.robot, self.cfg.mission);
                Answer::ToBoard(Box::new(BoardFlash { reply, plan, sig, robot, mission }))
            }
            (reply, plan) => Answer::Reply(self.reply_to_flash(now_us, reply, plan, &sig)),
        }
    }

    /// The car's reply to flash `f` its board was asked to take, from
    /// what the board's link said (`QemuCar::flash`): the board's refusal,
    /// or its silence, is the car's.
    pub fn board_took(
        &mut self,
        now_us: u64,
        f: BoardFlash,
        board: Result<crate::qemu::FlashStats, QemuError>,
    ) -> Vec<u8> {
        let BoardFlash { reply, plan, sig, .. } = f;
        let (reply, plan) = match board {
            Ok(stats) => {
                self.log(
                    Level::Info,
                    format!(
                        "the board took the table over its link: {} frames, {} bytes, {:.1} ms",
                        stats.frames,
                        stats.bytes,
                        stats.wall_us as f64 / 1000.0
                    ),
                );
                (reply, Some(plan))
            }
            Err(QemuError::Flash(e)) => (FlashReply::Refused(Refusal::Board(e)), None),
            Err(e) => {
                self.log(Level::Warn, format!("the board does not answer: {e}"));
                (FlashReply::Refused(Refusal::Board(FlashError::Storage)), None)
            }
        };
        self.reply_to_flash(now_us, reply, plan, &sig)
    }

    /// The signed reply to the flash of station signature `sig`, holding
    /// the plan it accepts.
    fn reply_to_flash(
        &mut self,
        now_us: u64,
        reply: FlashReply,
        plan: Option<Plan>,
        sig: &[u8; auth::SIG_LEN],
    ) -> Vec<u8> {
        let plain = self.envelope(Body::FlashReply(reply)).to_vec();
        // Signed for this very flash: an acceptance names what it accepts.
        let out = auth::car_signed(&plain, &self.cfg.identity, Context::Flash(sig));
        match (reply, plan) {
            (FlashReply::Accepted { plan: hash, steps }, Some(p)) => {
                self.log(Level::Info, format!("flashed: plan {hash:016x}, {steps} steps"));
                self.hold(now_us, p);
            }
            (FlashReply::Refused(r), _) => self.log(Level::Warn, format!("refused a flash: {r}")),
            _ => {}
        }
        out
    }

    /// Takes an accepted plan: its keys, fresh stamps, the status.
    fn hold(&mut self, now_us: u64, p: Plan) {
        if p.keys.run != self.seq_run {
            // A new run numbers its events from 0; a re-flash in the same
            // run goes on (the station has seen the numbers before).
            (self.seq, self.seq_run, self.sent_from) = (0, p.keys.run, 0);
            self.sent.clear();
        }
        self.keys = Some(p.keys.clone());
        self.last_control = 0;
        self.last_light.clear();
        self.asked = None;
        self.status.run = p.keys.run;
        self.status.plan = p.plan;
        self.status.steps = p.steps;
        self.status.step = p.resume.map_or(0, |r| r.step);
        if let Some(r) = p.resume {
            self.status.vertex = r.vertex;
            self.light_rule = Some((
                u64::from(r.light_cycle_ms),
                r.lights_since_us,
                u64::from(r.time_scale_milli),
            ));
            self.holding = Holding::Resumed(p);
        } else {
            self.status.phase = Phase::Armed;
            self.holding = Holding::Armed(p);
            self.publish_status(now_us, true);
        }
    }

    fn judge_flash(
        &self,
        env: Envelope<'_>,
        twin: bool,
        running: Option<(u64, u16)>,
    ) -> (FlashReply, Option<Plan>) {
        let refuse = |r| (FlashReply::Refused(r), None);
        let Body::Flash { robot, run, boot, resume, table, identities } = env.body else {
            return refuse(Refusal::Malformed);
        };
        if let Some((plan, step)) = running {
            return refuse(Refusal::Busy { plan, step });
        }
        if robot != self.cfg.robot {
            return refuse(Refusal::WrongRobot { mine: self.cfg.robot, sent: robot });
        }
        if boot != self.boot {
            // A flash recorded for another process (or replayed).
            return refuse(Refusal::NotThisProcess);
        }
        if twin {
            return refuse(Refusal::DuplicateName);
        }
        let Some(identities) = self.identities(identities) else {
            return refuse(Refusal::Identities);
        };
        let t = match StrategyTable::from_bytes(table) {
            Ok(t) => t,
            Err(e) => return refuse(Refusal::Table(e)),
        };
        let header = *t.header();
        if header.robot != self.cfg.robot {
            return refuse(Refusal::Table(TableError::ForeignRobot {
                expected: self.cfg.robot,
                found: header.robot,
            }));
        }
        if usize::from(header.team) != self.cfg.world.cars.len()
            || usize::from(header.vertices) != self.cfg.world.vertices.len()
            || usize::from(header.requests) != self.cfg.world.requests.len()
        {
            return refuse(Refusal::Table(TableError::BadHeader));
        }
        if let Some(r) = resume {
            if !self.resume_fits(&t, r) {
                return refuse(Refusal::BadResume);
            }
        }
        let keys = PlanKeys { run, identities };
        let plan = Plan {
            table: table.to_vec(),
            plan: header.plan_hash,
            steps: header.steps,
            resume,
            scale: resume.map_or(1000, |r| r.time_scale_milli),
            keys,
        };
        (FlashReply::Accepted { plan: header.plan_hash, steps: header.steps }, Some(plan))
    }

    /// The team's identity keys of a flash: one key per robot of the
    /// team, this car's own at its index; else `None`.
    fn identities(&self, bytes: &[u8]) -> Option<Vec<CarPublic>> {
        let chunks = bytes.chunks_exact(auth::KEY_LEN);
        if !chunks.remainder().is_empty() || chunks.len() != self.cfg.world.cars.len() {
            return None;
        }
        let keys: Option<Vec<CarPublic>> =
            chunks.map(|c| CarPublic::from_bytes(c.try_into().ok()?)).collect();
        let keys = keys?;
        (keys.get(usize::from(self.cfg.robot)) == Some(&self.cfg.identity.public())).then_some(keys)
    }

    /// A resume point is one the plan can reach: a step of the table, the
    /// car at that step's vertex when it has arrived, else at the previous
    /// step's (or at its start, for step 0), and a time scale and light
    /// cycle cars accept.
    fn resume_fits(&self, t: &StrategyTable<'_>, r: Resume) -> bool {
        if r.step > t.header().steps
            || !TIME_SCALE_MILLI.contains(&r.time_scale_milli)
            || !LIGHT_CYCLE_MS.contains(&r.light_cycle_ms)
        {
            return false;
        }
        if usize::from(r.vertex) >= self.cfg.world.vertices.len() {
            return false;
        }
        let vertex_of = |k: u16| t.steps().nth(usize::from(k)).map(|s| s.vertex);
        let start = self.cfg.world.cars.get(usize::from(self.cfg.robot)).map(|c| c.start);
        match (r.arrived, r.step) {
            (true, k) => vertex_of(k) == Some(r.vertex),
            (false, 0) => start == Some(r.vertex) || vertex_of(0) == Some(r.vertex),
            (false, k) => vertex_of(k - 1) == Some(r.vertex),
        }
    }

    /// After its fence stopped the plan ([`CarExit::Fenced`]), or the
    /// station halted it for a replan ([`CarExit::Halted`]): back to
    /// waiting for a flash, keeping the run's keys so that its status (and
    /// its `Fenced` or `Halted` phase) stays tagged, which the station
    /// believes.
    pub fn stand_by(&mut self, now_us: u64) {
        self.holding = Holding::Nothing;
        self.asked = None;
        self.idle_since_us = now_us;
        self.publish_status(now_us, true);
    }

    /// Whether the node holds a plan that was flashed and has not run yet
    /// (armed, or to resume).
    pub fn holds_plan(&self) -> bool {
        !matches!(self.holding, Holding::Nothing)
    }

    /// After the linger of a plan that ended: back to waiting for a flash,
    /// unless a flash came during the linger (a station that replans
    /// flashes the team as soon as it stopped): that plan is kept.
    pub fn end_linger(&mut self, now_us: u64) {
        if !self.holds_plan() {
            self.forget_plan(now_us);
        }
    }

    /// Drops the plan and its keys: back to waiting for a flash.
    pub fn forget_plan(&mut self, now_us: u64) {
        self.keys = None;
        self.light_rule = None;
        self.last_control = 0;
        self.last_light.clear();
        self.holding = Holding::Nothing;
        self.asked = None;
        self.status.phase = Phase::Unflashed;
        self.status.plan = 0;
        self.status.run = 0;
        self.idle_since_us = now_us;
        self.publish_status(now_us, true);
    }

    /// A team member's liveliness token appeared or went: a peer whose car
    /// process is gone is absent, and no meeting with it starts its service.
    pub fn on_alive(&mut self, name: &str, present: bool) {
        let Some(i) = self.cfg.world.cars.iter().position(|c| c.name == name) else { return };
        if i >= 64 || i == usize::from(self.cfg.robot) {
            return;
        }
        let bit = 1u64 << i;
        if present {
            self.absent.0 &= !bit;
        } else {
            self.log(Level::Info, format!("peer {name} is gone"));
            self.absent.0 |= bit;
            if let Some(v) = self.vouch_from.get_mut(i) {
                *v = None;
            }
        }
    }

    /// The station's [`Control::Present`], stamped `stamp`.
    fn on_present(&mut self, now_us: u64, stamp: u64, alive: PeerSet) {
        for i in 0..self.vouch_from.len() {
            // Named while this car has lost it: from the first such stamp.
            let named = self.absent.contains(i) && alive.contains(i);
            self.vouch_from[i] = named.then(|| self.vouch_from[i].unwrap_or(stamp));
        }
        let before = self.absent(now_us);
        self.present = Some((stamp, alive, now_us));
        let after = self.absent(now_us);
        for i in 0..self.vouch_from.len() {
            if before.contains(i) && !after.contains(i) {
                let name = self.cfg.world.cars[i].name.clone();
                self.log(
                    Level::Info,
                    format!("peer {name}: the station still reaches it (our link to it dropped)"),
                );
            }
        }
    }

    /// `true` for a stamp of the plan's run, later than the last one taken
    /// on its key (`light`: an intersection's, else the control key's).
    fn fresh(&self, stamp: Stamp, light: Option<u16>) -> bool {
        let Some(k) = &self.keys else { return false };
        let last = match light {
            Some(v) => self.last_light.get(&v).copied().unwrap_or(0),
            None => self.last_control,
        };
        stamp.run == k.run && stamp.seq > last
    }

    /// Takes a fresh stamp on its key: later ones only, from now on.
    fn take(&mut self, stamp: Stamp, light: Option<u16>) {
        match light {
            Some(v) => *self.last_light.entry(v).or_insert(0) = stamp.seq,
            None => self.last_control = stamp.seq,
        }
    }

    /// A frame on a light key: taken if the station signed it for this
    /// run, later than the intersection's last.
    pub fn on_light(&mut self, now_us: u64, bytes: &[u8]) {
        let fresh_light = |n: &Self, b: &Body<'_>| matches!(b, Body::Light(stamp, l) if n.fresh(*stamp, Some(l.vertex)));
        let what = "on a light key (unsigned, stale or misplaced)";
        let Some(env) = self.signed(now_us, bytes, what, true, fresh_light) else { return };
        if let Body::Light(stamp, Light { vertex, east_west }) = env.body {
            self.take(stamp, Some(vertex));
            self.lights.insert(vertex, east_west);
            self.light_heard.insert(vertex, now_us);
        }
    }

    /// A frame on the control key: a start or an abort, taken if the
    /// station signed it for this run, later than the last, and (a start)
    /// with a time scale and light cycle cars accept.
    pub fn on_control(&mut self, now_us: u64, bytes: &[u8]) {
        let fresh_control =
            |n: &Self, b: &Body<'_>| matches!(b, Body::Control(stamp, _) if n.fresh(*stamp, None));
        let what = "on the control key (unsigned, stale or replayed)";
        let Some(env) = self.signed(now_us, bytes, what, false, fresh_control) else { return };
        let Body::Control(stamp, control) = env.body else { return };
        self.take(stamp, None);
        match control {
            Control::Start { plan, time_scale_milli, light_cycle_ms, lights_since_us } => {
                if !TIME_SCALE_MILLI.contains(&time_scale_milli)
                    || !LIGHT_CYCLE_MS.contains(&light_cycle_ms)
                {
                    self.log(
                        Level::Warn,
                        format!(
                            "refused a start: time scale {time_scale_milli}/1000 or light cycle {light_cycle_ms} ms out of range"
                        ),
                    );
                    return;
                }
                self.asked = Some(Asked::Start {
                    plan,
                    scale: time_scale_milli,
                    cycle: light_cycle_ms,
                    since_us: lights_since_us,
                    heard_us: now_us,
                });
            }
            Control::Abort { plan } => self.asked = Some(Asked::Abort { plan }),
            Control::Halt { plan } => self.asked = Some(Asked::Halt { plan }),
            Control::Resend { plan, robot, from } => {
                if robot == self.cfg.robot && self.keys.is_some() && plan == self.status.plan {
                    self.resend(from);
                }
            }
            Control::Present { plan, alive } => {
                if plan == self.status.plan {
                    self.on_present(now_us, stamp.seq, alive);
                }
            }
            Control::Heard { plan, robot, next } => {
                if robot == self.cfg.robot && plan == self.status.plan {
                    self.heard = Some((stamp.run, next));
                }
            }
        }
    }

    /// Whether the station has said it holds every event this car said in
    /// its run ([`Control::Heard`]): a car whose plan ended lingers until
    /// then (within its bound), to say again what was lost on the way.
    pub fn all_heard(&self) -> bool {
        self.heard.is_some_and(|(run, next)| run == self.seq_run && next >= self.seq)
    }

    /// Whether a car whose plan ended at `ended_us` with `exit` still
    /// lingers at `now_us`: its final status stays on the network for
    /// [`CarConfig::linger`]; a car that did its plan stays on until the
    /// station says it holds every event of it ([`CarNode::all_heard`]: one
    /// lost on the way is asked for again while the car is still there to
    /// say it), at most [`LINGER_MAX`] (a station that is gone says
    /// nothing). A plan aborted or given up ended the run: the station has
    /// judged it.
    pub fn lingers(&self, now_us: u64, ended_us: u64, exit: CarExit) -> bool {
        let us = |d: WallDuration| u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        let since = now_us.saturating_sub(ended_us);
        since < us(self.cfg.linger)
            || (exit == CarExit::Done && !self.all_heard() && since < us(LINGER_MAX))
    }

    /// A frame on a sync key: its wait-and-leave frame if its sender, a
    /// peer of the team, signed it for `plan`'s run, else `None`
    /// (counted). The sender is read from the frame before its signature
    /// is checked, so a frame that names no peer, this car itself, or
    /// another plan costs no verification.
    pub fn on_sync(&mut self, now_us: u64, bytes: &[u8], plan: &Plan) -> Option<Vec<u8>> {
        let sender = sync_sender(bytes, plan.plan);
        if sender == Some(usize::from(self.cfg.robot)) {
            // Its own, passed on by the station: no news, no forgery.
            return None;
        }
        let key = sender.and_then(|i| plan.keys.identities.get(i));
        let Some(key) = key else {
            self.drop_frame(now_us, "a wait-and-leave frame (of no peer, or another plan)");
            return None;
        };
        if !self.sync_checks.spend(now_us) {
            self.drop_frame(now_us, "past the budget of signature checks (a flood?)");
            return None;
        }
        let frame = auth::open_car_signed(bytes, key, Context::Sync { run: plan.keys.run }).ok();
        if frame.is_none() {
            self.drop_frame(now_us, "a wait-and-leave frame (not signed by its sender)");
        }
        frame.map(<[u8]>::to_vec)
    }

    /// Between plans: the plan to run (armed and started, or resumed),
    /// still waiting, or timed out (the idle limit passed). An abort of the
    /// armed plan drops it.
    pub fn poll_idle(&mut self, now_us: u64) -> Idle {
        match std::mem::replace(&mut self.holding, Holding::Nothing) {
            Holding::Resumed(p) => return Idle::Run(p),
            Holding::Armed(mut p) => match self.asked.take() {
                Some(Asked::Start { plan, heard_us, .. })
                    if plan == p.plan && now_us.saturating_sub(heard_us) >= self.fence_us() =>
                {
                    // Heard before the car froze: the run may be over (its
                    // abort missed). A start of a run still on comes again.
                    let ago = now_us.saturating_sub(heard_us) as f64 / 1e6;
                    self.log(Level::Warn, format!("dropped a start heard {ago:.1} s ago"));
                    self.holding = Holding::Armed(p);
                }
                Some(Asked::Start { plan, scale, cycle, since_us, .. }) if plan == p.plan => {
                    p.scale = scale;
                    self.light_rule = Some((u64::from(cycle), since_us, u64::from(scale)));
                    return Idle::Run(p);
                }
                Some(Asked::Abort { plan } | Asked::Halt { plan }) if plan == p.plan => {
                    self.forget_plan(now_us);
                }
                _ => self.holding = Holding::Armed(p),
            },
            Holding::Nothing => self.asked = None,
        }
        let limit = self.cfg.idle_limit.map(|l| u64::try_from(l.as_micros()).unwrap_or(u64::MAX));
        if limit.is_some_and(|l| now_us.saturating_sub(self.idle_since_us) >= l) {
            return Idle::TimedOut;
        }
        self.publish_status(now_us, false);
        Idle::Waiting
    }

    /// Whether intersection `v` is green at `now_us` for an approach from
    /// `from`: the station's last light, or, when it has been silent for
    /// `lights_silence`, the lights' rule of the start.
    pub fn green(&self, now_us: u64, v: u16, from: u16) -> bool {
        let silence = u64::try_from(self.cfg.lights_silence.as_micros()).unwrap_or(u64::MAX);
        let heard = self.light_heard.get(&v).is_some_and(|&t| now_us.saturating_sub(t) < silence);
        let east_west = match (heard, self.light_rule) {
            (true, _) | (false, None) => self.lights.get(&v).copied(),
            (false, Some((cycle, since_us, scale))) => {
                let sim_ms = (u128::from(now_us.saturating_sub(since_us)) * u128::from(scale)
                    / 1_000_000) as u64;
                Some(light_east_west(v, sim_ms, cycle))
            }
        };
        east_west.is_some_and(|ew| green_for_axis(&self.pos, v, from, ew))
    }

    fn send_sync(&mut self, frame: &[u8], run: u64) {
        let Ok(m) = SyncMessage::decode(frame) else { return };
        let name = self.cfg.world.requests.get(usize::from(m.request)).map_or("", String::as_str);
        let request = Keys::chunk(name, m.request);
        self.log(
            Level::Debug,
            format!("wait-and-leave message for {name} (occurrence {})", m.occurrence + 1),
        );
        let bytes = auth::car_signed(frame, &self.cfg.identity, Context::Sync { run });
        self.out.push_back(NodeOutput::Sync { request, occurrence: m.occurrence, bytes });
    }

    /// A plan begins to run at `now_us` (from its resume point, if any):
    /// the log line and the `Started` event.
    pub fn begin(&mut self, now_us: u64, plan: &Plan) {
        let step = plan.resume.map_or(0, |r| r.step);
        let scale = plan.scale as f64 / 1000.0;
        self.log(
            Level::Info,
            format!("started at step {step} of {} (simulated time x{scale:.2})", plan.steps),
        );
        self.event(now_us, EventKind::Started { step });
        self.last_pass_us = Some(now_us);
    }

    fn fence_us(&self) -> u64 {
        u64::try_from(self.cfg.fence.as_micros()).unwrap_or(u64::MAX)
    }

    /// One pass of the running plan at `now_us`: `true` if it came later
    /// than the fence after the last one (the process was frozen or
    /// starved; it must not act on the plan any more).
    pub fn fenced(&mut self, now_us: u64) -> bool {
        let fence = self.fence_us();
        let gap = self.last_pass_us.map_or(0, |t| now_us.saturating_sub(t));
        self.last_pass_us = Some(now_us);
        if gap < fence {
            return false;
        }
        self.log(
            Level::Warn,
            format!(
                "no pass for {:.1} s (frozen or starved): another process may run this plan now; stopping it and waiting for a flash",
                gap as f64 / 1e6
            ),
        );
        true
    }

    /// Whether the station asked to stop `plan`, the running plan: to
    /// abort it ([`CarExit::Aborted`]), or to halt it for a replan
    /// ([`CarExit::Halted`]). A stop of another plan is forgotten.
    pub fn stop_asked(&mut self, plan: &Plan) -> Option<CarExit> {
        let (p, exit) = match self.asked {
            Some(Asked::Abort { plan }) => (plan, CarExit::Aborted),
            Some(Asked::Halt { plan }) => (plan, CarExit::Halted),
            _ => return None,
        };
        self.asked = None;
        (p == plan.plan).then_some(exit)
    }

    /// The running plan ended as `exit` at `now_us`: the last event
    /// (`Done`, `GaveUp`, `Aborted`) and the final status.
    pub fn finish(&mut self, now_us: u64, exit: CarExit) -> CarExit {
        match exit {
            CarExit::Done => {
                self.event(now_us, EventKind::Done);
                self.status.phase = Phase::Done;
            }
            CarExit::GaveUp => {
                self.status.phase = Phase::Aborted;
                let step = self.status.step;
                self.event(now_us, EventKind::GaveUp { step });
            }
            CarExit::Aborted | CarExit::Idle => {
                self.status.phase = Phase::Aborted;
                self.event(now_us, EventKind::Aborted);
            }
            CarExit::Fenced | CarExit::BoardLost => {
                self.status.phase = Phase::Fenced;
                self.event(now_us, EventKind::Aborted);
            }
            CarExit::Halted => {
                self.status.phase = Phase::Halted;
                self.event(now_us, EventKind::Aborted);
            }
        }
        self.last_pass_us = None;
        self.status.waiting_on = PeerSet::default();
        self.publish_status(now_us, true);
        exit
    }

    /// Turns what the firmware reported into events and status, the
    /// firmware being `at` after them; `true` if the status changed (of
    /// whom it waits for at a meeting, only that it begins to wait).
    /// [`PlanRun`] calls it each pass; a model of the car's body may call it
    /// with reports of its own.
    pub fn firmware_said(&mut self, at_us: u64, reports: Vec<Report>, at: Progress) -> bool {
        let before = self.status;
        let world = &self.cfg.world;
        let vertex_name =
            |v: u16| world.vertices.get(usize::from(v)).map_or("?".to_owned(), |x| x.name.clone());
        let request_name =
            |r: u16| world.requests.get(usize::from(r)).cloned().unwrap_or_else(|| format!("#{r}"));
        let car_names = |mask: u64| -> String {
            let names: Vec<&str> = (0..world.cars.len())
                .filter(|&i| i < 64 && mask & (1 << i) != 0)
                .map(|i| world.cars[i].name.as_str())
                .collect();
            names.join(", ")
        };
        for r in reports {
            if let Some(kind) = r.event() {
                self.event(at_us, kind);
            }
            match r {
                Report::Progress(step, vertex) => {
                    self.log(Level::Info, format!("step {step}: at {}", vertex_name(vertex)));
                    self.status.vertex = vertex;
                }
                Report::Begin(request, occurrence) => {
                    let what = match occurrence {
                        // For people the first meeting is occurrence 1.
                        Some(k) => format!(
                            "meeting for {} (occurrence {}): every owner is here, serving",
                            request_name(request),
                            k + 1
                        ),
                        None => format!("serving {}", request_name(request)),
                    };
                    self.log(Level::Info, what);
                }
                Report::End(request) => {
                    self.log(Level::Debug, format!("served {}", request_name(request)));
                }
                Report::Waiting(request, occurrence, missing) => {
                    if missing != 0 && self.status.waiting_on != PeerSet(missing) {
                        let line = format!(
                            "at the meeting for {} (occurrence {}): waiting for {}",
                            request_name(request),
                            occurrence + 1,
                            car_names(missing)
                        );
                        self.log(Level::Info, line);
                    }
                    self.status.waiting_on = PeerSet(missing);
                }
                Report::Fault(robot_fw::Fault::StepTimeout { step, vertex }) => {
                    self.log(
                        Level::Warn,
                        format!("step {step} (to vertex {vertex}) overran its timeout"),
                    );
                }
                Report::Fault(f) => self.log(Level::Warn, format!("firmware fault: {f:?}")),
            }
        }
        self.status.step = at.step;
        self.status.phase = at.phase;
        if !at.waiting {
            self.status.waiting_on = PeerSet::default();
        }
        // Whom it waits for at a meeting changes with every peer heard
        // (presence is first-hand): that goes out with the next periodic
        // status, not in a status of its own each time (24 owners at one
        // meeting would say 23 each, all at once).
        CarStatus { waiting_on: before.waiting_on, ..self.status } != before
            || (self.status.waiting_on != before.waiting_on && before.waiting_on.0 == 0)
    }
}

/// One accepted plan, running on the simulated body: the executor over
/// the plan's table, the chassis, the firmware's queues. Fed the
/// wait-and-leave frames that arrived ([`PlanRun::deliver`]) and the wall
/// clock ([`PlanRun::tick`]); it says what it does through its node.
#[derive(Debug)]
pub struct PlanRun<'p> {
    plan: &'p Plan,
    brain: Brain<'p>,
    body: Chassis,
    io: CarIo,
    t0_us: u64,
    last_ms: u64,
}

/// What runs the plan: the executor in this process, or the firmware on
/// the car's board, behind its link (the process is then the board's body
/// and radio).
#[derive(Debug)]
enum Brain<'p> {
    Host(Executor<'p>),
    Board {
        board: &'p mut QemuCar,
        /// The absent robots last told to the board.
        absent: u64,
        /// The radio frames it refused, as it last counted them.
        refused: u32,
        /// The step it started at, until it says where it is.
        from: u16,
    },
}

impl Brain<'_> {
    fn progress(&self) -> Progress {
        match self {
            Brain::Host(e) => Progress::of(e.state()),
            Brain::Board { board, from, .. } => board
                .at
                .map_or(Progress { step: *from, phase: Phase::Moving, waiting: false }, |a| {
                    Progress { step: a.step, phase: a.phase, waiting: a.waiting }
                }),
        }
    }

    fn is_done(&self) -> bool {
        match self {
            Brain::Host(e) => e.is_done(),
            Brain::Board { board, .. } => board.is_done(),
        }
    }
}

impl<'p> PlanRun<'p> {
    /// Starts `plan` (from its resume point, if any) at `now_us`.
    ///
    /// # Errors
    /// A table accepted at the flash that does not load (a bug).
    pub fn start(node: &mut CarNode<'_>, plan: &'p Plan, now_us: u64) -> Result<Self, NetError> {
        Self::start_on(node, plan, now_us, None)
    }

    /// [`PlanRun::start`], on the car's `board` when it has one (flashed
    /// with the plan's table by the driver, [`Answer::ToBoard`]).
    ///
    /// # Errors
    /// A table accepted at the flash that does not load (a bug), or a
    /// board that does not answer.
    pub fn start_on(
        node: &mut CarNode<'_>,
        plan: &'p Plan,
        now_us: u64,
        board: Option<&'p mut QemuCar>,
    ) -> Result<Self, NetError> {
        let cfg = node.cfg;
        let start = plan.resume.map_or(node.status.vertex, |r| r.vertex);
        let mut io = CarIo::default();
        let brain = match board {
            Some(board) => {
                let lost = |e: QemuError| NetError(format!("the board does not answer: {e}"));
                board.configure(timings(&cfg.executor)).map_err(lost)?;
                match plan.resume {
                    Some(r) => board.resume(r.step, r.arrived),
                    None => board.start(),
                }
                .map_err(lost)?;
                node.begin(now_us, plan);
                let from = plan.resume.map_or(0, |r| r.step);
                Brain::Board { board, absent: 0, refused: 0, from }
            }
            None => {
                let mut exec = Executor::new(&plan.table, plan.plan, cfg.robot, cfg.executor)
                    .map_err(|e| {
                        NetError(format!("a table accepted at the flash does not load: {e}"))
                    })?;
                node.begin(now_us, plan);
                let outputs = match plan.resume {
                    Some(r) => exec.resume(r.step, r.arrived, Instant::ZERO),
                    None => exec.handle(robot_fw::Input::Start, Instant::ZERO),
                };
                for o in &outputs {
                    let _ = perform(&mut io, o);
                }
                Brain::Host(exec)
            }
        };
        Ok(PlanRun {
            plan,
            brain,
            body: Chassis::new(start, cfg.speed),
            io,
            t0_us: now_us,
            last_ms: 0,
        })
    }

    /// The step the executor is at.
    pub fn step(&self) -> u16 {
        self.brain.progress().step
    }

    /// The plan and step, as a flash refused as busy names them.
    pub fn busy(&self) -> (u64, u16) {
        (self.plan.plan, self.step())
    }

    /// A wait-and-leave frame that arrived (already checked by
    /// [`CarNode::on_sync`]).
    pub fn deliver(&mut self, frame: Vec<u8>) {
        self.io.inbox.push_back(frame);
    }

    /// One pass at `now_us`: the run limit, a stop of this plan, the
    /// body and the firmware, the frames and events they produce. The
    /// end of the plan, when it ends.
    pub fn tick(&mut self, node: &mut CarNode<'_>, now_us: u64) -> Option<CarExit> {
        let cfg = node.cfg;
        if node.fenced(now_us) {
            return Some(self.end(node, now_us, CarExit::Fenced));
        }
        // The run limit first: a car starved past it gave the plan up
        // then, even when the station's stop reaches it in the same pass.
        let elapsed = now_us.saturating_sub(self.t0_us);
        let limit = cfg.run_limit.map(|l| u64::try_from(l.as_micros()).unwrap_or(u64::MAX));
        if limit.is_some_and(|l| elapsed >= l) {
            node.log(Level::Warn, "run limit reached: giving the plan up");
            return Some(self.end(node, now_us, CarExit::GaveUp));
        }
        if let Some(exit) = node.stop_asked(self.plan) {
            if exit == CarExit::Halted {
                node.log(
                    Level::Info,
                    "halted by the station for a replan; waiting for a new table",
                );
            }
            return Some(self.end(node, now_us, exit));
        }
        let now = (u128::from(elapsed) * u128::from(self.plan.scale) / 1_000_000) as u64;
        let kinds =
            |v: u16| cfg.world.vertices.get(usize::from(v)).map_or(Kind::Region, |v| v.kind);
        {
            let n = &*node;
            let green = |v: u16, from: u16, _t: u64| n.green(now_us, v, from);
            let dt = now.saturating_sub(self.last_ms);
            self.body.advance(now, dt, kinds, cfg.park.total_millis(), green, &mut self.io.sensors);
        }
        self.last_ms = now;
        self.io.now = Instant::from_millis(now);
        let bad_frames = match &mut self.brain {
            Brain::Host(exec) => {
                exec.set_absent(node.absent(now_us));
                u32::from(run_once(exec, &mut self.io).unwrap_or_default().bad_frames)
            }
            Brain::Board { board, absent, refused, .. } => {
                let gone = node.absent(now_us).0;
                let pass = (if *absent == gone { Ok(()) } else { board.set_absent(gone) })
                    .and_then(|()| board.tick(&mut self.io));
                match pass {
                    Ok(total) => {
                        *absent = gone;
                        let new = total.saturating_sub(*refused);
                        *refused = total;
                        new
                    }
                    Err(e) => {
                        node.log(
                            Level::Warn,
                            format!(
                                "the board is gone ({e}): stopping the plan; a fresh board waits for a flash"
                            ),
                        );
                        return Some(self.end(node, now_us, CarExit::BoardLost));
                    }
                }
            }
        };
        if bad_frames > 0 {
            node.log(Level::Warn, format!("refused {bad_frames} malformed sync frame(s)"));
        }
        for cmd in std::mem::take(&mut self.io.commands) {
            self.body.command(cmd, &node.pos);
        }
        // The events first: a peer that hears this pass's wait-and-leave
        // frame and serves may report it before this car's arrival would
        // reach the station, were the frames sent first.
        let at = self.brain.progress();
        let changed = node.firmware_said(now_us, std::mem::take(&mut self.io.reports), at);
        for frame in std::mem::take(&mut self.io.outbox) {
            node.send_sync(&frame, self.plan.keys.run);
        }
        if self.brain.is_done() {
            return Some(self.end(node, now_us, CarExit::Done));
        }
        node.publish_status(now_us, changed);
        None
    }
}

impl PlanRun<'_> {
    /// The plan ends as `exit`: the car stops, a board halts its strategy
    /// (so that it takes the next flash), and the node says so.
    fn end(&mut self, node: &mut CarNode<'_>, now_us: u64, exit: CarExit) -> CarExit {
        let _ = perform(&mut self.io, &robot_fw::Output::Stop);
        if let Brain::Board { board, .. } = &mut self.brain {
            if exit != CarExit::BoardLost && board.halt().is_err() {
                node.log(Level::Warn, "the board does not answer its halt");
            }
        }
        node.finish(now_us, exit)
    }
}

/// Where the firmware is, as the status says it: its step, the phase, and
/// whether it waits at a meeting (else the status names nobody it waits for).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    /// The step (`u16::MAX` once done).
    pub step: u16,
    /// The phase.
    pub phase: Phase,
    /// Waiting at a meeting for peers.
    pub waiting: bool,
}

impl Progress {
    /// Where an executor in `state` is.
    pub fn of(state: State) -> Progress {
        let (step, phase, waiting) = state.progress();
        Progress { step, phase, waiting }
    }
}
