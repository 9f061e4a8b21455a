//! Wait-and-leave checked exhaustively on the real `robot_fw` executor
//! (`model::wait_and_leave` over `model::explore`): every
//! interleaving of timers, deliveries, duplicates, reorderings, losses and
//! crashes of small teams, within a state bound. The explorer is tested on
//! planted bugs first: a checker that finds nothing proves nothing. The
//! state counts and times are printed (`--nocapture`); the facts are in
//! `docs/wait-and-leave.md`.

mod model;

use model::explore::{Report, explore};
use model::wait_and_leave::{Act, Faults, Planted, Scenario, WalModel};

/// The bound of the runs in CI: the 2- and 3-robot configurations are
/// explored completely within it; 4 robots are explored up to it
/// (`RULE_MODEL_STATES` raises it for a longer run).
fn bound() -> usize {
    std::env::var("RULE_MODEL_STATES").ok().and_then(|s| s.parse().ok()).unwrap_or(600_000)
}

fn check(s: Scenario) -> Report<Act> {
    let name = s.name;
    let n = s.plans.len();
    let f = s.faults;
    let r = explore(&WalModel::new(s), bound());
    eprintln!(
        "{name} ({n} robots, loss {}, crash {:#b}{}): {} states, {} steps, depth {}, {:.2?}{}",
        f.loss,
        f.crash,
        if f.restart { " and restart" } else { "" },
        r.states,
        r.edges,
        r.depth,
        r.elapsed,
        if r.complete { ", complete" } else { ", bounded" }
    );
    r
}

fn fair() -> Faults {
    Faults::default()
}

fn lossy() -> Faults {
    Faults { loss: true, ..Faults::default() }
}

/// Safe, explored completely, and nobody stranded under fair delivery.
fn safe_and_live(s: Scenario) -> Report<Act> {
    let r = check(s);
    assert!(r.violation.is_none(), "{:?}", r.violation);
    assert!(r.complete, "bounded: raise RULE_MODEL_STATES");
    assert!(r.stranded.is_none(), "stranded: {:?}", r.stranded);
    r
}

#[test]
fn planted_bugs_are_found() {
    // Serve when all but one owner are there: a safety violation, with the
    // trace that leads to it.
    let r = check(Scenario::one_meeting(3, fair()).with_bug(Planted::ServeOneShort));
    let (why, trace) = r.violation.expect("serving one owner short is found");
    assert!(why.contains("is at the meeting") || why.contains("before robot"), "{why}");
    assert!(!trace.is_empty());
    // Never merge `ready`: every robot then leaves only by the linger; on a
    // lossy network a robot can leave a peer that never heard that all
    // were there.
    let r = check(Scenario::one_meeting(2, lossy()).with_bug(Planted::ForgetReady));
    assert!(r.complete && r.violation.is_none());
    assert!(r.stranded.is_some(), "forgetting `ready` strands a robot");
    // Leave on the first message: found on a network that loses nothing.
    let r = check(Scenario::one_meeting(3, fair()).with_bug(Planted::LeaveOnFirst));
    assert!(r.violation.is_some() || r.stranded.is_some(), "leaving at once is found");
    let r = check(Scenario::two_occurrences(3, fair()).with_bug(Planted::ServeOneShort));
    assert!(r.violation.is_some());
}

#[test]
fn one_meeting_of_two_and_three_owners_is_safe_and_live() {
    for n in 2..=3 {
        safe_and_live(Scenario::one_meeting(n, fair()));
    }
}

#[test]
fn one_meeting_of_four_owners_is_safe_within_the_bound() {
    // A quarter of the bound: 4 owners have far more states than 3.
    let s = Scenario::one_meeting(4, fair());
    let r = explore(&WalModel::new(s), bound() / 4);
    eprintln!(
        "one meeting (4 robots): {} states, {} steps, depth {}, {:.2?}{}",
        r.states,
        r.edges,
        r.depth,
        r.elapsed,
        if r.complete { ", complete" } else { ", bounded" }
    );
    assert!(r.violation.is_none(), "{:?}", r.violation);
}

#[test]
fn two_occurrences_never_mix() {
    safe_and_live(Scenario::two_occurrences(2, fair()));
    // Three owners, two occurrences: safe within the bound.
    let r = check(Scenario::two_occurrences(3, fair()));
    assert!(r.violation.is_none(), "{:?}", r.violation);
}

#[test]
fn two_requests_with_different_owners_and_a_late_owner_are_safe_and_live() {
    safe_and_live(Scenario::two_requests(fair()));
    safe_and_live(Scenario::late_owner(fair()));
}

#[test]
fn losses_never_break_safety_but_the_linger_can_strand_a_robot() {
    for n in 2..=3 {
        let r = check(Scenario::one_meeting(n, lossy()));
        assert!(r.violation.is_none(), "{n}: {:?}", r.violation);
        // The linger's risk, as the exact trace: the robot that served
        // first leaves when it has heard nothing new for the linger, its
        // last word is lost, and a peer waits for it for ever.
        let trace = r.stranded.expect("a lossy network can strand a robot");
        assert!(trace.iter().any(|a| matches!(a, Act::Lose { .. })), "{trace:?}");
        if n == 2 {
            eprintln!("the linger's stranding, shortest trace: {trace:?}");
        }
    }
    let r = check(Scenario::two_requests(lossy()));
    assert!(r.violation.is_none(), "{:?}", r.violation);
}

#[test]
fn a_crash_and_restart_never_repeats_a_shared_service() {
    // Robot 0 crashes at any point and comes back resumed by the station
    // (or the station aborts): no service twice, none before all owners
    // are there, none while an owner is known to be down; and the run ends
    // (done, or aborted) from every state under fair delivery.
    for n in 2..=3 {
        let faults = Faults { crash: 0b1, restart: true, ..Faults::default() };
        safe_and_live(Scenario::one_meeting(n, faults));
    }
    let faults = Faults { crash: 0b1, restart: true, ..Faults::default() };
    safe_and_live(Scenario::two_occurrences(2, faults));
}

#[test]
fn a_crash_stop_is_safe_and_strands_the_peers_until_the_station_acts() {
    // A robot that stays down: nobody serves with it known to be down, and
    // the peers cannot finish on their own (the station's re-flash or
    // abort is what ends such a run).
    let faults = Faults { crash: 0b1, ..Faults::default() };
    let r = check(Scenario::one_meeting(3, faults));
    assert!(r.violation.is_none(), "{:?}", r.violation);
    let trace = r.stranded.expect("a crashed owner strands its peers");
    assert!(trace.iter().any(|a| matches!(a, Act::Crash(0))), "{trace:?}");
}
