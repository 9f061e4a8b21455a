//! The judge, one state at a time: a team's events made from its
//! tables by a small scheduler of their own (meetings start when every
//! owner is there), signed as the cars sign them, fed at the times they
//! happen; faults inserted where a scenario puts them.

use std::path::Path;
use std::time::Duration;

use shared_proto::auth::{self, CarKey, Context};
use shared_proto::deploy::{Body, CarStatus, Control, Envelope, Event, EventKind, Phase};
use shared_proto::table::Action;

use super::{Input, Judge, MonitorReport, Output};
use crate::deployment::{Deployment, FlashOutcome, MonitorOptions, Verdict};
use crate::keys::Credentials;
use crate::mission::Mission;
use crate::task::Task;

const T0: u64 = 1_800_000_000_000_000;
const RUN: u64 = 0x5eed;

fn deployment() -> Deployment {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/rule_city");
    let mission = Mission::load(&dir.join("mission.toml")).expect("mission");
    let task_path = dir.join("task.re");
    let src = Task::read(&task_path).expect("task");
    let task = Task::for_mission(&task_path, src, &mission).expect("task parses");
    let s = crate::synthesis::synthesize(&mission, &task, &Default::default()).expect("plans");
    let tables = s.robots.iter().map(|p| p.table.clone()).collect();
    let (creds, _) = Credentials::from_seed(&mission, 7);
    let mut d = Deployment::new(mission, &task, tables, &dir, creds).expect("deployment");
    d.run = RUN;
    d
}

fn opts() -> MonitorOptions {
    MonitorOptions { wait: Duration::from_secs(5), ..MonitorOptions::default() }
}

/// A car process: its robot, boot id and the number of its next event.
#[derive(Clone, Copy)]
struct Car {
    robot: u8,
    boot: u64,
    seq: u32,
}

/// The robots' identity keys of [`deployment`].
fn identity(d: &Deployment, robot: u8) -> CarKey {
    let keys = Credentials::from_seed(&d.mission, 7).1;
    keys.get(usize::from(robot)).cloned().unwrap_or_else(|| CarKey::from_secret([robot; 32]))
}

fn tagged(d: &Deployment, car: Car, body: Body<'_>) -> Vec<u8> {
    let plain = Envelope { mission: d.mission_file, body }.to_vec();
    auth::car_signed(&plain, &identity(d, car.robot), Context::Report)
}

fn status(d: &Deployment, car: Car, phase: Phase) -> Vec<u8> {
    let st = CarStatus {
        robot: car.robot,
        run: d.run,
        boot: car.boot,
        plan: d.plan,
        phase,
        step: 0,
        steps: d.steps[usize::from(car.robot)].len() as u16,
        vertex: 0,
        waiting_on: Default::default(),
        next_event: car.seq,
        cut_off: Default::default(),
    };
    tagged(d, car, Body::Status(st))
}

fn event(d: &Deployment, car: &mut Car, at_us: u64, kind: EventKind) -> Vec<u8> {
    let ev = Event { robot: car.robot, run: d.run, boot: car.boot, seq: car.seq, at_us, kind };
    car.seq += 1;
    tagged(d, *car, Body::Event(ev))
}

/// What the judge said, up to now.
fn drain(j: &mut Judge<'_>) -> Vec<Output> {
    std::iter::from_fn(|| j.poll_output()).collect()
}

fn report(outs: &[Output]) -> Option<&MonitorReport> {
    outs.iter().find_map(|o| match o {
        Output::End(r) => Some(r),
        _ => None,
    })
}

/// The team's events from its tables: each car drives a step in 1 s,
/// serves in 0.5 s, and a meeting's service starts when its last owner
/// arrives. Sorted by time.
fn schedule(d: &Deployment, start: u64) -> Vec<(usize, u64, EventKind)> {
    crate::deployment::verdict::tests::schedule(&d.steps, start)
}

/// A judge with every car armed and the run started at `T0`.
fn started<'d>(d: &'d Deployment, cars: &[Car]) -> Judge<'d> {
    let mut j = Judge::new(d, opts(), T0 - 1_000_000);
    for (i, c) in cars.iter().enumerate() {
        j.handle(T0 - 500_000, Input::Alive { robot: i, present: true });
        j.handle(T0 - 500_000, Input::Status { robot: i, bytes: &status(d, *c, Phase::Armed) });
    }
    j.tick(T0);
    let outs = drain(&mut j);
    assert!(outs.iter().any(|o| matches!(o, Output::Log(l) if l.contains("armed"))), "{outs:?}");
    j
}

/// Feeds `events` up to the first arrival of an owner at a meeting;
/// that car's token goes (LOST) and comes back, and the hello finds the
/// same process (`is back`). The arrival's index, the car and its time.
fn frozen_at_a_meeting_and_back(
    d: &Deployment,
    j: &mut Judge<'_>,
    cars: &mut [Car],
    events: &[(usize, u64, EventKind)],
) -> (usize, usize, u64) {
    let arrive = events
        .iter()
        .position(|&(i, _, e)| {
            matches!(e, EventKind::Reached { step, .. }
                if matches!(d.steps[i][usize::from(step)].action, Action::WaitAndLeave { .. }))
        })
        .expect("a meeting");
    let (frozen, at, _) = events[arrive];
    let mut outs = feed(d, j, cars, &events[..=arrive]);
    j.handle(at + 1, Input::Alive { robot: frozen, present: false });
    outs.extend(drain(j));
    assert!(outs.iter().any(|o| matches!(o, Output::Log(l) if l.contains("LOST"))));
    j.handle(at + 2, Input::Alive { robot: frozen, present: true });
    assert_eq!(drain(j), vec![Output::Hello(frozen)]);
    j.handle(at + 3, Input::Hello { robot: frozen, boot: Some(cars[frozen].boot) });
    let back = drain(j);
    assert!(matches!(&back[..], [Output::Log(l)] if l.contains("is back")), "{back:?}");
    (arrive, frozen, at)
}

fn team(d: &Deployment) -> Vec<Car> {
    (0..d.steps.len()).map(|i| Car { robot: i as u8, boot: 100 + i as u64, seq: 0 }).collect()
}

/// Feeds the scheduled events (skipping those `skip` says) and ticks
/// to past the hold-back; the outputs.
fn feed(
    d: &Deployment,
    j: &mut Judge<'_>,
    cars: &mut [Car],
    events: &[(usize, u64, EventKind)],
) -> Vec<Output> {
    let mut outs = Vec::new();
    for &(i, at, kind) in events {
        let bytes = event(d, &mut cars[i], at, kind);
        j.handle(at, Input::Event { robot: i, bytes: &bytes });
        j.tick(at);
        outs.extend(drain(j));
        if j.is_done() {
            return outs;
        }
    }
    let last = events.last().map_or(T0, |e| e.1);
    j.tick(last + 1_000_000);
    outs.extend(drain(j));
    outs
}

#[test]
fn the_start_and_the_lights_are_signed_and_stamped_later_each_time() {
    let d = deployment();
    let mut j = started(&d, &team(&d));
    j.tick(T0 + 1);
    j.tick(T0 + 2_000_000);
    let outs = drain(&mut j);
    let public = d.station.public();
    let mut last = 0;
    let (mut starts, mut presents) = (0, 0);
    for o in &outs {
        let bytes = match o {
            Output::Control(b) | Output::Light { bytes: b, .. } => b,
            _ => continue,
        };
        let inner = auth::open_signed(bytes, &public).expect("signed by the station");
        let stamp = match Envelope::decode(inner, d.mission_file).expect("decodes").body {
            Body::Control(s, Control::Start { plan, .. }) => {
                assert_eq!(plan, d.plan);
                starts += 1;
                s
            }
            Body::Light(s, _) => s,
            Body::Control(s, Control::Present { plan, alive }) => {
                assert_eq!((plan, alive.0), (d.plan, 0b11), "both cars are on the network");
                presents += 1;
                s
            }
            other => panic!("unexpected {other:?}"),
        };
        assert_eq!(stamp.run, RUN);
        assert!(stamp.seq > last, "stamps grow");
        last = stamp.seq;
    }
    assert!(starts >= 1, "the start is repeated until the cars start");
    assert!(presents >= 1, "who is on the network, said again each second");
    assert!(outs.iter().any(|o| matches!(o, Output::Light { .. })));
}

/// A judge woken only when it asks ([`Judge::poll_at`]) or when an
/// event comes judges the run as one ticked all the time: satisfied,
/// with every light change and start said; and ticked halfway to
/// when it asked, it says nothing.
#[test]
fn a_judge_woken_only_when_it_asks_judges_the_run_alike_and_is_quiet_before() {
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let events = schedule(&d, T0);
    let (mut now, mut k, mut wakes) = (T0, 0, 0);
    let mut outs = Vec::new();
    while !j.is_done() {
        let due = j.poll_at(now).expect("it runs");
        assert!(due >= now, "{due} before {now}");
        if due >= now + 2 {
            let mut early = j.clone();
            early.tick(now + (due - now) / 2);
            let said = drain(&mut early);
            assert!(said.is_empty(), "at {}: {said:?}", now + (due - now) / 2);
        }
        match events.get(k) {
            Some(&(i, at, kind)) if at <= due => {
                now = now.max(at);
                let bytes = event(&d, &mut cars[i], at, kind);
                j.handle(now, Input::Event { robot: i, bytes: &bytes });
                k += 1;
            }
            _ => {
                now = due;
                wakes += 1;
            }
        }
        j.tick(now);
        outs.extend(drain(&mut j));
        assert!(wakes < 100_000, "woken {wakes} times");
    }
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
    // The lights changed as the time went: each intersection said
    // both colours, through wake-ups the judge asked for.
    let lights = outs.iter().filter(|o| matches!(o, Output::Light { .. })).count();
    assert!(lights > 20, "{lights} light frames in {wakes} wake-ups");
    assert!(wakes > 10, "{wakes}");
}

#[test]
fn a_clean_run_is_satisfied_with_the_task_s_word() {
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let outs = feed(&d, &mut j, &mut cars, &schedule(&d, T0));
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
    assert!(r.accepted && !r.word.is_empty() && r.safety_violations.is_empty());
    assert_eq!(r.dropped, 0);
}

#[test]
fn events_naming_what_the_mission_does_not_hold_are_dropped_and_the_run_goes_on() {
    // A car that signs what it likes (broken, or stolen): its events
    // name a vertex past the city, a request past the mission, a step
    // past its table. The station must not index with them (a vertex
    // was taken as it came and named later, which panicked): each is
    // counted, the first said, and the run is judged on the rest.
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let steps = d.steps[0].len() as u16;
    let vertices = d.mission.city.len() as u16;
    let requests = d.mission.alphabet.len() as u16;
    let mut events = schedule(&d, T0);
    let first = events.iter().position(|e| e.0 == 0 && e.1 > T0).unwrap();
    let at = events[first].1;
    // Said in this order (each goes in before the last).
    for kind in [
        EventKind::GaveUp { step: steps + 1 },
        EventKind::Started { step: u16::MAX },
        EventKind::Reached { step: 0, vertex: vertices },
        EventKind::Reached { step: steps, vertex: 0 },
        EventKind::ServiceStart { request: requests, occurrence: None },
        EventKind::ServiceStart { request: u16::MAX, occurrence: Some(u16::MAX) },
        EventKind::ServiceEnd { request: requests },
        EventKind::StepTimeout { step: 0, vertex: u16::MAX },
    ] {
        events.insert(first, (0, at, kind));
    }
    let outs = feed(&d, &mut j, &mut cars, &events);
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
    assert_eq!(r.dropped, 8, "{r:?}");
    let said: Vec<&String> = outs
        .iter()
        .filter_map(|o| match o {
            Output::Log(l) if l.contains("does not hold") => Some(l),
            _ => None,
        })
        .collect();
    assert_eq!(said.len(), 1, "{said:?}");
    assert!(said[0].contains(d.name(0)), "{said:?}");
    assert!(resends(&d, &outs).is_empty(), "their numbers were taken: nothing is missing");
}

/// The controls the judge said, each checked signed by the station.
fn controls(d: &Deployment, outs: &[Output]) -> Vec<Control> {
    let public = d.station.public();
    outs.iter()
        .filter_map(|o| match o {
            Output::Control(b) => {
                let inner = auth::open_signed(b, &public).expect("signed by the station");
                match Envelope::decode(inner, d.mission_file).expect("decodes").body {
                    Body::Control(_, c) => Some(c),
                    _ => None,
                }
            }
            _ => None,
        })
        .collect()
}

/// The resends the judge asked for: (robot, first number).
fn resends(d: &Deployment, outs: &[Output]) -> Vec<(u8, u32)> {
    controls(d, outs)
        .into_iter()
        .filter_map(|c| match c {
            Control::Resend { plan, robot, from } => {
                assert_eq!(plan, d.plan);
                Some((robot, from))
            }
            _ => None,
        })
        .collect()
}

/// The team's scheduled events as its cars say them: robot, time,
/// number and bytes.
fn said(d: &Deployment) -> Vec<(usize, u64, u32, Vec<u8>)> {
    let mut cars = team(d);
    schedule(d, T0)
        .into_iter()
        .map(|(i, at, kind)| {
            let seq = cars[i].seq;
            (i, at, seq, event(d, &mut cars[i], at, kind))
        })
        .collect()
}

/// Feeds `said` but the events `lost` marks; a car asked to say its
/// events again says those it said so far from the number asked (as
/// [`sim_hal::node::CarNode`] does) when `answer`. The outputs and
/// the resends asked.
fn lossy_run(
    d: &Deployment,
    said: &[(usize, u64, u32, Vec<u8>)],
    lost: impl Fn(usize, u32) -> bool,
    answer: bool,
) -> (Vec<Output>, Vec<(u8, u32)>) {
    let mut j = started(d, &team(d));
    let (mut outs, mut asked) = (Vec::new(), Vec::new());
    let mut last = T0;
    for (k, (i, at, seq, bytes)) in said.iter().enumerate() {
        last = *at;
        if !lost(*i, *seq) {
            j.handle(*at, Input::Event { robot: *i, bytes });
        }
        j.tick(*at);
        let mut now = drain(&mut j);
        while let Some((robot, from)) = resends(d, &now).first().copied() {
            asked.push((robot, from));
            outs.append(&mut now);
            if !answer {
                break;
            }
            for (r, _, s, b) in &said[..=k] {
                if *r == usize::from(robot) && *s >= from {
                    j.handle(*at, Input::Event { robot: *r, bytes: b });
                }
            }
            j.tick(*at);
            now = drain(&mut j);
        }
        outs.append(&mut now);
        if j.is_done() {
            return (outs, asked);
        }
    }
    // Time passes: the patience with what is missing runs out.
    for s in 1..=20 {
        j.tick(last + s * 1_000_000);
        let now = drain(&mut j);
        asked.extend(resends(d, &now));
        outs.extend(now);
    }
    (outs, asked)
}

/// The `Heard` controls the judge said: (robot, next event number).
fn heards(d: &Deployment, outs: &[Output]) -> Vec<(u8, u32)> {
    controls(d, outs)
        .into_iter()
        .filter_map(|c| match c {
            Control::Heard { plan, robot, next } => {
                assert_eq!(plan, d.plan);
                Some((robot, next))
            }
            _ => None,
        })
        .collect()
}

#[test]
fn a_car_whose_plan_is_done_is_told_when_every_event_of_it_is_here() {
    // A `--once` car lingers until it hears this: its last events,
    // lost on the way (a link that dropped), are asked for again while
    // it is still there to say them.
    let d = deployment();
    let said = said(&d);
    let count = |i: usize| said.iter().filter(|e| e.0 == i).count() as u32;
    let (outs, _) = lossy_run(&d, &said, |_, _| false, true);
    let mut heard = heards(&d, &outs);
    heard.sort();
    assert_eq!(heard, vec![(0, count(0)), (1, count(1))], "each car once, at its Done");
    // The car's events before its Done are lost: no `Heard` until the
    // resend brings them; then it says every number.
    let last = |i: usize| count(i) - 1;
    let lost = |i: usize, seq: u32| i == 1 && (last(1) - 3..last(1)).contains(&seq);
    let (outs, asked) = lossy_run(&d, &said, lost, true);
    assert_eq!(asked, vec![(1, last(1) - 3)]);
    let heard = heards(&d, &outs);
    assert!(heard.contains(&(1, count(1))), "{heard:?}");
    assert!(heard.iter().all(|&(r, n)| r != 1 || n == count(1)), "never short: {heard:?}");
    // Unanswered, the car is never told it may go.
    let (outs, _) = lossy_run(&d, &said, lost, false);
    assert!(heards(&d, &outs).iter().all(|&(r, _)| r != 1), "{:?}", heards(&d, &outs));
}

#[test]
fn events_lost_on_the_way_are_asked_for_again_and_the_word_is_the_run_s() {
    let d = deployment();
    let said = said(&d);
    let (outs, asked) = lossy_run(&d, &said, |_, _| false, true);
    let clean = report(&outs).expect("a verdict").clone();
    assert_eq!(clean.verdict, Verdict::Satisfied, "{clean:?}");
    assert!(asked.is_empty(), "{asked:?}");
    // A link of the first car to serve dropped while it said its first
    // service and the events around it: they did not arrive.
    let (lossy, serve) = said
        .iter()
        .zip(schedule(&d, T0))
        .find(|(_, e)| matches!(e.2, EventKind::ServiceStart { .. }))
        .map(|((i, _, seq, _), _)| (*i, *seq))
        .expect("a service");
    let gap = serve.saturating_sub(1)..serve + 3;
    let lost = |i: usize, seq: u32| i == lossy && gap.contains(&seq);
    let (outs, asked) = lossy_run(&d, &said, lost, true);
    // The first event past the gap makes the judge ask for it, once.
    assert_eq!(asked, vec![(lossy as u8, gap.start)]);
    let r = report(&outs).expect("a verdict");
    assert_eq!((r.verdict, &r.word), (Verdict::Satisfied, &clean.word), "{r:?}");
    // Unanswered, it asks each hold-back; past its patience it goes on
    // without them and says so, and the run still ends.
    let (outs, asked) = lossy_run(&d, &said, lost, false);
    assert!(asked.len() > 3 && asked.iter().all(|&a| a == (lossy as u8, gap.start)));
    let never =
        format!("events #{} to #{} of {} never came", gap.start, gap.end - 1, d.name(lossy));
    let logs: Vec<&String> =
        outs.iter().filter_map(|o| if let Output::Log(l) = o { Some(l) } else { None }).collect();
    assert!(logs.iter().any(|l| l.contains(&never)), "{logs:?}");
    assert!(report(&outs).is_some(), "{logs:?}");
}

#[test]
fn a_meeting_whose_owners_are_there_but_wait_on_each_other_is_passed_on() {
    let d = deployment();
    let cars = team(&d);
    let mut j = started(&d, &cars);
    let (request, occurrence) = d.steps[0]
        .iter()
        .find_map(|s| match s.action {
            Action::WaitAndLeave { request, occurrence, .. } => Some((request, occurrence)),
            _ => None,
        })
        .expect("a meeting");
    let at = |i: usize, phase: Phase, waiting: u64, cut: u64| {
        let step = d.rules().meeting_step(i, request, occurrence).expect("both own it") as u16;
        let st = CarStatus {
            robot: i as u8,
            run: d.run,
            boot: cars[i].boot,
            plan: d.plan,
            phase,
            step,
            steps: d.steps[i].len() as u16,
            vertex: 0,
            waiting_on: shared_proto::table::PeerSet(waiting),
            next_event: 0,
            cut_off: shared_proto::table::PeerSet(cut),
        };
        tagged(&d, cars[i], Body::Status(st))
    };
    let key =
        d.keys.sync(&sim_hal::node::Keys::chunk(d.request_name(request), request), occurrence);
    // C1 waits for C2, which is still driving: nothing to pass on.
    j.handle(T0 + 1, Input::Status { robot: 0, bytes: &at(0, Phase::Meeting, 0b10, 0) });
    j.handle(T0 + 1, Input::Status { robot: 1, bytes: &at(1, Phase::Moving, 0, 0) });
    assert!(j.stuck_meetings().is_empty());
    // C2 is there too and C1 still waits for it, but hears it: nothing
    // to pass on (it will hear it directly).
    j.handle(T0 + 2, Input::Status { robot: 1, bytes: &at(1, Phase::Meeting, 0, 0) });
    assert!(j.stuck_meetings().is_empty());
    // C1's own link to C2 dropped: C2's frames are passed on, for as
    // long as C1 waits on it.
    j.handle(T0 + 3, Input::Status { robot: 0, bytes: &at(0, Phase::Meeting, 0b10, 0b10) });
    assert_eq!(j.stuck_meetings(), vec![(key, 0, shared_proto::table::PeerSet(0b10))]);
    j.handle(T0 + 4, Input::Status { robot: 0, bytes: &at(0, Phase::Meeting, 0, 0b10) });
    assert!(j.stuck_meetings().is_empty());
}

#[test]
fn a_status_naming_events_that_did_not_come_has_them_asked_for() {
    let d = deployment();
    let cars = team(&d);
    let mut j = started(&d, &cars);
    j.tick(T0);
    drain(&mut j);
    // Its first three events were lost; its status says it said them.
    let ahead = Car { seq: 3, ..cars[1] };
    j.handle(T0 + 1, Input::Status { robot: 1, bytes: &status(&d, ahead, Phase::Moving) });
    assert_eq!(resends(&d, &drain(&mut j)), vec![(1, 0)]);
    // One comes: the rest are asked for, from the next.
    let mut c = cars[1];
    let first = event(&d, &mut c, T0 + 2, EventKind::Started { step: 0 });
    j.handle(T0 + 2, Input::Event { robot: 1, bytes: &first });
    j.tick(T0 + 300_000);
    assert_eq!(resends(&d, &drain(&mut j)), vec![(1, 1)]);
}

#[test]
fn the_team_not_ready_names_each_car_and_why() {
    let d = deployment();
    let cars = team(&d);
    let mut j = Judge::new(&d, opts(), T0);
    j.handle(T0, Input::Alive { robot: 0, present: true });
    j.handle(T0, Input::Status { robot: 0, bytes: &status(&d, cars[0], Phase::Armed) });
    j.tick(T0 + 4_000_000);
    assert!(drain(&mut j).is_empty(), "still waiting within --wait");
    j.tick(T0 + 5_000_000);
    let outs = drain(&mut j);
    let [Output::NotReady(why)] = &outs[..] else { panic!("{outs:?}") };
    assert!(why.contains(&format!("car {} is not on the network", d.name(1))), "{why}");
    assert!(!why.contains(&format!("car {} ", d.name(0))), "{why}");
    assert!(j.is_done());
}

#[test]
fn forged_replayed_and_foreign_events_are_dropped_and_counted() {
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let events = schedule(&d, T0);
    let serve = events
        .iter()
        .find(|e| matches!(e.2, EventKind::ServiceStart { .. }))
        .copied()
        .expect("a service");
    let (i, at, kind) = serve;
    // Signed by another robot (a stolen car speaking for this one),
    // and by a key of no robot.
    let ev = Event { robot: i as u8, run: RUN, boot: cars[i].boot, seq: 0, at_us: at, kind };
    let plain = Envelope { mission: d.mission_file, body: Body::Event(ev) }.to_vec();
    let forged = auth::car_signed(&plain, &identity(&d, 1 - i as u8), Context::Report);
    let stranger = auth::car_signed(&plain, &CarKey::from_secret([9; 32]), Context::Report);
    // On the other car's key; of an earlier process; naming robot 9.
    let mut elsewhere = cars[i];
    let wrong_key = event(&d, &mut elsewhere, at, kind);
    let mut stale = Car { boot: 1, ..cars[i] };
    let earlier = event(&d, &mut stale, at, kind);
    let mut ghost = Car { robot: 9, ..cars[i] };
    let nine = event(&d, &mut ghost, at, kind);
    for (robot, bytes) in
        [(i, &forged), (i, &stranger), (1 - i, &wrong_key), (i, &earlier), (i, &nine), (i, &plain)]
    {
        j.handle(at, Input::Event { robot, bytes });
    }
    assert_eq!(j.dropped(), 6);
    // A replay of a believed event counts once.
    let first = event(&d, &mut cars[i], at, EventKind::Started { step: 0 });
    j.handle(at, Input::Event { robot: i, bytes: &first });
    j.handle(at, Input::Event { robot: i, bytes: &first });
    assert_eq!(j.dropped(), 7);
    j.tick(at + 10_000_000);
    let outs = drain(&mut j);
    assert!(report(&outs).is_none(), "nothing forged was believed: {outs:?}");
}

#[test]
fn a_car_frozen_at_a_meeting_and_back_is_the_same_process_and_the_run_is_satisfied() {
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let events = schedule(&d, T0);
    // Frozen at the meeting; back before its peer arrives.
    let (arrive, _, _) = frozen_at_a_meeting_and_back(&d, &mut j, &mut cars, &events);
    let outs = feed(&d, &mut j, &mut cars, &events[arrive + 1..]);
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
    assert!(r.reflashed.is_empty());
}

/// The live view of a run read off the judge as it goes: every car's
/// events as the schedule has them, the frozen car down and back up,
/// the lights, the word equal to the verdict's, the task accepting only
/// after its last letter.
#[test]
fn the_live_view_tells_the_run_as_the_judge_sees_it() {
    use super::super::view::LiveView;
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let mut view = LiveView::new(&d, T0 - 1_000_000);
    let page = view.page(&d, "live");
    assert!(page.contains(r#""live":true"#) && page.contains("new EventSource('events')"));
    let events = schedule(&d, T0);
    let mut told: Vec<serde_json::Value> = Vec::new();
    let (arrive, frozen, at) = frozen_at_a_meeting_and_back(&d, &mut j, &mut cars, &events);
    // Told once the token went and came back: both, at their times.
    told.extend(view.update(&d, &j.seen(), at + 3));
    let down = told.iter().find(|e| e["kind"] == "down").expect("down");
    let up = told.iter().find(|e| e["kind"] == "up").expect("up");
    assert!(down["t"].as_f64() <= up["t"].as_f64(), "{down} {up}");
    let outs = feed(&d, &mut j, &mut cars, &events[arrive + 1..]);
    let r = report(&outs).expect("a verdict").clone();
    told.extend(view.update(&d, &j.seen(), T0 + 100_000_000));
    told.push(view.end(&r, T0 + 100_000_000));
    let kinds = |k: &str| told.iter().filter(|e| e["kind"] == k).collect::<Vec<_>>();
    let reached = events.iter().filter(|e| matches!(e.2, EventKind::Reached { .. })).count();
    assert_eq!(kinds("reached").len(), reached);
    assert_eq!(kinds("done").len(), d.steps.len());
    let name = d.name(frozen);
    assert_eq!(
        told.iter()
            .filter(|e| e["car"] == name && (e["kind"] == "down" || e["kind"] == "up"))
            .map(|e| e["kind"].as_str().unwrap())
            .collect::<Vec<_>>(),
        ["down", "up"]
    );
    assert!(!kinds("light").is_empty());
    let word: Vec<&str> = kinds("word").iter().map(|e| e["request"].as_str().unwrap()).collect();
    assert_eq!(word, r.word.iter().map(String::as_str).collect::<Vec<_>>());
    let accepting: Vec<bool> = kinds("word").iter().map(|e| e["accepting"] == true).collect();
    assert_eq!(accepting.last(), Some(&true));
    assert!(accepting[..accepting.len() - 1].iter().all(|a| !a));
    assert_eq!(kinds("end")[0]["verdict"], "satisfied");
    // Times never run backwards within a car.
    for i in 0..d.steps.len() {
        let ts: Vec<f64> = told
            .iter()
            .filter(|e| e["car"] == d.name(i) && e["kind"] != "down" && e["kind"] != "up")
            .map(|e| e["t"].as_f64().unwrap())
            .collect();
        assert!(ts.windows(2).all(|w| w[0] <= w[1]), "{ts:?}");
    }
}

#[test]
fn a_car_that_fenced_itself_is_flashed_again_where_it_was_even_if_its_event_was_lost() {
    // The model check's counterexample, on the station's side: a car
    // frozen past its lease stops its plan when it thaws (it may have
    // been replaced); its `Aborted` event is lost while its links come
    // back, and its tagged status says `fenced`. The station asks who
    // it is, and the same process is flashed again from its progress.
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let events = schedule(&d, T0);
    let (arrive, frozen, at) = frozen_at_a_meeting_and_back(&d, &mut j, &mut cars, &events);
    // A forged plain status changes nothing; the tagged one does.
    let plain = Envelope {
        mission: d.mission_file,
        body: Body::Status(CarStatus {
            robot: frozen as u8,
            run: 0,
            boot: cars[frozen].boot,
            plan: 0,
            phase: Phase::Fenced,
            step: 0,
            steps: 0,
            vertex: 0,
            waiting_on: Default::default(),
            next_event: cars[frozen].seq,
            cut_off: Default::default(),
        }),
    }
    .to_vec();
    j.handle(at + 4, Input::Status { robot: frozen, bytes: &plain });
    assert!(!drain(&mut j).iter().any(|o| matches!(o, Output::Hello(_))));
    let fenced = status(&d, cars[frozen], Phase::Fenced);
    j.handle(at + 5, Input::Status { robot: frozen, bytes: &fenced });
    let outs = drain(&mut j);
    assert!(outs.iter().any(|o| matches!(o, Output::Log(l) if l.contains("stopped its plan"))));
    assert!(outs.contains(&Output::Hello(frozen)), "{outs:?}");
    j.handle(at + 6, Input::Hello { robot: frozen, boot: Some(cars[frozen].boot) });
    let outs = drain(&mut j);
    let Some(Output::Reflash(r, resume)) = outs.last() else { panic!("{outs:?}") };
    assert_eq!(*r, frozen);
    let step = match events[arrive].2 {
        EventKind::Reached { step, .. } => step,
        _ => unreachable!(),
    };
    assert!(resume.arrived && resume.step == step, "{resume:?}");
    let boot = cars[frozen].boot;
    let outcome = FlashOutcome::Accepted {
        steps: d.steps[frozen].len() as u16,
        elapsed: Duration::ZERO,
        boot,
    };
    j.handle(at + 7, Input::Flashed { robot: frozen, outcome });
    // A `fenced` status it said before that flash, arriving after it,
    // is stale: no second hello (a second flash of the running car
    // would be refused as busy and abort the run).
    j.handle(at + 8, Input::Status { robot: frozen, bytes: &fenced });
    let outs = drain(&mut j);
    assert!(!outs.iter().any(|o| matches!(o, Output::Hello(_))), "{outs:?}");
    // Nor when it arrives after the resumed run's start, which the
    // station took first (statuses and events travel apart): the
    // status is older than that event.
    let started = event(&d, &mut cars[frozen], at + 9, EventKind::Started { step });
    j.handle(at + 9, Input::Event { robot: frozen, bytes: &started });
    j.handle(at + 10, Input::Status { robot: frozen, bytes: &fenced });
    let outs = drain(&mut j);
    assert!(!outs.iter().any(|o| matches!(o, Output::Hello(_))), "{outs:?}");
    let outs = feed(&d, &mut j, &mut cars, &events[arrive + 1..]);
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
    assert_eq!(r.reflashed, vec![d.name(frozen).to_owned()]);
}

/// The scheduled events up to the first shared service, fed; then its
/// other owner's token goes. The events, the service's index, its
/// first owner (`server`), its time, the other owner and the outputs.
struct PeerGone {
    events: Vec<(usize, u64, EventKind)>,
    start: usize,
    server: usize,
    at: u64,
    peer: usize,
    outs: Vec<Output>,
}

fn peer_gone_at_first_shared_service(
    d: &Deployment,
    j: &mut Judge<'_>,
    cars: &mut [Car],
) -> PeerGone {
    let events = schedule(d, T0);
    let start = events
        .iter()
        .position(|e| matches!(e.2, EventKind::ServiceStart { occurrence: Some(_), .. }))
        .expect("a shared service");
    let (server, at, _) = events[start];
    let peer = 1 - server;
    let outs = feed(d, j, cars, &events[..start]);
    j.handle(at - 1, Input::Alive { robot: peer, present: false });
    PeerGone { events, start, server, at, peer, outs }
}

#[test]
fn a_shared_service_while_an_owner_is_down_is_a_violation_naming_both() {
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let PeerGone { events, start, server, at, peer, mut outs } =
        peer_gone_at_first_shared_service(&d, &mut j, &mut cars);
    outs.extend(feed(&d, &mut j, &mut cars, &events[start..=start]));
    j.tick(at + 1_000_000);
    outs.extend(drain(&mut j));
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Violated, "{r:?}");
    let why = &r.safety_violations[0];
    assert!(why.contains(&format!("while {} was down", d.name(peer))), "{why}");
    assert!(why.contains(d.name(server)) && why.contains("event #"), "{why}");
    assert!(outs.iter().any(|o| matches!(o, Output::Abort(f) if f.len() == 5)));
}

#[test]
fn an_owner_cut_off_from_the_station_that_serves_meanwhile_was_not_down() {
    // The peer's link to the station drops just before the shared
    // service (its token goes) and comes back after: its own events,
    // stamped in that time, say it served. The same process: no
    // violation, and the run is satisfied.
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let PeerGone { events, start, at, peer, mut outs, .. } =
        peer_gone_at_first_shared_service(&d, &mut j, &mut cars);
    let end = events
        .iter()
        .position(|e| e.0 == peer && matches!(e.2, EventKind::ServiceEnd { .. }) && e.1 > at)
        .expect("the peer's end of it");
    outs.extend(feed(&d, &mut j, &mut cars, &events[start..=end]));
    let back = events[end].1 + 1;
    j.handle(back, Input::Alive { robot: peer, present: true });
    assert_eq!(drain(&mut j), vec![Output::Hello(peer)]);
    j.handle(back, Input::Hello { robot: peer, boot: Some(cars[peer].boot) });
    outs.extend(feed(&d, &mut j, &mut cars, &events[end + 1..]));
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
    assert!(r.safety_violations.is_empty(), "{r:?}");
}

#[test]
fn a_shared_service_before_an_owner_arrived_is_a_violation() {
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let events = schedule(&d, T0);
    // The first shared service, claimed by one owner before anyone
    // reached the meeting.
    let &(server, _, kind) = events
        .iter()
        .find(|e| matches!(e.2, EventKind::ServiceStart { occurrence: Some(_), .. }))
        .expect("a shared service");
    let mut outs = feed(&d, &mut j, &mut cars, &[(server, T0 + 10, kind)]);
    assert!(report(&outs).is_none(), "the other owners' events may be on their way");
    // Past the patience (25 hold-backs), what is missing is missing.
    j.tick(T0 + 10 + 25 * opts().hold_back.as_micros() as u64);
    outs.extend(drain(&mut j));
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Violated);
    assert!(r.reason.contains("before") && r.reason.contains("was there"), "{}", r.reason);
}

#[test]
fn an_owner_s_arrival_that_reaches_the_station_late_is_no_violation() {
    // One owner's reports of the first meeting (its arrival and its
    // start of the service) travel slowly: they reach the station a
    // second after the other owners' starts, five hold-backs late.
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let events = schedule(&d, T0);
    let first = events
        .iter()
        .position(|e| matches!(e.2, EventKind::ServiceStart { occurrence: Some(_), .. }))
        .expect("a shared service");
    let (request, occurrence) = match events[first].2 {
        EventKind::ServiceStart { request, occurrence } => (request, occurrence),
        _ => unreachable!(),
    };
    // The owner whose start comes last in the schedule, and its reports
    // from its arrival at that meeting to its start.
    let late = events
        .iter()
        .rev()
        .find(|e| e.2 == EventKind::ServiceStart { request, occurrence })
        .unwrap()
        .0;
    let start = events
        .iter()
        .position(|e| e.0 == late && e.2 == EventKind::ServiceStart { request, occurrence })
        .unwrap();
    let arrival = events[events[..start].iter().rposition(|e| e.0 == late).unwrap()].1;
    // From its arrival on, each of its reports reaches the station a
    // second late (in order); everyone else's on time.
    let delay = 1_000_000;
    let mut delivery: Vec<(u64, (usize, u64, EventKind))> = events
        .iter()
        .map(|&e| (if e.0 == late && e.1 >= arrival { e.1 + delay } else { e.1 }, e))
        .collect();
    delivery.sort_by_key(|&(at, e)| (at, e.1));
    let mut outs = Vec::new();
    for (at, (i, stamp, kind)) in delivery {
        let bytes = event(&d, &mut cars[i], stamp, kind);
        j.handle(at, Input::Event { robot: i, bytes: &bytes });
        j.tick(at);
        outs.extend(drain(&mut j));
    }
    j.tick(T0 + 600_000_000);
    outs.extend(drain(&mut j));
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Satisfied, "{}", r.reason);
    assert!(r.safety_violations.is_empty(), "{:?}", r.safety_violations);
}

#[test]
fn a_car_restarted_twice_resumes_from_its_reported_progress_both_times() {
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let events = schedule(&d, T0);
    // Crash car 0 right after it reaches a step with nothing to do
    // there, past its first steps.
    let crash = events
        .iter()
        .position(|&(i, _, e)| {
            i == 0
                && matches!(e, EventKind::Reached { step, .. }
                if step >= 2 && d.steps[0][usize::from(step)].action == Action::None)
        })
        .expect("a plain step of car 0");
    let EventKind::Reached { step, vertex } = events[crash].2 else { unreachable!() };
    let at = events[crash].1;
    feed(&d, &mut j, &mut cars, &events[..=crash]);
    let mut resumes = Vec::new();
    for (k, boot) in [(1u64, 200u64), (2, 300)] {
        j.handle(at + k * 10, Input::Alive { robot: 0, present: false });
        j.handle(at + k * 10 + 1, Input::Alive { robot: 0, present: true });
        let outs = drain(&mut j);
        assert_eq!(outs.last(), Some(&Output::Hello(0)), "{outs:?}");
        j.handle(at + k * 10 + 2, Input::Hello { robot: 0, boot: Some(boot) });
        let outs = drain(&mut j);
        let [Output::Reflash(0, r)] = outs[..] else { panic!("{outs:?}") };
        resumes.push(r);
        let accepted = FlashOutcome::Accepted { steps: 1, elapsed: Duration::ZERO, boot };
        j.handle(at + k * 10 + 3, Input::Flashed { robot: 0, outcome: accepted });
        let outs = drain(&mut j);
        assert!(matches!(&outs[..], [Output::Log(l)] if l.contains("re-flashed")), "{outs:?}");
        cars[0] = Car { robot: 0, boot, seq: 0 };
    }
    assert_eq!(resumes[0].step, step + 1);
    assert_eq!(resumes[0].vertex, vertex);
    assert_eq!(resumes[0], resumes[1], "the second crash resumes where the first did");
    // The third process goes on from there: the run is satisfied, and
    // an event of the second process (gone) is not believed.
    let mut gone = Car { robot: 0, boot: 200, seq: 5 };
    let stale = event(&d, &mut gone, at + 100, EventKind::Done);
    j.handle(at + 100, Input::Event { robot: 0, bytes: &stale });
    assert_eq!(j.dropped(), 1);
    let mut rest = vec![(0, at + 40, EventKind::Started { step: step + 1 })];
    rest.extend_from_slice(&events[crash + 1..]);
    let outs = feed(&d, &mut j, &mut cars, &rest);
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Satisfied, "{r:?}");
    assert_eq!(r.reflashed, vec![d.name(0).to_owned(), d.name(0).to_owned()]);
}

#[test]
fn a_car_restarted_inside_a_begun_shared_service_aborts_the_run_naming_it() {
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let events = schedule(&d, T0);
    let start = events
        .iter()
        .position(|e| matches!(e.2, EventKind::ServiceStart { occurrence: Some(_), .. }))
        .expect("a shared service");
    // Both owners began; the one that has not ended restarts.
    let both = start + 2;
    let (i, at, _) = events[both];
    feed(&d, &mut j, &mut cars, &events[..both]);
    j.handle(at, Input::Alive { robot: i, present: false });
    j.handle(at + 1, Input::Alive { robot: i, present: true });
    drain(&mut j);
    j.handle(at + 2, Input::Hello { robot: i, boot: Some(999) });
    let outs = drain(&mut j);
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Aborted);
    assert!(r.reason.contains("cannot be resumed") && r.reason.contains(d.name(i)), "{r:?}");
}

#[test]
fn a_car_that_gives_up_ends_the_run_aborted_naming_it_and_its_step() {
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    let outs = feed(&d, &mut j, &mut cars, &[(1, T0 + 5, EventKind::GaveUp { step: 3 })]);
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Aborted);
    assert!(r.reason.contains(&format!("{} gave the plan up at step 3", d.name(1))), "{r:?}");
    // The aborts are the station's, for this plan, each stamped later.
    let Some(Output::Abort(frames)) = outs.iter().find(|o| matches!(o, Output::Abort(_))) else {
        panic!("{outs:?}")
    };
    let mut last = 0;
    for f in frames {
        let inner = auth::open_signed(f, &d.station.public()).expect("signed");
        let Body::Control(s, Control::Abort { plan }) =
            Envelope::decode(inner, d.mission_file).expect("decodes").body
        else {
            panic!("not an abort")
        };
        assert!(plan == d.plan && s.seq > last);
        last = s.seq;
    }
    assert!(j.is_done());
    j.tick(T0 + 100_000_000);
    assert!(drain(&mut j).is_empty(), "an ended judge says nothing more");
}

#[test]
fn a_word_that_leaves_the_task_is_a_violation_naming_the_service() {
    let d = deployment();
    let mut cars = team(&d);
    let mut j = started(&d, &cars);
    // L5 first: no word of the task begins with it.
    let l5 = d.mission.alphabet.names().iter().position(|n| n == "L5").expect("L5") as u16;
    let owner =
        d.mission.distribution.owners(crate::automata::Symbol::new(usize::from(l5)).unwrap())[0];
    let kind = EventKind::ServiceStart { request: l5, occurrence: None };
    let outs = feed(&d, &mut j, &mut cars, &[(owner, T0 + 5, kind)]);
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Violated);
    assert!(r.reason.contains("left the task's language") && r.reason.contains("L5"), "{r:?}");
    assert!(r.safety_violations.is_empty());
}

#[test]
fn no_verdict_in_time_is_a_timeout_naming_who_is_where() {
    let d = deployment();
    let cars = team(&d);
    let mut j = started(&d, &cars);
    j.handle(T0 + 10, Input::Alive { robot: 1, present: false });
    j.tick(T0 + 3_599_000_000);
    assert!(report(&drain(&mut j)).is_none());
    j.tick(T0 + 3_600_000_000);
    let outs = drain(&mut j);
    let r = report(&outs).expect("a verdict");
    assert_eq!(r.verdict, Verdict::Timeout);
    assert!(r.reason.contains(d.name(0)), "{r:?}");
}
