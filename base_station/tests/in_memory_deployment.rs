//! The whole deployment conversation with no network: the station's
//! sans-IO judge (`rule_station::deployment::Judge`) and one sans-IO car
//! node per robot (`sim_hal::node::CarNode` and `PlanRun`, the firmware's
//! executor on the simulated body) exchange their bytes through an
//! in-memory bus that a test can make lossy, duplicating, or cut, on a
//! clock of its own. The same machines run under zenoh in `rule-station
//! deploy` and `rule-car`; here every run is deterministic from its seed and
//! takes no wall time to speak of.

mod common;

use std::path::Path;
use std::time::Duration;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rule_station::deployment::{Deployment, Input, Judge, MonitorOptions, MonitorReport, Output};
use rule_station::mission::Mission;
use rule_station::task::Task;
use shared_proto::deploy::Phase;
use sim_hal::node::{CarConfig, CarNode, Idle, NodeOutput, Plan, PlanRun};

const T0: u64 = 1_800_000_000_000_000;
/// One pass of every machine, in wall microseconds.
const PASS: u64 = 2_000;

fn deployment(example: &str) -> Deployment {
    deployment_of(example, "task.re")
}

/// The deployment of an example's task file `task` (`task.re`, or a formula
/// `task.ltl`).
fn deployment_of(example: &str, task: &str) -> Deployment {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples").join(example);
    let mission = Mission::load(&dir.join("mission.toml")).unwrap();
    let path = dir.join(task);
    let task = Task::for_mission(&path, Task::read(&path).unwrap(), &mission).unwrap();
    let s = rule_station::synthesis::synthesize(&mission, &task, &Default::default()).unwrap();
    let tables = s.robots.iter().map(|p| p.table.clone()).collect();
    let creds = common::credentials(&mission, [3; 32]);
    let mut d = Deployment::new(mission, &task, tables, &dir, creds).unwrap();
    d.run = 0x0b5e_55ed;
    d
}

/// True with probability `p`.
fn chance(rng: &mut ChaCha8Rng, p: f64) -> bool {
    (rng.next_u64() as f64 / u64::MAX as f64) < p
}

/// One car process: its node and, once started, its run.
struct Car<'c> {
    node: CarNode<'c>,
    run: Option<PlanRun<'static>>,
    plan: Option<&'static Plan>,
}

/// When a car crashes: a test of its status.
type When = std::rc::Rc<dyn Fn(&shared_proto::deploy::CarStatus) -> bool>;

/// What a scenario does to the bus and the cars.
#[derive(Default)]
struct Faults {
    /// Each wait-and-leave frame is lost with this probability, and
    /// delivered twice with this one.
    loss: f64,
    dup: f64,
    /// Each status and event a car says is lost on its way to the station
    /// with this probability (a link that dropped while it was on it).
    report_loss: f64,
    /// The station is gone from this time on (nothing it says arrives, it
    /// hears nothing).
    station_dies_at: Option<u64>,
    /// Car `.0` crashes at the first pass where its status says `.1`, and
    /// a new process of it comes up `.2` µs later.
    crash: Option<(usize, When, u64)>,
    /// Robots lost for good after this long down (`--grace`).
    grace: Option<Duration>,
    /// The link between cars `.0` and `.1` drops for good at `.2` (µs
    /// after `T0`): each sees the other's token go, and their frames reach
    /// each other only as the station passes them on.
    cut: Option<(usize, usize, u64)>,
}

struct World<'c> {
    /// The deployment of the first run (its mission and task), and of the
    /// current one (a replan's).
    first: &'c Deployment,
    d: &'c Deployment,
    /// Services done, positions and losses, over the replans.
    progress: rule_station::synthesis::replan::Progress,
    /// The runs that stopped for a replan, and why the task could not be
    /// finished (parking).
    stopped: Vec<MonitorReport>,
    parked: Option<String>,
    opts: MonitorOptions,
    cfgs: &'c [CarConfig],
    cars: Vec<Option<Car<'c>>>,
    judge: Judge<'c>,
    rng: ChaCha8Rng,
    faults: Faults,
    now: u64,
    report: Option<MonitorReport>,
    log: Vec<String>,
    /// Whether the cut of `Faults::cut` has been told to its two cars.
    cut_done: bool,
}

impl<'c> World<'c> {
    fn new(d: &'c Deployment, cfgs: &'c [CarConfig], faults: Faults, seed: u64) -> World<'c> {
        let opts = MonitorOptions {
            time_scale: 20.0,
            timeout: Duration::from_secs(300),
            grace: faults.grace,
            ..Default::default()
        };
        let mut w = World {
            first: d,
            d,
            progress: rule_station::synthesis::replan::Progress::start(&d.mission),
            stopped: Vec::new(),
            parked: None,
            opts: opts.clone(),
            cfgs,
            cars: Vec::new(),
            judge: Judge::new(d, opts, T0),
            rng: ChaCha8Rng::seed_from_u64(seed),
            faults,
            now: T0,
            report: None,
            log: Vec::new(),
            cut_done: false,
        };
        for i in 0..cfgs.len() {
            let car = w.boot(i);
            w.cars.push(Some(car));
            w.flash(i, None);
        }
        w
    }

    fn station_alive(&self) -> bool {
        self.faults.station_dies_at.is_none_or(|t| self.now < t)
    }

    fn boot(&mut self, i: usize) -> Car<'c> {
        let mut secret = [0u8; 32];
        self.rng.fill_bytes(&mut secret);
        let mut node = CarNode::new(&self.cfgs[i], secret, self.now);
        // Liveliness with history: it hears of every car process up.
        for (k, c) in self.cars.iter().enumerate() {
            if c.is_some() && k != i {
                node.on_alive(&self.cfgs[k].name, true);
            }
        }
        if self.station_alive() {
            self.judge.handle(self.now, Input::Alive { robot: i, present: true });
        }
        for (k, c) in self.cars.iter_mut().enumerate() {
            if let (Some(c), true) = (c, k != i) {
                c.node.on_alive(&self.cfgs[i].name, true);
            }
        }
        Car { node, run: None, plan: None }
    }

    /// The station's hello and flash to car `i`, as `deploy::flash_one`
    /// sends them; the outcome.
    fn flash(
        &mut self,
        i: usize,
        resume: Option<shared_proto::deploy::Resume>,
    ) -> rule_station::deployment::FlashOutcome {
        let now = self.now;
        let Some(car) = self.cars[i].as_mut() else {
            return rule_station::deployment::FlashOutcome::Missing;
        };
        let hello = car.node.on_query(now, &self.d.hello_request(), false, None);
        let boot = match self.d.hello_answer(i, &[hello]) {
            Ok(b) => b,
            Err(o) => return o,
        };
        let flash = self.d.flash_request(i, self.d.run, &boot, resume);
        let reply = car.node.on_query(now, &flash, false, None);
        self.d.flash_answer(i, &boot, &flash, &[reply], Duration::ZERO)
    }

    /// One pass: every car runs, the bus carries what they said, the
    /// judge hears it, ticks, and what it says reaches the cars.
    fn pass(&mut self) {
        self.now += PASS;
        let now = self.now;
        // A crash, and the new process.
        if let Some((i, when, after)) = self.faults.crash.clone() {
            if self.cars[i].as_ref().is_some_and(|c| when(&c.node.status()) && c.run.is_some()) {
                self.cars[i] = None;
                self.log.push(format!("{:.2}s crash of car {i}", (now - T0) as f64 / 1e6));
                if self.station_alive() {
                    self.judge.handle(now, Input::Alive { robot: i, present: false });
                }
                let name = self.cfgs[i].name.clone();
                for c in self.cars.iter_mut().flatten() {
                    c.node.on_alive(&name, false);
                }
                self.faults.crash =
                    Some((i, std::rc::Rc::new(|_| false), now.saturating_add(after)));
            } else if self.cars[i].is_none() && now >= after {
                let car = self.boot(i);
                self.cars[i] = Some(car);
                self.faults.crash = None;
            }
        }
        // The link between two cars drops.
        let cut = self.faults.cut.filter(|&(_, _, at)| now >= T0 + at);
        if let Some((a, b, _)) = cut {
            if !self.cut_done {
                self.cut_done = true;
                self.log.push(format!("cut {a}-{b}"));
                let (na, nb) = (self.cfgs[a].name.clone(), self.cfgs[b].name.clone());
                if let Some(c) = self.cars[a].as_mut() {
                    c.node.on_alive(&nb, false);
                }
                if let Some(c) = self.cars[b].as_mut() {
                    c.node.on_alive(&na, false);
                }
            }
        }
        // The meetings whose frames the station passes on.
        let stuck = if self.station_alive() { self.judge.stuck_meetings() } else { Vec::new() };
        let mut said: Vec<(usize, NodeOutput)> = Vec::new();
        for (i, slot) in self.cars.iter_mut().enumerate() {
            let Some(car) = slot else { continue };
            if car.run.is_none() && car.node.status().phase != Phase::Done {
                if let Idle::Run(plan) = car.node.poll_idle(now) {
                    let plan: &'static Plan = Box::leak(Box::new(plan));
                    car.plan = Some(plan);
                    car.run = Some(PlanRun::start(&mut car.node, plan, now).unwrap());
                }
            }
            if let Some(run) = car.run.as_mut() {
                if run.tick(&mut car.node, now).is_some() {
                    car.run = None;
                }
            } else {
                car.node.publish_status(now, false);
            }
            while let Some(o) = car.node.poll_output() {
                said.push((i, o));
            }
        }
        for (i, o) in said {
            let report = matches!(o, NodeOutput::Status(_) | NodeOutput::Event(_));
            if report
                && self.faults.report_loss > 0.0
                && chance(&mut self.rng, self.faults.report_loss)
            {
                continue;
            }
            match o {
                NodeOutput::Log(_, line) => self.log.push(format!("{} {line}", self.cfgs[i].name)),
                NodeOutput::Status(bytes) if self.station_alive() => {
                    self.judge.handle(now, Input::Status { robot: i, bytes: &bytes });
                }
                NodeOutput::Event(bytes) if self.station_alive() => {
                    self.judge.handle(now, Input::Event { robot: i, bytes: &bytes });
                }
                NodeOutput::Sync { request, occurrence, bytes } => {
                    let key = self.d.keys.sync(&request, occurrence);
                    // Of the senders an owner there waits on, to it.
                    let relay_to = |k: usize| {
                        stuck.iter().any(|(m, to, from)| *m == key && *to == k && from.contains(i))
                    };
                    for (k, slot) in self.cars.iter_mut().enumerate() {
                        let Some(car) = slot else { continue };
                        if k == i || chance(&mut self.rng, self.faults.loss) {
                            continue;
                        }
                        let dup = chance(&mut self.rng, self.faults.dup);
                        // Directly, unless their link dropped, and as the
                        // station passes it on when their meeting is stuck
                        // (`deploy::monitor`).
                        let direct =
                            !cut.is_some_and(|(a, b, _)| (i, k) == (a, b) || (i, k) == (b, a));
                        let copies =
                            usize::from(direct) + usize::from(relay_to(k)) + usize::from(dup);
                        for _ in 0..copies {
                            if let (Some(plan), Some(run)) = (car.plan, car.run.as_mut()) {
                                if let Some(frame) = car.node.on_sync(now, &bytes, plan) {
                                    run.deliver(frame);
                                }
                            }
                        }
                    }
                }
                _ => {}
            }
        }
        if !self.station_alive() {
            return;
        }
        self.judge.tick(now);
        while let Some(o) = self.judge.poll_output() {
            match o {
                Output::Log(l) => self.log.push(l),
                Output::Control(b) => {
                    self.cars.iter_mut().flatten().for_each(|c| c.node.on_control(now, &b))
                }
                Output::Light { bytes, .. } => {
                    self.cars.iter_mut().flatten().for_each(|c| c.node.on_light(now, &bytes))
                }
                Output::Abort(frames) => {
                    for b in frames {
                        self.cars.iter_mut().flatten().for_each(|c| c.node.on_control(now, &b));
                    }
                }
                Output::Hello(i) => {
                    let boot = self.cars[i].as_mut().and_then(|car| {
                        let hello = car.node.on_query(now, &self.d.hello_request(), false, None);
                        self.d.hello_answer(i, &[hello]).ok()
                    });
                    let boot = boot.map(|b| shared_proto::auth::boot_id(&b));
                    self.judge.handle(now, Input::Hello { robot: i, boot });
                }
                Output::Reflash(i, r) => {
                    let outcome = self.flash(i, Some(r));
                    self.judge.handle(now, Input::Flashed { robot: i, outcome });
                }
                Output::NotReady(why) => panic!("not ready: {why}"),
                Output::End(r) => self.report = Some(r),
                Output::Replan(r) => self.replan(now, *r),
            }
        }
    }

    /// The station's part after a run stopped for a replan, as `deploy`
    /// does it: the next run's tables (the rest of the task, or parking),
    /// flashed to the robots not lost, and a judge of that run.
    fn replan(&mut self, now: u64, r: rule_station::deployment::Replanning) {
        let config = rule_station::synthesis::Config::default();
        let next = self.first.next_run(&mut self.progress, &r.progress, &config).unwrap();
        self.stopped.push(r.report);
        let d = match next {
            rule_station::deployment::NextRun::Plans { deployment, line } => {
                self.log.push(line);
                deployment
            }
            rule_station::deployment::NextRun::Park { deployment, why } => {
                self.log.push(format!("parking: {why}"));
                self.parked = Some(why);
                deployment
            }
        };
        let mut d = d;
        d.run = self.first.run + self.stopped.len() as u64;
        let d: &'static Deployment = Box::leak(Box::new(d));
        self.d = d;
        for i in 0..self.cars.len() {
            if !self.progress.lost[i] {
                let outcome = self.flash(i, None);
                assert!(
                    matches!(outcome, rule_station::deployment::FlashOutcome::Accepted { .. }),
                    "{i}: {outcome:?}\n{}",
                    self.log.join("\n")
                );
            }
        }
        self.judge = Judge::new(d, self.opts.clone(), now).without(&self.progress.lost);
    }

    /// The team's whole word over every run, as symbols.
    fn whole_word(&self) -> Vec<rule_station::automata::Symbol> {
        let a = &self.first.mission.alphabet;
        self.stopped
            .iter()
            .chain(self.report.as_ref())
            .flat_map(|r| r.word.iter().map(|w| a.lookup(w).unwrap()))
            .collect()
    }

    /// Runs until the judge's verdict, or (the station dead) every car is
    /// done, within `limit_s` seconds of the bus's clock.
    fn run(&mut self, limit_s: u64) {
        let until = T0 + limit_s * 1_000_000;
        while self.now < until {
            self.pass();
            if self.report.is_some() {
                return;
            }
            let all_done = self.cars.iter().flatten().all(|c| c.node.status().phase == Phase::Done);
            if !self.station_alive() && all_done {
                return;
            }
        }
        panic!("no end within {limit_s} s:\n{}", self.log.join("\n"));
    }
}

fn configs(d: &Deployment) -> Vec<CarConfig> {
    (0..d.mission.robots.len()).map(|i| common::car_config(d, i)).collect()
}

#[test]
fn the_paper_s_team_runs_to_a_satisfied_verdict_with_no_network() {
    let d = deployment("rule_city");
    let cfgs = configs(&d);
    let mut w = World::new(&d, &cfgs, Faults::default(), 1);
    w.run(120);
    let r = w.report.as_ref().unwrap();
    assert_eq!(
        r.verdict,
        rule_station::deployment::Verdict::Satisfied,
        "{r:?}\n{}",
        w.log.join("\n")
    );
    assert_eq!(r.word.join(" "), "H1 L1 L2 H2 L3 L1");
    assert_eq!(r.dropped, 0);
}

#[test]
fn five_cars_satisfy_their_task_over_a_lossy_duplicating_bus() {
    let d = deployment("five_cars");
    let cfgs = configs(&d);
    for seed in 0..3 {
        let faults = Faults { loss: 0.3, dup: 0.2, ..Faults::default() };
        let mut w = World::new(&d, &cfgs, faults, seed);
        w.run(300);
        let r = w.report.as_ref().unwrap();
        assert_eq!(r.verdict, rule_station::deployment::Verdict::Satisfied, "seed {seed}: {r:?}");
        assert!(r.safety_violations.is_empty());
    }
}

#[test]
fn statuses_and_events_lost_on_the_way_are_said_again_and_the_word_is_the_run_s() {
    // The lossless runs' words, and then with a fifth of the cars' reports
    // lost: the station asks for the missing events again (each car keeps
    // its run's), so its word is the same and the verdict is right.
    for example in ["rule_city", "five_cars"] {
        let d = deployment(example);
        let cfgs = configs(&d);
        let mut w = World::new(&d, &cfgs, Faults::default(), 7);
        w.run(300);
        let clean = w.report.clone().unwrap();
        assert_eq!(clean.verdict, rule_station::deployment::Verdict::Satisfied, "{clean:?}");
        for seed in 0..3 {
            let faults = Faults { report_loss: 0.2, ..Faults::default() };
            let mut w = World::new(&d, &cfgs, faults, seed);
            w.run(300);
            let r = w.report.as_ref().unwrap();
            let log = w.log.join("\n");
            assert_eq!(
                r.verdict,
                rule_station::deployment::Verdict::Satisfied,
                "{example} seed {seed}: {r:?}\n{log}"
            );
            assert!(r.accepted && r.safety_violations.is_empty(), "{r:?}");
            assert_eq!(r.word, clean.word, "{example} seed {seed}\n{log}");
            assert!(!log.contains("never came"), "{log}");
        }
    }
}

#[test]
fn two_cars_whose_own_link_dropped_still_meet_through_the_station() {
    // The paper's cars lose their own link before their first meeting:
    // each sees the other's token go. The station still sees both and
    // says so (`Control::Present`), and passes their frames on: they
    // meet, and the run is satisfied with the paper's word.
    let d = deployment("rule_city");
    let cfgs = configs(&d);
    let faults = Faults { cut: Some((0, 1, 300_000)), ..Faults::default() };
    let mut w = World::new(&d, &cfgs, faults, 3);
    w.run(120);
    let r = w.report.as_ref().unwrap();
    let log = w.log.join("\n");
    assert_eq!(r.verdict, rule_station::deployment::Verdict::Satisfied, "{r:?}\n{log}");
    assert_eq!(r.word.join(" "), "H1 L1 L2 H2 L3 L1");
    for (me, peer) in [("C1", "C2"), ("C2", "C1")] {
        assert!(log.contains(&format!("{me} peer {peer} is gone")), "{log}");
        let vouched = format!("{me} peer {peer}: the station still reaches it");
        assert!(log.contains(&vouched), "{log}");
    }
}

#[test]
fn a_car_that_crashes_at_a_meeting_is_reflashed_there_and_the_run_is_satisfied() {
    let d = deployment("rule_city");
    let cfgs = configs(&d);
    let faults = Faults {
        crash: Some((0, std::rc::Rc::new(|st| st.phase == Phase::Meeting), 1_500_000)),
        ..Faults::default()
    };
    let mut w = World::new(&d, &cfgs, faults, 7);
    w.run(120);
    let r = w.report.as_ref().unwrap();
    let log = w.log.join("\n");
    assert_eq!(r.verdict, rule_station::deployment::Verdict::Satisfied, "{r:?}\n{log}");
    assert_eq!(r.reflashed, vec![d.mission.robots[0].name.clone()], "{log}");
    assert!(log.contains("already there"), "{log}");
}

#[test]
fn when_the_station_dies_the_cars_finish_on_the_lights_rule() {
    let d = deployment("rule_city");
    let cfgs = configs(&d);
    let faults = Faults { station_dies_at: Some(T0 + 1_000_000), ..Faults::default() };
    let mut w = World::new(&d, &cfgs, faults, 3);
    w.run(300);
    assert!(w.report.is_none());
    for c in w.cars.iter().flatten() {
        assert_eq!(c.node.status().phase, Phase::Done, "{}", w.log.join("\n"));
    }
}

#[test]
fn a_wait_and_leave_frame_is_believed_under_its_sender_s_own_key_only() {
    use shared_proto::auth::{CarKey, Context, car_signed};
    use shared_proto::sync::SyncMessage;
    let d = deployment("rule_city");
    let cfgs = configs(&d);
    let mut w = World::new(&d, &cfgs, Faults::default(), 5);
    // Run until car 0 runs its plan, then hand it frames of its peer C2
    // (robot 1) for H1: signed by C1 itself (a stolen car speaking for
    // another), by a stranger, by C2 for another run, by C2 for another
    // plan, and not a frame at all; then C2's own.
    while w.cars[0].as_ref().is_none_or(|c| c.run.is_none()) {
        w.pass();
    }
    let h1 = d.mission.alphabet.names().iter().position(|n| n == "H1").unwrap() as u16;
    let msg = |mission| SyncMessage {
        mission,
        request: h1,
        occurrence: 0,
        sender: 1,
        present: shared_proto::table::PeerSet(0b11),
        ready: shared_proto::table::PeerSet(0),
    };
    let bytes = |m: SyncMessage| m.encode(&mut [0u8; SyncMessage::MAX_LEN]).unwrap().to_vec();
    let run = d.run;
    let (c1, c2) = (common::identity(&d.mission, 0), common::identity(&d.mission, 1));
    let sync = |run| Context::Sync { run };
    let forged = [
        car_signed(&bytes(msg(d.plan)), &c1, sync(run)),
        car_signed(&bytes(msg(d.plan)), &CarKey::from_secret([8; 32]), sync(run)),
        car_signed(&bytes(msg(d.plan)), &c2, sync(run + 1)),
        car_signed(&bytes(msg(d.plan)), &c2, Context::Report),
        car_signed(&bytes(msg(d.plan ^ 1)), &c2, sync(run)),
        car_signed(b"not a sync message", &c2, sync(run)),
        bytes(msg(d.plan)),
    ];
    let car = w.cars[0].as_mut().unwrap();
    let before = car.node.dropped();
    for f in &forged {
        assert!(car.node.on_sync(w.now, f, car.plan.unwrap()).is_none(), "{f:?}");
    }
    assert_eq!(car.node.dropped(), before + forged.len() as u64);
    let genuine = car_signed(&bytes(msg(d.plan)), &c2, sync(run));
    assert_eq!(car.node.on_sync(w.now, &genuine, car.plan.unwrap()), Some(bytes(msg(d.plan))));
    w.run(120);
    assert_eq!(w.report.as_ref().unwrap().verdict, rule_station::deployment::Verdict::Satisfied);
}

#[test]
fn a_car_node_refuses_what_it_must_one_query_at_a_time() {
    use shared_proto::deploy::{Body, Envelope, FlashReply, Refusal};
    let d = deployment("rule_city");
    let cfg = common::car_config(&d, 0);
    let mut node = CarNode::new(&cfg, [5; 32], T0);
    // Every answer is signed by the robot; a refusal too.
    let refusal = |bytes: &[u8]| match Envelope::decode(
        shared_proto::auth::split(bytes).unwrap().0,
        d.mission_file,
    )
    .unwrap()
    .body
    {
        Body::FlashReply(FlashReply::Refused(r)) => r,
        other => panic!("not a refusal: {other:?}"),
    };
    // A hello answers with the boot key, signed by the robot; a flash for
    // another boot key, or while another process of the name is up, or of
    // another robot's table, is refused; nothing unsigned is taken.
    let hello = node.on_query(T0, &d.hello_request(), false, None);
    let boot = d.hello_answer(0, std::slice::from_ref(&hello)).unwrap();
    assert_eq!(boot, [5; 32]);
    // The same answer is no answer for robot 1, nor unsigned.
    assert!(matches!(
        d.hello_answer(1, std::slice::from_ref(&hello)),
        Err(rule_station::deployment::FlashOutcome::Unproven(1))
    ));
    let unsigned_hello = hello[..hello.len() - shared_proto::auth::SIG_LEN].to_vec();
    assert!(matches!(
        d.hello_answer(0, &[unsigned_hello, hello.clone()]),
        Ok(b) if b == [5; 32]
    ));
    // An impostor: a process of C1's name signing with a key of its own.
    // Alone it is unproven; beside the car it neither hides it nor counts
    // as a second process of the name. Two processes that both prove they
    // are C1 are two.
    let impostor_cfg =
        CarConfig { identity: shared_proto::auth::CarKey::from_secret([0x66; 32]), ..cfg.clone() };
    let impostor =
        CarNode::new(&impostor_cfg, [6; 32], T0).on_query(T0, &d.hello_request(), false, None);
    assert!(matches!(
        d.hello_answer(0, std::slice::from_ref(&impostor)),
        Err(rule_station::deployment::FlashOutcome::Unproven(1))
    ));
    assert!(matches!(
        d.hello_answer(0, &[impostor.clone(), hello.clone()]),
        Ok(b) if b == [5; 32]
    ));
    let twin = CarNode::new(&cfg, [8; 32], T0).on_query(T0, &d.hello_request(), false, None);
    assert!(matches!(
        d.hello_answer(0, &[hello.clone(), twin, impostor]),
        Err(rule_station::deployment::FlashOutcome::Duplicate(2))
    ));
    assert!(matches!(d.hello_answer(0, &[]), Err(rule_station::deployment::FlashOutcome::Timeout)));
    let foreign = d.flash_request(0, d.run, &[7; 32], None);
    assert_eq!(refusal(&node.on_query(T0, &foreign, false, None)), Refusal::NotThisProcess);
    let good = d.flash_request(0, d.run, &boot, None);
    assert_eq!(refusal(&node.on_query(T0, &good, true, None)), Refusal::DuplicateName);
    assert_eq!(
        refusal(&node.on_query(T0, &good, false, Some((9, 3)))),
        Refusal::Busy { plan: 9, step: 3 }
    );
    let mut unsigned = good.clone();
    unsigned[10] ^= 1;
    assert_eq!(refusal(&node.on_query(T0, &unsigned, false, None)), Refusal::Unauthenticated);
    assert_eq!(node.dropped(), 1);
    let wrong = d.flash_request(1, d.run, &boot, None);
    assert!(matches!(refusal(&node.on_query(T0, &wrong, false, None)), Refusal::WrongRobot { .. }));
    assert_eq!(node.status().phase, Phase::Unflashed);
    // The good flash arms it; a start of another plan, or an unsigned
    // one, does not run it; an abort of its plan disarms it.
    let reply = node.on_query(T0, &good, false, None);
    // Signed for this flash: as an answer to another flash it is unproven.
    assert!(matches!(
        d.flash_answer(0, &boot, &wrong, std::slice::from_ref(&reply), Duration::ZERO),
        rule_station::deployment::FlashOutcome::Unproven(1)
    ));
    assert!(matches!(
        d.flash_answer(0, &boot, &good, &[reply], Duration::ZERO),
        rule_station::deployment::FlashOutcome::Accepted { .. }
    ));
    assert_eq!(node.status().phase, Phase::Armed);
    // The same flash asked again (its answer was lost on a link that
    // dropped) is taken again: the station may ask up to three times.
    let again = node.on_query(T0, &good, false, None);
    assert!(matches!(
        d.flash_answer(0, &boot, &good, &[again], Duration::ZERO),
        rule_station::deployment::FlashOutcome::Accepted { .. }
    ));
    assert_eq!(node.status().phase, Phase::Armed);
    let mut j = Judge::new(&d, MonitorOptions::default(), T0);
    // The judge's own start (and lights) for this plan, and its abort.
    let cfg1 = common::car_config(&d, 1);
    let mut peer = CarNode::new(&cfg1, [9; 32], T0);
    let hello = peer.on_query(T0, &d.hello_request(), false, None);
    let peer_boot = d.hello_answer(1, &[hello]).unwrap();
    peer.on_query(T0, &d.flash_request(1, d.run, &peer_boot, None), false, None);
    for (i, n) in [&mut node, &mut peer].into_iter().enumerate() {
        while let Some(o) = n.poll_output() {
            if let NodeOutput::Status(b) = o {
                j.handle(T0, Input::Status { robot: i, bytes: &b });
            }
        }
    }
    j.tick(T0 + 1);
    let start = std::iter::from_fn(|| j.poll_output())
        .find_map(|o| if let Output::Control(b) = o { Some(b) } else { None })
        .expect("the judge starts the armed team");
    let mut forged = start.clone();
    let n = forged.len();
    forged[n - 1] ^= 1;
    node.on_control(T0 + 2, &forged);
    assert!(matches!(node.poll_idle(T0 + 2), Idle::Waiting));
    node.on_control(T0 + 3, &start);
    assert!(matches!(node.poll_idle(T0 + 3), Idle::Run(_)));
    // Replayed, the same start is stale.
    let before = node.dropped();
    node.on_control(T0 + 4, &start);
    assert_eq!(node.dropped(), before + 1);
}

/// A car whose brain is a board answers nothing to a flash it accepts
/// until its driver says what the board did with the table (the node does
/// no IO; the board's link is the driver's): the board's refusal or its
/// silence is the car's refusal, and only a table the board took arms it.
#[test]
fn a_board_car_s_flash_is_answered_from_what_its_board_said() {
    use shared_proto::deploy::{Body, Envelope, FlashReply, Refusal};
    use shared_proto::link::FlashError;
    use sim_hal::node::Answer;
    use sim_hal::qemu::{FlashStats, QemuError};
    let d = deployment("rule_city");
    let cfg = common::car_config(&d, 0);
    let mut node = CarNode::new(&cfg, [5; 32], T0);
    let reply_of = |bytes: &[u8]| match Envelope::decode(
        shared_proto::auth::split(bytes).unwrap().0,
        d.mission_file,
    )
    .unwrap()
    .body
    {
        Body::FlashReply(r) => r,
        other => panic!("not a flash reply: {other:?}"),
    };
    // A hello is answered at once, board or not.
    let Answer::Reply(hello) = node.answer(T0, &d.hello_request(), false, None, true) else {
        panic!("a hello waits for nothing");
    };
    let boot = d.hello_answer(0, &[hello]).unwrap();
    let good = d.flash_request(0, d.run, &boot, None);
    let to_board = |node: &mut CarNode<'_>| match node.answer(T0, &good, false, None, true) {
        Answer::ToBoard(f) => {
            assert_eq!((f.robot(), f.mission()), (0, d.mission_file));
            assert_eq!(f.table(), &d.tables[0][..]);
            f
        }
        Answer::Reply(r) => panic!("answered before its board took the table: {:?}", reply_of(&r)),
    };
    // The board refuses it (provisioned for another mission file): so
    // does the car, and it stays unflashed.
    let f = to_board(&mut node);
    let refused = Err(QemuError::Flash(FlashError::ForeignMission { mine: 1, sent: 2 }));
    let r = reply_of(&node.board_took(T0, *f, refused));
    assert!(matches!(r, FlashReply::Refused(Refusal::Board(FlashError::ForeignMission { .. }))));
    assert_eq!(node.status().phase, Phase::Unflashed);
    // The board does not answer: a storage refusal.
    let f = to_board(&mut node);
    let silent = Err(QemuError::Link("no answer".into()));
    let r = reply_of(&node.board_took(T0, *f, silent));
    assert_eq!(r, FlashReply::Refused(Refusal::Board(FlashError::Storage)));
    assert_eq!(node.status().phase, Phase::Unflashed);
    // It takes it: the car accepts, signed for this flash, and is armed.
    let f = to_board(&mut node);
    let took = Ok(FlashStats { frames: 6, bytes: 300, wall_us: 1_000 });
    let reply = node.board_took(T0, *f, took);
    assert!(matches!(reply_of(&reply), FlashReply::Accepted { .. }));
    assert!(matches!(
        d.flash_answer(0, &boot, &good, &[reply], Duration::ZERO),
        rule_station::deployment::FlashOutcome::Accepted { .. }
    ));
    assert_eq!(node.status().phase, Phase::Armed);
    // A refused flash never goes to the board.
    let wrong = d.flash_request(1, d.run, &boot, None);
    assert!(matches!(node.answer(T0, &wrong, false, None, true), Answer::Reply(_)));
}

#[test]
fn a_car_whose_plan_is_done_lingers_until_the_station_holds_its_events_within_a_bound() {
    use sim_hal::node::{CarExit, LINGER_MAX};
    let d = deployment("rule_city");
    let cfgs = configs(&d);
    let (nodes, _) = armed(&d, &cfgs);
    let node = &nodes[0];
    assert!(!node.all_heard(), "the station has said nothing yet");
    let us = |w: Duration| u64::try_from(w.as_micros()).unwrap();
    let (linger, most) = (us(cfgs[0].linger), us(LINGER_MAX));
    assert!(linger < most);
    // Nothing heard from the station: a car that did its plan stays up to
    // the bound; one whose plan was aborted only its linger.
    assert!(node.lingers(T0 + most - 1, T0, CarExit::Done));
    assert!(!node.lingers(T0 + most, T0, CarExit::Done));
    assert!(node.lingers(T0 + linger - 1, T0, CarExit::Aborted));
    assert!(!node.lingers(T0 + linger, T0, CarExit::Aborted));
}

/// One car node per robot, each flashed with its table, and a judge that
/// heard them armed.
fn armed<'d>(d: &'d Deployment, cfgs: &'d [CarConfig]) -> (Vec<CarNode<'d>>, Judge<'d>) {
    let mut nodes: Vec<CarNode<'_>> =
        cfgs.iter().enumerate().map(|(i, c)| CarNode::new(c, [i as u8 + 1; 32], T0)).collect();
    let mut j = Judge::new(d, MonitorOptions::default(), T0);
    for (i, n) in nodes.iter_mut().enumerate() {
        let hello = n.on_query(T0, &d.hello_request(), false, None);
        let boot = d.hello_answer(i, &[hello]).unwrap();
        n.on_query(T0, &d.flash_request(i, d.run, &boot, None), false, None);
        while let Some(o) = n.poll_output() {
            if let NodeOutput::Status(b) = o {
                j.handle(T0, Input::Status { robot: i, bytes: &b });
            }
        }
    }
    (nodes, j)
}

#[test]
fn a_flood_of_well_formed_controls_costs_a_car_at_most_its_budget_of_checks_a_window() {
    use shared_proto::deploy::{Body, Control, Envelope, Stamp};
    use sim_hal::node::{BUDGET_WINDOW_US, STATION_CHECKS};
    let d = deployment("rule_city");
    let cfgs = configs(&d);
    let (mut nodes, mut j) = armed(&d, &cfgs);
    j.tick(T0 + 1);
    let outs: Vec<Output> = std::iter::from_fn(|| j.poll_output()).collect();
    let start = outs
        .iter()
        .find_map(|o| if let Output::Control(b) = o { Some(b.clone()) } else { None })
        .expect("the judge starts the armed team");
    let light = outs
        .iter()
        .find_map(|o| if let Output::Light { bytes, .. } = o { Some(bytes.clone()) } else { None })
        .expect("the judge lights the city");
    // Controls that pass every cheap check (this mission, this run, ever
    // later stamps) but are signed with another key: each costs a check.
    let rogue = shared_proto::auth::StationKey::from_secret([0x42; 32]);
    let forged = |seq: u64| {
        let c = Control::Abort { plan: d.plan };
        let env =
            Envelope { mission: d.mission_file, body: Body::Control(Stamp { run: d.run, seq }, c) };
        shared_proto::auth::signed(&env.to_vec(), &rogue)
    };
    let t = T0 + 10 * BUDGET_WINDOW_US;
    let car = &mut nodes[0];
    let before = car.dropped();
    for k in 0..u64::from(STATION_CHECKS) {
        car.on_control(t, &forged(1_000_000 + k));
    }
    assert_eq!(car.dropped(), before + u64::from(STATION_CHECKS));
    // The window's checks are spent: the genuine start is dropped too
    // (unchecked), and the station says it again.
    car.on_control(t + 1, &start);
    assert!(matches!(car.poll_idle(t + 1), Idle::Waiting));
    assert_eq!(car.dropped(), before + u64::from(STATION_CHECKS) + 1);
    // The lights have a budget of their own: a light is still taken.
    car.on_light(t + 2, &light);
    assert_eq!(car.dropped(), before + u64::from(STATION_CHECKS) + 1, "the light was dropped");
    // The next window, the start said again is taken.
    car.on_control(t + BUDGET_WINDOW_US, &start);
    assert!(matches!(car.poll_idle(t + BUDGET_WINDOW_US), Idle::Run(_)));
}

#[test]
fn a_car_whose_pass_comes_after_its_fence_stops_its_plan_and_is_flashed_again_where_it_was() {
    // The deployment model check's counterexample: a car frozen past its
    // lease must not go on when it thaws (the station may have given its
    // plan to another process of its name).
    let d = deployment("rule_city");
    let cfgs = configs(&d);
    let mut w = World::new(&d, &cfgs, Faults::default(), 11);
    while w.cars[0].as_ref().is_none_or(|c| c.node.status().phase != Phase::Meeting) {
        w.pass();
    }
    let fence = u64::try_from(cfgs[0].fence.as_micros()).unwrap();
    w.now += fence + 1;
    let now = w.now;
    let car = w.cars[0].as_mut().unwrap();
    let exit = car.run.as_mut().unwrap().tick(&mut car.node, now);
    assert_eq!(exit, Some(sim_hal::node::CarExit::Fenced));
    assert_eq!(car.node.status().phase, Phase::Fenced);
    car.run = None;
    car.node.stand_by(now);
    // The bus's clock jumped for the whole team (a machine suspended):
    // C2 fences at its next pass too. The station hears each (its status
    // stays tagged), asks, and flashes the same processes again where they
    // were; the run is satisfied.
    w.run(120);
    let r = w.report.as_ref().unwrap();
    let log = w.log.join("\n");
    assert_eq!(r.verdict, rule_station::deployment::Verdict::Satisfied, "{r:?}\n{log}");
    let mut reflashed = r.reflashed.clone();
    reflashed.sort();
    assert_eq!(reflashed, ["C1", "C2"], "{log}");
    assert!(log.contains("stopped its plan") && log.contains("already there"), "{log}");
}

#[test]
fn a_start_heard_longer_ago_than_the_fence_is_dropped_and_a_fresh_one_is_taken() {
    // The model check's second counterexample: a car frozen between
    // hearing the start and acting on it may have missed the run's abort.
    let d = deployment("rule_city");
    let cfgs = configs(&d);
    let (mut nodes, mut j) = armed(&d, &cfgs);
    // The starts among the controls (the station also says who is on the
    // network).
    let public = d.station.public();
    let is_start = |b: &[u8]| {
        let inner = shared_proto::auth::open_signed(b, &public).unwrap();
        let env = shared_proto::deploy::Envelope::decode(inner, d.mission_file).unwrap();
        matches!(
            env.body,
            shared_proto::deploy::Body::Control(_, shared_proto::deploy::Control::Start { .. })
        )
    };
    let starts = |j: &mut Judge<'_>, at: u64| -> Vec<Vec<u8>> {
        j.tick(at);
        std::iter::from_fn(|| j.poll_output())
            .filter_map(|o| if let Output::Control(b) = o { Some(b) } else { None })
            .filter(|b| is_start(b))
            .collect()
    };
    let first = starts(&mut j, T0 + 1);
    assert_eq!(first.len(), 1, "the judge starts the armed team");
    let fence = u64::try_from(cfgs[0].fence.as_micros()).unwrap();
    nodes[0].on_control(T0 + 2, &first[0]);
    assert!(matches!(nodes[0].poll_idle(T0 + 2 + fence), Idle::Waiting));
    let line = std::iter::from_fn(|| nodes[0].poll_output())
        .find_map(|o| if let NodeOutput::Log(_, l) = o { Some(l) } else { None });
    assert!(line.is_some_and(|l| l.contains("dropped a start heard")));
    // The judge repeats the start until every car has started.
    let again = starts(&mut j, T0 + 2 + fence);
    assert_eq!(again.len(), 1);
    nodes[0].on_control(T0 + 3 + fence, &again[0]);
    assert!(matches!(nodes[0].poll_idle(T0 + 3 + fence), Idle::Run(_)));
}

/// Car `robot` of `d` crashes for good once it has left the meeting of its
/// first shared service (before its next service).
fn lost_after_first_meeting(d: &Deployment, robot: usize) -> (usize, When, u64) {
    let k = d.steps[robot]
        .iter()
        .position(|s| matches!(s.action, shared_proto::table::Action::WaitAndLeave { .. }))
        .unwrap() as u16;
    (robot, std::rc::Rc::new(move |st| st.step > k + 1 && st.phase == Phase::Moving), u64::MAX)
}

#[test]
fn a_lost_lifter_s_part_goes_to_another_lifter_and_the_task_is_done() {
    // examples/cover: C5 serves L5 and is one of the three lifters of H3.
    // Lost for good on its way to L5, its part goes to the others: C4
    // serves L4 instead, and three lifters without C5 serve H3.
    a_lost_lifter_s_part_goes_to_another_lifter(&deployment("cover"));
}

#[test]
fn a_lost_lifter_s_part_goes_to_another_lifter_when_the_task_is_a_formula() {
    // The same, from examples/cover/task.ltl: the judge, the replan of
    // what is left (progression, then the words without C5's requests)
    // and the new tables, from a formula.
    let d = deployment_of("cover", "task.ltl");
    assert!(d.task.uses_logic());
    a_lost_lifter_s_part_goes_to_another_lifter(&d);
}

fn a_lost_lifter_s_part_goes_to_another_lifter(d: &Deployment) {
    let c5 = d.mission.robot("C5").unwrap();
    let plan: Vec<&str> = d.steps[c5]
        .iter()
        .filter_map(|s| match s.action {
            shared_proto::table::Action::None => None,
            shared_proto::table::Action::Serve { request }
            | shared_proto::table::Action::WaitAndLeave { request, .. } => Some(
                d.mission
                    .alphabet
                    .name(rule_station::automata::Symbol::new(usize::from(request)).unwrap()),
            ),
        })
        .collect();
    assert_eq!(plan.len(), 3, "the scenario needs C5 to serve H1, L5 and H3: {plan:?}");
    let cfgs = configs(d);
    let faults = Faults {
        crash: Some(lost_after_first_meeting(d, c5)),
        grace: Some(Duration::from_secs(2)),
        ..Faults::default()
    };
    let mut w = World::new(d, &cfgs, faults, 3);
    w.run(300);
    let log = w.log.join("\n");
    if std::env::var_os("SHOW_LOG").is_some() {
        println!("{log}");
    }
    let r = w.report.as_ref().unwrap();
    assert_eq!(r.verdict, rule_station::deployment::Verdict::Satisfied, "{r:?}\n{log}");
    assert!(r.safety_violations.is_empty(), "{log}");
    assert!(log.contains("C5 lost for good"), "{log}");
    assert_eq!(w.stopped.len(), 1, "one replan");
    assert!(w.parked.is_none());
    let word = w.whole_word();
    let a = &d.mission.alphabet;
    assert!(
        rule_station::deployment::verdict::TaskTrack::accepts(&d.task, &word),
        "the whole word {} is not in the task",
        a.format_word(&word)
    );
    let names: Vec<&str> = word.iter().map(|&s| a.name(s)).collect();
    assert!(names.contains(&"L4") && !names.contains(&"L5"), "{names:?}");
    let h3 = names.iter().find(|n| n.starts_with("H3@")).expect("H3 served");
    assert!(!h3.contains("C5"), "{h3}");
    // Every shared service was served by exactly its team, and only after
    // it: the judge found none unsafe; the replanned tables' meetings
    // number their occurrences after the served ones.
    assert_eq!(w.progress.lost, [false, false, false, false, true]);
}

#[test]
fn with_a_fixed_owner_lost_the_station_names_what_cannot_be_done_and_parks_the_others() {
    // examples/five_cars: C5 owns H3 (with C1 and C4). Lost for good after
    // H1, the task can no longer be finished: the station says so, naming
    // H3 and its owners, and parks the four others.
    let d = deployment("five_cars");
    let c5 = d.mission.robot("C5").unwrap();
    let cfgs = configs(&d);
    let faults = Faults {
        crash: Some(lost_after_first_meeting(&d, c5)),
        grace: Some(Duration::from_secs(2)),
        ..Faults::default()
    };
    let mut w = World::new(&d, &cfgs, faults, 5);
    w.run(300);
    let log = w.log.join("\n");
    let why = w.parked.clone().unwrap_or_else(|| panic!("not parked:\n{log}"));
    assert_eq!(
        why,
        "with C5 lost, what is left of the task can no longer be done: it needs H3 (served by C1, C4, C5)"
    );
    // The parking run ends with every survivor in a parking lot.
    let r = w.report.as_ref().unwrap();
    assert_eq!(r.verdict, rule_station::deployment::Verdict::Satisfied, "{r:?}\n{log}");
    for (i, car) in w.cars.iter().enumerate() {
        let Some(car) = car else { continue };
        let v = d.mission.city.vertices().nth(usize::from(car.node.status().vertex)).unwrap();
        assert_eq!(
            d.mission.city.kind(v),
            rule_station::mission::VertexKind::Lot,
            "{} ends at {}",
            d.mission.robots[i].name,
            d.mission.city.name(v)
        );
    }
    assert_eq!(w.stopped[0].word.first().map(String::as_str), Some("H1"));
}

#[test]
fn only_a_replan_request_the_station_signed_for_this_run_is_taken() {
    // A request signed with another key changes nothing; the station's own
    // drops C5 before H1 (which needs all five lifters), so nothing can be
    // done, and the others park.
    let d = deployment("cover");
    let cfgs = configs(&d);
    let c5 = shared_proto::table::PeerSet::default().with(4);
    let forged = {
        let other = Deployment::new(
            d.mission.clone(),
            &Task { source: d.task_source.clone(), ast: d.task.clone() },
            d.tables.clone(),
            Path::new("."),
            common::credentials(&d.mission, [9; 32]),
        )
        .unwrap();
        other.replan_request(d.run, T0 + 1, d.plan, c5)
    };
    let mut w = World::new(&d, &cfgs, Faults::default(), 11);
    for _ in 0..50 {
        w.pass();
    }
    let before = w.judge.dropped();
    w.judge.handle(w.now, Input::Replan { bytes: &forged });
    assert_eq!(w.judge.dropped(), before + 1, "a forged request is dropped");
    // A request for another plan, or replayed, is dropped too.
    let stale = d.replan_request(d.run, w.now, d.plan ^ 1, c5);
    w.judge.handle(w.now, Input::Replan { bytes: &stale });
    assert_eq!(w.judge.dropped(), before + 2);
    // The station's own request is taken, once: the same frame again is
    // a replay.
    let ok = d.replan_request(d.run, w.now, d.plan, c5);
    w.judge.handle(w.now, Input::Replan { bytes: &ok });
    let taken = w.judge.dropped();
    w.judge.handle(w.now, Input::Replan { bytes: &ok });
    assert_eq!(w.judge.dropped(), taken + 1, "a replayed request is dropped");
    w.run(300);
    let log = w.log.join("\n");
    assert!(log.contains("the operator dropped C5"), "{log}");
    let why = w.parked.clone().unwrap_or_else(|| panic!("not parked:\n{log}"));
    assert!(
        why.contains("it needs H1 (served by 5 of C1, C2, C3, C4, C5 that can `lift`)"),
        "{why}"
    );
}

#[test]
fn a_shared_service_under_way_with_the_lost_car_is_not_counted_and_is_served_again() {
    // examples/cover: C5 crashes for good in the middle of H3 with C1 and
    // C2 (every owner there, the service begun). The occurrence is not
    // done: the replan gives H3 to three other lifters, who serve it.
    let d = deployment("cover");
    let c5 = d.mission.robot("C5").unwrap();
    let h3 = d.steps[c5]
        .iter()
        .rposition(|s| matches!(s.action, shared_proto::table::Action::WaitAndLeave { .. }))
        .unwrap() as u16;
    let cfgs = configs(&d);
    let when: When = std::rc::Rc::new(move |st| {
        st.step == h3 && st.phase == Phase::Meeting && st.waiting_on.0 == 0
    });
    let faults = Faults {
        crash: Some((c5, when, u64::MAX)),
        grace: Some(Duration::from_secs(2)),
        ..Faults::default()
    };
    let mut w = World::new(&d, &cfgs, faults, 21);
    w.run(300);
    let log = w.log.join("\n");
    let r = w.report.as_ref().unwrap();
    assert_eq!(r.verdict, rule_station::deployment::Verdict::Satisfied, "{r:?}\n{log}");
    let a = &d.mission.alphabet;
    assert!(
        log.contains("C5 meeting for H3@C1+C2+C5 (occurrence 1): every owner is here, serving"),
        "C5 crashed before the service began:\n{log}"
    );
    let stopped: Vec<&str> = w.stopped[0].word.iter().map(String::as_str).collect();
    assert!(!stopped.iter().any(|s| s.starts_with("H3")), "counted as done: {stopped:?}\n{log}");
    let word = w.whole_word();
    let h3s: Vec<&str> = word.iter().map(|&s| a.name(s)).filter(|n| n.starts_with("H3")).collect();
    assert_eq!(h3s.len(), 1, "{h3s:?}");
    assert!(!h3s[0].contains("C5"), "{h3s:?}");
    assert!(rule_station::deployment::verdict::TaskTrack::accepts(&d.task, &word), "{log}");
}
