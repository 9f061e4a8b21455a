//! Hardware in the loop: car C1 of the paper's case study runs its firmware
//! on the emulated Cortex-M4F (QEMU mps2-an386), C2 on the host, sharing H1
//! and H2 through wait-and-leave; and the firmware refuses bad flash slots.
//! Needs the `qemu` feature, qemu-system-arm and the firmware image
//! (`.ci/run` builds and installs both).
#![cfg(feature = "qemu")]

use std::path::PathBuf;

use rule_station::simulation::{Verdict, world_spec};
use rule_station::synthesis::{Config, synthesize};
use rule_tests::{judged, load_example};
use shared_proto::link::{
    self, Down, FlashError, FlashHeader, LINK_VERSION, MAX_CHUNK, MAX_FRAME, SLOT_HEADER, Slot,
    SlotState,
};
use shared_proto::table::{CRC, TableError};
use sim_hal::qemu::{Boot, Booted, FlashAnswer, QemuCar, QemuError, QemuOptions, flash_cost};
use sim_hal::{Hil, Outcome, SimConfig, simulate_hil};

fn options() -> QemuOptions {
    let firmware = std::env::var_os("RULE_FIRMWARE").map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../firmware/target/thumbv7em-none-eabihf/release/rule-board")
    });
    assert!(firmware.exists(), "no firmware image at {}: run .ci/run", firmware.display());
    QemuOptions { firmware, qemu: "qemu-system-arm".into(), extra: Vec::new() }
}

#[test]
fn paper_case_study_with_c1_on_the_emulated_board() {
    let (mission, task) = load_example("rule_city");
    let s = synthesize(&mission, &task, &Config::default()).unwrap();
    let spec = world_spec(&mission, &s);
    let config = SimConfig { seed: 3, loss: 0.2, dup: 0.1, ..SimConfig::default() };
    let report = simulate_hil(&spec, &config, Some(&Hil { car: 0, options: options() })).unwrap();
    assert_eq!(report.outcome, Outcome::Completed);
    let j = judged(&mission, &task, &s, &report);
    assert!(j.violations.is_empty(), "{:?}", j.violations);
    assert!(j.accepted);
    assert_eq!(j.verdict, Verdict::Satisfied);
    let served: Vec<usize> =
        report.cars[0].services.iter().map(|x| usize::from(x.request)).collect();
    let planned: Vec<usize> = s.robots[0].service_plan.iter().map(|x| x.index()).collect();
    assert_eq!(served, planned, "C1 (emulated) served its plan");
    let q = report.qemu.expect("C1 ran in QEMU");
    assert_eq!(q.car, 0);
    assert!(q.frames > 100);
    assert!(q.stack_peak > 0 && q.stack_peak < 8 * 1024, "stack peak {} bytes", q.stack_peak);
    // The same run on the host gives the same services: the firmware is the same code.
    let host = sim_hal::simulate(&spec, &config).unwrap();
    let words = |r: &sim_hal::SimReport| judged(&mission, &task, &s, r).symbols();
    assert_eq!(words(&host), j.symbols());
}

fn slot(robot: u8, mission: u64, table: &[u8]) -> Vec<u8> {
    let mut buf = vec![0u8; SLOT_HEADER + table.len()];
    Slot { robot, mission, seq: 0, table }.write(&mut buf).unwrap().to_vec()
}

fn refusal(slot_bytes: &[u8], tag: &str) -> (String, String) {
    match QemuCar::launch(&options(), Boot::Slot(slot_bytes), tag) {
        Err(QemuError::Refused { reason, console }) => (reason, console),
        Err(e) => panic!("{tag}: expected a refusal, got {e}"),
        Ok(_) => panic!("{tag}: the firmware accepted a bad slot"),
    }
}

#[test]
fn a_qemu_that_cannot_start_is_named_at_once_with_its_reason() {
    let mut o = options();
    o.extra.push("-no-such-option".into());
    let owner = robot_fw::flash::Owner { robot: 0, team: 1, requests: 0, vertices: 0, mission: 0 };
    match QemuCar::launch(&o, Boot::Identity(owner), "bad-arg") {
        Err(QemuError::Launch(m)) => {
            assert!(m.contains("QEMU exited") && m.contains("-no-such-option"), "{m}");
        }
        other => panic!("expected a launch error, got {other:?}"),
    }
}

#[test]
fn the_firmware_refuses_bad_tables() {
    let (mission, task) = load_example("rule_city");
    let s = synthesize(&mission, &task, &Config::default()).unwrap();
    let (c1, c2) = (&s.robots[0].table, &s.robots[1].table);

    let mut corrupt = c1.clone();
    corrupt[30] ^= 0x55;
    let (reason, console) = refusal(&slot(0, s.plan_hash, &corrupt), "corrupt");
    assert!(reason.starts_with("corrupt strategy table: CRC"), "{reason}");
    assert!(console.contains("rule-board: refused: corrupt strategy table"), "{console}");

    let (reason, _) = refusal(&slot(0, s.plan_hash, c2), "foreign-robot");
    assert_eq!(reason, "table of robot 1, expected robot 0");

    let (reason, _) = refusal(&slot(0, s.plan_hash ^ 1, c1), "foreign-mission");
    assert!(reason.starts_with("table of mission"), "{reason}");

    let (reason, console) = refusal(&[0xff; 64], "missing");
    assert_eq!(reason, "no strategy table in the flash slot");
    assert!(console.contains("no strategy table"), "{console}");

    // And a good slot boots.
    let car = QemuCar::launch(&options(), Boot::Slot(&slot(0, s.plan_hash, c1)), "good").unwrap();
    assert_eq!(car.booted, Booted::Table(0, s.plan_hash, s.robots[0].steps.len() as u16));
}

/// The paper's mission's board for C1: provisioned with its identity only.
fn provisioned() -> (QemuCar, rule_station::synthesis::Synthesis, u64) {
    let (mission, task) = load_example("rule_city");
    let s = synthesize(&mission, &task, &Config::default()).unwrap();
    let spec = world_spec(&mission, &s);
    let mission_hash = rule_station::synthesis::strategy::mission_file_hash(&mission.source);
    let owner = sim_hal::qemu::owner(&spec, 0, mission_hash);
    let car = QemuCar::launch(&options(), Boot::Identity(owner), "link").unwrap();
    (car, s, mission_hash)
}

/// One flash frame as it goes on the wire.
fn wire(msg: &Down<'_>) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME];
    link::encode(msg, &mut buf).unwrap().to_vec()
}

#[test]
fn the_board_takes_its_table_over_the_link_and_nothing_else() {
    let (mut car, s, mission) = provisioned();
    let (c1, c2) = (&s.robots[0].table, &s.robots[1].table);
    assert_eq!(car.booted, Booted::NoTable);
    let id = car.who().unwrap();
    assert_eq!((id.link, id.robot, id.mission), (LINK_VERSION, Some(0), mission));
    assert_eq!(id.slot, SlotState::Empty);
    let refused = |r: Result<_, QemuError>| match r {
        Err(QemuError::Flash(e)) => e,
        other => panic!("expected a refused flash, got {other:?}"),
    };
    // Foreign: another robot's table, as ours and as its; another mission.
    assert_eq!(
        refused(car.flash(0, mission, c2, MAX_CHUNK)),
        FlashError::Table(TableError::ForeignRobot { expected: 0, found: 1 })
    );
    assert_eq!(
        refused(car.flash(1, mission, c2, MAX_CHUNK)),
        FlashError::ForeignRobot { mine: 0, sent: 1 }
    );
    assert!(matches!(
        refused(car.flash(0, mission ^ 1, c1, MAX_CHUNK)),
        FlashError::ForeignMission { .. }
    ));
    // Corrupt frames on the wire (a flipped byte, a cut frame, noise) are
    // dropped unanswered: the next answer is the next good frame's.
    let header = FlashHeader {
        robot: 0,
        mission,
        plan: s.plan_hash,
        len: c1.len() as u32,
        crc: CRC.checksum(c1),
    };
    let mut bad = wire(&Down::FlashBegin(header));
    bad[3] ^= 0x40;
    car.send_raw(&bad).unwrap();
    let cut = wire(&Down::FlashBegin(header));
    car.send_raw(&cut[..cut.len() / 2]).unwrap();
    car.send_raw(&[0]).unwrap();
    car.send_raw(&[0x13, 0x37, 0x00]).unwrap();
    assert_eq!(car.who().unwrap().slot, SlotState::Empty);
    // Truncated: the end before the last chunk.
    let chunk = |k: usize| Down::FlashChunk {
        offset: (k * 64) as u32,
        data: &c1[k * 64..(k * 64 + 64).min(c1.len())],
    };
    let ask = |car: &mut QemuCar, m: &Down<'_>| car.flash_frame(m).unwrap().0;
    assert_eq!(ask(&mut car, &Down::FlashBegin(header)), FlashAnswer::Ack(0));
    assert_eq!(ask(&mut car, &chunk(0)), FlashAnswer::Ack(64));
    assert!(matches!(
        ask(&mut car, &Down::FlashEnd),
        FlashAnswer::Refused(FlashError::Incomplete { received: 64, .. })
    ));
    // Reordered: chunk 2 before chunk 1 ends the transfer.
    assert_eq!(ask(&mut car, &Down::FlashBegin(header)), FlashAnswer::Ack(0));
    ask(&mut car, &chunk(0));
    assert_eq!(
        ask(&mut car, &chunk(2)),
        FlashAnswer::Refused(FlashError::OutOfOrder { expected: 64, got: 128 })
    );
    assert_eq!(ask(&mut car, &chunk(1)), FlashAnswer::Refused(FlashError::NotBegun));
    assert_eq!(car.who().unwrap().slot, SlotState::Empty, "nothing partial is in force");
    // Duplicated: every chunk twice, and the table is taken once.
    assert_eq!(ask(&mut car, &Down::FlashBegin(header)), FlashAnswer::Ack(0));
    for k in 0..c1.len().div_ceil(64) {
        let next = ((k + 1) * 64).min(c1.len()) as u32;
        assert_eq!(ask(&mut car, &chunk(k)), FlashAnswer::Ack(next));
        assert_eq!(ask(&mut car, &chunk(k)), FlashAnswer::Ack(next), "a duplicate");
    }
    let steps = s.robots[0].steps.len() as u16;
    assert_eq!(
        ask(&mut car, &Down::FlashEnd),
        FlashAnswer::Flashed { plan: s.plan_hash, steps, seq: 0 }
    );
    assert_eq!(car.who().unwrap().slot, SlotState::Valid { plan: s.plan_hash, steps, seq: 0 });
    // A reset halfway through the next flash: the table flashed before is
    // in force after the board boots again; the slot survived the reset.
    assert_eq!(ask(&mut car, &Down::FlashBegin(header)), FlashAnswer::Ack(0));
    ask(&mut car, &chunk(0));
    assert_eq!(car.reset().unwrap(), Booted::Table(0, s.plan_hash, steps));
    assert_eq!(car.who().unwrap().slot, SlotState::Valid { plan: s.plan_hash, steps, seq: 0 });
    // And a whole flash again goes to the other slot, newer.
    car.flash(0, mission, c1, 32).unwrap();
    assert_eq!(car.who().unwrap().slot, SlotState::Valid { plan: s.plan_hash, steps, seq: 1 });
    assert_eq!(car.reset().unwrap(), Booted::Table(0, s.plan_hash, steps));
    // Power gone: the link breaks.
    car.kill();
    assert!(car.who().is_err());
}

#[test]
fn a_flash_costs_what_its_frames_say_and_little_stack() {
    let (mut car, s, mission) = provisioned();
    let c1 = &s.robots[0].table;
    for chunk in [16, 32, 64, MAX_CHUNK] {
        let measured = car.flash(0, mission, c1, chunk).unwrap();
        // The board's answers after the first flash name a later slot
        // sequence number, one byte either way.
        let computed = flash_cost(0, mission, c1, chunk);
        assert_eq!(
            (measured.frames, measured.bytes),
            (computed.frames, computed.bytes),
            "chunk {chunk}"
        );
        eprintln!(
            "chunk {chunk:3}: C1's {} bytes in {} frames, {} bytes on the wire, {:.1} ms at 115,200 baud, {:.2} ms wall",
            c1.len(),
            measured.frames,
            measured.bytes,
            measured.seconds_at(115_200) * 1000.0,
            measured.wall_us as f64 / 1000.0
        );
    }
    // The deepest the stack went, flashing four times (and never running).
    car.shutdown().unwrap();
    let (peak, size, _) = car.memory.expect("the board reports its memory");
    eprintln!("stack peak while flashing: {peak} of {size} bytes");
    assert!(peak > 0 && peak < 8 * 1024, "stack peak {peak} bytes");
}

#[test]
fn a_car_whose_board_refuses_a_flash_refuses_it_with_the_board_s_reason() {
    use rule_station::deployment::Deployment;
    use shared_proto::deploy::{Body, Envelope, FlashReply, Phase, Refusal};
    use sim_hal::node::{Answer, CarNode};
    use sim_hal::qemu::DEFAULT_CHUNK;
    let (mission, task) = load_example("rule_city");
    let s = synthesize(&mission, &task, &Config::default()).unwrap();
    let tables = s.robots.iter().map(|p| p.table.clone()).collect();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/rule_city");
    let (creds, ids) = rule_station::keys::Credentials::from_seed(&mission, 3);
    let d = Deployment::new(mission, &task, tables, &dir, creds).unwrap();
    let cfg = d.car_config(0, ids[0].clone());
    let owner = |mission| sim_hal::qemu::owner(&cfg.world, 0, mission);
    let flash = |node: &mut CarNode<'_>, board: &mut QemuCar| {
        let hello = node.on_query(0, &d.hello_request(), false, None);
        let boot = d.hello_answer(0, &[hello]).unwrap();
        let request = d.flash_request(0, d.run, &boot, None);
        let reply = match node.answer(0, &request, false, None, true) {
            Answer::ToBoard(f) => {
                let took = board.flash(f.robot(), f.mission(), f.table(), DEFAULT_CHUNK);
                node.board_took(0, *f, took)
            }
            Answer::Reply(reply) => {
                panic!("the car said {reply:?} before its board took the table")
            }
        };
        let (plain, _) = shared_proto::auth::split(&reply).expect("a signed answer");
        match Envelope::decode(plain, d.mission_file).map(|e| e.body) {
            Ok(Body::FlashReply(r)) => r,
            other => panic!("not a flash reply: {other:?}"),
        }
    };
    // A board provisioned for another mission file: the car takes the
    // flash, its board does not, and the car says why.
    let mut node = CarNode::new(&cfg, [5; 32], 0);
    let mut other =
        QemuCar::launch(&options(), Boot::Identity(owner(d.mission_file ^ 1)), "other").unwrap();
    match flash(&mut node, &mut other) {
        FlashReply::Refused(Refusal::Board(FlashError::ForeignMission { .. })) => {}
        r => panic!("expected the board's refusal, got {r:?}"),
    }
    assert_eq!(node.status().phase, Phase::Unflashed);
    assert_eq!(other.who().unwrap().slot, SlotState::Empty);
    // Its own board takes it: the car is armed, the table in force there.
    let mut board =
        QemuCar::launch(&options(), Boot::Identity(owner(d.mission_file)), "own").unwrap();
    assert!(matches!(flash(&mut node, &mut board), FlashReply::Accepted { .. }));
    let steps = s.robots[0].steps.len() as u16;
    assert_eq!(board.who().unwrap().slot, SlotState::Valid { plan: s.plan_hash, steps, seq: 0 });
    assert_eq!(node.status().phase, Phase::Armed);
}
