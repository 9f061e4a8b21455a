//! The simulated city: car kinematics along the city graph, traffic lights,
//! sensors raised by the geometry, the radio, and the firmware of every car
//! driven by its unmodified run loop.
//!
//! Geometry: each vertex has a position (the mission's `at`, or a place on a
//! circle for vertices without one); a car entering vertex v from u drives
//! the segment u -> v at its own speed. On reaching v it raises `arrived`
//! and, by the kind of v, `at_intersection` (then `green_light` once the
//! light facing it is green), `on_road`, or `at_lot` (then `parked` after the
//! parking time). A car less than the safety gap behind another on the same
//! segment gets `obstacle`, and `clear` once the gap opens again. Time is
//! simulated in fixed ticks, as fast as the machine allows, and every random
//! choice comes from one seeded ChaCha8 stream: a seed gives one run.

use std::collections::HashMap;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use robot_fw::run::run_once;
use robot_fw::time::Instant;
use robot_fw::{Executor, Input, Sensor};
use shared_proto::deploy::EventKind;
use shared_proto::table::TableError;

use crate::car::{CarIo, Report};
use crate::chassis::{Chassis, green_for_axis};
use crate::qemu::{Boot, DEFAULT_CHUNK, QemuCar, QemuError, QemuOptions, timings};
use crate::radio::{Air, MessageStats, unit};
use crate::spec::{SimConfig, WorldSpec};

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Every car finished its strategy.
    Completed,
    /// Nothing moved for the stall time while some car was not done.
    Deadlock,
    /// The time limit passed.
    Timeout,
}

/// One service by one car.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServiceRecord {
    /// The request.
    pub request: u16,
    /// Its occurrence, for a shared request.
    pub occurrence: Option<u16>,
    /// Where.
    pub vertex: u16,
    /// Start, in simulated seconds.
    pub t_start: f64,
    /// End, in simulated seconds (`NaN` if it never ended).
    pub t_end: f64,
    /// For a shared request, since when the car waited at the meeting
    /// place for the other owners, in simulated seconds.
    pub waiting_since: Option<f64>,
}

/// Where a car was and what its firmware was doing, from time `t` until its
/// next moment: the replay's record (`CarReport::track`). A new moment is
/// recorded whenever any of it changes; between two moments a driving car
/// moves at its constant speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Moment {
    /// Simulated seconds.
    pub t: f64,
    /// The vertex the car is at, or leaving.
    pub at: u16,
    /// The vertex it drives to, if it is on a segment.
    pub to: Option<u16>,
    /// The part of the segment `at` -> `to` driven, from 0 to 1.
    pub fraction: f64,
    /// Driving (on a segment and not stopped).
    pub driving: bool,
    /// The firmware's state: `ready`, `moving`, `serving`, `waiting`,
    /// `servicing-shared`, `leaving`, `done`, or `board` for a car whose
    /// firmware runs on the emulated board (its state is not visible).
    pub phase: &'static str,
    /// The step of the strategy table it is in.
    pub step: Option<u16>,
    /// The interrupts raised since the step began (while moving), as bits of
    /// [`shared_proto::table::Interrupts`].
    pub seen: u8,
}

/// The traffic lights of a run: intersection `v` is green for east-west
/// approaches while `(t_ms + phase_ms[v]) % cycle_ms < cycle_ms / 2`, for
/// north-south ones the other half of the cycle.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Lights {
    /// The cycle, in milliseconds.
    pub cycle_ms: u64,
    /// The phase of each vertex's light, in milliseconds.
    pub phase_ms: Vec<u64>,
}

impl Lights {
    /// Whether intersection `v`'s east-west approaches see green at `t_ms`.
    pub fn east_west_green(&self, v: u16, t_ms: u64) -> bool {
        let cycle = self.cycle_ms.max(2);
        let phase = self.phase_ms.get(usize::from(v)).copied().unwrap_or(0);
        (t_ms + phase) % cycle < cycle / 2
    }
}

/// One event of a car's run, as a car node would say it to the station
/// ([`crate::car::Report::event`]): the simulator's log, which the run is
/// judged by.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CarEvent {
    /// The car.
    pub car: usize,
    /// Its number among the car's events, from 0.
    pub seq: u32,
    /// When, in simulated microseconds.
    pub at_us: u64,
    /// What happened.
    pub kind: EventKind,
}

/// What one car did.
#[derive(Clone, Debug, PartialEq)]
pub struct CarReport {
    /// Its name.
    pub name: String,
    /// The vertices it reached, with the time, in order.
    pub vertices: Vec<(u16, f64)>,
    /// Its services.
    pub services: Vec<ServiceRecord>,
    /// When its strategy was done, in simulated seconds.
    pub done_at: Option<f64>,
    /// Faults its firmware reported, with the time.
    pub faults: Vec<(f64, robot_fw::Fault)>,
    /// Its speed in m/s.
    pub speed: f64,
    /// Where it was and what its firmware did, moment by moment.
    pub track: Vec<Moment>,
}

/// The result of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct SimReport {
    /// How it ended.
    pub outcome: Outcome,
    /// Every car's events, in the order they happened (each car's in its
    /// own order): what the run is judged by.
    pub events: Vec<CarEvent>,
    /// When the last car was done (or the run ended), in simulated seconds.
    pub makespan: f64,
    /// Per car.
    pub cars: Vec<CarReport>,
    /// The radio.
    pub messages: MessageStats,
    /// Radio frames the firmware refused (bad CRC, malformed).
    pub bad_frames: u64,
    /// Vertex positions used, for drawing.
    pub positions: Vec<[f64; 2]>,
    /// The radio's counts over time: a sample whenever they changed, at
    /// most one per quarter of a simulated second, and the last counts.
    pub radio: Vec<(f64, MessageStats)>,
    /// The traffic lights' timing.
    pub lights: Lights,
    /// Radio frames lost: when, at which vertex, and how many copies of the
    /// frame were lost.
    pub losses: Vec<(f64, u16, u64)>,
    /// The car that ran on the emulated microcontroller, if any.
    pub qemu: Option<QemuReport>,
}

/// What the emulated car reported.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QemuReport {
    /// Which car.
    pub car: usize,
    /// The deepest its stack went, in bytes.
    pub stack_peak: u32,
    /// Its stack size, in bytes.
    pub stack_size: u32,
    /// UART frames exchanged.
    pub frames: u64,
    /// Run-loop passes of the firmware (ticks with something to do).
    pub passes: u32,
    /// What flashing its table over the link took.
    pub flash: Option<crate::qemu::FlashStats>,
}

/// Hardware in the loop: which car runs its firmware in QEMU.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Hil {
    /// The car's index in the team.
    pub car: usize,
    /// The image and QEMU.
    pub options: QemuOptions,
}

enum Firmware<'a> {
    Host(Executor<'a>),
    Qemu(Box<QemuCar>),
}

/// Why a simulation could not start.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SimError {
    /// A car's firmware refused its table.
    Refused {
        /// The car.
        car: String,
        /// Why.
        error: TableError,
    },
    /// A car starts at a vertex that does not exist.
    BadStart(String),
    /// The emulated car failed.
    Qemu(String),
}

impl From<QemuError> for SimError {
    fn from(e: QemuError) -> Self {
        SimError::Qemu(e.to_string())
    }
}

impl std::fmt::Display for SimError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SimError::Refused { car, error } => write!(f, "car {car} refused its table: {error}"),
            SimError::BadStart(car) => {
                write!(f, "car {car} starts at a vertex that does not exist")
            }
            SimError::Qemu(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for SimError {}

pub use crate::layout::layout;

struct Car {
    io: CarIo,
    body: Chassis,
    blocked: bool,
    report: CarReport,
}

/// Runs the team in the simulated city until every car is done, a deadlock,
/// or the time limit.
///
/// # Errors
/// A car refuses its table, or starts nowhere.
pub fn simulate(spec: &WorldSpec, config: &SimConfig) -> Result<SimReport, SimError> {
    simulate_hil(spec, config, None)
}

/// [`simulate`], with one car's firmware on the emulated microcontroller.
///
/// # Errors
/// As for [`simulate`], and the emulated car's failures (it refuses its
/// table, QEMU cannot start, the link breaks).
pub fn simulate_hil(
    spec: &WorldSpec,
    config: &SimConfig,
    hil: Option<&Hil>,
) -> Result<SimReport, SimError> {
    let mut w = World::new(spec, config, hil)?;
    w.start()?;
    let tick = config.tick.total_millis().max(1);
    let limit = config.time_limit.total_millis();
    let stall = config.stall.total_millis();
    let mut now = 0u64;
    let outcome = loop {
        w.deliver(now);
        w.advance(now, tick);
        w.obstacles();
        w.run_firmware(now)?;
        w.broadcast(now);
        w.record(now);
        if w.cars.iter().all(|c| c.report.done_at.is_some()) {
            break Outcome::Completed;
        }
        if now.saturating_sub(w.last_activity) >= stall {
            break Outcome::Deadlock;
        }
        if now >= limit {
            break Outcome::Timeout;
        }
        now += tick;
    };
    w.finish(outcome, now)
}

/// The simulated city while a run goes on: the cars' bodies and
/// firmware, the air between them, the lights, and what the report will
/// hold.
struct World<'s> {
    spec: &'s WorldSpec,
    config: &'s SimConfig,
    rng: ChaCha8Rng,
    pos: Vec<nalgebra::Point2<f64>>,
    lights: Lights,
    cars: Vec<Car>,
    execs: Vec<Firmware<'s>>,
    air: Air,
    /// Radio frames the host firmware refused, and the board's.
    bad_frames: u64,
    qemu_bad: u64,
    /// When each car arrived at each meeting: (request, occurrence,
    /// car) to (vertex, ms).
    arrivals: HashMap<(u16, u16, usize), (u16, u64)>,
    events: Log,
    /// The radio's counts over time, and its losses.
    radio: Vec<(f64, MessageStats)>,
    losses: Vec<(f64, u16, u64)>,
    /// The emulated car's step, as its progress reports tell it.
    board_step: Vec<Option<u16>>,
    /// When anything last moved or was served (ms).
    last_activity: u64,
}

impl<'s> World<'s> {
    /// The city of `spec` with its cars at their starts, their firmware
    /// loaded (one on the emulated board with `hil`).
    fn new(
        spec: &'s WorldSpec,
        config: &'s SimConfig,
        hil: Option<&Hil>,
    ) -> Result<Self, SimError> {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let pos = layout(spec);
        let n = spec.vertices.len();
        let mut execs: Vec<Firmware<'_>> = Vec::new();
        for (i, c) in spec.cars.iter().enumerate() {
            if let Some(h) = hil.filter(|h| h.car == i) {
                // A board that knows only whose it is; its table goes over
                // the link, as a car's would (the simulator has no mission
                // file: its hash is 0 on both sides).
                let owner = crate::qemu::owner(spec, i as u8, 0);
                let mut car = QemuCar::launch(&h.options, Boot::Identity(owner), &c.name)?;
                car.flash(i as u8, 0, &c.table, DEFAULT_CHUNK)?;
                car.configure(timings(&config.executor))?;
                execs.push(Firmware::Qemu(Box::new(car)));
                continue;
            }
            let e = Executor::new(&c.table, spec.plan_hash, i as u8, config.executor)
                .map_err(|error| SimError::Refused { car: c.name.clone(), error })?;
            execs.push(Firmware::Host(e));
        }
        let mut cars: Vec<Car> = Vec::new();
        for c in &spec.cars {
            if usize::from(c.start) >= n {
                return Err(SimError::BadStart(c.name.clone()));
            }
            let speed =
                config.speed.0 + unit(&mut rng) * (config.speed.1 - config.speed.0).max(0.0);
            cars.push(Car {
                io: CarIo::default(),
                body: Chassis::new(c.start, speed),
                blocked: false,
                report: CarReport {
                    name: c.name.clone(),
                    vertices: Vec::new(),
                    services: Vec::new(),
                    done_at: None,
                    faults: Vec::new(),
                    speed,
                    track: Vec::new(),
                },
            });
        }
        let cycle = config.light_cycle.total_millis().max(2);
        let lights = Lights {
            cycle_ms: cycle,
            phase_ms: (0..n).map(|_| (unit(&mut rng) * cycle as f64) as u64).collect(),
        };
        let n_cars = cars.len();
        Ok(World {
            spec,
            config,
            rng,
            pos,
            lights,
            cars,
            execs,
            air: Air::default(),
            bad_frames: 0,
            qemu_bad: 0,
            arrivals: HashMap::new(),
            events: Log::new(n_cars),
            radio: Vec::new(),
            losses: Vec::new(),
            board_step: vec![None; n_cars],
            last_activity: 0,
        })
    }

    /// Every car's firmware starts its plan at time 0.
    fn start(&mut self) -> Result<(), SimError> {
        for e in &mut self.execs {
            match e {
                Firmware::Host(e) => {
                    let _ = e.handle(Input::Start, Instant::ZERO);
                }
                Firmware::Qemu(q) => q.start()?,
            }
        }
        for i in 0..self.cars.len() {
            self.events.push(i, 0, EventKind::Started { step: 0 });
        }
        Ok(())
    }

    /// Radio frames due at `now` reach their cars.
    fn deliver(&mut self, now: u64) {
        while let Some((r, frame)) = self.air.due(now) {
            self.cars[r].io.inbox.push_back(frame);
        }
    }

    /// Motion for one tick, and the sensors it raises.
    fn advance(&mut self, now: u64, tick: u64) {
        let (spec, pos, lights) = (self.spec, &self.pos, &self.lights);
        let kinds = |v: u16| spec.vertices[usize::from(v)].kind;
        let green_for = |v: u16, from: u16, t: u64| -> bool {
            green_for_axis(pos, v, from, lights.east_west_green(v, t))
        };
        let park = self.config.park.total_millis();
        for car in &mut self.cars {
            if car.body.advance(now, tick, kinds, park, green_for, &mut car.io.sensors) {
                self.last_activity = now;
            }
        }
    }

    /// Obstacles: a car too close behind another on the same segment.
    fn obstacles(&mut self) {
        let (cars, config) = (&mut self.cars, self.config);
        let mut on_edge: HashMap<(u16, u16), Vec<usize>> = HashMap::new();
        for (i, car) in cars.iter().enumerate() {
            if let Some(t) = car.body.target {
                on_edge.entry((car.body.at, t)).or_default().push(i);
            }
        }
        let mut ahead_gap: Vec<Option<f64>> = vec![None; cars.len()];
        for list in on_edge.values() {
            let mut sorted = list.clone();
            sorted.sort_by(|&a, &b| {
                cars[b].body.progress.total_cmp(&cars[a].body.progress).then(a.cmp(&b))
            });
            for w in sorted.windows(2) {
                ahead_gap[w[1]] = Some(cars[w[0]].body.progress - cars[w[1]].body.progress);
            }
        }
        for (i, car) in cars.iter_mut().enumerate() {
            let gap = ahead_gap[i];
            if !car.blocked && car.body.target.is_some() && gap.is_some_and(|g| g < config.gap) {
                car.blocked = true;
                car.io.sensors.push_back(Sensor::Obstacle);
            } else if car.blocked && gap.is_none_or(|g| g >= config.gap * 1.5) {
                car.blocked = false;
                car.io.sensors.push_back(Sensor::Clear);
            }
        }
    }

    /// The firmware of every car, one pass at `now`: its commands to the
    /// body, its reports to the log and the report.
    fn run_firmware(&mut self, now: u64) -> Result<(), SimError> {
        let World {
            cars,
            execs,
            pos,
            events,
            arrivals,
            board_step,
            bad_frames,
            qemu_bad,
            last_activity,
            ..
        } = self;
        for (i, (car, exec)) in cars.iter_mut().zip(execs.iter_mut()).enumerate() {
            car.io.now = Instant::from_millis(now);
            let done = match exec {
                Firmware::Host(exec) => {
                    let Ok(pass) = run_once(exec, &mut car.io);
                    *bad_frames += u64::from(pass.bad_frames);
                    pass.done
                }
                Firmware::Qemu(q) => {
                    let refused = q.tick(&mut car.io)?;
                    *qemu_bad = u64::from(refused);
                    q.is_done()
                }
            };
            for cmd in std::mem::take(&mut car.io.commands) {
                car.body.command(cmd, pos);
            }
            for r in std::mem::take(&mut car.io.reports) {
                let t = now as f64 / 1000.0;
                if let Some(kind) = r.event() {
                    events.push(i, now, kind);
                }
                match r {
                    Report::Progress(step, v) => {
                        car.report.vertices.push((v, t));
                        board_step[i] = Some(step);
                    }
                    Report::Waiting(req, occ, _) => {
                        arrivals.entry((req, occ, i)).or_insert((car.body.at, now));
                    }
                    Report::Begin(req, occ) => {
                        *last_activity = now;
                        let waiting_since = occ
                            .and_then(|k| arrivals.get(&(req, k, i)))
                            .map(|&(_, at)| at as f64 / 1000.0);
                        car.report.services.push(ServiceRecord {
                            request: req,
                            occurrence: occ,
                            vertex: car.body.at,
                            t_start: t,
                            t_end: f64::NAN,
                            waiting_since,
                        });
                    }
                    Report::Fault(f) => car.report.faults.push((t, f)),
                    Report::End(req) => {
                        *last_activity = now;
                        if let Some(s) =
                            car.report.services.iter_mut().rev().find(|s| s.request == req)
                        {
                            s.t_end = t;
                        }
                    }
                }
            }
            if done && car.report.done_at.is_none() {
                car.report.done_at = Some(now as f64 / 1000.0);
                *last_activity = now;
                events.push(i, now, EventKind::Done);
            }
        }
        Ok(())
    }

    /// The air: frames sent at a communication vertex reach the cars
    /// standing at the same vertex.
    fn broadcast(&mut self, now: u64) {
        let World { spec, config, cars, air, rng, losses, .. } = self;
        for i in 0..cars.len() {
            let frames = std::mem::take(&mut cars[i].io.outbox);
            if frames.is_empty() {
                continue;
            }
            let (at, moving) = (cars[i].body.at, cars[i].body.target.is_some());
            let receivers: Vec<usize> = (0..cars.len())
                .filter(|&j| j != i && cars[j].body.target.is_none() && cars[j].body.at == at)
                .collect();
            for f in frames {
                if moving || !spec.vertices[usize::from(at)].comm {
                    air.stats.sent += 1;
                    air.stats.out_of_range += 1;
                    continue;
                }
                let lost = air.stats.lost;
                air.broadcast(
                    rng,
                    now,
                    &f,
                    &receivers,
                    config.loss,
                    config.dup,
                    config.max_delay.total_millis(),
                );
                if air.stats.lost > lost {
                    losses.push((now as f64 / 1000.0, at, air.stats.lost - lost));
                }
            }
        }
    }

    /// The replay's record: each car's moment, the radio's counts.
    fn record(&mut self, now: u64) {
        let World { cars, execs, board_step, radio, air, .. } = self;
        for (i, (car, exec)) in cars.iter_mut().zip(execs.iter()).enumerate() {
            let (phase, step, seen) = match exec {
                Firmware::Host(e) => firmware_state(e.state()),
                Firmware::Qemu(_) => ("board", board_step[i], 0),
            };
            record(&mut car.report.track, &car.body, now, phase, step, seen);
        }
        let quiet = radio.last().is_some_and(|&(t, _)| (now as f64) < t * 1000.0 + 250.0);
        let last = radio.last().map_or(MessageStats::default(), |&(_, s)| s);
        if !quiet && air.stats != last {
            radio.push((now as f64 / 1000.0, air.stats));
        }
    }

    /// The report of the run that ended with `outcome` at `now`.
    fn finish(self, outcome: Outcome, now: u64) -> Result<SimReport, SimError> {
        let World {
            mut execs,
            mut bad_frames,
            qemu_bad,
            mut radio,
            air,
            cars,
            events,
            pos,
            lights,
            losses,
            ..
        } = self;
        let mut qemu = None;
        for (i, e) in execs.iter_mut().enumerate() {
            if let Firmware::Qemu(q) = e {
                q.shutdown()?;
                let (stack_peak, stack_size, passes) = q.memory.unwrap_or((0, 0, 0));
                qemu = Some(QemuReport {
                    car: i,
                    stack_peak,
                    stack_size,
                    frames: q.frames,
                    passes,
                    flash: q.flash_stats,
                });
            }
        }
        bad_frames += qemu_bad;
        if radio.last().map_or(MessageStats::default(), |&(_, s)| s) != air.stats {
            radio.push((now as f64 / 1000.0, air.stats));
        }
        let makespan = match outcome {
            Outcome::Completed => cars.iter().filter_map(|c| c.report.done_at).fold(0.0, f64::max),
            Outcome::Deadlock | Outcome::Timeout => now as f64 / 1000.0,
        };
        Ok(SimReport {
            outcome,
            events: events.events,
            makespan,
            cars: cars.into_iter().map(|c| c.report).collect(),
            messages: air.stats,
            bad_frames,
            positions: pos.iter().map(|p| [p.x, p.y]).collect(),
            radio,
            lights,
            losses,
            qemu,
        })
    }
}

/// The run's event log as it grows: each car's events numbered in its
/// order.
struct Log {
    events: Vec<CarEvent>,
    next: Vec<u32>,
}

impl Log {
    fn new(cars: usize) -> Log {
        Log { events: Vec::new(), next: vec![0; cars] }
    }

    /// Car `car`'s next event, at `now_ms` (simulated).
    fn push(&mut self, car: usize, now_ms: u64, kind: EventKind) {
        let seq = self.next[car];
        self.next[car] += 1;
        self.events.push(CarEvent { car, seq, at_us: now_ms.saturating_mul(1000), kind });
    }
}

/// Adds the car's moment at `now_ms` to `track` if anything of it changed
/// (see [`Moment`]).
fn record(
    track: &mut Vec<Moment>,
    b: &Chassis,
    now_ms: u64,
    phase: &'static str,
    step: Option<u16>,
    seen: u8,
) {
    let m = Moment {
        t: now_ms as f64 / 1000.0,
        at: b.at,
        to: b.target,
        fraction: if b.length > 0.0 { (b.progress / b.length).min(1.0) } else { 0.0 },
        driving: b.target.is_some() && !b.stopped,
        phase,
        step,
        seen,
    };
    let key = |m: &Moment| (m.at, m.to, m.driving, m.phase, m.step, m.seen);
    if track.last().is_none_or(|l| key(l) != key(&m)) {
        track.push(m);
    }
}

/// The phase, step and interrupts seen of a host car's firmware state (see
/// [`Moment`]).
fn firmware_state(state: robot_fw::State) -> (&'static str, Option<u16>, u8) {
    let seen = match state {
        robot_fw::State::Moving { seen, .. } => seen.bits(),
        _ => 0,
    };
    (state.name(), state.step(), seen)
}
