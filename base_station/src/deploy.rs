//! Deployment over zenoh from the base station: flash each car process its
//! table, start the team, publish the traffic lights, watch the team's
//! progress and its service word, re-flash a car that restarted, and give
//! the verdict. The key expressions and payloads are in `sim_hal::net` and
//! `shared_proto::deploy`; the conversation is in `docs/deployment.md`.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use shared_proto::auth;
use shared_proto::deploy::Resume;
use shared_proto::table::PeerSet;
use sim_hal::net::{NetError, now_us};
use zenoh::Wait;
use zenoh::query::ConsolidationMode;
use zenoh::sample::SampleKind;

pub use crate::deployment::{
    Deployment, FlashOutcome, Input, Judge, MonitorOptions, MonitorReport, Output, Replanning,
    Verdict,
};

/// At most one wait-and-leave frame of each owner of a stuck meeting is
/// passed on in this long ([`Judge::stuck_meetings`]).
pub const RELAY_EVERY: Duration = Duration::from_millis(50);

/// How a monitored run ended.
#[derive(Debug)]
pub enum Ended {
    /// With a verdict.
    Report(MonitorReport),
    /// Robots were lost for good and the team stopped: replan from here.
    Replan(Box<Replanning>),
}

/// Waits until the liveliness token of every car but those `gone` marks
/// is on the network, or `wait` passes; returns the cars still missing
/// (gone ones not counted).
///
/// # Errors
/// A zenoh failure.
pub fn await_cars(
    d: &Deployment,
    session: &zenoh::Session,
    wait: Duration,
    gone: &[bool],
) -> Result<Vec<usize>, NetError> {
    let sub = session
        .liveliness()
        .declare_subscriber(d.keys.every_car("alive"))
        .history(true)
        .wait()
        .map_err(|e| NetError(format!("liveliness subscriber: {e}")))?;
    // A car given up counts as there: nobody waits for it.
    let gone_at = |i: usize| gone.get(i).copied().unwrap_or(false);
    let mut alive: Vec<bool> = (0..d.mission.robots.len()).map(gone_at).collect();
    let until = Instant::now() + wait;
    while alive.iter().any(|a| !a) {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        if let Ok(Some(s)) = sub.recv_timeout(left.min(Duration::from_millis(50))) {
            if let Some(i) = d.keys.car_of(s.key_expr().as_str()).and_then(|n| d.mission.robot(n)) {
                alive[i] = gone_at(i) || s.kind() == SampleKind::Put;
            }
        }
    }
    Ok((0..alive.len()).filter(|&i| !alive[i]).collect())
}

/// How many times a hello or a flash is asked when no answer came: a link
/// that dropped while the query or its answer was on it loses them
/// (zenoh-link-tls 1.10.2 drops TLS links under load; "Links that drop"
/// in docs/deployment.md), and the car, there all along, answers the next.
pub const ASKS: usize = 3;

/// Every answer to one query on robot `robot`'s table key: two car
/// processes of one name answer on one key, and must not pass for one car.
/// Asked again while nothing answers, up to [`ASKS`] times, each within
/// `timeout` (the first counted from `t0`). Asking twice is harmless: a
/// hello has no effect, and a car armed with a flash takes the same flash
/// again. `None`: no car's table key was there to ask.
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
    let mut since = t0;
    let mut out = Vec::new();
    for _ in 0..ASKS {
        // A car's queryable reaches the station a moment after its
        // liveliness token: wait until the query has somewhere to go.
        while !querier.matching_status().wait().is_ok_and(|m| m.matching()) {
            if since.elapsed() >= timeout {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let replies = querier
            .get()
            .payload(payload.clone())
            .wait()
            .map_err(|e| NetError(format!("flash query: {e}")))?;
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result() {
                out.push(sample.payload().to_bytes().into_owned());
            }
        }
        if !out.is_empty() {
            break;
        }
        since = Instant::now();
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
    let Some(hellos) = ask(d, session, robot, d.hello_request(), timeout, t0)? else {
        return Ok(Err(FlashOutcome::Timeout));
    };
    Ok(d.hello_answer(robot, &hellos))
}

/// Flashes robot `robot`'s table, with a resume point for a car that
/// restarted mid-run: asks the car process for its boot key (a signed
/// hello, answered under the robot's identity key), then sends that
/// process the signed flash. Only an acceptance the robot signed for this
/// flash counts.
///
/// # Errors
/// A zenoh failure.
pub fn flash_one(
    d: &Deployment,
    session: &zenoh::Session,
    robot: usize,
    run: u64,
    resume: Option<Resume>,
    timeout: Duration,
) -> Result<FlashOutcome, NetError> {
    let t0 = Instant::now();
    let boot = match hello(d, session, robot, timeout, t0)? {
        Ok(boot) => boot,
        Err(outcome) => return Ok(outcome),
    };
    let payload = d.flash_request(robot, run, &boot, resume);
    let Some(replies) = ask(d, session, robot, payload.clone(), timeout, t0)? else {
        return Ok(FlashOutcome::Timeout);
    };
    Ok(d.flash_answer(robot, &boot, &payload, &replies, t0.elapsed()))
}

/// Flashes every car but those `gone` marks (lost for good, in a replan):
/// draws a fresh run, waits up to `wait` for the team to be on the network,
/// then sends each car its table. A car gone is neither waited for nor
/// flashed; its outcome is `Missing`.
///
/// # Errors
/// A zenoh failure.
pub fn flash_team(
    d: &mut Deployment,
    session: &zenoh::Session,
    wait: Duration,
    timeout: Duration,
    gone: &[bool],
) -> Result<Vec<FlashOutcome>, NetError> {
    let r = sim_hal::net::random_key()?;
    d.run = u64::from_le_bytes([r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]]).max(1);
    let d = &*d;
    let missing = await_cars(d, session, wait, gone)?;
    let mut out = Vec::new();
    for i in 0..d.mission.robots.len() {
        if gone.get(i).copied().unwrap_or(false) || missing.contains(&i) {
            out.push(FlashOutcome::Missing);
        } else {
            out.push(flash_one(d, session, i, d.run, None, timeout)?);
        }
    }
    Ok(out)
}
/// Starts the flashed team and watches it to the end: publishes the
/// signed lights and start, prints a progress line per car on every
/// change to `out`, checks the word and the safety of every shared service
/// as they arrive, tells a frozen car from a restarted one, re-flashes a
/// restarted car, and ends with a verdict naming the car and event it
/// rests on. Only frames a car signed with its identity key are believed,
/// as that car's.
///
/// # Errors
/// A zenoh failure, or a team that is not on the network or not flashed
/// within `opts.wait` (naming the cars).
pub fn monitor(
    d: &Deployment,
    session: &zenoh::Session,
    opts: &MonitorOptions,
    gone: &[bool],
    out: &mut dyn FnMut(&str),
    mut web: Option<&mut crate::web::Live>,
) -> Result<Ended, NetError> {
    let zerr = |what: &'static str| move |e: zenoh::Error| NetError(format!("{what}: {e}"));
    let keys = &d.keys;
    // Everything the network delivers goes into one bounded queue, which
    // the loop sleeps on until the judge's next deadline (Judge::poll_at).
    let (tx, rx) = std::sync::mpsc::sync_channel::<Delivered>(sim_hal::net::QUEUE);
    let into = |kind: fn(zenoh::sample::Sample) -> Delivered| {
        let tx = tx.clone();
        move |s: zenoh::sample::Sample| {
            let _ = tx.send(kind(s));
        }
    };
    let _status = session
        .declare_subscriber(keys.every_car("status"))
        .callback(into(Delivered::Status))
        .wait()
        .map_err(zerr("status subscriber"))?;
    let _events = session
        .declare_subscriber(keys.every_car("events"))
        .callback(into(Delivered::Event))
        .wait()
        .map_err(zerr("events subscriber"))?;
    let _alive = session
        .liveliness()
        .declare_subscriber(keys.every_car("alive"))
        .history(true)
        .callback(into(Delivered::Alive))
        .wait()
        .map_err(zerr("liveliness subscriber"))?;
    let _requests = session
        .declare_subscriber(keys.station())
        .callback(into(Delivered::Request))
        .wait()
        .map_err(zerr("station subscriber"))?;
    // The cars' wait-and-leave frames, passed on unchanged (they are
    // signed by their senders): a car whose link to a peer dropped still
    // hears it through the station.
    let _sync = session
        .declare_subscriber(keys.every_sync())
        .callback(into(Delivered::Sync))
        .allowed_origin(zenoh::sample::Locality::Remote)
        .wait()
        .map_err(zerr("sync subscriber"))?;
    let control = session.declare_publisher(keys.control()).wait().map_err(zerr("control"))?;
    let robot_of = |key: &str| keys.car_of(key).and_then(|c| d.mission.robot(c));
    let mut judge = Judge::new(d, opts.clone(), now_us()).without(gone);
    let mut relayed_at: HashMap<(usize, usize), Instant> = HashMap::new();
    let mut batch: std::collections::VecDeque<Delivered> = std::collections::VecDeque::new();
    // What a car being re-flashed said meanwhile, by robot.
    let mut flashing: HashMap<usize, Vec<Delivered>> = HashMap::new();
    // A hello or a re-flash asks a car and waits for its answer (up to
    // ASKS times the flash timeout): each runs on a thread of its own and
    // its answer comes back through the queue, so the lights, the start
    // and every other car's frames go on meanwhile.
    std::thread::scope(|asks| {
        loop {
            // Asleep until the judge's next deadline or the network's next
            // delivery (at most IDLE: the live view's clock), then everything
            // delivered so far.
            let now = now_us();
            let due = judge.poll_at(now).unwrap_or(now);
            let sleep = Duration::from_micros(due.saturating_sub(now)).min(IDLE);
            match rx.recv_timeout(sleep) {
                Ok(first) => batch.push_back(first),
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(NetError("the station's queue closed".into()));
                }
            }
            while batch.len() < sim_hal::net::QUEUE {
                let Ok(more) = rx.try_recv() else { break };
                batch.push_back(more);
            }
            // Only the frames of a meeting where an owner waits on another
            // that is there, of the owners it waits on (presence is
            // first-hand: it needs their own frames), and at most one a
            // `RELAY_EVERY` of each: passing every frame on to every car is a
            // frame per car pair per broadcast, which a team of 24 at one
            // meeting on two cores did not keep up with. Only frames their
            // sender signed for this run are passed on: a stranger's would
            // take a genuine frame's turn.
            let mut stuck: Option<Vec<(String, usize, PeerSet)>> = None;
            for s in batch.iter().filter_map(Delivered::sync) {
                let stuck = stuck.get_or_insert_with(|| {
                    let now = judge.stuck_meetings();
                    relayed_at.retain(|(to, from), _| {
                        now.iter().any(|(_, i, senders)| i == to && senders.contains(*from))
                    });
                    now
                });
                let key = s.key_expr().as_str();
                let bytes = s.payload().to_bytes();
                let Some(sender) = d.sync_sender(&bytes) else { continue };
                let mut signed = None;
                for (_, to, _) in
                    stuck.iter().filter(|(k, _, senders)| k == key && senders.contains(sender))
                {
                    let turn = (*to, sender);
                    if relayed_at.get(&turn).is_some_and(|t| t.elapsed() < RELAY_EVERY) {
                        continue;
                    }
                    if !*signed.get_or_insert_with(|| d.sync_is_signed(&bytes, judge.run())) {
                        break;
                    }
                    relayed_at.insert(turn, Instant::now());
                    let _ = session.put(keys.inbox(d.name(*to)), s.payload().clone()).wait();
                }
            }
            // What the network delivered, in the order the judge reads it:
            // liveliness first (a car down), then events, then status, then
            // the operator's requests, then the cars' answers to the
            // station's own questions. What a car being re-flashed says
            // waits for the flash's answer (its new process's first events
            // are of the boot the answer names), as when the station waited
            // for it.
            batch.make_contiguous().sort_by_key(Delivered::rank);
            while let Some(delivered) = batch.pop_front() {
                let of = delivered.sample().and_then(|s| robot_of(s.key_expr().as_str()));
                if let Some(held) = of.and_then(|r| flashing.get_mut(&r)) {
                    held.push(delivered);
                    continue;
                }
                let now = now_us();
                match (delivered, of) {
                    (Delivered::Hello(robot, answer), _) => {
                        judge.handle(now, Input::Hello { robot, boot: answer? });
                    }
                    (Delivered::Flashed(robot, answer), _) => {
                        judge.handle(now, Input::Flashed { robot, outcome: answer? });
                        for held in flashing.remove(&robot).unwrap_or_default().into_iter().rev() {
                            batch.push_front(held);
                        }
                    }
                    (Delivered::Alive(s), Some(robot)) => {
                        let present = s.kind() == SampleKind::Put;
                        judge.handle(now, Input::Alive { robot, present });
                    }
                    (Delivered::Event(s), Some(robot)) => {
                        judge.handle(now, Input::Event { robot, bytes: &s.payload().to_bytes() });
                    }
                    (Delivered::Status(s), Some(robot)) => {
                        judge.handle(now, Input::Status { robot, bytes: &s.payload().to_bytes() });
                    }
                    (Delivered::Request(s), _) => {
                        judge.handle(now, Input::Replan { bytes: &s.payload().to_bytes() });
                    }
                    // Not a robot of the mission, or a frame to relay only.
                    (Delivered::Alive(_) | Delivered::Event(_) | Delivered::Status(_), None)
                    | (Delivered::Sync(_), _) => {}
                }
            }
            judge.tick(now_us());
            if let Some(w) = web.as_deref_mut() {
                w.observe(d, &judge, now_us(), false);
            }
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
                        let (tx, timeout) = (tx.clone(), opts.flash_timeout);
                        asks.spawn(move || {
                            let answer = hello(d, session, robot, timeout, Instant::now())
                                .map(|r| r.ok().map(|b| auth::boot_id(&b)));
                            let _ = tx.send(Delivered::Hello(robot, answer));
                        });
                    }
                    Output::Reflash(robot, resume) => {
                        if let Some(w) = web.as_deref() {
                            w.reflash(d, robot, &resume, now_us());
                        }
                        let (tx, timeout, run) = (tx.clone(), opts.flash_timeout, judge.run());
                        flashing.insert(robot, Vec::new());
                        asks.spawn(move || {
                            let answer = flash_one(d, session, robot, run, Some(resume), timeout);
                            let _ = tx.send(Delivered::Flashed(robot, answer));
                        });
                    }
                    Output::NotReady(why) => return Err(NetError(why)),
                    Output::End(report) => {
                        if let Some(w) = web.as_deref_mut() {
                            w.observe(d, &judge, now_us(), true);
                        }
                        return Ok(Ended::Report(report));
                    }
                    Output::Replan(r) => {
                        if let Some(w) = web.as_deref_mut() {
                            w.observe(d, &judge, now_us(), true);
                        }
                        return Ok(Ended::Replan(r));
                    }
                }
            }
        }
    })
}

/// The longest the station's loop sleeps with nothing to do: the live
/// view's clock moves at least this often.
const IDLE: Duration = Duration::from_millis(50);

/// What came to the station: a sample, by subscription, or a car's
/// answer to the station's own question.
enum Delivered {
    Alive(zenoh::sample::Sample),
    Event(zenoh::sample::Sample),
    Status(zenoh::sample::Sample),
    Request(zenoh::sample::Sample),
    Sync(zenoh::sample::Sample),
    /// Robot's answer to a hello: its process's boot key id, if one proved
    /// it is the robot.
    Hello(usize, Result<Option<u64>, NetError>),
    /// Robot's answer to its re-flash.
    Flashed(usize, Result<FlashOutcome, NetError>),
}

impl Delivered {
    /// The sample, for what the network delivered.
    fn sample(&self) -> Option<&zenoh::sample::Sample> {
        match self {
            Delivered::Alive(s)
            | Delivered::Event(s)
            | Delivered::Status(s)
            | Delivered::Request(s)
            | Delivered::Sync(s) => Some(s),
            Delivered::Hello(..) | Delivered::Flashed(..) => None,
        }
    }

    /// A wait-and-leave frame, to pass on.
    fn sync(&self) -> Option<&zenoh::sample::Sample> {
        match self {
            Delivered::Sync(s) => Some(s),
            _ => None,
        }
    }

    /// In which turn the judge reads it: liveliness, events, status,
    /// requests, answers (a wait-and-leave frame is not the judge's).
    fn rank(&self) -> u8 {
        match self {
            Delivered::Alive(_) => 0,
            Delivered::Event(_) => 1,
            Delivered::Status(_) => 2,
            Delivered::Request(_) => 3,
            Delivered::Hello(..) | Delivered::Flashed(..) => 4,
            Delivered::Sync(_) => u8::MAX,
        }
    }
}

/// Asks the running station to give the robots `drop` up and replan: learns
/// the run and the plan from a running car's status that its robot signed,
/// then puts the signed request on
/// the station's key a few times (a put can precede the station's
/// subscriber). The run and plan asked about.
///
/// # Errors
/// No car of a running team heard within `wait`, or a zenoh failure.
pub fn ask_replan(
    d: &Deployment,
    session: &zenoh::Session,
    drop: shared_proto::table::PeerSet,
    wait: Duration,
) -> Result<(u64, u64), NetError> {
    use shared_proto::deploy::{Body, Envelope, Phase};
    let status = session
        .declare_subscriber(d.keys.every_car("status"))
        .wait()
        .map_err(|e| NetError(format!("status subscriber: {e}")))?;
    let until = Instant::now() + wait;
    let found = loop {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(NetError(format!(
                "no running car of mission {} was heard within {:.1} s: is its station monitoring it?",
                d.mission.name,
                wait.as_secs_f64()
            )));
        }
        let Ok(Some(s)) = status.recv_timeout(left.min(Duration::from_millis(50))) else {
            continue;
        };
        let bytes = s.payload().to_bytes();
        let Some((Envelope { body: Body::Status(st), .. }, who, run, _)) = d.claimed(&bytes) else {
            continue;
        };
        if st.plan == 0
            || !matches!(st.phase, Phase::Armed | Phase::Moving | Phase::Serving | Phase::Meeting)
        {
            continue;
        }
        if d.signed_by(usize::from(who), &bytes) {
            break (run, st.plan);
        }
    };
    let (run, plan) = found;
    let publisher = session
        .declare_publisher(d.keys.station())
        .wait()
        .map_err(|e| NetError(format!("station publisher: {e}")))?;
    for _ in 0..5 {
        let frame = d.replan_request(run, now_us(), plan, drop);
        publisher.put(frame).wait().map_err(|e| NetError(format!("replan request: {e}")))?;
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok((run, plan))
}
