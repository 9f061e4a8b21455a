//! The strategy executor: a sans-IO state machine over motion primitives,
//! sensor interrupts and the wait-and-leave protocol.
//!
//! Read first: the paper's Sec. 3 (control and communication strategies,
//! wait-and-leave), `docs/wait-and-leave.md` (the protocol as implemented,
//! with its safety and liveness arguments) and `docs/wire-format.md` (the
//! table it runs).
//!
//! The caller feeds [`Input`]s with the current time to
//! [`Executor::handle`] and performs the [`Output`]s it returns; it calls
//! `handle(Input::Tick, now)` whenever `now` reaches [`Executor::poll_at`].
//! The executor never reads a clock, never allocates and never panics.
//!
//! ```text
//!  Ready --Start--> Moving(0) --until met--> (action)
//!     none:          Moving(k+1)
//!     serve:         Serving --service time--> Moving(k+1)
//!     wait-and-leave: Meeting{Waiting --all present--> Serving --service time--> Leaving
//!                             --all ready or linger--> } Moving(k+1)
//!  after the last step: Done
//! ```

use core::fmt;

use shared_proto::deploy::Phase;
use shared_proto::sync::SyncMessage;
use shared_proto::table::{
    Action, Interrupts, PeerSet, Primitive, Step, Steps, StrategyTable, TableError,
};

use crate::time::{Duration, Instant};

/// Timing of the executor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub struct Config {
    /// How long servicing a request takes.
    pub service: Duration,
    /// The period of wait-and-leave broadcasts.
    pub rebroadcast: Duration,
    /// How long a robot that has serviced a shared request stays when it
    /// does not know that every peer is ready, after the last message from
    /// a peer not known to be ready.
    pub linger: Duration,
    /// A motion step that has not ended after this long raises
    /// [`Fault::StepTimeout`] (once; the step goes on).
    pub step_timeout: Duration,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            service: Duration::from_secs(2),
            rebroadcast: Duration::from_millis(200),
            linger: Duration::from_secs(8),
            step_timeout: Duration::from_secs(600),
        }
    }
}

impl Config {
    /// A configuration with the given timings.
    pub const fn new(service: Duration, rebroadcast: Duration, linger: Duration) -> Self {
        Config { service, rebroadcast, linger, step_timeout: Duration::from_secs(600) }
    }

    /// The same configuration with another step timeout.
    #[must_use]
    pub const fn with_step_timeout(self, step_timeout: Duration) -> Self {
        Config { step_timeout, ..self }
    }
}

/// A sensor interrupt.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Sensor {
    /// The car reached the end of its road at an intersection.
    AtIntersection,
    /// The light facing the car at the intersection is green.
    GreenLight,
    /// The car is on a road, in its lane.
    OnRoad,
    /// The car is in front of the parking lot.
    AtLot,
    /// The car is parked.
    Parked,
    /// The car reached the next region.
    Arrived,
    /// Something is dangerously close ahead: stop.
    Obstacle,
    /// The way ahead is clear again.
    Clear,
}

impl Sensor {
    /// Every sensor, in the order of its code.
    pub const ALL: [Sensor; 8] = [
        Sensor::AtIntersection,
        Sensor::GreenLight,
        Sensor::OnRoad,
        Sensor::AtLot,
        Sensor::Parked,
        Sensor::Arrived,
        Sensor::Obstacle,
        Sensor::Clear,
    ];

    /// The sensor's code on the hardware link (`shared_proto::link::Down::Sensor`).
    pub fn code(self) -> u8 {
        Self::ALL.iter().position(|&s| s == self).map_or(u8::MAX, |i| i as u8)
    }

    /// The sensor with link code `code`, if any.
    pub fn from_code(code: u8) -> Option<Sensor> {
        Self::ALL.get(usize::from(code)).copied()
    }

    /// The interrupt bit of a sensor that can end a step.
    pub const fn interrupt(self) -> Interrupts {
        match self {
            Sensor::AtIntersection => Interrupts::AT_INTERSECTION,
            Sensor::GreenLight => Interrupts::GREEN_LIGHT,
            Sensor::OnRoad => Interrupts::ON_ROAD,
            Sensor::AtLot => Interrupts::AT_LOT,
            Sensor::Parked => Interrupts::PARKED,
            Sensor::Arrived => Interrupts::ARRIVED,
            Sensor::Obstacle | Sensor::Clear => Interrupts::NONE,
        }
    }
}

/// An event for the executor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Input {
    /// Begin executing the strategy.
    Start,
    /// A sensor interrupt.
    Sensor(Sensor),
    /// A wait-and-leave message from the radio.
    Radio(SyncMessage),
    /// A timer tick (at or after [`Executor::poll_at`]).
    Tick,
}

/// Something for the caller to do or to report.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Output {
    /// Run a motion primitive towards `vertex`.
    Drive {
        /// The primitive.
        primitive: Primitive,
        /// The vertex being entered (index in the mission's city).
        vertex: u16,
    },
    /// Stop the car where it is (an obstacle).
    Stop,
    /// Broadcast a wait-and-leave message.
    Broadcast(SyncMessage),
    /// Start servicing a request (`occurrence` is set for shared requests).
    ServiceStart {
        /// The request.
        request: u16,
        /// The occurrence, for a shared request.
        occurrence: Option<u16>,
    },
    /// Servicing is over.
    ServiceEnd {
        /// The request.
        request: u16,
    },
    /// The car reached the vertex of step `step`.
    Progress {
        /// The step index.
        step: u16,
        /// Its vertex.
        vertex: u16,
    },
    /// Waiting at a meeting for the robots in `missing`.
    Waiting {
        /// The shared request.
        request: u16,
        /// Its occurrence.
        occurrence: u16,
        /// The owners not yet known to be there.
        missing: PeerSet,
    },
    /// Something is wrong; the executor goes on.
    Fault(Fault),
    /// The strategy is complete.
    Done,
}

/// A problem the executor detected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Fault {
    /// Motion step `step` towards `vertex` has not ended within the step
    /// timeout: a sensor or a motor may be broken, or the way is blocked.
    StepTimeout {
        /// The step.
        step: u16,
        /// Its vertex.
        vertex: u16,
    },
}

/// The outputs of one call of [`Executor::handle`].
pub type Outputs = heapless::Vec<Output, 6>;

/// A meeting in progress.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Meeting {
    /// The shared request.
    pub request: u16,
    /// Its occurrence.
    pub occurrence: u16,
    /// Every owner, this robot included.
    pub owners: PeerSet,
    /// Owners known to be at the meeting place.
    pub present: PeerSet,
    /// Owners known to be ready (they know everyone is there).
    pub ready: PeerSet,
    /// When the next broadcast is due.
    pub next_broadcast: Instant,
    /// The last message from a peer not known to be ready (linger base).
    pub last_news: Instant,
    /// Where the meeting is.
    pub phase: MeetingPhase,
}

/// The phases of a meeting.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeetingPhase {
    /// Waiting for every owner.
    Waiting,
    /// Everyone is there: servicing until the given time.
    Servicing(Instant),
    /// Serviced: staying until every peer is known ready (or lingering).
    Leaving,
}

/// The executor's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    /// Loaded, waiting for [`Input::Start`].
    Ready,
    /// Entering the vertex of `step`.
    Moving {
        /// The step.
        step: u16,
        /// The interrupts raised since the step began.
        seen: Interrupts,
        /// Stopped for an obstacle.
        blocked: bool,
        /// When the step began.
        since: Instant,
    },
    /// Servicing a request of this robot alone, until the given time.
    Serving {
        /// The step.
        step: u16,
        /// When servicing ends.
        until: Instant,
    },
    /// At a meeting for a shared request.
    Meeting {
        /// The step.
        step: u16,
        /// The meeting.
        meeting: Meeting,
    },
    /// Every step is done.
    Done,
}

impl State {
    /// The state's name: `ready`, `moving`, `serving`, `waiting`,
    /// `servicing-shared`, `leaving` or `done`.
    pub const fn name(&self) -> &'static str {
        match self {
            State::Ready => "ready",
            State::Moving { .. } => "moving",
            State::Serving { .. } => "serving",
            State::Meeting { meeting, .. } => match meeting.phase {
                MeetingPhase::Waiting => "waiting",
                MeetingPhase::Servicing(_) => "servicing-shared",
                MeetingPhase::Leaving => "leaving",
            },
            State::Done => "done",
        }
    }

    /// The step the state is in, if any.
    pub const fn step(&self) -> Option<u16> {
        match self {
            State::Moving { step, .. }
            | State::Serving { step, .. }
            | State::Meeting { step, .. } => Some(*step),
            State::Ready | State::Done => None,
        }
    }

    /// Where the state is, as a car reports it: its step (0 before the
    /// start, `u16::MAX` once done), its phase, and whether it waits at a
    /// meeting for peers.
    pub const fn progress(&self) -> (u16, Phase, bool) {
        match self {
            State::Ready => (0, Phase::Moving, false),
            State::Moving { step, .. } => (*step, Phase::Moving, false),
            State::Serving { step, .. } => (*step, Phase::Serving, false),
            State::Meeting { step, meeting } => {
                (*step, Phase::Meeting, matches!(meeting.phase, MeetingPhase::Waiting))
            }
            State::Done => (u16::MAX, Phase::Done, false),
        }
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.step() {
            Some(step) => write!(f, "{}[{step}]", self.name()),
            None => f.write_str(self.name()),
        }
    }
}

/// Why a table cannot be executed.
pub type LoadError = TableError;

/// The executor of one robot's strategy table.
#[derive(Clone, Debug)]
pub struct Executor<'t> {
    table: StrategyTable<'t>,
    steps: Steps<'t>,
    current: Option<Step>,
    state: State,
    config: Config,
    foreign: u32,
    /// The step whose timeout was reported.
    overdue: Option<u16>,
    /// Robots known to be down (their car process is gone).
    absent: PeerSet,
}

fn push(out: &mut Outputs, o: Output) {
    // Capacity is sized above the worst transition (4 outputs); a full
    // vector would be a bug, and dropping is better than panicking.
    let _ = out.push(o);
}

impl<'t> Executor<'t> {
    /// Loads a strategy table for robot `robot` of mission `plan_hash`.
    ///
    /// # Errors
    /// A table that is corrupt, truncated, of another format version, of
    /// another mission or of another robot is refused and never executed.
    pub fn new(
        bytes: &'t [u8],
        plan_hash: u64,
        robot: u8,
        config: Config,
    ) -> Result<Self, LoadError> {
        let table = StrategyTable::from_bytes(bytes)?;
        table.check_owner(plan_hash, robot)?;
        Ok(Self::from_table(table, config))
    }

    /// Runs an already validated table, whoever it belongs to.
    pub fn from_table(table: StrategyTable<'t>, config: Config) -> Self {
        Executor {
            steps: table.steps(),
            table,
            current: None,
            state: State::Ready,
            config,
            foreign: 0,
            overdue: None,
            absent: PeerSet(0),
        }
    }

    /// The state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The table's header.
    pub fn table(&self) -> &StrategyTable<'t> {
        &self.table
    }

    /// Messages ignored because they belong to another mission.
    pub fn foreign_messages(&self) -> u32 {
        self.foreign
    }

    /// `true` once every step is done.
    pub fn is_done(&self) -> bool {
        matches!(self.state, State::Done)
    }

    fn me(&self) -> usize {
        usize::from(self.table.header().robot)
    }

    fn set_state(&mut self, new: State) {
        self.state = new;
    }

    /// The next time [`Input::Tick`] must be handled, if any.
    pub fn poll_at(&self) -> Option<Instant> {
        match self.state {
            State::Ready | State::Done => None,
            State::Moving { step, since, .. } => {
                let until = self.current.map_or(Interrupts::NONE, |s| s.until);
                if until.is_empty() {
                    Some(since)
                } else if self.overdue == Some(step) {
                    None
                } else {
                    Some(since.saturating_add(self.config.step_timeout))
                }
            }
            State::Serving { until, .. } => Some(until),
            State::Meeting { meeting, .. } => {
                let phase = match meeting.phase {
                    MeetingPhase::Waiting => meeting.next_broadcast,
                    MeetingPhase::Servicing(end) => end,
                    MeetingPhase::Leaving => meeting.last_news.saturating_add(self.config.linger),
                };
                Some(if phase < meeting.next_broadcast { phase } else { meeting.next_broadcast })
            }
        }
    }

    /// Handles one input at time `now` and returns what to do.
    pub fn handle(&mut self, input: Input, now: Instant) -> Outputs {
        let mut out = Outputs::new();
        match (self.state, input) {
            (State::Ready, Input::Start) => self.enter(0, now, &mut out),
            (State::Ready, Input::Sensor(_) | Input::Radio(_) | Input::Tick) => {}
            (State::Moving { step, seen, blocked, since }, Input::Sensor(s)) => {
                let (seen, blocked) = match s {
                    Sensor::Obstacle if !blocked => {
                        push(&mut out, Output::Stop);
                        (seen, true)
                    }
                    Sensor::Clear if blocked => {
                        if let Some(st) = self.current {
                            push(
                                &mut out,
                                Output::Drive { primitive: st.primitive, vertex: st.vertex },
                            );
                        }
                        (seen, false)
                    }
                    _ => (seen.and(s.interrupt()), blocked),
                };
                self.set_state(State::Moving { step, seen, blocked, since });
                self.check_arrival(now, &mut out);
            }
            (State::Moving { step, since, .. }, Input::Tick) => {
                if now.saturating_since(since) >= self.config.step_timeout
                    && self.overdue != Some(step)
                {
                    self.overdue = Some(step);
                    let vertex = self.current.map_or(0, |s| s.vertex);
                    push(&mut out, Output::Fault(Fault::StepTimeout { step, vertex }));
                }
                self.check_arrival(now, &mut out);
            }
            (State::Moving { .. } | State::Serving { .. } | State::Done, Input::Radio(m)) => {
                self.note_foreign(&m);
            }
            (
                State::Moving { .. } | State::Serving { .. } | State::Meeting { .. } | State::Done,
                Input::Start,
            ) => {}
            (State::Serving { .. } | State::Meeting { .. } | State::Done, Input::Sensor(_)) => {}
            (State::Serving { step, until }, Input::Tick) => {
                if now >= until {
                    if let Some(Step { action: Action::Serve { request }, .. }) = self.current {
                        push(&mut out, Output::ServiceEnd { request });
                    }
                    self.enter(step.saturating_add(1), now, &mut out);
                }
            }
            (State::Meeting { step, meeting }, Input::Radio(m)) => {
                if self.note_foreign(&m) {
                    self.hear(step, meeting, &m, now, &mut out);
                }
            }
            (State::Meeting { step, meeting }, Input::Tick) => {
                self.meeting_tick(step, meeting, now, &mut out)
            }
            (State::Done, Input::Tick) => {}
        }
        out
    }

    /// Starts a robot that restarted mid-run at step `step` instead of step 0.
    /// With `arrived`, the robot already stands at the step's vertex: the
    /// motion is skipped and the step's action (a service, a meeting) runs
    /// at once; otherwise the robot drives to the step's vertex.
    ///
    /// Does nothing unless the executor is [`State::Ready`]; a step past the
    /// end makes it [`State::Done`].
    pub fn resume(&mut self, step: u16, arrived: bool, now: Instant) -> Outputs {
        let mut out = Outputs::new();
        if !matches!(self.state, State::Ready) {
            return out;
        }
        if step > 0 && self.steps.nth(usize::from(step - 1)).is_none() {
            self.enter(u16::MAX, now, &mut out);
            return out;
        }
        self.enter(step, now, &mut out);
        if arrived {
            if let (State::Moving { step: k, blocked, since, .. }, Some(st)) =
                (self.state, self.current)
            {
                // The robot is there: the drive command `enter` gave is moot.
                out.retain(|o| !matches!(o, Output::Drive { .. }));
                self.set_state(State::Moving { step: k, seen: st.until, blocked, since });
                self.check_arrival(now, &mut out);
            }
        } else if step == 0 {
            // Step 0 of a fresh start has no drive (the robot is at its
            // start); a resumed robot may not be.
            if let Some(st) = self.current {
                push(&mut out, Output::Drive { primitive: st.primitive, vertex: st.vertex });
            }
        }
        out
    }

    /// Tells the executor which robots are known to be down (a deployment
    /// learns it from the network, e.g. zenoh liveliness). A meeting never
    /// starts its service while an owner is in this set, even if the owner's
    /// presence was heard (or relayed) before it went down; the service
    /// starts once the owner is back and heard again. Robots with no such
    /// knowledge (the simulator, a board with a plain radio) never call it.
    pub fn set_absent(&mut self, absent: PeerSet) {
        self.absent = absent;
    }

    /// Counts a message of another mission; `true` if it is ours.
    fn note_foreign(&mut self, m: &SyncMessage) -> bool {
        let ours = m.mission == self.table.header().plan_hash;
        if !ours {
            self.foreign = self.foreign.saturating_add(1);
        }
        ours
    }

    /// Begins step `k`, or finishes after the last step.
    fn enter(&mut self, k: u16, now: Instant, out: &mut Outputs) {
        match self.steps.next() {
            Some(step) if k < self.table.header().steps => {
                self.current = Some(step);
                if k > 0 {
                    push(out, Output::Drive { primitive: step.primitive, vertex: step.vertex });
                }
                self.set_state(State::Moving {
                    step: k,
                    seen: Interrupts::NONE,
                    blocked: false,
                    since: now,
                });
            }
            _ => {
                self.current = None;
                push(out, Output::Done);
                self.set_state(State::Done);
            }
        }
    }

    fn check_arrival(&mut self, now: Instant, out: &mut Outputs) {
        let (State::Moving { step: k, seen, .. }, Some(step)) = (self.state, self.current) else {
            return;
        };
        if !seen.contains(step.until) {
            return;
        }
        push(out, Output::Progress { step: k, vertex: step.vertex });
        match step.action {
            Action::None => self.enter(k.saturating_add(1), now, out),
            Action::Serve { request } => {
                push(out, Output::ServiceStart { request, occurrence: None });
                self.set_state(State::Serving {
                    step: k,
                    until: now.saturating_add(self.config.service),
                });
            }
            Action::WaitAndLeave { request, occurrence, peers } => {
                let me = PeerSet::default().with(self.me());
                let meeting = Meeting {
                    request,
                    occurrence,
                    owners: PeerSet(peers.0 | me.0),
                    present: me,
                    ready: PeerSet::default(),
                    next_broadcast: now,
                    last_news: now,
                    phase: MeetingPhase::Waiting,
                };
                push(out, Output::Waiting { request, occurrence, missing: peers });
                self.set_state(State::Meeting { step: k, meeting });
                self.meeting_tick(k, meeting, now, out);
            }
        }
    }

    fn message(&self, m: &Meeting) -> SyncMessage {
        SyncMessage {
            mission: self.table.header().plan_hash,
            request: m.request,
            occurrence: m.occurrence,
            sender: self.table.header().robot,
            present: m.present,
            ready: m.ready,
        }
    }

    /// A message at a meeting: merge what the sender knows.
    fn hear(
        &mut self,
        step: u16,
        mut m: Meeting,
        msg: &SyncMessage,
        now: Instant,
        out: &mut Outputs,
    ) {
        let sender = usize::from(msg.sender);
        if msg.request != m.request
            || msg.occurrence != m.occurrence
            || !m.owners.contains(sender)
            || sender == self.me()
        {
            return;
        }
        let before = m.present;
        // Presence is first-hand: a sender vouches for itself alone, so
        // one owner that lies (a stolen car) cannot make another serve
        // while a third owner is elsewhere. Readiness is relayed: it only
        // lets a robot leave.
        m.present = PeerSet((m.present.0 | (1 << sender)) & m.owners.0);
        m.ready = PeerSet((m.ready.0 | msg.ready.0) & m.owners.0);
        if !msg.ready.contains(sender) {
            m.last_news = now;
        }
        if m.present != before && m.phase == MeetingPhase::Waiting {
            push(
                out,
                Output::Waiting {
                    request: m.request,
                    occurrence: m.occurrence,
                    missing: PeerSet(m.owners.0 & !m.present.0),
                },
            );
        }
        self.set_state(State::Meeting { step, meeting: m });
        self.advance_meeting(step, m, now, out);
    }

    fn meeting_tick(&mut self, step: u16, mut m: Meeting, now: Instant, out: &mut Outputs) {
        if now >= m.next_broadcast {
            push(out, Output::Broadcast(self.message(&m)));
            m.next_broadcast = now.saturating_add(self.config.rebroadcast);
            self.set_state(State::Meeting { step, meeting: m });
        }
        self.advance_meeting(step, m, now, out);
    }

    /// Moves a meeting on when its condition holds.
    fn advance_meeting(&mut self, step: u16, mut m: Meeting, now: Instant, out: &mut Outputs) {
        match m.phase {
            MeetingPhase::Waiting => {
                // Safety: service only once every owner is known to be there.
                if m.present == m.owners && m.owners.0 & self.absent.0 == 0 {
                    m.ready = m.ready.with(self.me());
                    m.phase = MeetingPhase::Servicing(now.saturating_add(self.config.service));
                    push(
                        out,
                        Output::ServiceStart { request: m.request, occurrence: Some(m.occurrence) },
                    );
                    // Tell the others at once that this robot is ready.
                    m.next_broadcast = now;
                    self.set_state(State::Meeting { step, meeting: m });
                }
            }
            MeetingPhase::Servicing(end) => {
                if now >= end {
                    push(out, Output::ServiceEnd { request: m.request });
                    m.phase = MeetingPhase::Leaving;
                    m.last_news = now;
                    self.set_state(State::Meeting { step, meeting: m });
                    self.advance_meeting(step, m, now, out);
                }
            }
            MeetingPhase::Leaving => {
                let everyone_ready = m.ready == m.owners;
                let quiet = now.saturating_since(m.last_news) >= self.config.linger;
                if everyone_ready || quiet {
                    // A last word, so that peers need not linger for this robot.
                    push(out, Output::Broadcast(self.message(&m)));
                    self.enter(step.saturating_add(1), now, out);
                }
            }
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use shared_proto::table::{Header, encode};

    const HASH: u64 = 0xfeed_beef;

    fn step(vertex: u16, primitive: Primitive, until: Interrupts, action: Action) -> Step {
        Step { vertex, primitive, until, action }
    }

    /// Robot `robot` of a team of 3: hold at 0; follow the road to 1 until
    /// at_intersection AND green_light; enter the lot 2 and serve request 0;
    /// leave to 3; hold at 3 and wait-and-leave request 1 (occurrence 0)
    /// with the other two.
    fn table(robot: u8) -> ([u8; 128], usize) {
        let others = PeerSet((0b111) & !(1 << robot));
        let steps = [
            step(0, Primitive::Hold, Interrupts::NONE, Action::None),
            step(
                1,
                Primitive::FollowRoad,
                Interrupts::AT_INTERSECTION.and(Interrupts::GREEN_LIGHT),
                Action::None,
            ),
            step(
                2,
                Primitive::EnterLot,
                Interrupts::AT_LOT.and(Interrupts::PARKED),
                Action::Serve { request: 0 },
            ),
            step(3, Primitive::LeaveLot, Interrupts::ON_ROAD, Action::None),
            step(
                3,
                Primitive::Hold,
                Interrupts::NONE,
                Action::WaitAndLeave { request: 1, occurrence: 0, peers: others },
            ),
        ];
        let header = Header { plan_hash: HASH, robot, team: 3, requests: 2, vertices: 4, steps: 5 };
        let mut buf = [0u8; 128];
        let n = encode(&header, &steps, &mut buf).unwrap().len();
        (buf, n)
    }

    fn t(ms: u64) -> Instant {
        Instant::from_millis(ms)
    }

    fn config() -> Config {
        Config::new(
            Duration::from_millis(1000),
            Duration::from_millis(100),
            Duration::from_millis(2000),
        )
    }

    fn send(e: &mut Executor<'_>, input: Input, at: u64) -> std::vec::Vec<Output> {
        e.handle(input, t(at)).into_iter().collect()
    }

    fn sensor(e: &mut Executor<'_>, s: Sensor, at: u64) -> std::vec::Vec<Output> {
        send(e, Input::Sensor(s), at)
    }

    fn msg(sender: u8, present: u64, ready: u64) -> SyncMessage {
        SyncMessage {
            mission: HASH,
            request: 1,
            occurrence: 0,
            sender,
            present: PeerSet(present),
            ready: PeerSet(ready),
        }
    }

    /// A robot-0 executor that has reached the meeting at time 10,000.
    fn at_meeting(bytes: &[u8]) -> Executor<'_> {
        let mut e = Executor::new(bytes, HASH, 0, config()).unwrap();
        send(&mut e, Input::Start, 0);
        send(&mut e, Input::Tick, 0);
        sensor(&mut e, Sensor::AtIntersection, 10);
        sensor(&mut e, Sensor::GreenLight, 20);
        sensor(&mut e, Sensor::AtLot, 30);
        sensor(&mut e, Sensor::Parked, 40);
        send(&mut e, Input::Tick, 1040);
        sensor(&mut e, Sensor::OnRoad, 9000);
        send(&mut e, Input::Tick, 10_000);
        assert!(matches!(e.state(), State::Meeting { step: 4, .. }), "{}", e.state());
        e
    }

    // === loading ===

    #[test]
    fn test_new_refuses_bad_tables() {
        let (buf, n) = table(0);
        assert!(Executor::new(&buf[..n], HASH, 0, config()).is_ok());
        assert_eq!(
            Executor::new(&buf[..n - 1], HASH, 0, config()).err(),
            Some(TableError::BadCrc {
                stored: u32::from_le_bytes([buf[n - 5], buf[n - 4], buf[n - 3], buf[n - 2]]),
                computed: shared_proto::table::CRC.checksum(&buf[..n - 5]),
            })
        );
        assert_eq!(Executor::new(&buf[..10], HASH, 0, config()).err(), Some(TableError::Truncated));
        let mut bad = buf;
        bad[0] = b'X';
        assert_eq!(Executor::new(&bad[..n], HASH, 0, config()).err(), Some(TableError::BadMagic));
        let mut bad = buf;
        bad[4] = 7;
        assert_eq!(
            Executor::new(&bad[..n], HASH, 0, config()).err(),
            Some(TableError::UnsupportedVersion(7))
        );
        let mut bad = buf;
        bad[30] ^= 0xff;
        assert!(matches!(
            Executor::new(&bad[..n], HASH, 0, config()),
            Err(TableError::BadCrc { .. })
        ));
        assert!(matches!(
            Executor::new(&buf[..n], 1, 0, config()),
            Err(TableError::ForeignMission { .. })
        ));
        assert_eq!(
            Executor::new(&buf[..n], HASH, 1, config()).err(),
            Some(TableError::ForeignRobot { expected: 1, found: 0 })
        );
    }

    #[test]
    fn test_meeting_never_serves_while_an_owner_is_down() {
        let (buf, n) = table(0);
        let mut e = at_meeting(&buf[..n]);
        e.set_absent(PeerSet(0b010));
        // Robots 1 and 2 are heard, but robot 1 is down (its process gone).
        send(&mut e, Input::Radio(msg(1, 0b011, 0)), 10_005);
        let out = send(&mut e, Input::Radio(msg(2, 0b111, 0)), 10_010);
        assert!(!out.iter().any(|o| matches!(o, Output::ServiceStart { .. })), "{out:?}");
        let out = send(&mut e, Input::Tick, 10_200);
        assert!(!out.iter().any(|o| matches!(o, Output::ServiceStart { .. })), "{out:?}");
        // Robot 1 is back.
        e.set_absent(PeerSet(0));
        let out = send(&mut e, Input::Tick, 10_400);
        assert!(out.contains(&Output::ServiceStart { request: 1, occurrence: Some(0) }), "{out:?}");
    }

    // === resume ===

    #[test]
    fn test_resume_drives_to_the_step_or_acts_at_once() {
        let (buf, n) = table(0);
        // Not arrived: drive into the lot of step 2, then serve as usual.
        let mut e = Executor::new(&buf[..n], HASH, 0, config()).unwrap();
        let out: std::vec::Vec<Output> = e.resume(2, false, t(5)).into_iter().collect();
        assert_eq!(out, [Output::Drive { primitive: Primitive::EnterLot, vertex: 2 }]);
        sensor(&mut e, Sensor::AtLot, 10);
        let out = sensor(&mut e, Sensor::Parked, 20);
        assert!(out.contains(&Output::ServiceStart { request: 0, occurrence: None }), "{out:?}");
        // Arrived: serve at once, with no drive.
        let mut e = Executor::new(&buf[..n], HASH, 0, config()).unwrap();
        let out: std::vec::Vec<Output> = e.resume(2, true, t(5)).into_iter().collect();
        assert_eq!(
            out,
            [
                Output::Progress { step: 2, vertex: 2 },
                Output::ServiceStart { request: 0, occurrence: None }
            ]
        );
        assert!(matches!(e.state(), State::Serving { step: 2, .. }));
        // Arrived at a meeting: waiting there, and the meeting needs the peers.
        let mut e = Executor::new(&buf[..n], HASH, 0, config()).unwrap();
        e.resume(4, true, t(5));
        assert!(matches!(e.state(), State::Meeting { step: 4, .. }), "{}", e.state());
        // Past the end: done; and only from Ready.
        let mut e = Executor::new(&buf[..n], HASH, 0, config()).unwrap();
        let out: std::vec::Vec<Output> = e.resume(9, false, t(5)).into_iter().collect();
        assert_eq!(out, [Output::Done]);
        assert!(e.is_done());
        let mut e = Executor::new(&buf[..n], HASH, 0, config()).unwrap();
        send(&mut e, Input::Start, 0);
        assert!(e.resume(3, true, t(1)).is_empty());
        assert!(matches!(e.state(), State::Moving { step: 0, .. }));
    }

    // === ready ===

    #[test]
    fn test_ready_waits_for_start() {
        let (buf, n) = table(0);
        let mut e = Executor::new(&buf[..n], HASH, 0, config()).unwrap();
        assert_eq!(e.state(), State::Ready);
        assert_eq!(e.poll_at(), None);
        assert!(send(&mut e, Input::Tick, 5).is_empty());
        assert!(sensor(&mut e, Sensor::AtLot, 5).is_empty());
        assert!(send(&mut e, Input::Radio(msg(1, 0b10, 0)), 5).is_empty());
        assert_eq!(e.state(), State::Ready);
        assert!(send(&mut e, Input::Start, 5).is_empty());
        assert!(matches!(e.state(), State::Moving { step: 0, .. }));
        assert_eq!(e.poll_at(), Some(t(5)), "a hold step is due at once");
    }

    // === moving ===

    #[test]
    fn test_moving_hold_then_drive() {
        let (buf, n) = table(0);
        let mut e = Executor::new(&buf[..n], HASH, 0, config()).unwrap();
        send(&mut e, Input::Start, 0);
        assert_eq!(
            send(&mut e, Input::Tick, 0),
            [
                Output::Progress { step: 0, vertex: 0 },
                Output::Drive { primitive: Primitive::FollowRoad, vertex: 1 },
            ]
        );
        assert_eq!(
            e.poll_at(),
            Some(t(600_000)),
            "moving waits for interrupts; only the watchdog is timed"
        );
    }

    #[test]
    fn test_moving_needs_every_interrupt() {
        let (buf, n) = table(0);
        let mut e = Executor::new(&buf[..n], HASH, 0, config()).unwrap();
        send(&mut e, Input::Start, 0);
        send(&mut e, Input::Tick, 0);
        // Either order; one interrupt alone is not enough.
        assert!(sensor(&mut e, Sensor::GreenLight, 1).is_empty());
        assert!(sensor(&mut e, Sensor::OnRoad, 2).is_empty());
        assert_eq!(
            sensor(&mut e, Sensor::AtIntersection, 3),
            [
                Output::Progress { step: 1, vertex: 1 },
                Output::Drive { primitive: Primitive::EnterLot, vertex: 2 },
            ]
        );
        // The interrupts of the last step do not count for the next one.
        assert!(sensor(&mut e, Sensor::Parked, 4).is_empty());
        assert!(matches!(e.state(), State::Moving { step: 2, .. }));
    }

    #[test]
    fn test_moving_obstacle_stops_and_clear_resumes() {
        let (buf, n) = table(0);
        let mut e = Executor::new(&buf[..n], HASH, 0, config()).unwrap();
        send(&mut e, Input::Start, 0);
        send(&mut e, Input::Tick, 0);
        assert_eq!(sensor(&mut e, Sensor::Obstacle, 1), [Output::Stop]);
        assert!(sensor(&mut e, Sensor::Obstacle, 2).is_empty(), "already stopped");
        assert!(matches!(e.state(), State::Moving { blocked: true, .. }));
        assert_eq!(
            sensor(&mut e, Sensor::Clear, 3),
            [Output::Drive { primitive: Primitive::FollowRoad, vertex: 1 }]
        );
        assert!(sensor(&mut e, Sensor::Clear, 4).is_empty());
    }

    #[test]
    fn test_moving_watchdog_reports_once() {
        let (buf, n) = table(0);
        let cfg = config().with_step_timeout(Duration::from_secs(60));
        let mut e = Executor::new(&buf[..n], HASH, 0, cfg).unwrap();
        send(&mut e, Input::Start, 0);
        send(&mut e, Input::Tick, 0);
        assert_eq!(e.poll_at(), Some(t(60_000)));
        assert!(send(&mut e, Input::Tick, 59_999).is_empty());
        assert_eq!(
            send(&mut e, Input::Tick, 60_000),
            [Output::Fault(Fault::StepTimeout { step: 1, vertex: 1 })]
        );
        assert_eq!(e.poll_at(), None);
        assert!(send(&mut e, Input::Tick, 90_000).is_empty(), "reported once");
        // The step still completes.
        sensor(&mut e, Sensor::AtIntersection, 90_001);
        assert!(
            sensor(&mut e, Sensor::GreenLight, 90_002)
                .contains(&Output::Progress { step: 1, vertex: 1 })
        );
    }

    // === serving ===

    #[test]
    fn test_serving_lasts_the_service_time() {
        let (buf, n) = table(0);
        let mut e = Executor::new(&buf[..n], HASH, 0, config()).unwrap();
        send(&mut e, Input::Start, 0);
        send(&mut e, Input::Tick, 0);
        sensor(&mut e, Sensor::AtIntersection, 1);
        sensor(&mut e, Sensor::GreenLight, 2);
        sensor(&mut e, Sensor::AtLot, 3);
        assert_eq!(
            sensor(&mut e, Sensor::Parked, 4),
            [
                Output::Progress { step: 2, vertex: 2 },
                Output::ServiceStart { request: 0, occurrence: None },
            ]
        );
        assert_eq!(e.poll_at(), Some(t(1004)));
        assert!(send(&mut e, Input::Tick, 1003).is_empty());
        assert!(sensor(&mut e, Sensor::OnRoad, 1003).is_empty(), "sensors wait while serving");
        assert_eq!(
            send(&mut e, Input::Tick, 1004),
            [
                Output::ServiceEnd { request: 0 },
                Output::Drive { primitive: Primitive::LeaveLot, vertex: 3 },
            ]
        );
    }

    // === meeting ===

    #[test]
    fn test_meeting_broadcasts_and_rebroadcasts() {
        let (buf, n) = table(0);
        let mut e = Executor::new(&buf[..n], HASH, 0, config()).unwrap();
        send(&mut e, Input::Start, 0);
        send(&mut e, Input::Tick, 0);
        for (s, at) in [
            (Sensor::AtIntersection, 1),
            (Sensor::GreenLight, 2),
            (Sensor::AtLot, 3),
            (Sensor::Parked, 4),
        ] {
            sensor(&mut e, s, at);
        }
        send(&mut e, Input::Tick, 1004);
        sensor(&mut e, Sensor::OnRoad, 5000);
        assert_eq!(
            send(&mut e, Input::Tick, 5000),
            [
                Output::Progress { step: 4, vertex: 3 },
                Output::Waiting { request: 1, occurrence: 0, missing: PeerSet(0b110) },
                Output::Broadcast(msg(0, 0b001, 0)),
            ]
        );
        assert_eq!(e.poll_at(), Some(t(5100)));
        assert!(send(&mut e, Input::Tick, 5099).is_empty());
        assert_eq!(send(&mut e, Input::Tick, 5100), [Output::Broadcast(msg(0, 0b001, 0))]);
    }

    #[test]
    fn test_meeting_services_only_when_every_owner_is_there() {
        let (buf, n) = table(0);
        let mut e = at_meeting(&buf[..n]);
        assert_eq!(
            send(&mut e, Input::Radio(msg(1, 0b010, 0)), 10_001),
            [Output::Waiting { request: 1, occurrence: 0, missing: PeerSet(0b100) }]
        );
        assert!(matches!(
            e.state(),
            State::Meeting { meeting: Meeting { phase: MeetingPhase::Waiting, .. }, .. }
        ));
        assert_eq!(
            send(&mut e, Input::Radio(msg(2, 0b100, 0)), 10_002),
            [
                Output::Waiting { request: 1, occurrence: 0, missing: PeerSet(0) },
                Output::ServiceStart { request: 1, occurrence: Some(0) },
            ]
        );
        // It tells the others at once that it is ready.
        assert_eq!(send(&mut e, Input::Tick, 10_002), [Output::Broadcast(msg(0, 0b111, 0b001))]);
    }

    #[test]
    fn test_meeting_takes_presence_first_hand_only() {
        let (buf, n) = table(0);
        let mut e = at_meeting(&buf[..n]);
        // Robot 1 says it has heard robot 2 (and that 2 is ready): robot 0
        // believes robot 1 for itself alone, and waits to hear 2.
        let out = send(&mut e, Input::Radio(msg(1, 0b110, 0b110)), 10_001);
        assert_eq!(out, [Output::Waiting { request: 1, occurrence: 0, missing: PeerSet(0b100) }]);
        let out = send(&mut e, Input::Tick, 10_300);
        assert!(!out.iter().any(|o| matches!(o, Output::ServiceStart { .. })), "{out:?}");
        let out = send(&mut e, Input::Radio(msg(2, 0b100, 0)), 10_400);
        assert!(out.contains(&Output::ServiceStart { request: 1, occurrence: Some(0) }), "{out:?}");
    }

    #[test]
    fn test_meeting_ignores_other_meetings_and_missions() {
        let (buf, n) = table(0);
        let mut e = at_meeting(&buf[..n]);
        let others = [
            SyncMessage { occurrence: 1, ..msg(1, 0b111, 0) },
            SyncMessage { request: 0, ..msg(1, 0b111, 0) },
            SyncMessage { mission: 7, ..msg(1, 0b111, 0) },
            msg(0, 0b111, 0),
            msg(5, 0b111, 0),
        ];
        for m in others {
            assert!(send(&mut e, Input::Radio(m), 10_001).is_empty(), "{m:?}");
        }
        assert_eq!(e.foreign_messages(), 1);
        assert!(matches!(
            e.state(),
            State::Meeting {
                meeting: Meeting { phase: MeetingPhase::Waiting, present: PeerSet(1), .. },
                ..
            }
        ));
    }

    #[test]
    fn test_meeting_duplicates_are_harmless() {
        let (buf, n) = table(0);
        let mut e = at_meeting(&buf[..n]);
        send(&mut e, Input::Radio(msg(1, 0b010, 0)), 10_001);
        assert!(send(&mut e, Input::Radio(msg(1, 0b010, 0)), 10_002).is_empty());
        // An old message (fewer robots known) after a newer one changes nothing.
        send(&mut e, Input::Radio(msg(2, 0b110, 0)), 10_003);
        let State::Meeting { meeting, .. } = e.state() else { panic!() };
        assert_eq!(meeting.present, PeerSet(0b111));
    }

    // === leaving ===

    /// Robot 0 at the meeting, everyone present, serviced by time 11,001.
    fn serviced(bytes: &[u8]) -> Executor<'_> {
        let mut e = at_meeting(bytes);
        send(&mut e, Input::Radio(msg(1, 0b111, 0b010)), 10_001);
        send(&mut e, Input::Radio(msg(2, 0b111, 0)), 10_001);
        let out = send(&mut e, Input::Tick, 11_001);
        assert!(out.contains(&Output::ServiceEnd { request: 1 }), "{out:?}");
        assert!(matches!(
            e.state(),
            State::Meeting { meeting: Meeting { phase: MeetingPhase::Leaving, .. }, .. }
        ));
        e
    }

    #[test]
    fn test_leaving_once_every_owner_is_ready() {
        let (buf, n) = table(0);
        let mut e = serviced(&buf[..n]);
        let out = send(&mut e, Input::Radio(msg(2, 0b111, 0b100)), 11_050);
        assert_eq!(out, [Output::Broadcast(msg(0, 0b111, 0b111)), Output::Done]);
        assert!(e.is_done());
    }

    #[test]
    fn test_leaving_lingers_while_a_peer_may_need_it() {
        let (buf, n) = table(0);
        let mut e = serviced(&buf[..n]);
        // Robot 2 is not known ready; it spoke last at 12,000 (not ready).
        send(&mut e, Input::Radio(msg(2, 0b101, 0)), 12_000);
        assert!(e.poll_at().is_some_and(|p| p <= t(14_000)));
        let mut now = 12_000;
        while now < 14_000 {
            now += 100;
            let out = send(&mut e, Input::Tick, now);
            if now < 14_000 {
                assert!(!out.contains(&Output::Done), "left at {now}");
            } else {
                assert!(out.contains(&Output::Done), "still there at {now}: {out:?}");
            }
        }
    }

    // === done ===

    #[test]
    fn test_done_ignores_everything() {
        let (buf, n) = table(0);
        let mut e = serviced(&buf[..n]);
        send(&mut e, Input::Radio(msg(2, 0b111, 0b111)), 11_050);
        assert!(e.is_done());
        for input in [
            Input::Start,
            Input::Tick,
            Input::Sensor(Sensor::AtLot),
            Input::Radio(msg(1, 0b111, 0b111)),
        ] {
            assert!(send(&mut e, input, 20_000).is_empty());
        }
        assert_eq!(e.poll_at(), None);
        assert_eq!(e.state().to_string(), "done");
    }

    #[test]
    fn test_sensor_codes_round_trip() {
        for s in Sensor::ALL {
            assert_eq!(Sensor::from_code(s.code()), Some(s));
        }
        assert_eq!(Sensor::from_code(8), None);
    }

    #[test]
    fn test_memory_is_small() {
        assert!(
            core::mem::size_of::<Executor<'static>>() <= 208,
            "{}",
            core::mem::size_of::<Executor<'static>>()
        );
        assert!(core::mem::size_of::<Outputs>() <= 6 * 48 + 8);
    }
}
