//! The network side of a deployment, over zenoh: the key expressions, the
//! session configuration, and the car node that runs one car's firmware on
//! a simulated body with wait-and-leave over the network instead of the
//! in-memory air (`docs/deployment.md` has the whole conversation).
//!
//! ```text
//! rule/<mission>/car/<name>/table      queryable   Flash -> FlashReply
//! rule/<mission>/car/<name>/status     put         CarStatus (on change, and every status period)
//! rule/<mission>/car/<name>/events     put         Event (in order, numbered)
//! rule/<mission>/car/<name>/alive      liveliness token while the car process runs
//! rule/<mission>/control               put         Control (start, abort), from the station
//! rule/<mission>/light/<vertex>        put         Light, from the station
//! rule/<mission>/sync/<request>/<occ>  put         SyncMessage bytes (wait-and-leave)
//! ```
//!
//! Sessions are zenoh peers with multicast scouting off. A car listens on
//! an ephemeral loopback port (so that peers gossiped to it can connect to
//! it directly) and connects to the station's endpoint; nothing listens on
//! a non-loopback address unless the user gives one.

use std::collections::HashMap;
use std::fmt;
use std::time::{Duration as WallDuration, Instant as WallInstant, SystemTime, UNIX_EPOCH};

use nalgebra::Point2;
use robot_fw::Executor;
use robot_fw::executor::{Phase as ExecPhase, State};
use robot_fw::run::{perform, run_once};
use robot_fw::time::Instant;
use shared_proto::auth::{self, StationPublic, TeamKey};
use shared_proto::deploy::{
    Body, CarStatus, Control, Envelope, Event, EventKind, FlashReply, HelloReply, LIGHT_CYCLE_MS,
    Light, Phase, Refusal, Resume, Stamp, TIME_SCALE_MILLI, light_east_west,
};
use shared_proto::sync::SyncMessage;
use shared_proto::table::{PeerSet, StrategyTable, TableError};
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::Locality;

use crate::car::{CarIo, Report};
use crate::chassis::{Chassis, green_for_axis};
use crate::spec::{Kind, WorldSpec};
use crate::world::layout;

mod security;
pub use security::{AccessRules, ROUTER_NAME, STATION_NAME, Security, Tls, router_config};

/// The station's default endpoint.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// The station's default endpoint over TLS.
pub const DEFAULT_TLS_ENDPOINT: &str = "tls/127.0.0.1:7447";

/// A network failure.
#[derive(Debug)]
pub struct NetError(pub String);

impl fmt::Display for NetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NetError {}

fn zerr(what: &str) -> impl Fn(zenoh::Error) -> NetError + '_ {
    move |e| NetError(format!("{what}: {e}"))
}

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

    /// Every wait-and-leave message.
    pub fn every_sync(&self) -> String {
        format!("{}/sync/**", self.root)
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

/// Where a session listens and what it connects to (zenoh endpoints such
/// as `tcp/127.0.0.1:7447`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Endpoints {
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// zenoh's transport security (mutual TLS and access rules), if on.
    pub security: Option<Security>,
}

impl Endpoints {
    /// A station's: listen on `listen` (default [`DEFAULT_ENDPOINT`], or
    /// [`DEFAULT_TLS_ENDPOINT`] with TLS) unless it connects somewhere,
    /// then on an ephemeral loopback port.
    pub fn station(connect: Vec<String>, listen: Vec<String>, security: Option<Security>) -> Self {
        let (default, ephemeral) = Self::defaults(security.as_ref());
        let listen = match (connect.is_empty(), listen.is_empty()) {
            (_, false) => listen,
            (true, true) => vec![default.to_owned()],
            (false, true) => vec![ephemeral.to_owned()],
        };
        Endpoints { connect, listen, security }
    }

    /// A car's: connect to `connect` (default [`DEFAULT_ENDPOINT`], or
    /// [`DEFAULT_TLS_ENDPOINT`] with TLS, also when it listens somewhere
    /// given: a car must find its station); listen on an ephemeral loopback
    /// port unless told where.
    pub fn car(connect: Vec<String>, listen: Vec<String>, security: Option<Security>) -> Self {
        let (default, ephemeral) = Self::defaults(security.as_ref());
        let connect = if connect.is_empty() { vec![default.to_owned()] } else { connect };
        let listen = if listen.is_empty() { vec![ephemeral.to_owned()] } else { listen };
        Endpoints { connect, listen, security }
    }

    fn defaults(security: Option<&Security>) -> (&'static str, &'static str) {
        match security {
            None => (DEFAULT_ENDPOINT, "tcp/127.0.0.1:0"),
            Some(_) => (DEFAULT_TLS_ENDPOINT, "tls/127.0.0.1:0"),
        }
    }
}

/// The zenoh configuration of a session: peer mode, multicast scouting
/// off, the given endpoints, quick reconnection, and the transport
/// security asked for.
///
/// # Errors
/// An endpoint zenoh does not accept, endpoints that do not match the
/// security asked for (TLS endpoints without certificates, or TCP ones
/// with them), a missing certificate file.
pub fn config(endpoints: &Endpoints) -> Result<zenoh::Config, NetError> {
    let mut c = zenoh::Config::default();
    let list = |v: &[String]| {
        let quoted: Vec<String> = v.iter().map(|e| format!("{e:?}")).collect();
        format!("[{}]", quoted.join(","))
    };
    let set = |c: &mut zenoh::Config, key: &str, value: &str| {
        c.insert_json5(key, value).map_err(|e| NetError(format!("zenoh configuration {key}: {e}")))
    };
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "listen/endpoints", &list(&endpoints.listen))?;
    set(&mut c, "connect/endpoints", &list(&endpoints.connect))?;
    set(
        &mut c,
        "connect/retry",
        "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}",
    )?;
    let all: Vec<&String> = endpoints.connect.iter().chain(&endpoints.listen).collect();
    security::apply(&mut c, endpoints.security.as_ref(), &all)?;
    Ok(c)
}

/// Opens a session.
///
/// # Errors
/// A bad endpoint, or a listen address in use.
pub fn open(endpoints: &Endpoints) -> Result<zenoh::Session, NetError> {
    let c = config(endpoints)?;
    zenoh::open(c).wait().map_err(|e| {
        let text = e.to_string();
        // A port in use is the usual case (a second station): say it in one
        // line, with the flag, instead of zenoh's internal trace.
        if text.contains("Address already in use") || text.contains("os error 98") {
            return NetError(format!(
                "cannot listen on {}: the address is in use (another station or car?); \
                 listen elsewhere with --listen tcp/127.0.0.1:PORT",
                endpoints.listen.join(", ")
            ));
        }
        NetError(format!(
            "cannot open a zenoh session (listen {:?}, connect {:?}): {}",
            endpoints.listen,
            endpoints.connect,
            text.lines().next().unwrap_or_default()
        ))
    })
}

/// Microseconds since the Unix epoch.
pub fn now_us() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64)
}

/// The process's peak resident memory (VmHWM), in KiB, where Linux tells it.
pub fn peak_memory_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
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
    /// the next plan (or the exit), so watchers see it.
    pub linger: WallDuration,
    /// With no signed light from the station for this long, the car follows
    /// the lights' rule on its own ([`light_east_west`], from the start's
    /// cycle): a station that died does not leave the team at red lights.
    pub lights_silence: WallDuration,
}

/// 32 random bytes from the operating system.
///
/// # Errors
/// The operating system has no randomness to give.
pub fn random_key() -> Result<[u8; 32], NetError> {
    let mut k = [0u8; 32];
    getrandom::fill(&mut k).map_err(|e| NetError(format!("no randomness: {e}")))?;
    Ok(k)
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
}

struct Node<'s> {
    cfg: &'s CarConfig,
    session: &'s zenoh::Session,
    flashes: zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
    /// Matches the table queryable of another car process of this name.
    twins: zenoh::query::Querier<'static>,
    control: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    lights_sub:
        zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    sync: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    status_pub: zenoh::pubsub::Publisher<'s>,
    events_pub: zenoh::pubsub::Publisher<'s>,
    alive_sub:
        zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    /// Team members whose liveliness token is not on the network.
    absent: PeerSet,
    lights: HashMap<u16, bool>,
    pos: Vec<Point2<f64>>,
    seq: u32,
    /// The time of the current pass of the run loop, taken after the radio
    /// is read and before the firmware runs: an event is never stamped
    /// later than a message it caused, nor earlier than one that caused it.
    pass_us: Option<u64>,
    status: CarStatus,
    last_status: Option<WallInstant>,
    log: &'s mut dyn FnMut(Level, &str),
    /// The peers this session saw at the last check (`None`: not checked yet).
    peers: Option<usize>,
    /// This process's boot key (X25519): secret and public.
    boot_secret: [u8; 32],
    boot: [u8; 32],
    /// The keys of the plan it holds (armed or running).
    keys: Option<PlanKeys>,
    /// The last stamp taken on the control key, and per intersection.
    last_control: u64,
    last_light: HashMap<u16, u64>,
    /// When each intersection's light last came from the station.
    light_heard: HashMap<u16, WallInstant>,
    /// The lights' rule of the running plan: cycle (simulated ms), its
    /// wall-clock start (µs) and the time scale (thousandths).
    light_rule: Option<(u64, u64, u64)>,
    /// Frames dropped as unauthenticated since the last report, and when it was.
    dropped: u64,
    dropped_said: Option<WallInstant>,
}

/// The keys of a flashed plan.
#[derive(Clone, Debug)]
struct PlanKeys {
    run: u64,
    /// Tags the team's wait-and-leave frames.
    team: TeamKey,
    /// Tags this car's status, events and flash acceptance.
    car: TeamKey,
}

/// How much a car log line matters: `rule-car` shows warnings always,
/// information by default, and details with `-v`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Something went wrong or was refused.
    Warn,
    /// Connection, flash, start, every step, meetings, the end of the plan.
    Info,
    /// Every wait-and-leave message sent.
    Debug,
}

/// What the station asked, polled between steps.
enum Asked {
    Nothing,
    Start { plan: u64, scale: u32, cycle: u32, since_us: u64 },
    Abort { plan: u64 },
}

/// A plan accepted by a flash.
struct Plan {
    table: Vec<u8>,
    plan: u64,
    steps: u16,
    resume: Option<Resume>,
    scale: u32,
    keys: PlanKeys,
}

/// Runs one car process until its exit condition: waits to be flashed,
/// runs its plan when the station says start (or at once when resumed),
/// publishes its status and events, and speaks wait-and-leave over the
/// session.
///
/// # Errors
/// A zenoh declaration failed.
pub fn run_car(
    cfg: &CarConfig,
    session: &zenoh::Session,
    log: &mut dyn FnMut(Level, &str),
) -> Result<CarExit, NetError> {
    let keys = &cfg.keys;
    let _token = session
        .liveliness()
        .declare_token(keys.alive(&cfg.name))
        .wait()
        .map_err(zerr("liveliness token"))?;
    let block = CongestionControl::Block;
    let boot_secret = random_key()?;
    let boot = auth::public_of(&boot_secret);
    let mut node = Node {
        cfg,
        session,
        flashes: session
            .declare_queryable(keys.table(&cfg.name))
            .wait()
            .map_err(zerr("table queryable"))?,
        twins: session
            .declare_querier(keys.table(&cfg.name))
            .allowed_destination(Locality::Remote)
            .wait()
            .map_err(zerr("table querier"))?,
        control: session
            .declare_subscriber(keys.control())
            .wait()
            .map_err(zerr("control subscriber"))?,
        lights_sub: session
            .declare_subscriber(keys.lights())
            .wait()
            .map_err(zerr("light subscriber"))?,
        sync: session
            .declare_subscriber(keys.every_sync())
            .allowed_origin(Locality::Remote)
            .wait()
            .map_err(zerr("sync subscriber"))?,
        status_pub: session
            .declare_publisher(keys.status(&cfg.name))
            .congestion_control(block)
            .wait()
            .map_err(zerr("status publisher"))?,
        events_pub: session
            .declare_publisher(keys.events(&cfg.name))
            .congestion_control(block)
            .wait()
            .map_err(zerr("events publisher"))?,
        alive_sub: session
            .liveliness()
            .declare_subscriber(keys.every_car("alive"))
            .history(true)
            .wait()
            .map_err(zerr("liveliness subscriber"))?,
        absent: PeerSet(
            (0..cfg.world.cars.len())
                .filter(|&i| i != usize::from(cfg.robot))
                .fold(0, |m, i| m | 1 << i),
        ),
        lights: HashMap::new(),
        pos: layout(&cfg.world).into_iter().collect(),
        seq: 0,
        pass_us: None,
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
        },
        last_status: None,
        log,
        peers: None,
        boot_secret,
        boot,
        keys: None,
        last_control: 0,
        last_light: HashMap::new(),
        light_heard: HashMap::new(),
        light_rule: None,
        dropped: 0,
        dropped_said: None,
    };
    node.publish_status(true);
    loop {
        let Some(plan) = node.wait_for_plan()? else { return Ok(CarExit::Idle) };
        let exit = node.run_plan(&plan)?;
        let until = WallInstant::now() + cfg.linger;
        while WallInstant::now() < until {
            node.publish_status(false);
            node.drain_idle();
            let _ = node.poll_lights_and_control();
            std::thread::sleep(cfg.tick);
        }
        if cfg.once {
            return Ok(exit);
        }
        node.forget_plan();
        node.publish_status(true);
    }
}

impl Node<'_> {
    fn envelope<'a>(&self, body: Body<'a>) -> Envelope<'a> {
        Envelope { mission: self.cfg.mission, body }
    }

    /// Says when the session's peers change: whether the car is connected.
    fn check_connection(&mut self) {
        let n = self.session.info().peers_zid().wait().count();
        if self.peers == Some(n) {
            return;
        }
        if n == 0 {
            (self.log)(Level::Warn, "not connected to any peer (is the station running?)");
        } else {
            (self.log)(Level::Info, &format!("connected to {n} peer(s)"));
        }
        self.peers = Some(n);
    }

    fn publish_status(&mut self, force: bool) {
        let due = self.last_status.is_none_or(|t| t.elapsed() >= self.cfg.status_every);
        if due {
            self.check_connection();
        }
        if force || due {
            let plain = self.envelope(Body::Status(self.status)).to_vec();
            // Tagged with the car key once there is one: before a flash a
            // status is only a hint (the station decides nothing on it).
            let bytes = match &self.keys {
                Some(k) => auth::tagged(&plain, &k.car),
                None => plain,
            };
            if let Err(e) = self.status_pub.put(bytes).wait() {
                (self.log)(Level::Warn, &format!("cannot publish status: {e}"));
            }
            self.last_status = Some(WallInstant::now());
        }
    }

    fn event(&mut self, kind: EventKind) {
        let Some(keys) = self.keys.clone() else { return };
        let at_us = self.pass_us.unwrap_or_else(now_us);
        let ev = Event {
            robot: self.cfg.robot,
            run: keys.run,
            boot: self.status.boot,
            seq: self.seq,
            at_us,
            kind,
        };
        self.seq = self.seq.wrapping_add(1);
        let bytes = auth::tagged(&self.envelope(Body::Event(ev)).to_vec(), &keys.car);
        if let Err(e) = self.events_pub.put(bytes).wait() {
            (self.log)(Level::Warn, &format!("cannot publish an event: {e}"));
        }
    }

    /// Counts a frame dropped as unauthenticated, and says how many at most
    /// once a second (a flood is one line, not one per frame).
    fn drop_frame(&mut self, what: &str) {
        self.dropped += 1;
        if self.dropped_said.is_none_or(|t| t.elapsed() >= WallDuration::from_secs(1)) {
            (self.log)(
                Level::Warn,
                &format!("dropped {} unauthenticated frame(s), the last {what}", self.dropped),
            );
            self.dropped = 0;
            self.dropped_said = Some(WallInstant::now());
        }
    }

    /// The message of a frame the station signed, or `None` (counted).
    fn signed<'b>(&mut self, bytes: &'b [u8], what: &str) -> Option<Envelope<'b>> {
        let env = auth::open_signed(bytes, &self.cfg.station)
            .ok()
            .and_then(|m| Envelope::decode(m, self.cfg.mission).ok());
        if env.is_none() {
            self.drop_frame(what);
        }
        env
    }

    /// Answers pending queries on the table key (hellos and flashes): with
    /// `running`, every flash is refused as busy; without, a good table is
    /// accepted.
    fn answer_flashes(&mut self, running: Option<(u64, u16)>) -> Option<Plan> {
        let mut accepted = None;
        while let Ok(Some(query)) = self.flashes.try_recv() {
            let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            // One verification of the signature. Whatever does not decode
            // as this mission's is dropped and counted; a signed flash of
            // another mission file is refused by name.
            let env = auth::open_signed(&bytes, &self.cfg.station)
                .map(|m| Envelope::decode(m, self.cfg.mission));
            if !matches!(env, Ok(Ok(_))) {
                self.drop_frame("on the table key");
            }
            let env = match env {
                Ok(Ok(env)) => Ok(env),
                Ok(Err(shared_proto::deploy::DecodeError::ForeignMission { found, .. })) => {
                    Err(Refusal::ForeignMissionFile { found })
                }
                Ok(Err(_)) | Err(_) => Err(Refusal::Unauthenticated),
            };
            let (reply, plan) = match env {
                Err(r) => (FlashReply::Refused(r), None),
                Ok(Envelope { body: Body::Hello, .. }) => {
                    let hello = HelloReply { robot: self.cfg.robot, boot: self.boot };
                    let out = self.envelope(Body::HelloReply(hello)).to_vec();
                    if let Err(e) = query.reply(query.key_expr().clone(), out).wait() {
                        (self.log)(Level::Warn, &format!("cannot answer a hello: {e}"));
                    }
                    continue;
                }
                Ok(env) => self.judge_flash(env, running),
            };
            let plain = self.envelope(Body::FlashReply(reply)).to_vec();
            let out = match (&reply, &plan) {
                (FlashReply::Accepted { plan, steps }, Some(p)) => {
                    (self.log)(Level::Info, &format!("flashed: plan {plan:016x}, {steps} steps"));
                    // The tag proves that this car opened the team key.
                    auth::tagged(&plain, &p.keys.car)
                }
                (FlashReply::Refused(r), _) => {
                    (self.log)(Level::Warn, &format!("refused a flash: {r}"));
                    plain
                }
                _ => plain,
            };
            if let Err(e) = query.reply(query.key_expr().clone(), out).wait() {
                (self.log)(Level::Warn, &format!("cannot answer a flash: {e}"));
            }
            if plan.is_some() {
                accepted = plan;
            }
        }
        accepted
    }

    fn judge_flash(
        &self,
        env: Envelope<'_>,
        running: Option<(u64, u16)>,
    ) -> (FlashReply, Option<Plan>) {
        let refuse = |r| (FlashReply::Refused(r), None);
        let Body::Flash { robot, run, boot, station_key, sealed, resume, table } = env.body else {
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
        if self.twins.matching_status().wait().is_ok_and(|m| m.matching()) {
            return refuse(Refusal::DuplicateName);
        }
        let Some(team) = auth::open(&self.boot_secret, &station_key, run, robot, &sealed) else {
            return refuse(Refusal::Unauthenticated);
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
        let keys = PlanKeys { run, car: team.car_key(robot, auth::boot_id(&self.boot)), team };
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

    /// A resume point is one the plan can reach: a step of the table, the
    /// car at that step's vertex when it has arrived, else at the previous
    /// step's (or at its start, for step 0), and a time scale cars accept.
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

    /// Drops the plan and its keys: back to waiting for a flash.
    fn forget_plan(&mut self) {
        self.keys = None;
        self.light_rule = None;
        self.last_control = 0;
        self.last_light.clear();
        self.status.phase = Phase::Unflashed;
        self.status.plan = 0;
        self.status.run = 0;
    }

    /// Keeps the queues of a car that runs no plan short: wait-and-leave
    /// messages are for running cars (a full queue would stall the session).
    fn drain_idle(&mut self) {
        self.poll_liveliness();
        while let Ok(Some(_)) = self.sync.try_recv() {}
    }

    /// Follows the team's liveliness tokens: a peer whose car process is
    /// gone is absent, and no meeting with it starts its service.
    fn poll_liveliness(&mut self) {
        while let Ok(Some(s)) = self.alive_sub.try_recv() {
            let key = s.key_expr().as_str();
            let Some(name) = self.cfg.keys.car_of(key) else { continue };
            let Some(i) = self.cfg.world.cars.iter().position(|c| c.name == name) else { continue };
            if i >= 64 || i == usize::from(self.cfg.robot) {
                continue;
            }
            let bit = 1u64 << i;
            match s.kind() {
                zenoh::sample::SampleKind::Put => self.absent.0 &= !bit,
                zenoh::sample::SampleKind::Delete => {
                    (self.log)(Level::Info, &format!("peer {name} is gone"));
                    self.absent.0 |= bit;
                }
            }
        }
    }

    /// `true` for a stamp of the plan's run, later than the last one taken
    /// on its key (`light`: an intersection's, else the control key's).
    fn fresh(&mut self, stamp: Stamp, light: Option<u16>) -> bool {
        let Some(k) = &self.keys else { return false };
        if stamp.run != k.run {
            return false;
        }
        let last = match light {
            Some(v) => self.last_light.entry(v).or_insert(0),
            None => &mut self.last_control,
        };
        if stamp.seq <= *last {
            return false;
        }
        *last = stamp.seq;
        true
    }

    fn poll_lights_and_control(&mut self) -> Asked {
        while let Ok(Some(s)) = self.lights_sub.try_recv() {
            let bytes = s.payload().to_bytes();
            let Some(env) = self.signed(&bytes, "on a light key") else { continue };
            match env.body {
                Body::Light(stamp, Light { vertex, east_west })
                    if self.fresh(stamp, Some(vertex)) =>
                {
                    self.lights.insert(vertex, east_west);
                    self.light_heard.insert(vertex, WallInstant::now());
                }
                _ => self.drop_frame("a stale or misplaced light"),
            }
        }
        let mut asked = Asked::Nothing;
        while let Ok(Some(s)) = self.control.try_recv() {
            let bytes = s.payload().to_bytes();
            let Some(env) = self.signed(&bytes, "on the control key") else { continue };
            let Body::Control(stamp, control) = env.body else {
                self.drop_frame("a non-control message on the control key");
                continue;
            };
            if !self.fresh(stamp, None) {
                self.drop_frame("a stale control (another run, or replayed)");
                continue;
            }
            match control {
                Control::Start { plan, time_scale_milli, light_cycle_ms, lights_since_us } => {
                    if !TIME_SCALE_MILLI.contains(&time_scale_milli)
                        || !LIGHT_CYCLE_MS.contains(&light_cycle_ms)
                    {
                        (self.log)(
                            Level::Warn,
                            &format!(
                                "refused a start: time scale {time_scale_milli}/1000 or light cycle {light_cycle_ms} ms out of range"
                            ),
                        );
                        continue;
                    }
                    asked = Asked::Start {
                        plan,
                        scale: time_scale_milli,
                        cycle: light_cycle_ms,
                        since_us: lights_since_us,
                    };
                }
                Control::Abort { plan } => asked = Asked::Abort { plan },
            }
        }
        asked
    }

    /// Whether intersection `v` is green for an approach from `from`: the
    /// station's last light, or, when it has been silent for
    /// `lights_silence`, the lights' rule of the start.
    fn green(&self, v: u16, from: u16) -> bool {
        let heard = self.light_heard.get(&v).is_some_and(|t| t.elapsed() < self.cfg.lights_silence);
        let east_west = match (heard, self.light_rule) {
            (true, _) | (false, None) => self.lights.get(&v).copied(),
            (false, Some((cycle, since_us, scale))) => {
                let sim_ms = (u128::from(now_us().saturating_sub(since_us)) * u128::from(scale)
                    / 1_000_000) as u64;
                Some(light_east_west(v, sim_ms, cycle))
            }
        };
        east_west.is_some_and(|ew| green_for_axis(&self.pos, v, from, ew))
    }

    /// Waits for a flash and, unless it resumes, for the start.
    fn wait_for_plan(&mut self) -> Result<Option<Plan>, NetError> {
        let since = WallInstant::now();
        let mut armed: Option<Plan> = None;
        loop {
            if let Some(p) = self.answer_flashes(None) {
                self.keys = Some(p.keys.clone());
                self.last_control = 0;
                self.last_light.clear();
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
                    return Ok(Some(p));
                }
                self.status.phase = Phase::Armed;
                self.publish_status(true);
                armed = Some(p);
            }
            match self.poll_lights_and_control() {
                Asked::Start { plan, scale, cycle, since_us } => {
                    if let Some(mut p) = armed.take_if(|p| p.plan == plan) {
                        p.scale = scale;
                        self.light_rule = Some((u64::from(cycle), since_us, u64::from(scale)));
                        return Ok(Some(p));
                    }
                }
                Asked::Abort { plan } if armed.as_ref().is_some_and(|p| p.plan == plan) => {
                    armed = None;
                    self.forget_plan();
                    self.publish_status(true);
                }
                Asked::Abort { .. } | Asked::Nothing => {}
            }
            self.drain_idle();
            if self.cfg.idle_limit.is_some_and(|l| since.elapsed() >= l) {
                return Ok(None);
            }
            self.publish_status(false);
            std::thread::sleep(self.cfg.tick);
        }
    }

    fn run_plan(&mut self, plan: &Plan) -> Result<CarExit, NetError> {
        let cfg = self.cfg;
        let mut exec = Executor::new(&plan.table, plan.plan, cfg.robot, cfg.executor)
            .map_err(|e| NetError(format!("a table accepted at the flash does not load: {e}")))?;
        let start = plan.resume.map_or(self.status.vertex, |r| r.vertex);
        let mut body = Chassis::new(start, cfg.speed);
        let mut io = CarIo::default();
        let t0 = WallInstant::now();
        let scale = u128::from(plan.scale);
        let sim_now = || (t0.elapsed().as_micros() * scale / 1_000_000) as u64;
        (self.log)(
            Level::Info,
            &format!(
                "started at step {} of {} (simulated time x{:.2})",
                plan.resume.map_or(0, |r| r.step),
                plan.steps,
                plan.scale as f64 / 1000.0
            ),
        );
        match plan.resume {
            Some(r) => {
                self.event(EventKind::Started { step: r.step });
                for o in &exec.resume(r.step, r.arrived, Instant::ZERO) {
                    let _ = perform(&mut io, o);
                }
            }
            None => {
                self.event(EventKind::Started { step: 0 });
                for o in &exec.handle(robot_fw::Input::Start, Instant::ZERO) {
                    let _ = perform(&mut io, o);
                }
            }
        }
        let kinds =
            |v: u16| cfg.world.vertices.get(usize::from(v)).map_or(Kind::Region, |v| v.kind);
        let mut last = 0u64;
        let exit = loop {
            while let Ok(Some(s)) = self.sync.try_recv() {
                let bytes = s.payload().to_bytes();
                match auth::open_tagged(&bytes, &plan.keys.team) {
                    Ok(frame) => io.inbox.push_back(frame.to_vec()),
                    Err(_) => self.drop_frame("a wait-and-leave frame"),
                }
            }
            self.pass_us = Some(now_us());
            self.poll_liveliness();
            exec.set_absent(self.absent);
            let step_now = step_of(exec.state());
            self.answer_flashes(Some((plan.plan, step_now)));
            match self.poll_lights_and_control() {
                Asked::Abort { plan: p } if p == plan.plan => {
                    let _ = perform(&mut io, &robot_fw::Output::Stop);
                    break CarExit::Aborted;
                }
                _ => {}
            }
            if cfg.run_limit.is_some_and(|l| t0.elapsed() >= l) {
                (self.log)(Level::Warn, "run limit reached: giving the plan up");
                let _ = perform(&mut io, &robot_fw::Output::Stop);
                break CarExit::GaveUp;
            }
            let now = sim_now();
            let node = &*self;
            let green = |v: u16, from: u16, _t: u64| node.green(v, from);
            body.advance(now, now - last, kinds, cfg.park.total_millis(), green, &mut io.sensors);
            last = now;
            io.now = Instant::from_millis(now);
            let pass = run_once(&mut exec, &mut io).unwrap_or_default();
            if pass.bad_frames > 0 {
                (self.log)(
                    Level::Warn,
                    &format!("refused {} malformed sync frame(s)", pass.bad_frames),
                );
            }
            for cmd in std::mem::take(&mut io.commands) {
                body.command(cmd, &self.pos);
            }
            for frame in std::mem::take(&mut io.outbox) {
                self.send_sync(&frame, &plan.keys.team);
            }
            let changed = self.report(std::mem::take(&mut io.reports), &exec);
            if exec.is_done() {
                self.event(EventKind::Done);
                break CarExit::Done;
            }
            self.publish_status(changed);
            std::thread::sleep(cfg.tick);
        };
        self.pass_us = None;
        match exit {
            CarExit::Done => self.status.phase = Phase::Done,
            CarExit::GaveUp => {
                self.status.phase = Phase::Aborted;
                self.event(EventKind::GaveUp { step: self.status.step });
            }
            CarExit::Aborted | CarExit::Idle => {
                self.status.phase = Phase::Aborted;
                self.event(EventKind::Aborted);
            }
        }
        self.status.waiting_on = PeerSet::default();
        self.publish_status(true);
        Ok(exit)
    }

    fn send_sync(&mut self, frame: &[u8], team: &TeamKey) {
        let Ok(m) = SyncMessage::decode(frame) else { return };
        let name = self.cfg.world.requests.get(usize::from(m.request)).map_or("", String::as_str);
        let key = self.cfg.keys.sync(&Keys::chunk(name, m.request), m.occurrence);
        (self.log)(Level::Debug, &format!("wait-and-leave message for {name} on {key}"));
        if let Err(e) = self.session.put(key, auth::tagged(frame, team)).wait() {
            (self.log)(Level::Warn, &format!("cannot send a sync message: {e}"));
        }
    }

    /// Turns the firmware's reports into events and status; `true` if the
    /// status changed.
    fn report(&mut self, reports: Vec<Report>, exec: &Executor<'_>) -> bool {
        let before = self.status;
        let cfg = self.cfg;
        let world = &cfg.world;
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
            match r {
                Report::Progress(step, vertex) => {
                    (self.log)(Level::Info, &format!("step {step}: at {}", vertex_name(vertex)));
                    self.status.vertex = vertex;
                    self.event(EventKind::Reached { step, vertex });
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
                    (self.log)(Level::Info, &what);
                    self.event(EventKind::ServiceStart { request, occurrence })
                }
                Report::End(request) => {
                    (self.log)(Level::Debug, &format!("served {}", request_name(request)));
                    self.event(EventKind::ServiceEnd { request })
                }
                Report::Waiting(request, occurrence, missing) => {
                    if missing != 0 && self.status.waiting_on != PeerSet(missing) {
                        (self.log)(
                            Level::Info,
                            &format!(
                                "at the meeting for {} (occurrence {}): waiting for {}",
                                request_name(request),
                                occurrence + 1,
                                car_names(missing)
                            ),
                        );
                    }
                    self.status.waiting_on = PeerSet(missing)
                }
                Report::Fault(robot_fw::Fault::StepTimeout { step, vertex }) => {
                    (self.log)(
                        Level::Warn,
                        &format!("step {step} (to vertex {vertex}) overran its timeout"),
                    );
                    self.event(EventKind::StepTimeout { step, vertex });
                }
                Report::Fault(f) => (self.log)(Level::Warn, &format!("firmware fault: {f:?}")),
            }
        }
        let state = exec.state();
        self.status.step = step_of(state);
        self.status.phase = match state {
            State::Ready | State::Moving { .. } => Phase::Moving,
            State::Serving { .. } => Phase::Serving,
            State::Meeting { meeting, .. } => {
                if !matches!(meeting.phase, ExecPhase::Waiting) {
                    self.status.waiting_on = PeerSet::default();
                }
                Phase::Meeting
            }
            State::Done => Phase::Done,
        };
        if !matches!(state, State::Meeting { .. }) {
            self.status.waiting_on = PeerSet::default();
        }
        self.status != before
    }
}

fn step_of(state: State) -> u16 {
    match state {
        State::Ready => 0,
        State::Moving { step, .. } | State::Serving { step, .. } | State::Meeting { step, .. } => {
            step
        }
        State::Done => u16::MAX,
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn keys_are_namespaced_and_checked() {
        let k = Keys::new("rule-city").unwrap();
        assert_eq!(k.table("C1"), "rule/rule-city/car/C1/table");
        assert_eq!(k.sync("H1", 0), "rule/rule-city/sync/H1/0");
        assert_eq!(k.every_car("status"), "rule/rule-city/car/*/status");
        assert_eq!(k.car_of("rule/rule-city/car/C2/alive"), Some("C2"));
        assert_eq!(k.car_of("rule/other/car/C2/alive"), None);
        assert!(Keys::new("a/b").is_err());
        assert!(Keys::new("x*").is_err());
        assert!(Keys::new("").is_err());
        assert_eq!(Keys::chunk("L1'", 3), "3");
        assert_eq!(Keys::chunk("I1", 3), "I1");
    }

    #[test]
    fn endpoints_default_to_loopback() {
        let s = Endpoints::station(vec![], vec![], None);
        assert_eq!(s.listen, [DEFAULT_ENDPOINT]);
        let s = Endpoints::station(vec!["tcp/127.0.0.1:9000".into()], vec![], None);
        assert_eq!(s.listen, ["tcp/127.0.0.1:0"]);
        let c = Endpoints::car(vec![], vec![], None);
        assert_eq!(
            (c.connect.as_slice(), c.listen.as_slice()),
            (&[DEFAULT_ENDPOINT.to_owned()][..], &["tcp/127.0.0.1:0".to_owned()][..])
        );
        assert!(config(&c).is_ok());
        // Listening elsewhere keeps the default connect: the car still
        // finds the station.
        let c = Endpoints::car(vec![], vec!["tcp/127.0.0.1:7500".into()], None);
        assert_eq!(c.connect, [DEFAULT_ENDPOINT]);
        assert_eq!(c.listen, ["tcp/127.0.0.1:7500"]);
        let c = Endpoints::car(vec!["tcp/10.0.0.1:7447".into()], vec![], None);
        assert_eq!(c.connect, ["tcp/10.0.0.1:7447"]);
        // With TLS, the defaults are TLS endpoints on loopback.
        let tls = Tls { ca: "ca.pem".into(), cert: "C1.pem".into(), key: "C1.key".into() };
        let secure = Some(Security { tls, rules: None });
        let c = Endpoints::car(vec![], vec![], secure.clone());
        assert_eq!(
            (c.connect[0].as_str(), c.listen[0].as_str()),
            (DEFAULT_TLS_ENDPOINT, "tls/127.0.0.1:0")
        );
        let s = Endpoints::station(vec![], vec![], secure);
        assert_eq!(s.listen, [DEFAULT_TLS_ENDPOINT]);
    }
}
