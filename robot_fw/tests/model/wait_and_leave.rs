//! A model of wait-and-leave for [`super::explore`]: the **real**
//! `robot_fw` executor, one per robot, each with a table of meeting steps,
//! over a network that may lose, duplicate, reorder and delay every frame,
//! with crashes. Time enters as inputs: a robot's timer fires (its clock
//! jumps to the executor's `poll_at`, and it handles `Tick`) in any order
//! with every delivery, so every relative timing of the robots and the
//! network is explored. States are merged by what the executors' futures
//! depend on: each executor's state with its times taken relative to its
//! own clock (the executor compares instants and adds durations only).
//!
//! The network is a set of frames in flight, each to one robot: a delivery
//! may keep the frame (a duplicate can come later) or take it, any frame
//! may be delivered first (reordering, any delay), and a lossy network may
//! drop it. One reduction keeps the state space finite and small: a frame
//! still in flight to a robot when its sender broadcasts a newer one for
//! the same meeting that says at least as much (a sender's `present` and
//! `ready` only grow within a meeting) is merged into the newer one. The
//! receiver's state after the older and the newer frame is its state after
//! the newer alone, except the base of its linger (`last_news`), which an
//! older frame can only move later: it delays a robot's leaving, never
//! makes a service happen (the docs say so where the linger is discussed). A crash stops a robot (its frames in flight are lost); the
//! others learn it from liveliness later (`Notice`, the executor's
//! `set_absent`); with restarts the robot comes back as a new process
//! resumed where the station would resume it, or the station aborts the
//! run when the robot crashed inside a shared service that had begun.

use std::collections::BTreeSet;
use std::hash::{Hash, Hasher};

use robot_fw::executor::{MeetingPhase, State};
use robot_fw::time::{Duration, Instant};
use robot_fw::{Config, Executor, Input, Output};
use shared_proto::sync::SyncMessage;
use shared_proto::table::{Action, Header, Interrupts, PeerSet, Primitive, Step, encode};

use super::explore::Model;

const PLAN: u64 = 0x5afe_0000_0000_0001;

/// One shared service a robot takes part in: the request, its occurrence,
/// and every owner of that occurrence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Meet {
    /// The request.
    pub request: u16,
    /// The occurrence.
    pub occurrence: u16,
    /// Its owners.
    pub owners: PeerSet,
}

/// What may go wrong.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Faults {
    /// Frames may be lost.
    pub loss: bool,
    /// Robots that may crash (a bit set), at most one crash in a run.
    pub crash: u64,
    /// A crashed robot comes back (crash-restart) instead of staying down.
    pub restart: bool,
}

/// A bug planted between the network and the executors, to show that the
/// checker finds what it is meant to find.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Planted {
    /// Each frame reaches the receiver as if from an owner it has not
    /// heard yet (a sender taken for another): a robot may serve when all
    /// but one owner are there.
    ServeOneShort,
    /// The receiver never learns who is ready (`ready` is not merged).
    ForgetReady,
    /// The first frame a robot hears at a meeting says everyone is ready:
    /// it leaves on the first message.
    LeaveOnFirst,
}

/// One configuration to check.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Its name.
    pub name: &'static str,
    /// Each robot's meetings, in its order.
    pub plans: Vec<Vec<Meet>>,
    /// What may go wrong.
    pub faults: Faults,
    /// A planted bug, if any.
    pub planted: Option<Planted>,
}

impl Scenario {
    fn robots(&self) -> usize {
        self.plans.len()
    }

    /// One meeting of `n` owners.
    pub fn one_meeting(n: usize, faults: Faults) -> Scenario {
        let owners = PeerSet((1u64 << n) - 1);
        let m = Meet { request: 0, occurrence: 0, owners };
        Scenario { name: "one meeting", plans: vec![vec![m]; n], faults, planted: None }
    }

    /// Two meetings of one request in sequence, by the same `n` owners
    /// (occurrences 0 then 1: they must never mix).
    pub fn two_occurrences(n: usize, faults: Faults) -> Scenario {
        let owners = PeerSet((1u64 << n) - 1);
        let plan = vec![
            Meet { request: 0, occurrence: 0, owners },
            Meet { request: 0, occurrence: 1, owners },
        ];
        Scenario {
            name: "two occurrences of one request",
            plans: vec![plan; n],
            faults,
            planted: None,
        }
    }

    /// The paper's H1 and H2 with different owner sets: robots 0 and 1
    /// meet for request 0, then robots 1 and 2 for request 1.
    pub fn two_requests(faults: Faults) -> Scenario {
        let h1 = Meet { request: 0, occurrence: 0, owners: PeerSet(0b011) };
        let h2 = Meet { request: 1, occurrence: 0, owners: PeerSet(0b110) };
        Scenario {
            name: "two requests, different owners",
            plans: vec![vec![h1], vec![h1, h2], vec![h2]],
            faults,
            planted: None,
        }
    }

    /// One request's two occurrences with different owners: robots 0 and 1
    /// serve occurrence 0, then robots 0 and 2 occurrence 1; robot 2 may
    /// arrive (and broadcast) long before robot 0 has served occurrence 0.
    pub fn late_owner(faults: Faults) -> Scenario {
        let first = Meet { request: 0, occurrence: 0, owners: PeerSet(0b011) };
        let second = Meet { request: 0, occurrence: 1, owners: PeerSet(0b101) };
        Scenario {
            name: "an owner arrives while another serves an earlier occurrence",
            plans: vec![vec![first, second], vec![first], vec![second]],
            faults,
            planted: None,
        }
    }

    /// The same scenario with a planted bug.
    #[must_use]
    pub fn with_bug(mut self, bug: Planted) -> Scenario {
        self.planted = Some(bug);
        self
    }
}

/// The executor's timings in the model: what matters is their order
/// (a rebroadcast comes sooner than the end of a service, which comes
/// sooner than the linger), not their size.
pub fn config() -> Config {
    Config::new(
        Duration::from_millis(SERVICE),
        Duration::from_millis(1),
        Duration::from_millis(LINGER),
    )
}

/// The service time of the model's executors, in its milliseconds.
const SERVICE: u64 = 1;

/// The linger of the model's executors, in its milliseconds.
const LINGER: u64 = 2;

/// One robot.
#[derive(Clone, Debug)]
pub struct Robot {
    exec: Executor<'static>,
    now: Instant,
    up: bool,
}

/// One state of the model.
#[derive(Clone, Debug)]
pub struct WalState {
    robots: Vec<Robot>,
    /// Frames in flight: to whom, and the message.
    net: BTreeSet<(u8, Msg)>,
    /// Each robot's shared services begun, in order.
    served: Vec<Vec<(u16, u16)>>,
    /// Robots the others know are down (liveliness).
    noticed: u64,
    crashes_left: u8,
    /// The station aborted the run (a crash inside a begun service).
    aborted: bool,
    /// Which robots heard a frame at their current meeting (a planted bug
    /// uses it).
    heard: u64,
    /// Each robot's clock (ms) when it last had news at its meeting: its
    /// arrival, the end of its service, or a frame of an owner that was
    /// not ready (the linger rule's base, kept apart from the executor's).
    news: Vec<u64>,
    /// Each robot's clock when its current shared service began.
    began: Vec<u64>,
    /// Each robot's last report of whom it waits for.
    reported: Vec<Option<u64>>,
    violation: Option<String>,
}

impl WalState {
    /// Whether robot `o` is now at the meeting for `(request, occurrence)`.
    fn in_meeting(&self, o: usize, request: u16, occurrence: u16) -> bool {
        matches!(self.robots[o].exec.state(), State::Meeting { meeting, .. }
            if meeting.request == request && meeting.occurrence == occurrence)
    }

    /// Whether robot `o` has reached the meeting for `(request,
    /// occurrence)`: it is there, or it has served it.
    fn reached(&self, o: usize, request: u16, occurrence: u16) -> bool {
        self.served[o].contains(&(request, occurrence)) || self.in_meeting(o, request, occurrence)
    }

    /// Tells every robot that is up which others are known to be down.
    fn tell_absent(&mut self) {
        for (k, robot) in self.robots.iter_mut().enumerate() {
            if robot.up {
                robot.exec.set_absent(PeerSet(self.noticed & !(1 << k)));
            }
        }
    }
}

/// A frame, ordered for the set of frames in flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Msg {
    sender: u8,
    request: u16,
    occurrence: u16,
    present: u64,
    ready: u64,
}

impl Msg {
    fn of(m: &SyncMessage) -> Msg {
        Msg {
            sender: m.sender,
            request: m.request,
            occurrence: m.occurrence,
            present: m.present.0,
            ready: m.ready.0,
        }
    }

    /// Whether `newer` (of the same sender and meeting) says everything
    /// this frame says.
    fn supersededby(&self, newer: &Msg) -> bool {
        self.sender == newer.sender
            && self.request == newer.request
            && self.occurrence == newer.occurrence
            && self.present & !newer.present == 0
            && self.ready & !newer.ready == 0
    }

    fn sync(self) -> SyncMessage {
        SyncMessage {
            mission: PLAN,
            request: self.request,
            occurrence: self.occurrence,
            sender: self.sender,
            present: PeerSet(self.present),
            ready: PeerSet(self.ready),
        }
    }
}

/// A step of the model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Act {
    /// Robot `.0`'s timer fires.
    Tick(u8),
    /// A frame in flight reaches robot `to`; `keep`: a copy stays in flight.
    Deliver {
        /// The receiver.
        to: u8,
        /// The frame.
        msg: Msg,
        /// A duplicate stays in flight.
        keep: bool,
    },
    /// A frame in flight is lost.
    Lose {
        /// The receiver it was for.
        to: u8,
        /// The frame.
        msg: Msg,
    },
    /// Robot `.0` crashes.
    Crash(u8),
    /// The others learn from liveliness that robot `.0` is down.
    Notice(u8),
    /// Robot `.0` comes back as a new process, resumed by the station.
    Restart(u8),
}

/// The model of one scenario.
#[derive(Debug)]
pub struct WalModel {
    scenario: Scenario,
    tables: Vec<&'static [u8]>,
    /// The renamings of robots that map the scenario onto itself.
    symmetries: Vec<Vec<usize>>,
}

impl WalModel {
    /// The model of `scenario`: each robot's table made of its meetings
    /// (a hold at the meeting place, then wait-and-leave).
    pub fn new(scenario: Scenario) -> WalModel {
        let n = scenario.robots();
        let tables = (0..n)
            .map(|r| {
                let steps: Vec<Step> = scenario.plans[r]
                    .iter()
                    .map(|m| Step {
                        vertex: m.request,
                        primitive: Primitive::Hold,
                        until: Interrupts::NONE,
                        action: Action::WaitAndLeave {
                            request: m.request,
                            occurrence: m.occurrence,
                            peers: PeerSet(m.owners.0 & !(1 << r)),
                        },
                    })
                    .collect();
                let header = Header {
                    plan_hash: PLAN,
                    robot: r as u8,
                    team: n as u8,
                    requests: 4,
                    vertices: 4,
                    steps: steps.len() as u16,
                };
                let mut buf = vec![0u8; 64 + 16 * steps.len()];
                let len = encode(&header, &steps, &mut buf).expect("a model table").len();
                buf.truncate(len);
                &*Box::leak(buf.into_boxed_slice())
            })
            .collect();
        // A renaming is a symmetry when every robot's plan becomes its
        // image's (owners renamed), and the faults are the same.
        let symmetries = permutations(n)
            .into_iter()
            .filter(|p| {
                let f = scenario.faults.crash;
                remap(f, p) == f
                    && (0..n).all(|i| {
                        let mine = &scenario.plans[i];
                        let theirs = &scenario.plans[p[i]];
                        mine.len() == theirs.len()
                            && mine.iter().zip(theirs).all(|(a, b)| {
                                a.request == b.request
                                    && a.occurrence == b.occurrence
                                    && remap(a.owners.0, p) == b.owners.0
                            })
                    })
            })
            .collect();
        WalModel { scenario, tables, symmetries }
    }

    fn executor(&self, r: usize) -> Executor<'static> {
        Executor::new(self.tables[r], PLAN, r as u8, config()).expect("a model table loads")
    }

    fn owners(&self, request: u16, occurrence: u16) -> Option<PeerSet> {
        self.scenario
            .plans
            .iter()
            .flatten()
            .find(|m| m.request == request && m.occurrence == occurrence)
            .map(|m| m.owners)
    }

    /// Carries out robot `r`'s outputs: broadcasts go in flight to every
    /// other robot that is up; a service start is checked.
    fn outputs(&self, s: &mut WalState, r: usize, outs: &[Output]) {
        for o in outs {
            match *o {
                Output::Broadcast(m) => {
                    let m = Msg::of(&m);
                    for d in 0..s.robots.len() {
                        if d != r && s.robots[d].up {
                            // A frame in flight that this one supersedes
                            // (same sender and meeting, no more known)
                            // merges with it: see the module's docs.
                            s.net.retain(|&(to, old)| {
                                !(usize::from(to) == d && old.supersededby(&m))
                            });
                            s.net.insert((d as u8, m));
                        }
                    }
                }
                Output::ServiceStart { request, occurrence: Some(k) } => {
                    self.check_service(s, r, request, k);
                    s.served[r].push((request, k));
                    s.began[r] = s.robots[r].now.total_millis();
                }
                Output::ServiceEnd { request } => {
                    // A shared service lasts the configured service time.
                    let lasted = s.robots[r].now.total_millis().saturating_sub(s.began[r]);
                    if lasted < SERVICE && s.violation.is_none() {
                        s.violation = Some(format!(
                            "robot {r} ended its service of request {request} after {lasted} ms, less than the service time"
                        ));
                    }
                }
                Output::Waiting { request, occurrence, missing } => {
                    // The report of whom it waits for is the owners it has
                    // not heard (the station's progress lines show it).
                    let heard = match s.robots[r].exec.state() {
                        State::Meeting { meeting, .. }
                            if meeting.request == request && meeting.occurrence == occurrence =>
                        {
                            Some(meeting.owners.0 & !meeting.present.0)
                        }
                        _ => None,
                    };
                    if heard != Some(missing.0) && s.violation.is_none() {
                        s.violation = Some(format!(
                            "robot {r} reported waiting for {:#b} at request {request} occurrence {occurrence}, but it has not heard {heard:?}",
                            missing.0
                        ));
                    }
                    s.reported[r] = Some(missing.0);
                }
                _ => {}
            }
        }
    }

    /// Safety at the moment robot `r` begins serving `(request, k)`.
    fn check_service(&self, s: &mut WalState, r: usize, request: u16, k: u16) {
        if s.violation.is_some() {
            return;
        }
        let Some(owners) = self.owners(request, k) else {
            s.violation = Some(format!(
                "robot {r} served request {request} occurrence {k}, which has no owners"
            ));
            return;
        };
        if !owners.contains(r) {
            s.violation = Some(format!(
                "robot {r} served request {request} occurrence {k}, which it does not own"
            ));
            return;
        }
        if s.served[r].contains(&(request, k)) {
            s.violation = Some(format!("robot {r} served request {request} occurrence {k} twice"));
            return;
        }
        for o in (0..s.robots.len()).filter(|&o| o != r && owners.contains(o)) {
            if !s.reached(o, request, k) {
                s.violation = Some(format!(
                    "robot {r} served request {request} occurrence {k} before robot {o} was there"
                ));
                return;
            }
            if !s.robots[o].up && s.noticed & (1 << o) != 0 {
                s.violation = Some(format!(
                    "robot {r} served request {request} occurrence {k} while robot {o} was known to be down"
                ));
                return;
            }
        }
    }

    /// Drops frames in flight whose delivery can change nothing, now or
    /// later: to a robot that is done, or for a meeting it has left (the
    /// executor ignores both).
    fn prune(&self, s: &mut WalState) {
        let keep = |s: &WalState, r: usize, m: &Msg| {
            let left = s.served[r].contains(&(m.request, m.occurrence))
                && !s.in_meeting(r, m.request, m.occurrence);
            !s.robots[r].exec.is_done() && !left
        };
        let net = std::mem::take(&mut s.net);
        s.net = net.into_iter().filter(|(to, m)| keep(s, usize::from(*to), m)).collect();
    }

    /// A frame as the planted bug makes the receiver see it.
    fn corrupt(&self, s: &WalState, to: usize, m: Msg) -> Msg {
        match self.scenario.planted {
            None => m,
            Some(Planted::ServeOneShort) => {
                let owners = self.owners(m.request, m.occurrence).map_or(0, |o| o.0);
                let known = match s.robots[to].exec.state() {
                    State::Meeting { meeting, .. }
                        if meeting.request == m.request && meeting.occurrence == m.occurrence =>
                    {
                        meeting.present.0
                    }
                    _ => 0,
                };
                let missing = owners & !known & !(1 << to);
                // The frame comes as if from the lowest owner the receiver
                // has not heard (a sender taken for another): presence is
                // first-hand, so this is how a robot could believe an owner
                // there that is not.
                if missing == 0 { m } else { Msg { sender: missing.trailing_zeros() as u8, ..m } }
            }
            Some(Planted::ForgetReady) => Msg { ready: 0, ..m },
            Some(Planted::LeaveOnFirst) if s.heard & (1 << to) == 0 => {
                let owners = self.owners(m.request, m.occurrence).map_or(0, |o| o.0);
                Msg { present: owners, ready: owners, ..m }
            }
            Some(Planted::LeaveOnFirst) => m,
        }
    }

    /// After robot `r` moved from state `before` (on a frame `heard`, or a
    /// timer): the ghost news of the linger rule, and the rule itself: a
    /// robot leaves a meeting before every owner is known ready only after
    /// `linger` without news.
    fn follow(&self, s: &mut WalState, r: usize, before: State, heard: Option<Msg>) {
        let now = s.robots[r].now.total_millis();
        let after = s.robots[r].exec.state();
        let meeting = |st: State| match st {
            State::Meeting { meeting, .. } => Some(meeting),
            _ => None,
        };
        let (b, a) = (meeting(before), meeting(after));
        let same = |x: &robot_fw::executor::Meeting, y: &robot_fw::executor::Meeting| {
            x.request == y.request && x.occurrence == y.occurrence
        };
        match (b, a) {
            (Some(x), Some(y)) if same(&x, &y) => {
                if !matches!(x.phase, MeetingPhase::Leaving)
                    && matches!(y.phase, MeetingPhase::Leaving)
                {
                    s.news[r] = now;
                }
            }
            (Some(x), _) => {
                s.heard &= !(1 << r);
                // It left meeting x.
                let told = heard.map_or(0, |m| {
                    if m.request == x.request && m.occurrence == x.occurrence { m.ready } else { 0 }
                });
                let all_ready = (x.ready.0 | told) & x.owners.0 == x.owners.0;
                if !all_ready && now.saturating_sub(s.news[r]) < LINGER && s.violation.is_none() {
                    s.violation = Some(format!(
                        "robot {r} left the meeting for request {} occurrence {} {} ms after news, before every owner was known ready",
                        x.request,
                        x.occurrence,
                        now.saturating_sub(s.news[r])
                    ));
                }
                if a.is_some() {
                    s.news[r] = now;
                }
            }
            (None, Some(_)) => {
                s.heard &= !(1 << r);
                s.news[r] = now;
            }
            (None, None) => {}
        }
    }

    /// Knowledge soundness, in every state: what a robot at a meeting
    /// believes of its peers is true. Every owner in its `present` has
    /// reached the meeting (it is there, or served it), and every owner in
    /// its `ready` has begun serving it. Services are safe because of this.
    fn unsound(s: &WalState) -> Option<String> {
        for (r, robot) in s.robots.iter().enumerate() {
            let State::Meeting { meeting: m, .. } = robot.exec.state() else { continue };
            if !robot.up {
                continue;
            }
            // While it waits, its last report of whom it waits for is
            // current (the station shows it).
            let missing = m.owners.0 & !m.present.0;
            if matches!(m.phase, MeetingPhase::Waiting) && s.reported[r] != Some(missing) {
                return Some(format!(
                    "robot {r} waits for {missing:#b} at request {} occurrence {}, but last reported {:?}",
                    m.request, m.occurrence, s.reported[r]
                ));
            }
            for o in (0..s.robots.len()).filter(|&o| o != r) {
                if m.present.contains(o) && !s.reached(o, m.request, m.occurrence) {
                    return Some(format!(
                        "robot {r} believes robot {o} is at the meeting for request {} occurrence {}, and it is not",
                        m.request, m.occurrence
                    ));
                }
                if m.ready.contains(o) && !s.served[o].contains(&(m.request, m.occurrence)) {
                    return Some(format!(
                        "robot {r} believes robot {o} is ready for request {} occurrence {}, and it has not begun serving",
                        m.request, m.occurrence
                    ));
                }
            }
        }
        None
    }

    /// The hash of `s` with robot `i` renamed `p[i]`.
    /// What robot `i`'s part of `s` is, whatever the robots' names: its
    /// state with sets of robots as their sizes, its services, the frames
    /// to and from it.
    fn signature(s: &WalState, i: usize) -> u64 {
        let mut h = std::collections::hash_map::DefaultHasher::new();
        let r = &s.robots[i];
        r.up.hash(&mut h);
        match r.exec.state() {
            State::Ready => 0u8.hash(&mut h),
            State::Done => 1u8.hash(&mut h),
            State::Moving { step, .. } => (2u8, step).hash(&mut h),
            State::Serving { step, .. } => (3u8, step).hash(&mut h),
            State::Meeting { step, meeting: m } => {
                let phase = match m.phase {
                    MeetingPhase::Waiting => 0u8,
                    MeetingPhase::Servicing(_) => 1,
                    MeetingPhase::Leaving => 2,
                };
                (4u8, step, phase, m.present.0.count_ones(), m.ready.0.count_ones()).hash(&mut h);
            }
        }
        s.served[i].hash(&mut h);
        let to = s.net.iter().filter(|(t, _)| usize::from(*t) == i).count();
        let from = s.net.iter().filter(|(_, m)| usize::from(m.sender) == i).count();
        (to, from, s.noticed >> i & 1, s.heard >> i & 1).hash(&mut h);
        h.finish()
    }

    fn hash_under(&self, s: &WalState, p: &[usize]) -> u64 {
        let mut h = std::collections::hash_map::DefaultHasher::new();
        let n = s.robots.len();
        let mut order = vec![0; n];
        for (i, &j) in p.iter().enumerate() {
            order[j] = i;
        }
        for &i in &order {
            let r = &s.robots[i];
            r.up.hash(&mut h);
            let now = r.now;
            match r.exec.state() {
                State::Ready => 0u8.hash(&mut h),
                State::Done => 1u8.hash(&mut h),
                State::Moving { step, seen, blocked, since: t } => {
                    (2u8, step, seen.bits(), blocked, since(t, now, 1_000)).hash(&mut h);
                }
                State::Serving { step, until } => (3u8, step, rel(until, now)).hash(&mut h),
                State::Meeting { step, meeting: m } => {
                    // The linger's base matters only while leaving.
                    let phase = match m.phase {
                        MeetingPhase::Waiting => (0u8, 0),
                        MeetingPhase::Servicing(end) => (1, rel(end, now)),
                        MeetingPhase::Leaving => (2, since(m.last_news, now, LINGER)),
                    };
                    // The ghost news matters only while leaving (it is set
                    // when leaving begins).
                    if matches!(m.phase, MeetingPhase::Leaving) {
                        now.total_millis().saturating_sub(s.news[i]).min(LINGER).hash(&mut h);
                    }
                    if matches!(m.phase, MeetingPhase::Servicing(_)) {
                        now.total_millis().saturating_sub(s.began[i]).min(SERVICE).hash(&mut h);
                    }
                    if matches!(m.phase, MeetingPhase::Waiting) {
                        s.reported[i].map(|b| remap(b, p)).hash(&mut h);
                    }
                    let sets = (remap(m.present.0, p), remap(m.ready.0, p));
                    (4u8, step, m.request, m.occurrence, sets).hash(&mut h);
                    (phase, rel(m.next_broadcast, now)).hash(&mut h);
                }
            }
            s.served[i].hash(&mut h);
        }
        let net: BTreeSet<(usize, Msg)> = s
            .net
            .iter()
            .map(|&(to, m)| {
                let sender = p[usize::from(m.sender)] as u8;
                let (present, ready) = (remap(m.present, p), remap(m.ready, p));
                (p[usize::from(to)], Msg { sender, present, ready, ..m })
            })
            .collect();
        net.hash(&mut h);
        let bits = (remap(s.noticed, p), remap(s.heard, p));
        (bits, s.crashes_left, s.aborted, s.violation.is_some()).hash(&mut h);
        h.finish()
    }
}

/// `bits` with robot `i` renamed `p[i]`.
fn remap(bits: u64, p: &[usize]) -> u64 {
    p.iter().enumerate().filter(|&(i, _)| bits & (1 << i) != 0).fold(0, |m, (_, &j)| m | 1 << j)
}

/// Every permutation of `0..n`.
fn permutations(n: usize) -> Vec<Vec<usize>> {
    if n == 0 {
        return vec![Vec::new()];
    }
    let mut out = Vec::new();
    for p in permutations(n - 1) {
        for at in 0..=p.len() {
            let mut q = p.clone();
            q.insert(at, n - 1);
            out.push(q);
        }
    }
    out
}

fn rel(t: Instant, now: Instant) -> u64 {
    t.total_millis().saturating_sub(now.total_millis())
}

fn since(t: Instant, now: Instant, cap: u64) -> u64 {
    now.total_millis().saturating_sub(t.total_millis()).min(cap)
}

impl Model for WalModel {
    type State = WalState;
    type Action = Act;

    fn init(&self) -> Vec<WalState> {
        let n = self.scenario.robots();
        let mut s = WalState {
            robots: Vec::new(),
            net: BTreeSet::new(),
            served: vec![Vec::new(); n],
            noticed: 0,
            crashes_left: u8::from(self.scenario.faults.crash != 0),
            aborted: false,
            heard: 0,
            news: vec![0; n],
            began: vec![0; n],
            reported: vec![None; n],
            violation: None,
        };
        for r in 0..n {
            s.robots.push(Robot { exec: self.executor(r), now: Instant::ZERO, up: true });
        }
        for r in 0..n {
            let outs = s.robots[r].exec.handle(Input::Start, Instant::ZERO);
            self.outputs(&mut s, r, &outs);
        }
        vec![s]
    }

    fn actions(&self, s: &WalState, out: &mut Vec<Act>) {
        if s.aborted || s.violation.is_some() {
            return;
        }
        let f = self.scenario.faults;
        for (r, robot) in s.robots.iter().enumerate() {
            if robot.up {
                if robot.exec.poll_at().is_some() {
                    out.push(Act::Tick(r as u8));
                }
                if f.crash & (1 << r) != 0 && s.crashes_left > 0 && !robot.exec.is_done() {
                    out.push(Act::Crash(r as u8));
                }
            } else {
                if s.noticed & (1 << r) == 0 {
                    out.push(Act::Notice(r as u8));
                }
                if f.restart && s.noticed & (1 << r) != 0 {
                    out.push(Act::Restart(r as u8));
                }
            }
        }
        for &(to, msg) in &s.net {
            out.push(Act::Deliver { to, msg, keep: false });
            out.push(Act::Deliver { to, msg, keep: true });
            if f.loss {
                out.push(Act::Lose { to, msg });
            }
        }
    }

    fn next(&self, s: &WalState, a: &Act) -> Option<WalState> {
        let mut s = s.clone();
        match *a {
            Act::Tick(r) => {
                let r = usize::from(r);
                let at = s.robots[r].exec.poll_at()?;
                let now = if at > s.robots[r].now { at } else { s.robots[r].now };
                s.robots[r].now = now;
                let before = s.robots[r].exec.state();
                let outs = s.robots[r].exec.handle(Input::Tick, now);
                self.follow(&mut s, r, before, None);
                self.outputs(&mut s, r, &outs);
            }
            Act::Deliver { to, msg, keep } => {
                if !keep {
                    s.net.remove(&(to, msg));
                }
                let r = usize::from(to);
                if !s.robots[r].up {
                    return None;
                }
                let seen = self.corrupt(&s, r, msg);
                let before = s.robots[r].exec.state();
                let now = s.robots[r].now;
                if s.in_meeting(r, msg.request, msg.occurrence) {
                    s.heard |= 1 << r;
                    if seen.ready & (1 << seen.sender) == 0 {
                        s.news[r] = now.total_millis();
                    }
                }
                let outs = s.robots[r].exec.handle(Input::Radio(seen.sync()), now);
                self.follow(&mut s, r, before, Some(seen));
                self.outputs(&mut s, r, &outs);
            }
            Act::Lose { to, msg } => {
                s.net.remove(&(to, msg));
            }
            Act::Crash(r) => {
                let r = usize::from(r);
                s.robots[r].up = false;
                s.crashes_left -= 1;
                s.net.retain(|&(to, _)| usize::from(to) != r);
            }
            Act::Notice(r) => {
                s.noticed |= 1 << r;
                s.tell_absent();
            }
            Act::Restart(r) => {
                let r = usize::from(r);
                // The station resumes from what the robot reported: its
                // step, at the meeting place; if the meeting's service had
                // begun (anyone), the plan cannot be resumed: it aborts.
                let old = &s.robots[r].exec;
                let (step, meeting) = match old.state() {
                    State::Meeting { step, meeting } => (step, Some(meeting)),
                    State::Moving { step, .. } => (step, None),
                    State::Ready => (0, None),
                    State::Serving { step, .. } => (step, None),
                    State::Done => return None,
                };
                if let Some(m) = meeting {
                    let begun = s.served.iter().any(|v| v.contains(&(m.request, m.occurrence)));
                    if begun {
                        s.aborted = true;
                        return Some(s);
                    }
                }
                let now = s.robots[r].now;
                let mut exec = self.executor(r);
                let outs = exec.resume(step, true, now);
                s.robots[r] = Robot { exec, now, up: true };
                s.noticed &= !(1 << r);
                s.tell_absent();
                s.heard &= !(1 << r);
                s.news[r] = now.total_millis();
                self.outputs(&mut s, r, &outs);
            }
        }
        self.prune(&mut s);
        Some(s)
    }

    fn fingerprint(&self, s: &WalState) -> u64 {
        // The least hash over the robots' permutations that map the
        // scenario onto itself: symmetric states are one state. Only the
        // permutations that order the robots' signatures (which renaming
        // does not change) least are hashed: for a renamed state they are
        // the same images, so the least hash is the same, at the cost of
        // one or a few hashes instead of one per symmetry.
        let n = s.robots.len();
        let sig: Vec<u64> = (0..n).map(|i| Self::signature(s, i)).collect();
        let image = |p: &Vec<usize>| {
            let mut v = vec![0u64; n];
            for (i, &j) in p.iter().enumerate() {
                v[j] = sig[i];
            }
            v
        };
        let least = self.symmetries.iter().map(image).min().unwrap_or_default();
        self.symmetries
            .iter()
            .filter(|p| image(p) == least)
            .map(|p| self.hash_under(s, p))
            .min()
            .unwrap_or(0)
    }

    fn is_fault(&self, a: &Act) -> bool {
        matches!(a, Act::Lose { .. } | Act::Crash(_))
    }

    fn violation(&self, s: &WalState) -> Option<String> {
        s.violation.clone().or_else(|| Self::unsound(s))
    }

    fn is_goal(&self, s: &WalState) -> bool {
        s.aborted || s.robots.iter().all(|r| r.up && r.exec.is_done())
    }
}
