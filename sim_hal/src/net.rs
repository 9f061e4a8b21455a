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

use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::Locality;

pub use crate::node::{
    CarConfig, CarExit, CarNode, Idle, Keys, Level, NetError, NodeOutput, Plan, PlanRun,
    check_chunk,
};

mod security;
pub use security::{AccessRules, ROUTER_NAME, STATION_NAME, Security, Tls, router_config};

/// The station's default endpoint.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// The station's default endpoint over TLS.
pub const DEFAULT_TLS_ENDPOINT: &str = "tls/127.0.0.1:7447";

fn zerr(what: &str) -> impl Fn(zenoh::Error) -> NetError + '_ {
    move |e| NetError(format!("{what}: {e}"))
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

    /// A car's through a site's router only ([`client_config`]): connect
    /// to `connect`, listen nowhere.
    pub fn client(connect: Vec<String>, security: Option<Security>) -> Self {
        Endpoints { connect, listen: Vec::new(), security }
    }

    fn defaults(security: Option<&Security>) -> (&'static str, &'static str) {
        match security {
            None => (DEFAULT_ENDPOINT, "tcp/127.0.0.1:0"),
            Some(_) => (DEFAULT_TLS_ENDPOINT, "tls/127.0.0.1:0"),
        }
    }
}

/// A car's session through a site's router only: a zenoh client of the
/// routers it connects to, listening nowhere, so that every message goes
/// through a router (no direct links between cars, whose state after a car
/// was frozen or cut off past its lease zenoh's gossip does not always
/// mend). The router must be up when the session opens.
///
/// # Errors
/// As [`config`], or listen endpoints ([`Endpoints::client`] has none).
pub fn client_config(endpoints: &Endpoints) -> Result<zenoh::Config, NetError> {
    if !endpoints.listen.is_empty() {
        return Err(NetError("a car that talks through a router listens nowhere".into()));
    }
    let mut c = config(endpoints)?;
    c.insert_json5("mode", "\"client\"")
        .map_err(|e| NetError(format!("zenoh configuration mode: {e}")))?;
    Ok(c)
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
    let list = |v: &[String]| serde_json::Value::from(v.to_vec()).to_string();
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
    open_with(config(endpoints)?, endpoints)
}

/// Opens a session of configuration `c` ([`config`] of `endpoints`).
///
/// # Errors
/// A listen address in use, or another failure to open.
pub fn open_with(c: zenoh::Config, endpoints: &Endpoints) -> Result<zenoh::Session, NetError> {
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

pub use crate::now_us;

/// The process's peak resident memory (VmHWM), in KiB, where Linux tells it.
pub fn peak_memory_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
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

type Fifo<T> = zenoh::handlers::FifoChannelHandler<T>;

/// How many frames a subscription holds until its loop takes them. zenoh
/// hands frames over from its own threads, which wait while a queue is
/// full; a link that cannot take a `Block` message for 5 s is closed
/// (`transport/link/tx/queue/congestion_control/block/wait_before_close`),
/// and peers do not link again. So a queue must outlast any slow pass of
/// its loop: a team of 24 on two cores, each car saying 100 frames a
/// second at 20 times real time, filled zenoh's default 256 and lost
/// links. Frames are small: this is a few MiB at most.
pub const QUEUE: usize = 16_384;

/// The handler of every subscription a loop drains: a queue of [`QUEUE`].
pub fn queue() -> zenoh::handlers::FifoChannel {
    zenoh::handlers::FifoChannel::new(QUEUE)
}

/// The zenoh side of one car process: its declarations.
struct Wires<'s> {
    session: &'s zenoh::Session,
    keys: &'s Keys,
    flashes: zenoh::query::Queryable<Fifo<zenoh::query::Query>>,
    /// Matches the table queryable of another car process of this name.
    twins: zenoh::query::Querier<'static>,
    control: zenoh::pubsub::Subscriber<Fifo<zenoh::sample::Sample>>,
    lights: zenoh::pubsub::Subscriber<Fifo<zenoh::sample::Sample>>,
    sync: zenoh::pubsub::Subscriber<Fifo<zenoh::sample::Sample>>,
    /// Frames of peers the station passes on to this car alone.
    inbox: zenoh::pubsub::Subscriber<Fifo<zenoh::sample::Sample>>,
    status: zenoh::pubsub::Publisher<'s>,
    events: zenoh::pubsub::Publisher<'s>,
    alive: zenoh::pubsub::Subscriber<Fifo<zenoh::sample::Sample>>,
    /// The peers this session saw at the last check (`None`: not checked
    /// yet), and when that was.
    peers: Option<usize>,
    checked: Option<std::time::Instant>,
    check_every: std::time::Duration,
}

impl Wires<'_> {
    /// Feeds what arrived on the table, control, light and liveliness
    /// keys to the node; `running`: the plan and step being run.
    fn pump(
        &mut self,
        node: &mut CarNode<'_>,
        running: Option<(u64, u16)>,
        mut board: Option<&mut crate::qemu::QemuCar>,
        log: &mut dyn FnMut(Level, &str),
    ) {
        while let Ok(Some(query)) = self.flashes.try_recv() {
            let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            let twin = self.twins.matching_status().wait().is_ok_and(|m| m.matching());
            let reply = match node.answer(now_us(), &bytes, twin, running, board.is_some()) {
                crate::node::Answer::Reply(reply) => reply,
                crate::node::Answer::ToBoard(f) => {
                    let took = match board.as_deref_mut() {
                        Some(b) => {
                            b.flash(f.robot(), f.mission(), f.table(), crate::qemu::DEFAULT_CHUNK)
                        }
                        None => Err(crate::qemu::QemuError::Link("this car has no board".into())),
                    };
                    node.board_took(now_us(), *f, took)
                }
            };
            if let Err(e) = query.reply(query.key_expr().clone(), reply).wait() {
                log(Level::Warn, &format!("cannot answer on the table key: {e}"));
            }
        }
        while let Ok(Some(s)) = self.lights.try_recv() {
            node.on_light(now_us(), &s.payload().to_bytes());
        }
        while let Ok(Some(s)) = self.control.try_recv() {
            node.on_control(now_us(), &s.payload().to_bytes());
        }
        while let Ok(Some(s)) = self.alive.try_recv() {
            if let Some(name) = self.keys.car_of(s.key_expr().as_str()) {
                node.on_alive(name, s.kind() == zenoh::sample::SampleKind::Put);
            }
        }
    }

    /// Says what the node queued, and says whether the car is connected
    /// when that changed (checked once a status period).
    fn flush(&mut self, node: &mut CarNode<'_>, log: &mut dyn FnMut(Level, &str)) {
        if self.checked.is_none_or(|t| t.elapsed() >= self.check_every) {
            self.checked = Some(std::time::Instant::now());
            let info = self.session.info();
            // A car in client mode (`rule-car --via-router`) has routers only.
            let n = info.peers_zid().wait().count() + info.routers_zid().wait().count();
            if self.peers != Some(n) {
                if n == 0 {
                    log(Level::Warn, "not connected to any peer (is the station running?)");
                } else {
                    log(Level::Info, &format!("connected to {n} peer(s)"));
                }
                self.peers = Some(n);
            }
        }
        while let Some(o) = node.poll_output() {
            let sent = match o {
                NodeOutput::Log(level, line) => {
                    log(level, &line);
                    Ok(())
                }
                NodeOutput::Status(b) => self.status.put(b).wait().map_err(|e| ("status", e)),
                NodeOutput::Event(b) => self.events.put(b).wait().map_err(|e| ("an event", e)),
                NodeOutput::Sync { request, occurrence, bytes } => {
                    let key = self.keys.sync(&request, occurrence);
                    log(Level::Debug, &format!("wait-and-leave message on {key}"));
                    self.session.put(key, bytes).wait().map_err(|e| ("a sync message", e))
                }
            };
            if let Err((what, e)) = sent {
                log(Level::Warn, &format!("cannot publish {what}: {e}"));
            }
        }
    }

    /// Keeps the queue of wait-and-leave frames short while no plan runs.
    fn drain_sync(&mut self) {
        while let Ok(Some(_)) = self.sync.try_recv() {}
        while let Ok(Some(_)) = self.inbox.try_recv() {}
    }
}

/// Runs one car process until its exit condition: waits to be flashed,
/// runs its plan when the station says start (or at once when resumed),
/// publishes its status and events, and speaks wait-and-leave over the
/// session. The conversation is [`CarNode`] and [`PlanRun`] (sans-IO);
/// this is their driver. With a `board`, the plan runs on the firmware of
/// the car's board (flashed over its link as the station flashes the car);
/// a board that stops answering is launched again, and the car waits to
/// be flashed again from its progress.
///
/// # Errors
/// A zenoh declaration failed, or the board cannot be launched.
pub fn run_car(
    cfg: &CarConfig,
    session: &zenoh::Session,
    mut board: Option<&mut crate::qemu::Board>,
    log: &mut dyn FnMut(Level, &str),
) -> Result<CarExit, NetError> {
    let launch = |b: &mut crate::qemu::Board| {
        b.car().map(|_| ()).map_err(|e| NetError(format!("cannot start the car's board: {e}")))
    };
    if let Some(b) = board.as_deref_mut() {
        launch(b)?;
        if let Some(id) = b.identity {
            let (a, bb, c) = id.firmware;
            log(
                Level::Info,
                &format!(
                    "board: rule-board {a}.{bb}.{c} (link {}), robot {}, slot {:?}, {} bytes a table",
                    id.link,
                    id.robot.map_or("?".to_owned(), |r| r.to_string()),
                    id.slot,
                    id.capacity
                ),
            );
        }
    }
    let keys = &cfg.keys;
    let _token = session
        .liveliness()
        .declare_token(keys.alive(&cfg.name))
        .wait()
        .map_err(zerr("liveliness token"))?;
    let block = CongestionControl::Block;
    let mut w = Wires {
        session,
        keys,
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
            .with(queue())
            .wait()
            .map_err(zerr("control subscriber"))?,
        lights: session
            .declare_subscriber(keys.lights())
            .with(queue())
            .wait()
            .map_err(zerr("light subscriber"))?,
        sync: session
            .declare_subscriber(keys.every_sync())
            .with(queue())
            .allowed_origin(Locality::Remote)
            .wait()
            .map_err(zerr("sync subscriber"))?,
        inbox: session
            .declare_subscriber(keys.inbox(&cfg.name))
            .with(queue())
            .wait()
            .map_err(zerr("inbox subscriber"))?,
        status: session
            .declare_publisher(keys.status(&cfg.name))
            .congestion_control(block)
            .wait()
            .map_err(zerr("status publisher"))?,
        events: session
            .declare_publisher(keys.events(&cfg.name))
            .congestion_control(block)
            .wait()
            .map_err(zerr("events publisher"))?,
        alive: session
            .liveliness()
            .declare_subscriber(keys.every_car("alive"))
            .history(true)
            .wait()
            .map_err(zerr("liveliness subscriber"))?,
        peers: None,
        checked: None,
        check_every: cfg.status_every,
    };
    let mut node = CarNode::new(cfg, random_key()?, now_us());
    w.flush(&mut node, log);
    let mut board_checked = std::time::Instant::now();
    loop {
        // Between plans: answer hellos and flashes, follow the lights,
        // the controls and the team, until a plan is to run.
        let plan = loop {
            if let Some(b) = board.as_deref_mut() {
                // An idle board is asked who it is once a second: one that
                // does not answer (QEMU ended) is launched again.
                if board_checked.elapsed() >= std::time::Duration::from_secs(1) {
                    board_checked = std::time::Instant::now();
                    if let Some(Err(e)) = b.running().map(|c| c.who()) {
                        log(Level::Warn, &format!("the board is gone ({e}): starting it again"));
                        b.lost();
                    }
                }
                launch(b)?;
            }
            w.pump(&mut node, None, board.as_deref_mut().and_then(|b| b.running()), log);
            w.drain_sync();
            match node.poll_idle(now_us()) {
                Idle::Run(plan) => break plan,
                Idle::TimedOut => {
                    w.flush(&mut node, log);
                    return Ok(CarExit::Idle);
                }
                Idle::Waiting => {}
            }
            node.publish_status(now_us(), false);
            w.flush(&mut node, log);
            std::thread::sleep(cfg.tick);
        };
        let brain = board.as_deref_mut().and_then(|b| b.running());
        let mut run = PlanRun::start_on(&mut node, &plan, now_us(), brain)?;
        let exit = loop {
            let heard =
                || w.sync.try_recv().ok().flatten().or_else(|| w.inbox.try_recv().ok().flatten());
            while let Some(s) = heard() {
                if let Some(frame) = node.on_sync(now_us(), &s.payload().to_bytes(), &plan) {
                    run.deliver(frame);
                }
            }
            w.pump(&mut node, Some(run.busy()), None, log);
            // The time of the pass, taken after the radio is read and
            // before the firmware runs: an event is never stamped later
            // than a message it caused, nor earlier than one that caused it.
            let exit = run.tick(&mut node, now_us());
            w.flush(&mut node, log);
            if let Some(exit) = exit {
                break exit;
            }
            std::thread::sleep(cfg.tick);
        };
        drop(run);
        if exit == CarExit::BoardLost {
            if let Some(b) = board.as_deref_mut() {
                b.lost();
            }
        }
        if matches!(exit, CarExit::Fenced | CarExit::Halted | CarExit::BoardLost) {
            // It waits for a flash at once, `once` or not: the station
            // flashes it again from its progress (a flash taken while it
            // lingered would be forgotten after).
            node.stand_by(now_us());
            w.flush(&mut node, log);
            continue;
        }
        // Linger ([`CarNode::lingers`]): the final status stays on the
        // network a moment, and a car that did its plan stays until the
        // station holds every event of it.
        let ended = now_us();
        while node.lingers(now_us(), ended, exit) {
            w.pump(&mut node, None, board.as_deref_mut().and_then(|b| b.running()), log);
            w.drain_sync();
            node.publish_status(now_us(), false);
            w.flush(&mut node, log);
            std::thread::sleep(cfg.tick);
        }
        if cfg.once {
            return Ok(exit);
        }
        node.end_linger(now_us());
        w.flush(&mut node, log);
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
        let inbox = k.inbox("C1");
        assert_eq!(inbox, "rule/rule-city/car/C1/sync");
        assert!(
            !inbox.starts_with(k.every_sync().trim_end_matches("**")),
            "the team's frames are elsewhere"
        );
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
